"""Write the shipped Franka Panda and UR5: URDFs from the published kinematic parameters, collision
primitives and collision spheres from example-robot-data's collision geometry.

    python scripts/build_shipped_arms.py        # writes robots/panda/{panda.urdf, spheres.yaml}
                                                #        robots/ur5/{ur5.urdf, spheres.yaml}

Then run ``python scripts/compute_skipped_pairs.py`` for the SRDFs.

Kinematics.  Both tables are written in one form: the URDF joint i has as origin
``Rx(alpha_{i-1}) Tx(a_{i-1}) Tz(d_i)`` (modified DH), i.e. ``xyz = (a_{i-1}, -d_i sin alpha_{i-1},
d_i cos alpha_{i-1})``, ``rpy = (alpha_{i-1}, 0, 0)``, and turns about its own z.  For the Panda this
is Franka's published modified-DH table.  For the UR5 the published (standard) DH rows
``Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`` regroup into the same form, with the link frame on the
joint axis at height d_i (the convention of Universal Robots' current ROS description);
``base_link`` is the ROS base (x towards the cable side is -x of the controller's base: base_link
= controller base rotated by pi about z).

Geometry, from example-robot-data (a test dependency, not needed at run time): the collision
elements of each reference link are expressed in our link frame by the constant transform
``T_ours(q)^-1 T_ref(q)`` (computed at q = 0, checked constant at random q).  For each link:
* the URDF collision element is one convex primitive holding every vertex of the reference
  geometry, hence its solid: the smallest of a capsule (cylinder + end spheres), the oriented
  bounding box and the minimum bounding cylinder (1.3x to 2.4x the reference volume);
* the collision spheres are fitted with :func:`torch_gvimp.robots.spheres.fit_spheres`
  (every surface point within ``TOLERANCE`` of their union, exactly; the test checks it on
  samples), and each link's tolerance is written to ``coverage.yaml``, which ``tg.robots.load``
  passes as the robot's ``coverage`` (the own check asks each sphere at least that clearance).
"""

from __future__ import annotations

import math
import sys
import sysconfig
from pathlib import Path

import numpy as np
import trimesh
import yaml
import yourdfpy

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from torch_gvimp.robots import spheres as sph  # noqa: E402

ROOT = Path(__file__).resolve().parents[1] / "robots"
ERD = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data"
TOLERANCE = 0.01          # m: surface points may lie this far outside the sphere union
TOLERANCE_HAND = 0.005    # m: the same for the Panda's hand and fingers (2 cm wide parts)
HAND_LINKS = ("panda_hand", "panda_leftfinger", "panda_rightfinger")
#: links fitted with no tolerance at all: the UR5's wrists, which the tight forearm tube meets
#: (with 1 cm, plans clear on spheres touched the forearm on the meshes by up to 1 cm)
EXACT_LINKS = ("wrist_1_link", "wrist_2_link", "wrist_3_link")
MAX_SPHERES = 7           # per link
MIN_IMPROVEMENT = 0.02    # fit_spheres: relative volume decrease that buys one more sphere
PI = math.pi
#: The UR5's two tubes, measured on example-robot-data's meshes (in our link frames): the fitted
#: spheres there bulged 1.5-2.2 cm past the tube, enough for the base and the upper arm (1.6 cm apart
#: in the median configuration) to overlap on spheres in a quarter of all configurations. Each
#: tube's fitted spheres (x in `replace`) give way to `count` spheres on its axis from x0 to x1,
#: of radius sqrt(rho^2 + (s/2)^2) for spacing s, so that they cover the tube whole and bulge only
#: 4-5 mm, plus the `extra` spheres bridging to the joint housings.
UR5_TUBES = {
    "upper_arm_link": dict(replace=(-0.40, -0.03), x0=-0.06, x1=-0.34, count=8, axis=(0.0, 0.1355), rho=0.05,
                           extra=[(-0.375, 0.0, 0.1355, 0.058)]),
    "forearm_link": dict(replace=(-0.37, -0.08), x0=-0.08, x1=-0.35, count=8, axis=(0.0, 0.0165), rho=0.038,
                         extra=[]),
}


def tube_spheres(fitted: np.ndarray, replace, x0, x1, count, axis, rho, extra) -> np.ndarray:
    """``fitted`` (k, 4) with the spheres whose centre x lies in ``replace`` exchanged for ``count``
    spheres covering a tube of radius ``rho`` along x (its axis at y, z = ``axis``) from x0 to x1."""
    lo, hi = replace
    keep = [row for row in fitted if not lo <= row[0] <= hi]
    r = math.hypot(rho, abs(x1 - x0) / (count - 1) / 2)
    tube = [(float(x), axis[0], axis[1], r) for x in np.linspace(x0, x1, count)]
    return np.asarray(keep + tube + list(extra), dtype=np.float64)

# ------------------------------------------------------------------------------ kinematic tables
# Franka Emika Panda, modified DH (Craig): (a_{i-1}, d_i, alpha_{i-1}) per joint, then the flange.
PANDA_MDH = [
    (0.0, 0.333, 0.0),
    (0.0, 0.0, -PI / 2),
    (0.0, 0.316, PI / 2),
    (0.0825, 0.0, PI / 2),
    (-0.0825, 0.384, -PI / 2),
    (0.0, 0.0, PI / 2),
    (0.088, 0.0, PI / 2),
]
PANDA_FLANGE = (0.0, 0.107, 0.0)
# Franka datasheet joint limits (rad), velocity (rad/s) and torque (N m).
PANDA_LIMITS = [(-2.8973, 2.8973), (-1.7628, 1.7628), (-2.8973, 2.8973), (-3.0718, -0.0698),
                (-2.8973, 2.8973), (-0.0175, 3.7525), (-2.8973, 2.8973)]
PANDA_VELOCITY = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
PANDA_EFFORT = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
PANDA_HAND_YAW = -PI / 4      # hand frame = flange rotated about z
PANDA_FINGER_Z = 0.0584       # finger joints above the hand frame
PANDA_TCP_Z = 0.1034          # tool centre point above the hand frame
PANDA_FINGER_TRAVEL = 0.04    # each finger: prismatic 0 .. 0.04 m

# UR5 standard DH: d_i, a_i, alpha_i (i = 1..6).
UR5_D = [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823]
UR5_A = [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0]
UR5_ALPHA = [PI / 2, 0.0, 0.0, PI / 2, -PI / 2, 0.0]
UR5_JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
              "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
UR5_LINKS = ["base_link", "shoulder_link", "upper_arm_link", "forearm_link",
             "wrist_1_link", "wrist_2_link", "wrist_3_link"]
# ±2π on every joint (the controller's range) but ±π on the elbow, as in Universal Robots' ROS
# description: beyond it the forearm folds into the upper arm.
UR5_LIMITS = [(-2 * PI, 2 * PI)] * 2 + [(-PI, PI)] + [(-2 * PI, 2 * PI)] * 3
UR5_VELOCITY = [3.15, 3.15, 3.15, 3.2, 3.2, 3.2]
UR5_EFFORT = [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]


def mdh_origin(a_prev: float, d: float, alpha_prev: float) -> tuple[tuple, tuple]:
    """URDF origin (xyz, rpy) of Rx(alpha_{i-1}) Tx(a_{i-1}) Tz(d_i)."""
    xyz = (a_prev, -d * math.sin(alpha_prev), d * math.cos(alpha_prev))
    return tuple(0.0 if abs(v) < 1e-15 else v for v in xyz), (alpha_prev, 0.0, 0.0)


# ------------------------------------------------------------------------------ URDF text
def _num(v: float) -> str:
    v = float(v)
    return str(int(v)) if v.is_integer() else repr(v)


def _origin(xyz, rpy) -> str:
    return f'<origin xyz="{" ".join(_num(v) for v in xyz)}" rpy="{" ".join(_num(v) for v in rpy)}"/>'


def _elements_xml(elements, indent="    ") -> str:
    """<visual> and <collision> for each (geometry xml, xyz, rpy) element."""
    out = []
    for tag in ("visual", "collision"):
        for geom, xyz, rpy in elements:
            xyz = tuple(round(float(v), 4) for v in xyz)
            rpy = tuple(round(float(v), 6) for v in rpy)
            out.append(f"{indent}<{tag}>{_origin(xyz, rpy)}<geometry>{geom}</geometry></{tag}>")
    return "\n".join(out)


def _rpy(M: np.ndarray) -> tuple[float, float, float]:
    """URDF rpy (fixed x, y, z) of a rotation matrix (3x3 or 4x4)."""
    H = np.eye(4)
    H[:3, :3] = np.asarray(M)[:3, :3]
    return tuple(trimesh.transformations.euler_from_matrix(H, axes="sxyz"))


def _rpy_z_to(u: np.ndarray) -> tuple[float, float, float]:
    """URDF rpy of a rotation taking z to the unit vector u."""
    z = np.array([0.0, 0.0, 1.0])
    v, c = np.cross(z, u), float(z @ u)
    if np.linalg.norm(v) < 1e-12:
        R = np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
        R = np.eye(3) + K + K @ K / (1 + c)
    return _rpy(R)


def _joint(name, jtype, parent, child, xyz, rpy, limit=None, axis=(0, 0, 1), mimic=None) -> str:
    lines = [f'  <joint name="{name}" type="{jtype}">', f'    <parent link="{parent}"/>',
             f'    <child link="{child}"/>', f"    {_origin(xyz, rpy)}"]
    if jtype != "fixed":
        lines.append(f'    <axis xyz="{" ".join(_num(v) for v in axis)}"/>')
        lo, hi, effort, velocity = limit
        lines.append(f'    <limit lower="{_num(lo)}" upper="{_num(hi)}" effort="{_num(effort)}" '
                     f'velocity="{_num(velocity)}"/>')
    if mimic:
        lines.append(f'    <mimic joint="{mimic}" multiplier="1" offset="0"/>')
    lines.append("  </joint>")
    return "\n".join(lines)


def _link(name, elements=None) -> str:
    if not elements:
        return f'  <link name="{name}"/>'
    return f'  <link name="{name}">\n{_elements_xml(elements)}\n  </link>'


# ------------------------------------------------------------------------------ the two arms
def panda_urdf(geometry: dict) -> str:
    parts = []
    links = [f"panda_link{i}" for i in range(9)]
    parts.append(_link("panda_link0", geometry.get("panda_link0")))
    for i, (a, d, alpha) in enumerate(PANDA_MDH):
        xyz, rpy = mdh_origin(a, d, alpha)
        lo, hi = PANDA_LIMITS[i]
        parts.append(_link(links[i + 1], geometry.get(links[i + 1])))
        parts.append(_joint(f"panda_joint{i + 1}", "revolute", links[i], links[i + 1], xyz, rpy,
                            (lo, hi, PANDA_EFFORT[i], PANDA_VELOCITY[i])))
    xyz, rpy = mdh_origin(*PANDA_FLANGE)
    parts.append(_link("panda_link8"))
    parts.append(_joint("panda_joint8", "fixed", "panda_link7", "panda_link8", xyz, rpy))
    parts.append(_link("panda_hand", geometry.get("panda_hand")))
    parts.append(_joint("panda_hand_joint", "fixed", "panda_link8", "panda_hand", (0, 0, 0),
                        (0, 0, PANDA_HAND_YAW)))
    parts.append(_link("panda_hand_tcp"))
    parts.append(_joint("panda_hand_tcp_joint", "fixed", "panda_hand", "panda_hand_tcp",
                        (0, 0, PANDA_TCP_Z), (0, 0, 0)))
    finger_limit = (0.0, PANDA_FINGER_TRAVEL, 100.0, 0.2)
    for side, name, axis in (("left", "panda_finger_joint1", (0, 1, 0)), ("right", "panda_finger_joint2", (0, -1, 0))):
        parts.append(_link(f"panda_{side}finger", geometry.get(f"panda_{side}finger")))
        parts.append(_joint(name, "prismatic", "panda_hand", f"panda_{side}finger", (0, 0, PANDA_FINGER_Z),
                            (0, 0, 0), finger_limit, axis=axis,
                            mimic="panda_finger_joint1" if side == "right" else None))
    header = f"""<?xml version="1.0"?>
<!--
  Franka Emika Panda, written from Franka's published modified-DH table (scripts/build_shipped_arms.py):
    joint i: origin Rx(alpha_(i-1)) Tx(a_(i-1)) Tz(d_i), rotation about its z;
    a     = [0, 0, 0, 0.0825, -0.0825, 0, 0.088],  d = [0.333, 0, 0.316, 0, 0.384, 0, 0]
    alpha = [0, -pi/2, pi/2, pi/2, -pi/2, pi/2, pi/2];  flange panda_link8 at d = 0.107 above panda_link7.
  panda_hand = flange rotated -pi/4 about z; panda_hand_tcp 0.1034 above it; two prismatic fingers
  0.0584 above it, 0 .. 0.04 m each along +-y of the hand, finger 2 mimicking finger 1.
  Joint limits, velocities and torques: Franka's datasheet.  Link frames, names and joint zeros are
  those of Franka's own description (franka_description, example-robot-data).
  Collision/visual: one box, cylinder or capsule (cylinder + end spheres) per link that
  holds the link's collision geometry in example-robot-data.  Collision spheres for planning: spheres.yaml.
-->
<robot name="panda">
"""
    return header + "\n".join(parts) + "\n</robot>\n"


def ur5_urdf(geometry: dict) -> str:
    parts = [_link("base_link", geometry.get("base_link")), _link("base")]
    parts.append(_joint("base_link-base_fixed_joint", "fixed", "base_link", "base", (0, 0, 0), (0, 0, PI)))
    a_prev, alpha_prev = [0.0] + UR5_A[:-1], [0.0] + UR5_ALPHA[:-1]
    for i in range(6):
        xyz, rpy = mdh_origin(a_prev[i], UR5_D[i], alpha_prev[i])
        if i == 0:
            rpy = (0.0, 0.0, PI)   # the DH base is base_link rotated by pi about z
        lo, hi = UR5_LIMITS[i]
        parts.append(_link(UR5_LINKS[i + 1], geometry.get(UR5_LINKS[i + 1])))
        parts.append(_joint(UR5_JOINTS[i], "revolute", UR5_LINKS[i], UR5_LINKS[i + 1], xyz, rpy,
                            (lo, hi, UR5_EFFORT[i], UR5_VELOCITY[i])))
    # a_6 = alpha_6 = 0: the DH frame 6 (the controller's tool flange, ROS tool0) is wrist_3_link.
    parts.append(_link("flange"))
    parts.append(_joint("wrist_3-flange", "fixed", "wrist_3_link", "flange", (0, 0, 0), (0, -PI / 2, -PI / 2)))
    parts.append(_link("tool0"))
    parts.append(_joint("flange-tool0", "fixed", "flange", "tool0", (0, 0, 0), (PI / 2, 0, PI / 2)))
    header = f"""<?xml version="1.0"?>
<!--
  Universal Robots UR5 (CB series), written from the published DH parameters
  (scripts/build_shipped_arms.py):  T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)
    d     = [0.089159, 0, 0, 0.10915, 0.09465, 0.0823]
    a     = [0, -0.425, -0.39225, 0, 0, 0]
    alpha = [pi/2, 0, 0, pi/2, -pi/2, 0]
  regrouped per joint as origin Rx(alpha_(i-1)) Tx(a_(i-1)) Tz(d_i), rotation about its z: each link
  frame sits on its joint axis at height d_i (Universal Robots' current ROS convention).
  base_link is the ROS base (REP-103); "base" = base_link rotated by pi about z is the controller's
  base (DH frame 0); tool0 = wrist_3_link is the controller's tool flange (DH frame 6); "flange" is
  tool0 with x out of the flange (ROS-Industrial).  No gripper.
  Limits: +-2 pi on every joint, +-pi on the elbow (Universal Robots' ROS description).
  Collision/visual: one box, cylinder or capsule (cylinder + end spheres) per link that
  holds the link's collision mesh in example-robot-data; the base plate is a cylinder and the box
  of its cable stub, checked exactly against the other links (tg.robots.load("ur5") passes
  exact_links=["base_link"]).  Collision spheres for planning: spheres.yaml.
-->
<robot name="ur5">
"""
    return header + "\n".join(parts) + "\n</robot>\n"


# ------------------------------------------------------------------------------ reference geometry
REFERENCES = {
    "panda": (ERD / "robots/panda_description/urdf/panda.urdf",
              [f"panda_link{i}" for i in range(8)] + ["panda_hand", "panda_leftfinger", "panda_rightfinger"]),
    "ur5": (ERD / "robots/ur_description/urdf/ur5_robot.urdf", UR5_LINKS),
}


def load_reference(urdf: Path) -> yourdfpy.URDF:
    return yourdfpy.URDF.load(str(urdf), build_scene_graph=True, load_meshes=False,
                              build_collision_scene_graph=False, load_collision_meshes=False)


def reference_parts(ref: yourdfpy.URDF, link: str) -> list[sph.GeometryPart]:
    """The reference link's collision elements, in the reference link frame."""
    parts = []
    for col in ref.link_map[link].collisions:
        g, origin = col.geometry, col.origin
        if g.box is not None:
            parts.append(sph.box_part(g.box.size, origin))
        elif g.mesh is not None:
            file = ERD / g.mesh.filename.removeprefix("package://example-robot-data/")
            parts.append(sph.mesh_part(trimesh.load(str(file), force="mesh"), origin, g.mesh.scale))
        else:
            raise ValueError(f"{link}: unexpected collision element")
    return parts


def frame_offsets(ours: yourdfpy.URDF, ref: yourdfpy.URDF, links, base: str) -> dict[str, np.ndarray]:
    """link -> the constant T_ours(q)^-1 T_ref(q) (4x4), checked at random q."""
    names = ours.actuated_joint_names
    assert names == ref.actuated_joint_names[: len(names)]
    rng = np.random.default_rng(0)
    out = {}
    n = len(ref.actuated_joint_names)
    for k, q in enumerate([np.zeros(n)] + [rng.uniform(-2, 2, n) for _ in range(3)]):
        ref.update_cfg(q)
        ours.update_cfg(q[: len(names)])
        for link in links:
            C = np.linalg.inv(ours.get_transform(link, base)) @ ref.get_transform(link, base)
            if k == 0:
                out[link] = C
            elif not np.allclose(C, out[link], atol=1e-9):
                raise AssertionError(f"{link}: our frame and the reference frame are not rigidly attached")
    return out


PAD = 1.5e-4   # m added to every half-size and radius: the URDF rounds positions to 0.1 mm


def hull_of_parts(parts: list[sph.GeometryPart]) -> tuple[str, float, list[tuple]]:
    """The smallest (by volume) of three convex primitives holding every vertex of ``parts``, hence
    (convexity) their solids: a capsule (cylinder + two end spheres) along the principal direction,
    the oriented bounding box, the minimum-volume bounding cylinder.

    Returns:
        (kind, volume, URDF elements [(geometry xml, xyz, rpy), ...]).
    """
    mesh = trimesh.util.concatenate([p.mesh for p in parts])
    points = np.asarray(mesh.vertices)
    # The capsule axis: principal direction of the surface subdivided to 2 cm triangles (the
    # reference meshes are coarse hulls whose vertices crowd at the ends).
    dense = np.concatenate([trimesh.remesh.subdivide_to_size(p.mesh.vertices, p.mesh.faces, 0.02)[0]
                            for p in parts])
    a, b, r = capsule_of(dense)
    r += PAD
    length = float(np.linalg.norm(b - a))
    capsule = [(f'<sphere radius="{_num(round(r, 4))}"/>', p, (0.0, 0.0, 0.0)) for p in (a, b)]
    if length > 1e-9:
        capsule.insert(0, (f'<cylinder radius="{_num(round(r, 4))}" length="{_num(round(length, 4))}"/>',
                           (a + b) / 2, _rpy_z_to((b - a) / length)))
    candidates = [("capsule", math.pi * r * r * length + 4.0 / 3.0 * math.pi * r ** 3, capsule)]

    to_box, extents = trimesh.bounds.oriented_bounds(points)
    extents = np.asarray(extents) + 2 * PAD
    box = np.linalg.inv(to_box)
    size = " ".join(_num(round(float(e), 4)) for e in extents)
    candidates.append(("box", float(np.prod(extents)), [(f'<box size="{size}"/>', box[:3, 3], _rpy(box))]))

    cyl = trimesh.bounds.minimum_cylinder(points)
    cr, ch = cyl["radius"] + PAD, cyl["height"] + 2 * PAD
    candidates.append(("cylinder", math.pi * cr * cr * ch,
                       [(f'<cylinder radius="{_num(round(cr, 4))}" length="{_num(round(ch, 4))}"/>',
                         cyl["transform"][:3, 3], _rpy(cyl["transform"]))]))
    return min(candidates, key=lambda c: c[1])


#: The UR5's base plate is checked exactly against the other links (``exact_links``): a cylinder about
#: the base z axis holding every vertex within this distance of the axis, plus the bounding box of
#: the others (the cable stub). Spheres cover the 2.4 cm thick plate badly: they reached 2.6 cm above
#: it and 3 cm past its rim, into the upper arm's tube (1 cm away on the meshes).
UR5_PLATE_RADIUS = 0.075


def plate_of(parts: list[sph.GeometryPart], cut: float = UR5_PLATE_RADIUS) -> tuple[str, float, list[tuple]]:
    """A z-axis cylinder through the link origin holding every vertex within ``cut`` of the axis,
    and the axis-aligned box of the stub beyond it (those vertices, and the vertices of their angular
    span within 10 % of the rim) and of the stub's radial projections 10 % inside the cylinder (so
    that the two overlap); (kind, volume, URDF elements) as :func:`hull_of_parts`."""
    v = np.concatenate([np.asarray(p.mesh.vertices) for p in parts])
    rho = np.hypot(v[:, 0], v[:, 1])
    disc, stub = v[rho <= cut], v[rho > cut]
    r = float(np.hypot(disc[:, 0], disc[:, 1]).max()) + PAD
    z0, z1 = float(disc[:, 2].min()) - PAD, float(disc[:, 2].max()) + PAD
    out = [(f'<cylinder radius="{_num(round(r, 4))}" length="{_num(round(z1 - z0, 4))}"/>',
            (0.0, 0.0, 0.5 * (z0 + z1)), (0.0, 0.0, 0.0))]
    volume = math.pi * r * r * (z1 - z0)
    if len(stub):
        # the stub: the vertices beyond the cut and those of its angular span near the rim (where it
        # meets the plate), with their radial projections inside the cylinder: the box reaches into it
        ang = np.arctan2(v[:, 1], v[:, 0])
        a = np.arctan2(stub[:, 1], stub[:, 0])
        mid = np.arctan2(np.sin(a).mean(), np.cos(a).mean())
        off = np.abs(np.angle(np.exp(1j * (ang - mid))))
        span = np.abs(np.angle(np.exp(1j * (a - mid)))).max()
        stub = v[(rho > cut) | ((off <= span) & (rho > 0.9 * cut))]
        inner = stub.copy()
        inner[:, :2] *= (0.9 * r / np.hypot(stub[:, 0], stub[:, 1]))[:, None]
        both = np.concatenate([stub, inner])
        lo, hi = both.min(0) - PAD, both.max(0) + PAD
        size = hi - lo
        out.append((f'<box size="{" ".join(_num(round(float(x), 4)) for x in size)}"/>', 0.5 * (lo + hi), (0.0, 0.0, 0.0)))
        volume += float(np.prod(size))
    return "cylinder and box", volume, out


def _segment_distance(points, a, b):
    ab = b - a
    s = np.clip(((points - a) @ ab) / max(ab @ ab, 1e-18), 0.0, 1.0)
    return np.linalg.norm(points - (a + s[:, None] * ab), axis=1)


def capsule_of(points: np.ndarray):
    """A small capsule (a, b, r) holding all points: axis along their principal direction."""
    c = points.mean(0)
    axis = np.linalg.svd(points - c, full_matrices=False)[2][0]
    t = (points - c) @ axis
    r_perp = np.linalg.norm((points - c) - t[:, None] * axis, axis=1).max()
    best = None
    for shrink in np.linspace(0.0, 1.0, 81):
        lo, hi = t.min() + shrink * r_perp, t.max() - shrink * r_perp
        if hi < lo:
            lo = hi = (t.min() + t.max()) / 2
        a, b = c + lo * axis, c + hi * axis
        r = _segment_distance(points, a, b).max()
        vol = math.pi * r * r * np.linalg.norm(b - a) + 4.0 / 3.0 * math.pi * r ** 3
        if best is None or vol < best[0]:
            best = (vol, a, b, r)
    return best[1], best[2], best[3]


def link_tolerance(link: str) -> float:
    """How far (m) the link's reference surface may lie outside its fitted spheres."""
    return float(TOLERANCE_HAND if link in HAND_LINKS else 0.0 if link in EXACT_LINKS else TOLERANCE)


def build(name: str) -> None:
    ref_path, links = REFERENCES[name]
    ref = load_reference(ref_path)
    write = panda_urdf if name == "panda" else ur5_urdf
    folder = ROOT / name
    folder.mkdir(parents=True, exist_ok=True)
    bare = folder / f"{name}.urdf"
    bare.write_text(write({}))
    ours = load_reference(bare)
    base = "panda_link0" if name == "panda" else "base_link"
    offsets = frame_offsets(ours, ref, links, base)
    geometry, spheres = {}, {}
    for link in links:
        parts = [sph.GeometryPart(mesh=p.mesh.copy().apply_transform(offsets[link]), error=p.error)
                 for p in reference_parts(ref, link)]
        if name == "ur5" and link == "base_link":
            kind, volume, geometry[link] = plate_of(parts)
        else:
            kind, volume, geometry[link] = hull_of_parts(parts)
        if link == "panda_rightfinger":   # the right finger is the left one turned by pi about z
            left = spheres["panda_leftfinger"]
            spheres[link] = np.column_stack([-left[:, 0], -left[:, 1], left[:, 2], left[:, 3]])
        else:
            spheres[link] = sph.fit_spheres(parts, tolerance=link_tolerance(link), max_spheres=MAX_SPHERES,
                                            min_improvement=MIN_IMPROVEMENT)
            if name == "ur5" and link in UR5_TUBES:
                spheres[link] = tube_spheres(spheres[link], **UR5_TUBES[link])
        solid = sum(p.mesh.volume for p in parts)
        print(f"{name} {link}: {len(spheres[link])} spheres; collision {kind}, {volume / solid:.2f} x the volume")
    bare.write_text(write(geometry))
    cover = {link: link_tolerance(link) for link in spheres}
    (folder / "coverage.yaml").write_text(
        f"# How far (m) each link's collision surface (example-robot-data's meshes) may lie outside its\n"
        f"# spheres in spheres.yaml: fit_spheres' tolerance (scripts/build_shipped_arms.py). The own check\n"
        f"# asks each sphere this clearance at least (torch_gvimp.defaults.sphere_margins).\n"
        + yaml.safe_dump(cover, sort_keys=False))
    total = sum(len(v) for v in spheres.values())
    sph.save_spheres(
        folder / "spheres.yaml",
        {k: np.round(v, 5) + np.array([0, 0, 0, 1e-5]) for k, v in spheres.items()},
        header=(f"Collision spheres of the {name} ({total} spheres), in the link frames of {name}.urdf.\n"
                f"Fitted by scripts/build_shipped_arms.py (fit_spheres, at most {MAX_SPHERES} per link) to\n"
                f"example-robot-data's collision geometry: every surface point lies within {TOLERANCE} m\n"
                f"of the union ({TOLERANCE_HAND} m on the Panda's hand and fingers)."
                + ("\nThe tubes of upper_arm_link and forearm_link are spheres on their axes that cover them\n"
                   "whole (UR5_TUBES), instead of fitted ones that bulged 1.5-2.2 cm past them; the wrist\n"
                   f"links {', '.join(EXACT_LINKS)}, which the forearm tube meets, are fitted\n"
                   "with no tolerance (every surface point inside the union)."
                   if name == "ur5" else "")),
    )
    print(f"{name}: {total} spheres")


if __name__ == "__main__":
    for arm in sys.argv[1:] or ["panda", "ur5"]:
        build(arm)
