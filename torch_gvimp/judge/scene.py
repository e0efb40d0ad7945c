"""Scene obstacles as plain data: boxes, cylinders and spheres with poses.

The judge keeps its own description of a scene so that it shares nothing with the planner's
SDF code: an :class:`Obstacle` is a kind, its dimensions and a pose (position and unit quaternion
in MoveIt's (x, y, z, w) order). ``to_dict``/``from_dict`` give the JSON form the benchmark saves;
a planner reads the same dicts with its own code.

Conventions (those of URDF and MoveIt):

- ``box``: ``size`` (3,) full edge lengths, centred on the pose;
- ``cylinder``: ``radius``, ``length``, axis along the pose's z, centred on the pose;
- ``sphere``: ``radius``, centred on the pose.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Obstacle", "box", "cylinder", "sphere", "quat_from_yaw", "quat_to_matrix", "quat_multiply",
           "yaw_about"]

_KINDS = ("box", "cylinder", "sphere")


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrix (3, 3) of the unit quaternion q = (x, y, z, w); q is normalised first."""
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def quat_from_yaw(yaw: float) -> tuple:
    """(x, y, z, w) of a rotation by ``yaw`` rad about z."""
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def quat_multiply(a, b) -> tuple:
    """Hamilton product a ⊗ b of (x, y, z, w) quaternions (rotation b first, then a)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


@dataclass(frozen=True)
class Obstacle:
    """One collision object of a scene.

    Attributes:
        kind: "box", "cylinder" or "sphere".
        dims: box: (sx, sy, sz) full sizes; cylinder: (radius, length); sphere: (radius,).
        position: (3,) centre in the world (robot base) frame.
        quaternion: (x, y, z, w) orientation.
        name: a label (e.g. "table_top", "target"); not used by the checks.
    """

    kind: str
    dims: tuple
    position: tuple = (0.0, 0.0, 0.0)
    quaternion: tuple = (0.0, 0.0, 0.0, 1.0)
    name: str = ""

    def __post_init__(self):
        if self.kind not in _KINDS:
            raise ValueError(f"obstacle kind must be one of {_KINDS}, got {self.kind!r}")
        need = {"box": 3, "cylinder": 2, "sphere": 1}[self.kind]
        dims = tuple(float(d) for d in self.dims)
        if len(dims) != need or not all(d > 0 and math.isfinite(d) for d in dims):
            raise ValueError(f"a {self.kind} needs {need} positive finite dims "
                             f"({'size x, y, z' if need == 3 else 'radius, length' if need == 2 else 'radius'}), "
                             f"got {self.dims!r}")
        pos = tuple(float(p) for p in self.position)
        quat = tuple(float(v) for v in self.quaternion)
        if len(pos) != 3 or len(quat) != 4:
            raise ValueError(f"position must have 3 and quaternion 4 entries (x, y, z, w), got {self.position!r}, "
                             f"{self.quaternion!r}")
        norm = math.sqrt(sum(v * v for v in quat))
        if not norm > 1e-9:
            raise ValueError(f"quaternion must be nonzero, got {self.quaternion!r}")
        object.__setattr__(self, "dims", dims)
        object.__setattr__(self, "position", pos)
        object.__setattr__(self, "quaternion", tuple(v / norm for v in quat))

    @property
    def rotation(self) -> np.ndarray:
        """(3, 3) rotation matrix of the pose."""
        return quat_to_matrix(self.quaternion)

    @property
    def bounding_radius(self) -> float:
        """Radius of a sphere about ``position`` that contains the obstacle."""
        if self.kind == "box":
            return 0.5 * float(np.linalg.norm(self.dims))
        if self.kind == "cylinder":
            return math.hypot(self.dims[0], self.dims[1] / 2)
        return self.dims[0]

    def to_dict(self) -> dict:
        """JSON form: ``{"name", "type", <dims>, "position", "quaternion"}``."""
        out = {"name": self.name, "type": self.kind}
        if self.kind == "box":
            out["size"] = list(self.dims)
        elif self.kind == "cylinder":
            out["radius"], out["length"] = self.dims
        else:
            out["radius"] = self.dims[0]
        out["position"], out["quaternion"] = list(self.position), list(self.quaternion)
        return out

    @classmethod
    def from_dict(cls, d: dict) -> "Obstacle":
        """Inverse of :meth:`to_dict`."""
        kind = d.get("type")
        dims = {"box": lambda: d["size"], "cylinder": lambda: (d["radius"], d["length"]),
                "sphere": lambda: (d["radius"],)}.get(kind)
        if dims is None:
            raise ValueError(f"obstacle type must be one of {_KINDS}, got {kind!r} in {d!r}")
        return cls(kind, tuple(dims()), tuple(d.get("position", (0, 0, 0))),
                   tuple(d.get("quaternion", (0, 0, 0, 1))), d.get("name", ""))

    def moved(self, rotation_quat=(0.0, 0.0, 0.0, 1.0), translation=(0.0, 0.0, 0.0), about=(0.0, 0.0, 0.0)):
        """The obstacle after x ↦ R (x − about) + about + translation (R of ``rotation_quat``)."""
        R = quat_to_matrix(rotation_quat)
        about = np.asarray(about, dtype=np.float64)
        p = R @ (np.asarray(self.position) - about) + about + np.asarray(translation, dtype=np.float64)
        return Obstacle(self.kind, self.dims, tuple(p), quat_multiply(rotation_quat, self.quaternion), self.name)


def yaw_about(obstacles, yaw: float, about, translation=(0.0, 0.0, 0.0)) -> list:
    """Every obstacle rotated by ``yaw`` about the vertical axis through ``about``, then translated."""
    q = quat_from_yaw(yaw)
    return [o.moved(q, translation, about) for o in obstacles]


def box(size, position, yaw: float = 0.0, name: str = "") -> Obstacle:
    """A box of full sizes ``size`` (3,) at ``position``, turned by ``yaw`` about z."""
    return Obstacle("box", tuple(size), tuple(position), quat_from_yaw(yaw), name)


def cylinder(radius: float, length: float, position, quaternion=(0.0, 0.0, 0.0, 1.0), name: str = "") -> Obstacle:
    """A cylinder (axis along its pose's z) of ``radius`` and ``length`` centred at ``position``."""
    return Obstacle("cylinder", (radius, length), tuple(position), tuple(quaternion), name)


def sphere(radius: float, position, name: str = "") -> Obstacle:
    """A sphere of ``radius`` at ``position``."""
    return Obstacle("sphere", (radius,), tuple(position), (0.0, 0.0, 0.0, 1.0), name)
