"""Columns of numbers from CSV text: the reader of a run's own rows (:mod:`fm2plan.io.planned`).

fm2plan writes its CSV numbers as plain decimals (``-71.2805402``, ``947.549``: an optional sign,
digits, an optional fraction; :mod:`fm2plan._kernels.text`). :func:`read_columns` parses the
wanted fields of such text as ``± q / 10**d`` with ``q`` the integer of all the digits (exact in
a double up to 15 digits) and ``10**d`` exact: IEEE division rounds correctly, so the value is the
float nearest the decimal, the one ``float()`` or ``numpy.loadtxt`` give. A text field is kept as
its first two bytes (the ``phase`` column). Anything else (an exponent, ``nan``, a quote, a row
of another width) stops the parse with a negative return: the wrapper then reads the file with
``numpy.loadtxt``. Nothing is validated or allocated here.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from fm2plan._kernels.config import JIT

SKIP = -1  # a field not read
TEXT = -2  # a text field: its first two bytes go to ``codes``

POW10 = np.array([10.0**k for k in range(16)])


@njit(**JIT)
def read_columns(buf, start, take, out, codes):
    """Parse the rows of ``buf[start:]`` (``uint8``): field ``f`` of each row goes to
    ``out[row, take[f]]`` when ``take[f] >= 0``, its first two bytes to ``codes[row]`` when
    ``take[f] == TEXT``. Returns the number of rows, or ``-1 - row`` where a row cannot be read."""
    nf = take.size
    n = buf.size
    i = start
    row = 0
    while i < n:
        if buf[i] == 10 or buf[i] == 13:  # a blank line
            i += 1
            continue
        if row >= out.shape[0]:
            return -1 - row
        for f in range(nf):
            t = take[f]
            if t == SKIP or t == TEXT:
                first = i
                while i < n and buf[i] != 44 and buf[i] != 10 and buf[i] != 13:
                    i += 1
                if t == TEXT:
                    c = 0
                    if i - first >= 1:
                        c = np.int32(buf[first]) * 256
                    if i - first >= 2:
                        c += np.int32(buf[first + 1])
                    codes[row] = c
            else:
                neg = False
                if i < n and (buf[i] == 45 or buf[i] == 43):
                    neg = buf[i] == 45
                    i += 1
                q = np.int64(0)
                nd = 0
                frac = -1
                while i < n:
                    b = buf[i]
                    if 48 <= b <= 57:
                        q = q * 10 + (b - 48)
                        nd += 1
                        if frac >= 0:
                            frac += 1
                    elif b == 46 and frac < 0:
                        frac = 0
                    else:
                        break
                    i += 1
                if nd == 0 or nd > 15 or (i < n and buf[i] != 44 and buf[i] != 10 and buf[i] != 13):
                    return -1 - row
                v = np.float64(q)
                if frac > 0:
                    v = v / POW10[frac]
                out[row, t] = -v if neg else v
            if f < nf - 1:
                if i >= n or buf[i] != 44:
                    return -1 - row
                i += 1
        if i < n and buf[i] == 13:
            i += 1
        if i < n:
            if buf[i] != 10:
                return -1 - row
            i += 1
        row += 1
    return row
