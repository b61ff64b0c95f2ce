"""Target values of the measurements at the new age (paper §7.1): dₜ = μₜ + (σₜ/σ_c)(d_c − μ_c).

Where a cranial measurement has no figure at one of the two ages (head breadth, length and height are tabulated
from two years on), it scales with the head-circumference target so the cranium keeps its proportion; arcs
without a figure keep their ratio to the chord (the paper's observation in §8), times the puffiness factor.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..anthropometry.norms import Measurement, NormSet
from ..errors import NormTableError

CIRCUMFERENCE_ID = "head-circumference"
CRANIAL = ("eu-eu", "g-op", "t-v_r", "t-v_l")   # follow the circumference where they are not tabulated
# Arcs the method shapes the face with: t-gn-t (lower face) is tabulated (ANSUR II, 18-25 y); the midface arc
# t-sn-t over the cheeks, where a child's puffiness shows, has no figure here and keeps its arc/chord ratio.
DERIVED_ARCS = (Measurement("t-sn-t", "t_r", "t_l", "arc", "sn"),)
PUFF_FULL_AGE, PUFF_ZERO_AGE = 2.0, 8.0          # puffiness is full up to 2 y and fades out by 8 y


@dataclass
class Target:
    """One measurement's way from the current to the new age (the rows of ``--metrics``)."""

    id: str
    landmarks: list
    kind: str
    hard: bool
    source: str
    current: float | None = None
    mu_from: float | None = None
    sd_from: float | None = None
    mu_to: float | None = None
    sd_to: float | None = None
    target: float | None = None
    achieved: float | None = None
    z_from: float | None = None
    z_to: float | None = None
    rule: str = "z-score"        # z-score | circumference ratio | arc/chord ratio
    skipped: str = ""
    via: str = ""

    def as_dict(self) -> dict:
        d = asdict(self)
        d.pop("via")
        return d


def puff_weight(age: float) -> float:
    """How much of the puffiness applies at ``age`` (1 for young children, 0 from school age)."""
    return float(np.clip((PUFF_ZERO_AGE - age) / (PUFF_ZERO_AGE - PUFF_FULL_AGE), 0.0, 1.0))


def puff_factor(puffiness: float, age_from: float, age_to: float) -> float:
    """Arc factor for a change of age: a baby's arcs grow by the puffiness, and lose it again when grown."""
    if not 0.0 <= puffiness <= 0.10 + 1e-12:
        raise NormTableError(f"puffiness {puffiness} is outside 0-0.10 (the paper allows up to 10 %).")
    return (1.0 + puffiness * puff_weight(age_to)) / (1.0 + puffiness * puff_weight(age_from))


def z_target(norms: NormSet, m: Measurement, sex: str, current: float, age_from: float, age_to: float,
             z_shift: float = 0.0) -> Target:
    """A tabulated measurement moved to the same place in the target age's distribution (+ optional drift)."""
    t = Target(m.id, [m.landmark_a, m.landmark_b], m.kind, True, "", current, via=m.via)
    a, b = norms.lookup(m.id, sex, age_from), norms.lookup(m.id, sex, age_to)
    t.mu_from, t.sd_from, t.mu_to, t.sd_to = a.mean, a.sd, b.mean, b.sd
    t.source = b.source if a.source == b.source else f"{a.source} | {b.source}"
    t.z_from = (current - a.mean) / a.sd
    t.target = b.mean + b.sd * (t.z_from + z_shift)
    return t


def build_targets(norms: NormSet, values: dict, sex: str, age_from: float, age_to: float,
                  z_shift: dict | None = None) -> tuple[list[Target], list[Target]]:
    """(targets, skipped) for every measurement in ``norms`` whose current value is in ``values`` (id -> mm).

    Arcs come back with ``target`` None: their targets depend on the solved landmarks (see arcs.py).
    """
    z_shift = z_shift or {}
    targets, skipped = [], []
    meas = norms.measurements
    for mid, m in meas.items():
        if m.landmark_a in _SKULL or m.kind == "arc":
            continue
        cur = values.get(mid)
        t = Target(mid, [m.landmark_a, m.landmark_b], m.kind, True, "", cur, via=m.via)
        if cur is None:
            t.skipped = "landmarks missing or not measurable on this head"
            skipped.append(t)
            continue
        try:
            t = z_target(norms, m, sex, cur, age_from, age_to, z_shift.get(_base(mid), 0.0))
        except NormTableError as exc:
            t.skipped = str(exc)
        (skipped if t.skipped else targets).append(t)
    # Cranial sizes the tables lack at one of the ages follow the circumference target: same ratio.
    circ = next((t for t in targets if t.id == CIRCUMFERENCE_ID), None)
    for t in [t for t in skipped if t.id in CRANIAL and t.current is not None and circ is not None]:
        skipped.remove(t)
        t.target = t.current * circ.target / circ.current
        t.rule, t.skipped = "circumference ratio", ""
        t.source = f"derived from the head-circumference target ({circ.source})"
        targets.append(t)
    for m in [m for m in meas.values() if m.kind == "arc"] + [d for d in DERIVED_ARCS if d.id not in meas]:
        cur = values.get(m.id)
        t = Target(m.id, [m.landmark_a, m.landmark_b], "arc", False, "", cur, via=m.via)
        if cur is None:
            t.skipped = "landmarks missing or the skin is not measurable there"
            skipped.append(t)
            continue
        if m.id in meas:
            try:
                t = z_target(norms, m, sex, cur, age_from, age_to, z_shift.get(_base(m.id), 0.0))
                t.hard = False    # arcs shape the surface after the solve (paper §7.3)
            except NormTableError as exc:
                t.rule, t.source = "arc/chord ratio", f"derived (no figure at both ages: {exc})"
        else:
            t.rule, t.source = "arc/chord ratio", "derived: arc/chord ratio kept (paper §8); no published figure"
        targets.append(t)
    return targets, skipped


def _base(mid: str) -> str:
    """Left and right copies of one measurement drift together."""
    return mid[:-2] if mid.endswith(("_r", "_l")) else mid


class _SkullNames:
    def __contains__(self, name):
        from ..landmarks import catalogue

        return name in catalogue().skull_names


_SKULL = _SkullNames()
