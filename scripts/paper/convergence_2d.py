"""Paper §V-A, "2d point robot collision avoidance": convergence of the Gaussian plan and the
decomposed costs per iteration (figures planar_pR_conv_process_above and planar_pR_loss_above).

Scene multi_obstacle_entropy1, pair 0 ((−12, 0) → (17, 14), the plan passes above the right box),
T = 10 throughout, Qc = 0.8 I, Σ_obs = 0.004 I, ε = 0.7, r = 1.5, straight-line μ₀, Λ₀ = 10 I.

    python scripts/paper/convergence_2d.py [--fast] [--out DIR]

Writes convergence_2d.png (μ as black dots, 0.997 ellipses in red, at selected iterations),
convergence_2d_costs.png (prior, collision, entropy, total per iteration) and convergence_2d.json.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import torch_gvimp as tg  # noqa: E402
import common as C  # noqa: E402

NAME = "convergence_2d"
SCENE = "multi_obstacle_entropy1"
PAIR = 0
TEMPERATURE = 10.0
INIT_PRECISION = 10.0


def position_spread(cov) -> float:
    """Mean over interior support states of sqrt(trace Σ_qq): a size of the confidence regions."""
    return float(cov[0, 1:-1, :2, :2].diagonal(dim1=-2, dim2=-1).sum(-1).sqrt().mean())


def plan_low_temperature(scene, iterations: int, recorder=None):
    """The T = 10 plan of this experiment (also the initialisation of high_temperature.py)."""
    problem = scene.make_problem(PAIR)
    planner = scene.make_planner(temperature=TEMPERATURE, high_temperature=None, iterations=iterations,
                                 init_precision=INIT_PRECISION, callback=recorder)
    if recorder is not None:
        recorder.start(problem.straight_line(), INIT_PRECISION)
    return problem, planner.solve(problem)


def snapshot_iterations(n_done: int) -> list:
    """Six panels: the initialisation, iterations 1, 2, 4, 8 and the last one."""
    return sorted({i for i in (0, 1, 2, 4, 8) if i < n_done} | {n_done})


def convergence_figure(scene, problem, recorder, its, title, path, dpi):
    fig, axes = plt.subplots(2, 3, figsize=(12, 7.6))
    for ax, it in zip(axes.flat, its):
        mean, _, cov = recorder.states[it]
        C.draw_map(ax, scene)
        C.draw_gaussian_path(ax, mean[0], cov[0])
        C.draw_endpoints(ax, problem.start_state[0], problem.goal_state[0])
        ax.set_title(f"iteration {it}" + (" (initialisation)" if it == 0 else ""), fontsize=9)
    for ax in list(axes.flat)[len(its):]:
        ax.axis("off")
    fig.suptitle(title, fontsize=10)
    return C.save_figure(fig, path, dpi)


def main(argv=None) -> dict:
    args = C.parse_args(argv, __doc__)
    scene = tg.scenes.load(SCENE)
    iterations = 20
    rec = C.Recorder()
    with C.Timer() as tm:
        problem, result = plan_low_temperature(scene, iterations, rec)
    hist = C.history_lists(result.history)
    ent = np.array(hist["entropy"])
    k_peak = int(ent.argmax())
    spread = {it: position_spread(rec.states[it][2]) for it in sorted(rec.states)}
    m = C.metrics_2d(problem, result.mean)[0]
    tot = np.array(hist["total"])
    prior, coll = hist["prior"], hist["collision"]
    claims = [
        C.claim("first phase: prior and collision costs fall while the entropy cost rises",
                k_peak > 0 and prior[k_peak] < prior[0] and coll[k_peak] < coll[0],
                f"entropy {ent[0]:.2f} -> {ent[k_peak]:.2f} at iteration {k_peak}; prior {prior[0]:.4g} -> "
                f"{prior[k_peak]:.4g}; collision {coll[0]:.4g} -> {coll[k_peak]:.4g}"),
        C.claim("second phase: once safe and smooth the entropy cost falls", ent[-1] < ent[k_peak],
                f"entropy {ent[k_peak]:.2f} -> {ent[-1]:.2f}"),
        C.claim("the total cost decreases at every iteration", bool((np.diff(tot) <= 1e-9 * abs(tot[:-1])).all()),
                f"total {tot[0]:.4g} -> {tot[-1]:.4g}"),
        C.claim("the confidence regions shrink while avoiding obstacles, then grow",
                spread[k_peak] < spread[0] and spread[max(spread)] > spread[k_peak],
                f"mean sqrt(tr Σ_qq) {spread[0]:.3f} -> {spread[k_peak]:.3f} (iteration {k_peak}) -> "
                f"{spread[max(spread)]:.3f} (final)"),
        C.claim("the plan avoids the obstacles (SPEC §4 2-D criterion)", m["success"],
                f"centre sdf min {m['centre_sdf_min']:.2f} m, obstacle cost down {C.pct_down(m['obstacle_cost_drop'])}"),
    ]
    its = snapshot_iterations(result.iterations)
    figs = [convergence_figure(scene, problem, rec, its,
                               f"{SCENE}: GVI-MP convergence, T = {TEMPERATURE:g}, Qc = 0.8 I, Σobs = 0.004 I, "
                               f"ε = 0.7, r = 1.5, Λ0 = {INIT_PRECISION:g} I (black: μ, red: 0.997 regions)",
                               args.out / f"{NAME}.png", args.dpi)]
    fig, axes = plt.subplots(1, 4, figsize=(13, 3.1))
    C.cost_panels(result.history, axes=axes)
    fig.suptitle(f"{SCENE}: decomposed costs (prior and collision carry 1/T; entropy = ½ log det Λ)", fontsize=10)
    figs.append(C.save_figure(fig, args.out / f"{NAME}_costs.png", args.dpi))
    out = {"name": NAME, "scene": SCENE, "pair": PAIR, "temperature": TEMPERATURE, "iterations": result.iterations,
           "seconds": tm.seconds, "history": hist, "entropy_peak_iteration": k_peak,
           "position_spread": spread, "final_costs": C.floats(result.costs), "metrics": m,
           "snapshot_iterations": its, "claims": claims, "figures": figs}
    print(f"{NAME}: {result.iterations} iterations in {tm.seconds:.2f} s; final costs "
          + ", ".join(f"{k} {v:.3f}" for k, v in out["final_costs"].items()))
    print(f"  entropy peaks at iteration {k_peak}; mean sqrt(tr Σ_qq): "
          + ", ".join(f"{k}: {v:.3f}" for k, v in spread.items() if k in its))
    C.print_claims(claims)
    out["json"] = C.write_json(args.out, NAME, out)
    return out


if __name__ == "__main__":
    main()
