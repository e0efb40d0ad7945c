"""Paper §V-C, "7-DOF WAM arm model" (figures wam_mean and wam_samples).

Scene wam_desk: the Barrett WAM (16 spheres) at a desk with a shelf, N = 25, total time 4,
Qc = 0.8 I, Σ_obs = 2e-4 I, ε = 0.15, Λ₀ = 20 I, T = 10 for 20 iterations then T = 100
(30 in all, step 0.35), 14-node degree-3 spherical cubature (SPEC §5; the authors' Σ_obs = 0.0035
is too weak with SPEC's ½ hᵀΣ⁻¹h weighting).

    python scripts/paper/wam_desk.py [--fast] [--out DIR]

Writes wam_desk_mean.png (the arm's spheres at every support state of the mean, coloured from
start to goal), wam_desk_samples.png (the mean and configurations sampled from q at every 3rd
support state) and wam_desk.json.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402

import torch_gvimp as tg  # noqa: E402
from torch_gvimp import plot  # noqa: E402
import common as C  # noqa: E402

NAME = "wam_desk"
SCENE = "wam_desk"
VIEWS = ((25, -60), (20, 30))     # (elevation, azimuth) of the two panels
LIMITS = ((-0.7, 1.35), (-0.9, 1.15), (-1.05, 1.3))   # the arm's reach, the whole desk and shelf


def arm_figure(robot, q, boxes, title, dpi, path, samples=None):
    fig = plt.figure(figsize=(12, 6.6))
    for k, (elev, azim) in enumerate(VIEWS):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        plot.plot_arm_3d(robot, q, boxes=boxes, ax=ax, sample_configurations=samples, elev=elev, azim=azim)
        ax.set_xlim(*LIMITS[0])
        ax.set_ylim(*LIMITS[1])
        ax.set_zlim(*LIMITS[2])
        ax.set_box_aspect([hi - lo for lo, hi in LIMITS], zoom=0.95)
        ax.tick_params(labelsize=6)
        ax.set_title(f"view elev {elev}°, azim {azim}°", fontsize=8)
    fig.suptitle(title, fontsize=10)
    return C.save_figure(fig, path, dpi)


def main(argv=None) -> dict:
    args = C.parse_args(argv, __doc__)
    with C.Timer() as t_load:
        scene = tg.scenes.load(SCENE)
    problem = scene.make_problem(0)
    robot = problem.robot
    planner = scene.make_planner()
    with C.Timer() as tm:
        res = planner.solve(problem)
    n = problem.dof
    n_samples = 50 if args.fast else 200
    xs = res.sample(n_samples, generator=torch.Generator().manual_seed(0))[0]         # (k, N, D)
    with torch.no_grad():
        c_s = problem.obstacle.clearance(xs[:, 1:-1, :n])                              # (k, N−2)
    drop = float(C.obstacle_drop(problem, res.mean)[0])
    clearance = float(res.clearance[0])
    line_clearance = float(problem.clearance(problem.straight_line())[0])
    state_free = float((c_s >= 0).double().mean())
    traj_free = float((c_s.amin(-1) >= 0).double().mean())
    claims = [
        C.claim("the WAM plan's mean is collision free (every sphere at every support state)",
                bool(res.collision_free[0]), f"clearance {clearance:.3f} m (straight line {line_clearance:.3f} m), "
                f"obstacle cost down {100 * drop:.2f} %"),
    ]
    q = res.mean[0, :, :n].detach()
    figs = [arm_figure(robot, q, scene.boxes, f"{SCENE}: mean configurations of the {problem.n_states} support states "
                       f"(start → goal: dark → light), clearance {clearance:.3f} m", args.dpi,
                       args.out / f"{NAME}_mean.png")]
    every = 3
    qs = xs[:8 if args.fast else 12, ::every, :n].reshape(-1, n)
    figs.append(arm_figure(robot, q[::every], scene.boxes,
                           f"{SCENE}: means (solid) and samples (faint) of every {every}rd support state\n"
                           f"{100 * state_free:.1f} % of the sampled support states collision free "
                           f"({n_samples} trajectories sampled from q)",
                           args.dpi, args.out / f"{NAME}_samples.png", samples=qs))
    out = {"name": NAME, "scene": SCENE, "iterations": res.iterations, "seconds": tm.seconds,
           "scene_load_seconds": t_load.seconds, "final_costs": C.floats(res.costs), "clearance": clearance,
           "straight_line_clearance": line_clearance, "obstacle_cost_drop": drop, "samples": n_samples,
           "sampled_states_collision_free": state_free, "sampled_trajectories_collision_free": traj_free,
           "history": C.history_lists(res.history), "claims": claims, "figures": figs}
    print(f"{NAME}: {res.iterations} iterations in {tm.seconds:.2f} s (scene load {t_load.seconds:.1f} s); "
          f"clearance {clearance:.3f} m; {100 * state_free:.1f} % of sampled states, {100 * traj_free:.1f} % of "
          "sampled trajectories collision free")
    C.print_claims(claims)
    out["json"] = C.write_json(args.out, NAME, out)
    return out


if __name__ == "__main__":
    main()
