"""The feature mesh (paper Fig. 4): a fixed triangulation of the skin landmarks over face and head."""
from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull

from .errors import LandmarkError

MIN_ANGLE_DEG = 3.0   # no sliver triangles below this smallest angle


def feature_triangulation(points: np.ndarray, names: list) -> np.ndarray:
    """(K, 3) triangles over landmark indices, outward-facing, from the convex hull of the landmarks projected
    onto the unit sphere around their centroid (a Delaunay triangulation on the sphere: no folds)."""
    p = np.asarray(points, float)
    centre = 0.5 * (p.min(0) + p.max(0))
    d = p - centre
    u = d / np.linalg.norm(d, axis=1, keepdims=True)
    hull = ConvexHull(u)
    tri = hull.simplices.copy()
    # Orient every triangle outwards.
    a, b, c = (u[tri[:, k]] for k in range(3))
    flip = np.einsum("ij,ij->i", np.cross(b - a, c - a), a + b + c) < 0
    tri[flip] = tri[flip][:, ::-1]
    if len(np.unique(tri)) != len(p):
        missing = sorted(set(range(len(p))) - set(np.unique(tri)))
        raise LandmarkError(f"feature mesh leaves out landmarks {[names[i] for i in missing]}.")
    return tri.astype(np.int64)


def triangle_min_angles(points: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Smallest interior angle (degrees) of each triangle."""
    v = np.asarray(points)[tri]
    angles = []
    for k in range(3):
        e1 = v[:, (k + 1) % 3] - v[:, k]
        e2 = v[:, (k + 2) % 3] - v[:, k]
        cos = np.einsum("ij,ij->i", e1, e2) / (np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1))
        angles.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    return np.min(angles, axis=0)
