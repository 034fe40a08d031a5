"""Sensor swaths on the planning grid: the cells within reach of a track's samples
(:func:`fm2plan.coverage.detection.swath_mask`) and the earliest time a sample comes within reach
(:func:`fm2plan.coverage.detection.detection_time`).

A cell ``[i, j]`` has its centre at ``(x0 + i cell, y0 + j cell)`` (:meth:`Grid.ij_to_xy`); it is
within reach of a sample ``(sx, sy)`` when ``dx * dx + dy * dy <= lim``, ``dx``, ``dy`` the
centre minus the sample: the float operations of scipy's ``cKDTree`` in two dimensions and of the
array version of the detection times, which these kernels replaced. The wrapper turns a radius
into ``lim`` (for a test on the root, the largest square whose root is within the radius).

Each sample visits the columns its disc spans. In a column the rows within reach are one run
(the squared distance only grows away from the sample's row): a close sample's run overlaps the
previous sample's, so it is found by growing or trimming the previous run's ends with a test or
two, else estimated afresh (:func:`_rows`). Only rows the previous run did not hold are marked
(for the times: when the sample is not earlier than the previous one). Samples are metres apart
and cells often hundreds: a run is also kept while the track has moved less, since it was made,
than the distance from its end rows (and the rows beyond them) to the reach radius (its *slack*,
less a millimetre for rounding), so most columns of most samples cost one comparison.

The mask and the times of one track can be made in one pass (:func:`swath_and_times`): their
reach radii differ by a micrometre, so their runs are nearly always the same rows.

Nothing is validated or allocated here. Per-column scratch (``nx``): ``stamp`` (int64, the
sample that last visited the column, below -1 on entry), ``m_lo``, ``m_hi``, ``t_lo``, ``t_hi``
(int64: the runs of the mask and of the times) and ``until`` (float64, the track distance up to
which the runs hold).
"""

from __future__ import annotations

import math

from numba import njit

from fm2plan._kernels.config import JIT

SAFETY_M = 1e-3  # taken off every slack: rounding of distances and of the track length


@njit(**JIT)
def _within(dx2, sy, lim, y0, cell, j):
    """Whether the centre of row ``j`` of a column at squared distance ``dx2`` is within reach."""
    dy = (y0 + j * cell) - sy
    return dx2 + dy * dy <= lim


@njit(**JIT)
def _d2(dx2, sy, y0, cell, j):
    dy = (y0 + j * cell) - sy
    return dx2 + dy * dy


@njit(**JIT)
def _rows(dx2, sy, lim, y0, cell, inv, ny):
    """The run ``[a, b]`` of rows within reach (``a > b``: none) in a column at squared
    horizontal distance ``dx2`` from the sample: an estimate a row wider on each side, trimmed
    by the exact test."""
    w = math.sqrt(max(lim - dx2, 0.0))
    fa = min(max((sy - w - y0) * inv, -2.0), ny + 1.0)
    fb = min(max((sy + w - y0) * inv, -2.0), ny + 1.0)
    a = max(int(math.ceil(fa)) - 1, 0)
    b = min(int(math.floor(fb)) + 1, ny - 1)
    while a <= b and not _within(dx2, sy, lim, y0, cell, a):
        a += 1
    while b >= a and not _within(dx2, sy, lim, y0, cell, b):
        b -= 1
    return a, b


@njit(**JIT)
def _run(dx2, sy, lim, y0, cell, inv, ny, lo, hi):
    """:func:`_rows`, from the previous run ``[lo, hi]`` of the column (``lo > hi``: none): each
    end grown (while the next row out is within reach) or trimmed (while the end is not); afresh
    when no row of the previous run is within reach."""
    if dx2 > lim:
        return 1, 0
    if lo > hi:
        return _rows(dx2, sy, lim, y0, cell, inv, ny)
    a = lo
    if _within(dx2, sy, lim, y0, cell, a):
        while a > 0 and _within(dx2, sy, lim, y0, cell, a - 1):
            a -= 1
    else:
        a += 1
        while a <= hi and not _within(dx2, sy, lim, y0, cell, a):
            a += 1
        if a > hi:
            return _rows(dx2, sy, lim, y0, cell, inv, ny)
    b = hi
    if _within(dx2, sy, lim, y0, cell, b):
        while b < ny - 1 and _within(dx2, sy, lim, y0, cell, b + 1):
            b += 1
    else:
        b -= 1
        while not _within(dx2, sy, lim, y0, cell, b):  # stops at a at the latest
            b -= 1
    return a, b


@njit(**JIT)
def _slack(dx2, adx, sy, lim, r, cell, y0, ny, a, b):
    """How far the sample may move before the run ``[a, b]`` of the column can change: a lower
    bound of the smallest gap between the reach radius ``r`` and the distance ``d`` to its end
    rows and to the rows just beyond them (to the column, or its nearest row, when the run is
    empty), mostly without a root: ``r - d >= (r² - d²) / 2r`` inside, and ``d - r >=
    (d² - r²) / (2r + cell)`` for a row next to the run (``d <= r + cell``)."""
    if a > b:
        if dx2 > lim:
            return adx - r
        jn = min(max(int(math.floor((sy - y0) / cell + 0.5)), 0), ny - 1)
        d2 = _d2(dx2, sy, y0, cell, jn)
        if jn > 0:
            d2 = min(d2, _d2(dx2, sy, y0, cell, jn - 1))
        if jn < ny - 1:
            d2 = min(d2, _d2(dx2, sy, y0, cell, jn + 1))
        return math.sqrt(d2) - r
    s = (lim - max(_d2(dx2, sy, y0, cell, a), _d2(dx2, sy, y0, cell, b))) / (2.0 * r)
    out = math.inf
    if a > 0:
        out = _d2(dx2, sy, y0, cell, a - 1)
    if b < ny - 1:
        out = min(out, _d2(dx2, sy, y0, cell, b + 1))
    return min(s, (out - lim) / (2.0 * r + cell))


@njit(**JIT)
def _columns(sx, r, x0, inv, nx):
    """Columns ``[c0, c1]`` that may hold a cell within ``r`` of a sample at ``sx`` (a column
    wider on each side)."""
    f0 = min(max((sx - r - x0) * inv, -2.0), nx + 1.0)
    f1 = min(max((sx + r - x0) * inv, -2.0), nx + 1.0)
    return max(int(math.ceil(f0)) - 1, 0), min(int(math.floor(f1)) + 1, nx - 1)


@njit(**JIT)
def _sweep(
    xs,
    ys,
    ts,
    lim_m,
    lim_t,
    x0,
    y0,
    cell,
    cand,
    mask,
    best,
    do_mask,
    do_times,
    stamp,
    m_lo,
    m_hi,
    t_lo,
    t_hi,
    until,
):
    """The mask (reach ``lim_m``) and the times (reach ``lim_t >= lim_m``) in one pass: each
    column keeps the run of each, which are nearly always the same rows."""
    nx = cand.shape[0]
    ny = cand.shape[1]
    one = lim_m == lim_t
    r_m = math.sqrt(lim_m)
    r_t = math.sqrt(lim_t)
    inv = 1.0 / cell
    half_r = 0.5 / r_m  # the slack bounds of _slack
    out_r = 1.0 / (2.0 * r_t + cell)
    moved = 0.0  # track distance so far (an upper bound of any displacement)
    px = 0.0
    py = 0.0
    start = 0  # runs made before this sample are not kept (times went back)
    for k in range(xs.shape[0]):
        sx = xs[k]
        sy = ys[k]
        if not (math.isfinite(sx) and math.isfinite(sy)):
            start = k + 1
            continue
        if k > start:
            moved += math.sqrt((sx - px) * (sx - px) + (sy - py) * (sy - py))
        px = sx
        py = sy
        t = ts[k] if do_times else 0.0
        if do_times and k > start and not (t >= ts[k - 1]):
            start = k
        c0, c1 = _columns(sx, r_t, x0, inv, nx)
        for i in range(c0, c1 + 1):
            kept = stamp[i] == k - 1 and k > start
            if kept and moved < until[i]:
                stamp[i] = k  # the same runs: nothing new to mark
                continue
            a_lo, a_hi, b_lo, b_hi = 1, 0, 1, 0
            if kept:
                a_lo, a_hi, b_lo, b_hi = m_lo[i], m_hi[i], t_lo[i], t_hi[i]
            dx = (x0 + i * cell) - sx
            dx2 = dx * dx
            if a_lo <= a_hi and a_lo == b_lo and a_hi == b_hi and dx2 <= lim_m:
                # the same runs again? (their ends, and the rows beyond)
                d_lo = _d2(dx2, sy, y0, cell, a_lo)
                d_hi = _d2(dx2, sy, y0, cell, a_hi)
                d_out = min(
                    _d2(dx2, sy, y0, cell, a_lo - 1) if a_lo > 0 else math.inf,
                    _d2(dx2, sy, y0, cell, a_hi + 1) if a_hi < ny - 1 else math.inf,
                )
                if d_lo <= lim_m and d_hi <= lim_m and d_out > lim_t:
                    stamp[i] = k
                    until[i] = (
                        moved + min((lim_m - max(d_lo, d_hi)) * half_r, (d_out - lim_t) * out_r) - SAFETY_M
                    )
                    continue
            na_lo, na_hi = _run(dx2, sy, lim_m, y0, cell, inv, ny, a_lo, a_hi)
            slack = _slack(dx2, abs(dx), sy, lim_m, r_m, cell, y0, ny, na_lo, na_hi)
            if one:
                nb_lo, nb_hi = na_lo, na_hi
            else:
                nb_lo, nb_hi = _run(dx2, sy, lim_t, y0, cell, inv, ny, b_lo, b_hi)
                slack = min(slack, _slack(dx2, abs(dx), sy, lim_t, r_t, cell, y0, ny, nb_lo, nb_hi))
            if do_mask:
                lo, hi = (a_lo, a_hi) if a_lo <= a_hi else (na_hi + 1, na_hi)
                for j in range(na_lo, min(na_hi, lo - 1) + 1):
                    if cand[i, j]:
                        mask[i, j] = True
                for j in range(max(na_lo, hi + 1), na_hi + 1):
                    if cand[i, j]:
                        mask[i, j] = True
            if do_times:
                lo, hi = (b_lo, b_hi) if b_lo <= b_hi else (nb_hi + 1, nb_hi)
                for j in range(nb_lo, min(nb_hi, lo - 1) + 1):
                    if cand[i, j] and t < best[i, j]:
                        best[i, j] = t
                for j in range(max(nb_lo, hi + 1), nb_hi + 1):
                    if cand[i, j] and t < best[i, j]:
                        best[i, j] = t
            stamp[i] = k
            m_lo[i] = na_lo
            m_hi[i] = na_hi
            t_lo[i] = nb_lo
            t_hi[i] = nb_hi
            until[i] = moved + slack - SAFETY_M


@njit(**JIT)
def swath_cells(xs, ys, lim, x0, y0, cell, cand, mask, stamp, m_lo, m_hi, t_lo, t_hi, until):
    """``mask[i, j] = True`` where ``cand[i, j]`` and some sample ``(xs[k], ys[k])`` is within
    reach ``lim`` of the cell centre."""
    _sweep(
        xs,
        ys,
        xs,
        lim,
        lim,
        x0,
        y0,
        cell,
        cand,
        mask,
        until.reshape((1, -1)),
        True,
        False,
        stamp,
        m_lo,
        m_hi,
        t_lo,
        t_hi,
        until,
    )


@njit(**JIT)
def first_times(xs, ys, ts, lim, x0, y0, cell, cand, best, stamp, m_lo, m_hi, t_lo, t_hi, until):
    """``best[i, j] = min(best[i, j], ts[k])`` over the samples within reach ``lim`` of the
    centre of each ``cand`` cell."""
    _sweep(
        xs,
        ys,
        ts,
        lim,
        lim,
        x0,
        y0,
        cell,
        cand,
        cand,
        best,
        False,
        True,
        stamp,
        m_lo,
        m_hi,
        t_lo,
        t_hi,
        until,
    )


@njit(**JIT)
def swath_and_times(
    xs, ys, ts, lim_m, lim_t, x0, y0, cell, cand, mask, best, stamp, m_lo, m_hi, t_lo, t_hi, until
):
    """:func:`swath_cells` (reach ``lim_m``) and :func:`first_times` (reach ``lim_t >=
    lim_m``) of the same samples in one pass."""
    _sweep(
        xs,
        ys,
        ts,
        lim_m,
        lim_t,
        x0,
        y0,
        cell,
        cand,
        mask,
        best,
        True,
        True,
        stamp,
        m_lo,
        m_hi,
        t_lo,
        t_hi,
        until,
    )
