r"""Exact signed distances of posed primitives, evaluated in one batch: :class:`PrimitiveSDF`.

A primitive has a pose: a position ``t`` (d,) and a rotation ``R`` (d, d) whose columns are its
own axes in the world frame, so a world point ``p`` has local coordinates ``x = Rᵀ (p − t)``.
Sign convention of torch_gvimp: positive outside (the Euclidean distance to the solid), negative
inside (minus the distance to its surface). Every formula below is exact, not a bound.

In local coordinates ``x = (x, y, z)``, with ``ρ = √(x² + y²)`` the distance from the z axis:

- :class:`Box` (full edge lengths ``s``, any d): ``q = |x| − s/2``,
  ``sdf = ‖max(q, 0)‖ + min(maxₐ qₐ, 0)``.
- :class:`Sphere` (radius ``r``, any d; a circle in 2-D): ``sdf = ‖x‖ − r``.
- :class:`Cylinder` (``radius`` r, ``length`` l along z, centred): the box formula in the
  meridian plane, ``q = (ρ − r, |z| − l/2)``.
- :class:`Capsule` (``radius`` r around the segment z ∈ [−l/2, l/2]):
  ``sdf = ‖(x, y, z − clamp(z, −l/2, l/2))‖ − r``.
- :class:`Cone` (MoveIt's: base ``radius`` r at z = −h/2, tip at z = +h/2, ``height`` h): in the
  meridian half-plane the solid is the triangle (0, h/2), (r, −h/2), (0, −h/2); the surface is
  its slant edge and its base edge, so ``|sdf| = min(dist to slant, dist to base)`` with the sign
  negative where ``z > −h/2`` and ``ρ < r (h/2 − z)/h``.

The solids of revolution reduce to 2-D because the distance from a point to a solid of
revolution is attained in the point's own meridian half-plane.

A union of primitives takes ``min_k sdf_k`` (exact outside all of them; inside, minus the depth in
the one the point is deepest in), as :class:`~torch_gvimp.sdf.SDFGrid` values do.

Shapes follow :mod:`torch_gvimp.shapes`: ``d`` the workspace dimension, ``K`` primitives, ``...``
any leading shape.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import torch

from ..linalg import fastcpu as _fastcpu

__all__ = [
    "Box",
    "Sphere",
    "Cylinder",
    "Capsule",
    "Cone",
    "PrimitiveSDF",
    "rotation_from_rpy",
    "rotation_from_quaternion",
    "rotation_2d",
]

#: how far a given rotation may be from orthonormal (‖RᵀR − I‖_max) before it is refused
ROTATION_TOLERANCE = 1e-6
#: point × primitive pairs per chunk of the torch evaluation: small on a CPU (temporaries stay in
#: cache), large on a GPU (few kernel launches)
_PAIRS_PER_CHUNK = {"cpu": 1 << 16}
_PAIRS_PER_CHUNK_GPU = 1 << 23


# ---------------------------------------------------------------------------------------------
# rotations
# ---------------------------------------------------------------------------------------------


def _as_float_tensor(x):
    if isinstance(x, torch.Tensor):
        return x if x.is_floating_point() else x.to(torch.float64)
    return torch.as_tensor(np.asarray(x, dtype=np.float64))


def rotation_from_rpy(rpy) -> torch.Tensor:
    r"""Rotation matrix of roll, pitch, yaw about the fixed x, y, z axes (URDF's ``rpy``).

    ``R = R_z(yaw) · R_y(pitch) · R_x(roll)``.

    Args:
        rpy: (..., 3) roll, pitch, yaw in radians (numbers become float64; a tensor keeps its
            dtype, device and graph).

    Returns:
        (..., 3, 3) rotation matrices.

    Example:
        >>> import math
        >>> from torch_gvimp.sdf.primitives import rotation_from_rpy
        >>> rotation_from_rpy([0.0, 0.0, math.pi / 2]).round(decimals=6) + 0.0   # + 0.0 turns −0 into 0
        tensor([[ 0., -1.,  0.],
                [ 1.,  0.,  0.],
                [ 0.,  0.,  1.]], dtype=torch.float64)
    """
    rpy = _as_float_tensor(rpy)
    if rpy.dim() == 0 or rpy.shape[-1] != 3:
        raise ValueError(f"rpy must have shape (..., 3) (roll, pitch, yaw in radians); got {tuple(rpy.shape)}.")
    cr, cp, cy = torch.cos(rpy).unbind(-1)
    sr, sp, sy = torch.sin(rpy).unbind(-1)
    rows = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    return torch.stack([torch.stack(r, -1) for r in rows], -2)


def rotation_from_quaternion(x, y, z, w) -> torch.Tensor:
    r"""Rotation matrix of the quaternion ``w + x i + y j + z k`` (MoveIt's/ROS's order x, y, z, w).

    The quaternion is normalised first, ``q ← q/‖q‖``; then
    ``R = I + 2w[v]ₓ + 2[v]ₓ²`` with ``v = (x, y, z)``, i.e. ``R₀₀ = 1 − 2(y² + z²)``,
    ``R₀₁ = 2(xy − zw)``, ... A zero (or non-finite) quaternion names no rotation and is refused.

    Args:
        x, y, z, w: numbers or tensors broadcastable to a common shape (...) (numbers become
            float64).

    Returns:
        (..., 3, 3) rotation matrices.

    Example:
        >>> import math
        >>> from torch_gvimp.sdf.primitives import rotation_from_quaternion
        >>> s = math.sqrt(0.5)                        # 90° about z
        >>> rotation_from_quaternion(0.0, 0.0, s, s).round(decimals=6) + 0.0   # + 0.0 turns −0 into 0
        tensor([[ 0., -1.,  0.],
                [ 1.,  0.,  0.],
                [ 0.,  0.,  1.]], dtype=torch.float64)
    """
    q = torch.broadcast_tensors(*(_as_float_tensor(v) for v in (x, y, z, w)))
    dtype = torch.promote_types(torch.promote_types(q[0].dtype, q[1].dtype), torch.promote_types(q[2].dtype, q[3].dtype))
    x, y, z, w = (v.to(dtype) for v in q)
    norm = torch.sqrt(x * x + y * y + z * z + w * w)
    bad = ~(torch.isfinite(norm) & (norm > 0))
    if bool(bad.any()):
        first = [float(v.detach().reshape(-1)[int(torch.nonzero(bad.reshape(-1))[0])]) for v in (x, y, z, w)]
        raise ValueError(
            f"quaternion (x, y, z, w) = {tuple(first)} has zero or non-finite length, so it names no rotation. "
            "Fix: give a unit quaternion in the order x, y, z, w, e.g. (0, 0, 0, 1) for no rotation."
        )
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    return torch.stack([torch.stack(r, -1) for r in rows], -2)


def rotation_2d(angle) -> torch.Tensor:
    """(..., 2, 2) rotation by ``angle`` (radians, counter-clockwise): ``[[c, −s], [s, c]]``."""
    a = _as_float_tensor(angle)
    c, s = torch.cos(a), torch.sin(a)
    return torch.stack([torch.stack([c, -s], -1), torch.stack([s, c], -1)], -2)


# ---------------------------------------------------------------------------------------------
# the primitives
# ---------------------------------------------------------------------------------------------


def _vector(value, name, kind, length=None):
    if isinstance(value, torch.Tensor):
        value = value.detach().cpu().double().numpy()
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{kind}.{name} must be a list of numbers; got {value!r}. Fix: e.g. (0.1, 0.2, 0.3).") from None
    if length is not None and len(arr) != length:
        raise ValueError(
            f"{kind}.{name} needs {length} numbers, one per coordinate of the position; got {len(arr)} "
            f"({arr.tolist()}). Fix: a 2-D {kind.lower()} needs a 2-D position, e.g. position=(0, 0); a 3-D one 3 of each."
        )
    if not np.isfinite(arr).all():
        raise ValueError(f"{kind}.{name} must be finite; got {arr.tolist()}. Fix: replace the NaN/inf entries.")
    return tuple(float(v) for v in arr)


def _positive(value, name, kind):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{kind}.{name} must be a number > 0; got {value!r}.") from None
    if not (v > 0 and math.isfinite(v)):
        raise ValueError(f"{kind}.{name} must be a finite number > 0; got {value!r}. Fix: give the size in metres.")
    return v


def _rotation(value, d, kind):
    if value is None:
        return tuple(tuple(1.0 if i == j else 0.0 for j in range(d)) for i in range(d))
    if isinstance(value, torch.Tensor):
        value = value.detach().cpu().double().numpy()
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (d, d) or not np.isfinite(arr).all():
        raise ValueError(
            f"{kind}.rotation must be a finite ({d}, {d}) matrix for a {d}-D position; got shape {arr.shape}. "
            "Fix: build it with rotation_from_rpy / rotation_from_quaternion (3-D) or rotation_2d (2-D)."
        )
    err = float(np.abs(arr.T @ arr - np.eye(d)).max())
    if err > ROTATION_TOLERANCE or np.linalg.det(arr) < 0:
        raise ValueError(
            f"{kind}.rotation is not a rotation (‖RᵀR − I‖ = {err:.2e}, det = {np.linalg.det(arr):.3f}); its columns "
            "must be the primitive's orthonormal axes, right-handed. Fix: build it with rotation_from_rpy or "
            "rotation_from_quaternion."
        )
    return tuple(tuple(float(v) for v in row) for row in arr)


class _Posed:
    """Shared checks: ``position`` becomes a tuple of d floats, ``rotation`` a (d, d) tuple."""

    _dims = (3,)

    def _set_pose(self):
        kind = type(self).__name__
        pos = _vector(self.position, "position", kind)
        if len(pos) not in self._dims:
            want = " or ".join(map(str, self._dims))
            raise ValueError(f"{kind}.position needs {want} coordinates; got {len(pos)} ({list(pos)}). "
                             f"Fix: {'cylinders, capsules and cones are 3-D only' if self._dims == (3,) else 'give x, y(, z)'}.")
        object.__setattr__(self, "position", pos)
        object.__setattr__(self, "rotation", _rotation(self.rotation, len(pos), kind))

    @property
    def dim(self) -> int:
        """Workspace dimension d of the primitive."""
        return len(self.position)

    def signed_distance(self, points):
        """Signed distance of this primitive alone: points (..., d) → (...,)."""
        return PrimitiveSDF([self])(points)


@dataclass(frozen=True)
class Box(_Posed):
    """Box with full edge lengths ``size`` (d,) along its own axes (2-D or 3-D).

    ``sdf = ‖max(q, 0)‖ + min(maxₐ qₐ, 0)``, ``q = |Rᵀ(p − position)| − size/2``.

    Args:
        size: (d,) full edge lengths, > 0.
        position: (d,) centre (default the origin of 3-D space).
        rotation: (d, d) columns = the box's axes in the world (default identity).
    """

    size: tuple
    position: tuple = (0.0, 0.0, 0.0)
    rotation: tuple = field(default=None)
    _dims = (2, 3)

    def __post_init__(self):
        self._set_pose()
        size = _vector(self.size, "size", "Box", self.dim)
        for a, s in enumerate(size):
            _positive(s, f"size[{a}]", "Box")
        object.__setattr__(self, "size", size)


@dataclass(frozen=True)
class Sphere(_Posed):
    """Ball of ``radius`` about ``position`` (a circle for a 2-D position): ``sdf = ‖p − position‖ − r``.

    ``rotation`` does not change the distance; it is kept so that every primitive has a full pose.
    """

    radius: float
    position: tuple = (0.0, 0.0, 0.0)
    rotation: tuple = field(default=None)
    _dims = (2, 3)

    def __post_init__(self):
        self._set_pose()
        object.__setattr__(self, "radius", _positive(self.radius, "radius", "Sphere"))


@dataclass(frozen=True)
class _RadiusLength(_Posed):
    """A primitive of a ``radius`` and a ``length`` along the z axis of its pose (cylinder, capsule)."""

    radius: float
    length: float
    position: tuple = (0.0, 0.0, 0.0)
    rotation: tuple = field(default=None)

    def __post_init__(self):
        self._set_pose()
        object.__setattr__(self, "radius", _positive(self.radius, "radius", type(self).__name__))
        object.__setattr__(self, "length", _positive(self.length, "length", type(self).__name__))


@dataclass(frozen=True)
class Cylinder(_RadiusLength):
    """Solid cylinder of ``radius`` and ``length`` along the z axis of its pose, centred on ``position``.

    ``sdf = ‖max(q, 0)‖ + min(max(q₁, q₂), 0)``, ``q = (ρ − radius, |z| − length/2)``.
    """


@dataclass(frozen=True)
class Capsule(_RadiusLength):
    """Points within ``radius`` of the segment of ``length`` along the z axis of its pose, centred.

    Its total extent along z is ``length + 2 radius``.
    ``sdf = ‖(x, y, z − clamp(z, −length/2, length/2))‖ − radius`` in local coordinates.
    """


@dataclass(frozen=True)
class Cone(_Posed):
    """Solid cone with base ``radius`` at local z = −height/2 and its tip at z = +height/2 (MoveIt's cone)."""

    radius: float
    height: float
    position: tuple = (0.0, 0.0, 0.0)
    rotation: tuple = field(default=None)

    def __post_init__(self):
        self._set_pose()
        object.__setattr__(self, "radius", _positive(self.radius, "radius", "Cone"))
        object.__setattr__(self, "height", _positive(self.height, "height", "Cone"))


#: the kinds in packing order; the numbers are the kernel's kind codes
_KINDS = (Box, Sphere, Cylinder, Capsule, Cone)


def _params(p):
    """(3,) parameters of a primitive in the packed form, and the radius of a ball about its
    position that contains it."""
    if isinstance(p, Box):
        half = [0.5 * s for s in p.size] + [0.0] * (3 - p.dim)
        return half, math.sqrt(sum(h * h for h in half))
    if isinstance(p, Sphere):
        return [p.radius, 0.0, 0.0], p.radius
    if isinstance(p, Cylinder):
        return [p.radius, 0.5 * p.length, 0.0], math.hypot(p.radius, 0.5 * p.length)
    if isinstance(p, Capsule):
        return [p.radius, 0.5 * p.length, 0.0], p.radius + 0.5 * p.length
    return [p.radius, 0.5 * p.height, 0.0], math.hypot(p.radius, 0.5 * p.height)


# ---------------------------------------------------------------------------------------------
# the batched field
# ---------------------------------------------------------------------------------------------


def _box_formula(q, dim):
    """‖max(q, 0)‖ + min(max q, 0) over axis ``dim``."""
    return torch.linalg.vector_norm(q.clamp(min=0.0), dim=dim) + q.amax(dim=dim).clamp(max=0.0)


def _segment_dist2(px, pz, ax, az, ex, ez, inv_len2):
    """Squared 2-D distance from (px, pz) to the segment a + t e, t ∈ [0, 1]."""
    wx, wz = px - ax, pz - az
    t = ((wx * ex + wz * ez) * inv_len2).clamp(0.0, 1.0)
    return (wx - t * ex).square() + (wz - t * ez).square()


_kernel_state = {"checked": False, "ok": False}


def _kernel_usable(points) -> bool:
    """True when the compiled kernel may evaluate these points: CPU, float32/float64, numba
    available (``TORCH_GVIMP_NO_NUMBA=1`` switches it off) and the kernels loaded (the first call
    loads them; if that fails, it warns once and the torch path stays in charge)."""
    if points.device.type != "cpu" or points.dtype not in (torch.float32, torch.float64) or not _fastcpu.available():
        return False
    if not _kernel_state["checked"]:
        _kernel_state["checked"] = True
        try:
            from . import _primitive_kernels
            _primitive_kernels.warm_up()
            _kernel_state["ok"] = True
        except Exception as err:                      # pragma: no cover - a broken numba install
            import warnings
            warnings.warn(f"torch_gvimp: the numba primitive-SDF kernels could not be loaded ({err!r}); using the "
                          "torch path", RuntimeWarning, stacklevel=3)
    return _kernel_state["ok"]


class _KernelDistance(torch.autograd.Function):
    """The compiled kernel as an autograd function: values, and the analytic gradient w.r.t. the
    points computed in the same pass when the points need one (first derivatives only)."""

    @staticmethod
    def forward(ctx, points, tables, d):
        from . import _primitive_kernels
        value, grad = _primitive_kernels.evaluate(points, tables, d, want_grad=ctx.needs_input_grad[0])
        if grad is not None:
            ctx.save_for_backward(grad)
        return value

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad_out):
        (grad,) = ctx.saved_tensors
        return grad_out.unsqueeze(-1) * grad, None, None


class PrimitiveSDF:
    r"""Exact signed distance to a union of posed primitives, callable like :class:`~torch_gvimp.sdf.SDFGrid`.

    ``sdf(p) = min_k sdf_k(Rₖᵀ (p − tₖ))`` with the per-kind formulas of
    :mod:`torch_gvimp.sdf.primitives`. The primitives are packed once by kind into (K, ...)
    tensors (float64 master copies, cast and cached per points' dtype and device). The torch path
    (any device) computes every primitive's local coordinates with one matrix product and each
    kind's formula on a (M, K_kind) block, in chunks of points; the minimum is the exact,
    non-smooth one (autograd splits the gradient equally between exact ties). On a CPU a
    compiled kernel (numba) evaluates the same formulas per point, with their analytic
    gradient when the points need one, and skips every primitive whose bounding ball is farther
    than the best distance found so far (a lower bound: ``‖p − tₖ‖ − ball_k ≤ sdf_k(p)``), so the
    result is the same; its gradient is first-order only (no double backward). At an exact tie
    between primitives the kernel takes the first one's gradient, the torch path the average:
    both are subgradients of the minimum.

    Args:
        primitives: a non-empty sequence of :class:`Box`, :class:`Sphere` (any d),
            :class:`Cylinder`, :class:`Capsule`, :class:`Cone` (3-D), all of one dimension d.

    Example:
        >>> import torch
        >>> from torch_gvimp.sdf.primitives import Box, Cylinder, PrimitiveSDF
        >>> sdf = PrimitiveSDF([Box(size=(1.0, 1.0, 1.0)), Cylinder(radius=0.5, length=2.0, position=(3.0, 0.0, 0.0))])
        >>> sdf(torch.tensor([[1.5, 0.0, 0.0], [3.0, 0.0, 0.0], [3.0, 0.0, 2.0]], dtype=torch.float64))
        tensor([ 1.0000, -0.5000,  1.0000], dtype=torch.float64)
    """

    def __init__(self, primitives):
        prims = list(primitives) if not isinstance(primitives, _Posed) else [primitives]
        bad = [type(p).__name__ for p in prims if not isinstance(p, _KINDS)]
        if not prims or bad:
            raise ValueError(
                f"PrimitiveSDF needs a non-empty list of Box, Sphere, Cylinder, Capsule or Cone; got "
                f"{bad or 'an empty list'}. Fix: build the primitives from torch_gvimp.sdf.primitives (a scene "
                "without obstacles needs no distance field)."
            )
        dims = sorted({p.dim for p in prims})
        if len(dims) > 1:
            raise ValueError(
                f"PrimitiveSDF got primitives of dimensions {dims}; all must be 2-D or all 3-D. "
                "Fix: give every position the same number of coordinates."
            )
        d = dims[0]
        order = sorted(range(len(prims)), key=lambda i: _KINDS.index(type(prims[i])))
        self._primitives = tuple(prims)
        self._dim = d
        packed = [prims[i] for i in order]
        counts = [sum(isinstance(p, kind) for p in packed) for kind in _KINDS]
        ends = np.cumsum(counts).tolist()
        self._slices = [slice(e - c, e) for c, e in zip(counts, ends)]
        self._kind = torch.tensor([_KINDS.index(type(p)) for p in packed], dtype=torch.int64)
        rot = torch.tensor([p.rotation for p in packed], dtype=torch.float64)            # (K, d, d)
        pos = torch.tensor([p.position for p in packed], dtype=torch.float64)            # (K, d)
        params, balls = zip(*(_params(p) for p in packed))
        self._master = dict(
            rotation=rot,
            position=pos,
            params=torch.tensor(params, dtype=torch.float64),                            # (K, 3)
            ball=torch.tensor(balls, dtype=torch.float64),                               # (K,)
        )
        self._cache = {}

    # ------------------------------------------------------------------ properties

    @property
    def dim(self) -> int:
        """Workspace dimension d (2 or 3)."""
        return self._dim

    @property
    def primitives(self) -> tuple:
        """The primitives, in the order given."""
        return self._primitives

    def __len__(self):
        return len(self._primitives)

    def __repr__(self):
        counts = ", ".join(f"{s.stop - s.start} {k.__name__.lower()}"
                           for s, k in zip(self._slices, _KINDS) if s.stop > s.start)
        return f"PrimitiveSDF({self._dim}-D: {counts})"

    @property
    def bounds(self):
        """(lo, hi): (d,) float64 corners of the smallest axis-aligned box holding every primitive.

        A property, as :attr:`SDFGrid.bounds <torch_gvimp.sdf.SDFGrid.bounds>` is (code that
        reads ``sdf.bounds`` works with both); pad it to size a grid for :meth:`to_grid`.

        Per primitive, with ``a = R e_z`` its axis and ``√(1 − aᵢ²)`` the half extent along world
        axis i of a unit disc normal to ``a``: box ``|R| s/2``; sphere ``r``; cylinder
        ``(l/2)|a| + r√(1 − a²)``; capsule ``(l/2)|a| + r``; cone: the union of the tip's point
        and the base disc's box.
        """
        lo, hi = [], []
        for p in self._primitives:
            t = np.asarray(p.position)
            R = np.asarray(p.rotation)
            if isinstance(p, Box):
                half = np.abs(R) @ (np.asarray(p.size) / 2)
                lo.append(t - half), hi.append(t + half)
            elif isinstance(p, Sphere):
                lo.append(t - p.radius), hi.append(t + p.radius)
            else:
                a = R[:, 2]
                disc = p.radius * np.sqrt(np.clip(1.0 - a * a, 0.0, None))
                if isinstance(p, Capsule):
                    half = 0.5 * p.length * np.abs(a) + p.radius
                    lo.append(t - half), hi.append(t + half)
                elif isinstance(p, Cylinder):
                    half = 0.5 * p.length * np.abs(a) + disc
                    lo.append(t - half), hi.append(t + half)
                else:
                    tip, base = t + 0.5 * p.height * a, t - 0.5 * p.height * a
                    lo.append(np.minimum(tip, base - disc)), hi.append(np.maximum(tip, base + disc))
        return torch.from_numpy(np.min(lo, 0)), torch.from_numpy(np.max(hi, 0))

    def to(self, dtype=None, device=None) -> "PrimitiveSDF":
        """This field with its packed tensors prepared for ``dtype`` / ``device`` (points decide
        the dtype and device of every evaluation anyway; the field itself is immutable)."""
        self._tables(dtype or torch.float64, torch.device(device) if device is not None else torch.device("cpu"))
        return self

    # ------------------------------------------------------------------ evaluation

    def _tables(self, dtype, device):
        key = (dtype, device)
        hit = self._cache.get(key)
        if hit is None:
            m = self._master
            like = dict(dtype=dtype, device=device)
            d, K = self._dim, len(self._kind)
            rot = m["rotation"]
            # local = p @ W − (t·R): W[i, k·d + j] = R_k[i, j], one GEMM for all primitives
            W = rot.permute(1, 0, 2).reshape(d, K * d)
            shift = torch.einsum("ki,kij->kj", m["position"], rot).reshape(K * d)
            hit = dict(
                W=W.to(**like), shift=shift.to(**like), params=m["params"].to(**like),
                rotation=rot.to(**like).contiguous(), position=m["position"].to(**like).contiguous(),
                ball=m["ball"].to(**like), kind=self._kind.to(device),
            )
            if len(self._cache) >= 4:
                self._cache.clear()
            self._cache[key] = hit
        return hit

    def __call__(self, points):
        """Signed distance to the union of the primitives.

        Args:
            points: (..., d) query points (their dtype and device are used; numbers become float64).

        Returns:
            (...,) exact signed distances, differentiable w.r.t. the points.
        """
        if not isinstance(points, torch.Tensor):
            points = torch.as_tensor(np.asarray(points, dtype=np.float64))
        if not points.is_floating_point():
            points = points.to(torch.float64)
        d = self._dim
        if points.dim() == 0 or points.shape[-1] != d:
            raise ValueError(
                f"points must have shape (..., {d}) for this {d}-D {self!r}; got points of shape "
                f"{tuple(points.shape)}. Fix: put the {d} coordinates on the last axis."
            )
        lead = points.shape[:-1]
        flat = points.reshape(-1, d)
        tables = self._tables(flat.dtype, flat.device)
        if _kernel_usable(flat):
            return _KernelDistance.apply(flat, tables, d).reshape(lead)
        M, K = flat.shape[0], len(self._kind)
        step = max(1, _PAIRS_PER_CHUNK.get(flat.device.type, _PAIRS_PER_CHUNK_GPU) // K)
        if M <= step:
            return self._torch(flat, tables).reshape(lead)
        return torch.cat([self._torch(flat[i:i + step], tables) for i in range(0, M, step)]).reshape(lead)

    def value_and_grad(self, points):
        """Signed distance and its gradient w.r.t. the points (as :meth:`SDFGrid.value_and_grad`).

        Outside a primitive the gradient is the unit vector from its closest surface point, inside
        the outward normal of its nearest face; of the union, that of the minimising primitive.

        Args:
            points: (..., d) query points.

        Returns:
            values: (...,) signed distances; gradient: (..., d) their gradient w.r.t. the points
            (no graph through it).
        """
        if not isinstance(points, torch.Tensor):
            points = torch.as_tensor(np.asarray(points, dtype=np.float64))
        if not points.is_floating_point():
            points = points.to(torch.float64)
        d = self._dim
        if points.dim() == 0 or points.shape[-1] != d:
            self(points)                                   # raises the shape error
        flat = points.detach().reshape(-1, d)
        if _kernel_usable(flat):
            from . import _primitive_kernels
            value, grad = _primitive_kernels.evaluate(flat, self._tables(flat.dtype, flat.device), d, want_grad=True)
        else:
            with torch.enable_grad():
                x = flat.clone().requires_grad_(True)
                value = self(x)
                (grad,) = torch.autograd.grad(value.sum(), x)
            value = value.detach()
        return value.reshape(points.shape[:-1]), grad.reshape(points.shape)

    def _torch(self, p, tb):
        """(M,) distances of points (M, d) by torch operations (any device, differentiable)."""
        d, K = self._dim, len(self._kind)
        local = (p @ tb["W"] - tb["shift"]).view(-1, K, d)            # (M, K, d)
        par = tb["params"]
        parts = []
        box, sph, cyl, cap, cone = self._slices
        if box.stop > box.start:
            q = local[:, box].abs() - par[box, :d]
            parts.append(_box_formula(q, -1))
        if sph.stop > sph.start:
            parts.append(torch.linalg.vector_norm(local[:, sph], dim=-1) - par[sph, 0])
        if d == 3 and cyl.stop > cyl.start:
            x = local[:, cyl]
            rho = torch.linalg.vector_norm(x[..., :2], dim=-1)
            q = torch.stack([rho - par[cyl, 0], x[..., 2].abs() - par[cyl, 1]], -1)
            parts.append(_box_formula(q, -1))
        if d == 3 and cap.stop > cap.start:
            x = local[:, cap]
            z = x[..., 2]
            half = par[cap, 1]
            zc = z - torch.minimum(torch.maximum(z, -half), half)
            parts.append(torch.linalg.vector_norm(torch.stack([x[..., 0], x[..., 1], zc], -1), dim=-1) - par[cap, 0])
        if d == 3 and cone.stop > cone.start:
            x = local[:, cone]
            rho = torch.linalg.vector_norm(x[..., :2], dim=-1)
            z = x[..., 2]
            r, h = par[cone, 0], par[cone, 1]
            # slant edge from the tip (0, h) to the base rim (r, −h); base edge from (0, −h) to (r, −h)
            slant = _segment_dist2(rho, z, 0.0, h, r, -2 * h, 1.0 / (r * r + 4 * h * h))
            base = (rho - r).clamp(min=0.0).square() + (z + h).square()
            dist = torch.minimum(slant, base).clamp(min=torch.finfo(p.dtype).tiny).sqrt()
            inside = (z > -h) & (2 * h * rho + r * (z - h) < 0)
            parts.append(torch.where(inside, -dist, dist))
        best = parts[0] if len(parts) == 1 else torch.cat(parts, -1)
        return best.amin(-1)

    # ------------------------------------------------------------------ grids

    def to_grid(self, origin, shape, cell_size, dtype=torch.float64):
        """An :class:`~torch_gvimp.sdf.SDFGrid` whose node values are this field's exact values.

        ``values[i, j(, k)] = sdf(origin + cell_size·(i, j(, k)))``, evaluated in float64, slab
        by slab, then cast to ``dtype``.

        Args:
            origin: (d,) position of node (0, .., 0).
            shape: (X, Y) or (X, Y, Z) nodes per axis (d entries, each ≥ 2).
            cell_size: node spacing, > 0.
            dtype: dtype of the stored values.

        Returns:
            the grid.
        """
        from .grid import SDFGrid

        origin, shape, h = SDFGrid._check_layout(origin, shape, cell_size)
        if len(shape) != self._dim:
            raise ValueError(
                f"to_grid of a {self._dim}-D field needs a {self._dim}-D shape; got shape {shape}. "
                f"Fix: give {self._dim} node counts and {self._dim} origin coordinates."
            )
        axes = [torch.as_tensor(origin[a] + h * np.arange(shape[a]), dtype=torch.float64) for a in range(self._dim)]
        values = torch.empty(shape, dtype=torch.float64)
        slab = max(1, (1 << 18) // max(1, math.prod(shape[1:])))
        with torch.no_grad():
            for i0 in range(0, shape[0], slab):
                sl = slice(i0, min(shape[0], i0 + slab))
                nodes = torch.stack(torch.meshgrid(axes[0][sl], *axes[1:], indexing="ij"), -1)
                values[sl] = self(nodes)
        return SDFGrid(values.to(dtype), origin, h)
