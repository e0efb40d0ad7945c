"""The judge's own trajectory arithmetic, in numpy: GP interpolation, path length, smoothness.

Written from SPEC §1's formulas, independent of the planner's ``Taps``.

GP interpolation (constant-velocity prior, Barfoot et al. 2014). For support states x_i = [q_i, q̇_i]
at t_i and x_{i+1} at t_{i+1} = t_i + Δt, and τ ∈ (t_i, t_{i+1}):

    x(τ) = Γ(τ) x_i + Ψ(τ) x_{i+1},
    Ψ(τ) = Q(τ − t_i) Φ(t_{i+1} − τ)ᵀ Q(Δt)⁻¹,     Γ(τ) = Φ(τ − t_i) − Ψ(τ) Φ(Δt),

    Φ(s) = [[I, s I], [0, I]],   Q(s) = [[s³/3, s²/2], [s²/2, s]] ⊗ Qc.

With Qc = qc·I the factor qc cancels in Ψ, so the interpolation depends on Δt only. The
interpolated mean is the cubic Hermite curve through (q_i, q̇_i) and (q_{i+1}, q̇_{i+1}).

Smoothness is ∫ ‖q̈(t)‖² dt of a piecewise cubic Hermite trajectory: on a segment of duration h
the acceleration is linear, a(0) = (6 Δq − h (4 v_0 + 2 v_1)) / h², a(h) = (−6 Δq + h (2 v_0 + 4 v_1)) / h²,
and ∫_0^h ‖a‖² = h/3 (‖a(0)‖² + a(0)·a(h) + ‖a(h)‖²), exactly.
"""
from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline

__all__ = ["gp_interpolation_matrices", "gp_interpolate", "linear_interpolate", "path_length",
           "hermite_smoothness", "spline_through_waypoints"]


def _phi(s: float) -> np.ndarray:
    return np.array([[1.0, s], [0.0, 1.0]])


def _q(s: float) -> np.ndarray:
    return np.array([[s ** 3 / 3, s ** 2 / 2], [s ** 2 / 2, s]])


def gp_interpolation_matrices(dt: float, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """(Γ, Ψ), each (2, 2) acting on [q, q̇] of one joint (⊗ I_n for n joints), at τ − t_i = ``tau``."""
    if not (dt > 0 and 0 <= tau <= dt):
        raise ValueError(f"need dt > 0 and 0 <= tau <= dt, got dt={dt!r}, tau={tau!r}")
    psi = _q(tau) @ _phi(dt - tau).T @ np.linalg.inv(_q(dt))
    gamma = _phi(tau) - psi @ _phi(dt)
    return gamma, psi


def gp_interpolate(states, dt: float, points: int = 10) -> np.ndarray:
    """Support states and ``points`` GP-interpolated states inside every segment, in time order.

    Args:
        states: (N, 2n) support states [q, q̇], equally spaced by ``dt``.
        dt: time between support states.
        points: interpolated states per segment (at τ = t_i + k Δt / (points + 1), k = 1..points).

    Returns:
        ((N − 1)(points + 1) + 1, 2n) states.
    """
    x = np.asarray(states, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] % 2:
        raise ValueError(f"states must be (N, 2n) [q, qdot], got shape {x.shape}")
    N, D = x.shape
    n = D // 2
    pos, vel = x[:, :n], x[:, n:]
    out = [x[:1]]
    for k in range(1, points + 2):
        gamma, psi = gp_interpolation_matrices(dt, dt * k / (points + 1))
        q = gamma[0, 0] * pos[:-1] + gamma[0, 1] * vel[:-1] + psi[0, 0] * pos[1:] + psi[0, 1] * vel[1:]
        v = gamma[1, 0] * pos[:-1] + gamma[1, 1] * vel[:-1] + psi[1, 0] * pos[1:] + psi[1, 1] * vel[1:]
        out.append(np.concatenate([q, v], 1)[:, None])
    seg = np.concatenate(out[1:], 1).reshape(-1, D)                 # segment by segment, in time order
    return np.concatenate([out[0], seg], 0)


def linear_interpolate(waypoints, max_step: float) -> np.ndarray:
    """Waypoints (M, n) and evenly spaced configurations on every segment so that consecutive ones
    are at most ``max_step`` apart (Euclidean, joint space): (M', n), the waypoints included."""
    w = np.asarray(waypoints, dtype=np.float64)
    out = [w[:1]]
    for a, b in zip(w[:-1], w[1:]):
        k = max(1, int(np.ceil(np.linalg.norm(b - a) / max_step)))
        s = np.arange(1, k + 1)[:, None] / k
        out.append(a + s * (b - a))
    return np.concatenate(out, 0)


def path_length(qs) -> float:
    """Σ_t ‖q_{t+1} − q_t‖ over configurations (T, n) in time order (joint space, rad)."""
    q = np.asarray(qs, dtype=np.float64)
    return float(np.linalg.norm(np.diff(q, axis=0), axis=1).sum())


def hermite_smoothness(q, v, times) -> float:
    """∫ ‖q̈‖² dt of the piecewise cubic Hermite curve through positions q (M, n) with velocities
    v (M, n) at ``times`` (M,), exactly (see the module docstring)."""
    q, v, t = (np.asarray(a, dtype=np.float64) for a in (q, v, times))
    h = np.diff(t)[:, None]
    if np.any(h <= 0):
        raise ValueError("times must increase strictly")
    dq = q[1:] - q[:-1]
    a0 = (6 * dq - h * (4 * v[:-1] + 2 * v[1:])) / h ** 2
    a1 = (-6 * dq + h * (2 * v[:-1] + 4 * v[1:])) / h ** 2
    return float((h[:, 0] / 3 * (a0 * a0 + a0 * a1 + a1 * a1).sum(1)).sum())


def spline_through_waypoints(waypoints, duration: float):
    """The time parameterisation given to a piecewise-linear path (e.g. OMPL's) for smoothness.

    A C² cubic spline through the waypoints (M, n) with zero velocity at both ends (clamped),
    knots at times proportional to the cumulative joint-space arc length, the last at ``duration``
    (the duration of the plan it is compared with). Waypoints that repeat are dropped.

    Returns:
        (times (M',), positions (M', n), velocities (M', n)) at the knots: feed them to
        :func:`hermite_smoothness` (the spline is the Hermite curve of its knot velocities).
    """
    w = np.asarray(waypoints, dtype=np.float64)
    seg = np.linalg.norm(np.diff(w, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 1e-12])
    w = w[keep]
    if len(w) < 2:
        return np.array([0.0, duration]), np.repeat(w[:1], 2, 0), np.zeros((2, w.shape[1]))
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(w, axis=0), axis=1))])
    t = duration * s / s[-1]
    spline = CubicSpline(t, w, bc_type="clamped")
    return t, w, spline(t, 1)
