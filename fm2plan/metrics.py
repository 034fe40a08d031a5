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

from .model import Grid, Track

__all__ = ["arc_length", "closest_approach", "detection_time", "envelope_metrics", "max_climb_deg",
           "max_turn_deg_per_m", "min_pairwise_distance", "path_length", "points_at", "pos_curve",
           "resample", "swath_coverage", "swath_mask", "turn_rate_deg_per_m"]


def _points(xyz, name: str = "xyz") -> np.ndarray:
    p = np.asarray(xyz, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"{name} must have shape (n, 2) or (n, 3), got {p.shape}")
    return p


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
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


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
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])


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
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    keep = np.concatenate([[True], seg > 0])
    p = p[keep]
    if len(p) < 2:
        return p.copy()
    s = arc_length(p)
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
    h = np.linalg.norm(d, axis=1)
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
    speed = np.linalg.norm(v, axis=1)
    vh = np.hypot(v[:, 0], v[:, 1])
    tm = 0.5 * (t[1:] + t[:-1])
    acc = np.linalg.norm(np.diff(v, axis=0), axis=1) / np.diff(tm)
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
       the original vertices go into a KD-tree (scipy.spatial.cKDTree), so every segment carries
       samples (its end points included) at most ``h`` apart.
    2. A cell centre is inside when its nearest sample is within ``sqrt((width_m/2)² + (h/2)²)``:
       the distance to the nearest sample overestimates the distance to the polyline by at most
       that, so no cell within the swath is missed and at most a sliver of width
       ``≈ h²/(4·width)`` beyond the swath edge is counted.
    """
    import hashlib

    if width_m <= 0:
        raise ValueError("width_m must be > 0")
    cand = np.ones(grid.shape, dtype=bool) if within is None else np.asarray(within, dtype=bool)
    if cand.shape != grid.shape:
        raise ValueError(f"within has shape {cand.shape}, expected {grid.shape}")
    p = np.ascontiguousarray(_points(path_xy, "path_xy")[:, :2])
    # the report, the POS curve and the figures ask for the same tracks' swaths: computed once
    key = (hashlib.blake2b(p.tobytes(), digest_size=16).digest(), p.shape, float(width_m), grid,
           hashlib.blake2b(np.packbits(cand).tobytes(), digest_size=16).digest())
    hit = _SWATHS.get(key)
    if hit is not None:
        return hit.copy()
    out = _swath_mask(p, width_m, grid, cand)
    if len(_SWATHS) >= _SWATH_CACHE:
        _SWATHS.pop(next(iter(_SWATHS)))
    _SWATHS[key] = out.copy()
    return out


_SWATHS: dict = {}
_SWATH_CACHE = 8


def _swath_mask(p: np.ndarray, width_m: float, grid: Grid, cand: np.ndarray) -> np.ndarray:
    from scipy.spatial import cKDTree

    out = np.zeros(grid.shape, dtype=bool)
    if len(p) == 0 or not cand.any():
        return out
    h = min(width_m, grid.cell) / 20.0
    samples = np.concatenate([resample(p, h), p]) if len(p) > 1 else p
    ii, jj = np.nonzero(cand)
    cx, cy = grid.ij_to_xy(ii, jj)
    dist, _ = cKDTree(samples).query(np.stack([cx, cy], axis=1), k=1)
    ok = dist <= math.hypot(0.5 * width_m, 0.5 * h)
    out[ii[ok], jj[ok]] = True
    return out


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


def _timed_samples(t: np.ndarray, p: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`swath_mask`'s samples of one ground track and the time the track reaches each,
    in time order: ``(xy (m, 2), t (m,))``."""
    s = arc_length(p)                                  # non-decreasing: ties where it hovers
    if len(p) < 2 or s[-1] <= 0:                       # a track that never moves
        return p, t
    q = resample(p, h)                                 # the very points swath_mask uses
    sq = np.linspace(0.0, s[-1], len(q))               # their arc lengths (as resample spaces them)
    # between two places the UAV leaves the first at its last repeated vertex and reaches the
    # next at its first one; a place itself is first reached at its first vertex (in p below)
    j = np.clip(np.searchsorted(s, sq, side="right") - 1, 0, len(s) - 2)
    ds = s[j + 1] - s[j]
    frac = np.clip(np.where(ds > 0, (sq - s[j]) / np.where(ds > 0, ds, 1.0), 0.0), 0.0, 1.0)
    tq = t[j] + frac * (t[j + 1] - t[j])
    xy = np.concatenate([q, p])
    tt = np.concatenate([tq, t])
    order = np.argsort(tt, kind="stable")
    return xy[order], tt[order]


def _first_hit_times(tree_c, c: np.ndarray, xy: np.ndarray, t: np.ndarray, radius: float,
                     block: int, chunk: int = 16384) -> np.ndarray:
    """Per centre, the time of the earliest sample within ``radius`` (inf if none).

    ``xy``, ``t`` are time-ordered samples; ``tree_c`` is a cKDTree of the centres ``c``.
    """
    from scipy.spatial import cKDTree

    out = np.full(len(c), np.inf)
    n = len(xy)
    if n == 0 or len(c) == 0:
        return out
    nb = -(-n // block)
    pad = nb * block - n
    xyb = np.concatenate([xy, np.repeat(xy[-1:], pad, axis=0)]).reshape(nb, block, 2)
    tb = np.concatenate([t, np.repeat(t[-1:], pad)]).reshape(nb, block)
    mid = xyb[:, block // 2]
    rho = np.sqrt(((xyb - mid[:, None, :]) ** 2).sum(axis=2)).max(axis=1)
    slack = 1e-6
    pairs = tree_c.sparse_distance_matrix(cKDTree(mid), radius + float(rho.max()) + slack,
                                          output_type="ndarray")
    i, j = pairs["i"], pairs["j"]
    ok = pairs["v"] <= radius + rho[j] + slack       # the block may hold a sample within radius
    i, j = i[ok], j[ok]
    order = np.lexsort((j, i))                       # by centre, then block (= time) order
    i, j = i[order], j[order]
    start = np.searchsorted(i, np.arange(len(c)), side="left")
    end = np.searchsorted(i, np.arange(len(c)), side="right")
    cell = np.nonzero(end > start)[0]
    ptr, end = start[cell], end[cell]
    r2 = radius * radius
    xb, yb = xyb[:, :, 0], xyb[:, :, 1]
    while len(cell):
        found = np.zeros(len(cell), dtype=bool)
        for a in range(0, len(cell), chunk):
            sl = slice(a, a + chunk)
            jb = j[ptr[sl]]
            cs = cell[sl]
            d2 = xb[jb] - c[cs, 0, None]                                    # (k, block)
            d2 *= d2
            dy = yb[jb] - c[cs, 1, None]
            d2 += dy * dy
            hit = d2 <= r2
            k = hit.argmax(axis=1)
            rows = np.arange(len(jb))
            f = hit[rows, k]
            found[sl] = f
            out[cs[f]] = tb[jb[f], k[f]]
        live = ~found
        cell, ptr, end = cell[live], ptr[live] + 1, end[live]
        more = ptr < end
        cell, ptr, end = cell[more], ptr[more], end[more]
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
    2. The time-ordered samples are cut into blocks of ``B ≈ R / 2h`` consecutive samples, each
       bounded by a circle (its middle sample, radius ρ). One KD-tree query pairs each seen cell
       with the blocks whose circle comes within ``R = sqrt((width_m/2)² + (h/2)²)`` of its centre.
    3. Each cell scans its candidate blocks in time order; the first block holding a sample within
       ``R`` gives the time of its earliest such sample. Most cells stop at their first or second
       block, so the cost is about ``cells seen × B`` distances per pass over them, not
       ``cells × samples``; no loop over times.
    4. Several tracks: the earliest time over the tracks.
    """
    from scipy.spatial import cKDTree

    if width_m <= 0:
        raise ValueError("width_m must be > 0")
    tracks = _tracks(t, path_xy)
    seen = np.zeros(grid.shape, dtype=bool)
    for _, p in tracks:
        seen |= swath_mask(p, width_m, grid, within=within)
    out = np.full(grid.shape, np.inf)
    ii, jj = np.nonzero(seen)
    if len(ii) == 0:
        return out
    cx, cy = grid.ij_to_xy(ii, jj)
    c = np.stack([cx, cy], axis=1)
    tree = cKDTree(c)
    h = min(width_m, grid.cell) / 20.0
    radius = math.hypot(0.5 * width_m, 0.5 * h) + 1e-6    # swath_mask's radius, and rounding
    block = int(np.clip(radius / (2.0 * h), 8, 256))
    best = np.full(len(c), np.inf)
    for tk, p in tracks:
        xy, ts = _timed_samples(tk, p, h)
        np.minimum(best, _first_hit_times(tree, c, xy, ts, radius, block), out=best)
    out[ii, jj] = best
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
