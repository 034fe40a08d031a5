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
A long zigzag is planned in consecutive pieces of about ``PIECE_CELLS`` cells of path, joined at
points on straight stretches (at least two tube radii plus four cells of path from any corner;
half that for the joins that keep two touching parts of the path apart, see Coverage).
Each piece has its own tube (its path plus an overlap on both sides, so the tube is not capped
at the joins) and its own bounding region; it is planned from where the previous piece ended to a
goal *past* the join, and its geodesic is cut where it crosses the plane through the join normal
to the path, which is where the next piece starts. The path is therefore continuous, and it is
never pinned to the join, so its direction is continuous too (a test checks that the pieces give
the path of one wave over the whole tube within a few metres). Why pieces: the bounding box of a
whole zigzag is the whole search area times the whole relief, while one piece's box stays small
at the paper's scale: peak memory is one piece's, and the arrival time ``D`` never spans more
than one piece.

Coverage
--------
The sensor swath equals the lane spacing, so the lanes' swaths tile the zone exactly and any
sideways offset of the path inside it, however small, leaves a sliver unseen. What keeps the
smoothed path on the transects (each checked on random missions by
``benchmarks/bench_turnaround.py``; the figures are in ``docs/decisions.md``):

* *No short-cut between parts of the path that come close.* The radius is capped so that adjacent
  parallel transects stay in separate tubes, and narrowed point by point wherever any other part of
  the path comes closer (converging lanes of a curved zone, a transit passing or crossing a zone, a
  ring's seam: :func:`~fm2plan.flight.smooth.lift.local_radius`); where two parts are so close
  that their chains of voxels touch, a join puts them in different pieces. Without this the
  geodesic jumps between touching parts and skips the lanes in between. A piece whose tube so
  narrowed is cut (the bare chain of voxels beside a contact, over a mast or a slope) is planned
  again narrowed only for its own parts of the path: the others are in other pieces' tubes
  (:meth:`~fm2plan.flight.smooth.lift.CloseParts.radius`).
* *No sideways drift on the straights.* ``W`` is measured in the metric where the tube's ellipsoids
  are balls (a tube flatter than wide has a flat-topped ``W``), the saturation is at least the
  radius (a smaller one flattens it too), and the residual drift of the geodesic off the line
  (up to a voxel) is removed away from the corners
  (:func:`~fm2plan.flight.smooth.lines.onto_the_lines`).
* *The turns outside the zones.* The rounding of each turn is kept within ``r`` of its corner
  and blended back onto the line by ``2r + cell``; the zigzag stage extends its transects beyond
  the zone edges by the turnaround (``r + cell`` by default,
  :func:`fm2plan.coverage.patterns.zigzag.default_turnaround_m`) so that it happens there: one
  extension, and the zigzag shows what is flown.

Modules
-------
:mod:`~fm2plan.flight.smooth.checks` (inputs), :mod:`~fm2plan.flight.smooth.lift` (the ideal
path, the tube's radii and floor), :mod:`~fm2plan.flight.smooth.tube` (the tube's voxels),
:mod:`~fm2plan.flight.smooth.march` (FM² piece by piece), :mod:`~fm2plan.flight.smooth.lines`
(back on the zigzag's lines).

Test hook: :func:`smooth_with_info` is :func:`smooth` with a dict of diagnostics and the piece
length as a parameter (``piece_cells``), for tests and benchmarks.

The package imports numpy at import time; the FM² kernels load on first use.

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

import numpy as np

from fm2plan.core.clearance import Clearance
from fm2plan.core.geometry import resample
from fm2plan.core.model import Path2D, Path3D
from fm2plan.core.terrain import Terrain
from fm2plan.errors import InputError
from fm2plan.flight.smooth.checks import check_heights, check_params, check_path
from fm2plan.flight.smooth.lift import (
    CONTACT_CELLS,
    DENSIFY_CELLS,
    CloseParts,
    FootprintMax,
    densify,
    floor_under,
    lifted_only,
    over_obstacles,
    tube_radius,
)
from fm2plan.flight.smooth.lines import lock_band, onto_the_lines
from fm2plan.flight.smooth.march import PIECE_CELLS, march_pieces, piece_breaks

log = logging.getLogger(__name__)

__all__ = ["smooth", "smooth_with_info"]


def smooth(
    path: Path2D,
    terrain: Terrain,
    *,
    height_agl_m: float,
    cell_z_m: float,
    tube_radius_m: float,
    saturation_m: float,
    clearance: Clearance,
) -> Path3D:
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
    cell_z_m : float, metres
        Vertical cell of the smoothing grid (``terrain.cell_z_m``).
    tube_radius_m : float, metres
        Radius of the tube around the lifted path (``smoothing.tube_radius_m``); reduced, with a
        warning, to ``0.45 × path.lane_spacing_m`` (and to what keeps one wall voxel between adjacent
        transects) so the smoothed path cannot short-cut between transects. Lanes closer than
        3.1 cells cannot be kept apart at all: the zigzag is then lifted but not smoothed
        (warning).
    saturation_m : float, metres
        Distance to the tube wall at which the FM² velocity saturates (``smoothing.saturation_m``);
        at least the tube radius is used (module notes, Coverage).
    clearance : Clearance
        What the path keeps clear of (:class:`fm2plan.core.clearance.Clearance`; without a
        mission :meth:`~fm2plan.core.clearance.Clearance.over`). Read:

        ``min_agl_m``
            Minimum height above ground, ``0 < min_agl_m < height_agl_m`` (``flight.min_agl_m``).
        ``ceiling_agl_m``
            Highest allowed height above the surface (``airspace.ceiling_agl_m``; None: none),
            above ``min_agl_m``: voxels higher than that over the lowest surface of their cell
            are obstacles of the tube, and the path never exceeds it.
        ``no_fly_flight``
            Cells no UAV enters at any altitude (no-fly zones; None: none): their voxels are
            obstacles of the tube (a path through them leaves its tube disconnected:
            InfeasibleError).
        ``obstacle_top``
            Altitude to keep above in each cell because of the obstacles (masts, power lines,
            with their clearance; -inf elsewhere:
            :meth:`fm2plan.inputs.airspace.Airspace.obstacle_tops`; None: none): voxels at or
            below it are obstacles of the tube.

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
       (:func:`~fm2plan.flight.smooth.lift.local_radius`).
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
       blended in between (:func:`~fm2plan.flight.smooth.lines.onto_the_lines`): on a straight
       the smoothed path flies the transect itself, with the heights of FM². Resample every cell (3D arc
       length), compute
       ``agl`` from the DEM and raise the rare point that descends below ``min_agl_m`` between
       voxel centres (lower any above ``ceiling_agl_m``), both logged.

    References
    ----------
    Paper §3.1 steps 7–12; Sethian 1996 for the Fast Marching waves.
    """
    out, _ = smooth_with_info(
        path,
        terrain,
        height_agl_m=height_agl_m,
        cell_z_m=cell_z_m,
        tube_radius_m=tube_radius_m,
        saturation_m=saturation_m,
        clearance=clearance,
    )
    return out


def smooth_with_info(
    path: Path2D,
    terrain: Terrain,
    *,
    height_agl_m: float,
    cell_z_m: float,
    tube_radius_m: float,
    saturation_m: float,
    clearance: Clearance,
    piece_cells: float = PIECE_CELLS,
) -> tuple[Path3D, dict]:
    """:func:`smooth` plus a dict of diagnostics (a test and benchmark hook).

    Parameters
    ----------
    path, terrain, height_agl_m, cell_z_m, tube_radius_m, saturation_m, clearance
        As :func:`smooth`.
    piece_cells : float
        Path length of one FM² piece, in cells (``PIECE_CELLS``; a huge value: one piece).

    Returns
    -------
    Path3D
        What :func:`smooth` returns.
    dict
        ``smoothed`` (False: lifted only), ``saturation_m`` and ``tube_radius_m`` used,
        ``tube_radius_z_m``, ``min_local_radius_m``, ``contacts``, ``unsplit_contacts``,
        ``lock_m``, ``nz``, ``z0``, ``pieces``, ``regions`` (one
        :class:`~fm2plan.flight.smooth.tube.Region` per piece),
        ``tube_voxels``, ``region_voxels``, ``raised_points``, ``max_raise_m``,
        ``lowered_points``, ``max_lower_m``, ``seconds``.
    """
    t0 = time.perf_counter()
    if not isinstance(clearance, Clearance):
        raise InputError("clearance must be a fm2plan.core.clearance.Clearance", "smooth")
    min_agl_m, ceiling_agl_m = clearance.min_agl_m, clearance.ceiling_agl_m
    forbidden, obstacle_top = clearance.no_fly_flight, clearance.obstacle_top
    check_params(height_agl_m, min_agl_m, cell_z_m, tube_radius_m, saturation_m, ceiling_agl_m)
    top = None if ceiling_agl_m is None else float(ceiling_agl_m)
    grid = terrain.grid
    cell = float(grid.cell)
    cz = float(cell_z_m)
    H = float(height_agl_m)
    Hmin = float(min_agl_m)
    xy, _ = check_path(path, terrain)
    check_heights(terrain, xy, float(tube_radius_m) + 4.0 * cell)

    # 1. densify and lift: the ideal path
    dense, corner_dist, s = densify(xy, DENSIFY_CELLS * cell)
    ideal = np.column_stack([dense, terrain.height_at(dense[:, 0], dense[:, 1]) + H])

    # 2. tube radii, saturation and the tube's centre line
    r = tube_radius(float(tube_radius_m), float(path.lane_spacing_m), cell)
    if r < min(cell, float(tube_radius_m)):
        log.warning(
            "smooth: lanes %.4g m apart are too close to keep apart in a tube of %.4g m "
            "cells (that needs spacing > 3.1 cells); the path is lifted but not smoothed",
            path.lane_spacing_m,
            cell,
        )
        return lifted_only(xy, terrain, ideal, H=H, Hmin=Hmin, cz=cz, top=top)
    rz = max(min(r, H - Hmin), 1.5 * cz)
    sat = max(float(saturation_m), r)
    if forbidden is not None:
        forbidden = np.asarray(forbidden, dtype=bool)
        if forbidden.shape != grid.shape:
            raise InputError(
                f"forbidden mask shape {forbidden.shape} != grid {grid.shape}", "airspace.no_fly"
            )
        if not forbidden.any():
            forbidden = None
    hfoot = FootprintMax(terrain, forbidden, obstacle_top)
    floor = floor_under(terrain, dense)
    if obstacle_top is not None:
        floor = np.maximum(floor, over_obstacles(dense, s, obstacle_top, terrain) - Hmin)
    centre = np.column_stack([dense, np.maximum(ideal[:, 2], floor + Hmin + cz)])

    # 3. the z lattice (every piece crops it)
    z0 = cz * math.floor((centre[:, 2].min() - rz - cz) / cz)
    nz = int(math.ceil((centre[:, 2].max() + rz + cz - z0) / cz)) + 1
    log.info(
        "smooth: lattice %d×%d cells of %g m, nz=%d levels of %g m from z=%g m",
        grid.nx,
        grid.ny,
        cell,
        nz,
        cz,
        z0,
    )

    # the tube is narrowed where other parts of the path come close (no short-cut between them)
    near = CloseParts.of(dense, s, r, cell)
    rad, contacts = near.radius(), near.contacts
    if len(contacts):
        log.info(
            "smooth: tube narrowed at %d of %d centre-line points; %d pairs of points of "
            "different parts of the path within %.3g cells",
            int((rad < r).sum()),
            len(rad),
            len(contacts),
            CONTACT_CELLS,
        )

    # 4. pieces (parts of the path that touch are put in different pieces)
    ext = r + 2.0 * max(cell, cz)
    split = [(s[i] + ext, s[j] - 2.0 * ext) for i, j in contacts]
    breaks, unsplit = piece_breaks(
        s, corner_dist, piece_cells * cell, 2.0 * ext, split=split, split_clear=ext
    )
    if unsplit:
        log.info("smooth: %d of them without a straight stretch between (next to a shared turn)", unsplit)
    lock = lock_band(r, cell)
    info = {
        "smoothed": True,
        "saturation_m": sat,
        "tube_radius_m": r,
        "tube_radius_z_m": rz,
        "min_local_radius_m": float(rad.min()),
        "contacts": len(contacts),
        "unsplit_contacts": unsplit,
        "lock_m": lock,
        "nz": nz,
        "z0": z0,
        "pieces": len(breaks) - 1,
        "regions": [],
        "tube_voxels": 0,
        "region_voxels": 0,
    }
    pieces, regions, tube_voxels = march_pieces(
        centre,
        s,
        breaks,
        near,
        terrain,
        hfoot,
        ext=ext,
        H=H,
        Hmin=Hmin,
        rz=rz,
        top=top,
        z0=z0,
        nz=nz,
        cz=cz,
        sat=sat,
    )
    info["regions"] = regions
    info["tube_voxels"] = tube_voxels
    info["region_voxels"] = sum(reg.size for reg in regions)

    # 5. back on the lines, resample, AGL, safety raise
    xyz = onto_the_lines(np.vstack(pieces), dense, s, corner_dist, *lock, reach=ext + 2.0 * r, behind=cell)
    xyz = resample(xyz, min(cell, cz))
    h = terrain.height_at(xyz[:, 0], xyz[:, 1])
    agl = xyz[:, 2] - h
    low = agl < Hmin
    info["raised_points"] = int(low.sum())
    info["max_raise_m"] = float((Hmin - agl[low]).max()) if low.any() else 0.0
    if low.any():
        log.info(
            "smooth: raised %d of %d points to min_agl_m (at most %.2f m)",
            int(low.sum()),
            len(xyz),
            info["max_raise_m"],
        )
        xyz[low, 2] = h[low] + Hmin
        agl = xyz[:, 2] - h
    high = agl > top if top is not None else np.zeros(len(agl), bool)
    info["lowered_points"] = int(high.sum())
    info["max_lower_m"] = float((agl[high] - top).max()) if high.any() else 0.0
    if high.any():
        log.info(
            "smooth: lowered %d of %d points to the ceiling (at most %.2f m)",
            int(high.sum()),
            len(xyz),
            info["max_lower_m"],
        )
        xyz[high, 2] = h[high] + top
        agl = xyz[:, 2] - h
    info["seconds"] = time.perf_counter() - t0
    log.info(
        "smooth: %d pieces, %d tube voxels in %d region voxels (largest %s), %d points, %.2f s",
        info["pieces"],
        info["tube_voxels"],
        info["region_voxels"],
        max(info["regions"], key=lambda g: g.size).shape,
        len(xyz),
        info["seconds"],
    )
    return Path3D(xyz=xyz, agl=agl, ideal=ideal, nz=nz), info
