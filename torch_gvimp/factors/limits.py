"""Joint-limit and velocity-limit factors (GPMP2's limit factors), hinge losses at the taps.

    joint:    e(q)  = [max(0, (lo + m) − q) + max(0, q − (hi − m))] / √σ_lim
    velocity: e(q̇) = max(0, |q̇| − v_max) / √σ_vel

Both are least-squares state factors (ψ = ½‖e‖²) reported under the cost part "limits".
"""
from __future__ import annotations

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

    def residual(self, q: torch.Tensor) -> torch.Tensor:
        lo = (self.lower + self.margin).to(q)
        hi = (self.upper - self.margin).to(q)
        # where a limit is infinite the hinge is identically zero (nan-free: clamp the bound)
        big = torch.finfo(q.dtype).max / 4
        lo, hi = lo.clamp(min=-big), hi.clamp(max=big)
        return (torch.relu(lo - q) + torch.relu(q - hi)) / self.sigma ** 0.5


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

    def residual(self, x: torch.Tensor) -> torch.Tensor:
        qd = x[..., self.n:]
        return torch.relu(qd.abs() - self.max_velocity.to(x)) / self.sigma ** 0.5
