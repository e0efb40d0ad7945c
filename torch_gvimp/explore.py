"""Multi-seed exploration: differently initialised plans, ranked and grouped into distinct solutions.

A batch of K plans of one problem (one ``solve`` call) usually lands in a few local optima, e.g.
through a gap or around an obstacle. :func:`initial_means` makes K initial means of three kinds:

- ``line``: the straight line in configuration space (always seed 0);
- ``bridge``: the straight line plus a sample of the GP prior bridge
  (:func:`torch_gvimp.gvi.bridge_samples`), a smooth perturbation that keeps start and goal;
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
    >>> from torch_gvimp import explore
    >>> scene = tg.scenes.load("narrow_gap")
    >>> problem = scene.make_problem(0)
    >>> init = explore.initial_means(problem, 4, torch.Generator().manual_seed(0))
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

from .gvi import bridge_samples
from .linalg import BlockTridiag

__all__ = ["Solution", "initial_means", "init_kinds", "result_kinds", "via_point_means", "sample_bounds",
           "trajectory_distances", "default_threshold", "rank", "centre_path_clear"]


def init_kinds(k: int) -> list[str]:
    """Kind of each of k initial means made by :func:`initial_means`: ``line`` first, then
    ⌊(k−1)/2⌋ ``bridge`` and the rest ``via``."""
    if not isinstance(k, int) or isinstance(k, bool) or k < 1:
        raise ValueError(f"the number of seeds must be an integer >= 1, got {k!r}")
    n_bridge = (k - 1) // 2
    return ["line"] + ["bridge"] * n_bridge + ["via"] * (k - 1 - n_bridge)


def result_kinds(result, seeds: int | None = None, kinds: list | None = None) -> list[str]:
    """One label per row of a result: the K round-0 seeds get ``kinds`` (default
    :func:`init_kinds` (K), or line + bridges for a ``plan_with_defaults`` result with
    ``init="bridge"``); the rows of a :func:`torch_gvimp.defaults.plan_with_defaults` result
    beyond them come from its later stages, ``restart 1``, ``restart 2``, ... (K fresh seeds per
    round) and ``map rescue``. K defaults to the rows of stage ``plan 0`` (else all rows)."""
    B = int(result.mean.shape[0])
    settings = result.settings if isinstance(getattr(result, "settings", None), dict) else {}
    stages = settings.get("stages") or []
    if seeds is None:
        first = next((st["rows"] for st in stages if st.get("stage") == "plan 0"), None)
        seeds = int(first[1] - first[0]) if first else B
    seeds = max(1, min(int(seeds), B))
    if kinds is None:
        if (settings.get("strategy") or {}).get("init") == "bridge":
            kinds = ["line"] + ["bridge"] * (seeds - 1)
        else:
            kinds = init_kinds(seeds)
    out = list(kinds[:seeds]) + ["restart"] * (B - seeds)
    for st in stages:
        name, rows = str(st.get("stage", "")), st.get("rows")
        if not rows or rows[0] < seeds:
            continue
        label = "map rescue" if name.startswith("map") else (
            f"restart {name.split()[-1]}" if name.startswith(("plan", "polish")) else name)
        for b in range(int(rows[0]), min(int(rows[1]), B)):
            out[b] = label
    return out


def sample_bounds(problem) -> tuple[torch.Tensor, torch.Tensor]:
    """(lower (n,), upper (n,)) box that via-points are drawn from: the joint limits where the
    robot has finite ones, else, for a point robot living in its SDF's space, the SDF's bounds
    shrunk by the robot's largest sphere radius, else [−π, π]."""
    n = problem.dof
    like = dict(dtype=problem.dtype, device=problem.device)
    lo = torch.full((n,), -math.pi, **like)
    hi = torch.full((n,), math.pi, **like)
    robot, sdf = problem.robot, problem.sdf
    if getattr(robot, "joint_limits", None) is None and n == getattr(sdf, "dim", -1) and hasattr(sdf, "bounds"):
        b_lo, b_hi = (t.to(**like) for t in sdf.bounds)
        r = float(robot.radii.max()) if getattr(robot, "num_spheres", 0) else 0.0
        r = min(r, 0.25 * float((b_hi - b_lo).min()))
        lo, hi = b_lo + r, b_hi - r
    limits = getattr(robot, "joint_limits", None)
    if limits is not None:
        l_lo, l_hi = (t.to(**like) for t in limits)
        lo = torch.where(torch.isfinite(l_lo), l_lo, lo)
        hi = torch.where(torch.isfinite(l_hi), l_hi, hi)
    return lo, hi


def via_point_means(problem, via: torch.Tensor, index, weight: float | None = None) -> torch.Tensor:
    """GP-prior means through via-points, with the start and goal states held exactly: (B, N, D).

    With x_0 = x_start and x_{N−1} = x_goal fixed, the interior states minimise
    Σ ψ_GP + ½ w ‖q_m − v‖², a linear least-squares problem on the block-tridiagonal interior of
    the GP precision P: P_int x_int = w E_mᵀ v − P[1,0] x_0 − P[N−2,N−1] x_{N−1}, solved with the
    block Cholesky. The result is a posterior mean of the constant-velocity prior: piecewise-cubic
    positions with consistent velocities.

    Args:
        problem: the Problem (one boundary pair, or B of them).
        via: (B, n) via configurations.
        index: (B,) int support-state index m of each via-point (1 ≤ m ≤ N−2), or one int.
        weight: w (default 1 / boundary_cov: the via-point is met about as tightly as a boundary).
    """
    via = torch.as_tensor(via, dtype=problem.dtype, device=problem.device)
    B, n = via.shape
    N, D = problem.n_states, problem.state_dim
    idx = torch.as_tensor(index, device=problem.device).reshape(-1).expand(B)
    if bool(((idx < 1) | (idx > N - 2)).any()):
        raise ValueError(f"via-point indices must lie in 1..{N - 2} (interior states), got {idx.tolist()}")
    w = 1.0 / float(problem.boundary_cov) if weight is None else float(weight)
    x0 = problem.start_state.expand(B, -1) if problem.start_state.shape[0] == 1 else problem.start_state
    x1 = problem.goal_state.expand(B, -1) if problem.goal_state.shape[0] == 1 else problem.goal_state
    if x0.shape[0] != B or x1.shape[0] != B:
        raise ValueError(f"{B} via-points do not match a problem batch of {problem.batch_size}")
    diag, lower = problem.gp.hessian_blocks(B, N)                    # GP factor only: (B, N, D, D), (B, N−1, D, D)
    d_int = diag[:, 1:-1].clone()
    l_int = lower[:, 1:-1]
    rhs = torch.zeros(B, N - 2, D, dtype=problem.dtype, device=problem.device)
    rhs[:, 0] -= (lower[:, 0] @ x0.unsqueeze(-1)).squeeze(-1)                   # P[1, 0] x_0
    rhs[:, -1] -= (lower[:, -1].mT @ x1.unsqueeze(-1)).squeeze(-1)             # P[N−2, N−1] x_{N−1}
    rows = torch.arange(B, device=problem.device)
    eye = torch.eye(n, dtype=problem.dtype, device=problem.device)
    d_int[rows, idx - 1, :n, :n] += w * eye
    rhs[rows, idx - 1, :n] += w * via
    inner = BlockTridiag(d_int, l_int).solve(rhs)
    return torch.cat([x0[:, None], inner, x1[:, None]], 1)


def _draw_via(problem, count: int, generator, tries: int = 32) -> torch.Tensor:
    """count via configurations (count, n) inside :func:`sample_bounds`; per via-point the first
    of ``tries`` uniform draws whose collision spheres are clear, else the clearest draw."""
    lo, hi = sample_bounds(problem)
    u = torch.rand(count, tries, problem.dof, generator=generator, dtype=problem.dtype).to(problem.device)
    cand = lo + u * (hi - lo)
    with torch.no_grad():
        clear = problem.obstacle.clearance(cand)                            # (count, tries)
    ok = clear >= 0
    first_ok = torch.where(ok.any(-1), ok.to(torch.int8).argmax(-1), clear.argmax(-1))
    return cand[torch.arange(count, device=cand.device), first_ok]


def initial_means(problem, k: int, generator: torch.Generator | None = None, bridge_std: float = 1.0) -> torch.Tensor:
    """k initial means per problem, mixing the kinds of :func:`init_kinds`: (Bp·k, N, D), problem-major.

    Args:
        problem: the Problem (Bp = problem.batch_size boundary pairs).
        k: initial means per problem.
        generator: torch.Generator (CPU) for the bridge samples, via-points and their times.
        bridge_std: scale of the GP-bridge perturbations.

    Pass the result as ``init_mean=`` to :meth:`GVIPlanner.solve` or :meth:`GPMP2.solve`.
    """
    kinds = init_kinds(k)
    n_bridge, n_via = kinds.count("bridge"), kinds.count("via")
    line = problem.straight_line()                                            # (Bp, N, D)
    Bp, N, D = line.shape
    parts = [line.unsqueeze(1)]
    if n_bridge:
        noise = bridge_samples(problem, Bp * n_bridge, generator).reshape(Bp, n_bridge, N, D)
        parts.append(line.unsqueeze(1) + bridge_std * noise)
    if n_via:
        via = _draw_via(problem, Bp * n_via, generator)
        lo_i, hi_i = max(1, N // 4), max(1, min(N - 2, (3 * N) // 4))
        m = torch.randint(lo_i, hi_i + 1, (Bp * n_via,), generator=generator).to(problem.device)
        rep = problem.repeat(n_via) if Bp > 1 else problem
        parts.append(via_point_means(rep, via, m).reshape(Bp, n_via, N, D))
    return torch.cat(parts, 1).reshape(Bp * k, N, D)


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
    For a result of :func:`torch_gvimp.defaults.plan_with_defaults` (``settings["best_index"]``
    and ``settings["own_check"]``) the plan it hands out comes first, then the plans that pass
    its own check, then the others, each by total objective: solution 1 is always
    ``settings["best_index"]``.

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
    settings = result.settings if isinstance(getattr(result, "settings", None), dict) else {}
    passed = (settings.get("own_check") or {}).get("passed")
    if passed is not None and len(passed) == B:
        order = sorted(order, key=lambda b: not passed[b])          # stable: by total within each
    else:
        passed = None
    first = settings.get("best_index")     # with own_check of B plans: the settings belong to these rows
    if passed is not None and isinstance(first, int) and not isinstance(first, bool) and 0 <= first < B:
        order = [first] + [b for b in order if b != first]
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
