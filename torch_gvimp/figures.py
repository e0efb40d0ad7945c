"""The plan picture of the command line: scene and plans on the left, cost history on the right.

Built from the drawing functions of :mod:`torch_gvimp.plot` (headless, Agg):

- 2-D point robot: the map, the ranked distinct solutions' means with their 0.997 ellipses and
  samples from q (:func:`~torch_gvimp.plot.plot_plan_2d`);
- planar arm: the map, the best plan's arm configurations along the mean (light to dark) and along
  samples (faint); the other solutions' end-effector paths;
- 3-D (arms and point robots): the scene's boxes, spheres and meshes (or, for a bare SDF, its
  occupied cells), the robot's spheres along the best mean and along samples
  (:func:`~torch_gvimp.plot.plot_arm_3d`), the other solutions' end-effector paths;
- the four cost parts per iteration of the best plan (:func:`~torch_gvimp.plot.plot_history`).
"""
from __future__ import annotations

import os

import numpy as np
import torch

from . import plot

__all__ = ["plan_figure", "save_plan_figure"]


def _label(sol, result):
    free = "collision free" if sol.get("collision_free") else (
        "centre path clear" if sol.get("centre_clear") else "in collision")
    m = len(sol["members"])
    return f"#{sol['rank']}: plan {sol['index']} ({m} plan{'s' * (m > 1)}), total {sol['costs']['total']:.4g}, {free}"


def _solutions(result, solutions):
    if solutions is None:
        from .explore import rank
        solutions = rank(result)
    return [s.to_dict() if hasattr(s, "to_dict") else dict(s) for s in solutions]


def _draw_obstacles_3d(ax, obstacles, sdf):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    drawn = False
    for g in obstacles:
        if g["type"] == "box":
            c, s, R = (np.asarray(g[k], dtype=float) for k in ("center", "size", "rotation"))
            faces = [np.asarray(f) for f in plot._box_faces(np.zeros(3), s)]
            faces = [f @ R.T + c for f in faces]
            ax.add_collection3d(Poly3DCollection(faces, facecolor="0.6", edgecolor="0.3", alpha=0.25, lw=0.3))
        elif g["type"] == "sphere":
            u, v = np.mgrid[0:2 * np.pi:16j, 0:np.pi:9j]
            c, r = np.asarray(g["center"], dtype=float), g["radius"]
            ax.plot_wireframe(c[0] + r * np.cos(u) * np.sin(v), c[1] + r * np.sin(u) * np.sin(v),
                              c[2] + r * np.cos(v), color="0.45", lw=0.4, alpha=0.6)
        else:
            m = g["mesh"]
            tri = np.asarray(m.triangles)
            if len(tri) > 4000:
                tri = tri[np.linspace(0, len(tri) - 1, 4000).astype(int)]
            ax.add_collection3d(Poly3DCollection(tri, facecolor="0.6", edgecolor="none", alpha=0.3))
        drawn = True
    if not drawn:                    # a bare SDF: scatter a subsample of its occupied nodes
        v = sdf.values.detach().cpu().double().numpy()
        idx = np.argwhere(v < 0)
        if len(idx):
            idx = idx[np.linspace(0, len(idx) - 1, min(len(idx), 3000)).astype(int)]
            p = sdf.origin.cpu().numpy() + sdf.cell_size * idx
            ax.scatter(p[:, 0], p[:, 1], p[:, 2], s=2, color="0.5", alpha=0.3, depthshade=False)


def _tip_paths(robot, q):
    """Last sphere centre along configurations q (K, N, n): (K, N, d)."""
    with torch.no_grad():
        return robot.sphere_centers(q.double())[..., -1, :].cpu().numpy()


def _limits_3d(ax, robot, q_all, sdf, obstacles):
    """Equal-aspect limits around the robot's spheres along the drawn means and the obstacles
    (clipped to the SDF grid)."""
    with torch.no_grad():
        c = robot.sphere_centers(q_all.double().reshape(-1, q_all.shape[-1])).reshape(-1, 3).cpu().numpy()
    pts = [c]
    for g in obstacles:
        if g["type"] == "box":
            half = np.abs(np.asarray(g["rotation"])) @ (np.asarray(g["size"]) / 2)
            pts.append(np.stack([g["center"] - half, g["center"] + half]))
        elif g["type"] == "sphere":
            pts.append(np.stack([g["center"] - g["radius"], g["center"] + g["radius"]]))
        else:
            pts.append(np.asarray(g["mesh"].bounds))
    pts = np.concatenate(pts)
    lo_s, hi_s = (t.cpu().numpy() for t in sdf.bounds)
    lo, hi = np.maximum(pts.min(0), lo_s), np.minimum(pts.max(0), hi_s)
    lo, hi = np.minimum(lo, c.min(0)), np.maximum(hi, c.max(0))
    mid, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1e-3) * 1.08
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_box_aspect((1, 1, 1))


def plan_figure(result, scene=None, solutions=None, samples: int = 5, seed: int = 0, max_solutions: int = 6,
                title: str | None = None):
    """A matplotlib figure of a plan: scene and ranked solutions (left), cost history (right).

    Args:
        result: a PlanResult with its problem.
        scene: the :class:`~torch_gvimp.problem_file.SceneData` (for obstacle outlines), optional.
        solutions: ranked solutions (:func:`torch_gvimp.explore.rank` or their dicts); default:
            ranked here.
        samples: trajectories drawn from q per shown solution (0: none; GPMP2 results: the
            Laplace approximation).
        max_solutions: at most this many distinct solutions drawn.
    """
    import matplotlib.pyplot as plt
    from .robots import PointRobot
    problem = result.problem
    robot, sdf = problem.robot, problem.sdf
    sols = _solutions(result, solutions)[:max_solutions]
    idx = [s["index"] for s in sols]
    best = idx[0]
    colors = [f"C{i}" for i in range(len(sols))]
    gen = torch.Generator().manual_seed(seed)
    three_d = robot.workspace_dim == 3
    fig = plt.figure(figsize=(13, 5.6))
    ax = fig.add_subplot(1, 2, 1, projection="3d" if three_d else None)
    ax_h = fig.add_subplot(1, 2, 2)
    obstacles = [] if scene is None else scene.obstacles
    n = problem.dof
    xs = result.sample(samples, generator=gen) if samples else None        # (B, k, N, D)
    if not three_d and isinstance(robot, PointRobot):
        boxes = _aligned_boxes(obstacles, 2)
        sub = result.index(torch.tensor(idx))
        sub.problem = problem
        plot.plot_plan_2d(sub, ax=ax, samples=samples, boxes=boxes, colors=colors, generator=gen)
        for line in ax.lines:
            lab = line.get_label()
            if lab.startswith("plan "):
                k = int(lab.split()[1])
                line.set_label(_label(sols[k], result))
        for g in obstacles:
            if g["type"] == "sphere":
                ax.add_patch(plt.Circle(g["center"], g["radius"], fill=False, ec="k", lw=1))
    elif not three_d:
        plot.plot_sdf(sdf, ax=ax, boxes=_aligned_boxes(obstacles, 2))
        q = result.mean[best, :, :n].detach().cpu()
        if xs is not None:
            for s in xs[best, :, :, :n].detach().cpu():
                plot.plot_arm_2d(robot, s[:: max(1, len(s) // 6)], ax=ax, color="0.4", alpha=0.25, lw=1)
        cmap = plt.get_cmap("viridis")
        for i, qi in enumerate(q):
            plot.plot_arm_2d(robot, qi[None], ax=ax, color=cmap(i / max(len(q) - 1, 1)), alpha=0.9, lw=1.5)
        tips = _tip_paths(robot, result.mean[idx, :, :n].detach().cpu())
        for k, (tp, col) in enumerate(zip(tips, colors)):
            ax.plot(tp[:, 0], tp[:, 1], "--" if k else "-", color=col, lw=1.5, label=_label(sols[k], result))
        base = robot.sphere_centers(torch.zeros(1, n, dtype=torch.float64))[0, 0].cpu().numpy()
        ax.plot(*base, "ks", ms=5)
    else:
        _draw_obstacles_3d(ax, obstacles, sdf)
        q = result.mean[best, :, :n].detach().cpu()
        sq = None
        if xs is not None:
            sq = xs[best, :, :: max(1, problem.n_states // 8), :n].reshape(-1, n).detach().cpu()
        plot.plot_arm_3d(robot, q, ax=ax, sample_configurations=sq)
        tips = _tip_paths(robot, result.mean[idx, :, :n].detach().cpu())
        for k, (tp, col) in enumerate(zip(tips, colors)):
            ax.plot(tp[:, 0], tp[:, 1], tp[:, 2], "-", color=col, lw=2, label=_label(sols[k], result))
        _limits_3d(ax, robot, result.mean[idx, :, :n].detach().cpu(), sdf, obstacles)
    if three_d:
        ax.legend(fontsize=7, loc="upper left")
    else:
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.07), ncol=2, frameon=False)
    if title is None:
        free = sum(bool(s.get("collision_free")) for s in sols)
        title = (f"{len(sols)} distinct solution(s) of {result.mean.shape[0]} plan(s), {free} collision free; "
                 f"{'means and samples' if samples else 'means'}")
    ax.set_title(title, fontsize=9)
    log = _wide_range(result.history, best)
    plot.plot_history(result.history, ax=ax_h, index=best, title=f"cost parts per iteration, plan {best}", log=log)
    if log:
        low = min(float(result.history[k][:, best].min()) for k in ("prior", "collision", "entropy", "total")
                  if k in result.history)
        ax_h.set_ylim(bottom=min(0.0, 1.5 * low))
    return fig


def _wide_range(history, b):
    vals = [history[k][:, b].detach().abs().double() for k in ("prior", "collision", "entropy", "total") if k in history]
    if not vals:
        return False
    v = torch.cat(vals)
    v = v[torch.isfinite(v) & (v > 0)]
    return bool(len(v)) and float(v.max() / v.min().clamp_min(1e-12)) > 1e3


def _aligned_boxes(obstacles, d):
    boxes = [g for g in obstacles if g["type"] == "box" and np.allclose(g["rotation"], np.eye(d))]
    if not boxes:
        return None
    return np.array([g["center"] for g in boxes]), np.array([g["size"] for g in boxes])


def save_plan_figure(result, path, **kw) -> str:
    """Draw :func:`plan_figure` and write it to ``path`` atomically (format from the suffix)."""
    import matplotlib.pyplot as plt
    from .io import atomic_write
    fig = plan_figure(result, **kw)
    fmt = os.path.splitext(os.fspath(path))[1].lstrip(".").lower() or "png"
    fig.tight_layout()
    try:
        atomic_write(path, lambda fh: fig.savefig(fh, format=fmt, dpi=110, bbox_inches="tight"))
    finally:
        plt.close(fig)
    return os.fspath(path)
