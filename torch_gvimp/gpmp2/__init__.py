"""GPMP2: the MAP baseline on the same factors."""
from .solver import GPMP2, map_cost

__all__ = ["GPMP2", "map_cost"]
