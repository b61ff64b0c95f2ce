"""The surgery preview (issue 18): bone segments cut from the skull landmarks and moved by the plan, the soft tissue
following, a full head back; refusals of moves past the anatomy and of cuts that miss the bone."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from workbench.cli import main
from workbench.core.errors import InputError
from workbench.core.io.headfile import load_head
from workbench.core.reference.heads import load_reference
from workbench.core.surgery import BoneSegments, CutPlane, FreeSegment, SoftTissueSolve, SurgicalPlan, operate
from workbench.core.surgery.segments import MIN_SEGMENT_VERTICES


@pytest.fixture(scope="module")
def head():
    return load_reference("f")


@pytest.fixture(scope="module")
def solver(head):
    return SoftTissueSolve(head)


def _moved(before, after, name):
    return after.landmark_positions()[name] - before.landmark_positions()[name]


def test_an_empty_plan_leaves_the_head_where_it_was(head, solver):
    result = operate(head, SurgicalPlan(), solver)
    assert result.skin_change.max() < 1e-3
    assert np.abs(result.head.skull.vertices - head.skull.vertices).max() == 0
    assert result.folds == 0


def test_mandibular_advance_moves_the_body_and_the_chin_follows(head, solver):
    result = operate(head, SurgicalPlan(mandible_advance=6), solver)
    out = result.head
    assert np.allclose(_moved(head, out, "pogonion"), [0, 0, 6], atol=1e-9)
    assert np.allclose(_moved(head, out, "supramentale"), [0, 0, 6], atol=1e-9)
    assert np.allclose(out.jaw_hinge, head.jaw_hinge)                       # the condyles stay seated
    assert np.allclose(out.lower_teeth.vertices - head.lower_teeth.vertices, [0, 0, 6])
    assert np.array_equal(out.upper_teeth.vertices, head.upper_teeth.vertices)
    assert np.array_equal(out.skull.vertices, head.skull.vertices)
    pg = _moved(head, out, "pg")[2] / 6.0
    sl = _moved(head, out, "sl")[2] / 6.0
    assert 0.85 < pg <= 1.05 and 0.9 < sl <= 1.1
    depths = result.depth_changes()                                    # the chin and lower lip keep their
    assert abs(depths["pogonion"]["change"]) < 0.2 and abs(depths["supramentale"]["change"]) < 0.2  # thickness
    assert abs(_moved(head, out, "n")).max() < 0.05 and abs(_moved(head, out, "g")).max() < 0.05
    assert result.folds == 0
    assert result.head.metadata["history"][-1]["operation"] == "surgery"
    assert result.head.metadata["history"][-1]["mandible_advance"] == 6.0
    assert np.allclose(out.skin_fields["surgery_change_mm"], result.skin_change)


def test_compiled_and_numpy_relaxation_steps_agree(head, solver, monkeypatch):
    from workbench.core.simulation import kernels

    if kernels.leapfrog_steps is None:
        pytest.skip("numba is not installed: only the numpy steps exist")
    kin = solver.kinematics(BoneSegments(head).plan_pieces(SurgicalPlan(maxilla_advance=4)))
    s = solver.system
    start = np.concatenate([kin.skin_rigid, kin.points[s.drive_slice]])
    runs = []
    for compiled in (True, False):
        if not compiled:
            monkeypatch.setattr(kernels, "leapfrog_steps", None)
        x, v = start.copy(), np.zeros_like(start)
        solver._steps(40, x, v, kin, solver._terms(kin))
        runs.append(x)
    assert np.abs(runs[0] - start).max() > 0.05                            # the steps do move the tissue
    assert np.abs(runs[0] - runs[1]).max() < 1e-6


@pytest.mark.parametrize("sex", ["f", "m"])
def test_maxillary_advance_subnasale_is_held_back_by_the_nasal_framework(sex, head, solver):
    """The nose and columella ride the nasal framework (not the Le Fort I segment): subnasale follows ANS by the
    published 0.6-0.9 (bimaxillary review part III, 2016), the upper lip the incisors by 0.6-1.0, the nose tip
    little; the bone under the nasal base still pushes its skin (no bone through, no fold)."""
    if sex != "f":
        head = load_reference(sex)
        solver = SoftTissueSolve(head)
    result = operate(head, SurgicalPlan(maxilla_advance=5), solver)
    out = result.head
    ratio = {name: _moved(head, out, name)[2] / 5.0 for name in ("sn", "ls", "prn")}
    assert 0.6 <= ratio["sn"] <= 0.9, ratio
    assert 0.6 <= ratio["ls"] <= 1.0, ratio
    assert ratio["prn"] < 0.4, ratio
    assert (result.folds, result.bone_through_skin) == (0, 0)
    assert abs(_moved(head, out, "n")).max() < 0.05


def test_nasal_share_from_the_skin_landmarks(head, solver):
    from workbench.core.surgery.soft_tissue import nasal_share

    lm = head.skin_landmark_positions()
    points = np.array([lm["c'"], lm["sn"], lm["ls"], lm["al_r"], lm["prn"]])
    forward = np.tile([0.0, 0.0, 1.0], (len(points), 1))
    share = nasal_share(lm, points, forward)
    assert share[0] == pytest.approx(1.0) and share[2] == pytest.approx(0.0) and share[3] == pytest.approx(0.0)
    assert 0.3 < share[1] < 0.7 and share[4] == pytest.approx(1.0)
    assert not nasal_share(lm, points, -forward).any()                   # the lip's lining rides the maxilla
    assert not nasal_share({k: v for k, v in lm.items() if k != "c'"}, points, forward).any()
    # A mandibular move is untouched by the share (it only moves Le Fort I weight onto the cranium).
    pieces = BoneSegments(head).plan_pieces(SurgicalPlan(mandible_advance=6))
    skin = solver.system.kin_rest[solver.system.home_slice]
    assert np.allclose(solver.tissue_blend(pieces, skin, solver.nasal), solver.tissue_blend(pieces, skin))


def test_each_lip_rides_its_own_jaw(head, solver):
    """The lips lie 12-16 mm in front of both jaws, so by distance alone the upper lip rode the mandible 40 %: the
    upper lip above the stomion is the maxilla's, the lower lip below it the mandible's, none of it at sto."""
    from workbench.core.surgery.soft_tissue import lip_sides

    lm = head.skin_landmark_positions()
    points = np.array([lm["ls"], lm["li"], lm["sto"], lm["ch_r"], lm["sn"]])
    forward = np.tile([0.0, 0.0, 1.0], (len(points), 1))
    sides = lip_sides(lm, points, forward)
    assert np.allclose(sides, [[1, 0], [0, 1], [0, 0], [0, 0], [1, 0]])
    assert not lip_sides(lm, points, -forward).any()                     # the lining behind the lips
    # In a maxillary advance the upper lip's tissue frame rides the Le Fort I segment whole; in a mandibular one
    # it stays.
    ls = lm["ls"][None]
    for plan, dz in ((SurgicalPlan(maxilla_advance=5), 5.0), (SurgicalPlan(mandible_advance=6), 0.0)):
        blend = solver.tissue_blend(BoneSegments(head).plan_pieces(plan), ls, lips=sides[:1])
        assert blend[0, 2, 3] == pytest.approx(dz, abs=1e-3)


def test_bone_pushed_through_the_face_counts_and_into_the_mouth_does_not(head, solver):
    """The mandible moved 15 mm forward under a skin left where it was: its chin stands out of the face. After a
    6 mm mandibular advance the maxilla beside the molars (8-10 mm from the teeth, on the skin before) comes
    0.6 mm through the cheek's lining, which faces across the mouth: inside the head, not counted."""
    from scipy.spatial import cKDTree

    from workbench.core.geometry.mesh import closest_points
    from workbench.core.surgery.operate import GUM_MM, bone_through_skin, outside_skin

    out = head.copy()
    out.mandible = head.mandible.with_vertices(head.mandible.vertices + [0.0, 0.0, 15.0])
    assert bone_through_skin(head, out) > 20
    result = operate(head, SurgicalPlan(mandible_advance=6), solver)
    skull = result.head.skull.vertices
    teeth = np.vstack([head.upper_teeth.vertices, head.lower_teeth.vertices])
    lining = np.flatnonzero(outside_skin(result.head, skull) & ~outside_skin(head, head.skull.vertices)
                            & (cKDTree(teeth).query(head.skull.vertices)[0] >= GUM_MM))
    assert len(lining) >= 1
    tri, bary, _ = closest_points(result.head.skin, skull[lining])
    normal = np.einsum("nk,nkd->nd", bary, result.head.skin.vertex_normals()[result.head.skin.faces[tri]])
    assert (normal[:, 0] * skull[lining, 0] < 0).all()                  # the skin there faces the midline
    assert result.bone_through_skin == 0


def test_setback_is_the_mirror_of_advance(head, solver):
    result = operate(head, SurgicalPlan(mandible_advance=-6), solver)
    assert np.allclose(_moved(head, result.head, "pogonion"), [0, 0, -6], atol=1e-9)
    assert _moved(head, result.head, "pg")[2] < -5.0


def test_le_fort_advance_and_impaction_carry_the_upper_teeth_and_the_mandible_autorotates(head, solver):
    result = operate(head, SurgicalPlan(maxilla_advance=5, maxilla_impaction=3), solver)
    out = result.head
    assert np.allclose(_moved(head, out, "subspinale"), [0, 3, 5], atol=1e-9)
    assert np.allclose(_moved(head, out, "prosthion"), [0, 3, 5], atol=1e-9)
    assert np.allclose(out.upper_teeth.vertices - head.upper_teeth.vertices, [0, 3, 5])
    assert np.allclose(_moved(head, out, "nasion"), 0) and np.allclose(_moved(head, out, "orbitale_r"), 0)
    assert result.autorotation_deg > 1.0
    lower_tip = np.argmax(head.lower_teeth.vertices[:, 2])
    rise = out.lower_teeth.vertices[lower_tip, 1] - head.lower_teeth.vertices[lower_tip, 1]
    assert rise == pytest.approx(3.0, abs=0.3)                              # the teeth stay in occlusion
    sn = _moved(head, out, "sn")[2] / 5.0
    assert 0.5 < sn < 1.0
    assert -2.0 < result.depth_changes()["prosthion"]["change"] < -0.3     # the upper lip thins over the teeth
    assert result.folds == 0


def test_genioplasty_moves_only_the_chin_below_the_roots(head, solver):
    result = operate(head, SurgicalPlan(genioplasty_advance=4, genioplasty_lengthen=2), solver)
    out = result.head
    assert np.allclose(_moved(head, out, "menton"), [0, -2, 4], atol=1e-9)
    # The cut runs 3 mm below the roots, turned about its exit at the lower border: pogonion, well inside the
    # chin segment, moves with the chin.
    assert np.allclose(_moved(head, out, "pogonion"), [0, -2, 4], atol=1e-9)
    # Supramentale lies above the cut; on the calibrated female its triangle straddles it (the cut 1.1 mm below
    # it at the midline, the incisors' roots reaching below it), so the surface point moves a little with the
    # chin's vertex (0.05 mm of its 4.5 mm; the old head's cut passed clear of its triangle: < 0.001 mm).
    sm = head.skull_landmark_positions()["supramentale"]
    assert BoneSegments(head).chin_plane.height(sm[None])[0] < 0
    assert np.abs(_moved(head, out, "supramentale")).max() < 0.1
    assert np.array_equal(out.lower_teeth.vertices, head.lower_teeth.vertices)
    assert 2.0 < _moved(head, out, "pg")[2] < 4.2


@pytest.mark.parametrize("sex", ["f", "m"])
def test_genioplasty_advance_soft_pogonion_follows_by_the_published_ratio(sex, head, solver):
    """Soft to bony pogonion 0.8-1.05 (isolated genioplasty, 2 years: 6.72 / 6.39 mm); the cut as high as the
    lower roots allow (3 mm below them), pogonion well inside the chin segment."""
    from workbench.core.surgery.segments import CHIN_STEP, ROOT_MARGIN

    if sex != "f":
        head = load_reference(sex)
        solver = SoftTissueSolve(head)
    cuts = BoneSegments(head)
    # within one step of the search, its lever: the teeth lie a little farther from the turn's axis than its front
    assert cuts.chin_plane.height(head.lower_teeth.vertices).max() == pytest.approx(-ROOT_MARGIN, abs=1.1 * CHIN_STEP)
    assert cuts.chin_plane.height(head.skull_landmark_positions()["pogonion"][None])[0] > 5.0
    result = operate(head, SurgicalPlan(genioplasty_advance=5), solver)
    assert 0.8 <= _moved(head, result.head, "pg")[2] / 5.0 <= 1.05
    assert (result.folds, result.bone_through_skin) == (0, 0)


@pytest.mark.parametrize("sex", ["f", "m"])
def test_the_cuts_stand_clear_of_the_teeth_and_their_roots(sex):
    from workbench.core.surgery.segments import ROOT_CLEARANCE

    ref = load_reference(sex)
    cuts = BoneSegments(ref)
    below, front = cuts.lefort_planes
    upper = ref.upper_teeth.vertices
    assert below.height(upper).min() >= ROOT_CLEARANCE and front.height(upper).min() > 0
    assert cuts.chin_plane.height(ref.lower_teeth.vertices).max() <= -ROOT_CLEARANCE
    assert cuts.chin_plane.height(ref.skull_landmark_positions()["menton"][None])[0] > 2.0    # menton in the chin


def test_a_cut_is_moved_clear_of_teeth_with_longer_roots_not_refused(head):
    """Lower teeth 5 mm deeper (longer roots): no turn of the genioplasty cut clears them, so the landmark rule's
    plane is lowered to 3 mm below them, a smaller chin. (5 mm: on the calibrated female reference a turn still
    clears roots 3 or 4 mm deeper; on the build 1.0 head 3 mm sufficed.)"""
    from workbench.core.surgery.segments import CHIN_BACK, CHIN_FRONT, ROOT_MARGIN

    deep = head.copy()
    deep.lower_teeth = head.lower_teeth.with_vertices(head.lower_teeth.vertices - [0.0, 5.0, 0.0])
    ours, theirs = BoneSegments(deep), BoneSegments(head)
    assert ours.chin_plane.height(deep.lower_teeth.vertices).max() == pytest.approx(-ROOT_MARGIN)
    assert MIN_SEGMENT_VERTICES <= ours.chin_mask().sum() < theirs.chin_mask().sum()
    lm = head.skull_landmark_positions()
    front = np.array([0.0, lm["supramentale"][1] + CHIN_FRONT * (lm["menton"][1] - lm["supramentale"][1]),
                      lm["pogonion"][2]])
    back = lm["menton"] + CHIN_BACK * (0.5 * (lm["gonion_r"] + lm["gonion_l"]) - lm["menton"])
    rule = np.cross([1.0, 0.0, 0.0], [0.0, back[1] - front[1], back[2] - front[2]])
    rule = -rule / np.linalg.norm(rule) if rule[1] > 0 else rule / np.linalg.norm(rule)
    assert np.allclose(ours.chin_plane.normal, rule)                                   # lowered, not turned


def test_the_cuts_work_on_the_male_reference_too():
    seg = BoneSegments(load_reference("m"))
    assert seg.lefort_mask().sum() > 100 and seg.chin_mask().sum() > 50
    assert (seg.split_weight > 0.99).sum() > 200


@pytest.mark.parametrize("move", ["mandible_advance", "maxilla_advance", "maxilla_impaction", "genioplasty_advance",
                                  "genioplasty_lengthen", "mandible_rotate"])
def test_moves_past_the_anatomy_are_refused(move):
    with pytest.raises(InputError, match="past the anatomy's limits"):
        SurgicalPlan(**{move: 40.0})


def test_a_closing_rotation_that_drives_the_teeth_together_is_refused(head, solver):
    with pytest.raises(InputError, match="up into the upper teeth"):
        operate(head, SurgicalPlan(mandible_rotate=5), solver)
    operate(head, SurgicalPlan(mandible_rotate=5, maxilla_impaction=5, autorotation=False), solver)   # room made


def test_a_cut_plane_that_misses_the_bone_is_refused(head):
    plane = CutPlane((0.0, -300.0, 0.0), (0.0, -1.0, 0.0))            # 300 mm below the head
    plan = SurgicalPlan(free_segments=(FreeSegment("mandible", plane, (0.0, 0.0, 3.0)),))
    with pytest.raises(InputError, match="misses the mandible"):
        BoneSegments(head).plan_pieces(plan)
    with pytest.raises(InputError):
        FreeSegment("mandible", plane, (0.0, 0.0, 40.0))


def test_a_free_segment_moves_the_bone_on_its_side_of_the_plane(head, solver):
    plane = CutPlane((0.0, -70.0, 0.0), (0.0, -1.0, 0.0))
    plan = SurgicalPlan(free_segments=(FreeSegment("mandible", plane, (0.0, 0.0, 3.0)),))
    out = operate(head, plan, solver).head
    assert np.allclose(_moved(head, out, "menton"), [0, 0, 3], atol=1e-9)
    assert np.allclose(_moved(head, out, "supramentale"), 0, atol=1e-3)


def test_headshop_surgery_writes_the_head_and_exports(tmp_path, capsys):
    out, skin, lms, metrics = (tmp_path / n for n in ("op.head", "op.ply", "op.csv", "op.json"))
    assert main(["surgery", "reference", "--mandible-advance", "6", "--genioplasty-advance", "3", "-o", str(out),
                 "--export-skin", str(skin), "--export-landmarks", str(lms), "--metrics", str(metrics)]) == 0
    head = load_head(out)
    assert head.metadata["history"][-1]["genioplasty_advance"] == 3.0
    assert len(head.muscles) == 24
    rows = list(csv.reader(lms.open()))
    assert rows[0] == ["name", "layer", "x", "y", "z"]
    assert {r[1] for r in rows[1:]} == {"skin", "skull"} and len(rows) == 1 + 60 + 22
    data = json.loads(metrics.read_text())
    assert data["skin_folds"] == 0 and data["landmarks"]["menton"]["dz"] == pytest.approx(9.0)
    assert 0.95 * 9.0 < data["landmarks"]["pogonion"]["dz"] <= 9.0 + 1e-9          # at the chin cut's edge
    assert data["bone_through_skin"] == 0
    change = {m["id"]: m for m in data["measurements"]}
    assert change["t-gn-t"]["change"] > 3.0                             # the arc round the chin grows with it;
    assert abs(change["en-en"]["change"]) < 0.05                         # the eyes do not move
    assert skin.stat().st_size > 0
    assert main(["measure", str(out)]) == 0


def test_headshop_surgery_refuses_bad_input_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "op.head"
    assert main(["surgery", "reference", "--mandible-advance", "40", "-o", str(out)]) == 1
    assert "past the anatomy's limits" in capsys.readouterr().err
    assert main(["surgery", "reference", "-o", str(out)]) == 1
    assert main(["surgery", "reference", "--cut", "mandible:0,-300,0:0,-1,0", "--cut-move", "0,0,3",
                 "-o", str(out)]) == 1
    assert "misses the mandible" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_the_profile_overlay_shows_the_chin_come_forward(head, solver):
    from workbench.commands.surgery import midline_profile, profile_overlay

    after = operate(head, SurgicalPlan(mandible_advance=6), solver).head
    pg = head.skin_landmark_positions()["pg"]
    a, b = midline_profile(head), midline_profile(after)
    at = lambda line: line[np.argmin(np.abs(line[:, 1] - pg[1])), 0]   # noqa: E731  profile depth at pg's height
    assert 5.0 < at(b) - at(a) < 6.5
    n = head.skin_landmark_positions()["n"]
    assert abs(b[np.argmin(np.abs(b[:, 1] - n[1])), 0] - a[np.argmin(np.abs(a[:, 1] - n[1])), 0]) < 0.05
    image = profile_overlay(head, after, (320, 320))
    assert image.shape == (320, 320, 3)
    red = (image[:, :, 0] > 150) & (image[:, :, 1] < 80)
    grey = (image[:, :, 0] == 150) & (image[:, :, 1] == 150)
    assert red.sum() > 100 and grey.sum() > 20


def test_a_head_derived_by_a_warp_is_operated_alike(head, solver):
    """A derived head (the reference scaled by 0.9) gets its cuts from its own landmarks: the bone moves the same
    millimetres and the chin follows in the same proportion."""
    from workbench.core.geometry.warp import SimilarityWarp

    src = np.array([[0.0, 0, 0], [100, 0, 0], [0, 100, 0], [0, 0, 100]])
    small = head.warped(SimilarityWarp(src, 0.9 * src))
    plan = SurgicalPlan(mandible_advance=5)
    ours = operate(small, plan)
    theirs = operate(head, plan, solver)
    assert np.allclose(_moved(small, ours.head, "pogonion"), [0, 0, 5], atol=1e-9)
    ratio = lambda r: _moved(r.before, r.head, "pg")[2] / 5.0          # noqa: E731
    assert abs(ratio(ours) - ratio(theirs)) < 0.05
    assert ours.folds == 0 and ours.bone_through_skin == 0


@pytest.mark.parametrize("move", ["mandible_advance", "maxilla_advance", "maxilla_impaction", "genioplasty_advance",
                                  "genioplasty_lengthen"])
def test_every_single_move_to_its_limits_leaves_no_fold_and_no_bone_through_skin(head, solver, move):
    from workbench.core.surgery import LIMITS

    for amount in LIMITS[move]:
        result = operate(head, SurgicalPlan(**{move: amount}), solver)
        assert (result.folds, result.bone_through_skin) == (0, 0), (move, amount)
