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

import importlib.util
import os

import numpy as np
import torch

__all__ = ["available", "usable", "factor", "solve", "selected_inverse", "warm_up", "loader"]

# numba itself is imported on first use (linalg/_kernels.py), not here: it costs ~0.7 s
_NUMBA = not os.environ.get("TORCH_GVIMP_NO_NUMBA") and importlib.util.find_spec("numba") is not None


def _k():
    from . import _kernels
    return _kernels


def warm_up() -> None:
    """Import numba and load (or, the first time on a machine, compile and cache) every kernel for
    float32 and float64 on tiny inputs, e.g. before timing a first plan."""
    if not _NUMBA:
        return
    for dt in (torch.float32, torch.float64):
        eye = torch.eye(2, dtype=dt).expand(1, 2, 2, 2).contiguous()
        Ld, Linv, C, ok = factor(eye, torch.zeros(1, 1, 2, 2, dtype=dt))
        solve(Linv, C, torch.ones(1, 2, 2, 1, dtype=dt))
        selected_inverse(Linv, C)


def available() -> bool:
    """True when numba is importable (and not switched off)."""
    return _NUMBA


def usable(*tensors: torch.Tensor, ready=None) -> bool:
    """True when compiled kernels may stand in for the torch path on these tensors: CPU,
    float32/float64, no autograd graph asked for, numba available, and the kernels loaded
    (``ready``, a :func:`loader` of their family; default these block-tridiagonal kernels: the
    first call loads them all, and if numba fails there, warns once and leaves the torch path in
    charge). The one check that every family of compiled kernels (the FK, the self-collision
    pairs) asks."""
    if not _NUMBA:
        return False
    for t in tensors:
        if t.device.type != "cpu" or t.dtype not in (torch.float32, torch.float64):
            return False
        if t.requires_grad and torch.is_grad_enabled():
            return False
    return (_ready if ready is None else ready)()


def loader(warm, what: str, fallback: str):
    """A ``ready()`` for a family of numba kernels: the first call runs ``warm()`` (load or compile
    them); if that fails it warns once ("the numba {what} could not be loaded ...; using
    {fallback}") and every later call returns False, so the torch path stays in charge. Used by
    these kernels and by :mod:`torch_gvimp.sdf.fastcpu`."""
    state = {"checked": False, "ok": False}

    def ready() -> bool:
        if not state["checked"]:
            state["checked"] = True
            try:
                warm()
                state["ok"] = True
            except Exception as err:                  # pragma: no cover - a broken numba install
                import warnings
                warnings.warn(f"torch_gvimp: the numba {what} could not be loaded ({err!r}); using {fallback} "
                              "(set TORCH_GVIMP_NO_NUMBA=1 to silence this)", RuntimeWarning, stacklevel=3)
        return state["ok"] and _NUMBA
    return ready


def _warm():
    warm_up()


_ready = loader(_warm, "CPU kernels", "the torch recursions")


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
    _k()._factor_kernel(_np(diag), _np(low), Ld.numpy(), Linv.numpy(), Cn, ok.numpy())
    return Ld, Linv, C, ok


def solve(Linv: torch.Tensor, C: torch.Tensor, b: torch.Tensor, part: str = "both") -> torch.Tensor:
    """Λ⁻¹ b (part "both"), L⁻¹ b ("lower") or L⁻ᵀ b ("upper"); b (B, N, D, K)."""
    B, N, D, _ = Linv.shape
    rhs = b.to(Linv.dtype)
    out = torch.empty(rhs.shape, dtype=Linv.dtype)
    Cn = _np(C) if N > 1 else np.zeros((B, 1, D, D), dtype=_np(Linv).dtype)
    _k()._solve_kernel(_np(Linv), Cn, _np(rhs), out.numpy(), part == "lower", part == "upper")
    return out


def selected_inverse(Linv: torch.Tensor, C: torch.Tensor):
    """(Σ[i,i] (B, N, D, D), Σ[i+1,i] (B, N−1, D, D))."""
    B, N, D, _ = Linv.shape
    Sd = torch.empty((B, N, D, D), dtype=Linv.dtype)
    Sl = torch.empty((B, max(N - 1, 0), D, D), dtype=Linv.dtype)
    Cn = _np(C) if N > 1 else np.zeros((B, 1, D, D), dtype=_np(Linv).dtype)
    Sln = Sl.numpy() if N > 1 else np.zeros((B, 1, D, D), dtype=Cn.dtype)
    _k()._selinv_kernel(_np(Linv), Cn, Sd.numpy(), Sln)
    return Sd, Sl


