"""Paper §V-B(a), "Long distance planning in cluttered environments" (figure planning_cluttered).

Scene multi_obstacle_entropy2, its four start/goal pairs, N = 15, Qc = 0.8 I, Σ_obs = 0.0035 I,
ε = 0.7, r = 1.5, Λ₀ = 20 I, 6 iterations at T = 10 then T = 100 (15 in all, step 0.45,
10 backtracks: the authors' settings). Run twice: with the PSD obstacle Hessian (the library's
default) and with the paper's plain quadrature ("stein") Hessian.

Success per SPEC §4's 2-D criterion: centre sdf > 0 at the interior support states and the
obstacle cost at the mean down ≥ 90 % from the straight line.

"Covariances shrink in the narrow areas and stretch in the safe zones" is checked with the ratio
of each support state's position spread to the spread the same planner reaches without obstacles
(Σ_free = T·P⁻¹ of the prior precision P: removes the GP bridge's own bulge in the middle), and
its rank correlation with the state's clearance.

    python scripts/paper/cluttered.py [--fast] [--out DIR]
"""
from __future__ import annotations

import sys
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402
from scipy.stats import spearmanr  # noqa: E402

import torch_gvimp as tg  # noqa: E402
import common as C  # noqa: E402

NAME = "cluttered"
SCENE = "multi_obstacle_entropy2"
COLORS = ["tab:blue", "tab:orange", "tab:purple", "tab:brown"]


def batched_problem(scene):
    starts = torch.tensor([s for s, _ in scene.pairs], dtype=torch.float64)
    goals = torch.tensor([g for _, g in scene.pairs], dtype=torch.float64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # goal (−10, 16) is closer than r = 1.5 to a box (SPEC §4)
        return tg.Problem(scene.make_robot(), scene.sdf, starts, goals, **scene.problem)


def free_spread(problem, temperature: float) -> torch.Tensor:
    """(B, N) sqrt(tr Σ_qq) of the obstacle-free optimum Σ = T·P⁻¹."""
    d, lo = problem.prior_precision(problem.batch_size)
    cov = tg.BlockTridiag(d / temperature, lo / temperature).factor().selected_inverse()[0]
    return cov[..., :2, :2].diagonal(dim1=-2, dim2=-1).sum(-1).sqrt()


def main(argv=None) -> dict:
    args = C.parse_args(argv, __doc__)
    scene = tg.scenes.load(SCENE)
    problem = batched_problem(scene)
    results, metrics, times = {}, {}, {}
    for hess in ("psd", "stein"):
        with C.Timer() as tm:
            results[hess] = scene.make_planner(hessian=hess).solve(problem)
        times[hess] = tm.seconds
        metrics[hess] = C.metrics_2d(problem, results[hess].mean)
    r = results["psd"]
    spread = r.marginal_covariances[..., :2, :2].diagonal(dim1=-2, dim2=-1).sum(-1).sqrt()       # (B, N)
    ratio = (spread / free_spread(problem, r.temperature))[:, 1:-1].flatten()
    clearance = C.centre_sdf(problem, r.mean).flatten()
    sp = spearmanr(clearance.numpy(), ratio.numpy())
    rho, pval = float(sp.statistic), float(sp.pvalue)
    n_psd = sum(m["success"] for m in metrics["psd"])
    n_stein = sum(m["success"] for m in metrics["stein"])
    drops = [m["obstacle_cost_drop"] for m in metrics["psd"]]
    claims = [
        C.claim("all four long-distance plans succeed (PSD Hessian)", n_psd == 4,
                f"{n_psd}/4; obstacle cost down " + ", ".join(C.pct_down(d) for d in drops)),
        C.claim("all four long-distance plans succeed with the paper's plain (stein) Hessian", n_stein == 4,
                f"{n_stein}/4; failing pairs: "
                + (", ".join(str(i) for i, m in enumerate(metrics["stein"]) if not m["success"]) or "none")),
        C.claim("covariances shrink near obstacles and stretch in free space (relative to the obstacle-free spread)",
                rho > 0 and pval < 0.05, f"weak: Spearman ρ(clearance, spread / obstacle-free spread) = {rho:.2f}, "
                f"p = {pval:.3f} over {len(ratio)} interior states"),
    ]
    figs = []
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.4))
    gen = torch.Generator().manual_seed(0)
    for ax, hess in zip(axes, ("psd", "stein")):
        res = results[hess]
        C.draw_map(ax, scene)
        xs = res.sample(4, generator=gen)
        for b, col in enumerate(COLORS):
            m = metrics[hess][b]
            C.draw_samples(ax, xs[b], col)
            C.draw_gaussian_path(ax, res.mean[b], res.marginal_covariances[b], color_mean=col, color_ellipse=col,
                                 label=f"pair {b}: {'success' if m['success'] else 'FAIL'} (obstacle cost "
                                       f"−{C.pct_down(m['obstacle_cost_drop'])}, "
                                       f"centre sdf ≥ {m['centre_sdf_min']:.2f})")
            C.draw_endpoints(ax, problem.start_state[b], problem.goal_state[b], ms=6)
        n_ok = sum(m["success"] for m in metrics[hess])
        ax.set_title(f"hessian='{hess}'{' (default)' if hess == 'psd' else ' (paper)'}: {n_ok}/4 succeed; "
                     f"μ, 0.997 regions, 4 samples each", fontsize=9)
        ax.legend(fontsize=7, loc="lower left", framealpha=0.85)
    fig.suptitle(f"{SCENE}: N = 15, Qc = 0.8 I, Σobs = 0.0035 I, ε = 0.7, r = 1.5, T = 10 (6 it.) then 100 (9 it.)",
                 fontsize=10)
    figs.append(C.save_figure(fig, args.out / f"{NAME}.png", args.dpi))
    out = {"name": NAME, "scene": SCENE, "pairs": scene.pairs, "seconds": times,
           "metrics": metrics, "final_costs": {h: [C.floats(results[h].costs, b) for b in range(4)] for h in results},
           "spread_clearance_spearman": {"rho": rho, "p": pval}, "claims": claims, "figures": figs}
    print(f"{NAME}: four pairs, psd {times['psd']:.2f} s, stein {times['stein']:.2f} s")
    for h in ("psd", "stein"):
        for b, m in enumerate(metrics[h]):
            print(f"  {h:5s} pair {b}: success {m['success']}, centre sdf min {m['centre_sdf_min']:.2f}, obstacle cost "
                  f"down {C.pct_down(m['obstacle_cost_drop'])}, sphere clearance {m['sphere_clearance']:.2f}, "
                  f"total {float(results[h].costs['total'][b]):.2f}")
    C.print_claims(claims)
    out["json"] = C.write_json(args.out, NAME, out)
    return out


if __name__ == "__main__":
    main()
