"""The GP prior's mean (``Problem.prior_mean``) and the straightening of the plan handed out
(``Strategy.straighten``)."""
import warnings

import pytest
import torch

import torch_gvimp as tg
from torch_gvimp import defaults as tgd

from test_plan_stages import WALL, WALL_S, wall_problem

PLAIN = dict(time_budget=0)


def smoothness(p, mean):
    """∫‖q̈‖² of the cubic Hermite curves through the support states of means (B, N, D) → (B,)."""
    n, h = p.dof, p.dt
    q, v = mean[..., :n], mean[..., n:]
    dq = q[:, 1:] - q[:, :-1]
    a0 = (6 * dq - h * (4 * v[:, :-1] + 2 * v[:, 1:])) / h ** 2
    a1 = (-6 * dq + h * (2 * v[:, :-1] + 4 * v[:, 1:])) / h ** 2
    return (h / 3 * (a0 * a0 + a0 * a1 + a1 * a1)).sum((1, 2))


def test_prior_mean_is_the_rest_to_rest_cubic_and_zeroes_the_prior_gradient():
    w = wall_problem(1.05)
    kw = dict(tgd.problem_defaults(w.robot), boundary_cov=1e-10)        # ends held as the 3-D arms hold them
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = tg.Problem(w.robot, w.sdf, w.start_state[0, :2], w.goal_state[0, :2], **kw)
    m = p.prior_mean(2)
    assert m.shape == (2, p.n_states, p.state_dim)
    scale = float(p.prior_gradient(p.straight_line(1)).abs().max())
    assert float(p.prior_gradient(m).abs().max()) < 1e-9 * scale          # the minimiser, to round-off
    s = torch.linspace(0, 1, p.n_states, dtype=p.dtype)[:, None]
    q0, q1 = p.start_state[0, :2], p.goal_state[0, :2]
    cubic_q = q0 + (q1 - q0) * (3 * s ** 2 - 2 * s ** 3)
    cubic_v = (q1 - q0) * (6 * s - 6 * s ** 2) / p.total_time
    torch.testing.assert_close(m[0, :, :2], cubic_q, atol=1e-6, rtol=0)
    torch.testing.assert_close(m[0, :, 2:], cubic_v, atol=1e-6, rtol=0)
    # the least ∫‖q̈‖² of any trajectory between the ends: less than the constant-velocity line's
    # corners and than a perturbed copy of itself
    bumped = m[:1].clone()
    bumped[0, 5:9, 1] += 0.1
    assert float(smoothness(p, m[:1])) < float(smoothness(p, bumped))
    assert float(smoothness(p, m[:1])) == pytest.approx(12 * float((q1 - q0).square().sum()) / p.total_time ** 3,
                                                        rel=1e-4)


def test_a_plan_the_straight_path_clears_is_handed_out_as_the_prior_mean():
    """A goal 5 cm right of a wall, reached along y = 0 from the right: the line is clear, so the
    straightened plan is the prior's mean itself (s = 1), it passes the own check, is smoother
    than the plan GVI-MP found (its hinge at ε = 0.7 holds the approach off the wall), keeps that
    plan's precision, and the rows before it are the unstraightened result's."""
    p = wall_problem(1.05)
    plain = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0), strategy=PLAIN)
    r = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0), strategy=dict(PLAIN, straighten=4))
    assert plain.report.passed and r.report.passed
    k, b = len(plain.mean), plain.report.best_index
    last = r.report.stages[-1]
    assert last.stage == "straighten" and last.rows == (k, k + 1) and r.report.best_index == k
    assert torch.equal(r.mean[:k], plain.mean)
    torch.testing.assert_close(r.mean[k], p.prior_mean()[0])
    torch.testing.assert_close(r.precision.diag[k], plain.precision.diag[b])
    assert float(smoothness(p, r.mean[k:])) < float(smoothness(p, plain.mean[b:b + 1]))
    assert bool(tgd._strategy_check(p, r.mean[k:], tgd._strategy(p, PLAIN)).passed[0])


def test_around_a_wall_the_plan_moves_toward_the_prior_mean_as_far_as_the_own_check_allows():
    """Behind the wall the prior's mean runs through it: of s = 1, 7/8, …, 1/8 the largest s whose
    mean μ + s (m − μ) passes the own check is handed out, every larger s fails it, and with one
    candidate (s = 1, through the wall) nothing is straightened."""
    p = wall_problem(-4.0)
    st = tgd._strategy(p, PLAIN)
    plain = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0), strategy=PLAIN)
    r = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0), strategy=dict(PLAIN, straighten=8))
    assert plain.report.passed and r.report.passed
    k, b = len(plain.mean), plain.report.best_index
    assert r.report.stages[-1].stage == "straighten" and r.report.best_index == k
    mu, m = plain.mean[b], p.prior_mean()[0]
    assert not bool(tgd._strategy_check(p, m[None], st).passed[0])          # the line crosses the wall
    s = torch.arange(8, 0, -1, dtype=mu.dtype) / 8
    cand = mu + s[:, None, None] * (m - mu)
    ok = tgd._strategy_check(p, cand, tgd._sloped_strategy(st)).passed
    first = int(torch.nonzero(ok)[0])
    assert 0 < first and not bool(ok[:first].any())
    torch.testing.assert_close(r.mean[k], cand[first])
    assert r.settings["straightened_from"] == b                    # the row the straightened plan came from
    assert float(smoothness(p, r.mean[k:])) < float(smoothness(p, plain.mean[b:b + 1]))
    assert "straightened_from" not in plain.settings
    one = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0), strategy=dict(PLAIN, straighten=1))
    assert "straighten" not in [x.stage for x in one.report.stages]
    assert torch.equal(one.mean, plain.mean) and one.report.best_index == b


def test_no_straightening_for_a_failed_plan():
    p = wall_problem(-4.0)
    r = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0),
                               strategy=dict(straighten=4, time_budget=1e-6))
    assert [s.stage for s in r.report.stages] == ["plan 0"]
    with pytest.raises(tg.checks.SettingError, match="straighten"):
        tgd.Strategy(straighten=-1)


def test_the_straight_path_may_leave_a_tight_goal_but_not_slide_along_its_contact():
    """A goal 1 cm into the wall (tolerated), reached from 4 m up along it: the prior's mean slides
    down the wall into the goal. The plain own check passes it (no sphere nearer than at the goal,
    fading to the margin), so with ``straighten_slope`` 0 it is handed out; with 0.5 it is refused
    (near the goal the sphere moves 4 m along the wall per 0.6 m away from it), and of s = 1, 7/8,
    …, 1/8 the largest s that leaves the contact fast enough is handed out, every larger s fails,
    and it is still smoother than the plan it straightens."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = tg.PointRobot(dim=2, radius=0.5)
        p = tg.Problem(robot, tg.SDFGrid.from_boxes(WALL, WALL_S, origin=(-8, -8), shape=(321, 321), cell_size=0.05),
                       torch.tensor([1.6, 4.0], dtype=torch.float64), torch.tensor([0.99, 0.0], dtype=torch.float64),
                       **tgd.problem_defaults(robot))
    assert float(p.boundary_clearance()["goal"]) == pytest.approx(-0.01, abs=2e-3)
    m = p.prior_mean()[0]
    slid = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0),
                                  strategy=dict(PLAIN, straighten=8, straighten_slope=0.0))
    assert slid.report.stages[-1].stage == "straighten"
    torch.testing.assert_close(slid.mean[slid.report.best_index], m)
    st = tgd._strategy(p, dict(PLAIN, straighten=8))
    assert st.straighten_slope == 0.5 and st.boundary_slope == 0.0
    sst = tgd._sloped_strategy(st)
    assert sst.boundary_slope == 0.5 and not bool(tgd._strategy_check(p, m[None], sst).passed[0])
    r = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0), strategy=dict(PLAIN, straighten=8))
    plain = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0), strategy=PLAIN)
    k, b = len(plain.mean), plain.report.best_index
    assert r.report.stages[-1].stage == "straighten" and r.report.best_index == k
    mu = plain.mean[b]
    s = torch.arange(8, 0, -1, dtype=mu.dtype) / 8
    cand = mu + s[:, None, None] * (m - mu)
    ok = tgd._strategy_check(p, cand, sst).passed
    first = int(torch.nonzero(ok)[0])
    assert 0 < first and not bool(ok[:first].any())
    torch.testing.assert_close(r.mean[k], cand[first])
    assert r.settings["straightened_from"] == b                    # the row the straightened plan came from
    assert float(smoothness(p, r.mean[k:])) < float(smoothness(p, plain.mean[b:b + 1]))
    assert "straightened_from" not in plain.settings
    with pytest.raises(tg.checks.SettingError, match="straighten_slope"):
        tgd.Strategy(straighten_slope=-0.1)


def _tight_goal_problem(start_x: float, start_y: float = 4.0):
    """A point robot (radius 0.5) to a goal 1 cm into the wall x ≤ 0.5 (tolerated), from (start_x,
    start_y): the straight path leaves the goal's contact at the slope (start_x − 0.99) / its length."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = tg.PointRobot(dim=2, radius=0.5)
        return tg.Problem(robot, tg.SDFGrid.from_boxes(WALL, WALL_S, origin=(-8, -8), shape=(321, 321), cell_size=0.05),
                          torch.tensor([start_x, start_y], dtype=torch.float64),
                          torch.tensor([0.99, 0.0], dtype=torch.float64), **tgd.problem_defaults(robot))


@pytest.mark.parametrize("a, kept", [(0.1, 0.05), (0.25, 0.15), (0.5, 0.3), (1.5, 0.5)])
def test_the_slope_a_mean_keeps_is_the_largest_step_below_its_slope_off_the_contact(a, kept):
    """The straight path from (0.99 + 4a, 4) leaves the goal's contact by a/√(1 + a²) per unit it
    moves (0.0995, 0.243, 0.447, 0.832): of straighten_slope × (1, 0.6, 0.3, 0.1) = 0.5, 0.3, 0.15,
    0.05 it keeps the largest below that, passing the own check at that slope and failing above."""
    p = _tight_goal_problem(0.99 + 4 * a)
    st = tgd._strategy(p, dict(PLAIN, straighten=8))
    m = p.prior_mean()
    assert tgd.SLOPE_STEPS == (1.0, 0.6, 0.3, 0.1) and st.straighten_slope == 0.5
    assert tgd._kept_slope(p, m[0], st) == pytest.approx(kept)
    assert bool(tgd._strategy_check(p, m, tgd._sloped_strategy(st, kept)).passed[0])
    above = [k for k in (0.05, 0.15, 0.3, 0.5) if k > kept + 1e-9]
    assert not any(bool(tgd._strategy_check(p, m, tgd._sloped_strategy(st, k)).passed[0]) for k in above)


def test_a_plan_that_leaves_its_goal_at_a_slope_may_be_straightened_to_a_path_that_keeps_it():
    """The plan μ (given as the initial mean, 0 iterations) is the straight path with a bump away
    from the wall in the middle; near the goal it is the straight path, which leaves the contact
    at slope 0.243 (keeps 0.15, below straighten_slope 0.5). Checked at 0.5, as before session 16,
    the straight path fails and no candidate passes; checked at the slope μ keeps, the straight
    path passes and is handed out."""
    p = _tight_goal_problem(1.99)
    m = p.prior_mean()[0]
    s = torch.linspace(0, 1, p.n_states, dtype=m.dtype)
    mu = m.clone()
    mu[:, 0] += torch.sin(torch.pi * s) ** 6                                   # 1 m off the wall at mid-way
    mu[:, 2] += 6 * torch.sin(torch.pi * s) ** 5 * torch.cos(torch.pi * s) * torch.pi / p.total_time
    st = tgd._strategy(p, dict(PLAIN, straighten=4))
    assert bool(tgd._strategy_check(p, mu[None], st).passed[0])
    assert tgd._kept_slope(p, mu, st) == pytest.approx(0.15)
    sc = torch.arange(4, 0, -1, dtype=mu.dtype) / 4
    cand = mu + sc[:, None, None] * (m - mu)
    assert not bool(tgd._strategy_check(p, cand, tgd._sloped_strategy(st)).passed.any())
    r = tgd.plan_with_defaults(p, planner=tg.GVIPlanner(iterations=0), init_mean=mu[None],
                               strategy=dict(PLAIN, straighten=4, seeds=1))
    assert [x.stage for x in r.report.stages] == ["plan 0", "straighten"]
    assert torch.equal(r.mean[0], mu) and r.report.passed and r.report.best_index == 1
    torch.testing.assert_close(r.mean[1], m)
    assert float(smoothness(p, r.mean[1:])) < float(smoothness(p, mu[None]))
