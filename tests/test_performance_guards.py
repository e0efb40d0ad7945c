"""What the speed work could break: chunked quadrature, factorisation choice, GPU = CPU."""
import pytest
import torch

import torch_gvimp as tg
from torch_gvimp.gvi.evaluate import evaluate


@pytest.fixture(scope="module")
def scene():
    return tg.scenes.load("multi_obstacle_entropy2")


def test_chunked_quadrature_equals_unchunked(scene):
    p = scene.make_problem(0, warn_collisions=False)
    mean = p.straight_line(2)
    mean[1] += 0.3
    prec = tg.BlockTridiag.identity(2, p.n_states, p.state_dim, 20.0, dtype=torch.float64)
    rule = tg.GaussHermite(6)
    whole = evaluate(p, mean, prec, 10.0, rule)
    chunked = evaluate(p, mean, prec, 10.0, rule, chunk_nodes=50)      # ~1 segment per chunk
    for k in whole.costs:
        assert torch.allclose(whole.costs[k], chunked.costs[k], rtol=1e-13, atol=1e-13)
    for a, b in zip(whole.moments, chunked.moments):
        assert torch.allclose(a.e_xixi, b.e_xixi, rtol=1e-13, atol=1e-13)
    r1 = scene.make_planner(iterations=4, low_temp_iterations=2).solve(p)
    r2 = scene.make_planner(iterations=4, low_temp_iterations=2, chunk_nodes=50).solve(p)
    assert torch.allclose(r1.mean, r2.mean, rtol=1e-9, atol=1e-9)      # summation order only


def test_sequential_and_cyclic_factorisations_give_the_same_plan(scene, monkeypatch):
    p = scene.make_problem(2, warn_collisions=False, n_states=30)
    planner = scene.make_planner(iterations=5, low_temp_iterations=3)
    import torch_gvimp.linalg.blocktridiag as bt
    import torch_gvimp.linalg.cyclic as cyclic
    monkeypatch.setattr(bt.fastcpu, "_NUMBA", False)       # the torch paths, where "auto" picks by size
    calls = []
    real = cyclic.cyclic_reduction
    monkeypatch.setattr(cyclic, "cyclic_reduction", lambda *a: calls.append(1) or real(*a))
    monkeypatch.setattr(bt, "CYCLIC_MIN_BLOCKS", 10_000)
    seq = planner.solve(p)
    assert not calls                                          # sequential block Cholesky only
    monkeypatch.setattr(bt, "CYCLIC_MIN_BLOCKS", 2)
    cyc = planner.solve(p)
    assert calls                                              # the cyclic reduction did run
    assert torch.allclose(seq.mean, cyc.mean, rtol=1e-9, atol=1e-9)
    assert torch.allclose(seq.marginal_covariances, cyc.marginal_covariances, rtol=1e-8, atol=1e-10)


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_gpu_plan_equals_cpu_plan_in_float32(scene):
    planner = scene.make_planner(iterations=6, low_temp_iterations=3)
    cpu = planner.solve(scene.make_problem(1, dtype=torch.float32))
    gpu = planner.solve(scene.make_problem(1, dtype=torch.float32, device="cuda"))
    assert gpu.mean.is_cuda
    assert torch.allclose(gpu.mean.cpu(), cpu.mean, rtol=1e-3, atol=1e-3)
