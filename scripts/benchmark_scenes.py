"""Scenes, robots and problems of the arm benchmark (issue 14), shared by ``arm_benchmark.py`` and
the tests.

The seven families follow the description of MotionBenchMaker (Chamzas et al., RA-L 2022); the
problems are generated here from that description, never read from the published files.
Everything is built from boxes and cylinders in the robot's base frame (z up, the scene in front
of the robot along +x):

- ``table_pick``: a table with 4–6 objects (cans and boxes); the hand reaches an object from the side;
- ``table_under_pick``: a table whose top is above the hand; the object sits on the floor under it;
- ``bookshelf_small`` / ``bookshelf_tall`` / ``bookshelf_thin``: a bookshelf (2×2 cells; 1 column of
  5 levels; 3×3 narrow cells of thin boards); the object stands in a random cell, reached from the front;
- ``box``: an open box on a table, the object inside, reached from above;
- ``cage``: a cage of bars on a table, the object inside, reached through the front between bars.

Each scene is drawn from a seed: the whole scene is turned about the vertical axis through its
centre and moved (``SCENE_YAW``, ``SCENE_SHIFT``), each object on it is moved and turned
(``OBJECT_SHIFT``, yaw uniform). The goal is a grasp-like configuration: by damped least squares
IK from random seeds, the tool point on the line through the target's centre along the approach
direction, the tool's approach axis along it, then the stand-off adjusted until the hand is
3–10 mm from the scene on the meshes (:class:`~torch_gvimp.judge.MeshJudge`), its checked link
pairs at least ``GOAL_SELF_CLEARANCE`` (1 mm) apart and every joint inside its limits. A problem records its target region (an oriented box
about the grasp point) so that tests can check the goal's hand lies in it.
"""
from __future__ import annotations

import contextlib
import io
import math
import sysconfig
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from torch_gvimp.judge import MeshJudge, Obstacle, box, cylinder, quat_from_yaw, quat_to_matrix

FAMILIES = ("table_pick", "table_under_pick", "bookshelf_small", "bookshelf_tall", "bookshelf_thin", "box", "cage")
FORMAT_VERSION = 1

SCENE_YAW = 0.25          # rad, whole scene: uniform in ±
SCENE_SHIFT = (0.05, 0.08, 0.04)   # m, whole scene: uniform in ± per axis
OBJECT_SHIFT = 0.02       # m, each object on the furniture: uniform in ± (x, y)
GOAL_CLEARANCE = (0.003, 0.010)    # m, hand to scene at the goal (on the meshes)
#: m, the least distance between the checked link pairs at the goal (on the meshes). fcl reports
#: links 0.1 mm apart as touching on some of the states just before such a goal, so a goal nearer
#: than this to itself is treated as one in self-contact (session 18: on seed 20261223, 3 of the
#: shipped UR5's 350 goals had its forearm and wrist_2 within 1 mm, one at 0.0 mm; the plan to
#: that one was refused for self-collision 6 states before the goal)
GOAL_SELF_CLEARANCE = 0.001


def example_robot_data() -> Path:
    """The robots folder of the example-robot-data wheel (cmeel prefix in site-packages)."""
    return Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix/share/example-robot-data/robots"


# ---------------------------------------------------------------------------------------------
# robots: one entry each; adding a robot is one line in ROBOTS
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RobotEntry:
    """A robot of the benchmark.

    Attributes:
        name: key in :data:`ROBOTS`.
        urdf: callable → the URDF path (meshes included) the judge and the IK read.
        srdf: callable → an SRDF path whose disabled pairs the judge skips, or None (computed).
        joints: planning joints in the order of q.
        locked: {joint: value} of the other actuated joints.
        ready: (n,) the fixed start configuration.
        tcp_link: link whose frame carries the tool point; its z axis is the approach axis.
        tcp_offset: tool point along that z axis (m).
        planner_robot: callable → the torch_gvimp robot the planner plans for.
    """

    name: str
    urdf: object
    srdf: object
    joints: tuple
    locked: dict
    ready: tuple
    tcp_link: str
    tcp_offset: float
    planner_robot: object = None


def _erd(rel):
    return lambda: example_robot_data() / rel


def _urdf_robot(entry_urdf, **kw):
    """A builder of ``tg.URDFRobot(urdf, **kw)`` with the entry's locked joints (on versions whose
    URDFRobot takes ``locked_joints``; older ones fail on the Panda's mimic finger, reported) and
    the entry's SRDF for its skipped self-collision pairs, as a MoveIt user brings URDF and SRDF
    together (the judge skips the same pairs)."""
    def build(entry):
        import inspect
        import torch_gvimp as tg
        extra = {}
        if entry.locked and "locked_joints" in inspect.signature(tg.URDFRobot).parameters:
            extra["locked_joints"] = dict(entry.locked)
        robot = tg.URDFRobot(entry_urdf(), **kw, **extra)
        if entry.srdf is not None:
            robot.srdf_file = entry.srdf()
        return robot
    return build


def _shipped(name):
    def build(entry):
        import torch_gvimp as tg
        return tg.robots.load(name)
    return build


_PANDA_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
_PANDA_READY = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
_UR5_JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
               "wrist_3_joint")
_UR5_READY = (0.0, -1.9, 1.9, -1.571, -1.571, 0.0)

ROBOTS = {
    "erd_panda": RobotEntry("erd_panda", _erd("panda_description/urdf/panda.urdf"),
                            _erd("panda_description/srdf/panda.srdf"), _PANDA_JOINTS,
                            {"panda_finger_joint1": 0.04}, _PANDA_READY, "panda_hand_tcp", 0.0,
                            _urdf_robot(_erd("panda_description/urdf/panda.urdf"), end_link="panda_link8")),
    "erd_ur5": RobotEntry("erd_ur5", _erd("ur_description/urdf/ur5_gripper.urdf"),
                          _erd("ur_description/srdf/ur5_gripper.srdf"), _UR5_JOINTS, {}, _UR5_READY, "tool0", 0.06,
                          _urdf_robot(_erd("ur_description/urdf/ur5_gripper.urdf"))),
}
# The shipped arms (issue 13.5), when the registry has them: planned with tg.robots.load(name),
# judged and solved for IK on example-robot-data's URDF of the same arm (the same kinematics, the
# real meshes). The shipped ur5 is the bare arm: ur5_robot.urdf, the tool point at tool0.
_SHIPPED = {
    "panda": RobotEntry("panda", _erd("panda_description/urdf/panda.urdf"), _erd("panda_description/srdf/panda.srdf"),
                        _PANDA_JOINTS, {"panda_finger_joint1": 0.04}, _PANDA_READY, "panda_hand_tcp", 0.0,
                        _shipped("panda")),
    # example-robot-data's ur5.srdf leaves ee_link's box against the wrist links enabled, and they
    # always touch: the judge computes the skipped pairs itself (MeshJudge.compute_skipped_pairs)
    "ur5": RobotEntry("ur5", _erd("ur_description/urdf/ur5_robot.urdf"), None,
                      _UR5_JOINTS, {}, _UR5_READY, "tool0", 0.0, _shipped("ur5")),
}


def _registry_names() -> set:
    try:
        from torch_gvimp.robots import available
        return set(available())
    except Exception:                  # an older registry without available(): no shipped arms
        return set()


ROBOTS.update({k: v for k, v in _SHIPPED.items() if k in _registry_names()})


def make_judge(entry: RobotEntry, obstacles=()) -> MeshJudge:
    """The mesh judge of a robot entry (its SRDF's skipped pairs when it has one)."""
    return MeshJudge(entry.urdf(), joint_names=list(entry.joints), locked=entry.locked,
                     srdf=None if entry.srdf is None else entry.srdf(), obstacles=obstacles)


# ---------------------------------------------------------------------------------------------
# scene families
# ---------------------------------------------------------------------------------------------

@dataclass
class Scene:
    """A drawn scene: obstacles, the target obstacle's index and the approach direction."""

    family: str
    obstacles: list
    target: int
    approach: np.ndarray          # (3,) unit, direction the hand moves in to reach the target
    grasp_point: np.ndarray       # (3,) point on the approach line through the target (its centre)
    extras: dict = field(default_factory=dict)


def _table(center_xy, top_z, size_xy, thickness=0.04, legs=True, name="table"):
    cx, cy = center_xy
    out = [box((size_xy[0], size_xy[1], thickness), (cx, cy, top_z - thickness / 2), name=f"{name}_top")]
    if legs:
        h = top_z - thickness - FLOOR_Z
        for sx in (-1, 1):
            for sy in (-1, 1):
                out.append(box((0.05, 0.05, h), (cx + sx * (size_xy[0] / 2 - 0.04), cy + sy * (size_xy[1] / 2 - 0.04),
                                                 FLOOR_Z + h / 2), name=f"{name}_leg"))
    return out


FLOOR_Z = -0.35


def _object(rng, x, y, z_base, kind=None, name="object"):
    """A can (cylinder) or a box standing at (x, y) on a surface at z_base, turned at random."""
    kind = kind or ("cylinder" if rng.random() < 0.5 else "box")
    yaw = rng.uniform(-math.pi, math.pi)
    if kind == "cylinder":
        r, h = rng.uniform(0.025, 0.04), rng.uniform(0.10, 0.16)
        return cylinder(r, h, (x, y, z_base + h / 2), quat_from_yaw(yaw), name=name)
    s = (rng.uniform(0.04, 0.06), rng.uniform(0.04, 0.06), rng.uniform(0.10, 0.16))
    return box(s, (x, y, z_base + s[2] / 2), yaw, name=name)


def _jitter(rng, x, y):
    return x + rng.uniform(-OBJECT_SHIFT, OBJECT_SHIFT), y + rng.uniform(-OBJECT_SHIFT, OBJECT_SHIFT)


def _table_pick(rng):
    top = 0.10
    obs = _table((0.65, 0.0), top, (0.6, 1.0))
    spots = [(0.50, -0.25), (0.50, 0.0), (0.50, 0.25), (0.70, -0.15), (0.70, 0.15), (0.75, 0.35), (0.75, -0.35)]
    pick = rng.permutation(len(spots))[: rng.integers(4, 7)]
    front = [i for i in pick if spots[i][0] < 0.6]
    target_spot = int(rng.choice(front)) if front else int(pick[0])
    target = None
    for i in pick:
        x, y = _jitter(rng, *spots[i])
        o = _object(rng, x, y, top, name="target" if i == target_spot else "object")
        if i == target_spot:
            target = len(obs)
        obs.append(o)
    return obs, target, None, (0.65, 0.0, top)


def _table_under_pick(rng):
    top = 0.45
    obs = _table((0.75, 0.0), top, (0.6, 1.2))
    floor = box((0.8, 1.4, 0.04), (0.75, 0.0, FLOOR_Z + 0.12), name="low_shelf")
    obs.append(floor)
    z = FLOOR_Z + 0.14
    x, y = _jitter(rng, 0.62, rng.uniform(-0.2, 0.2))
    obs.append(_object(rng, x, y, z, name="target"))
    target = len(obs) - 1
    for yy in (-0.42, 0.42):
        xo, yo = _jitter(rng, 0.8, yy)
        obs.append(_object(rng, xo, yo, z))
    return obs, target, None, (0.75, 0.0, 0.0)


def _bookshelf(rng, columns, levels, cell_w, cell_h, depth, board, bottom, x_front=0.55, name="shelf"):
    """A bookshelf facing the robot (open towards −x); object in a random cell."""
    width = columns * cell_w + (columns + 1) * board
    height = levels * cell_h + (levels + 1) * board
    xc = x_front + depth / 2
    obs = [box((0.02, width, height), (x_front + depth + 0.01, 0.0, bottom + height / 2), name=f"{name}_back")]
    for k in range(levels + 1):
        obs.append(box((depth, width, board), (xc, 0.0, bottom + k * (cell_h + board) + board / 2), name=f"{name}_board"))
    for k in range(columns + 1):
        y = -width / 2 + k * (cell_w + board) + board / 2
        obs.append(box((depth, board, height), (xc, y, bottom + height / 2), name=f"{name}_side"))
    cells = [(c, l) for c in range(columns) for l in range(levels)]
    c, l = cells[rng.integers(len(cells))]
    y = -width / 2 + board + c * (cell_w + board) + cell_w / 2
    z = bottom + board + l * (cell_h + board)
    x, y = _jitter(rng, x_front + min(0.10, depth / 2), y)
    target = _object(rng, x, y, z, name="target")
    # keep the target inside its cell
    obs.append(target)
    return obs, len(obs) - 1, None, (xc, 0.0, bottom + height / 2)


def _bookshelf_small(rng):
    return _bookshelf(rng, 2, 2, 0.32, 0.28, 0.30, 0.02, 0.05)


def _bookshelf_tall(rng):
    return _bookshelf(rng, 1, 5, 0.50, 0.24, 0.30, 0.02, FLOOR_Z + 0.1)


def _bookshelf_thin(rng):
    return _bookshelf(rng, 3, 3, 0.22, 0.25, 0.22, 0.01, -0.05)


def _box(rng):
    top = 0.0
    obs = _table((0.6, 0.0), top, (0.6, 0.8))
    inner, wall, h = (0.30, 0.34), 0.01, 0.18
    cx, cy = 0.55, 0.0
    obs.append(box((inner[0] + 2 * wall, inner[1] + 2 * wall, wall), (cx, cy, top + wall / 2), name="box_bottom"))
    for s in (-1, 1):
        obs.append(box((wall, inner[1] + 2 * wall, h), (cx + s * (inner[0] / 2 + wall / 2), cy, top + h / 2), name="box_wall"))
        obs.append(box((inner[0], wall, h), (cx, cy + s * (inner[1] / 2 + wall / 2), top + h / 2), name="box_wall"))
    x, y = _jitter(rng, cx, cy)
    obs.append(_object(rng, x, y, top + wall, name="target"))
    return obs, len(obs) - 1, np.array([0.0, 0.0, -1.0]), (cx, cy, top)


def _cage(rng):
    """A cage of bars (radius 8 mm) on a table: posts at the corners, bars along the back and the
    sides, rails at the top and at half height on the back and the sides, a roof plate; the front
    is open between the posts below the top rail."""
    top = 0.05
    obs = _table((0.65, 0.0), top, (0.5, 0.7))
    cx, cy, w, d, h, r = 0.62, 0.0, 0.36, 0.30, 0.32, 0.008
    x0, x1, y0, y1 = cx - d / 2, cx + d / 2, cy - w / 2, cy + w / 2
    zc = top + h / 2
    for x in (x0, x1):
        for y in (y0, y1):
            obs.append(cylinder(r, h, (x, y, zc), name="cage_post"))
    for y in np.linspace(y0, y1, 5)[1:-1]:
        obs.append(cylinder(r, h, (x1, y, zc), name="cage_bar"))       # back bars
    for x in np.linspace(x0, x1, 4)[1:-1]:
        for y in (y0, y1):
            obs.append(cylinder(r, h, (x, y, zc), name="cage_bar"))    # side bars
    along_y = (math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4))   # the cylinder's axis turned onto y
    along_x = (0.0, math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4))   # ... onto x
    obs.append(cylinder(r, w, (x0, cy, top + h), along_y, name="cage_rail"))      # front: the top rail only
    for z in (top + h, top + 0.5 * h):
        obs.append(cylinder(r, w, (x1, cy, z), along_y, name="cage_rail"))
        for y in (y0, y1):
            obs.append(cylinder(r, d, (cx, y, z), along_x, name="cage_rail"))
    obs.append(box((d, w, 0.01), (cx, cy, top + h + 0.005), name="cage_roof"))
    x, y = _jitter(rng, cx - 0.02, cy)
    obs.append(_object(rng, x, y, top, name="target"))
    return obs, len(obs) - 1, None, (cx, cy, zc)


_BUILDERS = {"table_pick": _table_pick, "table_under_pick": _table_under_pick, "bookshelf_small": _bookshelf_small,
             "bookshelf_tall": _bookshelf_tall, "bookshelf_thin": _bookshelf_thin, "box": _box, "cage": _cage}


def draw_scene(family: str, rng: np.random.Generator) -> Scene:
    """One scene of ``family``: the furniture and objects, the whole turned by a yaw in ±SCENE_YAW
    about the vertical through its centre and moved by ±SCENE_SHIFT."""
    if family not in _BUILDERS:
        raise ValueError(f"unknown family {family!r}; known: {FAMILIES}")
    obs, target, approach, centre = _BUILDERS[family](rng)
    t = obs[target]
    if approach is None:                      # horizontal, from the robot's side of the scene
        approach = np.array([1.0, 0.0, 0.0])
        grasp = np.array(t.position)
    else:                                     # from above: the top of the object
        grasp = np.array(t.position) + np.array([0.0, 0.0, t.dims[-1] / 2 if t.kind == "box" else t.dims[1] / 2])
    yaw = rng.uniform(-SCENE_YAW, SCENE_YAW)
    shift = np.array([rng.uniform(-s, s) for s in SCENE_SHIFT])
    q = quat_from_yaw(yaw)
    moved = [o.moved(q, shift, centre) for o in obs]
    R = quat_to_matrix(q)
    c = np.asarray(centre, dtype=np.float64)
    return Scene(family, moved, target, R @ approach, R @ (grasp - c) + c + shift,
                 {"yaw": yaw, "shift": shift.tolist()})


# ---------------------------------------------------------------------------------------------
# IK: damped least squares on pytorch-kinematics, batched over random seeds
# ---------------------------------------------------------------------------------------------

class IK:
    """Damped least-squares IK of the tool point and approach axis (roll free) of a robot entry.

    Error e = [p* − p(q); z(q) × a] with p the tool point, z the tool link's z axis, a the wanted
    approach axis; rows J = [J_v; (I − z zᵀ) J_ω] (the roll about z is free); step
    Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e, clipped to 0.2 rad, q clamped into the joint limits.
    """

    def __init__(self, entry: RobotEntry, lower, upper, damping: float = 0.05):
        import pytorch_kinematics as pk
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            chain = pk.build_serial_chain_from_urdf(Path(entry.urdf()).read_bytes(), entry.tcp_link)
        names = chain.get_joint_parameter_names()
        if tuple(names) != tuple(entry.joints):
            raise ValueError(f"the chain to {entry.tcp_link} has joints {names}, the entry plans {entry.joints}")
        self.chain = chain.to(dtype=torch.float64)
        self.offset = torch.tensor([[0.0, 0.0, entry.tcp_offset]], dtype=torch.float64)
        self.lower = torch.as_tensor(np.where(np.isfinite(lower), lower, -math.pi), dtype=torch.float64)
        self.upper = torch.as_tensor(np.where(np.isfinite(upper), upper, math.pi), dtype=torch.float64)
        self.damping = damping

    def tool(self, q: torch.Tensor):
        """(p (B, 3) tool point, z (B, 3) approach axis) at q (B, n)."""
        T = self.chain.forward_kinematics(q).get_matrix()
        return T[:, :3, 3] + T[:, :3, 2] * self.offset[0, 2], T[:, :3, 2]

    def solve(self, q0: torch.Tensor, target, approach, iterations: int = 80, tol=(1e-4, 1e-3)):
        """q0 (B, n) seeds → (q (B, n), position error (B,) m, axis error (B,) rad)."""
        q = q0.clone()
        p_star = torch.as_tensor(target, dtype=torch.float64)
        a = torch.as_tensor(approach, dtype=torch.float64)
        eye = torch.eye(6, dtype=q.dtype)
        for _ in range(iterations):
            J, T = self.chain.jacobian(q, locations=self.offset.expand(len(q), 3), ret_eef_pose=True)   # (B, 6, n)
            T = T.get_matrix() if hasattr(T, "get_matrix") else T
            p, z = T[:, :3, 3], T[:, :3, 2]          # T is the pose of the tool point
            e = torch.cat([p_star - p, torch.linalg.cross(z, a.expand_as(z))], -1)     # (B, 6)
            if bool((e[:, :3].norm(dim=-1) < tol[0]).all() and (e[:, 3:].norm(dim=-1) < tol[1]).all()):
                break
            P = eye[:3, :3] - z[:, :, None] * z[:, None, :]
            J = torch.cat([J[:, :3], P @ J[:, 3:]], 1)
            A = J @ J.transpose(1, 2) + self.damping ** 2 * eye
            dq = (J.transpose(1, 2) @ torch.linalg.solve(A, e[..., None]))[..., 0]
            scale = (0.2 / dq.abs().amax(-1, keepdim=True).clamp_min(1e-12)).clamp(max=1.0)
            q = torch.minimum(torch.maximum(q + scale * dq, self.lower), self.upper)
        p, z = self.tool(q)
        ang = torch.arccos(torch.clamp((z * a).sum(-1), -1.0, 1.0))
        return q, (p - p_star).norm(dim=-1), ang


# ---------------------------------------------------------------------------------------------
# problems
# ---------------------------------------------------------------------------------------------

def target_region(scene: Scene, standoff_range=(-0.03, 0.12)) -> dict:
    """The oriented box the goal's tool point must lie in: its x axis along the approach; from
    ``standoff_range`` before the grasp point (negative: past it) and ±1 cm across."""
    a = scene.approach / np.linalg.norm(scene.approach)
    lo, hi = standoff_range
    center = scene.grasp_point - a * (lo + hi) / 2
    ref = np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(ref, a)
    y /= np.linalg.norm(y)
    R = np.stack([a, y, np.cross(a, y)], 1)
    return {"center": center.tolist(), "axes": R.T.tolist(), "half_extents": [(hi - lo) / 2, 0.01, 0.01]}


def in_region(point, region) -> bool:
    """Whether a point (3,) lies in a :func:`target_region` box."""
    d = np.asarray(region["axes"]) @ (np.asarray(point) - np.asarray(region["center"]))
    return bool(np.all(np.abs(d) <= np.asarray(region["half_extents"]) + 1e-9))


def surface_offset(obstacle: Obstacle, approach) -> float:
    """Distance from the obstacle's centre to its surface along −approach (boxes: their support
    along a horizontal or vertical approach; cylinders: the radius, or half the length from above)."""
    a = np.asarray(approach) / np.linalg.norm(approach)
    if obstacle.kind == "cylinder":
        return obstacle.dims[1] / 2 if abs(a[2]) > 0.9 else obstacle.dims[0]
    if obstacle.kind == "sphere":
        return obstacle.dims[0]
    local = obstacle.rotation.T @ a
    t = min(s / 2 / abs(c) for s, c in zip(obstacle.dims, local) if abs(c) > 1e-9)
    return float(t)


def find_goal(entry: RobotEntry, judge: MeshJudge, ik: IK, scene: Scene, rng: np.random.Generator,
              seeds: int = 32, adjust: int = 6):
    """A goal configuration for ``scene`` or None: IK from ``seeds`` random seeds to the tool point
    at a stand-off before the target along the approach, then the stand-off adjusted until the
    hand is GOAL_CLEARANCE from the scene and its checked links GOAL_SELF_CLEARANCE from each
    other; returns (q (n,), clearance m, tool point (3,))."""
    a = scene.approach / np.linalg.norm(scene.approach)
    grasp_surface = scene.grasp_point
    t = scene.obstacles[scene.target]
    # for a top approach the grasp point is already on the top face
    reach = 0.0 if a[2] < -0.9 else surface_offset(t, a)
    lo, hi = GOAL_CLEARANCE
    q0 = torch.as_tensor(rng.uniform(ik.lower.numpy(), ik.upper.numpy(), size=(seeds, judge.dof)))
    q0[0] = torch.as_tensor(entry.ready)
    standoff = reach + 0.012
    q, perr, aerr = ik.solve(q0, grasp_surface - a * standoff, a)
    ready = np.asarray(entry.ready)
    order = np.argsort(np.abs(q.numpy() - ready).sum(1))
    tried = 0
    for k in order:
        if perr[k] > 1e-3 or aerr[k] > 0.02:
            continue
        tried += 1
        if tried > 6:
            break
        qk, s = q[k:k + 1], standoff
        for _ in range(adjust):
            v = judge.check(qk[0].numpy())
            if not v.self_clear or v.min_self_distance < GOAL_SELF_CLEARANCE or v.limit_violation > 0:
                break
            d = v.min_env_distance
            if v.env_clear and lo <= d <= hi:
                p = judge.link_pose(qk[0].numpy(), entry.tcp_link)
                tool = p[:3, 3] + p[:3, 2] * entry.tcp_offset
                return qk[0].numpy(), d, tool
            s = s + (0.0065 - (d if v.env_clear else -0.01))
            qk, pe, ae = ik.solve(qk, grasp_surface - a * s, a, iterations=20)
            if pe[0] > 1e-3 or ae[0] > 0.02:
                break
    return None


def generate(robot: str, family: str, count: int, seed: int, max_tries: int = 20, log=None) -> list:
    """``count`` problems of ``family`` for ``robot`` (a key of :data:`ROBOTS`), drawn from ``seed``.

    Problem i uses the generator ``numpy.random.default_rng([seed, family index, i, try])``, so a
    problem does not depend on how many were drawn before it. A scene whose start (the robot's ready
    configuration) is not clear, or for which no goal is found, is redrawn (up to ``max_tries``)."""
    entry = ROBOTS[robot]
    judge = make_judge(entry)
    ik = IK(entry, judge.lower, judge.upper)
    fam = FAMILIES.index(family)
    out = []
    for i in range(count):
        for attempt in range(max_tries):
            rng = np.random.default_rng([seed, fam, i, attempt])
            scene = draw_scene(family, rng)
            judge.set_scene(scene.obstacles)
            start = judge.check(np.asarray(entry.ready))
            if not start.ok:
                continue
            goal = find_goal(entry, judge, ik, scene, rng)
            if goal is None:
                continue
            q, clearance, tool = goal
            out.append({"format_version": FORMAT_VERSION, "robot": robot, "family": family, "index": i,
                        "seed": seed, "attempt": attempt, "obstacles": [o.to_dict() for o in scene.obstacles],
                        "target": scene.target, "approach": scene.approach.tolist(),
                        "grasp_point": scene.grasp_point.tolist(), "target_region": target_region(scene),
                        "start": list(entry.ready), "goal": q.tolist(), "goal_clearance": clearance,
                        "start_clearance": start.min_env_distance, "goal_tool_point": tool.tolist(),
                        "scene": scene.extras})
            break
        else:
            if log:
                log(f"  {robot}/{family} problem {i}: no valid scene+goal in {max_tries} tries; skipped")
    return out


# ---------------------------------------------------------------------------------------------
# MoveIt form: a planning scene and a motion plan request per problem (as MotionBenchMaker ships)
# ---------------------------------------------------------------------------------------------

def _pose_msg(position, quaternion) -> dict:
    x, y, z = (float(v) for v in position)
    qx, qy, qz, qw = (float(v) for v in quaternion)
    return {"position": {"x": x, "y": y, "z": z}, "orientation": {"x": qx, "y": qy, "z": qz, "w": qw}}


def moveit_scene(problem: dict, frame_id: str = "world") -> dict:
    """The problem's obstacles as a ``moveit_msgs/PlanningScene`` mapping (one collision object per
    obstacle, in ``frame_id``, the robot's base frame): SolidPrimitive BOX ``[x, y, z]``, CYLINDER
    ``[height, radius]`` (its axis along the pose's z, as the benchmark's cylinders), SPHERE
    ``[radius]``."""
    objects = []
    for i, o in enumerate(problem["obstacles"]):
        kind = o["type"]
        dims = o["size"] if kind == "box" else [o["length"], o["radius"]] if kind == "cylinder" else [o["radius"]]
        objects.append({"id": o.get("name") or f"{kind}_{i}", "header": {"frame_id": frame_id},
                        "pose": _pose_msg(o["position"], o["quaternion"]),
                        "primitives": [{"type": kind, "dimensions": [float(d) for d in dims]}],
                        "primitive_poses": [_pose_msg((0, 0, 0), (0, 0, 0, 1))], "operation": "add"})
    # object ids must be unique: number repeated names
    seen: dict = {}
    for ob in objects:
        n = seen.get(ob["id"], 0)
        seen[ob["id"]] = n + 1
        if n:
            ob["id"] = f"{ob['id']}_{n}"
    return {"name": f"{problem['robot']}_{problem['family']}_{problem['index']}", "is_diff": False,
            "world": {"collision_objects": objects}}


def moveit_request(problem: dict, group: str | None = None) -> dict:
    """The problem's start and goal as a ``moveit_msgs/MotionPlanRequest`` mapping: the start state
    names the planning joints and the entry's locked ones, the goal is one joint constraint per
    planning joint (tolerance 1e-3 rad, MotionBenchMaker's)."""
    entry = ROBOTS[problem["robot"]]
    names = list(entry.joints) + list(entry.locked)
    positions = [float(v) for v in problem["start"]] + [float(v) for v in entry.locked.values()]
    goal = [{"joint_name": j, "position": float(v), "tolerance_above": 1e-3, "tolerance_below": 1e-3, "weight": 1.0}
            for j, v in zip(entry.joints, problem["goal"])]
    return {"group_name": group or problem["robot"], "allowed_planning_time": 5.0, "num_planning_attempts": 1,
            "start_state": {"joint_state": {"name": names, "position": positions}, "is_diff": False},
            "goal_constraints": [{"name": "", "joint_constraints": goal}]}
