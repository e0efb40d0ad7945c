"""Robot layer: WAM against its DH parameters, fused FK against pytorch-kinematics, sphere fitting
coverage, sphere files, error messages, batching, gradients and dtypes."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import pytorch_kinematics as pk
import torch
import trimesh

from torch_gvimp.robots import (
    PointRobot,
    Robot,
    URDFRobot,
    available,
    load,
    load_spheres,
    save_spheres,
)
from torch_gvimp.robots.registry import robots_dir

F64 = torch.float64

# --------------------------------------------------------------------------- SPEC section 2, written out again
DH_A = [0.0, 0.0, 0.045, -0.045, 0.0, 0.0, 0.0]
DH_ALPHA = [-math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, 0.0]
DH_D = [0.0, 0.0, 0.55, 0.0, 0.3, 0.0, 0.06]
WAM_LIMITS = [(-2.6, 2.6), (-2.0, 2.0), (-2.8, 2.8), (-0.9, 3.1), (-4.76, 1.24), (-1.6, 1.6), (-3.0, 3.0)]
# (SPEC link index, offset in the frame after joint link+1, radius)
WAM_SPHERES = (
    [(0, (0, 0, 0), 0.15)]
    + [(1, (0, 0, z), 0.06) for z in (0.2, 0.3, 0.4, 0.5)]
    + [(2, (0, 0, 0), 0.06)]
    + [(3, (0, 0, z), 0.06) for z in (0.1, 0.2, 0.3)]
    + [(5, (0, 0, 0.1), 0.06)]
    + [(6, p, 0.04) for p in [(0.1, -0.025, 0.08), (0.1, 0.025, 0.08), (-0.1, 0, 0.08),
                              (0.15, -0.025, 0.13), (0.15, 0.025, 0.13), (-0.15, 0, 0.13)]]
)


def dh_transform(theta, d, a, alpha):
    """Rz(theta) Tz(d) Tx(a) Rx(alpha) as a product of the four elementary matrices."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    Rz = np.array([[ct, -st, 0, 0], [st, ct, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    Tz = np.eye(4)
    Tz[2, 3] = d
    Tx = np.eye(4)
    Tx[0, 3] = a
    Rx = np.array([[1, 0, 0, 0], [0, ca, -sa, 0], [0, sa, ca, 0], [0, 0, 0, 1]])
    return Rz @ Tz @ Tx @ Rx


def dh_frames(q):
    """[frame_1, ..., frame_7] with frame_i = T_1 ... T_i."""
    frames, T = [], np.eye(4)
    for i in range(7):
        T = T @ dh_transform(q[i], DH_D[i], DH_A[i], DH_ALPHA[i])
        frames.append(T)
    return frames


def union_gap(points, rows):
    """Distance of every point to a union of spheres: min_j (|p - c_j| - r_j)."""
    points, rows = np.asarray(points, dtype=np.float64), np.asarray(rows, dtype=np.float64)
    return (np.linalg.norm(points[:, None, :] - rows[None, :, :3], axis=-1) - rows[None, :, 3]).min(1)


def origin_matrix(xyz, rpy):
    M = trimesh.transformations.euler_matrix(*rpy, axes="sxyz")
    M[:3, 3] = xyz
    return M


@pytest.fixture(scope="module")
def wam():
    return load("wam")


@pytest.fixture(scope="module")
def wam_configs():
    rng = np.random.default_rng(0)
    lo, hi = np.array(WAM_LIMITS).T
    return rng.uniform(lo, hi, size=(100, 7))


# --------------------------------------------------------------------------- WAM
def test_wam_fk_equals_dh_product(wam, wam_configs):
    T = wam.link_transforms(torch.tensor(wam_configs)).numpy()
    assert T.shape == (100, len(wam.link_names), 4, 4)
    for b, q in enumerate(wam_configs):
        frames = dh_frames(q)
        for i in range(7):
            np.testing.assert_allclose(T[b, wam.link_names.index(f"wam_dh_{i + 1}")], frames[i], rtol=0, atol=1e-10)
            # The joint frame of joint i+1 is DH frame i rotated by theta_{i+1}.
            prev = np.eye(4) if i == 0 else frames[i - 1]
            expected = prev @ dh_transform(q[i], 0.0, 0.0, 0.0)
            np.testing.assert_allclose(T[b, wam.link_names.index(f"wam_link{i + 1}")], expected, rtol=0, atol=1e-10)


def test_wam_spheres_are_spec(wam, wam_configs):
    assert wam.dof == 7 and wam.workspace_dim == 3 and wam.num_spheres == 16
    assert wam.radii.dtype == F64 and wam.radii.device.type == "cpu"
    assert wam.radii.tolist() == [r for _, _, r in WAM_SPHERES]
    lower, upper = wam.joint_limits
    assert lower.tolist() == [lo for lo, _ in WAM_LIMITS] and upper.tolist() == [hi for _, hi in WAM_LIMITS]
    centres = wam.sphere_centers(torch.tensor(wam_configs)).numpy()
    assert centres.shape == (100, 16, 3)
    for b, q in enumerate(wam_configs):
        frames = dh_frames(q)
        expected = [(frames[link] @ np.r_[p, 1.0])[:3] for link, p, _ in WAM_SPHERES]
        np.testing.assert_allclose(centres[b], np.array(expected), rtol=0, atol=1e-10)
    # Base at the origin: link 0's sphere never moves.
    np.testing.assert_allclose(centres[:, 0], 0.0, atol=1e-12)


# --------------------------------------------------------------------------- a mesh arm built here
MESH_LINKS = {
    # link: (mesh file name as written in the URDF, collision origin (xyz, rpy), scale)
    "link1": ("capsule.stl", ((0.2, 0.0, 0.0), (0.0, math.pi / 2, 0.0)), None),
    "link2": ("package://testpkg/meshes/box.stl", ((0.15, 0.0, 0.02), (0.3, 0.0, 0.1)), None),
    "link3": ("meshes/cylinder.stl", ((0.0, 0.0, 0.15), (0.0, 0.0, 0.0)), (1.0, 1.0, 1.5)),
}


def _write_mesh_arm(root: Path) -> Path:
    (root / "meshes").mkdir(parents=True)
    (root / "pkgroot" / "testpkg" / "meshes").mkdir(parents=True)
    trimesh.creation.capsule(height=0.3, radius=0.05, count=[16, 16]).export(root / "capsule.stl")
    trimesh.creation.box(extents=(0.3, 0.08, 0.06)).export(root / "pkgroot" / "testpkg" / "meshes" / "box.stl")
    trimesh.creation.cylinder(radius=0.04, height=0.2, sections=24).export(root / "meshes" / "cylinder.stl")

    def collision(link):
        name, (xyz, rpy), scale = MESH_LINKS[link]
        s = "" if scale is None else f' scale="{" ".join(map(str, scale))}"'
        return (f'<collision><origin xyz="{" ".join(map(repr, xyz))}" rpy="{" ".join(map(repr, rpy))}"/>'
                f'<geometry><mesh filename="{name}"{s}/></geometry></collision>')

    urdf = f"""<?xml version="1.0"?>
<robot name="mesh_arm">
  <link name="base"/>
  <link name="link1">{collision("link1")}</link>
  <link name="link2">{collision("link2")}</link>
  <link name="link3">{collision("link3")}</link>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="link1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="j2" type="prismatic"><parent link="link1"/><child link="link2"/>
    <origin xyz="0.4 0 0" rpy="0.2 0.1 0"/><axis xyz="1 0 0"/><limit lower="0" upper="0.2" effort="1" velocity="1"/></joint>
  <joint name="j3" type="fixed"><parent link="link2"/><child link="link3"/>
    <origin xyz="0.3 0 0" rpy="0 0.5 0"/></joint>
  <joint name="j4" type="continuous"><parent link="link3"/><child link="tool"/>
    <origin xyz="0 0 0.3" rpy="0 0 0"/><axis xyz="0 1 1"/></joint>
</robot>
"""
    path = root / "mesh_arm.urdf"
    path.write_text(urdf)
    return path


def _mesh_in_link_frame(root: Path, link: str) -> trimesh.Trimesh:
    name, (xyz, rpy), scale = MESH_LINKS[link]
    file = {"link1": root / "capsule.stl", "link2": root / "pkgroot" / "testpkg" / "meshes" / "box.stl",
            "link3": root / "meshes" / "cylinder.stl"}[link]
    mesh = trimesh.load(file, force="mesh")
    if scale is not None:
        mesh.apply_transform(np.diag([*scale, 1.0]))
    mesh.apply_transform(origin_matrix(xyz, rpy))
    return mesh


@pytest.fixture(scope="module")
def mesh_arm(tmp_path_factory):
    root = tmp_path_factory.mktemp("mesh_arm")
    path = _write_mesh_arm(root)
    robot = URDFRobot(path, spheres=None, mesh_dir=root / "pkgroot", max_spheres_per_link=6)
    return root, path, robot


def test_mesh_arm_structure(mesh_arm):
    _, _, robot = mesh_arm
    assert robot.joint_names == ["j1", "j2", "j4"]
    lower, upper = robot.joint_limits
    assert lower.tolist() == [-2.0, 0.0, -math.inf] and upper.tolist() == [2.0, 0.2, math.inf]
    assert set(robot.spheres) == {"link1", "link2", "link3"}  # base and tool carry no geometry
    assert robot.sphere_link_names == [k for k, v in robot.spheres.items() for _ in v]


def test_fitted_spheres_cover_mesh_geometry(mesh_arm):
    root, _, robot = mesh_arm
    tol = 0.005
    q = torch.tensor([[0.7, 0.13, -1.1]], dtype=F64)
    frames = robot.chain.forward_kinematics(q)
    centres = robot.sphere_centers(q)[0].numpy()
    radii = robot.radii.numpy()
    names = np.array(robot.sphere_link_names)
    for link in MESH_LINKS:
        rows = robot.spheres[link]
        assert 1 <= len(rows) <= 6
        mesh = _mesh_in_link_frame(root, link)
        points, _ = trimesh.sample.sample_surface(mesh, 10000, seed=1)
        assert union_gap(points, rows).max() <= tol + 1e-9, link
        # Same after FK: points moved by pytorch-kinematics' frame, spheres by sphere_centers.
        T = frames[link].get_matrix()[0].numpy()
        moved = points @ T[:3, :3].T + T[:3, 3]
        sel = names == link
        world_rows = np.c_[centres[sel], radii[sel]]
        assert union_gap(moved, world_rows).max() <= tol + 1e-9, link
        # Fitting must not be grossly conservative: no sphere centre outside the link's box + r.
        lo, hi = mesh.bounds
        assert np.all(rows[:, :3] >= lo - 1e-9) and np.all(rows[:, :3] <= hi + 1e-9), link


def _primitive_urdf(root: Path) -> Path:
    text = """<?xml version="1.0"?>
<robot name="prims">
  <link name="base"/>
  <link name="box_link"><collision><origin xyz="0.1 0.05 0" rpy="0.4 0.2 0.1"/>
    <geometry><box size="0.25 0.1 0.06"/></geometry></collision></link>
  <link name="cyl_link"><collision><origin xyz="0 0 0.2" rpy="0 1.2 0"/>
    <geometry><cylinder radius="0.05" length="0.35"/></geometry></collision></link>
  <link name="sphere_link"><collision><origin xyz="0.02 -0.01 0.3" rpy="0 0 0"/>
    <geometry><sphere radius="0.07"/></geometry></collision></link>
  <joint name="a" type="revolute"><parent link="base"/><child link="box_link"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="b" type="revolute"><parent link="box_link"/><child link="cyl_link"/><origin xyz="0.3 0 0"/>
    <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="c" type="fixed"><parent link="cyl_link"/><child link="sphere_link"/></joint>
</robot>
"""
    path = root / "prims.urdf"
    path.write_text(text)
    return path


def test_fitted_spheres_cover_primitives(tmp_path):
    robot = URDFRobot(_primitive_urdf(tmp_path), spheres=None)
    rng = np.random.default_rng(3)
    n, tol = 10000, 0.005
    # Exact surfaces (not tessellations), sampled analytically in the primitive's own frame.
    box_size = np.array([0.25, 0.1, 0.06])
    p = rng.uniform(-0.5, 0.5, size=(n, 3)) * box_size
    axis = rng.integers(3, size=n)
    p[np.arange(n), axis] = np.sign(rng.standard_normal(n)) * box_size[axis] / 2
    box_pts = p
    phi, z = rng.uniform(0, 2 * np.pi, n), rng.uniform(-0.175, 0.175, n)
    side = np.c_[0.05 * np.cos(phi), 0.05 * np.sin(phi), z]
    rad = 0.05 * np.sqrt(rng.uniform(0, 1, n))
    caps = np.c_[rad * np.cos(phi), rad * np.sin(phi), np.where(rng.uniform(size=n) < 0.5, -0.175, 0.175)]
    cyl_pts = np.where((rng.uniform(size=n) < 0.8)[:, None], side, caps)
    cyl_pts[:200] = np.c_[0.05 * np.cos(phi[:200]), 0.05 * np.sin(phi[:200]), np.full(200, 0.175)]  # rim
    d = rng.standard_normal((n, 3))
    sphere_pts = 0.07 * d / np.linalg.norm(d, axis=1, keepdims=True)
    cases = {
        "box_link": (box_pts, origin_matrix((0.1, 0.05, 0), (0.4, 0.2, 0.1))),
        "cyl_link": (cyl_pts, origin_matrix((0, 0, 0.2), (0, 1.2, 0))),
        "sphere_link": (sphere_pts, origin_matrix((0.02, -0.01, 0.3), (0, 0, 0))),
    }
    for link, (pts, M) in cases.items():
        rows = robot.spheres[link]
        assert 1 <= len(rows) <= 12
        world = pts @ M[:3, :3].T + M[:3, 3]
        assert union_gap(world, rows).max() <= tol + 1e-9, link
    # A sphere element is fitted exactly by itself.
    np.testing.assert_allclose(robot.spheres["sphere_link"], [[0.02, -0.01, 0.3, 0.07]], atol=1e-15)


@pytest.mark.parametrize("which", ["wam", "mesh_arm"])
def test_fused_fk_equals_pytorch_kinematics(which, wam, mesh_arm):
    robot = wam if which == "wam" else mesh_arm[2]
    rng = np.random.default_rng(1)
    q = torch.tensor(rng.uniform(-1.5, 1.5, size=(64, robot.dof)))
    if which == "mesh_arm":
        q[:, 1] = torch.tensor(rng.uniform(0, 0.2, 64))
    T = robot.link_transforms(q)
    frames = robot.chain.forward_kinematics(q)
    assert set(frames) == set(robot.link_names)
    for i, name in enumerate(robot.link_names):
        torch.testing.assert_close(T[:, i], frames[name].get_matrix(), rtol=0, atol=1e-10)
    # Sphere centres: pk's link frames applied to the sphere file's offsets.
    centres = robot.sphere_centers(q)
    expected = []
    for link, rows in robot.spheres.items():
        M = frames[link].get_matrix()
        expected.append(torch.einsum("bij,sj->bsi", M[:, :3, :3], torch.tensor(rows[:, :3])) + M[:, None, :3, 3])
    torch.testing.assert_close(centres, torch.cat(expected, 1), rtol=0, atol=1e-10)
    # The float64 chain only removes the float32 rounding of pk's stock parser.
    stock = pk.build_chain_from_urdf(robot.urdf_path.read_bytes()).to(dtype=F64)
    stock_frames = stock.forward_kinematics(q)
    for name in robot.link_names:
        torch.testing.assert_close(stock_frames[name].get_matrix(), frames[name].get_matrix(), rtol=0, atol=1e-5)


def test_sub_chains(wam, wam_configs):
    """end_link ends the planning chain (the joints past it locked, their links kept); base_link re-roots FK."""
    offsets = {"wam_link3": [[0.0, 0.01, 0.3, 0.06]], "wam_dh_4": [[0.02, 0.0, 0.1, 0.05]],
               "wam_dh_7": [[0.0, 0.0, 0.05, 0.04]]}
    urdf = robots_dir() / "wam" / "wam.urdf"
    with pytest.warns(UserWarning, match=r"4 planning joints.*locked 3 joint\(s\).*wam_j5=0, wam_j6=0, wam_j7=0"):
        serial = URDFRobot(urdf, spheres=offsets, end_link="wam_dh_4")
    assert serial.joint_names == ["wam_j1", "wam_j2", "wam_j3", "wam_j4"]
    assert serial.locked_joints == {"wam_j5": 0.0, "wam_j6": 0.0, "wam_j7": 0.0}
    assert serial.joint_limits[0].tolist() == [lo for lo, _ in WAM_LIMITS[:4]]
    q = torch.tensor(wam_configs[:20])
    q_full = torch.cat([q[:, :4], torch.zeros(20, 3, dtype=F64)], 1)  # the locked joints at 0
    full = wam.link_transforms(q_full, list(offsets))
    expected = torch.stack([full[:, i, :3, :3] @ torch.tensor(rows[0][:3], dtype=F64) + full[:, i, :3, 3]
                            for i, rows in enumerate(offsets.values())], 1)
    torch.testing.assert_close(serial.sphere_centers(q[:, :4]), expected, rtol=0, atol=1e-12)
    assert set(serial.link_names) == set(wam.link_names)  # the links past end_link stay in the model
    with pytest.raises(ValueError, match=r"\['hand'\].*links are"):
        URDFRobot(urdf, spheres={"hand": [[0, 0, 0, 0.1]]}, end_link="wam_dh_4")
    # Re-rooted at wam_link3: frames are relative to that link; only joints below it plan, the
    # joints above are locked (at 0) and the links above stay, fixed in the new base frame.
    with pytest.warns(UserWarning, match=r"wam_j1=0, wam_j2=0, wam_j3=0"):
        sub = URDFRobot(urdf, spheres={"wam_dh_4": [[0.02, 0.0, 0.1, 0.05]], "wam_base": [[0, 0, 0, 0.15]]},
                        base_link="wam_link3")
    assert sub.joint_names == ["wam_j4", "wam_j5", "wam_j6", "wam_j7"]
    assert sub.link_names[0] == "wam_link3" and set(sub.link_names) == set(wam.link_names)
    q_up = torch.cat([torch.zeros(20, 3, dtype=F64), q[:, 3:]], 1)
    T = wam.link_transforms(q_up, ["wam_link3", "wam_dh_4", "wam_base"])
    rel = torch.linalg.solve(T[:, :1], T[:, 1:])
    torch.testing.assert_close(sub.link_transforms(q[:, 3:], ["wam_dh_4", "wam_base"]), rel, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match=r"end_link 'hand' is not a link"):
        URDFRobot(urdf, spheres=offsets, end_link="hand")
    with pytest.raises(ValueError, match=r"end_link 'wam_link2' is not below base_link 'wam_link3'"):
        URDFRobot(urdf, spheres=offsets, base_link="wam_link3", end_link="wam_link2")


# --------------------------------------------------------------------------- sphere files
def test_sphere_file_round_trip(mesh_arm, tmp_path):
    _, path, robot = mesh_arm
    file = robot.save_spheres(tmp_path / "fitted.yaml")
    loaded = load_spheres(file)
    assert list(loaded) == list(robot.spheres)
    for link in loaded:
        assert np.array_equal(loaded[link], robot.spheres[link])
    again = URDFRobot(path, spheres=file)
    q = torch.randn(5, robot.dof, dtype=F64)
    assert torch.equal(again.sphere_centers(q), robot.sphere_centers(q))
    assert torch.equal(again.radii, robot.radii)
    # Module-level writer, with awkward floats and an empty link.
    data = {"a": [[0.1, 1e-17, -3.3333333333333335, 0.2]], "b": []}
    save_spheres(tmp_path / "x.yaml", data)
    back = load_spheres(tmp_path / "x.yaml")
    assert np.array_equal(back["a"], np.array(data["a"])) and back["b"].shape == (0, 4)


# --------------------------------------------------------------------------- errors
def _urdf_with(tmp_path, joint_xml, name="bad.urdf"):
    text = f"""<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
<joint name="ok" type="revolute"><parent link="a"/><child link="b"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
{joint_xml}</robot>"""
    path = tmp_path / name
    path.write_text(text)
    return path


def test_error_mimic_joint(tmp_path):
    path = _urdf_with(tmp_path, '<joint name="follower" type="revolute"><parent link="b"/><child link="c"/>'
                                '<limit lower="-1" upper="1" effort="1" velocity="1"/><mimic joint="ghost"/></joint>')
    with pytest.raises(ValueError, match=r"'follower' mimics 'ghost', which is not a joint"):
        URDFRobot(path, spheres={"b": [[0, 0, 0, 0.1]]})


def test_error_floating_joint(tmp_path):
    path = _urdf_with(tmp_path, '<joint name="free6d" type="floating"><parent link="b"/><child link="c"/></joint>')
    with pytest.raises(ValueError, match=r"joint 'free6d' is a floating joint"):
        URDFRobot(path, spheres={"b": [[0, 0, 0, 0.1]]})


def test_error_missing_mesh(tmp_path):
    path = tmp_path / "m.urdf"
    path.write_text("""<robot name="r"><link name="a"/><link name="b"><collision><geometry>
<mesh filename="package://nopkg/meshes/ghost.stl"/></geometry></collision></link>
<joint name="j" type="continuous"><parent link="a"/><child link="b"/></joint></robot>""")
    with pytest.raises(FileNotFoundError, match=r"ghost\.stl.*link 'b'.*searched: .*nopkg") as info:
        URDFRobot(path, spheres=None, mesh_dir=tmp_path / "somewhere")
    assert str(tmp_path / "somewhere") in str(info.value) and str(tmp_path) in str(info.value)


def test_error_missing_urdf(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"nowhere\.urdf"):
        URDFRobot(tmp_path / "nowhere.urdf")


def test_error_invalid_xml(tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text('<robot name="r"><link name="a"></robot>')
    with pytest.raises(ValueError, match=r"broken\.urdf is not valid XML"):
        URDFRobot(path)


def test_error_unknown_link_in_sphere_file(tmp_path):
    path = _urdf_with(tmp_path, "")
    spheres = tmp_path / "s.yaml"
    spheres.write_text("b:\n  - [0, 0, 0, 0.1]\nforearm:\n  - [0, 0, 0.1, 0.05]\n")
    with pytest.raises(ValueError, match=r"\['forearm'\].*links are: \['a', 'b'\]"):
        URDFRobot(path, spheres=spheres)


def test_error_bad_sphere_rows(tmp_path):
    path = _urdf_with(tmp_path, "")
    with pytest.raises(ValueError, match=r"link 'b': radii must be > 0"):
        URDFRobot(path, spheres={"b": [[0, 0, 0, -0.1]]})
    with pytest.raises(ValueError, match=r"link 'b': expected rows \[x, y, z, r\]"):
        URDFRobot(path, spheres={"b": [[0, 0, 0.1]]})


def test_error_wrong_q_shape(wam):
    with pytest.raises(ValueError, match=r"\(\.\.\., 7\).*\(4, 6\)"):
        wam.sphere_centers(torch.zeros(4, 6))


# --------------------------------------------------------------------------- planar arm, point robots, registry
def test_planar_2link():
    arm = load("planar_2link")
    assert arm.dof == 2 and arm.workspace_dim == 2 and arm.num_spheres == 21
    assert torch.all(arm.radii == 0.05)
    c0 = arm.sphere_centers(torch.zeros(2, dtype=F64))
    assert c0.shape == (21, 2)
    torch.testing.assert_close(c0[:, 1], torch.zeros(21, dtype=F64), rtol=0, atol=1e-15)
    torch.testing.assert_close(c0[:, 0], torch.arange(21, dtype=F64) * 0.05, rtol=0, atol=1e-12)
    c1 = arm.sphere_centers(torch.tensor([math.pi / 2, 0.0], dtype=F64))
    torch.testing.assert_close(c1[:, 0], torch.zeros(21, dtype=F64), rtol=0, atol=1e-12)
    torch.testing.assert_close(c1[:, 1], torch.arange(21, dtype=F64) * 0.05, rtol=0, atol=1e-12)
    # Elbow bent by pi/2: the tip is at (0.5, 0.5).
    c2 = arm.sphere_centers(torch.tensor([0.0, math.pi / 2], dtype=F64))
    torch.testing.assert_close(c2[-1], torch.tensor([0.5, 0.5], dtype=F64), rtol=0, atol=1e-12)
    lo, hi = arm.joint_limits
    assert torch.allclose(hi, torch.full((2,), math.pi, dtype=F64)) and torch.equal(lo, -hi)


def test_point_robot():
    robot = load("point2d", radius=1.5)
    assert isinstance(robot, PointRobot) and isinstance(robot, Robot)
    assert robot.dof == robot.workspace_dim == 2 and robot.num_spheres == 1 and robot.joint_limits is None
    q = torch.randn(3, 4, 2, dtype=F64)
    assert torch.equal(robot.sphere_centers(q), q[..., None, :])
    assert torch.equal(robot.sphere_radii(q), torch.tensor([1.5], dtype=F64))
    assert load("point3d", radius=0.2).sphere_centers(torch.zeros(3)).shape == (1, 3)
    with pytest.raises(ValueError, match="dim must be 2 or 3"):
        PointRobot(dim=4, radius=1.0)
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="radius must be"):
            PointRobot(dim=2, radius=bad)


def test_registry(tmp_path, monkeypatch):
    names = available()
    assert {"wam", "planar_2link", "point2d", "point3d"} <= set(names)
    assert all(isinstance(v, str) and v and "\n" not in v for v in names.values())
    with pytest.raises(ValueError, match=r"unknown robot 'kuka'.*wam.*planar_2link.*point2d"):
        load("kuka")
    shutil.copytree(robots_dir() / "planar_2link", tmp_path / "planar_2link")
    monkeypatch.setenv("TORCH_GVIMP_ROBOTS", str(tmp_path))
    assert robots_dir() == tmp_path.resolve()
    assert load("planar_2link").urdf_path == (tmp_path / "planar_2link" / "planar_2link.urdf").resolve()


# --------------------------------------------------------------------------- batching, gradients, dtypes
@pytest.mark.parametrize("which", ["wam", "planar", "point"])
def test_batched_equals_loop(which, wam):
    robot = {"wam": wam, "planar": load("planar_2link"), "point": PointRobot(dim=3, radius=0.5)}[which]
    q = torch.randn(2, 3, 4, robot.dof, dtype=F64)
    out = robot.sphere_centers(q)
    assert out.shape == (2, 3, 4, robot.num_spheres, robot.workspace_dim)
    for idx in np.ndindex(2, 3, 4):
        torch.testing.assert_close(out[idx], robot.sphere_centers(q[idx]), rtol=0, atol=1e-14)


@pytest.mark.parametrize("which", ["wam", "mesh_arm"])
def test_gradcheck(which, wam, mesh_arm):
    robot = wam if which == "wam" else mesh_arm[2]
    q = torch.tensor(np.random.default_rng(2).uniform(-1, 1, (2, robot.dof)), requires_grad=True)
    assert torch.autograd.gradcheck(robot.sphere_centers, (q,), eps=1e-6, atol=1e-7)
    assert torch.autograd.gradcheck(robot.link_transforms, (q[:1],), eps=1e-6, atol=1e-7, fast_mode=True)


def test_float32(wam):
    q64 = torch.tensor(np.random.default_rng(4).uniform(-1, 1, (10, 7)))
    out = wam.sphere_centers(q64.float())
    assert out.dtype == torch.float32
    assert wam.sphere_radii(q64.float()).dtype == torch.float32
    assert wam.link_transforms(q64.float()).dtype == torch.float32
    torch.testing.assert_close(out.double(), wam.sphere_centers(q64), rtol=0, atol=1e-5)
    # Radii are cached per dtype/device.
    assert wam.sphere_radii(q64) is wam.sphere_radii(q64.clone())
