"""The smoothed path put back on the zigzag's lines away from the corners (step 5 of
:func:`fm2plan.flight.smooth.smooth`): on a straight the path flies the transect itself."""

from __future__ import annotations

import numpy as np

__all__ = ["lock_band", "onto_the_lines"]


def lock_band(r: float, cell: float) -> tuple[float, float]:
    """Distances from a corner, metres, from which the smoothed path is put back on the zigzag's
    line (not at all at the first, fully from the second): ``(r, 2r + cell)``
    (:func:`onto_the_lines`)."""
    return r, 2.0 * r + cell


def onto_the_lines(
    pts: np.ndarray,
    dense: np.ndarray,
    s: np.ndarray,
    corner_dist: np.ndarray,
    a: float,
    b: float,
    *,
    reach: float,
    behind: float,
) -> np.ndarray:
    """The smoothed path with its sideways offset from the zigzag removed away from the corners.

    Parameters
    ----------
    pts : (m, 3) float64, metres
        The FM² path, from the zigzag's start to its end.
    dense : (n, 2) float64, metres
        The densified zigzag.
    s, corner_dist : (n,) float64, metres
        Its arc length, and the arc length from each point to the nearest corner
        (:func:`densify`).
    a, b : float, metres
        The offset is kept where the matched zigzag point is within ``a`` of a corner, removed
        beyond ``b``, and scaled by a smoothstep in between.
    reach, behind : float, metres
        How far along the zigzag the match may move ahead from one path point to the next (a
        turn's rounding skips its corner), and back.

    Returns
    -------
    (m, 3) float64: every point moved along the zigzag's local normal only (its height and its
    position along the line are kept).

    Notes
    -----
    On a straight stretch the ground track the zigzag asks for is its line; the FM² path drifts
    off it by up to a voxel (the geodesic follows the discrete ridge of ``W``), and with a sensor
    swath equal to the lane spacing any drift is a sliver of the zone not seen. Near a corner the
    offset is the rounded turn, which is kept. The rounding's offset falls to the drift's level
    within about two radii of the corner; the blend from ``a = r`` to ``b = 2r + cell`` overlaps
    its tail, so the turns are hardly sharper while a transect extended ``r + cell`` beyond its
    zone is flown on its line everywhere inside the zone (the measurements behind these choices:
    ``docs/decisions.md``).

    Each path point is matched to the nearest zigzag point *in path order* (among its 16
    nearest, the nearest one within ``reach`` ahead of or ``behind`` behind the furthest match so
    far, else the nearest one further on), so where two parts of the zigzag lie close together a
    point is not put on the other one's line; a point without a match is left where it is.
    """
    from scipy.spatial import cKDTree

    n = len(dense)
    kq = min(16, n)
    _, cand = cKDTree(dense).query(pts[:, :2], k=kq)
    cand = cand.reshape(len(pts), kq)
    from fm2plan._kernels.matching import match_in_order

    match = np.full(len(pts), -1, np.intp)  # candidates come nearest first
    match_in_order(
        np.ascontiguousarray(cand, dtype=np.intp),
        np.ascontiguousarray(s, float),
        float(s[0]),
        float(behind),
        float(reach),
        match,
    )
    good = match >= 0
    k = np.where(good, match, 0)
    t = dense[np.minimum(k + 1, n - 1)] - dense[np.maximum(k - 1, 0)]
    t = t / np.maximum(np.hypot(t[:, 0], t[:, 1]), 1e-12)[:, None]
    normal = np.column_stack([-t[:, 1], t[:, 0]])
    offset = np.einsum("ij,ij->i", pts[:, :2] - dense[k], normal)
    u = np.clip((corner_dist[k] - a) / max(b - a, 1e-9), 0.0, 1.0)
    w = np.where(good, u * u * (3.0 - 2.0 * u), 0.0)
    out = pts.copy()
    out[:, :2] -= (w * offset)[:, None] * normal
    return out
