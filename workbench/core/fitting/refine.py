"""Feature-mesh refinement (paper §6.2, Table 1): more landmark pairs, found conservatively, each iteration.

F* lives on the scan (standard frame, mm), F on the deformed reference skin. Per iteration: subdivide F*,
project each new vertex onto the scan along the (filtered) triangle normal, keep only trustworthy sites
(records B, D); repeat the subdivision on F with B and D and find the partner on the deformed skin by a ray
that ignores back faces; flip the previous generation's edges; warp again with every accepted pair.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from workbench.core.fitting import featuremesh as fm
from workbench.core.fitting.surface import Surface
from workbench.core.geometry.mesh import Mesh, barycentric_of

COS_SCAN = np.cos(np.radians(45.0))     # scan normal vs. feature-triangle normal at an accepted site
COS_SKIN = np.cos(np.radians(60.0))     # deformed-skin normal vs. F triangle normal (back faces ignored)
BOUND = 0.35                            # |D| ≤ BOUND × mean edge of the feature triangle …
BOUND_MIN, BOUND_MAX = 1.0, 12.0        # … kept within these limits (mm)
INSIDE = -0.05                          # the site's foot on the parent triangle must lie inside it


@dataclass
class FeatureMeshes:
    """Shared topology of F and F*, their vertices, and each vertex's source point on the undeformed skin."""

    tris: np.ndarray          # (T, 3)
    target: np.ndarray        # (m, 3) F* vertices (scan side)
    source: np.ndarray        # (m, 3) partner on the undeformed reference skin (NaN where none)
    accepted: np.ndarray      # (m,) bool: the vertex is a landmark pair used by the warp
    generation: np.ndarray    # (m,) 0 for the initial landmarks, k for those added in iteration k

    def pairs(self):
        return self.source[self.accepted], self.target[self.accepted]


@dataclass
class IterationRecord:
    """What one refinement iteration did, for the GUI and the metrics."""

    iteration: int
    f_vertices: np.ndarray          # F (deformed reference side) before the new warp
    fstar_vertices: np.ndarray      # F* (scan side)
    triangles: np.ndarray
    barycentric: np.ndarray         # B: (T_old, 3) foot of each new vertex on its parent triangle
    displacement: np.ndarray        # D: (T_old,) signed distance along the parent normal (NaN: rejected)
    accepted_new: int
    rejected_scan: int
    rejected_skin: int
    pairs_total: int
    timings: dict = field(default_factory=dict)


def _project(origins, normals, surface: Surface, bound, cos_min, use_border: bool, corners=None):
    """Nearest acceptable hit of ±normal rays (and, on the scan, the closest point) per origin.

    Returns hit (N, 3), signed displacement D (N,) (NaN where rejected), barycentric foot B (N, 3), face (N,).
    """
    t, face = surface.cast_both(origins, normals)                         # one open3d call, both directions
    cands_t = [t[:, 0], t[:, 1]]
    cands_f = [face[:, 0], face[:, 1]]
    if corners is not None:                                               # closest point: a third candidate
        pos, cface, _ = surface.closest(origins)
        cands_t.append(((pos - origins) * normals).sum(1))
        cands_f.append(cface)
    n = len(origins)
    best_d = np.full(n, np.nan)
    best_h = origins.copy()
    best_b = np.full((n, 3), 1.0 / 3.0)
    best_f = np.full(n, -1)
    for k, (tt, ff) in enumerate(zip(cands_t, cands_f)):
        ok = np.isfinite(tt) & (ff >= 0)
        tt = np.where(ok, tt, 0.0)
        ffc = np.where(ok, ff, 0)
        if k < 2:
            hit = origins + tt[:, None] * normals
        else:
            hit = pos
        agree = (surface.normals[ffc] * normals).sum(1) >= cos_min
        ok &= agree & (np.abs(tt) <= bound)
        if not use_border:
            ok &= ~surface.border[ffc]
        if corners is not None:
            foot = hit - tt[:, None] * normals
            b = _bary_plane(corners, foot)
            ok &= (b >= INSIDE).all(1)
        else:
            b = np.full((n, 3), 1.0 / 3.0)
        best_abs = np.where(np.isfinite(best_d), np.abs(np.nan_to_num(best_d)), np.inf)
        better = ok & (np.abs(tt) < best_abs)                        # ranking: the smallest |D| wins
        best_d = np.where(better, tt, best_d)
        best_h = np.where(better[:, None], hit, best_h)
        best_b = np.where(better[:, None], b, best_b)
        best_f = np.where(better, ff, best_f)
    return best_h, best_d, best_b, best_f


def _bary_plane(corners, pts):
    """Unclipped barycentric coordinates of points in their triangles' planes."""
    a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]
    v0, v1, v2 = b - a, c - a, pts - a
    d00 = (v0 * v0).sum(1); d01 = (v0 * v1).sum(1); d11 = (v1 * v1).sum(1)
    d20 = (v2 * v0).sum(1); d21 = (v2 * v1).sum(1)
    den = np.where(np.abs(d00 * d11 - d01 * d01) > 1e-30, d00 * d11 - d01 * d01, 1.0)
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    return np.stack([1 - v - w, v, w], 1)


def refine_once(meshes: FeatureMeshes, f_vertices: np.ndarray, scan: Surface, skin: Mesh, ref_skin: Mesh,
                iteration: int) -> tuple[FeatureMeshes, IterationRecord]:
    """One row of Table 1 (subdivide, project, subdivide-copy, project, flip); the caller warps afterwards.

    ``f_vertices``: F on the deformed skin ``skin`` (same topology as the undeformed ``ref_skin``).
    """
    import time

    t0 = time.perf_counter()
    tris = meshes.tris
    fstar = meshes.target
    corners_s = fstar[tris]
    n_s = fm.filtered_normals(fstar, tris)
    bound = np.clip(BOUND * fm.edge_length(fstar, tris), BOUND_MIN, BOUND_MAX)
    centre_s = corners_s.mean(1)
    hit_s, d, b, _ = _project(centre_s, n_s, scan, bound, COS_SCAN, use_border=False, corners=corners_s)
    t1 = time.perf_counter()
    ok_s = np.isfinite(d)
    # The same refinement on F: foot from B, displacement D along F's own filtered normal.
    n_f = fm.filtered_normals(f_vertices, tris)
    start_f = np.einsum("tk,tkd->td", b, f_vertices[tris]) + np.nan_to_num(d)[:, None] * n_f
    skin_surface = Surface(skin)
    hit_f, d_f, _, face_f = _project(start_f, n_f, skin_surface, bound, COS_SKIN, use_border=True)
    ok = ok_s & np.isfinite(d_f)
    t2 = time.perf_counter()
    # Partner on the undeformed reference: same triangle, same barycentric coordinates.
    src = np.full((len(tris), 3), np.nan)
    if ok.any():
        fc = face_f[ok]
        bb = barycentric_of(skin.vertices[skin.faces[fc]], hit_f[ok])
        src[ok] = np.einsum("nk,nkd->nd", bb, ref_skin.vertices[ref_skin.faces[fc]])
    new_target = np.where(ok[:, None], hit_s, centre_s)
    new_tris, _ = fm.subdivide(tris, len(fstar))
    new_tris = fm.flip_old_edges(new_tris)
    out = FeatureMeshes(new_tris, np.vstack([fstar, new_target]), np.vstack([meshes.source, src]),
                        np.concatenate([meshes.accepted, ok]),
                        np.concatenate([meshes.generation, np.full(len(tris), iteration)]))
    rec = IterationRecord(iteration, f_vertices.copy(), fstar.copy(), tris.copy(), b, np.where(ok, d, np.nan),
                          int(ok.sum()), int((~ok_s).sum()), int((ok_s & ~ok).sum()), int(out.accepted.sum()),
                          {"project_scan_s": t1 - t0, "project_skin_s": t2 - t1,
                           "topology_s": time.perf_counter() - t2})
    return out, rec
