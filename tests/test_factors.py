"""Closed forms of the GP prior, the boundary factors and GP interpolation."""
import math

import torch

from torch_gvimp.factors import (BoundaryFactor, GPPriorFactor, Taps, gp_covariance, gp_interpolation, gp_precision,
                                 gp_transition)
from torch_gvimp.linalg import BlockTridiag

f64 = torch.float64


def test_q_blocks_closed_form():
    dt, qc, n = 0.37, 0.8, 3
    Q = gp_covariance(dt, qc, n)
    # Q = ∫_0^dt Φ(dt−s) F Qc Fᵀ Φ(dt−s)ᵀ ds, by numerical integration
    F = torch.cat([torch.zeros(n, n, dtype=f64), torch.eye(n, dtype=f64)])
    s = torch.linspace(0, dt, 4001, dtype=f64)
    vals = torch.stack([gp_transition(dt - si, n) @ F @ (qc * F.T) @ gp_transition(dt - si, n).T for si in s])
    num = torch.trapezoid(vals, s, dim=0)
    assert torch.allclose(Q, num, rtol=1e-6, atol=1e-10)
    assert torch.allclose(gp_precision(dt, qc, n) @ Q, torch.eye(2 * n, dtype=f64), atol=1e-10)
    expected = torch.tensor([[12 / dt**3, -6 / dt**2], [-6 / dt**2, 4 / dt]], dtype=f64) / qc
    assert torch.allclose(gp_precision(dt, qc, n)[::n, ::n], expected)


def dense_prior(N, n, dt, qc, start, goal, k):
    """Dense Bᵀ Q⁻¹ B of the paper plus boundaries, written independently."""
    D = 2 * n
    Phi, Qi = gp_transition(dt, n), gp_precision(dt, qc, n)
    rows, W = [], []
    for i in range(N - 1):
        A = torch.zeros(D, N * D, dtype=f64)
        A[:, i * D:(i + 1) * D] = Phi
        A[:, (i + 1) * D:(i + 2) * D] = -torch.eye(D, dtype=f64)
        rows.append(A)
        W.append(Qi)
    P = sum(A.T @ w @ A for A, w in zip(rows, W))
    P[:D, :D] += torch.eye(D, dtype=f64) / k
    P[-D:, -D:] += torch.eye(D, dtype=f64) / k
    b = torch.zeros(N * D, dtype=f64)
    b[:D] = start / k
    b[-D:] = goal / k
    return P, b


def test_prior_blocks_cost_and_gradient_match_dense():
    N, n, dt, qc, k = 6, 2, 0.3, 0.7, 1e-2
    start = torch.tensor([0.1, -0.2, 0.0, 0.0], dtype=f64)
    goal = torch.tensor([1.0, 2.0, 0.0, 0.0], dtype=f64)
    gp = GPPriorFactor(dt, qc, n)
    s, g = BoundaryFactor(0, start[None], k), BoundaryFactor(N - 1, goal[None], k)
    d, lo = gp.hessian_blocks(1, N)
    d = d + s.hessian_blocks(1, N)[0] + g.hessian_blocks(1, N)[0]
    P, b = dense_prior(N, n, dt, qc, start, goal, k)
    assert torch.allclose(BlockTridiag(d, lo).to_dense()[0], P, rtol=1e-12)
    x = torch.randn(1, N, 2 * n, dtype=f64)
    xf = x.reshape(-1)
    const = 0.5 * (start @ start + goal @ goal) / k
    cost = gp.cost(x) + s.cost(x) + g.cost(x)
    assert torch.allclose(cost, 0.5 * xf @ P @ xf - b @ xf + const, rtol=1e-12)
    grad = gp.gradient(x) + s.gradient(x) + g.gradient(x)
    assert torch.allclose(grad.reshape(-1), P @ xf - b, rtol=1e-10)
    # expectation under a random Gaussian: E[ψ] = ψ(μ) + ½ tr(P Σ)
    L = torch.randn(N * 2 * n, N * 2 * n, dtype=f64) * 0.1
    Sigma = L @ L.T + 0.01 * torch.eye(N * 2 * n, dtype=f64)
    S = BlockTridiag.from_dense(Sigma, 2 * n)
    e = gp.expected_cost(x, S.diag, S.lower) + s.expected_cost(x, S.diag) + g.expected_cost(x, S.diag)
    assert torch.allclose(e, cost + 0.5 * torch.trace(P @ Sigma), rtol=1e-12)


def test_gp_interpolation_limits_and_linear_motion():
    dt, n = 0.5, 2
    g0, p0 = gp_interpolation(0.0, dt, 1.0, n)
    assert torch.allclose(g0, torch.eye(4, dtype=f64)) and torch.allclose(p0, torch.zeros(4, 4, dtype=f64), atol=1e-12)
    g1, p1 = gp_interpolation(dt, dt, 1.0, n)
    assert torch.allclose(g1, torch.zeros(4, 4, dtype=f64), atol=1e-10) and torch.allclose(p1, torch.eye(4, dtype=f64))
    # a constant-velocity motion is interpolated exactly
    x0 = torch.tensor([1.0, -1.0, 0.4, 2.0], dtype=f64)
    x1 = gp_transition(dt, n) @ x0
    for tau in (0.1, 0.25, 0.4):
        g, p = gp_interpolation(tau, dt, 0.9, n)
        assert torch.allclose(g @ x0 + p @ x1, gp_transition(tau, n) @ x0, atol=1e-12)


def test_taps_states_and_marginals():
    N, n, dt = 5, 2, 0.4
    taps = Taps(N, dt, n, interpolation=2)
    assert taps.maps.shape == (3, 4, 8) and taps.mask.shape == (4, 3)
    assert not taps.mask[0, 0] and taps.mask[1:, 0].all() and taps.mask[:, 1:].all()
    x = torch.randn(2, N, 4, dtype=f64)
    z = taps.states(x)
    assert torch.allclose(z[:, :, 0], x[:, :-1])
    L = torch.randn(N * 4, N * 4, dtype=f64) * 0.2
    Sigma = L @ L.T + 0.05 * torch.eye(N * 4, dtype=f64)
    S = BlockTridiag.from_dense(Sigma, 4)
    zm, zc = taps.marginals(x[:1], S.diag, S.lower, rows=2)
    i, j = 2, 1
    M = torch.zeros(2, N * 4, dtype=f64)
    M[:, i * 4:(i + 2) * 4] = taps.maps[j, :2]
    assert torch.allclose(zm[0, i, j], M @ x[0].reshape(-1))
    assert torch.allclose(zc[0, i, j], M @ Sigma @ M.T, rtol=1e-12)
