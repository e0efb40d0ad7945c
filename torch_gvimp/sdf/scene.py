"""Scene geometry to a signed distance grid: obstacle kinds, their bounds, grid sizing, the values.

A scene is a list of obstacles, each a dict with a ``type`` and its checked parameters (NumPy
arrays, world frame):

- ``box``: ``center`` (d,), ``size`` (d,) full edge lengths, ``rotation`` (d, d) body → world;
- ``sphere``: ``center`` (d,), ``radius``;
- ``mesh``: ``mesh`` (a trimesh.Trimesh in the world frame), with ``file`` and ``transform``
  (4, 4) it was made from.

Each kind is one :class:`ObstacleKind` in :data:`KINDS`: its bounding box, and either its exact
signed distance at points (boxes, spheres) or none (meshes, which go through
:func:`torch_gvimp.sdf.builders.mesh_grid_values`). Adding a kind is one entry here plus its
parser in :mod:`torch_gvimp.config.scenes`. The union of obstacles is the minimum of their
distances (positive outside, negative inside).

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

__all__ = ["ObstacleKind", "KINDS", "rotation_2d", "rotation_rpy", "bounds", "auto_grid", "grid_values", "build",
           "to_plain", "from_plain", "box_obstacles", "SceneData"]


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


def _arrays_plain(g):
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in g.items()}


def _arrays_unplain(g):
    return {k: (np.asarray(v, dtype=np.float64) if isinstance(v, list) else v) for k, v in g.items()}


def _mesh_plain(g):
    return {"type": "mesh", "file": g["file"], "transform": np.asarray(g["transform"]).tolist()}


def _mesh_unplain(g):
    import trimesh
    mesh = trimesh.load(g["file"], force="mesh").copy()
    T = np.asarray(g["transform"], dtype=np.float64)
    mesh.apply_transform(T)
    return {"type": "mesh", "mesh": mesh, "file": g["file"], "transform": T}


KINDS = {
    "box": ObstacleKind(_box_bounds, _box_distance, _arrays_plain, _arrays_unplain),
    "sphere": ObstacleKind(_sphere_bounds, _sphere_distance, _arrays_plain, _arrays_unplain),
    "mesh": ObstacleKind(_mesh_bounds, None, _mesh_plain, _mesh_unplain),
}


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
        v = torch.full(tuple(shape), math.inf, dtype=torch.float64)
        for sl, pts in _node_chunks(origin, shape, h):
            best = v[sl]
            for g in others:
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


@dataclass
class SceneData:
    """A built scene.

    Attributes:
        sdf: the SDFGrid.
        spec: resolved, JSON-serialisable scene description (enough to rebuild the SDF).
        obstacles: drawable geometry: list of dicts (type box: center, size, rotation (d, d);
            sphere: center, radius; mesh: a trimesh in the world frame); empty when unknown.
        name: shipped name or file name; description: one line.
        suggestions: for a shipped scene its robot, robot_kwargs, pairs, problem and planner
            settings and the :class:`torch_gvimp.scenes.Scene` itself (``scene``); else None.
    """

    sdf: object
    spec: dict
    obstacles: list = field(default_factory=list)
    name: str = ""
    description: str = ""
    suggestions: dict | None = None


def box_obstacles(centers, sizes) -> list:
    """Axis-aligned boxes (centers (K, d), sizes (K, d), tensors or arrays) as obstacles."""
    centers, sizes = np.asarray(centers, dtype=np.float64), np.asarray(sizes, dtype=np.float64)
    d = centers.shape[1]
    return [{"type": "box", "center": c, "size": z, "rotation": np.eye(d)} for c, z in zip(centers, sizes)]


def to_plain(geo) -> list:
    """JSON-ready copy of a scene's obstacles (meshes by file and transform)."""
    return [KINDS[g["type"]].plain(g) for g in geo]


def from_plain(items) -> list:
    """Obstacles back from :func:`to_plain` (meshes are loaded again from their files)."""
    return [KINDS[g["type"]].unplain(dict(g)) for g in items]
