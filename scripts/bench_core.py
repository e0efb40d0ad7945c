"""Core timings (issue 2): one 2-D plan and the selected inversion.

    python scripts/bench_core.py [--repeats 5] [--threads 0]

Prints a markdown table of medians: a multi_obstacle_entropy2 plan (N = 15, GH degree 6,
15 iterations, float64) and Cholesky + selected inversion of a random SPD block-tridiagonal
matrix at N = 50 and N = 1000 (D = 14, B = 1).
"""
import argparse
import json
import platform
import statistics
import time

import torch

import torch_gvimp as tg


def median_time(fn, repeats):
    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def spd(N, D, dtype=torch.float64):
    g = torch.Generator().manual_seed(0)
    Ld = torch.randn(1, N, D, D, generator=g, dtype=dtype).tril(-1) / D + 2 * torch.eye(D, dtype=dtype)
    C = torch.randn(1, N - 1, D, D, generator=g, dtype=dtype) / D
    diag = Ld @ Ld.mT
    diag[:, 1:] += C @ C.mT
    return tg.BlockTridiag(diag, C @ Ld[:, :-1].mT)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: leave torch's default)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    scene = tg.scenes.load("multi_obstacle_entropy2")
    problem = scene.make_problem(0, warn_collisions=False)
    planner = scene.make_planner()
    rows = [("2-D plan, multi_obstacle_entropy2 pair 0, N=15, GH6, 15 it, float64",
             median_time(lambda: planner.solve(problem), args.repeats))]
    for N in (50, 1000):
        A = spd(N, 14)
        rows.append((f"Cholesky + selected inversion, N={N}, D=14, B=1, float64",
                     median_time(lambda: A.cholesky().selected_inverse(), args.repeats)))
    machine = f"{platform.processor() or platform.machine()}, {torch.get_num_threads()} torch threads, torch {torch.__version__}"
    print(f"machine: {machine}\n")
    print("| case | median |\n|---|---|")
    for name, t in rows:
        print(f"| {name} | {t * 1000:.1f} ms |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"machine": machine, "rows": [{"case": n, "seconds": t} for n, t in rows]}, f, indent=2)


if __name__ == "__main__":
    main()
