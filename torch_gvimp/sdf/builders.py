"""Signed distances of primitives and the samplers behind the ``SDFGrid.from_*`` constructors.

Sign convention everywhere in torch_gvimp: the signed distance is positive outside the obstacles
(the Euclidean distance to the nearest obstacle) and negative inside (minus the penetration depth).
The union of several obstacles uses ``min_k sdf_k``: exact outside all of them, and inside the
depth within the obstacle that one is deepest in.

Shapes follow :mod:`torch_gvimp.shapes`: ``d`` is the workspace dimension (2 or 3), ``K`` the
number of primitives and ``...`` any leading shape.

The functions of this module return plain arrays; :class:`~torch_gvimp.sdf.grid.SDFGrid` wraps
them (this module never imports the grid, so the layering stays one way).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import torch

from ..threads import thread_budget

__all__ = [
    "box_signed_distance",
    "sphere_signed_distance",
    "box_grid_values",
    "occupancy_grid_values",
    "mesh_grid_values",
]


# ---------------------------------------------------------------------------------------------
# primitives (torch, differentiable)
# ---------------------------------------------------------------------------------------------


def _primitive_args(points, centers, extra, extra_name, extra_trailing):
    """Convert and check ``points (..., d)``, ``centers (K, d)`` and sizes/radii against each other."""
    if not isinstance(points, torch.Tensor):
        points = torch.as_tensor(points)
    if not points.is_floating_point():
        points = points.to(torch.float64)
    like = dict(dtype=points.dtype, device=points.device)
    # python / numpy numbers go straight to the points' dtype (no float32 detour)
    def convert(x):
        return x.to(**like) if isinstance(x, torch.Tensor) else torch.as_tensor(np.asarray(x, np.float64), **like)

    centers, extra = convert(centers), convert(extra)
    if centers.dim() == 1:
        centers = centers.unsqueeze(0)
    if extra_trailing and extra.dim() == 1:
        extra = extra.unsqueeze(0)
    if not extra_trailing and extra.dim() == 0:
        extra = extra.reshape(1)
    d = points.shape[-1] if points.dim() > 0 else 0
    want_extra = (centers.shape[0], d) if extra_trailing else (centers.shape[0],)
    if (
        points.dim() == 0
        or centers.dim() != 2
        or centers.shape[1] != d
        or tuple(extra.shape) != want_extra
        or centers.shape[0] == 0
    ):
        raise ValueError(
            f"expected points (..., d), centers (K, d) and {extra_name} {'(K, d)' if extra_trailing else '(K,)'} "
            f"with K >= 1; got points {tuple(points.shape)}, centers {tuple(centers.shape)}, "
            f"{extra_name} {tuple(extra.shape)}. Fix: pass one row per primitive with the same d as "
            "the points' last axis."
        )
    return points, centers, extra


def box_signed_distance(points, centers, sizes):
    """Exact signed distance to a union of axis-aligned boxes.

    For one box with centre ``c`` and full edge lengths ``s`` let ``q = |p − c| − s/2``
    (per axis). Then ``sdf(p) = ‖max(q, 0)‖ + min(max_a q_a, 0)``: the Euclidean distance to the
    box outside, minus the depth (distance to the nearest face) inside. The union takes the
    minimum over boxes. Differentiable in ``points``, ``centers`` and ``sizes`` (almost
    everywhere); dtype and device follow ``points``.

    Args:
        points: (..., d) query points.
        centers: (K, d) box centres (a single (d,) box is accepted).
        sizes: (K, d) full edge lengths of the boxes.

    Returns:
        (...,) signed distance to the union of the boxes.

    Example:
        >>> import torch
        >>> from torch_gvimp.sdf import box_signed_distance
        >>> p = torch.tensor([[3.0, 0.0], [0.0, 0.0], [4.0, 6.0]], dtype=torch.float64)
        >>> box_signed_distance(p, [[0.0, 0.0]], [[2.0, 4.0]])
        tensor([ 2., -1.,  5.], dtype=torch.float64)
    """
    points, centers, sizes = _primitive_args(points, centers, sizes, "sizes", True)
    q = (points.unsqueeze(-2) - centers).abs() - 0.5 * sizes  # (..., K, d)
    outside = torch.linalg.vector_norm(q.clamp(min=0.0), dim=-1)
    inside = q.amax(dim=-1).clamp(max=0.0)
    return (outside + inside).amin(dim=-1)


def sphere_signed_distance(points, centers, radii):
    """Exact signed distance to a union of balls: ``min_k (‖p − c_k‖ − r_k)``.

    Differentiable in all arguments (at a centre itself the gradient w.r.t. ``points`` is taken
    as zero); dtype and device follow ``points``.

    Args:
        points: (..., d) query points.
        centers: (K, d) ball centres (a single (d,) centre is accepted).
        radii: (K,) ball radii (a scalar is accepted for a single ball).

    Returns:
        (...,) signed distance to the union of the balls.

    Example:
        >>> import torch
        >>> from torch_gvimp.sdf import sphere_signed_distance
        >>> p = torch.tensor([[3.0, 4.0, 0.0], [0.0, 0.0, 0.5]], dtype=torch.float64)
        >>> sphere_signed_distance(p, [[0.0, 0.0, 0.0]], [1.0])
        tensor([ 4.0000, -0.5000], dtype=torch.float64)
    """
    points, centers, radii = _primitive_args(points, centers, radii, "radii", False)
    dist = torch.linalg.vector_norm(points.unsqueeze(-2) - centers, dim=-1)  # (..., K)
    return (dist - radii).amin(dim=-1)


# ---------------------------------------------------------------------------------------------
# grid samplers (return float64 numpy / torch arrays of the node values)
# ---------------------------------------------------------------------------------------------


def _node_axes(origin, shape, cell_size):
    """Node coordinates along each axis: list of d float64 tensors (shape[a],)."""
    return [
        origin[a] + cell_size * torch.arange(shape[a], dtype=torch.float64) for a in range(len(shape))
    ]


def box_grid_values(centers, sizes, origin, shape, cell_size, chunk_nodes=1 << 21):
    """Exact union-of-boxes signed distance at every node: float64 tensor ``shape``.

    Same values as :func:`box_signed_distance` at the nodes ``origin + cell_size·index`` (up to
    rounding), computed as: outside every box ``sqrt(min_k ‖max(q_k, 0)‖²)``, and at a node inside
    some boxes ``min_k max_a q_{k,a}`` over those boxes. ``q_{k,a}`` depends on coordinate ``a``
    only, so per box the per-axis terms are 1-D and combine by broadcasting over slabs of at most
    ``chunk_nodes`` nodes (no (nodes, K, d) intermediate), and the inside term is only evaluated
    on each box's own nodes.
    """
    d = len(shape)
    centers = torch.as_tensor(centers, dtype=torch.float64)
    sizes = torch.as_tensor(sizes, dtype=torch.float64)
    if centers.dim() == 1:
        centers = centers.unsqueeze(0)
    if sizes.dim() == 1:
        sizes = sizes.unsqueeze(0)
    if centers.dim() != 2 or centers.shape != sizes.shape or centers.shape[1] != d or centers.shape[0] == 0:
        raise ValueError(
            f"from_boxes expects centers (K, d) and sizes (K, d) with K >= 1 and d = len(shape) = {d}; "
            f"got centers {tuple(centers.shape)}, sizes {tuple(sizes.shape)}, shape {tuple(shape)}. "
            "Fix: give one row (centre, full edge lengths) per box."
        )
    if not (torch.isfinite(centers).all() and torch.isfinite(sizes).all() and (sizes > 0).all()):
        raise ValueError(
            "from_boxes needs finite centres and strictly positive finite sizes; "
            f"got centers {centers.tolist()}, sizes {sizes.tolist()}. Fix: sizes are full edge lengths > 0."
        )
    axes = _node_axes(origin, shape, cell_size)
    K = len(centers)
    # per box and axis: q (n_a,)
    qs = [[(axes[a] - centers[k, a]).abs() - 0.5 * sizes[k, a] for a in range(d)] for k in range(K)]
    # the node index range [lo, hi) of each box along each axis (where q ≤ 0; |x − c| is V-shaped)
    ranges = []
    for k in range(K):
        ranges.append([])
        for a in range(d):
            idx = torch.nonzero(qs[k][a] <= 0).squeeze(-1)
            ranges[k].append((int(idx[0]), int(idx[-1]) + 1) if len(idx) else (0, 0))

    def view(x, a):
        v = [1] * d
        v[a] = -1
        return x.reshape(v)

    out = torch.empty(tuple(shape), dtype=torch.float64)
    step = max(1, chunk_nodes // max(1, math.prod(shape[1:])))
    buf = None
    for i0 in range(0, shape[0], step):
        i1 = min(shape[0], i0 + step)
        # outside part: min over boxes of ‖max(q, 0)‖², summed on the small axes first
        best = out[i0:i1]
        for k in range(K):
            pos2 = [q.clamp(min=0.0).square() for q in qs[k]]
            part = view(pos2[0][i0:i1], 0) + view(pos2[1], 1)
            if d == 3:
                if buf is None or buf.shape != best.shape:
                    buf = torch.empty_like(best)
                part = torch.add(part, view(pos2[2], 2), out=buf)
            if k == 0:
                best.copy_(part.expand_as(best))
            else:
                torch.minimum(best, part, out=best)
        best.sqrt_()
        # inside part: min(max_a q_a) over the boxes a node is in; only each box's own nodes
        for k in range(K):
            sl = []
            for a, (lo_a, hi_a) in enumerate(ranges[k]):
                if a == 0:
                    lo_a, hi_a = max(lo_a, i0) - i0, min(hi_a, i1) - i0
                sl.append(slice(lo_a, max(lo_a, hi_a)))
            sub = best[tuple(sl)]
            if sub.numel() == 0:
                continue
            depth = view(qs[k][0][i0:i1][sl[0]], 0)
            for a in range(1, d):
                depth = torch.maximum(depth, view(qs[k][a][sl[a]], a))
            torch.minimum(sub, depth, out=sub)
    return out


def occupancy_grid_values(occupancy, cell_size):
    """GPMP2's signed distance of an occupancy grid: float64 numpy array of the grid's shape.

    ``sdf = cell_size · (edt(free) − edt(occupied))`` where ``edt(free)`` is, at each free node,
    the Euclidean distance (in cells) to the nearest occupied node and ``edt(occupied)`` is, at
    each occupied node, the distance to the nearest free node (both zero elsewhere). Free nodes
    therefore hold ``≥ +cell_size`` and occupied nodes ``≤ −cell_size``; the zero level lies
    between the two layers of nodes.
    """
    occ = np.asarray(occupancy)
    if occ.dtype != np.bool_:
        raise ValueError(
            f"occupancy must be a bool array (True = occupied); got dtype {occ.dtype}, shape {occ.shape}. "
            "Fix: pass e.g. `grid > 0.5`."
        )
    if occ.ndim not in (2, 3) or min(occ.shape) < 2:
        raise ValueError(
            f"occupancy must be (X, Y) or (X, Y, Z) with at least 2 cells per axis; got shape {occ.shape}. "
            "Fix: reshape the map so that axis k runs along coordinate k."
        )
    n_occ = int(occ.sum())
    if n_occ == 0 or n_occ == occ.size:
        what = "no occupied cell" if n_occ == 0 else "no free cell"
        raise ValueError(
            f"occupancy of shape {occ.shape} has {what}, so its distance field is infinite. "
            "Fix: build an obstacle-free field directly, e.g. SDFGrid(torch.full(shape, 10.0), origin, cell_size)."
        )
    from scipy import ndimage  # imported on use: scipy.ndimage costs a quarter second to import

    outside = ndimage.distance_transform_edt(~occ)
    inside = ndimage.distance_transform_edt(occ)
    return (outside - inside) * float(cell_size)


# ---------------------------------------------------------------------------------------------
# meshes
# ---------------------------------------------------------------------------------------------

_PAIR_CHUNK = 1 << 18  # pairs per chunk: moderate temporaries (allocation cost dominates big ones)


class _Frames:
    """Per-triangle local frames for exact point–triangle distances, over all meshes at once.

    Each triangle is reordered so that ``a → b`` is its longest edge; ``e1`` runs along it, ``n``
    is the unit normal and ``e2 = n × e1``, so in the frame the vertices are ``(0, 0)``,
    ``(bx, 0)`` and ``(cx, cy)`` with ``cy > 0``. Zero-area triangles are dropped (in a valid
    mesh their edges are shared with triangles that are kept). Fields are (F,) or (F, 3) float64;
    ``mesh`` (F,) says which mesh a triangle belongs to and ``plane`` (F,) numbers the distinct
    planes (coplanar triangles of one mesh, such as a box face's two halves, share one).
    """

    def __init__(self, tri, mesh):
        edges = torch.stack([tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 1], tri[:, 0] - tri[:, 2]], 1)
        longest = torch.linalg.vector_norm(edges, dim=-1).argmax(-1)  # edge i runs v_i → v_{i+1}
        perm = torch.stack([longest, (longest + 1) % 3, (longest + 2) % 3], -1)
        tri = torch.gather(tri, 1, perm.unsqueeze(-1).expand(-1, -1, 3))
        a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
        ab = b - a
        n = torch.linalg.cross(ab, c - a)
        keep = torch.linalg.vector_norm(n, dim=-1) > 0
        a, b, c, ab, n = a[keep], b[keep], c[keep], ab[keep], n[keep]
        self.mesh = mesh[keep]
        self.e1 = ab / torch.linalg.vector_norm(ab, dim=-1, keepdim=True)
        self.n = n / torch.linalg.vector_norm(n, dim=-1, keepdim=True)
        self.e2 = torch.linalg.cross(self.n, self.e1)
        self.a = a
        self.bx = (ab * self.e1).sum(-1)
        ac = c - a
        self.cx = (ac * self.e1).sum(-1)
        self.cy = (ac * self.e2).sum(-1)
        self.inv_bc = 1.0 / ((self.cx - self.bx) ** 2 + self.cy**2)
        self.inv_ca = 1.0 / (self.cx**2 + self.cy**2)
        self.lo = torch.minimum(torch.minimum(a, b), c)
        self.hi = torch.maximum(torch.maximum(a, b), c)
        if len(a):
            scale = float((self.hi.amax(0) - self.lo.amin(0)).max()) or 1.0
            key = torch.cat([self.mesh.unsqueeze(-1).double(), self.n, (self.n * a).sum(-1, keepdim=True) / scale], -1)
            _, plane = np.unique(np.round(key.numpy() * 1e8), axis=0, return_inverse=True)
            self.plane = torch.from_numpy(plane.reshape(-1).astype(np.int64))
        else:
            self.plane = torch.empty(0, dtype=torch.int64)
        # contiguous per-triangle columns for the bulk evaluation (1-D gathers, no small-axis sums)
        self.columns = [
            col.contiguous()
            for col in (*a.unbind(-1), *self.e1.unbind(-1), *self.e2.unbind(-1), *self.n.unbind(-1))
        ] + [self.bx, self.cx, self.cy, self.inv_bc, self.inv_ca]

    def __len__(self):
        return len(self.a)

    @staticmethod
    def closest_2d(bx, cx, cy, inv_bc, inv_ca, x, y):
        """In-plane closest point (xc, yc) to (x, y) of the triangle (0,0), (bx,0), (cx,cy), and its
        squared distance. All arguments (M,)."""
        inside = (y >= 0) & ((cx - bx) * y - cy * (x - bx) >= 0) & (cy * x - cx * y >= 0)
        # edge a-b lies on the x axis
        xc = torch.minimum(torch.maximum(x, torch.zeros_like(x)), bx)
        yc = torch.zeros_like(y)
        best = (x - xc) ** 2 + y**2
        for s, ex, ey, ox in (
            ((((x - bx) * (cx - bx) + y * cy) * inv_bc).clamp(0.0, 1.0), cx - bx, cy, bx),  # edge b-c
            (((x * cx + y * cy) * inv_ca).clamp(0.0, 1.0), cx, cy, torch.zeros_like(bx)),  # edge a-c
        ):
            px, py = ox + s * ex, s * ey
            d = (x - px) ** 2 + (y - py) ** 2
            closer = d < best
            xc, yc, best = torch.where(closer, px, xc), torch.where(closer, py, yc), torch.where(closer, d, best)
        return torch.where(inside, x, xc), torch.where(inside, y, yc), best.masked_fill(inside, 0.0)

    def distance2(self, t, px, py, pz):
        """Squared distances (M,) of points (px, py, pz) (each (M,)) to triangles t (M,)."""
        c = [col.index_select(0, t) for col in self.columns]
        qx, qy, qz = px - c[0], py - c[1], pz - c[2]
        x = qx * c[3] + qy * c[4] + qz * c[5]
        y = qx * c[6] + qy * c[7] + qz * c[8]
        z = qx * c[9] + qy * c[10] + qz * c[11]
        _, _, d2 = self.closest_2d(c[12], c[13], c[14], c[15], c[16], x, y)
        return d2.add_(z.square_())

    def closest_point(self, t, p):
        """Closest points (M, 3) of triangles t (M,) to points p (M, 3)."""
        q = p - self.a[t]
        x, y = (q * self.e1[t]).sum(-1), (q * self.e2[t]).sum(-1)
        xc, yc, _ = self.closest_2d(self.bx[t], self.cx[t], self.cy[t], self.inv_bc[t], self.inv_ca[t], x, y)
        return self.a[t] + xc.unsqueeze(-1) * self.e1[t] + yc.unsqueeze(-1) * self.e2[t]


def _enumerate_boxes(lo, cnt):
    """Yield chunks of (owner, index) for integer boxes ``lo + [0, cnt)``: lo, cnt (T, k) int64.

    Every integer point of every box is produced once, as ``owner`` (M,) the box it belongs to
    and ``index`` (M, k) its integer coordinates, in chunks of at most ``_PAIR_CHUNK`` points, so a
    single huge box never materialises at once.
    """
    cnt = cnt.clamp(min=0)
    vol = cnt.prod(-1)
    cum = torch.cumsum(vol, 0)
    total = int(cum[-1]) if len(cum) else 0
    start = cum - vol
    for k0 in range(0, total, _PAIR_CHUNK):
        ks = torch.arange(k0, min(total, k0 + _PAIR_CHUNK), dtype=torch.int64)
        owner = torch.searchsorted(cum, ks, right=True)
        m = ks - start[owner]
        c = cnt[owner]
        idx = torch.empty((len(ks), cnt.shape[1]), dtype=torch.int64)
        for a in range(cnt.shape[1] - 1, -1, -1):
            idx[:, a] = m % c[:, a]
            m = m // c[:, a]
        yield owner, lo[owner] + idx


def _mesh_band(frames, tris, origin, shape, h, width):
    """Exact distance and closest surface point of the nodes within ``width`` of the triangles
    ``tris`` (M_t,) of ``frames`` (one mesh).

    Candidate nodes of a triangle are those in its bounding box grown by ``width``; a node's true
    closest triangle always lists it, so the minimum over candidates is exact for every node kept.
    Candidates farther than ``width`` from the triangle's plane are dropped before the in-plane
    part is computed.
    Returns (linear node index (M,) sorted, distance (M,), closest surface point (M, 3), closest
    triangle (M,)).
    """
    lo = torch.ceil((frames.lo[tris] - width - origin) / h).to(torch.int64).clamp(min=0)
    hi = torch.minimum(
        torch.floor((frames.hi[tris] + width - origin) / h).to(torch.int64), torch.tensor(shape, dtype=torch.int64) - 1
    )
    strides = torch.tensor([shape[1] * shape[2], shape[2], 1], dtype=torch.int64)
    nodes, d2s, owners = [], [], []
    w2 = width * width
    for owner, idx in _enumerate_boxes(lo, hi - lo + 1):
        t = tris[owner]
        p = origin + h * idx.to(torch.float64)
        z = ((p - frames.a[t]) * frames.n[t]).sum(-1)
        near = z.abs() <= width
        t, idx, p = t[near], idx[near], p[near]
        d2 = frames.distance2(t, *p.unbind(-1))
        keep = d2 <= w2
        nodes.append((idx[keep] * strides).sum(-1))
        d2s.append(d2[keep])
        owners.append(t[keep])
    if not nodes or sum(len(n) for n in nodes) == 0:
        return (
            torch.empty(0, dtype=torch.int64),
            torch.empty(0, dtype=torch.float64),
            torch.empty((0, 3), dtype=torch.float64),
            torch.empty(0, dtype=torch.int64),
        )
    nodes, d2, owner = _min_per_node(torch.cat(nodes), torch.cat(d2s), torch.cat(owners))
    p = origin + h * torch.stack(_unravel(nodes, shape), -1).to(torch.float64)
    cp = frames.closest_point(owner, p)
    return nodes, torch.linalg.vector_norm(p - cp, dim=-1), cp, owner


def _unravel(nodes, shape):
    return [nodes // (shape[1] * shape[2]), (nodes // shape[2]) % shape[1], nodes % shape[2]]


def _min_per_node(nodes, keys, *payload):
    """Keep, per node, the entry of smallest key; the result is sorted by node."""
    order = torch.from_numpy(np.lexsort((keys.numpy(), nodes.numpy())))
    nodes, keys = nodes[order], keys[order]
    first = torch.ones(len(nodes), dtype=torch.bool)
    first[1:] = nodes[1:] != nodes[:-1]
    return (nodes[first], keys[first], *(x[order][first] for x in payload))


def _mesh_inside(tri, origin, h, lo, hi):
    """Inside/outside of a watertight mesh at the nodes of the box [lo, hi] (inclusive, int (3,)).

    One ray per (x, y) column of nodes, cast along +z; a node is inside when an odd number of
    surface crossings lies below it. A crossing is a triangle whose xy projection contains the
    column. The columns are shifted by ~1e-6 cell in x and y (by irrational-ratio amounts) so
    they never run exactly through a mesh edge or vertex, or along a vertical face, which would
    double-count or miss crossings; only nodes within ~1e-6 cell of the surface can be affected,
    where the distance is ~0 anyway. Returns bool numpy (nx, ny, nz).
    """
    n = (hi - lo + 1).tolist()
    o = torch.as_tensor(origin, dtype=torch.float64)
    jitter = torch.tensor([math.sqrt(2.0), math.sqrt(3.0)], dtype=torch.float64) * (1e-6 * h)
    a2, b2, c2 = tri[:, 0, :2], tri[:, 1, :2], tri[:, 2, :2]
    area = (b2[:, 0] - a2[:, 0]) * (c2[:, 1] - a2[:, 1]) - (b2[:, 1] - a2[:, 1]) * (c2[:, 0] - a2[:, 0])
    tri = tri[area != 0]
    counts = torch.zeros(n[0] * n[1] * (n[2] + 1), dtype=torch.int64)
    if len(tri):
        tmin = tri[:, :, :2].amin(1)
        tmax = tri[:, :, :2].amax(1)
        clo = torch.maximum(torch.ceil((tmin - jitter - o[:2]) / h).to(torch.int64), lo[:2])
        chi = torch.minimum(torch.floor((tmax - jitter - o[:2]) / h).to(torch.int64), hi[:2])
        z0 = o[2] + h * lo[2]
        for owner, idx in _enumerate_boxes(clo, chi - clo + 1):
            p = o[:2] + h * idx.to(torch.float64) + jitter
            t = tri[owner]
            a, b, c = t[:, 0], t[:, 1], t[:, 2]

            def edge(u, v):
                return (v[:, 0] - u[:, 0]) * (p[:, 1] - u[:, 1]) - (v[:, 1] - u[:, 1]) * (p[:, 0] - u[:, 0])

            e_ab, e_bc, e_ca = edge(a, b), edge(b, c), edge(c, a)
            pos = (e_ab >= 0) & (e_bc >= 0) & (e_ca >= 0)
            neg = (e_ab <= 0) & (e_bc <= 0) & (e_ca <= 0)
            hit = pos | neg
            if not hit.any():
                continue
            e_ab, e_bc, e_ca = e_ab[hit], e_bc[hit], e_ca[hit]
            a, b, c = a[hit], b[hit], c[hit]
            # barycentric weight of a vertex is the edge function of the opposite edge
            z = (e_bc * a[:, 2] + e_ca * b[:, 2] + e_ab * c[:, 2]) / (e_bc + e_ca + e_ab)
            first_above = torch.floor((z - z0) / h).to(torch.int64) + 1
            first_above = first_above.clamp(0, n[2])
            col = (idx[hit, 0] - lo[0]) * n[1] + (idx[hit, 1] - lo[1])
            flat = col * (n[2] + 1) + first_above
            counts.index_add_(0, flat, torch.ones_like(flat))
    below = torch.cumsum(counts.reshape(n[0], n[1], n[2] + 1), dim=-1)[..., : n[2]]
    return (below % 2 == 1).numpy()


def _as_meshes(meshes):
    try:
        import trimesh
    except ImportError as exc:  # pragma: no cover - trimesh is a dependency
        raise ImportError("from_mesh needs trimesh. Fix: pip install trimesh") from exc
    if isinstance(meshes, trimesh.Trimesh):
        meshes = [meshes]
    meshes = list(meshes)
    if not meshes or not all(isinstance(m, trimesh.Trimesh) for m in meshes):
        raise ValueError(
            "from_mesh expects a trimesh.Trimesh or a non-empty list of them; got "
            f"{[type(m).__name__ for m in meshes]}. "
            "Fix: load scenes with trimesh.load(path, force='mesh') or pass scene.dump()."
        )
    return meshes


def _one_thread():
    """Run torch single-threaded inside the block (:func:`torch_gvimp.threads.thread_budget`).

    The mesh builder issues thousands of mid-sized torch ops; with several intra-op threads each
    op ends in a barrier, and on a loaded machine (the 2-core development box shared with other
    jobs) a descheduled thread stalls every barrier: the 300³ wam_desk build measured 88 s with
    2 threads against 21 s with 1. Single-threaded it is predictable; the bulk of the work (the
    distance transform) is single-threaded scipy anyway.
    """
    return thread_budget(1, 0, "cpu")


def mesh_grid_values(meshes, origin, shape, cell_size, band=2.0, passes=8):
    """Signed distance of the union of triangle meshes at every node: float64 numpy ``shape``.

    Scheme (per mesh ``m``; the union is ``min_m sdf_m`` as for boxes):

    1. Narrow band: for every node within ``band`` cells of the surface, the exact distance and
       closest surface point (exact point–triangle distances over the nodes in each triangle's
       bounding box grown by the band).
    2. Sign (watertight meshes only): parity of +z ray crossings, one ray per (x, y) column of
       nodes, over the mesh's bounding box.
    3. Away from the band: nearest-triangle propagation. The band nodes within one cell of the
       surface are seeds; a Euclidean distance transform (scipy ``distance_transform_edt`` with
       indices) gives every node its nearest seed; up to ``passes`` wavefront sweeps then let
       nodes on the borders between different planes' regions take over a 6-neighbour's seed
       when that one's closest point is nearer. A node's value is its exact distance to the
       triangle of the seed it ends with: a true distance to a piece of the surface, so it never
       undershoots, and exact whenever that triangle holds the node's closest point. Outside
       every mesh one propagation over the whole grid uses the seeds of all meshes; inside mesh
       ``m`` one over its bounding box uses the seeds of ``m`` only, so a node inside several
       meshes gets ``min_m (−depth_m)``.

    Accuracy at the nodes, against the exact box distances of the 300³ ``wam_desk`` grid
    (scripts/bench_sdf.py): at most 0.35 cell anywhere, 0.27 cell within 0.15 m of a surface,
    0.001 cell on average, every node off the surface with the right sign. Where two surfaces are
    at almost the same distance far away, the transform can pick the farther one; that is where
    the remaining error lives. Runs with one torch thread (see ``_one_thread``).

    Non-watertight meshes get no inside (with a warning): their distance is unsigned. Geometry
    outside the grid only counts through band nodes, so keep meshes inside the grid.
    """
    with _one_thread():
        return _mesh_grid_values(meshes, origin, shape, cell_size, band, passes)


def _mesh_grid_values(meshes, origin, shape, cell_size, band, passes):
    """Body of :func:`mesh_grid_values`."""
    if len(shape) != 3:
        raise ValueError(f"from_mesh builds 3-D grids only; got shape {tuple(shape)}. Fix: pass shape (X, Y, Z).")
    if not band >= 1.0:
        raise ValueError(
            f"band must be at least 1 cell (the exact band must reach every node next to the surface); got {band}. "
            "Fix: use the default band=2."
        )
    meshes = _as_meshes(meshes)
    h = float(cell_size)
    width = band * h
    shape = tuple(int(s) for s in shape)
    o = torch.as_tensor(np.asarray(origin, dtype=np.float64))
    grid_lo = torch.zeros(3, dtype=torch.int64)
    grid_hi = torch.tensor(shape, dtype=torch.int64) - 1
    grid_top = o.numpy() + h * (np.array(shape) - 1)
    tris = [torch.from_numpy(np.array(mesh.triangles, dtype=np.float64)).reshape(-1, 3, 3) for mesh in meshes]
    frames = _Frames(torch.cat(tris), torch.cat([torch.full((len(t),), i) for i, t in enumerate(tris)]))
    bands = []
    for i, mesh in enumerate(meshes):
        mine = torch.nonzero(frames.mesh == i).squeeze(-1)
        if len(mine) == 0:
            raise ValueError(f"mesh {i} has no triangle of non-zero area. Fix: drop it from the list.")
        lo_m, hi_m = np.array(mesh.bounds, dtype=np.float64)
        if (lo_m < o.numpy() - h).any() or (hi_m > grid_top + h).any():
            warnings.warn(
                f"mesh {i} (bounds {lo_m.tolist()} .. {hi_m.tolist()}) sticks out of the grid "
                f"({o.tolist()} .. {grid_top.tolist()}); the part outside only counts within the narrow band. "
                "Fix: enlarge the grid to contain the meshes.",
                stacklevel=4,
            )
        bands.append(_mesh_band(frames, mine, o, shape, h, width))
    all_nodes = torch.cat([b[0] for b in bands])
    if len(all_nodes) == 0:
        raise ValueError(
            f"no grid node lies within {band} cells of any mesh surface (grid origin {o.tolist()}, shape {shape}, "
            f"cell {h}). Fix: put the meshes inside the grid or use a finer cell_size."
        )
    nodes, dist, cp, tri = _min_per_node(all_nodes, *(torch.cat([b[k] for b in bands]) for k in (1, 2, 3)))
    values = _propagate(nodes, dist, cp, tri, frames, o, h, (0, 0, 0), shape, passes)

    inside_any = np.zeros(shape, dtype=bool)
    for i, (mesh, mesh_tri, (m_nodes, m_dist, m_cp, m_tri)) in enumerate(zip(meshes, tris, bands)):
        if not mesh.is_watertight:
            warnings.warn(
                f"mesh {i} is not watertight, so it has no inside and its distance is unsigned. "
                "Fix: repair it (trimesh.repair.fill_holes) or use its convex hull.",
                stacklevel=4,
            )
            continue
        lo_m, hi_m = (torch.from_numpy(x) for x in np.array(mesh.bounds, dtype=np.float64))
        lo = torch.maximum(torch.ceil((lo_m - o) / h).to(torch.int64), grid_lo)
        hi = torch.minimum(torch.floor((hi_m - o) / h).to(torch.int64), grid_hi)
        if (hi < lo).any() or len(m_nodes) == 0:
            continue
        inside = _mesh_inside(mesh_tri, o, h, lo, hi)
        if not inside.any():
            continue
        # local propagation over the bounding box grown by the band, from this mesh's seeds only
        # (one extra node each side absorbs rounding between the two ways the box is computed)
        glo = torch.maximum(lo - int(math.ceil(band)) - 1, grid_lo)
        ghi = torch.minimum(hi + int(math.ceil(band)) + 1, grid_hi)
        sub = tuple((ghi - glo + 1).tolist())
        local_idx = torch.stack(_unravel(m_nodes, shape), -1) - glo
        local = (local_idx * torch.tensor([sub[1] * sub[2], sub[2], 1])).sum(-1)
        depth = _propagate(local, m_dist, m_cp, m_tri, frames, o, h, tuple(glo.tolist()), sub, passes)
        off = (lo - glo).tolist()
        depth = depth[
            off[0] : off[0] + inside.shape[0], off[1] : off[1] + inside.shape[1], off[2] : off[2] + inside.shape[2]
        ]
        sl = tuple(slice(int(lo[a]), int(hi[a]) + 1) for a in range(3))
        region = values[sl]  # views: the writes below land in values / inside_any
        seen = inside_any[sl]
        neg = -depth[inside]
        region[inside] = np.where(seen[inside], np.minimum(region[inside], neg), neg)
        seen |= inside
    return values


def _propagate(nodes, dist, cp, tri, frames, o, h, lo, sub_shape, passes):
    """Nearest-triangle propagation over a box of grid nodes: float64 numpy ``sub_shape``.

    nodes: (M,) sorted linear indices into ``sub_shape`` of the band nodes; dist (M,) their exact
    distances, cp (M, 3) their closest surface points, tri (M,) the triangles (rows of
    ``frames``) those lie on; ``lo`` is the box's first node in the grid. Band nodes keep their
    exact distance. Every other node takes the seed (a band node within one cell of the surface)
    nearest to it, found by a Euclidean distance transform. Then, up to ``passes`` times, nodes on
    a border between the regions of different meshes (and afterwards the neighbours of nodes
    that changed) take over a 6-neighbour's seed when that seed's closest point is nearer: there
    the transform's nearest seed can belong to the wrong mesh. The value of a node is its exact
    distance to its final seed's triangle, which also corrects the seeds' closest points near
    edges and corners.
    """
    from scipy import ndimage

    X, Y, Z = sub_shape
    N = X * Y * Z
    strides = (Y * Z, Z, 1)
    # seeds within one cell only: the farther seeds are from the surface, the farther the
    # transform's nearest-seed regions drift from the true nearest-surface regions
    seed = torch.nonzero(dist <= h * (1 + 1e-9)).squeeze(-1)
    if len(seed) == 0:
        seed = torch.arange(len(nodes))
    is_free = np.ones(sub_shape, dtype=bool)
    is_free.reshape(-1)[nodes[seed].numpy()] = False
    nearest = torch.from_numpy(ndimage.distance_transform_edt(is_free, return_distances=False, return_indices=True))
    del is_free
    slot_of = torch.zeros(N, dtype=torch.int32)
    slot_of[nodes[seed]] = seed.to(torch.int32)
    slot = torch.empty(N, dtype=torch.int32)  # band row of each node's seed
    chunk = max(1, (1 << 20) // (Y * Z))
    for i0 in range(0, X, chunk):
        n = nearest[:, i0 : i0 + chunk].to(torch.int64)
        slot[i0 * Y * Z : (i0 + len(n[0])) * Y * Z] = slot_of[((n[0] * Y + n[1]) * Z + n[2]).view(-1)]
    del nearest, slot_of
    axes = [o[a].item() + h * (lo[a] + torch.arange(sub_shape[a], dtype=torch.float64)) for a in range(3)]
    cpx, cpy, cpz = (cp[:, a].contiguous() for a in range(3))
    is_band = torch.zeros(N, dtype=torch.bool)
    is_band[nodes] = True

    def coords(k):
        return axes[0][k // strides[0]], axes[1][(k // strides[1]) % Y], axes[2][k % Z]

    def gap2(s, x, y, z):
        s = s.to(torch.int64)
        return (x - cpx[s]).square_().add_((y - cpy[s]).square_()).add_((z - cpz[s]).square_())

    cand = torch.empty(0, dtype=torch.int64)
    if passes > 0:
        region = frames.plane.to(torch.int32)[tri][slot.to(torch.int64)].view(sub_shape)
        mark = torch.zeros(sub_shape, dtype=torch.bool)
        for a in range(3):
            diff = region.narrow(a, 0, sub_shape[a] - 1) != region.narrow(a, 1, sub_shape[a] - 1)
            mark.narrow(a, 0, sub_shape[a] - 1).logical_or_(diff)
            mark.narrow(a, 1, sub_shape[a] - 1).logical_or_(diff)
        del region, diff
        cand = torch.nonzero(mark.view(-1) & ~is_band).squeeze(-1)
        del mark
    offsets = [(a, step) for a in range(3) for step in (-1, 1)]
    for _ in range(passes):
        if len(cand) == 0:
            break
        ijk = (cand // strides[0], (cand // strides[1]) % Y, cand % Z)
        x, y, z = (axes[a][ijk[a]] for a in range(3))
        own = slot[cand]
        best, best_d = own, gap2(own, x, y, z)
        valid = []
        for a, step in offsets:
            ok = (ijk[a] + step >= 0) & (ijk[a] + step < sub_shape[a])
            valid.append(ok)
            nb = slot[torch.where(ok, cand + step * strides[a], cand)]
            d = gap2(nb, x, y, z)
            better = d < best_d
            best, best_d = torch.where(better, nb, best), torch.where(better, d, best_d)
        slot[cand] = best
        changed = best != own
        # next sweep: the neighbours of the nodes that just changed (a wavefront)
        nxt = torch.cat([cand[changed & ok] + step * strides[a] for (a, step), ok in zip(offsets, valid)])
        if len(nxt) > N // 64:  # many: a mark array beats sorting
            mark = torch.zeros(N, dtype=torch.bool)
            mark[nxt] = True
            cand = torch.nonzero(mark & ~is_band).squeeze(-1)
        else:
            cand = torch.unique(nxt)
            cand = cand[~is_band[cand]]
    # exact distance of every node to its seed's triangle, in chunks
    out = torch.empty(N, dtype=torch.float64)
    tri = tri.contiguous()
    step = 1 << 18
    for k0 in range(0, N, step):
        k = torch.arange(k0, min(N, k0 + step))
        t = tri.index_select(0, slot[k0 : k0 + len(k)].to(torch.int64))
        out[k0 : k0 + len(k)] = frames.distance2(t, *coords(k)).sqrt_()
    out[nodes] = dist
    return out.view(sub_shape).numpy()
