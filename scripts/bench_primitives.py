"""Time PrimitiveSDF against an SDFGrid lookup on a planner-sized batch of sphere centres.

The batch is 4 seeds × 14 nodes × 25 states × 60 spheres = 84,000 points (as in a WAM/Panda plan)
around a table scene of ~20 primitives (boxes, cylinders, capsules, spheres, a cone). Both fields
are timed in the same process, in float32 and float64, without autograd (the GVI quadrature
path) and with a backward pass (the GPMP2 path). Run from the repository root: PYTHONPATH=. python scripts/bench_primitives.py
"""
import math
import time

import torch

from torch_gvimp.sdf import primitives as prims
from torch_gvimp.sdf.primitives import Box, Capsule, Cone, Cylinder, PrimitiveSDF, Sphere, rotation_from_rpy


def table_scene():
    prims = [Box(size=(1.2, 0.8, 0.04), position=(0.6, 0.0, 0.4))]
    for sx in (0.05, 1.15):
        for sy in (-0.35, 0.35):
            prims.append(Box(size=(0.04, 0.04, 0.4), position=(sx, sy, 0.2)))
    g = torch.Generator().manual_seed(0)
    for i in range(8):
        x, y = (torch.rand(2, generator=g) * torch.tensor([1.0, 0.6]) + torch.tensor([0.1, -0.3])).tolist()
        prims.append(Cylinder(radius=0.03 + 0.01 * (i % 3), length=0.12, position=(x, y, 0.48)))
    for i in range(4):
        R = rotation_from_rpy([0.3 * i, 0.2, 0.5 * i])
        prims.append(Box(size=(0.08, 0.05, 0.1), position=(0.2 + 0.25 * i, 0.2, 0.47), rotation=R))
    prims.append(Capsule(radius=0.03, length=0.4, position=(0.3, -0.3, 0.7), rotation=rotation_from_rpy([0, math.pi / 2, 0])))
    prims.append(Sphere(radius=0.05, position=(0.9, -0.2, 0.47)))
    prims.append(Cone(radius=0.05, height=0.1, position=(0.7, 0.1, 0.47)))
    return PrimitiveSDF(prims)


def timeit(fn, reps=20):
    fn()
    best = math.inf
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best * 1e3


def main():
    import argparse
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1, help="torch threads (the planner uses 1 for small CPU problems)")
    torch.set_num_threads(parser.parse_args().threads)
    sdf = table_scene()
    lo, hi = sdf.bounds
    lo, hi = lo - 0.5, hi + 0.5
    h = float((hi - lo).max()) / 119
    shape = [int(math.ceil(float(hi[a] - lo[a]) / h)) + 1 for a in range(3)]
    t0 = time.perf_counter()
    grid = sdf.to_grid(lo, shape, h)
    t_grid = time.perf_counter() - t0
    g = torch.Generator().manual_seed(1)
    pts = lo + (hi - lo) * torch.rand(4 * 14 * 25, 60, 3, generator=g, dtype=torch.float64)
    print(f"{len(sdf)} primitives ({sdf!r}); {pts.shape[0] * pts.shape[1]:,} points; threads {torch.get_num_threads()}")
    print(f"to_grid {shape} ({math.prod(shape):,} nodes): {t_grid * 1e3:.0f} ms")
    for dt in (torch.float32, torch.float64):
        p = pts.to(dt)
        gd = grid.to(dtype=dt)
        t_p = timeit(lambda: sdf(p))
        t_g = timeit(lambda: gd(p))
        q = p.clone().requires_grad_(True)
        t_pb = timeit(lambda: sdf(q).sum().backward(), reps=5)
        t_gb = timeit(lambda: gd(q).sum().backward(), reps=5)
        print(f"{str(dt):14s} values: primitives {t_p:7.2f} ms, grid {t_g:7.2f} ms | "
              f"value+backward: primitives {t_pb:7.2f} ms, grid {t_gb:7.2f} ms")
        # the torch path alone (what a GPU runs), on this CPU
        kernel = prims._kernel_usable
        prims._kernel_usable = lambda points: False
        try:
            t_t = timeit(lambda: sdf(p), reps=5)
            t_tb = timeit(lambda: sdf(q).sum().backward(), reps=3)
        finally:
            prims._kernel_usable = kernel
        print(f"{'':14s} torch path: values {t_t:7.2f} ms, value+backward {t_tb:7.2f} ms")


if __name__ == "__main__":
    main()
