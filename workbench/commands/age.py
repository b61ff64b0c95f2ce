"""`headshop age HEAD --sex f|m --age A --to B [...] -o OUT`: grow or rejuvenate a head with the norm tables."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from workbench.commands.case_log import (
    add_case_option,
    adopt_head,
    open_for_update,
    record,
    same_file,
    save,
    set_parameters,
)


def register(sub) -> None:
    p = sub.add_parser("age", help="age (or rejuvenate) a head from anthropometric growth norms")
    p.add_argument("head", help="a head file, or 'reference' (reference:m for the male reference)")
    p.add_argument("--sex", help="f or m (default: the head's own)")
    p.add_argument("--age", type=float, help="the head's current age in years (default: its own)")
    p.add_argument("--to", type=float, required=True, help="target age in years")
    p.add_argument("--series", type=float, metavar="STEP",
                   help="also write every age from --age to --to in STEP years (OUT gets the age in its name)")
    p.add_argument("--table", action="append", metavar="T",
                   help="a norm table (bundled name or CSV path) laid over the defaults; may be repeated")
    p.add_argument("--only-table", action="store_true", help="use only the --table tables, not the defaults")
    p.add_argument("--puffiness", type=float, default=0.05,
                   help="extra arc length for young children, 0-0.10 (default 0.05, full at <= 2 y, none >= 8 y)")
    p.add_argument("--samples", type=int, default=0,
                   help="plausible-target samples for the per-vertex spread (skin field age_spread_mm)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the samples")
    p.add_argument("--clamp-age", action="store_true", help="clamp ages outside the tables' range (with a warning)")
    p.add_argument("--no-shape-prior", action="store_true",
                   help="between the landmarks keep the head's own shape instead of the target age's (MakeHuman's "
                        "age shapes, docs/aging.md); the tabulated distances are met either way")
    p.add_argument("-o", "--output", required=True, help="the aged head file (.head)")
    p.add_argument("--export-skin", metavar="MESH", help="also write the aged skin (.obj, .ply, .stl, .glb)")
    p.add_argument("--export-landmarks", metavar="CSV", help="also write the aged landmarks: name,layer,x,y,z")
    p.add_argument("--metrics", metavar="OUT.json", help="write every measurement's way to the target")
    p.add_argument("--known-distance", metavar="NAME1-NAME2=MM",
                   help="size the head first so these two landmarks are MM apart (e.g. en_r-en_l=31.5); without it "
                        "a head of unknown scale is sized from the norms of its sex and --age (scale estimated)")
    p.add_argument("--frame", choices=("scan", "standard"), default="scan",
                   help="frame of --export-skin/--export-landmarks: the scan's own frame and units when the head "
                        "was fitted to one (default, like fit's exports), or the standard frame in mm")
    add_case_option(p)
    p.set_defaults(func=run)


def _suffixed(path: str, age: float) -> Path:
    p = Path(path)
    return p.with_name(f"{p.stem}-{age:g}y{p.suffix}")


def run(args) -> int:
    from workbench.core.aging import age_head, series_ages
    from workbench.core.anthropometry.norms import load_norms
    from workbench.core.errors import InputError
    from workbench.core.io.atomic import output_set
    from workbench.core.reference.heads import load_head_or_reference

    if args.samples < 0:
        raise InputError(f"--samples must be 0 or more; got {args.samples}.")
    case = _case_for(args)
    head = _case_head(case) if case is not None and same_file(args.head, args.case) else \
        load_head_or_reference(args.head)
    norms = load_norms(args.table, only=args.only_table)
    start = head.age if args.age is None else args.age
    head = _sized(head, norms, args, start)
    ages = series_ages(start, args.to, args.series) if args.series else [args.to]
    with output_set():        # every age's head and exports, and the case, appear together or none of them
        for age in ages:
            result = age_head(head, age, sex=args.sex, from_age=args.age, norms=norms, puffiness=args.puffiness,
                              samples=args.samples, seed=args.seed, clamp_age=args.clamp_age,
                              shape_prior=not args.no_shape_prior)
            single = len(ages) == 1
            _write(result, args, (lambda p: p) if single else (lambda p, a=age: _suffixed(p, a)))
            _summary(result)
            if case is not None:
                _record(case, head, result, args)
        saved = save(case) if case is not None else None
    if saved is not None:
        print(f"recorded in {saved}")
    return 0


def _sized(head, norms, args, age):
    """A head of unknown scale sized from --known-distance, or else from the norms of its sex and age.

    With --case the head keeps the size its fit gave it (fit sizes it, from the norms or fit --known-distance):
    `headshop replay` repeats the aging on the case's head and would not repeat a sizing done here."""
    from workbench.core.anthropometry.scale import parse_known_distance, size_head

    if getattr(args, "case", None):       # _case_for refused --known-distance with --case
        return head
    known = parse_known_distance(args.known_distance) if getattr(args, "known_distance", None) else None
    head, note = size_head(head, norms, args.sex or head.sex, age, known)
    if note:
        print(f"age: {note}", file=sys.stderr)
    return head


def _case_for(args):
    """The case to record in (``--case``), refusing the options a replay of the case could not repeat."""
    from workbench.core.errors import InputError

    if not args.case:
        return None
    if args.only_table or len(args.table or []) > 1:
        raise InputError("--case records one --table laid over the defaults (no --only-table), so that "
                         "`headshop replay` can repeat the step.")
    if getattr(args, "known_distance", None):
        raise InputError("--known-distance with --case: give it to the fit (headshop fit SCAN --known-distance "
                         "... --case CASE), so that the case records the size and `headshop replay` repeats it.")
    return open_for_update(args.case)


def _case_head(case):
    from workbench.core.errors import InputError

    head = case.fitted if case.fitted is not None else case.head
    if head is None:
        raise InputError(f"the case {case.path} has no head to age yet; fit its scan first (headshop fit "
                         f"--case {case.path}).")
    return head


def _record(case, head, result, args) -> None:
    """The aging as the case's own step: the head it started from, the settings, the aged head and metrics."""
    from workbench.document.audit import head_sha256
    from workbench.document.commands import Outcome
    from workbench.document.operations import norm_tables_sha256

    if not same_file(args.head, args.case):
        adopt_head(case, head, str(args.head))
    table = (args.table or [""])[0]
    set_parameters(case, {"sex": result.sex, "age": result.age_from, "norm_table": table,
                          "aging.puffiness": args.puffiness, "aging.samples": args.samples,
                          "aging.seed": args.seed})
    params = {"sex": result.sex, "from_age": float(result.age_from), "to_age": float(result.age_to),
              "table": table, "puffiness": float(args.puffiness), "samples": int(args.samples),
              "seed": int(args.seed), "shape_prior": not args.no_shape_prior}
    inputs = {"head": head_sha256(head), "norm_tables": norm_tables_sha256(table)}
    record(case, Outcome("age", result.head, params, inputs, result.metrics()), make_current=False)


def _write(result, args, name) -> None:
    from workbench.core.io.atomic import atomic_open
    from workbench.core.io.headfile import save_head
    from workbench.core.model.frames import apply_similarity, export_frame

    save_head(result.head, name(args.output))
    matrix, unit, mm_per_unit = export_frame(result.head, args.frame)   # the same rule as fit's exports
    if args.export_skin:
        from workbench.core.io.meshio import write_mesh

        skin = result.head.skin.with_vertices(apply_similarity(matrix, result.head.skin.vertices))
        skin.unit, skin.mm_per_unit = unit, mm_per_unit
        write_mesh(skin, name(args.export_skin))
    if args.export_landmarks:
        with atomic_open(name(args.export_landmarks), "w", encoding="utf-8", newline="") as fh:
            fh.write("name,layer,x,y,z\n")
            for layer, pos in (("skin", result.head.skin_landmark_positions()),
                               ("skull", result.head.skull_landmark_positions())):
                for n, p in pos.items():
                    p = apply_similarity(matrix, p)
                    fh.write(f"{n},{layer},{p[0]:.4f},{p[1]:.4f},{p[2]:.4f}\n")
    if args.metrics:
        with atomic_open(name(args.metrics), "w", encoding="utf-8") as fh:
            json.dump(result.metrics(), fh, indent=1)


def _summary(result) -> None:
    from workbench.core.model.dentition import summary as dentition_summary

    hard = [t for t in result.targets if t.hard and t.achieved is not None]
    worst = max((abs(t.achieved - t.target) for t in hard), default=0.0)
    print(f"aged {result.age_from:g} -> {result.age_to:g} y (sex {result.sex}): {len(hard)} hard constraints, "
          f"worst miss {worst:.3f} mm; global scale {result.scale:.3f}; {len(result.skipped)} measurements skipped")
    for t in result.skipped:
        print(f"  skipped {t.id}: {t.skipped}")
    if result.dentition:
        print(f"  {dentition_summary(result.age_to, result.dentition)}")
    spread = result.spread_summary()
    if spread:
        print(f"  spread of the aged skin over the samples: median {spread['median']:.2f} mm, 95th percentile "
              f"{spread['p95']:.2f} mm, largest {spread['max']:.2f} mm (skin field age_spread_mm)")
    for line in result.contradictions:
        print(f"  contradictory: {line}")
    for line in result.warnings:
        print(f"warning: {line}", file=sys.stderr)
