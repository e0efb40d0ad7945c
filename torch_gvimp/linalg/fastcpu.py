"""Compiled CPU kernels (numba) for the sequential block Cholesky and what follows from it.

On a CPU, a WAM plan factors ~70 block-tridiagonal matrices of 25 blocks of 14 × 14. In torch
each block operation is a separate kernel launch of a few microseconds, so the factorisation of
such a small matrix costs ~1–2 ms of dispatch while the arithmetic is ~0.1 ms. These kernels run
the same recursions as :class:`~torch_gvimp.linalg.BlockCholesky` (Λ = L Lᵀ, L block lower
bidiagonal with diagonal blocks L_i and sub-diagonal blocks C_i = Λ[i+1, i] L_i⁻ᵀ) as plain
compiled loops, with hand-written D × D Cholesky and triangular inverses (no LAPACK call per
block).

They are used by :meth:`BlockTridiag.factor` only where they give the same numbers and nothing is
lost: CPU tensors, no autograd graph (``torch.is_grad_enabled()`` with inputs that require grad
goes through torch), float32/float64, and numba importable. ``TORCH_GVIMP_NO_NUMBA=1`` switches
them off. Tests hold them equal to the torch path and to dense ``torch.linalg``.

Shapes: B batch, N blocks, D block size, K right-hand sides.
"""
from __future__ import annotations

import os

import numpy as np
import torch

__all__ = ["available", "usable", "factor", "logdet", "solve", "solve_upper", "selected_inverse"]

try:                                                   # pragma: no cover - depends on the environment
    if os.environ.get("TORCH_GVIMP_NO_NUMBA"):
        raise ImportError("disabled by TORCH_GVIMP_NO_NUMBA")
    import numba
    from numba import njit
    _NUMBA = True
except ImportError:                                    # pragma: no cover
    numba, njit, _NUMBA = None, None, False


def available() -> bool:
    """True when numba is importable (and not switched off)."""
    return _NUMBA


def usable(*tensors: torch.Tensor) -> bool:
    """True when the compiled kernels may stand in for the torch recursions on these tensors."""
    if not _NUMBA:
        return False
    for t in tensors:
        if t.device.type != "cpu" or t.dtype not in (torch.float32, torch.float64):
            return False
        if t.requires_grad and torch.is_grad_enabled():
            return False
    return True


if _NUMBA:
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


def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().contiguous().numpy()


def factor(diag: torch.Tensor, lower: torch.Tensor):
    """(Ld (B, N, D, D), Linv (B, N, D, D), C (B, N−1, D, D), ok (B,)) of Λ = L Lᵀ.

    Failed (not positive definite) elements get identity blocks from the failing block on and
    ``ok`` False, like the torch path."""
    B, N, D, _ = diag.shape
    Ld = torch.empty_like(diag, memory_format=torch.contiguous_format)
    Linv = torch.empty_like(Ld)
    C = torch.empty((B, max(N - 1, 0), D, D), dtype=diag.dtype)
    ok = torch.empty(B, dtype=torch.bool)
    low = lower if N > 1 else diag.new_zeros(B, 1, D, D)
    Cn = C.numpy() if N > 1 else np.zeros((B, 1, D, D), dtype=_np(diag).dtype)
    _factor_kernel(_np(diag), _np(low), Ld.numpy(), Linv.numpy(), Cn, ok.numpy())
    return Ld, Linv, C, ok


def solve(Linv: torch.Tensor, C: torch.Tensor, b: torch.Tensor, part: str = "both") -> torch.Tensor:
    """Λ⁻¹ b (part "both"), L⁻¹ b ("lower") or L⁻ᵀ b ("upper"); b (B, N, D, K)."""
    B, N, D, _ = Linv.shape
    rhs = b.to(Linv.dtype)
    out = torch.empty(rhs.shape, dtype=Linv.dtype)
    Cn = _np(C) if N > 1 else np.zeros((B, 1, D, D), dtype=_np(Linv).dtype)
    _solve_kernel(_np(Linv), Cn, _np(rhs), out.numpy(), part == "lower", part == "upper")
    return out


def solve_upper(Linv: torch.Tensor, C: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """L⁻ᵀ y, y (B, N, D, K)."""
    return solve(Linv, C, y, "upper")


def selected_inverse(Linv: torch.Tensor, C: torch.Tensor):
    """(Σ[i,i] (B, N, D, D), Σ[i+1,i] (B, N−1, D, D))."""
    B, N, D, _ = Linv.shape
    Sd = torch.empty((B, N, D, D), dtype=Linv.dtype)
    Sl = torch.empty((B, max(N - 1, 0), D, D), dtype=Linv.dtype)
    Cn = _np(C) if N > 1 else np.zeros((B, 1, D, D), dtype=_np(Linv).dtype)
    Sln = Sl.numpy() if N > 1 else np.zeros((B, 1, D, D), dtype=Cn.dtype)
    _selinv_kernel(_np(Linv), Cn, Sd.numpy(), Sln)
    return Sd, Sl


def logdet(Ld: torch.Tensor, ok: torch.Tensor) -> torch.Tensor:
    """2 Σ log diag(L): (B,), NaN where not positive definite."""
    ld = 2.0 * torch.diagonal(Ld, dim1=-2, dim2=-1).log().sum((-1, -2))
    return torch.where(ok, ld, torch.full_like(ld, float("nan")))
