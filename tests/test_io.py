"""Saving and restoring results: every field round-trips, the problem is rebuilt, writes are atomic."""
import json
import os

import numpy as np
import pytest
import torch

import torch_gvimp as tg
from torch_gvimp import explore, problem_file, workflow
from torch_gvimp.io import load_result, read_meta, save_result, summary_path


def small_problem(dtype=torch.float64):
    sdf = tg.SDFGrid.from_boxes([[0.0, 0.0]], [[2.0, 2.0]], origin=(-5, -5), shape=(101, 101), cell_size=0.1)
    return tg.Problem(tg.PointRobot(dim=2, radius=0.5), sdf, torch.tensor([-4.0, 0.2], dtype=dtype),
                      torch.tensor([4.0, 0.0], dtype=dtype), n_states=8, sigma_obs=0.01, epsilon=0.3)


def assert_same_result(a, b):
    assert a.mean.dtype == b.mean.dtype
    assert torch.equal(a.mean, b.mean)
    assert torch.equal(a.precision.diag, b.precision.diag)
    assert torch.equal(a.precision.lower, b.precision.lower)
    assert torch.equal(a.marginal_covariances, b.marginal_covariances)
    assert (a.cov_lower is None) == (b.cov_lower is None)
    if a.cov_lower is not None:
        assert torch.equal(a.cov_lower, b.cov_lower)
    assert a.costs.keys() == b.costs.keys() and all(torch.equal(a.costs[k], b.costs[k]) for k in a.costs)
    assert a.history.keys() == b.history.keys() and all(torch.equal(a.history[k], b.history[k]) for k in a.history)
    assert torch.equal(a.converged, b.converged)
    assert (a.iterations, a.temperature, a.wall_time) == (b.iterations, b.temperature, b.wall_time)
    assert a.settings == b.settings
    pa, pb = a.problem, b.problem
    assert torch.equal(pa.start_state, pb.start_state) and torch.equal(pa.goal_state, pb.goal_state)
    for k in ("n_states", "total_time", "qc", "sigma_obs", "epsilon", "boundary_cov", "goal_cov", "interpolation", "dtype"):
        assert getattr(pa, k) == getattr(pb, k), k
    assert torch.equal(pa.sdf.values, pb.sdf.values) and torch.equal(pa.sdf.origin, pb.sdf.origin)
    assert type(pa.robot) is type(pb.robot) and torch.equal(pa.robot.radii, pb.robot.radii)
    assert torch.equal(a.collision_free, b.collision_free)
    assert torch.equal(a.clearance, b.clearance)


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_gvi_result_round_trips_every_field(tmp_path, dtype):
    r = tg.GVIPlanner(iterations=3, low_temp_iterations=2).solve(small_problem(dtype), seeds=3,
                                                                  generator=torch.Generator().manual_seed(0))
    files = save_result(r, tmp_path / "r.npz")
    assert files == {"result": str(tmp_path / "r.npz"), "summary": str(tmp_path / "r.json")}
    back = load_result(tmp_path / "r.npz")
    assert_same_result(r, back)
    assert back.sample(4, generator=torch.Generator().manual_seed(1)).shape == (3, 4, 8, 4)
    meta = read_meta(tmp_path / "r.npz")
    assert meta["torch_gvimp_version"] == tg.__version__
    assert meta["spec"]["robot"] == {"name": "point2d", "radius": 0.5}
    assert meta["stored_sdf"] is True
    summary = json.loads((tmp_path / "r.json").read_text())
    assert summary["batch"] == 3 and summary["iterations"] == r.iterations
    assert summary["collision_free"] == r.collision_free.tolist()
    assert summary["costs"]["total"] == pytest.approx(r.costs["total"].tolist())


def test_gpmp2_result_round_trips(tmp_path):
    r = tg.GPMP2(iterations=5).solve(small_problem())
    save_result(r, tmp_path / "m.npz", summary=False)
    assert not os.path.exists(summary_path(tmp_path / "m.npz"))
    back = load_result(tmp_path / "m.npz")
    assert_same_result(r, back)
    assert "damping" in back.history and back.settings["planner"] == "gpmp2"


def test_problem_file_result_rebuilds_from_its_description(tmp_path):
    setup = problem_file.load(None, {"scene": "narrow_gap", "seeds": 3, "planner.iterations": 2})
    r = workflow.solve(setup)
    sols = explore.rank(r)
    save_result(r, tmp_path / "g.npz", solutions=sols)
    with np.load(tmp_path / "g.npz") as z:
        assert "sdf.values" not in z.files               # a shipped scene is rebuilt by name
    back = load_result(tmp_path / "g.npz")
    assert_same_result(r, back)
    assert back.settings["spec"]["scene"] == {"name": "narrow_gap"}
    assert [s["index"] for s in back.solutions] == [s.index for s in sols]
    assert back.scene is not None and len(back.scene.obstacles) == 2


def test_urdf_robot_result_keeps_its_spheres(tmp_path):
    robot = tg.robots.load("planar_2link")
    scene = tg.scenes.load("one_obstacle")
    p = tg.Problem(robot, scene.sdf, torch.tensor([0.0, 0.0], dtype=torch.float64), torch.tensor([1.5, 0.0], dtype=torch.float64),
                   n_states=6, total_time=8.0, qc=1.0, sigma_obs=0.01, epsilon=0.035)
    r = tg.GVIPlanner(iterations=1, low_temp_iterations=1, temperature=1.0, high_temperature=10.0).solve(p)
    save_result(r, tmp_path / "a.npz")
    back = load_result(tmp_path / "a.npz")
    assert isinstance(back.problem.robot, tg.URDFRobot)
    assert back.problem.robot.workspace_dim == 2
    assert {k: v.tolist() for k, v in back.problem.robot.spheres.items()} == {k: v.tolist() for k, v in robot.spheres.items()}
    assert_same_result(r, back)


def test_moved_urdf_gives_a_warning_and_no_problem(tmp_path):
    import shutil
    src = tg.robots.robots_dir() / "planar_2link"
    shutil.copytree(src, tmp_path / "arm")
    robot = tg.URDFRobot(tmp_path / "arm" / "planar_2link.urdf", spheres=tmp_path / "arm" / "spheres.yaml", workspace_dim=2)
    p = tg.Problem(robot, tg.scenes.load("one_obstacle").sdf, [0.0, 0.0], [1.5, 0.0], n_states=5)
    r = tg.GVIPlanner(iterations=1).solve(p)
    save_result(r, tmp_path / "a.npz")
    shutil.rmtree(tmp_path / "arm")
    with pytest.warns(UserWarning, match="could not rebuild the problem"):
        back = load_result(tmp_path / "a.npz")
    assert back.problem is None
    assert torch.equal(back.mean, r.mean)


def test_an_interrupted_write_leaves_no_file(tmp_path, monkeypatch):
    r = tg.GVIPlanner(iterations=1).solve(small_problem())
    save_result(r, tmp_path / "keep.npz")
    before = (tmp_path / "keep.npz").read_bytes()

    def interrupted(fh, **arrays):
        fh.write(b"PK\x03\x04 half an archive")
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez_compressed", interrupted)
    with pytest.raises(KeyboardInterrupt):
        save_result(r, tmp_path / "new.npz")
    with pytest.raises(KeyboardInterrupt):
        save_result(r, tmp_path / "keep.npz")
    assert not (tmp_path / "new.npz").exists() and not (tmp_path / "new.json").exists()
    assert (tmp_path / "keep.npz").read_bytes() == before          # the old result is untouched
    assert sorted(os.listdir(tmp_path)) == ["keep.json", "keep.npz"]  # no temporary files left


def test_load_result_rejects_what_is_not_a_result(tmp_path):
    with pytest.raises(FileNotFoundError, match="no result file at"):
        load_result(tmp_path / "none.npz")
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(ValueError, match="not a torch_gvimp result"):
        load_result(tmp_path / "other.npz")
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(ValueError, match="not a readable .npz result"):
        load_result(tmp_path / "text.npz")
