"""Benchmark: muscle rebuild on the reference head, against the whole head warp it is part of (same run).

    .venv/bin/python benchmarks/bench_muscles.py [--head reference] [--repeats 20]

Prints best-of-N times for `rebuild_muscles`, for a 4x denser skin (every skin triangle split in four, the grids
carried over) and, as the baseline, for `HeadModel.warped` under a 1 % scale (skin, skull TPS, organs, and the
rebuild), plus the one-off `paint_muscles`. The goal is a rebuild under 50 ms on the reference head.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from workbench.core.model.muscles import paint_muscles, rebuild_muscles


def best_of(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def denser(head):
    """The same head with each skin triangle split in four (midpoints), grids moved to the matching sub-triangle."""
    from workbench.core.geometry.mesh import Mesh, SurfacePoints

    skin = head.skin
    f = skin.faces
    edges = np.sort(np.vstack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    uniq, inv = np.unique(edges, axis=0, return_inverse=True)
    mid = skin.vertices[uniq].mean(1)
    m = len(skin.vertices) + inv.reshape(3, -1).T            # (F, 3): midpoints of edges 01, 12, 20
    faces = np.vstack([np.c_[f[:, 0], m[:, 0], m[:, 2]], np.c_[m[:, 0], f[:, 1], m[:, 1]],
                       np.c_[m[:, 2], m[:, 1], f[:, 2]], np.c_[m[:, 0], m[:, 1], m[:, 2]]])
    out = head.copy()
    out.skin = Mesh(np.vstack([skin.vertices, mid]), faces, skin.name)
    for mus in out.muscles:  # the centre sub-triangle of each old triangle, re-attached by closest point
        mus.grid = SurfacePoints.from_points(out.skin, mus.grid.positions(skin))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--head", default="reference")
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args(argv)
    from workbench.core.reference.heads import load_head_or_reference

    head = load_head_or_reference(args.head)
    t = time.perf_counter()
    head.muscles = paint_muscles(head)
    paint = time.perf_counter() - t
    dense = denser(head)
    from workbench.core.geometry.warp import SimilarityWarp

    src = head.skin.vertices[:: max(1, len(head.skin.vertices) // 50)]
    warp = SimilarityWarp(src, 1.01 * src)
    rows = [
        ("rebuild_muscles, reference skin", len(head.skin.vertices),
         best_of(lambda: rebuild_muscles(head), args.repeats)),
        ("rebuild_muscles, 4x denser skin", len(dense.skin.vertices),
         best_of(lambda: rebuild_muscles(dense), args.repeats)),
        ("baseline: HeadModel.warped (1 % scale)", len(head.skin.vertices), best_of(lambda: head.warped(warp), 5)),
        ("paint_muscles (one-off)", len(head.skin.vertices), paint),
    ]
    base = rows[2][2]
    print(f"{'operation':42s} {'skin vertices':>13s} {'best ms':>9s} {'x baseline':>10s}")
    for name, nv, sec in rows:
        print(f"{name:42s} {nv:13d} {1000 * sec:9.1f} {sec / base:10.2f}")


if __name__ == "__main__":
    main()
