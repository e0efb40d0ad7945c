"""The ``torch-gvimp`` command line (also ``python -m torch_gvimp``).

Subcommands::

    torch-gvimp plan [PROBLEM.yaml] [--robot R] [--scene S] [--start ...] [--goal ...] [settings]
                     [--seeds K] [--strategy defaults|plain] [--device cpu|cuda] [--dtype float32|float64]
                     [--out result.npz] [--plot plan.png] [--quiet]
    torch-gvimp show RESULT.npz [--plot out.png]
    torch-gvimp robots
    torch-gvimp scenes
    torch-gvimp spheres ARM.urdf --out spheres.yaml
    torch-gvimp view RESULT.npz [--port P] [--host H] [--snapshot out.png]      (torch_gvimp/viewer/cli.py)
    torch-gvimp export RESULT.npz --out traj.csv|.json|.yaml [--rate 100] [--samples K] [--seed S]

Bad input ends with exit status 2 and one line ``torch-gvimp: error: <what is wrong>; <fix>`` on
stderr (``--debug`` shows the traceback instead). The problem-file format is in
``docs/problem-format.md``.
"""
from __future__ import annotations

import argparse
import os
import re
import sys
import textwrap
import time
import warnings

from .viewer.cli import add_commands as _viewer_commands

__all__ = ["main", "build_parser", "register_command", "COMMANDS"]

PROG = "torch-gvimp"

# flag → (setting key, help); values stay text here and are checked by problem_file, so a bad
# flag and a bad file entry get the same one-line message
SETTING_FLAGS = [
    ("--robot", "robot", "shipped robot name (see `torch-gvimp robots`) or path/to/arm.urdf"),
    ("--spheres", "robot.spheres", "sphere file (YAML link: [[x, y, z, r], ...]) for a URDF robot"),
    ("--radius", "robot.radius", "sphere radius of a point robot"),
    ("--workspace-dim", "robot.workspace_dim", "2 for a planar URDF arm (z dropped), else 3"),
    ("--base-link", "robot.base_link", "URDF robot: root link of the planning chain (default: the URDF's root)"),
    ("--end-link", "robot.end_link", "URDF robot: last link of the planning chain; joints past it (fingers, tools) "
                                     "are locked but keep colliding"),
    ("--scene", "scene", "shipped scene name (see `torch-gvimp scenes`), scene.yaml, sdf.npz or a mesh (.stl, ...)"),
    ("--pair", "pair", "reference start/goal pair of a shipped scene (default 0)"),
    ("--n-states", "problem.n_states", "support states N (>= 3)"),
    ("--total-time", "problem.total_time", "trajectory duration in seconds"),
    ("--qc", "problem.qc", "GP prior noise scale (Qc = qc·I)"),
    ("--sigma-obs", "problem.sigma_obs", "obstacle factor variance σ_obs"),
    ("--epsilon", "problem.epsilon", "hinge safety distance ε"),
    ("--epsilon-fade", "problem.epsilon_fade", "share of the duration over which ε fades in from a tight start or "
                                               "goal (0: none)"),
    ("--boundary-cov", "problem.boundary_cov", "start/goal covariance scale"),
    ("--interpolation", "problem.interpolation", "GP-interpolated collision states per segment"),
    ("--planner", "planner.type", "gvi (GVI-MP, default) or gpmp2 (MAP baseline)"),
    ("--iterations", "planner.iterations", "iterations"),
    ("--temperature", "planner.temperature", "GVI: temperature of the first phase"),
    ("--high-temperature", "planner.high_temperature", "GVI: temperature of the re-planning phase"),
    ("--low-temp-iterations", "planner.low_temp_iterations", "GVI: iterations at the low temperature"),
    ("--step-size", "planner.step_size", "GVI: step size γ in (0, 1]"),
    ("--backtracks", "planner.backtracks", "GVI: step sizes tried per iteration"),
    ("--init-precision", "planner.init_precision", "GVI: initial precision Λ₀ = value·I"),
    ("--quadrature", "planner.quadrature", "GVI: gh<degree> (e.g. gh6), sparse<level> (e.g. sparse2) or sphere3"),
    ("--hessian", "planner.hessian", "GVI: psd (default) or stein"),
    ("--damping", "planner.damping", "GPMP2: initial Levenberg–Marquardt damping"),
    ("--seeds", "seeds", "K differently initialised plans solved in one batch, ranked and grouped (default: 4 for "
                         "URDF arms under the default strategy, else 1)"),
    ("--strategy", "strategy", "GVI: defaults (the default: torch_gvimp.defaults.plan_with_defaults, K seeds, own "
                               "dense collision check, polish, restarts, MAP rescue) or plain (one batched solve)"),
    ("--seed", "seed", "random seed of the initial means (default 0)"),
    ("--threshold", "threshold", "trajectory distance under which two plans are the same solution"),
    ("--device", "device", "cpu (default) or cuda"),
    ("--dtype", "dtype", "float64 (default) or float32"),
]


#: functions add(subparsers, add_debug) that add a subcommand (its parser calls
#: ``set_defaults(func=...)``, a function of the parsed args returning the exit status)
COMMANDS = []


def register_command(add):
    """Add a subcommand: ``add(subparsers, add_debug)`` creates its parser (see :data:`COMMANDS`);
    its errors get the same one-line treatment as the built-in commands."""
    if add not in COMMANDS:
        COMMANDS.append(add)
    return add


register_command(_viewer_commands)       # view, export (torch_gvimp.viewer; viser loads on first use)

_NUMBER_LIST = re.compile(r"^\[?\s*-[\d.][^\s]*,")


def _join_negative_lists(argv):
    """``--start -7,-5`` → ``--start=-7,-5``: argparse takes a token that begins with a minus and
    is not a plain negative number for an option, so a comma list of numbers that begins with a
    minus sign is joined to its flag."""
    out = list(argv)
    for i in range(len(out) - 1):
        if out[i] in ("--start", "--goal") and _NUMBER_LIST.match(out[i + 1]):
            out[i:i + 2] = [f"{out[i]}={out[i + 1]}", None]
    return [a for a in out if a is not None]


def _add_debug(p, default=argparse.SUPPRESS):
    p.add_argument("--debug", action="store_true", default=default, help="show the traceback of an error")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG, description="Gaussian variational inference motion planning (GVI-MP) with a GPMP2 baseline.",
        epilog="Problem files: docs/problem-format.md. Example: torch-gvimp plan --scene narrow_gap --seeds 8 "
               "--plot plan.png")
    _add_debug(parser, default=False)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("plan", help="plan from a problem file and/or flags",
                       description="Plan from a YAML problem file and/or flags (flags override the file). "
                                   "Without a file, --scene plus (for non-shipped scenes) --robot, --start and "
                                   "--goal (or a MoveIt --request) are needed; a shipped scene brings its robot, reference start/goal "
                                   "and suggested settings (for 3-D arms the tuned defaults of "
                                   "torch_gvimp/defaults.py win over them). GVI-MP runs the multi-stage "
                                   "plan of torch_gvimp.defaults.plan_with_defaults unless --strategy plain.")
    p.add_argument("problem", nargs="?", help="YAML problem file (see docs/problem-format.md)")
    for flag, key, text in SETTING_FLAGS:
        p.add_argument(flag, dest="set:" + key, metavar=flag.lstrip("-").replace("-", "_").upper(), help=text)
    for name in ("start", "goal"):
        p.add_argument(f"--{name}", nargs="+", metavar="Q",
                       help=f"{name} configuration: numbers separated by spaces or commas, e.g. --{name} -7 -5, "
                            f"--{name} -7,-5, --{name}=-7,-5 or --{name} \"[-7, -5]\"")
    p.add_argument("--request", metavar="REQUEST.yaml",
                   help="MoveIt motion plan request (moveit_msgs/MotionPlanRequest YAML, e.g. a MotionBenchMaker "
                        "request file): start from its start_state, goal from its joint goal_constraints, by joint "
                        "name (--start/--goal win over it)")
    p.add_argument("--lock", action="append", metavar="JOINT=VALUE",
                   help="lock a URDF joint that is not planned at VALUE (rad or m), e.g. --lock panda_finger_joint1=0.04; "
                        "repeat for more joints (the file's robot.locked_joints)")
    p.add_argument("--out", metavar="RESULT.npz", help="write the result here (and a .json summary next to it)")
    p.add_argument("--json", metavar="SUMMARY.json", help="write the JSON summary here instead of next to --out")
    p.add_argument("--plot", metavar="PLAN.png", help="draw the plans and the cost history here")
    p.add_argument("--samples", type=int, default=5, help="trajectories sampled from q per drawn solution (default 5)")
    p.add_argument("--quiet", action="store_true", help="no progress bar, notes or solution table (warnings and errors still show)")
    _add_debug(p)
    p.set_defaults(func=cmd_plan)

    s = sub.add_parser("show", help="summarise and re-plot a saved result",
                       description="Summarise a result written by `plan --out` and optionally draw it again.")
    s.add_argument("result", help="result .npz file")
    s.add_argument("--plot", metavar="OUT.png", help="draw the plans and the cost history here")
    s.add_argument("--samples", type=int, default=5, help="trajectories sampled per drawn solution (default 5)")
    _add_debug(s)
    s.set_defaults(func=cmd_show)

    r = sub.add_parser("robots", help="list the shipped robots", description="List the shipped robots.")
    _add_debug(r)
    r.set_defaults(func=cmd_robots)
    c = sub.add_parser("scenes", help="list the shipped scenes", description="List the shipped scenes.")
    _add_debug(c)
    c.set_defaults(func=cmd_scenes)

    f = sub.add_parser("spheres", help="fit collision spheres to a URDF and save them",
                       description="Fit covering collision spheres to the collision geometry of a URDF and write "
                                   "them as a sphere file (YAML link: [[x, y, z, r], ...]) for robot: {urdf, spheres}.")
    f.add_argument("urdf", help="the URDF file")
    f.add_argument("--out", metavar="SPHERES.yaml", help="output sphere file (default: <urdf name>.spheres.yaml here)")
    f.add_argument("--tolerance", default="0.005", help="surface points may lie this far (m) outside the spheres")
    f.add_argument("--max-spheres", default="12", help="at most this many spheres per link")
    f.add_argument("--mesh-dir", help="folder for package:// and relative mesh paths")
    _add_debug(f)
    f.set_defaults(func=cmd_spheres)

    for add in COMMANDS:                 # subcommands added by other modules (register_command)
        add(sub, _add_debug)
    # `dataset` has its own parser (torch_gvimp.distributed); listed here for --help
    sub.add_parser("dataset", add_help=False,
                   help="plan many problems from a JSONL file in shards, on Ray workers when Ray is installed "
                        "(torch-gvimp dataset problems.jsonl --out DIR --workers K [--address ray://...])")
    return parser


# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------

def _say(text="", file=None):
    print(text, file=file or sys.stdout, flush=True)


def _warn_lines(caught):
    seen = set()
    for w in caught:
        msg = " ".join(str(w.message).split())
        if msg not in seen:
            seen.add(msg)
            _say(f"{PROG}: warning: {msg}", sys.stderr)


def _tokens(values):
    out = []
    for v in values:
        out += [t for t in v.replace("[", " ").replace("]", " ").replace(",", " ").split() if t]
    return out


def _overrides(args):
    over, labels = {}, {}
    for flag, key, _ in SETTING_FLAGS:
        v = getattr(args, "set:" + key)
        if v is not None:
            over[key], labels[key] = v, flag
    for name in ("start", "goal"):
        v = getattr(args, name)
        if v is not None:
            over[name], labels[name] = _tokens(v), f"--{name}"
    if args.request is not None:
        over["request"], labels["request"] = args.request, "--request"
    if args.lock:
        over["robot.locked_joints"], labels["robot.locked_joints"] = _locks(args.lock), "--lock"
    return over, labels


def _locks(items) -> dict:
    """``["j1=0.04", "j2=0"]`` → ``{"j1": 0.04, "j2": 0.0}`` (URDFRobot checks names and limits)."""
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            if not sep or not name.strip():
                raise ValueError
            out[name.strip()] = float(value)
        except ValueError:
            raise ValueError(f"--lock: expected JOINT=VALUE with a number, e.g. --lock panda_finger_joint1=0.04, "
                             f"got {item!r}") from None
    return out


class _Progress:
    """tqdm bar over iterations: best total objective and the temperature phase.

    A multi-stage plan (torch_gvimp.defaults.plan_with_defaults) calls the planner's callback in
    every planning round (each starts again at iteration 0); the bar then names the restart and
    grows by that round's iterations. Its polish and MAP-rescue steps run without a callback and are
    not counted."""

    def __init__(self, planner, batch, enabled, rounds=1):
        self.bar = None
        self.planner = planner
        self.batch = batch
        self.rounds = max(1, int(rounds))
        self.round = 0
        self.seen = 0
        if enabled:
            from tqdm.auto import tqdm
            self.bar = tqdm(total=planner.iterations, desc=self._desc(), unit="it", file=sys.stderr, leave=False,
                            dynamic_ncols=True)

    def _desc(self):
        plans = f"{self.batch} plan{'s' * (self.batch > 1)}"
        if self.round == 0:
            return f"GVI-MP ({plans})"
        return f"GVI-MP restart {self.round} of at most {self.rounds - 1} ({plans})"

    def __call__(self, it, mean, prec, ev):
        if self.bar is None:
            return
        if it == 0 and self.seen:                 # a new planning round of a multi-stage plan
            self.round += 1
            self.bar.total = self.bar.n + self.planner.iterations
            self.bar.set_description_str(self._desc(), refresh=False)
        self.seen += 1
        T = self.planner.temperature_at(it)
        phase = "low" if self.planner.high_temperature is not None and it < self.planner.low_temp_iterations else (
            "high" if self.planner.high_temperature is not None else "fixed")
        total = ev.costs["total"]
        best = float(total[total.isfinite()].min()) if bool(total.isfinite().any()) else float("nan")
        self.bar.set_postfix_str(f"phase {phase} T={T:g}, best total {best:.5g}")
        self.bar.update(1)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _fmt_costs(costs):
    keys = [k for k in ("prior", "collision", "entropy") if k in costs] + \
           [k for k in costs if k not in ("prior", "collision", "entropy", "total")]
    return ", ".join(f"{k} {costs[k]:.4g}" for k in keys) + f"; total {costs['total']:.4g}"


def _yes(b):
    return "yes" if b else "no"


def _describe_spec(spec):
    if spec is None:
        return "a problem", "a robot"
    sc, rb = spec.get("scene", {}), spec.get("robot", {})
    scene = sc.get("name") or (os.path.basename(sc["sdf"]) if "sdf" in sc else None) or \
        (os.path.basename(sc["source"]) if sc.get("source") else "an inline scene")
    field = (sc.get("primitives") or {}).get("field")
    if field in ("grid", "exact"):              # which field the scene was planned on
        scene += " (field: exact primitive distances, no grid)" if field == "exact" else " (field: SDF grid)"
    robot = rb.get("name") or (os.path.basename(rb["urdf"]) if "urdf" in rb else "a robot")
    return scene, robot


def _own_check_failure(result, b):
    """What the planner's own check found wrong with plan b (results with a PlanReport)."""
    report = result.report
    strat = report.strategy
    out = []
    if b < len(report.checks):
        check = report.checks[b]
        c = check.clearance
        cell = float(getattr(getattr(result.problem, "sdf", None), "cell_size", 0.0) or 0.0)
        margin = float(strat.get("check_margin", 0.0)) * cell
        if c < 0:
            out.append(f"worst penetration {-c:.3g} (own-check clearance {c:.3g})")
        elif c < margin:
            out.append(f"own-check clearance {c:.3g}, under its margin {margin:.3g}")
        else:
            out.append(f"own-check clearance {c:.3g}")
        if check.limit_violation > float(strat.get("limit_tol", 0.0)):
            out.append(f"a joint {check.limit_violation:.3g} rad outside its limits")
        if check.self_clearance is not None:
            s = check.self_clearance
            out.append(f"self clearance {s:.3g}" + (f" (two of the robot's own spheres {-s:.3g} inside each other)"
                                                    if s < 0 else ""))
    if not report.boundary_clear:
        out.append(_boundary_failure(result.problem))
    return "; ".join(out) or "see result.report.checks"


def _strict_self(result, b):
    """", self clearance X" of plan b on the problem's strict check, or "" without self-collision."""
    import torch
    problem = getattr(result, "problem", None)
    if getattr(problem, "self_collision_factor", None) is None:
        return ""
    with torch.no_grad():
        c = float(problem.self_clearance(result.mean[b: b + 1].to(problem.dtype))[0])
    return f", self clearance {c:.3g}"


def _boundary_failure(problem):
    """Which of the start and goal collides, and with what (an obstacle, the robot itself)."""
    what = []
    parts = (("is in collision", "clearance", getattr(problem, "boundary_clearance", dict)),
             ("collides with itself", "self clearance", getattr(problem, "boundary_self_clearance", dict)))
    for verb, label, get in parts:
        for name, c in get().items():
            c = float(c.min())
            if c < 0:
                what.append(f"the {name} {verb} ({label} {c:.3g})")
    if not what:
        return "the start or the goal itself is in collision, so no plan can pass"
    return " and ".join(what) + ", so no plan can pass"


def _stages_text(result):
    stages = result.report.stages if result.report is not None else ()
    if not stages:
        return None
    from .defaults import SEARCH_STAGES

    def item(i, s):
        if s.stage == "global search":        # a path was found when the global round's GVI stage follows
            found = i + 1 < len(stages) and stages[i + 1].stage.startswith("global")
            return f"{s.stage} ({s.seconds:.2f} s, {'paths found' if found else 'no path found'})"
        if s.stage in SEARCH_STAGES:
            return f"{s.stage} ({s.iterations} it, {s.seconds:.2f} s)"
        if s.rows[1] > s.rows[0]:
            return f"{s.stage} ({s.iterations} it, {s.passed} of {s.rows[1] - s.rows[0]} passing)"
        return f"{s.stage} (none passing, not kept)"
    items = [item(i, s) for i, s in enumerate(stages)]
    return "Stages of torch_gvimp.defaults.plan_with_defaults: " + ", ".join(items) + "."


def _summary(result, solutions, spec, files, threshold, device=None, hint=True):
    """One paragraph: what was planned, the best plan's outcome and costs, where files went.

    For a multi-stage plan the plan handed out is ``result.report.best_index`` (solutions[0]); when
    no plan passed the planner's own check (``report.passed`` False) it is reported as failed
    with the worst penetration, never as a success."""
    scene, robot = _describe_spec(spec)
    B, N, _ = result.mean.shape
    ptype = (spec or {}).get("planner", {}).get("type", result.settings.get("planner", "gvi"))
    name = "GPMP2" if ptype == "gpmp2" else "GVI-MP"
    dev = device or (spec or {}).get("device", "cpu")
    dtype = str(result.mean.dtype).replace("torch.", "")
    best = solutions[0] if solutions else None
    report = result.report if result.report is not None and len(result.report.checks) == B else None
    passed = None if report is None else report.passed
    stage_list = report.stages if report is not None else ()
    from .defaults import SEARCH_STAGES      # the MAP's LM iterations show in its own stage, not in this count
    its = sum(s.iterations for s in stage_list if s.stage not in SEARCH_STAGES) if stage_list else result.iterations
    its_text = f"{its} iteration{'s' * (its != 1)}" + (" over all stages" if len(stage_list) > 1 else "")
    parts = [f"{name} planned {scene} for robot {robot}: {B} plan{'s' * (B > 1)} of {N} support states, "
             f"{its_text} in {result.wall_time:.2f} s on {dev} ({dtype})."]
    stages = _stages_text(result)
    if stages:
        parts.append(stages)
    if best is not None:
        b = _as_dict(best)
        cp = report.strategy.get("check_points", 10) if report is not None else 10
        if passed is False:
            n_ok = sum(report.column("passed"))
            why = ("no plan passed it, this is the lowest total objective of the last stage" if n_ok == 0 else
                   f"{n_ok} other plan{'s' * (n_ok > 1)} passed it, but the strategy's select picked the lowest "
                   "total objective of the last stage")
            text = (f"Best plan {b['index']}: FAILED the planner's own collision check (the mean at {cp} GP-interpolated "
                    f"states per segment against the scene's SDF and the joint limits): {why}, with "
                    f"{_own_check_failure(result, b['index'])}. "
                    f"The problem's strict sphere check: clearance {b['clearance']:.3g}{_strict_self(result, b['index'])}")
        else:
            text = (f"Best plan {b['index']}: collision free {_yes(b['collision_free'])} (strict sphere check, clearance "
                    f"{b['clearance']:.3g}{_strict_self(result, b['index'])})")
            if passed:
                chk = report.checks[b["index"]]
                c, sc = chk.clearance, chk.self_clearance
                text += (f"; it passed the planner's own check ({cp} GP-interpolated states per segment, joint limits"
                         + (f", clearance {c:.3g}" if c is not None else "")
                         + (f", self clearance {sc:.3g}" if sc is not None else "") + ")")
        if b.get("centre_clear") is not None:
            drop = b.get("collision_drop")
            ok = bool(b.get("centre_clear")) and drop is not None and drop >= 0.9
            verdict = (f"criterion met {_yes(ok)}" if passed is False else f"success {_yes(ok or b['collision_free'])}")
            text += (f"; 2-D point-robot criterion (SPEC §4): centre path clear {_yes(b['centre_clear'])}, obstacle "
                     f"cost at the mean {100 * drop:.0f} % below the straight line, {verdict}")
        temp = f" at T = {result.temperature:g}" if ptype != "gpmp2" else " (MAP cost; entropy reported apart)"
        parts.append(text + f". Costs{temp}: {_fmt_costs(b['costs'])}.")
        if B > 1:
            order = ("with the plan handed out first, then the plans that pass the own check, each group by total "
                     "objective" if passed is not None else "by total objective")
            parts.append(f"{len(solutions)} distinct solution{'s' * (len(solutions) > 1)} "
                         f"(plans closer than {threshold:.3g} grouped), ranked {order}.")
    written = [f for f in files if f]
    if written:
        parts.append("Wrote " + ", ".join(written) + ".")
    elif hint:
        parts.append("No files written (use --out result.npz and --plot plan.png).")
    return textwrap.fill(" ".join(parts), width=100)


def _as_dict(s):
    return s.to_dict() if hasattr(s, "to_dict") else dict(s)


def _table(solutions):
    lines = []
    for s in map(_as_dict, solutions):
        extra = ""
        if s.get("centre_clear") is not None:
            extra = f", centre path clear {_yes(s['centre_clear'])}"
        if s.get("own_check") is not None:
            extra += f", own check {'passed' if s['own_check'] else 'FAILED'}"
        kind = f", init {s['kind']}" if s.get("kind") else ""
        lines.append(f"  #{s['rank']} plan {s['index']} ({len(s['members'])} plan{'s' * (len(s['members']) > 1)}{kind}): "
                     f"{_fmt_costs(s['costs'])}; collision free {_yes(s['collision_free'])}{extra}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# commands
# ---------------------------------------------------------------------------------------------

def cmd_plan(args) -> int:
    from . import explore, problem_file, workflow
    from .io import save_result, summary_path, write_summary
    if args.problem is None:          # `plan --goal 1 2 problem.yaml`: --goal took the file name too
        for name in ("goal", "start"):
            vals = getattr(args, name)
            if vals and vals[-1].lower().endswith((".yaml", ".yml")):
                args.problem = vals.pop()
                break
    over, labels = _overrides(args)
    if args.problem is None and "scene" not in over:
        raise ValueError("nothing to plan: give a problem file (torch-gvimp plan problem.yaml) or at least --scene "
                         "(see `torch-gvimp scenes` and docs/problem-format.md)")
    if args.samples < 0:
        raise ValueError(f"--samples must be >= 0, got {args.samples}")
    for flag, path in (("--out", args.out), ("--json", args.json), ("--plot", args.plot)):
        if path is not None:
            folder = os.path.dirname(os.path.abspath(path))
            if not os.path.isdir(folder):
                raise FileNotFoundError(f"{flag}: the folder {folder} does not exist; create it or pick another path")
    if args.plot is not None:
        ext = os.path.splitext(args.plot)[1].lower()
        if ext not in (".png", ".pdf", ".svg", ".jpg", ".jpeg"):
            raise ValueError(f"--plot: cannot tell the picture format from {args.plot!r}; end the name with .png, .pdf or .svg")
    if not args.quiet:
        problem_file.set_note(lambda text: _say(f"{PROG}: {text}", sys.stderr))
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            setup = problem_file.load(args.problem, over, labels)
    finally:
        problem_file.set_note(None)
    _warn_lines(caught)
    K = setup.seeds
    rounds = setup.strategy.restarts + 1 if setup.strategy_name == "defaults" else 1
    bar = _Progress(setup.planner, K, enabled=not args.quiet and setup.planner_type == "gvi", rounds=rounds)
    if setup.planner_type == "gpmp2" and not args.quiet:
        _say(f"GPMP2: solving {K} plan{'s' * (K > 1)} ...", sys.stderr)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            result = workflow.solve(setup, callback=bar)
        finally:
            bar.close()
    _warn_lines(caught)
    kinds = explore.result_kinds(result, K, setup.init_kinds())
    threshold = setup.threshold if setup.threshold is not None else explore.default_threshold(setup.problem)
    solutions = explore.rank(result, threshold, kinds)
    files = []
    if args.out:
        json_path = args.json or summary_path(args.out)
        save_result(result, args.out, solutions=solutions, summary=json_path)
        files += [args.out, json_path]
    elif args.json:
        write_summary(result, args.json, solutions=solutions, spec=setup.spec)
        files.append(args.json)
    if args.plot:
        from .figures import save_plan_figure
        save_plan_figure(result, args.plot, scene=setup.scene, solutions=solutions, samples=args.samples,
                         seed=setup.seed)
        files.append(args.plot)
    _say(_summary(result, solutions, setup.spec, files, threshold))
    if result.mean.shape[0] > 1 and not args.quiet:
        _say(_table(solutions))
    return 0


def cmd_show(args) -> int:
    from . import explore
    from .workflow import load_result
    if args.samples < 0:
        raise ValueError(f"--samples must be >= 0, got {args.samples}")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = load_result(args.result)
    _warn_lines(caught)
    spec = result.settings.get("spec") or result.meta.get("spec")
    threshold = None
    solutions = result.solutions
    if result.problem is not None:
        threshold = (spec or {}).get("threshold") or explore.default_threshold(result.problem)
        K = (spec or {}).get("seeds")
        kinds = None
        if isinstance(K, int) and 1 <= K <= result.mean.shape[0] and (K == result.mean.shape[0] or result.report is not None):
            kinds = explore.result_kinds(result, K)
        solutions = explore.rank(result, threshold, kinds)
    elif args.plot:
        raise ValueError(f"{args.result}: cannot draw it: its problem could not be rebuilt (see the warning above); "
                         "restore the robot/scene files it names and try again")
    files = []
    if args.plot:
        ext = os.path.splitext(args.plot)[1].lower()
        if ext not in (".png", ".pdf", ".svg", ".jpg", ".jpeg"):
            raise ValueError(f"--plot: cannot tell the picture format from {args.plot!r}; end the name with .png, .pdf or .svg")
        from .figures import save_plan_figure
        save_plan_figure(result, args.plot, scene=result.scene, solutions=solutions, samples=args.samples)
        files.append(args.plot)
    version = result.meta.get("torch_gvimp_version", "?")
    _say(f"{args.result}: torch_gvimp {version} result.")
    if solutions:
        _say(_summary(result, solutions, spec, files, threshold or 0.0, hint=False))
        if result.mean.shape[0] > 1:
            _say(_table(solutions))
    else:
        _say(f"{result.mean.shape[0]} plan(s), costs: " + ", ".join(
            f"{k} {[round(float(x), 4) for x in v]}" for k, v in result.costs.items()))
        if files:
            _say("Wrote " + ", ".join(files) + ".")
    return 0


def cmd_robots(args) -> int:
    from .robots import available
    items = available()
    width = max(map(len, items)) + 2
    for name, desc in items.items():
        _say(f"{name:<{width}}{desc}")
    return 0


def cmd_scenes(args) -> int:
    from .scenes import available
    from .scenes.registry import _SPECS
    items = available()
    width = max(map(len, items)) + 2
    for name, desc in items.items():
        robot = _SPECS.get(name, {}).get("robot")
        tag = f"[{robot}] " if robot else ""
        _say(f"{name:<{width}}{tag}{desc}")
    return 0


def cmd_spheres(args) -> int:
    from .config import values as V
    from .config.robots import build_robot, robot_spec
    from .files import atomic_path
    tol = V.positive(args.tolerance, "--tolerance", "; surface points may lie this far (m) outside, e.g. 0.005")
    kmax = V.integer(args.max_spheres, "--max-spheres", 1, "; spheres per link, e.g. 12")
    if not args.urdf.lower().endswith((".urdf", ".xml")) and not os.path.isfile(args.urdf):
        raise FileNotFoundError(f"URDF file not found: {args.urdf}; give the path of the arm's .urdf file")
    spec = robot_spec(os.path.abspath(args.urdf), os.getcwd(), args.urdf)
    spec = {"urdf": spec["urdf"], "fit_tolerance": tol, "max_spheres_per_link": kmax}
    if args.mesh_dir:
        spec["mesh_dir"] = os.path.abspath(args.mesh_dir)
    out = args.out or (os.path.splitext(os.path.basename(args.urdf))[0] + ".spheres.yaml")
    folder = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"--out: the folder {folder} does not exist; create it or pick another path")
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = build_robot(spec, args.urdf)
    _warn_lines(caught)
    dt = time.perf_counter() - t0

    with atomic_path(out) as tmp:
        robot.save_spheres(tmp)
    counts = {k: len(v) for k, v in robot.spheres.items()}
    _say(f"Fitted {sum(counts.values())} spheres on {len(counts)} link(s) of {os.path.basename(args.urdf)} "
         f"(tolerance {tol:g} m, at most {kmax} per link) in {dt:.1f} s: "
         + ", ".join(f"{k} {v}" for k, v in counts.items()) + f". Wrote {out}; use it as "
         f"robot: {{urdf: {args.urdf}, spheres: {out}}}.")
    from .robots import self_pairs as sp
    if sp.supports_self_collision(robot):          # the skipped self-collision pairs, beside the spheres
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            pairs = sp.compute_pairs(robot)
        _warn_lines(caught)
        srdf = sp.srdf_path_for(out)
        with atomic_path(str(srdf)) as tmp:
            sp.save_srdf(tmp, pairs, robot.urdf.robot.name or "robot")
        _say(f"Self-collision: {len(pairs.link_pairs)} link pair(s), {pairs.num_pairs} sphere pair(s) checked; "
             f"the {len(pairs.disabled)} skipped pair(s) written to {srdf} (read with the sphere file).")
    return 0


# ---------------------------------------------------------------------------------------------

def _one_line(err) -> str:
    text = " ".join(str(err).split())
    if isinstance(err, FileNotFoundError) and err.filename and str(err.filename) not in text:
        text = f"{text}: {err.filename}"
    if not text:
        text = type(err).__name__
    return text


def main(argv=None) -> int:
    """Run the command line; returns the exit status (0 ok, 2 bad input, 130 interrupted)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == "dataset":
        from .distributed import dataset_main
        return dataset_main(argv[1:])
    parser = build_parser()
    args = parser.parse_args(_join_negative_lists(argv))
    if getattr(args, "func", None) is None:
        parser.print_help(sys.stderr)
        return 2
    debug = bool(getattr(args, "debug", False))
    import yaml
    try:
        return args.func(args)
    except BrokenPipeError:          # output piped into e.g. `head`, which has quit
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
    except KeyboardInterrupt:
        if debug:
            raise
        _say(f"{PROG}: interrupted; no result was written (files are written atomically, at the end)", sys.stderr)
        return 130
    except (ValueError, FileNotFoundError, yaml.YAMLError, OSError) as err:
        if debug:
            raise
        _say(f"{PROG}: error: {_one_line(err)}", sys.stderr)
        return 2
    except Exception as err:  # a bug: say so, point at --debug
        if debug:
            raise
        _say(f"{PROG}: internal error: {type(err).__name__}: {_one_line(err)} (run again with --debug for the "
             "traceback and please report it)", sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
