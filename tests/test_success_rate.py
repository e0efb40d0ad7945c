"""scripts/success_rate.py (issue 8): the hard-problem sampler's rules, the independent checker, a
tiny benchmark run; and torch_gvimp.defaults' own check and seeds."""
import importlib.util
import json
from pathlib import Path

import pytest
import torch

import torch_gvimp as tg
from torch_gvimp import defaults as tgd
from torch_gvimp.sdf import box_signed_distance

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def sr():
    spec = importlib.util.spec_from_file_location("success_rate", ROOT / "scripts" / "success_rate.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def wam_desk():
    return tg.scenes.load("wam_desk"), tg.robots.load("wam")


def _clearance(robot, boxes, q):
    """Exact sphere clearance written out again: min_j (box distance of c_j − r_j)."""
    c = robot.sphere_centers(q.to(torch.float64))
    return (box_signed_distance(c, *boxes) - robot.radii).amin(-1)


@pytest.mark.parametrize("robot_name,scene_name", [("wam", "wam_desk"), ("planar_2link", "one_obstacle"),
                                                   ("point2d", "multi_obstacle_entropy2")])
def test_sampler_rules(sr, robot_name, scene_name):
    scene = tg.scenes.load(scene_name)
    robot = tg.robots.load(robot_name, **(scene.robot_kwargs if robot_name == scene.robot else {}))
    pairs = sr.sample_problems(robot, scene, 6, seed=3)
    assert len(pairs) == 6
    if robot.joint_limits is not None:
        lo, hi = robot.joint_limits
    else:
        lo, hi = (b + s * float(robot.radii.max()) for b, s in zip(scene.sdf.bounds, (1, -1)))
    mid, half = (lo + hi) / 2, 0.45 * (hi - lo)
    s = torch.linspace(0, 1, 40, dtype=torch.float64)[:, None]
    for a, b in pairs:
        for q in (a, b):
            assert ((q >= mid - half) & (q <= mid + half)).all()          # inside 90 % of the limits
        ends = _clearance(robot, scene.boxes, torch.stack([a, b]))
        assert (ends >= 0.05).all()                                      # both 5 cm clear
        line = a + s * (b - a)
        assert (_clearance(robot, scene.boxes, line) < 0).any()          # the straight line collides
    again = sr.sample_problems(robot, scene, 6, seed=3)
    assert all(torch.equal(a, c) and torch.equal(b, d) for (a, b), (c, d) in zip(pairs, again))   # deterministic


def test_checker_flags_the_straight_line_through_the_desk_and_passes_a_free_path(sr, wam_desk):
    scene, robot = wam_desk
    (a, b), = sr.sample_problems(robot, scene, 1, seed=0)
    N, T = 25, 4.0
    s = torch.linspace(0, 1, N, dtype=torch.float64)[:, None]
    line = torch.cat([a + s * (b - a), ((b - a) / T).expand(N, -1)], -1)[None]
    v = sr.check_plans(robot, scene.boxes, line, T)
    assert not v["collision_free"].item() and not v["success"].item()
    assert v["clearance"].item() < 0                                     # reported as a penetration depth
    # arm straight up, swinging its base joint behind the robot: far from the desk and the shelf
    q0 = torch.tensor([2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], dtype=torch.float64)
    q1 = torch.tensor([-2.0, 0.0, 0.0, 0.3, 0.0, 0.5, 1.0], dtype=torch.float64)
    assert _clearance(robot, scene.boxes, torch.stack([q0, q1])).min() > 0.2
    free = torch.cat([q0 + s * (q1 - q0), ((q1 - q0) / T).expand(N, -1)], -1)[None]
    v = sr.check_plans(robot, scene.boxes, free, T)
    assert v["success"].item() and v["clearance"].item() > 0.1
    assert v["limit_violation"].item() == 0
    # the same path pushed out of joint 2's limits is flagged (limits, not collisions)
    out = free.clone()
    out[0, 10:15, 1] = 2.2
    v = sr.check_plans(robot, scene.boxes, out, T)
    assert not v["in_limits"].item() and not v["success"].item()
    assert v["limit_violation"].item() == pytest.approx(0.2, abs=0.05)


def test_checker_sees_a_collision_between_support_states(sr):
    """Two support states on either side of a box, both clear: only the GP-interpolated states
    between them hit it."""
    scene = tg.scenes.load("multi_obstacle_entropy2")                    # box (1, 0) of 10 × 5
    robot = scene.make_robot()
    T = 1.0
    q = torch.tensor([[0.0, -6.0], [0.0, 6.0]], dtype=torch.float64)
    x = torch.cat([q, ((q[1] - q[0]) / T).expand(2, -1)], -1)[None]     # (1, 2, 4), constant velocity
    assert (_clearance(robot, scene.boxes, q) > 0.5).all()
    v = sr.check_plans(robot, scene.boxes, x, T)
    assert not v["collision_free"].item()
    # the deepest dense state is y = ±6/11, 2.5 − 6/11 inside the box's face, minus the radius 1.5
    assert v["clearance"].item() == pytest.approx(-(2.5 - 6 / 11) - 1.5, abs=1e-9)
    dense = sr.dense_states(x, T, 10)
    assert dense.shape == (1, 12, 4)
    assert torch.allclose(dense[0, :, 1], torch.linspace(-6, 6, 12, dtype=torch.float64), atol=1e-9)


def test_own_check_and_seed_means_stay_inside_the_limits(wam_desk):
    scene, robot = wam_desk
    p = scene.make_problem(0, robot=robot)
    seeds = tg.seeds.line_and_bridges(p, 16, 3.0, torch.Generator().manual_seed(0),
                                      base=p.straight_line(), keep_inside_limits=True)   # large perturbations
    lo, hi = robot.joint_limits
    q = seeds[..., :7]
    assert seeds.shape == (16, p.n_states, p.state_dim)
    assert torch.equal(seeds[0], p.straight_line()[0])
    assert ((q >= lo - 1e-9) & (q <= hi + 1e-9)).all()
    check = tgd.own_check(p, p.straight_line(), points=10)
    assert not check.passed.item() and check.clearance.item() < 0
    assert check.self_clearance is not None and check.self_clearance.item() > 0     # WAM: self-collision on, line clear of itself


def test_defaults_are_known_for_every_robot_kind():
    for name, kind in (("wam", "arm3d"), ("planar_2link", "arm2d"), ("point2d", "point")):
        assert tgd.robot_kind(name) == kind
        assert tgd.default_seeds(name) >= 1
        tg.GVIPlanner(**tgd.planner_defaults(name))                        # valid planner settings
        assert {"n_states", "total_time", "qc", "sigma_obs", "epsilon"} <= set(tgd.problem_defaults(name))


def test_tiny_benchmark_run_produces_the_table(sr, tmp_path, capsys):
    out_file = tmp_path / "sr.json"
    out = sr.main(["--robot", "point2d", "--scene", "multi_obstacle_entropy2", "--problems", "2", "--seed", "5",
                   "--seeds", "2", "--json", str(out_file), "--quiet"])
    text = capsys.readouterr().out
    for name in ("GVI-MP, 1 seed", "GVI-MP, 2 seeds", "GPMP2, 1 seed", "GPMP2, 2 seeds"):
        assert name in text
    saved = json.loads(out_file.read_text())
    assert set(saved["summary"]) == {"gvi-1", "gvi-K", "gpmp2-1", "gpmp2-K"}
    for row in saved["summary"].values():
        assert row["problems"] == 2
        for key in ("success_rate", "wall_median_s", "wall_p90_s", "clearance_median"):
            assert key in row
    assert len(saved["records"]) == 8 and len(saved["pairs"]) == 2
    assert out["summary"]["gvi-K"]["solved"] == saved["summary"]["gvi-K"]["solved"]
    for r in saved["records"]:
        assert r["success"] == (r["clearance"] >= 0 and r["in_limits"])  # a failure is never a success
        assert "end_error" in r and "ends_ok" not in r                     # point robots: reported, not judged


def test_self_contact_is_counted_against_the_plans_own_ends(sr, wam_desk):
    """A plan whose start or goal is itself in sphere self-contact (the WAM's elbow folded to 2.8 rad)
    cannot be self-collision free, however it moves: summarise counts the plans that come no nearer
    than their own ends apart, within ENDS_SELF_TOL."""
    _, robot = wam_desk
    judge = sr.self_judge(robot)
    q0 = torch.zeros(7, dtype=torch.float64)
    folded = q0.clone()
    folded[3] = 2.8
    clear = float(judge.clearance(q0[None, None]).min())
    assert clear > 0 and sr.ends_self_clearance(judge, q0, q0) == pytest.approx(clear)
    contact = sr.ends_self_clearance(judge, q0, folded)
    assert contact < -0.05 and contact == pytest.approx(float(judge.clearance(folded[None, None]).min()))
    assert sr.ends_self_clearance(None, q0, folded) == float("inf")
    base = dict(success=True, wall_s=0.1, cpu_s=0.1, clearance=0.01, collision_free=True, own_collision_free=True,
                plans=1)
    cases = [(0.01, clear), (contact, contact), (contact - 0.5 * sr.ENDS_SELF_TOL, contact),
             (contact - 0.01, contact), (-0.002, clear)]
    row = sr.summarise([dict(base, self_clearance=s, ends_self_clearance=e) for s, e in cases])
    assert row["self_collision_free"] == 1
    assert row["self_no_deeper_than_ends"] == 3          # the free one and the two at their end's contact
    assert row["ends_in_self_contact"] == 3
