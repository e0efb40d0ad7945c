"""The WAM reaching into a cage of bars: local seeds against RRT-Connect global seeds.

The cage is the hard family of MotionBenchMaker (issue 14, point 7): a cube frame of bars with one
more bar across the middle of every face, so the hand gets in only through the gaps between bars.
Goals are configurations whose hand (the mean of the last link's spheres) lies inside the cage,
drawn by rejection sampling with every sphere clear of the bars on exact box distances.

For every goal it runs, on the same problem (library defaults):

- ``local``: :func:`torch_gvimp.defaults.plan_with_defaults` (straight line, GP bridges and
  via-points; polish, restarts and the MAP rescue);
- ``global``: :func:`torch_gvimp.seeding.global_seed_means`, then ``plan_with_defaults`` from
  those means (no restarts, no MAP rescue);

and judges both plans on exact box distances at 10 GP-interpolated states per segment
(``scripts/success_rate.py``'s ``check_plans``). Times are wall-clock on whatever machine runs it.

    python scripts/global_seeds_cage.py --goals 4 --seed 0
"""
from __future__ import annotations

import argparse
import importlib.util
import itertools
import json
import time
import warnings
from pathlib import Path

import torch

import torch_gvimp as tg
from torch_gvimp import defaults as tgd
from torch_gvimp.sdf.builders import box_signed_distance
from torch_gvimp.seeding import global_seed_means

CAGE = dict(center=(0.55, 0.0, 0.25), half=0.22, bar=0.03)
GRID = dict(origin=(-1.2, -1.2, -1.2), shape=(121, 121, 121), cell_size=0.02)
START = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def cage_boxes(center, half: float, bar: float):
    """(centers (20, 3), sizes (20, 3)) float64 boxes of a cage: the 12 edges of the cube of
    half-width ``half`` around ``center``, bars of square section ``bar``, and on each of the 6
    faces one bar through its middle (along the next axis), which leaves two gaps per face."""
    c = torch.as_tensor(center, dtype=torch.float64)
    centers, sizes = [], []
    for axis in range(3):
        a, b = [k for k in range(3) if k != axis]
        for sa, sb in itertools.product((-1, 1), repeat=2):
            p = c.clone()
            p[a] += sa * half
            p[b] += sb * half
            s = torch.full((3,), bar, dtype=torch.float64)
            s[axis] = 2 * half + bar
            centers.append(p)
            sizes.append(s)
    for axis in range(3):
        along = (axis + 1) % 3
        for sgn in (-1, 1):
            p = c.clone()
            p[axis] += sgn * half
            s = torch.full((3,), bar, dtype=torch.float64)
            s[along] = 2 * half + bar
            centers.append(p)
            sizes.append(s)
    return torch.stack(centers), torch.stack(sizes)


def cage_scene():
    """(sdf, boxes) of :data:`CAGE` on :data:`GRID`."""
    boxes = cage_boxes(**CAGE)
    return tg.SDFGrid.from_boxes(*boxes, **GRID), boxes


def hand(robot, q: torch.Tensor) -> torch.Tensor:
    """(..., 3) mean of the last six spheres (the WAM's hand)."""
    return robot.sphere_centers(q)[..., -6:, :].mean(-2)


def cage_goals(robot, boxes, count: int, seed: int, clearance: float = 0.02, inner: float = 0.12,
               batch: int = 5000, max_draws: int = 1_000_000):
    """``count`` goal configurations (count, 7): uniform in the joint limits, hand within
    ``inner`` of the cage centre in every coordinate, every sphere ``clearance`` clear of the bars
    (exact box distances). Deterministic in ``seed``."""
    gen = torch.Generator().manual_seed(seed)
    lo, hi = robot.joint_limits
    centre = torch.tensor(CAGE["center"], dtype=torch.float64)
    out, drawn = [], 0
    while len(out) < count and drawn < max_draws:
        q = lo + torch.rand(batch, robot.dof, generator=gen, dtype=torch.float64) * (hi - lo)
        drawn += batch
        c = robot.sphere_centers(q)
        clear = (box_signed_distance(c, *boxes) - robot.sphere_radii(q)).amin(-1)
        inside = ((c[:, -6:].mean(1) - centre).abs() < inner).all(-1)
        out += list(q[inside & (clear >= clearance)])
    if len(out) < count:
        raise RuntimeError(f"found {len(out)} of {count} cage goals in {drawn} draws")
    return torch.stack(out[:count])


def _check_plans():
    spec = importlib.util.spec_from_file_location("success_rate", Path(__file__).with_name("success_rate.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.check_plans


def run(goals: int = 4, seed: int = 0, budget: float = 10.0, dtype=torch.float64) -> list[dict]:
    check_plans = _check_plans()
    robot = tg.robots.load("wam")
    t = time.perf_counter()
    sdf, boxes = cage_scene()
    scene_s = time.perf_counter() - t
    rows = []
    for i, goal in enumerate(cage_goals(robot, boxes, goals, seed)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            p = tg.Problem(robot, sdf, torch.tensor(START, dtype=dtype), goal.to(dtype), dtype=dtype,
                           **tgd.problem_defaults(robot))
        row = dict(goal=i, scene_s=scene_s)
        t = time.perf_counter()
        r = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(seed))
        row["local_s"] = time.perf_counter() - t
        row["local_own"] = bool(r.settings["passed"])
        row["local_exact"] = float(check_plans(robot, boxes, r.mean[r.best_index][None], p.total_time)["clearance"][0])
        t = time.perf_counter()
        m = global_seed_means(p, tgd.default_seeds(robot), torch.Generator().manual_seed(seed), budget)
        row["rrt_s"] = time.perf_counter() - t
        row["rrt_found"] = m is not None
        if m is not None:
            t = time.perf_counter()
            r = tgd.plan_with_defaults(p, init_mean=m, strategy=dict(restarts=0, map_rescue=False))
            row["global_plan_s"] = time.perf_counter() - t
            row["global_own"] = bool(r.settings["passed"])
            row["global_exact"] = float(check_plans(robot, boxes, r.mean[r.best_index][None], p.total_time)["clearance"][0])
            row["global_stages"] = [s["stage"] for s in r.settings["stages"]]
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--goals", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--budget", type=float, default=10.0, help="seconds for the RRT-Connect searches")
    a = ap.parse_args(argv)
    run(a.goals, a.seed, a.budget)


if __name__ == "__main__":
    main()
