"""One close-up picture per skin landmark of a head (docs/images/landmarks/<code>.png, for docs/landmarks.md).

    python tools/render_landmark_pictures.py [HEAD] [-o docs/images/landmarks] [--size 360] [--compare OLD.head]

Each picture shows the skin (and eyes) around the landmark from the side that shows it best, the landmark as a
red dot with its name, and its neighbours as small grey dots. Bilateral landmarks are shown on the subject's
right side. Offscreen pyvista, deterministic camera placement: rerun after a change of the rules or the head.
With ``--compare OLD.head``, also ``changed.png``: the landmarks whose rules changed in issue 14 (sn, ls, sto,
li, cph, en, ex, pu), OLD above, HEAD below.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from render_reference_pictures import polydata

ROOT = Path(__file__).resolve().parents[1]

# code -> (camera direction from the landmark in the standard frame, field of view in mm)
FRONT, PROFILE, OBLIQUE, BELOW = (0.0, 0.0, 1.0), (-1.0, 0.0, 0.0), (-0.7, 0.0, 0.7), (-0.35, -0.6, 0.7)
VIEWS = {
    "v": (PROFILE, 120), "g": (PROFILE, 60), "n": (PROFILE, 50), "se": (PROFILE, 50), "prn": (PROFILE, 50),
    "c'": (PROFILE, 35), "sn": (PROFILE, 35), "ls": (PROFILE, 35), "sto": (OBLIQUE, 35), "li": (PROFILE, 35),
    "sl": (PROFILE, 40), "pg": (PROFILE, 50), "gn": (BELOW, 60), "op": ((1.0, 0.0, -1.0), 120),
    "eu": (FRONT, 160), "ft": (FRONT, 90), "sci": (FRONT, 50), "os": (OBLIQUE, 50), "en": (FRONT, 30),
    "ex": (FRONT, 30), "ps": (FRONT, 30), "pi": (FRONT, 30), "or": (OBLIQUE, 50), "pu": (FRONT, 30),
    "zy": (FRONT, 160), "go": (PROFILE, 90), "al": (FRONT, 40), "ac": (OBLIQUE, 40), "sbal": (BELOW, 40),
    "cph": (FRONT, 30), "ch": (FRONT, 50), "t": (PROFILE, 50), "sa": (PROFILE, 70), "sba": (PROFILE, 70),
    "pra": (PROFILE, 70), "pa": (PROFILE, 70), "mf": (FRONT, 40),
}


def picture(head, name: str, path: Path, size: int) -> None:
    import pyvista as pv

    pos = head.skin_landmark_positions()
    code = name.rsplit("_", 1)[0] if name.endswith(("_r", "_l")) else name
    direction, fov = VIEWS[code]
    d = np.asarray(direction, float)
    d /= np.linalg.norm(d)
    focus = pos[name]
    p = pv.Plotter(off_screen=True, window_size=(size, size))
    p.set_background("white")
    p.add_mesh(polydata(head.skin), color=(0.93, 0.80, 0.70), smooth_shading=True)
    from workbench.render.eye_shader import apply_eye_shader

    apply_eye_shader(p.add_mesh(polydata(head.eyes), color="white", smooth_shading=True), head)   # real eyes
    others = np.array([q for n, q in pos.items() if n != name and np.linalg.norm(q - focus) < fov])
    if len(others):
        p.add_points(others + 0.3 * d, color="grey", point_size=6, render_points_as_spheres=True)
    # 100 mm towards the camera, on its line of sight: drawn where the landmark is, never hidden by a lid, an
    # eyeball or (in profile) the other half of the lips
    p.add_points((focus + 100.0 * d)[None], color="red", point_size=14, render_points_as_spheres=True)
    up = np.array([0.0, 1.0, 0.0]) if abs(d[1]) < 0.9 else np.array([0.0, 0.0, 1.0])
    # the label a little above the dot, so its box never covers it
    p.add_point_labels((focus + 100.0 * d + 0.045 * fov * up)[None], [name], font_size=16, point_size=1,
                       text_color="black", shape_opacity=0.6, always_visible=True)
    distance = 400.0
    p.camera.focal_point = focus
    p.camera.position = focus + d * distance
    p.camera.up = tuple(up)
    p.camera.view_angle = float(np.degrees(2 * np.arctan(0.5 * fov / distance)))
    p.screenshot(str(path))
    p.close()


CHANGED = ("sn", "ls", "sto", "li", "cph_r", "en_r", "ex_r", "pu_r")   # the landmark review (builds 1.0 -> 1.1)


def comparison(old, new, path: Path, size: int, names=CHANGED) -> None:
    """The changed landmarks ``names``, the old head's row above the new head's."""
    import tempfile

    from PIL import Image

    sheet = Image.new("RGB", (size * len(names), 2 * size), "white")
    with tempfile.TemporaryDirectory() as tmp:
        for row, head in enumerate((old, new)):
            for col, name in enumerate(names):
                f = Path(tmp) / f"{row}-{col}.png"
                picture(head, name, f, size)
                sheet.paste(Image.open(f), (col * size, row * size))
    sheet.save(path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("head", nargs="?", default=str(ROOT / "resources/reference/reference_f.head"))
    ap.add_argument("-o", "--out", type=Path, default=ROOT / "docs/images/landmarks")
    ap.add_argument("--size", type=int, default=360)
    ap.add_argument("--compare", help="an older head: also write a comparison sheet (old above, this head below)")
    ap.add_argument("--names", help="comma list of the landmarks compared (default: the review's, "
                                    f"{','.join(CHANGED)})")
    ap.add_argument("--sheet", default="changed.png", help="file name of the comparison sheet in --out")
    args = ap.parse_args(argv)
    from workbench.core.io.headfile import load_head
    from workbench.core.reference.landmark_rules import BILATERAL, MIDLINE

    head = load_head(args.head)
    args.out.mkdir(parents=True, exist_ok=True)
    for name in list(MIDLINE) + [f"{c}_r" for c in BILATERAL]:
        code = name.rsplit("_", 1)[0] if name.endswith("_r") else name
        picture(head, name, args.out / f"{code.replace(chr(39), 'p')}.png", args.size)
    if args.compare:
        names = tuple(args.names.split(",")) if args.names else CHANGED
        comparison(load_head(args.compare), head, args.out / args.sheet, args.size // 2 + 60, names)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
