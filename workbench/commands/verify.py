"""`headshop verify CASE|REPORT.pdf [--key PUBLIC.pem] [--case CASE] [--json OUT]`: is this the file Head Shop wrote?

For a case or head file: its digest (over the manifest, every array and the audit log) recomputed and compared
with the recorded one, the examiner's signature checked when there is one, and every stored head checked against
the audit log. For a report: its detached signature (REPORT.pdf.sig) and, with --case, that it was made from that
case file. Exit status 0 when verified, 3 when not, 1 on an error. `headshop replay` recomputes the results.
"""
from __future__ import annotations

import json


def register(sub) -> None:
    p = sub.add_parser("verify", help="check a case file's digest and signature, or a report's signature")
    p.add_argument("path", help="a case file (.hcase), a head file, or a report (.pdf)")
    p.add_argument("--key", metavar="PUBLIC.pem", help="require a valid signature by this examiner's public key")
    p.add_argument("--case", metavar="CASE", help="with a report: check that it was made from this case file")
    p.add_argument("--json", metavar="OUT", help="also write the checks as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    from workbench.core.io.atomic import atomic_open
    from workbench.document.integrity import verify

    result = verify(args.path, key_path=args.key, case_path=args.case)
    print(result.summary())
    if args.json:
        with atomic_open(args.json, "w", encoding="utf-8") as fh:
            json.dump(result.to_json(), fh, indent=1)
    return 0 if result.ok else 3
