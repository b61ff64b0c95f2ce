"""Scans per minute of `headshop batch fit` on 1 and 2 local Dask workers, against the same fits run one after
another in one process (the baseline), all in one run.

    python benchmarks/bench_batch.py [--scans 6] [--iterations 3]

The scans are synthetic face scans made from the reference head (tests/fitting_synth.py), each with its own
smooth deformation, so every run fits the same inputs. Prints a table; the figures go in docs/performance.md.
"""
from __future__ import annotations

import argparse
import os
import platform
import shutil
import sys
import tempfile
import time
from pathlib import Path

from workbench.commands.batch import collect_items, run_batch, run_item
from workbench.core.io.meshio import write_mesh
from workbench.core.reference.heads import load_reference

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))   # tests/fitting_synth.py
from fitting_synth import face_scan, smooth_warp, truth_landmarks  # noqa: E402


def make_scans(folder: Path, n: int) -> None:
    ref = load_reference("f")
    for seed in range(n):
        _, skin = truth_landmarks(ref, smooth_warp(ref, seed=seed))
        write_mesh(face_scan(skin, seed=seed), folder / f"synth_{seed:02d}.ply")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scans", type=int, default=6)
    ap.add_argument("--iterations", type=int, default=3)
    args = ap.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="bench-batch-"))
    try:
        (work / "scans").mkdir()
        make_scans(work / "scans", args.scans)
        extra = ["--iterations", str(args.iterations)]
        print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
              f"load {os.getloadavg()[0]:.2f} at start; {args.scans} synthetic face scans, fit --iterations "
              f"{args.iterations}\n")
        rows = []
        items = collect_items("fit", work / "scans", work / "seq", extra=extra)
        for it in items:
            Path(it.output).parent.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        outcomes = [run_item(it.argv)["outcome"] for it in items]
        rows.append(("one process, one after another (baseline)", "-", time.perf_counter() - t0, outcomes))
        for workers in (1, 2):
            out = work / f"dask{workers}"
            items = collect_items("fit", work / "scans", out, extra=extra)
            t0 = time.perf_counter()
            result = run_batch(items, out / "summary.csv", workers=workers)
            rows.append(("headshop batch fit, local cluster", str(workers), time.perf_counter() - t0,
                         [r["outcome"] for r in result]))
        base = rows[0][2]
        print(f"{'run':44s} {'workers':>7s} {'wall s':>8s} {'scans/min':>9s} {'vs baseline':>11s}  outcomes")
        for name, workers, wall, outs in rows:
            print(f"{name:44s} {workers:>7s} {wall:8.1f} {60 * len(outs) / wall:9.1f} {base / wall:10.2f}x  "
                  f"{outs.count('ok')}/{len(outs)} ok")
        print(f"\nload {os.getloadavg()[0]:.2f} at end (wall times include each cluster's start and stop)")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
