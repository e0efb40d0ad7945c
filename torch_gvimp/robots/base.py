"""The robot protocol that every other layer relies on.

A robot is, for the planner, a map from a configuration ``q: (..., n)`` to the centres of ``S``
collision spheres ``c(q): (..., S, d)`` with fixed radii ``r: (S,)``; the obstacle factor then uses
the hinge ``h_j = max(0, eps + r_j - sdf(c_j(q)))`` (SPEC.md section 1).  Symbols as in
:mod:`torch_gvimp.shapes`.
"""

from __future__ import annotations

from typing import Sequence

import math

import torch

LIMIT_TOLERANCE = 1e-4
"""How far (rad or m) a start or goal may lie outside a joint limit and still be clamped onto it.

Configurations from other tools (a MoveIt request, a file written with fewer digits) often sit a
rounding error outside a limit: -3.1415926 for a limit of -3.14159.  Within this tolerance
:meth:`Robot.clamp_to_limits` moves them onto the limit; further outside stays an error.
"""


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

    def clamp_to_limits(
        self, q, tol: float = LIMIT_TOLERANCE, what: str = "configuration"
    ) -> tuple[torch.Tensor, str | None]:
        """Clamp ``q`` onto the joint limits where it lies at most ``tol`` outside them.

        ``q_i <- min(max(q_i, lower_i), upper_i)`` for every coordinate with
        ``lower_i - tol <= q_i <= upper_i + tol``; a coordinate further outside (or not finite)
        raises a ValueError naming the joint, its value, the limit and the tolerance.

        Args:
            q: (..., n) configurations (a start, a goal, or a batch of them).
            tol: the tolerance, >= 0 (rad or m; default :data:`LIMIT_TOLERANCE`).
            what: how the messages call ``q`` (e.g. ``"start"``, ``"goal"``).

        Returns:
            ``(q_clamped (..., n) in q's dtype/device, note)``: ``note`` is one line saying which
            joints were clamped and by how much, or None when nothing moved.

        Example:
            >>> import torch
            >>> from torch_gvimp.robots import PointRobot
            >>> PointRobot(dim=2, radius=1.0).clamp_to_limits(torch.zeros(2))
            (tensor([0., 0.]), None)
        """
        if not (isinstance(tol, (int, float)) and math.isfinite(tol) and tol >= 0):
            raise ValueError(f"clamp_to_limits: tol must be a finite number >= 0, got {tol!r}")
        q = self._check_q(q)
        flat = q.detach().to(device="cpu", dtype=torch.float64).reshape(-1, self.dof)
        bad = ~torch.isfinite(flat)
        if bool(bad.any()):
            i = int(bad.nonzero()[0, 1])
            raise ValueError(f"{what}: joint '{self.joint_names[i]}' is {float(flat[bad][0])}, not a finite number")
        if self._joint_limits is None:
            return q, None
        lower, upper = self._joint_limits
        below, above = lower - flat, flat - upper  # (M, n) distance outside each end
        outside = torch.maximum(below, above)
        worst = outside.max(0).values  # (n,)
        for i in range(self.dof):
            if worst[i] > tol:
                m = int(outside[:, i].argmax())
                v = float(flat[m, i])
                side, limit = ("lower", float(lower[i])) if below[m, i] > 0 else ("upper", float(upper[i]))
                raise ValueError(
                    f"{what}: joint '{self.joint_names[i]}' = {v!r} is {float(worst[i]):.3g} outside its "
                    f"{side} limit {limit!r} (more than the tolerance {tol:g}); give a value within "
                    f"[{float(lower[i])!r}, {float(upper[i])!r}]"
                )
        moved = [i for i in range(self.dof) if worst[i] > 0]
        if not moved:
            return q, None
        clamped = torch.minimum(torch.maximum(q, lower.to(q)), upper.to(q))
        parts = ", ".join(f"'{self.joint_names[i]}' by {float(worst[i]):.2g}" for i in moved)
        return clamped, f"{what}: clamped onto the joint limits (within the tolerance {tol:g}): {parts}"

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
