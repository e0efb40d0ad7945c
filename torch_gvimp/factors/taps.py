"""Where state-dependent (nonlinear) factors are evaluated along the trajectory.

Every nonlinear factor is a function of the state at *taps*: the interior support states and,
with GP interpolation, ``k`` states interpolated between each pair of consecutive support
states.  Each tap is a fixed linear map of the segment pair (x_i, x_{i+1}),

    x(t_i + τ) = Γ(τ) x_i + Ψ(τ) x_{i+1}      (τ = 0 gives x_i itself: Γ = I, Ψ = 0),

so a factor at a tap touches at most two consecutive states and the precision stays
block-tridiagonal.  Shapes: N support states, D = 2n, J = 1 + k taps per segment.
"""
from __future__ import annotations

import torch

from .gp import gp_interpolation

__all__ = ["Taps"]

#: Taps.shared's built taps, oldest first, at most _SHARED_MAX of them
_SHARED: dict = {}
_SHARED_MAX = 64


class Taps:
    """Tap maps and activity mask of a trajectory with N support states.

    Attributes:
        maps: (J, D, 2D) linear maps from the pair [x_i; x_{i+1}] to the tapped state.
        mask: (N−1, J) bool; tap j of segment i is used (tap 0 of segment 0 is the start state,
            which belongs to the user and is not scored).
        taus: (J,) offsets τ_j / dt in [0, 1).
    """

    def __init__(self, n_states: int, dt: float, n: int, interpolation: int = 0, *, dtype=torch.float64, device=None):
        if interpolation < 0:
            raise ValueError(f"interpolation must be >= 0 interpolated states per segment, got {interpolation}")
        D = 2 * n
        self.n, self.n_states, self.interpolation = n, n_states, interpolation
        eye = torch.eye(D, dtype=dtype, device=device)
        maps = [torch.cat([eye, torch.zeros_like(eye)], 1)]
        taus = [0.0]
        for j in range(1, interpolation + 1):
            tau = j / (interpolation + 1)
            gamma, psi = gp_interpolation(tau * dt, dt, 1.0, n, dtype=dtype, device=device)
            maps.append(torch.cat([gamma, psi], 1))
            taus.append(tau)
        self.maps = torch.stack(maps)                                     # (J, D, 2D)
        self.taus = torch.tensor(taus, dtype=dtype, device=device)
        mask = torch.ones(n_states - 1, interpolation + 1, dtype=torch.bool, device=device)
        mask[0, 0] = False
        self.mask = mask

    @classmethod
    def shared(cls, n_states: int, dt, n: int, interpolation: int = 0, *, dtype=torch.float64, device=None) -> "Taps":
        """The same as ``Taps(...)``, built once per (N, dt, n, k, dtype, device) and shared: the own
        check and the polish ask for the same dense taps at every stage of every plan, and building
        their k GP interpolation maps costs more than using them. Taps are not changed after they
        are built. A ``dt`` that is a tensor needing gradients is never shared."""
        if isinstance(dt, torch.Tensor):
            if dt.requires_grad or dt.numel() != 1:
                return cls(n_states, dt, n, interpolation, dtype=dtype, device=device)
            dt = float(dt)
        key = (int(n_states), float(dt), int(n), int(interpolation), dtype, None if device is None else str(torch.device(device)))
        out = _SHARED.get(key)
        if out is None:
            if len(_SHARED) >= _SHARED_MAX:
                _SHARED.pop(next(iter(_SHARED)))
            out = _SHARED[key] = cls(n_states, dt, n, interpolation, dtype=dtype, device=device)
        return out

    @property
    def times(self) -> torch.Tensor:
        """(N−1, J) the taps' times as shares of the duration: (i + τ_j) / (N − 1)."""
        seg = torch.arange(self.n_states - 1, dtype=self.taus.dtype, device=self.taus.device)
        return (seg[:, None] + self.taus[None, :]) / (self.n_states - 1)

    @property
    def num_taps(self) -> int:
        return self.maps.shape[0]

    def to(self, dtype=None, device=None) -> "Taps":
        out = object.__new__(Taps)
        out.__dict__.update(self.__dict__)
        out.maps = self.maps.to(dtype=dtype, device=device)
        out.taus = self.taus.to(dtype=dtype, device=device)
        out.mask = self.mask.to(device=device)
        return out

    def states(self, x: torch.Tensor) -> torch.Tensor:
        """Tapped states of trajectories x: (..., N, D) → (..., N−1, J, D)."""
        pair = torch.cat([x[..., :-1, :], x[..., 1:, :]], -1)                # (..., N−1, 2D)
        return torch.einsum("jde,...ie->...ijd", self.maps, pair)

    def marginals(self, mean: torch.Tensor, cov_diag: torch.Tensor, cov_lower: torch.Tensor, rows: int):
        """Gaussian marginals of the first ``rows`` coordinates of every tapped state.

        mean: (B, N, D); cov_diag: (B, N, D, D); cov_lower: (B, N−1, D, D) Σ[i+1,i].
        Returns (B, N−1, J, rows) means and (B, N−1, J, rows, rows) covariances."""
        M = self.maps[:, :rows]                                               # (J, r, 2D)
        pair_mean = torch.cat([mean[:, :-1], mean[:, 1:]], -1)
        top = torch.cat([cov_diag[:, :-1], cov_lower.mT], -1)                 # [Σii, Σi,i+1]
        bot = torch.cat([cov_lower, cov_diag[:, 1:]], -1)                      # [Σi+1,i, Σi+1,i+1]
        pair_cov = torch.cat([top, bot], -2)                                   # (B, N−1, 2D, 2D)
        J, r, E = M.shape
        B, S = pair_mean.shape[:2]
        zm = (pair_mean @ M.reshape(J * r, E).T).reshape(B, S, J, r)
        # M_j Σ_pair M_jᵀ for every tap j: matrix products (a 3-operand einsum plans its path per call)
        zc = (M @ pair_cov.unsqueeze(2)) @ M.mT                                # (B, N−1, J, r, r)
        return zm, 0.5 * (zc + zc.mT)

    def scatter(self, g_z: torch.Tensor, H_z: torch.Tensor, rows: int):
        """Pull per-tap derivatives back to the trajectory: g = Σ Mᵀ g_z, H = Σ Mᵀ H_z M.

        g_z: (B, N−1, J, r); H_z: (B, N−1, J, r, r) (inactive taps must already be zero).
        Returns g (B, N, D) and block-tridiagonal (diag (B, N, D, D), lower (B, N−1, D, D))."""
        M = self.maps[:, :rows]
        D = M.shape[-1] // 2
        J, r, E = M.shape
        B, S = g_z.shape[:2]
        gp = g_z.reshape(B, S, J * r) @ M.reshape(J * r, E)                    # (B, N−1, 2D)
        Hp = (M.mT @ H_z @ M).sum(2)                                           # (B, N−1, 2D, 2D)
        B, Nm1 = gp.shape[:2]
        g = gp.new_zeros(B, Nm1 + 1, D)
        g[:, :-1] += gp[..., :D]
        g[:, 1:] += gp[..., D:]
        diag = Hp.new_zeros(B, Nm1 + 1, D, D)
        diag[:, :-1] += Hp[..., :D, :D]
        diag[:, 1:] += Hp[..., D:, D:]
        lower = Hp[..., D:, :D]
        return g, diag, lower
