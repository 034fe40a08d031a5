"""What the PNG figures (:mod:`fm2plan.io.plots`) and the viewer page (:mod:`fm2plan.io.viewer`)
draw alike: the UAVs' colours and the decimation of a long time series.

Both the figures and the page colour UAV ``k`` with ``COLORS[k % len(COLORS)]``, so a crew sees
the same colour for a UAV on paper and on screen.
"""

from __future__ import annotations

import numpy as np

__all__ = ["COLORS", "minmax"]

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
