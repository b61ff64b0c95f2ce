"""Tape measurements over the skin: arc lengths through a midline landmark and head circumference (paper §7.1).

Both cut the skin with a plane (trimesh's vectorised mesh/plane intersection) and walk the section as a graph:
an arc follows the skin between its two landmarks through the third, as a tape lies on the face; the head
circumference bridges hollows like a tape pulled tight, so it is the perimeter of the section's convex hull.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import ConvexHull, QhullError

from workbench.core.errors import InputError
from workbench.core.geometry.mesh import Mesh

X_AXIS = np.array([1.0, 0.0, 0.0])


@dataclass
class TapePath:
    """A tape's path on the skin: ordered points (k, 3) and whether it closes on itself."""

    points: np.ndarray
    closed: bool = False

    @property
    def length(self) -> float:
        pts = np.vstack([self.points, self.points[:1]]) if self.closed else self.points
        return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


@dataclass
class Section:
    """The skin cut by a plane: unique points (k, 3) and the segments (s, 2) that join them."""

    points: np.ndarray
    edges: np.ndarray

    def graph(self):
        length = np.linalg.norm(self.points[self.edges[:, 0]] - self.points[self.edges[:, 1]], axis=1)
        n = len(self.points)
        return sp.coo_matrix((length, (self.edges[:, 0], self.edges[:, 1])), shape=(n, n)).tocsr()

    def components(self) -> list[np.ndarray]:
        """Point indices of each connected piece, longest piece first."""
        g = self.graph()
        count, label = connected_components(g, directed=False)
        seg_len = np.asarray(g.sum(axis=1)).ravel()
        total = np.bincount(label, weights=seg_len, minlength=count)
        return [np.flatnonzero(label == c) for c in np.argsort(-total)]

    def path(self, start: int, end: int) -> np.ndarray:
        """Point indices of the shortest way along the section from ``start`` to ``end``."""
        dist, pred = dijkstra(self.graph(), directed=False, indices=start, return_predecessors=True)
        if not np.isfinite(dist[end]):
            raise InputError("the skin section between the tape's landmarks is broken (a hole in the skin); "
                             "the tape cannot be laid there.")
        out = [end]
        while out[-1] != start:        # walks the path's own points only (tens), not the mesh
            out.append(int(pred[out[-1]]))
        return np.array(out[::-1])


def section(mesh: Mesh, origin, normal) -> Section:
    """The skin cut by the plane (origin, normal), as a graph of section points (trimesh's mesh_plane)."""
    from trimesh.intersections import mesh_plane

    segs = mesh_plane(mesh.to_trimesh(), np.asarray(normal, float), np.asarray(origin, float))
    if len(segs) == 0:
        return Section(np.zeros((0, 3)), np.zeros((0, 2), np.int64))
    ends = segs.reshape(-1, 3)
    # Neighbouring triangles cut a shared edge at the same point; rounding joins their segments.
    _, first, inverse = np.unique(np.round(ends, 5), axis=0, return_index=True, return_inverse=True)
    edges = inverse.reshape(-1, 2)
    edges = edges[edges[:, 0] != edges[:, 1]]
    return Section(ends[first], edges)


def _plane_normal(a, b, c) -> np.ndarray:
    n = np.cross(np.asarray(b) - a, np.asarray(c) - a)
    length = np.linalg.norm(n)
    if length < 1e-9:
        raise InputError("the tape's three landmarks lie on one line, so they define no plane; check their "
                         "positions.")
    return n / length


def arc_path(mesh: Mesh, a, b, via) -> TapePath:
    """The skin path from ``a`` to ``b`` through ``via``, in the plane of the three points."""
    a, b, via = (np.asarray(p, float) for p in (a, b, via))
    sec = section(mesh, via, _plane_normal(a, via, b))
    if len(sec.points) == 0:
        raise InputError("the arc's plane does not cut the skin; the landmarks are not on this surface.")
    ia, ib, iv = (int(np.argmin(np.linalg.norm(sec.points - q, axis=1))) for q in (a, b, via))
    idx = np.concatenate([sec.path(ia, iv), sec.path(iv, ib)[1:]])
    return TapePath(np.vstack([a, sec.points[idx[1:-1]], b]))


def circumference_section(mesh: Mesh, front, back) -> tuple[np.ndarray, np.ndarray]:
    """The skin's section (k, 3) in the plane through ``front`` (g) and ``back`` (op) level across the head,
    and the plane's normal."""
    front, back = np.asarray(front, float), np.asarray(back, float)
    normal = np.cross(back - front, X_AXIS)
    if np.linalg.norm(normal) < 1e-9:
        raise InputError("glabella and opisthocranion coincide in the sagittal plane; cannot lay the tape.")
    normal /= np.linalg.norm(normal)
    sec = section(mesh, front, normal)
    if len(sec.points) < 3:
        raise InputError("the g-op plane does not cut the skin; check the g and op landmarks.")
    return sec.points[sec.components()[0]], normal   # the head itself, not an ear tip cut by the plane


def circumference_path(mesh: Mesh, front, back) -> TapePath:
    """Head circumference: the g-op section as the convex hull a pulled tape makes."""
    front, back = np.asarray(front, float), np.asarray(back, float)
    pts, normal = circumference_section(mesh, front, back)
    u = (back - front) / np.linalg.norm(back - front)
    v = np.cross(normal, u)
    flat = np.column_stack([(pts - front) @ u, (pts - front) @ v])
    try:
        hull = ConvexHull(flat)
    except QhullError as exc:
        raise InputError(f"the head section at g-op is degenerate ({exc}); the skin is not a closed head.") from exc
    return TapePath(pts[hull.vertices], closed=True)


def tape_length(mesh: Mesh, kind: str, a, b, via=None) -> float:
    if kind == "arc":
        return arc_path(mesh, a, b, via).length
    if kind == "circumference":
        return circumference_path(mesh, a, b).length
    raise InputError(f"{kind} is not a tape measurement.")
