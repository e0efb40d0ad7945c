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

Settings are layered, later layers win: the constructors' own defaults < the layers of
:func:`torch_gvimp.defaults.layers` (the robot kind's row of ``defaults.KINDS`` and a shipped
scene's suggestions; for 3-D arms the kind's tuned row wins over the scene) < the problem file <
``overrides`` (the command-line flags). The settings a file accepts are read off the constructors
(:mod:`torch_gvimp.config.settings`) and each value is checked by the constructor that takes it;
a bad one raises a ValueError (FileNotFoundError for a missing file) whose one-line message names
the setting, where it came from and how to fix it. Values are checked before the scene is built.

This module is the top of the config layer: the parts it uses are :mod:`torch_gvimp.config`
(values, settings tables, robot and scene entries) and :mod:`torch_gvimp.sdf.scene` (geometry to
grid); running the plan it describes is :func:`torch_gvimp.workflow.solve`.

A GVI-MP plan (:func:`torch_gvimp.workflow.solve`) runs :func:`torch_gvimp.defaults.plan_with_defaults` (K seeds, the planner's own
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
import math
import os
import warnings
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import torch
import yaml

from . import defaults
from .checks import SettingError
from .config import settings as S
from .config import values as V
from .config.robots import PATH_OPTIONS, build_robot, resolve, robot_label, robot_spec
from .config.scenes import MESH_SUFFIXES, SceneData, build_scene, parse_obstacles, scene_spec
from .config.values import TOP_KEYS
from .files import plain
from .gpmp2 import GPMP2
from .gvi import GVIPlanner
from .problem import Problem
from .seeds import for_strategy, init_kinds, mixed

__all__ = ["PlanSetup", "SceneData", "load", "read", "from_spec", "build_robot", "build_scene", "robot_spec",
           "scene_spec", "MESH_SUFFIXES", "TOP_KEYS", "STRATEGY_NAMES", "set_note"]

STRATEGY_NAMES = ("defaults", "plain")


def set_note(fn) -> None:
    """Call ``fn(text)`` with a one-line note before slow steps (sphere fitting, large grids);
    None silences them. The CLI prints them."""
    V.note_hook["fn"] = fn


def _parse_strategy(value, label, robot):
    """A strategy entry → None (``plain``: one batched solve) or a :class:`~torch_gvimp.defaults.Strategy`
    (``defaults``, or a mapping of Strategy fields over the robot's :func:`~torch_gvimp.defaults.strategy_defaults`)."""
    base = defaults.strategy_defaults(robot)
    if value is None:
        return base
    if isinstance(value, str):
        text = value.strip().lower()
        if text == "plain":
            return None
        if text in ("defaults", "default"):
            return base
        V.fail(label, f"unknown strategy {value!r}{V.suggest(text, STRATEGY_NAMES)}; use plain (one batched solve), "
                      "defaults (torch_gvimp.defaults.plan_with_defaults) or a mapping of its fields, e.g. "
                      "strategy: {restarts: 0}")
    if not isinstance(value, dict):
        V.fail(label, f"expected plain, defaults or a mapping of strategy fields (e.g. {{restarts: 0, "
                      f"polish_iterations: 0}}), got {value!r}")
    table = S.strategy_settings()
    kw, labels = {}, {}
    for k, v in value.items():
        where = f"{label}.{k}"
        if k == "seeds":
            V.fail(where, "the number of seeds is the top-level seeds: key (--seeds); move it there")
        if k not in table:
            V.fail(label, f"unknown strategy field {k!r}{V.suggest(k, table)}; known: {', '.join(table)}")
        kw[k], labels[k] = S.coerce(table[k], v, where), where
    try:
        return replace(base, **kw)
    except SettingError as err:
        S.relabel(err, labels, label)


def _default_seeds(robot, ptype, strategy) -> int:
    """K when seeds: is not given: the strategy's (the robot kind's row of defaults.KINDS) for a
    GVI-MP plan with a multi-stage strategy; 1 for ``strategy: plain`` and GPMP2."""
    if ptype != "gvi" or strategy is None:
        return 1
    return strategy.seeds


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
        raise ValueError(f"{path.name} is not valid YAML ({V.yaml_where(err)}); fix the syntax "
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
    V.check_finite_tree(data, name)
    if "obstacles" in data and "scene" not in data:
        raise ValueError(f"{name} has obstacles: but no scene:; this looks like a scene file: pass it as --scene {name} "
                         f"(or write scene: {name} in a problem file)")
    V.check_keys(data, V.TOP_KEYS, name, "top-level key")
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
    """Everything a plan needs, built from a problem file and overrides (run it with
    :func:`torch_gvimp.workflow.solve`).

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
        """(K, N, D) initial means of round 0: with a strategy :func:`torch_gvimp.seeds.for_strategy`
        (what plan_with_defaults draws itself), else :func:`torch_gvimp.seeds.mixed` (None for
        K = 1: the straight line)."""
        gen = self.generator() if generator is None else generator
        if self.strategy is not None and self.planner_type == "gvi":
            return for_strategy(self.problem, self.seeds, gen, self.strategy)
        if self.seeds == 1:
            return None
        return mixed(self.problem, self.seeds, gen)

    def init_kinds(self) -> list[str]:
        """How each of the K round-0 seeds is initialised (line / bridge / via)."""
        if self.strategy is not None and self.planner_type == "gvi" and self.strategy.init == "bridge":
            return ["line"] + ["bridge"] * (self.seeds - 1)
        return init_kinds(self.seeds)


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
            V.fail(olabels[k], f"is {v} (NaN or inf); give a finite number")
        if isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                if isinstance(x, float) and not math.isfinite(x):
                    V.fail(olabels[k], f"entry {i} is {x} (NaN or inf); give finite numbers")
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


def _layered(group, table, layers, values, labs, over, olabels, what, other=None, paths=(), dirs=(None, None)):
    """kwargs and labels of one settings group ("problem" or "planner"): the default layers, then
    the file, then the overrides, each value converted by its Setting. The settings named in
    ``paths`` are file paths: relative text is resolved against ``dirs`` = (the file's folder, the
    overrides' folder), whichever gave it."""
    kw, lab = {}, {}
    for origin, settings in layers:
        kw.update(settings)
        lab.update({k: f"{origin} {group}.{k}" for k in settings})
    for (src, slabels), base in zip(((values, labs), (over, olabels)), dirs):
        for k, v in src.items():
            if k.startswith(f"{group}.") and k != "planner.type":
                name = k.split(".", 1)[1]
                if name not in table:
                    extra = f" (it is a {other[0]} setting)" if other and name in other[1] else ""
                    V.fail(slabels[k], f"unknown {what} {name!r}{extra}{V.suggest(name, table)}; known: {', '.join(table)}")
                if name in paths and base and isinstance(v, str) and v.strip().lower() not in ("", "none", "null", "~"):
                    v = resolve(v.strip(), base)
                kw[name], lab[name] = v, slabels[k]
    return {k: S.coerce(table[k], v, lab[k]) if k in table else v for k, v in kw.items()}, lab


def _build(cls, kw, labels, where):
    """cls(**kw) with a constructor's SettingError re-said at the place its value came from."""
    try:
        return cls(**kw)
    except SettingError as err:
        S.relabel(err, labels, where)


def _assemble(values, labs, file_dir, over, olabels, over_dir, sdf_override) -> PlanSetup:
    # device and dtype first: a missing GPU is reported before anything slow happens
    dev_v, dev_l, _ = _pick("device", values, labs, over, olabels, "cpu")
    device = V.device(dev_v, dev_l)
    dt_v, dt_l, _ = _pick("dtype", values, labs, over, olabels, "float64")
    dtype = V.dtype(dt_v, dt_l)

    scene_entry, shipped, s_spec, sc_l = _scene_entry(values, labs, over, olabels, file_dir, over_dir, sdf_override)
    sugg = shipped.suggestions if shipped is not None else None
    robot, r_spec, rname = _robot(values, labs, over, olabels, file_dir, over_dir, sugg, s_spec)
    request, req_notes = _request(values, labs, over, olabels, file_dir, over_dir, robot, rname)
    start, goal = _start_goal(values, labs, over, olabels, robot, rname, sugg, s_spec, request)

    # settings: checked by their constructors before the scene is built
    layers = defaults.layers(robot, sugg["scene"] if sugg is not None else None)
    p_kw, p_lab = _layered("problem", S.problem_settings(), [(o, p) for o, p, _ in layers], values, labs, over,
                           olabels, "problem setting", paths=S.PROBLEM_PATH_SETTINGS, dirs=(file_dir, over_dir))
    try:
        Problem.check_settings(**p_kw)
    except SettingError as err:
        S.relabel(err, p_lab, "problem")
    pt_v, pt_l, _ = _pick("planner.type", values, labs, over, olabels, "gvi")
    ptype = str(pt_v).strip().lower()
    if ptype not in ("gvi", "gpmp2"):
        V.fail(pt_l, f"unknown planner {pt_v!r}; use gvi (GVI-MP, the default) or gpmp2 (the MAP baseline)")
    gvi_t, gpmp2_t = S.gvi_settings(), S.gpmp2_settings()
    table, other = (gvi_t, ("gpmp2", gpmp2_t)) if ptype == "gvi" else (gpmp2_t, ("gvi", gvi_t))
    pl_layers = ([(o, pl) for o, _, pl in layers] if ptype == "gvi"
                 else [("default", defaults.gpmp2_defaults(robot))])
    pl_kw, pl_lab = _layered("planner", table, pl_layers, values, labs, over, olabels, f"{ptype} planner setting", other)
    planner = _build(GVIPlanner if ptype == "gvi" else GPMP2, pl_kw, pl_lab, "planner")

    sg_v, sg_l, _ = _pick("strategy", values, labs, over, olabels)
    strategy = _parse_strategy(sg_v, sg_l, robot)          # checked under gpmp2 too, but only GVI-MP uses it
    if ptype != "gvi":
        strategy = None
    sd_v, sd_l, _ = _pick("seeds", values, labs, over, olabels, _default_seeds(robot, ptype, strategy))
    seeds = V.integer(sd_v, sd_l, 1, "; the number of differently initialised plans, e.g. seeds: 8")
    if strategy is not None:
        strategy = _build(lambda **kw: replace(strategy, **kw), {"seeds": seeds}, {"seeds": sd_l}, sd_l)
    elif seeds > defaults.MAX_SEEDS:
        V.fail(sd_l, f"must be at most {defaults.MAX_SEEDS:,}, got {seeds:,}; that is more than this planner is meant for")
    rs_v, rs_l, _ = _pick("seed", values, labs, over, olabels, 0)
    seed = V.integer(rs_v, rs_l, 0, "; the random seed of the initial means, e.g. seed: 0")
    th_v, th_l, has_th = _pick("threshold", values, labs, over, olabels)
    threshold = V.positive(th_v, th_l, "; the trajectory distance under which two plans are the same solution") \
        if has_th and th_v is not None else None

    scene = shipped if shipped is not None else _built_scene(scene_entry, s_spec, sc_l, robot, start, goal, sdf_override)
    _check_dimensions(scene, robot, r_spec, rname, sc_l)
    try:
        problem = Problem(robot, scene.sdf, torch.tensor(start, dtype=dtype), torch.tensor(goal, dtype=dtype),
                          dtype=dtype, device=device, warn_collisions=False, **p_kw)
    except SettingError as err:
        S.relabel(err, p_lab, "problem")
    except ValueError as err:
        V.fail("problem", str(err))

    spec = {"robot": plain(r_spec), "scene": plain(scene.spec), "start": start, "goal": goal,
            "problem": plain(p_kw), "planner": {"type": ptype, **plain(pl_kw)}, "seeds": seeds, "seed": seed,
            "threshold": threshold, "strategy": _strategy_spec(strategy), "dtype": str(dtype).replace("torch.", ""),
            "device": str(device)}
    return PlanSetup(problem, planner, robot, scene, seeds, seed, threshold, spec, dtype, device,
                     req_notes + _boundary_warnings(problem, rname), strategy)


def _scene_entry(values, labs, over, olabels, file_dir, over_dir, sdf_override):
    """(entry, the built shipped scene or None, normalised spec, label); a shipped scene supplies
    defaults, so it is looked at before the robot."""
    sc_v, sc_l, has_scene = _pick("scene", values, labs, over, olabels)
    if not has_scene:
        V.fail("", "no scene given: set scene: in the problem file or pass --scene (a shipped name, a scene .yaml, "
                   "an SDF .npz or a mesh); `torch-gvimp scenes` lists the shipped ones")
    if sdf_override is not None and isinstance(sc_v, dict) and "name" not in sc_v:
        s_spec = copy.deepcopy(sc_v)          # a stored grid: its source files need not exist any more
    else:
        s_spec = scene_spec(sc_v, over_dir if "scene" in over else file_dir, sc_l)
    shipped = build_scene(s_spec, sc_l) if "name" in s_spec else None
    return sc_v, shipped, s_spec, sc_l


def _robot(values, labs, over, olabels, file_dir, over_dir, sugg, s_spec):
    rb_v, rb_l, has_robot = _pick("robot", values, labs, over, olabels)
    if has_robot:
        r_spec = robot_spec(rb_v, over_dir if "robot" in over else file_dir, rb_l)
    elif sugg is not None:
        r_spec = {"name": sugg["robot"], **sugg["robot_kwargs"]}
        rb_l = f"scene {s_spec['name']!r}'s robot"
    else:
        from .robots import available
        V.fail("", f"no robot given: set robot: in the problem file or pass --robot (known robots: "
                   f"{', '.join(available())}; or a URDF path)")
    if sugg is not None and "name" in r_spec and r_spec["name"] == sugg["robot"]:
        r_spec = {"name": r_spec["name"], **sugg["robot_kwargs"], **{k: v for k, v in r_spec.items() if k != "name"}}
    opt_labels = {}
    for k, v in over.items():
        if k.startswith("robot."):
            opt = k.split(".", 1)[1]
            if "name" in r_spec and opt in S.urdf_options() and r_spec["name"].startswith("point"):
                V.fail(olabels[k], f"applies to URDF robots only; robot {r_spec['name']!r} is a point robot")
            if "urdf" in r_spec and opt == "radius":
                V.fail(olabels[k], f"applies to point robots only; robot {Path(r_spec['urdf']).name!r} is a URDF arm "
                                   "(its spheres come from spheres: or are fitted)")
            r_spec[opt] = resolve(v, over_dir) if opt in PATH_OPTIONS and isinstance(v, str) else v
            opt_labels[opt] = olabels[k]
    if "radius" in r_spec:
        r_spec["radius"] = V.number(r_spec["radius"], opt_labels.get("radius", f"{rb_l}.radius"))
    return build_robot(r_spec, rb_l, opt_labels), r_spec, robot_label(r_spec)


def _request(values, labs, over, olabels, file_dir, over_dir, robot, rname):
    """(start, goal, their labels) of a MoveIt motion plan request (``request:`` / ``--request``),
    in the robot's planned joints, and the notes on it; (None, []) without one."""
    rq_v, rq_l, has = _pick("request", values, labs, over, olabels)
    if not has or rq_v is None:
        return None, []
    from .scenes.moveit_request import load_motion_plan_request
    if not isinstance(rq_v, str) or not rq_v.strip():
        V.fail(rq_l, f"expected the path of a MoveIt motion plan request YAML file, got {rq_v!r}")
    names = getattr(robot, "joint_names", None)
    if not names:
        V.fail(rq_l, f"names its joints by URDF joint name; robot {rname!r} has no named joints: give start: and "
                     "goal: as vectors instead")
    path = resolve(rq_v.strip(), over_dir if "request" in over else file_dir)
    try:
        req = load_motion_plan_request(path)
        locked = getattr(robot, "locked_joints", None)
        start, s_notes = req.configuration("start", list(names), locked)
        goal, g_notes = req.configuration("goal", list(names), locked)
    except (ValueError, FileNotFoundError) as err:
        V.fail(rq_l, str(err))
    name = Path(path).name
    notes = [f"{name}: {n}" for n in list(req.notes) + s_notes + g_notes]
    return (start, goal, f"{rq_l} ({name}) start", f"{rq_l} ({name}) goal"), notes


def _start_goal(values, labs, over, olabels, robot, rname, sugg, s_spec, request=None):
    pair_v, pair_l, has_pair = _pick("pair", values, labs, over, olabels, 0)
    st_v, st_l, has_start = _pick("start", values, labs, over, olabels)
    go_v, go_l, has_goal = _pick("goal", values, labs, over, olabels)
    if request is not None:             # a MoveIt request; an explicit start: / goal: (or flag) wins over it
        if has_pair:
            V.fail(pair_l, "picks a shipped scene's reference start/goal; drop it when a request gives them")
        if not has_start:
            st_v, st_l, has_start = request[0], request[2], True
        if not has_goal:
            go_v, go_l, has_goal = request[1], request[3], True
    if not (has_start and has_goal):
        if sugg is None:
            missing = " and ".join(k for k, h in (("start", has_start), ("goal", has_goal)) if not h)
            V.fail("", f"no {missing} given: set start: and goal: in the problem file or pass --start/--goal "
                       f"({robot.dof} joint values each for robot {rname!r})")
        pair = V.integer(pair_v, pair_l, 0)
        if pair >= len(sugg["pairs"]):
            V.fail(pair_l, f"scene {s_spec['name']!r} has {len(sugg['pairs'])} reference pair(s); use pair 0..{len(sugg['pairs']) - 1}")
        if not has_start:
            st_v, st_l = sugg["pairs"][pair][0], f"scene {s_spec['name']!r} pair {pair} start"
        if not has_goal:
            go_v, go_l = sugg["pairs"][pair][1], f"scene {s_spec['name']!r} pair {pair} goal"
    elif has_pair:
        V.fail(pair_l, "picks a shipped scene's reference start/goal; drop it when start and goal are given")
    out = []
    for name, v, label in (("start", st_v, st_l), ("goal", go_v, go_l)):
        vals = V.vector(v, label)
        try:
            Problem.check_boundary(robot, name, vals, rname)
        except SettingError as err:
            S.relabel(err, {name: label}, label)
        out.append(vals)
    return out


def _built_scene(entry, s_spec, sc_l, robot, start, goal, sdf_override) -> SceneData:
    """A non-shipped scene (an automatic grid contains the robot at start and goal)."""
    if sdf_override is not None:
        scene = SceneData(sdf_override, s_spec, [], "stored SDF", "SDF stored with the result")
        if "primitives" in s_spec:
            try:                              # geometry for pictures only; a moved mesh just is not drawn
                scene.obstacles, _ = parse_obstacles(s_spec["primitives"].get("obstacles", []), sc_l)
            except (ValueError, FileNotFoundError):
                scene.obstacles = []
        return scene
    with torch.no_grad():
        qs = torch.tensor([start[: robot.dof], goal[: robot.dof]], dtype=torch.float64)
        c = robot.sphere_centers(qs).reshape(-1, robot.workspace_dim)
        r = robot.sphere_radii(c).repeat(2)[:, None]
    pts = torch.cat([c - r, c + r]).tolist()
    return build_scene(s_spec, sc_l, extra_points=pts, dim_hint=robot.workspace_dim)


def _check_dimensions(scene, robot, r_spec, rname, sc_l):
    if scene.sdf.dim == robot.workspace_dim:
        return
    what = f"scene {scene.name!r}"
    fix = (f"pick a {robot.workspace_dim}-D scene" + (" (e.g. wam_desk)" if robot.workspace_dim == 3 else "")
           + f" or a {scene.sdf.dim}-D robot" + (" (point2d, planar_2link)" if scene.sdf.dim == 2 else " (point3d, wam)"))
    if "urdf" in r_spec and scene.sdf.dim == 2:
        fix += "; for a planar URDF arm set workspace_dim: 2 in its robot entry (--workspace-dim 2)"
    V.fail(sc_l, f"{what} is {scene.sdf.dim}-D but robot {rname!r} has its collision spheres in "
                 f"{robot.workspace_dim}-D: {fix}")


def _strategy_spec(strategy):
    """The spec's strategy entry: "plain", or every Strategy field but seeds (so a stored result
    rebuilds with the strategy it ran, whatever the defaults are later)."""
    if strategy is None:
        return "plain"
    return {k: v for k, v in asdict(strategy).items() if k != "seeds"}


def _boundary_warnings(problem, rname) -> list[str]:
    """Messages for a start or goal in collision (a warning, not an error: the plan proceeds)."""
    out = []
    for name, clear in problem.boundary_clearance().items():
        c = float(clear.min())
        if c < 0:
            out.append(f"the {name} configuration is in collision (robot {rname!r}: a sphere is {-c:.4g} inside an "
                       "obstacle); planning anyway (collision_free checks the interior states, not the start and goal)")
    for name, clear in problem.boundary_self_clearance().items():
        c = float(clear.min())
        if c < 0:
            out.append(f"the {name} configuration collides with itself (robot {rname!r}: two of its spheres are "
                       f"{-c:.4g} inside each other); planning anyway")
    return out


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
        known = S.strategy_settings()
        st = {k: v for k, v in st.items() if k in known}
    over["strategy"] = st
    for k, v in spec.get("problem", {}).items():
        over[f"problem.{k}"] = v
    for k, v in spec.get("planner", {}).items():
        if k != "type":
            over[f"planner.{k}"] = v
    labels = {k: f"stored spec {k}" for k in over}
    return load(None, over, labels, sdf=sdf, warn=False)
