"""Batched RRT-Connect and shortcut smoothing in configuration space.

The only expensive operation of a sampling planner is the validity check; here every stage
(extend, connect, shortcut) collects all the configurations it needs, discretises every
candidate edge at once and asks ``valid`` about all of them in one call, so a robot model whose
forward kinematics is batched (the planner's sphere model) pays its per-call cost once per stage,
not once per configuration.

Shapes (see :mod:`torch_gvimp.shapes`): n dof, K configurations in one validity call, M path
vertices, E candidate edges.

An edge a → b is *valid* when every configuration ``a + (t/m)(b − a)``, t = 1 … m, with
``m = ceil(‖b − a‖_∞ / resolution)`` passes ``valid`` (a itself is already known to be valid):
consecutive checked configurations are at most ``resolution`` apart in every joint.
"""
from __future__ import annotations

import math
import time

import torch

from ..threads import thread_budget

__all__ = ["discretise_edges", "edges_valid", "rrt_connect", "shortcut", "path_length", "edge_configurations"]


def discretise_edges(a: torch.Tensor, b: torch.Tensor, resolution: float):
    """Configurations along straight edges, the start of each edge left out.

    Args:
        a: (E, n) edge starts.
        b: (E, n) edge ends.
        resolution: largest joint step between consecutive configurations (> 0).

    Returns:
        (q (K, n) configurations ``a_e + (t/m_e)(b_e − a_e)`` for t = 1 … m_e edge by edge,
        edge (K,) long index of each configuration's edge, t (K,) long step t,
        m (E,) long number of steps m_e = max(1, ceil(‖b_e − a_e‖_∞ / resolution))).
    """
    if not resolution > 0:
        raise ValueError(f"resolution must be > 0 (largest joint step between checks), got {resolution!r}")
    E = a.shape[0]
    span = (b - a).abs().amax(-1) if E else a.new_zeros(0)
    m = torch.ceil(span / resolution - 1e-9).clamp_min(1).long()              # (E,)
    edge = torch.repeat_interleave(torch.arange(E, device=a.device), m)       # (K,)
    first = torch.cumsum(m, 0) - m                                            # (E,) offset of each edge
    t = torch.arange(edge.numel(), device=a.device) - first[edge] + 1         # (K,) 1 … m_e
    frac = (t.to(a.dtype) / m[edge].to(a.dtype))[:, None]
    q = a[edge] + frac * (b - a)[edge]
    return q, edge, t, m


def _first_invalid(ok: torch.Tensor, edge: torch.Tensor, t: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    """(E,) long: the first step t whose configuration failed, m_e + 1 where none did."""
    bad = torch.where(ok, m[edge] + 1, t)
    out = (m + 1).clone()
    return out.scatter_reduce(0, edge, bad, reduce="amin")


def edges_valid(valid, a: torch.Tensor, b: torch.Tensor, resolution: float) -> torch.Tensor:
    """(E,) bool: every discretised configuration of edge a_e → b_e passes ``valid``, all edges in
    one call of ``valid``. a, b: (E, n)."""
    if a.shape[0] == 0:
        return torch.zeros(0, dtype=torch.bool, device=a.device)
    q, edge, t, m = discretise_edges(a, b, resolution)
    first = _first_invalid(_call(valid, q), edge, t, m)
    return first > m


def edge_configurations(path: torch.Tensor, resolution: float) -> torch.Tensor:
    """Every configuration a validity check of the path's edges looks at, the first vertex
    included: path (M, n) → (K, n)."""
    q, _, _, _ = discretise_edges(path[:-1], path[1:], resolution)
    return torch.cat([path[:1], q], 0)


def path_length(path: torch.Tensor) -> torch.Tensor:
    """Euclidean length Σ ‖q_{i+1} − q_i‖ of a path (M, n) → 0-d tensor."""
    return (path[1:] - path[:-1]).norm(dim=-1).sum()


def _call(valid, q: torch.Tensor) -> torch.Tensor:
    ok = valid(q)
    if not isinstance(ok, torch.Tensor) or ok.shape != q.shape[:1]:
        raise ValueError(f"valid(q) must return a ({q.shape[0]},) bool tensor for q of shape {tuple(q.shape)}, "
                         f"got {getattr(ok, 'shape', type(ok))}")
    return ok.to(torch.bool)


class _Tree:
    """Nodes (capacity, n) with parent indices; node 0 is the root."""

    def __init__(self, root: torch.Tensor, capacity: int):
        self.nodes = root.new_empty(capacity, root.shape[0])
        self.parent = torch.full((capacity,), -1, dtype=torch.long, device=root.device)
        self.nodes[0] = root
        self.size = 1

    def nearest(self, q: torch.Tensor) -> torch.Tensor:
        """(E,) index of the nearest node (Euclidean) of each query q (E, n)."""
        return torch.cdist(q, self.nodes[: self.size]).argmin(-1)

    def add(self, q: torch.Tensor, parent: torch.Tensor) -> torch.Tensor:
        """Append nodes q (E, n) with parents (E,); returns their indices (E,) (as many as fit)."""
        E = min(q.shape[0], self.nodes.shape[0] - self.size)
        idx = torch.arange(self.size, self.size + E, device=q.device)
        self.nodes[idx], self.parent[idx] = q[:E], parent[:E]
        self.size += E
        return idx

    def branch(self, i: int) -> torch.Tensor:
        """Nodes from the root to node i: (m, n)."""
        chain = []
        while i >= 0:
            chain.append(i)
            i = int(self.parent[i])
        return self.nodes[torch.tensor(chain[::-1], device=self.nodes.device)]


def rrt_connect(valid, start: torch.Tensor, goal: torch.Tensor, lower: torch.Tensor, upper: torch.Tensor, *,
                generator: torch.Generator | None = None, max_time: float = 5.0, max_nodes: int = 32768,
                max_rounds: int = 10_000, step: float = 0.3, resolution: float = 0.05,
                batch: int = 32, local: float = 0.0, num_threads: int | None = None) -> torch.Tensor | None:
    """Bidirectional RRT-Connect (Kuffner & LaValle 2000) with batched extend and connect.

    Two trees grow from the start (A) and the goal (B). One round, with the trees' roles swapped
    after it:

    1. draw ``batch`` uniform samples in [lower, upper];
    2. *extend* A: for each sample its nearest node of A (torch.cdist), and the configuration
       ``q_new = q_near + min(1, step/‖s − q_near‖)(s − q_near)``; all these edges are checked in
       one ``valid`` call and the valid ones are added to A;
    3. *connect* B to every new node: from its nearest node of B the straight edge to it, checked
       in one call; where it is valid the trees meet (the shortest such start–goal path is
       returned); elsewhere the furthest valid configuration of that edge (if it is at least
       ``step`` away) is added to B, as RRT-Connect's greedy connect would reach.

    The straight edge start → goal is tried first.

    Args:
        valid: callable q (K, n) → (K,) bool, True where a configuration is free.
        start, goal: (n,) configurations; both must be valid.
        lower, upper: (n,) sampling box (joint limits); finite.
        generator: torch.Generator of the samples; with the same generator state, the same
            ``valid`` and a search that ends before ``max_time`` the result is the same.
        max_time: seconds before giving up (checked once per round).
        max_nodes: capacity of each tree; a full tree stops growing (the other goes on), the search
            gives up when both are full.
        max_rounds: rounds before giving up.
        step: largest Euclidean length of an extend edge.
        resolution: largest joint step between checked configurations of an edge.
        batch: samples per round.
        local: share of each round's samples drawn near the growing tree instead of uniformly
            (a random node plus N(0, step² I), clipped to the box); 0 is plain RRT-Connect.
        num_threads: torch threads during the search (None: one on a CPU, where the many small
            tensor operations of a round lose more to thread hand-offs than they gain, see
            :mod:`torch_gvimp.threads`; 0: leave torch's setting).

    Returns:
        (M, n) path from start to goal (M ≥ 2, every edge valid at ``resolution``), in the dtype
        and device of ``start``, or None when no path was found in the budget.

    Example:
        >>> import torch
        >>> from torch_gvimp.seeding import rrt_connect
        >>> wall = lambda q: (q[:, 0].abs() > 0.1) | (q[:, 1] > 0.5)      # a wall with a gap above y = 0.5
        >>> path = rrt_connect(wall, torch.tensor([-1.0, 0.0]), torch.tensor([1.0, 0.0]),
        ...                    torch.tensor([-1.0, -1.0]), torch.tensor([1.0, 1.0]),
        ...                    generator=torch.Generator().manual_seed(0), step=0.5)
        >>> bool(wall(path).all()), bool((path[:, 1] > 0.5).any())
        (True, True)
    """
    start = torch.as_tensor(start)
    with thread_budget(num_threads, 0, start.device):
        return _rrt_connect(valid, start, goal, lower, upper, generator, max_time, max_nodes, max_rounds, step,
                            resolution, batch, local)


def _rrt_connect(valid, start, goal, lower, upper, generator, max_time, max_nodes, max_rounds, step, resolution,
                 batch, local):
    if not start.is_floating_point():
        start = start.to(torch.get_default_dtype())
    like = dict(dtype=start.dtype, device=start.device)
    goal, lower, upper = (torch.as_tensor(x).to(**like) for x in (goal, lower, upper))
    n = start.shape[-1]
    for name, x in (("start", start), ("goal", goal), ("lower", lower), ("upper", upper)):
        if x.shape != (n,):
            raise ValueError(f"start, goal, lower and upper must all be ({n},); {name} is {tuple(x.shape)}")
    if not (torch.isfinite(lower).all() and torch.isfinite(upper).all() and (upper >= lower).all()):
        raise ValueError(f"the sampling box must be finite with lower <= upper, got {lower.tolist()}, {upper.tolist()}")
    for name, v in (("step", step), ("resolution", resolution), ("max_time", max_time)):
        if not v > 0:
            raise ValueError(f"{name} must be > 0, got {v!r}")
    if not (isinstance(batch, int) and batch >= 1 and isinstance(max_nodes, int) and max_nodes >= 2):
        raise ValueError(f"batch must be an integer >= 1 and max_nodes >= 2, got batch={batch!r}, max_nodes={max_nodes!r}")
    ends_ok = _call(valid, torch.stack([start, goal]))
    if not bool(ends_ok.all()):
        which = "start" if not bool(ends_ok[0]) else "goal"
        raise ValueError(f"the {which} configuration is not valid, so no path can start from it: move it, or "
                         "relax the check near the ends (sphere_validity(..., boundary_radius=...))")
    if bool(edges_valid(valid, start[None], goal[None], resolution)[0]):
        return torch.stack([start, goal])

    t0 = time.perf_counter()
    trees = [_Tree(start, max_nodes), _Tree(goal, max_nodes)]
    a_is_start = True
    for _ in range(max_rounds):
        if time.perf_counter() - t0 > max_time:
            return None
        A, B = trees if a_is_start else trees[::-1]
        if A.size >= max_nodes:
            # a full tree stops growing but stays a target: the other one (often the one trapped
            # in a narrow passage, e.g. a goal inside a cage) goes on extending and connecting
            if B.size >= max_nodes:
                return None
            a_is_start = not a_is_start
            continue
        # 1-2. extend A towards the samples
        s = lower + torch.rand(batch, n, generator=generator, dtype=start.dtype).to(start.device) * (upper - lower)
        if local > 0:
            # a share of the samples near random nodes of A: a tree in a narrow passage (a goal in
            # a cage) mostly fails to extend towards uniform samples, but grows locally
            k = int(round(local * batch))
            pick = torch.randint(A.size, (k,), generator=generator).to(start.device)
            jitter = torch.randn(k, n, generator=generator, dtype=start.dtype).to(start.device) * step
            s[:k] = torch.minimum(torch.maximum(A.nodes[pick] + jitter, lower), upper)
        near = A.nearest(s)
        q_near = A.nodes[near]
        d = s - q_near
        dist = d.norm(dim=-1, keepdim=True)
        q_new = q_near + d * (step / dist.clamp_min(1e-12)).clamp(max=1.0)
        ok = edges_valid(valid, q_near, q_new, resolution) & (dist[:, 0] > 1e-12)
        if not bool(ok.any()):
            a_is_start = not a_is_start
            continue
        new_idx = A.add(q_new[ok], near[ok])
        targets = A.nodes[new_idx]
        # 3. connect B to every new node of A
        near_b = B.nearest(targets)
        q_b = B.nodes[near_b]
        q, edge, t, m = discretise_edges(q_b, targets, resolution)
        first = _first_invalid(_call(valid, q), edge, t, m)
        reached = first > m
        if bool(reached.any()):
            cand = reached.nonzero()[:, 0]
            costs = []
            for c in cand.tolist():
                pa, pb = A.branch(int(new_idx[c])), B.branch(int(near_b[c]))
                costs.append((float(path_length(pa) + path_length(pb) + (pa[-1] - pb[-1]).norm()), c, pa, pb))
            _, c, pa, pb = min(costs, key=lambda x: x[:2])
            path = torch.cat([pa, pb.flip(0)], 0)
            return path if a_is_start else path.flip(0)
        # the furthest valid configuration of each blocked edge, as far as a greedy connect gets
        last = first - 1                                                         # (E,) 0 … m − 1
        frac = (last.to(start.dtype) / m.to(start.dtype))[:, None]
        q_far = q_b + frac * (targets - q_b)
        far_enough = (q_far - q_b).norm(dim=-1) >= step
        if bool(far_enough.any()):
            B.add(q_far[far_enough], near_b[far_enough])
        a_is_start = not a_is_start
    return None


def shortcut(valid, path: torch.Tensor, *, generator: torch.Generator | None = None, rounds: int = 20,
             batch: int = 32, resolution: float = 0.05, patience: int = 3,
             num_threads: int | None = None) -> torch.Tensor:
    """Random shortcuts along a valid path, each round's candidates checked in one call.

    First and last, vertices that can be skipped are dropped (edges v_i → v_{i+2}, checked in one
    call per pass). A round draws ``batch`` pairs of arc-length positions 0 ≤ u < v ≤ L on the path, checks the
    straight edges p(u) → p(v) in one ``valid`` call and applies the valid ones that shorten the
    path most among those whose intervals [u, v] do not overlap (greedy by the length saved
    (v − u) − ‖p(v) − p(u)‖). The pieces of the old path before u and after v are kept, so the
    result stays valid at ``resolution``. Stops after ``rounds`` rounds or after ``patience``
    rounds in a row that saved less than 1e-9 of the length.

    Args:
        valid: callable q (K, n) → (K,) bool.
        path: (M, n) a path whose edges are valid at ``resolution``.
        generator: torch.Generator of the positions.
        rounds, batch, resolution, patience: as above.
        num_threads: as in :func:`rrt_connect`.

    Returns:
        (M', n) the shortened path, same first and last vertex.
    """
    with thread_budget(num_threads, 0, path.device):
        return _shortcut(valid, path, generator, rounds, batch, resolution, patience)


def _shortcut(valid, path, generator, rounds, batch, resolution, patience):
    path = _prune(valid, path, resolution)
    idle = 0
    for _ in range(rounds):
        if path.shape[0] <= 2 or idle >= patience:
            break
        seg = (path[1:] - path[:-1]).norm(dim=-1)
        cum = torch.cat([seg.new_zeros(1), torch.cumsum(seg, 0)])               # (M,) arc length at vertices
        L = float(cum[-1])
        uv = torch.rand(batch, 2, generator=generator, dtype=path.dtype).to(path.device) * L
        u, v = uv.amin(-1), uv.amax(-1)
        pu, pv = _at(path, cum, u), _at(path, cum, v)
        gain = (v - u) - (pv - pu).norm(dim=-1)
        ok = edges_valid(valid, pu, pv, resolution) & (gain > 1e-9 * max(L, 1.0))
        if not bool(ok.any()):
            idle += 1
            continue
        order = sorted(ok.nonzero()[:, 0].tolist(), key=lambda i: (-float(gain[i]), i))
        chosen = []
        for i in order:
            if all(float(v[i]) <= float(u[j]) or float(u[i]) >= float(v[j]) for j in chosen):
                chosen.append(i)
        chosen.sort(key=lambda i: float(u[i]))
        pieces, pos = [], 0.0
        for i in chosen:
            keep = (cum > pos) & (cum < u[i])
            pieces += [path[keep], pu[i][None], pv[i][None]]
            pos = float(v[i])
        pieces.append(path[cum > pos])
        saved = sum(float(gain[i]) for i in chosen)
        path = _dedupe(torch.cat([path[:1]] + pieces, 0))
        idle = idle + 1 if saved < 1e-9 else 0
    return _prune(valid, path, resolution)


def _prune(valid, path: torch.Tensor, resolution: float) -> torch.Tensor:
    """Drop vertices the path can skip: every edge v_i → v_{i+2} checked in one call; of the
    skippable vertices, non-adjacent ones (taken from the start) are removed, repeated until none
    is left. Removing v_{i+1} replaces v_i → v_{i+1} → v_{i+2} by the valid v_i → v_{i+2}."""
    while path.shape[0] > 2:
        ok = edges_valid(valid, path[:-2], path[2:], resolution).tolist()   # ok[i]: v_{i+1} can go
        drop, last = [], -2
        for i, o in enumerate(ok):
            if o and i > last + 1:
                drop.append(i + 1)
                last = i
        if not drop:
            break
        keep = torch.ones(path.shape[0], dtype=torch.bool, device=path.device)
        keep[drop] = False
        path = path[keep]
    return path


def _at(path: torch.Tensor, cum: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """Points at arc lengths s (E,) along the polyline path (M, n) with vertex arc lengths cum (M,)."""
    i = torch.searchsorted(cum, s.contiguous(), right=True).clamp(1, path.shape[0] - 1) - 1
    seg = (cum[i + 1] - cum[i]).clamp_min(1e-300)
    w = ((s - cum[i]) / seg).clamp(0, 1)[:, None]
    return path[i] + w * (path[i + 1] - path[i])


def _dedupe(path: torch.Tensor, tol: float = 1e-12) -> torch.Tensor:
    """Drop vertices that repeat the previous one (zero-length edges); the last vertex is kept."""
    if path.shape[0] <= 2:
        return path
    step = (path[1:] - path[:-1]).norm(dim=-1) > tol
    keep = torch.cat([torch.ones(1, dtype=torch.bool, device=path.device), step])
    out = path[keep]
    if not torch.equal(out[-1], path[-1]):
        out = torch.cat([out, path[-1:]], 0)
    return out if out.shape[0] >= 2 else path[[0, -1]]
