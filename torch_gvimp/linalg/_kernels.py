"""The numba kernels behind :mod:`torch_gvimp.linalg.fastcpu` (imported on first use or by the
background warm-up, so that ``import torch_gvimp`` does not pay numba's start-up)."""
import numpy as np
from numba import njit

# reassociation lets the short dot products below vectorise; NaN/inf semantics are kept
# (the positive-definiteness test relies on them)
_jit = njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})


@_jit
def _chol_inv(A, L, Li):
    """L = chol(A) (lower) and Li = L⁻¹ of one D × D block, in place. Returns False when A is
    not positive definite (L and Li are then set to the identity)."""
    D = A.shape[0]
    for j in range(D):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not (s > 0.0):
            for a in range(D):
                for b in range(D):
                    L[a, b] = 1.0 if a == b else 0.0
                    Li[a, b] = 1.0 if a == b else 0.0
            return False
        d = np.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, D):
            t = A[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
        for i in range(j):
            L[i, j] = 0.0
    # inverse of the lower-triangular L, column by column
    for j in range(D):
        for i in range(j):
            Li[i, j] = 0.0
        Li[j, j] = 1.0 / L[j, j]
        for i in range(j + 1, D):
            t = 0.0
            for k in range(j, i):
                t -= L[i, k] * Li[k, j]
            Li[i, j] = t / L[i, i]
    return True


@_jit
def _factor_kernel(diag, lower, Ld, Linv, C, ok):
    B, N, D = diag.shape[0], diag.shape[1], diag.shape[2]
    A = np.empty((D, D), dtype=diag.dtype)
    for b in range(B):
        good = True
        for i in range(N):
            for r in range(D):
                for c in range(D):
                    A[r, c] = diag[b, i, r, c]
            if i > 0:                              # A −= C_{i−1} C_{i−1}ᵀ
                for r in range(D):
                    for c in range(r + 1):
                        t = 0.0
                        for k in range(D):
                            t += C[b, i - 1, r, k] * C[b, i - 1, c, k]
                        A[r, c] -= t
            # symmetrise from the lower triangle (the kernel reads only the lower part)
            for r in range(D):
                for c in range(r + 1, D):
                    A[r, c] = A[c, r]
            if not _chol_inv(A, Ld[b, i], Linv[b, i]):
                good = False
            if i + 1 < N:                          # C_i = Λ[i+1, i] L_i⁻ᵀ
                for r in range(D):
                    for c in range(D):
                        t = 0.0
                        for k in range(c + 1):
                            t += lower[b, i, r, k] * Linv[b, i, c, k]
                        C[b, i, r, c] = t
        ok[b] = good


@_jit
def _solve_kernel(Linv, C, rhs, out, lower_only, upper_only):
    """out = L⁻ᵀ L⁻¹ rhs (or only L⁻¹ rhs / only L⁻ᵀ rhs); rhs, out (B, N, D, K)."""
    B, N, D, K = rhs.shape[0], rhs.shape[1], rhs.shape[2], rhs.shape[3]
    y = np.empty((N, D, K), dtype=rhs.dtype)
    t = np.empty((D, K), dtype=rhs.dtype)
    for b in range(B):
        if upper_only:
            for i in range(N):
                for r in range(D):
                    for q in range(K):
                        y[i, r, q] = rhs[b, i, r, q]
        else:                                      # forward: y_i = L_i⁻¹ (b_i − C_{i−1} y_{i−1})
            for i in range(N):
                for r in range(D):
                    for q in range(K):
                        s = rhs[b, i, r, q]
                        if i > 0:
                            for k in range(D):
                                s -= C[b, i - 1, r, k] * y[i - 1, k, q]
                        t[r, q] = s
                for r in range(D):
                    for q in range(K):
                        s = 0.0
                        for k in range(r + 1):
                            s += Linv[b, i, r, k] * t[k, q]
                        y[i, r, q] = s
        if lower_only:
            for i in range(N):
                for r in range(D):
                    for q in range(K):
                        out[b, i, r, q] = y[i, r, q]
            continue
        # backward: x_i = L_i⁻ᵀ (y_i − C_iᵀ x_{i+1})
        for i in range(N - 1, -1, -1):
            for r in range(D):
                for q in range(K):
                    s = y[i, r, q]
                    if i + 1 < N:
                        for k in range(D):
                            s -= C[b, i, k, r] * out[b, i + 1, k, q]
                    t[r, q] = s
            for r in range(D):
                for q in range(K):
                    s = 0.0
                    for k in range(r, D):
                        s += Linv[b, i, k, r] * t[k, q]
                    out[b, i, r, q] = s


@_jit
def _selinv_kernel(Linv, C, Sd, Sl):
    """Σ[i,i] and Σ[i+1,i] of Σ = Λ⁻¹ by the backward recursion
    Σ[i+1,i] = −Σ[i+1,i+1] G_i, Σ[i,i] = L_i⁻ᵀ L_i⁻¹ + G_iᵀ Σ[i+1,i+1] G_i, G_i = C_i L_i⁻¹.
    Every inner loop is a dot product over contiguous rows (transposed copies LT, GT, MT)."""
    B, N, D = Linv.shape[0], Linv.shape[1], Linv.shape[2]
    LT = np.empty((D, D), dtype=Linv.dtype)
    GT = np.empty((D, D), dtype=Linv.dtype)
    MT = np.empty((D, D), dtype=Linv.dtype)
    for b in range(B):
        for i in range(N - 1, -1, -1):
            for r in range(D):
                for c in range(D):
                    LT[r, c] = Linv[b, i, c, r]
            if i < N - 1:
                for c in range(D):                 # GT[c, r] = G[r, c] = Σ_k C[r, k] Linv[k, c]
                    for r in range(D):
                        s = 0.0
                        for k in range(D):
                            s += LT[c, k] * C[b, i, r, k]
                        GT[c, r] = s
                for c in range(D):                 # MT[c, k] = (Σ[i+1,i+1] G)[k, c]
                    for k in range(D):
                        s = 0.0
                        for j in range(D):
                            s += GT[c, j] * Sd[b, i + 1, k, j]
                        MT[c, k] = s
                for r in range(D):
                    for c in range(D):
                        Sl[b, i, r, c] = -MT[c, r]
            for r in range(D):                     # Σ[i,i] = LᵀL⁻¹ (+ Gᵀ M)
                for c in range(r + 1):
                    s = 0.0
                    for k in range(D):
                        s += LT[r, k] * LT[c, k]
                    if i < N - 1:
                        for k in range(D):
                            s += GT[r, k] * MT[c, k]
                    Sd[b, i, r, c] = s
                    Sd[b, i, c, r] = s
