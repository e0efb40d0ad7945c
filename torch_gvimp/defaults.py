"""Library defaults per robot, and the multi-stage plan that ``torch-gvimp plan`` runs.

The settings were chosen with ``scripts/success_rate.py`` (issue 8) on hard random problems:
start and goal drawn inside 90 % of the joint limits, both 5 cm clear, the straight line between
them in collision; success judged by an independent check (exact box distances at 10
GP-interpolated states per segment, joint limits). ``docs/success-rate.md`` has the tables and the
ablation behind every number here.

Three robot kinds are told apart (:func:`robot_kind`): ``"point"`` (a :class:`PointRobot`),
``"arm2d"`` (a URDF arm in the plane, e.g. ``planar_2link``) and ``"arm3d"`` (any other URDF arm,
e.g. ``wam``). Every function accepts a robot object or a shipped robot name.

:func:`plan_with_defaults` is GVI-MP with the defaults:

1. ``K`` seeds (:func:`default_seeds`) in one batch: the straight line and K − 1 GP-bridge
   perturbations of it (:func:`torch_gvimp.gvi.initial_means`), ``iterations`` natural-gradient
   steps (low, then high temperature);
2. the planner's own dense check (:func:`own_check`): every mean GP-interpolated at
   ``check_points`` states per segment, every sphere against the planner's SDF grid, every joint
   against its limits;
3. only if no seed passes: up to ``rescue_rounds`` rescue rounds on the same batch, each
   ``rescue_iterations`` steps on the problem with ``rescue_interpolation`` GP-interpolated
   collision states per segment (obstacles between support states become visible to the
   optimiser), where the better half of the seeds (by V) continues from its (μ, Λ) and the others
   restart from the best seed's mean plus a GP-bridge perturbation of ``restart_std``;
4. the plan handed out is the seed of lowest total objective V among those that pass the own
   check (all seeds when none passes): ``result.settings["best_index"]``.

Nothing here looks at anything the planner does not have: the own check uses the problem's SDF
grid and the robot's limits, not the boxes that an independent benchmark checks against.
"""
from __future__ import annotations

import copy
import time
from dataclasses import asdict, dataclass

import torch

from .factors import Taps
from .gvi import GVIPlanner, PlanResult, initial_means

__all__ = ["robot_kind", "problem_defaults", "planner_defaults", "gpmp2_defaults", "default_seeds",
           "strategy_defaults", "Strategy", "plan_with_defaults", "seed_means", "initial_seeds", "inside_limits", "own_check", "dense_states", "with_interpolation"]


@dataclass
class Strategy:
    """The stages of :func:`plan_with_defaults` (see the module docstring).

    Attributes:
        seeds: K, plans per problem in one batch.
        seed_std: scale of the GP-bridge perturbations of seeds 1 … K − 1.
        init: "bridge" (straight line + GP-bridge perturbations, :func:`seed_means`) or "mixed"
            (:func:`torch_gvimp.explore.initial_means`: line, bridges and via-point means).
        check_points: GP-interpolated states per segment in :func:`own_check`.
        limit_tol: joint-limit violation (rad) the own check tolerates.
        rescue_rounds: rescue rounds when no seed passes the own check (0: none).
        rescue_interpolation: GP-interpolated collision states per segment during a rescue.
        rescue_iterations: natural-gradient steps per rescue round (at the high temperature).
        restart_std: scale of the GP-bridge perturbation of the restarted seeds ("polish").
        rescue: "restart" (K fresh seeds through the whole schedule) or "polish" (continue the
            better half on the problem with ``rescue_interpolation``, restart the rest near the
            best mean).
    """

    seeds: int = 4
    seed_std: float = 1.0
    init: str = "bridge"
    check_points: int = 10
    limit_tol: float = 1e-3
    rescue_rounds: int = 2
    rescue_interpolation: int = 3
    rescue_iterations: int = 10
    restart_std: float = 0.5
    rescue: str = "restart"


_WAM_PLANNER = dict(temperature=10.0, high_temperature=100.0, low_temp_iterations=10, iterations=14, step_size=0.35,
                    backtracks=10, init_precision=20.0, quadrature="sphere3")
_WAM_PROBLEM = dict(n_states=25, total_time=4.0, qc=0.8, sigma_obs=2e-4, epsilon=0.15, interpolation=1, limit_margin=0.05)

_DEFAULTS = {
    "arm3d": dict(problem=_WAM_PROBLEM, planner=_WAM_PLANNER,
                  strategy=Strategy(seeds=4, init="mixed", rescue="restart", rescue_rounds=3)),
    "arm2d": dict(problem=dict(n_states=50, total_time=8.0, qc=1.0, sigma_obs=0.01, epsilon=0.035, interpolation=0),
                  planner=dict(temperature=1.0, high_temperature=10.0, low_temp_iterations=10, iterations=20,
                               step_size=0.45, backtracks=10, quadrature="gh6", init_precision=20.0),
                  strategy=Strategy(seeds=4)),
    "point": dict(problem=dict(n_states=15, total_time=2.5, qc=0.8, sigma_obs=0.0035, epsilon=0.7, interpolation=0),
                  planner=dict(temperature=10.0, high_temperature=100.0, low_temp_iterations=6, iterations=15,
                               step_size=0.45, backtracks=10, quadrature="gh6", init_precision=20.0),
                  strategy=Strategy(seeds=4)),
}


def _as_robot(robot):
    if isinstance(robot, str):
        from .robots import load
        return load(robot)
    return robot


def robot_kind(robot) -> str:
    """"point" (a PointRobot), "arm2d" (planar workspace) or "arm3d" (anything else)."""
    from .robots import PointRobot
    robot = _as_robot(robot)
    if isinstance(robot, PointRobot):
        return "point"
    return "arm2d" if getattr(robot, "workspace_dim", 3) == 2 else "arm3d"


def problem_defaults(robot) -> dict:
    """:class:`~torch_gvimp.Problem` keyword arguments for this robot (a fresh dict)."""
    return dict(_DEFAULTS[robot_kind(robot)]["problem"])


def planner_defaults(robot) -> dict:
    """:class:`~torch_gvimp.GVIPlanner` keyword arguments for this robot (a fresh dict)."""
    return dict(_DEFAULTS[robot_kind(robot)]["planner"])


def gpmp2_defaults(robot) -> dict:
    """:class:`~torch_gvimp.GPMP2` keyword arguments for this robot (its own defaults)."""
    return {}


def strategy_defaults(robot) -> Strategy:
    """The :class:`Strategy` of :func:`plan_with_defaults` for this robot (a fresh copy)."""
    return copy.copy(_DEFAULTS[robot_kind(robot)]["strategy"])


def default_seeds(robot) -> int:
    """K, the number of seeds planned in one batch by default."""
    return strategy_defaults(robot).seeds


# ---------------------------------------------------------------------------------------------
# the planner's own dense check
# ---------------------------------------------------------------------------------------------

def dense_states(problem, mean: torch.Tensor, points: int) -> torch.Tensor:
    """Support states and ``points`` GP-interpolated states inside every segment, in time order:
    (B, N, D) → (B, (N − 1)(points + 1) + 1, D)."""
    B, N, D = mean.shape
    taps = Taps(N, problem.dt, problem.dof, points, dtype=mean.dtype, device=mean.device)
    return torch.cat([taps.states(mean).reshape(B, -1, D), mean[:, -1:]], 1)


def own_check(problem, mean: torch.Tensor, points: int = 10, limit_tol: float = 1e-3):
    """The planner's own verdict on means (B, N, D), with what the planner has (its SDF grid, the
    robot's limits): (clearance (B,), limit violation (B,), passed (B,) bool).

    clearance is the smallest sdf(c_j) − r_j over every sphere of the interior support states and
    of ``points`` GP-interpolated states per segment; a mean passes when clearance ≥ 0 and no joint
    leaves its limits by more than ``limit_tol``."""
    with torch.no_grad():
        x = dense_states(problem, mean, points)[:, 1:-1]
        q = x[..., : problem.dof]
        clear = problem.obstacle.clearance(q).amin(-1)
        viol = torch.zeros_like(clear)
        limits = getattr(problem.robot, "joint_limits", None)
        if limits is not None:
            lo, hi = (torch.as_tensor(t).to(q) for t in limits)
            viol = torch.maximum(lo - q, q - hi).clamp_min(0).flatten(1).amax(-1)
    return clear, viol, (clear >= 0) & (viol <= limit_tol)


def with_interpolation(problem, k: int):
    """A shallow copy of ``problem`` whose state factors are evaluated at k GP-interpolated states
    per segment (and the support states)."""
    if k == problem.interpolation:
        return problem
    out = copy.copy(problem)
    out.interpolation = k
    out.taps = Taps(problem.n_states, problem.dt, problem.dof, k, dtype=problem.dtype, device=problem.device)
    return out


# ---------------------------------------------------------------------------------------------
# the multi-stage plan
# ---------------------------------------------------------------------------------------------

def _cat_history(a: dict, b: dict) -> dict:
    """Histories of two consecutive stages (row 0 of b repeats the end of a and is dropped)."""
    return {k: torch.cat([a[k], b[k][1:]], 0) for k in a if k in b}


def plan_with_defaults(problem, seeds: int | None = None, planner: GVIPlanner | None = None,
                       generator: torch.Generator | None = None, strategy: Strategy | dict | None = None,
                       init_mean: torch.Tensor | None = None) -> PlanResult:
    """GVI-MP with the library defaults: K seeds, own dense check, rescue rounds, selection.

    Args:
        problem: the :class:`~torch_gvimp.Problem` (one start/goal pair).
        seeds: K (default :func:`default_seeds` of the robot).
        planner: the GVIPlanner of the first stage (default ``GVIPlanner(**planner_defaults)``).
        generator: torch.Generator of the seed and restart perturbations.
        strategy: a :class:`Strategy` or a dict of its fields overriding the robot's.
        init_mean: (K, N, D) initial means instead of the straight line + GP-bridge seeds.

    Returns:
        the :class:`~torch_gvimp.PlanResult` of the whole batch of K seeds after the last stage
        (``problem`` is that stage's problem: with interpolated collision states after a rescue).
        ``settings`` adds ``best_index`` (the seed handed out: lowest total V among the seeds that
        pass :func:`own_check`, else lowest V), ``own_check`` (per seed: clearance, limit violation,
        passed), ``stages`` (name, iterations, seconds, seeds passing after it) and ``strategy``.
        ``history`` spans all stages; ``wall_time`` is the whole call.

    Example:
        >>> import torch, torch_gvimp as tg
        >>> from torch_gvimp.defaults import plan_with_defaults
        >>> scene = tg.scenes.load("narrow_gap")
        >>> p = scene.make_problem(0, warn_collisions=False)
        >>> r = plan_with_defaults(p, seeds=2, generator=torch.Generator().manual_seed(0))
        >>> r.mean.shape[0], 0 <= r.settings["best_index"] < 2
        (2, True)
    """
    t0 = time.perf_counter()
    st = strategy_defaults(problem.robot)
    if isinstance(strategy, Strategy):
        st = copy.copy(strategy)
    elif strategy:
        st = Strategy(**{**asdict(st), **strategy})
    if problem.batch_size != 1:
        raise ValueError(f"plan_with_defaults plans one start/goal pair; this problem has {problem.batch_size}")
    K = st.seeds if seeds is None else int(seeds)
    if K < 1:
        raise ValueError(f"seeds must be an integer >= 1, got {seeds!r}")
    if planner is None:
        planner = GVIPlanner(**planner_defaults(problem.robot))
    if init_mean is None:
        init_mean = initial_seeds(problem, K, generator, st)
    stages = []

    def stage(name, pl, prob, mean, prec=None):
        ts = time.perf_counter()
        r = pl.solve(prob, init_mean=mean, init_precision=prec)
        clear, viol, ok = own_check(prob, r.mean, st.check_points, st.limit_tol)
        stages.append({"stage": name, "iterations": r.iterations, "seconds": time.perf_counter() - ts,
                       "passed": int(ok.sum())})
        return r, clear, viol, ok

    res, clear, viol, ok = stage("plan", planner, problem, init_mean)
    parts = [(res, clear, viol, ok)]
    for rnd in range(st.rescue_rounds):
        if bool(ok.any()):
            break
        if st.rescue == "restart":
            # K fresh seeds (never the straight line again), the whole schedule, same problem
            fresh = initial_seeds(problem, K + 1, generator, st)[1:]
            res, clear, viol, ok = stage(f"restart {rnd + 1}", planner, problem, fresh)
            parts.append((res, clear, viol, ok))
        else:
            res, clear, viol, ok = _polish(stage, rnd, res, problem, planner, st, generator, K)
            parts[-1] = (res, clear, viol, ok)
    if len(parts) > 1:
        res = _concat([p[0] for p in parts])
        clear, viol, ok = (torch.cat([p[j] for p in parts]) for j in (1, 2, 3))
    total = res.costs["total"]
    pick = torch.where(ok, total, torch.full_like(total, float("inf"))) if bool(ok.any()) else total
    best = int(torch.argmin(pick))
    res.iterations = sum(s["iterations"] for s in stages)
    res.wall_time = time.perf_counter() - t0
    res.settings = dict(res.settings, best_index=best, stages=stages, strategy=asdict(st),
                        own_check={"clearance": clear.tolist(), "limit_violation": viol.tolist(),
                                   "passed": ok.tolist()})
    return res


def _polish(stage, rnd, res, problem, planner, st, generator, K):
    """Rescue by continuing: the better half (by V) goes on from its (μ, Λ), the rest restart from
    the best mean + a GP-bridge perturbation, all on the problem with more interpolated states,
    at the high temperature (the ablation's "polish" variant)."""
    rescue_problem = with_interpolation(problem, max(problem.interpolation, st.rescue_interpolation))
    T_hi = planner.high_temperature if planner.high_temperature is not None else planner.temperature
    rescuer = _replace(planner, T_hi, st.rescue_iterations)
    order = torch.argsort(res.costs["total"])
    mean, prec = res.mean.clone(), res.precision
    redo = order[(K + 1) // 2:]
    if len(redo):
        mean[redo] = seed_means(problem, len(redo) + 1, st.restart_std, generator, res.mean[order[0]])[1:]
        fresh = type(prec).identity(len(redo), problem.n_states, problem.state_dim, planner.init_precision,
                                    dtype=mean.dtype, device=mean.device)
        diag, lower = prec.diag.clone(), prec.lower.clone()
        diag[redo], lower[redo] = fresh.diag, fresh.lower
        prec = type(prec)(diag, lower)
    out = stage(f"polish {rnd + 1}", rescuer, rescue_problem, mean, prec)
    out[0].history = _cat_history(res.history, out[0].history)
    return out


def _concat(results) -> PlanResult:
    """One PlanResult holding the seeds of several solves of the same problem, in order.
    Histories of different lengths are padded with their last row."""
    from .linalg import BlockTridiag
    L = max(r.history["total"].shape[0] for r in results)

    def pad(h):
        return torch.cat([h, h[-1:].expand(L - h.shape[0], *h.shape[1:])], 0) if h.shape[0] < L else h
    keys = set.intersection(*(set(r.history) for r in results))
    history = {k: torch.cat([pad(r.history[k]) for r in results], 1) for k in results[0].history if k in keys}
    ckeys = [k for k in results[0].costs if all(k in r.costs for r in results)]
    first = results[0]
    lower = None if first.cov_lower is None else torch.cat([r.cov_lower for r in results])
    return PlanResult(mean=torch.cat([r.mean for r in results]),
                      precision=BlockTridiag(torch.cat([r.precision.diag for r in results]),
                                             torch.cat([r.precision.lower for r in results])),
                      marginal_covariances=torch.cat([r.marginal_covariances for r in results]),
                      costs={k: torch.cat([r.costs[k] for r in results]) for k in ckeys}, history=history,
                      converged=torch.cat([r.converged for r in results]), iterations=first.iterations,
                      problem=first.problem, temperature=first.temperature, wall_time=0.0,
                      settings=dict(first.settings), cov_lower=lower)


def initial_seeds(problem, k: int, generator=None, strategy: Strategy | None = None) -> torch.Tensor:
    """(k, N, D) initial means of :func:`plan_with_defaults` (give the same ones to GPMP2 for a
    fair comparison): the straight line first, then per ``strategy.init`` GP-bridge perturbations
    (:func:`seed_means`) or the mix of :func:`torch_gvimp.explore.initial_means` (bridges and
    GP means through random via-points), every seed pulled towards the straight line just enough
    that its support configurations stay inside the joint limits (:func:`inside_limits`)."""
    st = strategy_defaults(problem.robot) if strategy is None else strategy
    if st.init not in ("bridge", "mixed"):
        raise ValueError(f"init must be 'bridge' or 'mixed', got {st.init!r}")
    if st.init == "mixed" and k > 1:
        from .explore import initial_means as mixed
        return inside_limits(problem, mixed(problem, k, generator, st.seed_std))
    return seed_means(problem, k, st.seed_std, generator)


def inside_limits(problem, means: torch.Tensor, base: torch.Tensor | None = None) -> torch.Tensor:
    """means (B, N, D) moved towards ``base`` (default the straight line, which lies inside the
    limits when start and goal do), x ← base + α (x − base) with the largest α ∈ [0, 1] per mean
    that keeps every support configuration inside the robot's joint limits.

    A seed that starts outside the limits sits against the stiff joint-limit factor and rarely
    recovers in the iterations a plan has (on hard WAM-desk problems a third of the bridge seeds
    did)."""
    limits = getattr(problem.robot, "joint_limits", None)
    if limits is None:
        return means
    base = problem.straight_line() if base is None else base.reshape(1, problem.n_states, problem.state_dim)
    base = base.to(means)
    n = problem.dof
    lo, hi = (torch.as_tensor(t).to(means) for t in limits)
    q0, dq = base[..., :n], means[..., :n] - base[..., :n]
    inf = torch.full_like(dq, float("inf"))
    room = torch.where(dq > 0, (hi - q0) / dq.clamp_min(1e-30), torch.where(dq < 0, (lo - q0) / dq.clamp_max(-1e-30), inf))
    alpha = room.clamp_min(0).flatten(1).amin(-1).clamp(max=1.0)            # (B,)
    return base + alpha[:, None, None] * (means - base)


def seed_means(problem, k: int, seed_std: float = 1.0, generator=None, base=None) -> torch.Tensor:
    """(k, N, D): ``base`` (default the straight line) first, then base + ``seed_std`` × GP-bridge
    samples (:func:`torch_gvimp.gvi.bridge_samples`), kept inside the joint limits by
    :func:`inside_limits`."""
    base = problem.straight_line() if base is None else base.reshape(1, problem.n_states, problem.state_dim)
    if k == 1:
        return base.clone()
    noise = seed_std * _bridge(problem, k - 1, generator).to(base)
    return torch.cat([base, inside_limits(problem, base + noise, base)], 0)


def _bridge(problem, k, generator):
    from .gvi import bridge_samples
    return bridge_samples(problem, k, generator)


def _replace(planner, T, iterations):
    kw = {f: getattr(planner, f) for f in planner.__dataclass_fields__}
    kw.update(temperature=T, high_temperature=None, low_temp_iterations=0, iterations=iterations, callback=None,
              progress=False)
    return type(planner)(**kw)
