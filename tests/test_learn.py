"""Differentiable planning, custom factors and GVIPlanLayer (issue 7, items 1-3)."""
import math

import pytest
import torch

import torch_gvimp as tg
from torch_gvimp.gvi.evaluate import psd_part
from torch_gvimp.learn import BatchedSDF, CallableFactor, GVIPlanLayer, PairFactor
from torch_gvimp.linalg import BlockTridiag

f64 = torch.float64


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    # two shared cores: intra-op threads only fight each other on these tiny problems
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


BOX = dict(centers=[[0.0, 0.0]], sizes=[[2.0, 2.0]], origin=(-5.0, -5.0), shape=(40, 40), cell_size=10 / 39)


def box_sdf():
    return tg.SDFGrid.from_boxes(BOX["centers"], BOX["sizes"], origin=BOX["origin"], shape=BOX["shape"],
                                 cell_size=BOX["cell_size"])


def far_sdf():
    return tg.SDFGrid(torch.full((4, 4), 100.0, dtype=f64), origin=(-10.0, -10.0), cell_size=10.0)


def small_planner(iterations=4, **kw):
    return tg.GVIPlanner(temperature=1.0, high_temperature=None, iterations=iterations, step_size=0.5,
                         quadrature=tg.GaussHermite(3), differentiable=True, **kw)


def projected(result, R=None, seed=0):
    """A few fixed random combinations of everything a plan returns (mean, Σ blocks, cost parts):
    gradcheck then needs one backward pass per combination instead of one per entry."""
    parts = [result.mean.flatten(), result.marginal_covariances.flatten()]
    parts += [result.costs[k].flatten() for k in ("prior", "collision", "entropy", "total")]
    out = torch.cat(parts)
    g = torch.Generator().manual_seed(seed)
    R = torch.randn(out.numel(), 5, generator=g, dtype=out.dtype) / math.sqrt(out.numel())
    return out @ R


# ---------------------------------------------------------------------------------------------
# PSD part: finite, correct gradients where eigh's own backward gives NaN
# ---------------------------------------------------------------------------------------------

def test_psd_part_gradient_matches_finite_differences():
    g = torch.Generator().manual_seed(1)
    A = torch.randn(6, 3, 3, generator=g, dtype=f64)
    A = (A + A.mT).requires_grad_(True)                 # mixed-sign, distinct eigenvalues
    assert torch.autograd.gradcheck(psd_part, (A,))
    # repeated eigenvalues (0, 0) and (2, 2): eigh's backward is NaN there, ours is finite
    Z = torch.zeros(2, 2, 2, dtype=f64)
    Z[1] = 2 * torch.eye(2, dtype=f64)
    Z.requires_grad_(True)
    W = torch.tensor([[1.0, 0.3], [0.3, -2.0]], dtype=f64)
    (gz,) = torch.autograd.grad((psd_part(Z) * W).sum(), Z)
    assert torch.isfinite(gz).all()
    # the PSD part of 2I + tE is 2I + tE for small t: gradient W itself
    assert torch.allclose(gz[1], W, atol=1e-12)


def test_psd_part_at_a_zero_eigenvalue_equals_central_differences():
    # S = diag(5, 0): f(S + tE) has a kink at t = 0 along the zero eigenvector; the backward uses
    # f'(0) = 1/2, the (linear) central derivative
    S = torch.diag(torch.tensor([5.0, 0.0], dtype=f64))
    E = torch.tensor([[0.2, 0.7], [0.7, 1.3]], dtype=f64)
    W = torch.tensor([[0.4, -0.1], [-0.1, 0.9]], dtype=f64)
    h = 1e-6
    fd = ((psd_part(S + h * E) * W).sum() - (psd_part(S - h * E) * W).sum()) / (2 * h)
    X = S.clone().requires_grad_(True)
    (g,) = torch.autograd.grad((psd_part(X) * W).sum(), X)
    assert abs(float((g * E).sum()) - float(fd)) < 1e-6       # f'(0) = 0 or 1 would be 0.58 off


# ---------------------------------------------------------------------------------------------
# item 1: gradcheck through the unrolled planner
# ---------------------------------------------------------------------------------------------

def plan(values, start, goal, qc, sigma, eps, hessian="psd", extra=(), interpolation=0):
    base = box_sdf()
    sdf = tg.SDFGrid(values, base.origin, base.cell_size)
    p = tg.Problem(tg.PointRobot(2, 0.5), sdf, start, goal, n_states=6, total_time=2.0, qc=qc, sigma_obs=sigma,
                   epsilon=eps, extra_factors=extra, interpolation=interpolation)
    return small_planner(hessian=hessian).solve(p)


def scalar_inputs():
    t = lambda *v: torch.tensor(v if len(v) > 1 else v[0], dtype=f64, requires_grad=True)  # noqa: E731
    return t(-4.0, 0.3), t(4.0, -0.2), t(0.8), t(0.02), t(0.4)


@pytest.mark.parametrize("hessian", ["psd", "stein"])
def test_gradcheck_start_goal_qc_sigma_epsilon(hessian):
    values = box_sdf().values
    r = plan(values, *[x.detach() for x in scalar_inputs()], hessian=hessian)
    assert float(r.costs["collision"]) > 1.0            # the plan is shaped by the obstacle
    assert torch.autograd.gradcheck(lambda *a: projected(plan(values, *a, hessian=hessian)), scalar_inputs())


def test_gradcheck_sdf_values():
    base = box_sdf()
    fixed = [x.detach() for x in scalar_inputs()]
    values = base.values.clone().requires_grad_(True)
    # every node value at once, along random directions (gradcheck's fast mode) ...
    assert torch.autograd.gradcheck(lambda v: projected(plan(v, *fixed)), (values,), fast_mode=True)
    # ... and entry by entry on the nodes next to the box face the plan leans on
    r = plan(values, *fixed)
    (g,) = torch.autograd.grad(r.costs["total"].sum(), values)
    idx = g.abs().flatten().argsort(descending=True)[:12]
    assert g.flatten()[idx].abs().min() > 0

    def on_patch(theta):
        v = base.values.flatten().index_put((idx,), theta).reshape(base.values.shape)
        return projected(plan(v, *fixed))
    theta = base.values.flatten()[idx].clone().requires_grad_(True)
    assert torch.autograd.gradcheck(on_patch, (theta,))


def test_gradcheck_custom_factor_parameters_with_interpolation():
    values = box_sdf().values
    fixed = [x.detach() for x in scalar_inputs()]

    def run(w, c):
        pull = CallableFactor(lambda q: 0.5 * w * (q - c).square().sum(-1), dof=2, on="q", name="pull")
        return projected(plan(values, *fixed, extra=[pull], interpolation=1))
    w = torch.tensor(3.0, dtype=f64, requires_grad=True)
    c = torch.tensor([0.0, 2.5], dtype=f64, requires_grad=True)
    assert torch.autograd.gradcheck(run, (w, c))


# ---------------------------------------------------------------------------------------------
# item 2: custom factors
# ---------------------------------------------------------------------------------------------

def random_precision(B, N, D, seed=0):
    """A random SPD block-tridiagonal Λ (diagonally dominant)."""
    g = torch.Generator().manual_seed(seed)
    lower = 0.3 * torch.randn(B, N - 1, D, D, generator=g, dtype=f64)
    A = torch.randn(B, N, D, D, generator=g, dtype=f64)
    diag = A @ A.mT + 3.0 * torch.eye(D, dtype=f64)
    return BlockTridiag(diag, lower)


def test_custom_factor_expectations_match_hand_computed_closed_forms():
    N, n, D = 7, 2, 4
    p_far = dict(n_states=N, total_time=2.0)
    c = torch.tensor([0.5, -1.0], dtype=f64)
    w, k, u = 3.0, 2.0, torch.tensor([0.3, -0.2, 1.0, 0.5], dtype=f64)
    unary_q = CallableFactor(lambda q: 0.5 * w * (q - c).square().sum(-1), dof=n, on="q", name="uq")
    unary_x = CallableFactor(lambda x: (x * u).sum(-1).square(), dof=n, on="x", name="ux", states=[2, -1])
    pair = PairFactor(lambda a, b: 0.5 * k * (b - a).square().sum(-1), dof=n, on="q", name="pair")
    prob = tg.Problem(tg.PointRobot(2, 0.5), far_sdf(), [-3.0, 0.0], [3.0, 1.0], extra_factors=[unary_q, unary_x, pair],
                      **p_far)
    g = torch.Generator().manual_seed(3)
    mean = prob.straight_line() + 0.3 * torch.randn(1, N, D, generator=g, dtype=f64)
    lam = random_precision(1, N, D)
    parts = tg.objective(prob, mean, lam, temperature=1.0, quadrature=tg.GaussHermite(degree=3))
    # independent: the dense Σ = Λ⁻¹ and the Gaussian moment formulas
    S = torch.linalg.inv(lam.to_dense()[0])
    mu = mean[0]
    blk = lambda i, j: S[i * D:(i + 1) * D, j * D:(j + 1) * D]  # noqa: E731
    e_uq = sum(0.5 * w * ((mu[i, :n] - c).square().sum() + torch.trace(blk(i, i)[:n, :n])) for i in range(1, N - 1))
    e_ux = sum((u @ mu[i]) ** 2 + u @ blk(i, i) @ u for i in (2, N - 1))
    e_pair = sum(0.5 * k * ((mu[i + 1, :n] - mu[i, :n]).square().sum()
                            + torch.trace(blk(i + 1, i + 1)[:n, :n] + blk(i, i)[:n, :n] - 2 * blk(i + 1, i)[:n, :n]))
                 for i in range(N - 1))
    assert torch.allclose(parts["uq"], e_uq.reshape(1), rtol=1e-11)
    assert torch.allclose(parts["ux"], e_ux.reshape(1), rtol=1e-11)
    assert torch.allclose(parts["pair"], e_pair.reshape(1), rtol=1e-11)
    # the MAP cost of the same factors (GPMP2's) is ψ at the mean
    sc = prob.state_cost(mean)
    assert torch.allclose(sc["uq"], sum(0.5 * w * (mu[i, :n] - c).square().sum() for i in range(1, N - 1)).reshape(1))
    assert torch.allclose(sc["pair"], sum(0.5 * k * (mu[i + 1, :n] - mu[i, :n]).square().sum()
                                          for i in range(N - 1)).reshape(1))


def dense_posterior(problem, extra_precision, extra_rhs):
    d, lo = problem.prior_precision(1)
    P = BlockTridiag(d, lo).to_dense()[0] + extra_precision
    D = problem.state_dim
    b = torch.zeros(P.shape[0], dtype=f64)
    b[:D] = problem.start_state[0] / problem.boundary_cov
    b[-D:] = problem.goal_state[0] / problem.goal_cov
    return torch.linalg.solve(P, b + extra_rhs), torch.linalg.inv(P)


def test_via_point_pull_moves_the_mean_to_the_via_point():
    N, D, k = 7, 4, 3
    via = torch.tensor([0.0, 3.0], dtype=f64)
    w = 2e4
    pull = CallableFactor(lambda q: 0.5 * w * (q - via).square().sum(-1), dof=2, on="q", states=[k], name="via")
    make = lambda extra: tg.Problem(tg.PointRobot(2, 0.5), far_sdf(), [-3.0, 0.0], [3.0, 0.0], n_states=N,  # noqa: E731
                                    total_time=2.0, extra_factors=extra)
    planner = tg.GVIPlanner(temperature=1.0, high_temperature=None, iterations=60, quadrature=tg.GaussHermite(3))
    free = planner.solve(make([]))
    r = planner.solve(make([pull]))
    assert (free.mean[0, k, :2] - via).norm() > 2.5          # without it the line stays on y = 0
    assert (r.mean[0, k, :2] - via).norm() < 0.01             # the pull puts state k on the via-point
    # and it is exactly the Gaussian posterior with w·I added on q_k
    Pw = torch.zeros(N * D, N * D, dtype=f64)
    Pw[k * D:k * D + 2, k * D:k * D + 2] = w * torch.eye(2, dtype=f64)
    bw = torch.zeros(N * D, dtype=f64)
    bw[k * D:k * D + 2] = w * via
    mu, Sigma = dense_posterior(r.problem, Pw, bw)
    assert torch.allclose(r.mean[0].reshape(-1), mu, atol=1e-7, rtol=0)
    assert torch.allclose(r.marginal_covariances[0, k], Sigma[k * D:(k + 1) * D, k * D:(k + 1) * D], atol=1e-9)
    assert float(r.costs["via"]) > 0


def test_pair_factor_posterior_and_gpmp2_residual_form():
    N, D, k = 7, 4, 10.0
    smooth = PairFactor(lambda a, b: 0.5 * k * (b - a).square().sum(-1), dof=2, on="q", name="smooth")
    p = tg.Problem(tg.PointRobot(2, 0.5), far_sdf(), [-3.0, 0.0], [3.0, 1.0], n_states=N, total_time=2.0,
                   extra_factors=[smooth])
    r = tg.GVIPlanner(temperature=1.0, high_temperature=None, iterations=60).solve(p)
    Pk = torch.zeros(N * D, N * D, dtype=f64)
    for i in range(N - 1):
        A = torch.zeros(2, N * D, dtype=f64)
        A[:, i * D:i * D + 2] = -torch.eye(2, dtype=f64)
        A[:, (i + 1) * D:(i + 1) * D + 2] = torch.eye(2, dtype=f64)
        Pk += k * A.T @ A
    mu, _ = dense_posterior(p, Pk, torch.zeros(N * D, dtype=f64))
    assert torch.allclose(r.mean[0].reshape(-1), mu, atol=1e-7, rtol=0)
    # the same factor given as a residual drives GPMP2 (Gauss–Newton) to the same MAP = mean
    res = PairFactor(residual=lambda a, b: math.sqrt(k) * (b - a), dof=2, on="q", name="smooth")
    p2 = tg.Problem(tg.PointRobot(2, 0.5), far_sdf(), [-3.0, 0.0], [3.0, 1.0], n_states=N, total_time=2.0,
                    extra_factors=[res])
    m = tg.gpmp2.GPMP2(iterations=30).solve(p2)
    assert torch.allclose(m.mean[0].reshape(-1), mu, atol=1e-6, rtol=0)


def test_custom_factor_module_parameters_and_shape_errors():
    net = torch.nn.Sequential(torch.nn.Linear(2, 8), torch.nn.Tanh(), torch.nn.Linear(8, 1)).double()
    f = CallableFactor(lambda q: torch.nn.functional.softplus(net(q)).squeeze(-1), dof=2, module=net, name="net")
    assert len(list(f.parameters())) == 4
    assert f.psi(torch.zeros(3, 5, 2, dtype=f64)).shape == (3, 5)
    bad = CallableFactor(lambda q: q.sum(-1, keepdim=True), dof=2, name="bad")
    with pytest.raises(ValueError, match="shape"):
        bad.psi(torch.zeros(3, 2, dtype=f64))
    with pytest.raises(ValueError, match="exactly one"):
        CallableFactor(dof=2)
    with pytest.raises(ValueError, match="on must be"):
        CallableFactor(lambda q: q.sum(-1), dof=2, on="qd")
    p = tg.Problem(tg.PointRobot(2, 0.5), far_sdf(), [-3.0, 0.0], [3.0, 0.0], n_states=5,
                   extra_factors=[CallableFactor(lambda q: q.sum(-1), dof=2, states=[9])])
    with pytest.raises(ValueError, match="outside 0..4"):
        tg.objective(p, p.straight_line(), BlockTridiag.identity(1, 5, 4, 20.0, dtype=f64))
    with pytest.raises(ValueError, match="built for 3 dof"):
        q3 = tg.Problem(tg.PointRobot(2, 0.5), far_sdf(), [-3.0, 0.0], [3.0, 0.0], n_states=5,
                        extra_factors=[CallableFactor(lambda q: q.sum(-1), dof=3, states=[1])])
        q3.state_cost(q3.straight_line())


# ---------------------------------------------------------------------------------------------
# item 3: the layer
# ---------------------------------------------------------------------------------------------

def batch_inputs():
    grids = [tg.SDFGrid.from_boxes([[0.0, c]], [[2.0, 2.0]], origin=(-5.0, -5.0), shape=(41, 41), cell_size=0.25)
             for c in (0.0, 0.6, -0.5)]
    values = torch.stack([g.values for g in grids])
    start = torch.tensor([[-4.0, 0.3], [-4.0, 1.0], [-4.0, -0.6]], dtype=f64)
    goal = torch.tensor([[4.0, -0.2], [4.0, 0.9], [4.0, -0.3]], dtype=f64)
    return grids, values, start, goal


def test_batched_sdf_equals_each_grid_and_maps_seeds_problem_major():
    grids, values, _, _ = batch_inputs()
    sdf = BatchedSDF(values, origin=(-5.0, -5.0), cell_size=0.25)
    g = torch.Generator().manual_seed(0)
    pts = torch.rand(3, 7, 5, 2, generator=g, dtype=f64) * 14 - 7          # also outside the grid
    out = sdf(pts)
    for b in range(3):
        assert torch.allclose(out[b], grids[b](pts[b]), atol=1e-13)
    rep = sdf(pts.repeat_interleave(2, 0))                                    # 2 seeds per problem
    assert torch.allclose(rep[1::2], out, atol=0) and torch.allclose(rep[::2], out, atol=0)
    with pytest.raises(ValueError, match="multiple of 3"):
        sdf(pts[:2])


def test_layer_batch_equals_one_problem_at_a_time():
    grids, values, start, goal = batch_inputs()
    layer = GVIPlanLayer(tg.PointRobot(2, 0.5), small_planner(5), origin=(-5.0, -5.0), cell_size=0.25, n_states=6,
                         sigma_obs=0.02, epsilon=0.4)
    r = layer(start, goal, values)
    for b in range(3):
        rb = layer(start[b:b + 1], goal[b:b + 1], grids[b])
        assert torch.allclose(r.mean[b], rb.mean[0], atol=1e-10)
        assert torch.allclose(r.costs["total"][b], rb.costs["total"][0], rtol=1e-10)


def test_layer_gradients_are_finite_and_adam_reduces_the_imitation_loss():
    _, values, start, goal = batch_inputs()
    kw = dict(origin=(-5.0, -5.0), cell_size=0.25, n_states=6)
    teacher = GVIPlanLayer(tg.PointRobot(2, 0.5), small_planner(6), sigma_obs=0.004, epsilon=0.8, **kw)
    with torch.no_grad():
        demos = teacher(start, goal, values).mean[..., :2]
    net = torch.nn.Linear(2, 1).double()
    torch.nn.init.zeros_(net.weight)
    torch.nn.init.zeros_(net.bias)
    cost = CallableFactor(lambda q: torch.nn.functional.softplus(net(q)).squeeze(-1), dof=2, module=net, name="net")
    student = GVIPlanLayer(tg.PointRobot(2, 0.5), small_planner(6), sigma_obs=0.05, epsilon=0.3,
                           learn=("sigma_obs", "epsilon"), extra_factors=[cost], **kw)
    names = {n for n, _ in student.named_parameters()}
    assert {"log_sigma_obs", "log_epsilon", "factors.0.module.weight", "factors.0.module.bias"} <= names
    opt = torch.optim.Adam(student.parameters(), lr=0.3)
    losses = []
    for _ in range(6):
        opt.zero_grad()
        r = student(start, goal, values)
        loss = (r.mean[..., :2] - demos).square().mean()
        loss.backward()
        grads = {name: p.grad for name, p in student.named_parameters()}
        assert all(g is not None and torch.isfinite(g).all() for g in grads.values()), grads
        assert grads["log_sigma_obs"].abs() > 0 and grads["log_epsilon"].abs() > 0
        losses.append(loss.item())
        opt.step()
    print("imitation losses", losses)
    assert losses[-1] < 0.6 * losses[0], losses
    assert student.value("epsilon").item() > 0.3               # ε moved toward the teacher's 0.8
    values_g = values.clone().requires_grad_(True)
    (gv,) = torch.autograd.grad(student(start, goal, values_g).mean.sum(), values_g)
    assert torch.isfinite(gv).all() and gv.abs().sum() > 0


def test_layer_rejects_mismatched_batches():
    _, values, start, goal = batch_inputs()
    layer = GVIPlanLayer(tg.PointRobot(2, 0.5), small_planner(2), origin=(-5.0, -5.0), cell_size=0.25, n_states=6)
    with pytest.raises(ValueError, match="3 SDF grids for a batch of 2"):
        layer(start[:2], goal[:2], values)
    with pytest.raises(ValueError, match="learn may name"):
        GVIPlanLayer(tg.PointRobot(2, 0.5), learn=("temperature",))
