"""How long a report takes for a typical case (issue 8 goal: under 10 s), and where the time goes.

    python benchmarks/bench_report.py [--repeat 3] [CASE.hcase]

Without CASE it builds the typical case of tests/test_report.py: the reference head fitted (3 iterations) to a
synthetic face scan made from it, aged 25 → 12 with 4 uncertainty samples. It then times, in the same run:
the full report (4 head pictures, 2 colour maps, all tables), the same report without pictures, and as the
baseline one offscreen render_views call (2 views of one head: the rendering unit the report repeats).
It also runs ``headshop report`` in a new process (imports and EGL start-up included: what a user waits for).
Wall and CPU seconds are printed: on a shared machine the wall time waits for the CPU, CPU time does not.
"""
from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))   # build_fitted_case of tests/test_report.py


def timed(fn, repeat: int) -> tuple[float, float]:
    """(best wall, its CPU) seconds over ``repeat`` runs."""
    best = None
    for _ in range(repeat):
        w, c = time.perf_counter(), time.process_time()
        fn()
        sample = (time.perf_counter() - w, time.process_time() - c)
        best = sample if best is None or sample[0] < best[0] else best
    return best


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("case", nargs="?", help="a case file (default: build the typical case)")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    from workbench.document.casefile import open_case
    from workbench.render.pictures import render_views
    from workbench.report.pdf import build_report

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if args.case:
            case = open_case(args.case)
        else:
            from test_report import build_fitted_case

            t0 = time.perf_counter()
            case = build_fitted_case(tmp)
            print(f"typical case built in {time.perf_counter() - t0:.1f} s (fit + age, not part of the report)")
        # Warm-up: the first offscreen render pays for EGL and shader start-up once per process.
        render_views(case.head, views=("front",), size=(64, 64))
        rows = [
            ("report, full (pictures + tables)", timed(lambda: build_report(case, tmp / "r.pdf"), args.repeat)),
            ("report, --no-pictures", timed(lambda: build_report(case, tmp / "n.pdf", pictures=False), args.repeat)),
            ("baseline: render_views, 1 head x 2 views, 640 px",
             timed(lambda: render_views(case.head, views=("front", "right"), size=(640, 640)), args.repeat)),
        ]
        size = (tmp / "r.pdf").stat().st_size
        from workbench.document.saving import save_case

        case_file = Path(args.case) if args.case else save_case(case, tmp / "case.hcase")
        cmd = [sys.executable, "-m", "workbench.cli", "report", str(case_file), "-o", str(tmp / "c.pdf"), "--quiet"]
        cold = timed(lambda: subprocess.run(cmd, check=True, capture_output=True), args.repeat)
        # A child's CPU time is not ours: report only its wall time.
        rows.insert(1, ("headshop report CASE (new process: imports, EGL start)", (cold[0], float("nan"))))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, load average {load:.1f}; "
          f"Python {platform.python_version()}; best of {args.repeat}")
    print(f"{'what':52s} {'wall s':>8s} {'CPU s':>8s} {'x baseline':>11s}")
    base = rows[-1][1][0]
    for name, (wall, cpu) in rows:
        print(f"{name:52s} {wall:8.2f} {cpu:8.2f} {wall / base:11.2f}")
    print(f"report PDF size: {size / 1e6:.2f} MB; goal: full report under 10 s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
