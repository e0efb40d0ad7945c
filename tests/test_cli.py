"""The command line and the problem-file layer, exercised as a user would.

End-to-end runs go through subprocesses (`python -m torch_gvimp`, and the `torch-gvimp` console
script once); the bad-input cases call ``cli.main`` in-process (the same function the console
script runs, ~4 s of interpreter start saved per case) and one of them also runs as a subprocess.
"""
import json
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import torch_gvimp as tg
from torch_gvimp import cli, explore, problem_file, seeds, workflow
from torch_gvimp.io import load_result

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "problem-format.md"
EXAMPLE = ROOT / "examples" / "two_boxes.yaml"


def run(*args, cwd, check=True):
    proc = subprocess.run([sys.executable, "-m", "torch_gvimp", *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=300, env=dict(os.environ, PYTHONWARNINGS="ignore"))
    if check and proc.returncode != 0:
        raise AssertionError(f"exit {proc.returncode}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}")
    return proc


def flat(text):
    """The summary paragraph is wrapped at 100 columns: compare with whitespace collapsed."""
    return " ".join(text.split())


def worked_example_text():
    text = DOC.read_text()
    marker = text.index("<!-- worked-example")
    block = re.search(r"```yaml\n(.*?)```", text[marker:], re.S)
    return block.group(1)


# ------------------------------------------------------------------------------ worked example
@pytest.fixture(scope="module")
def worked(tmp_path_factory):
    """The documented example, run exactly as the docs say (plus --quiet)."""
    d = tmp_path_factory.mktemp("worked")
    (d / "two_boxes.yaml").write_text(worked_example_text())
    proc = run("plan", "two_boxes.yaml", "--out", "plan.npz", "--plot", "plan.png", "--quiet", cwd=d)
    return d, proc


def test_docs_worked_example_is_the_shipped_example():
    assert worked_example_text() == EXAMPLE.read_text()


def test_plan_from_documented_example_writes_result_json_and_plot(worked):
    d, proc = worked
    assert "GVI-MP" not in proc.stderr                   # --quiet: no progress bar
    out = flat(proc.stdout)
    assert "Wrote plan.npz, plan.json, plan.png." in out
    assert "collision free yes" in out                    # the example's best plan clears every obstacle
    with np.load(d / "plan.npz") as z:
        for key in ("mean", "precision_diag", "precision_lower", "marginal_covariances", "cov_lower", "converged",
                    "costs.prior", "costs.collision", "costs.entropy", "costs.total", "history.total",
                    "history.temperature", "start_state", "goal_state", "sdf.values", "meta"):
            assert key in z.files, key
        assert z["mean"].shape == (4, 15, 4)
        assert z["precision_diag"].shape == (4, 15, 4, 4)
        assert z["history.total"].shape == (21, 4)
        meta = json.loads(str(z["meta"]))
    assert meta["torch_gvimp_version"] == tg.__version__
    spec = meta["spec"]
    assert spec["robot"] == {"name": "point2d", "radius": 1.0}
    assert spec["problem"]["interpolation"] == 2 and spec["planner"]["iterations"] == 20
    assert len(spec["scene"]["primitives"]["obstacles"]) == 3
    summary = json.loads((d / "plan.json").read_text())
    assert summary["files"]["result"] == str(d / "plan.npz")
    sols = summary["solutions"]
    totals = [s["costs"]["total"] for s in sols]
    assert totals == sorted(totals)
    assert sorted(i for s in sols for i in s["members"]) == [0, 1, 2, 3]
    assert summary["collision_free"][sols[0]["index"]] is True
    png = (d / "plan.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000


def test_show_replots_a_saved_result(worked):
    d, _ = worked
    proc = run("show", "plan.npz", "--plot", "again.png", cwd=d)
    summary = json.loads((d / "plan.json").read_text())
    best = summary["solutions"][0]
    out = flat(proc.stdout)
    assert f"Best plan {best['index']}" in out
    assert f"total {best['costs']['total']:.4g}" in out
    assert "Wrote again.png." in out
    assert (d / "again.png").read_bytes()[:4] == b"\x89PNG"


def test_seeds_on_narrow_gap_give_distinct_ranked_solutions(tmp_path):
    proc = run("plan", "--scene", "narrow_gap", "--seeds", "8", "--out", "gap.npz", cwd=tmp_path)
    assert "phase high T=100" in proc.stderr               # the progress bar shows the temperature phase
    summary = json.loads((tmp_path / "gap.json").read_text())
    sols = summary["solutions"]
    assert len(sols) >= 2
    # the default strategy (plan_with_defaults): the plan it hands out first, then the plans that pass
    # its own check, then the others, each by total objective
    assert sols[0]["index"] == summary["report"]["best_index"] and sols[0]["own_check"] == summary["passed"]
    keys = [(not s["own_check"], s["costs"]["total"]) for s in sols[1:]]
    assert keys == sorted(keys)
    assert [s["rank"] for s in sols] == list(range(1, len(sols) + 1))
    assert summary["batch"] % 8 == 0
    assert sorted(i for s in sols for i in s["members"]) == list(range(summary["batch"]))
    for s in sols:
        assert set(s["costs"]) >= {"prior", "collision", "entropy", "total"}
        assert s["costs"]["total"] == pytest.approx(s["costs"]["prior"] + s["costs"]["collision"] + s["costs"]["entropy"])
    # the representatives really are different routes
    r = load_result(tmp_path / "gap.npz")
    reps = [s["index"] for s in sols]
    dist = explore.trajectory_distances(r.mean[reps], 2)
    thr = explore.default_threshold(r.problem)
    assert (dist + torch.eye(len(reps), dtype=dist.dtype) * 1e9 > thr).all()
    for s in sols:
        assert f"#{s['rank']} plan {s['index']}" in proc.stdout


def test_scenes_lists_every_shipped_scene_with_its_robot(capsys):
    assert cli.main(["scenes"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == len(tg.scenes.available())
    for line, (name, desc) in zip(lines, tg.scenes.available().items()):
        assert line.startswith(name) and line.endswith(desc)
    assert "[planar_2link]" in lines[list(tg.scenes.available()).index("one_obstacle")]


def test_robots_lists_every_shipped_robot(capsys):
    assert cli.main(["robots"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert [line.split()[0] for line in out] == list(tg.robots.available())


# ------------------------------------------------------------------------------ bad input
@pytest.fixture
def files(tmp_path):
    (tmp_path / "broken.yaml").write_text("robot: point2d\nscene: narrow_gap\nstart: [1, 2\n")
    (tmp_path / "nan.yaml").write_text("scene: narrow_gap\nproblem:\n  sigma_obs: .nan\n")
    (tmp_path / "bad.urdf").write_text('<robot name="x"><link name="a"/>')
    v = np.ones((20, 20))
    v[3, 3] = np.nan
    np.savez(tmp_path / "nan_sdf.npz", values=v, origin=np.zeros(2), cell_size=np.float64(0.1))
    np.savez(tmp_path / "sdf3d.npz", values=np.ones((10, 10, 10)), origin=np.zeros(3), cell_size=np.float64(0.1))
    return tmp_path


BAD = {
    "malformed_yaml": (["broken.yaml"], ["broken.yaml is not valid YAML", "line", "fix the syntax"]),
    "unknown_robot": (["--scene", "narrow_gap", "--robot", "wamm"],
                      ["unknown robot 'wamm'", "did you mean 'wam'", "known robots: wam, planar_2link, point2d, point3d"]),
    "unknown_scene": (["--scene", "narow_gap"], ["unknown scene 'narow_gap'", "known scenes:", "narrow_gap", "wam_desk"]),
    "urdf_missing": (["--scene", "one_obstacle", "--robot", "missing.urdf"], ["URDF file not found", "missing.urdf", "check the path"]),
    "urdf_invalid": (["--scene", "one_obstacle", "--robot", "bad.urdf"], ["bad.urdf is not valid XML", "fix the URDF"]),
    "wrong_joint_count": (["--scene", "narrow_gap", "--goal", "1", "2", "3"],
                          ["--goal: has 3 value(s) but robot 'point2d' has 2 joints", "give 2 joint values"]),
    "nan_in_file": (["nan.yaml"], ["nan.yaml: problem.sigma_obs", "NaN or inf", "finite"]),
    "inf_in_flag": (["--scene", "narrow_gap", "--start", "1", "inf"], ["--start[1]", "NaN or inf", "finite"]),
    "nan_in_setting_flag": (["--scene", "narrow_gap", "--epsilon", "nan"], ["--epsilon", "NaN or inf"]),
    "outside_joint_limits": (["--scene", "one_obstacle", "--start", "4", "0"],
                             ["--start: joint 'joint1' = 4 is outside its limits [-3.142, 3.142]", "move it inside"]),
    "temperature_not_positive": (["--scene", "narrow_gap", "--temperature", "0"], ["--temperature: must be > 0, got 0", "e.g. temperature: 10"]),
    "too_few_states": (["--scene", "narrow_gap", "--n-states", "2"], ["--n-states: must be an integer >= 3, got 2", "e.g. n_states: 15"]),
    "negative_sigma": (["--scene", "narrow_gap", "--sigma-obs", "-0.01"], ["--sigma-obs: must be > 0, got -0.01", "sigma_obs"]),
    "fade_out_of_range": (["--scene", "narrow_gap", "--epsilon-fade", "1.5"],
                          ["--epsilon-fade: must be in [0, 1], got 1.5", "fades in from a tight end", "e.g. epsilon_fade: 0.2"]),
    "negative_time": (["--scene", "narrow_gap", "--total-time", "-2"], ["--total-time: must be > 0, got -2", "duration"]),
    "sdf_with_nan": (["--scene", "nan_sdf.npz", "--robot", "point2d", "--start", "0", "0", "--goal", "1", "1"],
                     ["nan_sdf.npz", "NaN/inf", "Fix"]),
    "sdf_wrong_dimension": (["--scene", "sdf3d.npz", "--robot", "point2d", "--start", "0", "0", "--goal", "1", "1"],
                            ["is 3-D but robot 'point2d' has its collision spheres in 2-D", "pick a 2-D scene"]),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_exits_2_with_one_line(case, files, capsys, monkeypatch):
    monkeypatch.chdir(files)
    argv, needles = BAD[case]
    assert cli.main(["plan", *argv, "--iterations", "1", "--quiet"]) == 2
    cap = capsys.readouterr()
    err = cap.err.strip()
    assert "\n" not in err and "Traceback" not in err
    assert err.startswith("torch-gvimp: error: ")
    for n in needles:
        assert n in err, (n, err)
    assert cap.out == ""


def test_cuda_without_gpu_is_refused(capsys):
    if torch.cuda.is_available():
        pytest.skip("a CUDA GPU is present, so --device cuda is valid here")
    assert cli.main(["plan", "--scene", "narrow_gap", "--device", "cuda"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("torch-gvimp: error: --device: device 'cuda' asked for, but no CUDA GPU is available "
                   "(torch.cuda.is_available() is False); use --device cpu")


def test_start_in_collision_is_a_warning_and_the_plan_proceeds(capsys):
    assert cli.main(["plan", "--scene", "narrow_gap", "--start", "-4", "5", "--iterations", "2", "--quiet"]) == 0
    cap = capsys.readouterr()
    assert cap.err.startswith("torch-gvimp: warning: the start configuration is in collision")
    assert "planning anyway" in cap.err
    assert "GVI-MP planned narrow_gap" in flat(cap.out) and "2 iterations" in flat(cap.out)


def test_malformed_yaml_through_the_console_script_and_debug_traceback(files):
    exe = shutil.which("torch-gvimp")
    if exe is None:
        pytest.skip("the torch-gvimp console script is not on PATH (install with pip install -e .)")
    proc = subprocess.run([exe, "plan", "broken.yaml"], cwd=files, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith("torch-gvimp: error: broken.yaml is not valid YAML (line")
    with pytest.raises(ValueError, match="is not valid YAML"):
        cli.main(["--debug", "plan", str(files / "broken.yaml")])


def test_python_api_raises_the_same_messages(files, capsys, monkeypatch):
    monkeypatch.chdir(files)
    cases = [(ValueError, dict(path="nan.yaml")),
             (ValueError, dict(path=None, overrides={"scene": "narrow_gap", "problem.sigma_obs": -1.0},
                               labels={"problem.sigma_obs": "--sigma-obs"})),
             (FileNotFoundError, dict(path=None, overrides={"scene": "one_obstacle", "robot": "missing.urdf"},
                                      labels={"robot": "--robot"}))]
    argvs = [["nan.yaml"], ["--scene", "narrow_gap", "--sigma-obs", "-1"], ["--scene", "one_obstacle", "--robot", "missing.urdf"]]
    for (exc, kw), argv in zip(cases, argvs):
        with pytest.raises(exc) as info:
            problem_file.load(kw.pop("path"), **kw)
        assert cli.main(["plan", *argv]) == 2
        assert capsys.readouterr().err.strip() == f"torch-gvimp: error: {info.value}"


def test_more_malformed_inputs(files, capsys, monkeypatch):
    monkeypatch.chdir(files)
    (files / "list.yaml").write_text("- robot\n- scene\n")
    (files / "typo.yaml").write_text("scene: narrow_gap\nplaner: {iterations: 3}\n")
    (files / "scene_bad.yaml").write_text("obstacles:\n  - box: {center: [0, 0], size: [1, -1]}\n")
    cases = {
        ("list.yaml",): "must be a YAML mapping",
        ("typo.yaml",): "unknown top-level key 'planer' (did you mean 'planner'?)",
        ("--scene", "narrow_gap", "--seeds", "1.5"): "--seeds: must be an integer",
        ("--scene", "narrow_gap", "--step-size", "2"): "--step-size: must be in (0, 1]",
        ("--scene", "narrow_gap", "--quadrature", "gauss"): "unknown quadrature rule 'gauss'",
        ("--scene", "narrow_gap", "--planner", "rrt"): "unknown planner 'rrt'; use gvi",
        ("--scene", "narrow_gap", "--planner", "gpmp2", "--temperature", "3"): "unknown gpmp2 planner setting 'temperature' (it is a gvi setting)",
        ("--scene", "scene_bad.yaml", "--robot", "point2d", "--start", "0", "0", "--goal", "1", "1"): "edge lengths must be > 0",
        ("--scene", "narrow_gap", "--pair", "3"): "has 1 reference pair(s)",
        ("--scene", "narrow_gap", "--radius", "-1"): "radius: must be > 0",
        ("--scene", "narrow_gap", "--dtype", "float16"): "unknown dtype 'float16'",
        ("--scene", "narrow_gap", "--plot", "x.gif"): "cannot tell the picture format",
        ("--scene", "narrow_gap", "--out", "nowhere/r.npz"): "does not exist",
        ("--robot", "point2d", "--start", "0", "0", "--goal", "1", "1"): "nothing to plan: give a problem file",
        ("--scene", "sdf3d.npz", "--robot", "point3d"): "no start and goal given",
    }
    for argv, needle in cases.items():
        assert cli.main(["plan", *argv, "--iterations", "1", "--quiet"]) == 2, argv
        err = capsys.readouterr().err.strip()
        assert err.startswith("torch-gvimp: error: ") and "\n" not in err, err
        assert needle in err, (needle, err)
    assert cli.main(["show", "missing.npz"]) == 2
    assert "no result file at missing.npz" in capsys.readouterr().err
    assert cli.main(["show", "nan_sdf.npz"]) == 2
    assert "not a torch_gvimp result" in capsys.readouterr().err


# ------------------------------------------------------------------------------ URDF from outside
ARM3 = """<?xml version="1.0"?>
<robot name="arm3">
  <link name="base"/>
  <link name="l1"><collision><origin xyz="0 0 0.15"/><geometry><box size="0.08 0.08 0.3"/></geometry></collision></link>
  <link name="l2"><collision><origin xyz="0.2 0 0"/><geometry><box size="0.4 0.06 0.06"/></geometry></collision></link>
  <link name="l3"><collision><origin xyz="0.15 0 0"/><geometry><box size="0.3 0.05 0.05"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.4 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="2.5" effort="1" velocity="1"/></joint>
</robot>
"""


def test_spheres_then_plan_with_an_outside_urdf(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "arm3.urdf").write_text(ARM3)
    assert cli.main(["spheres", "arm3.urdf", "--out", "arm3_spheres.yaml", "--max-spheres", "4"]) == 0
    out = flat(capsys.readouterr().out)
    assert "Wrote arm3_spheres.yaml" in out
    spheres = tg.robots.load_spheres(tmp_path / "arm3_spheres.yaml")
    assert set(spheres) == {"l1", "l2", "l3"} and all(1 <= len(v) <= 4 for v in spheres.values())
    # field: grid: this checks the automatic grid (a 3-D scene of primitives is otherwise grid-free)
    (tmp_path / "scene.yaml").write_text("field: grid\nobstacles:\n  - box: {center: [0.45, 0.0, 0.2], size: [0.1, 0.6, 0.4]}\n")
    (tmp_path / "p.yaml").write_text(
        "robot: {urdf: arm3.urdf, spheres: arm3_spheres.yaml}\nscene: scene.yaml\n"
        "start: [-1.0, 0.3, 0.5]\ngoal: [1.0, 0.3, 0.5]\nproblem: {n_states: 8}\n"
        "planner: {iterations: 4, low_temp_iterations: 2}\n")
    assert cli.main(["plan", "p.yaml", "--out", "arm.npz", "--quiet"]) == 0
    out = flat(capsys.readouterr().out)
    # 4 seeds (the arm default) into the MAP stage first (the 3-D arms' default: a MAP that passes
    # gets 4 GVI steps from its best passing mean alone), then the arm default's refinement of the
    # one handed out
    assert "for robot arm3.urdf: 2 plans of 8 support states, 12 iterations over all stages" in out
    assert "map rescue (4 it, 1 of 1 passing), refine (8 it, 1 of 1 passing). Best plan 1:" in out
    r = load_result(tmp_path / "arm.npz")
    assert isinstance(r.problem.robot, tg.URDFRobot) and r.problem.dof == 3
    assert r.problem.sdf.dim == 3
    # the automatic grid contains the robot at start and goal
    lo, hi = r.problem.sdf.bounds
    c = r.problem.robot.sphere_centers(torch.tensor([[-1.0, 0.3, 0.5], [1.0, 0.3, 0.5]], dtype=torch.float64))
    assert ((c >= lo) & (c <= hi)).all()
    # a start outside j2's limits names the joint
    assert cli.main(["plan", "p.yaml", "--start", "0", "2.5", "0", "--quiet"]) == 2
    assert "--start: joint 'j2' = 2.5 is outside its limits [-2, 2]" in capsys.readouterr().err


# ------------------------------------------------------------------------------ problem files and exploration
def test_scene_primitives_are_exact_and_overrides_win(tmp_path):
    (tmp_path / "s.yaml").write_text(
        "robot: {name: point2d, radius: 0.2}\n"
        "scene:\n  bounds: [[-3, -3], [3, 3]]\n  cell_size: 0.05\n  obstacles:\n"
        "    - box: {center: [1.0, 0.0], size: [1.0, 2.0], angle: 0.5}\n"
        "    - circle: {center: [-1.5, 1.0], radius: 0.5}\n"
        "start: [-2.5, -2.5]\ngoal: [2.5, 2.5]\nproblem: {sigma_obs: 0.01}\n")
    setup = problem_file.load(tmp_path / "s.yaml", {"problem.sigma_obs": "2e-3", "planner.iterations": 3},
                              {"problem.sigma_obs": "--sigma-obs"})
    assert setup.problem.sigma_obs == 0.002 and setup.planner.iterations == 3
    sdf = setup.problem.sdf
    assert sdf.shape == (121, 121)
    # nodes on the rotated box's axes and the circle, against their analytic distances
    a = 0.5
    u = torch.tensor([math.cos(a), math.sin(a)], dtype=torch.float64)
    c = torch.tensor([1.0, 0.0], dtype=torch.float64)
    assert float(sdf(c + 1.0 * u)) == pytest.approx(0.5, abs=0.02)            # 0.5 beyond the short side
    assert float(sdf(c)) == pytest.approx(-0.5, abs=0.02)                     # depth at the centre
    assert float(sdf(torch.tensor([-1.5, 2.0], dtype=torch.float64))) == pytest.approx(0.5, abs=0.01)
    assert setup.spec["scene"]["primitives"]["shape"] == [121, 121]


def test_mesh_obstacle_in_a_3d_scene(tmp_path):
    import trimesh
    trimesh.creation.box(extents=(0.4, 0.4, 0.4)).export(tmp_path / "cube.stl")
    (tmp_path / "scene.yaml").write_text(
        "origin: [-1, -1, -1]\nshape: [41, 41, 41]\ncell_size: 0.05\n"
        "obstacles:\n  - mesh: {file: cube.stl, position: [0.5, 0, 0], scale: 1.0}\n")
    setup = problem_file.load(None, {"scene": str(tmp_path / "scene.yaml"), "robot": "point3d",
                                     "start": [-0.8, 0, 0], "goal": [0.8, 0.8, 0.8], "robot.radius": 0.05})
    sdf = setup.problem.sdf
    assert float(sdf(torch.tensor([0.5, 0.0, 0.0], dtype=torch.float64))) == pytest.approx(-0.2, abs=0.02)
    assert float(sdf(torch.tensor([0.0, 0.0, 0.0], dtype=torch.float64))) == pytest.approx(0.3, abs=0.02)


def test_initial_means_mix_kinds_and_keep_the_boundaries():
    problem = tg.scenes.load("narrow_gap").make_problem(0)
    x = seeds.mixed(problem, 7, torch.Generator().manual_seed(3))
    assert seeds.init_kinds(7) == ["line", "bridge", "bridge", "bridge", "via", "via", "via"]
    assert x.shape == (7, 15, 4)
    assert torch.equal(x[0], problem.straight_line()[0])
    assert torch.allclose(x[:, 0, :2], problem.start_state[:, :2].expand(7, -1), atol=0.05)
    assert torch.allclose(x[:, -1, :2], problem.goal_state[:, :2].expand(7, -1), atol=0.05)
    lo, hi = seeds.sample_bounds(problem)
    assert torch.allclose(lo, torch.tensor([-18.5, -8.5], dtype=torch.float64))
    # a via-point path passes through its via-point and has GP-smooth (finite-difference-consistent) velocities
    via = torch.tensor([[12.0, 5.0]], dtype=torch.float64)
    y = seeds.via_point_means(problem, via, 7)[0]
    assert torch.allclose(y[7, :2], via[0], atol=0.05)
    fd = (y[2:, :2] - y[:-2, :2]) / (2 * problem.dt)
    assert (fd - y[1:-1, 2:]).abs().max() < 0.3 * y[:, 2:].abs().max()


def test_rank_groups_identical_plans_and_orders_by_total():
    problem = tg.scenes.load("narrow_gap").make_problem(0)
    init = seeds.mixed(problem, 3, torch.Generator().manual_seed(0))
    r = tg.GVIPlanner(iterations=2).solve(problem, init_mean=init[[0, 2, 0]])
    assert torch.equal(r.mean[0], r.mean[2])
    sols = explore.rank(r, threshold=0.5)
    assert [s.rank for s in sols] == list(range(1, len(sols) + 1))
    assert any(sorted(s.members) == [0, 2] for s in sols)
    assert sorted(i for s in sols for i in s.members) == [0, 1, 2]
    totals = [s.costs["total"] for s in sols]
    assert totals == sorted(totals)
    with pytest.raises(ValueError, match="threshold must be a finite distance > 0"):
        explore.rank(r, threshold=0.0)


def test_dataset_subcommand_plans_a_jsonl_file_and_records_a_broken_line(tmp_path):
    problems = tmp_path / "problems.jsonl"
    problems.write_text('{"scene": "narrow_gap", "planner": {"iterations": 3, "low_temp_iterations": 2}}\n'
                        '{"scene": "no_such_scene"}\n')
    out = tmp_path / "ds"
    proc = subprocess.run([sys.executable, "-m", "torch_gvimp", "dataset", str(problems), "--out", str(out),
                           "--workers", "1", "--backend", "local", "--quiet"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    text = json.dumps(summary)
    assert "no_such_scene" in text                      # the broken problem's error is recorded
    from torch_gvimp.distributed import load_results
    res = load_results(out)
    assert len(res) == 2


# ------------------------------------------------------------------------------ multi-stage strategy (issue 8)
def _success_rate_module():
    import importlib.util
    spec = importlib.util.spec_from_file_location("success_rate", ROOT / "scripts" / "success_rate.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_wam_desk_without_flags_is_what_the_success_rate_benchmark_measures(monkeypatch):
    """`torch-gvimp plan --scene wam_desk --start ... --goal ...`: the tuned arm defaults win over the
    scene's SPEC §5 suggestions, K = default_seeds, and plan_with_defaults with the robot's strategy."""
    from dataclasses import asdict

    from torch_gvimp import defaults as tgd
    sr = _success_rate_module()
    scene = tg.scenes.load("wam_desk")
    robot = tg.robots.load("wam", **scene.robot_kwargs)
    (a, b), = sr.sample_problems(robot, scene, 1, seed=0)
    setup = problem_file.load(None, {"scene": "wam_desk", "start": a.tolist(), "goal": b.tolist()})
    assert setup.spec["problem"] == tgd.problem_defaults("wam")
    assert setup.spec["planner"] == {"type": "gvi", **tgd.planner_defaults("wam")}
    assert setup.planner == tg.GVIPlanner(**tgd.planner_defaults("wam"))
    assert setup.seeds == tgd.default_seeds("wam") == 4
    assert setup.strategy == tgd.strategy_defaults("wam") and setup.strategy_name == "defaults"
    assert setup.spec["strategy"] == {k: v for k, v in asdict(tgd.strategy_defaults("wam")).items() if k != "seeds"}
    ref = sr.make_problem(robot, scene, a, b, torch.float64)           # the benchmark's problem
    p = setup.problem
    for k in ("n_states", "total_time", "qc", "sigma_obs", "epsilon", "boundary_cov", "goal_cov", "interpolation",
              "epsilon_fade"):
        assert getattr(p, k) == getattr(ref, k), k
    assert p.epsilon_fade == tgd.problem_defaults("wam")["epsilon_fade"] > 0
    assert p.joint_limit_factor.margin == ref.joint_limit_factor.margin == tgd.problem_defaults("wam")["limit_margin"]
    assert torch.equal(p.start_state, ref.start_state) and torch.equal(p.goal_state, ref.goal_state)
    # a file and a flag still win over the defaults
    over = problem_file.load(None, {"scene": "wam_desk", "start": a.tolist(), "goal": b.tolist(),
                                    "planner.iterations": 5, "problem.n_states": 12, "problem.epsilon_fade": 0.0})
    assert over.planner.iterations == 5 and over.problem.n_states == 12 and over.problem.epsilon_fade == 0.0
    # the plan: plan_with_defaults(problem, seeds=4, planner, generator, strategy, init_mean = its own seeds)
    seen = {}

    class Stop(Exception):
        pass

    def fake(problem, **kw):
        seen.update(kw, problem=problem)
        raise Stop

    monkeypatch.setattr(tgd, "plan_with_defaults", fake)
    with pytest.raises(Stop):
        workflow.solve(setup)
    assert seen["problem"] is setup.problem and seen["planner"] is setup.planner and seen["seeds"] == 4
    assert seen["strategy"] == tgd.strategy_defaults("wam")
    assert torch.equal(seen["init_mean"], seeds.for_strategy(setup.problem, 4, torch.Generator().manual_seed(0), setup.strategy))


def test_setup_solve_equals_plan_with_defaults_called_directly():
    from torch_gvimp import defaults as tgd
    setup = problem_file.load(None, {"scene": "narrow_gap", "seeds": 2, "planner.iterations": 3})
    r = workflow.solve(setup)
    ref = tgd.plan_with_defaults(setup.problem, seeds=2, planner=setup.planner, generator=torch.Generator().manual_seed(0))
    assert torch.equal(r.mean, ref.mean)
    assert r.report.best_index == ref.report.best_index
    assert [s.stage for s in r.report.stages] == [s.stage for s in ref.report.stages]
    assert r.problem is setup.problem                                  # the problem the spec rebuilds


def test_default_cli_plan_runs_plan_with_defaults(tmp_path, capsys, monkeypatch):
    from torch_gvimp import defaults as tgd
    monkeypatch.chdir(tmp_path)
    assert cli.main(["plan", "--scene", "narrow_gap", "--iterations", "3", "--out", "d.npz", "--quiet"]) == 0
    out = flat(capsys.readouterr().out)
    summary = json.loads((tmp_path / "d.json").read_text())
    st = summary["report"]
    stages = st["stages"]
    assert stages[0]["stage"] == "plan 0" and stages[0]["iterations"] == 3
    assert "Stages of torch_gvimp.defaults.plan_with_defaults: plan 0 (3 it" in out
    assert summary["problem"]["strategy"]["restarts"] == tgd.strategy_defaults("point2d").restarts
    assert summary["problem"]["seeds"] == 1                              # point robots: 1 seed by default
    assert summary["best"] == st["best_index"] == summary["solutions"][0]["index"]
    assert summary["passed"] == st["passed"] == st["own_check"]["passed"][st["best_index"]]
    assert summary["batch"] == len(st["own_check"]["passed"]) == stages[-1]["rows"][1]
    assert f"Best plan {st['best_index']}" in out
    back = load_result(tmp_path / "d.npz")
    assert back.problem.interpolation == summary["problem"]["problem"].get("interpolation", 0)
    assert cli.main(["show", "d.npz"]) == 0
    assert f"Best plan {st['best_index']}" in flat(capsys.readouterr().out)


def test_strategy_plain_is_the_single_batched_solve(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.yaml").write_text("scene: narrow_gap\nplanner: {iterations: 3}\nstrategy: {restarts: 0}\n")
    assert cli.main(["plan", "s.yaml", "--strategy", "plain", "--out", "p.npz", "--quiet"]) == 0   # the flag wins
    out = flat(capsys.readouterr().out)
    assert "Stages" not in out and "own check" not in out
    summary = json.loads((tmp_path / "p.json").read_text())
    assert summary["problem"]["strategy"] == "plain"
    assert summary["report"] is None and "passed" not in summary
    assert summary["batch"] == 1 and summary["iterations"] == 3
    setup = problem_file.load(tmp_path / "s.yaml", {"strategy": "plain"})
    assert setup.strategy is None and setup.seeds == 1
    assert torch.equal(load_result(tmp_path / "p.npz").mean, setup.planner.solve(setup.problem).mean)
    # a URDF arm under plain keeps the old default of one seed
    assert problem_file.load(None, {"scene": "one_obstacle", "strategy": "plain"}).seeds == 1
    assert problem_file.load(None, {"scene": "one_obstacle"}).seeds == 4


def test_restart_rows_are_labelled_and_saved_results_cope(tmp_path, capsys, monkeypatch):
    """K·rounds rows: init kinds for the first K, 'restart r' beyond; save, show and plot work."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "r.yaml").write_text("scene: narrow_gap\nplanner: {iterations: 1}\n"
                                     "strategy: {restarts: 1, polish_iterations: 0, map_rescue: false, global_seeds: false}\n")
    assert cli.main(["plan", "r.yaml", "--out", "r.npz", "--plot", "r.png"]) == 0
    cap = capsys.readouterr()
    summary = json.loads((tmp_path / "r.json").read_text())
    assert summary["batch"] == 2 and [s["stage"] for s in summary["report"]["stages"]] == ["plan 0", "plan 1"]
    kinds = {i: s["kind"] for s in summary["solutions"] for i in [s["index"]]}
    members = sorted(i for s in summary["solutions"] for i in s["members"])
    assert members == [0, 1]
    assert kinds.get(0, "line") == "line" and kinds.get(1, "restart 1") == "restart 1"
    assert explore.result_kinds(load_result(tmp_path / "r.npz")) == ["line", "restart 1"]
    assert "Traceback" not in cap.err and "restart 1 of at most 1 (1 plan)" in cap.err   # the bar names the round
    # the progress bar through the same plan: it names the restart and never runs past its total
    setup = problem_file.load(tmp_path / "r.yaml")
    bar = cli._Progress(setup.planner, setup.seeds, enabled=True, rounds=setup.strategy.restarts + 1)
    r = workflow.solve(setup, callback=bar)
    assert setup.planner.callback is None                              # the setup's planner is not changed
    plan_its = sum(s.iterations for s in r.report.stages if s.stage.startswith("plan"))
    assert bar.bar.n == plan_its == 2 and bar.bar.total == 2
    assert "restart 1 of at most 1" in bar.bar.desc
    bar.close()
    assert (tmp_path / "r.png").read_bytes()[:4] == b"\x89PNG"
    assert cli.main(["show", "r.npz"]) == 0
    assert f"Best plan {summary['best']}" in flat(capsys.readouterr().out)


def test_a_plan_failing_the_own_check_is_reported_as_failed(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "f.yaml").write_text("scene: narrow_gap\nplanner: {iterations: 1}\n"
                                     "strategy: {restarts: 0, polish_iterations: 0, map_rescue: false}\n")
    assert cli.main(["plan", "f.yaml", "--json", "f.json", "--quiet"]) == 0
    out = flat(capsys.readouterr().out)
    summary = json.loads((tmp_path / "f.json").read_text())
    assert summary["passed"] is False
    pen = -summary["report"]["own_check"]["clearance"][summary["best"]]
    assert pen > 0
    assert "FAILED the planner's own collision check" in out
    assert f"worst penetration {pen:.3g}" in out
    assert "success yes" not in out and "collision free yes" not in out


def test_bad_strategy_exits_2_with_one_line(files, capsys, monkeypatch):
    monkeypatch.chdir(files)
    (files / "typo.yaml").write_text("scene: narrow_gap\nstrategy: {restarst: 0}\n")
    (files / "neg.yaml").write_text("scene: narrow_gap\nstrategy: {restarts: -1}\n")
    (files / "k.yaml").write_text("scene: narrow_gap\nstrategy: {seeds: 3}\n")
    (files / "list.yaml").write_text("scene: narrow_gap\nstrategy: [plain]\n")
    cases = {
        ("typo.yaml",): ["typo.yaml: strategy: unknown strategy field 'restarst' (did you mean 'restarts'?); known: init,",
                         "polish_iterations", "map_rescue"],
        ("neg.yaml",): ["neg.yaml: strategy.restarts: must be an integer >= 0, got -1"],
        ("k.yaml",): ["k.yaml: strategy.seeds:", "top-level seeds: key (--seeds)"],
        ("list.yaml",): ["list.yaml: strategy: expected plain, defaults or a mapping of strategy fields"],
        ("--scene", "narrow_gap", "--strategy", "plian"): ["--strategy: unknown strategy 'plian' (did you mean 'plain'?)"],
    }
    for argv, needles in cases.items():
        assert cli.main(["plan", *argv, "--iterations", "1", "--quiet"]) == 2, argv
        cap = capsys.readouterr()
        err = cap.err.strip()
        assert err.startswith("torch-gvimp: error: ") and "\n" not in err and cap.out == "", err
        for n in needles:
            assert n in err, (n, err)
