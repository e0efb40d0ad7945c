"""Joint- and velocity-limit factors (GPMP2's limit factors) for both planners."""
import numpy as np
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
    e = f.error(q)
    expected = torch.tensor([[0.0, 0.0], [0.3, 0.6], [0.05, 0.0]], dtype=f64)
    assert torch.allclose(e, expected) and f.weight == 1 / 0.25
    assert torch.allclose(f.psi(q), 0.5 * expected.square().sum(-1) / 0.25)
    v = VelocityLimitFactor(2, 1.5, sigma=0.04)
    x = torch.tensor([[0.0, 0.0, 2.0, -1.0], [0.0, 0.0, -3.0, 1.5]], dtype=f64)
    assert torch.allclose(v.error(x), torch.tensor([[0.5, 0.0], [1.5, 0.0]], dtype=f64)) and v.weight == 1 / 0.04


def test_closed_form_limit_expectation_matches_integration_and_its_own_derivatives():
    """E[ψ] of the joint-limit hinge under N(μ, Σ) against 1-D numerical integration per joint
    (ψ is separable), and E[∇ψ] = ∂E/∂μ, E[∂²ψ/∂q_j²] = 2 ∂E/∂Σ_jj (Gaussian identities)."""
    f = JointLimitFactor([-1.0, -2.0, -float("inf")], [1.0, float("inf"), 0.5], margin=0.1, sigma=0.01)
    g = torch.Generator().manual_seed(3)
    mu = (torch.randn(6, 3, generator=g, dtype=f64) * 1.2).requires_grad_(True)
    A = torch.randn(6, 3, 3, generator=g, dtype=f64) * 0.4
    cov = (A @ A.mT + 1e-3 * torch.eye(3, dtype=f64)).requires_grad_(True)
    e, grad, hess = f.gaussian_moments(mu, cov)
    # reference: trapezoid over ±12 σ of each joint's marginal
    sd = torch.diagonal(cov, dim1=-2, dim2=-1).detach().sqrt()
    u = torch.linspace(-12, 12, 20001, dtype=f64)
    q = mu.detach()[..., None] + sd[..., None] * u                                   # (6, 3, P)
    dens = torch.exp(-0.5 * u ** 2) / (2 * torch.pi) ** 0.5
    lo, hi = f.lower + f.margin, f.upper - f.margin
    viol = torch.relu(lo[:, None] - q) + torch.relu(q - hi[:, None])
    ref = torch.trapezoid(0.5 * viol ** 2 / f.sigma * dens, u, dim=-1).sum(-1)
    assert torch.allclose(e.detach(), ref, rtol=1e-6, atol=1e-9)
    dmu, dcov = torch.autograd.grad(e.sum(), (mu, cov))
    assert torch.allclose(grad, dmu, rtol=1e-9, atol=1e-12)
    assert torch.allclose(torch.diagonal(hess, dim1=-2, dim2=-1), 2 * torch.diagonal(dcov, dim1=-2, dim2=-1),
                          rtol=1e-9, atol=1e-12)
    assert torch.count_nonzero(hess - torch.diag_embed(torch.diagonal(hess, dim1=-2, dim2=-1))) == 0
    # a mean deep inside the limits with a small spread costs (almost) nothing
    e0, _, _ = f.gaussian_moments(torch.zeros(1, 3, dtype=f64), 1e-4 * torch.eye(3, dtype=f64)[None])
    assert float(e0) < 1e-300 or float(e0) == 0.0


def test_planner_uses_the_closed_form_for_limits_and_it_equals_dense_quadrature():
    """The evaluator's limit cost equals a fine tensor Gauss–Hermite rule on the same marginals."""
    from torch_gvimp.gvi.evaluate import ClosedMoments, evaluate
    p, init = bowed_wam_problem()
    lam = tg.BlockTridiag.identity(1, p.n_states, p.state_dim, scale=50.0, dtype=f64)
    ev = evaluate(p, init, lam, 1.0, tg.SphericalCubature())
    assert isinstance(ev.moments[1], ClosedMoments)
    f = p.joint_limit_factor
    taps = p.taps_of(f)
    zm, zc = taps.marginals(init, ev.cov_diag, ev.cov_lower, f.rows)
    # joint by joint (ψ is separable): 1-D Gauss–Hermite with 200 nodes
    x, w = (torch.from_numpy(a) for a in np.polynomial.hermite_e.hermegauss(200))
    w = w / w.sum()
    sd = torch.diagonal(zc, dim1=-2, dim2=-1).sqrt()
    q = zm[..., None] + sd[..., None] * x
    lo, hi = (f.lower + f.margin)[:, None], (f.upper - f.margin)[:, None]
    ref = (0.5 * (torch.relu(lo - q) + torch.relu(q - hi)) ** 2 / f.sigma * w).sum((-1, -2))
    ref = (ref * taps.mask.to(f64)).sum()
    assert torch.allclose(ev.costs["limits"], ref, rtol=1e-3)
    assert float(ev.costs["limits"]) > 1.0          # the bowed initialisation does violate joint 4


def test_limits_are_on_by_default_for_urdf_robots_only():
    wam = tg.robots.load("wam")
    p = tg.Problem(wam, far_sdf3(), [0.0] * 7, [0.1] * 7)
    assert [f.name for f in p.state_factors] == ["collision", "limits", "self_collision"]
    assert torch.equal(p.joint_limit_factor.upper, wam.joint_limits[1])
    p2 = tg.Problem(wam, far_sdf3(), [0.0] * 7, [0.1] * 7, joint_limits=None)
    assert [f.name for f in p2.state_factors] == ["collision", "self_collision"]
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
