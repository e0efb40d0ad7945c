"""Signed distance fields: the :class:`SDFGrid` lookup, exact primitive distances and the
grid-free :class:`PrimitiveSDF` of posed primitives.

Sign convention: positive outside obstacles, negative inside; unions take the minimum.
"""

from .builders import box_signed_distance, sphere_signed_distance
from .grid import SDFGrid
from .primitives import (Box, Capsule, Cone, Cylinder, PrimitiveSDF, Sphere, rotation_from_quaternion,
                         rotation_from_rpy)

__all__ = ["SDFGrid", "box_signed_distance", "sphere_signed_distance", "Box", "Sphere", "Cylinder", "Capsule", "Cone",
           "PrimitiveSDF", "rotation_from_rpy", "rotation_from_quaternion"]
