"""A surface leader with underwater followers: a ship and mini-submarines (the paper's Fig. 23).

The formation is planned as every other one, over the sea surface, with two changes:

1. **Where the ship and the submarines may go** (:func:`blocked_cells`): land (the DEM at or
   above the sea level) grown by ``surface.coast_clearance_m``, and water too shallow for the
   followers' depth bands, become no-fly cells of the 2D planning (the zones, the zigzag, the
   FM² smoothing and the followers' local planning all keep out of them, as they keep out of
   no-fly zones and cliffs: :func:`fm2plan.plan.team.build_clearance`).
2. **Heights**: the formation is planned in the air over the flat sea, lifted by
   :attr:`fm2plan.mission.schema.Mission.planning_height_m` (the leader that high, its
   followers at their nominal depth below it), with the seabed lifted as much as a floor every
   member keeps above (:func:`seabed_floor`, as an obstacle's top is kept above): the
   followers rise over a shoal and avoid each other in 3D as they do over terrain. The plan is
   then lowered by that height (:func:`submerge`; a translation keeps every distance and
   rate), the leader put on the surface, and each follower kept in its band: never above
   ``min_depth_m`` and, between the rows too, over the seabed plus ``seabed_clearance_m``
   (:func:`depth_profile`, within its own vertical rates).

Standard library, numpy and scipy (on first use).

References
----------
Garrido, S., Muñoz, J., López, B., Quevedo, F., Monje, C. A., Moreno, L. (2022). FM²-based
formation path planning of UAVs for search and rescue (the paper, Fig. 23).
"""

from __future__ import annotations

import logging
import math
from dataclasses import replace

import numpy as np

from fm2plan.core.model import Formation, Track
from fm2plan.errors import InfeasibleError, InputError, MissionError

__all__ = [
    "VERTICAL_MARGIN",
    "blocked_cells",
    "check_water",
    "depth_profile",
    "level_leader",
    "turn_limited",
    "maritime_summary",
    "seabed_top",
    "search_tracks",
    "seabed_floor",
    "segment_seabed",
    "submerge",
]

log = logging.getLogger(__name__)

#: Share of ``1 / flight.turn_radius_m`` the ship's track curves at most (:func:`turn_limited`).
TURN_SHARE = 0.8

#: Share of a follower's vertical rates its depth profile uses (room for the rounding of the rows).
VERTICAL_MARGIN = 0.95


def seabed_top(terrain) -> np.ndarray:
    """The highest the DEM can be near each planning cell, metres, (nx, ny) float64.

    The bilinear DEM at a point is at most its four surrounding cell centres, the nearest of which
    is the point's cell: the largest value over the 3 x 3 cells around a cell (of the DEM's own
    bounds where the grid resamples it, ``Terrain.seabed_hi``) bounds the DEM anywhere the
    nearest cell is that one.
    """
    from scipy.ndimage import maximum_filter

    g = terrain.seabed_hi if terrain.seabed_hi is not None else terrain.seabed
    if g is None:
        raise ValueError("terrain has no seabed: load it with load_terrain(keep_seabed=True)")
    return maximum_filter(np.asarray(g, dtype=np.float64), size=3, mode="nearest")


def blocked_cells(
    terrain, *, sea_level_m: float, coast_clearance_m: float, depth_needed_m: float = 0.0
) -> np.ndarray:
    """Cells the formation keeps out of, (nx, ny) bool.

    Land (any cell whose DEM may reach the sea level, :func:`seabed_top`) grown by
    ``coast_clearance_m`` and two cells (the continuous coast lies within a cell diagonal of a
    land cell centre), and water shallower than ``depth_needed_m`` (the deepest of the followers'
    ``min_depth_m + seabed_clearance_m``) grown by two cells.
    """
    from fm2plan.flight.band import grow

    cell = float(terrain.grid.cell)
    if terrain.seabed is None:  # a flat surface: the open sea (the loader checked it lies below)
        return np.zeros(terrain.grid.shape, bool)
    top = seabed_top(terrain)
    land = top >= sea_level_m
    out = grow(land, coast_clearance_m + 2.0 * cell, cell)
    if depth_needed_m > 0:
        out |= grow(top > sea_level_m - depth_needed_m, 2.0 * cell, cell)
    return out


def seabed_floor(terrain, mission) -> np.ndarray:
    """The lifted seabed the formation is planned above, per cell, metres (an obstacle top,
    :class:`fm2plan.core.clearance.Clearance`): :func:`seabed_top` (its largest over the 3 x 3
    cells around) plus the largest
    ``seabed_clearance_m`` of the followers plus
    :attr:`~fm2plan.mission.schema.Mission.planning_height_m`; -inf on land (kept clear of as a
    no-fly zone)."""
    from scipy.ndimage import maximum_filter

    sea = float(terrain.sea_level_m)
    top = seabed_top(terrain)
    # one cell more around: the rows' bound between them (segment_seabed) reads the cells next
    # to a row's, so the planned rows already keep it and lowering the plan changes no row
    floor = maximum_filter(top, size=3, mode="nearest")
    clear = max(f.seabed_clearance_m for f in mission.follower_vehicles)
    return np.where(top < sea, floor + clear + mission.planning_height_m, -np.inf)


def level_leader(leader, terrain, lift_m: float):
    """The smoothed ship's path level at ``lift_m`` over the sea (the height the formation is
    planned at, :attr:`~fm2plan.mission.schema.Mission.planning_height_m`): the smoothing's
    lattice and the seabed floor near the shallows move it up and down, a ship keeps to the
    surface. The floor lies below it wherever the ship may go (:func:`blocked_cells` keeps it a
    band's depth and two cells from water shallower than the followers' bands)."""
    xyz = np.array(leader.xyz, dtype=np.float64)
    xyz[:, 2] = float(terrain.sea_level_m) + float(lift_m)
    return replace(leader, xyz=xyz, agl=np.full(len(xyz), float(lift_m)))


def turn_limited(xy: np.ndarray, radius_m: float, step_m: float) -> np.ndarray:
    """A ship's track through ``xy`` (n, 2) turning no tighter than ``radius_m``, metres.

    As a fixed-wing's track is made (:func:`fm2plan.flight.formation.fixed_wing.fixed_wing_track`):
    the runs gentler than half the turn's curvature are kept, consecutive runs joined by the
    shortest Dubins path of a radius ``radius_m / DUBINS_MARGIN``, and that path followed by a
    curvature-limited pure pursuit (curvature at most ``TURN_SHARE / radius_m``, changing
    continuously: room for the resampling of the formation's samples).
    Returns the track sampled every ``step_m``, (m, 2).
    """
    from fm2plan._kernels.pursuit import pursue
    from fm2plan.core.geometry import arc_length, points_at
    from fm2plan.flight.formation.fixed_wing import DUBINS_MARGIN, anchors, pose
    from fm2plan.numerics import dubins

    h = float(step_m)
    kappa = TURN_SHARE / float(radius_m)
    radius = float(radius_m) / DUBINS_MARGIN
    s = arc_length(xy)
    dense = points_at(xy, np.linspace(0.0, s[-1], max(2, math.ceil(s[-1] / h) + 1)), s)
    runs = anchors(dense, 0.5 / radius, h)
    path, look = dense, max(2.0 * h, 1.0 / kappa)
    if runs:
        parts = []
        for k, (i0, i1) in enumerate(runs):
            if k:
                j0, j1 = runs[k - 1][1], i0
                word, lengths = dubins.shortest(pose(dense, j0, -1), pose(dense, j1, +1), radius)
                parts.append(dubins.sample(pose(dense, j0, -1), word, lengths, radius, h)[1:-1, :2])
            parts.append(dense[i0 : i1 + 1])
        path, look = np.vstack(parts), max(2.0 * h, 0.25 * radius)
    keep = np.concatenate([[True], np.hypot(*np.diff(path, axis=0).T) > 1e-9])
    path = path[keep]
    sp = arc_length(path)
    path = np.ascontiguousarray(
        points_at(path, np.linspace(0.0, sp[-1], max(2, math.ceil(sp[-1] / h) + 1)), sp)
    )
    n = path.shape[0]
    out = np.empty((3 * n + 8, 2))
    idx = np.empty(3 * n + 8, dtype=np.int64)
    k = pursue(path, h, look, kappa, kappa / (0.5 * look), out, idx)
    return out[:k]


def check_water(terrain, mission) -> None:
    """The checks a surface mission's DEM must pass before planning, one line naming the field.

    Raises
    ------
    MissionError
        A launch site on land (or within the coast clearance), or a depth band that does not fit
        the water column anywhere on the grid.
    InputError
        Underwater followers over a DEM with nothing below the sea level (no bathymetry).
    """
    sea = terrain.sea_level_m
    followers = mission.follower_vehicles
    if terrain.seabed is None:
        return
    top = seabed_top(terrain)
    deepest = float(sea - np.min(terrain.seabed))
    if followers and deepest <= 0:
        raise InputError(
            f"has no bathymetry: no height below the sea level ({sea:g} m) on the planning grid; "
            "underwater followers need a topobathy DEM",
            "terrain.dem",
        )
    for k, fv in enumerate(followers):
        need = fv.min_depth_m + fv.seabed_clearance_m
        if need >= deepest:
            raise MissionError(
                f"min_depth_m ({fv.min_depth_m:g}) plus seabed_clearance_m ({fv.seabed_clearance_m:g}) "
                f"is {need:g} m: the depth band does not fit the water column (deepest {deepest:.1f} m)",
                f"formation.followers[{k}]",
            )
    if mission.launch is not None:
        lon, lat = mission.launch.at
        x, y = terrain.from_lonlat(lon, lat)
        x, y = float(x[0]), float(y[0])
        g = terrain.grid
        if g.contains(x, y):
            i, j = g.nearest_ij(x, y)
            blocked = blocked_cells(
                terrain, sea_level_m=sea, coast_clearance_m=mission.surface.coast_clearance_m
            )
            if top[int(i), int(j)] >= sea:
                raise MissionError(
                    f"({lon:g}, {lat:g}) is on land: a surface leader launches on the water", "launch.at"
                )
            if blocked[int(i), int(j)]:
                raise MissionError(
                    f"({lon:g}, {lat:g}) is within surface.coast_clearance_m "
                    f"({mission.surface.coast_clearance_m:g} m) of the coast",
                    "launch.at",
                )


def segment_seabed(terrain, xy: np.ndarray, top: np.ndarray | None = None) -> np.ndarray:
    """The highest the seabed can be along each segment between consecutive points, metres.

    Parameters
    ----------
    terrain : Terrain
        With ``seabed`` kept.
    xy : ndarray, shape (n, 2), float64, metres
        A track's points.
    top : ndarray (nx, ny), optional
        :func:`seabed_top` (computed when not given).

    Returns
    -------
    ndarray, shape (n - 1,), float64
        Over samples every half cell along each segment, the largest :func:`seabed_top` at their
        nearest cells: a bound of the bilinear DEM anywhere on the segment.
    """
    if top is None:
        top = seabed_top(terrain)
    g = terrain.grid
    xy = np.asarray(xy, dtype=np.float64)
    if len(xy) < 2:
        return np.zeros(0)
    d = np.hypot(*np.diff(xy, axis=0).T)
    n = int(min(64, max(2, math.ceil(float(d.max(initial=0.0)) / (0.5 * g.cell)) + 1)))
    f = np.linspace(0.0, 1.0, n)
    q = xy[:-1, None, :] + f[None, :, None] * (xy[1:, None, :] - xy[:-1, None, :])
    i, j = g.nearest_ij(q[..., 0], q[..., 1])
    i = np.clip(np.asarray(i, int), 0, g.nx - 1)
    j = np.clip(np.asarray(j, int), 0, g.ny - 1)
    return top[i, j].max(axis=1)


def depth_profile(
    t: np.ndarray, lo: np.ndarray, nominal, hi: float, *, climb_mps: float, descent_mps: float
) -> np.ndarray:
    """A follower's altitudes: ``nominal``, raised over ``lo`` within its vertical rates.

    Parameters
    ----------
    t : ndarray, shape (n,), seconds, increasing
    lo : ndarray, shape (n,), metres
        The least altitude at each row (seabed plus clearance).
    nominal : float or ndarray (n,), metres
        The altitude of the follower's slot (the shape's depth, as planned), within the rates.
    hi : float, metres
        The greatest altitude (``min_depth_m`` below the surface); ``lo <= hi`` everywhere.
    climb_mps, descent_mps : float, m/s

    Returns
    -------
    ndarray, shape (n,), float64
        ``max(min(nominal, hi), c)`` with ``c`` the least function above ``lo`` that rises at
        most ``climb_mps`` and falls at most ``descent_mps``; since ``c <= max(lo) <= hi`` it
        stays in ``[lo, hi]`` and within the rates.

    Notes
    -----
    ``c_i = max_j lo_j - rate · |t_i - t_j|`` (descent for ``j < i``, climb for ``j > i``), by one
    forward and one backward pass (:func:`fm2plan._kernels.depth.rate_envelope`).
    """
    from fm2plan._kernels.depth import rate_envelope

    t = np.ascontiguousarray(t, dtype=np.float64)
    out = np.ascontiguousarray(lo, dtype=np.float64).copy()
    rate_envelope(t, out, float(climb_mps), float(descent_mps))
    return np.maximum(out, np.minimum(np.asarray(nominal, dtype=np.float64), float(hi)))


def submerge(form: Formation, terrain, mission) -> Formation:
    """The formation planned over the sea surface, with the leader on it and the followers at
    their depths (the module's docstring).

    Parameters
    ----------
    form : Formation
        Planned with :attr:`~fm2plan.mission.schema.Mission.planning_offsets` (every member level).
    terrain : Terrain
        With ``seabed`` kept (or a flat sea).
    mission : Mission
        ``flight.vehicle: surface``; ``formation.followers`` give each follower's band and rates.

    Returns
    -------
    Formation
        Tracks with ``vehicle`` set, ``depth_m`` for the followers, speeds and vertical rates of
        the new rows, the 3D minimum separation and the nominal offsets.

    Raises
    ------
    InfeasibleError
        A follower over water too shallow for its band (the planning keeps out of it; this is
        the last check).
    """
    from fm2plan.core.measures import min_pairwise_distance

    sea = float(terrain.sea_level_m)
    offsets = mission.offsets
    followers = mission.follower_vehicles
    top = seabed_top(terrain) if terrain.seabed is not None else None
    tracks, members = [], []
    for k, tr in enumerate(form.tracks):
        xyz = np.array(tr.xyz, dtype=np.float64)
        if k == 0:
            lead_z = xyz[:, 2].copy()
            xyz[:, 2] = sea
            tracks.append(_retimed(tr, xyz, "surface", None, sea))
            continue
        fv = followers[k - 1]
        hi = sea - fv.min_depth_m
        if top is None:
            lo = np.full(len(xyz), -np.inf)
        else:
            seg = segment_seabed(terrain, xyz[:, :2], top) + fv.seabed_clearance_m
            lo = np.full(len(xyz), -np.inf)
            if len(seg):  # a row bounds both segments it ends
                lo = np.maximum(np.r_[seg[:1], seg], np.r_[seg, seg[-1:]])
        bad = np.flatnonzero(lo > hi)
        if bad.size:
            b = int(bad[0])
            raise InfeasibleError(
                f"{tr.uav} would pass over water {sea - lo[b] + fv.seabed_clearance_m:.1f} m deep near "
                f"({xyz[b, 0]:.0f}, {xyz[b, 1]:.0f}) at t = {tr.t[b]:.0f} s, shallower than its band "
                f"(min_depth_m {fv.min_depth_m:g} + seabed_clearance_m {fv.seabed_clearance_m:g})",
                f"formation.followers[{k - 1}]",
            )
        # lowered with the ship to the surface (it was planned level at Mission.planning_height_m:
        # level_leader), row by row, so every distance at a row is kept
        nominal = xyz[:, 2] - (lead_z - sea)
        rates = dict(
            climb_mps=VERTICAL_MARGIN * fv.max_climb_mps, descent_mps=VERTICAL_MARGIN * fv.max_descent_mps
        )
        lo = np.maximum(lo, -1e9)
        xyz[:, 2] = depth_profile(tr.t, lo, nominal, hi, **rates)
        members.append((tr, fv, xyz, lo, rates | {"top": hi}))
    sep = mission.formation.min_separation_m
    _keep_apart(tracks[0].xyz, members, sep)
    for tr, fv, xyz, _, _ in members:
        tracks.append(_retimed(tr, xyz, fv.vehicle, sea - xyz[:, 2], sea))
    names = [t.uav for t in tracks[1:]]
    closest = min_pairwise_distance(tracks) if len(tracks) > 1 else float("nan")
    if closest < sep - 1e-6:
        log.warning(
            "formation: two vehicles come %.1f m apart, closer than formation.min_separation_m (%g m): "
            "a submarine's band (min_depth_m to the seabed) left no room to part them where the "
            "plan moved one up or down; a larger formation.spacing_m or coverage.lane_spacing_m helps",
            closest,
            sep,
        )
    return replace(
        form,
        tracks=tracks,
        min_separation_m=closest,
        offsets_m={n: tuple(float(v) for v in o) for n, o in zip(names, offsets)},
    )


#: Rounds of :func:`_keep_apart`, and the room it parts two vehicles by beyond ``min_separation_m``.
APART_ROUNDS, APART_ROOM_M = 40, 0.5


def _keep_apart(ship: np.ndarray, members: list, sep: float) -> None:
    """Where the band (its top ``min_depth_m``, its floor over the seabed) brought a submarine
    closer to another (or to the ship) than ``sep``, on the rows or between them, the deeper of
    the two goes down by what the distance needs, or, with no room above its floor, the other
    goes up; within their vertical rates (a cone around each such row) and their bands; in
    place, a few rounds (a move may bring it near a third)."""
    from fm2plan._kernels.depth import rate_envelope

    if not members:
        return
    t = np.ascontiguousarray(members[0][0].t, dtype=np.float64)
    target = sep + APART_ROOM_M
    floors, tops = [], []
    for _tr, _fv, _xyz, lo, rates in members:
        f = np.ascontiguousarray(lo, dtype=np.float64).copy()
        rate_envelope(t, f, rates["climb_mps"], rates["descent_mps"])
        floors.append(f)
        tops.append(rates["top"])
    for _ in range(APART_ROUNDS):
        pos = [ship] + [m[2] for m in members]
        caps = [np.full(len(t), np.inf) for _ in members]
        lifts = [np.full(len(t), -np.inf) for _ in members]
        moved = False
        for a in range(len(pos)):
            for b in range(a + 1, len(pos)):
                d = pos[a] - pos[b]
                # the closest approach on each segment between rows (both move linearly)
                d0, v = d[:-1], d[1:] - d[:-1]
                vv = (v * v).sum(1)
                tau = np.clip(-(d0 * v).sum(1) / np.where(vv > 0, vv, 1.0), 0.0, 1.0)
                near = d0 + tau[:, None] * v
                seg = np.flatnonzero(np.linalg.norm(near, axis=1) < sep - 1e-6)  # closer than sep
                if not seg.size:
                    continue
                # both rows of such a segment: apart vertically by what the closest point needs
                rows = np.r_[seg, seg + 1]
                dh = np.tile(np.hypot(near[seg, 0], near[seg, 1]), 2)
                dz = np.sqrt(np.maximum(target**2 - dh**2, 0.0))
                for r, need in zip(rows.tolist(), dz.tolist()):
                    za, zb = pos[a][r, 2], pos[b][r, 2]
                    lw, up = (a, b) if (a > 0 and za < zb) else (b, a)
                    z_up = pos[up][r, 2]
                    if floors[lw - 1][r] <= z_up - need or up == 0:
                        caps[lw - 1][r] = min(caps[lw - 1][r], max(z_up - need, floors[lw - 1][r]))
                    else:  # no room below: the upper one goes up
                        lifts[up - 1][r] = max(lifts[up - 1][r], min(pos[lw][r, 2] + need, tops[up - 1]))
                    moved = True
        if not moved:
            return
        for k, ((_tr, _fv, xyz, _lo, rates), cap, lift) in enumerate(zip(members, caps, lifts)):
            z = xyz[:, 2]
            if np.isfinite(cap).any():
                c = np.ascontiguousarray(-np.minimum(cap, 1e9), dtype=np.float64)
                # the least function above -cap falling at most the climb rate, rising at most the descent
                rate_envelope(t, c, rates["descent_mps"], rates["climb_mps"])
                z = np.minimum(z, -c)
            if np.isfinite(lift).any():
                up = np.ascontiguousarray(np.maximum(lift, -1e9), dtype=np.float64)
                rate_envelope(t, up, rates["climb_mps"], rates["descent_mps"])
                z = np.maximum(z, up)
            xyz[:, 2] = np.minimum(np.maximum(z, floors[k]), tops[k])


#: Spacing of the points along the ship's track its turn radius is measured through, metres.
TURN_STEP_M = 5.0


def _turn_radius(xy: np.ndarray, step_m: float) -> float:
    """The smallest radius of the circles through three consecutive points ``step_m`` apart
    along a track (linear between its rows), metres (inf when straight)."""
    from fm2plan.core.geometry import arc_length, points_at

    s = arc_length(xy)
    if s[-1] < 2 * step_m:
        return float("inf")
    q = points_at(xy, np.arange(0.0, s[-1], step_m), s)
    a, b, c = q[:-2], q[1:-1], q[2:]
    ab, bc, ca = (np.linalg.norm(u, axis=1) for u in (b - a, c - b, a - c))
    cross = np.abs((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0])
    return float((ab * bc * ca / np.maximum(2.0 * cross, 1e-12)).min())


def _retimed(tr: Track, xyz: np.ndarray, vehicle: str, depth, sea: float) -> Track:
    """``tr`` with new altitudes: its speeds and vertical rates from the new rows."""
    t = np.asarray(tr.t, dtype=np.float64)
    if len(t) > 1:
        vel = np.diff(xyz, axis=0) / np.diff(t)[:, None]
        vel = np.vstack([vel, vel[-1:]])
    else:
        vel = np.zeros((len(t), 3))
    return replace(
        tr,
        xyz=xyz,
        agl=xyz[:, 2] - sea,
        speed_mps=np.linalg.norm(vel, axis=1),
        vz_mps=vel[:, 2].copy(),
        vehicle=vehicle,
        depth_m=None if depth is None else np.asarray(depth, dtype=np.float64),
    )


def search_tracks(tracks, terrain, height_agl_m: float) -> list[Track]:
    """The tracks as the search is measured on them: each member's horizontal path at the
    planning height over the sea surface (the swath of ``coverage.lane_spacing_m`` or the
    mission's sensor, as for the aircraft: an underwater sensor's own range is not modelled)."""
    out = []
    for tr in tracks:
        xyz = np.array(tr.xyz, dtype=np.float64)
        xyz[:, 2] = terrain.height_at(xyz[:, 0], xyz[:, 1]) + float(height_agl_m)
        out.append(replace(tr, xyz=xyz, agl=np.full(len(xyz), float(height_agl_m))))
    return out


def maritime_summary(form: Formation, terrain, mission) -> dict:
    """What the report says of a surface leader's formation: the ship's least distance from the
    coast, each submarine's depth band kept (least and greatest depth, least clearance over the
    seabed) and each vehicle's own speeds and vertical rates, measured from the rows; with the
    checks against the mission's limits.

    The seabed under a row is the bilinear DEM there (``Terrain.seabed``); the coast distance is
    to the nearest planning cell whose DEM is at or above the sea level (an approximation of a
    cell at most).
    """
    from fm2plan.core.gridops import bilinear

    sea = float(terrain.sea_level_m)
    g = terrain.grid
    out: dict = {"sea_level_m": sea, "vehicles": {}}
    checks = {}
    coast = None
    if terrain.seabed is not None:
        land = terrain.seabed >= sea
        if land.any():
            from scipy.ndimage import distance_transform_edt

            coast = distance_transform_edt(~land, sampling=g.cell)
    for k, tr in enumerate(form.tracks):
        xyz = np.asarray(tr.xyz, dtype=np.float64)
        t = np.asarray(tr.t, dtype=np.float64)
        dt = np.diff(t)
        ok = dt > 0
        vel = np.diff(xyz, axis=0)[ok] / dt[ok, None]
        v = {
            "vehicle": tr.vehicle,
            "max_speed_mps": float(np.linalg.norm(vel, axis=1).max(initial=0.0)),
            "max_climb_mps": max(0.0, float(vel[:, 2].max(initial=0.0))),
            "max_descent_mps": max(0.0, float(-vel[:, 2].min(initial=0.0))),
        }
        if k == 0:
            env = mission.flight
            v["limits"] = {"max_speed_mps": env.max_speed_mps, "turn_radius_m": env.turn_radius_m}
            v["max_abs_altitude_from_surface_m"] = float(np.abs(xyz[:, 2] - sea).max(initial=0.0))
            v["min_turn_radius_m"] = _turn_radius(xyz[:, :2], TURN_STEP_M)
            if coast is not None:
                fi, fj = g.xy_to_ij(xyz[:, 0], xyz[:, 1])
                v["min_coast_distance_m"] = float(bilinear(coast, fi, fj).min())
                v["coast_clearance_m"] = mission.surface.coast_clearance_m
                checks["coast_ok"] = bool(v["min_coast_distance_m"] >= mission.surface.coast_clearance_m)
            ok_env = v["max_speed_mps"] <= env.max_speed_mps + 1e-6
        else:
            fv = mission.follower_vehicles[k - 1]
            depth = sea - xyz[:, 2]
            v["min_depth_m"] = float(depth.min())
            v["max_depth_m"] = float(depth.max())
            v["band"] = {"min_depth_m": fv.min_depth_m, "seabed_clearance_m": fv.seabed_clearance_m}
            v["limits"] = {
                "max_speed_mps": fv.max_speed_mps,
                "max_climb_mps": fv.max_climb_mps,
                "max_descent_mps": fv.max_descent_mps,
            }
            band_ok = v["min_depth_m"] >= fv.min_depth_m - 1e-6
            if terrain.seabed is not None:
                fi, fj = g.xy_to_ij(xyz[:, 0], xyz[:, 1])
                v["min_seabed_clearance_m"] = float((xyz[:, 2] - bilinear(terrain.seabed, fi, fj)).min())
                band_ok &= v["min_seabed_clearance_m"] >= fv.seabed_clearance_m - 1e-6
            checks.setdefault("depth_band_ok", True)
            checks["depth_band_ok"] &= bool(band_ok)
            ok_env = (
                v["max_speed_mps"] <= fv.max_speed_mps + 1e-6
                and v["max_climb_mps"] <= fv.max_climb_mps + 1e-6
                and v["max_descent_mps"] <= fv.max_descent_mps + 1e-6
            )
        checks.setdefault("vehicles_envelope_ok", True)
        checks["vehicles_envelope_ok"] &= bool(ok_env)
        out["vehicles"][tr.uav] = v
    out["checks"] = checks
    return out
