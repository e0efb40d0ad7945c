"""Quadrature rules: polynomial exactness against the moments of N(0, I), tightness of the stated
degree, node counts, Gaussian expectations against closed forms, and rule parsing."""

import doctest
import itertools
import math

import pytest
import torch

from torch_gvimp.quadrature import (
    GaussHermite,
    QuadratureRule,
    SparseGrid,
    SphericalCubature,
    as_rule,
)
from torch_gvimp.quadrature import rules as rules_module

F64 = torch.float64


def exponents(dim, max_degree, min_degree=0):
    """All exponent vectors ``k ∈ N_0^dim`` with ``min_degree ≤ |k| ≤ max_degree``: (M, dim)."""

    def compositions(n, parts):
        if parts == 1:
            yield (n,)
            return
        for first in range(n + 1):
            for rest in compositions(n - first, parts - 1):
                yield (first,) + rest

    rows = [k for n in range(min_degree, max_degree + 1) for k in compositions(n, dim)]
    return torch.tensor(rows, dtype=torch.long)


def standard_moments(k):
    """E[Π_i ξ_i^{k_i}] under N(0, I): Π_i (k_i - 1)!! for even k_i, 0 if any k_i is odd."""

    def one(e):
        return 0.0 if e % 2 else float(math.prod(range(e - 1, 0, -2)))

    return torch.tensor([math.prod(one(int(e)) for e in row) for row in k], dtype=F64)


def quadrature_moments(rule, dim, k):
    """Σ_p w_p Π_i ξ_{p,i}^{k_i} for every row of k: (M,)."""
    xi, w = rule.nodes(dim)
    values = xi.unsqueeze(1).pow(k.to(F64).unsqueeze(0)).prod(dim=-1)  # (P, M)
    return w @ values


def moment_errors(rule, dim, k):
    exact = standard_moments(k)
    return (quadrature_moments(rule, dim, k) - exact).abs() / exact.abs().clamp(min=1.0)


EXACTNESS_CASES = (
    [(GaussHermite(p), d) for p in (1, 2, 3) for d in range(1, 8)]
    + [(GaussHermite(p), d) for p in (4, 5, 6) for d in range(1, 4)]
    + [(SparseGrid(level), d) for level in (1, 2, 3) for d in range(1, 8)]
    + [(SparseGrid(4), d) for d in range(1, 5)]
    + [(SphericalCubature(), d) for d in range(1, 8)]
)


def case_id(case):
    rule, dim = case
    return f"{rule!r}-dim{dim}"


@pytest.mark.parametrize("case", EXACTNESS_CASES, ids=case_id)
def test_exact_on_all_monomials_up_to_stated_degree(case):
    rule, dim = case
    k = exponents(dim, rule.exactness)
    errors = moment_errors(rule, dim, k)
    worst = int(errors.argmax())
    assert errors.max() < 1e-10, f"{rule} dim {dim}: monomial {k[worst].tolist()} off by {errors.max():.3g}"


@pytest.mark.parametrize("case", EXACTNESS_CASES, ids=case_id)
def test_stated_degree_is_tight(case):
    rule, dim = case
    k = exponents(dim, rule.exactness + 1, min_degree=rule.exactness + 1)
    assert moment_errors(rule, dim, k).max() > 1e-3


@pytest.mark.parametrize("p", [2, 3, 4])
@pytest.mark.parametrize("dim", [1, 2, 3])
def test_gauss_hermite_exact_for_each_exponent_up_to_2p_minus_1(p, dim):
    # Tensor rules go beyond their total degree: every exponent ≤ 2p-1 is exact ...
    k = torch.tensor(list(itertools.product(range(2 * p), repeat=dim)), dtype=torch.long)
    assert moment_errors(GaussHermite(p), dim, k).max() < 1e-10
    # ... and x_1^{2p} is the first monomial missed.
    first_miss = torch.zeros(1, dim, dtype=torch.long)
    first_miss[0, 0] = 2 * p
    assert moment_errors(GaussHermite(p), dim, first_miss).max() > 1e-3


@pytest.mark.parametrize("p", [1, 2, 3, 6])
@pytest.mark.parametrize("dim", [1, 2, 4])
def test_gauss_hermite_node_count(p, dim):
    xi, w = GaussHermite(p).nodes(dim)
    assert xi.shape == (p**dim, dim) and w.shape == (p**dim,)
    assert GaussHermite(p).num_nodes(dim) == p**dim
    assert torch.all(w > 0)
    torch.testing.assert_close(w.sum(), torch.tensor(1.0, dtype=F64), rtol=0, atol=1e-14)


def test_sparse_grid_node_counts_and_negative_weights():
    for dim in range(1, 8):
        xi, w = SparseGrid(2).nodes(dim)
        # The 1-point rule's origin cancels in 1-D (its Smolyak coefficient is 1 - dim = 0).
        expected = 2 * dim + 1 if dim > 1 else 2
        assert xi.shape == (expected, dim) and w.shape == (expected,)
    assert SparseGrid(2).num_nodes(7) == 15
    assert SparseGrid(1).num_nodes(7) == 1
    xi, w = SparseGrid(2).nodes(7)
    origin = xi.abs().sum(dim=-1) == 0
    torch.testing.assert_close(w[origin], torch.tensor([-6.0], dtype=F64))
    torch.testing.assert_close(w.sum(), torch.tensor(1.0, dtype=F64), rtol=0, atol=1e-13)
    # Fewer nodes than the tensor rule of the same exactness.
    assert SparseGrid(3).num_nodes(7) < GaussHermite(3).num_nodes(7)


@pytest.mark.parametrize("level", [1, 2, 3, 4])
def test_sparse_grid_nodes_are_merged_and_nonzero(level):
    for dim in (2, 3, 5):
        xi, w = SparseGrid(level).nodes(dim)
        assert torch.unique(xi.round(decimals=9), dim=0).shape[0] == xi.shape[0]
        assert torch.all(w.abs() >= 1e-14)
        torch.testing.assert_close(w.sum(), torch.tensor(1.0, dtype=F64), rtol=0, atol=1e-12)


@pytest.mark.parametrize("level", [1, 2, 3, 5])
def test_sparse_grid_in_one_dimension_is_gauss_hermite(level):
    xs, ws = SparseGrid(level).nodes(1)
    xg, wg = GaussHermite(level).nodes(1)
    order = xs[:, 0].argsort()
    torch.testing.assert_close(xs[order], xg, rtol=0, atol=1e-14)
    torch.testing.assert_close(ws[order], wg, rtol=0, atol=1e-14)


@pytest.mark.parametrize("dim", range(1, 8))
def test_spherical_cubature_nodes(dim):
    xi, w = SphericalCubature().nodes(dim)
    assert xi.shape == (2 * dim, dim) and SphericalCubature().num_nodes(dim) == 2 * dim
    torch.testing.assert_close(xi.norm(dim=-1), torch.full((2 * dim,), math.sqrt(dim), dtype=F64))
    torch.testing.assert_close(w, torch.full((2 * dim,), 1 / (2 * dim), dtype=F64))
    assert SphericalCubature().num_nodes(7) == 14


def test_nodes_dtype_device_and_cache():
    rule = GaussHermite(3)
    xi32, w32 = rule.nodes(2, dtype=torch.float32)
    assert xi32.dtype == torch.float32 and w32.dtype == torch.float32
    xi64, _ = rule.nodes(2, device="cpu")
    assert xi64.dtype == F64 and xi64.device.type == "cpu"
    torch.testing.assert_close(xi32, xi64.float())
    assert rule.nodes(2)[0] is GaussHermite(3).nodes(2)[0]  # equal rules share one cache entry


def test_nodes_built_in_inference_mode_still_support_autograd():
    rule = SparseGrid(3)
    with torch.inference_mode():
        rule.nodes(3)
    mean = torch.zeros(3, dtype=F64, requires_grad=True)
    tril = torch.eye(3, dtype=F64).requires_grad_()
    value = rule.expectation(lambda x: (x**2).sum(-1), mean, scale_tril=tril)
    value.backward()
    torch.testing.assert_close(tril.grad, 2 * torch.eye(3, dtype=F64))


def test_rules_are_hashable_frozen_and_validated():
    assert {GaussHermite(3): "a"}[GaussHermite(3)] == "a"
    assert len({SparseGrid(2), SparseGrid(2), SphericalCubature(), SphericalCubature()}) == 2
    assert GaussHermite(2) != SparseGrid(2)
    assert all(isinstance(r, QuadratureRule) for r in (GaussHermite(1), SparseGrid(1), SphericalCubature()))
    with pytest.raises(Exception):
        GaussHermite(3).degree = 4
    for bad in (0, -2, 2.5, True, "3"):
        with pytest.raises(ValueError, match="degree must be an integer >= 1"):
            GaussHermite(bad)
        with pytest.raises(ValueError, match="level must be an integer >= 1"):
            SparseGrid(bad)
    with pytest.raises(ValueError, match="dim must be an integer >= 1"):
        GaussHermite(2).nodes(0)


def test_gauss_hermite_refuses_huge_rules_and_points_to_sparse_grid():
    assert GaussHermite(6).num_nodes(14) == 6**14
    with pytest.raises(ValueError, match=r"78,364,164,096 nodes.*SparseGrid\(level=6\)"):
        GaussHermite(6).nodes(14)


# ---------------------------------------------------------------------------------------------
# expectation with non-trivial mean and covariance


def random_gaussian(batch, dim, generator):
    mean = torch.randn(*batch, dim, dtype=F64, generator=generator)
    a = torch.randn(*batch, dim, dim, dtype=F64, generator=generator)
    cov = a @ a.transpose(-1, -2) / dim + 0.5 * torch.eye(dim, dtype=F64)
    return mean, cov


SECOND_ORDER_RULES = [GaussHermite(2), GaussHermite(3), SparseGrid(2), SparseGrid(3), SphericalCubature()]


@pytest.mark.parametrize("rule", SECOND_ORDER_RULES, ids=repr)
@pytest.mark.parametrize("dim", [1, 3, 4])
def test_expectation_second_moments_batched(rule, dim):
    gen = torch.Generator().manual_seed(dim)
    mean, cov = random_gaussian((3, 2), dim, gen)
    A = torch.randn(dim, dim, dtype=F64, generator=gen)

    quad = rule.expectation(lambda x: torch.einsum("...i,ij,...j->...", x, A, x), mean, cov)
    closed = torch.einsum("ij,...ji->...", A, cov) + torch.einsum("...i,ij,...j->...", mean, A, mean)
    assert quad.shape == (3, 2)
    torch.testing.assert_close(quad, closed, rtol=1e-10, atol=1e-10)

    outer = rule.expectation(lambda x: x[..., :, None] * x[..., None, :], mean, cov)
    assert outer.shape == (3, 2, dim, dim)
    torch.testing.assert_close(outer, cov + mean[..., :, None] * mean[..., None, :], rtol=1e-10, atol=1e-10)

    first = rule.expectation(lambda x: x, mean, scale_tril=torch.linalg.cholesky(cov))
    torch.testing.assert_close(first, mean, rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("rule", [GaussHermite(2), SparseGrid(2), SphericalCubature(), GaussHermite(3), SparseGrid(3)], ids=repr)
def test_expectation_third_and_fourth_powers_of_a_projection(rule):
    # For y = aᵀx ~ N(m, s²): E[y³] = m³ + 3 m s², E[y⁴] = m⁴ + 6 m² s² + 3 s⁴.
    gen = torch.Generator().manual_seed(7)
    dim = 4
    mean, cov = random_gaussian((5,), dim, gen)
    a = torch.randn(dim, dtype=F64, generator=gen)
    m = mean @ a
    s2 = torch.einsum("i,...ij,j->...", a, cov, a)
    third = rule.expectation(lambda x: (x @ a) ** 3, mean, cov)
    torch.testing.assert_close(third, m**3 + 3 * m * s2, rtol=1e-10, atol=1e-10)
    fourth = rule.expectation(lambda x: (x @ a) ** 4, mean, cov)
    closed4 = m**4 + 6 * m**2 * s2 + 3 * s2**2
    if rule.exactness >= 4:
        torch.testing.assert_close(fourth, closed4, rtol=1e-10, atol=1e-10)
    else:
        assert (fourth - closed4).abs().max() > 1e-6


def test_expectation_of_exponential_converges_with_degree():
    # E[exp(aᵀx)] = exp(aᵀμ + aᵀΣa/2): not a polynomial, so only convergence is expected.
    gen = torch.Generator().manual_seed(3)
    mean, cov = random_gaussian((), 2, gen)
    a = torch.tensor([0.4, -0.3], dtype=F64)
    closed = torch.exp(mean @ a + 0.5 * a @ cov @ a)
    errors = [
        (GaussHermite(p).expectation(lambda x: torch.exp(x @ a), mean, cov) - closed).abs().item()
        for p in (2, 4, 8)
    ]
    assert errors[0] > errors[1] > errors[2] and errors[2] < 1e-12


def test_expectation_broadcasts_mean_against_covariance():
    gen = torch.Generator().manual_seed(1)
    mean, cov = random_gaussian((3, 1), 2, gen)
    _, cov2 = random_gaussian((4,), 2, gen)
    out = GaussHermite(2).expectation(lambda x: x[..., :, None] * x[..., None, :], mean, cov2)
    assert out.shape == (3, 4, 2, 2)
    torch.testing.assert_close(out, cov2 + mean[..., :, None] * mean[..., None, :])


def test_expectation_float32():
    gen = torch.Generator().manual_seed(5)
    mean, cov = random_gaussian((3, 2), 3, gen)
    A = torch.randn(3, 3, dtype=F64, generator=gen)
    f = lambda x: torch.einsum("...i,ij,...j->...", x, A.to(x.dtype), x)  # noqa: E731
    ref = SparseGrid(2).expectation(f, mean, cov)
    out = SparseGrid(2).expectation(f, mean.float(), cov.float())
    assert out.dtype == torch.float32 and out.shape == (3, 2)
    torch.testing.assert_close(out, ref.float(), rtol=1e-4, atol=1e-4)


def test_expectation_argument_errors():
    rule = GaussHermite(2)
    mean, cov = torch.zeros(3, dtype=F64), torch.eye(3, dtype=F64)
    with pytest.raises(ValueError, match="exactly one of cov and scale_tril"):
        rule.expectation(lambda x: x, mean)
    with pytest.raises(ValueError, match="exactly one of cov and scale_tril"):
        rule.expectation(lambda x: x, mean, cov, scale_tril=cov)
    with pytest.raises(ValueError, match=r"mean=\(3,\), cov=\(2, 2\)"):
        rule.expectation(lambda x: x, mean, torch.eye(2, dtype=F64))
    with pytest.raises(ValueError, match="do not broadcast"):
        rule.expectation(lambda x: x, torch.zeros(2, 3, dtype=F64), torch.eye(3, dtype=F64).expand(4, 3, 3))
    with pytest.raises(ValueError, match=r"P=8"):
        rule.expectation(lambda x: x.sum(-2), mean, cov)


# ---------------------------------------------------------------------------------------------
# as_rule and the docstring examples


def test_as_rule_parses_strings_and_passes_rules_through():
    assert as_rule("gh6") == GaussHermite(6)
    assert as_rule(" GH2 ") == GaussHermite(2)
    assert as_rule("sparse2") == SparseGrid(2)
    assert as_rule("sphere3") == SphericalCubature()
    assert as_rule("sphere") == SphericalCubature()
    rule = SparseGrid(3)
    assert as_rule(rule) is rule


@pytest.mark.parametrize("bad", ["gh", "gh0", "sparse", "sphere5", "hermite6", "", 6, None])
def test_as_rule_error_lists_accepted_forms(bad):
    with pytest.raises(ValueError) as info:
        as_rule(bad)
    message = str(info.value)
    for form in ("QuadratureRule", "'gh<p>'", "'sparse<level>'", "'sphere3'", repr(bad)):
        assert form in message


def test_docstring_examples_run():
    result = doctest.testmod(rules_module, raise_on_error=False)
    assert result.attempted >= 5 and result.failed == 0
