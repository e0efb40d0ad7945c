"""User-defined factors written as torch callables, evaluated by the planner's quadrature.

Three kinds, all :class:`~torch_gvimp.factors.StateFactor` subclasses (so ``Problem(...,
extra_factors=[f])`` accepts them) and ``torch.nn.Module`` s (so their parameters train):

* :class:`CallableFactor` with ``states=None``: a unary ψ(q) or ψ(x) at every collision tap
  (interior support states and GP-interpolated states), like the obstacle factor;
* :class:`CallableFactor` with ``states=[k, ...]``: a unary factor on chosen support states only
  (a via-point, a waypoint constraint ...);
* :class:`PairFactor`: ψ(z_i, z_{i+1}) on every pair of consecutive support states, z = q or x.

With q = N(μ, Σ), the planner takes E_q[ψ] and the natural-gradient moments by quadrature over the
Gaussian marginal of the factor's variables (SPEC §1): the r-dimensional marginal of a tapped
state for unary factors, the 2r-dimensional marginal of [z_i; z_{i+1}] (from the blocks Σ[i,i],
Σ[i+1,i], Σ[i+1,i+1] of the selected inverse) for pairwise ones. Both are linear maps M of the
segment pair [x_i; x_{i+1}], so the precision stays block-tridiagonal; a factor that is not at the
problem's own taps carries its map in ``taps_for(problem)`` (a :class:`~torch_gvimp.factors.Taps`
whose ``maps`` (J, r, 2D) and ``mask`` (N−1, J) say where it is evaluated).

Example (a quadratic pull of the middle state toward a via-point):

    >>> import torch, torch_gvimp as tg
    >>> from torch_gvimp.learn import CallableFactor
    >>> via = torch.tensor([0.0, 3.0], dtype=torch.float64)
    >>> pull = CallableFactor(lambda q: 1e4 * (q - via).square().sum(-1), dof=2, on="q", states=[3],
    ...                       name="via")
    >>> sdf = tg.SDFGrid(torch.full((4, 4), 100.0, dtype=torch.float64), origin=(-10, -10), cell_size=10.0)
    >>> p = tg.Problem(tg.PointRobot(dim=2, radius=0.5), sdf, [-3.0, 0.0], [3.0, 0.0], n_states=7,
    ...                total_time=2.0, extra_factors=[pull])
    >>> r = tg.GVIPlanner(temperature=1.0, high_temperature=None, iterations=30).solve(p)
    >>> bool((r.mean[0, 3, :2] - via).norm() < 0.02)
    True
"""
from __future__ import annotations

import torch
from torch import nn

from ..factors import StateFactor, Taps
from ..quadrature import QuadratureRule, SparseGrid, as_rule

__all__ = ["CallableFactor", "PairFactor", "custom_taps"]

_ON = ("q", "x")


def custom_taps(maps: torch.Tensor, mask: torch.Tensor, n: int, n_states: int) -> Taps:
    """A :class:`~torch_gvimp.factors.Taps` with given maps and mask (for factors that are not
    evaluated at the problem's collision taps).

    Args:
        maps: (J, r, 2D) linear maps from the segment pair [x_i; x_{i+1}] to the factor's variables.
        mask: (N−1, J) bool, which (segment, map) pairs the factor is evaluated at.
        n: degrees of freedom; n_states: N.
    """
    if maps.ndim != 3 or maps.shape[-1] != 4 * n:
        raise ValueError(f"maps must be (J, r, 2D) = (J, r, {4 * n}), got {tuple(maps.shape)}")
    if mask.shape != (n_states - 1, maps.shape[0]):
        raise ValueError(f"mask must be (N-1, J) = {(n_states - 1, maps.shape[0])}, got {tuple(mask.shape)}")
    taps = object.__new__(Taps)
    taps.n, taps.n_states, taps.interpolation = n, n_states, 0
    taps.maps = maps
    taps.taus = maps.new_zeros(maps.shape[0])
    taps.mask = mask.to(device=maps.device, dtype=torch.bool)
    return taps


def _dof_of(dof) -> int:
    n = getattr(dof, "dof", dof)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"dof must be a positive integer (or a robot/problem with .dof), got {dof!r}")
    return n


class _CustomBase(nn.Module, StateFactor):
    """Shared plumbing: the callable, an optional parameter module and a tap-map cache."""

    def __init__(self, fn, dof, on: str, name: str, module, quadrature, residual):
        nn.Module.__init__(self)
        if on not in _ON:
            raise ValueError(f"on must be 'q' (configuration) or 'x' (state [q, q̇]), got {on!r}")
        if (fn is None) == (residual is None):
            raise ValueError("give exactly one of fn (the cost ψ) or residual (e with ψ = ½‖e‖²)")
        for what, f in (("fn", fn), ("residual", residual)):
            if f is not None and not callable(f):
                raise ValueError(f"{what} must be a callable on torch tensors, got {f!r}")
        if module is not None and not isinstance(module, nn.Module):
            raise ValueError(f"module must be a torch.nn.Module holding the factor's parameters, got {module!r}")
        if not isinstance(name, str) or not name or name in ("prior", "entropy", "total"):
            raise ValueError(f"name must be a cost-part name other than prior/entropy/total, got {name!r}")
        self.fn, self.residual_fn, self.module = fn, residual, module
        self.n, self.on, self.name = _dof_of(dof), on, name
        self.quadrature: QuadratureRule | None = None if quadrature is None else as_rule(quadrature)
        self._taps_cache: dict = {}

    def _cost(self, *args, lead):
        if self.fn is not None:
            out = self.fn(*args)
            if not isinstance(out, torch.Tensor) or out.shape != lead:
                got = tuple(out.shape) if isinstance(out, torch.Tensor) else type(out).__name__
                raise ValueError(f"factor {self.name!r}: fn must map inputs of shapes "
                                 f"{[tuple(a.shape) for a in args]} to a cost of shape {tuple(lead)}, got {got}")
            return out
        return 0.5 * self._residual(*args, lead=lead).square().sum(-1)

    def _residual(self, *args, lead):
        if self.residual_fn is None:
            raise NotImplementedError(f"factor {self.name!r} gives ψ directly and has no residual form "
                                      "(GPMP2's Gauss–Newton needs one: pass residual= instead of fn=)")
        e = self.residual_fn(*args)
        if not isinstance(e, torch.Tensor) or e.shape[:-1] != lead:
            got = tuple(e.shape) if isinstance(e, torch.Tensor) else type(e).__name__
            raise ValueError(f"factor {self.name!r}: residual must map inputs of shapes "
                             f"{[tuple(a.shape) for a in args]} to (*{tuple(lead)}, r), got {got}")
        return e

    def _cached_taps(self, problem, build):
        key = (problem.n_states, problem.dtype, str(problem.device))
        taps = self._taps_cache.get(key)
        if taps is None:
            taps = build(problem)
            self._taps_cache[key] = taps
        return taps

    def _check_problem(self, problem):
        if problem.dof != self.n:
            raise ValueError(f"factor {self.name!r} was built for {self.n} dof but the problem's robot has "
                             f"{problem.dof}: pass dof={problem.dof}")


class CallableFactor(_CustomBase):
    """A unary factor ψ(z), z = q (on="q", r = n) or z = x = [q, q̇] (on="x", r = 2n).

    E_q[ψ] at a tap with marginal N(m, S) is Σ_p w_p ψ(m + L ξ_p), L = chol(S), by the planner's
    quadrature rule (or ``quadrature``); the natural-gradient moments g_z, H_z follow from the same
    nodes (SPEC §1), so ψ needs no derivatives of its own.

    Args:
        fn: callable ψ: (..., r) → (...,), batched over any leading shape, differentiable in its
            parameters where they should be learned. Or None and ``residual`` given.
        dof: n (an int, or a robot/problem with ``.dof``).
        on: "q" or "x".
        name: the cost part it is reported under (``result.costs[name]``); factors sharing a
            name add up.
        module: an ``nn.Module`` holding the parameters ``fn`` uses (registered as a submodule,
            so ``factor.parameters()`` and any enclosing module see them); an ``fn`` that is
            itself a module is registered as well.
        states: None (default): at every collision tap (interior support states and interpolated
            states); or a list of support-state indices (negative counts from the goal) where the
            factor applies, e.g. ``states=[7]`` for a via-point at t_7.
        quadrature: a rule (or "gh3", "sparse2", ...) for this factor only; None: the planner's.
        residual: callable e: (..., r) → (..., m) with ψ = ½‖e‖² instead of ``fn`` (what the
            GPMP2 baseline's Gauss–Newton needs).

    Example:
        >>> import torch
        >>> f = CallableFactor(lambda q: q.square().sum(-1), dof=2)
        >>> f.psi(torch.ones(5, 3, 2)).shape
        torch.Size([5, 3])
    """

    def __init__(self, fn=None, dof=None, on: str = "q", name: str = "custom", module=None, *, states=None,
                 quadrature=None, residual=None):
        super().__init__(fn, dof, on, name, module, quadrature, residual)
        self.rows = self.n if on == "q" else 2 * self.n
        if states is not None:
            states = [int(k) for k in (states if hasattr(states, "__iter__") else [states])]
            if not states:
                raise ValueError("states must list at least one support-state index (or be None for all taps)")
        self.states = states

    def psi(self, z: torch.Tensor) -> torch.Tensor:
        """ψ(z): (..., r) → (...,)."""
        return self._cost(z, lead=z.shape[:-1])

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.psi(z)

    def error(self, z: torch.Tensor) -> torch.Tensor:
        return self._residual(z, lead=z.shape[:-1])

    def taps_for(self, problem) -> Taps:
        """The problem's collision taps (states=None), or the chosen support states: support
        state k < N−1 is tap [I 0] of segment k, the goal N−1 is tap [0 I] of segment N−2."""
        self._check_problem(problem)
        if self.states is None:
            return problem.taps
        return self._cached_taps(problem, self._build_taps)

    def _build_taps(self, problem) -> Taps:
        N, n, D = problem.n_states, self.n, 2 * self.n
        idx = []
        for k in self.states:
            kk = k + N if k < 0 else k
            if not 0 <= kk < N:
                raise ValueError(f"factor {self.name!r}: state index {k} is outside 0..{N - 1} for N = {N}")
            idx.append(kk)
        kw = dict(dtype=problem.dtype, device=problem.device)
        eye, zero = torch.eye(D, **kw), torch.zeros(D, D, **kw)
        maps = torch.stack([torch.cat([eye, zero], 1), torch.cat([zero, eye], 1)])     # (2, D, 2D)
        mask = torch.zeros(N - 1, 2, dtype=torch.bool, device=problem.device)
        for kk in idx:
            if kk < N - 1:
                mask[kk, 0] = True
            else:
                mask[N - 2, 1] = True
        return custom_taps(maps, mask, n, N)


class PairFactor(_CustomBase):
    """A pairwise factor ψ(z_i, z_{i+1}) on every pair of consecutive support states i = 0 … N−2,
    z = q (on="q") or x (on="x").

    Its expectation is taken over the 2r-dimensional Gaussian marginal of [z_i; z_{i+1}] (built
    from Σ[i,i], Σ[i+1,i], Σ[i+1,i+1]), and g_z, H_z (2r × 2r) are scattered back onto the
    blocks (i, i), (i+1, i), (i+1, i+1) of the precision, so it stays block-tridiagonal.

    Args:
        fn: callable ψ(a, b): (..., r), (..., r) → (...,), the earlier and the later state.
        dof, on, name, module, residual: as for :class:`CallableFactor` (residual(a, b) → (..., m)).
        quadrature: rule over the 2r-dim pair marginal; default ``SparseGrid(3)`` (exact to
            degree 5, so the moments of a quadratic ψ are exact; 145 nodes for r = 4), because
            the planner's default tensor rule would have p^(2r) nodes.

    Example:
        >>> import torch
        >>> smooth = PairFactor(lambda a, b: (b - a).square().sum(-1), dof=2, on="q")
        >>> smooth.rows, smooth.psi(torch.zeros(3, 4)).shape
        (4, torch.Size([3]))
    """

    def __init__(self, fn=None, dof=None, on: str = "x", name: str = "custom", module=None, *,
                 quadrature=SparseGrid(level=3), residual=None):
        super().__init__(fn, dof, on, name, module, quadrature, residual)
        self.half = self.n if on == "q" else 2 * self.n
        self.rows = 2 * self.half

    def _split(self, z):
        if z.shape[-1] != self.rows:
            raise ValueError(f"pair factor {self.name!r} needs (..., {self.rows}) inputs [z_i; z_i+1], "
                             f"got {tuple(z.shape)}")
        return z[..., : self.half], z[..., self.half:]

    def psi(self, z: torch.Tensor) -> torch.Tensor:
        """ψ([z_i; z_{i+1}]): (..., 2r) → (...,)."""
        a, b = self._split(z)
        return self._cost(a, b, lead=z.shape[:-1])

    def forward(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        return self.psi(torch.cat([a, b], -1))

    def error(self, z: torch.Tensor) -> torch.Tensor:
        a, b = self._split(z)
        return self._residual(a, b, lead=z.shape[:-1])

    def taps_for(self, problem) -> Taps:
        """One map per segment: the rows of [x_i; x_{i+1}] holding [z_i; z_{i+1}]."""
        self._check_problem(problem)
        return self._cached_taps(problem, self._build_taps)

    def _build_taps(self, problem) -> Taps:
        N, n, D = problem.n_states, self.n, 2 * self.n
        kw = dict(dtype=problem.dtype, device=problem.device)
        eye2 = torch.eye(2 * D, **kw)
        rows = list(range(self.half)) + list(range(D, D + self.half))
        maps = eye2[rows].unsqueeze(0)                                        # (1, 2r, 2D)
        mask = torch.ones(N - 1, 1, dtype=torch.bool, device=problem.device)
        return custom_taps(maps, mask, n, N)
