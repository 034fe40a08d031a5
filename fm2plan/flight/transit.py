"""Transit: the formation's way between a site and the survey, as a 2D path to smooth.

From the site the formation flies the site's straight *stub* (so it leaves and comes back with
the same heading, and every UAV lands where it took off from), then, when the survey is behind
the stub, a U-turn onto a parallel lane (:func:`turn_width` to the side), then a route around
the no-fly zones (:func:`route_transit`, :func:`fm2plan.coverage.routing.route_links`). The
pieces are smoothed apart in 3D (:func:`fm2plan.flight.smooth.smooth`) and joined
(:func:`joined`).
"""

from __future__ import annotations

import numpy as np

from fm2plan.core.model import Path2D, Path3D

__all__ = ["arrival", "departure", "joined", "path2d", "polyline_length", "route_transit", "turn_width"]


def turn_width(
    offsets, *, lane_spacing_m: float, tube_radius_m: float, cell_m: float, min_separation_m: float
) -> float:
    """A target behind a site's stub is reached by a U-turn onto a parallel lane this far to its
    side (as between the survey's lanes), never back along the stub itself: a lane spacing, two
    tube radii and two cells, or the shape's width and a separation."""
    off = np.asarray(offsets, float).reshape(-1, 3)
    widest = float(np.abs(off[:, 1]).max(initial=0.0)) if off.size else 0.0
    return max(
        float(lane_spacing_m), 2.0 * tube_radius_m + 2.0 * float(cell_m), 2.0 * widest + min_separation_m
    )


def path2d(xy: np.ndarray, kind: np.ndarray, lane_spacing_m: float) -> Path2D:
    """``xy`` (n, 2) with its segment kinds as a :class:`Path2D` to smooth, repeated vertices
    (closer than a micrometre) dropped."""
    keep = np.concatenate([[True], np.hypot(*np.diff(xy, axis=0).T) > 1e-6])
    return Path2D(
        xy=xy[keep], kind=kind[keep], zone=np.zeros(int(keep.sum()), np.int32), lane_spacing_m=lane_spacing_m
    )


def joined(paths: list[Path3D]) -> Path3D:
    """One path from smoothed pieces that end where the next starts (the junction kept once;
    where two ends differ in height the climb or descent between them is the join)."""
    xyz = [paths[0].xyz]
    agl = [paths[0].agl]
    for p in paths[1:]:
        same = np.linalg.norm(p.xyz[0] - xyz[-1][-1]) < 1e-6
        xyz.append(p.xyz[1:] if same else p.xyz)
        agl.append(p.agl[1:] if same else p.agl)
    return Path3D(
        xyz=np.vstack(xyz),
        agl=np.concatenate(agl),
        ideal=np.vstack([p.ideal for p in paths]),
        nz=max(p.nz for p in paths),
    )


def _side(u: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The unit normal of ``u`` on the side of ``d``."""
    n = np.array([-u[1], u[0]])
    return n if float(n @ d) >= 0 else -n


def departure(start, u, stub, target, w) -> list[np.ndarray]:
    """Vertices after ``start``: the stub's end, then, if ``target`` is behind it, a U-turn
    onto the lane ``w`` to the target's side, flown back to abreast of the start."""
    e = start + stub * u
    if float((target - e) @ u) >= 0.0:
        return [e]
    n = _side(u, target - start)
    return [e, e + w * n, start + w * n]


def arrival(end, u, stub, source, w) -> list[np.ndarray]:
    """Vertices before ``end``: the approach's start, preceded, if ``source`` is ahead of it,
    by the lane ``w`` to the source's side flown from abreast of the end back to it."""
    q = end - stub * u
    if float((source - q) @ u) <= 0.0:
        return [q]
    n = _side(u, source - end)
    return [end + w * n, q + w * n, q]


def polyline_length(xy: np.ndarray) -> float:
    """Length of the polyline ``xy`` (n, 2), metres (the transits' lengths the phases read)."""
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


def route_transit(xy: np.ndarray, room: np.ndarray | None, grid) -> np.ndarray:
    """The polyline ``xy`` (n, 2) with its segments routed around the cells of ``room`` (the
    no-fly zones grown by the formation's widest offset and a cell), as links between lanes are
    (:func:`fm2plan.coverage.routing.route_links`); ``xy`` itself without no-fly zones."""
    from fm2plan.coverage.routing import route_links

    if room is None:
        return xy
    kind = np.full(len(xy), 1, np.int8)
    return route_links(xy, kind, np.zeros(len(xy), np.int32), room, grid)[0]
