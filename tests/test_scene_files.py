"""Scene files: cylinders, capsules and cones, quaternion poses, MoveIt planning scenes, and
grid-free scenes (field: auto | grid | exact) through problem files, results and the CLI."""
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

import torch_gvimp as tg
from torch_gvimp import problem_file, workflow
from torch_gvimp.config.scenes import build_scene, scene_spec
from torch_gvimp.sdf import scene as geometry
from torch_gvimp.sdf.primitives import Capsule, Cone, Cylinder, PrimitiveSDF, rotation_from_rpy

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "problem-format.md"
EXAMPLES = ROOT / "examples"


def scene_of(mapping, **kw):
    return build_scene(scene_spec(mapping, str(ROOT), "scene"), **kw)


def doc_block(marker):
    text = DOC.read_text()
    return re.search(r"```yaml\n(.*?)```", text[text.index(marker):], re.S).group(1)


def points(n=400, seed=0, lo=(-0.2, -0.6, -0.2), hi=(1.2, 0.6, 1.0)):
    g = torch.Generator().manual_seed(seed)
    lo, hi = torch.tensor(lo, dtype=torch.float64), torch.tensor(hi, dtype=torch.float64)
    return lo + (hi - lo) * torch.rand(n, 3, generator=g, dtype=torch.float64)


# ------------------------------------------------------------------------------ the new kinds
RPY = [0.3, -0.5, 1.1]
KIND_CASES = {
    "cylinder": ({"center": [0.5, 0.1, 0.3], "radius": 0.1, "length": 0.4, "rpy": RPY},
                 lambda R: Cylinder(radius=0.1, length=0.4, position=(0.5, 0.1, 0.3), rotation=R)),
    "capsule": ({"center": [0.5, 0.1, 0.3], "radius": 0.1, "length": 0.4, "rpy": RPY},
                lambda R: Capsule(radius=0.1, length=0.4, position=(0.5, 0.1, 0.3), rotation=R)),
    "cone": ({"center": [0.5, 0.1, 0.3], "radius": 0.15, "height": 0.4, "rpy": RPY},
             lambda R: Cone(radius=0.15, height=0.4, position=(0.5, 0.1, 0.3), rotation=R)),
}


@pytest.mark.parametrize("field", ["exact", "grid"])
@pytest.mark.parametrize("kind", list(KIND_CASES))
def test_new_kind_in_a_scene_file_is_the_primitive_distance(kind, field):
    params, make = KIND_CASES[kind]
    sc = scene_of({"field": field, "cell_size": 0.02, "obstacles": [{kind: params}]})
    direct = make(rotation_from_rpy(RPY))
    p = points()
    if field == "exact":
        assert isinstance(sc.sdf, PrimitiveSDF)
        torch.testing.assert_close(sc.sdf(p), direct.signed_distance(p), rtol=0, atol=1e-12)
    else:          # the grid's nodes hold the exact distance; between nodes it interpolates
        g = sc.sdf
        axes = [g.origin[a] + g.cell_size * torch.arange(g.shape[a], dtype=torch.float64) for a in range(3)]
        nodes = torch.stack(torch.meshgrid(*axes, indexing="ij"), -1)[::7, ::7, ::7].reshape(-1, 3)
        i = (nodes - g.origin) / g.cell_size
        idx = i.round().long()
        torch.testing.assert_close(g.values[idx[:, 0], idx[:, 1], idx[:, 2]], direct.signed_distance(nodes),
                                   rtol=0, atol=1e-12)


def test_new_kinds_hand_values():
    """Upright (no rotation): closed-form distances at points chosen by hand."""
    sc = scene_of({"obstacles": [
        {"cylinder": {"center": [0, 0, 0], "radius": 0.5, "length": 2.0}},
        {"capsule": {"center": [3, 0, 0], "radius": 0.5, "length": 2.0}},
        {"cone": {"center": [6, 0, 0], "radius": 1.0, "height": 2.0}}]})
    p = torch.tensor([[1.5, 0, 0], [0, 0, 1.5], [0, 0, 0.0], [1.0, 0, 2.0],        # cylinder
                      [3, 0, 2.5], [4.0, 0, 0], [3, 0, 0.5],                          # capsule
                      [6, 0, -2.0], [6, 0, 2.0], [6, 0, -0.9], [8, 0, -1.0]],         # cone
                     dtype=torch.float64)
    want = [1.0, 0.5, -0.5, math.hypot(0.5, 1.0),
            2.5 - 1.5, 0.5, -0.5,
            1.0, 1.0, -0.1, 1.0]
    # the cone point (6, 0, -0.9) is 0.1 above the base; the slant line through the tip (0, 1)
    # and the rim (1, -1) is 1.9/√5 = 0.85 from it, so the base is nearest: -0.1
    torch.testing.assert_close(sc.sdf(p), torch.tensor(want, dtype=torch.float64), rtol=0, atol=1e-12)


@pytest.mark.parametrize("kind", ["box", "cylinder", "capsule", "cone", "mesh"])
def test_quaternion_equals_rpy(kind, tmp_path):
    rpy = [0.4, 0.7, -1.3]
    q = geometry.quaternion_from_rotation(geometry.rotation_rpy(rpy)).tolist()
    if kind == "mesh":
        import trimesh
        trimesh.creation.box(extents=[0.2, 0.3, 0.1]).export(tmp_path / "b.stl")
        base = {"file": str(tmp_path / "b.stl"), "position": [0.5, 0, 0.2]}
    elif kind == "box":
        base = {"center": [0.5, 0, 0.2], "size": [0.2, 0.3, 0.1]}
    else:
        base = dict(KIND_CASES[kind][0])
        base.pop("rpy")
    a = scene_of({"cell_size": 0.03, "obstacles": [{kind: dict(base, rpy=rpy)}]})
    b = scene_of({"cell_size": 0.03, "obstacles": [{kind: dict(base, quaternion=q)}]})
    if kind == "mesh":      # the same placed triangles (the mesh grid builder is not what is tested here)
        np.testing.assert_allclose(a.obstacles[0]["mesh"].vertices, b.obstacles[0]["mesh"].vertices, rtol=0, atol=1e-12)
    else:
        torch.testing.assert_close(a.sdf.values, b.sdf.values, rtol=0, atol=1e-9)
    assert not np.allclose(geometry.rotation_rpy(rpy), np.eye(3))


@pytest.mark.parametrize("kind", ["box", "cylinder", "mesh"])
def test_rpy_and_quaternion_together_is_an_error_naming_the_key_path(kind, tmp_path):
    if kind == "mesh":
        import trimesh
        trimesh.creation.box(extents=[0.2, 0.3, 0.1]).export(tmp_path / "b.stl")
        base = {"file": str(tmp_path / "b.stl")}
    elif kind == "box":
        base = {"center": [0.5, 0, 0.2], "size": [0.2, 0.3, 0.1]}
    else:
        base = {"center": [0.5, 0, 0.2], "radius": 0.1, "length": 0.2}
    with pytest.raises(ValueError, match=rf"scene\.obstacles\[1\]\.{kind}: give rpy: .* or quaternion: .*, not both"):
        scene_of({"obstacles": [{"sphere": {"center": [0, 0, 0], "radius": 0.1}},
                                {kind: dict(base, rpy=[0, 0, 1], quaternion=[0, 0, 0, 1])}]})


@pytest.mark.parametrize("entry, match", [
    ({"cylinder": {"center": [0, 0], "radius": 0.1, "length": 0.2}}, r"obstacles\[0\]\.cylinder\.center: a cylinder is 3-D"),
    ({"capsule": {"center": [0, 0, 0], "radius": -1, "length": 0.2}}, r"obstacles\[0\]\.capsule\.radius"),
    ({"cone": {"center": [0, 0, 0], "radius": 0.1}}, r"obstacles\[0\]\.cone: needs height:"),
    ({"cone": {"center": [0, 0, 0], "radius": 0.1, "height": 1, "quaternion": [0, 0, 0, 0]}},
     r"obstacles\[0\]\.cone\.quaternion: .* zero length"),
    ({"cylinder": {"center": [0, 0, 0], "radius": 0.1, "length": 1, "size": 2}}, r"obstacles\[0\]\.cylinder.*'size'"),
    ({"cylindre": {"center": [0, 0, 0]}}, r"obstacles\[0\]: unknown obstacle type 'cylindre'.*cylinder"),
    ({"mesh": {"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "faces": [[0, 1, 3]]}}, r"obstacles\[0\]\.mesh\.faces"),
])
def test_bad_entries_name_the_key_path(entry, match):
    with pytest.raises(ValueError, match=match):
        scene_of({"obstacles": [entry]})


def test_bad_field_value_and_exact_with_a_mesh_name_the_key():
    with pytest.raises(ValueError, match=r"scene\.field: unknown field 'exakt'"):
        scene_of({"field": "exakt", "obstacles": [{"sphere": {"center": [0, 0, 0], "radius": 0.1}}]})
    mesh = {"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], "faces": [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]}
    with pytest.raises(ValueError, match=r"scene\.field: field: exact needs a scene of primitives only.*mesh"):
        scene_of({"field": "exact", "obstacles": [{"mesh": mesh}]})


# ------------------------------------------------------------------------------ field: auto
def test_auto_picks_exact_for_3d_primitives_and_grid_otherwise():
    cyl = {"cylinder": {"center": [0.5, 0, 0.3], "radius": 0.1, "length": 0.4}}
    assert scene_of({"obstacles": [cyl, {"box": {"center": [0, 0, 0], "size": [1, 1, 0.1]}}]}).field == "exact"
    # 2-D primitives: the grid
    sc2 = scene_of({"obstacles": [{"box": {"center": [0, 0], "size": [1, 1]}}, {"circle": {"center": [2, 0], "radius": 0.5}}]})
    assert sc2.field == "grid" and hasattr(sc2.sdf, "values")
    # a given layout: the grid
    assert scene_of({"cell_size": 0.05, "obstacles": [cyl]}).field == "grid"
    # a mesh among them: the grid
    mesh = {"vertices": [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]], "faces": [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]}
    assert scene_of({"obstacles": [cyl, {"mesh": mesh}]}).field == "grid"
    # explicit choices
    assert scene_of({"field": "grid", "obstacles": [cyl]}).field == "grid"
    assert scene_of({"field": "exact", "obstacles": [{"circle": {"center": [0, 0], "radius": 1}}]}).field == "exact"


def test_shipped_scenes_and_examples_with_a_grid_stay_on_it():
    for name in tg.scenes.available():
        assert hasattr(problem_file.build_scene(scene_spec(name, str(ROOT), "scene")).sdf, "values"), name
    sc = build_scene(scene_spec(str(EXAMPLES / "shelf_scene.yaml"), str(ROOT), "scene"))
    assert sc.field == "grid" and tuple(sc.sdf.shape) == (121, 121, 121)


# ------------------------------------------------------------------------------ MoveIt scenes
def test_documented_moveit_scene_reads_into_the_same_geometry():
    data = yaml.safe_load(doc_block("<!-- moveit-scene-example"))
    sc = scene_of(data)
    assert sc.field == "exact" and [g["type"] for g in sc.obstacles] == ["box", "cylinder"]
    p = torch.tensor([[0.7, 0.0, 0.5], [0.55, 0.15, 0.6], [0.55, 0.15 + 0.135, 0.51], [0.7, 0.0, 0.38]],
                     dtype=torch.float64)
    # above the table top (0.40) by 0.10; above the can (top 0.52) by 0.08; 0.1 beside the can
    # (0.11 above the table);
    # in the middle of the 4 cm top: −0.02
    torch.testing.assert_close(sc.sdf(p), torch.tensor([0.1, 0.08, 0.1, -0.02], dtype=torch.float64),
                               rtol=0, atol=1e-12)
    # bare collision_objects: and the same objects give the same field
    bare = scene_of({"collision_objects": data["world"]["collision_objects"]})
    torch.testing.assert_close(bare.sdf(p), sc.sdf(p), rtol=0, atol=0)


def test_moveit_example_file_is_its_primitives():
    sc = build_scene(scene_spec(str(EXAMPLES / "moveit_table_scene.yaml"), str(ROOT), "scene"))
    ps = tg.scenes.load_planning_scene(EXAMPLES / "moveit_table_scene.yaml")
    assert sc.field == "exact" and len(sc.obstacles) == len(ps.primitives) == 8
    p = points()
    torch.testing.assert_close(sc.sdf(p), PrimitiveSDF(ps.primitives)(p), rtol=0, atol=1e-12)
    assert "table" in sc.description and "no grid" in sc.description


def test_moveit_inline_mesh_becomes_a_mesh_obstacle_and_a_stored_result_rebuilds_it(tmp_path):
    tet = {"vertices": [{"x": 0, "y": 0, "z": 0}, {"x": 0.2, "y": 0, "z": 0}, {"x": 0, "y": 0.2, "z": 0},
                        {"x": 0, "y": 0, "z": 0.2}],
           "triangles": [{"vertex_indices": v} for v in ([0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3])]}
    data = {"cell_size": 0.02, "world": {"collision_objects": [{
        "id": "wedge", "header": {"frame_id": "world"}, "pose": {"position": {"x": 0.3, "y": 0.1, "z": 0.2}},
        "meshes": [tet]}]}}
    sc = scene_of(data)
    assert sc.field == "grid" and sc.obstacles[0]["type"] == "mesh"
    np.testing.assert_allclose(sc.obstacles[0]["mesh"].bounds, [[0.3, 0.1, 0.2], [0.5, 0.3, 0.4]], atol=1e-12)
    back = geometry.from_plain(geometry.to_plain(sc.obstacles))
    np.testing.assert_array_equal(back[0]["mesh"].vertices, sc.obstacles[0]["mesh"].vertices)
    np.testing.assert_array_equal(back[0]["mesh"].faces, sc.obstacles[0]["mesh"].faces)
    again = build_scene(scene_spec(sc.spec, str(ROOT), "scene"))     # a stored spec rebuilds the same grid
    torch.testing.assert_close(again.sdf.values, sc.sdf.values, rtol=0, atol=0)


def test_moveit_errors_name_the_file_and_key_path(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump({"world": {"collision_objects": [
        {"id": "can", "header": {"frame_id": "world"}, "primitives": [{"type": "cylinder", "dimensions": [0.1]}]}]}}))
    with pytest.raises(ValueError, match=r"scene file bad\.yaml: .*'can'.*world\.collision_objects\[0\]\.primitives\[0\]\.dimensions"):
        build_scene(scene_spec(str(f), str(tmp_path), "scene"))


def test_documented_moveit_worked_example_is_the_shipped_file():
    assert doc_block("<!-- moveit-example") == (EXAMPLES / "wam_moveit_table.yaml").read_text()


@pytest.fixture(scope="module")
def moveit_plan(tmp_path_factory):
    """The documented MoveIt example, planned by the CLI as the docs say (plus --quiet)."""
    d = tmp_path_factory.mktemp("moveit")
    for name in ("wam_moveit_table.yaml", "moveit_table_scene.yaml"):
        (d / name).write_text((EXAMPLES / name).read_text())
    proc = subprocess.run([sys.executable, "-m", "torch_gvimp", "plan", "wam_moveit_table.yaml", "--out", "table.npz",
                           "--quiet"], cwd=d, capture_output=True, text=True, timeout=600,
                          env=dict(os.environ, PYTHONWARNINGS="ignore", PYTHONPATH=str(ROOT)))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return d, " ".join(proc.stdout.split())


def test_moveit_example_plans_on_exact_distances_from_the_cli(moveit_plan):
    d, out = moveit_plan
    assert "planned moveit_table_scene.yaml (field: exact primitive distances, no grid) for robot wam" in out
    assert "collision free yes" in out and "passed the planner's own check" in out
    with np.load(d / "table.npz") as z:
        assert "sdf.values" not in z.files             # no grid to store: the primitives are in the description


def test_grid_free_result_reloads_with_the_same_field(moveit_plan):
    d, _ = moveit_plan
    r = workflow.load_result(d / "table.npz")
    assert isinstance(r.problem.sdf, PrimitiveSDF) and r.scene.field == "exact"
    sc = build_scene(scene_spec(str(EXAMPLES / "moveit_table_scene.yaml"), str(ROOT), "scene"))
    p = points(seed=3)
    torch.testing.assert_close(r.problem.sdf(p), sc.sdf(p), rtol=0, atol=0)
    # the reloaded plan is judged the same: its strict check on the exact field passes
    assert bool(r.problem.collision_free(r.mean[r.report.best_index:r.report.best_index + 1]).all())


def test_problem_file_load_plans_the_moveit_scene():
    setup = problem_file.load(str(EXAMPLES / "wam_moveit_table.yaml"))
    assert setup.scene.field == "exact" and isinstance(setup.problem.sdf, PrimitiveSDF)
    res = workflow.solve(setup)
    assert res.report.passed


def test_python_problem_on_a_primitive_sdf_saves_and_reloads(tmp_path):
    """A Problem built in Python on a PrimitiveSDF (no problem file): its primitives are stored."""
    sdf = geometry.primitive_field(scene_of({"field": "exact", "obstacles": [
        {"cylinder": {"center": [0.0, 0.0, 0.0], "radius": 0.5, "length": 2.0, "rpy": [0.2, 0, 0]}},
        {"cone": {"center": [2.0, 1.0, 0.0], "radius": 0.4, "height": 1.0, "quaternion": [0, 0.3, 0, 1]}}]}).obstacles)
    prob = tg.Problem(tg.PointRobot(dim=3, radius=0.2), sdf, [-2.0, 0.1, 0.0], [3.0, 0.0, 0.0], sigma_obs=0.01,
                      epsilon=0.3)
    res = tg.GVIPlanner(iterations=5, low_temp_iterations=3).solve(prob)
    tg.save_result(res, tmp_path / "r.npz")
    back = tg.load_result(tmp_path / "r.npz")
    assert isinstance(back.problem.sdf, PrimitiveSDF)
    p = points(lo=(-3, -2, -2), hi=(4, 2, 2))
    torch.testing.assert_close(back.problem.sdf(p), sdf(p), rtol=0, atol=1e-12)


def test_gpmp2_on_a_primitive_sdf_matches_the_torch_path():
    """GPMP2 needs values and first derivatives only: the numba kernel and the torch path agree."""
    sc = scene_of({"field": "exact", "obstacles": [{"cylinder": {"center": [0, 0, 0], "radius": 0.6, "length": 3.0}}]})
    prob = tg.Problem(tg.PointRobot(dim=3, radius=0.2), sc.sdf, [-2.0, 0.1, 0.0], [2.0, 0.0, 0.0], sigma_obs=0.01,
                      epsilon=0.3)
    res = tg.GPMP2(iterations=10).solve(prob)
    assert bool(prob.collision_free(res.mean).all())
    # the same Jacobians through torch operations (the field's torch path, by the sdf's own formulas)
    ref = PrimitiveSDF(sc.sdf.primitives)
    x = (torch.randn(50, 3, dtype=torch.float64, generator=torch.Generator().manual_seed(1)) * 1.5).requires_grad_(True)
    g_kernel, = torch.autograd.grad(sc.sdf(x).sum(), x)
    g_torch, = torch.autograd.grad(ref._torch(x, ref._tables(x.dtype, x.device)).sum(), x)
    torch.testing.assert_close(g_kernel, g_torch, rtol=0, atol=1e-10)


def test_drawing_grid_of_a_primitive_sdf_covers_it():
    sc = scene_of({"obstacles": [{"cylinder": {"center": [0.5, 0, 0.3], "radius": 0.1, "length": 0.4}}]})
    g = geometry.drawing_grid(sc.sdf)
    lo, hi = g.bounds
    assert (lo < torch.tensor([0.4, -0.1, 0.1])).all() and (hi > torch.tensor([0.6, 0.1, 0.5])).all()
    assert float(g.values.min()) < 0 < float(g.values.max())
    from torch_gvimp.viewer import geometry as vgeo
    meshes = vgeo.obstacle_meshes(sc, sc.sdf)
    np.testing.assert_allclose(meshes[0].bounds, [[0.4, -0.1, 0.1], [0.6, 0.1, 0.5]], atol=1e-9)


def test_plot_of_a_2d_exact_field_draws_its_inside():
    from torch_gvimp.plot import plot_sdf
    sc = scene_of({"field": "exact", "obstacles": [{"box": {"center": [0, 0], "size": [2, 1], "angle": 0.3}},
                                                   {"circle": {"center": [3, 1], "radius": 0.8}}]})
    assert isinstance(sc.sdf, PrimitiveSDF)
    ax = plot_sdf(sc.sdf)
    g = geometry.drawing_grid(sc.sdf)
    np.testing.assert_array_equal(np.asarray(ax.images[0].get_array()), (g.values.numpy() < 0).T.astype(float))
    # the picture's grid holds the exact values at its nodes, and covers the obstacles
    assert (g.bounds[0] < torch.tensor([-1.2, -1.0], dtype=torch.float64)).all()
    assert (g.bounds[1] > torch.tensor([3.8, 1.8], dtype=torch.float64)).all()
    node = g.origin + g.cell_size * torch.tensor([17, 23], dtype=torch.float64)
    torch.testing.assert_close(g.values[17, 23], sc.sdf(node), rtol=0, atol=1e-12)


def test_viewer_draws_a_grid_free_result_from_its_primitives(moveit_plan):
    d, _ = moveit_plan
    r = workflow.load_result(d / "table.npz")
    from torch_gvimp.viewer import geometry as vgeo
    meshes = vgeo.obstacle_meshes(r.scene, r.problem.sdf)
    assert len(meshes) == 8
    lo = np.min([m.bounds[0] for m in meshes], 0)
    hi = np.max([m.bounds[1] for m in meshes], 0)
    b_lo, b_hi = (t.numpy() for t in r.problem.sdf.bounds)
    np.testing.assert_allclose(lo, b_lo, atol=1e-3)
    np.testing.assert_allclose(hi, b_hi, atol=1e-3)
    viewer = tg.view(r, port=0, samples=1, block=False)        # draws the scene and bounds the camera
    try:
        assert viewer._span() > float((r.problem.sdf.bounds[1] - r.problem.sdf.bounds[0]).max())
    finally:
        viewer.stop()
