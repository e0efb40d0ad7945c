"""Signed distance fields: exact box/sphere distances, the multilinear lookup (exactness, clamping,
gradients, batching, dtypes), the occupancy and mesh builders against closed forms, and files."""

import doctest
import math

import numpy as np
import pytest
import torch
import trimesh

from torch_gvimp.sdf import SDFGrid, box_signed_distance, sphere_signed_distance
from torch_gvimp.sdf import builders as builders_module
from torch_gvimp.sdf import grid as grid_module

F64 = torch.float64

# SPEC §5 wam_desk: desk top, four legs, three shelf walls, four shelf boards (centre / full size)
WAM_DESK_CENTERS = [
    (0.19, 0.69, -0.21),
    (-0.46, 0.44, -0.61), (0.84, 0.44, -0.61), (-0.46, 0.94, -0.61), (0.84, 0.94, -0.61),
    (0.99, 0.39, -0.06), (0.99, -0.61, -0.06), (0.49, 0.39, -0.06),
    (0.99, -0.11, 0.89), (0.99, -0.11, 0.39), (0.99, -0.11, -0.11), (0.99, -0.11, -0.61),
]
WAM_DESK_SIZES = (
    [(1.40, 0.60, 0.05)] + [(0.10, 0.10, 0.80)] * 4 + [(0.60, 0.05, 1.90)] * 2 + [(0.40, 0.05, 1.90)]
    + [(0.60, 1.00, 0.05)] * 4
)


def reference_box_sdf(points, centers, sizes):
    """Independent numpy box distance: nearest point by clamping outside, nearest face inside."""
    points = np.asarray(points, dtype=np.float64)
    best = np.full(points.shape[:-1], np.inf)
    for c, s in zip(np.asarray(centers, float), np.asarray(sizes, float)):
        lo, hi = c - s / 2, c + s / 2
        nearest = np.clip(points, lo, hi)
        outside = np.sqrt(((points - nearest) ** 2).sum(-1))
        depth = np.minimum(points - lo, hi - points).min(-1)
        inside = np.all((points > lo) & (points < hi), -1)
        best = np.minimum(best, np.where(inside, -depth, outside))
    return best


def node_points(grid):
    """Coordinates of every node of grid: shape + (d,)."""
    axes = [grid.origin[a] + grid.cell_size * torch.arange(grid.shape[a], dtype=F64) for a in range(grid.dim)]
    return torch.stack(torch.meshgrid(*axes, indexing="ij"), -1)


def random_inside(grid, n, gen, margin=0.0):
    lo, hi = grid.bounds
    return lo + margin + (hi - lo - 2 * margin) * torch.rand(n, grid.dim, generator=gen, dtype=F64)


@pytest.fixture
def gen():
    return torch.Generator().manual_seed(0)


# ------------------------------------------------------------------ primitives


def test_box_signed_distance_closed_forms():
    centers = torch.tensor([[0.0, 0.0, 0.0]], dtype=F64)
    sizes = torch.tensor([[2.0, 4.0, 6.0]], dtype=F64)
    pts = torch.tensor(
        [
            [3.0, 0.0, 0.0],  # face: 2
            [4.0, 6.0, 0.0],  # edge: ‖(3, 4)‖ = 5
            [2.0, 3.0, 5.0],  # corner: ‖(1, 1, 2)‖
            [0.5, 0.0, 0.0],  # inside, nearest face x = 1: depth 0.5
            [0.0, 0.0, 0.0],  # centre: depth 1
        ],
        dtype=F64,
    )
    expect = torch.tensor([2.0, 5.0, math.sqrt(6.0), -0.5, -1.0], dtype=F64)
    torch.testing.assert_close(box_signed_distance(pts, centers, sizes), expect, rtol=0, atol=1e-15)
    # union = min; a second box far away changes nothing, one nearer takes over
    q = torch.tensor([[3.0, 0.0, 0.0], [3.5, 0.0, 0.0], [-9.0, 0.0, 0.0]], dtype=F64)
    two = box_signed_distance(q, [[0, 0, 0], [3.5, 0, 0]], [[2, 4, 6], [0.5, 0.5, 0.5]])
    torch.testing.assert_close(two, torch.tensor([0.25, -0.25, 8.0], dtype=F64))


def test_box_signed_distance_matches_reference_and_is_differentiable(gen):
    centers = torch.randn(4, 3, generator=gen, dtype=F64)
    sizes = 0.5 + torch.rand(4, 3, generator=gen, dtype=F64)
    pts = 2 * torch.randn(2000, 3, generator=gen, dtype=F64)
    got = box_signed_distance(pts, centers, sizes)
    np.testing.assert_allclose(got.numpy(), reference_box_sdf(pts.numpy(), centers.numpy(), sizes.numpy()), atol=1e-12)
    p = pts[:20].clone().requires_grad_(True)
    box_signed_distance(p, centers, sizes).sum().backward()
    norms = p.grad.norm(dim=-1)
    torch.testing.assert_close(norms, torch.ones_like(norms))  # a distance field has unit gradient


def test_sphere_signed_distance(gen):
    pts = torch.tensor([[3.0, 4.0, 0.0], [0.0, 0.0, 0.5], [10.0, 0.0, 0.0]], dtype=F64)
    got = sphere_signed_distance(pts, [[0.0, 0.0, 0.0], [10.0, 0.0, 1.0]], [1.0, 0.5])
    torch.testing.assert_close(got, torch.tensor([4.0, -0.5, 0.5], dtype=F64))
    p = torch.zeros(1, 3, dtype=F64, requires_grad=True)
    sphere_signed_distance(p, [[0.0, 0.0, 0.0]], [1.0]).sum().backward()
    assert torch.isfinite(p.grad).all()
    with pytest.raises(ValueError, match=r"points \(5, 2\).*centers \(1, 3\)"):
        sphere_signed_distance(torch.zeros(5, 2), [[0.0, 0.0, 0.0]], [1.0])


# ------------------------------------------------------------------ from_boxes


@pytest.mark.parametrize("d", [2, 3])
def test_from_boxes_exact_at_nodes_and_within_a_cell(d, gen):
    if d == 2:
        centers, sizes = [(12, 10), (-2.5, 10), (0, -5)], [(5, 7), (9, 7), (10, 5)]  # multi_obstacle_entropy1
        origin, shape, h = (-20, -10), (400, 300), 0.1
    else:
        centers, sizes = [(0.1, 0.2, -0.1), (-0.3, 0.0, 0.25)], [(0.4, 0.3, 0.2), (0.2, 0.5, 0.3)]
        origin, shape, h = (-0.7, -0.6, -0.5), (36, 31, 26), 0.04
    grid = SDFGrid.from_boxes(centers, sizes, origin, shape, h)
    assert grid.shape == shape and grid.values.dtype == F64
    nodes = node_points(grid)
    torch.testing.assert_close(grid.values, box_signed_distance(nodes, centers, sizes), rtol=0, atol=1e-12)
    np.testing.assert_allclose(grid.values.numpy(), reference_box_sdf(nodes.numpy(), centers, sizes), atol=1e-12)
    pts = random_inside(grid, 5000, gen)
    err = (grid(pts) - box_signed_distance(pts, centers, sizes)).abs()
    assert err.max() <= h
    assert (grid.values < 0).any() and (grid.values > 0).any()


def test_from_boxes_rejects_bad_boxes():
    with pytest.raises(ValueError, match=r"centers \(2, 2\), sizes \(1, 2\)"):
        SDFGrid.from_boxes([[0, 0], [1, 1]], [[1, 1]], (0, 0), (5, 5), 0.1)
    with pytest.raises(ValueError, match="positive"):
        SDFGrid.from_boxes([[0, 0]], [[1, -1]], (0, 0), (5, 5), 0.1)
    with pytest.raises(ValueError, match=r"shape \(5,\)"):
        SDFGrid.from_boxes([[0]], [[1]], (0,), (5,), 0.1)


def test_wam_desk_reduced_resolution(gen):
    h = 0.05
    grid = SDFGrid.from_boxes(WAM_DESK_CENTERS, WAM_DESK_SIZES, (-1.5, -1.5, -1.5), (60, 60, 60), h)
    nodes = node_points(grid)
    np.testing.assert_allclose(
        grid.values.numpy(), reference_box_sdf(nodes.numpy(), WAM_DESK_CENTERS, WAM_DESK_SIZES), atol=1e-12
    )
    lo, hi = grid.bounds
    torch.testing.assert_close(hi, torch.full((3,), -1.5 + 59 * h, dtype=F64))
    # the WAM base (origin) is clear of the scene; a point in the desk top is inside
    base = grid(torch.zeros(3, dtype=F64))
    assert abs(base - box_signed_distance(torch.zeros(3, dtype=F64), WAM_DESK_CENTERS, WAM_DESK_SIZES)) <= h
    assert grid(torch.tensor([0.19, 0.69, -0.21], dtype=F64)) < 0
    # the mesh builder agrees on the same scene
    meshes = [trimesh.creation.box(extents=s, transform=trimesh.transformations.translation_matrix(c))
              for c, s in zip(WAM_DESK_CENTERS, WAM_DESK_SIZES)]
    mesh_grid = SDFGrid.from_mesh(meshes, (-1.5, -1.5, -1.5), (60, 60, 60), h)
    assert (mesh_grid.values - grid.values).abs().max() <= 0.5 * h
    pts = random_inside(grid, 4000, gen)
    assert (mesh_grid(pts) - box_signed_distance(pts, WAM_DESK_CENTERS, WAM_DESK_SIZES)).abs().max() <= h


# ------------------------------------------------------------------ interpolation


def test_multilinear_functions_are_reproduced_exactly(gen):
    # 2-D: a + b x + c y + d x y
    a, b, c, dd = 0.3, -1.2, 2.5, 0.7
    grid2 = SDFGrid(torch.zeros(5, 4, dtype=F64), (-1.0, 0.5), 0.25)
    x = node_points(grid2)
    f2 = lambda p: a + b * p[..., 0] + c * p[..., 1] + dd * p[..., 0] * p[..., 1]  # noqa: E731
    grid2 = SDFGrid(f2(x), (-1.0, 0.5), 0.25)
    pts = random_inside(grid2, 1000, gen)
    torch.testing.assert_close(grid2(pts), f2(pts), rtol=0, atol=1e-13)
    # 3-D: every monomial of degree ≤ 1 per variable
    coef = torch.randn(8, generator=gen, dtype=F64)

    def f3(p):
        x, y, z = p.unbind(-1)
        terms = [torch.ones_like(x), x, y, z, x * y, x * z, y * z, x * y * z]
        return sum(k * t for k, t in zip(coef, terms))

    base = SDFGrid(torch.zeros(4, 6, 5, dtype=F64), (0.2, -0.4, 1.0), 0.3)
    grid3 = SDFGrid(f3(node_points(base)), (0.2, -0.4, 1.0), 0.3)
    pts = random_inside(grid3, 1000, gen)
    torch.testing.assert_close(grid3(pts), f3(pts), rtol=0, atol=1e-12)
    # at the nodes the lookup returns the node values
    torch.testing.assert_close(grid3(node_points(grid3)), grid3.values, rtol=0, atol=1e-12)


@pytest.mark.parametrize("d", [2, 3])
def test_clamping_outside_uses_nearest_boundary_node(d, gen):
    shape = (5, 6) if d == 2 else (4, 5, 3)
    values = torch.randn(shape, generator=gen, dtype=F64)
    grid = SDFGrid(values, (0.5,) * d, 0.2)
    lo, hi = grid.bounds
    far = lo - 3.0  # beyond the first corner in every coordinate
    torch.testing.assert_close(grid(far), values[(0,) * d])
    torch.testing.assert_close(grid(hi + 7.0), values[tuple(s - 1 for s in shape)])
    pts = lo + (hi - lo) * (3 * torch.rand(500, d, generator=gen, dtype=F64) - 1)  # mostly outside
    clamped = torch.maximum(torch.minimum(pts, hi), lo)
    torch.testing.assert_close(grid(pts), grid(clamped), rtol=0, atol=1e-14)
    # beyond one face along axis 0, the value is that of the boundary layer interpolated along the others
    p = torch.cat([hi[:1] + 1.0, lo[1:] + 0.5 * (hi[1:] - lo[1:])])
    q = torch.cat([hi[:1], p[1:]])
    torch.testing.assert_close(grid(p), grid(q))
    # and the gradient w.r.t. the points is zero out there
    p = far.clone().requires_grad_(True)
    grid(p).backward()
    assert torch.equal(p.grad, torch.zeros_like(p))


def _smooth_grid(d, gen):
    shape = (7, 6) if d == 2 else (6, 5, 7)
    values = torch.randn(shape, generator=gen, dtype=F64)
    return SDFGrid(values, (-0.3,) * d, 0.15)


def _points_off_cell_boundaries(grid, n, gen):
    """Random points whose continuous index has fractional part in [0.1, 0.9] on every axis."""
    idx = torch.stack([torch.randint(0, s - 1, (n,), generator=gen) for s in grid.shape], -1).to(F64)
    frac = 0.1 + 0.8 * torch.rand(n, grid.dim, generator=gen, dtype=F64)
    return grid.origin + grid.cell_size * (idx + frac)


@pytest.mark.parametrize("d", [2, 3])
def test_gradient_matches_central_differences(d, gen):
    grid = _smooth_grid(d, gen)
    pts = _points_off_cell_boundaries(grid, 200, gen).requires_grad_(True)
    grid(pts).sum().backward()
    eps = 1e-6
    fd = torch.stack(
        [(grid(pts.detach() + eps * e) - grid(pts.detach() - eps * e)) / (2 * eps) for e in torch.eye(d, dtype=F64)], -1
    )
    torch.testing.assert_close(pts.grad, fd, rtol=1e-7, atol=1e-7)


@pytest.mark.parametrize("d", [2, 3])
def test_value_and_grad_agrees_with_autograd(d, gen):
    grid = _smooth_grid(d, gen)
    lo, hi = grid.bounds
    pts = lo - 0.2 + (hi - lo + 0.4) * torch.rand(3, 40, d, generator=gen, dtype=F64)  # some outside
    p = pts.clone().requires_grad_(True)
    value = grid(p)
    (auto,) = torch.autograd.grad(value.sum(), p)
    v2, g2 = grid.value_and_grad(pts)
    assert v2.shape == (3, 40) and g2.shape == (3, 40, d)
    torch.testing.assert_close(v2, value.detach(), rtol=0, atol=1e-14)
    torch.testing.assert_close(g2, auto, rtol=0, atol=1e-12)
    outside = ((pts < lo) | (pts > hi))
    assert outside.any() and torch.equal(g2[outside], torch.zeros_like(g2[outside]))


def test_gradcheck_points_and_values():
    gen = torch.Generator().manual_seed(3)
    for shape in [(3, 4), (3, 3, 3)]:
        d = len(shape)
        values = torch.randn(shape, generator=gen, dtype=F64, requires_grad=True)
        probe = SDFGrid(values.detach(), (0.0,) * d, 0.5)
        pts = _points_off_cell_boundaries(probe, 5, gen).requires_grad_(True)
        assert torch.autograd.gradcheck(lambda v, p: SDFGrid(v, (0.0,) * d, 0.5)(p), (values, pts))
        grid = SDFGrid(values, (0.0,) * d, 0.5)
        assert torch.autograd.gradcheck(lambda p: grid.value_and_grad(p)[0], (pts,))


def test_gradient_wrt_values_is_the_interpolation_weights():
    values = torch.zeros(3, 3, dtype=F64, requires_grad=True)
    grid = SDFGrid(values, (0.0, 0.0), 1.0)
    grid(torch.tensor([0.25, 1.5], dtype=F64)).backward()
    expect = torch.zeros(3, 3, dtype=F64)
    expect[0, 1], expect[0, 2], expect[1, 1], expect[1, 2] = 0.75 * 0.5, 0.75 * 0.5, 0.25 * 0.5, 0.25 * 0.5
    torch.testing.assert_close(values.grad, expect)
    # learning: a few gradient steps move the field towards a target value at a point
    target = 0.8
    for _ in range(50):
        values.grad = None
        loss = (grid(torch.tensor([0.25, 1.5], dtype=F64)) - target) ** 2
        loss.backward()
        with torch.no_grad():
            values -= 1.0 * values.grad
    assert abs(grid(torch.tensor([0.25, 1.5], dtype=F64)).item() - target) < 1e-6


def test_batched_leading_shapes_equal_a_loop(gen):
    grid = _smooth_grid(3, gen)
    lo, hi = grid.bounds
    pts = lo - 0.1 + (hi - lo + 0.2) * torch.rand(4, 5, 7, 3, generator=gen, dtype=F64)
    batched = grid(pts)
    assert batched.shape == (4, 5, 7)
    loop = torch.stack([grid(p) for p in pts.reshape(-1, 3)]).reshape(4, 5, 7)
    torch.testing.assert_close(batched, loop, rtol=0, atol=0)
    v, g = grid.value_and_grad(pts)
    gl = torch.stack([grid.value_and_grad(p)[1] for p in pts.reshape(-1, 3)]).reshape(4, 5, 7, 3)
    torch.testing.assert_close(g, gl, rtol=0, atol=0)
    assert grid(torch.empty(0, 3, dtype=F64)).shape == (0,)


def test_dtype_follows_points_and_cache_tracks_edits(gen):
    grid = _smooth_grid(2, gen)
    pts = random_inside(grid, 100, gen)
    out32 = grid(pts.float())
    assert out32.dtype == torch.float32 and grid.values.dtype == F64
    torch.testing.assert_close(out32.double(), grid(pts), rtol=0, atol=1e-5)
    v, g = grid.value_and_grad(pts.float())
    assert v.dtype == g.dtype == torch.float32
    # an in-place edit of the values shows in later float32 lookups (the cached cast is refreshed)
    with torch.no_grad():
        grid.values.add_(1.0)
    torch.testing.assert_close(grid(pts.float()).double(), grid(pts), rtol=0, atol=1e-5)
    g32 = grid.to(dtype=torch.float32)
    assert g32.values.dtype == torch.float32 and g32.shape == grid.shape and g32 is not grid
    torch.testing.assert_close(g32(pts.float()), grid(pts).float())


def test_nan_points_give_nan():
    grid = SDFGrid(torch.ones(3, 3, dtype=F64), (0, 0), 1.0)
    out = grid(torch.tensor([[float("nan"), 0.5], [0.5, 0.5]], dtype=F64))
    assert torch.isnan(out[0]) and out[1] == 1.0


def test_error_messages_list_shapes():
    grid = SDFGrid(torch.zeros(4, 5, 6, dtype=F64), (0, 0, 0), 0.1)
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\).*\(4, 5, 6\).*\(7, 2\)"):
        grid(torch.zeros(7, 2, dtype=F64))
    with pytest.raises(ValueError, match=r"2 NaN/inf entries.*Fix"):
        SDFGrid(torch.tensor([[0.0, float("nan")], [float("inf"), 1.0]]), (0, 0), 1.0)
    with pytest.raises(ValueError, match=r"at least 2 nodes.*\(1, 5\)"):
        SDFGrid(torch.zeros(1, 5), (0, 0), 1.0)
    with pytest.raises(ValueError, match=r"shape \(5,\)"):
        SDFGrid(torch.zeros(5), (0,), 1.0)
    with pytest.raises(ValueError, match=r"origin must hold 2.*\(3, 3\)"):
        SDFGrid(torch.zeros(3, 3), (0, 0, 0), 1.0)
    with pytest.raises(ValueError, match="cell_size"):
        SDFGrid(torch.zeros(3, 3), (0, 0), 0.0)


def test_numpy_values_and_properties():
    values = np.arange(12, dtype=np.float64).reshape(3, 4)
    grid = SDFGrid(values, np.array([1.0, 2.0]), 0.5)
    assert isinstance(grid.values, torch.Tensor) and grid.values.dtype == F64
    values[0, 0] = 99.0  # the grid holds its own copy
    assert grid.values[0, 0] == 0.0
    assert grid.dim == 2 and grid.shape == (3, 4) and grid.cell_size == 0.5
    lo, hi = grid.bounds
    torch.testing.assert_close(lo, torch.tensor([1.0, 2.0], dtype=F64))
    torch.testing.assert_close(hi, torch.tensor([2.0, 3.5], dtype=F64))
    assert SDFGrid(np.zeros((2, 2), dtype=np.int64), (0, 0), 1.0).values.dtype == F64


# ------------------------------------------------------------------ occupancy


@pytest.mark.parametrize("d", [2, 3])
def test_from_occupancy_sign_and_distances(d, gen):
    shape = (40, 30) if d == 2 else (24, 20, 22)
    occ = np.zeros(shape, dtype=bool)
    lo_i, hi_i = (10, 8, 6)[:d], (17, 13, 12)[:d]
    occ[tuple(slice(a, b + 1) for a, b in zip(lo_i, hi_i))] = True
    origin, h = (-1.0, 0.5, 0.2)[:d], 0.1
    grid = SDFGrid.from_occupancy(occ, origin, h)
    vals = grid.values.numpy()
    assert (vals[occ] < 0).all() and (vals[~occ] > 0).all()
    assert np.isclose(vals[occ].max(), -h) and np.isclose(vals[~occ].min(), h)
    # outside, the distance to the box spanned by the occupied nodes: exact at nodes, within a cell between
    o = np.array(origin)
    box_c = o + h * (np.array(lo_i) + np.array(hi_i)) / 2
    box_s = h * (np.array(hi_i) - np.array(lo_i))
    nodes = node_points(grid).numpy()
    np.testing.assert_allclose(vals[~occ], reference_box_sdf(nodes[~occ], [box_c], [box_s]), atol=1e-12)
    pts = random_inside(grid, 3000, gen)
    exact = torch.from_numpy(reference_box_sdf(pts.numpy(), [box_c], [box_s]))
    far = exact > h
    assert far.sum() > 1000
    assert (grid(pts)[far] - exact[far]).abs().max() <= h
    # inside: minus the distance (in cells, times h) to the nearest free node
    centre = tuple((a + b) // 2 for a, b in zip(lo_i, hi_i))
    depth = min(min(c - a + 1, b - c + 1) for c, a, b in zip(centre, lo_i, hi_i))
    assert np.isclose(vals[centre], -h * depth)


def test_from_occupancy_rejects_bad_maps():
    with pytest.raises(ValueError, match="bool"):
        SDFGrid.from_occupancy(np.zeros((4, 4)), (0, 0), 0.1)
    with pytest.raises(ValueError, match="no occupied cell.*Fix"):
        SDFGrid.from_occupancy(np.zeros((4, 4), bool), (0, 0), 0.1)
    with pytest.raises(ValueError, match=r"\(4,\)"):
        SDFGrid.from_occupancy(np.zeros(4, bool), (0,), 0.1)
    assert SDFGrid.from_occupancy(torch.eye(4, dtype=torch.bool), (0, 0), 0.1).shape == (4, 4)


# ------------------------------------------------------------------ meshes


def test_from_mesh_box_with_transform(gen):
    h = 0.05
    origin, shape = (-0.8, -0.7, -0.6), (33, 30, 27)
    centre, extents = (0.13, -0.08, 0.04), (0.5, 0.3, 0.42)
    box = trimesh.creation.box(extents=extents, transform=trimesh.transformations.translation_matrix(centre))
    threads = torch.get_num_threads()
    grid = SDFGrid.from_mesh(box, origin, shape, h)
    assert torch.get_num_threads() == threads  # the builder's single-thread section is undone
    nodes = node_points(grid)
    exact_nodes = box_signed_distance(nodes, [centre], [extents])
    assert ((grid.values < 0) == (exact_nodes < 0)).float().mean() > 0.999  # the sign is right
    assert (grid.values - exact_nodes).abs().max() <= 0.25 * h
    pts = random_inside(grid, 4000, gen)
    err = (grid(pts) - box_signed_distance(pts, [centre], [extents])).abs()
    assert err.max() <= h


def test_from_mesh_rotated_box(gen):
    h = 0.04
    extents = torch.tensor([0.5, 0.25, 0.3], dtype=F64)
    rot = trimesh.transformations.rotation_matrix(0.6, [1.0, 2.0, 0.5])
    transform = rot.copy()
    transform[:3, 3] = [0.05, -0.03, 0.02]
    box = trimesh.creation.box(extents=extents.numpy(), transform=transform)
    grid = SDFGrid.from_mesh(box, (-0.6, -0.6, -0.6), (31, 31, 31), h)
    pts = random_inside(grid, 4000, gen)
    R = torch.from_numpy(transform[:3, :3])
    local = (pts - torch.from_numpy(transform[:3, 3])) @ R  # into the box frame
    exact = box_signed_distance(local, torch.zeros(1, 3, dtype=F64), extents[None])
    assert (grid(pts) - exact).abs().max() <= h


def test_from_mesh_sphere(gen):
    h, r = 0.05, 0.42
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=r)
    sphere.apply_translation([0.03, -0.02, 0.01])
    grid = SDFGrid.from_mesh(sphere, (-0.7, -0.7, -0.7), (29, 29, 29), h)
    pts = random_inside(grid, 4000, gen)
    exact = sphere_signed_distance(pts, [[0.03, -0.02, 0.01]], [r])
    assert (grid(pts) - exact).abs().max() <= 1.5 * h
    assert grid(torch.tensor([0.03, -0.02, 0.01], dtype=F64)) < -r + 1.5 * h


def test_from_mesh_overlapping_boxes_is_min_of_sdfs(gen):
    h = 0.04
    centers, sizes = [(0.0, 0.0, 0.0), (0.2, 0.05, 0.1)], [(0.5, 0.4, 0.3), (0.4, 0.4, 0.5)]
    meshes = [trimesh.creation.box(extents=s, transform=trimesh.transformations.translation_matrix(c))
              for c, s in zip(centers, sizes)]
    grid = SDFGrid.from_mesh(meshes, (-0.5, -0.5, -0.5), (26, 26, 26), h)
    boxes = SDFGrid.from_boxes(centers, sizes, (-0.5, -0.5, -0.5), (26, 26, 26), h)
    assert (grid.values - boxes.values).abs().max() <= 0.25 * h
    pts = random_inside(grid, 3000, gen)
    assert (grid(pts) - box_signed_distance(pts, centers, sizes)).abs().max() <= h


def test_from_mesh_errors_and_warnings():
    box = trimesh.creation.box(extents=(0.2, 0.2, 0.2))
    with pytest.raises(ValueError, match="3-D"):
        SDFGrid.from_mesh(box, (0, 0), (10, 10), 0.1)
    with pytest.raises(ValueError, match="Trimesh"):
        SDFGrid.from_mesh(["not a mesh"], (0, 0, 0), (10, 10, 10), 0.1)
    with pytest.raises(ValueError, match="no grid node"), pytest.warns(UserWarning, match="sticks out"):
        SDFGrid.from_mesh(box.copy().apply_translation([50, 0, 0]), (0, 0, 0), (5, 5, 5), 0.1)
    open_box = box.copy()
    open_box.update_faces(np.arange(len(box.faces)) != 0)  # drop one triangle: not watertight
    with pytest.warns(UserWarning, match="not watertight"):
        grid = SDFGrid.from_mesh(open_box, (-0.3, -0.3, -0.3), (13, 13, 13), 0.05)
    assert (grid.values >= 0).all()


# ------------------------------------------------------------------ files


def test_save_load_round_trip(tmp_path):
    values = torch.randn(5, 6, 7, dtype=F64)
    grid = SDFGrid(values, (0.1, -0.2, 0.3), 0.05)
    path = tmp_path / "grid.npz"
    grid.save(path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grid.npz"]  # no temporary left behind
    back = SDFGrid.load(path)
    assert torch.equal(back.values, values) and back.cell_size == 0.05
    torch.testing.assert_close(back.origin, grid.origin, rtol=0, atol=0)
    grid32 = SDFGrid(values.float(), (0, 0, 0), 1.0)
    grid32.save(tmp_path / "g32.npz")
    assert SDFGrid.load(tmp_path / "g32.npz").values.dtype == torch.float32


def test_load_rejects_bad_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="Fix"):
        SDFGrid.load(tmp_path / "missing.npz")
    bad = np.zeros((4, 4))
    bad[1, 2] = np.nan
    np.savez(tmp_path / "nan.npz", values=bad, origin=np.zeros(2), cell_size=0.1)
    with pytest.raises(ValueError, match=r"1 NaN/inf.*Fix"):
        SDFGrid.load(tmp_path / "nan.npz")
    np.savez(tmp_path / "flat.npz", values=np.zeros(4), origin=np.zeros(1), cell_size=0.1)
    with pytest.raises(ValueError, match=r"shape \(4,\).*Fix"):
        SDFGrid.load(tmp_path / "flat.npz")
    np.savez(tmp_path / "keys.npz", values=np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"lacks the keys \['origin', 'cell_size'\].*Fix"):
        SDFGrid.load(tmp_path / "keys.npz")
    (tmp_path / "junk.npz").write_text("not a zip")
    with pytest.raises(ValueError, match="Fix"):
        SDFGrid.load(tmp_path / "junk.npz")


def test_docstring_examples_run():
    for module in (grid_module, builders_module):
        result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
        assert result.failed == 0 and result.attempted > 0


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("shape", [(7, 9, 11), (13, 8), (2, 2, 2)])
def test_compiled_cpu_lookup_equals_the_torch_lookup(shape, dtype):
    """sdf.fastcpu (numba, used without an autograd graph on the CPU) gives the torch lookup's
    values: inside, outside (clamped), on the last node and for NaN points."""
    from torch_gvimp.sdf import fastcpu
    if not fastcpu.available():
        pytest.skip("numba not installed: the torch lookup is the only path")
    g = torch.Generator().manual_seed(0)
    d = len(shape)
    grid = SDFGrid(torch.randn(shape, generator=g, dtype=torch.float64), origin=[-1.0] * d, cell_size=0.3)
    pts = (torch.rand(4000, d, generator=g, dtype=torch.float64) * 6 - 3).to(dtype)
    pts[0] = float("nan")
    pts[1] = torch.tensor([-1.0 + 0.3 * (n - 1) for n in shape], dtype=dtype)       # the last node exactly
    fast = grid(pts)
    _, _, _, t, corner = grid._prepare(pts)                                          # the torch path
    ref = grid._lerp(corner, t)
    assert torch.equal(torch.isnan(fast), torch.isnan(ref)) and bool(torch.isnan(fast[0]))
    ok = ~torch.isnan(ref)
    tol = 1e-12 if dtype == torch.float64 else 1e-5
    assert torch.allclose(fast[ok], ref[ok], atol=tol, rtol=0)
    with torch.enable_grad():                                                        # a graph: torch path
        p = pts[2:].clone().requires_grad_(True)
        v = grid(p)
        assert v.requires_grad and torch.allclose(v.detach(), fast[2:], atol=tol, rtol=0)
