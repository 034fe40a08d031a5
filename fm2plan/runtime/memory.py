"""Memory a run has freed, handed back to the operating system.

glibc keeps the memory that NumPy's temporaries freed in its heap for later allocations, so a
stage's peak stays in the process's resident set long after it ends (mh370_fine: 110 MB after
the skeleton and formation stages). :func:`give_back` returns the heap's free pages
(``malloc_trim``; a few milliseconds), between stages, where the next one starts afresh.
Elsewhere than glibc it does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools

__all__ = ["give_back"]


@functools.cache
def _trim():
    name = ctypes.util.find_library("c")
    try:
        fn = ctypes.CDLL(name).malloc_trim
    except (OSError, AttributeError, TypeError):
        return None
    fn.argtypes = [ctypes.c_size_t]
    fn.restype = ctypes.c_int
    return fn


def give_back() -> None:
    """Hand the heap's free pages back to the OS (glibc), else nothing."""
    fn = _trim()
    if fn is not None:
        fn(0)
