"""docs/images/aging-dentition.png: the teeth of both reference heads aged to 1, 3, 5, 8, 12 and 25 years, the
upper arch seen from below and the lower from above (the bone around them, no skin), every panel at one scale
with a scale bar, each labelled with what the dentition shows (core/model/dentition.py); and
docs/images/aging-dentition-open.png: both references at 3, 8 and 25 y with the jaw open (the library's jaw_open
expression, settled), the mouth from the front.

    python tools/render_aging_dentition.py [-o docs/images/aging-dentition.png] [--size 300]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from workbench.core.aging import age_head
from workbench.core.model.dentition import describe
from workbench.core.reference.heads import load_reference
from workbench.render.pictures import build_scene, offscreen_plotter, snapshot
from workbench.render.scale import draw_scale_bar, pixels_per_mm

ROOT = Path(__file__).resolve().parents[1]
AGES = (1, 3, 5, 8, 12, 25)
# (the jaw's teeth, the parts hidden, looking from: below the upper arch / above the lower one, face at the top)
JAWS = (("upper_teeth", ("skin", "eyes", "mandible", "lower_teeth", "tongue"), ((0.0, -1.0, 0.15), (0.0, 0.0, 1.0))),
        ("lower_teeth", ("skin", "eyes", "skull", "upper_teeth", "tongue"), ((0.0, 1.0, 0.15), (0.0, 0.0, 1.0))))


def panel(head, teeth: str, hidden: tuple, view, span: np.ndarray, size: int, bar: bool) -> np.ndarray:
    """One arch, framed on ``span`` (points about the origin: one scale for the sheet) moved to its own teeth."""
    plotter = offscreen_plotter((size, size))
    try:
        scene = build_scene(plotter, head, skull=True, skin_opacity=0.0)
        for part in hidden:
            scene.set_visible(part, False)
        scene.set_view(view, parallel=True, frame_points=span + head.part(teeth).vertices.mean(0))
        img = snapshot(plotter)
        return draw_scale_bar(img, pixels_per_mm(plotter)) if bar else img
    finally:
        plotter.close()


def caption(age: float) -> str:
    teeth = describe(age)
    parts = [f"{len(teeth[k])} {k}" for k in ("primary", "permanent", "erupting") if teeth[k]]
    return f"{age:g} y: " + ", ".join(parts)


def arch_rows(s: int, head_px: int = 20) -> list:
    """Per sex and jaw, the captioned panels of every age (one scale per jaw: the adult's two arches)."""
    rows = []
    for sex in ("f", "m"):
        ref = load_reference(sex)
        heads = [ref if a == 25 else age_head(ref, a).head for a in AGES]
        for teeth, hidden, view in JAWS:
            adult = ref.part(teeth).vertices
            span = np.vstack([adult, ref.part("lower_teeth" if teeth == "upper_teeth" else "upper_teeth").vertices])
            span = span - adult.mean(0)                       # room for the largest arch
            jaw = "upper" if teeth == "upper_teeth" else "lower"
            row = []
            for age, head in zip(AGES, heads):
                pic = Image.fromarray(np.vstack([np.full((head_px, s, 3), 255, np.uint8),
                                                 panel(head, teeth, hidden, view, span, s, bar=not row)]))
                ImageDraw.Draw(pic).text((6, 4), f"{'female' if sex == 'f' else 'male'} {jaw}, {caption(age)}",
                                         fill=(0, 0, 0))
                row.append(np.asarray(pic))
            rows.append(row)
    return rows


def open_mouths(size: int = 560) -> np.ndarray:
    """Per sex a row: the mouth from the front with the jaw open at 3, 8 and 25 y."""
    from workbench.core.simulation import Timeline, load_expression, simulate
    from workbench.render.animation import render_frames

    rows = []
    for sex in ("f", "m"):
        ref = load_reference(sex)
        row = []
        for age in (3, 8, 25):
            head = ref if age == 25 else age_head(ref, age).head
            anim = simulate(head, Timeline.expression(load_expression("jaw_open"), 0.8), seconds=0.8, fps=10)
            img = render_frames(head, anim, view="front", size=(size, size), frames=[-1])[0]
            pic = Image.fromarray(img[int(0.45 * size):int(0.9 * size), int(0.2 * size):int(0.8 * size)])
            ImageDraw.Draw(pic).text((6, 4), f"{'female' if sex == 'f' else 'male'} {caption(age)}", fill=(0, 0, 0))
            row.append(np.asarray(pic))
        rows.append(np.hstack(row))
    return np.vstack(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", type=Path, default=ROOT / "docs" / "images" / "aging-dentition.png")
    ap.add_argument("--size", type=int, default=300, help="pixels per panel")
    args = ap.parse_args(argv)
    sheet = Image.fromarray(np.vstack([np.hstack(row) for row in arch_rows(args.size)]))
    args.output.parent.mkdir(parents=True, exist_ok=True)
    sheet.save(args.output)
    print(f"wrote {args.output} ({sheet.width}x{sheet.height})")
    mouths = args.output.with_name("aging-dentition-open.png")
    Image.fromarray(open_mouths()).save(mouths)
    print(f"wrote {mouths}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
