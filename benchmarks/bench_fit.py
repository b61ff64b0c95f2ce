"""Fit the reference head to real and synthetic scans; compare with trimesh's nricp_amberg in the same run.

    .venv/bin/python benchmarks/bench_fit.py [--quick]

Per scan: scan-to-fitted-skin distance (median, p95, mm) over scan samples that have a counterpart on the
head (closest skin point ≤ 10 mm, normals within 60°, not on the skin's open neck border: see
workbench/core/fitting/metrics.py), for our fit, the same fit without its dense stage ("no-dense": the
refinement's TPS skin, i.e. before/after), and nricp_amberg started from the same initial warp on the same
reference skin; wall and CPU time of each; flipped triangles (normal reversed vs. the reference)
and self-intersecting triangles (beyond the reference's own) of the fitted skin; the largest displacement,
relative to the initial warp, of skin vertices where the scan has no data, and the roughness there ("rough":
the largest |d_i − mean of the neighbours' d| of that displacement d; a spike shows up here). Synthetic scans
made from the reference (random smooth warp, noise, holes, cropping, dense remesh) report held-out landmark errors.
"""
from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np

from workbench.core.errors import InputError
from workbench.core.fitting import dense, fit_head, metrics
from workbench.core.fitting.surface import Surface
from workbench.core.io.meshio import read_mesh
from workbench.core.reference.heads import load_reference

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))   # tests/fitting_synth.py
from fitting_synth import GIVEN, HELD_OUT, face_scan, random_pose, smooth_warp, truth_landmarks  # noqa: E402

SCANS = Path(__file__).resolve().parents[2] / "shared" / "data" / "scans"
RVCG7 = ["ex_r", "en_r", "en_l", "ex_l", "prn", "ch_r", "ch_l"]


def timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def nricp(initial_skin: np.ndarray, faces: np.ndarray, scan_mesh) -> np.ndarray:
    """trimesh's Amberg non-rigid ICP from the initial warp, a few steps, 10 mm correspondence threshold."""
    import trimesh
    from trimesh.registration import nricp_amberg

    src = trimesh.Trimesh(initial_skin, faces, process=False)
    tgt = trimesh.Trimesh(scan_mesh.vertices, scan_mesh.faces, process=False)
    steps = [[0.02, 3, 0.5, 5], [0.007, 3, 0.5, 5], [0.002, 3, 0.5, 5]]   # stiffness ↓, landmark w, normal w, iters
    return np.asarray(nricp_amberg(src, tgt, steps=steps, distance_threshold=10.0))


def evaluate(ref, result, skin_working: np.ndarray, samples) -> dict:
    pts, normals = samples
    skin = ref.skin.with_vertices(skin_working)
    d, ok = metrics.scan_to_skin(pts, normals, skin)
    s = metrics.summary(d * result.working_to_final, ok)
    s["flipped"] = metrics.flipped_triangles(ref.skin, skin)
    s["self_x"] = metrics.self_intersections(skin) - metrics.self_intersections(ref.skin)
    no_data = np.isnan(metrics.skin_scan_distance(skin, Surface(result.working_scan)))
    move = np.linalg.norm(skin_working - result.initial_skin, axis=1)[no_data]
    s["nodata_max_mm"] = float(move.max() * result.working_to_final) if len(move) else 0.0
    # a spike is a vertex that moved differently from its neighbours: |d_i − mean of the neighbours' d|
    lap = dense.graph_laplacian(ref.skin.faces, ref.skin.n_vertices)
    rough = np.linalg.norm(lap @ (skin_working - result.initial_skin), axis=1) / lap.diagonal()
    s["nodata_rough_mm"] = float(rough[no_data].max() * result.working_to_final) if no_data.any() else 0.0
    return s


def row(name, method, s, wall, cpu, extra=""):
    print(f"{name:24s} {method:8s} {s['median_mm']:7.3f} {s['p95_mm']:7.3f} {s['fraction']:6.2f} {wall:7.2f} "
          f"{cpu:7.2f} {s['flipped']:5d} {s['self_x']:6d} {s['nodata_max_mm']:8.2f} {s['nodata_rough_mm']:7.2f}"
          f"  {extra}")


def run_case(ref, name, scan, landmarks=None, scale_known=True, truth=None, with_nricp=True, without_dense=True):
    result, wall, cpu = timed(lambda: fit_head(scan, ref, landmarks=landmarks, scale_known=scale_known))
    surf = Surface(result.working_scan)
    pts, faces = surf.sample(20000, seed=5)
    samples = (pts, surf.normals[faces])
    # the head is in the scan's true size; the comparison runs in the working frame (reference size)
    ours_skin = result.head.skin.vertices / result.working_to_final
    ours = evaluate(ref, result, ours_skin, samples)
    extra = (f"tris {scan.n_faces}, pairs {result.pairs_per_iteration[-1]}, dense stage "
             f"{result.timings.get('dense', 0.0):.2f} s, backed off {int(result.dense.backed_off.sum())} vertices")
    if truth is not None:
        extra += f", landmarks {truth(result)}"
    row(name, "headshop", ours, wall, cpu, extra)
    out = {"ours": ours, "wall": wall, "cpu": cpu}
    if without_dense:   # before/after: the same fit stopped after the feature-mesh refinement (TPS skin)
        tps, w1, c1 = timed(lambda: fit_head(scan, ref, landmarks=landmarks, scale_known=scale_known, dense=False))
        tps_eval = evaluate(ref, tps, tps.head.skin.vertices / tps.working_to_final, samples)
        row(name, "no-dense", tps_eval, w1, c1, f"landmarks {truth(tps)}" if truth is not None else "")
    if with_nricp:
        nr, w2, c2 = timed(lambda: nricp(result.initial_skin, ref.skin.faces, result.working_scan))
        base = evaluate(ref, result, nr, samples)
        start = sum(result.timings.get(k, 0.0) for k in ("prepare", "pose", "landmarks", "initial_warp"))
        # nricp needs the same start (pose, landmarks, initial warp) that our fit's wall time includes
        row(name, "nricp", base, w2, c2, f"with the shared start ({start:.2f} s): {w2 + start:.2f} s wall")
        out.update(nricp=base, nricp_wall=w2, nricp_cpu=c2)
    init = evaluate(ref, result, result.initial_skin, samples)
    row(name, "initial", init, 0.0, 0.0, "(initial landmark warp, for reference)")
    return out


def rvcg_error(path: Path):
    rows = list(csv.DictReader(open(path)))
    true = np.array([[float(r[a]) for a in "xyz"] for r in rows])

    def err(result):
        pos = result.head.skin_landmark_positions()
        s = result.head.standard_to_scan
        fit = np.array([pos[n] for n in RVCG7]) @ s[:3, :3].T + s[:3, 3]
        e = np.linalg.norm(fit - true, axis=1)
        return "err mm " + " ".join(f"{n}={v:.1f}" for n, v in zip(RVCG7, e))
    return err, dict(zip(RVCG7, true))


def held_out(truth_pos, to_scan=np.eye(4)):
    scale = np.cbrt(np.linalg.det(to_scan[:3, :3]))

    def err(result):
        pos = result.head.skin_landmark_positions()
        s = result.head.standard_to_scan
        e = np.array([np.linalg.norm((pos[n] @ s[:3, :3].T + s[:3, 3]) - (truth_pos[n] @ to_scan[:3, :3].T
                                                                         + to_scan[:3, 3])) / scale for n in HELD_OUT])
        return f"held-out median {np.median(e):.2f} max {e.max():.2f} mm"
    return err


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="skip the dense remesh and nricp on synthetic scans")
    args = ap.parse_args()
    ref = load_reference()
    # warm-up, untimed: open3d's and trimesh's imports and first calls would otherwise land in the first case
    import trimesh.registration  # noqa: F401

    Surface(ref.skin).closest(ref.skin.vertices[:10])
    print(f"reference skin: {ref.skin.n_vertices} vertices, {ref.skin.n_faces} triangles")
    print(f"{'scan':24s} {'method':8s} {'median':>7s} {'p95':>7s} {'frac':>6s} {'wall s':>7s} {'cpu s':>7s} "
          f"{'flip':>5s} {'self-x':>6s} {'nodata':>8s} {'rough':>7s}")
    if SCANS.is_dir():
        for rel, lm in (("lee-perry-smith/LeePerrySmith_decoded.obj", None), ("rvcg/humface.obj", "auto"),
                        ("rvcg/humface.obj", "7"), ("rvcg/dummyhead.obj", "auto")):
            scan, rep = read_mesh(SCANS / rel)
            truth, landmarks = None, None
            csv_path = SCANS / rel.replace(".obj", "_landmarks.csv")
            if csv_path.is_file():
                truth, named = rvcg_error(csv_path)
                if lm == "7":
                    landmarks = {n: p * rep.scale_to_mm for n, p in named.items()}
            name = Path(rel).stem + (" +7 landmarks" if landmarks else "")
            try:
                run_case(ref, name, scan, landmarks, scale_known=not rep.arbitrary, truth=truth)
            except InputError as exc:   # a refused scan is a result too: say so and go on with the others
                print(f"{name:24s} refused: {exc}")
    warp = smooth_warp(ref, seed=0)
    truth_pos, skin = truth_landmarks(ref, warp)
    scan = face_scan(skin, seed=0)
    given = {n: truth_pos[n] for n in GIVEN}
    run_case(ref, "synthetic +14 landmarks", scan, given, truth=held_out(truth_pos), with_nricp=not args.quick)
    posed, m = random_pose(scan, seed=2, scale=0.001)
    run_case(ref, "synthetic auto, m, posed", posed, None, scale_known=False, truth=held_out(truth_pos, m),
             with_nricp=False)
    if not args.quick:
        dense = face_scan(skin, seed=0, subdivide=2)
        run_case(ref, "synthetic dense", dense, given, truth=held_out(truth_pos), with_nricp=True)


if __name__ == "__main__":
    main()
