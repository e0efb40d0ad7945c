"""The 2-D plan picture draws what it claims: 0.997 ellipses of each position marginal."""
import math

import matplotlib
import numpy as np
import torch
from matplotlib.patches import Ellipse

import torch_gvimp as tg
from torch_gvimp import plot


def test_confidence_scale_is_the_chi2_quantile():
    # P(χ²₂ ≤ k²) = 1 − exp(−k²/2) = 0.997
    k = plot.confidence_scale(0.997, 2)
    assert abs(1 - math.exp(-k * k / 2) - 0.997) < 1e-12


def test_plan_picture_ellipses_match_the_marginals(tmp_path):
    scene = tg.scenes.load("multi_obstacle_entropy2")
    p = scene.make_problem(1)
    r = scene.make_planner(iterations=3, low_temp_iterations=2).solve(p)
    ax = plot.plot_plan_2d(r, samples=3, generator=torch.Generator().manual_seed(0))
    ells = [a for a in ax.patches if isinstance(a, Ellipse)]
    assert len(ells) == p.n_states
    k = plot.confidence_scale(0.997, 2)
    for e, m, c in zip(ells, r.mean[0, :, :2].numpy(), r.marginal_covariances[0, :, :2, :2].numpy()):
        w = np.linalg.eigvalsh(c)
        assert np.allclose(e.center, m)
        assert np.allclose(sorted([e.width, e.height]), sorted(2 * k * np.sqrt(w)), rtol=1e-9)
    # mean line + 3 samples drawn, start and goal markers
    assert len(ax.lines) >= 1 + 3 + 2
    out = plot.save(ax, tmp_path / "plan.png")
    assert out.stat().st_size > 10_000
