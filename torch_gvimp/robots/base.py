"""The robot protocol that every other layer relies on.

A robot is, for the planner, a map from a configuration ``q: (..., n)`` to the centres of ``S``
collision spheres ``c(q): (..., S, d)`` with fixed radii ``r: (S,)``; the obstacle factor then uses
the hinge ``h_j = max(0, eps + r_j - sdf(c_j(q)))`` (SPEC.md section 1).  Symbols as in
:mod:`torch_gvimp.shapes`.
"""

from __future__ import annotations

from typing import Sequence

import torch


class Robot:
    """Base class: a configuration space of dimension ``dof`` and ``num_spheres`` collision spheres.

    Subclasses implement :meth:`sphere_centers`; everything else lives here.

    Attributes:
        dof: n, the configuration dimension.
        workspace_dim: d, 2 or 3, the dimension of the sphere centres (= the SDF's dimension).
        joint_names: n names, in the order of the last axis of ``q``.
        radii: (S,) float64 CPU tensor of sphere radii; use :meth:`sphere_radii` to get them in
            the dtype/device of a computation.
        joint_limits: ``(lower (n,), upper (n,))`` float64 tensors (``±inf`` where a joint is
            unlimited), or ``None`` when no joint is limited.
    """

    def __init__(
        self,
        radii: Sequence[float] | torch.Tensor,
        joint_names: Sequence[str],
        workspace_dim: int,
        joint_limits: tuple[torch.Tensor, torch.Tensor] | None = None,
    ):
        if workspace_dim not in (2, 3):
            raise ValueError(f"workspace_dim must be 2 or 3, got {workspace_dim!r}")
        radii = torch.as_tensor(radii, dtype=torch.float64).detach().clone().reshape(-1)
        if radii.numel() and not bool(torch.all(torch.isfinite(radii) & (radii > 0))):
            raise ValueError(f"sphere radii must be finite and > 0, got {radii.tolist()}")
        self.joint_names = list(joint_names)
        self.dof = len(self.joint_names)
        self.workspace_dim = int(workspace_dim)
        self._radii = radii
        if joint_limits is not None:
            lower = torch.as_tensor(joint_limits[0], dtype=torch.float64).reshape(-1)
            upper = torch.as_tensor(joint_limits[1], dtype=torch.float64).reshape(-1)
            if lower.shape != (self.dof,) or upper.shape != (self.dof,):
                raise ValueError(
                    f"joint limits must have shape ({self.dof},); got lower {tuple(lower.shape)}, "
                    f"upper {tuple(upper.shape)}"
                )
            if bool(torch.any(lower > upper)):
                raise ValueError(f"joint limits with lower > upper: {lower.tolist()} > {upper.tolist()}")
            joint_limits = (lower, upper)
        self._joint_limits = joint_limits
        self._radii_cache: dict[tuple[torch.dtype, torch.device], torch.Tensor] = {}

    # ------------------------------------------------------------------ protocol
    @property
    def num_spheres(self) -> int:
        """S, the number of collision spheres."""
        return int(self._radii.numel())

    @property
    def radii(self) -> torch.Tensor:
        """radii: (S,) float64 CPU tensor."""
        return self._radii

    @property
    def joint_limits(self) -> tuple[torch.Tensor, torch.Tensor] | None:
        """``(lower (n,), upper (n,))`` float64, ``±inf`` for unlimited joints; ``None`` if none is limited."""
        return self._joint_limits

    def sphere_centers(self, q: torch.Tensor) -> torch.Tensor:
        """Sphere centres ``c(q)``.

        Args:
            q: (..., n) configurations; any leading shape.

        Returns:
            (..., S, d) centres in q's dtype/device, differentiable in q.
        """
        raise NotImplementedError

    def sphere_radii(self, like: torch.Tensor) -> torch.Tensor:
        """radii: (S,) in ``like``'s dtype and device (cached per dtype/device)."""
        key = (like.dtype, like.device)
        cached = self._radii_cache.get(key)
        if cached is None:
            cached = self._radii.to(dtype=like.dtype, device=like.device)
            self._radii_cache[key] = cached
        return cached

    # ------------------------------------------------------------------ helpers
    def _check_q(self, q) -> torch.Tensor:
        """Return q as a floating tensor of shape (..., n) or raise a ValueError naming the shape."""
        if not torch.is_tensor(q):
            q = torch.as_tensor(q)
        if not q.is_floating_point():
            q = q.to(torch.get_default_dtype())
        if q.ndim == 0 or q.shape[-1] != self.dof:
            raise ValueError(
                f"{type(self).__name__}: q must have shape (..., {self.dof}) (n = dof), "
                f"got {tuple(q.shape)}"
            )
        return q

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(dof={self.dof}, workspace_dim={self.workspace_dim}, "
            f"num_spheres={self.num_spheres})"
        )
