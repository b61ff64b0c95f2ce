"""`headshop age HEAD --sex f|m --age A --to B [...] -o OUT`: grow or rejuvenate a head with the norm tables."""
from __future__ import annotations

import json
import sys
from pathlib import Path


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
    p.add_argument("-o", "--output", required=True, help="the aged head file (.head)")
    p.add_argument("--export-skin", metavar="MESH", help="also write the aged skin (.obj, .ply, .stl, .glb)")
    p.add_argument("--export-landmarks", metavar="CSV", help="also write the aged landmarks: name,layer,x,y,z")
    p.add_argument("--metrics", metavar="OUT.json", help="write every measurement's way to the target")
    p.set_defaults(func=run)


def _suffixed(path: str, age: float) -> Path:
    p = Path(path)
    return p.with_name(f"{p.stem}-{age:g}y{p.suffix}")


def run(args) -> int:
    from workbench.core.aging import age_head, series_ages
    from workbench.core.anthropometry.norms import load_norms
    from workbench.core.errors import InputError
    from workbench.core.reference.heads import load_head_or_reference

    if args.samples < 0:
        raise InputError(f"--samples must be 0 or more; got {args.samples}.")
    head = load_head_or_reference(args.head)
    norms = load_norms(args.table, only=args.only_table)
    start = head.age if args.age is None else args.age
    ages = series_ages(start, args.to, args.series) if args.series else [args.to]
    for age in ages:
        result = age_head(head, age, sex=args.sex, from_age=args.age, norms=norms, puffiness=args.puffiness,
                          samples=args.samples, seed=args.seed, clamp_age=args.clamp_age)
        single = len(ages) == 1
        _write(result, args, (lambda p: p) if single else (lambda p, a=age: _suffixed(p, a)))
        _summary(result)
    return 0


def _write(result, args, name) -> None:
    from workbench.core.io.atomic import atomic_open
    from workbench.core.io.headfile import save_head

    save_head(result.head, name(args.output))
    if args.export_skin:
        from workbench.core.io.meshio import write_mesh

        write_mesh(result.head.skin, name(args.export_skin))
    if args.export_landmarks:
        with atomic_open(name(args.export_landmarks), "w", encoding="utf-8", newline="") as fh:
            fh.write("name,layer,x,y,z\n")
            for layer, pos in (("skin", result.head.skin_landmark_positions()),
                               ("skull", result.head.skull_landmark_positions())):
                for n, p in pos.items():
                    fh.write(f"{n},{layer},{p[0]:.4f},{p[1]:.4f},{p[2]:.4f}\n")
    if args.metrics:
        with atomic_open(name(args.metrics), "w", encoding="utf-8") as fh:
            json.dump(result.metrics(), fh, indent=1)


def _summary(result) -> None:
    hard = [t for t in result.targets if t.hard and t.achieved is not None]
    worst = max((abs(t.achieved - t.target) for t in hard), default=0.0)
    print(f"aged {result.age_from:g} -> {result.age_to:g} y (sex {result.sex}): {len(hard)} hard constraints, "
          f"worst miss {worst:.3f} mm; global scale {result.scale:.3f}; {len(result.skipped)} measurements skipped")
    for t in result.skipped:
        print(f"  skipped {t.id}: {t.skipped}")
    for line in result.contradictions:
        print(f"  contradictory: {line}")
    for line in result.warnings:
        print(f"warning: {line}", file=sys.stderr)
