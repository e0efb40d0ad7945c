"""Cost of the self-collision factor on the WAM desk (issue 13.3): pairs checked and wall time of
the README's WAM-desk plan (``plan_with_defaults``, the scene's start/goal, 4 seeds) with and
without self-collision, interleaved in one process so both see the same machine load.

    python scripts/bench_self_collision.py --repeats 5 --dtype float32
"""
from __future__ import annotations

import argparse
import statistics
import time
import warnings

import torch

import torch_gvimp as tg
from torch_gvimp import defaults as tgd
from torch_gvimp.gvi import evaluate as ev


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--dtype", default="float32", choices=("float32", "float64"))
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    dtype = getattr(torch, args.dtype)
    scene = tg.scenes.load("wam_desk")
    robot = tg.robots.load("wam", **scene.robot_kwargs)
    start, goal = (torch.tensor(v, dtype=dtype) for v in scene.pairs[0])
    kw = tgd.problem_defaults(robot)
    problems = {}
    for on in (False, True):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            problems[on] = tg.Problem(robot, scene.sdf, start, goal, self_collision=on, dtype=dtype, **kw)
    pairs = problems[True].self_collision.num_pairs
    # time spent inside each state factor's ψ (the quadrature nodes of every evaluation)
    spent = {}

    def timed(f):
        inner = f.psi

        def psi(z):
            t0 = time.perf_counter()
            out = inner(z)
            spent[f.name] = spent.get(f.name, 0.0) + time.perf_counter() - t0
            return out
        return psi
    times = {False: [], True: []}
    psi_share = {False: [], True: []}
    for rep in range(args.repeats + 1):                 # repetition 0 warms up (numba, caches)
        for on in (False, True):
            p = problems[on]
            saved = {id(f): f.psi for f in p.state_factors}
            for f in p.state_factors:
                f.psi = timed(f)
            spent.clear()
            t0 = time.perf_counter()
            r = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0))
            wall = time.perf_counter() - t0
            for f in p.state_factors:
                f.psi = saved[id(f)]
            if rep:
                times[on].append(wall)
                psi_share[on].append(dict(spent))
            b = r.settings["best_index"]
            print(f"rep {rep} self_collision={on!s:5}: {wall:.3f} s, stages {len(r.settings['stages'])}, passed "
                  f"{r.settings['passed']}, clearance {r.settings['own_check']['clearance'][b]:+.4f}, self clearance "
                  f"{r.settings['own_check']['self_clearance'][b]:+.4f}, psi s {', '.join(f'{k} {v:.3f}' for k, v in spent.items())}",
                  flush=True)
    off, on = statistics.median(times[False]), statistics.median(times[True])
    ratios = [b / a for a, b in zip(times[False], times[True])]
    print(f"\nWAM desk, {args.dtype}, {args.threads} thread(s): {pairs} sphere pairs checked")
    print(f"median wall without {off:.3f} s, with {on:.3f} s: {on / off:.2f}x "
          f"(per-repeat ratios {', '.join(f'{x:.2f}' for x in ratios)})")


if __name__ == "__main__":
    main()
