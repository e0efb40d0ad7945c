"""The WAM N = 25 rows of scripts/bench.py, 7 repeats each (median and p90), for one checkout;
run it for two checkouts in the same hour to compare them (the before/after table of the README).

    PYTHONPATH=/path/to/checkout python scripts/bench_checkouts.py /path/to/checkout

WAM on wam_desk, float32, 30 iterations (20 at T = 10), the sparse grid of level 2 and the
spherical rule; on checkouts whose Problem has ``self_collision`` both with it off and on.
"""
import inspect
import sys
import time

import numpy as np

root = sys.argv[1] if len(sys.argv) > 1 else "."
sys.path.insert(0, root + "/scripts")
sys.path.insert(0, root)

import bench as B  # noqa: E402  (that checkout's scripts/bench.py)
import torch_gvimp as tg  # noqa: E402
from torch_gvimp.linalg import fastcpu as lf  # noqa: E402
from torch_gvimp.sdf import fastcpu as sf  # noqa: E402


def rows(self_collision):
    """(rule name, median s, p90 s) for both rules; self_collision None: the checkout has none."""
    orig = tg.Problem.__init__
    if self_collision is not None:
        def init(self, *a, **k):
            k.setdefault("self_collision", self_collision)
            orig(self, *a, **k)
        tg.Problem.__init__ = init
    try:
        p = B.wam_problem(25)
        out = []
        for rule in (tg.SparseGrid(level=2), tg.SphericalCubature()):
            pl = B.planner(rule)
            pl.solve(p)                                  # warm
            ts = []
            for _ in range(7):
                t = time.perf_counter()
                pl.solve(p)
                ts.append(time.perf_counter() - t)
            out.append((type(rule).__name__, float(np.median(ts)), float(np.percentile(ts, 90))))
        return out
    finally:
        tg.Problem.__init__ = orig


def main():
    lf.warm_up()
    sf.warm_up()
    has_self = "self_collision" in inspect.signature(tg.Problem).parameters
    for label, mode in ((("self off", False), ("self on", True)) if has_self else (("-", None),)):
        for name, med, p90 in rows(mode):
            print(f"{label:9s} {name:18s} median {med:.3f} s  p90 {p90:.3f} s")


if __name__ == "__main__":
    main()
