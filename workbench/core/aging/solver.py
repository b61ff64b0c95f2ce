"""New landmark positions from target distances (paper §7.2–7.3): per-axis sparse systems solved by clamped SVD.

Per axis a, unknowns are the landmark coordinates q_a (n) and one weight λᵢ per soft pair:
    hard rows   w_h (q_j − q_k) = w_h d           (axis distances; Euclidean ones split along their direction)
    soft rows       (q_j − q_k) − λᵢ d̃ᵢ = 0       (nearest pairs, d̃ᵢ the current difference)
    scale rows  w_λ λᵢ = w_λ s                     (λ pulled to the global scale of the head)
    gauge row   w_h mean(q_anchor) = its current value
    midline     w_h q_x,i = c_x + s (p_x,i − c_x)    (midline landmarks stay on the mid-sagittal plane)
Euclidean constraints are split along their current direction and circumferences along their tangents, and
re-solved until the hard constraints are met (at least three passes). A circumference is linear in the landmarks
through the warp:
the TPS that will move the head moves the section's points as a fixed linear combination of the landmarks.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.spatial import ConvexHull, cKDTree
from threadpoolctl import ThreadpoolController

from workbench.core.errors import InputError

HARD_WEIGHT = 1.0e3      # hard rows outweigh a soft row by this factor (paper: by the units of d vs s)
SCALE_WEIGHT = 10.0      # mm: below this span a soft pair acts on absolute, above on relative differences
CONDITION = 1.0e8        # singular values are clamped to σ_max / CONDITION before back-substitution
MIN_ITERATIONS = 3       # the paper's "three iterations suffice", kept as the floor
_THREADS = ThreadpoolController()   # found once: building a threadpool_limits costs ~10 ms of library scans
MAX_ITERATIONS = 6        # per-axis passes; what they leave is polished (see polish_landmarks)
POLISH_MISS_MM = 2e-3    # the polish stops when every hard constraint is met this closely ...
POLISH_GAIN = 1e-3       # ... and a step lowers the objective by less than this fraction
TOLERANCE_MM = 1e-3      # mm: stop when every hard constraint is met this closely


@dataclass
class Constraint:
    """A hard target: ``kind`` x|y|z|euclidean between landmarks j and k (indices), or a circumference."""

    id: str
    kind: str
    j: int
    k: int
    target: float
    # circumference only: the section's points on the source head as rows of the TPS weight matrix (m, n)
    section_weights: np.ndarray | None = None
    normal: np.ndarray | None = None
    order: np.ndarray | None = None     # the section's hull vertices in tape order, kept through the solve

    def section(self) -> tuple[np.ndarray, np.ndarray]:
        """(section_weights (m, n), normal (3,)) of a circumference constraint."""
        assert self.section_weights is not None and self.normal is not None, f"{self.id}: no section"
        return self.section_weights, self.normal


@dataclass
class Solution:
    positions: np.ndarray                   # (n, 3)
    iterations: int
    achieved: dict = field(default_factory=dict)    # constraint id -> achieved value (mm)
    condition: float = 0.0                  # condition number of the last axis system before clamping


def tps_weights(source: np.ndarray, points: np.ndarray) -> np.ndarray:
    """W (m, n) with ThinPlateSpline(source, target).transform(points) == W @ target for every target."""
    from scipy.spatial.distance import cdist

    n = len(source)
    centre = source.mean(axis=0)
    p = source - centre
    a = np.zeros((n + 4, n + 4))
    a[:n, :n] = cdist(p, p)
    a[:n, n:n + 3] = p
    a[:n, n + 3] = 1.0
    a[n:, :n] = a[:n, n:].T
    q = np.asarray(points, float) - centre
    basis = np.hstack([cdist(q, p), q, np.ones((len(q), 1))])
    return np.linalg.solve(a.T, basis.T).T[:, :n]   # basis @ A⁻¹, restricted to the target rows


def soft_pairs(points: np.ndarray, k: int = 5, anchor=None) -> np.ndarray:
    """Unique (j, k) pairs of each landmark with its k nearest neighbours, and with each anchor landmark.

    Nearest pairs alone leave the head's layout floppy: a face that shrinks more than the cranium drags the
    forehead, and the whole cranium behind it, backwards. Pairs to the anchor (the ear canals) keep every
    landmark's place relative to the ear scaling with the head, as a soft constraint like the others."""
    _, idx = cKDTree(points).query(points, k=min(k + 1, len(points)))
    pairs = [np.column_stack([np.repeat(np.arange(len(points)), idx.shape[1] - 1), idx[:, 1:].ravel()])]
    for a in ([] if anchor is None else np.atleast_1d(anchor)):
        pairs.append(np.column_stack([np.full(len(points), a), np.arange(len(points))]))
    joined = np.sort(np.vstack(pairs), 1)
    return np.unique(joined[joined[:, 0] != joined[:, 1]], axis=0)


def clamped_pinv(a, condition: float = CONDITION):
    """Pseudo-inverse by SVD with the small singular values raised to σ_max / condition (paper §7.2), and
    the condition number before clamping."""
    dense = a.toarray() if sp.issparse(a) else np.asarray(a)
    u, s, vt = np.linalg.svd(dense, full_matrices=False)
    floor = s[0] / condition
    return (vt.T / np.maximum(s, floor)) @ u.T, float(s[0] / max(s[-1], 1e-300))


def circumference_of(points: np.ndarray, normal: np.ndarray, order: np.ndarray | None = None):
    """Convex-hull perimeter of section points, with the hull's vertex order (in the plane ⟂ normal).
    Given ``order``, the perimeter of that polygon (smooth in the points, for the Newton steps)."""
    if order is not None:
        loop = points[order]
        return float(np.linalg.norm(np.roll(loop, -1, axis=0) - loop, axis=1).sum()), order
    u = np.cross(normal, [1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.cross(normal, [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    order = ConvexHull(np.column_stack([points @ u, points @ v])).vertices
    loop = points[order]
    return float(np.linalg.norm(np.roll(loop, -1, axis=0) - loop, axis=1).sum()), order


def _rows(c: Constraint, p: np.ndarray, n: int) -> list[tuple[int, np.ndarray]]:
    """(axis, coefficients over q_a (n,)) of the constraint's rows; fixed for the whole solve."""
    if c.kind in ("x", "y", "z", "euclidean"):
        coef = np.zeros(n)
        coef[c.j], coef[c.k] = 1.0, -1.0
        return [("xyz".index(c.kind), coef)] if c.kind != "euclidean" else [(a, coef) for a in range(3)]
    # circumference: perimeter = Σ tangentₖ · (segment k), each segment a fixed combination of the landmarks
    weights, normal = c.section()
    pts = weights @ p
    order = circumference_of(pts, normal, c.order)[1]
    w = weights[order]
    step = np.roll(pts[order], -1, axis=0) - pts[order]
    tangent = step / np.maximum(np.linalg.norm(step, axis=1, keepdims=True), 1e-12)
    dw = np.roll(w, -1, axis=0) - w
    return [(a, tangent[:, a] @ dw) for a in range(3)]


def measure_constraint(c: Constraint, q: np.ndarray, order=None) -> float:
    if c.kind in ("x", "y", "z"):
        axis = "xyz".index(c.kind)
        return float(abs(q[c.j, axis] - q[c.k, axis]))
    if c.kind == "euclidean":
        return float(np.linalg.norm(q[c.j] - q[c.k]))
    weights, normal = c.section()
    return circumference_of(weights @ q, normal, c.order if order is None else order)[0]


class _Passes:
    """The hard rows' right-hand sides and the constraints' values, vectorised over the constraints."""

    def __init__(self, constraints, rows, p):
        self.c = constraints
        self.j = np.array([c.j for c in constraints], np.int64)
        self.k = np.array([c.k for c in constraints], np.int64)
        kind = [c.kind for c in constraints]
        self.axis_of = np.array(["xyz".index(t) if t in "xyz" else 0 for t in kind], np.int64)
        self.is_axis = np.array([t in ("x", "y", "z") for t in kind], bool)
        self.is_euc = np.array([t == "euclidean" for t in kind], bool)
        self.circ = [i for i, t in enumerate(kind) if t == "circumference"]
        diff = p[self.j] - p[self.k]
        self.sign = np.where(diff[np.arange(len(kind)), self.axis_of] >= 0, 1.0, -1.0)
        share = np.zeros((len(kind), 3))          # each axis's part of the source perimeter
        for i in self.circ:
            for a, coef in rows[i]:
                share[i, a] = coef @ p[:, a]
            share[i] /= share[i].sum()
        self.share = share
        # Row order per axis, as _axis_system stacks them: the constraint behind each row.
        self.row_of = [np.array([i for i, r in enumerate(rows) for a, _ in r if a == axis], np.int64)
                       for axis in range(3)]

    def directions(self, q):
        d = q[self.j] - q[self.k]
        return d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)

    def rhs(self, axis, effective, u):
        ci = self.row_of[axis]
        value = np.where(self.is_euc[ci], u[ci, axis], np.where(self.is_axis[ci], self.sign[ci],
                                                                self.share[ci, axis]))
        return effective[ci] * value

    def measure(self, q):
        d = q[self.j] - q[self.k]
        out = np.where(self.is_euc, np.linalg.norm(d, axis=1), np.abs(d[np.arange(len(d)), self.axis_of]))
        for i in self.circ:
            out[i] = measure_constraint(self.c[i], q)
        return out


def solve_landmarks(points: np.ndarray, constraints: list[Constraint], scale: float, anchor=None, midline=None,
                    pairs: np.ndarray | None = None, condition: float | None = None,
                    hard_weight: float | None = None, scale_weight: float | None = None,
                    dense_lstsq: bool = False, polish: bool = True, explicit_lambda: bool = False,
                    start: np.ndarray | None = None) -> Solution:
    """New positions (n, 3) meeting ``constraints``, other near distances scaled by about ``scale``.

    The three axis matrices do not change between passes (only right-hand sides do), so each is decomposed
    once. ``points`` is the rest shape the soft rows keep (scaled by ``scale``); the passes start from
    ``start`` (default: the rest shape). Each hard constraint carries an effective length that is corrected by its
    remaining error after
    every pass (the re-projection of §7.3 with the miss fed back), so conflicting directions of Euclidean
    constraints settle in a few passes instead of creeping.
    """
    p = np.asarray(points, float)
    n = len(p)
    condition = CONDITION if condition is None else condition
    hard_weight = HARD_WEIGHT if hard_weight is None else hard_weight
    scale_weight = SCALE_WEIGHT if scale_weight is None else scale_weight
    if not np.isfinite(scale) or scale <= 0:
        raise InputError(f"the global scale factor must be positive; got {scale}.")
    anchor = np.arange(n) if anchor is None else np.asarray(anchor)
    pairs = soft_pairs(p, anchor=anchor) if pairs is None else pairs
    midline = np.zeros(0, np.int64) if midline is None else np.asarray(midline, np.int64)
    rows = [_rows(c, p, n) for c in constraints]
    # soft pairs already tied by a hard row stay out (paper §7.2)
    tied: dict[int, set[tuple[int, int]]] = {a: set() for a in range(3)}
    for c in constraints:
        if c.kind != "circumference":
            for a in (range(3) if c.kind == "euclidean" else ["xyz".index(c.kind)]):
                tied[a].add((min(c.j, c.k), max(c.j, c.k)))
    solvers, cond = [], 0.0
    with _THREADS.limit(limits=1):   # small dense systems: BLAS threads only fight over the cores
        for axis in range(3):
            a, b_soft = _axis_system(p, axis, pairs, tied[axis], rows, anchor, midline, scale, hard_weight,
                                     scale_weight, explicit_lambda)
            if dense_lstsq:
                solvers.append((a.toarray(), b_soft, None))
            else:
                pinv, cond = clamped_pinv(a, condition)
                solvers.append((None, b_soft, pinv))
        target = np.array([c.target for c in constraints], float)
        passes = _Passes(constraints, rows, p)
        effective = target.copy()
        q = p.copy() if start is None else np.asarray(start, float).copy()
        it = 0
        for it in range(1, MAX_ITERATIONS + 1):
            u = passes.directions(q)
            new = np.empty_like(q)
            for axis, (dense, b_soft, pinv) in enumerate(solvers):
                b = np.concatenate([passes.rhs(axis, effective, u) * hard_weight, b_soft])
                x = np.linalg.lstsq(dense, b, rcond=None)[0] if dense is not None else pinv @ b
                new[:, axis] = x[:n]
            q = new
            miss = target - passes.measure(q)
            if it >= MIN_ITERATIONS and (len(miss) == 0 or np.abs(miss).max() < TOLERANCE_MM):
                break
            # Feed the miss back, bounded so a contradictory set cannot wind up without limit.
            effective = np.clip(effective + miss, 0.5 * target, 2.0 * target)
    miss = target - passes.measure(q)
    n_passes = it
    if polish and len(miss) and np.abs(miss).max() >= TOLERANCE_MM:
        q, extra = polish_landmarks(p, q, constraints, pairs, anchor, midline, scale, hard_weight, scale_weight)
        n_passes += extra
    return Solution(q, n_passes, {c.id: measure_constraint(c, q) for c in constraints}, cond)


def polish_landmarks(p, q0, constraints, pairs, anchor, midline, scale, hard_weight, scale_weight,
                     steps: int = 12):
    """Finish the per-axis passes with Gauss–Newton on the same objective, all axes at once, λ eliminated:
    soft, gauge and midline rows are linear (their normal matrix is formed once), the hard rows are
    re-linearised each step. The soft rows make the normal matrix definite, so nearly dependent hard rows (a
    straight en–ex chain, a flat nose triangle) neither stall the step nor let the face buckle sideways.

    Where split directions make the per-axis passes creep, this lands on the hard targets; and it minimises
    the soft energy on them, so the result hardly depends on where the passes started (5 → 20 → 5 returns)."""
    n = len(p)
    static, b_static = _static_rows(p, pairs, anchor, midline, scale, hard_weight, scale_weight)
    sts, stb = static.T @ static, static.T @ b_static
    target = np.array([c.target for c in constraints])
    w2 = hard_weight ** 2

    def objective(q):
        r = _values(constraints, q) - target
        return float(w2 * r @ r + np.sum((static @ q.ravel() - b_static) ** 2))

    q = q0.copy()
    done = 0
    with _THREADS.limit(limits=1):
        f = objective(q)
        for done in range(1, steps + 1):  # noqa: B007 (returned: the passes run)
            jac = _hard_jacobian(constraints, q, n)
            r_hard = _values(constraints, q) - target
            step = np.linalg.solve(sts + w2 * (jac.T @ jac), stb - sts @ q.ravel() - w2 * (jac.T @ r_hard))
            step = step.reshape(n, 3)
            for _ in range(10):              # back off where the linearisation overshoots
                f_new = objective(q + step)
                if f_new <= f:
                    break
                step *= 0.5
            else:
                break
            q, f, gain = q + step, f_new, (f - f_new) / max(f, 1e-300)
            if np.abs(_values(constraints, q) - target).max() < POLISH_MISS_MM and gain < POLISH_GAIN:
                break
    return q, done


def _values(constraints, q) -> np.ndarray:
    return np.array([measure_constraint(c, q) for c in constraints])


def _midline_x(p, anchor, midline, scale):
    """Where the midline landmarks' x must be: scaled about the anchor's x."""
    c = p[anchor, 0].mean()
    return c + scale * (p[midline, 0] - c)


def _static_rows(p, pairs, anchor, midline, scale, hard_weight, scale_weight):
    """Soft rows (Eq. (2) minimised over λ: weight w_λ/√(w_λ² + d̃²)), gauge and midline rows over q.ravel()."""
    n, m = len(p), len(pairs)
    j, k = pairs[:, 0], pairs[:, 1]
    d_soft = p[j] - p[k]
    w_soft = scale_weight / np.sqrt(scale_weight ** 2 + d_soft ** 2)
    rows = 3 * np.arange(m)[:, None] + np.arange(3)[None]
    static = np.zeros((3 * m + 3, 3 * n))
    static[rows, 3 * j[:, None] + np.arange(3)[None]] += w_soft
    static[rows, 3 * k[:, None] + np.arange(3)[None]] -= w_soft
    for a in range(3):
        static[3 * m + a, 3 * anchor + a] = hard_weight / len(anchor)
    mid = np.zeros((len(midline), 3 * n))
    mid[np.arange(len(midline)), 3 * midline] = hard_weight
    b = np.concatenate([(w_soft * scale * d_soft).ravel(), hard_weight * p[anchor].mean(0),
                        hard_weight * _midline_x(p, anchor, midline, scale)])
    return np.vstack([static, mid]), b


def _hard_jacobian(constraints, q, n) -> np.ndarray:
    """∂(constraint value)/∂q.ravel(), one row per constraint."""
    jac = np.zeros((len(constraints), 3 * n))
    for r, c in enumerate(constraints):
        if c.kind == "euclidean":
            u = (q[c.j] - q[c.k]) / max(np.linalg.norm(q[c.j] - q[c.k]), 1e-9)
            jac[r, 3 * c.j:3 * c.j + 3] += u
            jac[r, 3 * c.k:3 * c.k + 3] -= u
        elif c.kind in ("x", "y", "z"):
            a = "xyz".index(c.kind)
            sign = 1.0 if q[c.j, a] - q[c.k, a] >= 0 else -1.0
            jac[r, 3 * c.j + a] += sign
            jac[r, 3 * c.k + a] -= sign
        else:
            for a, coef in _rows(c, q, n):
                jac[r, a::3] = coef
    return jac


def _axis_system(p, axis, pairs, tied, rows, anchor, midline, scale, hard_weight, scale_weight,
                 explicit_lambda=True):
    """The matrix (A D̃; 0 I) of Eq. (2) for one axis and the right-hand side of its soft and gauge rows.

    With ``explicit_lambda=False`` the λᵢ are eliminated in closed form (each soft row and its scale row
    minimised over λᵢ leave one row of weight w_λ/√(w_λ² + d̃ᵢ²)): the same minimiser, a 5× smaller SVD.
    """
    n = len(p)
    codes = np.array([j * n + k for j, k in tied], np.int64)
    keep = ~np.isin(pairs[:, 0] * n + pairs[:, 1], codes)
    sp_pairs = pairs[keep]
    m = len(sp_pairs)
    hard = np.array([coef for c_rows in rows for a, coef in c_rows if a == axis]).reshape(-1, n) * hard_weight
    r = np.arange(m)
    d_soft = p[sp_pairs[:, 0], axis] - p[sp_pairs[:, 1], axis]
    gauge = np.zeros((1 + (len(midline) if axis == 0 else 0), n))
    gauge[0, anchor] = hard_weight / len(anchor)
    b_gauge = [hard_weight * p[anchor, axis].mean()]
    if axis == 0:
        gauge[1 + np.arange(len(midline)), midline] = hard_weight
        b_gauge += list(hard_weight * _midline_x(p, anchor, midline, scale))
    if not explicit_lambda:
        w = scale_weight / np.sqrt(scale_weight ** 2 + d_soft ** 2)
        a_soft = sp.csr_matrix((np.concatenate([w, -w]), (np.concatenate([r, r]),
                                np.concatenate([sp_pairs[:, 0], sp_pairs[:, 1]]))), shape=(m, n))
        a = sp.vstack([sp.csr_matrix(hard), a_soft, sp.csr_matrix(gauge)]).tocsr()
        return a, np.concatenate([w * scale * d_soft, b_gauge])
    a_soft = sp.csr_matrix((np.concatenate([np.ones(m), -np.ones(m), -d_soft]),
                            (np.concatenate([r, r, r]), np.concatenate([sp_pairs[:, 0], sp_pairs[:, 1], n + r]))),
                           shape=(m, n + m))
    a_scale = sp.hstack([sp.csr_matrix((m, n)), sp.identity(m, format="csr") * scale_weight])
    a = sp.vstack([sp.hstack([sp.csr_matrix(hard), sp.csr_matrix((len(hard), m))]), a_soft, a_scale,
                   sp.csr_matrix(np.hstack([gauge, np.zeros((len(gauge), m))]))]).tocsr()
    return a, np.concatenate([np.zeros(m), np.full(m, scale * scale_weight), b_gauge])
