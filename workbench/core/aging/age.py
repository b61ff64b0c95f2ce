"""Growth and aging of a whole head (paper §7, §8): measure, move each measurement in its age distribution,
solve for new landmarks, warp the anatomical head once.
"""
from __future__ import annotations

import itertools
import time
from functools import lru_cache
from dataclasses import dataclass, field

import numpy as np

from ..anthropometry.measure import measure_value
from ..anthropometry.norms import Measurement, NormSet, load_norms
from ..anthropometry.surface import circumference_section
from ..errors import Cancelled, HeadShopError, InputError, NormTableError
from ..warp import ThinPlateSpline
from .arcs import half_arcs, virtual_landmarks
from .solver import Constraint, Solution, circumference_of, soft_pairs, solve_landmarks, tps_weights
from .skull import thickness_scales
from .strength import muscle_strength_scale
from .targets import CIRCUMFERENCE_ID, CRANIAL, DERIVED_ARCS, Target, build_targets, puff_factor, repair_triangles

CONTRADICTION_MM = 0.5       # a hard constraint missed on the aged mesh by more than this is reported
CONFLICT_MM = 0.02           # the solve itself missing a target by more than this: the targets conflict
REST_KEY = "aging_rest"     # metadata: the landmarks and values of the head before its first aging
CHORD_STEPS = 6             # fixed-point steps that put landmarks on the warped mesh at their solved place
PINS_PER_SECTION = 12       # circumference tape points held in the final warp
PIN_CLEARANCE_MM = 3.0      # ... unless that close to a landmark
ANCHOR = ("t_r", "t_l")      # the ear canals stay put: the head grows around the Frankfurt plane's ear end


@dataclass
class Prepared:
    """What the solve needs from the source head, measured once (sections, TPS weights, targets)."""

    names: list
    points: np.ndarray
    values: dict
    sections: dict            # measurement id -> (section hull points (k,3) in tape order, normal, TPS weights)
    arcs: dict                # measurement id -> half_arcs(...)
    unmeasured: dict          # measurement id -> reason
    rest: np.ndarray = None       # (n, 3) the shape the soft constraints keep: the head as first aged
    rest_values: dict = None      # measurement id -> value on that shape
    corners: np.ndarray = None    # (n, 3, 3) the skin triangle each landmark rides on
    bary: np.ndarray = None       # (n, 3) its barycentric coordinates there


@dataclass
class AgingResult:
    head: object
    targets: list
    skipped: list
    warnings: list = field(default_factory=list)
    contradictions: list = field(default_factory=list)
    solution: Solution | None = None
    scale: float = 1.0
    timings: dict = field(default_factory=dict)
    age_from: float = 0.0
    age_to: float = 0.0
    sex: str = "f"

    def metrics(self) -> dict:
        """The ``--metrics`` JSON: one entry per measurement (skipped ones carry the reason)."""
        return {"age_from": self.age_from, "age_to": self.age_to, "sex": self.sex, "global_scale": self.scale,
                "measurements": [t.as_dict() for t in self.targets + self.skipped],
                "contradictions": self.contradictions, "warnings": self.warnings}


def aging_range(norms: NormSet, sex: str) -> tuple[float, float]:
    """Ages every selected skin-landmark table covers (skull tables only report)."""
    from ..landmarks import catalogue

    skin = set(catalogue().skin_names)
    spans = []
    for t in norms.tables:
        ids = [m for m, d in t.measurements.items() if d.landmark_a in skin and t.has(m, sex)]
        if ids:
            spans.append((min(t.age_range(m, sex)[0] for m in ids), max(t.age_range(m, sex)[1] for m in ids)))
    if not spans:
        raise NormTableError(f"the selected norm tables have no skin measurements for sex {sex!r}.")
    return max(s[0] for s in spans), min(s[1] for s in spans)


def check_age(age: float, norms: NormSet, sex: str, clamp: bool, what: str, warnings: list) -> float:
    lo, hi = aging_range(norms, sex)
    if lo - 1e-9 <= age <= hi + 1e-9:
        return float(age)
    if not clamp:
        raise NormTableError(f"{what} {age:g} is outside the ages the norm tables cover for sex {sex} "
                             f"({lo:g}-{hi:g} years, tables {', '.join(norms.names)}); choose an age in that "
                             "range, or clamp it (--clamp-age).")
    clamped = float(np.clip(age, lo, hi))
    warnings.append(f"{what} {age:g} clamped to {clamped:g} (the norm tables cover {lo:g}-{hi:g} years).")
    return clamped


def prepare(head, norms: NormSet) -> Prepared:
    """Measure the source head once: landmark values, the circumference section and the arcs' halves."""
    names = list(head.skin_landmarks.names)
    pos = head.landmark_positions()
    values, sections, arcs, unmeasured = {}, {}, {}, {}
    measurements = dict(norms.measurements)
    measurements.update({d.id: d for d in DERIVED_ARCS if d.id not in measurements})
    for mid, m in measurements.items():
        try:
            values[mid] = measure_value(m, pos, head.skin)
            if m.kind == "circumference":
                sections[mid] = circumference_section(head.skin, pos[m.landmark_a], pos[m.landmark_b])
            elif m.kind == "arc":
                arcs[mid] = half_arcs(head.skin, pos[m.landmark_a], pos[m.landmark_b], pos[m.via])
        except HeadShopError as exc:
            unmeasured[mid] = str(exc)
    points = np.array([pos[n] for n in names])
    ThinPlateSpline(points, points, names=names)   # refuses coincident or coplanar landmarks, naming them
    for mid, (pts, normal) in list(sections.items()):
        hull = pts[circumference_of(pts, normal)[1]]   # the tape touches only the hull; keep its order
        sections[mid] = (hull, normal, tps_weights(points, hull))
    rest, rest_values = rest_shape(head, names, points, values)
    sp = head.skin_landmarks.points
    return Prepared(names, points, values, sections, arcs, unmeasured, rest, rest_values,
                    head.skin.vertices[head.skin.faces[sp.triangles]], sp.barycentric)


def rest_shape(head, names, points, values):
    """The soft constraints' rest shape: the landmarks the head had before it was first aged (kept in its
    metadata), so aging 5 → 20 → 5 solves against one shape and comes back to where it started."""
    rest = head.metadata.get(REST_KEY)
    if not rest or any(n not in rest.get("landmarks", {}) for n in names):
        return points.copy(), dict(values)
    return np.array([rest["landmarks"][n] for n in names], float), {**values, **rest.get("values", {})}


def _constraints(targets: list[Target], prep: Prepared) -> list[Constraint]:
    index = {n: i for i, n in enumerate(prep.names)}
    out = []
    for t in targets:
        if not t.hard or t.kind == "arc":
            continue
        a, b = t.landmarks
        if a not in index or b not in index:
            continue
        c = Constraint(t.id, t.kind, index[a], index[b], float(t.target))
        if t.kind == "circumference":
            hull, c.normal, c.section_weights = prep.sections[t.id]
            c.order = np.arange(len(hull))
        out.append(c)
    return out


def global_scale(targets: list[Target], rest_values: dict | None = None) -> float:
    """Head-size change from the rest shape: geometric mean of the cranial targets' ratios to their rest
    values (all hard targets if none are cranial)."""
    base = rest_values or {}
    hard = [t for t in targets if t.hard and t.target and (base.get(t.id) or t.current)]
    cranial = [t for t in hard if t.id in CRANIAL or t.id == CIRCUMFERENCE_ID] or hard
    if not cranial:
        return 1.0
    return float(np.exp(np.mean([np.log(t.target / (base.get(t.id) or t.current)) for t in cranial])))


def solve_targets(prep: Prepared, targets: list[Target], dense_lstsq: bool = False):
    """(solution, global scale, constraints) for the hard targets."""
    constraints = _constraints(targets, prep)
    index = {n: i for i, n in enumerate(prep.names)}
    anchor = [index[n] for n in ANCHOR if n in index] or None
    midline = [i for i, n in enumerate(prep.names) if not n.endswith(("_r", "_l"))]
    rest = prep.points if prep.rest is None else prep.rest
    scale = global_scale(targets, prep.rest_values)
    pairs = reference_pairs(prep.names, anchor)
    return solve_landmarks(rest, constraints, scale, anchor=anchor, midline=midline, pairs=pairs,
                           dense_lstsq=dense_lstsq, start=prep.points), scale, constraints


@lru_cache(maxsize=4)
def _reference_pairs(names: tuple, anchor: tuple):
    from ..resources import load_reference

    from ..landmarks import catalogue

    ref = load_reference("f")
    pos = ref.skin_landmark_positions()
    pairs = soft_pairs(np.array([pos[n] for n in names]), anchor=np.array(anchor) if anchor else None)
    mirror = np.array(catalogue().mirror_map(names))   # mirrored pairs too: ties in the k-NN break one-sided
    return np.unique(np.sort(np.vstack([pairs, mirror[pairs]]), 1), axis=0)


def reference_pairs(names, anchor):
    """Soft pairs chosen once, on the reference head: the same pairs at every age, so aging there and back
    solves the same system (nearest pairs of a child's face would differ from an adult's)."""
    try:
        return _reference_pairs(tuple(names), tuple(anchor or ()))
    except (HeadShopError, KeyError):
        return None


def arc_warp_points(prep: Prepared, targets: list[Target], q: np.ndarray, factor: float):
    """Virtual middle landmarks for every arc with a target (setting each arc target on the way)."""
    index = {n: i for i, n in enumerate(prep.names)}
    arcs = [t for t in targets if t.kind == "arc" and t.id in prep.arcs]
    if not arcs:
        return np.zeros((0, 3)), np.zeros((0, 3))
    halves_all, totals, wants, ends, preds = [], [], [], [], []
    mids = np.array([h[2] for t in arcs for h in prep.arcs[t.id]])
    predicted = tps_weights(prep.points, mids) @ q
    k = 0
    for t in arcs:
        a, b, v = (index[n] for n in (t.landmarks[0], t.landmarks[1], t.via))
        if t.rule == "arc/chord ratio":   # roundness kept: the arc follows its two chords
            old = np.linalg.norm(prep.points[a] - prep.points[v]) + np.linalg.norm(prep.points[v] - prep.points[b])
            new = np.linalg.norm(q[a] - q[v]) + np.linalg.norm(q[v] - q[b])
            t.target = t.current * new / old
        t.target = float(t.target) * factor
        halves = prep.arcs[t.id]
        halves_all.append(halves)
        totals.append(t.current)
        wants.append(t.target)
        ends.append([(q[a], q[v]), (q[v], q[b])][: len(halves)])
        preds.append(predicted[k:k + len(halves)])
        k += len(halves)
    return virtual_landmarks(halves_all, totals, wants, ends, preds)


def age_head(head, to_age: float, sex: str | None = None, from_age: float | None = None,
             norms: NormSet | None = None, puffiness: float = 0.05, samples: int = 0, seed: int = 0,
             clamp_age: bool = False, progress=None, cancel=None) -> AgingResult:
    """The head grown (or made younger) from ``from_age`` (default: its metadata age) to ``to_age``."""
    from .uncertainty import spread_field

    sex = sex or head.sex
    if sex not in ("f", "m"):
        raise InputError(f"unknown sex {sex!r}: use f or m (the norm tables are by sex).")
    norms = norms or load_norms()
    warnings: list[str] = []
    age_from = check_age(head.age if from_age is None else from_age, norms, sex, clamp_age, "current age", warnings)
    age_to = check_age(to_age, norms, sex, clamp_age, "target age", warnings)
    step = _stepper(progress, cancel)
    step(0.05, "measuring the head")
    prep = prepare(head, norms)
    t0 = time.perf_counter()
    targets, skipped = build_targets(norms, prep.values, sex, age_from, age_to)
    warnings += repair_triangles(targets, prep.values)
    for t in skipped:
        t.skipped = prep.unmeasured.get(t.id, t.skipped)
    step(0.2, "solving for the new landmarks")
    solution, scale, constraints = solve_targets(prep, targets)
    t1 = time.perf_counter()
    warp = final_warp(prep, targets, solution.positions, puff_factor(puffiness, age_from, age_to))
    step(0.4, "warping the head")
    thickness, notes = thickness_scales(head, warp, targets)
    aged = head.warped(warp, thickness_scale=thickness or None)
    t2 = time.perf_counter()
    result = AgingResult(aged, targets, skipped, warnings, conflicts(constraints, solution), solution, scale,
                         {"solve_s": t1 - t0, "warp_s": t2 - t1}, age_from, age_to, sex)
    result.warnings += notes
    _record_achieved(result, aged, norms, constraints)
    aged.metadata = dict(aged.metadata)
    aged.metadata.update({"age": float(age_to), "sex": sex, "muscle_strength_scale": muscle_strength_scale(age_to)})
    aged.metadata[REST_KEY] = head.metadata.get(REST_KEY) or {
        "age": age_from, "landmarks": {n: [float(x) for x in p] for n, p in zip(prep.names, prep.points)},
        "values": {k: float(v) for k, v in prep.values.items()}}
    aged.metadata.setdefault("history", [])
    aged.metadata["history"] = list(aged.metadata["history"]) + [
        {"operation": "age", "from": age_from, "to": age_to, "sex": sex, "norms": norms.names,
         "puffiness": puffiness, "samples": samples}]
    if samples:
        step(0.5, f"sampling {samples} plausible targets")
        aged.skin_fields["age_spread_mm"] = spread_field(head, prep, norms, sex, age_from, age_to, samples, seed,
                                                         puffiness, warp, step)
    step(1.0, "done")
    return result


def final_warp(prep: Prepared, targets: list[Target], q: np.ndarray, puff: float) -> ThinPlateSpline:
    """The one TPS from the old to the new landmarks, virtual arc landmarks included.

    The solve placed the head-circumference tape through the landmark warp; a few of its points are pinned
    where that warp takes them, so the arcs' virtual landmarks on the face cannot pull the cranium off it."""
    v_src, v_dst = arc_warp_points(prep, targets, q, puff)
    pins_src, pins_dst = [], []
    for hull, _, weights in prep.sections.values():
        pick = np.linspace(0, len(hull), PINS_PER_SECTION, endpoint=False).astype(int)
        # The tape passes through g and op: a pin on a landmark would duplicate it in the warp.
        near = np.linalg.norm(hull[pick][:, None] - prep.points[None], axis=2).min(1) < PIN_CLEARANCE_MM
        pick = pick[~near]
        pins_src.append(hull[pick])
        pins_dst.append(weights[pick] @ q)
    src = np.vstack([prep.points, v_src, *pins_src])
    dst = np.vstack([q, v_dst, *pins_dst])
    if prep.corners is None:
        return ThinPlateSpline(src, dst)
    # A landmark rides its triangle linearly while the warp bends: aim each landmark off by that chord
    # error, so the landmark on the warped mesh lands on its solved place (fixed-point steps).
    n = len(q)
    warp = ThinPlateSpline(src, dst)
    for _ in range(CHORD_STEPS):
        corners = warp.transform(prep.corners.reshape(-1, 3)).reshape(n, 3, 3)
        dst[:n] -= np.einsum("nk,nkd->nd", prep.bary, corners) - q
        warp = ThinPlateSpline(src, dst)
    return warp


def _record_achieved(result: AgingResult, aged, norms: NormSet, constraints) -> None:
    """Achieved values measured on the warped head; hard misses reported as contradictions."""
    pos = aged.landmark_positions()
    for t in result.targets:
        m = norms.measurements.get(t.id) or next(d for d in DERIVED_ARCS if d.id == t.id)
        if t.rule == "skull check" and t.target is None and t.current is None:
            continue
        try:
            t.achieved = measure_value(m, pos, aged.skin)
        except HeadShopError as exc:
            result.warnings.append(f"{t.id}: could not be measured on the aged head ({exc}).")
            continue
        if t.sd_to and t.achieved is not None:
            t.z_to = (t.achieved - t.mu_to) / t.sd_to
        if t.hard and abs(t.achieved - t.target) > CONTRADICTION_MM:
            result.contradictions.append(
                f"{t.id}: target {t.target:.2f} mm, achieved {t.achieved:.2f} mm (residual "
                f"{t.achieved - t.target:+.2f} mm); it conflicts with other constraints or the surface.")


def conflicts(constraints, solution) -> list[str]:
    """Hard targets the solve could not all meet, with the residual; triangles that break the triangle
    inequality named as the cause."""
    out = []
    missed = {c.id: solution.achieved[c.id] - c.target for c in constraints
              if abs(solution.achieved[c.id] - c.target) > CONFLICT_MM}
    euc = {frozenset((c.j, c.k)): c for c in constraints if c.kind == "euclidean"}
    for a, b, c in itertools.combinations([c for c in constraints if c.kind == "euclidean" and c.id in missed], 3):
        ends = [frozenset((x.j, x.k)) for x in (a, b, c)]
        if len(set().union(*ends)) == 3 and all(e in euc for e in ends):
            lengths = sorted((x.target, x.id) for x in (a, b, c))
            gap = lengths[2][0] - lengths[0][0] - lengths[1][0]
            if gap > -CONFLICT_MM:
                out.append(f"{lengths[2][1]} ({lengths[2][0]:.2f} mm) is not shorter than {lengths[0][1]} + "
                           f"{lengths[1][1]} ({lengths[0][0] + lengths[1][0]:.2f} mm): the three targets cannot "
                           "all hold; the solve shares the miss between them.")
    out += [f"{mid}: target missed by {miss:+.3f} mm in the solve (conflicting targets)." for mid, miss in missed.items()]
    return out


def age_series(head, ages, **kwargs) -> list[AgingResult]:
    """The head at each of ``ages``, each aged from the source head (no accumulated error)."""
    return [age_head(head, float(a), **kwargs) for a in ages]


def series_ages(start: float, stop: float, step: float) -> list[float]:
    if step <= 0:
        raise InputError(f"the age step must be positive; got {step}.")
    n = int(np.floor(abs(stop - start) / step + 1e-9))
    sign = 1.0 if stop >= start else -1.0
    ages = [start + sign * step * i for i in range(n + 1)]
    return ages if abs(ages[-1] - stop) < 1e-9 else ages + [stop]


def _stepper(progress, cancel):
    def step(fraction: float, message: str) -> None:
        if cancel is not None and cancel():
            raise Cancelled("aging cancelled; the head is unchanged.")
        if progress is not None:
            progress(fraction, message)

    return step


__all__ = ["AgingResult", "Measurement", "age_head", "age_series", "aging_range", "series_ages"]
