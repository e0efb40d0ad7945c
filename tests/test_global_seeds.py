"""Global seeds (torch_gvimp.seeding): batched RRT-Connect on the sphere model, shortcuts, the
path → GVI mean conversion, and GVI-MP seeded from them on scenes where local seeds fail.

Paths are judged on exact box distances (sdf.builders.box_signed_distance), never on the SDF grid
the planner samples against."""
import math
import warnings

import pytest
import torch

import torch_gvimp as tg
from torch_gvimp import seeds
from torch_gvimp import defaults as tgd
from torch_gvimp.sdf.builders import box_signed_distance
from torch_gvimp.seeding import (discretise_edges, edge_configurations, global_seed_means, path_length, path_to_mean,
                                 rrt_connect, seed_settings, shortcut, sphere_validity)

# a 2-D maze: two walls 16 m long, the first open on the right, the second on the left
MAZE_C = torch.tensor([[-2.0, -3.0], [2.0, 3.0]], dtype=torch.float64)
MAZE_S = torch.tensor([[16.0, 1.0], [16.0, 1.0]], dtype=torch.float64)
RADIUS = 0.5


@pytest.fixture(scope="module")
def maze():
    sdf = tg.SDFGrid.from_boxes(MAZE_C, MAZE_S, origin=(-10, -10), shape=(201, 201), cell_size=0.1)
    robot = tg.PointRobot(dim=2, radius=RADIUS)
    return tg.Problem(robot, sdf, torch.tensor([-6.0, -7.0], dtype=torch.float64),
                      torch.tensor([6.0, 7.0], dtype=torch.float64), **tgd.problem_defaults(robot))


def exact_clearance(q):
    return box_signed_distance(q, MAZE_C, MAZE_S) - RADIUS


def maze_rrt(problem, seed):
    st = seed_settings(problem)
    valid = sphere_validity(problem, st["margin"])
    path = rrt_connect(valid, problem.start_state[0, :2], problem.goal_state[0, :2], st["lower"], st["upper"],
                       generator=torch.Generator().manual_seed(seed), step=st["step"], resolution=st["resolution"],
                       max_time=60.0)
    return valid, st, path


def test_discretise_edges_steps_at_most_the_resolution_and_end_on_b():
    a = torch.tensor([[0.0, 0.0], [1.0, 1.0], [0.0, 0.0]], dtype=torch.float64)
    b = torch.tensor([[1.0, 0.25], [1.0, 1.0], [-0.1, 0.0]], dtype=torch.float64)
    q, edge, t, m = discretise_edges(a, b, 0.3)
    assert m.tolist() == [4, 1, 1]                              # ceil(1/0.3), a zero edge, ceil(0.1/0.3)
    assert edge.tolist() == [0, 0, 0, 0, 1, 2] and t.tolist() == [1, 2, 3, 4, 1, 1]
    torch.testing.assert_close(q[3], b[0])
    torch.testing.assert_close(q[0], torch.tensor([0.25, 0.0625], dtype=torch.float64))
    prev = torch.cat([a[:1], q[:3]])
    assert float((q[:4] - prev).abs().amax()) <= 0.3


def test_local_seeds_fail_in_the_maze(maze):
    """The scene is one local seeds do not solve: straight line, GP bridges and via-points all
    end in the walls with the point defaults."""
    x0 = seeds.for_strategy(maze, 4, torch.Generator().manual_seed(0), tgd.strategy_defaults(maze.robot))
    r = tg.GVIPlanner(**tgd.planner_defaults(maze.robot)).solve(maze, init_mean=x0)
    assert not bool(tgd.own_check(maze, r.mean).passed.any())
    line = edge_configurations(maze.straight_line()[0, :, :2], 0.1)
    assert float(exact_clearance(line).min()) < 0


def test_rrt_connect_path_is_valid_on_exact_boxes_and_deterministic(maze):
    valid, st, path = maze_rrt(maze, seed=1)
    assert path is not None
    torch.testing.assert_close(path[0], maze.start_state[0, :2])
    torch.testing.assert_close(path[-1], maze.goal_state[0, :2])
    q = edge_configurations(path, st["resolution"])
    # every configuration the planner checked is clear on the exact boxes, and so is the whole
    # polyline: consecutive checks are one resolution apart and each leaves half of it spare
    assert float(exact_clearance(q).min()) >= st["margin"] - 0.02      # grid vs exact: ≤ 0.2 cell
    fine = edge_configurations(path, 0.01)
    assert float(exact_clearance(fine).min()) >= 0
    _, _, again = maze_rrt(maze, seed=1)
    assert torch.equal(path, again)
    _, _, other = maze_rrt(maze, seed=2)
    assert other is not None and not (other.shape == path.shape and torch.equal(other, path))


def test_shortcut_keeps_ends_and_validity_and_shortens(maze):
    valid, st, path = maze_rrt(maze, seed=1)
    short = shortcut(valid, path, generator=torch.Generator().manual_seed(0), resolution=st["resolution"])
    assert torch.equal(short[0], path[0]) and torch.equal(short[-1], path[-1])
    assert float(path_length(short)) < 0.9 * float(path_length(path))
    assert short.shape[0] <= maze.n_states                                # few vertices left
    assert float(exact_clearance(edge_configurations(short, 0.01)).min()) >= 0
    # the shortest path round the two wall ends is at least the polyline through the ends' corners
    # (enlarged by the radius), and a shortcut path cannot beat it
    corners = torch.tensor([[-6.0, -7.0], [6.0 + RADIUS, -2.5 + RADIUS], [-2.0 - RADIUS, 2.5 - RADIUS], [6.0, 7.0]],
                           dtype=torch.float64)
    assert float(path_length(short)) >= float(path_length(corners)) - 0.3


def test_path_to_mean_keeps_vertices_and_takes_central_differences():
    path = torch.tensor([[0.0, 0.0], [3.0, 0.0], [3.0, 1.0]], dtype=torch.float64)
    m = path_to_mean(path, n_states=6, total_time=2.5)
    dt = 2.5 / 5
    assert m.shape == (6, 4)
    # 5 intervals: 4 on the edge of length 3, 1 on the edge of length 1 (largest spacing 0.75)
    want = torch.tensor([[0, 0], [0.75, 0], [1.5, 0], [2.25, 0], [3, 0], [3, 1]], dtype=torch.float64)
    torch.testing.assert_close(m[:, :2], want)
    torch.testing.assert_close(m[0, 2:], torch.zeros(2, dtype=torch.float64))
    torch.testing.assert_close(m[-1, 2:], torch.zeros(2, dtype=torch.float64))
    torch.testing.assert_close(m[1:-1, 2:], (want[2:] - want[:-2]) / (2 * dt))
    # more vertices than states: N positions equally spaced in arc length along a circle
    s = torch.linspace(0, math.pi, 50, dtype=torch.float64)
    arc = torch.stack([s.cos(), s.sin()], -1)
    m = path_to_mean(arc, n_states=7, total_time=1.0)
    torch.testing.assert_close(m[0, :2], arc[0]) and torch.testing.assert_close(m[-1, :2], arc[-1])
    gaps = (m[1:, :2] - m[:-1, :2]).norm(dim=-1)
    assert float(gaps.max() - gaps.min()) < 1e-3


def test_gvi_from_global_seeds_is_collision_free_where_the_straight_line_is_not(maze):
    planner = tg.GVIPlanner(**tgd.planner_defaults(maze.robot))
    m = global_seed_means(maze, 4, torch.Generator().manual_seed(0), time_budget=30.0)
    assert m is not None and m.shape == (4, maze.n_states, 4)
    torch.testing.assert_close(m[:, 0, :2], maze.start_state[:, :2].expand(4, -1))
    torch.testing.assert_close(m[:, -1, :2], maze.goal_state[:, :2].expand(4, -1))
    line = planner.solve(maze, init_mean=maze.straight_line())
    seeded = planner.solve(maze, init_mean=m)
    dense = lambda r: tgd.dense_states(maze, r.mean, 10)[..., :2]
    assert float(exact_clearance(dense(line)).amin()) < 0
    clear = exact_clearance(dense(seeded)).flatten(1).amin(-1)
    assert bool((clear >= 0).any()), clear
    assert bool(tgd.own_check(maze, seeded.mean).passed.any())


def test_searches_caps_the_paths_searched_and_the_rest_are_perturbations(maze, monkeypatch):
    """With searches=1, one RRT-Connect path is searched for and shortcut; the other seeds are
    perturbations of its mean that keep its ends (within 2 cm) and differ from it and from each
    other by more than 3 cm somewhere."""
    from torch_gvimp.seeding import means
    calls = []
    real = means.rrt_connect
    monkeypatch.setattr(means, "rrt_connect", lambda *a, **k: calls.append(1) or real(*a, **k))
    m = global_seed_means(maze, 3, torch.Generator().manual_seed(0), time_budget=30.0, searches=1)
    assert len(calls) == 1 and m is not None and m.shape == (3, maze.n_states, 4)
    ends = m[:, [0, -1], :2]                    # the positions at the start and the goal
    assert float((ends[1:] - ends[:1]).abs().max()) < 0.02
    gaps = [float((m[i, :, :2] - m[j, :, :2]).abs().max()) for i, j in ((0, 1), (0, 2), (1, 2))]
    assert min(gaps) > 0.03, gaps
    calls.clear()
    assert global_seed_means(maze, 3, torch.Generator().manual_seed(0), time_budget=30.0).shape[0] == 3
    assert len(calls) >= 3                      # by default one search per seed (at least)
    with pytest.raises(ValueError, match="searches"):
        global_seed_means(maze, 3, searches=0)


def test_validity_tolerates_a_tight_goal_but_never_deeper(maze):
    """A goal whose sphere touches the wall by 1 cm: the strict check refuses it; with the
    boundary neighbourhood a path leaves it, no configuration deeper than the goal itself."""
    goal = torch.tensor([6.0, 3.5 + RADIUS - 0.01], dtype=torch.float64)       # 1 cm into the top of the wall
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = tg.Problem(maze.robot, maze.sdf, maze.start_state[0, :2], goal, **tgd.problem_defaults(maze.robot))
    st = seed_settings(p)
    strict = sphere_validity(p, st["margin"])
    with pytest.raises(ValueError, match="goal configuration is not valid"):
        rrt_connect(strict, p.start_state[0, :2], goal, st["lower"], st["upper"], step=st["step"],
                    resolution=st["resolution"])
    tolerant = sphere_validity(p, st["margin"], boundary_radius=st["boundary_radius"])
    path = rrt_connect(tolerant, p.start_state[0, :2], goal, st["lower"], st["upper"], step=st["step"],
                       resolution=st["resolution"], generator=torch.Generator().manual_seed(0), max_time=60.0)
    assert path is not None
    c = exact_clearance(edge_configurations(path, 0.01))
    assert float(exact_clearance(goal)) < 0
    assert float(c.min()) >= float(exact_clearance(goal)) - 0.03           # grid vs exact: ≤ 0.2 cell
    far = (edge_configurations(path, 0.01) - goal).norm(dim=-1) > st["boundary_radius"] + 0.05
    assert float(c[far].min()) >= 0
    # an end deeper than boundary_depth stays refused
    deep = torch.tensor([6.0, 3.5 + RADIUS - 0.3], dtype=torch.float64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p2 = tg.Problem(maze.robot, maze.sdf, maze.start_state[0, :2], deep, **tgd.problem_defaults(maze.robot))
    assert global_seed_means(p2, 2, torch.Generator().manual_seed(0), 5.0) is None


def test_sphere_validity_checks_limits_and_self_collision():
    """On the planar 2-link arm: joint limits from the robot, and the adapter's self-collision
    factor (``problem.self_collision``, here a hand-written clearance of the tip sphere against
    the base sphere) folds into the same check."""
    robot = tg.robots.load("planar_2link")
    sdf = tg.SDFGrid.from_boxes([[5.0, 5.0]], [[0.1, 0.1]], origin=(-1.5, -1.5), shape=(61, 61), cell_size=0.05)
    p = tg.Problem(robot, sdf, torch.zeros(2, dtype=torch.float64), torch.tensor([1.0, 0.0], dtype=torch.float64))

    class TipBase:
        def clearance(self, q):
            c = robot.sphere_centers(q)
            r = robot.sphere_radii(q)
            return (c[..., -1, :] - c[..., 0, :]).norm(dim=-1) - r[-1] - r[0]

    q = torch.tensor([[0.0, 0.0], [0.0, 3.1], [0.0, 1.0]], dtype=torch.float64)
    v = sphere_validity(p)
    assert v(q).tolist() == [True, True, True]                   # no self-collision factor on this problem
    p.self_collision_factor = TipBase()
    v = sphere_validity(p)
    assert v(q).tolist() == [True, False, True]                  # folded back: the tip sits on the base
    lim = robot.joint_limits
    if lim is not None and bool(torch.isfinite(lim[1]).all()):
        assert not bool(v((lim[1] + 0.1)[None].to(torch.float64))[0])


def test_validity_holds_each_sphere_and_pair_to_its_own_value_at_a_tight_end():
    """Near a tight goal each term is held to its own value there: the self-collision pair in
    contact by 2 mm may not go deeper, even where the obstacle term (4 mm into the margin at the
    goal) leaves it room; a move that keeps the pair and eases the obstacle term stays valid. (One
    threshold from the end's smallest term let the pair sink to the obstacle term's depth: the
    RRT seeds then came into self-contact deeper than the goal, which the own check refuses.)"""
    robot = tg.robots.load("planar_2link")
    th = 0.998
    tip = torch.tensor([math.cos(th), math.sin(th)])
    away = torch.tensor([math.sin(th), -math.cos(th)])           # where the tip goes as q0 falls
    sdf = tg.SDFGrid.from_boxes([(tip + 0.13 * away).tolist()], [[0.05, 0.05]], origin=(-1.5, -1.5),
                                shape=(301, 301), cell_size=0.01)
    goal = torch.tensor([th, 0.0], dtype=torch.float64)
    p = tg.Problem(robot, sdf, torch.tensor([-1.0, 0.0], dtype=torch.float64), goal)

    class Pair:                                                  # a pair that closes as q0 grows
        def clearance(self, q):
            return 0.996 - q[..., 0]

    p.self_collision_factor = Pair()
    v = sphere_validity(p, 0.05, boundary_radius=0.05)
    env_goal = float(v.end_terms[1, :-2].min())
    assert -0.01 < env_goal < 0 and float(v.end_terms[1, -2]) == pytest.approx(-0.002)
    q = torch.tensor([[0.999, 0.0], [0.998, 0.003]], dtype=torch.float64)
    t = v.terms(q)
    assert float(t[0, :-2].min()) > env_goal                     # the obstacle term eases ...
    assert float(t[0, -2]) == pytest.approx(-0.003)              # ... but the pair is 1 mm deeper
    assert float(t[0].min()) > float(v.end_clearance[1])         # one threshold would have let it pass
    assert float(t[1, :-2].min()) > env_goal and float(t[1, -2]) == pytest.approx(-0.002)
    assert v(q).tolist() == [False, True]
    assert not bool(sphere_validity(p, 0.05)(q[1:])[0])          # without the neighbourhood: refused


def test_validity_asks_the_own_checks_margin_of_a_sphere_against_an_exact_link():
    """The shipped UR5's base plate is an exact link: its rows (upper arm, forearm … against the
    plate) get ``exact_margin`` on top of ``self_margin``, the sphere pairs do not. The own check
    asks ``check_exact_clearance`` there; RRT paths found without it ran 0.2–1.8 mm from the plate
    and the own check refused them all (the UR5's table_under_pick 15 and 19 of seed 20261220)."""
    robot = tg.robots.load("ur5")
    sdf = tg.SDFGrid.from_boxes([[3.0, 3.0, 3.0]], [[0.1, 0.1, 0.1]], origin=(-1.5, -1.5, -1.5), shape=(31, 31, 31),
                                cell_size=0.1)
    q = torch.tensor([[0.0, 1.81, -2.11, -1.86, -1.44, -0.61]], dtype=torch.float64)   # the tube beside the plate
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = tg.Problem(robot, sdf, torch.zeros(6, dtype=torch.float64), torch.full((6,), 0.3, dtype=torch.float64),
                       **tgd.problem_defaults(robot))
    f = p.self_collision_factor
    P = f.pairs.shape[0]
    d = f.signed_distance_from_centers(robot.sphere_centers(q))[0]
    plate, pairs = float(d[P:].min()), d[:P]
    assert plate > 0.002 and float(pairs.min()) > 0.002, (plate, float(pairs.min()))   # clear by a few mm
    n_env = robot.num_spheres
    loose, tight = (sphere_validity(p, exact_margin=plate + dm) for dm in (-0.001, 0.001))
    t_loose, t_tight = loose.terms(q)[0], tight.terms(q)[0]
    torch.testing.assert_close(t_loose[n_env:n_env + P], pairs)          # the pairs keep self_margin (0)
    torch.testing.assert_close(t_tight[n_env:n_env + P], pairs)
    torch.testing.assert_close(t_loose[n_env + P:-1], d[P:] - plate + 0.001)
    assert loose(q).tolist() == [True] and tight(q).tolist() == [False]
    both = sphere_validity(p, self_margin=0.001, exact_margin=plate - 0.0015)     # margins add on the plate rows
    torch.testing.assert_close(both.terms(q)[0, n_env + P:-1], d[P:] - plate + 0.0005)


def test_global_round_asks_the_own_checks_self_margins(maze, monkeypatch):
    """The global round's RRT validity asks the strategy's self-collision margins, the own check's,
    so that the paths it hands to GVI-MP (and, when GVI-MP fails, hands out) can pass it."""
    import torch_gvimp.seeding as seeding
    seen = {}
    real = seeding.global_seed_means

    def spy(*a, **k):
        seen.update(k)
        return real(*a, **k)
    monkeypatch.setattr(seeding, "global_seed_means", spy)
    tgd.plan_with_defaults(maze, generator=torch.Generator().manual_seed(0),
                           strategy=dict(time_budget=0, map_rescue=False, restarts=1, check_self_clearance=0.004,
                                         check_exact_clearance=0.002))
    assert seen["self_margin"] == 0.004 and seen["exact_margin"] == 0.002


@pytest.fixture(scope="module")
def wam_shelf():
    """A WAM-desk problem from the hand in one shelf cell (z between the boards at −0.11 and
    0.39) to the cell above (0.39 to 0.89); ends found by rejection sampling, 3 cm clear of the scene and 2 cm clear of
    the arm itself (the self-collision factor is on for the WAM)."""
    scene = tg.scenes.load("wam_desk")
    robot = scene.make_robot()
    start = torch.tensor([0.0605, 1.217, 2.74, -0.1936, -2.151, 1.3016, 2.5719], dtype=torch.float64)
    goal = torch.tensor([0.0368, 0.8647, -0.8619, 0.2915, -3.5267, 0.2459, 0.4201], dtype=torch.float64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = tg.Problem(robot, scene.sdf, start, goal, **tgd.problem_defaults(robot))
    return scene, robot, p


def test_wam_shelf_rrt_seed_then_gvi_gives_a_clear_plan(wam_shelf):
    scene, robot, p = wam_shelf
    boxes = scene.boxes
    hand = robot.sphere_centers(torch.stack([p.start_state[0, :7], p.goal_state[0, :7]]))[:, -6:].mean(1)
    assert -0.11 < float(hand[0, 2]) < 0.39 < float(hand[1, 2]) < 0.89          # one board between them
    m = global_seed_means(p, 4, torch.Generator().manual_seed(0), time_budget=30.0)
    assert m is not None
    exact = lambda x: (box_signed_distance(robot.sphere_centers(tgd.dense_states(p, x, 10)[:, 1:-1, :7]), *boxes)
                       - robot.sphere_radii(x)).amin(-1).flatten(1).amin(-1)
    assert float(exact(m[:1]).min()) > 0                    # the RRT mean itself is clear
    # the library's plan, whose global round starts from such means; the RRT gets 30 s, not the
    # default 1 s, so that the outcome does not hang on how busy the machine is (a cold first run
    # on a fresh CI machine once ran out of the 1 s)
    r = tgd.plan_with_defaults(p, generator=torch.Generator().manual_seed(0),
                               strategy=dict(time_budget=0, global_budget=30.0))
    best = r.mean[r.report.best_index][None]
    assert r.report.passed, r.report.checks
    assert float(p.self_clearance(best)[0]) >= 0                 # clear of the arm itself too
    assert float(exact(best)[0]) >= 0


@pytest.mark.parametrize("name", ["torch_gvimp.seeding.rrt", "torch_gvimp.seeding.means"])
def test_docstring_examples(name):
    import doctest
    import importlib
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0 and result.attempted > 0
