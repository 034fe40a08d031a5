"""Ray marching on a bilinear indicator (:func:`fm2plan.core.gridops.march_to_edge`'s kernel).

The bilinear value is computed with exactly the operations, in the same order, of
:func:`fm2plan.core.gridops.bilinear` (clamped indices, then ``(1-u)(1-v) a00 + u(1-v) a10 +
(1-u) v a01 + u v a11``), so the kernel gives the same bits as the array version.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fm2plan._kernels.config import JIT


@njit(**JIT)
def _value(a, fi, fj, outside):
    nx, ny = a.shape
    if not (np.isfinite(fi) and np.isfinite(fj)):
        return np.nan
    if fi < -0.5 or fi > nx - 0.5 or fj < -0.5 or fj > ny - 0.5:
        return outside
    return bilinear1(a, fi, fj)


@njit(**JIT)
def bilinear1(a, fi: float, fj: float) -> float:
    """:func:`fm2plan.core.gridops.bilinear` at one finite position, clamped at the edge cells."""
    nx, ny = a.shape
    ci = min(max(fi, 0.0), nx - 1.0)
    cj = min(max(fj, 0.0), ny - 1.0)
    i0 = min(int(np.floor(ci)), max(nx - 2, 0))
    j0 = min(int(np.floor(cj)), max(ny - 2, 0))
    i1 = min(i0 + 1, nx - 1)
    j1 = min(j0 + 1, ny - 1)
    u = ci - i0
    v = cj - j0
    return (
        (1 - u) * (1 - v) * a[i0, j0] + u * (1 - v) * a[i1, j0] + (1 - u) * v * a[i0, j1] + u * v * a[i1, j1]
    )


@njit(**JIT)
def march(ind, p, d, n_steps, h, out):
    """For each ray: the first of ``n_steps`` samples ``k h`` (the last counted outside) where
    the indicator is < 0.5, then 40 bisections; 0 where the origin is outside."""
    m = p.shape[0]
    for r in range(m):
        px = p[r, 0]
        py = p[r, 1]
        dx = d[r, 0]
        dy = d[r, 1]
        first = n_steps - 1
        for k in range(n_steps - 1):
            t = k * h
            if not (_value(ind, px + t * dx, py + t * dy, 0.0) >= 0.5):
                first = k
                break
        if first == 0:
            out[r] = 0.0
            continue
        lo = (first - 1) * h
        hi = first * h
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            if _value(ind, px + mid * dx, py + mid * dy, 0.0) >= 0.5:
                lo = mid
            else:
                hi = mid
        out[r] = lo


@njit(**JIT)
def dilate_ellipsoids(tube, centre, rr, lo, org, h, ni, nk, rz):
    """Set the voxels of ``tube`` (a region starting at voxel ``lo``) whose centres lie in the
    ellipsoid of semi-axes ``(rr[p], rr[p], rz)`` around ``centre[p]`` (the same arithmetic as
    the array version in :func:`fm2plan.flight.smooth.tube.tube_and_free`)."""
    sx, sy, sz = tube.shape
    rz2 = rz * rz
    for p in range(centre.shape[0]):
        cx = centre[p, 0]
        cy = centre[p, 1]
        cz = centre[p, 2]
        r2 = rr[p] ** 2
        vx = int(np.floor((cx - org[0]) / h[0] + 0.5))
        vy = int(np.floor((cy - org[1]) / h[1] + 0.5))
        vz = int(np.floor((cz - org[2]) / h[2] + 0.5))
        for a in range(-ni, ni + 1):
            i = vx + a
            ti = i - lo[0]
            if ti < 0 or ti >= sx:
                continue
            dx = i * h[0] + org[0] - cx
            for b in range(-ni, ni + 1):
                j = vy + b
                tj = j - lo[1]
                if tj < 0 or tj >= sy:
                    continue
                dy = j * h[1] + org[1] - cy
                qxy = (dx**2 + dy**2) / r2
                for c in range(-nk, nk + 1):
                    k = vz + c
                    tk = k - lo[2]
                    if tk < 0 or tk >= sz:
                        continue
                    dz = k * h[2] + org[2] - cz
                    if qxy + dz**2 / rz2 <= 1.0:
                        tube[ti, tj, tk] = True
