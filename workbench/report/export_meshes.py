"""Mesh exports for other tools: OBJ (+ .mtl materials), PLY, STL per part, one GLB scene with named nodes,
and an age series as one GLB with a morph target per age. OBJ/PLY/STL in mm; GLB in metres (the glTF unit)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from workbench.core.errors import InputError
from workbench.core.io.atomic import atomic_open
from workbench.core.io.gltf import GlbBuilder
from workbench.core.model.head import PARTS

ALIASES = {"teeth": ("upper_teeth", "lower_teeth"), "all": PARTS}
# Same colours as the pictures (workbench.render.scene.COLOURS), kept here so exports need no VTK.
COLOURS = {"skin": (0.87, 0.70, 0.60), "skull": (0.92, 0.88, 0.78), "mandible": (0.90, 0.85, 0.74),
           "eyes": (0.94, 0.94, 0.92), "upper_teeth": (0.96, 0.94, 0.86), "lower_teeth": (0.96, 0.94, 0.86),
           "tongue": (0.78, 0.38, 0.40)}


def parse_parts(spec) -> tuple[str, ...]:
    """``skin,skull,teeth`` → head part names (``teeth`` = both rows, ``all`` = every part)."""
    items = spec.split(",") if isinstance(spec, str) else list(spec or ["all"])
    out: list[str] = []
    for item in (i.strip() for i in items if i.strip()):
        names = ALIASES.get(item, (item,))
        bad = [n for n in names if n not in PARTS]
        if bad:
            raise InputError(f"unknown head part {bad[0]!r}; parts are {', '.join(PARTS)}, teeth or all.")
        out += [n for n in names if n not in out]
    if not out:
        raise InputError("no head part chosen; give e.g. --parts skin,skull.")
    return tuple(out)


def _nonempty(head, parts) -> list[str]:
    return [p for p in parts if head.part(p).n_faces]


def write_obj_scene(head, path, parts=PARTS) -> list[Path]:
    """One OBJ with an object and material per part, and its .mtl beside it (both atomic)."""
    path = Path(path)
    mtl = path.with_suffix(".mtl")
    parts = _nonempty(head, parts)
    with atomic_open(mtl, "w", encoding="utf-8") as fh:
        fh.write("# Head Shop materials\n")
        for p in parts:
            r, g, b = COLOURS.get(p, (0.8, 0.8, 0.8))
            fh.write(f"newmtl {p}\nKa 0 0 0\nKd {r:.4f} {g:.4f} {b:.4f}\nKs 0.1 0.1 0.1\nNs 20\nd 1\nillum 2\n\n")
    with atomic_open(path, "w", encoding="utf-8") as fh:
        fh.write(f"# Head Shop head, units: mm, frame: x left, y up, z forward\nmtllib {mtl.name}\n")
        offset = 1
        for p in parts:
            mesh = head.part(p)
            fh.write(f"o {p}\ng {p}\nusemtl {p}\n")
            np.savetxt(fh, mesh.vertices, fmt="v %.6f %.6f %.6f")
            np.savetxt(fh, mesh.faces + offset, fmt="f %d %d %d")
            offset += mesh.n_vertices
    return [path, mtl]


def part_paths(path, parts) -> dict[str, Path]:
    """One file per part: the path itself for a single part, else ``stem-part.suffix``."""
    path = Path(path)
    if len(parts) == 1:
        return {parts[0]: path}
    return {p: path.with_name(f"{path.stem}-{p}{path.suffix}") for p in parts}


def write_part_files(head, path, parts=PARTS) -> list[Path]:
    """PLY or STL (by suffix), one file per part, in mm, through the core mesh writers."""
    from workbench.core.io.meshio import write_mesh

    out = []
    for part, target in part_paths(path, _nonempty(head, parts)).items():
        mesh = head.part(part).copy()
        mesh.name = part
        out.append(write_mesh(mesh, target))
    return out


def write_glb_scene(head, path, parts=PARTS) -> list[Path]:
    """One GLB scene: a node named after each part, each with its own coloured material."""
    glb = GlbBuilder()
    for p in _nonempty(head, parts):
        mesh = head.part(p)
        glb.add_mesh(p, mesh.vertices, mesh.faces, material=glb.material(p, COLOURS.get(p, (0.8, 0.8, 0.8))))
    glb.write(path)
    return [Path(path)]


def age_pairs(heads) -> list:
    """[(age, head)] from (age, head) pairs or plain heads (each then at its metadata age)."""
    return [(float(h[0]), h[1]) if isinstance(h, tuple) else (h.age, h) for h in heads]


def write_age_series_glb(heads: list, path, parts=("skin",), names=None) -> list[Path]:
    """``heads``: [(age, head)] or heads, the first is the base shape; every other age is one morph target."""
    heads = age_pairs(heads)
    if len(heads) < 2:
        raise InputError("an age series needs the current head and at least one aged head; age the case first.")
    base_age, base = heads[0]
    names = names or [f"age {a:g}" for a, _ in heads[1:]]
    glb = GlbBuilder()
    for p in _nonempty(base, parts):
        shapes = [h.part(p).vertices for _, h in heads[1:]]
        if any(s.shape != base.part(p).vertices.shape for s in shapes):
            raise InputError(f"the heads of the age series do not share the {p} topology; they must all derive "
                             "from one head.")
        node = glb.add_mesh(p, base.part(p).vertices, base.part(p).faces,
                            material=glb.material(p, COLOURS.get(p, (0.8, 0.8, 0.8))), targets_mm=shapes,
                            target_names=names)
        glb.doc["nodes"][node]["extras"] = {"base_age": base_age, "target_ages": [a for a, _ in heads[1:]]}
    glb.write(path)
    return [Path(path)]


def write_meshes(head, path, parts=PARTS) -> list[Path]:
    """By suffix: .obj (one file + .mtl), .ply / .stl (one file per part), .glb / .gltf (one scene)."""
    suffix = Path(path).suffix.lower()
    if suffix == ".obj":
        return write_obj_scene(head, path, parts)
    if suffix in (".ply", ".stl"):
        return write_part_files(head, path, parts)
    if suffix == ".glb":
        return write_glb_scene(head, path, parts)
    raise InputError(f"cannot export meshes as {Path(path).name}: use .obj, .ply, .stl or .glb.")
