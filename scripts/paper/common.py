"""Shared helpers of the paper-reproduction scripts (scripts/paper/*.py).

Every script is ``python scripts/paper/<name>.py [--fast] [--out DIR]``: it prints its numbers,
writes its PNG figure(s) and ``<name>.json`` into DIR (default ``docs/figures/paper``), and its
``main(argv)`` returns the same numbers as a dict, so ``run_all.py`` and the tests can call it
without a subprocess.

The 2-D success criterion is SPEC §4's: the mean's centre stays out of every obstacle
(sdf > 0 at the interior support states) and the obstacle cost at the mean falls by at least 90 %
from the straight-line initialisation. The strict sphere check (``collision_free``: every sphere
at sdf ≥ r) is reported next to it.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.ticker  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

import torch_gvimp as tg  # noqa: E402
from torch_gvimp import plot  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
DEFAULT_OUT = REPO / "docs" / "figures" / "paper"
MAX_PNG_BYTES = 300_000
_TIGHT = True
CONFIDENCE = 0.997
#: The GPMP2 baseline of these scripts: Levenberg–Marquardt started at λ0 = 1e-5 (the default initial
#: λ of GTSAM, on which GPMP2's reference implementation is built: nearly Gauss–Newton first steps),
#: at most 100 iterations. The library's default is the same λ0 = 1e-5; exploration.py also runs λ0 = 1e-2.
GPMP2_KW = dict(iterations=100, damping=1e-5)


# ---------------------------------------------------------------------------------------- CLI
def parse_args(argv, doc: str):
    """--fast (smaller iteration counts and lower-resolution figures, for the tests) and --out."""
    torch.set_num_threads(1)
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--fast", action="store_true", help="fewer iterations / lower dpi (tests)")
    ap.add_argument("--out", default=str(DEFAULT_OUT), help=f"output folder (default {DEFAULT_OUT.relative_to(REPO)})")
    args = ap.parse_args(argv)
    args.out = Path(args.out)
    args.out.mkdir(parents=True, exist_ok=True)
    args.dpi = 60 if args.fast else 110
    global _TIGHT
    _TIGHT = not args.fast          # tight_layout costs seconds per figure; fast figures skip it
    return args


class Timer:
    def __enter__(self):
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.seconds = time.perf_counter() - self.t0


def save_figure(fig, path, dpi: int) -> str:
    """tight_layout (leaving room for a suptitle) + savefig as a 256-colour PNG; lowers the dpi
    until the file is below MAX_PNG_BYTES. Returns the file name (the scripts' JSON lists figures relative to --out)."""
    sup = getattr(fig, "_suptitle", None)
    if not _TIGHT:
        fig.subplots_adjust(left=0.05, right=0.97, bottom=0.07, top=0.86, wspace=0.25, hspace=0.35)
    elif sup is not None and sup.get_text():
        lines = sup.get_text().count("\n") + 1
        fig.tight_layout(rect=(0, 0, 1, 1 - (0.12 + 0.2 * lines) / fig.get_figheight()))
    else:
        fig.tight_layout()
    while True:
        fig.savefig(path, dpi=dpi)
        _quantize(path)
        if os.path.getsize(path) <= MAX_PNG_BYTES or dpi <= 50:
            break
        dpi = int(dpi * 0.85)
    plt.close(fig)
    return Path(path).name


def _quantize(path):
    """Rewrite a PNG with a 256-colour adaptive palette (plots have few colours: 2–4× smaller)."""
    from PIL import Image
    with Image.open(path) as im:
        q = im.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    q.save(path, optimize=True)


def to_jsonable(x):
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, torch.Tensor):
        return to_jsonable(x.detach().cpu().tolist())
    if isinstance(x, (np.generic,)):
        return x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    if isinstance(x, Path):
        return str(x)
    return x


def write_json(out: Path, name: str, data: dict) -> str:
    path = Path(out) / f"{name}.json"
    path.write_text(json.dumps(to_jsonable(data), indent=1) + "\n")
    return path.name


def claim(text: str, holds: bool, detail: str = "", paper: bool = True) -> dict:
    """One checked statement: what it says, whether our run reproduces it, the numbers.
    paper=False marks a robustness check of ours rather than a statement of the paper."""
    return {"claim": text, "holds": bool(holds), "detail": detail, "paper": bool(paper)}


def print_claims(claims):
    for c in claims:
        tag = "" if c.get("paper", True) else " (our check)"
        print(f"  [{'yes' if c['holds'] else 'NO '}] {c['claim']}{tag}" + (f"  ({c['detail']})" if c["detail"] else ""))


def pct_down(drop: float) -> str:
    """A cost drop as a percentage rounded down (89.98 % shows as 89.9 %, not as a passing 90.0 %)."""
    return f"{math.floor(1000 * drop) / 10:.1f} %"


def floats(costs: dict, b: int = 0) -> dict:
    """Cost dict of (B,) tensors → {name: float} of element b."""
    return {k: float(v[b]) for k, v in costs.items()}


def history_lists(history: dict, b: int = 0, names=("prior", "collision", "entropy", "total")) -> dict:
    return {k: [float(v) for v in history[k][:, b]] for k in names if k in history}


# ------------------------------------------------------------------------------ plan metrics
def centre_sdf(problem, mean) -> torch.Tensor:
    """(B, N−2) signed distance of the interior support states' positions (2-D point robots)."""
    return problem.sdf(mean[:, 1:-1, : problem.robot.workspace_dim])


def obstacle_drop(problem, mean) -> torch.Tensor:
    """(B,) 1 − (obstacle cost at the mean) / (obstacle cost at the straight line)."""
    with torch.no_grad():
        c0 = problem.state_cost(problem.straight_line(mean.shape[0]))["collision"]
        c1 = problem.state_cost(mean)["collision"]
    return 1 - c1 / c0


def metrics_2d(problem, mean) -> list:
    """Per batch element: centre-clear, obstacle-cost drop, SPEC §4 success, strict sphere check."""
    sd = centre_sdf(problem, mean).amin(-1)
    drop = obstacle_drop(problem, mean)
    clear = problem.clearance(mean)
    return [{"centre_sdf_min": float(s), "centre_clear": bool(s > 0), "obstacle_cost_drop": float(d),
             "success": bool(s > 0 and d >= 0.9), "sphere_clearance": float(c), "collision_free": bool(c >= 0)}
            for s, d, c in zip(sd, drop, clear)]


def crossing_x(mean, y_level: float) -> float:
    """x where the mean polyline (element 0) first crosses the horizontal line y = y_level."""
    x, y = mean[0, :, 0].double(), mean[0, :, 1].double()
    for i in range(len(y) - 1):
        if (y[i] - y_level) * (y[i + 1] - y_level) <= 0 and y[i] != y[i + 1]:
            a = (y_level - y[i]) / (y[i + 1] - y[i])
            return float(x[i] + a * (x[i + 1] - x[i]))
    return math.nan


def gap_route(mean, boxes) -> str:
    """'go-through' / 'go-around' / 'in-obstacle' for the two-box narrow_gap scene: where the
    mean crosses the middle of the boxes' y-range."""
    c, s = (b.double() for b in boxes)
    y_mid = float(c[:, 1].mean())
    inner = float(torch.minimum((c[:, 0] - s[:, 0] / 2).abs(), (c[:, 0] + s[:, 0] / 2).abs()).min())
    outer = float(((c[:, 0]).abs() + s[:, 0] / 2).max())
    xc = crossing_x(mean, y_mid)
    if math.isnan(xc):
        return "no-crossing"
    if abs(xc) < inner:
        return "go-through"
    if abs(xc) > outer:
        return "go-around"
    return "in-obstacle"


def course_init(problem, waypoints) -> torch.Tensor:
    """A coarse path through waypoints [(x, y), ...], resampled at equal arc length into the
    problem's N support states, with finite-difference velocities: (1, N, 2n)."""
    pts = torch.as_tensor(waypoints, dtype=problem.dtype)
    seg = (pts[1:] - pts[:-1]).norm(dim=-1)
    cum = torch.cat([seg.new_zeros(1), seg.cumsum(0)])
    t = torch.linspace(0, float(cum[-1]), problem.n_states, dtype=problem.dtype)
    k = (torch.searchsorted(cum, t, right=True) - 1).clamp(0, len(seg) - 1)
    a = ((t - cum[k]) / seg[k])[:, None]
    q = pts[k] + a * (pts[k + 1] - pts[k])
    v = torch.gradient(q, spacing=problem.dt, dim=0)[0]
    return torch.cat([q, v], -1)[None]


class Recorder:
    """GVIPlanner callback keeping (mean, precision, Σ[i, i]) after every iteration.

    ``states[it]`` is the distribution after iteration ``it`` (1-based); ``states[0]`` is added by
    :meth:`start` from the initial mean and precision."""

    def __init__(self):
        self.states = {}

    def start(self, mean, init_precision: float):
        B, N, D = mean.shape
        lam = tg.BlockTridiag.identity(B, N, D, init_precision, dtype=mean.dtype)
        cov = lam.factor().selected_inverse()[0]
        self.states[0] = (mean.detach().clone(), lam, cov)

    def __call__(self, it, mean, prec, ev):
        self.states[it + 1] = (mean.detach().clone(), prec.detach(), ev.cov_diag.detach().clone())


# --------------------------------------------------------------------------------- drawing
def draw_gaussian_path(ax, mean, cov, color_mean="k", color_ellipse="tab:red", label=None, lw=1.0, ms=3.5,
                       ellipses=True, p=CONFIDENCE, line=True):
    """Mean positions (N, ≥2) as dots and each support state's p-confidence ellipse (cov (N, ≥2, ≥2))."""
    from matplotlib.patches import Ellipse
    mu = mean[:, :2].detach().cpu().double().numpy()
    k = plot.confidence_scale(p, 2)
    if line:
        ax.plot(mu[:, 0], mu[:, 1], "-", color=color_mean, lw=lw, alpha=0.6)
    ax.plot(mu[:, 0], mu[:, 1], "o", color=color_mean, ms=ms, label=label, zorder=3)
    if ellipses and cov is not None:
        C = cov[:, :2, :2].detach().cpu().double().numpy()
        for m, c in zip(mu, C):
            w, v = np.linalg.eigh(c)
            ang = math.degrees(math.atan2(v[1, 1], v[0, 1]))
            ax.add_patch(Ellipse(m, 2 * k * math.sqrt(max(w[1], 0)), 2 * k * math.sqrt(max(w[0], 0)), angle=ang,
                                 fill=False, ec=color_ellipse, lw=0.9))


def draw_samples(ax, samples, color, alpha=0.18):
    """samples (k, N, ≥2) as thin lines."""
    for s in samples.detach().cpu().double().numpy():
        ax.plot(s[:, 0], s[:, 1], "-", color=color, alpha=alpha, lw=0.7)


def draw_spheres(ax, mean, radius, color):
    """Collision circles of radius r around the interior support states (dotted)."""
    for m in mean[1:-1, :2].detach().cpu().double().numpy():
        ax.add_patch(plt.Circle(m, radius, fill=False, ec=color, ls=":", lw=0.6, alpha=0.7))


def draw_map(ax, scene, xlim=None, ylim=None):
    plot.plot_sdf(scene.sdf, ax=ax, boxes=scene.boxes)
    if xlim is not None:
        ax.set_xlim(*xlim)
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.tick_params(labelsize=7)


def draw_endpoints(ax, start, goal, ms=7):
    s, g = (np.asarray(torch.as_tensor(v).cpu(), dtype=float)[:2] for v in (start, goal))
    ax.plot(*s, "s", color="tab:red", ms=ms, zorder=4)
    ax.plot(*g, "*", color="tab:green", ms=ms + 4, zorder=4)


def cost_panels(history, b=0, title_prefix="", axes=None, log_parts=("prior", "total")):
    """Four panels (prior, collision, entropy, total) per iteration, as in the paper's cost figure."""
    names = ("prior", "collision", "entropy", "total")
    if axes is None:
        fig, axes = plt.subplots(1, 4, figsize=(13, 3.1))
    T = history["temperature"][:, b].cpu().numpy() if "temperature" in history else None
    for ax, name, col in zip(axes, names, ("tab:blue", "tab:orange", "tab:green", "k")):
        v = history[name][:, b].detach().cpu().double().numpy()
        ax.plot(np.arange(len(v)), v, "-o", color=col, ms=3, lw=1.2)
        if name in log_parts and v.min() > 0 and v.max() / v.min() > 20:
            ax.set_yscale("log")
        if T is not None:
            for i in range(1, len(T)):
                if T[i] != T[i - 1]:
                    ax.axvline(i - 0.5, color="grey", ls="--", lw=0.8)
        ax.xaxis.set_major_locator(matplotlib.ticker.MaxNLocator(integer=True))
        ax.set_title(f"{title_prefix}{name}", fontsize=9)
        ax.set_xlabel("iteration", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    return axes


def png_ok(path, min_side: int = 150) -> bool:
    """The file is a PNG of at least min_side pixels a side with more than a few distinct colours."""
    from PIL import Image
    with Image.open(path) as im:
        if im.format != "PNG" or min(im.size) < min_side:
            return False
        rgb = im.convert("RGB")
        many_colours = rgb.getcolors(maxcolors=16) is None          # None: more than 16 colours
        a = np.asarray(rgb)[::3, ::3]
    return many_colours and float(a.std()) > 5
