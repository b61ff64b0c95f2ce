"""A simulated sequence as a glTF 2.0 binary (GLB): the rest skin plus one morph target per frame, and an
animation whose weights switch the targets on in turn (built by core/io/gltf.GlbBuilder, the one GLB writer)."""
from __future__ import annotations

import numpy as np

from workbench.core.errors import InputError
from workbench.core.io.gltf import GlbBuilder, read_gltf_arrays

MAX_TARGETS = 240          # more frames are subsampled evenly (viewers slow down with many targets)


def write_glb(path, faces: np.ndarray, frames: np.ndarray, times: np.ndarray, name: str = "skin") -> int:
    """Write ``frames`` (F, V, 3, mm) at ``times`` (F,) as morph targets of frame 0; returns targets written."""
    frames = np.asarray(frames, dtype=np.float64)
    times = np.asarray(times, dtype=np.float64)
    if frames.ndim != 3 or frames.shape[2] != 3 or len(frames) != len(times) or len(frames) < 1:
        raise InputError("an animation needs frames (F, V, 3) and one time per frame.")
    keep = np.arange(1, len(frames))
    if len(keep) > MAX_TARGETS:
        keep = np.unique(np.linspace(1, len(frames) - 1, MAX_TARGETS).round().astype(int))
    glb = GlbBuilder(generator="Head Shop simulate")
    # The mesh is kept in mm (the node scales it to glTF's metres), so the targets are the frames' mm offsets.
    node = glb.add_mesh(name, frames[0], faces, targets_mm=frames[keep],
                        target_names=[f"t={times[k]:.4f}s" for k in keep], in_metres=False)
    anim_times = np.concatenate([[times[0]], times[keep]])
    weights = np.zeros((len(anim_times), len(keep)), np.float32)
    weights[np.arange(1, len(anim_times)), np.arange(len(keep))] = 1.0
    glb.animate_weights(node, anim_times, weights, "simulation")
    glb.write(path)
    return len(keep)


def read_glb(path) -> dict:
    """Read back what ``write_glb`` wrote: base (V,3), faces (F,3), targets (T,V,3), times (T+1,), weights
    (T+1, T), and the glTF document (through core/io/gltf, the one glTF reader)."""
    doc, accessor = read_gltf_arrays(path)
    if "animations" not in doc or not doc.get("meshes"):
        raise InputError(f"{path} is not an animation written by Head Shop (no mesh or no animation).")

    def get(i):
        arr = accessor(i)
        return arr.reshape(-1) if arr.shape[1] == 1 else arr

    prim = doc["meshes"][0]["primitives"][0]
    sampler = doc["animations"][0]["samplers"][0]
    times = get(sampler["input"])
    return {"doc": doc, "base": get(prim["attributes"]["POSITION"]), "faces": get(prim["indices"]).reshape(-1, 3),
            "targets": np.array([get(t["POSITION"]) for t in prim["targets"]]), "times": times,
            "weights": get(sampler["output"]).reshape(len(times), -1)}
