"""Factors of the GVI-MP / GPMP2 factor graph: one object per kind, batched over B and N."""
from .assembly import assemble
from .gp import BoundaryFactor, GPPriorFactor, gp_covariance, gp_interpolation, gp_precision, gp_transition
from .limits import JointLimitFactor, VelocityLimitFactor
from .obstacle import ObstacleFactor, SphereHingeFactor, StateFactor, sphere_centers_jacobian
from .self_collision import SelfCollisionFactor
from .taps import Taps

__all__ = ["assemble", "BoundaryFactor", "GPPriorFactor", "JointLimitFactor", "VelocityLimitFactor", "ObstacleFactor", "SelfCollisionFactor", "SphereHingeFactor", "StateFactor", "Taps",
           "gp_covariance", "sphere_centers_jacobian", "gp_interpolation", "gp_precision", "gp_transition"]
