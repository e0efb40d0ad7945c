"""Initial means of a plan: one module, one name per job.

Every planner and every strategy starts from (B, N, D) trajectories made here:

- :func:`bridge_samples`: zero-mean samples of the GP prior bridge (boundary + GP factors with
  zero targets), the smooth perturbation every other kind is built from;
- :func:`line_and_bridges`: per boundary pair the straight line first, then straight line +
  ``seed_std`` × bridge samples (the default of ``GVIPlanner.solve(seeds=K)`` and
  ``GPMP2.solve(seeds=K)``; optionally pulled inside the joint limits);
- :func:`via_point_means`: GP-prior means through random via-points (see
  :func:`torch_gvimp.explore`'s docstring for the idea);
- :func:`mixed`: the straight line, bridges and via-point means in the proportions of
  :func:`init_kinds`;
- :func:`inside_limits`: x ← base + α (x − base) with the largest α ∈ [0, 1] that keeps every
  support configuration inside the joint limits;
- :func:`for_strategy`: what :func:`torch_gvimp.defaults.plan_with_defaults` plans in round 0
  (``strategy.init`` picks :func:`line_and_bridges` or :func:`mixed`);
- :func:`check_init_mean`: the one check (and velocity completion) of a user's ``init_mean``.

Shapes: Bp boundary pairs, k seeds per pair, N support states, n dof, D = 2n.
"""
from __future__ import annotations

import math

import torch

from .linalg import BlockTridiag

__all__ = ["bridge_samples", "line_and_bridges", "via_point_means", "sample_bounds", "init_kinds", "mixed",
           "inside_limits", "for_strategy", "check_init_mean"]


def bridge_samples(problem, k: int, generator=None) -> torch.Tensor:
    """k zero-mean samples of the GP prior bridge (GP + boundary factors with zero targets):
    (k, N, D). Added to the straight line they give smooth random initialisations that keep the
    start and goal."""
    diag, lower = problem.prior_precision(1)
    chol = BlockTridiag(diag, lower).factor()
    eps = torch.randn(1, k, problem.n_states, problem.state_dim, generator=generator,
                      dtype=problem.dtype).to(problem.device)
    return chol.sample(eps)[0]


def line_and_bridges(problem, k: int, seed_std: float = 1.0, generator=None, *, base: torch.Tensor | None = None,
                     keep_inside_limits: bool = False) -> torch.Tensor:
    """(Bp·k, N, D), problem-major: per boundary pair ``base`` (default the straight line) first,
    then base + ``seed_std`` × :func:`bridge_samples`; with ``keep_inside_limits`` every bridge seed
    is moved towards the base by :func:`inside_limits`."""
    line = problem.straight_line() if base is None else base.reshape(-1, problem.n_states, problem.state_dim)
    if k == 1:
        return line.clone() if base is not None else line
    Bp = line.shape[0]
    noise = bridge_samples(problem, Bp * (k - 1), generator).to(line)
    noise = noise.reshape(Bp, k - 1, *line.shape[1:]) * seed_std
    x = line.unsqueeze(1) + noise                                                # (Bp, k−1, N, D)
    if keep_inside_limits:
        x = torch.stack([inside_limits(problem, x[p], line[p:p + 1]) for p in range(Bp)])
    return torch.cat([line.unsqueeze(1), x], 1).reshape(-1, *line.shape[1:])


def init_kinds(k: int) -> list[str]:
    """Kind of each of k initial means made by :func:`mixed`: ``line`` first, then
    ⌊(k−1)/2⌋ ``bridge`` and the rest ``via``."""
    if not isinstance(k, int) or isinstance(k, bool) or k < 1:
        raise ValueError(f"the number of seeds must be an integer >= 1, got {k!r}")
    n_bridge = (k - 1) // 2
    return ["line"] + ["bridge"] * n_bridge + ["via"] * (k - 1 - n_bridge)


def sample_bounds(problem) -> tuple[torch.Tensor, torch.Tensor]:
    """(lower (n,), upper (n,)) box that via-points are drawn from: the joint limits where the
    robot has finite ones, else, for a point robot living in its SDF's space, the SDF's bounds
    (a grid-free PrimitiveSDF's padded by half their longest side) shrunk by the robot's largest
    sphere radius, else [−π, π]."""
    n = problem.dof
    like = dict(dtype=problem.dtype, device=problem.device)
    lo = torch.full((n,), -math.pi, **like)
    hi = torch.full((n,), math.pi, **like)
    robot, sdf = problem.robot, problem.sdf
    if getattr(robot, "joint_limits", None) is None and n == getattr(sdf, "dim", -1) and hasattr(sdf, "bounds"):
        b_lo, b_hi = (t.to(**like) for t in sdf.bounds)
        if not hasattr(sdf, "values"):      # a grid-free field's bounds hug its obstacles: pad them as an automatic grid is
            pad = max(0.5 * float((b_hi - b_lo).max()), 1e-3)
            b_lo, b_hi = b_lo - pad, b_hi + pad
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


def mixed(problem, k: int, generator: torch.Generator | None = None, bridge_std: float = 1.0) -> torch.Tensor:
    """k initial means per problem, mixing the kinds of :func:`init_kinds`: (Bp·k, N, D), problem-major.

    Args:
        problem: the Problem (Bp = problem.batch_size boundary pairs).
        k: initial means per problem.
        generator: torch.Generator (CPU) for the bridge samples, via-points and their times.
        bridge_std: scale of the GP-bridge perturbations.

    Pass the result as ``init_mean=`` to :meth:`GVIPlanner.solve` or :meth:`GPMP2.solve`.

    Example:
        >>> import torch, torch_gvimp as tg
        >>> from torch_gvimp import seeds
        >>> problem = tg.scenes.load("narrow_gap").make_problem(0)
        >>> seeds.mixed(problem, 4, torch.Generator().manual_seed(0)).shape
        torch.Size([4, 15, 4])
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


def inside_limits(problem, means: torch.Tensor, base: torch.Tensor | None = None) -> torch.Tensor:
    """means (B, N, D) moved towards ``base`` (default the straight line, which lies inside the
    limits when start and goal do), x ← base + α (x − base) with the largest α ∈ [0, 1] per mean
    that keeps every support configuration inside the robot's joint limits.

    A seed that starts outside the limits sits against the stiff joint-limit factor and rarely
    recovers in the iterations a plan has (on hard WAM-desk problems a third of the bridge seeds
    did)."""
    limits = getattr(problem.robot, "joint_limits", None)
    if limits is None:
        return means
    base = problem.straight_line() if base is None else base.reshape(1, problem.n_states, problem.state_dim)
    base = base.to(means)
    n = problem.dof
    lo, hi = (torch.as_tensor(t).to(means) for t in limits)
    q0, dq = base[..., :n], means[..., :n] - base[..., :n]
    inf = torch.full_like(dq, float("inf"))
    room = torch.where(dq > 0, (hi - q0) / dq.clamp_min(1e-30),
                       torch.where(dq < 0, (lo - q0) / dq.clamp_max(-1e-30), inf))
    alpha = room.clamp_min(0).flatten(1).amin(-1).clamp(max=1.0)            # (B,)
    return base + alpha[:, None, None] * (means - base)


def for_strategy(problem, k: int, generator, strategy) -> torch.Tensor:
    """(k, N, D) round-0 means of :func:`torch_gvimp.defaults.plan_with_defaults` (give the same
    ones to GPMP2 for a fair comparison): the straight line first, then per ``strategy.init``
    GP-bridge perturbations (:func:`line_and_bridges`, "bridge") or the mix of :func:`mixed`
    ("mixed"), each pulled inside the joint limits when ``strategy.keep_inside_limits``
    (:func:`inside_limits`). ``strategy`` is a :class:`~torch_gvimp.defaults.Strategy` (e.g.
    ``defaults.strategy_defaults(robot)``)."""
    if strategy.init not in ("bridge", "mixed"):
        raise ValueError(f"init must be 'bridge' or 'mixed', got {strategy.init!r}")
    if strategy.init == "mixed" and k > 1:
        x = mixed(problem, k, generator, strategy.seed_std)
        return inside_limits(problem, x) if strategy.keep_inside_limits else x
    return line_and_bridges(problem, k, strategy.seed_std, generator, base=problem.straight_line(),
                            keep_inside_limits=strategy.keep_inside_limits)


def check_init_mean(problem, init_mean, *, velocities: bool = True) -> torch.Tensor:
    """A user's initial means as (B, N, D) on the problem's dtype/device (a copy).

    init_mean: (B, N, D) or (N, D); with ``velocities`` also (B, N, n) configurations, completed
    with finite-difference velocities. Raises ValueError for another shape or NaN/inf."""
    x = torch.as_tensor(init_mean).to(dtype=problem.dtype, device=problem.device)
    if x.ndim == 2:
        x = x.unsqueeze(0)
    N, n = problem.n_states, problem.dof
    widths = (n, 2 * n) if velocities else (2 * n,)
    if x.ndim != 3 or x.shape[1] != N or x.shape[2] not in widths:
        also = f" or (B, {N}, {n})" if velocities else ""
        raise ValueError(f"init_mean must be (B, N, D) = (B, {N}, {2 * n}){also}, got {tuple(x.shape)}")
    if not torch.isfinite(x).all():
        raise ValueError("init_mean contains NaN or inf; give finite initial means")
    if x.shape[2] == n:
        v = torch.gradient(x, spacing=problem.dt, dim=1)[0]
        x = torch.cat([x, v], -1)
    return x.clone()
