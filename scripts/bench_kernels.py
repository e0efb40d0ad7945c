"""The compiled CPU kernels of the sphere model against their torch paths, at the planner's sizes.

For the shipped Panda (or ``--robot``), float32, one thread, prints the median milliseconds of

* ``sphere centres``: ``URDFRobot.sphere_centers`` (compiled FK kernel / torch's fused FK),
* ``centres and Jacobian``: ``factors.sphere_centers_jacobian`` (one compiled pass / forward-mode
  autograd over a joint-fold batch),
* ``pair distances and Jacobian``: ``SelfCollisionFactor._distance_jacobian`` (compiled loops over
  the pairs / the ±1 GEMM),

at 92 states (a MAP step of 4 seeds, 23 interior states), 350 (one GVI evaluation of one seed: 14
nodes × 25 states) and 1400 (four seeds). The torch path is what runs when the kernels are
switched off (``TORCH_GVIMP_NO_NUMBA=1``), under an autograd graph, or on another device.

    python scripts/bench_kernels.py [--robot panda] [--repeats 30]
"""
from __future__ import annotations

import argparse
import statistics
import time
import warnings

import torch


def _median_ms(fn, repeats: int) -> float:
    for _ in range(3):
        fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robot", default="panda", help="a shipped 3-D arm (default panda)")
    ap.add_argument("--repeats", type=int, default=30, help="timed calls per row (default 30)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    import torch_gvimp as tg
    from torch_gvimp.factors import SelfCollisionFactor, sphere_centers_jacobian
    from torch_gvimp.factors import self_collision as scm
    from torch_gvimp.robots import self_pairs
    from torch_gvimp.robots import urdf as U
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = tg.robots.load(args.robot)
    if not U._fk_kernel_usable(torch.zeros(1, robot.dof)):
        raise SystemExit("the compiled kernels are not available here (numba missing or TORCH_GVIMP_NO_NUMBA set): "
                         "install numba and unset TORCH_GVIMP_NO_NUMBA to compare them")
    f = SelfCollisionFactor(robot, self_pairs.pairs_for(robot), epsilon=0.03, sigma_self=2e-4)
    lo, hi = robot.joint_limits
    gen = torch.Generator().manual_seed(0)
    print(f"{args.robot}: {robot.num_spheres} spheres, {f.pairs.shape[0]} checked pairs, float32, 1 thread, "
          f"median of {args.repeats} calls\n")
    print("| case | states | compiled ms | torch ms | torch / compiled |")
    print("|---|---|---|---|---|")
    for M in (92, 350, 1400):
        q = (lo + (hi - lo) * torch.rand(M, robot.dof, generator=gen, dtype=torch.float64)).float()
        c, J = sphere_centers_jacobian(robot, q)
        cases = [("sphere centres", lambda: robot.sphere_centers(q)),
                 ("centres and Jacobian", lambda: sphere_centers_jacobian(robot, q)),
                 ("pair distances and Jacobian", lambda: f._distance_jacobian(c, J))]
        for name, fn in cases:
            fast = _median_ms(fn, args.repeats)
            orig_fk, orig_pairs = U._fk_kernel_usable, scm._kernel_usable
            U._fk_kernel_usable, scm._kernel_usable = (lambda *a: False), (lambda *a: False)
            try:
                slow = _median_ms(fn, args.repeats)
            finally:
                U._fk_kernel_usable, scm._kernel_usable = orig_fk, orig_pairs
            print(f"| {name} | {M} | {fast:.3f} | {slow:.3f} | {slow / fast:.1f} × |")


if __name__ == "__main__":
    main()
