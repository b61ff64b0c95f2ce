"""Report templates: which sections a report has, in what order, and its title.

Built in: ``standard`` (everything) and ``brief`` (no landmark tables, no audit details beyond the log).
Plugins add more through the ``headshop.report_templates`` entry point group (workbench.core.io.registry): the
registered source is a ``Template``, a callable returning one (or a dict of its fields), or a JSON file path
with those fields.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, fields
from pathlib import Path

from workbench.core.errors import InputError

SECTIONS = ("identification", "inputs", "method", "pictures", "uncertainty", "landmarks", "measurements", "surgery",
            "fit", "audit", "signature")


@dataclass(frozen=True)
class Template:
    name: str
    title: str = "Head Shop case report"
    sections: tuple = SECTIONS
    landmarks_on_pictures: bool = True
    views: tuple = ("front", "right")
    picture_size: int = 640

    def __post_init__(self):
        unknown = [s for s in self.sections if s not in SECTIONS]
        if unknown:
            raise InputError(f"report template {self.name!r}: unknown section(s) {', '.join(unknown)}; "
                             f"sections are {', '.join(SECTIONS)}.")


BUILTIN = {
    "standard": Template("standard"),
    "brief": Template("brief", "Head Shop case summary",
                      ("identification", "inputs", "method", "pictures", "uncertainty", "measurements", "surgery",
                       "fit", "audit", "signature"), landmarks_on_pictures=False),
}


def _from_source(name: str, source) -> Template:
    if isinstance(source, Template):
        return source
    if callable(source):
        source = source()
        if isinstance(source, Template):
            return source
    if isinstance(source, (str, Path)):
        try:
            source = json.loads(Path(source).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise InputError(f"report template {name!r}: cannot read {source} ({exc}).") from exc
    if isinstance(source, dict):
        known = {f.name for f in fields(Template)}
        data = {k: (tuple(v) if isinstance(v, list) else v) for k, v in source.items() if k in known}
        data.setdefault("name", name)
        return Template(**data)
    raise InputError(f"report template {name!r}: its plugin gave a {type(source).__name__}, not a template.")


def available() -> dict:
    """name -> Template or its (not yet loaded) plugin source."""
    out: dict = dict(BUILTIN)
    try:
        from workbench.core.io.registry import registry
    except ImportError:
        return out
    for name, handler in registry().report_templates.items():
        out.setdefault(name, handler.func)
    return out


def get_template(spec=None) -> Template:
    """A template by name (built-in or plugin) or a JSON file path; default ``standard``."""
    if spec is None or spec == "":
        return BUILTIN["standard"]
    if isinstance(spec, Template):
        return spec
    options = available()
    if spec in options:
        return _from_source(spec, options[spec])
    if Path(str(spec)).is_file():
        return _from_source(Path(spec).stem, str(spec))
    raise InputError(f"unknown report template {spec!r}; available: {', '.join(sorted(options))} "
                     "(or give a template JSON file).")
