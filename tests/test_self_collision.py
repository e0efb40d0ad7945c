"""Self-collision (issue 13.3): the sphere-pair hinge factor, the pairs it checks, and its wiring."""
from __future__ import annotations

import math
import warnings

import pytest
import torch

import torch_gvimp as tg
from torch_gvimp.factors import SelfCollisionFactor
from torch_gvimp.robots import Robot
from torch_gvimp.robots import self_pairs as sp

F64 = torch.float64


class TwoSpheres(Robot):
    """Two spheres on the x axis: c_0 = 0, c_1 = (a + q, 0, 0); ‖c_1 − c_0‖ = a + q for q > −a."""

    def __init__(self, a=1.0, radii=(0.2, 0.3)):
        super().__init__(radii=radii, joint_names=["q"], workspace_dim=3)
        self.a = a

    def sphere_centers(self, q):
        q = self._check_q(q)
        zero = torch.zeros_like(q[..., 0])
        c0 = torch.stack([zero, zero, zero], -1)
        c1 = torch.stack([self.a + q[..., 0], zero, zero], -1)
        return torch.stack([c0, c1], -2)


def _free_sdf(dim=3):
    return tg.SDFGrid(torch.full((4,) * dim, 100.0, dtype=F64), origin=(-10.0,) * dim, cell_size=10.0)


@pytest.fixture(scope="module")
def wam():
    return tg.robots.load("wam")


# ------------------------------------------------------------------------------- the factor
def test_hinge_values_by_hand():
    robot = TwoSpheres(a=1.0, radii=(0.2, 0.3))
    f = SelfCollisionFactor(robot, [[0, 1]], epsilon=0.1, sigma_self=0.5)
    q = torch.tensor([[-0.7], [-0.5], [0.0]], dtype=F64)             # distances 0.3, 0.5, 1.0
    h = f.hinge(q)[:, 0]
    torch.testing.assert_close(h, torch.tensor([0.3, 0.1, 0.0], dtype=F64))
    torch.testing.assert_close(f.psi(q), 0.5 * h.square() / 0.5)
    torch.testing.assert_close(f.clearance(q), torch.tensor([-0.2, 0.0, 0.5], dtype=F64))
    torch.testing.assert_close(f.error(q)[:, 0], h)                   # the weight stays apart
    assert f.weight == 1 / 0.5
    torch.testing.assert_close(f.psi(q), 0.5 * f.weight * f.error(q).square().sum(-1))


def test_gradcheck_wam_float64(wam):
    # q = 3.0 at the elbow folds the hand onto the shoulder: many pair hinges are active
    pairs = sp.pairs_for(wam)
    f = SelfCollisionFactor(wam, pairs, epsilon=0.03, sigma_self=2e-4)
    q = torch.tensor([[0.1, 0.2, -0.1, 3.0, 0.05, 0.3, 0.2], [0.0, 1.0, 0.0, 2.9, 0.0, 1.5, 0.0]], dtype=F64)
    assert (f.hinge(q) > 0).sum() > 3
    q.requires_grad_(True)
    assert torch.autograd.gradcheck(f.psi, (q,), eps=1e-6, atol=1e-5)
    assert torch.autograd.gradcheck(f.error, (q,), eps=1e-6, atol=1e-5)


def test_coincident_centres_have_a_finite_gradient():
    robot = TwoSpheres(a=1.0)
    f = SelfCollisionFactor(robot, [[0, 1]], epsilon=0.0, sigma_self=1.0)
    q = torch.tensor([[-1.0]], dtype=F64, requires_grad=True)          # c_1 = c_0
    f.psi(q).sum().backward()
    assert torch.isfinite(q.grad).all()
    torch.testing.assert_close(f.clearance(q.detach()), torch.tensor([-0.5], dtype=F64))


def test_float32_follows_the_input(wam):
    f = SelfCollisionFactor(wam, sp.pairs_for(wam), epsilon=0.03, sigma_self=2e-4)
    q = torch.tensor([[0.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0]])
    out32, out64 = f.psi(q), f.psi(q.double())
    assert out32.dtype == torch.float32
    torch.testing.assert_close(out32.double(), out64, rtol=1e-4, atol=1e-3)


def test_batched_equals_looped(wam):
    f = SelfCollisionFactor(wam, sp.pairs_for(wam), epsilon=0.03, sigma_self=2e-4)
    g = torch.Generator().manual_seed(3)
    lo, hi = wam.joint_limits
    q = lo + torch.rand(3, 5, 7, generator=g, dtype=F64) * (hi - lo)
    batched = f.psi(q)
    looped = torch.stack([torch.stack([f.psi(q[i, j]) for j in range(5)]) for i in range(3)])
    torch.testing.assert_close(batched, looped, rtol=1e-12, atol=1e-12)
    torch.testing.assert_close(f.clearance(q), torch.stack([f.clearance(q[i]) for i in range(3)]))


@pytest.mark.parametrize("dtype", [torch.float32, F64])
def test_compiled_pair_kernels_equal_the_torch_path(wam, dtype, monkeypatch):
    """The numba loops over pairs give the torch GEMM path's distances and Jacobians (the UR5's
    plate rows included), with u = 0 where two centres coincide, in float32 and float64."""
    from torch_gvimp.factors import self_collision as scm
    if not scm._kernel_usable(torch.zeros(1, 2, 3, dtype=dtype)):
        pytest.skip("numba self-collision kernels not available")
    ur5 = tg.robots.load("ur5")
    for robot in (wam, ur5):
        f = SelfCollisionFactor(robot, sp.pairs_for(robot), epsilon=0.03, sigma_self=2e-4)
        lo, hi = (t.to(dtype) for t in robot.joint_limits)
        q = lo + torch.rand(40, robot.dof, generator=torch.Generator().manual_seed(2), dtype=dtype) * (hi - lo)
        c = robot.sphere_centers(q)
        i, j = (int(v) for v in f.pairs[0])
        c[0, j] = c[0, i]                                             # one pair's centres coincide
        jac = torch.randn(*c.shape, robot.dof, generator=torch.Generator().manual_seed(3), dtype=dtype)
        fast = f.signed_distance_from_centers(c), *f._distance_jacobian(c, jac)
        monkeypatch.setattr(scm, "_kernel_usable", lambda *t: False)
        slow = f.signed_distance_from_centers(c), *f._distance_jacobian(c, jac)
        monkeypatch.undo()
        tol = dict(rtol=0, atol=1e-12) if dtype == F64 else dict(rtol=0, atol=2e-5)
        for a, b in zip(fast, slow):
            assert a.dtype == dtype and a.shape == b.shape
            torch.testing.assert_close(a, b, **tol)
        assert float(fast[2][0, 0].abs().max()) == 0.0                # u = 0 at the coincident pair
        assert float(fast[2].abs().max()) > 0.1


def test_bad_arguments_are_named():
    robot = TwoSpheres()
    with pytest.raises(ValueError, match=r"\(P, 2\)"):
        SelfCollisionFactor(robot, [0, 1], 0.1, 1.0)
    with pytest.raises(ValueError, match="index spheres 0..1"):
        SelfCollisionFactor(robot, [[0, 2]], 0.1, 1.0)
    with pytest.raises(ValueError, match="i != j"):
        SelfCollisionFactor(robot, [[1, 1]], 0.1, 1.0)
    with pytest.raises(ValueError, match="sigma_self"):
        SelfCollisionFactor(robot, [[0, 1]], 0.1, 0.0)
    with pytest.raises(ValueError, match="epsilon_self"):
        SelfCollisionFactor(robot, [[0, 1]], -0.1, 1.0)


# ---------------------------------------------------------------- quadrature vs closed form
def _closed_form_expected_psi(m, s, k, sigma):
    """E[½ max(0, k − q)² / σ] for q ~ N(m, s²): with d = k − m, α = d / s,
    E[max(0, u)²] = (d² + s²) Φ(α) + d s φ(α)."""
    d = k - m
    a = d / s
    Phi = 0.5 * (1 + math.erf(a / math.sqrt(2)))
    phi = math.exp(-0.5 * a * a) / math.sqrt(2 * math.pi)
    return 0.5 * ((d * d + s * s) * Phi + d * s * phi) / sigma


def test_quadrature_over_the_marginals_matches_the_closed_form():
    """The planner's objective for a two-sphere robot whose pair distance a + q is linear in q
    (where the marginals put their mass):
    at every interior support state E[ψ] has the closed form above (k = ε + r_0 + r_1 − a)."""
    a, eps, sigma = 1.0, 0.1, 0.005
    robot = TwoSpheres(a=a, radii=(0.2, 0.3))
    k = eps + 0.5 - a
    N = 5
    start, goal = torch.tensor([-0.9], dtype=F64), torch.tensor([-0.1], dtype=F64)
    p = tg.Problem(robot, _free_sdf(), start, goal, n_states=N, total_time=1.0, epsilon=0.01, sigma_obs=1.0,
                   self_collision=True, self_pairs=[[0, 1]], epsilon_self=eps, sigma_self=sigma,
                   warn_collisions=False)
    mean = p.straight_line()
    # block-diagonal precision: the marginal of q_i is N(mean_i, 1/λ_i); the distances a + μ_i
    # (0.3, 0.5, 0.7) stay > 5 σ_i from 0, where ‖c_1 − c_0‖ = |a + q| would leave the linear model
    lam = torch.tensor([400.0, 300.0, 600.0, 900.0, 400.0], dtype=F64)
    diag = torch.diag_embed(torch.stack([lam, torch.full_like(lam, 5.0)], -1)).unsqueeze(0)
    prec = tg.BlockTridiag(diag, torch.zeros(1, N - 1, 2, 2, dtype=F64))
    parts = tg.objective(p, mean, prec, temperature=1.0, quadrature=tg.GaussHermite(degree=60))
    ref = sum(_closed_form_expected_psi(float(mean[0, i, 0]), float(lam[i]) ** -0.5, k, sigma) for i in range(1, N - 1))
    assert ref > 1.0                                       # the hinge is active in expectation
    assert abs(float(parts["self_collision"][0]) - ref) < 1e-4 * ref


# ------------------------------------------------------------------------------- the pairs
def test_wam_adjacent_pairs_through_fixed_joints_and_sphereless_links(wam):
    adj = {tuple(sorted(p)) for p in sp.adjacent_link_pairs(wam)}
    # wam_dh_i hangs off wam_link_i by a fixed joint; wam_dh_5 has no spheres, so dh_4 and dh_6 touch
    assert adj == {("wam_dh_1", "wam_dh_2"), ("wam_dh_2", "wam_dh_3"), ("wam_dh_3", "wam_dh_4"),
                   ("wam_dh_4", "wam_dh_6"), ("wam_dh_6", "wam_dh_7")}


def _tree_urdf(tmp_path):
    """base -rev- a -fixed- a_tip -rev- b -rev- c -rev- d; spheres on base, a_tip, c, d (not a, b)."""
    def link(name):
        return f'<link name="{name}"/>'

    def joint(name, kind, parent, child, xyz="0 0 0.5"):
        lim = '<limit lower="-3.0" upper="3.0" effort="1" velocity="1"/><axis xyz="0 1 0"/>' if kind != "fixed" else ""
        return (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
                f'<origin xyz="{xyz}" rpy="0 0 0"/>{lim}</joint>')
    body = "".join(link(n) for n in ("base", "a", "a_tip", "b", "c", "d"))
    body += joint("j1", "revolute", "base", "a") + joint("fa", "fixed", "a", "a_tip", "0 0 0.1")
    body += joint("j2", "revolute", "a_tip", "b") + joint("j3", "revolute", "b", "c") + joint("j4", "revolute", "c", "d")
    path = tmp_path / "tree.urdf"
    path.write_text(f'<?xml version="1.0"?><robot name="tree">{body}</robot>')
    spheres = {"base": [[0, 0, 0, 0.05]], "a_tip": [[0, 0, 0, 0.05]], "c": [[0, 0, 0.25, 0.05]],
               "d": [[0, 0, 0.2, 0.05], [0, 0, 0.4, 0.05]]}
    return tg.URDFRobot(path, spheres=spheres)


def test_adjacency_collapses_fixed_joints_and_links_without_spheres(tmp_path):
    robot = _tree_urdf(tmp_path)
    adj = {tuple(sorted(p)) for p in sp.adjacent_link_pairs(robot)}
    # base—{a, a_tip} by j1; {a, a_tip}—c through the sphereless b; c—d by j4
    assert adj == {("a_tip", "base"), ("a_tip", "c"), ("c", "d")}


def test_computed_pairs_skip_adjacent_never_and_report_always(wam):
    res = sp.compute_pairs(wam)
    reasons = {frozenset((a, b)): r for a, b, r in res.disabled}
    assert reasons[frozenset(("wam_dh_4", "wam_dh_6"))] == "Adjacent"
    # the elbow sphere is rigidly 0.55 m from the shoulder sphere: they can never touch
    q = sp._sample_configurations(wam, 50, 1)
    c = wam.sphere_centers(q)
    d = (c[:, 0] - c[:, 5]).norm(dim=-1)
    assert float(d.max() - d.min()) < 1e-9 and float(d.min()) > 0.15 + 0.06 + sp.DEFAULT_MARGIN
    assert reasons[frozenset(("wam_dh_1", "wam_dh_3"))] == "Never"
    assert res.always == ()
    assert ("wam_dh_1", "wam_dh_7") in res.link_pairs
    # the sphere pairs are exactly those of the checked link pairs, i < j, deterministic
    names = wam.sphere_link_names
    got = {(names[i], names[j]) for i, j in res.pairs.tolist()}
    assert got == set(res.link_pairs)
    assert bool((res.pairs[:, 0] < res.pairs[:, 1]).all())
    assert torch.equal(sp.compute_pairs(wam).pairs, res.pairs)


def test_always_touching_pair_is_skipped_and_warned():
    spheres = tg.robots.load_spheres(tg.robots.robots_dir() / "wam" / "spheres.yaml")
    spheres["wam_dh_1"] = [[0.0, 0.0, 0.0, 0.6]]          # swallows the elbow sphere in every configuration
    robot = tg.URDFRobot(tg.robots.robots_dir() / "wam" / "wam.urdf", spheres=spheres)
    with pytest.warns(UserWarning, match="overlap"):
        res = sp.compute_pairs(robot, samples=500)
    assert ("wam_dh_1", "wam_dh_3") in res.always
    assert ("wam_dh_1", "wam_dh_3", "Always") in res.disabled
    assert ("wam_dh_1", "wam_dh_3") not in res.link_pairs


def test_srdf_round_trip_and_moveit_input(wam, tmp_path):
    res = sp.compute_pairs(wam)
    path = sp.save_srdf(tmp_path / "spheres.srdf", res, "barrett_wam")
    assert sp.parse_srdf(path, wam) == list(res.disabled)
    assert torch.equal(sp.pairs_for(wam, srdf=path), res.pairs)
    # a MoveIt SRDF: other tags are ignored; a pair it disables is not checked
    moveit = tmp_path / "moveit.srdf"
    moveit.write_text("""<?xml version="1.0"?>
<robot name="barrett_wam">
  <group name="arm"><chain base_link="wam_base" tip_link="wam_dh_7"/></group>
  <virtual_joint name="fixed_base" type="fixed" parent_frame="world" child_link="wam_base"/>
  <disable_collisions link1="wam_dh_7" link2="wam_dh_1" reason="User"/>
</robot>""")
    got = sp.self_pairs(wam, srdf=moveit)
    assert ("wam_dh_1", "wam_dh_7") not in got.link_pairs
    assert ("wam_dh_2", "wam_dh_7") in got.link_pairs
    assert ("wam_dh_3", "wam_dh_1") in got.link_pairs or ("wam_dh_1", "wam_dh_3") in got.link_pairs
    assert ("wam_dh_1", "wam_dh_2", "Adjacent") in got.disabled            # adjacent pairs always skipped
    bad = tmp_path / "bad.srdf"
    bad.write_text('<robot name="x"><disable_collisions link1="wam_dh_1" link2="hand_of_someone_else"/></robot>')
    with pytest.raises(ValueError, match="hand_of_someone_else"):
        sp.pairs_for(wam, srdf=bad)


def test_sidecar_srdf_beside_the_sphere_file_is_read(wam, tmp_path):
    spheres = tmp_path / "spheres.yaml"
    wam.save_spheres(spheres)
    (tmp_path / "spheres.srdf").write_text(
        '<robot name="w"><disable_collisions link1="wam_dh_2" link2="wam_dh_4" reason="User"/></robot>')
    robot = tg.URDFRobot(tg.robots.robots_dir() / "wam" / "wam.urdf", spheres=spheres)
    got = sp.self_pairs(robot)
    assert got.source.endswith("spheres.srdf")
    assert ("wam_dh_2", "wam_dh_4") not in got.link_pairs
    assert ("wam_dh_1", "wam_dh_3") in got.link_pairs                      # no sampling: not skipped as Never


# ------------------------------------------------------------------------------- wiring
def test_problem_switches_it_on_for_3d_arms_only(wam):
    sdf3 = _free_sdf()
    q0 = torch.zeros(7, dtype=F64)
    p = tg.Problem(wam, sdf3, q0, q0 + 0.1)
    assert p.self_collision_factor is not None and p.self_collision_factor.num_pairs == sp.pairs_for(wam).shape[0]
    assert p.self_collision_factor.sigma_self == p.sigma_obs
    assert "self_collision" in [f.name for f in p.state_factors]
    assert tg.Problem(wam, sdf3, q0, q0 + 0.1, self_collision=False).self_collision_factor is None
    planar = tg.robots.load("planar_2link")
    assert tg.Problem(planar, _free_sdf(2), [0.0, 0.0], [0.5, 0.5]).self_collision_factor is None
    point = tg.PointRobot(dim=2, radius=0.5)
    assert tg.Problem(point, _free_sdf(2), [0.0, 0.0], [1.0, 1.0]).self_collision_factor is None
    with pytest.raises(ValueError, match="self_collision=False"):
        tg.Problem(point, _free_sdf(2), [0.0, 0.0], [1.0, 1.0], self_collision=True)
    with pytest.raises(ValueError, match="sigma_self"):
        tg.Problem(wam, sdf3, q0, q0 + 0.1, sigma_self=-1.0)


FOLDED = [0.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0]      # elbow folded: the hand sits in the shoulder sphere


def test_a_folded_arm_is_flagged(wam):
    sdf = _free_sdf()
    folded = torch.tensor(FOLDED, dtype=F64)
    p = tg.Problem(wam, sdf, torch.zeros(7, dtype=F64), torch.zeros(7, dtype=F64) + 0.2)
    assert float(p.self_collision_factor.clearance(folded)) < -0.1
    x = p.straight_line()
    x[:, 5, :7] = folded                                  # one interior support state folded
    assert float(p.self_clearance(x)) < -0.1
    assert float(p.clearance(x)) > 0                     # nothing else around
    assert not bool(p.collision_free(x)[0])
    assert bool(p.collision_free(p.straight_line())[0])
    with pytest.warns(UserWarning, match="collides with itself"):
        tg.Problem(wam, sdf, folded, torch.zeros(7, dtype=F64))


def test_plan_from_folded_start_ends_clear_of_itself(wam):
    """Start folded (elbow at 2.69 rad, the hand 1 cm clear of the arm), goal unfolded: the
    straight line in joint space sweeps the hand through the arm (6 cm deep); the GVI plan with
    the factor goes around, the same plan without it does not (so the test can fail)."""
    start = torch.tensor([0.0, 0.0, 0.0, 2.69, 1.17, 1.56, -1.9], dtype=F64)
    goal = torch.tensor([0.0, 0.0, 0.0, 1.29, -3.92, 1.54, 1.41], dtype=F64)
    kw = dict(n_states=12, total_time=3.0, sigma_obs=2e-4, epsilon=0.05, warn_collisions=False)
    on = tg.Problem(wam, _free_sdf(), start, goal, **kw)
    off = tg.Problem(wam, _free_sdf(), start, goal, self_collision=False, **kw)
    assert float(on.self_collision_factor.clearance(start)) > 0.01 and float(on.self_collision_factor.clearance(goal)) > 0.05
    assert float(on.self_clearance(on.straight_line())) < -0.05
    planner = tg.GVIPlanner(temperature=1.0, high_temperature=10.0, low_temp_iterations=10, iterations=20,
                            step_size=0.5, init_precision=20.0)
    r_on = planner.solve(on)
    r_off = planner.solve(off)
    assert float(on.self_clearance(r_off.mean)) < 0
    assert float(r_on.self_clearance[0]) >= 0
    assert bool(r_on.collision_free[0])
    # GPMP2 sees the factor through the problem's state factors
    m = tg.GPMP2(iterations=30).solve(on)
    assert "self_collision" in m.costs
    assert float(on.self_clearance(m.mean)) >= 0


# ------------------------------------------------------------------------------ exact links
class BallOverPlate(TwoSpheres):
    """TwoSpheres whose sphere 0 lies on a link "plate" that is also an exact box (1 × 1 × 0.02 m
    about the origin): the factor measures sphere 1 against the box, not against sphere 0."""

    sphere_link_names = ["plate", "ball"]

    def __init__(self):
        super().__init__(a=0.0, radii=(0.2, 0.05))
        from torch_gvimp.sdf.primitives import Box, PrimitiveSDF
        self.exact_links = {"plate": PrimitiveSDF([Box(size=(1.0, 1.0, 0.02))])}

    def sphere_centers(self, q):
        q = self._check_q(q)
        zero = torch.zeros_like(q[..., 0])
        c0 = torch.stack([zero, zero, zero], -1)
        c1 = torch.stack([0.3 + zero, zero, q[..., 0]], -1)        # above the plate at height q
        return torch.stack([c0, c1], -2)


def test_exact_link_rows_in_closed_form():
    f = SelfCollisionFactor(BallOverPlate(), [[0, 1]], epsilon=0.05, sigma_self=1e-3)
    assert f.pairs.shape == (0, 2) and f.num_pairs == 1
    assert [(link, idx.tolist()) for link, _, idx in f.exact_rows] == [("plate", [1])]
    q = torch.tensor([[0.11], [0.04], [0.0]], dtype=F64)
    # ball 0.3 m from the plate's centre, inside its 0.5 m half width: distance to the plate = z − 0.01
    want = torch.tensor([0.11 - 0.01 - 0.05, 0.04 - 0.01 - 0.05, -0.01 - 0.05], dtype=F64)
    assert torch.allclose(f.signed_distance(q)[:, 0], want, atol=1e-12)
    # sphere 0 (r 0.2 about the origin) would have said: ‖(0.3, 0, 0.11)‖ − 0.25 = 0.0695
    assert float(f.signed_distance(q[:1])[0, 0]) == pytest.approx(0.05, abs=1e-12)
    assert torch.allclose(f.hinge(q)[:, 0], torch.relu(0.05 - want))


def test_exact_link_jacobian_matches_autograd():
    robot = tg.robots.load("ur5")
    f = SelfCollisionFactor(robot, sp.pairs_for(robot, robot.srdf_file), epsilon=0.03, sigma_self=2e-4)
    rows = sum(len(idx) for _, _, idx in f.exact_rows)
    assert rows > 0 and f.num_pairs == f.pairs.shape[0] + rows
    names = set(robot.sphere_link_names[i] for i in f.pairs.flatten().tolist())
    assert "base_link" not in names                      # every base pair became an exact row
    from torch_gvimp.factors import sphere_centers_jacobian
    q = torch.tensor([[0.3, -0.4, 1.2, -1.0, 0.7, 0.2], [2.0, -2.9, 2.6, 0.4, -1.3, 1.0]], dtype=F64)
    c, jc = sphere_centers_jacobian(robot, q)
    d, dd = f._distance_jacobian(c, jc)
    qq = q.clone().requires_grad_(True)
    dist = f.signed_distance(qq)
    assert torch.allclose(d, dist.detach(), atol=1e-12)
    auto = torch.stack([torch.autograd.grad(dist[:, k].sum(), qq, retain_graph=True)[0]
                        for k in range(dist.shape[1])], 1)
    assert torch.allclose(dd, auto, atol=1e-10)


def test_exact_links_refuse_what_is_not_exact(tmp_path):
    ur5 = tg.robots.registry.robots_dir() / "ur5"
    with pytest.raises(ValueError, match="'forearm_link' moves with the planning joints"):
        tg.URDFRobot(ur5 / "ur5.urdf", spheres=ur5 / "spheres.yaml", exact_links=["forearm_link"])
    with pytest.raises(ValueError, match="unknown link"):
        tg.URDFRobot(ur5 / "ur5.urdf", spheres=ur5 / "spheres.yaml", exact_links=["plate"])
    urdf = tmp_path / "m.urdf"
    urdf.write_text("""<robot name="m">
  <link name="base"><collision><geometry><mesh filename="plate.stl"/></geometry></collision></link>
  <link name="arm"/>
  <joint name="j" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>""")
    with pytest.raises(ValueError, match="'base' has a mesh collision element"):
        tg.URDFRobot(urdf, spheres={"base": [[0, 0, 0, 0.1]], "arm": [[0.5, 0, 0, 0.1]]}, exact_links=["base"])


def test_ur5_plate_frees_the_tube_the_spheres_blocked():
    """A UR5 configuration with the upper-arm tube beside the base: the fitted base spheres overlap
    it on a checked pair, the exact plate (the URDF's cylinder) is clear of it, and so is the factor."""
    robot = tg.robots.load("ur5")
    q = torch.tensor([[0.0, 1.81, -2.11, -1.86, -1.44, -0.61]], dtype=F64)
    names = robot.sphere_link_names
    c, r = robot.sphere_centers(q)[0], robot.radii
    checked = [(i, j) for i, j in sp.pairs_for(robot, robot.srdf_file).tolist()
               if {names[i], names[j]} == {"base_link", "upper_arm_link"}]
    sphere_gap = min(float((c[i] - c[j]).norm() - r[i] - r[j]) for i, j in checked)
    tube = sorted({j if names[i] == "base_link" else i for i, j in checked})
    plate_gap = float((robot.exact_links["base_link"](c[tube]) - r[tube]).min())
    assert sphere_gap < -0.005 and plate_gap > 0.005, (sphere_gap, plate_gap)
    f = SelfCollisionFactor(robot, sp.pairs_for(robot, robot.srdf_file), epsilon=0.0, sigma_self=2e-4)
    assert float(f.clearance(q)[0]) > 0


def test_row_margins_add_the_exact_margin_to_the_exact_link_rows_only():
    robot = tg.robots.load("ur5")
    f = SelfCollisionFactor(robot, sp.pairs_for(robot, robot.srdf_file), epsilon=0.03, sigma_self=2e-4)
    P = f.pairs.shape[0]
    m = f.row_margins(0.001, 0.002, torch.zeros(1, dtype=F64))
    assert m.shape == (f.num_pairs,) and f.num_pairs > P > 0
    assert torch.all(m[:P] == 0.001) and torch.allclose(m[P:], torch.full_like(m[P:], 0.003))
    plate = SelfCollisionFactor(BallOverPlate(), [[0, 1]], epsilon=0.05, sigma_self=1e-3)
    assert plate.row_margins(0.0, 0.002, torch.zeros(1, dtype=F64)).tolist() == [0.002]
