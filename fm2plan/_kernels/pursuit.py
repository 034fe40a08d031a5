"""Curvature-limited pure pursuit of a polyline (a fixed-wing flying a planned path).

A point moving at a fixed step along its heading steers toward the path point one look-ahead
ahead of its nearest path point, with the curvature ``2 sin(α) / d`` of the pure-pursuit arc
(Coulter 1992) clamped to ``kappa_max``; it stops when its nearest point reaches the path's end.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fm2plan._kernels.config import JIT


@njit(**JIT)
def pursue(path, step, lookahead, kappa_max, kappa_rate, out_xy, out_idx):
    """Fly ``path`` (n, 2) at ``step`` metres per sample; returns the number of samples written.

    The curvature changes by at most ``kappa_rate`` per metre (continuous curvature: the lateral
    acceleration, and the speed of a UAV flying the track at an offset, change smoothly).

    out_xy (m, 2), out_idx (m,) int64: the flown points and their nearest path vertices. ``path``
    should be sampled at about ``step``; ``m`` bounds the samples (3 n is plenty).
    """
    n = path.shape[0]
    m = out_xy.shape[0]
    ahead = max(1, int(round(lookahead / step)))
    window = 4 * ahead + 4
    px = path[0, 0]
    py = path[0, 1]
    hx = path[min(1, n - 1), 0] - px
    hy = path[min(1, n - 1), 1] - py
    psi = np.arctan2(hy, hx)
    kappa = 0.0
    idx = 0
    k = 0
    out_xy[0, 0] = px
    out_xy[0, 1] = py
    out_idx[0] = 0
    k = 1
    while k < m:
        # nearest vertex, searched forward only (the path may come back close to itself)
        best = idx
        bd = (path[idx, 0] - px) ** 2 + (path[idx, 1] - py) ** 2
        for j in range(idx + 1, min(n, idx + window)):
            d = (path[j, 0] - px) ** 2 + (path[j, 1] - py) ** 2
            if d < bd:
                bd = d
                best = j
        idx = best
        if idx >= n - 1:
            break
        j = min(n - 1, idx + ahead)
        tx = path[j, 0] - px
        ty = path[j, 1] - py
        dist = np.sqrt(tx * tx + ty * ty)
        if j == n - 1 and dist < step:
            break
        alpha = np.arctan2(ty, tx) - psi
        alpha = (alpha + np.pi) % (2.0 * np.pi) - np.pi
        want = 2.0 * np.sin(alpha) / max(dist, 1e-9)
        want = min(max(want, -kappa_max), kappa_max)
        dk = kappa_rate * step
        kappa = min(max(want, kappa - dk), kappa + dk)
        # an exact arc of that curvature over one step
        dpsi = kappa * step
        mid = psi + 0.5 * dpsi
        chord = step if abs(dpsi) < 1e-9 else 2.0 * np.sin(0.5 * dpsi) / kappa
        px += chord * np.cos(mid)
        py += chord * np.sin(mid)
        psi += dpsi
        out_xy[k, 0] = px
        out_xy[k, 1] = py
        out_idx[k] = idx
        k += 1
    return k
