"""Stage ``fit``: probability map → Gaussian mixture in the metric planning frame.

Paper §3.1 step 1: the probability of containment is approximated by a Gaussian mixture so that the
later steps (zones, medial axes, zigzag) work on a smooth, compact model. Three inputs are accepted:

* :func:`fit_raster` — a probability raster already on the planning grid (``terrain.py`` reprojects
  and normalises it);
* :func:`fit_samples` — metric point samples (e.g. drift-model particles);
* :func:`from_gaussians` — explicit components (mean, sigma along the major/minor axes, angle).

:func:`mixture_grid` evaluates a mixture back onto a grid as probability mass per cell.

scikit-learn is imported lazily (it is not on the ``fm2plan --help`` path).
"""

from __future__ import annotations

import logging
import math

import numpy as np

from fm2plan.core.model import Grid, Mixture
from fm2plan.errors import InputError

log = logging.getLogger(__name__)

__all__ = ["fit_raster", "fit_samples", "from_gaussians", "mixture_grid"]

# EM settings shared by every fit (fixed so that the same seed gives the same mixture).
# k-means++ seeding without Lloyd iterations (EM refines it); tolerance 1e-5: looser ones (1e-4,
# 1e-3) leave two overlapping components 27 m off (tests/test_fit.py) and can stop EM on a plateau
# thousands of BIC units short of its optimum, so they cannot decide between sizes either.
_N_INIT = 1
_INIT = "k-means++"
_MAX_ITER = 500
_TOL = 1e-5
_REG_COVAR = 1e-6  # in the standardised frame (unit total std), i.e. relative
_BIC_PATIENCE = 2  # "auto": stop after this many sizes in a row without a better BIC
# Sizes are compared on a subsample of about this many points (every (n // 5000)-th, n >= 10000
# only), their BIC scaled to all n: EM costs n x k per iteration and the rejected sizes take most
# of the iterations. The chosen size is then fitted on all the points from the subsample's
# solution and from k-means++ seeds, and the more likely kept: for the same size, at least as
# likely as the search on all the points (docs/decisions.md, fm2plan.coverage.fit, has the
# figures; tests/test_fit_speed_accuracy.py keeps the search on all points as its oracle).
_SEARCH_SAMPLES = 5000


def fit_raster(
    prob, grid: Grid, *, components="auto", max_components: int = 8, n_samples: int = 20000, seed: int = 0
) -> Mixture:
    """Fit a Gaussian mixture to a probability raster on the planning grid.

    Parameters
    ----------
    prob : array_like, shape (nx, ny), float
        Probability mass per cell on ``grid`` (``[ix, iy]``, axis 0 east). Any positive scale:
        it is renormalised to unit mass here. NaN cells are treated as zero (no data).
    grid : Grid
        The metric planning grid the raster lives on.
    components : int or "auto", default "auto"
        Number of components, or ``"auto"`` to choose it by BIC in ``1..max_components``.
    max_components : int, default 8
        Largest size tried by ``"auto"``.
    n_samples : int, default 20000
        Number of weighted samples drawn from the raster for EM.
    seed : int, default 0
        Seed of the sampling and of scikit-learn's ``random_state``.

    Returns
    -------
    Mixture
        Weights (k,), means (k, 2) metres, covariances (k, 2, 2) m², and ``bic`` of the chosen
        fit (on the samples, metric units). Components are sorted by decreasing weight.

    Raises
    ------
    InputError
        Wrong shape, negative or infinite values, or no positive mass.

    Notes
    -----
    scikit-learn's ``GaussianMixture`` has no sample weights, so the raster is turned into points:

    1. Normalise ``prob`` to unit mass (NaN → 0).
    2. Draw ``n_samples`` cell indices by *systematic* resampling of the cell masses (one uniform
       offset from ``seed``, then equally spaced quantiles of the cumulative mass): each cell gets
       ``n_samples * p`` samples to within one, far less noisy than i.i.d. draws.
    3. Jitter every sample uniformly within its cell (±cell/2 in x and y), so the samples follow the
       piecewise-constant density of the raster.
    4. Fit by EM in a standardised frame (centred, divided by the overall std) for conditioning,
       with one BLAS thread (the arrays are n x 2: more threads only spin, and the bits must not
       depend on the core count).
    5. Choose the size on a systematic subsample (every ``n // 5000``-th sample; all of them
       when ``n < 10000``): ``"auto"`` fits 1, 2, ... components on it by EM from k-means++
       seeds and keeps the lowest BIC (``-2 n · mean log-likelihood + p ln n``, i.e. scaled to
       all ``n`` samples), stopping after two sizes in a row without improvement; a fixed size
       is fitted on it once.
    6. Fit that size on all ``n`` samples twice — by EM from the subsample's solution and from
       k-means++ seeds — and keep the higher likelihood (skipped when step 5 used them all).

    The fit is deterministic: ``random_state=seed``, ``n_init=1``, k-means++ seeding.
    """
    p = np.asarray(prob, dtype=float)
    if p.shape != grid.shape:
        raise InputError(
            f"probability raster has shape {p.shape}, grid is {grid.shape}", "probability.raster"
        )
    p = np.where(np.isnan(p), 0.0, p)
    if not np.all(np.isfinite(p)):
        raise InputError("probability raster has infinite values", "probability.raster")
    if np.any(p < 0):
        raise InputError("probability raster has negative values", "probability.raster")
    total = p.sum()
    if not total > 0:
        raise InputError("probability raster has no positive mass", "probability.raster")
    if int(n_samples) < 10:
        raise InputError("n_samples must be >= 10", "probability.n_samples")
    p = p / total

    rng = np.random.default_rng(seed)
    n = int(n_samples)
    flat = _systematic_draw(p.ravel(), n, rng)
    ix, iy = np.unravel_index(flat, grid.shape)
    jitter = rng.random((n, 2)) - 0.5
    x, y = grid.ij_to_xy(ix + jitter[:, 0], iy + jitter[:, 1])
    xy = np.column_stack([x, y])
    return _fit(xy, components, max_components, seed, "probability.raster", cell_order=True)


def _systematic_draw(mass: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of ``n`` systematic draws from the weights ``mass`` (each index ``n·p`` times to
    within one): one uniform offset from ``rng``, then equal steps along the cumulative sum."""
    cdf = np.cumsum(mass)
    cdf /= cdf[-1]
    u = (rng.random() + np.arange(n)) / n
    return np.minimum(np.searchsorted(cdf, u, side="right"), cdf.size - 1)


def fit_samples(
    xy, *, weights=None, components="auto", max_components: int = 8, seed: int = 0, n_samples: int = 20000
) -> Mixture:
    """Fit a Gaussian mixture to metric point samples.

    Parameters
    ----------
    xy : array_like, shape (n, 2), float, metres
        Points in the planning CRS (e.g. drift-model particles).
    weights : array_like, shape (n,), float > 0, optional
        Particle weights. Weighted points are turned into ``n_samples`` equally weighted ones by
        systematic resampling from the seed (as rasters are), so a heavy particle counts more.
    components : int or "auto", default "auto"
        Number of components, or ``"auto"`` (BIC over ``1..max_components``).
    max_components : int, default 8
    seed : int, default 0
        scikit-learn ``random_state`` (and the resampling of weighted points).
    n_samples : int, default 20000
        Number of draws for weighted points (unused without ``weights``).

    Returns
    -------
    Mixture
        Sorted by decreasing weight; ``bic`` on the samples in metric units.

    Raises
    ------
    InputError
        Wrong shape, non-finite points, or fewer points than needed for the requested size.

    Notes
    -----
    EM as in :func:`fit_raster` steps 4-6 (standardised frame, k-means++ seeds, BIC on a
    subsample of 10000 points or more), except that the subsample is a seeded random one: a
    particle file may cycle through release sites, and so does a systematic resampling of it,
    so every m-th point could be one site's. Sizes larger than ``n // 3`` are not tried.
    """
    pts = np.asarray(xy, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError(f"samples must have shape (n, 2), got {pts.shape}", "probability.samples")
    if not np.all(np.isfinite(pts)):
        raise InputError("samples have non-finite coordinates", "probability.samples")
    if pts.shape[0] < 3:
        raise InputError(f"need at least 3 samples, got {pts.shape[0]}", "probability.samples")
    if weights is not None:
        w = np.asarray(weights, dtype=float)
        if w.shape != (pts.shape[0],) or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise InputError("sample weights must be one finite number > 0 per point", "probability.samples")
        if not np.all(w == w[0]):
            pts = pts[_systematic_draw(w, int(n_samples), np.random.default_rng(seed))]
    return _fit(pts, components, max_components, seed, "probability.samples", cell_order=False)


def from_gaussians(means_xy, sigma_m, angle_deg, weights) -> Mixture:
    """Build a mixture from explicit components.

    Parameters
    ----------
    means_xy : array_like, shape (k, 2), float, metres
        Component means in the planning frame.
    sigma_m : array_like, shape (k, 2) or (2,), float, metres
        Standard deviations ``[major, minor]`` along the component's own axes (``major`` along
        the direction ``angle_deg``); both > 0.
    angle_deg : array_like, shape (k,) or scalar, float, degrees
        Direction of the first axis, counter-clockwise from east (x).
    weights : array_like, shape (k,), float
        Non-negative mixing weights, normalised here.

    Returns
    -------
    Mixture
        ``covariances[i] = R(θ) diag(σ₁², σ₂²) R(θ)ᵀ``; ``bic`` is None.

    Raises
    ------
    InputError
        Inconsistent shapes, non-positive sigma, negative weights or zero total weight.
    """
    mu = np.atleast_2d(np.asarray(means_xy, dtype=float))
    if mu.ndim != 2 or mu.shape[1] != 2 or mu.shape[0] < 1:
        raise InputError(f"means must have shape (k, 2), got {mu.shape}", "probability.gaussians")
    k = mu.shape[0]
    try:
        sig = np.broadcast_to(np.asarray(sigma_m, dtype=float), (k, 2))
        ang = np.broadcast_to(np.asarray(angle_deg, dtype=float), (k,))
        w = np.broadcast_to(np.asarray(weights, dtype=float), (k,)).copy()
    except ValueError as e:
        raise InputError(f"sigma/angle/weights do not match {k} means", "probability.gaussians") from e
    if not (
        np.all(np.isfinite(mu))
        and np.all(np.isfinite(sig))
        and np.all(np.isfinite(ang))
        and np.all(np.isfinite(w))
    ):
        raise InputError("non-finite Gaussian parameters", "probability.gaussians")
    if np.any(sig <= 0):
        raise InputError("sigma must be > 0", "probability.gaussians")
    if np.any(w < 0) or not w.sum() > 0:
        raise InputError("weights must be >= 0 with a positive sum", "probability.gaussians")
    th = np.radians(ang)
    c, s = np.cos(th), np.sin(th)
    rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)  # (k, 2, 2)
    cov = rot @ (np.einsum("ki,ij->kij", sig**2, np.eye(2))) @ np.transpose(rot, (0, 2, 1))
    cov = 0.5 * (cov + np.transpose(cov, (0, 2, 1)))
    return Mixture(weights=w / w.sum(), means=mu.copy(), covariances=cov)


def mixture_grid(mixture: Mixture, grid: Grid) -> np.ndarray:
    """Probability mass per cell of a mixture on a grid.

    Parameters
    ----------
    mixture : Mixture
    grid : Grid

    Returns
    -------
    ndarray, shape (nx, ny), float64
        ``density(cell centre) * cell_area`` (midpoint rule; accurate when every sigma spans
        several cells). Not renormalised: mass outside the grid is missing from the sum.
    """
    out = np.empty(grid.shape)
    ys = grid.ys
    step = max(1, 2_000_000 // max(grid.ny, 1))  # rows a block: bounded temporaries
    for i in range(0, grid.nx, step):
        X, Y = np.meshgrid(grid.xs[i : i + step], ys, indexing="ij")
        out[i : i + step] = mixture.density(X, Y) * grid.cell_area
    return out


# --------------------------------------------------------------------------------------------


def _fit(
    xy: np.ndarray, components, max_components: int, seed: int, where: str, *, cell_order: bool
) -> Mixture:
    """EM on metric points in a standardised frame; returns a metric Mixture (see fit_raster).

    ``cell_order``: the points are a systematic draw of a raster in cell order, so every m-th
    one is a systematic draw of it too (the search subsample); otherwise that is a seeded
    random one."""
    from sklearn.mixture import GaussianMixture
    from threadpoolctl import threadpool_limits

    n = xy.shape[0]
    centre = xy.mean(axis=0)
    scale = float(np.sqrt(((xy - centre) ** 2).sum(axis=1).mean() / 2.0))
    if not scale > 0:
        raise InputError("all samples coincide: cannot fit a mixture", where)
    z = (xy - centre) / scale

    cap = max(1, n // 3)
    if components == "auto":
        if int(max_components) < 1:
            raise InputError("max_components must be >= 1", "probability.max_components")
        sizes = list(range(1, min(int(max_components), cap) + 1))
    else:
        try:
            k = int(components)
        except (TypeError, ValueError) as e:
            raise InputError(
                f"components must be 'auto' or an integer, got {components!r}", "probability.components"
            ) from e
        if k < 1 or k > cap:
            raise InputError(
                f"components={k} needs between 1 and {cap} for {n} samples", "probability.components"
            )
        sizes = [k]

    stride = max(1, n // _SEARCH_SAMPLES)
    if stride == 1:
        sub = z
    elif cell_order:
        sub = z[::stride]
    else:
        pick = np.random.default_rng(seed).choice(n, size=n // stride, replace=False)
        sub = z[np.sort(pick)]

    def em(k, **init):
        return GaussianMixture(
            n_components=k,
            covariance_type="full",
            random_state=seed,
            n_init=_N_INIT,
            init_params=_INIT,
            max_iter=_MAX_ITER,
            tol=_TOL,
            reg_covar=_REG_COVAR,
            **init,
        )

    with threadpool_limits(limits=1, user_api="blas"):
        best, best_bic, best_score, since = None, np.inf, 0.0, 0
        for k in sizes:
            gm = em(k).fit(sub)
            score = float(gm.score(sub))  # mean log-likelihood of the subsample
            bic = _bic(score, k, n)  # ... as a BIC of all n points
            log.debug(
                "fit: k=%d bic=%.1f iterations=%d converged=%s (%d of %d points)",
                k,
                bic,
                gm.n_iter_,
                gm.converged_,
                sub.shape[0],
                n,
            )
            if bic < best_bic:
                best, best_bic, best_score, since = gm, bic, score, 0
            else:
                since += 1
                if since >= _BIC_PATIENCE:
                    break
        assert best is not None
        if stride > 1:
            k = best.n_components
            warm = em(
                k, weights_init=best.weights_, means_init=best.means_, precisions_init=best.precisions_
            ).fit(z)
            cold = em(k).fit(z)
            s_warm, s_cold = float(warm.score(z)), float(cold.score(z))
            best, best_score = (warm, s_warm) if s_warm > s_cold else (cold, s_cold)
            log.debug(
                "fit: k=%d on all %d points: %d iterations from the subsample's solution, "
                "%d from k-means++; kept %s",
                k,
                n,
                warm.n_iter_,
                cold.n_iter_,
                "the former" if best is warm else "the latter",
            )
        best_bic = _bic(best_score, best.n_components, n)

    # back to metres: x = centre + scale * z; densities scale by 1/scale², so the log-likelihood
    # drops by n*log(scale²) and BIC = -2 logL + p log n rises by 2 n log(scale²).
    w = np.asarray(best.weights_, float)
    means = centre + scale * np.asarray(best.means_, float)
    covs = scale**2 * np.asarray(best.covariances_, float)
    bic_m = best_bic + 4.0 * n * np.log(scale)
    order = np.argsort(-w, kind="stable")
    log.info("fit: %d component(s), BIC %.1f", len(w), bic_m)
    return Mixture(weights=w[order] / w.sum(), means=means[order], covariances=covs[order], bic=float(bic_m))


def _bic(score: float, k: int, n: int) -> float:
    """BIC of a 2-D full-covariance mixture of ``k`` components whose mean log-likelihood on
    ``n`` points is ``score``: ``p = 6k - 1`` free parameters (k means, k covariances, k - 1
    weights). The operations of ``GaussianMixture.bic``, in its order (the same bits)."""
    return float(-2 * score * n + (6 * k - 1) * math.log(n))
