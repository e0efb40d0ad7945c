"""Opt-in ``torch.compile`` of the natural-gradient step (measurements in docs/learning.md).

The natural-gradient assembly (:func:`torch_gvimp.gvi.natural_gradient`: per-tap derivatives
from the quadrature moments, their PSD parts, the scatter onto the block-tridiagonal H) is a
fixed graph of small batched tensor ops for a given problem shape, which is what ``torch.compile``
fuses well. The planner does not compile by default: compiling takes minutes on a small CPU
(see docs/learning.md) and pays off only for many iterations of one problem shape.
"""
from __future__ import annotations

import contextlib
import sys

import torch

from ..gvi.evaluate import natural_gradient as _natural_gradient

__all__ = ["compile_natural_gradient", "compiled_natural_gradient"]


def compile_natural_gradient(**compile_kwargs):
    """``torch.compile`` of :func:`torch_gvimp.gvi.natural_gradient` (same signature and results).

    Keyword arguments go to ``torch.compile`` (e.g. ``mode="max-autotune-no-cudagraphs"``,
    ``dynamic=False``)."""
    return torch.compile(_natural_gradient, **compile_kwargs)


@contextlib.contextmanager
def compiled_natural_gradient(**compile_kwargs):
    """Within the ``with`` block, :class:`~torch_gvimp.GVIPlanner` uses a compiled natural gradient.

    Example::

        with compiled_natural_gradient():
            result = planner.solve(problem)     # first call compiles (minutes on a small CPU)
    """
    planner_mod = sys.modules["torch_gvimp.gvi.planner"]
    original = planner_mod.natural_gradient
    planner_mod.natural_gradient = compile_natural_gradient(**compile_kwargs)
    try:
        yield planner_mod.natural_gradient
    finally:
        planner_mod.natural_gradient = original
