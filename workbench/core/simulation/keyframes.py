"""Keyframed controls (paper §4.1): muscle contractions, jaw opening and lip-centre shifts over time,
interpolated by monotone cubic Hermite splines: PCHIP slopes (no overshoot, so values stay in range) with zero
slope at the first and last keyframe (the face eases in and out)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicHermiteSpline, PchipInterpolator

from workbench.core.errors import InputError
from workbench.core.simulation.jaw import MAX_OPENING


@dataclass
class Pose:
    """One set of control values. Muscles not named are relaxed (0); names are checked against a head."""

    muscles: dict = field(default_factory=dict)      # name -> contraction in [0, 1]
    jaw: float = 0.0                                 # degrees of mouth opening
    centres: dict = field(default_factory=dict)      # movable sphincter -> centre shift in [-1, 1]
    name: str = ""

    def validate(self, muscle_names: list) -> Pose:
        where = f"expression {self.name!r}" if self.name else "pose"
        for table, lo, hi, what in ((self.muscles, 0.0, 1.0, "contraction"),
                                    (self.centres, -1.0, 1.0, "centre shift")):
            for key, value in table.items():
                if key not in muscle_names:
                    raise InputError(f"{where} names unknown muscle {key!r}; this head's muscles are: "
                                     f"{', '.join(muscle_names)}.")
                if not isinstance(value, (int, float)) or not np.isfinite(value) or not lo <= value <= hi:
                    raise InputError(f"{where}: {what} of {key!r} is {value!r}; it must lie in [{lo:g}, {hi:g}].")
        if not isinstance(self.jaw, (int, float)) or not -5.0 <= float(self.jaw) <= MAX_OPENING:
            raise InputError(f"{where}: jaw opening {self.jaw!r}° is outside [-5, {MAX_OPENING:g}] degrees.")
        return self

    def arrays(self, muscle_names: list) -> tuple[np.ndarray, float, np.ndarray]:
        self.validate(muscle_names)
        c = np.array([float(self.muscles.get(n, 0.0)) for n in muscle_names])
        s = np.array([float(self.centres.get(n, 0.0)) for n in muscle_names])
        return c, float(self.jaw), s

    def overridden(self, muscles: dict | None = None, jaw: float | None = None,
                   centres: dict | None = None) -> Pose:
        """This pose with some values replaced (the --muscle and --jaw options)."""
        return Pose({**self.muscles, **(muscles or {})}, self.jaw if jaw is None else jaw,
                    {**self.centres, **(centres or {})}, self.name)


@dataclass
class Timeline:
    """Keyframes (time in s → Pose); ``sample(times)`` interpolates every control at once."""

    times: list
    poses: list

    def __post_init__(self):
        if not self.times or len(self.times) != len(self.poses):
            raise InputError("a timeline needs at least one keyframe, each with a time and a pose.")
        t = np.asarray(self.times, dtype=float)
        if not np.isfinite(t).all() or (np.diff(t) <= 0).any() or t[0] < 0:
            raise InputError(f"keyframe times {list(self.times)} must be ≥ 0 and strictly increasing.")

    def sample(self, times: np.ndarray, muscle_names: list):
        """(contraction (T, n), jaw (T,), shift (T, n)) at ``times``; held constant outside the keyframes."""
        arrays = [p.arrays(muscle_names) for p in self.poses]
        keys = np.asarray(self.times, dtype=float)
        t = np.clip(np.asarray(times, dtype=float), keys[0], keys[-1])
        out = []
        for k, (lo, hi) in enumerate(((0.0, 1.0), (-5.0, MAX_OPENING), (-1.0, 1.0))):
            values = np.array([a[k] for a in arrays], dtype=float)
            if len(keys) == 1:
                sampled = np.broadcast_to(values[0], (len(t),) + values.shape[1:]).copy()
            else:
                slopes = PchipInterpolator(keys, values, axis=0).derivative()(keys)
                slopes[[0, -1]] = 0.0                      # ease in and out of the first and last keyframe
                sampled = CubicHermiteSpline(keys, values, slopes, axis=0)(t)
            out.append(np.clip(sampled, lo, hi))
        return out[0], out[1], out[2]

    @staticmethod
    def expression(pose: Pose, seconds: float, onset: float | None = None) -> Timeline:
        """Neutral at 0, ``pose`` reached after ``onset`` (default: 0.3 s or a third of the run), then held."""
        onset = min(0.3, seconds / 3.0) if onset is None else onset
        if onset <= 0:
            return Timeline([0.0], [pose])
        return Timeline([0.0, float(onset)], [Pose(name="neutral"), pose])
