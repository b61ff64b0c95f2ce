"""The bone moves a surgeon plans, in mm and degrees in the anthropometric standard frame, and their limits.

Signs: advance is forward (+z), negative is a setback; maxillary impaction is up (+y), negative a downgraft;
genioplasty lengthening is down (-y), negative a reduction; mandibular rotation is about the condylar axis,
positive closing (chin up and forward: counter-clockwise in the right profile, as surgeons name it).
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from workbench.core.errors import InputError

# The largest moves offered, (least, most) in mm or degrees. Past them the tissue model has nothing to say
# (bone grafts, distraction, nerve stretch) and a typing slip (40 for 4.0) is caught. Judgement from the
# ranges single-stage orthognathic surgery reports (BSSO advancement rarely beyond 10 mm, setback about 10;
# Le Fort I advancement up to about 10 mm, setback 6, impaction about 6, downgraft 6; sliding genioplasty
# advancement up to about 10 mm, vertical change about 5-8 mm), each end cut back to where every single move
# on both reference heads leaves no skin fold and no bone through the skin (measured: a 10 mm setback or
# Le Fort advance folds 8 inner-lip triangles on the female head, a 12 mm advance 6 on the male, an 8 mm
# impaction and a 6 mm chin reduction push bone through the lip's lining, a 12 mm chin advance 2 vertices).
LIMITS = {
    "mandible_advance": (-9.0, 10.0),
    "maxilla_advance": (-6.0, 9.0),
    "maxilla_impaction": (-6.0, 6.0),
    "genioplasty_advance": (-6.0, 10.0),
    "genioplasty_lengthen": (-5.0, 8.0),
    "mandible_rotate": (-10.0, 10.0),
}
FREE_SEGMENT_LIMIT = 15.0     # mm: the largest translation of a segment cut by the user's own plane
UNITS = {"mandible_rotate": "degrees"}
FLAGS = {name: "--" + name.replace("_", "-") for name in LIMITS}


@dataclass(frozen=True)
class CutPlane:
    """A plane in mm (standard frame): a point (3,) on it and its unit normal (3,), pointing into the segment."""

    point: tuple
    normal: tuple

    def __post_init__(self):
        p = np.asarray(self.point, float).reshape(-1)
        n = np.asarray(self.normal, float).reshape(-1)
        if p.shape != (3,) or n.shape != (3,) or not (np.isfinite(p).all() and np.isfinite(n).all()):
            raise InputError(f"a cut plane needs a point and a normal of three finite numbers (mm); got "
                             f"{self.point!r} and {self.normal!r}.")
        length = float(np.linalg.norm(n))
        if length < 1e-9:
            raise InputError("the cut plane's normal is zero; give the direction pointing into the segment.")
        object.__setattr__(self, "point", tuple(float(v) for v in p))
        object.__setattr__(self, "normal", tuple(float(v) / length for v in n))

    def height(self, points: np.ndarray) -> np.ndarray:
        """(n,) float64 mm: signed distance of ``points`` (n, 3) from the plane, positive inside the segment."""
        return (np.asarray(points, float) - np.asarray(self.point)) @ np.asarray(self.normal)


@dataclass(frozen=True)
class FreeSegment:
    """A piece of ``bone`` ("skull" | "mandible") cut off by ``plane`` (the normal's side) and moved by
    ``translation`` (3,) mm."""

    bone: str
    plane: CutPlane
    translation: tuple

    def __post_init__(self):
        if self.bone not in ("skull", "mandible"):
            raise InputError(f"a free segment is cut from the skull or the mandible, not {self.bone!r}.")
        t = np.asarray(self.translation, float).reshape(-1)
        if t.shape != (3,) or not np.isfinite(t).all():
            raise InputError(f"a free segment's move needs three finite numbers in mm; got {self.translation!r}.")
        size = float(np.linalg.norm(t))
        if size > FREE_SEGMENT_LIMIT:
            raise InputError(f"the free segment's move of {size:.1f} mm is past the {FREE_SEGMENT_LIMIT:g} mm "
                             "a single-stage osteotomy offers; plan a smaller move.")
        object.__setattr__(self, "translation", tuple(float(v) for v in t))


@dataclass(frozen=True)
class SurgicalPlan:
    """The planned bone moves: mm (advance +z, impaction +y, lengthening -y) and degrees (rotation, closing +)."""

    mandible_advance: float = 0.0
    maxilla_advance: float = 0.0
    maxilla_impaction: float = 0.0
    genioplasty_advance: float = 0.0
    genioplasty_lengthen: float = 0.0
    mandible_rotate: float = 0.0
    free_segments: tuple = field(default_factory=tuple)
    # The mandible turns closed about the condyles with a maxillary impaction so the teeth stay in occlusion.
    autorotation: bool = True

    def __post_init__(self):
        for name, (lo, hi) in LIMITS.items():
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not np.isfinite(value):
                raise InputError(f"{FLAGS[name]} {value!r} is not a number.")
            if not lo <= value <= hi:
                unit = UNITS.get(name, "mm")
                raise InputError(f"{FLAGS[name]} {value:g} {unit} is past the anatomy's limits ({lo:g} to {hi:g} "
                                 f"{unit} in one operation); plan a smaller move.")
        object.__setattr__(self, "free_segments", tuple(self.free_segments))
        for seg in self.free_segments:
            if not isinstance(seg, FreeSegment):
                raise InputError("free segments must be FreeSegment(bone, CutPlane, translation) values.")

    @property
    def is_empty(self) -> bool:
        return not self.free_segments and all(getattr(self, name) == 0 for name in LIMITS)

    def as_dict(self) -> dict:
        """The plan as JSON values (for the head's history and the metrics)."""
        out: dict = {name: float(getattr(self, name)) for name in LIMITS}
        out["autorotation"] = bool(self.autorotation)
        out["free_segments"] = [asdict(s) for s in self.free_segments]
        return out

    def moved_parts(self) -> list[str]:
        """The named moves that are not zero, for messages."""
        return [FLAGS[name] for name in LIMITS if getattr(self, name)] + \
            [f"free segment of the {s.bone}" for s in self.free_segments]
