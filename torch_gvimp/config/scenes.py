"""Scene entries of problem files: a shipped name, a scene YAML, an SDF .npz, a mesh or a mapping.

Parsing and checking live here; turning checked geometry into a grid is
:mod:`torch_gvimp.sdf.scene`. Each obstacle kind has one parser in :data:`OBSTACLE_PARSERS`
(its keys, and a function from the entry to the geometry dict of ``sdf.scene``); adding a kind is
one parser here plus one :class:`~torch_gvimp.sdf.scene.ObstacleKind` there.
"""
from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import yaml

from ..sdf import scene as geometry
from ..sdf.scene import SceneData
from . import values as V
from .robots import looks_like_path, resolve

__all__ = ["SceneData", "scene_spec", "build_scene", "parse_obstacles", "OBSTACLE_PARSERS", "MESH_SUFFIXES",
           "GRID_KEYS", "MAX_GRID_NODES"]

MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".glb", ".gltf", ".dae")
SCENE_SUFFIXES = (".yaml", ".yml")
MAX_GRID_NODES = 64_000_000


def scene_spec(value, base_dir, label) -> dict:
    """Normalise a scene entry: ``{"name"}`` (shipped), ``{"sdf": path}``, or ``{"primitives": ...}``
    (a scene YAML file or an inline mapping, parsed; a mesh file becomes one mesh obstacle)."""
    from ..scenes import available
    known = list(available())
    if isinstance(value, str):
        text = value.strip()
        if text in known:
            return {"name": text}
        path = resolve(text, base_dir)
        suffix = Path(text).suffix.lower()
        if not os.path.exists(path):
            if looks_like_path(text):
                raise FileNotFoundError(f"{label}: scene file not found: {path}; check the path (a scene is a shipped "
                                        f"name, a scene .yaml, an SDF .npz or a mesh such as .stl)")
            V.fail(label, f"unknown scene {text!r}{V.suggest(text, known)}; known scenes: {', '.join(known)}; "
                         "or give a scene .yaml, an SDF .npz or a mesh file")
        if suffix == ".npz":
            return {"sdf": path}
        if suffix in MESH_SUFFIXES:
            return {"primitives": {"obstacles": [{"type": "mesh", "file": path}]}, "source": path}
        if suffix in SCENE_SUFFIXES:
            text_yaml = Path(path).read_text()
            try:
                data = yaml.safe_load(text_yaml)
            except yaml.YAMLError as err:
                V.fail(label, f"scene file {path} is not valid YAML ({V.yaml_where(err)}); fix the syntax")
            V.check_finite_tree(data, f"scene file {Path(path).name}")
            if isinstance(data, list):
                data = {"obstacles": data}
            if not isinstance(data, dict):
                V.fail(label, f"scene file {path} must hold a mapping (origin/shape/cell_size, obstacles: [...]), got {type(data).__name__}")
            return {"primitives": primitives_spec(data, os.path.dirname(path), f"scene file {Path(path).name}"),
                    "source": path}
        V.fail(label, f"cannot tell what kind of scene {path} is from its suffix {suffix!r}; use .yaml (primitives), "
                     f".npz (an SDF saved by SDFGrid.save) or a mesh ({', '.join(MESH_SUFFIXES)})")
    if isinstance(value, list):
        value = {"obstacles": value}
    if not isinstance(value, dict):
        V.fail(label, f"expected a scene name, a file path or a mapping (origin, shape, cell_size, obstacles), got {value!r}")
    if set(value) == {"name"}:
        return scene_spec(str(value["name"]), base_dir, label)
    if set(value) == {"sdf"}:
        if not isinstance(value["sdf"], str) or not value["sdf"].lower().endswith(".npz"):
            V.fail(f"{label}.sdf", f"expected the path of an SDF .npz file (written by SDFGrid.save), got {value['sdf']!r}")
        return scene_spec(value["sdf"], base_dir, label)
    if "primitives" in value:          # an already normalised spec (from a stored result)
        return copy.deepcopy(value)
    return {"primitives": primitives_spec(value, base_dir, label)}


GRID_KEYS = ("origin", "shape", "cell_size", "bounds", "obstacles", "description", "field")
#: top-level keys that mark a MoveIt planning scene (moveit_msgs/PlanningScene as YAML)
MOVEIT_KEYS = ("world", "collision_objects")


def _moveit_obstacles(data, label):
    """Obstacle entries (the plain scene-file form) of a MoveIt planning scene mapping, read by
    :func:`torch_gvimp.scenes.moveit.read_planning_scene`: boxes, spheres, cylinders and cones
    with their centre and quaternion in the planning frame, inline meshes by their planning-frame
    vertices and faces. The scene-file keys of :data:`GRID_KEYS` (other than obstacles) may stand
    beside the MoveIt keys."""
    from ..scenes.moveit import read_planning_scene
    from ..sdf.primitives import Box, Cone, Cylinder, Sphere
    message = {k: v for k, v in data.items() if k not in GRID_KEYS}
    if "obstacles" in data:
        V.fail(label, "mixes obstacles: with a MoveIt planning scene (world: / collision_objects:); give the "
                     "obstacles as collision objects, or write a plain scene file")
    try:
        ps = read_planning_scene(message)
    except ValueError as err:
        V.fail(label, str(err))
    for n in ps.notes:
        V.note(f"{label}: {n}")
    items = []
    for p, oid in zip(ps.primitives, ps.primitive_ids):
        pose = {"center": list(p.position)}
        quat = geometry.quaternion_from_rotation(np.asarray(p.rotation)).tolist()
        if isinstance(p, Box):
            items.append({"type": "box", **pose, "size": list(p.size), "quaternion": quat})
        elif isinstance(p, Sphere):
            items.append({"type": "sphere", **pose, "radius": p.radius})
        elif isinstance(p, Cylinder):
            items.append({"type": "cylinder", **pose, "radius": p.radius, "length": p.length, "quaternion": quat})
        elif isinstance(p, Cone):
            items.append({"type": "cone", **pose, "radius": p.radius, "height": p.height, "quaternion": quat})
    for m in ps.meshes:
        items.append({"type": "mesh", "vertices": np.asarray(m.vertices).tolist(), "faces": np.asarray(m.faces).tolist()})
    ids = list(dict.fromkeys(ps.primitive_ids + ps.mesh_ids))
    return items, ids


def primitives_spec(data, base_dir, label):
    if any(k in data for k in MOVEIT_KEYS):
        items, ids = _moveit_obstacles(data, label)
        data = {k: v for k, v in data.items() if k in GRID_KEYS}
        data["obstacles"] = items
        data.setdefault("description", f"MoveIt planning scene of {len(ids)} object(s) ({', '.join(ids)})"
                        if ids else "MoveIt planning scene without objects")
    misplaced = [k for k in data if k in V.TOP_KEYS and k not in GRID_KEYS]
    if misplaced:
        V.fail(label, f"has the problem-file key(s) {', '.join(misplaced)}; this looks like a problem file: run "
                     "`torch-gvimp plan FILE` with it, and give scene: a scene name, a scene file or obstacles")
    V.check_keys(data, GRID_KEYS, label, "scene key")
    out = {k: data[k] for k in ("origin", "shape", "cell_size", "bounds", "description", "field") if k in data}
    if "field" in out and out["field"] not in geometry.FIELDS:
        V.fail(f"{label}.field", f"unknown field {out['field']!r}{V.suggest(str(out['field']), geometry.FIELDS)}; use "
                                 "auto (exact distances for 3-D scenes of primitives, else a grid), grid or exact")
    obstacles = data.get("obstacles", [])
    if obstacles is None:
        obstacles = []
    if not isinstance(obstacles, list):
        V.fail(f"{label}.obstacles", f"expected a list of obstacles (- box: {{center: ..., size: ...}}), got {obstacles!r}")
    items = []
    for i, item in enumerate(obstacles):
        where = f"{label}.obstacles[{i}]"
        if not isinstance(item, dict):
            V.fail(where, f"expected a mapping like {{box: {{center: [x, y], size: [w, h]}}}}, got {item!r}")
        if "type" in item:
            kind, params = item["type"], {k: v for k, v in item.items() if k != "type"}
        elif len(item) == 1:
            kind, params = next(iter(item.items()))
        else:
            V.fail(where, f"an obstacle is one of {', '.join(k + ':' for k in OBSTACLE_KEYS)} with its parameters, "
                         f"got keys {list(item)}")
        kind = "sphere" if kind == "circle" else kind
        if kind not in OBSTACLE_KEYS:
            V.fail(where, f"unknown obstacle type {kind!r}{V.suggest(str(kind), OBSTACLE_KEYS)}; use box, sphere (circle), "
                         "cylinder, capsule, cone or mesh")
        if not isinstance(params, dict):
            V.fail(where, f"the {kind} needs a mapping of parameters ({', '.join(OBSTACLE_KEYS[kind])}), got {params!r}")
        V.check_keys(params, OBSTACLE_KEYS[kind], f"{where}.{kind}", f"{kind} parameter")
        params = dict(params)
        if kind == "mesh" and "file" in params and ("vertices" in params or "faces" in params):
            V.fail(f"{where}.mesh", "give file: or vertices:/faces:, not both")
        if kind == "mesh" and "file" not in params:
            if "vertices" not in params or "faces" not in params:
                V.fail(f"{where}.mesh", "needs file: (the path of an .stl/.obj/.ply mesh) or vertices: [[x, y, z], ...] "
                                        "and faces: [[i, j, k], ...]")
        elif kind == "mesh":
            params["file"] = resolve(params["file"], base_dir)
            if not os.path.isfile(params["file"]):
                raise FileNotFoundError(f"{where}.mesh.file: mesh file not found: {params['file']}; check the path "
                                        "(relative to the file that names it)")
        items.append({"type": kind, **params})
    out["obstacles"] = items
    return out


def _rotation_3d(it, where, what="3-D obstacles"):
    """(3, 3) rotation of an entry's ``rpy: [roll, pitch, yaw]`` or ``quaternion: [x, y, z, w]``
    (at most one of them; identity without either)."""
    if "rpy" in it and "quaternion" in it:
        V.fail(where, "give rpy: [roll, pitch, yaw] or quaternion: [x, y, z, w], not both")
    if "quaternion" in it:
        q = V.vector(it["quaternion"], f"{where}.quaternion", 4)
        if not math.sqrt(sum(v * v for v in q)) > 0:
            V.fail(f"{where}.quaternion", f"{q} has zero length and names no rotation; give a unit quaternion "
                                          "[x, y, z, w], e.g. [0, 0, 0, 1] for none")
        return geometry.rotation_quaternion(q)
    if "rpy" in it:
        return geometry.rotation_rpy(V.vector(it["rpy"], f"{where}.rpy", 3))
    return np.eye(3)


def _parse_box(it, where):
    if "center" not in it or "size" not in it:
        V.fail(where, "needs center: and size: (full edge lengths), e.g. {center: [0, 0], size: [2, 1]}")
    c = np.array(V.vector(it["center"], f"{where}.center"))
    s = np.array(V.vector(it["size"], f"{where}.size", len(c)))
    if len(c) not in (2, 3):
        V.fail(f"{where}.center", f"needs 2 (2-D scene) or 3 (3-D scene) coordinates, got {len(c)}")
    if (s <= 0).any():
        V.fail(f"{where}.size", f"edge lengths must be > 0, got {s.tolist()}")
    turned = [k for k in ("rpy", "quaternion") if k in it]
    if "angle" in it and turned:
        V.fail(where, f"give angle: (2-D) or {turned[0]}: (3-D), not both")
    if "angle" in it:
        if len(c) != 2:
            V.fail(f"{where}.angle", "angle: rotates 2-D boxes; use rpy: [roll, pitch, yaw] or quaternion: [x, y, z, w] in 3-D")
        rot = geometry.rotation_2d(V.number(it["angle"], f"{where}.angle"))
    elif turned:
        if len(c) != 3:
            V.fail(f"{where}.{turned[0]}", f"{turned[0]}: rotates 3-D boxes; use angle: (radians) in 2-D")
        rot = _rotation_3d(it, where)
    else:
        rot = np.eye(len(c))
    return {"type": "box", "center": c, "size": s, "rotation": rot}, len(c)


def _parse_sphere(it, where):
    if "center" not in it or "radius" not in it:
        V.fail(where, "needs center: and radius:, e.g. {center: [0, 0, 0.5], radius: 0.1}")
    c = np.array(V.vector(it["center"], f"{where}.center"))
    if len(c) not in (2, 3):
        V.fail(f"{where}.center", f"needs 2 or 3 coordinates, got {len(c)}")
    r = V.positive(it["radius"], f"{where}.radius")
    return {"type": "sphere", "center": c, "radius": r}, len(c)


def _parse_round(kind, extent):
    """Parser of a 3-D solid of revolution with ``center``, ``radius``, ``extent`` (length or
    height) along the z axis of its ``rpy`` / ``quaternion`` pose."""
    def parse(it, where):
        missing = [k for k in ("center", "radius", extent) if k not in it]
        if missing:
            V.fail(where, f"needs {', '.join(k + ':' for k in missing)} (a {kind} has center, radius, {extent} along "
                          f"the z axis of its pose, and rpy: or quaternion:), e.g. {{center: [0.5, 0, 0.4], radius: "
                          f"0.04, {extent}: 0.12}}")
        c = np.array(V.vector(it["center"], f"{where}.center"))
        if len(c) != 3:
            V.fail(f"{where}.center", f"a {kind} is 3-D: needs 3 coordinates, got {len(c)}")
        g = {"type": kind, "center": c, "radius": V.positive(it["radius"], f"{where}.radius"),
             extent: V.positive(it[extent], f"{where}.{extent}"), "rotation": _rotation_3d(it, where)}
        return g, 3
    return parse


def _parse_mesh(it, where):
    import trimesh
    if "file" in it:
        try:
            mesh = trimesh.load(it["file"], force="mesh")
        except Exception as err:
            V.fail(f"{where}.file", f"mesh file {it['file']} could not be loaded ({type(err).__name__}: {err}); "
                                    "give an .stl/.obj/.ply file with triangles")
        if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
            V.fail(f"{where}.file", f"mesh file {it['file']} has no triangles; give a triangle mesh")
    else:
        verts = np.asarray([V.vector(v, f"{where}.vertices[{i}]", 3)
                            for i, v in enumerate(_rows(it["vertices"], f"{where}.vertices"))], dtype=np.float64)
        faces = np.asarray([V.vector(f, f"{where}.faces[{i}]", 3)
                            for i, f in enumerate(_rows(it["faces"], f"{where}.faces"))])
        if len(verts) < 3 or len(faces) < 1:
            V.fail(where, f"an inline mesh needs at least 3 vertices and 1 face, got {len(verts)} and {len(faces)}")
        if (faces != np.round(faces)).any() or faces.min() < 0 or faces.max() >= len(verts):
            V.fail(f"{where}.faces", f"each face is 3 vertex indices in [0, {len(verts) - 1}] (counted from 0)")
        mesh = trimesh.Trimesh(verts, faces.astype(np.int64), process=False)
    pos = np.array(V.vector(it.get("position", [0, 0, 0]), f"{where}.position", 3))
    rot = _rotation_3d(it, where)
    sc = it.get("scale", 1.0)
    scale = np.array(V.vector(sc, f"{where}.scale", 3) if isinstance(sc, (list, tuple)) else [V.number(sc, f"{where}.scale")] * 3)
    if (scale <= 0).any():
        V.fail(f"{where}.scale", f"must be > 0, got {scale.tolist()}")
    T = np.eye(4)
    T[:3, :3] = rot @ np.diag(scale)
    T[:3, 3] = pos
    mesh = mesh.copy()
    mesh.apply_transform(T)
    if not np.isfinite(mesh.vertices).all():
        V.fail(f"{where}.file", f"mesh file {it['file']} has NaN/inf vertices; fix the mesh")
    return {"type": "mesh", "mesh": mesh, "file": it.get("file"), "transform": T}, 3


def _rows(value, label):
    if not isinstance(value, (list, tuple)):
        V.fail(label, f"expected a list of rows like [[0, 0, 0], [1, 0, 0], ...], got {value!r:.80}")
    return value


#: obstacle kind → (its parameter keys, parser (entry, label) → (geometry dict, dimension))
OBSTACLE_PARSERS = {
    "box": (("center", "size", "angle", "rpy", "quaternion"), _parse_box),
    "sphere": (("center", "radius"), _parse_sphere),
    "cylinder": (("center", "radius", "length", "rpy", "quaternion"), _parse_round("cylinder", "length")),
    "capsule": (("center", "radius", "length", "rpy", "quaternion"), _parse_round("capsule", "length")),
    "cone": (("center", "radius", "height", "rpy", "quaternion"), _parse_round("cone", "height")),
    "mesh": (("file", "vertices", "faces", "position", "rpy", "quaternion", "scale"), _parse_mesh),
}
OBSTACLE_KEYS = {k: v[0] for k, v in OBSTACLE_PARSERS.items()}


def parse_obstacles(items, label):
    """Checked geometry (dicts with numpy arrays, see :mod:`torch_gvimp.sdf.scene`) and the scene
    dimension they imply (or None)."""
    geo, dims = [], set()
    for i, it in enumerate(items):
        g, d = OBSTACLE_PARSERS[it["type"]][1](it, f"{label}.obstacles[{i}].{it['type']}")
        geo.append(g)
        dims.add(d)
    if len(dims) > 1:
        V.fail(f"{label}.obstacles", "mixes 2-D and 3-D obstacles; give every center 2 coordinates (2-D scene) or 3 (3-D)")
    return geo, (dims.pop() if dims else None)


def _grid(prim, geo, d, label, extra_points):
    """origin, shape, cell_size from origin/shape/cell_size, bounds/cell_size, or automatic."""
    has = {k for k in ("origin", "shape", "cell_size", "bounds") if k in prim}
    if {"origin", "shape"} <= has:
        if "bounds" in has:
            V.fail(label, "give either origin/shape/cell_size or bounds/cell_size, not both")
        if "cell_size" not in has:
            V.fail(label, "origin and shape need cell_size: (the node spacing)")
        origin = V.vector(prim["origin"], f"{label}.origin", d)
        shape = [V.integer(v, f"{label}.shape[{i}]", 2) for i, v in enumerate(V.vector(prim["shape"], f"{label}.shape", d))]
        h = V.positive(prim["cell_size"], f"{label}.cell_size", "; the node spacing, e.g. cell_size: 0.05")
    elif "origin" in has or "shape" in has:
        V.fail(label, "origin: and shape: go together (with cell_size:); or give bounds: [[lo...], [hi...]] and cell_size:")
    else:
        if "bounds" in has:
            b = prim["bounds"]
            if not isinstance(b, (list, tuple)) or len(b) != 2:
                V.fail(f"{label}.bounds", f"expected [[lower corner], [upper corner]], got {b!r}")
            lo = np.array(V.vector(b[0], f"{label}.bounds[0]", d))
            hi = np.array(V.vector(b[1], f"{label}.bounds[1]", d))
            if (hi <= lo).any():
                V.fail(f"{label}.bounds", f"the upper corner {hi.tolist()} must exceed the lower corner {lo.tolist()} on every axis")
        else:
            box = geometry.padded_bounds(geo, extra_points)
            if box is None:
                V.fail(label, "has no obstacles and no grid; give origin/shape/cell_size or bounds/cell_size")
            lo, hi = box
        h = None
        if "cell_size" in has:
            h = V.positive(prim["cell_size"], f"{label}.cell_size", "; the node spacing, e.g. cell_size: 0.05")
        origin, shape, h = geometry.auto_grid(lo, hi, d, h)
    nodes = math.prod(shape)
    if nodes > MAX_GRID_NODES:
        V.fail(label, f"the grid {tuple(shape)} has {nodes:,} nodes (more than {MAX_GRID_NODES:,}); use a larger cell_size")
    return [float(x) for x in origin], shape, float(h)


def build_scene(spec: dict, label: str = "scene", extra_points=(), dim_hint=None) -> SceneData:
    """Build a normalised scene spec (see :func:`scene_spec`).

    extra_points: workspace points (robot spheres at start and goal) that an automatic grid must
    contain; dim_hint: the robot's workspace dimension, used for a scene without obstacles."""
    from ..sdf import SDFGrid
    if "name" in spec:
        from ..scenes import load as load_scene
        s = load_scene(spec["name"])
        obstacles = geometry.box_obstacles(*s.boxes)
        sugg = dict(robot=s.robot, robot_kwargs=dict(s.robot_kwargs), pairs=[tuple(map(list, p)) for p in s.pairs],
                    problem=dict(s.problem), planner=dict(s.planner), scene=s)
        return SceneData(s.sdf, {"name": spec["name"]}, obstacles, spec["name"], s.description, sugg)
    if "sdf" in spec:
        path = spec["sdf"]
        if not os.path.isfile(path):
            raise FileNotFoundError(f"{label}: SDF file not found: {path}; check the path")
        try:
            sdf = SDFGrid.load(path)
        except ValueError as err:
            V.fail(label, f"bad SDF file: {err}")
        return SceneData(sdf, {"sdf": path}, [], Path(path).name, f"SDF grid {sdf.shape} from {Path(path).name}")
    prim = spec["primitives"]
    where = f"scene file {Path(spec['source']).name}" if spec.get("source") else label
    geo, d = parse_obstacles(prim.get("obstacles", []), where)
    if "origin" in prim:
        d_grid = len(V.vector(prim["origin"], f"{where}.origin"))
    elif "bounds" in prim and isinstance(prim["bounds"], (list, tuple)) and prim["bounds"]:
        d_grid = len(V.vector(prim["bounds"][0], f"{where}.bounds[0]"))
    else:
        d_grid = None
    if d is None:
        d = d_grid or dim_hint
    if d is None:
        V.fail(where, "cannot tell whether the scene is 2-D or 3-D: give origin: with 2 or 3 coordinates")
    if d not in (2, 3):
        V.fail(f"{where}.origin", f"a scene is 2-D or 3-D, got {d} coordinates")
    if d_grid is not None and d_grid != d:
        V.fail(where, f"the grid is {d_grid}-D but the obstacles are {d}-D; give every center and the origin the same number of coordinates")
    layout_given = any(k in prim for k in ("origin", "shape", "cell_size", "bounds"))
    try:
        field = geometry.choose_field(geo, d, prim.get("field", "auto"), layout_given)
    except ValueError as err:
        V.fail(f"{where}.field", str(err))
    name = Path(spec["source"]).name if spec.get("source") else "inline scene"
    if field == "exact":
        if layout_given:
            V.note(f"{where}: field: exact plans on the exact distances; the grid layout (origin/shape/cell_size/bounds) "
                   "is not used")
        sdf = geometry.primitive_field(geo)
        resolved = {"primitives": dict(prim, field="exact"), "source": spec.get("source")}
        resolved["geometry"] = geometry.to_plain(geo)      # what a stored result rebuilds its field from
        desc = prim.get("description") or f"{len(geo)} obstacle(s)"
        desc += f"; field: exact distances of {len(geo)} primitive(s), no grid"
        return SceneData(sdf, resolved, geo, name, desc, field="exact")
    pts = [p[:d] for p in extra_points if len(p) >= d]
    origin, shape, h = _grid(prim, geo, d, where, pts)
    if math.prod(shape) > 2_000_000 or any(g["type"] == "mesh" for g in geo):
        V.note(f"building the signed distance field of {where} on a {'x'.join(map(str, shape))} grid ...")
    sdf = geometry.build(geo, origin, shape, h)
    resolved = {"primitives": dict(prim, origin=origin, shape=shape, cell_size=h, field="grid"),
                "source": spec.get("source")}
    resolved["primitives"].pop("bounds", None)
    resolved["geometry"] = geometry.to_plain(geo)      # what a stored result rebuilds its grid from
    desc = prim.get("description") or f"{len(geo)} obstacle(s)"
    if prim.get("description"):
        desc += f"; field: grid {'×'.join(map(str, shape))} of {h:g}"
    else:
        desc += f" on a {'×'.join(map(str, shape))} grid of {h:g} (field: grid)"
    return SceneData(sdf, resolved, geo, name, desc, field="grid")
