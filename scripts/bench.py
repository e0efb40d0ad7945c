"""Benchmark suite (issue 5): whole optimisations of 30 iterations (20 at low temperature),
float32, every line-search evaluation included.

    python scripts/bench.py [--quick] [--repeats 3] [--json bench.json] [--threads N]

Rows: WAM on wam_desk at N = 25 and N = 750 (sparse grid exact to degree 3, and the spherical
degree-3 rule that is the library default), the 2-D point robot at N = 1000 (Gauss–Hermite
degree 4), 64 WAM seeds in one call against 64 single calls, the share of a WAM iteration spent
outside FK + SDF lookups, peak memory (each case in a fresh process), the full tensor
Gauss–Hermite degree 3 rule (2187 nodes) on the WAM, and the objective gap between rules.
GPU rows run when CUDA is available. Prints a markdown table of medians and writes JSON.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time

import torch

import torch_gvimp as tg

WAM_PLANNER = dict(temperature=10.0, high_temperature=100.0, low_temp_iterations=20, iterations=30, step_size=0.35,
                   backtracks=10, init_precision=20.0, tol=0.0)


def machine():
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    from torch_gvimp.linalg import fastcpu
    kernels = "numba CPU kernels on" if fastcpu.available() else "numba CPU kernels off"
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (f"{cpu}, {os.cpu_count()} cores, {torch.get_num_threads()} torch threads, torch {torch.__version__}, "
            f"{kernels}, load average {load:.1f} at start")


def timed(fn, repeats):
    fn()                                    # warm-up (caches, allocator)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def wam_problem(N, dtype=torch.float32, device="cpu"):
    scene = tg.scenes.load("wam_desk")
    p = scene.make_problem(0, dtype=dtype, n_states=N)
    if device != "cpu":
        p = scene.make_problem(0, dtype=dtype, n_states=N, device=device)
    return p


def point_problem(N, dtype=torch.float32, device="cpu"):
    scene = tg.scenes.load("multi_obstacle_entropy2")
    return scene.make_problem(0, dtype=dtype, n_states=N, warn_collisions=False, device=device)


def planner(rule, **kw):
    cfg = dict(WAM_PLANNER)
    cfg.update(kw)
    return tg.GVIPlanner(quadrature=rule, **cfg)


def share_outside_fk_sdf(problem, pl, seeds=1):
    """Fraction of one solve's time (``seeds`` plans in one call) not spent in sphere_centers or
    the SDF lookup."""
    robot, sdf = problem.robot, problem.sdf
    spent = [0.0]
    orig_fk, orig_sdf = robot.sphere_centers, sdf.__class__.__call__

    def fk(q):
        t0 = time.perf_counter()
        out = orig_fk(q)
        spent[0] += time.perf_counter() - t0
        return out

    def look(self, pts):
        t0 = time.perf_counter()
        out = orig_sdf(self, pts)
        spent[0] += time.perf_counter() - t0
        return out

    robot.sphere_centers = fk
    sdf.__class__.__call__ = look
    try:
        pl.solve(problem, seeds=seeds)
        spent[0] = 0.0
        t0 = time.perf_counter()
        pl.solve(problem, seeds=seeds)
        total = time.perf_counter() - t0
    finally:
        del robot.sphere_centers
        sdf.__class__.__call__ = orig_sdf
    return 1 - spent[0] / total, total


def memory_case(name):
    """Run one case and print its peak resident memory (MB) as JSON (used in a subprocess).

    Reads VmHWM from /proc/self/status: ru_maxrss survives exec on Linux and would report the
    parent's peak."""
    def hwm_mb():
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
        return float("nan")
    base = hwm_mb()
    if name == "wam750":
        p = wam_problem(750)
        planner(tg.SparseGrid(2)).solve(p)
    elif name == "wam100x64":
        p = wam_problem(100)
        planner(tg.SparseGrid(2)).solve(p, seeds=64)
    print(json.dumps({"case": name, "peak_mb": hwm_mb(), "baseline_mb": base}))


def run_memory(name):
    out = subprocess.run([sys.executable, __file__, "--memory-case", name], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="one repeat, smaller N for the scaling rows (about a minute)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--json", default="bench.json")
    ap.add_argument("--memory-case", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    if args.memory_case:
        memory_case(args.memory_case)
        return
    from torch_gvimp.linalg import fastcpu as _lf
    from torch_gvimp.sdf import fastcpu as _sf
    _lf.warm_up()                 # numba kernels loaded (or compiled once per machine) before any timing
    _sf.warm_up()
    reps = 1 if args.quick else args.repeats
    rows = []

    def add(case, value, target="", note=""):
        rows.append({"case": case, "value": value, "target": target, "note": note})
        print(f"  {case}: {value} {note}", flush=True)

    sparse, sphere = tg.SparseGrid(2), tg.SphericalCubature()
    t25 = {}
    for name, rule in (("sparse grid L2 (15 nodes)", sparse), ("spherical (14 nodes, default)", sphere)):
        p = wam_problem(25)
        pl = planner(rule)
        t25[name] = timed(lambda: pl.solve(p), reps)
        r = pl.solve(p)
        add(f"WAM wam_desk N=25, {name}", f"{t25[name]:.3f} s", "≤ 0.35 s",
            f"collision free: {bool(r.collision_free[0])}, clearance {float(r.clearance[0]) * 100:.1f} cm")
    N_big = 200 if args.quick else 750
    p = wam_problem(N_big)
    pl = planner(sparse)
    t750 = timed(lambda: pl.solve(p), 1)
    name = "sparse grid L2 (15 nodes)"
    add(f"WAM N={N_big}, sparse grid", f"{t750:.2f} s = {t750 / t25[name]:.1f} × N=25", f"≤ 35 × (N=750)")
    N2 = 300 if args.quick else 1000
    p = point_problem(N2)
    pl = planner(tg.GaussHermite(4))
    t2 = timed(lambda: pl.solve(p), reps)
    add(f"2-D point robot N={N2}, GH degree 4", f"{t2:.2f} s", "≤ 3 s (N=1000)")
    # batched seeds
    p = wam_problem(25)
    pl = planner(sparse)
    K = 16 if args.quick else 64
    t_batch = timed(lambda: pl.solve(p, seeds=K), 1)
    t_single = timed(lambda: pl.solve(p), 1) * K
    add(f"{K} WAM seeds (N=25) in one call", f"{t_batch:.2f} s vs {t_single:.2f} s for {K} single calls = "
        f"{t_single / t_batch:.1f}× throughput", "≥ 10×")
    share, tot = share_outside_fk_sdf(wam_problem(25), planner(sparse))
    add("share of a WAM solve outside FK + SDF", f"{share * 100:.0f} %", "≤ 30 %", f"one seed, {tot:.2f} s")
    share, tot = share_outside_fk_sdf(wam_problem(25), planner(sparse), seeds=K)
    add(f"share of a {K}-seed WAM solve outside FK + SDF", f"{share * 100:.0f} %", "≤ 30 %", f"{tot:.2f} s")
    if not args.quick:
        for case in ("wam750", "wam100x64"):
            m = run_memory(case)
            add(f"peak memory {case}", f"{m['peak_mb']:.0f} MB (process start {m['baseline_mb']:.0f} MB)", "≤ 2 GB")
    p = wam_problem(25)
    gh3 = planner(tg.GaussHermite(3))
    t_gh3 = timed(lambda: gh3.solve(p), 1)
    r_t = gh3.solve(p)
    r_s = planner(sparse).solve(p)
    r_c = planner(sphere).solve(p)
    add("WAM N=25, tensor GH degree 3 (2187 nodes)", f"{t_gh3:.2f} s", "(no target)",
        f"collision free: {bool(r_t.collision_free[0])}")
    # the objectives of each rule's result evaluated with the same (tensor) rule
    ref = {k: float(tg.objective(p, r.mean, r.precision, temperature=100.0, quadrature=tg.GaussHermite(3))["total"])
           for k, r in (("tensor", r_t), ("sparse", r_s), ("sphere", r_c))}
    add("converged objective (all evaluated with GH3)",
        ", ".join(f"{k} {v:.2f}" for k, v in ref.items()), "within 2 %",
        f"sparse vs tensor {100 * (ref['sparse'] - ref['tensor']) / abs(ref['tensor']):+.1f} %, "
        f"sphere vs tensor {100 * (ref['sphere'] - ref['tensor']) / abs(ref['tensor']):+.1f} %")
    if torch.cuda.is_available():
        for N in (25, 750):
            p = wam_problem(N, device="cuda")
            pl = planner(sparse)

            def run():
                pl.solve(p)
                torch.cuda.synchronize()
            add(f"GPU WAM N={N}", f"{timed(run, reps):.3f} s", "≤ 50 ms / ≤ 1.5 s")
    print(f"\nmachine: {machine()}\n")
    print("| case | measured | target | note |\n|---|---|---|---|")
    for r in rows:
        print(f"| {r['case']} | {r['value']} | {r['target']} | {r['note']} |")
    with open(args.json, "w") as f:
        json.dump({"machine": machine(), "quick": args.quick, "rows": rows}, f, indent=2)


if __name__ == "__main__":
    main()
