"""Library defaults per robot, and the multi-stage GVI-MP plan that ``torch-gvimp plan`` runs.

Chosen with ``scripts/success_rate.py`` (issue 8) on hard random problems: start and goal drawn
inside 90 % of the joint limits, both 5 cm clear, the straight line between them in collision;
success judged independently of the planner (exact box distances at 10 GP-interpolated states per
segment, and the joint limits). ``docs/success-rate.md`` has the tables and the ablation behind
each choice.

Robots come in three kinds (:func:`robot_kind`): ``"point"`` (a :class:`~torch_gvimp.PointRobot`),
``"arm2d"`` (an arm in the plane, e.g. ``planar_2link``) and ``"arm3d"`` (any other arm, e.g.
``wam``). Every function takes a robot object or a shipped robot name.

- :func:`problem_defaults` → :class:`~torch_gvimp.Problem` keyword arguments,
- :func:`planner_defaults` → :class:`~torch_gvimp.GVIPlanner` keyword arguments,
- :func:`default_seeds` → K, :func:`strategy_defaults` → the :class:`Strategy` below,
- :func:`plan_with_defaults` → the plan:

1. K seeds in one batch (:func:`initial_seeds`): the straight line, GP-bridge perturbations and GP
   means through random via-points, each pulled inside the joint limits; one ``solve``;
2. the planner's own dense check (:func:`own_check`): each mean GP-interpolated at 10 states per
   segment, every sphere against the problem's SDF grid, every joint against its limits;
3. if no seed passes: a short polish of the batch with GP-interpolated collision factors (they
   see obstacles between support states), then the check again;
4. if still none passes: up to ``restarts`` more rounds of K fresh seeds (steps 1–3);
5. if still none passes (``map_rescue``): a Laplace-initialised stage: the MAP of the same factor
   graph by Gauss–Newton/Levenberg–Marquardt (:class:`~torch_gvimp.GPMP2`'s solver) from round
   0's seeds, then GVI steps from μ = MAP, Λ = its Gauss–Newton Hessian / T;
6. the plan handed out (``settings["best_index"]``) is the lowest total objective V among the
   seeds that pass the own check (the paper's risk measure, restricted to plans the planner itself
   finds collision free), else the lowest V of the last stage, reported as failed.

Steps 3–5 run only when needed, so a typical plan costs one batched solve. The own check uses only
what the planner has (its SDF grid, the robot's limits), never the boxes a benchmark checks with.
"""
from __future__ import annotations

import copy
import time
from dataclasses import asdict, dataclass

import torch

from .factors import Taps
from .gvi import GVIPlanner, PlanResult

__all__ = ["robot_kind", "problem_defaults", "planner_defaults", "gpmp2_defaults", "default_seeds",
           "strategy_defaults", "Strategy", "plan_with_defaults", "initial_seeds", "seed_means", "inside_limits",
           "own_check", "own_self_clearance", "dense_states", "with_interpolation"]


@dataclass
class Strategy:
    """The stages of :func:`plan_with_defaults` (see the module docstring).

    Attributes:
        seeds: K, plans per round in one batch.
        init: "mixed" (:func:`torch_gvimp.explore.initial_means`: the straight line, GP-bridge
            perturbations and GP means through random via-points) or "bridge" (the straight line
            and GP-bridge perturbations only, :func:`seed_means`).
        seed_std: scale of the GP-bridge perturbations.
        check_points: GP-interpolated states per segment in :func:`own_check`.
        check_margin: clearance the own check asks for, in cells of the SDF grid (multilinear
            interpolation of a distance field is exact along a face but reads up to ~0.2 cell
            too far near edges and corners; 0.25 cell is 2.5 mm on ``wam_desk``).
        limit_tol: joint-limit violation (rad) the own check tolerates.
        polish_iterations: steps of the polish (0: no polish), run on a round's K seeds when none
            of them passes the own check.
        polish_interpolation: GP-interpolated collision states per segment during the polish.
        restarts: further rounds of K fresh seeds (each planned, and polished if needed) while no
            seed has passed.
        map_rescue: when every round failed, a last stage started from the MAP (Laplace
            initialisation): Gauss–Newton (:class:`~torch_gvimp.GPMP2`'s solver, the same factor
            graph) from round 0's initial means, then ``map_iterations`` GVI steps at
            ``map_temperature`` from μ = the MAP and Λ = its Gauss–Newton Hessian / T.
        map_temperature, map_iterations: of that stage's GVI steps.
        select: "checked" (lowest V among the seeds that pass the own check) or "total" (lowest V
            of all, the plain ``PlanResult.best()``; for the ablation).
        keep_inside_limits: pull every initial seed inside the joint limits (:func:`inside_limits`).
    """

    seeds: int = 4
    init: str = "mixed"
    seed_std: float = 1.0
    check_points: int = 10
    check_margin: float = 0.25
    limit_tol: float = 1e-3
    polish_iterations: int = 6
    polish_interpolation: int = 3
    restarts: int = 3
    map_rescue: bool = True
    map_temperature: float = 1.0
    map_iterations: int = 10
    select: str = "checked"
    keep_inside_limits: bool = True


_WAM_PLANNER = dict(temperature=10.0, high_temperature=30.0, low_temp_iterations=10, iterations=14, step_size=0.35,
                    backtracks=10, init_precision=20.0, quadrature="sphere3")
_WAM_PROBLEM = dict(n_states=25, total_time=4.0, qc=0.8, sigma_obs=2e-4, epsilon=0.15, interpolation=0,
                    limit_margin=0.05)

_DEFAULTS = {
    "arm3d": dict(problem=_WAM_PROBLEM, planner=_WAM_PLANNER,
                  strategy=Strategy(seeds=4)),
    "arm2d": dict(problem=dict(n_states=30, total_time=8.0, qc=1.0, sigma_obs=0.002, epsilon=0.035, interpolation=0,
                               limit_margin=0.05),
                  planner=dict(temperature=1.0, high_temperature=10.0, low_temp_iterations=10, iterations=20,
                               step_size=0.45, backtracks=10, quadrature="gh6", init_precision=20.0),
                  strategy=Strategy(seeds=4)),
    "point": dict(problem=dict(n_states=15, total_time=2.5, qc=0.8, sigma_obs=0.001, epsilon=0.7, interpolation=1),
                  planner=dict(temperature=10.0, high_temperature=100.0, low_temp_iterations=6, iterations=15,
                               step_size=0.45, backtracks=10, quadrature="gh6", init_precision=20.0),
                  strategy=Strategy(seeds=4)),
}


_SHIPPED_KINDS = {"wam": "arm3d", "planar_2link": "arm2d", "point2d": "point", "point3d": "point"}


def robot_kind(robot) -> str:
    """"point" (a PointRobot), "arm2d" (planar workspace) or "arm3d" (anything else)."""
    from .robots import PointRobot, load
    if isinstance(robot, str):
        if robot in _SHIPPED_KINDS:
            return _SHIPPED_KINDS[robot]
        robot = load(robot)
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


def own_check(problem, mean: torch.Tensor, points: int = 10, limit_tol: float = 1e-3, margin_cells: float = 0.0):
    """The planner's own verdict on means (B, N, D), with what the planner has (its SDF grid, the
    robot's limits): (clearance (B,), limit violation (B,), passed (B,) bool).

    clearance is the smallest sdf(c_j) − r_j over every sphere of the interior support states and
    of ``points`` GP-interpolated states per segment; a mean passes when clearance ≥
    ``margin_cells`` × the grid's cell size, no joint leaves its limits by more than
    ``limit_tol`` and, with self-collision on, no checked sphere pair overlaps at those states
    (:func:`own_self_clearance`, reported apart in ``plan_with_defaults``' settings)."""
    with torch.no_grad():
        x = dense_states(problem, mean, points)[:, 1:-1]
        q = x[..., : problem.dof]
        clear = problem.obstacle.clearance(q).amin(-1)
        viol = torch.zeros_like(clear)
        limits = getattr(problem.robot, "joint_limits", None)
        if limits is not None:
            lo, hi = (torch.as_tensor(t).to(q) for t in limits)
            viol = torch.maximum(lo - q, q - hi).clamp_min(0).flatten(1).amax(-1)
    margin = margin_cells * float(getattr(problem.sdf, "cell_size", 0.0) or 0.0)
    return clear, viol, (clear >= margin) & (viol <= limit_tol) & (own_self_clearance(problem, mean, points) >= 0)


def own_self_clearance(problem, mean: torch.Tensor, points: int = 10) -> torch.Tensor:
    """(B,) smallest sphere-pair clearance ‖c_i − c_j‖ − r_i − r_j of the problem's self-collision
    pairs over the states :func:`own_check` looks at (+inf when self-collision is off)."""
    factor = getattr(problem, "self_collision", None)
    if factor is None:
        return torch.full(mean.shape[:1], float("inf"), dtype=mean.dtype, device=mean.device)
    with torch.no_grad():
        q = dense_states(problem, mean, points)[:, 1:-1, : problem.dof]
        return factor.clearance(q).amin(-1)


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


def _strategy(problem, strategy) -> Strategy:
    st = strategy_defaults(problem.robot)
    if isinstance(strategy, Strategy):
        return copy.copy(strategy)
    if strategy:
        unknown = set(strategy) - set(asdict(st))
        if unknown:
            raise ValueError(f"unknown strategy field(s) {sorted(unknown)}; known: {sorted(asdict(st))}")
        return Strategy(**{**asdict(st), **strategy})
    return st


def plan_with_defaults(problem, seeds: int | None = None, planner: GVIPlanner | None = None,
                       generator: torch.Generator | None = None, strategy: Strategy | dict | None = None,
                       init_mean: torch.Tensor | None = None) -> PlanResult:
    """GVI-MP with the library defaults: K seeds, own dense check, polish, restarts, selection.

    Round r = 0, 1, …, ``restarts`` (a round runs only while no seed has passed yet, and only
    round 0, without polish, when the start or the goal itself collides on the SDF grid: then no
    plan can pass):

    1. plan K seeds in one batch (round 0: ``init_mean`` or :func:`initial_seeds`, the straight line
       first; later rounds: K fresh seeds, the straight line left out) with ``planner``;
    2. :func:`own_check` every mean; if none passes, polish: ``polish_iterations`` more steps of
       all K from their (μ, Λ), at the planner's last temperature, on the problem with
       ``polish_interpolation`` GP-interpolated collision states per segment, then check again.

    The plan handed out, ``settings["best_index"]``, is the lowest total objective V among the
    seeds that pass the own check (they all come from the last stage run, so their V are
    comparable), else, when none passes, the lowest V of the last stage (a failure:
    ``settings["passed"]`` is False and ``own_check`` reports its penetration).

    Args:
        problem: the :class:`~torch_gvimp.Problem` (one start/goal pair).
        seeds: K (default :func:`default_seeds` of the robot).
        planner: the GVIPlanner of step 1 (default ``GVIPlanner(**planner_defaults(robot))``).
        generator: torch.Generator of the seeds.
        strategy: a :class:`Strategy`, or a dict of its fields overriding the robot's.
        init_mean: (K, N, D) initial means of round 0 instead of :func:`initial_seeds`.

    Returns:
        a :class:`~torch_gvimp.PlanResult` holding every seed of every round that ran, in order
        (K per round; ``mean`` (K·rounds, N, D), costs, history and covariances alike). A
        polished round's ``costs`` are those of the interpolated problem, and its ``history``
        continues through the polish (shorter histories are padded with their last row).
        ``result.problem`` is the problem the best seed's stage ran on. ``settings`` adds
        ``best_index``, ``passed`` (whether the best seed passed the own check), ``own_check``
        (per seed: clearance, limit_violation, passed), ``stages`` (per stage: name, rows,
        iterations, seconds, seeds passing) and ``strategy``; ``wall_time`` is the whole call.

    Example:
        >>> import torch, torch_gvimp as tg
        >>> from torch_gvimp.defaults import plan_with_defaults
        >>> scene = tg.scenes.load("narrow_gap")
        >>> p = scene.make_problem(0, warn_collisions=False)
        >>> r = plan_with_defaults(p, seeds=2, generator=torch.Generator().manual_seed(0))
        >>> r.mean.shape[0] % 2, 0 <= r.settings["best_index"] < r.mean.shape[0]
        (0, True)
    """
    t0 = time.perf_counter()
    st = _strategy(problem, strategy)
    if problem.batch_size != 1:
        raise ValueError(f"plan_with_defaults plans one start/goal pair; this problem has {problem.batch_size} "
                         "(plan each pair on its own)")
    K = st.seeds if seeds is None else seeds
    if not isinstance(K, int) or isinstance(K, bool) or K < 1:
        raise ValueError(f"seeds must be an integer >= 1, got {seeds!r}")
    if planner is None:
        planner = GVIPlanner(**planner_defaults(problem.robot))
    T_end = planner.temperature_at(max(planner.iterations - 1, 0))
    polisher = _replace(planner, T_end, st.polish_iterations)
    polish_problem = with_interpolation(problem, max(problem.interpolation, st.polish_interpolation))
    stages, rounds = [], []

    def run(name, pl, prob, mean, prec=None):
        ts = time.perf_counter()
        r = pl.solve(prob, init_mean=mean, init_precision=prec)
        check = own_check(prob, r.mean, st.check_points, st.limit_tol, st.check_margin)
        first = sum(len(x[0].mean) for x in rounds)
        stages.append({"stage": name, "rows": [first, first + K], "iterations": r.iterations,
                       "seconds": time.perf_counter() - ts, "passed": int(check[2].sum())})
        return r, check

    # with the start or the goal itself in collision no plan can pass the own check: plan once
    with torch.no_grad():
        ends = torch.cat([problem.start_state, problem.goal_state])[:, : problem.dof]
        boundary_clear = bool((problem.obstacle.clearance(ends) >= 0).all())
        if getattr(problem, "self_collision", None) is not None:
            boundary_clear = boundary_clear and bool((problem.self_collision.clearance(ends) >= 0).all())
    rounds_allowed = st.restarts + 1 if boundary_clear else 1
    for rnd in range(rounds_allowed):
        if rnd == 0:
            x0 = initial_seeds(problem, K, generator, st) if init_mean is None else init_mean
            round0_init = x0
        else:
            x0 = initial_seeds(problem, K + 1, generator, st)[1:]
        res, check = run(f"plan {rnd}", planner, problem, x0)
        if not bool(check[2].any()) and st.polish_iterations > 0 and boundary_clear:
            pol, check = run(f"polish {rnd}", polisher, polish_problem, res.mean, res.precision)
            pol.history = _cat_history(res.history, pol.history)
            pol.iterations += res.iterations
            res = pol
        rounds.append((res, check))
        if bool(check[2].any()):
            break
    if st.map_rescue and boundary_clear and not bool(rounds[-1][1][2].any()):
        rounds.append(_map_rescue(run, problem, planner, st, round0_init))
    last, (clear, viol, ok) = rounds[-1]
    total = last.costs["total"]
    offset = sum(len(r[0].mean) for r in rounds[:-1])
    passed = bool(ok.any())
    if st.select not in ("checked", "total"):
        raise ValueError(f"select must be 'checked' or 'total', got {st.select!r}")
    use = ok if st.select == "checked" and passed else torch.ones_like(ok)
    best = offset + int(torch.argmin(torch.where(use, total, torch.full_like(total, float("inf")))))
    passed = bool(ok[best - offset])
    out = _concat([r[0] for r in rounds]) if len(rounds) > 1 else last
    out.problem = last.problem
    out.iterations = sum(s["iterations"] for s in stages if s["stage"].startswith("plan")) + \
        sum(s["iterations"] for s in stages if s["stage"].startswith("polish"))
    out.wall_time = time.perf_counter() - t0
    cat = [torch.cat([r[1][j] for r in rounds]) for j in range(3)]
    out.settings = dict(last.settings, best_index=best, passed=passed, stages=stages, strategy=asdict(st),
                        boundary_clear=boundary_clear,
                        own_check={"clearance": cat[0].tolist(), "limit_violation": cat[1].tolist(),
                                   "passed": cat[2].tolist(),
                                   "self_clearance": own_self_clearance(problem, out.mean, st.check_points).tolist()})
    return out


def _map_rescue(run, problem, planner, st, x0):
    """Laplace-initialised GVI: the MAP of the same factor graph from x0 (Gauss–Newton /
    Levenberg–Marquardt, GPMP2's solver), then GVI from μ = MAP, Λ = GN Hessian / T."""
    from .gpmp2 import GPMP2
    from .linalg import BlockTridiag
    ts = time.perf_counter()
    gn = GPMP2().solve(problem, init_mean=x0)
    T = st.map_temperature
    lap = BlockTridiag(gn.precision.diag / T, gn.precision.lower / T)
    res, check = run("map rescue", _replace(planner, T, st.map_iterations), problem, gn.mean, lap)
    res.settings = dict(res.settings, map_iterations=gn.iterations, map_seconds=time.perf_counter() - ts)
    return res, check


def _concat(results) -> PlanResult:
    """One PlanResult holding the seeds of several solves of the same problem, in order.
    Histories of different lengths are padded with their last row."""
    from .linalg import BlockTridiag
    L = max(r.history["total"].shape[0] for r in results)

    def pad(h):
        return torch.cat([h, h[-1:].expand(L - h.shape[0], *h.shape[1:])], 0) if h.shape[0] < L else h
    keys = [k for k in results[0].history if all(k in r.history for r in results)]
    ckeys = [k for k in results[0].costs if all(k in r.costs for r in results)]
    lower = None if any(r.cov_lower is None for r in results) else torch.cat([r.cov_lower for r in results])
    first = results[0]
    return PlanResult(mean=torch.cat([r.mean for r in results]),
                      precision=BlockTridiag(torch.cat([r.precision.diag for r in results]),
                                             torch.cat([r.precision.lower for r in results])),
                      marginal_covariances=torch.cat([r.marginal_covariances for r in results]),
                      costs={k: torch.cat([r.costs[k] for r in results]) for k in ckeys},
                      history={k: torch.cat([pad(r.history[k]) for r in results], 1) for k in keys},
                      converged=torch.cat([r.converged for r in results]), iterations=first.iterations,
                      problem=first.problem, temperature=results[-1].temperature, wall_time=0.0,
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
        x = mixed(problem, k, generator, st.seed_std)
        return inside_limits(problem, x) if st.keep_inside_limits else x
    return seed_means(problem, k, st.seed_std, generator, keep_inside_limits=st.keep_inside_limits)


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
    room = torch.where(dq > 0, (hi - q0) / dq.clamp_min(1e-30),
                       torch.where(dq < 0, (lo - q0) / dq.clamp_max(-1e-30), inf))
    alpha = room.clamp_min(0).flatten(1).amin(-1).clamp(max=1.0)            # (B,)
    return base + alpha[:, None, None] * (means - base)


def seed_means(problem, k: int, seed_std: float = 1.0, generator=None, base=None,
               keep_inside_limits: bool = True) -> torch.Tensor:
    """(k, N, D): ``base`` (default the straight line) first, then base + ``seed_std`` × GP-bridge
    samples (:func:`torch_gvimp.gvi.bridge_samples`), kept inside the joint limits by
    :func:`inside_limits`."""
    base = problem.straight_line() if base is None else base.reshape(1, problem.n_states, problem.state_dim)
    if k == 1:
        return base.clone()
    noise = seed_std * _bridge(problem, k - 1, generator).to(base)
    x = base + noise
    return torch.cat([base, inside_limits(problem, x, base) if keep_inside_limits else x], 0)


def _bridge(problem, k, generator):
    from .gvi import bridge_samples
    return bridge_samples(problem, k, generator)


def _replace(planner, T, iterations):
    kw = {f: getattr(planner, f) for f in planner.__dataclass_fields__}
    kw.update(temperature=T, high_temperature=None, low_temp_iterations=0, iterations=iterations, callback=None,
              progress=False)
    return type(planner)(**kw)
