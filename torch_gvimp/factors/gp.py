"""Linear-Gaussian factors: the constant-velocity GP prior and the start/goal boundaries.

Both are quadratic in the trajectory, so their expectations under q = N(μ, Σ) are closed form
and their natural-gradient terms are g = Aᵀ W (A μ − y), H = Aᵀ W A (no quadrature).

Shapes (see :mod:`torch_gvimp.shapes`): B batch, N support states, D = 2n state dimension.
"""
from __future__ import annotations

import torch

__all__ = ["gp_transition", "gp_covariance", "gp_precision", "gp_interpolation", "GPPriorFactor", "BoundaryFactor"]


def _kron_eye(m: torch.Tensor, n: int) -> torch.Tensor:
    """(2, 2) ⊗ I_n → (2n, 2n)."""
    return torch.kron(m, torch.eye(n, dtype=m.dtype, device=m.device))


def gp_transition(dt, n: int, *, dtype=torch.float64, device=None) -> torch.Tensor:
    """Φ(dt) = [[I, dt·I], [0, I]]: (2n, 2n)."""
    dt = torch.as_tensor(dt, dtype=dtype, device=device)
    one, zero = torch.ones_like(dt), torch.zeros_like(dt)
    m = torch.stack([torch.stack([one, dt]), torch.stack([zero, one])])
    return _kron_eye(m, n)


def gp_covariance(dt, qc, n: int, *, dtype=torch.float64, device=None) -> torch.Tensor:
    """Q(dt) = [[dt³/3, dt²/2], [dt²/2, dt]] ⊗ Qc with Qc = qc·I: (2n, 2n)."""
    dt = torch.as_tensor(dt, dtype=dtype, device=device)
    m = torch.stack([torch.stack([dt ** 3 / 3, dt ** 2 / 2]), torch.stack([dt ** 2 / 2, dt])])
    return _kron_eye(m, n) * torch.as_tensor(qc, dtype=dtype, device=device)


def gp_precision(dt, qc, n: int, *, dtype=torch.float64, device=None) -> torch.Tensor:
    """Q(dt)⁻¹ = [[12/dt³, −6/dt²], [−6/dt², 4/dt]] ⊗ Qc⁻¹: (2n, 2n)."""
    dt = torch.as_tensor(dt, dtype=dtype, device=device)
    m = torch.stack([torch.stack([12 / dt ** 3, -6 / dt ** 2]), torch.stack([-6 / dt ** 2, 4 / dt])])
    return _kron_eye(m, n) / torch.as_tensor(qc, dtype=dtype, device=device)


def gp_interpolation(tau, dt, qc, n: int, *, dtype=torch.float64, device=None):
    """GP posterior-mean interpolation x(t_i + τ) = Γ(τ) x_i + Ψ(τ) x_{i+1} (Barfoot et al. 2014).

    Ψ(τ) = Q(τ) Φ(dt − τ)ᵀ Q(dt)⁻¹,  Γ(τ) = Φ(τ) − Ψ(τ) Φ(dt).  Returns (Γ, Ψ), each (2n, 2n).
    """
    kw = dict(dtype=dtype, device=device)
    psi = gp_covariance(tau, qc, n, **kw) @ gp_transition(dt - tau, n, **kw).mT @ gp_precision(dt, qc, n, **kw)
    gamma = gp_transition(tau, n, **kw) - psi @ gp_transition(dt, n, **kw)
    return gamma, psi


class GPPriorFactor:
    """Constant-velocity GP prior, one object for all N−1 segments of every batch element.

    ψ_i(x_i, x_{i+1}) = ½ ‖Φ x_i − x_{i+1}‖²_{Q⁻¹},  i = 0 … N−2.

    Args:
        dt: time between support states.
        qc: (), (B,) power-spectral density scale (Qc = qc·I).
        n: degrees of freedom.
    """

    def __init__(self, dt, qc, n: int, *, dtype=torch.float64, device=None):
        self.n = n
        self.phi = gp_transition(dt, n, dtype=dtype, device=device)                 # (D, D)
        qc = torch.as_tensor(qc, dtype=dtype, device=device)
        base = gp_precision(dt, torch.ones((), dtype=dtype, device=device), n, dtype=dtype, device=device)
        # weight W = Q⁻¹ per batch element: (Bq, D, D), Bq = 1 or B
        self.weight = base / qc.reshape(-1, 1, 1)

    def residual(self, x: torch.Tensor) -> torch.Tensor:
        """r_i = Φ x_i − x_{i+1}: x (..., N, D) → (..., N−1, D)."""
        return x[..., :-1, :] @ self.phi.mT - x[..., 1:, :]

    def cost(self, x: torch.Tensor) -> torch.Tensor:
        """Σ_i ψ_i(x): x (B, N, D) → (B,)."""
        r = self.residual(x)
        return 0.5 * torch.einsum("bnd,bde,bne->b", r, self.weight.expand(x.shape[0], -1, -1), r)

    def expected_cost(self, mean, cov_diag, cov_lower) -> torch.Tensor:
        """Σ_i E_q[ψ_i] = Σ_i ½ (r_iᵀ W r_i + tr(W A Σ_k Aᵀ)).

        mean: (B, N, D); cov_diag: (B, N, D, D) Σ[i,i]; cov_lower: (B, N−1, D, D) Σ[i+1,i] → (B,)."""
        B = mean.shape[0]
        W = self.weight.expand(B, -1, -1)
        phi = self.phi
        # A Σ_k Aᵀ = Φ Σii Φᵀ − Φ Σ[i,i+1] − Σ[i+1,i] Φᵀ + Σ[i+1,i+1]
        cross = phi @ cov_lower.mT
        seg_cov = phi @ cov_diag[:, :-1] @ phi.mT - cross - cross.mT + cov_diag[:, 1:]
        trace = torch.einsum("bde,bned->b", W, seg_cov)
        return self.cost(mean) + 0.5 * trace

    def gradient(self, x: torch.Tensor) -> torch.Tensor:
        """Aᵀ W (A x): x (B, N, D) → (B, N, D)."""
        W = self.weight.expand(x.shape[0], -1, -1)
        wr = torch.einsum("bde,bne->bnd", W, self.residual(x))     # W r_i
        g = torch.zeros_like(x)
        g[:, :-1] += wr @ self.phi            # Φᵀ W r_i  (as row vectors: r W Φ)
        g[:, 1:] -= wr
        return g

    def hessian_blocks(self, B: int, N: int):
        """Aᵀ W A on the block-tridiagonal pattern: (diag (B, N, D, D), lower (B, N−1, D, D))."""
        W = self.weight.expand(B, -1, -1)
        D = W.shape[-1]
        ptwp = self.phi.mT @ W @ self.phi                          # (B, D, D)
        diag = W.new_zeros(B, N, D, D)
        diag[:, :-1] += ptwp.unsqueeze(1)
        diag[:, 1:] += W.unsqueeze(1)
        lower = (-(W @ self.phi)).unsqueeze(1).expand(B, N - 1, D, D)
        return diag, lower


class BoundaryFactor:
    """Start or goal boundary on one support state: ψ = ½ (x_k − x̄)ᵀ K⁻¹ (x_k − x̄), K = k·I.

    Args:
        index: 0 (start) or N−1 (goal).
        target: (Bt, D) boundary state x̄ (Bt = 1 or B).
        cov: (), (Bt,) scalar k of K = k·I.
    """

    def __init__(self, index: int, target: torch.Tensor, cov):
        self.index = index
        self.target = target
        self.inv_cov = 1.0 / torch.as_tensor(cov, dtype=target.dtype, device=target.device).reshape(-1, 1)

    def cost(self, x: torch.Tensor) -> torch.Tensor:
        """x (B, N, D) → (B,)."""
        r = x[:, self.index] - self.target
        return 0.5 * (self.inv_cov * r * r).sum(-1)

    def expected_cost(self, mean, cov_diag, cov_lower=None) -> torch.Tensor:
        """½ k⁻¹ (‖μ_k − x̄‖² + tr Σ[k,k]) → (B,)."""
        tr = torch.diagonal(cov_diag[:, self.index], dim1=-2, dim2=-1)
        return self.cost(mean) + 0.5 * (self.inv_cov * tr).sum(-1)

    def gradient(self, x: torch.Tensor) -> torch.Tensor:
        g = torch.zeros_like(x)
        g[:, self.index] = self.inv_cov * (x[:, self.index] - self.target)
        return g

    def hessian_blocks(self, B: int, N: int):
        D = self.target.shape[-1]
        diag = self.target.new_zeros(B, N, D, D)
        eye = torch.eye(D, dtype=self.target.dtype, device=self.target.device)
        diag[:, self.index] = self.inv_cov.reshape(-1, 1, 1) * eye
        return diag, None
