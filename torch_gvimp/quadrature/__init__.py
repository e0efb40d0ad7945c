"""Quadrature rules for Gaussian expectations: tensor Gauss–Hermite, sparse grids, sigma points."""

from torch_gvimp.quadrature.rules import (
    GaussHermite,
    QuadratureRule,
    SparseGrid,
    SphericalCubature,
    as_rule,
    default_quadrature,
)

__all__ = ["QuadratureRule", "GaussHermite", "SparseGrid", "SphericalCubature", "as_rule", "default_quadrature"]
