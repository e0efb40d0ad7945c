"""From a collision-free path to GVI-MP initial means: global seeds for hard scenes.

Shapes (see :mod:`torch_gvimp.shapes`): M path vertices, N support states, n dof, D = 2n, k seeds.
"""
from __future__ import annotations

import math
import time

import torch

from .rrt import rrt_connect, shortcut
from .validity import sphere_validity

__all__ = ["path_to_mean", "global_seed_means", "seed_settings"]


def _intervals_per_edge(lengths: torch.Tensor, intervals: int) -> list[int]:
    """Split ``intervals`` support intervals among edges of the given lengths, each edge at least
    one, by giving the next interval to the edge whose spacing length/count is largest (this
    minimises the largest spacing)."""
    counts = [1] * lengths.numel()
    ls = lengths.tolist()
    for _ in range(intervals - len(counts)):
        j = max(range(len(counts)), key=lambda e: (ls[e] / counts[e], -e))
        counts[j] += 1
    return counts


def path_to_mean(path: torch.Tensor, n_states: int, total_time: float) -> torch.Tensor:
    """Initial GVI mean (N, 2n) from a path (M, n).

    Positions: when the path has at most N vertices every vertex becomes a support state and the
    N − 1 intervals are shared among its edges by length (each edge at least one, equal spacing
    within an edge), so the polyline through the support configurations *is* the path and keeps
    its validity; with more vertices than N, N positions equally spaced in arc length.
    Velocities: with dt = total_time / (N − 1), the central differences
    q̇_i = (q_{i+1} − q_{i−1}) / (2 dt) at interior states and zero at both ends (the problem's
    start and goal states have zero velocity).

    Args:
        path: (M, n) configurations, M ≥ 2, from start to goal.
        n_states: N ≥ 3.
        total_time: trajectory duration (> 0).

    Returns:
        (N, 2n) states [q, q̇] in path's dtype/device; pass ``mean[None]`` (or a stack of several)
        as ``init_mean`` to :meth:`~torch_gvimp.GVIPlanner.solve`.

    Example:
        >>> import torch
        >>> from torch_gvimp.seeding import path_to_mean
        >>> m = path_to_mean(torch.tensor([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), n_states=5, total_time=4.0)
        >>> m[:, :2].tolist()
        [[0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [1.0, 0.5], [1.0, 1.0]]
    """
    if path.ndim != 2 or path.shape[0] < 2:
        raise ValueError(f"path must be (M, n) with M >= 2 vertices, got {tuple(path.shape)}")
    if not (isinstance(n_states, int) and n_states >= 3):
        raise ValueError(f"n_states must be an integer >= 3, got {n_states!r}")
    if not total_time > 0:
        raise ValueError(f"total_time must be > 0, got {total_time!r}")
    N = n_states
    lengths = (path[1:] - path[:-1]).norm(dim=-1)
    keep = torch.cat([torch.ones(1, dtype=torch.bool, device=path.device), lengths > 0])
    keep[-1] = True
    path = path[keep] if path.shape[0] > 2 else path
    lengths = (path[1:] - path[:-1]).norm(dim=-1)
    if path.shape[0] <= N and float(lengths.sum()) > 0:
        counts = _intervals_per_edge(lengths, N - 1)
        parts = []
        for e, c in enumerate(counts):
            s = torch.arange(c, dtype=path.dtype, device=path.device)[:, None] / c
            parts.append(path[e] + s * (path[e + 1] - path[e]))
        q = torch.cat(parts + [path[-1:]], 0)
    else:
        cum = torch.cat([lengths.new_zeros(1), torch.cumsum(lengths, 0)])
        s = torch.linspace(0, float(cum[-1]), N, dtype=path.dtype, device=path.device)
        i = torch.searchsorted(cum, s, right=True).clamp(1, path.shape[0] - 1) - 1
        w = ((s - cum[i]) / (cum[i + 1] - cum[i]).clamp_min(1e-300)).clamp(0, 1)[:, None]
        q = path[i] + w * (path[i + 1] - path[i])
        q[0], q[-1] = path[0], path[-1]
    dt = total_time / (N - 1)
    v = torch.zeros_like(q)
    v[1:-1] = (q[2:] - q[:-2]) / (2 * dt)
    return torch.cat([q, v], -1)


def seed_settings(problem) -> dict:
    """The sampling settings :func:`global_seed_means` uses by default for this problem: a dict of
    ``resolution`` (largest joint step between checked configurations), ``step`` (extend length:
    2.5 % of the sampling box's diagonal, 0.33 rad for the WAM), ``margin`` (clearance asked of
    every sphere), ``fallback_margin``, ``lower``,
    ``upper`` (sampling box: the joint limits, or for a point robot its SDF's bounds shrunk by its
    radius, :func:`torch_gvimp.seeds.sample_bounds`) and ``boundary_radius``.

    Resolution and margin: for a point robot (its configuration is its sphere's centre) the
    resolution is the SDF's cell size and the margin half of it, so the sphere between two checks
    stays clear (it moves at most one resolution, each check leaves it a margin of half of that);
    for an arm 0.05 rad, a margin of 5 cm and a ``fallback_margin`` of 1 cm (or half a cell, if
    more) for when the margin finds nothing in a quarter of the budget (the hand of a WAM fits
    through the 19 cm gaps of a cage only with less than 3 cm to spare). A sphere 1 m from the axis moves
    5 cm between checks, less than any sphere's diameter, so no obstacle thicker than a few
    centimetres is stepped over. Why 5 cm: on hard WAM-desk problems (a hand in one shelf cell to
    the cell above) GVI-MP from RRT paths found at a 2 cm margin ended in collision more often
    than from paths at 5 cm (the prior pulls a path that hugs the boards through them between
    support states).
    """
    from ..seeds import sample_bounds
    lower, upper = sample_bounds(problem)
    diag = float((upper - lower).norm())
    cell = float(getattr(problem.sdf, "cell_size", 0.0) or 0.0)
    point = getattr(problem.robot, "joint_limits", None) is None and problem.dof == getattr(problem.robot, "workspace_dim", -1)
    if point:
        radius = float(problem.robot.sphere_radii(lower).min())
        resolution = cell if cell > 0 else 0.25 * radius
        margin = fallback = 0.5 * resolution
    else:
        resolution = 0.05
        margin, fallback = 0.05, max(0.5 * cell, 0.01)
    step = 0.025 * diag
    return dict(resolution=resolution, step=step, margin=margin, fallback_margin=min(fallback, margin), lower=lower,
                upper=upper, boundary_radius=step)


def global_seed_means(problem, k: int, generator: torch.Generator | None = None, time_budget: float = 2.0,
                      **settings) -> torch.Tensor | None:
    """k initial means from collision-free paths of a sampling planner on the problem's own model.

    RRT-Connect searches (:func:`~torch_gvimp.seeding.rrt_connect`) run one after the
    other on :func:`~torch_gvimp.seeding.sphere_validity` (obstacles with a margin, self-collision
    when the problem has it, joint limits, ends in slight contact tolerated in their
    neighbourhood), each shortened by :func:`~torch_gvimp.seeding.shortcut` and turned into a
    mean by :func:`path_to_mean`, until k paths (at most ``searches``) are found or the time budget is spent. While no
    path is found the obstacle margin is ``margin`` for a quarter of the budget, then ``fallback_margin``
    (:func:`seed_settings`). If fewer than k paths were found
    the rest are GP-bridge perturbations of the found means (0.3 × the bridge's scale, cycled
    over them, kept inside the joint limits): duplicates would only repeat the same solve.

    Args:
        problem: the :class:`~torch_gvimp.Problem` (one start/goal pair).
        k: seeds wanted (≥ 1).
        generator: torch.Generator of the samples (deterministic for a seed when the searches
            end inside the budget).
        time_budget: seconds for all searches together (checked between rounds of a search).
        **settings: overrides of :func:`seed_settings` (``resolution``, ``step``, ``margin``,
            ``fallback_margin``, ``lower``, ``upper``, ``boundary_radius``), and ``batch`` (samples per round, default
            32), ``max_nodes`` (default 32768), ``shortcut_rounds`` (default 20) and ``local``
            (share of samples drawn near the growing tree, default 0.5: on four WAM cage goals
            plain RRT-Connect found no way in within 15 s, with half the samples local it found
            two), ``boundary_depth`` (the deepest contact of a start or goal the validity
            tolerates, :class:`~torch_gvimp.seeding.SphereValidity`'s default 0.02 m),
            ``self_margin`` and ``exact_margin`` (the clearance asked of every self-collision pair,
            and on top of it of a sphere against a link the robot models exactly; default 0) and
            ``searches`` (most paths searched for, default k: the rest are perturbations of the
            found ones, as when the budget runs out).

    Returns:
        (k, N, D) means in the problem's dtype/device, the searched ones first, or None when no
        search found a path in the budget (or the start or goal is deeper in contact than the
        validity tolerates).
    """
    if not (isinstance(k, int) and k >= 1):
        raise ValueError(f"k must be an integer >= 1, got {k!r}")
    if problem.batch_size != 1:
        raise ValueError(f"global_seed_means seeds one start/goal pair; this problem has {problem.batch_size}")
    t0 = time.perf_counter()
    st = seed_settings(problem)
    names = ("batch", "max_nodes", "shortcut_rounds", "local", "boundary_depth", "searches", "self_margin",
             "exact_margin")
    extra = {key: settings.pop(key) for key in names if key in settings}
    unknown = set(settings) - set(st)
    if unknown:
        raise ValueError(f"unknown setting(s) {sorted(unknown)}; known: {sorted(st) + list(names)}")
    st.update(settings)
    searches = extra.get("searches", k)
    if not (isinstance(searches, int) and not isinstance(searches, bool) and searches >= 1):
        raise ValueError(f"searches must be an integer >= 1, got {searches!r}")
    batch, max_nodes = extra.get("batch", 32), extra.get("max_nodes", 32768)
    n = problem.dof
    start, goal = problem.start_state[0, :n], problem.goal_state[0, :n]
    validity_kw = {key: extra[key] for key in ("boundary_depth", "self_margin", "exact_margin") if key in extra}
    checks = [sphere_validity(problem, m, boundary_radius=st["boundary_radius"], **validity_kw)
              for m in dict.fromkeys([st["margin"], st["fallback_margin"]])]
    checks = [v for v in checks if bool(v(torch.stack([start, goal])).all())]
    if not checks:
        return None
    valid = checks[0]
    means = []
    while len(means) < min(k, searches):
        elapsed = time.perf_counter() - t0
        left = time_budget - elapsed
        if left <= 0:
            break
        # the first margin gets a quarter of the budget while nothing is found; then the fallback
        cap = left if means or len(checks) == 1 else max(0.25 * time_budget - elapsed, 0.0)
        path = None
        if cap > 0:
            path = rrt_connect(valid, start, goal, st["lower"], st["upper"], generator=generator, max_time=cap,
                               max_nodes=max_nodes, step=st["step"], resolution=st["resolution"], batch=batch,
                               local=extra.get("local", 0.5))
        if path is None:
            if means or len(checks) == 1:
                break
            checks = checks[1:]
            valid = checks[0]
            continue
        path = shortcut(valid, path, generator=generator, rounds=extra.get("shortcut_rounds", 20), batch=batch,
                        resolution=st["resolution"])
        means.append(path_to_mean(path, problem.n_states, problem.total_time))
    if not means:
        return None
    found = torch.stack(means).to(dtype=problem.dtype, device=problem.device)
    if found.shape[0] == k:
        return found
    from ..seeds import bridge_samples, inside_limits
    base = found[torch.arange(k - found.shape[0], device=found.device) % found.shape[0]]
    noise = 0.3 * bridge_samples(problem, base.shape[0], generator).to(base)
    padded = torch.cat([inside_limits(problem, b[None] + e[None], b) for b, e in zip(base, noise)])
    return torch.cat([found, padded])
