"""Landmark exports (CSV, 3D Slicer .mrk.json / .fcsv, MeshLab .pp, through workbench.core.io.landmark_io) and the
measurement table as CSV."""
from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from workbench.core.errors import InputError
from workbench.core.io.atomic import atomic_open
from workbench.document.case import Case
from workbench.report.content import RECORD_FIELDS, measurement_records


def head_landmark_file(head, *, standard_frame: bool = True):
    """Skin and skull landmarks of a head with their status; ``standard_frame``: the head is in the standard
    frame (mm), so Slicer files get it as LPS with the axes converted."""
    from workbench.core.io.landmark_formats import STANDARD
    from workbench.core.io.landmark_io import LandmarkFile

    pos = head.landmark_positions()
    names = list(head.skin_landmarks.names) + list(head.skull_landmarks.names)
    layers = ["skin"] * len(head.skin_landmarks.names) + ["skull"] * len(head.skull_landmarks.names)
    status = [head.landmark_status.get(n, "reference") for n in names]
    return LandmarkFile(names, np.array([pos[n] for n in names]).reshape(-1, 3), layers, status,
                        coordinate_system=STANDARD if standard_frame else None)


def scan_landmark_file(case: Case, set_name: str = "scan"):
    """The landmarks placed on the scan (scan frame) with placed / predicted / mid-air / locked."""
    from workbench.core.io.landmark_io import LandmarkFile
    from workbench.core.model.landmarks import catalogue

    lms = list(case.landmark_set(set_name).values())
    if not lms:
        raise InputError("no landmarks are placed on the scan in this case; nothing to export.")
    cat = catalogue()
    layers = [cat.layer(lm.name) if lm.name in cat else "skin" for lm in lms]
    return LandmarkFile([lm.name for lm in lms], np.array([lm.position for lm in lms]), layers,
                        [lm.state for lm in lms])


def write_landmark_file(lm, path) -> Path:
    from workbench.core.io.landmark_io import write_landmarks

    return write_landmarks(lm, path)


def write_measurements_csv(case: Case, path) -> Path:
    """Every measurement row (per aging step, or of the current head) with its norm, z-score, target, achieved."""
    rows = measurement_records(case)
    if not rows:
        raise InputError("this case has no measurements to export (no head, or no norm table covers it).")
    with atomic_open(path, "w", encoding="utf-8", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=RECORD_FIELDS, lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r[k]) for k in RECORD_FIELDS})
    return Path(path)
