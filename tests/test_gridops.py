"""gridops against brute force: scipy's interpolator, dense sampling, analytic edges."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from fm2plan.core.gridops import bilinear, footprint_max, march_to_edge


def test_bilinear_matches_scipy_inside_and_clamps_or_fills_outside():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(9, 7))
    ref = RegularGridInterpolator((np.arange(9.0), np.arange(7.0)), a)
    fi, fj = rng.uniform(0, 8, 200), rng.uniform(0, 6, 200)
    np.testing.assert_allclose(bilinear(a, fi, fj), ref(np.column_stack([fi, fj])), atol=1e-12)
    # beyond the last centre: clamped to the edge cells, or the fill value past the outer edge
    assert bilinear(a, -3.0, 2.0) == pytest.approx(a[0, 2])
    assert bilinear(a, 8.4, 6.3) == pytest.approx(a[8, 6])
    assert bilinear(a, 8.4, 6.3, outside=-1.0) == pytest.approx(a[8, 6])  # inside the edge
    assert bilinear(a, 8.6, 3.0, outside=-1.0) == -1.0
    assert bilinear(a, 3.0, -0.6, outside=-1.0) == -1.0


def test_footprint_max_is_the_dense_maximum_over_each_cell_square():
    rng = np.random.default_rng(1)
    h = rng.normal(size=(8, 6)) * 5.0
    got = footprint_max(h, 0, 8, 0, 6)
    u = np.linspace(-0.5, 0.5, 61)
    for i in range(8):
        for j in range(6):
            fi, fj = np.meshgrid(i + u, j + u)
            assert got[i, j] == pytest.approx(bilinear(h, fi, fj).max(), abs=1e-9)
    np.testing.assert_array_equal(footprint_max(h, 2, 5, 1, 4), got[2:5, 1:4])


def test_march_to_edge_of_a_disc_is_the_chord():
    n, c, r = 81, 40.0, 25.0
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    ind = ((i - c) ** 2 + (j - c) ** 2 <= r * r).astype(float)
    ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    d = np.column_stack([np.cos(ang), np.sin(ang)])
    p = np.tile([c, c], (24, 1))
    L = march_to_edge(ind, p, d, 60.0)
    np.testing.assert_allclose(L, r, atol=1.0)  # the 0.5 level of a pixelated disc
    assert march_to_edge(ind, np.array([[2.0, 2.0]]), d[:1], 60.0)[0] == 0.0  # starts outside


def test_nan_positions_give_nan_not_an_index_error():
    a = np.arange(12.0).reshape(4, 3)
    got = bilinear(a, np.array([1.0, np.nan, 2.0]), np.array([1.0, 1.0, np.inf]))
    assert got[0] == a[1, 1] and np.isnan(got[1]) and np.isnan(got[2])


def test_nearest_rounds_halves_up_like_the_descent():
    from fm2plan.core.gridops import nearest

    assert nearest([2.5, 3.5, -0.5, 1.49]).tolist() == [3, 4, 0, 1]


def test_cone_lift_equals_the_two_pass_recursion():
    from fm2plan.core.gridops import cone_lift

    rng = np.random.default_rng(2)
    for _ in range(20):
        n = int(rng.integers(2, 300))
        s = np.cumsum(rng.uniform(0.0, 3.0, n))
        z = rng.normal(0.0, 20.0, n)
        z[rng.uniform(size=n) < 0.3] = -np.inf
        down, up = rng.uniform(0.05, 1.0, 2)
        ref = z.copy()  # brute force: the plain two passes
        for k in range(1, n):
            ref[k] = max(ref[k], ref[k - 1] - down * (s[k] - s[k - 1]))
        for k in range(n - 2, -1, -1):
            ref[k] = max(ref[k], ref[k + 1] - up * (s[k + 1] - s[k]))
        got = cone_lift(z, s, down=down, up=up)
        fin = np.isfinite(ref)
        assert np.array_equal(np.isfinite(got), fin)
        np.testing.assert_allclose(got[fin], ref[fin], rtol=0, atol=1e-9)
        assert np.all(got[np.isfinite(z)] >= z[np.isfinite(z)])


def test_march_to_edge_kernel_gives_the_array_versions_bits():
    """The numba ray march stops at each ray's exit; the array version samples every step of
    every ray: the same lengths, bit for bit, on a random smooth indicator."""
    from fm2plan.core.gridops import march_to_edge
    from tests.naive import march_to_edge as march_to_edge_numpy

    rng = np.random.default_rng(5)
    x, y = np.meshgrid(np.arange(60), np.arange(50), indexing="ij")
    ind = (np.hypot(x - 30 + 4 * np.sin(y / 5), y - 25) < 18).astype(float)
    ind[rng.random(ind.shape) < 0.02] = 0.0
    p = rng.uniform(-3, 62, size=(700, 2))
    a = rng.uniform(0, 2 * np.pi, 700)
    d = np.column_stack([np.cos(a), np.sin(a)])
    got = march_to_edge(ind, p, d, 90.0)
    ref = march_to_edge_numpy(ind, p, d, 90.0)
    assert np.array_equal(got, ref)
    assert (got > 0).sum() > 100 and (got == 0).sum() > 50
