"""The fit's self-check (core/fitting/confidence.py), partial faces, and the refusal of bad input."""
from __future__ import annotations

import json

import numpy as np
import pytest
from fitting_synth import GIVEN, crop, face_crops, face_scan, random_pose, smooth_warp, truth_landmarks

from workbench.core.errors import InputError
from workbench.core.fitting import fit as fitmod
from workbench.core.fitting import fit_head
from workbench.core.fitting.confidence import (
    ASYMMETRY_MM,
    THRESHOLD,
    Check,
    FitConfidence,
    has_eyes_and_nose,
    head_sized_parts,
    ramp,
)
from workbench.core.geometry.mesh import Mesh
from workbench.core.reference.heads import load_reference

EYES_NOSE = ("ex_r", "ex_l", "en_r", "en_l", "prn")
CHECKS = {"residual", "explained", "landmark_coverage", "mirror", "asymmetry", "proportions", "wild_measurements",
          "distortion", "nose_mouth", "folds", "other_parts"}


@pytest.fixture(scope="module")
def ref():
    return load_reference("f")


@pytest.fixture(scope="module")
def synthetic(ref):
    truth, skin = truth_landmarks(ref, smooth_warp(ref, seed=2))
    return truth, skin, face_scan(skin, seed=2)


# -- the score ---------------------------------------------------------------------------------------------------
def test_ramp_is_one_at_good_zero_at_bad_and_nan_is_bad():
    assert ramp(1.0, 1.0, 3.0) == 1.0 and ramp(3.0, 1.0, 3.0) == 0.0 and ramp(2.0, 1.0, 3.0) == 0.5
    assert ramp(0.9, 0.8, 0.55) == 1.0 and ramp(0.6, 0.8, 0.55) == pytest.approx(0.2)
    assert ramp(float("nan"), 1.0, 3.0) == 0.0


def test_confidence_is_the_weakest_check_and_says_what_to_do():
    checks = [Check("residual", 0.1, "mm", 1.0, "close"), Check("mirror", 9.0, "mm", 0.2, "not symmetric", "place"),
              Check("other_parts", 1.2, "x", 0.0, "a second face", "crop")]
    conf = FitConfidence(min(c.score for c in checks), checks, 0.8, ["sto"])
    assert not conf.passed and conf.mark == "LOW CONFIDENCE"
    assert [c.name for c in conf.failing()] == ["other_parts", "mirror"]
    msg = conf.message()
    assert "a second face" in msg and "not symmetric" in msg and "close" not in msg
    assert msg.index("crop") < msg.index("place")
    assert json.loads(json.dumps(conf.as_dict()))["mid_air"] == ["sto"]
    ok = FitConfidence(1.0, checks[:1], 1.0)
    assert ok.passed and ok.mark == "" and ok.message() == ""


def test_eyes_and_nose_rule():
    assert has_eyes_and_nose({"prn": True, "en_l": True, "ex_l": True})
    assert not has_eyes_and_nose({"prn": False, "en_l": True, "ex_l": True, "en_r": True, "ex_r": True})
    assert not has_eyes_and_nose({"prn": True, "en_l": True, "ex_r": True})       # no whole eye


def test_head_sized_parts_counts_separate_faces(synthetic):
    _, _, scan = synthetic
    two = Mesh(np.vstack([scan.vertices, scan.vertices + [400.0, 0, 0]]),
               np.vstack([scan.faces, scan.faces + len(scan.vertices)]))
    speck = Mesh(np.vstack([scan.vertices, scan.vertices[:3] + [400.0, 0, 0]]),
                 np.vstack([scan.faces, [[len(scan.vertices), len(scan.vertices) + 1, len(scan.vertices) + 2]]]))
    assert head_sized_parts(scan) == 1 and head_sized_parts(two) == 2 and head_sized_parts(speck) == 1


def test_the_automatic_gate_fits_a_partial_face_with_eyes_and_nose_only():
    # 59 % of the face landmarks (a CT cut under the nose) was refused; with the eyes and the nose it is fitted
    on = {"prn": True, "en_r": True, "ex_r": True, "en_l": True, "ex_l": True, "sto": False, "ch_r": False}
    assert fitmod.PARTIAL_EVIDENCE <= 0.59 < fitmod.NOT_HEAD_EVIDENCE and has_eyes_and_nose(on)


# -- fits --------------------------------------------------------------------------------------------------------
def test_a_good_fit_passes_and_the_head_carries_its_confidence(ref, synthetic):
    truth, _, scan = synthetic
    result = fit_head(scan, ref, landmarks={n: truth[n] for n in GIVEN}, iterations=1)
    conf = result.confidence
    assert CHECKS <= {c.name for c in conf.checks}
    assert conf.passed and conf.score >= THRESHOLD, conf.message()
    assert conf.coverage > 0.9 and not conf.mid_air
    meta = result.head.metadata["fit"]
    assert meta["confidence"] == conf.score and meta["confidence_mark"] == ""
    assert meta["face_coverage"] == conf.coverage
    assert not conf.partial and meta["partial_face"] is False and "PARTIAL FACE" not in conf.summary()


def test_upside_down_landmarks_give_a_wrong_fit_that_is_flagged(ref, synthetic):
    truth, _, scan = synthetic
    # eyes named on the mouth corners and the mouth on the eyes: consistent, on the scan, and upside down
    upside = {"en_r": truth["ch_l"], "en_l": truth["ch_r"], "ch_r": truth["en_l"], "ch_l": truth["en_r"],
              "prn": truth["prn"]}
    result = fit_head(scan, ref, landmarks=upside, iterations=1)
    assert not result.confidence.passed
    assert result.confidence.message()


@pytest.fixture(scope="module")
def plausible(ref):
    """A synthetic face as lopsided as real ones: ``synthetic``'s warp (amplitude 3 mm) leaves its landmarks 5.7 mm
    (median) from their mirror images, at the asymmetry check's own midpoint (confidence.ASYMMETRY_MM), so its
    verdict swung on 0.01 mm with every rebuild; at 1.5 mm it is 2.8 mm, a real face's range."""
    from workbench.core.fitting.confidence import ASYMMETRY_MM, is_face_landmark

    truth, skin = truth_landmarks(ref, smooth_warp(ref, amplitude=1.5, seed=2))
    right = [n for n in truth if n.endswith("_r") and is_face_landmark(n)]
    gap = np.median([np.linalg.norm(truth[n] * [-1.0, 1.0, 1.0] - truth[n[:-2] + "_l"]) for n in right])
    assert gap < ASYMMETRY_MM[0]
    return truth, skin, face_scan(skin, seed=2)


@pytest.mark.parametrize("cut", ["under_nose", "brows", "one_side"])
def test_partial_faces_are_fitted_with_their_coverage(ref, plausible, cut):
    truth, _, scan = plausible
    part = crop(scan, face_crops(truth)[cut])
    placed = {n: truth[n] for n in EYES_NOSE if cut != "one_side" or not n.endswith("_r")}
    placed.update({"n": truth["n"]} if cut == "one_side" else {})
    result = fit_head(part, ref, landmarks=placed, iterations=1)
    conf = result.confidence
    assert conf.passed, conf.message()
    assert 0.2 < conf.coverage < 0.97
    status = result.head.landmark_status
    if cut == "under_nose":           # no mouth, no chin on the scan: those landmarks are the reference's, warped
        assert {"sto", "li", "pg", "ch_r", "ch_l"} <= set(conf.mid_air)
        assert all(status[n] == "mid-air" for n in ("sto", "li", "pg"))
        assert status["prn"] == "placed" and status["sn"] != "mid-air"
    if cut == "one_side":
        assert {"ex_r", "ch_r"} <= set(conf.mid_air) and status["ex_l"] == "placed"
    assert result.head.metadata["fit"]["mid_air_landmarks"] == ", ".join(conf.mid_air)


# -- real data (skipped without ../shared) ---------------------------------------------------------------------
def _simpop(scans_dir, k):
    from workbench.core.io.meshio import read_mesh

    path = scans_dir / "meshmonk-simpop" / f"SIMPOP_{k:02d}.ply"
    if not path.is_file():
        pytest.skip("the SIMPOP faces are not in ../shared")
    return read_mesh(path, units="mm")[0]


@pytest.fixture(scope="module")
def simpop_truth(ref, scans_dir):
    """Truth for the SIMPOP faces: a fit to the template with its five landmarks, carried by vertex numbering."""
    from workbench.core.fitting.confidence import is_face_landmark
    from workbench.core.fitting.surface import Surface
    from workbench.core.io.meshio import read_mesh

    d = scans_dir / "meshmonk-simpop"
    if not (d / "Template.ply").is_file():
        pytest.skip("the SIMPOP template is not in ../shared")
    tpl = read_mesh(d / "Template.ply", units="mm")[0]
    rows = np.loadtxt(d / "TemplateLandmarks.csv", delimiter=",")
    fit = fit_head(tpl, ref, landmarks=dict(zip(("en_r", "en_l", "prn", "ch_r", "ch_l"), rows)), iterations=2)
    pos = fit.head.skin_landmark_positions()
    m = fit.head.standard_to_scan
    names = [n for n in pos if is_face_landmark(n)]
    pts = np.array([pos[n] for n in names]) @ m[:3, :3].T + m[:3, 3]
    surf = Surface(tpl)
    _, tri, dist = surf.closest(pts)
    bary = surf.barycentric(tri, pts)
    return [(n, t, b) for n, t, b, ok in zip(names, tri, bary, dist < 1.0) if ok]


@pytest.mark.parametrize("k,pose", [(2, 1), (4, None), (6, 0)])
def test_simpop_masks_in_random_poses_are_right_or_flagged(ref, scans_dir, simpop_truth, k, pose):
    """Wrong automatic fits of MeshMonk face masks (skin wrapped round the mask, 70-110 mm off) came back with
    exit code 0; now each is right or flagged. (A fit 5 mm off is an accuracy matter the evidence cannot see.)"""
    face = _simpop(scans_dir, k)
    m = np.eye(4)
    if pose is not None:
        face, m = random_pose(face, seed=1000 * k + pose)
    truth = {n: (face.vertices[face.faces[t]] * b[:, None]).sum(0) for n, t, b in simpop_truth}
    try:
        result = fit_head(face, ref)
    except InputError:
        return                                                    # refused: fine
    s = result.head.standard_to_scan
    pos = result.head.skin_landmark_positions()
    err = np.median([np.linalg.norm(pos[n] @ s[:3, :3].T + s[:3, 3] - truth[n]) for n in truth])
    assert err < 10.0 or not result.confidence.passed, f"wrong fit ({err:.0f} mm) accepted"


@pytest.mark.parametrize("name", ["humface", "dummyhead"])
def test_real_scans_fit_automatically_with_confidence(ref, scans_dir, name):
    from workbench.core.io.meshio import read_mesh

    path = scans_dir / "rvcg" / f"{name}.obj"
    if not path.is_file():
        pytest.skip("the rvcg scans are not in ../shared")
    scan, rep = read_mesh(path, units="auto")
    result = fit_head(scan, ref, scale_known=not rep.arbitrary, iterations=2)
    assert result.confidence.passed, result.confidence.message()


# -- bad input through the command line: a refusal naming the reason, no file --------------------------------------
def _run(tmp_path, mesh, *extra):
    from workbench.cli import main
    from workbench.core.io.meshio import write_mesh

    write_mesh(mesh, tmp_path / "scan.ply")
    out = tmp_path / "h.head"
    rc = main(["fit", str(tmp_path / "scan.ply"), "-o", str(out), "--quiet", "--iterations", "1",
               "--metrics", str(tmp_path / "m.json"), *extra])
    return rc, out


def _refused(tmp_path, capsys, mesh, *words, extra=()):
    rc, out = _run(tmp_path, mesh, *extra)
    err = capsys.readouterr().err
    assert rc != 0 and not out.exists() and not (tmp_path / "m.json").exists()
    assert not list(tmp_path.glob("*.tmp*")) and not list(tmp_path.glob(".*"))     # no half-written file
    assert any(w in err for w in words), err
    return err


def test_no_face_at_all_is_refused(tmp_path, capsys):
    import trimesh

    box = trimesh.creation.box((180.0, 240.0, 200.0)).subdivide().subdivide().subdivide()
    _refused(tmp_path, capsys, Mesh(box.vertices, box.faces), "no face", "does not look like")


def test_the_back_of_a_head_is_refused(tmp_path, capsys, ref):
    back = crop(ref.skin, lambda c: c[:, 2] < -20.0)
    _refused(tmp_path, capsys, back, "no face", "the eyes and the nose")


def test_a_bare_skull_is_refused(tmp_path, capsys, ref):
    _refused(tmp_path, capsys, ref.skull, "no face", "skull", "looks wrong")


def test_two_faces_in_one_file_are_refused(tmp_path, capsys, synthetic):
    _, _, scan = synthetic
    two = Mesh(np.vstack([scan.vertices, scan.vertices + [400.0, 0, 0]]),
               np.vstack([scan.faces, scan.faces + len(scan.vertices)]))
    _refused(tmp_path, capsys, two, "two faces")


def test_a_scan_ten_times_off_in_scale_is_refused_naming_the_unit(tmp_path, capsys, synthetic):
    _, _, scan = synthetic
    err = _refused(tmp_path, capsys, scan.with_vertices(scan.vertices * 10.0), "unit", extra=("--units", "mm"))
    assert "--units" in err


def test_accept_low_confidence_writes_the_head_marked(tmp_path, capsys, synthetic):
    from workbench.core.io.headfile import load_head
    from workbench.document.casefile import load_case
    from workbench.report.content import fit_section

    _, _, scan = synthetic
    two = Mesh(np.vstack([scan.vertices, scan.vertices + [400.0, 0, 0]]),
               np.vstack([scan.faces, scan.faces + len(scan.vertices)]))
    rc, out = _run(tmp_path, two, "--accept-low-confidence")
    if rc != 0:
        pytest.skip("no head fitted at all here (refused before the self-check)")
    assert "LOW CONFIDENCE" in capsys.readouterr().err
    meta = load_head(out).metadata["fit"]
    assert meta["confidence_mark"] == "LOW CONFIDENCE" and meta["low_confidence_accepted"] is True
    metrics = json.loads((tmp_path / "m.json").read_text())
    assert metrics["confidence"]["mark"] == "LOW CONFIDENCE" and metrics["confidence"]["accepted_low_confidence"]
    section = fit_section(load_case(str(out)))
    text = json.dumps([section.rows, section.note])
    assert "LOW CONFIDENCE" in text and "face coverage" in text


def test_the_refinement_panel_line_shows_score_coverage_and_mark():
    pytest.importorskip("PySide6")
    from workbench.gui.panels.refinement import confidence_text

    good = FitConfidence(0.9, [Check("residual", 0.1, "mm", 0.9, "close")], 0.62, ["sto", "pg"])
    text = confidence_text(good)
    assert "0.90" in text and "62%" in text and "sto, pg" in text and "LOW CONFIDENCE" not in text
    bad = FitConfidence(0.1, [Check("nose_mouth", 4.0, "mm", 0.1, "the nose is not a nose", "place landmarks")], 0.5)
    text = confidence_text(bad)
    assert "LOW CONFIDENCE" in text and "the nose is not a nose" in text and "place landmarks" in text
    assert confidence_text(None) == ""


# -- what an asymmetric fit is -----------------------------------------------------------------------------------

def _asymmetry_check(head, ref):
    from workbench.core.fitting.confidence import FitAssessment
    from workbench.core.fitting.surface import Surface

    checker = FitAssessment(head, ref, Surface(head.skin))
    checker.asymmetry()
    (check,) = [c for c in checker.checks if c.name == "asymmetry"]
    return check


def test_asymmetry_says_a_turned_frame_from_a_lopsided_face(ref):
    from scipy.spatial.transform import Rotation

    # the reference turned 6° about the vertical: its landmarks are symmetric, the frame is not the face's
    turned = ref.copy()
    turned.skin = ref.skin.with_vertices(ref.skin.vertices @ Rotation.from_euler("y", 6, degrees=True).as_matrix().T)
    check = _asymmetry_check(turned, ref)
    assert check.value > ASYMMETRY_MM[0] and check.score < 1.0              # still a low score: the frame is off
    assert "the face is symmetric but the head's frame (the pose) is off" in check.reason
    assert "turned 6.0°" in check.reason
    # the left half of the face pushed 8 mm forward: lopsided about every mirror plane
    lopsided = ref.copy()
    v = ref.skin.vertices.copy()
    v[v[:, 0] > 5.0, 2] += 8.0
    lopsided.skin = ref.skin.with_vertices(v)
    check = _asymmetry_check(lopsided, ref)
    assert check.value > ASYMMETRY_MM[0] and "the fitted face is lopsided" in check.reason
    # the reference itself: symmetric, nothing more said
    check = _asymmetry_check(ref, ref)
    assert check.value < 0.01 and check.reason.endswith("in mirror image")


def test_the_eyes_relief_check_tells_an_eye_from_a_dome(ref):
    from workbench.core.fitting.confidence import EYE_RADIUS_MM, RELIEF_MM, FitAssessment
    from workbench.core.fitting.surface import Surface

    def eyes_check(head):
        head.skin_fields = {"scan_distance": np.zeros(head.skin.n_vertices)}      # scan data everywhere
        checker = FitAssessment(head, ref, Surface(head.skin))
        checker.relief()
        return next(c for c in checker.checks if c.name == "eyes")

    same = eyes_check(ref.copy())
    assert same.value < 0.01 and same.score == 1.0
    # A dome where the right eye's socket should be (a chin under the fitted eye): no affine map makes it one.
    lm = ref.skin_landmark_positions()
    centre = 0.5 * (lm["en_r"] + lm["ex_r"])
    v = ref.skin.vertices.copy()
    d = np.linalg.norm(v - centre, axis=1)
    near = d < EYE_RADIUS_MM
    v[near, 2] += 20.0 * (1.0 - (d[near] / EYE_RADIUS_MM) ** 2)
    flat = ref.copy()
    flat.skin = ref.skin.with_vertices(v)
    check = eyes_check(flat)
    assert check.value > RELIEF_MM[1] and check.score == 0.0 and "right eye" in check.reason, check
