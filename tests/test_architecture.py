"""One source of truth above the core (issue 12): defaults, settings, the typed report, old results."""
from __future__ import annotations

import dataclasses
import inspect
import math
from pathlib import Path

import pytest
import torch

import torch_gvimp as tg
from torch_gvimp import cli, defaults, problem_file, workflow
from torch_gvimp.config import settings as S
from torch_gvimp.io import load_result, save_result
from torch_gvimp.result import OwnCheck, PlanReport, Stage

DATA = Path(__file__).parent / "data"


def _cli_setup(argv):
    args = cli.build_parser().parse_args(cli._join_negative_lists(["plan", *argv]))
    over, labels = cli._overrides(args)
    return problem_file.load(None, over, labels, warn=False)


def _problem_kwargs(p):
    out = {k: getattr(p, k) for k in ("n_states", "total_time", "qc", "sigma_obs", "epsilon", "boundary_cov",
                                      "goal_cov", "interpolation")}
    f = p.joint_limit_factor
    out["limits"] = None if f is None else (f.margin, f.sigma, f.lower.tolist(), f.upper.tolist())
    return out


class _Stop(Exception):
    pass


#: plan_with_defaults with round 0's GVI plan as its first solve, for every robot kind
ROUND_0_FIRST = dict(map_before_plan=False)


def _planner_used(monkeypatch, fn):
    """The GVIPlanner that fn() starts solving with, and the time limit plan_with_defaults gave
    that stage (what is left of its time budget) put back to the planner's own (None)."""
    seen = {}

    def solve(self, *a, **kw):
        seen["planner"] = self
        raise _Stop
    monkeypatch.setattr(tg.GVIPlanner, "solve", solve)
    with pytest.raises(_Stop):
        fn()
    monkeypatch.undo()
    used = seen["planner"]
    budget = max(kind.strategy.time_budget for kind in defaults.KINDS.values())
    assert used.time_limit is not None and 0 < used.time_limit <= budget
    return dataclasses.replace(used, time_limit=None)


@pytest.mark.parametrize("name", list(tg.scenes.available()))
def test_cli_problem_file_and_plan_with_defaults_agree_on_every_shipped_scene(name, monkeypatch):
    scene = tg.scenes.load(name)
    via_cli = _cli_setup(["--scene", name])
    via_file = problem_file.load(None, {"scene": name}, warn=False)
    robot = via_file.robot
    want_problem = defaults.problem_defaults(robot, scene)
    want_planner = tg.GVIPlanner(**defaults.planner_defaults(robot, scene))
    for setup in (via_cli, via_file):
        assert setup.spec["problem"] == want_problem
        assert setup.planner == want_planner
        assert setup.strategy == dataclasses.replace(defaults.strategy_defaults(robot), seeds=setup.seeds)
    assert _problem_kwargs(via_cli.problem) == _problem_kwargs(via_file.problem)
    start, goal = scene.pairs[0]
    direct = tg.Problem(robot, scene.sdf, torch.tensor(start, dtype=torch.float64),
                        torch.tensor(goal, dtype=torch.float64), warn_collisions=False, **want_problem)
    assert _problem_kwargs(direct) == _problem_kwargs(via_file.problem)
    # round 0's plan first (3-D arms run the MAP stage before it by default, whose GVI steps run
    # at the MAP temperature): its planner is the one the CLI and the file build
    used = _planner_used(monkeypatch, lambda: defaults.plan_with_defaults(direct, seeds=1, scene=scene,
                                                                          strategy=ROUND_0_FIRST))
    assert used == via_file.planner


@pytest.mark.parametrize("robot_name", list(tg.robots.available()))
def test_cli_problem_file_and_plan_with_defaults_agree_on_every_shipped_robot(robot_name, tmp_path, monkeypatch):
    robot = tg.robots.load(robot_name)
    d = robot.workspace_dim
    (tmp_path / "box.yaml").write_text(f"obstacles:\n  - box: {{center: {[2.0] * d}, size: {[0.2] * d}}}\n")
    def inside(frac, fallback):            # a configuration inside the joint limits (any arm)
        if robot.joint_limits is None:
            return [fallback] * robot.dof
        lo, hi = robot.joint_limits
        return [float(a + frac * (b - a)) if torch.isfinite(a) and torch.isfinite(b) else fallback
                for a, b in zip(lo, hi)]
    q0, q1 = inside(0.45, 0.1), inside(0.55, 0.3)
    argv = ["--scene", str(tmp_path / "box.yaml"), "--robot", robot_name,
            "--start", *map(str, q0), "--goal", *map(str, q1)]
    via_cli = _cli_setup(argv)
    via_file = problem_file.load(None, {"scene": str(tmp_path / "box.yaml"), "robot": robot_name, "start": q0,
                                        "goal": q1}, warn=False)
    for setup in (via_cli, via_file):
        assert setup.spec["problem"] == defaults.problem_defaults(robot)
        assert setup.planner == tg.GVIPlanner(**defaults.planner_defaults(robot))
    assert _problem_kwargs(via_cli.problem) == _problem_kwargs(via_file.problem)
    used = _planner_used(monkeypatch, lambda: defaults.plan_with_defaults(via_file.problem, seeds=1,
                                                                          strategy=ROUND_0_FIRST))
    assert used == via_file.planner


def test_settings_tables_are_the_constructor_signatures():
    p = inspect.signature(tg.Problem).parameters
    assert set(S.problem_settings()) == {k for k, v in p.items() if v.default is not inspect.Parameter.empty} - {
        "extra_factors", "dtype", "device", "warn_collisions"}
    assert set(S.gvi_settings()) == {f.name for f in dataclasses.fields(tg.GVIPlanner)} - {"callback", "progress"}
    assert set(S.gpmp2_settings()) == {f.name for f in dataclasses.fields(tg.GPMP2)} - {"callback", "progress"}
    assert set(S.strategy_settings()) == {f.name for f in dataclasses.fields(defaults.Strategy)} - {"seeds"}
    # a setting the tables never listed by hand is a file setting, checked by its constructor
    setup = problem_file.load(None, {"scene": "narrow_gap", "planner.chunk_nodes": "1000", "problem.velocity_sigma": 0.5})
    assert setup.planner.chunk_nodes == 1000 and setup.spec["problem"]["velocity_sigma"] == 0.5
    with pytest.raises(ValueError, match=r"^--chunk: must be an integer >= 1, got 0"):
        problem_file.load(None, {"scene": "narrow_gap", "planner.chunk_nodes": 0}, {"planner.chunk_nodes": "--chunk"})
    with pytest.raises(ValueError, match=r"^f.yaml: problem.limit_sigma: must be > 0, got -1"):
        problem_file.load(None, {"scene": "narrow_gap", "problem.limit_sigma": -1},
                          {"problem.limit_sigma": "f.yaml: problem.limit_sigma"})
    # and the constructor says the same in Python
    with pytest.raises(ValueError, match=r"^limit_sigma must be > 0, got -1"):
        tg.scenes.load("narrow_gap").make_problem(0, limit_sigma=-1)


@pytest.mark.parametrize("form", [["--start", "-7,-5"], ["--start=-7,-5"], ["--start", "-7", "-5"],
                                  ["--start", "[-7, -5]"]])
def test_cli_takes_negative_comma_lists(form):
    setup = _cli_setup(["--scene", "multi_obstacle_entropy2", "--goal", "8,18", *form])
    assert setup.spec["start"] == [-7.0, -5.0] and setup.spec["goal"] == [8.0, 18.0]


def test_plan_report_is_typed_and_round_trips(tmp_path):
    setup = problem_file.load(None, {"scene": "narrow_gap", "seeds": 2, "planner.iterations": 2,
                                     "strategy": {"restarts": 1, "polish_iterations": 0, "map_rescue": False}})
    r = workflow.solve(setup)
    rep = r.report
    assert isinstance(rep, PlanReport) and all(isinstance(c, OwnCheck) for c in rep.checks)
    assert len(rep.checks) == r.mean.shape[0] and all(isinstance(s, Stage) for s in rep.stages)
    assert rep.stages[0].stage == "plan 0" and rep.stages[0].rows == (0, 2)
    assert all(c.self_clearance is None for c in rep.checks)            # no self-collision factor here
    own = defaults.own_check(r.problem, r.mean, rep.strategy["check_points"], rep.strategy["limit_tol"],
                             rep.strategy["check_margin"])
    if len(rep.stages) == 1:                                            # the rows all come from one stage
        assert rep.column("clearance") == own.clearance.tolist() and rep.column("passed") == own.passed.tolist()
    assert r.best_index == rep.best_index and rep.passed == rep.checks[rep.best_index].passed
    with pytest.raises(dataclasses.FrozenInstanceError):
        rep.best_index = 0
    save_result(r, tmp_path / "r.npz")
    back = load_result(tmp_path / "r.npz")
    assert back.report == rep
    assert "best_index" not in back.settings                            # one place for the report


def test_results_saved_before_the_report_still_load():
    """tests/data/result_format1.npz was written by the code before this change (format 1: the
    report's keys loose in settings): plan_with_defaults on narrow_gap, 2 seeds, 2 iterations."""
    for load in (load_result, workflow.load_result, tg.load_result):
        r = load(DATA / "result_format1.npz")
        assert r.meta["format"] == 1
        rep = r.report
        assert rep.best_index == 1 and rep.passed is False and rep.boundary_clear is True
        assert [c.passed for c in rep.checks] == [False, False]
        assert [c.limit_violation for c in rep.checks] == [0.0, 0.0]
        assert [c.self_clearance for c in rep.checks] == [None, None]
        assert math.isclose(rep.checks[0].clearance, -0.935845782223686, rel_tol=0, abs_tol=1e-15)
        assert [(s.stage, s.rows) for s in rep.stages] == [("plan 0", (0, 2))]
        assert r.problem is not None and r.problem.n_states == 15
        assert r.best_index == 1
    assert workflow.load_result(DATA / "result_format1.npz").scene.name == "narrow_gap"


def test_gpmp2_checks_its_initial_means_like_gvi():
    p = tg.scenes.load("narrow_gap").make_problem(0, warn_collisions=False)
    bad = p.straight_line()
    bad[0, 3, 0] = float("nan")
    for solver in (tg.GVIPlanner(iterations=1), tg.GPMP2(iterations=1)):
        with pytest.raises(ValueError, match="init_mean contains NaN or inf"):
            solver.solve(p, init_mean=bad)
