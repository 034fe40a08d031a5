"""Local executors: a function over a list of tasks, serially or on the cores (forked processes).

The executors know nothing of what a task is: they call ``fn(task)`` for each and return the
results in task order. Locally the tasks are dealt to the cores by longest estimate first (each
to the least loaded core, :func:`deal`); this process works one core's share itself and forked
processes the others', so no core waits and the workers inherit the caller's data and loaded
kernels instead of unpickling them.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence

import numpy as np

__all__ = ["deal", "run_tasks"]

# what the forked processes read: the function and the tasks, set for the length of one call
_FORKED: dict = {}


def _forked_share(share: list[int]) -> list:
    """One core's share of the tasks, in a forked process (``fn`` and the tasks inherited)."""
    fn = _FORKED["fn"]
    return [fn(_FORKED["tasks"][i]) for i in share]


def deal(weights, n: int) -> list[list[int]]:
    """Task indices dealt to ``n`` cores, longest first, each to the least loaded core.

    Parameters
    ----------
    weights : array_like, shape (m,), float
        Each task's estimated cost (any unit).
    n : int
        Number of cores.

    Returns
    -------
    list of n lists of int
        The task indices of each core, in the order they are dealt.
    """
    w = np.asarray(weights, float)
    shares: list[list[int]] = [[] for _ in range(n)]
    load = np.zeros(n)
    for i in np.argsort(-w, kind="stable"):
        c = int(np.argmin(load))
        shares[c].append(int(i))
        load[c] += w[i]
    return shares


def run_tasks(fn: Callable, tasks: Sequence, *, workers: int | None = None, weights=None) -> list:
    """``fn(task)`` for every task, serially or on ``workers`` cores; results in task order.

    Parameters
    ----------
    fn : callable
        A function of one task (module level, so that a spawned process can import it where
        ``fork`` is not available).
    tasks : sequence
    workers : int, optional
        Processes to use (default the CPU count, at most one per task); 1 runs serially here.
    weights : array_like, optional
        Each task's estimated cost, to balance the cores (:func:`deal`); default all equal.

    Returns
    -------
    list
        ``[fn(t) for t in tasks]``, whichever way they ran.
    """
    n = workers if workers is not None else (os.cpu_count() or 1)
    n = min(n, len(tasks))
    if n <= 1:
        return [fn(t) for t in tasks]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    shares = deal(np.ones(len(tasks)) if weights is None else weights, n)
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
    out: list = [None] * len(tasks)
    if ctx is None:
        with ProcessPoolExecutor(max_workers=n) as pool:
            return list(pool.map(fn, tasks))
    _FORKED["fn"] = fn
    _FORKED["tasks"] = tasks
    try:
        with ProcessPoolExecutor(max_workers=n - 1, mp_context=ctx) as pool:
            futures = [pool.submit(_forked_share, share) for share in shares[1:]]
            for i in shares[0]:
                out[i] = fn(tasks[i])
            for share, f in zip(shares[1:], futures):
                for i, r in zip(share, f.result()):
                    out[i] = r
    finally:
        _FORKED.clear()
    return out
