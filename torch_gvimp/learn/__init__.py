"""Learning with GVI-MP: differentiable planning as a layer, and user-defined factors.

* :class:`GVIPlanLayer` — problem construction + ``GVIPlanner(differentiable=True)`` as an
  ``nn.Module`` for training loops (batched start, goal and SDF grids).
* :class:`BatchedSDF` — one SDF grid per problem of a batch.
* :class:`CallableFactor`, :class:`PairFactor` — custom unary / pairwise factors written as torch
  callables (optionally with an ``nn.Module`` of parameters), evaluated by the planner's quadrature.
* :func:`compile_natural_gradient`, :func:`compiled_natural_gradient` — opt-in ``torch.compile``
  of the natural-gradient assembly.

See docs/learning.md.
"""
from .compile import compile_natural_gradient, compiled_natural_gradient
from .custom import CallableFactor, PairFactor, custom_taps
from .layer import BatchedSDF, GVIPlanLayer

__all__ = ["BatchedSDF", "CallableFactor", "GVIPlanLayer", "PairFactor", "compile_natural_gradient",
           "compiled_natural_gradient", "custom_taps"]
