"""Tape measurements over the skin: arc lengths through a midline landmark and head circumference (paper §7.1).

Both cut the skin with a plane (trimesh's vectorised mesh/plane intersection) and walk the section polyline:
an arc follows the skin between its two landmarks through the third, as a tape lies on the face; the head
circumference bridges hollows like a tape pulled tight, so it is the perimeter of the section's convex hull.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from ..errors import InputError
from ..mesh import Mesh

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


def section_polylines(mesh: Mesh, origin, normal) -> list[TapePath]:
    """The skin cut by the plane (origin, normal): its polylines, closed loops flagged."""
    import trimesh

    tm = mesh.to_trimesh()
    path = tm.section(plane_origin=np.asarray(origin, float), plane_normal=np.asarray(normal, float))
    if path is None:
        return []
    out = []
    for poly in path.discrete:
        poly = np.asarray(poly, float)
        closed = len(poly) > 2 and np.linalg.norm(poly[0] - poly[-1]) < 1e-6
        out.append(TapePath(poly[:-1] if closed else poly, closed))
    return out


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
    polys = section_polylines(mesh, via, _plane_normal(a, via, b))
    if not polys:
        raise InputError("the arc's plane does not cut the skin; the landmarks are not on this surface.")
    # The polyline that passes closest to all three landmarks carries the tape.
    def gap(p):
        return sum(np.linalg.norm(p.points - q, axis=1).min() for q in (a, b, via))

    poly = min(polys, key=gap)
    pts = poly.points
    ia, ib, iv = (int(np.argmin(np.linalg.norm(pts - q, axis=1))) for q in (a, b, via))
    n = len(pts)
    if poly.closed:
        fwd = (np.arange(ia, ia + ((ib - ia) % n) + 1) % n)
        path = fwd if iv in set(fwd.tolist()) else (np.arange(ia, ia - ((ia - ib) % n) - 1, -1) % n)
    else:
        lo, hi = sorted((ia, ib))
        if not lo <= iv <= hi:
            raise InputError("the skin section between the arc's end landmarks does not pass its middle "
                             "landmark (the skin is open there); the arc cannot be measured.")
        path = np.arange(ia, ib + 1) if ia <= ib else np.arange(ia, ib - 1, -1)
    return TapePath(np.vstack([a, pts[path[1:-1]], b]) if len(path) > 2 else np.vstack([a, b]))


def circumference_section(mesh: Mesh, front, back) -> tuple[np.ndarray, np.ndarray]:
    """The skin's section (k, 3) in the plane through ``front`` (g) and ``back`` (op) level across the head,
    and the plane's normal."""
    front, back = np.asarray(front, float), np.asarray(back, float)
    normal = np.cross(back - front, X_AXIS)
    if np.linalg.norm(normal) < 1e-9:
        raise InputError("glabella and opisthocranion coincide in the sagittal plane; cannot lay the tape.")
    normal /= np.linalg.norm(normal)
    polys = section_polylines(mesh, front, normal)
    if not polys:
        raise InputError("the g-op plane does not cut the skin; check the g and op landmarks.")
    return max(polys, key=lambda p: p.length).points, normal   # the head itself, not an ear tip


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
