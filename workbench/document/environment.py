"""Which software made a result: Python and every installed distribution Head Shop depends on, by version.

Results are reproducible to the bit only with the same numpy, scipy, open3d, ...; the report prints these
versions and `headshop replay` says which differ from those the case recorded."""
from __future__ import annotations

import importlib.metadata as md
import platform
import re
from functools import lru_cache

ENVIRONMENT_KEY = "environment"          # where a case file's manifest keeps the versions it was made with


@lru_cache(maxsize=1)
def package_versions() -> dict[str, str]:
    """{"python": "3.11.7", "headshop": ..., "numpy": ..., ...}: Head Shop and its installed requirements (and
    theirs, one level down), sorted by name."""
    out = {"python": platform.python_version()}
    names = ["headshop"]
    try:
        names += _requirement_names("headshop")
    except md.PackageNotFoundError:
        pass
    for name in list(names[1:]):
        try:
            names += _requirement_names(name)
        except md.PackageNotFoundError:
            continue
    for name in sorted(set(names), key=str.lower):
        try:
            out[name.lower()] = md.version(name)
        except md.PackageNotFoundError:
            continue
    return out


def _requirement_names(dist: str) -> list[str]:
    reqs = md.requires(dist) or []
    return [re.split(r"[\s;<>=!~\[(]", r, maxsplit=1)[0] for r in reqs if "extra ==" not in r]


def packages_digest(versions: dict | None = None) -> str:
    """12 hex digits naming one set of package versions (what an audit entry's ``software`` carries)."""
    import hashlib
    import json

    text = json.dumps(versions if versions is not None else package_versions(), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def version_differences(recorded: dict, current: dict | None = None) -> list[str]:
    """One line per package whose version differs between ``recorded`` and now (or is missing on one side)."""
    current = current if current is not None else package_versions()
    out = []
    for name in sorted(set(recorded) | set(current)):
        a, b = recorded.get(name), current.get(name)
        if a != b:
            out.append(f"{name} {a or '(absent)'} -> {b or '(absent)'}")
    return out
