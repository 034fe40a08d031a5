"""Fast Marching kernels (Sethian 1996): 2D and 3D, first- and second-order upwind schemes.

Everything works on **flat** (C-order) cell indices of a grid padded to three axes
``(n0, n1, n2)`` (``n2 = 1`` in 2D) with strides ``(n1*n2, n2, 1)``. Cell coordinates are
recovered once per frozen cell (by a float reciprocal, corrected to be exact); the coordinates of
its neighbours follow without division, which is all the bounds checks need.

The kernels validate nothing and allocate only the heap (an indexed 8-ary heap, see
:mod:`fm2plan._kernels.heap`, whose position index lives in the high bits of ``state``) and a
small buffer of the cells frozen together:
:mod:`fm2plan.numerics.fmm` coerces, validates and allocates ``T`` (float64, ``inf``) and ``state``
(int32) and calls them. Flat indices must be below 2**31, the heap (the front) below 2**27
entries.

Speed-ups over a textbook implementation, all exact (same numbers): one function per
(dimension, order) with the neighbour update inlined (numba calls with array arguments are
costly: an ``inline="always"`` helper taking arrays still pays reference counting per call and
was 2.5x slower), decrease-key instead of duplicate entries, a bottom-up pop, the heap position
stored in the state word (one cache line fewer per cell touched), a scalar speed when the speed
is uniform, and a software prefetch of the neighbourhood of the next cell to freeze (the front of
a large grid does not fit in cache; consecutive pops are far apart along it). During the march
``T`` holds **frozen values only** (``inf`` elsewhere; a TRIAL cell's tentative value is its heap
key): the upwind value along an axis is then ``min(T[n - s], T[n + s])`` with no look at the
state of those cells (a third of the loads of the update), the axes are unrolled into scalars,
and the neighbours are visited in memory order.

The pop is the costly part (about half the time on the 550x550x40 race): each level of its walk
down the heap loads a line of keys and writes the state word of a cell far away in memory.
Issue 15 made the march 20-30 % faster, still exact (the same heap, the same order of pops, the
same numbers): the smallest of 8 children by a tournament of selects marked unpredictable (a chain
of 7 dependent compares before, and a coin-flip branch where LLVM had made one), keys aligned so
that 8 siblings share one cache line, a heap move *writing* the state word of a plain entry
instead of reading and rewriting it (a store does not stall the pipeline on a cache miss; the
few cells with flags are marked by a complemented heap entry, see :mod:`fm2plan._kernels.heap`),
and unsigned indices in the hot loop (``_U``: no negative-index wraparound code).

Variants tried and dropped are in ``docs/decisions.md`` (fm2plan._kernels.fmm).

Cell states (low two bits of ``state``) are shared with the wrapper:

``FAR``     not yet reached; may be computed.
``TRIAL``   in the narrow band with a tentative value (an upper bound).
``FROZEN``  final; also a fixed source waiting in the heap (no update may change it).
``OUT``     never computed or read: speed 0 (obstacle) or outside the mask.

Bit ``STOP`` (4) flags the cells of ``stop_at``, bit ``BAND`` (8) the cells of the exact start
band (which only a first-order update may lower); bits 4 and up hold the heap position of a
TRIAL cell.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from fm2plan._kernels.config import JIT
from fm2plan._kernels.heap import (
    TRIAL,
    heap_alloc,
    heap_reserve,
    iheap_sift_up,
    set_pos,
)

OUT = 0  # zero, so that np.zeros (lazily zeroed pages) marks every cell outside a mask for free
FROZEN = 1  # OUT and FROZEN below FAR: "nothing to compute" is one comparison, low < FAR
FAR = 2
# TRIAL = 3 (imported from fm2plan._kernels.heap, which writes it into the state words it moves)
LOW = 3  # mask of the state bits
STOP = 4
BAND = 8  # start-band cell: only first-order updates may lower it
KEEP = STOP | BAND  # flag bits carried across state changes
POS_SHIFT = 4  # bits 4..30 of a TRIAL cell's state: its position in the heap
MAX_HEAP = 1 << 27

INF = np.inf
# Relative difference under which two values count as equal at order 2 (the cells frozen as one
# batch; the stencil's choices: which side, whether t2 <= t1; causality; the t1 + h/F bound): far
# above rounding, far below the scheme's error.
TIE = 1e-10
# Indexing with an unsigned integer skips numba's negative-index wraparound (three instructions per
# access); the hot loop's indices are all non-negative.
_U = np.uint64


@intrinsic
def _prefetch(typingctx, arr, idx):
    """Hint the CPU to load the cache line of ``arr[idx]`` (LLVM ``llvm.prefetch``; no fault)."""
    sig = types.void(arr, idx)

    def codegen(context, builder, signature, args):
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(
            context, builder, aryty, ary, [args[1]], wraparound=False, boundscheck=False
        )
        i8p = builder.bitcast(ptr, ir.IntType(8).as_pointer())
        i32 = ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [i8p.type, i32, i32, i32])
        fn = builder.module.declare_intrinsic("llvm.prefetch", [i8p.type], fnty)
        # read, high temporal locality, data cache
        builder.call(fn, [i8p, ir.Constant(i32, 0), ir.Constant(i32, 3), ir.Constant(i32, 1)])
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _pick(typingctx, a, b, ia, ib):
    """``(b, ib)`` if ``b < a`` else ``(a, ia)``, by selects marked unpredictable (no branch).

    The heap's comparisons are coin flips: a branch mispredicts half the time, and without the
    mark LLVM turns some of these selects back into branches.
    """
    sig = types.Tuple((types.float64, types.int64))(types.float64, types.float64, types.int64, types.int64)

    def codegen(context, builder, signature, args):
        x, y, ix, iy = args
        less = builder.fcmp_ordered("<", y, x)
        value = builder.select(less, y, x)
        index = builder.select(less, iy, ix)
        mark = builder.module.add_metadata([])
        value.set_metadata("unpredictable", mark)
        index.set_metadata("unpredictable", mark)
        return context.make_tuple(builder, signature.return_type, [value, index])

    return sig, codegen


@njit(**JIT)
def init_state_all(speed, state):
    """Fill ``state`` from ``speed`` for every cell: FAR where ``speed > 0``, OUT where ``0``.

    Returns ``(bad, uniform, value)``: the first flat index whose speed is negative or not finite
    (or -1), whether all positive speeds are equal, and the first positive speed (0 if none).
    A uniform speed lets the march read one scalar instead of the speed array.

    The main pass has no early exit (selects and or-reductions only, so it vectorises); only
    when some speed is bad does a second pass look for the first one.
    """
    n = speed.shape[0]
    value = 0.0
    for i in range(n):
        f = speed[i]
        if f != 0.0:
            if f > 0.0 and f < INF:
                value = f
            break
    bad = False
    mixed = False
    for i in range(n):
        f = speed[i]
        state[i] = FAR if f > 0.0 else OUT
        bad |= not (f >= 0.0 and f < INF)
        mixed |= f != value and f != 0.0
    if bad:
        for i in range(n):
            f = speed[i]
            if not (f >= 0.0 and f < INF):
                return i, False, value
    return -1, not mixed, value


@njit(**JIT)
def init_state_masked(speed, cells, state):
    """As :func:`init_state_all` for the listed ``cells`` only (``state`` is OUT elsewhere)."""
    value = 0.0
    uniform = True
    for k in range(cells.shape[0]):
        i = cells[k]
        f = speed[i]
        if f > 0.0 and f < INF:
            state[i] = FAR
            if value == 0.0:
                value = f
            elif f != value:
                uniform = False
        elif f == 0.0:
            state[i] = OUT
        else:
            return i, False, value
    return -1, uniform, value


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
    db = vb - va
    if db * db * ka >= rhs:  # db >= sqrt(rhs / ka), or vb is inf: one axis only
        return va + np.sqrt(rhs / ka)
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
def _start_band(sources, radius, T, state, speed, sstride, n0, n1, n2, h0, h1, h2, ndim, keys, cells, hn):
    """Give the cells near each source the straight-line time ``|d| (1/F_s + 1/F) / 2``.

    The band is the Chebyshev ball of the largest radius ``<= radius`` (at least 1) over which the
    speed equals the source speed, where the value is exact; with radius 1 in a varying speed
    it is the trapezoidal approximation. A cell gets the value only if every cell of the box
    spanned by it and the source may be computed (no shortcut through obstacle corners or
    around the mask). Sources whose face neighbours are all sources or OUT (the inside of an
    obstacle blob in :func:`fm2plan.numerics.fmm.distance`) are skipped. Band cells become TRIAL with the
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
        # With no OUT cell in the ball, every straight segment from the source is clear: the
        # per-cell box check below (O(rad^ndim) each) is then skipped.
        clear = True
        for d0 in range(max(c0 - rad, 0), min(c0 + rad, n0 - 1) + 1):
            for d1 in range(max(c1 - rad, 0), min(c1 + rad, n1 - 1) + 1):
                for d2 in range(max(c2 - r2, 0), min(c2 + r2, n2 - 1) + 1):
                    if (state[d0 * s0 + d1 * s1 + d2] & LOW) == OUT:
                        clear = False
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
                    if (st & LOW) < FAR:  # FROZEN or OUT
                        continue
                    dist = np.sqrt((o0 * h0) ** 2 + (o1 * h1) ** 2 + (o2 * h2) ** 2)
                    t = dist * 0.5 * (1.0 / speed[i * sstride] + 1.0 / speed[n * sstride])
                    if t >= T[n]:
                        continue
                    if not clear:
                        ok = True
                        for e0 in range(min(c0, d0), max(c0, d0) + 1):
                            for e1 in range(min(c1, d1), max(c1, d1) + 1):
                                for e2 in range(min(c2, d2), max(c2, d2) + 1):
                                    if (state[e0 * s0 + e1 * s1 + e2] & LOW) == OUT:
                                        ok = False
                        if not ok:
                            continue
                    T[n] = t
                    flags = (st & STOP) | BAND | TRIAL
                    if (st & LOW) == TRIAL:
                        iheap_sift_up(keys, cells, state, st >> POS_SHIFT, t, n, flags)
                    else:
                        keys, cells = heap_reserve(keys, cells, hn, 1)
                        iheap_sift_up(keys, cells, state, hn, t, n, flags)
                        hn += 1
    return keys, cells, hn


def _make_march(NDIM, ORDER):
    """Compile-time specialisation of the march for one dimension and scheme order.

    ``NDIM`` and ``ORDER`` are closure constants, frozen by numba: the unused branches fold
    away. Each variant is compiled on first call and cached on disk like any other kernel.
    """

    @njit(**JIT)
    def _march(T, state, speed, sstride, shape, spacing, sources, values, radius, nstop, tmax):
        ndim = NDIM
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
        rhs0 = 1.0 / (speed[0] * speed[0])
        g0 = np.sqrt(rhs0)
        inv_s0 = 1.0 / s0
        inv_s1 = 1.0 / s1
        ncell = T.shape[0]
        cap = 1024
        while cap < 4 * sources.shape[0] + 64:
            cap *= 2
        keys, cells = heap_alloc(cap)
        hn = 0
        nval = values.shape[0]
        for k in range(sources.shape[0]):
            i = sources[k]
            if T[i] == INF:
                # A source is fixed: FROZEN in its state word while in the heap, so that no
                # update changes it; it only waits for its turn to be frozen.
                v = values[k] if nval > 0 else 0.0
                T[i] = v
                iheap_sift_up(keys, cells, state, hn, v, i, (state[i] & STOP) | FROZEN)
                hn += 1
        if radius > 0:
            keys, cells, hn = _start_band(
                sources, radius, T, state, speed, sstride, n0, n1, n2, h0, h1, h2, ndim, keys, cells, hn
            )
        # From here on T holds frozen values only (inf elsewhere); tentative values live in the
        # heap keys. Reading a neighbour's value then needs no look at its state.
        for k in range(hn):
            e = cells[k]
            T[e ^ (e >> 31)] = INF
        frozen = 0
        stopped = False
        # Cells frozen in the current batch, waiting for their neighbours to be recomputed.
        batch = np.empty(64, dtype=np.int64)
        nb = 0
        kb = 0
        while True:
            if kb == nb:
                # --- pop the next batch: the smallest entry and, at order 2, every entry equal
                # to it (to rounding), all frozen before any neighbour is recomputed, so that no
                # update sees one of two equal cells frozen and the other not ---
                if hn == 0:
                    break
                tfirst = keys[0]
                if tfirst > tmax:
                    stopped = True
                    break
                lim = tfirst + TIE * abs(tfirst)
                nb = 0
                kb = 0
                while True:
                    # --- pop the smallest entry (8-ary heap, inlined) ---
                    tcur = keys[0]
                    top = cells[0]
                    i = top ^ (top >> 31)  # ~top if complemented
                    hn -= 1
                    if hn > 0:
                        # Bottom-up: walk the hole down along the smallest children to a
                        # leaf, then sift the last entry up from there (it is large, so it
                        # rarely climbs far).
                        key = keys[_U(hn)]
                        cell = cells[_U(hn)]
                        p = 0
                        while True:
                            child = 8 * p + 1
                            if child + 7 < hn:
                                # Smallest of the 8 children by a tournament (depth 3 instead
                                # of a chain of 7 dependent compares); the right one wins only
                                # if strictly smaller, so ties go to the lowest index as in a
                                # left-to-right scan.
                                x01, j01 = _pick(keys[_U(child)], keys[_U(child + 1)], 0, 1)
                                x23, j23 = _pick(keys[_U(child + 2)], keys[_U(child + 3)], 2, 3)
                                x45, j45 = _pick(keys[_U(child + 4)], keys[_U(child + 5)], 4, 5)
                                x67, j67 = _pick(keys[_U(child + 6)], keys[_U(child + 7)], 6, 7)
                                x03, j03 = _pick(x01, x23, j01, j23)
                                x47, j47 = _pick(x45, x67, j45, j67)
                                bk, j = _pick(x03, x47, j03, j47)
                                best = child + j
                            elif child < hn:
                                best = child
                                for q in range(child + 1, hn):
                                    if keys[_U(q)] < keys[_U(best)]:
                                        best = q
                                bk = keys[_U(best)]
                            else:
                                break
                            keys[_U(p)] = bk
                            e = cells[_U(best)]
                            cells[_U(p)] = e
                            if e >= 0:  # plain: write the state word without reading it
                                state[_U(e)] = TRIAL | (p << POS_SHIFT)
                            else:
                                set_pos(state, e, p)
                            p = best
                        while p > 0:
                            parent = (p - 1) >> 3
                            pk = keys[_U(parent)]
                            if pk <= key:
                                break
                            keys[_U(p)] = pk
                            e = cells[_U(parent)]
                            cells[_U(p)] = e
                            if e >= 0:
                                state[_U(e)] = TRIAL | (p << POS_SHIFT)
                            else:
                                set_pos(state, e, p)
                            p = parent
                        keys[_U(p)] = key
                        cells[_U(p)] = cell
                        if cell >= 0:
                            state[_U(cell)] = TRIAL | (p << POS_SHIFT)
                        else:
                            set_pos(state, cell, p)
                        # The next cell to freeze is now on top: start loading its neighbourhood
                        # (rows or planes away in memory) while this one is processed. Only a hint.
                        j = cells[0]
                        j ^= j >> 31
                        _prefetch(state, j)
                        if ndim == 3:
                            if j >= s1:
                                _prefetch(T, j - s1)
                                _prefetch(state, j - s1)
                            if j + s1 < ncell:
                                _prefetch(T, j + s1)
                                _prefetch(state, j + s1)
                        if j >= s0:
                            _prefetch(T, j - s0)
                            _prefetch(state, j - s0)
                        if j + s0 < ncell:
                            _prefetch(T, j + s0)
                            _prefetch(state, j + s0)
                        if j >= 2 * s0:
                            _prefetch(T, j - 2 * s0)
                        if j + 2 * s0 < ncell:
                            _prefetch(T, j + 2 * s0)
                        if ndim == 3:
                            if j >= s0 + s1:
                                _prefetch(T, j - s0 - s1)
                                _prefetch(T, j - s0 + s1)
                            if j + s0 + s1 < ncell:
                                _prefetch(T, j + s0 - s1)
                                _prefetch(T, j + s0 + s1)
                            if j >= 2 * s1:
                                _prefetch(T, j - 2 * s1)
                            if j + 2 * s1 < ncell:
                                _prefetch(T, j + 2 * s1)
                        if sstride:
                            _prefetch(speed, j)
                    # --- freeze ---
                    T[_U(i)] = tcur
                    frozen += 1
                    if top >= 0:  # plain TRIAL: no flags to keep
                        state[_U(i)] = FROZEN
                    else:
                        st = state[_U(i)]
                        state[_U(i)] = (st & KEEP) | FROZEN
                        if nstop > 0 and (st & STOP):
                            nstop -= 1
                            if nstop == 0:
                                stopped = True
                                break
                    if nb == batch.shape[0]:
                        grown = np.empty(2 * nb, dtype=np.int64)
                        grown[:nb] = batch
                        batch = grown
                    batch[nb] = i
                    nb += 1
                    if ORDER == 1 or hn == 0 or keys[0] > lim:
                        break
                if stopped:
                    break
            i = batch[kb]
            kb += 1
            tcur = T[_U(i)]
            # Coordinates by a float reciprocal (an integer division costs ~40 cycles); exact
            # after the one-step correction since i < 2**31.
            c0 = int(i * inv_s0)
            if c0 * s0 > i:
                c0 -= 1
            elif (c0 + 1) * s0 <= i:
                c0 += 1
            rem = i - c0 * s0
            if ndim == 2:
                c1 = rem
                c2 = 0
            else:
                c1 = int(rem * inv_s1)
                if c1 * s1 > rem:
                    c1 -= 1
                elif (c1 + 1) * s1 <= rem:
                    c1 += 1
                c2 = rem - c1 * s1
            if hn + 6 > keys.shape[0]:
                if hn + 6 > MAX_HEAP:
                    return -1
                keys, cells = heap_reserve(keys, cells, hn, 6)
            # --- recompute the face neighbours, in memory order (axis 0 -, 1 -, 2 -, 2 +, ...),
            # and at order 2 the cell two steps away behind a frozen one ---
            for d in range(2 * ndim):
                m0 = c0
                m1 = c1
                m2 = c2
                if d == 0:
                    if c0 == 0:
                        continue
                    n = i - s0
                    m0 = c0 - 1
                elif d == 2 * ndim - 1:
                    if c0 == n0 - 1:
                        continue
                    n = i + s0
                    m0 = c0 + 1
                elif ndim == 2:
                    if d == 1:
                        if c1 == 0:
                            continue
                        n = i - 1
                        m1 = c1 - 1
                    else:
                        if c1 == n1 - 1:
                            continue
                        n = i + 1
                        m1 = c1 + 1
                elif d == 1:
                    if c1 == 0:
                        continue
                    n = i - s1
                    m1 = c1 - 1
                elif d == 2:
                    if c2 == 0:
                        continue
                    n = i - 1
                    m2 = c2 - 1
                elif d == 3:
                    if c2 == n2 - 1:
                        continue
                    n = i + 1
                    m2 = c2 + 1
                else:
                    if c1 == n1 - 1:
                        continue
                    n = i + s1
                    m1 = c1 + 1
                st = state[_U(n)]
                low = st & LOW
                if low < FAR:  # FROZEN or OUT
                    if ORDER == 1 or low == OUT:
                        continue
                    # n is frozen: the TRIAL cell beyond it (not of the start band) has both
                    # cells of its second-order stencil on this axis now (scikit-fmm updates it
                    # too). This cell can be its t2 only if not above n (to TIE), which froze
                    # first: only then can the update change anything, and only across a batch
                    # boundary (equal keys are frozen together). T of a fixed source still in
                    # the heap is inf.
                    tmid = T[_U(n)]
                    if tmid == INF or tmid < tcur - 2.0 * TIE * abs(tcur):
                        continue
                    m0 = 2 * m0 - c0
                    m1 = 2 * m1 - c1
                    m2 = 2 * m2 - c2
                    if m0 < 0 or m0 >= n0 or m1 < 0 or m1 >= n1 or m2 < 0 or m2 >= n2:
                        continue
                    n = 2 * n - i
                    if T[_U(n)] < INF:
                        continue
                    st = state[_U(n)]
                    if (st & (LOW | BAND)) != TRIAL:
                        continue
                    low = TRIAL
                o2 = ORDER == 2 and (st & BAND) == 0
                # Per axis the smaller frozen face neighbour a (inf if none) and, for order 2,
                # the frozen cell b beyond it (inf if none). T is inf off the frozen cells, so no
                # state is read.
                tm = T[_U(n - s0)] if m0 > 0 else INF
                tp = T[_U(n + s0)] if m0 < n0 - 1 else INF
                b0 = INF
                if tp < tm:
                    a0 = tp
                    if o2 and m0 < n0 - 2:
                        b0 = T[_U(n + 2 * s0)]
                else:
                    a0 = tm
                    if o2 and m0 > 1 and tm < INF:
                        b0 = T[_U(n - 2 * s0)]
                if o2 and abs(tp - tm) <= TIE * abs(a0):
                    # A tie (to rounding): the stencil beyond the other side too, and the one of
                    # the two with the smaller extrapolated value, so that a mirrored input gives
                    # a mirrored answer (the side picked above depends on rounding here).
                    if tp < tm:
                        bq = T[_U(n - 2 * s0)] if m0 > 1 else INF
                    else:
                        bq = T[_U(n + 2 * s0)] if m0 < n0 - 2 else INF
                    lim = a0 + TIE * abs(a0)
                    if bq <= lim and (b0 > lim or bq > b0):
                        b0 = bq
                tm = T[_U(n - s1)] if m1 > 0 else INF
                tp = T[_U(n + s1)] if m1 < n1 - 1 else INF
                b1 = INF
                if tp < tm:
                    a1 = tp
                    if o2 and m1 < n1 - 2:
                        b1 = T[_U(n + 2 * s1)]
                else:
                    a1 = tm
                    if o2 and m1 > 1 and tm < INF:
                        b1 = T[_U(n - 2 * s1)]
                if o2 and abs(tp - tm) <= TIE * abs(a1):
                    # A tie (to rounding): the stencil beyond the other side too, and the one of
                    # the two with the smaller extrapolated value, so that a mirrored input gives
                    # a mirrored answer (the side picked above depends on rounding here).
                    if tp < tm:
                        bq = T[_U(n - 2 * s1)] if m1 > 1 else INF
                    else:
                        bq = T[_U(n + 2 * s1)] if m1 < n1 - 2 else INF
                    lim = a1 + TIE * abs(a1)
                    if bq <= lim and (b1 > lim or bq > b1):
                        b1 = bq
                a2 = INF
                b2 = INF
                if ndim == 3:
                    tm = T[_U(n - 1)] if m2 > 0 else INF
                    tp = T[_U(n + 1)] if m2 < n2 - 1 else INF
                    if tp < tm:
                        a2 = tp
                        if o2 and m2 < n2 - 2:
                            b2 = T[_U(n + 2)]
                    else:
                        a2 = tm
                        if o2 and m2 > 1 and tm < INF:
                            b2 = T[_U(n - 2)]
                    if o2 and abs(tp - tm) <= TIE * abs(a2):
                        # A tie (to rounding): the stencil beyond the other side too, and the
                        # one of the two with the smaller extrapolated value, so that a mirrored
                        # input gives a mirrored answer (the side picked above depends on
                        # rounding here).
                        if tp < tm:
                            bq = T[_U(n - 2)] if m2 > 1 else INF
                        else:
                            bq = T[_U(n + 2)] if m2 < n2 - 2 else INF
                        lim = a2 + TIE * abs(a2)
                        if bq <= lim and (b2 > lim or bq > b2):
                            b2 = bq
                if sstride == 0:
                    rhs = rhs0
                else:
                    f = speed[_U(n)]
                    rhs = 1.0 / (f * f)
                t = -1.0
                if ORDER == 2:
                    # Second order where two upwind cells are frozen and t2 <= t1 (< inf).
                    # (t2 <= t1 to rounding: t1 and t2 are often mirror images of each other,
                    # equal but for the last bits, and the two schemes differ by much more)
                    w0 = b0 <= a0 + TIE * abs(a0) and a0 < INF
                    w1 = b1 <= a1 + TIE * abs(a1) and a1 < INF
                    w2 = b2 <= a2 + TIE * abs(a2) and a2 < INF
                    if w0 or w1 or w2:
                        v0 = (4.0 * a0 - b0) / 3.0 if w0 else a0
                        q0 = 2.25 * k0 if w0 else k0
                        v1 = (4.0 * a1 - b1) / 3.0 if w1 else a1
                        q1 = 2.25 * k1 if w1 else k1
                        v2 = (4.0 * a2 - b2) / 3.0 if w2 else a2
                        q2 = 2.25 * k2 if w2 else k2
                        t = _solve(v0, q0, v1, q1, v2, q2, rhs)
                        # Keep it only if causal (not below the value just frozen, which bounds
                        # every frozen value) and not above the first-order one-sided step
                        # t1 + h/F on any axis: that keeps T below the 4-connected Dijkstra time
                        # and guards against stencils straddling a sharp change of speed.
                        # (Both to rounding, TIE: on a front parallel to an axis, neighbours
                        # along it are equal but for the last bits, and along a straight line
                        # the second-order value is t1 + h/F but for them.)
                        if t < tcur - TIE * abs(tcur):
                            t = -1.0
                        else:
                            g = g0 if sstride == 0 else np.sqrt(rhs)
                            tt = t - TIE * t
                            if tt > a0 + g * h0 or tt > a1 + g * h1 or tt > a2 + g * h2:
                                t = -1.0
                if t < 0.0:
                    t = _solve(a0, k0, a1, k1, a2, k2, rhs)
                if low == TRIAL:
                    p = st >> POS_SHIFT
                    if t >= keys[_U(p)]:
                        continue
                    flags = st & 15
                else:
                    if t == INF:
                        continue
                    flags = (st & KEEP) | TRIAL
                    p = hn
                    hn += 1
                # --- sift up (inlined) ---
                while p > 0:
                    parent = (p - 1) >> 3
                    pk = keys[_U(parent)]
                    if pk <= t:
                        break
                    keys[_U(p)] = pk
                    e = cells[_U(parent)]
                    cells[_U(p)] = e
                    if e >= 0:
                        state[_U(e)] = TRIAL | (p << POS_SHIFT)
                    else:
                        set_pos(state, e, p)
                    p = parent
                keys[_U(p)] = t
                cells[_U(p)] = n if flags == TRIAL else ~n
                state[_U(n)] = flags | (p << POS_SHIFT)
        if stopped:
            for k in range(hn):
                j = cells[k]
                j ^= j >> 31
                state[j] = (state[j] & STOP) | FAR
        return frozen

    return _march


_MARCH = {(d, o): _make_march(d, o) for d in (2, 3) for o in (1, 2)}


def march(T, state, speed, sstride, shape, spacing, ndim, order, sources, values, radius, nstop, tmax):
    """Fast Marching from ``sources`` over the cells whose state is not OUT.

    Parameters
    ----------
    T : ndarray, shape (N,), float64
        Arrival times, ``inf`` on entry; written in place (seconds if speed is in m/s).
    state : ndarray, shape (N,), int32
        FAR / OUT per cell (plus the STOP bit); written in place (FROZEN where computed).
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
    values : ndarray, shape (k,) or (0,), float64
        Fixed initial values of the sources (distinct cells; ``radius`` must then be 0), or
        empty for ``T = 0`` on every source. A fixed source is never lowered by an update; it
        is frozen when its turn comes, so values below 0 are frozen first.
    radius : int
        Chebyshev radius of the exact start band (0 for none).
    nstop : int
        Number of cells carrying the STOP bit; the march ends when all are frozen (0: never).
    tmax : float
        The march ends before freezing a value above ``tmax`` (``inf``: never).

    Returns
    -------
    int
        Number of frozen cells, or -1 if the front outgrew the heap limit (2**27 cells).

    Notes
    -----
    1. Sources get ``T = 0`` and the start band its exact values (:func:`_start_band`); all
       become TRIAL in the heap, and ``T`` goes back to ``inf`` on them: from here on ``T``
       holds frozen values only, a TRIAL cell's tentative value being its heap key.
    2. Pop the smallest TRIAL cell and freeze it (write its ``T``); stop if it was the last
       STOP cell, or before freezing a value above ``tmax``. At order 2, pop and freeze with it
       every cell of the same value (to a relative ``TIE``) before step 3 (a batch), so that no
       update sees one of two equal cells frozen and the other not.
    3. Recompute every non-frozen computable face neighbour from its frozen neighbours: per
       axis the smaller frozen face neighbour ``t1`` (and, for order 2, the frozen cell ``t2``
       beyond it); second order uses ``v = (4 t1 - t2) / 3`` with ``9/4`` times the coefficient
       where ``t2 <= t1``, and is kept only if causal (``>= `` the value just frozen) and not
       above ``t1 + h / F`` on any axis, else the first-order update is used (:func:`_solve`).
       Push the cell, or decrease its key, if its value dropped. At order 2, also recompute
       every TRIAL cell two steps away along an axis when the cell between is frozen: its
       stencil on that axis has just become complete (as scikit-fmm does). Where the two
       neighbours on an axis are equal (to ``TIE``), the stencil beyond either side is used,
       the one with the smaller extrapolated value; ``t2 <= t1`` and causality are tested to
       ``TIE`` as well. Without these the value of a cell would depend on which of two equal
       keys is popped first (or on the last bits of two values equal by symmetry), and a
       symmetric input would not give a symmetric answer.
    4. When the march stops early (stop cells, ``tmax``), the remaining TRIAL cells go back to
       FAR (their ``T`` is still ``inf``).
    """
    return _MARCH[ndim, order](T, state, speed, sstride, shape, spacing, sources, values, radius, nstop, tmax)
