"""Joint- and velocity-limit factors (GPMP2's limit factors) for both planners."""
import torch

import torch_gvimp as tg
from torch_gvimp.factors import JointLimitFactor, VelocityLimitFactor

f64 = torch.float64


def far_sdf3():
    return tg.SDFGrid(torch.full((4, 4, 4), 100.0, dtype=f64), origin=(-10.0,) * 3, cell_size=10.0)


def bowed_wam_problem(planner_margin=0.05):
    wam = tg.robots.load("wam")
    start = torch.tensor([0.0, 0.5, 0.0, 2.9, 0.0, 0.0, 0.0], dtype=f64)
    goal = torch.tensor([1.0, 0.5, 0.5, 3.0, 0.5, 0.0, 0.5], dtype=f64)
    p = tg.Problem(wam, far_sdf3(), start, goal, n_states=20, total_time=4.0, qc=0.8, sigma_obs=2e-4, epsilon=0.15,
                   limit_margin=planner_margin)
    init = p.straight_line()
    init[0, :, 3] += 0.6 * torch.sin(torch.linspace(0, torch.pi, 20, dtype=f64))   # joint 4 bowed over 3.1
    return p, init


def test_limit_factor_residuals():
    f = JointLimitFactor([-1.0, -2.0], [1.0, float("inf")], margin=0.1, sigma=0.25)
    q = torch.tensor([[0.0, 5.0], [1.2, -2.5], [-0.95, 0.0]], dtype=f64)
    e = f.residual(q)
    expected = torch.tensor([[0.0, 0.0], [0.3, 0.6], [0.05, 0.0]], dtype=f64) / 0.5
    assert torch.allclose(e, expected)
    v = VelocityLimitFactor(2, 1.5, sigma=0.04)
    x = torch.tensor([[0.0, 0.0, 2.0, -1.0], [0.0, 0.0, -3.0, 1.5]], dtype=f64)
    assert torch.allclose(v.residual(x), torch.tensor([[0.5, 0.0], [1.5, 0.0]], dtype=f64) / 0.2)


def test_limits_are_on_by_default_for_urdf_robots_only():
    wam = tg.robots.load("wam")
    p = tg.Problem(wam, far_sdf3(), [0.0] * 7, [0.1] * 7)
    assert [f.name for f in p.state_factors] == ["collision", "limits"]
    assert torch.equal(p.joint_limit_factor.upper, wam.joint_limits[1])
    p2 = tg.Problem(wam, far_sdf3(), [0.0] * 7, [0.1] * 7, joint_limits=None)
    assert [f.name for f in p2.state_factors] == ["collision"]
    pt = tg.Problem(tg.PointRobot(dim=3, radius=0.1), far_sdf3(), [0.0] * 3, [1.0] * 3)
    assert [f.name for f in pt.state_factors] == ["collision"]


def test_gvi_plan_ends_inside_the_joint_range():
    p, init = bowed_wam_problem()
    lo, hi = p.robot.joint_limits
    assert (init[0, :, 3] > hi[3]).any()                       # the initialisation leaves joint 4's range
    r = tg.GVIPlanner(temperature=10.0, high_temperature=100.0, low_temp_iterations=20, iterations=30,
                      step_size=0.35).solve(p, init_mean=init)
    q = r.mean[0, :, :7]
    assert ((q >= lo) & (q <= hi)).all()
    xs = r.sample(2000, generator=torch.Generator().manual_seed(0))[0, :, :, :7]
    inside = ((xs >= lo) & (xs <= hi)).all(-1).double().mean()
    assert inside >= 0.99, inside                               # 99 % of sampled configurations within the range


def test_gpmp2_plan_ends_inside_the_joint_range():
    p, init = bowed_wam_problem()
    lo, hi = p.robot.joint_limits
    r = tg.GPMP2(iterations=50).solve(p, init_mean=init)
    q = r.mean[0, :, :7]
    assert ((q >= lo + 0.05 - 1e-3) & (q <= hi - 0.05 + 1e-3)).all()


def test_velocity_limit_bounds_the_plan_speed():
    sdf = tg.SDFGrid(torch.full((4, 4), 100.0, dtype=f64), origin=(-10.0, -10.0), cell_size=10.0)
    kw = dict(n_states=10, total_time=1.0, qc=0.8, sigma_obs=0.01, epsilon=0.1)
    free = tg.Problem(tg.PointRobot(dim=2, radius=0.1), sdf, [0.0, 0.0], [4.0, 0.0], **kw)
    lim = tg.Problem(tg.PointRobot(dim=2, radius=0.1), sdf, [0.0, 0.0], [4.0, 0.0], velocity_limit=5.0,
                     velocity_sigma=1e-4, **kw)
    g = tg.GPMP2(iterations=50)
    v_free = g.solve(free).mean[0, :, 2].abs().max()
    v_lim = g.solve(lim).mean[0, :, 2].abs().max()
    assert v_free > 5.5 and v_lim < 5.2, (v_free, v_lim)
