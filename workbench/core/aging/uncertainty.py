"""How sure is the aged face? Sample plausible targets and report the per-vertex spread (mm).

The paper's rule keeps each measurement's z-score for life, which keeps the source face's character "to a
sometimes too strong degree". Here a measurement's z-score at the target age is drawn from the conditional
normal of a stationary tracking model: z_t | z_c ~ N(ρ z_c, 1 − ρ²), ρ = exp(−|Δage| / TRACKING_YEARS).
TRACKING_YEARS is an assumption, not carried data (docs/aging.md): ρ ≈ 0.72 over ten years, 0.45 over 24,
in the range reported for tracking of craniofacial dimensions from childhood to adulthood. Left and right
copies of a measurement drift together; different measurements drift independently.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

from workbench.core.aging.growth import Prepared, final_warp, solve_targets
from workbench.core.aging.targets import _base, build_targets, puff_factor, repair_triangles
from workbench.core.anthropometry.norms import NormSet
from workbench.core.model.head import HeadModel

TRACKING_YEARS = 30.0


def between_age_correlation(age_from: float, age_to: float) -> float:
    return float(np.exp(-abs(age_to - age_from) / TRACKING_YEARS))


def sample_shifts(z_from: dict, rho: float, rng) -> dict:
    """z-score shifts (z_t − z_c) per base measurement id for one sample."""
    return {k: (rho - 1.0) * z + np.sqrt(1.0 - rho * rho) * rng.standard_normal() for k, z in z_from.items()}


def spread_field(head: HeadModel, prep: Prepared, norms: NormSet, *, sex: str, age_from: float, age_to: float,
                 samples: int, seed: int, puffiness: float,
                 step: Callable[[float, str], None] | None = None) -> np.ndarray:
    """(V,) float64 mm: RMS distance of each skin vertex over ``samples`` plausible aged heads from their mean.

    ``prep``: the head measured (growth.prepare); the targets are sampled for ``sex`` from ``age_from`` to
    ``age_to`` (years) with ``seed``; ``puffiness`` as in age_head; ``step(fraction, message)`` reports progress.
    """
    rng = np.random.default_rng(seed)
    rho = between_age_correlation(age_from, age_to)
    central, _ = build_targets(norms, prep.values, sex, age_from, age_to)
    z_from = {_base(t.id): t.z_from for t in central if t.z_from is not None}
    puff = puff_factor(puffiness, age_from, age_to)
    verts = head.skin.vertices
    acc = np.zeros_like(verts)
    acc2 = np.zeros(len(verts))
    for i in range(samples):
        targets, _ = build_targets(norms, prep.values, sex, age_from, age_to, sample_shifts(z_from, rho, rng))
        repair_triangles(targets, prep.values)
        solution, _, _ = solve_targets(prep, targets)
        moved = final_warp(prep, targets, solution.positions, puff).transform(verts)
        acc += moved
        acc2 += (moved * moved).sum(1)
        if step is not None:
            step(0.5 + 0.5 * (i + 1) / samples, f"sample {i + 1} of {samples}")
    mean = acc / samples
    return np.sqrt(np.maximum(acc2 / samples - (mean * mean).sum(1), 0.0))
