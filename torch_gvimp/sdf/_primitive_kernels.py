"""Compiled CPU kernel (numba) for :class:`~torch_gvimp.sdf.primitives.PrimitiveSDF` (imported on first use).

The same formulas as the torch path, per point: local coordinates ``x = Rᵀ(p − t)``, the kind's
exact distance, the running minimum. A primitive whose bounding ball (radius ``ball``) is
farther than the best distance so far is skipped: ``‖p − t‖ − ball`` is a lower bound of its
signed distance, so skipping it never changes the minimum. NaN in → NaN out.
With ``want_grad`` the kernel also writes the gradient w.r.t. the point: the analytic gradient
of the minimising primitive's formula (outside, the unit vector from its closest surface point;
inside, the outward normal of the nearest face), rotated back to the world, ``∂/∂p = R ∂/∂x``.
Kind codes follow ``primitives._KINDS``: 0 box, 1 sphere, 2 cylinder, 3 capsule, 4 cone.
"""
import math

import torch
from numba import njit


@njit(cache=True, nogil=True)
def _eval3(pts, kind, rot, pos, par, ball, want_grad, out, grad):
    K = kind.shape[0]
    for m in range(pts.shape[0]):
        px, py, pz = pts[m, 0], pts[m, 1], pts[m, 2]
        if math.isnan(px) or math.isnan(py) or math.isnan(pz):
            out[m] = math.nan
            if want_grad:
                grad[m, 0] = grad[m, 1] = grad[m, 2] = math.nan
            continue
        best = math.inf
        bk = -1
        bgx = bgy = bgz = 0.0
        for k in range(K):
            dx, dy, dz = px - pos[k, 0], py - pos[k, 1], pz - pos[k, 2]
            if bk >= 0:
                reach = best + ball[k]
                if reach <= 0.0 or dx * dx + dy * dy + dz * dz >= reach * reach:
                    continue
            # x = Rᵀ d: the columns of R are the primitive's axes
            x = rot[k, 0, 0] * dx + rot[k, 1, 0] * dy + rot[k, 2, 0] * dz
            y = rot[k, 0, 1] * dx + rot[k, 1, 1] * dy + rot[k, 2, 1] * dz
            z = rot[k, 0, 2] * dx + rot[k, 1, 2] * dy + rot[k, 2, 2] * dz
            gx = gy = gz = 0.0                       # gradient in local coordinates
            c = kind[k]
            if c == 0:
                qx, qy, qz = abs(x) - par[k, 0], abs(y) - par[k, 1], abs(z) - par[k, 2]
                ox, oy, oz = max(qx, 0.0), max(qy, 0.0), max(qz, 0.0)
                n = math.sqrt(ox * ox + oy * oy + oz * oz)
                qmax = max(qx, max(qy, qz))
                v = n + min(qmax, 0.0)
                if want_grad:
                    if n > 0.0:
                        gx, gy, gz = ox / n, oy / n, oz / n
                    elif qx >= qy and qx >= qz:
                        gx = 1.0
                    elif qy >= qz:
                        gy = 1.0
                    else:
                        gz = 1.0
                    gx, gy, gz = math.copysign(gx, x), math.copysign(gy, y), math.copysign(gz, z)
            elif c == 1:
                n = math.sqrt(x * x + y * y + z * z)
                v = n - par[k, 0]
                if want_grad and n > 0.0:
                    gx, gy, gz = x / n, y / n, z / n
            elif c == 2:
                rho = math.sqrt(x * x + y * y)
                q0 = rho - par[k, 0]
                q1 = abs(z) - par[k, 1]
                o0, o1 = max(q0, 0.0), max(q1, 0.0)
                n = math.sqrt(o0 * o0 + o1 * o1)
                v = n + min(max(q0, q1), 0.0)
                if want_grad:
                    g_rho, g_z = 0.0, 0.0
                    if n > 0.0:
                        g_rho, g_z = o0 / n, o1 / n
                    elif q0 >= q1:
                        g_rho = 1.0
                    else:
                        g_z = 1.0
                    if rho > 0.0:
                        gx, gy = g_rho * x / rho, g_rho * y / rho
                    gz = math.copysign(g_z, z)
            elif c == 3:
                h = par[k, 1]
                zc = z - min(max(z, -h), h)
                n = math.sqrt(x * x + y * y + zc * zc)
                v = n - par[k, 0]
                if want_grad and n > 0.0:
                    gx, gy, gz = x / n, y / n, zc / n
            else:
                r, h = par[k, 0], par[k, 1]
                rho = math.sqrt(x * x + y * y)
                ex, ez = r, -2.0 * h
                wx, wz = rho, z - h
                t = min(max((wx * ex + wz * ez) / (ex * ex + ez * ez), 0.0), 1.0)
                sx, sz = wx - t * ex, wz - t * ez
                slant = sx * sx + sz * sz
                bx, bz = max(rho - r, 0.0), z + h
                base = bx * bx + bz * bz
                if base < slant:
                    sx, sz, slant = bx, bz, base
                v = math.sqrt(slant)
                sign = 1.0
                if z > -h and 2.0 * h * rho + r * (z - h) < 0.0:
                    sign = -1.0
                if want_grad and v > 0.0:
                    g_rho, gz = sign * sx / v, sign * sz / v
                    if rho > 0.0:
                        gx, gy = g_rho * x / rho, g_rho * y / rho
                v = sign * v
            if bk < 0 or v < best:
                best = v
                bk = k
                if want_grad:
                    # back to the world frame: ∂/∂p = R ∂/∂x
                    bgx = rot[k, 0, 0] * gx + rot[k, 0, 1] * gy + rot[k, 0, 2] * gz
                    bgy = rot[k, 1, 0] * gx + rot[k, 1, 1] * gy + rot[k, 1, 2] * gz
                    bgz = rot[k, 2, 0] * gx + rot[k, 2, 1] * gy + rot[k, 2, 2] * gz
        out[m] = best
        if want_grad:
            grad[m, 0], grad[m, 1], grad[m, 2] = bgx, bgy, bgz


@njit(cache=True, nogil=True)
def _eval2(pts, kind, rot, pos, par, ball, want_grad, out, grad):
    K = kind.shape[0]
    for m in range(pts.shape[0]):
        px, py = pts[m, 0], pts[m, 1]
        if math.isnan(px) or math.isnan(py):
            out[m] = math.nan
            if want_grad:
                grad[m, 0] = grad[m, 1] = math.nan
            continue
        best = math.inf
        bk = -1
        bgx = bgy = 0.0
        for k in range(K):
            dx, dy = px - pos[k, 0], py - pos[k, 1]
            if bk >= 0:
                reach = best + ball[k]
                if reach <= 0.0 or dx * dx + dy * dy >= reach * reach:
                    continue
            x = rot[k, 0, 0] * dx + rot[k, 1, 0] * dy
            y = rot[k, 0, 1] * dx + rot[k, 1, 1] * dy
            gx = gy = 0.0
            if kind[k] == 0:
                qx, qy = abs(x) - par[k, 0], abs(y) - par[k, 1]
                ox, oy = max(qx, 0.0), max(qy, 0.0)
                n = math.sqrt(ox * ox + oy * oy)
                v = n + min(max(qx, qy), 0.0)
                if want_grad:
                    if n > 0.0:
                        gx, gy = ox / n, oy / n
                    elif qx >= qy:
                        gx = 1.0
                    else:
                        gy = 1.0
                    gx, gy = math.copysign(gx, x), math.copysign(gy, y)
            else:
                n = math.sqrt(x * x + y * y)
                v = n - par[k, 0]
                if want_grad and n > 0.0:
                    gx, gy = x / n, y / n
            if bk < 0 or v < best:
                best = v
                bk = k
                if want_grad:
                    bgx = rot[k, 0, 0] * gx + rot[k, 0, 1] * gy
                    bgy = rot[k, 1, 0] * gx + rot[k, 1, 1] * gy
        out[m] = best
        if want_grad:
            grad[m, 0], grad[m, 1] = bgx, bgy


def evaluate(points: torch.Tensor, tables: dict, d: int, want_grad: bool = False):
    """Distances (M,) at points (M, d) (CPU, float32/float64) with the packed tables, and, with
    ``want_grad``, their gradient (M, d) w.r.t. the points (else None)."""
    pts = points.detach().contiguous()
    out = torch.empty(pts.shape[0], dtype=pts.dtype)
    grad = torch.empty((pts.shape[0] if want_grad else 0, d), dtype=pts.dtype)
    args = [tables[k].numpy() for k in ("kind", "rotation", "position", "params", "ball")]
    (_eval3 if d == 3 else _eval2)(pts.numpy(), *args, want_grad, out.numpy(), grad.numpy())
    return out, (grad if want_grad else None)


def warm_up() -> None:
    """Load (or compile and cache) the kernels for float32 and float64."""
    import numpy as np

    for dt in (np.float32, np.float64):
        for d, fn in ((3, _eval3), (2, _eval2)):
            for want in (False, True):
                fn(np.zeros((1, d), dt), np.zeros(1, np.int64), np.eye(d, dtype=dt)[None], np.zeros((1, d), dt),
                   np.ones((1, 3), dt), np.ones(1, dt), want, np.zeros(1, dt), np.zeros((1, d), dt))
