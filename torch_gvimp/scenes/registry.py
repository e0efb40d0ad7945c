"""The reference scenes of SPEC §5 as loadable scenes (built at load time, cached in memory).

A :class:`Scene` bundles the SDF, the obstacle boxes it was built from, the robot it is meant for,
the reference start/goal pairs and its reference Problem and GVIPlanner settings.

What a scene's settings are, in one place: they are the settings of its reference experiment
(SPEC §5, the paper's), specific to its geometry and its scale (σ_obs, ε, N, the schedule; the paper's
maps plan without GP interpolation and one_obstacle without a limit margin). ``make_problem`` and
``make_planner`` build exactly them. The CLI, problem files and
:func:`~torch_gvimp.defaults.plan_with_defaults` stack them on the robot kind's row of
:data:`torch_gvimp.defaults.KINDS` (:func:`torch_gvimp.defaults.layers`), where they win, except
for 3-D arms, whose tuned row wins over the scene.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field

import torch

__all__ = ["Scene", "load", "available"]


@dataclass
class Scene:
    """A reference scene.

    Attributes:
        name: scene name.
        sdf: the SDFGrid (float64, CPU).
        boxes: (centers (K, d), sizes (K, d)) float64 tensors of the axis-aligned obstacle boxes.
        robot: name for :func:`torch_gvimp.robots.load` and its keyword arguments.
        pairs: list of (start, goal) configurations.
        problem: suggested :class:`~torch_gvimp.Problem` keyword arguments.
        planner: suggested :class:`~torch_gvimp.GVIPlanner` keyword arguments.
        description: one line.
    """

    name: str
    sdf: object
    boxes: tuple
    robot: str
    robot_kwargs: dict
    pairs: list
    problem: dict
    planner: dict
    description: str
    notes: dict = field(default_factory=dict)

    def make_robot(self, **overrides):
        from ..robots import load as load_robot
        kw = dict(self.robot_kwargs)
        kw.update(overrides)
        return load_robot(self.robot, **kw)

    def make_problem(self, pair: int = 0, robot=None, dtype=torch.float64, **overrides):
        """Problem for reference pair ``pair`` with the suggested settings (``overrides`` win)."""
        from ..problem import Problem
        start, goal = self.pairs[pair]
        kw = dict(self.problem)
        kw.update(overrides)
        robot = self.make_robot() if robot is None else robot
        return Problem(robot, self.sdf, torch.tensor(start, dtype=dtype), torch.tensor(goal, dtype=dtype), **kw)

    def make_planner(self, **overrides):
        from ..gvi import GVIPlanner
        kw = dict(self.planner)
        kw.update(overrides)
        return GVIPlanner(**kw)


def _boxes(spec):
    c = torch.tensor([b[0] for b in spec], dtype=torch.float64)
    s = torch.tensor([b[1] for b in spec], dtype=torch.float64)
    return c, s


_MAP2D = dict(origin=(-20.0, -10.0), shape=(400, 300), cell_size=0.1)

_PAPER_2D_PLANNER = dict(temperature=10.0, high_temperature=100.0, low_temp_iterations=6, iterations=15,
                         step_size=0.45, backtracks=10, quadrature="gh6", init_precision=20.0)

_SPECS = {
    "multi_obstacle_entropy1": dict(
        boxes=[((12, 10), (5, 7)), ((-2.5, 10), (9, 7)), ((0, -5), (10, 5))], grid=_MAP2D,
        robot="point2d", robot_kwargs=dict(radius=1.5),
        pairs=[((-12.0, 0.0), (17.0, 14.0)), ((-15.0, -8.0), (17.0, 0.0))],
        problem=dict(n_states=15, total_time=2.5, qc=0.8, sigma_obs=0.004, epsilon=0.7, interpolation=0),
        planner=dict(_PAPER_2D_PLANNER, init_precision=10.0),
        description="paper §V-A map: 3 boxes, point robot r = 1.5 (convergence and re-planning study)"),
    "multi_obstacle_entropy2": dict(
        boxes=[((12, 0), (5, 10)), ((-12, 0), (7, 10)), ((-10, 13), (8, 5)), ((1, 0), (10, 5)), ((5, 12), (7, 8))],
        grid=_MAP2D, robot="point2d", robot_kwargs=dict(radius=1.5),
        pairs=[((7.0, -5.0), (-10.0, 16.0)), ((-7.0, -5.0), (8.0, 18.0)), ((-7.0, -5.0), (13.0, 10.0)),
               ((13.0, 14.0), (-13.0, 8.0))],
        problem=dict(n_states=15, total_time=2.5, qc=0.8, sigma_obs=0.0035, epsilon=0.7, interpolation=0),
        planner=dict(_PAPER_2D_PLANNER),
        description="paper §V-B cluttered map: 5 boxes, 4 long-distance start/goal pairs, point robot r = 1.5"),
    "narrow_gap": dict(
        boxes=[((-4, 5), (6, 15)), ((4, 5), (6, 15))], grid=_MAP2D, robot="point2d", robot_kwargs=dict(radius=1.5),
        pairs=[((-3.0, -7.0), (3.0, 18.0))],
        problem=dict(n_states=15, total_time=2.5, qc=0.8, sigma_obs=0.0055, epsilon=0.6, interpolation=0),
        planner=dict(_PAPER_2D_PLANNER),
        description="paper's go-through / go-around study: two tall boxes with a 2 m gap (GVI r = 1.5, GPMP2 r = 0.5)"),
    "multi_obstacle": dict(
        boxes=[((12, 10), (5, 7)), ((-7, 10), (10, 7)), ((0, -5), (10, 5))], grid=_MAP2D,
        robot="point2d", robot_kwargs=dict(radius=1.5),
        pairs=[((-15.0, -8.0), (17.0, 17.0))],
        problem=dict(n_states=15, total_time=2.5, qc=0.8, sigma_obs=0.0035, epsilon=0.7, interpolation=0),
        planner=dict(_PAPER_2D_PLANNER),
        description="GPMP2's 2-D data set map: 3 boxes, point robot r = 1.5"),
    "one_obstacle": dict(
        boxes=[((0.59, 0.89), (0.8, 0.6))], grid=dict(origin=(-1.0, -1.0), shape=(300, 300), cell_size=0.01),
        robot="planar_2link", robot_kwargs={},
        pairs=[((0.0, 0.0), (1.5707963267948966, 0.0))],
        problem=dict(n_states=50, total_time=8.0, qc=1.0, sigma_obs=0.01, epsilon=0.035, limit_margin=0.0),
        planner=dict(temperature=1.0, high_temperature=10.0, low_temp_iterations=10, iterations=20, step_size=0.45,
                     backtracks=10, quadrature="gh6", init_precision=20.0),
        description="2-link planar arm, one box (GPMP2's 2-D arm map)"),
    "wam_desk": dict(
        boxes=[((0.19, 0.69, -0.21), (1.40, 0.60, 0.05)),
               ((-0.46, 0.44, -0.61), (0.10, 0.10, 0.80)), ((0.84, 0.44, -0.61), (0.10, 0.10, 0.80)),
               ((-0.46, 0.94, -0.61), (0.10, 0.10, 0.80)), ((0.84, 0.94, -0.61), (0.10, 0.10, 0.80)),
               ((0.99, 0.39, -0.06), (0.60, 0.05, 1.90)), ((0.99, -0.61, -0.06), (0.60, 0.05, 1.90)),
               ((0.49, 0.39, -0.06), (0.40, 0.05, 1.90)),
               ((0.99, -0.11, 0.89), (0.60, 1.00, 0.05)), ((0.99, -0.11, 0.39), (0.60, 1.00, 0.05)),
               ((0.99, -0.11, -0.11), (0.60, 1.00, 0.05)), ((0.99, -0.11, -0.61), (0.60, 1.00, 0.05))],
        grid=dict(origin=(-1.5, -1.5, -1.5), shape=(300, 300, 300), cell_size=0.01),
        robot="wam", robot_kwargs={},
        pairs=[((-0.8, -1.70, 1.64, 1.29, 1.1, -0.106, 2.2), (-0.0, 0.94, 0.0, 1.6, 0.0, -0.919, 1.55))],
        problem=dict(n_states=25, total_time=4.0, qc=0.8, sigma_obs=2e-4, epsilon=0.15),
        planner=dict(temperature=10.0, high_temperature=100.0, low_temp_iterations=20, iterations=30, step_size=0.35,
                     backtracks=10, quadrature="sphere3", init_precision=20.0),
        description="Barrett WAM at a desk with a shelf (3-D, 300³ cells of 1 cm)"),
}


def available() -> dict:
    """Scene name → one-line description."""
    return {k: v["description"] for k, v in _SPECS.items()}


def cache_dir():
    """Folder of the on-disk SDF cache: $TORCH_GVIMP_CACHE, else ~/.cache/torch_gvimp."""
    import os
    from pathlib import Path
    return Path(os.environ.get("TORCH_GVIMP_CACHE", Path.home() / ".cache" / "torch_gvimp"))


def _grid_for(name, spec, centers, sizes):
    """Build the scene's SDF; grids of more than 1e6 nodes are cached on disk (keyed by a hash of
    the boxes and the grid layout, so an edited scene never reads a stale file)."""
    import hashlib
    import json
    import math
    from ..sdf import SDFGrid
    g = spec["grid"]
    if math.prod(g["shape"]) <= 1_000_000:
        return SDFGrid.from_boxes(centers, sizes, origin=g["origin"], shape=g["shape"], cell_size=g["cell_size"])
    key = hashlib.sha256(json.dumps([spec["boxes"], g], sort_keys=True, default=list).encode()).hexdigest()[:16]
    path = cache_dir() / f"{name}-{key}.npz"
    if path.exists():
        try:
            return SDFGrid.load(path)
        except (ValueError, OSError):
            pass                                    # unreadable cache: rebuild it
    sdf = SDFGrid.from_boxes(centers, sizes, origin=g["origin"], shape=g["shape"], cell_size=g["cell_size"])
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        sdf.save(path)
    except OSError:
        pass                                        # read-only home: stay in memory
    return sdf


@functools.lru_cache(maxsize=None)
def _build(name: str) -> Scene:
    spec = _SPECS[name]
    centers, sizes = _boxes(spec["boxes"])
    sdf = _grid_for(name, spec, centers, sizes)
    return Scene(name=name, sdf=sdf, boxes=(centers, sizes), robot=spec["robot"], robot_kwargs=dict(spec["robot_kwargs"]),
                 pairs=[tuple(map(list, p)) for p in spec["pairs"]], problem=dict(spec["problem"]),
                 planner=dict(spec["planner"]), description=spec["description"])


def load(name: str) -> Scene:
    """Load a reference scene by name (see :func:`available`).

    Example:
        >>> from torch_gvimp import scenes
        >>> s = scenes.load("multi_obstacle_entropy2")
        >>> s.sdf.shape, len(s.pairs)
        ((400, 300), 4)
    """
    if name not in _SPECS:
        raise ValueError(f"unknown scene {name!r}; known scenes: {', '.join(sorted(_SPECS))}")
    return _build(name)
