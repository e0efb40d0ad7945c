"""MoveIt planning scenes (torch_gvimp.scenes.moveit): the worked example and every error case.

The expected world poses are multiplied out by hand from the file's numbers (cos/sin of the
angles its quaternions encode), not with the parser's own quaternion code.
"""
import copy
import doctest
import math
import os
import re

import numpy as np
import pytest
import torch
import yaml

import torch_gvimp.scenes.moveit as moveit_module
import torch_gvimp.sdf.primitives as primitives_module
from torch_gvimp.scenes.moveit import load_planning_scene, read_planning_scene
from torch_gvimp.sdf.primitives import Box, Cone, Cylinder, PrimitiveSDF, Sphere

EXAMPLE = os.path.join(os.path.dirname(__file__), "..", "examples", "moveit_table_scene.yaml")


def rot_z(deg):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


RX90 = np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])


def example():
    with open(EXAMPLE) as fh:
        return yaml.safe_load(fh)


def test_example_scene_world_poses():
    scene = load_planning_scene(EXAMPLE)
    assert scene.frame_id == "world" and scene.notes == () and scene.meshes == ()
    assert scene.primitive_ids == ("table",) * 5 + ("can_1", "can_2", "cereal")
    top, *legs, can1, can2, cereal = scene.primitives
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    # table: object pose (0.7, 0, 0) turned 30° about z; its boxes relative to it
    assert isinstance(top, Box) and top.size == (0.6, 0.9, 0.04)
    np.testing.assert_allclose(top.position, [0.7, 0.0, 0.38], atol=1e-12)
    for leg, (lx, ly) in zip(legs, [(0.26, 0.41), (-0.26, 0.41), (0.26, -0.41), (-0.26, -0.41)]):
        assert leg.size == (0.04, 0.04, 0.36)
        np.testing.assert_allclose(leg.position, [0.7 + c * lx - s * ly, s * lx + c * ly, 0.18], atol=1e-12)
        np.testing.assert_allclose(leg.rotation, rot_z(30), atol=1e-12)
    np.testing.assert_allclose(top.rotation, [[c, -s, 0], [s, c, 0], [0, 0, 1]], atol=1e-12)
    # can_1: no object pose, its primitive pose is in the header frame; cylinder dims [height, radius]
    assert isinstance(can1, Cylinder) and (can1.length, can1.radius) == (0.12, 0.035)
    np.testing.assert_allclose(can1.position, [0.55, 0.15, 0.46], atol=1e-12)
    np.testing.assert_allclose(can1.rotation, np.eye(3), atol=1e-12)
    assert (can2.length, can2.radius) == (0.14, 0.03)
    np.testing.assert_allclose(can2.position, [0.75, -0.2, 0.47], atol=1e-12)
    # cereal: R = Rz(−20°) · Rx(90°), at the object position raised by 0.1 along its (vertical) z
    cz, sz = math.cos(math.radians(-20)), math.sin(math.radians(-20))
    np.testing.assert_allclose(cereal.rotation, [[cz, 0, sz], [sz, 0, -cz], [0, 1, 0]], atol=1e-12)
    np.testing.assert_allclose(cereal.rotation, rot_z(-20) @ RX90, atol=1e-12)
    np.testing.assert_allclose(cereal.position, [0.85, 0.15, 0.5], atol=1e-12)
    assert cereal.size == (0.06, 0.2, 0.3)


def test_example_scene_distances():
    sdf = PrimitiveSDF(load_planning_scene(EXAMPLE).primitives)
    p = torch.tensor([[0.55, 0.15, 0.52],      # top face of can_1
                      [0.6, -0.05, 0.45],      # 5 cm above the table top (the cans are farther)
                      [0.75, -0.2, 0.47],      # centre of can_2: 3 cm deep (radius)
                      [0.85, 0.15, 0.69]],     # 9 cm above the lying cereal box (0.2 tall from 0.4)
                     dtype=torch.float64)
    torch.testing.assert_close(sdf(p), torch.tensor([0.0, 0.05, -0.03, 0.09], dtype=torch.float64),
                               atol=1e-12, rtol=0)
    lo, hi = sdf.bounds
    assert float(lo[2]) == pytest.approx(0.0) and float(hi[2]) == pytest.approx(0.6)


def test_other_forms_read_the_same():
    data = example()
    full = read_planning_scene(data)
    bare = read_planning_scene({"collision_objects": data["world"]["collision_objects"]})
    listed = read_planning_scene(data["world"]["collision_objects"])
    assert full.primitives == bare.primitives == listed.primitives
    assert full.primitive_ids == listed.primitive_ids


def obj(**kw):
    out = {"id": "thing", "header": {"frame_id": "world"},
           "primitives": [{"type": "box", "dimensions": [0.1, 0.2, 0.3]}],
           "primitive_poses": [{"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"w": 1.0}}]}
    out.update(kw)
    return out


def test_types_by_name_and_number_and_cone_convention():
    scene = read_planning_scene([
        obj(id="a", primitives=[{"type": 2, "dimensions": [0.1]}, {"type": "CONE", "dimensions": [0.4, 0.2]},
                                {"type": "Cylinder", "dimensions": [0.5, 0.1]}, {"type": 1, "dimensions": [1, 2, 3]}],
            primitive_poses=[{"position": {"x": 1.0}}, {}, {"position": {"x": -1.0}}, {"position": {"y": 3.0}}]),
    ])
    sphere, cone, cyl, box = scene.primitives
    assert isinstance(sphere, Sphere) and sphere.radius == 0.1 and sphere.position == (1.0, 0.0, 0.0)
    assert isinstance(cone, Cone) and (cone.height, cone.radius) == (0.4, 0.2)
    assert isinstance(cyl, Cylinder) and (cyl.length, cyl.radius) == (0.5, 0.1)
    assert isinstance(box, Box) and box.size == (1.0, 2.0, 3.0)
    # MoveIt's cone: tip at +height/2, base at −height/2
    f = PrimitiveSDF([cone])
    tip_base = torch.tensor([[0, 0, 0.2], [0, 0, -0.2], [0, 0, 0.25]], dtype=torch.float64)
    torch.testing.assert_close(f(tip_base), torch.tensor([0.0, 0.0, 0.05], dtype=torch.float64), atol=1e-12, rtol=0)


def test_without_pose_and_without_primitive_poses():
    # no primitive_poses: every primitive at the object pose; no pose: primitive poses in the header frame
    q = {"x": 0.0, "y": 0.0, "z": math.sin(math.radians(45)), "w": math.cos(math.radians(45))}   # 90° about z
    scene = read_planning_scene([
        {"id": "a", "header": {"frame_id": "world"}, "pose": {"position": {"x": 1, "y": 2, "z": 3}, "orientation": q},
         "primitives": [{"type": "sphere", "dimensions": [0.1]}]},
        {"id": "b", "header": {"frame_id": "world"}, "primitives": [{"type": "box", "dimensions": [0.1, 0.2, 0.3]}],
         "primitive_poses": [{"position": {"x": 1, "y": 0, "z": 0}, "orientation": q}]},
        obj(id="c", pose={"position": {"x": 1.0}, "orientation": q},
            primitive_poses=[{"position": {"x": 0.5}, "orientation": q}]),
    ])
    a, b, c = scene.primitives
    assert a.position == (1.0, 2.0, 3.0)
    np.testing.assert_allclose(b.position, [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(b.rotation, rot_z(90), atol=1e-12)
    np.testing.assert_allclose(c.position, [1.0, 0.5, 0.0], atol=1e-12)     # 0.5 along the object's x = world y
    np.testing.assert_allclose(c.rotation, rot_z(180), atol=1e-12)


def test_unnormalised_quaternion_is_normalised():
    scene = read_planning_scene([obj(pose={"orientation": {"z": 2.0, "w": 2.0}})])
    np.testing.assert_allclose(scene.primitives[0].rotation, rot_z(90), atol=1e-12)


def test_fixed_frame_transforms():
    q90 = {"z": math.sin(math.radians(45)), "w": math.cos(math.radians(45))}
    data = {
        "fixed_frame_transforms": [
            {"header": {"frame_id": "world"}, "child_frame_id": "shelf",
             "transform": {"translation": {"x": 1.0, "y": 0.0, "z": 0.0}, "rotation": q90}},
            {"header": {"frame_id": "shelf"}, "child_frame_id": "bin",
             "transform": {"translation": {"x": 0.0, "y": 0.0, "z": 0.5}}},
        ],
        "world": {"collision_objects": [
            obj(id="on_shelf", header={"frame_id": "shelf"}, primitive_poses=[{"position": {"x": 0.1}}]),
            obj(id="in_bin", header={"frame_id": "/bin"}, primitive_poses=[{"position": {"x": 0.2}}]),
        ]},
    }
    scene = read_planning_scene(data, frame_id="world")
    a, b = scene.primitives
    np.testing.assert_allclose(a.position, [1.0, 0.1, 0.0], atol=1e-12)
    np.testing.assert_allclose(b.position, [1.0, 0.2, 0.5], atol=1e-12)
    np.testing.assert_allclose(b.rotation, rot_z(90), atol=1e-12)
    # the same scene in the shelf's frame: the world-frame transform is inverted
    in_shelf = read_planning_scene(data, frame_id="shelf")
    np.testing.assert_allclose(in_shelf.primitives[1].position, [0.2, 0.0, 0.5], atol=1e-12)


def test_operations_in_order():
    scene = read_planning_scene([
        obj(id="table", pose={"position": {"x": 1.0}}),
        obj(id="can", primitives=[{"type": "cylinder", "dimensions": [0.1, 0.05]}]),
        {"id": "table", "header": {"frame_id": "world"}, "pose": {"position": {"x": 1.0}}, "operation": "append",
         "primitives": [{"type": "sphere", "dimensions": [0.2]}], "primitive_poses": [{"position": {"z": 1.0}}]},
        {"id": "table", "header": {"frame_id": "world"}, "pose": {"position": {"x": 2.0, "y": 1.0}}, "operation": 3},
        {"id": "can", "operation": "b'\\x01'"},                                  # remove, as ros2 echo prints it
        obj(id="box2", primitives=[{"type": "box", "dimensions": [1, 1, 1]}]),
        obj(id="box2", primitives=[{"type": "box", "dimensions": [2, 2, 2]}]),     # add again: replaces
    ])
    assert scene.primitive_ids == ("table", "table", "box2")
    box, sphere, box2 = scene.primitives
    assert box.position == (2.0, 1.0, 0.0) and sphere.position == (2.0, 1.0, 1.0)   # moved together
    assert box2.size == (2.0, 2.0, 2.0)
    assert any("added again" in n for n in scene.notes)
    assert read_planning_scene([obj(id="a"), obj(id="b"), {"id": "", "operation": 1}]).primitives == ()
    moved = read_planning_scene([obj(id="a"), obj(id="a", operation="move", pose={"position": {"z": 1.0}})])
    assert moved.primitives[0].position == (0.0, 0.0, 1.0) and moved.primitives[0].size == (0.1, 0.2, 0.3)
    assert any("ignores the shapes it lists" in n for n in moved.notes)


def test_inline_mesh():
    tetra = {"vertices": [{"x": 0, "y": 0, "z": 0}, {"x": 1, "y": 0, "z": 0}, {"x": 0, "y": 1, "z": 0},
                          {"x": 0, "y": 0, "z": 1}],
             "triangles": [{"vertex_indices": [0, 2, 1]}, {"vertex_indices": [0, 1, 3]}, {"vertex_indices": [0, 3, 2]},
                           {"vertex_indices": [1, 2, 3]}]}
    scene = read_planning_scene([obj(id="m", pose={"position": {"x": 1.0}}, primitives=[], primitive_poses=[],
                                     meshes=[tetra], mesh_poses=[{"position": {"z": 2.0}}])])
    assert scene.primitives == () and scene.mesh_ids == ("m",)
    mesh = scene.meshes[0]
    np.testing.assert_allclose(mesh.vertices, [[1, 0, 2], [2, 0, 2], [1, 1, 2], [1, 0, 3]], atol=1e-12)
    assert mesh.is_watertight and mesh.volume == pytest.approx(1 / 6)


def test_skipped_things_are_noted():
    data = example()
    data["robot_state"] = {"attached_collision_objects": [{"link_name": "hand", "object": obj(id="tool")}]}
    data["world"]["octomap"] = {"header": {"frame_id": "world"}, "octomap": {"data": [1, 2]}}
    data["allowed_collision_matrix"] = {"entry_names": []}
    scene = read_planning_scene(data)
    assert len(scene.primitives) == 8
    assert any("attached_collision_objects (1 object" in n for n in scene.notes)
    assert any("octomap" in n for n in scene.notes)


def with_object(**kw):
    data = example()
    data["world"]["collision_objects"][1] = obj(**{"id": "bad", **kw})
    return data


ERRORS = [
    (dict(primitives=[{"type": "torus", "dimensions": [1]}]),
     "collision object 'bad' at world.collision_objects[1].primitives[0].type: unknown primitive type 'torus'. "
     "Fix: use box (1), sphere (2), cylinder (3) or cone (4)"),
    (dict(primitives=[{"type": 5, "dimensions": [1]}]), "(PRISM, type 5, is not supported)"),
    (dict(primitives=[{"type": "cylinder", "dimensions": [0.1]}]),
     "world.collision_objects[1].primitives[0].dimensions: a cylinder takes 2 dimension(s) [height, radius], got "
     "[0.1]. Fix: give dimensions: [height, radius]"),
    (dict(primitives=[{"type": "box", "dimensions": [0.1, -0.2, 0.3]}]),
     "world.collision_objects[1].primitives[0].dimensions[1]: the box's y must be > 0, got -0.2"),
    (dict(primitives=[{"type": "sphere", "dimensions": [0]}]), "the sphere's radius must be > 0"),
    (dict(pose={"position": {"x": 1}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 0}}),
     "collision object 'bad' at world.collision_objects[1].pose.orientation: the quaternion (x, y, z, w) = "
     "(0, 0, 0, 0) has zero length"),
    (dict(primitive_poses=[{"orientation": {"x": 0, "y": 0, "z": 0, "w": 0}}]),
     "world.collision_objects[1].primitive_poses[0].orientation: the quaternion"),
    (dict(pose={"position": {"x": "abc"}}), "pose.position.x: expected a number, got 'abc'"),
    (dict(pose={"position": {"x": 1}, "orientation": {"x": 0, "y": 0, "z": 0, "q": 1}}),
     "pose.orientation: unknown key(s) ['q']"),
    (dict(primitves=[]), "world.collision_objects[1]: unknown key(s) ['primitves']"),
    (dict(primitive_poses=[{}, {}]), "primitive_poses: 1 primitives but 2 poses"),
    (dict(planes=[{"coef": [0, 0, 1, 0]}]), "planes (infinite half-spaces) are not supported. Fix: model the floor"),
    (dict(meshes=[{"resource": "package://x/y.stl"}], mesh_poses=[{}]),
     "meshes[0]: mesh files are not part of a planning-scene message; only inline meshes are read"),
    (dict(meshes=[{"vertices": [{"x": 0}], "triangles": []}], mesh_poses=[{}]), "a mesh needs at least 3 vertices"),
    (dict(header={"frame_id": "camera"}),
     "header.frame_id: frame 'camera' is not the planning frame 'world' and no fixed_frame_transforms entry"),
    (dict(operation="merge"), "unknown operation 'merge'"),
    (dict(operation="move", id="ghost"), "move of 'ghost', which is not in the scene"),
]


@pytest.mark.parametrize("case", range(len(ERRORS)))
def test_error_messages(case):
    kw, message = ERRORS[case]
    with pytest.raises(ValueError, match=re.escape(message)) as info:
        read_planning_scene(with_object(**kw))
    assert "Fix:" in str(info.value)


def test_top_level_errors(tmp_path):
    with pytest.raises(ValueError, match=re.escape("unknown top-level key(s) ['obstacles']")):
        read_planning_scene({"obstacles": []})
    with pytest.raises(ValueError, match="expected a mapping"):
        read_planning_scene("world")
    data = example()
    data["world"]["collision_objects"][0] = dict(data["world"]["collision_objects"][0], id=None)
    with pytest.raises(ValueError, match=re.escape("world.collision_objects[0].id: needs a non-empty string id")):
        read_planning_scene(data)
    bad = copy.deepcopy(example())
    bad["world"]["collision_objects"][2]["primitives"][0]["dimensions"] = [0.1]
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(bad))
    with pytest.raises(ValueError, match=re.escape(f"{path}: collision object 'can_2' at world.collision_objects[2]")):
        load_planning_scene(path)
    with pytest.raises(FileNotFoundError, match="no planning-scene file"):
        load_planning_scene(tmp_path / "missing.yaml")


@pytest.mark.parametrize("module", [moveit_module, primitives_module])
def test_docstring_examples(module):
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS)
    assert result.failed == 0 and result.attempted > 0


def test_example_scene_plans_for_the_wam():
    """The example scene loads and plans: the shipped WAM (base at the origin of `world`) moves its
    hand between two sides of the table; the straight line in joint space goes through the scene,
    the plan clears it on the exact primitive distances at every support state."""
    import torch_gvimp as tg

    sdf = PrimitiveSDF(load_planning_scene(EXAMPLE).primitives)
    robot = tg.robots.load("wam")
    start = torch.tensor([1.094, 1.428, -2.423, 0.962, -4.542, -0.92, 2.087], dtype=torch.float64)
    goal = torch.tensor([-1.056, 1.099, -0.811, -0.189, 0.298, 0.511, -0.84], dtype=torch.float64)
    desk = tg.scenes.load("wam_desk")                  # the WAM's reference settings
    problem = tg.Problem(robot, sdf, start, goal, **desk.problem)
    assert float(problem.clearance(problem.straight_line())[0]) < -0.05
    result = desk.make_planner().solve(problem)
    q = result.mean[0, :, :7]
    clearance = sdf(robot.sphere_centers(q)) - robot.sphere_radii(q)
    assert bool(result.collision_free[0]) and float(clearance.min()) > 0
