"""Reference scenes of SPEC §5, and MoveIt planning scenes read into posed primitives."""
from .moveit import PlanningScene, load_planning_scene, read_planning_scene
from .registry import Scene, available, load

__all__ = ["Scene", "available", "load", "PlanningScene", "read_planning_scene", "load_planning_scene"]
