"""Stage fit: raster / samples / explicit Gaussians -> Mixture, against known mixtures."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from fm2plan.core.model import Grid
from fm2plan.coverage.fit import fit_raster, fit_samples, from_gaussians, mixture_grid
from fm2plan.errors import InputError

CELL = 20.0
GRID = Grid("EPSG:32619", 300000.0, 4900000.0, CELL, 200, 200)
X0, Y0 = GRID.x0, GRID.y0


def _match(fitted, truth):
    """Order of the fitted components matching the true ones (Hungarian on mean distance)."""
    d = np.linalg.norm(fitted.means[:, None, :] - truth.means[None, :, :], axis=-1)
    r, c = linear_sum_assignment(d)
    order = np.empty(truth.k, int)
    order[c] = r
    return order


def _sample_mixture(m, n, rng):
    """Independent sampler: component by weight, then mean + L z (Cholesky)."""
    comp = rng.choice(m.k, size=n, p=m.weights)
    z = rng.standard_normal((n, 2))
    L = np.linalg.cholesky(m.covariances)
    return m.means[comp] + np.einsum("nij,nj->ni", L[comp], z)


DISJOINT = from_gaussians(
    [[X0 + 1000, Y0 + 1000], [X0 + 2500, Y0 + 2800], [X0 + 3000, Y0 + 1200]],
    [[300, 120], [250, 200], [200, 100]],
    [30, -20, 80],
    [0.5, 0.3, 0.2],
)


def test_from_gaussians_covariance_matches_sigma_and_angle():
    m = from_gaussians([[0, 0], [10, 5]], [[300, 100], [50, 40]], [30, -100], [3, 1])
    assert np.allclose(m.weights, [0.75, 0.25])
    for cov, (s1, s2), ang in zip(m.covariances, [(300, 100), (50, 40)], [30, -100]):
        w, v = np.linalg.eigh(cov)
        assert np.allclose(np.sqrt(w), [s2, s1])
        major = v[:, 1]
        # direction equal up to sign
        assert abs(abs(major @ [np.cos(np.radians(ang)), np.sin(np.radians(ang))]) - 1) < 1e-12
    with pytest.raises(InputError):
        from_gaussians([[0, 0]], [[0, 1]], [0], [1])
    with pytest.raises(InputError):
        from_gaussians([[0, 0]], [[1, 1]], [0], [-1])
    with pytest.raises(InputError):
        from_gaussians([[0, 0], [1, 1]], [[1, 1]], [0, 0, 0], [1, 1])


def test_mixture_grid_moments():
    p = mixture_grid(DISJOINT, GRID)
    assert p.shape == GRID.shape
    assert abs(p.sum() - 1) < 1e-3
    X, Y = GRID.mesh()
    mean = np.array([(p * X).sum(), (p * Y).sum()]) / p.sum()
    assert np.allclose(mean, DISJOINT.weights @ DISJOINT.means, atol=1.0)


def test_raster_recovers_three_components():
    p = mixture_grid(DISJOINT, GRID)
    m = fit_raster(p, GRID, components=3, seed=0)
    o = _match(m, DISJOINT)
    assert np.all(np.linalg.norm(m.means[o] - DISJOINT.means, axis=1) < CELL)
    assert np.all(np.abs(m.weights[o] - DISJOINT.weights) < 0.03)
    assert np.allclose(
        m.covariances[o], DISJOINT.covariances, rtol=0.05, atol=0.02 * DISJOINT.covariances.max()
    )
    assert m.bic is not None and np.isfinite(m.bic)


def test_raster_auto_selects_three_by_bic():
    p = mixture_grid(DISJOINT, GRID)
    m = fit_raster(p, GRID, components="auto", max_components=5, n_samples=6000, seed=1)
    assert m.k == 3
    o = _match(m, DISJOINT)
    assert np.all(np.linalg.norm(m.means[o] - DISJOINT.means, axis=1) < CELL)


def test_raster_overlapping_mixture():
    truth = from_gaussians(
        [[X0 + 1800, Y0 + 2000], [X0 + 2300, Y0 + 2200]], [[350, 150], [300, 200]], [10, 60], [0.6, 0.4]
    )
    p = mixture_grid(truth, GRID)
    # the two components are not separated by a density gap: a single mode region
    m = fit_raster(p, GRID, components=2, seed=0)
    o = _match(m, truth)
    assert np.all(np.linalg.norm(m.means[o] - truth.means, axis=1) < CELL)
    assert np.all(np.abs(m.weights[o] - truth.weights) < 0.03)


def test_raster_is_normalised_defensively_and_nan_is_zero():
    p = mixture_grid(DISJOINT, GRID) * 1234.5
    p[:5, :5] = np.nan
    m = fit_raster(p, GRID, components=3, n_samples=5000, seed=3)
    assert abs(m.weights.sum() - 1) < 1e-12
    o = _match(m, DISJOINT)
    assert np.all(np.linalg.norm(m.means[o] - DISJOINT.means, axis=1) < 2 * CELL)


def test_same_seed_same_result_other_seed_close():
    p = mixture_grid(DISJOINT, GRID)
    a = fit_raster(p, GRID, components=3, n_samples=5000, seed=7)
    b = fit_raster(p, GRID, components=3, n_samples=5000, seed=7)
    c = fit_raster(p, GRID, components=3, n_samples=5000, seed=8)
    assert np.array_equal(a.weights, b.weights)
    assert np.array_equal(a.means, b.means)
    assert np.array_equal(a.covariances, b.covariances)
    assert a.bic == b.bic
    assert not np.array_equal(a.means, c.means)
    o = _match(c, a)
    assert np.all(np.linalg.norm(c.means[o] - a.means, axis=1) < CELL)


@pytest.mark.parametrize("bad", ["zeros", "negative", "nan", "inf", "shape"])
def test_raster_rejects_unusable(bad):
    p = mixture_grid(DISJOINT, GRID)
    if bad == "zeros":
        p = np.zeros(GRID.shape)
    elif bad == "negative":
        p[10, 10] = -1e-3
    elif bad == "nan":
        p = np.full(GRID.shape, np.nan)
    elif bad == "inf":
        p[3, 3] = np.inf
    else:
        p = p[:-1]
    with pytest.raises(InputError):
        fit_raster(p, GRID, components=2)


def test_samples_recovered_and_auto():
    rng = np.random.default_rng(42)
    xy = _sample_mixture(DISJOINT, 6000, rng)
    m = fit_samples(xy, components="auto", max_components=5, seed=0)
    assert m.k == 3
    o = _match(m, DISJOINT)
    # standard error of a mean: sigma_major / sqrt(n_k) ≲ 300/sqrt(1200) ≈ 9 m
    assert np.all(np.linalg.norm(m.means[o] - DISJOINT.means, axis=1) < 40.0)
    assert np.all(np.abs(m.weights[o] - DISJOINT.weights) < 0.03)
    b = fit_samples(xy, components="auto", max_components=5, seed=0)
    assert np.array_equal(m.means, b.means)


def test_samples_reject_bad_input():
    with pytest.raises(InputError):
        fit_samples(np.zeros((10, 3)))
    with pytest.raises(InputError):
        fit_samples(np.array([[0.0, np.nan], [1, 1], [2, 2]]))
    with pytest.raises(InputError):
        fit_samples(np.ones((50, 2)))  # all points coincide
    with pytest.raises(InputError):
        fit_samples(np.random.default_rng(0).normal(size=(6, 2)), components=5)
