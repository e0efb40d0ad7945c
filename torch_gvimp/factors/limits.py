"""Joint-limit and velocity-limit factors (GPMP2's limit factors), hinge losses at the taps.

    joint:    e(q)  = [max(0, (lo + m) − q) + max(0, q − (hi − m))] / √σ_lim
    velocity: e(q̇) = max(0, |q̇| − v_max) / √σ_vel

Both are least-squares state factors (ψ = ½‖e‖²) reported under the cost part "limits".

The joint-limit factor is separable per joint, so its Gaussian expectation is exact in closed
form (:meth:`JointLimitFactor.gaussian_moments`): with u = a − q ~ N(d, s²) for a lower bound a,
d = a − μ, α = d / s,

    E[max(0, u)²]       = (d² + s²) Φ(α) + d s φ(α),
    E[∂_q max(0, u)²]   = −2 (d Φ(α) + s φ(α)),
    E[∂²_q max(0, u)²]  = 2 Φ(α),

and the mirror image for the upper bound. The GVI planner uses these instead of quadrature: a
stiff limit (σ_lim = 1e-6) evaluated at a handful of cubature nodes is a poor, jumpy estimate
that made most line searches backtrack; the closed form is exact, smooth and its Hessian is
diagonal and nonnegative.
"""
from __future__ import annotations

import math

import torch

from .obstacle import StateFactor

__all__ = ["JointLimitFactor", "VelocityLimitFactor"]


class JointLimitFactor(StateFactor):
    """Hinge on q outside [lower + margin, upper − margin].

    Args:
        lower, upper: (n,) limits (±inf entries are unlimited joints).
        margin: safety margin m inside the limits.
        sigma: σ_lim of the factor (small: a stiff limit)."""

    name = "limits"

    def __init__(self, lower, upper, margin: float = 0.0, sigma: float = 1e-4):
        lower, upper = torch.as_tensor(lower, dtype=torch.float64), torch.as_tensor(upper, dtype=torch.float64)
        if lower.shape != upper.shape or lower.ndim != 1:
            raise ValueError(f"joint limits must be two (n,) tensors, got {tuple(lower.shape)} and {tuple(upper.shape)}")
        if (lower + 2 * margin > upper).any():
            raise ValueError("joint-limit margin leaves no room between the limits: use a smaller margin")
        if sigma <= 0:
            raise ValueError(f"limit sigma must be > 0, got {sigma}")
        self.lower, self.upper, self.margin, self.sigma = lower, upper, margin, sigma
        self.rows = lower.shape[0]

    @property
    def weight(self):
        """W = 1/σ_lim of ψ = ½ W ‖e‖²."""
        return 1.0 / self.sigma

    def error(self, q: torch.Tensor) -> torch.Tensor:
        """e(q) = relu(lower + margin − q) + relu(q − upper + margin), unweighted: (..., n) → (..., n)."""
        # where a limit is infinite the hinge is identically zero (its finite stand-in, see _bounds)
        lo, hi, _ = self._bounds(q)
        return torch.relu(lo - q) + torch.relu(q - hi)

    closed_form = True

    def gaussian_moments(self, mean: torch.Tensor, cov: torch.Tensor, want_derivatives: bool = True):
        """Exact E[ψ] (...,), E[∇ψ] (..., n) and E[∇²ψ] (..., n, n) (diagonal) under
        q ~ N(mean, cov): mean (..., n), cov (..., n, n); only the variances enter."""
        var = torch.diagonal(cov, dim1=-2, dim2=-1)
        tiny = torch.finfo(mean.dtype).tiny ** 0.5
        s = var.clamp_min(tiny * tiny).sqrt()
        lo, hi, finite = self._bounds(mean)
        finite = finite.reshape(2, *([1] * (mean.ndim - 1)), -1)
        # both bounds at once: d = distance of the mean beyond the bound, (2, ..., n)
        d = torch.stack([lo - mean, mean - hi])
        a = d / s
        Phi = torch.special.ndtr(a) * finite
        phi = torch.exp(-0.5 * a.square()) * (finite / math.sqrt(2.0 * math.pi))
        c = 0.5 / self.sigma
        e = c * ((d.square() + var) * Phi + d * s * phi).sum(0).sum(-1)
        if not want_derivatives:
            return e, None, None
        dphi = d * Phi + s * phi
        g = 2.0 * c * (dphi[1] - dphi[0])
        h = 2.0 * c * Phi.sum(0)
        return e, g, torch.diag_embed(h)

    def _bounds(self, like: torch.Tensor):
        """(lo, hi) with infinite limits clamped to a finite stand-in, and a (2, n) mask that is 0
        for the infinite ones; cached per dtype/device."""
        key = (like.dtype, like.device)
        cache = self.__dict__.setdefault("_bound_cache", {})
        if key not in cache:
            lo = (self.lower + self.margin).to(like)
            hi = (self.upper - self.margin).to(like)
            finite = torch.stack([torch.isfinite(lo), torch.isfinite(hi)]).to(like.dtype)
            big = torch.finfo(like.dtype).max ** 0.25   # keeps d² finite where a limit is infinite
            cache[key] = (lo.clamp(-big, big), hi.clamp(-big, big), finite)
        return cache[key]


class VelocityLimitFactor(StateFactor):
    """Hinge on |q̇| above v_max (per joint).

    Args:
        n: degrees of freedom; max_velocity: scalar or (n,); sigma: σ_vel."""

    name = "limits"

    def __init__(self, n: int, max_velocity, sigma: float = 1e-3):
        v = torch.as_tensor(max_velocity, dtype=torch.float64).expand(n).clone()
        if (v <= 0).any():
            raise ValueError(f"max_velocity must be > 0, got {max_velocity!r}")
        self.n, self.max_velocity, self.sigma = n, v, sigma
        self.rows = 2 * n

    @property
    def weight(self):
        """W = 1/σ_vel of ψ = ½ W ‖e‖²."""
        return 1.0 / self.sigma

    def error(self, x: torch.Tensor) -> torch.Tensor:
        """e(x) = relu(|q̇| − v_max), unweighted: (..., 2n) → (..., n)."""
        qd = x[..., self.n:]
        return torch.relu(qd.abs() - self.max_velocity.to(x))
