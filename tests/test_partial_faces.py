"""Partial faces fitted automatically (issue 14 item 3): the pose and scale from the parts that are there, the eyes
and nose as the gate, mid-air landmarks, the coverage stated, and a refusal naming what is missing."""
from __future__ import annotations

import numpy as np
import pytest
from fitting_synth import crop, random_pose, symmetrised_five

from workbench.core.errors import InputError
from workbench.core.fitting import fit_head, partial
from workbench.core.fitting.profile import crop_ends, fit_profile, reference_profile
from workbench.core.fitting.surface import Surface
from workbench.core.geometry.mesh import Mesh
from workbench.core.reference.heads import load_reference

FIVE = ("en_r", "en_l", "prn", "ch_r", "ch_l")


@pytest.fixture(scope="module")
def ref():
    return load_reference("f")


# -- the parts and the mid-air rule ------------------------------------------------------------------------------
def test_missing_parts_name_the_eyes_and_the_nose():
    mouth_only = {"sto": True, "ch_r": True, "ch_l": True, "en_r": False, "ex_r": True, "prn": False}
    assert partial.missing_parts(mouth_only) == ["the nose tip", "the right eye", "the left eye", "the forehead"]
    note = partial.needs_note(mouth_only)
    assert "the nose tip and an eye (both corners)" in note and "the mouth" not in note
    whole = {n: True for n in ("prn", "en_r", "ex_r", "en_l", "ex_l", "sto", "g")}
    assert partial.missing_parts(whole) == [] and partial.needs_note(whole) == ""
    one_eye = dict(whole, en_r=False)
    assert partial.needs_note(one_eye) == ""                       # one whole eye and the nose: enough


def test_a_point_beyond_a_crop_is_mid_air_and_one_off_a_crease_is_not():
    g = np.linspace(-20.0, 20.0, 41)
    x, y = np.meshgrid(g, g)
    v = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    i = np.arange(40)[:, None] * 41 + np.arange(40)[None]
    f = np.r_[np.c_[i.ravel(), i.ravel() + 1, i.ravel() + 41], np.c_[i.ravel() + 1, i.ravel() + 42, i.ravel() + 41]]
    plate = Surface(Mesh(v, f))
    pts = np.array([[0.0, 0.0, 1.5],      # on the data
                     [0.0, 0.0, 3.0],     # 3 mm off the middle (a crease the dense stage leaves): has data
                     [23.0, 0.0, 0.0],    # 3 mm beyond the edge: mid-air although as close
                     [19.5, 0.0, 0.5],    # on the data but at its very edge (a landmark squeezed onto a cut)
                     [17.0, 0.0, 0.5],    # 3 mm inside the edge: has data
                     [0.0, 0.0, 7.0],     # far off
                     [18.3, 0.0, 0.5]])   # 1.7 mm inside: where landmarks beyond a cut were squeezed (1.5-2.0)
    assert partial.with_data(plate, pts).tolist() == [True, True, False, False, True, False, False]


def test_the_outer_edge_is_the_crop_not_a_hole():
    """A plate 40 mm across with a 6 mm hole in the middle (an eye opening): distances count from the plate's
    outer edge only; a point at the hole's rim is 17 mm from it."""
    g = np.linspace(-20.0, 20.0, 41)
    x, y = np.meshgrid(g, g)
    v = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    i = (np.arange(40)[:, None] * 41 + np.arange(40)[None]).ravel()
    f = np.r_[np.c_[i, i + 1, i + 41], np.c_[i + 1, i + 42, i + 41]]
    centre = np.abs(v[f].mean(1)[:, :2]).max(1) < 3.0                   # the hole's triangles
    d = Surface(Mesh(v, f[~centre])).outer_edge_distance(np.array([[0.0, 3.0, 0.0], [19.0, 0.0, 0.0],
                                                                   [0.0, -20.0, 1.0]]))
    assert np.allclose(d, [17.0, 1.0, 1.0], atol=0.3)
    tetra = Mesh(np.eye(4)[:, :3] * 10.0, np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]))
    assert np.isinf(Surface(tetra).outer_edge_distance(np.zeros((1, 3)))).all()     # closed: no edge


# -- the profile's scale from the parts that are there ------------------------------------------------------------
def test_a_profile_cut_under_the_nose_keeps_its_scale(ref):
    """The reference's beyond-the-crop profile points paired with the crop's end and shrank the head onto it
    (this cut: 1.15× off; SIMPOP under the nose: 0.85× the full mask's scale); they have no partner now."""
    lm = ref.skin_landmark_positions()
    shape = reference_profile(Surface(ref.skin), lm)
    cut = shape.yz[shape.yz[:, 0] > lm["sn"][1] - 3.0]
    for scale in (0.9, 1.1):
        fit = fit_profile(cut * scale + [5.0, -3.0], shape.yz, shape.tip)
        assert fit is not None
        assert abs(fit.matrix[0, 0] * scale - 1.0) < 0.03, fit.matrix[0, 0] * scale
        assert fit.residual_mm < 0.3


def test_only_a_profile_cut_short_of_the_reference_has_ends_without_partners(ref):
    lm = ref.skin_landmark_positions()
    shape = reference_profile(Surface(ref.skin), lm)
    assert crop_ends(shape.yz, shape.yz) is None                     # a whole face pairs as before
    under = shape.yz[shape.yz[:, 0] > lm["sn"][1] - 3.0]
    ends = crop_ends(under, shape.yz)
    assert ends is not None and ends.any()
    assert under[ends, 0].max() < under[:, 0].min() + 2.1           # only the cut end, not the forehead's
    brows = shape.yz[shape.yz[:, 0] < lm["en_r"][1] + 12.0]
    ends = crop_ends(brows, shape.yz)
    assert ends is not None and brows[ends, 0].min() > brows[:, 0].max() - 2.1


# -- SIMPOP crops (skipped without ../shared) -----------------------------------------------------------------------
@pytest.fixture(scope="module")
def simpop(ref, scans_dir):
    """SIMPOP_05 and its truth landmarks: the reference fitted to the template with its five landmarks (made
    symmetric), carried by the shared vertex numbering."""
    from workbench.core.io.meshio import read_mesh

    d = scans_dir / "meshmonk-simpop"
    if not (d / "SIMPOP_05.ply").is_file():
        pytest.skip("the SIMPOP faces are not in ../shared")
    tpl = read_mesh(d / "Template.ply", units="mm")[0]
    five = symmetrised_five(tpl, np.loadtxt(d / "TemplateLandmarks.csv", delimiter=","))
    fit = fit_head(tpl, ref, landmarks=dict(zip(FIVE, five)), iterations=2)
    pos, m = fit.head.skin_landmark_positions(), fit.head.standard_to_scan
    names = [n for n, s in fit.head.landmark_status.items() if s in ("placed", "refined")]
    pts = np.array([pos[n] for n in names]) @ m[:3, :3].T + m[:3, 3]
    surf = Surface(tpl)
    _, tri, _ = surf.closest(pts)
    bary = surf.barycentric(tri, pts)
    face = read_mesh(d / "SIMPOP_05.ply", units="mm")[0]
    truth = {n: (face.vertices[face.faces[t]] * b[:, None]).sum(0) for n, t, b in zip(names, tri, bary)}
    return face, truth


def _in_face_frame(result, back, names):
    s = back @ result.head.standard_to_scan
    pos = result.head.skin_landmark_positions()
    return {n: pos[n] @ s[:3, :3].T + s[:3, 3] for n in names}


@pytest.fixture(scope="module")
def under_nose(ref, simpop):
    face, truth = simpop
    part = crop(face, lambda c: c[:, 1] > truth["sn"][1] - 3.0)
    posed, m = random_pose(part, seed=3)
    return fit_head(posed, ref), m, truth


def test_a_face_cut_under_the_nose_in_a_random_pose_is_fitted_with_its_coverage(under_nose):
    """Was refused by the not-a-head gate (the pose put it at 1.42× the full mask's scale, the eyes found
    nothing); now fitted, its nose within a millimetre, the mouth and chin mid-air, the coverage stated."""
    result, m, truth = under_nose
    conf = result.confidence
    assert conf.passed, conf.message()
    got = _in_face_frame(result, np.linalg.inv(m), truth)
    assert np.linalg.norm(got["prn"] - truth["prn"]) < 1.0
    assert {"sto", "li", "pg", "ch_r", "ch_l"} <= set(conf.mid_air)
    assert all(result.head.landmark_status[n] == "mid-air" for n in ("sto", "li", "pg"))
    assert result.head.landmark_status["prn"] == "refined"
    assert 0.2 < conf.coverage < 0.6                         # the mask's upper face of the reference's whole face
    meta = result.head.metadata["fit"]
    assert meta["face_coverage"] == conf.coverage and "sto" in meta["mid_air_landmarks"]


def test_a_face_cut_under_the_nose_keeps_its_eye_corners_within_a_few_mm(under_nose):
    """Cut under the nose, the relief gives three anchors (the nose tip, both inner eye corners): too few for a
    spline, so the joint landmark fit starts from the pose's proposals with the three held. With no anchors at
    all (the gate wanted four) the eye corners came out 3.3-4.8 mm off."""
    result, m, truth = under_nose
    assert set(result.head.metadata["fit"]["anchors"].split(", ")) == {"prn", "en_r", "en_l"}
    got = _in_face_frame(result, np.linalg.inv(m), truth)
    err = {n: float(np.linalg.norm(got[n] - truth[n])) for n in ("prn", "en_r", "en_l", "ex_r", "ex_l", "sn")}
    assert max(err.values()) < 4.0, err
    assert np.median(list(err.values())) < 2.5, err


@pytest.mark.parametrize("below_mm, seed", [(8.0, 4), (8.5, 4), (8.5, 0)])
def test_a_crop_without_eyes_is_refused_naming_them(ref, simpop, below_mm, seed):
    """Nose and mouth, no eyes. Cut 8.5 mm under the eye corners the pose search turns the crop upside down
    (the chin and mouth under the fitted eyes, the nose tip 3 mm off): every check but the nose's relief passed
    that wrong fit (confidence 0.53-1.0, session 11) until the eyes got a relief check of their own."""
    face, truth = simpop
    low = min(truth[n][1] for n in ("en_r", "en_l", "ex_r", "ex_l")) - below_mm
    posed, _ = random_pose(crop(face, lambda c: c[:, 1] < low), seed=seed)
    try:
        result = fit_head(posed, ref)
    except InputError as e:
        assert "eye" in str(e), str(e)
        return
    conf = result.confidence
    assert not conf.passed, "a face without eyes was fitted with confidence"
    eyes = next(c for c in conf.checks if c.name == "eyes")
    # Upright the eyes are mid-air (the relief check says nothing); upside down their relief is not an eye's.
    assert {"en_r", "ex_r"} <= set(conf.mid_air) or (eyes.score < 0.5 and "eye" in eyes.reason), eyes
