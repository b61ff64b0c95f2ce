"""glTF 2.0 reading (.gltf with .bin files or data: URIs, and binary .glb), plain or KHR_draco_mesh_compression,
and the one GLB writer (:class:`GlbBuilder`: named nodes, coloured materials, morph targets, weight animations).

Reading: every mesh primitive of the default scene is placed by its node's world transform and all are joined into
one Mesh, in the file's units (glTF's are metres).
"""
from __future__ import annotations

import json
import struct
from collections.abc import Callable
from pathlib import Path

import numpy as np

from workbench.core.errors import MeshReadError
from workbench.core.geometry.mesh import Mesh
from workbench.core.io.atomic import atomic_open

_COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
MM_PER_M = 1000.0
FLOAT, UINT = 5126, 5125
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963


def read_gltf(path) -> Mesh:
    """glTF 2.0 (.gltf with .bin/data URIs, or .glb), plain or KHR_draco_mesh_compression; node transforms applied."""
    path = Path(path)
    doc, binary = _gltf_document(path)
    buffers = [_gltf_buffer(path, doc, i, b, binary) for i, b in enumerate(doc.get("buffers", []))]
    parts_v, parts_f, offset = [], [], 0
    for mesh_index, matrix in _gltf_instances(doc):
        for prim in _item(doc, "meshes", mesh_index, path).get("primitives", []):
            verts, faces = _gltf_primitive(doc, buffers, prim, path)
            parts_v.append(verts @ matrix[:3, :3].T + matrix[:3, 3])
            parts_f.append(faces + offset)
            offset += len(verts)
    if not parts_v:
        raise MeshReadError(f"{path} contains no mesh primitives.")
    name = doc["meshes"][0].get("name", "") if doc.get("meshes") else ""
    return Mesh(np.vstack(parts_v), np.vstack(parts_f), name or path.stem)


def read_gltf_arrays(path) -> tuple[dict, Callable[[int], np.ndarray]]:
    """(the glTF document (JSON as dicts), ``accessor(index)`` -> (count, width) array) of a .glb or .gltf file:
    everything :class:`GlbBuilder` writes (morph targets, animation keys) read back, checked as ``read_gltf``
    checks it."""
    path = Path(path)
    doc, binary = _gltf_document(path)
    buffers = [_gltf_buffer(path, doc, i, b, binary) for i, b in enumerate(doc.get("buffers", []))]
    return doc, lambda index: _accessor(doc, buffers, index, path)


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
    import binascii
    from urllib.parse import unquote, urlparse

    if not isinstance(buf, dict):
        raise MeshReadError(f"{path}: buffer {index} is not a JSON object; the file is damaged.")
    uri = buf.get("uri")
    if uri is None:
        if binary is None:
            raise MeshReadError(f"{path}: buffer {index} refers to a GLB binary chunk that is missing.")
        return _sized(path, index, buf, binary)
    if not isinstance(uri, str):
        raise MeshReadError(f"{path}: buffer {index} has a uri that is not text; the file is damaged.")
    if uri.startswith("data:"):
        head, comma, payload = uri.partition(",")
        if not comma or not head.endswith(";base64"):
            raise MeshReadError(f"{path}: buffer {index} is a data: URI that is not base64; the file is damaged.")
        try:
            return _sized(path, index, buf, base64.b64decode(payload, validate=True))
        except binascii.Error as exc:
            raise MeshReadError(f"{path}: buffer {index} has damaged base64 data ({exc}).") from None
    # A buffer file must lie in the .gltf's own folder (or below it): a URI may not reach elsewhere on the disk.
    name = unquote(uri)
    if urlparse(uri).scheme or name.startswith(("/", "\\")) or ":" in name:
        raise MeshReadError(f"{path}: buffer {index} points to {uri[:200]!r}, outside the file's folder; only "
                            "buffer files beside the .gltf are read.")
    folder = path.parent.resolve()
    external = (folder / name).resolve()
    if not external.is_relative_to(folder):
        raise MeshReadError(f"{path}: buffer {index} points to {uri[:200]!r}, outside the file's folder "
                            f"{folder}; refused (only buffer files beside the .gltf are read).")
    if not external.is_file():
        raise MeshReadError(f"{path}: buffer file {external} is missing; keep it beside the .gltf.")
    return _sized(path, index, buf, external.read_bytes())


def _sized(path: Path, index: int, buf: dict, data: bytes) -> bytes:
    """The buffer's bytes, refused when shorter than the byteLength it declares (a cut file)."""
    length = buf.get("byteLength", len(data))
    if not isinstance(length, int) or isinstance(length, bool) or length < 0:
        raise MeshReadError(f"{path}: buffer {index} declares byteLength {str(length)[:40]}; the file is damaged.")
    if length > len(data):
        raise MeshReadError(f"{path}: buffer {index} declares {length} bytes but holds {len(data)}; it is "
                            "truncated.")
    return data


def _gltf_instances(doc):
    """(mesh index, 4×4 world matrix) for every node of the default scene that carries a mesh."""
    nodes = doc.get("nodes", [])
    scenes = doc.get("scenes", [])
    roots = scenes[doc.get("scene", 0)].get("nodes", []) if scenes else range(len(nodes))
    stack = [(i, np.eye(4)) for i in roots]
    seen = set()
    while stack:
        i, parent = stack.pop()
        if not isinstance(i, int) or isinstance(i, bool) or not 0 <= i < len(nodes):
            raise MeshReadError(f"a node index {str(i)[:20]} does not exist ({len(nodes)} nodes); the file is "
                                "damaged.")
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

        blob = _view_bytes(doc, buffers, draco["bufferView"], path)
        decoded = DracoPy.decode(bytes(blob))
        verts = np.asarray(decoded.points, dtype=np.float64).reshape(-1, 3)
        faces = np.asarray(getattr(decoded, "faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
        return verts, faces
    verts = _accessor(doc, buffers, prim["attributes"]["POSITION"], path).astype(np.float64).reshape(-1, 3)
    index = (_accessor(doc, buffers, prim["indices"], path).astype(np.int64).reshape(-1) if "indices" in prim
             else np.arange(len(verts)))
    if mode == 4:
        faces = index[: len(index) // 3 * 3].reshape(-1, 3)
    elif mode == 5:  # strip: every other triangle flipped to keep the winding
        k = np.arange(len(index) - 2)
        faces = np.stack([index[k], index[k + 1 + k % 2], index[k + 2 - k % 2]], axis=1)
    else:  # fan
        faces = np.stack([np.full(len(index) - 2, index[0]), index[1:-1], index[2:]], axis=1)
    return verts, faces


def _count(value, what: str, path, minimum: int = 0) -> int:
    """A non-negative integer read from the glTF JSON (offsets, lengths, counts, indices), else refused."""
    if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
        raise MeshReadError(f"{path}: {what} is {str(value)[:40]}, not an integer of at least {minimum}; the file "
                            "is damaged.")
    return value


def _item(doc, key: str, index, path) -> dict:
    items = doc.get(key)
    i = _count(index, f"a {key} index", path)
    if not isinstance(items, list) or i >= len(items) or not isinstance(items[i], dict):
        raise MeshReadError(f"{path}: {key} {i} does not exist; the file is damaged.")
    return items[i]


def _view_bytes(doc, buffers, index, path) -> memoryview:
    """The bytes of a bufferView, its offset and length checked against its buffer."""
    view = _item(doc, "bufferViews", index, path)
    b = _count(view.get("buffer"), f"bufferView {index}'s buffer", path)
    if b >= len(buffers):
        raise MeshReadError(f"{path}: bufferView {index} refers to buffer {b}, which does not exist.")
    start = _count(view.get("byteOffset", 0), f"bufferView {index}'s byteOffset", path)
    length = _count(view.get("byteLength"), f"bufferView {index}'s byteLength", path)
    if start + length > len(buffers[b]):
        raise MeshReadError(f"{path}: bufferView {index} runs past the end of buffer {b} ({start + length} > "
                            f"{len(buffers[b])} bytes); the file is truncated.")
    return memoryview(buffers[b])[start:start + length]


def _accessor(doc, buffers, index, path) -> np.ndarray:
    acc = _item(doc, "accessors", index, path)
    if "sparse" in acc:
        raise MeshReadError(f"{path}: sparse glTF accessors are not supported; re-export without sparse data.")
    if acc.get("componentType") not in _COMPONENTS or acc.get("type") not in _WIDTH:
        raise MeshReadError(f"{path}: accessor {index} has componentType {str(acc.get('componentType'))[:20]} and "
                            f"type {str(acc.get('type'))[:20]}; the file is damaged or uses a kind Head Shop does "
                            "not read.")
    if "bufferView" not in acc:
        raise MeshReadError(f"{path}: accessor {index} has no bufferView (all zeros); nothing to read.")
    dtype = np.dtype(_COMPONENTS[acc["componentType"]]).newbyteorder("<")
    width, count = _WIDTH[acc["type"]], _count(acc.get("count"), f"accessor {index}'s count", path)
    start = _count(acc.get("byteOffset", 0), f"accessor {index}'s byteOffset", path)
    view = _item(doc, "bufferViews", acc["bufferView"], path)
    data = _view_bytes(doc, buffers, acc["bufferView"], path)
    element = dtype.itemsize * width
    stride = _count(view.get("byteStride") or element, f"bufferView {acc['bufferView']}'s byteStride", path,
                    minimum=element)
    need = start + stride * (count - 1) + element if count else start
    if need > len(data):
        raise MeshReadError(f"{path}: accessor {index} runs past the end of its bufferView ({need} > {len(data)} "
                            "bytes); the file is truncated or damaged.")
    if stride == element:
        return np.frombuffer(data, dtype, count * width, start).reshape(count, width).copy()
    # Interleaved: gather each element's bytes, then view them as numbers.
    raw = np.frombuffer(data, np.uint8, need - start, start)
    idx = np.arange(count)[:, None] * stride + np.arange(element)[None, :]
    return np.ascontiguousarray(raw[idx]).view(dtype).reshape(count, width)


class GlbBuilder:
    """A glTF 2.0 binary (GLB) put together node by node, written by the spec
    (https://registry.khronos.org/glTF/specs/2.0/glTF-2.0.html): one BIN chunk, float32 positions with the min/max
    the spec requires, uint32 indices. trimesh writes plain scenes but not morph targets; this writes both.
    """

    def __init__(self, generator: str = "Head Shop"):
        self.doc: dict = {"asset": {"version": "2.0", "generator": generator}, "scene": 0, "scenes": [{"nodes": []}],
                          "nodes": [], "meshes": [], "materials": [], "accessors": [], "bufferViews": [],
                          "buffers": []}
        self.blob = bytearray()

    def _view(self, data: bytes, target: int | None) -> int:
        while len(self.blob) % 4:
            self.blob.append(0)
        view = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        self.doc["bufferViews"].append(view)
        self.blob.extend(data)
        return len(self.doc["bufferViews"]) - 1

    def _accessor(self, array: np.ndarray, kind: str, target: int | None, bounds: bool) -> int:
        """An accessor over ``array`` (float32 or uint32; (N, 3) for VEC3, flat for SCALAR)."""
        comp = FLOAT if array.dtype == np.float32 else UINT
        count = int(len(array) if kind == "VEC3" else array.size)
        acc = {"bufferView": self._view(np.ascontiguousarray(array).tobytes(), target), "componentType": comp,
               "count": count, "type": kind}
        if bounds:
            flat = array.reshape(count, -1)
            acc["min"] = flat.min(axis=0).tolist()
            acc["max"] = flat.max(axis=0).tolist()
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def material(self, name: str, rgb) -> int:
        """A double-sided, non-metallic material of colour ``rgb`` (3 floats 0..1); returns its index."""
        self.doc["materials"].append({"name": name, "pbrMetallicRoughness": {
            "baseColorFactor": [float(c) for c in rgb] + [1.0], "metallicFactor": 0.0, "roughnessFactor": 0.7},
            "doubleSided": True})
        return len(self.doc["materials"]) - 1

    def add_mesh(self, name: str, vertices_mm: np.ndarray, faces: np.ndarray, *, material: int | None = None,
                 targets_mm: list | np.ndarray | None = None, target_names: list | None = None,
                 in_metres: bool = True) -> int:
        """A node ``name`` with one triangle primitive; returns the node's index.

        ``vertices_mm`` (V, 3) and ``faces`` (F, 3); ``targets_mm``: absolute vertex positions (V, 3) per morph
        target (stored as displacements from the base, glTF 2.0 §3.7.2.2). ``in_metres``: positions stored in
        metres (the glTF unit); else stored in mm under a node scale of 0.001, so a reader of the raw accessors
        gets the mm values unrounded.
        """
        vertices_mm = np.asarray(vertices_mm, dtype=np.float64)
        unit = MM_PER_M if in_metres else 1.0
        v = (vertices_mm / unit).astype(np.float32)
        prim: dict = {"attributes": {"POSITION": self._accessor(v, "VEC3", ARRAY_BUFFER, True)},
                "indices": self._accessor(np.asarray(faces, dtype=np.uint32).reshape(-1), "SCALAR",
                                          ELEMENT_ARRAY_BUFFER, False), "mode": 4}
        if material is not None:
            prim["material"] = material
        mesh: dict = {"name": name, "primitives": [prim]}
        if targets_mm is not None:
            prim["targets"] = [{"POSITION": self._accessor(
                ((np.asarray(t, dtype=np.float64) - vertices_mm) / unit).astype(np.float32), "VEC3",
                ARRAY_BUFFER, True)} for t in targets_mm]
            mesh["weights"] = [0.0] * len(prim["targets"])
            mesh["extras"] = {"targetNames": list(target_names or [])}
        self.doc["meshes"].append(mesh)
        node: dict = {"name": name, "mesh": len(self.doc["meshes"]) - 1}
        if not in_metres:
            node["scale"] = [1.0 / MM_PER_M] * 3
        self.doc["nodes"].append(node)
        self.doc["scenes"][0]["nodes"].append(len(self.doc["nodes"]) - 1)
        return len(self.doc["nodes"]) - 1

    def animate_weights(self, node: int, times_s: np.ndarray, weights: np.ndarray, name: str) -> int:
        """An animation of ``node``'s morph weights: ``weights`` (T, targets) at ``times_s`` (T,), linear between
        keys; returns the animation's index."""
        t_acc = self._accessor(np.asarray(times_s, dtype=np.float32), "SCALAR", None, True)
        w_acc = self._accessor(np.asarray(weights, dtype=np.float32).reshape(-1), "SCALAR", None, False)
        self.doc.setdefault("animations", []).append(
            {"name": name, "samplers": [{"input": t_acc, "output": w_acc, "interpolation": "LINEAR"}],
             "channels": [{"sampler": 0, "target": {"node": node, "path": "weights"}}]})
        return len(self.doc["animations"]) - 1

    def to_bytes(self) -> bytes:
        """The GLB file: header, JSON chunk (space-padded), BIN chunk (zero-padded)."""
        while len(self.blob) % 4:
            self.blob.append(0)
        doc = dict(self.doc)
        doc["buffers"] = [{"byteLength": len(self.blob)}]
        if not doc["materials"]:
            doc.pop("materials")
        text = json.dumps(doc, separators=(",", ":")).encode()
        text += b" " * (-len(text) % 4)
        total = 12 + 8 + len(text) + 8 + len(self.blob)
        return (struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<I4s", len(text), b"JSON") + text
                + struct.pack("<I4s", len(self.blob), b"BIN\0") + bytes(self.blob))

    def write(self, path) -> Path:
        """Write the GLB to ``path`` atomically (a temporary file, then renamed)."""
        with atomic_open(path, "wb") as fh:
            fh.write(self.to_bytes())
        return Path(path)
