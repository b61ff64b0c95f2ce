"""`headshop export CASE [...]`: meshes, age series, landmarks, measurements, pictures and videos of a case.

CASE is a case file, a head file written by a headshop command, or ``reference``. Several exports may be
asked for at once; each file is written atomically.
"""
from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("export", help="export meshes (OBJ/PLY/STL/GLB), landmarks, measurements, pictures, videos")
    p.add_argument("case", help="a case file (.hcase), a head file (.head), or 'reference'")
    p.add_argument("dir", nargs="?", metavar="DIR",
                   help="a folder for the usual set at once (head.obj, head.glb, landmarks.csv and .mrk.json, "
                        "measurements.csv, head.png; scan-landmarks.csv when the case has them); the options "
                        "below add to it or rename its files")
    p.add_argument("--head", default="current",
                   help="which head: current (default), fitted, or a target age of the case (e.g. 12)")
    p.add_argument("--frame", choices=("standard", "scan"), default="scan",
                   help="scan: the scan's own frame (default, like fit's and age's exports; a head with no scan "
                        "stays standard); standard: the anthropometric frame in mm")
    p.add_argument("--meshes", metavar="OUT", help="OUT.obj (+ .mtl), OUT.ply / OUT.stl (one per part), OUT.glb")
    p.add_argument("--parts", default="all", help="parts to export: skin,skull,mandible,eyes,teeth,tongue or all")
    p.add_argument("--age-series", metavar="OUT.glb", help="GLB with one morph target per aged head of the case")
    p.add_argument("--landmarks", metavar="OUT",
                   help="the head's skin and skull landmarks: .csv, .mrk.json, .fcsv or .pp")
    p.add_argument("--scan-landmarks", metavar="OUT", help="the landmarks placed on the scan, same formats")
    p.add_argument("--measurements", metavar="OUT.csv", help="the measurement table as CSV")
    p.add_argument("--png", metavar="OUT.png", help="a picture of the head")
    p.add_argument("--size", default="1600x1600", help="picture size WIDTHxHEIGHT (default 1600x1600)")
    p.add_argument("--view", default="front", help="view: front, right, left, three-quarter, top, back")
    p.add_argument("--show-landmarks", action="store_true", help="draw the landmarks on the picture")
    p.add_argument("--turntable", metavar="OUT", help="a turntable video of the head (.mp4 or .gif)")
    p.add_argument("--age-video", metavar="OUT", help="a video through the case's ages (.mp4 or .gif)")
    p.add_argument("--animation", metavar="OUT.glb",
                   help="simulate the case's expression (or --expression) and write it as a GLB, one morph "
                        "target per frame")
    p.add_argument("--expression", help="expression for --animation (e.g. smile; default: the case's setting)")
    p.add_argument("--seconds", type=float, help="simulated time for --animation (default: the case's, 1 s)")
    p.set_defaults(func=run, landmarks_csv=None)      # set by DIR: the landmarks also as CSV


def _fill_from_dir(args) -> None:
    """``export CASE DIR``: the usual set in DIR, for every output not named explicitly (DIR is made if missing)."""
    from pathlib import Path

    from workbench.core.errors import InputError

    folder = Path(args.dir)
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{folder} is a file; DIR must be a folder (it is made if missing).")
    folder.mkdir(parents=True, exist_ok=True)
    args.meshes = args.meshes or str(folder / "head.obj")
    args.landmarks = args.landmarks or str(folder / "landmarks.mrk.json")
    args.measurements = args.measurements or str(folder / "measurements.csv")
    args.png = args.png or str(folder / "head.png")
    args.landmarks_csv = str(folder / "landmarks.csv")


def choose_head(case, which: str):
    from workbench.core.errors import InputError

    if which == "current":
        head = case.head
    elif which == "fitted":
        head = case.fitted
    else:
        try:
            age = float(which)
        except ValueError:
            raise InputError(f"--head {which!r}: use current, fitted or one of the case's target ages.") from None
        head = case.aged.get(age)
        if head is None:
            ages = ", ".join(f"{a:g}" for a in sorted(case.aged)) or "none"
            raise InputError(f"the case has no head aged to {age:g} (aged heads: {ages}).")
    if head is None:
        raise InputError(f"the case has no {which} head.")
    return head


def age_heads(case) -> list:
    """[(age, head)]: the current head at the case's age, then each aged head by age."""
    base = case.fitted if case.fitted is not None else case.head
    start = case.age if case.age is not None else (base.age if base is not None else 0.0)
    return ([(start, base)] if base is not None else []) + sorted(case.aged.items())


def _animation(case, head, args):
    from pathlib import Path

    from workbench.core.errors import InputError
    from workbench.core.simulation.export import write_animation
    from workbench.document.operations import simulate_animation, simulation_parameters

    params = simulation_parameters(case)
    if args.expression:
        params["expression"] = args.expression
    if args.seconds:
        params["seconds"] = args.seconds
    if not (params["expression"] or params["contractions"] or params["jaw"]):
        raise InputError("--animation needs an expression (--expression smile) or the case's muscle settings.")
    write_animation(head, simulate_animation(head, params), args.animation)
    return Path(args.animation)


def run(args) -> int:
    from pathlib import Path

    from workbench.core.errors import InputError
    from workbench.core.io.atomic import check_outputs, output_set
    from workbench.document.casefile import load_case
    from workbench.report import export_media, export_meshes, export_tables

    if args.dir:
        _fill_from_dir(args)
    check_outputs([("--meshes", args.meshes, (".obj", ".ply", ".stl", ".glb")),
                   ("--age-series", args.age_series, (".glb",)), ("--landmarks", args.landmarks, None),
                   ("--scan-landmarks", args.scan_landmarks, None), ("--measurements", args.measurements, (".csv",)),
                   ("--png", args.png, (".png",)), ("--turntable", args.turntable, (".mp4", ".gif")),
                   ("--age-video", args.age_video, (".mp4", ".gif")), ("--animation", args.animation, (".glb",))])
    case = load_case(args.case)
    head = choose_head(case, args.head)
    from workbench.core.model.frames import in_scan_frame, in_standard_frame

    scan_frame = args.frame == "scan" and not in_standard_frame(head)
    if scan_frame:
        head = in_scan_frame(head)
    written = []
    with output_set():                    # the export's files appear together, or none of them
        if args.meshes:
            written += export_meshes.write_meshes(head, args.meshes, export_meshes.parse_parts(args.parts))
        if args.age_series:
            written += export_meshes.write_age_series_glb(age_heads(case), args.age_series,
                                                          export_meshes.parse_parts(args.parts))
        if args.landmarks:
            landmarks = export_tables.head_landmark_file(head, standard_frame=not scan_frame)
            written.append(export_tables.write_landmark_file(landmarks, args.landmarks))
        if args.landmarks_csv:
            landmarks = export_tables.head_landmark_file(head, standard_frame=not scan_frame)
            written.append(export_tables.write_landmark_file(landmarks, args.landmarks_csv))
            if case.landmarks and not args.scan_landmarks:
                args.scan_landmarks = str(Path(args.dir) / "scan-landmarks.csv")
        if args.scan_landmarks:
            written.append(export_tables.write_landmark_file(export_tables.scan_landmark_file(case),
                                                             args.scan_landmarks))
        if args.measurements:
            written.append(export_tables.write_measurements_csv(case, args.measurements))
        if args.png:
            written.append(export_media.write_png(head, args.png, export_media.parse_size(args.size), args.view,
                                                  args.show_landmarks))
        if args.turntable:
            written.append(export_media.write_turntable(head, args.turntable))
        if args.age_video:
            written.append(export_media.write_age_video(age_heads(case), args.age_video))
        if args.animation:
            written.append(_animation(case, head, args))
    if not written:
        raise InputError("nothing to export: give --meshes, --age-series, --landmarks, --scan-landmarks, "
                         "--measurements, --png, --turntable, --age-video or --animation.")
    for path in written:
        print(f"wrote {path}")
    return 0
