"""Thread budget for small solves.

A plan is a long chain of small tensor operations; on a CPU, intra-op parallelism of a
4×4 Cholesky costs more than it saves, and when the cores are shared with other processes
OpenMP's thread hand-offs can make such ops a thousand times slower (measured here: 8 ms instead
of 4 µs for a 4×4 ``cholesky_ex`` with 2 threads on a loaded 2-core machine). Solvers therefore run
small problems single-threaded and restore the caller's setting afterwards.
"""
from __future__ import annotations

import contextlib

import torch

__all__ = ["thread_budget", "SMALL_WORK"]

#: Work (batch × taps × quadrature nodes × spheres) below which a CPU solve runs on one thread.
SMALL_WORK = 2_000_000


@contextlib.contextmanager
def thread_budget(num_threads, work: int, device):
    """Run the block with ``num_threads`` torch threads (None: 1 for CPU work below SMALL_WORK,
    else unchanged); the previous setting is restored on exit."""
    if num_threads is None:
        num_threads = 1 if (torch.device(device).type == "cpu" and work < SMALL_WORK) else 0
    if not num_threads:
        yield
        return
    old = torch.get_num_threads()
    torch.set_num_threads(int(num_threads))
    try:
        yield
    finally:
        torch.set_num_threads(old)
