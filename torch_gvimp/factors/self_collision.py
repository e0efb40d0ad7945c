"""The self-collision factor: a hinge loss on pairs of the robot's own collision spheres.

For each checked sphere pair p = (i, j) of links that can touch (:mod:`torch_gvimp.robots.self_pairs`),

    h_p(q) = max(0, ε_self + r_i + r_j − ‖c_i(q) − c_j(q)‖),     ψ(q) = ½ Σ_p h_p(q)² / σ_self,

a state factor on q like the obstacle factor (SPEC §1's hinge with the other sphere in place of
the SDF), evaluated by the same quadrature over the Gaussian marginal of q at the same taps, and
reported under its own cost part ``"self_collision"``.

A link fixed to the base with exact collision primitives (``robot.exact_links``, see
:class:`~torch_gvimp.robots.URDFRobot`) is measured exactly: each pair (i, j) with sphere i on such
a link L becomes the row h = max(0, ε_self + r_j − sdf_L(c_j(q))), sdf_L the exact distance to L's
primitives (:class:`~torch_gvimp.sdf.PrimitiveSDF`), after the checked pairs are chosen. The
hinges are the P sphere pairs, then these rows grouped by link.

The pair differences c_i − c_j are one matrix product with a constant (S, P) matrix of ±1
(:attr:`SelfCollisionFactor.difference`), so the whole batch, every tap and every pair is one
GEMM, with no gather and no Python loop. The norm has a finite gradient where two centres
coincide (zero there, the subgradient of ‖·‖ at 0 of least norm). On a CPU, where no autograd
graph is asked for, compiled loops (numba, :mod:`._pair_kernels`) compute the same distances and
Jacobians pair by pair instead: the GEMM does S times the work of the differences it forms, and
was the largest part of a Gauss–Newton step on the Panda (``TORCH_GVIMP_NO_NUMBA=1`` switches
them off).
"""
from __future__ import annotations

import torch

from ..linalg import fastcpu
from .obstacle import SphereHingeFactor

__all__ = ["SelfCollisionFactor", "pair_distance"]


def pair_distance(centers: torch.Tensor, difference: torch.Tensor) -> torch.Tensor:
    """‖c_i − c_j‖ of every pair: centers (..., S, d), difference (S, P) with column p = e_i − e_j
    → (..., P). The gradient is finite (zero) where a pair's centres coincide."""
    lead, S, d = centers.shape[:-2], centers.shape[-2], centers.shape[-1]
    c = centers.reshape(-1, S, d).permute(2, 0, 1)               # (d, M, S): batch in the GEMM rows
    diff = c @ difference                                          # (d, M, P)
    sq = diff.square().sum(0)                                      # (M, P)
    # sqrt has an infinite derivative at 0; below the smallest normal number the clamp cuts the
    # graph, so coincident centres get gradient 0 instead of NaN (distances are unchanged above it)
    dist = sq.clamp_min(torch.finfo(sq.dtype).tiny).sqrt()
    return dist.reshape(*lead, -1)


def _warm_kernels():
    from . import _pair_kernels
    _pair_kernels.warm_up()


_kernels_ready = fastcpu.loader(_warm_kernels, "self-collision kernels", "the torch path")


def _kernel_usable(centers: torch.Tensor, *others: torch.Tensor) -> bool:
    """True when the compiled pair kernels may stand in for the torch path (:func:`torch_gvimp.
    linalg.fastcpu.usable`: CPU, float32/float64, no autograd graph, numba, the kernels loaded)."""
    return fastcpu.usable(centers, *others, ready=_kernels_ready)


def _kernel_distances(centers: torch.Tensor, ii: torch.Tensor, jj: torch.Tensor) -> torch.Tensor:
    """‖c_i − c_j‖ by the compiled kernel: centers (..., S, d) → (..., P)."""
    from . import _pair_kernels
    lead, S, d = centers.shape[:-2], centers.shape[-2], centers.shape[-1]
    c = centers.detach().reshape(-1, S, d).contiguous()
    out = torch.empty(c.shape[0], ii.shape[0], dtype=c.dtype)
    _pair_kernels._distances(c.numpy(), ii.numpy(), jj.numpy(), float(torch.finfo(c.dtype).tiny), out.numpy())
    return out.reshape(*lead, -1)


class SelfCollisionFactor(SphereHingeFactor):
    """Hinge loss of the robot's sphere pairs against each other.

    h_p(q) = max(0, ε_self + r_i + r_j − ‖c_i(q) − c_j(q)‖),   ψ(q) = ½ h(q)ᵀ Σ_self⁻¹ h(q),
    Σ_self = σ_self·I.

    Args:
        robot: anything with ``dof``, ``sphere_centers(q) -> (..., S, d)`` and ``sphere_radii(like) -> (S,)``.
        pairs: (P, 2) integer sphere indices (i ≠ j), e.g. :func:`torch_gvimp.robots.self_pairs.pairs_for`.
        epsilon: safety distance ε_self ≥ 0 (float or 0-d tensor, differentiable).
        sigma_self: σ_self > 0 (float or 0-d tensor, differentiable).

    Example:
        >>> import torch, torch_gvimp as tg
        >>> from torch_gvimp.factors import SelfCollisionFactor
        >>> robot = tg.robots.load("wam")
        >>> f = SelfCollisionFactor(robot, [[0, 15]], epsilon=0.03, sigma_self=2e-4)
        >>> f.psi(torch.zeros(3, 7, dtype=torch.float64)).shape
        torch.Size([3])
    """

    name = "self_collision"

    def __init__(self, robot, pairs, epsilon, sigma_self):
        pairs = torch.as_tensor(pairs, dtype=torch.int64)
        S = robot.num_spheres if hasattr(robot, "num_spheres") else len(robot.sphere_radii(torch.zeros(0)))
        if pairs.ndim != 2 or pairs.shape[1] != 2:
            raise ValueError(f"pairs must be a (P, 2) tensor of sphere indices, got shape {tuple(pairs.shape)}")
        if pairs.numel() and (pairs.min() < 0 or pairs.max() >= S):
            raise ValueError(f"pairs index spheres 0..{S - 1} of this robot, got indices in "
                             f"[{int(pairs.min())}, {int(pairs.max())}]")
        if (pairs[:, 0] == pairs[:, 1]).any():
            raise ValueError("pairs must join two different spheres (i != j); a sphere never collides with itself")
        eps_t = torch.as_tensor(epsilon).detach()
        if not torch.isfinite(eps_t).all() or (eps_t < 0).any():
            raise ValueError(f"epsilon_self must be a finite distance >= 0, got {epsilon!r}: e.g. epsilon_self=0.03")
        sig_t = torch.as_tensor(sigma_self).detach()
        if not torch.isfinite(sig_t).all() or (sig_t <= 0).any():
            raise ValueError(f"sigma_self must be > 0, got {sigma_self!r}: e.g. sigma_self=2e-4")
        pairs, self.exact_rows = _split_exact(robot, pairs)
        self.robot, self.pairs = robot, pairs
        self.epsilon, self.sigma_self = epsilon, sigma_self
        self.rows = robot.dof
        self.sphere_robot = robot
        P = pairs.shape[0]
        diff = torch.zeros(S, P, dtype=torch.float64)
        cols = torch.arange(P)
        diff[pairs[:, 0], cols] = 1.0
        diff[pairs[:, 1], cols] = -1.0
        #: (S, P) column p = e_i − e_j, so that centresᵀ · difference = c_i − c_j
        self.difference = diff
        #: (P,) the pairs' sphere indices i and j, contiguous, for the compiled kernels
        self._ii, self._jj = pairs[:, 0].contiguous(), pairs[:, 1].contiguous()
        self._cache: dict = {}

    @property
    def num_pairs(self) -> int:
        """The number of hinges: P sphere pairs plus the sphere–exact-link rows."""
        return int(self.pairs.shape[0]) + sum(len(idx) for _, _, idx in self.exact_rows)

    def row_margins(self, pair_margin: float, exact_margin: float, like: torch.Tensor) -> torch.Tensor:
        """A clearance per hinge row, in the order of :meth:`signed_distance_from_centers`:
        ``pair_margin`` for the sphere pairs, ``pair_margin + exact_margin`` for the sphere–exact-link
        rows: (K,), K = :attr:`num_pairs`, in ``like``'s dtype and device. The one place that knows
        which rows are the exact ones (the own check and the RRT validity both ask this)."""
        m = like.new_full((self.num_pairs,), float(pair_margin))
        m[self.pairs.shape[0]:] += float(exact_margin)
        return m

    def _consts(self, like: torch.Tensor):
        key = (like.dtype, like.device)
        c = self._cache.get(key)
        if c is None:
            r = self.robot.sphere_radii(like)
            rsum = r[self.pairs[:, 0].to(r.device)] + r[self.pairs[:, 1].to(r.device)]
            exact = [(field, idx.to(r.device), r[idx.to(r.device)]) for _, field, idx in self.exact_rows]
            c = self._cache[key] = (self.difference.to(dtype=like.dtype, device=like.device), rsum, exact)
        return c

    @property
    def sigma(self):
        return self.sigma_self

    def signed_distance_from_centers(self, centers: torch.Tensor) -> torch.Tensor:
        """‖c_i − c_j‖ − r_i − r_j of every pair, then sdf_L(c_j) − r_j of every exact-link row:
        centers (..., S, d) → (..., K), K = :attr:`num_pairs`."""
        diff, rsum, exact = self._consts(centers)
        if diff.shape[1] and _kernel_usable(centers):
            d = _kernel_distances(centers, self._ii, self._jj) - rsum
        elif diff.shape[1]:
            d = pair_distance(centers, diff) - rsum
        else:
            d = centers.new_zeros(centers.shape[:-2] + (0,))
        if not exact:
            return d
        return torch.cat([d] + [field(centers[..., idx, :]) - r for field, idx, r in exact], -1)

    def _distance_jacobian(self, centers: torch.Tensor, jac: torch.Tensor):
        """d_p = ‖c_i − c_j‖ − r_i − r_j (M, P) and ∂d_p/∂q = u_pᵀ (∂c_i/∂q − ∂c_j/∂q) (M, P, n),
        u_p = (c_i − c_j) / ‖c_i − c_j‖ (0 where the centres coincide, as the autograd of
        :func:`pair_distance`), from the centres (M, S, d) and ∂c/∂q (M, S, d, n)."""
        diff_m, rsum, exact = self._consts(centers)
        if _kernel_usable(centers, jac):
            from . import _pair_kernels
            c, J = centers.detach().contiguous(), jac.detach().contiguous()
            dist = torch.empty(c.shape[0], self._ii.shape[0], dtype=c.dtype)
            dd = torch.empty(c.shape[0], self._ii.shape[0], J.shape[-1], dtype=c.dtype)
            _pair_kernels._distance_jacobian(c.numpy(), J.numpy(), self._ii.numpy(), self._jj.numpy(),
                                             float(torch.finfo(c.dtype).tiny), dist.numpy(), dd.numpy())
            d = dist - rsum
        else:
            delta = centers.permute(0, 2, 1) @ diff_m                   # (M, d, P) c_i − c_j
            sq = delta.square().sum(1)                                  # (M, P)
            tiny = torch.finfo(sq.dtype).tiny
            dist = sq.clamp_min(tiny).sqrt()
            u = torch.where(sq > tiny, 1.0 / dist, torch.zeros_like(dist)).unsqueeze(1) * delta   # (M, d, P)
            jdelta = (jac.permute(0, 2, 3, 1) @ diff_m)                 # (M, d, n, P) ∂(c_i − c_j)/∂q
            ddist = (u.unsqueeze(2) * jdelta).sum(1)                    # (M, n, P)
            d, dd = dist - rsum, ddist.mT
        if not exact:
            return d, dd
        ds, dds = [d], [dd]
        for field, idx, r in exact:
            value, grad = field.value_and_grad(centers[:, idx, :])      # (M, Q), (M, Q, d)
            ds.append(value - r)
            dds.append(torch.einsum("mqd,mqdn->mqn", grad, jac[:, idx]))  # ∇sdfᵀ ∂c_j/∂q
        return torch.cat(ds, -1), torch.cat(dds, 1)


def _split_exact(robot, pairs: torch.Tensor):
    """(pairs (P', 2) between spheres of non-exact links, [(link, field, sphere indices (Q,))]):
    every pair with one sphere on an exact link L (``robot.exact_links``) becomes a row of the
    other sphere against L's field; pairs of two exact links (both fixed to the base) are dropped."""
    exact = getattr(robot, "exact_links", None) or {}
    if not exact:
        return pairs, []
    names = list(robot.sphere_link_names)
    keep, rows = [], {}
    for i, j in pairs.tolist():
        a, b = names[i] in exact, names[j] in exact
        if a and b:
            continue
        if a or b:
            link, other = (names[i], j) if a else (names[j], i)
            rows.setdefault(link, set()).add(other)
        else:
            keep.append((i, j))
    out = torch.tensor(keep, dtype=torch.int64).reshape(-1, 2)
    groups = [(link, exact[link], torch.tensor(sorted(rows[link]), dtype=torch.int64)) for link in exact if link in rows]
    return out, groups
