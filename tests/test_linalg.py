"""Sparse block-tridiagonal operations against dense torch.linalg (float64, 1e-10 relative)."""
import pytest
import torch

from torch_gvimp.linalg import BlockTridiag


def random_spd(B, N, D, seed=0, dtype=torch.float64):
    g = torch.Generator().manual_seed(seed)
    # a random block-bidiagonal L gives a random SPD block-tridiagonal L Lᵀ
    # well conditioned (cond ~ 10) so that 1e-10 relative is a fair bar for D = 14
    Ld = torch.randn(B, N, D, D, generator=g, dtype=dtype).tril(-1) / D
    Ld = Ld + (torch.rand(B, N, D, generator=g, dtype=dtype) + 1.0).diag_embed()
    C = torch.randn(B, N - 1, D, D, generator=g, dtype=dtype) / D
    diag = Ld @ Ld.mT
    diag[:, 1:] += C @ C.mT
    lower = C @ Ld[:, :-1].mT
    return BlockTridiag(diag, lower)


def rel(a, b):
    return ((a - b).abs().max() / b.abs().max()).item()


CASES = [(N, D) for N in (1, 2, 5, 8) for D in (2, 4, 14)]


@pytest.mark.parametrize("N,D", CASES)
def test_dense_roundtrip(N, D):
    A = random_spd(2, N, D)
    A2 = BlockTridiag.from_dense(A.to_dense(), D)
    assert torch.equal(A2.diag, A.diag) and torch.equal(A2.lower, A.lower)
    M = A.to_dense()
    assert torch.allclose(M, M.mT)


@pytest.mark.parametrize("N,D", CASES)
def test_against_dense(N, D):
    A = random_spd(3, N, D, seed=N * 100 + D)
    M = A.to_dense()
    # logdet
    assert rel(A.logdet(), torch.linalg.slogdet(M)[1]) < 1e-10
    # matvec
    x = torch.randn(3, N, D, dtype=torch.float64)
    assert rel(A.matvec(x).reshape(3, -1), (M @ x.reshape(3, -1, 1)).squeeze(-1)) < 1e-10
    assert rel(A.quad_form(x), torch.einsum("bi,bij,bj->b", x.reshape(3, -1), M, x.reshape(3, -1))) < 1e-10
    # solve (vector and matrix right-hand sides)
    ref = torch.linalg.solve(M, x.reshape(3, -1, 1)).squeeze(-1)
    assert rel(A.solve(x).reshape(3, -1), ref) < 1e-10
    assert rel(A.solve_general(x).reshape(3, -1), ref) < 1e-9
    X = torch.randn(3, N, D, 5, dtype=torch.float64)
    refX = torch.linalg.solve(M, X.reshape(3, N * D, 5))
    assert rel(A.solve(X).reshape(3, N * D, 5), refX) < 1e-10
    # selected inversion
    Sd, Sl = A.selected_inverse()
    S = BlockTridiag.from_dense(torch.linalg.inv(M), D)
    assert rel(Sd, S.diag) < 1e-10
    if N > 1:
        assert rel(Sl, S.lower) < 1e-10
    assert A.cholesky().ok.all()


def test_cholesky_factor_reconstructs():
    A = random_spd(2, 6, 4)
    ch = A.cholesky()
    L = torch.zeros(2, 24, 24, dtype=torch.float64)
    for i in range(6):
        L[:, 4 * i:4 * i + 4, 4 * i:4 * i + 4] = ch.diag[:, i]
    for i in range(5):
        L[:, 4 * i + 4:4 * i + 8, 4 * i:4 * i + 4] = ch.sub[:, i]
    assert rel(L @ L.mT, A.to_dense()) < 1e-12


def test_indefinite_flag_per_element():
    A = random_spd(3, 5, 4)
    diag = A.diag.clone()
    diag[1, 3] -= 1e3 * torch.eye(4, dtype=torch.float64)    # element 1 becomes indefinite
    B = BlockTridiag(diag, A.lower)
    ch = B.cholesky()
    assert ch.ok.tolist() == [True, False, True]
    ld = ch.logdet()
    assert torch.isnan(ld[1]) and torch.isfinite(ld[[0, 2]]).all()
    assert rel(ld[[0, 2]], A.logdet()[[0, 2]]) < 1e-12
    # the general solver still handles the indefinite (nonsingular) element
    x = torch.randn(3, 5, 4, dtype=torch.float64)
    ref = torch.linalg.solve(B.to_dense(), x.reshape(3, -1, 1)).squeeze(-1)
    assert rel(B.solve_general(x).reshape(3, -1), ref) < 1e-9


def test_sampling_covariance():
    A = random_spd(1, 3, 2)
    ch = A.cholesky()
    # L⁻ᵀ applied to the identity basis gives a factor F with F Fᵀ = Σ exactly
    eye = torch.eye(6, dtype=torch.float64).reshape(6, 3, 2).unsqueeze(0)   # (1, K=6, N, D)
    F = ch.sample(eye).reshape(6, 6).T
    assert rel(F @ F.T, torch.linalg.inv(A.to_dense()[0])) < 1e-10


def test_arithmetic_and_batch_scaling():
    A, B = random_spd(2, 4, 2, seed=1), random_spd(2, 4, 2, seed=2)
    s = torch.tensor([0.25, 0.75], dtype=torch.float64)
    C = A.lerp(B, s)
    dense = A.to_dense() + s[:, None, None] * (B.to_dense() - A.to_dense())
    assert rel(C.to_dense(), dense) < 1e-14
    assert rel((A * s).to_dense(), s[:, None, None] * A.to_dense()) < 1e-14
    W = A.where(torch.tensor([True, False]), B)
    assert torch.equal(W.diag[0], A.diag[0]) and torch.equal(W.diag[1], B.diag[1])


def test_float32_and_batch_equals_loop():
    A = random_spd(4, 6, 4, dtype=torch.float64)
    Sd, Sl = A.selected_inverse()
    for b in range(4):
        sd, sl = A.index(b).selected_inverse()
        assert torch.allclose(sd[0], Sd[b], atol=0, rtol=1e-12)
        assert torch.allclose(sl[0], Sl[b], atol=0, rtol=1e-12)
    A32 = A.to(torch.float32)
    Sd32, _ = A32.selected_inverse()
    assert Sd32.dtype == torch.float32
    assert rel(Sd32.double(), Sd) < 1e-3


def test_gradients_through_logdet_and_selected_inverse():
    A = random_spd(1, 3, 2)
    diag = A.diag.clone().requires_grad_(True)
    lower = A.lower.clone().requires_grad_(True)

    def f(d, l):
        d = 0.5 * (d + d.mT)
        M = BlockTridiag(d, l)
        Sd, Sl = M.selected_inverse()
        return M.logdet(), Sd, Sl

    assert torch.autograd.gradcheck(f, (diag, lower))


def test_shape_errors_name_shapes():
    with pytest.raises(ValueError, match=r"\(B, N-1, D, D\)"):
        BlockTridiag(torch.zeros(1, 3, 2, 2), torch.zeros(1, 3, 2, 2))
    with pytest.raises(ValueError, match="diag must be"):
        BlockTridiag(torch.zeros(3, 2, 2), torch.zeros(2, 2, 2))


CR_CASES = [(N, D) for N in (1, 2, 3, 4, 5, 6, 7, 8, 13, 16, 33) for D in (2, 4)] + [(N, 14) for N in (1, 2, 3, 5, 8)]


@pytest.mark.parametrize("N,D", CR_CASES)
def test_cyclic_reduction_equals_dense(N, D):
    A = random_spd(2, N, D, seed=7 * N + D)
    M = A.to_dense()
    cr = A.factor("cyclic")
    assert cr.ok.all()
    assert rel(cr.logdet(), torch.linalg.slogdet(M)[1]) < 1e-10
    x = torch.randn(2, N, D, dtype=torch.float64)
    assert rel(cr.solve(x).reshape(2, -1), torch.linalg.solve(M, x.reshape(2, -1, 1)).squeeze(-1)) < 1e-10
    Sd, Sl = cr.selected_inverse()
    S = BlockTridiag.from_dense(torch.linalg.inv(M), D)
    assert rel(Sd, S.diag) < 1e-10
    if N > 1:
        assert rel(Sl, S.lower) < 1e-10
    # the sampling map F (columns = samples of unit vectors) has F Fᵀ = Σ exactly
    eye = torch.eye(N * D, dtype=torch.float64).reshape(N * D, N, D).unsqueeze(0).expand(2, -1, -1, -1)
    F = cr.sample(eye).reshape(2, N * D, N * D).mT
    assert rel(F @ F.mT, torch.linalg.inv(M)) < 1e-10


def test_cyclic_flags_indefinite_elements_and_auto_switch():
    A = random_spd(3, 40, 4)
    diag = A.diag.clone()
    diag[2, 17] -= 1e3 * torch.eye(4, dtype=torch.float64)
    B = BlockTridiag(diag, A.lower)
    assert B.factor("cyclic").ok.tolist() == [True, True, False]
    assert B.factor("sequential").ok.tolist() == [True, True, False]
    from torch_gvimp.linalg.cyclic import CyclicReduction
    from torch_gvimp.linalg.blocktridiag import CYCLIC_MIN_BLOCKS
    from torch_gvimp.linalg import fastcpu
    if fastcpu.available():       # CPU, no graph: the compiled sequential kernels
        assert A.factor().linv is not None
    assert isinstance(A.factor(), CyclicReduction) == (40 >= CYCLIC_MIN_BLOCKS and not fastcpu.available())
    Ag = BlockTridiag(A.diag.clone().requires_grad_(True), A.lower)   # a graph: torch recursions
    assert isinstance(Ag.factor(), CyclicReduction) == (40 >= CYCLIC_MIN_BLOCKS)
    with pytest.raises(ValueError, match="method must be"):
        A.factor("lu")


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("N,D", [(1, 3), (2, 4), (9, 4), (30, 14)])
def test_compiled_cpu_kernels_equal_the_torch_recursions_and_dense(N, D, dtype):
    """linalg.fastcpu (numba) gives the torch block Cholesky's factor, log det, solves, samples
    and selected inverse, and dense torch.linalg's; indefinite elements are flagged alike."""
    from torch_gvimp.linalg import fastcpu
    if not fastcpu.available():
        pytest.skip("numba not installed: the torch recursions are the only path")
    A = random_spd(3, N, D)
    diag = A.diag.clone()
    if N > 1:
        diag[1, N // 2] -= 1e3 * torch.eye(D, dtype=torch.float64)          # element 1 indefinite
    A = BlockTridiag(diag.to(dtype), A.lower.to(dtype))
    fast = A.cholesky()
    assert fast.linv is not None
    with torch.enable_grad():        # a graph forces the torch recursions
        ref = BlockTridiag(A.diag.clone().requires_grad_(True), A.lower).cholesky()
    assert ref.linv is None
    tol = dict(rtol=1e-4, atol=1e-4) if dtype == torch.float32 else dict(rtol=1e-10, atol=1e-10)
    assert fast.ok.tolist() == ref.ok.tolist() == ([True, False, True] if N > 1 else [True] * 3)
    good = fast.ok
    assert torch.allclose(fast.diag[good], ref.diag.detach()[good], **tol)
    assert torch.allclose(fast.sub[good], ref.sub.detach()[good], **tol)
    assert torch.allclose(fast.logdet()[good], ref.logdet().detach()[good], **tol)
    assert torch.isnan(fast.logdet()[~good]).all()
    g = torch.Generator().manual_seed(1)
    b = torch.randn(3, N, D, 2, generator=g, dtype=torch.float64).to(dtype)
    dense = A.to_dense().double()[good]
    x = fast.solve(b)
    # dense references one matrix at a time (a batched MKL LU nests OpenMP teams, which can hang
    # on a busy 2-core machine)
    ref_x = torch.stack([torch.linalg.solve(m, r.reshape(N * D, 2)) for m, r in zip(dense, b[good].double())])
    assert torch.allclose(x[good].double(), ref_x.reshape(-1, N, D, 2), **tol)
    assert torch.allclose(fast.solve(b[..., 0])[good], x[good, ..., 0], **tol)
    assert torch.allclose(fast.solve_lower(b)[good], ref.solve_lower(b).detach()[good], **tol)
    assert torch.allclose(fast.solve_upper(b)[good], ref.solve_upper(b).detach()[good], **tol)
    eps = torch.randn(3, 5, N, D, generator=g, dtype=torch.float64).to(dtype)
    assert torch.allclose(fast.sample(eps)[good], ref.sample(eps).detach()[good], **tol)
    Sd, Sl = fast.selected_inverse()
    S = torch.stack([torch.linalg.inv(m) for m in dense])
    for i in range(N):
        assert torch.allclose(Sd[good, i].double(), S[:, i * D:(i + 1) * D, i * D:(i + 1) * D], **tol)
    for i in range(N - 1):
        assert torch.allclose(Sl[good, i].double(), S[:, (i + 1) * D:(i + 2) * D, i * D:(i + 1) * D], **tol)
    assert Sl.shape == (3, N - 1, D, D)


def test_a_numba_failure_falls_back_to_the_torch_recursions_with_one_warning(monkeypatch):
    """If the compiled kernels cannot be loaded, the first use warns once and every later
    factorisation runs the torch recursions with the same numbers."""
    from torch_gvimp.linalg import fastcpu
    A = random_spd(2, 6, 3)
    expected = torch.linalg.cholesky(A.to_dense())

    def broken():
        raise RuntimeError("no LLVM here")
    monkeypatch.setattr(fastcpu, "_NUMBA", True)
    monkeypatch.setattr(fastcpu, "_ready", fastcpu.loader(fastcpu._warm, "CPU kernels", "the torch recursions"))
    monkeypatch.setattr(fastcpu, "warm_up", broken)
    with pytest.warns(RuntimeWarning, match="numba CPU kernels could not be loaded"):
        f = A.factor()
    from torch_gvimp.linalg import BlockCholesky
    assert isinstance(f, BlockCholesky) and f.linv is None          # the torch recursion ran
    assert not fastcpu.usable(A.diag)
    # its diagonal blocks are the dense Cholesky factor's
    for i in range(6):
        assert torch.allclose(f.diag[:, i], expected[:, 3 * i:3 * i + 3, 3 * i:3 * i + 3], atol=1e-12)
