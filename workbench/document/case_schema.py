"""The schema of a case file's ``manifest["case"]``, checked before anything is built from it.

Types, lengths and ranges of every field a case file may hold (docs/file-formats.md, "Case file"); a value out
of bounds is refused with a HeadFileError naming the file and the field, so a forged or damaged manifest can
neither raise a traceback deep in the workbench nor make ``replay`` run for ever (``samples=10^7``).
"""
from __future__ import annotations

import math
import re

from workbench.core.errors import HeadFileError

# Characters of the free-text fields of the case information (printed on every report page: the case number).
INFO_LIMITS = {"case_number": 200, "examiner": 200, "date": 100, "notes": 100_000}
MAX_PATH_CHARS = 4096
MAX_LIST = 100_000                     # landmarks, scans, audit entries, ... (a year of edits is ~10,000 entries)
AGE_RANGE = (0.0, 130.0)               # years
# Bounds on the parameters an operation may be logged with, so a replay of the log ends in reasonable time.
PARAMETER_LIMITS = {"samples": (0, 1000), "iterations": (0, 50), "seed": (0, 2 ** 63 - 1), "fps": (1.0, 1000.0),
                    "seconds": (0.0, 600.0), "puffiness": (-1.0, 1.0), "jaw": (-90.0, 90.0),
                    "to_age": AGE_RANGE, "from_age": AGE_RANGE}
HEAD_LOCATION = re.compile(r"(heads/[0-9a-f]{16}/)?")
SHA256 = re.compile(r"[0-9a-f]{64}")


class _Checker:
    def __init__(self, where: str, writing: bool = False):
        self.where, self.writing = where, writing

    def fail(self, at: str, what: str):
        if self.writing:
            raise HeadFileError(f"cannot save {self.where}: case.{at} {what}; change it and save again (a file "
                                "holding it would be refused on opening).")
        raise HeadFileError(f"{self.where}: case.{at} {what}; the file is damaged or was not written by Head Shop.")

    def kind(self, value, types, at: str, what: str):
        if not isinstance(value, types) or (isinstance(value, bool) and bool not in _tuple(types)):
            self.fail(at, f"is {type(value).__name__}, expected {what}")
        return value

    def text(self, value, at: str, limit: int = MAX_PATH_CHARS) -> str:
        self.kind(value, str, at, "text")
        if len(value) > limit:
            self.fail(at, f"is {len(value)} characters long (at most {limit})")
        return value

    def number(self, value, at: str, bounds=None, integer: bool = False) -> float:
        self.kind(value, int if integer else (int, float), at, "an integer" if integer else "a number")
        if not math.isfinite(value):
            self.fail(at, f"is {value}, not a finite number")
        if bounds is not None and not bounds[0] <= value <= bounds[1]:
            self.fail(at, f"is {value:g}, outside {bounds[0]:g}-{bounds[1]:g}")
        return value

    def items(self, value, at: str) -> list:
        self.kind(value, list, at, "a list")
        if len(value) > MAX_LIST:
            self.fail(at, f"has {len(value)} items (at most {MAX_LIST})")
        return value

    def mapping(self, value, at: str) -> dict:
        self.kind(value, dict, at, "an object")
        if len(value) > MAX_LIST:
            self.fail(at, f"has {len(value)} entries (at most {MAX_LIST})")
        return value


def _tuple(types) -> tuple:
    return types if isinstance(types, tuple) else (types,)


def check_case_state(state, where: str, writing: bool = False) -> None:
    """Refuse a ``manifest["case"]`` whose fields have the wrong type, length or range (``writing``: a case about
    to be saved, so that no file is written that opening would refuse)."""
    c = _Checker(where, writing)
    if not isinstance(state, dict):
        raise HeadFileError(f"{where}: manifest.json has no case state (case is {type(state).__name__}); the file "
                            "is damaged.")
    for key in ("scans", "sources"):
        for i, s in enumerate(c.items(state.get(key, []), key)):
            c.mapping(s, f"{key}[{i}]")
            c.text(s.get("path"), f"{key}[{i}].path")
            c.text(s.get("sha256", ""), f"{key}[{i}].sha256", 64)
            c.mapping(s.get("unit_report", {}), f"{key}[{i}].unit_report")
            if set(s) - {"path", "sha256", "unit_report"}:
                c.fail(f"{key}[{i}]", f"has unknown fields {sorted(set(s) - {'path', 'sha256', 'unit_report'})}")
    c.text(state.get("reference", "reference:f"), "reference")
    for name, marks in c.mapping(state.get("landmark_sets", {}), "landmark_sets").items():
        c.text(name, f"landmark_sets key {name[:40]!r}", 200)
        for i, lm in enumerate(c.items(marks, f"landmark_sets.{name}")):
            at = f"landmark_sets.{name}[{i}]"
            c.mapping(lm, at)
            c.text(lm.get("name"), f"{at}.name", 200)
            pos = c.items(lm.get("position"), f"{at}.position")
            if len(pos) != 3:
                c.fail(f"{at}.position", f"has {len(pos)} coordinates, expected 3")
            for k, x in enumerate(pos):
                c.number(x, f"{at}.position[{k}]")
            c.text(lm.get("status", "placed"), f"{at}.status", 40)
            c.kind(lm.get("locked", False), bool, f"{at}.locked", "true or false")
    c.text(state.get("norm_table", ""), "norm_table")
    if state.get("sex", "f") not in ("f", "m"):
        c.fail("sex", f"is {str(state.get('sex'))[:20]!r}, expected 'f' or 'm'")
    if state.get("age") is not None:
        c.number(state["age"], "age", AGE_RANGE)
    for i, a in enumerate(c.items(state.get("target_ages", []), "target_ages")):
        c.number(a, f"target_ages[{i}]", AGE_RANGE)
    aging = c.mapping(state.get("aging", {}), "aging")
    for key in ("samples", "seed"):
        if key in aging:
            c.number(aging[key], f"aging.{key}", PARAMETER_LIMITS[key], integer=True)
    if "puffiness" in aging:
        c.number(aging["puffiness"], "aging.puffiness", PARAMETER_LIMITS["puffiness"])
    sim = c.mapping(state.get("simulation", {}), "simulation")
    for muscle, v in c.mapping(sim.get("contractions", {}), "simulation.contractions").items():
        c.number(v, f"simulation.contractions.{muscle[:40]}", (0.0, 1.0))
    for key in ("jaw", "seconds"):
        if key in sim:
            c.number(sim[key], f"simulation.{key}", PARAMETER_LIMITS[key])
    c.text(sim.get("expression", ""), "simulation.expression", 200)
    info = c.mapping(state.get("info", {}), "info")
    for key, value in info.items():
        if key not in INFO_LIMITS:
            c.fail(f"info.{key[:40]}", "is not a field of the case information")
        c.text(value, f"info.{key}", INFO_LIMITS[key])
    c.mapping(state.get("fit_metrics", {}), "fit_metrics")
    for age, metrics in c.mapping(state.get("aging_metrics", {}), "aging_metrics").items():
        try:
            c.number(float(age), f"aging_metrics key {age[:20]!r}", AGE_RANGE)
        except ValueError:
            c.fail(f"aging_metrics key {age[:20]!r}", "is not an age")
        c.mapping(metrics, f"aging_metrics.{age}")
    for role, prefix in c.mapping(state.get("heads", {}), "heads").items():
        c.text(role, "heads key", 100)
        if not (role in ("current", "fitted") or role.startswith("aged/")):
            c.fail(f"heads.{role[:40]}", "is not a head role (current, fitted, aged/<age>)")
        if not isinstance(prefix, str) or not HEAD_LOCATION.fullmatch(prefix):
            c.fail(f"heads.{role}", f"is {str(prefix)[:60]!r}, not \"\" or heads/<16 hex digits>/")
    _check_audit(c, state.get("audit", []))
    for digest, versions in c.mapping(state.get("package_sets", {}), "package_sets").items():
        c.text(digest, "package_sets key", 64)
        for name, version in c.mapping(versions, f"package_sets.{digest[:16]}").items():
            c.text(name, f"package_sets.{digest[:16]} name", 100)
            c.text(version, f"package_sets.{digest[:16]}.{name[:40]}", 100)


def _check_audit(c: _Checker, entries) -> None:
    for i, e in enumerate(c.items(entries, "audit")):
        at = f"audit[{i}]"
        c.mapping(e, at)
        c.number(e.get("id"), f"{at}.id", (0, 2 ** 62), integer=True)
        c.text(e.get("time", ""), f"{at}.time", 64)
        c.text(e.get("operation"), f"{at}.operation", 200)
        c.text(e.get("software", ""), f"{at}.software", 200)
        if e.get("undoes") is not None:
            c.number(e["undoes"], f"{at}.undoes", (0, 2 ** 62), integer=True)
        for key in ("inputs", "outputs"):
            for role, sha in c.mapping(e.get(key, {}), f"{at}.{key}").items():
                c.text(sha, f"{at}.{key}.{role[:40]}", 64)
        params = c.mapping(e.get("parameters", {}), f"{at}.parameters")
        for key, bounds in PARAMETER_LIMITS.items():
            if key in params and (isinstance(params[key], (int, float)) or params[key] is None):
                if params[key] is not None:
                    c.number(params[key], f"{at}.parameters.{key}", bounds)
