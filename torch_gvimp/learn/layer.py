"""GVI-MP as a differentiable layer for training loops.

:class:`GVIPlanLayer` builds a :class:`~torch_gvimp.Problem` per forward pass from batched inputs
(start, goal, SDF grids of one shape) and solves it with ``GVIPlanner(differentiable=True)``: a
fixed number of natural-gradient steps of fixed size, no line search and no early stop, so the
returned mean, marginal covariances and cost parts are differentiable functions of the inputs and
of the layer's parameters (log qc, log σ_obs, log ε where asked, and the parameters of any custom
factor module).

Shapes (see :mod:`torch_gvimp.shapes`): B problems, N support states, n dof, D = 2n, d workspace
dimension, (X, Y[, Z]) SDF nodes.
"""
from __future__ import annotations

import dataclasses
import itertools
import math

import torch
from torch import nn

from ..gvi import GVIPlanner
from ..problem import Problem
from ..sdf import SDFGrid

__all__ = ["BatchedSDF", "GVIPlanLayer"]


class BatchedSDF:
    """B signed distance grids of one shape, one per problem of a batch.

    ``values[b]`` follows :class:`~torch_gvimp.SDFGrid`'s layout and lookup (node
    ``origin + cell_size·(i, j(, k))``, multilinear interpolation, clamped to the grid, so the
    value of the nearest boundary node is used outside); a query ``points: (B', ..., d)`` with
    B' = B·k looks up element b' in grid ⌊b' / k⌋ (problem-major, as ``Problem.repeat`` lays out
    k seeds per problem). Differentiable w.r.t. the points and the values.

    Args:
        values: (B, X, Y) or (B, X, Y, Z) node values.
        origin: (d,) coordinates of node (0, .., 0) (shared).
        cell_size: node spacing (shared), > 0.

    Example:
        >>> import torch
        >>> v = torch.stack([torch.zeros(3, 3), torch.ones(3, 3)]).double()
        >>> sdf = BatchedSDF(v, origin=(0.0, 0.0), cell_size=1.0)
        >>> sdf(torch.tensor([[[0.5, 0.5]], [[1.0, 1.5]]], dtype=torch.float64))
        tensor([[0.],
                [1.]], dtype=torch.float64)
    """

    def __init__(self, values: torch.Tensor, origin, cell_size: float):
        if not isinstance(values, torch.Tensor):
            values = torch.as_tensor(values, dtype=torch.float64)
        if not values.is_floating_point():
            values = values.to(torch.float64)
        if values.ndim not in (3, 4) or min(values.shape[1:]) < 2:
            raise ValueError(f"BatchedSDF values must be (B, X, Y) or (B, X, Y, Z) with at least 2 nodes per axis, "
                             f"got shape {tuple(values.shape)}")
        if not torch.isfinite(values.detach()).all():
            raise ValueError("BatchedSDF values contain NaN or inf: give finite distances")
        origin = torch.as_tensor(origin.detach() if isinstance(origin, torch.Tensor) else origin,
                                 dtype=torch.float64).reshape(-1)
        if origin.numel() != values.ndim - 1:
            raise ValueError(f"origin must have {values.ndim - 1} coordinates for values {tuple(values.shape)}, "
                             f"got {origin.tolist()}")
        h = float(cell_size)
        if not (h > 0 and math.isfinite(h)):
            raise ValueError(f"cell_size must be a finite number > 0, got {cell_size!r}")
        self.values, self.origin, self.cell_size = values, origin, h
        d = values.ndim - 1
        sizes = values.shape[1:]
        strides = [math.prod(sizes[a + 1:]) for a in range(d)]
        self._strides = strides
        self._bits = list(itertools.product((0, 1), repeat=d))
        self._offsets = [sum(b * s for b, s in zip(bits, strides)) for bits in self._bits]

    @property
    def dim(self) -> int:
        return self.values.ndim - 1

    @property
    def batch_size(self) -> int:
        return self.values.shape[0]

    @property
    def shape(self) -> tuple:
        return tuple(self.values.shape[1:])

    def to(self, dtype=None, device=None) -> "BatchedSDF":
        return BatchedSDF(self.values.to(dtype=dtype or self.values.dtype, device=device or self.values.device),
                          self.origin, self.cell_size)

    def grid(self, b: int) -> SDFGrid:
        """Element b as an :class:`~torch_gvimp.SDFGrid` (shares the values tensor)."""
        return SDFGrid(self.values[b], self.origin, self.cell_size)

    def __call__(self, points: torch.Tensor) -> torch.Tensor:
        """points: (B', ..., d), B' a multiple of B → (B', ...) signed distances."""
        d, B = self.dim, self.batch_size
        if points.ndim < 2 or points.shape[-1] != d or points.shape[0] % B:
            raise ValueError(f"BatchedSDF of {B} grids ({d}-D) needs points (B', ..., {d}) with B' a multiple of {B}, "
                             f"got {tuple(points.shape)}")
        like = dict(dtype=points.dtype, device=points.device)
        k = points.shape[0] // B
        lead = points.shape[:-1]
        p = points.reshape(points.shape[0], -1, d)                               # (B', M, d)
        sizes = torch.tensor(self.shape, **like)
        u = ((p - self.origin.to(**like)) / self.cell_size).clamp(min=torch.zeros_like(sizes), max=sizes - 1)
        lo = torch.floor(torch.nan_to_num(u, nan=0.0)).clamp(max=sizes - 2)
        t = u - lo
        strides = torch.tensor(self._strides, dtype=torch.int64, device=points.device)
        base = (lo.to(torch.int64) * strides).sum(-1)                              # (B', M)
        which = torch.arange(points.shape[0], device=points.device) // k
        base = base + which[:, None] * math.prod(self.shape)
        offsets = torch.tensor(self._offsets, dtype=torch.int64, device=points.device)
        flat = self.values.to(**like).reshape(-1)
        corner = flat[base.unsqueeze(-1) + offsets]                               # (B', M, 2^d)
        # the one multilinear interpolation of SDFGrid, on (2^d, B'·M) corners and (d, B'·M) fractions
        v = SDFGrid._lerp(corner.reshape(-1, 2 ** d).T, t.reshape(-1, d).T)
        return v.reshape(lead)

    def __repr__(self):
        return f"BatchedSDF(B={self.batch_size}, shape={self.shape}, cell_size={self.cell_size})"


_LEARNABLE = ("qc", "sigma_obs", "epsilon")


class GVIPlanLayer(nn.Module):
    """Problem construction and differentiable GVI planning as an ``nn.Module``.

    ``forward(start, goal, sdf)`` builds ``Problem(robot, sdf, start, goal, ...)`` for a batch of
    B problems and returns the :class:`~torch_gvimp.PlanResult` of
    ``GVIPlanner(differentiable=True)``: the unrolled iterations

        μ ← μ + s dμ,  Λ ← Λ + s (H − Λ),  dμ = −H⁻¹ g   (fixed s = ``planner.step_size``)

    keep the autograd graph, so ``result.mean`` (B, N, D), ``result.marginal_covariances``
    (B, N, D, D) and ``result.costs`` are differentiable w.r.t. start, goal, the SDF values and the
    layer's parameters.

    Args:
        robot: the robot (shared by the batch).
        planner: a :class:`~torch_gvimp.GVIPlanner` (copied with ``differentiable=True``); default
            ``GVIPlanner(temperature=1, high_temperature=None, iterations=10, step_size=0.5)``.
        origin, cell_size: layout of the SDF grids passed to :meth:`forward` as tensors.
        n_states, total_time, qc, sigma_obs, epsilon, boundary_cov: as for
            :class:`~torch_gvimp.Problem`; the values of qc, σ_obs and ε are the initial values
            of the learnable ones.
        learn: names among "qc", "sigma_obs", "epsilon" to make parameters; each is stored as its
            logarithm (``log_qc`` ...) so it stays positive.
        extra_factors: further state factors (e.g. :class:`~torch_gvimp.learn.CallableFactor`);
            those that are ``nn.Module`` s are registered, so their parameters train.
        seeds: plans per problem (seed 0 the straight line).
        dtype: dtype of the learnable parameters (the problem follows the inputs' dtype).
        problem_kwargs: any other :class:`~torch_gvimp.Problem` keyword (interpolation, ...).

    Example:
        >>> import torch, torch_gvimp as tg
        >>> from torch_gvimp.learn import GVIPlanLayer
        >>> layer = GVIPlanLayer(tg.PointRobot(2, 0.5), origin=(-5, -5), cell_size=0.25, n_states=6,
        ...                      sigma_obs=0.02, epsilon=0.4, learn=("sigma_obs",))
        >>> sdf = tg.SDFGrid.from_boxes([[0.0, 0.0]], [[2.0, 2.0]], origin=(-5, -5), shape=(41, 41), cell_size=0.25)
        >>> values = sdf.values.expand(2, -1, -1)
        >>> start = torch.tensor([[-4.0, 0.3], [-4.0, -0.5]], dtype=torch.float64)
        >>> goal = torch.tensor([[4.0, 0.0], [4.0, 0.5]], dtype=torch.float64)
        >>> r = layer(start, goal, values)
        >>> r.mean.shape, r.mean.requires_grad
        (torch.Size([2, 6, 4]), True)
    """

    def __init__(self, robot, planner: GVIPlanner | None = None, *, origin=None, cell_size=None, n_states: int = 10,
                 total_time: float = 2.0, qc: float = 0.8, sigma_obs: float = 0.01, epsilon: float = 0.5,
                 boundary_cov: float = 1e-4, learn=(), extra_factors=(), seeds: int = 1,
                 dtype: torch.dtype = torch.float64, **problem_kwargs):
        super().__init__()
        if planner is None:
            planner = GVIPlanner(temperature=1.0, high_temperature=None, iterations=10, step_size=0.5)
        if not isinstance(planner, GVIPlanner):
            raise ValueError(f"planner must be a GVIPlanner, got {planner!r}")
        self.planner = dataclasses.replace(planner, differentiable=True, progress=False)
        self.robot = robot
        self.origin, self.cell_size = origin, cell_size
        learn = (learn,) if isinstance(learn, str) else tuple(learn)
        unknown = [k for k in learn if k not in _LEARNABLE]
        if unknown:
            raise ValueError(f"learn may name {', '.join(_LEARNABLE)}; got {unknown}")
        values = dict(qc=qc, sigma_obs=sigma_obs, epsilon=epsilon)
        for k, v in values.items():
            if not (float(v) > 0):
                raise ValueError(f"{k} must be > 0, got {v!r}")
        self._fixed = {}
        for k, v in values.items():
            if k in learn:
                self.register_parameter("log_" + k, nn.Parameter(torch.tensor(math.log(float(v)), dtype=dtype)))
            else:
                self._fixed[k] = float(v)
        self.factors = nn.ModuleList([f for f in extra_factors if isinstance(f, nn.Module)])
        self.extra_factors = list(extra_factors)
        self.problem_kwargs = dict(n_states=n_states, total_time=total_time, boundary_cov=boundary_cov, **problem_kwargs)
        if not isinstance(seeds, int) or seeds < 1:
            raise ValueError(f"seeds must be an integer >= 1, got {seeds!r}")
        self.seeds = seeds

    def value(self, name: str, like: torch.Tensor | None = None):
        """Current qc / sigma_obs / epsilon: a 0-d tensor (exp of the parameter) or the fixed float."""
        if name in self._fixed:
            return self._fixed[name]
        v = getattr(self, "log_" + name).exp()
        return v.to(like.dtype) if like is not None else v

    def make_sdf(self, sdf, dtype=None):
        """An SDF object from a (B, X, Y(, Z)) / (X, Y(, Z)) tensor (with ``origin``, ``cell_size``)
        or an existing SDFGrid / BatchedSDF."""
        if isinstance(sdf, (SDFGrid, BatchedSDF)):
            return sdf
        if not isinstance(sdf, torch.Tensor):
            raise ValueError(f"sdf must be a tensor of grid values, an SDFGrid or a BatchedSDF, got {type(sdf).__name__}")
        if self.origin is None or self.cell_size is None:
            raise ValueError("give GVIPlanLayer(origin=..., cell_size=...) to pass SDF grids as tensors")
        d = self.robot.workspace_dim
        if sdf.ndim == d:
            return SDFGrid(sdf, self.origin, self.cell_size)
        if sdf.ndim == d + 1:
            return BatchedSDF(sdf, self.origin, self.cell_size)
        raise ValueError(f"sdf values must be {d}-D (shared) or (B, ...) {d + 1}-D for this {d}-D robot, "
                         f"got {tuple(sdf.shape)}")

    def make_problem(self, start: torch.Tensor, goal: torch.Tensor, sdf) -> Problem:
        """The batched Problem of one forward pass: start, goal (B, n) or (B, 2n)."""
        start = torch.as_tensor(start)
        goal = torch.as_tensor(goal)
        if start.ndim == 1:
            start = start.unsqueeze(0)
        if goal.ndim == 1:
            goal = goal.unsqueeze(0)
        grid = self.make_sdf(sdf)
        B = max(start.shape[0], goal.shape[0])
        if isinstance(grid, BatchedSDF) and grid.batch_size != B:
            raise ValueError(f"{grid.batch_size} SDF grids for a batch of {B} problems "
                             f"(start {tuple(start.shape)}, goal {tuple(goal.shape)})")
        if isinstance(grid, BatchedSDF) and (start.shape[0] != B or goal.shape[0] != B):
            start, goal = start.expand(B, -1), goal.expand(B, -1)
        like = start if start.is_floating_point() else None
        return Problem(self.robot, grid, start, goal, qc=self.value("qc", like), sigma_obs=self.value("sigma_obs", like),
                       epsilon=self.value("epsilon", like), extra_factors=self.extra_factors,
                       warn_collisions=False, **self.problem_kwargs)

    def forward(self, start: torch.Tensor, goal: torch.Tensor, sdf, init_mean: torch.Tensor | None = None):
        """Plan a batch.

        Args:
            start, goal: (B, n) or (B, 2n) boundary configurations/states (or (n,), shared).
            sdf: (B, X, Y(, Z)) grid values (one grid per problem), (X, Y(, Z)) shared, or an
                SDFGrid / BatchedSDF.
            init_mean: optional (B·seeds, N, D) initial means.
        Returns:
            :class:`~torch_gvimp.PlanResult` with B·seeds elements (problem-major), differentiable.
        """
        problem = self.make_problem(start, goal, sdf)
        if init_mean is not None:
            return self.planner.solve(problem, init_mean=init_mean)
        return self.planner.solve(problem, seeds=self.seeds)

    def extra_repr(self) -> str:
        learned = {k: float(getattr(self, "log_" + k).exp()) for k in _LEARNABLE if k not in self._fixed}
        return f"robot={self.robot!r}, learned={learned}, fixed={self._fixed}, iterations={self.planner.iterations}"
