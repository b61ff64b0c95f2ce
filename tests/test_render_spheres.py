"""render.scene.sphere_tiles / sphere_points: the landmark spheres of the render scene and the workbench viewer."""
from __future__ import annotations

import numpy as np

from workbench.render.scene import sphere_points, sphere_tiles


def test_sphere_tiles_put_a_sphere_of_the_radius_on_each_point():
    pts = np.array([[0.0, 0.0, 0.0], [10.0, -5.0, 2.0], [100.0, 40.0, -30.0]])
    poly = sphere_tiles(pts, 1.5, normals=True)
    v = np.asarray(poly.points).reshape(len(pts), -1, 3)
    assert v.shape[1] > 20 and poly.n_cells == len(pts) * (poly.n_cells // len(pts))
    np.testing.assert_allclose(np.linalg.norm(v - pts[:, None], axis=2), 1.5, atol=1e-9)
    np.testing.assert_allclose(v.mean(1), pts, atol=1e-9)
    normals = np.asarray(poly.point_data["Normals"]).reshape(v.shape)
    np.testing.assert_allclose(normals, (v - pts[:, None]) / 1.5, atol=1e-9)
    # each sphere's triangles use its own points only
    cells = np.asarray(poly.faces).reshape(-1, 4)[:, 1:] // v.shape[1]
    assert (cells == cells[:, :1]).all() and np.array_equal(np.unique(cells), np.arange(len(pts)))
    # moving in place gives the same points as tiling anew, and no normals unless asked
    moved = pts + [1.0, 2.0, 3.0]
    np.testing.assert_allclose(sphere_points(moved, 1.5), np.asarray(sphere_tiles(moved, 1.5).points), atol=1e-12)
    assert "Normals" not in sphere_tiles(pts, 1.5).point_data
