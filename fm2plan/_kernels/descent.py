"""Geodesic descent on an arrival-time grid (numba kernel of :func:`fm2plan.numerics.fm2.geodesic`).

The kernel works in fractional *index* coordinates on a 3D array; a 2D problem is passed as a
``(nx, ny, 1)`` array. It validates nothing and allocates nothing: the wrapper passes the output
buffer and the iteration cap.

Status codes returned by :func:`_descend` (shared with the wrapper):

``ARRIVED``
    the point came within one cell (max-norm, index units) of the goal, with a straight segment
    to it on finite cells.
``CAP``
    the iteration cap was reached.
``STUCK``
    the discrete fallback found a cell with no lower finite face neighbour away from the goal
    (a second source, or a corrupt ``D``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fm2plan._kernels.config import JIT

ARRIVED = 0
CAP = 1
STUCK = 2

_STALL_MAX = 3  # continuous steps without a decrease of the interpolated D before a discrete step
_NEAR = 3.0  # max-norm distance (cells) to the goal within which a straight finish may be taken


@njit(**JIT)
def _dist2(i, j, k, goal, h):
    """Squared metric distance from node (i, j, k) to an index point."""
    a = (i - goal[0]) * h[0]
    b = (j - goal[1]) * h[1]
    c = (k - goal[2]) * h[2]
    return a * a + b * b + c * c


@njit(**JIT)
def _segment_ok(D, a, b):
    """True when every point of the segment a-b (index coordinates), sampled every 0.1 cell,
    has a nearest node with finite D."""
    m = 0.0
    for ax in range(3):
        m = max(m, abs(b[ax] - a[ax]))
    ns = int(np.ceil(m / 0.1)) + 1
    for t in range(ns + 1):
        f = t / ns
        i = _nearest(a[0] + f * (b[0] - a[0]), D.shape[0])
        j = _nearest(a[1] + f * (b[1] - a[1]), D.shape[1])
        k = _nearest(a[2] + f * (b[2] - a[2]), D.shape[2])
        if not np.isfinite(D[i, j, k]):
            return False
    return True


@njit(**JIT)
def _append_segment(out, n, a, b, h, steplen):
    """Append points every ``steplen`` metres from a (excluded) towards b (excluded; the wrapper
    appends the goal), without overflowing ``out``. Returns the new row count."""
    L = 0.0
    for ax in range(3):
        L += ((b[ax] - a[ax]) * h[ax]) ** 2
    L = np.sqrt(L)
    ns = int(np.floor(L / steplen))
    for t in range(1, ns + 1):
        if n >= out.shape[0]:
            break
        f = t * steplen / L
        if f >= 1.0:
            break
        for ax in range(3):
            out[n, ax] = a[ax] + f * (b[ax] - a[ax])
        n += 1
    return n


@njit(**JIT)
def _node_gradient(D, h, i, j, k, g):
    """Metric gradient of ``D`` at node (i, j, k) into ``g``: central differences, one-sided
    next to infinite (unreached or obstacle) neighbours or the border, 0 when neither side is finite."""
    n0, n1, n2 = D.shape
    c = D[i, j, k]
    for a in range(3):
        lo = np.inf
        hi = np.inf
        if a == 0:
            if i > 0:
                lo = D[i - 1, j, k]
            if i < n0 - 1:
                hi = D[i + 1, j, k]
        elif a == 1:
            if j > 0:
                lo = D[i, j - 1, k]
            if j < n1 - 1:
                hi = D[i, j + 1, k]
        else:
            if k > 0:
                lo = D[i, j, k - 1]
            if k < n2 - 1:
                hi = D[i, j, k + 1]
        flo = np.isfinite(lo)
        fhi = np.isfinite(hi)
        if flo and fhi:
            g[a] = (hi - lo) / (2.0 * h[a])
        elif fhi:
            g[a] = (hi - c) / h[a]
        elif flo:
            g[a] = (c - lo) / h[a]
        else:
            g[a] = 0.0


@njit(**JIT)
def _corner(p, n):
    """Lower corner index and fraction of a coordinate in an axis of ``n`` nodes."""
    if n == 1:
        return 0, 0.0
    i0 = int(np.floor(p))
    if i0 < 0:
        i0 = 0
    if i0 > n - 2:
        i0 = n - 2
    f = p - i0
    if f < 0.0:
        f = 0.0
    if f > 1.0:
        f = 1.0
    return i0, f


@njit(**JIT)
def _gradient(D, h, p, g, gn):
    """Multilinear interpolation at index point ``p`` of the node gradients of the finite corners,
    weights renormalised over them. Writes ``g``; returns False when no corner is finite."""
    n0, n1, n2 = D.shape
    i0, fx = _corner(p[0], n0)
    j0, fy = _corner(p[1], n1)
    k0, fz = _corner(p[2], n2)
    g[0] = 0.0
    g[1] = 0.0
    g[2] = 0.0
    wsum = 0.0
    for di in range(2):
        wx = fx if di == 1 else 1.0 - fx
        if wx == 0.0:
            continue
        for dj in range(2):
            wy = fy if dj == 1 else 1.0 - fy
            if wy == 0.0:
                continue
            for dk in range(2):
                wz = fz if dk == 1 else 1.0 - fz
                if wz == 0.0:
                    continue
                i = i0 + di
                j = j0 + dj
                k = k0 + dk
                if not np.isfinite(D[i, j, k]):
                    continue
                w = wx * wy * wz
                _node_gradient(D, h, i, j, k, gn)
                g[0] += w * gn[0]
                g[1] += w * gn[1]
                g[2] += w * gn[2]
                wsum += w
    if wsum == 0.0:
        return False
    g[0] /= wsum
    g[1] /= wsum
    g[2] /= wsum
    return True


@njit(**JIT)
def _interp(D, p):
    """Multilinear interpolation of ``D`` at ``p`` over the finite corners (inf if none)."""
    n0, n1, n2 = D.shape
    i0, fx = _corner(p[0], n0)
    j0, fy = _corner(p[1], n1)
    k0, fz = _corner(p[2], n2)
    s = 0.0
    wsum = 0.0
    for di in range(2):
        wx = fx if di == 1 else 1.0 - fx
        if wx == 0.0:
            continue
        for dj in range(2):
            wy = fy if dj == 1 else 1.0 - fy
            if wy == 0.0:
                continue
            for dk in range(2):
                wz = fz if dk == 1 else 1.0 - fz
                if wz == 0.0:
                    continue
                v = D[i0 + di, j0 + dj, k0 + dk]
                if not np.isfinite(v):
                    continue
                w = wx * wy * wz
                s += w * v
                wsum += w
    if wsum == 0.0:
        return np.inf
    return s / wsum


@njit(**JIT)
def _nearest(p, n):
    """Nearest node index of a coordinate, clipped to [0, n - 1]."""
    i = int(np.floor(p + 0.5))
    if i < 0:
        i = 0
    if i > n - 1:
        i = n - 1
    return i


@njit(**JIT)
def _direction(D, h, p, steplen, d, g, gn):
    """Index-space displacement of metric length ``steplen`` along -grad D at ``p`` into ``d``.
    Returns False on a plateau or where no corner is finite."""
    if not _gradient(D, h, p, g, gn):
        return False
    norm = np.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
    if not (norm > 0.0) or not np.isfinite(norm):
        return False
    for a in range(3):
        d[a] = -g[a] / norm * steplen / h[a]
    return True


@njit(**JIT)
def _clip(p, shape):
    for a in range(3):
        if p[a] < 0.0:
            p[a] = 0.0
        if p[a] > shape[a] - 1.0:
            p[a] = shape[a] - 1.0


@njit(**JIT)
def _descend(D, h, start, goal, steplen, max_iter, out):
    """Descend ``D`` from ``start`` to ``goal`` (index coordinates, float64[3]).

    Parameters
    ----------
    D : float64[:, :, :]
        Arrival time, inf where unreached or an obstacle.
    h : float64[3]
        Spacing per axis, metres.
    start, goal : float64[3]
        Index coordinates.
    steplen : float
        Metric length of one continuous step, metres.
    max_iter : int
        Iteration cap; ``out`` has at least ``max_iter + 1`` rows.
    out : float64[:, 3]
        Output buffer of index coordinates; row 0 receives ``start``.

    Returns
    -------
    n : int
        Rows of ``out`` written (the goal itself is not appended).
    status : int
        ``ARRIVED``, ``CAP`` or ``STUCK``.

    Notes
    -----
    Each iteration: (1) stop if within one cell (max-norm) of the goal and the straight segment
    to it stays on finite cells; (2) Heun step: d1 at p,
    d2 at p + d1, r = p + (d1 + d2) / 2, each of metric length ``steplen`` along the normalised
    negative gradient of the interpolated node gradients; (3) accept r if its nearest node is
    finite, counting a stall when the interpolated D did not decrease below the best seen;
    (4) on a plateau, a rejected step or after ``_STALL_MAX`` stalls, take a discrete step to
    the finite face neighbour with the least D of the nearest finite node (FMM guarantees one
    lower than the node itself unless the node is a source), and keep to discrete steps until
    D is below the least seen: the least D seen falls between any two continuous phases, which
    makes arrival certain.
    """
    shape = D.shape
    p = start.copy()
    q = np.empty(3)
    r = np.empty(3)
    d1 = np.empty(3)
    d2 = np.empty(3)
    g = np.empty(3)
    gn = np.empty(3)
    for a in range(3):
        out[0, a] = p[a]
    n = 1
    best = _interp(D, p)
    stall = 0
    for _ in range(max_iter):
        if (
            abs(p[0] - goal[0]) <= 1.0
            and abs(p[1] - goal[1]) <= 1.0
            and abs(p[2] - goal[2]) <= 1.0
            and _segment_ok(D, p, goal)
        ):
            return n, ARRIVED
        moved = False
        if stall < _STALL_MAX and _direction(D, h, p, steplen, d1, g, gn):
            for a in range(3):
                q[a] = p[a] + d1[a]
            _clip(q, shape)
            if _direction(D, h, q, steplen, d2, g, gn):
                for a in range(3):
                    r[a] = p[a] + 0.5 * (d1[a] + d2[a])
            else:
                for a in range(3):
                    r[a] = q[a]
            _clip(r, shape)
            ri = _nearest(r[0], shape[0])
            rj = _nearest(r[1], shape[1])
            rk = _nearest(r[2], shape[2])
            if np.isfinite(D[ri, rj, rk]):
                dr = _interp(D, r)
                if dr < best:
                    best = dr
                    stall = 0
                else:
                    stall += 1
                for a in range(3):
                    p[a] = r[a]
                moved = True
        if not moved:
            # discrete fallback from the nearest finite node
            ci = _nearest(p[0], shape[0])
            cj = _nearest(p[1], shape[1])
            ck = _nearest(p[2], shape[2])
            if not np.isfinite(D[ci, cj, ck]):
                # least finite corner of the enclosing cell
                i0, fx = _corner(p[0], shape[0])
                j0, fy = _corner(p[1], shape[1])
                k0, fz = _corner(p[2], shape[2])
                bestc = np.inf
                for di in range(2 if shape[0] > 1 else 1):
                    for dj in range(2 if shape[1] > 1 else 1):
                        for dk in range(2 if shape[2] > 1 else 1):
                            v = D[i0 + di, j0 + dj, k0 + dk]
                            if v < bestc:
                                bestc = v
                                ci = i0 + di
                                cj = j0 + dj
                                ck = k0 + dk
                if not np.isfinite(bestc):
                    return n, STUCK
            dc = D[ci, cj, ck]
            bi = ci
            bj = cj
            bk = ck
            bv = dc
            for a in range(3):
                for s in range(-1, 2, 2):
                    ni = ci + s if a == 0 else ci
                    nj = cj + s if a == 1 else cj
                    nk = ck + s if a == 2 else ck
                    if ni < 0 or nj < 0 or nk < 0:
                        continue
                    if ni >= shape[0] or nj >= shape[1] or nk >= shape[2]:
                        continue
                    v = D[ni, nj, nk]
                    if v < bv:
                        bv = v
                        bi = ni
                        bj = nj
                        bk = nk
            if bi == ci and bj == cj and bk == ck:
                # plateau: an equal face neighbour nearer to the goal
                dg = _dist2(ci, cj, ck, goal, h)
                for a in range(3):
                    for s in range(-1, 2, 2):
                        ni = ci + s if a == 0 else ci
                        nj = cj + s if a == 1 else cj
                        nk = ck + s if a == 2 else ck
                        if ni < 0 or nj < 0 or nk < 0:
                            continue
                        if ni >= shape[0] or nj >= shape[1] or nk >= shape[2]:
                            continue
                        if D[ni, nj, nk] == dc:
                            dn = _dist2(ni, nj, nk, goal, h)
                            if dn < dg:
                                dg = dn
                                bi = ni
                                bj = nj
                                bk = nk
            if bi == ci and bj == cj and bk == ck:
                # a local minimum of D: a source, or an artefact of the start band next to the
                # goal; finish on the straight segment when it stays on finite cells
                if (
                    abs(p[0] - goal[0]) <= _NEAR
                    and abs(p[1] - goal[1]) <= _NEAR
                    and abs(p[2] - goal[2]) <= _NEAR
                    and _segment_ok(D, p, goal)
                ):
                    return _append_segment(out, n, p, goal, h, steplen), ARRIVED
                return n, STUCK
            p[0] = bi
            p[1] = bj
            p[2] = bk
            # back to continuous steps only below the best D seen: otherwise they could climb
            # back to where the stall began and cycle until the cap
            if bv < best:
                best = bv
                stall = 0
        for a in range(3):
            out[n, a] = p[a]
        n += 1
    return n, CAP
