"""Paper §V-B(d), "Comparing locally minimum solutions leveraging entropy" (figure
comparison_narrow and table narrow_comparison).

The two GVI-MP plans of the narrow_gap scene with r = 1.5: the go-through plan (straight-line
initialisation, as in narrow_gap.py) and the go-around plan (the go-around initialisation of
exploration.py). Both final distributions are evaluated with ``tg.objective`` at the same
temperature, the planner's final T = 100 (GaussHermite(6)): prior and collision carry 1/T,
MP = prior + collision, entropy = ½ log det Λ, total = MP + entropy. The same distributions are
also evaluated at T = 10 to show how the ranking depends on the temperature.

    python scripts/paper/cost_table.py [--fast] [--out DIR]
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402

import torch_gvimp as tg  # noqa: E402
import common as C  # noqa: E402
import exploration as E  # noqa: E402
import narrow_gap as D  # noqa: E402

NAME = "cost_table"
EVAL_T = 100.0
#: Tab. narrow_comparison of the paper (Left = go-through, Right = go-around).
PAPER = {"go-through": dict(prior=34.4583, collision=9.1584, MP=43.6168, entropy=44.1752, total=87.7920),
         "go-around": dict(prior=42.9730, collision=2.0464, MP=45.0193, entropy=39.9193, total=84.9387)}
COLUMNS = ("prior", "collision", "MP", "entropy", "total")


def evaluate_plan(problem, result, temperature) -> dict:
    parts = tg.objective(problem, result.mean, result.precision, temperature=temperature,
                         quadrature=tg.GaussHermite(degree=6))
    c = C.floats(parts)
    c["MP"] = c["prior"] + c["collision"]
    return c


def markdown_table(rows: dict, paper: dict | None = None) -> str:
    lines = ["| plan | " + " | ".join(COLUMNS) + " |", "|---|" + "---:|" * len(COLUMNS)]
    best = {k: min(rows, key=lambda r: rows[r][k]) for k in COLUMNS}
    for name, c in rows.items():
        cells = [f"**{c[k]:.4f}**" if best[k] == name else f"{c[k]:.4f}" for k in COLUMNS]
        lines.append(f"| {name} (ours) | " + " | ".join(cells) + " |")
    for name, c in (paper or {}).items():
        lines.append(f"| {name} (paper) | " + " | ".join(f"{c[k]:.4f}" for k in COLUMNS) + " |")
    return "\n".join(lines)


def main(argv=None) -> dict:
    args = C.parse_args(argv, __doc__)
    scene = tg.scenes.load(D.SCENE)
    problem = scene.make_problem(0, robot=tg.PointRobot(2, 1.5))
    planner = scene.make_planner()
    with C.Timer() as tm:
        plans = {"go-through": planner.solve(problem),
                 "go-around": planner.solve(problem, init_mean=E.go_around_init(problem))}
    routes = {k: C.gap_route(r.mean, scene.boxes) for k, r in plans.items()}
    rows = {k: evaluate_plan(problem, r, EVAL_T) for k, r in plans.items()}
    rows_T10 = {k: evaluate_plan(problem, r, 10.0) for k, r in plans.items()}
    metrics = {k: C.metrics_2d(problem, r.mean)[0] for k, r in plans.items()}
    thr, aro = rows["go-through"], rows["go-around"]
    lower_mp = min(rows, key=lambda k: rows[k]["MP"])
    lower_total = min(rows, key=lambda k: rows[k]["total"])
    claims = [
        C.claim("the two initialisations give the two plans (go-through and go-around)",
                routes == {"go-through": "go-through", "go-around": "go-around"}, f"routes {routes}"),
        C.claim("the go-through plan has the lower prior and the lower MP cost", thr["prior"] < aro["prior"]
                and thr["MP"] < aro["MP"], f"prior {thr['prior']:.2f} vs {aro['prior']:.2f}; MP {thr['MP']:.2f} vs "
                f"{aro['MP']:.2f}"),
        C.claim("the go-around plan has far lower collision and entropy costs",
                aro["collision"] < 0.5 * thr["collision"] and aro["entropy"] < thr["entropy"],
                f"collision {aro['collision']:.2f} vs {thr['collision']:.2f}; entropy {aro['entropy']:.2f} vs "
                f"{thr['entropy']:.2f}"),
        C.claim(f"entropy reorders the totals at T = {EVAL_T:g}: the go-around plan has the lower total",
                lower_mp == "go-through" and lower_total == "go-around",
                f"total {thr['total']:.2f} (go-through) vs {aro['total']:.2f} (go-around)"),
        C.claim("the reordering also holds at T = 10 (same distributions, MP weighted 10×)",
                min(rows_T10, key=lambda k: rows_T10[k]["total"]) == "go-around",
                f"total at T = 10: {rows_T10['go-through']['total']:.2f} (go-through) vs "
                f"{rows_T10['go-around']['total']:.2f} (go-around)", paper=False),
    ]
    table = markdown_table(rows, PAPER)
    gen = torch.Generator().manual_seed(0)
    fig, axes = plt.subplots(1, 2, figsize=(10.5, 6.4))
    for ax, (name, res) in zip(axes, plans.items()):
        c = rows[name]
        C.draw_map(ax, scene, (-15, 12), D.YLIM)
        C.draw_samples(ax, res.sample(6, generator=gen)[0], "tab:orange", alpha=0.6)
        C.draw_gaussian_path(ax, res.mean[0], res.marginal_covariances[0])
        C.draw_endpoints(ax, problem.start_state[0], problem.goal_state[0])
        ax.set_title(f"{name}: prior {c['prior']:.2f}, collision {c['collision']:.2f}, MP {c['MP']:.2f}\n"
                     f"entropy {c['entropy']:.2f}, total {c['total']:.2f}"
                     + ("  (lowest total)" if name == lower_total else ""), fontsize=9)
    fig.suptitle(f"{D.SCENE}, GVI-MP r = 1.5: two local optima evaluated at T = {EVAL_T:g} "
                 "(μ, 0.997 regions, 6 samples)", fontsize=10)
    figs = [C.save_figure(fig, args.out / f"{NAME}.png", args.dpi)]
    out = {"name": NAME, "scene": D.SCENE, "temperature": EVAL_T, "seconds": tm.seconds, "routes": routes,
           "costs": rows, "costs_T10": rows_T10, "paper": PAPER, "metrics": metrics, "lower_MP": lower_mp,
           "lower_total": lower_total, "markdown": table, "claims": claims, "figures": figs}
    print(f"{NAME}: costs at T = {EVAL_T:g} (bold: lower)")
    print(table)
    print(f"  lower MP cost: {lower_mp}; lower total: {lower_total}")
    C.print_claims(claims)
    out["json"] = C.write_json(args.out, NAME, out)
    return out


if __name__ == "__main__":
    main()
