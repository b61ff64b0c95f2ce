"""Soft-to-hard movement ratios of the surgery preview (issue 18) on both reference heads, beside the literature.

For each single move the table gives the soft landmark's move over its bone's move along the move's axis (z for
advances, y for vertical moves), the published range where the literature gives one, the ratio of the solve's
rigid start (every skin vertex moved with its tissue frame: the baseline the springs improve on), the solve's
time and steps (set-up apart), folded skin triangles and bone vertices through the skin (alveolar bone within
6 mm of the teeth apart: it borders the mouth, whose gums the mesh does not model).

    python benchmarks/bench_surgery.py [--sex f m]
"""
from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from workbench.core.reference.heads import load_reference
from workbench.core.surgery import BoneSegments, SoftTissueSolve, SurgicalPlan, operate
from workbench.core.surgery.operate import RATIOS, upper_incisor_tip

Z, Y = 2, 1
# (label, plan, axis, [(soft, hard, published range or None, source)])
MOVES = [
    ("mandible advance 6", SurgicalPlan(mandible_advance=6), Z, [r[:3] for r in RATIOS["mandible_advance"]]),
    ("mandible setback 6", SurgicalPlan(mandible_advance=-6), Z, [r[:3] for r in RATIOS["mandible_advance"]]),
    ("maxilla advance 5", SurgicalPlan(maxilla_advance=5), Z, [r[:3] for r in RATIOS["maxilla_advance"]]),
    ("maxilla impaction 4", SurgicalPlan(maxilla_impaction=4), Y,
     [("sn", "subspinale", None), ("ls", "upper_incisor", None)]),
    ("genioplasty advance 5", SurgicalPlan(genioplasty_advance=5), Z, [r[:3] for r in RATIOS["genioplasty_advance"]]),
    ("genioplasty lengthen 4", SurgicalPlan(genioplasty_lengthen=4), Y, [("gn", "menton", None)]),
    ("mandible rotate -3°", SurgicalPlan(mandible_rotate=-3), Z, [("pg", "pogonion", None)]),
    ("bimax: Le Fort 4 + BSSO 6", SurgicalPlan(maxilla_advance=4, mandible_advance=6), Z,
     [("sn", "subspinale", None), ("pg", "pogonion", None)]),
]


def positions(head) -> dict:
    out = head.landmark_positions()
    out["upper_incisor"] = upper_incisor_tip(head)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sex", nargs="+", default=["f", "m"], choices=["f", "m"])
    args = ap.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, numpy {np.__version__}")
    print(f"{'head':4s} {'move':24s} {'soft/hard':>20s} {'soft mm':>8s} {'hard mm':>8s} {'ratio':>6s} "
          f"{'published':>10s} {'in':>3s} {'rigid':>6s} {'solve s':>8s} {'steps':>6s} {'folds':>5s} {'through':>7s}")
    inside = total = 0
    for sex in args.sex:
        head = load_reference(sex)
        t0 = time.perf_counter()
        solver = SoftTissueSolve(head)
        segments = BoneSegments(head)
        print(f"reference_{sex}: tissue set-up {time.perf_counter() - t0:.2f} s (springs, bone ties, stable step)")
        before = positions(head)
        rest_skin = head.skin_landmarks
        for label, plan, axis, rows in MOVES:
            result = operate(head, plan, solver)
            after = positions(result.head)
            rigid_skin = solver.kinematics(segments.plan_pieces(plan)).skin_rigid
            rigid = dict(zip(rest_skin.names, rest_skin.points.positions(head.skin.with_vertices(rigid_skin))))
            for soft, hard, published in rows:
                s = after[soft][axis] - before[soft][axis]
                h = after[hard][axis] - before[hard][axis]
                ratio = s / h
                r0 = (rigid[soft][axis] - before[soft][axis]) / h
                if published:
                    ok = published[0] <= ratio <= published[1]
                    inside, total = inside + ok, total + 1
                    pub, flag = f"{published[0]:g}-{published[1]:g}", "yes" if ok else "NO"
                else:
                    pub, flag = "—", ""
                print(f"{sex:4s} {label:24s} {soft + '/' + hard:>20s} {s:8.2f} {h:8.2f} {ratio:6.3f} {pub:>10s} "
                      f"{flag:>3s} {r0:6.2f} {result.seconds['solve_s']:8.2f} {result.steps:6d} {result.folds:5d} "
                      f"{result.bone_through_skin:7d}")
    print(f"ratios inside the published range: {inside} of {total}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
