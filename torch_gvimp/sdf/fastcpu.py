"""Compiled CPU kernel (numba) for the multilinear SDF lookup of :class:`~torch_gvimp.SDFGrid`.

The torch lookup runs ~20 whole-array operations (index arithmetic, one gather, a lerp cascade)
over millions of points per evaluation of a batched WAM plan; this kernel does the same per point
in one pass (same clamping, same corner order, same lerp order, NaN in → NaN out). It is used
only for values without an autograd graph on a CPU (see :func:`torch_gvimp.linalg.fastcpu.usable`);
gradients and GPU tensors take the torch path. ``TORCH_GVIMP_NO_NUMBA=1`` switches it off.
"""
from __future__ import annotations

import torch

from ..linalg.fastcpu import available, loader, usable

__all__ = ["available", "usable", "lookup", "warm_up", "ready"]


def _k():
    from . import _kernels
    return _kernels


def warm_up() -> None:
    """Load (or compile) the lookup kernels for float32 and float64 (see linalg.fastcpu.warm_up)."""
    if not available():
        return
    for dt in (torch.float32, torch.float64):
        for d in (2, 3):
            lookup(torch.zeros(2 ** d, dtype=dt), (2,) * d, [0.0] * d, 1.0, torch.zeros(1, d, dtype=dt))


def lookup(flat: torch.Tensor, shape, origin, cell_size: float, points: torch.Tensor) -> torch.Tensor:
    """Multilinear values at points (M, d) of the grid with C-order values ``flat`` (same dtype as
    the points), node counts ``shape``, ``origin`` (d floats) and ``cell_size``: (M,)."""
    pts = points.detach().contiguous()
    out = torch.empty(pts.shape[0], dtype=pts.dtype)
    f, p, o = flat.detach().numpy(), pts.numpy(), out.numpy()
    org = [float(v) for v in origin]
    inv_h = 1.0 / float(cell_size)
    if len(shape) == 3:
        _k()._lookup3(f, shape[0], shape[1], shape[2], org[0], org[1], org[2], inv_h, p, o)
    else:
        _k()._lookup2(f, shape[0], shape[1], org[0], org[1], inv_h, p, o)
    return out


#: True once the lookup kernels loaded (the first call loads them; if that fails, it warns once
#: and the torch lookup stays in charge)
ready = loader(lambda: warm_up(), "SDF kernels", "the torch lookup")
