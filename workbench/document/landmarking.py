"""Landmarking on the scan (no Qt): what a prediction starts from, when its result is stale, and the edits it makes.

The workbench predicts the unplaced landmarks in a job process while the examiner goes on clicking; the rule
below says whether a finished job's result still belongs to the case as it is now (``prediction_fate``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.document.case import Case, PlacedLandmark
from workbench.document.commands import Command, MoveLandmark, PlaceLandmark, SetLandmarks

# The similarity warp behind the prediction needs three landmarks (paper §6.1).
MIN_PLACED = 3


def prediction_basis(case: Case) -> dict[str, np.ndarray]:
    """name -> position (scan frame, mm) of the landmarks a prediction starts from: placed or locked."""
    return {n: lm.position for n, lm in case.landmarks.items() if lm.status == "placed" or lm.locked}


def same_landmarks(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> bool:
    return a.keys() == b.keys() and all(np.allclose(a[n], b[n]) for n in a)


@dataclass(frozen=True, eq=False)
class PredictionJob:
    """A landmark prediction as it was started: the case it is for and the landmarks it predicts from (mm)."""

    case: Case
    placed: dict[str, np.ndarray]


@dataclass(frozen=True)
class Fate:
    """What to do with a finished prediction: ``apply`` its result (or show its error); ``rerun`` it from the
    landmarks placed now."""

    apply: bool
    rerun: bool


def prediction_fate(job: PredictionJob, *, newest: PredictionJob | None, case: Case, asked_again: bool,
                    failed: bool = False) -> Fate:
    """The stale-result rule. A job superseded by a newer one is dropped (the newer one reports); a job for a case
    that has been replaced meanwhile is dropped, and a prediction asked for in the new case runs; a result whose
    landmarks were placed, moved or undone meanwhile (or asked for again) is dropped and the prediction runs again
    from the landmarks placed now, unless fewer than three are left. A failure is shown unless superseded or for
    another case."""
    if job is not newest:
        return Fate(apply=False, rerun=False)
    if job.case is not case:
        return Fate(apply=False, rerun=asked_again)
    if failed:
        return Fate(apply=True, rerun=asked_again)
    now = prediction_basis(case)
    if asked_again or not same_landmarks(now, job.placed):
        return Fate(apply=False, rerun=len(now) >= MIN_PLACED)
    return Fate(apply=True, rerun=False)


def placement(case: Case, name: str, position) -> Command:
    """Place ``name`` at ``position`` (scan frame, mm), or move it there when it is on the scan already."""
    return MoveLandmark(name, position) if name in case.landmarks else PlaceLandmark(name, position)


def predictions_to_set(predicted: dict[str, PlacedLandmark], job: PredictionJob) -> SetLandmarks | None:
    """The edit a prediction's result makes: every landmark it was not started from; None when there is none."""
    new = [lm for n, lm in predicted.items() if n not in job.placed]
    return SetLandmarks(new, source="warp prediction") if new else None


def accept_predicted(case: Case) -> SetLandmarks | None:
    """Every predicted landmark becomes a placed one; None when none is predicted."""
    predicted = {n: lm.position for n, lm in case.landmarks.items() if lm.status == "predicted"}
    if not predicted:
        return None
    return SetLandmarks([PlacedLandmark(n, p, "placed") for n, p in predicted.items()], source="accept predicted")


def automatic_landmarks(case: Case, proposed: dict) -> tuple[SetLandmarks, list[tuple[float, str]]]:
    """The edit of an automatic initialisation (``proposed``: name -> (position, status, confidence)); the
    landmarks placed or locked meanwhile are kept. Also the three least confident (confidence, name)."""
    keep = set(prediction_basis(case))
    items = [PlacedLandmark(n, p, s if s in ("predicted", "mid-air") else "predicted")
             for n, (p, s, _c) in proposed.items() if n not in keep]
    least = sorted((c, n) for n, (_p, _s, c) in proposed.items() if n not in keep)[:3]
    return SetLandmarks(items, source="automatic initialisation"), least
