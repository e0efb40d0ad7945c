"""torch_gvimp: Gaussian variational inference motion planning (GVI-MP) in PyTorch.

The public surface is exactly what this module re-exports by name.
"""
from . import robots, scenes
from . import explore, factors, gvi, seeds
from .gpmp2 import GPMP2
from .gvi import GVIPlanner, PlanResult, objective
from .files import VERSION as __version__
from .io import save_result
from .linalg import BlockTridiag
from .problem import Problem
from .quadrature import GaussHermite, QuadratureRule, SparseGrid, SphericalCubature
from .robots import PointRobot
from .sdf import SDFGrid

from .workflow import load_result


def __getattr__(name):
    if name == "view":                       # viser is imported on first use
        from .viewer import view
        return view
    if name == "URDFRobot":                  # imported on first use (see torch_gvimp.robots)
        from .robots.urdf import URDFRobot
        return URDFRobot
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = [
    "BlockTridiag", "GaussHermite", "GPMP2", "GVIPlanner", "PlanResult", "PointRobot", "Problem", "QuadratureRule",
    "SDFGrid", "SparseGrid", "SphericalCubature", "URDFRobot", "explore", "factors", "gvi", "seeds", "load_result", "objective", "save_result", "robots", "scenes", "view", "__version__",
]
