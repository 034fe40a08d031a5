"""Mission metrics, computed from the typed values only (never from stage internals).

These are the numbers in ``report.json`` and the checks the tests make on whole missions: path
length, turn rate, climb angle, separation between UAVs, and search coverage (POA, POD, POS). They
are written independently of the stage code on purpose, so a stage bug cannot hide itself in its
own yardstick (STYLE rule 4: costs and metrics live apart from the algorithms).

This module imports numpy (and scipy lazily).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .model import Grid, Track

__all__ = ["arc_length", "points_at", "envelope_metrics", "max_climb_deg", "max_turn_deg_per_m", "min_pairwise_distance", "path_length",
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
            d0 = d[:-1]
            v = d[1:] - d0
            vv = np.einsum("ij,ij->i", v, v)
            with np.errstate(invalid="ignore", divide="ignore"):
                tau = np.where(vv > 0, -np.einsum("ij,ij->i", d0, v) / vv, 0.0)
            tau = np.clip(tau, 0.0, 1.0)
            closest = d0 + tau[:, None] * v
            best = min(best, float(np.linalg.norm(closest, axis=1).min()))
    return best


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
    from scipy.spatial import cKDTree

    if width_m <= 0:
        raise ValueError("width_m must be > 0")
    out = np.zeros(grid.shape, dtype=bool)
    cand = np.ones(grid.shape, dtype=bool) if within is None else np.asarray(within, dtype=bool)
    if cand.shape != grid.shape:
        raise ValueError(f"within has shape {cand.shape}, expected {grid.shape}")
    p = _points(path_xy, "path_xy")[:, :2]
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
