"""Norm tables: tabulated mean and SD of landmark measurements by sex and age (format in resources/norms/README.md).

A table is a CSV with ``# key: value`` header lines (``headshop-norms: 1`` first) and the columns in ``COLUMNS``.
Rows of one measurement and sex are tabulated at ages; values between them are interpolated linearly, and a
measurement is only defined between its first and last tabulated age.
"""
from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from workbench.core.errors import NormTableError
from workbench.core.io.atomic import atomic_open

FORMAT_VERSION = 1
COLUMNS = ("id", "landmark_a", "landmark_b", "via", "kind", "sex", "age_years", "mean_mm", "sd_mm", "n",
           "population", "source", "note")
REQUIRED = ("id", "landmark_a", "landmark_b", "kind", "sex", "age_years", "mean_mm", "sd_mm", "n", "population",
            "source")
KINDS = ("x", "y", "z", "euclidean", "arc", "circumference")
SEXES = ("f", "m")


@dataclass(frozen=True)
class Measurement:
    """What a table measures: two landmarks (and the point an arc's tape passes through) and how."""

    id: str
    landmark_a: str
    landmark_b: str
    kind: str
    via: str = ""

    @property
    def landmarks(self) -> tuple[str, ...]:
        return (self.landmark_a, self.landmark_b) + ((self.via,) if self.via else ())


@dataclass(frozen=True)
class Norm:
    """Mean and SD of one measurement at one age and sex, with the citation(s) of the rows it came from."""

    mean: float
    sd: float
    source: str
    population: str


class _Curve:
    """One measurement for one sex: ages ascending with means, SDs and the row's citation."""

    def __init__(self, ages, means, sds, sources, populations):
        order = np.argsort(ages)
        self.ages = np.asarray(ages, float)[order]
        self.means = np.asarray(means, float)[order]
        self.sds = np.asarray(sds, float)[order]
        self.sources = [sources[i] for i in order]
        self.populations = [populations[i] for i in order]

    @property
    def range(self) -> tuple[float, float]:
        return float(self.ages[0]), float(self.ages[-1])

    def at(self, age: float) -> Norm:
        k = int(np.clip(np.searchsorted(self.ages, age), 1, max(1, len(self.ages) - 1)))
        near = k if len(self.ages) > 1 and abs(self.ages[k] - age) < abs(self.ages[k - 1] - age) else k - 1
        return Norm(float(np.interp(age, self.ages, self.means)), float(np.interp(age, self.ages, self.sds)),
                    self.sources[min(near, len(self.ages) - 1)], self.populations[min(near, len(self.ages) - 1)])


class NormTable:
    """A checked norm table: its measurements, valid age ranges and interpolated (mean, SD) look-ups."""

    def __init__(self, rows: list[tuple[int, dict[str, str]]], meta: dict | None = None,
                 origin: str = "norm table"):
        self.meta = dict(meta or {})
        self.origin = origin
        self.name = self.meta.get("name") or Path(origin).stem
        self.rows = rows
        self.measurements: dict[str, Measurement] = {}
        self._curves: dict[tuple[str, str], _Curve] = {}
        self._build()

    @property
    def default(self) -> bool:
        return str(self.meta.get("default", "false")).lower() == "true"

    def _build(self) -> None:
        from workbench.core.model.landmarks import catalogue

        names = set(catalogue().names)
        groups: dict[tuple[str, str], list] = {}
        for line, r in self.rows:
            where = f"{self.origin}, line {line} ({r.get('id', '?')})"
            m = Measurement(r["id"], r["landmark_a"], r["landmark_b"], r["kind"], r.get("via", "") or "")
            if not m.id:
                raise NormTableError(f"{where}: empty measurement id.")
            if m.kind not in KINDS:
                raise NormTableError(f"{where}: kind {m.kind!r} is not one of {', '.join(KINDS)}.")
            unknown = [n for n in m.landmarks if n not in names]
            if unknown:
                raise NormTableError(f"{where}: unknown landmark(s) {', '.join(unknown)}; use the catalogue "
                                     "names (resources/landmarks/catalogue.csv, e.g. ex_r, n, gn).")
            if m.landmark_a == m.landmark_b:
                raise NormTableError(f"{where}: landmark_a and landmark_b are both {m.landmark_a!r}.")
            if m.kind == "arc" and not m.via:
                raise NormTableError(f"{where}: an arc needs the landmark its tape passes through in 'via'.")
            old = self.measurements.setdefault(m.id, m)
            if old != m:
                raise NormTableError(f"{where}: measurement {m.id!r} is defined differently on an earlier row "
                                     f"({old.landmark_a}-{old.landmark_b}, {old.kind}); one id, one definition.")
            if r["sex"] not in SEXES:
                raise NormTableError(f"{where}: sex {r['sex']!r} must be f or m (pooled figures: one row each).")
            age, mean, sd = (_number(r, c, where) for c in ("age_years", "mean_mm", "sd_mm"))
            if age < 0 or mean <= 0:
                raise NormTableError(f"{where}: age {age} and mean {mean} must be ≥ 0 and > 0.")
            if sd <= 0:
                raise NormTableError(f"{where}: sd_mm {sd} must be positive (a negative or zero SD cannot place "
                                     "a value in the distribution).")
            if r.get("n") not in ("", None):
                n = _number(r, "n", where)
                if n < 1 or n != int(n):
                    raise NormTableError(f"{where}: n {r['n']!r} must be a whole number ≥ 1, or empty.")
            if not r["source"].strip():
                raise NormTableError(f"{where}: every row needs its source citation.")
            group = groups.setdefault((m.id, r["sex"]), [])
            for other_line, other_age in ((g[0], g[1]) for g in group):
                if abs(other_age - age) < 1e-9:
                    raise NormTableError(f"{where}: overlaps line {other_line}: {m.id} for sex {r['sex']} at age "
                                         f"{age:g} is tabulated twice; keep one row per measurement, sex and age.")
            group.append((line, age, mean, sd, r["source"], r.get("population", "")))
        if not groups:
            raise NormTableError(f"{self.origin} holds no rows.")
        for key, g in groups.items():
            _, ages, means, sds, sources, pops = zip(*g)
            self._curves[key] = _Curve(ages, means, sds, list(sources), list(pops))

    def has(self, mid: str, sex: str) -> bool:
        return (mid, sex) in self._curves

    def age_range(self, mid: str | None = None, sex: str | None = None) -> tuple[float, float]:
        """Valid age range of one measurement (and sex), or of the whole table."""
        curves = [c for (i, s), c in self._curves.items() if (mid is None or i == mid) and (sex is None or s == sex)]
        if not curves:
            raise NormTableError(f"{self.origin} has no rows for {mid or 'any measurement'} and sex {sex or 'any'}.")
        return min(c.range[0] for c in curves), max(c.range[1] for c in curves)

    def lookup(self, mid: str, sex: str, age: float) -> Norm:
        """Interpolated mean and SD; NormTableError outside the measurement's tabulated ages."""
        curve = self._curves.get((mid, sex))
        if curve is None:
            raise NormTableError(f"{self.origin} has no rows for {mid!r} and sex {sex!r}.")
        lo, hi = curve.range
        if not lo - 1e-9 <= age <= hi + 1e-9:
            raise NormTableError(f"{mid} ({self.name}) is tabulated for ages {lo:g}-{hi:g} (sex {sex}); "
                                 f"age {age:g} is outside.")
        return curve.at(age)


class NormSet:
    """Tables used together: later tables override measurement ids of earlier ones (a clinic's own norms)."""

    def __init__(self, tables: list[NormTable]):
        if not tables:
            raise NormTableError("no norm tables selected.")
        self.tables = list(tables)
        self._owner: dict[str, NormTable] = {}
        for t in self.tables:
            for mid in t.measurements:
                self._owner[mid] = t

    @property
    def measurements(self) -> dict[str, Measurement]:
        return {mid: t.measurements[mid] for mid, t in self._owner.items()}

    def table_of(self, mid: str) -> NormTable:
        return self._owner[mid]

    def has(self, mid: str, sex: str) -> bool:
        return mid in self._owner and self._owner[mid].has(mid, sex)

    def lookup(self, mid: str, sex: str, age: float) -> Norm:
        if mid not in self._owner:
            raise NormTableError(f"no selected norm table tabulates {mid!r}.")
        return self._owner[mid].lookup(mid, sex, age)

    def age_range(self, mid: str, sex: str) -> tuple[float, float]:
        return self._owner[mid].age_range(mid, sex)

    def overall_range(self, sex: str) -> tuple[float, float]:
        """Ages at which at least one measurement is tabulated for ``sex``."""
        spans = [self._owner[m].age_range(m, sex) for m in self._owner if self._owner[m].has(m, sex)]
        if not spans:
            raise NormTableError(f"the selected norm tables have no rows for sex {sex!r}.")
        return min(s[0] for s in spans), max(s[1] for s in spans)

    @property
    def names(self) -> list[str]:
        return [t.name for t in self.tables]


def _number(r: dict, col: str, where: str) -> float:
    try:
        value = float(r[col])
    except (TypeError, ValueError):
        raise NormTableError(f"{where}: {col} {r.get(col)!r} is not a number.") from None
    if not math.isfinite(value):
        raise NormTableError(f"{where}: {col} {r[col]!r} is not a finite number.")
    return value


def parse_table(text: str, origin: str = "norm table") -> NormTable:
    """Parse a table's text: header lines, then CSV with the required columns."""
    lines = text.splitlines()
    meta, body_start = {}, 0
    for i, line in enumerate(lines):
        if not line.startswith("#"):
            body_start = i
            break
        key, _, value = line[1:].partition(":")
        meta[key.strip()] = value.strip()
    else:
        body_start = len(lines)
    version = meta.get("headshop-norms")
    if version is None:
        raise NormTableError(f"{origin}: not a Head Shop norm table (first line must be '# headshop-norms: "
                             f"{FORMAT_VERSION}'); see resources/norms/README.md.")
    if version != str(FORMAT_VERSION):
        raise NormTableError(f"{origin}: norm table format {version!r}; this Head Shop reads format "
                             f"{FORMAT_VERSION}. Update Head Shop or convert the table.")
    reader = csv.DictReader(io.StringIO("\n".join(lines[body_start:])))
    missing = [c for c in REQUIRED if c not in (reader.fieldnames or [])]
    if missing:
        raise NormTableError(f"{origin}: missing column(s) {', '.join(missing)}; the columns are "
                             f"{', '.join(COLUMNS)} (via and note may be empty).")
    rows = []
    try:
        for k, r in enumerate(reader):
            if None in r or any(r.get(c) is None for c in REQUIRED):
                raise NormTableError(f"{origin}, line {body_start + k + 2}: wrong number of fields.")
            rows.append((body_start + k + 2, {c: (v or "").strip() for c, v in r.items()}))
    except csv.Error as exc:
        raise NormTableError(f"{origin}: CSV does not parse ({exc}).") from exc
    return NormTable(rows, meta, origin)


def read_table(path) -> NormTable:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise NormTableError(f"cannot read norm table {path}: {exc}.") from exc
    return parse_table(text, str(path))


def write_table(path, rows: list[dict], meta: dict) -> None:
    """Write a table atomically, header lines first (used by tools/build_norm_tables.py)."""
    buf = io.StringIO()
    buf.write(f"# headshop-norms: {FORMAT_VERSION}\n")
    for k, v in meta.items():
        buf.write(f"# {k}: {v}\n")
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    parse_table(buf.getvalue(), str(path))  # never write a table we would refuse to read
    with atomic_open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(buf.getvalue())


def bundled_dir() -> Path:
    from workbench.core.paths import resource_path

    return resource_path("norms")


@lru_cache(maxsize=16)
def _bundled(name: str) -> NormTable:
    path = bundled_dir() / f"{name}.csv"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in bundled_dir().glob("*.csv")))
        raise NormTableError(f"no bundled norm table {name!r}; bundled tables: {known}. Or give a file path.")
    return read_table(path)


def load_table(spec) -> NormTable:
    """A bundled table by name (``facial_weinberg2016``) or a user's table by path."""
    spec = str(spec)
    if spec.endswith(".csv") or "/" in spec or Path(spec).is_file():
        return read_table(spec)
    return _bundled(spec)


def load_norms(tables=None, only: bool = False) -> NormSet:
    """The default bundled tables, with the given tables (names or paths) laid over them, or only those."""
    chosen = [] if only and tables else [_bundled(p.stem) for p in sorted(bundled_dir().glob("*.csv"))
                                          if _bundled(p.stem).default]
    chosen += [load_table(t) for t in (tables or [])]
    return NormSet(chosen)
