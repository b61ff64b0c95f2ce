"""Partial faces (cut under the nose, at the upper lip, at the brows, one side): which face parts the automatic
pose finds on the scan, and what a refusal names as missing.

A partial face is fitted when its nose tip and one whole eye (both corners) find the scan; the parts without data
stay the reference's, warped, and their landmarks are mid-air. The eye corners sit in a crease (often at the
edge of the eyelid opening's hole), where the scan's normal and the smoothed reference normal differ by 60-70°
on a right pose: the plain snap refuses them, so the parts are judged by the landmark proposals (regions.py),
which accept skin facing the same side and a hole's edge.
"""
from __future__ import annotations

import numpy as np

from workbench.core.errors import InputError
from workbench.core.fitting.confidence import EYES_AND_NOSE, has_eyes_and_nose, is_face_landmark
from workbench.core.fitting.regions import propose_landmarks
from workbench.core.fitting.surface import Surface

ON_SCAN_MM = 2.0          # a fitted landmark this close to the scan has data under it …
INSIDE_MM = 5.0           # … and so has one this close whose nearest scan point is not at the scan's edge (a
#                           crease the dense stage leaves 2-3 mm off; beyond a crop the nearest point is the edge)
# … but not one this close to the scan's outer edge (a crop's cut, a mask's rim; not an inner hole): the fit
# squeezes landmarks beyond a crop onto its cut (SIMPOP crops: 0.1-1.0 mm from it, 4-11 mm from their truth),
# so where the data ends a landmark's place is the cut's, not its own. Session 11, 80 fits (8 SIMPOP masks whole and
# cut 4 ways): the 7 landmarks without data called on-scan at 1.5 mm lay 1.51-2.0 mm from the edge (3-10 mm off);
# of 1296 right calls the nearest lay 1.78 mm from it, 8 within 2.0 (sci on whole masks 4-5 mm off among them)
AT_EDGE_MM = 2.0
# Share of the face samples whose mirror image in the found midplane finds the scan: a whole face 0.98, one side
# and 12 mm past the midline 0.29-0.31, half a face (3 mm past) 0.06-0.09 (SIMPOP), whose midplane and so whose
# pose are guesses (fitted 6-7 mm off and accepted before this rule)
MIRROR_SUPPORT = 0.15
# The parts a refusal names, each with the landmarks that stand for it (any one found: the part is there).
PARTS = (("the nose tip", ("prn",)), ("the right eye", EYES_AND_NOSE[0]), ("the left eye", EYES_AND_NOSE[1]),
         ("the mouth", ("sto", "ch_r", "ch_l")), ("the forehead", ("g",)))


class TooLittleFace(InputError):
    """A partial face the automatic pose cannot place with confidence (too little of its other side)."""


def check_midplane(alignment) -> None:
    """Refuse an automatic pose whose midplane has too little mirror-image support (half a face)."""
    sym = alignment.symmetry
    if sym is None or not sym.support < MIRROR_SUPPORT:
        return
    raise TooLittleFace(f"too little of the face's other side to fit it automatically: only {sym.support:.0%} of "
                        "the face finds its mirror image across the midplane (a half face, cut at the midline?), so "
                        "the midline, and with it the pose, is a guess. Place three landmarks (--landmarks: e.g. "
                        "en_l, ex_l, prn) to fit it, or use a scan with both sides of the nose.")


def face_parts_on_scan(alignment, names: list, ref_pos: np.ndarray, ref_n: np.ndarray, scan: Surface) -> dict:
    """Face landmark name → whether its proposal at the automatic pose (``alignment``, regions fitted) has scan
    data under it (regions.propose_landmarks: within the snap distance, facing the same side)."""
    affine = alignment.affine if alignment.affine is not None else alignment.scan_to_std
    _, ok, _, _ = propose_landmarks(alignment, affine, names, ref_pos, ref_n, scan)
    return {n: bool(o) for n, o in zip(names, ok) if is_face_landmark(n)}


def with_data(scan: Surface, points: np.ndarray) -> np.ndarray:
    """(N,) bool: the scan has data under each point (N, 3) (else the point is mid-air): the scan near it, and not
    only its outer edge."""
    _, face, d = scan.closest(points)
    edge = scan.outer_edge_distance(points)
    return ((d <= ON_SCAN_MM) | ((d <= INSIDE_MM) & ~scan.border[face])) & (edge > AT_EDGE_MM)


def missing_parts(on_scan: dict) -> list[str]:
    """The face parts none of whose landmarks found the scan, e.g. ['the mouth', 'the left eye']; an eye counts
    as found only with both its corners."""
    out = []
    for part, members in PARTS:
        found = all(on_scan.get(n, False) for n in members) if "eye" in part else \
            any(on_scan.get(n, False) for n in members)
        if not found:
            out.append(part)
    return out


def needs_note(on_scan: dict) -> str:
    """What a refused partial face lacks, for the not-a-head message ('' when the eyes and nose are there)."""
    if has_eyes_and_nose(on_scan):
        return ""
    gone = missing_parts(on_scan)
    eyes = [p for p in gone if "eye" in p]
    need = [p for p in gone if p == "the nose tip"] + (["an eye (both corners)"] if len(eyes) == 2 else [])
    return (f"; at the best pose {' and '.join(need)} find{'s' if len(need) == 1 else ''} no scan data "
            f"(missing: {', '.join(gone)})")
