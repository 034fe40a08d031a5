"""Numeric columns of a CSV file fast, for fm2plan's own rows (a run's CSVs, flown CSV logs).

:func:`csv_columns` parses the wanted columns with a numba kernel
(:func:`fm2plan._kernels.csvread.read_columns`: plain decimals, the values ``numpy.loadtxt``
gives, bit for bit, about five times faster) and returns None for any text that is not plain
decimals (an exponent, ``nan``, quotes, a row of another width): the caller then reads the file
with ``numpy.loadtxt``, which knows every float syntax.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["csv_columns"]


def csv_columns(path, header: list[str], cols: list[str], text: str | None = None):
    """The columns ``cols`` of a CSV file with one header line, or None.

    Parameters
    ----------
    path : path-like
    header : list of str
        The file's header, split (the columns of every row, in order).
    cols : list of str
        The numeric columns wanted (names of ``header``).
    text : str, optional
        A text column whose first two bytes are wanted too (``phase``).

    Returns
    -------
    (values, codes) or None
        ``values``: ``(n, len(cols))`` float64; ``codes``: ``(n,)`` int32, ``256 * byte0 + byte1``
        of the ``text`` field (None without ``text``). None when the file is not plain decimals.
    """
    from fm2plan._kernels.csvread import SKIP, TEXT, read_columns

    buf = np.fromfile(Path(path), dtype=np.uint8)
    nl = np.flatnonzero(buf == 10)
    if not len(nl):
        return None
    take = np.full(len(header), SKIP, np.int64)
    for k, c in enumerate(cols):
        take[header.index(c)] = k
    if text is not None:
        take[header.index(text)] = TEXT
    out = np.empty((len(nl) + 1, len(cols)))
    codes = np.zeros(len(nl) + 1, np.int32)
    n = read_columns(buf, int(nl[0]) + 1, take, out, codes)
    if n < 0:
        return None
    return out[:n], (codes[:n] if text is not None else None)
