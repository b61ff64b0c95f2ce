"""`headshop case new SCAN|HEAD -o CASE.hcase` and `headshop case show CASE`: a replayable case from the command
line. `fit`, `age`, `simulate` and `report` with `--case CASE` append their step to its audit log."""
from __future__ import annotations

from pathlib import Path

from workbench.core.errors import InputError

HEAD_SUFFIXES = (".head",)


def register(sub) -> None:
    p = sub.add_parser("case", help="make or show a case file (.hcase) that records every step for replay")
    verbs = p.add_subparsers(dest="verb", metavar="VERB")
    new = verbs.add_parser("new", help="a new case from a scan, a head file or the bundled reference")
    new.add_argument("source", help="a scan mesh, a .head file, or reference / reference:m")
    new.add_argument("-o", "--output", required=True, help="the case file to write (.hcase)")
    new.add_argument("--units", default="auto", help="the scan's unit (auto, mm, cm, dm, m, in, or mm per unit)")
    new.add_argument("--sex", choices=("f", "m"), help="the subject's sex (default: the head's, else f)")
    new.add_argument("--age", type=float, help="the subject's age in years at the scan")
    new.add_argument("--reference", help="the head fits start from (default reference:SEX)")
    new.add_argument("--case-number", default="", help="the case number printed on the report")
    new.add_argument("--examiner", default="", help="the examiner's name printed on the report")
    new.add_argument("--notes", default="", help="free-text notes for the report")
    new.add_argument("--force", action="store_true", help="replace an existing case file")
    new.set_defaults(func=run_new)
    show = verbs.add_parser("show", help="what a case holds and its audit log")
    show.add_argument("case", help="a case file (.hcase)")
    show.set_defaults(func=run_show)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def run_new(args) -> int:
    from workbench.document.casefile import load_case
    from workbench.document.commands import CommandStack, SetParameter
    from workbench.document.opening import case_from_scan, is_reference
    from workbench.document.saving import save_case

    out = Path(args.output)
    if out.suffix.lower() != ".hcase":
        raise InputError(f"-o {out}: a case file ends in .hcase (e.g. {out.with_suffix('.hcase').name}).")
    if out.exists() and not args.force:
        raise InputError(f"-o {out}: the case exists; choose another name or give --force to replace it.")
    src = args.source
    if is_reference(src) or Path(src).suffix.lower() in HEAD_SUFFIXES:
        case = load_case(src)
        what = f"head {src} (sex {case.sex}, age {case.age:g})"
    else:
        case = case_from_scan(src, units=args.units)
        what = f"scan {src} (unit {case.scan.unit_report.get('unit')}, confidence " \
               f"{case.scan.unit_report.get('confidence')})"
    stack = CommandStack(case)
    sex = args.sex or case.sex
    for key, value in (("sex", sex), ("age", args.age), ("reference", args.reference or f"reference:{sex}"),
                       ("info.case_number", args.case_number), ("info.examiner", args.examiner),
                       ("info.notes", args.notes)):
        current = getattr(case.info, key[5:]) if key.startswith("info.") else getattr(case, key)
        if value not in (None, "") and value != current:
            stack.push(SetParameter(key, value))
    path = save_case(case, out)
    print(f"wrote {path}: a new case from the {what}; add steps with --case {path}")
    return 0


def run_show(args) -> int:
    from workbench.document.casefile import open_case

    case = open_case(args.case)
    print(f"case {case.path}")
    print(f"  subject: sex {case.sex}, age {'unknown' if case.age is None else f'{case.age:g} y'}; "
          f"fits start from {case.reference}")
    for scan in case.scans:
        print(f"  scan: {scan.path} (SHA-256 {scan.sha256[:12]})")
    placed = [lm for lm in case.landmarks.values()]
    if placed:
        print(f"  landmarks on the scan: {len(placed)} ({', '.join(sorted(lm.name for lm in placed))})")
    for role, head in case.heads().items():
        print(f"  head {role}: {head.skin.n_vertices} skin vertices, age {head.age:g}, sex {head.sex}")
    print("  audit log:")
    for e in case.audit:
        out = ", ".join(f"{k} {v[:12]}" for k, v in e.outputs.items() if isinstance(v, str))
        what = (f"set {e.parameters.get('key')} = {e.parameters.get('value')!r}" if e.operation == "set parameter"
                else e.operation)
        print(f"    #{e.id} {e.time} {what}" + (f" -> {out}" if out else ""))
    return 0
