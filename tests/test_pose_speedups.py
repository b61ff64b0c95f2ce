"""The pose search's shortcuts give the answers of the plain computations: distance lower bounds, skipped exact
queries, the batched similarity fits (3D from moments, 2D profile starts in one batch)."""
from __future__ import annotations

import numpy as np
import pytest
from fitting_synth import face_scan, smooth_warp, truth_landmarks
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from workbench.core.fitting import align, profile
from workbench.core.fitting.surface import DistanceBound, Surface
from workbench.core.geometry import similarity as sim


@pytest.fixture(scope="module")
def ref():
    from workbench.core.reference.heads import load_reference

    return load_reference()


@pytest.fixture(scope="module")
def scan(ref):
    _, skin = truth_landmarks(ref, smooth_warp(ref, seed=0))
    return Surface(face_scan(skin, seed=0), orient=True)


def test_distance_bound_is_certain_and_close(scan):
    rng = np.random.default_rng(0)
    lo, hi = scan.mesh.vertices.min(0), scan.mesh.vertices.max(0)
    span = hi - lo
    pts = np.vstack([rng.uniform(lo - 0.3 * span, hi + 0.3 * span, (4000, 3)),   # in and around the grid
                     rng.uniform(lo - 3 * span, hi + 3 * span, (500, 3)),         # mostly outside it
                     scan.sample(500, seed=1)[0]])                                # on the surface
    bound = DistanceBound(scan.mesh)
    lb, exact = bound.query(pts), scan.closest(pts)[2]
    assert (lb <= exact).all(), (exact - lb).min()
    # not a bound by name only: inside the grid mostly as tight as its construction allows, the two half-diagonals
    # it subtracts plus twice the point's offset from its voxel centre (exact where triangles are under a voxel;
    # occupied voxels are those of triangles' boxes, so near a large triangle it is looser; outside the grid, the
    # distance to the bounding box); on the surface the float error only; far from zero away from the surface
    inside = ((pts > bound.lo) & (pts < bound.hi)).all(1)
    gap = (exact - lb)[inside]
    u = (pts[inside] - bound.origin) / bound.step
    slack = (np.sqrt(3.0) + 2.0 * np.linalg.norm(u - np.floor(u) - 0.5, axis=1)) * bound.step
    on = exact[inside] < 1e-3 * bound.step
    assert inside.sum() > 1000 and on.sum() == 500 and gap[on].max() < 1e-3 * bound.step
    assert np.median(gap[~on] / slack[~on]) < 1.0, np.median(gap[~on] / slack[~on])
    assert (lb > 0.5 * exact)[inside & (exact > 10 * bound.step)].mean() > 0.9
    assert (lb[~inside] > 0).mean() > 0.5
    assert bound.query(np.array([[np.nan, 0.0, 0.0]]))[0] == 0.0


def test_closest_beyond_answers_every_point_that_may_lie_within_the_limit(scan):
    rng = np.random.default_rng(1)
    lo, hi = scan.mesh.vertices.min(0), scan.mesh.vertices.max(0)
    pts = rng.uniform(lo - 40.0, hi + 40.0, (3000, 3))
    limit = rng.uniform(2.0, 30.0, len(pts))
    pos, face, dist = scan.closest_beyond(pts, limit)
    p0, f0, d0 = scan.closest(pts)
    asked = np.isfinite(dist)
    assert (d0[~asked] >= limit[~asked]).all()                       # a skipped point is beyond its limit …
    assert asked.sum() < 0.8 * len(pts) and (d0 < limit).sum() > 100  # … and skipping happens, not everywhere
    assert np.array_equal(dist[asked], d0[asked]) and np.array_equal(face[asked], f0[asked])
    assert np.array_equal(pos[~asked], pts[~asked])


def test_fit_batch_parts_is_the_fit_of_the_joined_pairs():
    rng = np.random.default_rng(2)
    b, n, m = 5, 300, 200
    shared_src = rng.normal(0, 50, (n, 3)) + 1e4                    # far from the origin: precision is kept
    rot = Rotation.random(b, random_state=3).as_matrix()
    dst_a = 1.1 * np.matmul(shared_src, rot.transpose(0, 2, 1)) + rng.normal(0, 1, (b, n, 3))
    src_b = rng.normal(0, 50, (b, m, 3)) + 1e4
    shared_dst = rng.normal(0, 50, (m, 3))
    w_a, w_b = (rng.random((b, n)) < 0.7).astype(float), (rng.random((b, m)) < 0.5).astype(float)
    got = sim.fit_batch_parts([(shared_src, dst_a, w_a), (src_b, shared_dst, w_b)])
    want = sim.fit_batch(np.concatenate([np.broadcast_to(shared_src, (b, n, 3)), src_b], 1),
                         np.concatenate([dst_a, np.broadcast_to(shared_dst, (b, m, 3))], 1),
                         np.concatenate([w_a, w_b], 1))
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, w, rtol=1e-9, atol=1e-9)
    s1, r1, _ = sim.fit_batch_parts([(shared_src, dst_a, w_a)])        # part a alone: its similarity back
    assert np.abs(s1 - 1.1).max() < 1e-3 and np.abs(r1 - rot).max() < 5e-3


def test_exact_icp_skips_queries_without_changing_the_pose(ref, scan, monkeypatch):
    refs = Surface(ref.skin)
    q, qf = scan.sample(1500, seed=4)
    p, pf = refs.sample(1500, seed=5)
    b = 6
    rng = np.random.default_rng(6)
    s = rng.uniform(0.9, 1.1, b)
    r = Rotation.from_rotvec(rng.normal(0, 0.15, (b, 3))).as_matrix()
    t = rng.normal(0, 8.0, (b, 3))
    trim = np.array([0.6, 0.3] * (b // 2))
    asked = []
    real = Surface.closest
    monkeypatch.setattr(Surface, "closest", lambda self, x: asked.append(len(x)) or real(self, x))
    args = (scan, refs, q, scan.normals[qf], p, refs.normals[pf], s, r, t, trim)
    skipping = align._icp(*args, steps=4)
    n_skipping = sum(asked)
    asked.clear()
    monkeypatch.setattr(Surface, "lower_bound", lambda self, x: np.zeros(len(np.reshape(x, (-1, 3)))))
    monkeypatch.setattr(Surface, "lower_bound_step", lambda self: 1.0)
    everything = align._icp(*args, steps=4)                           # no bound: every point is queried
    for a, e in zip(skipping, everything):
        np.testing.assert_allclose(a, e, rtol=0, atol=1e-9)
    assert n_skipping < sum(asked), (n_skipping, sum(asked))


def test_profile_starts_in_one_batch_run_as_each_alone():
    rng = np.random.default_rng(7)
    u = np.linspace(-1.0, 1.0, 400)
    ref_yz = np.c_[120.0 * u, 25.0 * np.exp(-12 * u ** 2) + 10 * np.sin(3 * u)]   # a nose-like bump
    ang = 0.1
    rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
    scan_yz = (ref_yz[50:380] - [5.0, 3.0]) @ rot / 1.05 + rng.normal(0, 0.3, (330, 2))
    tree_ref, tree_scan = cKDTree(ref_yz), cKDTree(scan_yz)
    h = 5
    s0 = rng.uniform(0.85, 1.15, h)
    a0 = rng.normal(0, 0.1, h)
    r0 = np.stack([np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]) for a in a0])
    t0 = rng.normal(0, 4.0, (h, 2))
    batch = profile._icp2d_batch(s0, r0, t0, scan_yz, ref_yz, tree_ref, tree_scan, steps=30)
    for i in range(h):
        alone = profile._icp2d_batch(s0[i:i + 1], r0[i:i + 1], t0[i:i + 1], scan_yz, ref_yz, tree_ref, tree_scan,
                                     steps=30)
        # The same ICP from the same start: equal to the solver's precision (1e-3 relative, 1 µm), far below the
        # 0.3 mm noise; a batch that mixed up its starts differs by tenths. Bit equality depends on the BLAS.
        for x, y in zip(batch, alone):
            np.testing.assert_allclose(x[i], y[0], rtol=1e-3, atol=1e-3)
    assert batch[3].min() < 1.0                                      # a start did find the profile


def test_a_moved_surface_is_the_surface_built_afresh(scan):
    m = sim.matrix(1.3, Rotation.from_rotvec([0.2, -0.4, 0.1]).as_matrix(), np.array([5.0, -3.0, 40.0]))
    carried = scan.border                                             # found once, on the first surface
    moved = scan.moved(sim.apply(m, scan.mesh.vertices))
    fresh = Surface(moved.mesh)
    assert moved.border is carried and np.array_equal(carried, fresh.border) and carried.sum() > 50
    assert np.array_equal(moved.normals, fresh.normals)
    pts = fresh.sample(500, seed=3)[0] + 2.0
    for a, b in zip(moved.closest(pts), fresh.closest(pts)):
        assert np.array_equal(a, b)


def test_the_reference_surface_is_built_once_per_reference(ref):
    from workbench.core.fitting.fit import reference_surface

    first = reference_surface(ref.skin)
    assert reference_surface(ref.skin.copy()) is first                # the same skin, another copy of it
    bigger = reference_surface(ref.skin.with_vertices(ref.skin.vertices * 1.01))
    assert bigger is not first and np.allclose(bigger.mesh.vertices, ref.skin.vertices * 1.01)
    assert np.array_equal(first.mesh.vertices, ref.skin.vertices)


def test_a_turned_surface_answers_as_the_surface_built_turned(scan):
    rot = Rotation.from_rotvec([0.3, 0.0, 0.0]).as_matrix()          # a lean, as profile_features.Lean turns
    turned, fresh = scan.turned(rot), Surface(scan.mesh.with_vertices(scan.mesh.vertices @ rot.T))
    assert np.allclose(turned.mesh.vertices, fresh.mesh.vertices) and np.allclose(turned.normals, fresh.normals)
    pts = fresh.sample(800, seed=4)[0] + np.random.default_rng(4).normal(0.0, 3.0, (800, 3))
    (pa, fa, da), (pb, fb, db) = turned.closest(pts), fresh.closest(pts)
    # the same closest points; only the float32 rounding of the queries (in the other frame) differs
    assert np.abs(da - db).max() < 1e-4 and np.linalg.norm(pa - pb, axis=1).max() < 1e-3
    tri = scan.mesh.faces
    touching = (tri[fa][:, :, None] == tri[fb][:, None, :]).any((1, 2))   # a tie on a shared edge or vertex
    assert (fa == fb).mean() > 0.9 and touching.all()
    o = pts + [0.0, 0.0, 200.0]
    (ta, ha), (tb, hb) = turned.cast(o, np.array([0.0, 0.0, -1.0])), fresh.cast(o, np.array([0.0, 0.0, -1.0]))
    assert np.isfinite(ta).sum() > 400 and np.array_equal(np.isfinite(ta), np.isfinite(tb))
    hit = np.isfinite(ta)
    assert np.abs(ta[hit] - tb[hit]).max() < 1e-3 and (ha == hb).mean() > 0.9
    assert turned.border is scan.border


def test_closest_within_answers_every_point_the_limit_can_reach(scan):
    rng = np.random.default_rng(5)
    lo, hi = scan.mesh.vertices.min(0), scan.mesh.vertices.max(0)
    pts = rng.uniform(lo - 60.0, hi + 60.0, (3000, 3))               # about half beyond the box and 8 mm
    pos, face, dist = scan.closest_within(pts, 8.0)
    exact = scan.closest(pts)
    asked = np.isfinite(dist)
    assert 0.2 < asked.mean() < 0.9
    assert np.array_equal(pos[asked], exact[0][asked]) and np.array_equal(face[asked], exact[1][asked])
    assert (exact[2][~asked] > 8.0).all()                               # what was skipped lies beyond the limit
    assert np.array_equal(pos[~asked], pts[~asked])
