"""A 4-ary min-heap of ``(key, cell)`` pairs kept in two flat arrays, with lazy deletion.

The heap is the pair ``(keys, cells)`` of preallocated arrays plus a count ``n`` that the caller
threads through (numba functions return the new count). There is no decrease-key: a cell whose
value drops is pushed again and the stale, larger entry is skipped when popped (the caller checks
that the cell is already frozen). Compared with an indexed heap this needs no full-size position
array, so memory scales with the width of the front (the live entries), not with the grid, and
each push is a plain sift-up on a 4-ary tree (shallower than a binary one, with the four children
of a node next to each other in memory).

The caller guarantees capacity before pushing (see :func:`heap_reserve`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fm2plan._kernels.config import JIT


@njit(**JIT)
def heap_push(keys, cells, n, key, cell):
    """Insert ``(key, cell)``; ``n`` is the count before the push. Returns the new count."""
    pos = n
    while pos > 0:
        parent = (pos - 1) >> 2
        pk = keys[parent]
        if pk <= key:
            break
        keys[pos] = pk
        cells[pos] = cells[parent]
        pos = parent
    keys[pos] = key
    cells[pos] = cell
    return n + 1


@njit(**JIT)
def heap_pop(keys, cells, n):
    """Remove the smallest entry. Returns ``(key, cell, new_count)``; requires ``n > 0``."""
    top_key = keys[0]
    top_cell = cells[0]
    n -= 1
    if n > 0:
        key = keys[n]
        cell = cells[n]
        pos = 0
        while True:
            child = 4 * pos + 1
            if child >= n:
                break
            best = child
            bk = keys[child]
            last = child + 4
            if last > n:
                last = n
            for c in range(child + 1, last):
                ck = keys[c]
                if ck < bk:
                    bk = ck
                    best = c
            if bk >= key:
                break
            keys[pos] = bk
            cells[pos] = cells[best]
            pos = best
        keys[pos] = key
        cells[pos] = cell
    return top_key, top_cell, n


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


# --- indexed 4-ary heap with decrease-key -------------------------------------------------------
#
# ``pos[cell]`` is the position of ``cell`` in the heap while it is in it. ``pos`` is full-size
# but allocated with ``np.empty`` and written only for cells that enter the heap, so the pages of
# cells never reached (outside a mask) are never touched.


@njit(**JIT)
def iheap_sift_up(keys, cells, pos, p, key, cell):
    """Move ``(key, cell)`` up from the hole at ``p`` to its place."""
    while p > 0:
        parent = (p - 1) >> 2
        pk = keys[parent]
        if pk <= key:
            break
        keys[p] = pk
        pc = cells[parent]
        cells[p] = pc
        pos[pc] = p
        p = parent
    keys[p] = key
    cells[p] = cell
    pos[cell] = p


@njit(**JIT)
def iheap_pop(keys, cells, pos, n):
    """Remove the smallest entry. Returns ``(key, cell, new_count)``; requires ``n > 0``."""
    top_key = keys[0]
    top_cell = cells[0]
    n -= 1
    if n > 0:
        key = keys[n]
        cell = cells[n]
        p = 0
        while True:
            child = 4 * p + 1
            if child >= n:
                break
            best = child
            bk = keys[child]
            last = child + 4
            if last > n:
                last = n
            for c in range(child + 1, last):
                ck = keys[c]
                if ck < bk:
                    bk = ck
                    best = c
            if bk >= key:
                break
            keys[p] = bk
            bc = cells[best]
            cells[p] = bc
            pos[bc] = p
            p = best
        keys[p] = key
        cells[p] = cell
        pos[cell] = p
    return top_key, top_cell, n
