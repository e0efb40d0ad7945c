"""GPMP2 baseline: the MAP trajectory of the same factor graph (Mukadam et al. 2018).

    x* = argmin_x  Σ_k ψ_k(x)   (boundaries + GP prior + obstacle/limit factors at the taps)

solved by Levenberg–Marquardt on the Gauss–Newton model. Linear factors contribute their exact
quadratic (H = P, g = P x − b); least-squares state factors ψ = ½‖e(z)‖² contribute
Mᵀ Jᵀ J M and Mᵀ Jᵀ e with J = ∂e/∂z: for sphere factors (obstacle, self-collision) the chain
rule ∂e/∂c · ∂c/∂q with the sphere-centre Jacobian ∂c/∂q computed once per iteration for all of
them (one forward-mode pass over the dof); for other factors from reverse-mode autograd, one
batched pass per residual row, vectorised over all taps.
Damping λ (per batch element) multiplies diag(H):  (H + λ diag H) dx = −g.

Shapes: B batch, N support states, D = 2n, J taps per segment.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, fields

import torch

from .. import checks
from ..factors import assemble, sphere_centers_jacobian
from ..linalg import BlockTridiag
from ..result import PlanResult
from ..seeds import check_init_mean, line_and_bridges
from ..threads import thread_budget

__all__ = ["GPMP2", "map_cost"]


def map_cost(problem, x: torch.Tensor, prior_scale: float = 1.0) -> dict:
    """MAP cost parts at trajectories x (B, N, D): prior (boundaries + GP), collision (and other
    state-factor names), total = their sum with the GP prior's part weighted by ``prior_scale``.
    dict of (B,) tensors."""
    out = {"prior": problem.prior_cost(x)}
    for k, v in problem.state_cost(x).items():
        out[k] = out.get(k, 0) + v
    out["total"] = sum(out.values())
    if prior_scale != 1.0:
        out["total"] = out["total"] + (prior_scale - 1.0) * problem.gp.cost(x)
    return out


def _residual_jacobian(factor, z: torch.Tensor, epsilon=None):
    """The unweighted error e(z) (M, r) and J = ∂e/∂z (M, r, rows) for z (M, rows), each row independent
    (``epsilon``: a sphere hinge's ε per row, (M, K), or None).

    Uses one reverse pass per residual component, summed over the M independent taps (the
    Jacobian of a sum over independent rows is the stack of row Jacobians)."""
    z = z.detach().requires_grad_(True)
    with torch.enable_grad():
        e = factor.error(z) if epsilon is None else factor.error(z, epsilon=epsilon)       # (M, r)
        r = e.shape[-1]
        eye = torch.eye(r, dtype=z.dtype, device=z.device)
        grads = torch.autograd.grad(e, z, grad_outputs=eye[:, None, :].expand(r, *e.shape).contiguous(),
                                    is_grads_batched=True, allow_unused=True)[0]   # (r, M, rows)
    if grads is None:
        grads = z.new_zeros(r, *z.shape)
    return e.detach(), grads.permute(1, 0, 2)


def _gauss_newton_terms(problem, f, x, centers=None):
    """(factor, JᵀW e (B, N−1, J, r), JᵀW J (B, N−1, J, r, r), Σ_taps ψ (B,)) of a least-squares
    state factor at its taps, ψ = ½ W ‖e‖² (the factor's ``error`` and ``weight``; the last is the
    factor's part of :func:`map_cost`, from the same residuals).

    centers: a dict shared by the factors of one call, holding for each ``sphere_robot`` (keyed
    on (robot, taps, rows)) its centres and their Jacobian at these taps, computed on first use."""
    taps = problem.taps_of(f)
    mask = taps.mask.to(x.dtype)
    z = taps.states(x)[..., : f.rows]                            # (B, N−1, J, rows)
    shape = z.shape[:-1]
    zf = z.reshape(-1, f.rows).detach()
    eps = problem.tap_epsilon(f, taps)                               # None or (B', N−1, J, K)
    if eps is not None:
        eps = eps.expand(*shape, eps.shape[-1]).reshape(-1, eps.shape[-1])
    if f.sphere_robot is not None:
        key = (id(f.sphere_robot), id(taps), f.rows)
        cache = {} if centers is None else centers
        if key not in cache:
            cache[key] = (taps,) + sphere_centers_jacobian(f.sphere_robot, zf)   # taps kept alive with its id
        _, c, jc = cache[key]
        e, Jz = (f.error_jacobian_from_centers(zf, c, jc) if eps is None
                 else f.error_jacobian_from_centers(zf, c, jc, epsilon=eps))
    else:
        e, Jz = _residual_jacobian(f, zf, eps)
    e = e.reshape(*shape, -1) * mask[..., None]
    Jz = Jz.reshape(*shape, -1, f.rows) * mask[..., None, None]
    W = torch.as_tensor(f.weight, dtype=x.dtype, device=x.device)
    psi = 0.5 * W * e.square().flatten(1).sum(-1)                                      # (B,)
    return f, W * (Jz.mT @ e.unsqueeze(-1)).squeeze(-1), W * (Jz.mT @ Jz), psi


@dataclass
class GPMP2:
    """Levenberg–Marquardt MAP planner on the GVI-MP factor graph.

    Args:
        iterations: most LM iterations.
        damping: initial λ (default 1e-5, GTSAM's, on which GPMP2 is built); multiplied by ``damping_up`` on a rejected step, divided by
            ``damping_down`` on an accepted one (per batch element).
        tol: stop an element when its relative cost decrease falls below tol.
        min_damping, max_damping: bounds on λ (an element whose λ exceeds the maximum stops).
        num_threads: torch threads during the solve (None: one thread for small CPU problems).
        progress: show a tqdm bar; callback: called as callback(it, x, costs) after each iteration;
            a true return value stops the solve there (e.g. once a plan passes a check).
        time_limit: seconds after which a solve stops iterating, at the end of the iteration that
            crossed it (None: no limit).
        prior_scale: the MAP objective weighs the GP prior factor by ``prior_scale`` (the start
            and goal factors and the state factors by 1): the MAP of the problem at qc /
            prior_scale; 1 is the problem's own factor graph. GPMP2's balance of smoothness
            against clearance: a MAP has no entropy term to keep it off the obstacles, so a prior
            tuned stiff for GVI-MP makes it cut corners; :func:`torch_gvimp.defaults.gpmp2_defaults`
            gives the per-robot value.

    Example:
        >>> import torch, torch_gvimp as tg
        >>> sdf = tg.SDFGrid.from_boxes([[0.0, 0.0]], [[2.0, 2.0]], origin=(-5, -5), shape=(101, 101), cell_size=0.1)
        >>> p = tg.Problem(tg.PointRobot(dim=2, radius=0.5), sdf, start=[-4, 0.2], goal=[4, 0.0], sigma_obs=0.01, epsilon=0.3)
        >>> r = tg.GPMP2(iterations=50).solve(p)
        >>> bool(r.collision_free[0])
        True
    """

    iterations: int = 50
    damping: float = 1e-5
    damping_up: float = 10.0
    damping_down: float = 10.0
    min_damping: float = 1e-9
    max_damping: float = 1e8
    tol: float = 1e-8
    num_threads: int | None = None
    progress: bool = False
    time_limit: float | None = None
    prior_scale: float = 1.0
    callback: object = field(default=None, repr=False)

    def __post_init__(self):
        c = checks
        c.integer("iterations", self.iterations, 0, c.MAX_ITERATIONS, "Levenberg–Marquardt iterations", 50)
        c.optional_positive("time_limit", self.time_limit, "seconds a solve may iterate (or None for no limit)", 2.5)
        c.positive("prior_scale", self.prior_scale, "weight of the GP prior in the MAP objective", 1.0)
        c.positive("damping", self.damping, "initial Levenberg–Marquardt damping λ", "1.0e-5")
        c.positive("damping_up", self.damping_up, "λ factor after a rejected step", 10)
        c.positive("damping_down", self.damping_down, "λ divisor after an accepted step", 10)
        c.positive("min_damping", self.min_damping, "lower bound on λ", "1.0e-9")
        c.positive("max_damping", self.max_damping, "upper bound on λ", "1.0e8")
        c.nonnegative("tol", self.tol, "relative cost decrease that stops an element", "1.0e-8")
        if self.num_threads is not None:
            c.integer("num_threads", self.num_threads, 0, None, "torch threads during the solve (0: leave torch's)", 1)

    def settings(self) -> dict:
        """Every constructor argument but the callback and the progress bar, plus ``planner: "gpmp2"``."""
        return {"planner": "gpmp2", **{f.name: getattr(self, f.name) for f in fields(self)
                                       if f.name not in ("callback", "progress")}}

    def gauss_newton(self, problem, x: torch.Tensor):
        """g (B, N, D) and the Gauss–Newton H (BlockTridiag) of the MAP objective (with
        ``prior_scale``) at trajectories x (B, N, D)."""
        g, H, _ = self.gauss_newton_and_cost(problem, x)
        return g, H

    def gauss_newton_and_cost(self, problem, x: torch.Tensor):
        """g (B, N, D), the Gauss–Newton H (BlockTridiag) and the :func:`map_cost` parts (dict of
        (B,)) at trajectories x (B, N, D), the costs from the same residuals as g and H (one
        evaluation of the state factors for both)."""
        centers: dict = {}                  # sphere centres and ∂c/∂q, once per robot for this x
        terms = [_gauss_newton_terms(problem, f, x, centers) for f in problem.state_factors]
        g, diag, lower = assemble(problem, x, (t[:3] for t in terms))
        cost = {"prior": problem.prior_cost(x)}
        for f, _, _, psi in terms:
            cost[f.name] = cost.get(f.name, 0) + psi
        cost["total"] = sum(cost.values())
        extra = float(self.prior_scale) - 1.0
        if extra != 0.0:                    # the GP prior's share, weighted by prior_scale
            gd, gl = problem.gp.hessian_blocks(x.shape[0], problem.n_states)
            g, diag, lower = g + extra * problem.gp.gradient(x), diag + extra * gd, lower + extra * gl
            cost["total"] = cost["total"] + extra * problem.gp.cost(x)
        return g, BlockTridiag(diag, lower), cost

    def solve(self, problem, init_mean: torch.Tensor | None = None, seeds: int = 1, generator=None,
              seed_std: float = 1.0) -> PlanResult:
        """MAP plan. init_mean: (B, N, D) or (N, D) (default: straight line, plus GP-bridge
        perturbations for seeds > 1). Returns a PlanResult whose ``precision`` is the
        Gauss–Newton Hessian at the solution (the Laplace approximation) and whose ``costs`` are
        the MAP cost parts (total = prior + collision [+ limits]; ``entropy`` = ½ log det H is
        reported but not part of the total)."""
        B = seeds * problem.batch_size if init_mean is None else (1 if torch.as_tensor(init_mean).ndim == 2 else len(init_mean))
        work = B * problem.n_states * problem.taps.num_taps * getattr(problem.robot, "num_spheres", 1)
        with thread_budget(self.num_threads, work, problem.device):
            return self._solve(problem, init_mean, seeds, generator, seed_std)

    def _solve(self, problem, init_mean, seeds, generator, seed_std) -> PlanResult:
        t0 = time.perf_counter()
        if init_mean is None:
            x = line_and_bridges(problem, seeds, seed_std, generator)
        else:
            x = check_init_mean(problem, init_mean).detach()
        B = x.shape[0]
        if problem.batch_size not in (1, B):
            problem = problem.repeat(B // problem.batch_size)
        lam = torch.full((B,), self.damping, dtype=x.dtype, device=x.device)
        # one evaluation of the state factors per iteration: at x_new, g, H and the cost together;
        # an element that rejects its step keeps its g and H (the factors act per element)
        g, H, cost = self.gauss_newton_and_cost(problem, x)
        hist = {k: [v.detach()] for k, v in cost.items()}
        hist["damping"] = [lam.clone()]
        done = torch.zeros(B, dtype=torch.bool, device=x.device)
        it_done = 0
        bar = None
        if self.progress:
            from tqdm.auto import tqdm
            bar = tqdm(total=self.iterations, desc="GPMP2", leave=False)
        for it in range(self.iterations):
            dH = torch.diagonal(H.diag, dim1=-2, dim2=-1)
            damped = BlockTridiag(H.diag + (lam[:, None, None] * dH).diag_embed(), H.lower)
            dx = -damped.solve(g)
            dx = torch.where(torch.isfinite(dx), dx, torch.zeros_like(dx))
            x_new = x + dx
            g_new, H_new, c_new = self.gauss_newton_and_cost(problem, x_new)
            better = (c_new["total"] < cost["total"]) & ~done
            rel = (cost["total"] - c_new["total"]) / cost["total"].abs().clamp_min(1e-30)
            b3 = better[:, None, None]
            x = torch.where(b3, x_new, x)
            g = torch.where(b3, g_new, g)
            H = BlockTridiag(torch.where(b3[..., None], H_new.diag, H.diag),
                             torch.where(b3[..., None], H_new.lower, H.lower))
            cost = {k: torch.where(better, c_new[k], v) for k, v in cost.items()}
            lam = torch.where(better, (lam / self.damping_down).clamp_min(self.min_damping),
                              torch.where(done, lam, lam * self.damping_up))
            done = done | (better & (rel < self.tol)) | (lam > self.max_damping)
            for k, v in cost.items():
                hist[k].append(v.detach())
            hist["damping"].append(lam.clone())
            it_done = it + 1
            if bar is not None:
                bar.set_postfix(total=f"{float(cost['total'].min()):.4g}")
                bar.update(1)
            stop = bool(self.callback(it, x, cost)) if self.callback is not None else False
            if stop or bool(done.all()) or (self.time_limit is not None and time.perf_counter() - t0 >= self.time_limit):
                break
        if bar is not None:
            bar.close()
        chol = H.factor()
        cov_diag, cov_lower = chol.selected_inverse()
        costs = dict(cost)
        costs["entropy"] = 0.5 * chol.logdet()
        history = {k: torch.stack(v) for k, v in hist.items()}
        return PlanResult(mean=x, precision=H, marginal_covariances=cov_diag, costs=costs, history=history,
                          converged=done, iterations=it_done, problem=problem, temperature=1.0,
                          wall_time=time.perf_counter() - t0, settings=self.settings(), cov_lower=cov_lower)
