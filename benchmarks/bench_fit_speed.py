"""Speed of the whole automatic ``fit_head`` per stage, against trimesh's nricp_amberg registration alone.

    .venv/bin/python benchmarks/bench_fit_speed.py [--repeat 1] [--nricp] [--save OUT.npz] [--compare OLD.npz]

Per real scan (automatic initialisation: Lee Perry-Smith, rvcg humface, rvcg dummyhead): wall and CPU seconds of
the whole fit, wall seconds per stage (``FitResult.timings``), the scan-to-skin median / p95 (as bench_fit.py
measures them), the rvcg landmark errors, and with ``--nricp`` the wall and CPU seconds of nricp_amberg alone
(bench_fit.py's settings) in the same run. ``--save`` keeps the initial landmarks and the fitted skin of each
scan; ``--compare`` prints how far a later run's landmarks and skin are from a saved one (did a speed-up change
the result?). open3d is imported (~1 s) before the first timing. Load average is printed at the start and the end:
timings are only comparable in one run.
"""
from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np
from bench_fit import SCANS, evaluate, nricp, rvcg_error, timed

from workbench.core.fitting import fit_head
from workbench.core.fitting.surface import Surface
from workbench.core.io.meshio import read_mesh
from workbench.core.reference.heads import load_reference

CASES = ("lee-perry-smith/LeePerrySmith_decoded.obj", "rvcg/humface.obj", "rvcg/dummyhead.obj")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=1, help="fits per scan (the fastest is reported)")
    ap.add_argument("--nricp", action="store_true", help="also time nricp_amberg alone on each scan")
    ap.add_argument("--save", type=Path)
    ap.add_argument("--compare", type=Path)
    ap.add_argument("--only", help="substring of the scan path to run")
    args = ap.parse_args()
    ref = load_reference()
    Surface(ref.skin).closest(ref.skin.vertices[:10])   # open3d's import and first scene (~1 s) outside the timings
    old = dict(np.load(args.compare)) if args.compare else {}
    keep: dict = {}
    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    for rel in CASES:
        if args.only and args.only not in rel:
            continue
        path = SCANS / rel
        if not path.is_file():
            continue
        scan, rep = read_mesh(path)
        csv_path = path.with_name(path.stem + "_landmarks.csv")
        truth = rvcg_error(csv_path)[0] if csv_path.is_file() else None
        runs = [timed(lambda: fit_head(scan, ref, scale_known=not rep.arbitrary)) for _ in range(args.repeat)]
        result, wall, cpu = min(runs, key=lambda r: r[1])
        surf = Surface(result.working_scan)
        pts, faces = surf.sample(20000, seed=5)
        s = evaluate(ref, result, result.head.skin.vertices / result.working_to_final, (pts, surf.normals[faces]))
        stem = path.stem
        stages = " ".join(f"{k} {v:.2f}" for k, v in result.timings.items())
        print(f"{stem:22s} fit {wall:6.2f} s wall {cpu:6.2f} s CPU (walls {' '.join(f'{r[1]:.2f}' for r in runs)}); "
              f"median {s['median_mm']:.3f} p95 {s['p95_mm']:.3f} frac {s['fraction']:.2f} flip {s['flipped']} "
              f"self-x {s['self_x']}")
        print(f"{'':22s} stages: {stages}")
        if truth is not None:
            print(f"{'':22s} {truth(result)}")
        keep[f"{stem}_initial"] = result.landmarks.positions
        keep[f"{stem}_skin"] = result.head.skin.vertices
        if f"{stem}_skin" in old:
            d_skin = np.linalg.norm(old[f"{stem}_skin"] - result.head.skin.vertices, axis=1)
            d_init = np.linalg.norm(old[f"{stem}_initial"] - result.landmarks.positions, axis=1)
            print(f"{'':22s} vs saved: initial landmarks moved median {np.median(d_init):.3f} max "
                  f"{d_init.max():.3f} mm; skin vertices median {np.median(d_skin):.3f} max {d_skin.max():.3f} mm")
        if args.nricp:
            _, w2, c2 = timed(lambda: nricp(result.initial_skin, ref.skin.faces, result.working_scan))
            print(f"{'':22s} nricp_amberg alone {w2:6.2f} s wall {c2:6.2f} s CPU")
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    if args.save:
        np.savez(args.save, **keep)


if __name__ == "__main__":
    main()
