"""Reference scenes of SPEC §5."""
from .registry import Scene, available, load

__all__ = ["Scene", "available", "load"]
