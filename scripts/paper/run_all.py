"""Run every paper-reproduction script and write the summary: results.md (the tables) and
results.json (every script's numbers) in the output folder.

    python scripts/paper/run_all.py [--fast] [--out DIR] [--only NAME[,NAME...]]

Order and mapping to the paper's section "experiments":

| script | paper |
|---|---|
| convergence_2d | §V-A convergence and decomposed costs (T = 10) |
| high_temperature | §V-A planning with high temperature (T = 100 re-planning) |
| cluttered | §V-B(a) long-distance plans in a cluttered map |
| narrow_gap | §V-B(b) narrow gap: collision-checking radius, GPMP2 vs GVI-MP |
| exploration | §V-B(c) solution-space exploration from a go-around initialisation |
| cost_table | §V-B(d) go-through vs go-around costs (Tab. narrow_comparison) |
| arm_2link | §V-C 2-link arm convergence and samples |
| wam_desk | §V-C 7-DOF WAM means and samples |
"""
from __future__ import annotations

import argparse
import importlib
import json
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import torch  # noqa: E402

import common as C  # noqa: E402

SCRIPTS = ["convergence_2d", "high_temperature", "cluttered", "narrow_gap", "exploration", "cost_table",
           "arm_2link", "wam_desk"]
SECTIONS = {
    "convergence_2d": "§V-A 2-D point robot: convergence and decomposed costs",
    "high_temperature": "§V-A planning with high temperature",
    "cluttered": "§V-B(a) long-distance planning in a cluttered map",
    "narrow_gap": "§V-B(b) narrow gap and the collision-checking radius",
    "exploration": "§V-B(c) solution-space exploration",
    "cost_table": "§V-B(d) comparing local optima with entropy",
    "arm_2link": "§V-C 2-link arm",
    "wam_desk": "§V-C 7-DOF WAM",
}


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def summary_markdown(results: dict, fast: bool, seconds: float) -> str:
    lines = ["# Reproducing the paper's experiments: results", "",
             "Written by `python scripts/paper/run_all.py" + (" --fast" if fast else "") + "` "
             f"(torch {torch.__version__}, Python {platform.python_version()}, {seconds:.0f} s in all). "
             "Every statement below is checked by the script named in its row; *yes* means our run "
             "reproduces it, **no** means it does not (the numbers say by how much). Rows marked "
             "(check) are robustness checks of ours, not statements of the paper.", "",
             "| experiment | statement | reproduced | numbers |", "|---|---|---|---|"]
    for name in SCRIPTS:
        if name not in results:
            continue
        for c in results[name]["claims"]:
            tag = "" if c.get("paper", True) else " (check)"
            lines.append(f"| {SECTIONS[name]} (`{name}.py`) | {_cell(c['claim'])}{tag} | "
                         f"{'yes' if c['holds'] else '**no**'} | {_cell(c['detail'])} |")
    if "cost_table" in results:
        r = results["cost_table"]
        lines += ["", f"## Go-through vs go-around costs (GVI-MP, r = 1.5, evaluated at T = {r['temperature']:g})", "",
                  "Bold: the lower of our two plans. MP = prior + collision; prior and collision carry 1/T; "
                  "entropy = ½ log det Λ.", "", r["markdown"], "",
                  f"Lower MP cost: **{r['lower_MP']}**; lower total: **{r['lower_total']}**."]
    if "cluttered" in results:
        r = results["cluttered"]
        lines += ["", "## Long-distance plans on multi_obstacle_entropy2 (SPEC §4 2-D criterion)", "",
                  "| pair | start → goal | Hessian | success | centre sdf min (m) | obstacle cost drop | "
                  "sphere clearance (m) | total |", "|---|---|---|---|---:|---:|---:|---:|"]
        for h in ("psd", "stein"):
            for b, m in enumerate(r["metrics"][h]):
                s, g = r["pairs"][b]
                lines.append(f"| {b} | {tuple(s)} → {tuple(g)} | {h} | {'yes' if m['success'] else '**no**'} | "
                             f"{m['centre_sdf_min']:.2f} | {C.pct_down(m['obstacle_cost_drop'])} | "
                             f"{m['sphere_clearance']:.2f} | {r['final_costs'][h][b]['total']:.2f} |")
    for name, title in (("narrow_gap", "Narrow gap, straight-line initialisation"),
                        ("exploration", "Narrow gap, go-around initialisation")):
        if name not in results:
            continue
        r = results[name]
        lines += ["", f"## {title}", "", "| planner | route | centre sdf min (m) | sphere clearance (m) | "
                  "obstacle cost drop | SPEC §4 success |", "|---|---|---:|---:|---:|---|"]
        for key, m in r["plans"].items():
            lines.append(f"| {key} | {m['route']} | {m['centre_sdf_min']:.2f} | {m['sphere_clearance']:.2f} | "
                         f"{C.pct_down(m['obstacle_cost_drop'])} | {'yes' if m['success'] else 'no'} |")
        if name == "exploration":
            xs = r["sweep"]["x_left"]
            lines += ["", "Route from go-around initialisations whose via-points pass at x = "
                      + ", ".join(f"{x:g}" for x in xs) + ":", "",
                      "| planner | " + " | ".join(f"x = {x:g}" for x in xs) + " |", "|---|" + "---|" * len(xs)]
            for key, routes in r["sweep"]["routes"].items():
                lines.append(f"| {key} | " + " | ".join(routes) + " |")
    lines += ["", "## Figures", ""]
    for name in SCRIPTS:
        if name in results:
            lines.append(f"- `{name}.py`: " + ", ".join(f"`{f}`" for f in results[name]["figures"]))
    return "\n".join(lines) + "\n"


def main(argv=None) -> dict:
    torch.set_num_threads(1)
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fast", action="store_true")
    ap.add_argument("--out", default=str(C.DEFAULT_OUT))
    ap.add_argument("--only", default="", help="comma-separated script names (default: all); the other "
                    "scripts' entries of an existing results.json are kept")
    args = ap.parse_args(argv)
    names = [n for n in args.only.split(",") if n] or SCRIPTS
    unknown = set(names) - set(SCRIPTS)
    if unknown:
        ap.error(f"unknown script(s) {sorted(unknown)}; known: {', '.join(SCRIPTS)}")
    sub = (["--fast"] if args.fast else []) + ["--out", args.out]
    results = {}
    for name in SCRIPTS:
        if name not in names:
            continue
        print(f"== {name}")
        t = time.perf_counter()
        results[name] = importlib.import_module(name).main(sub)
        results[name]["wall_seconds"] = time.perf_counter() - t
    out = Path(args.out)
    previous = out / "results.json"
    if args.only and previous.exists():
        # a partial run refreshes its scripts' entries and keeps the others' from the last run
        merged = json.loads(previous.read_text())
        merged.update(C.to_jsonable(results))
        results = {k: merged[k] for k in SCRIPTS if k in merged}
    seconds = sum(r.get("wall_seconds", 0.0) for r in results.values())
    (out / "results.md").write_text(summary_markdown(results, args.fast, seconds))
    (out / "results.json").write_text(json.dumps(C.to_jsonable(results), indent=1) + "\n")
    n = sum(len(r["claims"]) for r in results.values())
    held = sum(c["holds"] for r in results.values() for c in r["claims"])
    print(f"== {held}/{n} statements reproduced; wrote {out / 'results.md'} and {out / 'results.json'} "
          f"({seconds:.0f} s)")
    return results


if __name__ == "__main__":
    main()
