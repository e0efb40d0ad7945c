"""An independent judge of plans for URDF arms: yourdfpy kinematics, the URDF's collision meshes
and python-fcl (``pip install torch_gvimp[test]``).

It imports nothing from the planner (no sphere model, no SDF, no kinematics of ours), so that a
benchmark can judge the planner's plans, and those of other planners, by the same independent
rule. Scenes are plain :class:`Obstacle` data; plans are judged at GP-interpolated states computed
here from SPEC §1's formulas (:func:`gp_interpolate`).
"""
from .mesh_judge import MeshJudge, PathVerdict, Verdict, srdf_disabled_pairs
from .scene import Obstacle, box, cylinder, quat_from_yaw, quat_to_matrix, sphere, yaw_about
from .trajectory import (gp_interpolate, gp_interpolation_matrices, hermite_smoothness, linear_interpolate,
                         path_length, spline_through_waypoints)

__all__ = ["MeshJudge", "Verdict", "PathVerdict", "srdf_disabled_pairs", "Obstacle", "box", "cylinder", "sphere",
           "quat_from_yaw", "quat_to_matrix", "yaw_about", "gp_interpolate", "gp_interpolation_matrices",
           "hermite_smoothness", "linear_interpolate", "path_length", "spline_through_waypoints"]
