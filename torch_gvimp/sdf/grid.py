"""``SDFGrid``: a signed distance field sampled on a regular 2-D or 3-D grid.

Shapes follow :mod:`torch_gvimp.shapes` (``d`` workspace dimension, ``...`` leading axes).
"""

from __future__ import annotations

import itertools
import math
import os

import numpy as np
import torch

from ..files import atomic_write
from . import builders, fastcpu

__all__ = ["SDFGrid"]

_CACHE_SIZE = 4


class SDFGrid:
    r"""Signed distance field on a regular grid with multilinear interpolation.

    ``values[i, j(, k)]`` is the signed distance at the node ``x = origin + cell_size·(i, j(, k))``;
    axis ``a`` of ``values`` runs along coordinate ``a``. Sign convention: positive outside the
    obstacles (distance to the nearest one), negative inside (minus the depth).

    Lookup of a point ``p``: its continuous index ``u = (p − origin) / cell_size`` is clamped per
    axis to ``[0, size_a − 1]`` (so outside the grid the value of the nearest boundary node is
    used, and the gradient w.r.t. ``p`` there is zero), split into ``i = ⌊u⌋`` (at most
    ``size_a − 2``) and ``t = u − i ∈ [0, 1]^d``, and interpolated multilinearly::

        sdf(p) = Σ_{b ∈ {0,1}^d} values[i + b] · Π_a (t_a if b_a = 1 else 1 − t_a)

    (bilinear for d = 2, trilinear for d = 3). The lookup is differentiable w.r.t. the points and
    w.r.t. ``values`` (so the field can be learned: pass ``values`` with ``requires_grad``).

    Args:
        values: (X, Y) or (X, Y, Z) node values, a torch tensor (kept as given, dtype and device
            included) or anything ``numpy.asarray`` accepts (floating dtypes kept, others become
            float64). At least 2 nodes per axis, all finite.
        origin: (d,) coordinates of node ``(0, .., 0)``.
        cell_size: spacing of the nodes (same on every axis), > 0.

    Points follow their own dtype and device: the grid is cast to them on first use and the cast
    copy is cached per (dtype, device) (never when ``values`` requires grad; an in-place edit of
    ``values`` invalidates the cache).

    Example:
        >>> import torch
        >>> from torch_gvimp.sdf import SDFGrid
        >>> xs = torch.arange(3, dtype=torch.float64)
        >>> values = xs[:, None] + 10 * xs[None, :]           # sdf = x + 10 y on a 3 × 3 grid
        >>> sdf = SDFGrid(values, origin=(0.0, 0.0), cell_size=1.0)
        >>> sdf(torch.tensor([[0.5, 1.25], [5.0, -1.0]], dtype=torch.float64))
        tensor([13.,  2.], dtype=torch.float64)
    """

    def __init__(self, values, origin, cell_size):
        if isinstance(values, torch.Tensor):
            if not values.is_floating_point():
                values = values.to(torch.float64)
        else:
            arr = np.asarray(values)
            if not np.issubdtype(arr.dtype, np.floating):
                arr = arr.astype(np.float64)
            values = torch.from_numpy(np.array(arr, copy=True))
        if values.dim() not in (2, 3) or min(values.shape) < 2:
            raise ValueError(
                f"SDFGrid values must be (X, Y) or (X, Y, Z) with at least 2 nodes per axis; got shape "
                f"{tuple(values.shape)}. Fix: axis k of values runs along coordinate k; pad a 1-node axis."
            )
        bad = int((~torch.isfinite(values.detach())).sum())
        if bad:
            raise ValueError(
                f"SDFGrid values of shape {tuple(values.shape)} contain {bad} NaN/inf entries. "
                "Fix: replace them by finite distances (e.g. torch.nan_to_num(values, posinf=big, neginf=-big))."
            )
        d = values.dim()
        origin_t = torch.as_tensor(
            origin.detach() if isinstance(origin, torch.Tensor) else np.asarray(origin, dtype=np.float64),
            dtype=torch.float64,
        ).reshape(-1).to(values.device)
        if origin_t.numel() != d or not torch.isfinite(origin_t).all():
            raise ValueError(
                f"origin must hold {d} finite coordinates for values of shape {tuple(values.shape)}; got "
                f"origin {origin_t.tolist()} ({origin_t.numel()} entries). "
                "Fix: origin is the position of node (0, .., 0)."
            )
        try:
            h = float(cell_size)
        except (TypeError, ValueError):
            raise ValueError(f"cell_size must be a positive number; got {cell_size!r}.") from None
        if not (h > 0 and math.isfinite(h)):
            raise ValueError(
                f"cell_size must be a finite number > 0; got {cell_size!r}. Fix: give the node spacing in metres."
            )
        self._values = values
        self._origin = origin_t
        self._cell_size = h
        self._cache = {}
        # static index tables: corner bits b in C order (b_0 slowest) and the corners' linear offsets
        self._bits = list(itertools.product((0, 1), repeat=d))
        self._strides = [math.prod(values.shape[a + 1 :]) for a in range(d)]
        self._offsets = [sum(b * s for b, s in zip(bits, self._strides)) for bits in self._bits]

    # ------------------------------------------------------------------ properties

    @property
    def dim(self) -> int:
        """Workspace dimension d (2 or 3)."""
        return self._values.dim()

    @property
    def shape(self) -> tuple:
        """Number of nodes per axis: (X, Y) or (X, Y, Z)."""
        return tuple(self._values.shape)

    @property
    def origin(self) -> torch.Tensor:
        """origin: (d,) float64 coordinates of node (0, .., 0)."""
        return self._origin

    @property
    def cell_size(self) -> float:
        """Node spacing (metres)."""
        return self._cell_size

    @property
    def bounds(self):
        """(lo, hi): (d,) float64 coordinates of the first and last node; lookups clamp to this box."""
        last = torch.tensor(self.shape, dtype=torch.float64, device=self._origin.device) - 1
        hi = self._origin + self._cell_size * last
        return self._origin, hi

    @property
    def values(self) -> torch.Tensor:
        """values: (X, Y(, Z)) node values, the tensor the grid was built with."""
        return self._values

    def __repr__(self):
        return (
            f"SDFGrid(shape={self.shape}, origin={self._origin.tolist()}, cell_size={self._cell_size}, "
            f"dtype={self._values.dtype}, device={self._values.device})"
        )

    def to(self, dtype=None, device=None) -> "SDFGrid":
        """A new grid with ``values`` cast to ``dtype`` / moved to ``device`` (origin moves along)."""
        values = self._values.to(dtype=dtype or self._values.dtype, device=device or self._values.device)
        return SDFGrid(values, self._origin.to(values.device), self._cell_size)

    # ------------------------------------------------------------------ lookup

    def _tables(self, dtype, device):
        """Values flattened and cast, and the per-axis constants, for points of (dtype, device)."""
        vals = self._values
        key = (dtype, device)
        if not vals.requires_grad:
            hit = self._cache.get(key)
            if hit is not None and hit[0] == vals._version:
                return hit[1]
        like = dict(dtype=dtype, device=device)
        flat = vals.to(**like).reshape(-1)
        tables = (
            flat,
            self._origin.to(**like),
            torch.tensor([s - 1 for s in self.shape], **like),  # clamp bound of the continuous index
            torch.tensor([s - 2 for s in self.shape], **like),  # largest lower-corner index
            torch.tensor(self._strides, dtype=torch.int64, device=device),
            torch.tensor(self._offsets, dtype=torch.int64, device=device),
        )
        if not vals.requires_grad:
            if len(self._cache) >= _CACHE_SIZE:
                self._cache.clear()
            self._cache[key] = (vals._version, tables)
        return tables

    def _prepare(self, points):
        if not isinstance(points, torch.Tensor):
            points = torch.as_tensor(points)
        if not points.is_floating_point():
            points = points.to(self._values.dtype)
        d = self.dim
        if points.dim() == 0 or points.shape[-1] != d:
            raise ValueError(
                f"points must have shape (..., {d}) for this {d}-D grid of shape {self.shape}; got points of "
                f"shape {tuple(points.shape)}. Fix: put the {d} coordinates on the last axis."
            )
        flat, origin, upper, max_lo, strides, offsets = self._tables(points.dtype, points.device)
        p = points.reshape(-1, d)
        u_raw = (p - origin) / self._cell_size
        u = torch.clamp(u_raw, torch.zeros_like(upper), upper)
        # NaN points: index with 0, keep NaN in t so the value comes out NaN
        lo = torch.floor(torch.nan_to_num(u, nan=0.0)).clamp(max=max_lo)
        t = (u - lo).T                                                   # (d, M): one row per axis
        base = (lo.to(torch.int64) * strides).sum(-1)
        index = offsets.unsqueeze(-1) + base                             # (2^d, M) corners, C order
        corner = flat.index_select(0, index.view(-1)).view(index.shape)  # the single gather
        return points.shape[:-1], u_raw, upper, t, corner

    @staticmethod
    def _lerp(corner, t, slope_axis=None, slope=None):
        """Multilinear interpolation of corner values (2^d, M) (C order, axis 0 slowest) at
        fractions t (d, M); with ``slope_axis`` a, the a-th factor is replaced by the finite
        difference × ``slope`` (M,): the partial derivative along axis a. Every step works on
        contiguous rows of length M (fast on CPU and GPU)."""
        v = corner
        for a in range(t.shape[0]):
            h = v.shape[0] // 2
            lo_half, hi_half = v[:h], v[h:]
            if a == slope_axis:
                v = (hi_half - lo_half) * slope
            else:
                v = lo_half + t[a] * (hi_half - lo_half)
        return v[0]

    def __call__(self, points):
        """Signed distance by multilinear interpolation.

        Args:
            points: (..., d) query points (any leading shape; their dtype/device is used).

        Returns:
            (...,) interpolated signed distances.
        """
        if (fastcpu.available() and isinstance(points, torch.Tensor) and points.is_floating_point()
                and points.dim() > 0 and points.shape[-1] == self.dim and fastcpu.usable(points, self._values)
                and min(self.shape) >= 2 and fastcpu.ready()):
            flat = self._tables(points.dtype, points.device)[0]
            lead = points.shape[:-1]
            out = fastcpu.lookup(flat, self.shape, self._origin_list(), self._cell_size, points.reshape(-1, self.dim))
            return out.reshape(lead)
        lead, _, _, t, corner = self._prepare(points)
        return self._lerp(corner, t).reshape(lead)

    def _origin_list(self):
        if getattr(self, "_origin_py", None) is None:
            self._origin_py = [float(v) for v in self._origin]
        return self._origin_py

    def value_and_grad(self, points):
        """Signed distance and its analytic gradient w.r.t. the points.

        ``∂sdf/∂p_a = (1/cell_size) Σ_b values[i + b] (2 b_a − 1) Π_{c≠a} (t_c if b_c else 1 − t_c)``
        inside the grid along axis ``a`` and 0 where the index was clamped. Equals what autograd
        gives for :meth:`__call__`; itself built from torch ops, so it can be differentiated again.

        Args:
            points: (..., d) query points.

        Returns:
            values: (...,) signed distances; gradient: (..., d) their gradient w.r.t. points.
        """
        lead, u_raw, upper, t, corner = self._prepare(points)
        d = self.dim
        value = self._lerp(corner, t)
        inside = ((u_raw >= 0) & (u_raw <= upper)).to(t.dtype).T / self._cell_size   # (d, M)
        grads = [self._lerp(corner, t, a, inside[a]) for a in range(d)]
        return value.reshape(lead), torch.stack(grads, -1).reshape(*lead, d)

    # ------------------------------------------------------------------ files

    def save(self, path) -> None:
        """Write ``values``, ``origin`` and ``cell_size`` to the ``.npz`` file ``path``, atomically.

        The file is written next to ``path`` under a temporary name and moved into place with
        ``os.replace``, so a reader never sees a half-written file.
        """
        atomic_write(path, lambda fh: np.savez(fh, values=self._values.detach().cpu().numpy(),
                                               origin=self._origin.cpu().numpy(), cell_size=np.float64(self._cell_size)))

    @classmethod
    def load(cls, path) -> "SDFGrid":
        """Read a grid written by :meth:`save` (values keep their saved dtype; CPU)."""
        path = os.fspath(path)
        if not os.path.exists(path):
            raise FileNotFoundError(
                f"no SDF file at {path!r}. Fix: check the path, or build the grid and call .save(path)."
            )
        try:
            data = np.load(path, allow_pickle=False)
        except Exception as exc:
            raise ValueError(f"{path!r} is not a readable .npz file ({exc}). Fix: write it with SDFGrid.save.") from exc
        with data:
            missing = [k for k in ("values", "origin", "cell_size") if k not in data.files]
            if missing:
                raise ValueError(
                    f"{path!r} lacks the keys {missing} (has {sorted(data.files)}). "
                    "Fix: write the file with SDFGrid.save, which stores values, origin and cell_size."
                )
            values, origin, cell = data["values"], data["origin"], data["cell_size"]
        if values.ndim not in (2, 3):
            raise ValueError(
                f"{path!r} holds values of shape {values.shape}; an SDF grid needs (X, Y) or (X, Y, Z). "
                "Fix: save a 2-D or 3-D grid with SDFGrid.save."
            )
        try:
            return cls(values, origin, float(cell))
        except ValueError as exc:
            raise ValueError(f"{path!r}: {exc}") from None

    # ------------------------------------------------------------------ builders

    @staticmethod
    def _check_layout(origin, shape, cell_size):
        shape = tuple(int(s) for s in shape)
        if isinstance(origin, torch.Tensor):
            origin = origin.detach().cpu()
        origin = np.asarray(origin, dtype=np.float64).reshape(-1)
        if len(shape) not in (2, 3) or min(shape) < 2 or len(origin) != len(shape):
            raise ValueError(
                f"need shape (X, Y) or (X, Y, Z) with at least 2 nodes per axis and an origin of the same "
                f"length; got shape {shape}, origin {origin.tolist()}. Fix: shape counts nodes per axis."
            )
        if not (float(cell_size) > 0):
            raise ValueError(f"cell_size must be > 0; got {cell_size!r}.")
        return origin, shape, float(cell_size)

    @classmethod
    def from_boxes(cls, centers, sizes, origin, shape, cell_size, dtype=torch.float64) -> "SDFGrid":
        """Grid of the exact signed distance to a union of axis-aligned boxes.

        Node values are :func:`~torch_gvimp.sdf.box_signed_distance` at the nodes (computed in
        float64, slab by slab, then cast to ``dtype``): per box
        ``‖max(q, 0)‖ + min(max_a q_a, 0)``, ``q = |x − c| − s/2``, and the minimum over boxes.

        Args:
            centers: (K, d) box centres.
            sizes: (K, d) full edge lengths.
            origin: (d,) position of node (0, .., 0).
            shape: (X, Y) or (X, Y, Z) nodes per axis.
            cell_size: node spacing.
            dtype: dtype of the stored values.

        Example:
            >>> import torch
            >>> from torch_gvimp.sdf import SDFGrid
            >>> sdf = SDFGrid.from_boxes([[0.0, 0.0]], [[2.0, 2.0]], origin=(-2, -2), shape=(41, 41), cell_size=0.1)
            >>> round(float(sdf(torch.tensor([1.5, 0.0], dtype=torch.float64))), 6)
            0.5
        """
        origin, shape, h = cls._check_layout(origin, shape, cell_size)
        values = builders.box_grid_values(centers, sizes, torch.from_numpy(origin), shape, h)
        return cls(values.to(dtype), origin, h)

    @classmethod
    def from_occupancy(cls, occupancy, origin, cell_size, dtype=torch.float64) -> "SDFGrid":
        """Grid from a boolean occupancy map (True = occupied), GPMP2's convention.

        ``values = cell_size · (dist_outside − dist_inside)``, from scipy's
        ``distance_transform_edt``: ``dist_outside`` is, at a free node, the distance in cells to
        the nearest occupied node, ``dist_inside`` at an occupied node the distance to the nearest
        free node. Free nodes hold ≥ +cell_size, occupied nodes ≤ −cell_size; outside an obstacle
        the value is exactly the distance to its nearest occupied node.

        Args:
            occupancy: (X, Y) or (X, Y, Z) bool, numpy or torch.
            origin: (d,) position of node (0, .., 0).
            cell_size: node spacing.

        Example:
            >>> import numpy as np
            >>> from torch_gvimp.sdf import SDFGrid
            >>> occ = np.zeros((5, 5), bool); occ[2, 2] = True
            >>> sdf = SDFGrid.from_occupancy(occ, (0, 0), 0.5)
            >>> sdf.values[2, 0].item(), sdf.values[2, 2].item()
            (1.0, -0.5)
        """
        if isinstance(occupancy, torch.Tensor):
            occupancy = occupancy.detach().cpu().numpy()
        occupancy = np.asarray(occupancy)
        values = builders.occupancy_grid_values(occupancy, float(cell_size))  # checks dtype and shape
        origin, _, h = cls._check_layout(origin, occupancy.shape, cell_size)
        return cls(torch.from_numpy(values).to(dtype), origin, h)

    @classmethod
    def from_mesh(cls, meshes, origin, shape, cell_size, dtype=torch.float64, band=2.0) -> "SDFGrid":
        """Grid of the signed distance to one or more triangle meshes (3-D only).

        Negative inside watertight meshes, positive outside (a mesh that is not watertight gets
        an unsigned distance, with a warning); several meshes combine as ``min_m sdf_m`` (like
        boxes). Exact within ``band`` cells of each surface (point–triangle distances); beyond
        it, nearest-triangle propagation through a Euclidean distance transform, within about a
        third of a cell; the sign comes from the parity of ray crossings along z. See
        :func:`torch_gvimp.sdf.builders.mesh_grid_values` for the scheme. The 300³ ``wam_desk``
        grid takes about 20 s of one core (``scripts/bench_sdf.py``); it does not call
        ``trimesh.proximity`` on every node.

        Args:
            meshes: a ``trimesh.Trimesh`` or a list of them.
            origin: (3,) position of node (0, 0, 0).
            shape: (X, Y, Z) nodes per axis.
            cell_size: node spacing.
            dtype: dtype of the stored values.
            band: half-width of the exact band, in cells (≥ 1).

        Example:
            >>> import torch, trimesh
            >>> from torch_gvimp.sdf import SDFGrid
            >>> box = trimesh.creation.box(extents=(0.4, 0.4, 0.4))
            >>> sdf = SDFGrid.from_mesh(box, origin=(-0.5, -0.5, -0.5), shape=(21, 21, 21), cell_size=0.05)
            >>> round(float(sdf(torch.tensor([0.45, 0.0, 0.0], dtype=torch.float64))), 6)
            0.25
        """
        origin, shape, h = cls._check_layout(origin, shape, cell_size)
        values = builders.mesh_grid_values(meshes, origin, shape, h, band=band)
        return cls(torch.from_numpy(values).to(dtype), origin, h)
