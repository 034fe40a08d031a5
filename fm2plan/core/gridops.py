"""Small numpy operations on gridded arrays shared by terrain and the geometry stages.

Arrays follow the ``[ix, iy]`` convention of :mod:`fm2plan.core.model`; positions are fractional cell
indices. This module imports numpy only.
"""

from __future__ import annotations

import numpy as np


def bilinear(a: np.ndarray, fi, fj, outside: float | None = None) -> np.ndarray:
    """Bilinear interpolation of a 2D array at fractional cell indices.

    Parameters
    ----------
    a : ndarray, shape (nx, ny)
    fi, fj : array_like, float
        Fractional indices along axes 0 and 1 (broadcastable).
    outside : float, optional
        Value beyond the outer cell edges (index < -0.5 or > n - 0.5). None clamps to the edge
        cells instead.

    Returns
    -------
    ndarray, float64, the broadcast shape of ``fi`` and ``fj``; NaN at non-finite positions.
    """
    nx, ny = a.shape
    fi, fj = np.broadcast_arrays(np.asarray(fi, float), np.asarray(fj, float))
    bad = ~(np.isfinite(fi) & np.isfinite(fj))
    ci = np.clip(np.where(bad, 0.0, fi), 0.0, nx - 1.0)
    cj = np.clip(np.where(bad, 0.0, fj), 0.0, ny - 1.0)
    i0 = np.minimum(np.floor(ci).astype(np.intp), max(nx - 2, 0))
    j0 = np.minimum(np.floor(cj).astype(np.intp), max(ny - 2, 0))
    i1 = np.minimum(i0 + 1, nx - 1)
    j1 = np.minimum(j0 + 1, ny - 1)
    u = ci - i0
    v = cj - j0
    val = (
        (1 - u) * (1 - v) * a[i0, j0] + u * (1 - v) * a[i1, j0] + (1 - u) * v * a[i0, j1] + u * v * a[i1, j1]
    )
    val = np.where(bad, np.nan, val)  # a NaN position has no height
    if outside is None:
        return val
    out_of = (fi < -0.5) | (fi > nx - 0.5) | (fj < -0.5) | (fj > ny - 0.5)
    return np.where(out_of, outside, val)


def march_to_edge(ind: np.ndarray, p_ij: np.ndarray, d_ij: np.ndarray, max_len: float) -> np.ndarray:
    """Distance along rays to where a bilinear indicator first drops below 0.5.

    Parameters
    ----------
    ind : ndarray, shape (nx, ny), float
        Indicator of a region (1 inside, 0 outside); 0 beyond the grid.
    p_ij, d_ij : ndarray, shape (m, 2), float
        Ray origins (fractional indices) and unit directions.
    max_len : float
        Longest ray, cells.

    Returns
    -------
    ndarray, shape (m,), float64
        Lengths in cells, >= 0; 0 where the origin itself is outside.

    Notes
    -----
    Steps of 1/4 cell find the first sample outside, then 40 bisections refine the crossing
    (a numba kernel, :mod:`fm2plan._kernels.gridops`, stopping each ray at its exit: the same
    bits as the array version, which samples every step of every ray).
    """
    from fm2plan._kernels.gridops import march

    h = 0.25
    n = len(np.arange(0.0, max_len + h, h))  # the samples k h, as many as before
    out = np.zeros(len(p_ij))
    march(
        np.ascontiguousarray(ind, dtype=np.float64),
        np.ascontiguousarray(p_ij, dtype=float),
        np.ascontiguousarray(d_ij, dtype=float),
        n,
        h,
        out,
    )
    return out


def footprint_max(h: np.ndarray, i0: int, i1: int, j0: int, j1: int) -> np.ndarray:
    """Highest bilinear ground over each cell's footprint, for the cells ``[i0:i1, j0:j1]``.

    Parameters
    ----------
    h : ndarray, shape (nx, ny), float
        Heights at cell centres, metres.
    i0, i1, j0, j1 : int
        The block of cells (half-open ranges, clipped to the grid by the caller).

    Returns
    -------
    ndarray, shape (i1 - i0, j1 - j0), float64, metres.

    Notes
    -----
    The bilinear surface is bilinear on each quarter of a cell's footprint (the square of side
    ``cell`` around its centre), so its maximum there is at a corner of the quarter: the cell
    centre, the four edge midpoints (means of two heights) or the four footprint corners (means
    of four). A point above this value is above :meth:`Terrain.height_at` anywhere in the
    footprint. The edge of the grid repeats the outer cells.
    """
    nx, ny = h.shape
    ii = np.clip(np.arange(i0 - 1, i1 + 1), 0, nx - 1)
    jj = np.clip(np.arange(j0 - 1, j1 + 1), 0, ny - 1)
    p = np.asarray(h, dtype=np.float64)[np.ix_(ii, jj)]  # padded by one cell
    c = p[1:-1, 1:-1]
    m = c.copy()
    a, b = p.shape

    def nb(di, dj):
        return p[1 + di : a - 1 + di, 1 + dj : b - 1 + dj]

    for di, dj in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        np.maximum(m, 0.5 * (c + nb(di, dj)), out=m)
    for di in (-1, 1):
        for dj in (-1, 1):
            np.maximum(m, 0.25 * (c + nb(di, 0) + nb(0, dj) + nb(di, dj)), out=m)
    return m


def nearest(f) -> np.ndarray:
    """Index of the nearest cell centre for fractional indices, halves rounded up.

    The one rounding rule of the project (``fm2``'s goal/start cells and the descent kernel use
    ``floor(f + 0.5)`` too), so that a point exactly half-way between two cells maps to the same
    cell everywhere. No clipping.
    """
    return np.floor(np.asarray(f, dtype=float) + 0.5).astype(np.intp)


def cone_lift(z, s, *, down: float, up: float) -> np.ndarray:
    """The lowest profile at or above ``z`` that descends at most ``down`` and climbs at most
    ``up`` per unit of ``s`` (a profile raised to its slope limits; nothing is lowered).

    Parameters
    ----------
    z : array_like, shape (n,), float
        Heights along a path (``-inf`` where free).
    s : array_like, shape (n,), float, non-decreasing
        Distance along the path.
    down, up : float, >= 0
        Largest descent and climb per unit of ``s``.

    Returns
    -------
    ndarray, shape (n,), float64: ``max_j z_j - down (s - s_j)`` over ``j`` before and
    ``- up (s_j - s)`` over ``j`` after, i.e. the upper envelope of cones of those slopes on the
    points (two running maxima).
    """
    z = np.asarray(z, dtype=np.float64)
    s = np.asarray(s, dtype=np.float64)
    fwd = np.maximum(np.maximum.accumulate(z + down * s) - down * s, z)
    # the maxima are exact, the shifts by ±slope·s round: never return below the input
    return np.maximum(np.maximum.accumulate((fwd - up * s)[::-1])[::-1] + up * s, fwd)
