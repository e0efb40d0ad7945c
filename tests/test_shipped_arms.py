"""The shipped Franka Panda and UR5 (robots/panda, robots/ur5): FK against example-robot-data's
URDFs (an independent description of the same arms), sphere coverage of its collision geometry,
the SRDFs of skipped self-collision pairs, a self-collision-free home, and the planning groups
that ``load`` gives."""

from __future__ import annotations

import importlib.util
import itertools
import math
import sysconfig
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import torch
import trimesh
import yaml
import yourdfpy

import torch_gvimp as tg
from torch_gvimp.robots import URDFRobot, available, load
from torch_gvimp.robots.registry import robots_dir

F64 = torch.float64
ERD = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data"
needs_erd = pytest.mark.skipif(not ERD.is_dir(), reason="example-robot-data (test extra) is not installed")
REF_URDF = {"panda": ERD / "robots/panda_description/urdf/panda.urdf",
            "ur5": ERD / "robots/ur_description/urdf/ur5_robot.urdf"}

PANDA_JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
PANDA_LIMITS = [(-2.8973, 2.8973), (-1.7628, 1.7628), (-2.8973, 2.8973), (-3.0718, -0.0698),
                (-2.8973, 2.8973), (-0.0175, 3.7525), (-2.8973, 2.8973)]   # Franka's datasheet
PANDA_HOME = [0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4]
UR5_JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
              "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
UR5_LIMITS = [(-2 * math.pi, 2 * math.pi)] * 2 + [(-math.pi, math.pi)] + [(-2 * math.pi, 2 * math.pi)] * 3
UR5_HOME = [0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0]   # upright
PANDA_LINKS = [f"panda_link{i}" for i in range(9)] + ["panda_hand", "panda_hand_tcp",
                                                      "panda_leftfinger", "panda_rightfinger"]
UR5_LINKS = ["base_link", "shoulder_link", "upper_arm_link", "forearm_link",
             "wrist_1_link", "wrist_2_link", "wrist_3_link"]

# Sphere coverage: every surface point of the reference collision geometry within this of the spheres.
TOLERANCE = {"panda": 0.01, "ur5": 0.01}
TOLERANCE_HAND = 0.005          # panda_hand and the fingers
SPHERE_COUNT = {"panda": 37, "ur5": 41}


def _rot(axis: str, angle: float) -> np.ndarray:
    return trimesh.transformations.rotation_matrix(angle, {"x": [1, 0, 0], "y": [0, 1, 0], "z": [0, 0, 1]}[axis])


def _shift(M: np.ndarray, xyz) -> np.ndarray:
    M = M.copy()
    M[:3, 3] = xyz
    return M


# example-robot-data's UR5 follows the old ROS-Industrial link frames; ours are on the DH joint
# axes.  T_ref(link) = T_ours(link) @ C[link], with these constants (identified once, rigid in q):
# base_link, "base" and tool0 coincide; the other frames differ by fixed rotations and by shifts along
# the joint axes (0.13585 m shoulder offset, 0.1197 m elbow offset, the wrist lengths).
_ARM_AXES = np.array([[0, 0, -1, 0], [-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 1]], dtype=float)
UR5_REF_OFFSET = {
    "base_link": np.eye(4),
    "base": np.eye(4),
    "shoulder_link": _rot("z", math.pi),
    "upper_arm_link": _shift(_ARM_AXES, (0, 0, 0.13585)),
    "forearm_link": _shift(_ARM_AXES, (0, 0, 0.13585 - 0.1197)),
    "wrist_1_link": _shift(_rot("x", math.pi / 2), (0, 0, -0.093)),
    "wrist_2_link": _shift(np.eye(4), (0, 0, -0.09465)),
    "wrist_3_link": _shift(_rot("x", math.pi / 2), (0, 0, -0.0823)),
    "tool0": np.eye(4),
}


def _quiet(fn, *args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)   # the one-line "locked joints" note
        return fn(*args, **kw)


@pytest.fixture(scope="module")
def panda_full():
    """The Panda with its finger as a planning joint (8 coordinates; finger 2 mimics finger 1)."""
    return URDFRobot(robots_dir() / "panda" / "panda.urdf", spheres=robots_dir() / "panda" / "spheres.yaml")


@pytest.fixture(scope="module")
def arms():
    return {"panda": _quiet(load, "panda"), "ur5": load("ur5")}


def _limits(robot) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = robot.joint_limits
    return lo.numpy(), hi.numpy()


def _random_q(robot, n: int, seed: int) -> np.ndarray:
    lo, hi = _limits(robot)
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, len(lo)))


def _reference(name: str) -> yourdfpy.URDF:
    return yourdfpy.URDF.load(str(REF_URDF[name]), build_scene_graph=True, load_meshes=False,
                              build_collision_scene_graph=False, load_collision_meshes=False)


def _ref_transforms(ref: yourdfpy.URDF, q: np.ndarray, links, base: str) -> np.ndarray:
    """(B, L, 4, 4) reference link frames in ``base``, one yourdfpy update per configuration."""
    out = []
    for qb in q:
        ref.update_cfg(qb)
        out.append([ref.get_transform(link, base) for link in links])
    return np.asarray(out)


# ------------------------------------------------------------------------------ FK
@needs_erd
def test_panda_fk_matches_example_robot_data(panda_full):
    """Same link frames as Franka's own description (the same modified-DH table), fingers included."""
    assert panda_full.joint_names == PANDA_JOINTS + ["panda_finger_joint1"]
    q = _random_q(panda_full, 25, seed=0)
    ours = panda_full.link_transforms(torch.tensor(q, dtype=F64), PANDA_LINKS).numpy()
    ref = _ref_transforms(_reference("panda"), q, PANDA_LINKS, "panda_link0")
    assert np.abs(ours[..., :3, 3] - ref[..., :3, 3]).max() < 1e-6      # m
    assert np.abs(ours[..., :3, :3] - ref[..., :3, :3]).max() < 1e-6
    # the fingers really move: 0.04 m each at full travel
    q_open, q_shut = q[:1].copy(), q[:1].copy()
    q_open[0, 7], q_shut[0, 7] = 0.04, 0.0
    width = [np.linalg.norm(np.diff(panda_full.link_transforms(
        torch.tensor(x, dtype=F64), ["panda_leftfinger", "panda_rightfinger"])[0, :, :3, 3].numpy(), axis=0))
        for x in (q_open, q_shut)]
    assert width == pytest.approx([0.08, 0.0], abs=1e-12)


@needs_erd
def test_ur5_fk_matches_example_robot_data(arms):
    """tool0 (and base_link) are example-robot-data's; the other frames differ by stated constants."""
    robot = arms["ur5"]
    assert robot.joint_names == UR5_JOINTS
    links = list(UR5_REF_OFFSET)
    q = _random_q(robot, 25, seed=1)
    ours = robot.link_transforms(torch.tensor(q, dtype=F64), links).numpy()
    ours = ours @ np.stack([UR5_REF_OFFSET[link] for link in links])
    ref = _ref_transforms(_reference("ur5"), q, links, "base_link")
    # 1e-6: example-robot-data writes pi/2 as 1.57079632679 (3e-12 short)
    assert np.abs(ours[..., :3, 3] - ref[..., :3, 3]).max() < 1e-6
    assert np.abs(ours[..., :3, :3] - ref[..., :3, :3]).max() < 1e-6
    # our "flange" (x out of the flange, Universal Robots' current convention) is the old ee_link
    # turned by pi about its x axis
    flange = robot.link_transforms(torch.tensor(q, dtype=F64), ["flange"]).numpy()[:, 0] @ _rot("x", math.pi)
    ee = _ref_transforms(_reference("ur5"), q, ["ee_link"], "base_link")[:, 0]
    assert np.abs(flange - ee).max() < 1e-6
    # the DH check that needs no reference: at q = 0 tool0 is at (a2 + a3, -(d4 + d6), d1 - d5) in
    # the controller's base (DH frame 0), pointing along -y there
    T = robot.link_transforms(torch.zeros(1, 6, dtype=F64), ["base", "tool0"])[0].numpy()
    tool_in_base = np.linalg.inv(T[0]) @ T[1]
    assert tool_in_base[:3, 3] == pytest.approx([-0.425 - 0.39225, -(0.10915 + 0.0823), 0.089159 - 0.09465], abs=1e-12)
    assert tool_in_base[:3, 2] == pytest.approx([0, -1, 0], abs=1e-12)


# ------------------------------------------------------------------------------ spheres
def _reference_points(ref: yourdfpy.URDF, link: str, n: int, seed: int) -> np.ndarray:
    """n points on the reference link's collision geometry (meshes and boxes), in its frame."""
    meshes = []
    for col in ref.link_map[link].collisions:
        g = col.geometry
        if g.mesh is not None:
            mesh = trimesh.load(str(ERD / g.mesh.filename.removeprefix("package://example-robot-data/")), force="mesh")
        elif g.box is not None:
            mesh = trimesh.creation.box(extents=g.box.size)
        else:
            raise AssertionError(f"{link}: unexpected collision element")
        if col.origin is not None:
            mesh.apply_transform(col.origin)
        meshes.append(mesh)
    points, _ = trimesh.sample.sample_surface(trimesh.util.concatenate(meshes), n, seed=seed)
    return np.asarray(points)


@needs_erd
@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_spheres_cover_example_robot_data_collision_geometry(name, arms, panda_full):
    """At random configurations, every sampled surface point of every link's reference collision
    geometry lies within that link's stated coverage (coverage.yaml, what the own check asks) of
    its spheres (each link has spheres); 1 cm at most, 5 mm on the Panda's hand and fingers."""
    robot = panda_full if name == "panda" else arms["ur5"]
    links = [l for l in (PANDA_LINKS if name == "panda" else UR5_LINKS) if l not in ("panda_link8", "panda_hand_tcp")]
    assert set(robot.spheres) == set(links)
    assert robot.num_spheres == SPHERE_COUNT[name] < 80
    ref = _reference(name)
    base = "panda_link0" if name == "panda" else "base_link"
    q = _random_q(robot, 3, seed=2)
    T_ref = _ref_transforms(ref, q, links, base)                                    # (3, L, 4, 4)
    centres = robot.sphere_centers(torch.tensor(q, dtype=F64)).numpy()               # (3, S, 3)
    radii = robot.radii.numpy()
    owner = np.array(robot.sphere_link_names)
    worst = {}
    stated = yaml.safe_load((robots_dir() / name / "coverage.yaml").read_text())
    assert set(stated) == set(links)
    for k, link in enumerate(links):
        local = _reference_points(ref, link, 1500, seed=k)
        mine = owner == link
        tol = stated[link] + 1e-9
        assert stated[link] <= (TOLERANCE_HAND if link in ("panda_hand", "panda_leftfinger", "panda_rightfinger")
                                else TOLERANCE[name])
        for b in range(len(q)):
            world = local @ T_ref[b, k, :3, :3].T + T_ref[b, k, :3, 3]
            gap = (np.linalg.norm(world[:, None] - centres[b, mine][None], axis=-1) - radii[mine]).min(1)
            worst[link] = max(worst.get(link, -1.0), gap.max())
        assert worst[link] <= tol, f"{link}: a surface point lies {worst[link]:.4f} m outside its spheres (> {tol})"


@needs_erd
@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_urdf_collision_primitives_hold_the_reference_geometry(name):
    """The URDF's own collision elements (one box, cylinder or capsule per link) contain the
    reference collision geometry: no sampled surface point is outside them."""
    ours = URDFRobot(robots_dir() / name / f"{name}.urdf", spheres=robots_dir() / name / "spheres.yaml")
    ref = _reference(name)
    base = "panda_link0" if name == "panda" else "base_link"
    links = [l for l in ours.spheres]
    T_ours = ours.link_transforms(torch.zeros(1, ours.dof, dtype=F64), links)[0].numpy()
    T_ref = _ref_transforms(ref, np.zeros((1, len(ref.actuated_joint_names))), links, base)[0]
    for k, link in enumerate(links):
        parts = ours.collision_parts(link)
        assert parts, f"{link} has no collision geometry"
        local = _reference_points(ref, link, 1000, seed=k)
        in_ours = local @ (np.linalg.inv(T_ours[k]) @ T_ref[k])[:3, :3].T + (np.linalg.inv(T_ours[k]) @ T_ref[k])[:3, 3]
        inside = np.zeros(len(local), dtype=bool)
        for p in parts:   # cylinders are tessellated: allow their tessellation error
            inside |= trimesh.proximity.signed_distance(p.mesh, in_ours) >= -p.error - 1e-6
        assert inside.all(), f"{link}: {np.count_nonzero(~inside)} reference points outside its collision elements"


# ------------------------------------------------------------------------------ skipped pairs
# Adjacent (self_pairs.adjacent_link_pairs): joined by one moving joint, counting links on one rigid
# body as one (panda_link7, panda_link8 and panda_hand are joined by fixed joints).
ADJACENT = {
    "panda": {("panda_link0", "panda_link1"), ("panda_link1", "panda_link2"), ("panda_link2", "panda_link3"),
              ("panda_link3", "panda_link4"), ("panda_link4", "panda_link5"), ("panda_link5", "panda_link6"),
              ("panda_link6", "panda_link7"), ("panda_link6", "panda_hand"), ("panda_link7", "panda_hand"),
              ("panda_link7", "panda_leftfinger"), ("panda_link7", "panda_rightfinger"),
              ("panda_hand", "panda_leftfinger"), ("panda_hand", "panda_rightfinger")},
    "ur5": {(a, b) for a, b in zip(UR5_LINKS, UR5_LINKS[1:])},
}
SKIPPED = {"panda": 32, "ur5": 6}      # Panda: 13 adjacent + 19 never; UR5: 6 adjacent (of 55 and 21 link pairs)
CHECKED = {"panda": 23, "ur5": 15}


def _srdf(name: str) -> dict[frozenset, str]:
    root = ET.parse(robots_dir() / name / f"{name}.srdf").getroot()
    assert root.tag == "robot" and root.get("name") == name
    entries = {}
    for el in root.iter("disable_collisions"):
        pair = frozenset((el.get("link1"), el.get("link2")))
        assert len(pair) == 2 and pair not in entries
        entries[pair] = el.get("reason")
    return entries


def _pair_gaps(robot, q: torch.Tensor) -> dict[frozenset, np.ndarray]:
    """(link a, link b) -> (B,) smallest sphere gap |c_i - c_j| - r_i - r_j between the two links."""
    centres, radii = robot.sphere_centers(q).numpy(), robot.radii.numpy()
    owner = np.array(robot.sphere_link_names)
    out = {}
    for a, b in itertools.combinations(list(robot.spheres), 2):
        ia, ib = owner == a, owner == b
        d = np.linalg.norm(centres[:, ia, None] - centres[:, None, ib], axis=-1)
        out[frozenset((a, b))] = (d - radii[ia][:, None] - radii[ib][None]).min(axis=(1, 2))
    return out


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_srdf_parses_and_holds_the_adjacent_pairs(name, arms):
    entries = _srdf(name)
    robot = arms[name]
    assert set(entries.values()) <= {"Adjacent", "Never", "Always"}
    assert all(link in robot.spheres for pair in entries for link in pair)
    assert {p for p, r in entries.items() if r == "Adjacent"} == {frozenset(p) for p in ADJACENT[name]}
    assert len(entries) == SKIPPED[name]


def test_never_pairs_stay_apart_on_fresh_samples(panda_full):
    """The Panda's 'Never' claims, on samples the SRDF was not computed from (another seed, the
    fingers moving too): those sphere sets never touch.  (The UR5 has no 'Never' pair.)"""
    never = [p for p, r in _srdf("panda").items() if r == "Never"]
    assert len(never) == 19
    gaps = _pair_gaps(panda_full, torch.tensor(_random_q(panda_full, 1000, seed=12345), dtype=F64))
    closest = {tuple(sorted(p)): float(gaps[p].min()) for p in never}
    assert min(closest.values()) > 0, closest


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_srdf_is_what_the_script_computes_and_load_reads_it(name, arms):
    """scripts/compute_skipped_pairs.py (self_pairs.compute_pairs on the arm with every joint free)
    reproduces the shipped SRDF, and the loaded arm's self-collision pairs come from that file."""
    from torch_gvimp.robots.self_pairs import self_pairs

    path = Path(__file__).resolve().parents[1] / "scripts" / "compute_skipped_pairs.py"
    spec = importlib.util.spec_from_file_location("compute_skipped_pairs", path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    computed = script.skipped_pairs(name)
    assert {frozenset((a, b)): r for a, b, r in computed.disabled} == _srdf(name)
    loaded = self_pairs(arms[name])
    assert Path(loaded.source) == robots_dir() / name / f"{name}.srdf"
    assert len(loaded.link_pairs) == CHECKED[name]
    assert {frozenset(p) for p in loaded.link_pairs} == {frozenset(p) for p in computed.link_pairs}


@pytest.mark.parametrize("name, home", [("panda", PANDA_HOME), ("ur5", UR5_HOME)])
def test_home_is_self_collision_free_except_skipped_pairs(name, home, arms):
    robot = arms[name]
    skipped = _srdf(name)
    gaps = _pair_gaps(robot, torch.tensor([home], dtype=F64))
    checked = {p: float(g[0]) for p, g in gaps.items() if p not in skipped}
    assert len(checked) == CHECKED[name]
    assert min(checked.values()) > 0, sorted(checked.items(), key=lambda kv: kv[1])[:3]
    # and a folded configuration does collide on a checked pair (the check can fail): the UR5's elbow
    # at its limit folds the forearm onto the shoulder; the Panda's elbow at its limit with q6 = 0
    # folds the hand into panda_link5
    folded = {"panda": [0.0, 0.0, 0.0, -3.0718, 0.0, 0.0, 0.0],
              "ur5": [0.0, -math.pi / 2, math.pi, 0.0, 0.0, 0.0]}[name]
    folded_gaps = _pair_gaps(robot, torch.tensor([folded], dtype=F64))
    assert min(float(g[0]) for p, g in folded_gaps.items() if p not in skipped) < 0


# ------------------------------------------------------------------------------ load()
def test_load_gives_the_planning_groups(arms):
    panda, ur5 = arms["panda"], arms["ur5"]
    assert panda.joint_names == PANDA_JOINTS and panda.dof == 7
    assert panda.locked_joints == {"panda_finger_joint1": 0.04}
    assert ur5.joint_names == UR5_JOINTS and ur5.dof == 6
    for robot, limits in ((panda, PANDA_LIMITS), (ur5, UR5_LIMITS)):
        lo, hi = _limits(robot)
        assert np.column_stack([lo, hi]) == pytest.approx(np.array(limits), abs=1e-12)
    # the locked fingers keep their spheres, 4 cm each side of the hand's centre plane
    assert {"panda_hand", "panda_leftfinger", "panda_rightfinger"} <= set(panda.spheres)
    T = panda.link_transforms(torch.tensor([PANDA_HOME], dtype=F64), ["panda_leftfinger", "panda_rightfinger"])[0]
    assert float(torch.linalg.norm(T[0, :3, 3] - T[1, :3, 3])) == pytest.approx(0.08, abs=1e-12)
    for name, robot in (("panda", panda), ("ur5", ur5)):
        assert name in tg.robots.available()
        assert f"{robot.num_spheres} collision spheres" in available()[name]   # the listing is current


def test_cli_lists_the_arms(capsys):
    from torch_gvimp.cli import main

    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    assert any(line.startswith("panda ") for line in out.splitlines())
    assert any(line.startswith("ur5 ") for line in out.splitlines())


def test_sphere_always_rule_drops_only_the_spheres_that_bulge_into_a_neighbour(arms):
    """The UR5's shoulder-end sphere of the upper arm (index 11, on the lift axis above the base)
    overlaps the base's spheres in most configurations: it alone is not checked against the base,
    while the tube's spheres still are; the Panda loses no pair; with the rule off every sphere
    pair of the checked links is back."""
    from torch_gvimp.robots.self_pairs import SPHERE_ALWAYS_FRACTION, self_pairs, sphere_pairs
    ur5 = arms["ur5"]
    names = np.array(ur5.sphere_link_names)
    sp = self_pairs(ur5)
    full = {tuple(p) for p in sphere_pairs(ur5, sp.link_pairs, always_fraction=None).tolist()}
    kept = {tuple(p) for p in sp.pairs.tolist()}
    base = [int(i) for i in np.flatnonzero(names == "base_link")]
    assert full - kept == {(b, 11) for b in base}
    assert names[11] == "upper_arm_link"
    tube = [int(i) for i in np.flatnonzero(names == "upper_arm_link") if i != 11]
    assert all((b, t) in kept for b in base for t in tube)
    # the rule's premise, on fresh samples: sphere 11 overlaps the base in most configurations
    q = torch.tensor(_random_q(ur5, 500, seed=777), dtype=F64)
    c, r = ur5.sphere_centers(q), ur5.radii
    gap = ((c[:, 11:12] - c[:, base]).norm(dim=-1) - r[11] - r[base]).amin(1)
    assert float((gap < 0).double().mean()) >= SPHERE_ALWAYS_FRACTION - 0.1
    panda = arms["panda"]
    psp = self_pairs(panda)
    assert torch.equal(psp.pairs, sphere_pairs(panda, psp.link_pairs, always_fraction=None))
