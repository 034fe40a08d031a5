"""Polyline geometry in the planning frame: arc length, points at an arc length, resampling, ring area.

Small helpers every layer uses on ``(n, 2)`` or ``(n, 3)`` float arrays of metric coordinates.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "arc_length",
    "as_points",
    "in_frame",
    "path_length",
    "points_at",
    "resample",
    "ring_signed_area",
    "row_norms",
    "true_runs",
]


def as_points(xyz, name: str = "xyz") -> np.ndarray:
    p = np.asarray(xyz, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"{name} must have shape (n, 2) or (n, 3), got {p.shape}")
    return p


def row_norms(d: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(d, axis=1)`` of an (n, k) array, bit for bit (``sqrt`` of the squares
    summed left to right, as ``add.reduce`` over a short axis does), without its (n, k)
    temporaries."""
    out = d[:, 0] * d[:, 0]
    for k in range(1, d.shape[1]):
        out += d[:, k] * d[:, k]
    return np.sqrt(out, out=out)


def path_length(xyz) -> float:
    """Length of a polyline.

    Parameters
    ----------
    xyz : array_like, shape (n, 2) or (n, 3), float, metres

    Returns
    -------
    float, metres (0 for fewer than two points).
    """
    p = as_points(xyz)
    if len(p) < 2:
        return 0.0
    return float(row_norms(np.diff(p, axis=0)).sum())


def arc_length(xyz) -> np.ndarray:
    """Cumulative arc length at every vertex of a polyline.

    Parameters
    ----------
    xyz : array_like, shape (n, d), float, metres

    Returns
    -------
    ndarray, shape (n,), float64, metres, starting at 0.
    """
    p = np.asarray(xyz, dtype=np.float64)
    if len(p) == 0:
        return np.zeros(0)
    if p.ndim != 2 or p.shape[1] == 0:
        return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    return np.concatenate([[0.0], np.cumsum(row_norms(np.diff(p, axis=0)))])


def points_at(xyz, s_query, s=None) -> np.ndarray:
    """Points at given arc lengths along a polyline (linear between vertices, clamped at the ends).

    Parameters
    ----------
    xyz : array_like, shape (n, d), float, metres
    s_query : array_like, shape (m,), metres
    s : array_like, shape (n,), optional
        The polyline's :func:`arc_length` when already known.

    Returns
    -------
    ndarray, shape (m, d), float64.
    """
    p = np.asarray(xyz, dtype=np.float64)
    s = arc_length(p) if s is None else np.asarray(s, dtype=np.float64)
    q = np.asarray(s_query, dtype=np.float64)
    return np.stack([np.interp(q, s, p[:, k]) for k in range(p.shape[1])], axis=1)


def ring_signed_area(ring) -> float:
    """Shoelace signed area of a closed or open ring, from its first two coordinates.

    Parameters
    ----------
    ring : array_like, shape (n, >= 2), float, metres (or degrees)

    Returns
    -------
    float, > 0 when counter-clockwise; 0 for fewer than three points.
    """
    r = np.asarray(ring, dtype=np.float64)
    if r.ndim != 2 or len(r) < 3:
        return 0.0
    x, y = r[:, 0], r[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def resample(xyz, step_m: float) -> np.ndarray:
    """Points at equal arc-length spacing along a polyline (both ends kept).

    Parameters
    ----------
    xyz : array_like, shape (n, d), float, metres
    step_m : float
        Target spacing, metres; the actual spacing is ``length / ceil(length / step_m)``.

    Returns
    -------
    ndarray, shape (m, d), float64. Repeated points are dropped first.
    """
    p = as_points(xyz)
    if step_m <= 0:
        raise ValueError("step_m must be > 0")
    seg = row_norms(np.diff(p, axis=0)) if len(p) else np.zeros(0)
    moved = seg > 0
    keep = np.concatenate([[True], moved])
    p = p[keep]
    if len(p) < 2:
        return p.copy()
    # the kept points' chords are the segments that move (a repeated point's next chord starts
    # at the same coordinates): their arc length is arc_length(p)'s, bit for bit
    s = np.concatenate([[0.0], np.cumsum(seg[moved])])
    n = max(int(math.ceil(s[-1] / step_m - 1e-9)), 1)
    return points_at(p, np.linspace(0.0, s[-1], n + 1), s)


def in_frame(xy: np.ndarray, head: np.ndarray, back, right, scale=1.0) -> tuple[np.ndarray, np.ndarray]:
    """Where a point ``back`` behind and ``right`` of each point of ``xy`` (n, 2) lies, the frame
    heading along the unit vectors ``head`` (n, 2) and the offset scaled by ``scale`` (a number
    or (n,)): ``(x, y)``, metres, each (n,). A formation's slots in its leader's frame."""
    hx, hy = head[:, 0], head[:, 1]
    return xy[:, 0] + scale * (-back * hx + right * hy), xy[:, 1] + scale * (-back * hy - right * hx)


def true_runs(mask) -> list[tuple[int, int]]:
    """The runs of True in a 1D ``mask``: ``(a, b)`` each, the run ``mask[a:b]``, in order."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], np.asarray(mask, bool).astype(np.int8), [0]])))
    return [(int(a), int(b)) for a, b in zip(edges[0::2], edges[1::2])]
