"""Exact bounds of a DEM's bilinear surface over quadrilaterals (the planning cells).

The DEM's surface is bilinear between its pixel centres: on each *dual cell* (the square between
four pixel centres) ``f = f00 + (f10 - f00) a + (f01 - f00) b + D a b``, ``D = f11 - f10 - f01 +
f00``. A bilinear function has no interior extremum (its only stationary point is a saddle), so
over a convex polygon its extremes lie on the boundary; along a segment it is a quadratic in the
segment's parameter. The extremes over a planning cell (a convex quadrilateral in the DEM's
pixel coordinates) are therefore among

* the quadrilateral's four corners,
* the points where its edges cross a pixel-centre line (where the dual cell changes),
* the stationary point of each edge piece's quadratic, when it lies inside the piece (only on
  an edge that is not parallel to the pixel axes: a reprojected cell), and
* the pixel centres inside the quadrilateral (corners of the pieces of dual cells it holds; the
  pixel-centre lines inside it are linear in their own parameter, so their extremes are at these
  points or on the edges).

Outside the raster the surface is clamped to the outer pixels (as a bilinear sample with
``mode="nearest"``). Dual cells with a nodata (NaN) corner have no surface: their points are
left out (the caller bounds the filled holes by the planning surface).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fm2plan._kernels.config import JIT


@njit(**JIT)
def _clamp(v: float, n: int) -> float:
    if v < 0.0:
        return 0.0
    if v > n - 1:
        return float(n - 1)
    return v


@njit(**JIT)
def _dual(n: int, v: float) -> int:
    """Index of the dual cell holding ``v`` (already clamped), its lower pixel centre."""
    k = int(math.floor(v))
    if k > n - 2:
        k = n - 2
    if k < 0:
        k = 0
    return k


@njit(**JIT)
def _corners(arr, r: int, c: int):
    return arr[r, c], arr[r, c + 1], arr[r + 1, c], arr[r + 1, c + 1]


@njit(**JIT)
def _value(arr, u: float, v: float) -> float:
    """The surface at pixel coordinates (u: column, v: row; centres at integers), clamped."""
    nr, nc = arr.shape
    u = _clamp(u, nc)
    v = _clamp(v, nr)
    if nr == 1 or nc == 1:
        return arr[int(round(v)), int(round(u))]
    c = _dual(nc, u)
    r = _dual(nr, v)
    a = u - c
    b = v - r
    f00, f10, f01, f11 = _corners(arr, r, c)
    return f00 + (f10 - f00) * a + (f01 - f00) * b + (f11 - f10 - f01 + f00) * a * b


@njit(**JIT)
def _crossings(ts, k: int, a0: float, a1: float, n: int) -> int:
    """Append to ``ts[k:]`` the parameters in (0, 1) where ``a0 + t * (a1 - a0)`` crosses a
    whole coordinate (a pixel-centre line) within [0, n - 1]; return the new count."""
    da = a1 - a0
    if da == 0.0:
        return k
    g = max(math.ceil(min(a0, a1)), 0.0)
    hi = min(math.floor(max(a0, a1)), n - 1.0)
    while g <= hi:
        t = (g - a0) / da
        if 0.0 < t < 1.0:
            ts[k] = t
            k += 1
        g += 1.0
    return k


@njit(**JIT)
def _edge(arr, u0: float, v0: float, u1: float, v1: float, lohi) -> None:
    """Fold the extremes of the surface along the segment (u0, v0)-(u1, v1) into ``lohi``."""
    nr, nc = arr.shape
    # parameters where the clamped coordinates cross a pixel-centre line
    ts = np.empty(2 * (int(abs(u1 - u0)) + int(abs(v1 - v0))) + 8)
    k = 0
    ts[k] = 0.0
    k += 1
    ts[k] = 1.0
    k += 1
    du = u1 - u0
    dv = v1 - v0
    k = _crossings(ts, k, u0, u1, nc)
    k = _crossings(ts, k, v0, v1, nr)
    ts = np.sort(ts[:k])
    for m in range(k):
        _fold(lohi, _value(arr, u0 + ts[m] * du, v0 + ts[m] * dv))
    if nr < 2 or nc < 2:
        return
    for m in range(k - 1):
        ta = ts[m]
        tb = ts[m + 1]
        if tb - ta <= 0.0:
            continue
        tm = 0.5 * (ta + tb)
        um = u0 + tm * du
        vm = v0 + tm * dv
        # clamped axes do not move inside the piece
        eu = du if 0.0 <= um <= nc - 1 else 0.0
        ev = dv if 0.0 <= vm <= nr - 1 else 0.0
        if eu == 0.0 or ev == 0.0:
            continue  # linear along the piece: its ends hold the extremes
        uc = _clamp(um, nc)
        vc = _clamp(vm, nr)
        c = _dual(nc, uc)
        r = _dual(nr, vc)
        f00, f10, f01, f11 = _corners(arr, r, c)
        d = f11 - f10 - f01 + f00
        c2 = d * eu * ev
        if c2 == 0.0:
            continue
        a0 = (u0 - c) + 0.0
        b0 = (v0 - r) + 0.0
        c1 = (f10 - f00) * eu + (f01 - f00) * ev + d * (a0 * ev + b0 * eu)
        t = -c1 / (2.0 * c2)
        if ta < t < tb:
            _fold(lohi, _value(arr, u0 + t * du, v0 + t * dv))


@njit(**JIT)
def _fold(lohi, f: float) -> None:
    if f == f:  # NaN (a nodata corner) is no surface
        if f < lohi[0]:
            lohi[0] = f
        if f > lohi[1]:
            lohi[1] = f


@njit(**JIT)
def _inside(qu, qv, u: float, v: float) -> bool:
    """Point (u, v) inside (or on) the convex quadrilateral (qu, qv), either orientation."""
    pos = False
    neg = False
    for e in range(4):
        a = (e + 1) % 4
        cr = (qu[a] - qu[e]) * (v - qv[e]) - (qv[a] - qv[e]) * (u - qu[e])
        if cr > 1e-12:
            pos = True
        elif cr < -1e-12:
            neg = True
    return not (pos and neg)


@njit(**JIT)
def quad_bounds(arr: np.ndarray, cu: np.ndarray, cv: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
    """Lowest and highest surface over every planning cell, written into ``lo`` / ``hi``.

    Parameters
    ----------
    arr : ndarray (rows, cols) float64
        The DEM, NaN at nodata.
    cu, cv : ndarray (nx + 1, ny + 1) float64
        Pixel coordinates (column, row; pixel centres at integers) of the planning cells'
        corners: cell ``(i, j)`` has corners ``[i, j]``, ``[i + 1, j]``, ``[i + 1, j + 1]``,
        ``[i, j + 1]``.
    lo, hi : ndarray (nx, ny) float64
        Output; NaN where no surface lies under the cell (nodata all over it).
    """
    nr, nc = arr.shape
    nx, ny = lo.shape
    qu = np.empty(4)
    qv = np.empty(4)
    lohi = np.empty(2)
    for i in range(nx):
        for j in range(ny):
            qu[0] = cu[i, j]
            qv[0] = cv[i, j]
            qu[1] = cu[i + 1, j]
            qv[1] = cv[i + 1, j]
            qu[2] = cu[i + 1, j + 1]
            qv[2] = cv[i + 1, j + 1]
            qu[3] = cu[i, j + 1]
            qv[3] = cv[i, j + 1]
            lohi[0] = np.inf
            lohi[1] = -np.inf
            for e in range(4):
                a = (e + 1) % 4
                _edge(arr, qu[e], qv[e], qu[a], qv[a], lohi)
            # pixel centres inside the cell
            c0 = max(int(math.ceil(min(qu[0], qu[1], qu[2], qu[3]))), 0)
            c1 = min(int(math.floor(max(qu[0], qu[1], qu[2], qu[3]))), nc - 1)
            r0 = max(int(math.ceil(min(qv[0], qv[1], qv[2], qv[3]))), 0)
            r1 = min(int(math.floor(max(qv[0], qv[1], qv[2], qv[3]))), nr - 1)
            for r in range(r0, r1 + 1):
                for c in range(c0, c1 + 1):
                    if _inside(qu, qv, float(c), float(r)):
                        _fold(lohi, arr[r, c])
            if lohi[0] <= lohi[1]:
                lo[i, j] = lohi[0]
                hi[i, j] = lohi[1]
            else:
                lo[i, j] = np.nan
                hi[i, j] = np.nan
