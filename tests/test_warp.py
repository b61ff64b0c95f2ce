"""The thin-plate-spline warp against VTK's vtkThinPlateSplineTransform, its exactness, smoothing and bad input."""
from __future__ import annotations

import numpy as np
import pytest

from workbench.core.errors import WarpError
from workbench.core.geometry import warp as warp_module
from workbench.core.geometry.warp import SimilarityWarp, ThinPlateSpline, landmark_warp

HEAD = 200.0  # mm: the size scale the accuracy goal is stated against


def vtk_tps(source, target, points):
    """VTK's own TPS with basis R (φ(r) = r), the independent reference."""
    from vtkmodules.util.numpy_support import numpy_to_vtk, vtk_to_numpy
    from vtkmodules.vtkCommonCore import vtkPoints
    from vtkmodules.vtkCommonTransforms import vtkThinPlateSplineTransform

    def as_vtk(a):
        p = vtkPoints()
        p.SetData(numpy_to_vtk(np.ascontiguousarray(a, dtype=np.float64), deep=True))
        return p

    tps = vtkThinPlateSplineTransform()
    tps.SetBasisToR()
    tps.SetSourceLandmarks(as_vtk(source))
    tps.SetTargetLandmarks(as_vtk(target))
    tps.Update()
    out = vtkPoints()
    tps.TransformPoints(as_vtk(points), out)
    return vtk_to_numpy(out.GetData()).astype(np.float64)


def head_landmarks(rng, n):
    """n landmarks spread over a head-sized ellipsoid shell, moved by a smooth non-rigid field plus noise."""
    d = rng.normal(size=(n, 3))
    src = d / np.linalg.norm(d, axis=1, keepdims=True) * [75.0, 110.0, 95.0] * rng.uniform(0.85, 1.0, (n, 1))
    tgt = src * [1.05, 0.95, 1.0] + 4.0 * np.sin(src / 40.0) + rng.normal(scale=1.5, size=(n, 3)) + [2, -3, 5]
    return src, tgt


@pytest.mark.parametrize("n, seed", [(8, 0), (60, 1), (150, 2)])
def test_agrees_with_vtk(n, seed):
    rng = np.random.default_rng(seed)
    src, tgt = head_landmarks(rng, n)
    pts = rng.uniform(-130, 130, size=(5000, 3))
    ours = ThinPlateSpline(src, tgt).transform(pts)
    ref = vtk_tps(src, tgt, pts)
    assert np.abs(ours - ref).max() < 1e-6 * HEAD
    # The warp is genuinely non-affine here, so agreement is not trivial.
    affine = np.linalg.lstsq(np.c_[src, np.ones(n)], tgt, rcond=None)[0]
    assert np.abs(np.c_[pts, np.ones(len(pts))] @ affine - ref).max() > 1.0


def test_blocked_multithreaded_evaluation_matches_direct_sum(monkeypatch):
    rng = np.random.default_rng(3)
    src, tgt = head_landmarks(rng, 300)
    # Points on, near and far from the landmarks; small blocks force many blocks and both workers.
    pts = np.vstack([src, src + 1e-9, rng.uniform(-150, 150, size=(9000, 3))])
    monkeypatch.setattr(warp_module, "_BLOCK_BYTES", 8 * 300 * 37)
    tps = ThinPlateSpline(src, tgt)
    got = tps.transform(pts)
    kernel = np.linalg.norm(pts[:, None, :] - src[None, :, :], axis=2)
    direct = kernel @ tps.coefficients + (pts - src.mean(0)) @ tps.linear.T + tps.translation
    assert np.isfinite(got).all()
    assert np.abs(got - direct).max() < 1e-9 * HEAD


def test_interpolates_exactly_and_keeps_side_conditions():
    rng = np.random.default_rng(4)
    src, tgt = head_landmarks(rng, 200)
    tps = ThinPlateSpline(src, tgt)
    assert np.abs(tps.transform(src) - tgt).max() < 1e-9 * HEAD
    c = tps.coefficients
    assert np.abs(c.sum(0)).max() < 1e-9 and np.abs(c.T @ src).max() < 1e-6
    assert tps.bending_energy() > 0


def test_affine_motion_is_reproduced_with_zero_bending():
    rng = np.random.default_rng(5)
    src, _ = head_landmarks(rng, 40)
    a = np.array([[1.1, 0.1, 0.0], [-0.05, 0.9, 0.2], [0.0, 0.1, 1.2]])
    tgt = src @ a.T + [10, -5, 3]
    tps = ThinPlateSpline(src, tgt)
    pts = rng.uniform(-150, 150, (500, 3))
    assert np.abs(tps.transform(pts) - (pts @ a.T + [10, -5, 3])).max() < 1e-8 * HEAD
    assert abs(tps.bending_energy()) < 1e-12


def test_smoothing_relaxes_towards_the_affine_least_squares_fit():
    rng = np.random.default_rng(6)
    src, tgt = head_landmarks(rng, 80)
    residuals = [np.abs(ThinPlateSpline(src, tgt, smoothing=lam).transform(src) - tgt).mean()
                 for lam in (0.0, 1.0, 10.0, 100.0)]
    assert residuals[0] < 1e-9 and all(b > a for a, b in zip(residuals, residuals[1:]))
    affine = np.linalg.lstsq(np.c_[src, np.ones(len(src))], tgt, rcond=None)[0]
    stiff = ThinPlateSpline(src, tgt, smoothing=1e9).transform(src)
    assert np.abs(stiff - np.c_[src, np.ones(len(src))] @ affine).max() < 1e-3
    # λ-smoothing minimises Σ residual² + λ·bending: beats both extremes on that objective.
    lam = 10.0
    smooth = ThinPlateSpline(src, tgt, smoothing=lam)
    objective = ((smooth.transform(src) - tgt) ** 2).sum() + lam * smooth.bending_energy()
    exact_cost = lam * ThinPlateSpline(src, tgt).bending_energy()
    affine_cost = ((np.c_[src, np.ones(len(src))] @ affine - tgt) ** 2).sum()
    assert objective < 0.9 * min(exact_cost, affine_cost)


@pytest.mark.parametrize("source, target, names, message", [
    (np.zeros((5, 3)), np.zeros((6, 3)), None, "differ in number: 5 vs 6"),
    (np.zeros((5, 2)), np.zeros((5, 2)), None, r"\(n, 3\)"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, np.nan], [1, 1, 1]], np.ones((5, 3)), None, "NaN.*rows 3"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, np.inf]], np.ones((5, 3)), None, "rows 4"),
    ([[0, 0, 0], [9, 0, 0], [0, 9, 0], [0, 0, 9], [9, 0, 0]], np.ones((5, 3)), list("abcde"), "b = e"),
    ([[0, 0, 0], [9, 0, 0], [0, 9, 0]], np.ones((3, 3)), None, "at least 4 landmarks; got 3.*similarity"),
    ([[0, 0, 0], [9, 0, 0], [0, 9, 0], [9, 9, 0], [4, 2, 0]], np.ones((5, 3)), None, "coplanar.*affine part"),
])
def test_bad_input_names_the_problem(source, target, names, message):
    src = np.array(source, dtype=float)
    before = src.copy()
    with pytest.raises(WarpError, match=message):
        ThinPlateSpline(src, target, names=names)
    np.testing.assert_array_equal(src, before)


def test_bad_smoothing_and_points():
    src, tgt = head_landmarks(np.random.default_rng(7), 10)
    with pytest.raises(WarpError, match="smoothing"):
        ThinPlateSpline(src, tgt, smoothing=-1)
    tps = ThinPlateSpline(src, tgt)
    with pytest.raises(WarpError, match=r"rows 1"):
        tps.transform([[0, 0, 0], [np.nan, 0, 0]])
    with pytest.raises(WarpError, match="shape"):
        tps.transform(np.zeros((4, 2)))
    assert tps.transform(np.zeros((0, 3))).shape == (0, 3)


def test_similarity_fallback_only_when_asked():
    rng = np.random.default_rng(8)
    plane = np.c_[rng.uniform(-80, 80, (6, 2)), np.zeros(6)]
    rot = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    tgt = 1.2 * plane @ rot.T + [5, 6, 7]
    with pytest.raises(WarpError, match="coplanar"):
        landmark_warp(plane, tgt)
    warp = landmark_warp(plane, tgt, fallback="similarity")
    assert isinstance(warp, SimilarityWarp)
    assert warp.scale == pytest.approx(1.2)
    pts = rng.uniform(-50, 50, (20, 3))
    np.testing.assert_allclose(warp.transform(pts), 1.2 * pts @ rot.T + [5, 6, 7], atol=1e-9)
    three = landmark_warp(plane[:3], tgt[:3], fallback="similarity")
    np.testing.assert_allclose(three.transform(plane[:3]), tgt[:3], atol=1e-9)
    # A well-posed set still gets the spline even when a fallback is allowed.
    src, tgt2 = head_landmarks(rng, 12)
    assert isinstance(landmark_warp(src, tgt2, fallback="similarity"), ThinPlateSpline)
