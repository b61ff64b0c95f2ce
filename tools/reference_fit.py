"""Fit the OpenSim cranium and mandible inside the MakeHuman skin with the TPS warp (paper §5.2 item 2).

Skull landmarks (placed by rule on the bone) are warped onto the skin landmarks moved inward along the skin
normal by the adult female soft-tissue depth of each pair; the same warp carries every bone vertex.
"""
from __future__ import annotations

import numpy as np

from workbench.core.mesh import Mesh, closest_points
from workbench.core.warp import ThinPlateSpline

# Soft-tissue depth (mm) at each pair, adult female. Figures from ../shared/data/norms/soft_tissue_thickness.csv
# (Rhine 1983 normal-build female via Taylor 2001; Lebanese cephalometric subnasale), judgement where none.
DEPTHS = {
    "vertex": (5.5, "judgement: scalp over the vertex 5-6 mm"),
    "glabella": (4.5, "Rhine female glabella 4.5"),
    "nasion": (7.0, "Rhine female nasion 7.0"),
    "subspinale": (14.0, "judgement between Rhine mid-philtrum 10 and Lebanese subnasale 15.6"),
    "prosthion": (11.0, "Rhine female prosthion 11.0"),
    "supramentale": (10.0, "Rhine female supramentale 10.0"),
    "pogonion": (11.0, "judgement: Rhine female pogonion given as 13 is at the bony chin point; 11 keeps the "
                       "MakeHuman chin (its profile is shallow) over bone"),
    "menton": (8.0, "Rhine female menton 8.0"),
    "opisthocranion": (6.0, "judgement: occipital scalp 5-7 mm"),
    "euryon": (6.0, "judgement: parietal scalp and temporal fascia 5-7 mm"),
    "frontotemporale": (5.0, "judgement: between Rhine frontal eminence 4.0 and lateral orbit 11.5, on the thin "
                             "temporal line"),
    "orbitale": (6.25, "Rhine female suborbitale 6.25"),
    "porion": (10.0, "judgement: tragion lies about 10 mm lateral of the bony meatus (cartilaginous canal)"),
    "zygion": (7.0, "Rhine female zygion 7.0"),
    "gonion": (10.5, "Rhine female gonion 10.5"),
}


def depth_of(bone: str) -> float:
    return DEPTHS[bone.rsplit("_", 1)[0] if bone.endswith(("_r", "_l")) else bone][0]


def interpolated_normals(mesh: Mesh, points: np.ndarray) -> np.ndarray:
    tri, bary, _ = closest_points(mesh, points)
    n = np.einsum("nk,nkd->nd", bary, mesh.vertex_normals()[mesh.faces[tri]])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def thickness_targets(skin: Mesh, skin_lm: dict, pairs: dict) -> tuple[dict, dict]:
    """Bone landmark targets: skin landmark minus depth × outward normal; and the depth record for metadata."""
    names = list(pairs)
    s = np.array([skin_lm[pairs[b]] for b in names])
    n = interpolated_normals(skin, s)
    # Midline normals lie in the symmetry plane exactly.
    mid = np.abs(s[:, 0]) < 1e-6
    n[mid, 0] = 0.0
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    d = np.array([depth_of(b) for b in names])
    targets = dict(zip(names, s - d[:, None] * n))
    record = {b: {"skin": pairs[b], "depth_mm": float(depth_of(b)),
                  "source": DEPTHS[b.rsplit("_", 1)[0] if b.endswith(("_r", "_l")) else b][1]} for b in names}
    return targets, record


def fit_bones(bones: dict, bone_lm: dict, targets: dict, helpers: dict):
    """Warp the bones so their paired landmarks land on the targets; teeth: the MakeHuman helpers."""
    names = list(targets)
    warp = ThinPlateSpline(np.array([bone_lm[n] for n in names]), np.array([targets[n] for n in names]),
                           names=names)
    out = {k: m.with_vertices(warp.transform(m.vertices)) for k, m in bones.items()}
    out["upper_teeth"] = helpers["upper_teeth"]
    out["lower_teeth"] = helpers["lower_teeth"]
    return out, warp


def _drop_faces(mesh: Mesh, drop: np.ndarray) -> Mesh:
    """The mesh without the given faces, unused vertices removed."""
    faces = mesh.faces[~drop]
    used, inv = np.unique(faces, return_inverse=True)
    return Mesh(mesh.vertices[used], inv.reshape(faces.shape), mesh.name)


def remove_bone_teeth(fitted: dict, bone_pos: dict, margin: float = 3.0) -> dict:
    """One dentition: the MakeHuman teeth stay (they fit the MakeHuman lips, tongue and mouth), the OpenSim
    crowns go. Crowns are the bone faces on the occlusal side of the alveolar crest inside the MakeHuman
    dental arch (+ margin): below prosthion's height on the cranium; above the lower crest on the mandible
    (the lower incisal edge minus LOWER_INCISOR_CROWN)."""
    from workbench.core.reference_skull import LOWER_INCISOR_CROWN

    out = dict(fitted)
    for part, teeth, sign, level in (
            ("skull", "upper_teeth", -1.0, bone_pos["prosthion"][1]),
            ("mandible", "lower_teeth", 1.0, None)):
        mesh, arch = fitted[part], fitted[teeth].vertices
        v = mesh.vertices
        if level is None:
            front = (np.abs(v[:, 0]) < 5) & (v[:, 2] > bone_pos["pogonion"][2] - 15)
            level = v[front, 1].max() - LOWER_INCISOR_CROWN
        half = np.abs(arch[:, 0]).max() + margin
        in_arch = (np.abs(v[:, 0]) < half) & (v[:, 2] > arch[:, 2].min() - margin)
        crown = in_arch & (sign * (v[:, 1] - level) > 0)
        out[part] = _drop_faces(mesh, crown[mesh.faces].all(axis=1))
    return out
