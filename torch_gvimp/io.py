"""Saving and restoring plan results: ``.npz`` arrays plus a ``.json`` summary, written atomically.

``save_result(result, "plan.npz")`` writes one NumPy archive holding

- ``mean`` (B, N, D), ``precision_diag`` (B, N, D, D), ``precision_lower`` (B, N−1, D, D),
  ``marginal_covariances`` (B, N, D, D), ``cov_lower`` (B, N−1, D, D) when known,
  ``converged`` (B,), ``costs.<part>`` (B,), ``history.<name>`` (K+1, B);
- ``start_state``, ``goal_state`` (B, D) of the problem, and its SDF (``sdf.values``,
  ``sdf.origin``, ``sdf.cell_size``) unless the scene is a shipped one (rebuilt by name), the grid
  is large (rebuilt from the stored scene description) or there is no grid (a grid-free
  ``PrimitiveSDF``: its primitives are stored in the description and rebuilt);
- ``meta``: a JSON text with the library version, iterations, temperature, wall time, the
  planner settings and the problem description (robot, scene, start, goal, Problem keyword
  arguments; ``settings["spec"]`` when the result came from a problem file), and the ranked
  solutions when given;

and, next to it (``plan.json``), a human-readable summary. Both files are written under a
temporary name in the destination folder and moved into place with ``os.replace``, so an
interrupted run never leaves a half-written result.

``load_result(path)`` restores a :class:`~torch_gvimp.PlanResult` whose ``problem`` is rebuilt from
the stored description, so ``collision_free``, ``clearance`` and ``sample`` work on it.

Example:
    >>> import os, tempfile, torch, torch_gvimp as tg
    >>> from torch_gvimp.io import save_result, load_result
    >>> sdf = tg.SDFGrid.from_boxes([[0.0, 0.0]], [[2.0, 2.0]], origin=(-5, -5), shape=(101, 101), cell_size=0.1)
    >>> p = tg.Problem(tg.PointRobot(dim=2, radius=0.5), sdf, start=[-4, 0.2], goal=[4, 0.0], sigma_obs=0.01, epsilon=0.3)
    >>> r = tg.GVIPlanner(iterations=3).solve(p)
    >>> path = os.path.join(tempfile.mkdtemp(), "plan.npz")
    >>> _ = save_result(r, path)
    >>> back = load_result(path)
    >>> bool(torch.equal(back.mean, r.mean)), bool(back.collision_free[0] == r.collision_free[0])
    (True, True)
"""
from __future__ import annotations

import json
import math
import os
import time
import warnings
from pathlib import Path

import numpy as np
import torch

from .files import atomic_path, atomic_write, package_version, plain
from .result import PlanReport, PlanResult

__all__ = ["save_result", "load_result", "read_meta", "write_summary", "summary_path", "atomic_write", "atomic_path", "describe_problem",
           "FORMAT_VERSION"]

#: 2: the plan report is its own entry (``meta["report"]``, :meth:`PlanReport.to_dict`) and
#: non-shipped scenes store their geometry; 1: the report's keys were loose in ``settings``.
FORMAT_VERSION = 2
#: grids with more nodes than this are not stored; they are rebuilt from the scene description
MAX_STORED_SDF_NODES = 4_000_000


_version = package_version


def summary_path(path) -> str:
    """The ``.json`` summary that goes with result ``path`` (same name, suffix ``.json``)."""
    p = Path(path)
    return str(p.with_suffix(".json") if p.suffix else p.with_name(p.name + ".json"))


def _np(t):
    return t.detach().cpu().numpy()


def _json_safe(obj, nonfinite=lambda x: None):
    """JSON-compatible copy (see :func:`torch_gvimp.files.plain`); non-finite floats become None."""
    return plain(obj, nonfinite=nonfinite)


def describe_problem(problem) -> dict:
    """A problem description (robot, scene, start, goal, Problem keyword arguments) derived from a
    Problem object, for results that did not come from a problem file. The scene is marked
    ``{"stored": true}``: its grid is saved with the result."""
    from .robots import PointRobot
    robot = problem.robot
    if isinstance(robot, PointRobot):
        r_spec = {"name": f"point{robot.dof}d", "radius": float(robot.radius)}
    elif hasattr(robot, "urdf_path"):
        r_spec = {"urdf": str(robot.urdf_path), "spheres": {k: v.tolist() for k, v in robot.spheres.items()},
                  "workspace_dim": int(robot.workspace_dim)}
        if getattr(robot, "mesh_dir", None) is not None:
            r_spec["mesh_dir"] = str(robot.mesh_dir)
    else:
        r_spec = {"unknown": repr(robot)}
    kw = {"n_states": problem.n_states, "total_time": problem.total_time, "qc": problem.qc,
          "sigma_obs": problem.sigma_obs, "epsilon": problem.epsilon, "boundary_cov": problem.boundary_cov,
          "goal_cov": problem.goal_cov, "interpolation": problem.interpolation}
    if getattr(problem, "epsilon_fade", 0.0):
        kw["epsilon_fade"] = problem.epsilon_fade
    if getattr(problem, "joint_limit_factor", None) is None and getattr(robot, "joint_limits", None) is not None:
        kw["joint_limits"] = None
    scene = {"stored": True}
    if not hasattr(problem.sdf, "values") and hasattr(problem.sdf, "primitives"):
        # a grid-free PrimitiveSDF: its primitives are the description (there are no grid values)
        from .sdf import scene as geometry
        scene = {"stored": True, "field": "exact",
                 "geometry": geometry.to_plain(geometry.primitive_obstacles(problem.sdf.primitives))}
    return {"robot": r_spec, "scene": scene, "start": _json_safe(problem.start_state[0]),
            "goal": _json_safe(problem.goal_state[0]), "problem": _json_safe(kw),
            "dtype": str(problem.dtype).replace("torch.", "")}


def _solutions_json(solutions):
    if solutions is None:
        return None
    return [s.to_dict() if hasattr(s, "to_dict") else dict(s) for s in solutions]


def _summary(result, spec, solutions, files, version) -> dict:
    problem = result.problem
    costs = {k: [float(x) for x in v.detach().cpu()] for k, v in result.costs.items()}
    report = result.report if result.report is not None and len(result.report.checks) == result.mean.shape[0] \
        else None
    if report is not None:                     # the plan a multi-stage plan (plan_with_defaults) hands out
        best = report.best_index
    else:
        best = int(torch.argmin(torch.nan_to_num(result.costs["total"].detach().cpu(), nan=math.inf)))
    out = {"torch_gvimp_version": version, "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
           "files": files, "batch": result.mean.shape[0], "n_states": result.mean.shape[1],
           "state_dim": result.mean.shape[2], "iterations": result.iterations, "wall_time_s": result.wall_time,
           "final_temperature": result.temperature, "best": best, "costs": costs,
           "converged": [bool(x) for x in result.converged.cpu()]}
    if report is not None:
        out["passed"] = report.passed
    if problem is not None:
        out["collision_free"] = [bool(x) for x in result.collision_free.cpu()]
        out["clearance"] = [float(x) for x in result.clearance.cpu()]
    out["solutions"] = _solutions_json(solutions)
    out["problem"] = spec
    out["settings"] = {k: v for k, v in result.settings.items() if k != "spec"}
    out["report"] = None if result.report is None else result.report.to_dict()
    return _json_safe(out)


def write_summary(result, path, *, solutions=None, spec: dict | None = None, result_path=None) -> str:
    """Write only the JSON summary of ``result`` to ``path`` (atomically)."""
    if spec is None:
        spec = result.settings.get("spec") if isinstance(result.settings, dict) else None
    files = {"result": None if result_path is None else os.path.abspath(os.fspath(result_path)),
             "summary": os.path.abspath(os.fspath(path))}
    text = json.dumps(_summary(result, spec, solutions, files, _version()), indent=2)
    atomic_write(path, lambda fh: fh.write(text.encode()))
    return os.fspath(path)


def save_result(result, path, *, solutions=None, summary: bool | str = True, spec: dict | None = None) -> dict:
    """Write ``result`` to ``path`` (``.npz``) and its summary (``.json``), atomically.

    Args:
        result: a PlanResult (GVI or GPMP2).
        path: destination ``.npz`` file (its folder must exist).
        solutions: optional ranked solutions (:func:`torch_gvimp.explore.rank`) to store.
        summary: True (default) writes :func:`summary_path` ``(path)``, a string writes there,
            False writes none.
        spec: problem description to store (default: ``result.settings["spec"]`` when present,
            else :func:`describe_problem` of ``result.problem``).
    Returns:
        dict ``{"result": path, "summary": json path or None}``.
    """
    problem = result.problem
    if spec is None:
        spec = result.settings.get("spec") if isinstance(result.settings, dict) else None
    if spec is None and problem is not None:
        spec = describe_problem(problem)
    version = _version()
    arrays = {
        "mean": _np(result.mean),
        "precision_diag": _np(result.precision.diag),
        "precision_lower": _np(result.precision.lower),
        "marginal_covariances": _np(result.marginal_covariances),
        "converged": _np(result.converged),
    }
    if result.cov_lower is not None:
        arrays["cov_lower"] = _np(result.cov_lower)
    for k, v in result.costs.items():
        arrays[f"costs.{k}"] = _np(torch.as_tensor(v))
    for k, v in result.history.items():
        arrays[f"history.{k}"] = _np(torch.as_tensor(v))
    stored_sdf = False
    if problem is not None:
        arrays["start_state"] = _np(problem.start_state)
        arrays["goal_state"] = _np(problem.goal_state)
        sdf = problem.sdf
        shipped = spec is not None and "name" in spec.get("scene", {})
        if not shipped and hasattr(sdf, "values") and sdf.values.numel() <= MAX_STORED_SDF_NODES:
            arrays["sdf.values"] = _np(sdf.values)
            arrays["sdf.origin"] = _np(sdf.origin)
            arrays["sdf.cell_size"] = np.float64(sdf.cell_size)
            stored_sdf = True
    json_path = None
    if summary:
        json_path = summary_path(path) if summary is True else os.fspath(summary)
    files = {"result": os.path.abspath(os.fspath(path)), "summary": None if json_path is None else os.path.abspath(json_path)}
    meta = {"format": FORMAT_VERSION, "torch_gvimp_version": version, "iterations": int(result.iterations),
            "temperature": result.temperature, "wall_time": result.wall_time,
            "settings": result.settings, "spec": spec, "stored_sdf": stored_sdf,
            "report": None if result.report is None else result.report.to_dict(),
            "cost_keys": list(result.costs), "history_keys": list(result.history),
            "dtype": str(result.mean.dtype).replace("torch.", ""), "solutions": _solutions_json(solutions),
            "has_problem": problem is not None,
            "robot_spheres": ({k: np.asarray(v).tolist() for k, v in problem.robot.spheres.items()}
                              if problem is not None and isinstance(getattr(problem.robot, "spheres", None), dict) else None)}
    arrays["meta"] = np.array(json.dumps(_json_meta(meta)))
    atomic_write(path, lambda fh: np.savez_compressed(fh, **arrays))
    if json_path is not None:
        write_summary(result, json_path, solutions=solutions, spec=spec, result_path=path)
    return files


def _json_meta(meta):
    """meta must round-trip exactly: floats as JSON numbers (repr is exact), non-finite ones tagged."""
    return _json_safe(meta, nonfinite=lambda x: {"__float__": repr(x)})


def _unjson(o):
    if isinstance(o, dict):
        if set(o) == {"__float__"}:
            return float(o["__float__"])
        return {k: _unjson(v) for k, v in o.items()}
    if isinstance(o, list):
        return [_unjson(v) for v in o]
    return o


def _open(path):
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no result file at {path}; check the path (results are written by "
                                "`torch-gvimp plan ... --out result.npz` or torch_gvimp.io.save_result)")
    try:
        data = np.load(path, allow_pickle=False)
    except Exception as err:
        raise ValueError(f"{path} is not a readable .npz result ({type(err).__name__}: {err}); "
                         "give a file written by save_result / `torch-gvimp plan --out`") from None
    if "meta" not in data.files or "mean" not in data.files:
        data.close()
        raise ValueError(f"{path} is an .npz file but not a torch_gvimp result (no 'meta'/'mean' arrays); "
                         "give a file written by save_result / `torch-gvimp plan --out`")
    return data


def _report(meta) -> PlanReport | None:
    """The stored plan report: ``meta["report"]`` (format 2), or the same keys in ``settings``
    (results of format 1, written before reports existed)."""
    if int(meta.get("format", 1)) > FORMAT_VERSION:
        raise ValueError(f"result format {meta['format']} is newer than this torch_gvimp reads ({FORMAT_VERSION}); "
                         "upgrade torch_gvimp")
    stored = meta.get("report")
    return PlanReport.from_dict(stored if stored is not None else meta.get("settings"))


def read_meta(path) -> dict:
    """The stored metadata of a result file: version, settings, problem description (``spec``),
    solutions, iterations, ... (without loading the arrays)."""
    with _open(path) as data:
        return _unjson(json.loads(str(data["meta"])))


def _robot_from_spec(r_spec):
    """The robot of a stored description, from its constructor arguments."""
    from .robots import URDFRobot, load
    kw = {k: v for k, v in r_spec.items() if k not in ("name", "urdf")}
    if "name" in r_spec:
        return load(r_spec["name"], **kw)
    if "urdf" in r_spec:
        return URDFRobot(r_spec["urdf"], **kw)
    raise ValueError(f"the stored robot {r_spec!r} names neither a shipped robot nor a URDF")


def _scene_from_spec(s_spec, sdf):
    """The scene of a stored description (:class:`~torch_gvimp.sdf.scene.SceneData`): a shipped
    scene by name, an SDF file, or the stored geometry of primitives (:mod:`torch_gvimp.sdf.scene`),
    its grid rebuilt unless ``sdf`` (the stored grid) is given."""
    from .sdf import SDFGrid
    from .sdf import scene as geometry
    if "name" in s_spec:
        from .scenes import load
        s = load(s_spec["name"])
        return geometry.SceneData(s.sdf, {"name": s.name}, geometry.box_obstacles(*s.boxes), s.name, s.description)
    if "sdf" in s_spec and sdf is None:
        sdf = SDFGrid.load(s_spec["sdf"])
    geo = []
    if "geometry" in s_spec:
        try:                                  # geometry for pictures; a moved mesh just is not drawn
            geo = geometry.from_plain(s_spec["geometry"])
        except (ValueError, OSError):
            geo = []
        g = s_spec["primitives"]
        if g.get("field") == "exact":         # a grid-free scene: its exact field, from the geometry
            sdf = geometry.primitive_field(geometry.from_plain(s_spec["geometry"]))
            return geometry.SceneData(sdf, s_spec, geo, "stored scene", "scene stored with the result", field="exact")
        if sdf is None:
            sdf = geometry.build(geo, g["origin"], g["shape"], g["cell_size"])
    if sdf is None:
        raise ValueError("the result stores neither its SDF nor a scene description it can be rebuilt from")
    return geometry.SceneData(sdf, s_spec, geo, "stored scene", "scene stored with the result")


def _rebuild_problem(spec, data, dtype, meta, rebuild):
    from .problem import Problem
    from .sdf import SDFGrid
    sdf = None
    if meta.get("stored_sdf"):
        sdf = SDFGrid(torch.from_numpy(data["sdf.values"]), data["sdf.origin"], float(data["sdf.cell_size"]))
    start = torch.from_numpy(data["start_state"])
    goal = torch.from_numpy(data["goal_state"])
    scene = None
    if rebuild is not None and "planner" in spec:        # from a problem file: rebuild its setup
        problem, scene = rebuild(spec, sdf, meta)
        robot, sdf = problem.robot, problem.sdf
    else:
        r_spec = dict(spec["robot"])
        if "urdf" in r_spec and "spheres" not in r_spec and meta.get("robot_spheres"):
            r_spec["spheres"] = meta["robot_spheres"]       # the fitted spheres: no refit
        robot = _robot_from_spec(r_spec)
        if spec.get("scene", {}).get("stored"):       # described by describe_problem: the grid is stored
            if sdf is None and spec["scene"].get("field") == "exact":     # ... or the exact primitives
                from .sdf import scene as geometry
                sdf = geometry.primitive_field(geometry.from_plain(spec["scene"]["geometry"]))
            if sdf is None:
                raise ValueError("the result stores neither its SDF nor a scene description")
        else:
            scene = _scene_from_spec(spec["scene"], sdf)
            sdf = scene.sdf
    kw = dict(spec.get("problem", {}))
    problem = Problem(robot, sdf, start.to(dtype), goal.to(dtype), dtype=dtype, warn_collisions=False, **kw)
    return problem, scene


def load_result(path, *, rebuild=None):
    """Restore a result written by :func:`save_result`: a :class:`~torch_gvimp.PlanResult`.

    ``rebuild(spec, sdf, meta) → (problem, scene)`` rebuilds a result planned from a problem file
    with its scene (:func:`torch_gvimp.workflow.load_result` passes the problem-file layer's);
    without it the problem is rebuilt from the stored constructor arguments (robot, SDF or scene
    geometry, Problem settings) and ``scene`` is None.

    Every stored array comes back with its dtype (on the CPU); ``settings`` holds what was saved
    (with ``settings["spec"]``, the problem description, when there was one) and the result's
    ``problem`` is rebuilt from the stored description (robot from its name or URDF, SDF from the
    stored grid or the scene description), so ``collision_free`` and ``sample`` work. When the
    problem cannot be rebuilt (e.g. the URDF has moved), a warning says why and ``problem`` is None.

    Attributes added to the returned object: ``meta`` (see :func:`read_meta`) and ``scene`` (the
    :class:`~torch_gvimp.problem_file.SceneData` when it was rebuilt, for pictures), ``solutions``
    (the stored ranking as dicts, or None).

    Raises:
        FileNotFoundError: no file at ``path``. ValueError: not a torch_gvimp result.
    """
    from .linalg import BlockTridiag
    with _open(path) as data:
        meta = _unjson(json.loads(str(data["meta"])))
        arrays = {k: data[k] for k in data.files}
        t = {k: torch.from_numpy(np.array(v)) for k, v in arrays.items() if k != "meta"}
        dtype = t["mean"].dtype
        problem, scene = None, None
        spec = meta.get("spec")
        if meta.get("has_problem", True) and spec is not None:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    problem, scene = _rebuild_problem(spec, data, dtype, meta, rebuild)
            except (ValueError, FileNotFoundError, KeyError, TypeError) as err:
                warnings.warn(f"{path}: could not rebuild the problem ({err}); the result has problem=None, so "
                              "collision_free and clearance are unavailable", UserWarning, stacklevel=2)
    costs = {k: t[f"costs.{k}"] for k in meta["cost_keys"]}
    history = {k: t[f"history.{k}"] for k in meta["history_keys"]}
    result = PlanResult(mean=t["mean"], precision=BlockTridiag(t["precision_diag"], t["precision_lower"]),
                        marginal_covariances=t["marginal_covariances"], costs=costs, history=history,
                        converged=t["converged"], iterations=int(meta["iterations"]), problem=problem,
                        temperature=meta["temperature"], wall_time=meta["wall_time"], settings=meta["settings"],
                        cov_lower=t.get("cov_lower"), report=_report(meta))
    result.meta = meta
    result.scene = scene
    result.solutions = meta.get("solutions")
    return result
