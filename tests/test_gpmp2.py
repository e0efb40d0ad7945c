"""GPMP2 baseline, the T → 0 limit of GVI (paper Remark 1), GP-interpolated collision checking."""
import torch

import torch_gvimp as tg
from torch_gvimp.gpmp2 import map_cost

from test_gvi import exact_posterior, far_sdf

f64 = torch.float64


def test_linear_case_gpmp2_reaches_the_exact_map():
    p = tg.Problem(tg.PointRobot(dim=2, radius=0.5), far_sdf(), [0.0, 0.0], [3.0, 1.0], n_states=8,
                   total_time=2.0, qc=0.8, boundary_cov=1e-4)
    r = tg.GPMP2(iterations=50).solve(p)
    mu, _ = exact_posterior(p, 1.0)
    assert torch.allclose(r.mean[0].reshape(-1), mu, atol=1e-8, rtol=0)
    # and equals the GVI mean of the exactness test
    g = tg.GVIPlanner(temperature=1.0, high_temperature=None, iterations=200).solve(p)
    assert torch.allclose(r.mean, g.mean, atol=1e-8, rtol=0)
    # the Laplace precision of a linear-Gaussian problem is the exact posterior precision
    d, lo = p.prior_precision(1)
    assert torch.allclose(r.precision.diag, d) and torch.allclose(r.precision.lower, lo)


class CircleSDF:
    """A smooth analytic SDF (a disc), so the T → 0 bias of GVI is O(T) and measurable."""
    dim = 2

    def __call__(self, p):
        return torch.sqrt(p[..., 0] ** 2 + (p[..., 1] + 0.3) ** 2) - 1.0


def test_remark1_gvi_mean_approaches_gpmp2_as_temperature_falls():
    p = tg.Problem(tg.PointRobot(dim=2, radius=0.5), CircleSDF(), [-4, 0.0], [4, 0.0], n_states=10, total_time=2.0,
                   qc=1.0, sigma_obs=0.05, epsilon=0.3)
    init = p.straight_line()
    m = tg.GPMP2(iterations=200, tol=1e-15).solve(p, init_mean=init)
    assert m.costs["collision"] < map_cost(p, init)["collision"]          # the MAP did move off the obstacle
    dist = []
    for T in (1e-2, 1e-3, 1e-4):
        r = tg.GVIPlanner(temperature=T, high_temperature=None, iterations=300, init_precision=1.0 / T,
                          quadrature=tg.GaussHermite(6)).solve(p, init_mean=init)
        dist.append((r.mean - m.mean).abs().max().item())
    assert dist[0] < 1e-2
    assert dist[1] < 0.5 * dist[0] and dist[2] < 0.5 * dist[1], dist


def wall_problem(interpolation):
    sdf = tg.SDFGrid.from_boxes([[0.0, 0.0]], [[0.2, 1.2]], origin=(-4, -4), shape=(161, 161), cell_size=0.05)
    return tg.Problem(tg.PointRobot(dim=2, radius=0.1), sdf, [-2.5, 0.1], [2.5, 0.1], n_states=6, total_time=5.0,
                      qc=1.0, sigma_obs=0.01, epsilon=0.2, interpolation=interpolation)


def test_interpolation_flags_and_repairs_a_segment_through_a_thin_wall():
    sparse, dense = wall_problem(0), wall_problem(5)
    planner = tg.GVIPlanner(temperature=1.0, high_temperature=None, iterations=40)
    r0 = planner.solve(sparse)
    # support states clear, segment through the wall: clear without interpolation, flagged with it
    assert r0.collision_free.item()
    assert not dense.collision_free(r0.mean).item()
    assert (sparse.sdf(r0.mean[0, :, :2]) > 0.1).all()
    r5 = planner.solve(dense)
    assert r5.collision_free.item() and r5.clearance.item() > 0
    # the repaired plan goes around the wall's end (|y| > 0.6 where it passes x = 0)
    assert r5.mean[0, 2:4, 1].abs().min() > 0.6


def test_interpolated_taps_lie_on_the_gp_mean_between_states():
    p = wall_problem(3)
    x = p.straight_line()
    z = p.taps.states(x)
    # a constant-velocity straight line is its own GP interpolation: taps lie on the line
    t = p.taps.taus
    expected = x[:, :-1, None, :2] + t[None, None, :, None] * (x[:, 1:, None, :2] - x[:, :-1, None, :2])
    assert torch.allclose(z[..., :2], expected, atol=1e-12)


def test_gpmp2_batched_equals_loop_and_keeps_per_seed_damping():
    scene = tg.scenes.load("multi_obstacle_entropy2")
    p = scene.make_problem(1)
    init = tg.seeds.line_and_bridges(p, 3, seed_std=2.0, generator=torch.Generator().manual_seed(2))
    solver = tg.GPMP2(iterations=15)
    batched = solver.solve(p, init_mean=init)
    for b in range(3):
        single = solver.solve(p, init_mean=init[b:b + 1])
        assert torch.allclose(batched.mean[b], single.mean[0], atol=1e-9)
        k = single.history["damping"].shape[0]
        assert torch.allclose(batched.history["damping"][:k, b], single.history["damping"][:, 0])
        # once an element has converged it is frozen while the others go on
        assert torch.allclose(batched.history["total"][k - 1:, b], single.history["total"][-1, 0].expand(len(batched.history["total"]) - k + 1))
    tot = batched.history["total"]
    assert (tot[1:] <= tot[:-1] + 1e-9).all()


def test_prior_scale_equals_a_softer_prior_in_closed_form():
    """prior_scale s on a problem with qc is the MAP of the problem with qc / s (the GP prior's ψ
    is ½‖·‖²_{Q⁻¹} with Q ∝ qc); the start and goal factors keep their weight."""
    s = 0.05
    kw = dict(n_states=10, total_time=2.0, sigma_obs=0.05, epsilon=0.3)
    stiff = tg.Problem(tg.PointRobot(dim=2, radius=0.5), CircleSDF(), [-4, 0.0], [4, 0.0], qc=1.0,
                       boundary_cov=1e-4, **kw)
    soft = tg.Problem(tg.PointRobot(dim=2, radius=0.5), CircleSDF(), [-4, 0.0], [4, 0.0], qc=1.0 / s,
                      boundary_cov=1e-4, **kw)
    init = stiff.straight_line()
    a = tg.GPMP2(iterations=100, tol=1e-14, prior_scale=s).solve(stiff, init_mean=init)
    b = tg.GPMP2(iterations=100, tol=1e-14).solve(soft, init_mean=init)
    assert torch.allclose(a.mean, b.mean, atol=1e-7, rtol=0)
    assert torch.allclose(a.costs["total"], b.costs["total"], rtol=1e-9)
    assert torch.allclose(a.precision.diag, b.precision.diag, rtol=1e-6, atol=1e-6)
    assert torch.allclose(a.precision.lower, b.precision.lower, rtol=1e-6, atol=1e-6)
    # and it is a different plan from the unscaled one: the softer prior bends further off the disc
    c = tg.GPMP2(iterations=100, tol=1e-14).solve(stiff, init_mean=init)
    assert (a.mean - c.mean).abs().max() > 1e-2
    assert float(a.costs["collision"]) < float(c.costs["collision"])


def test_gpmp2_defaults_reach_the_problem_file_planner():
    from torch_gvimp import defaults, problem_file
    scene = tg.scenes.load("wam_desk")
    a, b = scene.pairs[0]
    setup = problem_file.load(None, {"scene": "wam_desk", "start": list(a), "goal": list(b), "planner.type": "gpmp2"})
    assert setup.planner.prior_scale == defaults.gpmp2_defaults("wam")["prior_scale"] == 0.01 / 0.8
    over = problem_file.load(None, {"scene": "wam_desk", "start": list(a), "goal": list(b), "planner.type": "gpmp2",
                                    "planner.prior_scale": 1.0})
    assert over.planner.prior_scale == 1.0
    assert defaults.gpmp2_defaults("point2d") == {}


def test_a_true_callback_stops_the_solve():
    """GPMP2's callback may end the solve: returning True after iteration 2 leaves 3 iterations."""
    sdf = tg.SDFGrid.from_boxes([[0.0, 0.0]], [[2.0, 2.0]], origin=(-5, -5), shape=(101, 101), cell_size=0.1)
    p = tg.Problem(tg.PointRobot(dim=2, radius=0.5), sdf, start=[-4, 0.2], goal=[4, 0.0], sigma_obs=0.01, epsilon=0.3)
    seen = []
    r = tg.GPMP2(iterations=20, tol=0.0, callback=lambda it, x, cost: seen.append(it) or it == 2).solve(p)
    assert r.iterations == 3 and seen == [0, 1, 2]
    assert tg.GPMP2(iterations=8, tol=0.0, callback=lambda it, x, cost: None).solve(p).iterations == 8
