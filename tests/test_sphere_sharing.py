"""One sphere-centre evaluation shared by the obstacle and the self-collision factor (issue 13.3's
cost), and the analytic sphere-factor Jacobians of GPMP2's Gauss–Newton terms."""
from __future__ import annotations

import warnings

import pytest
import torch

import torch_gvimp as tg
from torch_gvimp import defaults as tgd
from torch_gvimp.factors import sphere_centers_jacobian
from torch_gvimp.gpmp2.solver import _residual_jacobian
from torch_gvimp.gvi.evaluate import evaluate, natural_gradient
from torch_gvimp.quadrature import default_quadrature

F64 = torch.float64


@pytest.fixture(scope="module")
def wam_desk():
    scene = tg.scenes.load("wam_desk")
    robot = tg.robots.load("wam", **scene.robot_kwargs)
    start, goal = (torch.tensor(v, dtype=F64) for v in scene.pairs[0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = tg.Problem(robot, scene.sdf, start, goal, self_collision=True, dtype=F64, interpolation=2,
                       **{k: v for k, v in tgd.problem_defaults(robot).items() if k != "interpolation"})
    assert p.self_collision_factor is not None
    return p


class CountingRobot:
    """Wraps a robot and counts its sphere-centre passes: sphere_centers calls, and the compiled
    kernel's centres-with-Jacobian calls (one pass each)."""

    def __init__(self, robot):
        self.robot, self.calls = robot, 0

    def __getattr__(self, name):
        return getattr(self.robot, name)

    def sphere_centers(self, q):
        self.calls += 1
        return self.robot.sphere_centers(q)

    def compiled_sphere_jacobian(self, q):
        got = self.robot.compiled_sphere_jacobian(q)
        self.calls += got is not None            # None: the forward-mode pass counts instead
        return got


def _folded_mean(p):
    # a mean through the desk that folds the elbow: both factors have active hinges
    mu = p.straight_line()
    mu[..., 3] = mu[..., 3] + 1.4 * torch.sin(torch.linspace(0, 3.14159, p.n_states, dtype=F64))
    return mu


def test_shared_centres_equal_separate_evaluations(wam_desk):
    """Objective and natural gradient with the shared centres equal those where every factor
    computes its own centres from ψ(q) (sphere_robot cleared), to 1e-12 in float64."""
    p = wam_desk
    mu = _folded_mean(p)
    lam = tg.BlockTridiag.identity(1, p.n_states, p.state_dim, scale=50.0, dtype=F64)
    rule = default_quadrature(p.dof)
    shared = evaluate(p, mu, lam, 1.0, rule)
    g1, H1 = natural_gradient(p, mu, shared, 1.0)
    sphere = [f for f in p.state_factors if f.sphere_robot is not None]
    assert [f.name for f in sphere] == ["collision", "self_collision"]
    try:
        for f in sphere:
            f.sphere_robot = None                      # the path before sharing: psi(q) does its own FK
        alone = evaluate(p, mu, lam, 1.0, rule)
        g0, H0 = natural_gradient(p, mu, alone, 1.0)
    finally:
        for f in sphere:
            f.sphere_robot = p.robot
    assert float(shared.costs["self_collision"]) > 1.0 and float(shared.costs["collision"]) > 1.0
    for k in alone.costs:
        torch.testing.assert_close(shared.costs[k], alone.costs[k], rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(g1, g0, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(H1.diag, H0.diag, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(H1.lower, H0.lower, rtol=1e-12, atol=1e-12)
    # and the state cost (GPMP2's cost) with shared centres equals ψ(q) factor by factor
    x = _folded_mean(p)
    sc = p.state_cost(x)
    assert p.epsilon_fade > 0                            # the defaults' ε per tap, near the ends
    for f in p.state_factors:
        z = p.taps.states(x)[..., : f.rows]
        eps = p.tap_epsilon(f, p.taps)
        ref = (f.psi(z) if eps is None else f.psi(z, epsilon=eps)) * p.taps.mask.to(F64)
        ref = ref.sum((-1, -2))
        torch.testing.assert_close(sc[f.name], ref, rtol=1e-12, atol=0)
    c = p.clearances(x)
    torch.testing.assert_close(c["obstacle"], p.clearance(x), rtol=0, atol=0)
    torch.testing.assert_close(c["self"], p.self_clearance(x), rtol=0, atol=0)


def test_centres_computed_once_per_chunk(wam_desk):
    """One sphere_centers call per node chunk for both sphere factors (was one per factor)."""
    import copy
    p = copy.copy(wam_desk)
    counting = CountingRobot(p.robot)
    p.obstacle = copy.copy(p.obstacle)
    p.obstacle.sphere_robot = p.obstacle.robot = counting
    sc = copy.copy(p.self_collision_factor)
    sc.sphere_robot = sc.robot = counting
    p.state_factors = [p.obstacle if f is wam_desk.obstacle else sc if f is wam_desk.self_collision_factor else f
                       for f in p.state_factors]
    mu = _folded_mean(p)
    lam = tg.BlockTridiag.identity(1, p.n_states, p.state_dim, scale=50.0, dtype=F64)
    # the faded ε's end distances: one FK per factor and end, once per problem (then cached)
    for f in (p.obstacle, sc):
        p.tap_epsilon(f, p.taps)
    assert counting.calls == 4
    p.tap_epsilon(p.obstacle, p.taps)
    assert counting.calls == 4
    counting.calls = 0
    evaluate(p, mu, lam, 1.0, default_quadrature(p.dof), chunk_nodes=10 ** 9)
    assert counting.calls == 1
    counting.calls = 0
    p.state_cost(mu)
    assert counting.calls == 1
    counting.calls = 0
    tg.GPMP2().gauss_newton(p, mu)
    assert counting.calls == 1


def test_sphere_centre_jacobian_against_autograd(wam_desk):
    robot = wam_desk.robot
    q = torch.randn(5, robot.dof, dtype=F64, generator=torch.Generator().manual_seed(3))
    c, J = sphere_centers_jacobian(robot, q)
    torch.testing.assert_close(c, robot.sphere_centers(q), rtol=0, atol=1e-15)
    ref = torch.autograd.functional.jacobian(lambda v: robot.sphere_centers(v), q)   # (5, S, 3, 5, n)
    ref = torch.stack([ref[m, :, :, m] for m in range(5)])
    torch.testing.assert_close(J, ref, rtol=1e-12, atol=1e-12)


def test_sphere_centre_jacobian_through_a_mimic_joint():
    """The Panda with its finger as a planning coordinate: finger 2 follows finger 1 through the
    mimic map θ = A [q; 1], a prismatic joint, both under forward-mode AD."""
    from torch_gvimp.robots.registry import robots_dir
    from torch_gvimp.robots.urdf import URDFRobot
    robot = URDFRobot(robots_dir() / "panda" / "panda.urdf", spheres=robots_dir() / "panda" / "spheres.yaml")
    assert robot.dof == 8 and robot.mimic_joints
    lo, hi = (t.to(F64) for t in robot.joint_limits)
    q = lo + (hi - lo) * torch.rand(4, robot.dof, dtype=F64, generator=torch.Generator().manual_seed(5))
    c, J = sphere_centers_jacobian(robot, q)
    torch.testing.assert_close(c, robot.sphere_centers(q), rtol=0, atol=1e-15)
    ref = torch.autograd.functional.jacobian(lambda v: robot.sphere_centers(v), q)
    ref = torch.stack([ref[m, :, :, m] for m in range(4)])
    torch.testing.assert_close(J, ref, rtol=1e-12, atol=1e-12)
    assert float(J[..., -1].abs().max()) > 0.5          # the finger coordinate moves finger spheres


@pytest.mark.parametrize("dtype", [torch.float32, F64])
def test_compiled_fk_equals_the_torch_path(dtype, monkeypatch):
    """The numba FK kernel gives the torch path's sphere centres and forward-mode Jacobian, on the
    shipped UR5 and on the Panda with its mimic finger (θ = A [q; 1], a prismatic joint); it
    stands aside where an autograd graph is asked for."""
    from torch_gvimp.robots import urdf as U
    from torch_gvimp.robots.registry import robots_dir
    if not U._fk_kernel_usable(torch.zeros(1, 2, dtype=dtype)):
        pytest.skip("numba FK kernel not available")
    panda = U.URDFRobot(robots_dir() / "panda" / "panda.urdf", spheres=robots_dir() / "panda" / "spheres.yaml")
    for robot in (tg.robots.load("ur5"), panda):
        lo, hi = (t.to(dtype) for t in robot.joint_limits)
        q = lo + (hi - lo) * torch.rand(3, 6, robot.dof, dtype=dtype, generator=torch.Generator().manual_seed(7))
        c = robot.sphere_centers(q)
        cj, J = robot.compiled_sphere_jacobian(q.reshape(-1, robot.dof))
        monkeypatch.setattr(U, "_fk_kernel_usable", lambda q: False)
        assert robot.compiled_sphere_jacobian(q.reshape(-1, robot.dof)) is None
        c_ref = robot.sphere_centers(q)
        cj_ref, J_ref = sphere_centers_jacobian(robot, q.reshape(-1, robot.dof))       # forward-mode AD
        monkeypatch.undo()
        tol = dict(rtol=0, atol=1e-12) if dtype == F64 else dict(rtol=0, atol=1e-5)
        assert c.dtype == dtype and c.shape == c_ref.shape == (3, 6, robot.num_spheres, 3)
        torch.testing.assert_close(c, c_ref, **tol)
        torch.testing.assert_close(cj, c_ref.reshape(cj.shape), **tol)
        torch.testing.assert_close(J, J_ref, **tol)
        assert float(J.abs().max()) > 0.5
    qg = torch.zeros(2, panda.dof, dtype=dtype, requires_grad=True)
    assert panda.compiled_sphere_jacobian(qg) is None                   # a graph asked for: torch's FK
    panda.sphere_centers(qg).sum().backward()
    assert qg.grad is not None and float(qg.grad.abs().sum()) > 0


def autograd_gauss_newton_terms(p, x, f):
    """(f, JᵀW e, JᵀW J) of a state factor at its taps from reverse-mode autograd of its error, with
    the problem's ε per tap (:meth:`~torch_gvimp.Problem.tap_epsilon`) where it has one: the
    reference for GPMP2's analytic sphere Jacobians."""
    taps = p.taps_of(f)
    mask = taps.mask.to(x.dtype)
    zz = taps.states(x)[..., : f.rows]
    eps = p.tap_epsilon(f, taps)
    if eps is not None:
        eps = eps.expand(*zz.shape[:-1], eps.shape[-1]).reshape(-1, eps.shape[-1])
    e, Jz = _residual_jacobian(f, zz.reshape(-1, f.rows), eps)
    e = e.reshape(*zz.shape[:-1], -1) * mask[..., None]
    Jz = Jz.reshape(*zz.shape[:-1], -1, f.rows) * mask[..., None, None]
    W = float(f.weight)
    return f, W * (Jz.mT @ e.unsqueeze(-1)).squeeze(-1), W * (Jz.mT @ Jz)


def test_analytic_error_jacobians_against_autograd(wam_desk):
    """e and ∂e/∂q of both sphere factors from ∂c/∂q equal reverse-mode autograd (float64), at
    folded configurations and through the desk, where many hinges are active."""
    p = wam_desk
    x = _folded_mean(p)
    z = p.taps.states(x)[..., : p.dof].reshape(-1, p.dof)
    c, Jc = sphere_centers_jacobian(p.robot, z)
    for f in (p.obstacle, p.self_collision_factor):
        e, J = f.error_jacobian_from_centers(z, c, Jc)
        e_ref, J_ref = _residual_jacobian(f, z)
        assert (e > 0).sum() > 5, f.name
        torch.testing.assert_close(e, e_ref, rtol=1e-12, atol=1e-12)
        torch.testing.assert_close(J, J_ref, rtol=1e-10, atol=1e-9)
    # and the assembled Gauss–Newton system is the same
    g, H = tg.GPMP2().gauss_newton(p, x)
    from torch_gvimp.factors import assemble

    g0, d0, l0 = assemble(p, x, (autograd_gauss_newton_terms(p, x, f) for f in p.state_factors))
    torch.testing.assert_close(g, g0, rtol=1e-10, atol=1e-6)
    torch.testing.assert_close(H.diag, d0, rtol=1e-10, atol=1e-6)
    torch.testing.assert_close(H.lower, l0, rtol=1e-10, atol=1e-6)


@pytest.mark.parametrize("prior_scale", [1.0, 0.0125])
def test_gauss_newton_costs_are_map_cost(wam_desk, prior_scale):
    """The costs GPMP2's Levenberg–Marquardt reads off its Gauss–Newton residuals (one evaluation of
    the state factors per iteration) are map_cost's, part by part, at folded means whose hinges are
    active and at the straight line."""
    from torch_gvimp.gpmp2 import map_cost
    p = wam_desk
    for x in (_folded_mean(p), p.prior_mean(1)):
        _, _, cost = tg.GPMP2(prior_scale=prior_scale).gauss_newton_and_cost(p, x)
        ref = map_cost(p, x, prior_scale)
        assert set(cost) == set(ref)
        for k in ref:
            torch.testing.assert_close(cost[k], ref[k], rtol=1e-12, atol=1e-12, msg=k)
    assert float(map_cost(p, _folded_mean(p))["collision"].min()) > 0       # the hinges were active


# --------------------------------------------------------------- a start that collides with itself
FOLDED = [0.1, 0.2, -0.1, 3.0, 0.05, 0.3, 0.2]          # elbow at 3 rad: the hand folds onto the shoulder


@pytest.fixture(scope="module")
def folded_plan():
    scene = tg.scenes.load("wam_desk")
    robot = tg.robots.load("wam", **scene.robot_kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = tg.Problem(robot, scene.sdf, torch.tensor(FOLDED, dtype=F64), torch.tensor(scene.pairs[0][1], dtype=F64),
                       **tgd.problem_defaults(robot))
    r = tgd.plan_with_defaults(p, seeds=2, planner=tg.GVIPlanner(iterations=4),
                               strategy={"restarts": 3, "map_rescue": True, "polish_iterations": 2},
                               generator=torch.Generator().manual_seed(0))
    return p, r


def test_self_colliding_start_is_not_boundary_clear(folded_plan):
    p, r = folded_plan
    assert bool((p.boundary_clearance()["start"] >= 0).all())            # clear of the desk ...
    assert float(p.boundary_self_clearance()["start"]) < -0.05            # ... but not of itself
    assert float(p.boundary_self_clearance()["goal"]) > 0
    assert p.boundary_clear() is False
    # no restarts, polish or MAP rescue in vain: one plan stage
    assert r.report.boundary_clear is False
    assert [s.stage for s in r.report.stages] == ["plan 0"]


def test_cli_summary_reports_self_clearance_apart(folded_plan):
    from torch_gvimp import cli
    from torch_gvimp.explore import rank
    p, r = folded_plan
    text = cli._own_check_failure(r, r.report.best_index)
    c = float(p.boundary_self_clearance()["start"])
    assert f"the start collides with itself (self clearance {c:.3g})" in text
    assert f"self clearance {r.report.checks[r.report.best_index].self_clearance:.3g}" in text
    summary = " ".join(cli._summary(r, rank(r), {}, [], 0.1).split())
    strict = float(p.self_clearance(r.mean[r.report.best_index: r.report.best_index + 1])[0])
    assert f"clearance {float(r.clearance[r.report.best_index]):.3g}, self clearance {strict:.3g}" in summary


# --------------------------------------------------------------- SRDF files: problem settings, shipped WAM
def test_problem_srdf_is_read_from_the_problem_files_folder(tmp_path, monkeypatch):
    from torch_gvimp import problem_file
    from torch_gvimp.robots import self_pairs as sp
    folder = tmp_path / "task"
    folder.mkdir()
    (folder / "mine.srdf").write_text(
        '<robot name="wam"><disable_collisions link1="wam_dh_2" link2="wam_dh_7" reason="User"/></robot>')
    (folder / "plan.yaml").write_text(
        "robot: wam\nscene: wam_desk\nproblem:\n  srdf: mine.srdf\n  n_states: 5\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)                                      # not the file's folder
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        setup = problem_file.load(folder / "plan.yaml")
    f = setup.problem.self_collision_factor
    robot = setup.problem.robot
    want = sp.self_pairs(robot, srdf=folder / "mine.srdf")
    assert ("wam_dh_2", "wam_dh_7") not in want.link_pairs
    assert torch.equal(f.pairs, want.pairs)
    assert f.num_pairs != sp.pairs_for(robot).shape[0]                  # not the default set
    # a flag's relative path is read from the current folder
    (elsewhere / "flag.srdf").write_text(
        '<robot name="wam"><disable_collisions link1="wam_dh_1" link2="wam_dh_7" reason="User"/></robot>')
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        setup = problem_file.load(folder / "plan.yaml", {"problem.srdf": "flag.srdf"})
    assert torch.equal(setup.problem.self_collision_factor.pairs,
                       sp.self_pairs(robot, srdf=elsewhere / "flag.srdf").pairs)


def test_shipped_wam_srdf_equals_the_run_time_computation():
    from torch_gvimp.robots import robots_dir
    from torch_gvimp.robots import self_pairs as sp
    wam = tg.robots.load("wam")
    shipped = sp.self_pairs(wam)
    assert shipped.source == str(robots_dir() / "wam" / "spheres.srdf")   # read, not sampled at run time
    computed = sp.compute_pairs(wam)
    assert computed.source.startswith("computed")
    assert torch.equal(shipped.pairs, computed.pairs)
    assert set(shipped.link_pairs) == set(computed.link_pairs)
    assert set(shipped.disabled) == set(computed.disabled)
    assert shipped.pairs.shape[0] == 47
