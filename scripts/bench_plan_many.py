"""Throughput of torch_gvimp.distributed.plan_many: plans per second in one process and on Ray
with 1 and 2 (or more) workers, on random start/goal pairs of a shipped scene.

    python scripts/bench_plan_many.py                       # 48 problems, multi_obstacle_entropy2
    python scripts/bench_plan_many.py --problems 96 --workers 1,2,4
    python scripts/bench_plan_many.py --write-jsonl problems.jsonl   # the problems, for `torch-gvimp dataset`

Ray is started once (num_cpus = the largest worker count) and warmed up before timing, so the
numbers are planning throughput, not Ray start-up (reported separately). Each worker runs with one
torch thread; the in-process run too (same per-core work, for comparison).
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import torch


def make_problems(scene_name: str, count: int, seed: int = 0, iterations: int | None = None) -> list[dict]:
    """count problems of a shipped scene: start and goal drawn where every sphere is 0.5 clear."""
    import torch_gvimp as tg

    scene = tg.scenes.load(scene_name)
    robot = scene.make_robot()
    if robot.dof != robot.workspace_dim:
        raise SystemExit(f"{scene_name}: pick a point-robot scene (random configurations are drawn in the workspace)")
    lo, hi = (t.numpy() for t in scene.sdf.bounds)
    r = float(robot.radii.max())
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        pts = rng.uniform(lo + r, hi - r, size=(2, robot.dof))
        clear = scene.sdf(torch.tensor(pts, dtype=torch.float64)).numpy() - r
        if (clear > 0.5).all() and np.linalg.norm(pts[0] - pts[1]) > 0.3 * np.linalg.norm(hi - lo):
            p = {"id": f"{scene_name}-{len(out)}", "scene": scene_name,
                 "start": [round(float(v), 4) for v in pts[0]], "goal": [round(float(v), 4) for v in pts[1]]}
            if iterations is not None:
                p["planner"] = {"iterations": iterations}
            out.append(p)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default="multi_obstacle_entropy2")
    ap.add_argument("--problems", type=int, default=48)
    ap.add_argument("--workers", default="1,2", help="comma-separated Ray worker counts")
    ap.add_argument("--shard-size", type=int, default=4)
    ap.add_argument("--iterations", type=int, default=None, help="planner iterations (default: the scene's)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--write-jsonl", default=None, help="write the problems to this JSONL file and stop")
    ap.add_argument("--json", default=None, help="write the measurements to this JSON file")
    ap.add_argument("--no-local", action="store_true", help="skip the in-process run")
    args = ap.parse_args(argv)

    from torch_gvimp.distributed import plan_many

    problems = make_problems(args.scene, args.problems, iterations=args.iterations)
    if args.write_jsonl:
        with open(args.write_jsonl, "w", encoding="utf-8") as fh:
            for p in problems:
                fh.write(json.dumps(p) + "\n")
        print(f"wrote {len(problems)} problems to {args.write_jsonl}")
        return 0
    workers = [int(w) for w in args.workers.split(",") if w.strip()]
    rows = []
    print(f"{len(problems)} problems of {args.scene}, shards of {args.shard_size}, {torch.get_num_threads()} torch "
          f"threads available, torch {torch.__version__}")
    if not args.no_local:
        torch.set_num_threads(1)
        plan_many(problems[:2], backend="local", shard_size=2, device=args.device)       # warm-up
        t = time.perf_counter()
        res = plan_many(problems, backend="local", shard_size=args.shard_size, device=args.device)
        wall = time.perf_counter() - t
        rows.append({"backend": "local (1 process, 1 thread)", "workers": 1, "wall_s": wall,
                     "plans_per_s": len(problems) / wall, "errors": len(res.errors),
                     "collision_free": sum(r["collision_free"] for r in res.records)})
    try:
        import ray
    except ImportError:
        print("ray is not installed (pip install -e '.[distributed]'): Ray rows skipped", file=sys.stderr)
        ray = None
    if ray is not None and workers:
        t = time.perf_counter()
        ray.init(num_cpus=max(workers), include_dashboard=False, log_to_driver=False)
        startup = time.perf_counter() - t
        plan_many(problems[: 2 * max(workers)], num_workers=max(workers), backend="ray", shard_size=1,
                  device=args.device)                                               # start and warm the workers
        for w in workers:
            t = time.perf_counter()
            res = plan_many(problems, num_workers=w, backend="ray", shard_size=args.shard_size, device=args.device)
            wall = time.perf_counter() - t
            rows.append({"backend": "ray", "workers": w, "wall_s": wall, "plans_per_s": len(problems) / wall,
                         "errors": len(res.errors), "collision_free": sum(r["collision_free"] for r in res.records)})
        ray.shutdown()
        print(f"ray.init: {startup:.1f} s (not in the rows below)")
    print(f"{'backend':32s} {'workers':>7s} {'wall s':>8s} {'plans/s':>8s} {'errors':>6s} {'collision-free':>14s}")
    for r in rows:
        print(f"{r['backend']:32s} {r['workers']:7d} {r['wall_s']:8.2f} {r['plans_per_s']:8.2f} {r['errors']:6d} "
              f"{r['collision_free']:>14d}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"scene": args.scene, "problems": len(problems), "shard_size": args.shard_size, "rows": rows}, fh,
                      indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
