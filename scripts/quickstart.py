"""Main example: plan the paper's four long-distance problems on `multi_obstacle_entropy2` and
draw the Gaussian plans (mean, 0.997 ellipses, samples).

    python scripts/quickstart.py [--out quickstart.png]
"""
import argparse
import time

import torch

import torch_gvimp as tg
from torch_gvimp import plot


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="quickstart.png")
    args = ap.parse_args()
    scene = tg.scenes.load("multi_obstacle_entropy2")
    planner = scene.make_planner()
    ax = None
    for i in range(len(scene.pairs)):
        problem = scene.make_problem(i, warn_collisions=False)
        t0 = time.perf_counter()
        result = planner.solve(problem)
        dt = time.perf_counter() - t0
        free = bool((problem.sdf(result.mean[0, 1:-1, :2]) > 0).all())
        c = {k: round(float(v), 3) for k, v in result.costs.items()}
        print(f"pair {i}: {scene.pairs[i][0]} -> {scene.pairs[i][1]}  centre path clear: {free}  "
              f"costs {c}  {dt * 1000:.0f} ms")
        ax = plot.plot_plan_2d(result, ax=ax, samples=5, boxes=scene.boxes, colors=[f"C{i}"],
                               generator=torch.Generator().manual_seed(i))
    ax.set_title("GVI-MP on multi_obstacle_entropy2 (mean, 0.997 ellipses, samples)")
    plot.save(ax, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
