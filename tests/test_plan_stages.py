"""plan_with_defaults' stages for hard and tight problems (issue 14 points 6–8): the own check's
tolerance of a tight end, the global-seed round, the time budget."""
import warnings

import pytest
import torch

import torch_gvimp as tg
from torch_gvimp import defaults as tgd

from test_global_seeds import exact_clearance, maze  # noqa: F401  (the 2-D maze fixture)

WALL = torch.tensor([[0.0, 0.0]], dtype=torch.float64)       # a wall x ∈ [−0.5, 0.5], y ∈ [−5, 5]
WALL_S = torch.tensor([[1.0, 10.0]], dtype=torch.float64)


#: the stages of these tests without the clock, the MAP or the polish: round 0, the global round, one restart
PLAIN_STAGES = dict(time_budget=0, map_rescue=False, polish_iterations=0, restarts=1)


def wall_problem(goal_x: float):
    """A point robot (radius 0.5) from x = 4 to a goal at goal_x right of the wall: its sphere
    clearance at the goal is goal_x − 1 (negative: in contact)."""
    sdf = tg.SDFGrid.from_boxes(WALL, WALL_S, origin=(-8, -8), shape=(321, 321), cell_size=0.05)
    robot = tg.PointRobot(dim=2, radius=0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return tg.Problem(robot, sdf, torch.tensor([4.0, 0.0], dtype=torch.float64),
                          torch.tensor([goal_x, 0.0], dtype=torch.float64), **tgd.problem_defaults(robot))


def wam_far_from_everything(goal):
    """The WAM (self-collision on, its kind's defaults, float64) from q = 0 to ``goal`` in a scene
    whose obstacles are 100 m away: only its own sphere pairs can fail the own check."""
    from test_limits import far_sdf3
    f64 = torch.float64
    wam = tg.robots.load("wam")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return tg.Problem(wam, far_sdf3(), torch.zeros(7, dtype=f64), torch.tensor(goal, dtype=f64),
                          **tgd.problem_defaults(wam))


def straight_x(p, xs):
    """A mean (1, N, 4) along y = 0 through the x positions xs (N,), zero velocities."""
    q = torch.stack([xs, torch.zeros_like(xs)], -1)
    return torch.cat([q, torch.zeros_like(q)], -1)[None]


def test_own_check_tolerates_a_tight_goal_but_never_deeper_nor_later():
    p = wall_problem(0.99)                                         # goal 1 cm in contact
    N = p.n_states
    assert float(p.boundary_clearance()["goal"]) == pytest.approx(-0.01, abs=2e-3)
    away = straight_x(p, torch.linspace(4.0, 0.99, N, dtype=torch.float64))
    strict = tgd.own_check(p, away, points=10)
    tolerant = tgd.own_check(p, away, points=10, boundary_depth=0.02, boundary_fade=0.2)
    assert not bool(strict.passed[0]) and bool(tolerant.passed[0])
    # deeper than the goal just before it: refused even with the tolerance
    deeper = away.clone()
    deeper[0, -2, 0] = 0.95
    assert not bool(tgd.own_check(p, deeper, points=10, boundary_depth=0.02).passed[0])
    # the goal's contact depth at mid-trajectory (outside the fade): refused
    mid = away.clone()
    mid[0, N // 2, 0] = 0.995
    assert bool(tgd.own_check(p, mid, points=0, boundary_depth=0.02, boundary_fade=0.1).passed[0]) is False
    # a goal deeper than boundary_depth is not tolerated
    deep = wall_problem(0.95)
    path = straight_x(deep, torch.linspace(4.0, 0.95, N, dtype=torch.float64))
    assert not bool(tgd.own_check(deep, path, points=10, boundary_depth=0.02).passed[0])


def test_with_a_boundary_slope_a_sphere_may_leave_a_tight_goal_but_not_slide_along_the_wall():
    """Goal 1 cm into the wall, the tolerance over the whole duration (fade 1): the straight
    approach away from the wall passes at slope 0.5 (its clearance grows as fast as it moves);
    a path whose last segment slides 10 cm along the wall at the goal's depth passes at slope 0
    and is refused at slope 0.5."""
    p = wall_problem(0.99)
    N = p.n_states
    away = straight_x(p, torch.linspace(4.0, 0.99, N, dtype=torch.float64))
    slide = away.clone()
    slide[0, -2, :2] = torch.tensor([0.99, 0.1], dtype=torch.float64)
    kw = dict(points=10, boundary_depth=0.02, boundary_fade=1.0)
    assert bool(tgd.own_check(p, away, boundary_slope=0.5, **kw).passed[0])
    assert bool(tgd.own_check(p, slide, **kw).passed[0])
    assert not bool(tgd.own_check(p, slide, boundary_slope=0.5, **kw).passed[0])
    st = tgd.Strategy(boundary_depth=0.02, boundary_fade=1.0, boundary_slope=0.5)
    assert not bool(tgd._strategy_check(p, slide, st).passed[0])           # the field reaches the check


def test_a_tight_goal_gets_every_stage_and_a_plan_that_passes():
    p = wall_problem(0.995)
    gen = torch.Generator().manual_seed(0)
    r = tgd.plan_with_defaults(p, generator=gen, strategy=dict(time_budget=0))
    assert r.report.passed and not r.report.boundary_clear
    off = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0),
                                 strategy=dict(boundary_depth=0.0, time_budget=0))
    assert [s.stage for s in off.report.stages] == ["plan 0"]             # an end in contact: one round only


def test_the_maze_is_solved_by_the_global_round_and_clear_on_the_exact_boxes(maze):  # noqa: F811
    r = tgd.plan_with_defaults(maze, generator=torch.Generator().manual_seed(0), strategy=dict(time_budget=0))
    names = [s.stage for s in r.report.stages]
    assert r.report.passed and names[:2] == ["plan 0", "polish 0"] and names[2].startswith("global"), names
    best = r.mean[r.report.best_index][None]
    assert float(exact_clearance(tgd.dense_states(maze, best, 10)[..., :2]).min()) >= 0
    off = tgd.plan_with_defaults(maze, generator=torch.Generator().manual_seed(0),
                                 strategy=dict(global_seeds=False, time_budget=0))
    assert not any(s.stage.startswith("global") for s in off.report.stages)


def test_the_global_round_searches_and_shortcuts_as_the_strategy_says(maze, monkeypatch):  # noqa: F811
    from torch_gvimp import seeding
    seen, real = [], seeding.global_seed_means
    monkeypatch.setattr(seeding, "global_seed_means", lambda *a, **k: seen.append(k) or real(*a, **k))
    r = tgd.plan_with_defaults(maze, generator=torch.Generator().manual_seed(0), seeds=3,
                               strategy=dict(time_budget=0, global_searches=1, global_shortcut_rounds=3))
    assert r.report.passed and seen[-1]["searches"] == 1 and seen[-1]["shortcut_rounds"] == 3
    tgd.plan_with_defaults(maze, generator=torch.Generator().manual_seed(0), seeds=3, strategy=dict(time_budget=0))
    assert seen[-1]["searches"] == 3 and seen[-1]["shortcut_rounds"] == tgd.Strategy.global_shortcut_rounds


def test_no_stage_starts_after_the_time_budget(maze):  # noqa: F811
    r = tgd.plan_with_defaults(maze, generator=torch.Generator().manual_seed(0), strategy=dict(time_budget=1e-6))
    assert [s.stage for s in r.report.stages] == ["plan 0"] and not r.report.passed


BAD_STRATEGY_FIELDS = [("boundary_fade", 0.0), ("time_budget", -1.0), ("map_first", "yes"), ("map_gn_iterations", 0),
                       ("map_gn_check_every", -1), ("map_iterations_passing", -1), ("check_self_clearance", -0.001),
                       ("check_exact_clearance", -0.001), ("boundary_slope", -0.1), ("global_searches", 0),
                       ("global_shortcut_rounds", -1), ("refine_iterations", -1), ("refine_epsilon", -0.01),
                       ("refine_temperature", 0.0), ("global_path_slope", -0.05)]


@pytest.mark.parametrize("name,value", BAD_STRATEGY_FIELDS)
def test_strategy_checks_its_new_fields(name, value):
    with pytest.raises(tg.checks.SettingError, match=name):
        tgd.Strategy(**{name: value})


def test_strategy_fields_that_may_be_null():
    for name in ("map_gn_iterations", "global_searches", "refine_epsilon", "refine_temperature"):
        assert getattr(tgd.Strategy(**{name: None}), name) is None


def test_the_own_check_asks_its_self_clearance_of_every_sphere_pair():
    """A WAM path far from any obstacle whose closest checked sphere pair is 3.03 cm apart
    passes with a self-clearance of 3.0 cm and fails with 3.1 cm; the strategy's field reaches
    the check every stage runs."""
    from dataclasses import replace
    p = wam_far_from_everything([0.3, 0.6, 0.2, 1.6, 0.1, 0.2, 0.0])
    wam = p.robot
    m = p.straight_line()
    base = tgd.own_check(p, m)
    assert float(base.self_clearance[0]) == pytest.approx(0.0303, abs=1e-4) and bool(base.passed[0])
    assert bool(tgd.own_check(p, m, self_clearance=0.030).passed[0])
    assert not bool(tgd.own_check(p, m, self_clearance=0.031).passed[0])
    st = replace(tgd.strategy_defaults(wam), check_self_clearance=0.031, boundary_depth=0.0)   # no end tolerance
    assert not bool(tgd._strategy_check(p, m, st).passed[0])
    assert bool(tgd._strategy_check(p, m, replace(st, check_self_clearance=0.0)).passed[0])
    assert bool(tgd.own_check(p, m, exact_clearance=1.0).passed[0])      # the WAM has no exactly modelled link


def test_the_own_check_asks_its_exact_clearance_between_spheres_and_the_base_plate():
    """The UR5 (its base plate and cable stub modelled exactly) held still with its upper arm hanging
    beside the stub: the nearest sphere–base row is 1.37 mm clear, the nearest sphere pair 3.24 mm.
    The exact clearance adds to the self-clearance on those rows only."""
    from dataclasses import replace
    from test_limits import far_sdf3
    f64 = torch.float64
    ur5 = tg.robots.load("ur5")
    q0 = torch.tensor([2.77, 2.58, 2.24, -4.45, -1.62, 1.89], dtype=f64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = tg.Problem(ur5, far_sdf3(), q0, q0, **tgd.problem_defaults(ur5))
    m = p.straight_line()
    f = p.self_collision_factor
    d = f.signed_distance_from_centers(ur5.sphere_centers(q0[None]))[0]
    pairs = f.pairs.shape[0]
    assert float(d[pairs:].min()) == pytest.approx(0.00137, abs=1e-5)
    assert float(d[:pairs].min()) == pytest.approx(0.00324, abs=1e-5)
    assert bool(tgd.own_check(p, m, exact_clearance=0.0013).passed[0])
    assert not bool(tgd.own_check(p, m, exact_clearance=0.0015).passed[0])
    assert bool(tgd.own_check(p, m, self_clearance=0.001, exact_clearance=0.0003).passed[0])      # 1.3 mm in all
    assert not bool(tgd.own_check(p, m, self_clearance=0.001, exact_clearance=0.0005).passed[0])  # 1.5 mm
    st = replace(tgd.strategy_defaults(ur5), check_exact_clearance=0.0015, boundary_depth=0.0)
    assert not bool(tgd._strategy_check(p, m, st).passed[0])
    assert bool(tgd._strategy_check(p, m, replace(st, check_exact_clearance=0.0013)).passed[0])


def test_end_tolerance_is_per_sphere_and_fades_out():
    """τ of the own check, closed form: states at s = 0.1 … 0.9 of the duration, two spheres; at the
    goal sphere 0 touches the scene by 1 cm and sphere 1 is 5 cm clear."""
    f64 = torch.float64
    per = torch.zeros(1, 9, 2, dtype=f64)
    ends = {"start": torch.tensor([[0.3, 0.3]], dtype=f64), "goal": torch.tensor([[-0.01, 0.05]], dtype=f64)}
    tau = tgd._tolerance(per, ends, margin=0.005, depth=0.02, fade=0.2)
    # sphere 0 at s = 0.9 (0.1 from the goal, half the fade; the ramp is quadratic, as an arm
    # leaves a configuration from rest): −0.01 − 1e-4 + (0.005 + 0.01 + 1e-4)·0.5²
    assert float(tau[0, 8, 0]) == pytest.approx(-0.01 - 1e-4 + 0.25 * (0.015 + 1e-4))
    assert float(tau[0, 7, 0]) == pytest.approx(0.005)              # s = 0.8: the fade is over
    # sphere 1 is clear at the goal: it keeps the full margin even next to it
    assert torch.equal(tau[0, :, 1], torch.full((9,), 0.005, dtype=f64))
    # an end deeper than `depth` gets no tolerance at all, and depth 0 switches it off
    deep = {"start": ends["start"], "goal": torch.tensor([[-0.03, 0.05]], dtype=f64)}
    assert torch.equal(tgd._tolerance(per, deep, 0.005, 0.02, 0.2), torch.full_like(per, 0.005))
    assert torch.equal(tgd._tolerance(per, ends, 0.005, 0.0, 0.2), torch.full_like(per, 0.005))
    # with a slope, a sphere 2 cm from where it is at the goal asks −0.01 − 1e-4 + 0.5 · 0.02 at
    # s = 0.9 instead (more than the fade's value there); one that has not moved keeps the fade's
    motion = {"start": torch.zeros(1, 9, 2, dtype=f64), "goal": torch.zeros(1, 9, 2, dtype=f64)}
    motion["goal"][0, 8, 0] = 0.02
    sloped = tgd._tolerance(per, ends, 0.005, 0.02, 0.2, motion, 0.5)
    assert float(sloped[0, 8, 0]) == pytest.approx(-0.01 - 1e-4 + 0.5 * 0.02)
    motion["goal"][0, 8, 0] = 0.0
    assert torch.equal(tgd._tolerance(per, ends, 0.005, 0.02, 0.2, motion, 0.5), tau)
    motion["goal"][0, 8, 0] = 0.5                                   # far from its goal position: the margin
    assert float(tgd._tolerance(per, ends, 0.005, 0.02, 0.2, motion, 0.5)[0, 8, 0]) == pytest.approx(0.005)


def test_a_goal_in_self_contact_is_left_when_tolerated():
    """The WAM goal below has two of its spheres 5 cm into each other (its 16-sphere elbow), far
    from any obstacle: tolerated (boundary_depth 8 cm) the plan leaves it and passes; with 2 cm the
    own check refuses every plan (the goal's own pair fails)."""
    p = wam_far_from_everything([1.0, 0.5, 0.5, 3.0, 0.5, 0.0, 0.5])
    assert -0.08 < float(p.boundary_self_clearance()["goal"]) < -0.02
    ok = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0), strategy=dict(time_budget=0))
    assert ok.report.passed
    strict = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0),
                                    strategy=dict(boundary_depth=0.02, time_budget=0))
    assert not strict.report.passed and [s.stage for s in strict.report.stages] == ["plan 0"]


def test_a_solve_stops_at_its_time_limit(maze):  # noqa: F811
    kw = dict(tgd.planner_defaults(maze.robot), iterations=30)
    assert tg.GVIPlanner(**kw, time_limit=1e-9).solve(maze).iterations == 1
    assert tg.GVIPlanner(**kw).solve(maze).iterations > 1
    # a differentiable solve always runs its iterations (autograd sees the same unrolled steps)
    assert tg.GVIPlanner(**dict(kw, iterations=3), differentiable=True, time_limit=1e-9).solve(maze).iterations == 3
    assert tg.GPMP2(iterations=30, time_limit=1e-9).solve(maze).iterations == 1
    with pytest.raises(tg.checks.SettingError, match="time_limit"):
        tg.GVIPlanner(time_limit=0.0)


def test_the_global_search_tolerates_as_deep_an_end_as_the_strategy():
    """A goal 3 cm into the wall: the RRT seeds find no valid goal at SphereValidity's default
    depth (2 cm) and find a path at the strategy's boundary_depth, which plan_with_defaults passes."""
    from torch_gvimp.seeding import global_seed_means
    p = wall_problem(0.97)
    assert float(p.boundary_clearance()["goal"]) == pytest.approx(-0.03, abs=2e-3)
    assert global_seed_means(p, 2, torch.Generator().manual_seed(0), 1.0) is None
    found = global_seed_means(p, 2, torch.Generator().manual_seed(0), 1.0, boundary_depth=0.08)
    assert found is not None and found.shape == (2, p.n_states, p.state_dim)
    assert torch.allclose(found[:, -1, :2], p.goal_state[:, :2].expand(2, -1))


def test_warm_up_runs_every_stage_and_leaves_the_next_plan_unchanged(monkeypatch):
    """warm_up solves (plan and polish, the polish at its interpolation), runs the own check, the
    global search and the MAP solver once each, and a plan after it equals one without it."""
    p = wall_problem(1.5)
    st = tgd.strategy_defaults(p.robot)
    before = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(3), strategy=dict(time_budget=0))
    import torch_gvimp.seeding as seeding
    from torch_gvimp.gpmp2 import GPMP2
    calls = {"solve": [], "global": 0, "map": 0, "check": 0}
    solve, glob, gn, check = tg.GVIPlanner.solve, seeding.global_seed_means, GPMP2.solve, tgd.own_check

    def count_solve(self, problem, *a, **k):
        calls["solve"].append(problem.interpolation)
        return solve(self, problem, *a, **k)

    def count_global(*a, **k):
        calls["global"] += 1
        return glob(*a, **k)

    def count_map(self, *a, **k):
        calls["map"] += 1
        return gn(self, *a, **k)

    def count_check(*a, **k):
        calls["check"] += 1
        return check(*a, **k)
    monkeypatch.setattr(tg.GVIPlanner, "solve", count_solve)
    monkeypatch.setattr(seeding, "global_seed_means", count_global)
    monkeypatch.setattr(GPMP2, "solve", count_map)
    monkeypatch.setattr(tgd, "own_check", count_check)
    assert tgd.warm_up(p) > 0
    assert calls == {"solve": [p.interpolation, max(p.interpolation, st.polish_interpolation)], "global": 1,
                     "map": 1, "check": 1}
    monkeypatch.undo()
    after = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(3), strategy=dict(time_budget=0))
    assert torch.equal(after.mean, before.mean) and after.report.best_index == before.report.best_index


def test_a_faded_epsilon_lets_the_plan_arrive_smoothly_at_a_tight_goal():
    """A point robot to a goal 5 cm from the wall (ε = 0.7 there): with ε faded in over 0.3 of the
    duration the plan no longer turns away from the wall before its goal, so its GP prior cost is
    lower, and it passes the same own check."""
    p0 = wall_problem(1.05)
    kw = {k: v for k, v in tgd.problem_defaults(p0.robot).items()}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p1 = tg.Problem(p0.robot, p0.sdf, p0.start_state[0], p0.goal_state[0], epsilon_fade=0.3, **kw)
    assert float(p0.boundary_clearance()["goal"]) < p0.epsilon
    plans = [tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0), strategy=dict(time_budget=0))
             for p in (p0, p1)]
    assert all(r.report.passed for r in plans)
    prior = [float(p.gp.cost(r.mean[r.report.best_index:r.report.best_index + 1])[0]) for p, r in zip((p0, p1), plans)]
    assert prior[1] < 0.7 * prior[0]


def test_map_first_runs_the_map_stage_right_after_round_0(maze):  # noqa: F811
    """With ``map_first`` the MAP-initialised stage takes the place of round 0's polish and comes
    before the global round; it runs once; without it the polish and the global round follow
    round 0's plan."""
    r = tgd.plan_with_defaults(maze, generator=torch.Generator().manual_seed(0),
                               strategy=dict(time_budget=0, map_first=True))
    names = [s.stage for s in r.report.stages]
    assert names[:3] == ["plan 0", "map", "map rescue"], names          # the MAP's LM, then GVI from it
    assert names.count("map") == 1 and names.count("map rescue") == 1, names
    if r.report.passed:
        best = r.mean[r.report.best_index][None]
        assert float(exact_clearance(tgd.dense_states(maze, best, 10)[..., :2]).min()) >= 0
    late = tgd.plan_with_defaults(maze, generator=torch.Generator().manual_seed(0), strategy=dict(time_budget=0))
    late_names = [s.stage for s in late.report.stages]
    assert late_names[:2] == ["plan 0", "polish 0"] and late_names[2].startswith("global"), late_names


def test_map_before_plan_runs_the_map_stage_first_from_round_0s_seeds(maze, monkeypatch):  # noqa: F811
    """With ``map_before_plan`` the MAP-initialised stage runs first, from the very means round 0
    would start from; round 0's plan runs only when that stage has no passing mean."""
    from torch_gvimp.gpmp2 import GPMP2
    starts = []
    solve = GPMP2.solve

    def record(self, problem, init_mean=None, **k):
        starts.append(init_mean.clone())
        return solve(self, problem, init_mean=init_mean, **k)
    monkeypatch.setattr(GPMP2, "solve", record)
    easy = wall_problem(1.5)
    r = tgd.plan_with_defaults(easy, generator=torch.Generator().manual_seed(0),
                               strategy=dict(time_budget=0, map_before_plan=True))
    names = [s.stage for s in r.report.stages]
    assert names[:2] == ["map", "map rescue"] and r.report.passed, names
    assert not any(n.startswith("plan") for n in names), names
    seeds = tgd.for_strategy(easy, tgd.default_seeds(easy.robot), torch.Generator().manual_seed(0),
                             tgd.strategy_defaults(easy.robot))
    torch.testing.assert_close(starts[0], seeds)
    # a MAP stage too short to get through the maze: round 0 follows it from the same seeds
    starts.clear()
    gvi_starts = []
    gvi_solve = tg.GVIPlanner.solve

    def record_gvi(self, problem, init_mean=None, **k):
        gvi_starts.append(init_mean.clone())
        return gvi_solve(self, problem, init_mean=init_mean, **k)
    monkeypatch.setattr(tg.GVIPlanner, "solve", record_gvi)
    weak = dict(time_budget=0, map_before_plan=True, map_gn_iterations=1, map_gn_check_every=0, map_iterations=0)
    r = tgd.plan_with_defaults(maze, generator=torch.Generator().manual_seed(0), strategy=weak)
    names = [s.stage for s in r.report.stages]
    assert names[:2] == ["map", "map rescue"] and r.report.stages[1].passed == 0, names
    assert "plan 0" in names and sum(n == "map rescue" for n in names) == 1, names
    assert any(torch.equal(m, starts[0]) for m in gvi_starts[1:])     # round 0 from the MAP's seeds
    monkeypatch.setattr(tg.GVIPlanner, "solve", gvi_solve)
    plain = tgd.plan_with_defaults(maze, generator=torch.Generator().manual_seed(0),
                                   strategy=dict(time_budget=0, map_before_plan=False, restarts=0))
    k = names.index("plan 0")
    assert r.report.stages[k].passed == plain.report.stages[0].passed


def test_global_after_map_runs_the_global_round_right_after_a_failed_map_stage(maze):  # noqa: F811
    """With ``global_after_map`` a MAP-first stage that fails is followed by the RRT-seeded round,
    before round 0's plan, and that round runs once; without it round 0's plan comes first."""
    weak = dict(time_budget=0, map_before_plan=True, map_gn_iterations=1, map_gn_check_every=0, map_iterations=0)
    r = tgd.plan_with_defaults(maze, generator=torch.Generator().manual_seed(0),
                               strategy=dict(weak, global_after_map=True))
    names = [s.stage for s in r.report.stages]
    assert names[:2] == ["map", "map rescue"] and r.report.stages[1].passed == 0, names
    first_global = next(i for i, n in enumerate(names) if n.startswith("global"))
    assert names[first_global] == "global search" and names[first_global + 1] == "global", names
    assert all(not n.startswith("plan") for n in names[:first_global]), names
    assert names.count("global") == 1 and r.report.passed, names
    assert r.report.best_index >= len(r.mean) - 2 * tgd.default_seeds(maze.robot)    # from the global round (or its refinement)
    late = tgd.plan_with_defaults(maze, generator=torch.Generator().manual_seed(0), strategy=weak)
    late_names = [s.stage for s in late.report.stages]
    assert late_names.index("plan 0") < min(i for i, n in enumerate(late_names) if n.startswith("global")), late_names


def test_the_searches_are_stages_that_show_their_time_and_keep_no_rows(maze, monkeypatch):  # noqa: F811
    """The MAP's Levenberg–Marquardt ("map") and the RRT-Connect search ("global search") are
    recorded as stages with no rows: their iterations and seconds show, every stage's seconds
    together are within the plan's wall time, and the CLI says whether the search found a path."""
    from torch_gvimp import cli, seeding
    weak = dict(time_budget=0, map_before_plan=True, map_gn_iterations=2, map_gn_check_every=0, map_iterations=0,
                global_after_map=True)
    r = tgd.plan_with_defaults(maze, generator=torch.Generator().manual_seed(0), strategy=weak)
    by = {s.stage: s for s in r.report.stages}
    for name in tgd.SEARCH_STAGES:
        assert by[name].rows[0] == by[name].rows[1] and by[name].passed == 0 and by[name].seconds > 0, by
    assert by["map"].iterations == 2 and "global" in by
    assert sum(s.seconds for s in r.report.stages) <= r.wall_time
    text = cli._stages_text(r)
    assert "map (2 it, " in text and "global search (" in text and "paths found" in text, text
    monkeypatch.setattr(seeding, "global_seed_means", lambda *a, **k: None)        # the search finds nothing
    none = tgd.plan_with_defaults(maze, generator=torch.Generator().manual_seed(0), strategy=dict(weak, restarts=1))
    names = [s.stage for s in none.report.stages]
    assert "global search" in names and "global" not in names, names
    assert "global search (" in cli._stages_text(none) and "no path found" in cli._stages_text(none)


def test_global_path_before_polish_checks_the_found_paths_before_paying_for_the_polish(maze, monkeypatch):  # noqa: F811
    """When GVI-MP from the RRT means leaves the found way (here forced: its means are replaced
    by the straight line through the maze's walls), ``global_path_before_polish`` own-checks the
    RRT means next and hands one out without the round's polish; without it the polish runs
    first."""
    solve = tg.GVIPlanner.solve
    K = tgd.default_seeds(maze.robot)

    def leave_the_way(self, problem, init_mean=None, init_precision=None, **k):
        r = solve(self, problem, init_mean=init_mean, init_precision=init_precision, **k)
        if self.init_precision == 2000.0 and self.iterations > 0:      # the global round's GVI solve
            r.mean = problem.straight_line(r.mean.shape[0]).to(r.mean)
        return r
    monkeypatch.setattr(tg.GVIPlanner, "solve", leave_the_way)
    base = dict(time_budget=0, map_rescue=False, polish_iterations=6, global_init_precision=2000.0, restarts=1)
    first = tgd.plan_with_defaults(maze, seeds=K, generator=torch.Generator().manual_seed(0),
                                   strategy=dict(base, global_path_before_polish=True))
    names = [s.stage for s in first.report.stages]
    g = names.index("global")
    assert first.report.stages[g].passed == 0 and names[g + 1] == "global path", names
    assert "polish global" not in names and first.report.passed, names
    best = first.report.best_index
    torch.testing.assert_close(first.mean[best, 0], maze.start_state[0])            # an RRT mean, not the line
    assert float(maze.clearance(first.mean[best:best + 1])) > 0
    late = tgd.plan_with_defaults(maze, seeds=K, generator=torch.Generator().manual_seed(0), strategy=base)
    late_names = [s.stage for s in late.report.stages]
    g = late_names.index("global")
    assert late_names[g + 1] == "polish global", late_names


def sliding_to_the_tight_goal(p):
    """A mean (1, N, 4) from x = 4 to 4 cm right of the wall at y = 0.4, then in two segments
    along the wall down to the tight goal (0.99, 0): near the goal it slides along its contact."""
    N, k = p.n_states, 2
    s = torch.linspace(0, 1, N - k, dtype=torch.float64)
    xs = torch.cat([4 + (1.03 - 4) * s, torch.tensor([1.01, 0.99], dtype=torch.float64)])
    ys = torch.cat([0.4 * s, torch.tensor([0.2, 0.0], dtype=torch.float64)])
    q = torch.stack([xs, ys], -1)
    v = torch.zeros_like(q)
    v[1:-1] = (q[2:] - q[:-2]) / (2 * float(p.dt))
    return torch.cat([q, v], -1)[None]


def test_a_found_path_that_slides_along_a_tight_goals_contact_is_not_handed_out(monkeypatch):
    """The RRT means own-checked as they were found ("global path") are held to
    ``global_path_slope``: a path that reaches a grasp sliding along its contact passes the plain
    tolerance (slope 0) and is handed out, but not at 0.05, the 3-D arms' default; a path that
    leaves the goal head-on passes at 0.05. Here every GVI solve is made to end in the wall, so
    only the found paths can pass."""
    from torch_gvimp import seeding
    p = wall_problem(0.99)
    st = tgd._strategy(p, PLAIN_STAGES)
    slide = sliding_to_the_tight_goal(p)
    head_on = p.prior_mean(1)                               # along y = 0, away from the wall
    assert bool(tgd._strategy_check(p, slide, tgd._sloped_strategy(st, 0.0)).passed[0])
    assert not bool(tgd._strategy_check(p, slide, tgd._sloped_strategy(st, 0.05)).passed[0])
    assert bool(tgd._strategy_check(p, head_on, tgd._sloped_strategy(st, 0.05)).passed[0])
    assert tgd.KINDS["arm3d"].strategy.global_path_slope == 0.05

    solve = tg.GVIPlanner.solve

    def into_the_wall(self, problem, init_mean=None, init_precision=None, **k):
        r = solve(self, problem, init_mean=init_mean, init_precision=init_precision, **k)
        if self.iterations > 0:                             # every GVI solve; the found paths stay
            r.mean = r.mean.clone()
            r.mean[:, 1:-1, 0] = 0.0
        return r
    monkeypatch.setattr(tg.GVIPlanner, "solve", into_the_wall)
    K = tgd.default_seeds(p.robot)
    monkeypatch.setattr(seeding, "global_seed_means", lambda *a, **k: slide.expand(K, -1, -1).clone())
    base = dict(PLAIN_STAGES, global_path_before_polish=True)
    plain = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0), strategy=base)
    sloped = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0),
                                    strategy=dict(base, global_path_slope=0.05))
    by = {s.stage: s for s in plain.report.stages}
    assert plain.report.passed and by["global path"].passed == K
    torch.testing.assert_close(plain.mean[plain.report.best_index], slide[0])
    by = {s.stage: s for s in sloped.report.stages}
    assert by["global path"].passed == 0 and not sloped.report.passed
    monkeypatch.setattr(seeding, "global_seed_means", lambda *a, **k: head_on.expand(K, -1, -1).clone())
    straight = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0),
                                      strategy=dict(base, global_path_slope=0.05))
    assert straight.report.passed and {s.stage: s for s in straight.report.stages}["global path"].passed == K


def test_the_map_stage_starts_from_the_kinds_gpmp2_and_hands_out_the_map_when_gvi_leaves_it(monkeypatch):
    """The MAP is GPMP2 with the robot kind's defaults (its prior_scale) and at most
    ``map_gn_iterations`` iterations; when the GVI steps from it fail the own check and the MAP
    itself passes, the MAP is the stage's candidate."""
    from dataclasses import replace
    from torch_gvimp.gpmp2 import GPMP2
    p = wall_problem(1.5)
    st = replace(tgd.strategy_defaults(p.robot), map_gn_iterations=3)
    x0 = p.straight_line()
    seen = {}
    solve = GPMP2.solve

    def record(self, *a, **k):
        seen["prior_scale"], seen["iterations"] = self.prior_scale, self.iterations
        out = solve(self, *a, **k)
        seen["map"] = out.mean.clone()
        return out
    monkeypatch.setattr(GPMP2, "solve", record)
    monkeypatch.setattr(tgd, "gpmp2_defaults", lambda robot: {"prior_scale": 0.5})
    names = []

    def run(name, pl, prob, mean, prec=None, check=None):
        names.append((name, pl.iterations))
        res = pl.solve(prob, init_mean=mean, init_precision=prec)
        check = tgd._strategy_check(prob, res.mean, st) if check is None else check
        if name == "map rescue":                              # the GVI steps "fail"
            check = check._replace(passed=torch.zeros_like(check.passed))
        return res, check
    planner = tg.GVIPlanner(**tgd.planner_defaults(p.robot))
    res, check = tgd._map_rescue(run, p, planner, st, x0)
    assert seen["prior_scale"] == 0.5 and seen["iterations"] == 3
    assert names == [("map rescue", st.map_iterations), ("map path", 0)]
    assert bool(check.passed.all())
    torch.testing.assert_close(res.mean, seen["map"])


def test_the_map_stops_at_the_first_check_it_passes(monkeypatch):
    """With ``map_gn_check_every`` = k the MAP means are own-checked after every k-th
    Levenberg–Marquardt iteration (never after the last, which the stage checks anyway) and the
    MAP stops at the first that passes, followed by ``map_iterations_passing`` GVI steps; the LM
    runs on when that check fails, followed by ``map_iterations``."""
    from dataclasses import replace
    from torch_gvimp.gpmp2 import GPMP2
    p = wall_problem(1.5)
    x0 = p.straight_line()
    made = []
    solve = GPMP2.solve

    def record(self, *a, **k):
        out = solve(self, *a, **k)
        made.append(out.iterations)
        return out
    monkeypatch.setattr(GPMP2, "solve", record)
    monkeypatch.setattr(tgd, "gpmp2_defaults", lambda robot: {"tol": 0.0})   # no stop on convergence
    real_check = tgd._strategy_check
    st = replace(tgd.strategy_defaults(p.robot), map_gn_iterations=7, map_gn_check_every=2, map_iterations=5,
                 map_iterations_passing=3)
    steps = {}

    def run(name, pl, prob, mean, prec=None, check=None):
        steps[name] = pl.iterations
        res = pl.solve(prob, init_mean=mean, init_precision=prec)
        return res, real_check(prob, res.mean, st) if check is None else check
    planner = tg.GVIPlanner(**tgd.planner_defaults(p.robot))
    for verdict, iterations, checks, gvi_steps in ((True, 2, 1, 3), (False, 7, 3, 5)):
        calls = []

        def check(prob, mean, s, v=verdict):
            calls.append(mean.shape)
            out = real_check(prob, mean, s)
            return out._replace(passed=torch.full_like(out.passed, v))
        monkeypatch.setattr(tgd, "_strategy_check", check)
        made.clear()
        tgd._map_rescue(run, p, planner, st, x0)
        assert made == [iterations]
        assert len(calls) == checks                    # after 2 (and stop), or after 2, 4 and 6
        assert steps["map rescue"] == gvi_steps        # fewer GVI steps when the MAP passed


def test_after_a_passing_map_the_gvi_steps_start_from_its_best_passing_mean(monkeypatch):
    """``map_passing_only``: when the MAP stopped early because some of its means passed, the GVI
    steps start from the passing MAP mean of lowest MAP cost alone (the cheapest mean, made to
    fail, is passed over); with no GVI steps the early stop's check is the stage's, not made again."""
    from dataclasses import replace
    from torch_gvimp.gpmp2 import GPMP2, map_cost
    from torch_gvimp.seeds import line_and_bridges
    p = wall_problem(1.5)
    x0 = line_and_bridges(p, 4, 1.0, torch.Generator().manual_seed(3))
    made = {}
    solve = GPMP2.solve

    def record(self, *a, **k):
        made["map"] = solve(self, *a, **k)
        return made["map"]
    monkeypatch.setattr(GPMP2, "solve", record)
    monkeypatch.setattr(tgd, "gpmp2_defaults", lambda robot: {"tol": 0.0})     # prior_scale 1
    real_check = tgd._strategy_check
    failed = {}

    def check(prob, mean, s):                 # the MAP's early check: every mean but its cheapest passes
        out = real_check(prob, mean, s)
        if mean.shape[0] == 4:
            failed["row"] = int(torch.argmin(map_cost(prob, mean)["total"]))
            passed = torch.ones_like(out.passed)
            passed[failed["row"]] = False
            out = out._replace(passed=passed)
        return out
    monkeypatch.setattr(tgd, "_strategy_check", check)
    calls = []

    def run(name, pl, prob, mean, prec=None, check=None):
        calls.append((name, mean.clone(), check))
        res = pl.solve(prob, init_mean=mean, init_precision=prec)
        return res, (real_check(prob, res.mean, st) if check is None else check)
    planner = tg.GVIPlanner(**tgd.planner_defaults(p.robot))
    for steps in (2, 0):
        st = replace(tgd.strategy_defaults(p.robot), map_gn_iterations=5, map_gn_check_every=2,
                     map_iterations_passing=steps, map_passing_only=True)
        calls.clear()
        tgd._map_rescue(run, p, planner, st, x0)
        gn = made["map"]
        assert gn.iterations == 2                                 # stopped at the first check
        cost = gn.costs["total"].clone()
        cost[failed["row"]] = float("inf")
        name, mean, given = calls[0]
        assert name == "map rescue" and mean.shape[0] == 1
        torch.testing.assert_close(mean[0], gn.mean[int(torch.argmin(cost))])
        assert int(torch.argmin(cost)) != failed["row"]
        if steps:
            assert given is None                                  # GVI steps ran: checked anew
        else:
            assert given is not None and given.passed.tolist() == [True]


def test_a_row_belongs_to_the_last_stage_that_kept_it_and_the_cli_says_what_was_dropped():
    """A polish replaces its round's plan in the same rows; a raw-path stage whose candidates were
    not kept has no rows, and the CLI's summary says so."""
    from types import SimpleNamespace
    from torch_gvimp.cli import _stages_text
    from torch_gvimp.result import PlanReport, Stage
    stages = (Stage("plan 0", (0, 4), 14, 0.2, 0), Stage("polish 0", (0, 4), 6, 0.3, 1),
              Stage("map rescue", (4, 8), 10, 0.2, 0), Stage("map path", (4, 4), 0, 0.01, 0))
    rep = PlanReport(best_index=2, passed=True, checks=(), stages=stages)
    assert rep.stage_of(2).stage == "polish 0" and rep.stage_of(5).stage == "map rescue"
    assert rep.stage_of(8) is None
    text = _stages_text(SimpleNamespace(report=rep))
    assert "plan 0 (14 it, 0 of 4 passing)" in text and "map path (none passing, not kept)" in text


def test_the_plan_handed_out_is_set_onto_the_joint_limits_it_leaves_within_the_tolerance():
    """MoveIt's enforceBounds: a mean whose goal state is 5e-4 rad past an upper limit (the own
    check's tolerance is 1e-3) has that joint set onto the limit and its row marked moved; a row
    2e-3 rad past it (a plan the own check refuses) and a row inside the limits are left as they
    are, velocities untouched; a plan to a goal on a limit ends inside the limits."""
    wam = tg.robots.load("wam")
    lo, hi = wam.joint_limits
    goal = [float(hi[0]), 0.5, 0.0, 1.0, 0.0, 0.0, 0.0]
    p = wam_far_from_everything(goal)
    line = p.straight_line(1)[0]
    means = line.expand(3, -1, -1).clone()
    means[0, -1, 0] = hi[0] + 5e-4
    means[1, -1, 0] = hi[0] + 2e-3
    means[:, -1, 7] = 0.3                                              # a velocity, never clamped
    out, moved = tgd._onto_limits(p, means, 1e-3)
    assert moved.tolist() == [True, False, False]
    assert float(out[0, -1, 0]) == float(hi[0]) and float(out[1, -1, 0]) == float(hi[0]) + 2e-3
    torch.testing.assert_close(out[2], means[2], rtol=0, atol=0)
    torch.testing.assert_close(out[..., 7:], means[..., 7:], rtol=0, atol=0)
    torch.testing.assert_close(out[0, :-1], means[0, :-1], rtol=0, atol=0)
    r = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0))
    q = r.mean[r.report.best_index, :, :7]
    assert r.report.passed and bool((q <= hi.to(q)).all()) and bool((q >= lo.to(q)).all())
