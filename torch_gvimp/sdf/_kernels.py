"""The numba kernels behind :mod:`torch_gvimp.sdf.fastcpu` (imported on first use)."""
import math

from numba import njit


@njit(cache=True, nogil=True)
def _lookup3(flat, n0, n1, n2, o0, o1, o2, inv_h, pts, out):
    s0, s1 = n1 * n2, n2
    for m in range(pts.shape[0]):
        u0 = (pts[m, 0] - o0) * inv_h
        u1 = (pts[m, 1] - o1) * inv_h
        u2 = (pts[m, 2] - o2) * inv_h
        if math.isnan(u0) or math.isnan(u1) or math.isnan(u2):
            out[m] = math.nan
            continue
        u0 = min(max(u0, 0.0), n0 - 1.0)
        u1 = min(max(u1, 0.0), n1 - 1.0)
        u2 = min(max(u2, 0.0), n2 - 1.0)
        i0 = min(int(math.floor(u0)), n0 - 2)
        i1 = min(int(math.floor(u1)), n1 - 2)
        i2 = min(int(math.floor(u2)), n2 - 2)
        t0, t1, t2 = u0 - i0, u1 - i1, u2 - i2
        b = i0 * s0 + i1 * s1 + i2
        c000, c001 = flat[b], flat[b + 1]
        c010, c011 = flat[b + s1], flat[b + s1 + 1]
        c100, c101 = flat[b + s0], flat[b + s0 + 1]
        c110, c111 = flat[b + s0 + s1], flat[b + s0 + s1 + 1]
        # the torch path's cascade: axis 0 first, then 1, then 2
        a00 = c000 + t0 * (c100 - c000)
        a01 = c001 + t0 * (c101 - c001)
        a10 = c010 + t0 * (c110 - c010)
        a11 = c011 + t0 * (c111 - c011)
        b0 = a00 + t1 * (a10 - a00)
        b1 = a01 + t1 * (a11 - a01)
        out[m] = b0 + t2 * (b1 - b0)


@njit(cache=True, nogil=True)
def _lookup2(flat, n0, n1, o0, o1, inv_h, pts, out):
    for m in range(pts.shape[0]):
        u0 = (pts[m, 0] - o0) * inv_h
        u1 = (pts[m, 1] - o1) * inv_h
        if math.isnan(u0) or math.isnan(u1):
            out[m] = math.nan
            continue
        u0 = min(max(u0, 0.0), n0 - 1.0)
        u1 = min(max(u1, 0.0), n1 - 1.0)
        i0 = min(int(math.floor(u0)), n0 - 2)
        i1 = min(int(math.floor(u1)), n1 - 2)
        t0, t1 = u0 - i0, u1 - i1
        b = i0 * n1 + i1
        c00, c01 = flat[b], flat[b + 1]
        c10, c11 = flat[b + n1], flat[b + n1 + 1]
        a0 = c00 + t0 * (c10 - c00)
        a1 = c01 + t0 * (c11 - c01)
        out[m] = a0 + t1 * (a1 - a0)
