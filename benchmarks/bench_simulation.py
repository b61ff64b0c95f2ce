"""Simulation speed: leapfrog steps per second on the reference head and on a 1-to-4 subdivided skin (4× the
triangles), on one core, and the real-time factor at the default time step.

    .venv/bin/python benchmarks/bench_simulation.py [--steps 2000]

Both integrators are timed in the same run: the numpy/scipy step (sparse incidence products) and the compiled
numba kernel (same arithmetic, used when numba is installed). Baseline, also in the same run: the edge-spring
forces alone computed with a gather and ``np.add.at`` scatter, the obvious numpy alternative to the sparse form.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
from threadpoolctl import threadpool_limits

from workbench.core.reference.heads import load_reference
from workbench.core.simulation import DEFAULT_DT, Simulator, build_system, load_expression
from workbench.core.simulation.tissue import skin_edges


def subdivided(head):
    """The head with its skin split 1-to-4 (original vertices keep their indices, so muscle data stays valid)."""
    import trimesh

    verts, faces = trimesh.remesh.subdivide(head.skin.vertices, head.skin.faces)
    out = head.copy()
    out.skin = head.skin.with_vertices(verts[: head.skin.n_vertices])
    out.skin.vertices, out.skin.faces = np.asarray(verts, float), np.asarray(faces, np.int64)
    out.skin.vertex_data = {}
    return out


def time_steps(sim, steps: int) -> tuple[float, float]:
    """(steps per wall-clock second, steps per CPU second of this process): on a shared machine the second
    is what one core delivers while this process holds it."""
    sim.step(50)                                     # warm caches (and compile the kernel)
    wall, cpu = time.perf_counter(), time.process_time()
    sim.step(steps)
    return steps / (time.perf_counter() - wall), steps / (time.process_time() - cpu)


def baseline_edges(head, steps: int) -> float:
    """Edge spring forces with fancy indexing + np.add.at (the obvious alternative to sparse products)."""
    x = head.skin.vertices.copy()
    e = skin_edges(head.skin.faces)
    rest = np.linalg.norm(x[e[:, 0]] - x[e[:, 1]], axis=1)
    start = time.perf_counter()
    for _ in range(steps):
        d = x[e[:, 0]] - x[e[:, 1]]
        length = np.linalg.norm(d, axis=1)
        f = (1.0 - rest / length)[:, None] * d
        out = np.zeros_like(x)
        np.add.at(out, e[:, 0], -f)
        np.add.at(out, e[:, 1], f)
    return steps / (time.perf_counter() - start)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    args = ap.parse_args(argv)
    ref = load_reference()
    smile = load_expression("smile")
    rows = []
    with threadpool_limits(1):
        for label, head in (("reference", ref), ("reference 1-to-4", subdivided(ref))):
            t0 = time.perf_counter()
            system = build_system(head)
            build = time.perf_counter() - t0
            speeds = []
            for compiled in (False, True):
                sim = Simulator(system, DEFAULT_DT, compiled=compiled)
                sim.set_controls(smile.arrays(system.layer.names)[0])
                speeds.append(time_steps(sim, args.steps) if sim.compiled or not compiled
                              else (float("nan"), float("nan")))
            base = baseline_edges(head, max(200, args.steps // 5))
            rows.append((label, head.skin.n_vertices, head.skin.n_faces, build, system.largest_stable_dt(),
                         speeds[0], speeds[1], base))
    print(f"one core (threadpoolctl limit 1), default dt = {DEFAULT_DT * 1000:.1f} ms, {args.steps} steps, smile; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print("steps/s per wall-clock second / per CPU second of the process; real-time factor = steps/s x dt")
    print("| mesh | vertices | triangles | build (s) | stable dt (ms) | numpy/scipy steps/s (real-time x) "
          "| compiled steps/s (real-time x) | baseline: edge forces only, np.add.at (evals/s) |")
    print("|---|---|---|---|---|---|---|---|")

    def cell(pair):
        return (f"{pair[0]:.0f} / {pair[1]:.0f} ({pair[0] * DEFAULT_DT:.1f}x / {pair[1] * DEFAULT_DT:.1f}x)")

    for r in rows:
        print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.2f} | {r[4] * 1000:.2f} | {cell(r[5])} | {cell(r[6])} "
              f"| {r[7]:.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
