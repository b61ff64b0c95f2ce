"""geometry.raycast.RayScene, the one wrapper around open3d's RaycastingScene: the answers of open3d itself,
converted to float64/int64, with misses marked."""
import numpy as np
import open3d as o3d

from workbench.core.geometry.mesh import Mesh
from workbench.core.geometry.raycast import RayScene


def _cube(offset=0.0) -> Mesh:
    v = np.array([[x, y, z] for x in (0, 10) for y in (0, 10) for z in (0, 10)], float) + offset
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return Mesh(v, f, "cube")


def _open3d(mesh: Mesh):
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                        o3d.core.Tensor(mesh.faces.astype(np.uint32)))
    return scene


def test_closest_points_and_distances_are_open3d_s_bit_for_bit():
    mesh, rng = _cube(), np.random.default_rng(1)
    pts = rng.normal(5.0, 8.0, (200, 3))
    pos, tri = RayScene(mesh).closest(pts)
    ans = _open3d(mesh).compute_closest_points(o3d.core.Tensor(pts.astype(np.float32)))
    assert pos.dtype == np.float64 and tri.dtype == np.int64
    assert np.array_equal(pos, ans["points"].numpy().astype(np.float64))
    assert np.array_equal(tri, ans["primitive_ids"].numpy())
    dist = RayScene(mesh).distance(pts)
    assert np.array_equal(dist, _open3d(mesh).compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy())
    inside = np.all((pts > 0) & (pts < 10), axis=1)
    assert np.allclose(dist[~inside], np.linalg.norm(pts - pos, axis=1)[~inside], atol=1e-4)


def test_a_ray_cast_gives_the_hit_distance_and_triangle_and_marks_a_miss():
    t, tri = RayScene(_cube()).cast(np.array([[5.0, 5.0, 30.0], [50.0, 5.0, 30.0]]), (0.0, 0.0, -1.0))
    assert t[0] == 20.0 and tri[0] in (10, 11)           # the z = 10 face, 20 mm below the origin
    assert t[1] == np.inf and tri[1] == -1


def test_several_meshes_share_one_scene_and_empty_ones_add_nothing():
    near, far = _cube(), _cube(100.0)
    empty = Mesh(np.zeros((0, 3)), np.zeros((0, 3), int))
    scene = RayScene(near, empty, far)
    t, tri = scene.cast(np.array([[5.0, 5.0, 130.0], [105.0, 105.0, 130.0]]), (0.0, 0.0, -1.0))
    assert t.tolist() == [120.0, 20.0] and set(tri.tolist()) <= {10, 11}    # each mesh's own triangle ids


def test_every_intersection_along_a_ray_is_listed():
    ray, tri, t = RayScene(_cube()).intersections(np.array([[5.0, 5.0, -5.0]]), np.array([[0.0, 0.0, 1.0]]))
    assert ray.tolist() == [0, 0] and sorted(t.tolist()) == [5.0, 15.0] and len(set(tri.tolist())) == 2
