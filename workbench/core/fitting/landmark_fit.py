"""Joint refinement of predicted landmarks: the thin-plate spline they define is fitted to the scan as a whole.

A TPS image of the reference skin is linear in the landmark targets (X = M·Y for fixed sources), so moving every
unplaced landmark at once to lay the warped skin onto the scan is a small linear least-squares problem per ICP
step (3 × 60 unknowns): point-to-plane pulls both ways (skin → scan where the scan has data, scan → skin so a
feature on the scan draws its counterpart), a little point-to-point pull for the tangential part, and the
spline's bending energy against a warp that folds or wanders where there is no data. Placed landmarks stay put.
Unlike a per-landmark patch match, a landmark 5-8 mm off along a lip or lid is moved by the whole face's shape.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.distance import cdist

from workbench.core.fitting.surface import Surface
from workbench.core.geometry.mesh import Mesh, barycentric_of

COS_AGREE = np.cos(np.radians(45.0))   # a pair counts only where the normals agree this well
# ICP levels: (pair distance bound mm, bending weight, steps); stiff and far-reaching first, then closer and softer
LEVELS = ((8.0, 30.0, 5), (4.0, 8.0, 5), (2.5, 3.0, 5), (1.5, 1.0, 5))
POINT_WEIGHT = 0.5                      # point-to-point share: the tangential pull where the surface is curved
ANCHOR = 1e-3                           # pull of every landmark towards its start (keeps no-data ones in place)
SCAN_SAMPLES = 3000
SKIN_ROWS = 2000
REG_SCALE = 1e-2                        # bending and anchor weight against the mean squared data residual


@dataclass
class LandmarkFit:
    targets: np.ndarray        # (n, 3) TPS targets (working frame)
    positions: np.ndarray      # (n, 3) the landmarks' warped positions (before snapping)
    moved_mm: np.ndarray       # (n,) how far each landmark moved from its start
    steps: int
    skin: np.ndarray           # (V, 3) the reference skin through the fitted spline


def tps_operator(source: np.ndarray, points: np.ndarray, smoothing: float = 0.0):
    """(M, B): the TPS image of ``points`` is M @ targets; its bending energy is Σ_d Y[:, d]ᵀ B Y[:, d]."""
    c = source.mean(0)
    p, q = source - c, points - c
    n = len(p)
    k = cdist(p, p)
    a = np.zeros((n + 4, n + 4))
    a[:n, :n] = k - smoothing * np.eye(n)
    a[:n, n:n + 3], a[:n, n + 3] = p, 1.0
    a[n:, :n] = a[:n, n:].T
    per_target = np.linalg.solve(a, np.vstack([np.eye(n), np.zeros((4, n))]))   # (n+4, n) coefficients per unit
    m = np.hstack([cdist(q, p), q, np.ones((len(q), 1))]) @ per_target
    w = per_target[:n]
    return m, -w.T @ k @ w              # φ = r is conditionally negative definite: −cᵀKc ≥ 0


def _rows(n_dir: np.ndarray, m_rows: np.ndarray) -> np.ndarray:
    """Point-to-plane rows over vec(Y) = [Y_x; Y_y; Y_z]: n · (M_i Y)."""
    return np.hstack([n_dir[:, :1] * m_rows, n_dir[:, 1:2] * m_rows, n_dir[:, 2:] * m_rows])


def _robust(d: np.ndarray, bound: float) -> np.ndarray:
    return 1.0 / (1.0 + (d / (0.5 * bound)) ** 2)


def fit_landmarks(reference_skin: Mesh, ref_pos: np.ndarray, start: np.ndarray, scan: Surface,
                  fixed: np.ndarray | None = None, samples: tuple | None = None, levels=LEVELS) -> LandmarkFit:
    """Move the unplaced landmark targets so that the TPS image of the reference skin fits ``scan``.

    ``start``: (n, 3) targets to begin from (placed landmarks included); ``fixed``: (n,) bool, targets kept.
    ``samples``: (points, normals) of the scan for the scan → skin pulls (drawn here when None).
    """
    n = len(ref_pos)
    fixed = np.zeros(n, bool) if fixed is None else np.asarray(fixed, bool)
    m_skin, bend = tps_operator(ref_pos, reference_skin.vertices)
    m_lm = tps_operator(ref_pos, ref_pos)[0]
    if samples is None:
        pts, faces = scan.sample(SCAN_SAMPLES, seed=3)
        samples = (pts, scan.normals[faces])
    spts, snrm = samples
    keep = ~scan.border[scan.closest(spts)[1]]
    spts, snrm = spts[keep], snrm[keep]
    every = max(1, len(reference_skin.vertices) // SKIN_ROWS)   # a subset of skin vertices pulls (speed)
    rows = np.arange(0, len(reference_skin.vertices), every)
    m_rows = m_skin[rows]
    cols = np.concatenate([np.flatnonzero(~fixed) + d * n for d in range(3)])   # unknowns in vec(Y)
    kept = np.setdiff1d(np.arange(3 * n), cols)                                 # placed: known
    y = start.astype(float).copy()
    reg = np.kron(np.eye(3), bend) + ANCHOR * np.eye(3 * n)
    steps = 0
    skin_surface = Surface(reference_skin)          # its border, carried to every moved skin
    for bound, alpha, count in levels:
        for _ in range(count):
            x = m_skin @ y
            surf = skin_surface.moved(x)
            vn = surf.mesh.vertex_normals()[rows]
            q, face, d = scan.closest_within(x[rows], bound)   # pairs beyond the bound are dropped below
            nq = scan.normals[face]
            ok = (d <= bound) & ((nq * vn).sum(1) >= COS_AGREE) & ~scan.border[face]
            cp, sface, d2 = surf.closest(spts)
            ok2 = (d2 <= bound) & ((surf.normals[sface] * snrm).sum(1) >= COS_AGREE) & ~surf.border[sface]
            tri = reference_skin.faces[sface[ok2]]
            bary = barycentric_of(x[tri], cp[ok2])
            m_cp = np.einsum("kj,kjn->kn", bary, m_skin[tri])
            a = np.vstack([_rows(nq[ok], m_rows[ok]), _rows(snrm[ok2], m_cp)])
            b = np.concatenate([(nq[ok] * q[ok]).sum(1), (snrm[ok2] * spts[ok2]).sum(1)])
            w = np.concatenate([_robust(d[ok], bound), _robust(d2[ok2], bound)])
            scale = 1.0 / max(w.sum(), 1.0)
            root = np.sqrt(w * scale)
            aw = a * root[:, None]
            h = aw.T @ aw                  # Aᵀ W A as a product of one array with itself: BLAS syrk, half the work
            g = aw.T @ (b * root)
            # point-to-point (skin → scan), the same for each coordinate
            rp = np.sqrt(POINT_WEIGHT * _robust(d[ok], bound) * scale)
            mpw = m_rows[ok] * rp[:, None]
            h += np.kron(np.eye(3), mpw.T @ mpw)
            g += (mpw.T @ (q[ok] * rp[:, None])).T.reshape(-1)
            h += alpha * REG_SCALE * reg                # the correction to the start is smooth and small
            g += alpha * REG_SCALE * reg @ start.T.reshape(-1)
            vec = y.T.reshape(-1).copy()
            rhs = g[cols] - h[np.ix_(cols, kept)] @ vec[kept]
            vec[cols] = np.linalg.solve(h[np.ix_(cols, cols)], rhs)
            y_new = vec.reshape(3, n).T
            steps += 1
            moved = np.abs(y_new - y).max()
            y = y_new
            if moved < 0.01:
                break
    pos = m_lm @ y
    return LandmarkFit(y, pos, np.linalg.norm(pos - m_lm @ start, axis=1), steps, m_skin @ y)
