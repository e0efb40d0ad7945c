"""Point robot: one sphere centred at the configuration itself (SPEC.md section 2)."""

from __future__ import annotations

import math

import torch

from .. import checks

from .base import Robot


class PointRobot(Robot):
    """A sphere of radius ``radius`` whose centre is the configuration: ``c(q) = q``.

    ``dof = workspace_dim = dim``; the robot has no joint limits.

    Example:
        >>> import torch
        >>> robot = PointRobot(dim=2, radius=1.5)
        >>> robot.sphere_centers(torch.zeros(4, 2)).shape
        torch.Size([4, 1, 2])
    """

    def __init__(self, dim: int = 2, radius: float = 1.0):
        if isinstance(dim, bool) or dim not in (2, 3):
            raise ValueError(f"PointRobot: dim must be 2 or 3, got {dim!r}")
        radius = float(checks.positive("radius", radius, "the point robot's sphere radius", 0.5))
        names = ["x", "y", "z"][:dim]
        super().__init__(radii=[radius], joint_names=names, workspace_dim=dim, joint_limits=None)
        self.radius = radius

    def sphere_centers(self, q: torch.Tensor) -> torch.Tensor:
        """c(q) = q.

        Args:
            q: (..., n) positions, n = dim.

        Returns:
            (..., 1, d) the single sphere centre.
        """
        q = self._check_q(q)
        return q.unsqueeze(-2)

    def __repr__(self) -> str:
        return f"PointRobot(dim={self.dof}, radius={self.radius})"
