"""The POS limits against their closed forms on a circular normal, and against brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from fm2plan.coverage.limits import definite_range_limit, stone_limit


def _normal_cells(sigma=1000.0, cell=20.0, half=8.0):
    """Cell masses of a circular normal of σ on a fine square grid reaching ``half`` σ."""
    n = int(2 * half * sigma / cell)
    c = (np.arange(n) + 0.5) * cell - half * sigma
    X, Y = np.meshgrid(c, c)
    d = np.exp(-(X**2 + Y**2) / (2 * sigma**2)) / (2 * math.pi * sigma**2)
    return d * cell * cell, cell * cell


@pytest.mark.parametrize("frac", [0.05, 0.3, 1.0, 3.0])
def test_definite_range_limit_of_a_circular_normal(frac):
    sigma = 1000.0
    p, a = _normal_cells(sigma)
    A = frac * 2 * math.pi * sigma**2
    want = 1 - math.exp(-A / (2 * math.pi * sigma**2))
    assert definite_range_limit(p, a, A) == pytest.approx(want, abs=2e-3)


@pytest.mark.parametrize("frac", [0.05, 0.3, 1.0, 3.0])
def test_stone_limit_of_a_circular_normal(frac):
    sigma = 1000.0
    p, a = _normal_cells(sigma)
    A = frac * math.pi * sigma**2
    u = math.sqrt(A / (math.pi * sigma**2))
    want = 1 - (1 + u) * math.exp(-u)
    assert stone_limit(p, a, A) == pytest.approx(want, abs=2e-3)


def test_the_worked_example_of_the_search_notes():
    # σ = 1 km, 3 UAVs, W = 30 m, v = 10 m/s: effort 0.9 m² per second
    sigma = 1000.0
    p, a = _normal_cells(sigma)
    t = np.array([30, 60, 240]) * 60.0
    Z = 3 * 30.0 * 10.0 * t
    assert definite_range_limit(p, a, Z) == pytest.approx([0.227, 0.403, 0.873], abs=2e-3)
    assert stone_limit(p, a, Z) == pytest.approx([0.162, 0.270, 0.602], abs=2e-3)


def test_limits_against_brute_force_on_random_cells():
    rng = np.random.default_rng(3)
    for _ in range(20):
        p = rng.gamma(0.5, size=rng.integers(1, 40))
        p /= p.sum() * rng.uniform(1.0, 2.0)  # some mass off the grid
        a = float(rng.uniform(1.0, 100.0))
        Z = rng.uniform(0, 3 * a * len(p))
        # definite range: greedy fill, cell by cell
        left, got = Z, 0.0
        for q in sorted(p, reverse=True):
            take = min(a, left)
            got += q * take / a
            left -= take
        assert definite_range_limit(p, a, Z) == pytest.approx(got, rel=1e-12, abs=1e-15)
        # Stone: λ by bisection on ∫ ln(p/λa)⁺ dA = Z
        d = p / a
        lam = brentq(lambda L: a * np.log(np.maximum(d / L, 1.0)).sum() - Z, 1e-300, d.max())
        want = (a * np.maximum(d - lam, 0.0)).sum()
        assert stone_limit(p, a, Z) == pytest.approx(want, rel=1e-8, abs=1e-12)


def test_limits_are_monotone_and_bounded_by_the_grid_mass():
    p, a = _normal_cells(500.0, cell=25.0, half=3.0)
    p = 0.6 * p / p.sum()
    Z = np.linspace(0, 5e7, 200)
    for f in (definite_range_limit, stone_limit):
        v = f(p, a, Z)
        assert v[0] == 0.0 and np.all(np.diff(v) >= -1e-15) and v[-1] <= 0.6 + 1e-12
    assert np.all(stone_limit(p, a, Z) <= definite_range_limit(p, a, Z) + 1e-12)
