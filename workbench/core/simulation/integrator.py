"""Verlet leapfrog integration of the spring system with the skull constraint inside every step (paper §4.2)."""
from __future__ import annotations

import numpy as np

from workbench.core.errors import Cancelled, InputError
from workbench.core.simulation import kernels
from workbench.core.simulation.jaw import jaw_rotation, turn_vectors
from workbench.core.simulation.muscle_layer import MAX_ACTIVATION, TONE
from workbench.core.simulation.parameters import DEFAULT_DT
from workbench.core.simulation.tissue import SpringSystem, bending_targets


class Simulator:
    """Holds positions and half-step velocities; ``set_controls`` then ``step`` advances the face.

    Controls: per-muscle contraction in [0, 1] (scaled by the age strength factor), jaw opening in degrees,
    and the shift in [-1, 1] of each movable sphincter centre along its line (lip protrusion > 0).
    """

    def __init__(self, system: SpringSystem, dt: float | None = None, compiled: bool | None = None):
        self.system = system
        # The compiled kernel when numba is installed (same arithmetic, one pass); numpy/scipy otherwise.
        self.compiled = kernels.AVAILABLE if compiled is None else bool(compiled and kernels.AVAILABLE)
        limit = system.largest_stable_dt()
        if dt is None:
            dt = min(DEFAULT_DT, 0.9 * limit)
        dt = float(dt)
        if not np.isfinite(dt) or dt <= 0:
            raise InputError(f"time step {dt} s must be a positive number.")
        if dt > limit:
            raise InputError(f"time step {dt * 1000:.3g} ms is unstable for these stiffnesses and masses; "
                             f"the largest stable step is {limit * 1000:.3g} ms. Choose a smaller --dt.")
        self.dt = dt
        self.largest_stable_dt = limit
        self.x = system.rest.copy()
        self.v = np.zeros_like(self.x)
        self.time = 0.0
        n = len(system.layer.names)
        self.contraction = np.zeros(n)
        self.shift = np.zeros(n)
        self.jaw = 0.0
        self._linear = np.array([k == "linear" for k in system.layer.kinds])
        self._kl = system.k1 * system.len1
        self._damping = np.full((system.n_dyn, 1), system.params.damping)
        self._clearance = np.where(np.isfinite(system.clearance), system.clearance, -1e30)   # kernel: no inf
        # (dt, keep, gain) of the damped leapfrog, rebuilt when dt or damping change
        self._coeffs: tuple[float, np.ndarray, np.ndarray] | None = None
        self._since_check = 0
        self._apply()

    # -- controls --------------------------------------------------------------------------------
    def set_controls(self, contraction=None, jaw: float | None = None, shift=None):
        """Arrays in the order of ``system.layer.names`` (or dicts name → value); unchanged if None."""
        muscles = jaw_changed = False
        if contraction is not None:
            c = self._vector(contraction, "contraction", 0.0, 1.0)
            muscles |= not np.array_equal(c, self.contraction)
            self.contraction = c
        if shift is not None:
            s = self._vector(shift, "centre shift", -1.0, 1.0)
            muscles |= not np.array_equal(s, self.shift)
            self.shift = s
        if jaw is not None and float(jaw) != self.jaw:
            jaw_rotation(self.system.jaw_hinge, jaw)          # validates the angle
            self.jaw, jaw_changed = float(jaw), True
        if muscles or jaw_changed:
            self._apply(jaw=jaw_changed, muscles=muscles)

    def _vector(self, values, what, lo, hi) -> np.ndarray:
        layer = self.system.layer
        if isinstance(values, dict):
            out = np.zeros(len(layer.names))
            for name, value in values.items():
                out[layer.index(name)] = value
        else:
            out = np.asarray(values, dtype=float).reshape(-1)
            if len(out) != len(layer.names):
                raise InputError(f"{len(out)} {what} values given for {len(layer.names)} muscles.")
        bad = ~np.isfinite(out) | (out < lo) | (out > hi)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InputError(f"{what} of muscle {layer.names[i]!r} is {out[i]}; it must lie in [{lo}, {hi}].")
        return out

    def _apply(self, jaw: bool = True, muscles: bool = True):
        """Move the kinematic points for the current controls and cache the constant force terms."""
        if jaw:
            self._apply_jaw()
        if muscles or jaw:
            self._apply_muscles()

    def _apply_jaw(self):
        """Bone anchors, tether targets, mandible origins and attachment offsets turn with the mandible."""
        s = self.system
        self._rot, self._shift_t = rot, t = jaw_rotation(s.jaw_hinge, self.jaw)
        kin = s.kin_rest.copy()
        kin[s.kin_mandible] = kin[s.kin_mandible] @ rot.T + t      # bone points turn rigidly
        home = kin[s.home_slice]                                  # rest places blend (linear blend skinning)
        kin[s.home_slice] = home + s.home_weight[:, None] * (home @ (rot - np.eye(3)).T + t)
        off = s.off2.copy()
        off[s.off2_mandible] = off[s.off2_mandible] @ rot.T
        self._c1 = s.dk1 @ kin
        self._r2 = s.dx2.T @ (s.k2[:, None] * (s.dk2 @ kin - off))
        self._delta = bending_targets(s, self.jaw)
        # The tissue frame (bone anchor and normal of the volume springs and the skull constraint) of skin over
        # the mandible turns by the vertex's jaw share, like its rest place: turned rigidly while its neighbours
        # over the maxilla stay, the mouth-corner skin is torn between the two and folds.
        share = np.where(s.skin_on_mandible, s.home_weight, 0.0)
        rest_anchor = s.kin_rest[: s.n_skin]
        self._anchor = rest_anchor + share[:, None] * (kin[: s.n_skin] - rest_anchor)
        self._normal = turn_vectors(s.normal, s.jaw_hinge, self.jaw, share)
        self._kv = s.params.stiffness("volume_stiffness") * s.volume_on
        self._kv_vec = np.ascontiguousarray(self._kv, dtype=float)

    def _apply_muscles(self):
        """Drive targets, drive stiffness (activation) and the contracting axis rest lengths."""
        s, p, layer = self.system, self.system.params, self.system.layer
        effective = np.clip(self.contraction * p.strength_scale, 0.0, MAX_ACTIVATION)
        fraction = effective * np.where(self._linear, p.linear_shortening, p.sphincter_shortening)
        target = layer.targets(fraction, self.shift, effective)
        jaw_nodes = layer.node_mandible
        target[jaw_nodes] = target[jaw_nodes] @ self._rot.T + self._shift_t
        self._target = target
        self._kd = (p.stiffness("muscle_drive_stiffness") * (TONE + (1 - TONE) * effective))[layer.node_muscle, None]
        # Muscle nodes damped at a fixed fraction of critical for their current stiffness (muscle is viscous;
        # a relaxed muscle is soft, so its damping drops with it instead of making it crawl).
        stiff = s.node_stiffness + self._kd[:, 0]
        self._damping[s.n_skin:, 0] = p.muscle_damping_ratio * 2.0 * np.sqrt(stiff / s.mass[s.n_skin:])
        self._coeffs = None
        axis = s.axis_slice
        self._kl[axis] = s.k1[axis] * s.len1[axis] * (1.0 - np.clip(fraction[layer.axis_muscle], 0.0, 0.95))

    # -- dynamics --------------------------------------------------------------------------------
    def forces(self, x: np.ndarray) -> np.ndarray:
        s = self.system
        d = s.dx1 @ x
        d += self._c1
        length = _norm(d)
        scale = s.k1 - self._kl / np.maximum(length, 1e-12)          # k (1 - L0/L)
        d *= scale[:, None]
        f = s.dx1_t @ d
        f += s.a2 @ x
        f += self._r2
        np.negative(f, out=f)
        V = s.n_skin
        u = s.lap @ x[:V]                                             # skin bending: -k_b Lᵀ(L x - δ)
        u -= self._delta
        f[:V] -= s.bend_k * (s.lap_t @ u)
        depth = _dot(x[:V] - self._anchor, self._normal)              # volume springs along the normal
        f[:V] -= (self._kv * (depth - s.depth))[:, None] * self._normal
        f[V:] -= self._kd * (x[V:] - self._target)                     # muscle drive springs
        return f

    def step(self, n: int = 1, cancel=None):
        """Advance ``n`` leapfrog steps: v½ ← damped v½ + dt·F/m, x ← x + dt·v½, then the skull constraint."""
        s, dt = self.system, self.dt
        V = s.n_skin
        if self._coeffs is None or self._coeffs[0] != dt:
            c = self._damping * (dt / 2)                # damping taken semi-implicitly (stable for any c)
            self._coeffs = (dt, (1 - c) / (1 + c), (dt / (1 + c)) / s.mass[:, None])
        _, keep, gain = self._coeffs
        if self.compiled:
            return self._step_compiled(n, cancel)
        for i in range(n):
            self.v *= keep
            self.v += gain * self.forces(self.x)
            self.x += dt * self.v
            self._constrain(V)
            if cancel is not None and i % 256 == 0 and cancel():
                raise Cancelled("simulation cancelled; no output was written.")
        self.time += n * dt
        self._since_check += n
        if self._since_check >= 64:
            self._since_check = 0
            if not np.isfinite(self.x).all():
                raise InputError("the simulation diverged (NaN positions); lower the stiffness or the time step.")
        return self.x[:V]

    def _step_compiled(self, n: int, cancel):
        assert self._coeffs is not None, "step() sets the coefficients first"
        steps = kernels.leapfrog_steps
        assert steps is not None, "compiled is only set where numba is"
        s, (_, keep, gain) = self.system, self._coeffs
        V = s.n_skin
        clearance = self._clearance
        done = 0
        while done < n or (n == 0 and done == 0):                 # n == 0 only compiles the kernel
            chunk = min(256, n - done)
            steps(
                chunk, self.x, self.v, keep[:, 0], gain[:, 0], self.dt, s.edge_a, s.edge_b, s.dx1.indptr,
                s.dx1.indices, s.dx1.data, self._c1, s.k1, self._kl, s.a2.indptr, s.a2.indices, s.a2.data,
                self._r2, s.lap.indptr, s.lap.indices, s.lap.data, s.bend_k, self._delta, self._anchor,
                self._normal, self._kv_vec, s.depth, clearance, self._kd[:, 0], self._target, V)
            done += max(chunk, 1)
            if cancel is not None and cancel():
                raise Cancelled("simulation cancelled; no output was written.")
        self.time += n * self.dt
        if not np.isfinite(self.x).all():
            raise InputError("the simulation diverged (NaN positions); lower the stiffness or the time step.")
        return self.x[:V]

    def _constrain(self, V: int):
        """Skull non-penetration: project skin below its clearance back out and drop inward velocity."""
        x, v = self.x[:V], self.v[:V]
        depth = _dot(x - self._anchor, self._normal) - self.system.clearance
        inside = np.flatnonzero(depth < 0)
        if len(inside):
            n = self._normal[inside]
            x[inside] -= depth[inside, None] * n
            vn = np.einsum("ij,ij->i", v[inside], n)
            v[inside] -= np.minimum(vn, 0.0)[:, None] * n

    @property
    def skin(self) -> np.ndarray:
        return self.x[: self.system.n_skin]

    def kinetic_energy(self) -> float:
        return 0.5 * float((self.system.mass[:, None] * self.v ** 2).sum())


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot products of (n, 3) arrays (column arithmetic beats einsum on 3-wide rows)."""
    return a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1] + a[:, 2] * b[:, 2]


def _norm(a: np.ndarray) -> np.ndarray:
    return np.sqrt(_dot(a, a))
