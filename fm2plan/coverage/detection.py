"""Search coverage of flown tracks: swath masks, POA/POD/POS of the zones, detection times, POS(t).

A definite-range sensor of the lane width: a cell is detected when its centre comes within half the
width of a ground track. Written apart from the planning code (STYLE rule 4) so that a stage bug
cannot hide in its own yardstick.

Test hooks (``tests/contracts.py``): ``_tracks``, ``_swath_mask``, ``_SWATHS``, ``_scratch`` and
``_root_limit`` are the kernels' inputs, which the tests check against array references.
"""

from __future__ import annotations

import math

import numpy as np

from fm2plan.core.geometry import as_points, row_norms
from fm2plan.core.model import Grid

__all__ = ["detection_time", "pos_curve", "swath_coverage", "swath_mask"]


def swath_mask(path_xy, width_m: float, grid: Grid, within=None) -> np.ndarray:
    """Cells whose centre lies within ``width_m / 2`` of a ground track.

    Parameters
    ----------
    path_xy : array_like, shape (n, 2) or (n, 3), float, metres
        The ground track (z ignored), planning CRS.
    width_m : float
        Full swath width, metres.
    grid : Grid
    within : array_like of bool, shape (nx, ny), optional
        Only these cells are tested (the others are False).

    Returns
    -------
    ndarray, shape (nx, ny), bool.

    Notes
    -----
    1. The track is resampled every ``h = min(width_m, grid.cell) / 20`` metres; these samples and
       the original vertices cover every segment (its end points included) at most ``h`` apart.
    2. A cell centre is inside when its nearest sample is within ``sqrt((width_m/2)² + (h/2)²)``:
       the distance to the nearest sample overestimates the distance to the polyline by at most
       that, so no cell within the swath is missed and at most a sliver of width
       ``≈ h²/(4·width)`` beyond the swath edge is counted.
    3. A numba kernel (:func:`fm2plan._kernels.swath.swath_cells`) marks, sample by sample, the
       run of cells within that radius in each column the sample's disc spans, with the distance
       arithmetic of a KD-tree query (``scipy.spatial.cKDTree``, which this replaced: the same
       cells), revisiting only the rows the previous sample did not cover.
    """
    if width_m <= 0:
        raise ValueError("width_m must be > 0")
    cand = _candidates(within, grid)
    p = np.ascontiguousarray(as_points(path_xy, "path_xy")[:, :2])
    return _cached_mask(p, width_m, grid, cand).copy()


_SWATHS: dict = {}
_SWATH_CACHE = 8


def _candidates(within, grid: Grid) -> np.ndarray:
    cand = np.ones(grid.shape, dtype=bool) if within is None else np.ascontiguousarray(within, dtype=bool)
    if cand.shape != grid.shape:
        raise ValueError(f"within has shape {cand.shape}, expected {grid.shape}")
    return cand


def _mask_key(p: np.ndarray, width_m: float, grid: Grid, cand: np.ndarray) -> tuple:
    import hashlib

    return (
        hashlib.blake2b(p.tobytes(), digest_size=16).digest(),
        p.shape,
        float(width_m),
        grid,
        hashlib.blake2b(np.packbits(cand).tobytes(), digest_size=16).digest(),
    )


def _remember(key: tuple, mask: np.ndarray) -> None:
    if len(_SWATHS) >= _SWATH_CACHE:
        _SWATHS.pop(next(iter(_SWATHS)))
    _SWATHS[key] = mask


def _cached_mask(p: np.ndarray, width_m: float, grid: Grid, cand: np.ndarray) -> np.ndarray:
    """:func:`swath_mask` of the (n, 2) track ``p``, remembered: the report, the POS curve and
    the figures ask for the same tracks' swaths. The array returned is the cache's: not to be
    changed."""
    key = _mask_key(p, width_m, grid, cand)
    hit = _SWATHS.get(key)
    if hit is None:
        hit = _swath_mask(p, width_m, grid, cand)
        _remember(key, hit)
    return hit


def _swath_mask(p: np.ndarray, width_m: float, grid: Grid, cand: np.ndarray) -> np.ndarray:
    from fm2plan._kernels.swath import swath_cells

    out = np.zeros(grid.shape, dtype=bool)
    if len(p) == 0 or not cand.any():
        return out
    h = min(width_m, grid.cell) / 20.0
    xs, ys, _ = _samples(p, h)
    lim = _root_limit(math.hypot(0.5 * width_m, 0.5 * h))
    swath_cells(
        xs,
        ys,
        lim,
        float(grid.x0),
        float(grid.y0),
        float(grid.cell),
        np.ascontiguousarray(cand),
        out,
        *_scratch(grid.nx),
    )
    return out


def _samples(p: np.ndarray, h: float, t: np.ndarray | None = None):
    """The samples of the swath of the (n, 2) ground track ``p``: its :func:`resample` every
    ``h`` then its vertices, as contiguous x and y, and with ``t`` the time the track reaches
    each; ``(xs, ys, ts or None)``, columns made one at a time (no (m, 2) temporaries).

    A resampled point's time is interpolated along the arc length: between two places the UAV
    leaves the first at its last repeated vertex and reaches the next at its first one, and a
    place itself is first reached at its first vertex (among the vertices). A track that never
    moves is its vertices (its resampling is its first point again).
    """
    t = None if t is None else np.asarray(t, dtype=np.float64)
    px, py = np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1])
    if len(p) < 2:
        return px, py, t
    seg = row_norms(np.diff(p, axis=0))
    moved = seg > 0
    if not moved.any():
        return px, py, t
    keep = np.concatenate([[True], moved])
    s_kept = np.concatenate([[0.0], np.cumsum(seg[moved])])  # resample's arc length
    n = max(int(math.ceil(s_kept[-1] / h - 1e-9)), 1)
    sq = np.linspace(0.0, s_kept[-1], n + 1)  # the resampled points' own
    xs = np.concatenate([np.interp(sq, s_kept, px[keep]), px])
    ys = np.concatenate([np.interp(sq, s_kept, py[keep]), py])
    if t is None:
        return xs, ys, None
    s = np.concatenate([[0.0], np.cumsum(seg)])  # with the hovers: ties, the same end
    j = np.clip(np.searchsorted(s, sq, side="right") - 1, 0, len(s) - 2)
    ds = s[j + 1] - s[j]
    frac = np.clip(np.where(ds > 0, (sq - s[j]) / np.where(ds > 0, ds, 1.0), 0.0), 0.0, 1.0)
    del sq, ds
    tq = t[j] + frac * (t[j + 1] - t[j])
    return xs, ys, np.concatenate([tq, t])


def _root_limit(r: float) -> float:
    """The largest float ``d2`` with ``sqrt(d2) <= r``: ``d2 <= lim`` is the test
    ``sqrt(d2) <= r`` (a nearest-sample distance within the radius) without the root."""
    lim = r * r
    while math.sqrt(lim) > r:
        lim = math.nextafter(lim, -math.inf)
    while math.sqrt(math.nextafter(lim, math.inf)) <= r:
        lim = math.nextafter(lim, math.inf)
    return lim


def _scratch(nx: int) -> tuple[np.ndarray, ...]:
    """The swath kernels' per-column scratch (:mod:`fm2plan._kernels.swath`)."""
    return (
        np.full(nx, -2, np.int64),
        np.zeros(nx, np.int64),
        np.zeros(nx, np.int64),
        np.zeros(nx, np.int64),
        np.zeros(nx, np.int64),
        np.zeros(nx, np.float64),
    )


def swath_coverage(path_xy, width_m: float, grid: Grid, prob, labels) -> dict:
    """Search coverage of a sensor swath swept along a ground track.

    Parameters
    ----------
    path_xy : array_like, shape (n, 2) or (n, 3), float, metres
        The ground track (a 3D path's z is ignored), planning CRS. A list of such tracks is
        accepted too: their swaths are united (a formation).
    width_m : float
        Full swath width on the ground, metres (the sensor footprint).
    grid : Grid
        The grid of ``prob`` and ``labels``.
    prob : array_like, shape (nx, ny), float
        Probability *mass* per cell (density × cell area), summing to at most 1 over the grid.
    labels : array_like, shape (nx, ny), int
        Zone labels, 0 outside the search zones.

    Returns
    -------
    dict
        ``poa_area``: probability mass inside the zones (POA); ``pod``: the fraction of that mass
        whose cell centre lies within ``width_m / 2`` of the ground track (POD, 0..1);
        ``pos = poa_area * pod`` (POS). Also ``area_m2`` (zone area) and ``covered_m2``.

    Notes
    -----
    1. Seen cells: :func:`swath_mask` restricted to the zone cells.
    2. POA = Σ p over zone cells, POD = Σ p over seen zone cells / POA, POS = POA × POD
       (Koopman's search theory: probability of success = area × detection).
    """
    prob = np.asarray(prob, dtype=np.float64)
    labels = np.asarray(labels)
    if prob.shape != grid.shape or labels.shape != grid.shape:
        raise ValueError(f"prob {prob.shape} and labels {labels.shape} must have the grid shape {grid.shape}")
    inside = labels > 0
    poa = float(prob[inside].sum())
    area = float(inside.sum()) * grid.cell_area
    multi = isinstance(path_xy, (list, tuple)) and len(path_xy) > 0 and np.ndim(path_xy[0]) == 2
    paths = list(path_xy) if multi else [path_xy]
    seen = np.zeros(grid.shape, dtype=bool)
    for one in paths:
        seen |= swath_mask(one, width_m, grid, within=inside)
    mass_seen = float(prob[seen].sum())
    pod = mass_seen / poa if poa > 0 else 0.0
    return {
        "poa_area": poa,
        "pod": pod,
        "pos": poa * pod,
        "area_m2": area,
        "covered_m2": float(seen.sum()) * grid.cell_area,
    }


def _tracks(t, path_xy) -> list[tuple[np.ndarray, np.ndarray]]:
    """One timed ground track or a sequence of them as ``[(t, xy), ...]`` (validated)."""
    multi = isinstance(path_xy, (list, tuple)) and len(path_xy) > 0 and np.ndim(path_xy[0]) == 2
    paths = list(path_xy) if multi else [path_xy]
    times = list(t) if multi else [t]
    if len(times) != len(paths):
        raise ValueError(f"{len(paths)} tracks but {len(times)} time arrays")
    out = []
    for tk, pk in zip(times, paths):
        p = as_points(pk, "path_xy")[:, :2]
        tk = np.asarray(tk, dtype=np.float64)
        if tk.shape != (len(p),):
            raise ValueError(f"t has shape {tk.shape}, expected ({len(p)},)")
        if len(tk) > 1 and np.any(np.diff(tk) < 0):
            raise ValueError("t must be non-decreasing")
        out.append((tk, p))
    return out


def detection_time(t, path_xy, width_m: float, grid: Grid, within=None) -> np.ndarray:
    """When each cell is first seen by a sensor swath swept along one or more timed ground tracks.

    Parameters
    ----------
    t : array_like, shape (n,), float, seconds, non-decreasing; or a sequence of such arrays
        Time of every vertex of ``path_xy`` (a common time base for several tracks).
    path_xy : array_like, shape (n, 2) or (n, 3), float, metres; or a sequence of such arrays
        The ground track(s) in the planning CRS (z ignored); positions move linearly between
        vertices. Several tracks are united (a formation: every UAV's swath counts).
    width_m : float
        Full swath width, metres.
    grid : Grid
    within : array_like of bool, shape (nx, ny), optional
        Only these cells are tested (the others are never seen).

    Returns
    -------
    ndarray, shape (nx, ny), float64, seconds: the first time a track passes within
    ``width_m / 2`` of the cell centre, ``inf`` for cells never seen.

    Notes
    -----
    "Within ``width_m / 2``" is :func:`swath_mask`'s test, so the seen cells (finite times) are
    exactly the union of the tracks' swath masks and every coverage number agrees with
    :func:`swath_coverage`.

    1. Each track is sampled as :func:`swath_mask` samples it (every ``h = min(width_m,
       grid.cell) / 20`` metres plus its vertices); a sample's time is interpolated along the arc
       length (a repeated vertex, a hover, is reached at its first time).
    2. A cell's time is the earliest time of a sample within ``R = sqrt((width_m/2)² + (h/2)²)``
       (plus 1e-6 m for rounding) of its centre, over every track: a numba kernel
       (:func:`fm2plan._kernels.swath.swath_and_times`) visits each sample's disc of cells as
       :func:`swath_mask` does, keeping the minimum, and makes the track's swath mask in the
       same pass (remembered for :func:`swath_coverage`); a sample no earlier than the one
       before it skips the cells that one already reached. The cost is about ``samples ×
       columns of a disc``; no loop over times or cells. (It replaced a KD-tree search over
       blocks of samples: the same times, tested.)
    3. Cells outside the swath masks (step 1's test) are ``inf``.
    """
    from fm2plan._kernels.swath import first_times, swath_and_times

    if width_m <= 0:
        raise ValueError("width_m must be > 0")
    tracks = _tracks(t, path_xy)
    cand = _candidates(within, grid)
    seen = np.zeros(grid.shape, dtype=bool)
    out = np.full(grid.shape, np.inf)
    h = min(width_m, grid.cell) / 20.0
    r_mask = math.hypot(0.5 * width_m, 0.5 * h)
    radius = r_mask + 1e-6  # swath_mask's radius, and rounding
    g = (float(grid.x0), float(grid.y0), float(grid.cell))
    for tk, p in tracks:
        p = np.ascontiguousarray(p)
        key = _mask_key(p, width_m, grid, cand)
        mask = _SWATHS.get(key)
        xs, ys, ts = _samples(p, h, tk)  # the samples of the mask and the times
        if mask is not None:
            first_times(xs, ys, ts, radius * radius, *g, cand, out, *_scratch(grid.nx))
        else:  # both in one pass, the mask remembered
            mask = np.zeros(grid.shape, dtype=bool)
            if len(p) and cand.any():
                swath_and_times(
                    xs, ys, ts, _root_limit(r_mask), radius * radius, *g, cand, mask, out, *_scratch(grid.nx)
                )
            _remember(key, mask)
        seen |= mask
    out[~seen] = np.inf
    return out


def pos_curve(
    t, path_xy, width_m: float, grid: Grid, prob, labels, *, sortie_bounds=None, n_points: int = 500
) -> dict:
    """Cumulative probability of success POS(t) of one or more timed ground tracks.

    Parameters
    ----------
    t : array_like, shape (n,), float, seconds; or a sequence of such arrays
        Time of every vertex (time since launch; one time base for all tracks).
    path_xy : array_like, shape (n, 2) or (n, 3), float, metres; or a sequence of such arrays
        The ground track(s), planning CRS. Several tracks are united (every UAV's swath counts).
    width_m : float
        Full swath width on the ground, metres.
    grid : Grid
        The grid of ``prob`` and ``labels``.
    prob : array_like, shape (nx, ny), float
        Probability *mass* per cell (density × cell area), summing to at most 1 over the grid,
        as in :func:`swath_coverage`.
    labels : array_like, shape (nx, ny), int
        Zone labels, 0 outside the search zones (only zone cells count, as in the coverage).
    sortie_bounds : array_like, shape (k,), seconds, optional
        Times that must be on the curve (sortie boundaries): added to the sample times.
    n_points : int
        Number of evenly spaced sample times from the first to the last vertex time (≥ 2).

    Returns
    -------
    dict
        ``t_s`` : ndarray, shape (m,), float64, seconds, increasing (m ≤ n_points + k);
        ``pos`` : ndarray, shape (m,), float64, POS at those times (non-decreasing);
        ``final_pos`` : POS at the end, equal to ``swath_coverage(...)["pos"]`` of the same
        tracks; ``t50_s``, ``t90_s`` : the exact first times POS reaches 50 % and 90 % of
        ``final_pos`` (None when ``final_pos`` is 0); ``poa_area`` : the zones' POA.

    Notes
    -----
    POS(t) = Σ over the zone cells seen by time t of their probability mass: POA × POD of what
    has been covered so far (POD = 1 inside the swath, 0 outside, as :func:`swath_coverage`).
    It is relative to the total probability on the grid, not to the zones' POA, so it ends at
    the report's coverage ``pos``; ``pos / poa_area`` is the POD reached so far.

    1. :func:`detection_time` gives every zone cell's first-detection time.
    2. Seen cells sorted by that time and their masses summed cumulatively give the exact step
       function; it is sampled at the requested times and ``t50_s``/``t90_s`` are read from it
       (binary search), not from the samples.
    """
    prob = np.asarray(prob, dtype=np.float64)
    labels = np.asarray(labels)
    if prob.shape != grid.shape or labels.shape != grid.shape:
        raise ValueError(f"prob {prob.shape} and labels {labels.shape} must have the grid shape {grid.shape}")
    if n_points < 2:
        raise ValueError("n_points must be >= 2")
    tracks = _tracks(t, path_xy)
    inside = labels > 0
    tau = detection_time(t, path_xy, width_m, grid, within=inside)
    seen = np.isfinite(tau)
    order = np.argsort(tau[seen], kind="stable")
    t_seen = tau[seen][order]
    cum = np.cumsum(prob[seen][order])
    final = float(cum[-1]) if len(cum) else 0.0
    spans = [(float(tk[0]), float(tk[-1])) for tk, _ in tracks if len(tk)]
    t0 = min((a for a, _ in spans), default=0.0)
    t1 = max((b for _, b in spans), default=0.0)
    ts = np.linspace(t0, t1, int(n_points))
    if sortie_bounds is not None:
        b = np.asarray(sortie_bounds, dtype=np.float64).ravel()
        ts = np.concatenate([ts, b[(b >= t0) & (b <= t1)]])
    ts = np.unique(ts)
    pos = np.concatenate([[0.0], cum])[np.searchsorted(t_seen, ts, side="right")]

    def reach(frac: float):
        if final <= 0:
            return None
        k = int(np.searchsorted(cum, frac * final, side="left"))
        return float(t_seen[min(k, len(t_seen) - 1)])

    return {
        "t_s": ts,
        "pos": pos,
        "final_pos": final,
        "t50_s": reach(0.5),
        "t90_s": reach(0.9),
        "poa_area": float(prob[inside].sum()),
    }
