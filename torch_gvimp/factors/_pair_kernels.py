"""Compiled CPU kernels (numba) for the self-collision factor's sphere pairs (imported on first use).

The same quantities as the torch path of :mod:`torch_gvimp.factors.self_collision`, per state m
and pair p = (i, j): δ = c_i − c_j, ‖δ‖ = √max(δᵀδ, tiny) (the torch path's clamp), and with the
Jacobian u = δ / ‖δ‖ (0 where δᵀδ ≤ tiny) and ∂‖δ‖/∂q = uᵀ (∂c_i/∂q − ∂c_j/∂q). The torch path
forms every δ with one GEMM against a constant (S, P) matrix of ±1; that product does S times the
work of the gather it stands for, which these loops do directly (a Panda has S = 37 spheres and
P = 279 pairs).
"""
import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, inline="always")
def _square(c, m, i, j):
    """‖c[m, i] − c[m, j]‖²."""
    sq = 0.0
    for k in range(c.shape[2]):
        e = c[m, i, k] - c[m, j, k]
        sq += e * e
    return sq


@njit(cache=True, nogil=True)
def _distances(c, ii, jj, tiny, out):
    """out[m, p] = ‖c[m, i] − c[m, j]‖ (clamped as the torch path) for centres c (M, S, d)."""
    for m in range(c.shape[0]):
        for p in range(ii.shape[0]):
            out[m, p] = math.sqrt(max(_square(c, m, ii[p], jj[p]), tiny))


@njit(cache=True, nogil=True)
def _distance_jacobian(c, jac, ii, jj, tiny, out, dout):
    """out[m, p] = ‖c[m, i] − c[m, j]‖ and dout[m, p, :] = uᵀ (jac[m, i] − jac[m, j]) for centres
    c (M, S, d) and their Jacobians jac (M, S, d, n)."""
    d, n = c.shape[2], jac.shape[3]
    for m in range(c.shape[0]):
        for p in range(ii.shape[0]):
            i, j = ii[p], jj[p]
            sq = _square(c, m, i, j)
            dist = math.sqrt(max(sq, tiny))
            out[m, p] = dist
            inv = 1.0 / dist if sq > tiny else 0.0
            for a in range(n):
                s = 0.0
                for k in range(d):
                    s += (c[m, i, k] - c[m, j, k]) * (jac[m, i, k, a] - jac[m, j, k, a])
                dout[m, p, a] = s * inv


def warm_up() -> None:
    """Load (or compile and cache) the kernels for float32 and float64."""
    ii, jj = np.zeros(1, np.int64), np.ones(1, np.int64)
    for dt in (np.float32, np.float64):
        c, tiny = np.zeros((1, 2, 3), dt), float(np.finfo(dt).tiny)
        _distances(c, ii, jj, tiny, np.zeros((1, 1), dt))
        _distance_jacobian(c, np.zeros((1, 2, 3, 2), dt), ii, jj, tiny, np.zeros((1, 1), dt), np.zeros((1, 1, 2), dt))
