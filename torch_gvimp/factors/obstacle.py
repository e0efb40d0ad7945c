"""Nonlinear factors evaluated at taps, and the hinge-loss obstacle factor.

A state factor is a nonnegative cost ψ(z) of (part of) one tapped state z; with Gaussian q its
expectation is taken by quadrature over the Gaussian marginal of z.  Least-squares factors also
give a residual e(z) with ψ = ½‖e‖², which the GPMP2 baseline uses for Gauss–Newton.
"""
from __future__ import annotations

import torch

__all__ = ["StateFactor", "ObstacleFactor"]


class StateFactor:
    """Base of factors ψ(z) of one tapped state: the protocol every solver reads.

    A state factor declares (and solvers read nothing else):

    - ``name``: cost part the factor is reported under ("collision", "limits", ...);
    - ``rows``: how many leading coordinates of the state x = [q, q̇] it reads (n for q only, 2n for x);
    - ``closed_form``: True when :meth:`gaussian_moments` gives E_q[ψ], E_q[∇ψ], E_q[∇²ψ] exactly
      (the GVI evaluator then skips quadrature);
    - ``quadrature``: a rule of its own, or None for the planner's;
    - :meth:`taps_for`: the :class:`~torch_gvimp.factors.Taps` it is evaluated at, or None for the
      problem's;
    - :meth:`psi` (GVI) and :meth:`residual` (GPMP2's Gauss–Newton, with ψ = ½‖e‖²).
    """

    name: str = "custom"
    rows: int
    closed_form: bool = False
    quadrature = None

    def taps_for(self, problem):
        """The taps this factor is evaluated at (a :class:`~torch_gvimp.factors.Taps`), or None
        for the problem's own (interior support states and GP-interpolated states)."""
        return None

    def gaussian_moments(self, mean: torch.Tensor, cov: torch.Tensor, want_derivatives: bool = True):
        """Closed-form E[ψ] (...,), E[∇ψ] (..., r) and E[∇²ψ] (..., r, r) under z ~ N(mean, cov),
        mean (..., r), cov (..., r, r); only for factors with ``closed_form = True``."""
        raise NotImplementedError(f"{type(self).__name__} has no closed-form Gaussian expectation")

    def psi(self, z: torch.Tensor) -> torch.Tensor:
        """Cost ψ(z): (..., rows) → (...,)."""
        return 0.5 * self.residual(z).square().sum(-1)

    def residual(self, z: torch.Tensor) -> torch.Tensor:  # pragma: no cover - interface
        """Weighted residual e(z) with ψ = ½‖e‖²: (..., rows) → (..., r)."""
        raise NotImplementedError(f"{type(self).__name__} defines ψ directly and has no residual form")


class ObstacleFactor(StateFactor):
    """Hinge loss of the robot's collision spheres against an SDF.

    h_j(q) = max(0, ε + r_j − sdf(c_j(q))),   ψ(q) = ½ h(q)ᵀ Σ_obs⁻¹ h(q),  Σ_obs = σ_obs·I.

    Args:
        robot: anything with ``sphere_centers(q) -> (..., S, d)`` and ``sphere_radii(like) -> (S,)``.
        sdf: callable (..., d) → (...,) signed distance (an :class:`~torch_gvimp.SDFGrid`).
        epsilon: safety distance ε (float or 0-d tensor, differentiable).
        sigma_obs: σ_obs (float or 0-d tensor, differentiable).
    """

    name = "collision"

    def __init__(self, robot, sdf, epsilon, sigma_obs):
        self.robot, self.sdf = robot, sdf
        self.epsilon, self.sigma_obs = epsilon, sigma_obs
        self.rows = robot.dof

    def signed_distance(self, q: torch.Tensor) -> torch.Tensor:
        """sdf(c_j(q)) − r_j of every sphere: q (..., n) → (..., S)."""
        centers = self.robot.sphere_centers(q)
        return self.sdf(centers) - self.robot.sphere_radii(q)

    def hinge(self, q: torch.Tensor) -> torch.Tensor:
        """h(q): (..., n) → (..., S)."""
        return torch.relu(self.epsilon - self.signed_distance(q))

    def residual(self, q: torch.Tensor) -> torch.Tensor:
        return self.hinge(q) / torch.as_tensor(self.sigma_obs, dtype=q.dtype, device=q.device).sqrt()

    def psi(self, q: torch.Tensor) -> torch.Tensor:
        h = self.hinge(q)
        return 0.5 * h.square().sum(-1) / self.sigma_obs

    def clearance(self, q: torch.Tensor) -> torch.Tensor:
        """Smallest sphere clearance sdf(c_j) − r_j: (..., n) → (...,); negative means collision."""
        return self.signed_distance(q).amin(-1)
