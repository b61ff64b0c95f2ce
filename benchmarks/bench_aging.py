"""Aging benchmark: the reference head 25 → 1, 5, 12 and back, 5 → 20 → 5; accuracy and time.

    python benchmarks/bench_aging.py [--repeat 5]

Times are the best of ``--repeat`` runs (the machine is shared). "solve" is targets + landmark solve;
"warp" is HeadModel.warped (skin, skull, mandible, teeth, tongue, eyes, muscle rebuild) with the one TPS.
Baselines in the same run: the per-axis systems solved by dense least squares (np.linalg.lstsq) instead of
the clamped SVD, and with the paper's explicit λ unknowns instead of eliminating them.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def best(fn, repeat):
    """(best wall seconds, best CPU seconds of this process, result); CPU time is what an unshared machine
    would take, near enough: the 2 cores here are shared by several people."""
    walls, cpus, out = [], [], None
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
    return min(walls), min(cpus), out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    from workbench.core.aging import age as A
    from workbench.core.aging import growth as G
    from workbench.core.aging import solver as S
    from workbench.core.aging.targets import build_targets, puff_factor, repair_triangles
    from workbench.core.anthropometry.norms import load_norms
    from workbench.core.reference.heads import load_reference

    ref = load_reference("f")
    norms = load_norms()
    prep = G.prepare(ref, norms)
    index = {n: i for i, n in enumerate(prep.names)}
    anchor = [index["t_r"], index["t_l"]]
    midline = [i for i, n in enumerate(prep.names) if not n.endswith(("_r", "_l"))]
    pairs = G.reference_pairs(prep.names, anchor)
    print(f"reference: {ref.skin.n_vertices} skin vertices, {len(prep.names)} skin landmarks, "
          f"{len(pairs)} soft pairs\n")
    print("times in seconds, CPU (wall in brackets); lstsq and explicit λ are the baselines for the solve")
    print(f"{'25 ->':>5} {'hard':>4} {'miss mm':>7} {'max dz':>6} {'solve':>14} {'warp':>14} {'solve+warp':>14} "
          f"{'dense lstsq':>14} {'explicit λ':>14} {'passes':>6}")
    for to in (1, 5, 12, 20):
        def targets():
            t, _ = build_targets(norms, prep.values, "f", 25, to)
            repair_triangles(t, prep.values)
            return t

        def solve(**kw):
            t = targets()
            cons = G._constraints(t, prep)
            sol = S.solve_landmarks(prep.points, cons, G.global_scale(t, prep.rest_values), anchor=anchor,
                                    midline=midline, pairs=pairs, **kw)
            return t, sol

        w_solve, c_solve, (tg, sol) = best(solve, args.repeat)
        w_lstsq, c_lstsq, _ = best(lambda: solve(dense_lstsq=True), args.repeat)
        w_expl, c_expl, _ = best(lambda: solve(explicit_lambda=True), args.repeat)
        warp = G.final_warp(prep, tg, sol.positions, puff_factor(0.05, 25, to))
        w_warp, c_warp, _ = best(lambda: ref.warped(warp), args.repeat)
        result = A.age_head(ref, to)
        hard = [t for t in result.targets if t.hard]
        miss = max(abs(t.achieved - t.target) for t in hard)
        dz = max(abs(t.z_to - t.z_from) for t in hard if t.rule == "z-score")
        cells = [(c_solve, w_solve), (c_warp, w_warp), (c_solve + c_warp, w_solve + w_warp), (c_lstsq, w_lstsq),
                 (c_expl, w_expl)]
        print(f"{to:>5} {len(hard):>4} {miss:>7.3f} {dz:>6.3f} "
              + " ".join(f"{c:>6.3f} ({w:>5.3f})" for c, w in cells) + f" {sol.iterations:>6}")
    print("\nround trips (max landmark distance, mm):")
    p0 = ref.skin_landmarks.array(ref)
    for to in (1, 5, 12):
        down = A.age_head(ref, to).head
        back = A.age_head(down, 25).head
        print(f"  25 -> {to:>2} -> 25: {np.abs(back.skin_landmarks.array(back) - p0).max():.3f}")
    five = A.age_head(ref, 5).head
    again = A.age_head(A.age_head(five, 20).head, 5).head
    print(f"  5 -> 20 -> 5:   {np.abs(again.skin_landmarks.array(again) - five.skin_landmarks.array(five)).max():.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
