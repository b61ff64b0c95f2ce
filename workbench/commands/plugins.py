"""`headshop plugins [--json]`: the installed plugins, what each registered, and those that failed to load."""
from __future__ import annotations

import json


def register(sub) -> None:
    p = sub.add_parser("plugins", help="list plugins (entry points) with what they provide and any load errors")
    p.add_argument("--json", action="store_true", help="print as JSON")
    p.set_defaults(func=run)


def run(args) -> int:
    from workbench.core.io.registry import KINDS, registry

    reg = registry()
    if args.json:
        print(json.dumps({
            "plugins": [vars(p) for p in reg.plugins],
            "handlers": {k: [{"name": h.name, "suffixes": list(h.suffixes), "origin": h.origin,
                              "description": h.description} for h in reg.all(k)] for k in KINDS},
        }, indent=2))
        return 0
    for p in reg.plugins:
        state = "ok" if p.ok else "FAILED, skipped"
        print(f"{p.group}  {p.name} = {p.value}  [{p.distribution}]  {state}")
        if not p.ok:
            print(f"    error: {p.error}")
        for item in p.provides:
            print(f"    provides {item}")
        for note in p.notes:
            print(f"    note: {note}")
    failed = len(reg.failed)
    print(f"{len(reg.plugins)} entry points, {failed} failed" + (" (Head Shop runs without them)" if failed else ""))
    return 0
