"""Compiled leapfrog steps (numba), used when numba is installed: the same arithmetic as
``Simulator.forces`` + ``Simulator.step`` in one pass over the springs, without temporary arrays. The skin edges
and through-flap springs run as a two-particle loop (no sparse row indirection), skin bending as L then Lᵀ
(7 entries a row, instead of the 19 of LᵀL).

benchmarks/bench_simulation.py shows why: the numpy/scipy step is several times short of the 10x real-time
goal on one core, the compiled one is not. Without numba the numpy path runs (same results, slower).
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

try:
    from numba import njit
    HAVE_NUMBA = True
except ImportError:          # numba is optional: Simulator falls back to numpy/scipy
    HAVE_NUMBA = False


def _row(ip, ix, dv, x, r):
    """Row r of a CSR matrix times x (N, 3): three sums."""
    a0 = 0.0
    a1 = 0.0
    a2 = 0.0
    for p in range(ip[r], ip[r + 1]):
        j = ix[p]
        w = dv[p]
        a0 += w * x[j, 0]
        a1 += w * x[j, 1]
        a2 += w * x[j, 2]
    return a0, a1, a2


def _skull(x, v, anchor, normal, clearance, n_skin):
    """Skull non-penetration (``Simulator._constrain``)."""
    for i in range(n_skin):
        h = ((x[i, 0] - anchor[i, 0]) * normal[i, 0] + (x[i, 1] - anchor[i, 1]) * normal[i, 1]
             + (x[i, 2] - anchor[i, 2]) * normal[i, 2]) - clearance[i]
        if h < 0.0:
            vn = v[i, 0] * normal[i, 0] + v[i, 1] * normal[i, 1] + v[i, 2] * normal[i, 2]
            for c in range(3):
                x[i, c] -= h * normal[i, c]
                if vn < 0.0:
                    v[i, c] -= vn * normal[i, c]


def _steps(n, x, v, keep, gain, dt, ea, eb, ip1, ix1, dv1, c1, k1, kl, ip2, ix2, dv2, r2, ipl, ixl, dvl, kb, delta,
           anchor, normal, kv, depth0, clearance, kd, target, n_skin):
    N = x.shape[0]
    n_edge = ea.shape[0]
    f = np.empty_like(x)
    for _ in range(n):
        # zero-length springs with offsets: f = -(A x + r)
        for i in range(N):
            a0, a1, a2 = _row(ip2, ix2, dv2, x, i)
            f[i, 0] = -a0 - r2[i, 0]
            f[i, 1] = -a1 - r2[i, 1]
            f[i, 2] = -a2 - r2[i, 2]
        # skin edges and through-flap springs (two dynamic ends): f -= k (1 - L0/|d|) d, d = x_a - x_b
        for e in range(n_edge):
            a, b = ea[e], eb[e]
            d0 = x[a, 0] - x[b, 0]
            d1 = x[a, 1] - x[b, 1]
            d2 = x[a, 2] - x[b, 2]
            s = k1[e] - kl[e] / max(np.sqrt(d0 * d0 + d1 * d1 + d2 * d2), 1e-12)
            f[a, 0] -= s * d0
            f[a, 1] -= s * d1
            f[a, 2] -= s * d2
            f[b, 0] += s * d0
            f[b, 1] += s * d1
            f[b, 2] += s * d2
        # the other length springs (muscle axes, merged-muscle couplings): d = Dx x + c1, f -= Dxᵀ (k (1 - L0/|d|) d)
        for e in range(n_edge, ip1.shape[0] - 1):
            d0, d1, d2 = _row(ip1, ix1, dv1, x, e)
            d0 += c1[e, 0]
            d1 += c1[e, 1]
            d2 += c1[e, 2]
            s = k1[e] - kl[e] / max(np.sqrt(d0 * d0 + d1 * d1 + d2 * d2), 1e-12)
            for p in range(ip1[e], ip1[e + 1]):
                j = ix1[p]
                w = dv1[p] * s
                f[j, 0] -= w * d0
                f[j, 1] -= w * d1
                f[j, 2] -= w * d2
        # skin bending: u = L x - δ, f -= k_b Lᵀ u (row i of L scattered); volume springs along the normal
        for i in range(n_skin):
            u0, u1, u2 = _row(ipl, ixl, dvl, x, i)
            u0 = kb * (u0 - delta[i, 0])
            u1 = kb * (u1 - delta[i, 1])
            u2 = kb * (u2 - delta[i, 2])
            for p in range(ipl[i], ipl[i + 1]):
                j = ixl[p]
                w = dvl[p]
                f[j, 0] -= w * u0
                f[j, 1] -= w * u1
                f[j, 2] -= w * u2
            h = ((x[i, 0] - anchor[i, 0]) * normal[i, 0] + (x[i, 1] - anchor[i, 1]) * normal[i, 1]
                 + (x[i, 2] - anchor[i, 2]) * normal[i, 2])
            g = kv[i] * (h - depth0[i])
            f[i, 0] -= g * normal[i, 0]
            f[i, 1] -= g * normal[i, 1]
            f[i, 2] -= g * normal[i, 2]
        # damped leapfrog (muscle nodes: drive springs first)
        for i in range(N):
            if i >= n_skin:
                m = i - n_skin
                for c in range(3):
                    f[i, c] -= kd[m] * (x[i, c] - target[m, c])
            for c in range(3):
                v[i, c] = keep[i] * v[i, c] + gain[i] * f[i, c]
                x[i, c] += dt * v[i, c]
        # skull non-penetration
        _skull(x, v, anchor, normal, clearance, n_skin)


leapfrog_steps: Callable[..., None] | None   # the compiled _steps, None without numba
if HAVE_NUMBA:
    _row = njit(cache=True, fastmath=True, nogil=True, error_model="numpy")(_row)   # called from the kernel
    _skull = njit(cache=True, fastmath=True, nogil=True, error_model="numpy")(_skull)
    leapfrog_steps = njit(cache=True, fastmath=True, nogil=True, error_model="numpy")(_steps)
else:
    leapfrog_steps = None
AVAILABLE = leapfrog_steps is not None
