"""Time-optimal timing of sampled paths under speed, vertical-rate and acceleration limits.

Every UAV ``u`` is a polyline sampled on one common parameter: sample ``k`` of every UAV happens at
the same time ``t_k``. The unknowns are the rates ``x_j = 1 / (t_{j+1} - t_j)`` of the segments;
UAV ``u`` then moves at ``v_uj = d_uj x_j`` with ``d_uj = P_u[j+1] - P_u[j]``. The limits, exactly as
they are measured on output rows:

- per segment: ``|d_uj| x_j <= vmax`` (3D speed), ``dz x_j <= climb``, ``-dz x_j <= descent``,
  a leader cap ``|d_0j| x_j <= cap_j`` and, for a fixed-wing, ``|dxy_uj| x_j >= vmin``;
- between consecutive segments: ``|d_u,j+1 x_{j+1} - d_uj x_j| <= amax (1/x_j + 1/x_{j+1}) / 2``
  (the change of velocity over the time between the two segments' mid-points).

Backward pass: ``B_j`` = the largest rate of segment ``j`` from which segment ``j+1`` can still be
flown at ``B_{j+1}`` (bisection). Forward pass: from ``x_j``, the largest ``x_{j+1} <= B_{j+1}``
that keeps the pair limit (bisection between a known admissible rate and ``B_{j+1}``). Slower is
always admissible for the pair limit (its right side grows without bound as ``x_{j+1} -> 0``), so
without a minimum speed the forward pass never fails; with one it may, and the kernel reports the
segment.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fm2plan._kernels.config import JIT

OK = 0
INFEASIBLE_SEGMENT = 1  # lower bound above upper bound on a segment
INFEASIBLE_PAIR = 2  # no admissible rate for the next segment (fixed-wing)

_BISECT = 48
RATIO = 2.0  # consecutive segment rates differ by at most this factor
LOWER = 0.7  # a segment the forward pass cannot leave gets this share of its rate


@njit(**JIT)
def segment_bounds(d, cap, vmax, climb, descent, vmin, lo, hi):
    """Per-segment bounds on the rate ``x_j``.

    d : (U, J, 3) float64 displacements; cap : (J,) leader speed cap (m/s, inf: none);
    vmin : (U, J) horizontal minimum speed per UAV and segment, 0 for none (a fixed-wing on
    its take-off or landing roll has none). Writes lo (J,), hi (J,).
    """
    U, J, _ = d.shape
    for j in range(J):
        h = cap[j] / max(np.sqrt(d[0, j, 0] ** 2 + d[0, j, 1] ** 2 + d[0, j, 2] ** 2), 1e-300)
        l = 0.0
        for u in range(U):
            dx = d[u, j, 0]
            dy = d[u, j, 1]
            dz = d[u, j, 2]
            n = np.sqrt(dx * dx + dy * dy + dz * dz)
            if n > 0.0:
                h = min(h, vmax / n)
            if dz > 0.0:
                h = min(h, climb / dz)
            elif dz < 0.0:
                h = min(h, descent / -dz)
            if vmin[u, j] > 0.0:
                nh = np.sqrt(dx * dx + dy * dy)
                if nh <= 0.0:
                    l = np.inf
                else:
                    l = max(l, vmin[u, j] / nh)
        lo[j] = l
        hi[j] = h


@njit(**JIT)
def pair_excess(d, j, x, y, amax):
    """Largest ``|Δv| - amax τ`` over UAVs between segments j (rate x) and j+1 (rate y).

    ``τ`` is the time between the two segments' mid-points; for a UAV that stands still on one
    of them (waiting its turn to take off, or landed) it is the half of the moving segment: from
    rest a UAV covers at most ``amax dt² / 2`` in ``dt`` (as :func:`_rest_cap`)."""
    U = d.shape[0]
    tau = 0.5 * (1.0 / x + 1.0 / y)
    worst = -np.inf
    for u in range(U):
        ax = d[u, j + 1, 0] * y - d[u, j, 0] * x
        ay = d[u, j + 1, 1] * y - d[u, j, 1] * x
        az = d[u, j + 1, 2] * y - d[u, j, 2] * x
        t = tau
        if d[u, j, 0] == 0.0 and d[u, j, 1] == 0.0 and d[u, j, 2] == 0.0:
            t = 0.5 / y
        elif d[u, j + 1, 0] == 0.0 and d[u, j + 1, 1] == 0.0 and d[u, j + 1, 2] == 0.0:
            t = 0.5 / x
        e = np.sqrt(ax * ax + ay * ay + az * az) - amax * t
        if e > worst:
            worst = e
    return worst


@njit(**JIT)
def _rest_cap(d, j, amax):
    """Largest rate of segment j reachable from rest (or stopping to rest) within one segment:
    a UAV at rest covers at most ``amax dt² / 2`` in ``dt``, so ``x <= sqrt(amax / (2 |d|))``."""
    U = d.shape[0]
    c = np.inf
    for u in range(U):
        n = np.sqrt(d[u, j, 0] ** 2 + d[u, j, 1] ** 2 + d[u, j, 2] ** 2)
        if n > 0.0:
            c = min(c, np.sqrt(amax / (2.0 * n)))
    return c


@njit(**JIT)
def _backward_bound(d, j, y, lo, hi, amax):
    """Largest rate x of segment j in [lo, hi] that can hand over to segment j+1 (bound y).

    The hand-over is tested at ``min(x, y)`` (keep the speed, or slow to the next bound), which
    makes the test increasing in x, so a bisection finds the largest x. -1: none >= lo.
    """

    def ex(x):
        return pair_excess(d, j, x, min(x, y), amax)

    if ex(hi) <= 0.0:
        return hi
    a = 0.0
    b = hi
    for _ in range(_BISECT):
        m = 0.5 * (a + b)
        if ex(m) <= 0.0:
            a = m
        else:
            b = m
    if a < lo:
        return -1.0
    return a


@njit(**JIT)
def _forward_rate(d, j, x, lo, hi, amax):
    """Largest admissible rate of segment j+1 in [lo, hi] after segment j at rate x; -1: none.

    ``min(x, hi)`` is admissible whenever x came from the backward bounds and the steps are of
    one length; bisect above it. Where it is not (a longer next step at full acceleration), the
    rate that keeps the leader's speed is tried, and the largest admissible one below the failed
    rate found by bisection above it.
    """
    if pair_excess(d, j, x, hi, amax) <= 0.0:
        return hi
    a = min(x, hi)
    if a < lo:
        a = lo
    if pair_excess(d, j, x, a, amax) > 0.0:
        # the same rate is the same speed only on steps of one length: on a longer step it is a
        # faster one (a fixed-wing's first step off its take-off roll). The leader's speed kept
        # is then tried, and the largest admissible rate between it and the failed one taken.
        n0 = np.sqrt(d[0, j, 0] ** 2 + d[0, j, 1] ** 2 + d[0, j, 2] ** 2)
        n1 = np.sqrt(d[0, j + 1, 0] ** 2 + d[0, j + 1, 1] ** 2 + d[0, j + 1, 2] ** 2)
        if n1 <= 0.0:
            return -1.0
        k = x * n0 / n1
        if k >= a or k < lo or k > hi or pair_excess(d, j, x, k, amax) > 0.0:
            return -1.0
        return _last_admissible(d, j, x, k, a, amax)
    return _last_admissible(d, j, x, a, hi, amax)


@njit(**JIT)
def _last_admissible(d, j, x, a, b, amax):
    """Bisection for the largest rate of segment j+1 in [a, b] after segment j at rate x, ``a``
    admissible."""
    for _ in range(_BISECT):
        m = 0.5 * (a + b)
        if pair_excess(d, j, x, m, amax) <= 0.0:
            a = m
        else:
            b = m
    return a


@njit(**JIT)
def time_scale(d, lo, hi, amax, rest_start, rest_end, x):
    """Rates ``x`` (J,) of every segment; returns (status, segment) with status OK on success.

    Consecutive rates differ by at most ``RATIO`` (row durations change smoothly; it also keeps
    the passes on the branch where slowing down is a real deceleration, not a long row). Where
    the forward pass cannot leave a segment at its rate (the pair limit is not monotone when the
    UAVs' steps differ a lot), that segment's bound is lowered, the backward pass re-run from it
    as far as it changes anything, and the forward pass resumed before the first rate it
    invalidated; bounds only decrease, and slow enough is always admissible without a minimum
    speed, so this ends.
    """
    U, J, _ = d.shape
    B = hi.copy()
    if rest_start:
        B[0] = min(B[0], _rest_cap(d, 0, amax))
    if rest_end:
        B[J - 1] = min(B[J - 1], _rest_cap(d, J - 1, amax))
    for j in range(J):
        if B[j] < lo[j]:
            return INFEASIBLE_SEGMENT, j
    for j in range(J - 2, -1, -1):
        r = _backward_bound(d, j, B[j + 1], lo[j], min(B[j], RATIO * B[j + 1]), amax)
        if r < 0.0:
            return INFEASIBLE_PAIR, j
        B[j] = r
    x[0] = B[0]
    j = 0
    budget = 64 * J + 64
    while j < J - 1:
        r = _forward_rate(d, j, x[j], max(lo[j + 1], x[j] / RATIO), min(B[j + 1], RATIO * x[j]), amax)
        if r >= 0.0:
            x[j + 1] = r
            j += 1
            continue
        budget -= 1
        if budget < 0:
            return INFEASIBLE_PAIR, j + 1
        if x[j] <= lo[j] * (1.0 + 1e-12):
            return INFEASIBLE_PAIR, j + 1
        B[j] = max(LOWER * x[j], lo[j])
        k = j
        while k > 0:
            nb = _backward_bound(d, k - 1, B[k], lo[k - 1], min(B[k - 1], RATIO * B[k]), amax)
            if nb < 0.0:
                return INFEASIBLE_PAIR, k
            if nb >= B[k - 1]:
                break
            B[k - 1] = nb
            k -= 1
        # resume before the first chosen rate above its (new) bound
        first = j
        for i in range(k, j + 1):
            if x[i] > B[i]:
                first = i
                break
        if first == 0:
            x[0] = B[0]
            j = 0
        else:
            j = first - 1
    return OK, -1
