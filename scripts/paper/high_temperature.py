"""Paper §V-A, "Planning with high temperature" (figure high_T_above_conv): re-plan at T = 100
from the mean of the T = 10 plan of convergence_2d.py (Λ₀ = 10 I again, other settings the same).

    python scripts/paper/high_temperature.py [--fast] [--out DIR]

Writes high_temperature.png (convergence at T = 100), high_temperature_costs.png and
high_temperature.json. Also runs the consecutive schedule of the same experiment inside one solve
(T = 10 for 6 iterations, then T = 100), which the paper says is equivalent.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import matplotlib.pyplot as plt  # noqa: E402

import torch_gvimp as tg  # noqa: E402
import common as C  # noqa: E402
import convergence_2d as A  # noqa: E402

NAME = "high_temperature"
HIGH_T = 100.0


def main(argv=None) -> dict:
    args = C.parse_args(argv, __doc__)
    scene = tg.scenes.load(A.SCENE)
    iterations = 20
    with C.Timer() as tm:
        problem, low = A.plan_low_temperature(scene, iterations)
        rec = C.Recorder()
        rec.start(low.mean, A.INIT_PRECISION)
        planner = scene.make_planner(temperature=HIGH_T, high_temperature=None, iterations=iterations,
                                     init_precision=A.INIT_PRECISION, callback=rec)
        high = planner.solve(problem, init_mean=low.mean)
        # the same two phases inside one solve: 6 iterations at T = 10, then T = 100
        sched = scene.make_planner(temperature=A.TEMPERATURE, high_temperature=HIGH_T, low_temp_iterations=6,
                                   iterations=iterations + 6, init_precision=A.INIT_PRECISION).solve(problem)
    s_low, s_high, s_sched = (A.position_spread(r.marginal_covariances) for r in (low, high, sched))
    m_low, m_high, m_sched = (C.metrics_2d(problem, r.mean)[0] for r in (low, high, sched))
    e_low, e_high = float(low.costs["entropy"]), float(high.costs["entropy"])
    claims = [
        C.claim("re-planning at T = 100 spreads the distribution (wider 0.997 regions than at T = 10)",
                s_high > 1.5 * s_low,
                f"mean sqrt(tr Σ_qq) {s_low:.3f} (T = 10) -> {s_high:.3f} (T = 100); entropy cost "
                f"½ log det Λ {e_low:.2f} -> {e_high:.2f}"),
        C.claim("the high-temperature plan stays feasible (SPEC §4 2-D criterion)", m_high["success"],
                f"centre sdf min {m_high['centre_sdf_min']:.2f} m, obstacle cost down "
                f"{100 * m_high['obstacle_cost_drop']:.1f} %"),
        C.claim("the consecutive schedule (T = 10 then T = 100 in one solve) gives a feasible, equally wide plan",
                m_sched["success"] and s_sched > 1.5 * s_low,
                f"mean sqrt(tr Σ_qq) {s_sched:.3f}, obstacle cost down {100 * m_sched['obstacle_cost_drop']:.1f} %"),
    ]
    its = A.snapshot_iterations(high.iterations)
    figs = [A.convergence_figure(scene, problem, rec, its,
                                 f"{A.SCENE}: re-planning at T = {HIGH_T:g} from the T = {A.TEMPERATURE:g} mean "
                                 f"(Λ0 = {A.INIT_PRECISION:g} I; black: μ, red: 0.997 regions)",
                                 args.out / f"{NAME}.png", args.dpi)]
    fig, axes = plt.subplots(1, 4, figsize=(13, 3.1))
    C.cost_panels(high.history, axes=axes)
    fig.suptitle(f"{A.SCENE}: costs while re-planning at T = {HIGH_T:g} (prior and collision carry 1/T)", fontsize=10)
    figs.append(C.save_figure(fig, args.out / f"{NAME}_costs.png", args.dpi))
    out = {"name": NAME, "scene": A.SCENE, "pair": A.PAIR, "temperature": HIGH_T, "iterations": high.iterations,
           "seconds": tm.seconds, "history": C.history_lists(high.history),
           "position_spread": {"low_T": s_low, "high_T": s_high, "schedule": s_sched},
           "final_costs": {"low_T": C.floats(low.costs), "high_T": C.floats(high.costs),
                           "schedule": C.floats(sched.costs)},
           "metrics": {"low_T": m_low, "high_T": m_high, "schedule": m_sched},
           "snapshot_iterations": its, "claims": claims, "figures": figs}
    print(f"{NAME}: T = {HIGH_T:g} re-plan, {high.iterations} iterations ({tm.seconds:.2f} s for all three solves)")
    print(f"  mean sqrt(tr Σ_qq): T=10 {s_low:.3f}, T=100 {s_high:.3f}, schedule {s_sched:.3f}")
    C.print_claims(claims)
    out["json"] = C.write_json(args.out, NAME, out)
    return out


if __name__ == "__main__":
    main()
