"""Render docs/images/sim-{neutral,smile,surprise,jaw-open}.png: the reference head settled into each expression.

    python tools/render_simulation_pictures.py [--out docs/images] [--view front]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from workbench.core.reference.heads import load_reference
from workbench.core.simulation import Timeline, load_expression, simulate
from workbench.render.animation import render_frames

ROOT = Path(__file__).resolve().parents[1]

PICTURES = {"neutral": "neutral", "smile": "smile", "surprise": "surprise", "jaw-open": "jaw_open"}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "images")
    ap.add_argument("--views", default="front,three-quarter")
    ap.add_argument("--size", type=int, default=560)
    ap.add_argument("--only", default=None, help="comma-separated subset of " + ",".join(PICTURES))
    args = ap.parse_args(argv)
    import numpy as np
    from PIL import Image

    head = load_reference()
    args.out.mkdir(parents=True, exist_ok=True)
    names = args.only.split(",") if args.only else list(PICTURES)
    for label in names:
        pose = load_expression(PICTURES[label])
        anim = simulate(head, Timeline.expression(pose, 0.8), seconds=0.8, fps=10)
        images = [render_frames(head, anim, view=v, size=(args.size, args.size), frames=[-1])[0]
                  for v in args.views.split(",")]
        path = args.out / f"sim-{label}.png"
        Image.fromarray(np.hstack(images)).save(path)
        moved = np.linalg.norm(anim.skin[-1] - anim.skin[0], axis=1).max()
        print(f"wrote {path} (largest skin displacement {moved:.1f} mm)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
