"""Headless (Agg) pictures of plans: 2-D scenes, planar arms, 3-D arms and cost histories."""
from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg", force=False)
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from matplotlib.patches import Ellipse, Rectangle  # noqa: E402

__all__ = ["plot_sdf", "plot_plan_2d", "plot_history", "plot_arm_2d", "plot_arm_3d", "confidence_scale", "save"]


def confidence_scale(p: float = 0.997, dim: int = 2) -> float:
    """Mahalanobis radius of the p-confidence region of a dim-D Gaussian (sqrt of χ²_dim quantile)."""
    from scipy.stats import chi2
    return math.sqrt(chi2.ppf(p, dim))


def plot_sdf(sdf, ax=None, boxes=None, cmap="Greys"):
    """Draw a 2-D SDF: obstacles (sdf < 0) filled, and the zero contour. boxes: optional
    (centers (K, 2), sizes (K, 2)) drawn as outlines."""
    from .sdf.scene import drawing_grid
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 5.5))
    sdf = drawing_grid(sdf)              # a grid-free PrimitiveSDF is drawn from its values on a grid
    v = sdf.values.detach().cpu().double().numpy()
    lo, hi = (t.detach().cpu().double().numpy() for t in sdf.bounds)
    ax.imshow((v < 0).T.astype(float), origin="lower", extent=(lo[0], hi[0], lo[1], hi[1]), cmap=cmap, alpha=0.6,
              vmin=0, vmax=1.4, interpolation="nearest")
    if boxes is not None:
        for c, s in zip(*(np.asarray(b.detach().cpu() if torch.is_tensor(b) else b) for b in boxes)):
            ax.add_patch(Rectangle(c - s / 2, s[0], s[1], fill=False, ec="k", lw=1))
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    return ax


def plot_plan_2d(result, sdf=None, ax=None, index=None, samples: int = 0, ellipses: bool = True, p: float = 0.997,
                 boxes=None, title=None, colors=None, generator=None, radius=None):
    """Map, mean, p-confidence ellipses of each support state's position marginal, samples.

    Args:
        result: a PlanResult of a 2-D point robot (or any robot whose first two configuration
            coordinates are a planar position).
        index: batch elements to draw (default all).
        samples: trajectories sampled from q per element.
    """
    sdf = result.problem.sdf if sdf is None else sdf
    ax = plot_sdf(sdf, ax=ax, boxes=boxes)
    B = result.mean.shape[0]
    idx = range(B) if index is None else ([index] if isinstance(index, int) else list(index))
    k = confidence_scale(p, 2)
    cmap = plt.get_cmap("tab10")
    xs = result.sample(samples, generator=generator) if samples else None
    for n_, b in enumerate(idx):
        col = colors[n_] if colors is not None else cmap(n_ % 10)
        mu = result.mean[b, :, :2].detach().cpu().double().numpy()
        cov = result.marginal_covariances[b, :, :2, :2].detach().cpu().double().numpy()
        if xs is not None:
            for s in xs[b].detach().cpu().double().numpy():
                ax.plot(s[:, 0], s[:, 1], "-", color=col, alpha=0.15, lw=0.8)
        ax.plot(mu[:, 0], mu[:, 1], "-o", color=col, ms=3, lw=1.5, label=f"plan {b}")
        if ellipses:
            for m, c in zip(mu, cov):
                w, v = np.linalg.eigh(c)
                ang = math.degrees(math.atan2(v[1, 1], v[0, 1]))
                ax.add_patch(Ellipse(m, 2 * k * math.sqrt(max(w[1], 0)), 2 * k * math.sqrt(max(w[0], 0)), angle=ang,
                                     fill=False, ec=col, lw=0.8, alpha=0.8))
        if radius:
            for m in mu[1:-1]:
                ax.add_patch(plt.Circle(m, radius, fill=False, ec=col, ls=":", lw=0.5, alpha=0.5))
    st = result.problem.start_state[0, :2].cpu().numpy()
    go = result.problem.goal_state[-1, :2].cpu().numpy()
    ax.plot(*st, "s", color="tab:red", ms=7, label="start")
    ax.plot(*go, "*", color="tab:green", ms=11, label="goal")
    if title:
        ax.set_title(title)
    return ax


def plot_history(history, ax=None, index: int = 0, title=None, log=False):
    """The four cost parts per iteration of batch element ``index``."""
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4))
    for name, style in (("prior", "-"), ("collision", "-"), ("entropy", "-"), ("total", "k-")):
        if name in history:
            v = history[name][:, index].detach().cpu().double().numpy()
            ax.plot(np.arange(len(v)), v, style, marker=".", label=name)
    if "temperature" in history:
        T = history["temperature"][:, index].cpu().numpy()
        for i in range(1, len(T)):
            if T[i] != T[i - 1]:
                ax.axvline(i - 0.5, color="grey", ls="--", lw=0.8)
                ax.text(i - 0.4, ax.get_ylim()[1], f" T={T[i]:g}", va="top", fontsize=8, color="grey")
    ax.set_xlabel("iteration")
    ax.set_ylabel("cost")
    if log:
        ax.set_yscale("symlog")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title)
    return ax


def plot_arm_2d(robot, configurations, sdf=None, ax=None, color="tab:blue", alpha=1.0, boxes=None, lw=2):
    """Planar arm drawn at configurations (K, n): its spheres' centres joined as links."""
    if ax is None:
        ax = plot_sdf(sdf, boxes=boxes) if sdf is not None else plt.subplots(figsize=(6, 6))[1]
    q = torch.as_tensor(configurations, dtype=torch.float64)
    c = robot.sphere_centers(q).detach().cpu().numpy()[..., :2]
    r = robot.sphere_radii(q).cpu().numpy()
    for ck in c:
        ax.plot(ck[:, 0], ck[:, 1], "-", color=color, alpha=alpha, lw=lw)
        for cj, rj in zip(ck, r):
            ax.add_patch(plt.Circle(cj, rj, color=color, alpha=0.15 * alpha, lw=0))
    ax.set_aspect("equal")
    return ax


def _box_faces(center, size):
    c, h = np.asarray(center), np.asarray(size) / 2
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h + c
    faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]
    return [corners[f] for f in faces]


def plot_arm_3d(robot, configurations, boxes=None, ax=None, color="tab:blue", alpha=0.8, sample_configurations=None,
                elev=25, azim=-60, title=None):
    """3-D arm: scene boxes and the arm's spheres along the mean (and optional samples)."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    if ax is None:
        fig = plt.figure(figsize=(7, 6))
        ax = fig.add_subplot(projection="3d")
    if boxes is not None:
        for c, s in zip(*(np.asarray(b.detach().cpu() if torch.is_tensor(b) else b) for b in boxes)):
            ax.add_collection3d(Poly3DCollection(_box_faces(c, s), facecolor="0.6", edgecolor="0.3", alpha=0.25, lw=0.3))
    q = torch.as_tensor(configurations, dtype=torch.float64)
    cmap = plt.get_cmap("viridis")

    def draw(qs, a, size):
        c = robot.sphere_centers(qs).detach().cpu().numpy()
        r = robot.sphere_radii(qs).cpu().numpy()
        for k, ck in enumerate(c):
            col = cmap(k / max(len(c) - 1, 1))
            ax.scatter(ck[:, 0], ck[:, 1], ck[:, 2], s=size * (r / r.max()) ** 2, color=col, alpha=a, depthshade=False)
            ax.plot(ck[:, 0], ck[:, 1], ck[:, 2], "-", color=col, alpha=a, lw=0.8)

    if sample_configurations is not None:
        draw(torch.as_tensor(sample_configurations, dtype=torch.float64), 0.12, 25)
    draw(q, alpha, 60)
    ax.set_xlim(-1.0, 1.5)
    ax.set_ylim(-1.2, 1.3)
    ax.set_zlim(-1.0, 1.5)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_zlabel("z")
    ax.view_init(elev=elev, azim=azim)
    if title:
        ax.set_title(title)
    return ax


def save(fig_or_ax, path, dpi=120):
    """Save a figure (or an axis' figure) to path and close it."""
    fig = fig_or_ax.figure if hasattr(fig_or_ax, "figure") and not hasattr(fig_or_ax, "savefig") else fig_or_ax
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
