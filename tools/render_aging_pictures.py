"""Pictures of the reference head aged to 1, 5, 12 and 20 years (front and profile) for docs/aging.md.

Usage: python tools/render_aging_pictures.py [-o docs/images] [--ages 1 5 12 20] [--puffiness 0.05]
Every panel uses the same parallel-projection camera and scale, so size differences show as they are.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

VIEWS = {"front": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)), "profile": ((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0))}
FOCUS = np.array([0.0, 0.0, -9.0])   # mm, standard frame: about the middle of the adult head
SCALE = 135.0                          # parallel scale (half the picture height, mm), equal for every panel


def polydata(mesh):
    import pyvista as pv

    return pv.PolyData(mesh.vertices, np.hstack([np.full((mesh.n_faces, 1), 3), mesh.faces]).ravel())


def panel(p, head, view: str, title: str) -> None:
    direction, up = VIEWS[view]
    p.add_mesh(polydata(head.skin), color=(0.93, 0.80, 0.70), smooth_shading=True)
    p.add_mesh(polydata(head.eyes), color=(0.3, 0.35, 0.45), smooth_shading=True)
    p.add_text(title, font_size=12, color="black", position="upper_edge")
    p.camera.position = tuple(FOCUS + 800.0 * np.asarray(direction))
    p.camera.focal_point = tuple(FOCUS)
    p.camera.up = up
    p.camera.parallel_projection = True
    p.camera.parallel_scale = SCALE
    # A 10 cm bar at the same place in every panel.
    import pyvista as pv

    lateral = np.cross(np.asarray(up), np.asarray(direction))
    base = FOCUS - 128.0 * np.asarray(up) - 50.0 * lateral
    p.add_mesh(pv.Line(base, base + 100.0 * lateral), color="black", line_width=4)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--out", type=Path, default=ROOT / "docs" / "images")
    ap.add_argument("--ages", type=float, nargs="+", default=[1, 5, 12, 20])
    ap.add_argument("--puffiness", type=float, default=0.05)
    args = ap.parse_args(argv)
    import pyvista as pv

    from workbench.core.aging import age_head
    from workbench.core.reference.heads import load_reference

    reference = load_reference("f")
    heads = [(a, age_head(reference, a, puffiness=args.puffiness).head) for a in args.ages]
    heads.append((reference.age, reference))
    args.out.mkdir(parents=True, exist_ok=True)
    for view in VIEWS:
        p = pv.Plotter(off_screen=True, shape=(1, len(heads)), window_size=(440 * len(heads), 480), border=False)
        p.set_background("white")
        for k, (age, head) in enumerate(heads):
            p.subplot(0, k)
            panel(p, head, view, f"{age:g} y" + (" (reference)" if head is reference else ""))
        path = args.out / f"aging-{view}.png"
        p.screenshot(str(path))
        p.close()
        print("wrote", path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
