"""The pictures of docs/rendering.md: ``python -m workbench.render.docs_pictures [OUT_DIR]`` (default docs/images)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from workbench.core.geometry.mesh import closest_points
from workbench.render.pictures import (
    _write_png,
    build_scene,
    caption_row,
    offscreen_plotter,
    render_head,
    render_sheet,
    snapshot,
)
from workbench.render.views import frame_camera

SIZE = (900, 900)


def _side_by_side(images, path, captions):
    _write_png(caption_row(images, captions), path)


def make_pictures(head, out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    made = []
    for view, name in (("front", "front"), ("right", "profile"), ("three-quarter", "three-quarter")):
        made.append(out / f"render-{name}.png")
        render_head(head, made[-1], view=view, size=SIZE, antialias=True)
    made.append(out / "render-landmarks.png")
    render_head(head, made[-1], view="three-quarter", size=(1100, 1100), landmarks=True, labels=True,
                antialias=True)
    made.append(out / "render-skull.png")
    render_head(head, made[-1], view="three-quarter", size=SIZE, skull=True, antialias=True)
    made.append(out / "render-muscles.png")
    render_head(head, made[-1], view="front", size=SIZE, muscles=True, antialias=True)
    made.append(out / "render-views.png")
    render_sheet(head, made[-1], views=("front", "right", "left", "three-quarter", "top"), size=(400, 400),
                 antialias=True)

    plotter = offscreen_plotter((700, 700), antialias=True)
    try:
        scene = build_scene(plotter, head, shading="plain")
        scene.set_view("three-quarter")
        plain = snapshot(plotter)
        scene.set_shading("skin")
        skin = snapshot(plotter)
        made.append(out / "render-shader-vs-plain.png")
        _side_by_side([plain, skin], made[-1], ["plain (VTK Phong)", "skin shader (paper 4.4)"])
        scene.set_view("front")
        relaxed = snapshot(plotter)
        scene.set_wrinkles((1.0, 1.0, 1.0))
        wrinkled = snapshot(plotter)
        made.append(out / "render-wrinkles.png")
        _side_by_side([relaxed, wrinkled], made[-1],
                      ["relaxed", "frontalis, orbicularis oculi, zygomaticus contracted"])
        scene.set_wrinkles((0.0, 0.0, 0.0))
        lm = head.skin_landmark_positions()
        cheek = closest_points(head.skin, 0.5 * (lm["zy_r"] + lm["al_r"])[None])[2][0]   # onto the skin
        near = head.skin.vertices[np.linalg.norm(head.skin.vertices - cheek, axis=1) < 15.0]
        frame_camera(plotter, near, view="three-quarter", margin=1.0)
        close = snapshot(plotter)
        scene.set_shading("plain")
        close_plain = snapshot(plotter)
        made.append(out / "render-closeup.png")
        _side_by_side([close_plain, close], made[-1], ["cheek, plain", "cheek, skin micro-structure"])
    finally:
        plotter.close()
    return made


def main(argv=None) -> int:
    from workbench.core.reference.heads import load_reference

    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else Path(__file__).resolve().parents[2] / "docs" / "images"
    for path in make_pictures(load_reference("f"), out):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
