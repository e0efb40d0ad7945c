"""A validity check for sampling planners built from the planner's own model.

The same spheres, the same SDF (or whatever the problem's obstacle factor evaluates) and the same
self-collision pairs as the GVI-MP factors, so a path found by a sampling planner on this check is
one the factors agree is clear. Shapes: K configurations, n dof, S spheres.
"""
from __future__ import annotations

import torch

__all__ = ["SphereValidity", "sphere_validity", "self_collision_of"]


def self_collision_of(problem):
    """The problem's self-collision factor, or None.

    The one place that knows where a :class:`~torch_gvimp.Problem` keeps it (``problem.
    self_collision_factor``, a factor with ``clearance(q) (..., n) → (...,)`` and, optionally,
    ``signed_distance_from_centers(centers (..., S, d)) → (..., P)``, which saves a second
    forward kinematics)."""
    return getattr(problem, "self_collision_factor", None)


class SphereValidity:
    """Clearance and validity of configurations on the problem's sphere model, batched.

    With c_j(q) the sphere centres (one forward-kinematics call for all K configurations),

        c(q) = min( min_j sdf(c_j) − r_j − margin,
                    min_pairs ‖c_i − c_j‖ − r_i − r_j − self_margin   (when the problem has self-collision;
                                                               − exact_margin more against a link
                                                               the robot models exactly),
                    min_k min(q_k − lower_k, upper_k − q_k) + limit_tol  (when the robot has limits) ),

    and q is valid when c(q) ≥ τ(q). τ = 0, except near a boundary configuration e (the start or
    the goal) that itself has −(margin + ``boundary_depth``) ≤ c(e) < 0 (a tight goal whose
    conservative spheres touch the scene by at most ``boundary_depth``, or one closer than the
    margin): within ``boundary_radius`` of e (Euclidean, in joint space) each term of c is held
    to its own value at e instead: every sphere j with sdf − r_j − margin < 0 at e must keep
    sdf(c_j(q)) − r_j − margin ≥ its value at e − ``boundary_slack``, and likewise every
    self-collision pair (and the limits); every other sphere and pair keeps τ = 0. So a path may
    leave such an end but no sphere or pair gets deeper into contact than it is at the end (how
    MoveIt treats a start state in slight contact; the own check of
    :func:`torch_gvimp.defaults.own_check` asks the same per sphere and pair). An end deeper in
    contact stays invalid.

    Args:
        problem: a :class:`~torch_gvimp.Problem` (uses ``obstacle``, ``robot``, the start and goal
            states, and the factor :func:`self_collision_of` returns).
        margin: clearance asked of every sphere from the obstacles (≥ 0, metres).
        self_margin: clearance asked of every self-collision pair (≥ 0).
        exact_margin: clearance asked, on top of ``self_margin``, between a sphere and a link the
            robot models exactly (the self-collision factor's rows after its sphere pairs; ≥ 0):
            the own check's ``check_exact_clearance``, so that a path valid here passes it.
        limit_tol: how far a joint may leave its limits (≥ 0).
        boundary_radius: the neighbourhood of an end in contact (0: none).
        boundary_slack: how much deeper than the end the neighbourhood may go.
        boundary_depth: the deepest contact of an end that is tolerated (metres).
    """

    def __init__(self, problem, margin: float = 0.0, self_margin: float = 0.0, limit_tol: float = 0.0,
                 boundary_radius: float = 0.0, boundary_slack: float = 1e-4, boundary_depth: float = 0.02,
                 exact_margin: float = 0.0):
        for name, v in (("margin", margin), ("self_margin", self_margin), ("exact_margin", exact_margin),
                        ("limit_tol", limit_tol),
                        ("boundary_radius", boundary_radius), ("boundary_slack", boundary_slack),
                        ("boundary_depth", boundary_depth)):
            if not (isinstance(v, (int, float)) and v >= 0):
                raise ValueError(f"{name} must be a number >= 0, got {v!r}")
        self.problem = problem
        self.margin, self.self_margin, self.limit_tol = float(margin), float(self_margin), float(limit_tol)
        self.exact_margin = float(exact_margin)
        self.boundary_radius, self.boundary_slack = float(boundary_radius), float(boundary_slack)
        self.boundary_depth = float(boundary_depth)
        self.robot, self.obstacle = problem.robot, problem.obstacle
        self.self_collision = self_collision_of(problem)
        self.limits = getattr(self.robot, "joint_limits", None)
        n = problem.dof
        with torch.no_grad():
            ends = torch.cat([problem.start_state[:1, :n], problem.goal_state[:1, :n]])
            self.ends = ends
            self.end_terms = self.terms(ends)                                     # (2, S + P + 1)
            self.end_clearance = self.end_terms.amin(-1)                          # (2,)

    def terms(self, q: torch.Tensor) -> torch.Tensor:
        """The terms of c(q), one per sphere, per self-collision pair and for the limits:
        q (K, n) → (K, S + P + 1) (the obstacle term of every sphere less ``margin``, every pair
        less ``self_margin``, the joint room plus ``limit_tol``; +inf for a term the problem does
        not have)."""
        with torch.no_grad():
            centers = self.robot.sphere_centers(q)                                # (K, S, d): one FK
            if hasattr(self.obstacle, "signed_distance_from_centers"):
                env = self.obstacle.signed_distance_from_centers(centers)
            else:
                env = self.obstacle.sdf(centers) - self.robot.sphere_radii(q)
            parts = [env.reshape(q.shape[0], -1) - self.margin]
            sc = self.self_collision
            if sc is not None:
                if hasattr(sc, "signed_distance_from_centers"):
                    own = sc.signed_distance_from_centers(centers)
                else:
                    own = sc.clearance(q)
                own = own.reshape(q.shape[0], -1)
                if hasattr(sc, "row_margins"):        # a SelfCollisionFactor: its exact-link rows ask more
                    own = own - sc.row_margins(self.self_margin, self.exact_margin, own)
                else:
                    own = own - self.self_margin
                parts.append(own)
            if self.limits is not None:
                lo, hi = (torch.as_tensor(t).to(q) for t in self.limits)
                parts.append((torch.minimum(q - lo, hi - q).amin(-1) + self.limit_tol)[:, None])
            else:
                parts.append(torch.full_like(q[:, :1], float("inf")))
        return torch.cat(parts, -1)

    def clearance(self, q: torch.Tensor) -> torch.Tensor:
        """c(q): q (K, n) → (K,) (see the class docstring); negative where q is invalid at τ = 0."""
        return self.terms(q).amin(-1)

    def threshold(self, q: torch.Tensor) -> torch.Tensor:
        """τ(q) per term of :meth:`terms`: q (K, n) → (K, S + P + 1)."""
        tau = q.new_zeros(q.shape[0], self.end_terms.shape[-1])
        if self.boundary_radius > 0:
            ends, te, ce = self.ends.to(q), self.end_terms.to(q), self.end_clearance.to(q)
            near = torch.cdist(q, ends) <= self.boundary_radius                  # (K, 2)
            tolerated = (ce < 0) & (ce >= -(self.margin + self.boundary_depth))  # (2,)
            for e in range(2):
                if bool(tolerated[e]):
                    relaxed = torch.clamp(te[e] - self.boundary_slack, max=0.0)  # (T,)
                    tau = torch.where(near[:, e:e + 1], torch.minimum(tau, relaxed), tau)
        return tau

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        """(K,) bool: every term of c(q) at or above its τ(q), for q (K, n)."""
        return (self.terms(q) >= self.threshold(q)).all(-1)


def sphere_validity(problem, margin: float = 0.0, **kwargs) -> SphereValidity:
    """valid(q (K, n)) → (K,) bool on the problem's own sphere model: every sphere ``margin``
    clear of the obstacles, no self-collision pair in contact, every joint inside its limits (see
    :class:`SphereValidity` for the formula and the keyword arguments)."""
    return SphereValidity(problem, margin=margin, **kwargs)
