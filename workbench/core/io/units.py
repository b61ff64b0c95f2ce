"""Which length unit a scan is in, judged from the size of a head, and how sure that judgement is.

Head Shop works in millimetres. Files rarely say their unit, so the largest extent of the mesh is compared with
what a head can measure: from a newborn's face (~100 mm) to an adult head with neck and shoulders (~500 mm).
That window is narrower than a factor of ten, so at most one of mm / cm / dm / m fits.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from workbench.core.errors import InputError

UNITS = {"mm": 1.0, "cm": 10.0, "dm": 100.0, "m": 1000.0, "in": 25.4}
# Units the size test chooses among (inches are only used when asked for).
DETECTABLE = ("mm", "cm", "dm", "m")
# Largest extent, mm, that a scan of a head or face can have.
PLAUSIBLE_MM = (100.0, 500.0)
# Inside this narrower window the judgement is confident.
TYPICAL_MM = (140.0, 400.0)
# A typical largest extent (adult head with some neck), the centre of the scale in log space.
CENTRE_MM = 240.0


@dataclass
class UnitReport:
    """What was assumed about a file's unit, and why.

    ``confidence``: ``given`` (the user or the file said so), ``high``, ``medium`` (near the edge of head size) or
    ``low`` (no unit gives a head size: the scale is arbitrary and must be estimated, e.g. by the fit).
    """

    unit: str
    scale_to_mm: float
    reason: str
    confidence: str
    extent_file: np.ndarray = field(default_factory=lambda: np.zeros(3))
    warning: str | None = None
    declared: str | None = None

    @property
    def extent_mm(self) -> np.ndarray:
        return np.asarray(self.extent_file) * self.scale_to_mm

    @property
    def arbitrary(self) -> bool:
        """True when no unit fits a head: the size in mm is a guess."""
        return self.confidence == "low"

    def summary(self) -> str:
        text = f"unit: {self.unit} (× {self.scale_to_mm:g} to mm, confidence {self.confidence}): {self.reason}"
        return text + (f"\nWARNING: {self.warning}" if self.warning else "")


def parse_units(units) -> tuple[str, float] | None:
    """``"auto"`` → None; a unit name or a positive number (mm per file unit) → (label, factor)."""
    if units is None or (isinstance(units, str) and units.strip().lower() == "auto"):
        return None
    if isinstance(units, str):
        key = units.strip().lower()
        if key in UNITS:
            return key, UNITS[key]
        try:
            units = float(key)
        except ValueError:
            raise InputError(f"unknown unit {units!r}; use auto, {', '.join(UNITS)} or a number of mm per "
                             "file unit (e.g. 25.4).") from None
    factor = float(units)
    if not math.isfinite(factor) or factor <= 0:
        raise InputError(f"a unit scale must be a positive number of mm per file unit; got {units!r}.")
    name = next((k for k, v in UNITS.items() if v == factor), f"×{factor:g} mm")
    return name, factor


def judge_units(extent, units="auto", declared: str | None = None) -> UnitReport:
    """Decide the unit of a mesh whose bounding box is ``extent`` (3,) in file units.

    ``declared`` is what the format says (glTF: metres); it is trusted only when it gives a head size.
    """
    extent = np.asarray(extent, dtype=np.float64).reshape(3)
    size = float(extent.max())
    given = parse_units(units)
    if given is not None:
        name, factor = given
        report = UnitReport(name, factor, f"given as {name}; largest extent {size * factor:.0f} mm", "given",
                            extent, declared=declared)
        if not _plausible(size * factor):
            report.warning = (f"with unit {name} the mesh is {size * factor:.0f} mm across, which is not the size "
                              f"of a head ({PLAUSIBLE_MM[0]:.0f}–{PLAUSIBLE_MM[1]:.0f} mm); check the unit.")
        return report
    if not np.isfinite(extent).all():
        raise InputError(f"the mesh's extent is {np.array2string(extent, precision=3)} file units: coordinates so "
                         "large that their differences overflow (e.g. ±1e308) are damage, not a size; the unit "
                         "cannot be judged.")
    if size <= 0:
        return UnitReport("mm", 1.0, "the mesh has no extent; assumed mm", "low", extent,
                          warning="the mesh has zero size, so its unit cannot be judged.", declared=declared)
    if declared in UNITS and _plausible(size * UNITS[declared]):
        factor = UNITS[declared]
        return UnitReport(declared, factor, f"the format declares {declared} and the largest extent is "
                          f"{size * factor:.0f} mm, a head size", "high", extent, declared=declared)
    fits = [u for u in DETECTABLE if _plausible(size * UNITS[u])]
    note = (f"; the format declares {declared}, which would make it {size * UNITS[declared]:.0f} mm across"
            if declared in UNITS else "")
    if fits:
        unit = fits[0]
        mm = size * UNITS[unit]
        typical = TYPICAL_MM[0] <= mm <= TYPICAL_MM[1]
        others = ", ".join(f"{u}: {size * UNITS[u]:.4g} mm" for u in DETECTABLE if u != unit)
        report = UnitReport(unit, UNITS[unit], f"largest extent {size:.4g} units is {mm:.0f} mm as {unit}, the "
                            f"only unit giving a head size ({others}){note}", "high" if typical else "medium",
                            extent, declared=declared)
        if not typical:
            report.warning = (f"{mm:.0f} mm is at the edge of head sizes; if the mesh is not in {unit}, "
                              "give the unit explicitly (--units).")
        return report
    # Nothing fits: take the unit nearest a typical head in log scale and say loudly that it is a guess.
    unit = min(DETECTABLE, key=lambda u: abs(math.log(size * UNITS[u] / CENTRE_MM)))
    options = ", ".join(f"{u}: {size * UNITS[u]:.4g} mm" for u in DETECTABLE)
    return UnitReport(
        unit, UNITS[unit],
        f"unstated, arbitrary scale: the largest extent is {size:.4g} units and no unit gives a head size "
        f"({options}){note}; {unit} is the nearest", "low", extent, declared=declared,
        warning=(f"the scale of this mesh is arbitrary (largest extent {size:.4g} units fits no unit for a head); "
                 f"assumed {unit}, so it is {size * UNITS[unit]:.0f} mm across. Give --units or a scale factor if "
                 "you know it; otherwise the landmark fit estimates the real scale."))


def _plausible(mm: float) -> bool:
    return PLAUSIBLE_MM[0] <= mm <= PLAUSIBLE_MM[1]
