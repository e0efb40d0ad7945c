"""Block cyclic (odd–even) reduction for SPD block-tridiagonal matrices.

Same results as the sequential block Cholesky of :mod:`.blocktridiag` (log det, solves, selected
inversion, sampling) with O(N·D³) work but only O(log N) sequential steps: each level
eliminates every odd-indexed block at once, which leaves a block-tridiagonal Schur complement on
the even blocks.  With L_i = chol(A_ii) of an odd block i, W⁻_i = L_i⁻¹ A[i, i−1] and
W⁺_i = L_i⁻¹ A[i, i+1],

    S[j, j]     = A[j, j] − W⁺_{j−1}ᵀ W⁺_{j−1} − W⁻_{j+1}ᵀ W⁻_{j+1}     (j even)
    S[j+2, j]   = −W⁺_{j+1}ᵀ W⁻_{j+1}
    log det A   = Σ_odd 2 log diag L_i + log det S.

Selected inversion runs the levels backwards: with G^±_i = L_i⁻ᵀ W^±_i and the reduced Σ on the
even blocks, Σ[i, i∓1] = −(G⁻_i Σ[i−1, ·] + G⁺_i Σ[i+1, ·]) and
Σ[i, i] = L_i⁻ᵀ L_i⁻¹ − G⁻_i Σ[i−1, i] − G⁺_i Σ[i+1, i].

A level with an even number of blocks is padded with one identity block that couples to nothing.
Shapes: B batch, N blocks, D block size.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

__all__ = ["CyclicReduction", "cyclic_reduction"]


def _interleave(even, odd):
    """[e0, o0, e1, o1, …, e_m] along axis 1 from even (B, m+1, ...) and odd (B, m, ...)."""
    pairs = torch.stack([even[:, :-1], odd], 2).flatten(1, 2)
    return torch.cat([pairs, even[:, -1:]], 1)


def _tri(L, b, transpose=False):
    if transpose:
        return torch.linalg.solve_triangular(L.mT, b, upper=True)
    return torch.linalg.solve_triangular(L, b, upper=False)


@dataclass
class _Level:
    n: int               # blocks at this level before padding
    padded: bool         # an identity block was appended (then dropped again from the evens)
    L: torch.Tensor      # (B, m, D, D) Cholesky factors of the odd blocks (m = odd count)
    Linv: torch.Tensor   # (B, m, D, D) their inverses (matmuls are cheaper than triangular solves)
    Wm: torch.Tensor     # (B, m, D, D) L⁻¹ A[i, i−1]
    Wp: torch.Tensor     # (B, m, D, D) L⁻¹ A[i, i+1]


@dataclass
class CyclicReduction:
    """Factorisation of an SPD block-tridiagonal Λ by odd–even reduction.

    Attributes:
        levels: the eliminated odd blocks of each level; root: (B, D, D) Cholesky of the last
        remaining block; ok: (B,) bool, True where Λ is positive definite."""

    levels: list
    root: torch.Tensor
    ok: torch.Tensor
    n_blocks: int

    def logdet(self) -> torch.Tensor:
        """log det Λ: (B,), NaN where not positive definite."""
        ld = 2 * torch.diagonal(self.root, dim1=-2, dim2=-1).log().sum(-1)
        for lv in self.levels:
            ld = ld + 2 * torch.diagonal(lv.L, dim1=-2, dim2=-1).log().sum((-1, -2))
        return torch.where(self.ok, ld, torch.full_like(ld, float("nan")))

    def solve(self, b: torch.Tensor) -> torch.Tensor:
        """Λ⁻¹ b: b (B, N, D) or (B, N, D, K)."""
        vec = b.ndim == 3
        if vec:
            b = b.unsqueeze(-1)
        cs, rhs = [], b
        for lv in self.levels:
            if rhs.shape[1] % 2 == 0:
                rhs = torch.cat([rhs, torch.zeros_like(rhs[:, :1])], 1)
            c = lv.Linv @ rhs[:, 1::2]                                      # L_i⁻¹ b_i
            cs.append(c)
            ev = rhs[:, 0::2].clone()
            ev[:, :-1] -= lv.Wm.mT @ c                                       # to the left even neighbour
            ev[:, 1:] -= lv.Wp.mT @ c                                        # to the right even neighbour
            rhs = ev[:, :-1] if lv.padded else ev
        x = _tri(self.root, _tri(self.root, rhs[:, 0]), transpose=True).unsqueeze(1)
        for lv, c in zip(reversed(self.levels), reversed(cs)):
            if lv.padded:
                x = torch.cat([x, torch.zeros_like(x[:, :1])], 1)
            xo = lv.Linv.mT @ (c - lv.Wm @ x[:, :-1] - lv.Wp @ x[:, 1:])
            x = _interleave(x, xo)[:, : lv.n]
        return x.squeeze(-1) if vec else x

    def sample(self, eps: torch.Tensor) -> torch.Tensor:
        """Samples of N(0, Λ⁻¹) from standard-normal ε: (B, K, N, D) → (B, K, N, D).

        The elimination order is a permuted block Cholesky Λ = P Lₚ Lₚᵀ Pᵀ, so
        x_odd = L_i⁻ᵀ (ε_i − W⁻_i x_{i−1} − W⁺_i x_{i+1}) with the even blocks sampled first."""
        z = eps.permute(0, 2, 3, 1)                                          # (B, N, D, K)
        es, cur = [], z
        for lv in self.levels:
            if cur.shape[1] % 2 == 0:
                cur = torch.cat([cur, torch.zeros_like(cur[:, :1])], 1)
            es.append(cur[:, 1::2])
            cur = cur[:, 0::2][:, :-1] if lv.padded else cur[:, 0::2]
        x = _tri(self.root, cur[:, 0], transpose=True).unsqueeze(1)
        for lv, e in zip(reversed(self.levels), reversed(es)):
            if lv.padded:
                x = torch.cat([x, torch.zeros_like(x[:, :1])], 1)
            xo = lv.Linv.mT @ (e - lv.Wm @ x[:, :-1] - lv.Wp @ x[:, 1:])
            x = _interleave(x, xo)[:, : lv.n]
        return x.permute(0, 3, 1, 2)

    def selected_inverse(self):
        """(Σ[i,i] (B, N, D, D), Σ[i+1,i] (B, N−1, D, D)) of Σ = Λ⁻¹."""
        Ri = _tri(self.root, torch.eye(self.root.shape[-1], dtype=self.root.dtype, device=self.root.device).expand_as(self.root))
        Sd = (Ri.mT @ Ri).unsqueeze(1)                                       # (B, 1, D, D)
        Sl = Sd.new_zeros(Sd.shape[0], 0, *Sd.shape[2:])
        for lv in reversed(self.levels):
            if lv.padded:                                                    # Σ of the pad: uncoupled, its value is unused
                Sd = torch.cat([Sd, torch.zeros_like(Sd[:, :1])], 1)
                Sl = torch.cat([Sl, torch.zeros_like(Sd[:, :1])], 1)
            Li = lv.Linv
            Gm, Gp = Li.mT @ lv.Wm, Li.mT @ lv.Wp                            # L⁻ᵀ W^∓
            S_ll, S_rr = Sd[:, :-1], Sd[:, 1:]                               # neighbours of each odd block
            S_rl = Sl                                                        # Σ[r, l] (reduced off-diagonal)
            S_il = -(Gm @ S_ll + Gp @ S_rl)                                  # Σ[i, i−1]
            S_ir = -(Gm @ S_rl.mT + Gp @ S_rr)                               # Σ[i, i+1]
            S_ii = Li.mT @ Li - Gm @ S_il.mT - Gp @ S_ir.mT
            d = _interleave(Sd, 0.5 * (S_ii + S_ii.mT))
            # lower blocks: Σ[i, i−1] sits at index i−1 (even), Σ[i+1, i] at index i (odd)
            lo = torch.stack([S_il, S_ir.mT], 2).flatten(1, 2)
            Sd, Sl = d[:, : lv.n], lo[:, : lv.n - 1]
        return Sd, Sl


def cyclic_reduction(diag: torch.Tensor, lower: torch.Tensor) -> CyclicReduction:
    """Factor Λ with blocks diag (B, N, D, D) and lower (B, N−1, D, D) by odd–even reduction."""
    B, N, D, _ = diag.shape
    eye = torch.eye(D, dtype=diag.dtype, device=diag.device)
    ok = torch.ones(B, dtype=torch.bool, device=diag.device)
    levels = []
    d, lo = diag, lower
    while d.shape[1] > 1:
        n = d.shape[1]
        padded = n % 2 == 0
        if padded:                                                           # pad: identity block, no coupling
            d = torch.cat([d, eye.expand(B, 1, D, D)], 1)
            lo = torch.cat([lo, lo.new_zeros(B, 1, D, D)], 1)
        L, info = torch.linalg.cholesky_ex(d[:, 1::2])
        good = info == 0
        ok = ok & good.all(-1)
        L = torch.where(good[..., None, None], L, eye)
        Linv = torch.linalg.solve_triangular(L, eye.expand_as(L), upper=False)
        # [W⁻ W⁺] = L⁻¹ [A[i, i−1], A[i, i+1]]  (A[i, i−1] = lower[i−1], A[i, i+1] = lower[i]ᵀ)
        W = Linv @ torch.cat([lo[:, 0::2], lo[:, 1::2].mT], -1)
        Wm, Wp = W[..., :D], W[..., D:]
        WtW = W.mT @ W                                # [[W⁻ᵀW⁻, W⁻ᵀW⁺], [W⁺ᵀW⁻, W⁺ᵀW⁺]]
        ev = d[:, 0::2].clone()
        ev[:, 1:] -= WtW[..., D:, D:]                 # even j = i+1 loses W⁺ᵀW⁺ of odd i = j−1
        ev[:, :-1] -= WtW[..., :D, :D]                # even j = i−1 loses W⁻ᵀW⁻ of odd i = j+1
        new_lo = -WtW[..., D:, :D]                    # S[i+1, i−1] = −W⁺ᵀ W⁻
        levels.append(_Level(n, padded, L, Linv, Wm, Wp))
        if padded:                                   # the pad stays uncoupled: drop it again
            ev, new_lo = ev[:, :-1], new_lo[:, :-1]
        d, lo = ev, new_lo
    root, info = torch.linalg.cholesky_ex(d[:, 0])
    good = info == 0
    ok = ok & good
    root = torch.where(good[:, None, None], root, eye)
    return CyclicReduction(levels, root, ok, N)
