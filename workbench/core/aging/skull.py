"""Age-appropriate soft-tissue thickness where skeletal norms exist (Riolo 1974 menton–nasion, 6–16 y).

The skull follows the skin with its carried tissue offsets (core/deform.py). Where the skeletal table gives the
bone distance at both ages, the tissue depth at its two landmarks gets one common factor so that the bone
distance after the warp meets its z-score target. Elsewhere no table gives children's depths: no factor.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from workbench.core.model.deform import skull_targets

FACTOR_RANGE = (0.5, 2.0)    # tissue depth factors beyond these are not believable; clamp and report


def thickness_scales(head, warp, targets) -> tuple[dict, list[str]]:
    """(skull landmark -> depth factor, report lines) for the skull checks that have a target."""
    scales: dict[str, float] = {}
    notes: list[str] = []
    for t in targets:
        if t.rule != "skull check" or t.target is None or t.kind != "euclidean":
            continue
        a, b = t.landmarks
        if a not in head.pairs or b not in head.pairs:
            continue

        def miss(f):
            names, _, new = skull_targets(head, warp, {**scales, a: f, b: f})
            pos = dict(zip(names, new))
            return float(np.linalg.norm(pos[a] - pos[b])) - t.target

        lo, hi = FACTOR_RANGE
        if miss(lo) * miss(hi) > 0:
            f = lo if abs(miss(lo)) < abs(miss(hi)) else hi
            notes.append(f"{t.id}: the bone target {t.target:.1f} mm needs a tissue depth factor outside "
                         f"{lo}-{hi} at {a} and {b}; clamped to {f}.")
        else:
            f = float(brentq(miss, lo, hi, xtol=1e-4))
        scales[a] = scales[b] = f
        notes.append(f"{t.id}: tissue depth at {a} and {b} scaled by {f:.3f} to meet the skeletal target.")
    return scales, notes
