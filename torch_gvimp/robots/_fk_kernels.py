"""Compiled CPU kernel (numba) for the fused forward kinematics of target points (imported on first use).

The same recursion as :meth:`torch_gvimp.robots.urdf._FusedFK._frames`, per configuration: the
joint values θ = A [q; 1], then node by node X = R_parent W_k (3 × 11), R_k = X[:, 0:3] +
sin θ_k X[:, 3:6] + (1 − cos θ_k) X[:, 6:9], t_k = X[:, 9] + θ_k X[:, 10] + t_parent, and each
target point p = R_node e[:3] + t_node e[3] with e its homogeneous offset in its node's frame.
With ``want_jac`` the same loop carries ∂R_k/∂q_a and ∂t_k/∂q_a forward for every joint a (the
chain rule of the lines above, ∂θ_k/∂q_a = A[k, a]), so the Jacobian of every point comes in one
pass. In torch each node is a handful of kernel launches on rows of a few hundred numbers; the
launches, not the arithmetic, were most of a sphere-centre evaluation.
"""
import math

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _points(q, A, parent, W, tnode, te, dims, want_jac, out, jac):
    """out (M, S, dims) the target points at configurations q (M, n); with ``want_jac`` also
    jac (M, S, dims, n) their Jacobian. A (K, n + 1), parent (K,) node numbers (0 = base),
    W (K, 3, 11), tnode (S,) node numbers, te (S, 4) homogeneous offsets."""
    M, n = q.shape
    K = W.shape[0]
    S = tnode.shape[0]
    R = np.zeros((K + 1, 3, 3))
    t = np.zeros((K + 1, 3))
    dR = np.zeros((K + 1, n, 3, 3))
    dt = np.zeros((K + 1, n, 3))
    X = np.zeros((3, 11))
    dX = np.zeros((3, 11))
    for i in range(3):
        R[0, i, i] = 1.0
    for m in range(M):
        for k in range(K):
            node, p = k + 1, parent[k]
            th = A[k, n]
            for a in range(n):
                th += A[k, a] * q[m, a]
            s, c = math.sin(th), math.cos(th)
            v = 1.0 - c
            for i in range(3):
                for col in range(11):
                    acc = 0.0
                    for l in range(3):
                        acc += R[p, i, l] * W[k, l, col]
                    X[i, col] = acc
            for i in range(3):
                for j in range(3):
                    R[node, i, j] = X[i, j] + s * X[i, 3 + j] + v * X[i, 6 + j]
                t[node, i] = X[i, 9] + th * X[i, 10] + t[p, i]
            if want_jac:
                for a in range(n):
                    g = A[k, a]                                    # ∂θ_k/∂q_a
                    for i in range(3):
                        for col in range(11):
                            acc = 0.0
                            for l in range(3):
                                acc += dR[p, a, i, l] * W[k, l, col]
                            dX[i, col] = acc
                    for i in range(3):
                        for j in range(3):
                            dR[node, a, i, j] = (dX[i, j] + s * dX[i, 3 + j] + v * dX[i, 6 + j]
                                                 + g * (c * X[i, 3 + j] + s * X[i, 6 + j]))
                        dt[node, a, i] = dX[i, 9] + th * dX[i, 10] + g * X[i, 10] + dt[p, a, i]
        for j in range(S):
            nd = tnode[j]
            for i in range(dims):
                out[m, j, i] = (R[nd, i, 0] * te[j, 0] + R[nd, i, 1] * te[j, 1] + R[nd, i, 2] * te[j, 2]
                                + t[nd, i] * te[j, 3])
                if want_jac:
                    for a in range(n):
                        jac[m, j, i, a] = (dR[nd, a, i, 0] * te[j, 0] + dR[nd, a, i, 1] * te[j, 1]
                                           + dR[nd, a, i, 2] * te[j, 2] + dt[nd, a, i] * te[j, 3])


def warm_up() -> None:
    """Load (or compile and cache) the kernel for float32 and float64."""
    for dt in (np.float32, np.float64):
        W = np.zeros((1, 3, 11), dt)
        W[0, :, :3] = np.eye(3)
        for want in (False, True):
            _points(np.zeros((1, 1), dt), np.ones((1, 2), dt), np.zeros(1, np.int64), W, np.ones(1, np.int64),
                    np.ones((1, 4), dt), 3, want, np.zeros((1, 1, 3), dt), np.zeros((1 if want else 0, 1, 3, 1), dt))
