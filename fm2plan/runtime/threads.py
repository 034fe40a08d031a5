"""How many threads a stage may give to independent pieces of work (the smoothing tube's pieces).

The kernels release the GIL (``nogil``), so threads share the cores without copying anything.
The default is the CPU count (at most :data:`MAX_THREADS`); ``FM2PLAN_THREADS`` overrides it, and
:func:`limited` caps it where the cores are already taken (each team's task, as its process is one
of several). The answer never changes what is computed, only how fast: the pieces' work is the
same whichever thread does it.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

__all__ = ["BLAS_THREAD_VARIABLES", "MAX_THREADS", "limited", "one_blas_thread", "over_rows", "threads"]

MAX_THREADS = 4
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
_cap: list[int] = []


def one_blas_thread() -> None:
    """BLAS on one thread unless the environment already says how many (call it before NumPy is
    imported: the count is read once, when the library loads). fm2plan shares the cores itself
    (threads here, a process per team) and its matrix products are small. OpenBLAS's own
    threads would only spin beside ours: at every fork it starts them again in the parent and
    the child, and they spun through each team process's first task (0.1 s, +35 % on MH370)."""
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")


def threads() -> int:
    """Threads a stage may use now, >= 1."""
    if _cap:
        return _cap[-1]
    env = os.environ.get("FM2PLAN_THREADS", "").strip()
    if env.isdigit() and int(env) >= 1:
        return int(env)
    return max(1, min(MAX_THREADS, os.cpu_count() or 1))


@contextlib.contextmanager
def limited(n: int = 1) -> Iterator[None]:
    """Within the block, :func:`threads` answers at most ``n``."""
    _cap.append(max(1, min(int(n), threads())))
    try:
        yield
    finally:
        _cap.pop()


def over_rows(fn, rows, min_rows: int):
    """``fn(rows)`` with the rows (an array, first axis) shared between :func:`threads`, at least
    ``min_rows`` each, the parts' answers concatenated in order: for a ``nogil`` kernel whose rows
    are independent, the same array as one call."""
    import numpy as np

    n = min(threads(), max(1, len(rows) // min_rows))
    if n <= 1:
        return fn(rows)
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=n, thread_name_prefix="fm2plan") as pool:
        return np.concatenate(list(pool.map(fn, np.array_split(rows, n))), axis=0)
