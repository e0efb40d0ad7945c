"""Read a MoveIt planning scene (``moveit_msgs/PlanningScene`` as YAML) into posed primitives.

Supported form (what ``yaml.safe_load`` gives for a scene dumped from MoveIt, e.g. by
``ros2 topic echo /monitored_planning_scene``, or written by hand)::

    world:
      collision_objects:
        - id: table                           # required, unique
          header: {frame_id: world}           # the frame the pose is given in
          pose:                               # optional: the object's pose (MoveIt ≥ Noetic)
            position: {x: 0.6, y: 0.0, z: 0.0}
            orientation: {x: 0.0, y: 0.0, z: 0.0, w: 1.0}   # quaternion, order x, y, z, w
          primitives:                         # shape_msgs/SolidPrimitive
            - {type: box, dimensions: [0.8, 1.2, 0.04]}
          primitive_poses:                    # one per primitive, relative to `pose`
            - {position: {x: 0, y: 0, z: 0.4}, orientation: {w: 1}}
          meshes: [...]                       # shape_msgs/Mesh, inline (see below)
          mesh_poses: [...]
          operation: add                      # add (0), remove (1), append (2), move (3)

Also accepted: the same mapping without ``world:`` (a bare ``collision_objects:`` list), or the
list itself.

Conventions (MoveIt's):

- Primitive ``type``: ``box``, ``sphere``, ``cylinder``, ``cone`` (any case) or their message
  numbers 1, 2, 3, 4. ``dimensions``: BOX ``[x, y, z]`` (full edge lengths), SPHERE ``[radius]``,
  CYLINDER ``[height, radius]``, CONE ``[height, radius]``; cylinders and cones are centred on
  their pose with their height along its z axis, a cone's tip at +z.
- Poses: ``position {x, y, z}`` (missing components 0) and ``orientation {x, y, z, w}`` (missing
  components 0, normalised; a missing orientation is the identity, an all-zero one an error).
- When ``pose`` is given, ``primitive_poses`` and ``mesh_poses`` are relative to it (MoveIt ≥
  Noetic); without ``pose`` they are in the header frame. A missing ``primitive_poses`` list
  puts every primitive at the object's pose.
- Frames: everything is returned in the planning frame (``frame_id=`` or else the first object's
  ``header.frame_id``, or ``world``). An object in another frame is placed through the scene's
  ``fixed_frame_transforms`` (``geometry_msgs/TransformStamped``: ``header.frame_id`` the parent,
  ``child_frame_id``, ``transform {translation, rotation}``), chained as far as needed.
- ``operation`` (a name, a number, or the ``b'\\x00'`` form ``ros2 topic echo`` prints) is applied in
  list order: ``add`` replaces an object of the same id, ``append``
  adds shapes to it, ``move`` moves it rigidly to the new ``pose``, ``remove`` deletes it (an empty
  id removes every object).
- Meshes are supported in MoveIt's inline form, ``{vertices: [{x, y, z}, ...], triangles:
  [{vertex_indices: [i, j, k]}, ...]}``, and come back as ``trimesh.Trimesh`` objects in the
  planning frame in :attr:`PlanningScene.meshes`; they have no exact primitive distance, so a
  scene with meshes needs an SDF grid (``SDFGrid.from_mesh``). Mesh files (``package://`` or paths)
  are not part of the message and are refused.
- Planes (infinite half-spaces) are refused; the robot's attached objects (``robot_state``) and
  the octomap are skipped with a note. Other PlanningScene fields (allowed collision matrix,
  colours, padding) carry no world geometry and are ignored.

Every error is a ``ValueError`` naming the object, the key path and the fix.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass

import numpy as np

from ..sdf.primitives import Box, Cone, Cylinder, Sphere

__all__ = ["PlanningScene", "read_planning_scene", "load_planning_scene"]

#: shape_msgs/SolidPrimitive: type names, message numbers, and dimension names in order
SOLID_PRIMITIVES = {
    "box": (1, ("x", "y", "z")),
    "sphere": (2, ("radius",)),
    "cylinder": (3, ("height", "radius")),
    "cone": (4, ("height", "radius")),
}
_TYPE_BY_NUMBER = {num: name for name, (num, _) in SOLID_PRIMITIVES.items()}
#: moveit_msgs/CollisionObject operations
OPERATIONS = {"add": 0, "remove": 1, "append": 2, "move": 3}
_OPERATION_BY_NUMBER = {num: name for name, num in OPERATIONS.items()}

_SCENE_KEYS = {"name", "robot_state", "robot_model_name", "fixed_frame_transforms", "allowed_collision_matrix",
               "link_padding", "link_scale", "object_colors", "world", "is_diff", "collision_objects"}
_WORLD_KEYS = {"collision_objects", "octomap"}
_OBJECT_KEYS = {"id", "header", "pose", "type", "primitives", "primitive_poses", "meshes", "mesh_poses", "planes",
                "plane_poses", "subframe_names", "subframe_poses", "operation"}


@dataclass(frozen=True)
class PlanningScene:
    """The world geometry of a MoveIt planning scene, in its planning frame.

    Attributes:
        frame_id: the planning frame everything is expressed in.
        primitives: Box / Sphere / Cylinder / Cone of :mod:`torch_gvimp.sdf.primitives`, in
            object order and, within an object, in the order of its ``primitives``.
        primitive_ids: the object id of each primitive (same length).
        meshes: ``trimesh.Trimesh`` of the objects' inline meshes, in the planning frame.
        mesh_ids: the object id of each mesh.
        notes: one line per thing that was read but skipped.
    """

    frame_id: str
    primitives: tuple
    primitive_ids: tuple
    meshes: tuple
    mesh_ids: tuple
    notes: tuple


class _Where:
    """Error context: the key path of an entry and the object id it belongs to."""

    def __init__(self, base, object_id, what="collision object"):
        self.base, self.id, self.what = base, object_id, what

    def path(self, key=""):
        return f"{self.base}.{key}" if key else self.base

    def fail(self, key, problem, fix):
        who = f"{self.what} {self.id!r}" if self.id is not None else f"a {self.what}"
        raise ValueError(f"{who} at {self.path(key)}: {problem}. Fix: {fix}.")


def _number(value, where, key, fix):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        where.fail(key, f"expected a number, got {value!r}", fix)
    v = float(value)
    if not math.isfinite(v):
        where.fail(key, f"expected a finite number, got {value!r}", fix)
    return v


def _mapping(value, where, key, allowed, example):
    if not isinstance(value, dict):
        where.fail(key, f"expected a mapping like {example}, got {value!r}", f"write it as {example}")
    unknown = sorted(set(value) - set(allowed))
    if unknown:
        where.fail(key, f"unknown key(s) {unknown} (known: {sorted(allowed)})", "remove or rename them")
    return value


def _transform(pose, where, key):
    """4 × 4 homogeneous transform of a geometry_msgs/Pose (or Transform) mapping."""
    if pose is None:
        return np.eye(4)
    pos_key, rot_key = ("translation", "rotation") if ("translation" in pose or "rotation" in pose) else (
        "position", "orientation")
    _mapping(pose, where, key, (pos_key, rot_key), f"{{{pos_key}: {{x: 0, y: 0, z: 0}}, {rot_key}: {{x: 0, y: 0, z: 0, w: 1}}}}")
    T = np.eye(4)
    pos = pose.get(pos_key) or {}
    _mapping(pos, where, f"{key}.{pos_key}", ("x", "y", "z"), "{x: 0.5, y: 0.0, z: 0.2}")
    T[:3, 3] = [_number(pos.get(a, 0.0), where, f"{key}.{pos_key}.{a}", "give the coordinate in metres")
                for a in "xyz"]
    if rot_key in pose and pose[rot_key] is not None:
        q = pose[rot_key]
        _mapping(q, where, f"{key}.{rot_key}", ("x", "y", "z", "w"), "{x: 0, y: 0, z: 0, w: 1}")
        x, y, z, w = (_number(q.get(a, 0.0), where, f"{key}.{rot_key}.{a}",
                              "give the quaternion components x, y, z, w as numbers") for a in "xyzw")
        n = math.sqrt(x * x + y * y + z * z + w * w)
        if n == 0.0:
            where.fail(f"{key}.{rot_key}", "the quaternion (x, y, z, w) = (0, 0, 0, 0) has zero length and names "
                       "no rotation", "give a unit quaternion; {x: 0, y: 0, z: 0, w: 1} (or leaving orientation "
                       "out) is no rotation")
        x, y, z, w = x / n, y / n, z / n, w / n
        T[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    return T


def _frame_name(name):
    return str(name).lstrip("/") if name is not None else ""


class _Frames:
    """Transforms from named frames to the planning frame, through fixed_frame_transforms."""

    def __init__(self, planning, transforms):
        self.planning = planning
        self.edges = {}                            # frame -> [(neighbour, T_frame_neighbour)]
        for i, tf in enumerate(transforms or []):
            where = _Where(f"fixed_frame_transforms[{i}]", None, "frame transform")
            _mapping(tf, where, "", ("header", "child_frame_id", "transform"),
                     "{header: {frame_id: world}, child_frame_id: table, transform: {translation: ..., rotation: ...}}")
            parent = _frame_name((tf.get("header") or {}).get("frame_id"))
            child = _frame_name(tf.get("child_frame_id"))
            if not parent or not child:
                where.fail("", "needs header.frame_id (the parent) and child_frame_id", "name both frames")
            T = _transform(tf.get("transform"), where, "transform")   # child frame in the parent frame
            self.edges.setdefault(parent, []).append((child, T))
            self.edges.setdefault(child, []).append((parent, np.linalg.inv(T)))

    def to_planning(self, frame, where):
        """T_planning_frame: (4, 4)."""
        frame = frame or self.planning
        if frame == self.planning:
            return np.eye(4)
        # breadth-first from the planning frame: T maps the reached frame into the planning frame
        seen = {self.planning: np.eye(4)}
        todo = [self.planning]
        while todo:
            f = todo.pop(0)
            for nb, T in self.edges.get(f, []):
                if nb not in seen:
                    seen[nb] = seen[f] @ T
                    todo.append(nb)
        if frame not in seen:
            where.fail("header.frame_id", f"frame {frame!r} is not the planning frame {self.planning!r} and no "
                       "fixed_frame_transforms entry connects the two",
                       f"give the object in {self.planning!r}, or add a fixed_frame_transforms entry from "
                       f"{self.planning!r} to {frame!r} (or plan in {frame!r}: frame_id={frame!r})")
        return seen[frame]


def _primitive(item, where, key):
    """(type name, dimensions) of one shape_msgs/SolidPrimitive mapping, checked."""
    example = "{type: box, dimensions: [0.1, 0.2, 0.3]}"
    _mapping(item, where, key, ("type", "dimensions"), example)
    kind = item.get("type")
    if isinstance(kind, str) and kind.strip().lower() in SOLID_PRIMITIVES:
        name = kind.strip().lower()
    elif isinstance(kind, int) and not isinstance(kind, bool) and kind in _TYPE_BY_NUMBER:
        name = _TYPE_BY_NUMBER[kind]
    else:
        extra = " (PRISM, type 5, is not supported)" if kind in (5, "prism", "PRISM") else ""
        where.fail(f"{key}.type", f"unknown primitive type {kind!r}{extra}",
                   "use box (1), sphere (2), cylinder (3) or cone (4); give other shapes as inline meshes")
    names = SOLID_PRIMITIVES[name][1]
    dims = item.get("dimensions")
    if not isinstance(dims, (list, tuple)) or len(dims) != len(names):
        got = str(list(dims)) if isinstance(dims, (list, tuple)) else repr(dims)
        where.fail(f"{key}.dimensions", f"a {name} takes {len(names)} dimension(s) [{', '.join(names)}], got {got}",
                   f"give dimensions: [{', '.join(names)}] (MoveIt's SolidPrimitive order)")
    vals = []
    for j, (v, n) in enumerate(zip(dims, names)):
        v = _number(v, where, f"{key}.dimensions[{j}]", f"give the {name}'s {n} in metres")
        if v <= 0:
            where.fail(f"{key}.dimensions[{j}]", f"the {name}'s {n} must be > 0, got {v}",
                       f"give a positive {n} in metres")
        vals.append(v)
    return name, vals


def _make(name, dims, T):
    pos, rot = T[:3, 3], T[:3, :3]
    if name == "box":
        return Box(size=dims, position=pos, rotation=rot)
    if name == "sphere":
        return Sphere(radius=dims[0], position=pos, rotation=rot)
    if name == "cylinder":
        return Cylinder(radius=dims[1], length=dims[0], position=pos, rotation=rot)
    return Cone(radius=dims[1], height=dims[0], position=pos, rotation=rot)


def _mesh(item, where, key, T):
    import trimesh

    example = "{vertices: [{x: 0, y: 0, z: 0}, ...], triangles: [{vertex_indices: [0, 1, 2]}, ...]}"
    if isinstance(item, str) or (isinstance(item, dict) and ({"resource", "file", "filename", "uri"} & set(item))):
        where.fail(key, "mesh files are not part of a planning-scene message; only inline meshes are read",
                   f"give the mesh inline as {example}, or add it to a torch_gvimp scene file as a mesh: obstacle")
    _mapping(item, where, key, ("vertices", "triangles"), example)
    verts, tris = item.get("vertices") or [], item.get("triangles") or []
    if not isinstance(verts, list) or not isinstance(tris, list) or len(verts) < 3 or len(tris) < 1:
        where.fail(key, f"a mesh needs at least 3 vertices and 1 triangle, got {len(verts)} and {len(tris)}",
                   f"write it as {example}")
    v = np.array([[_number((p or {}).get(a, 0.0) if isinstance(p, dict) else None, where, f"{key}.vertices[{i}].{a}",
                           "give each vertex as {x, y, z}") for a in "xyz"] for i, p in enumerate(verts)])
    f = []
    for i, t in enumerate(tris):
        idx = t.get("vertex_indices") if isinstance(t, dict) else None
        if (not isinstance(idx, list) or len(idx) != 3
                or not all(isinstance(j, int) and not isinstance(j, bool) and 0 <= j < len(v) for j in idx)):
            where.fail(f"{key}.triangles[{i}].vertex_indices", f"expected 3 vertex indices in [0, {len(v) - 1}], "
                       f"got {idx!r}", "index the vertices list from 0")
        f.append(idx)
    mesh = trimesh.Trimesh(vertices=v, faces=np.array(f), process=False)
    mesh.apply_transform(T)
    return mesh


def _operation(value, where):
    if value is None:
        return "add"
    if isinstance(value, str) and value.strip().lower() in OPERATIONS:
        return value.strip().lower()
    if isinstance(value, int) and not isinstance(value, bool) and value in _OPERATION_BY_NUMBER:
        return _OPERATION_BY_NUMBER[value]
    # `ros2 topic echo` prints the message's byte field as a Python bytes literal, e.g. b'\x00'
    if isinstance(value, str) and re.fullmatch(r"b'\\x0[0-3]'", value.strip()):
        return _OPERATION_BY_NUMBER[int(value.strip()[-2])]
    where.fail("operation", f"unknown operation {value!r}", "use add (0), remove (1), append (2) or move (3)")


def _poses(obj, where, key, count, what):
    poses = obj.get(key)
    if poses is None:
        return [None] * count
    if not isinstance(poses, list) or len(poses) != count:
        n = len(poses) if isinstance(poses, list) else repr(poses)
        where.fail(key, f"{count} {what} but {n} poses", f"give one pose per entry of {what} (or leave {key} out "
                   "to put them all at the object's pose)")
    return poses


def read_planning_scene(data, frame_id: str | None = None) -> PlanningScene:
    """The world geometry of a MoveIt planning scene given as the mapping YAML loads.

    Each primitive is placed at ``T = T_planning←header · T_pose · T_primitive_pose`` (the
    object's ``pose`` is the identity when absent); see the module docstring for the accepted
    form and conventions.

    Args:
        data: ``{world: {collision_objects: [...]}, ...}``, ``{collision_objects: [...]}`` or the
            list of collision objects.
        frame_id: the planning frame (default: the first object's ``header.frame_id``, else
            ``world``).

    Returns:
        the :class:`PlanningScene`.

    Example:
        >>> from torch_gvimp.scenes.moveit import read_planning_scene
        >>> scene = read_planning_scene({"world": {"collision_objects": [{
        ...     "id": "can", "header": {"frame_id": "world"},
        ...     "pose": {"position": {"x": 0.5, "y": 0.0, "z": 0.4}, "orientation": {"w": 1.0}},
        ...     "primitives": [{"type": "cylinder", "dimensions": [0.12, 0.03]}],
        ...     "primitive_poses": [{"position": {"z": 0.06}}]}]}})
        >>> scene.primitives[0].radius, scene.primitives[0].length, scene.primitives[0].position
        (0.03, 0.12, (0.5, 0.0, 0.46))
    """
    notes = []
    prefix = ""
    transforms = None
    if isinstance(data, list):
        objects = data
    elif isinstance(data, dict):
        unknown = sorted(set(data) - _SCENE_KEYS)
        if unknown:
            raise ValueError(f"planning scene: unknown top-level key(s) {unknown}. Fix: a MoveIt planning scene has "
                             "world: {collision_objects: [...]} (and optionally name, robot_state, "
                             "fixed_frame_transforms, ...); a bare collision_objects: list is also accepted.")
        if "world" in data and "collision_objects" in data:
            raise ValueError("planning scene: has both world: and a top-level collision_objects:. Fix: put every "
                             "collision object under world: collision_objects:.")
        transforms = data.get("fixed_frame_transforms")
        if transforms is not None and not isinstance(transforms, list):
            raise ValueError(f"planning scene: fixed_frame_transforms must be a list, got {transforms!r}. Fix: give "
                             "a list of {header: {frame_id: parent}, child_frame_id: child, transform: {...}}.")
        attached = (data.get("robot_state") or {}).get("attached_collision_objects") if isinstance(
            data.get("robot_state"), dict) else None
        if attached:
            notes.append(f"skipped robot_state.attached_collision_objects ({len(attached)} object(s) attached to "
                         "the robot): the planner models the world only")
        if "world" in data:
            world = data["world"] or {}
            if not isinstance(world, dict) or set(world) - _WORLD_KEYS:
                raise ValueError(f"planning scene: world: must be a mapping with collision_objects (and octomap), got "
                                 f"{world!r:.200}. Fix: write world: {{collision_objects: [...]}}.")
            if world.get("octomap"):
                notes.append("skipped world.octomap: octree occupancy is not read; give the obstacles as collision "
                             "objects")
            objects = world.get("collision_objects")
            prefix = "world."
        else:
            objects = data.get("collision_objects")
        objects = [] if objects is None else objects
    else:
        raise ValueError(f"planning scene: expected a mapping (world: collision_objects: ...) or a list of collision "
                         f"objects, got {type(data).__name__}. Fix: load the YAML file and pass what it holds.")
    if not isinstance(objects, list):
        raise ValueError(f"planning scene: {prefix}collision_objects must be a list, got {objects!r:.200}. "
                         "Fix: write one '- id: ...' entry per object.")

    if frame_id is None:
        first = next((o.get("header") for o in objects if isinstance(o, dict) and o.get("header")), None)
        frame_id = _frame_name(first.get("frame_id")) if isinstance(first, dict) else ""
        frame_id = frame_id or "world"
    frames = _Frames(_frame_name(frame_id), transforms)

    scene = {}        # id -> {"T": object pose in the planning frame, "shapes": [...], "meshes": [...]}
    for i, obj in enumerate(objects):
        where = _Where(f"{prefix}collision_objects[{i}]", obj.get("id") if isinstance(obj, dict) else None)
        if not isinstance(obj, dict):
            where.fail("", f"expected a mapping with id, header, pose, primitives, primitive_poses, got {obj!r:.200}",
                       "write each object as a mapping")
        _mapping(obj, where, "", _OBJECT_KEYS, "{id: box1, header: {frame_id: world}, primitives: [...], ...}")
        oid = obj.get("id")
        op = _operation(obj.get("operation"), where)
        if op == "remove":
            if oid in (None, ""):
                scene.clear()
            elif oid in scene:
                del scene[oid]
            else:
                notes.append(f"{where.path()}: remove of {oid!r}, which is not in the scene, did nothing")
            continue
        if not isinstance(oid, str) or not oid:
            where.fail("id", f"needs a non-empty string id, got {oid!r}", "name the object, e.g. id: table")
        header = obj.get("header") or {}
        _mapping(header, where, "header", ("frame_id", "stamp", "seq"), "{frame_id: world}")
        T_frame = frames.to_planning(_frame_name(header.get("frame_id")), where)
        T_obj = T_frame @ _transform(obj.get("pose"), where, "pose")
        if op == "move":
            if oid not in scene:
                where.fail("operation", f"move of {oid!r}, which is not in the scene", "add the object first")
            entry = scene[oid]
            delta = T_obj @ np.linalg.inv(entry["T"])
            entry["T"] = T_obj
            entry["shapes"] = [(name, dims, delta @ T) for name, dims, T in entry["shapes"]]
            for mesh in entry["meshes"]:
                mesh.apply_transform(delta)
            if obj.get("primitives") or obj.get("meshes"):
                notes.append(f"{where.path()}: move of {oid!r} ignores the shapes it lists (as MoveIt does); "
                             "use append to add shapes")
            continue
        prims = obj.get("primitives") or []
        meshes = obj.get("meshes") or []
        if not isinstance(prims, list) or not isinstance(meshes, list):
            where.fail("primitives", "primitives and meshes must be lists", "write one '- type: ...' entry per shape")
        if obj.get("planes"):
            where.fail("planes", "planes (infinite half-spaces) are not supported",
                       "model the floor or wall as a thin box")
        shapes = []
        for j, (item, pose) in enumerate(zip(prims, _poses(obj, where, "primitive_poses", len(prims), "primitives"))):
            name, dims = _primitive(item, where, f"primitives[{j}]")
            shapes.append((name, dims, T_obj @ _transform(pose, where, f"primitive_poses[{j}]")))
        mesh_list = [_mesh(item, where, f"meshes[{j}]", T_obj @ _transform(pose, where, f"mesh_poses[{j}]"))
                     for j, (item, pose) in enumerate(zip(meshes, _poses(obj, where, "mesh_poses", len(meshes), "meshes")))]
        if op == "append" and oid in scene:
            scene[oid]["shapes"] += shapes
            scene[oid]["meshes"] += mesh_list
        else:
            if op == "add" and oid in scene:
                notes.append(f"{where.path()}: object {oid!r} added again; the later one replaces the earlier")
                del scene[oid]
            if not shapes and not mesh_list:
                notes.append(f"{where.path()}: object {oid!r} has no primitives or meshes")
            scene[oid] = {"T": T_obj, "shapes": shapes, "meshes": mesh_list}

    primitives, primitive_ids, meshes, mesh_ids = [], [], [], []
    for oid, entry in scene.items():
        for name, dims, T in entry["shapes"]:
            primitives.append(_make(name, dims, T))
            primitive_ids.append(oid)
        meshes += entry["meshes"]
        mesh_ids += [oid] * len(entry["meshes"])
    return PlanningScene(frames.planning, tuple(primitives), tuple(primitive_ids), tuple(meshes), tuple(mesh_ids),
                         tuple(notes))


def read_yaml_message(path, what: str, read):
    """``read(data)`` of the YAML file at ``path`` holding a message (``what``: its name in
    messages, e.g. "planning-scene"); every error names the file."""
    import yaml

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no {what} file at {path!r}. Fix: check the path.")
    with open(path) as fh:
        try:
            data = yaml.safe_load(fh)
        except yaml.YAMLError as err:
            raise ValueError(f"{path}: not valid YAML ({err}). Fix: check the indentation and colons.") from None
    try:
        return read(data)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None


def load_planning_scene(path, frame_id: str | None = None) -> PlanningScene:
    """:func:`read_planning_scene` of a YAML file (errors name the file)."""
    return read_yaml_message(path, "planning-scene", lambda data: read_planning_scene(data, frame_id))
