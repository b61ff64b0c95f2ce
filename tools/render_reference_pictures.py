"""Labelled pictures of the reference head for docs/ (front, profile, three-quarter; skull; muscles).

Usage: python tools/render_reference_pictures.py [HEAD] [-o docs/images] [--zoom REGION]
Offscreen pyvista; the render engineer's `headshop render` is the application's way to draw a head.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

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
    from workbench.render.eye_shader import apply_eye_shader

    eyes = p.add_mesh(polydata(head.eyes), color="white", smooth_shading=True)
    apply_eye_shader(eyes, head)                 # sclera, iris and pupil, as every other picture draws them
    if muscles:
        _draw_muscles(p, head)
    centre = head.skin.vertices.mean(0) if focus is None else np.asarray(focus)
    d = np.asarray(VIEWS[view], float)
    d /= np.linalg.norm(d)
    camera = centre + d * 700 / scale
    if labels:
        _labels(p, head.skin_landmark_positions(), [head.skin], camera, "red", "black")
        if skull:
            _labels(p, head.skull_landmark_positions(), [head.skull, head.mandible], camera, "blue", "navy")
    p.camera.focal_point = centre
    p.camera.position = camera
    p.camera.up = (0, 1, 0)
    p.camera.view_angle = 30
    p.screenshot(str(path))
    p.close()


LID_CLEARANCE_MM = 4.0      # the visibility ray starts this far out: clear of the lid a margin landmark sits under


def _labels(p, positions: dict, occluders: list, camera: np.ndarray, colour: str, text: str) -> None:
    """Points and names of the landmarks that the camera sees (no occluder between them and the camera)."""
    from workbench.core.geometry.mesh import Mesh
    from workbench.core.reference.surface_probe import Probe

    offsets = np.cumsum([0] + [m.n_vertices for m in occluders[:-1]])
    probe = Probe(Mesh(np.vstack([m.vertices for m in occluders]),
                       np.vstack([m.faces + o for m, o in zip(occluders, offsets)])))
    names = list(positions)
    pts = np.array([positions[n] for n in names])
    to_cam = camera - pts
    dist = np.linalg.norm(to_cam, axis=1)
    t, _ = probe.cast(pts + LID_CLEARANCE_MM * to_cam / dist[:, None], to_cam)
    seen = ~(t < dist - 1.0)
    if abs(camera[0] - positions[names[0]][0]) > 3 * abs(camera[2]):  # a profile: midline points are on the outline
        seen |= np.array([not n.endswith(("_r", "_l")) for n in names])
    # drawn 30 mm towards the camera, on its line of sight: the eyeball in front of a lid's margin hides no marker
    shown = pts[seen] + 30.0 * to_cam[seen] / dist[seen, None]
    p.add_points(shown, color=colour, point_size=9, render_points_as_spheres=True)
    p.add_point_labels(shown, [names[i] for i in np.flatnonzero(seen)], font_size=13, point_size=1,
                       text_color=text, shape_opacity=0.6, always_visible=True)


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
    from workbench.core.io.headfile import load_head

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
