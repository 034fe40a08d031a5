"""An indexed 8-ary min-heap with decrease-key, kept in flat arrays (no Python objects).

The heap is two arrays, a count ``n`` that the caller threads through, and the cell-state array:

``keys[:n]``  float64 priorities (arrival times), heap-ordered: ``keys[p] >= keys[(p - 1) >> 3]``.
``cells[:n]`` int32 flat cell index of each entry.
``pos[cell] >> 4`` the position of ``cell`` in the heap while it is in it (TRIAL). ``pos`` *is*
the int32 cell-state array of :mod:`fm2plan._kernels.fmm`: its low four bits (state and flags)
are kept, so the state and the heap index of a cell share one cache line.

Each cell is in the heap at most once; a lower value is a decrease-key (sift-up from its
position). Eight children per node make the tree shallow (log8 of the front size levels), so a
pop moves fewer entries (each move rewrites the state word of a far-away cell, the costly part)
at the price of more comparisons among keys that share one or two cache lines. The hot loop of
:func:`fm2plan._kernels.fmm.march` inlines pop and sift-up with the same layout; the functions
here serve the set-up code and keep the layout in one place.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fm2plan._kernels.config import JIT

ARITY_SHIFT = 3  # 8 children: parent = (p - 1) >> 3, first child = 8 p + 1


@njit(**JIT)
def iheap_sift_up(keys, cells, pos, p, key, cell):
    """Place ``(key, cell)`` at the hole ``p`` (a new slot ``p = n`` or ``pos[cell]``) and sift up."""
    while p > 0:
        parent = (p - 1) >> 3
        pk = keys[parent]
        if pk <= key:
            break
        keys[p] = pk
        pc = cells[parent]
        cells[p] = pc
        pos[pc] = (pos[pc] & 15) | (p << 4)
        p = parent
    keys[p] = key
    cells[p] = cell
    pos[cell] = (pos[cell] & 15) | (p << 4)


@njit(**JIT)
def heap_reserve(keys, cells, n, extra):
    """Return ``(keys, cells)`` with room for ``n + extra`` entries (doubling when full)."""
    if n + extra <= keys.shape[0]:
        return keys, cells
    cap = 2 * keys.shape[0]
    while cap < n + extra:
        cap *= 2
    new_keys = np.empty(cap, dtype=keys.dtype)
    new_cells = np.empty(cap, dtype=cells.dtype)
    new_keys[:n] = keys[:n]
    new_cells[:n] = cells[:n]
    return new_keys, new_cells
