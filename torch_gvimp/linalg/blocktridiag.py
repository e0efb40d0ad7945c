"""Symmetric block-tridiagonal matrices: Cholesky, log-det, solves and selected inversion.

A precision matrix Λ of a Gauss–Markov trajectory has D×D blocks on its diagonal and first
off-diagonals only.  Every operation here costs O(N·D³) time and O(N·D²) memory.

Notation (see :mod:`torch_gvimp.shapes`): B batch, N blocks, D block size.

Cholesky: Λ = L Lᵀ with L block lower bidiagonal, diagonal blocks ``Ld[i]`` (lower triangular)
and sub-diagonal blocks ``C[i] = L[i+1, i]``:

    Ld[0] = chol(Λ[0,0]),   C[i] = Λ[i+1,i] Ld[i]⁻ᵀ,   Ld[i+1] = chol(Λ[i+1,i+1] − C[i] C[i]ᵀ).

Selected inversion (Takahashi et al. 1973; the covariance pass of an RTS smoother): with
``G[i] = C[i] Ld[i]⁻¹``, starting from Σ[N−1,N−1] = Ld[N−1]⁻ᵀ Ld[N−1]⁻¹,

    Σ[i+1,i] = −Σ[i+1,i+1] G[i],     Σ[i,i] = Ld[i]⁻ᵀ Ld[i]⁻¹ − G[i]ᵀ Σ[i+1,i].
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from . import fastcpu

__all__ = ["BlockTridiag", "BlockCholesky", "CYCLIC_MIN_BLOCKS"]

#: From this many blocks on, :meth:`BlockTridiag.factor` uses cyclic reduction (fewer, larger
#: batched steps); below it the sequential block Cholesky (fewer operations in all).
CYCLIC_MIN_BLOCKS = 24


def _tril_solve(L: torch.Tensor, b: torch.Tensor, *, left: bool = True, transpose: bool = False):
    """Solve with a lower-triangular ``L`` (batched). ``transpose`` solves with Lᵀ."""
    if transpose:
        return torch.linalg.solve_triangular(L.mT, b, upper=True, left=left)
    return torch.linalg.solve_triangular(L, b, upper=False, left=left)


def _as_batch_scalar(s, like: torch.Tensor) -> torch.Tensor:
    """A python scalar or a (B,) tensor → (B, 1, 1, 1) tensor for block arithmetic."""
    s = torch.as_tensor(s, dtype=like.dtype, device=like.device)
    if s.ndim == 0:
        return s
    if s.ndim != 1 or s.shape[0] != like.shape[0]:
        raise ValueError(f"scale must be a scalar or a (B,) tensor with B={like.shape[0]}, got shape {tuple(s.shape)}")
    return s[:, None, None, None]


class BlockTridiag:
    """Batched symmetric block-tridiagonal matrix.

    Args:
        diag: (B, N, D, D) diagonal blocks Λ[i, i] (symmetric).
        lower: (B, N-1, D, D) sub-diagonal blocks Λ[i+1, i]; Λ[i, i+1] = Λ[i+1, i]ᵀ.

    Example:
        >>> import torch
        >>> from torch_gvimp import BlockTridiag
        >>> A = BlockTridiag.identity(2, 5, 3, scale=4.0, dtype=torch.float64)
        >>> A.logdet()   # 2 · 15 · log 2 each
        tensor([20.7944, 20.7944], dtype=torch.float64)
    """

    __slots__ = ("diag", "lower")

    def __init__(self, diag: torch.Tensor, lower: torch.Tensor):
        if diag.ndim != 4 or diag.shape[-1] != diag.shape[-2]:
            raise ValueError(f"diag must be (B, N, D, D), got shape {tuple(diag.shape)}")
        B, N, D, _ = diag.shape
        if lower.shape != (B, max(N - 1, 0), D, D):
            raise ValueError(
                f"lower must be (B, N-1, D, D) = {(B, max(N - 1, 0), D, D)} for diag {tuple(diag.shape)}, "
                f"got {tuple(lower.shape)}")
        self.diag = diag
        self.lower = lower

    # ------------------------------------------------------------------ construction
    @classmethod
    def identity(cls, batch: int, n_blocks: int, block_size: int, scale=1.0, *, dtype=None, device=None):
        """scale·I with (B, N, D, D) blocks."""
        eye = torch.eye(block_size, dtype=dtype, device=device)
        diag = (eye * scale).expand(batch, n_blocks, block_size, block_size).clone()
        lower = diag.new_zeros(batch, max(n_blocks - 1, 0), block_size, block_size)
        return cls(diag, lower)

    @classmethod
    def from_dense(cls, matrix: torch.Tensor, block_size: int) -> "BlockTridiag":
        """Blocks of a dense (B, N·D, N·D) (or (N·D, N·D)) matrix on the tridiagonal pattern.

        Entries outside the pattern are ignored (tests only)."""
        if matrix.ndim == 2:
            matrix = matrix.unsqueeze(0)
        B, M, M2 = matrix.shape
        if M != M2 or M % block_size:
            raise ValueError(f"matrix {tuple(matrix.shape)} is not square with a multiple of block_size={block_size}")
        N, D = M // block_size, block_size
        blocks = matrix.reshape(B, N, D, N, D).permute(0, 1, 3, 2, 4)  # (B, N, N, D, D)
        idx = torch.arange(N, device=matrix.device)
        diag = blocks[:, idx, idx]
        lower = blocks[:, idx[1:], idx[:-1]]
        return cls(diag.contiguous(), lower.contiguous())

    def to_dense(self) -> torch.Tensor:
        """(B, N·D, N·D) dense matrix (tests only: O(N²D²) memory)."""
        B, N, D, _ = self.diag.shape
        out = self.diag.new_zeros(B, N, D, N, D)
        for i in range(N):
            out[:, i, :, i, :] = self.diag[:, i]
        for i in range(N - 1):
            out[:, i + 1, :, i, :] = self.lower[:, i]
            out[:, i, :, i + 1, :] = self.lower[:, i].mT
        return out.reshape(B, N * D, N * D)

    # ------------------------------------------------------------------ properties
    @property
    def batch_size(self) -> int:
        return self.diag.shape[0]

    @property
    def n_blocks(self) -> int:
        return self.diag.shape[1]

    @property
    def block_size(self) -> int:
        return self.diag.shape[2]

    @property
    def dtype(self):
        return self.diag.dtype

    @property
    def device(self):
        return self.diag.device

    def __repr__(self):
        B, N, D, _ = self.diag.shape
        return f"BlockTridiag(B={B}, N={N}, D={D}, dtype={self.dtype})"

    # ------------------------------------------------------------------ arithmetic
    def __add__(self, other: "BlockTridiag") -> "BlockTridiag":
        return BlockTridiag(self.diag + other.diag, self.lower + other.lower)

    def __sub__(self, other: "BlockTridiag") -> "BlockTridiag":
        return BlockTridiag(self.diag - other.diag, self.lower - other.lower)

    def __mul__(self, s) -> "BlockTridiag":
        """Scale by a scalar or per batch element by a (B,) tensor."""
        s4 = _as_batch_scalar(s, self.diag)
        return BlockTridiag(self.diag * s4, self.lower * s4)

    __rmul__ = __mul__

    def lerp(self, other: "BlockTridiag", s) -> "BlockTridiag":
        """self + s·(other − self), s a scalar or (B,) tensor."""
        s4 = _as_batch_scalar(s, self.diag)
        return BlockTridiag(self.diag + s4 * (other.diag - self.diag), self.lower + s4 * (other.lower - self.lower))

    def where(self, mask: torch.Tensor, other: "BlockTridiag") -> "BlockTridiag":
        """Per batch element: self where mask (B,) is True, else other."""
        m = mask[:, None, None, None]
        return BlockTridiag(torch.where(m, self.diag, other.diag), torch.where(m, self.lower, other.lower))

    def index(self, idx) -> "BlockTridiag":
        """Select batch elements (idx: int, slice or index tensor); keeps the batch axis."""
        if isinstance(idx, int):
            idx = slice(idx, idx + 1)
        return BlockTridiag(self.diag[idx], self.lower[idx])


    def put(self, idx: torch.Tensor, other: "BlockTridiag") -> "BlockTridiag":
        """A copy with batch elements idx (index tensor) replaced by other's."""
        return BlockTridiag(self.diag.index_copy(0, idx, other.diag), self.lower.index_copy(0, idx, other.lower))

    def detach(self) -> "BlockTridiag":
        return BlockTridiag(self.diag.detach(), self.lower.detach())

    def to(self, *args, **kwargs) -> "BlockTridiag":
        return BlockTridiag(self.diag.to(*args, **kwargs), self.lower.to(*args, **kwargs))

    @staticmethod
    def cat(mats) -> "BlockTridiag":
        """Concatenate along the batch axis."""
        return BlockTridiag(torch.cat([m.diag for m in mats]), torch.cat([m.lower for m in mats]))

    def matvec(self, x: torch.Tensor) -> torch.Tensor:
        """Λ x for x: (B, N, D) → (B, N, D)."""
        y = (self.diag @ x.unsqueeze(-1)).squeeze(-1)
        if self.n_blocks > 1:
            lo = (self.lower @ x[:, :-1].unsqueeze(-1)).squeeze(-1)     # Λ[i+1,i] x_i
            up = (self.lower.mT @ x[:, 1:].unsqueeze(-1)).squeeze(-1)   # Λ[i,i+1] x_{i+1}
            y = y + torch.cat([torch.zeros_like(y[:, :1]), lo], 1) + torch.cat([up, torch.zeros_like(y[:, :1])], 1)
        return y

    def quad_form(self, x: torch.Tensor) -> torch.Tensor:
        """xᵀ Λ x per batch element: x (B, N, D) → (B,)."""
        return (x * self.matvec(x)).sum((-1, -2))

    # ------------------------------------------------------------------ factorisations
    def cholesky(self) -> "BlockCholesky":
        """Block Cholesky Λ = L Lᵀ, with a (B,) flag ``ok`` of positive definiteness.

        Never raises for an indefinite element: its failed blocks are replaced by the identity so
        the other elements keep finite numbers; check ``ok`` before trusting that element."""
        B, N, D, _ = self.diag.shape
        if fastcpu.usable(self.diag, self.lower):
            Ld, Linv, C, ok = fastcpu.factor(self.diag, self.lower)
            return BlockCholesky(Ld, C, ok, Linv)
        eye = torch.eye(D, dtype=self.dtype, device=self.device)
        Ld, C = [], []
        ok = torch.ones(B, dtype=torch.bool, device=self.device)
        A = self.diag[:, 0]
        for i in range(N):
            Li, info = torch.linalg.cholesky_ex(A)
            good = info == 0
            ok = ok & good
            Li = torch.where(good[:, None, None], Li, eye)
            Ld.append(Li)
            if i + 1 < N:
                Ci = _tril_solve(Li, self.lower[:, i], left=False, transpose=True)  # Λ[i+1,i] Li⁻ᵀ
                C.append(Ci)
                A = self.diag[:, i + 1] - Ci @ Ci.mT
        Ld = torch.stack(Ld, 1)
        C = torch.stack(C, 1) if C else self.diag.new_zeros(B, 0, D, D)
        return BlockCholesky(Ld, C, ok)

    def factor(self, method: str = "auto"):
        """Factorisation with ``logdet``, ``solve``, ``selected_inverse``, ``sample`` and ``ok``.

        method: "sequential" (block Cholesky, N steps), "cyclic" (odd–even reduction,
        log₂ N steps of batched work; see :mod:`.cyclic`) or "auto": on the CPU without an
        autograd graph the compiled sequential kernels of :mod:`.fastcpu` (when numba is
        installed), otherwise cyclic from ``CYCLIC_MIN_BLOCKS`` blocks on. All give the same
        numbers to rounding."""
        if method == "auto":
            if fastcpu.usable(self.diag, self.lower):
                method = "sequential"
            else:
                method = "cyclic" if self.n_blocks >= CYCLIC_MIN_BLOCKS else "sequential"
        if method == "sequential":
            return self.cholesky()
        if method == "cyclic":
            from .cyclic import cyclic_reduction
            return cyclic_reduction(self.diag, self.lower)
        raise ValueError(f"method must be 'auto', 'sequential' or 'cyclic', got {method!r}")

    def logdet(self) -> torch.Tensor:
        """log det Λ: (B,). NaN where Λ is not positive definite."""
        return self.factor().logdet()

    def solve(self, b: torch.Tensor) -> torch.Tensor:
        """Λ⁻¹ b through the block Cholesky; b (B, N, D) or (B, N, D, K)."""
        return self.factor().solve(b)

    def selected_inverse(self):
        """Blocks of Σ = Λ⁻¹ on the tridiagonal pattern: (Σ[i,i] (B,N,D,D), Σ[i+1,i] (B,N-1,D,D))."""
        return self.factor().selected_inverse()

    def solve_general(self, b: torch.Tensor) -> torch.Tensor:
        """Λ⁻¹ b by block LU (Thomas algorithm, no pivoting) for nonsingular, possibly indefinite Λ.

        b: (B, N, D) or (B, N, D, K)."""
        vec = b.ndim == 3
        if vec:
            b = b.unsqueeze(-1)
        N = self.n_blocks
        # forward elimination: S_i = Λ_ii − Λ_i,i-1 S_{i-1}⁻¹ Λ_i-1,i
        S = [self.diag[:, 0]]
        y = [b[:, 0]]
        for i in range(1, N):
            Li = self.lower[:, i - 1]
            F = torch.linalg.solve(S[-1], Li.mT).mT        # Λ[i,i-1] S_{i-1}⁻¹ (S symmetric)
            S.append(self.diag[:, i] - F @ Li.mT)
            y.append(b[:, i] - F @ y[-1])
        x = [None] * N
        x[N - 1] = torch.linalg.solve(S[N - 1], y[N - 1])
        for i in range(N - 2, -1, -1):
            x[i] = torch.linalg.solve(S[i], y[i] - self.lower[:, i].mT @ x[i + 1])
        out = torch.stack(x, 1)
        return out.squeeze(-1) if vec else out


@dataclass
class BlockCholesky:
    """Λ = L Lᵀ, L block lower bidiagonal.

    Attributes:
        diag: (B, N, D, D) lower-triangular diagonal blocks of L.
        sub: (B, N-1, D, D) sub-diagonal blocks L[i+1, i].
        ok: (B,) bool, True where Λ was positive definite.
        linv: (B, N, D, D) the inverses Ld[i]⁻¹ when the factor came from the compiled CPU
            kernels (:mod:`.fastcpu`), which then also run the solves and the selected
            inversion; None for the torch recursions.
    """

    diag: torch.Tensor
    sub: torch.Tensor
    ok: torch.Tensor
    linv: torch.Tensor | None = None

    def _fast(self, *others) -> bool:
        return self.linv is not None and fastcpu.usable(self.diag, self.sub, *others)

    def logdet(self) -> torch.Tensor:
        """log det Λ = 2 Σ log diag(L): (B,), NaN where not positive definite."""
        ld = 2.0 * torch.diagonal(self.diag, dim1=-2, dim2=-1).log().sum((-1, -2))
        return torch.where(self.ok, ld, torch.full_like(ld, float("nan")))

    def solve_lower(self, b: torch.Tensor) -> torch.Tensor:
        """L⁻¹ b, b (B, N, D, K)."""
        if self._fast(b):
            return fastcpu.solve(self.linv, self.sub, b, "lower")
        N = self.diag.shape[1]
        y = [_tril_solve(self.diag[:, 0], b[:, 0])]
        for i in range(1, N):
            y.append(_tril_solve(self.diag[:, i], b[:, i] - self.sub[:, i - 1] @ y[-1]))
        return torch.stack(y, 1)

    def solve_upper(self, y: torch.Tensor) -> torch.Tensor:
        """L⁻ᵀ y, y (B, N, D, K)."""
        if self._fast(y):
            return fastcpu.solve(self.linv, self.sub, y, "upper")
        N = self.diag.shape[1]
        x = [None] * N
        x[N - 1] = _tril_solve(self.diag[:, N - 1], y[:, N - 1], transpose=True)
        for i in range(N - 2, -1, -1):
            x[i] = _tril_solve(self.diag[:, i], y[:, i] - self.sub[:, i].mT @ x[i + 1], transpose=True)
        return torch.stack(x, 1)

    def solve(self, b: torch.Tensor) -> torch.Tensor:
        """Λ⁻¹ b: b (B, N, D) or (B, N, D, K)."""
        vec = b.ndim == 3
        if vec:
            b = b.unsqueeze(-1)
        if self._fast(b):
            x = fastcpu.solve(self.linv, self.sub, b)
            return x.squeeze(-1) if vec else x
        x = self.solve_upper(self.solve_lower(b))
        return x.squeeze(-1) if vec else x

    def sample(self, eps: torch.Tensor) -> torch.Tensor:
        """L⁻ᵀ ε ~ N(0, Λ⁻¹) for standard-normal ε: (B, K, N, D) → (B, K, N, D)."""
        z = eps.permute(0, 2, 3, 1)              # (B, N, D, K)
        return self.solve_upper(z).permute(0, 3, 1, 2)

    def selected_inverse(self):
        """(Σ[i,i] (B, N, D, D), Σ[i+1,i] (B, N-1, D, D)) of Σ = Λ⁻¹ (backward recursion)."""
        if self._fast():
            return fastcpu.selected_inverse(self.linv, self.sub)
        B, N, D, _ = self.diag.shape
        eye = torch.eye(D, dtype=self.diag.dtype, device=self.diag.device).expand(B, D, D)
        Linv = _tril_solve(self.diag, eye.unsqueeze(1).expand(B, N, D, D))   # Ld[i]⁻¹, all at once
        own = Linv.mT @ Linv                                                 # Ld[i]⁻ᵀ Ld[i]⁻¹
        G = self.sub @ Linv[:, :-1] if N > 1 else None                       # C[i] Ld[i]⁻¹
        Sd = [None] * N
        Sl = [None] * max(N - 1, 0)
        Sd[N - 1] = own[:, N - 1]
        for i in range(N - 2, -1, -1):
            Sl[i] = -Sd[i + 1] @ G[:, i]
            Sd[i] = own[:, i] - G[:, i].mT @ Sl[i]
        Sd = torch.stack(Sd, 1)
        Sl = torch.stack(Sl, 1) if Sl else self.diag.new_zeros(B, 0, D, D)
        return 0.5 * (Sd + Sd.mT), Sl
