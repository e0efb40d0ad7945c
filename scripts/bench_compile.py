"""torch.compile of the natural-gradient step: compile time, per-call speed-up, whole-plan speed-up.

    python scripts/bench_compile.py                    # multi_obstacle_entropy2, B = 8, float64, CPU
    python scripts/bench_compile.py --dtype float32 --batch 32 --device cuda

Measures (1) torch_gvimp.gvi.natural_gradient eager vs torch.compile'd, per call, after warm-up,
and the compile time of its first call; (2) GVIPlanner.solve eager vs inside
torch_gvimp.learn.compiled_natural_gradient() (the first solve, which compiles, is timed apart).
"""
from __future__ import annotations

import argparse
import sys
import time

import torch


def timeit(fn, repeats):
    fn()
    t = time.perf_counter()
    for _ in range(repeats):
        out = fn()
    return (time.perf_counter() - t) / repeats, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default="multi_obstacle_entropy2")
    ap.add_argument("--batch", type=int, default=8, help="seeds per plan (B)")
    ap.add_argument("--dtype", default="float64", choices=("float32", "float64"))
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--skip-solve", action="store_true", help="only the natural-gradient call")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    import torch_gvimp as tg
    from torch_gvimp.gvi.evaluate import evaluate, natural_gradient
    from torch_gvimp.learn import compile_natural_gradient, compiled_natural_gradient

    dtype = getattr(torch, args.dtype)
    scene = tg.scenes.load(args.scene)
    problem = scene.make_problem(0, dtype=dtype)
    if args.device != "cpu":
        problem = scene.make_problem(0, dtype=dtype, device=args.device)
    planner = scene.make_planner()
    rule = planner.rule_for(problem)
    gen = torch.Generator().manual_seed(0)
    mean = tg.seeds.line_and_bridges(problem, args.batch, generator=gen)
    prec = tg.BlockTridiag.identity(args.batch, problem.n_states, problem.state_dim, planner.init_precision,
                                    dtype=dtype, device=problem.device)
    ev = evaluate(problem.repeat(args.batch), mean, prec, planner.temperature, rule)
    prob_b = problem.repeat(args.batch)
    print(f"{args.scene}: B={args.batch}, N={problem.n_states}, D={problem.state_dim}, {rule!r}, {args.dtype}, "
          f"{args.device}, {args.threads} thread(s), torch {torch.__version__}")

    sync = torch.cuda.synchronize if problem.device.type == "cuda" else (lambda: None)

    def eager():
        out = natural_gradient(prob_b, mean, ev, planner.temperature, planner.hessian)
        sync()
        return out
    t_eager, ref = timeit(eager, args.repeats)
    compiled = compile_natural_gradient()
    t0 = time.perf_counter()
    compiled(prob_b, mean, ev, planner.temperature, planner.hessian)
    sync()
    t_compile = time.perf_counter() - t0

    def comp():
        out = compiled(prob_b, mean, ev, planner.temperature, planner.hessian)
        sync()
        return out
    t_comp, out = timeit(comp, args.repeats)
    diff = float((out[0] - ref[0]).abs().max())
    diffH = float((out[1].diag - ref[1].diag).abs().max())
    print(f"natural_gradient: eager {1e3 * t_eager:.3f} ms, compiled {1e3 * t_comp:.3f} ms "
          f"(x{t_eager / t_comp:.2f}), first compiled call {t_compile:.1f} s, max |diff| g {diff:.1e} H {diffH:.1e}")
    if args.skip_solve:
        return 0
    solve = lambda: planner.solve(problem, seeds=args.batch, generator=torch.Generator().manual_seed(0))  # noqa: E731
    t_solve, r_eager = timeit(solve, 2)
    with compiled_natural_gradient():
        t0 = time.perf_counter()
        solve()
        t_first = time.perf_counter() - t0
        t_solve_c, r_comp = timeit(solve, 2)
    print(f"GVIPlanner.solve ({planner.iterations} iterations): eager {t_solve:.3f} s, with the compiled natural "
          f"gradient {t_solve_c:.3f} s (x{t_solve / t_solve_c:.2f}); first solve (compiling, incl. recompiles) "
          f"{t_first:.1f} s; max |mean diff| {float((r_eager.mean - r_comp.mean).abs().max()):.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
