"""The leader's survey heights track ``height_agl_m`` over its ground (issue 22, height tracking).

:func:`fm2plan.flight.formation.geometry.tracking_gentle` is checked against its definition: a
profile within its floors and tops whose slope changes by at most ``bend`` per metre, and, of
those, the one nearest the target in the sum of absolute differences. The optimum is compared with
a second linear program written another way (in the heights themselves and one slack per
sample, where the planner's is in the excess and shortfall over the target; solved by the
interior-point method instead of the simplex), so that a wrong row in the planner's program
shows as a different optimum. The whole pipeline's medians are checked on the
random missions (``tests/test_random_missions.py``) and the rugged ones
(``tests/test_height_tracking.py``).
"""

from __future__ import annotations

import numpy as np
import pytest

from fm2plan.flight.formation.geometry import tracking_gentle


def _reference(target, floor, top, h, bend):
    """The least sum of ``|z - target|`` over gentle profiles within the bounds, written in the
    heights themselves and one slack per sample (``|z - target| <= e``, minimise the sum of e),
    by HiGHS's interior point."""
    from scipy.optimize import linprog
    from scipy.sparse import csr_matrix, diags, hstack, identity, vstack

    n = len(target)
    eye = identity(n, format="csr")
    d2 = diags([np.ones(n - 2), -2.0 * np.ones(n - 2), np.ones(n - 2)], [0, 1, 2], shape=(n - 2, n))
    zero = csr_matrix((n - 2, n))
    res = linprog(
        np.concatenate([np.zeros(n), np.ones(n)]),
        A_ub=vstack(
            [hstack([eye, -eye]), hstack([-eye, -eye]), hstack([d2, zero]), hstack([-d2, zero])]
        ).tocsr(),
        b_ub=np.concatenate([target, -target, np.full(2 * (n - 2), bend * h * h)]),
        bounds=[(lo, None if np.isinf(hi) else hi) for lo, hi in zip(floor, top)] + [(0, None)] * n,
        method="highs-ipm",
    )
    assert res.status == 0, res.message
    return res.x[:n]


def _rough(rng, n):
    """A rough ground profile (a random walk with its trend removed), metres."""
    g = np.cumsum(rng.normal(0.0, 4.0, n))
    return g - np.convolve(g, np.ones(60) / 60.0, "same")


def _check_gentle(z, floor, top, h, bend):
    assert np.all(z >= floor - 1e-6) and np.all(z <= top + 1e-6)
    assert np.abs(np.diff(z, 2)).max() <= bend * h * h + 1e-6


def test_the_target_itself_where_it_is_gentle_and_free():
    h, bend = 10.0, 0.016
    s = np.arange(300) * h
    target = 200.0 + 30.0 * np.sin(s / 400.0)  # curvature 30/400² = 0.0002 per metre < bend
    z = tracking_gentle(target, target - 50.0, np.full(300, np.inf), h, bend)
    assert np.allclose(z, target, atol=1e-6)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_nearest_gentle_profile_within_the_bounds(seed):
    rng = np.random.default_rng(seed)
    n, h, bend, H = 400, 10.0, 0.016, 60.0
    g = _rough(rng, n)
    target = g + H
    floor = g + 28.0 + rng.uniform(0.0, 16.0, n)  # the highest ground on the segments, + min_agl
    top = g + 120.0 if seed == 2 else np.full(n, np.inf)
    z = tracking_gentle(target, floor, top, h, bend)
    assert z is not None
    _check_gentle(z, floor, top, h, bend)
    ref = _reference(target, floor, top, h, bend)
    _check_gentle(ref, floor, top, h, bend)
    got, best = np.abs(z - target).sum(), np.abs(ref - target).sum()
    assert got <= best * (1 + 1e-6) + 1e-6, (got, best)
    # it tracks: the median height over the ground is the one asked, not the floor's
    assert abs(np.median(z - g) - H) <= 0.05 * H


def test_chunks_keep_the_bounds_and_nearly_the_optimum():
    rng = np.random.default_rng(7)
    n, h, bend, H = 600, 10.0, 0.016, 60.0
    g = _rough(rng, n)
    target, floor, top = g + H, g + 30.0, np.full(n, np.inf)
    whole = tracking_gentle(target, floor, top, h, bend)
    parts = tracking_gentle(target, floor, top, h, bend, chunk=120)
    _check_gentle(parts, floor, top, h, bend)  # the joins too: each chunk starts on the last
    a, b = np.abs(whole - target).sum(), np.abs(parts - target).sum()
    assert a <= b <= 1.1 * a + 1.0, (a, b)


def test_none_when_the_bounds_leave_no_gentle_profile():
    h, bend = 10.0, 0.001
    floor = np.zeros(50)
    floor[25] = 100.0  # a mast 100 m up in one sample, with a ceiling 5 m over the flat
    top = np.full(50, 5.0)
    top[25] = 110.0
    assert tracking_gentle(np.full(50, 2.0), floor, top, h, bend) is None
