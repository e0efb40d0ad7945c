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


GRID_KEYS = ("origin", "shape", "cell_size", "bounds", "obstacles", "description")


def primitives_spec(data, base_dir, label):
    misplaced = [k for k in data if k in V.TOP_KEYS and k not in GRID_KEYS]
    if misplaced:
        V.fail(label, f"has the problem-file key(s) {', '.join(misplaced)}; this looks like a problem file: run "
                     "`torch-gvimp plan FILE` with it, and give scene: a scene name, a scene file or obstacles")
    V.check_keys(data, GRID_KEYS, label, "scene key")
    out = {k: data[k] for k in ("origin", "shape", "cell_size", "bounds", "description") if k in data}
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
            V.fail(where, f"an obstacle is one of box:, sphere: or mesh: with its parameters, got keys {list(item)}")
        kind = "sphere" if kind == "circle" else kind
        if kind not in OBSTACLE_KEYS:
            V.fail(where, f"unknown obstacle type {kind!r}{V.suggest(kind, OBSTACLE_KEYS)}; use box, sphere (circle) or mesh")
        if not isinstance(params, dict):
            V.fail(where, f"the {kind} needs a mapping of parameters ({', '.join(OBSTACLE_KEYS[kind])}), got {params!r}")
        V.check_keys(params, OBSTACLE_KEYS[kind], f"{where}.{kind}", f"{kind} parameter")
        params = dict(params)
        if kind == "mesh":
            if "file" not in params:
                V.fail(f"{where}.mesh", "needs file: (the path of an .stl/.obj/.ply mesh)")
            params["file"] = resolve(params["file"], base_dir)
            if not os.path.isfile(params["file"]):
                raise FileNotFoundError(f"{where}.mesh.file: mesh file not found: {params['file']}; check the path "
                                        "(relative to the file that names it)")
        items.append({"type": kind, **params})
    out["obstacles"] = items
    return out


def _parse_box(it, where):
    if "center" not in it or "size" not in it:
        V.fail(where, "needs center: and size: (full edge lengths), e.g. {center: [0, 0], size: [2, 1]}")
    c = np.array(V.vector(it["center"], f"{where}.center"))
    s = np.array(V.vector(it["size"], f"{where}.size", len(c)))
    if len(c) not in (2, 3):
        V.fail(f"{where}.center", f"needs 2 (2-D scene) or 3 (3-D scene) coordinates, got {len(c)}")
    if (s <= 0).any():
        V.fail(f"{where}.size", f"edge lengths must be > 0, got {s.tolist()}")
    if "angle" in it and "rpy" in it:
        V.fail(where, "give angle: (2-D) or rpy: (3-D), not both")
    if "angle" in it:
        if len(c) != 2:
            V.fail(f"{where}.angle", "angle: rotates 2-D boxes; use rpy: [roll, pitch, yaw] in 3-D")
        rot = geometry.rotation_2d(V.number(it["angle"], f"{where}.angle"))
    elif "rpy" in it:
        if len(c) != 3:
            V.fail(f"{where}.rpy", "rpy: rotates 3-D boxes; use angle: (radians) in 2-D")
        rot = geometry.rotation_rpy(V.vector(it["rpy"], f"{where}.rpy", 3))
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


def _parse_mesh(it, where):
    import trimesh
    try:
        mesh = trimesh.load(it["file"], force="mesh")
    except Exception as err:
        V.fail(f"{where}.file", f"mesh file {it['file']} could not be loaded ({type(err).__name__}: {err}); "
                                "give an .stl/.obj/.ply file with triangles")
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        V.fail(f"{where}.file", f"mesh file {it['file']} has no triangles; give a triangle mesh")
    pos = np.array(V.vector(it.get("position", [0, 0, 0]), f"{where}.position", 3))
    rot = geometry.rotation_rpy(V.vector(it.get("rpy", [0, 0, 0]), f"{where}.rpy", 3))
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
    return {"type": "mesh", "mesh": mesh, "file": it["file"], "transform": T}, 3


#: obstacle kind → (its parameter keys, parser (entry, label) → (geometry dict, dimension))
OBSTACLE_PARSERS = {
    "box": (("center", "size", "angle", "rpy"), _parse_box),
    "sphere": (("center", "radius"), _parse_sphere),
    "mesh": (("file", "position", "rpy", "scale"), _parse_mesh),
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
    pts = [p[:d] for p in extra_points if len(p) >= d]
    origin, shape, h = _grid(prim, geo, d, where, pts)
    if math.prod(shape) > 2_000_000 or any(g["type"] == "mesh" for g in geo):
        V.note(f"building the signed distance field of {where} on a {'x'.join(map(str, shape))} grid ...")
    sdf = geometry.build(geo, origin, shape, h)
    resolved = {"primitives": dict(prim, origin=origin, shape=shape, cell_size=h), "source": spec.get("source")}
    resolved["primitives"].pop("bounds", None)
    resolved["geometry"] = geometry.to_plain(geo)      # what a stored result rebuilds its grid from
    name = Path(spec["source"]).name if spec.get("source") else "inline scene"
    desc = prim.get("description") or f"{len(geo)} obstacle(s) on a {'×'.join(map(str, shape))} grid of {h:g}"
    return SceneData(sdf, resolved, geo, name, desc)
