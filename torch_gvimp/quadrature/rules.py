"""Quadrature rules for expectations under Gaussians.

Every rule integrates against the *standard* normal ``N(0, I_dim)``: it is a set of nodes
``xi: (P, dim)`` and weights ``w: (P,)`` with ``sum_p w_p = 1`` such that

    E_{ξ ~ N(0, I)}[f(ξ)]  ≈  Σ_p w_p f(ξ_p),

exactly whenever ``f`` is a polynomial of total degree ≤ ``rule.exactness``.  An expectation
under ``N(μ, Σ)`` with ``Σ = L Lᵀ`` uses the nodes ``x_p = μ + L ξ_p`` (SPEC §1, obstacle
expectations over the marginal of ``q_i``); see :meth:`QuadratureRule.expectation`.

Rules offered:

* :class:`GaussHermite` — tensor product of the 1-D probabilists' Gauss–Hermite rule, ``p^dim``
  nodes;
* :class:`SparseGrid` — Smolyak combination of 1-D Gauss–Hermite rules, the same total-degree
  exactness as a tensor rule with far fewer nodes in high dimension;
* :class:`SphericalCubature` — the degree-3 spherical-radial (unscented-type) rule, ``2·dim``
  nodes.

Nodes are computed once per ``(rule, dim)`` in float64 with numpy and cached; the converted
tensors are cached per ``(dtype, device)`` as well, so the solver's inner loop does no host work
after the first call.  Symbols follow :mod:`torch_gvimp.shapes` (``P`` quadrature nodes, ``...``
leading broadcast axes).
"""

from __future__ import annotations

import functools
import math
import operator
import re
from dataclasses import dataclass
from typing import Callable, Iterator

import numpy as np
import torch
from numpy.polynomial.hermite_e import hermegauss

__all__ = ["QuadratureRule", "GaussHermite", "SparseGrid", "SphericalCubature", "as_rule"]

#: Largest number of nodes a rule will build (a ``(P, dim)`` float64 array of 2e6 rows in 7-D is
#: already ~110 MB, and the integrand is evaluated at every node for every factor).
MAX_NODES = 2_000_000

# Nodes of different rules are compared after rounding to this many decimals when merging.
_MERGE_DECIMALS = 12
# Sparse-grid nodes whose combined weight cancels to below this are dropped.
_WEIGHT_DROP = 1e-14


def _check_positive_int(value, name: str, owner: str) -> int:
    if isinstance(value, bool):
        raise ValueError(f"{owner}: {name} must be an integer >= 1, got {value!r}")
    try:
        as_int = operator.index(value)
    except TypeError:
        raise ValueError(f"{owner}: {name} must be an integer >= 1, got {value!r}") from None
    if as_int < 1:
        raise ValueError(f"{owner}: {name} must be an integer >= 1, got {as_int}")
    return as_int


@functools.lru_cache(maxsize=None)
def _gauss_hermite_1d(points: int) -> tuple[np.ndarray, np.ndarray]:
    """1-D probabilists' Gauss–Hermite rule for N(0, 1): ``points`` nodes, weights summing to 1.

    The rule is symmetrised exactly (odd moments vanish to the last bit, and the middle node of
    an odd rule is exactly 0) so that equal nodes produced by different tensor factors of a
    sparse grid compare equal bit for bit.
    """
    x, w = hermegauss(points)
    x = 0.5 * (x - x[::-1])
    w = 0.5 * (w + w[::-1])
    if points % 2 == 1:
        x[points // 2] = 0.0
    w = w / w.sum()
    x.setflags(write=False)
    w.setflags(write=False)
    return x, w


def _tensor_grid(rules_1d: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Tensor product of 1-D rules: nodes ``(prod P_k, dim)``, weights ``(prod P_k,)``."""
    xs = [x for x, _ in rules_1d]
    ws = [w for _, w in rules_1d]
    nodes = np.stack([g.ravel() for g in np.meshgrid(*xs, indexing="ij")], axis=-1)
    weights = functools.reduce(np.multiply.outer, ws).ravel()
    return nodes, weights


def _multi_indices(dim: int, total: int) -> Iterator[tuple[int, ...]]:
    """All ``j ∈ N_0^dim`` with ``|j| = total``."""
    if dim == 1:
        yield (total,)
        return
    for first in range(total + 1):
        for rest in _multi_indices(dim - 1, total - first):
            yield (first,) + rest


def _smolyak_terms(level: int, dim: int) -> list[tuple[int, tuple[int, ...]]]:
    """Smolyak combination terms ``(coefficient, points per dimension)``.

    With 1-D rules ``U^i`` of ``i`` points (``i >= 1``) and ``j = i - 1``,

        A(level, dim) = Σ_{level-dim ≤ |j| ≤ level-1} (-1)^{level-1-|j|} C(dim-1, level-1-|j|)
                         U^{j_1+1} ⊗ ... ⊗ U^{j_dim+1}.
    """
    terms = []
    for norm in range(max(0, level - dim), level):
        coefficient = (-1) ** (level - 1 - norm) * math.comb(dim - 1, level - 1 - norm)
        if coefficient == 0:
            continue
        for j in _multi_indices(dim, norm):
            terms.append((coefficient, tuple(jk + 1 for jk in j)))
    return terms


def _merge_nodes(nodes: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sum the weights of equal nodes (after rounding) and drop cancelled ones."""
    # ``+ 0.0`` turns -0.0 into 0.0 so that the two zeros are one key.
    keys = np.round(nodes, _MERGE_DECIMALS) + 0.0
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    merged_w = np.zeros(first.shape[0])
    np.add.at(merged_w, inverse.ravel(), weights)
    merged_x = nodes[first]
    keep = np.abs(merged_w) >= _WEIGHT_DROP
    return merged_x[keep], merged_w[keep]


@functools.lru_cache(maxsize=None)
def _nodes_float64(rule: "QuadratureRule", dim: int) -> tuple[np.ndarray, np.ndarray]:
    xi, w = rule._build(dim)
    xi = np.ascontiguousarray(xi, dtype=np.float64)
    w = np.ascontiguousarray(w, dtype=np.float64)
    xi.setflags(write=False)
    w.setflags(write=False)
    return xi, w


@functools.lru_cache(maxsize=256)
def _nodes_tensor(
    rule: "QuadratureRule", dim: int, dtype: torch.dtype, device: torch.device
) -> tuple[torch.Tensor, torch.Tensor]:
    xi, w = _nodes_float64(rule, dim)
    # Built outside inference mode: an inference tensor could not be saved for backward when the
    # cached nodes are later used in a differentiable expectation.
    with torch.inference_mode(False):
        return (
            torch.tensor(xi, dtype=dtype, device=device),
            torch.tensor(w, dtype=dtype, device=device),
        )


class QuadratureRule:
    """Base class of quadrature rules for the standard normal ``N(0, I_dim)``.

    Subclasses are frozen dataclasses (hashable, usable as cache keys and in configs) that
    implement ``_build(dim) -> (xi, w)`` in float64 numpy, :meth:`num_nodes` and
    :attr:`exactness`.
    """

    @property
    def exactness(self) -> int:
        """Highest total polynomial degree integrated exactly under ``N(0, I)``."""
        raise NotImplementedError

    def num_nodes(self, dim: int) -> int:
        """Number of nodes ``P`` of the rule in ``dim`` dimensions."""
        raise NotImplementedError

    def _build(self, dim: int) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def nodes(
        self, dim: int, dtype: torch.dtype = torch.float64, device=None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Nodes and weights for ``N(0, I_dim)``.

        Returns ``xi: (P, dim)`` nodes and ``w: (P,)`` weights, ``Σ_p w_p = 1``, such that
        ``E[f(ξ)] ≈ Σ_p w_p f(ξ_p)``.  Computed once in float64 per ``(rule, dim)`` and cached;
        the returned tensors are shared between callers and must not be modified in place.

        >>> xi, w = GaussHermite(2).nodes(1)
        >>> xi.flatten().tolist(), w.tolist()
        ([-1.0, 1.0], [0.5, 0.5])
        """
        dim = _check_positive_int(dim, "dim", type(self).__name__)
        device = torch.device("cpu") if device is None else torch.device(device)
        return _nodes_tensor(self, dim, dtype, device)

    def expectation(
        self,
        f: Callable[[torch.Tensor], torch.Tensor],
        mean: torch.Tensor,
        cov: torch.Tensor | None = None,
        *,
        scale_tril: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Expectation of ``f(x)`` under ``x ~ N(mean, cov)`` by this rule.

        With ``cov = L Lᵀ`` (``L`` lower-triangular, given directly as ``scale_tril`` or computed
        by Cholesky from ``cov``) and the standard-normal nodes ``(ξ_p, w_p)`` of
        :meth:`nodes`,

            E[f(x)] ≈ Σ_p w_p f(x_p),     x_p = mean + L ξ_p,

        exact when ``f`` is a polynomial of total degree ≤ :attr:`exactness`.

        Args:
            f: maps the nodes ``x: (..., P, dim)`` to values ``(..., P, *rest)``.
            mean: ``(..., dim)`` mean.
            cov: ``(..., dim, dim)`` covariance (symmetric positive definite).
            scale_tril: ``(..., dim, dim)`` lower Cholesky factor of the covariance; give
                exactly one of ``cov`` and ``scale_tril``.

        Leading axes of ``mean`` and of the covariance broadcast against each other; nodes and
        weights take ``mean``'s dtype and device.

        Returns:
            ``(..., *rest)`` the weighted sum over the node axis.

        >>> import torch
        >>> mean = torch.tensor([1.0, -2.0], dtype=torch.float64)
        >>> cov = torch.tensor([[2.0, 0.5], [0.5, 1.0]], dtype=torch.float64)
        >>> second = GaussHermite(2).expectation(
        ...     lambda x: x[..., :, None] * x[..., None, :], mean, cov)   # E[x xᵀ] = Σ + μμᵀ
        >>> torch.allclose(second, cov + torch.outer(mean, mean))
        True
        """
        if (cov is None) == (scale_tril is None):
            raise ValueError(
                "expectation: give exactly one of cov and scale_tril, got "
                f"cov={None if cov is None else tuple(cov.shape)}, "
                f"scale_tril={None if scale_tril is None else tuple(scale_tril.shape)}"
            )
        factor = scale_tril if scale_tril is not None else cov
        name = "scale_tril" if scale_tril is not None else "cov"
        if mean.ndim < 1 or factor.ndim < 2 or factor.shape[-2:] != (mean.shape[-1],) * 2:
            raise ValueError(
                f"expectation: mean must be (..., dim) and {name} (..., dim, dim), got "
                f"mean={tuple(mean.shape)}, {name}={tuple(factor.shape)}"
            )
        try:
            batch = torch.broadcast_shapes(mean.shape[:-1], factor.shape[:-2])
        except RuntimeError:
            raise ValueError(
                f"expectation: leading axes of mean={tuple(mean.shape)} and "
                f"{name}={tuple(factor.shape)} do not broadcast"
            ) from None
        tril = factor if scale_tril is not None else torch.linalg.cholesky(cov)

        dim = mean.shape[-1]
        xi, w = self.nodes(dim, dtype=mean.dtype, device=mean.device)
        # x[..., p, :] = mean + L ξ_p, i.e. ξ Lᵀ as row vectors.
        x = mean.unsqueeze(-2) + torch.matmul(xi, tril.transpose(-1, -2))

        values = f(x)
        axis = len(batch)
        if values.ndim <= axis or values.shape[axis] != xi.shape[0]:
            raise ValueError(
                f"expectation: f must map x={tuple(x.shape)} to (..., P={xi.shape[0]}, *rest) "
                f"with the node axis at position {axis}, got {tuple(values.shape)}"
            )
        rest = values.shape[axis + 1 :]
        return (values * w.view(-1, *([1] * len(rest)))).sum(dim=axis)


@dataclass(frozen=True)
class GaussHermite(QuadratureRule):
    """Tensor-product Gauss–Hermite rule: ``degree`` points per dimension, ``degree^dim`` nodes.

    The 1-D rule is the probabilists' Gauss–Hermite rule (weight ``exp(-x²/2)``) normalised to
    ``N(0, 1)``; with ``p = degree`` points it integrates ``x^k`` exactly for ``k ≤ 2p-1``.  The
    tensor product is therefore exact for every monomial whose *each* exponent is ``≤ 2p-1``
    (total degree up to ``dim·(2p-1)``), so total degree ``2p-1`` is guaranteed —
    ``exactness = 2p - 1`` — and ``x_1^{2p}`` is the first monomial it misses.  All weights are
    positive.

    Rules with more than ``MAX_NODES`` (2e6) nodes are refused; use :class:`SparseGrid` there.

    >>> GaussHermite(3).num_nodes(2), GaussHermite(3).exactness
    (9, 5)
    """

    degree: int

    def __post_init__(self):
        object.__setattr__(
            self, "degree", _check_positive_int(self.degree, "degree", "GaussHermite")
        )

    @property
    def exactness(self) -> int:
        return 2 * self.degree - 1

    def num_nodes(self, dim: int) -> int:
        dim = _check_positive_int(dim, "dim", "GaussHermite")
        return self.degree**dim

    def _build(self, dim: int) -> tuple[np.ndarray, np.ndarray]:
        count = self.num_nodes(dim)
        if count > MAX_NODES:
            raise ValueError(
                f"GaussHermite(degree={self.degree}) in {dim} dimensions has "
                f"{self.degree}^{dim} = {count:,} nodes, more than the limit of {MAX_NODES:,}; "
                f"use SparseGrid(level={self.degree}) for the same total-degree exactness "
                f"({self.exactness}) with far fewer nodes"
            )
        return _tensor_grid([_gauss_hermite_1d(self.degree)] * dim)


@dataclass(frozen=True)
class SparseGrid(QuadratureRule):
    """Smolyak sparse grid built from 1-D Gauss–Hermite rules.

    The 1-D rule of level ``i`` is the ``i``-point Gauss–Hermite rule (exact to degree
    ``2i-1``).  With ``k = level`` and ``j = i - 1`` the combination is

        A(k, dim) = Σ_{k-dim ≤ |j| ≤ k-1} (-1)^{k-1-|j|} C(dim-1, k-1-|j|)
                     U^{j_1+1} ⊗ ... ⊗ U^{j_dim+1},

    exact for every polynomial of total degree ``≤ 2k - 1`` (``exactness = 2·level - 1``, the
    same as ``GaussHermite(level)``).  Coinciding nodes of the component tensor grids are merged
    (weights summed) and nodes whose weights cancel are dropped.  Level 2 in ``dim``
    dimensions has ``2·dim + 1`` nodes (15 in 7-D, against 128 for ``GaussHermite(2)``).

    Weights can be negative (the origin of level 2 carries ``1 - dim``), so an expectation of a
    non-negative function may come out negative; they still sum to 1.

    >>> SparseGrid(2).num_nodes(7), SparseGrid(2).exactness
    (15, 3)
    """

    level: int

    def __post_init__(self):
        object.__setattr__(self, "level", _check_positive_int(self.level, "level", "SparseGrid"))

    @property
    def exactness(self) -> int:
        return 2 * self.level - 1

    def num_nodes(self, dim: int) -> int:
        dim = _check_positive_int(dim, "dim", "SparseGrid")
        return _nodes_float64(self, dim)[1].shape[0]

    def _build(self, dim: int) -> tuple[np.ndarray, np.ndarray]:
        terms = _smolyak_terms(self.level, dim)
        raw = sum(math.prod(points) for _, points in terms)
        if raw > MAX_NODES:
            raise ValueError(
                f"SparseGrid(level={self.level}) in {dim} dimensions combines {raw:,} tensor "
                f"nodes before merging, more than the limit of {MAX_NODES:,}; lower the level"
            )
        all_x, all_w = [], []
        for coefficient, points in terms:
            x, w = _tensor_grid([_gauss_hermite_1d(p) for p in points])
            all_x.append(x)
            all_w.append(coefficient * w)
        return _merge_nodes(np.concatenate(all_x), np.concatenate(all_w))


@dataclass(frozen=True)
class SphericalCubature(QuadratureRule):
    """Degree-3 spherical-radial cubature (the unscented transform with no centre node).

    ``2·dim`` nodes ``±sqrt(dim)·e_i`` with equal weights ``1/(2·dim)``: odd moments vanish by
    symmetry and ``E[ξ_i ξ_j] = δ_ij``, so every polynomial of total degree ``≤ 3`` is exact
    (``exactness = 3``); fourth moments are not (``E[ξ_1² ξ_2²]`` comes out 0).

    >>> SphericalCubature().num_nodes(7)
    14
    """

    @property
    def exactness(self) -> int:
        return 3

    def num_nodes(self, dim: int) -> int:
        dim = _check_positive_int(dim, "dim", "SphericalCubature")
        return 2 * dim

    def _build(self, dim: int) -> tuple[np.ndarray, np.ndarray]:
        radius = math.sqrt(dim)
        eye = np.eye(dim)
        nodes = np.concatenate([radius * eye, -radius * eye])
        weights = np.full(2 * dim, 1.0 / (2 * dim))
        return nodes, weights


_SPEC_FORMS = (
    "a QuadratureRule instance, or one of the strings 'gh<p>' (GaussHermite(degree=p), "
    "e.g. 'gh6'), 'sparse<level>' (SparseGrid(level), e.g. 'sparse2'), 'sphere3' "
    "(SphericalCubature, also 'sphere')"
)


def as_rule(spec) -> QuadratureRule:
    """Turn a rule or a short string into a :class:`QuadratureRule`.

    Accepted: a rule (returned as is), ``"gh<p>"`` → ``GaussHermite(p)``, ``"sparse<level>"`` →
    ``SparseGrid(level)``, ``"sphere3"`` or ``"sphere"`` → ``SphericalCubature()``
    (case-insensitive).

    >>> as_rule("gh6"), as_rule("sparse2"), as_rule("sphere3")
    (GaussHermite(degree=6), SparseGrid(level=2), SphericalCubature())
    """
    if isinstance(spec, QuadratureRule):
        return spec
    if isinstance(spec, str):
        text = spec.strip().lower()
        match = re.fullmatch(r"(gh|sparse|sphere)(\d*)", text)
        if match is not None:
            kind, number = match.groups()
            if kind == "sphere" and number in ("", "3"):
                return SphericalCubature()
            if kind in ("gh", "sparse") and number and int(number) >= 1:
                return GaussHermite(int(number)) if kind == "gh" else SparseGrid(int(number))
    raise ValueError(f"as_rule: cannot make a quadrature rule from {spec!r}; expected {_SPEC_FORMS}")


def default_quadrature(dof: int) -> QuadratureRule:
    """GaussHermite(6) for up to 3 dof (36 nodes in 2-D), SphericalCubature() above (degree 3,
    2n nodes, all weights positive).

    Why not SparseGrid(2), which is exact to the same degree with 2n + 1 nodes: its centre weight
    is 1 − n (−6 in 7-D), and with negative weights the quadrature of a nonnegative hinge cost can
    turn negative and the assembled Hessian loses its meaning; on ``wam_desk`` the sparse grid
    ends 6 cm in collision while the spherical rule ends 15 cm clear (scripts/bench.py reports
    both)."""
    return GaussHermite(degree=6) if dof <= 3 else SphericalCubature()
