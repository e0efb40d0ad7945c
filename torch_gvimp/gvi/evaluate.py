"""The GVI objective and its natural-gradient ingredients for a Gaussian q = N(μ, Λ⁻¹).

    V(μ, Λ) = (1/T) Σ_k E_q[ψ_k] + ½ log det Λ                              (SPEC §1)

Linear factors (boundaries, GP prior) use closed forms; state factors (obstacles, limits, custom)
use a quadrature rule over the Gaussian marginal of each tapped state z = M [x_i; x_{i+1}]:
nodes z_p = m + L ξ_p, L = chol(Σ_z).  With E = Σ_p w_p ψ(z_p), Eξ = Σ_p w_p ξ_p ψ(z_p) and
Eξξ = Σ_p w_p ξ_p ξ_pᵀ ψ(z_p), the per-tap derivatives of the paper (eqs. deriv1_k, deriv2_k) are

    g_z = Σ_z⁻¹ E[(z − m) ψ] = L⁻ᵀ Eξ,
    H_z = Σ_z⁻¹ E[(z − m)(z − m)ᵀ ψ] Σ_z⁻¹ − Σ_z⁻¹ E[ψ] = L⁻ᵀ (Eξξ − E·I) L⁻¹.

Shapes: B batch, N support states, D = 2n, J taps per segment, r rows of a factor, P nodes.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields

import torch

from ..factors import assemble
from ..linalg import BlockTridiag
from ..quadrature import as_rule, default_quadrature

__all__ = ["Evaluation", "evaluate", "objective", "DEFAULT_CHUNK_NODES"]

#: Quadrature nodes (taps × nodes × batch) evaluated in one robot/SDF call before chunking.
DEFAULT_CHUNK_NODES = 262_144


@dataclass
class Moments:
    """Quadrature moments of one state factor at every tap.

    scale_tril: (B, N−1, J, r, r) L of the tap marginals; e: (B, N−1, J) E[ψ];
    e_xi: (B, N−1, J, r); e_xixi: (B, N−1, J, r, r)."""

    scale_tril: torch.Tensor
    e: torch.Tensor
    e_xi: torch.Tensor
    e_xixi: torch.Tensor


@dataclass
class ClosedMoments:
    """Closed-form moments of a state factor with ``closed_form = True`` at every tap.

    e: (B, N−1, J) E[ψ]; grad: (B, N−1, J, r) E[∇ψ]; hess: (B, N−1, J, r, r) E[∇²ψ]
    (zero at inactive taps). By Stein's lemma these equal the quadrature forms g_z and H_z."""

    e: torch.Tensor
    grad: torch.Tensor
    hess: torch.Tensor


def _map_moments(fn, a, b=None):
    """fn applied field by field to moments a (and b of the same kind)."""
    return type(a)(*(fn(getattr(a, f.name), None if b is None else getattr(b, f.name)) for f in fields(a)))


@dataclass
class Evaluation:
    """V and everything the natural-gradient step needs, at one (μ, Λ).

    costs: dict of (B,) tensors (prior, collision, entropy, total, and one per extra factor name);
    ok: (B,) Λ positive definite; cov_diag (B, N, D, D), cov_lower (B, N−1, D, D): blocks of Σ;
    moments: per state factor, or None when derivatives were not requested."""

    costs: dict
    ok: torch.Tensor
    cov_diag: torch.Tensor
    cov_lower: torch.Tensor
    moments: list | None = field(default=None)

    def _map(self, fn, other=None) -> "Evaluation":
        moments = None
        if self.moments is not None:
            moments = [_map_moments(fn, a, None if other is None else b)
                       for a, b in zip(self.moments, self.moments if other is None else other.moments)]
        pick = (lambda k, v: fn(v, None if other is None else other.costs[k]))
        return Evaluation({k: pick(k, v) for k, v in self.costs.items()},
                          fn(self.ok, None if other is None else other.ok),
                          fn(self.cov_diag, None if other is None else other.cov_diag),
                          fn(self.cov_lower, None if other is None else other.cov_lower), moments)

    def take(self, idx) -> "Evaluation":
        """The batch elements idx (index tensor or bool mask)."""
        return self._map(lambda a, _: a[idx])

    def put(self, idx: torch.Tensor, sub: "Evaluation") -> "Evaluation":
        """A copy with batch elements idx (index tensor) replaced by those of sub."""
        return self._map(lambda a, b: a.index_copy(0, idx, b), sub)


def share_key(taps, factor, rule):
    """Factors with equal keys are evaluated at the same quadrature nodes (the same taps object,
    rows and rule), so they share the nodes and, for factors of one ``sphere_robot``, the sphere
    centres; None for a closed-form factor. The caller keeps ``taps`` alive while keys are compared
    (the key holds its id)."""
    if factor.closed_form:
        return None
    return (id(taps), factor.rows, id(factor.quadrature or rule))


def node_psi(factors, nodes: torch.Tensor, epsilons=None) -> list:
    """ψ of each factor at the same nodes (..., rows) → list of (...,).

    The one per-evaluation cache of sphere centres: c(nodes) is computed once per
    ``sphere_robot`` (keyed on the robot object, for these nodes only) and handed to each
    factor's ``psi_from_centers``; other factors get ``psi(nodes)``. ``epsilons``: one entry per
    factor, None or the sphere hinge's ε at these nodes (broadcasting against (..., K), see
    :meth:`~torch_gvimp.Problem.tap_epsilon`)."""
    centers = {}
    out = []
    epsilons = [None] * len(factors) if epsilons is None else epsilons
    for f, eps in zip(factors, epsilons):
        robot = f.sphere_robot
        if robot is None:
            out.append(f.psi(nodes) if eps is None else f.psi(nodes, epsilon=eps))
            continue
        c = centers.get(id(robot))
        if c is None:
            c = centers[id(robot)] = robot.sphere_centers(nodes)
        out.append(f.psi_from_centers(nodes, c) if eps is None else f.psi_from_centers(nodes, c, epsilon=eps))
    return out


def _factor_moments(problem, factor, mean, cov_diag, cov_lower, rule, want_moments: bool, chunk_nodes: int):
    """E[ψ] per tap (B, N−1, J) and, if asked, the moments for the derivatives."""
    return _group_moments(problem, [factor], mean, cov_diag, cov_lower, rule, want_moments, chunk_nodes)[0]


def _group_moments(problem, factors, mean, cov_diag, cov_lower, rule, want_moments: bool, chunk_nodes: int):
    """[(E[ψ] per tap (B, N−1, J), moments or None)] of factors sharing one :func:`share_key`
    (a closed-form factor alone): the marginals, their Cholesky factors and the nodes are formed
    once, and ψ of every factor is taken at the same nodes (:func:`node_psi`)."""
    factor = factors[0]
    taps = problem.taps_of(factor)
    rule = factor.quadrature or rule                                    # a factor may bring its own rule
    zm, zc = taps.marginals(mean, cov_diag, cov_lower, factor.rows)      # (B, S, J, r), (B, S, J, r, r)
    if factor.closed_form:                                                # exact, no quadrature
        mask = taps.mask.to(mean.dtype)                                   # (S, J)
        e, g, h = factor.gaussian_moments(zm, zc, want_moments)
        e = e * mask
        if not want_moments:
            return [(e, None)]
        return [(e, ClosedMoments(e, g * mask[..., None], h * mask[..., None, None]))]
    L, info = torch.linalg.cholesky_ex(zc)
    eye = torch.eye(factor.rows, dtype=zc.dtype, device=zc.device)
    L = torch.where((info == 0)[..., None, None], L, eye)
    xi, w = rule.nodes(factor.rows, dtype=mean.dtype, device=mean.device)  # (P, r), (P,)
    mask = taps.mask.to(mean.dtype)                                         # (S, J)
    B, S, J, r = zm.shape
    P = xi.shape[0]
    xiT = xi.T.contiguous()                                                 # (r, P)
    xixi = (xi[:, :, None] * xi[:, None, :]).reshape(P, r * r)              # (P, r²) ξ ξᵀ per node
    # chunk over segments so that B·s·J·P nodes per call stay below chunk_nodes
    per_seg = max(B * J * P, 1)
    step = max(1, min(S, chunk_nodes // per_seg))
    es, exis, exixis = ([[] for _ in factors] for _ in range(3))
    eps = [problem.tap_epsilon(f, taps) for f in factors]                     # None or (B', S, J, K)
    for s0 in range(0, S, step):
        sl = slice(s0, s0 + step)
        nodes = zm[:, sl, :, None, :] + (L[:, sl] @ xiT).mT                            # (B, s, J, P, r)
        eps_sl = [None if e is None else e[:, sl, :, None, :] for e in eps]
        for k, psi in enumerate(node_psi(factors, nodes, eps_sl)):
            wpsi = psi * mask[sl, :, None] * w                                           # (B, s, J, P)
            es[k].append(wpsi.sum(-1))
            if want_moments:
                exis[k].append(wpsi @ xi)                                                # (B, s, J, r)
                exixis[k].append((wpsi @ xixi).unflatten(-1, (r, r)))                    # (B, s, J, r, r)
    out = []
    for k in range(len(factors)):
        e = torch.cat(es[k], 1)
        out.append((e, Moments(L, e, torch.cat(exis[k], 1), torch.cat(exixis[k], 1)) if want_moments else None))
    return out


def state_factor_moments(problem, mean, cov_diag, cov_lower, rule, want_moments: bool = True,
                         chunk_nodes: int = DEFAULT_CHUNK_NODES) -> list:
    """[(E[ψ] per tap (B, N−1, J), moments or None)] of every state factor, in the order of
    ``problem.state_factors``; factors that share their nodes (:func:`share_key`) are evaluated
    together, so the robot's sphere centres are computed once for the obstacle and the
    self-collision factor."""
    groups: dict = {}
    order = []
    taps = [problem.taps_of(f) for f in problem.state_factors]      # alive while ids are compared
    for i, f in enumerate(problem.state_factors):
        key = share_key(taps[i], f, rule)
        if key is None:
            order.append([i])
        elif key in groups:
            groups[key].append(i)
        else:
            groups[key] = [i]
            order.append(groups[key])
    out = [None] * len(problem.state_factors)
    for idx in order:
        res = _group_moments(problem, [problem.state_factors[i] for i in idx], mean, cov_diag, cov_lower, rule,
                             want_moments, chunk_nodes)
        for i, r in zip(idx, res):
            out[i] = r
    return out


def evaluate(problem, mean: torch.Tensor, precision: BlockTridiag, temperature, rule, *,
             want_moments: bool = True, chunk_nodes: int = DEFAULT_CHUNK_NODES) -> Evaluation:
    """Evaluate V(μ, Λ) and its parts at temperature T.

    Args:
        problem: a :class:`~torch_gvimp.Problem`.
        mean: (B, N, D) μ.
        precision: Λ as a BlockTridiag with (B, N, D, D) blocks.
        temperature: T > 0, a float or a (B,) tensor.
        rule: quadrature rule for the state factors.
    Returns:
        :class:`Evaluation`; costs prior/collision/... are the (1/T)-weighted parts, so that
        total = Σ parts + entropy.
    """
    chol = precision.factor()
    cov_diag, cov_lower = chol.selected_inverse()
    invT = 1.0 / torch.as_tensor(temperature, dtype=mean.dtype, device=mean.device)
    costs = {"prior": invT * problem.expected_prior_cost(mean, cov_diag, cov_lower)}
    moments = [] if want_moments else None
    for f, (e, m) in zip(problem.state_factors,
                         state_factor_moments(problem, mean, cov_diag, cov_lower, rule, want_moments, chunk_nodes)):
        costs[f.name] = costs.get(f.name, 0) + invT * e.sum((-1, -2))
        if want_moments:
            moments.append(m)
    costs["entropy"] = 0.5 * chol.logdet()
    total = sum(v for k, v in costs.items())
    costs["total"] = total
    return Evaluation(costs, chol.ok, cov_diag, cov_lower, moments)


class _PSDPart(torch.autograd.Function):
    """S₊ = V max(Λ, 0) Vᵀ of a symmetric S = V Λ Vᵀ, with a backward that stays finite.

    torch.linalg.eigh's own backward divides by λ_i − λ_j and returns NaN for repeated
    eigenvalues (e.g. H_z = 0 at every tap away from the obstacles). The derivative of the
    matrix function f(S) = S₊ is the Daleckii–Krein form  dS₊ = V (F ∘ (Vᵀ dS V)) Vᵀ  with the
    divided differences F_ij = (f(λ_i) − f(λ_j)) / (λ_i − λ_j), and F_ij = f'(λ_i) where
    λ_i = λ_j: 1 where both eigenvalues are positive, 0 where neither is, λ₊ / |λ_i − λ_j| ∈ (0, 1]
    where the signs differ (its denominator is then ≥ the positive eigenvalue). F is symmetric,
    so the backward has the same form.

    At an eigenvalue 0, f is not differentiable; this happens generically here (an axis-aligned
    box face makes the obstacle cost constant along the face, so H_z has an exact zero
    eigenvalue, computed as ±1e-13). Eigenvalues within √eps·max|λ| of 0 are taken as 0 and get
    f'(0) = ½: the derivative of (f(S + tE) − f(S − tE)) / 2t, which is linear in E, so the
    gradient then equals what central finite differences measure."""

    @staticmethod
    def forward(ctx, S):
        evals, evecs = torch.linalg.eigh(S)
        ctx.save_for_backward(evals, evecs)
        return (evecs * evals.clamp_min(0).unsqueeze(-2)) @ evecs.mT

    @staticmethod
    def backward(ctx, grad):
        evals, evecs = ctx.saved_tensors
        tol = torch.finfo(evals.dtype).eps ** 0.5 * evals.abs().amax(-1, keepdim=True)
        lam = torch.where(evals.abs() <= tol, torch.zeros_like(evals), evals)
        fprime = torch.where(lam > 0, 1.0, torch.where(lam < 0, 0.0, 0.5)).to(evals.dtype)
        li, lj = lam.unsqueeze(-1), lam.unsqueeze(-2)
        same = li == lj
        den = torch.where(same, torch.ones_like(li - lj), li - lj)
        F = torch.where(same, fprime.unsqueeze(-1).expand_as(den), (li.clamp_min(0) - lj.clamp_min(0)) / den)
        G = evecs.mT @ (0.5 * (grad + grad.mT)) @ evecs
        return evecs @ (F * G) @ evecs.mT


def psd_part(H: torch.Tensor) -> torch.Tensor:
    """Positive semi-definite part of symmetric matrices (eigenvalues below zero set to zero).

    Differentiable everywhere it is defined, including at repeated eigenvalues (see _PSDPart)."""
    return _PSDPart.apply(0.5 * (H + H.mT))


def _tap_derivatives(f, m, hessian, like):
    """(factor, g_z, H_z) of one state factor from its moments: the closed forms of a
    ``closed_form`` factor (exact E[∇ψ], E[∇²ψ], PSD for a convex ψ), else
    g_z = L⁻ᵀ Eξ and H_z = L⁻ᵀ (Eξξ − E·I) L⁻¹ (its PSD part under ``hessian="psd"``)."""
    if isinstance(m, ClosedMoments):
        return f, m.grad, m.hess
    eye = torch.eye(f.rows, dtype=like.dtype, device=like.device)
    gz = torch.linalg.solve_triangular(m.scale_tril.mT, m.e_xi.unsqueeze(-1), upper=True).squeeze(-1)
    inner = m.e_xixi - m.e[..., None, None] * eye
    Linv = torch.linalg.solve_triangular(m.scale_tril, eye.expand_as(m.scale_tril), upper=False)
    Hz = Linv.mT @ inner @ Linv
    Hz = 0.5 * (Hz + Hz.mT)
    if hessian == "psd":
        Hz = psd_part(Hz)
    return f, gz, Hz


def natural_gradient(problem, mean: torch.Tensor, ev: Evaluation, temperature, hessian: str = "psd"):
    """g = (1/T) Σ M_kᵀ g_k and H = (1/T) Σ M_kᵀ H_k M_k (block-tridiagonal) at an evaluation.

    hessian: "psd" replaces each state factor's H_z by its PSD part before assembly (SPEC §1's
    default), "stein" keeps the plain quadrature Hessian of the paper.
    Returns g (B, N, D) and H (BlockTridiag)."""
    invT = 1.0 / torch.as_tensor(temperature, dtype=mean.dtype, device=mean.device)
    invT_b = invT.reshape(-1, 1, 1) if invT.ndim else invT
    if hessian not in ("psd", "stein"):
        raise ValueError(f"hessian must be 'psd' or 'stein', got {hessian!r}")
    g, diag, lower = assemble(problem, mean, (_tap_derivatives(f, m, hessian, mean)
                                              for f, m in zip(problem.state_factors, ev.moments)))
    g = g * invT_b
    s4 = invT.reshape(-1, 1, 1, 1) if invT.ndim else invT
    return g, BlockTridiag(diag * s4, lower * s4)


def objective(problem, mean: torch.Tensor, precision: BlockTridiag, temperature=1.0, quadrature=None) -> dict:
    """V(μ, Λ) = (1/T) Σ_k E_q[ψ_k] + ½ log det Λ and its parts (SPEC §1).

    Args:
        problem: the :class:`~torch_gvimp.Problem`.
        mean: (B, N, D) or (N, D) μ.
        precision: :class:`~torch_gvimp.BlockTridiag` Λ.
        temperature: T > 0.
        quadrature: rule for the state factors (default ``GaussHermite(6)`` up to 3 dof, else
            ``SphericalCubature()``: the planner's default).
    Returns:
        dict of (B,) tensors: ``prior`` (boundary + GP), ``collision``, ``entropy`` = ½ log det Λ,
        ``total`` = V, plus one entry per extra factor name; prior and collision carry the 1/T
        weight, so ``total = prior + collision + entropy`` (+ extras). At T = 1, V equals
        KL(q ‖ posterior) up to a constant.

    Example:
        >>> import torch, torch_gvimp as tg
        >>> sdf = tg.SDFGrid.from_boxes([[0.0, 0.0]], [[2.0, 2.0]], origin=(-5, -5), shape=(101, 101), cell_size=0.1)
        >>> p = tg.Problem(tg.PointRobot(dim=2, radius=0.5), sdf, start=[-4, 0.2], goal=[4, 0.0])
        >>> mu = p.straight_line()
        >>> lam = tg.BlockTridiag.identity(1, 15, 4, scale=20.0, dtype=torch.float64)
        >>> parts = tg.objective(p, mu, lam, temperature=1.0, quadrature=tg.GaussHermite(degree=6))
        >>> sorted(parts)
        ['collision', 'entropy', 'prior', 'total']
    """
    if temperature is None or not torch.all(torch.as_tensor(temperature) > 0):
        raise ValueError(f"temperature must be > 0, got {temperature!r}")
    if mean.ndim == 2:
        mean = mean.unsqueeze(0)
    rule = as_rule(quadrature) if quadrature is not None else default_quadrature(problem.dof)
    ev = evaluate(problem, mean.to(problem.dtype), precision.to(problem.dtype), temperature, rule, want_moments=False)
    return ev.costs
