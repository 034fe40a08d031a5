"""smooth: the zigzag lifted over the terrain and smoothed with FM² inside a tube (paper §3.1 steps 7–12).

The 2D lawnmower path is lifted to ``ground + height_agl_m`` (step 7), dilated into a 3D tube
(step 8) from which the voxels too close to the ground are removed, and FM² is run *inside the
tube only*: the saturated distance to the tube wall is the velocity ``W`` (step 9), a second wave
from the end point at speed ``W`` stops once it reaches the start (step 10), and gradient descent
on it gives the smooth 3D path (step 11).

Frames
------
x/y are the metric planning frame of ``terrain.grid``; the smoothing grid shares its cells in x/y
and has ``cell_z_m`` levels in z on one lattice ``z0 + k * cell_z_m`` chosen from the terrain under
the path (``Path3D.nz`` levels, so any relief fits). Every FM² computation is done on a small crop
of that lattice (a *region*: index offsets plus a shape) around one piece of the tube, so the cost
follows the tube, never the map.

Pieces
------
A long zigzag is planned in consecutive pieces of about ``_PIECE_CELLS`` cells of path, joined at
points on straight stretches (at least two tube radii plus four cells of path from any corner;
half that for the joins that keep two touching parts of the path apart, see Coverage).
Each piece has its own tube (its path plus an overlap on both sides, so the tube is not capped
at the joins) and its own bounding region; it is planned from where the previous piece ended to a
goal *past* the join, and its geodesic is cut where it crosses the plane through the join normal
to the path, which is where the next piece starts. The path is therefore continuous, and it is
never pinned to the join, so its direction is continuous too (a test checks that the pieces give
the path of one wave over the whole tube within a few metres). Why pieces: the bounding box of a
whole zigzag is the whole search area times the whole relief (16 M voxels for the demo, more for
denser coverage), while one piece's box stays under a million voxels at the paper's scale: peak
memory is one piece's, and the arrival time ``D`` never spans more than one piece.

Coverage
--------
The sensor swath equals the lane spacing, so the lanes' swaths tile the zone exactly and any
sideways offset of the path inside it, however small, leaves a sliver unseen. What keeps the
smoothed path on the transects, each measured on random missions (``benchmarks/bench_turnaround.py``):

* *No short-cut between parts of the path that come close.* The radius is capped so that adjacent
  parallel transects stay in separate tubes, and narrowed point by point wherever any other part of
  the path comes closer (converging lanes of a curved zone, a transit passing or crossing a zone, a
  ring's seam: :func:`_local_radius`); where two parts are so close that their chains of voxels
  touch, a join puts them in different pieces. Without this the geodesic jumped between touching
  parts and skipped the lanes in between (down to 35 % of the zigzag's coverage).
* *No sideways drift on the straights.* ``W`` is measured in the metric where the tube's ellipsoids
  are balls (a tube flatter than wide has a flat-topped ``W``), the saturation is at least the
  radius (a smaller one flattens it too), and the residual drift of the geodesic off the line
  (up to a voxel: 10–20 m in tubes of 1–1.5 cells, a few metres in wider ones) is removed away
  from the corners (:func:`_onto_the_lines`).
* *The turns outside the zones.* The rounding of each turn is kept within ``r`` of its corner
  and blended back onto the line by ``2r + cell``; the zigzag stage extends its transects beyond
  the zone edges by the turnaround (``r + cell`` by default,
  :func:`fm2plan.coverage.patterns.zigzag.default_turnaround_m`) so that it happens there. This replaces the
  turn margins this module used to add itself (the tube's centre line moved out by ``r`` at
  every turn): one extension, and the zigzag shows what is flown.

This module imports numpy at import time; the FM² kernels load on first use.

References
----------
.. [1] J. A. Sethian, "A fast marching level set method for monotonically advancing fronts",
   PNAS 93(4), 1591–1595, 1996.
.. [2] Fast Marching Techniques for Teaming UAV's Applications in Complex Terrain (the paper),
   §3.1 steps 7–12, Figs 10–13.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from fm2plan.errors import InfeasibleError, InputError, MissionError
from fm2plan.core.gridops import cone_lift, footprint_max, nearest
from fm2plan.core.geometry import arc_length, resample
from fm2plan.core.model import TRANSECT, Path2D, Path3D
from fm2plan.core.terrain import Terrain

log = logging.getLogger(__name__)

__all__ = ["smooth"]

# Largest tube radius, as a fraction of the track spacing, that keeps adjacent transects apart.
_MAX_RADIUS_FRACTION = 0.45
# Path length of one FM² piece, in cells (see the module notes).
_PIECE_CELLS = 160
# Densification step of the 2D path, in cells.
_DENSIFY_CELLS = 0.5
# A vertex turning by more than this is a corner (joins between pieces keep away from corners).
_CORNER_DEG = 10.0
# Tubes of two parts of the path this many cells (plus both radii) apart share no voxel face.
_WALL_CELLS = 1.1
# Parts of the path closer than this many cells have touching voxel chains whatever the radius.
_CONTACT_CELLS = 3.1


def _lock_band(r: float, cell: float) -> tuple[float, float]:
    """Distances from a corner, metres, from which the smoothed path is put back on the zigzag's
    line (not at all at the first, fully from the second): ``(r, 2r + cell)``
    (:func:`_onto_the_lines`)."""
    return r, 2.0 * r + cell


@dataclass(frozen=True)
class _Region:
    """A box of the smoothing lattice: voxel (a, b, c) of the box is lattice voxel (i0+a, j0+b, k0+c).

    Lattice voxel (i, j, k) has its centre at ``(grid.x0 + i*cell, grid.y0 + j*cell, z0 + k*cell_z)``.
    """

    i0: int
    j0: int
    k0: int
    shape: tuple[int, int, int]

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))


# ----------------------------------------------------------------------------------------------
# public verb


def smooth(path: Path2D, terrain: Terrain, *, height_agl_m: float, min_agl_m: float,
           cell_z_m: float, tube_radius_m: float, saturation_m: float,
           ceiling_agl_m: float | None = None, forbidden: np.ndarray | None = None,
           obstacle_top: np.ndarray | None = None) -> Path3D:
    """Smooth, safe 3D path over the terrain from a 2D lawnmower path (FM² in a tube).

    Parameters
    ----------
    path : Path2D
        The zigzag (metric x/y vertices in the planning frame of ``terrain.grid``), its transects
        extended beyond the zones by the turnaround (:func:`fm2plan.coverage.patterns.zigzag.zigzag`): the
        smoothed path rounds its turns within ``r`` of a corner and is back on the zigzag's line
        from ``2r + cell`` (Notes 5), so with the default turnaround ``r + cell``
        (:func:`fm2plan.coverage.patterns.zigzag.default_turnaround_m`) the turns are flown outside the
        zones.
    terrain : Terrain
        Surface heights on the planning grid.
    height_agl_m : float, metres
        Desired height above ground (``flight.height_agl_m``).
    min_agl_m : float, metres
        Minimum height above ground, ``0 < min_agl_m < height_agl_m`` (``flight.min_agl_m``).
    cell_z_m : float, metres
        Vertical cell of the smoothing grid (``terrain.cell_z_m``).
    tube_radius_m : float, metres
        Radius of the tube around the lifted path (``smoothing.tube_radius_m``); reduced, with a
        warning, to ``0.45 × path.spacing_m`` (and to what keeps one wall voxel between adjacent
        transects) so the smoothed path cannot short-cut between transects. Lanes closer than
        3.1 cells cannot be kept apart at all: the zigzag is then lifted but not smoothed
        (warning).
    saturation_m : float, metres
        Distance to the tube wall at which the FM² velocity saturates (``smoothing.saturation_m``);
        at least the tube radius is used (module notes, Coverage).
    ceiling_agl_m : float, metres, optional
        Highest allowed height above the surface (``airspace.ceiling_agl_m``), above
        ``min_agl_m``: voxels higher than that over the lowest surface of their cell are
        obstacles of the tube, and the path never exceeds it.
    forbidden : ndarray, shape (nx, ny), bool, optional
        Cells no UAV enters at any altitude (no-fly zones): their voxels are obstacles of the
        tube (a path through them leaves its tube disconnected: InfeasibleError).
    obstacle_top : ndarray, shape (nx, ny), float64, optional
        Altitude to keep above in each cell because of the obstacles (masts, power lines, with
        their clearance; -inf elsewhere: :meth:`fm2plan.inputs.airspace.Airspace.obstacle_tops`):
        voxels at or below it are obstacles of the tube.

    Returns
    -------
    Path3D
        ``xyz`` (n, 3) float64 metres, resampled about every cell, from the zigzag's first vertex
        to its last; ``agl`` (n,) its height above the bilinear DEM, never below ``min_agl_m``
        (nor above ``ceiling_agl_m``);
        ``ideal`` (m, 3) the lifted zigzag (every half cell); ``nz`` the levels of the smoothing
        lattice.

    Raises
    ------
    MissionError
        A parameter is out of range (named by its mission key).
    InputError
        The path is malformed or leaves the terrain grid.
    InfeasibleError
        The tube is cut by the terrain so that its ends are not connected (named
        ``airspace.ceiling_agl_m`` when it is the ceiling that disconnects it).

    Notes
    -----
    1. Densify the zigzag to half-cell steps and lift it: ``z = DEM(x, y) + height_agl_m``
       (bilinear), the *ideal* path (paper step 7).
    2. Tube radius ``r`` (capped, see above); vertical semi-axis ``rz = min(r, height_agl_m -
       min_agl_m)`` but at least 1.5 ``cell_z_m``, so the part of the tube that is free of the
       ground is centred on the desired height over flat ground. The saturation used is at least
       ``r``: with a smaller one ``W`` has a flat top across the tube and the path drifts
       sideways on it, off the transects (a coverage loss). The tube's centre line is the ideal
       path raised where needed to one ``cell_z_m`` above the free floor (step 4b). Its radius
       at each point is ``r`` or less where another part of the path comes close
       (:func:`_local_radius`).
    3. A lattice in z from the lowest centre-line point minus ``rz`` to the highest plus ``rz``
       (plus a cell of margin each side): ``nz`` levels.
    4. Cut the path into pieces (module notes; parts of the path whose voxel chains touch go to
       different pieces where a straight stretch between them allows). For each piece, in its
       own bounding region:
       a. tube = the voxels within the ellipsoid of semi-axes ``(r_i, r_i, rz)`` around some
          centre-line point ``i`` (a sparse dilation, exact in metres: for one radius the same as
          a distance transform with sampling ``(cell, cell, cell_z × r / rz)``), plus the centre
          line's own voxels made face-connected;
       b. obstacles = voxels below the highest bilinear ground over their cell's footprint plus
          ``min_agl_m`` and, with a ceiling, above the lowest plus ``ceiling_agl_m``;
       c. ``W`` = :func:`fm2plan.numerics.fm2.velocity_map` of the free voxels with the tube as mask (the
          tube wall, the ground and the ceiling are the obstacles), its distances measured with
          the vertical cell stretched by ``r / rz`` (the tube's ellipsoids become balls, so
          ``W``'s ridge is the centre line, not a band across it), ``D`` =
          :func:`fm2plan.numerics.fm2.arrival_map` from the piece's end point with ``stop_at`` its start,
          and the geodesic (:func:`fm2plan.numerics.fm2.geodesic`) from start to end.
       Joins, start and end are put at the middle of the free part of the tube's column (so a
       start below the minimum height is raised).
    5. Concatenate; put the path back on the zigzag's lines away from the corners: its sideways
       offset is kept within ``r`` of a corner (the rounded turn), removed from ``2r + cell`` on,
       blended in between (:func:`_onto_the_lines`): on a straight the smoothed path flies the
       transect itself, with the heights of FM². Resample every cell (3D arc length), compute
       ``agl`` from the DEM and raise the rare point that descends below ``min_agl_m`` between
       voxel centres (lower any above ``ceiling_agl_m``), both logged.

    References
    ----------
    Paper §3.1 steps 7–12; Sethian 1996 for the Fast Marching waves.
    """
    out, _ = _smooth(path, terrain, height_agl_m=height_agl_m, min_agl_m=min_agl_m,
                     cell_z_m=cell_z_m, tube_radius_m=tube_radius_m, saturation_m=saturation_m,
                     ceiling_agl_m=ceiling_agl_m, forbidden=forbidden,
                     obstacle_top=obstacle_top)
    return out


def _smooth(path: Path2D, terrain: Terrain, *, height_agl_m: float, min_agl_m: float,
            cell_z_m: float, tube_radius_m: float, saturation_m: float,
            ceiling_agl_m: float | None = None, forbidden: np.ndarray | None = None,
            obstacle_top: np.ndarray | None = None, piece_cells: float = _PIECE_CELLS,
            saturate_at_radius: bool = True) -> tuple[Path3D, dict]:
    """:func:`smooth` plus a dict of diagnostics (radius used, regions, voxel counts, raises)."""
    t0 = time.perf_counter()
    _check_params(height_agl_m, min_agl_m, cell_z_m, tube_radius_m, saturation_m, ceiling_agl_m)
    top = None if ceiling_agl_m is None else float(ceiling_agl_m)
    grid = terrain.grid
    cell = float(grid.cell)
    cz = float(cell_z_m)
    H = float(height_agl_m)
    Hmin = float(min_agl_m)
    xy, _ = _check_path(path, terrain)
    _check_heights(terrain, xy, float(tube_radius_m) + 4.0 * cell)

    # 1. densify and lift: the ideal path
    dense, corner_dist, s = _densify(xy, _DENSIFY_CELLS * cell)
    ideal = np.column_stack([dense, terrain.height_at(dense[:, 0], dense[:, 1]) + H])

    # 2. tube radii, saturation and the tube's centre line
    r = _tube_radius(float(tube_radius_m), float(path.spacing_m), cell)
    if r < min(cell, float(tube_radius_m)):
        log.warning("smooth: lanes %.4g m apart are too close to keep apart in a tube of %.4g m "
                    "cells (that needs spacing > 3.1 cells); the path is lifted but not smoothed",
                    path.spacing_m, cell)
        return _lifted_only(xy, terrain, ideal, H=H, Hmin=Hmin, cz=cz, top=top)
    rz = max(min(r, H - Hmin), 1.5 * cz)
    sat = max(float(saturation_m), r) if saturate_at_radius else float(saturation_m)
    if forbidden is not None:
        forbidden = np.asarray(forbidden, dtype=bool)
        if forbidden.shape != grid.shape:
            raise InputError(f"forbidden mask shape {forbidden.shape} != grid {grid.shape}",
                             "airspace.no_fly")
        if not forbidden.any():
            forbidden = None
    hfoot = _FootprintMax(terrain, forbidden, obstacle_top)
    floor = _floor_under(terrain, dense)
    if obstacle_top is not None:
        floor = np.maximum(floor, _over_obstacles(dense, s, obstacle_top, terrain) - Hmin)
    centre = np.column_stack([dense, np.maximum(ideal[:, 2], floor + Hmin + cz)])

    # 3. the z lattice (every piece crops it)
    z0 = cz * math.floor((centre[:, 2].min() - rz - cz) / cz)
    nz = int(math.ceil((centre[:, 2].max() + rz + cz - z0) / cz)) + 1
    log.info("smooth: lattice %d×%d cells of %g m, nz=%d levels of %g m from z=%g m",
             grid.nx, grid.ny, cell, nz, cz, z0)

    # the tube is narrowed where other parts of the path come close (no short-cut between them)
    rad, contacts = _local_radius(dense, s, r, cell)
    if len(contacts):
        log.info("smooth: tube narrowed at %d of %d centre-line points; %d pairs of points of "
                 "different parts of the path within %.3g cells", int((rad < r).sum()), len(rad),
                 len(contacts), _CONTACT_CELLS)

    # 4. pieces (parts of the path that touch are put in different pieces)
    ext = r + 2.0 * max(cell, cz)
    split = [(s[i] + ext, s[j] - 2.0 * ext) for i, j in contacts]
    breaks, unsplit = _breaks(s, corner_dist, piece_cells * cell, 2.0 * ext, split=split,
                              split_clear=ext)
    if unsplit:
        log.info("smooth: %d of them without a straight stretch between (next to a shared turn)",
                 unsplit)
    lock = _lock_band(r, cell)
    info = {"smoothed": True, "saturation_m": sat, "tube_radius_m": r, "tube_radius_z_m": rz,
            "min_local_radius_m": float(rad.min()), "contacts": len(contacts),
            "unsplit_contacts": unsplit, "lock_m": lock, "nz": nz, "z0": z0,
            "pieces": len(breaks) - 1, "regions": [], "tube_voxels": 0, "region_voxels": 0}
    pieces = []
    start = _column_point(centre[0], terrain, hfoot, H, Hmin, rz, top)
    last = len(s) - 1
    jobs = []
    for a, b in zip(breaks[:-1], breaks[1:]):
        # plan past the join (overshoot) and cut there, so the path is not pinned at the join
        gi = last if b == last else min(int(np.searchsorted(s, s[b] + ext)), last)
        lo = int(np.searchsorted(s, s[a] - ext, side="left"))
        hi = int(np.searchsorted(s, s[gi] + ext, side="right"))
        jobs.append((b, lo, hi, _column_point(centre[gi], terrain, hfoot, H, Hmin, rz, top)))
    kw = dict(z0=z0, nz=nz, cz=cz, rz=rz, min_agl_m=Hmin, saturation_m=sat, ceiling_agl_m=top)
    with _Ahead(jobs, lambda job: _piece_setup(centre[job[1]:job[2]], (job[3],), terrain, hfoot,
                                               r=rad[job[1]:job[2]], **kw)) as ahead:
        for k, (b, lo, hi, goal) in enumerate(jobs):
            pts, reg, ntube = _plan_piece(centre[lo:hi], start, goal, terrain, hfoot,
                                          r=rad[lo:hi], setup=ahead.get(k), **kw)
            if b != last:
                pts = _cut_at(pts, centre[b], centre[b + 1] - centre[b - 1], ext)
            info["regions"].append(reg)
            info["tube_voxels"] += ntube
            info["region_voxels"] += reg.size
            pieces.append(pts if not pieces else pts[1:])
            start = pts[-1]

    # 5. back on the lines, resample, AGL, safety raise
    xyz = _onto_the_lines(np.vstack(pieces), dense, s, corner_dist, *lock, reach=ext + 2.0 * r,
                          behind=cell)
    xyz = resample(xyz, min(cell, cz))
    h = terrain.height_at(xyz[:, 0], xyz[:, 1])
    agl = xyz[:, 2] - h
    low = agl < Hmin
    info["raised_points"] = int(low.sum())
    info["max_raise_m"] = float((Hmin - agl[low]).max()) if low.any() else 0.0
    if low.any():
        log.info("smooth: raised %d of %d points to min_agl_m (at most %.2f m)",
                 int(low.sum()), len(xyz), info["max_raise_m"])
        xyz[low, 2] = h[low] + Hmin
        agl = xyz[:, 2] - h
    high = agl > top if top is not None else np.zeros(len(agl), bool)
    info["lowered_points"] = int(high.sum())
    info["max_lower_m"] = float((agl[high] - top).max()) if high.any() else 0.0
    if high.any():
        log.info("smooth: lowered %d of %d points to the ceiling (at most %.2f m)",
                 int(high.sum()), len(xyz), info["max_lower_m"])
        xyz[high, 2] = h[high] + top
        agl = xyz[:, 2] - h
    info["seconds"] = time.perf_counter() - t0
    log.info("smooth: %d pieces, %d tube voxels in %d region voxels (largest %s), %d points, %.2f s",
             info["pieces"], info["tube_voxels"], info["region_voxels"],
             max(info["regions"], key=lambda g: g.size).shape, len(xyz), info["seconds"])
    return Path3D(xyz=xyz, agl=agl, ideal=ideal, nz=nz), info


def _onto_the_lines(pts: np.ndarray, dense: np.ndarray, s: np.ndarray, corner_dist: np.ndarray,
                    a: float, b: float, *, reach: float, behind: float) -> np.ndarray:
    """The smoothed path with its sideways offset from the zigzag removed away from the corners.

    Parameters
    ----------
    pts : (m, 3) float64, metres
        The FM² path, from the zigzag's start to its end.
    dense : (n, 2) float64, metres
        The densified zigzag.
    s, corner_dist : (n,) float64, metres
        Its arc length, and the arc length from each point to the nearest corner
        (:func:`_densify`).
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
    off it by up to a voxel (the geodesic follows the discrete ridge of ``W``: 10–20 m sideways
    in tubes of 1–1.5 cells, typically 3 m and up to 10–15 m on hills in wider ones), and with a
    sensor swath equal to the lane spacing any drift is a sliver of the zone not seen. Near a
    corner the offset is the rounded turn, which is kept. Measured on random missions, the
    rounding's offset falls to the drift's level 1.5–2 radii from the corner; the blend from
    ``a = r`` to ``b = 2r + cell`` overlaps its tail, so the turns are hardly sharper (the 99th
    percentile of the turn rate is unchanged) while a transect extended ``r + cell`` beyond its
    zone is flown on its line, or within a few metres of it, everywhere inside the zone.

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

    match = np.full(len(pts), -1, np.intp)            # candidates come nearest first
    match_in_order(np.ascontiguousarray(cand, dtype=np.intp), np.ascontiguousarray(s, float),
                   float(s[0]), float(behind), float(reach), match)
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


def _floor_under(terrain: Terrain, pts: np.ndarray) -> np.ndarray:
    """Highest ground over the footprint of each point's nearest cell, (n,) metres: the bilinear
    planning surface's, or the DEM's own bound there (``height_hi``) when it is higher — the
    floor the tube's free voxels keep (:class:`_FootprintMax`)."""
    ii, jj = terrain.grid.nearest_ij(pts[:, 0], pts[:, 1])
    i0, j0 = int(ii.min()), int(jj.min())
    crop = _FootprintMax(terrain).crop(i0, int(ii.max()) + 1, j0, int(jj.max()) + 1)
    return crop[ii - i0, jj - j0]


def _over_obstacles(pts: np.ndarray, s: np.ndarray, top: np.ndarray, terrain: Terrain) -> np.ndarray:
    """Altitude the tube's centre line keeps over the obstacles along a path, (n,) metres.

    Each point's obstacle top (its nearest cell's, with clearance; -inf where none), spread along
    the path as a 45° cone (``max_k top_k - |s - s_k|``, two passes), so the centre line climbs
    to clear a mast before reaching it and comes down after it, instead of jumping.
    """
    return cone_lift(top[terrain.grid.nearest_ij(pts[:, 0], pts[:, 1])], s, down=1.0, up=1.0)


def _lifted_only(xy: np.ndarray, terrain: Terrain, ideal: np.ndarray, *, H: float, Hmin: float,
                 cz: float, top: float | None = None) -> tuple[Path3D, dict]:
    """The lifted zigzag itself (every vertex kept), at least ``Hmin`` above its cells' footprints
    (and at most ``top`` above the surface)."""
    p = ideal.copy()
    p[:, 2] = np.maximum(p[:, 2], _floor_under(terrain, p) + Hmin)
    if top is not None:
        p[:, 2] = np.minimum(p[:, 2], terrain.height_at(p[:, 0], p[:, 1]) + top)
    agl = p[:, 2] - terrain.height_at(p[:, 0], p[:, 1])
    z0 = cz * math.floor((p[:, 2].min() - H) / cz)
    nz = int(math.ceil((p[:, 2].max() + H - z0) / cz)) + 1
    info = {"smoothed": False, "nz": nz, "z0": z0, "pieces": 0, "regions": [], "tube_voxels": 0,
            "region_voxels": 0, "raised_points": 0, "max_raise_m": 0.0, "tube_radius_m": 0.0}
    return Path3D(xyz=p, agl=agl, ideal=ideal, nz=nz), info


# ----------------------------------------------------------------------------------------------
# validation


def _check_params(height_agl_m, min_agl_m, cell_z_m, tube_radius_m, saturation_m,
                  ceiling_agl_m=None) -> None:
    for name, key, v in (("height_agl_m", "flight.height_agl_m", height_agl_m),
                         ("min_agl_m", "flight.min_agl_m", min_agl_m),
                         ("cell_z_m", "terrain.cell_z_m", cell_z_m),
                         ("tube_radius_m", "smoothing.tube_radius_m", tube_radius_m),
                         ("saturation_m", "smoothing.saturation_m", saturation_m)):
        if not (isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(v) and v > 0):
            raise MissionError(f"must be a number > 0, got {v!r}", key)
    if min_agl_m >= height_agl_m:
        raise MissionError(f"must be < flight.height_agl_m ({height_agl_m:g})", "flight.min_agl_m")
    if ceiling_agl_m is not None:
        c = ceiling_agl_m
        if not (isinstance(c, (int, float, np.floating, np.integer)) and math.isfinite(c)
                and c > min_agl_m):
            raise MissionError(f"must be a number > flight.min_agl_m ({min_agl_m:g}), got {c!r}",
                               "airspace.ceiling_agl_m")


def _check_path(path: Path2D, terrain: Terrain) -> tuple[np.ndarray, np.ndarray]:
    xy = np.asarray(path.xy, dtype=float)
    if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) < 2:
        raise InputError(f"zigzag path must be an (n >= 2, 2) array of vertices, got shape {xy.shape}",
                         "smooth")
    if not np.all(np.isfinite(xy)):
        raise InputError("zigzag path has non-finite vertices", "smooth")
    kind = np.asarray(path.kind).reshape(-1)
    if kind.shape != (len(xy),):
        kind = np.full(len(xy), TRANSECT, np.int8)
    keep = np.concatenate([[True], np.any(np.diff(xy, axis=0) != 0, axis=1)])
    xy = xy[keep]
    kind = kind[keep]
    if len(xy) < 2:
        raise InputError("zigzag path has zero length", "smooth")
    inside = terrain.grid.contains(xy[:, 0], xy[:, 1])
    if not inside.all():
        k = int(np.flatnonzero(~inside)[0])
        raise InputError(f"zigzag vertex {k} ({xy[k, 0]:.1f}, {xy[k, 1]:.1f}) m lies outside the "
                         "terrain grid", "smooth")
    return xy, kind


def _check_heights(terrain: Terrain, xy: np.ndarray, margin_m: float) -> None:
    """The heights within ``margin_m`` of the path's bounding box (all that the smoothing reads:
    its regions are the tube's, ``r`` plus two cells) are finite; the rest of the map is not
    read, and a check of all of it cost as much as a small search (18 ms on 5000² cells)."""
    g = terrain.grid
    (i0, i1), (j0, j1) = g.nearest_ij(np.array([xy[:, 0].min() - margin_m,
                                                xy[:, 0].max() + margin_m]),
                                      np.array([xy[:, 1].min() - margin_m,
                                                xy[:, 1].max() + margin_m]))
    if not np.isfinite(terrain.height[i0:i1 + 1, j0:j1 + 1]).all():
        raise InputError("terrain heights under the path are not all finite", "smooth")


def _tube_radius(radius_m: float, spacing_m: float, cell: float) -> float:
    """The tube radius actually used: short enough to keep adjacent transects in separate tubes.

    Two transects ``spacing_m`` apart must not have face-adjacent tube voxels: tube voxels lie
    within ``r`` of their transect and face neighbours are one cell apart, so ``2 r + cell <
    spacing`` is needed: ``r <= (spacing - 1.1 cell) / 2``, and at most ``0.45 spacing``.
    """
    if not (math.isfinite(spacing_m) and spacing_m > 0):
        return radius_m
    cap = min(_MAX_RADIUS_FRACTION * spacing_m, 0.5 * (spacing_m - _WALL_CELLS * cell))
    if radius_m <= cap:
        return radius_m
    r = max(cap, 0.0)
    if r >= cell:
        log.warning("smooth: tube radius reduced from %.4g m to %.4g m so that adjacent transects "
                    "%.4g m apart stay in separate tubes", radius_m, r, spacing_m)
    return r


# ----------------------------------------------------------------------------------------------
# geometry helpers


def _densify(xy: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points every ``step`` metres or less along a polyline, every vertex kept.

    Returns
    -------
    dense : (m, 2) float64, metres
    corner_dist : (m,) float64, metres
        Arc length to the nearest corner vertex (turn > ``_CORNER_DEG``; the two ends count).
    s : (m,) float64, metres
        Arc length from the first point.
    """
    seg = np.diff(xy, axis=0)
    seglen = np.hypot(seg[:, 0], seg[:, 1])
    nsub = np.maximum(np.ceil(seglen / step).astype(np.intp), 1)
    parts = []
    for p, d, n in zip(xy[:-1], seg, nsub):
        t = np.arange(n)[:, None] / n
        parts.append(p + t * d)
    parts.append(xy[-1:])
    dense = np.vstack(parts)
    sv = arc_length(xy)                                        # arc length at the vertices
    s = arc_length(dense)
    # corner vertices
    u = seg / seglen[:, None]
    cosang = np.clip(np.einsum("ij,ij->i", u[:-1], u[1:]), -1.0, 1.0)
    turn = np.degrees(np.arccos(cosang))
    corner = np.concatenate([[True], turn > _CORNER_DEG, [True]])
    sc = sv[corner]
    k = np.clip(np.searchsorted(sc, s), 1, len(sc) - 1)
    corner_dist = np.minimum(np.abs(s - sc[k - 1]), np.abs(sc[k] - s))
    return dense, corner_dist, s


def _local_radius(pts: np.ndarray, s: np.ndarray, r: float, cell: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Tube radius at every centre-line point, and the pairs of points whose chains touch.

    Parameters
    ----------
    pts : (n, 2) float64, metres
        The densified centre line (x, y).
    s : (n,) float64, metres
        Its arc length.
    r : float, metres
        The tube radius (already capped for the lane spacing by :func:`_tube_radius`).
    cell : float, metres

    Returns
    -------
    radius : (n,) float64, metres
        ``min(r, (c - 1.1 cell) / 2)`` with ``c`` the point's clearance: its distance to the
        nearest *other part* of the path (a point more than ``K = √2 (2r + 1.1 cell)`` away
        along the path). Two such parts then never have face-adjacent tube voxels, exactly as
        :func:`_tube_radius` keeps two parallel lanes apart, wherever they come close: converging
        lanes of a curved zone, a transit passing a zone, a ring's seam. ``K`` is the arc length
        within which a 90° corner's two legs stay within ``2r + 1.1 cell`` of each other, so a
        corner alone never narrows the tube (an acute one does, near its vertex).
    contacts : (m, 2) intp
        Pairs ``(i, j)``, ``i < j``, of such other parts closer than 3.1 cells: their chains of
        path voxels alone touch, so no radius keeps them apart; they must be planned in
        different pieces (:func:`_breaks`).
    """
    from scipy.spatial import cKDTree

    n = len(pts)
    radius = np.full(n, float(r))
    reach = 2.0 * r + _WALL_CELLS * cell
    near_arc = math.sqrt(2.0) * reach
    none = np.zeros((0, 2), np.intp)
    if n < 2 or reach <= 0:
        return radius, none
    pairs = cKDTree(pts).query_pairs(reach * (1.0 - 1e-9), output_type="ndarray")
    if not len(pairs):
        return radius, none
    pairs = pairs[np.abs(s[pairs[:, 0]] - s[pairs[:, 1]]) > near_arc]
    if not len(pairs):
        return radius, none
    d = np.hypot(*(pts[pairs[:, 0]] - pts[pairs[:, 1]]).T)
    clear = np.full(n, np.inf)
    np.minimum.at(clear, pairs[:, 0], d)
    np.minimum.at(clear, pairs[:, 1], d)
    radius = np.minimum(radius, np.maximum(0.5 * (clear - _WALL_CELLS * cell), 0.0))
    contacts = np.sort(pairs[d < _CONTACT_CELLS * cell], axis=1)
    return radius, contacts


def _breaks(s: np.ndarray, corner_dist: np.ndarray, max_len: float, min_clear: float,
            split=(), split_clear: float | None = None) -> tuple[list[int], int]:
    """Indices of the joins between pieces (first and last point included), and how many
    ``split`` intervals could not be given one.

    A join lies at least ``min_clear`` metres of path from every corner. Every arc-length
    interval ``(lo, hi)`` of ``split`` holds a join where a point at least ``split_clear``
    (default ``min_clear``) from every corner exists in it: parts of the path that touch go to
    different pieces, with the fewest such joins (the intervals are stabbed in the order of their
    ends, each at its latest possible point). Between those, pieces are at most ``max_len`` long
    where such points exist, and never shorter than ``max_len / 4``.
    """
    n = len(s)
    cand = np.flatnonzero(corner_dist >= min_clear)
    cand_f = np.flatnonzero(corner_dist >= (min_clear if split_clear is None else split_clear))
    sc_f = s[cand_f]
    forced: list[int] = []
    missed = 0
    for lo_s, hi_s in sorted(split, key=lambda iv: iv[1]):
        if forced and lo_s < s[forced[-1]] < hi_s:
            continue
        k = int(np.searchsorted(sc_f, hi_s, side="left")) - 1
        if k >= 0 and sc_f[k] > lo_s:
            forced.append(int(cand_f[k]))
        else:
            missed += 1
    forced = sorted(set(forced))
    min_len = 0.25 * max_len
    out = [0]
    for end in forced + [n - 1]:
        c = cand[cand < end]
        sc = s[c]
        while s[end] - s[out[-1]] > max_len:
            cur = s[out[-1]]
            ok = c[(sc > cur + min_len) & (sc <= cur + max_len)]
            if ok.size:
                nxt = int(ok[-1])
            else:
                later = c[sc > cur + max_len]
                if not later.size:
                    break
                nxt = int(later[0])
            if s[end] - s[nxt] < min_len:
                break
            out.append(nxt)
        if end != out[-1]:
            out.append(end)
    return out, missed


def _cut_at(pts: np.ndarray, join: np.ndarray, tangent: np.ndarray, near: float) -> np.ndarray:
    """``pts`` up to where it crosses the vertical plane through ``join`` normal to ``tangent``.

    Only crossings (from behind to ahead) within ``near`` metres of the join count; of those the
    nearest. The crossing point, interpolated, ends the returned polyline.
    """
    t = np.asarray(tangent[:2], float)
    t = t / np.hypot(t[0], t[1])
    proj = (pts[:, :2] - join[:2]) @ t
    k = np.flatnonzero((proj[:-1] < 0) & (proj[1:] >= 0)) + 1
    if k.size:
        w = proj[k] / (proj[k] - proj[k - 1])            # weight of the point behind
        c = w[:, None] * pts[k - 1] + (1.0 - w[:, None]) * pts[k]
        d = np.hypot(c[:, 0] - join[0], c[:, 1] - join[1])
        best = int(np.argmin(d))
        if d[best] <= near:
            return np.vstack([pts[:k[best]], c[best]])
    q = int(np.argmin(np.hypot(pts[:, 0] - join[0], pts[:, 1] - join[1])))
    log.debug("smooth: no crossing at the join (%.0f, %.0f) m; cut at the nearest point",
              join[0], join[1])
    return pts[:max(q, 1) + 1]


class _FootprintMax:
    """Highest bilinear ground over each cell's footprint (:func:`fm2plan.core.gridops.footprint_max`),
    computed on crops, on demand; with the terrain's bounds of the DEM's own surface
    (``height_hi`` / ``height_lo``) where the planning grid resamples it, and the forbidden cells
    (no-fly zones)."""

    def __init__(self, terrain: Terrain, forbidden: np.ndarray | None = None,
                 obstacle_top: np.ndarray | None = None):
        self.h = terrain.height
        self.hi = terrain.height_hi
        self.lo = terrain.height_lo
        self.forbidden = forbidden
        self.top = obstacle_top
        self._neg = None

    def crop(self, i0: int, i1: int, j0: int, j1: int) -> np.ndarray:
        """(i1-i0, j1-j0) float64 array of the footprint maxima for cells [i0:i1, j0:j1], metres."""
        m = footprint_max(self.h, i0, i1, j0, j1)
        return m if self.hi is None else np.maximum(m, self.hi[i0:i1, j0:j1])

    def crop_min(self, i0: int, i1: int, j0: int, j1: int) -> np.ndarray:
        """The footprint minima (lowest bilinear ground) for cells [i0:i1, j0:j1], metres."""
        if self._neg is None:
            self._neg = -np.asarray(self.h, dtype=np.float64)
        m = -footprint_max(self._neg, i0, i1, j0, j1)
        return m if self.lo is None else np.minimum(m, self.lo[i0:i1, j0:j1])

    def blocked(self, i0: int, i1: int, j0: int, j1: int) -> np.ndarray | None:
        """Forbidden cells [i0:i1, j0:j1] (bool), or None when there are none."""
        return None if self.forbidden is None else self.forbidden[i0:i1, j0:j1]

    def obstacles(self, i0: int, i1: int, j0: int, j1: int) -> np.ndarray | None:
        """Obstacle tops of cells [i0:i1, j0:j1] (metres, -inf where none), or None."""
        return None if self.top is None else self.top[i0:i1, j0:j1]

    def at(self, i: int, j: int) -> float:
        return float(self.crop(i, i + 1, j, j + 1)[0, 0])


def _column_point(p: np.ndarray, terrain: Terrain, hfoot: _FootprintMax, H: float, Hmin: float,
                  rz: float, top: float | None = None) -> np.ndarray:
    """A start/end/join point: (x, y) of ``p``, z at the middle of the free part of its tube column.

    The tube spans ``p[2] ± rz``; its free part starts at the footprint's highest ground plus
    ``Hmin``, so a point the terrain pushes below the minimum height is raised, and ends at the
    footprint's lowest ground plus ``top`` (the ceiling), if given.
    """
    i, j = (int(v) for v in terrain.grid.nearest_ij(p[0], p[1]))
    lo = max(p[2] - rz, hfoot.at(i, j) + Hmin)
    hi = p[2] + rz
    if top is not None:
        hi = min(hi, float(hfoot.crop_min(i, i + 1, j, j + 1)[0, 0]) + top)
    z = 0.5 * (lo + hi) if hi > lo else lo
    return np.array([p[0], p[1], z])


# ----------------------------------------------------------------------------------------------
# the tube and one FM² piece


def _path_voxels(centre: np.ndarray, terrain: Terrain, z0: float, cz: float) -> np.ndarray:
    """Lattice voxels (i, j, k) nearest to the points, made face-connected in path order.

    Where two consecutive voxels differ along several axes, the voxels in between are added
    (up first, then x, then y, then down), so a chain of them is 6-connected as the FMM needs.
    """
    g = terrain.grid
    v = np.column_stack([nearest((centre[:, 0] - g.x0) / g.cell), nearest((centre[:, 1] - g.y0) / g.cell),
                         nearest((centre[:, 2] - z0) / cz)]).astype(np.intp)
    v[:, 0] = np.clip(v[:, 0], 0, g.nx - 1)
    v[:, 1] = np.clip(v[:, 1], 0, g.ny - 1)
    keep = np.concatenate([[True], np.any(np.diff(v, axis=0) != 0, axis=1)])
    v = v[keep]
    jumps = np.flatnonzero(np.abs(np.diff(v, axis=0)).sum(axis=1) > 1)
    if not jumps.size:
        return v
    extra = []
    for q in jumps:
        a = v[q].copy()
        b = v[q + 1]
        while a[2] < b[2]:
            a[2] += 1
            extra.append(a.copy())
        for ax in (0, 1):
            while a[ax] != b[ax]:
                a[ax] += 1 if b[ax] > a[ax] else -1
                extra.append(a.copy())
        while a[2] > b[2]:
            a[2] -= 1
            extra.append(a.copy())
    return np.vstack([v, np.asarray(extra, dtype=np.intp).reshape(-1, 3)])


def _tube_region(centre: np.ndarray, terrain: Terrain, *, z0: float, nz: int, cz: float,
                 r, rz: float) -> _Region:
    """Bounding region of the tube around ``centre`` points (metric x, y, z), plus one voxel.

    Parameters
    ----------
    centre : (m, 3) float64, metres
    terrain : Terrain
    z0, nz, cz : the z lattice (origin metres, levels, cell metres)
    r : float or (m,) float64, metres
        Horizontal semi-axis of the tube (its largest value sizes the region).
    rz : float, metres
        Vertical semi-axis of the tube.

    Returns
    -------
    _Region
        Index offsets into the lattice and the shape, clipped to ``terrain.grid`` × ``nz``. Its
        size follows the tube's extent, not the map's.
    """
    g = terrain.grid
    ri = int(math.floor(float(np.max(r)) / g.cell + 1e-9)) + 2
    rk = int(math.floor(rz / cz + 1e-9)) + 2
    fi = (centre[:, 0] - g.x0) / g.cell
    fj = (centre[:, 1] - g.y0) / g.cell
    fk = (centre[:, 2] - z0) / cz
    i0 = max(int(math.floor(fi.min())) - ri, 0)
    i1 = min(int(math.ceil(fi.max())) + ri, g.nx - 1)
    j0 = max(int(math.floor(fj.min())) - ri, 0)
    j1 = min(int(math.ceil(fj.max())) + ri, g.ny - 1)
    k0 = max(int(math.floor(fk.min())) - rk, 0)
    k1 = min(int(math.ceil(fk.max())) + rk, nz - 1)
    return _Region(i0, j0, k0, (i1 - i0 + 1, j1 - j0 + 1, k1 - k0 + 1))


def _tube_and_free(centre: np.ndarray, terrain: Terrain, hfoot: _FootprintMax, reg: _Region, *,
                   z0: float, cz: float, r, rz: float, min_agl_m: float,
                   ceiling_agl_m: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Boolean tube and free voxels of a region, both of shape ``reg.shape``.

    The tube is the union of the ellipsoids of semi-axes ``(r_i, r_i, rz)`` (``r`` one radius, or
    one per point: :func:`_local_radius`) centred on the points themselves (not on their voxels,
    so the free part of the tube is not biased by rounding), plus the face-connected chain of the
    points' nearest voxels; it is built sparsely (work ∝ tube voxels). A voxel is free when its
    centre is at least ``min_agl_m`` above the highest bilinear ground over its cell's footprint
    and, with ``ceiling_agl_m``, at most that above the lowest.
    """
    g = terrain.grid
    lo = np.array([reg.i0, reg.j0, reg.k0])
    shape = np.array(reg.shape)
    tube = np.zeros(reg.shape, dtype=bool)
    chain = _path_voxels(centre, terrain, z0, cz) - lo
    ok = np.all((chain >= 0) & (chain < shape), axis=1)
    tube[tuple(chain[ok].T)] = True
    rr = np.broadcast_to(np.asarray(r, dtype=float), (len(centre),))
    use = rr > 0
    if use.any() and rz > 0:
        centre, rr = centre[use], rr[use]
        ni = int(math.floor(float(rr.max()) / g.cell)) + 1
        nk = int(math.floor(rz / cz)) + 1
        from fm2plan._kernels.gridops import dilate_ellipsoids

        h = np.array([g.cell, g.cell, cz])
        org = np.array([g.x0, g.y0, z0])
        dilate_ellipsoids(tube, np.ascontiguousarray(centre, dtype=np.float64),
                          np.ascontiguousarray(rr, dtype=np.float64), lo.astype(np.int64),
                          org, h, ni, nk, float(rz))
    m3 = hfoot.crop(reg.i0, reg.i0 + reg.shape[0], reg.j0, reg.j0 + reg.shape[1])
    zk = z0 + cz * (reg.k0 + np.arange(reg.shape[2]))
    free = zk[None, None, :] >= (m3 + min_agl_m)[:, :, None]
    if ceiling_agl_m is not None:
        low = hfoot.crop_min(reg.i0, reg.i0 + reg.shape[0], reg.j0, reg.j0 + reg.shape[1])
        free &= zk[None, None, :] <= (low + ceiling_agl_m)[:, :, None]
    nofly = hfoot.blocked(reg.i0, reg.i0 + reg.shape[0], reg.j0, reg.j0 + reg.shape[1])
    if nofly is not None:
        free &= ~nofly[:, :, None]
    tops = hfoot.obstacles(reg.i0, reg.i0 + reg.shape[0], reg.j0, reg.j0 + reg.shape[1])
    if tops is not None:
        free &= zk[None, None, :] > tops[:, :, None]
    return tube, free


@dataclass(frozen=True)
class _Setup:
    """The part of a piece that does not depend on where it starts: its region, tube, free voxels
    and the velocity ``W`` (None when no tube voxel is free)."""

    reg: _Region
    tube: np.ndarray
    free: np.ndarray
    usable: np.ndarray
    W: np.ndarray | None


def _piece_setup(centre: np.ndarray, ends, terrain: Terrain, hfoot: _FootprintMax, *, z0: float,
                 nz: int, cz: float, r, rz: float, min_agl_m: float, saturation_m: float,
                 ceiling_agl_m: float | None = None) -> _Setup:
    """Region around ``centre`` and the ``ends`` (the goal, and the start once known), tube, free
    voxels and ``W``: the saturated distance to the obstacles (tube wall, ground, ceiling)
    measured with the vertical spacing stretched by ``max(r) / rz``, the metric in which the
    tube's ellipsoids are balls (in the true metric a tube flatter than it is wide has a
    flat-topped ``W``, the ridge of an ellipse's distance map being a segment between its foci,
    on which the geodesic drifts sideways off the line)."""
    from fm2plan.numerics import fm2

    g = terrain.grid
    reg = _tube_region(np.vstack([centre, *ends]), terrain, z0=z0, nz=nz, cz=cz, r=r, rz=rz)
    tube, free = _tube_and_free(centre, terrain, hfoot, reg, z0=z0, cz=cz, r=r, rz=rz,
                                min_agl_m=min_agl_m, ceiling_agl_m=ceiling_agl_m)
    usable = tube & free
    W = None
    if usable.any():
        stretch = np.array([g.cell, g.cell, cz * max(float(np.max(r)), g.cell) / rz])
        W = fm2.velocity_map(free, spacing=stretch, saturation_m=saturation_m, mask=tube)
    return _Setup(reg, tube, free, usable, W)


class _Ahead:
    """The pieces' start-independent set-ups computed ahead in threads (:mod:`fm2plan.runtime.threads`)
    while this one plans the current piece; ``get(k)`` is piece k's (None with one thread)."""

    LOOKAHEAD = 2

    def __init__(self, jobs: list, make):
        from fm2plan.runtime.threads import threads

        self.jobs = jobs
        self.make = make
        self.n = threads() if len(jobs) > 1 else 1
        self.pool = None
        self.futures: dict = {}

    def __enter__(self) -> "_Ahead":
        if self.n > 1:
            from concurrent.futures import ThreadPoolExecutor

            self.pool = ThreadPoolExecutor(max_workers=self.n - 1,
                                           thread_name_prefix="fm2plan-smooth")
        return self

    def __exit__(self, *exc) -> None:
        if self.pool is not None:
            for f in self.futures.values():
                f.cancel()
            self.pool.shutdown(wait=True)

    def get(self, k: int) -> _Setup | None:
        if self.pool is None:
            return None
        for i in range(k, min(k + 1 + self.LOOKAHEAD, len(self.jobs))):
            if i not in self.futures:
                self.futures[i] = self.pool.submit(self.make, self.jobs[i])
        return self.futures.pop(k).result()


def _plan_piece(centre: np.ndarray, start: np.ndarray, goal: np.ndarray, terrain: Terrain,
                hfoot: _FootprintMax, *, z0: float, nz: int, cz: float, r, rz: float,
                min_agl_m: float, saturation_m: float, ceiling_agl_m: float | None = None,
                setup: _Setup | None = None) -> tuple[np.ndarray, _Region, int]:
    """FM² geodesic from ``start`` to ``goal`` inside the tube around ``centre`` (metric xyz).

    ``r`` is the tube radius at each centre point (or one value); ``W`` is made by
    :func:`_piece_setup`, or taken from ``setup`` (made ahead without the start) when its region
    is the one with the start too (it is the same computation then).
    """
    from fm2plan.numerics import fm2

    g = terrain.grid
    kw = dict(z0=z0, nz=nz, cz=cz, r=r, rz=rz, min_agl_m=min_agl_m, saturation_m=saturation_m,
              ceiling_agl_m=ceiling_agl_m)
    # the region of the tube and the goal; the start widens it only when its voxel is outside
    # (it lies in the tube, so hardly ever): the set-up made ahead without the start is then
    # the one needed
    reg = _tube_region(np.vstack([centre, goal]), terrain, z0=z0, nz=nz, cz=cz, r=r, rz=rz)
    ends = (goal,)
    if not _holds(reg, start, terrain, z0, cz):
        ends = (start, goal)
        reg = _tube_region(np.vstack([centre, start, goal]), terrain, z0=z0, nz=nz, cz=cz, r=r,
                           rz=rz)
    if setup is None or setup.reg != reg:
        setup = _piece_setup(centre, ends, terrain, hfoot, **kw)
    tube, usable = setup.tube, setup.usable
    origin = np.array([g.x0 + reg.i0 * g.cell, g.y0 + reg.j0 * g.cell, z0 + reg.k0 * cz])
    h = np.array([g.cell, g.cell, cz])

    def cut(s_loc=None, g_loc=None):
        """Raise, naming the ceiling when the tube would be connected without it."""
        by_ceiling = False
        if ceiling_agl_m is not None:
            from scipy import ndimage

            _, free0 = _tube_and_free(centre, terrain, hfoot, reg, z0=z0, cz=cz, r=r, rz=rz,
                                      min_agl_m=min_agl_m)
            ok0 = tube & free0
            if s_loc is None:
                by_ceiling = bool(ok0.any())
            else:
                lab, _ = ndimage.label(ok0)
                ends = [tuple(np.clip(nearest(p / h).astype(int), 0, np.array(reg.shape) - 1))
                        for p in (s_loc, g_loc)]
                by_ceiling = bool(lab[ends[0]] and lab[ends[0]] == lab[ends[1]])
        _raise_cut(start, goal, by_ceiling)

    if setup.W is None:
        cut()
    s_loc = _snap_free(start - origin, usable, h)
    g_loc = _snap_free(goal - origin, usable, h)
    D = fm2.arrival_map(setup.W, g_loc, spacing=h, mask=usable, stop_at=s_loc)
    si = tuple(np.clip(nearest(s_loc / h).astype(int), 0, np.array(reg.shape) - 1))
    if not np.isfinite(D[si]):
        cut(s_loc, g_loc)
    pts = fm2.geodesic(D, s_loc, g_loc, spacing=h, step=0.5)
    pts = pts + origin
    # exact joins: the first point is the start the caller gave (continuity between pieces)
    if np.any(np.abs(s_loc + origin - start) > 1e-9):
        pts = np.vstack([start, pts])
    return pts, reg, int(usable.sum())


def _holds(reg: _Region, p: np.ndarray, terrain: Terrain, z0: float, cz: float) -> bool:
    """True when the voxel nearest to metric point ``p`` is in the region."""
    g = terrain.grid
    i = math.floor((p[0] - g.x0) / g.cell + 0.5) - reg.i0
    j = math.floor((p[1] - g.y0) / g.cell + 0.5) - reg.j0
    k = math.floor((p[2] - z0) / cz + 0.5) - reg.k0
    return 0 <= i < reg.shape[0] and 0 <= j < reg.shape[1] and 0 <= k < reg.shape[2]


def _raise_cut(start: np.ndarray, goal: np.ndarray, by_ceiling: bool) -> None:
    """InfeasibleError for a tube whose ends are not connected, naming what cut it."""
    where = f"between ({start[0]:.0f}, {start[1]:.0f}) m and ({goal[0]:.0f}, {goal[1]:.0f}) m"
    if by_ceiling:
        raise InfeasibleError(
            f"no path under the ceiling {where}: the terrain rises faster than the band between "
            "flight.min_agl_m and the ceiling allows; raise airspace.ceiling_agl_m or lower "
            "flight.min_agl_m", "airspace.ceiling_agl_m")
    raise InfeasibleError(
        f"the tube is cut by the terrain {where}; increase smoothing.tube_radius_m or "
        "flight.height_agl_m, or lower flight.min_agl_m", "smooth")


def _snap_free(p: np.ndarray, usable: np.ndarray, h: np.ndarray) -> np.ndarray:
    """``p`` (region metres) if its nearest voxel is usable, else the nearest usable voxel centre."""
    c = np.clip(nearest(p / h).astype(int), 0, np.array(usable.shape) - 1)
    if usable[tuple(c)]:
        return p
    cells = np.argwhere(usable)
    if not len(cells):
        raise InfeasibleError("the tube has no voxel above the minimum height", "smooth")
    d = np.linalg.norm((cells - p / h) * h, axis=1)
    q = cells[int(np.argmin(d))] * h
    level = logging.WARNING if d.min() > 2.0 * h.max() else logging.DEBUG
    log.log(level, "smooth: point moved %.1f m to the nearest free tube voxel", float(d.min()))
    return q.astype(float)
