"""Paper §V-B(c), "Plan circumventing a narrow gap showing solution space exploration"
(figure gpmp2_compare_initialization and its footnote).

Scene narrow_gap, settings of narrow_gap.py. Every planner starts from the same coarse
"go-around" path (via-points (−3, −7) → (−10, −4) → (−10, 14) → (3, 18), left of the left box,
resampled at equal arc length, finite-difference velocities):
GVI-MP with r = 1.5 (PSD and the paper's plain "stein" Hessian), GPMP2 with r = 0.5 and, for the
paper's footnote, r = 1.5. GPMP2 is Levenberg–Marquardt from λ0 = 1e-5 (GTSAM's default); the
larger damping λ0 = 1e-2 is run too, because the outcome depends on it.

Route classification: where the mean crosses the middle of the boxes' y-range (|x| < 1: go-through,
|x| > 7: go-around, else in an obstacle). A sweep over the via-points' x (−8.5 … −12) checks that
the outcome does not hinge on one initialisation.

    python scripts/paper/exploration.py [--fast] [--out DIR]
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402

import torch_gvimp as tg  # noqa: E402
import common as C  # noqa: E402
import narrow_gap as D  # noqa: E402

NAME = "exploration"
LEFT_X = -10.0


def go_around_waypoints(x_left: float = LEFT_X):
    return [(-3.0, -7.0), (x_left, -4.0), (x_left, 14.0), (3.0, 18.0)]


def go_around_init(problem, x_left: float = LEFT_X) -> torch.Tensor:
    """(1, N, 4) coarse go-around initialisation passing left of the left box."""
    return C.course_init(problem, go_around_waypoints(x_left))


PLANNERS = {   # key: (label, kind, radius, options)
    "gvi_r1.5": ("GVI-MP, r = 1.5", "gvi", 1.5, dict(hessian="psd")),
    "gvi_r1.5_stein": ("GVI-MP, r = 1.5, stein Hessian", "gvi", 1.5, dict(hessian="stein")),
    "gpmp2_r0.5": ("GPMP2, r = 0.5 (λ0 = 1e-5)", "gpmp2", 0.5, dict(C.GPMP2_KW)),
    "gpmp2_r1.5": ("GPMP2, r = 1.5 (λ0 = 1e-5)", "gpmp2", 1.5, dict(C.GPMP2_KW)),
    "gpmp2_r0.5_lm1e-2": ("GPMP2, r = 0.5 (λ0 = 1e-2)", "gpmp2", 0.5,
                          dict(C.GPMP2_KW, damping=1e-2)),
}


def solve(scene, key, init):
    _, kind, radius, opts = PLANNERS[key]
    p = scene.make_problem(0, robot=tg.PointRobot(2, radius))
    if kind == "gvi":
        res = scene.make_planner(**opts).solve(p, init_mean=init)
    else:
        res = tg.GPMP2(**opts).solve(p, init_mean=init)
    return p, res


def main(argv=None) -> dict:
    args = C.parse_args(argv, __doc__)
    scene = tg.scenes.load(D.SCENE)
    p0 = scene.make_problem(0)
    init = go_around_init(p0)
    plans, S = {}, {}
    for key in PLANNERS:
        with C.Timer() as tm:
            plans[key] = solve(scene, key, init)
        p, res = plans[key]
        m = C.metrics_2d(p, res.mean)[0]
        m.update(route=C.gap_route(res.mean, scene.boxes), seconds=tm.seconds, iterations=res.iterations,
                 costs=C.floats(res.costs))
        S[key] = m
    sweep_x = [-9.0, -11.0] if args.fast else [-8.5, -9.0, -9.5, -10.0, -10.5, -11.0, -12.0]
    sweep = {key: [] for key in PLANNERS}
    for x in sweep_x:
        ini = go_around_init(p0, x)
        for key in PLANNERS:
            sweep[key].append(C.gap_route(solve(scene, key, ini)[1].mean, scene.boxes))

    def count(key, route):
        return f"{sum(r == route for r in sweep[key])}/{len(sweep_x)}"

    claims = [
        C.claim("GVI-MP (r = 1.5) keeps a go-around plan from the go-around initialisation",
                S["gvi_r1.5"]["route"] == "go-around" and S["gvi_r1.5"]["centre_clear"],
                f"{S['gvi_r1.5']['route']}, obstacle cost down {100 * S['gvi_r1.5']['obstacle_cost_drop']:.1f} %, "
                f"sphere clearance {S['gvi_r1.5']['sphere_clearance']:.2f} m; sweep: go-around in "
                f"{count('gvi_r1.5', 'go-around')} (stein: {count('gvi_r1.5_stein', 'go-around')})"),
        C.claim("GPMP2 (r = 0.5) returns to the go-through plan", S["gpmp2_r0.5"]["route"] == "go-through",
                f"{S['gpmp2_r0.5']['route']} with λ0 = 1e-5; sweep: go-through in {count('gpmp2_r0.5', 'go-through')}"),
        C.claim("footnote: GPMP2 with r = 1.5 converges into the narrow gap, in collision",
                S["gpmp2_r1.5"]["route"] == "go-through" and not S["gpmp2_r1.5"]["collision_free"],
                f"{S['gpmp2_r1.5']['route']}, sphere clearance {S['gpmp2_r1.5']['sphere_clearance']:.2f} m; sweep: "
                f"go-through in {count('gpmp2_r1.5', 'go-through')}"),
        C.claim("the same holds for GPMP2 with a larger damping λ0 = 1e-2",
                S["gpmp2_r0.5_lm1e-2"]["route"] == "go-through",
                f"{S['gpmp2_r0.5_lm1e-2']['route']}; sweep: go-through in {count('gpmp2_r0.5_lm1e-2', 'go-through')}",
                paper=False),
    ]
    fig, axes = plt.subplots(2, 2, figsize=(10.5, 12))
    gen = torch.Generator().manual_seed(0)
    for ax, key in zip(axes.flat, ("gvi_r1.5", "gpmp2_r0.5", "gpmp2_r1.5", "gpmp2_r0.5_lm1e-2")):
        p, res = plans[key]
        label, kind, radius, _ = PLANNERS[key]
        m = S[key]
        C.draw_map(ax, scene, (-15, 12), D.YLIM)
        ax.plot(init[0, :, 0], init[0, :, 1], "--o", color="tab:blue", ms=3, lw=1, alpha=0.7,
                label="go-around initialisation")
        if kind == "gvi":
            C.draw_samples(ax, res.sample(6, generator=gen)[0], "tab:orange", alpha=0.6)
            C.draw_gaussian_path(ax, res.mean[0], res.marginal_covariances[0], label="GVI-MP mean, 0.997 regions")
        else:
            C.draw_gaussian_path(ax, res.mean[0], None, color_mean="k", ellipses=False, label="GPMP2 MAP")
        C.draw_spheres(ax, res.mean[0], radius, "k")
        C.draw_endpoints(ax, p.start_state[0], p.goal_state[0])
        ax.set_title(f"{label}\n{m['route']}; obstacle cost −{100 * m['obstacle_cost_drop']:.1f} %, sphere clearance "
                     f"{m['sphere_clearance']:.2f} m", fontsize=9)
        ax.legend(fontsize=7, loc="lower right")
    fig.suptitle(f"{D.SCENE}: the same go-around initialisation for every planner (dotted: radius r at the mean)",
                 fontsize=10)
    figs = [C.save_figure(fig, args.out / f"{NAME}.png", args.dpi)]
    out = {"name": NAME, "scene": D.SCENE, "waypoints": go_around_waypoints(), "plans": S,
           "sweep": {"x_left": sweep_x, "routes": sweep}, "claims": claims, "figures": figs}
    print(f"{NAME}: from the go-around initialisation")
    for key, m in S.items():
        print(f"  {key:18s} {m['route']:11s} centre sdf min {m['centre_sdf_min']:5.2f}  sphere clearance "
              f"{m['sphere_clearance']:5.2f}  obstacle cost down {100 * m['obstacle_cost_drop']:5.1f} %  sweep "
              + " ".join(r.split("-")[1] for r in sweep[key]))
    C.print_claims(claims)
    out["json"] = C.write_json(args.out, NAME, out)
    return out


if __name__ == "__main__":
    main()
