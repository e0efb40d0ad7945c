"""Running what a problem file describes, and restoring a saved plan with its scene.

The workflow layer sits above the config layer (:mod:`torch_gvimp.problem_file`) and persistence
(:mod:`torch_gvimp.io`):

- :func:`solve` plans a :class:`~torch_gvimp.problem_file.PlanSetup`: GVI-MP with a strategy runs
  :func:`torch_gvimp.defaults.plan_with_defaults`, otherwise one batched ``solve``; a progress
  callback is given to a copy of the planner (the setup's planner is never changed);
- :func:`load_result` is :func:`torch_gvimp.io.load_result` that also rebuilds the scene of a
  result planned from a problem file (for pictures) through
  :func:`torch_gvimp.problem_file.from_spec`.
"""
from __future__ import annotations

import copy
import json
from dataclasses import replace

from . import defaults, io
from .problem_file import PlanSetup, from_spec

__all__ = ["solve", "load_result"]


def solve(setup: PlanSetup, callback=None):
    """Plan ``setup``: a :class:`~torch_gvimp.PlanResult` with the description in
    ``settings["spec"]``.

    GVI-MP with a strategy runs :func:`torch_gvimp.defaults.plan_with_defaults` (its ``report``
    is the :class:`~torch_gvimp.result.PlanReport`; ``mean`` has K rows per round that ran);
    otherwise one batched ``solve``. ``callback`` is the GVI planner's per-iteration callback
    (called in every planning round). The result's ``problem`` is the setup's problem (the one
    ``spec`` rebuilds), also after a polish on the GP-interpolated problem."""
    gen = setup.generator()
    init = setup.initial_means(gen)
    if setup.planner_type != "gvi":
        result = setup.planner.solve(setup.problem, init_mean=init)
    else:
        planner = setup.planner if callback is None else replace(setup.planner, callback=callback)
        if setup.strategy is None:
            result = planner.solve(setup.problem, init_mean=init)
        else:
            result = defaults.plan_with_defaults(setup.problem, seeds=setup.seeds, planner=planner, generator=gen,
                                        strategy=setup.strategy, init_mean=init)
            result.problem = setup.problem
    result.settings = dict(result.settings, spec=copy.deepcopy(setup.spec))
    return result


def _rebuild(spec, sdf, meta):
    """(problem, scene) of a result planned from a problem file, through its PlanSetup."""
    spec = json.loads(json.dumps(spec))
    if "urdf" in spec["robot"] and "spheres" not in spec["robot"] and meta.get("robot_spheres"):
        spec["robot"]["spheres"] = meta["robot_spheres"]     # the fitted spheres: no refit
    setup = from_spec(spec, sdf=sdf)
    return setup.problem, setup.scene


def load_result(path):
    """:func:`torch_gvimp.io.load_result`, with the scene (and the problem) of a result planned
    from a problem file rebuilt through :func:`torch_gvimp.problem_file.from_spec`."""
    return io.load_result(path, rebuild=_rebuild)
