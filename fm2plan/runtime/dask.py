"""A Dask distributed cluster as an executor: connect, and a function over a list of tasks.

Dask is optional (the ``dask`` extra): it is imported inside the functions that need it, and a
missing install is a one-line :class:`~fm2plan.errors.InputError` naming the extra.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from fm2plan.errors import InputError

__all__ = ["connect", "run_on_dask"]


def connect(scheduler: str, timeout_s: float = 10.0):
    """A ``dask.distributed.Client`` on ``scheduler``.

    Raises
    ------
    InputError
        One line (``--scheduler``) when Dask is not installed (naming the ``dask`` extra) or the
        scheduler does not answer within ``timeout_s`` seconds.
    """
    try:
        from dask.distributed import Client
    except ImportError:
        raise InputError("Dask is not installed: pip install 'fm2plan[dask]'", "--scheduler") from None
    try:
        return Client(scheduler, timeout=f"{timeout_s:g}s")
    except (OSError, TimeoutError, ValueError) as e:
        raise InputError(
            f"no Dask scheduler answers at {scheduler} within {timeout_s:g} s ({type(e).__name__})",
            "--scheduler",
        ) from None


def run_on_dask(fn: Callable, tasks: Sequence[tuple], scheduler, shared=None, weights=None) -> list:
    """``fn(task)`` for every task on a Dask cluster; results in task order.

    Parameters
    ----------
    fn : callable
        A function of one task (a tuple), importable on the workers.
    tasks : sequence of tuple
    scheduler : str or dask.distributed.Client
        An address (connected to for these tasks, then closed) or a client of the caller's
        (used as it is, left open).
    shared : object, optional
        An object several tasks hold (the planning inputs): scattered once to every worker and
        replaced, in each task tuple that holds it (by identity), by its future.
    weights : array_like, optional
        Each task's estimated cost: the longest go first (Dask's priority).

    Notes
    -----
    The shared object is scattered under a key of its own (``hash=False``): a key from its hash
    would be shared with an earlier call's, released under this one. Dask places the tasks, and
    a worker that runs out takes a waiting one; each result is fetched as it ends while the
    others still run.
    """
    own = isinstance(scheduler, str)
    client = connect(scheduler) if own else scheduler
    try:
        fut = client.scatter(shared, broadcast=True, hash=False) if shared is not None else None
        w = np.asarray(weights if weights is not None else np.ones(len(tasks)), float)
        rank = np.empty(len(tasks), int)
        rank[np.argsort(-w, kind="stable")] = np.arange(len(tasks))
        futures = [
            client.submit(
                fn,
                tuple(fut if a is shared and fut is not None else a for a in t),
                pure=False,
                priority=int(len(tasks) - rank[i]),
            )
            for i, t in enumerate(tasks)
        ]
        from dask.distributed import as_completed

        where = {f.key: i for i, f in enumerate(futures)}
        out: list = [None] * len(tasks)
        for f in as_completed(futures):  # each fetched while the others still run
            out[where[f.key]] = f.result()
        return out
    finally:
        if own:
            client.close()
