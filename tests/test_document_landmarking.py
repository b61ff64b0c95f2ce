"""The landmarking rules of the document (no Qt): the stale-prediction rule, and the edits the jobs make."""
from __future__ import annotations

import numpy as np

from workbench.document import Case, CommandStack, MoveLandmark, PlacedLandmark, PlaceLandmark, SetLandmarks
from workbench.document.landmarking import (
    PredictionJob,
    accept_predicted,
    automatic_landmarks,
    placement,
    prediction_basis,
    prediction_fate,
    predictions_to_set,
)

POSITIONS = {"prn": (0.0, 0.0, 10.0), "en_r": (-15.0, 30.0, 0.0), "en_l": (15.0, 30.0, 0.0), "sn": (0.0, -10.0, 5.0)}


def _case_with(*names: str) -> tuple[Case, CommandStack]:
    case = Case()
    stack = CommandStack(case)
    for n in names:
        stack.push(PlaceLandmark(n, POSITIONS[n]))
    return case, stack


def _job(case: Case) -> PredictionJob:
    return PredictionJob(case, prediction_basis(case))


def test_a_result_for_the_case_as_it_is_is_applied():
    case, _ = _case_with("prn", "en_r", "en_l")
    job = _job(case)
    fate = prediction_fate(job, newest=job, case=case, asked_again=False)
    assert (fate.apply, fate.rerun) == (True, False)


def test_a_result_superseded_by_a_newer_job_is_dropped_and_not_rerun():
    case, _ = _case_with("prn", "en_r", "en_l")
    old, new = _job(case), _job(case)
    fate = prediction_fate(old, newest=new, case=case, asked_again=True)
    assert (fate.apply, fate.rerun) == (False, False)
    assert not prediction_fate(old, newest=None, case=case, asked_again=False).apply


def test_a_result_for_a_case_replaced_meanwhile_is_dropped_and_reruns_only_when_asked_in_the_new_one():
    old_case, _ = _case_with("prn", "en_r", "en_l")
    job = _job(old_case)
    new_case, _ = _case_with("prn", "en_r", "en_l")      # the same landmarks, but another case
    assert prediction_fate(job, newest=job, case=new_case, asked_again=False) == \
        prediction_fate(job, newest=job, case=Case(), asked_again=False)
    fate = prediction_fate(job, newest=job, case=new_case, asked_again=False)
    assert (fate.apply, fate.rerun) == (False, False)
    fate = prediction_fate(job, newest=job, case=new_case, asked_again=True)
    assert (fate.apply, fate.rerun) == (False, True)


def test_a_result_after_another_placement_is_dropped_and_predicted_again():
    case, stack = _case_with("prn", "en_r", "en_l")
    job = _job(case)
    stack.push(PlaceLandmark("sn", POSITIONS["sn"]))
    fate = prediction_fate(job, newest=job, case=case, asked_again=False)
    assert (fate.apply, fate.rerun) == (False, True)


def test_a_result_after_a_move_is_dropped_and_predicted_again():
    case, stack = _case_with("prn", "en_r", "en_l")
    job = _job(case)
    stack.push(MoveLandmark("prn", (0.0, 1.0, 10.0)))
    assert prediction_fate(job, newest=job, case=case, asked_again=False).rerun
    stack.undo()                                            # back where the job started: the result is good again
    assert prediction_fate(job, newest=job, case=case, asked_again=False).apply


def test_a_result_asked_for_again_meanwhile_is_dropped_and_predicted_again():
    case, _ = _case_with("prn", "en_r", "en_l")
    job = _job(case)
    fate = prediction_fate(job, newest=job, case=case, asked_again=True)
    assert (fate.apply, fate.rerun) == (False, True)


def test_a_result_after_an_undo_to_fewer_than_three_placed_is_dropped_and_not_rerun():
    case, stack = _case_with("prn", "en_r", "en_l")
    job = _job(case)
    stack.undo()
    assert sorted(case.landmarks) == ["en_r", "prn"]
    fate = prediction_fate(job, newest=job, case=case, asked_again=True)
    assert (fate.apply, fate.rerun) == (False, False)


def test_a_failure_is_shown_for_the_case_it_ran_for_and_reruns_when_asked_again():
    case, _ = _case_with("prn", "en_r", "en_l")
    job = _job(case)
    assert prediction_fate(job, newest=job, case=case, asked_again=False, failed=True) == \
        prediction_fate(job, newest=job, case=case, asked_again=False)
    fate = prediction_fate(job, newest=job, case=case, asked_again=True, failed=True)
    assert (fate.apply, fate.rerun) == (True, True)
    fate = prediction_fate(job, newest=job, case=Case(), asked_again=False, failed=True)
    assert (fate.apply, fate.rerun) == (False, False)


def test_the_basis_is_the_placed_and_the_locked_landmarks():
    case, stack = _case_with("prn", "en_r")
    stack.push(SetLandmarks([PlacedLandmark("sn", POSITIONS["sn"], "predicted", locked=True),
                             PlacedLandmark("pg", (0.0, -40.0, 5.0), "predicted")]))
    basis = prediction_basis(case)
    assert sorted(basis) == ["en_r", "prn", "sn"]
    np.testing.assert_allclose(basis["sn"], POSITIONS["sn"])


def test_a_placement_places_a_new_landmark_and_moves_one_already_there():
    case, stack = _case_with("prn")
    assert type(placement(case, "prn", (1.0, 2.0, 3.0))) is MoveLandmark
    command = placement(case, "en_r", (1.0, 2.0, 3.0))
    assert type(command) is PlaceLandmark
    stack.push(command)
    np.testing.assert_allclose(case.landmarks["en_r"].position, (1.0, 2.0, 3.0))


def test_a_prediction_sets_only_the_landmarks_it_did_not_start_from():
    case, stack = _case_with("prn", "en_r", "en_l")
    job = _job(case)
    predicted = {n: PlacedLandmark(n, (9.0, 9.0, 9.0), "predicted") for n in ("prn", "sn", "pg")}
    command = predictions_to_set(predicted, job)
    assert sorted(lm.name for lm in command.landmarks) == ["pg", "sn"]
    stack.push(command)
    np.testing.assert_allclose(case.landmarks["prn"].position, POSITIONS["prn"])
    assert case.landmarks["sn"].status == "predicted"
    assert predictions_to_set({"prn": predicted["prn"]}, job) is None


def test_accepting_predictions_turns_them_into_placed_landmarks():
    case, stack = _case_with("prn")
    assert accept_predicted(case) is None
    stack.push(SetLandmarks([PlacedLandmark("sn", POSITIONS["sn"], "predicted"),
                             PlacedLandmark("pg", (0.0, -40.0, 5.0), "mid-air")]))
    stack.push(accept_predicted(case))
    assert {n: lm.status for n, lm in case.landmarks.items()} == {"prn": "placed", "sn": "placed", "pg": "mid-air"}


def test_automatic_initialisation_keeps_what_was_placed_and_names_the_least_confident():
    case, stack = _case_with("prn")
    proposed = {"prn": (np.array([5.0, 5.0, 5.0]), "predicted", 0.9),
                "sn": (np.array([0.0, -10.0, 5.0]), "predicted", 0.8),
                "pg": (np.array([0.0, -40.0, 5.0]), "mid-air", 0.2),
                "en_r": (np.array([-15.0, 30.0, 0.0]), "snapped", 0.5),
                "en_l": (np.array([15.0, 30.0, 0.0]), "predicted", 0.7)}
    command, least = automatic_landmarks(case, proposed)
    assert least == [(0.2, "pg"), (0.5, "en_r"), (0.7, "en_l")]
    stack.push(command)
    np.testing.assert_allclose(case.landmarks["prn"].position, POSITIONS["prn"])
    assert case.landmarks["prn"].status == "placed"
    assert {n: case.landmarks[n].status for n in ("sn", "pg", "en_r")} == \
        {"sn": "predicted", "pg": "mid-air", "en_r": "predicted"}
