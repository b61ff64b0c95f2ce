"""Run a timeline on a head: frames of deformed skin at a chosen frame rate (the simulation's output)."""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from workbench.core.errors import Cancelled, InputError
from workbench.core.model.parts import JAW_PARTS
from workbench.core.simulation.integrator import Simulator
from workbench.core.simulation.jaw import jaw_rotation
from workbench.core.simulation.keyframes import Timeline
from workbench.core.simulation.parameters import TissueParameters, parameters_for_head
from workbench.core.simulation.tissue import build_system

CONTROL_INTERVAL = 0.004    # s: controls are re-sampled from the keyframes at 250 Hz (or every step)


@dataclass
class Animation:
    """``skin[k]`` is the skin (V, 3) at ``times[k]``, in the head's vertex order; frame 0 is the rest state."""

    times: np.ndarray            # (F,)
    skin: np.ndarray             # (F, V, 3)
    contraction: np.ndarray      # (F, n_muscles)
    jaw: np.ndarray              # (F,)
    muscle_names: list
    dt: float
    largest_stable_dt: float
    step_seconds: float = 0.0    # wall-clock time spent integrating (set-up excluded)

    def head_at(self, head, frame: int = -1):
        """The head with frame ``frame``'s skin and the mandible, lower teeth and tongue turned by the jaw."""
        out = head.with_skin_vertices(self.skin[frame])
        rot, t = jaw_rotation(head.jaw_hinge, float(self.jaw[frame]))
        for part in JAW_PARTS:
            mesh = head.part(part)
            if mesh.n_vertices:
                setattr(out, part, mesh.with_vertices(mesh.vertices @ rot.T + t))
        return out


def frame_times(seconds: float, fps: float) -> np.ndarray:
    if not np.isfinite(seconds) or seconds <= 0 or seconds > 600:
        raise InputError(f"--seconds {seconds} must be a simulated time in (0, 600] s.")
    if not np.isfinite(fps) or not 1 <= fps <= 240:
        raise InputError(f"--fps {fps} must lie in [1, 240].")
    n = max(1, int(round(seconds * fps)))
    return np.linspace(0.0, n / fps, n + 1)


def simulate(head, timeline: Timeline, seconds: float = 1.0, fps: float = 30.0, dt: float | None = None,
             params: TissueParameters | None = None, progress=None, cancel=None) -> Animation:
    """Integrate ``timeline`` on ``head`` for ``seconds`` of simulated time and keep a frame every 1/fps s.

    ``params`` default to the head's age-scaled defaults. The step is ``dt`` (default 8 ms), shortened so a
    whole number of steps fits a frame; a ``dt`` beyond the stability limit is refused.
    """
    times = frame_times(float(seconds), float(fps))
    system = build_system(head, params or parameters_for_head(head))
    sim = Simulator(system, dt)                                   # validates dt against the stable limit
    names = system.layer.names
    timeline.sample(times[:1], names)                             # validates names and values up front
    frame_dt = times[1] - times[0] if len(times) > 1 else float(seconds)
    steps_per_frame = max(1, int(np.ceil(frame_dt / sim.dt - 1e-9)))
    sim.dt = frame_dt / steps_per_frame                          # a whole number of steps per frame
    every = max(1, int(round(CONTROL_INTERVAL / sim.dt)))        # steps between control updates
    n_steps = (len(times) - 1) * steps_per_frame
    ticks = np.arange(0, n_steps, every)
    contraction, jaw, shift = timeline.sample((ticks + 0.5 * every) * sim.dt, names)
    frames = np.empty((len(times), system.n_skin, 3))
    frames[0] = sim.skin
    c0, j0, _ = timeline.sample(times[:1], names)
    rec_c, rec_j = [c0[0]], [j0[0]]
    sim.step(0)                                                  # compiles the kernel outside the timing
    clock = time.perf_counter()
    for k, start in enumerate(ticks.tolist()):               # Python ints for range()
        if cancel is not None and cancel():
            raise Cancelled("simulation cancelled; no output was written.")
        sim.set_controls(contraction[k], float(jaw[k]), shift[k])
        stop = min(start + every, n_steps)
        for step in range(start, stop):
            sim.step(1)
            if (step + 1) % steps_per_frame == 0:
                f = (step + 1) // steps_per_frame
                frames[f] = sim.skin
                rec_c.append(sim.contraction.copy()); rec_j.append(sim.jaw)
                if progress is not None:
                    progress(f / (len(times) - 1), f"simulated {times[f]:.2f} of {times[-1]:.2f} s")
    if not np.isfinite(frames).all():
        raise InputError("the simulation diverged (NaN positions); lower the stiffness or the time step.")
    return Animation(times, frames, np.array(rec_c), np.array(rec_j), names, sim.dt, sim.largest_stable_dt,
                     time.perf_counter() - clock)
