"""The GUI's only calls into core and document for long operations: one small function per integration point."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from workbench.core.errors import HeadShopError
from workbench.document.case import PlacedLandmark


# -- landmarking ----------------------------------------------------------------------------------------
def _reference(case):
    from workbench.core.resources import load_head_or_reference

    return load_head_or_reference(case.reference)


def predict_landmarks(case, scan, placed: dict) -> dict:
    """name -> PlacedLandmark (predicted or mid-air) for every other skin landmark, from ≥ 3 placed ones (§6.1)."""
    from workbench.core.fitting import predict_landmarks as predict

    if len(placed) < 3:
        raise HeadShopError(f"{len(placed)} landmark(s) placed; place at least 3 to predict the others.")
    result = predict(_reference(case), placed, scan)
    return _as_placed(result.names, result.positions, result.status, skip=placed)


def auto_landmarks(case, progress=None, cancel=None) -> dict:
    """Automatic initialisation (no landmarks): name -> (position in the scan's frame, status, confidence).

    Runs the fit's automatic pose search and landmark transfer (``fit_head`` with no refinement iterations).
    """
    from workbench.core.fitting import fit_head
    from workbench.core.meshio import read_mesh

    if case.scan is None:
        raise HeadShopError("this case has no scan; open a scan first.")
    scan, report = read_mesh(case.scan.path, units=str(case.scan.unit_report.get("requested", "auto")))
    fit = fit_head(scan, _reference(case), landmarks=None, iterations=0, progress=progress, cancel=cancel,
                   scale_known=not report.arbitrary)
    pred = fit.landmarks                       # in the fit's working frame (the reference's size)
    back = np.linalg.inv(np.asarray(fit.scan_to_standard, float))
    pts = np.asarray(pred.positions, float) * float(fit.working_to_final)
    pts = pts @ back[:3, :3].T + back[:3, 3]
    return {n: (p, st, float(c)) for n, p, st, c in zip(pred.names, pts, pred.status, pred.confidence)}


def _as_placed(names, positions, status, skip=()) -> dict:
    out = {}
    for n, p, s in zip(names, np.asarray(positions, float), status):
        if n not in skip:
            out[n] = PlacedLandmark(n, p, s if s in ("predicted", "mid-air") else "predicted")
    return out


# -- fitting ---------------------------------------------------------------------------------------------
def run_fit(case, scan=None, iterations: int = 3, progress=None, cancel=None):
    """(Outcome, FitResult): the document's fit, keeping the iteration records for the refinement panel."""
    from workbench.document.operations import run_fit_result

    outcome, fit = run_fit_result(case, iterations=iterations, progress=progress, cancel=cancel)
    # The scan copies are not drawn; leaving them out keeps the result small to send and unpickle.
    fit.scan_standard = fit.working_scan = None
    return outcome, fit


def fit_iteration_view(fit, k: int, scan_frame: bool) -> dict:
    """What the refinement panel draws for iteration ``k``: F and F*, the pairs added, the distance map."""
    head = fit.head
    m = np.asarray(head.standard_to_scan, float) if scan_frame else np.eye(4)
    unit = float(getattr(fit, "working_to_final", 1.0))

    def frame(p):   # the fit's working frame (reference size) → what the view shows
        p = np.asarray(p, float).reshape(-1, 3) * unit
        return p @ m[:3, :3].T + m[:3, 3]

    records = list(fit.iterations or [])
    dist = np.asarray(head.skin_fields.get("scan_distance", np.full(head.skin.n_vertices, np.nan)), float)
    finite = dist[np.isfinite(dist)]
    skin = head.skin.vertices @ m[:3, :3].T + m[:3, 3]
    out = {"skin": skin, "distance": dist, "F": None, "F*": None, "added": np.zeros((0, 3)),
           "distance_max": float(np.percentile(finite, 98)) if len(finite) else 1.0,
           "marker": 0.004 * float(np.ptp(skin, axis=0).max())}
    summary = fit.distances[min(k + 1, len(fit.distances) - 1)] if fit.distances else {}
    if not records:
        out["text"] = f"No refinement iterations; median distance {summary.get('median_mm', float('nan')):.2f} mm"
        return out
    rec = records[min(k, len(records) - 1)]
    tris = np.asarray(rec.triangles)
    out["F"] = (frame(rec.f_vertices), tris)
    out["F*"] = (frame(rec.fstar_vertices), tris)
    n_old = len(rec.fstar_vertices) - int(rec.accepted_new + rec.rejected_scan + rec.rejected_skin)
    new = np.asarray(rec.fstar_vertices)[max(n_old, 0):]
    out["added"] = frame(new[np.isfinite(new).all(axis=1)])
    out["text"] = (f"Iteration {rec.iteration} of {len(records)}: {rec.accepted_new} landmark pairs added "
                   f"({rec.rejected_scan} rejected on the scan, {rec.rejected_skin} on the skin), "
                   f"{rec.pairs_total} in all; median scan-to-skin distance {summary.get('median_mm', float('nan')):.2f} mm, "
                   f"95th percentile {summary.get('p95_mm', float('nan')):.2f} mm.")
    return out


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
