"""Mission metrics, computed from the typed values only (never from stage internals).

These are the numbers in ``report.json`` and the checks the tests make on whole missions: path
length, turn rate, climb angle, separation between UAVs, search coverage (POA, POD, POS) and its
growth over mission time (POS(t), :func:`pos_curve`). They are written independently of the stage
code on purpose, so a stage bug cannot hide itself in its own yardstick (STYLE rule 4: costs and
metrics live apart from the algorithms).

This module imports numpy (and scipy lazily).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from fm2plan.core.model import Grid, Track

__all__ = ["arc_length", "closest_approach", "detection_time", "envelope_metrics", "max_climb_deg",
           "max_turn_deg_per_m", "min_pairwise_distance", "path_length", "points_at", "pos_curve",
           "resample", "swath_coverage", "swath_mask", "turn_rate_deg_per_m"]


def _points(xyz, name: str = "xyz") -> np.ndarray:
    p = np.asarray(xyz, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"{name} must have shape (n, 2) or (n, 3), got {p.shape}")
    return p


def _row_norms(d: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(d, axis=1)`` of an (n, k) array, bit for bit (``sqrt`` of the squares
    summed left to right, as ``add.reduce`` over a short axis does), without its (n, k)
    temporaries."""
    out = d[:, 0] * d[:, 0]
    for k in range(1, d.shape[1]):
        out += d[:, k] * d[:, k]
    return np.sqrt(out, out=out)


def path_length(xyz) -> float:
    """Length of a polyline.

    Parameters
    ----------
    xyz : array_like, shape (n, 2) or (n, 3), float, metres

    Returns
    -------
    float, metres (0 for fewer than two points).
    """
    p = _points(xyz)
    if len(p) < 2:
        return 0.0
    return float(_row_norms(np.diff(p, axis=0)).sum())


def arc_length(xyz) -> np.ndarray:
    """Cumulative arc length at every vertex of a polyline.

    Parameters
    ----------
    xyz : array_like, shape (n, d), float, metres

    Returns
    -------
    ndarray, shape (n,), float64, metres, starting at 0.
    """
    p = np.asarray(xyz, dtype=np.float64)
    if len(p) == 0:
        return np.zeros(0)
    if p.ndim != 2 or p.shape[1] == 0:
        return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    return np.concatenate([[0.0], np.cumsum(_row_norms(np.diff(p, axis=0)))])


def points_at(xyz, s_query, s=None) -> np.ndarray:
    """Points at given arc lengths along a polyline (linear between vertices, clamped at the ends).

    Parameters
    ----------
    xyz : array_like, shape (n, d), float, metres
    s_query : array_like, shape (m,), metres
    s : array_like, shape (n,), optional
        The polyline's :func:`arc_length` when already known.

    Returns
    -------
    ndarray, shape (m, d), float64.
    """
    p = np.asarray(xyz, dtype=np.float64)
    s = arc_length(p) if s is None else np.asarray(s, dtype=np.float64)
    q = np.asarray(s_query, dtype=np.float64)
    return np.stack([np.interp(q, s, p[:, k]) for k in range(p.shape[1])], axis=1)


def ring_signed_area(ring) -> float:
    """Shoelace signed area of a closed or open ring, from its first two coordinates.

    Parameters
    ----------
    ring : array_like, shape (n, >= 2), float, metres (or degrees)

    Returns
    -------
    float, > 0 when counter-clockwise; 0 for fewer than three points.
    """
    r = np.asarray(ring, dtype=np.float64)
    if r.ndim != 2 or len(r) < 3:
        return 0.0
    x, y = r[:, 0], r[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def resample(xyz, step_m: float) -> np.ndarray:
    """Points at equal arc-length spacing along a polyline (both ends kept).

    Parameters
    ----------
    xyz : array_like, shape (n, d), float, metres
    step_m : float
        Target spacing, metres; the actual spacing is ``length / ceil(length / step_m)``.

    Returns
    -------
    ndarray, shape (m, d), float64. Repeated points are dropped first.
    """
    p = _points(xyz)
    if step_m <= 0:
        raise ValueError("step_m must be > 0")
    seg = _row_norms(np.diff(p, axis=0)) if len(p) else np.zeros(0)
    moved = seg > 0
    keep = np.concatenate([[True], moved])
    p = p[keep]
    if len(p) < 2:
        return p.copy()
    # the kept points' chords are the segments that move (a repeated point's next chord starts
    # at the same coordinates): their arc length is arc_length(p)'s, bit for bit
    s = np.concatenate([[0.0], np.cumsum(seg[moved])])
    n = max(int(math.ceil(s[-1] / step_m - 1e-9)), 1)
    return points_at(p, np.linspace(0.0, s[-1], n + 1), s)


def turn_rate_deg_per_m(xyz, resample_m: float) -> np.ndarray:
    """Turn rate at every interior point of the polyline resampled at ``resample_m``.

    Parameters
    ----------
    xyz : array_like, shape (n, 2) or (n, 3), float, metres
    resample_m : float
        Arc-length step of the resampling, metres.

    Returns
    -------
    ndarray, shape (m - 2,), float64, degrees per metre.

    Notes
    -----
    The angle between consecutive chords of the resampled path divided by the step. On a circle of
    radius R this is ``2 asin(h / 2R) / h`` → ``1/R`` rad/m as the step h → 0 (the curvature).
    A sharp corner of angle θ shows up as θ/h: it grows as the step shrinks, as it should.
    """
    q = resample(xyz, resample_m)
    if len(q) < 3:
        return np.zeros(0)
    d = np.diff(q, axis=0)
    h = _row_norms(d)
    u = d / h[:, None]
    cos = np.clip(np.einsum("ij,ij->i", u[:-1], u[1:]), -1.0, 1.0)
    ang = np.arccos(cos)
    return np.degrees(ang) / (0.5 * (h[:-1] + h[1:]))


def max_turn_deg_per_m(xyz, resample_m: float) -> float:
    """Largest turn rate along a path (see :func:`turn_rate_deg_per_m`), degrees per metre."""
    r = turn_rate_deg_per_m(xyz, resample_m)
    return float(r.max()) if r.size else 0.0


def max_climb_deg(xyz) -> float:
    """Steepest segment of a 3D polyline, degrees from horizontal (climb or descent).

    Parameters
    ----------
    xyz : array_like, shape (n, 3), float, metres

    Returns
    -------
    float, degrees in [0, 90]; segments of zero length are skipped.
    """
    p = _points(xyz)
    if p.shape[1] != 3 or len(p) < 2:
        return 0.0
    d = np.diff(p, axis=0)
    horiz = np.hypot(d[:, 0], d[:, 1])
    vert = np.abs(d[:, 2])
    ok = (horiz > 0) | (vert > 0)
    if not ok.any():
        return 0.0
    return float(np.degrees(np.arctan2(vert[ok], horiz[ok])).max())


def envelope_metrics(t, xyz) -> dict:
    """What a timed track asks of its vehicle, measured between consecutive samples.

    Parameters
    ----------
    t : array_like, shape (n,), seconds, strictly increasing
    xyz : array_like, shape (n, 3), metres

    Returns
    -------
    dict
        ``max_speed_mps`` (3D), ``max_climb_mps``, ``max_descent_mps`` (vertical rates of the
        segments), ``min_horizontal_speed_mps``, ``accel_p99_mps2`` and ``accel_max_mps2``
        (``|v_{k+1} - v_k|`` over the time between the segments' mid-points), ``max_curvature_per_m``
        and ``min_turn_radius_m`` (horizontal: heading change over the mean horizontal step, where
        the UAV moves at least 1 cm). Values are None for fewer than 3 samples.
    """
    t = np.asarray(t, dtype=np.float64)
    p = _points(xyz)
    out = dict.fromkeys(("max_speed_mps", "max_climb_mps", "max_descent_mps",
                         "min_horizontal_speed_mps", "accel_p99_mps2", "accel_max_mps2",
                         "max_curvature_per_m", "min_turn_radius_m"))
    if len(t) < 3:
        return out
    dt = np.diff(t)
    v = np.diff(p, axis=0) / dt[:, None]
    speed = _row_norms(v)
    vh = np.hypot(v[:, 0], v[:, 1])
    tm = 0.5 * (t[1:] + t[:-1])
    acc = _row_norms(np.diff(v, axis=0)) / np.diff(tm)
    out.update(max_speed_mps=float(speed.max()), max_climb_mps=float(max(v[:, 2].max(), 0.0)),
               max_descent_mps=float(max(-v[:, 2].min(), 0.0)),
               min_horizontal_speed_mps=float(vh.min()),
               accel_p99_mps2=float(np.percentile(acc, 99)), accel_max_mps2=float(acc.max()))
    step = np.hypot(np.diff(p[:, 0]), np.diff(p[:, 1]))
    moving = (step[1:] > 0.01) & (step[:-1] > 0.01)
    if moving.any():
        psi = np.arctan2(np.diff(p[:, 1]), np.diff(p[:, 0]))
        dpsi = np.abs((np.diff(psi) + np.pi) % (2.0 * np.pi) - np.pi)[moving]
        ds = 0.5 * (step[1:] + step[:-1])[moving]
        curv = dpsi / ds
        out["max_curvature_per_m"] = float(curv.max())
        out["min_turn_radius_m"] = float(1.0 / curv.max()) if curv.max() > 0 else math.inf
    return out


def _on_times(track: Track, t: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(t, track.t, track.xyz[:, k]) for k in range(3)], axis=1)


def min_pairwise_distance(tracks: Sequence[Track]) -> float:
    """Smallest distance between any two UAVs at any time.

    Parameters
    ----------
    tracks : sequence of Track
        Time-stamped tracks. Positions are taken as moving linearly between samples.

    Returns
    -------
    float, metres; ``inf`` for fewer than two tracks.

    Notes
    -----
    1. Tracks are put on the union of their sample times within the common time span (linear
       interpolation; identical time bases are used as they are).
    2. Between consecutive times both UAVs move linearly, so their difference is
       ``d(τ) = d0 + τ (d1 − d0)``, τ ∈ [0, 1]; its minimum norm is at
       ``τ* = clip(−d0·v / v·v, 0, 1)`` with ``v = d1 − d0``. This is exact for piecewise-linear
       motion and never misses a close pass between samples.
    """
    tracks = list(tracks)
    if len(tracks) < 2:
        return math.inf
    same = all(len(tr.t) == len(tracks[0].t) and np.array_equal(tr.t, tracks[0].t)
               for tr in tracks)
    if same:
        pos = [np.asarray(tr.xyz, float) for tr in tracks]
    else:
        t0 = max(float(tr.t[0]) for tr in tracks)
        t1 = min(float(tr.t[-1]) for tr in tracks)
        if t1 < t0:
            raise ValueError("tracks do not overlap in time")
        t = np.unique(np.concatenate([tr.t[(tr.t >= t0) & (tr.t <= t1)] for tr in tracks]
                                     + [np.array([t0, t1])]))
        pos = [_on_times(tr, t) for tr in tracks]
    best = math.inf
    for a in range(len(pos)):
        for b in range(a + 1, len(pos)):
            d = pos[a] - pos[b]
            best = min(best, float(np.linalg.norm(d, axis=1).min()))
            if len(d) < 2:
                continue
            best = min(best, float(closest_approach(pos[a][:-1], pos[a][1:],
                                                    pos[b][:-1], pos[b][1:]).min()))
    return best


def closest_approach(a0, a1, b0, b1) -> np.ndarray:
    """Smallest distance between pairs of points moving linearly over the same interval.

    Parameters
    ----------
    a0, a1 : array_like, shape (..., d), metres
        Start and end of the first points.
    b0, b1 : array_like, shape (..., d), metres
        Start and end of the second points (broadcast against the first).

    Returns
    -------
    ndarray, the broadcast shape without its last axis, metres: ``min |d0 + τ (d1 − d0)|``
    over τ ∈ [0, 1] with ``d = a − b``, at ``τ* = clip(−d0·v / v·v, 0, 1)``, ``v = d1 − d0``.
    """
    d0 = np.asarray(a0, dtype=np.float64) - b0
    v = (np.asarray(a1, dtype=np.float64) - b1) - d0
    vv = np.einsum("...i,...i->...", v, v)
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = np.where(vv > 0, -np.einsum("...i,...i->...", d0, v) / np.where(vv > 0, vv, 1.0), 0.0)
    tau = np.clip(tau, 0.0, 1.0)
    return np.linalg.norm(d0 + tau[..., None] * v, axis=-1)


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
    p = np.ascontiguousarray(_points(path_xy, "path_xy")[:, :2])
    return _cached_mask(p, width_m, grid, cand).copy()


_SWATHS: dict = {}
_SWATH_CACHE = 8


def _candidates(within, grid: Grid) -> np.ndarray:
    cand = np.ones(grid.shape, dtype=bool) if within is None else \
        np.ascontiguousarray(within, dtype=bool)
    if cand.shape != grid.shape:
        raise ValueError(f"within has shape {cand.shape}, expected {grid.shape}")
    return cand


def _mask_key(p: np.ndarray, width_m: float, grid: Grid, cand: np.ndarray) -> tuple:
    import hashlib

    return (hashlib.blake2b(p.tobytes(), digest_size=16).digest(), p.shape, float(width_m), grid,
            hashlib.blake2b(np.packbits(cand).tobytes(), digest_size=16).digest())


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
    swath_cells(xs, ys, lim, float(grid.x0), float(grid.y0), float(grid.cell),
                np.ascontiguousarray(cand), out, *_scratch(grid.nx))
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
    seg = _row_norms(np.diff(p, axis=0))
    moved = seg > 0
    if not moved.any():
        return px, py, t
    keep = np.concatenate([[True], moved])
    s_kept = np.concatenate([[0.0], np.cumsum(seg[moved])])    # resample's arc length
    n = max(int(math.ceil(s_kept[-1] / h - 1e-9)), 1)
    sq = np.linspace(0.0, s_kept[-1], n + 1)                    # the resampled points' own
    xs = np.concatenate([np.interp(sq, s_kept, px[keep]), px])
    ys = np.concatenate([np.interp(sq, s_kept, py[keep]), py])
    if t is None:
        return xs, ys, None
    s = np.concatenate([[0.0], np.cumsum(seg)])        # with the hovers: ties, the same end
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
    return (np.full(nx, -2, np.int64), np.zeros(nx, np.int64), np.zeros(nx, np.int64),
            np.zeros(nx, np.int64), np.zeros(nx, np.int64), np.zeros(nx, np.float64))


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
        raise ValueError(f"prob {prob.shape} and labels {labels.shape} must have the grid shape "
                         f"{grid.shape}")
    inside = labels > 0
    poa = float(prob[inside].sum())
    area = float(inside.sum()) * grid.cell_area
    multi = (isinstance(path_xy, (list, tuple)) and len(path_xy) > 0
             and np.ndim(path_xy[0]) == 2)
    paths = list(path_xy) if multi else [path_xy]
    seen = np.zeros(grid.shape, dtype=bool)
    for one in paths:
        seen |= swath_mask(one, width_m, grid, within=inside)
    mass_seen = float(prob[seen].sum())
    pod = mass_seen / poa if poa > 0 else 0.0
    return {"poa_area": poa, "pod": pod, "pos": poa * pod, "area_m2": area,
            "covered_m2": float(seen.sum()) * grid.cell_area}


def _tracks(t, path_xy) -> list[tuple[np.ndarray, np.ndarray]]:
    """One timed ground track or a sequence of them as ``[(t, xy), ...]`` (validated)."""
    multi = (isinstance(path_xy, (list, tuple)) and len(path_xy) > 0
             and np.ndim(path_xy[0]) == 2)
    paths = list(path_xy) if multi else [path_xy]
    times = list(t) if multi else [t]
    if len(times) != len(paths):
        raise ValueError(f"{len(paths)} tracks but {len(times)} time arrays")
    out = []
    for tk, pk in zip(times, paths):
        p = _points(pk, "path_xy")[:, :2]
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
    radius = r_mask + 1e-6                          # swath_mask's radius, and rounding
    g = (float(grid.x0), float(grid.y0), float(grid.cell))
    for tk, p in tracks:
        p = np.ascontiguousarray(p)
        key = _mask_key(p, width_m, grid, cand)
        mask = _SWATHS.get(key)
        xs, ys, ts = _samples(p, h, tk)              # the samples of the mask and the times
        if mask is not None:
            first_times(xs, ys, ts, radius * radius, *g, cand, out, *_scratch(grid.nx))
        else:                                          # both in one pass, the mask remembered
            mask = np.zeros(grid.shape, dtype=bool)
            if len(p) and cand.any():
                swath_and_times(xs, ys, ts, _root_limit(r_mask), radius * radius, *g, cand,
                                mask, out, *_scratch(grid.nx))
            _remember(key, mask)
        seen |= mask
    out[~seen] = np.inf
    return out


def pos_curve(t, path_xy, width_m: float, grid: Grid, prob, labels, *, sortie_bounds=None,
              n_points: int = 500) -> dict:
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
        raise ValueError(f"prob {prob.shape} and labels {labels.shape} must have the grid shape "
                         f"{grid.shape}")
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

    return {"t_s": ts, "pos": pos, "final_pos": final, "t50_s": reach(0.5),
            "t90_s": reach(0.9), "poa_area": float(prob[inside].sum())}
