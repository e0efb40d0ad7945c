"""The GVI-MP planner: natural-gradient descent on (μ, Λ) with per-element backtracking.

One iteration at temperature T (SPEC §1, paper eqs. ngd_step, deltaSigma, backtracking):

    g = (1/T) Σ_k M_kᵀ g_k,   H = (1/T) Σ_k M_kᵀ H_k M_k          (block-tridiagonal)
    dΛ = H − Λ,               dμ = −H⁻¹ g
    try s = γ^b, b = 1, 2, …, backtracks: accept the first (μ + s dμ, Λ + s dΛ) that is
    positive definite and lowers V; each batch element keeps its own step and convergence flag.

The first ``low_temp_iterations`` run at ``temperature``, the rest at ``high_temperature`` (low
temperature planning, then high temperature re-planning).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, fields

import torch

from .. import checks
from ..linalg import BlockTridiag
from ..quadrature import QuadratureRule, as_rule, default_quadrature
from ..result import PlanResult
from ..seeds import check_init_mean, line_and_bridges
from ..threads import thread_budget
from .evaluate import DEFAULT_CHUNK_NODES, evaluate, natural_gradient

__all__ = ["GVIPlanner"]


@dataclass
class GVIPlanner:
    """Gaussian variational inference motion planner (Yu & Chen).

    Args:
        temperature: T of the first ``low_temp_iterations`` iterations.
        high_temperature: T of the remaining iterations (None: stay at ``temperature``).
        low_temp_iterations: iterations at the low temperature.
        iterations: total iterations.
        step_size: γ; backtracking tries s = γ, γ², …
        backtracks: most step sizes tried per iteration.
        quadrature: rule for the state factors (default: :func:`default_quadrature` of the dof).
        init_precision: Λ₀ = init_precision·I.
        hessian: "psd" (default; each obstacle factor's H_k replaced by its PSD part) or "stein"
            (the paper's plain quadrature Hessian, can be indefinite).
        tol: an element converges when its accepted step satisfies max|s dμ| ≤ tol (1 + max|μ|)
            and max|s dΛ| ≤ tol max|Λ|, or when no step size lowers V.
        seed_std: scale of the GP-bridge perturbation of seeds 1…B−1.
        differentiable: fixed step s = γ every iteration, no line search and no early stop, so
            autograd follows the unrolled iterations (the PSD variant keeps Λ positive definite
            for any s ∈ (0, 1]).
        chunk_nodes: quadrature nodes per robot/SDF call (memory bound).
        progress: show a tqdm bar.
        num_threads: torch threads during the solve (None: one thread for small CPU problems, see
            :mod:`torch_gvimp.threads`; 0: leave torch's setting).
        callback: called as callback(it, mean, precision, evaluation) after every iteration.
        time_limit: seconds after which a solve stops iterating, at the end of the iteration that
            crossed it (None: no limit; ``differentiable`` solves ignore it, so autograd always
            sees the same iterations).

    Example:
        >>> import torch, torch_gvimp as tg
        >>> sdf = tg.SDFGrid.from_boxes([[0.0, 0.0]], [[2.0, 2.0]], origin=(-5, -5), shape=(101, 101), cell_size=0.1)
        >>> p = tg.Problem(tg.PointRobot(dim=2, radius=0.5), sdf, start=[-4, 0.2], goal=[4, 0.0], sigma_obs=0.01, epsilon=0.3)
        >>> r = tg.GVIPlanner(iterations=10, low_temp_iterations=6).solve(p)
        >>> bool(r.collision_free[0])
        True
    """

    temperature: float = 10.0
    high_temperature: float | None = 100.0
    low_temp_iterations: int = 6
    iterations: int = 15
    step_size: float = 0.45
    backtracks: int = 10
    quadrature: QuadratureRule | str | None = None
    init_precision: float = 20.0
    hessian: str = "psd"
    tol: float = 1e-10
    seed_std: float = 1.0
    differentiable: bool = False
    chunk_nodes: int = DEFAULT_CHUNK_NODES
    progress: bool = False
    num_threads: int | None = None
    time_limit: float | None = None
    callback: object = field(default=None, repr=False)

    def __post_init__(self):
        c = checks
        c.optional_positive("time_limit", self.time_limit, "seconds a solve may iterate (or None for no limit)", 2.5)
        c.positive("temperature", self.temperature, "the temperature T of the first phase", 10)
        c.optional_positive("high_temperature", self.high_temperature,
                            "the temperature of the re-planning phase (or None to stay at temperature)", 100)
        c.integer("low_temp_iterations", self.low_temp_iterations, 0, None, "iterations at the low temperature", 6)
        c.integer("iterations", self.iterations, 0, c.MAX_ITERATIONS, "total iterations", 15)
        c.unit_step("step_size", self.step_size, "backtracking tries step_size, step_size², ...", 0.45)
        c.integer("backtracks", self.backtracks, 1, None, "step sizes tried per iteration", 10)
        c.positive("init_precision", self.init_precision, "Λ₀ = init_precision·I", 20)
        c.choice("hessian", self.hessian, ("psd", "stein"),
                 "psd (the default, robust) or stein (the paper's plain quadrature Hessian)")
        c.nonnegative("tol", self.tol, "convergence tolerance", "1.0e-10")
        c.nonnegative("seed_std", self.seed_std, "scale of the GP-bridge perturbations", 1.0)
        c.integer("chunk_nodes", self.chunk_nodes, 1, None, "quadrature nodes per robot/SDF call", DEFAULT_CHUNK_NODES)
        if self.num_threads is not None:
            c.integer("num_threads", self.num_threads, 0, None, "torch threads during the solve (0: leave torch's)", 1)
        if self.quadrature is not None:
            try:
                self.quadrature = as_rule(self.quadrature)
            except ValueError:
                raise c.SettingError("quadrature", f"unknown quadrature rule {self.quadrature!r}",
                                     "use gh<degree> (e.g. gh6), sparse<level> (e.g. sparse2) or sphere3") from None

    # ------------------------------------------------------------------ schedule
    def temperature_at(self, it: int) -> float:
        """Temperature of iteration it (0-based)."""
        if self.high_temperature is None or it < self.low_temp_iterations:
            return self.temperature
        return self.high_temperature

    def rule_for(self, problem) -> QuadratureRule:
        return self.quadrature if self.quadrature is not None else default_quadrature(problem.dof)

    def settings(self) -> dict:
        """Every constructor argument but the callback and the progress bar, as plain data (the
        quadrature rule by its repr): what a saved result records about its planner."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("callback", "progress")}
        out["quadrature"] = repr(self.quadrature)
        return out

    # ------------------------------------------------------------------ solve
    def solve(self, problem, seeds: int = 1, init_mean: torch.Tensor | None = None,
              init_precision: BlockTridiag | None = None, generator: torch.Generator | None = None) -> PlanResult:
        """Plan: returns a :class:`PlanResult` with B = problem.batch_size × seeds elements
        (or B = init_mean.shape[0]).

        Args:
            problem: the :class:`~torch_gvimp.Problem`.
            seeds: plans per problem; seed 0 is the straight line, the others add GP-bridge samples.
            init_mean: (B, N, D) or (N, D) initial means instead of seeds (a (B, N, n) tensor of
                configurations gets finite-difference velocities).
            init_precision: initial Λ (default init_precision·I).
            generator: torch.Generator for the seed perturbations.
        """
        if not isinstance(seeds, int) or seeds < 1:
            raise ValueError(f"seeds must be an integer >= 1, got {seeds!r}")
        B = problem.batch_size * seeds if init_mean is None else (1 if torch.as_tensor(init_mean).ndim == 2 else len(init_mean))
        rule = self.rule_for(problem)
        work = B * problem.n_states * problem.taps.num_taps * rule.num_nodes(problem.dof) * getattr(problem.robot, "num_spheres", 1)
        with thread_budget(self.num_threads, work, problem.device):
            return self._solve(problem, seeds, init_mean, init_precision, generator)

    def _solve(self, problem, seeds, init_mean, init_precision, generator) -> PlanResult:
        t0 = time.perf_counter()
        dtype, device = problem.dtype, problem.device
        if init_mean is None:
            mean = line_and_bridges(problem, seeds, self.seed_std, generator)
        else:
            mean = check_init_mean(problem, init_mean)
        B, N, D = mean.shape
        if problem.batch_size not in (1, B):
            if B % problem.batch_size:
                raise ValueError(f"{B} initial means do not divide among {problem.batch_size} problems")
            problem = problem.repeat(B // problem.batch_size)
        rule = self.rule_for(problem)
        if init_precision is None:
            prec = BlockTridiag.identity(B, N, D, self.init_precision, dtype=dtype, device=device)
        else:
            prec = init_precision.to(dtype=dtype, device=device)
            if prec.batch_size == 1 and B > 1:
                prec = BlockTridiag(prec.diag.expand(B, -1, -1, -1).clone(), prec.lower.expand(B, -1, -1, -1).clone())
            if prec.diag.shape != (B, N, D, D):
                raise ValueError(f"init_precision blocks {tuple(prec.diag.shape)} do not match (B, N, D, D) = {(B, N, D, D)}")

        ev_kw = dict(chunk_nodes=self.chunk_nodes)
        T = self.temperature_at(0)
        ev = evaluate(problem, mean, prec, T, rule, **ev_kw)
        converged = torch.zeros(B, dtype=torch.bool, device=device)
        hist = {k: [v.detach()] for k, v in ev.costs.items()}
        hist["temperature"] = [torch.full((B,), T, dtype=dtype, device=device)]
        hist["step"] = [torch.zeros(B, dtype=dtype, device=device)]
        bar = None
        if self.progress:
            from tqdm.auto import tqdm
            bar = tqdm(total=self.iterations, desc="GVI-MP", leave=False)
        it_done = 0
        for it in range(self.iterations):
            T_new = self.temperature_at(it)
            if T_new != T:
                T = T_new
                ev = evaluate(problem, mean, prec, T, rule, **ev_kw)
                converged = torch.zeros_like(converged)
            if self.differentiable:
                mean, prec, ev, step = self._fixed_step(problem, mean, prec, ev, T, rule, ev_kw)
            else:
                mean, prec, ev, step, converged = self._line_search(problem, mean, prec, ev, T, rule, ev_kw, converged)
            it_done = it + 1
            for k, v in ev.costs.items():
                hist[k].append(v.detach())
            hist["temperature"].append(torch.full((B,), T, dtype=dtype, device=device))
            hist["step"].append(step.detach())
            if bar is not None:
                bar.set_postfix(T=T, total=f"{float(ev.costs['total'].min()):.4g}")
                bar.update(1)
            if self.callback is not None:
                self.callback(it, mean, prec, ev)
            if not self.differentiable and bool(converged.all()) and (
                    self.high_temperature is None or it + 1 >= self.low_temp_iterations):
                break
            if (not self.differentiable and self.time_limit is not None
                    and time.perf_counter() - t0 >= self.time_limit):
                break
        if bar is not None:
            bar.close()
        history = {k: torch.stack(v) for k, v in hist.items()}
        return PlanResult(mean=mean, precision=prec, marginal_covariances=ev.cov_diag, costs=ev.costs, history=history,
                          converged=converged, iterations=it_done, problem=problem, temperature=T,
                          wall_time=time.perf_counter() - t0, settings=self.settings(), cov_lower=ev.cov_lower)

    def _step_direction(self, problem, mean, prec, ev, T):
        g, H = natural_gradient(problem, mean, ev, T, self.hessian)
        chol = H.factor()
        dmu = -chol.solve(g)
        if self.hessian == "stein" and not bool(chol.ok.all()):
            general = -H.solve_general(g)
            dmu = torch.where(chol.ok[:, None, None], dmu, general)
        return dmu, H

    def _fixed_step(self, problem, mean, prec, ev, T, rule, ev_kw):
        dmu, H = self._step_direction(problem, mean, prec, ev, T)
        s = self.step_size
        mean = mean + s * dmu
        prec = prec.lerp(H, s)
        ev = evaluate(problem, mean, prec, T, rule, **ev_kw)
        return mean, prec, ev, torch.full((mean.shape[0],), s, dtype=mean.dtype, device=mean.device)

    def _line_search(self, problem, mean, prec, ev, T, rule, ev_kw, converged):
        B = mean.shape[0]
        dmu, H = self._step_direction(problem, mean, prec, ev, T)
        dmu = torch.where(torch.isfinite(dmu), dmu, torch.zeros_like(dmu))
        active = ~converged
        accepted = torch.zeros_like(converged)
        step = torch.zeros(B, dtype=mean.dtype, device=mean.device)
        V0 = ev.costs["total"]
        # V is a sum of parts of different sizes; a change below its rounding error is no change,
        # so "lowers V" is read as "does not rise above V0's rounding error" (this lets the exact
        # linear-Gaussian case converge to machine precision instead of stalling at ~1e-8).
        roundoff = 16 * torch.finfo(mean.dtype).eps * sum(v.detach().abs() for k, v in ev.costs.items() if k != "total")
        new_mean, new_prec, new_ev = mean, prec, ev
        for b in range(1, self.backtracks + 1):
            s = self.step_size ** b
            todo = active & ~accepted
            if b == 1 and bool(todo.all()):
                cand_mean = mean + s * dmu
                cand_prec = prec.lerp(H, s)
                cand = evaluate(problem, cand_mean, cand_prec, T, rule, **ev_kw)
                V = cand.costs["total"]
                acc = todo & cand.ok & torch.isfinite(V) & (V <= V0 + roundoff)
                if bool(acc.all()):
                    # the common case: every element takes the first step; nothing to merge
                    new_mean, new_prec, new_ev = cand_mean, cand_prec, cand
                    step = torch.full_like(step, s)
                    accepted = acc
                    break
                idx = torch.arange(B, device=mean.device)
            else:
                # only the elements still searching are evaluated (one stuck seed does not make
                # the whole batch pay for its backtracking)
                idx = todo.nonzero().squeeze(1)
                sub_problem = problem.subset(idx) if problem.batch_size > 1 else problem
                cand_mean = mean[idx] + s * dmu[idx]
                cand_prec = prec.index(idx).lerp(H.index(idx), s)
                cand = evaluate(sub_problem, cand_mean, cand_prec, T, rule, **ev_kw)
                V = cand.costs["total"]
                acc = cand.ok & torch.isfinite(V) & (V <= V0[idx] + roundoff[idx])
            took = idx[acc]
            if took.numel():
                new_mean = new_mean.index_copy(0, took, cand_mean[acc])
                new_prec = new_prec.put(took, cand_prec.index(acc))
                new_ev = new_ev.put(took, cand.take(acc))
                step = step.index_fill(0, took, s)
                accepted = accepted.index_fill(0, took, True)
            if not bool((active & ~accepted).any()):
                break
        # Λ entries are compared with sqrt(Λ_aa Λ_bb), their Cauchy–Schwarz scale (scale free)
        mu_scale = 1 + mean.abs().flatten(1).amax(-1)
        dmu_max = (step[:, None, None] * dmu).abs().flatten(1).amax(-1)
        dd = torch.diagonal(prec.diag, dim1=-2, dim2=-1).abs().sqrt()                  # (B, N, D)
        rel_d = ((H.diag - prec.diag).abs() / (dd[..., :, None] * dd[..., None, :])).flatten(1).amax(-1)
        if H.lower.numel():
            rel_l = ((H.lower - prec.lower).abs() / (dd[:, 1:, :, None] * dd[:, :-1, None, :])).flatten(1).amax(-1)
            rel_d = torch.maximum(rel_d, rel_l)
        small = (dmu_max <= self.tol * mu_scale) & (step * rel_d <= self.tol)
        converged = converged | (active & ~accepted) | (accepted & small)
        return new_mean, new_prec, new_ev, step, converged
