"""The rate envelope of a follower's depth profile (:func:`fm2plan.flight.maritime.depth_profile`).

Nothing is validated or allocated here.
"""

from __future__ import annotations

from numba import njit

from fm2plan._kernels.config import JIT


@njit(**JIT)
def rate_envelope(t, z, climb, descent):  # pragma: no cover - jitted
    """``z`` (n,) raised in place to the least function above it that rises at most ``climb``
    and falls at most ``descent`` (per second of ``t``, increasing): ``max_j z_j - rate |t_i -
    t_j|`` by a forward pass (a high point earlier: descend from it) and a backward one (a high
    point later: climb to it)."""
    n = z.shape[0]
    for i in range(1, n):
        v = z[i - 1] - descent * (t[i] - t[i - 1])
        if v > z[i]:
            z[i] = v
    for i in range(n - 2, -1, -1):
        v = z[i + 1] - climb * (t[i + 1] - t[i])
        if v > z[i]:
            z[i] = v
