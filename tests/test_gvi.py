"""The GVI planner: exact posterior in the linear-Gaussian case, batch = loop, the objective,
and plans on the paper's cluttered map."""
import math

import numpy as np
import pytest
import torch

import torch_gvimp as tg
from torch_gvimp.linalg import BlockTridiag

f64 = torch.float64


def far_sdf(dim=2):
    """An SDF whose obstacles are out of reach: every factor is linear-Gaussian."""
    shape = (4,) * dim
    return tg.SDFGrid(torch.full(shape, 100.0, dtype=f64), origin=(-10.0,) * dim, cell_size=10.0)


def exact_posterior(problem, T):
    """Dense closed form of the boundary + GP posterior tempered by T: mean and covariance."""
    d, lo = problem.prior_precision(1)
    P = BlockTridiag(d, lo).to_dense()[0]
    D = problem.state_dim
    b = torch.zeros(P.shape[0], dtype=f64)
    b[:D] = problem.start_state[0] / problem.boundary_cov
    b[-D:] = problem.goal_state[0] / problem.goal_cov
    return torch.linalg.solve(P, b), T * torch.linalg.inv(P)


@pytest.mark.parametrize("T", [1.0, 10.0])
def test_linear_gaussian_converges_to_exact_posterior(T):
    p = tg.Problem(tg.PointRobot(dim=2, radius=0.5), far_sdf(), [0.0, 0.0], [3.0, 1.0], n_states=8,
                   total_time=2.0, qc=0.8, boundary_cov=1e-4)
    planner = tg.GVIPlanner(temperature=T, high_temperature=None, iterations=200, quadrature=tg.GaussHermite(3))
    r = planner.solve(p, seeds=3)
    mu, Sigma = exact_posterior(p, T)
    S = BlockTridiag.from_dense(Sigma, p.state_dim)
    for b in range(3):
        assert torch.allclose(r.mean[b].reshape(-1), mu, atol=1e-8, rtol=0)
        assert (r.marginal_covariances[b] - S.diag[0]).abs().max() <= 1e-8 * S.diag.abs().max()
    # the exact posterior's covariance is T times the T = 1 one
    assert r.converged.all()


def test_objective_equals_result_costs_and_kl_identity():
    p = tg.Problem(tg.PointRobot(dim=2, radius=0.5), far_sdf(), [0.0, 0.0], [3.0, 1.0], n_states=6, total_time=2.0)
    r = tg.GVIPlanner(temperature=1.0, high_temperature=None, iterations=100).solve(p)
    parts = tg.objective(p, r.mean, r.precision, temperature=1.0, quadrature=tg.GaussHermite(degree=6))
    for k in ("prior", "collision", "entropy", "total"):
        assert torch.allclose(parts[k], r.costs[k], rtol=1e-12, atol=1e-12)
    # at the exact posterior of a Gaussian target, KL = 0, so V = −log Z: V equals the
    # closed-form ½ (bᵀ P⁻¹ b − c) − ... check via V(q*) = min over q and V = ½ D_tot + ψ-terms
    mu, Sigma = exact_posterior(p, 1.0)
    Dn = mu.numel()
    P = torch.linalg.inv(Sigma)
    # V(q*) = E[½ xᵀPx − bᵀx + c] + ½ log det P = ψ(μ) + ½ tr(P Σ) + ½ log det P = ψ(μ) + Dn/2 + ½ log det P
    psi_mu = p.prior_cost(mu.reshape(1, 6, 4))
    expected = psi_mu + Dn / 2 + 0.5 * torch.linalg.slogdet(P)[1]
    assert torch.allclose(r.costs["total"], expected, rtol=1e-9)


def independent_objective(problem, mean, precision_dense, T, degree):
    """SPEC §1's V written densely and independently: numpy GH, loops over states and nodes."""
    mean = mean.reshape(-1).numpy()
    Lam = precision_dense.numpy()
    Sigma = np.linalg.inv(Lam)
    N, D, n = problem.n_states, problem.state_dim, problem.dof
    x = mean.reshape(N, D)
    phi = tg.factors.gp_transition(problem.dt, n).numpy()
    Qi = tg.factors.gp_precision(problem.dt, problem.qc, n).numpy()
    prior = 0.0
    for i in range(N - 1):
        A = np.zeros((D, N * D))
        A[:, i * D:(i + 1) * D] = phi
        A[:, (i + 1) * D:(i + 2) * D] = -np.eye(D)
        r = A @ mean
        prior += 0.5 * (r @ Qi @ r + np.trace(Qi @ A @ Sigma @ A.T))
    for idx, tgt, k in ((0, problem.start_state[0].numpy(), problem.boundary_cov),
                        (N - 1, problem.goal_state[0].numpy(), problem.goal_cov)):
        r = x[idx] - tgt
        prior += 0.5 * (r @ r + np.trace(Sigma[idx * D:(idx + 1) * D, idx * D:(idx + 1) * D])) / k
    g1, w1 = np.polynomial.hermite_e.hermegauss(degree)
    w1 = w1 / w1.sum()
    radius = problem.robot.radius
    coll = 0.0
    for i in range(1, N - 1):
        S = Sigma[i * D:i * D + n, i * D:i * D + n]
        L = np.linalg.cholesky(S)
        for a in range(degree):
            for b in range(degree):
                q = x[i, :n] + L @ np.array([g1[a], g1[b]])
                dist = problem.sdf(torch.tensor(q, dtype=f64)).item()
                h = max(0.0, problem.epsilon + radius - dist)
                coll += w1[a] * w1[b] * 0.5 * h * h / problem.sigma_obs
    ent = 0.5 * np.linalg.slogdet(Lam)[1]
    return {"prior": prior / T, "collision": coll / T, "entropy": ent, "total": (prior + coll) / T + ent}


@pytest.fixture(scope="module")
def entropy2():
    return tg.scenes.load("multi_obstacle_entropy2")


def test_objective_matches_independent_dense_evaluation(entropy2):
    p = entropy2.make_problem(0)
    g = torch.Generator().manual_seed(3)
    N, D = p.n_states, p.state_dim
    mean = p.straight_line() + 0.3 * torch.randn(1, N, D, generator=g, dtype=f64)
    A = torch.randn(N * D, N * D, generator=g, dtype=f64) * 0.1
    dense = BlockTridiag.from_dense(A @ A.T + 5 * torch.eye(N * D, dtype=f64), D)
    Lam = dense.to_dense()[0]          # block-tridiagonal by construction of from_dense
    for T in (1.0, 10.0):
        ours = tg.objective(p, mean, dense, temperature=T, quadrature=tg.GaussHermite(degree=6))
        ref = independent_objective(p, mean, Lam, T, 6)
        for k in ref:
            assert abs(ours[k].item() - ref[k]) <= 1e-9 * max(1.0, abs(ref[k])), k


def test_batch_equals_loop(entropy2):
    p = entropy2.make_problem(1)
    planner = entropy2.make_planner(iterations=6, low_temp_iterations=3)
    g = torch.Generator().manual_seed(0)
    init = tg.seeds.line_and_bridges(p, 4, seed_std=2.0, generator=g)
    batched = planner.solve(p, init_mean=init)
    for b in range(4):
        single = planner.solve(p, init_mean=init[b:b + 1])
        assert torch.allclose(batched.mean[b], single.mean[0], rtol=1e-10, atol=1e-10)
        assert torch.allclose(batched.precision.diag[b], single.precision.diag[0], rtol=1e-10, atol=1e-8)
        assert torch.allclose(batched.history["total"][:, b], single.history["total"][:, 0], rtol=1e-10)
        assert torch.allclose(batched.history["step"][:, b], single.history["step"][:, 0])


def paper_success(problem, result, init):
    """SPEC §4's criterion for the paper's 2-D scenes: centres out of every obstacle at interior
    support states, and the obstacle cost at the mean down ≥ 90 % from the straight line."""
    centres_free = bool((problem.sdf(result.mean[0, 1:-1, :2]) > 0).all())
    c0 = problem.state_cost(init)["collision"]
    c1 = problem.state_cost(result.mean)["collision"]
    return centres_free, float(1 - c1 / c0)


@pytest.mark.parametrize("pair", [0, 1, 2, 3])
def test_multi_obstacle_entropy2_plans_leave_obstacles(entropy2, pair):
    p = entropy2.make_problem(pair, warn_collisions=False)
    r = entropy2.make_planner().solve(p)
    free, drop = paper_success(p, r, p.straight_line())
    assert free and drop >= 0.9, (free, drop)
    tot = r.history["total"][:, 0]
    assert (tot[1:] <= tot[:-1] + 1e-9 * tot.abs().max()).all(), tot   # never increases (E[ψ] ≥ 0, so not at the T switch either)
    assert r.iterations == 15 and (r.history["step"][1:, 0] > 0).all()
    # the result's costs are the objective at the final temperature
    parts = tg.objective(p, r.mean, r.precision, temperature=100.0, quadrature=tg.GaussHermite(degree=6))
    assert torch.allclose(parts["total"], r.costs["total"], rtol=1e-12)


def test_stein_hessian_is_offered_and_differs(entropy2):
    p = entropy2.make_problem(3, warn_collisions=False)
    psd = entropy2.make_planner().solve(p)
    stein = entropy2.make_planner(hessian="stein").solve(p)
    assert not torch.allclose(psd.mean, stein.mean)
    # SPEC §1: on this pair the plain Hessian leaves the plan in the obstacles, the PSD one does not
    assert paper_success(p, psd, p.straight_line())[0]
    assert psd.costs["total"] < stein.costs["total"]


def test_samples_have_the_plan_covariance():
    p = tg.Problem(tg.PointRobot(dim=2, radius=0.5), far_sdf(), [0.0, 0.0], [3.0, 1.0], n_states=5, total_time=2.0)
    r = tg.GVIPlanner(temperature=1.0, high_temperature=None, iterations=100).solve(p)
    xs = r.sample(20000, generator=torch.Generator().manual_seed(1))
    assert xs.shape == (1, 20000, 5, 4)
    emp = torch.cov(xs[0, :, 2].T)
    assert torch.allclose(emp, r.marginal_covariances[0, 2], rtol=0.05, atol=0.05 * r.marginal_covariances[0, 2].abs().max())
    assert torch.allclose(xs[0].mean(0), r.mean[0], atol=0.05)


def test_float32_follows_inputs(entropy2):
    p = entropy2.make_problem(1, dtype=torch.float32)
    r = entropy2.make_planner(iterations=4, low_temp_iterations=2).solve(p)
    assert r.mean.dtype == torch.float32 and r.precision.dtype == torch.float32
    assert torch.isfinite(r.costs["total"]).all()


def test_bad_settings_raise_clear_errors():
    with pytest.raises(ValueError, match="temperature must be > 0"):
        tg.GVIPlanner(temperature=0.0)
    with pytest.raises(ValueError, match="step_size"):
        tg.GVIPlanner(step_size=1.5)
    with pytest.raises(ValueError, match="hessian"):
        tg.GVIPlanner(hessian="exact")
    robot = tg.PointRobot(dim=2, radius=0.5)
    with pytest.raises(ValueError, match="n_states must be an integer >= 3"):
        tg.Problem(robot, far_sdf(), [0, 0], [1, 1], n_states=2)
    with pytest.raises(ValueError, match="2 joint values"):
        tg.Problem(robot, far_sdf(), [0, 0, 0], [1, 1])
    with pytest.raises(ValueError, match="NaN or inf"):
        tg.Problem(robot, far_sdf(), [0, float("nan")], [1, 1])
    with pytest.raises(ValueError, match="sigma_obs must be > 0"):
        tg.Problem(robot, far_sdf(), [0, 0], [1, 1], sigma_obs=-1.0)
    with pytest.raises(ValueError, match="3-D"):
        tg.Problem(tg.PointRobot(dim=3, radius=0.5), far_sdf(), [0, 0, 0], [1, 1, 1])
