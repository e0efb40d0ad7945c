"""A motion-planning problem: robot, SDF, boundary states and the factor graph built from them.

Shapes (see :mod:`torch_gvimp.shapes`): B batch, N support states, n dof, D = 2n.
"""
from __future__ import annotations

import math
import warnings

import torch

from . import checks
from .robots.base import LimitError, clamp_within_limits
from .factors import (BoundaryFactor, GPPriorFactor, JointLimitFactor, ObstacleFactor, SelfCollisionFactor,
                      SphereHingeFactor, StateFactor, Taps, VelocityLimitFactor)

__all__ = ["Problem", "DEFAULT_EPSILON_SELF"]

#: default ε_self (m) of the self-collision factor (see Problem's docstring)
DEFAULT_EPSILON_SELF = 0.03


_FADE_FIX = "the share of the duration over which ε fades in from a tight end (0: no fade)"

#: most support states a Problem takes (more is not what this planner is meant for)
MAX_STATES = 10_000


def _is_tensor_like(x):
    return isinstance(x, torch.Tensor)


def _check_joint_limits_form(value):
    if value is None or value is False or isinstance(value, str) and value == "auto":
        return
    if isinstance(value, str) or not hasattr(value, "__len__") or len(value) != 2:
        raise checks.SettingError("joint_limits", f"must be 'auto', None or a (lower, upper) pair, got {value!r}",
                                  "'auto' takes the robot's limits")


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
        epsilon_fade: share of the duration in [0, 1] over which the sphere hinges' ε (obstacle
            and self-collision) fades in from a tight start or goal (default 0: ε everywhere, the
            paper's factor): near an end, a hinge asks only for the distance it has at that end
            (at least contact), rising with the square of the time to ε (:meth:`tap_epsilon`,
            :meth:`~torch_gvimp.factors.obstacle.SphereHingeFactor.faded_epsilon`).
        boundary_cov: k0 of K0 = k0·I (start); ``goal_cov`` (default: the same) for the goal.
        interpolation: GP-interpolated collision states per segment (0 = support states only).
        joint_limits: "auto" (default) adds a joint-limit hinge factor when the robot has finite
            joint limits (URDF robots); None/False adds none; a (lower, upper) pair sets them.
        limit_margin, limit_sigma: margin inside the limits and σ of the joint-limit factor.
        velocity_limit: None (default) or a max |q̇| (scalar or (n,)) for a velocity-limit factor.
        extra_factors: further :class:`~torch_gvimp.factors.StateFactor` objects.
        self_collision: "auto" (default: on for a URDF arm in 3-D with spheres on more than one link,
            off for point robots and planar arms), True or False. The factor
            (:class:`~torch_gvimp.factors.SelfCollisionFactor`, ``self.self_collision_factor``) hinges
            the sphere pairs of links that can touch, ½ Σ max(0, ε_self + r_i + r_j − ‖c_i − c_j‖)² / σ_self,
            at the same taps as the obstacle factor; its cost part is "self_collision".
        sigma_self: σ_self > 0 (default None: ``sigma_obs``, the same stiffness per metre of
            penetration as the obstacle factor, whose balance with the GP prior the defaults tuned).
        epsilon_self: ε_self ≥ 0 (default None: :data:`DEFAULT_EPSILON_SELF` = 0.03 m; sphere-pair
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

    def __init__(self, robot, sdf, start, goal, n_states: int = 15, total_time: float = 2.5, qc: float = 0.8,
                 sigma_obs: float = 0.0035, epsilon: float = 0.7, boundary_cov: float = 1e-4, *,
                 goal_cov: float | None = None, interpolation: int = 0, extra_factors=(),
                 joint_limits: str | tuple | None = "auto", limit_margin: float = 0.0, limit_sigma: float = 1e-6,
                 velocity_limit: float | list | None = None, velocity_sigma: float = 1e-3, dtype=None, device=None,
                 warn_collisions: bool = True, self_collision: str | bool = "auto", sigma_self: float | None = None,
                 epsilon_self: float | None = None, srdf: str | None = None, self_pairs=None,
                 epsilon_fade: float = 0.0):
        if dtype is None:
            dtype = start.dtype if _is_tensor_like(start) and start.is_floating_point() else torch.float64
        if device is None:
            device = start.device if _is_tensor_like(start) else torch.device("cpu")
        self.dtype, self.device = dtype, torch.device(device)
        self.check_settings(n_states=n_states, total_time=total_time, qc=qc, sigma_obs=sigma_obs, epsilon=epsilon,
                            boundary_cov=boundary_cov, goal_cov=goal_cov, interpolation=interpolation,
                            joint_limits=joint_limits, limit_margin=limit_margin, limit_sigma=limit_sigma,
                            velocity_limit=velocity_limit, velocity_sigma=velocity_sigma, self_collision=self_collision,
                            sigma_self=sigma_self, epsilon_self=epsilon_self, epsilon_fade=epsilon_fade)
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
        self.epsilon_fade = float(epsilon_fade)
        self._end_cache: dict = {}        # see _ends_once; shared by repeat/subset copies, keyed apart

        self.start_state = self._state("start", start)
        self.goal_state = self._state("goal", goal)
        if self.start_state.shape[0] != self.goal_state.shape[0] and 1 not in (self.start_state.shape[0], self.goal_state.shape[0]):
            raise ValueError(f"start has batch {self.start_state.shape[0]} and goal has batch {self.goal_state.shape[0]}: "
                             "give both the same batch size (or one of them unbatched)")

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
        #: the robot's self-collision factor (one with ``clearance(q) → (..., pairs)``), read by
        #: the planner's own check (:func:`torch_gvimp.defaults.own_check`); None: none
        self.self_collision_factor = self._self_collision_factor(self_collision, sigma_self, epsilon_self, srdf,
                                                                 self_pairs)
        self.sigma_self = None if self.self_collision_factor is None else self.self_collision_factor.sigma_self
        self.epsilon_self = None if self.self_collision_factor is None else self.self_collision_factor.epsilon
        extra += list(extra_factors)
        for f in extra:
            if not isinstance(f, StateFactor):
                raise ValueError(f"extra factor {f!r} is not a StateFactor: subclass torch_gvimp.factors.StateFactor")
        # self-collision last: the obstacle factor stays first and the extras keep their places
        own = [self.self_collision_factor] if self.self_collision_factor is not None else []
        self.state_factors = [self.obstacle] + extra + own
        if warn_collisions:
            self._warn_boundary_collisions()

    @staticmethod
    def check_settings(**settings) -> None:
        """Check the scalar settings among ``settings`` (the constructor's keyword arguments other
        than robot, sdf, start, goal); the constructor calls it, and the problem-file layer calls it
        before anything slow is built. Raises :class:`~torch_gvimp.checks.SettingError`."""
        c = checks
        rules = {
            "n_states": lambda v: c.integer("n_states", v, 3, MAX_STATES, "start, goal and at least one interior state", 15),
            "total_time": lambda v: c.positive("total_time", v, "the trajectory duration in seconds", 2.5),
            "qc": lambda v: c.positive("qc", v, "qc scales the GP prior's noise Qc = qc·I", 0.8),
            "sigma_obs": lambda v: c.positive("sigma_obs", v, "sigma_obs is the obstacle factor's variance σ_obs", 0.0035),
            "epsilon": lambda v: c.nonnegative("epsilon", v, "the safety distance ε of the hinge (workspace units)", 0.1),
            "boundary_cov": lambda v: c.positive("boundary_cov", v, "the start/goal covariance scale", "1.0e-4"),
            "goal_cov": lambda v: c.optional_positive("goal_cov", v, "the goal covariance scale (None: boundary_cov)",
                                                      "1.0e-4"),
            "interpolation": lambda v: c.integer("interpolation", v, 0, None,
                                                 "GP-interpolated collision states per segment", 2),
            "limit_margin": lambda v: c.nonnegative("limit_margin", v, "margin inside the joint limits", 0.0),
            "limit_sigma": lambda v: c.positive("limit_sigma", v, "σ of the joint-limit factor", "1.0e-6"),
            "velocity_limit": lambda v: c.optional_positive("velocity_limit", v, "a max |q̇| per joint (or None)", 2.0),
            "velocity_sigma": lambda v: c.positive("velocity_sigma", v, "σ of the velocity-limit factor", "1.0e-3"),
            "joint_limits": _check_joint_limits_form,
            "self_collision": lambda v: c.choice("self_collision", v, ("auto", True, False),
                                                 "'auto' (on for 3-D URDF arms), True or False"),
            "sigma_self": lambda v: c.optional_positive("sigma_self", v, "the self-collision factor's variance σ_self "
                                                        "(None: sigma_obs)", "2.0e-4"),
            "epsilon_self": lambda v: None if v is None else c.nonnegative(
                "epsilon_self", v, "the self-collision safety distance ε_self (m)", 0.03),
            "epsilon_fade": lambda v: c.unit_interval("epsilon_fade", v, _FADE_FIX, 0.2),
        }
        for name, value in settings.items():
            if name in rules:
                rules[name](value)

    @staticmethod
    def check_boundary(robot, name: str, value, robot_name: str | None = None, *, dtype=torch.float64,
                       device=None) -> torch.Tensor:
        """A start or goal as (B, 2n) states (zero velocity added to (B, n) configurations),
        checked: n or 2n finite values per row, and every joint inside the robot's limits; a joint at
        most :data:`~torch_gvimp.robots.base.LIMIT_TOLERANCE` (1e-4 rad or m) outside is clamped onto
        its limit with a one-line warning (as MoveIt accepts a request's rounding errors). The constructor calls it; the problem-file layer calls it before the scene is
        built. Raises :class:`~torch_gvimp.checks.SettingError` (``name`` is "start" or "goal")."""
        n = robot.dof
        t = value.to(dtype=dtype, device=device) if _is_tensor_like(value) else \
            torch.as_tensor(value, dtype=dtype, device=device)
        if t.ndim == 1:
            t = t.unsqueeze(0)
        who = f"robot {robot_name!r}" if robot_name else "the robot"
        if t.ndim != 2 or t.shape[-1] not in (n, 2 * n):
            names = getattr(robot, "joint_names", None)
            joints = f" ({', '.join(names)})" if names else ""
            got = f"{t.shape[-1]} value(s)" if t.ndim == 2 else f"shape {tuple(t.shape)}"
            raise checks.SettingError(name, f"has {got} but {who} has {n} joints{joints}",
                                      f"give {n} joint values (or {2 * n} with velocities)")
        if not torch.isfinite(t).all():
            raise checks.SettingError(name, "contains NaN or inf", "give finite joint values")
        limits = getattr(robot, "joint_limits", None)
        if limits is not None:
            names = getattr(robot, "joint_names", None) or [str(j) for j in range(n)]
            try:
                q, note = clamp_within_limits(t[:, :n], *limits, names, what=name)
            except LimitError as err:
                raise checks.SettingError(name, f"joint {err.joint!r} = {err.value:g} is outside its limits "
                                                f"[{err.lower:.4g}, {err.upper:.4g}] by {err.excess:.3g} (more than the "
                                                f"tolerance {err.tol:g})", "move it inside the joint limits") from None
            if note is not None:       # a rounding error outside a limit (e.g. from a MoveIt request)
                warnings.warn(note, stacklevel=3)
                t = torch.cat([q, t[:, n:]], -1)
        if t.shape[-1] == n:
            t = torch.cat([t, torch.zeros_like(t)], -1)
        return t

    def boundary_clearance(self) -> dict:
        """{"start": (B,), "goal": (B,)} smallest sphere clearance sdf(c) − r of the start and goal
        configurations (negative: the user's start or goal collides)."""
        def compute():
            return {name: self.obstacle.clearance(s[:, : self.dof])
                    for name, s in (("start", self.start_state), ("goal", self.goal_state))}
        return dict(self._ends_once("clearance", (self.obstacle,), compute))

    def boundary_self_clearance(self) -> dict:
        """{"start": (B,), "goal": (B,)} smallest sphere-pair clearance ‖c_i − c_j‖ − r_i − r_j of
        the start and goal configurations (negative: it collides with itself; +inf without a
        self-collision factor)."""
        def compute():
            out = {}
            for name, s in (("start", self.start_state), ("goal", self.goal_state)):
                q = s[:, : self.dof]
                out[name] = (torch.full(q.shape[:1], math.inf, dtype=q.dtype, device=q.device)
                             if self.self_collision_factor is None else self.self_collision_factor.clearance(q))
            return out
        return dict(self._ends_once("self clearance", (self.self_collision_factor,), compute))

    def _ends_once(self, name, objects: tuple, compute):
        """``compute()`` of the start and goal (without an autograd graph), computed once per
        (``name``, the ``objects`` it reads, start, goal) in the end cache, which the problem's
        copies share: the one cache of what every check of a problem compares with its ends (the
        boundary clearances, the faded ε's end distances, the own check's end geometry). ``name``
        is any hashable key part (e.g. with a dtype); the value is returned as it was computed."""
        key = (name, *(id(o) for o in objects), id(self.start_state), id(self.goal_state))
        hit = self._end_cache.get(key)
        if hit is None:
            with torch.no_grad():
                value = compute()
            # the key's objects are held with the value, so that their ids are not reused meanwhile
            hit = self._end_cache[key] = (value, tuple(objects), self.start_state, self.goal_state)
        return hit[0]

    def boundary_clear(self) -> bool:
        """Whether every start and goal is clear of the obstacles (:meth:`boundary_clearance` ≥ 0)
        and of the robot itself (:meth:`boundary_self_clearance` ≥ 0); when not, no plan can pass
        the own check."""
        return all(bool((c >= 0).all()) for part in (self.boundary_clearance(), self.boundary_self_clearance())
                   for c in part.values())

    # ------------------------------------------------------------------ helpers
    def _state(self, name: str, value) -> torch.Tensor:
        return self.check_boundary(self.robot, name, value, dtype=self.dtype, device=self.device)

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

    def _warn_boundary_collisions(self):
        for name, c in self.boundary_clearance().items():
            if (c < 0).any():
                warnings.warn(f"the {name} configuration is in collision (sphere clearance {c.min().item():.4g}); "
                              "planning anyway", stacklevel=3)
        if self.self_collision_factor is not None:
            for name, c in self.boundary_self_clearance().items():
                if (c < 0).any():
                    warnings.warn(f"the {name} configuration collides with itself (sphere-pair clearance "
                                  f"{c.min().item():.4g}); planning anyway", stacklevel=3)

    def _self_collision_factor(self, mode, sigma_self, epsilon_self, srdf, pairs):
        from .robots import self_pairs as sp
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

    def with_epsilon(self, epsilon: float) -> "Problem":
        """The same problem with the obstacle hinge's safety distance ε = ``epsilon`` (its fade
        from tight ends, σ_obs, the scene and every other factor shared): a shallow copy."""
        import copy
        self.check_settings(epsilon=epsilon)
        if epsilon == self.epsilon:
            return self
        out = copy.copy(self)
        out.epsilon = epsilon
        out.obstacle = ObstacleFactor(self.robot, self.sdf, epsilon, self.sigma_obs)
        out.state_factors = [out.obstacle if f is self.obstacle else f for f in self.state_factors]
        return out

    def straight_line(self, batch: int = 1) -> torch.Tensor:
        """Straight line in configuration space with velocity (goal − start)/total_time: (B, N, D)."""
        q0, q1 = self.start_state[:, : self.dof], self.goal_state[:, : self.dof]
        s = torch.linspace(0, 1, self.n_states, dtype=self.dtype, device=self.device)[:, None]
        q = q0[:, None] + s * (q1 - q0)[:, None]
        v = ((q1 - q0) / self.total_time)[:, None].expand_as(q)
        x = torch.cat([q, v], -1)
        return x.expand(batch, -1, -1).clone() if x.shape[0] == 1 else x

    def prior_mean(self, batch: int = 1) -> torch.Tensor:
        """The minimiser of the linear factors (the GP prior and the start and goal factors), the
        smoothest trajectory between the ends: (B, N, D). One Newton step from the straight line,
        exact for a quadratic: x* = x − Λ⁻¹ ∇ψ(x) with Λ = :meth:`prior_precision`. For ends at rest
        it is the rest-to-rest cubic q(t) = q₀ + (q₁ − q₀)(3s² − 2s³), s = t / T, up to the ends'
        factors' give (the constant-velocity prior's ∫‖q̈‖² is least there)."""
        from .linalg import BlockTridiag
        x = self.straight_line(batch)
        d, lo = self.prior_precision(x.shape[0])
        step = BlockTridiag(d.to(x), lo.to(x)).solve(self.prior_gradient(x))
        return x - step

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
        """The taps a state factor is evaluated at: its own when its ``taps_for(problem)`` gives
        some (a pairwise factor on [x_i; x_{i+1}], or one tied to chosen support states, see
        :mod:`torch_gvimp.learn.custom`), else the problem's :attr:`taps`."""
        own = factor.taps_for(self)
        return self.taps if own is None else own

    def tap_epsilon(self, factor, taps: Taps):
        """ε of a sphere hinge factor at every tap, faded in from tight ends over
        ``epsilon_fade`` of the duration: (B', N−1, J, K) (B' = 1 or the problem batch), or None
        (no fade, or a factor that is not a :class:`~torch_gvimp.factors.obstacle.SphereHingeFactor`:
        the factor's own ε)."""
        if self.epsilon_fade <= 0 or not isinstance(factor, SphereHingeFactor):
            return None
        return factor.faded_epsilon(self._end_distances(factor), taps.times, self.epsilon_fade)

    def _end_distances(self, factor) -> dict:
        """{"start": (B', K), "goal": (B', K)} the factor's hinge distances at the start and goal
        configurations, computed once per (factor, start, goal) and detached (the fade's levels are
        data, like the goal itself; ε stays differentiable)."""
        def compute():
            return {name: factor.signed_distance(st[:, : self.dof])
                    for name, st in (("start", self.start_state), ("goal", self.goal_state))}
        return self._ends_once("distances", (factor,), compute)

    def state_cost(self, x: torch.Tensor) -> dict:
        """Σ ψ of the state factors at the taps of trajectories x (B, N, D): dict name → (B,).

        Factors at the same taps and rows share the tapped states, and factors of one
        ``sphere_robot`` share its sphere centres (computed once, :func:`torch_gvimp.gvi.evaluate.node_psi`)."""
        from .gvi.evaluate import node_psi
        taps = [self.taps_of(f) for f in self.state_factors]
        groups: dict = {}
        for i, f in enumerate(self.state_factors):
            groups.setdefault((id(taps[i]), f.rows), []).append(i)
        psi = [None] * len(self.state_factors)
        for idx in groups.values():
            t, rows = taps[idx[0]], self.state_factors[idx[0]].rows
            z = t.states(x)[..., : rows]                          # (B, N−1, J, rows)
            eps = [self.tap_epsilon(self.state_factors[i], t) for i in idx]
            for i, v in zip(idx, node_psi([self.state_factors[i] for i in idx], z, eps)):
                psi[i] = (v * t.mask.to(x.dtype)).sum((-1, -2))
        out = {}
        for f, v in zip(self.state_factors, psi):
            out[f.name] = out.get(f.name, 0) + v
        return out

    def _tap_minimum(self, c: torch.Tensor, include_support_only: bool) -> torch.Tensor:
        """Smallest value of c (B, N−1, J) over the problem's active taps → (B,)."""
        mask = self.taps.mask
        if include_support_only:
            mask = mask.clone()
            mask[:, 1:] = False
        c = torch.where(mask, c, torch.full_like(c, math.inf))
        return c.flatten(1).amin(-1)

    def clearances(self, x: torch.Tensor, include_support_only: bool = False) -> dict:
        """{"obstacle": (B,), "self": (B,)}: :meth:`clearance` and :meth:`self_clearance` of
        trajectories x (B, N, D) from one evaluation of the sphere centres at the taps."""
        z = self.taps.states(x)[..., : self.dof]
        centers = self.robot.sphere_centers(z)                    # (B, N−1, J, S, d)
        out = {"obstacle": self._tap_minimum(self.obstacle.clearance_from_centers(centers), include_support_only)}
        if self.self_collision_factor is None:
            out["self"] = torch.full(x.shape[:1], math.inf, dtype=x.dtype, device=x.device)
        else:
            out["self"] = self._tap_minimum(self.self_collision_factor.clearance_from_centers(centers),
                                            include_support_only)
        return out

    def clearance(self, x: torch.Tensor, include_support_only: bool = False) -> torch.Tensor:
        """Smallest sphere clearance sdf(c) − r over all interior support states and interpolated
        taps of trajectories x (B, N, D) → (B,). Negative: the trajectory collides."""
        z = self.taps.states(x)[..., : self.dof]
        return self._tap_minimum(self.obstacle.clearance(z), include_support_only)

    def self_clearance(self, x: torch.Tensor, include_support_only: bool = False) -> torch.Tensor:
        """Smallest sphere-pair clearance ‖c_i − c_j‖ − r_i − r_j of the checked pairs over all
        interior support states and interpolated taps of trajectories x (B, N, D) → (B,);
        negative: the robot collides with itself; +inf without a self-collision factor."""
        if self.self_collision_factor is None:
            return torch.full(x.shape[:1], math.inf, dtype=x.dtype, device=x.device)
        z = self.taps.states(x)[..., : self.dof]
        return self._tap_minimum(self.self_collision_factor.clearance(z), include_support_only)

    def collision_free(self, x: torch.Tensor) -> torch.Tensor:
        """(B,) bool: every sphere of every interior support state (and interpolated state) has
        sdf(centre) ≥ radius (SPEC §4's strict check) and, with self-collision on, every checked
        sphere pair ‖c_i − c_j‖ ≥ r_i + r_j."""
        c = self.clearances(x)
        return (c["obstacle"] >= 0) & (c["self"] >= 0)

    def __repr__(self):
        return (f"Problem(robot={type(self.robot).__name__}(dof={self.dof}), N={self.n_states}, T={self.total_time}, "
                f"qc={self.qc}, sigma_obs={self.sigma_obs}, epsilon={self.epsilon}, interpolation={self.interpolation}, "
                f"dtype={self.dtype})")
