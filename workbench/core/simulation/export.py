"""Write simulated frames: the skin as a mesh (head vertex order kept), the landmarks as CSV, a GLB animation."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from workbench.core.errors import InputError
from workbench.core.io.atomic import atomic_path
from workbench.core.io.meshio import write_mesh
from workbench.core.model.frames import apply_similarity, export_frame
from workbench.core.simulation.gltf import write_glb
from workbench.core.simulation.run import Animation

MESH_SUFFIXES = (".ply", ".obj", ".stl", ".off")


def write_skin(head, animation: Animation, path, frame: int = -1, *, export: str = "standard") -> Path:
    """The skin of one frame, same vertices and triangles (order included) as the head's skin; ``export``: the
    frame to write it in (core/model/frames.export_frame: "scan" or "standard")."""
    path = Path(path)
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise InputError(f"cannot write the skin as {path.name}: use one of {', '.join(MESH_SUFFIXES)}.")
    matrix, unit, mm_per_unit = export_frame(head, export)
    skin = head.skin.with_vertices(apply_similarity(matrix, animation.skin[frame]))
    skin.unit, skin.mm_per_unit = unit, mm_per_unit
    return write_mesh(skin, path)


def write_landmarks(head, animation: Animation, path, frame: int = -1, *, export: str = "standard") -> Path:
    """Skin and skull landmarks of one frame as CSV (name, layer, x, y, z; in ``export``'s frame and unit, see
    write_skin); mandible ones follow the jaw."""
    from workbench.core.io.landmark_formats import LandmarkFile, write_csv

    path = Path(path)
    if path.suffix.lower() != ".csv":
        raise InputError(f"landmarks are exported as CSV; {path.name} does not end in .csv.")
    moved = animation.head_at(head, frame)
    skin = moved.skin_landmark_positions()
    bone = moved.skull_landmark_positions()
    names = list(head.skin_landmarks.names) + list(head.skull_landmarks.names)
    pos = np.array([skin[n] for n in head.skin_landmarks.names] + [bone[n] for n in head.skull_landmarks.names])
    layers = ["skin"] * len(head.skin_landmarks.names) + ["skull"] * len(head.skull_landmarks.names)
    pos = apply_similarity(export_frame(head, export)[0], pos)
    with atomic_path(path) as tmp:
        write_csv(LandmarkFile(names, pos, layers), tmp)
    return path


def write_animation(head, animation: Animation, path) -> int:
    """The whole sequence as a GLB with one morph target per frame; returns the number of targets."""
    path = Path(path)
    if path.suffix.lower() != ".glb":
        raise InputError(f"animations are exported as glTF binary; {path.name} does not end in .glb.")
    return write_glb(path, head.skin.faces, animation.skin, animation.times, name="skin")
