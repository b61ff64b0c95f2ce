"""Joint landmark fit (core/fitting/landmark_fit.py) and warp-assisted placement from few landmarks."""
from __future__ import annotations

import numpy as np
import pytest
from fitting_synth import GIVEN, face_scan, smooth_warp, truth_landmarks

from workbench.core.fitting import landmark_fit as lf
from workbench.core.fitting.predict import landmark_warp_from, predict_landmarks, reference_landmarks
from workbench.core.fitting.surface import Surface
from workbench.core.geometry.warp import ThinPlateSpline

FACE = ("ex_r", "ex_l", "en_r", "en_l", "ch_r", "ch_l", "sn", "pg", "al_r", "al_l", "ls", "li")


@pytest.fixture(scope="module")
def ref():
    from workbench.core.reference.heads import load_reference

    return load_reference()


def _synthetic(ref, seed):
    truth, skin = truth_landmarks(ref, smooth_warp(ref, seed=seed))
    return truth, Surface(face_scan(skin, seed=seed), orient=True)


def test_tps_operator_is_the_spline(ref):
    names, pos, _ = reference_landmarks(ref)
    rng = np.random.default_rng(0)
    target = pos * 1.03 + rng.normal(0, 2.0, pos.shape)
    m, bend = lf.tps_operator(pos, ref.skin.vertices)
    want = ThinPlateSpline(pos, target).transform(ref.skin.vertices)
    assert np.abs(m @ target - want).max() < 1e-6
    # bending energy: none for an affine map, positive for a bent one
    affine = pos @ np.array([[1.1, 0.1, 0], [0, 0.9, 0.05], [0, 0, 1.0]]) + [3, -2, 1]
    assert abs(np.einsum("nd,nm,md->", affine, bend, affine)) < 1e-6
    assert np.einsum("nd,nm,md->", target, bend, target) > 1e-3


def test_joint_fit_moves_a_far_off_mouth_corner(ref):
    # seed 4 of the random warp widens the mouth: the spline of the 14 placed landmarks leaves ch_l 7.6 mm off
    truth, surface = _synthetic(ref, 4)
    names, pos, _ = reference_landmarks(ref)
    idx = [names.index(n) for n in GIVEN]
    start = landmark_warp_from(pos[idx], np.array([truth[n] for n in GIVEN]), list(GIVEN)).transform(pos)
    fixed = np.isin(np.arange(len(names)), idx)
    fit = lf.fit_landmarks(ref.skin, pos, start, surface, fixed)
    true = np.array([truth[n] for n in names])
    e0, e1 = (np.linalg.norm(p - true, axis=1) for p in (start, fit.positions))
    face = [names.index(n) for n in FACE]
    k = names.index("ch_l")
    # measured: ch_l 7.62 → 2.75 mm, face mean 2.93 → 1.02 mm; the placed landmarks do not move
    assert e0[k] > 6.0 and e1[k] < 0.5 * e0[k], (e0[k], e1[k])
    assert e1[face].mean() < 0.5 * e0[face].mean()
    assert np.abs(fit.positions[fixed] - start[fixed]).max() < 1e-6
    assert fit.skin.shape == ref.skin.vertices.shape and fit.steps >= 3


@pytest.mark.parametrize("placed", [("ex_r", "en_r", "en_l", "ex_l", "ch_r"), ("ex_r", "en_r", "en_l", "ex_l", "prn")])
def test_few_landmarks_on_the_face_keep_the_head_in_place(ref, placed):
    # eye corners and one more lie nearly in a plane: a plain spline put the nose tip 200-300 mm off (rvcg scans)
    truth, surface = _synthetic(ref, 0)
    pred = predict_landmarks(ref, {n: truth[n] for n in placed}, surface).as_dict()
    err = {n: float(np.linalg.norm(pred[n] - truth[n])) for n in ("prn", "ch_l", "ch_r", "pg", "op", "v")
           if n not in placed}
    # measured: prn 0.3, ch 0.2-0.8, pg 1.1-1.2, op 3.2-3.9, v 1.7-3.2 mm
    assert max(err.get("prn", 0), err["ch_l"], err["pg"]) < 2.0, err
    assert err["op"] < 10.0 and err["v"] < 10.0, err


def test_all_landmarks_placed_keeps_them_and_fits_nothing(ref, monkeypatch):
    # nothing is free: the joint fit and the patches (about 0.7 s) would only be thrown away
    import workbench.core.fitting.predict as predict

    truth, surface = _synthetic(ref, 0)
    names = reference_landmarks(ref)[0]
    called = []
    monkeypatch.setattr(predict, "match_landmarks", lambda *a, **k: called.append(1))
    pred = predict_landmarks(ref, {n: truth[n] for n in names}, surface)
    assert not called and set(pred.status) == {"placed"}
    assert np.array_equal(pred.positions, np.array([truth[n] for n in names], float))
    assert (pred.confidence == 1.0).all() and np.isfinite(pred.distance).all()


def test_three_held_landmarks_refine_a_start_of_every_landmark(ref):
    """predict_from: a start for every landmark (an automatic fit's proposals, here the truth shifted 3 mm at
    random) and three held (the nose tip and the inner eye corners, what a face cut under the nose anchors): the
    held ones stay, the rest come closer to the truth."""
    from workbench.core.fitting.predict import predict_from

    truth, surface = _synthetic(ref, 1)
    names = reference_landmarks(ref)[0]
    true = np.array([truth[n] for n in names])
    start = true + np.random.default_rng(1).normal(0.0, 3.0 / np.sqrt(3.0), true.shape)
    held = ("prn", "en_r", "en_l")
    pred = predict_from(ref, {n: truth[n] for n in held}, start, surface)
    got = pred.as_dict()
    assert all(np.array_equal(got[n], truth[n]) and pred.status[names.index(n)] == "placed" for n in held)
    face = [names.index(n) for n in FACE]
    e0, e1 = (np.linalg.norm(p[face] - true[face], axis=1) for p in (start, pred.positions))
    assert np.median(e1) < 0.6 * np.median(e0), (np.median(e0), np.median(e1))
    # on the scan, snapped (a mouth corner in its crease may stay 1-2 mm off it: mid-air, as with 4 placed)
    assert sum(pred.status[i] == "predicted" for i in face) >= 9
