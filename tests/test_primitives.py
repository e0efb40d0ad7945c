"""Exact primitive SDFs (torch_gvimp.sdf.primitives) against independent references.

References: closed forms written another way (per-axis clamps; the cylinder in (radial, axial)
coordinates from its world axis; the capsule's closest point on its world segment), trimesh's
exact point–mesh signed distance on finely tessellated meshes posed by trimesh itself (with a
tolerance from the tessellation), scipy's rotations, and central differences (gradcheck).
Both evaluation paths are tested: the compiled CPU kernel and the torch operations.
"""
import math

import numpy as np
import pytest
import torch
import trimesh
from scipy.spatial.transform import Rotation

from torch_gvimp.sdf import SDFGrid
from torch_gvimp.sdf import primitives as prims
from torch_gvimp.sdf.primitives import (Box, Capsule, Cone, Cylinder, PrimitiveSDF, Sphere, rotation_2d,
                                        rotation_from_quaternion, rotation_from_rpy)

F64 = torch.float64


@pytest.fixture(params=["kernel", "torch"])
def backend(request, monkeypatch):
    """Run a test on the compiled kernel and again on the torch operations."""
    if request.param == "torch":
        monkeypatch.setattr(prims, "_kernel_usable", lambda points: False)
    elif not prims._kernel_usable(torch.zeros(1, 3, dtype=F64)):
        pytest.skip("numba kernel not available")
    return request.param


def random_pose(seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(-0.5, 0.5, 3), Rotation.random(random_state=seed).as_matrix()


def sample_points(rng, lo, hi, n):
    return rng.uniform(lo, hi, (n, 3))


# ------------------------------------------------------------------ references (numpy, world frame)

def ref_box(p, t, R, size):
    x = (p - t) @ R                                   # local coordinates, by hand
    h = np.asarray(size) / 2
    closest = np.clip(x, -h, h)
    outside = np.linalg.norm(x - closest, axis=-1)
    depth = np.min(h - np.abs(x), axis=-1)
    return np.where(outside > 0, outside, -depth)


def ref_cylinder(p, t, R, radius, length):
    a = R[:, 2]                                       # the axis in the world
    v = p - t
    z = v @ a
    rho = np.linalg.norm(v - z[:, None] * a, axis=-1)
    half = length / 2
    outside = np.hypot(np.maximum(rho - radius, 0), np.maximum(np.abs(z) - half, 0))
    depth = np.minimum(radius - rho, half - np.abs(z))
    return np.where(outside > 0, outside, -depth)


def ref_capsule(p, t, R, radius, length):
    a = R[:, 2]
    e0, e1 = t - a * length / 2, t + a * length / 2
    s = np.clip((p - e0) @ (e1 - e0) / length**2, 0, 1)
    return np.linalg.norm(p - (e0 + s[:, None] * (e1 - e0)), axis=-1) - radius


def ref_mesh(mesh, p):
    return -trimesh.proximity.signed_distance(mesh, p)   # trimesh: positive inside


def posed(mesh, t, R):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    mesh = mesh.copy()
    mesh.apply_transform(T)
    return mesh


def evaluate(prim, p, dtype=F64):
    return PrimitiveSDF([prim])(torch.as_tensor(p, dtype=dtype)).double().numpy()


# ------------------------------------------------------------------ exact distances

@pytest.mark.parametrize("seed", [0, 1])
def test_box_against_clamp_form_and_mesh(seed, backend):
    t, R = random_pose(seed)
    size = (0.6, 0.4, 0.2)
    rng = np.random.default_rng(10 + seed)
    p = t + sample_points(rng, -0.6, 0.6, 3000)
    got = evaluate(Box(size=size, position=t, rotation=R), p)
    want = ref_box(p, t, R, size)
    assert (want < 0).sum() > 50 and (want > 0).sum() > 50
    np.testing.assert_allclose(got, want, atol=1e-12)
    mesh = posed(trimesh.creation.box(extents=size), t, R)   # a box mesh is exact
    np.testing.assert_allclose(got[:300], ref_mesh(mesh, p[:300]), atol=1e-9)


def test_sphere(backend):
    t, R = random_pose(3)
    rng = np.random.default_rng(3)
    p = t + sample_points(rng, -0.5, 0.5, 2000)
    got = evaluate(Sphere(radius=0.3, position=t), p)
    np.testing.assert_allclose(got, np.sqrt(((p - t) ** 2).sum(-1)) - 0.3, atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1])
def test_cylinder_against_radial_axial_form_and_mesh(seed, backend):
    t, R = random_pose(20 + seed)
    radius, length = 0.25, 0.7
    rng = np.random.default_rng(seed)
    p = t + sample_points(rng, -0.6, 0.6, 3000)
    got = evaluate(Cylinder(radius=radius, length=length, position=t, rotation=R), p)
    want = ref_cylinder(p, t, R, radius, length)
    assert (want < 0).sum() > 50 and (want > 0).sum() > 50
    np.testing.assert_allclose(got, want, atol=1e-12)
    # a 1024-gon prism lies inside the cylinder, within r (1 − cos(π/1024)) = 1.2e-6 of it
    mesh = posed(trimesh.creation.cylinder(radius=radius, height=length, sections=1024), t, R)
    np.testing.assert_allclose(got[:300], ref_mesh(mesh, p[:300]), atol=3e-6)


@pytest.mark.parametrize("seed", [0, 1])
def test_capsule_against_segment_form(seed, backend):
    t, R = random_pose(30 + seed)
    radius, length = 0.15, 0.5
    rng = np.random.default_rng(seed)
    p = t + sample_points(rng, -0.6, 0.6, 3000)
    got = evaluate(Capsule(radius=radius, length=length, position=t, rotation=R), p)
    want = ref_capsule(p, t, R, radius, length)
    assert (want < 0).sum() > 50 and (want > 0).sum() > 50
    np.testing.assert_allclose(got, want, atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1])
def test_cone_against_mesh(seed, backend):
    t, R = random_pose(40 + seed)
    radius, height = 0.3, 0.6
    rng = np.random.default_rng(seed)
    p = t + sample_points(rng, -0.4, 0.4, 600)
    got = evaluate(Cone(radius=radius, height=height, position=t, rotation=R), p)
    # trimesh's cone: base at z = 0, tip at z = height; MoveIt's is centred
    base = trimesh.creation.cone(radius=radius, height=height, sections=1024)
    base.apply_translation([0, 0, -height / 2])
    want = ref_mesh(posed(base, t, R), p)
    assert (want < 0).sum() > 30 and (want > 0).sum() > 30
    np.testing.assert_allclose(got, want, atol=2e-6)     # the 1024-gon: r (1 − cos(π/1024)) = 1.4e-6


def test_cone_special_points(backend):
    """MoveIt's cone: tip at +h/2, base centred at −h/2; distances along the axis by hand."""
    cone = Cone(radius=0.2, height=0.4)
    p = np.array([[0, 0, 0.2], [0, 0, -0.2], [0.2, 0, -0.2], [0.1, 0, 0.0],   # tip, base centre, rim, slant
                  [0, 0, 0.3], [0, 0, -0.25], [0, 0, -0.19], [0.3, 0, -0.2]])
    want = [0.0, 0.0, 0.0, 0.0, 0.1, 0.05, -0.01, 0.1]
    np.testing.assert_allclose(evaluate(cone, p), want, atol=1e-12)


def test_rotated_pose_equals_local_evaluation(backend):
    """sdf of a posed primitive at p = sdf of the primitive at the origin at Rᵀ(p − t)."""
    rng = np.random.default_rng(5)
    for make in (lambda **k: Box(size=(0.3, 0.5, 0.2), **k), lambda **k: Cylinder(radius=0.2, length=0.4, **k),
                 lambda **k: Capsule(radius=0.1, length=0.3, **k), lambda **k: Cone(radius=0.2, height=0.5, **k)):
        t, R = random_pose(int(rng.integers(1000)))
        p = t + sample_points(rng, -0.5, 0.5, 500)
        local = (p - t) @ R
        np.testing.assert_allclose(evaluate(make(position=t, rotation=R), p), evaluate(make(), local), atol=1e-12)


def test_2d_box_and_circle(backend):
    R = rotation_2d(0.4).numpy()
    t = np.array([0.3, -0.2])
    box = Box(size=(0.8, 0.4), position=t, rotation=R)
    rng = np.random.default_rng(0)
    p = t + rng.uniform(-0.7, 0.7, (2000, 2))
    x = (p - t) @ R
    h = np.array([0.4, 0.2])
    outside = np.linalg.norm(x - np.clip(x, -h, h), axis=-1)
    want = np.where(outside > 0, outside, -np.min(h - np.abs(x), -1))
    got = PrimitiveSDF([box])(torch.as_tensor(p)).numpy()
    np.testing.assert_allclose(got, want, atol=1e-12)
    # union with a circle: the minimum of the two, and the grid of the box matches from_boxes when unrotated
    circle = Sphere(radius=0.25, position=(-0.5, 0.4))
    both = PrimitiveSDF([box, circle])(torch.as_tensor(p)).numpy()
    np.testing.assert_allclose(both, np.minimum(want, np.linalg.norm(p - [-0.5, 0.4], axis=-1) - 0.25), atol=1e-12)
    plain = PrimitiveSDF([Box(size=(0.8, 0.4), position=t)]).to_grid((-1, -1), (41, 41), 0.05)
    ref = SDFGrid.from_boxes([t.tolist()], [[0.8, 0.4]], (-1, -1), (41, 41), 0.05)
    torch.testing.assert_close(plain.values, ref.values, atol=1e-12, rtol=0)


# ------------------------------------------------------------------ unions, batching, dtypes, grids

def scene():
    rng = np.random.default_rng(7)
    out = []
    for i in range(14):
        t, R = rng.uniform(-1, 1, 3), Rotation.random(random_state=100 + i).as_matrix()
        kind = i % 5
        if kind == 0:
            out.append(Box(size=rng.uniform(0.05, 0.4, 3), position=t, rotation=R))
        elif kind == 1:
            out.append(Sphere(radius=rng.uniform(0.05, 0.3), position=t))
        elif kind == 2:
            out.append(Cylinder(radius=rng.uniform(0.05, 0.2), length=rng.uniform(0.1, 0.5), position=t, rotation=R))
        elif kind == 3:
            out.append(Capsule(radius=rng.uniform(0.05, 0.2), length=rng.uniform(0.1, 0.5), position=t, rotation=R))
        else:
            out.append(Cone(radius=rng.uniform(0.05, 0.2), height=rng.uniform(0.1, 0.5), position=t, rotation=R))
    return out


def test_union_is_min_over_single_primitives(backend):
    ps = scene()
    rng = np.random.default_rng(1)
    p = torch.as_tensor(rng.uniform(-1.3, 1.3, (5000, 3)))
    union = PrimitiveSDF(ps)(p)
    singles = torch.stack([PrimitiveSDF([q])(p) for q in ps]).amin(0)
    torch.testing.assert_close(union, singles, atol=1e-12, rtol=0)
    assert (union < 0).sum() > 20


def test_kernel_and_torch_paths_agree_with_gradients(monkeypatch):
    if not prims._kernel_usable(torch.zeros(1, 3, dtype=F64)):
        pytest.skip("numba kernel not available")
    sdf = PrimitiveSDF(scene())
    rng = np.random.default_rng(2)
    p = torch.as_tensor(rng.uniform(-1.3, 1.3, (4000, 3))).requires_grad_(True)
    v_kernel = sdf(p)
    (g_kernel,) = torch.autograd.grad(v_kernel.sum(), p)
    monkeypatch.setattr(prims, "_kernel_usable", lambda points: False)
    v_torch = sdf(p)
    (g_torch,) = torch.autograd.grad(v_torch.sum(), p)
    torch.testing.assert_close(v_kernel, v_torch, atol=1e-12, rtol=0)
    torch.testing.assert_close(g_kernel, g_torch, atol=1e-9, rtol=0)
    # the gradient of a distance field has unit length almost everywhere
    torch.testing.assert_close(g_kernel.norm(dim=-1), torch.ones(4000, dtype=F64), atol=1e-9, rtol=0)


def test_value_and_grad_equals_torch_autograd(monkeypatch):
    """value_and_grad (the kernel's analytic gradient where numba is there) against autograd
    through the torch operations."""
    sdf = PrimitiveSDF(scene())
    rng = np.random.default_rng(6)
    p = torch.as_tensor(rng.uniform(-1.3, 1.3, (4, 500, 3)))
    value, grad = sdf.value_and_grad(p)
    monkeypatch.setattr(prims, "_kernel_usable", lambda points: False)
    q = p.clone().requires_grad_(True)
    want_value = sdf(q)
    (want_grad,) = torch.autograd.grad(want_value.sum(), q)
    assert value.shape == (4, 500) and grad.shape == (4, 500, 3)
    torch.testing.assert_close(value, want_value.detach(), atol=1e-12, rtol=0)
    torch.testing.assert_close(grad, want_grad, atol=1e-9, rtol=0)
    torch.testing.assert_close(sdf.value_and_grad(p)[1], want_grad, atol=1e-9, rtol=0)   # the torch branch


def test_leading_shape_nan_and_float32(backend):
    sdf = PrimitiveSDF(scene())
    rng = np.random.default_rng(3)
    p64 = torch.as_tensor(rng.uniform(-1.3, 1.3, (2, 3, 5, 7, 3)))
    v64 = sdf(p64)
    assert v64.shape == (2, 3, 5, 7) and v64.dtype == F64
    torch.testing.assert_close(v64.reshape(-1), sdf(p64.reshape(-1, 3)), atol=0, rtol=0)
    p32 = p64.float().requires_grad_(True)
    v32 = sdf(p32)
    assert v32.dtype == torch.float32
    torch.testing.assert_close(v32.double(), v64, atol=2e-6, rtol=0)
    (g32,) = torch.autograd.grad(v32.sum(), p32)
    q = p64.clone().requires_grad_(True)
    (g64,) = torch.autograd.grad(sdf(q).sum(), q)
    assert g32.dtype == torch.float32
    assert (g32.double() - g64).abs().max() < 1e-3
    bad = torch.tensor([[math.nan, 0.0, 0.0], [0.0, 0.0, 0.0]], dtype=F64)
    out = sdf(bad)
    assert math.isnan(out[0]) and math.isfinite(out[1])


def test_to_grid_equals_direct_evaluation(backend):
    sdf = PrimitiveSDF(scene())
    origin, shape, h = (-1.2, -1.1, -1.0), (25, 23, 21), 0.1
    grid = sdf.to_grid(origin, shape, h)
    axes = [origin[a] + h * torch.arange(shape[a], dtype=F64) for a in range(3)]
    nodes = torch.stack(torch.meshgrid(*axes, indexing="ij"), -1)
    torch.testing.assert_close(grid.values, sdf(nodes), atol=1e-12, rtol=0)
    torch.testing.assert_close(grid(nodes), sdf(nodes), atol=1e-12, rtol=0)
    assert grid.shape == shape and grid.cell_size == h and grid.values.dtype == F64
    assert sdf.to_grid(origin, shape, h, dtype=torch.float32).values.dtype == torch.float32


def test_bounds_match_mesh_bounds():
    t, R = random_pose(9)
    pairs = [
        (Box(size=(0.3, 0.2, 0.5), position=t, rotation=R), posed(trimesh.creation.box(extents=(0.3, 0.2, 0.5)), t, R)),
        (Sphere(radius=0.2, position=t), posed(trimesh.creation.icosphere(subdivisions=6, radius=0.2), t, R)),
        (Cylinder(radius=0.2, length=0.5, position=t, rotation=R),
         posed(trimesh.creation.cylinder(radius=0.2, height=0.5, sections=2048), t, R)),
        (Capsule(radius=0.1, length=0.4, position=t, rotation=R),
         posed(trimesh.creation.capsule(height=0.4, radius=0.1, count=[256, 256]), t, R)),
    ]
    cone_mesh = trimesh.creation.cone(radius=0.2, height=0.4, sections=2048)
    cone_mesh.apply_translation([0, 0, -0.2])
    pairs.append((Cone(radius=0.2, height=0.4, position=t, rotation=R), posed(cone_mesh, t, R)))
    for prim, mesh in pairs:
        lo, hi = PrimitiveSDF([prim]).bounds
        # the tessellations lie inside the solids, within 1e-3 of their extremes
        np.testing.assert_allclose(lo.numpy(), mesh.bounds[0], atol=1e-3, err_msg=type(prim).__name__)
        np.testing.assert_allclose(hi.numpy(), mesh.bounds[1], atol=1e-3, err_msg=type(prim).__name__)
        assert (lo.numpy() <= mesh.bounds[0] + 1e-12).all() and (hi.numpy() >= mesh.bounds[1] - 1e-12).all()
    lo, hi = PrimitiveSDF([p for p, _ in pairs]).bounds
    np.testing.assert_allclose(lo.numpy(), np.min([m.bounds[0] for _, m in pairs], 0), atol=1e-3)
    np.testing.assert_allclose(hi.numpy(), np.max([m.bounds[1] for _, m in pairs], 0), atol=1e-3)


# ------------------------------------------------------------------ gradients

# points away from edges and the medial axis (outside: any distance > 0 is smooth for these convex
# solids; inside: close to one face only), in each primitive's own frame
GRAD_CASES = [
    (lambda **k: Box(size=(0.6, 0.4, 0.2), **k), [[0.28, 0.02, 0.0], [0.0, -0.18, 0.03], [0.05, 0.0, 0.09],
                                                 [0.5, 0.3, 0.2], [0.0, 0.0, 0.4], [0.4, 0.0, 0.0]]),
    (lambda **k: Sphere(radius=0.3, **k), [[0.1, 0.1, 0.1], [0.3, 0.3, 0.0], [-0.5, 0.1, 0.2]]),
    (lambda **k: Cylinder(radius=0.3, length=1.0, **k), [[0.27, 0.01, 0.1], [0.05, 0.05, 0.47], [0.4, 0.1, 0.0],
                                                         [0.5, 0.0, 0.7], [0.1, 0.0, 0.8]]),
    (lambda **k: Capsule(radius=0.3, length=1.0, **k), [[0.2, 0.05, 0.1], [0.05, 0.0, 0.6], [0.5, 0.2, 0.0],
                                                        [0.2, 0.1, 0.9]]),
    (lambda **k: Cone(radius=0.4, height=0.6, **k), [[0.05, 0.0, -0.28], [0.17, 0.0, 0.0], [0.4, 0.1, 0.2],
                                                     [0.0, 0.0, 0.5], [0.1, 0.1, -0.5], [0.6, 0.0, -0.4]]),
]


@pytest.mark.parametrize("case", range(len(GRAD_CASES)))
def test_gradcheck(case, backend):
    make, local = GRAD_CASES[case]
    t, R = random_pose(50 + case)
    local = torch.tensor(local, dtype=F64)
    Rt, tt = torch.as_tensor(R), torch.as_tensor(t)
    world = (local @ Rt.T + tt).requires_grad_(True)
    sdf = PrimitiveSDF([make(position=t, rotation=R)])
    assert torch.autograd.gradcheck(sdf, (world,), eps=1e-6, atol=1e-7)


def test_gradcheck_union(backend):
    sdf = PrimitiveSDF(scene())
    rng = np.random.default_rng(4)
    p = torch.as_tensor(rng.uniform(-1.3, 1.3, (200, 3)))
    v = sdf(p)
    # keep points whose nearest and second-nearest primitives differ clearly (no kink of the min)
    each = torch.stack([PrimitiveSDF([q])(p) for q in sdf.primitives], -1).sort(-1).values
    keep = (each[:, 1] - each[:, 0] > 1e-3) & (v > 1e-3)
    assert keep.sum() > 100
    assert torch.autograd.gradcheck(sdf, (p[keep].clone().requires_grad_(True),), eps=1e-6, atol=1e-7)


# ------------------------------------------------------------------ rotations and checks

def test_rotations_against_scipy():
    rng = np.random.default_rng(0)
    rpy = rng.uniform(-math.pi, math.pi, (20, 3))
    np.testing.assert_allclose(rotation_from_rpy(torch.as_tensor(rpy)).numpy(),
                               Rotation.from_euler("xyz", rpy).as_matrix(), atol=1e-12)
    q = rng.normal(size=(20, 4))
    got = rotation_from_quaternion(*(torch.as_tensor(q[:, i]) for i in range(4))).numpy()
    np.testing.assert_allclose(got, Rotation.from_quat(q).as_matrix(), atol=1e-12)    # scipy: x, y, z, w
    np.testing.assert_allclose(rotation_from_quaternion(*(3.0 * q[0])).numpy(), got[0], atol=1e-12)
    assert rotation_from_quaternion(0.0, 0.0, 0.0, 1.0).dtype == F64
    assert rotation_from_rpy(torch.zeros(3, dtype=torch.float32)).dtype == torch.float32
    with pytest.raises(ValueError, match=r"zero or non-finite length.*Fix: give a unit quaternion"):
        rotation_from_quaternion(0, 0, 0, 0)
    with pytest.raises(ValueError, match="rpy must have shape"):
        rotation_from_rpy([0.1, 0.2])


def test_constructor_checks():
    with pytest.raises(ValueError, match=r"Cylinder.radius must be a finite number > 0"):
        Cylinder(radius=-0.1, length=0.2)
    with pytest.raises(ValueError, match=r"Box.size\[1\] must be a finite number > 0"):
        Box(size=(0.1, 0.0, 0.1))
    with pytest.raises(ValueError, match=r"Box.size needs 3 numbers"):
        Box(size=(0.1, 0.2))
    with pytest.raises(ValueError, match=r"Capsule.rotation is not a rotation"):
        Capsule(radius=0.1, length=0.2, rotation=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match=r"Cone.position needs 3 coordinates"):
        Cone(radius=0.1, height=0.2, position=(0.0, 0.0))
    with pytest.raises(ValueError, match="all must be 2-D or all 3-D"):
        PrimitiveSDF([Sphere(radius=0.1, position=(0, 0)), Sphere(radius=0.1)])
    with pytest.raises(ValueError, match="non-empty list"):
        PrimitiveSDF([])
    with pytest.raises(ValueError, match=r"points must have shape \(\.\.\., 3\)"):
        PrimitiveSDF([Sphere(radius=0.1)])(torch.zeros(4, 2))
    box = Box(size=[0.1, 0.2, 0.3], position=np.array([1, 2, 3]))
    assert box.size == (0.1, 0.2, 0.3) and box.position == (1.0, 2.0, 3.0)
    assert hash(box) == hash(Box(size=(0.1, 0.2, 0.3), position=(1, 2, 3)))   # frozen, comparable


def test_plans_on_a_primitive_sdf():
    """A PrimitiveSDF stands in for an SDFGrid in a Problem: GVI-MP (values) and GPMP2 (gradients)
    plan around a rotated box and a circle, and the plans clear the exact distances."""
    import torch_gvimp as tg

    sdf = PrimitiveSDF([Box(size=(2.0, 2.0), position=(0.0, 0.0), rotation=rotation_2d(0.3)),
                        Sphere(radius=0.6, position=(2.0, -1.2))])
    p = tg.Problem(tg.PointRobot(dim=2, radius=0.5), sdf, start=[-4, 0.2], goal=[4, 0.0], sigma_obs=0.01, epsilon=0.3)
    for planner in (tg.GVIPlanner(iterations=10, low_temp_iterations=6), tg.GPMP2()):
        r = planner.solve(p)
        centres = r.mean[0, :, :2]
        assert bool(r.collision_free[0]), type(planner).__name__
        assert float((sdf(centres) - 0.5).min()) >= 0
        assert float(centres[:, 1].abs().max()) > 1.0       # it went around the box, not through it
