"""An indexed 8-ary min-heap with decrease-key, kept in flat arrays (no Python objects).

The heap is two arrays, a count ``n`` that the caller threads through, and the cell-state array:

``keys[:n]``  float64 priorities (arrival times), heap-ordered: ``keys[p] >= keys[(p - 1) >> 3]``.
``cells[:n]`` int32 flat cell index of each entry; *complemented* (``~cell < 0``) when the cell
              carries flags beyond TRIAL in its state (a stop cell, a start-band cell: rare).
``pos[cell] >> 4`` the position of ``cell`` in the heap while it is in it (TRIAL). ``pos`` *is*
the int32 cell-state array of :mod:`fm2plan._kernels.fmm`: its low four bits (state and flags)
are kept, so the state and the heap index of a cell share one cache line.

Each cell is in the heap at most once; a lower value is a decrease-key (sift-up from its
position). Eight children per node make the tree shallow (log8 of the front size levels), so a
pop moves fewer entries at the price of more comparisons among keys; the keys are aligned so
that the 8 children ``8 p + 1 .. 8 p + 8`` of a node share one cache line.

Each move of an entry rewrites the state word of a far-away cell, the costly part: the front's
state words are scattered over more memory than the L2 cache holds. For a plain entry (``cell
>= 0``, the state is ``TRIAL`` and nothing else) the move *writes* ``TRIAL | p << 4`` without
reading the word, and a store does not stall the pipeline on a cache miss as a load does; only
complemented entries keep their flags by a read-modify-write (:func:`set_pos`).

The hot loop of :func:`fm2plan._kernels.fmm.march` inlines pop and sift-up with the same layout;
the functions here serve the set-up code and keep the layout in one place.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fm2plan._kernels.config import JIT

ARITY_SHIFT = 3  # 8 children: parent = (p - 1) >> 3, first child = 8 p + 1
TRIAL = 3  # the state (low two bits) of a cell in the heap; fm2plan._kernels.fmm builds on it


@njit(**JIT)
def set_pos(pos, e, p):
    """Record heap position ``p`` in the state word of the cell of entry ``e``."""
    if e >= 0:
        pos[e] = TRIAL | (p << 4)
    else:
        c = ~e
        pos[c] = (pos[c] & 15) | (p << 4)


@njit(**JIT)
def iheap_sift_up(keys, cells, pos, p, key, cell, flags):
    """Place ``(key, cell)`` at the hole ``p`` (a new slot ``p = n`` or ``pos[cell] >> 4``) and
    sift up; ``flags`` (the low four state bits of ``cell``: TRIAL and its flags) become its state
    word's low bits."""
    while p > 0:
        parent = (p - 1) >> 3
        pk = keys[parent]
        if pk <= key:
            break
        keys[p] = pk
        pe = cells[parent]
        cells[p] = pe
        set_pos(pos, pe, p)
        p = parent
    keys[p] = key
    cells[p] = cell if flags == TRIAL else ~cell
    pos[cell] = flags | (p << 4)


@njit(**JIT)
def _aligned(cap, dtype):
    """An empty array of ``cap`` items whose item 1 starts a 64-byte cache line, so that the 8
    children ``8 p + 1 .. 8 p + 8`` of every node share one line (numba aligns arrays to at least
    their item size)."""
    buf = np.empty(cap + 16, dtype=dtype)
    size = buf.itemsize
    off = ((64 - size - buf.ctypes.data) & 63) // size
    return buf[off : off + cap]


@njit(**JIT)
def heap_alloc(cap):
    """Empty ``(keys, cells)`` for ``cap`` entries, each sibling group on one cache line."""
    return _aligned(cap, np.float64), _aligned(cap, np.int32)


@njit(**JIT)
def heap_reserve(keys, cells, n, extra):
    """Return ``(keys, cells)`` with room for ``n + extra`` entries (doubling when full)."""
    if n + extra <= keys.shape[0]:
        return keys, cells
    cap = 2 * keys.shape[0]
    while cap < n + extra:
        cap *= 2
    new_keys, new_cells = heap_alloc(cap)
    new_keys[:n] = keys[:n]
    new_cells[:n] = cells[:n]
    return new_keys, new_cells
