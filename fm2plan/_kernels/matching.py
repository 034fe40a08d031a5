"""In-order matching of path points to candidate polyline points
(:func:`fm2plan.flight.smooth.lines.onto_the_lines`)."""

from __future__ import annotations

from numba import njit

from fm2plan._kernels.config import JIT


@njit(**JIT)
def match_in_order(cand, s, s0, behind, reach, match):
    """For each row of ``cand`` (nearest first): the first candidate whose arc length is within
    ``[prev - behind, prev + reach]``, else the first beyond ``prev``; ``prev`` is the furthest
    arc length matched so far (from ``s0``); -1 where none."""
    prev = s0
    m, k = cand.shape
    for q in range(m):
        got = -1
        for c in range(k):
            v = s[cand[q, c]]
            if v >= prev - behind and v <= prev + reach:
                got = cand[q, c]
                break
        if got < 0:
            for c in range(k):
                if s[cand[q, c]] > prev:
                    got = cand[q, c]
                    break
        match[q] = got
        if got >= 0:
            prev = max(prev, s[got])
