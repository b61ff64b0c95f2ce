"""Labelled pictures of the reference head for docs/ (front, profile, three-quarter; skull; muscles).

Usage: python tools/render_reference_pictures.py [HEAD] [-o docs/images] [--zoom REGION]
Offscreen pyvista; the render engineer's `headshop render` is the application's way to draw a head.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

VIEWS = {  # camera direction from the head (standard frame: x left, y up, z forward)
    "front": (0.0, 0.0, 1.0),
    "profile": (-1.0, 0.0, 0.0),          # the subject's right side
    "three-quarter": (-0.7, 0.15, 0.7),
    "back": (0.0, 0.2, -1.0),
    "below": (0.0, -1.0, 0.35),
}


def polydata(mesh):
    import pyvista as pv

    return pv.PolyData(mesh.vertices, np.hstack([np.full((mesh.n_faces, 1), 3), mesh.faces]).ravel())


def draw(head, view: str, path: Path, skin_opacity: float = 1.0, skull: bool = False, labels: bool = True,
         focus=None, scale: float = 1.0, muscles: bool = False, size=(1100, 1300)):
    import pyvista as pv

    p = pv.Plotter(off_screen=True, window_size=size)
    p.set_background("white")
    p.add_mesh(polydata(head.skin), color=(0.93, 0.80, 0.70), opacity=skin_opacity, smooth_shading=True)
    if skull or skin_opacity < 1:
        for part, colour in (("skull", "ivory"), ("mandible", "wheat"), ("upper_teeth", "white"),
                             ("lower_teeth", "white"), ("tongue", "salmon")):
            p.add_mesh(polydata(head.part(part)), color=colour, smooth_shading=True)
    p.add_mesh(polydata(head.eyes), color=(0.3, 0.35, 0.45), smooth_shading=True)
    if muscles:
        _draw_muscles(p, head)
    if labels:
        pos = head.skin_landmark_positions()
        names = list(pos)
        pts = np.array([pos[n] for n in names])
        p.add_points(pts, color="red", point_size=9, render_points_as_spheres=True)
        side = np.asarray(VIEWS[view])
        show = [i for i, n in enumerate(names) if _faces_camera(pts[i], side) or view == "front"]
        if show:
            p.add_point_labels(pts[show], [names[i] for i in show], font_size=13, point_size=1,
                               shape_opacity=0.6, always_visible=True)
        if skull:
            bpos = head.skull_landmark_positions()
            bn = list(bpos)
            bp = np.array([bpos[n] for n in bn])
            p.add_points(bp, color="blue", point_size=9, render_points_as_spheres=True)
            sel = [i for i in range(len(bn)) if _faces_camera(bp[i], side) or view == "front"]
            p.add_point_labels(bp[sel], [bn[i] for i in sel], font_size=12, point_size=1, text_color="navy",
                               shape_opacity=0.5, always_visible=True)
    centre = head.skin.vertices.mean(0) if focus is None else np.asarray(focus)
    d = np.asarray(VIEWS[view], float)
    d /= np.linalg.norm(d)
    p.camera.focal_point = centre
    p.camera.position = centre + d * 700 / scale
    p.camera.up = (0, 1, 0)
    p.camera.view_angle = 30
    p.screenshot(str(path))
    p.close()


def _faces_camera(point, side) -> bool:
    return True if side is None else float(np.dot(point[[0, 2]], np.asarray(side)[[0, 2]])) > -20


def _draw_muscles(p, head):
    import pyvista as pv

    colours = [(0.7, 0.1, 0.1), (0.55, 0.15, 0.25)]
    for k, m in enumerate(head.muscles):
        f = np.asarray(m.fibres)
        if f.size == 0:
            continue
        for c in range(f.shape[1]):
            p.add_mesh(pv.lines_from_points(f[:, c]), color=colours[k % 2], line_width=3)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("head", nargs="?", default=str(ROOT / "resources/reference/reference_f.head"))
    ap.add_argument("-o", "--out", default=str(ROOT / "docs/images"))
    ap.add_argument("--prefix", default="reference")
    ap.add_argument("--inspect", action="store_true", help="also write close-ups (eyes, nose, ear, mouth) to --out")
    args = ap.parse_args(argv)
    from workbench.core.headfile import load_head

    head = load_head(args.head)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for view in ("front", "profile", "three-quarter"):
        draw(head, view, out / f"{args.prefix}-{view}.png")
    draw(head, "profile", out / f"{args.prefix}-skull-profile.png", skin_opacity=0.25, skull=True)
    draw(head, "front", out / f"{args.prefix}-skull-front.png", skin_opacity=0.25, skull=True)
    if head.muscles:
        draw(head, "front", out / f"{args.prefix}-muscles.png", skin_opacity=0.6, labels=False, muscles=True)
    if args.inspect:
        pos = head.skin_landmark_positions()
        draw(head, "front", out / f"{args.prefix}-zoom-eye.png", focus=pos["ex_r"] * 0.5 + pos["en_r"] * 0.5,
             scale=4)
        draw(head, "front", out / f"{args.prefix}-zoom-mouth.png", focus=pos["sn"] * 0.5 + pos["pg"] * 0.5, scale=3)
        draw(head, "profile", out / f"{args.prefix}-zoom-ear.png", focus=pos["t_r"], scale=4)
        draw(head, "three-quarter", out / f"{args.prefix}-zoom-nose.png", focus=pos["prn"], scale=4)
        draw(head, "below", out / f"{args.prefix}-zoom-below.png", focus=pos["pg"], scale=2.5)
        draw(head, "back", out / f"{args.prefix}-back.png")


if __name__ == "__main__":
    main()
