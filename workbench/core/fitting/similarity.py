"""Batched weighted similarity fits (Umeyama) and 4×4 helpers, for many alignment hypotheses at once."""
from __future__ import annotations

import numpy as np


def fit_batch(src: np.ndarray, dst: np.ndarray, w: np.ndarray):
    """Best x → s R x + t per batch row: src, dst (B, N, 3), weights w (B, N). Returns s (B,), R (B,3,3), t (B,3)."""
    wsum = np.maximum(w.sum(1), 1e-12)[:, None]
    mu_s = (w[..., None] * src).sum(1) / wsum
    mu_d = (w[..., None] * dst).sum(1) / wsum
    s0, d0 = src - mu_s[:, None], dst - mu_d[:, None]
    cov = np.matmul((d0 * w[..., None]).transpose(0, 2, 1), s0) / wsum[..., None]
    u, sig, vt = np.linalg.svd(cov)
    d = np.ones_like(sig)
    d[:, 2] = np.sign(np.linalg.det(u @ vt))
    d[d == 0] = 1.0
    rot = u @ (d[..., None] * vt)
    var = (w * (s0 ** 2).sum(-1)).sum(1) / wsum[:, 0]
    scale = (sig * d).sum(1) / np.maximum(var, 1e-12)
    t = mu_d - scale[:, None] * np.matmul(rot, mu_s[..., None])[..., 0]
    return scale, rot, t


def apply_batch(scale, rot, t, pts):
    """(B, N, 3) points moved by each row's similarity; pts is (N, 3) or (B, N, 3)."""
    return scale[:, None, None] * np.matmul(pts, rot.transpose(0, 2, 1)) + t[:, None]


def matrix(scale: float, rot: np.ndarray, t: np.ndarray) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = scale * rot
    m[:3, 3] = t
    return m


def apply(m: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return np.asarray(pts, float) @ m[:3, :3].T + m[:3, 3]


def scale_of(m: np.ndarray) -> float:
    return float(np.cbrt(abs(np.linalg.det(m[:3, :3]))))


class MatrixWarp:
    """A 4×4 similarity as a warp object (``transform``), so the head deformation code can take it."""

    def __init__(self, m: np.ndarray):
        self.matrix = np.asarray(m, float)

    def transform(self, points):
        return apply(self.matrix, points)

    __call__ = transform
