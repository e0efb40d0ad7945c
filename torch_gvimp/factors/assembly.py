"""The one assembly of the Newton-type systems of GVI-MP and GPMP2.

Both solvers build, at a trajectory (or a mean) x, the block-tridiagonal system of the linear
factors plus every state factor pulled back from its taps,

    g = ∇ψ_lin(x) + Σ_f Σ_taps M_tᵀ g_f,t,      H = P_lin + Σ_f Σ_taps M_tᵀ H_f,t M_t,

where P_lin is the (constant) precision of the boundary and GP factors and M_t the tap map
(:meth:`~torch_gvimp.factors.Taps.scatter`). GVI-MP supplies the natural-gradient moments
(g_z = Σ_z⁻¹ E[(z − m) ψ], H_z = its PSD or Stein Hessian), GPMP2 the Gauss–Newton terms
(Jᵀe, JᵀJ). Shapes: B batch, N support states, D = 2n.
"""
from __future__ import annotations

__all__ = ["assemble"]


def assemble(problem, x, terms):
    """g (B, N, D), diag (B, N, D, D), lower (B, N−1, D, D) of the system above.

    Args:
        problem: the Problem (its linear factors and :meth:`~torch_gvimp.Problem.taps_of`).
        x: (B, N, D) where the linear factors' gradient is taken.
        terms: iterable of (factor, g_z (B, N−1, J, r), H_z (B, N−1, J, r, r)), one per state
            factor (inactive taps already zero); terms of factors at the same taps and rows are summed
            before they are scattered.
    """
    diag, lower = problem.prior_precision(x.shape[0])
    g = problem.prior_gradient(x)
    lower = lower.clone()
    # factors at the same taps and rows are summed per tap first (M_tᵀ (H_a + H_b) M_t), so each
    # tap set is scattered once (the obstacle, joint-limit and self-collision factors share theirs)
    pending: dict = {}
    for factor, gz, Hz in terms:
        taps = problem.taps_of(factor)
        key = (id(taps), factor.rows)
        if key in pending:
            _, _, g0, H0 = pending[key]
            pending[key] = (taps, factor.rows, g0 + gz, H0 + Hz)
        else:
            pending[key] = (taps, factor.rows, gz, Hz)          # taps held: its id stays unique
    for taps, rows, gz, Hz in pending.values():
        gf, df, lf = taps.scatter(gz, Hz, rows)
        g, diag, lower = g + gf, diag + df, lower + lf
    return g, diag, lower
