"""Offscreen frame times: skin shader vs plain shading (the baseline, same scene, same run), skin updates.

Run: ``.venv/bin/python benchmarks/bench_render.py [WIDTH]``. Prints a table; EGL/llvmpipe on CPU here.
"""
from __future__ import annotations

import platform
import sys
import time

import numpy as np

from workbench.core.reference.heads import load_reference
from workbench.render.pictures import build_scene, offscreen_plotter, render_head, snapshot


def per_frame(fn, repeats: int = 5) -> float:
    fn()                                                   # warm-up: shader compilation, buffers
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - start) / repeats


def main(width: int = 1024) -> None:
    head = load_reference("f")
    rows = []
    plotter = offscreen_plotter((width, width))
    aa_plotter = offscreen_plotter((width, width), antialias=True)
    try:
        scene = build_scene(plotter, head, shading="plain")
        scene.set_view("three-quarter")
        plain = per_frame(lambda: snapshot(plotter))
        scene.set_shading("skin")
        skin = per_frame(lambda: snapshot(plotter))
        scene.set_skin_opacity(0.35)
        scene.set_visible("bones", True)
        translucent = per_frame(lambda: snapshot(plotter))
        scene.set_skin_opacity(1.0)
        rest = head.skin.vertices
        moved = [rest + 0.5 * np.sin(k) for k in range(6)]
        count = iter(range(10 ** 6))
        update = per_frame(lambda: scene.set_skin_vertices(moved[next(count) % 6]))
        animate = per_frame(lambda: (scene.set_skin_vertices(moved[next(count) % 6]), snapshot(plotter)))
        aa_scene = build_scene(aa_plotter, head, shading="skin")
        aa_scene.set_view("three-quarter")
        antialiased = per_frame(lambda: snapshot(aa_plotter), repeats=2)
    finally:
        plotter.close()
        aa_plotter.close()
    start = time.perf_counter()
    render_head(head, None, size=(width, width))
    once = time.perf_counter() - start
    rows += [("frame, plain shading (baseline)", plain, 1.0), ("frame, skin shader", skin, skin / plain),
             ("frame, skin shader, translucent + skull (depth peeling)", translucent, translucent / plain),
             ("frame, skin shader, antialias (SSAA)", antialiased, antialiased / plain),
             ("set_skin_vertices (no render)", update, update / plain),
             ("animation frame: set_skin_vertices + render", animate, animate / plain),
             ("render_head from scratch (plotter, scene, shader compile)", once, once / plain)]
    print(f"# Offscreen rendering, {width}x{width}, reference head ({head.skin.n_vertices} skin vertices, "
          f"{head.skin.n_faces} triangles); {platform.processor() or platform.machine()}, EGL (llvmpipe)")
    print("| operation | time (ms) | × plain frame |")
    print("|---|---|---|")
    for name, t, ratio in rows:
        print(f"| {name} | {1000 * t:.1f} | {ratio:.2f} |")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 1024)
