"""Geometric probes on a mesh for rule-based landmark placement: rays, profiles, visibility, sections."""
from __future__ import annotations

import numpy as np

from workbench.core.geometry.mesh import Mesh
from workbench.core.geometry.raycast import RayScene


class Probe:
    """One ray-casting scene (geometry.raycast) over a mesh, asked many vectorised questions."""

    def __init__(self, mesh: Mesh):
        self.mesh = mesh
        self.scene = RayScene(mesh)

    def cast(self, origins, directions):
        """(distance (n,) with inf for a miss, hit points (n, 3))."""
        o = np.asarray(origins, float).reshape(-1, 3)
        d = np.asarray(directions, float).reshape(-1, 3)
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        t, _ = self.scene.cast(o, d)
        return t, o + d * np.where(np.isfinite(t), t, 0.0)[:, None]

    def first_hit(self, origins, direction):
        """Hit points of rays from ``origins`` along one ``direction`` (NaN rows for misses)."""
        t, p = self.cast(origins, np.broadcast_to(np.asarray(direction, float), np.shape(origins)))
        p[~np.isfinite(t)] = np.nan
        return p

    def from_front(self, xy, z_far: float = 500.0):
        """Surface points seen from the front (ray from +z far away) above (x, y) positions."""
        xy = np.asarray(xy, float).reshape(-1, 2)
        return self.first_hit(np.column_stack([xy, np.full(len(xy), z_far)]), (0.0, 0.0, -1.0))

    def from_side(self, yz, side: float, x_far: float = 500.0):
        """Surface points seen from the subject's left (side=+1) or right (side=-1) above (y, z) positions."""
        yz = np.asarray(yz, float).reshape(-1, 2)
        return self.first_hit(np.column_stack([np.full(len(yz), side * x_far), yz]), (-side, 0.0, 0.0))

    def from_above(self, xz, y_far: float = 500.0):
        xz = np.asarray(xz, float).reshape(-1, 2)
        return self.first_hit(np.column_stack([xz[:, 0], np.full(len(xz), y_far), xz[:, 1]]), (0.0, -1.0, 0.0))

    def from_below(self, xz, y_far: float = -500.0):
        xz = np.asarray(xz, float).reshape(-1, 2)
        return self.first_hit(np.column_stack([xz[:, 0], np.full(len(xz), y_far), xz[:, 1]]), (0.0, 1.0, 0.0))

    def visible(self, points, direction, eps: float = 0.05) -> np.ndarray:
        """True where a ray leaving ``points`` along ``direction`` escapes the mesh (the point faces that way)."""
        p = np.asarray(points, float).reshape(-1, 3)
        d = np.asarray(direction, float)
        t, _ = self.cast(p + eps * d / np.linalg.norm(d), np.broadcast_to(d, p.shape))
        return ~np.isfinite(t)


def front_profile(probe: Probe, y_min: float, y_max: float, step: float = 0.25, x: float = 0.0) -> np.ndarray:
    """The profile line seen from the front at ``x`` (midline by default): (n, 3) points, y descending."""
    ys = np.arange(y_max, y_min, -step)
    pts = probe.from_front(np.column_stack([np.full(len(ys), x), ys]))
    return pts[np.isfinite(pts).all(1)]


def local_extrema(values: np.ndarray, kind: str, window: int = 8) -> np.ndarray:
    """Indices of local maxima (kind='max') or minima of a 1-D series over ±window samples."""
    v = np.asarray(values, float)
    if kind == "min":
        v = -v
    from scipy.ndimage import maximum_filter1d

    peak = maximum_filter1d(v, size=2 * window + 1, mode="nearest")
    idx = np.flatnonzero((v >= peak) & (np.arange(len(v)) > 0) & (np.arange(len(v)) < len(v) - 1))
    # A plateau counts once: keep the first index of each run.
    return idx[np.r_[True, np.diff(idx) > 1]] if len(idx) else idx


def sphere_directions(n: int) -> np.ndarray:
    """n nearly uniform unit vectors (Fibonacci sphere), deterministic."""
    k = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * k / n)
    theta = np.pi * (1 + 5 ** 0.5) * k
    return np.column_stack([np.cos(theta) * np.sin(phi), np.cos(phi), np.sin(theta) * np.sin(phi)])


def exposed(probe: Probe, points, n_directions: int = 162, chunk: int = 4000) -> np.ndarray:
    """True where a point can be seen from outside: some ray from it escapes without meeting the surface.

    The reference skin's mouth and eye pockets open to the outside through the lip and lid slits, so parity
    calls the teeth in the mouth 'outside'; what matters is that no bone or tooth shows through the skin."""
    p = np.asarray(points, float).reshape(-1, 3)
    dirs = sphere_directions(n_directions)
    out = np.zeros(len(p), bool)
    for s in range(0, len(p), chunk):
        blk = p[s:s + chunk]
        o = np.repeat(blk, len(dirs), axis=0)
        d = np.tile(dirs, (len(blk), 1))
        t, _ = probe.cast(o, d)
        out[s:s + chunk] = (~np.isfinite(t)).reshape(len(blk), len(dirs)).any(axis=1)
    return out


def boundary_loops(mesh: Mesh) -> list:
    """Vertex index loops of the mesh's open boundary, each ordered along its edges."""
    f = mesh.faces
    e = np.vstack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    key = np.sort(e, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    border = e[cnt[inv.ravel()] == 1]
    nxt = dict(zip(border[:, 1], border[:, 0]))        # walk against the face orientation
    loops, seen = [], set()
    for start in border[:, 1]:
        if start in seen:
            continue
        loop, v = [], start
        while v not in seen and v in nxt:
            seen.add(v)
            loop.append(v)
            v = nxt[v]
        loops.append(np.array(loop))
    return loops


def capped(mesh: Mesh) -> Mesh:
    """The mesh with every boundary loop closed by a fan around the loop's centroid (for inside tests)."""
    verts, faces = [mesh.vertices], [mesh.faces]
    n = len(mesh.vertices)
    for loop in boundary_loops(mesh):
        c = mesh.vertices[loop].mean(0)
        verts.append(c[None])
        faces.append(np.column_stack([loop, np.roll(loop, -1), np.full(len(loop), n)]))
        n += 1
    return Mesh(np.vstack(verts), np.vstack(faces), mesh.name)


def signed_offsets(mesh: Mesh, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(offset of each point along the outward normal at its closest surface point (> 0 outside), closest
    points, normals there)."""
    from workbench.core.geometry.mesh import closest_points

    p = np.asarray(points, float).reshape(-1, 3)
    tri, bary, q = closest_points(mesh, p)
    n = np.einsum("nk,nkd->nd", bary, mesh.vertex_normals()[mesh.faces[tri]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return np.einsum("ij,ij->i", p - q, n), q, n
