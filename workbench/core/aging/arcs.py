"""Arc lengths after the solve (paper §7.3): a virtual middle landmark per half-arc, moved along the normal.

Each half of an arc (end landmark to its middle landmark) is modelled as a circle segment through its ends and
a virtual landmark at half its length on the skin. The segment's length is scaled by target/current; the
virtual landmark is shifted along the skin normal until the segment has that length, and joins the warp.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from workbench.core.anthropometry.surface import arc_path
from workbench.core.geometry.mesh import Mesh, closest_points


def circle_length(chord: float, sagitta: float) -> float:
    """Length of the circle segment over ``chord`` rising ``sagitta`` above it."""
    if sagitta <= 1e-9 * max(chord, 1.0):
        return chord
    radius = (chord * chord / 4.0 + sagitta * sagitta) / (2.0 * sagitta)
    return 2.0 * radius * 2.0 * np.arctan(2.0 * sagitta / chord)


def sagitta_for(chord: float, length: float) -> float:
    if length <= chord:
        return 0.0
    return float(brentq(lambda h: circle_length(chord, h) - length, 0.0, 10.0 * chord, xtol=1e-6))


def _point_line(p, a, b):
    """Distance of p from the line ab and the unit direction from the line to p."""
    d = b - a
    foot = a + d * np.dot(p - a, d) / max(np.dot(d, d), 1e-12)
    off = p - foot
    dist = float(np.linalg.norm(off))
    return dist, off / max(dist, 1e-12)


def half_arcs(skin: Mesh, a, b, via):
    """The two halves of an arc: for each (start, end, middle point on the skin, half length, normal there)."""
    path = arc_path(skin, a, b, via).points
    iv = int(np.argmin(np.linalg.norm(path - via, axis=1)))
    halves = []
    for part in (path[: iv + 1], path[iv:]):
        seg = np.linalg.norm(np.diff(part, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        if cum[-1] <= 0:
            continue
        mid = np.array([np.interp(cum[-1] / 2, cum, part[:, k]) for k in range(3)])
        halves.append((part[0], part[-1], mid, float(cum[-1])))
    mids = np.array([h[2] for h in halves])
    tri, _, pos = closest_points(skin, mids)
    normals = skin.face_normals()[tri]
    return [(s, e, pos[i], ln, normals[i]) for i, (s, e, _, ln) in enumerate(halves)]


def virtual_landmarks(halves_per_arc, totals, targets, start_end_new, predicted_mid):
    """Source and target positions of the virtual middle landmarks.

    ``halves_per_arc``: list of half_arcs(...) results; ``totals``: current arc lengths; ``targets``: target
    lengths; ``start_end_new``: per arc, per half, the solved (start, end); ``predicted_mid``: per arc, per
    half, where the landmark warp alone would take the virtual landmark.
    """
    src, dst = [], []
    for halves, total, target, ends, preds in zip(halves_per_arc, totals, targets, start_end_new, predicted_mid):
        for (s, e, mid, length, normal), (s_new, e_new), pred in zip(halves, ends, preds):
            chord0 = float(np.linalg.norm(e - s))
            h0, _ = _point_line(mid, s, e)
            circle0 = circle_length(chord0, h0)
            want = circle0 * (target * length / total) / length      # this half's share, as a circle length
            chord1 = float(np.linalg.norm(e_new - s_new))
            h1 = sagitta_for(chord1, want)
            hp, up = _point_line(pred, s_new, e_new)
            along = float(np.dot(normal, up))
            direction = normal if along > 0.3 else up               # the normal, unless it runs along the chord
            shift = (h1 - hp) / (along if along > 0.3 else 1.0)
            src.append(mid)
            dst.append(pred + shift * direction)
    return np.array(src).reshape(-1, 3), np.array(dst).reshape(-1, 3)
