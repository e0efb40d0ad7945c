"""A motion-planning problem: robot, SDF, boundary states and the factor graph built from them.

Shapes (see :mod:`torch_gvimp.shapes`): B batch, N support states, n dof, D = 2n.
"""
from __future__ import annotations

import math
import warnings

import torch

from .factors import (BoundaryFactor, GPPriorFactor, JointLimitFactor, ObstacleFactor, SelfCollisionFactor, StateFactor,
                      Taps, VelocityLimitFactor)

__all__ = ["Problem", "DEFAULT_EPSILON_SELF"]

#: default ε_self (m) of the self-collision factor (see Problem's docstring)
DEFAULT_EPSILON_SELF = 0.03


def _is_tensor_like(x):
    return isinstance(x, torch.Tensor)


def _check_positive(name, value, fix):
    v = torch.as_tensor(value).detach()
    if not torch.isfinite(v).all():
        raise ValueError(f"{name} must be finite, got {value!r}: {fix}")
    if (v <= 0).any():
        raise ValueError(f"{name} must be > 0, got {value!r}: {fix}")


class Problem:
    """GVI-MP problem of SPEC §1.

    Factors: start/goal boundaries ½ (x − x̄)ᵀ K⁻¹ (x − x̄) with K = boundary_cov·I; the
    constant-velocity GP prior ½‖Φ x_i − x_{i+1}‖²_{Q⁻¹} with Qc = qc·I; obstacle hinge factors
    ½ h(q)ᵀ Σ_obs⁻¹ h(q) at the interior support states (and at ``interpolation`` GP-interpolated
    states per segment); plus any ``extra_factors`` (state factors evaluated at the same taps).

    Args:
        robot: a robot (``PointRobot``, ``URDFRobot`` or anything with ``dof``, ``workspace_dim``,
            ``sphere_centers`` and ``sphere_radii``).
        sdf: an ``SDFGrid`` whose dimension equals ``robot.workspace_dim``.
        start, goal: (n,) configurations (zero velocity) or (2n,) states; (B, n)/(B, 2n) give a
            batch of B problems sharing everything else.
        n_states: N ≥ 3 support states; dt = total_time / (N − 1).
        total_time: duration T_total > 0.
        qc: GP power-spectral density scale, > 0.
        sigma_obs: obstacle factor variance σ_obs > 0.
        epsilon: hinge safety distance ε ≥ 0.
        boundary_cov: k0 of K0 = k0·I (start); ``goal_cov`` (default: the same) for the goal.
        interpolation: GP-interpolated collision states per segment (0 = support states only).
        joint_limits: "auto" (default) adds a joint-limit hinge factor when the robot has finite
            joint limits (URDF robots); None/False adds none; a (lower, upper) pair sets them.
        limit_margin, limit_sigma: margin inside the limits and σ of the joint-limit factor.
        velocity_limit: None (default) or a max |q̇| (scalar or (n,)) for a velocity-limit factor.
        extra_factors: further :class:`~torch_gvimp.factors.StateFactor` objects.
        self_collision: "auto" (default: on for a URDF arm in 3-D with spheres on more than one link,
            off for point robots and planar arms), True or False. The factor
            (:class:`~torch_gvimp.factors.SelfCollisionFactor`) hinges the sphere pairs of links that
            can touch, ½ Σ max(0, ε_self + r_i + r_j − ‖c_i − c_j‖)² / σ_self, at the same taps as
            the obstacle factor; its cost part is "self_collision".
        sigma_self: σ_self > 0 (default: ``sigma_obs``, the same stiffness per metre of
            penetration as the obstacle factor, whose balance with the GP prior the defaults tuned).
        epsilon_self: ε_self ≥ 0 (default :data:`DEFAULT_EPSILON_SELF` = 0.03 m: sphere-to-sphere
            distances are exact, unlike the SDF grid's, so the obstacle ε would only over-constrain).
        srdf: an SRDF whose ``disable_collisions`` say which link pairs to skip (default: the SRDF
            beside the robot's sphere file, else computed once, see
            :mod:`torch_gvimp.robots.self_pairs`); ``self_pairs`` may give the (P, 2) sphere pairs instead.
        dtype, device: default from ``start`` when it is a floating tensor, else float64 / CPU.

    Example:
        >>> import torch, torch_gvimp as tg
        >>> sdf = tg.SDFGrid.from_boxes([[0.0, 0.0]], [[2.0, 2.0]], origin=(-5, -5), shape=(101, 101), cell_size=0.1)
        >>> p = tg.Problem(tg.PointRobot(dim=2, radius=0.5), sdf, start=[-4, 0.2], goal=[4, 0.0])
        >>> p.n_states, p.dof, p.state_dim
        (15, 2, 4)
    """

    def __init__(self, robot, sdf, start, goal, n_states: int = 15, total_time: float = 2.5, qc=0.8,
                 sigma_obs=0.0035, epsilon=0.7, boundary_cov=1e-4, *, goal_cov=None, interpolation: int = 0,
                 extra_factors=(), joint_limits="auto", limit_margin: float = 0.0, limit_sigma: float = 1e-6,
                 velocity_limit=None, velocity_sigma: float = 1e-3, dtype=None, device=None,
                 warn_collisions: bool = True, self_collision="auto", sigma_self=None, epsilon_self=None,
                 srdf=None, self_pairs=None):
        if dtype is None:
            dtype = start.dtype if _is_tensor_like(start) and start.is_floating_point() else torch.float64
        if device is None:
            device = start.device if _is_tensor_like(start) else torch.device("cpu")
        self.dtype, self.device = dtype, torch.device(device)
        if not isinstance(n_states, int) or isinstance(n_states, bool) or n_states < 3:
            raise ValueError(f"n_states must be an integer >= 3 (start, goal and at least one interior state), got {n_states!r}")
        _check_positive("total_time", total_time, "give the trajectory duration in seconds, e.g. total_time=2.5")
        _check_positive("qc", qc, "qc scales the GP prior's noise (Qc = qc·I), e.g. qc=0.8")
        _check_positive("sigma_obs", sigma_obs, "sigma_obs is the obstacle factor's variance, e.g. sigma_obs=0.0035")
        if sigma_self is not None:
            _check_positive("sigma_self", sigma_self, "sigma_self is the self-collision factor's variance, e.g. sigma_self=2e-4")
        _check_positive("boundary_cov", boundary_cov, "boundary_cov is the start/goal covariance scale, e.g. 1e-4")
        if goal_cov is not None:
            _check_positive("goal_cov", goal_cov, "goal_cov is the goal covariance scale, e.g. 1e-4")
        eps_t = torch.as_tensor(epsilon).detach()
        if not torch.isfinite(eps_t).all() or (eps_t < 0).any():
            raise ValueError(f"epsilon must be a finite distance >= 0, got {epsilon!r}: e.g. epsilon=0.7")
        if not isinstance(interpolation, int) or interpolation < 0:
            raise ValueError(f"interpolation must be an integer >= 0 (states per segment), got {interpolation!r}")
        for attr in ("dof", "workspace_dim", "sphere_centers", "sphere_radii"):
            if not hasattr(robot, attr):
                raise ValueError(f"robot {robot!r} has no '{attr}': pass a PointRobot, URDFRobot or a Robot subclass")
        if getattr(sdf, "dim", robot.workspace_dim) != robot.workspace_dim:
            raise ValueError(f"the SDF is {sdf.dim}-D but the robot's collision spheres live in {robot.workspace_dim}-D: "
                             f"use a {robot.workspace_dim}-D SDF for this robot")

        self.robot = robot
        self.sdf = sdf.to(dtype=dtype, device=self.device) if hasattr(sdf, "to") else sdf
        self.n_states = n_states
        self.dof = n = robot.dof
        self.state_dim = 2 * n
        self.total_time = total_time
        self.dt = total_time / (n_states - 1)
        self.qc, self.sigma_obs, self.epsilon = qc, sigma_obs, epsilon
        self.boundary_cov = boundary_cov
        self.goal_cov = boundary_cov if goal_cov is None else goal_cov
        self.interpolation = interpolation

        self.start_state = self._state("start", start)
        self.goal_state = self._state("goal", goal)
        if self.start_state.shape[0] != self.goal_state.shape[0] and 1 not in (self.start_state.shape[0], self.goal_state.shape[0]):
            raise ValueError(f"start has batch {self.start_state.shape[0]} and goal has batch {self.goal_state.shape[0]}: "
                             "give both the same batch size (or one of them unbatched)")
        self._check_limits()

        kw = dict(dtype=dtype, device=self.device)
        self.gp = GPPriorFactor(self.dt, qc, n, **kw)
        self.start_factor = BoundaryFactor(0, self.start_state, boundary_cov)
        self.goal_factor = BoundaryFactor(n_states - 1, self.goal_state, self.goal_cov)
        self.taps = Taps(n_states, self.dt, n, interpolation, **kw)
        self.obstacle = ObstacleFactor(robot, self.sdf, epsilon, sigma_obs)
        extra = []
        limits = self._limit_pair(joint_limits)
        if limits is not None:
            extra.append(JointLimitFactor(limits[0], limits[1], margin=limit_margin, sigma=limit_sigma))
        if velocity_limit is not None:
            extra.append(VelocityLimitFactor(n, velocity_limit, sigma=velocity_sigma))
        self.joint_limit_factor = extra[0] if limits is not None else None
        extra += list(extra_factors)
        for f in extra:
            if not isinstance(f, StateFactor):
                raise ValueError(f"extra factor {f!r} is not a StateFactor: subclass torch_gvimp.factors.StateFactor")
        self.self_collision = self._self_collision_factor(self_collision, sigma_self, epsilon_self, srdf, self_pairs)
        self.sigma_self = None if self.self_collision is None else self.self_collision.sigma_self
        self.epsilon_self = None if self.self_collision is None else self.self_collision.epsilon
        self.state_factors = [self.obstacle] + ([self.self_collision] if self.self_collision is not None else []) + extra
        if warn_collisions:
            self._warn_boundary_collisions()

    # ------------------------------------------------------------------ helpers
    def _state(self, name: str, value) -> torch.Tensor:
        n = self.dof
        t = torch.as_tensor(value, dtype=self.dtype, device=self.device) if not _is_tensor_like(value) else value.to(dtype=self.dtype, device=self.device)
        if t.ndim == 1:
            t = t.unsqueeze(0)
        if t.ndim != 2 or t.shape[-1] not in (n, 2 * n):
            raise ValueError(f"{name} must have {n} joint values (or {2 * n} with velocities) for this {n}-DOF robot, "
                             f"got shape {tuple(torch.as_tensor(value).shape)}")
        if not torch.isfinite(t).all():
            raise ValueError(f"{name} contains NaN or inf: {value!r}; give finite joint values")
        if t.shape[-1] == n:
            t = torch.cat([t, torch.zeros_like(t)], -1)
        return t

    def _limit_pair(self, joint_limits):
        if joint_limits is None or joint_limits is False:
            return None
        if isinstance(joint_limits, str):
            if joint_limits != "auto":
                raise ValueError(f"joint_limits must be 'auto', None or a (lower, upper) pair, got {joint_limits!r}")
            lim = getattr(self.robot, "joint_limits", None)
            if lim is None:
                return None
            lo, hi = (torch.as_tensor(x, dtype=torch.float64) for x in lim)
            if not (torch.isfinite(lo) | torch.isfinite(hi)).any():
                return None
            return lo, hi
        lo, hi = (torch.as_tensor(x, dtype=torch.float64) for x in joint_limits)
        if lo.shape != (self.dof,) or hi.shape != (self.dof,):
            raise ValueError(f"joint_limits must be two ({self.dof},) tensors, got {tuple(lo.shape)} and {tuple(hi.shape)}")
        return lo, hi

    def _self_collision_factor(self, mode, sigma_self, epsilon_self, srdf, pairs):
        from .robots import self_pairs as sp
        if mode not in ("auto", True, False):
            raise ValueError(f"self_collision must be 'auto', True or False, got {mode!r}")
        supported = sp.supports_self_collision(self.robot)
        if mode is False or (mode == "auto" and not (supported and self.robot.workspace_dim == 3)):
            return None
        if pairs is None:
            if not supported:
                raise ValueError(f"self_collision=True needs a robot with spheres on several links of a URDF; "
                                 f"{type(self.robot).__name__} has none: use self_collision=False")
            pairs = sp.pairs_for(self.robot, srdf)
        elif srdf is not None:
            raise ValueError("give srdf= or self_pairs=, not both")
        if len(pairs) == 0:
            return None
        sigma = self.sigma_obs if sigma_self is None else sigma_self
        eps = DEFAULT_EPSILON_SELF if epsilon_self is None else epsilon_self
        return SelfCollisionFactor(self.robot, pairs, eps, sigma)

    def _check_limits(self):
        limits = getattr(self.robot, "joint_limits", None)
        if limits is None:
            return
        lo, hi = (torch.as_tensor(x).to(dtype=self.dtype, device=self.device) for x in limits)
        for name, s in (("start", self.start_state), ("goal", self.goal_state)):
            q = s[:, : self.dof]
            bad = ((q < lo - 1e-9) | (q > hi + 1e-9)).any(0)
            if bad.any():
                j = int(bad.nonzero()[0])
                names = getattr(self.robot, "joint_names", None)
                jn = names[j] if names else str(j)
                raise ValueError(f"{name} is outside the joint limits at joint {jn!r}: value "
                                 f"{q[:, j].tolist()} not in [{lo[j].item():.4g}, {hi[j].item():.4g}]; "
                                 "move it inside the limits")

    def _warn_boundary_collisions(self):
        with torch.no_grad():
            for name, s in (("start", self.start_state), ("goal", self.goal_state)):
                c = self.obstacle.clearance(s[:, : self.dof])
                if (c < 0).any():
                    warnings.warn(f"the {name} configuration is in collision (sphere clearance {c.min().item():.4g}); "
                                  "planning anyway", stacklevel=3)
                if self.self_collision is not None:
                    c = self.self_collision.clearance(s[:, : self.dof])
                    if (c < 0).any():
                        warnings.warn(f"the {name} configuration collides with itself (sphere-pair clearance "
                                      f"{c.min().item():.4g}); planning anyway", stacklevel=3)

    # ------------------------------------------------------------------ public
    @property
    def batch_size(self) -> int:
        """Number of problems in this object (1 unless start/goal were batched)."""
        return max(self.start_state.shape[0], self.goal_state.shape[0])

    @property
    def times(self) -> torch.Tensor:
        """(N,) support-state times."""
        return torch.linspace(0, self.total_time, self.n_states, dtype=self.dtype, device=self.device)

    def repeat(self, k: int) -> "Problem":
        """The same problem with every batched boundary state repeated k times (problem-major),
        for k seeds per problem."""
        import copy
        out = copy.copy(self)
        out.start_state = self.start_state.repeat_interleave(k, 0)
        out.goal_state = self.goal_state.repeat_interleave(k, 0)
        out.start_factor = BoundaryFactor(0, out.start_state, self.boundary_cov)
        out.goal_factor = BoundaryFactor(self.n_states - 1, out.goal_state, self.goal_cov)
        return out

    def subset(self, idx: torch.Tensor) -> "Problem":
        """The problems idx (index tensor) of a batched problem (shares everything else)."""
        import copy
        out = copy.copy(self)
        def pick(t):
            t = torch.as_tensor(t)
            return t[idx] if t.ndim and t.shape[0] > 1 else t
        out.start_state, out.goal_state = pick(self.start_state), pick(self.goal_state)
        out.boundary_cov, out.goal_cov = pick(self.boundary_cov), pick(self.goal_cov)
        out.start_factor = BoundaryFactor(0, out.start_state, out.boundary_cov)
        out.goal_factor = BoundaryFactor(self.n_states - 1, out.goal_state, out.goal_cov)
        if self.gp.weight.shape[0] > 1:
            out.gp = copy.copy(self.gp)
            out.gp.weight = self.gp.weight[idx]
        return out

    def straight_line(self, batch: int = 1) -> torch.Tensor:
        """Straight line in configuration space with velocity (goal − start)/total_time: (B, N, D)."""
        q0, q1 = self.start_state[:, : self.dof], self.goal_state[:, : self.dof]
        s = torch.linspace(0, 1, self.n_states, dtype=self.dtype, device=self.device)[:, None]
        q = q0[:, None] + s * (q1 - q0)[:, None]
        v = ((q1 - q0) / self.total_time)[:, None].expand_as(q)
        x = torch.cat([q, v], -1)
        return x.expand(batch, -1, -1).clone() if x.shape[0] == 1 else x

    def prior_precision(self, batch: int):
        """Precision of the linear factors (boundaries + GP), unscaled: (diag, lower) blocks."""
        N = self.n_states
        d, lo = self.gp.hessian_blocks(batch, N)
        d = d + self.start_factor.hessian_blocks(batch, N)[0] + self.goal_factor.hessian_blocks(batch, N)[0]
        return d, lo

    def prior_cost(self, x: torch.Tensor) -> torch.Tensor:
        """Σ ψ of the linear factors at trajectories x (B, N, D) → (B,)."""
        return self.gp.cost(x) + self.start_factor.cost(x) + self.goal_factor.cost(x)

    def prior_gradient(self, x: torch.Tensor) -> torch.Tensor:
        """∇ of :meth:`prior_cost`: (B, N, D) → (B, N, D)."""
        return self.gp.gradient(x) + self.start_factor.gradient(x) + self.goal_factor.gradient(x)

    def expected_prior_cost(self, mean, cov_diag, cov_lower) -> torch.Tensor:
        """Σ E_q[ψ] of the linear factors in closed form → (B,)."""
        return (self.gp.expected_cost(mean, cov_diag, cov_lower) + self.start_factor.expected_cost(mean, cov_diag)
                + self.goal_factor.expected_cost(mean, cov_diag))

    def taps_of(self, factor) -> Taps:
        """The taps a state factor is evaluated at: its own when it defines ``taps_for(problem)``
        (a pairwise factor on [x_i; x_{i+1}], or one tied to chosen support states, see
        :mod:`torch_gvimp.learn.custom`), else the problem's :attr:`taps`."""
        own = getattr(factor, "taps_for", None)
        return self.taps if own is None else own(self)

    def state_cost(self, x: torch.Tensor) -> dict:
        """Σ ψ of the state factors at the taps of trajectories x (B, N, D): dict name → (B,)."""
        out = {}
        for f in self.state_factors:
            taps = self.taps_of(f)
            z = taps.states(x)                                    # (B, N−1, J, ≥ rows)
            v = (f.psi(z[..., : f.rows]) * taps.mask.to(x.dtype)).sum((-1, -2))
            out[f.name] = out.get(f.name, 0) + v
        return out

    def clearance(self, x: torch.Tensor, include_support_only: bool = False) -> torch.Tensor:
        """Smallest sphere clearance sdf(c) − r over all interior support states and interpolated
        taps of trajectories x (B, N, D) → (B,). Negative: the trajectory collides."""
        z = self.taps.states(x)[..., : self.dof]
        c = self.obstacle.clearance(z)                            # (B, N−1, J)
        mask = self.taps.mask
        if include_support_only:
            mask = mask.clone()
            mask[:, 1:] = False
        c = torch.where(mask, c, torch.full_like(c, math.inf))
        return c.flatten(1).amin(-1)

    def self_clearance(self, x: torch.Tensor, include_support_only: bool = False) -> torch.Tensor:
        """Smallest sphere-pair clearance ‖c_i − c_j‖ − r_i − r_j of the checked pairs over all
        interior support states and interpolated taps of trajectories x (B, N, D) → (B,);
        negative: the robot collides with itself; +inf without a self-collision factor."""
        if self.self_collision is None:
            return torch.full(x.shape[:1], math.inf, dtype=x.dtype, device=x.device)
        z = self.taps.states(x)[..., : self.dof]
        c = self.self_collision.clearance(z)                      # (B, N−1, J)
        mask = self.taps.mask
        if include_support_only:
            mask = mask.clone()
            mask[:, 1:] = False
        c = torch.where(mask, c, torch.full_like(c, math.inf))
        return c.flatten(1).amin(-1)

    def collision_free(self, x: torch.Tensor) -> torch.Tensor:
        """(B,) bool: every sphere of every interior support state (and interpolated state) has
        sdf(centre) ≥ radius (SPEC §4's strict check) and, with self-collision on, every checked
        sphere pair ‖c_i − c_j‖ ≥ r_i + r_j."""
        return (self.clearance(x) >= 0) & (self.self_clearance(x) >= 0)

    def __repr__(self):
        return (f"Problem(robot={type(self.robot).__name__}(dof={self.dof}), N={self.n_states}, T={self.total_time}, "
                f"qc={self.qc}, sigma_obs={self.sigma_obs}, epsilon={self.epsilon}, interpolation={self.interpolation}, "
                f"dtype={self.dtype})")
