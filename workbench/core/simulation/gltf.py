"""A simulated sequence as a glTF 2.0 binary (GLB): the rest skin plus one morph target per frame, and an
animation whose weights switch the targets on in turn (written by hand to the glTF 2.0 specification)."""
from __future__ import annotations

import json
import struct

import numpy as np

from workbench.core.errors import InputError
from workbench.core.io.atomic import atomic_open

MAX_TARGETS = 240          # more frames are subsampled evenly (viewers slow down with many targets)
_FLOAT, _UINT = 5126, 5125
_ARRAY, _ELEMENTS = 34962, 34963


def _pad(data: bytes, fill: bytes = b"\0") -> bytes:
    return data + fill * (-len(data) % 4)


def write_glb(path, faces: np.ndarray, frames: np.ndarray, times: np.ndarray, name: str = "skin") -> int:
    """Write ``frames`` (F, V, 3, mm) at ``times`` (F,) as morph targets of frame 0; returns targets written."""
    frames = np.asarray(frames, dtype=np.float64)
    times = np.asarray(times, dtype=np.float64)
    if frames.ndim != 3 or frames.shape[2] != 3 or len(frames) != len(times) or len(frames) < 1:
        raise InputError("an animation needs frames (F, V, 3) and one time per frame.")
    keep = np.arange(1, len(frames))
    if len(keep) > MAX_TARGETS:
        keep = np.unique(np.linspace(1, len(frames) - 1, MAX_TARGETS).round().astype(int))
    base = frames[0].astype(np.float32)
    blobs, views, accessors = [], [], []

    def add(array: np.ndarray, comp: int, kind: str, target: int | None, minmax: bool = False) -> int:
        data = np.ascontiguousarray(array).tobytes()
        offset = sum(len(b) for b in blobs)
        blobs.append(_pad(data))
        view = {"buffer": 0, "byteOffset": offset, "byteLength": len(data)}
        if target:
            view["target"] = target
        views.append(view)
        acc = {"bufferView": len(views) - 1, "componentType": comp,
               "count": int(len(array) if kind != "SCALAR" else array.size), "type": kind}
        if minmax:
            flat = array.reshape(len(array), -1) if kind != "SCALAR" else array.reshape(-1, 1)
            acc["min"] = [float(v) for v in flat.min(0)]
            acc["max"] = [float(v) for v in flat.max(0)]
        accessors.append(acc)
        return len(accessors) - 1

    pos = add(base, _FLOAT, "VEC3", _ARRAY, minmax=True)
    idx = add(np.asarray(faces, dtype=np.uint32).reshape(-1), _UINT, "SCALAR", _ELEMENTS)
    targets = [{"POSITION": add((frames[k] - frames[0]).astype(np.float32), _FLOAT, "VEC3", _ARRAY, True)}
               for k in keep]
    anim_times = np.concatenate([[times[0]], times[keep]]).astype(np.float32)
    weights = np.zeros((len(anim_times), len(keep)), np.float32)
    weights[np.arange(1, len(anim_times)), np.arange(len(keep))] = 1.0
    t_acc = add(anim_times, _FLOAT, "SCALAR", None, minmax=True)
    w_acc = add(weights.reshape(-1), _FLOAT, "SCALAR", None)
    doc = {
        "asset": {"version": "2.0", "generator": "Head Shop simulate"},
        "scene": 0, "scenes": [{"nodes": [0]}],
        # The mesh is in mm; the node scales it to glTF's metres.
        "nodes": [{"mesh": 0, "name": name, "scale": [0.001, 0.001, 0.001]}],
        "meshes": [{"name": name, "primitives": [{"attributes": {"POSITION": pos}, "indices": idx,
                                                  "targets": targets, "mode": 4}],
                    "weights": [0.0] * len(keep),
                    "extras": {"targetNames": [f"t={times[k]:.4f}s" for k in keep]}}],
        "animations": [{"name": "simulation", "samplers": [{"input": t_acc, "output": w_acc,
                                                            "interpolation": "LINEAR"}],
                        "channels": [{"sampler": 0, "target": {"node": 0, "path": "weights"}}]}],
        "buffers": [{"byteLength": sum(len(b) for b in blobs)}],
        "bufferViews": views, "accessors": accessors,
    }
    js = _pad(json.dumps(doc, separators=(",", ":")).encode(), b" ")
    binary = b"".join(blobs)
    total = 12 + 8 + len(js) + 8 + len(binary)
    with atomic_open(path, "wb") as fh:
        fh.write(struct.pack("<4sII", b"glTF", 2, total))
        fh.write(struct.pack("<I4s", len(js), b"JSON") + js)
        fh.write(struct.pack("<I4s", len(binary), b"BIN\0") + binary)
    return len(keep)


def read_glb(path) -> dict:
    """Read back what ``write_glb`` wrote: base (V,3), faces (F,3), targets (T,V,3), times (T+1,), weights."""
    raw = open(path, "rb").read()
    magic, version, total = struct.unpack_from("<4sII", raw, 0)
    if magic != b"glTF" or version != 2 or total != len(raw):
        raise InputError(f"{path} is not a glTF 2.0 binary (GLB) file.")
    jlen, = struct.unpack_from("<I", raw, 12)
    doc = json.loads(raw[20:20 + jlen])
    blen, = struct.unpack_from("<I", raw, 20 + jlen)
    binary = raw[28 + jlen:28 + jlen + blen]

    def get(i):
        acc = doc["accessors"][i]
        view = doc["bufferViews"][acc["bufferView"]]
        dtype = np.float32 if acc["componentType"] == _FLOAT else np.uint32
        width = {"SCALAR": 1, "VEC3": 3}[acc["type"]]
        arr = np.frombuffer(binary, dtype, acc["count"] * width, view["byteOffset"])
        return arr.reshape(-1, 3) if width == 3 else arr

    prim = doc["meshes"][0]["primitives"][0]
    sampler = doc["animations"][0]["samplers"][0]
    times = get(sampler["input"])
    return {"doc": doc, "base": get(prim["attributes"]["POSITION"]), "faces": get(prim["indices"]).reshape(-1, 3),
            "targets": np.array([get(t["POSITION"]) for t in prim["targets"]]), "times": times,
            "weights": get(sampler["output"]).reshape(len(times), -1)}
