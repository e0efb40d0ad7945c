"""Multi-seed exploration: differently initialised plans, ranked and grouped into distinct solutions.

A batch of K plans of one problem (one ``solve`` call) usually lands in a few local optima, e.g.
through a gap or around an obstacle. :func:`torch_gvimp.seeds.mixed` makes K initial means of three kinds:

- ``line``: the straight line in configuration space (always seed 0);
- ``bridge``: the straight line plus a sample of the GP prior bridge
  (:func:`torch_gvimp.seeds.bridge_samples`), a smooth perturbation that keeps start and goal;
- ``via``: the GP-prior mean through a random via-point: the MAP of the boundary + GP factors plus
  one quadratic factor ½ w ‖q_m − v‖² pulling support state m to a configuration v drawn inside the
  scene bounds (point robots) or the joint limits (arms), preferring collision-free draws. Being a
  GP posterior mean it has the prior's smooth (piecewise-cubic) velocities.

:func:`rank` orders the plans by their total objective V = prior + collision + entropy (the
paper's risk measure; for GPMP2 results the MAP cost) and groups plans whose mean trajectories are
within ``threshold`` of each other, measured by the symmetric Hausdorff distance between their
configuration-space paths (polylines through the support configurations, densely sampled),

    dist(a, b) = max( max_{p ∈ a} min_{p' ∈ b} ‖p − p'‖,  max_{p' ∈ b} min_{p ∈ a} ‖p − p'‖ ),

so that each group is one distinct solution, represented by its lowest-cost member.

Example:
    >>> import torch, torch_gvimp as tg
    >>> from torch_gvimp import explore, seeds
    >>> scene = tg.scenes.load("narrow_gap")
    >>> problem = scene.make_problem(0)
    >>> init = seeds.mixed(problem, 4, torch.Generator().manual_seed(0))
    >>> init.shape
    torch.Size([4, 15, 4])
    >>> result = scene.make_planner(iterations=4).solve(problem, init_mean=init)
    >>> solutions = explore.rank(result)
    >>> [s.costs["total"] for s in solutions] == sorted(s.costs["total"] for s in solutions)
    True
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import torch

from .seeds import init_kinds

__all__ = ["Solution", "result_kinds", "trajectory_distances", "default_threshold", "rank", "centre_path_clear"]


def result_kinds(result, seeds: int | None = None, kinds: list | None = None) -> list[str]:
    """One label per row of a result: the K round-0 seeds get ``kinds`` (default
    :func:`init_kinds` (K), or line + bridges for a ``plan_with_defaults`` result with
    ``init="bridge"``); the rows of a :func:`torch_gvimp.defaults.plan_with_defaults` result
    beyond them come from its later stages, ``restart 1``, ``restart 2``, ... (K fresh seeds per
    round) and ``map rescue``. K defaults to the rows of stage ``plan 0`` (else all rows)."""
    B = int(result.mean.shape[0])
    report = getattr(result, "report", None)
    stages = report.stages if report is not None else ()
    if seeds is None:
        first = next((st.rows for st in stages if st.stage == "plan 0"), None)
        seeds = int(first[1] - first[0]) if first else B
    seeds = max(1, min(int(seeds), B))
    if kinds is None:
        if report is not None and report.strategy.get("init") == "bridge":
            kinds = ["line"] + ["bridge"] * (seeds - 1)
        else:
            kinds = init_kinds(seeds)
    out = list(kinds[:seeds]) + ["restart"] * (B - seeds)
    for st in stages:
        name, rows = st.stage, st.rows
        if rows[0] < seeds:
            continue
        label = "map rescue" if name.startswith("map") else (
            f"restart {name.split()[-1]}" if name.startswith(("plan", "polish")) else name)
        for b in range(int(rows[0]), min(int(rows[1]), B)):
            out[b] = label
    return out


def trajectory_distances(mean: torch.Tensor, dof: int, density: int = 8) -> torch.Tensor:
    """(B, B) symmetric Hausdorff distances between the configuration paths of means (B, N, D).

    Each path is the polyline through its support configurations, sampled ``density`` times per
    segment; dist(a, b) = max(max_{p ∈ a} min_{p' ∈ b} ‖p − p'‖, max_{p' ∈ b} min_{p ∈ a} ‖p − p'‖).
    It compares routes, not timings: two plans through the same gap at different speeds are close."""
    q = mean[..., :dof].detach()
    B, N, n = q.shape
    s = torch.arange(density, dtype=q.dtype, device=q.device) / density
    seg = q[:, :-1, None, :] + s[None, None, :, None] * (q[:, 1:, None, :] - q[:, :-1, None, :])
    pts = torch.cat([seg.reshape(B, -1, n), q[:, -1:]], 1)                   # (B, M, n)
    out = torch.zeros(B, B, dtype=q.dtype, device=q.device)
    for a in range(B):
        d = torch.cdist(pts[a].expand(B, -1, -1), pts)                      # (B, M, M)
        out[a] = torch.maximum(d.amin(-1).amax(-1), d.amin(-2).amax(-1))
    return torch.maximum(out, out.T)


def default_threshold(problem) -> float:
    """10 % of the start–goal distance in configuration space (at least 1e-3)."""
    q0 = problem.start_state[..., : problem.dof]
    q1 = problem.goal_state[..., : problem.dof]
    return max(0.1 * float(torch.linalg.vector_norm(q1 - q0, dim=-1).max()), 1e-3)


def centre_path_clear(problem, mean: torch.Tensor) -> torch.Tensor:
    """(B,) bool: for a point robot, the mean's centre keeps sdf > 0 at every interior support
    state (SPEC §4's success test in the paper's 2-D scenes, where r acts as a checking radius)."""
    q = mean[:, 1:-1, : problem.dof]
    with torch.no_grad():
        return (problem.sdf(q) > 0).all(-1)


@dataclass
class Solution:
    """One distinct solution of a multi-seed plan.

    Attributes:
        rank: 1 for the lowest total objective.
        index: batch index of the representative (the lowest-cost member).
        members: batch indices of every plan in the group, lowest cost first.
        costs: cost parts of the representative (prior, collision, entropy, total, ...).
        collision_free: the representative's strict sphere check (SPEC §4).
        clearance: its smallest sphere clearance sdf(c) − r (negative: penetration depth).
        converged: whether its optimisation converged.
        centre_clear: point robots only: the centre path stays at sdf > 0 (else None).
        collision_drop: point robots only: relative fall of the obstacle cost Σψ at the mean
            from the straight line (1 = gone); None for arms.
        kind: how the representative was initialised (line / bridge / via; restart r or map
            rescue for the later stages of a multi-stage plan), when known.
        own_check: whether the representative passed the planner's own dense check
            (:func:`torch_gvimp.defaults.own_check`), for results of
            :func:`~torch_gvimp.defaults.plan_with_defaults`; else None.
    """

    rank: int
    index: int
    members: list
    costs: dict
    collision_free: bool
    clearance: float
    converged: bool
    centre_clear: bool | None = None
    collision_drop: float | None = None
    kind: str | None = None
    extra: dict = field(default_factory=dict)
    own_check: bool | None = None

    @property
    def success(self) -> bool:
        """collision_free, or for a point robot SPEC §4's criterion: centre path clear and the
        obstacle cost down by at least 90 % from the straight line."""
        if self.collision_free:
            return True
        return bool(self.centre_clear) and self.collision_drop is not None and self.collision_drop >= 0.9

    def to_dict(self) -> dict:
        d = asdict(self)
        d["success"] = self.success
        return d


def _is_point_robot(robot) -> bool:
    from .robots import PointRobot
    return isinstance(robot, PointRobot)


def rank(result, threshold: float | None = None, kinds: list | None = None) -> list[Solution]:
    """Distinct solutions of a batched result, best first.

    Plans are sorted by ``costs["total"]`` (NaN last); each joins the nearest existing group whose
    representative is within ``threshold`` (:func:`trajectory_distances`), else starts a new group.
    For a result with a :class:`~torch_gvimp.result.PlanReport` (from
    :func:`torch_gvimp.defaults.plan_with_defaults`) the plan it hands out comes first, then the
    plans that pass its own check, then the others, each by total objective: solution 1 is always
    ``report.best_index``.

    Args:
        result: a PlanResult with B ≥ 1 plans of one problem.
        threshold: grouping distance in configuration units (default :func:`default_threshold`).
        kinds: optional list of B initialisation kinds (see :func:`init_kinds`,
            :func:`result_kinds`) to report.
    Returns:
        list of :class:`Solution`, ranked as above.
    """
    problem = result.problem
    if threshold is None:
        threshold = default_threshold(problem)
    if not (threshold > 0) or not math.isfinite(threshold):
        raise ValueError(f"threshold must be a finite distance > 0, got {threshold!r}: e.g. threshold=1.0")
    mean = result.mean.detach()
    total = result.costs["total"].detach().double().cpu()
    key = torch.where(torch.isfinite(total), total, torch.full_like(total, math.inf))
    order = torch.argsort(key, stable=True).tolist()
    B = len(order)
    report = getattr(result, "report", None)
    passed = None
    if report is not None and len(report.checks) == B:        # a report of these rows
        passed = report.column("passed")
        order = sorted(order, key=lambda b: not passed[b])          # stable: by total within each
        if 0 <= report.best_index < B:
            order = [report.best_index] + [b for b in order if b != report.best_index]
    if kinds is not None and len(kinds) != B:
        raise ValueError(f"kinds has {len(kinds)} labels for {B} plans; give one per plan (see result_kinds)")
    dist = trajectory_distances(mean, problem.dof).cpu()
    groups: list[list[int]] = []
    for b in order:
        best, best_d = None, None
        for g in groups:
            d = float(dist[b, g[0]])
            if d <= threshold and (best_d is None or d < best_d):
                best, best_d = g, d
        if best is None:
            groups.append([b])
        else:
            best.append(b)
    clearance = result.clearance.detach().cpu()
    converged = result.converged.detach().cpu()
    point = _is_point_robot(problem.robot)
    centre = drop = None
    if point:
        centre = centre_path_clear(problem, mean).cpu()
        with torch.no_grad():
            c_mean = problem.state_cost(mean)["collision"].double().cpu()
            line = problem.straight_line(mean.shape[0])
            c_line = problem.state_cost(line)["collision"].double().cpu()
        drop = torch.where(c_line > 0, 1 - c_mean / c_line.clamp_min(1e-300), torch.ones_like(c_mean))
    out = []
    for r, g in enumerate(groups, 1):
        b = g[0]
        out.append(Solution(
            rank=r, index=b, members=list(g),
            costs={k: float(v[b]) for k, v in result.costs.items()},
            collision_free=bool(clearance[b] >= 0), clearance=float(clearance[b]), converged=bool(converged[b]),
            centre_clear=None if centre is None else bool(centre[b]),
            collision_drop=None if drop is None else float(drop[b]),
            kind=None if kinds is None else kinds[b], own_check=None if passed is None else bool(passed[b])))
    return out
