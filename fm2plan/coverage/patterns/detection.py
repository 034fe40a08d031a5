"""The model :func:`fm2plan.coverage.patterns.pos.pos_route` chooses its density cut by: the
expected time to detection of a 2D route on the whole probability the formation's sweep reaches
(:func:`swept_detection_s`) and its POS over the definite-range limit early on (:func:`swept_eta`),
from each cell's first pass (:func:`swept_first`) on the route's vertex times (:func:`route_times`);
of cuts as good on the expectation, the one whose η at the marks best meets their goals
(:func:`nearest_goals`).
"""

from __future__ import annotations

import numpy as np

from fm2plan.core.geometry import arc_length
from fm2plan.core.model import Path2D

__all__ = [
    "ETA_GOALS",
    "ETA_MARKS",
    "GOAL_GAIN",
    "NEAR_SHARE",
    "goal_ratio",
    "nearest_goals",
    "route_times",
    "swept_detection_s",
    "swept_eta",
    "swept_first",
]

ETA_MARKS = (0.25, 0.5, 0.75)  # the shares of a route's duration its POS over the limit is read at
ETA_GOALS = (0.6, 0.8, 0.8)  # what a search should reach there (issue 24's goals, `make bench`)
NEAR_SHARE = 0.01  # routes whose expectation is within this share of the one taken are as good on it
GOAL_GAIN = 0.01  # of those, one whose goal_ratio is higher by more than this is taken instead


def goal_ratio(etas) -> float:
    """How well POS over the definite-range limit at :data:`ETA_MARKS` of a route's duration
    (``etas``) meets :data:`ETA_GOALS`: the worst of their ratios (1: every goal just met)."""
    return float(min(v / g for v, g in zip(etas, ETA_GOALS)))


def nearest_goals(best: int, expected, marks, eligible) -> int:
    """Of the routes ``eligible`` (indices) whose expected detection (``expected``) is within
    :data:`NEAR_SHARE` of route ``best``'s, the one whose modelled η at :data:`ETA_MARKS`
    (``marks``, one list per route, :func:`swept_eta`) best meets :data:`ETA_GOALS`
    (:func:`goal_ratio`; of equals the first), when it does by more than :data:`GOAL_GAIN`;
    else ``best``. The expectation weighs the whole curve, a coordinator reads it at the marks."""
    ok = [k for k in eligible if expected[k] <= (1.0 + NEAR_SHARE) * expected[best]]
    if not ok:
        return best
    meets = {k: goal_ratio(marks[k]) for k in [*ok, best]}
    pick = max(ok, key=lambda k: (meets[k], -k))
    return pick if meets[pick] > meets[best] + GOAL_GAIN else best


def route_times(path: Path2D, start, path_timer) -> np.ndarray:
    """The time at each vertex of ``path`` from the start (its transit from ``start``
    included), seconds over the terrain with ``path_timer``, else metres."""
    xy = np.asarray(path.xy, float)
    if path_timer is None:
        return arc_length(xy) + (
            0.0 if start is None else float(np.linalg.norm(xy[0] - np.asarray(start, float)))
        )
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
    not found by the horizon counts the horizon (∫ (1 - POS(t)) dt to it): the independent
    evaluator's measure, the swept margins beyond a zone (which the formation's outer UAVs sweep)
    counted as its cells are.

    Parameters
    ----------
    path : Path2D
    prob : ndarray, shape (nx, ny), float64
    grid : Grid
    width_m : float, metres, > 0
    times : ndarray, shape (len(path.xy),)
        Time at each vertex (:func:`route_times`).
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
    m = p > 0
    total = float(p[m].sum())
    if not total > 0:
        return float(horizon)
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
    start=None,
):
    """The model's POS over the definite-range limit at ``shares`` of the route's own duration:
    POS as :func:`swept_detection_s` finds it, the limit the probability of the densest cells
    of the area the route sweeps by then (``width_m`` × its length so far). With ``start`` the
    clock and the length run from it, as the independent evaluator's do from take-off: the
    transit to the route's first vertex (``times[0]`` long, :func:`route_times`) is effort whose
    sweep the model does not count."""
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
    s = arc_length(xy)
    t0 = float(times[0])  # the transit from ``start``, 0 without one
    lead = 0.0 if start is None else float(np.linalg.norm(xy[0] - np.asarray(start, float)))
    out = []
    for q in shares:
        t = q * float(times[-1])
        found = float(w[first <= t].sum())
        flown = lead * t / t0 if t < t0 else lead + float(np.interp(t, times, s))
        area = float(width_m) * flown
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
