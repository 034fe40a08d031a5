"""fm2plan.runtime.memory: the heap's free pages handed back to the OS between stages."""

from __future__ import annotations

import platform

import numpy as np
import pytest

from fm2plan.runtime.memory import give_back


def _rss_mb() -> float:
    with open("/proc/self/status") as f:
        return next(int(ln.split()[1]) for ln in f if ln.startswith("VmRSS:")) / 1024.0


@pytest.mark.skipif(
    platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="malloc_trim is glibc's"
)
def test_freed_heap_leaves_the_resident_set():
    """Many mid-size arrays (in glibc's heap, under its mmap threshold) freed but for the last:
    the heap cannot shrink from its top, so the pages stay resident until ``give_back``."""
    blocks = [np.ones(8192) for _ in range(4000)]  # 64 KiB each: 250 MiB of heap
    keep = blocks[-1]
    del blocks
    before = _rss_mb()
    give_back()
    after = _rss_mb()
    assert keep.sum() == 8192.0
    assert before - after > 150.0, (before, after)
