"""How well a fitted skin matches a scan, and whether the skin stayed a valid surface."""
from __future__ import annotations

import numpy as np

from workbench.core.fitting.surface import Surface
from workbench.core.geometry.mesh import Mesh, unique_edges
from workbench.core.geometry.raycast import RayScene

COUNTERPART_MM = 10.0                   # a scan point farther than this from the skin has no counterpart
COS_COUNTERPART = np.cos(np.radians(60.0))


def scan_to_skin(scan_points: np.ndarray, scan_normals: np.ndarray, skin: Mesh | Surface):
    """Per scan point: distance to the skin (mm) and whether it has a counterpart on the head.

    A counterpart: the closest skin point is within ``COUNTERPART_MM``, not on the skin's open border (the neck
    cut) and its normal agrees with the scan normal within 60°. Points without one (shoulders, hair, specks,
    the inside of the mouth) are not part of the head the reference can represent.
    """
    surf = skin if isinstance(skin, Surface) else Surface(skin)
    _, face, dist = surf.closest(scan_points)
    agree = (surf.normals[face] * scan_normals).sum(1) >= COS_COUNTERPART
    return dist, (dist <= COUNTERPART_MM) & agree & ~surf.border[face]


def summary(dist: np.ndarray, mask: np.ndarray) -> dict:
    d = dist[mask]
    if len(d) == 0:
        return {"median_mm": float("nan"), "p95_mm": float("nan"), "points": 0, "fraction": 0.0}
    return {"median_mm": float(np.median(d)), "p95_mm": float(np.percentile(d, 95)), "points": int(len(d)),
            "fraction": float(mask.mean())}


def skin_scan_distance(skin: Mesh, scan: Surface) -> np.ndarray:
    """Per skin vertex: distance to the scan (mm), NaN where the scan has no data there."""
    normals = skin.vertex_normals()
    _, face, dist = scan.closest(skin.vertices)
    agree = (scan.normals[face] * normals).sum(1) >= COS_COUNTERPART
    ok = (dist <= COUNTERPART_MM) & agree & ~scan.border[face]
    return np.where(ok, dist, np.nan)


def flipped_triangles(reference: Mesh, fitted: Mesh, cos_min: float = 0.0) -> int:
    """Triangles whose normal turned by more than 90° against the reference (same topology)."""
    return int(((reference.face_normals() * fitted.face_normals()).sum(1) < cos_min).sum())


def self_intersections(mesh: Mesh) -> int:
    """Number of triangles crossed by an edge of a non-adjacent triangle (see :func:`self_intersecting_faces`)."""
    return int(len(self_intersecting_faces(mesh)))


def self_intersecting_faces(mesh: Mesh, edges: np.ndarray | None = None) -> np.ndarray:
    """Indices of triangles crossed by an edge of a non-adjacent triangle (one vectorised ray batch).

    Every edge is cast as a ray of its own length; a hit on a triangle that shares no vertex with the edge is a
    self-intersection. ``edges``: the mesh's ``unique_edges``, when a caller checking one topology many times
    has them already.
    """
    e = unique_edges(mesh.faces) if edges is None else edges
    a, b = mesh.vertices[e[:, 0]], mesh.vertices[e[:, 1]]
    vec = b - a
    length = np.linalg.norm(vec, axis=1)
    keep = length > 0
    a, vec, length, e = a[keep], vec[keep] / length[keep, None], length[keep], e[keep]
    # Start a hair beyond the first vertex and stop before the second, so the edge's own triangles don't count.
    eps = 1e-4 * length
    ray, prim, t = RayScene(mesh).intersections(a + eps[:, None] * vec, vec)
    inside = t < (length[ray] - 2 * eps[ray])
    tri = mesh.faces[prim]
    shares = (tri == e[ray, 0:1]).any(1) | (tri == e[ray, 1:2]).any(1)
    bad = inside & ~shares
    return np.unique(prim[bad])
