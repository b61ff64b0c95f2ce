"""Head Shop's one extension mechanism: Python entry points that register readers, writers, tables and templates.

A plugin package declares, in its pyproject.toml::

    [project.entry-points."headshop.readers"]
    myformat = "my_package.module:register"

and ``register(registry)`` calls ``registry.add_reader(...)`` (or any other ``add_*``). Groups:
``headshop.readers``, ``headshop.writers``, ``headshop.landmark_readers``, ``headshop.landmark_writers``,
``headshop.norm_tables``, ``headshop.report_templates``. Head Shop's own formats (mesh_formats, landmark_formats)
register through the same ``register(registry)`` functions, called directly, not through entry points: they come
first, so a plugin cannot take over a built-in suffix (it can still be chosen by name). A plugin that fails to
import or to register is recorded in ``registry().failed`` and skipped: nothing it added half-way is kept.
See docs/plugins.md.
"""
from __future__ import annotations

import importlib.metadata as md
import threading
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from workbench.core.errors import InputError, MeshReadError
from workbench.core.io import landmark_formats, mesh_formats

GROUPS = ("headshop.readers", "headshop.writers", "headshop.landmark_readers", "headshop.landmark_writers",
          "headshop.norm_tables", "headshop.report_templates")
# The built-ins: group -> register(registry), called before any plugin (no entry point, no import by name).
BUILTIN = {
    "headshop.readers": mesh_formats.register_readers,
    "headshop.writers": mesh_formats.register_writers,
    "headshop.landmark_readers": landmark_formats.register_readers,
    "headshop.landmark_writers": landmark_formats.register_writers,
}
OWN_PACKAGE = "workbench"     # entry points into Head Shop itself (an older install's metadata) are no plugins
KINDS = ("reader", "writer", "landmark_reader", "landmark_writer", "norm_table", "report_template")


@dataclass
class Handler:
    """One registered capability: a file format (func, suffixes) or a named resource (func = path or loader)."""

    kind: str
    name: str
    func: Any
    suffixes: tuple[str, ...] = ()
    description: str = ""
    origin: str = ""
    declared_unit: str | None = None


@dataclass
class PluginInfo:
    """What one entry point did: ok, or the error that made it be skipped."""

    group: str
    name: str
    value: str
    distribution: str
    ok: bool = True
    error: str = ""
    provides: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


class _Recorder:
    """What a plugin's register() sees: collects its additions so a failure can drop them all."""

    def __init__(self, origin: str):
        self.origin = origin
        self.items: list[Handler] = []

    def _add(self, kind: str, name: str, func, suffixes=(), description: str = "", declared_unit=None) -> None:
        if not isinstance(name, str) or not name:
            raise ValueError(f"a {kind} needs a non-empty name")
        if kind in ("reader", "writer", "landmark_reader", "landmark_writer") and not callable(func):
            raise TypeError(f"{kind} {name!r}: {func!r} is not callable")
        if isinstance(suffixes, str):
            suffixes = (suffixes,)
        norm = tuple(s.lower() if s.startswith(".") else "." + s.lower() for s in suffixes)
        self.items.append(Handler(kind, name, func, norm, description, self.origin, declared_unit))

    def add_reader(self, name, suffixes, func, description="", declared_unit=None):
        """``func(path) -> Mesh`` in file units; ``declared_unit`` if the format defines one (glTF: 'm')."""
        self._add("reader", name, func, suffixes, description, declared_unit)

    def add_writer(self, name, suffixes, func, description=""):
        """``func(mesh, path)``: write the mm mesh to ``path`` (a temporary file Head Shop then renames)."""
        self._add("writer", name, func, suffixes, description)

    def add_landmark_reader(self, name, suffixes, func, description=""):
        """``func(path) -> workbench.core.io.landmark_io.LandmarkFile`` (``unknown`` is filled in by Head Shop)."""
        self._add("landmark_reader", name, func, suffixes, description)

    def add_landmark_writer(self, name, suffixes, func, description=""):
        """``func(landmark_file, path)``."""
        self._add("landmark_writer", name, func, suffixes, description)

    def add_norm_table(self, name, source, description=""):
        """``source``: a CSV path in the norm-table format, or a callable returning one."""
        self._add("norm_table", name, source, (), description)

    def add_report_template(self, name, source, description=""):
        """``source``: a template file path, or a callable that builds the report section."""
        self._add("report_template", name, source, (), description)


class PluginRegistry:
    """Everything the built-ins and the installed plugins registered, and what failed."""

    def __init__(self):
        self.handlers: dict[str, dict[str, Handler]] = {k: {} for k in KINDS}
        self.plugins: list[PluginInfo] = []

    # ---- loading

    def load_entry_point(self, ep, distribution: str = "") -> PluginInfo:
        """Load one entry point and apply what its register() adds; any failure is recorded, never raised."""
        dist = distribution or getattr(getattr(ep, "dist", None), "name", "") or "?"
        info = PluginInfo(ep.group, ep.name, ep.value, dist)
        try:
            register = ep.load()
        except Exception as exc:  # noqa: BLE001 - a broken plugin must never stop Head Shop
            return self._failed(info, exc)
        return self.apply(info, register)

    def add_builtin(self, group: str, register) -> PluginInfo:
        """Head Shop's own ``register(registry)`` for ``group``, listed as the 'builtin' of distribution headshop."""
        value = f"{register.__module__}:{register.__qualname__}"
        return self.apply(PluginInfo(group, "builtin", value, "headshop"), register)

    def apply(self, info: PluginInfo, register) -> PluginInfo:
        """Run ``register`` on a recorder and keep what it added (all of it, or nothing if it raised)."""
        recorder = _Recorder(f"{info.distribution}:{info.name}")
        try:
            if not callable(register):
                raise TypeError(f"{info.value} is {type(register).__name__}, not a function register(registry)")
            register(recorder)
        except Exception as exc:  # noqa: BLE001 - a broken plugin must never stop Head Shop
            return self._failed(info, exc)
        for item in recorder.items:
            table = self.handlers[item.kind]
            if item.name in table:
                info.notes.append(f"{item.kind} {item.name!r} already registered by {table[item.name].origin}; "
                                  "this one is ignored")
                continue
            table[item.name] = item
            info.provides.append(f"{item.kind} {item.name}" + (f" ({' '.join(item.suffixes)})"
                                                                 if item.suffixes else ""))
        self.plugins.append(info)
        return info

    def _failed(self, info: PluginInfo, exc: Exception) -> PluginInfo:
        info.ok = False
        last = traceback.extract_tb(exc.__traceback__)[-1:] if exc.__traceback__ else []
        where = f" (at {Path(last[0].filename).name}:{last[0].lineno})" if last else ""
        info.error = f"{type(exc).__name__}: {exc}{where}"
        self.plugins.append(info)
        return info

    def discover(self, entry_points=None) -> PluginRegistry:
        """Built-ins first, then every installed entry point in the Head Shop groups (or those given)."""
        for group, register in BUILTIN.items():
            self.add_builtin(group, register)
        if entry_points is None:
            entry_points = [ep for group in GROUPS for ep in md.entry_points(group=group)]
        seen = set()
        for ep in entry_points:
            if ep.value in seen or ep.value.split(":")[0].split(".")[0] == OWN_PACKAGE:
                continue
            seen.add(ep.value)
            self.load_entry_point(ep)
        return self

    # ---- questions

    @property
    def failed(self) -> list[PluginInfo]:
        return [p for p in self.plugins if not p.ok]

    def all(self, kind: str) -> list[Handler]:
        return list(self.handlers[kind].values())

    @property
    def readers(self) -> dict[str, Handler]:
        return self.handlers["reader"]

    @property
    def writers(self) -> dict[str, Handler]:
        return self.handlers["writer"]

    @property
    def norm_tables(self) -> dict[str, Handler]:
        return self.handlers["norm_table"]

    @property
    def report_templates(self) -> dict[str, Handler]:
        return self.handlers["report_template"]

    def find(self, kind: str, path, format: str | None = None, error=InputError) -> Handler:
        """The handler for ``format`` (a name) or else for the longest matching suffix of ``path``."""
        table = self.handlers[kind]
        label = kind.replace("_", " ")
        if format:
            if format in table:
                return table[format]
            raise error(f"no {label} named {format!r}; known: {', '.join(sorted(table))}.")
        name = Path(path).name.lower()
        matches = [(len(s), i, h) for i, h in enumerate(table.values()) for s in h.suffixes if name.endswith(s)]
        if matches:
            return max(matches, key=lambda m: (m[0], -m[1]))[2]
        suffixes = sorted({s for h in table.values() for s in h.suffixes})
        hint = ""
        if self.failed:
            hint = " Plugins that failed to load: " + "; ".join(f"{p.name} ({p.error})" for p in self.failed) + "."
        raise error(f"no {label} for {Path(path).name!r}: supported suffixes are {' '.join(suffixes)}; choose "
                    f"another file type or install a plugin (see docs/plugins.md).{hint}")

    def reader_for(self, path, format: str | None = None) -> Handler:
        return self.find("reader", path, format, MeshReadError)

    def writer_for(self, path, format: str | None = None) -> Handler:
        return self.find("writer", path, format, InputError)


_LOCK = threading.Lock()
_REGISTRY: PluginRegistry | None = None


def registry() -> PluginRegistry:
    """The process-wide registry, discovered on first use."""
    global _REGISTRY
    with _LOCK:
        if _REGISTRY is None:
            _REGISTRY = PluginRegistry().discover()
        return _REGISTRY


def reload(entry_points=None) -> PluginRegistry:
    """Discover again (after installing a plugin, or with an explicit list of entry points in tests)."""
    global _REGISTRY
    with _LOCK:
        _REGISTRY = PluginRegistry().discover(entry_points)
        return _REGISTRY

