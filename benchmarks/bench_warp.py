"""Benchmark: ThinPlateSpline fit + transform against VTK's vtkThinPlateSplineTransform (basis R), same input, same run.

    .venv/bin/python benchmarks/bench_warp.py [--points 100000] [--sizes 60 500 2000 5000] [--vtk-fit-max 500]

VTK's fit grows like n³ with a large constant (n = 1000 took 48.8 s here, see ENVIRONMENT.md), so it is run only
up to --vtk-fit-max landmarks. Beyond that VTK's transform time is estimated: its transform is a loop over the
landmarks for each point, so its time is a·m + b·n·m; a and b come from the two largest measured n (a straight
line through them), which does not flatter us. Those cells are marked "est.".
"""
from __future__ import annotations

import argparse
import os
import platform
import subprocess
import time

import numpy as np

from workbench.core.geometry.warp import ThinPlateSpline


def head_case(n: int, m: int, seed: int = 0):
    """n landmarks on a head-sized shell moved by a smooth field, m points filling the head's box."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    src = d / np.linalg.norm(d, axis=1, keepdims=True) * [75.0, 110.0, 95.0] * rng.uniform(0.8, 1.0, (n, 1))
    tgt = src * [1.04, 0.97, 1.0] + 3.0 * np.sin(src / 35.0) + rng.normal(scale=0.5, size=(n, 3))
    pts = rng.uniform([-80, -120, -100], [80, 120, 100], size=(m, 3))
    return src, tgt, pts


def best_of(fn, repeats: int):
    """(best wall s, CPU s of that run, result); CPU time is what a busy shared machine cannot inflate."""
    runs, result = [], None
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        result = fn()
        runs.append((time.perf_counter() - t, time.process_time() - c))
    wall, cpu = min(runs)
    return wall, cpu, result


def vtk_points(a):
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonCore import vtkPoints

    p = vtkPoints()
    p.SetData(numpy_to_vtk(np.ascontiguousarray(a, dtype=np.float64), deep=True))
    return p


def vtk_run(src, tgt, pts):
    """(fit s, transform s, total CPU s, transform CPU s, moved points) for VTK's TPS with φ(r) = r."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkCommonCore import vtkPoints
    from vtkmodules.vtkCommonTransforms import vtkThinPlateSplineTransform

    tps = vtkThinPlateSplineTransform()
    tps.SetBasisToR()
    tps.SetSourceLandmarks(vtk_points(src))
    tps.SetTargetLandmarks(vtk_points(tgt))
    t, c = time.perf_counter(), time.process_time()
    tps.Update()
    fit, fit_cpu = time.perf_counter() - t, time.process_time() - c
    q, out = vtk_points(pts), vtkPoints()
    t, c = time.perf_counter(), time.process_time()
    tps.TransformPoints(q, out)
    move, move_cpu = time.perf_counter() - t, time.process_time() - c
    return fit, move, fit_cpu + move_cpu, move_cpu, vtk_to_numpy(out.GetData())


def vtk_estimate(measured: list[tuple[int, float]], n: int) -> float:
    """VTK transform seconds at n landmarks from the line through the two largest measured sizes."""
    if len(measured) < 2:
        return measured[-1][1] * n / measured[-1][0] if measured else float("nan")
    (n1, t1), (n2, t2) = measured[-2:]
    slope = (t2 - t1) / (n2 - n1)
    return t2 + slope * (n - n2)


def machine() -> str:
    try:
        model = next(ln.split(":", 1)[1].strip() for ln in subprocess.run(["lscpu"], capture_output=True,
                     text=True).stdout.splitlines() if ln.startswith("Model name"))
    except (OSError, StopIteration):
        model = platform.processor() or "unknown CPU"
    return f"{model}, {os.cpu_count()} cores, numpy {np.__version__}, Python {platform.python_version()}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=100_000)
    ap.add_argument("--sizes", type=int, nargs="+", default=[60, 500, 2000, 5000])
    ap.add_argument("--vtk-fit-max", type=int, default=500, help="largest n for which VTK is fitted for real")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print(f"machine: {machine()}")
    print(f"load average at start: {os.getloadavg()[0]:.1f} (the machine is shared: compare ratios, not seconds)")
    print(f"m = {args.points} points; ours: best of {args.repeats}; VTK: one run\n")
    head = ("n", "ours fit s", "ours transform s", "ours total s", "VTK fit s", "VTK transform s",
            "transform ratio", "total ratio", "ours CPU s (fit+transform)", "VTK CPU s", "CPU ratio transform",
            "max diff vs VTK mm")
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    measured: list[tuple[int, float, float]] = []  # (n, VTK transform wall s, CPU s) for the fitted sizes
    for n in args.sizes:
        src, tgt, pts = head_case(n, args.points)
        fit, fit_cpu, tps = best_of(lambda: ThinPlateSpline(src, tgt), args.repeats)
        move, move_cpu, ours = best_of(lambda: tps.transform(pts), args.repeats)
        if n <= args.vtk_fit_max:
            vfit, vmove, vcpu, vmove_cpu, theirs = vtk_run(src, tgt, pts)
            measured.append((n, vmove, vmove_cpu))
            cells = (f"{vfit:.3f}", f"{vmove:.3f}", f"{vmove / move:.1f}×", f"{(vfit + vmove) / (fit + move):.1f}×",
                     f"{fit_cpu + move_cpu:.3f}", f"{vcpu:.3f}", f"{vmove_cpu / move_cpu:.1f}×",
                     f"{np.abs(ours - theirs).max():.1e}")
        else:
            est = vtk_estimate([(m, w) for m, w, _ in measured], n)
            est_cpu = vtk_estimate([(m, c) for m, _, c in measured], n)
            cells = ("not run (n³)", f"est. {est:.2f}", f"est. {est / move:.1f}×", "> transform ratio",
                     f"{fit_cpu + move_cpu:.3f}", f"est. {est_cpu:.2f} (transform)",
                     f"est. {est_cpu / move_cpu:.1f}×", "—")
        print(f"| {n} | {fit:.3f} | {move:.3f} | {fit + move:.3f} | " + " | ".join(cells) + " |", flush=True)
    print(f"\nload average at end: {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
