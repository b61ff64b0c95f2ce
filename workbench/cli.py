"""`headshop …`: one sub-command per capability, each a thin module in workbench/commands/."""
from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import pkgutil
import sys


def _no_code_from_the_current_folder() -> None:
    """`python -m workbench.cli` puts the current folder first on sys.path, so a ./scipy/ or a plugin's
    .dist-info there would be imported; the job processes would inherit it. Drop it (workbench itself is already
    imported) and start every child interpreter with the safe path (PYTHONSAFEPATH, Python 3.11+)."""
    os.environ["PYTHONSAFEPATH"] = "1"
    if sys.flags.safe_path:
        return
    if sys.path and sys.path[0] == os.getcwd():
        del sys.path[0]
    sys.path[:] = [p for p in sys.path if p != ""]


_no_code_from_the_current_folder()

from workbench import __version__  # noqa: E402  (after the path is made safe)
from workbench.core.errors import HeadShopError  # noqa: E402


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="headshop", description="Head Shop: anatomical head models from "
                                     "scans, aged with anthropometric norms and animated with muscles.")
    parser.add_argument("--version", action="version", version=f"headshop {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    import workbench.commands as commands

    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"workbench.commands.{info.name}")
        if hasattr(module, "register"):
            module.register(sub)
    return parser


def _stop_cleanly(signum, frame) -> None:
    """SIGTERM/SIGHUP end the command like Ctrl-C: every temporary is removed and no output set is half made."""
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    import signal

    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    previous = {}
    if args.command != "gui":                           # the window has its own close path
        for sig in (signal.SIGTERM, getattr(signal, "SIGHUP", None)):
            if sig is not None:
                with contextlib.suppress(ValueError):  # not the main thread (tests, embedding): leave it
                    previous[sig] = signal.signal(sig, _stop_cleanly)
    try:
        return int(args.func(args) or 0)
    except HeadShopError as exc:
        print(f"headshop {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"headshop {args.command}: interrupted; no output was written.", file=sys.stderr)
        return 130
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


if __name__ == "__main__":
    sys.exit(main())
