"""Fast Marching kernels (Sethian 1996): 2D and 3D, first- and second-order upwind schemes.

Everything works on **flat** (C-order) cell indices of a grid padded to three axes
``(n0, n1, n2)`` (``n2 = 1`` in 2D) with strides ``(n1*n2, n2, 1)``. Cell coordinates are
recovered once per frozen cell (two integer divisions); the coordinates of its neighbours follow
without further division, which is all the bounds checks need.

The kernels validate nothing and allocate only the heap: :mod:`fm2plan.fmm` coerces, validates
and allocates ``T`` (float64, ``inf``) and ``state`` (int8) and calls them.

Cell states (low two bits of ``state``) are shared with the wrapper:

``FAR``     not yet reached; may be computed.
``TRIAL``   in the narrow band with a tentative value (an upper bound).
``FROZEN``  final.
``OUT``     never computed or read: speed 0 (obstacle) or outside the mask.

Bit ``STOP`` (4) flags the cells of ``stop_at``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fm2plan._kernels.config import JIT
from fm2plan._kernels.heap import heap_pop, heap_push, heap_reserve

FAR = 0
TRIAL = 1
FROZEN = 2
OUT = 3
LOW = 3  # mask of the state bits
STOP = 4
BAND = 8  # start-band cell: only first-order updates may lower it
KEEP = STOP | BAND  # flag bits carried across state changes

INF = np.inf


@njit(**JIT)
def init_state_all(speed, state):
    """Fill ``state`` from ``speed`` for every cell: FAR where ``speed > 0``, OUT where ``0``.

    Returns the first flat index whose speed is negative or not finite, or -1.
    """
    for i in range(speed.shape[0]):
        f = speed[i]
        if f > 0.0 and f < INF:
            state[i] = FAR
        elif f == 0.0:
            state[i] = OUT
        else:
            return i
    return -1


@njit(**JIT)
def init_state_masked(speed, cells, state):
    """As :func:`init_state_all` for the listed ``cells`` only (``state`` is OUT elsewhere)."""
    for k in range(cells.shape[0]):
        i = cells[k]
        f = speed[i]
        if f > 0.0 and f < INF:
            state[i] = FAR
        elif f == 0.0:
            state[i] = OUT
        else:
            return i
    return -1


@njit(**JIT)
def _axis(n, c, size, s, T, state, order):
    """Upwind values along one axis for cell ``n`` at coordinate ``c`` (stride ``s``).

    Returns ``(t1, t2)``: ``t1`` the smaller frozen face neighbour (``inf`` if none) and ``t2``
    the frozen cell beyond it on the same side (``inf`` if none or if ``order == 1``).
    """
    t1 = INF
    t2 = INF
    if c > 0:
        m = n - s
        if (state[m] & LOW) == FROZEN:
            t1 = T[m]
            if order == 2 and c > 1:
                mm = m - s
                if (state[mm] & LOW) == FROZEN:
                    t2 = T[mm]
    if c < size - 1:
        m = n + s
        if (state[m] & LOW) == FROZEN:
            tp = T[m]
            if tp < t1:
                t1 = tp
                t2 = INF
                if order == 2 and c < size - 2:
                    mm = m + s
                    if (state[mm] & LOW) == FROZEN:
                        t2 = T[mm]
    return t1, t2


@njit(**JIT)
def _solve(va, ka, vb, kb, vc, kc, rhs):
    """Solve ``sum_k k_i (t - v_i)^2 = rhs`` over the upwind axes ``v_i < t``.

    The axes are added in increasing order of ``v`` (an axis whose value is not below the
    current solution does not take part). The quadratic is solved in ``u = t - min(v)`` to keep
    precision when ``t`` is large. Returns ``-1.0`` when the discriminant is negative (only
    possible for the second-order coefficients), ``inf`` when no axis has a value.
    """
    if vb < va:
        va, ka, vb, kb = vb, kb, va, ka
    if vc < vb:
        vb, kb, vc, kc = vc, kc, vb, kb
        if vb < va:
            va, ka, vb, kb = vb, kb, va, ka
    if va == INF:
        return INF
    u = np.sqrt(rhs / ka)
    db = vb - va
    if db < u:
        a = ka + kb
        b = kb * db
        cc = kb * db * db - rhs
        d = b * b - a * cc
        if d < 0.0:
            return -1.0
        u = (b + np.sqrt(d)) / a
        dc = vc - va
        if dc < u:
            a += kc
            b += kc * dc
            cc += kc * dc * dc
            d = b * b - a * cc
            if d < 0.0:
                return -1.0
            u = (b + np.sqrt(d)) / a
    return va + u


@njit(**JIT)
def _value(n, c0, c1, c2, tcur, T, state, speed, sstride, n0, n1, n2, s0, s1, k0, k1, k2, ndim, order):
    """Tentative arrival time of cell ``n`` (coordinates ``c0, c1, c2``) from its frozen neighbours.

    Second order uses ``(4 t1 - t2) / 3`` with coefficient ``9/4 / h^2`` on every axis where the
    two upwind cells are frozen and ``t2 <= t1``, first order elsewhere. The second-order result is
    kept only if it exists, is not below ``tcur`` (the value just frozen, which bounds every
    frozen value from above: causality) and is not above ``t1 + h / F`` on any axis (the
    first-order one-sided step); otherwise the cell falls back to the first-order update.
    """
    f = speed[n * sstride]
    rhs = 1.0 / (f * f)
    a0, b0 = _axis(n, c0, n0, s0, T, state, order)
    a1, b1 = _axis(n, c1, n1, s1, T, state, order)
    if ndim == 3:
        a2, b2 = _axis(n, c2, n2, 1, T, state, order)
    else:
        a2 = INF
        b2 = INF
    if order == 2 and (b0 < INF or b1 < INF or b2 < INF):
        v0, q0 = a0, k0
        v1, q1 = a1, k1
        v2, q2 = a2, k2
        if b0 < INF and b0 <= a0:
            v0 = (4.0 * a0 - b0) / 3.0
            q0 = 2.25 * k0
        if b1 < INF and b1 <= a1:
            v1 = (4.0 * a1 - b1) / 3.0
            q1 = 2.25 * k1
        if b2 < INF and b2 <= a2:
            v2 = (4.0 * a2 - b2) / 3.0
            q2 = 2.25 * k2
        t = _solve(v0, q0, v1, q1, v2, q2, rhs)
        if t >= tcur:
            # Never above the one-sided first-order step from any upwind neighbour: this keeps
            # T below the 4-connected Dijkstra distance and guards against second-order
            # stencils that straddle a sharp change of speed.
            g = np.sqrt(rhs)
            bound = min(a0 + g / np.sqrt(k0), a1 + g / np.sqrt(k1), a2 + g / np.sqrt(k2))
            if t <= bound:
                return t
    return _solve(a0, k0, a1, k1, a2, k2, rhs)


@njit(**JIT)
def _relax(n, c0, c1, c2, tcur, T, state, speed, sstride, n0, n1, n2, s0, s1, k0, k1, k2,
           ndim, order, keys, cells, hn):
    st = state[n]
    if (st & LOW) >= FROZEN:
        return hn
    if st & BAND:
        order = 1
    t = _value(n, c0, c1, c2, tcur, T, state, speed, sstride, n0, n1, n2, s0, s1, k0, k1, k2,
               ndim, order)
    if t < T[n]:
        T[n] = t
        state[n] = (st & KEEP) | TRIAL
        hn = heap_push(keys, cells, hn, t, n)
    return hn


@njit(**JIT)
def _start_band(sources, radius, T, state, speed, sstride, n0, n1, n2, h0, h1, h2, ndim,
                keys, cells, hn):
    """Give the cells near each source the straight-line time ``|d| (1/F_s + 1/F) / 2``.

    The band is the Chebyshev ball of the largest radius ``<= radius`` (at least 1) over which the
    speed equals the source speed, where the value is exact; with radius 1 in a varying speed
    it is the trapezoidal approximation. A cell gets the value only if every cell of the box
    spanned by it and the source may be computed (no shortcut through obstacle corners or
    around the mask). Sources whose face neighbours are all sources or OUT (the inside of an
    obstacle blob in :func:`fm2plan.fmm.distance`) are skipped. Band cells become TRIAL with the
    BAND bit: the marcher may still lower them, but only with a first-order update.
    """
    s0 = n1 * n2
    s1 = n2
    for k in range(sources.shape[0]):
        i = sources[k]
        c0 = i // s0
        rem = i - c0 * s0
        c1 = rem // s1
        c2 = rem - c1 * s1
        # Skip sources with no computable non-source face neighbour.
        useful = False
        for a in range(ndim):
            if a == 0:
                cc, size, s = c0, n0, s0
            elif a == 1:
                cc, size, s = c1, n1, s1
            else:
                cc, size, s = c2, n2, 1
            if cc > 0 and (state[i - s] & LOW) != OUT and T[i - s] != 0.0:
                useful = True
            if cc < size - 1 and (state[i + s] & LOW) != OUT and T[i + s] != 0.0:
                useful = True
        if not useful:
            continue
        # Largest radius (at least 1) over which the speed equals the source speed: straight
        # lines are the rays only in a uniform medium.
        fs = speed[i * sstride]
        rad = radius
        if sstride != 0:
            for r in range(2, radius + 1):
                uniform = True
                r3 = r if ndim == 3 else 0
                for d0 in range(max(c0 - r, 0), min(c0 + r, n0 - 1) + 1):
                    for d1 in range(max(c1 - r, 0), min(c1 + r, n1 - 1) + 1):
                        for d2 in range(max(c2 - r3, 0), min(c2 + r3, n2 - 1) + 1):
                            n = d0 * s0 + d1 * s1 + d2
                            if (state[n] & LOW) != OUT and speed[n] != fs:
                                uniform = False
                if not uniform:
                    rad = r - 1
                    break
        r2 = rad if ndim == 3 else 0
        for o0 in range(-rad, rad + 1):
            d0 = c0 + o0
            if d0 < 0 or d0 >= n0:
                continue
            for o1 in range(-rad, rad + 1):
                d1 = c1 + o1
                if d1 < 0 or d1 >= n1:
                    continue
                for o2 in range(-r2, r2 + 1):
                    d2 = c2 + o2
                    if d2 < 0 or d2 >= n2:
                        continue
                    if o0 == 0 and o1 == 0 and o2 == 0:
                        continue
                    n = d0 * s0 + d1 * s1 + d2
                    st = state[n]
                    if (st & LOW) >= FROZEN:
                        continue
                    dist = np.sqrt((o0 * h0) ** 2 + (o1 * h1) ** 2 + (o2 * h2) ** 2)
                    t = dist * 0.5 * (1.0 / speed[i * sstride] + 1.0 / speed[n * sstride])
                    if t >= T[n]:
                        continue
                    ok = True
                    for e0 in range(min(c0, d0), max(c0, d0) + 1):
                        for e1 in range(min(c1, d1), max(c1, d1) + 1):
                            for e2 in range(min(c2, d2), max(c2, d2) + 1):
                                if (state[e0 * s0 + e1 * s1 + e2] & LOW) == OUT:
                                    ok = False
                    if not ok:
                        continue
                    T[n] = t
                    state[n] = (st & STOP) | BAND | TRIAL
                    keys, cells = heap_reserve(keys, cells, hn, 1)
                    hn = heap_push(keys, cells, hn, t, n)
    return keys, cells, hn


@njit(**JIT)
def march(T, state, speed, sstride, shape, spacing, ndim, order, sources, radius, nstop):
    """Fast Marching from ``sources`` over the cells whose state is not OUT.

    Parameters
    ----------
    T : ndarray, shape (N,), float64
        Arrival times, ``inf`` on entry; written in place (seconds if speed is in m/s).
    state : ndarray, shape (N,), int8
        FAR / OUT per cell (plus the STOP bit); written in place.
    speed : ndarray, shape (N,) or (1,), float64
        Speed per cell, read at ``speed[i * sstride]`` (``sstride = 0`` for a constant speed).
    sstride : int
        1 for a speed per cell, 0 for one constant speed.
    shape : ndarray, shape (3,), int64
        Grid shape padded with 1 to three axes.
    spacing : ndarray, shape (3,), float64
        Cell size per axis, metres.
    ndim : int
        2 or 3.
    order : int
        1 or 2.
    sources : ndarray, shape (k,), int64
        Flat indices of the source cells (not OUT).
    radius : int
        Chebyshev radius of the exact start band (0 for none).
    nstop : int
        Number of cells carrying the STOP bit; the march ends when all are frozen (0: never).

    Returns
    -------
    int
        Number of frozen cells.

    Notes
    -----
    1. Sources get ``T = 0`` and the start band its exact values; all become TRIAL in the heap.
    2. Pop the smallest TRIAL cell (skipping stale entries of already frozen cells) and freeze it.
    3. Recompute every non-frozen computable face neighbour from its frozen neighbours
       (:func:`_value`) and push it if its value dropped.
    4. When the march stops early, the remaining TRIAL cells go back to ``inf``.
    """
    n0 = shape[0]
    n1 = shape[1]
    n2 = shape[2]
    s0 = n1 * n2
    s1 = n2
    h0 = spacing[0]
    h1 = spacing[1]
    h2 = spacing[2]
    k0 = 1.0 / (h0 * h0)
    k1 = 1.0 / (h1 * h1)
    k2 = 1.0 / (h2 * h2)
    cap = 1024
    while cap < 4 * sources.shape[0] + 64:
        cap *= 2
    keys = np.empty(cap, dtype=np.float64)
    cells = np.empty(cap, dtype=np.int64)
    hn = 0
    for k in range(sources.shape[0]):
        i = sources[k]
        if T[i] != 0.0:
            T[i] = 0.0
            state[i] = (state[i] & STOP) | TRIAL
            hn = heap_push(keys, cells, hn, 0.0, i)
    if radius > 0:
        keys, cells, hn = _start_band(sources, radius, T, state, speed, sstride, n0, n1, n2,
                                      h0, h1, h2, ndim, keys, cells, hn)
    frozen = 0
    stopped = False
    while hn > 0:
        tcur, i, hn = heap_pop(keys, cells, hn)
        st = state[i]
        if (st & LOW) == FROZEN:
            continue
        state[i] = (st & KEEP) | FROZEN
        frozen += 1
        if nstop > 0 and (st & STOP):
            nstop -= 1
            if nstop == 0:
                stopped = True
                break
        c0 = i // s0
        rem = i - c0 * s0
        c1 = rem // s1
        c2 = rem - c1 * s1
        if hn + 6 > keys.shape[0]:
            keys, cells = heap_reserve(keys, cells, hn, 6)
        if c0 > 0:
            hn = _relax(i - s0, c0 - 1, c1, c2, tcur, T, state, speed, sstride, n0, n1, n2,
                        s0, s1, k0, k1, k2, ndim, order, keys, cells, hn)
        if c0 < n0 - 1:
            hn = _relax(i + s0, c0 + 1, c1, c2, tcur, T, state, speed, sstride, n0, n1, n2,
                        s0, s1, k0, k1, k2, ndim, order, keys, cells, hn)
        if c1 > 0:
            hn = _relax(i - s1, c0, c1 - 1, c2, tcur, T, state, speed, sstride, n0, n1, n2,
                        s0, s1, k0, k1, k2, ndim, order, keys, cells, hn)
        if c1 < n1 - 1:
            hn = _relax(i + s1, c0, c1 + 1, c2, tcur, T, state, speed, sstride, n0, n1, n2,
                        s0, s1, k0, k1, k2, ndim, order, keys, cells, hn)
        if ndim == 3:
            if c2 > 0:
                hn = _relax(i - 1, c0, c1, c2 - 1, tcur, T, state, speed, sstride, n0, n1, n2,
                            s0, s1, k0, k1, k2, ndim, order, keys, cells, hn)
            if c2 < n2 - 1:
                hn = _relax(i + 1, c0, c1, c2 + 1, tcur, T, state, speed, sstride, n0, n1, n2,
                            s0, s1, k0, k1, k2, ndim, order, keys, cells, hn)
    if stopped:
        for k in range(hn):
            j = cells[k]
            st = state[j]
            if (st & LOW) == TRIAL:
                T[j] = INF
                state[j] = st & STOP
    return frozen
