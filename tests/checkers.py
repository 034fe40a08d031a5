"""Reusable invariant checkers for paths and zones (STYLE rule 9b).

Independent of the code under test: plain numpy geometry on metric polylines.
"""

from __future__ import annotations

import numpy as np


def point_polyline_distance(pts, poly) -> np.ndarray:
    """Distance of each point to a polyline.

    Parameters
    ----------
    pts : array_like, shape (m, 2), metres
    poly : array_like, shape (n, 2), metres (n ≥ 1; one vertex = a point)

    Returns
    -------
    ndarray, shape (m,), metres.
    """
    pts = np.asarray(pts, float).reshape(-1, 2)
    poly = np.asarray(poly, float).reshape(-1, 2)
    best = np.full(len(pts), np.inf)
    if len(poly) == 1:
        return np.linalg.norm(pts - poly[0], axis=1)
    a = poly[:-1]
    b = poly[1:]
    for s in range(0, len(a), 64):  # chunks of segments bound the memory
        aa = a[s : s + 64][None]  # (1, k, 2)
        ab = (b[s : s + 64] - a[s : s + 64])[None]
        ap = pts[:, None, :] - aa  # (m, k, 2)
        den = (ab**2).sum(-1)
        t = np.where(den > 0, (ap * ab).sum(-1) / np.where(den > 0, den, 1.0), 0.0)
        t = np.clip(t, 0.0, 1.0)
        d = np.linalg.norm(ap - t[..., None] * ab, axis=-1)
        best = np.minimum(best, d.min(axis=1))
    return best


def swath_coverage(path_xy, width, grid, labels, prob, zone=None) -> tuple[float, float]:
    """Fraction of a zone's area and probability swept by a swath around a polyline.

    Parameters
    ----------
    path_xy : array_like, shape (n, 2), metres
        Any polyline in the planning frame (zigzag, smoothed path projected to 2D, ...).
    width : float, metres
        Full swath width; a cell counts as covered when its centre is within ``width / 2``
        (+1 mm) of the polyline.
    grid : fm2plan.core.model.Grid
    labels : array_like, shape (nx, ny)
        Zone labels (0 outside) or a boolean mask.
    prob : array_like, shape (nx, ny)
        Probability mass per cell (any scale).
    zone : int, optional
        Only the cells with ``labels == zone``; default every cell with ``labels > 0``.

    Returns
    -------
    (area_frac, poa_frac) : tuple of float
        Covered share of the zone's cells and of its probability mass.
    """
    labels = np.asarray(labels)
    prob = np.asarray(prob, float)
    sel = (labels == zone) if zone is not None else (labels > 0)
    ii, jj = np.nonzero(sel)
    if len(ii) == 0:
        raise ValueError("empty zone")
    x, y = grid.ij_to_xy(ii, jj)
    d = point_polyline_distance(np.column_stack([x, y]), path_xy)
    cov = d <= 0.5 * width + 1e-3
    p = prob[ii, jj]
    return float(cov.mean()), float(p[cov].sum() / p.sum()) if p.sum() > 0 else float(cov.mean())


def segments_cross(p1, p2, q1, q2, eps=1e-9) -> bool:
    """True when segments p1p2 and q1q2 properly cross (interiors intersect, not just touch)."""
    p1, p2, q1, q2 = (np.asarray(v, float) for v in (p1, p2, q1, q2))

    def orient(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])

    d1 = orient(q1, q2, p1)
    d2 = orient(q1, q2, p2)
    d3 = orient(p1, p2, q1)
    d4 = orient(p1, p2, q2)
    scale = max(np.linalg.norm(p2 - p1), np.linalg.norm(q2 - q1), 1.0)
    e = eps * scale * scale
    return ((d1 > e and d2 < -e) or (d1 < -e and d2 > e)) and ((d3 > e and d4 < -e) or (d3 < -e and d4 > e))


def transect_segments(path) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """The TRANSECT segments of a Path2D as (start, end, zone) triples."""
    from fm2plan.core.model import TRANSECT

    out = []
    for i in range(len(path.xy) - 1):
        if path.kind[i] == TRANSECT:
            out.append((path.xy[i], path.xy[i + 1], int(path.zone[i])))
    return out


def transects_cross(path) -> list[tuple[int, int]]:
    """Pairs (i, j) of TRANSECT segments of a Path2D that cross each other (empty when none)."""
    segs = transect_segments(path)
    bad = []
    for i in range(len(segs)):
        for j in range(i + 1, len(segs)):
            a, b, _ = segs[i]
            c, d, _ = segs[j]
            # cheap bounding-box rejection first
            if (
                max(a[0], b[0]) < min(c[0], d[0])
                or max(c[0], d[0]) < min(a[0], b[0])
                or max(a[1], b[1]) < min(c[1], d[1])
                or max(c[1], d[1]) < min(a[1], b[1])
            ):
                continue
            if segments_cross(a, b, c, d):
                bad.append((i, j))
    return bad


def polyline_length(xy) -> float:
    xy = np.asarray(xy, float)
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()) if len(xy) > 1 else 0.0


def envelope_violations(t, xyz, env, *, rel: float = 1e-6) -> list[str]:
    """What a timed track breaks of a vehicle envelope, measured between consecutive samples.

    Independent finite differences (speed, climb, descent, ``|Δv| / Δt_mid``; fixed-wing:
    horizontal speed and lateral acceleration ``v_h |Δψ| / Δt_mid``), each against the limit times
    ``1 + rel``. Returns human-readable violations (empty when the track is flyable).
    """
    t = np.asarray(t, float)
    p = np.asarray(xyz, float)
    dt = np.diff(t)
    if np.any(dt <= 0):
        return ["time not strictly increasing"]
    v = np.diff(p, axis=0) / dt[:, None]
    out = []
    tol = 1.0 + rel
    speed = np.linalg.norm(v, axis=1)
    if speed.max() > env.max_speed_mps * tol:
        out.append(f"speed {speed.max():.3f} > {env.max_speed_mps}")
    if v[:, 2].max() > env.max_climb_mps * tol:
        out.append(f"climb {v[:, 2].max():.3f} > {env.max_climb_mps}")
    if -v[:, 2].min() > env.max_descent_mps * tol:
        out.append(f"descent {-v[:, 2].min():.3f} > {env.max_descent_mps}")
    if len(v) > 1:
        tm = 0.5 * (t[1:] + t[:-1])
        acc = np.linalg.norm(np.diff(v, axis=0), axis=1) / np.diff(tm)
        if acc.max() > env.max_accel_mps2 * tol:
            out.append(f"acceleration {acc.max():.3f} > {env.max_accel_mps2}")
        if env.fixed_wing:
            vh = np.hypot(v[:, 0], v[:, 1])
            if vh.min() < env.min_speed_mps / tol:
                out.append(f"horizontal speed {vh.min():.3f} < {env.min_speed_mps}")
            psi = np.unwrap(np.arctan2(v[:, 1], v[:, 0]))
            lat = 0.5 * (vh[1:] + vh[:-1]) * np.abs(np.diff(psi)) / np.diff(tm)
            g_tan = 9.80665 * np.tan(np.radians(env.max_bank_deg))
            if lat.max() > g_tan * tol:
                out.append(f"lateral acceleration {lat.max():.3f} > g tan(bank) {g_tan:.3f}")
    return out
