"""The independent mesh judge (torch_gvimp.judge) against hand-made cases and closed forms."""
import math

import numpy as np
import pytest

fcl = pytest.importorskip("fcl")

from torch_gvimp.judge import (MeshJudge, Obstacle, box, cylinder, gp_interpolate, gp_interpolation_matrices,  # noqa: E402
                               hermite_smoothness, linear_interpolate, path_length, quat_from_yaw,
                               spline_through_waypoints, srdf_disabled_pairs)

ERD = None


def _erd():
    import sysconfig
    from pathlib import Path
    root = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix/share/example-robot-data/robots"
    if not root.is_dir():
        pytest.skip("example-robot-data is not installed")
    return root


SLIDER = """<?xml version="1.0"?>
<robot name="slider">
  <link name="base"/>
  <link name="block">
    <collision><origin xyz="0 0 0"/><geometry><box size="0.2 0.2 0.2"/></geometry></collision>
  </link>
  <link name="tip">
    <collision><origin xyz="0 0 0.5"/><geometry><sphere radius="0.05"/></geometry></collision>
  </link>
  <joint name="slide" type="prismatic">
    <parent link="base"/><child link="block"/><axis xyz="1 0 0"/>
    <limit lower="-1.0" upper="0.6" effort="1" velocity="1"/>
  </joint>
  <joint name="fix" type="fixed"><parent link="block"/><child link="tip"/></joint>
</robot>
"""


@pytest.fixture()
def slider(tmp_path):
    path = tmp_path / "slider.urdf"
    path.write_text(SLIDER)
    return MeshJudge(path, skip_pairs=[("block", "tip")])


def test_box_to_box_distance_is_the_closed_form(slider):
    # the block's face is at x = q + 0.1, the obstacle's near face at 1 − 0.1: distance 0.8 − q
    slider.set_scene([box((0.2, 0.2, 0.2), (1.0, 0.0, 0.0))])
    for q in (-0.5, 0.0, 0.3, 0.55):
        v = slider.check(np.array([q]))
        assert v.env_clear and v.ok
        assert v.min_env_distance == pytest.approx(0.8 - q, abs=1e-6)
    # turned by 45° the obstacle's nearest point is its vertex at x = 1 − 0.1·√2
    slider.set_scene([box((0.2, 0.2, 0.2), (1.0, 0.0, 0.0), yaw=math.pi / 4)])
    v = slider.check(np.array([0.2]))
    assert v.min_env_distance == pytest.approx(1 - 0.1 * math.sqrt(2) - 0.3, abs=1e-6)
    # overlapping: flagged, distance <= 0
    slider.set_scene([box((0.2, 0.2, 0.2), (1.0, 0.0, 0.0))])
    v = slider.check(np.array([0.85]))
    assert not v.env_clear and not v.ok and v.min_env_distance <= 0


def test_cylinder_and_the_fixed_child_link(slider):
    # a vertical cylinder of radius 0.05 at x = 0.7: face at q + 0.1 → distance 0.55 − q
    slider.set_scene([cylinder(0.05, 0.3, (0.7, 0.0, 0.0))])
    assert slider.check(np.array([0.1])).min_env_distance == pytest.approx(0.45, abs=1e-6)
    # the sphere on the fixed child link 0.5 above the block: a box above it is seen through it
    slider.set_scene([box((0.2, 0.2, 0.1), (0.0, 0.0, 0.7))])
    assert slider.check(np.array([0.0])).min_env_distance == pytest.approx(0.7 - 0.05 - 0.5 - 0.05, abs=1e-6)
    slider.set_scene([box((0.2, 0.2, 0.1), (0.0, 0.0, 0.58))])
    assert not slider.check(np.array([0.0])).env_clear


def test_limits_are_checked(slider):
    v = slider.check(np.array([0.7]))
    assert v.limit_violation == pytest.approx(0.1) and not v.ok and v.env_clear
    assert slider.check(np.array([-1.0])).ok
    pv = slider.check_path(np.array([[0.0], [0.5], [0.65], [0.2]]))
    assert not pv.ok and not pv.limits_ok and pv.first_failure == 2 and pv.env_clear


def test_locked_and_unknown_joints_are_errors(slider, tmp_path):
    with pytest.raises(ValueError, match="not actuated"):
        MeshJudge(tmp_path / "slider.urdf", locked={"nope": 0.0}, skip_pairs=[])
    with pytest.raises(ValueError, match="outside its limits"):
        MeshJudge(tmp_path / "slider.urdf", joint_names=[], locked={"slide": 2.0}, skip_pairs=[])


def test_ur5_folded_into_itself_is_flagged():
    root = _erd()
    judge = MeshJudge(root / "ur_description/urdf/ur5_gripper.urdf", srdf=root / "ur_description/srdf/ur5_gripper.srdf")
    # elbow at 3.0 rad folds the forearm back onto the upper arm: the wrist sits inside the upper arm
    folded = judge.check(np.array([0.0, -1.57, 3.0, 0.0, 0.0, 0.0]))
    assert folded.env_clear and not folded.self_clear and not folded.ok and folded.min_self_distance < 0
    open_ = judge.check(np.array([0.0, -1.9, 1.9, -1.571, -1.571, 0.0]))
    assert open_.self_clear and open_.min_self_distance > 0.05
    # the SRDF's pairs are what is skipped (the elbow's two links always touch on the meshes)
    assert frozenset(("upper_arm_link", "forearm_link")) in srdf_disabled_pairs(
        root / "ur_description/srdf/ur5_gripper.srdf")
    assert ("upper_arm_link", "forearm_link") not in judge.pairs


def test_computed_pairs_skip_adjacent_and_always_touching_links():
    root = _erd()
    judge = MeshJudge(root / "ur_description/urdf/ur5_gripper.urdf", skip_samples=150, seed=1)
    assert frozenset(("upper_arm_link", "forearm_link")) in judge.always_colliding
    assert frozenset(("shoulder_link", "upper_arm_link")) in judge.skipped           # adjacent
    assert not judge.check(np.array([0.0, -1.57, 3.0, 0.0, 0.0, 0.0])).self_clear


def test_panda_mimic_finger_follows_its_master():
    root = _erd()
    judge = MeshJudge(root / "panda_description/urdf/panda.urdf", locked={"panda_finger_joint1": 0.03},
                      srdf=root / "panda_description/srdf/panda.srdf")
    assert judge.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
    hand = judge.link_pose(q, "panda_hand")
    left, right = judge.link_pose(q, "panda_leftfinger"), judge.link_pose(q, "panda_rightfinger")
    # both fingers 0.03 from the hand's centre plane, on opposite sides, along the hand's y axis
    y = hand[:3, 1]
    assert (left[:3, 3] - hand[:3, 3]) @ y == pytest.approx(0.03, abs=1e-9)
    assert (right[:3, 3] - hand[:3, 3]) @ y == pytest.approx(-0.03, abs=1e-9)
    assert judge.check(q).ok


def test_gp_interpolation_hits_support_states_and_a_hand_case():
    rng = np.random.default_rng(0)
    states = rng.normal(size=(5, 6))
    dense = gp_interpolate(states, 0.4, points=10)
    assert dense.shape == (4 * 11 + 1, 6)
    np.testing.assert_allclose(dense[::11], states, atol=1e-12)
    # one joint from rest at 0 to rest at 1 in Δt = 1: the cubic 3s² − 2s³
    hand = gp_interpolate(np.array([[0.0, 0.0], [1.0, 0.0]]), 1.0, points=3)
    s = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(hand[:, 0], 3 * s ** 2 - 2 * s ** 3, atol=1e-12)
    np.testing.assert_allclose(hand[:, 1], 6 * s - 6 * s ** 2, atol=1e-12)
    # Γ, Ψ from SPEC's formula with Qc = qc·I (qc cancels) against an explicit Qc
    dt, tau, qc = 0.7, 0.2, 3.0
    Q = lambda t: qc * np.array([[t ** 3 / 3, t ** 2 / 2], [t ** 2 / 2, t]])  # noqa: E731
    Phi = lambda t: np.array([[1, t], [0, 1]])  # noqa: E731
    psi = Q(tau) @ Phi(dt - tau).T @ np.linalg.inv(Q(dt))
    gamma, psi_ = gp_interpolation_matrices(dt, tau)
    np.testing.assert_allclose(psi_, psi, atol=1e-12)
    np.testing.assert_allclose(gamma, Phi(tau) - psi @ Phi(dt), atol=1e-12)


def test_smoothness_and_length_closed_forms():
    # q(t) = L (3s² − 2s³), s = t/T: q̈ = L (6 − 12 s)/T², ∫ q̈² dt = 12 L² / T³
    L, T = 0.8, 2.0
    assert hermite_smoothness([[0.0], [L]], [[0.0], [0.0]], [0.0, T]) == pytest.approx(12 * L ** 2 / T ** 3)
    t, q, v = spline_through_waypoints(np.array([[0.0, 0.0], [0.6, 0.8]]), T)      # a straight path of length 1
    assert hermite_smoothness(q, v, t) == pytest.approx(12 / T ** 3)
    # the clamped spline through collinear, evenly spaced waypoints is the same curve
    t, q, v = spline_through_waypoints(np.array([[0.0], [0.25], [0.5], [0.75], [1.0]]), T)
    dense_t = np.linspace(0, T, 4001)
    from scipy.interpolate import CubicSpline
    acc = CubicSpline(t, q, bc_type="clamped")(dense_t, 2)[:, 0]
    assert hermite_smoothness(q, v, t) == pytest.approx(np.trapezoid(acc ** 2, dense_t), rel=1e-4)
    w = np.array([[0.0, 0.0], [0.3, 0.4], [0.3, 1.4]])
    assert path_length(w) == pytest.approx(1.5)
    dense = linear_interpolate(w, 0.1)
    assert path_length(dense) == pytest.approx(1.5) and np.abs(np.diff(dense, axis=0)).max() <= 0.1 + 1e-12


def test_obstacle_dicts_round_trip_and_validate():
    o = Obstacle("cylinder", (0.03, 0.12), (0.5, 0.1, 0.2), quat_from_yaw(0.3), "can")
    assert Obstacle.from_dict(o.to_dict()) == o
    with pytest.raises(ValueError, match="positive"):
        Obstacle("box", (0.1, -0.2, 0.3))
    with pytest.raises(ValueError, match="kind"):
        Obstacle("cone", (0.1, 0.2))


def test_turned_box_against_turned_box(tmp_path):
    # both boxes turned: the robot's box (URDF <box>) and the scene's; vertex-to-face closed form
    path = tmp_path / "turned.urdf"
    path.write_text(SLIDER.replace('<origin xyz="0 0 0"/><geometry><box', '<origin xyz="0 0 0" rpy="0 0 0.7853981633974483"/><geometry><box'))
    judge = MeshJudge(path, skip_pairs=[("block", "tip")], obstacles=[box((0.2, 0.2, 0.2), (1.0, 0.0, 0.0))])
    # the turned block's vertex at x = q + 0.1·√2 faces the scene box's face at x = 0.9
    assert judge.check(np.array([0.3])).min_env_distance == pytest.approx(0.9 - 0.3 - 0.1 * math.sqrt(2), abs=1e-6)
