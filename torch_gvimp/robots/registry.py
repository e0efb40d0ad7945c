"""Robots shipped in the repository's ``robots/`` folder, loadable by name.

The folder is ``<repo>/robots`` (found from this package as ``Path(__file__).parents[2]``), or the
folder named by the environment variable ``TORCH_GVIMP_ROBOTS``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

from .base import Robot
from .point import PointRobot

ENV_VAR = "TORCH_GVIMP_ROBOTS"
PANDA_FINGERS_OPEN = 0.04   # m: each Panda finger's full travel; finger 2 mimics finger 1


def robots_dir() -> Path:
    """The folder holding the shipped robots (``$TORCH_GVIMP_ROBOTS`` overrides the repository's)."""
    override = os.environ.get(ENV_VAR)
    if override:
        return Path(override).expanduser().resolve()
    return Path(__file__).resolve().parents[2] / "robots"


def _urdf(folder: str, urdf: str, srdf: str | None = None, **defaults) -> Callable[..., Robot]:
    """A loader of ``robots/<folder>/<urdf>`` with the folder's spheres.yaml.  With ``srdf``, the
    robot's ``srdf_file`` names that SRDF, whose ``disable_collisions`` the self-collision pairs
    then come from (:func:`torch_gvimp.robots.self_pairs.self_pairs`), unless other spheres are given."""
    def make(**kw) -> Robot:
        base = robots_dir() / folder
        args = dict(spheres=base / "spheres.yaml", **defaults)
        if (base / "coverage.yaml").is_file() and "spheres" not in kw:
            import yaml
            args["coverage"] = yaml.safe_load((base / "coverage.yaml").read_text())
        args.update(kw)
        from .urdf import URDFRobot   # lazy: pytorch-kinematics and trimesh take seconds to import

        robot = URDFRobot(base / urdf, **args)
        if srdf is not None and "spheres" not in kw:   # the SRDF was computed for the shipped spheres
            robot.srdf_file = base / srdf
        return robot

    return make


_REGISTRY: dict[str, tuple[str, Callable[..., Robot]]] = {
    "wam": (
        "7-DOF Barrett WAM from its DH parameters, 16 collision spheres (SPEC.md section 2)",
        _urdf("wam", "wam.urdf"),
    ),
    "planar_2link": (
        "planar arm, two revolute links of 0.5 m, 21 spheres of radius 0.05 every 0.05 m, 2D workspace",
        _urdf("planar_2link", "planar_2link.urdf", workspace_dim=2),
    ),
    "point2d": ("point robot in the plane: one sphere at q (keyword radius, default 1.0)",
                lambda **kw: PointRobot(dim=2, **kw)),
    "point3d": ("point robot in space: one sphere at q (keyword radius, default 1.0)",
                lambda **kw: PointRobot(dim=3, **kw)),
    "panda": (
        "7-DOF Franka Emika Panda from Franka's modified-DH table, with hand and fingers (locked open "
        "at 0.04 m), 37 collision spheres; skipped self-collision pairs in robots/panda/panda.srdf",
        _urdf("panda", "panda.urdf", srdf="panda.srdf", end_link="panda_link8",
              locked_joints={"panda_finger_joint1": PANDA_FINGERS_OPEN}),
    ),
    "ur5": (
        "6-DOF Universal Robots UR5 from its DH parameters, no gripper (tool0 is the flange), "
        "41 collision spheres, its base plate checked exactly against the other links; skipped "
        "self-collision pairs in robots/ur5/ur5.srdf",
        _urdf("ur5", "ur5.urdf", srdf="ur5.srdf", exact_links=("base_link",)),
    ),
}


def available() -> dict[str, str]:
    """name -> one-line description of every robot :func:`load` knows."""
    return {name: desc for name, (desc, _) in _REGISTRY.items()}


def load(name: str, **kw) -> Robot:
    """Load a shipped robot by name; keyword arguments go to its constructor.

    Example:
        >>> load("point2d", radius=1.5).num_spheres
        1
    """
    entry = _REGISTRY.get(name)
    if entry is None:
        raise ValueError(f"unknown robot {name!r}; known robots: {', '.join(_REGISTRY)}")
    return entry[1](**kw)
