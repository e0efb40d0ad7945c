"""The arm benchmark's generator (scripts/benchmark_scenes.py) and its fast mode end to end
(scripts/arm_benchmark.py), checked with a fresh mesh judge."""
import json
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fcl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
import benchmark_scenes as bs  # noqa: E402

from torch_gvimp.judge import MeshJudge  # noqa: E402

if not bs.example_robot_data().is_dir():
    pytest.skip("example-robot-data is not installed", allow_module_level=True)


@pytest.fixture(scope="module")
def problems():
    """One problem per family for each robot, seed 7."""
    return [p for robot in bs.ROBOTS for fam in bs.FAMILIES for p in bs.generate(robot, fam, 1, seed=7)]


def test_same_seed_same_problems():
    a = bs.generate("erd_ur5", "bookshelf_small", 2, seed=3)
    b = bs.generate("erd_ur5", "bookshelf_small", 2, seed=3)
    assert json.dumps(a) == json.dumps(b)
    c = bs.generate("erd_ur5", "bookshelf_small", 1, seed=4)
    assert c[0]["obstacles"] != a[0]["obstacles"]
    # a problem does not depend on how many were drawn before it
    assert json.dumps(bs.generate("erd_ur5", "bookshelf_small", 1, seed=3)[0]) == json.dumps(a[0])


def test_every_family_has_problems_for_every_robot(problems):
    got = {(p["robot"], p["family"]) for p in problems}
    assert got == {(r, f) for r in bs.ROBOTS for f in bs.FAMILIES}


def test_starts_and_goals_are_clear_on_meshes_and_hands_in_their_target(problems):
    judges = {}
    for p in problems:
        e = bs.ROBOTS[p["robot"]]
        if p["robot"] not in judges:               # a fresh judge, not the generator's
            judges[p["robot"]] = MeshJudge(e.urdf(), joint_names=list(e.joints), locked=e.locked,
                                           srdf=None if e.srdf is None else e.srdf())
        judge = judges[p["robot"]]
        judge.set_scene(p["obstacles"])
        start, goal = judge.check(np.array(p["start"])), judge.check(np.array(p["goal"]))
        where = f"{p['robot']}/{p['family']}#{p['index']}"
        assert start.ok, f"{where}: start {start}"
        assert goal.ok, f"{where}: goal {goal}"
        assert bs.GOAL_CLEARANCE[0] <= goal.min_env_distance <= bs.GOAL_CLEARANCE[1], f"{where}: goal {goal}"
        assert goal.min_self_distance >= bs.GOAL_SELF_CLEARANCE, f"{where}: goal in self-contact {goal}"
        T = judge.link_pose(np.array(p["goal"]), e.tcp_link)
        tool = T[:3, 3] + T[:3, 2] * e.tcp_offset
        assert bs.in_region(tool, p["target_region"]), f"{where}: tool point {tool} outside the target region"
        # the approach axis points along the approach (a grasp, not a brush past)
        assert T[:3, 2] @ np.array(p["approach"]) > 0.99, where
        assert p["obstacles"][p["target"]]["name"] == "target"


def test_scene_to_planner_grid_matches_the_judge(problems):
    """The planner's grid (exact node values) agrees with fcl's distance from a small probe sphere."""
    import fcl
    import arm_benchmark as ab
    import torch
    from torch_gvimp.judge.mesh_judge import obstacle_geometry
    from torch_gvimp.judge import Obstacle
    p = next(q for q in problems if q["family"] == "cage")
    obs = [Obstacle.from_dict(o) for o in p["obstacles"]]
    sdf = ab.scene_to_planner(obs, cell=0.02, dtype=torch.float64)
    rng = np.random.default_rng(0)
    lo = sdf.origin.numpy()
    nodes = rng.integers(0, np.array(sdf.shape), size=(40, 3))
    pts = lo + nodes * sdf.cell_size
    got = sdf(torch.as_tensor(pts)).numpy()
    r, checked = 1e-4, 0
    probe = fcl.CollisionObject(fcl.Sphere(r), fcl.Transform())
    for x, g in zip(pts, got):
        probe.setTransform(fcl.Transform(np.eye(3), x))
        d = min(fcl.distance(probe, fcl.CollisionObject(obstacle_geometry(o), fcl.Transform(o.rotation, np.asarray(o.position))),
                             fcl.DistanceRequest(), fcl.DistanceResult()) for o in obs)
        if d > 0:                                  # outside every obstacle fcl's distance is the sdf
            assert g == pytest.approx(d + r, abs=1e-6)
            checked += 1
    assert checked > 20


@pytest.mark.slow
def test_fast_mode_runs_end_to_end(tmp_path):
    import arm_benchmark as ab
    out = tmp_path / "run"
    ab.main(["--fast", "--robots", "erd_ur5", "--families", "box", "--problems", "1", "--seed", "11",
             "--out", str(out)])
    res = json.loads((out / "results.json").read_text())
    recs = {r["method"]: r for r in res["records"]}
    assert set(recs) == {"gvi", "gpmp2", "ompl"}
    for m, r in recs.items():
        assert r["robot"] == "erd_ur5" and r["family"] == "box" and r["time_s"] > 0
        if r.get("env_self"):
            assert r["env"] and r["smoothness"] > 0 and r["path_length"] > 0
            assert r["ends_ok"] and r["end_error"] <= ab.ENDS_TOL      # it starts at the start, ends at the goal
    # GVI-MP's record says which stages ran: the 3-D arms' MAP stage first, within the time it took
    stages = recs["gvi"]["stages"]
    assert stages and [s[0] for s in stages[:2]] == ["map", "map rescue"], stages   # the MAP's LM, then GVI from it
    assert all(len(s) == 4 and s[1] >= 0 and s[3] >= 0 for s in stages)
    assert sum(s[1] for s in stages) <= recs["gvi"]["time_s"]
    # a straightened plan's record judges the plan before the straightening too
    straightened = any(s[0] == "straighten" for s in stages)
    assert ("unstraightened" in recs["gvi"]) == straightened
    if straightened:
        before = recs["gvi"]["unstraightened"]
        assert isinstance(before["env_self"], bool) and len(before["mean"]) == len(recs["gvi"]["mean"])
        assert before["mean"] != recs["gvi"]["mean"]
    assert "stages" not in recs["gpmp2"] and "stages" not in recs["ompl"]
    # OMPL validates its motions with the judge: a path it hands out passes the judge
    if recs["ompl"]["solved"]:
        assert recs["ompl"]["env_self"], recs["ompl"]
    problems = json.loads((out / "problems.json").read_text())["problems"]
    assert len(problems) == 1
    # the table has a row per method
    table = (out / "table.md").read_text()
    for m in ("gvi", "gpmp2", "ompl"):
        assert f"| box | {m} |" in table
    # the saved problems run again as they are
    again = tmp_path / "again"
    ab.main(["--fast", "--load", str(out / "problems.json"), "--robots", "erd_ur5", "--families", "box",
             "--methods", "ompl", "--out", str(again)])
    assert json.loads((again / "results.json").read_text())["records"][0]["index"] == problems[0]["index"]
    # runs in pieces merge into one table: the OMPL row of the second run and the GP rows of the first
    merged = tmp_path / "merged"
    ab.main(["--tables-from", str(out / "records.jsonl"), str(again / "records.jsonl"), "--out", str(merged)])
    text = (merged / "table.md").read_text()
    assert text.count("| box | ompl | 2 |") == 1 and "| box | gvi | 1 |" in text
    assert "gvi: 1 problems" in text and "refused by the mesh judge" in text


def test_success_reported_asks_the_planners_own_verdict_too():
    """A plan clear on the meshes that the planner itself reported as failed (its own check did not
    pass) counts in env+self but not in "reported"; OMPL's records have no own check."""
    import arm_benchmark as ab
    rec = lambda env_self, own: dict(env=env_self, env_self=env_self, time_s=1.0, path_length=1.0,  # noqa: E731
                                     smoothness=1.0, **({} if own is None else {"own_check": own}))
    gp = [rec(True, True), rec(True, False), rec(False, True), rec(False, False)]
    s = ab.summarise(gp)
    assert s["success_env_self"] == 0.5 and s["success_reported"] == 0.25
    assert ab.summarise([rec(True, None), rec(False, None)])["success_reported"] == 0.5
    line = ab.failure_line([dict(r, method="gvi") for r in gp])
    assert "refused by the mesh judge: 1" in line and "clear on the meshes (counted in env+self, not in reported): 1" in line
    table = ab.markdown({"ur5": {"box": {"gvi": s}}}, {})
    assert "| box | gvi | 4 | 50% | 50% | 25% |" in table
    g = ab.summarise([dict(r, method="gpmp2") for r in gp])          # GPMP2 reports no verdict of its own
    assert g["success_reported"] is None and "| box | gpmp2 | 4 | 50% | 50% | – |" in ab.markdown(
        {"ur5": {"box": {"gpmp2": g}}}, {})
    assert "not in reported" not in ab.failure_line([dict(r, method="gpmp2") for r in gp], "gpmp2")
    assert "straightened" not in line
    # straightened plans: refused where the plan before was accepted (the straightening's fault), refused
    # as the plan before was too, and accepted
    st = [dict(rec(False, True), method="gvi", unstraightened={"env_self": True}),
          dict(rec(False, True), method="gvi", unstraightened={"env_self": False}),
          dict(rec(True, True), method="gvi", unstraightened={"env_self": True})]
    assert ("straightened: 3, of which refused where the plan before the straightening was accepted: 1, "
            "refused as the plan before it was: 1") in ab.failure_line(st + [dict(r, method="gvi") for r in gp])


def test_smoothness_is_also_compared_on_the_problems_both_planners_solved():
    """The main table's medians are over each planner's own successes. GVI-MP solves problems 0–3
    (smoothness 1, 2, 3, 40), OMPL only 0–2 (2, 1, 3.002; problem 0 its straight line) and problem
    4, which GVI-MP failed: the paired table compares problems 0–2 alone, and problem 2 (0.07 %
    apart) is a tie."""
    import arm_benchmark as ab
    rec = lambda i, m, ok, sm, **kw: dict(robot="ur5", family="box", index=i, method=m, env=ok, env_self=ok,  # noqa: E731
                                          time_s=1.0, path_length=1.0, smoothness=sm, **kw)
    records = ([rec(i, "gvi", True, sm) for i, sm in enumerate((1.0, 2.0, 3.0, 40.0))] + [rec(4, "gvi", False, 9.0)]
               + [rec(0, "ompl", True, 2.0, waypoints=2), rec(1, "ompl", True, 1.0, waypoints=3),
                  rec(2, "ompl", True, 3.002, waypoints=4), rec(3, "ompl", False, 5.0, waypoints=0),
                  rec(4, "ompl", True, 7.0, waypoints=3)])
    row = ab.paired_smoothness(records, ["ur5"], ["box"])["ur5"]["box"]
    assert row == {"both": 3, "median": 2.0, "peer_median": 2.0, "ratio_median": 3.0 / 3.002, "smoother": 1,
                   "tie": 1, "rougher": 1, "peer_straight": 1}
    assert ab.summarise([r for r in records if r["method"] == "gvi"])["smoothness_median"] == 2.5
    table = ab.paired_markdown({"ur5": {"box": row}})
    assert "| ur5 | box | 3 | 2 | 2 | 0.999 | 1 / 1 / 1 | 1 |" in table
    assert ab.paired_smoothness([r for r in records if r["method"] == "gvi"], ["ur5"], ["box"]) == {}
    assert ab.paired_markdown({}) == ""


def test_strategy_overrides_are_parsed_into_strategy_fields():
    import arm_benchmark as ab
    from torch_gvimp.defaults import Strategy
    got = ab.parse_strategy(["global_seeds=false", "time_budget=0", "boundary_depth=0.005", "restarts=2"])
    assert got == {"global_seeds": False, "time_budget": 0, "boundary_depth": 0.005, "restarts": 2}
    st = Strategy(**got)                                   # every key is a Strategy field of the right kind
    assert st.global_seeds is False and st.restarts == 2
    with pytest.raises(SystemExit, match="FIELD=VALUE"):
        ab.parse_strategy(["global_seeds"])


def test_a_plan_that_misses_its_ends_fails():
    """The judge's end check, by hand: a clear path whose last state is 0.02 rad off the goal fails,
    0.005 rad off passes, and the error is the largest joint's."""
    import arm_benchmark as ab
    start, goal = np.zeros(3), np.array([1.0, 0.5, -0.5])
    path = np.linspace(start, goal, 5)
    ok = ab.judge_ends({"env": True, "env_self": True}, path, start, goal)
    assert ok["ends_ok"] and ok["env_self"] and ok["end_error"] == 0.0
    off = path.copy()
    off[-1, 1] += 0.02
    bad = ab.judge_ends({"env": True, "env_self": True}, off, start, goal)
    assert not bad["ends_ok"] and not bad["env"] and not bad["env_self"] and bad["end_error"] == pytest.approx(0.02)
    near = path.copy()
    near[0, 2] -= 0.005
    assert ab.judge_ends({"env": True, "env_self": False}, near, start, goal) == {
        "env": True, "env_self": False, "end_error": pytest.approx(0.005), "ends_ok": True}


def test_an_example_robot_data_arm_is_planned_with_the_srdf_its_judge_reads():
    """The planner of erd_ur5 skips what ur5_gripper.srdf disables, as MoveIt would with that URDF
    and SRDF: before, it sampled its own pairs and kept forearm_link–wrist_2_link, whose fitted
    spheres overlap by about 1 cm in plans that are clear on the meshes."""
    from torch_gvimp.robots.self_pairs import parse_srdf, self_pairs
    entry = bs.ROBOTS["erd_ur5"]
    robot = entry.planner_robot(entry)
    sp = self_pairs(robot)
    assert sp.source == str(entry.srdf())
    disabled = {frozenset((a, b)) for a, b, _ in parse_srdf(entry.srdf())}
    assert frozenset(("forearm_link", "wrist_2_link")) in disabled
    checked = {frozenset(pair) for pair in sp.link_pairs}
    assert checked and not checked & disabled
    assert frozenset(("upper_arm_link", "wrist_2_link")) in checked     # a pair the SRDF leaves on


def test_problems_exported_in_moveit_form_plan_as_the_same_problems(problems, tmp_path):
    """Each shipped arm's problems written as a MoveIt planning scene and motion plan request
    (``--export-moveit``, MotionBenchMaker's form) and read back by the problem-file loader (what
    ``torch-gvimp plan --robot R --scene S --request Q`` runs) give the benchmark's start and goal
    and the same exact scene distances as the benchmark's own planner scene."""
    import arm_benchmark as ab
    import torch
    from torch_gvimp import problem_file
    shipped = [p for p in problems if p["robot"] in ("panda", "ur5") and p["family"] in ("cage", "table_pick")]
    assert {p["robot"] for p in shipped} == {"panda", "ur5"}
    paths = ab.export_moveit(shipped, tmp_path, log=lambda *a: None)
    rng = np.random.default_rng(0)
    for p, (scene, request) in zip(shipped, paths):
        setup = problem_file.load(None, {"robot": p["robot"], "scene": str(scene), "request": str(request)}, warn=False)
        assert setup.spec["start"] == pytest.approx(p["start"], abs=0) and setup.spec["goal"] == pytest.approx(p["goal"], abs=0)
        mine = ab.scene_to_planner(p["obstacles"], dtype=torch.float64, model="primitives")
        pts = torch.as_tensor(rng.uniform([-0.2, -0.8, -0.1], [1.2, 0.8, 1.2], size=(500, 3)))
        torch.testing.assert_close(setup.scene.sdf(pts), mine(pts), atol=1e-9, rtol=0)
        assert not any("request" in w for w in setup.warnings)     # the locked fingers are set at their lock
    # the script's flag writes the same files
    ab.main(["--load", str(_dump(shipped, tmp_path)), "--robots", "ur5", "--export-moveit", str(tmp_path / "cli")])
    names = sorted(f.name for f in (tmp_path / "cli").iterdir())
    assert names == sorted(f"ur5_{p['family']}_{p['index']}_{k}.yaml" for p in shipped if p["robot"] == "ur5"
                           for k in ("scene", "request"))


def _dump(problems, folder):
    path = folder / "problems.json"
    path.write_text(json.dumps({"format_version": bs.FORMAT_VERSION, "seed": 7, "problems": problems}))
    return path
