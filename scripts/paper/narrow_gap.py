"""Paper §V-B(b), "Planning through a narrow gap with more flexible collision-checking radius"
(figures gpmp2_comparing_radius and comparison_narrow_gpmp2).

Scene narrow_gap: two 6 × 15 m boxes with a 2 m gap, (−3, −7) → (3, 18), N = 15, Qc = 0.8 I,
Σ_obs = 0.0055 I, ε = 0.6, straight-line initialisation for every planner:
GPMP2 with r = 1.5 and r = 0.5, GVI-MP with r = 1.5 (T = 10 for 6 iterations, then T = 100).

"Goes through" = the mean crosses the boxes' y-range inside the gap and its centre path is clear
(sdf > 0 at the interior support states, SPEC §4); GVI success also needs the obstacle cost at the
mean down ≥ 90 % from the straight line. The strict sphere check (sdf ≥ r) is reported too: no
r = 1.5 sphere fits a 2 m gap, so no go-through plan with r = 1.5 can pass it.

    python scripts/paper/narrow_gap.py [--fast] [--out DIR]
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402

import torch_gvimp as tg  # noqa: E402
import common as C  # noqa: E402

NAME = "narrow_gap"
SCENE = "narrow_gap"
XLIM, YLIM = (-12.0, 12.0), (-10.0, 20.0)


def gap_floor(problem, scene, mean) -> dict:
    """The obstacle cost any centre path through the gap must pay: each support state inside the
    gap is at most half the gap width w/2 from a wall, so h ≥ ε + r − w/2 and ψ ≥ ½ h² / σ_obs.
    Returns the count of the mean's interior states in the gap, that floor, and the largest
    obstacle-cost drop it allows."""
    c, s = scene.boxes
    half_gap = float(torch.minimum((c[:, 0] - s[:, 0] / 2).abs(), (c[:, 0] + s[:, 0] / 2).abs()).min())
    ylo, yhi = float((c[:, 1] - s[:, 1] / 2).min()), float((c[:, 1] + s[:, 1] / 2).max())
    q = mean[0, 1:-1, :2]
    inside = ((q[:, 1] >= ylo) & (q[:, 1] <= yhi) & (q[:, 0].abs() < half_gap)).sum().item()
    r = problem.robot.radius
    h = max(problem.epsilon + r - half_gap, 0.0)
    floor = inside * 0.5 * h * h / problem.sigma_obs
    c0 = float(problem.state_cost(problem.straight_line())["collision"])
    return {"states_in_gap": int(inside), "cost_floor": floor, "straight_line_cost": c0, "max_drop": 1 - floor / c0}


def verdict_text(m) -> str:
    if m["success"]:
        v = "success (SPEC §4)"
    elif m["goes_through"]:
        v = "centre through the gap; cost drop < 90 %"
    else:
        v = f"{m['route']}, fails"
    return v + ("" if m["collision_free"] else "; spheres collide")


def solve_all(scene):
    """The four plans of this experiment (straight-line initialisation)."""
    plans = {}
    for key, r in (("gpmp2_r1.5", 1.5), ("gpmp2_r0.5", 0.5)):
        p = scene.make_problem(0, robot=tg.PointRobot(2, r))
        with C.Timer() as tm:
            res = tg.GPMP2(**C.GPMP2_KW).solve(p)
        plans[key] = (p, res, tm.seconds)
    p = scene.make_problem(0, robot=tg.PointRobot(2, 1.5))
    for key, hess in (("gvi_r1.5", "psd"), ("gvi_r1.5_stein", "stein")):
        with C.Timer() as tm:
            res = scene.make_planner(hessian=hess).solve(p)
        plans[key] = (p, res, tm.seconds)
    return plans


def summarise(scene, plans) -> dict:
    out = {}
    for key, (p, res, sec) in plans.items():
        m = C.metrics_2d(p, res.mean)[0]
        m.update(route=C.gap_route(res.mean, scene.boxes), radius=p.robot.radius, seconds=sec,
                 iterations=res.iterations, costs=C.floats(res.costs))
        m["goes_through"] = m["route"] == "go-through" and m["centre_clear"]
        out[key] = m
    return out


def main(argv=None) -> dict:
    args = C.parse_args(argv, __doc__)
    scene = tg.scenes.load(SCENE)
    plans = solve_all(scene)
    S = summarise(scene, plans)
    floor = gap_floor(plans["gvi_r1.5"][0], scene, plans["gvi_r1.5"][1].mean)
    g15, g05, v15 = S["gpmp2_r1.5"], S["gpmp2_r0.5"], S["gvi_r1.5"]
    claims = [
        C.claim("GPMP2 with r = 1.5 fails (ends in collision)", not g15["success"] and not g15["collision_free"],
                f"{g15['route']}, centre sdf min {g15['centre_sdf_min']:.2f} m (centre path clear: "
                f"{g15['centre_clear']}), spheres {-g15['sphere_clearance']:.2f} m deep, obstacle cost down "
                f"{100 * g15['obstacle_cost_drop']:.1f} %"),
        C.claim("GPMP2 with r = 0.5 goes through the gap", g05["goes_through"],
                f"{g05['route']}, centre sdf min {g05['centre_sdf_min']:.2f} m, sphere clearance "
                f"{g05['sphere_clearance']:.2f} m, obstacle cost down {100 * g05['obstacle_cost_drop']:.1f} %"),
        C.claim("GVI-MP with r = 1.5 goes through the gap (centre path clear)", v15["goes_through"],
                f"{v15['route']}, centre sdf min {v15['centre_sdf_min']:.2f} m"),
        C.claim("GVI-MP with r = 1.5 succeeds by SPEC §4 (centre clear and obstacle cost down ≥ 90 %)", v15["success"],
                f"obstacle cost down {100 * v15['obstacle_cost_drop']:.1f} %; with {floor['states_in_gap']} states in "
                f"the 2 m gap the hinge floor allows at most {100 * floor['max_drop']:.1f} %"),
        C.claim("GVI-MP (r = 1.5) succeeds where GPMP2 (r = 1.5) fails",
                v15["success"] and not g15["success"],
                f"both go through with the centre clear; sphere depth {-v15['sphere_clearance']:.2f} vs "
                f"{-g15['sphere_clearance']:.2f} m, obstacle cost down {100 * v15['obstacle_cost_drop']:.1f} vs "
                f"{100 * g15['obstacle_cost_drop']:.1f} %"),
    ]
    gen = torch.Generator().manual_seed(0)
    fig, axes = plt.subplots(1, 3, figsize=(13, 6.2))
    for ax, key, title in zip(axes, ("gpmp2_r1.5", "gpmp2_r0.5", "gvi_r1.5"),
                              ("GPMP2, r = 1.5", "GPMP2, r = 0.5", "GVI-MP, r = 1.5 (μ, 0.997 regions, 6 samples)")):
        p, res, _ = plans[key]
        m = S[key]
        C.draw_map(ax, scene, XLIM, YLIM)
        line = p.straight_line()[0]
        ax.plot(line[:, 0], line[:, 1], "--", color="0.5", lw=0.8, label="initialisation")
        if key.startswith("gvi"):
            C.draw_samples(ax, res.sample(6, generator=gen)[0], "tab:orange", alpha=0.6)
            C.draw_gaussian_path(ax, res.mean[0], res.marginal_covariances[0], label="mean")
        else:
            C.draw_gaussian_path(ax, res.mean[0], None, color_mean="tab:blue", ellipses=False, label="MAP")
        C.draw_spheres(ax, res.mean[0], p.robot.radius, "tab:blue" if key.startswith("gpmp2") else "k")
        C.draw_endpoints(ax, p.start_state[0], p.goal_state[0])
        verdict = verdict_text(m)
        ax.set_title(f"{title}\n{verdict}\nobstacle cost −{100 * m['obstacle_cost_drop']:.1f} %, "
                     f"sphere clearance {m['sphere_clearance']:.2f} m", fontsize=8.5)
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(f"{SCENE}: N = 15, Qc = 0.8 I, Σobs = 0.0055 I, ε = 0.6, straight-line initialisation; "
                 "dotted circles: collision radius r at the mean", fontsize=9.5)
    figs = [C.save_figure(fig, args.out / f"{NAME}.png", args.dpi)]
    out = {"name": NAME, "scene": SCENE, "plans": S, "gap_floor": floor, "gpmp2": C.GPMP2_KW, "claims": claims,
           "figures": figs}
    print(f"{NAME}:")
    for key, m in S.items():
        print(f"  {key:15s} {m['route']:11s} centre sdf min {m['centre_sdf_min']:5.2f}  sphere clearance "
              f"{m['sphere_clearance']:5.2f}  obstacle cost down {100 * m['obstacle_cost_drop']:5.1f} %  "
              f"({m['iterations']} it., {m['seconds']:.2f} s)")
    print(f"  gap floor: {floor['states_in_gap']} states in the gap -> at most {100 * floor['max_drop']:.1f} % drop")
    C.print_claims(claims)
    out["json"] = C.write_json(args.out, NAME, out)
    return out


if __name__ == "__main__":
    main()
