"""The lowest vertical profile (fm2plan.numerics.profile) against brute force and its constraints."""

from __future__ import annotations

import numpy as np
import pytest

from fm2plan.numerics.profile import lowest_profile


def _cones(f, s, up, down):
    """The lower envelope of the slope cones on every floor point, O(n²): max_k f_k - up (s_k - s)
    before s_k and f_k - down (s - s_k) after it."""
    d = s[None, :] - s[:, None]  # d[i, k] = s_k - s_i
    return np.max(f[None, :] - np.where(d >= 0, up * d, -down * d), axis=1)


def _rough(rng, n, step=7.5):
    s = np.cumsum(rng.uniform(0.5, 1.5, n)) * step
    f = 1500.0 + np.cumsum(rng.normal(0.0, 4.0, n))
    f[n // 3 : n // 3 + 3] += 120.0  # a cliff-top spike
    return f, s


@pytest.mark.parametrize("seed", range(3))
def test_without_a_curvature_bound_it_is_the_lower_envelope_of_cones(seed):
    rng = np.random.default_rng(seed)
    f, s = _rough(rng, 400)
    up, down = rng.uniform(0.1, 0.4, 2)
    z, ok = lowest_profile(f, s, up=up, down=down, curvature=1e6)
    assert ok
    np.testing.assert_allclose(z, _cones(f, s, up, down), atol=1e-6)


@pytest.mark.parametrize("seed", range(3))
def test_the_profile_keeps_its_limits_and_is_lower_than_a_smoothed_cone(seed):
    from scipy.ndimage import maximum_filter1d, uniform_filter1d

    rng = np.random.default_rng(seed)
    n, step = 600, 7.5
    s = np.arange(n) * step
    f = 1500.0 + np.cumsum(rng.normal(0.0, 4.0, n))
    up, down, curv = 0.29, 0.25, 0.003
    z, ok = lowest_profile(f, s, up=up, down=down, curvature=curv)
    assert ok
    assert np.all(z >= f)
    g = np.diff(z) / np.diff(s)
    assert g.max() <= up + 1e-6 and -g.min() <= down + 1e-6
    assert np.abs(np.diff(g) / step).max() <= curv + 1e-6
    # the earlier design's profile: cones, a running max and a mean over ±w (w = the distance
    # the slope needs to swing between its limits), cones again
    win = int(np.ceil((up + down) / curv / 2 / step))
    c = _cones(f, s, up, down)
    other = _cones(
        uniform_filter1d(maximum_filter1d(c, 2 * win + 1, mode="nearest"), 2 * win + 1), s, up, down
    )
    assert np.trapezoid(z - f, s) <= np.trapezoid(other - f, s) + 1e-6
    assert np.median(z - f) < np.median(other - f)


def test_a_top_it_cannot_keep_is_reported_with_the_lowest_profile_without_it():
    s = np.arange(200) * 7.5
    f = np.full(200, 1000.0)
    f[100] = 1200.0  # 200 m up at one point: the approach must climb 0.3 per metre
    top = f + 100.0
    z, ok = lowest_profile(f, s, up=0.3, down=0.3, curvature=1e6, top=top)
    assert not ok
    np.testing.assert_allclose(z, _cones(f, s, 0.3, 0.3), atol=1e-6)
    assert (z > top).any()
    loose = f + 300.0
    z, ok = lowest_profile(f, s, up=0.3, down=0.3, curvature=1e6, top=loose)
    assert ok and np.all(z <= loose + 1e-6)
