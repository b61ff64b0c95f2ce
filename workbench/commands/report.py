"""`headshop report CASE -o REPORT.pdf [--template T]`: the case report as a PDF (CASE: case or head file)."""
from __future__ import annotations

import sys
import time


def register(sub) -> None:
    p = sub.add_parser("report", help="write the PDF report of a case (or of any head file headshop wrote)")
    p.add_argument("case", help="a case file (.hcase), a head file (.head) written by a headshop command, or reference")
    p.add_argument("-o", "--output", required=True, help="the report PDF")
    p.add_argument("--template", metavar="T", help="report template: standard (default), brief, a plugin's "
                                                   "template name, or a template JSON file")
    p.add_argument("--no-pictures", action="store_true", help="leave out the rendered pictures (faster)")
    p.add_argument("--landmarks", dest="landmarks", action="store_true", default=None,
                   help="draw the landmarks on the pictures (default: as the template says; standard: yes)")
    p.add_argument("--no-landmarks", dest="landmarks", action="store_false", help="pictures without landmarks")
    p.add_argument("--quiet", action="store_true", help="no progress on the terminal")
    p.set_defaults(func=run)


def run(args) -> int:
    from workbench.document.casefile import load_case
    from workbench.report.pdf import build_report

    t0 = time.perf_counter()
    case = load_case(args.case)

    def progress(fraction, message):
        if not args.quiet:
            print(f"\r[{fraction * 100:3.0f}%] {message:<60}", end="", file=sys.stderr, flush=True)

    path = build_report(case, args.output, template=args.template, progress=progress,
                        pictures=not args.no_pictures, landmarks=args.landmarks)
    if not args.quiet:
        print(file=sys.stderr)
    print(f"wrote {path} in {time.perf_counter() - t0:.1f} s")
    return 0
