"""Benchmark the SDF layer on the SPEC §5 ``wam_desk`` scene and print a markdown table.

Times ``SDFGrid.from_boxes`` and ``SDFGrid.from_mesh`` (the same boxes as trimesh boxes) on the
full 300³ grid of 0.01 m cells with origin (−1.5, −1.5, −1.5), reports how far the mesh-built grid
is from the exact box grid, and measures lookup throughput (points/s) for random 3-D points in
float32 and float64 (plus CUDA when available), for the plain lookup and ``value_and_grad``.
Build times show the process CPU time next to the wall time: on a shared machine a CPU time far
below threads × wall means the run was starved and the wall time is not the method's.

    python scripts/bench_sdf.py            # full resolution
    python scripts/bench_sdf.py --n 150    # quicker, 0.02 m cells over the same box
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import torch
import trimesh

from torch_gvimp.sdf import SDFGrid

# SPEC §5 wam_desk: desk top, four legs, three shelf walls, four shelf boards (centre / full size, m)
CENTERS = [
    (0.19, 0.69, -0.21),
    (-0.46, 0.44, -0.61), (0.84, 0.44, -0.61), (-0.46, 0.94, -0.61), (0.84, 0.94, -0.61),
    (0.99, 0.39, -0.06), (0.99, -0.61, -0.06), (0.49, 0.39, -0.06),
    (0.99, -0.11, 0.89), (0.99, -0.11, 0.39), (0.99, -0.11, -0.11), (0.99, -0.11, -0.61),
]
SIZES = (
    [(1.40, 0.60, 0.05)] + [(0.10, 0.10, 0.80)] * 4 + [(0.60, 0.05, 1.90)] * 2 + [(0.40, 0.05, 1.90)]
    + [(0.60, 1.00, 0.05)] * 4
)


def timed(fn, repeat=1):
    """Best wall time over ``repeat`` calls, the process CPU time of that call, and its result."""
    best, cpu, out = float("inf"), 0.0, None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        wall = time.perf_counter() - t0
        if wall < best:
            best, cpu = wall, time.process_time() - c0
    return best, cpu, out


def lookup_rate(grid, n_points, dtype, device, grad, repeat):
    gen = torch.Generator().manual_seed(0)
    lo, hi = grid.bounds
    pts = (lo + (hi - lo) * torch.rand(n_points, 3, generator=gen, dtype=torch.float64)).to(dtype=dtype, device=device)
    fn = (lambda: grid.value_and_grad(pts)) if grad else (lambda: grid(pts))
    sync = torch.cuda.synchronize if device.type == "cuda" else (lambda: None)
    fn()  # warm-up: casts and caches the grid for this dtype/device
    sync()

    def run():
        out = fn()
        sync()
        return out

    seconds, _, _ = timed(run, repeat)
    return n_points / seconds


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=300, help="nodes per axis (cell = 3 m / n)")
    parser.add_argument("--points", type=int, default=1_000_000, help="points per lookup batch")
    parser.add_argument("--repeat", type=int, default=5, help="lookup repetitions (best is reported)")
    args = parser.parse_args()

    n = args.n
    h = 3.0 / n
    origin, shape = (-1.5, -1.5, -1.5), (n, n, n)
    rows = []

    t_boxes, c_boxes, boxes = timed(lambda: SDFGrid.from_boxes(CENTERS, SIZES, origin, shape, h))
    rows.append(
        (f"from_boxes, {len(CENTERS)} boxes, {n}³ nodes of {h * 100:.2g} cm", f"{t_boxes:.2f} s (CPU {c_boxes:.2f} s)")
    )

    meshes = [
        trimesh.creation.box(extents=s, transform=trimesh.transformations.translation_matrix(c))
        for c, s in zip(CENTERS, SIZES)
    ]
    t_mesh, c_mesh, mesh = timed(lambda: SDFGrid.from_mesh(meshes, origin, shape, h))
    rows.append(
        (f"from_mesh, same boxes as {len(meshes)} trimesh boxes, {n}³", f"{t_mesh:.2f} s (CPU {c_mesh:.2f} s)")
    )
    diff = (mesh.values - boxes.values).abs()
    near = boxes.values.abs() <= 0.15  # within the WAM's ε = 0.15 m of a surface
    rows.append(
        (
            "from_mesh − from_boxes at the nodes (cells): max / max within 0.15 m / mean",
            f"{diff.max().item() / h:.3f} / {diff[near].max().item() / h:.3f} / {diff.mean().item() / h:.5f}",
        )
    )
    off_surface = boxes.values.abs() > 1e-9  # nodes on a face have no meaningful sign
    wrong = ((mesh.values < 0) != (boxes.values < 0)) & off_surface
    rows.append(
        ("from_mesh nodes off the surface with the wrong sign", f"{int(wrong.sum())} of {int(off_surface.sum())}")
    )

    devices = [torch.device("cpu")] + ([torch.device("cuda")] if torch.cuda.is_available() else [])
    for device in devices:
        for dtype in (torch.float32, torch.float64):
            grid = boxes.to(dtype=dtype, device=device)
            for grad in (False, True):
                rate = lookup_rate(grid, args.points, dtype, device, grad, args.repeat)
                what = "value_and_grad" if grad else "lookup"
                label = f"{what}, {args.points:.0e} points, {str(dtype).replace('torch.', '')}, {device.type}"
                rows.append((label, f"{rate / 1e6:.1f} M points/s"))

    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} CPU threads ({os.cpu_count()} cores, "
        f"load average {os.getloadavg()[0]:.1f} at the end), "
        f"{platform.processor() or platform.machine()}"
        + (f", {torch.cuda.get_device_name()}" if torch.cuda.is_available() else "")
    )
    print()
    print("| measurement | result |")
    print("|---|---|")
    for what, result in rows:
        print(f"| {what} | {result} |")


if __name__ == "__main__":
    main()
