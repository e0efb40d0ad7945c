"""Real-arm benchmark (issue 14): Panda and UR5 in MotionBenchMaker-like scenes, GVI-MP (the
library defaults), GPMP2 and OMPL RRTConnect, all judged on the arm's meshes.

    python scripts/arm_benchmark.py --robots erd_ur5 erd_panda --problems 50 --seed 100 --out bench_arm
    python scripts/arm_benchmark.py --fast --robots erd_ur5 --families box      # a few problems, short timeouts
    python scripts/arm_benchmark.py --load bench_arm/problems.json --methods ompl  # the same problems again
    python scripts/arm_benchmark.py --load bench_arm/problems.json --export-moveit mbm  # as MoveIt scene + request files

Problems (:mod:`benchmark_scenes`): seven families of boxes and cylinders, each scene and each
object perturbed in position and yaw by the seed, the start a fixed ready configuration, the goal
a grasp-like configuration found by IK, 3–10 mm from the scene on the meshes, self-collision free
and inside the joint limits. They are written to ``<out>/problems.json`` so every planner runs on
identical problems. The seeds used while tuning must never be those of a reported table.

Judge (:mod:`torch_gvimp.judge`, independent of the planner): yourdfpy kinematics, the URDF's
collision meshes and python-fcl, the SRDF's skipped pairs. A plan succeeds on "env" when every
judged state is clear of the scene and inside the joint limits, on "env+self" when in addition no
checked pair of links touches. Both also ask that the plan start at the start and end at the goal:
its first and last states within ``ENDS_TOL`` (0.01 rad, MoveIt's default allowed start
tolerance of trajectory execution) of them, joint by joint (``end_error``). "env+self, reported"
asks in addition that the planner reported the plan as a success (GVI-MP, GPMP2: its own check
passed, else ``torch-gvimp plan`` reports the plan as failed); OMPL's solved paths count as reported.
GPMP2 reports no verdict of its own (its records' ``own_check`` is the plain check, without the
tolerance near a tight end, which its MAPs, touching their grasp objects, nearly always fail):
its column shows –.

Methods:

- ``gvi``: :func:`torch_gvimp.defaults.plan_with_defaults` (K seeds, its own check, polish,
  restarts, global RRT seeds, MAP rescue) on a :class:`~torch_gvimp.Problem` with the robot's
  library defaults (``--strategy``/``--problem``/``--planner FIELD=VALUE`` override them, for
  ablations); the plan handed out (``report.best_index``) is judged at its support states and 10
  GP-interpolated states per segment (the judge's own interpolation).
- ``gpmp2``: :class:`~torch_gvimp.GPMP2` with its defaults from the same K initial means
  (:func:`torch_gvimp.seeds.for_strategy`, same generator seed); the lowest MAP cost is judged
  the same way.
- ``ompl``: RRTConnect (OMPL 2.0) in the joint-limit box, the judge as the state validity checker
  (env + self + limits), motions checked at OMPL's discrete resolution (``--ompl-step`` rad apart),
  then OMPL's path simplifier. Success at 1 s and at 5 s is whether a path was found within that
  planning time on OMPL's clock (one run of ``--ompl-timeout`` s per problem, "–" for a budget
  longer than the run's; the simplification is not counted in the 1 s / 5 s but in the time
  column). The simplified path is judged as the straight segments
  OMPL validated, at most ``--ompl-step`` apart.

Time per problem: what a user waits for on a new scene. GVI-MP/GPMP2: scene → SDF grid
(:func:`scene_to_planner`), the Problem, planning and the planner's own check. Done once per
robot and not counted: loading the robot and its spheres, and a warm-up that runs every stage
once on a made-up scene (:meth:`PlannerSide.warm_up`), as a long-running planning process would
at start-up. OMPL: planning and simplification.

Path length: Σ ‖Δq‖ in joint space over the judged states.

Smoothness: ∫ ‖q̈‖² dt over the trajectory at the plan's duration T (the GVI defaults'
``total_time``). GVI-MP/GPMP2: the GP posterior mean, the cubic Hermite curve through the support
states and their velocities (exact). OMPL: the simplified waypoints timed at the same T by a
clamped cubic spline (zero velocity at both ends, C²), knots at times proportional to the joint-space
arc length (:func:`~torch_gvimp.judge.spline_through_waypoints`) — the smoothest natural timing of
that path, so the comparison favours OMPL if anything. Both are exact integrals of piecewise cubics.

Output: ``<out>/results.json`` (settings, every problem's record per method, with the plan judged:
GVI-MP/GPMP2 ``mean`` (N, 2n) and ``dt``, OMPL ``path`` (waypoints); GVI-MP's ``stages``, one
``[name, seconds, iterations, passed]`` per stage of ``plan_with_defaults`` that ran; when the plan
handed out was straightened, ``unstraightened``: the plan it straightened, judged alike, with its
env / env_self / first_failure / smoothness / path_length and mean, so that a refusal can be traced
to the straightening or to the plan) and
``<out>/table.md`` (per robot, family and method: success env / env+self / env+self reported, OMPL's at 1 s and 5 s,
median and p90 time, median path length and smoothness over the successful plans; then, where
GVI-MP and OMPL both ran, the smoothness on the problems both solved, :func:`paired_smoothness`), and
``<out>/records.jsonl`` (one record per line, written as the run goes, so an interrupted run keeps
what it measured). ``--tables-from RECORDS...`` writes one table from the records of runs made in
pieces (e.g. OMPL and the GP planners run apart on the same ``problems.json``). Wall times depend
on what else runs on the machine.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))      # this checkout's torch_gvimp, not an installed one
import benchmark_scenes as bs  # noqa: E402

from torch_gvimp.judge import (Obstacle, box, cylinder, gp_interpolate, hermite_smoothness, linear_interpolate,  # noqa: E402
                               path_length, spline_through_waypoints)
from success_rate import ENDS_TOL  # noqa: E402  (one end tolerance for both benchmarks)

METHODS = ("gvi", "gpmp2", "ompl")


# ---------------------------------------------------------------------------------------------
# scene → planner (the one place the planner's view of a scene is made)
# ---------------------------------------------------------------------------------------------

def _signed_distance(points: torch.Tensor, o: Obstacle) -> torch.Tensor:
    """Exact signed distance of points (P, 3) to one box / cylinder / sphere."""
    R = torch.as_tensor(o.rotation, dtype=points.dtype)
    p = (points - torch.as_tensor(o.position, dtype=points.dtype)) @ R          # into the obstacle frame
    if o.kind == "sphere":
        return p.norm(dim=-1) - o.dims[0]
    if o.kind == "box":
        q = p.abs() - torch.as_tensor(o.dims, dtype=points.dtype) / 2
    else:
        q = torch.stack([p[:, :2].norm(dim=-1) - o.dims[0], p[:, 2].abs() - o.dims[1] / 2], -1)
    return q.clamp_min(0).norm(dim=-1) + q.amax(-1).clamp_max(0)


def primitives_available() -> bool:
    """Whether this torch_gvimp has exact primitive distances (``torch_gvimp.sdf.primitives``)."""
    try:
        from torch_gvimp.sdf import primitives  # noqa: F401
        return True
    except ImportError:
        return False


def scene_to_planner(obstacles, cell: float = 0.01, pad: float = 0.2, dtype=torch.float32, model: str = "grid"):
    """The planner's view of a scene (the one place it is made).

    ``model="primitives"``: a :class:`torch_gvimp.sdf.primitives.PrimitiveSDF` of the obstacles
    (exact distances evaluated at the sphere centres, no grid; needs a torch_gvimp that has it).
    ``model="grid"``: an :class:`~torch_gvimp.SDFGrid` of the exact signed distance to the
    union of the obstacles (boxes, cylinders, spheres, any pose), sampled at the nodes of a grid
    of ``cell`` m over the obstacles' bounding box padded by ``pad``.

    Outside the grid the planner reads the nearest boundary node, which never overestimates
    clearance: every obstacle lies inside the grid's box, and projecting a point onto a convex set
    holding the obstacles brings it no farther from any of them. (To be switched to the exact
    primitives of ``sdf/primitives.py`` when that lands; this is the only function to change.)"""
    import torch_gvimp as tg
    obs = [o if isinstance(o, Obstacle) else Obstacle.from_dict(o) for o in obstacles]
    if model == "primitives":
        from torch_gvimp.sdf import primitives as P
        make = {"box": lambda o: P.Box(size=o.dims, position=o.position, rotation=o.rotation.tolist()),
                "cylinder": lambda o: P.Cylinder(radius=o.dims[0], length=o.dims[1], position=o.position,
                                                 rotation=o.rotation.tolist()),
                "sphere": lambda o: P.Sphere(radius=o.dims[0], position=o.position)}
        return P.PrimitiveSDF([make[o.kind](o) for o in obs])
    if model != "grid":
        raise ValueError(f"scene model must be 'grid' or 'primitives', got {model!r}")
    lo = np.min([np.asarray(o.position) - o.bounding_radius for o in obs], 0) - pad
    hi = np.max([np.asarray(o.position) + o.bounding_radius for o in obs], 0) + pad
    shape = tuple(int(math.ceil((h - l) / cell)) + 1 for l, h in zip(lo, hi))
    axes = [torch.arange(s, dtype=torch.float64) * cell + float(l) for s, l in zip(shape, lo)]
    pts = torch.stack(torch.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    values = torch.cat([torch.stack([_signed_distance(chunk, o) for o in obs]).amin(0)
                        for chunk in pts.split(1 << 19)]).reshape(shape)      # in chunks: bounded memory
    return tg.SDFGrid(values.to(dtype), lo, cell)


# ---------------------------------------------------------------------------------------------
# judging and metrics
# ---------------------------------------------------------------------------------------------

def judge_states(judge, qs) -> dict:
    v = judge.check_path(qs, distances=False)
    return {"env": bool(v.env_clear and v.limits_ok), "env_self": bool(v.ok), "env_clear": v.env_clear,
            "self_clear": v.self_clear, "limit_violation": v.limit_violation, "first_failure": v.first_failure,
            "judged_states": v.states}


def judge_ends(out: dict, path: np.ndarray, start, goal) -> dict:
    """``out`` with ``end_error`` (the largest |q − start| at the first and |q − goal| at the last
    of the (T, n) ``path``) and env / env_self false where it exceeds ``ENDS_TOL`` (0.01 rad, defined
    in ``success_rate.py``)."""
    err = max(float(np.abs(path[0] - np.asarray(start)).max()), float(np.abs(path[-1] - np.asarray(goal)).max()))
    ok = err <= ENDS_TOL
    out.update(end_error=err, ends_ok=ok, env=bool(out["env"] and ok), env_self=bool(out["env_self"] and ok))
    return out


def judge_gp_plan(judge, mean: np.ndarray, dt: float, points: int = 10, start=None, goal=None) -> dict:
    """Verdict (with :func:`judge_ends` when start and goal are given), path length and
    smoothness of a GP plan, mean (N, 2n)."""
    n = mean.shape[1] // 2
    dense = gp_interpolate(mean, dt, points)[:, :n]
    out = judge_states(judge, dense)
    if start is not None:
        judge_ends(out, dense, start, goal)
    times = dt * np.arange(len(mean))
    out.update(path_length=path_length(dense), smoothness=hermite_smoothness(mean[:, :n], mean[:, n:], times))
    return out


# ---------------------------------------------------------------------------------------------
# planners
# ---------------------------------------------------------------------------------------------

class PlannerSide:
    """torch_gvimp's robot for an entry, loaded once, and its library defaults."""

    def __init__(self, entry: bs.RobotEntry, dtype=torch.float32):
        from torch_gvimp import defaults as tgd
        self.entry, self.dtype, self.error = entry, dtype, None
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                self.robot = entry.planner_robot(entry)
            names = list(getattr(self.robot, "joint_names", entry.joints))
            if names != list(entry.joints):
                raise ValueError(f"planner robot joints {names} differ from the benchmark's {list(entry.joints)}")
        except Exception as exc:                       # reported in the table, not hidden
            self.robot, self.error = None, f"{type(exc).__name__}: {exc}"
        self.total_time = tgd.problem_defaults(self.robot if self.robot is not None else "wam")["total_time"]

    def warm_up(self, cell: float, model: str, overrides: dict | None = None) -> float:
        """Every stage of the library defaults run once (``torch_gvimp.defaults.warm_up``) on a made-up
        scene, a box and a cylinder 1.5 m from the base, from the ready configuration to a nearby one,
        so that the first timed problem does not pay the loading of the compiled kernels; not
        counted, like loading the robot. Returns its seconds (0 on a torch_gvimp without it)."""
        from torch_gvimp import defaults as tgd
        if self.robot is None or not hasattr(tgd, "warm_up"):
            return 0.0
        obstacles = [box((0.2, 0.2, 0.2), (1.5, 0.0, 0.3)), cylinder(0.1, 0.4, (0.0, 1.5, 0.3))]
        sdf = scene_to_planner(obstacles, cell=cell, dtype=self.dtype, model=model)
        ready = torch.as_tensor(self.entry.ready, dtype=torch.float64)
        lo, hi = (torch.as_tensor(v, dtype=torch.float64) for v in self.robot.joint_limits)
        goal = torch.minimum(ready + 0.3, hi - 1e-3).maximum(lo + 1e-3)
        return tgd.warm_up(self.problem(sdf, ready, goal, overrides))

    def problem(self, sdf, start, goal, overrides: dict | None = None):
        import torch_gvimp as tg
        from torch_gvimp import defaults as tgd
        kw = dict(tgd.problem_defaults(self.robot), **(overrides or {}))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return tg.Problem(self.robot, sdf, torch.as_tensor(start, dtype=self.dtype),
                              torch.as_tensor(goal, dtype=self.dtype), dtype=self.dtype, **kw)


def _handed_out(res) -> tuple[int, bool]:
    """(row handed out, passed the own check) of plan_with_defaults' result (a ``report`` on
    newer versions, ``settings`` on older ones)."""
    rep = getattr(res, "report", None)
    if rep is not None:
        return int(rep.best_index), bool(rep.passed)
    return int(res.settings["best_index"]), bool(res.settings["passed"])   # results of format 1


def _initial_means(problem, K: int, gen):
    """The K initial means plan_with_defaults starts from (for GPMP2, the same generator seed)."""
    from torch_gvimp import defaults as tgd
    if hasattr(tgd, "initial_seeds"):
        return tgd.initial_seeds(problem, K, gen)
    import torch_gvimp.seeds as tgs
    return tgs.for_strategy(problem, K, gen, tgd.strategy_defaults(problem.robot))


def run_gp_method(method: str, side: PlannerSide, judge, prob: dict, seed: int, cell: float,
                  model: str = "grid", strategy: dict | None = None, problem_kw: dict | None = None,
                  planner_kw: dict | None = None) -> dict:
    """GVI-MP (library defaults, or with ``strategy`` / ``problem_kw`` / ``planner_kw`` overriding
    them, for ablations) or GPMP2 (same initial means) on one problem, judged."""
    import torch_gvimp as tg
    from torch_gvimp import defaults as tgd
    t0 = time.perf_counter()
    sdf = scene_to_planner(prob["obstacles"], cell=cell, dtype=side.dtype, model=model)
    t_scene = time.perf_counter() - t0
    problem = side.problem(sdf, prob["start"], prob["goal"], problem_kw)
    gen = torch.Generator().manual_seed(seed)
    if method == "gvi":
        planner = tg.GVIPlanner(**dict(tgd.planner_defaults(side.robot), **planner_kw)) if planner_kw else None
        res = tgd.plan_with_defaults(problem, generator=gen, strategy=strategy or None, planner=planner)
        best, own = _handed_out(res)
    else:
        K = tgd.default_seeds(side.robot)
        kw = tgd.gpmp2_defaults(side.robot)
        res = tg.GPMP2(**kw).solve(problem, init_mean=_initial_means(problem, K, gen))
        best = int(torch.argmin(res.costs["total"]))
        check = tgd.own_check(problem, res.mean[best:best + 1])
        own = bool((check.passed if hasattr(check, "passed") else check[2])[0])
    wall = time.perf_counter() - t0
    mean = res.mean[best].detach().to(torch.float64).numpy()
    out = judge_gp_plan(judge, mean, float(problem.dt), start=prob["start"], goal=prob["goal"])
    out.update(time_s=wall, scene_s=t_scene, own_check=own, scene_model=model,
               sdf_cells=int(np.prod(sdf.shape)) if model == "grid" else 0, dt=float(problem.dt),
               mean=mean.tolist())
    rep = getattr(res, "report", None)
    if method == "gvi" and rep is not None:     # which stages ran, their seconds and how many passed
        out["stages"] = [[s.stage, round(float(s.seconds), 4), int(s.iterations), int(s.passed)] for s in rep.stages]
    src = (getattr(res, "settings", None) or {}).get("straightened_from")
    if method == "gvi" and src is not None:     # the plan before its straightening, judged alike (not timed)
        before = res.mean[int(src)].detach().to(torch.float64).numpy()
        v = judge_gp_plan(judge, before, float(problem.dt), start=prob["start"], goal=prob["goal"])
        out["unstraightened"] = {k: v[k] for k in ("env", "env_self", "first_failure", "smoothness", "path_length")}
        out["unstraightened"]["mean"] = before.tolist()
    return out


def run_ompl(judge, prob: dict, timeout: float, step: float, duration: float) -> dict:
    """OMPL RRTConnect + path simplifier with the judge as validity checker, one problem."""
    import ompl.base as ob
    import ompl.geometric as og
    n = judge.dof
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    lo = np.where(np.isfinite(judge.lower), judge.lower, -math.pi)
    hi = np.where(np.isfinite(judge.upper), judge.upper, math.pi)
    for i in range(n):
        bounds.setLow(i, float(lo[i]))
        bounds.setHigh(i, float(hi[i]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    si = setup.getSpaceInformation()

    class Checker(ob.StateValidityChecker):
        def isValid(self, state):
            return bool(judge.is_valid(np.fromiter((state[i] for i in range(n)), float, n)))

    checker = Checker(si)
    setup.setStateValidityChecker(checker)
    si.setStateValidityCheckingResolution(step / space.getMaximumExtent())
    start, goal = space.allocState(), space.allocState()
    for i in range(n):
        start[i], goal[i] = float(prob["start"][i]), float(prob["goal"][i])
    setup.setStartAndGoalStates(start, goal)
    setup.setPlanner(og.RRTConnect(si))
    t0 = time.perf_counter()
    status = setup.solve(float(timeout))
    t_plan = time.perf_counter() - t0
    solved = bool(setup.haveExactSolutionPath())
    t_ompl = float(setup.getLastPlanComputationTime())       # OMPL's own clock, the one its timeout uses
    # success within a budget is known only for budgets up to the one the run had
    within = lambda b: (solved and t_ompl <= b) if b <= timeout + 1e-9 else None  # noqa: E731
    out = {"solved": solved, "plan_s": t_plan, "ompl_plan_s": t_ompl, "success_1s": within(1.0),
           "success_5s": within(5.0), "status": str(status)}
    if not solved:
        out.update(time_s=t_plan, env=False, env_self=False)
        return out
    t1 = time.perf_counter()
    setup.simplifySolution(max(1e-3, float(timeout) - t_plan))
    out["simplify_s"] = time.perf_counter() - t1
    out["time_s"] = t_plan + out["simplify_s"]
    path = setup.getSolutionPath()
    w = np.array([[path.getState(k)[i] for i in range(n)] for k in range(path.getStateCount())])
    dense = linear_interpolate(w, step)
    out.update(judge_states(judge, dense))
    judge_ends(out, w, prob["start"], prob["goal"])
    t, qk, vk = spline_through_waypoints(w, duration)
    out.update(waypoints=len(w), path_length=path_length(w), smoothness=hermite_smoothness(qk, vk, t),
               path=w.tolist())
    return out


# ---------------------------------------------------------------------------------------------
# the table
# ---------------------------------------------------------------------------------------------

def _pct(values, p):
    """The p-th percentile (linear interpolation between order statistics), NaN when empty."""
    return float(np.percentile(values, p)) if len(values) else float("nan")


def summarise(records: list) -> dict:
    ok = [r for r in records if r.get("env_self")]
    med = lambda xs: statistics.median(xs) if xs else float("nan")  # noqa: E731
    out = {"problems": len(records), "success_env": sum(bool(r.get("env")) for r in records) / max(len(records), 1),
           "success_env_self": len(ok) / max(len(records), 1),
           # what a user can run: clear on the meshes and reported as a success by the planner
           # (its own check passed; OMPL's records have no own check, their success is its own)
           "success_reported": (None if any(r.get("method") == "gpmp2" for r in records) else
                                sum(bool(r.get("own_check", True)) for r in ok) / max(len(records), 1)),
           "time_median_s": med([r["time_s"] for r in records]), "time_p90_s": _pct([r["time_s"] for r in records], 90),
           "path_length_median": med([r["path_length"] for r in ok]),
           "smoothness_median": med([r["smoothness"] for r in ok])}
    for key in ("success_1s", "success_5s"):
        known = [r[key] for r in records if r.get(key) is not None]
        if records and key in records[0]:
            out[key] = sum(known) / len(known) if known else None
    return out


def summary_of(records: list, robots, families, methods) -> dict:
    """{robot: {family: {method: :func:`summarise` of its records}}} in the given orders."""
    out = {}
    for robot in robots:
        out[robot] = {}
        for fam in families:
            per = {}
            for m in methods:
                rs = [r for r in records if r["robot"] == robot and r["family"] == fam and r["method"] == m]
                if rs:
                    per[m] = summarise(rs)
            if per:
                out[robot][fam] = per
    return out


#: relative difference in ∫‖q̈‖² below which two plans of one problem count as equally smooth
PAIR_TIE = 1e-3


def paired_smoothness(records: list, robots, families, method: str = "gvi", peer: str = "ompl") -> dict:
    """{robot: {family: row}} over the problems that both ``method`` and ``peer`` solved (env+self):
    row = {"both": n, "median": ``method``'s median ∫‖q̈‖², "peer_median": the peer's, "ratio_median":
    the median per-problem ratio, "smoother" / "tie" / "rougher": on how many ``method``'s ratio
    is below 1 − ``PAIR_TIE``, within it, above 1 + ``PAIR_TIE``, "peer_straight": on how many
    the peer's path is the straight line (2 waypoints)}. The per-family medians of the main table
    are over each planner's own successes, which differ; this compares the same problems. The
    tie band keeps a float32 mean on the straight line from counting as smoother or rougher than
    the peer's float64 line."""
    by = {(r["robot"], r["family"], r["index"], r["method"]): r for r in records}
    out = {}
    for robot in robots:
        for fam in families:
            pairs = [(r, by[(robot, fam, i, peer)]) for (rb, f, i, m), r in by.items()
                     if rb == robot and f == fam and m == method and (robot, fam, i, peer) in by]
            pairs = [(a, b) for a, b in pairs if a.get("env_self") and b.get("env_self")]
            if not pairs:
                continue
            mine, theirs = [a["smoothness"] for a, _ in pairs], [b["smoothness"] for _, b in pairs]
            out.setdefault(robot, {})[fam] = {
                "both": len(pairs), "median": statistics.median(mine), "peer_median": statistics.median(theirs),
                "ratio_median": statistics.median(x / y for x, y in zip(mine, theirs)),
                "smoother": sum(x < (1 - PAIR_TIE) * y for x, y in zip(mine, theirs)),
                "tie": sum(abs(x - y) <= PAIR_TIE * y for x, y in zip(mine, theirs)),
                "rougher": sum(x > (1 + PAIR_TIE) * y for x, y in zip(mine, theirs)),
                "peer_straight": sum(b.get("waypoints") == 2 for _, b in pairs)}
    return out


def paired_markdown(paired: dict, method: str = "gvi", peer: str = "ompl") -> str:
    """The table of :func:`paired_smoothness` (empty when no problem was solved by both)."""
    if not paired:
        return ""
    lines = [f"### Smoothness ∫‖q̈‖² on the problems both {method} and {peer} solved", "",
             f"| robot | family | both solved | {method} median | {peer} median | median ratio per problem | "
             f"{method} smoother / tie / rougher (±{PAIR_TIE:.1%}) | {peer}'s path the straight line |",
             "|---|---|---|---|---|---|---|---|"]
    for robot, fams in paired.items():
        for fam, r in fams.items():
            lines.append(f"| {robot} | {fam} | {r['both']} | {r['median']:.3g} | {r['peer_median']:.3g} | "
                         f"{r['ratio_median']:.3f} | {r['smoother']} / {r['tie']} / {r['rougher']} | {r['peer_straight']} |")
    return "\n".join(lines) + "\n"


def failure_line(records: list, method: str = "gvi") -> str:
    """How the method's failures went: how many, how long they took, and how many plans the
    planner handed out as passing its own check that the mesh judge refused."""
    rs = [r for r in records if r["method"] == method]
    failed = [r["time_s"] for r in rs if not r.get("env_self")]
    wrong = sum(bool(r.get("own_check")) and not r.get("env_self") for r in rs)
    unclaimed = sum(r.get("own_check") is False and bool(r.get("env_self")) for r in rs)
    claims = (f"; failed its own check but clear on the meshes (counted in env+self, not in reported): {unclaimed}"
              if method == "gvi" else "")
    ends = sum(r.get("ends_ok") is False for r in rs)
    errs = [r["end_error"] for r in rs if "end_error" in r]
    times = (f"; failure times (s): median {statistics.median(failed):.2f}, max {max(failed):.2f}" if failed else "")
    drift = (f"; ends off the start or goal by > {ENDS_TOL} rad: {ends} (end error median {statistics.median(errs):.1e}, "
             f"max {max(errs):.1e} rad)" if errs else "")
    straight = [r for r in rs if "unstraightened" in r]
    traced = ""
    if straight:                # a refusal of a straightened plan: was the plan before it accepted?
        lost = sum(not r.get("env_self") and bool(r["unstraightened"]["env_self"]) for r in straight)
        also = sum(not r.get("env_self") and not r["unstraightened"]["env_self"] for r in straight)
        traced = (f"; straightened: {len(straight)}, of which refused where the plan before the straightening "
                  f"was accepted: {lost}, refused as the plan before it was: {also}")
    return (f"{method}: {len(rs)} problems, {len(failed)} failed{times}; passed its own check but refused by "
            f"the mesh judge: {wrong}{claims}{drift}{traced}")


def tables_from(paths, out: Path | None = None, log=print) -> str:
    """The table of ``records.jsonl`` files of several runs on the same problems (pieces of one
    benchmark, e.g. OMPL and GVI-MP run apart), in the orders of ROBOTS, FAMILIES and METHODS."""
    records = [json.loads(line) for p in paths for line in Path(p).read_text().splitlines() if line.strip()]
    robots = [r for r in bs.ROBOTS if any(x["robot"] == r for x in records)]
    fams = [f for f in bs.FAMILIES if any(x["family"] == f for x in records)]
    methods = [m for m in METHODS if any(x["method"] == m for x in records)]
    text = markdown(summary_of(records, robots, fams, methods), {})
    text += "\n" + "\n".join("- " + failure_line(records, m) for m in methods if m != "ompl") + "\n"
    paired = paired_markdown(paired_smoothness(records, robots, fams))
    text += ("\n" + paired) if paired else ""
    if out is not None:
        Path(out).write_text(text)
    log(text)
    return text


def markdown(summary: dict, notes: dict) -> str:
    lines = []
    for robot, fams in summary.items():
        lines += [f"### {robot}", ""]
        if notes.get(robot):
            lines += [f"Planner robot unavailable: {notes[robot]}", ""]
        lines += ["| family | method | problems | success env | success env+self | env+self, reported | OMPL 1 s / 5 s | "
                  "time median s | time p90 s | path length (rad) | smoothness ∫‖q̈‖² |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for fam, methods in fams.items():
            for m, s in methods.items():
                o = " / ".join("–" if s[k] is None else f"{s[k]:.0%}" for k in ("success_1s", "success_5s")) \
                    if "success_1s" in s else ""
                rep = "–" if s.get("success_reported") is None else f"{s['success_reported']:.0%}"
                lines.append(f"| {fam} | {m} | {s['problems']} | {s['success_env']:.0%} | {s['success_env_self']:.0%} | "
                             f"{rep} | {o} | {s['time_median_s']:.2f} | {s['time_p90_s']:.2f} | "
                             f"{s['path_length_median']:.2f} | {s['smoothness_median']:.3g} |")
        lines.append("")
    return "\n".join(lines)


def problems_of(args, log=print) -> list:
    """The problems of a run: those of ``--load`` (of ``--robots`` and ``--families``), else
    ``--problems`` per robot and family generated from ``--seed``."""
    if args.load:
        data = json.loads(Path(args.load).read_text())
        if args.seed is None:            # the planners' seeds follow the problems' (as in the run that drew them)
            args.seed = int(data.get("seed", 0))
        return [p for p in data["problems"] if p["robot"] in args.robots and p["family"] in args.families]
    if args.seed is None:
        args.seed = 0
    problems = []
    for robot in args.robots:
        for fam in args.families:
            t0 = time.perf_counter()
            ps = bs.generate(robot, fam, args.problems, args.seed, log=log)
            log(f"generated {len(ps)} {robot}/{fam} problems in {time.perf_counter() - t0:.1f} s")
            problems += ps
    return problems


def export_moveit(problems: list, out: Path, log=print) -> list:
    """Each problem as MotionBenchMaker ships one: ``<robot>_<family>_<index>_scene.yaml``
    (moveit_msgs/PlanningScene) and ``..._request.yaml`` (moveit_msgs/MotionPlanRequest), for
    ``torch-gvimp plan --scene S --request R`` or MoveIt itself. Returns the (scene, request) paths."""
    import yaml
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for p in problems:
        stem = out / f"{p['robot']}_{p['family']}_{p['index']}"
        scene, request = Path(f"{stem}_scene.yaml"), Path(f"{stem}_request.yaml")
        scene.write_text(yaml.safe_dump(bs.moveit_scene(p), sort_keys=False))
        request.write_text(yaml.safe_dump(bs.moveit_request(p), sort_keys=False))
        paths.append((scene, request))
    log(f"wrote {len(paths)} problems as MoveIt planning scenes and motion plan requests to {out}")
    return paths


def run(args, log=print) -> dict:
    if getattr(args, "scene_model", None) is None:
        args.scene_model = "primitives" if primitives_available() else "grid"
    problems = problems_of(args, log)
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    if not args.load:
        (out_dir / "problems.json").write_text(json.dumps({"format_version": bs.FORMAT_VERSION, "seed": args.seed,
                                                           "problems": problems}))
    if "ompl" in args.methods:
        import ompl.util as ou
        ou.setLogLevel(ou.LOG_WARN)
        ou.RNG.setSeed(args.seed + 1)                 # once per process (OMPL's rule)
    records, notes, summary = [], {}, {}
    for robot in args.robots:
        entry = bs.ROBOTS[robot]
        judge = bs.make_judge(entry)
        side = PlannerSide(entry) if {"gvi", "gpmp2"} & set(args.methods) else None
        if side is not None and side.error:
            notes[robot] = side.error
            log(f"{robot}: planner robot unavailable ({side.error}); GVI-MP and GPMP2 skipped")
        duration = side.total_time if side is not None else 4.0
        if side is not None and side.robot is not None:
            log(f"{robot}: warm-up (every stage once on a made-up scene, not counted) "
                f"{side.warm_up(args.cell, args.scene_model, parse_strategy(getattr(args, 'problem', None))):.2f} s")
        for prob in [p for p in problems if p["robot"] == robot]:
            judge.set_scene(prob["obstacles"])
            for m in args.methods:
                if m in ("gvi", "gpmp2"):
                    if side.robot is None:
                        continue
                    r = run_gp_method(m, side, judge, prob, args.seed + prob["index"], args.cell, args.scene_model,
                                      parse_strategy(getattr(args, "strategy", None)),
                                      parse_strategy(getattr(args, "problem", None)),
                                      parse_strategy(getattr(args, "planner", None)))
                else:
                    r = run_ompl(judge, prob, args.ompl_timeout, args.ompl_step, duration)
                r.update(robot=robot, family=prob["family"], index=prob["index"], method=m)
                records.append(r)
                log(f"{robot}/{prob['family']}#{prob['index']} {m}: env={r.get('env')} env+self={r.get('env_self')} "
                    f"time={r['time_s']:.2f}s")
            # every record so far, so an interrupted run keeps what it measured
            (out_dir / "records.jsonl").open("a").write("".join(json.dumps(r, default=float) + "\n"
                                                              for r in records[-len(args.methods):]))
    summary = summary_of(records, args.robots, args.families, args.methods)
    seen = (f"an SDF grid of {args.cell * 100:g} cm cells holding the exact distances at its nodes"
            if args.scene_model == "grid" else "exact primitive distances (PrimitiveSDF, no grid)")
    table = (f"GVI-MP and GPMP2 see the scene as {seen} (scene_to_planner; the time includes building it). OMPL's validity "
             "checker is the mesh judge. Smoothness: GP mean / OMPL's path timed by a clamped spline, at "
             f"the same duration. Seed {args.seed}.\n\n" + markdown(summary, notes))
    paired = paired_markdown(paired_smoothness(records, args.robots, args.families))
    table += ("\n" + paired) if paired else ""
    settings = {k: v for k, v in vars(args).items()}
    (out_dir / "results.json").write_text(json.dumps({"settings": settings, "summary": summary, "notes": notes,
                                                      "records": records}, default=float))
    (out_dir / "table.md").write_text(table)
    log(table)
    return {"summary": summary, "records": records, "problems": problems, "notes": notes}


def parse_strategy(items) -> dict:
    """``["global_seeds=false", "time_budget=0"]`` → {"global_seeds": False, "time_budget": 0.0}:
    overrides of :class:`torch_gvimp.defaults.Strategy` (or Problem, GVIPlanner) fields for GVI-MP
    (for ablations)."""
    out = {}
    for item in items or ():
        key, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"--strategy takes FIELD=VALUE, got {item!r}")
        low = value.strip().lower()
        out[key.strip()] = (True if low == "true" else False if low == "false"
                            else int(value) if value.strip().lstrip("-").isdigit() else float(value))
    return out


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--robots", nargs="+", default=list(bs.ROBOTS), choices=list(bs.ROBOTS))
    p.add_argument("--families", nargs="+", default=list(bs.FAMILIES), choices=list(bs.FAMILIES))
    p.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    p.add_argument("--problems", type=int, default=50, help="problems per robot and family")
    p.add_argument("--seed", type=int, default=None,
                   help="seed of the problems drawn, and of the planners' random seeds (problem i: seed + i); "
                        "with --load, default the file's seed (else 0)")
    p.add_argument("--load", default=None, help="problems.json of an earlier run (instead of generating)")
    p.add_argument("--out", default="arm_benchmark_out")
    p.add_argument("--cell", type=float, default=0.01, help="SDF grid cell of the planner's scene (m)")
    p.add_argument("--scene-model", choices=("grid", "primitives"), default=None,
                   help="the planner's scene: exact primitives where this torch_gvimp has them (default), else a grid")
    p.add_argument("--ompl-timeout", type=float, default=5.0)
    p.add_argument("--ompl-step", type=float, default=0.02, help="OMPL motion-check resolution (rad)")
    p.add_argument("--fast", action="store_true",
                   help="at most 2 problems per family, OMPL 1 s, SDF cells of 2 cm (for the test suite)")
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--strategy", nargs="*", default=None, metavar="FIELD=VALUE",
                   help="Strategy fields of GVI-MP's plan_with_defaults overridden (ablations), e.g. global_seeds=false")
    p.add_argument("--tables-from", nargs="+", default=None, metavar="RECORDS",
                   help="only write the table of these records.jsonl files (runs in pieces) to <out>/table.md")
    p.add_argument("--problem", nargs="*", default=None, metavar="FIELD=VALUE",
                   help="Problem keyword arguments of GVI-MP overridden (ablations), e.g. qc=0.2")
    p.add_argument("--planner", nargs="*", default=None, metavar="FIELD=VALUE",
                   help="GVIPlanner keyword arguments of GVI-MP overridden (ablations), e.g. temperature=1")
    p.add_argument("--export-moveit", default=None, metavar="DIR",
                   help="only write the problems (--load, or generated) as MoveIt planning scenes and motion plan "
                        "requests to DIR, as MotionBenchMaker ships them; plan none")
    return p


def main(argv=None):
    args = parser().parse_args(argv)
    if args.fast:
        args.problems = min(args.problems, 2)
        args.ompl_timeout = min(args.ompl_timeout, 1.0)
        args.cell = max(args.cell, 0.02)
    if args.tables_from:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        tables_from(args.tables_from, Path(args.out) / "table.md")
        return
    if args.export_moveit:
        export_moveit(problems_of(args), Path(args.export_moveit))
        return
    if args.threads:
        torch.set_num_threads(args.threads)
    run(args)


if __name__ == "__main__":
    main()
    sys.stdout.flush()
    os._exit(0)        # skip nanobind's leak report of OMPL's Python bindings at exit
