"""The refinement of the plan handed out (``Strategy.refine_*``) and ``Problem.with_epsilon``."""
import warnings

import pytest
import torch

import torch_gvimp as tg
from torch_gvimp import defaults as tgd

from test_global_seeds import maze  # noqa: F401  (the 2-D maze fixture)
from test_plan_stages import wall_problem

REFINE = dict(refine_iterations=10, refine_epsilon=0.05, refine_temperature=1.0, time_budget=0)


def test_with_epsilon_is_the_problem_built_with_that_epsilon():
    p = wall_problem(1.05)
    kw = dict(tgd.problem_defaults(p.robot), epsilon=0.2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fresh = tg.Problem(p.robot, p.sdf, p.start_state[0, :2], p.goal_state[0, :2], **kw)
    q = p.with_epsilon(0.2)
    x = p.straight_line(3) + 0.3 * torch.randn(3, p.n_states, p.state_dim, dtype=p.dtype,
                                               generator=torch.Generator().manual_seed(0))
    assert torch.allclose(q.state_cost(x)["collision"], fresh.state_cost(x)["collision"])
    assert q.epsilon == 0.2 and p.epsilon == tgd.problem_defaults(p.robot)["epsilon"]
    # the original keeps its hinge: a smaller ε costs less on the same trajectories
    assert bool((q.state_cost(x)["collision"] < p.state_cost(x)["collision"]).all())
    assert p.with_epsilon(p.epsilon) is p
    with pytest.raises(tg.checks.SettingError, match="epsilon"):
        p.with_epsilon(-0.1)


def test_the_refinement_relaxes_the_plan_toward_the_prior_and_is_handed_out():
    """A point robot to a goal 5 cm from a wall, with ε = 0.7: the plan handed out keeps well off
    the wall; refined at ε = 0.05 and a lower temperature its GP prior cost drops, it passes the
    same own check and is handed out, and the rows before it are those of the unrefined plan."""
    p = wall_problem(1.05)
    plain = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0), strategy=dict(time_budget=0))
    r = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0), strategy=REFINE)
    assert plain.report.passed and r.report.passed
    k = len(plain.mean)
    last = r.report.stages[-1]
    assert last.stage == "refine" and last.rows == (k, k + 1) and r.report.best_index == k
    assert torch.equal(r.mean[:k], plain.mean)
    assert r.problem.epsilon == 0.05 and r.temperature == 1.0
    b = plain.report.best_index
    prior = lambda res, i: float(p.gp.cost(res.mean[i:i + 1])[0])  # noqa: E731
    assert prior(r, k) < 0.8 * prior(plain, b)
    st = tgd._strategy(p, REFINE)
    assert bool(tgd._strategy_check(p, r.mean[k:], st).passed[0])


def test_a_refinement_that_fails_the_own_check_is_not_handed_out():
    """Refined at ε = 0 and a low temperature, the plan relaxes onto the wall's corner and fails
    the own check's margin: the unrefined plan is handed out and the refine stage keeps no rows."""
    p = wall_problem(-4.0)                                       # behind the wall: around its end
    strategy = dict(refine_iterations=30, refine_epsilon=0.0, refine_temperature=1e-3, time_budget=0)
    plain = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0), strategy=dict(time_budget=0))
    r = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0), strategy=strategy)
    assert plain.report.passed and r.report.passed
    k = len(plain.mean)
    assert r.report.stages[-1].stage == "refine" and r.report.stages[-1].rows == (k, k)
    assert len(r.mean) == k and r.report.best_index == plain.report.best_index
    assert torch.equal(r.mean, plain.mean) and r.problem.epsilon == p.epsilon


def test_no_refinement_for_a_failed_plan_or_when_it_is_off(maze):  # noqa: F811
    r = tgd.plan_with_defaults(maze, generator=torch.Generator().manual_seed(0),
                               strategy=dict(REFINE, time_budget=1e-6))
    assert [s.stage for s in r.report.stages] == ["plan 0"] and not r.report.passed
    off = tgd.plan_with_defaults(wall_problem(1.05), generator=torch.Generator().manual_seed(0),
                                 strategy=dict(REFINE, refine_iterations=0))
    assert "refine" not in [s.stage for s in off.report.stages]
