"""Slow, obviously-correct references for the tests (as stumpy's ``tests/naive.py``).

Plain Python and numpy: no numba, no fm2plan code. Keep the functions general, other test files
import them.
"""

from __future__ import annotations

import heapq
import itertools

import numpy as np


def _spacing(spacing, ndim):
    h = np.asarray(spacing, dtype=float).reshape(-1)
    return np.repeat(h, ndim) if h.size == 1 else h


def _source_list(sources, shape):
    sources = np.asarray(sources)
    if sources.dtype == bool:
        return [tuple(int(v) for v in c) for c in np.argwhere(sources)]
    return [tuple(int(v) for v in c) for c in sources.reshape(-1, len(shape))]


def neighbour_offsets(ndim: int, connectivity: int) -> list[tuple[int, ...]]:
    """Offsets of the face neighbours (connectivity 4 in 2D, 6 in 3D) or of all the cells of
    the 3^ndim block (8 in 2D, 26 in 3D)."""
    full = [o for o in itertools.product((-1, 0, 1), repeat=ndim) if any(o)]
    face = [o for o in full if sum(abs(v) for v in o) == 1]
    if connectivity == 2 * ndim:
        return face
    if connectivity == 3**ndim - 1:
        return full
    raise ValueError(f"connectivity must be {2 * ndim} or {3**ndim - 1} in {ndim}D")


def dijkstra_grid(speed, sources, spacing=1.0, connectivity=4, mask=None):
    """Shortest travel time on the grid graph (Dijkstra with :mod:`heapq`).

    Parameters
    ----------
    speed : ndarray, shape (n0, n1) or (n0, n1, n2), float
        Speed per cell, 0 = obstacle (never entered).
    sources : ndarray, bool of ``speed.shape`` or int (k, ndim)
        Cells with time 0.
    spacing : float or sequence of float
        Cell size per axis.
    connectivity : int
        4 or 8 in 2D, 6 or 26 in 3D.
    mask : ndarray of bool, optional
        Cells that may be entered.

    Returns
    -------
    ndarray, float64
        Travel time; an edge from cell ``m`` to cell ``n`` at offset ``o`` costs
        ``|o * spacing| / speed[n]`` (the slowness of the cell entered, the convention of the
        Fast Marching update). ``inf`` where not reachable.
    """
    speed = np.asarray(speed, dtype=float)
    shape = speed.shape
    h = _spacing(spacing, speed.ndim)
    ok = speed > 0
    if mask is not None:
        ok &= np.asarray(mask, dtype=bool)
    offsets = neighbour_offsets(speed.ndim, connectivity)
    lengths = [float(np.sqrt(np.sum((np.asarray(o) * h) ** 2))) for o in offsets]
    T = np.full(shape, np.inf)
    heap = []
    for s in _source_list(sources, shape):
        T[s] = 0.0
        heap.append((0.0, s))
    heapq.heapify(heap)
    done = np.zeros(shape, dtype=bool)
    while heap:
        t, c = heapq.heappop(heap)
        if done[c]:
            continue
        done[c] = True
        for o, length in zip(offsets, lengths):
            n = tuple(ci + oi for ci, oi in zip(c, o))
            if any(v < 0 or v >= s for v, s in zip(n, shape)) or not ok[n] or done[n]:
                continue
            tn = t + length / speed[n]
            if tn < T[n]:
                T[n] = tn
                heapq.heappush(heap, (tn, n))
    return T


def euclidean_distance(shape, points, spacing=1.0):
    """Exact distance from each cell centre to the nearest of ``points`` (brute force).

    Parameters
    ----------
    shape : tuple of int
        Grid shape.
    points : ndarray, bool of ``shape`` or (k, ndim) cell indices (may be fractional)
        The points.
    spacing : float or sequence of float
        Cell size per axis.

    Returns
    -------
    ndarray, float64, ``shape``
    """
    h = _spacing(spacing, len(shape))
    points = np.asarray(points)
    if points.dtype == bool:
        points = np.argwhere(points)
    points = np.asarray(points, dtype=float).reshape(-1, len(shape))
    grid = np.indices(shape, dtype=float)
    best = np.full(shape, np.inf)
    for p in points:
        d2 = sum(((grid[a] - p[a]) * h[a]) ** 2 for a in range(len(shape)))
        np.minimum(best, np.sqrt(d2), out=best)
    return best


def march_to_edge(ind: np.ndarray, p_ij: np.ndarray, d_ij: np.ndarray, max_len: float) -> np.ndarray:
    """The array version of :func:`fm2plan.core.gridops.march_to_edge` (the tests' reference)."""
    from fm2plan.core.gridops import bilinear

    h = 0.25
    ts = np.arange(0.0, max_len + h, h)
    out = np.zeros(len(p_ij))
    for a in range(0, len(p_ij), 256):
        p = p_ij[a : a + 256]
        d = d_ij[a : a + 256]
        inside = (
            bilinear(ind, p[:, None, 0] + ts * d[:, None, 0], p[:, None, 1] + ts * d[:, None, 1], 0.0) >= 0.5
        )
        inside[:, -1] = False
        first_out = np.argmax(~inside, axis=1)
        lo = ts[np.maximum(first_out - 1, 0)]
        hi = ts[first_out]
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            ok = bilinear(ind, p[:, 0] + mid * d[:, 0], p[:, 1] + mid * d[:, 1], 0.0) >= 0.5
            lo = np.where(ok, mid, lo)
            hi = np.where(ok, hi, mid)
        out[a : a + 256] = np.where(first_out == 0, 0.0, lo)
    return out
