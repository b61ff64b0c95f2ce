"""Closest points, ray casts and distances on triangle meshes: the one wrapper around open3d's RaycastingScene.

open3d works in float32: queries are rounded to float32 on the way in, answers come back as float64 (positions,
distances, hit parameters) and int64 (triangle ids). Every caller builds its scene here, so the rounding is the
same everywhere.
"""
from __future__ import annotations

from typing import Protocol

import numpy as np


class Triangles(Protocol):
    """Anything with ``vertices`` (V, 3) float mm and ``faces`` (F, 3) int, as geometry.mesh.Mesh."""

    vertices: np.ndarray
    faces: np.ndarray


class RayScene:
    """A ray-casting scene (open3d) over one or more triangle meshes in mm, asked many vectorised questions.

    A triangle id is the index into its own mesh's faces (meshes without faces add nothing).
    """

    def __init__(self, *meshes: Triangles):
        import open3d as o3d  # deferred: open3d's import costs about a second, and not every command needs it

        self._o3d = o3d
        self.scene = o3d.t.geometry.RaycastingScene()
        for mesh in meshes:
            if len(mesh.faces):
                # open3d's stubs require dtype and device; both default at runtime (as _tensor below)
                vertices = o3d.core.Tensor(np.asarray(mesh.vertices).astype(np.float32))  # type: ignore[call-overload]
                faces = o3d.core.Tensor(np.asarray(mesh.faces).astype(np.uint32))  # type: ignore[call-overload]
                self.scene.add_triangles(vertices, faces)

    def _tensor(self, array: np.ndarray):
        # float32 as open3d needs; no copy when the caller's array already is (Surface.closest's queries).
        # The ignore: open3d's stubs require dtype and device, which default at runtime.
        return self._o3d.core.Tensor(np.ascontiguousarray(array, dtype=np.float32))  # type: ignore[call-overload]

    def _rays(self, origins: np.ndarray, directions: np.ndarray):
        origins = np.asarray(origins).reshape(-1, 3)
        return self._tensor(np.hstack([origins, np.broadcast_to(directions, origins.shape)]))

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(positions (N, 3) float64 mm, triangle (N,) int64) of the closest surface points to ``points`` (N, 3)."""
        ans = self.scene.compute_closest_points(self._tensor(np.asarray(points).reshape(-1, 3)))
        return ans["points"].numpy().astype(np.float64), ans["primitive_ids"].numpy().astype(np.int64)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """(N,) float64 mm: unsigned distance from each of ``points`` (N, 3) to the surface."""
        return self.scene.compute_distance(self._tensor(np.asarray(points).reshape(-1, 3))).numpy().astype(np.float64)

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(t (N,) float64, triangle (N,) int64) of the first hit of rays ``origins`` (N, 3) along ``directions``
        ((N, 3) or (3,), unit for t in mm); t is inf and the triangle -1 where a ray meets nothing."""
        ans = self.scene.cast_rays(self._rays(origins, directions))
        t = ans["t_hit"].numpy().astype(np.float64)
        triangle = ans["primitive_ids"].numpy().astype(np.int64)
        triangle[~np.isfinite(t)] = -1
        return t, triangle

    def intersections(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                                   np.ndarray]:
        """Every hit along rays ``origins`` (N, 3), ``directions`` (N, 3): (ray (K,) int64, triangle (K,) int64,
        t (K,) float64), grouped by ray."""
        ans = self.scene.list_intersections(self._rays(origins, directions))
        return (ans["ray_ids"].numpy().astype(np.int64), ans["primitive_ids"].numpy().astype(np.int64),
                ans["t_hit"].numpy().astype(np.float64))
