"""glTF 2.0 reading (.gltf with .bin files or data: URIs, and binary .glb), plain or KHR_draco_mesh_compression.

Every mesh primitive of the default scene is placed by its node's world transform and all are joined into one
Mesh, in the file's units (glTF's are metres).
"""
from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np

from workbench.core.errors import MeshReadError
from workbench.core.geometry.mesh import Mesh

_COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def read_gltf(path) -> Mesh:
    """glTF 2.0 (.gltf with .bin/data URIs, or .glb), plain or KHR_draco_mesh_compression; node transforms applied."""
    path = Path(path)
    doc, binary = _gltf_document(path)
    buffers = [_gltf_buffer(path, doc, i, b, binary) for i, b in enumerate(doc.get("buffers", []))]
    parts_v, parts_f, offset = [], [], 0
    for mesh_index, matrix in _gltf_instances(doc):
        for prim in doc["meshes"][mesh_index].get("primitives", []):
            verts, faces = _gltf_primitive(doc, buffers, prim, path)
            parts_v.append(verts @ matrix[:3, :3].T + matrix[:3, 3])
            parts_f.append(faces + offset)
            offset += len(verts)
    if not parts_v:
        raise MeshReadError(f"{path} contains no mesh primitives.")
    name = doc["meshes"][0].get("name", "") if doc.get("meshes") else ""
    return Mesh(np.vstack(parts_v), np.vstack(parts_f), name or path.stem)


def _gltf_document(path: Path):
    raw = path.read_bytes()
    if raw[:4] != b"glTF":
        return json.loads(raw.decode("utf-8")), None
    if len(raw) < 20:
        raise MeshReadError(f"{path} is a truncated GLB file ({len(raw)} bytes).")
    _, version, length = struct.unpack_from("<III", raw, 0)
    if version != 2:
        raise MeshReadError(f"{path} is glTF version {version}; only glTF 2.0 is supported.")
    if length > len(raw):
        raise MeshReadError(f"{path} is truncated: the header says {length} bytes, the file has {len(raw)}.")
    doc, binary, pos = None, None, 12
    while pos + 8 <= length:
        size, kind = struct.unpack_from("<II", raw, pos)
        chunk = raw[pos + 8:pos + 8 + size]
        if len(chunk) != size:
            raise MeshReadError(f"{path} is truncated inside a chunk.")
        if kind == 0x4E4F534A:
            doc = json.loads(chunk.decode("utf-8"))
        elif kind == 0x004E4942:
            binary = chunk
        pos += 8 + size
    if doc is None:
        raise MeshReadError(f"{path} has no JSON chunk; it is not a valid GLB file.")
    return doc, binary


def _gltf_buffer(path: Path, doc, index: int, buf: dict, binary):
    import base64

    uri = buf.get("uri")
    if uri is None:
        if binary is None:
            raise MeshReadError(f"{path}: buffer {index} refers to a GLB binary chunk that is missing.")
        return binary
    if uri.startswith("data:"):
        return base64.b64decode(uri.split(",", 1)[1])
    external = path.parent / uri
    if not external.is_file():
        raise MeshReadError(f"{path}: buffer file {external} is missing; keep it beside the .gltf.")
    return external.read_bytes()


def _gltf_instances(doc):
    """(mesh index, 4×4 world matrix) for every node of the default scene that carries a mesh."""
    nodes = doc.get("nodes", [])
    scenes = doc.get("scenes", [])
    roots = scenes[doc.get("scene", 0)].get("nodes", []) if scenes else range(len(nodes))
    stack = [(i, np.eye(4)) for i in roots]
    seen = set()
    while stack:
        i, parent = stack.pop()
        if i in seen:
            raise MeshReadError("the glTF node tree has a cycle.")
        seen.add(i)
        node = nodes[i]
        world = parent @ _node_matrix(node)
        if "mesh" in node:
            yield node["mesh"], world
        stack.extend((c, world) for c in node.get("children", []))
    if not nodes:
        yield from ((i, np.eye(4)) for i in range(len(doc.get("meshes", []))))


def _node_matrix(node) -> np.ndarray:
    if "matrix" in node:
        return np.asarray(node["matrix"], dtype=np.float64).reshape(4, 4).T
    x, y, z, w = node.get("rotation", [0, 0, 0, 1])
    rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                    [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3] = rot * np.asarray(node.get("scale", [1, 1, 1]), dtype=np.float64)
    m[:3, 3] = node.get("translation", [0, 0, 0])
    return m


def _gltf_primitive(doc, buffers, prim, path):
    mode = prim.get("mode", 4)
    if mode not in (4, 5, 6):
        raise MeshReadError(f"{path}: a primitive has mode {mode} (points or lines), not triangles; Head Shop "
                            "needs a triangle mesh.")
    draco = prim.get("extensions", {}).get("KHR_draco_mesh_compression")
    if draco is not None:
        import DracoPy

        view = doc["bufferViews"][draco["bufferView"]]
        start = view.get("byteOffset", 0)
        blob = buffers[view["buffer"]][start:start + view["byteLength"]]
        decoded = DracoPy.decode(bytes(blob))
        verts = np.asarray(decoded.points, dtype=np.float64).reshape(-1, 3)
        faces = np.asarray(getattr(decoded, "faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
        return verts, faces
    verts = _accessor(doc, buffers, prim["attributes"]["POSITION"]).astype(np.float64).reshape(-1, 3)
    index = (_accessor(doc, buffers, prim["indices"]).astype(np.int64).reshape(-1) if "indices" in prim
             else np.arange(len(verts)))
    if mode == 4:
        faces = index[: len(index) // 3 * 3].reshape(-1, 3)
    elif mode == 5:  # strip: every other triangle flipped to keep the winding
        k = np.arange(len(index) - 2)
        faces = np.stack([index[k], index[k + 1 + k % 2], index[k + 2 - k % 2]], axis=1)
    else:  # fan
        faces = np.stack([np.full(len(index) - 2, index[0]), index[1:-1], index[2:]], axis=1)
    return verts, faces


def _accessor(doc, buffers, index: int) -> np.ndarray:
    acc = doc["accessors"][index]
    if "sparse" in acc:
        raise MeshReadError("sparse glTF accessors are not supported; re-export without sparse data.")
    dtype = np.dtype(_COMPONENTS[acc["componentType"]]).newbyteorder("<")
    width, count = _WIDTH[acc["type"]], acc["count"]
    view = doc["bufferViews"][acc["bufferView"]]
    data = buffers[view["buffer"]]
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    stride = view.get("byteStride") or dtype.itemsize * width
    need = start + stride * (count - 1) + dtype.itemsize * width if count else start
    if need > len(data):
        raise MeshReadError(f"accessor {index} runs past the end of its buffer ({need} > {len(data)} bytes); "
                            "the file is truncated.")
    if stride == dtype.itemsize * width:
        return np.frombuffer(data, dtype, count * width, start).reshape(count, width).copy()
    # Interleaved: gather each element's bytes, then view them as numbers.
    raw = np.frombuffer(data, np.uint8, need - start, start)
    idx = np.arange(count)[:, None] * stride + np.arange(dtype.itemsize * width)[None, :]
    return np.ascontiguousarray(raw[idx]).view(dtype).reshape(count, width)
