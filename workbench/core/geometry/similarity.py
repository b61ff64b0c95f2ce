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


def fit_batch_parts(parts):
    """:func:`fit_batch` over the concatenation of ``parts`` [(src, dst, w), …] without building it: each src
    or dst is (B, N, 3) or (N, 3) shared by every row (then products with it are matrix products), w is (B, N).

    Raw weighted moments instead of centred copies of (B, N, 3) arrays; src is first moved by a fixed point of
    its own (the first part's mean) so a scan far from its origin keeps its precision."""
    shift = np.asarray(parts[0][0], float).reshape(-1, 3).mean(0)
    wsum = sum(w.sum(1) for _, _, w in parts)
    wsum = np.maximum(wsum, 1e-12)
    m_s, m_d, m_sd, m_ss = 0.0, 0.0, 0.0, 0.0
    for src, dst, w in parts:                 # batched matrix products, not einsum: several times faster
        src = src - shift
        wr = w[:, None, :]
        if src.ndim == 2:
            m_s = m_s + w @ src
            m_ss = m_ss + w @ (src[:, 0] ** 2 + src[:, 1] ** 2 + src[:, 2] ** 2)
        else:
            m_s = m_s + np.matmul(wr, src)[:, 0]
            m_ss = m_ss + (w * (src[..., 0] ** 2 + src[..., 1] ** 2 + src[..., 2] ** 2)).sum(1)
        m_d = m_d + (w @ dst if dst.ndim == 2 else np.matmul(wr, dst)[:, 0])
        if src.ndim == 2 and dst.ndim == 3:
            m_sd = m_sd + np.matmul(np.transpose(dst * w[..., None], (0, 2, 1)), src)
        elif src.ndim == 3 and dst.ndim == 2:
            m_sd = m_sd + np.transpose(np.matmul(np.transpose(src * w[..., None], (0, 2, 1)), dst), (0, 2, 1))
        else:
            m_sd = m_sd + np.matmul(np.transpose(dst * w[..., None], (0, 2, 1)), src)
    mu_s, mu_d = m_s / wsum[:, None], m_d / wsum[:, None]
    cov = m_sd / wsum[:, None, None] - mu_d[:, :, None] * mu_s[:, None, :]
    u, sig, vt = np.linalg.svd(cov)
    d = np.ones_like(sig)
    d[:, 2] = np.sign(np.linalg.det(u @ vt))
    d[d == 0] = 1.0
    rot = u @ (d[..., None] * vt)
    var = m_ss / wsum - (mu_s * mu_s).sum(1)
    scale = (sig * d).sum(1) / np.maximum(var, 1e-12)
    t = mu_d - scale[:, None] * np.matmul(rot, mu_s[..., None])[..., 0]
    return scale, rot, t - scale[:, None] * (rot @ shift)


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
