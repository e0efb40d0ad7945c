"""ε of the sphere hinges faded in from tight ends (Problem(epsilon_fade=...), issue 14 point 6):
the closed form, the paper's factor at 0, and the same ε in GVI's quadrature (chunked or not), in
``state_cost`` and in GPMP2's Gauss–Newton terms."""
from __future__ import annotations

import dataclasses
import warnings

import pytest
import torch

import torch_gvimp as tg
from torch_gvimp import defaults as tgd
from torch_gvimp.checks import SettingError
from torch_gvimp.factors import Taps, assemble
from torch_gvimp.gvi.evaluate import evaluate
from torch_gvimp.quadrature import default_quadrature

F64 = torch.float64
FADE = 0.3


def _wam_problem(goal_shift=0.0, **kw):
    """The WAM desk's pair 0 with the goal's elbow moved towards the desk (tight spheres)."""
    scene = tg.scenes.load("wam_desk")
    robot = tg.robots.load("wam", **scene.robot_kwargs)
    start, goal = (torch.tensor(v, dtype=F64) for v in scene.pairs[0])
    goal = goal.clone()
    goal[1] += goal_shift
    settings = {k: v for k, v in tgd.problem_defaults(robot).items() if k != "interpolation"}
    settings.update(epsilon_fade=0.0)                 # (the 3-D arm defaults fade over 0.2)
    settings.update(kw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return tg.Problem(robot, scene.sdf, start, goal, self_collision=True, dtype=F64, interpolation=2,
                          **settings)


@pytest.fixture(scope="module")
def tight():
    """A goal whose spheres are within ε of the desk (some inside it) and a start clear of it."""
    p = _wam_problem(goal_shift=0.25, epsilon_fade=FADE)
    d_goal = p.obstacle.signed_distance(p.goal_state[:, : p.dof])
    assert (d_goal < p.epsilon).any() and (d_goal >= p.epsilon).any()
    return p


def _reference_epsilon(eps, d_start, d_goal, s, fade):
    """Scalar form of ε_k(s) for one tap time s and one hinge."""
    def at(d, dist):
        d = max(d, 0.0)                                          # at least contact
        return d + (eps - d) * min(1.0, dist / fade) ** 2
    return min(eps, at(d_start, s), at(d_goal, 1.0 - s))


def test_faded_epsilon_closed_form(tight):
    """ε per tap and hinge equals the scalar formula at every tap, reaches each end's own
    distance at the end, and is ε wherever both ends are clear by ε or the tap is ``fade`` away."""
    p, f = tight, tight.obstacle
    times = p.taps.times
    assert times.shape == (p.n_states - 1, p.taps.num_taps)
    torch.testing.assert_close(times[3, 1], torch.tensor((3 + 1 / 3) / (p.n_states - 1), dtype=F64))
    eps = p.tap_epsilon(f, p.taps)
    d_s = f.signed_distance(p.start_state[:, : p.dof])[0]
    d_g = f.signed_distance(p.goal_state[:, : p.dof])[0]
    K = d_s.shape[0]
    assert eps.shape == (1, p.n_states - 1, p.taps.num_taps, K)
    for i in range(0, p.n_states - 1, 5):
        for j in range(p.taps.num_taps):
            for k in range(0, K, 7):
                want = _reference_epsilon(p.epsilon, float(d_s[k]), float(d_g[k]), float(times[i, j]), FADE)
                assert abs(float(eps[0, i, j, k]) - want) < 1e-12
    # at the ends themselves (s = 0 and s = 1) a tight hinge asks for its own distance there, at least contact
    assert (d_g < 0).any()
    ends = f.faded_epsilon({"start": d_s[None], "goal": d_g[None]}, torch.tensor([[0.0, 1.0]], dtype=F64), FADE)
    torch.testing.assert_close(ends[0, 0, 1], d_g.clamp(0, p.epsilon))
    torch.testing.assert_close(ends[0, 0, 0], d_s.clamp(0, p.epsilon))
    far = (times - 0.5).abs() <= 0.5 - FADE                     # taps at least `fade` from both ends
    assert torch.all(eps[0][far] == p.epsilon)
    clear = (d_s >= p.epsilon) & (d_g >= p.epsilon)
    assert clear.any() and torch.all(eps[..., clear] == p.epsilon)
    # never above ε, and not below either end's distance
    assert torch.all(eps <= p.epsilon) and torch.all(eps >= torch.minimum(d_s, d_g).clamp(0, p.epsilon) - 1e-15)


def test_no_fade_is_the_papers_factor(tight):
    """epsilon_fade = 0 (the default) gives the factor's own ε (no per-tap tensor), and a fade with
    both ends clear by more than ε changes no cost."""
    p0 = _wam_problem(goal_shift=0.25)
    bare = tg.Problem(p0.robot, p0.sdf, p0.start_state[0], p0.goal_state[0], warn_collisions=False)
    assert bare.epsilon_fade == 0 and bare.tap_epsilon(bare.obstacle, bare.taps) is None
    assert p0.tap_epsilon(p0.obstacle, p0.taps) is None
    x = p0.straight_line()
    assert float(p0.state_cost(x)["collision"]) != pytest.approx(float(tight.state_cost(x)["collision"]))
    # ε = 0: no hinge asks for less than contact, so the fade changes nothing
    a = _wam_problem(goal_shift=0.25, epsilon=0.0)
    b = _wam_problem(goal_shift=0.25, epsilon=0.0, epsilon_fade=FADE)
    for name, v in a.state_cost(x).items():
        torch.testing.assert_close(b.state_cost(x)[name], v, rtol=0, atol=0)


def test_state_cost_uses_the_faded_epsilon(tight):
    """state_cost's collision and self-collision parts equal ½ Σ relu(ε_k(s) − d_k)² / σ with ε_k(s)
    of the closed form, summed over the active taps."""
    p = tight
    x = p.straight_line()
    z = p.taps.states(x)[..., : p.dof]                               # (1, N−1, J, n)
    mask = p.taps.mask.to(F64)
    for f in (p.obstacle, p.self_collision_factor):
        eps = p.tap_epsilon(f, p.taps)
        h = torch.relu(eps - f.signed_distance(z))
        want = 0.5 * (h.square().sum(-1) * mask).sum((-1, -2)) / f.sigma
        torch.testing.assert_close(p.state_cost(x)[f.name], want, rtol=1e-12, atol=0)
    # the fade lowers the collision cost of a path into the tight goal
    p0 = _wam_problem(goal_shift=0.25)
    assert float(p.state_cost(x)["collision"]) < float(p0.state_cost(x)["collision"])


def test_quadrature_chunks_see_the_same_epsilon(tight):
    """GVI's expected costs and moments with the fade do not depend on how the segments are chunked,
    and the fade lowers the expected collision cost of a path into the tight goal."""
    p = tight
    mu = p.straight_line()
    lam = tg.BlockTridiag.identity(1, p.n_states, p.state_dim, scale=200.0, dtype=F64)
    rule = default_quadrature(p.dof)
    full = evaluate(p, mu, lam, 1.0, rule, chunk_nodes=10 ** 9)
    small = evaluate(p, mu, lam, 1.0, rule, chunk_nodes=1)              # one segment per call
    for k, v in full.costs.items():
        torch.testing.assert_close(small.costs[k], v, rtol=1e-12, atol=1e-12)
    for a, b in zip(full.moments, small.moments):
        for fld in dataclasses.fields(a):
            torch.testing.assert_close(getattr(b, fld.name), getattr(a, fld.name), rtol=1e-12, atol=1e-12)
    # with a tiny covariance the expectation is the cost at the mean, with the same ε per tap
    sharp = tg.BlockTridiag.identity(1, p.n_states, p.state_dim, scale=1e12, dtype=F64)
    torch.testing.assert_close(evaluate(p, mu, sharp, 1.0, rule).costs["collision"], p.state_cost(mu)["collision"],
                               rtol=1e-4, atol=0)
    unfaded = evaluate(_wam_problem(goal_shift=0.25), mu, lam, 1.0, rule)
    assert 0 < float(full.costs["collision"]) < float(unfaded.costs["collision"])


def test_gauss_newton_terms_with_fade_against_autograd(tight):
    """GPMP2's analytic sphere Jacobians with the faded ε equal autograd of e = relu(ε(s) − d(q)),
    and that error is the hinge written out."""
    from test_sphere_sharing import autograd_gauss_newton_terms
    from torch_gvimp.gpmp2.solver import _residual_jacobian
    p = tight
    x = p.straight_line()
    x[..., 3] = x[..., 3] + 0.8 * torch.sin(torch.linspace(0, 3.14159, p.n_states, dtype=F64))
    z = p.taps.states(x)[..., : p.dof]
    eps = p.tap_epsilon(p.obstacle, p.taps)
    e, _ = _residual_jacobian(p.obstacle, z.reshape(-1, p.dof),
                              eps.expand(*z.shape[:-1], eps.shape[-1]).reshape(-1, eps.shape[-1]))
    torch.testing.assert_close(e, torch.relu(eps - p.obstacle.signed_distance(z)).reshape(e.shape), rtol=0, atol=1e-15)
    g, H = tg.GPMP2().gauss_newton(p, x)
    g0, d0, l0 = assemble(p, x, (autograd_gauss_newton_terms(p, x, f) for f in p.state_factors))
    torch.testing.assert_close(g, g0, rtol=1e-9, atol=1e-6)
    torch.testing.assert_close(H.diag, d0, rtol=1e-9, atol=1e-6)
    torch.testing.assert_close(H.lower, l0, rtol=1e-9, atol=1e-6)


def test_batched_problems_fade_per_goal():
    """A batch of two goals gets each goal's own ε profile (the same as each planned alone)."""
    one = _wam_problem(goal_shift=0.25, epsilon_fade=FADE)
    two = _wam_problem(goal_shift=0.0, epsilon_fade=FADE)
    both = tg.Problem(one.robot, one.sdf, one.start_state[0], torch.cat([one.goal_state, two.goal_state]),
                      n_states=one.n_states, total_time=one.total_time, qc=one.qc, sigma_obs=one.sigma_obs,
                      epsilon=one.epsilon, interpolation=2, epsilon_fade=FADE, warn_collisions=False)
    eps = both.tap_epsilon(both.obstacle, both.taps)
    torch.testing.assert_close(eps[0], one.tap_epsilon(one.obstacle, one.taps)[0])
    torch.testing.assert_close(eps[1], two.tap_epsilon(two.obstacle, two.taps)[0])


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan")])
def test_bad_fade_names_the_setting(bad):
    with pytest.raises(SettingError, match="epsilon_fade"):
        _wam_problem(epsilon_fade=bad)


def test_taps_times_with_interpolation():
    t = Taps(5, 0.5, 2, interpolation=1, dtype=F64)
    torch.testing.assert_close(t.times, torch.tensor([[0, 0.125], [0.25, 0.375], [0.5, 0.625], [0.75, 0.875]],
                                                     dtype=F64))
