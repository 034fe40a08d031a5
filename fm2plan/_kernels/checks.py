"""The formation stage's per-cycle checks in one pass each: the surface under segments, the
clearance of points from the ground columns, and the closest approach of UAVs moving linearly.

Each kernel does the same floating-point operations, in the same order, as the NumPy code it
replaces in :mod:`fm2plan.flight.formation` (bilinear heights as :func:`fm2plan.core.gridops.bilinear`,
nearest cells as :meth:`fm2plan.core.model.Grid.nearest_ij`, sample fractions as ``np.linspace``), so
the answers are the same bits; what goes is the NumPy call overhead, thousands of small
temporaries per cycle and their allocations.

The surface ``S`` is one tuple ``(height, flat, lo, hi, has_lohi, x0, y0, cell)``: ``flat`` is the
one altitude of a flat surface or NaN; ``lo``/``hi`` the DEM's own bounds per cell when
``has_lohi`` (else any 2D array). ``obst`` (obstacle tops with clearance, ``-inf`` where none) and
``forb`` (no-fly cells) are read when their ``has_*`` flag is set.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fm2plan._kernels.config import JIT
from fm2plan._kernels.gridops import bilinear1


@njit(**JIT)
def _height(S, x: float, y: float) -> float:
    height, flat, lo, hi, has_lohi, x0, y0, cell = S
    fi = (x - x0) / cell
    fj = (y - y0) / cell
    if not (math.isfinite(fi) and math.isfinite(fj)):
        return np.nan
    if flat == flat:
        return flat
    return bilinear1(height, fi, fj)


@njit(**JIT)
def _cell(f: float, n: int) -> int:
    """Nearest cell index, halves up, clipped to [0, n - 1] (NaN -> 0, as NumPy's cast does
    after the clip of the grid's own code)."""
    if not (f == f):
        return 0
    k = math.floor(f + 0.5)
    if k < 0.0:
        return 0
    if k > n - 1:
        return n - 1
    return int(k)


@njit(**JIT)
def _bounds(S, x: float, y: float):
    """(lo, hi) of the surface at a point, as :meth:`Terrain.bounds_at`."""
    height, flat, lo, hi, has_lohi, x0, y0, cell = S
    h = _height(S, x, y)
    if not has_lohi:
        return h, h
    nx, ny = height.shape
    i = _cell((x - x0) / cell, nx)
    j = _cell((y - y0) / cell, ny)
    a = lo[i, j]
    b = hi[i, j]
    # np.minimum / np.maximum: a NaN on either side gives NaN
    if h != h or a != a:
        lo_v = np.nan
    else:
        lo_v = h if h < a else a
    if h != h or b != b:
        hi_v = np.nan
    else:
        hi_v = h if h > b else b
    return lo_v, hi_v


@njit(**JIT)
def segments_ok(
    p, S, obst, has_obst: bool, forb, has_forb: bool, min_agl: float, ceiling: float, qcell: float
) -> bool:
    """``safety.segments_ok`` for a polyline ``p`` (n >= 2, 3): every segment sampled at
    ``q`` fractions (a quarter of ``qcell`` apart or closer, 2..64) keeps ``min_agl`` over the
    highest surface (obstacles as ground ``min_agl`` below their top), the ceiling over the
    lowest, and out of no-fly cells."""
    n = p.shape[0]
    height = S[0]
    x0 = S[5]
    y0 = S[6]
    cell = S[7]
    nx, ny = height.shape
    dmax = 0.0
    for k in range(n - 1):
        d = math.hypot(p[k + 1, 0] - p[k, 0], p[k + 1, 1] - p[k, 1])
        if d > dmax or d != d:
            dmax = d
    q = int(min(64, max(2, math.ceil(dmax / (0.25 * qcell)) + 1)))
    step = 1.0 / (q - 1)
    for k in range(n - 1):
        ax = p[k, 0]
        ay = p[k, 1]
        az = p[k, 2]
        bx = p[k + 1, 0] - ax
        by = p[k + 1, 1] - ay
        bz = p[k + 1, 2] - az
        for s in range(q):
            f = 1.0 if s == q - 1 else s * step + 0.0
            x = ax + f * bx
            y = ay + f * by
            z = az + f * bz
            lo, hi = _bounds(S, x, y)
            if has_obst or has_forb:
                i = _cell((x - x0) / cell, nx)
                j = _cell((y - y0) / cell, ny)
                if has_obst:
                    top = obst[i, j] - min_agl
                    if top > hi or top != top:
                        hi = top
                if has_forb and forb[i, j]:
                    return False
            if not (z - hi >= min_agl) or not (z - lo <= ceiling):
                return False
    return True


@njit(**JIT)
def _approach(a0x, a0y, a0z, a1x, a1y, a1z, b0x, b0y, b0z, b1x, b1y, b1z) -> float:
    """``metrics.closest_approach`` of one pair of linear moves."""
    d0x = a0x - b0x
    d0y = a0y - b0y
    d0z = a0z - b0z
    vx = (a1x - b1x) - d0x
    vy = (a1y - b1y) - d0y
    vz = (a1z - b1z) - d0z
    # NumPy's einsum over the last axis of 3 adds (x0·y0 + x2·y2) + x1·y1: the same order here
    vv = (vx * vx + vz * vz) + vy * vy
    tau = 0.0
    if vv > 0:
        tau = -((d0x * vx + d0z * vz) + d0y * vy) / vv
        tau = min(max(tau, 0.0), 1.0)
    ex = d0x + tau * vx
    ey = d0y + tau * vy
    ez = d0z + tau * vz
    return math.sqrt(ex * ex + ey * ey + ez * ez)


@njit(**JIT)
def closest_approach(a0, a1, b0, b1):
    """Closest approach of the rows of (n, 3) start/end arrays, shape (n,)."""
    n = a0.shape[0]
    out = np.empty(n)
    for k in range(n):
        out[k] = _approach(
            a0[k, 0],
            a0[k, 1],
            a0[k, 2],
            a1[k, 0],
            a1[k, 1],
            a1[k, 2],
            b0[k, 0],
            b0[k, 1],
            b0[k, 2],
            b1[k, 0],
            b1[k, 1],
            b1[k, 2],
        )
    return out


@njit(**JIT)
def _interp(t: float, ts, xs, j: int, c: int) -> float:
    """``np.interp(t, ts, xs[:, c])`` at the bracket ``ts[j] <= t < ts[j + 1]`` found by the
    caller (NumPy's operations: the sample itself when ``t == ts[j]``, the last of repeated
    times; beyond the ends the end values)."""
    n = ts.shape[0]
    if t >= ts[n - 1]:
        return xs[n - 1, c]
    if t < ts[0]:
        return xs[0, c]
    if t == ts[j]:
        return xs[j, c]
    slope = (xs[j + 1, c] - xs[j, c]) / (ts[j + 1] - ts[j])
    r = slope * (t - ts[j]) + xs[j, c]
    if math.isnan(r):
        r = slope * (t - ts[j + 1]) + xs[j + 1, c]
        if math.isnan(r) and xs[j, c] == xs[j + 1, c]:
            r = xs[j, c]
    return r


@njit(**JIT)
def _next_time(ta, ia: int, tb, ib: int) -> float:
    """The smaller of ``ta[ia]`` and ``tb[ib]`` (an exhausted array counts as +inf)."""
    x = ta[ia] if ia < ta.shape[0] else np.inf
    y = tb[ib] if ib < tb.shape[0] else np.inf
    return min(x, y)


PAIR_WINDOW = 64  # rows of the first track per window of :func:`pair_min_distance`


@njit(**JIT)
def _box(x, lo: int, hi: int, out) -> None:
    """Bounds of the rows ``lo..hi`` of ``x`` (n, 3), clipped to the array, into ``out``."""
    lo = max(lo, 0)
    hi = min(hi, x.shape[0] - 1)
    for c in range(3):
        out[c] = x[lo, c]
        out[3 + c] = x[lo, c]
    for k in range(lo + 1, hi + 1):
        for c in range(3):
            v = x[k, c]
            if v < out[c]:
                out[c] = v
            if v > out[3 + c]:
                out[3 + c] = v


@njit(**JIT)
def _walk(ta, xa, tb, xb, ws: float, we: float, best: float) -> float:
    """The exact part of :func:`pair_min_distance` over the union times in ``[ws, we]``: the
    distance at each and the closest approach between consecutive ones."""
    ja = max(np.searchsorted(ta, ws, side="right") - 1, 0)  # brackets: ta[ja] <= t
    jb = max(np.searchsorted(tb, ws, side="right") - 1, 0)
    ia = ja + 1  # the next samples after ws
    ib = jb + 1
    have = False
    px = py = pz = qx = qy = qz = 0.0  # the previous time's positions
    t = ws
    while True:
        while ja + 1 < ta.shape[0] and ta[ja + 1] <= t:
            ja += 1
        while jb + 1 < tb.shape[0] and tb[jb + 1] <= t:
            jb += 1
        ax = _interp(t, ta, xa, ja, 0)
        ay = _interp(t, ta, xa, ja, 1)
        az = _interp(t, ta, xa, ja, 2)
        bx = _interp(t, tb, xb, jb, 0)
        by = _interp(t, tb, xb, jb, 1)
        bz = _interp(t, tb, xb, jb, 2)
        dx = ax - bx
        dy = ay - by
        dz = az - bz
        best = min(best, math.sqrt(dx * dx + dy * dy + dz * dz))
        if have:
            best = min(best, _approach(px, py, pz, ax, ay, az, qx, qy, qz, bx, by, bz))
        have = True
        px, py, pz, qx, qy, qz = ax, ay, az, bx, by, bz
        if t >= we:
            return best
        while ia < ta.shape[0] and ta[ia] <= t:
            ia += 1
        while ib < tb.shape[0] and tb[ib] <= t:
            ib += 1
        t = min(_next_time(ta, ia, tb, ib), we)


@njit(**JIT)
def pair_min_distance(ta, xa, tb, xb, bound: float = np.inf) -> float:
    """``metrics.min_pairwise_distance`` of two tracks (times ``t*``, positions ``x*`` (n, 3)),
    the same bits: both put on the union of their times within the common span
    (``np.interp``), the distance at each time and the closest approach between consecutive
    ones; inf when they share no time. With ``bound``: ``min(bound, that)``, faster.

    The common span is cut at every :data:`PAIR_WINDOW`-th time of ``ta``. A window where the
    two tracks' bounding boxes (of the rows around it: every interpolated position lies in
    them) are already ``bound`` (or the least distance found so far) apart cannot hold a
    smaller distance and is skipped; the others are walked exactly. Every union time and every
    interval between two of them lies in a window, so the answer is the unpruned one's.
    """
    t0 = max(ta[0], tb[0])
    t1 = min(ta[ta.shape[0] - 1], tb[tb.shape[0] - 1])
    if t1 < t0:
        return bound
    best = bound
    boxa = np.empty(6)
    boxb = np.empty(6)
    first = np.searchsorted(ta, t0, side="right")  # ta[first - 1] <= t0 < ta[first]
    ws = t0
    k = first
    while True:
        k = min(k + PAIR_WINDOW, ta.shape[0] - 1)
        we = min(ta[k], t1)
        if we < ws:
            we = ws
        la = np.searchsorted(ta, ws, side="right") - 2  # rows around the window
        ha = np.searchsorted(ta, we, side="left") + 1
        lb = np.searchsorted(tb, ws, side="right") - 2
        hb = np.searchsorted(tb, we, side="left") + 1
        _box(xa, la, ha, boxa)
        _box(xb, lb, hb, boxb)
        gap = 0.0
        for c in range(3):
            g = max(boxb[c] - boxa[3 + c], boxa[c] - boxb[3 + c], 0.0)
            gap += g * g
        # a margin for the rounding of interpolated positions (which may leave a box by an ulp)
        if not (math.sqrt(gap) * (1.0 - 1e-9) - 1e-6 >= best):
            best = _walk(ta, xa, tb, xb, ws, we, best)
        if we >= t1:
            return best
        ws = we


@njit(**JIT)
def admissible_all(
    allp,
    S,
    obst,
    has_obst: bool,
    forb,
    has_forb: bool,
    min_agl: float,
    ceiling: float,
    qcell: float,
    sep: float,
) -> bool:
    """``safety.admissible_all``: every UAV's samples (u, n + 1, 3) keep the surface and the
    ceiling on every segment, and every pair stays ``sep`` apart over every segment."""
    u, m, _ = allp.shape
    for a in range(u):
        if not segments_ok(allp[a], S, obst, has_obst, forb, has_forb, min_agl, ceiling, qcell):
            return False
    for a in range(u):
        for b in range(a + 1, u):
            for k in range(m - 1):
                d = _approach(
                    allp[a, k, 0],
                    allp[a, k, 1],
                    allp[a, k, 2],
                    allp[a, k + 1, 0],
                    allp[a, k + 1, 1],
                    allp[a, k + 1, 2],
                    allp[b, k, 0],
                    allp[b, k, 1],
                    allp[b, k, 2],
                    allp[b, k + 1, 0],
                    allp[b, k + 1, 1],
                    allp[b, k + 1, 2],
                )
                if not (d >= sep):
                    return False
    return True


WALL = 1.0e7  # a no-fly cell's column height (columns.WALL)


@njit(**JIT)
def _col(C, ii: int, jj: int) -> float:
    """Column height of cell (ii, jj) from the columns ``C`` (``columns.Columns``): the window's
    where it covers the cell, else the cell-centre height with walls and obstacles."""
    win, wi0, wj0, base, has_forb, forb, has_obst, obst, cmin = C
    a = ii - wi0
    b = jj - wj0
    if 0 <= a < win.shape[0] and 0 <= b < win.shape[1]:
        return win[a, b]
    v = float(base[ii, jj])
    if has_forb and forb[ii, jj]:
        v = WALL
    if has_obst:
        t = obst[ii, jj] - cmin
        if not (v >= t):
            v = t
    return v


@njit(**JIT)
def _clear1(x: float, y: float, z: float, C, S, min_agl: float, radius: float) -> float:
    """:func:`clearance` of one point."""
    x0 = S[5]
    y0 = S[6]
    cell = S[7]
    nx, ny = C[3].shape
    r = max(1, math.ceil(radius / cell))
    half = 0.5 * cell
    ci = math.floor((x - x0) / cell + 0.5)
    cj = math.floor((y - y0) / cell + 0.5)
    best = np.inf
    for di in range(-r, r + 1):
        ii = int(min(max(ci + di, 0.0), nx - 1.0))
        dx = max(abs(x - (x0 + ii * cell)) - half, 0.0)
        for dj in range(-r, r + 1):
            jj = int(min(max(cj + dj, 0.0), ny - 1.0))
            dy = max(abs(y - (y0 + jj * cell)) - half, 0.0)
            dz = max(z - (_col(C, ii, jj) + min_agl), 0.0)
            d = math.sqrt(dx * dx + dy * dy + dz * dz)
            if d < best or d != d:
                best = d
    lo, hi = _bounds(S, x, y)
    dv = max(z - hi - min_agl, 0.0)
    v = best if best < dv or best != best else dv
    return v if v < radius or v != v else radius


@njit(**JIT)
def clearance(pts, C, S, min_agl: float, radius: float):
    """``columns.clearance``: distance of each point (n, 3) from the ground columns ``C`` (one
    per cell, top at its height + ``min_agl``) within ``r`` cells, and from the surface right
    below it, capped at ``radius``, shape (n,)."""
    n = pts.shape[0]
    out = np.empty(n)
    for k in range(n):
        out[k] = _clear1(pts[k, 0], pts[k, 1], pts[k, 2], C, S, min_agl, radius)
    return out


#: Why a follower's shape scale is reduced (:data:`fm2plan.core.model.SHAPE_REASONS`, same order).
WHY_NONE = 0
WHY_TERRAIN = 1
WHY_NO_FLY = 2
WHY_SATURATION = 3
WHY_GRID_EDGE = 4


@njit(**JIT)
def _forbidden_within(C, S, x: float, y: float, radius: float) -> float:
    """Horizontal distance from a point to the nearest no-fly cell (its square) within
    ``radius`` (inf when none, or no mask)."""
    win, wi0, wj0, base, has_forb, forb, has_obst, obst, cmin = C
    if not has_forb:
        return np.inf
    x0 = S[5]
    y0 = S[6]
    cell = S[7]
    nx, ny = forb.shape
    r = max(1, math.ceil(radius / cell))
    half = 0.5 * cell
    ci = math.floor((x - x0) / cell + 0.5)
    cj = math.floor((y - y0) / cell + 0.5)
    best = np.inf
    for di in range(-r, r + 1):
        ii = int(min(max(ci + di, 0.0), nx - 1.0))
        dx = max(abs(x - (x0 + ii * cell)) - half, 0.0)
        for dj in range(-r, r + 1):
            jj = int(min(max(cj + dj, 0.0), ny - 1.0))
            if forb[ii, jj]:
                dy = max(abs(y - (y0 + jj * cell)) - half, 0.0)
                best = min(best, math.sqrt(dx * dx + dy * dy))
    return best


@njit(**JIT)
def subgoal_scales(
    lead,
    head,
    ks,
    off,
    scales,
    s_min: float,
    S,
    C,
    min_agl: float,
    sat: float,
    height_agl: float,
    z_floor: float,
    sep_limit: float,
    w_goal: float,
    xmax: float,
    ymax: float,
    keep_up: bool = False,
    tiling: bool = False,
):
    """``geometry.subgoal_scales`` at the leader samples ``ks``: each follower's shape scale and
    why it is reduced, shape (len(ks), 2, m) (``[:, 0]`` the scales, ``[:, 1]`` the ``WHY_*``
    codes). For each sample: the candidate subgoals at every scale (clipped to the grid, terrain
    following bounded by ``height_agl``), their gray level relative to the one the follower would
    have over a uniform surface (the leader's clearance plus the shape's up offset, so that a
    follower flown below the leader by design does not shrink for it), the first scale at or
    under the one the slot allows whose gray level is at least ``w_goal``; the smallest for all
    (with its reason) when two chosen subgoals (lifted to ``z_floor``) come closer than
    ``sep_limit``. The reason of a reduced scale is that of the whole shape's slot: the grid's
    edge when it was clipped, a no-fly cell when one is nearer than the clearance, the
    saturation when the slot keeps at least ``z_floor - min_agl`` from everything, else the
    terrain (ground and obstacles). With ``tiling`` (``formation(tiling=True)``) the candidates
    follow their own ground whatever the rigid altitude, and the scale is the largest whose
    subgoal's relative gray level is at least ``w_goal`` (not capped by the whole slot's)."""
    x0 = S[5]
    y0 = S[6]
    m = off.shape[0]
    ns = scales.shape[0]
    out = np.empty((ks.shape[0], 2, m))
    d = np.empty((m, 3))
    cand = np.empty((m, ns, 3))
    w = np.empty((m, ns))
    c_full = np.empty(m)
    clipped = np.empty(m, np.bool_)
    goals = np.empty((m + 1, 3))
    for q in range(ks.shape[0]):
        k = ks[q]
        lx = lead[k, 0]
        ly = lead[k, 1]
        lz = lead[k, 2]
        hx = head[k, 0]
        hy = head[k, 1]
        for i in range(m):
            d[i, 0] = -off[i, 0] * hx + off[i, 1] * hy
            d[i, 1] = -off[i, 0] * hy - off[i, 1] * hx
            d[i, 2] = off[i, 2]
        lead_agl = lz - _height(S, lx, ly)
        c_lead = _clear1(lx, ly, lz, C, S, min_agl, sat)
        for i in range(m):
            for j in range(ns):
                xr = lx + scales[j] * d[i, 0]
                yr = ly + scales[j] * d[i, 1]
                x = min(max(xr, x0), xmax)
                y = min(max(yr, y0), ymax)
                if j == 0:
                    clipped[i] = x != xr or y != yr
                su = d[i, 2] if keep_up else scales[j] * d[i, 2]
                rigid = lz + su
                follow = _height(S, x, y) + lead_agl + su
                z = follow if tiling else rigid + min(max(follow - rigid, -height_agl), height_agl)
                cand[i, j, 0] = x
                cand[i, j, 1] = y
                cand[i, j, 2] = z
                c = _clear1(x, y, z, C, S, min_agl, sat)
                if j == 0:
                    c_full[i] = c
                # the gray level this slot would have over a uniform surface
                w_ref = min(c_lead + su, sat) / sat
                if not (w_ref >= 1e-3):
                    w_ref = 1e-3 if w_ref == w_ref else w_ref
                w[i, j] = min(c / sat / w_ref, 1.0)
        goals[0, 0] = lx
        goals[0, 1] = ly
        goals[0, 2] = lz
        for i in range(m):
            # the paper's deformation: at most the gray level of the whole slot; tiling: the
            # largest scale whose subgoal is acceptable (a shrunk slot leaves a gap in the swaths)
            s0 = 1.0 if tiling else min(max(w[i, 0], s_min), 1.0)
            choice = ns - 1
            s = s_min
            for j in range(ns):
                if scales[j] <= s0 + 1e-9 and w[i, j] >= w_goal:
                    choice = j
                    s = scales[j]
                    break
            out[q, 0, i] = s
            why = WHY_NONE
            if s < 1.0:
                if clipped[i]:
                    why = WHY_GRID_EDGE
                elif _forbidden_within(C, S, cand[i, 0, 0], cand[i, 0, 1], sat) <= c_full[i] + 1e-6:
                    why = WHY_NO_FLY
                elif c_full[i] >= z_floor - min_agl:
                    why = WHY_SATURATION
                else:
                    why = WHY_TERRAIN
            out[q, 1, i] = why
            gx = cand[i, choice, 0]
            gy = cand[i, choice, 1]
            blo, bhi = _bounds(S, gx, gy)
            goals[i + 1, 0] = gx
            goals[i + 1, 1] = gy
            goals[i + 1, 2] = max(cand[i, choice, 2], bhi + z_floor)
        smin = out[q, 0, 0]
        smax = out[q, 0, 0]
        imin = 0
        for i in range(m):
            if out[q, 0, i] < smin:
                smin = out[q, 0, i]
                imin = i
            smax = max(smax, out[q, 0, i])
        if m > 1 and smin < smax:
            closest = np.inf
            for a in range(m + 1):
                for b in range(a + 1, m + 1):
                    ex = goals[a, 0] - goals[b, 0]
                    ey = goals[a, 1] - goals[b, 1]
                    ez = goals[a, 2] - goals[b, 2]
                    closest = min(closest, math.sqrt(ex * ex + ey * ey + ez * ez))
            if closest < sep_limit:
                why = out[q, 1, imin]
                for i in range(m):
                    out[q, 0, i] = smin
                    out[q, 1, i] = why
    return out
