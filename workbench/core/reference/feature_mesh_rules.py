"""The feature mesh (paper Fig. 4): a fixed triangulation of the skin landmarks over face and head."""
from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull

from workbench.core.errors import LandmarkError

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
    return improve_angles(p, tri.astype(np.int64), centre)


def _outward(p: np.ndarray, t, centre: np.ndarray) -> float:
    a, b, c = p[list(t)]
    return float(np.dot(np.cross(b - a, c - a), (a + b + c) / 3 - centre))


def improve_angles(points: np.ndarray, tri: np.ndarray, centre: np.ndarray, sweeps: int = 500) -> np.ndarray:
    """Flip edges while that raises the smaller of the two triangles' smallest 3-D angles and both new
    triangles still face outwards (no fold): the sphere's Delaunay made good in the head's own shape."""
    p = np.asarray(points, float)
    faces = [tuple(int(i) for i in t) for t in tri]
    for _ in range(sweeps):
        changed = False
        where = {}
        for k, t in enumerate(faces):
            for j in range(3):
                where[(t[j], t[(j + 1) % 3])] = k
        for (a, b), k in list(where.items()):
            k2 = where.get((b, a))
            if k2 is None or k2 == k or faces[k] is None or faces[k2] is None:
                continue
            t1, t2 = faces[k], faces[k2]
            if (a, b) not in {(t1[j], t1[(j + 1) % 3]) for j in range(3)} or \
                    (b, a) not in {(t2[j], t2[(j + 1) % 3]) for j in range(3)}:
                continue
            c = next(i for i in t1 if i not in (a, b))
            d = next(i for i in t2 if i not in (a, b))
            if c == d:
                continue
            n1, n2 = (a, d, c), (d, b, c)      # the flipped pair, same orientation
            old = triangle_min_angles(p, np.array([t1, t2])).min()
            new = triangle_min_angles(p, np.array([n1, n2])).min()
            if new > old + 1e-6 and _outward(p, n1, centre) > 0 and _outward(p, n2, centre) > 0:
                faces[k], faces[k2] = n1, n2
                changed = True
                break
        if not changed:
            break
    return np.array(faces, dtype=np.int64)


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
