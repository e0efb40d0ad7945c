"""Cost of the self-collision factor on the WAM desk (issue 13.3): the sphere pairs checked, and the
time of the README's WAM-desk plan (``gvi``: ``plan_with_defaults``, the scene's first start/goal),
of one GVI-MP solve of a fixed number of iterations (``gvi-fixed``: the default planner with
``tol=0``, 4 seeds in one batch, no own check, polish or restarts; so the same work with and
without the factor, where ``gvi`` may run a different number of stages) and of a GPMP2 solve, with
and without self-collision, in float32 and float64.

Variants, run interleaved (one repeat of every variant, then the next repeat) in one process so
that all see the same machine load:

* ``off``: ``self_collision=False``;
* ``on``: self-collision on (the obstacle and self-collision factors share one sphere-centre
  evaluation per set of nodes; GPMP2 takes both Jacobians from ∂c/∂q);
* ``on-separate`` (``--separate``): self-collision on with that sharing switched off
  (``sphere_robot = None`` on both factors: each computes its own centres, and GPMP2 uses
  reverse-mode autograd, one pass per residual row), the code path before the sharing.

Wall time and CPU time (``time.process_time``: this process's user + system time, less sensitive
to other processes on a shared machine) are reported as median and p90 over the repeats, with
the ratio on/off of the medians. Repetition 0 warms up and is not counted.

    python scripts/bench_self_collision.py --repeats 5 --dtypes float32 float64 --separate
"""
from __future__ import annotations

import argparse
import statistics
import time
import warnings

import torch

import torch_gvimp as tg
from torch_gvimp import defaults as tgd


def _p90(xs):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, round(0.9 * (len(xs) - 1)))]


def _problem(robot, scene, dtype, variant):
    start, goal = (torch.tensor(v, dtype=dtype) for v in scene.pairs[0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = tg.Problem(robot, scene.sdf, start, goal, self_collision=variant != "off", dtype=dtype,
                       **tgd.problem_defaults(robot))
    if variant == "on-separate":
        for f in p.state_factors:
            f.sphere_robot = None          # every factor does its own FK; GPMP2 falls back to autograd
    return p


def _run(planner, p):
    gen = torch.Generator().manual_seed(0)
    t0, c0 = time.perf_counter(), time.process_time()
    if planner == "gvi":
        r = tgd.plan_with_defaults(p, generator=gen)
        chk = r.report.checks[r.report.best_index]
        stages = ", ".join(f"{s.stage} {s.iterations} it" for s in r.report.stages)
        info = (f"[{stages}] passed {r.report.passed}, clearance {chk.clearance:+.4f}, self clearance "
                f"{float('inf') if chk.self_clearance is None else chk.self_clearance:+.4f}")
    elif planner == "gvi-fixed":
        kw = dict(tgd.planner_defaults(p.robot), tol=0.0)
        r = tg.GVIPlanner(**kw).solve(p, seeds=4, generator=gen)
        info = f"iterations {r.iterations}, 4 seeds"
    else:
        r = tg.GPMP2().solve(p)
        info = (f"iterations {r.iterations}, clearance {float(p.clearance(r.mean)[0]):+.4f}, self clearance "
                f"{float(p.self_clearance(r.mean)[0]):+.4f}")
    return time.perf_counter() - t0, time.process_time() - c0, info


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--dtypes", nargs="+", default=["float32", "float64"], choices=("float32", "float64"))
    ap.add_argument("--planners", nargs="+", default=["gvi", "gvi-fixed", "gpmp2"], choices=("gvi", "gvi-fixed", "gpmp2"))
    ap.add_argument("--separate", action="store_true", help="also time the unshared path (on-separate)")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    scene = tg.scenes.load("wam_desk")
    robot = tg.robots.load("wam", **scene.robot_kwargs)
    variants = ["off", "on"] + (["on-separate"] if args.separate else [])
    cases = [(pl, dt, v) for pl in args.planners for dt in args.dtypes for v in variants]
    problems = {c: _problem(robot, scene, getattr(torch, c[1]), c[2]) for c in cases}
    pairs = problems[cases[1]].self_collision_factor.num_pairs
    wall = {c: [] for c in cases}
    cpu = {c: [] for c in cases}
    for rep in range(args.repeats + 1):                 # repetition 0 warms up (numba, caches)
        for c in cases:
            w, u, info = _run(c[0], problems[c])
            if rep:
                wall[c].append(w)
                cpu[c].append(u)
            print(f"rep {rep} {c[0]:9} {c[1]} {c[2]:11}: wall {w:.3f} s, CPU {u:.3f} s; {info}", flush=True)
    print(f"\nWAM desk, {args.threads} thread(s), {args.repeats} repeats: {pairs} sphere pairs checked, "
          f"{robot.num_spheres} spheres")
    print("planner   dtype   variant      wall median  wall p90   CPU median  CPU p90   CPU ratio to off")
    for c in cases:
        base = statistics.median(cpu[(c[0], c[1], "off")])
        cm = statistics.median(cpu[c])
        print(f"{c[0]:9} {c[1]:7} {c[2]:11}  {statistics.median(wall[c]):9.3f}  {_p90(wall[c]):8.3f}  "
              f"{cm:10.3f}  {_p90(cpu[c]):7.3f}   {cm / base:.2f}x")


if __name__ == "__main__":
    main()
