"""Muscle contraction strength by age (paper §8): young children's expressions are globally scaled down.

No norm table gives this; it is a documented setting (docs/aging.md): 60 % at one year, rising linearly to full
strength at twelve. The simulation multiplies every muscle contraction by head.metadata["muscle_strength_scale"].
"""
from __future__ import annotations

import numpy as np

STRENGTH_AT_ONE = 0.6
FULL_STRENGTH_AGE = 12.0


def muscle_strength_scale(age: float) -> float:
    """Absolute scale for ``age`` (not relative to the source head, so aging there and back is exact)."""
    ramp = np.clip((float(age) - 1.0) / (FULL_STRENGTH_AGE - 1.0), 0.0, 1.0)
    return float(STRENGTH_AT_ONE + (1.0 - STRENGTH_AT_ONE) * ramp)
