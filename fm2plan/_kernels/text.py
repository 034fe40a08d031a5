"""Rows of text from integer columns: the byte writer behind the CSV, GPX and GeoJSON outputs.

The wrapper (:func:`fm2plan.io.tables.text_rows`) rounds every number to an integer of its last
decimal exactly as Python's formatting would; this kernel only writes those integers' digits and
the literal text between them into a preallocated ``uint8`` buffer. Nothing is validated here.

A row is a *program* of items ``(kind, arg)``:

* ``LITERAL``: the bytes ``lits[lit_off[arg]:lit_off[arg + 1]]``;
* ``NUMBER``: column ``arg`` of ``q`` (magnitudes, int64) with ``dec[arg]`` decimals, a ``-``
  when ``neg[arg, i]``, trailing zeros of the fraction dropped (one kept) when ``strip[arg]``;
* ``RAW``: the bytes ``raw[i, raw_off[arg]:raw_off[arg + 1]]`` without their NUL padding.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fm2plan._kernels.config import JIT

LITERAL = 0
NUMBER = 1
RAW = 2


# "00", "01", ..., "99": two digits per division
PAIRS = np.array([list(b"%02d" % i) for i in range(100)], dtype=np.uint8).ravel()


@njit(**JIT)
def write_rows(kind, arg, lits, lit_off, q, neg, dec, strip, raw, raw_off, n, out, pos, ends):
    """Write ``n`` rows into ``out`` from offset ``pos``; ``ends[i]`` = offset just after row
    ``i``. Returns the offset after the last row."""
    digits = np.empty(32, np.uint8)  # a number's digits, right-aligned
    hundred = np.uint64(100)
    for i in range(n):
        for p in range(kind.size):
            a = arg[p]
            k = kind[p]
            if k == LITERAL:
                for j in range(lit_off[a], lit_off[a + 1]):
                    out[pos] = lits[j]
                    pos += 1
            elif k == NUMBER:
                v = np.uint64(q[a, i])
                d = dec[a]
                if neg[a, i]:
                    out[pos] = 45  # '-'
                    pos += 1
                m = 0  # digits so far, in digits[32 - m:]
                while v >= hundred or m < d:
                    r = v % hundred
                    v = v // hundred
                    digits[31 - m] = PAIRS[2 * r + 1]
                    digits[30 - m] = PAIRS[2 * r]
                    m += 2
                if v >= 10:
                    digits[31 - m] = PAIRS[2 * v + 1]
                    digits[30 - m] = PAIRS[2 * v]
                    m += 2
                else:
                    digits[31 - m] = 48 + v
                    m += 1
                first = 32 - m
                last_int = 31 - d  # the units digit
                while first < last_int and digits[first] == 48:
                    first += 1  # leading zeros (one units digit kept)
                for j in range(first, last_int + 1):
                    out[pos] = digits[j]
                    pos += 1
                if d > 0:
                    stop = 31
                    if strip[a]:
                        while stop > last_int + 1 and digits[stop] == 48:
                            stop -= 1  # trailing zeros (one decimal kept)
                    out[pos] = 46  # '.'
                    pos += 1
                    for j in range(last_int + 1, stop + 1):
                        out[pos] = digits[j]
                        pos += 1
            else:
                for j in range(raw_off[a], raw_off[a + 1]):
                    c = raw[i, j]
                    if c != 0:
                        out[pos] = c
                        pos += 1
        ends[i] = pos
    return pos
