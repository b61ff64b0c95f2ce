"""`headshop …`: one sub-command per capability, each a thin module in workbench/commands/."""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from workbench import __version__
from workbench.core.errors import HeadShopError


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


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except HeadShopError as exc:
        print(f"headshop {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"headshop {args.command}: interrupted; no output was written.", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
