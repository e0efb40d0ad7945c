"""Robots: the sphere-model protocol, point robots, URDF arms, sphere files and fitting."""

from .base import Robot
from .point import PointRobot
from .registry import available, load, robots_dir

_LAZY = {"URDFRobot": ".urdf", "fit_spheres": ".spheres", "load_spheres": ".spheres", "save_spheres": ".spheres"}


def __getattr__(name):
    # URDF support pulls in pytorch-kinematics, yourdfpy and trimesh (seconds of import time):
    # load it on first use so point-robot users and `torch-gvimp --help` do not pay for it.
    if name in _LAZY:
        import importlib
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = [
    "Robot",
    "PointRobot",
    "URDFRobot",
    "load",
    "available",
    "robots_dir",
    "load_spheres",
    "save_spheres",
    "fit_spheres",
]
