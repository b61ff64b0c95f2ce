"""Growth and aging of a whole head (paper §7, §8): measure, move each measurement in its age distribution,
solve for new landmarks, warp the anatomical head once.
"""
from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial import cKDTree

from workbench.core.aging.bone_shape import with_bone_age_shape
from workbench.core.aging.checks import keep_bone_under_skin
from workbench.core.aging.eyes import grow_eyes
from workbench.core.aging.growth import (
    REST_KEY,
    final_warp,
    prepare,
    rest_record_sections,
    solve_targets,
)
from workbench.core.aging.prior import (
    MAX_PRIOR_MM,
    ResidualWarp,
    clip_length,
    eye_fade,
    face_fade,
    keep_landmarks,
    load_prior,
    neck_fade,
    pin_fade,
    plane_fade,
    residual,
    smooth_on_skin,
)
from workbench.core.aging.skull import thickness_scales
from workbench.core.aging.solver import Solution
from workbench.core.aging.strength import muscle_strength_scale
from workbench.core.aging.targets import (
    DERIVED_ARCS,
    build_targets,
    puff_factor,
    repair_triangles,
)
from workbench.core.aging.uncertainty import spread_field
from workbench.core.anthropometry.measure import (
    SKULL_CAUSE,
    extreme_z_warnings,
    measure_value,
    scale_estimated,
    scale_note,
)
from workbench.core.anthropometry.norms import Measurement, NormSet, load_norms
from workbench.core.errors import Cancelled, HeadShopError, InputError, NormTableError
from workbench.core.model.dentition import describe, set_dentition, with_permanent_teeth
from workbench.core.model.head import HeadModel

CONTRADICTION_MM = 0.5       # a hard constraint missed on the aged mesh by more than this is reported
CONFLICT_MM = 0.02           # the solve itself missing a target by more than this: the targets conflict


@dataclass
class AgingResult:
    head: HeadModel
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
    bone_shape: dict = field(default_factory=dict)     # the mandible's age shape: targets, achieved, largest move
    dentition: dict = field(default_factory=dict)      # the teeth shown at the target age (dentition.describe)

    def metrics(self) -> dict:
        """The ``--metrics`` JSON: one entry per measurement (skipped ones carry the reason)."""
        out = {"age_from": self.age_from, "age_to": self.age_to, "sex": self.sex, "global_scale": self.scale,
               "scale_estimated": scale_estimated(self.head) if self.head is not None else False,
               "measurements": [{**t.as_dict(), "scale_estimated": scale_estimated(self.head)}
                                for t in self.targets + self.skipped] if self.head is not None else [],
               "contradictions": self.contradictions, "warnings": self.warnings}
        if self.bone_shape:
            out["bone_shape"] = self.bone_shape
        if self.dentition:
            out["dentition"] = self.dentition
        spread = self.spread_summary()
        if spread:
            out["spread_mm"] = spread
        return out

    def spread_summary(self) -> dict:
        """Median, 95th percentile and largest per-vertex spread (mm) of the aged skin; {} without samples."""
        field = (self.head.skin_fields or {}).get("age_spread_mm") if self.head is not None else None
        if field is None or not len(field):
            return {}
        v = np.asarray(field, dtype=float)
        v = v[np.isfinite(v)]
        return {"median": float(np.median(v)), "p95": float(np.percentile(v, 95)), "max": float(v.max())} \
            if len(v) else {}


def aging_range(norms: NormSet, sex: str) -> tuple[float, float]:
    """Ages every selected skin-landmark table covers (skull tables only report)."""
    from workbench.core.model.landmarks import catalogue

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


def held_points(head, per_part: int = 24) -> np.ndarray:
    """A few vertices of each eye, tooth row and the tongue: the age prior's skin shape does not move them."""
    rng = np.random.default_rng(0)
    out = []
    for part in ("eyes", "upper_teeth", "lower_teeth", "tongue"):
        v = head.part(part).vertices
        if len(v):
            out.append(v[rng.choice(len(v), min(per_part, len(v)), replace=False)])
    return np.vstack(out) if out else np.zeros((0, 3))


def with_spaced(points: np.ndarray, extra: list, spacing_mm: float = 2.0) -> np.ndarray:
    """``points`` followed by the ``extra`` points that lie at least ``spacing_mm`` from every point kept."""
    base = np.asarray(points, dtype=float)
    cand = np.vstack([np.asarray(b, dtype=float).reshape(-1, 3) for b in extra]) if extra else np.zeros((0, 3))
    # Far enough from the fixed points: one query; then the same greedy pass among the candidates themselves.
    cand = cand[cKDTree(base).query(cand)[0] >= spacing_mm] if len(cand) else cand
    chosen: list[np.ndarray] = []
    for p in cand:
        if not chosen or np.min(np.linalg.norm(np.asarray(chosen) - p, axis=1)) >= spacing_mm:
            chosen.append(p)
    return np.vstack([base, *(c[None] for c in chosen)])


def with_age_shape(head, control: np.ndarray, sex: str, age_from: float, age_to: float, *, planes=()):
    """The head with the age prior's local shape for ``age_to`` (zero at the warp's ``control`` points, so the
    tabulated distances are untouched), or None when no prior applies (no bundled prior, a skin not derived
    from the reference, no age change)."""
    prior = load_prior(sex)
    if prior is None or abs(age_to - age_from) < 1e-9:
        return None
    skin = head.skin
    offsets = prior.offsets(skin, age_from, age_to)
    if offsets is None:
        return None
    control = np.asarray(control, dtype=float)
    n_lm = len(head.skin_landmarks.names)
    sp = head.skin_landmarks.points
    at_landmarks = np.einsum("nk,nkd->nd", sp.barycentric, offsets[skin.faces[sp.triangles]])
    nearest = cKDTree(skin.vertices).query(control[n_lm:])[1]
    r = residual(offsets, skin.vertices, control, np.vstack([at_landmarks, offsets[nearest]]))
    landmarks = head.skin_landmark_positions()
    fade = neck_fade(skin.vertices, landmarks) * eye_fade(skin.vertices, landmarks) * \
        face_fade(skin.vertices, landmarks) * \
        pin_fade(skin.vertices, control[n_lm:]) * plane_fade(skin.vertices, planes)
    r = clip_length(smooth_on_skin(r, skin.faces) * fade[:, None], MAX_PRIOR_MM)
    keep_landmarks(r, skin.faces[sp.triangles], sp.barycentric)
    shaped = head.warped(ResidualWarp(skin.vertices, r, held=held_points(head)))
    shaped.skin = skin.with_vertices(skin.vertices + r)
    return shaped


def targets_from_rest(norms: NormSet, prep, rest: dict | None, sex: str, age_from: float,
                      age_to: float) -> tuple[list, list, dict]:
    """(targets, skipped, basis values): each measurement moved in its distribution from the head's state before
    its first aging (its rest: values at the rest age), so 25 -> 5 -> 25 and 5 -> 20 -> 5 come back where they started
    instead of compounding each step's small misses; measurements the tables lack at the rest age move from the
    current head as before. A head never aged (or aged as the other sex) has no usable rest."""
    targets, skipped = build_targets(norms, prep.values, sex, age_from, age_to)
    if not rest or rest.get("sex", sex) != sex or "age" not in rest or not rest.get("values"):
        return targets, skipped, prep.values
    rest_values = {k: float(v) for k, v in rest["values"].items() if k in prep.values}
    from_rest, _ = build_targets(norms, rest_values, sex, float(rest["age"]), age_to)
    by_id = {t.id: t for t in from_rest if t.target is not None or t.kind == "arc"}
    merged = []
    for t in targets:
        r = by_id.get(t.id)
        if r is not None and r.kind == t.kind and r.kind != "arc":
            merged.append(r)
        else:
            merged.append(t)
    still_skipped = []
    for t in skipped:                             # e.g. pu-pu (18-25 only) back at 25 from 5: known from the rest
        r = by_id.get(t.id)
        if r is not None and r.kind != "arc" and t.current is not None:
            merged.append(r)
        else:
            still_skipped.append(t)
    return merged, still_skipped, {**prep.values, **rest_values}


def age_head(head, to_age: float, sex: str | None = None, from_age: float | None = None,
             norms: NormSet | None = None, puffiness: float = 0.05, samples: int = 0, seed: int = 0,
             clamp_age: bool = False, progress=None, cancel=None, *, shape_prior: bool = True) -> AgingResult:
    """The head grown (or made younger) from ``from_age`` (default: its metadata age) to ``to_age``.

    ``shape_prior``: between the landmarks the face takes the target age's shape (core/aging/prior.py)."""
    sex = sex or head.sex
    if sex not in ("f", "m"):
        raise InputError(f"unknown sex {sex!r}: use f or m (the norm tables are by sex).")
    norms = norms or load_norms()
    warnings: list[str] = []
    age_from = check_age(head.age if from_age is None else from_age, norms, sex, clamp_age, "current age", warnings)
    age_to = check_age(to_age, norms, sex, clamp_age, "target age", warnings)
    asked_from = float(head.age if from_age is None else from_age)
    if clamp_age and age_from == age_to and asked_from != age_from and float(to_age) != age_to:
        raise NormTableError(f"ages {float(asked_from):g} -> {float(to_age):g} both clamp to {age_to:g} years (the "
                             "end of the norm tables), so the head would not change; no table covers that change. "
                             "Choose ages inside the tables' range.")
    step = _stepper(progress, cancel)
    head = with_permanent_teeth(head)             # the face's warp moves the permanent crowns
    step(0.05, "measuring the head")
    prep = prepare(head, norms)
    t0 = time.perf_counter()
    targets, skipped, basis = targets_from_rest(norms, prep, head.metadata.get(REST_KEY), sex, age_from, age_to)
    warnings += repair_triangles(targets, basis)
    for t in targets:                             # the change is reported from the head as it is now
        t.current = prep.values.get(t.id, t.current)
    for t in skipped:
        t.skipped = prep.unmeasured.get(t.id, t.skipped)
    step(0.2, "solving for the new landmarks")
    solution, scale, constraints = solve_targets(prep, targets)
    t1 = time.perf_counter()
    arc_targets = [(t, t.target) for t in targets if t.kind == "arc"]    # final_warp sets the arcs' targets
    warp = final_warp(prep, targets, solution.positions, puff_factor(puffiness, age_from, age_to))
    step(0.4, "warping the head")
    thickness, notes = thickness_scales(head, warp, targets)
    shaped = None
    if shape_prior:
        # The prior leaves every control point of the warp and the whole head-circumference tape in place.
        fixed = with_spaced(warp.source, [hull for hull, _, _ in prep.sections.values()])
        planes = [(hull.mean(0), normal) for hull, normal, _ in prep.sections.values()]
        shaped = with_age_shape(head, fixed, sex, age_from, age_to, planes=planes)
        if shaped is not None:               # aim the landmarks' chord correction at the shaped triangles
            for t, value in arc_targets:
                t.target = value
            sp = head.skin_landmarks.points
            corners = shaped.skin.vertices[shaped.skin.faces[sp.triangles]]
            warp = final_warp(replace(prep, corners=corners), targets, solution.positions,
                              puff_factor(puffiness, age_from, age_to))
    aged = (shaped or head).warped(warp, thickness_scale=thickness or None)
    bone_shape = with_bone_age_shape(aged, head, sex, age_from, age_to)   # a child's gonial angle and ramus
    keep_bone_under_skin(aged, source=head)     # where the skin moved in further than the bone (checks.py)
    grow_eyes(aged, head, age_from, age_to)     # the eyeballs follow their own growth curve
    numbered = set_dentition(aged, None, age_to)   # primary, mixed or permanent teeth (dentition.py)
    t2 = time.perf_counter()
    result = AgingResult(aged, targets, skipped, warnings, conflicts(constraints, solution), solution, scale,
                         {"solve_s": t1 - t0, "warp_s": t2 - t1}, age_from, age_to, sex, bone_shape)
    result.warnings += notes
    result.dentition = describe(age_to) if numbered else {}
    _record_achieved(result, aged, norms, constraints)
    result.warnings += size_warnings(head, targets, age_from, age_to)
    aged.metadata = dict(aged.metadata)
    aged.metadata.update({"age": float(age_to), "sex": sex, "muscle_strength_scale": muscle_strength_scale(age_to)})
    aged.metadata[REST_KEY] = head.metadata.get(REST_KEY) or {
        "age": age_from, "sex": sex,
        "landmarks": {n: [float(x) for x in p] for n, p in zip(prep.names, prep.points)},
        "values": {k: float(v) for k, v in prep.values.items()}, "sections": rest_record_sections(prep)}
    aged.metadata.setdefault("history", [])
    aged.metadata["history"] = list(aged.metadata["history"]) + [
        {"operation": "age", "from": age_from, "to": age_to, "sex": sex, "norms": norms.names,
         "puffiness": puffiness, "samples": samples, "shape_prior": shaped is not None}]
    if samples:
        step(0.5, f"sampling {samples} plausible targets")
        aged.skin_fields["age_spread_mm"] = spread_field(head, prep, norms, sex=sex, age_from=age_from,
                                                         age_to=age_to, samples=samples, seed=seed,
                                                         puffiness=puffiness, step=step)
    step(1.0, "done")
    return result


def size_warnings(head, targets, age_from: float, age_to: float) -> list[str]:
    """Honest scale (issue 15 item 4): SCALE ESTIMATED when the head's size was, and every z-score beyond ±4 on
    the source head or the aged one, with its likely causes."""
    out = [scale_note(head)] if scale_estimated(head) else []
    for bone in (False, True):
        mine = [t for t in targets if (t.rule == "skull check") == bone]
        cause = SKULL_CAUSE if bone else ""
        out += extreme_z_warnings(head, [(t.id, t.z_from) for t in mine], f"at {age_from:g} y (the source head)",
                                  cause)
        out += extreme_z_warnings(head, [(t.id, t.z_to) for t in mine], f"at {age_to:g} y (aged)", cause)
    return out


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
    out += [f"{mid}: target missed by {miss:+.3f} mm in the solve (conflicting targets)."
            for mid, miss in missed.items()]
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
