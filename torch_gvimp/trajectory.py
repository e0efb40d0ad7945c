"""Export a plan as a trajectory a controller can run: joint positions, velocities and accelerations
at a fixed rate, by GP interpolation between the support states (SPEC §1).

Between support states i and i+1 (times t_i, t_{i+1} = t_i + dt) the posterior mean of the
constant-velocity (white-noise-on-acceleration) GP prior is

    x(t_i + τ) = Γ(τ) x_i + Ψ(τ) x_{i+1},   x = [q; q̇],
    Ψ(τ) = Q(τ) Φ(dt − τ)ᵀ Q(dt)⁻¹,   Γ(τ) = Φ(τ) − Ψ(τ) Φ(dt).

With Qc = qc·I every joint is interpolated on its own and qc cancels. The position row is a
cubic polynomial in τ that matches (q_i, q̇_i) at τ = 0 and (q_{i+1}, q̇_{i+1}) at τ = dt (a cubic
Hermite segment), and its velocity row is exactly the τ-derivative of the position row. So the
exported acceleration is the second derivative of the positions, d/dτ of the velocity row:

    q̈(t_i + τ) = Γ'(τ)[1] x_i + Ψ'(τ)[1] x_{i+1},
    Ψ'(τ) = (Q'(τ) Φ(dt − τ)ᵀ − Q(τ) E) Q(dt)⁻¹,   Γ'(τ) = Φ'(τ) − Ψ'(τ) Φ(dt),

with Q'(τ) = [[τ², τ], [τ, 1]], Φ'(τ) = [[0, 1], [0, 0]] and E = [[0, 0], [1, 0]] (= −dΦ(dt − τ)ᵀ/dτ).
It is linear in τ on each segment and may jump at a support state: the prior models the
acceleration as white noise, and its posterior mean is piecewise linear.

Sampled trajectories (``samples=K``) draw the K support-state sequences from q = N(μ, Λ⁻¹) and join
them by the same interpolation (the GP's conditional mean between the drawn support states).

Shapes: T exported times, n dof.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass

import numpy as np
import torch

__all__ = ["Trajectory", "trajectory", "handed_out_index", "FORMATS"]

FORMATS = (".csv", ".json", ".yaml", ".yml")

# a grid time this close (s) to a support time is that support time, so it is hit exactly
_SNAP = 1e-9


@dataclass(frozen=True)
class Trajectory:
    """A joint trajectory sampled at ``times``.

    Attributes:
        times: (T,) seconds from the start.
        positions, velocities, accelerations: (T, n) q, q̇, q̈ (rad, rad/s, rad/s² for revolute joints).
        joint_names: n names in the order of the columns (the robot's q order, URDF order).
        seed: index of the plan (batch element of the result) it comes from.
        rate: the sampling rate (Hz) of the grid ``times`` was built from.
        samples: K further trajectories on the same times, each from support states drawn from q.
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    joint_names: tuple
    seed: int = 0
    rate: float = 100.0
    samples: tuple = ()

    def joint_trajectory(self) -> dict:
        """The trajectory as the fields of a ROS ``trajectory_msgs/JointTrajectory`` message:
        ``{header: {frame_id}, joint_names, points: [{positions, velocities, accelerations, effort,
        time_from_start: {secs, nsecs}}]}``."""
        points = []
        for k, t in enumerate(self.times):
            secs = int(math.floor(t))
            nsecs = int(round((t - secs) * 1e9))
            if nsecs >= 1_000_000_000:
                secs, nsecs = secs + 1, nsecs - 1_000_000_000
            points.append({"positions": self.positions[k].tolist(), "velocities": self.velocities[k].tolist(),
                           "accelerations": self.accelerations[k].tolist(), "effort": [],
                           "time_from_start": {"secs": secs, "nsecs": nsecs}})
        return {"header": {"seq": 0, "stamp": {"secs": 0, "nsecs": 0}, "frame_id": ""},
                "joint_names": list(self.joint_names), "points": points}

    def _arrays(self) -> dict:
        return {"times": self.times.tolist(), "positions": self.positions.tolist(),
                "velocities": self.velocities.tolist(), "accelerations": self.accelerations.tolist()}

    def save(self, path) -> str:
        """Write to ``path``; the format comes from its extension (see :data:`FORMATS`):

        * ``.csv``: header ``trajectory,time,<j>_pos..., <j>_vel..., <j>_acc...``, one row per time;
          ``trajectory`` is 0 for this one and 1 … K for the samples;
        * ``.json``: ``{joint_names, rate, seed, mean: {times, positions, velocities, accelerations},
          samples: [{...}, ...]}``;
        * ``.yaml``: one ROS JointTrajectory document (:meth:`joint_trajectory`), followed by one
          more document per sample.
        """
        from .io import atomic_path
        path = os.fspath(path)
        ext = os.path.splitext(path)[1].lower()
        if ext not in FORMATS:
            raise ValueError(f"cannot tell the trajectory format from {path!r}; end the name with "
                             + ", ".join(FORMATS[:3]))
        everything = (self,) + tuple(self.samples)
        with atomic_path(path) as tmp:
            if ext == ".csv":
                names = list(self.joint_names)
                head = ["trajectory", "time"] + [f"{j}_{kind}" for kind in ("pos", "vel", "acc") for j in names]
                rows = [",".join(head)]
                for k, tr in enumerate(everything):
                    block = np.concatenate([tr.times[:, None], tr.positions, tr.velocities, tr.accelerations], 1)
                    rows += [f"{k}," + ",".join(repr(float(v)) for v in row) for row in block]
                text = "\n".join(rows) + "\n"
            elif ext == ".json":
                text = json.dumps({"joint_names": list(self.joint_names), "rate": self.rate, "seed": self.seed,
                                   "mean": self._arrays(), "samples": [s._arrays() for s in self.samples]})
            else:
                import yaml
                text = yaml.safe_dump_all([tr.joint_trajectory() for tr in everything], sort_keys=False,
                                          default_flow_style=None)
            with open(tmp, "w") as fh:
                fh.write(text)
        return path


def handed_out_index(result) -> int:
    """The plan a result hands out (:meth:`~torch_gvimp.result.PlanResult.best_index`: the report's
    choice for a multi-stage plan, else the element of least total objective)."""
    return result.best_index


def _interpolation_rate(tau: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """dΓ/dτ and dΨ/dτ (2, 2) for one dof (formulas in the module docstring)."""
    q = np.array([[tau ** 3 / 3, tau ** 2 / 2], [tau ** 2 / 2, tau]])
    dq = np.array([[tau ** 2, tau], [tau, 1.0]])
    s = dt - tau
    phi_s_t = np.array([[1.0, 0.0], [s, 1.0]])
    e = np.array([[0.0, 0.0], [1.0, 0.0]])
    q_inv = np.array([[12 / dt ** 3, -6 / dt ** 2], [-6 / dt ** 2, 4 / dt]])
    phi_dt = np.array([[1.0, dt], [0.0, 1.0]])
    dpsi = (dq @ phi_s_t - q @ e) @ q_inv
    dgamma = np.array([[0.0, 1.0], [0.0, 0.0]]) - dpsi @ phi_dt
    return dgamma, dpsi


def _grid(total_time: float, rate: float, support: np.ndarray) -> np.ndarray:
    """Times k/rate, k = 0 … ⌊T·rate⌋, with every support time merged in (exactly)."""
    k = np.arange(int(math.floor(total_time * rate + _SNAP)) + 1)
    t = k / rate
    # snap grid times onto support times, then add the support times the grid misses
    near = np.abs(t[:, None] - support[None, :])
    hit = near.min(1) < _SNAP
    t[hit] = support[near.argmin(1)[hit]]
    t = np.concatenate([t, support])
    return np.unique(t)


def _interpolate(states: np.ndarray, support: np.ndarray, times: np.ndarray, n: int):
    """GP-mean interpolation of support states (N, 2n) at ``times`` → q, q̇, q̈ each (T, n)."""
    from .factors.gp import gp_interpolation
    N = states.shape[0]
    dt = float(support[1] - support[0])
    seg = np.clip(np.searchsorted(support, times, side="right") - 1, 0, N - 1)
    tau = times - support[seg]
    padded = np.concatenate([states, states[-1:]], 0)        # the last support time has τ = 0: Ψ = 0
    p0, v0 = padded[seg, :n], padded[seg, n:]
    p1, v1 = padded[seg + 1, :n], padded[seg + 1, n:]
    coef = np.empty((len(times), 4, 4))                         # rows q, q̇, q̈; cols p_i, v_i, p_{i+1}, v_{i+1}
    cache = {}
    for k, tk in enumerate(tau):
        key = round(float(tk), 12)
        if key not in cache:
            g, p = gp_interpolation(float(tk), dt, 1.0, 1)          # qc cancels (Qc = qc·I)
            g, p = g.numpy(), p.numpy()
            dg, dp = _interpolation_rate(float(tk), dt)
            cache[key] = np.stack([np.concatenate([g[0], p[0]]), np.concatenate([g[1], p[1]]),
                                   np.concatenate([dg[1], dp[1]]), np.zeros(4)])
        coef[k] = cache[key]
    out = [coef[:, r, 0:1] * p0 + coef[:, r, 1:2] * v0 + coef[:, r, 2:3] * p1 + coef[:, r, 3:4] * v1
           for r in range(3)]
    # at a support time Γ = I and Ψ = 0 exactly, so q is the support state to the bit
    return out


def trajectory(result, rate: float = 100.0, seed: int | None = None, samples: int = 0,
               generator: torch.Generator | None = None) -> Trajectory:
    """The plan ``seed`` of ``result`` sampled at ``rate`` Hz by GP interpolation.

    Args:
        result: a :class:`~torch_gvimp.PlanResult` with its ``problem`` (for dt and joint names).
        rate: samples per second, > 0. The times are k/rate up to the plan's duration, with every
            support time added where the grid misses it (none when dt·rate is an integer).
        seed: batch element to export (default: :func:`handed_out_index`, the plan handed out).
        samples: K ≥ 0 further trajectories from support states drawn from q = N(μ, Λ⁻¹).
        generator: torch generator for the draws (default: torch's global one).

    Returns:
        :class:`Trajectory` with times (T,), positions, velocities, accelerations (T, n), float64.

    Example:
        >>> import torch, torch_gvimp as tg
        >>> from torch_gvimp.trajectory import trajectory
        >>> sdf = tg.SDFGrid.from_boxes([[0.0, 3.0]], [[1.0, 1.0]], origin=(-5, -5), shape=(101, 101), cell_size=0.1)
        >>> p = tg.Problem(tg.PointRobot(dim=2, radius=0.5), sdf, start=[-4, 0.0], goal=[4, 0.0], n_states=6, total_time=1.0)
        >>> r = tg.GVIPlanner(iterations=2).solve(p)
        >>> tr = trajectory(r, rate=50)
        >>> tr.times.shape, tr.positions.shape, bool((tr.positions[::10] == r.mean[0, :, :2].numpy()).all())
        ((51,), (51, 2), True)
    """
    problem = result.problem
    if problem is None:
        raise ValueError("the result has no problem (it could not be rebuilt when loaded), so its time step and "
                         "joint names are unknown; restore the robot/scene files it names and load it again")
    if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
        raise ValueError(f"rate must be a finite number of samples per second > 0, got {rate!r}; e.g. rate=100")
    B = result.mean.shape[0]
    if seed is None:
        seed = handed_out_index(result)
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed < B:
        raise ValueError(f"seed must be a plan index in 0 … {B - 1} (the result holds {B} plan(s)), got {seed!r}")
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 0:
        raise ValueError(f"samples must be an integer >= 0, got {samples!r}")
    n = problem.dof
    N = problem.n_states
    support = np.linspace(0.0, float(problem.total_time), N)
    times = _grid(float(problem.total_time), float(rate), support)
    names = tuple(getattr(problem.robot, "joint_names", None) or [f"q{j}" for j in range(n)])

    def make(states, extra=()):
        q, v, a = _interpolate(states, support, times, n)
        for arr in (q, v, a):
            arr.setflags(write=False)
        return Trajectory(times, q, v, a, names, seed, float(rate), tuple(extra))

    drawn = ()
    if samples:
        x = result.index(seed).sample(samples, generator=generator)[0]          # (K, N, D)
        drawn = tuple(make(s) for s in x.detach().cpu().double().numpy())
    times.setflags(write=False)
    return make(result.mean[seed].detach().cpu().double().numpy(), drawn)
