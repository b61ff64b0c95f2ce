"""A triangle surface prepared for many vectorised queries: closest points and two-way ray casts (open3d)."""
from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from workbench.core.errors import InputError
from workbench.core.fitting.scan_edge import outer_edge_points
from workbench.core.geometry.mesh import Mesh, barycentric_of, edge_uses
from workbench.core.geometry.raycast import RayScene


class Surface:
    """A mesh with a ray scene (geometry.raycast), oriented face normals and a mask of hole-border faces."""

    def __init__(self, mesh: Mesh, orient: bool = False):
        faces = mesh.faces
        if orient and _inward(mesh):
            faces = faces[:, ::-1].copy()  # the scan's winding points inwards: flip it once, globally
        self.mesh = Mesh(mesh.vertices, faces, mesh.name)
        self.normals = self.mesh.face_normals()
        self.scene = RayScene(self.mesh)
        self._border: np.ndarray | None = None
        self._outer_edge: Any = None       # cKDTree of the outer edge's points, False when closed

    def moved(self, vertices: np.ndarray) -> Surface:
        """The same triangles (winding kept) at new vertex positions (V, 3); the hole-border mask, which the
        triangles alone decide, is found once here and carried over (0.07 s on a 163k-triangle scan; a skin moved
        at every step of a fit would find it again each time)."""
        out = Surface(Mesh(vertices, self.mesh.faces, self.mesh.name))
        out._border = self.border
        return out

    def turned(self, rot: np.ndarray) -> Surface:
        """This surface turned by the rotation ``rot`` (3×3), asking this one's ray scene (:class:`TurnedSurface`)."""
        return TurnedSurface(self, rot)

    @property
    def border(self) -> np.ndarray:
        """(F,) True for faces touching a hole or the scan's edge: samples there are unreliable."""
        if self._border is None:
            self._border = (edge_uses(self.mesh.faces)[1] == 1).reshape(-1, 3).any(axis=1)
        return self._border

    def outer_edge_distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) distance of each point from the scan's outer edge (scan_edge.py; inf for a closed surface); the
        edge's points and their tree are built once per surface (0.15 s on a 225k-triangle scan)."""
        if self._outer_edge is None:
            rim = outer_edge_points(self.mesh.vertices, self.mesh.faces)
            self._outer_edge = cKDTree(rim) if len(rim) else False
        if self._outer_edge is False:
            return np.full(len(points), np.inf)
        return self._outer_edge.query(np.asarray(points, float))[0]

    def closest(self, points: np.ndarray):
        """(position (N,3), face (N,), distance (N,)) of the closest surface points, one open3d call."""
        pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
        order = _spatial_order(pts) if len(pts) >= _SORT_FROM else None
        pos, face = self.scene.closest(pts if order is None else pts[order])
        if order is not None:                              # back to the caller's order
            pos[order], face[order] = pos.copy(), face.copy()
        return pos, face, np.linalg.norm(pos - points, axis=1)

    def nearest_sample(self, points: np.ndarray):
        """Approximate closest points from a voxel distance grid (:class:`NearestGrid`), for coarse search."""
        if getattr(self, "_grid", None) is None:
            pts, faces = self.sample(20000, seed=7)
            self._grid = NearestGrid(pts, faces)
        return self._grid.query(points)

    def lower_bound(self, points: np.ndarray) -> np.ndarray:
        """(N,) a distance that the surface is certainly not closer than (:class:`DistanceBound`, O(1) each)."""
        if getattr(self, "_bound", None) is None:
            self._bound = DistanceBound(self.mesh)
        return self._bound.query(points)

    def lower_bound_step(self) -> float:
        """Voxel size of :meth:`lower_bound` (its bound is loose by up to about twice this)."""
        self.lower_bound(np.zeros((0, 3)))
        return self._bound.step

    def closest_beyond(self, points: np.ndarray, limit: np.ndarray):
        """:meth:`closest` for the points that may lie closer than ``limit`` (N,); the others, certainly at
        ``limit`` or farther (by :meth:`lower_bound`), are not queried: distance inf, position the point itself,
        face 0. Far points are the slow ones for open3d, and a caller that only uses pairs within a bound does
        not need them."""
        pts = np.asarray(points, float).reshape(-1, 3)
        return self._closest_where(pts, self.lower_bound(pts) < limit)

    def closest_within(self, points: np.ndarray, limit: float):
        """:meth:`closest` for the points within ``limit`` of the surface's bounding box; the others, certainly
        farther than ``limit`` from it, are not queried (distance inf, position the point itself, face 0). A cheap
        test (no table to build) for callers that drop pairs beyond a bound: the back of a head from a face mask."""
        pts = np.asarray(points, float).reshape(-1, 3)
        if getattr(self, "_box", None) is None:       # once: a min and max over 200k vertices cost 8 ms
            self._box = (self.mesh.vertices.min(0), self.mesh.vertices.max(0))
        return self._closest_where(pts, ((pts >= self._box[0] - limit) & (pts <= self._box[1] + limit)).all(1))

    def _closest_where(self, pts: np.ndarray, ask: np.ndarray):
        """:meth:`closest` for the points of ``ask`` (N,) bool; the others: distance inf, their own place, face 0."""
        pos, face, dist = pts.copy(), np.zeros(len(pts), np.int64), np.full(len(pts), np.inf)
        if ask.any():
            pos[ask], face[ask], dist[ask] = self.closest(pts[ask])
        return pos, face, dist

    def cast(self, origins: np.ndarray, directions: np.ndarray):
        """Hit distance (N,) (inf where none) and face (N,) (-1 where none) for unit rays, one open3d call."""
        return self.scene.cast(origins, directions)

    def cast_both(self, origins: np.ndarray, directions: np.ndarray):
        """Rays forwards and backwards in one call: signed distances (N, 2) and faces (N, 2)."""
        n = len(origins)
        t, face = self.cast(np.vstack([origins, origins]), np.vstack([directions, -directions]))
        return np.stack([t[:n], -t[n:]], axis=1), np.stack([face[:n], face[n:]], axis=1)

    def barycentric(self, faces: np.ndarray, points: np.ndarray) -> np.ndarray:
        return barycentric_of(self.mesh.vertices[self.mesh.faces[faces]], points)

    def sample(self, count: int, seed: int = 0, mask: np.ndarray | None = None):
        """Area-weighted random surface points (count, 3) and their faces, seeded for reproducibility."""
        if getattr(self, "_area", None) is None:      # the same for every call: computed once
            v = self.mesh.vertices[self.mesh.faces]
            self._area = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
        area = self._area
        if mask is not None:
            area = np.where(mask, area, 0.0)
        if not area.sum() > 0:
            raise InputError(f"{self.mesh.name or 'the surface'} has no triangle area to sample"
                             + (" away from its holes and edges" if mask is not None else "")
                             + "; a scan needs a connected surface of many triangles.")
        rng = np.random.default_rng(seed)
        face = rng.choice(len(area), size=count, p=area / area.sum())
        r = rng.random((count, 2))
        flip = r.sum(1) > 1
        r[flip] = 1 - r[flip]
        v = self.mesh.vertices[self.mesh.faces[face]]
        pts = v[:, 0] + r[:, :1] * (v[:, 1] - v[:, 0]) + r[:, 1:] * (v[:, 2] - v[:, 0])
        return pts, face


class TurnedSurface(Surface):
    """A surface turned by a rotation, without a ray scene of its own: its closest-point and ray queries are turned
    back onto the original's (a second scene of a 190k-triangle scan costs 0.1-0.2 s to build and is asked a few
    hundred questions). The answers are the original's, turned; only the float32 rounding of the queries differs."""

    def __init__(self, base: Surface, rot: np.ndarray):
        self.base, self.rot = base, np.asarray(rot, float)
        self.mesh = base.mesh.with_vertices(base.mesh.vertices @ self.rot.T)
        self.normals = base.normals @ self.rot.T
        self._outer_edge = None

    @property
    def border(self) -> np.ndarray:
        return self.base.border                     # the triangles decide it, not their place

    def closest(self, points: np.ndarray):
        pos, face, dist = self.base.closest(np.asarray(points, float).reshape(-1, 3) @ self.rot)
        return pos @ self.rot.T, face, dist

    def cast(self, origins: np.ndarray, directions: np.ndarray):
        return self.base.cast(np.asarray(origins, float) @ self.rot, np.asarray(directions, float) @ self.rot)


_SORT_FROM = 2000      # queries of at least this many points are sorted by place first


def _spatial_order(pts: np.ndarray) -> np.ndarray:
    """An order of the points by coarse voxel (32 along the longest side): neighbouring queries then walk the
    same part of open3d's tree, 10-20 % faster for scattered batches; each point's answer is the same."""
    finite = np.isfinite(pts).all(1)
    if not finite.all():
        return np.arange(len(pts))
    lo, hi = pts.min(0), pts.max(0)
    cell = max(float((hi - lo).max()), 1e-12) / 32.0
    c = np.minimum(((pts - lo) / cell).astype(np.int64), 32)
    return np.argsort((c[:, 0] * 33 + c[:, 1]) * 33 + c[:, 2], kind="stable")


def _inward(mesh: Mesh) -> bool:
    """True when most of the area faces the centroid: a closed head or an open face shell wound inwards."""
    v = mesh.vertices[mesh.faces]
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])       # area-weighted
    c = v.mean(axis=1) - mesh.vertices.mean(axis=0)
    return float((n * c).sum()) < 0


class NearestGrid:
    """Nearest surface sample for any point, by table look-up: a Euclidean distance transform of the voxels
    that hold samples (scipy.ndimage), so a query costs O(1) however far the point is. Accurate to ~1 voxel."""

    CELLS = 96           # voxels along the longest side
    MARGIN = 0.5         # grid reaches this fraction of the extent beyond the samples

    def __init__(self, samples: np.ndarray, faces: np.ndarray):
        from scipy import ndimage

        lo, hi = samples.min(0), samples.max(0)
        pad = self.MARGIN * (hi - lo).max()
        self.origin = lo - pad
        self.step = float((hi - lo + 2 * pad).max() / self.CELLS)
        self.shape = np.ceil((hi - lo + 2 * pad) / self.step).astype(int) + 1
        cell = self._cell(samples)
        occupied = np.ones(self.shape, bool)              # EDT measures distance to the zeros
        occupied[tuple(cell.T)] = False
        owner = np.full(self.shape, -1, np.int64)
        owner[tuple(cell.T)] = np.arange(len(samples))
        idx = ndimage.distance_transform_edt(occupied, return_distances=False, return_indices=True)
        self.nearest = owner[tuple(idx)]                 # sample index per voxel
        self._flat = self.nearest.ravel().astype(np.int32)   # the same, by flat voxel index (one gather a query)
        self._strides = np.array([self.shape[1] * self.shape[2], self.shape[2], 1], np.int64)
        self.samples, self.faces = samples, faces

    def _cell(self, pts):
        return np.floor((pts - self.origin) / self.step).astype(np.int64)

    def query(self, points: np.ndarray):
        """(position, face, distance) of the nearest sample; distance inf for points outside the grid (or NaN).

        Column-wise arithmetic and ``np.take``: numpy's reductions over a length-3 axis and fancy row indexing
        cost several times more here, and this runs on ~200k points per step of the coarse pose search."""
        pts = np.asarray(points, float).reshape(-1, 3)
        u = (pts - self.origin) / self.step
        m = (u >= 0) & (u < self.shape)        # floor(u) in [0, shape) ⟺ u in [0, shape); NaN, ±inf: False
        inside = m[:, 0] & m[:, 1] & m[:, 2]
        u[~inside] = 0.0
        ui = u.astype(np.int64)                # u ≥ 0: truncation is the floor
        k = np.take(self._flat, ui[:, 0] * self._strides[0] + ui[:, 1] * self._strides[1] + ui[:, 2])
        near = np.take(self.samples, k, axis=0)
        diff = near - pts
        dist = np.sqrt(diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1] + diff[:, 2] * diff[:, 2])
        if not inside.all():
            out = ~inside
            near[out] = pts[out]
            dist[out] = np.inf
        return near, np.take(self.faces, k), dist


class DistanceBound:
    """A certain lower bound of the distance from any point to a mesh, by table look-up: voxels touched by a
    triangle's bounding box are occupied, and a point x in voxel v is at least |c_v − c_w| − |x − c_v| − √3/2
    voxel from the surface (c_w: the centre of the nearest occupied voxel; a surface point lies within √3/2 voxel
    of its voxel's centre); outside the grid, the distance to the mesh's bounding box. Lets exact closest-point
    queries skip the points a caller would discard anyway."""

    CELLS = 64                    # voxels along the longest side of the mesh's bounding box

    def __init__(self, mesh: Mesh):
        from scipy import ndimage

        a, b, c = (mesh.vertices[mesh.faces[:, k]] for k in range(3))
        v_min, v_max = np.minimum(np.minimum(a, b), c), np.maximum(np.maximum(a, b), c)   # 5× a min over axis 1
        self.lo, self.hi = mesh.vertices.min(0), mesh.vertices.max(0)
        self.step = float(max((self.hi - self.lo).max(), 1e-12) / self.CELLS)
        self.origin = self.lo - self.step
        self.shape = np.floor((self.hi - self.origin) / self.step).astype(int) + 2
        lo = np.clip(np.floor((v_min - self.origin) / self.step).astype(np.int64), 0, self.shape - 1)
        hi = np.clip(np.floor((v_max - self.origin) / self.step).astype(np.int64), 0, self.shape - 1)
        # every triangle's box at once: ±1 at its 8 corners of a difference grid, summed along the 3 axes
        # (inclusion-exclusion), counts how many boxes cover each voxel
        dims = tuple(self.shape + 1)
        diff = np.zeros(int(np.prod(dims)), np.int64)
        hi = hi + 1
        for corner in np.ndindex(2, 2, 2):       # a bincount per corner: np.add.at is 10× slower on 200k boxes
            idx = np.where(np.array(corner, bool), hi, lo)
            flat = np.ravel_multi_index((idx[:, 0], idx[:, 1], idx[:, 2]), dims)
            diff += (-1) ** sum(corner) * np.bincount(flat, minlength=len(diff))
        diff = diff.reshape(dims)
        free = diff.cumsum(0).cumsum(1).cumsum(2)[:-1, :-1, :-1] == 0
        self.voxels = (ndimage.distance_transform_edt(free) - 0.5 * np.sqrt(3.0)) * self.step
        # float32 closest points (open3d) are accurate to ~1e-7 of the size: keep a margin well above that
        self.margin = 1e-5 * float(np.linalg.norm(self.hi - self.lo)) + 1e-12

    def query(self, points: np.ndarray) -> np.ndarray:
        pts = np.asarray(points, float).reshape(-1, 3)
        gap = np.maximum(np.maximum(self.lo - pts, pts - self.hi), 0.0)
        box = np.sqrt(gap[:, 0] ** 2 + gap[:, 1] ** 2 + gap[:, 2] ** 2)
        u = (pts - self.origin) / self.step
        m = (u >= 0) & (u < self.shape)
        inside = m[:, 0] & m[:, 1] & m[:, 2]
        u[~inside] = 0.0
        c = u.astype(np.int64)
        off = u - c - 0.5                                  # from the voxel centre, in voxels
        off = np.sqrt(off[:, 0] ** 2 + off[:, 1] ** 2 + off[:, 2] ** 2) * self.step
        grid = np.where(inside, self.voxels[c[:, 0], c[:, 1], c[:, 2]] - off, 0.0)
        out = np.maximum(np.maximum(box, grid) - self.margin, 0.0)
        return np.where(np.isfinite(pts).all(1), out, 0.0)   # NaN: no bound (it is queried and gives NaN)
