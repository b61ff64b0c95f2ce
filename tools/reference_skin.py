"""The reference skin, eyes, teeth and tongue from the MakeHuman hm08 base mesh, in the standard frame."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from reference_sources import (
    DM_TO_MM,
    FACEUNITS,
    LIPS_MASK,
    MPFB,
    BaseMesh,
    Source,
    read_base_mesh,
    read_bone_weights,
    read_mirror,
    read_target,
    read_texture_mask,
    target_vertices,
)

from workbench.core.geometry.mesh import Mesh

MACRO = MPFB + "targets/macrodetails/"
RACES = ("african", "asian", "caucasian")
NECK_BELOW_GN = 25.0     # mm: the skin is cut this far below gnathion (a short neck, the jaw line complete)
HELPERS = {"eye_r": "helper-r-eye", "eye_l": "helper-l-eye", "upper_teeth": "helper-upper-teeth",
           "lower_teeth": "helper-lower-teeth", "tongue": "helper-tongue"}
# Feature regions: vertices a MakeHuman translation target moves (almost) rigidly, and the fraction used.
REGION_TARGETS = {
    "ear": (["targets/ears/r-ear-trans-up.target.gz", "targets/ears/l-ear-trans-up.target.gz"], 0.99),
    "nose": (["targets/nose/nose-trans-up.target.gz"], 0.99),
    # The auricle proper: what the ear-wing (protrusion) and lobe targets move at all.
    "auricle": (["targets/ears/r-ear-wing-incr.target.gz", "targets/ears/l-ear-wing-incr.target.gz",
                 "targets/ears/r-ear-lobe-incr.target.gz", "targets/ears/l-ear-lobe-incr.target.gz"], 0.05),
}
MOUTH_WIDTH_TARGET = "targets/mouth/mouth-scale-horiz-incr.target.gz"


@dataclass
class MakeHumanHead:
    vertices: np.ndarray          # all base-mesh vertices, mm, symmetric, standard frame
    base: BaseMesh
    mirror: np.ndarray
    regions: dict                 # name -> base vertex indices
    mouth_width: np.ndarray       # (V, 3) offsets of the mouth-width target, mm
    lips: np.ndarray              # (V,) 0..1: MPFB's lips texture mask (the red lips) at each vertex
    faceunits: dict               # ARKit-style expression name -> (V, 3) offsets, mm (faceunits01, CC0)
    jaw_weight: np.ndarray        # (V,) skinning weight of the default rig's jaw bone
    frame: np.ndarray = field(default_factory=lambda: np.eye(3))   # rotation from MakeHuman's axes to these


def sex_targets(sex: str) -> list[str]:
    """The macrodetail targets that make a young (25-year-old) adult of ``sex`` from the neutral base mesh.

    MakeHuman's base mesh is the 50/50 blend; a fully female (male) young adult adds the three ethnic
    ``{race}-{sex}-young`` targets with weight 1/3 each (the 'universal' young targets are empty).
    """
    word = {"f": "female", "m": "male"}[sex]
    return [f"{MACRO}{race}-{word}-young.target.gz" for race in RACES]


def load_makehuman(src: Source, sex: str) -> MakeHumanHead:
    base = read_base_mesh(src)
    n = len(base.vertices)
    v = base.vertices.copy()
    for member in sex_targets(sex):
        v += read_target(src, member, n) / len(RACES)
    mirror = read_mirror(src, n)
    # Exact left-right symmetry: average every vertex with the mirror image of its partner.
    v = 0.5 * (v + v[mirror] * np.array([-1.0, 1.0, 1.0]))
    regions = {k: target_vertices(src, [MPFB + m for m in members], n, frac)
               for k, (members, frac) in REGION_TARGETS.items()}
    width = read_target(src, MPFB + MOUTH_WIDTH_TARGET, n) * DM_TO_MM
    lips = read_texture_mask(src, LIPS_MASK, n)
    lips = 0.5 * (lips + lips[mirror])                     # symmetric, like the shape
    units = {m[len(FACEUNITS):-len(".target")]: read_target(src, m, n) * DM_TO_MM
             for m in src.names(FACEUNITS) if m.endswith(".target")}
    jaw = read_bone_weights(src, "jaw", n)
    jaw = 0.5 * (jaw + jaw[mirror])                        # symmetric, like the shape
    return MakeHumanHead(v * DM_TO_MM, base, mirror, regions, width, lips, units, jaw)


def quads_to_triangles(vertices: np.ndarray, quads: np.ndarray) -> np.ndarray:
    """Split each quad along its shorter diagonal (keeps the feature-following edge loops, avoids slivers)."""
    d02 = np.linalg.norm(vertices[quads[:, 0]] - vertices[quads[:, 2]], axis=1)
    d13 = np.linalg.norm(vertices[quads[:, 1]] - vertices[quads[:, 3]], axis=1)
    a = np.stack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]], axis=1)
    b = np.stack([quads[:, [0, 1, 3]], quads[:, [1, 2, 3]]], axis=1)
    return np.where((d02 <= d13 + 1e-9)[:, None, None], a, b).reshape(-1, 3)


def submesh(vertices: np.ndarray, quads: np.ndarray, name: str) -> tuple[Mesh, np.ndarray]:
    """Mesh of the given quads with compact vertex numbering, and the base index of each vertex."""
    ids, inv = np.unique(quads, return_inverse=True)
    local = inv.reshape(quads.shape)
    return Mesh(vertices[ids], quads_to_triangles(vertices[ids], local), name), ids


def rotation_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def neck_axis(mh: MakeHumanHead) -> np.ndarray:
    """Unit vector up the neck: from the MakeHuman neck joint to the head joint (their rig cubes)."""
    a, b = (mh.vertices[np.unique(mh.base.group_quads(g))].mean(0) for g in ("joint-neck", "joint-head"))
    axis = (b - a) * np.array([0.0, 1.0, 1.0])
    return axis / np.linalg.norm(axis)


def _edge_quads(quads: np.ndarray) -> dict:
    """Sorted edge (a, b) -> indices of the quads that have it."""
    out: dict = {}
    for q, quad in enumerate(quads):
        for k in range(4):
            a, b = int(quad[k]), int(quad[(k + 1) % 4])
            out.setdefault((min(a, b), max(a, b)), []).append(q)
    return out


def neck_ring(vertices: np.ndarray, quads: np.ndarray, axis: np.ndarray, seed: int) -> tuple[list, set]:
    """The ring of quads around the neck through quad ``seed``: walk across the quads' side edges (those
    running along the neck axis) until back at the seed. Returns (ring quads, their lower edges)."""
    edges = _edge_quads(quads)

    def sides(q):
        quad = quads[q]
        e = [(int(quad[k]), int(quad[(k + 1) % 4])) for k in range(4)]
        along = [abs(np.dot(vertices[b] - vertices[a], axis)) / np.linalg.norm(vertices[b] - vertices[a])
                 for a, b in e]
        return e, along

    ring, lower = [seed], set()
    e, along = sides(seed)
    k = int(np.argmax([along[0] + along[2], along[1] + along[3]]))   # the pair of edges along the axis
    came = e[k + 2]
    q = seed
    for _ in range(len(quads)):
        e, _ = sides(q)
        i = [tuple(sorted(x)) for x in e].index(tuple(sorted(came)))
        nxt = e[(i + 2) % 4]                                            # the opposite side edge
        h = [np.dot(vertices[list(x)].mean(0), axis) for x in (e[(i + 1) % 4], e[(i + 3) % 4])]
        low = e[(i + 1) % 4] if h[0] < h[1] else e[(i + 3) % 4]
        lower.add(tuple(sorted(low)))
        others = [o for o in edges[tuple(sorted(nxt))] if o != q]
        if not others:
            raise RuntimeError("the neck ring ran into an open edge")
        q, came = others[0], nxt
        if q == seed:
            return ring, lower
        ring.append(q)
    raise RuntimeError("the neck ring did not close")


def head_skin(mh: MakeHumanHead, y_cut: float) -> tuple[Mesh, np.ndarray]:
    """Head and neck, cut cleanly along one of the neck's own edge rings: the ring of quads through the front
    of the neck at height y_cut, walked around the neck; everything above its lower edges is kept."""
    quads = mh.base.group_quads("body")
    v = mh.vertices
    axis = neck_axis(mh)
    centres = v[quads].mean(axis=1)
    # Seed: the most anterior midline quad at that height (below the chin, that is the front of the neck).
    front = np.flatnonzero((np.abs(centres[:, 0]) < 8.0) & (np.abs(centres[:, 1] - y_cut) < 6.0))
    if not len(front):
        raise RuntimeError(f"no neck quads at height {y_cut:.1f} mm")
    seed = int(front[np.argmax(centres[front, 2])])
    ring, lower = neck_ring(v, quads, axis, seed)
    edges = _edge_quads(quads)
    # Flood from the top of the head over shared edges, never crossing the ring's lower edges.
    top = int(np.argmax(centres[:, 1]))
    keep = np.zeros(len(quads), bool)
    keep[top] = True
    stack = [top]
    while stack:
        q = stack.pop()
        quad = quads[q]
        for k in range(4):
            e = (min(int(quad[k]), int(quad[(k + 1) % 4])), max(int(quad[k]), int(quad[(k + 1) % 4])))
            if e in lower:
                continue
            for o in edges[e]:
                if not keep[o]:
                    keep[o] = True
                    stack.append(o)
    if keep.mean() > 0.6:
        raise RuntimeError("the neck ring does not separate the head from the body")
    mesh, ids = submesh(v, quads[keep], "skin")
    mesh.vertex_data["hm08_index"] = ids
    return mesh, ids


def helper_meshes(mh: MakeHumanHead) -> dict:
    """Eyes (both, side 0 = right, 1 = left), teeth and tongue from the helper groups."""
    out = {}
    for key, group in HELPERS.items():
        mesh, ids = submesh(mh.vertices, mh.base.group_quads(group), key)
        mesh.vertex_data["hm08_index"] = ids
        out[key] = mesh
    r, l = out.pop("eye_r"), out.pop("eye_l")
    eyes = Mesh(np.vstack([r.vertices, l.vertices]), np.vstack([r.faces, l.faces + len(r.vertices)]), "eyes",
                {"side": np.r_[np.zeros(len(r.vertices), np.int64), np.ones(len(l.vertices), np.int64)],
                 "hm08_index": np.r_[r.vertex_data["hm08_index"], l.vertex_data["hm08_index"]]})
    out["eyes"] = eyes
    return out


def region_masks(mh: MakeHumanHead, skin_ids: np.ndarray) -> dict:
    """Boolean masks over the skin vertices for the feature regions, plus the mouth-width offsets."""
    masks = {k: np.isin(skin_ids, ids) for k, ids in mh.regions.items()}
    masks["mouth_width"] = mh.mouth_width[skin_ids]
    masks["lips"] = mh.lips[skin_ids]
    return masks


def apply_frame(mh: MakeHumanHead, rotation: np.ndarray, origin: np.ndarray) -> None:
    """Move every base vertex (and target offsets) into the frame p' = R (p − origin)."""
    mh.vertices = (mh.vertices - origin) @ rotation.T
    mh.frame = rotation @ mh.frame
    mh.mouth_width = mh.mouth_width @ rotation.T
    mh.faceunits = {k: d @ rotation.T for k, d in mh.faceunits.items()}
