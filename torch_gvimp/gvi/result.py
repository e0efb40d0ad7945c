"""The result of a plan: a Gaussian over trajectories per batch element."""
from __future__ import annotations

from dataclasses import dataclass, field

import torch

from ..linalg import BlockTridiag

__all__ = ["PlanResult"]


@dataclass
class PlanResult:
    """Outcome of :meth:`GVIPlanner.solve` (or :meth:`GPMP2.solve`, with ``precision`` from the
    Gauss–Newton Hessian).

    Attributes:
        mean: (B, N, D) μ.
        precision: BlockTridiag Λ with (B, N, D, D) blocks.
        marginal_covariances: (B, N, D, D) Σ[i, i].
        costs: dict of (B,) tensors at the final temperature (prior, collision, entropy, total).
        history: dict name → (K+1, B) tensor: the cost parts after each iteration (row 0 is the
            initialisation), plus ``temperature`` and ``step`` (accepted step size, 0 if none).
        converged: (B,) bool; iterations: iterations run; wall_time: seconds.
        problem: the :class:`~torch_gvimp.Problem` solved.
    """

    mean: torch.Tensor
    precision: BlockTridiag
    marginal_covariances: torch.Tensor
    costs: dict
    history: dict
    converged: torch.Tensor
    iterations: int
    problem: object = field(repr=False)
    temperature: float = 1.0
    wall_time: float = 0.0
    settings: dict = field(default_factory=dict)
    cov_lower: torch.Tensor | None = field(default=None, repr=False)

    @property
    def batch_size(self) -> int:
        return self.mean.shape[0]

    @property
    def clearance(self) -> torch.Tensor:
        """(B,) smallest sphere clearance sdf(c) − r of the mean over every interior support state
        and interpolated state; negative is the worst penetration."""
        with torch.no_grad():
            return self.problem.clearance(self.mean)

    @property
    def collision_free(self) -> torch.Tensor:
        """(B,) bool: the mean keeps every sphere of every interior support state (and
        interpolated state) at sdf(centre) ≥ radius, and, with self-collision on, every checked
        sphere pair apart (:meth:`~torch_gvimp.Problem.collision_free`)."""
        with torch.no_grad():
            return self.problem.collision_free(self.mean)

    @property
    def self_clearance(self) -> torch.Tensor:
        """(B,) smallest sphere-pair clearance of the mean (+inf with self-collision off)."""
        with torch.no_grad():
            return self.problem.self_clearance(self.mean)

    @property
    def penetration(self) -> torch.Tensor:
        """(B,) worst penetration depth max(0, −clearance) of the mean."""
        return torch.relu(-self.clearance)

    def sample(self, k: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """k trajectories from q = N(μ, Λ⁻¹) per element: (B, k, N, D)."""
        B, N, D = self.mean.shape
        eps = torch.randn(B, k, N, D, generator=generator, dtype=self.mean.dtype).to(self.mean.device)
        return self.mean.unsqueeze(1) + self.precision.factor().sample(eps)

    def index(self, b) -> "PlanResult":
        """The result restricted to batch elements b (int, slice or index tensor)."""
        if isinstance(b, int):
            b = slice(b, b + 1)
        return PlanResult(self.mean[b], self.precision.index(b), self.marginal_covariances[b],
                          {k: v[b] for k, v in self.costs.items()}, {k: v[:, b] for k, v in self.history.items()},
                          self.converged[b], self.iterations, self.problem, self.temperature, self.wall_time,
                          dict(self.settings), None if self.cov_lower is None else self.cov_lower[b])

    def best(self) -> int:
        """Index of the element with the lowest total objective (the paper's risk measure)."""
        return int(torch.argmin(self.costs["total"]).item())

    def __repr__(self):
        B, N, D = self.mean.shape
        cf = self.collision_free.tolist()
        tot = [round(float(t), 4) for t in self.costs["total"]]
        return f"PlanResult(B={B}, N={N}, D={D}, iterations={self.iterations}, total={tot}, collision_free={cf})"
