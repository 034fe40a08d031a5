"""Numba options in one place (as stumpy's ``config.py``)."""

JIT = dict(nopython=True, cache=True, nogil=True, fastmath=False, boundscheck=False)
