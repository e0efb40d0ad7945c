"""Collision-sphere sets: the YAML sphere file and automatic fitting from collision geometry.

A sphere set is a dict ``link name -> (k, 4) float64 array`` whose rows are ``[x, y, z, r]``:
centre in that link's frame and radius.  On disk (YAML)::

    link_name:
      - [x, y, z, r]
      - ...

Fitting (:func:`fit_spheres`) produces, for one link, at most ``max_spheres`` spheres whose union
covers the link's collision surface ``G`` to within ``tolerance``::

    for every p on G:  min_j (|p - c_j| - r_j) <= tolerance

by construction (not just on the samples it looked at); see :func:`fit_spheres` for how.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import trimesh
import yaml

SphereSet = dict[str, np.ndarray]


# ---------------------------------------------------------------------------- sphere files
def validate_spheres(spheres: Mapping[str, object], source: str = "sphere set") -> SphereSet:
    """Normalise ``{link: [[x, y, z, r], ...]}`` to ``{link: (k, 4) float64}``; ValueError on bad rows."""
    if not isinstance(spheres, Mapping):
        raise ValueError(f"{source}: expected a mapping link -> [[x, y, z, r], ...], got {type(spheres).__name__}")
    out: SphereSet = {}
    for link, rows in spheres.items():
        if not isinstance(link, str):
            raise ValueError(f"{source}: link names must be strings, got {link!r}")
        if rows is None:
            rows = []
        try:
            arr = np.asarray(rows, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"{source}: link '{link}': rows must be numbers [x, y, z, r], got {rows!r}") from None
        if arr.size == 0:
            arr = arr.reshape(0, 4)
        if arr.ndim != 2 or arr.shape[1] != 4:
            raise ValueError(f"{source}: link '{link}': expected rows [x, y, z, r], got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{source}: link '{link}': non-finite values in {arr.tolist()}")
        if np.any(arr[:, 3] <= 0):
            raise ValueError(f"{source}: link '{link}': radii must be > 0, got {arr[:, 3].tolist()}")
        out[link] = arr
    return out


def load_spheres(path: str | Path) -> SphereSet:
    """Read a YAML sphere file ``link: [[x, y, z, r], ...]`` (offsets in that link's frame).

    Returns:
        dict link -> (k, 4) float64 array, in file order.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"sphere file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ValueError(f"sphere file {path} is not valid YAML: {err}") from None
    if data is None:
        data = {}
    return validate_spheres(data, source=f"sphere file {path}")


def save_spheres(path: str | Path, spheres: Mapping[str, object], header: str | None = None) -> Path:
    """Write a sphere set as YAML; ``load_spheres(save_spheres(p, s))`` returns exactly ``s``.

    PyYAML writes floats with Python's shortest round-trip ``repr``, so centres and radii are
    reproduced bit for bit.
    """
    path = Path(path)
    spheres = validate_spheres(spheres)
    data = {link: [[float(v) for v in row] for row in arr] for link, arr in spheres.items()}
    text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
    if header:
        text = "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines()) + text
    path.write_text(text)
    return path


# ---------------------------------------------------------------------------- geometry parts
@dataclass(frozen=True)
class GeometryPart:
    """One collision element of a link, in the link frame.

    Attributes:
        mesh: triangle mesh of the element's surface.
        error: bound on the distance from any point of the true surface to ``mesh``'s surface
            (0 for meshes, the tessellation error for cylinders).
        sphere: ``(centre (3,), radius)`` when the element is exactly a sphere, else None.
    """

    mesh: trimesh.Trimesh
    error: float = 0.0
    sphere: tuple[np.ndarray, float] | None = None


def box_part(size: Sequence[float], origin: np.ndarray | None = None) -> GeometryPart:
    """A URDF ``<box size>`` centred at the collision origin."""
    mesh = trimesh.creation.box(extents=np.asarray(size, dtype=np.float64))
    return GeometryPart(_transformed(mesh, origin), 0.0)


def cylinder_part(
    radius: float, length: float, origin: np.ndarray | None = None, sections: int = 64
) -> GeometryPart:
    """A URDF ``<cylinder>`` (axis z, centred at the collision origin) as a ``sections``-gon prism.

    Every point of the true cylinder is within ``r (1 - cos(pi / sections))`` of the prism's
    surface (both for the side and for the rim of the caps), which the fit adds to its radii.
    """
    mesh = trimesh.creation.cylinder(radius=float(radius), height=float(length), sections=sections)
    error = float(radius) * (1.0 - math.cos(math.pi / sections))
    return GeometryPart(_transformed(mesh, origin), error)


def sphere_part(radius: float, origin: np.ndarray | None = None) -> GeometryPart:
    """A URDF ``<sphere>``: fitted exactly by itself."""
    centre = np.zeros(3) if origin is None else np.asarray(origin, dtype=np.float64)[:3, 3].copy()
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=float(radius))
    mesh.apply_translation(centre)
    # Outward gap of the true sphere over the inscribed icosphere: R - min distance to a face plane.
    planes = np.abs(np.einsum("ij,ij->i", mesh.face_normals, mesh.triangles[:, 0] - centre))
    return GeometryPart(mesh, float(radius) - float(planes.min()), (centre, float(radius)))


def mesh_part(mesh: trimesh.Trimesh, origin: np.ndarray | None = None, scale=None) -> GeometryPart:
    """A URDF ``<mesh>``: ``origin @ diag(scale) @ vertices`` (the mesh is the geometry: error 0)."""
    mesh = mesh.copy()
    if scale is not None:
        s = np.broadcast_to(np.asarray(scale, dtype=np.float64).reshape(-1), (3,))
        mesh.apply_transform(np.diag([s[0], s[1], s[2], 1.0]))
    return GeometryPart(_transformed(mesh, origin), 0.0)


def _transformed(mesh: trimesh.Trimesh, origin: np.ndarray | None) -> trimesh.Trimesh:
    if origin is not None:
        mesh.apply_transform(np.asarray(origin, dtype=np.float64))
    return mesh


# ---------------------------------------------------------------------------- fitting
def fit_spheres(
    parts: Sequence[GeometryPart],
    tolerance: float = 0.005,
    max_spheres: int = 12,
    min_improvement: float = 0.05,
    interior_samples: int = 2000,
    seed: int = 0,
) -> np.ndarray:
    """Spheres whose union covers the surface of ``parts`` to within ``tolerance``.

    Algorithm (for the mesh parts; an exact ``<sphere>`` element is its own sphere):

    1. Subdivide the surface triangles to a bounded edge length and fill the solid (the mesh where
       watertight, else its convex hull) with the centres of a voxel grid.
    2. For k = 1, 2, ...: k-means of the interior samples gives k centres deep inside the
       geometry; every triangle goes to the centre nearest to its farthest vertex; each centre is
       moved towards the minimax centre of its triangles' vertices (a few assignment rounds).
       The radius is ``r_j = max_{f in j} (max_vertex |v - c_j| + e_f) - tolerance`` with ``e_f``
       the part's tessellation error.  A triangle lies inside the ball around its three vertices
       (balls are convex), so every surface point is within ``tolerance`` of the union — exactly,
       not only on samples.
    3. Grow k while the volume of the union (Monte Carlo estimate) falls by more than
       ``min_improvement`` relative to the best so far (two non-improving steps end the search),
       never beyond ``max_spheres``.  Candidates are compared after one assignment round; the
       winner gets four, then spheres whose triangles all lie in other spheres are dropped.

    Args:
        parts: the link's collision elements in its frame.
        tolerance: allowed distance (m) from the surface to the union of spheres.
        max_spheres: at most this many spheres.
        min_improvement: relative decrease of the union volume that justifies one more sphere.
        interior_samples: about this many interior points for the k-means.
        seed: seed of every random choice: the same parts and settings give the same spheres, bit
            for bit, in any process.

    Returns:
        (k, 4) float64 rows ``[x, y, z, r]``, ``1 <= k <= max_spheres`` (k = 0 without parts).
    """
    if max_spheres < 1:
        raise ValueError(f"max_spheres must be >= 1, got {max_spheres}")
    if not tolerance >= 0:
        raise ValueError(f"tolerance must be >= 0, got {tolerance}")
    parts = list(parts)
    if not parts:
        return np.zeros((0, 4))
    exact = [p for p in parts if p.sphere is not None]
    others = [p for p in parts if p.sphere is None]
    if len(exact) > max_spheres or (others and len(exact) >= max_spheres):
        # Not enough budget to keep sphere elements exact: fit everything as meshes.
        exact, others = [], parts
    rows = [np.r_[c, r] for c, r in (p.sphere for p in exact)]
    if others:
        fitted = _fit_meshes(
            others, tolerance, max_spheres - len(rows), min_improvement, interior_samples, seed
        )
        rows.extend(fitted)
    return np.asarray(rows, dtype=np.float64).reshape(-1, 4)


_MAX_FACES = 8000  # triangles per link after subdivision, roughly (bounds the fitting time)


def _fit_meshes(parts, tol, k_max, min_improvement, n_interior, seed):
    rng = np.random.default_rng(seed)
    lo = np.min([p.mesh.bounds[0] for p in parts], axis=0)
    hi = np.max([p.mesh.bounds[1] for p in parts], axis=0)
    diag = float(np.linalg.norm(hi - lo))
    area = float(sum(p.mesh.area for p in parts))
    # Subdivide so that one triangle never forces a sphere much larger than its neighbours need,
    # with at most about _MAX_FACES triangles per link.
    edge = max(2.0 * tol, diag / 30.0, math.sqrt(area / (0.43 * _MAX_FACES)), 1e-9)
    tris, errs = [], []
    for p in parts:
        t = _split_to_size(np.asarray(p.mesh.triangles, dtype=np.float64), edge)
        tris.append(t)
        errs.append(np.full(len(t), float(p.error)))
    tri = np.concatenate(tris)  # (F, 3, 3) triangle soup
    err = np.concatenate(errs)  # (F,)
    verts, inverse = np.unique(tri.reshape(-1, 3), axis=0, return_inverse=True)
    faces = inverse.reshape(-1, 3)
    interior = _interior_points([p.mesh for p in parts], n_interior, rng)
    unit = _unit_ball(1500, rng)

    # Search k with one refinement round per candidate, then refine the winner fully.
    best = None  # (union volume, k-means centres)
    stale = 0
    for k in range(1, min(k_max, len(interior)) + 1):
        seeds = _kmeans(interior, k, rng)
        centres, reach = _assign_and_centre(seeds, verts, faces, err, rounds=1)
        vol = _union_volume(centres, _radii(reach, tol), unit)
        if best is None or vol < (1.0 - min_improvement) * best[0]:
            best = (vol, seeds)
            stale = 0
        else:
            stale += 1
            if stale >= 2:
                break
    centres, reach = _assign_and_centre(best[1], verts, faces, err, rounds=4)
    radii = _radii(reach, tol)
    centres, radii = _prune(centres, radii, verts, faces, err, tol)
    return [np.r_[c, r] for c, r in zip(centres, radii)]


def _prune(centres, radii, verts, faces, err, tol):
    """Drop spheres whose triangles are all inside other spheres (smallest first)."""
    diff = verts[:, None, :] - centres[None]
    far = np.sqrt(np.einsum("vki,vki->vk", diff, diff))[faces].max(1) + err[:, None]  # (F, k)
    covers = far - tol <= radii[None] * (1 + 1e-12)  # (F, k): triangle inside sphere + tol
    keep = np.ones(len(radii), dtype=bool)
    for j in np.argsort(radii):
        others = covers[:, keep & (np.arange(len(radii)) != j)].any(1)
        if others[covers[:, j]].all() and keep.sum() > 1:
            keep[j] = False
    return centres[keep], radii[keep]


def _radii(reach: np.ndarray, tol: float) -> np.ndarray:
    # reach - tol keeps the coverage guarantee; never below half the reach (or zero).
    return np.maximum(np.maximum(reach - tol, 0.5 * reach), 1e-6)


def _split_to_size(tri: np.ndarray, max_edge: float) -> np.ndarray:
    """Split triangles (F, 3, 3) until no edge is much longer than ``max_edge``.

    Needles (shortest edge <= max_edge, common on cylinders and CAD meshes) are cut across their
    length into ``n = ceil(L / max_edge)`` strips (``2 n - 1`` triangles, edges <= 2 max_edge); the
    remaining (fat) triangles are bisected at their longest edge, which keeps their shape.  Plain
    1-to-4 subdivision would multiply needles quadratically.
    """
    edges = np.stack([tri[:, 2] - tri[:, 1], tri[:, 0] - tri[:, 2], tri[:, 1] - tri[:, 0]], axis=1)
    length = np.sqrt(np.einsum("fei,fei->fe", edges, edges))  # edge e is opposite vertex e
    needle = (length.max(1) > max_edge) & (length.min(1) <= max_edge)
    pieces = [_bisect(tri[~needle], max_edge)]
    if needle.any():
        t, ln = tri[needle], length[needle]
        apex = ln.argmin(1)  # vertex opposite the shortest edge
        order = (np.arange(3)[None, :] + apex[:, None]) % 3
        t = np.take_along_axis(t, order[:, :, None], axis=1)
        ln = np.take_along_axis(ln, order, axis=1)
        # P_i, Q_i run from the apex to the two far vertices.
        n_strips = np.ceil(ln[:, 1:].max(1) / max_edge).astype(np.int64)
        for n in np.unique(n_strips):
            g = t[n_strips == n]
            w = (np.arange(n + 1) / n)[None, :, None]
            p = g[:, None, 0] + w * (g[:, None, 1] - g[:, None, 0])  # (G, n + 1, 3)
            q = g[:, None, 0] + w * (g[:, None, 2] - g[:, None, 0])
            pieces.append(np.stack([p[:, 0], p[:, 1], q[:, 1]], 1))
            if n > 1:
                a, b, c, d = p[:, 1:-1], p[:, 2:], q[:, 2:], q[:, 1:-1]
                pieces.append(np.stack([a, b, c], 2).reshape(-1, 3, 3))
                pieces.append(np.stack([a, c, d], 2).reshape(-1, 3, 3))
    return np.concatenate(pieces)


def _bisect(tri: np.ndarray, max_edge: float) -> np.ndarray:
    """Longest-edge bisection of (F, 3, 3) triangles until every edge is <= max_edge."""
    done = []
    for _ in range(64):
        edges = np.stack([tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 1], tri[:, 0] - tri[:, 2]], axis=1)
        length = np.sqrt(np.einsum("fei,fei->fe", edges, edges))
        longest = length.argmax(1)
        big = length[np.arange(len(tri)), longest] > max_edge
        done.append(tri[~big])
        if not big.any():
            break
        t, e = tri[big], longest[big]
        # Rotate so the longest edge is (a, b); c is the opposite vertex.
        order = (np.arange(3)[None, :] + e[:, None]) % 3
        t = np.take_along_axis(t, order[:, :, None], axis=1)
        a, b, c = t[:, 0], t[:, 1], t[:, 2]
        m = 0.5 * (a + b)
        tri = np.concatenate([np.stack([a, m, c], 1), np.stack([m, b, c], 1)])
    return np.concatenate(done)


def _interior_points(meshes, n, rng) -> np.ndarray:
    """About ``n`` points filling the solids (convex hulls where a mesh is not closed), split by volume.

    The points are the centres of the filled cells of a voxel grid of pitch ``(V / n_part)^(1/3)``
    (the cells on the surface, then everything they enclose), not rejection samples: trimesh's
    point-in-mesh test retries ambiguous rays in a direction drawn from an unseeded generator, so
    rejection sampling made the fit differ between fresh processes, and its answer also depends on
    the ray backend installed (embree or not).  The voxel fill has no randomness; ``rng`` (seeded)
    only thins grids that came out much larger than asked for.
    """
    solids, vols = [], []
    for m in meshes:
        solid = m if m.is_volume else None
        if solid is None:
            try:
                hull = m.convex_hull
                solid = hull if hull.volume > 1e-12 else None
            except Exception:  # degenerate (flat) geometry: qhull refuses it
                solid = None
        solids.append(solid)
        vols.append(0.0 if solid is None else float(solid.volume))
    total = sum(vols)
    points = []
    for m, solid, vol in zip(meshes, solids, vols):
        if solid is None or total <= 0:
            points.append(np.asarray(m.vertices, dtype=np.float64))
            continue
        want = max(64, int(round(n * vol / total)))
        # Floor on the pitch: a thin plate's surface cells would otherwise number in the millions.
        pitch = max((vol / want) ** (1.0 / 3.0), float(np.linalg.norm(solid.extents)) / 200.0)
        pts = np.asarray(solid.voxelized(pitch).fill().points, dtype=np.float64)
        if len(pts) > 2 * want:
            pts = pts[np.sort(rng.choice(len(pts), size=want, replace=False))]
        if len(pts) == 0:
            pts = np.asarray(solid.vertices, dtype=np.float64)
        points.append(pts)
    return np.concatenate(points)


def _kmeans(x: np.ndarray, k: int, rng, iterations: int = 30) -> np.ndarray:
    """Lloyd's k-means with k-means++ seeding; returns (k, 3) centres."""
    centres = [x[rng.integers(len(x))]]
    d2 = np.sum((x - centres[0]) ** 2, axis=1)
    for _ in range(1, k):
        total = d2.sum()
        idx = rng.integers(len(x)) if total <= 0 else rng.choice(len(x), p=d2 / total)
        centres.append(x[idx])
        d2 = np.minimum(d2, np.sum((x - x[idx]) ** 2, axis=1))
    c = np.asarray(centres)
    for _ in range(iterations):
        lab = np.argmin(((x[:, None, :] - c[None]) ** 2).sum(-1), axis=1)
        count = np.bincount(lab, minlength=k)
        sums = np.stack([np.bincount(lab, weights=x[:, i], minlength=k) for i in range(3)], 1)
        new = np.where(count[:, None] > 0, sums / np.maximum(count, 1)[:, None], c)
        if np.allclose(new, c):
            break
        c = new
    return c


def _assign_and_centre(centres, verts, faces, err, rounds: int = 3):
    """Assign triangles to centres and move each centre towards the minimax centre of its triangles.

    ``verts`` (V, 3) and ``faces`` (F, 3) describe the subdivided surface; ``err`` (F,) the
    tessellation error of each triangle.  A triangle goes to the centre that needs the smallest
    ball to contain it (its farthest vertex).  Returns the centres that received triangles (k', 3)
    and their reach (k',): the largest ``farthest-vertex distance + error`` over their triangles.
    """
    for step in range(rounds + 1):
        diff = verts[:, None, :] - centres[None]
        dist = np.sqrt(np.einsum("vki,vki->vk", diff, diff))  # (V, k)
        far = dist[faces].max(1) + err[:, None]  # (F, k)
        lab = np.argmin(far, axis=1)
        used = np.flatnonzero(np.bincount(lab, minlength=len(centres)))
        far, centres, lab = far[:, used], centres[used], np.searchsorted(used, lab)
        if step < rounds:
            centres = _minimax_centres(centres, verts, faces, lab)
    reach = np.zeros(len(centres))
    np.maximum.at(reach, lab, far[np.arange(len(lab)), lab])
    return centres, reach


def _minimax_centres(centres, verts, faces, lab, iterations: int = 40):
    """Move each centre towards the minimiser of ``max_v |v - c_j|`` over the vertices of its cluster.

    Subgradient descent with a geometrically shrinking step, all clusters at once (clusters are
    padded to one size with copies of their first vertex, which leaves every max unchanged).  The
    tessellation error (one value per part) barely moves the minimiser and is added to the reach
    afterwards.  Keeps the best centre seen, so it never makes a sphere larger.
    """
    k = len(centres)
    members = []
    for j in range(k):
        used = np.zeros(len(verts), dtype=bool)
        used[faces[lab == j].ravel()] = True
        members.append(np.flatnonzero(used))
    size = max(len(m) for m in members)
    idx = np.stack([np.concatenate([m, np.full(size - len(m), m[0])]) for m in members])
    pts = verts[idx]  # (k, P, 3)
    rows = np.arange(k)
    c = centres.copy()
    d = np.sqrt(((pts - c[:, None]) ** 2).sum(-1))  # (k, P)
    best_f, best_c = d.max(1), c.copy()
    step = 0.25 * best_f
    for _ in range(iterations):
        g = c - pts[rows, d.argmax(1)]
        c = c - step[:, None] * g / np.maximum(np.sqrt((g * g).sum(1, keepdims=True)), 1e-12)
        d = np.sqrt(((pts - c[:, None]) ** 2).sum(-1))
        f = d.max(1)
        better = f < best_f
        best_f, best_c[better] = np.where(better, f, best_f), c[better]
        step = step * 0.88
    return best_c


def _unit_ball(m: int, rng) -> np.ndarray:
    g = rng.standard_normal((m, 3))
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    return g * rng.uniform(0, 1, size=(m, 1)) ** (1.0 / 3.0)


def _union_volume(centres: np.ndarray, radii: np.ndarray, unit: np.ndarray) -> float:
    """Monte Carlo volume of a union of balls: ``sum_j V_j E_{p ~ B_j}[1 / #balls containing p]``."""
    pts = centres[:, None, :] + radii[:, None, None] * unit[None]  # (k, m, 3)
    d = np.linalg.norm(pts[:, :, None, :] - centres[None, None], axis=-1)  # (k, m, k)
    count = (d <= radii[None, None] * (1 + 1e-12)).sum(-1)
    vols = 4.0 / 3.0 * math.pi * radii**3
    return float(np.sum(vols * np.mean(1.0 / np.maximum(count, 1), axis=1)))
