"""Paper §V-C, "2-link arm model" (figures arm_map2_iterations and 2d_arm_samples).

Scene one_obstacle: the planar 2-link arm (two 0.5 m links, spheres of radius 0.05), one box,
q (0, 0) → (π/2, 0), N = 50, total time 8, Qc = I, Σ_obs = 0.01 I, ε = 0.035, Λ₀ = 20 I,
T = 1 for 10 iterations then T = 10 (20 in all). As in the paper, the arm has no joint limits
(joint_limits=None): the shipped URDF's ±π limit blocks the fold of joint 2 past −π that the
paper's plan makes, and with Σ_obs = 0.01 the optimum at T = 10 then sits a few cm inside the box.

Convergence: the arm at every 7th support state of the mean after selected iterations.
Samples: the mean configurations (solid) and configurations sampled from the final q (faint);
"in less cluttered areas samples distribute wider" is checked with the rank correlation between a
state's clearance and its joint-space spread relative to the obstacle-free spread (as in
cluttered.py).

    python scripts/paper/arm_2link.py [--fast] [--out DIR]
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402
from scipy.stats import spearmanr  # noqa: E402

import torch_gvimp as tg  # noqa: E402
from torch_gvimp import plot  # noqa: E402
import cluttered as K  # noqa: E402
import common as C  # noqa: E402

NAME = "arm_2link"
SCENE = "one_obstacle"
LIM = (-0.55, 1.3)
STRIDE = 7


def draw_arm_states(ax, robot, q, cmap="viridis", alpha=0.9, lw=1.6):
    """The arm at configurations q (K, 2), coloured from light (first) to dark (last)."""
    cm = plt.get_cmap(cmap)
    for i, qi in enumerate(q):
        plot.plot_arm_2d(robot, qi[None], ax=ax, color=cm(0.9 - 0.8 * i / max(len(q) - 1, 1)), alpha=alpha, lw=lw)


def tip_path(robot, q):
    with torch.no_grad():
        return robot.sphere_centers(q.double())[..., -1, :2].numpy()


def setup_axes(ax, scene):
    plot.plot_sdf(scene.sdf, ax=ax, boxes=scene.boxes)
    ax.set_xlim(*LIM)
    ax.set_ylim(*LIM)
    ax.tick_params(labelsize=7)


def main(argv=None) -> dict:
    args = C.parse_args(argv, __doc__)
    scene = tg.scenes.load(SCENE)
    problem = scene.make_problem(0, joint_limits=None)        # the paper's arm has no joint limits
    robot = problem.robot
    rec = C.Recorder()
    planner = scene.make_planner(callback=rec)
    rec.start(problem.straight_line(), planner.init_precision)
    with C.Timer() as tm:
        res = planner.solve(problem)
    n_samples = 100 if args.fast else 400
    xs = res.sample(n_samples, generator=torch.Generator().manual_seed(0))             # (1, k, N, 4)
    q_s = xs[0, :, 1:-1, :2]
    with torch.no_grad():
        c_s = problem.obstacle.clearance(q_s)                                        # (k, N−2)
        c_mean = problem.obstacle.clearance(res.mean[:, 1:-1, :2])[0]
        c_line = problem.clearance(problem.straight_line())
    spread = res.marginal_covariances[..., :2, :2].diagonal(dim1=-2, dim2=-1).sum(-1).sqrt()
    ratio = (spread / K.free_spread(problem, res.temperature))[0, 1:-1]
    sp = spearmanr(c_mean.numpy(), ratio.numpy())
    drop = float(C.obstacle_drop(problem, res.mean)[0])
    state_free = float((c_s >= 0).double().mean())
    traj_free = float((c_s.amin(-1) >= 0).double().mean())
    claims = [
        C.claim("the final mean avoids the box (every sphere of every support state clear)",
                bool(res.collision_free[0]), f"clearance {float(res.clearance[0]):.3f} m (straight line "
                f"{float(c_line[0]):.3f} m), obstacle cost down {100 * drop:.1f} %"),
        C.claim("samples spread wider in free space and less near the obstacle",
                sp.statistic > 0 and sp.pvalue < 0.05,
                f"Spearman ρ(clearance, spread / obstacle-free spread) = {sp.statistic:.2f}, p = {sp.pvalue:.1e} over "
                f"{len(ratio)} states"),
    ]
    # convergence figure
    shown = (0, 2) if args.fast else (0, 1, 2, 5, 10)
    its = sorted({i for i in shown if i < res.iterations} | {res.iterations})
    fig, axes = plt.subplots(2, 3, figsize=(11, 8.2)) if len(its) > 3 else plt.subplots(1, 3, figsize=(11, 4.2))
    for ax, it in zip(axes.flat, its):
        mean = rec.states[it][0][0]
        setup_axes(ax, scene)
        q = mean[::STRIDE, :2]
        draw_arm_states(ax, robot, torch.cat([q, mean[-1:, :2]]))
        tp = tip_path(robot, mean[:, :2])
        ax.plot(tp[:, 0], tp[:, 1], "-", color="tab:red", lw=0.8, alpha=0.8)
        T = float(res.history["temperature"][min(it, res.iterations), 0])
        ax.set_title(f"iteration {it}" + (" (initialisation)" if it == 0 else f", T = {T:g}"), fontsize=9)
    for ax in list(axes.flat)[len(its):]:
        ax.axis("off")
    fig.suptitle(f"{SCENE}: 2-link arm convergence (every {STRIDE}th support state of the mean, light → dark; "
                 "red: end-effector path)", fontsize=10)
    figs = [C.save_figure(fig, args.out / f"{NAME}.png", args.dpi)]
    # samples figure
    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    setup_axes(ax, scene)
    idx = list(range(STRIDE, problem.n_states - 1, STRIDE))
    per_state = 3 if args.fast else 12
    for i in idx:
        plot.plot_arm_2d(robot, xs[0, :per_state, i, :2], ax=ax, color="tab:blue", alpha=0.12, lw=1.2)
    plot.plot_arm_2d(robot, res.mean[0, idx, :2], ax=ax, color="tab:blue", alpha=1.0, lw=2.2)
    plot.plot_arm_2d(robot, res.mean[0, :1, :2], ax=ax, color="tab:red", lw=2.4)
    plot.plot_arm_2d(robot, res.mean[0, -1:, :2], ax=ax, color="tab:green", lw=2.4)
    ax.set_title(f"{SCENE}: start (red), goal (green), means of every {STRIDE}th support state (blue)\n"
                 f"and {per_state} samples of each (faint); {100 * state_free:.0f} % of sampled states collision free",
                 fontsize=9)
    figs.append(C.save_figure(fig, args.out / f"{NAME}_samples.png", args.dpi))
    fig, axes = plt.subplots(1, 4, figsize=(13, 3.1))
    C.cost_panels(res.history, axes=axes)
    fig.suptitle(f"{SCENE}: cost parts per iteration (dashed: T = 1 → 10)", fontsize=10)
    figs.append(C.save_figure(fig, args.out / f"{NAME}_costs.png", args.dpi))
    out = {"name": NAME, "scene": SCENE, "iterations": res.iterations, "seconds": tm.seconds,
           "final_costs": C.floats(res.costs), "clearance": float(res.clearance[0]), "obstacle_cost_drop": drop,
           "history": C.history_lists(res.history), "samples": n_samples,
           "sampled_states_collision_free": state_free, "sampled_trajectories_collision_free": traj_free,
           "spread_clearance_spearman": {"rho": float(sp.statistic), "p": float(sp.pvalue)},
           "claims": claims, "figures": figs}
    print(f"{NAME}: {res.iterations} iterations in {tm.seconds:.2f} s; clearance {out['clearance']:.3f} m; "
          f"{100 * state_free:.1f} % of sampled states and {100 * traj_free:.1f} % of sampled trajectories "
          "collision free")
    C.print_claims(claims)
    out["json"] = C.write_json(args.out, NAME, out)
    return out


if __name__ == "__main__":
    main()
