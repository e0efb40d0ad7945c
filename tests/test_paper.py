"""The paper-reproduction scripts (scripts/paper/): each runs in its fast mode, writes its figures
and its JSON, and its key numbers are the ones docs/paper.md reports.

All eight scripts run once (through run_all.main, in-process) into a temporary folder; the tests
below read what they returned and wrote. Where our implementation does not reproduce a statement
of the paper, the test asserts what is true (and docs/paper.md says so).
"""
import importlib
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scripts" / "paper"
sys.path.insert(0, str(PAPER))

import common as C  # noqa: E402

SCRIPTS = ["convergence_2d", "high_temperature", "cluttered", "narrow_gap", "exploration", "cost_table",
           "arm_2link", "wam_desk"]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    threads = torch.get_num_threads()
    try:
        results = importlib.import_module("run_all").main(["--fast", "--out", str(out)])
    finally:
        torch.set_num_threads(threads)
    return out, results


def claims_of(result) -> dict:
    return {c["claim"]: c["holds"] for c in result["claims"]}


# ----------------------------------------------------------------------- helpers (no solves)
def test_course_init_resamples_the_waypoints_at_equal_arc_length():
    import torch_gvimp as tg
    p = tg.scenes.load("narrow_gap").make_problem(0)
    wp = [(-3.0, -7.0), (-10.0, -4.0), (-10.0, 14.0), (3.0, 18.0)]
    x = C.course_init(p, wp)
    assert x.shape == (1, p.n_states, 4)
    q = x[0, :, :2]
    assert torch.allclose(q[0], torch.tensor(wp[0], dtype=q.dtype))
    assert torch.allclose(q[-1], torch.tensor(wp[-1], dtype=q.dtype))
    total = sum(math.dist(a, b) for a, b in zip(wp, wp[1:]))
    # consecutive states are the same arc length apart (chords are shorter only across a corner)
    chords = (q[1:] - q[:-1]).norm(dim=-1)
    assert float(chords.max()) == pytest.approx(total / (p.n_states - 1), rel=1e-9)
    assert float(chords.min()) > 0.6 * total / (p.n_states - 1)
    # velocities are the finite differences of the positions
    assert torch.allclose(x[0, 1:-1, 2:], (q[2:] - q[:-2]) / (2 * p.dt))


def test_gap_route_classifies_by_the_crossing_of_the_boxes_middle():
    import torch_gvimp as tg
    scene = tg.scenes.load("narrow_gap")                        # gap |x| < 1, boxes out to |x| = 7
    y = torch.linspace(-7, 18, 15, dtype=torch.float64)

    def path(x):
        return torch.stack([torch.as_tensor(x, dtype=torch.float64).expand(15), y], -1)[None]

    assert C.gap_route(path(0.3), scene.boxes) == "go-through"
    assert C.gap_route(path(-9.0), scene.boxes) == "go-around"
    assert C.gap_route(path(8.0), scene.boxes) == "go-around"
    assert C.gap_route(path(-4.0), scene.boxes) == "in-obstacle"
    assert C.crossing_x(path(torch.linspace(-3, 3, 15, dtype=torch.float64)), 5.0) == pytest.approx(-3 + 6 * 12 / 25)


def test_png_ok_rejects_blank_and_tiny_images(tmp_path):
    import matplotlib.pyplot as plt
    fig = plt.figure(figsize=(3, 3))
    blank = tmp_path / "blank.png"
    fig.savefig(blank, dpi=80)
    ax = fig.add_subplot()
    ax.imshow(torch.rand(32, 32).numpy())
    ax.plot([0, 31], [0, 31], "r-")
    good = tmp_path / "good.png"
    fig.savefig(good, dpi=80)
    tiny = tmp_path / "tiny.png"
    fig.savefig(tiny, dpi=10)
    plt.close(fig)
    assert not C.png_ok(blank) and not C.png_ok(tiny) and C.png_ok(good)


def test_metrics_2d_of_the_straight_line():
    import torch_gvimp as tg
    p = tg.scenes.load("narrow_gap").make_problem(0, robot=tg.PointRobot(2, 1.5))
    m = C.metrics_2d(p, p.straight_line())[0]
    assert m["obstacle_cost_drop"] == pytest.approx(0.0, abs=1e-12)
    assert not m["centre_clear"] and not m["success"] and not m["collision_free"]


# ------------------------------------------------------------------------------- the run
def test_every_script_writes_its_figures_and_json(run):
    out, results = run
    assert list(results) == SCRIPTS
    for name, r in results.items():
        assert r["figures"], name
        for f in r["figures"]:
            path = out / f
            assert path.exists(), path
            assert os.path.getsize(path) < C.MAX_PNG_BYTES
            assert C.png_ok(path), f"{path} looks blank"
        data = json.loads((out / f"{name}.json").read_text())
        assert data["claims"] == json.loads(json.dumps(C.to_jsonable(r["claims"])))


def test_results_md_and_json(run):
    out, results = run
    md = (out / "results.md").read_text()
    assert "| experiment | statement | reproduced | numbers |" in md
    assert "| plan | prior | collision | MP | entropy | total |" in md
    n_claims = sum(len(r["claims"]) for r in results.values())
    table = md.split("| experiment | statement | reproduced | numbers |")[1].split("\n\n")[0]
    rows = [line for line in table.splitlines() if line.startswith("| §")]
    assert len(rows) == n_claims
    held = sum(c["holds"] for r in results.values() for c in r["claims"])
    assert sum("| yes |" in line for line in rows) == held
    assert set(json.loads((out / "results.json").read_text())) == set(SCRIPTS)


def test_a_convergence_two_phases(run):
    r = run[1]["convergence_2d"]
    assert all(claims_of(r).values()), r["claims"]
    h = r["history"]
    k = r["entropy_peak_iteration"]
    assert 0 < k < len(h["entropy"]) - 1
    assert h["entropy"][k] > h["entropy"][0] and h["entropy"][-1] < h["entropy"][k]
    assert all(b <= a + 1e-9 * abs(a) for a, b in zip(h["total"], h["total"][1:]))
    # the reported parts add up to the total (T-weighted prior and collision + entropy)
    c = r["final_costs"]
    assert c["prior"] + c["collision"] + c["entropy"] == pytest.approx(c["total"], rel=1e-12)


def test_b_high_temperature_widens_and_stays_feasible(run):
    r = run[1]["high_temperature"]
    s = r["position_spread"]
    assert s["high_T"] > 2 * s["low_T"]
    assert r["metrics"]["high_T"]["success"] and r["metrics"]["schedule"]["success"]
    assert r["final_costs"]["high_T"]["entropy"] < r["final_costs"]["low_T"]["entropy"]


def test_c_cluttered_psd_solves_all_four(run):
    r = run[1]["cluttered"]
    assert [m["success"] for m in r["metrics"]["psd"]] == [True] * 4
    assert all(m["obstacle_cost_drop"] >= 0.9 and m["centre_sdf_min"] > 0 for m in r["metrics"]["psd"])
    # SPEC §1: the PSD variant ends with lower objectives than the plain quadrature Hessian
    for b in range(4):
        assert r["final_costs"]["psd"][b]["total"] < r["final_costs"]["stein"][b]["total"]
    n_stein = sum(m["success"] for m in r["metrics"]["stein"])
    assert claims_of(r)["all four long-distance plans succeed with the paper's plain (stein) Hessian"] == (n_stein == 4)


def test_d_narrow_gap(run):
    r = run[1]["narrow_gap"]
    P = r["plans"]
    assert P["gpmp2_r0.5"]["goes_through"] and P["gpmp2_r0.5"]["collision_free"] and P["gpmp2_r0.5"]["success"]
    assert P["gvi_r1.5"]["goes_through"]
    assert not P["gpmp2_r1.5"]["collision_free"] and not P["gpmp2_r1.5"]["success"]
    # no r = 1.5 sphere fits the 2 m gap: every go-through plan with r = 1.5 fails the sphere check,
    # and its obstacle-cost drop is capped by the hinge floor of the states inside the gap
    for key in ("gpmp2_r1.5", "gvi_r1.5", "gvi_r1.5_stein"):
        if P[key]["route"] == "go-through":
            assert not P[key]["collision_free"]
    assert P["gvi_r1.5"]["obstacle_cost_drop"] <= r["gap_floor"]["max_drop"] + 1e-9
    assert r["gap_floor"]["max_drop"] < 0.9


def test_e_exploration(run):
    P = run[1]["exploration"]["plans"]
    assert P["gvi_r1.5"]["route"] == "go-around" and P["gvi_r1.5"]["centre_clear"]
    assert P["gvi_r1.5_stein"]["route"] == "go-around"
    assert P["gpmp2_r0.5"]["route"] == "go-through" and P["gpmp2_r0.5"]["collision_free"]
    assert P["gpmp2_r1.5"]["route"] == "go-through" and not P["gpmp2_r1.5"]["collision_free"]
    # with the damping λ0 = 1e-2 (the library's default is GTSAM's 1e-5) GPMP2 keeps the go-around plan (docs/paper.md)
    assert P["gpmp2_r0.5_lm1e-2"]["route"] == "go-around"
    sweep = run[1]["exploration"]["sweep"]["routes"]
    assert set(sweep["gvi_r1.5"]) == {"go-around"} and set(sweep["gpmp2_r0.5"]) == {"go-through"}


def test_f_cost_table(run):
    r = run[1]["cost_table"]
    assert r["routes"] == {"go-through": "go-through", "go-around": "go-around"}
    assert r["lower_MP"] == "go-through" and r["lower_total"] == "go-around"
    for c in r["costs"].values():
        assert c["MP"] == pytest.approx(c["prior"] + c["collision"], rel=1e-12)
        assert c["total"] == pytest.approx(c["MP"] + c["entropy"], rel=1e-12)
    # our table is within 10 % of the paper's Tab. narrow_comparison, entry by entry
    for plan, row in r["paper"].items():
        for k, v in row.items():
            assert r["costs"][plan][k] == pytest.approx(v, rel=0.1), (plan, k)


def test_g_two_link_arm(run):
    r = run[1]["arm_2link"]
    claims = claims_of(r)
    assert claims["the final mean avoids the box (every sphere of every support state clear)"], r["claims"]
    # without joint limits (as in the paper) the mean passes ~8 cm from the box and the spread's
    # rank correlation with clearance is weak (ρ ≈ 0.16, not significant): reported, not reproduced
    assert "samples spread wider in free space and less near the obstacle" in claims
    assert r["clearance"] > 0.03 and r["obstacle_cost_drop"] > 0.99
    assert 0.5 < r["sampled_states_collision_free"] <= 1.0


def test_h_wam_desk(run):
    r = run[1]["wam_desk"]
    assert all(claims_of(r).values()), r["claims"]
    assert r["clearance"] > 0.05 and r["straight_line_clearance"] < 0
    # > 98 %: with the exact (closed-form) joint-limit expectation the optimum is a tighter
    # distribution whose expected hinge cost near the 15 cm safety margin stays ~1.4 of ~1600
    assert r["obstacle_cost_drop"] > 0.98


def test_a_script_runs_from_the_command_line(tmp_path):
    proc = subprocess.run([sys.executable, str(PAPER / "cost_table.py"), "--fast", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert "lower MP cost: go-through; lower total: go-around" in proc.stdout
    assert C.png_ok(tmp_path / "cost_table.png")
    assert json.loads((tmp_path / "cost_table.json").read_text())["lower_total"] == "go-around"
