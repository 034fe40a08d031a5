"""Detection passes of one UAV's track over the cells of the probability grid
(:func:`fm2plan.coverage.pod.pass_events`).

The track is given as samples (``sx, sy, sz, st``: metres and seconds, a few per cell) with an
``air`` flag per sample (the segment to the next sample is airborne). Distances are to the
segment between two samples (its closest point to the cell centre), so that the sampling step
never moves the edge of the view. A cell is *in view* of a segment when the sensor's geometry allows it
(:data:`DEFINITE`, :data:`EXPONENTIAL`: horizontal distance ``d <= a``; :data:`INVERSE_CUBE`:
``d <= c``, the cut-off; :data:`CAMERA`: ``d <= h tan(hfov/2)`` (``b`` is that tangent) and
slant range ``<= c``, with ``h`` the height of the UAV over the cell's ground). A *pass* is a
maximal run of consecutive airborne segments that have the cell in view, split where the track
comes back: when the distance, after rising above ``2 d_min + cell`` since the run's closest
point, falls again, a new pass starts (a U-turn within a wide reach is two passes). Each pass
gives one event: the cell, the time its first segment starts, and the probability of detection
at its closest point, ``law(d_min, h)``, when the line of sight from there to the cell's ground is clear (else
from the first or the last sample of the pass, whichever is clear and better). The line of sight
is sampled every half cell along the ray, bilinear on ``ground``, from the target up to the
height of the highest ground (``gmax``): above it nothing can block.

Nothing is validated or allocated here. Per-cell state, for the cells of the grid rows
``j_lo <= j < j_hi`` (flat, ``i * (j_hi - j_lo) + j - j_lo``): ``last`` (int32, the last segment
with the cell in view, -1 when none is open), ``first`` and ``best`` (int32 segments),
``best_f`` (float32, the fraction along ``best`` of its closest point), ``best_d2`` (float64:
the law reads it at the edge of the view), ``prev_d2`` (float32), ``risen`` (int8); ``touched``
(int32, the cells with a run). Events (the cell's index on the whole
grid, int32; time; probability) go to ``ev_cell``, ``ev_t``, ``ev_p`` up to their length;
``counts[0]`` counts them (beyond the length: the caller enlarges and calls again).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from fm2plan._kernels.config import JIT
from fm2plan._kernels.gridops import bilinear1

DEFINITE = 0
INVERSE_CUBE = 1
CAMERA = 2
EXPONENTIAL = 3


@njit(**JIT)
def law_p(law, d, h, a, b, c, p0):
    """Probability of detection in one pass at closest horizontal distance ``d`` and height ``h``."""
    if law == DEFINITE or law == EXPONENTIAL:
        return p0 if d <= a else 0.0
    if law == INVERSE_CUBE:
        if d > c:
            return 0.0
        if d <= 0.0:
            return p0
        return p0 * (1.0 - math.exp(-a / (d * d)))
    # CAMERA
    if h <= 0.0 or d > h * b or d * d + h * h > c * c:
        return 0.0
    return p0


@njit(**JIT)
def _clear(ground, x0, y0, inv, ux, uy, uz, tx, ty, tz, gmax, step):
    """Whether the segment from the UAV to the target's ground clears the ground (0.5 m)."""
    if uz <= tz:
        return False
    top = (gmax - tz) / (uz - tz)  # above this fraction the ray is over every ground
    if top <= 0.0:
        return True
    length = math.sqrt((ux - tx) ** 2 + (uy - ty) ** 2 + (uz - tz) ** 2)
    n = int(math.ceil(min(top, 1.0) * length / step))
    for k in range(1, n + 1):
        f = k * step / length
        if f >= 1.0 or f > top:
            break
        px = tx + f * (ux - tx)
        py = ty + f * (uy - ty)
        pz = tz + f * (uz - tz)
        if bilinear1(ground, (px - x0) * inv, (py - y0) * inv) > pz + 0.5:
            return False
    return True


@njit(**JIT)
def _at(sx, sy, sz, k, f):
    """The UAV's position a fraction ``f`` along segment ``k`` (samples ``k`` to ``k + 1``)."""
    return (sx[k] + f * (sx[k + 1] - sx[k]), sy[k] + f * (sy[k + 1] - sy[k]), sz[k] + f * (sz[k + 1] - sz[k]))


@njit(**JIT)
def _close(
    c,
    sx,
    sy,
    sz,
    st,
    ground,
    x0,
    y0,
    cell,
    ns,
    j_lo,
    ny,
    law,
    a,
    b,
    c_,
    p0,
    gmax,
    los,
    first,
    last,
    best,
    best_f,
    best_d2,
    ev_cell,
    ev_t,
    ev_p,
    counts,
):
    i = c // ns
    j = j_lo + (c - i * ns)
    tx = x0 + i * cell
    ty = y0 + j * cell
    tz = ground[i, j]
    inv = 1.0 / cell
    p = 0.0
    ux, uy, uz = _at(sx, sy, sz, best[c], best_f[c])
    pb = law_p(law, math.sqrt(best_d2[c]), uz - tz, a, b, c_, p0)
    if pb > 0.0 and (not los or _clear(ground, x0, y0, inv, ux, uy, uz, tx, ty, tz, gmax, 0.5 * cell)):
        p = pb
    else:
        for k in (np.int64(first[c]), np.int64(last[c]) + 1):
            d = math.sqrt((sx[k] - tx) ** 2 + (sy[k] - ty) ** 2)
            pk = law_p(law, d, sz[k] - tz, a, b, c_, p0)
            if pk > p and (
                not los or _clear(ground, x0, y0, inv, sx[k], sy[k], sz[k], tx, ty, tz, gmax, 0.5 * cell)
            ):
                p = pk
    if p > 0.0:
        n = counts[0]
        if n < ev_cell.shape[0]:
            ev_cell[n] = i * ny + j
            ev_t[n] = st[first[c]]
            ev_p[n] = p
        counts[0] = n + 1
    last[c] = -1


@njit(**JIT)
def passes(
    sx,
    sy,
    sz,
    st,
    air,
    ground,
    x0,
    y0,
    cell,
    law,
    a,
    b,
    c_,
    p0,
    reach,
    gmin,
    gmax,
    los,
    j_lo,
    j_hi,
    first,
    last,
    best,
    best_f,
    best_d2,
    prev_d2,
    risen,
    touched,
    ev_cell,
    ev_t,
    ev_p,
    counts,
):
    """Every pass of one track over the grid rows ``j_lo <= j < j_hi`` (module notes; the state
    arrays hold those rows' cells, ``i * (j_hi - j_lo) + j - j_lo``); ``reach``: horizontal
    radius of view, metres."""
    nx, ny = ground.shape
    ns = j_hi - j_lo
    inv = 1.0 / cell
    nt = 0
    for k in range(sx.shape[0] - 1):
        if not air[k]:
            continue
        ax = sx[k]
        ay = sy[k]
        ex = sx[k + 1] - ax
        ey = sy[k + 1] - ay
        L2 = ex * ex + ey * ey
        r = reach
        if law == CAMERA:
            r = min(reach, max(max(sz[k], sz[k + 1]) - gmin, 0.0) * b)
        if r <= 0.0:
            continue
        r2 = r * r
        j0 = max(int(math.ceil((min(ay, ay + ey) - r - y0) * inv)), j_lo)
        j1 = min(int(math.floor((max(ay, ay + ey) + r - y0) * inv)), j_hi - 1)
        if j0 > j1:
            continue
        i0 = max(int(math.ceil((min(ax, ax + ex) - r - x0) * inv)), 0)
        i1 = min(int(math.floor((max(ax, ax + ex) + r - x0) * inv)), nx - 1)
        for i in range(i0, i1 + 1):
            qx = (x0 + i * cell) - ax
            for j in range(j0, j1 + 1):
                qy = (y0 + j * cell) - ay
                f = 0.0
                if L2 > 0.0:
                    f = min(max((qx * ex + qy * ey) / L2, 0.0), 1.0)
                dx = qx - f * ex
                dy = qy - f * ey
                d2 = dx * dx + dy * dy
                if d2 > r2:
                    continue
                if law == CAMERA:
                    h = sz[k] + f * (sz[k + 1] - sz[k]) - ground[i, j]
                    if h <= 0.0 or d2 > (h * b) ** 2 or d2 + h * h > c_ * c_:
                        continue
                c = i * ns + (j - j_lo)
                lc = last[c]
                if lc >= 0 and lc == k - 1 and not (risen[c] and d2 < prev_d2[c]):
                    if d2 < best_d2[c]:
                        best_d2[c] = d2
                        best[c] = k
                        best_f[c] = f
                    elif math.sqrt(d2) > 2.0 * math.sqrt(best_d2[c]) + cell:
                        risen[c] = 1
                else:
                    if lc >= 0:
                        _close(
                            c,
                            sx,
                            sy,
                            sz,
                            st,
                            ground,
                            x0,
                            y0,
                            cell,
                            ns,
                            j_lo,
                            ny,
                            law,
                            a,
                            b,
                            c_,
                            p0,
                            gmax,
                            los,
                            first,
                            last,
                            best,
                            best_f,
                            best_d2,
                            ev_cell,
                            ev_t,
                            ev_p,
                            counts,
                        )
                    else:
                        touched[nt] = c
                        nt += 1
                    first[c] = k
                    best[c] = k
                    best_f[c] = f
                    best_d2[c] = d2
                    risen[c] = 0
                prev_d2[c] = d2
                last[c] = k
    for q in range(nt):
        c = touched[q]
        if last[c] >= 0:
            _close(
                c,
                sx,
                sy,
                sz,
                st,
                ground,
                x0,
                y0,
                cell,
                ns,
                j_lo,
                ny,
                law,
                a,
                b,
                c_,
                p0,
                gmax,
                los,
                first,
                last,
                best,
                best_f,
                best_d2,
                ev_cell,
                ev_t,
                ev_p,
                counts,
            )
