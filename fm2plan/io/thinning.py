"""Thinning a long track to draw it: the vertices to keep so that the drawn line stays within a
tolerance of every sample (Ramer–Douglas–Peucker, best first).

The viewer page (:mod:`fm2plan.io.viewer`) draws each UAV's track from at most
:data:`TRACK_POINTS` vertices; the PNG figures (:mod:`fm2plan.io.plots`) keep the vertices a
quarter pixel or more off their chords. Both call :func:`thin_track`; the work is a numba kernel
(:func:`fm2plan._kernels.simplify.best_first`).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["TRACK_POINTS", "thin_track", "thin_with_deviation"]

TRACK_POINTS = 3000  # vertices of one UAV's track in the viewer's 3D view and map, at most


def thin_track(xyz, *, max_points: int = TRACK_POINTS, tolerance_m: float = 1.0) -> np.ndarray:
    """Indices of the vertices kept to draw a long track.

    Parameters
    ----------
    xyz : array_like, shape (n, 3), float, metres
    max_points : int
        At most this many vertices are kept.
    tolerance_m : float
        No chord is split for a deviation below this, metres.

    Returns
    -------
    ndarray, shape (m,), intp, increasing, with the first and last index.

    Notes
    -----
    Ramer–Douglas–Peucker in 3D, best first (Douglas and Peucker 1973): the chord whose farthest
    vertex deviates most is split first, so that the budget, when it runs out, leaves the
    smallest deviations; it stops when every dropped vertex is within ``tolerance_m`` of its
    chord. Then chords spanning more than four times the budget's share of rows are halved
    (while the budget lasts), so that hovering on a long straight lane still finds times along
    it.
    """
    return thin_with_deviation(xyz, max_points, tolerance_m)[0]


def thin_with_deviation(xyz, max_points: int, tolerance_m: float) -> tuple[np.ndarray, float]:
    """:func:`thin_track`'s indices and the largest deviation of a dropped vertex from its
    chord, metres (what the viewer prints as the tracks' drawing accuracy)."""
    from fm2plan._kernels.simplify import best_first

    p = np.asarray(xyz, dtype=np.float64)
    n = len(p)
    if n <= max_points:
        return np.arange(n), 0.0
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"xyz must have shape (n, 3), got {p.shape}")
    q = np.zeros((n, 3))
    q[:, : p.shape[1]] = p  # a 2D track: z = 0 changes no distance
    max_gap = max(2, (4 * n) // max_points)
    keep = np.zeros(n, dtype=bool)
    size = 2 * max_points + 4
    key = best_first(
        q,
        int(max_points),
        float(tolerance_m) ** 2,
        max_gap,
        keep,
        np.zeros(size),
        np.zeros(size, np.int64),
        np.zeros(size, np.int64),
        np.zeros(size, np.int64),
    )
    worst = math.sqrt(-key) if key < 0 else float(tolerance_m)
    return np.flatnonzero(keep).astype(np.intp), worst
