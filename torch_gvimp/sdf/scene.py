"""Scene geometry to a signed distance grid: obstacle kinds, their bounds, grid sizing, the values.

A scene is a list of obstacles, each a dict with a ``type`` and its checked parameters (NumPy
arrays, world frame):

- ``box``: ``center`` (d,), ``size`` (d,) full edge lengths, ``rotation`` (d, d) body → world;
- ``sphere``: ``center`` (d,), ``radius``;
- ``cylinder``, ``capsule`` (3-D): ``center`` (3,), ``radius``, ``length`` along the z axis of
  ``rotation`` (3, 3) body → world (a capsule's segment; its caps add ``radius`` at each end);
- ``cone`` (3-D, MoveIt's): ``center`` (3,), ``radius`` of the base at local z = −height/2,
  ``height``, its tip at local z = +height/2, ``rotation`` (3, 3);
- ``mesh``: ``mesh`` (a trimesh.Trimesh in the world frame), with either ``file`` and
  ``transform`` (4, 4) it was made from, or (an inline mesh, e.g. from a MoveIt scene) no file:
  its world-frame vertices and faces are what is stored.

Each kind is one :class:`ObstacleKind` in :data:`KINDS`: its bounding box, either its exact
signed distance at points (boxes, spheres, cylinders, capsules, cones, the formulas of
:mod:`torch_gvimp.sdf.primitives`) or none (meshes, which go through
:func:`torch_gvimp.sdf.builders.mesh_grid_values`), and its posed primitive when it has one.
Adding a kind is one entry here plus its parser in :mod:`torch_gvimp.config.scenes`. The union
of obstacles is the minimum of their distances (positive outside, negative inside).

The field of a scene (:func:`choose_field`): an :class:`SDFGrid` (``grid``) or, when every
obstacle is a primitive, the exact :class:`~torch_gvimp.sdf.primitives.PrimitiveSDF` evaluated
at the sphere centres with no grid at all (``exact``); ``auto`` picks exact for 3-D scenes of
primitives only whose grid layout is not given, the grid otherwise (see :func:`choose_field` for
the measurements behind the rule).

:func:`to_plain` / :func:`from_plain` turn a scene into JSON-ready data and back (a stored result
rebuilds its grid from it without the problem-file parser).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch

from .builders import box_signed_distance, sphere_signed_distance
from .grid import SDFGrid

__all__ = ["ObstacleKind", "KINDS", "FIELDS", "rotation_2d", "rotation_rpy", "rotation_quaternion",
           "quaternion_from_rotation", "bounds", "auto_grid", "grid_values", "build", "primitive_field",
           "choose_field", "primitive_obstacles", "drawing_grid", "to_plain", "from_plain", "box_obstacles", "SceneData"]


def rotation_2d(angle: float) -> np.ndarray:
    """(2, 2) rotation by ``angle`` radians."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def rotation_rpy(rpy) -> np.ndarray:
    """(3, 3) R = Rz(yaw) Ry(pitch) Rx(roll), URDF's fixed-axis roll–pitch–yaw."""
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def rotation_quaternion(q) -> np.ndarray:
    """(3, 3) rotation of the quaternion ``q = [x, y, z, w]`` (ROS/MoveIt order), normalised
    first; a zero quaternion is a ValueError (see
    :func:`~torch_gvimp.sdf.primitives.rotation_from_quaternion`)."""
    from .primitives import rotation_from_quaternion
    return rotation_from_quaternion(*[float(v) for v in q]).numpy()


def quaternion_from_rotation(R) -> np.ndarray:
    """Unit quaternion [x, y, z, w] (w ≥ 0) of a (3, 3) rotation R, by the largest of the four
    diagonal combinations (4w² = 1 + tr R, 4x² = 1 + R₀₀ − R₁₁ − R₂₂, ...) so no division is by a
    small number."""
    R = np.asarray(R, dtype=np.float64)
    tr = np.trace(R)
    cand = [1 + tr, 1 + R[0, 0] - R[1, 1] - R[2, 2], 1 - R[0, 0] + R[1, 1] - R[2, 2], 1 - R[0, 0] - R[1, 1] + R[2, 2]]
    k = int(np.argmax(cand))
    s = 2.0 * math.sqrt(max(cand[k], 0.0))            # 4·(the largest component)
    if k == 0:
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, s / 4]
    elif k == 1:
        q = [s / 4, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif k == 2:
        q = [(R[0, 1] + R[1, 0]) / s, s / 4, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, s / 4, (R[1, 0] - R[0, 1]) / s]
    q = np.asarray(q)
    return -q if q[3] < 0 else q


def _box_bounds(g):
    half = np.abs(g["rotation"]) @ (g["size"] / 2)
    return g["center"] - half, g["center"] + half


def _box_distance(g, pts):
    d = pts.shape[-1]
    c = torch.as_tensor(g["center"], dtype=torch.float64)
    local = (pts - c) @ torch.as_tensor(g["rotation"], dtype=torch.float64)
    return box_signed_distance(local, torch.zeros(1, d, dtype=torch.float64),
                               torch.as_tensor(g["size"], dtype=torch.float64)[None])


def _sphere_bounds(g):
    return g["center"] - g["radius"], g["center"] + g["radius"]


def _sphere_distance(g, pts):
    c = torch.as_tensor(g["center"], dtype=torch.float64)
    return sphere_signed_distance(pts, c[None], torch.tensor([g["radius"]], dtype=torch.float64))


def _box_primitive(g):
    from .primitives import Box
    return Box(size=g["size"], position=g["center"], rotation=g["rotation"])


def _sphere_primitive(g):
    from .primitives import Sphere
    return Sphere(radius=g["radius"], position=g["center"])


def _cylinder_primitive(g):
    from .primitives import Cylinder
    return Cylinder(radius=g["radius"], length=g["length"], position=g["center"], rotation=g["rotation"])


def _capsule_primitive(g):
    from .primitives import Capsule
    return Capsule(radius=g["radius"], length=g["length"], position=g["center"], rotation=g["rotation"])


def _cone_primitive(g):
    from .primitives import Cone
    return Cone(radius=g["radius"], height=g["height"], position=g["center"], rotation=g["rotation"])


def _primitive_bounds(make):
    def bounds_of(g):
        from .primitives import PrimitiveSDF
        lo, hi = PrimitiveSDF([make(g)]).bounds
        return lo.numpy(), hi.numpy()
    return bounds_of


def _primitive_distance(make):
    def distance(g, pts):
        from .primitives import PrimitiveSDF
        return PrimitiveSDF([make(g)])(pts.to(torch.float64))
    return distance


def _mesh_bounds(g):
    return g["mesh"].bounds[0], g["mesh"].bounds[1]


@dataclass(frozen=True)
class ObstacleKind:
    """One kind of obstacle: ``bounds(g) → (lo (d,), hi (d,))`` and ``distance(g, points (..., d)
    float64) → (...)`` the exact signed distance, or None when the kind has its own grid builder
    (meshes); ``plain``/``unplain`` convert its parameters to JSON data and back."""

    bounds: Callable
    distance: Callable | None
    plain: Callable
    unplain: Callable
    #: g → its :mod:`torch_gvimp.sdf.primitives` object (Box, Sphere, ...), None for kinds
    #: without one (meshes): only scenes of such kinds can skip the grid
    primitive: Callable | None = None


def _arrays_plain(g):
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in g.items()}


def _arrays_unplain(g):
    return {k: (np.asarray(v, dtype=np.float64) if isinstance(v, list) else v) for k, v in g.items()}


def _mesh_plain(g):
    if g.get("file") is None:       # an inline mesh: its world-frame triangles are the description
        return {"type": "mesh", "vertices": np.asarray(g["mesh"].vertices).tolist(),
                "faces": np.asarray(g["mesh"].faces).tolist()}
    return {"type": "mesh", "file": g["file"], "transform": np.asarray(g["transform"]).tolist()}


def _mesh_unplain(g):
    import trimesh
    if "vertices" in g:
        mesh = trimesh.Trimesh(np.asarray(g["vertices"], dtype=np.float64), np.asarray(g["faces"], dtype=np.int64),
                               process=False)
        return {"type": "mesh", "mesh": mesh, "file": None, "transform": np.eye(4)}
    mesh = trimesh.load(g["file"], force="mesh").copy()
    T = np.asarray(g["transform"], dtype=np.float64)
    mesh.apply_transform(T)
    return {"type": "mesh", "mesh": mesh, "file": g["file"], "transform": T}


KINDS = {
    "box": ObstacleKind(_box_bounds, _box_distance, _arrays_plain, _arrays_unplain, _box_primitive),
    "sphere": ObstacleKind(_sphere_bounds, _sphere_distance, _arrays_plain, _arrays_unplain, _sphere_primitive),
    "cylinder": ObstacleKind(_primitive_bounds(_cylinder_primitive), _primitive_distance(_cylinder_primitive),
                             _arrays_plain, _arrays_unplain, _cylinder_primitive),
    "capsule": ObstacleKind(_primitive_bounds(_capsule_primitive), _primitive_distance(_capsule_primitive),
                            _arrays_plain, _arrays_unplain, _capsule_primitive),
    "cone": ObstacleKind(_primitive_bounds(_cone_primitive), _primitive_distance(_cone_primitive),
                         _arrays_plain, _arrays_unplain, _cone_primitive),
    "mesh": ObstacleKind(_mesh_bounds, None, _mesh_plain, _mesh_unplain),
}

#: values of a scene's ``field:`` key
FIELDS = ("auto", "grid", "exact")


def bounds(geo) -> tuple[list, list]:
    """Lower and upper corners of every obstacle's bounding box (two lists of (d,) arrays)."""
    lo, hi = [], []
    for g in geo:
        a, b = KINDS[g["type"]].bounds(g)
        lo.append(a)
        hi.append(b)
    return lo, hi


def auto_grid(lo, hi, d: int, cell_size: float | None = None):
    """(origin, shape) of a grid over the box [lo, hi] (d,) with node spacing ``cell_size``
    (default: the longest side / 300 in 2-D, / 120 in 3-D): (origin list, shape list, h)."""
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    h = float((hi - lo).max()) / (300 if d == 2 else 120) if cell_size is None else cell_size
    shape = [max(2, int(math.ceil((hi[a] - lo[a]) / h - 1e-9)) + 1) for a in range(d)]
    return lo.tolist(), shape, float(h)


def padded_bounds(geo, extra_points=()):
    """The bounding box of the obstacles and ``extra_points`` (each (d,)), padded by half its
    longest side (at least 1 mm) on every side: (lo, hi), or None when there is nothing."""
    los, his = bounds(geo)
    pts = [np.asarray(p, dtype=np.float64) for p in extra_points]
    los += pts
    his += pts
    if not los:
        return None
    lo, hi = np.min(los, 0), np.max(his, 0)
    pad = max(0.5 * float((hi - lo).max()), 1e-3)
    return lo - pad, hi + pad


def _node_chunks(origin, shape, h, max_nodes=1 << 21):
    """Yield (slice along axis 0, node coordinates (k, ..., d) float64) chunk by chunk."""
    d = len(shape)
    axes = [torch.as_tensor(origin[a] + h * np.arange(shape[a]), dtype=torch.float64) for a in range(d)]
    per_slab = max(1, math.prod(shape[1:]))
    step = max(1, max_nodes // per_slab)
    for i0 in range(0, shape[0], step):
        sl = slice(i0, min(shape[0], i0 + step))
        grids = torch.meshgrid(axes[0][sl], *axes[1:], indexing="ij")
        yield sl, torch.stack(grids, -1)


def grid_values(geo, origin, shape, h) -> torch.Tensor:
    """Signed distance of the union of ``geo`` at every node of the grid: float64 ``shape``.

    Axis-aligned boxes go through :meth:`SDFGrid.from_boxes` (exact box distances), other kinds
    with an exact distance are evaluated node chunk by node chunk, meshes by
    :func:`~torch_gvimp.sdf.builders.mesh_grid_values`; an empty scene is free everywhere (every
    node farther than twice the grid's diagonal)."""
    d = len(shape)
    values = None
    aligned = [g for g in geo if g["type"] == "box" and np.allclose(g["rotation"], np.eye(d))]
    if aligned:
        values = SDFGrid.from_boxes([g["center"].tolist() for g in aligned], [g["size"].tolist() for g in aligned],
                                    origin=origin, shape=shape, cell_size=h).values.clone()
    others = [g for g in geo if KINDS[g["type"]].distance is not None and not any(g is a for a in aligned)]
    if others:
        # every posed primitive in one batched PrimitiveSDF (its compiled kernel on a CPU skips
        # the primitives that cannot be nearest); kinds without a primitive one by one
        field_of = primitive_field([g for g in others if KINDS[g["type"]].primitive is not None])
        rest = [g for g in others if KINDS[g["type"]].primitive is None]
        v = torch.full(tuple(shape), math.inf, dtype=torch.float64)
        with torch.no_grad():
            for sl, pts in _node_chunks(origin, shape, h):
                best = v[sl] if field_of is None else torch.minimum(v[sl], field_of(pts))
                for g in rest:
                    best = torch.minimum(best, KINDS[g["type"]].distance(g, pts))
                v[sl] = best
        values = v if values is None else torch.minimum(values, v)
    meshes = [g["mesh"] for g in geo if g["type"] == "mesh"]
    if meshes:
        from .builders import mesh_grid_values
        v = torch.from_numpy(mesh_grid_values(meshes, np.asarray(origin), tuple(shape), h))
        values = v if values is None else torch.minimum(values, v)
    if values is None:       # no obstacles: every node is free, farther than the grid's diagonal
        diag = h * math.sqrt(sum((s - 1) ** 2 for s in shape))
        values = torch.full(tuple(shape), 2 * diag + 1.0, dtype=torch.float64)
    return values


def build(geo, origin, shape, h) -> SDFGrid:
    """The :class:`SDFGrid` of :func:`grid_values`."""
    return SDFGrid(grid_values(geo, origin, shape, h), origin, h)


def primitive_field(geo):
    """The exact :class:`~torch_gvimp.sdf.primitives.PrimitiveSDF` of the obstacles, or None when
    there are none or one of them has no primitive (a mesh)."""
    from .primitives import PrimitiveSDF
    if not geo or any(KINDS[g["type"]].primitive is None for g in geo):
        return None
    return PrimitiveSDF([KINDS[g["type"]].primitive(g) for g in geo])


def primitive_obstacles(primitives) -> list:
    """Obstacle dicts of :mod:`torch_gvimp.sdf.primitives` objects (the inverse of each kind's
    ``primitive``), e.g. the ``primitives`` of a PrimitiveSDF, so it can be stored by
    :func:`to_plain` and rebuilt by :func:`primitive_field`."""
    from .primitives import Box, Capsule, Cone, Cylinder, Sphere
    out = []
    for p in primitives:
        g = {"center": np.asarray(p.position, dtype=np.float64)}
        if isinstance(p, Sphere):
            out.append({"type": "sphere", **g, "radius": float(p.radius)})
            continue
        g["rotation"] = np.asarray(p.rotation, dtype=np.float64)
        if isinstance(p, Box):
            out.append({"type": "box", "center": g["center"], "size": np.asarray(p.size, dtype=np.float64),
                        "rotation": g["rotation"]})
        elif isinstance(p, (Cylinder, Capsule)):
            out.append({"type": "cylinder" if isinstance(p, Cylinder) else "capsule", **g, "radius": float(p.radius),
                        "length": float(p.length)})
        elif isinstance(p, Cone):
            out.append({"type": "cone", **g, "radius": float(p.radius), "height": float(p.height)})
        else:
            raise ValueError(f"no obstacle kind for {type(p).__name__}")
    return out


def choose_field(geo, d: int, field: str = "auto", layout_given: bool = False) -> str:
    """"grid" or "exact": which field a scene of obstacles ``geo`` in ``d``-D is planned on.

    ``field`` "grid" / "exact" is taken as it is ("exact" needs every obstacle to be a primitive,
    else ValueError). ``auto`` is "exact" when the scene is 3-D, not empty, every obstacle is a
    primitive (box, sphere, cylinder, capsule, cone) and no grid layout (origin/shape/cell_size
    or bounds) is given; otherwise "grid".

    Why (measured on the shared 2-core CPU, so only the ratios mean anything): the WAM over the
    MoveIt table of examples/moveit_table_scene.yaml (8 rotated boxes and cylinders): filling the
    automatic 3-D grid (~1.6·10⁶ nodes) took 0.7–14.6 s and the plan on it 0.5–1.6 s; the exact
    field took 0.01 s to set up and the plan on it 0.6–2.1 s, so the build alone outweighs the
    lookups saved. In 2-D (10 rotated boxes and circles, 301 × 190 nodes) the grid filled in
    0.17 s, and a grid lookup of 20k points took 0.18 ms against 2.6 ms exact; short plans were
    as fast on either, so 2-D keeps the grid (and 2-D results stay as they were), long ones gain
    from its cheaper lookups. A given layout says the user wants that grid."""
    if field not in FIELDS:
        raise ValueError(f"field must be one of {', '.join(FIELDS)}, got {field!r}")
    exact_ok = bool(geo) and all(KINDS[g["type"]].primitive is not None for g in geo)
    if field == "exact":
        if not exact_ok:
            kinds = sorted({g["type"] for g in geo if KINDS[g["type"]].primitive is None})
            raise ValueError("field: exact needs a scene of primitives only (box, sphere, cylinder, capsule, cone); "
                             + (f"this one has {', '.join(kinds)} obstacle(s)" if kinds else "this one has no obstacles")
                             + "; use field: grid (or auto)")
        return "exact"
    if field == "grid":
        return "grid"
    return "exact" if exact_ok and d == 3 and not layout_given else "grid"


def drawing_grid(sdf, nodes: int | None = None):
    """An :class:`SDFGrid` to draw ``sdf`` with: the grid itself, or, for a field without grid
    values (a :class:`~torch_gvimp.sdf.primitives.PrimitiveSDF`), its values on a grid over its
    bounds padded by half their longest side, ``nodes`` on the longest side (default 300 in 2-D,
    64 in 3-D)."""
    if hasattr(sdf, "values"):
        return sdf
    lo, hi = (t.detach().cpu().double().numpy() for t in sdf.bounds)
    pad = max(0.5 * float((hi - lo).max()), 1e-3)
    lo, hi = lo - pad, hi + pad
    n = nodes or (300 if sdf.dim == 2 else 64)
    h = float((hi - lo).max()) / (n - 1)
    shape = [max(2, int(math.ceil((hi[a] - lo[a]) / h - 1e-9)) + 1) for a in range(sdf.dim)]
    return sdf.to_grid(lo.tolist(), shape, h)


@dataclass
class SceneData:
    """A built scene.

    Attributes:
        sdf: the SDFGrid, or the PrimitiveSDF of a grid-free scene (``field``: "exact").
        spec: resolved, JSON-serialisable scene description (enough to rebuild the SDF).
        obstacles: drawable geometry: list of dicts (type box: center, size, rotation (d, d);
            sphere: center, radius; cylinder/capsule: center, radius, length, rotation; cone:
            center, radius, height, rotation; mesh: a trimesh in the world frame); empty when
            unknown.
        name: shipped name or file name; description: one line.
        suggestions: for a shipped scene its robot, robot_kwargs, pairs, problem and planner
            settings and the :class:`torch_gvimp.scenes.Scene` itself (``scene``); else None.
        field: "grid" (``sdf`` is an SDFGrid) or "exact" (a PrimitiveSDF, no grid).
    """

    sdf: object
    spec: dict
    obstacles: list = field(default_factory=list)
    name: str = ""
    description: str = ""
    suggestions: dict | None = None
    field: str = "grid"


def box_obstacles(centers, sizes) -> list:
    """Axis-aligned boxes (centers (K, d), sizes (K, d), tensors or arrays) as obstacles."""
    centers, sizes = np.asarray(centers, dtype=np.float64), np.asarray(sizes, dtype=np.float64)
    d = centers.shape[1]
    return [{"type": "box", "center": c, "size": z, "rotation": np.eye(d)} for c, z in zip(centers, sizes)]


def to_plain(geo) -> list:
    """JSON-ready copy of a scene's obstacles (meshes by file and transform, inline meshes by
    their world-frame vertices and faces)."""
    return [KINDS[g["type"]].plain(g) for g in geo]


def from_plain(items) -> list:
    """Obstacles back from :func:`to_plain` (mesh files are loaded again)."""
    return [KINDS[g["type"]].unplain(dict(g)) for g in items]
