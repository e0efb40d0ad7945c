"""Export of a plan to a controller (torch_gvimp.trajectory, `torch-gvimp export`), checked against a
GP interpolation written here from SPEC §1's formulas in numpy."""
import csv
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

import torch_gvimp as tg
from torch_gvimp.cli import main
from torch_gvimp.io import load_result, save_result
from torch_gvimp.trajectory import handed_out_index, trajectory

DATA = Path(__file__).parent / "data" / "wam_desk.npz"


# ------------------------------------------------------------------ an independent GP interpolation
def _phi(t, n):
    return np.kron(np.array([[1.0, t], [0.0, 1.0]]), np.eye(n))


def _q(t, qc, n):
    return np.kron(np.array([[t ** 3 / 3, t ** 2 / 2], [t ** 2 / 2, t]]), qc * np.eye(n))


def reference_state(mean, times_support, t, qc):
    """x(t) = Γ x_i + Ψ x_{i+1}, Ψ = Q(t − t_i) Φ(t_{i+1} − t)ᵀ Q(dt)⁻¹, Γ = Φ(t − t_i) − Ψ Φ(dt)."""
    N, D = mean.shape
    n = D // 2
    i = min(int(np.searchsorted(times_support, t, side="right")) - 1, N - 2)
    dt = times_support[i + 1] - times_support[i]
    tau = t - times_support[i]
    psi = _q(tau, qc, n) @ _phi(dt - tau, n).T @ np.linalg.inv(_q(dt, qc, n))
    gamma = _phi(tau, n) - psi @ _phi(dt, n)
    return gamma @ mean[i] + psi @ mean[i + 1]


@pytest.fixture(scope="module")
def point_result():
    sdf = tg.SDFGrid.from_boxes([[0.0, 0.5]], [[2.0, 2.0]], origin=(-5, -5), shape=(101, 101), cell_size=0.1)
    p = tg.Problem(tg.PointRobot(dim=2, radius=0.5), sdf, start=[-4, 0.2], goal=[4, 0.0], n_states=8,
                   total_time=1.75, qc=0.3)
    return tg.GVIPlanner(iterations=6).solve(p, seeds=2, generator=torch.Generator().manual_seed(0))


@pytest.fixture(scope="module")
def wam_result():
    return load_result(DATA)


def test_positions_hit_every_support_state_exactly(point_result, wam_result):
    for result, rate in ((point_result, 100.0), (point_result, 37.0), (wam_result, 100.0), (wam_result, 7.3)):
        tr = trajectory(result, rate=rate)
        b = handed_out_index(result)
        mean = result.mean[b].double().numpy()
        n = result.problem.dof
        support = result.problem.times.double().numpy()
        for i, ti in enumerate(support):
            k = np.flatnonzero(np.abs(tr.times - ti) < 1e-9)
            assert len(k) == 1, f"support time {ti} missing at rate {rate}"
            assert (tr.positions[k[0]] == mean[i, :n]).all()          # bit for bit
            assert (tr.velocities[k[0]] == mean[i, n:]).all()
        assert tr.times[0] == 0.0 and math.isclose(tr.times[-1], result.problem.total_time)
        assert np.all(np.diff(tr.times) > 0)


def test_uniform_grid_when_dt_times_rate_is_an_integer(wam_result):
    tr = trajectory(wam_result, rate=100)            # dt = 4 / 24 s: not a multiple of 10 ms
    assert len(tr.times) > 401                        # support times are merged into the 10 ms grid
    tr = trajectory(wam_result, rate=6)               # dt·rate = 1
    assert np.allclose(np.diff(tr.times), 1 / 6) and len(tr.times) == 25


def test_matches_an_independent_gp_interpolation(point_result, wam_result):
    for result in (point_result, wam_result):
        tr = trajectory(result, rate=100, seed=0)
        mean = result.mean[0].double().numpy()
        n = result.problem.dof
        support = result.problem.times.double().numpy()
        qc = float(result.problem.qc)
        ref = np.stack([reference_state(mean, support, t, qc) for t in tr.times])
        np.testing.assert_allclose(tr.positions, ref[:, :n], rtol=0, atol=1e-10)
        np.testing.assert_allclose(tr.velocities, ref[:, n:], rtol=0, atol=1e-10)
        # acceleration: central difference of the reference velocity inside each segment
        h = 1e-6
        inner = [k for k, t in enumerate(tr.times) if np.abs(support - t).min() > 10 * h]
        up = np.stack([reference_state(mean, support, tr.times[k] + h, qc)[n:] for k in inner])
        down = np.stack([reference_state(mean, support, tr.times[k] - h, qc)[n:] for k in inner])
        np.testing.assert_allclose(tr.accelerations[inner], (up - down) / (2 * h), rtol=1e-6, atol=1e-5)


def test_velocities_and_accelerations_are_derivatives(wam_result):
    tr = trajectory(wam_result, rate=2000)
    support = wam_result.problem.times.double().numpy()
    t, q, v, a = tr.times, tr.positions, tr.velocities, tr.accelerations
    k = np.arange(1, len(t) - 1)
    # central differences where both neighbours are in the same segment as the point
    seg = np.searchsorted(support, t, side="right")
    same = (seg[k - 1] == seg[k]) & (seg[k + 1] == seg[k]) & (np.abs(support[:, None] - t[k]).min(0) > 1e-9)
    k = k[same]
    h1, h2 = (t[k] - t[k - 1])[:, None], (t[k + 1] - t[k])[:, None]
    dq = ((q[k + 1] - q[k]) * h1 ** 2 + (q[k] - q[k - 1]) * h2 ** 2) / (h1 * h2 * (h1 + h2))
    dv = ((v[k + 1] - v[k]) * h1 ** 2 + (v[k] - v[k - 1]) * h2 ** 2) / (h1 * h2 * (h1 + h2))
    scale = np.abs(v).max()
    assert np.abs(dq - v[k]).max() < 1e-5 * scale        # cubic: error h²/6 · q''' only
    assert np.abs(dv - a[k]).max() < 1e-6 * np.abs(a).max()   # q̈ is linear in each segment
    # the velocity is continuous at support states (C¹ positions), the acceleration may jump
    assert np.abs(np.diff(v, axis=0)).max() < 0.01 * scale


def test_seed_default_is_the_plan_handed_out(wam_result):
    assert wam_result.settings["best_index"] == 2 and wam_result.best() != 2   # the shipped file tells them apart
    tr = wam_result.trajectory(rate=50)
    assert tr.seed == 2
    n = wam_result.problem.dof
    assert (tr.positions[0] == wam_result.mean[2, 0, :n].numpy()).all()
    assert wam_result.trajectory(rate=50, seed=1).seed == 1
    with pytest.raises(ValueError, match="seed must be a plan index"):
        wam_result.trajectory(seed=4)
    with pytest.raises(ValueError, match="rate"):
        wam_result.trajectory(rate=0)


def test_joint_names_in_urdf_order(wam_result):
    tr = trajectory(wam_result, rate=10)
    root = ET.parse(wam_result.problem.robot.urdf_path).getroot()
    moving = [j.get("name") for j in root.iter("joint") if j.get("type") != "fixed"]
    assert list(tr.joint_names) == moving and len(moving) == 7


def test_samples_are_drawn_support_states_joined_by_the_gp(wam_result):
    g = torch.Generator().manual_seed(3)
    tr = trajectory(wam_result, rate=25, samples=4, generator=g)
    drawn = wam_result.index(2).sample(4, generator=torch.Generator().manual_seed(3))[0].numpy()
    assert len(tr.samples) == 4
    support = wam_result.problem.times.double().numpy()
    n = wam_result.problem.dof
    for s, x in zip(tr.samples, drawn):
        assert (s.times == tr.times).all()
        for i, ti in enumerate(support):
            k = int(np.flatnonzero(np.abs(s.times - ti) < 1e-9)[0])
            assert (s.positions[k] == x[i, :n]).all()
        assert np.abs(s.positions - tr.positions).max() > 1e-4          # a different path


def test_writers(tmp_path, wam_result):
    tr = trajectory(wam_result, rate=20, samples=2, generator=torch.Generator().manual_seed(0))
    n, T = 7, len(tr.times)
    # YAML: ROS trajectory_msgs/JointTrajectory documents, the mean first
    docs = list(yaml.safe_load_all(open(tr.save(tmp_path / "t.yaml"))))
    assert len(docs) == 3
    msg = docs[0]
    assert set(msg) >= {"header", "joint_names", "points"} and msg["joint_names"] == list(tr.joint_names)
    assert len(msg["points"]) == T
    for k, pt in enumerate(msg["points"]):
        assert set(pt) >= {"positions", "velocities", "accelerations", "time_from_start"}
        tfs = pt["time_from_start"]
        assert isinstance(tfs["secs"], int) and 0 <= tfs["nsecs"] < 1_000_000_000
        assert abs(tfs["secs"] + 1e-9 * tfs["nsecs"] - tr.times[k]) < 1e-9
        assert pt["positions"] == tr.positions[k].tolist() and pt["velocities"] == tr.velocities[k].tolist()
    assert docs[2]["points"][3]["positions"] == tr.samples[1].positions[3].tolist()
    # JSON
    data = json.load(open(tr.save(tmp_path / "t.json")))
    assert np.array_equal(data["mean"]["positions"], tr.positions) and len(data["samples"]) == 2
    assert np.array_equal(data["samples"][0]["accelerations"], tr.samples[0].accelerations)
    # CSV: trajectory id, time, n positions, n velocities, n accelerations
    rows = list(csv.reader(open(tr.save(tmp_path / "t.csv"))))
    assert rows[0][:3] == ["trajectory", "time", f"{tr.joint_names[0]}_pos"] and len(rows[0]) == 2 + 3 * n
    body = np.array(rows[1:], dtype=float)
    assert sorted(set(body[:, 0])) == [0, 1, 2] and len(body) == 3 * T
    np.testing.assert_array_equal(body[body[:, 0] == 0, 2:2 + n], tr.positions)
    np.testing.assert_array_equal(body[body[:, 0] == 2, 2 + 2 * n:], tr.samples[1].accelerations)
    with pytest.raises(ValueError, match="end the name with"):
        tr.save(tmp_path / "t.txt")


def test_cli_export(tmp_path, capsys, point_result):
    out = tmp_path / "traj.yaml"
    assert main(["export", str(DATA), "--rate", "100", "--out", str(out), "--samples", "3"]) == 0
    docs = list(yaml.safe_load_all(open(out)))
    assert len(docs) == 4 and docs[0]["joint_names"][0] == "wam_j1"
    ref = load_result(DATA).trajectory(rate=100)
    assert docs[0]["points"][-1]["positions"] == ref.positions[-1].tolist()
    assert main(["export", str(DATA), "--out", str(tmp_path / "t.csv"), "--seed", "1"]) == 0
    rows = np.array(list(csv.reader(open(tmp_path / "t.csv")))[1:], dtype=float)
    assert (rows[:, 2:9] == load_result(DATA).trajectory(rate=100, seed=1).positions).all()
    # a saved 2-D point-robot result exports too
    save_result(point_result, tmp_path / "p.npz")
    assert main(["export", str(tmp_path / "p.npz"), "--out", str(tmp_path / "p.json"), "--rate", "40"]) == 0
    assert json.load(open(tmp_path / "p.json"))["joint_names"] == ["x", "y"]
    capsys.readouterr()
    for argv, text in ((["export", str(tmp_path / "none.npz"), "--out", str(tmp_path / "a.csv")], "no result file"),
                       (["export", str(DATA), "--out", str(tmp_path / "a.txt")], "end the name with"),
                       (["export", str(DATA), "--out", str(tmp_path / "a.csv"), "--rate", "-1"], "rate"),
                       (["export", str(DATA), "--out", str(tmp_path / "a.csv"), "--seed", "9"], "seed"),
                       (["export", str(DATA), "--out", str(tmp_path / "a.csv"), "--samples", "-2"], "samples"),
                       (["export", str(DATA), "--out", str(tmp_path / "nodir" / "a.csv")], "does not exist")):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert text in err and len(err.splitlines()) == 1 and err.startswith("torch-gvimp: error:")
