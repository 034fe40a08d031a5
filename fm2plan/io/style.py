"""What the PNG figures (:mod:`fm2plan.io.plots`) and the viewer page (:mod:`fm2plan.io.viewer`)
draw alike: the UAVs' colours and the decimation of a long time series (:func:`minmax`, the
page's), and its summary per time bin (:func:`binned`, the figures' median and range bands).

Both the figures and the page colour UAV ``k`` with ``COLORS[k % len(COLORS)]``, so a crew sees
the same colour for a UAV on paper and on screen.
"""

from __future__ import annotations

import numpy as np

__all__ = ["COLORS", "binned", "minmax"]

COLORS = ("#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf")


def minmax(t: np.ndarray, y: np.ndarray, bins: int = 1500) -> tuple[np.ndarray, np.ndarray]:
    """A long series decimated for a line plot: each bin's minimum then maximum, in time order.

    Extremes survive (a spike or a close pass is still drawn) while a plot of a 200,000-sample
    track draws about ``2 * bins`` points.
    """
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    n = len(t)
    if n <= 2 * bins:
        return t, y
    edges = np.linspace(0, n, bins + 1).astype(int)
    lo = np.minimum.reduceat(y, edges[:-1])
    hi = np.maximum.reduceat(y, edges[:-1])
    tt = t[(edges[:-1] + edges[1:]) // 2]
    return np.repeat(tt, 2), np.column_stack([lo, hi]).ravel()


def binned(t, y, bins: int = 400) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A long series summarised per time bin: each bin's middle time, minimum, median and
    maximum (what a band plot of a five-hour series draws instead of a solid band of lines).

    Parameters
    ----------
    t : array_like, shape (n,), seconds, increasing
    y : array_like, shape (n,)
        A value that holds from its sample to the next (a segment's speed, a rate): a bin
        without a sample (a UAV on the ground between sorties is sampled at the ends of its
        wait only) gets the last value before it.
    bins : int
        Equal time bins over ``t[0]..t[-1]``.

    Returns
    -------
    tc, lo, med, hi : ndarray, shape (bins,), float64 (shape (n,) and the samples themselves when
    ``n <= 1``)
    """
    t = np.asarray(t, dtype=np.float64).ravel()
    y = np.asarray(y, dtype=np.float64).ravel()
    n = len(t)
    if n <= 1 or not t[-1] > t[0]:
        return t, y, y, y
    edges = np.linspace(t[0], t[-1], bins + 1)
    b = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, bins - 1)
    ys = y[np.lexsort((y, b))]  # by bin, then by value: each bin's values sorted, in place
    count = np.bincount(b, minlength=bins)
    first = np.cumsum(count) - count
    full = count > 0
    lo, med, hi = np.empty(bins), np.empty(bins), np.empty(bins)
    f, c = first[full], count[full]
    lo[full], hi[full] = ys[f], ys[f + c - 1]
    med[full] = 0.5 * (ys[f + (c - 1) // 2] + ys[f + c // 2])
    # an empty bin holds the last value before it (the last sample of the bins before)
    last = np.maximum.accumulate(np.where(full, np.arange(bins), -1))
    prev = np.maximum(np.cumsum(count) - 1, 0)  # each bin's last sample in time order
    held = y[prev[np.maximum(last, 0)]]
    for a in (lo, med, hi):
        a[~full] = held[~full]
    return 0.5 * (edges[:-1] + edges[1:]), lo, med, hi
