"""`headshop render HEAD -o PICTURE.png [--landmarks] [--skull] [--muscles] [--view V] [--size WxH] [--plain]`.

Also --labels, --ortho, --opacity A, --antialias."""
from __future__ import annotations

from pathlib import Path

from workbench.core.errors import InputError
from workbench.core.io.atomic import check_outputs
from workbench.report.export_media import parse_size

VIEW_CHOICES = ("front", "profile", "left", "right", "three-quarter", "three-quarter-left", "top", "back")


def register(sub) -> None:
    p = sub.add_parser("render", help="draw a head offscreen into a PNG picture (no display needed)",
                       description="Render a head file (or the bundled reference: HEAD = reference) offscreen.")
    p.add_argument("head", metavar="HEAD", help="a .head file, a case file, or 'reference' ('reference:m')")
    p.add_argument("-o", "--output", required=True, metavar="PICTURE.png", help="the PNG to write")
    p.add_argument("--landmarks", action="store_true", help="draw the skin landmarks (and skull ones with --skull)")
    p.add_argument("--labels", action="store_true", help="write the landmark names beside them")
    p.add_argument("--skull", action="store_true", help="show skull and mandible through translucent skin")
    p.add_argument("--muscles", action="store_true", help="show the muscle fibres through translucent skin")
    p.add_argument("--view", default="front", choices=VIEW_CHOICES, help="standard view (default front; "
                   "profile = right profile, three-quarter = right three-quarter, top = vertex)")
    p.add_argument("--size", default="1024x1024", metavar="WxH", help="picture size in pixels (default 1024x1024)")
    p.add_argument("--plain", action="store_true", help="plain Phong shading instead of the skin shader")
    p.add_argument("--ortho", action="store_true", help="orthographic projection (for measuring in the picture)")
    p.add_argument("--scale-bar", action="store_true", help="draw a scale bar in mm (implies --ortho)")
    p.add_argument("--field-mm", type=float, metavar="MM", help="true scale: the picture's height shows MM mm "
                   "around the head's standard origin (implies --ortho), so pictures made one by one compare "
                   "by size; without it the head fills the picture")
    p.add_argument("--antialias", action="store_true", help="smooth edges by supersampling (about 4x slower)")
    p.add_argument("--opacity", type=float, default=None, help="skin opacity 0..1 (default 1, or 0.35 with "
                   "--skull/--muscles)")
    p.set_defaults(func=run)


def run(args) -> int:
    from workbench.core.reference.heads import load_head_or_reference

    out = Path(args.output)
    if out.suffix.lower() != ".png":
        raise InputError(f"-o {out}: the picture is written as PNG; give a file name ending in .png.")
    if args.opacity is not None and not 0.0 <= args.opacity <= 1.0:
        raise InputError(f"--opacity {args.opacity} is outside 0..1.")
    check_outputs([("-o", out, None)])   # folder exists and is writable
    size = parse_size(args.size)
    from workbench.render.scale import field_points

    frame = field_points(args.field_mm) if args.field_mm is not None else None
    head = load_head_or_reference(args.head)
    from workbench.render.pictures import render_head

    render_head(head, out, view=args.view, size=size, landmarks=args.landmarks, labels=args.labels,
                skull=args.skull, muscles=args.muscles, shading="plain" if args.plain else "skin",
                parallel=args.ortho or args.scale_bar or frame is not None, skin_opacity=args.opacity,
                antialias=args.antialias, frame_points=frame, scale_bar=args.scale_bar)
    print(f"wrote {out} ({size[0]}x{size[1]}, view {args.view})")
    return 0
