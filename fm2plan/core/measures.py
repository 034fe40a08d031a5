"""Measures of flown tracks: turn rate, climb angle, the vehicle-envelope figures, separation between UAVs.

These are the numbers of ``report.json`` and the checks the tests make on whole missions. They are
written apart from the stage code on purpose, so a stage bug cannot hide in its own yardstick (STYLE
rule 4: costs and metrics live apart from the algorithms).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from fm2plan.core.geometry import as_points, resample, row_norms
from fm2plan.core.model import Track

__all__ = [
    "closest_approach",
    "envelope_metrics",
    "max_climb_deg",
    "max_turn_deg_per_m",
    "min_distance_of",
    "min_pairwise_distance",
    "turn_rate_deg_per_m",
]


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
    h = row_norms(d)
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
    p = as_points(xyz)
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
    p = as_points(xyz)
    out = dict.fromkeys(
        (
            "max_speed_mps",
            "max_climb_mps",
            "max_descent_mps",
            "min_horizontal_speed_mps",
            "accel_p99_mps2",
            "accel_max_mps2",
            "max_curvature_per_m",
            "min_turn_radius_m",
        )
    )
    if len(t) < 3:
        return out
    dt = np.diff(t)
    v = np.diff(p, axis=0) / dt[:, None]
    speed = row_norms(v)
    vh = np.hypot(v[:, 0], v[:, 1])
    tm = 0.5 * (t[1:] + t[:-1])
    acc = row_norms(np.diff(v, axis=0)) / np.diff(tm)
    out.update(
        max_speed_mps=float(speed.max()),
        max_climb_mps=float(max(v[:, 2].max(), 0.0)),
        max_descent_mps=float(max(-v[:, 2].min(), 0.0)),
        min_horizontal_speed_mps=float(vh.min()),
        accel_p99_mps2=float(np.percentile(acc, 99)),
        accel_max_mps2=float(acc.max()),
    )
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
    same = all(len(tr.t) == len(tracks[0].t) and np.array_equal(tr.t, tracks[0].t) for tr in tracks)
    if same:
        pos = [np.asarray(tr.xyz, float) for tr in tracks]
    else:
        t0 = max(float(tr.t[0]) for tr in tracks)
        t1 = min(float(tr.t[-1]) for tr in tracks)
        if t1 < t0:
            raise ValueError("tracks do not overlap in time")
        t = np.unique(
            np.concatenate([tr.t[(tr.t >= t0) & (tr.t <= t1)] for tr in tracks] + [np.array([t0, t1])])
        )
        pos = [_on_times(tr, t) for tr in tracks]
    return min_distance_of(pos)


def min_distance_of(pos) -> float:
    """Smallest distance between any two UAVs of positions on one time base, each moving
    linearly between its samples (:func:`min_pairwise_distance`, Notes 2).

    Parameters
    ----------
    pos : sequence of ndarray, each shape (n, d), or ndarray (U, n, d), metres

    Returns
    -------
    float, metres; ``inf`` for fewer than two UAVs.
    """
    best = math.inf
    for a in range(len(pos)):
        for b in range(a + 1, len(pos)):
            d = pos[a] - pos[b]
            best = min(best, float(np.linalg.norm(d, axis=1).min()))
            if len(d) < 2:
                continue
            best = min(best, float(closest_approach(pos[a][:-1], pos[a][1:], pos[b][:-1], pos[b][1:]).min()))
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
