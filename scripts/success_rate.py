"""Planning success rate on hard random problems (issue 8): GVI-MP against GPMP2.

    python scripts/success_rate.py --robot wam --scene wam_desk --problems 100 --seed 0
    python scripts/success_rate.py --robot planar_2link --scene one_obstacle --problems 100 --seed 0
    python scripts/success_rate.py --robot point2d --scene multi_obstacle_entropy2 --problems 100 --seed 0

Problems. Start/goal pairs are drawn uniformly inside 90 % of the joint limits (a point robot:
inside 90 % of the map's extent shrunk by its radius); a pair is kept only when both ends have
every collision sphere at least ``--margin`` (5 cm) clear of every obstacle and the straight line
between them collides somewhere among ``--line-points`` (40) evenly spaced configurations. All
of these checks use exact box distances (:func:`torch_gvimp.sdf.box_signed_distance`), never the
planner's grid.

Planners. Each problem is planned with the library defaults for the robot
(:mod:`torch_gvimp.defaults`): GVI-MP through :func:`~torch_gvimp.defaults.plan_with_defaults`
with 1 seed and with K seeds (K = ``default_seeds``, or ``--seeds``), and GPMP2 (its defaults, on
the same factor graph) with 1 and with K seeds from the same initial means
(:func:`torch_gvimp.seeds.line_and_bridges` with the same generator seed). The K-seed plan that is
judged is the one the planner itself would hand out: for GVI-MP the lowest total objective V
(``PlanResult.best()``; see ``plan_with_defaults`` for the exact rule), for GPMP2 the lowest MAP
cost.

Success is judged independently of the planner's own ``collision_free`` flag: the selected mean
is GP-interpolated (:class:`torch_gvimp.factors.Taps`, Barfoot et al.'s posterior-mean
interpolation) at ``--check-points`` (10) states inside every segment, and at every one of those
states and every support state (start and goal included) every collision sphere must be clear of
every box (exact distance ≥ radius) and every joint inside its limits (to ``--limit-tol`` rad).
A failure is reported with its worst penetration depth and worst limit violation.

Output: a table of success rate, median and 90th-percentile wall time per plan (the whole call,
all K seeds and every stage) and median clearance of the judged plans, and a JSON file with the
settings, every problem and every plan's verdict. Wall times come from whatever else the machine
is doing; run with ``--threads 1`` on an idle core for comparable numbers.
"""
from __future__ import annotations

import argparse
import json
import math
import platform
import statistics
import sys
import time
import warnings

import numpy as np
import torch

import torch_gvimp as tg
from torch_gvimp import defaults as tgd
from torch_gvimp.factors import Taps
from torch_gvimp.sdf import box_signed_distance

METHODS = ("gvi-1", "gvi-K", "gpmp2-1", "gpmp2-K")


# ---------------------------------------------------------------------------------------------
# exact geometry
# ---------------------------------------------------------------------------------------------

def exact_clearance(robot, boxes, q: torch.Tensor) -> torch.Tensor:
    """Smallest sphere clearance (exact box distance − radius) of configurations q (..., n) → (...,).

    boxes: (centers (K, d), sizes (K, d)). Computed in float64."""
    q = q.detach().to(torch.float64)
    centers = robot.sphere_centers(q)                                   # (..., S, d)
    d = box_signed_distance(centers, boxes[0].to(q), boxes[1].to(q)) - robot.sphere_radii(q)
    return d.amin(-1)


def sample_box(robot, scene, fraction: float = 0.9):
    """(lower, upper) float64 (n,) box the configurations are drawn from: ``fraction`` of the joint
    limits, centred; for a robot without limits (point robot) the scene's grid bounds shrunk by
    the largest sphere radius, then the same fraction."""
    limits = getattr(robot, "joint_limits", None)
    if limits is not None:
        lo, hi = (torch.as_tensor(t, dtype=torch.float64) for t in limits)
    else:
        b_lo, b_hi = (torch.as_tensor(t, dtype=torch.float64) for t in scene.sdf.bounds)
        r = float(robot.radii.max())
        lo, hi = b_lo + r, b_hi - r
    mid, half = 0.5 * (lo + hi), 0.5 * fraction * (hi - lo)
    return mid - half, mid + half


def sample_problems(robot, scene, count: int, seed: int, *, margin: float = 0.05, line_points: int = 40,
                    fraction: float = 0.9, batch: int = 256, max_draws: int = 2_000_000):
    """``count`` hard start/goal pairs: list of (start (n,), goal (n,)) float64 tensors.

    Rules (each checked with exact box distances): start and goal uniform in :func:`sample_box`;
    every sphere of both at least ``margin`` clear of every box; the straight line between them
    in configuration space collides (clearance < 0) at one of ``line_points`` evenly spaced
    configurations (ends included). Deterministic in ``seed``."""
    gen = torch.Generator().manual_seed(int(seed))
    lo, hi = sample_box(robot, scene, fraction)
    n = lo.numel()
    s = torch.linspace(0, 1, line_points, dtype=torch.float64)
    out, drawn = [], 0
    while len(out) < count:
        if drawn > max_draws:
            raise RuntimeError(f"found only {len(out)} of {count} problems in {drawn} draws: loosen the rules")
        u = torch.rand(batch, 2, n, generator=gen, dtype=torch.float64)
        drawn += batch
        q = lo + u * (hi - lo)                                           # (batch, 2, n)
        ends_ok = (exact_clearance(robot, scene.boxes, q) >= margin).all(-1)
        q = q[ends_ok]
        if not len(q):
            continue
        line = q[:, None, 0] + s[None, :, None] * (q[:, None, 1] - q[:, None, 0])   # (m, L, n)
        hits = (exact_clearance(robot, scene.boxes, line) < 0).any(-1)
        for a, b in q[hits]:
            if len(out) < count:
                out.append((a.clone(), b.clone()))
    return out


def dense_states(mean: torch.Tensor, total_time: float, points: int = 10) -> torch.Tensor:
    """Support states plus ``points`` GP-interpolated states inside every segment:
    (B, N, D) → (B, (N − 1)(points + 1) + 1, D), float64, in time order."""
    mean = mean.detach().to(torch.float64)
    B, N, D = mean.shape
    taps = Taps(N, total_time / (N - 1), D // 2, points, dtype=torch.float64)
    z = taps.states(mean).reshape(B, -1, D)                             # (B, (N−1)(J), D), time order
    return torch.cat([z, mean[:, -1:]], 1)


#: rad: how far a plan's first and last configurations may be from the start and the goal, per
#: joint (MoveIt's default allowed start tolerance for executing a trajectory)
ENDS_TOL = 0.01


def check_plans(robot, boxes, mean: torch.Tensor, total_time: float, *, points: int = 10, limit_tol: float = 1e-3,
                start=None, goal=None, ends_tol: float | None = ENDS_TOL):
    """Independent verdict on mean trajectories (B, N, D).

    Returns a dict of (B,) float64/bool tensors: ``clearance`` (smallest exact sphere clearance
    over the dense states; negative = penetration depth), ``limit_violation`` (largest amount by
    which a joint leaves its limits, 0 inside), ``collision_free``, ``in_limits``, with ``start``
    and ``goal`` (n,) also ``end_error`` (largest |q − start| at the first and |q − goal| at the
    last support state) and, unless ``ends_tol`` is None, ``ends_ok`` (≤ ``ends_tol``), and
    ``success`` (all of them). Point robots are judged without ``ends_tol``: their coordinates are
    map units, not joint angles, and SPEC's boundary factors (k0 = 1e-4) let their ends move a few
    centimetres; the error is reported."""
    n = robot.dof
    x = dense_states(mean, total_time, points)
    q = x[..., :n]
    clear = exact_clearance(robot, boxes, q).amin(-1)
    limits = getattr(robot, "joint_limits", None)
    if limits is not None:
        lo, hi = (torch.as_tensor(t, dtype=torch.float64) for t in limits)
        viol = torch.maximum(lo - q, q - hi).clamp_min(0).flatten(1).amax(-1)
    else:
        viol = torch.zeros_like(clear)
    free, inside = clear >= 0, viol <= limit_tol
    out = {"clearance": clear, "limit_violation": viol, "collision_free": free, "in_limits": inside,
           "success": free & inside}
    if start is not None:
        m = mean.to(torch.float64)
        a = torch.as_tensor(start, dtype=torch.float64).reshape(-1)[:n]
        b = torch.as_tensor(goal, dtype=torch.float64).reshape(-1)[:n]
        err = torch.maximum((m[:, 0, :n] - a).abs().amax(-1), (m[:, -1, :n] - b).abs().amax(-1))
        out["end_error"] = err
        if ends_tol is not None:
            out.update(ends_ok=err <= ends_tol, success=free & inside & (err <= ends_tol))
    return out


def self_judge(robot):
    """The self-collision pairs the verdict checks whatever the planner was told: the robot's
    computed (or SRDF) pairs at ε = 0 (None for a robot without them)."""
    from torch_gvimp.factors import SelfCollisionFactor
    from torch_gvimp.robots.self_pairs import pairs_for, supports_self_collision
    if not supports_self_collision(robot) or robot.workspace_dim != 3:
        return None
    pairs = pairs_for(robot)
    return SelfCollisionFactor(robot, pairs, 0.0, 1.0) if len(pairs) else None


def self_clearance(judge, mean: torch.Tensor, total_time: float, points: int = 10) -> torch.Tensor:
    """(B,) smallest sphere-pair clearance of the judged pairs over the interior dense states
    (+inf without pairs); reported apart from the obstacle verdict, not part of ``success``."""
    if judge is None:
        return torch.full(mean.shape[:1], math.inf, dtype=torch.float64)
    x = dense_states(mean, total_time, points)[:, 1:-1]
    return judge.clearance(x[..., : judge.rows]).amin(-1)


def ends_self_clearance(judge, start: torch.Tensor, goal: torch.Tensor) -> float:
    """The smallest judged sphere-pair clearance of the start (n,) and the goal (n,) themselves
    (+inf without pairs). A uniformly drawn end may be in sphere self-contact already: a plan that
    leaves it is in that contact too, however it moves, so :func:`summarise` also counts the plans
    that come no nearer than their ends."""
    if judge is None:
        return math.inf
    q = torch.stack([torch.as_tensor(start, dtype=torch.float64), torch.as_tensor(goal, dtype=torch.float64)])
    return float(judge.clearance(q[None, :, : judge.rows]).min())


#: how far (m) a plan's interior may come nearer than its ends before it counts as deeper (the own
#: check's own slack at a tolerated end)
ENDS_SELF_TOL = 1e-4


# ---------------------------------------------------------------------------------------------
# planners
# ---------------------------------------------------------------------------------------------

def make_problem(robot, scene, start, goal, dtype, problem_kw=None):
    kw = tgd.problem_defaults(robot) if problem_kw is None else dict(problem_kw)
    kw.pop("dtype", None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return tg.Problem(robot, scene.sdf, start.to(dtype), goal.to(dtype), dtype=dtype, **kw)


def run_gvi(problem, K: int, gen_seed: int, strategy=None):
    """GVI-MP with K seeds: (selected mean (1, N, D), wall s, CPU s, the result's own collision_free
    flag for the selection, PlanResult). ``strategy``: callable (problem, K, generator) →
    PlanResult replacing :func:`~torch_gvimp.defaults.plan_with_defaults`."""
    gen = torch.Generator().manual_seed(gen_seed)
    t0, c0 = time.perf_counter(), time.process_time()
    if strategy is None:
        res = tgd.plan_with_defaults(problem, seeds=K, generator=gen)
    else:
        res = strategy(problem, K, gen)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    b = res.best_index
    return res.mean[b:b + 1], wall, cpu, bool(res.collision_free[b]), res


def run_gpmp2(problem, K: int, gen_seed: int, solver=None):
    """GPMP2 with K seeds (the initial means GVI-MP starts from); the lowest MAP cost is selected."""
    gen = torch.Generator().manual_seed(gen_seed)
    solver = solver or tg.GPMP2(**tgd.gpmp2_defaults(problem.robot))
    t0, c0 = time.perf_counter(), time.process_time()    # the seeds' construction is timed for both
    res = solver.solve(problem, init_mean=tg.seeds.for_strategy(problem, K, gen, tgd.strategy_defaults(problem.robot)))
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    b = int(torch.argmin(res.costs["total"]))
    return res.mean[b:b + 1], wall, cpu, bool(res.collision_free[b]), res


# ---------------------------------------------------------------------------------------------
# the benchmark
# ---------------------------------------------------------------------------------------------

def percentile(values, p):
    """The p-th percentile (linear interpolation between order statistics), NaN when empty."""
    return float(np.percentile(values, p)) if len(values) else float("nan")


def summarise(records):
    """Table row: success rate, wall-time median and 90th percentile, median clearance."""
    ok = [r["success"] for r in records]
    walls = [r["wall_s"] for r in records]
    cpus = [r["cpu_s"] for r in records]
    clears = [r["clearance"] for r in records]
    return {"problems": len(records), "solved": sum(ok), "success_rate": sum(ok) / max(len(ok), 1),
            "collision_free": sum(r["collision_free"] for r in records),
            "own_check_agrees": sum(r["own_collision_free"] == r["collision_free"] for r in records),
            "wall_median_s": statistics.median(walls) if walls else float("nan"),
            "wall_p90_s": percentile(walls, 90),
            "cpu_median_s": statistics.median(cpus) if cpus else float("nan"), "cpu_p90_s": percentile(cpus, 90),
            "plans_median": statistics.median(r["plans"] for r in records) if records else 0,
            "clearance_median": statistics.median(clears) if clears else float("nan"),
            "self_collision_free": sum(r.get("self_clearance", math.inf) >= 0 for r in records),
            "self_no_deeper_than_ends": sum(r.get("self_clearance", math.inf)
                                            >= min(0.0, r.get("ends_self_clearance", math.inf)) - ENDS_SELF_TOL
                                            for r in records),
            "ends_in_self_contact": sum(r.get("ends_self_clearance", math.inf) < 0 for r in records),
            "ends_off": sum(r.get("ends_ok") is False for r in records),
            "end_error_max": max([r.get("end_error", 0.0) for r in records] or [0.0]),
            "worst_penetration": max([max(0.0, -c) for c in clears] or [0.0])}


def format_table(summary, K):
    names = {"gvi-1": "GVI-MP, 1 seed", "gvi-K": f"GVI-MP, {K} seeds (best V)",
             "gpmp2-1": "GPMP2, 1 seed", "gpmp2-K": f"GPMP2, {K} seeds (best MAP cost)"}
    lines = [f"| {'planner':32s} | {'success':>14s} | {'median s':>8s} | {'p90 s':>7s} | {'CPU med s':>9s} "
             f"| {'CPU p90 s':>9s} | {'median clear m':>14s} | {'worst pen. m':>12s} |",
             "|" + "-" * 34 + "|" + "-" * 16 + "|" + "-" * 10 + "|" + "-" * 9 + "|" + "-" * 11 + "|" + "-" * 11
             + "|" + "-" * 16 + "|" + "-" * 14 + "|"]
    for m, row in summary.items():
        rate = f"{row['solved']}/{row['problems']} = {100 * row['success_rate']:.0f} %"
        lines.append(f"| {names.get(m, m):32s} | {rate:>14s} | {row['wall_median_s']:8.2f} | {row['wall_p90_s']:7.2f} "
                     f"| {row['cpu_median_s']:9.2f} | {row['cpu_p90_s']:9.2f} | {row['clearance_median']:14.4f} "
                     f"| {row['worst_penetration']:12.4f} |")
    return "\n".join(lines)


def machine():
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    try:
        import os
        load = os.getloadavg()[0]
    except (OSError, AttributeError):
        load = float("nan")
    return {"cpu": cpu, "cores": __import__("os").cpu_count(), "torch_threads": torch.get_num_threads(),
            "load_average_1min": load, "torch": torch.__version__, "python": platform.python_version()}


def run(robot_name="wam", scene_name="wam_desk", problems=100, seed=0, seeds=None, methods=METHODS,
        dtype=torch.float32, margin=0.05, line_points=40, check_points=10, limit_tol=1e-3,
        problem_kw=None, strategy=None, gpmp2=None, log=print, pairs=None):
    """Run the benchmark; returns {"settings", "summary", "records"} (records: one per problem and
    method, with the verdict). ``problem_kw``/``strategy``/``gpmp2`` replace the library defaults
    (for ablations): Problem kwargs, a callable (problem, K, generator) → PlanResult, a GPMP2."""
    scene = tg.scenes.load(scene_name)
    robot = tg.robots.load(robot_name, **(scene.robot_kwargs if robot_name == scene.robot else {}))
    K = tgd.default_seeds(robot) if seeds is None else int(seeds)
    if pairs is None:
        pairs = sample_problems(robot, scene, problems, seed, margin=margin, line_points=line_points)
    judge_self = self_judge(robot)
    records = []
    t_all = time.perf_counter()
    for i, (start, goal) in enumerate(pairs):
        problem = make_problem(robot, scene, start, goal, dtype, problem_kw)
        ends_self = ends_self_clearance(judge_self, start, goal)
        gen_seed = 1000 * int(seed) + i
        row = []
        for m in methods:
            k = 1 if m.endswith("-1") else K
            if m.startswith("gvi"):
                mean, wall, cpu, own, res = run_gvi(problem, k, gen_seed, strategy)
            else:
                mean, wall, cpu, own, res = run_gpmp2(problem, k, gen_seed, gpmp2)
            v = check_plans(robot, scene.boxes, mean, problem.total_time, points=check_points, limit_tol=limit_tol,
                            start=start, goal=goal, ends_tol=None if tgd.robot_kind(robot) == "point" else ENDS_TOL)
            v["self_clearance"] = self_clearance(judge_self, mean, problem.total_time, check_points)
            v["ends_self_clearance"] = torch.tensor([ends_self], dtype=torch.float64)
            rec = {"problem": i, "method": m, "seeds": k, "wall_s": wall, "cpu_s": cpu, "own_collision_free": own,
                   "plans": int(res.mean.shape[0]), "iterations": int(res.iterations),
                   **{key: (bool(t[0]) if t.dtype == torch.bool else float(t[0])) for key, t in v.items()}}
            records.append(rec)
            row.append(f"{m} {'ok ' if rec['success'] else 'FAIL'} {rec['clearance']:+.3f} {wall:5.1f}s")
        log(f"[{i + 1:3d}/{len(pairs)}] " + " | ".join(row) + f"   ({time.perf_counter() - t_all:.0f} s)")
    summary = {m: summarise([r for r in records if r["method"] == m]) for m in methods}
    settings = {"robot": robot_name, "scene": scene_name, "problems": len(pairs), "seed": seed, "seeds": K,
                "dtype": str(dtype).replace("torch.", ""), "margin": margin, "line_points": line_points,
                "check_points": check_points, "limit_tol": limit_tol,
                "problem_defaults": _jsonable(tgd.problem_defaults(robot) if problem_kw is None else problem_kw),
                "planner_defaults": _jsonable(tgd.planner_defaults(robot)), "machine": machine()}
    pairs_out = [{"start": [round(float(v), 6) for v in a], "goal": [round(float(v), 6) for v in b]} for a, b in pairs]
    return {"settings": settings, "summary": summary, "records": records, "pairs": pairs_out}


# ---------------------------------------------------------------------------------------------
# ablation: what each lever of the defaults adds
# ---------------------------------------------------------------------------------------------

def ablation_rows(scene, robot):
    """(name, (problem kwargs, planner kwargs, strategy dict)) rows: cumulative from the scene's
    settings (SPEC §5) run as one plain batch (straight line + raw GP-bridge seeds, the plain
    lowest-V pick) to the library defaults, then one change of the defaults per row."""
    P, PL = tgd.problem_defaults(robot), tgd.planner_defaults(robot)
    p0 = dict(scene.problem, interpolation=0, limit_margin=0.0)
    pl0 = dict(scene.planner)
    st0 = dict(init="bridge", keep_inside_limits=False, select="total", polish_iterations=0, restarts=0)
    st1 = dict(st0, select="checked")
    st2 = dict(st1, keep_inside_limits=True)
    st3 = dict(st2, init="mixed")
    p2 = dict(p0, limit_margin=P.get("limit_margin", 0.0))
    return [
        ("scene settings (SPEC §5), one batch, lowest V", (p0, pl0, st0)),
        ("+ pick lowest V among own-check passes", (p0, pl0, st1)),
        ("+ seeds inside the limits, limit margin", (p2, pl0, st2)),
        ("+ via-point seeds (mixed init)", (p2, pl0, st3)),
        ("+ defaults' problem and schedule", (P, PL, st3)),
        ("+ polish with GP-interpolated collisions", (P, PL, dict(restarts=0, map_rescue=False))),
        ("+ restarts (no MAP rescue)", (P, PL, dict(map_rescue=False))),
        ("+ MAP-initialised rescue = the defaults", (P, PL, {})),
        ("defaults, collision interpolation 1 while planning", (dict(P, interpolation=1), PL, {})),
        ("defaults, high temperature 100", (P, dict(PL, high_temperature=100.0), {})),
        ("defaults, bridge seeds only", (P, PL, dict(init="bridge"))),
        ("defaults without the limit margin", (dict(P, limit_margin=0.0), PL, {})),
    ]


def ablation(robot_name="wam", scene_name="wam_desk", problems=40, seed=4, seeds=None, dtype=torch.float32,
             rows=None, log=print, **check_kw):
    """Success of GVI-MP (1 and K seeds) for every ablation row on the same problems."""
    scene = tg.scenes.load(scene_name)
    robot = tg.robots.load(robot_name, **(scene.robot_kwargs if robot_name == scene.robot else {}))
    K = tgd.default_seeds(robot) if seeds is None else int(seeds)
    pairs = sample_problems(robot, scene, problems, seed)
    rows = ablation_rows(scene, robot) if rows is None else rows
    table = []
    for name, (pk, plk, stk) in rows:

        def strategy(problem, k, gen, plk=plk, stk=stk):
            return tgd.plan_with_defaults(problem, seeds=k, planner=tg.GVIPlanner(**plk), generator=gen, strategy=stk)
        out = run(robot_name, scene_name, problems, seed, K, ("gvi-1", "gvi-K"), dtype, problem_kw=pk,
                  strategy=strategy, log=lambda s: None, pairs=pairs, **check_kw)
        row = {"row": name, "problem": _jsonable(pk), "planner": _jsonable(plk), "strategy": stk,
               **{m: out["summary"][m] for m in ("gvi-1", "gvi-K")}}
        table.append(row)
        log(f"{name:52s} 1 seed {row['gvi-1']['solved']:3d}/{problems}  {K} seeds {row['gvi-K']['solved']:3d}/{problems}  "
            f"median {row['gvi-K']['wall_median_s']:.2f} s  p90 {row['gvi-K']['wall_p90_s']:.2f} s")
    return {"robot": robot_name, "scene": scene_name, "problems": problems, "seed": seed, "seeds": K, "rows": table,
            "machine": machine()}


def format_ablation(abl):
    K, P = abl["seeds"], abl["problems"]
    lines = [f"| {'variant':52s} | {'1 seed':>7s} | {f'{K} seeds':>8s} | {'median s':>8s} | {'p90 s':>6s} | {'med. clear m':>12s} |",
             "|" + "-" * 54 + "|" + "-" * 9 + "|" + "-" * 10 + "|" + "-" * 10 + "|" + "-" * 8 + "|" + "-" * 14 + "|"]
    for r in abl["rows"]:
        a, b = r["gvi-1"], r["gvi-K"]
        lines.append(f"| {r['row']:52s} | {a['solved']:3d}/{P:<3d} | {b['solved']:4d}/{P:<3d} | {b['wall_median_s']:8.2f} "
                     f"| {b['wall_p90_s']:6.2f} | {b['clearance_median']:12.4f} |")
    return "\n".join(lines)


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (int, float, str, bool)) or obj is None:
        return obj
    return repr(obj)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robot", default="wam", help="shipped robot: wam, planar_2link, point2d")
    ap.add_argument("--scene", default="wam_desk", help="shipped scene: wam_desk, one_obstacle, multi_obstacle_entropy2")
    ap.add_argument("--problems", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0, help="seed of the problem draw (and of the initial means)")
    ap.add_argument("--seeds", type=int, default=None, help="K seeds per multi-seed plan (default: default_seeds)")
    ap.add_argument("--methods", default=",".join(METHODS), help="comma-separated subset of " + ",".join(METHODS))
    ap.add_argument("--dtype", default="float32", choices=("float32", "float64"))
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--margin", type=float, default=0.05, help="clearance of start and goal (m)")
    ap.add_argument("--line-points", type=int, default=40)
    ap.add_argument("--check-points", type=int, default=10, help="interpolated states per segment in the check")
    ap.add_argument("--limit-tol", type=float, default=1e-3, help="tolerated joint-limit violation (rad)")
    ap.add_argument("--json", default=None, help="write the results here (default success_rate_<robot>_<seed>.json)")
    ap.add_argument("--ablation", action="store_true",
                    help="instead of the table: GVI-MP success for every lever of the defaults (ablation_rows)")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--self-collision", default="auto", choices=("auto", "on", "off"),
                    help="the planner's self-collision factor (Problem(self_collision=...)); the verdict always "
                         "reports self clearance apart")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    bad = [m for m in methods if m not in METHODS]
    if bad:
        ap.error(f"unknown method(s) {bad}; choose from {', '.join(METHODS)}")
    log = (lambda *a, **k: None) if args.quiet else (lambda s: print(s, flush=True))
    if args.ablation:
        abl = ablation(args.robot, args.scene, args.problems, args.seed, args.seeds, getattr(torch, args.dtype), log=log,
                       margin=args.margin, line_points=args.line_points, check_points=args.check_points,
                       limit_tol=args.limit_tol)
        print(f"\nablation, {args.robot} on {args.scene}: {args.problems} problems (seed {args.seed}), K = {abl['seeds']}")
        print(format_ablation(abl))
        path = args.json or f"ablation_{args.robot}_{args.seed}.json"
        with open(path, "w", encoding="utf-8") as fh:
            json.dump(abl, fh, indent=1)
        print(f"wrote {path}")
        return abl
    problem_kw = None
    if args.self_collision != "auto":
        problem_kw = dict(tgd.problem_defaults(args.robot), self_collision=args.self_collision == "on")
    out = run(args.robot, args.scene, args.problems, args.seed, args.seeds, methods,
              getattr(torch, args.dtype), args.margin, args.line_points, args.check_points, args.limit_tol, log=log,
              problem_kw=problem_kw)
    K = out["settings"]["seeds"]
    print(f"\n{args.robot} on {args.scene}: {out['settings']['problems']} problems (seed {args.seed}), K = {K}, "
          f"{args.dtype}, {torch.get_num_threads()} thread(s), load average {out['settings']['machine']['load_average_1min']:.1f}")
    print(format_table(out["summary"], K))
    print("self-collision free (judged pairs, interior states): "
          + ", ".join(f"{m} {row['self_collision_free']}/{row['problems']}, no nearer than its own start and goal "
                      f"{row['self_no_deeper_than_ends']}/{row['problems']}" for m, row in out["summary"].items())
          + f" (start or goal in sphere self-contact itself: {next(iter(out['summary'].values()))['ends_in_self_contact']})")
    print(f"ends more than {ENDS_TOL} rad off the start or goal (failures; not judged for point robots): "
          + ", ".join(f"{m} {row['ends_off']} (largest {row['end_error_max']:.1e} rad)" for m, row in out["summary"].items()))
    path = args.json or f"success_rate_{args.robot}_{args.seed}.json"
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(out, fh, indent=1)
    print(f"wrote {path}")
    return out


if __name__ == "__main__":
    main()
    sys.exit(0)
