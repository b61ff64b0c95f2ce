"""`headshop gui [CASE|HEAD|SCAN] [--screenshot OUT.png --exit]`: the Qt workbench."""
from __future__ import annotations

import sys


def register(sub) -> None:
    p = sub.add_parser("gui", help="open the workbench window (on the reference head when no file is given)")
    p.add_argument("path", nargs="?", help="a case file (.hcase), a head file (.head; `reference` or `reference:m` "
                   "for the bundled heads) or a scan mesh to open")
    p.add_argument("--screenshot", metavar="OUT.png", help="save a picture of the whole window once it has rendered")
    p.add_argument("--exit", action="store_true", help="close the window after the screenshot (for automation)")
    p.add_argument("--panel", help="bring this panel to the front: landmarks, refinement, norms, aging, simulation, "
                   "surgery")
    p.add_argument("--delay", type=int, default=2500, help="ms to wait before the screenshot (default 2500)")
    p.set_defaults(func=run)


def run(args) -> int:
    from workbench.gui.app import display_available, run_gui

    if not display_available():
        print("headshop gui: error: no display found (DISPLAY is not set). Run it on a desktop, or under a virtual "
              "display: xvfb-run -a -s '-screen 0 1600x1000x24' headshop gui ... ; `bash tools/headshop-open` does "
              "this for you and writes a screenshot.", file=sys.stderr)
        return 2
    return run_gui(args.path, args.screenshot, args.exit, delay_ms=args.delay, panel=args.panel)
