"""Polyline simplification: Douglas–Peucker with a terrain clearance check for the flight plans
(:func:`fm2plan.io.flightplans.thin_waypoints`) and best-first Ramer–Douglas–Peucker under a
point budget for the viewer's drawn tracks (:func:`fm2plan.io.thinning.thin_track`).

Both replaced numpy versions whose choices (the vertex farthest from a chord, the order of the
chords split) these kernels keep bit for bit: every distance is computed with the operations,
in the order and with the fused multiply-adds, that numpy and its OpenBLAS perform on x86-64 for
the expressions the numpy versions used (``u @ v`` of two 3-vectors: ``fma(u2, v2, fma(u1, v1,
u0 v0))``; ``(k, 3) @ (3,)``: ``fma(q2, s2, fma(q0, s0, q1 s1))``; ``einsum("ij,ij->i")`` over 3
columns: ``(r0² + r2²) + r1²``; ``norm(axis=1)``: ``sqrt((r0² + r1²) + r2²)``; ``norm`` of a
2-vector: ``sqrt(fma(v1, v1, v0 v0))``). Points are ``(n, 3)`` (2D paths get a zero third column,
which changes none of these values). Nothing is validated or allocated here.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from fm2plan._kernels.config import JIT
from fm2plan._kernels.gridops import bilinear1


@intrinsic
def _fma(typingctx, a, b, c):
    """``a * b + c`` rounded once (LLVM ``llvm.fma.f64``)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.DoubleType(), [ir.DoubleType()] * 3)
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.fma.f64")
        return builder.call(fn, args)

    return sig, codegen


@njit(**JIT)
def _vdot(u0, u1, u2, v0, v1, v2):
    """``u @ v`` of two 3-vectors (BLAS ddot)."""
    return _fma(u2, v2, _fma(u1, v1, u0 * v0))


@njit(**JIT)
def _rowdot(q0, q1, q2, s0, s1, s2):
    """One row of ``(k, 3) @ (3,)`` (BLAS dgemv)."""
    return _fma(q2, s2, _fma(q0, s0, q1 * s1))


# ---------------------------------------------------------------------------------------------
# flight plans: Douglas–Peucker, legs checked against the terrain


@njit(**JIT)
def _bilinear(a, fi, fj):
    """:func:`fm2plan.core.gridops.bilinear` at one position, clamped at the edge."""
    if not (math.isfinite(fi) and math.isfinite(fj)):
        return np.nan
    return bilinear1(a, fi, fj)


@njit(**JIT)
def _nan_min(a, b):
    """``np.minimum`` of two floats (NaN wins)."""
    if math.isnan(a) or math.isnan(b):
        return np.nan
    return a if a <= b else b


@njit(**JIT)
def _nan_max(a, b):
    """``np.maximum`` of two floats (NaN wins)."""
    if math.isnan(a) or math.isnan(b):
        return np.nan
    return a if a >= b else b


@njit(**JIT)
def _clear(p, i, j, floor, step, top, height, x0, y0, cell, flat, flat_h, bounded, h_lo, h_hi):
    """Whether the straight leg from vertex ``i`` to ``j`` stays at least ``floor`` over the
    highest and at most ``top`` over the lowest the surface can be, sampled at ``ceil(horizontal
    length / step)`` equal steps (the numpy version's ``linspace`` and :meth:`Terrain.bounds_at`).
    """
    nx, ny = height.shape
    a0, a1, a2 = p[i, 0], p[i, 1], p[i, 2]
    e0 = p[j, 0] - a0
    e1 = p[j, 1] - a1
    e2 = p[j, 2] - a2
    n = max(int(math.ceil(math.sqrt(_fma(e1, e1, e0 * e0)) / step)), 1)
    ds = 1.0 / n
    lo_ok = floor - 1e-6
    hi_ok = top + 1e-6
    for k in range(n + 1):
        s = k * ds if k < n else 1.0
        qx = a0 + s * e0
        qy = a1 + s * e1
        qz = a2 + s * e2
        fi = (qx - x0) / cell
        fj = (qy - y0) / cell
        if flat:
            h = flat_h if math.isfinite(fi) and math.isfinite(fj) else np.nan
        else:
            h = _bilinear(height, fi, fj)
        lo = h
        hi = h
        if bounded:
            ii = min(max(int(math.floor(fi + 0.5)), 0), nx - 1)
            jj = min(max(int(math.floor(fj + 0.5)), 0), ny - 1)
            lo = _nan_min(h, h_lo[ii, jj])
            hi = _nan_max(h, h_hi[ii, jj])
        if not (qz - hi >= lo_ok):
            return False
        if not (qz - lo <= hi_ok):
            return False
    return True


@njit(**JIT)
def douglas_peucker(
    p,
    tol,
    check,
    agl,
    min_agl,
    ceiling,
    step,
    height,
    x0,
    y0,
    cell,
    flat,
    flat_h,
    bounded,
    h_lo,
    h_hi,
    keep,
    stack,
):
    """Mark in ``keep`` (n,) bool the vertices Douglas–Peucker keeps at tolerance ``tol``.

    A chord ``i``–``j`` is accepted when every vertex between is within ``tol`` of the segment
    and, with ``check``, the leg is clear (:func:`_clear`) between ``min(min_agl, lowest agl of
    its vertices)`` over the surface and ``max(ceiling, highest agl)``; else it is split at its
    farthest vertex (at its middle when they all lie on it). ``stack`` (n, 2) int64 is scratch.
    """
    n = p.shape[0]
    keep[:] = False
    keep[0] = True
    keep[n - 1] = True
    stack[0, 0] = 0
    stack[0, 1] = n - 1
    top = 1
    while top > 0:
        top -= 1
        i = stack[top, 0]
        j = stack[top, 1]
        if j <= i + 1:
            continue
        a0, a1, a2 = p[i, 0], p[i, 1], p[i, 2]
        d0 = p[j, 0] - a0
        d1 = p[j, 1] - a1
        d2 = p[j, 2] - a2
        dd = _vdot(d0, d1, d2, d0, d1, d2)
        far = -1.0
        k = 0
        for m in range(i + 1, j):
            e0 = p[m, 0] - a0
            e1 = p[m, 1] - a1
            e2 = p[m, 2] - a2
            if dd == 0.0:
                dist = math.sqrt((e0 * e0 + e1 * e1) + e2 * e2)
            else:
                t = min(max(_rowdot(e0, e1, e2, d0, d1, d2) / dd, 0.0), 1.0)
                r0 = e0 - t * d0
                r1 = e1 - t * d1
                r2 = e2 - t * d2
                dist = math.sqrt((r0 * r0 + r1 * r1) + r2 * r2)
            if m == i + 1 or dist > far:
                far = dist
                k = m - i - 1
        ok = far <= tol
        if ok and check:
            lo = agl[i]
            hi = agl[i]
            for m in range(i + 1, j + 1):
                lo = _nan_min(lo, agl[m])
                hi = _nan_max(hi, agl[m])
            floor = lo if lo < min_agl else min_agl  # Python's min(min_agl, lo)
            roof = hi if hi > ceiling else ceiling  # max(ceiling, hi)
            ok = _clear(p, i, j, floor, step, roof, height, x0, y0, cell, flat, flat_h, bounded, h_lo, h_hi)
            if not ok and far == 0.0:
                k = (j - i) // 2 - 1
        if ok:
            continue
        m = i + 1 + k
        keep[m] = True
        stack[top, 0] = i
        stack[top, 1] = m
        stack[top + 1, 0] = m
        stack[top + 1, 1] = j
        top += 2


# ---------------------------------------------------------------------------------------------
# viewer: best-first under a budget


@njit(**JIT)
def _less(hk, ha, hb, hm, x, y):
    """Entry ``x`` before entry ``y``: the tuples ``(key, a, b, m)`` in Python's order."""
    if hk[x] != hk[y]:
        return hk[x] < hk[y]
    if ha[x] != ha[y]:
        return ha[x] < ha[y]
    if hb[x] != hb[y]:
        return hb[x] < hb[y]
    return hm[x] < hm[y]


@njit(**JIT)
def _swap(hk, ha, hb, hm, x, y):
    hk[x], hk[y] = hk[y], hk[x]
    ha[x], ha[y] = ha[y], ha[x]
    hb[x], hb[y] = hb[y], hb[x]
    hm[x], hm[y] = hm[y], hm[x]


@njit(**JIT)
def _push(hk, ha, hb, hm, size, key, a, b, m):
    x = size
    hk[x] = key
    ha[x] = a
    hb[x] = b
    hm[x] = m
    while x > 0:
        up = (x - 1) // 2
        if not _less(hk, ha, hb, hm, x, up):
            break
        _swap(hk, ha, hb, hm, x, up)
        x = up
    return size + 1


@njit(**JIT)
def _pop(hk, ha, hb, hm, size):
    """Remove the first entry (moved to slot ``size - 1``); returns the new size."""
    size -= 1
    _swap(hk, ha, hb, hm, 0, size)
    x = 0
    while True:
        c = 2 * x + 1
        if c >= size:
            break
        if c + 1 < size and _less(hk, ha, hb, hm, c + 1, c):
            c += 1
        if not _less(hk, ha, hb, hm, c, x):
            break
        _swap(hk, ha, hb, hm, x, c)
        x = c
    return size


@njit(**JIT)
def _split(p, a, b, tol2, max_gap, hk, ha, hb, hm, size):
    """Queue chord ``a``–``b`` at its farthest vertex (key ``-d²``) when that is beyond the
    tolerance, else at its middle (key 0) when it spans more than ``max_gap`` rows."""
    if b - a < 2:
        return size
    a0, a1, a2 = p[a, 0], p[a, 1], p[a, 2]
    s0 = p[b, 0] - a0
    s1 = p[b, 1] - a1
    s2 = p[b, 2] - a2
    L2 = _vdot(s0, s1, s2, s0, s1, s2)
    far = -1.0
    at = 0
    for m in range(a + 1, b):
        q0 = p[m, 0] - a0
        q1 = p[m, 1] - a1
        q2 = p[m, 2] - a2
        if L2 > 0:
            t = min(max(_rowdot(q0, q1, q2, s0, s1, s2) / L2, 0.0), 1.0)
            q0 = q0 - t * s0
            q1 = q1 - t * s1
            q2 = q2 - t * s2
        d2 = (q0 * q0 + q2 * q2) + q1 * q1
        if m == a + 1 or d2 > far:
            far = d2
            at = m
    if far > tol2:
        return _push(hk, ha, hb, hm, size, -far, a, b, at)
    if b - a > max_gap:
        return _push(hk, ha, hb, hm, size, 0.0, a, b, (a + b) // 2)
    return size


@njit(**JIT)
def best_first(p, max_points, tol2, max_gap, keep, hk, ha, hb, hm):
    """Mark in ``keep`` (n,) bool the vertices kept, the chord whose farthest vertex deviates
    most split first, until ``max_points`` are kept or no chord deviates beyond ``tol2`` (squared)
    nor spans more than ``max_gap`` rows. The heap (``hk`` float64, ``ha``, ``hb``, ``hm`` int64,
    at least ``2 max_points + 1`` long) is scratch. Returns the first queued key after the loop
    (``-d²`` of the largest deviation left, 0 or 1.0 when none is left)."""
    n = p.shape[0]
    keep[:] = False
    keep[0] = True
    keep[n - 1] = True
    kept = 2
    size = _split(p, 0, n - 1, tol2, max_gap, hk, ha, hb, hm, 0)
    while size > 0 and kept < max_points:
        size = _pop(hk, ha, hb, hm, size)
        a, b, m = ha[size], hb[size], hm[size]
        keep[m] = True
        kept += 1
        size = _split(p, a, m, tol2, max_gap, hk, ha, hb, hm, size)
        size = _split(p, m, b, tol2, max_gap, hk, ha, hb, hm, size)
    return hk[0] if size > 0 else 1.0
