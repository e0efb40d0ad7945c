"""Problem files: a YAML description of robot, scene, start, goal and settings → Problem + planner.

The format is documented in ``docs/problem-format.md``. In short::

    robot: point2d                 # a shipped robot, a URDF path, or a mapping (name:/urdf: + options)
    scene: narrow_gap              # a shipped scene, a scene .yaml, an SDF .npz, a mesh, or a mapping
    start: [-3, -7]
    goal: [3, 18]
    problem: {n_states: 15, total_time: 2.5, sigma_obs: 0.0055, epsilon: 0.6}
    planner: {type: gvi, iterations: 15, temperature: 10, high_temperature: 100}
    seeds: 8
    strategy: plain                # or a mapping of defaults.Strategy fields; default: the defaults

Settings are layered, later layers win: library defaults < defaults for the robot kind (planar
arms) < a shipped scene's suggested settings < the problem file < ``overrides`` (the command-line
flags); for URDF arms in 3-D the tuned defaults of :mod:`torch_gvimp.defaults` win over a shipped
scene's suggestions (library < scene < arm defaults < file < overrides). Every value is checked
before anything is built; a bad one raises a ValueError (FileNotFoundError for a missing file)
whose one-line message names the setting, where it came from and how to fix it.

A GVI-MP plan runs :func:`torch_gvimp.defaults.plan_with_defaults` (K seeds, the planner's own
dense check, polish, restarts, MAP rescue, selection of the lowest V that passes the check) unless
``strategy: plain`` asks for the single batched ``GVIPlanner.solve``. Without ``seeds:``, URDF
arms plan :func:`torch_gvimp.defaults.default_seeds` seeds (4) under the default strategy; point
robots, ``strategy: plain`` and GPMP2 plan 1.

Example:
    >>> from torch_gvimp import problem_file
    >>> setup = problem_file.load(None, {"scene": "narrow_gap", "planner.iterations": 3})
    >>> setup.problem.n_states, setup.planner.iterations, setup.spec["robot"]
    (15, 3, {'name': 'point2d', 'radius': 1.5})
"""
from __future__ import annotations

import copy
import difflib
import math
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import yaml

__all__ = ["PlanSetup", "SceneData", "load", "read", "from_spec", "build_robot", "build_scene",
           "MESH_SUFFIXES", "TOP_KEYS", "PROBLEM_KEYS", "GVI_KEYS", "GPMP2_KEYS", "STRATEGY_KEYS"]

MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".glb", ".gltf", ".dae")
SCENE_SUFFIXES = (".yaml", ".yml")
TOP_KEYS = ("robot", "scene", "start", "goal", "pair", "problem", "planner", "seeds", "seed", "threshold",
            "strategy", "dtype", "device")
MAX_GRID_NODES = 64_000_000
#: called with a one-line note before slow steps (sphere fitting, large grids); the CLI prints it
on_note = None
MAX_STATES = 10_000
MAX_SEEDS = 4_096
MAX_ITERATIONS = 1_000_000


# ---------------------------------------------------------------------------------------------
# value checks: each returns the coerced value or raises ValueError(label: what is wrong: fix)
# ---------------------------------------------------------------------------------------------

def _fail(label, text):
    raise ValueError(f"{label}: {text}" if label else text)


def _number(v, label, what="a number"):
    if isinstance(v, bool) or v is None:
        _fail(label, f"expected {what}, got {v!r}")
    if isinstance(v, str):
        try:
            v = float(v.strip())
        except ValueError:
            _fail(label, f"expected {what}, got the text {v!r}")
    if not isinstance(v, (int, float, np.integer, np.floating)):
        _fail(label, f"expected {what}, got {type(v).__name__} {v!r}")
    v = float(v)
    if not math.isfinite(v):
        _fail(label, f"is {v} (NaN or inf); give a finite number")
    return v


def _integer(v, label, lo=None, hint=""):
    x = _number(v, label, "an integer")
    if x != int(x):
        _fail(label, f"must be an integer, got {v!r}{hint}")
    x = int(x)
    if lo is not None and x < lo:
        _fail(label, f"must be an integer >= {lo}, got {x}{hint}")
    return x


def _positive(v, label, hint=""):
    x = _number(v, label)
    if x <= 0:
        _fail(label, f"must be > 0, got {_fmt(x)}{hint}")
    return x


def _nonneg(v, label, hint=""):
    x = _number(v, label)
    if x < 0:
        _fail(label, f"must be >= 0, got {_fmt(x)}{hint}")
    return x


def _vector(v, label, length=None, what="numbers"):
    if isinstance(v, (str, bytes)) or not isinstance(v, (list, tuple, np.ndarray)):
        if isinstance(v, str) and "," in v:
            v = [t for t in v.strip().strip("[]").split(",") if t.strip()]
        else:
            _fail(label, f"expected a list of {what} like [1.0, 2.0], got {v!r}")
    out = []
    for i, x in enumerate(v):
        if isinstance(x, (list, tuple, dict)):
            _fail(label, f"expected a flat list of {what}, entry {i} is {x!r}")
        out.append(_number(x, f"{label}[{i}]"))
    if length is not None and len(out) != length:
        _fail(label, f"expected {length} {what}, got {len(out)}: {out}")
    return out


def _at_most(x, hi, label):
    if x > hi:
        _fail(label, f"must be at most {hi:,}, got {x:,}; that is more than this planner is meant for")
    return x


def _note(text):
    if on_note is not None:
        on_note(text)


def _fmt(x):
    return f"{x:g}" if isinstance(x, float) else repr(x)


def _suggest(word, options):
    close = difflib.get_close_matches(str(word), list(options), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _check_keys(mapping, known, label, what):
    for k in mapping:
        if k not in known:
            _fail(label, f"unknown {what} {k!r}{_suggest(k, known)}; known: {', '.join(known)}")


# checker, hint: one per setting, so that a file and a flag get the same message
PROBLEM_KEYS = {
    "n_states": (lambda v, l: _at_most(_integer(v, l, 3, " (start, goal and at least one interior state); e.g. n_states: 15"),
                                       MAX_STATES, l), None),
    "total_time": (_positive, "; the trajectory duration in seconds, e.g. total_time: 2.5"),
    "qc": (_positive, "; qc scales the GP prior's noise Qc = qc·I, e.g. qc: 0.8"),
    "sigma_obs": (_positive, "; sigma_obs is the obstacle factor's variance σ_obs, e.g. sigma_obs: 0.0035"),
    "epsilon": (_nonneg, "; epsilon is the safety distance ε of the hinge (workspace units), e.g. epsilon: 0.1"),
    "boundary_cov": (_positive, "; the start/goal covariance scale, e.g. boundary_cov: 1.0e-4"),
    "goal_cov": (_positive, "; the goal covariance scale, e.g. goal_cov: 1.0e-4"),
    "interpolation": (lambda v, l: _integer(v, l, 0, "; GP-interpolated collision states per segment, e.g. interpolation: 2"), None),
    "limit_margin": (_nonneg, "; margin inside the joint limits, e.g. limit_margin: 0.0"),
    "limit_sigma": (_positive, "; σ of the joint-limit factor, e.g. limit_sigma: 1.0e-4"),
    "velocity_limit": (None, None),
    "velocity_sigma": (_positive, "; σ of the velocity-limit factor, e.g. velocity_sigma: 1.0e-3"),
    "joint_limits": (None, None),
    "self_collision": (None, None),
    "sigma_self": (_positive, "; sigma_self is the self-collision factor's variance σ_self, e.g. sigma_self: 2.0e-4"),
    "epsilon_self": (_nonneg, "; epsilon_self is the self-collision safety distance ε_self (m), e.g. epsilon_self: 0.03"),
}

GVI_KEYS = {
    "temperature": (_positive, "; the temperature T of the first phase, e.g. temperature: 10"),
    "high_temperature": (None, None),
    "low_temp_iterations": (lambda v, l: _integer(v, l, 0, "; iterations at the low temperature, e.g. low_temp_iterations: 6"), None),
    "iterations": (lambda v, l: _at_most(_integer(v, l, 0, "; total iterations, e.g. iterations: 15"), MAX_ITERATIONS, l), None),
    "step_size": (None, None),
    "backtracks": (lambda v, l: _integer(v, l, 1, "; step sizes tried per iteration, e.g. backtracks: 10"), None),
    "quadrature": (None, None),
    "init_precision": (_positive, "; Λ₀ = init_precision·I, e.g. init_precision: 20"),
    "hessian": (None, None),
    "tol": (_nonneg, "; convergence tolerance, e.g. tol: 1.0e-10"),
    "seed_std": (_nonneg, "; scale of the GP-bridge perturbations, e.g. seed_std: 1.0"),
}

GPMP2_KEYS = {
    "iterations": (lambda v, l: _at_most(_integer(v, l, 0, "; Levenberg–Marquardt iterations, e.g. iterations: 50"),
                                         MAX_ITERATIONS, l), None),
    "damping": (_positive, "; initial Levenberg–Marquardt damping λ, e.g. damping: 0.01"),
    "damping_up": (_positive, "; λ factor after a rejected step, e.g. damping_up: 10"),
    "damping_down": (_positive, "; λ divisor after an accepted step, e.g. damping_down: 10"),
    "min_damping": (_positive, "; lower bound on λ, e.g. min_damping: 1.0e-9"),
    "max_damping": (_positive, "; upper bound on λ, e.g. max_damping: 1.0e8"),
    "tol": (_nonneg, "; relative cost decrease that stops an element, e.g. tol: 1.0e-8"),
}


def _choice(options, hint):
    def check(v, label):
        text = str(v).strip().lower() if isinstance(v, str) else v
        if text not in options:
            _fail(label, f"must be {' or '.join(repr(o) for o in options)}, got {v!r}{hint}")
        return text
    return check


def _flag(v, label):
    if isinstance(v, bool):
        return v
    if isinstance(v, str) and v.strip().lower() in ("true", "yes", "on", "false", "no", "off"):
        return v.strip().lower() in ("true", "yes", "on")
    _fail(label, f"expected true or false, got {v!r}")


def _count(what, example, hi=MAX_ITERATIONS):
    return lambda v, l: _at_most(_integer(v, l, 0, f"; {what}, e.g. {example}"), hi, l)


# the fields of torch_gvimp.defaults.Strategy a problem file may set under strategy: (seeds is the
# top-level seeds: key); a field missing here (added to Strategy later) is passed on unchecked
STRATEGY_KEYS = {
    "init": _choice(("mixed", "bridge"), "; mixed (line, GP-bridge and via-point seeds) or bridge (line and GP-bridge seeds)"),
    "seed_std": lambda v, l: _nonneg(v, l, "; scale of the GP-bridge perturbations, e.g. seed_std: 1.0"),
    "check_points": _count("GP-interpolated states per segment of the own check", "check_points: 10", 1000),
    "check_margin": lambda v, l: _nonneg(v, l, "; clearance the own check asks for, in SDF cells, e.g. check_margin: 0.25"),
    "limit_tol": lambda v, l: _nonneg(v, l, "; joint-limit violation (rad) the own check tolerates, e.g. limit_tol: 0.001"),
    "polish_iterations": _count("steps of the polish (0: none)", "polish_iterations: 6"),
    "polish_interpolation": _count("GP-interpolated collision states per segment while polishing", "polish_interpolation: 3", 1000),
    "restarts": _count("further rounds of fresh seeds while none passes (0: none)", "restarts: 3", 1000),
    "map_rescue": _flag,
    "map_temperature": lambda v, l: _positive(v, l, "; temperature of the MAP-initialised GVI steps, e.g. map_temperature: 1.0"),
    "map_iterations": _count("GVI steps of the MAP rescue", "map_iterations: 10"),
    "select": _choice(("checked", "total"), "; checked (lowest V among plans passing the own check) or total (lowest V)"),
    "keep_inside_limits": _flag,
}
STRATEGY_NAMES = ("defaults", "plain")


def _strategy_fields():
    from dataclasses import fields

    from .defaults import Strategy
    return [f.name for f in fields(Strategy) if f.name != "seeds"]


def _parse_strategy(value, label, robot):
    """A strategy entry → None (``plain``: one batched solve) or a :class:`~torch_gvimp.defaults.Strategy`
    (``defaults``, or a mapping of Strategy fields over the robot's :func:`~torch_gvimp.defaults.strategy_defaults`)."""
    from dataclasses import replace

    from . import defaults
    base = defaults.strategy_defaults(robot)
    if value is None:
        return base
    if isinstance(value, str):
        text = value.strip().lower()
        if text == "plain":
            return None
        if text in ("defaults", "default"):
            return base
        _fail(label, f"unknown strategy {value!r}{_suggest(text, STRATEGY_NAMES)}; use plain (one batched solve), "
                     "defaults (torch_gvimp.defaults.plan_with_defaults) or a mapping of its fields, e.g. "
                     "strategy: {restarts: 0}")
    if not isinstance(value, dict):
        _fail(label, f"expected plain, defaults or a mapping of strategy fields (e.g. {{restarts: 0, "
                     f"polish_iterations: 0}}), got {value!r}")
    known = _strategy_fields()
    kw = {}
    for k, v in value.items():
        where = f"{label}.{k}"
        if k == "seeds":
            _fail(where, "the number of seeds is the top-level seeds: key (--seeds); move it there")
        if k not in known:
            _fail(label, f"unknown strategy field {k!r}{_suggest(k, known)}; known: {', '.join(known)}")
        check = STRATEGY_KEYS.get(k)
        kw[k] = check(v, where) if check is not None else v
    return replace(base, **kw)


def _check_setting(table, key, value, label):
    checker, hint = table[key]
    if key == "high_temperature":
        if value is None or (isinstance(value, str) and value.strip().lower() in ("none", "null")):
            return None
        return _positive(value, label, "; the temperature of the re-planning phase (or null to stay at temperature), e.g. high_temperature: 100")
    if key == "step_size":
        x = _number(value, label)
        if not 0 < x <= 1:
            _fail(label, f"must be in (0, 1], got {_fmt(x)}; backtracking tries step_size, step_size², ..., e.g. step_size: 0.45")
        return x
    if key == "quadrature":
        from .quadrature import as_rule
        try:
            as_rule(str(value))
        except ValueError:
            _fail(label, f"unknown quadrature rule {value!r}; use gh<degree> (e.g. gh6), sparse<level> (e.g. sparse2) or sphere3")
        return str(value).strip().lower()
    if key == "hessian":
        if value not in ("psd", "stein"):
            _fail(label, f"must be 'psd' (the default, robust) or 'stein' (the paper's plain quadrature Hessian), got {value!r}")
        return value
    if key == "velocity_limit":
        if value is None:
            return None
        if isinstance(value, (list, tuple)):
            vals = _vector(value, label)
            if any(x <= 0 for x in vals):
                _fail(label, f"every entry must be > 0, got {vals}; a max |q̇| per joint")
            return vals
        return _positive(value, label, "; a max |q̇| per joint, e.g. velocity_limit: 2.0")
    if key == "joint_limits":
        if value in (None, False, "none", "null"):
            return None
        if value == "auto":
            return "auto"
        if isinstance(value, (list, tuple)) and len(value) == 2:
            return [_vector(value[0], f"{label}[0]"), _vector(value[1], f"{label}[1]")]
        _fail(label, f"must be 'auto', null or [[lower...], [upper...]], got {value!r}")
    if hint is None:
        return checker(value, label)
    return checker(value, label, hint)


def _check_finite_tree(obj, label, root=True):
    """NaN or inf anywhere in a parsed YAML tree: ValueError naming the path (``file: a.b[2]``)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            _check_finite_tree(v, f"{label}: {k}" if root else f"{label}.{k}", False)
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            _check_finite_tree(v, f"{label}[{i}]", False)
    elif isinstance(obj, float) and not math.isfinite(obj):
        _fail(label, f"is {obj} (NaN or inf); every number in a problem file must be finite")
    elif isinstance(obj, str) and obj.strip().lower() in ("nan", "+nan", "-nan", "inf", "+inf", "-inf", "infinity", "-infinity"):
        _fail(label, f"is {obj!r} (NaN or inf); every number in a problem file must be finite")


# ---------------------------------------------------------------------------------------------
# robots
# ---------------------------------------------------------------------------------------------

URDF_OPTIONS = ("spheres", "mesh_dir", "base_link", "end_link", "workspace_dim", "fit_tolerance", "max_spheres_per_link")


def _resolve(path, base_dir):
    p = Path(os.path.expanduser(str(path)))
    return str((Path(base_dir) / p).resolve() if not p.is_absolute() else p.resolve())


def _looks_like_path(text: str) -> bool:
    return os.sep in text or "/" in text or Path(text).suffix != ""


def robot_spec(value, base_dir, label) -> dict:
    """Normalise a robot entry (name, URDF path or mapping) to ``{"name": ...}`` or ``{"urdf": abs}``
    plus options; relative paths are taken from base_dir."""
    from .robots import available
    known = list(available())
    if isinstance(value, str):
        text = value.strip()
        if text in known:
            return {"name": text}
        if text.lower().endswith((".urdf", ".xml")) or _looks_like_path(text) or os.path.exists(os.path.join(base_dir, text)):
            return {"urdf": _resolve(text, base_dir)}
        _fail(label, f"unknown robot {text!r}{_suggest(text, known)}; known robots: {', '.join(known)}; "
                     "or give the path to a URDF file (e.g. robot: arm.urdf)")
    if not isinstance(value, dict):
        _fail(label, f"expected a robot name, a URDF path or a mapping (name: ... or urdf: ...), got {value!r}")
    spec = dict(value)
    if ("name" in spec) == ("urdf" in spec):
        _fail(label, "a robot mapping needs exactly one of name: (a shipped robot) or urdf: (a URDF file)")
    if "name" in spec:
        name = spec["name"]
        if name not in known:
            _fail(f"{label}.name", f"unknown robot {name!r}{_suggest(name, known)}; known robots: {', '.join(known)}")
        for k in ("spheres", "mesh_dir"):
            if isinstance(spec.get(k), str):
                spec[k] = _resolve(spec[k], base_dir)
        return spec
    if not isinstance(spec["urdf"], str):
        _fail(f"{label}.urdf", f"expected the path of a URDF file, got {spec['urdf']!r}")
    _check_keys({k: v for k, v in spec.items() if k != "urdf"}, URDF_OPTIONS, label, "URDF robot option")
    spec["urdf"] = _resolve(spec["urdf"], base_dir)
    for k in ("spheres", "mesh_dir"):
        if isinstance(spec.get(k), str):
            spec[k] = _resolve(spec[k], base_dir)
    return spec


def build_robot(spec: dict, label: str = "robot"):
    """A robot from a normalised robot spec (see :func:`robot_spec`)."""
    from .robots import URDFRobot, load as load_robot
    kw = {k: v for k, v in spec.items() if k not in ("name", "urdf")}
    if "name" in spec:
        try:
            return load_robot(spec["name"], **kw)
        except TypeError as err:
            _fail(label, f"robot {spec['name']!r} does not take the option(s) {', '.join(kw)} ({err}); "
                         "remove them (point robots take radius; shipped arms take URDF options such as spheres)")
        except FileNotFoundError as err:
            raise FileNotFoundError(f"{label}: {err}") from None
        except ValueError as err:
            _fail(label, str(err))
    path = spec["urdf"]
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{label}: URDF file not found: {path}; check the path (relative paths are read "
                                "from the problem file's folder, or from the current folder for --robot)")
    if isinstance(kw.get("spheres"), str) and not os.path.isfile(kw["spheres"]):
        raise FileNotFoundError(f"{label}.spheres: sphere file not found: {kw['spheres']}; check the path, or leave "
                                "spheres out to fit them from the URDF's collision geometry")
    if "workspace_dim" in kw:
        kw["workspace_dim"] = _integer(kw["workspace_dim"], f"{label}.workspace_dim", 2)
        if kw["workspace_dim"] not in (2, 3):
            _fail(f"{label}.workspace_dim", f"must be 2 (planar arm) or 3, got {kw['workspace_dim']}")
    if kw.get("spheres") is None:
        _note(f"fitting collision spheres to the collision geometry of {Path(path).name} (seconds per link; "
              "`torch-gvimp spheres` saves them once, for robot: {urdf: ..., spheres: ...})")
    try:
        return URDFRobot(path, **kw)
    except FileNotFoundError as err:
        raise FileNotFoundError(f"{label}: {err}; fix the path in the URDF or pass mesh_dir") from None
    except TypeError as err:
        _fail(label, f"bad URDF robot option ({err}); known options: {', '.join(URDF_OPTIONS)}")
    except ValueError as err:
        _fail(label, f"{err}; fix the URDF (or its sphere file) or give a valid one")
    except Exception as err:  # parsers of third-party libraries raise anything
        _fail(label, f"could not load the URDF {path}: {type(err).__name__}: {err}; fix the file or point robot: at a valid URDF")


def _robot_label(spec):
    return spec["name"] if "name" in spec else Path(spec["urdf"]).name


# ---------------------------------------------------------------------------------------------
# scenes
# ---------------------------------------------------------------------------------------------

@dataclass
class SceneData:
    """A built scene.

    Attributes:
        sdf: the SDFGrid.
        spec: resolved, JSON-serialisable scene description (enough to rebuild the SDF).
        obstacles: drawable geometry: list of dicts (type box: center, size, rotation (d, d);
            sphere: center, radius; mesh: a trimesh in the world frame); empty when unknown.
        name: shipped name or file name; description: one line.
        suggestions: for a shipped scene its robot, robot_kwargs, pairs, problem and planner
            settings (see :class:`torch_gvimp.scenes.Scene`); else None.
    """

    sdf: object
    spec: dict
    obstacles: list = field(default_factory=list)
    name: str = ""
    description: str = ""
    suggestions: dict | None = None


def scene_spec(value, base_dir, label) -> dict:
    """Normalise a scene entry: ``{"name"}`` (shipped), ``{"sdf": path}``, or ``{"primitives": ...}``
    (a scene YAML file or an inline mapping, parsed; a mesh file becomes one mesh obstacle)."""
    from .scenes import available
    known = list(available())
    if isinstance(value, str):
        text = value.strip()
        if text in known:
            return {"name": text}
        path = _resolve(text, base_dir)
        suffix = Path(text).suffix.lower()
        if not os.path.exists(path):
            if _looks_like_path(text):
                raise FileNotFoundError(f"{label}: scene file not found: {path}; check the path (a scene is a shipped "
                                        f"name, a scene .yaml, an SDF .npz or a mesh such as .stl)")
            _fail(label, f"unknown scene {text!r}{_suggest(text, known)}; known scenes: {', '.join(known)}; "
                         "or give a scene .yaml, an SDF .npz or a mesh file")
        if suffix == ".npz":
            return {"sdf": path}
        if suffix in MESH_SUFFIXES:
            return {"primitives": {"obstacles": [{"type": "mesh", "file": path}]}, "source": path}
        if suffix in SCENE_SUFFIXES:
            text_yaml = Path(path).read_text()
            try:
                data = yaml.safe_load(text_yaml)
            except yaml.YAMLError as err:
                _fail(label, f"scene file {path} is not valid YAML ({_yaml_where(err)}); fix the syntax")
            _check_finite_tree(data, f"scene file {Path(path).name}")
            if isinstance(data, list):
                data = {"obstacles": data}
            if not isinstance(data, dict):
                _fail(label, f"scene file {path} must hold a mapping (origin/shape/cell_size, obstacles: [...]), got {type(data).__name__}")
            return {"primitives": _primitives_spec(data, os.path.dirname(path), f"scene file {Path(path).name}"),
                    "source": path}
        _fail(label, f"cannot tell what kind of scene {path} is from its suffix {suffix!r}; use .yaml (primitives), "
                     f".npz (an SDF saved by SDFGrid.save) or a mesh ({', '.join(MESH_SUFFIXES)})")
    if isinstance(value, list):
        value = {"obstacles": value}
    if not isinstance(value, dict):
        _fail(label, f"expected a scene name, a file path or a mapping (origin, shape, cell_size, obstacles), got {value!r}")
    if set(value) == {"name"}:
        return scene_spec(str(value["name"]), base_dir, label)
    if set(value) == {"sdf"}:
        if not isinstance(value["sdf"], str) or not value["sdf"].lower().endswith(".npz"):
            _fail(f"{label}.sdf", f"expected the path of an SDF .npz file (written by SDFGrid.save), got {value['sdf']!r}")
        return scene_spec(value["sdf"], base_dir, label)
    if "primitives" in value:          # an already normalised spec (from a stored result)
        return copy.deepcopy(value)
    return {"primitives": _primitives_spec(value, base_dir, label)}


GRID_KEYS = ("origin", "shape", "cell_size", "bounds", "obstacles", "description")
OBSTACLE_KEYS = {"box": ("center", "size", "angle", "rpy"), "sphere": ("center", "radius"),
                 "mesh": ("file", "position", "rpy", "scale")}


def _primitives_spec(data, base_dir, label):
    misplaced = [k for k in data if k in TOP_KEYS and k not in GRID_KEYS]
    if misplaced:
        _fail(label, f"has the problem-file key(s) {', '.join(misplaced)}; this looks like a problem file: run "
                     "`torch-gvimp plan FILE` with it, and give scene: a scene name, a scene file or obstacles")
    _check_keys(data, GRID_KEYS, label, "scene key")
    out = {k: data[k] for k in ("origin", "shape", "cell_size", "bounds", "description") if k in data}
    obstacles = data.get("obstacles", [])
    if obstacles is None:
        obstacles = []
    if not isinstance(obstacles, list):
        _fail(f"{label}.obstacles", f"expected a list of obstacles (- box: {{center: ..., size: ...}}), got {obstacles!r}")
    items = []
    for i, item in enumerate(obstacles):
        where = f"{label}.obstacles[{i}]"
        if not isinstance(item, dict):
            _fail(where, f"expected a mapping like {{box: {{center: [x, y], size: [w, h]}}}}, got {item!r}")
        if "type" in item:
            kind, params = item["type"], {k: v for k, v in item.items() if k != "type"}
        elif len(item) == 1:
            kind, params = next(iter(item.items()))
        else:
            _fail(where, f"an obstacle is one of box:, sphere: or mesh: with its parameters, got keys {list(item)}")
        kind = "sphere" if kind == "circle" else kind
        if kind not in OBSTACLE_KEYS:
            _fail(where, f"unknown obstacle type {kind!r}{_suggest(kind, OBSTACLE_KEYS)}; use box, sphere (circle) or mesh")
        if not isinstance(params, dict):
            _fail(where, f"the {kind} needs a mapping of parameters ({', '.join(OBSTACLE_KEYS[kind])}), got {params!r}")
        _check_keys(params, OBSTACLE_KEYS[kind], f"{where}.{kind}", f"{kind} parameter")
        params = dict(params)
        if kind == "mesh":
            if "file" not in params:
                _fail(f"{where}.mesh", "needs file: (the path of an .stl/.obj/.ply mesh)")
            params["file"] = _resolve(params["file"], base_dir)
            if not os.path.isfile(params["file"]):
                raise FileNotFoundError(f"{where}.mesh.file: mesh file not found: {params['file']}; check the path "
                                        "(relative to the file that names it)")
        items.append({"type": kind, **params})
    out["obstacles"] = items
    return out


def _rotation_2d(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def _rotation_rpy(rpy):
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def _parse_obstacles(items, label):
    """Checked geometry (dicts with numpy arrays) and the scene dimension they imply (or None)."""
    geo, dims = [], set()
    for i, it in enumerate(items):
        where = f"{label}.obstacles[{i}].{it['type']}"
        if it["type"] == "box":
            if "center" not in it or "size" not in it:
                _fail(where, "needs center: and size: (full edge lengths), e.g. {center: [0, 0], size: [2, 1]}")
            c = np.array(_vector(it["center"], f"{where}.center"))
            s = np.array(_vector(it["size"], f"{where}.size", len(c)))
            if len(c) not in (2, 3):
                _fail(f"{where}.center", f"needs 2 (2-D scene) or 3 (3-D scene) coordinates, got {len(c)}")
            if (s <= 0).any():
                _fail(f"{where}.size", f"edge lengths must be > 0, got {s.tolist()}")
            if "angle" in it and "rpy" in it:
                _fail(where, "give angle: (2-D) or rpy: (3-D), not both")
            if "angle" in it:
                if len(c) != 2:
                    _fail(f"{where}.angle", "angle: rotates 2-D boxes; use rpy: [roll, pitch, yaw] in 3-D")
                rot = _rotation_2d(_number(it["angle"], f"{where}.angle"))
            elif "rpy" in it:
                if len(c) != 3:
                    _fail(f"{where}.rpy", "rpy: rotates 3-D boxes; use angle: (radians) in 2-D")
                rot = _rotation_rpy(_vector(it["rpy"], f"{where}.rpy", 3))
            else:
                rot = np.eye(len(c))
            geo.append({"type": "box", "center": c, "size": s, "rotation": rot})
            dims.add(len(c))
        elif it["type"] == "sphere":
            if "center" not in it or "radius" not in it:
                _fail(where, "needs center: and radius:, e.g. {center: [0, 0, 0.5], radius: 0.1}")
            c = np.array(_vector(it["center"], f"{where}.center"))
            if len(c) not in (2, 3):
                _fail(f"{where}.center", f"needs 2 or 3 coordinates, got {len(c)}")
            r = _positive(it["radius"], f"{where}.radius")
            geo.append({"type": "sphere", "center": c, "radius": r})
            dims.add(len(c))
        else:
            import trimesh
            try:
                mesh = trimesh.load(it["file"], force="mesh")
            except Exception as err:
                _fail(f"{where}.file", f"mesh file {it['file']} could not be loaded ({type(err).__name__}: {err}); "
                                        "give an .stl/.obj/.ply file with triangles")
            if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
                _fail(f"{where}.file", f"mesh file {it['file']} has no triangles; give a triangle mesh")
            pos = np.array(_vector(it.get("position", [0, 0, 0]), f"{where}.position", 3))
            rot = _rotation_rpy(_vector(it.get("rpy", [0, 0, 0]), f"{where}.rpy", 3))
            sc = it.get("scale", 1.0)
            scale = np.array(_vector(sc, f"{where}.scale", 3) if isinstance(sc, (list, tuple)) else [_number(sc, f"{where}.scale")] * 3)
            if (scale <= 0).any():
                _fail(f"{where}.scale", f"must be > 0, got {scale.tolist()}")
            T = np.eye(4)
            T[:3, :3] = rot @ np.diag(scale)
            T[:3, 3] = pos
            mesh = mesh.copy()
            mesh.apply_transform(T)
            if not np.isfinite(mesh.vertices).all():
                _fail(f"{where}.file", f"mesh file {it['file']} has NaN/inf vertices; fix the mesh")
            geo.append({"type": "mesh", "mesh": mesh})
            dims.add(3)
    if len(dims) > 1:
        _fail(f"{label}.obstacles", "mixes 2-D and 3-D obstacles; give every center 2 coordinates (2-D scene) or 3 (3-D)")
    return geo, (dims.pop() if dims else None)


def _geometry_bounds(geo, d):
    lo, hi = [], []
    for g in geo:
        if g["type"] == "box":
            half = np.abs(g["rotation"]) @ (g["size"] / 2)
            lo.append(g["center"] - half)
            hi.append(g["center"] + half)
        elif g["type"] == "sphere":
            lo.append(g["center"] - g["radius"])
            hi.append(g["center"] + g["radius"])
        else:
            lo.append(g["mesh"].bounds[0])
            hi.append(g["mesh"].bounds[1])
    return lo, hi


def _grid(prim, geo, d, label, extra_points):
    """origin, shape, cell_size from origin/shape/cell_size, bounds/cell_size, or automatic."""
    has = {k for k in ("origin", "shape", "cell_size", "bounds") if k in prim}
    if {"origin", "shape"} <= has:
        if "bounds" in has:
            _fail(label, "give either origin/shape/cell_size or bounds/cell_size, not both")
        if "cell_size" not in has:
            _fail(label, "origin and shape need cell_size: (the node spacing)")
        origin = _vector(prim["origin"], f"{label}.origin", d)
        shape = [_integer(v, f"{label}.shape[{i}]", 2) for i, v in enumerate(_vector(prim["shape"], f"{label}.shape", d))]
        h = _positive(prim["cell_size"], f"{label}.cell_size", "; the node spacing, e.g. cell_size: 0.05")
    elif "origin" in has or "shape" in has:
        _fail(label, "origin: and shape: go together (with cell_size:); or give bounds: [[lo...], [hi...]] and cell_size:")
    else:
        if "bounds" in has:
            b = prim["bounds"]
            if not isinstance(b, (list, tuple)) or len(b) != 2:
                _fail(f"{label}.bounds", f"expected [[lower corner], [upper corner]], got {b!r}")
            lo = np.array(_vector(b[0], f"{label}.bounds[0]", d))
            hi = np.array(_vector(b[1], f"{label}.bounds[1]", d))
            if (hi <= lo).any():
                _fail(f"{label}.bounds", f"the upper corner {hi.tolist()} must exceed the lower corner {lo.tolist()} on every axis")
        else:
            los, his = _geometry_bounds(geo, d)
            pts = [np.asarray(p, dtype=np.float64) for p in extra_points]
            los += pts
            his += pts
            if not los:
                _fail(label, "has no obstacles and no grid; give origin/shape/cell_size or bounds/cell_size")
            lo, hi = np.min(los, 0), np.max(his, 0)
            ext = float((hi - lo).max())
            pad = max(0.5 * ext, 1e-3)
            lo, hi = lo - pad, hi + pad
        if "cell_size" in has:
            h = _positive(prim["cell_size"], f"{label}.cell_size", "; the node spacing, e.g. cell_size: 0.05")
        else:
            h = float((hi - lo).max()) / (300 if d == 2 else 120)
        origin = lo.tolist()
        shape = [max(2, int(math.ceil((hi[a] - lo[a]) / h - 1e-9)) + 1) for a in range(d)]
    nodes = math.prod(shape)
    if nodes > MAX_GRID_NODES:
        _fail(label, f"the grid {tuple(shape)} has {nodes:,} nodes (more than {MAX_GRID_NODES:,}); use a larger cell_size")
    return [float(x) for x in origin], shape, float(h)


def _node_chunks(origin, shape, h, max_nodes=1 << 21):
    """Yield (slice along axis 0, node coordinates (k, ..., d) float64) chunk by chunk."""
    d = len(shape)
    axes = [torch.as_tensor(origin[a] + h * np.arange(shape[a]), dtype=torch.float64) for a in range(d)]
    per_slab = max(1, math.prod(shape[1:]))
    step = max(1, max_nodes // per_slab)
    for i0 in range(0, shape[0], step):
        sl = slice(i0, min(shape[0], i0 + step))
        grids = torch.meshgrid(axes[0][sl], *axes[1:], indexing="ij")
        yield sl, torch.stack(grids, -1)


def _primitive_values(geo, origin, shape, h):
    from .sdf import SDFGrid, box_signed_distance, sphere_signed_distance
    d = len(shape)
    values = None
    aligned = [g for g in geo if g["type"] == "box" and np.allclose(g["rotation"], np.eye(d))]
    if aligned:
        values = SDFGrid.from_boxes([g["center"].tolist() for g in aligned], [g["size"].tolist() for g in aligned],
                                    origin=origin, shape=shape, cell_size=h).values.clone()
    others = [g for g in geo if g["type"] in ("box", "sphere") and not any(g is a for a in aligned)]
    if others:
        v = torch.full(tuple(shape), math.inf, dtype=torch.float64)
        for sl, pts in _node_chunks(origin, shape, h):
            best = v[sl]
            for g in others:
                c = torch.as_tensor(g["center"], dtype=torch.float64)
                if g["type"] == "box":
                    local = (pts - c) @ torch.as_tensor(g["rotation"], dtype=torch.float64)
                    dist = box_signed_distance(local, torch.zeros(1, d, dtype=torch.float64),
                                               torch.as_tensor(g["size"], dtype=torch.float64)[None])
                else:
                    dist = sphere_signed_distance(pts, c[None], torch.tensor([g["radius"]], dtype=torch.float64))
                best = torch.minimum(best, dist)
            v[sl] = best
        values = v if values is None else torch.minimum(values, v)
    meshes = [g["mesh"] for g in geo if g["type"] == "mesh"]
    if meshes:
        from .sdf.builders import mesh_grid_values
        v = torch.from_numpy(mesh_grid_values(meshes, np.asarray(origin), tuple(shape), h))
        values = v if values is None else torch.minimum(values, v)
    if values is None:       # no obstacles: every node is free, farther than the grid's diagonal
        diag = h * math.sqrt(sum((s - 1) ** 2 for s in shape))
        values = torch.full(tuple(shape), 2 * diag + 1.0, dtype=torch.float64)
    return values


def build_scene(spec: dict, label: str = "scene", extra_points=(), dim_hint=None) -> SceneData:
    """Build a normalised scene spec (see :func:`scene_spec`).

    extra_points: workspace points (robot spheres at start and goal) that an automatic grid must
    contain; dim_hint: the robot's workspace dimension, used for a scene without obstacles."""
    from .sdf import SDFGrid
    if "name" in spec:
        from .scenes import load as load_scene
        s = load_scene(spec["name"])
        centers, sizes = (t.numpy() for t in s.boxes)
        d = centers.shape[1]
        obstacles = [{"type": "box", "center": c, "size": z, "rotation": np.eye(d)} for c, z in zip(centers, sizes)]
        sugg = dict(robot=s.robot, robot_kwargs=dict(s.robot_kwargs), pairs=[tuple(map(list, p)) for p in s.pairs],
                    problem=dict(s.problem), planner=dict(s.planner))
        return SceneData(s.sdf, {"name": spec["name"]}, obstacles, spec["name"], s.description, sugg)
    if "sdf" in spec:
        path = spec["sdf"]
        if not os.path.isfile(path):
            raise FileNotFoundError(f"{label}: SDF file not found: {path}; check the path")
        try:
            sdf = SDFGrid.load(path)
        except ValueError as err:
            _fail(label, f"bad SDF file: {err}")
        return SceneData(sdf, {"sdf": path}, [], Path(path).name, f"SDF grid {sdf.shape} from {Path(path).name}")
    prim = spec["primitives"]
    where = f"scene file {Path(spec['source']).name}" if spec.get("source") else label
    geo, d = _parse_obstacles(prim.get("obstacles", []), where)
    if "origin" in prim:
        d_grid = len(_vector(prim["origin"], f"{where}.origin"))
    elif "bounds" in prim and isinstance(prim["bounds"], (list, tuple)) and prim["bounds"]:
        d_grid = len(_vector(prim["bounds"][0], f"{where}.bounds[0]"))
    else:
        d_grid = None
    if d is None:
        d = d_grid or dim_hint
    if d is None:
        _fail(where, "cannot tell whether the scene is 2-D or 3-D: give origin: with 2 or 3 coordinates")
    if d not in (2, 3):
        _fail(f"{where}.origin", f"a scene is 2-D or 3-D, got {d} coordinates")
    if d_grid is not None and d_grid != d:
        _fail(where, f"the grid is {d_grid}-D but the obstacles are {d}-D; give every center and the origin the same number of coordinates")
    pts = [p[:d] for p in extra_points if len(p) >= d]
    origin, shape, h = _grid(prim, geo, d, where, pts)
    if math.prod(shape) > 2_000_000 or any(g["type"] == "mesh" for g in geo):
        _note(f"building the signed distance field of {where} on a {'x'.join(map(str, shape))} grid ...")
    values = _primitive_values(geo, origin, shape, h)
    sdf = SDFGrid(values, origin, h)
    resolved = {"primitives": dict(prim, origin=origin, shape=shape, cell_size=h), "source": spec.get("source")}
    resolved["primitives"].pop("bounds", None)
    name = Path(spec["source"]).name if spec.get("source") else "inline scene"
    desc = prim.get("description") or f"{len(geo)} obstacle(s) on a {'×'.join(map(str, shape))} grid of {h:g}"
    return SceneData(sdf, resolved, geo, name, desc)


# ---------------------------------------------------------------------------------------------
# defaults by robot kind
# ---------------------------------------------------------------------------------------------

#: settings for planar arms (those of one_obstacle with N = 30 and σ_obs = 0.002: stiffer obstacles,
#: which kept the examples' planar arm and one_obstacle collision free where σ_obs = 0.01 left the
#: example 4–8 cm inside a box); ARM3D_DEFAULTS (the wam_desk scene's SPEC §5 settings) is kept for
#: reference only: 3-D arms take torch_gvimp.defaults' tuned settings (see _kind_defaults)
ARM3D_DEFAULTS = dict(problem=dict(n_states=25, total_time=4.0, qc=0.8, sigma_obs=2e-4, epsilon=0.15),
                      planner=dict(temperature=10.0, high_temperature=100.0, low_temp_iterations=20, iterations=30,
                                   step_size=0.35, backtracks=10, init_precision=20.0, quadrature="sphere3"))
ARM2D_DEFAULTS = dict(problem=dict(n_states=30, total_time=8.0, qc=1.0, sigma_obs=0.002, epsilon=0.035),
                      planner=dict(temperature=1.0, high_temperature=10.0, low_temp_iterations=10, iterations=20,
                                   step_size=0.45, backtracks=10, init_precision=20.0))


def _kind_defaults(robot):
    """{"problem", "planner", "over_scene"}: the robot kind's settings and whether they win over a
    shipped scene's suggestions (3-D arms: the tuned settings of torch_gvimp/defaults.py, chosen by
    scripts/success_rate.py, so that the CLI plans what that benchmark measures)."""
    from .robots import PointRobot
    if isinstance(robot, PointRobot):
        return {"problem": {}, "planner": {}, "over_scene": False}
    if robot.workspace_dim == 3:
        from . import defaults
        return {"problem": defaults.problem_defaults(robot), "planner": defaults.planner_defaults(robot),
                "over_scene": True}
    return dict(ARM2D_DEFAULTS, over_scene=False)


def _default_seeds(robot, ptype, strategy) -> int:
    """K when seeds: is not given: defaults.default_seeds for URDF arms planned by GVI-MP with a
    multi-stage strategy; 1 for point robots, ``strategy: plain`` and GPMP2."""
    from .robots import PointRobot
    if ptype != "gvi" or strategy is None or isinstance(robot, PointRobot):
        return 1
    from . import defaults
    return defaults.default_seeds(robot)


# ---------------------------------------------------------------------------------------------
# reading a file and layering settings
# ---------------------------------------------------------------------------------------------

def _yaml_where(err):
    mark = getattr(err, "problem_mark", None)
    problem = getattr(err, "problem", None) or str(err).splitlines()[0]
    if mark is not None:
        return f"line {mark.line + 1}, column {mark.column + 1}: {problem}"
    return problem


def read(path) -> tuple[dict, dict, str]:
    """Parse a problem file into flat settings: (values, labels, base folder).

    values maps keys ``robot``, ``scene``, ``start``, ``goal``, ``pair``, ``seeds``, ``seed``,
    ``threshold``, ``strategy``, ``dtype``, ``device``, ``problem.<name>``, ``planner.<name>`` to raw values;
    labels maps the same keys to ``"<file>: <key>"`` for messages."""
    path = Path(os.path.expanduser(str(path)))
    if path.is_dir():
        raise ValueError(f"{path} is a folder, not a problem file; give the path of a YAML problem file")
    if not path.is_file():
        raise FileNotFoundError(f"problem file not found: {path}; check the path"
                                + ("" if path.suffix else " (problem files are YAML, e.g. problem.yaml)"))
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ValueError(f"{path.name} is not valid YAML ({_yaml_where(err)}); fix the syntax "
                         "(see docs/problem-format.md)") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path.name} is not a text file; a problem file is YAML text") from None
    if data is None:
        raise ValueError(f"{path.name} is empty; a problem file names at least robot:, scene:, start: and goal: "
                         "(or a shipped scene)")
    if not isinstance(data, dict):
        raise ValueError(f"{path.name} must be a YAML mapping (robot: ..., scene: ..., start: ..., goal: ...), "
                         f"got a {type(data).__name__}")
    name = path.name
    _check_finite_tree(data, name)
    if "obstacles" in data and "scene" not in data:
        raise ValueError(f"{name} has obstacles: but no scene:; this looks like a scene file: pass it as --scene {name} "
                         f"(or write scene: {name} in a problem file)")
    _check_keys(data, TOP_KEYS, name, "top-level key")
    values, labels = {}, {}
    for k, v in data.items():
        if k in ("problem", "planner"):
            if v is None:
                continue
            if not isinstance(v, dict):
                raise ValueError(f"{name}: {k}: must be a mapping of settings (e.g. {k}: {{iterations: 15}}), got {v!r}")
            for kk, vv in v.items():
                values[f"{k}.{kk}"] = vv
                labels[f"{k}.{kk}"] = f"{name}: {k}.{kk}"
        else:
            values[k] = v
            labels[k] = f"{name}: {k}"
    return values, labels, str(path.resolve().parent)


@dataclass
class PlanSetup:
    """Everything a plan needs, built from a problem file and overrides.

    Attributes:
        problem: the Problem; planner: a GVIPlanner or GPMP2; robot; scene: :class:`SceneData`.
        seeds: K plans per batch; seed: RNG seed of the initial means; threshold:
            grouping distance for :func:`torch_gvimp.explore.rank` (None: its default).
        spec: JSON-serialisable description (absolute paths, resolved grid) that rebuilds this
            setup with :func:`from_spec`; stored in saved results.
        warnings: messages about a start or goal in collision (also issued with
            ``warnings.warn`` by :func:`load`; the plan proceeds).
        strategy: the :class:`~torch_gvimp.defaults.Strategy` of a GVI-MP plan
            (:func:`~torch_gvimp.defaults.plan_with_defaults`, ``strategy.seeds`` = K), or None for
            one batched ``solve`` (``strategy: plain``, and GPMP2).
    """

    problem: object
    planner: object
    robot: object
    scene: SceneData
    seeds: int
    seed: int
    threshold: float | None
    spec: dict
    dtype: torch.dtype = torch.float64
    device: torch.device = torch.device("cpu")
    warnings: list = field(default_factory=list)
    strategy: object = None

    @property
    def planner_type(self) -> str:
        return self.spec["planner"]["type"]

    @property
    def strategy_name(self) -> str:
        """"defaults" (multi-stage :func:`~torch_gvimp.defaults.plan_with_defaults`) or "plain"."""
        return "plain" if self.strategy is None or self.planner_type != "gvi" else "defaults"

    def generator(self) -> torch.Generator:
        """A fresh CPU generator seeded with ``seed`` (the initial means, then any restarts)."""
        return torch.Generator().manual_seed(self.seed)

    def initial_means(self, generator: torch.Generator | None = None) -> torch.Tensor | None:
        """(K, N, D) initial means of round 0: with a strategy
        :func:`torch_gvimp.defaults.initial_seeds` (what plan_with_defaults draws itself), else
        :func:`torch_gvimp.explore.initial_means` (None for K = 1: the straight line)."""
        gen = self.generator() if generator is None else generator
        if self.strategy is not None and self.planner_type == "gvi":
            from .defaults import initial_seeds
            return initial_seeds(self.problem, self.seeds, gen, self.strategy)
        if self.seeds == 1:
            return None
        from .explore import initial_means
        return initial_means(self.problem, self.seeds, gen)

    def init_kinds(self) -> list[str]:
        """How each of the K round-0 seeds is initialised (line / bridge / via)."""
        from .explore import init_kinds
        if self.strategy is not None and self.planner_type == "gvi" and self.strategy.init == "bridge":
            return ["line"] + ["bridge"] * (self.seeds - 1)
        return init_kinds(self.seeds)

    def solve(self, callback=None):
        """Solve: returns the PlanResult, with the description in ``settings["spec"]``.

        GVI-MP with a strategy runs :func:`torch_gvimp.defaults.plan_with_defaults` (its
        ``settings`` carry ``best_index``, ``passed``, ``own_check`` and ``stages``; ``mean`` has
        K rows per round that ran); otherwise one batched ``solve``. ``callback`` is the GVI
        planner's per-iteration callback (called in every planning round). The result's
        ``problem`` is this setup's problem (the one ``spec`` rebuilds), also after a polish on
        the GP-interpolated problem."""
        gen = self.generator()
        init = self.initial_means(gen)
        if self.planner_type != "gvi":
            result = self.planner.solve(self.problem, init_mean=init)
        else:
            old = self.planner.callback
            if callback is not None:
                self.planner.callback = callback
            try:
                if self.strategy is None:
                    result = self.planner.solve(self.problem, init_mean=init)
                else:
                    from .defaults import plan_with_defaults
                    result = plan_with_defaults(self.problem, seeds=self.seeds, planner=self.planner, generator=gen,
                                                strategy=self.strategy, init_mean=init)
                    result.problem = self.problem
            finally:
                self.planner.callback = old
        result.settings = dict(result.settings, spec=copy.deepcopy(self.spec))
        return result


def _device(value, label):
    text = str(value).strip().lower()
    try:
        dev = torch.device(text)
    except (RuntimeError, ValueError):
        _fail(label, f"unknown device {value!r}; use cpu or cuda (cuda:0, ...)")
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            _fail(label, f"device {text!r} asked for, but no CUDA GPU is available (torch.cuda.is_available() is False); "
                         "use --device cpu")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            _fail(label, f"device {text!r} does not exist: {torch.cuda.device_count()} GPU(s) visible; use cuda:0")
    elif dev.type != "cpu":
        _fail(label, f"device {text!r} is not supported; use cpu or cuda")
    return dev


def _dtype(value, label):
    table = {"float32": torch.float32, "float64": torch.float64, "double": torch.float64, "single": torch.float32}
    text = str(value).strip().lower().replace("torch.", "")
    if text not in table:
        _fail(label, f"unknown dtype {value!r}; use float32 or float64")
    return table[text]


def _boundary(value, label, robot, rname):
    n = robot.dof
    vals = _vector(value, label)
    if len(vals) not in (n, 2 * n):
        names = getattr(robot, "joint_names", None)
        joints = f" ({', '.join(names)})" if names else ""
        _fail(label, f"has {len(vals)} value(s) but robot {rname!r} has {n} joints{joints}; "
                     f"give {n} joint values (or {2 * n} with velocities)")
    limits = getattr(robot, "joint_limits", None)
    if limits is not None:
        lo, hi = (t.tolist() for t in limits)
        for j in range(n):
            if not (lo[j] - 1e-9 <= vals[j] <= hi[j] + 1e-9):
                jn = robot.joint_names[j] if getattr(robot, "joint_names", None) else str(j)
                _fail(label, f"joint {jn!r} = {vals[j]:g} is outside its limits [{lo[j]:.4g}, {hi[j]:.4g}]; "
                             "move it inside the joint limits")
    return vals


def load(path=None, overrides: dict | None = None, labels: dict | None = None, *, dtype=None, device=None,
         base_dir: str | None = None, sdf=None, warn: bool = True) -> PlanSetup:
    """Read a problem file (optional) and apply overrides: a :class:`PlanSetup`.

    Args:
        path: the YAML problem file, or None (then ``overrides`` must give robot/scene/start/goal,
            or a shipped scene).
        overrides: flat settings that win over the file: ``robot``, ``robot.<option>``, ``scene``,
            ``start``, ``goal``, ``pair``, ``problem.<name>``, ``planner.<name>`` (``planner.type``:
            gvi or gpmp2), ``seeds``, ``seed``, ``threshold``, ``strategy`` (``plain``,
            ``defaults`` or a mapping of :class:`~torch_gvimp.defaults.Strategy` fields),
            ``dtype``, ``device``.
        labels: how to name each override in messages (e.g. ``{"problem.sigma_obs": "--sigma-obs"}``).
        dtype, device: shortcuts for the overrides of the same name.
        base_dir: folder for relative paths in overrides (default: the current folder).
        sdf: use this SDFGrid instead of building the scene (restoring a stored result).
        warn: issue a UserWarning for a start or goal in collision.
    Raises:
        ValueError, FileNotFoundError: with a one-line message naming the setting and the fix.
    """
    values, labs, file_dir = ({}, {}, None) if path is None else read(path)
    over = dict(overrides or {})
    olabels = dict(labels or {})
    if dtype is not None:
        over["dtype"] = dtype
    if device is not None:
        over["device"] = device
    for k in over:
        olabels.setdefault(k, k)
    over_dir = base_dir or os.getcwd()
    file_dir = file_dir or over_dir
    for k, v in over.items():
        if isinstance(v, float) and not math.isfinite(v):
            _fail(olabels[k], f"is {v} (NaN or inf); give a finite number")
        if isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                if isinstance(x, float) and not math.isfinite(x):
                    _fail(olabels[k], f"entry {i} is {x} (NaN or inf); give finite numbers")
    setup = _assemble(values, labs, file_dir, over, olabels, over_dir, sdf)
    if warn:
        for msg in setup.warnings:
            warnings.warn(msg, UserWarning, stacklevel=2)
    return setup


def _pick(key, values, labs, over, olabels, default=None):
    if key in over:
        return over[key], olabels[key], True
    if key in values:
        return values[key], labs[key], True
    return default, key, False


def _assemble(values, labs, file_dir, over, olabels, over_dir, sdf_override) -> PlanSetup:
    from .problem import Problem

    # device and dtype first: a missing GPU is reported before anything slow happens
    dev_v, dev_l, _ = _pick("device", values, labs, over, olabels, "cpu")
    device = _device(dev_v, dev_l)
    dt_v, dt_l, _ = _pick("dtype", values, labs, over, olabels, "float64")
    dtype = _dtype(dt_v, dt_l)

    # scene entry (a shipped scene supplies defaults, so it is looked at before the robot)
    sc_v, sc_l, has_scene = _pick("scene", values, labs, over, olabels)
    if not has_scene:
        _fail("", "no scene given: set scene: in the problem file or pass --scene (a shipped name, a scene .yaml, "
                  "an SDF .npz or a mesh); `torch-gvimp scenes` lists the shipped ones")
    if sdf_override is not None and isinstance(sc_v, dict) and "name" not in sc_v:
        s_spec = copy.deepcopy(sc_v)          # a stored grid: its source files need not exist any more
    else:
        s_spec = scene_spec(sc_v, over_dir if "scene" in over else file_dir, sc_l)
    shipped = build_scene(s_spec, sc_l) if "name" in s_spec else None
    sugg = shipped.suggestions if shipped is not None else None

    # robot
    rb_v, rb_l, has_robot = _pick("robot", values, labs, over, olabels)
    if has_robot:
        r_spec = robot_spec(rb_v, over_dir if "robot" in over else file_dir, rb_l)
    elif sugg is not None:
        r_spec = {"name": sugg["robot"], **sugg["robot_kwargs"]}
        rb_l = f"scene {s_spec['name']!r}'s robot"
    else:
        from .robots import available
        _fail("", f"no robot given: set robot: in the problem file or pass --robot (known robots: "
                  f"{', '.join(available())}; or a URDF path)")
    if sugg is not None and "name" in r_spec and r_spec["name"] == sugg["robot"]:
        r_spec = {"name": r_spec["name"], **sugg["robot_kwargs"], **{k: v for k, v in r_spec.items() if k != "name"}}
    for k, v in over.items():
        if k.startswith("robot."):
            opt = k.split(".", 1)[1]
            if "name" in r_spec and opt in ("spheres", "mesh_dir", "workspace_dim") and r_spec["name"].startswith("point"):
                _fail(olabels[k], f"applies to URDF robots only; robot {r_spec['name']!r} is a point robot")
            if "urdf" in r_spec and opt == "radius":
                _fail(olabels[k], f"applies to point robots only; robot {Path(r_spec['urdf']).name!r} is a URDF arm "
                                  "(its spheres come from spheres: or are fitted)")
            r_spec[opt] = _resolve(v, over_dir) if opt in ("spheres", "mesh_dir") and isinstance(v, str) else v
    if "radius" in r_spec:
        r_spec["radius"] = _positive(r_spec["radius"], f"{rb_l}.radius", "; the point robot's sphere radius, e.g. radius: 0.5")
    robot = build_robot(r_spec, rb_l)
    rname = _robot_label(r_spec)

    # start / goal
    pair_v, pair_l, has_pair = _pick("pair", values, labs, over, olabels, 0)
    st_v, st_l, has_start = _pick("start", values, labs, over, olabels)
    go_v, go_l, has_goal = _pick("goal", values, labs, over, olabels)
    if not (has_start and has_goal):
        if sugg is None:
            missing = " and ".join(k for k, h in (("start", has_start), ("goal", has_goal)) if not h)
            _fail("", f"no {missing} given: set start: and goal: in the problem file or pass --start/--goal "
                      f"({robot.dof} joint values each for robot {rname!r})")
        pair = _integer(pair_v, pair_l, 0)
        if pair >= len(sugg["pairs"]):
            _fail(pair_l, f"scene {s_spec['name']!r} has {len(sugg['pairs'])} reference pair(s); use pair 0..{len(sugg['pairs']) - 1}")
        if not has_start:
            st_v, st_l = sugg["pairs"][pair][0], f"scene {s_spec['name']!r} pair {pair} start"
        if not has_goal:
            go_v, go_l = sugg["pairs"][pair][1], f"scene {s_spec['name']!r} pair {pair} goal"
    elif has_pair:
        _fail(pair_l, "picks a shipped scene's reference start/goal; drop it when start and goal are given")
    start = _boundary(st_v, st_l, robot, rname)
    goal = _boundary(go_v, go_l, robot, rname)

    # scene (built now: an automatic grid must contain the robot at start and goal)
    if shipped is not None:
        scene = shipped
    elif sdf_override is not None:
        scene = SceneData(sdf_override, s_spec, [], "stored SDF", "SDF stored with the result")
        if "primitives" in s_spec:
            try:                              # geometry for pictures only; a moved mesh just is not drawn
                scene.obstacles, _ = _parse_obstacles(s_spec["primitives"].get("obstacles", []), sc_l)
            except (ValueError, FileNotFoundError):
                scene.obstacles = []
    else:
        with torch.no_grad():
            qs = torch.tensor([start[: robot.dof], goal[: robot.dof]], dtype=torch.float64)
            c = robot.sphere_centers(qs).reshape(-1, robot.workspace_dim)
            r = robot.sphere_radii(c).repeat(2)[:, None]
        pts = torch.cat([c - r, c + r]).tolist()
        scene = build_scene(s_spec, sc_l, extra_points=pts, dim_hint=robot.workspace_dim)
    if scene.sdf.dim != robot.workspace_dim:
        what = f"scene {scene.name!r}"
        fix = (f"pick a {robot.workspace_dim}-D scene" + (" (e.g. wam_desk)" if robot.workspace_dim == 3 else "")
               + f" or a {scene.sdf.dim}-D robot" + (" (point2d, planar_2link)" if scene.sdf.dim == 2 else " (point3d, wam)"))
        if "urdf" in r_spec and scene.sdf.dim == 2:
            fix += "; for a planar URDF arm set workspace_dim: 2 in its robot entry (--workspace-dim 2)"
        _fail(sc_l, f"{what} is {scene.sdf.dim}-D but robot {rname!r} has its collision spheres in "
                    f"{robot.workspace_dim}-D: {fix}")

    # Problem settings: kind defaults and a shipped scene's suggestions in the kind's order
    kind = _kind_defaults(robot)
    scene_name = s_spec.get("name")

    def layers(group):
        out = [(kind[group], "default")]
        if sugg is not None:
            out.append((sugg[group], f"scene {scene_name!r}"))
        return out[::-1] if kind["over_scene"] else out
    p_kw, p_lab = {}, {}
    for settings, origin in layers("problem"):
        p_kw.update(settings)
        p_lab.update({k: f"{origin} problem.{k}" for k in settings})
    for src, slabels in ((values, labs), (over, olabels)):
        for k, v in src.items():
            if k.startswith("problem."):
                name = k.split(".", 1)[1]
                if name not in PROBLEM_KEYS:
                    _fail(slabels[k], f"unknown problem setting {name!r}{_suggest(name, PROBLEM_KEYS)}; known: {', '.join(PROBLEM_KEYS)}")
                p_kw[name], p_lab[name] = v, slabels[k]
    p_kw = {k: _check_setting(PROBLEM_KEYS, k, v, p_lab[k]) for k, v in p_kw.items()}

    # planner settings
    pt_v, pt_l, _ = _pick("planner.type", values, labs, over, olabels, "gvi")
    ptype = str(pt_v).strip().lower()
    if ptype not in ("gvi", "gpmp2"):
        _fail(pt_l, f"unknown planner {pt_v!r}; use gvi (GVI-MP, the default) or gpmp2 (the MAP baseline)")
    table = GVI_KEYS if ptype == "gvi" else GPMP2_KEYS
    pl_kw, pl_lab = {}, {}
    if ptype == "gvi":
        for settings, origin in layers("planner"):
            pl_kw.update(settings)
            pl_lab.update({k: f"{origin} planner.{k}" for k in settings})
    for src, slabels in ((values, labs), (over, olabels)):
        for k, v in src.items():
            if k.startswith("planner.") and k != "planner.type":
                name = k.split(".", 1)[1]
                if name not in table:
                    other = GPMP2_KEYS if ptype == "gvi" else GVI_KEYS
                    extra = f" (it is a {'gpmp2' if ptype == 'gvi' else 'gvi'} setting)" if name in other else ""
                    _fail(slabels[k], f"unknown {ptype} planner setting {name!r}{extra}{_suggest(name, table)}; "
                                      f"known: {', '.join(table)}")
                pl_kw[name], pl_lab[name] = v, slabels[k]
    pl_kw = {k: _check_setting(table, k, v, pl_lab[k]) for k, v in pl_kw.items()}

    sg_v, sg_l, has_sg = _pick("strategy", values, labs, over, olabels)
    strategy = _parse_strategy(sg_v, sg_l, robot)          # checked under gpmp2 too, but only GVI-MP uses it
    if ptype != "gvi":
        strategy = None
    sd_v, sd_l, _ = _pick("seeds", values, labs, over, olabels, _default_seeds(robot, ptype, strategy))
    seeds = _at_most(_integer(sd_v, sd_l, 1, "; the number of differently initialised plans, e.g. seeds: 8"), MAX_SEEDS, sd_l)
    if strategy is not None:
        strategy.seeds = seeds
    rs_v, rs_l, _ = _pick("seed", values, labs, over, olabels, 0)
    seed = _integer(rs_v, rs_l, 0, "; the random seed of the initial means, e.g. seed: 0")
    th_v, th_l, has_th = _pick("threshold", values, labs, over, olabels)
    threshold = _positive(th_v, th_l, "; the trajectory distance under which two plans are the same solution") if has_th and th_v is not None else None

    # build
    try:
        problem = Problem(robot, scene.sdf, torch.tensor(start, dtype=dtype), torch.tensor(goal, dtype=dtype),
                          dtype=dtype, device=device, warn_collisions=False, **p_kw)
    except ValueError as err:
        _fail("problem", str(err))
    if ptype == "gvi":
        from .gvi import GVIPlanner
        planner = GVIPlanner(**pl_kw)
    else:
        from .gpmp2 import GPMP2
        planner = GPMP2(**pl_kw)

    spec = {"robot": _jsonable(r_spec), "scene": _jsonable(scene.spec), "start": start, "goal": goal,
            "problem": _jsonable(p_kw), "planner": {"type": ptype, **_jsonable(pl_kw)}, "seeds": seeds, "seed": seed,
            "threshold": threshold, "strategy": _strategy_spec(strategy), "dtype": str(dtype).replace("torch.", ""),
            "device": str(device)}
    return PlanSetup(problem, planner, robot, scene, seeds, seed, threshold, spec, dtype, device,
                     _boundary_warnings(problem, rname), strategy)


def _strategy_spec(strategy):
    """The spec's strategy entry: "plain", or every Strategy field but seeds (so a stored result
    rebuilds with the strategy it ran, whatever the defaults are later)."""
    if strategy is None:
        return "plain"
    from dataclasses import asdict
    return {k: v for k, v in asdict(strategy).items() if k != "seeds"}


def _boundary_warnings(problem, rname) -> list[str]:
    """Messages for a start or goal in collision (a warning, not an error: the plan proceeds)."""
    out = []
    with torch.no_grad():
        for name, s in (("start", problem.start_state), ("goal", problem.goal_state)):
            c = float(problem.obstacle.clearance(s[:, : problem.dof]).min())
            if c < 0:
                out.append(f"the {name} configuration is in collision (robot {rname!r}: a sphere is {-c:.4g} inside an "
                           "obstacle); planning anyway (collision_free checks the interior states, not the start and goal)")
    return out


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, torch.Tensor):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    return obj


def from_spec(spec: dict, *, sdf=None, device="cpu") -> PlanSetup:
    """Rebuild a :class:`PlanSetup` from its ``spec`` (as stored in a result); ``sdf`` replaces
    building the scene when the grid was stored with the result."""
    over = {"robot": spec["robot"], "scene": spec["scene"], "start": spec["start"], "goal": spec["goal"],
            "seeds": spec.get("seeds", 1), "seed": spec.get("seed", 0), "dtype": spec.get("dtype", "float64"),
            "device": device, "planner.type": spec.get("planner", {}).get("type", "gvi")}
    if spec.get("threshold") is not None:
        over["threshold"] = spec["threshold"]
    # results stored before the strategy key were planned with one batched solve; fields a later
    # Strategy no longer has are dropped (the stored result is rebuilt, not re-planned)
    st = spec.get("strategy", "plain")
    if isinstance(st, dict):
        known = _strategy_fields()
        st = {k: v for k, v in st.items() if k in known}
    over["strategy"] = st
    for k, v in spec.get("problem", {}).items():
        over[f"problem.{k}"] = v
    for k, v in spec.get("planner", {}).items():
        if k != "type":
            over[f"planner.{k}"] = v
    labels = {k: f"stored spec {k}" for k in over}
    return load(None, over, labels, sdf=sdf, warn=False)
