"""Bone under the skin: what a viewer of an aged head would notice first (issue 15).

The warp carries the skull and mandible with the skin, and the age prior reshapes the skin between the
landmarks (a child's low nasal bridge, flatter nose, small mouth): where the skin moves in further than the bone
under it, bone would show. ``keep_bone_under_skin`` pushes such bone back, ``CLEARANCE_MM`` under the skin
along its normal, its neighbours following smoothly; ``bone_through_skin`` counts what is left outside.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from workbench.core.model.dentition import with_permanent_teeth
from workbench.core.reference.surface_probe import signed_offsets

GUM_MM = 8.0         # alveolar bone this near the teeth borders the mouth (no gums on the mesh; as the reference test)
CLEARANCE_MM = 1.0   # bone pushed back stays this far under the skin
SPREAD_STEPS = 6     # umbrella steps that spread a push onto the bone around it
ROUNDS = 8           # push, spread, re-measure (until none is left)
OWN_DEPTH_SLACK_MM = 0.05  # a source's own shallow bone counts as kept within this (the warp's round-off)
GUM_MARGIN_MM = 1.5  # the push reaches this much closer to the teeth than the count, so bone the spread carries
                     # across the count's gum border is under the skin too


def _gum(head, v: np.ndarray, gum_mm: float) -> np.ndarray:
    crowns = with_permanent_teeth(head)         # the alveolar bone is where the crowns are, erupted or not
    teeth = np.vstack([crowns.upper_teeth.vertices, crowns.lower_teeth.vertices])
    return cKDTree(teeth).query(v)[0] < gum_mm if len(teeth) else np.zeros(len(v), bool)


def bone_through_skin(head, gum_mm: float = GUM_MM) -> dict[str, int]:
    """Skull and mandible vertices outside the skin (along the skin's outward normal at their closest point),
    per part; alveolar bone within ``gum_mm`` of the teeth is not counted."""
    out = {}
    for part in ("skull", "mandible"):
        v = head.part(part).vertices
        out[part] = int(((signed_offsets(head.skin, v)[0] > 0.0) & ~_gum(head, v, gum_mm)).sum()) if len(v) else 0
    return out


def _umbrella(faces: np.ndarray, n: int) -> sp.csr_matrix:
    """Row-normalised vertex adjacency of a triangle mesh."""
    i = np.concatenate([faces[:, 0], faces[:, 1], faces[:, 2], faces[:, 1], faces[:, 2], faces[:, 0]])
    j = np.concatenate([faces[:, 1], faces[:, 2], faces[:, 0], faces[:, 0], faces[:, 1], faces[:, 2]])
    a = sp.csr_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
    a.data[:] = 1.0
    deg = np.asarray(a.sum(axis=1)).ravel()
    return sp.diags(1.0 / np.maximum(deg, 1.0)) @ a


def keep_bone_under_skin(head, clearance_mm: float = CLEARANCE_MM, gum_mm: float = GUM_MM, *,
                         source=None) -> int:
    """Push skull and mandible vertices that lie outside the skin (or within ``clearance_mm`` under it) back
    to ``clearance_mm`` under it, in place; the bone around follows (the push spread over ``SPREAD_STEPS`` ring
    neighbours, fading). Bone within ``gum_mm`` of the teeth is left alone. With the ``source`` head (same
    vertices), bone that already lay nearer the skin there (or out of it, at the gums) may keep that depth, so an
    aging that changes nothing moves no bone. Returns the vertices pushed."""
    pushed = 0
    for part in ("skull", "mandible"):
        mesh = head.part(part)
        v = mesh.vertices.copy()
        if not len(v):
            continue
        off, _, normal = signed_offsets(head.skin, v)
        allowed = np.full(len(v), clearance_mm)
        near = off > -clearance_mm
        if source is not None and len(source.part(part).vertices) == len(v) and near.any():
            own = -signed_offsets(source.skin, source.part(part).vertices[near])[0]     # only where it matters
            keep = np.minimum(clearance_mm, own - OWN_DEPTH_SLACK_MM)
            # Only the gums (not counted) may stay out of the skin as they were; other bone at most reaches it.
            allowed[near] = np.where(_gum(head, v[near], gum_mm), keep, np.maximum(keep, 0.0))
        gum = _gum(head, v, gum_mm - GUM_MARGIN_MM)
        avg = None
        moved = np.zeros(len(v), bool)
        for _ in range(ROUNDS):
            bad = (off > -allowed) & ~gum
            if not bad.any():
                break
            if avg is None:
                avg = _umbrella(mesh.faces, len(v))
            d = np.zeros_like(v)
            d[bad] = -(off[bad] + clearance_mm)[:, None] * normal[bad]   # what is pushed goes the full way
            spread = d.copy()
            for _ in range(SPREAD_STEPS):     # neighbours follow, half as far per ring; the pushed keep their push
                spread = np.where(bad[:, None], d, 0.5 * (avg @ spread))
            v += spread
            moved |= bad
            off, _, normal = signed_offsets(head.skin, v)
        if moved.any():
            setattr(head, part, mesh.with_vertices(v))
            pushed += int(moved.sum())
    return pushed
