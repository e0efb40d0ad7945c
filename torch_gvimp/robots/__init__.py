"""Robots: the sphere-model protocol, point robots, URDF arms, sphere files and fitting."""

from .base import Robot
from .point import PointRobot
from .registry import available, load, robots_dir
from .spheres import fit_spheres, load_spheres, save_spheres
from .urdf import URDFRobot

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
