"""The models :mod:`fm2plan.coverage.patterns.pos` compares its routes by: the expected time to
detection of a 2D route, on the zones' cells at their nearest lane (:func:`expected_detection_s`,
what orders the pieces' ways, a test hook) and on the whole probability the formation's sweep
reaches (:func:`swept_detection_s`, :func:`swept_eta`: what chooses the density cut).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from fm2plan.core.model import TRANSECT, Path2D

__all__ = [
    "expected_detection_m",
    "expected_detection_s",
    "lane_samples",
    "route_times",
    "swept_detection_s",
    "swept_eta",
    "swept_first",
]


def lane_samples(a: np.ndarray, b: np.ndarray, step: float) -> np.ndarray:
    """Points from ``a`` to ``b`` (both included), at most half ``step`` apart."""
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / (0.5 * step))) + 1)
    f = np.linspace(0.0, 1.0, n)[:, None]
    return a[None, :] + f * (b - a)[None, :]


def route_times(path: Path2D, start, path_timer) -> np.ndarray:
    """The time at each vertex of ``path`` from the start (its transit from ``start``
    included), seconds over the terrain with ``path_timer``, else metres."""
    xy = np.asarray(path.xy, float)
    if path_timer is None:
        t = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
        return t + (0.0 if start is None else float(np.linalg.norm(xy[0] - np.asarray(start, float))))
    t = np.asarray(path_timer.vertex_times(xy), float)
    if start is not None and np.linalg.norm(xy[0] - np.asarray(start, float)) >= 1.0:
        t = t + float(path_timer.seconds(np.array([np.asarray(start, float), xy[0]])))
    return t


def swept_detection_s(
    path: Path2D, prob: np.ndarray, grid, width_m: float, times: np.ndarray, horizon: float, first=None
) -> float:
    """Expected time to detection up to ``horizon``, over the whole probability ``prob`` (every
    cell of the grid, in the zones or not): a cell is found the first time the route passes
    within ``width_m / 2`` of its centre (the formation's whole sweep, definite range), a cell
    not found by the horizon counts the horizon (∫ (1 - POS(t)) dt to it). What
    :func:`pos_route` compares its cuts by: the independent evaluator's measure, where
    :func:`expected_detection_s` counts only the zones' cells, each at its nearest lane's pass
    (the swept margins beyond a zone, which the formation's outer UAVs sweep, do not count there).

    Parameters
    ----------
    path : Path2D
    prob : ndarray, shape (nx, ny), float64
    grid : Grid
    width_m : float, metres, > 0
    times : ndarray, shape (len(path.xy),)
        Time at each vertex (:func:`_route_times`).
    horizon : float
        Same unit as ``times``.
    first : ndarray, shape (nx, ny), optional
        :func:`swept_first` of the route, when already made.

    Returns
    -------
    float
        In the unit of ``times``; ``horizon`` when ``prob`` holds nothing.
    """
    p = np.asarray(prob, float)
    total = float(p[p > 0].sum())
    if not total > 0:
        return float(horizon)
    m = p > 0
    if first is None:
        first = swept_first(path, grid, width_m, times, within=m)
    return float((p[m] * np.minimum(first[m], horizon)).sum() / total)


def swept_eta(
    path: Path2D,
    prob: np.ndarray,
    grid,
    width_m: float,
    times: np.ndarray,
    shares=(0.25, 0.5, 0.75),
    first=None,
):
    """The model's POS over the definite-range limit at ``shares`` of the route's own duration:
    POS as :func:`swept_detection_s` finds it, the limit the probability of the densest cells
    of the area the route sweeps by then (``width_m`` × its length so far)."""
    p = np.asarray(prob, float)
    m = p > 0
    total = float(p[m].sum())
    if not total > 0:
        return [1.0 for _ in shares]
    if first is None:
        first = swept_first(path, grid, width_m, times, within=m)
    first = first[m]
    w = p[m] / total
    dense = np.cumsum(np.sort(w)[::-1])
    xy = np.asarray(path.xy, float)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    out = []
    for q in shares:
        t = times[0] + q * (times[-1] - times[0])
        found = float(w[first <= t].sum())
        area = float(width_m) * float(np.interp(t, times, s))
        k = int(min(len(dense), max(1, round(area / grid.cell_area))))
        out.append(found / max(float(dense[k - 1]), 1e-12))
    return out


def swept_first(path: Path2D, grid, width_m: float, times: np.ndarray, within=None) -> np.ndarray:
    """Per cell, the first time the route passes within ``width_m / 2`` of its centre (inf if
    never; only the cells ``within``, when given):
    :func:`fm2plan.coverage.detection.detection_time` on the route and its vertex times."""
    from fm2plan.coverage.detection import detection_time

    first = detection_time(
        np.asarray(times, float), np.asarray(path.xy, float), float(width_m), grid, within=within
    )
    return np.asarray(first, float)


def expected_detection_m(path: Path2D, prob: np.ndarray, grid, start_xy=None) -> float:
    """Distance flown until detection, expected over the zones' probability (what the order
    minimises; a test hook): each zone cell is found when the transect nearest to it (its lane)
    is flown half-way. Metres, the probability normalised over the cells the lanes reach."""
    xy = np.asarray(path.xy, float)
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    s0 = np.concatenate([[0.0], np.cumsum(seg)])
    lanes = np.flatnonzero(path.kind[:-1] == TRANSECT)
    if start_xy is not None:
        s0 = s0 + float(np.linalg.norm(xy[0] - np.asarray(start_xy, float)))
    mids, at = [], []
    for i in lanes:
        mids.append(lane_samples(xy[i], xy[i + 1], grid.cell))
        at.append(np.full(len(mids[-1]), s0[i] + 0.5 * seg[i]))
    tree = cKDTree(np.vstack(mids))
    when = np.concatenate(at)
    ii, jj = np.nonzero(prob > 0)
    X, Y = grid.ij_to_xy(ii, jj)
    _, k = tree.query(np.column_stack([X, Y]))
    p = prob[ii, jj]
    return float((p * when[k]).sum() / p.sum())


def expected_detection_s(path: Path2D, prob: np.ndarray, grid, start_xy=None, path_timer=None) -> float:
    """Flight time until detection, expected over the probability of the cells ``prob`` > 0 (what
    :func:`pos_route` compares its cuts by): each cell is found when the formation passes the
    point of a transect nearest to it, the time along a transect interpolated between its ends'.
    Seconds over the terrain with ``path_timer`` (the transit from ``start_xy`` included), else
    metres.

    Parameters
    ----------
    path : Path2D
    prob : ndarray, shape (nx, ny), float64
    grid : Grid
    start_xy : array_like, shape (2,), metres, optional
    path_timer : object with ``vertex_times(xy)`` and ``seconds(xy)``, optional

    Returns
    -------
    float
        Seconds (metres without ``path_timer``); inf if the path has no transect or ``prob`` no mass.
    """
    xy = np.asarray(path.xy, float)
    lanes = np.flatnonzero(path.kind[:-1] == TRANSECT)
    ii, jj = np.nonzero(prob > 0)
    if len(lanes) == 0 or len(ii) == 0:
        return float("inf")
    if path_timer is None:
        t = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
        t0 = 0.0 if start_xy is None else float(np.linalg.norm(xy[0] - np.asarray(start_xy, float)))
    else:
        t = np.asarray(path_timer.vertex_times(xy), float)
        t0 = 0.0
        if start_xy is not None and np.linalg.norm(xy[0] - np.asarray(start_xy, float)) >= 1.0:
            t0 = float(path_timer.seconds(np.array([np.asarray(start_xy, float), xy[0]])))
    pts, at = [], []
    for i in lanes:
        q = lane_samples(xy[i], xy[i + 1], grid.cell)
        f = np.linspace(0.0, 1.0, len(q))
        pts.append(q)
        at.append(t0 + t[i] + f * (t[i + 1] - t[i]))
    X, Y = grid.ij_to_xy(ii, jj)
    _, k = cKDTree(np.vstack(pts)).query(np.column_stack([X, Y]))
    p = prob[ii, jj]
    return float((p * np.concatenate(at)[k]).sum() / p.sum())


# ---------------------------------------------------------------------------------- lanes
