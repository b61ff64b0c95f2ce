"""The GUI's only calls into core and document for long operations: one small function per integration point."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from workbench.core.errors import HeadShopError
from workbench.document.case import PlacedLandmark
from workbench.document.commands import Outcome, landmarks_sha256


# -- landmarking ----------------------------------------------------------------------------------------
def _reference(case):
    from workbench.core.resources import load_head_or_reference

    return load_head_or_reference(case.reference)


def predict_landmarks(case, scan, placed: dict) -> dict:
    """name -> PlacedLandmark (predicted or mid-air) for every skin landmark, from ≥ 3 placed ones (§6.1)."""
    from workbench.core.fitting import predict_landmarks as predict

    if len(placed) < 3:
        raise HeadShopError(f"{len(placed)} landmark(s) placed; place at least 3 to predict the others.")
    result = predict(_reference(case), placed, scan)
    return {n: PlacedLandmark(n, p, s if s in ("predicted", "mid-air") else "predicted")
            for n, (p, s) in _name_position_status(result).items() if n not in placed}


def auto_landmarks(case, scan) -> dict:
    """name -> PlacedLandmark proposed by automatic initialisation (no landmarks needed)."""
    from workbench.core.fitting import auto_landmarks as auto

    result = auto(scan, _reference(case))
    return {n: PlacedLandmark(n, p, s if s in ("predicted", "mid-air") else "predicted")
            for n, (p, s) in _name_position_status(result).items()}


def _name_position_status(result) -> dict:
    """Accept the fitting module's prediction result: .positions/.status dicts, or name -> (pos, status)."""
    if hasattr(result, "positions"):
        status = getattr(result, "status", {}) or {}
        return {n: (np.asarray(p, float), status.get(n, "predicted")) for n, p in result.positions.items()}
    return {n: (np.asarray(v[0], float), v[1]) for n, v in dict(result).items()}


# -- fitting ---------------------------------------------------------------------------------------------
def run_fit(case, scan, iterations: int = 3, progress=None, cancel=None):
    """(Outcome, FitResult): the same parameters as document.operations.run_fit, keeping the iterations."""
    from workbench.core.fitting import fit_head
    from workbench.document.audit import head_sha256

    if case.scan is None or scan is None:
        raise HeadShopError("this case has no scan; open a scan first.")
    reference = _reference(case)
    landmarks = {n: lm.position for n, lm in case.landmarks.items() if lm.status == "placed" or lm.locked}
    params = {"scan": case.scan.path, "scan_sha256": case.scan.sha256, "reference": case.reference,
              "iterations": int(iterations), "landmarks": {k: v.tolist() for k, v in landmarks.items()}}
    fit = fit_head(scan, reference, landmarks=landmarks or None, iterations=int(iterations), progress=progress,
                   cancel=cancel)
    metrics = fit.metrics() if callable(getattr(fit, "metrics", None)) else dict(getattr(fit, "metrics", {}) or {})
    inputs = {"scan": case.scan.sha256, "reference": head_sha256(reference), "landmarks": landmarks_sha256(landmarks)}
    return Outcome("fit", fit.head, params, inputs, metrics), fit


def fit_iteration_view(fit, k: int, scan_frame: bool) -> dict:
    """What the refinement panel draws for iteration ``k``: skin, distances, F and F*, landmarks added."""
    iterations = list(getattr(fit, "iterations", []) or [])
    it = iterations[min(k, len(iterations) - 1)] if iterations else None
    head = fit.head
    m = np.asarray(head.standard_to_scan, float) if scan_frame else np.eye(4)

    def frame(p):
        p = np.asarray(p, float).reshape(-1, 3)
        return p @ m[:3, :3].T + m[:3, 3]

    skin = getattr(it, "skin", None)
    skin = frame(skin if skin is not None else head.skin.vertices)
    dist = getattr(it, "distance", None)
    if dist is None:
        dist = head.skin_fields.get("scan_distance", np.full(len(skin), np.nan))
    dist = np.asarray(dist, float) * (abs(np.linalg.det(m[:3, :3])) ** (-1 / 3) if scan_frame else 1.0)
    finite = dist[np.isfinite(dist)]
    F = getattr(it, "F", None)
    Fs = getattr(it, "F_star", None)
    added = getattr(it, "added", None)
    added = frame(added) if added is not None and len(added) else np.zeros((0, 3))
    n_acc = getattr(it, "accepted", len(added))
    text = (f"Iteration {k + 1} of {len(iterations)}: {n_acc} landmark pairs accepted"
            + (f", median distance {np.median(finite):.2f} mm" if len(finite) else "")) if it else "Final fit"
    size = float(np.ptp(skin, axis=0).max()) if len(skin) else 200.0
    return {"skin": skin, "distance": dist, "distance_max": float(np.percentile(finite, 98)) if len(finite) else 1.0,
            "F": (frame(F[0]), np.asarray(F[1])) if F is not None else None,
            "F*": (frame(Fs[0]), np.asarray(Fs[1])) if Fs is not None else None,
            "added": added, "marker": 0.004 * size, "text": text}


# -- anthropometry and aging -----------------------------------------------------------------------------
def _norms(case):
    from workbench.core.anthropometry.norms import load_norms

    return load_norms([case.norm_table] if case.norm_table else None)


def measure_case(case, head) -> list:
    from workbench.core.anthropometry.measure import measure_head

    age = case.age if case.age is not None else head.age
    return measure_head(head, _norms(case), sex=case.sex, age=float(age))


def run_ages(case, ages: list, progress=None, cancel=None) -> dict:
    """{target age: Outcome} computed one after the other, with the case's settings."""
    from workbench.document.operations import run_age

    out = {}
    for i, age in enumerate(ages):
        def sub(f, msg="", i=i):
            if progress:
                progress((i + f) / len(ages), f"age {ages[i]:g}: {msg}")
        out[float(age)] = run_age(case, float(age), progress=sub, cancel=cancel)
    return out


def export_age_series(heads: dict, path: Path) -> Path:
    """An age series as a GLB with one morph target per age, or a video (.mp4/.gif)."""
    path = Path(path)
    ordered = [heads[a] for a in sorted(heads)]
    if path.suffix.lower() in (".mp4", ".gif"):
        from workbench.report.export_media import write_age_video

        return write_age_video(ordered, path)
    from workbench.report.export_meshes import write_age_series_glb

    write_age_series_glb(ordered, path, names=[f"age {a:g}" for a in sorted(heads)])
    return path


# -- simulation ------------------------------------------------------------------------------------------
def expression_names() -> list:
    from workbench.core.simulation import list_expressions

    try:
        return list(list_expressions())
    except Exception:  # no expression library: the panel still offers sliders
        return []


def expression_controls(name: str, head) -> tuple[dict, float]:
    from workbench.core.simulation import load_expression

    pose = load_expression(name)
    pose.validate([m.name for m in head.muscles])
    return dict(pose.muscles), float(pose.jaw)


def make_simulator(head):
    from workbench.core.simulation import Simulator, build_system, parameters_for_head

    if not head.muscles:
        raise HeadShopError("this head has no muscles, so it cannot be animated; use a head derived from the "
                            "reference head.")
    return Simulator(build_system(head, parameters_for_head(head)))


def set_simulation_controls(sim, contraction: dict, jaw: float) -> None:
    names = sim.system.layer.names
    sim.set_controls(contraction=np.array([float(contraction.get(n, 0.0)) for n in names]), jaw=float(jaw))


def advance_simulation(sim, seconds: float) -> float:
    """Step the simulator by about ``seconds`` of simulated time; returns the time advanced."""
    n = max(1, int(round(seconds / sim.dt)))
    sim.step(n)
    return n * sim.dt


def simulation_skin(sim) -> np.ndarray:
    return sim.skin


def demo_keyframes(head):
    """neutral → smile → surprise → jaw open → neutral over 4 s, looping."""
    from workbench.core.simulation import Pose, Timeline, load_expression

    names = [m.name for m in head.muscles]
    poses = [Pose(name="neutral")]
    for n in ("smile", "surprise", "jaw_open"):
        try:
            p = load_expression(n)
            p.validate(names)
            poses.append(p)
        except HeadShopError:
            continue
    poses.append(Pose(name="neutral"))
    times = list(np.linspace(0.0, 1.0 * (len(poses) - 1), len(poses)))
    return Timeline(times, poses), names


def keyframes_at(keyframes, t: float) -> tuple[dict, float, float]:
    timeline, names = keyframes
    length = float(timeline.times[-1])
    c, jaw, _ = timeline.sample(np.array([t % max(length, 1e-6)]), names)
    return {n: float(v) for n, v in zip(names, c[0]) if v > 1e-4}, float(jaw[0]), length
