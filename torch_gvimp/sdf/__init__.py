"""Signed distance fields: the :class:`SDFGrid` lookup and exact primitive distances.

Sign convention: positive outside obstacles, negative inside; unions take the minimum.
"""

from .builders import box_signed_distance, sphere_signed_distance
from .grid import SDFGrid

__all__ = ["SDFGrid", "box_signed_distance", "sphere_signed_distance"]
