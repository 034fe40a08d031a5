"""fm2plan.runtime.threads: BLAS kept to one thread by the CLI (its threads would spin beside ours)."""

from __future__ import annotations

import ast
import os
import subprocess
import sys

import pytest

from fm2plan.runtime import threads as parallel


@pytest.mark.parametrize("preset", [None, "3"])
def test_one_blas_thread_sets_only_what_the_user_left_unset(monkeypatch, preset):
    for name in parallel.BLAS_THREAD_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    if preset is not None:
        monkeypatch.setenv("OPENBLAS_NUM_THREADS", preset)
    parallel.one_blas_thread()
    assert os.environ["OPENBLAS_NUM_THREADS"] == (preset or "1")
    assert os.environ["MKL_NUM_THREADS"] == "1"


def test_the_cli_loads_blas_with_one_thread():
    """The entry point sets the variables before any command imports NumPy, and NumPy's BLAS
    then runs one thread (read back through threadpoolctl, in a fresh interpreter)."""
    # without any thread count set (OpenBLAS also reads OMP_NUM_THREADS and GOTO_NUM_THREADS,
    # which an in-process Dask cluster of an earlier test may have left here)
    unset = set(parallel.BLAS_THREAD_VARIABLES) | {"OMP_NUM_THREADS", "GOTO_NUM_THREADS"}
    env = {k: v for k, v in os.environ.items() if k not in unset}
    code = (
        "import sys; from fm2plan.cli import main; sys.argv = ['fm2plan', '--help']\n"
        "try:\n    main()\nexcept SystemExit:\n    pass\n"
        "import numpy, threadpoolctl\n"
        "print([i['num_threads'] for i in threadpoolctl.threadpool_info()"
        " if i['user_api'] == 'blas'])"
    )
    out = (
        subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
        .stdout.strip()
        .splitlines()[-1]
    )
    counts = ast.literal_eval(out)  # a printed list of ints
    assert counts and all(c == 1 for c in counts)
    code_without = (
        "import numpy, threadpoolctl; print(max(i['num_threads'] for i in "
        "threadpoolctl.threadpool_info() if i['user_api'] == 'blas'))"
    )
    plain = subprocess.run(
        [sys.executable, "-c", code_without], env=env, capture_output=True, text=True, check=True
    ).stdout.strip()
    assert int(plain) > 1 or (os.cpu_count() or 1) == 1  # without it: a thread per core
