"""Stage fit, issue 15: the size search on a subsample is as accurate as the search on all samples.

The oracle is the method before issue 15, kept here verbatim (:func:`_old_fit_raster`: BIC search
over 1, 2, ... components on all the samples, EM from k-means++ seeds, the BLAS threads left as
they are). Its results on the rasters below are stored in ``ORACLE`` (regenerate on purpose with
``python -m tests.test_fit_speed_accuracy``; ``test_oracle_table_is_the_old_method`` checks the
table). The new fit must be no worse on any: L1 distance to the raster within ``L1_TOL`` of the
oracle's, and the same size or one that BIC rates within one component's penalty of the oracle's.
"""

from __future__ import annotations

import numpy as np
import pytest

from fm2plan.core.model import Grid, Mixture
from fm2plan.coverage.fit import fit_raster, fit_samples, from_gaussians, mixture_grid

GRID = Grid("EPSG:32619", 300000.0, 4900000.0, 20.0, 200, 200)
N_SAMPLES = 20000  # the mission default: the search runs on 5000 of them
MAX_K = 6
# Over 27 random rasters x 3 seeds the new L1 was at most 0.0026 above the oracle's (mean 0.006
# below it); 0.003 is a fifth of the demo's own L1 (0.0135), the noise of a 20000-sample fit.
L1_TOL = 0.003


# --- rasters -----------------------------------------------------------------------------------


def _random_mixture(rng, k, *, overlap=False) -> Mixture:
    """k components in the 4 km square: sigma 80-400 m, anisotropy 1:1 to 4:1, any angle;
    ``overlap`` puts the means within ~350 m of one point (no density gap between them)."""
    x0, y0 = GRID.x0, GRID.y0
    if overlap:
        means = rng.uniform(1500, 2500, 2) + rng.normal(0, 350, (k, 2))
    else:
        means = rng.uniform(600, 3400, (k, 2))
    major = rng.uniform(80, 400, k)
    sig = np.column_stack([major, major / rng.uniform(1, 4, k)])
    return from_gaussians(means + [x0, y0], sig, rng.uniform(-90, 90, k), rng.uniform(0.5, 1.5, k))


def _banana() -> np.ndarray:
    """An aircraft-search arc: radius 3 km +- 180 m around a point south of the grid, +-25 deg."""
    X, Y = GRID.mesh()
    cx, cy = GRID.x0 + 2000, GRID.y0 - 1500
    r = np.hypot(X - cx, Y - cy)
    th = np.degrees(np.arctan2(Y - cy, X - cx))
    return np.exp(-0.5 * ((r - 3000) / 180) ** 2) * np.exp(-0.5 * ((th - 90) / 25) ** 2)


def _coast(rng) -> np.ndarray:
    """Three components with zero mass south of a wavy coastline (the sea side searched only)."""
    p = mixture_grid(_random_mixture(rng, 3), GRID)
    X, Y = GRID.mesh()
    return np.where(Y > GRID.y0 + 2000 + 400 * np.sin((X - GRID.x0) / 700.0), p, 0.0)


def _raster(name: str) -> np.ndarray:
    rng = np.random.default_rng(RASTER_SEEDS[name])
    if name == "banana":
        p = _banana()
    elif name == "coast":
        p = _coast(rng)
    else:
        k, overlap = CASES[name]
        p = mixture_grid(_random_mixture(rng, k, overlap=overlap), GRID)
    return p / p.sum()


# name -> (components, overlapping); the seeds of the rasters and of the fits are fixed
CASES = {
    "two": (2, False),
    "three": (3, False),
    "four": (4, False),
    "five": (5, False),
    "six": (6, False),
    "overlap2": (2, True),
    "overlap3": (3, True),
    "overlap4": (4, True),
}
RASTER_SEEDS = {
    "two": 1,
    "three": 2,
    "four": 3,
    "five": 4,
    "six": 5,
    "overlap2": 6,
    "overlap3": 7,
    "overlap4": 8,
    "banana": 0,
    "coast": 9,
}
FIT_SEEDS = {name: i % 3 for i, name in enumerate(RASTER_SEEDS)}
NAMES = list(RASTER_SEEDS)

# _old_fit_raster on each raster: (components, L1 to the raster, BIC in metric units)
ORACLE = {
    "two": (2, 0.004696, 521386.04),
    "three": (3, 0.009273, 513423.56),
    "four": (4, 0.006384, 536359.67),
    "five": (5, 0.017006, 576246.9),
    "six": (6, 0.016563, 595121.12),
    "overlap2": (2, 0.00824, 533456.25),
    "overlap3": (4, 0.008358, 550878.55),
    "overlap4": (4, 0.006922, 528779.9),
    "banana": (6, 0.057178, 597774.73),
    "coast": (6, 0.057003, 533673.51),
}


# --- the oracle: the fit before issue 15 --------------------------------------------------------


def _old_fit_raster(prob, grid, *, max_components, n_samples, seed) -> Mixture:
    """fit_raster as it was before issue 15 (components="auto"): same draw, BIC search on all
    the samples, EM from k-means++ seeds, stop after two sizes in a row without a better BIC."""
    from sklearn.mixture import GaussianMixture

    p = np.where(np.isnan(prob), 0.0, prob)
    p = p / p.sum()
    rng = np.random.default_rng(seed)
    cdf = np.cumsum(p.ravel())
    cdf /= cdf[-1]
    u = (rng.random() + np.arange(n_samples)) / n_samples
    flat = np.minimum(np.searchsorted(cdf, u, side="right"), cdf.size - 1)
    ix, iy = np.unravel_index(flat, grid.shape)
    jitter = rng.random((n_samples, 2)) - 0.5
    x, y = grid.ij_to_xy(ix + jitter[:, 0], iy + jitter[:, 1])
    xy = np.column_stack([x, y])
    centre = xy.mean(axis=0)
    scale = float(np.sqrt(((xy - centre) ** 2).sum(axis=1).mean() / 2.0))
    z = (xy - centre) / scale
    best, best_bic, since = None, np.inf, 0
    for k in range(1, max_components + 1):
        gm = GaussianMixture(
            n_components=k,
            covariance_type="full",
            random_state=seed,
            n_init=1,
            init_params="k-means++",
            max_iter=500,
            tol=1e-5,
            reg_covar=1e-6,
        ).fit(z)
        bic = float(gm.bic(z))
        if bic < best_bic:
            best, best_bic, since = gm, bic, 0
        else:
            since += 1
            if since >= 2:
                break
    w = best.weights_
    order = np.argsort(-w, kind="stable")
    return Mixture(
        weights=w[order] / w.sum(),
        means=(centre + scale * best.means_)[order],
        covariances=(scale**2 * best.covariances_)[order],
        bic=best_bic + 4.0 * n_samples * np.log(scale),
    )


def _l1(mixture, p) -> float:
    return float(np.abs(mixture_grid(mixture, GRID) - p).sum())


def _oracle_row(name):
    p = _raster(name)
    m = _old_fit_raster(p, GRID, max_components=MAX_K, n_samples=N_SAMPLES, seed=FIT_SEEDS[name])
    return m.k, round(_l1(m, p), 6), round(float(m.bic), 2)


# --- tests --------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_no_worse_than_the_search_on_all_samples(name):
    k_old, l1_old, bic_old = ORACLE[name]
    p = _raster(name)
    m = fit_raster(
        p, GRID, components="auto", max_components=MAX_K, n_samples=N_SAMPLES, seed=FIT_SEEDS[name]
    )
    assert _l1(m, p) <= l1_old + L1_TOL
    if m.k == k_old:
        # the chosen size is also fitted from the oracle's own start: at least as likely
        assert m.bic <= bic_old + 1e-6 * abs(bic_old)
    else:
        assert m.bic <= bic_old + 6 * np.log(N_SAMPLES)  # p rises by 6 a component


# the demo's zones before issue 15 (old method): POA of each, the component count, the L1
DEMO_POA = (0.36547, 0.30899, 0.22555)
DEMO_L1 = 0.0136


def test_demo_mixture_and_zones_unchanged():
    from fm2plan.mission import load_mission
    from fm2plan.plan import team as pipeline
    from tests.test_configs import ROOT

    mission = load_mission(ROOT / "configs" / "mount_washington.yaml")
    inputs = pipeline.load_inputs(mission)
    mixture = pipeline.fit_stage(mission, inputs)
    assert mixture.k == 3
    p = inputs.prob / inputs.prob.sum()
    assert float(np.abs(mixture_grid(mixture, inputs.grid) - p).sum()) <= DEMO_L1
    zones = pipeline.skeleton_stage(mission, inputs, mixture)
    poa = sorted((z.poa for z in zones.zones), reverse=True)
    assert np.allclose(poa, DEMO_POA, atol=1e-4)


def test_auto_is_deterministic_and_equals_the_fixed_size():
    p = _raster("three")
    kw = dict(max_components=MAX_K, n_samples=N_SAMPLES, seed=FIT_SEEDS["three"])
    a = fit_raster(p, GRID, components="auto", **kw)
    b = fit_raster(p, GRID, components="auto", **kw)
    fixed = fit_raster(p, GRID, components=a.k, **kw)
    for m in (b, fixed):
        assert m.k == a.k
        assert np.array_equal(m.means, a.means) and np.array_equal(m.weights, a.weights)
        assert np.array_equal(m.covariances, a.covariances)


def test_samples_in_cyclic_file_order():
    """Particles written site after site in turn (a drift model's release sites): the search's
    subsample must not lock onto the cycle (every 4th particle is one site)."""
    rng = np.random.default_rng(11)
    centres = np.array([[1000.0, 1000.0], [3000.0, 1000.0], [1000.0, 3000.0], [3000.0, 3000.0]])
    centres += [GRID.x0, GRID.y0]
    n = 20000
    xy = centres[np.arange(n) % 4] + rng.normal(0.0, 120.0, (n, 2))
    m = fit_samples(xy, components="auto", max_components=6, seed=0)
    assert m.k == 4
    d = np.linalg.norm(m.means[:, None, :] - centres[None], axis=-1)
    assert np.all(d.min(axis=0) < 20.0)
    # weighted particles (resampled systematically, in file order): the same random subsample
    w = rng.uniform(0.5, 1.5, n)
    m = fit_samples(xy, weights=w, components="auto", max_components=6, seed=0)
    assert m.k == 4
    d = np.linalg.norm(m.means[:, None, :] - centres[None], axis=-1)
    assert np.all(d.min(axis=0) < 20.0)


# the table's rows recomputed by the old method in the suite (all of them: 18 s; on purpose with
# ``python -m tests.test_fit_speed_accuracy``)
ORACLE_CHECKED = ("two", "overlap3", "coast")


@pytest.mark.slow
def test_oracle_table_is_the_old_method():
    """ORACLE is what _old_fit_raster gives (the fit's speed is measured in ``make bench``, not
    here: it was 0.44-0.49 s warm on the demo, the new one 0.23 s)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):  # the same mixtures, sooner
        rows = {name: _oracle_row(name) for name in ORACLE_CHECKED}
    for name, (k, l1, bic) in rows.items():
        assert k == ORACLE[name][0], name
        assert l1 == pytest.approx(ORACLE[name][1], abs=1e-5), name
        assert bic == pytest.approx(ORACLE[name][2], rel=1e-7), name


if __name__ == "__main__":  # regenerate ORACLE (on purpose only)
    for _name in NAMES:
        print(f"    {_name!r}: {_oracle_row(_name)},")
