"""Draw a head's muscles (fibres as tubes, origins as dots, labels) over translucent skin and bone, offscreen.

    python tools/render_muscles.py [HEAD|reference] [-o docs/images]   -> muscles-front.png, muscles-profile.png
"""
from __future__ import annotations

import argparse
import colorsys
from pathlib import Path

import numpy as np

VIEWS = {  # camera direction (from the focal point towards the camera) and up, in the standard frame
    "front": (np.array([0.0, 0.0, 1.0]), (0.0, 1.0, 0.0)),
    "profile": (np.array([-1.0, 0.0, 0.15]), (0.0, 1.0, 0.0)),   # the subject's right side
}

LABEL_ROW = {"mentalis": -1}   # label at the chin end, clear of the depressor labii inferioris label


def _poly(mesh):
    import pyvista as pv

    return pv.PolyData(mesh.vertices, np.c_[np.full(len(mesh.faces), 3), mesh.faces].ravel())


def _colour(name: str, names: list[str]):
    base = sorted({n[:-2] if n[-2:] in ("_r", "_l") else n for n in names})
    key = name[:-2] if name[-2:] in ("_r", "_l") else name
    h = base.index(key) / len(base)
    return colorsys.hsv_to_rgb(h, 0.85, 0.9)


def _label(name: str) -> str:
    short = {"levator_labii_superioris_alaeque_nasi": "lev. lab. sup. al. nasi",
             "levator_labii_superioris": "lev. lab. sup.", "depressor_anguli_oris": "depr. ang. oris",
             "depressor_labii_inferioris": "depr. lab. inf.", "corrugator_supercilii": "corrugator",
             "orbicularis_oris_upper": "orb. oris sup.", "orbicularis_oris_lower": "orb. oris inf."}
    key = name[:-2] if name[-2:] in ("_r", "_l") else name
    return short.get(key, key.replace("_", " "))


def render_muscles(head, out_dir, size=(1100, 1300), views=("front", "profile")) -> list[Path]:
    """Write muscles-<view>.png for each view into ``out_dir``; returns the paths."""
    import pyvista as pv

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    names = [m.name for m in head.muscles]
    skin = head.skin
    fibres = np.concatenate([m.fibres.reshape(-1, 3) for m in head.muscles])
    lo, hi = fibres.min(0), fibres.max(0)
    centre = 0.5 * (lo + hi)
    # Far enough that the muscles' box (plus a margin) fits the vertical view angle.
    distance = 0.5 * 1.3 * float(np.max(hi - lo)) / np.tan(np.radians(11.0))
    paths = []
    for view in views:
        direction, up = VIEWS[view]
        p = pv.Plotter(off_screen=True, window_size=size)
        p.set_background("white")
        p.add_mesh(_poly(skin), color=(0.93, 0.80, 0.70), opacity=0.25, smooth_shading=True)
        for bone in ("skull", "mandible"):
            if head.part(bone).n_faces:
                p.add_mesh(_poly(head.part(bone)), color=(0.95, 0.94, 0.88), opacity=0.35)
        label_pts, label_txt = [], []
        for m in head.muscles:
            col = _colour(m.name, names)
            f = m.fibres
            lines = [f[:, c] for c in range(m.cols)]           # fibres (linear) / radial spokes (sphincter)
            if m.kind == "sphincter":                            # rings around a sphincter
                closed = m.extra.get("closed", True)
                lines = [np.vstack([f[r], f[r][:1]]) if closed else f[r] for r in range(m.rows)]
            for line in lines:
                p.add_mesh(pv.Spline(line, max(8, 4 * len(line))).tube(radius=0.7), color=col)
            p.add_mesh(pv.PolyData(m.origin).glyph(geom=pv.Sphere(radius=1.2), scale=False, orient=False), color=col)
            side = m.extra.get("side", "midline")
            visible = side in ("r", "midline") if view == "profile" else True
            if visible and (view == "profile" or side != "l"):
                row = LABEL_ROW.get(m.name[:-2], f.shape[0] // 2)
                label_pts.append(f[row, f.shape[1] // 2] if m.kind == "linear" else f[0, 0])
                label_txt.append(_label(m.name))
        if label_pts:
            p.add_point_labels(np.array(label_pts), label_txt, font_size=13, point_size=1, shape_opacity=0.55,
                               always_visible=True, text_color="black")
        focus = centre + (0.0, 0.0, 0.45 * float(hi[2] - lo[2])) if view == "profile" else centre
        p.camera.position = tuple(focus + distance * direction / np.linalg.norm(direction))
        p.camera.focal_point = tuple(focus)
        p.camera.up = up
        p.camera.view_angle = 22.0
        path = out_dir / f"muscles-{view}.png"
        p.screenshot(str(path))
        p.close()
        paths.append(path)
    return paths


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("head", nargs="?", default="reference")
    ap.add_argument("-o", "--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "images"))
    args = ap.parse_args(argv)
    from workbench.core.reference.heads import load_head_or_reference

    for path in render_muscles(load_head_or_reference(args.head), args.out):
        print(path)


if __name__ == "__main__":
    main()
