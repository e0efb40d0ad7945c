"""Nonlinear factors evaluated at taps, and the hinge-loss obstacle factor.

A state factor is a nonnegative cost ψ(z) of (part of) one tapped state z; with Gaussian q its
expectation is taken by quadrature over the Gaussian marginal of z.  Least-squares factors also
give a residual e(z) with ψ = ½‖e‖², which the GPMP2 baseline uses for Gauss–Newton.
"""
from __future__ import annotations

import torch

__all__ = ["StateFactor", "SphereHingeFactor", "ObstacleFactor", "sphere_centers_jacobian"]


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
    - :meth:`psi` (GVI) and, for least-squares factors, the unweighted error :meth:`error` and its
      :attr:`weight` W, ψ = ½ W ‖e‖² (GPMP2's Gauss–Newton forms JᵀW e and JᵀW J; the weight stays
      apart from the residual, so σ can be learned or changed without touching e).

    Sphere factors (obstacle, self-collision) read q only through the robot's sphere centres
    c(q). They declare ``sphere_robot`` (the robot whose ``sphere_centers`` they read) and
    :meth:`psi_from_centers` / :meth:`error_jacobian_from_centers`; a solver then computes the
    centres (and their Jacobian ∂c/∂q) once per set of nodes for every factor of the same robot
    (:func:`sphere_centers_jacobian`), and each factor keeps its own cost name and its own
    moments. ``psi(q)`` must equal ``psi_from_centers(q, robot.sphere_centers(q))``.
    """

    name: str = "custom"
    rows: int
    closed_form: bool = False
    quadrature = None
    #: the robot whose sphere centres the factor reads (see above), or None
    sphere_robot = None

    def taps_for(self, problem):
        """The taps this factor is evaluated at (a :class:`~torch_gvimp.factors.Taps`), or None
        for the problem's own (interior support states and GP-interpolated states)."""
        return None

    def gaussian_moments(self, mean: torch.Tensor, cov: torch.Tensor, want_derivatives: bool = True):
        """Closed-form E[ψ] (...,), E[∇ψ] (..., r) and E[∇²ψ] (..., r, r) under z ~ N(mean, cov),
        mean (..., r), cov (..., r, r); only for factors with ``closed_form = True``."""
        raise NotImplementedError(f"{type(self).__name__} has no closed-form Gaussian expectation")

    #: W of ψ = ½ W ‖e(z)‖² (a float or 0-d tensor; 1 unless a factor says otherwise)
    weight = 1.0

    def psi(self, z: torch.Tensor) -> torch.Tensor:
        """Cost ψ(z) = ½ W ‖e(z)‖²: (..., rows) → (...,)."""
        return 0.5 * self.weight * self.error(z).square().sum(-1)

    def error(self, z: torch.Tensor) -> torch.Tensor:  # pragma: no cover - interface
        """Unweighted error e(z) with ψ = ½ W ‖e‖²: (..., rows) → (..., r)."""
        raise NotImplementedError(f"{type(self).__name__} defines ψ directly and has no least-squares form")

    def psi_from_centers(self, z: torch.Tensor, centers: torch.Tensor) -> torch.Tensor:
        """ψ(z) from z (..., rows) and the centres c(z) (..., S, d) of ``sphere_robot`` → (...,);
        only for factors with a ``sphere_robot``."""
        raise NotImplementedError(f"{type(self).__name__} does not read sphere centres")

    def error_jacobian_from_centers(self, z: torch.Tensor, centers: torch.Tensor, jac: torch.Tensor):
        """e(z) (M, r) and ∂e/∂z (M, r, rows) (unweighted) from z (M, rows), the centres c (M, S, d)
        and their Jacobian ∂c/∂q (M, S, d, n); only for factors with a ``sphere_robot``."""
        raise NotImplementedError(f"{type(self).__name__} does not read sphere centres")


def sphere_centers_jacobian(robot, q: torch.Tensor):
    """Sphere centres c(q) (M, S, d) and their Jacobian ∂c/∂q (M, S, d, n) at q (M, n).

    One forward-mode pass over an n-fold batch (tangent e_k in copy k) instead of one reverse
    pass per output row: n passes' worth of work for any number of spheres; a robot with
    ``compiled_sphere_jacobian`` (a URDF arm, on a CPU) gives both from its compiled FK kernel.
    The Jacobian is of the detached q: no autograd graph either way."""
    import torch.autograd.forward_ad as fwAD
    compiled = getattr(robot, "compiled_sphere_jacobian", None)      # a URDF arm on a CPU: one compiled pass
    got = compiled(q.detach()) if compiled is not None else None
    if got is not None:
        return got
    M, n = q.shape
    q = q.detach()
    primal = q.unsqueeze(0).expand(n, M, n).contiguous()
    tangent = torch.eye(n, dtype=q.dtype, device=q.device)[:, None, :].expand(n, M, n).contiguous()
    with fwAD.dual_level():
        c = robot.sphere_centers(fwAD.make_dual(primal, tangent))
        value, dc = fwAD.unpack_dual(c)
    if dc is None:                                                 # centres that do not depend on q
        dc = torch.zeros_like(value)
    return value[0], dc.permute(1, 2, 3, 0)


class SphereHingeFactor(StateFactor):
    """A hinge on distances d(c) read off the robot's sphere centres: the obstacle and
    self-collision factors.

    h(q) = max(0, ε − d(c(q))),   ψ(q) = ½ hᵀ h / σ,   W = 1/σ (kept apart: e = h).

    A subclass gives :meth:`signed_distance_from_centers` (d, negative inside), its Jacobian
    :meth:`_distance_jacobian`, and ``sigma`` (σ); everything else is shared.
    """

    robot = None
    epsilon = 0.0

    @property
    def sigma(self):  # pragma: no cover - interface
        """σ of ψ = ½ Σ h² / σ (float or 0-d tensor)."""
        raise NotImplementedError

    @property
    def weight(self):
        """W = 1/σ."""
        return 1.0 / self.sigma

    def signed_distance_from_centers(self, centers: torch.Tensor) -> torch.Tensor:  # pragma: no cover
        """d from the centres (..., S, d) → (..., K), K the factor's hinge count."""
        raise NotImplementedError

    def _distance_jacobian(self, centers: torch.Tensor, jac: torch.Tensor):  # pragma: no cover
        """(d (M, K), ∂d/∂q (M, K, n)) from the centres (M, S, d) and ∂c/∂q (M, S, d, n)."""
        raise NotImplementedError

    def signed_distance(self, q: torch.Tensor) -> torch.Tensor:
        """d(c(q)): (..., n) → (..., K)."""
        return self.signed_distance_from_centers(self.robot.sphere_centers(q))

    def hinge_from_centers(self, centers: torch.Tensor, epsilon=None) -> torch.Tensor:
        """h from sphere centres (..., S, d) → (..., K); ``epsilon`` (broadcasting against (..., K),
        e.g. :meth:`faded_epsilon` at these taps) replaces the factor's ε."""
        eps = self.epsilon if epsilon is None else epsilon
        return torch.relu(eps - self.signed_distance_from_centers(centers))

    def faded_epsilon(self, end_distances: dict, times: torch.Tensor, fade: float) -> torch.Tensor:
        """ε per tap and hinge, (B', T, J, K), faded in from tight ends.

        end_distances: {"start": (B', K), "goal": (B', K)} the hinges' distances d at the start and
        goal configurations; times: (T, J) the taps' times as shares of the duration (0: start,
        1: goal; :attr:`~torch_gvimp.factors.Taps.times`); fade: share of the duration (> 0).

        ε_k(s) = min(ε, min over ends e of l_e,k + (ε − l_e,k) · min(1, |s − s_e| / fade)²) with
        l_e,k = max(d_e,k, 0): a hinge whose distance at an end is below ε asks, near that end, only
        for the distance it has there (and at least contact), rising with the square of the time
        (the ends are at rest) to the full ε after ``fade`` of the duration. A tight goal (a grasp
        3–10 mm from an object) then does not push the last states away from the object the goal
        must come back to; hinges clear by ε at both ends keep ε everywhere. (Without the floor at
        contact, conservative spheres already inside the object at the goal were free to stay that
        deep along the approach, where the mesh they cover can come nearer: 2 more of 49 Panda
        tuning problems failed.)"""
        eps = torch.as_tensor(self.epsilon, dtype=times.dtype, device=times.device)
        out = None
        for name, dist in (("start", times), ("goal", 1 - times)):
            d = end_distances[name].to(times).clamp(min=0)[:, None, None, :]             # (B', 1, 1, K)
            ramp = (dist / fade).clamp(max=1.0).square()[None, :, :, None]                 # (1, T, J, 1)
            e = d + (eps - d) * ramp
            out = e if out is None else torch.minimum(out, e)
        return torch.minimum(out, eps)

    def hinge(self, q: torch.Tensor, epsilon=None) -> torch.Tensor:
        """h(q): (..., n) → (..., K) (``epsilon``: see :meth:`hinge_from_centers`)."""
        return self.hinge_from_centers(self.robot.sphere_centers(q), epsilon)

    def error(self, q: torch.Tensor, epsilon=None) -> torch.Tensor:
        """e(q) = h(q) (unweighted; ψ = ½ W ‖e‖²): (..., n) → (..., K)."""
        return self.hinge(q, epsilon)

    def psi_from_centers(self, q: torch.Tensor, centers: torch.Tensor, epsilon=None) -> torch.Tensor:
        """ψ = ½ Σ h² / σ from the centres (..., S, d) → (...,) (``epsilon``: see :meth:`hinge_from_centers`)."""
        return 0.5 * self.hinge_from_centers(centers, epsilon).square().sum(-1) / self.sigma

    def psi(self, q: torch.Tensor, epsilon=None) -> torch.Tensor:
        """ψ(q) (``epsilon``: see :meth:`hinge_from_centers`)."""
        return self.psi_from_centers(q, self.robot.sphere_centers(q), epsilon)

    def error_jacobian_from_centers(self, q: torch.Tensor, centers: torch.Tensor, jac: torch.Tensor, epsilon=None):
        """e = h (M, K) and ∂e/∂q = −[h > 0] ∂d/∂q (M, K, n) from the centres (M, S, d) and
        ∂c/∂q (M, S, d, n) (``epsilon``: ε per row, broadcasting against (M, K), or None)."""
        d, dd = self._distance_jacobian(centers, jac)
        h = torch.relu((self.epsilon if epsilon is None else epsilon) - d)
        return h, -dd * (h > 0).to(q.dtype).unsqueeze(-1)

    def clearance_from_centers(self, centers: torch.Tensor) -> torch.Tensor:
        """Smallest clearance min d from the centres (..., S, d) → (...,) (+inf without hinges)."""
        d = self.signed_distance_from_centers(centers)
        if d.shape[-1] == 0:
            return torch.full(d.shape[:-1], float("inf"), dtype=d.dtype, device=d.device)
        return d.amin(-1)

    def clearance(self, q: torch.Tensor) -> torch.Tensor:
        """Smallest clearance min d(c(q)): (..., n) → (...,); negative means collision."""
        return self.clearance_from_centers(self.robot.sphere_centers(q))


class ObstacleFactor(SphereHingeFactor):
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
        self.sphere_robot = robot

    @property
    def sigma(self):
        return self.sigma_obs

    def signed_distance_from_centers(self, centers: torch.Tensor) -> torch.Tensor:
        """sdf(c_j) − r_j of every sphere: centers (..., S, d) → (..., S)."""
        return self.sdf(centers) - self.robot.sphere_radii(centers)

    def _distance_jacobian(self, centers: torch.Tensor, jac: torch.Tensor):
        """d_j = sdf(c_j) − r_j and ∂d_j/∂q = ∇sdf(c_j)ᵀ ∂c_j/∂q; ∇sdf by one reverse pass (the
        points are independent)."""
        c = centers.detach().requires_grad_(True)
        with torch.enable_grad():
            d = self.sdf(c)
            grad = torch.autograd.grad(d.sum(), c, allow_unused=True)[0]
        if grad is None:
            grad = torch.zeros_like(c)
        return d.detach() - self.robot.sphere_radii(centers), (grad.unsqueeze(-2) @ jac).squeeze(-2)
