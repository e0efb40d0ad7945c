"""Library defaults per robot, and the multi-stage GVI-MP plan that ``torch-gvimp plan`` runs.

Chosen with ``scripts/success_rate.py`` (issue 8) on hard random problems: start and goal drawn
inside 90 % of the joint limits, both 5 cm clear, the straight line between them in collision;
success judged independently of the planner (exact box distances at 10 GP-interpolated states per
segment, and the joint limits). ``docs/success-rate.md`` has the tables and the ablation behind
each choice.

Robots come in three kinds (:func:`robot_kind`): ``"point"`` (a :class:`~torch_gvimp.PointRobot`),
``"arm2d"`` (an arm in the plane, e.g. ``planar_2link``) and ``"arm3d"`` (any other arm, e.g.
``wam``). Every function takes a robot object or a shipped robot name. :data:`KINDS` is the one
table of defaults per kind; :func:`layers` says how a shipped scene's suggestions stack on it.

- :func:`problem_defaults` → :class:`~torch_gvimp.Problem` keyword arguments,
- :func:`planner_defaults` → :class:`~torch_gvimp.GVIPlanner` keyword arguments,
- :func:`default_seeds` → K, :func:`strategy_defaults` → the :class:`Strategy` below,
- :func:`gpmp2_defaults` → :class:`~torch_gvimp.GPMP2` keyword arguments (the MAP baseline),
- :func:`plan_with_defaults` → the plan:

1. K seeds in one batch (:func:`torch_gvimp.seeds.for_strategy`): the straight line, GP-bridge perturbations and GP
   means through random via-points, each pulled inside the joint limits; one ``solve``;
2. the planner's own dense check (:func:`own_check`): each mean GP-interpolated at 10 states per
   segment, every sphere against the problem's SDF grid, every joint against its limits, and
   with self-collision every checked sphere pair and every sphere against the links the robot
   models exactly;
3. if no seed passes: a short polish of the batch with GP-interpolated collision factors (they
   see obstacles between support states), then the check again;
4. if still none passes (``global_seeds``): a round from K collision-free paths of a batched
   RRT-Connect on the sphere model (:func:`torch_gvimp.seeding.global_seed_means`; at most
   ``global_searches`` searched, the rest perturbations of them), planned at a
   tight initial covariance and polished; if GVI-MP leaves the found way, the RRT means themselves
   are own-checked as that round's candidates (with ``global_path_before_polish``, the 3-D
   arms' default, before the polish, which then runs only when none of them passes);
   then, while none passes, up to ``restarts`` more rounds of K fresh seeds (steps 1–3);
5. if still none passes (``map_rescue``): a Laplace-initialised stage: the MAP of the same factor
   graph by Levenberg–Marquardt (:class:`~torch_gvimp.GPMP2` with the kind's
   :func:`gpmp2_defaults`) from round 0's seeds, then GVI steps from μ = MAP, Λ = its
   Gauss–Newton Hessian / T; if those leave the MAP and fail, the MAP means themselves are
   own-checked as the stage's candidates. With ``map_first`` this stage takes the place of round
   0's polish (step 3), before the global round; with ``map_before_plan`` (the 3-D arms' default)
   it runs first of all, from round 0's seeds, and steps 1–4 follow only when it fails, with
   ``global_after_map`` (the 3-D arms' default too) the global round of step 4 first;
6. the plan handed out (``result.report.best_index``, a :class:`~torch_gvimp.result.PlanReport`) is the lowest total objective V among the
   seeds that pass the own check (the paper's risk measure, restricted to plans the planner itself
   finds collision free), else the lowest V of the last stage, reported as failed;
7. a plan that passed is refined (``refine_iterations`` > 0, the 3-D arms' default): a few GVI
   steps from its (μ, Λ) at a smaller hinge ε and a lower temperature, which relax the mean toward
   the GP prior's smooth path where the scene leaves room; the refined plan is handed out when it
   passes the own check too, else the unrefined one;
8. a plan that passed is straightened when ``straighten`` > 0 (the 3-D arms' default): its mean
   moves toward the GP prior's mean (the smoothest trajectory between the ends) as far as the own
   check passes (near a tight end leaving the contact as steeply as the plan does, not sliding
   along it: ``straighten_slope``),
   trying ``straighten`` steps of that segment (the whole way first, then the others in one
   batch); the obstacle hinge's ε keeps GVI-MP's mean bent away from walls that the straight path
   clears;
9. the mean handed out is set onto the joint limits wherever it leaves them by at most
   ``limit_tol`` (MoveIt's enforceBounds; a plan to a goal on a limit otherwise ends a few 1e-6 rad
   past it), and the row handed out is own-checked again when that moved it.

Steps 3–5 run only when needed, so a typical plan costs one batched solve; no step starts after
``time_budget`` seconds, and a running step stops at the end of the iteration that crosses it. A
tight start or goal (its spheres in contact with the scene or with each other by at most
``boundary_depth``) gets every step, and the own check lets each sphere near it come no nearer to
the scene than it is at that end. The own check uses only
what the planner has (its SDF grid, the robot's limits), never the boxes a benchmark checks with.
"""
from __future__ import annotations

import copy
import time
from dataclasses import asdict, dataclass, field, fields, replace
from typing import NamedTuple

import torch

from . import checks
from .factors import Taps
from .gvi import GVIPlanner
from .result import OwnCheck, PlanReport, PlanResult, Stage
from .seeds import for_strategy

__all__ = ["robot_kind", "KINDS", "layers", "problem_defaults", "planner_defaults", "default_seeds",
           "strategy_defaults", "gpmp2_defaults", "Strategy", "plan_with_defaults", "own_check", "CheckBatch", "dense_states",
           "with_interpolation", "warm_up", "sphere_margins"]


@dataclass(frozen=True)
class Strategy:
    """The stages of :func:`plan_with_defaults` (see the module docstring).

    Attributes:
        seeds: K, plans per round in one batch.
        init: "mixed" (:func:`torch_gvimp.seeds.mixed`: the straight line, GP-bridge
            perturbations and GP means through random via-points) or "bridge" (the straight line
            and GP-bridge perturbations only, :func:`torch_gvimp.seeds.line_and_bridges`).
        seed_std: scale of the GP-bridge perturbations.
        check_points: GP-interpolated states per segment in :func:`own_check`.
        check_margin: clearance the own check asks for, in cells of the SDF grid (multilinear
            interpolation of a distance field is exact along a face but reads up to ~0.2 cell
            too far near edges and corners; 0.25 cell is 2.5 mm on ``wam_desk``).
        check_clearance: clearance (metres) the own check asks of every sphere on top of
            ``check_margin``, at least: a sphere whose robot states its coverage (how far the
            link's collision meshes may reach outside its spheres, ``robot.sphere_coverage``; the
            shipped Panda's and UR5's ``coverage.yaml``: 5 mm on the Panda's hand and fingers,
            0 on the UR5's wrists, 1 cm elsewhere) is asked the larger of the two, so that a plan
            the own check passes is clear on the meshes too (:func:`sphere_margins`).
        check_self_clearance: clearance (metres) the own check asks between the robot's checked
            sphere pairs (the same coverage tolerance, for self-collision).
        check_exact_clearance: clearance (metres) the own check asks, on top of
            ``check_self_clearance``, between a sphere and a link the robot models exactly
            (``robot.exact_links``, e.g. the UR5's base plate): the other link's coverage
            tolerance there (the shipped UR5's upper-arm box reaches millimetres outside its tube
            spheres where it passes the base's cable stub).
        limit_tol: joint-limit violation (rad) the own check tolerates.
        polish_iterations: steps of the polish (0: no polish), run on a round's K seeds when none
            of them passes the own check.
        polish_interpolation: GP-interpolated collision states per segment during the polish.
        restarts: further rounds of K fresh seeds (each planned, and polished if needed) while no
            seed has passed.
        map_rescue: when every round failed, a last stage started from the MAP (Laplace
            initialisation): Levenberg–Marquardt (:class:`~torch_gvimp.GPMP2` with the robot
            kind's :func:`gpmp2_defaults`, the same factor graph with its GP prior weighed by their
            ``prior_scale``) from round 0's initial means, then ``map_iterations`` GVI steps at
            ``map_temperature`` from μ = the MAP and Λ = its Gauss–Newton Hessian / T; if none of
            those passes the own check, the MAP means themselves (with that Λ) are the stage's
            candidates ("map path").
        map_first: run that stage in place of round 0's polish, right after round 0's plan and
            before the global round and the restarts, instead of after them all.
        map_before_plan: run that stage first, from round 0's initial means, before round 0's
            plan; round 0 (and every later stage) runs only when the stage has no passing mean.
        global_after_map: with ``map_before_plan``, when that stage has no passing mean, run the
            global round (``global_seeds``) next, before round 0's plan, instead of after round 0.
        map_gn_iterations: most Levenberg–Marquardt iterations of that stage's MAP (None: the
            GPMP2 defaults').
        map_gn_check_every: own-check the MAP means after every this many Levenberg–Marquardt
            iterations and stop the MAP there once one passes (0: run them all).
        map_temperature, map_iterations: of that stage's GVI steps.
        map_iterations_passing: the GVI steps instead when the MAP stopped early because one of
            its means passed the own check (then the MAP itself is the stage's fallback; None:
            ``map_iterations``).
        map_passing_only: when the MAP stopped early because some of its means passed the own
            check, the GVI steps start from the passing mean of lowest MAP cost alone (one row, not
            every MAP mean; the MAP means stay the stage's fallback).
        select: "checked" (lowest V among the seeds that pass the own check) or "total" (lowest V
            of all, the plain ``PlanResult.best()``; for the ablation).
        keep_inside_limits: pull every initial seed inside the joint limits
            (:func:`torch_gvimp.seeds.inside_limits`).
        global_seeds: when round 0 (plan and polish) has no passing seed, seed a round from
            collision-free paths of a batched RRT-Connect on the planner's own sphere model
            (:func:`torch_gvimp.seeding.global_seed_means`) before the restarts; the RRT means
            themselves are own-checked as a last candidate of that round.
        global_budget: seconds the RRT-Connect searches may take.
        global_searches: most RRT-Connect paths searched for (None: K); the rest of the round's K
            seeds are perturbations of the found ones.
        global_shortcut_rounds: rounds of random shortcuts of each found path
            (:func:`torch_gvimp.seeding.shortcut`).
        global_path_before_polish: when GVI-MP from the RRT means has no passing mean, own-check
            the RRT means themselves before the round's polish, and polish only when none of them
            passes (else the polish first, and the RRT means last).
        global_path_slope: the ``boundary_slope`` (at least) of the own check of the RRT means
            themselves: near a tight end a found path may leave its contact but not slide along it
            (0: the strategy's own ``boundary_slope``). A path of straight joint-space edges,
            shortcut on the spheres, can approach a grasp sideways, which the plain tolerance passes
            and the meshes refuse.
        global_init_precision: Λ₀ = global_init_precision·I of the round planned from the RRT
            means (a tight initial covariance keeps the first samples near the found way; the
            default 20 spreads them through the obstacles the path threads).
        boundary_depth: a tight goal (or start), one whose conservative spheres touch the scene or
            each other by at most this much (metres), does not stop the plan: every stage runs,
            and the own check tolerates, near that end, each sphere (sphere pair) no nearer than
            it is at the end (see :func:`own_check`). 0: an end in contact allows round 0 only,
            and no contact is tolerated. The default 8 cm covers fitted spheres that overlap where
            the links do not (the WAM's elbow pair by up to 6 cm).
        boundary_fade: the share of the duration over which that tolerance fades out, from the
            end's own clearance at the end to the full margin, with the square of the time from
            that end (an arm at rest leaves a configuration that way).
        boundary_slope: near a tight end, how much clearer than at that end a sphere must be per
            metre it has moved from where it is there (0: no nearer than at the end, wherever
            it is; see :func:`own_check`).
        refine_iterations: GVI steps of the refinement of the plan handed out, run once a plan
            has passed the own check (0: none): from that plan's (μ, Λ), on the problem with the
            obstacle hinge's ε = ``refine_epsilon``, at ``refine_temperature``. The refined plan
            is handed out when it passes the own check too, else the unrefined one. The hinge at
            the problem's ε holds a plan well off the scene while it is still finding its way; once
            it has one, a smaller ε and a lower temperature let the mean relax toward the GP
            prior's smooth path wherever the scene leaves room (the own check still asks its full
            clearance).
        refine_epsilon: ε (workspace units) of the refinement (None: the problem's own ε).
        refine_temperature: temperature of the refinement (None: the planner's last).
        straighten: candidates of the straightening of the plan handed out, run last, once a plan
            has passed the own check (0: none). The mean μ moves toward the GP prior's mean m (the
            smoothest trajectory between the ends, :meth:`~torch_gvimp.Problem.prior_mean`), to
            μ + s (m − μ) for s = 1, (n − 1)/n, …, 1/n: the largest s whose mean passes the own
            check near tight ends at the slope μ keeps (``straighten_slope``) is handed out, with
            the plan's precision, else the plan itself. ∫‖q̈‖² is convex in the mean and least at m,
            so the mean handed out is at least as smooth as the plan; the obstacle hinge's ε keeps
            GVI-MP's mean bent away from walls that the straight path clears (the own check still
            asks its full clearance of every state).
        straighten_slope: the most ``boundary_slope`` the own check of the straightening's
            candidates asks: near a tight end a sphere may leave its contact but not slide along
            it. A candidate must leave the end as steeply as the plan μ it straightens does: at
            the largest of ``straighten_slope`` × (1, 0.6, 0.3, 0.1) at which μ itself passes
            (else the smallest; ``defaults._kept_slope``). The plan GVI-MP found approaches a
            grasp the way its factors led it; the straight path may approach it sideways, and
            with the plain tolerance it slid the hand through the object (4 of tuning seed
            4343's 640 plans refused on the meshes, session 14; none at 0.5, session 15, nor at
            the slope μ keeps, session 16).
        time_budget: seconds after which no further stage starts and a running one stops at the
            end of its current iteration (each solve gets ``time_limit`` = what is left; 0: no
            budget). The global search gets at most what is left of it.
    """

    seeds: int = 4
    init: str = "mixed"
    seed_std: float = 1.0
    check_points: int = 10
    check_margin: float = 0.25
    check_clearance: float = 0.0
    check_self_clearance: float = 0.0
    check_exact_clearance: float = 0.0
    limit_tol: float = 1e-3
    polish_iterations: int = 6
    polish_interpolation: int = 3
    restarts: int = 3
    map_rescue: bool = True
    map_first: bool = False
    map_before_plan: bool = False
    global_after_map: bool = False
    map_gn_iterations: int | None = None
    map_gn_check_every: int = 0
    map_temperature: float = 1.0
    map_iterations: int = 10
    map_iterations_passing: int | None = None
    map_passing_only: bool = False
    select: str = "checked"
    keep_inside_limits: bool = True
    global_seeds: bool = True
    global_budget: float = 1.0
    global_searches: int | None = None
    global_shortcut_rounds: int = 20
    global_path_before_polish: bool = False
    global_path_slope: float = 0.0
    global_init_precision: float = 2000.0
    boundary_depth: float = 0.08
    boundary_fade: float = 0.2
    boundary_slope: float = 0.0
    refine_iterations: int = 0
    refine_epsilon: float | None = None
    refine_temperature: float | None = None
    straighten: int = 0
    straighten_slope: float = 0.5
    time_budget: float = 2.5

    def __post_init__(self):
        c = checks
        c.integer("seeds", self.seeds, 1, MAX_SEEDS, "the number of differently initialised plans", 8)
        c.choice("init", self.init, ("mixed", "bridge"),
                 "mixed (line, GP-bridge and via-point seeds) or bridge (line and GP-bridge seeds)")
        c.nonnegative("seed_std", self.seed_std, "scale of the GP-bridge perturbations", 1.0)
        c.integer("check_points", self.check_points, 0, 1000, "GP-interpolated states per segment of the own check", 10)
        c.nonnegative("check_margin", self.check_margin, "clearance the own check asks for, in SDF cells", 0.25)
        c.nonnegative("check_clearance", self.check_clearance, "clearance (m) the own check asks on top of check_margin",
                      0.005)
        c.nonnegative("check_self_clearance", self.check_self_clearance,
                      "clearance (m) the own check asks between the robot's checked sphere pairs", 0.002)
        c.nonnegative("check_exact_clearance", self.check_exact_clearance,
                      "clearance (m) the own check adds between spheres and the robot's exactly modelled links", 0.002)
        c.nonnegative("limit_tol", self.limit_tol, "joint-limit violation (rad) the own check tolerates", 0.001)
        c.integer("polish_iterations", self.polish_iterations, 0, c.MAX_ITERATIONS, "steps of the polish (0: none)", 6)
        c.integer("polish_interpolation", self.polish_interpolation, 0, 1000,
                  "GP-interpolated collision states per segment while polishing", 3)
        c.integer("restarts", self.restarts, 0, 1000, "further rounds of fresh seeds while none passes (0: none)", 3)
        c.choice("map_rescue", self.map_rescue, (True, False), "true or false")
        c.choice("map_first", self.map_first, (True, False), "true or false")
        c.choice("map_before_plan", self.map_before_plan, (True, False), "true or false")
        if self.map_gn_iterations is not None:
            c.integer("map_gn_iterations", self.map_gn_iterations, 1, c.MAX_ITERATIONS,
                      "Levenberg–Marquardt iterations of the MAP stage (null: GPMP2's)", 20)
        c.integer("map_gn_check_every", self.map_gn_check_every, 0, c.MAX_ITERATIONS,
                  "Levenberg–Marquardt iterations between own checks of the MAP (0: no early stop)", 10)
        c.positive("map_temperature", self.map_temperature, "temperature of the MAP-initialised GVI steps", 1.0)
        c.integer("map_iterations", self.map_iterations, 0, c.MAX_ITERATIONS, "GVI steps of the MAP rescue", 10)
        if self.map_iterations_passing is not None:
            c.integer("map_iterations_passing", self.map_iterations_passing, 0, c.MAX_ITERATIONS,
                      "GVI steps of the MAP rescue after a MAP mean passed the own check (null: map_iterations)", 6)
        c.choice("map_passing_only", self.map_passing_only, (True, False), "true or false")
        c.choice("select", self.select, ("checked", "total"),
                 "checked (lowest V among plans passing the own check) or total (lowest V)")
        c.choice("keep_inside_limits", self.keep_inside_limits, (True, False), "true or false")
        c.choice("global_seeds", self.global_seeds, (True, False), "true or false")
        c.nonnegative("global_budget", self.global_budget, "seconds of the RRT-Connect global seeds", 1.0)
        if self.global_searches is not None:
            c.integer("global_searches", self.global_searches, 1, MAX_SEEDS,
                      "most RRT-Connect paths of the global round (null: one per seed)", 2)
        c.integer("global_shortcut_rounds", self.global_shortcut_rounds, 0, 1000,
                  "shortcut rounds of each RRT-Connect path", 8)
        c.nonnegative("global_path_slope", self.global_path_slope,
                      "clearance near a tight end asked of the RRT paths per metre a sphere moved", 0.05)
        c.positive("global_init_precision", self.global_init_precision,
                   "initial precision of the round planned from the global seeds", 2000)
        c.nonnegative("boundary_depth", self.boundary_depth, "deepest tolerated contact of a tight start or goal (m)", 0.08)
        c.unit_step("boundary_fade", self.boundary_fade, "share of the duration the end contact tolerance fades over", 0.2)
        c.nonnegative("boundary_slope", self.boundary_slope,
                      "clearance near a tight end asked per metre a sphere moved from its end position", 0.5)
        c.integer("refine_iterations", self.refine_iterations, 0, c.MAX_ITERATIONS,
                  "GVI steps refining the plan handed out (0: none)", 10)
        if self.refine_epsilon is not None:
            c.nonnegative("refine_epsilon", self.refine_epsilon, "the hinge's ε while refining (null: the problem's)",
                          0.05)
        if self.refine_temperature is not None:
            c.positive("refine_temperature", self.refine_temperature,
                       "temperature of the refinement (null: the planner's last)", 1.0)
        c.integer("straighten", self.straighten, 0, 1000,
                  "candidates of the straightening toward the prior's mean of the plan handed out (0: none)", 5)
        c.nonnegative("straighten_slope", self.straighten_slope,
                      "boundary_slope the straightening's candidates are checked with (at least)", 0.5)
        c.nonnegative("time_budget", self.time_budget, "seconds after which no further stage starts (0: none)", 2.5)


#: most seeds one plan takes
MAX_SEEDS = 4_096


@dataclass(frozen=True)
class KindDefaults:
    """The defaults of one robot kind: :class:`~torch_gvimp.Problem` and
    :class:`~torch_gvimp.GVIPlanner` keyword arguments, the :class:`Strategy`, whether they win
    over a shipped scene's suggestions (``over_scene``: True for 3-D arms, whose tuned settings
    were chosen by ``scripts/success_rate.py`` on hard problems of their scene), and the
    :class:`~torch_gvimp.GPMP2` keyword arguments of the MAP baseline (``gpmp2``)."""

    problem: dict
    planner: dict
    strategy: Strategy
    over_scene: bool = False
    gpmp2: dict = field(default_factory=dict)


#: THE table of defaults, one row per robot kind; the CLI, problem files, shipped scenes
#: (through :func:`layers`) and :func:`plan_with_defaults` all read it.
KINDS = {
    "arm3d": KindDefaults(
        # boundary_cov 1e-7: the start and goal factors must hold against the GP prior (its position
        # precision is 12 / (dt³ qc) ≈ 3e5 here); at SPEC's 1e-4 the plan's ends slid 0.16 rad
        # (median) off the start and the goal on the arm benchmark (issue 14, session 5)
        # epsilon_fade 0.2: ε fades in from a tight end (a grasp 3–10 mm from its object) instead of
        # pushing the last states 15 cm away from the object the goal comes back to (issue 14, session 6:
        # tuning seeds 1–3, smoothness ∫‖q̈‖² median 8.9 → 5.2 Panda, 7.2 → 3.9 UR5, success 45 → 48 / 49
        # Panda, 78 → 77 / 79 UR5)
        problem=dict(n_states=25, total_time=4.0, qc=0.01, sigma_obs=2e-4, epsilon=0.15, interpolation=0,
                     limit_margin=0.05, boundary_cov=1e-7, epsilon_fade=0.2),
        planner=dict(temperature=10.0, high_temperature=30.0, low_temp_iterations=10, iterations=14, step_size=0.35,
                     backtracks=10, init_precision=20.0, quadrature="sphere3"),
        # map_first, map_gn_iterations 20: when round 0's plan fails, the MAP of the same graph
        # (GPMP2's softer prior, 20 LM iterations) instead of the polish: near a pinned goal the
        # stiff GVI prior keeps the approach that sweeps the hand through an object (issue 14,
        # session 7: tuning seed 31337, table families Panda 44 → 50 and 45 → 50 of 50, UR5 42 → 49
        # of 50, medians 1.2–1.7 s → 0.6 s)
        # map_gn_check_every 10, map_iterations_passing 6: the MAP stops after 10 iterations when one
        # of its means already passes, and 6 GVI steps follow it then (10 otherwise: the erd UR5's
        # MAP often fails and needs them) (session 8, seed 31337's table families: Panda 100 / 100
        # and UR5 99 / 100 as before, Panda medians 0.61 / 0.63 s → about 0.45 s)
        # global_searches 2, global_shortcut_rounds 8: two RRT-Connect paths, each shortcut 8 rounds,
        # instead of one per seed at 20 rounds, which always filled the 1 s budget (shortcutting took
        # 0.15-0.3 s a path); check_exact_clearance 2 mm: the shipped UR5's upper-arm box reaches
        # past its spheres by the base's cable stub, where plans the own check passed at 0.1-1.4 mm
        # touched on the meshes (session 9, seed 31337's cages: UR5 47 -> 48 of 50, p90 2.13 -> 1.44 s)
        # refine 8 steps at ε 3 cm, T = 1 (the MAP stage's): the hinge at ε = 15 cm keeps the plan
        # bent away from walls it could pass straight by (session 10, seed 31337, median ∫‖q̈‖² box
        # 0.75 -> 0.39 Panda, 0.73 -> 0.21 UR5, UR5 thin shelf 2.88 -> 1.23; the Panda's other families and
        # the UR5's shelves about halved, the UR5's tables and cage 0-8 % lower;
        # success 349 -> 348 Panda (a budget-bound shelf problem), 346 UR5; about 0.04 s a plan)
        # check_clearance 5 mm is a floor: a robot that states its spheres' coverage (the shipped
        # Panda's and UR5's coverage.yaml, 1 cm on their arm links) has each sphere asked that
        # (sphere_margins; session 11: tuning seed 4343's table, shelf and cage families, 80 each,
        # UR5 306 -> 311 of 320 (cage 72 -> 77), Panda 318 -> 319, plans the judge refused 7 -> 3;
        # seed 31337 unchanged, 348 and 346 of 350, refused 1 -> 0)
        # map_before_plan: the MAP stage runs first, and round 0's GVI plan only when it fails: round 0
        # failed on most table and cage problems of the Panda, and the MAP starts from round 0's seeds,
        # not from its result, so round 0 was time lost there (session 12: tuning seed 4343, 80 problems
        # each of table_pick, table_under_pick, bookshelf_thin and cage; the same successes, Panda 317
        # and UR5 310 of 320; median / p90 Panda 0.61 / 0.74 -> 0.47 / 0.68 s, cage 0.68 -> 0.48 s;
        # UR5 0.37 / 0.79 -> 0.44 / 0.74 s, where round 0 passed more often; smoothness unchanged)
        # global_after_map, global_path_before_polish: when the MAP stage fails, the RRT-seeded round
        # next (round 0's GVI plan after a failed MAP stage passed on none of the 37 such problems of
        # tuning seed 4343), and in that round the found paths own-checked before the polish (the
        # polish passed on 3-4 of about 30 and cost about 0.45 s each time); with the RRT validity
        # holding each sphere and pair to its own value at a tight end (session 13: tuning seed 4343's
        # 640 problems of session 12, Panda 318 -> 317 and UR5 309 -> 313 of 320; per-family p90 above
        # 2 s gone: Panda table_pick 2.00 -> 1.22 s, UR5 cage 2.21 -> 1.54 s, table_under_pick
        # 2.10 -> 1.49 s; medians unchanged, 0.42 s); the global round's RRT asks the own check's
        # self-collision margins, check_exact_clearance against the UR5's plate included (session 14,
        # the same 640 problems: UR5 313 -> 315, its p90 0.68 -> 0.60 s; the Panda and the WAM model
        # no link exactly and are unchanged)
        # straighten 5 with straighten_slope 0.5: the plan's mean moved toward the prior's as far as
        # the own check passes, near a tight end leaving the contact and not sliding along it. Plain,
        # the straight approach to a tight goal slid the hand through its object (session 14: 4 of
        # seed 4343's 640 plans refused on the meshes); held to the plan's own distances near a tight
        # end it was kept on 3 of 314 UR5 plans. With the slope (session 15, candidates judged on the
        # meshes): seed 4343 and 31337's box and shelves, no refusal; the box's plans the straight
        # cubic on 59 of 60 (OMPL's simplified path there is the straight line, nothing is smoother).
        # Checked at the slope the plan keeps (session 16, the same problems, each straightened
        # candidate judged on the meshes): 364 of 654 passing plans straightened (265 at 0.5), none
        # refused; the 4 slides of session 14 all fail the slope their plans keep
        # map_passing_only, map_iterations_passing 4: after a MAP that passed, 4 GVI steps from its
        # passing mean of lowest MAP cost alone, not 6 steps of all 4 MAP means (session 19: tuning
        # seed 4343, 70 problems a robot, run beside the old defaults on the other core: median /
        # p90 Panda 0.88 / 1.28 -> 0.52 / 0.68 s, UR5 0.93 / 1.35 -> 0.53 / 0.74 s, with the
        # session's caches; success 68 -> 68 and 68 -> 69 of 70; smoothness per problem median
        # 1.00-1.01 of the old. No GVI steps at all there was 0.56-0.67 s, but left some plans 4-7x
        # rougher: the MAP's softer prior leaves a rough mean that the GVI steps smooth)
        # global_path_slope 0.05: the RRT means handed out as they were found leave a tight end
        # without sliding along its contact (sessions 19-20: of 21 such plans, the 2 the meshes
        # refused, both table picks whose hand slid along its object, fail the own check at 0.05,
        # and 17 of the other 19 pass it)
        strategy=Strategy(seeds=4, check_clearance=0.005, seed_std=9.0, map_first=True, map_before_plan=True,
                          global_after_map=True, global_path_before_polish=True, global_path_slope=0.05,
                          map_gn_iterations=20, map_passing_only=True,
                          map_gn_check_every=10, map_iterations_passing=4, global_searches=2,
                          global_shortcut_rounds=8, check_exact_clearance=0.002, refine_iterations=8,
                          refine_epsilon=0.03, refine_temperature=1.0, straighten=5),
        over_scene=True,
        # GPMP2 keeps the prior balance of qc = 0.8, the 3-D arms' qc before GVI-MP's was stiffened
        # (issue 14): the MAP has no entropy to hold it off the desk (docs/success-rate.md)
        gpmp2=dict(prior_scale=0.01 / 0.8)),
    "arm2d": KindDefaults(
        problem=dict(n_states=30, total_time=8.0, qc=1.0, sigma_obs=0.002, epsilon=0.035, interpolation=0,
                     limit_margin=0.05),
        planner=dict(temperature=1.0, high_temperature=10.0, low_temp_iterations=10, iterations=20, step_size=0.45,
                     backtracks=10, quadrature="gh6", init_precision=20.0),
        strategy=Strategy(seeds=4)),
    "point": KindDefaults(
        problem=dict(n_states=15, total_time=2.5, qc=0.8, sigma_obs=0.001, epsilon=0.7, interpolation=1),
        planner=dict(temperature=10.0, high_temperature=100.0, low_temp_iterations=6, iterations=15, step_size=0.45,
                     backtracks=10, quadrature="gh6", init_precision=20.0),
        strategy=Strategy(seeds=1)),
}


_SHIPPED_KINDS = {"wam": "arm3d", "planar_2link": "arm2d", "point2d": "point", "point3d": "point"}


def robot_kind(robot) -> str:
    """"point" (a PointRobot), "arm2d" (planar workspace) or "arm3d" (anything else)."""
    from .robots import PointRobot, load
    if isinstance(robot, str):
        if robot in _SHIPPED_KINDS:
            return _SHIPPED_KINDS[robot]
        robot = load(robot)
    if isinstance(robot, PointRobot):
        return "point"
    return "arm2d" if getattr(robot, "workspace_dim", 3) == 2 else "arm3d"


def layers(robot, scene=None) -> list[tuple[str, dict, dict]]:
    """The layers of default settings for ``robot`` (an object or a shipped name) on ``scene``
    (a :class:`~torch_gvimp.scenes.Scene` or None), lowest first, as (origin, problem kwargs,
    planner kwargs): the robot kind's row of :data:`KINDS`, and the scene's suggestions above it,
    except for kinds with ``over_scene`` (3-D arms), whose tuned defaults win over the scene.
    Later layers win; the problem-file layer puts the file and the flags on top."""
    kind = KINDS[robot_kind(robot)]
    out = [("default", dict(kind.problem), dict(kind.planner))]
    if scene is not None:
        out.append((f"scene {scene.name!r}", dict(scene.problem), dict(scene.planner)))
    return out[::-1] if kind.over_scene else out


def problem_defaults(robot, scene=None) -> dict:
    """:class:`~torch_gvimp.Problem` keyword arguments for this robot (on ``scene``), a fresh dict."""
    out = {}
    for _, problem, _ in layers(robot, scene):
        out.update(problem)
    return out


def planner_defaults(robot, scene=None) -> dict:
    """:class:`~torch_gvimp.GVIPlanner` keyword arguments for this robot (on ``scene``), a fresh dict."""
    out = {}
    for _, _, planner in layers(robot, scene):
        out.update(planner)
    return out


def gpmp2_defaults(robot) -> dict:
    """:class:`~torch_gvimp.GPMP2` keyword arguments for this robot (the MAP baseline), a fresh dict."""
    return dict(KINDS[robot_kind(robot)].gpmp2)


def strategy_defaults(robot) -> Strategy:
    """The :class:`Strategy` of :func:`plan_with_defaults` for this robot."""
    return KINDS[robot_kind(robot)].strategy


def default_seeds(robot) -> int:
    """K, the number of seeds planned in one batch by default."""
    return strategy_defaults(robot).seeds


# ---------------------------------------------------------------------------------------------
# the planner's own dense check
# ---------------------------------------------------------------------------------------------

def dense_states(problem, mean: torch.Tensor, points: int) -> torch.Tensor:
    """Support states and ``points`` GP-interpolated states inside every segment, in time order:
    (B, N, D) → (B, (N − 1)(points + 1) + 1, D)."""
    B, N, D = mean.shape
    taps = Taps.shared(N, problem.dt, problem.dof, points, dtype=mean.dtype, device=mean.device)
    return torch.cat([taps.states(mean).reshape(B, -1, D), mean[:, -1:]], 1)


class CheckBatch(NamedTuple):
    """:func:`own_check` of B means: clearance (B,), limit_violation (B,), self_clearance (B,)
    or None (no self-collision factor), passed (B,) bool."""

    clearance: torch.Tensor
    limit_violation: torch.Tensor
    self_clearance: torch.Tensor | None
    passed: torch.Tensor

    def rows(self) -> list[OwnCheck]:
        """One :class:`~torch_gvimp.result.OwnCheck` per mean."""
        selfc = [None] * len(self.passed) if self.self_clearance is None else self.self_clearance.tolist()
        return [OwnCheck(c, v, s, p) for c, v, s, p in
                zip(self.clearance.tolist(), self.limit_violation.tolist(), selfc, self.passed.tolist())]


def _tolerance(per: torch.Tensor, ends: dict, margin, depth: float, fade: float, motion: dict | None = None,
               slope: float = 0.0) -> torch.Tensor:
    """τ (B, M, K) of :func:`own_check` for distances per (B, M, K) of M states in time order
    (support and interpolated, the ends left out) and K spheres or pairs, with each end's own
    distances ``ends[name]`` (B or 1, K): ``margin`` (a float, or (K,) one per sphere or pair),
    lowered near a tolerated tight end, per sphere (see :func:`own_check`). With ``motion``
    (end name → (B, M, K) how far each sphere is from where it is at that end) and ``slope`` > 0
    (a float, or (B,) one per mean), the lowered τ is at least the end's distance + ``slope`` ×
    that displacement."""
    margin = torch.as_tensor(margin, dtype=per.dtype, device=per.device)
    tau = margin.expand(per.shape).clone()
    k = torch.as_tensor(slope, dtype=per.dtype, device=per.device).reshape(-1, 1, 1)     # (1 or B, 1, 1)
    if depth <= 0 or per.shape[-1] == 0:
        return tau
    M = per.shape[1]
    s = torch.arange(1, M + 1, dtype=per.dtype, device=per.device) / (M + 1)              # (M,)
    for name, dist in (("start", s), ("goal", 1 - s)):
        ce = ends[name].to(per)[:, None, :]                                               # (B, 1, K)
        tolerated = (ce.amin(-1, keepdim=True) >= -depth)                                 # the end is not too deep
        tight = (ce < margin) & tolerated
        # from rest an arm leaves a configuration with the square of the time: so does the tolerance
        ramp = (dist / fade).clamp(max=1.0).square()[None, :, None] if fade > 0 else torch.ones_like(dist)[None, :, None]
        tau_e = ce - 1e-4 + (margin - ce + 1e-4) * ramp
        if motion is not None and bool((k > 0).any()):       # leave the contact, do not slide along it
            tau_e = torch.maximum(tau_e, ce - 1e-4 + k * motion[name])
        tau = torch.where(tight, torch.minimum(tau, tau_e), tau)
    return tau


def sphere_margins(robot, clearance: float, like: torch.Tensor):
    """The own check's clearance per sphere: ``clearance``, or (S,) max(``clearance``, c_j) where
    the robot states its spheres' coverage c_j (``robot.sphere_coverage``: how far its collision
    surface may lie outside its spheres), so that a plan the check passes is clear on the geometry
    the spheres cover."""
    cov = getattr(robot, "sphere_coverage", None)
    if cov is None:
        return clearance
    return cov.to(like).clamp(min=clearance)


def own_check(problem, mean: torch.Tensor, points: int = 10, limit_tol: float = 1e-3,
              margin_cells: float = 0.0, boundary_depth: float = 0.0, boundary_fade: float = 0.2,
              clearance: float = 0.0, self_clearance: float = 0.0, exact_clearance: float = 0.0,
              boundary_slope: float = 0.0) -> CheckBatch:
    """The planner's own verdict on means (B, N, D), with what the planner has (its SDF grid or
    exact primitives, the robot's limits, its self-collision factor): a :class:`CheckBatch`.

    Over the interior support states and ``points`` GP-interpolated states per segment, a mean
    passes when every sphere j at every such time t clears the scene by τ_j(t) (below), no joint
    leaves its limits by more than ``limit_tol`` and, when the problem has a
    ``self_collision_factor``, every checked sphere pair p keeps ‖c_i − c_j‖ − r_i − r_j ≥ τ_p(t)
    (margin ``self_clearance``, metres; ``self_clearance + exact_clearance`` for a sphere against a
    link the robot models exactly, :attr:`~torch_gvimp.robots.URDFRobot.exact_links`). The reported
    ``clearance`` and ``self_clearance`` are the smallest over all of them.

    The margin m_j = max(``clearance``, c_j) (metres; c_j the coverage of sphere j's link,
    ``robot.sphere_coverage``, where the robot states it: how far the link's collision surface may
    lie outside its spheres, so that a plan clear on the spheres by m_j is clear on the meshes they
    fit; :func:`sphere_margins`) + ``margin_cells`` × the grid's cell size (a multilinear grid
    reads up to ~0.2 cell too far near edges; 0 for exact fields).

    Near a tight end, τ is lowered per sphere (per pair): an end e (start at s = 0, goal at s = 1
    of the duration) whose own distances c_e,j are all ≥ −``boundary_depth`` lowers, for each
    sphere with c_e,j < m, τ_j(s) = min(m, c_e,j − 1e-4 + (m − c_e,j + 1e-4) · min(1, |s − s_e| /
    ``boundary_fade``)²) (squared: the ends are at rest, so a plan leaves them with the square of
    the time): a plan may leave a goal whose conservative spheres touch the scene (a
    grasp 3–10 mm from an object), as MoveIt lets a plan leave a start in slight contact, but no
    sphere may come nearer than it is at that end, spheres clear at the end must keep the full
    margin, and the tolerance is gone after ``boundary_fade`` of the duration. The same holds for
    self-collision pairs in contact at an end. ``boundary_depth`` = 0: no tolerance. With
    ``boundary_slope`` k > 0 (a float, or (B,) one per mean), a sphere tolerated near an end that
    is δ_j(s) from where it is at that end must also clear the scene by c_e,j − 1e-4 + k·δ_j(s)
    (up to m): it may leave its contact, but not slide along it (its mesh would sweep through what
    the sphere only touches)."""
    with torch.no_grad():
        x = dense_states(problem, mean, points)[:, 1:-1]
        q = x[..., : problem.dof]
        B = q.shape[0]
        centers = problem.robot.sphere_centers(q)               # one FK for both sphere checks
        obstacle = problem.obstacle
        env = obstacle.signed_distance_from_centers(centers)                  # (B, M, S)
        ends_c, ends_env, ends_self = _end_geometry(problem, q)
        margin = sphere_margins(problem.robot, clearance, env) + margin_cells * float(getattr(problem.sdf, "cell_size", 0.0) or 0.0)
        motion = ({k: (centers - c.to(centers)[:, None]).norm(dim=-1) for k, c in ends_c.items()}
                  if bool((torch.as_tensor(boundary_slope) > 0).any()) else None)   # (B, M, S) from each end's centres
        tau = _tolerance(env, ends_env, margin, boundary_depth, boundary_fade, motion, boundary_slope)
        ok = (env >= tau).flatten(1).all(-1)
        clear = env.flatten(1).amin(-1) if env.shape[-1] else env.new_full((B,), float("inf"))
        viol = torch.zeros_like(clear)
        limits = getattr(problem.robot, "joint_limits", None)
        if limits is not None:
            lo, hi = (torch.as_tensor(t).to(q) for t in limits)
            viol = torch.maximum(lo - q, q - hi).clamp_min(0).flatten(1).amax(-1)
        self_factor = problem.self_collision_factor
        selfc = None
        if self_factor is not None:
            pair = self_factor.signed_distance_from_centers(centers)          # (B, M, P)
            if pair.shape[-1]:
                margin_p = self_factor.row_margins(self_clearance, exact_clearance, pair)
                tau_p = _tolerance(pair, ends_self, margin_p, boundary_depth, boundary_fade)
                ok = ok & (pair >= tau_p).flatten(1).all(-1)
                selfc = pair.flatten(1).amin(-1)
            else:
                selfc = pair.new_full((B,), float("inf"))
    passed = ok & (viol <= limit_tol)
    return CheckBatch(clear, viol, selfc, passed)


def _end_geometry(problem, like: torch.Tensor):
    """({end: centres (B', S, d)}, {end: sphere distances to the scene (B', S)}, {end: pair
    distances (B', P)} or None) of the start and the goal, in ``like``'s dtype: what
    :func:`own_check` compares every state with, the same at every check of one problem, so kept
    in the problem's end cache (shared by its copies with the same ends, scene and robot)."""
    f = problem.self_collision_factor

    def compute():
        n = problem.dof
        ends_c = {name: problem.robot.sphere_centers(st[:, :n].to(like))
                  for name, st in (("start", problem.start_state), ("goal", problem.goal_state))}
        env = {k: problem.obstacle.signed_distance_from_centers(c) for k, c in ends_c.items()}
        pairs = None if f is None else {k: f.signed_distance_from_centers(c) for k, c in ends_c.items()}
        return ends_c, env, pairs
    return problem._ends_once(("own check", like.dtype, like.device), (problem.robot, problem.obstacle, f), compute)


def _strategy_check(problem, mean: torch.Tensor, st: Strategy) -> CheckBatch:
    """:func:`own_check` with the strategy's settings (what every stage of :func:`plan_with_defaults` runs)."""
    return own_check(problem, mean, st.check_points, st.limit_tol, st.check_margin, st.boundary_depth,
                     st.boundary_fade, st.check_clearance, st.check_self_clearance, st.check_exact_clearance,
                     st.boundary_slope)


def with_interpolation(problem, k: int):
    """A shallow copy of ``problem`` whose state factors are evaluated at k GP-interpolated states
    per segment (and the support states)."""
    if k == problem.interpolation:
        return problem
    out = copy.copy(problem)
    out.interpolation = k
    out.taps = Taps.shared(problem.n_states, problem.dt, problem.dof, k, dtype=problem.dtype, device=problem.device)
    return out


# ---------------------------------------------------------------------------------------------
# the multi-stage plan
# ---------------------------------------------------------------------------------------------

def _cat_history(a: dict, b: dict) -> dict:
    """Histories of two consecutive stages (row 0 of b repeats the end of a and is dropped)."""
    return {k: torch.cat([a[k], b[k][1:]], 0) for k in a if k in b}


def _strategy(problem, strategy) -> Strategy:
    st = strategy_defaults(problem.robot)
    if isinstance(strategy, Strategy):
        return strategy
    if strategy:
        known = [f.name for f in fields(Strategy)]
        unknown = set(strategy) - set(known)
        if unknown:
            raise ValueError(f"unknown strategy field(s) {sorted(unknown)}; known: {sorted(known)}")
        return replace(st, **strategy)
    return st


def plan_with_defaults(problem, seeds: int | None = None, planner: GVIPlanner | None = None,
                       generator: torch.Generator | None = None, strategy: Strategy | dict | None = None,
                       init_mean: torch.Tensor | None = None, scene=None) -> PlanResult:
    """GVI-MP with the library defaults: K seeds, own dense check, polish, restarts, selection.

    Round r = 0, 1, …, ``restarts`` (a round runs only while no seed has passed yet, and only
    round 0, without polish, when the start or the goal itself is deeper than the strategy's
    ``boundary_depth`` into the scene or into itself, :meth:`~torch_gvimp.Problem.boundary_clearance`
    and :meth:`~torch_gvimp.Problem.boundary_self_clearance`: then no plan can pass; each stage
    gets ``time_limit`` = what is left of ``time_budget``; with ``map_before_plan`` the MAP stage
    runs before round 0, from round 0's seeds, and the rounds run only when it has no passing mean):

    1. plan K seeds in one batch (round 0: ``init_mean`` or :func:`torch_gvimp.seeds.for_strategy`, the straight line
       first; later rounds: K fresh seeds, the straight line left out) with ``planner``;
    2. :func:`own_check` every mean; if none passes, polish: ``polish_iterations`` more steps of
       all K from their (μ, Λ), at the planner's last temperature, on the problem with
       ``polish_interpolation`` GP-interpolated collision states per segment, then check again.

    The plan handed out, ``report.best_index``, is the lowest total objective V among the
    seeds that pass the own check (they all come from the last stage run, so their V are
    comparable), else, when none passes, the lowest V of the last stage (a failure:
    ``report.passed`` is False and ``report.checks`` report its penetration).

    Args:
        problem: the :class:`~torch_gvimp.Problem` (one start/goal pair).
        seeds: K (default :func:`default_seeds` of the robot).
        planner: the GVIPlanner of step 1 (default ``GVIPlanner(**planner_defaults(robot, scene))``,
            what the CLI and problem files build).
        generator: torch.Generator of the seeds.
        strategy: a :class:`Strategy`, or a dict of its fields overriding the robot's.
        init_mean: (K, N, D) initial means of round 0 instead of :func:`torch_gvimp.seeds.for_strategy`.
        scene: the shipped :class:`~torch_gvimp.scenes.Scene` the problem is on, whose suggestions
            join the default planner (see :func:`layers`); None for the robot kind's alone.

    Returns:
        a :class:`~torch_gvimp.PlanResult` holding every seed of every round that ran, in order
        (K per round; ``mean`` (K·rounds, N, D), costs, history and covariances alike), and last
        the refined plan when a refinement was kept (one row, handed out; its costs are those of
        the problem at ``refine_epsilon``), then the straightened plan when one was kept (one row,
        handed out; its costs those of the plan it straightened, and ``settings["straightened_from"]``
        the row of that plan). A polished round's ``costs`` are those of the
        interpolated problem, and its ``history`` continues through the polish (shorter
        histories are padded with their last row). ``result.problem`` is the problem the best
        seed's stage ran on (with a kept refinement, the problem at ``refine_epsilon``). ``result.report`` is the
        :class:`~torch_gvimp.result.PlanReport`: ``best_index``, ``passed`` (whether the best seed
        passed the own check), ``checks`` (one :class:`~torch_gvimp.result.OwnCheck` per row),
        ``stages`` and ``strategy``; ``wall_time`` is the whole call.

    Example:
        >>> import torch, torch_gvimp as tg
        >>> from torch_gvimp.defaults import plan_with_defaults
        >>> scene = tg.scenes.load("narrow_gap")
        >>> p = scene.make_problem(0, warn_collisions=False)
        >>> r = plan_with_defaults(p, seeds=2, generator=torch.Generator().manual_seed(0))
        >>> r.mean.shape[0] % 2, 0 <= r.report.best_index < r.mean.shape[0]
        (0, True)
    """
    t0 = time.perf_counter()
    st = _strategy(problem, strategy)
    if problem.batch_size != 1:
        raise ValueError(f"plan_with_defaults plans one start/goal pair; this problem has {problem.batch_size} "
                         "(plan each pair on its own)")
    K = st.seeds if seeds is None else seeds
    if not isinstance(K, int) or isinstance(K, bool) or K < 1:
        raise ValueError(f"seeds must be an integer >= 1, got {seeds!r}")
    if planner is None:
        planner = GVIPlanner(**planner_defaults(problem.robot, scene))
    T_end = planner.temperature_at(max(planner.iterations - 1, 0))
    polisher = _replace(planner, T_end, st.polish_iterations)
    polish_problem = with_interpolation(problem, max(problem.interpolation, st.polish_interpolation))
    stages, rounds = [], []

    def run(name, pl, prob, mean, prec=None, check=None):
        """One stage: ``pl`` from (mean, prec) on ``prob``, own-checked (``check``: the check of
        ``mean`` already made, for a planner that runs no iteration)."""
        ts = time.perf_counter()
        r = _limited(pl, time_left()).solve(prob, init_mean=mean, init_precision=prec)
        check = _strategy_check(prob, r.mean, st) if check is None else check
        first = sum(len(x[0].mean) for x in rounds)
        stages.append(Stage(name, (first, first + len(r.mean)), r.iterations, time.perf_counter() - ts,
                            int(check.passed.sum())))
        return r, check

    def drop_last():
        """The last stage's candidates were not kept: it produced no rows."""
        s = stages[-1]
        stages[-1] = replace(s, rows=(s.rows[0], s.rows[0]))
    run.drop_last = drop_last

    def searched(name, iterations, seconds):   # name: one of SEARCH_STAGES
        """A stage that hands no candidates to the plan by itself (the MAP's Levenberg–Marquardt,
        the RRT-Connect search): recorded with no rows, so that its time shows."""
        first = sum(len(x[0].mean) for x in rounds)
        stages.append(Stage(name, (first, first), int(iterations), float(seconds), 0))
    run.searched = searched

    def time_left() -> float:
        return float("inf") if st.time_budget <= 0 else st.time_budget - (time.perf_counter() - t0)

    def polished(rnd, res, check):
        if bool(check.passed.any()) or st.polish_iterations == 0 or not ends_ok or time_left() <= 0:
            return res, check
        if rnd == 0 and st.map_first and st.map_rescue:       # the MAP stage takes round 0's polish's place
            return res, check
        pol, check = run(f"polish {rnd}", polisher, polish_problem, res.mean, res.precision)
        pol.history = _cat_history(res.history, pol.history)
        pol.iterations += res.iterations
        return pol, check

    # with the start or the goal itself in collision (with an obstacle or with the robot itself)
    # no plan can pass the own check: plan once; a tight end (its spheres in contact with an obstacle
    # or with each other by at most boundary_depth) is tolerated by the own check
    ends = list(problem.boundary_clearance().values()) + list(problem.boundary_self_clearance().values())
    boundary_clear = all(bool((c >= 0).all()) for c in ends)            # problem.boundary_clear()
    ends_ok = boundary_clear or (st.boundary_depth > 0 and all(bool((c >= -st.boundary_depth).all()) for c in ends))
    rounds_allowed = st.restarts + 1 if ends_ok else 1
    map_done = global_done = False
    round0_init = for_strategy(problem, K, generator, st) if init_mean is None else init_mean
    if st.map_before_plan and st.map_rescue and ends_ok:
        map_done = True
        rounds.append(_map_rescue(run, problem, planner, st, round0_init, time_left()))
        if bool(rounds[-1][1].passed.any()) or time_left() <= 0:
            rounds_allowed = 0
    for rnd in range(rounds_allowed):
        if rnd > 0 and time_left() <= 0:
            break
        if rnd == 1 and st.map_rescue and st.map_first and not map_done:
            map_done = True
            rounds.append(_map_rescue(run, problem, planner, st, round0_init, time_left()))
            if bool(rounds[-1][1].passed.any()) or time_left() <= 0:
                break
        global_now = st.global_seeds and not global_done and (
            rnd == 1 or (rnd == 0 and map_done and st.global_after_map and rounds_allowed > 1))
        if global_now:
            global_done = True
            found = _global_round(run, polished, problem, planner, st, K, generator, time_left())
            if found is not None:
                rounds.append(found)
                if bool(found[1].passed.any()) or time_left() <= 0:
                    break
        if rnd == 0:
            x0 = round0_init
        else:
            x0 = for_strategy(problem, K + 1, generator, st)[1:]
        res, check = run(f"plan {rnd}", planner, problem, x0)
        res, check = polished(rnd, res, check)
        rounds.append((res, check))
        if bool(check.passed.any()):
            break
    if st.map_rescue and not map_done and ends_ok and not bool(rounds[-1][1].passed.any()) and time_left() > 0:
        rounds.append(_map_rescue(run, problem, planner, st, round0_init, time_left()))
    last, last_check = rounds[-1]
    ok = last_check.passed
    total = last.costs["total"]
    offset = sum(len(r[0].mean) for r in rounds[:-1])
    passed = bool(ok.any())
    if st.select not in ("checked", "total"):
        raise ValueError(f"select must be 'checked' or 'total', got {st.select!r}")
    use = ok if st.select == "checked" and passed else torch.ones_like(ok)
    best = offset + int(torch.argmin(torch.where(use, total, torch.full_like(total, float("inf")))))
    passed = bool(ok[best - offset])
    if passed and st.refine_iterations and time_left() > 0:
        refined = _refine(run, problem, planner, st, T_end, last, best - offset)
        if refined is not None:
            rounds.append(refined)
            last, offset = refined[0], offset + len(last.mean)
            best = offset
    if passed and st.straighten and time_left() > 0:
        straight = _straighten(run, problem, planner, st, last, best - offset)
        if straight is not None:
            straight[0].settings = dict(straight[0].settings, straightened_from=best)
            rounds.append(straight)
            last, offset = straight[0], offset + len(last.mean)
            best = offset
    out = _concat([r[0] for r in rounds]) if len(rounds) > 1 else last
    out.problem = last.problem
    checks = [c for r in rounds for c in r[1].rows()]
    out.mean, moved = _onto_limits(problem, out.mean, st.limit_tol)
    if bool(moved[best]):               # the row handed out is checked as it is handed out
        checks[best] = _strategy_check(problem, out.mean[best:best + 1], st).rows()[0]
        passed = passed and bool(checks[best].passed)
    out.iterations = sum(s.iterations for s in stages if s.stage.startswith(("plan", "polish", "refine")))
    out.wall_time = time.perf_counter() - t0
    out.settings = dict(last.settings)
    out.report = PlanReport(best_index=best, passed=passed, checks=tuple(checks),
                            stages=tuple(stages), strategy=asdict(st), boundary_clear=boundary_clear)
    return out


def _onto_limits(problem, mean: torch.Tensor, tol: float) -> tuple[torch.Tensor, torch.Tensor]:
    """MoveIt's enforceBounds on means (B, N, D): every joint position at most ``tol`` outside
    its limits is set onto the limit (the own check tolerates ``tol``; the soft goal factor leaves
    a plan to a goal on a limit a few 1e-6 rad past it, and a controller refuses that). Positions
    further out are left as they are (that plan failed the own check). Returns (means, moved (B,)
    bool: which rows changed)."""
    limits = getattr(problem.robot, "joint_limits", None)
    if limits is None:
        return mean, torch.zeros(mean.shape[0], dtype=torch.bool, device=mean.device)
    n = problem.dof
    lo, hi = (torch.as_tensor(t).to(mean) for t in limits)
    q = mean[..., :n]
    near = (q >= lo - tol) & (q <= hi + tol)
    onto = torch.where(near, torch.minimum(torch.maximum(q, lo), hi), q)
    moved = (onto != q).flatten(1).any(-1)
    if not bool(moved.any()):
        return mean, moved
    return torch.cat([onto, mean[..., n:]], -1), moved


def warm_up(problem, strategy: Strategy | dict | None = None, planner: GVIPlanner | None = None) -> float:
    """Run every stage of :func:`plan_with_defaults` once, briefly, on ``problem`` and discard the
    results: a GVI solve of two seeds, the own check, a polish step at the polish interpolation,
    a short RRT-Connect global search and two Levenberg–Marquardt steps of the MAP rescue. A
    process that plans many problems (a service, a benchmark) calls it once per robot and scene
    model, so that loading the compiled kernels (numba, TorchScript) and torch's first-call set-up
    are paid there and not inside the first plan's time budget. Returns the seconds it took.

    Example:
        >>> import torch_gvimp as tg
        >>> from torch_gvimp import defaults as tgd
        >>> p = tg.scenes.load("narrow_gap").make_problem(0, warn_collisions=False)
        >>> tgd.warm_up(p) > 0
        True
    """
    from .gpmp2 import GPMP2
    from .seeding import global_seed_means
    t0 = time.perf_counter()
    if problem.batch_size != 1:
        problem = problem.subset(torch.tensor([0]))
    st = _strategy(problem, strategy)
    if planner is None:
        planner = GVIPlanner(**planner_defaults(problem.robot))
    gen = torch.Generator().manual_seed(0)
    x0 = for_strategy(problem, 2, gen, st)
    res = _replace(planner, None, 2).solve(problem, init_mean=x0)
    _strategy_check(problem, res.mean, st)
    polish = with_interpolation(problem, max(problem.interpolation, st.polish_interpolation))
    _replace(planner, planner.temperature_at(0), 1).solve(polish, init_mean=res.mean, init_precision=res.precision)
    if st.global_seeds:
        global_seed_means(problem, 1, gen, 0.05, boundary_depth=st.boundary_depth)
    if st.map_rescue:
        GPMP2(iterations=2).solve(problem, init_mean=x0)
    return time.perf_counter() - t0


def _global_round(run, polished, problem, planner, st, K, generator, seconds):
    """The round seeded by RRT-Connect on the sphere model (:func:`torch_gvimp.seeding.
    global_seed_means`, at most ``seconds``): GVI-MP from those means at Λ₀ =
    ``global_init_precision``·I, polished if none passes; if still none passes, the RRT means
    themselves (clear on the spheres with a margin; their self-collision pairs and exactly modelled
    links keep the own check's margins) own-checked as the round's
    candidates. With ``global_path_before_polish`` the RRT means are own-checked before the
    polish, which runs only when none of them passes. Returns (result, check) or None when the
    search found no path."""
    from .seeding import global_seed_means
    budget = min(st.global_budget, seconds)
    if budget <= 0:
        return None
    ts = time.perf_counter()
    g = global_seed_means(problem, K, generator, budget, boundary_depth=st.boundary_depth,
                          searches=K if st.global_searches is None else st.global_searches,
                          shortcut_rounds=st.global_shortcut_rounds, self_margin=st.check_self_clearance,
                          exact_margin=st.check_exact_clearance)
    _searched(run, "global search", 0, time.perf_counter() - ts)
    if g is None:
        return None
    pl = _replace(planner, None, planner.iterations, init_precision=st.global_init_precision)
    as_found = _replace(planner, planner.temperature_at(0), 0)     # the found paths, just checked

    def found_paths():
        """The RRT means themselves as candidates, own-checked at ``global_path_slope``."""
        check = (_strategy_check(problem, g, _sloped_strategy(st, st.global_path_slope))
                 if st.global_path_slope > 0 else None)
        return run("global path", as_found, problem, g, check=check)
    res, check = run("global", pl, problem, g)
    # GVI-MP left the way the search found: hand out the found path if the own check passes it,
    # before the polish is paid for (global_path_before_polish) or after it
    if st.global_path_before_polish and not bool(check.passed.any()):
        res, check = _raw_or(run, *found_paths(), res, check)
    res, check = polished("global", res, check)          # unchanged when one already passes
    if bool(check.passed.any()) or st.global_path_before_polish:
        return res, check
    return _raw_or(run, *found_paths(), res, check)


def _refine(run, problem, planner, st, T_end, res, b):
    """The refinement (``st.refine_*``) of row b of the stage result ``res``, the plan to be
    handed out: GVI steps from its (μ, Λ) on ``problem`` at ε = ``st.refine_epsilon``. Returns
    (result, check) of that one row when it passes the own check, else None (and the stage keeps
    no rows)."""
    prob = problem if st.refine_epsilon is None else problem.with_epsilon(st.refine_epsilon)
    T = T_end if st.refine_temperature is None else st.refine_temperature
    one = slice(b, b + 1)
    ref, check = run("refine", _replace(planner, T, st.refine_iterations), prob, res.mean[one],
                     res.precision.index(one))
    if bool(check.passed.all()):
        return ref, check
    run.drop_last()
    return None


#: stages that only search and hand no candidates to the plan themselves (their :class:`~torch_gvimp.result.Stage`
#: has no rows): the MAP stage's Levenberg–Marquardt and the global round's RRT-Connect search
SEARCH_STAGES = ("map", "global search")


#: the slopes, as fractions of ``Strategy.straighten_slope``, that :func:`_kept_slope` tells apart
SLOPE_STEPS = (1.0, 0.6, 0.3, 0.1)


def _kept_slope(problem, mean: torch.Tensor, st: Strategy) -> float:
    """The ``boundary_slope`` that the straightening's candidates of ``mean`` (N, D) are checked
    with: the largest of ``st.straighten_slope`` × :data:`SLOPE_STEPS` at which ``mean`` itself
    passes the own check, else the smallest of them. A candidate may leave a tight end no less
    steeply than the plan it straightens does (or than ``straighten_slope``, when the plan leaves
    more steeply): it must not slide along a contact more than that plan, and never slide flat."""
    ks = torch.tensor([st.straighten_slope * f for f in SLOPE_STEPS], dtype=mean.dtype, device=mean.device)
    ok = own_check(problem, mean.expand(len(ks), *mean.shape), st.check_points, st.limit_tol, st.check_margin,
                   st.boundary_depth, st.boundary_fade, st.check_clearance, st.check_self_clearance,
                   st.check_exact_clearance, torch.maximum(ks, ks.new_tensor(st.boundary_slope))).passed
    return float(ks[int(torch.nonzero(ok)[0])] if bool(ok.any()) else ks[-1])


def _sloped_strategy(st: Strategy, slope: float | None = None) -> Strategy:
    """``st`` with ``boundary_slope`` at least ``slope`` (default ``st.straighten_slope``), so that
    near a tight end a sphere may leave its contact but not slide along it: the own check of the
    straightening's candidates (at the slope :func:`_kept_slope` finds) and of the RRT means
    (``global_path_slope``)."""
    out = copy.copy(st)              # st is valid and a slope >= 0 keeps it so: no second validation
    object.__setattr__(out, "boundary_slope", max(st.boundary_slope, st.straighten_slope if slope is None else slope))
    return out


def _straighten(run, problem, planner, st, res, b):
    """The straightening (``st.straighten`` = n candidates) of row b of the stage result ``res``,
    the plan to be handed out: μ + s (m − μ), m = ``problem.prior_mean()``, s = 1, (n − 1)/n, …,
    1/n. s = 1 is own-checked first with :func:`_sloped_strategy` (most plans that the
    straight path clears stop here); when it fails, the candidates are checked in one batch with
    the slope μ keeps (:func:`_kept_slope`; s = 1 again when that is below ``straighten_slope``).
    Returns (result, check) of one row, the largest s that passes, with row b's precision
    ("straighten" stage), or None when none passes (no stage)."""
    mu = res.mean[b]
    n = st.straighten
    s = torch.arange(n, 0, -1, dtype=mu.dtype, device=mu.device) / n                        # (n,)
    cand = mu + s[:, None, None] * (problem.prior_mean(1)[0].to(mu) - mu)                    # (n, N, D)
    k, check = None, None
    c = _strategy_check(problem, cand[:1], _sloped_strategy(st))
    if bool(c.passed[0]):
        k, check = 0, c
    else:
        slope = _kept_slope(problem, mu, st)
        part = slice(1 if slope >= st.straighten_slope else 0, n)
        if part.start < n:
            c = _strategy_check(problem, cand[part], _sloped_strategy(st, slope))
            if bool(c.passed.any()):
                i = int(torch.nonzero(c.passed)[0])
                k, check = part.start + i, CheckBatch(*(None if t is None else t[i:i + 1] for t in c))
    if k is None:
        return None
    as_is = _replace(planner, float(res.temperature), 0)          # costs at the plan's own ε and T
    return run("straighten", as_is, getattr(res, "problem", None) or problem, cand[k:k + 1],
               res.precision.index(slice(b, b + 1)), check=check)


def _map_rescue(run, problem, planner, st, x0, seconds=float("inf")):
    """Laplace-initialised GVI: the MAP of the same factor graph from x0 (Levenberg–Marquardt,
    :class:`~torch_gvimp.GPMP2` with the kind's :func:`gpmp2_defaults` and at most
    ``st.map_gn_iterations``, for at most ``seconds``, stopped early when one of its means passes
    the own check at a multiple of ``st.map_gn_check_every``), then GVI from μ = MAP, Λ = GN Hessian / T
    (in what is left of the time budget); if none of those passes the own check, the MAP means
    themselves ("map path") when one of them does. Returns (result, check)."""
    from .gpmp2 import GPMP2
    from .linalg import BlockTridiag
    ts = time.perf_counter()
    kw = gpmp2_defaults(problem.robot)
    if st.map_gn_iterations is not None:
        kw["iterations"] = st.map_gn_iterations
    every, map_passed = st.map_gn_check_every, []
    if every:                              # stop the MAP once one of its means passes the own check
        last = kw.get("iterations", GPMP2.iterations)

        def stop(it, x, cost):
            if (it + 1) % every or it + 1 >= last:
                return False
            check = _strategy_check(problem, x, st)
            if bool(check.passed.any()):
                map_passed.append(check)            # the check of the MAP means handed back
                return True
            return False
        kw["callback"] = stop
    gn = _limited(GPMP2(**kw), seconds).solve(problem, init_mean=x0)
    _searched(run, "map", gn.iterations, time.perf_counter() - ts)
    T = st.map_temperature
    lap = BlockTridiag(gn.precision.diag / T, gn.precision.lower / T)
    steps = st.map_iterations
    if map_passed and st.map_iterations_passing is not None:     # the MAP itself is the fallback
        steps = st.map_iterations_passing
    start, start_lap, start_check = gn.mean, lap, map_passed[0] if map_passed else None
    if map_passed and st.map_passing_only:    # the passing MAP mean of lowest MAP cost alone
        ok = start_check.passed
        b = int(torch.argmin(torch.where(ok, gn.costs["total"], torch.full_like(gn.costs["total"], float("inf")))))
        one = slice(b, b + 1)
        start, start_lap = gn.mean[one], lap.index(one)
        start_check = CheckBatch(*(None if t is None else t[one] for t in start_check))
    # no GVI steps: the means are the MAP's, whose check the early stop made
    res, check = run("map rescue", _replace(planner, T, steps), problem, start, start_lap,
                     check=start_check if steps == 0 else None)
    res.settings = dict(res.settings, map_iterations=gn.iterations, map_seconds=time.perf_counter() - ts)
    if bool(check.passed.any()):
        return res, check
    raw, raw_check = run("map path", _replace(planner, T, 0), problem, gn.mean, lap,
                         check=map_passed[0] if map_passed else None)
    return _raw_or(run, raw, raw_check, res, check)


def _searched(run, name, iterations, seconds):
    """Record a search stage (:data:`SEARCH_STAGES`) with the stage runner ``run`` of
    :func:`plan_with_defaults` (a runner without ``searched`` records nothing)."""
    note = getattr(run, "searched", None)
    if note is not None:
        note(name, iterations, seconds)


def _raw_or(run, raw, raw_check, res, check):
    """A stage's raw candidates (the means it started from, just run) when one passes the own
    check, else its planned ones (then the raw stage, the last that ran, keeps no rows)."""
    if bool(raw_check.passed.any()):
        return raw, raw_check
    run.drop_last()
    return res, check


def _concat(results) -> PlanResult:
    """One PlanResult holding the seeds of several solves of the same problem, in order.
    Histories of different lengths are padded with their last row."""
    from .linalg import BlockTridiag
    L = max(r.history["total"].shape[0] for r in results)

    def pad(h):
        return torch.cat([h, h[-1:].expand(L - h.shape[0], *h.shape[1:])], 0) if h.shape[0] < L else h
    keys = [k for k in results[0].history if all(k in r.history for r in results)]
    ckeys = [k for k in results[0].costs if all(k in r.costs for r in results)]
    lower = None if any(r.cov_lower is None for r in results) else torch.cat([r.cov_lower for r in results])
    first = results[0]
    return PlanResult(mean=torch.cat([r.mean for r in results]),
                      precision=BlockTridiag(torch.cat([r.precision.diag for r in results]),
                                             torch.cat([r.precision.lower for r in results])),
                      marginal_covariances=torch.cat([r.marginal_covariances for r in results]),
                      costs={k: torch.cat([r.costs[k] for r in results]) for k in ckeys},
                      history={k: torch.cat([pad(r.history[k]) for r in results], 1) for k in keys},
                      converged=torch.cat([r.converged for r in results]), iterations=first.iterations,
                      problem=first.problem, temperature=results[-1].temperature, wall_time=0.0,
                      settings=dict(first.settings), cov_lower=lower)


def _limited(solver, seconds: float):
    """``solver`` (a GVIPlanner or GPMP2) with its ``time_limit`` lowered to ``seconds`` (at least
    1 ms: a stage that starts always makes one iteration); unchanged when ``seconds`` is inf."""
    if seconds == float("inf"):
        return solver
    limit = max(float(seconds), 1e-3)
    if solver.time_limit is not None:
        limit = min(limit, solver.time_limit)
    return replace(solver, time_limit=limit)


def _replace(planner, T, iterations, **changes):
    """A copy of ``planner`` running ``iterations`` steps at the fixed temperature T (T None: its
    own schedule), with ``changes`` to other fields."""
    kw = {f: getattr(planner, f) for f in planner.__dataclass_fields__}
    if T is not None:
        kw.update(temperature=T, high_temperature=None, low_temp_iterations=0)
    kw.update(iterations=iterations, callback=None, progress=False, **changes)
    return type(planner)(**kw)
