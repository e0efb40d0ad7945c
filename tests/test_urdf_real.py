"""URDFs nobody here wrote (example-robot-data) and the cases they exercise: mimic joints, locked
joints and the planning group, the whole tree in the collision model, zero axes on fixed joints,
the limit tolerance, and reproducible sphere fitting.

The reference FK is yourdfpy's scene graph (trimesh transforms in float64) on a copy of the URDF
whose ``<mimic>`` tags are stripped, every mimic joint set by hand to ``multiplier * master +
offset``: an implementation independent of pytorch-kinematics and of the fused FK.
"""

from __future__ import annotations

import math
import subprocess
import sys
import sysconfig
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import torch
import yourdfpy

from torch_gvimp.robots import URDFRobot, load
from torch_gvimp.robots.base import LIMIT_TOLERANCE

F64 = torch.float64
ERD = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
pytestmark = pytest.mark.skipif(not ERD.is_dir(), reason="example-robot-data (test extra) is not installed")
REPO = Path(__file__).resolve().parents[1]

PANDA = ERD / "panda_description" / "urdf" / "panda.urdf"
PANDA_ARM = [f"panda_joint{i}" for i in range(1, 8)]


# --------------------------------------------------------------------------- the independent reference
class Reference:
    """yourdfpy FK of the full tree, mimic joints set by hand (their <mimic> tags removed)."""

    def __init__(self, urdf: Path, tmp: Path):
        tree = ET.parse(urdf)
        self.mimic = {}
        for joint in tree.getroot().iter("joint"):
            m = joint.find("mimic")
            if m is not None:
                if joint.get("type") != "fixed":
                    self.mimic[joint.get("name")] = (
                        m.get("joint"), float(m.get("multiplier", 1.0)), float(m.get("offset", 0.0)))
                joint.remove(m)
        path = tmp / f"nomimic_{urdf.name}"
        tree.write(path)
        self.model = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False,
                                        build_collision_scene_graph=False, load_collision_meshes=False)
        self.moving = [j.name for j in self.model.robot.joints if j.type != "fixed"]

    def transforms(self, values: dict[str, float], links, base: str) -> np.ndarray:
        """(L, 4, 4) link frames in ``base``; joints not in ``values`` at 0, mimics from their masters."""
        cfg = {n: float(values.get(n, 0.0)) for n in self.moving}
        for name, (master, mult, off) in self.mimic.items():
            cfg[name] = mult * cfg[master] + off
        self.model.update_cfg(cfg)
        return np.stack([self.model.get_transform(frame_to=l, frame_from=base) for l in links])


def _random_q(robot, n, seed):
    lo, hi = (t.numpy() for t in robot.joint_limits)
    lo, hi = np.where(np.isfinite(lo), lo, -math.pi), np.where(np.isfinite(hi), hi, math.pi)
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, robot.dof))


def _quiet(*args, **kw) -> URDFRobot:
    """URDFRobot with its locked-joint note silenced (the tests that check the note use pytest.warns)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return URDFRobot(*args, **kw)


def _one_sphere_per_link(urdf: Path, links=None) -> dict:
    model = yourdfpy.URDF.load(str(urdf), build_scene_graph=False, load_meshes=False,
                               build_collision_scene_graph=False, load_collision_meshes=False)
    names = [l.name for l in model.robot.links] if links is None else links
    return {name: [[0.01 * (i % 3), -0.02, 0.03, 0.04]] for i, name in enumerate(names)}


@pytest.fixture(scope="module")
def panda_ref(tmp_path_factory):
    return Reference(PANDA, tmp_path_factory.mktemp("ref"))


# --------------------------------------------------------------------------- mimic joints
def test_panda_mimic_fk_equals_yourdfpy(panda_ref):
    """Panda without end_link plans its 7 arm joints and finger 1; finger 2 follows (mimic)."""
    robot = URDFRobot(PANDA, spheres=_one_sphere_per_link(PANDA))
    assert robot.joint_names == PANDA_ARM + ["panda_finger_joint1"]
    assert robot.mimic_joints == {"panda_finger_joint2": ("panda_finger_joint1", 1.0, 0.0)}
    assert robot.locked_joints == {}
    q = _random_q(robot, 20, seed=0)
    T = robot.link_transforms(torch.tensor(q)).numpy()
    centres = robot.sphere_centers(torch.tensor(q)).numpy()
    offsets = np.concatenate([rows[:, :3] for rows in robot.spheres.values()])
    for b in range(len(q)):
        ref = panda_ref.transforms(dict(zip(robot.joint_names, q[b])), robot.link_names, "panda_link0")
        np.testing.assert_allclose(T[b], ref, rtol=0, atol=1e-10)
        ref_sph = ref[robot.sphere_link_index.numpy()]
        expected = np.einsum("sij,sj->si", ref_sph[:, :3, :3], offsets) + ref_sph[:, :3, 3]
        np.testing.assert_allclose(centres[b], expected, rtol=0, atol=1e-10)
    # pk's FK of the same chain, fed the mimic values by chain_q, agrees with the fused FK.
    frames = robot.chain.forward_kinematics(robot.chain_q(torch.tensor(q)))
    assert robot.chain.get_joint_parameter_names() == robot.joint_names + ["panda_finger_joint2"]
    for i, name in enumerate(robot.link_names):
        torch.testing.assert_close(torch.tensor(T[:, i]), frames[name].get_matrix(), rtol=0, atol=1e-10)


def _mimic_urdf(tmp: Path) -> Path:
    """A revolute master with a revolute follower (multiplier -0.5, offset 0.2), a follower of that
    follower (prismatic, multiplier 0.1, offset 0.01), a mimic tag on a fixed joint, and a fixed
    joint with a zero axis."""
    lim = 'effort="1" velocity="1"'
    text = f"""<?xml version="1.0"?>
<robot name="mimics">
  <link name="base"/><link name="a"/><link name="b"/><link name="c"/><link name="d"/><link name="cam"/>
  <joint name="master" type="revolute"><parent link="base"/><child link="a"/>
    <origin xyz="0 0 0.1" rpy="0.1 0 0"/><axis xyz="0 0 1"/><limit lower="-2" upper="2" {lim}/></joint>
  <joint name="follow" type="revolute"><parent link="a"/><child link="b"/>
    <origin xyz="0.3 0 0" rpy="0 0.3 0"/><axis xyz="0 1 0"/><limit lower="-0.4" upper="1.0" {lim}/>
    <mimic joint="master" multiplier="-0.5" offset="0.2"/></joint>
  <joint name="follow2" type="prismatic"><parent link="b"/><child link="c"/>
    <origin xyz="0.2 0 0" rpy="0 0 0.2"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" {lim}/>
    <mimic joint="follow" multiplier="0.1" offset="0.01"/></joint>
  <joint name="bracket" type="fixed"><parent link="c"/><child link="d"/>
    <origin xyz="0 0.1 0" rpy="0 0 0"/><axis xyz="0 0 0"/><mimic joint="master"/></joint>
  <joint name="wrist" type="revolute"><parent link="d"/><child link="cam"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" {lim}/></joint>
</robot>
"""
    path = tmp / "mimics.urdf"
    path.write_text(text)
    return path


def test_mimic_multiplier_offset_chains_and_limits(tmp_path):
    path = _mimic_urdf(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # neither a RuntimeWarning (zero axis) nor a note (nothing locked)
        with np.errstate(all="raise"):
            robot = URDFRobot(path, spheres={k: [[0.05, 0.0, 0.02, 0.03]] for k in ("a", "b", "c", "d", "cam")})
    assert robot.joint_names == ["master", "wrist"]
    assert robot.mimic_joints == {"follow": ("master", -0.5, 0.2), "follow2": ("follow", 0.1, 0.01)}
    # follow = -0.5 m + 0.2 in [-0.4, 1.0]  <=>  m in [-1.6, 1.2]; follow2 = 0.1 follow + 0.01 is
    # within [-1, 1] for every such m; the master's own limits are [-2, 2].
    lower, upper = robot.joint_limits
    torch.testing.assert_close(lower, torch.tensor([-1.6, -1.0], dtype=F64), rtol=0, atol=1e-15)
    torch.testing.assert_close(upper, torch.tensor([1.2, 1.0], dtype=F64), rtol=0, atol=1e-15)
    ref = Reference(path, tmp_path)
    q = _random_q(robot, 10, seed=1)
    T = robot.link_transforms(torch.tensor(q)).numpy()
    assert np.isfinite(T).all()
    for b in range(len(q)):
        expected = ref.transforms(dict(zip(robot.joint_names, q[b])), robot.link_names, "base")
        np.testing.assert_allclose(T[b], expected, rtol=0, atol=1e-10)


def test_mimic_gradients_flow_to_the_master(tmp_path):
    """d c / d q_master carries the followers' motion: autograd against central differences."""
    robot = URDFRobot(_mimic_urdf(tmp_path), spheres={"c": [[0.05, 0.0, 0.02, 0.03]], "cam": [[0.0, 0.1, 0.0, 0.02]]})
    q = torch.tensor([[0.3, -0.2], [-0.9, 0.6]], dtype=F64, requires_grad=True)
    assert torch.autograd.gradcheck(robot.sphere_centers, (q,), eps=1e-6, atol=1e-8)
    # Central differences by hand on the master, against the Jacobian column from autograd.
    J = torch.autograd.functional.jacobian(lambda x: robot.sphere_centers(x), q[0].detach())  # (S, 3, n)
    h = 1e-6
    e = torch.tensor([h, 0.0], dtype=F64)
    fd = (robot.sphere_centers(q[0].detach() + e) - robot.sphere_centers(q[0].detach() - e)) / (2 * h)
    torch.testing.assert_close(J[..., 0], fd, rtol=0, atol=1e-8)
    # The master's own frame is unchanged by the followers: the sphere on c moves because of them.
    assert float(J[0, :, 0].norm()) > 0.1


def test_panda_gradients_through_the_finger_mimic():
    robot = URDFRobot(PANDA, spheres={"panda_rightfinger": [[0.0, 0.0, 0.04, 0.01]],
                                      "panda_leftfinger": [[0.0, 0.0, 0.04, 0.01]]})
    q = torch.tensor(_random_q(robot, 2, seed=3), requires_grad=True)
    assert torch.autograd.gradcheck(robot.sphere_centers, (q,), eps=1e-6, atol=1e-8)
    # Opening finger 1 by dq moves the two fingers apart by 2 dq: the gap is 2 q (finger 2 follows).
    c = robot.sphere_centers(q.detach())
    dq = torch.zeros_like(q)
    dq[:, -1] = 1e-3
    c2 = robot.sphere_centers(q.detach() + dq)
    gap = lambda x: (x[:, 0] - x[:, 1]).norm(dim=-1)  # noqa: E731
    torch.testing.assert_close(gap(c), 2 * q.detach()[:, -1], rtol=0, atol=1e-12)
    torch.testing.assert_close(gap(c2) - gap(c), torch.full((2,), 2e-3, dtype=F64), rtol=0, atol=1e-12)


def test_baxter_gripper_mimic_with_negative_multiplier(tmp_path):
    urdf = ERD / "baxter_description" / "urdf" / "baxter.urdf"
    links = ["left_upper_shoulder", "left_lower_forearm", "l_gripper_l_finger", "l_gripper_r_finger", "head"]
    robot = _quiet(urdf, spheres=_one_sphere_per_link(urdf, links), base_link="torso", end_link="l_gripper_l_finger")
    assert robot.joint_names == ["left_s0", "left_s1", "left_e0", "left_e1", "left_w0", "left_w1", "left_w2",
                                 "l_gripper_l_finger_joint"]
    assert robot.mimic_joints["l_gripper_r_finger_joint"] == ("l_gripper_l_finger_joint", -1.0, 0.0)
    ref = Reference(urdf, tmp_path)
    q = _random_q(robot, 8, seed=2)
    T = robot.link_transforms(torch.tensor(q), links).numpy()
    for b in range(len(q)):
        values = {**robot.locked_joints, **dict(zip(robot.joint_names, q[b]))}
        np.testing.assert_allclose(T[b], ref.transforms(values, links, "torso"), rtol=0, atol=1e-10)


# --------------------------------------------------------------------------- locked joints
def test_locked_fingers_sphere_centres_equal_full_tree_fk(panda_ref):
    spheres = {"panda_link7": [[0.0, 0.0, 0.05, 0.06]], "panda_hand": [[0.0, 0.0, 0.04, 0.05]],
               "panda_leftfinger": [[0.0, 0.01, 0.02, 0.012]], "panda_rightfinger": [[0.0, -0.01, 0.02, 0.012]]}
    with pytest.warns(UserWarning, match=r"7 planning joints.*locked 1 joint\(s\).*panda_finger_joint1=0\.03"
                                         r".*panda_finger_joint2.*follow"):
        robot = URDFRobot(PANDA, spheres=spheres, end_link="panda_link8",
                          locked_joints={"panda_finger_joint1": 0.03})
    assert robot.joint_names == PANDA_ARM and robot.dof == 7
    assert robot.locked_joints == {"panda_finger_joint1": 0.03}
    assert set(robot.spheres) == set(spheres)  # the hand and fingers past end_link keep their spheres
    q = _random_q(robot, 10, seed=4)
    centres = robot.sphere_centers(torch.tensor(q)).numpy()
    offsets = np.concatenate([rows[:, :3] for rows in robot.spheres.values()])
    for b in range(len(q)):
        values = {**dict(zip(robot.joint_names, q[b])), "panda_finger_joint1": 0.03}
        ref = panda_ref.transforms(values, robot.sphere_link_names, "panda_link0")
        expected = np.einsum("sij,sj->si", ref[:, :3, :3], offsets) + ref[:, :3, 3]
        np.testing.assert_allclose(centres[b], expected, rtol=0, atol=1e-10)
    # Hand and fingers are rigid with link 7 now; the fingers are 2 * 0.03 apart (+ the offsets).
    assert len({robot.link_body[l] for l in ("panda_link7", "panda_hand", "panda_leftfinger")}) == 1
    T = robot.link_transforms(torch.tensor(q), ["panda_leftfinger", "panda_rightfinger"])
    torch.testing.assert_close((T[:, 0, :3, 3] - T[:, 1, :3, 3]).norm(dim=-1),
                               torch.full((10,), 0.06, dtype=F64), rtol=0, atol=1e-12)
    # The locked values round-trip, and the default lock is 0 clamped into the limits.
    again = _quiet(PANDA, spheres=spheres, end_link="panda_link8", locked_joints=robot.locked_joints)
    assert torch.equal(again.sphere_centers(torch.tensor(q)), robot.sphere_centers(torch.tensor(q)))
    assert _quiet(PANDA, spheres=spheres, end_link="panda_link8").locked_joints == {"panda_finger_joint1": 0.0}


def test_locked_default_is_zero_clamped_into_the_limits():
    urdf = ERD / "kinova_description" / "robots" / "kinova.urdf"  # joint 2 in [0.82, 5.46], joint 3 in [0.33, 5.95]
    robot = _quiet(urdf, spheres={"j2s6s200_link_1": [[0, 0, 0, 0.05]]}, end_link="j2s6s200_link_1")
    assert robot.joint_names == ["j2s6s200_joint_1"]
    assert robot.locked_joints["j2s6s200_joint_2"] == 0.820304748437
    assert robot.locked_joints["j2s6s200_joint_3"] == 0.331612557879
    assert robot.locked_joints["j2s6s200_joint_4"] == 0.0


def test_locked_joint_errors():
    spheres = {"panda_hand": [[0, 0, 0, 0.05]]}
    cases = [
        ({"panda_finger_joint3": 0.0}, r"'panda_finger_joint3' is not a joint of panda\.urdf.*can be locked are \['panda_finger_joint1'\]"),
        ({"panda_finger_joint1": 0.05}, r"'panda_finger_joint1' = 0\.05 is outside its limits \[0\.0, 0\.04\].*within"),
        ({"panda_joint3": 0.0}, r"'panda_joint3' .* is a planning joint .*end_link="),
        ({"panda_finger_joint2": 0.01}, r"'panda_finger_joint2' .* mimics 'panda_finger_joint1'; lock 'panda_finger_joint1'"),
        ({"panda_hand_joint": 0.0}, r"'panda_hand_joint' .* is fixed"),
        ({"panda_finger_joint1": "open"}, r"'panda_finger_joint1': value must be a number"),
    ]
    for locked, message in cases:
        with pytest.raises(ValueError, match=message):
            URDFRobot(PANDA, spheres=spheres, end_link="panda_link8", locked_joints=locked)
    with pytest.raises(ValueError, match=r"no moving joint on the chain panda_link7 -> panda_hand to plan"):
        URDFRobot(PANDA, spheres=spheres, base_link="panda_link7", end_link="panda_hand")
    with pytest.raises(ValueError, match=r"locked_joints must be a mapping"):
        URDFRobot(PANDA, spheres=spheres, locked_joints=[("panda_finger_joint1", 0.0)])


# --------------------------------------------------------------------------- loading real arms
LOADING = [
    ("panda", PANDA, dict(end_link="panda_hand"), PANDA_ARM),
    ("baxter_left", ERD / "baxter_description/urdf/baxter.urdf", dict(base_link="torso", end_link="left_wrist"),
     ["left_s0", "left_s1", "left_e0", "left_e1", "left_w0", "left_w1", "left_w2"]),
    ("pr2_right", ERD / "pr2_description/urdf/pr2.urdf", dict(base_link="torso_lift_link", end_link="r_wrist_roll_link"),
     ["r_shoulder_pan_joint", "r_shoulder_lift_joint", "r_upper_arm_roll_joint", "r_elbow_flex_joint",
      "r_forearm_roll_joint", "r_wrist_flex_joint", "r_wrist_roll_joint"]),
    ("xarm7", ERD / "xarm_description/urdf/xarm7.urdf", dict(), [f"joint{i}" for i in range(1, 8)]),
    ("kinova", ERD / "kinova_description/robots/kinova.urdf", dict(), [f"j2s6s200_joint_{i}" for i in range(1, 7)]),
    ("z1", ERD / "z1_description/urdf/z1.urdf", dict(end_link="link06"), [f"joint{i}" for i in range(1, 7)]),
    ("so101", ERD / "so_arm_description/urdf/so101.urdf", dict(end_link="gripper_link"),
     ["shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll"]),
    ("tiago_arm", ERD / "tiago_description/robots/tiago.urdf", dict(base_link="torso_lift_link", end_link="arm_7_link"),
     [f"arm_{i}_joint" for i in range(1, 8)]),
    ("tiago_arm_torso", ERD / "tiago_description/robots/tiago.urdf", dict(end_link="arm_7_link"),
     ["torso_lift_joint"] + [f"arm_{i}_joint" for i in range(1, 8)]),
]


@pytest.mark.parametrize("name,urdf,kw,joints", LOADING, ids=[c[0] for c in LOADING])
def test_real_arms_load_with_their_planning_group(name, urdf, kw, joints, tmp_path):
    robot = _quiet(urdf, spheres=_one_sphere_per_link(urdf), **kw)
    assert robot.joint_names == joints
    ref = Reference(urdf, tmp_path)
    assert robot.num_spheres == len(ref.model.robot.links)  # every link of the tree collides
    assert set(robot.link_parent) == {l.name for l in ref.model.robot.links}
    assert all(robot.link_parent[j.child] == j.parent for j in ref.model.robot.joints)
    q = _random_q(robot, 3, seed=5)
    centres = robot.sphere_centers(torch.tensor(q)).numpy()
    assert np.isfinite(centres).all()
    base = kw.get("base_link") or robot.link_names[0]
    offsets = np.concatenate([rows[:, :3] for rows in robot.spheres.values()])
    for b in range(len(q)):
        values = {**robot.locked_joints, **dict(zip(robot.joint_names, q[b]))}
        T = ref.transforms(values, robot.sphere_link_names, base)
        np.testing.assert_allclose(centres[b], np.einsum("sij,sj->si", T[:, :3, :3], offsets) + T[:, :3, 3],
                                   rtol=0, atol=1e-10)


def test_grippers_are_locked_past_the_flange():
    z1 = ERD / "z1_description/urdf/z1.urdf"
    with pytest.warns(UserWarning, match=r"locked 1 joint\(s\).*jointGripper=-0\.5"):
        robot = URDFRobot(z1, spheres={"gripperMover": [[0, 0, 0, 0.02]]}, end_link="link06",
                          locked_joints={"jointGripper": -0.5})
    assert "jointGripper" not in robot.joint_names and robot.locked_joints == {"jointGripper": -0.5}
    so101 = ERD / "so_arm_description/urdf/so101.urdf"
    robot = _quiet(so101, spheres={"moving_jaw_so101_v1_link": [[0, 0, 0, 0.02]]}, end_link="gripper_link")
    assert "gripper" not in robot.joint_names and robot.locked_joints == {"gripper": 0.0}


def test_tiago_without_end_link_locks_its_wheels():
    urdf = ERD / "tiago_description/robots/tiago.urdf"
    with pytest.warns(UserWarning, match=r"wheel_right_joint=0, wheel_left_joint=0"):
        robot = URDFRobot(urdf, spheres={"arm_7_link": [[0, 0, 0, 0.05]]})
    assert not [n for n in robot.joint_names if "wheel" in n]
    assert robot.joint_names[:10] == ["torso_lift_joint", "head_1_joint", "head_2_joint"] + [
        f"arm_{i}_joint" for i in range(1, 8)]
    assert set(robot.locked_joints) == {"wheel_right_joint", "wheel_left_joint"}


def test_tiago_fixed_parts_keep_their_spheres(tmp_path):
    """Planning torso and arm: the base, the torso column and the antennas are off the chain and stay
    fixed; the head (locked) rides on the torso lift."""
    urdf = ERD / "tiago_description/robots/tiago.urdf"
    fixed = ["base_link", "torso_fixed_column_link", "torso_fixed_link", "base_antenna_left_link"]
    robot = _quiet(urdf, spheres=_one_sphere_per_link(urdf, fixed + ["head_2_link", "arm_4_link"]),
                   end_link="arm_7_link", locked_joints={"head_1_joint": 0.5, "head_2_joint": -0.3})
    assert robot.joint_names[0] == "torso_lift_joint"
    q = torch.tensor(_random_q(robot, 6, seed=6))
    c = robot.sphere_centers(q)
    still = [robot.sphere_link_names.index(l) for l in fixed]
    torch.testing.assert_close(c[:, still], c[:1, still].expand(6, -1, -1), rtol=0, atol=1e-15)
    assert len({robot.link_body[l] for l in fixed}) == 1
    ref = Reference(urdf, tmp_path)
    offsets = np.concatenate([rows[:, :3] for rows in robot.spheres.values()])
    for b in range(len(q)):
        values = {"head_1_joint": 0.5, "head_2_joint": -0.3, **dict(zip(robot.joint_names, q[b].tolist()))}
        T = ref.transforms(values, robot.sphere_link_names, robot.link_names[0])
        expected = np.einsum("sij,sj->si", T[:, :3, :3], offsets) + T[:, :3, 3]
        np.testing.assert_allclose(c[b].numpy(), expected, rtol=0, atol=1e-10)


def _bracket_urdf(tmp: Path) -> Path:
    """A two-joint arm on a pedestal with a camera on a fixed bracket off the chain, and a tool past end_link."""
    lim = 'effort="1" velocity="1"'
    text = f"""<?xml version="1.0"?>
<robot name="bracket_arm">
  <link name="world"/>
  <link name="pedestal"><collision><origin xyz="0 0 0.2"/><geometry><box size="0.2 0.2 0.4"/></geometry></collision></link>
  <link name="bracket"><collision><origin xyz="0.05 0 0"/><geometry><box size="0.1 0.02 0.02"/></geometry></collision></link>
  <link name="camera"><collision><geometry><cylinder radius="0.03" length="0.05"/></geometry></collision></link>
  <link name="upper"><collision><origin xyz="0.15 0 0"/><geometry><box size="0.3 0.05 0.05"/></geometry></collision></link>
  <link name="fore"><collision><origin xyz="0.125 0 0"/><geometry><box size="0.25 0.04 0.04"/></geometry></collision></link>
  <link name="tool"><collision><geometry><sphere radius="0.03"/></geometry></collision></link>
  <joint name="mount" type="fixed"><parent link="world"/><child link="pedestal"/><axis xyz="0 0 0"/></joint>
  <joint name="bracket_joint" type="fixed"><parent link="pedestal"/><child link="bracket"/>
    <origin xyz="0.1 0 0.35" rpy="0 0 0.4"/></joint>
  <joint name="camera_joint" type="fixed"><parent link="bracket"/><child link="camera"/>
    <origin xyz="0.1 0 0" rpy="0 1.0 0"/></joint>
  <joint name="shoulder" type="revolute"><parent link="pedestal"/><child link="upper"/>
    <origin xyz="0 0 0.4"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" {lim}/></joint>
  <joint name="elbow" type="revolute"><parent link="upper"/><child link="fore"/>
    <origin xyz="0.3 0 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" {lim}/></joint>
  <joint name="tool_joint" type="prismatic"><parent link="fore"/><child link="tool"/>
    <origin xyz="0.25 0 0"/><axis xyz="1 0 0"/><limit lower="0" upper="0.1" {lim}/></joint>
</robot>
"""
    path = tmp / "bracket_arm.urdf"
    path.write_text(text)
    return path


def test_fixed_bracket_and_tool_past_end_link_keep_fitted_spheres(tmp_path):
    path = _bracket_urdf(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.warns(UserWarning, match=r"2 planning joints \['shoulder', 'elbow'\]; locked 1 joint\(s\).*tool_joint=0\.05"):
            robot = URDFRobot(path, spheres=None, end_link="fore", locked_joints={"tool_joint": 0.05},
                              max_spheres_per_link=3)
    assert set(robot.spheres) == {"pedestal", "bracket", "camera", "upper", "fore", "tool"}
    # The tool (a sphere element) is fitted by itself, at its locked place 0.05 past the forearm's end.
    np.testing.assert_allclose(robot.spheres["tool"], [[0.0, 0.0, 0.0, 0.03]], atol=1e-15)
    ref = Reference(path, tmp_path)
    q = _random_q(robot, 5, seed=7)
    c = robot.sphere_centers(torch.tensor(q)).numpy()
    offsets = np.concatenate([rows[:, :3] for rows in robot.spheres.values()])
    for b in range(len(q)):
        T = ref.transforms({"shoulder": q[b, 0], "elbow": q[b, 1], "tool_joint": 0.05}, robot.sphere_link_names, "world")
        np.testing.assert_allclose(c[b], np.einsum("sij,sj->si", T[:, :3, :3], offsets) + T[:, :3, 3], rtol=0, atol=1e-10)
    bodies = {l: robot.link_body[l] for l in ("world", "pedestal", "bracket", "camera", "upper", "fore", "tool")}
    assert bodies["world"] == bodies["pedestal"] == bodies["bracket"] == bodies["camera"] == 0
    assert bodies["fore"] == bodies["tool"] != bodies["upper"] != 0
    assert robot.link_parent == {"world": None, "pedestal": "world", "bracket": "pedestal", "camera": "bracket",
                                 "upper": "pedestal", "fore": "upper", "tool": "fore"}
    assert [robot.link_names[i] for i in robot.sphere_link_index] == robot.sphere_link_names


def test_ur5_gripper_links_keep_their_spheres_past_wrist_3():
    urdf = ERD / "ur_description/urdf/ur5_gripper.urdf"
    robot = URDFRobot(urdf, spheres=None, end_link="wrist_3_link", max_spheres_per_link=2, fit_tolerance=0.01)
    assert robot.joint_names == ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
                                 "wrist_2_joint", "wrist_3_joint"]
    assert "tool0" in robot.spheres  # the gripper, rigidly past end_link
    assert robot.link_body["tool0"] == robot.link_body["wrist_3_link"]


# --------------------------------------------------------------------------- zero axes
def test_zero_axis_on_a_fixed_joint_loads_without_warning_or_nan(tmp_path):
    """Panda's panda_joint8 as in the MoveIt resources: fixed, with <axis xyz="0 0 0"/>."""
    tree = ET.parse(PANDA)
    for joint in tree.getroot().iter("joint"):
        if joint.get("name") == "panda_joint8":
            ET.SubElement(joint, "axis", xyz="0 0 0")
        if joint.get("name").startswith("panda_finger_joint"):  # fixed fingers with a stray <mimic>
            joint.set("type", "fixed")
    path = tmp_path / "panda_zero_axis.urdf"
    tree.write(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with np.errstate(all="raise"):
            robot = URDFRobot(path, spheres={"panda_link8": [[0, 0, 0, 0.05]], "panda_rightfinger": [[0, 0, 0.02, 0.01]]})
    assert robot.joint_names == PANDA_ARM and robot.locked_joints == {} and robot.mimic_joints == {}
    for name in robot.link_names:
        assert torch.isfinite(robot.chain.find_frame(name).joint.axis).all(), name
    q = torch.tensor(_random_q(robot, 4, seed=8))
    assert torch.isfinite(robot.link_transforms(q)).all()
    original = _quiet(PANDA, spheres={"panda_link8": [[0, 0, 0, 0.05]], "panda_rightfinger": [[0, 0, 0.02, 0.01]]},
                      end_link="panda_link8")
    torch.testing.assert_close(robot.sphere_centers(q), original.sphere_centers(q), rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- limit tolerance
def test_clamp_to_limits_within_the_tolerance():
    wam = load("wam")
    lower, upper = wam.joint_limits
    q = torch.zeros(2, 7, dtype=F64)
    q[0, 0] = lower[0] - 2.6e-6
    q[1, 3] = upper[3] + 0.9 * LIMIT_TOLERANCE
    clamped, note = wam.clamp_to_limits(q, what="goal")
    assert clamped[0, 0] == lower[0] and clamped[1, 3] == upper[3]
    assert torch.equal(clamped[:, 1:3], q[:, 1:3])
    assert note.startswith("goal: clamped") and "'wam_j1' by 2.6e-06" in note and "'wam_j4'" in note
    assert "\n" not in note
    same, none = wam.clamp_to_limits(clamped)
    assert none is None and torch.equal(same, clamped)
    q32, _ = wam.clamp_to_limits(q.float())
    assert q32.dtype == torch.float32
    q[1, 3] = upper[3] + 1.1 * LIMIT_TOLERANCE
    with pytest.raises(ValueError, match=r"start: joint 'wam_j4' = 3\.10011.* outside its upper limit 3\.1 "
                                         r"\(more than the tolerance 0\.0001\)"):
        wam.clamp_to_limits(q, what="start")
    q[1, 3] = float("nan")
    with pytest.raises(ValueError, match=r"'wam_j4' is nan, not a finite number"):
        wam.clamp_to_limits(q)
    with pytest.raises(ValueError, match=r"tol must be a finite number >= 0"):
        wam.clamp_to_limits(q, tol=-1.0)


# --------------------------------------------------------------------------- reproducible fitting
_FIT_SCRIPT = """
import sys, warnings
sys.path.insert(0, sys.argv[1])
from torch_gvimp.robots.urdf import URDFRobot
robot = URDFRobot(sys.argv[2], spheres=None)
robot.save_spheres(sys.argv[3])
"""


def _ur5_three_links(tmp: Path) -> Path:
    """UR5's shoulder, upper arm and forearm collision meshes (their fits varied between processes)."""
    meshes = ERD / "ur_description" / "meshes" / "ur5" / "collision"
    lim = 'lower="-3" upper="3" effort="1" velocity="1"'
    links = "".join(f'<link name="{n}"><collision><geometry><mesh filename="{meshes / f}"/></geometry></collision></link>'
                    for n, f in (("shoulder", "shoulder.stl"), ("upper_arm", "upperarm.stl"), ("forearm", "forearm.stl")))
    text = f"""<robot name="ur5_part"><link name="base"/>{links}
<joint name="j1" type="revolute"><parent link="base"/><child link="shoulder"/><axis xyz="0 0 1"/><limit {lim}/></joint>
<joint name="j2" type="revolute"><parent link="shoulder"/><child link="upper_arm"/><origin xyz="0 0.136 0"/><axis xyz="0 1 0"/><limit {lim}/></joint>
<joint name="j3" type="revolute"><parent link="upper_arm"/><child link="forearm"/><origin xyz="0 -0.12 0.425"/><axis xyz="0 1 0"/><limit {lim}/></joint>
</robot>"""
    path = tmp / "ur5_part.urdf"
    path.write_text(text)
    return path


def test_sphere_fitting_is_reproducible_in_fresh_processes(tmp_path):
    """Two interpreters with different hash seeds fit UR5's meshes to the same spheres, bit for bit."""
    urdf = _ur5_three_links(tmp_path)
    procs = []
    for i, hash_seed in enumerate(("1", "2")):
        env = {"PYTHONHASHSEED": hash_seed, "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
        procs.append(subprocess.Popen([sys.executable, "-c", _FIT_SCRIPT, str(REPO), str(urdf), str(tmp_path / f"{i}.yaml")],
                                      env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE))
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err.decode()[-2000:]
    first, second = (tmp_path / "0.yaml").read_text(), (tmp_path / "1.yaml").read_text()
    assert first == second  # YAML floats are shortest round-trip reprs: equal text is equal bits
    assert all(f"{link}:" in first for link in ("shoulder", "upper_arm", "forearm"))
