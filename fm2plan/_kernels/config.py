"""Numba options in one place (as stumpy's ``config.py``). Use as ``@njit(**JIT)``."""

JIT = dict(cache=True, nogil=True, fastmath=False, boundscheck=False, error_model="numpy")
