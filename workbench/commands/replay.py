"""`headshop replay CASE [--json OUT]`: re-run the case's logged operations and say whether they reproduce.

Exit status 0 when every replayable operation gives an identical result (or one within 1e-6 mm, floating-point
rounding), 3 when one differs or cannot be re-run.
"""
from __future__ import annotations

import json


def register(sub) -> None:
    p = sub.add_parser("replay", help="re-run a case's audit log and compare the results (SHA-256, mm)")
    p.add_argument("case", help="a case file (.hcase)")
    p.add_argument("--json", metavar="OUT", help="also write the replay report as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    from workbench.core.io.atomic import atomic_open
    from workbench.document.casefile import load_case
    from workbench.document.replay import replay

    case = load_case(args.case)               # a file edited after it was written is refused here (its digest)
    report = replay(case)
    digest = case.integrity.get("digest")
    if digest:
        print(f"case digest {digest} (matches the file's content)")
    print(report.summary())
    if args.json:
        with atomic_open(args.json, "w", encoding="utf-8") as fh:
            json.dump({**report.to_json(), "case_digest": digest or ""}, fh, indent=1)
    return 0 if report.all_reproduced or not report.operations else 3
