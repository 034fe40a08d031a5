"""Stage ``skeleton``: Gaussian mixture → search zones with their medial axes.

Paper §3.1 steps 2–3: the zones are the cells where the mixture density reaches a level; each
connected zone gets its medial axis (the skeleton of the zone, pruned to its main curve). For an
isolated Gaussian the axis is the ellipse's major axis; for overlapping Gaussians it is a curve.

Everything is in the metric planning frame on the planning grid (``[ix, iy]``, axis 0 east).
"""

from __future__ import annotations

import logging

import numpy as np

from fm2plan.core.geometry import arc_length, points_at, ring_signed_area
from fm2plan.core.gridops import bilinear, march_to_edge
from fm2plan.core.model import Grid, Mixture, Zone, Zones
from fm2plan.errors import InputError

log = logging.getLogger(__name__)

__all__ = ["skeleton"]

MIN_ZONE_CELLS = 4  # connected components smaller than this are specks and are dropped
CONNECTIVITY = 8  # zones are 8-connected components of the level set
_SMOOTH_SIGMA_CELLS = 2.0  # Gaussian smoothing of the axis polyline, in cells of arc length


def skeleton(
    mixture: Mixture,
    grid: Grid,
    *,
    mass: float | None = None,
    density: float | None = None,
    forbidden: np.ndarray | None = None,
    unreachable: np.ndarray | None = None,
    support: np.ndarray | None = None,
) -> Zones:
    """Search zones (density level set) and their medial axes.

    Parameters
    ----------
    mixture : Mixture
        The fitted probability model, metric.
    grid : Grid
        The planning grid the zones are rasterised on.
    mass : float, optional
        Probability mass in (0, 1) of the highest-density region to cover.
    density : float, optional
        Density level, per m². Exactly one of ``mass`` and ``density`` is given.
    forbidden : ndarray, shape (nx, ny), bool, optional
        Cells that cannot be searched (no-fly zones, grown by the room a UAV keeps): the level is
        that of the whole grid, the zones are the level set without them, and their share of the
        level set's probability is :attr:`Zones.excluded_poa`.
    unreachable : ndarray, shape (nx, ny), bool, optional
        Cells no legal route reaches (beyond cliffs higher than the band under the ceiling,
        :mod:`fm2plan.flight.band`): cut out like ``forbidden``; their share of the level set's
        probability is :attr:`Zones.unreachable_poa` (the cells in both count there).
    support : ndarray, shape (nx, ny), bool, optional
        Cells where the target can be: those of a probability raster that hold some of it. The
        mixture's density is taken as zero on the others before anything else (the level, the
        zones, their POA), so no zone covers ground where the input holds nothing: the ground a
        posterior has emptied (searched by a definite-range sensor, ``fm2plan update``), which a
        mixture fitted to it spreads over (its Gaussians cannot have holes), or land in a sea
        search. None: every cell.

    Returns
    -------
    Zones
        ``labels`` (nx, ny) int32 (0 outside, 1..n inside, zones sorted by decreasing POA),
        ``level`` (per m²) and one :class:`Zone` per label with ``area_m2`` (cells × cell area),
        ``poa`` (the zone's share of the mixture's mass *on the grid*), ``outline`` (closed CCW
        metric ring of the cell mask) and ``axis`` (metric polyline from zone edge to zone edge).

    Raises
    ------
    InputError
        Neither or both of ``mass``/``density``, a value out of range, or no zone at that level.

    Notes
    -----
    1. Density ``f`` at the cell centres (zero off ``support``); cell masses ``m = f * cell²``
       renormalised to sum 1 over the grid (so ``mass`` is relative to the part of the mixture
       the grid holds).
    2. Level: ``density`` as given, or for ``mass`` the highest-density region — sort the cell
       masses in decreasing order, cumulate, and take the density of the first cell at which the
       cumulative mass reaches ``mass``.
    3. Zones: 8-connected components of ``f >= level``; components of fewer than
       ``MIN_ZONE_CELLS`` (4) cells are dropped; the rest are relabelled by decreasing POA.
    4. Outline: ``skimage.measure.find_contours`` of the zero-padded zone mask at 0.5, the longest
       ring (the outer boundary), oriented counter-clockwise.
    5. Medial axis: ``skimage.morphology.medial_axis`` of the zone mask (with the distance to the
       boundary ``r``), then the longest geodesic path in its 8-neighbour pixel graph (two Dijkstra
       sweeps: farthest pixel from an arbitrary one, then farthest from that) — this prunes every
       spur. Each end is trimmed while ``r`` grows faster than half the arc length over 3 cells
       (a branch running straight to the boundary, e.g. a corner spur at a tip). The path is resampled at
       one cell, smoothed with a Gaussian of ``max(2, median r / 2)`` cells of arc length
       (light next to the zone's width: it removes the pixel staircase, not the bends),
       and each end is extended along its end tangent (principal direction of the last
       ``max(5, 2 r)`` cells) to the zone edge,
       found by bisection on the bilinear interpolation of the zone indicator at 0.5 (the same
       sub-cell boundary as the outline). A zone around a hole (a ring) gets its skeleton's main loop
       instead, as a closed polyline (first point == last point), smoothed periodically. Zones too round
       for a skeleton curve (nothing left after
       trimming) get the principal axis of their cells through the centroid instead.

    For an isolated Gaussian the level set is an ellipse with semi-axes ``σ₁√q, σ₂√q``,
    ``q = -2 ln(2π σ₁ σ₂ level / w)``; the axis is its major diameter, length ``2 σ₁ √q`` up to
    the half-cell raster boundary.

    References
    ----------
    Paper §3.1 steps 2–3 (Voronoi/skeleton of the zones).
    """
    from scipy import ndimage

    if (mass is None) == (density is None):
        raise InputError("give exactly one of mass or density", "area")
    from fm2plan.coverage.fit import mixture_grid

    f = mixture_grid(mixture, grid) / grid.cell_area  # density, computed by row blocks
    if not np.all(np.isfinite(f)):
        raise InputError("mixture density is not finite on the grid", "probability")
    if support is not None:
        if np.shape(support) != f.shape:
            raise InputError(f"support mask shape {np.shape(support)} != grid {f.shape}", "probability")
        f = np.where(np.asarray(support, dtype=bool), f, 0.0)
    m = f * grid.cell_area
    total = m.sum()
    if not total > 0:
        raise InputError("the mixture has no mass on the planning grid", "probability")
    mn = m / total

    if density is not None:
        level = float(density)
        if not level > 0:
            raise InputError("density level must be > 0", "area.density")
    else:
        mass = float(mass)
        if not 0 < mass < 1:
            raise InputError("mass must be in (0, 1)", "area.mass")
        order = np.argsort(-mn, axis=None, kind="stable")
        cum = np.cumsum(mn.ravel()[order])
        n_in = int(np.searchsorted(cum, mass, side="left")) + 1
        n_in = min(n_in, cum.size)
        level = float(f.ravel()[order[n_in - 1]])
    mask = f >= level
    excluded = unreached = 0.0
    if forbidden is not None or unreachable is not None:
        cut = np.zeros(mask.shape, bool)
        for name, arr in (("forbidden", forbidden), ("unreachable", unreachable)):
            if arr is not None and np.shape(arr) != mask.shape:
                raise InputError(f"{name} mask shape {np.shape(arr)} != grid {mask.shape}", "airspace.no_fly")
        if unreachable is not None:
            unreachable = np.asarray(unreachable, dtype=bool)
            unreached = float(mn[mask & unreachable].sum())
            cut |= unreachable
        if forbidden is not None:
            forbidden = np.asarray(forbidden, dtype=bool)
            excluded = float(mn[mask & forbidden & ~cut].sum())
            if mask.any() and not (mask & ~(forbidden & ~cut)).any():
                raise InputError("the no-fly zones cover every search zone", "airspace.no_fly")
            cut |= forbidden
        if mask.any() and not (mask & ~cut).any():
            raise InputError(
                "no search zone can be reached within the band between flight.min_agl_m and the "
                "ceiling (cliffs higher than the band cut them off); raise airspace.ceiling_agl_m",
                "airspace.ceiling_agl_m",
            )
        mask &= ~cut
        if excluded > 0:
            log.info("skeleton: %.3f of the probability lies in no-fly zones (not searchable)", excluded)
        if unreached > 0:
            log.info("skeleton: %.3f of the probability lies beyond cliffs (not searchable)", unreached)

    structure = np.ones((3, 3), bool) if CONNECTIVITY == 8 else None
    lab, n = ndimage.label(mask, structure=structure)
    if n == 0:
        raise InputError(f"no cell reaches the density level {level:.3g} /m²", "area")
    idx = np.arange(1, n + 1)
    sizes = ndimage.sum_labels(np.ones_like(f), lab, idx)
    poas = ndimage.sum_labels(mn, lab, idx)
    keep = [(float(poas[i]), int(idx[i])) for i in range(n) if sizes[i] >= MIN_ZONE_CELLS]
    if not keep:
        raise InputError(
            f"only specks (< {MIN_ZONE_CELLS} cells) reach the density level {level:.3g} /m²", "area"
        )
    keep.sort(key=lambda t: (-t[0], t[1]))
    remap = np.zeros(n + 1, np.int32)
    for new, (_, old) in enumerate(keep, start=1):
        remap[old] = new
    labels = remap[lab].astype(np.int32)
    dropped = n - len(keep)
    if dropped:
        log.info("skeleton: dropped %d speck(s) below %d cells", dropped, MIN_ZONE_CELLS)

    zones = []
    for new, (poa, _) in enumerate(keep, start=1):
        zmask = labels == new
        area = float(zmask.sum()) * grid.cell_area
        outline = zone_outline(zmask, grid)
        axis = zone_axis(zmask, grid)
        zones.append(Zone(label=new, area_m2=area, poa=poa, axis=axis, outline=outline))
        log.debug("skeleton: zone %d area %.0f m² poa %.3f axis %d pts", new, area, poa, len(axis))
    log.info("skeleton: level %.3g /m², %d zone(s), POA %.3f", level, len(zones), sum(z.poa for z in zones))
    return Zones(
        grid=grid, labels=labels, level=level, zones=zones, excluded_poa=excluded, unreachable_poa=unreached
    )


# --------------------------------------------------------------------------------------------


def _crop(zmask: np.ndarray, pad: int = 2):
    """Bounding box of a mask with ``pad`` cells of zeros around it; returns (sub, i0, j0)."""
    ii, jj = np.nonzero(zmask)
    i0, i1 = ii.min(), ii.max() + 1
    j0, j1 = jj.min(), jj.max() + 1
    sub = np.zeros((i1 - i0 + 2 * pad, j1 - j0 + 2 * pad), bool)
    sub[pad:-pad, pad:-pad] = zmask[i0:i1, j0:j1]
    return sub, i0 - pad, j0 - pad


def zone_outline(zmask: np.ndarray, grid: Grid) -> np.ndarray:
    """Outer boundary of a cell mask as a closed CCW metric ring (contour of the mask at 0.5)."""
    from skimage.measure import find_contours

    sub, i0, j0 = _crop(zmask)
    rings = find_contours(sub.astype(float), 0.5)
    ring = max(rings, key=lambda r: ring_signed_area(r) if len(r) > 2 else 0.0)
    if ring_signed_area(ring) < 0:
        ring = ring[::-1]
    if not np.array_equal(ring[0], ring[-1]):
        ring = np.vstack([ring, ring[:1]])
    x, y = grid.ij_to_xy(ring[:, 0] + i0, ring[:, 1] + j0)
    return np.column_stack([x, y])


def _resample(poly: np.ndarray, step: float) -> np.ndarray:
    """Polyline resampled at (about) ``step`` arc length, ends kept."""
    s = arc_length(poly)
    if s[-1] <= 0:
        return poly[:1].copy()
    n = max(2, int(np.ceil(s[-1] / step)) + 1)
    return points_at(poly, np.linspace(0.0, s[-1], n), s)


def _graph(skel: np.ndarray):
    """Pixels (k, 2) of a skeleton and its 8-neighbour graph (CSR, weights 1 or √2)."""
    from scipy.sparse import coo_matrix

    pix = np.argwhere(skel)
    k = len(pix)
    index = -np.ones(skel.shape, np.int64)
    index[pix[:, 0], pix[:, 1]] = np.arange(k)
    rows, cols, wts = [], [], []
    for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
        b = pix + (di, dj)
        ok = (b[:, 0] >= 0) & (b[:, 0] < skel.shape[0]) & (b[:, 1] >= 0) & (b[:, 1] < skel.shape[1])
        a, b = pix[ok], b[ok]
        nb = index[b[:, 0], b[:, 1]]
        ok = nb >= 0
        rows.append(index[a[ok, 0], a[ok, 1]])
        cols.append(nb[ok])
        wts.append(np.full(int(ok.sum()), np.hypot(di, dj)))
    g = coo_matrix((np.concatenate(wts), (np.concatenate(rows), np.concatenate(cols))), shape=(k, k)).tocsr()
    return pix, g + g.T


def _walk(pred: np.ndarray, a: int, b: int) -> list[int]:
    path = [b]
    while path[-1] != a:
        path.append(int(pred[path[-1]]))
    return path[::-1]


def _longest_path(skel: np.ndarray):
    """Pixels (k, 2) of the longest geodesic path in an 8-connected skeleton (two Dijkstras)."""
    from scipy.sparse.csgraph import connected_components, dijkstra

    if skel.sum() < 2:
        return np.argwhere(skel)
    pix, g = _graph(skel)
    start = 0
    ncomp, comp = connected_components(g, directed=False)
    if ncomp > 1:  # work on the largest connected piece
        start = int(np.flatnonzero(comp == np.bincount(comp).argmax())[0])
    d0 = dijkstra(g, directed=False, indices=start)
    a = int(np.argmax(np.where(np.isfinite(d0), d0, -1.0)))
    d1, pred = dijkstra(g, directed=False, indices=a, return_predecessors=True)
    b = int(np.argmax(np.where(np.isfinite(d1), d1, -1.0)))
    return pix[np.array(_walk(pred, a, b))]


def _loop_path(skel: np.ndarray):
    """Pixels (k, 2) of the main loop of a skeleton around a hole, or None if it has no loop.

    Strip the tree parts (repeatedly drop pixels with one neighbour or none), take two far-apart
    pixels ``a, b`` of what remains, the shortest path ``a → b``, and the shortest path back
    ``b → a`` avoiding the first one's interior: together one closed loop.
    """
    from scipy.sparse.csgraph import dijkstra

    pix, g = _graph(skel)
    alive = np.ones(len(pix), bool)
    g = g.tocsr()
    while True:
        deg = np.asarray((g[alive][:, alive] > 0).sum(axis=1)).ravel()
        drop = deg <= 1
        if not drop.any():
            break
        idx = np.flatnonzero(alive)
        alive[idx[drop]] = False
        if not alive.any():
            return None
    idx = np.flatnonzero(alive)
    h = g[idx][:, idx]
    d0 = dijkstra(h, directed=False, indices=0)
    a = int(np.argmax(np.where(np.isfinite(d0), d0, -1.0)))
    d1, pred = dijkstra(h, directed=False, indices=a, return_predecessors=True)
    b = int(np.argmax(np.where(np.isfinite(d1), d1, -1.0)))
    first = _walk(pred, a, b)
    keep = np.ones(len(idx), bool)
    keep[first[1:-1]] = False
    from scipy.sparse import diags

    cut = diags(keep.astype(float))
    h2 = (cut @ h @ cut).tocsr()
    h2.eliminate_zeros()  # explicit zeros would be 0-length edges
    d2, pred2 = dijkstra(h2, directed=False, indices=b, return_predecessors=True)
    if not np.isfinite(d2[a]) or d2[a] < 0.5 * d1[b]:
        return None
    back = _walk(pred2, b, a)
    loop = first + back[1:]
    return pix[idx[np.array(loop)]]


def _principal_axis(sub: np.ndarray, ind: np.ndarray, i0: int, j0: int) -> np.ndarray:
    """Centroid ± principal direction of the zone's cells, marched to the edge (fractional ij)."""
    ij = np.argwhere(sub).astype(float)
    c = ij.mean(axis=0)
    if len(ij) > 1:
        w, v = np.linalg.eigh(np.cov(ij.T))
        d = v[:, np.argmax(w)]
    else:
        d = np.array([1.0, 0.0])
    # the centroid of a non-convex zone may fall outside it: use the nearest zone cell then
    if bilinear(ind, c[0:1], c[1:2], 0.0)[0] < 0.5:
        c = ij[np.argmin(((ij - c) ** 2).sum(axis=1))]
    dirs = np.array([d, -d])
    lens = march_to_edge(ind, np.array([c, c]), dirs, float(sum(sub.shape)))
    return np.array([c + lens[1] * dirs[1], c + lens[0] * dirs[0]])


def zone_axis(zmask: np.ndarray, grid: Grid) -> np.ndarray:
    """Medial axis of one zone as a metric polyline from edge to edge (see skeleton Notes 5)."""
    from scipy.ndimage import binary_fill_holes, gaussian_filter1d
    from skimage.morphology import medial_axis

    sub, i0, j0 = _crop(zmask)
    ind = sub.astype(float)
    skel, dist = medial_axis(sub, return_distance=True, rng=0)
    ij = None
    if (binary_fill_holes(sub) & ~sub).sum() >= MIN_ZONE_CELLS:
        loop = _loop_path(skel)
        if loop is not None and len(loop) >= 8:
            # a zone around a hole: the axis is a closed loop (first point == last point)
            r = dist[loop[:, 0], loop[:, 1]]
            ring = _resample(loop.astype(float), 1.0)[:-1]
            sigma = max(_SMOOTH_SIGMA_CELLS, 0.5 * float(np.median(r)))
            ring = np.column_stack(
                [
                    gaussian_filter1d(ring[:, 0], sigma, mode="wrap"),
                    gaussian_filter1d(ring[:, 1], sigma, mode="wrap"),
                ]
            )
            ij = np.vstack([ring, ring[:1]])
            x, y = grid.ij_to_xy(ij[:, 0] + i0, ij[:, 1] + j0)
            return np.column_stack([x, y])
    path = _longest_path(skel).astype(float)  # fractional (sub-grid) indices, cells
    if len(path) >= 3:
        r = dist[path[:, 0].astype(int), path[:, 1].astype(int)]
        lo, hi = _trim_spurs(path, r)
        if hi - lo >= 2:
            core = _resample(path[lo : hi + 1], 1.0)
            sigma = max(_SMOOTH_SIGMA_CELLS, 0.5 * float(np.median(r[lo : hi + 1])))
            if len(core) >= 5:
                core = np.column_stack(
                    [
                        gaussian_filter1d(core[:, 0], sigma, mode="nearest"),
                        gaussian_filter1d(core[:, 1], sigma, mode="nearest"),
                    ]
                )
            ij = _extend(core, ind, sub, float(r[lo]), float(r[hi]))
    if ij is None:
        ij = _principal_axis(sub, ind, i0, j0)
    x, y = grid.ij_to_xy(ij[:, 0] + i0, ij[:, 1] + j0)
    return np.column_stack([x, y])


def _trim_spurs(path: np.ndarray, r: np.ndarray) -> tuple[int, int]:
    """Indices ``lo, hi`` of the path without its end branches that run straight to the boundary.

    Walking in from an end, the inscribed radius ``r`` grows at rate ``|dr/ds| ≈ 1`` along a branch
    that heads for the boundary (a spur, or the last stretch of an ellipse's axis, which is straight
    anyway); along the ridge it grows slowly. Trim while the slope over 3 cells exceeds 1/2.
    """
    s = arc_length(path)
    n = len(path)
    lo = 0
    while lo < n - 1:
        j = int(np.searchsorted(s, s[lo] + 3.0))
        if j >= n or (r[j] - r[lo]) <= 0.5 * (s[j] - s[lo]):
            break
        lo += 1
    hi = n - 1
    while hi > lo:
        j = int(np.searchsorted(s, s[hi] - 3.0, side="right")) - 1
        if j < 0 or (r[j] - r[hi]) <= 0.5 * (s[hi] - s[j]):
            break
        hi -= 1
    return lo, hi


def _end_direction(core: np.ndarray, s: np.ndarray, back: float, at_end: bool) -> np.ndarray:
    """Outward unit tangent at one end: principal direction of the points within ``back``."""
    sel = (s >= s[-1] - back) if at_end else (s <= back)
    pts = core[sel]
    if len(pts) < 2:
        pts = core[-2:] if at_end else core[:2]
    c = pts - pts.mean(axis=0)
    w, v = np.linalg.eigh(c.T @ c)
    d = v[:, np.argmax(w)]
    out = (pts[-1] - pts[0]) if at_end else (pts[0] - pts[-1])
    if d @ out < 0:
        d = -d
    return d / np.linalg.norm(d)


def _extend(core: np.ndarray, ind: np.ndarray, sub: np.ndarray, r0: float, r1: float) -> np.ndarray | None:
    """Extend both ends of a polyline (fractional ij) along their end tangents to the zone edge.

    The tangent is the principal direction of the last ``max(5, 2 r_end)`` cells (at most a third
    of the polyline), ``r_end`` the inscribed radius at that end.
    """
    s = arc_length(core)
    L = s[-1]
    if L <= 0:
        return None
    d0 = _end_direction(core, s, min(max(5.0, 2.0 * r0), L / 3.0), at_end=False)
    d1 = _end_direction(core, s, min(max(5.0, 2.0 * r1), L / 3.0), at_end=True)
    lens = march_to_edge(ind, np.array([core[0], core[-1]]), np.array([d0, d1]), float(sum(sub.shape)))
    return np.vstack([core[0] + lens[0] * d0, core, core[-1] + lens[1] * d1])
