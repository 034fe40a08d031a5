"""Flight plans for autopilots and SAR tools: QGroundControl ``.plan``, ``QGC WPL 110``
``.waypoints`` (Mission Planner / ArduPilot) and GPX 1.1.

Altitudes are **absolute**: MAVLink frame 0, ``MAV_FRAME_GLOBAL``, altitude above mean sea level,
taken to be the DEM's vertical datum (an EGM96/EGM2008 geoid height for SRTM/Copernicus DEMs, which
is what autopilots mean by AMSL). Given a launch site (``home``), a ``takeoff`` point and a
``landing`` (or ``rtl``), a plan is one sortie as the autopilot flies it: ``NAV_TAKEOFF`` (22),
the ``NAV_WAYPOINT`` (16) items, then ``NAV_LAND`` (21) or ``NAV_RETURN_TO_LAUNCH`` (20); without
them it is the waypoints only, and the operator adds take-off and landing in the ground station.
Under ``coverage.pattern: pos`` a ``DO_CHANGE_SPEED`` (178) precedes the waypoints where the leg's
speed changes (:func:`leg_speeds`), so that each UAV reaches its waypoints when its timeline does
and the formation keeps the shape that was checked.

An autopilot mission holds a bounded number of items (ArduPilot on small boards: a few hundred;
PX4 and QGC more), so trajectories are thinned first with :func:`thin_waypoints` (3D
Douglas–Peucker) at a tolerance no larger than the smoothing tube radius: the straight legs
between the kept waypoints stay within that distance of the planned path.

A surface leader's formation (``flight.vehicle: surface``, :mod:`fm2plan.flight.maritime`) is
written for ArduPilot's boat (the ship, ``MAV_TYPE_SURFACE_BOAT``) and ArduSub (the submarines,
``MAV_TYPE_SUBMARINE``): its waypoints are in ``MAV_FRAME_GLOBAL_RELATIVE_ALT`` (3), metres relative
to home on the sea surface, negative below it (QGroundControl drives ArduSub with negative
altitudes), QGC ``AltitudeMode`` 1 (relative).

This module imports numpy and the standard library.

Size: the three formats share one list of mission items (``_mission_items``) and its altitude
frames; split by format, each would import the others' helpers.
"""

from __future__ import annotations

import codecs
import datetime as _dt
import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from fm2plan.core.model import GROUND, Path3D, Track

__all__ = [
    "MAV_CMD_DO_CHANGE_SPEED",
    "MAV_CMD_NAV_LAND",
    "MAV_CMD_NAV_RETURN_TO_LAUNCH",
    "MAV_CMD_NAV_TAKEOFF",
    "MAV_CMD_NAV_WAYPOINT",
    "MAV_FRAME_GLOBAL",
    "MAV_FRAME_MISSION",
    "QGC_ALTITUDE_MODE_ABSOLUTE",
    "RTL_SAME_SITE_M",
    "TAKEOFF_PITCH_FIXED_WING_DEG",
    "Thinning",
    "gpx",
    "gpx_pieces",
    "iso_time",
    "lat_lon_alt",
    "leg_commands",
    "leg_speeds",
    "parse_epoch",
    "qgc_plan",
    "qgc_wpl",
    "sortie_runs",
    "thin_waypoints",
    "timed_plans",
    "vehicle_type",
    "write_qgc_plan",
    "write_qgc_wpl",
    "write_track_gpx",
]

# MAVLink common.xml, enum MAV_CMD and MAV_FRAME
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_CHANGE_SPEED = 178  # p1 speed type, p2 speed (m/s), p3 throttle (-1: no change)
SPEED_TYPE_AIRSPEED = 0  # DO_CHANGE_SPEED p1 (SPEED_TYPE): a fixed-wing's
SPEED_TYPE_GROUNDSPEED = 1  # a multirotor's
#: A new speed is commanded (``DO_CHANGE_SPEED`` before a waypoint) when the speed in force
#: would reach that waypoint more than this far from its planned time, seconds
#: (:func:`leg_speeds`): every waypoint within it, with few items.
ARRIVAL_TOLERANCE_S = 1.0
#: The slowest speed commanded, m/s (a leg planned slower, a hover in the plan, flies at this; a
#: fixed-wing's slowest is its minimum speed).
MIN_COMMANDED_SPEED_MPS = 0.5
MAV_FRAME_GLOBAL = 0  # global WGS 84 lat/lon, altitude above mean sea level
MAV_FRAME_MISSION = 2  # not a coordinate frame: the item has no position
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3  # altitude relative to home (ArduSub / a boat: to the sea surface)
PRECISION_LAND_MODE_DISABLED = 0  # NAV_LAND param 2 (PRECISION_LAND_MODE)
TAKEOFF_PITCH_FIXED_WING_DEG = 15.0  # QGC MavCmdInfoFixedWing.json, NAV_TAKEOFF param 1 default
RTL_SAME_SITE_M = 1.0  # rtl: farthest a landing may be from home, metres
QGC_ALTITUDE_MODE_ABSOLUTE = 2  # QGroundControlQmlGlobal::AltitudeModeAbsolute (MAV_FRAME_GLOBAL)
QGC_ALTITUDE_MODE_RELATIVE = 1  # QGroundControlQmlGlobal::AltitudeModeRelative (GLOBAL_RELATIVE_ALT)
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_FIXED_WING = 1
MAV_TYPE_QUADROTOR = 2
MAV_TYPE_SURFACE_BOAT = 11
MAV_TYPE_SUBMARINE = 12
_FRAME_NOTE = (
    "altitudes are absolute: MAV_FRAME_GLOBAL (frame 0), metres above mean sea level "
    "in the DEM's vertical datum"
)
_SURFACE_NOTE = (
    "altitudes are relative to the sea surface: MAV_FRAME_GLOBAL_RELATIVE_ALT (frame 3), metres, "
    "negative below it (ArduSub's depths); home is on the surface"
)


# ---------------------------------------------------------------------------------------------
# thinning


class Thinning(NamedTuple):
    """Result of :func:`thin_waypoints`.

    Attributes
    ----------
    indices : ndarray, shape (m,), int64
        Kept vertices, increasing, first and last included.
    tolerance_m : float
        The tolerance actually used, metres.
    fits : bool
        ``m <= max_points``. False means even ``max_tolerance_m`` keeps too many points; the
        indices are then those for ``max_tolerance_m`` (never a looser tolerance).
    """

    indices: np.ndarray
    tolerance_m: float
    fits: bool


def _terrain_arrays(terrain) -> tuple:
    """What the clearance check of :func:`fm2plan._kernels.simplify.douglas_peucker` reads of a
    :class:`~fm2plan.core.terrain.Terrain` (its heights, grid, flat altitude and DEM bounds)."""
    g = terrain.grid
    flat = terrain.flat_height
    h = np.ascontiguousarray(terrain.height, dtype=np.float64)
    bounded = terrain.height_lo is not None
    lo = np.ascontiguousarray(terrain.height_lo if bounded else np.zeros((1, 1)), dtype=np.float64)
    hi = np.ascontiguousarray(terrain.height_hi if bounded else np.zeros((1, 1)), dtype=np.float64)
    return (
        h,
        float(g.x0),
        float(g.y0),
        float(g.cell),
        flat is not None,
        float(flat) if flat is not None else 0.0,
        bounded,
        lo,
        hi,
    )


def thin_waypoints(
    xyz,
    *,
    tolerance_m: float,
    max_points: int,
    max_tolerance_m: float | None = None,
    terrain=None,
    min_agl_m: float = 0.0,
    check_step_m: float | None = None,
    ceiling_agl_m: float | None = None,
) -> Thinning:
    """Keep few vertices of a 3D path so that the straight legs stay close to it.

    Parameters
    ----------
    xyz : array_like, shape (n, 3) (or (n, 2)), float, metres
        The planned path in the planning CRS.
    tolerance_m : float
        Largest allowed distance of any original vertex from the thinned polyline, metres.
    max_points : int
        Largest number of waypoints wanted (>= 2).
    max_tolerance_m : float, optional
        If ``tolerance_m`` keeps more than ``max_points`` vertices, the tolerance is raised, but
        never above this (use the smoothing tube radius). Default: ``tolerance_m`` (no raising).
    terrain : Terrain, optional
        If given, a leg is only accepted when, sampled every ``check_step_m``, it stays at least
        ``min(min_agl_m, lowest AGL of the original vertices it replaces)`` above the ground: a
        straight leg must not cut through a ridge the smooth path flew over.
    min_agl_m : float, default 0
        Clearance asked of the legs when ``terrain`` is given, metres.
    check_step_m : float, optional
        Sampling step of the clearance check; default half a planning cell.
    ceiling_agl_m : float, optional
        With ``terrain``: a leg is also refused where it rises more than this (or the highest
        AGL of the vertices it replaces) above the surface (``airspace.ceiling_agl_m``).

    Returns
    -------
    Thinning
        ``(indices, tolerance_m, fits)``; see :class:`Thinning`.

    Notes
    -----
    1. Douglas–Peucker in 3D with *point-to-segment* distances (not distances to the infinite
       line, which would accept legs that overshoot a hairpin): split the leg i–j at the vertex
       farthest from it until every vertex is within the tolerance (and the leg is clear of the
       terrain). Every original vertex is then within ``tolerance_m`` of the thinned polyline.
       A numba kernel (:func:`fm2plan._kernels.simplify.douglas_peucker`) runs it, the clearance
       check included (the arithmetic of :meth:`Terrain.bounds_at`).
    2. If too many vertices remain, bisect the tolerance in ``[tolerance_m, max_tolerance_m]``
       (to 0.1 %) for the smallest one that keeps at most ``max_points``.
    """
    p = np.asarray(xyz, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"xyz must have shape (n, 3), got {p.shape}")
    if tolerance_m < 0:
        raise ValueError("tolerance_m must be >= 0")
    if max_points < 2:
        raise ValueError("max_points must be >= 2")
    hi = tolerance_m if max_tolerance_m is None else float(max_tolerance_m)
    if hi < tolerance_m:
        raise ValueError("max_tolerance_m must be >= tolerance_m")
    if len(p) <= 2:
        return Thinning(np.arange(len(p), dtype=np.int64), float(tolerance_m), len(p) <= max_points)
    if terrain is not None and p.shape[1] != 3:
        raise ValueError("the terrain clearance check needs (n, 3) points")
    step = (
        check_step_m
        if check_step_m is not None
        else (0.5 * terrain.grid.cell if terrain is not None else 1.0)
    )
    agl = None
    if terrain is not None:
        agl = p[:, 2] - terrain.height_at(p[:, 0], p[:, 1])

    top = math.inf if ceiling_agl_m is None else float(ceiling_agl_m)
    from fm2plan._kernels.simplify import douglas_peucker

    q = np.zeros((len(p), 3))
    q[:, : p.shape[1]] = p  # a 2D path: z = 0 changes no distance
    ground = (
        _terrain_arrays(terrain)
        if terrain is not None
        else (np.zeros((1, 1)), 0.0, 0.0, 1.0, True, 0.0, False, np.zeros((1, 1)), np.zeros((1, 1)))
    )
    agl_k = np.ascontiguousarray(agl if agl is not None else np.zeros(len(p)), dtype=np.float64)
    keep = np.zeros(len(p), dtype=bool)
    stack = np.zeros((len(p), 2), dtype=np.int64)

    def run(tol: float) -> np.ndarray:
        douglas_peucker(
            q,
            float(tol),
            terrain is not None,
            agl_k,
            float(min_agl_m),
            top,
            float(step),
            *ground,
            keep,
            stack,
        )
        return np.flatnonzero(keep).astype(np.int64)

    idx = run(tolerance_m)
    if len(idx) <= max_points:
        return Thinning(idx, float(tolerance_m), True)
    idx_hi = run(hi)
    if len(idx_hi) > max_points:
        return Thinning(idx_hi, hi, False)
    lo, best, best_tol = tolerance_m, idx_hi, hi
    while best_tol - lo > 1e-3 * best_tol + 1e-6 and len(best) < max_points:
        mid = 0.5 * (lo + best_tol)
        cand = run(mid)
        if len(cand) <= max_points:
            best, best_tol = cand, mid
        else:
            lo = mid
    return Thinning(best, float(best_tol), True)


# ---------------------------------------------------------------------------------------------
# plans


def _selected(path, indices) -> tuple[np.ndarray, np.ndarray]:
    xyz = np.asarray(path.xyz, dtype=np.float64)
    idx = np.arange(len(xyz)) if indices is None else np.asarray(indices, dtype=np.int64)
    if idx.ndim != 1 or len(idx) == 0:
        raise ValueError("indices must be a non-empty 1D array")
    if idx.min() < 0 or idx.max() >= len(xyz):
        raise ValueError(f"indices out of range for a path of {len(xyz)} points")
    return xyz[idx], idx


def _metric_point(p, what: str) -> tuple[float, float, float | None]:
    """``(x, y[, z])`` as floats (z None when not given); refuses anything else."""
    try:
        v = [float(c) for c in p]
    except TypeError:
        raise ValueError(f"{what} must be (x, y) or (x, y, z) in metres") from None
    if len(v) not in (2, 3) or not all(math.isfinite(c) for c in v):
        raise ValueError(f"{what} must be (x, y) or (x, y, z) finite metres, got {tuple(p)!r}")
    return v[0], v[1], (v[2] if len(v) == 3 else None)


def _lat_lon(terrain, x: float, y: float, z: float) -> tuple[float, float, float]:
    lon, lat = terrain.to_lonlat([x], [y])
    return (round(float(lat[0]), 7), round(float(lon[0]), 7), round(z, 2))


def _on_ground(terrain, p, what: str) -> tuple[float, float, float]:
    """A ground point ``(x, y[, z])`` as (lat, lon, alt); z defaults to the surface there."""
    x, y, z = _metric_point(p, what)
    return _lat_lon(terrain, x, y, float(terrain.height_at(x, y)) if z is None else z)


def _home(terrain, xyz: np.ndarray, home, below=None) -> tuple[float, float, float]:
    """Home (lat, lon, alt): metric ``(x, y[, z])``, else the ground below ``below`` (the
    take-off point) or below the first waypoint."""
    if home is not None:
        return _on_ground(terrain, home, "home")
    if below is None:
        below = xyz[0]
    x, y = float(below[0]), float(below[1])
    return _lat_lon(terrain, x, y, float(terrain.height_at(x, y)))


def lat_lon_alt(terrain, xyz: np.ndarray) -> list[tuple[float, float, float]]:
    """``(lat, lon, alt)`` of each metric point (n, 3), rounded to 7, 7 and 2 decimals."""
    lon, lat = terrain.to_lonlat(xyz[:, 0], xyz[:, 1])
    return [
        (round(float(b), 7), round(float(a), 7), round(float(z), 2)) for a, b, z in zip(lon, lat, xyz[:, 2])
    ]


def _speed(path, fallback: float | None) -> float:
    if fallback is not None:
        return float(fallback)
    s = getattr(path, "speed_mps", None)
    if s is not None and len(s) and np.isfinite(s).any():
        return round(float(np.nanmax(s)), 3)
    return 5.0


def leg_speeds(
    points: np.ndarray, times: np.ndarray, *, slowest: float = MIN_COMMANDED_SPEED_MPS
) -> np.ndarray:
    """The speeds of :func:`leg_commands` without holds (a fixed-wing's: it cannot hold), m/s."""
    return leg_commands(points, times, slowest=slowest, hold=False)[0]


def leg_commands(
    points: np.ndarray, times: np.ndarray, *, slowest: float = MIN_COMMANDED_SPEED_MPS, hold: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """The speed to command on each leg into the waypoints ``points`` so that each is reached at
    its planned time ``times`` (n,), m/s (NaN for the first waypoint), and with ``hold`` the time
    to hold at each waypoint, s.

    A leg is the straight line between its waypoints: ``points`` (n, 2) for a multirotor, whose
    waypoint speed is horizontal (the climbs and descents at their own rates), (n, 3) for a
    fixed-wing, whose airspeed is along its path. The speed in force is kept while it reaches
    the leg's waypoint within :data:`ARRIVAL_TOLERANCE_S` of its planned time, from the
    departure from the waypoint before as these commands fly it; else the leg is commanded the
    speed that reaches it on time, within ``[slowest, the fastest planned leg's]`` (``slowest``:
    a fixed-wing's minimum speed). A leg planned slower than ``slowest`` (a follower waiting for
    the formation) is reached early: with ``hold`` the UAV then holds there until its planned
    time (``NAV_WAYPOINT`` param 1, which ArduCopter and PX4 honour on a multirotor), else the
    next legs are slowed to the plan. So the arrivals do not drift from the plan: every one is
    within the tolerance (and rounding), with ``hold`` or where the plan's legs are within those
    speeds."""
    p = np.asarray(points, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    n = len(t)
    out = np.full(n, np.nan)
    holds = np.zeros(n)
    if n < 2:
        return out, holds
    d = np.linalg.norm(np.diff(p, axis=0), axis=1)
    dt = np.diff(t)
    planned = np.where(dt > 0, d / np.where(dt > 0, dt, 1.0), 0.0)
    slowest = max(float(slowest), MIN_COMMANDED_SPEED_MPS)
    top = max(float(planned.max()), slowest)
    now, at = None, float(t[0])  # the speed in force, the departure from the waypoint before
    for k in range(1, n):
        if now is None or abs(at + d[k - 1] / now - t[k]) > ARRIVAL_TOLERANCE_S:
            left = float(t[k]) - at
            want = top if left <= 1e-9 else d[k - 1] / left
            now = round(float(np.clip(want, slowest, top)), 2)
        out[k] = now
        at += d[k - 1] / now
        if hold and at < t[k] - ARRIVAL_TOLERANCE_S:
            holds[k] = round(float(t[k]) - at, 1)
            at += holds[k]
    return out, holds


def _speed_items(speeds, speed_type: int) -> dict[int, _Item]:
    """The ``DO_CHANGE_SPEED`` item before each waypoint where ``speeds`` (per waypoint, from
    :func:`leg_speeds`; NaN: none) changes."""
    out = {}
    if speeds is None:
        return out
    now = None
    for k, v in enumerate(np.asarray(speeds, dtype=np.float64)):
        if math.isfinite(v) and v != now:
            out[k] = _Item(
                MAV_CMD_DO_CHANGE_SPEED, MAV_FRAME_MISSION, (speed_type, float(v), -1, 0, 0, 0, 0), False
            )
            now = float(v)
    return out


class _Item(NamedTuple):
    """One mission item, the same for the ``.plan`` and the ``.waypoints`` writer.

    ``params`` are MAVLink params 1..7; ``None`` in params 1..4 is NaN ("use the autopilot's
    default"), written ``null`` in the ``.plan`` and ``0`` in the ``.waypoints`` (see
    :func:`qgc_wpl`). ``located``: whether the item carries a position (QGC then also writes
    ``Altitude``/``AltitudeMode``/``AMSLAltAboveTerrain``).
    """

    command: int
    frame: int
    params: tuple
    located: bool


def _mission_items(
    terrain,
    xyz: np.ndarray,
    *,
    accept_radius_m: float,
    home,
    takeoff,
    landing,
    rtl: bool,
    takeoff_pitch_deg: float | None,
    vehicle_type: int,
    surface_m: float | None = None,
    speeds=None,
    holds=None,
) -> tuple[tuple[float, float, float], list[_Item]]:
    """Home (lat, lon, alt) and the mission items: [TAKEOFF] ([DO_CHANGE_SPEED] WAYPOINT)...
    [LAND | RTL];
    ``surface_m``: the waypoints relative to that altitude (frame 3), home on it; ``speeds``:
    each waypoint's leg speed, a ``DO_CHANGE_SPEED`` before the waypoints where it changes
    (:func:`_speed_items`); ``holds``: each waypoint's hold time (``NAV_WAYPOINT`` param 1), s."""
    items = []
    speed_type = SPEED_TYPE_AIRSPEED if vehicle_type == MAV_TYPE_FIXED_WING else SPEED_TYPE_GROUNDSPEED
    change = _speed_items(speeds, speed_type)
    below = None
    if takeoff is not None:
        x, y, z = _metric_point(takeoff, "takeoff")
        if z is None:
            raise ValueError(
                "takeoff must be (x, y, z): the altitude the climb ends at, metres in the DEM's datum"
            )
        below = (x, y)
        if takeoff_pitch_deg is None:
            takeoff_pitch_deg = TAKEOFF_PITCH_FIXED_WING_DEG if vehicle_type == MAV_TYPE_FIXED_WING else 0.0
        lat, lon, alt = _lat_lon(terrain, x, y, z)
        items.append(
            _Item(
                MAV_CMD_NAV_TAKEOFF,
                MAV_FRAME_GLOBAL,
                (float(takeoff_pitch_deg), 0, 0, None, lat, lon, alt),
                True,
            )
        )
    home_lla = _home(terrain, xyz, home, below)
    frame = MAV_FRAME_GLOBAL
    if surface_m is not None:
        frame = MAV_FRAME_GLOBAL_RELATIVE_ALT
        xyz = np.column_stack([xyz[:, 0], xyz[:, 1], xyz[:, 2] - float(surface_m)])
        home_lla = (home_lla[0], home_lla[1], round(float(surface_m), 2))
    for k, (lat, lon, alt) in enumerate(lat_lon_alt(terrain, xyz)):
        if k in change:
            items.append(change[k])
        wait = 0 if holds is None or not holds[k] > 0 else float(holds[k])
        items.append(
            _Item(
                MAV_CMD_NAV_WAYPOINT,
                frame,
                (wait, float(accept_radius_m), 0, None, lat, lon, alt),
                True,
            )
        )
    if rtl:
        if home is None and takeoff is None:
            raise ValueError("rtl returns to the launch site: give home (or takeoff)")
        if landing is not None:
            hx, hy, _ = _metric_point(home, "home") if home is not None else (below[0], below[1], None)
            lx, ly, _ = _metric_point(landing, "landing")
            if math.hypot(lx - hx, ly - hy) > RTL_SAME_SITE_M:
                raise ValueError(
                    f"rtl lands at the launch site, but landing is "
                    f"{math.hypot(lx - hx, ly - hy):.1f} m from home: drop rtl "
                    "or the landing"
                )
        items.append(_Item(MAV_CMD_NAV_RETURN_TO_LAUNCH, MAV_FRAME_MISSION, (0, 0, 0, 0, 0, 0, 0), False))
    elif landing is not None:
        lat, lon, alt = _on_ground(terrain, landing, "landing")
        items.append(
            _Item(
                MAV_CMD_NAV_LAND,
                MAV_FRAME_GLOBAL,
                (0, PRECISION_LAND_MODE_DISABLED, 0, None, lat, lon, alt),
                True,
            )
        )
    return home_lla, items


def qgc_plan(
    track: Track | Path3D,
    terrain,
    *,
    indices=None,
    home=None,
    takeoff=None,
    landing=None,
    rtl: bool = False,
    takeoff_pitch_deg: float | None = None,
    cruise_speed_mps: float | None = None,
    hover_speed_mps: float | None = None,
    firmware_type: int = MAV_AUTOPILOT_PX4,
    vehicle_type: int = MAV_TYPE_QUADROTOR,
    accept_radius_m: float = 0.0,
    name: str = "",
    sortie: int | None = None,
    surface_m: float | None = None,
    speeds=None,
    holds=None,
) -> dict:
    """A QGroundControl plan (``.plan`` JSON) flying the track's waypoints, optionally from a
    take-off to a landing (or a return to launch).

    Items, in order, each a ``SimpleItem`` with ``autoContinue`` true and ``doJumpId`` 1, 2, ...
    (QGC's sequence numbers; 0 is the planned home, which is not an item):

    1. with ``takeoff``: ``command`` 22 ``MAV_CMD_NAV_TAKEOFF``, ``params`` ``[pitch, 0, 0,
       null, lat, lon, alt]`` at the point the climb ends;
    2. every waypoint: ``command`` 16 ``MAV_CMD_NAV_WAYPOINT``, ``params`` ``[hold_s,
       acceptRadius_m, passRadius_m, yaw, lat, lon, alt]`` = ``[0, accept_radius_m, 0, null,
       ...]``;
    3. with ``rtl``: ``command`` 20 ``MAV_CMD_NAV_RETURN_TO_LAUNCH``, ``frame`` 2
       (``MAV_FRAME_MISSION``), ``params`` all 0; else with ``landing``: ``command`` 21
       ``MAV_CMD_NAV_LAND``, ``params`` ``[abort_alt, land_mode, 0, null, lat, lon, alt]`` =
       ``[0, 0, 0, null, ...]`` with ``alt`` the ground level at the landing site.

    Every located item is in ``frame`` 0 (**MAV_FRAME_GLOBAL: absolute altitude above mean sea
    level**, the DEM's datum; QGC ``AltitudeMode`` 2 = absolute) with ``Altitude`` = param 7 and
    ``AMSLAltAboveTerrain`` null, as the waypoints have always been. A ``null`` yaw is NaN: the
    autopilot keeps its own heading mode. Without ``takeoff``, ``landing`` and ``rtl`` the plan
    is the waypoints only, as before (the operator adds take-off and landing in the ground
    station).

    Parameters
    ----------
    track : Track or Path3D
        The UAV's path; ``xyz`` (n, 3) metres in the planning CRS.
    terrain : Terrain
        For lon/lat conversion, ground heights, and the datum name.
    indices : array_like of int, optional
        Vertices to fly (from :func:`thin_waypoints`), e.g. the airborne part of one sortie
        (transit, survey, return); default all.
    home : (x, y) or (x, y, z), metres, optional
        The launch site, written as ``plannedHomePosition`` ``[lat, lon, alt]`` (alt AMSL,
        default the ground there). Default: the ground below ``takeoff``, else below the first
        waypoint. ``home`` alone adds no item.
    takeoff : (x, y, z), metres, optional
        Where the take-off climb ends, z in the DEM's datum: straight above the launch site for a
        multirotor, the climb-out point for a fixed wing (PX4 flies towards it; ArduPilot uses the
        altitude only). Adds the ``NAV_TAKEOFF`` item first.
    landing : (x, y) or (x, y, z), metres, optional
        The landing site; z defaults to the ground there ("ground level in current frame",
        MAVLink). Adds ``NAV_LAND`` last.
    rtl : bool, default False
        End with ``NAV_RETURN_TO_LAUNCH`` instead of ``NAV_LAND``: the vehicle lands where it was
        armed. Needs ``home`` (or ``takeoff``); a ``landing`` given with it must be within
        :data:`RTL_SAME_SITE_M` of home, else ``ValueError``. Put the planned return leg in
        ``indices``: RTL itself flies straight home at the autopilot's return altitude (ArduPilot
        ``RTL_ALT``, PX4 ``RTL_RETURN_ALT``, relative to home, not to the terrain), and a fixed-wing
        ArduPlane loiters over home instead of landing unless it is set up to autoland.
    takeoff_pitch_deg : float, optional
        Param 1 of ``NAV_TAKEOFF``, the minimum climb pitch (used by ArduPlane and older PX4
        fixed-wing; multirotors ignore it). Default 15° for ``vehicle_type`` 1 (fixed wing,
        QGC's default), else 0.
    cruise_speed_mps, hover_speed_mps : float, optional
        Default: the track's largest ``speed_mps`` (5 m/s for a Path3D).
    firmware_type : int, default 12 (MAV_AUTOPILOT_PX4; 3 = ArduPilot)
    vehicle_type : int, default 2 (MAV_TYPE_QUADROTOR; 1 = fixed wing)
    accept_radius_m : float, default 0 (autopilot default)
    name : str
        Mission name, kept in the ``fm2plan`` foreign member.
    sortie : int, optional
        Sortie number, kept in the ``fm2plan`` foreign member when given.
    speeds : array_like of float, optional
        Per waypoint (of ``indices``), the speed to fly the leg into it, m/s (NaN: none; from
        :func:`leg_speeds`): a ``MAV_CMD_DO_CHANGE_SPEED`` (178, frame 2; p1 the speed type,
        ground speed for a multirotor and airspeed for a fixed-wing, p2 the speed, p3 -1: the
        throttle unchanged) precedes each waypoint where it changes (the first leg with a speed
        always). ArduPilot and PX4 run a DO command once the waypoint before it is
        reached, so it sets the speed of the leg it precedes: each UAV then reaches its
        waypoints about when the plan does, and the formation keeps its shape. None: the
        waypoints only.
    holds : array_like of float, optional
        Per waypoint, the time to hold there, s (``NAV_WAYPOINT`` param 1; from
        :func:`leg_commands`; 0 or None: none).

    Returns
    -------
    dict
        ``fileType: "Plan"``, ``version: 1``, ``groundStation: "fm2plan"``, ``mission`` (version 2),
        empty ``geoFence`` and ``rallyPoints``, and a ``fm2plan`` member stating the altitude frame
        in words (QGC ignores unknown keys); its ``source_indices`` are the waypoint items'.

    Raises
    ------
    ValueError
        Bad ``indices``, points that are not (x, y[, z]) metres, ``takeoff`` without z, ``rtl``
        without a launch site or with a landing elsewhere.

    Notes
    -----
    Why frame 0 for take-off and landing too: the waypoints are absolute (heights over the DEM),
    and one frame for the whole plan keeps ``globalPlanAltitudeMode`` 2 true and lets nothing
    depend on the home altitude the autopilot measures at arming. QGC itself defaults a take-off
    item to relative altitude, but loads and flies either. RTL is in ``MAV_FRAME_MISSION`` (2)
    as QGC writes items without a position: PX4 accepts ``NAV_RETURN_TO_LAUNCH`` only in that
    frame (MAV_MISSION_UNSUPPORTED in a global one), ArduPilot ignores the frame of items
    without a location.

    References
    ----------
    QGroundControl Dev Guide, "Plan File Format" (docs.qgroundcontrol.com, qgc-dev-guide/
    file_formats/plan.html). QGroundControl ``src/MissionManager/MissionItem.cc`` (``save``:
    ``doJumpId`` = sequence number), ``SimpleMissionItem.cc`` (``Altitude``/``AltitudeMode``
    keys only for items with a coordinate; ``MAV_FRAME_MISSION`` for those without),
    ``MavCmdInfoCommon.json`` / ``MavCmdInfoFixedWing.json`` (take-off pitch default 15°).
    MAVLink ``common.xml`` ``MAV_CMD`` 16, 20, 21, 22 (params) and ``MAV_FRAME``. PX4
    ``mavlink_mission.cpp`` ``parse_mavlink_mission_item``; ArduPilot ``AP_Mission.cpp``
    ``mavlink_int_to_mission_cmd`` (TAKEOFF: p1 minimum pitch, "only altitude is used"; LAND: p1
    abort altitude).
    """
    xyz, idx = _selected(track, indices)
    cruise = _speed(track, cruise_speed_mps)
    hover = _speed(track, hover_speed_mps)
    home_lla, mission_items = _mission_items(
        terrain,
        xyz,
        accept_radius_m=accept_radius_m,
        home=home,
        takeoff=takeoff,
        landing=landing,
        rtl=rtl,
        takeoff_pitch_deg=takeoff_pitch_deg,
        vehicle_type=vehicle_type,
        surface_m=surface_m,
        speeds=speeds,
        holds=holds,
    )
    items = []
    for k, it in enumerate(mission_items):
        d = {}
        if it.located:
            mode = QGC_ALTITUDE_MODE_RELATIVE if it.frame == MAV_FRAME_GLOBAL_RELATIVE_ALT else None
            d.update(
                {
                    "AMSLAltAboveTerrain": None,
                    "Altitude": it.params[6],
                    "AltitudeMode": mode or QGC_ALTITUDE_MODE_ABSOLUTE,
                }
            )
        d.update(
            {
                "autoContinue": True,
                "command": it.command,
                "doJumpId": k + 1,
                "frame": it.frame,
                "params": list(it.params),
                "type": "SimpleItem",
            }
        )
        items.append(d)
    uav = getattr(track, "uav", "leader")
    meta = {
        "comment": _FRAME_NOTE,
        "altitude_frame": "MAV_FRAME_GLOBAL",
        "altitudeMode": "absolute",
        "altitude_datum": terrain.vertical_datum,
    }
    if surface_m is not None:
        meta = {
            "comment": _SURFACE_NOTE,
            "altitude_frame": "MAV_FRAME_GLOBAL_RELATIVE_ALT",
            "altitudeMode": "relative",
            "altitude_datum": f"sea surface ({float(surface_m):g} m in {terrain.vertical_datum})",
        }
    meta |= {
        "planning_crs": terrain.grid.crs,
        "uav": uav,
        "name": name,
    }
    if sortie is not None:
        meta["sortie"] = int(sortie)
    meta["source_indices"] = [int(i) for i in idx]
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "fm2plan",
        "mission": {
            "cruiseSpeed": cruise,
            "firmwareType": int(firmware_type),
            "globalPlanAltitudeMode": (
                QGC_ALTITUDE_MODE_ABSOLUTE if surface_m is None else QGC_ALTITUDE_MODE_RELATIVE
            ),
            "hoverSpeed": hover,
            "items": items,
            "plannedHomePosition": list(home_lla),
            "vehicleType": int(vehicle_type),
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
        "fm2plan": meta,
    }


def _wpl_param(v) -> str:
    """Params 1..4 of a ``.waypoints`` row: NaN (``None``) as 0, integers without a point."""
    if v is None:
        return "0"
    v = float(v)
    return str(int(v)) if v.is_integer() else repr(v)


def qgc_wpl(
    track: Track | Path3D,
    terrain,
    *,
    indices=None,
    home=None,
    takeoff=None,
    landing=None,
    rtl: bool = False,
    takeoff_pitch_deg: float | None = None,
    vehicle_type: int = MAV_TYPE_QUADROTOR,
    surface_m: float | None = None,
    speeds=None,
    holds=None,
) -> str:
    """A ``QGC WPL 110`` waypoint file (Mission Planner / ArduPilot), ``\\n`` line ends.

    Line 1 is the header ``QGC WPL 110``; then tab-separated rows
    ``seq current frame command p1 p2 p3 p4 lat lon alt autocontinue``. Row 0 is home as
    Mission Planner writes it (``current`` 1, frame 0, command 16, the launch site; ArduPilot
    replaces it with the position it arms at). Then the same items as :func:`qgc_plan`, seq 1, 2,
    ...: with ``takeoff`` a ``MAV_CMD_NAV_TAKEOFF`` (22) row with p1 the pitch, then the
    ``MAV_CMD_NAV_WAYPOINT`` (16) rows, then ``MAV_CMD_NAV_LAND`` (21) at the landing site or,
    with ``rtl``, ``MAV_CMD_NAV_RETURN_TO_LAUNCH`` (20) in frame 2 (``MAV_FRAME_MISSION``) with
    zeros. Located rows are in frame 0 (**MAV_FRAME_GLOBAL, absolute altitude above mean sea
    level** in the DEM's datum); ``autocontinue`` 1. lat/lon have 7 decimals, altitudes 2.

    A yaw (p4) the ``.plan`` leaves NaN is written 0 here, as Mission Planner writes and parses
    it (the waypoint rows always had 0): ArduPilot stores only p1 of ``NAV_TAKEOFF`` and uses p4
    of ``NAV_LAND`` for its sign only (deep-stall landing). A PX4 vehicle would turn to north on
    a yaw of 0: use the ``.plan`` for PX4.

    Parameters
    ----------
    track : Track or Path3D
    terrain : Terrain
    indices : array_like of int, optional
        Vertices to fly (from :func:`thin_waypoints`); default all.
    home, takeoff, landing, rtl, takeoff_pitch_deg, vehicle_type, surface_m, speeds, holds
        As in :func:`qgc_plan` (``vehicle_type`` picks the default take-off pitch and the
        speed type).

    References
    ----------
    MAVLink "File Formats", Mission Plain-Text File Format (mavlink.io/en/file_formats/);
    pymavlink ``mavwp.MissionItemProtocol._read_waypoints_v110`` (the reader the tests use).
    """
    xyz, _ = _selected(track, indices)
    home_lla, items = _mission_items(
        terrain,
        xyz,
        accept_radius_m=0.0,
        home=home,
        takeoff=takeoff,
        landing=landing,
        rtl=rtl,
        takeoff_pitch_deg=takeoff_pitch_deg,
        vehicle_type=vehicle_type,
        surface_m=surface_m,
        speeds=speeds,
        holds=holds,
    )
    rows = ["QGC WPL 110"]

    def row(seq, current, frame, command, params):
        lat, lon, alt = params[4:]
        return "\t".join(
            [
                str(seq),
                str(current),
                str(frame),
                str(command),
                *(_wpl_param(p) for p in params[:4]),
                f"{lat:.7f}",
                f"{lon:.7f}",
                f"{alt:.2f}",
                "1",
            ]
        )

    rows.append(row(0, 1, MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT, (0, 0, 0, 0, *home_lla)))
    for k, it in enumerate(items):
        rows.append(row(k + 1, 0, it.frame, it.command, it.params))
    return "\n".join(rows) + "\n"


def iso_time(epoch: _dt.datetime, seconds: float) -> str:
    """``epoch`` plus ``seconds`` as ISO 8601 UTC to the millisecond (``...T12:00:00.000Z``)."""
    t = epoch + _dt.timedelta(seconds=float(seconds))
    t = t.astimezone(_dt.UTC)
    return t.strftime("%Y-%m-%dT%H:%M:%S.") + f"{t.microsecond // 1000:03d}Z"


def parse_epoch(epoch: Any) -> _dt.datetime | None:
    """A GPX start time (ISO 8601 string, ``Z`` allowed, or datetime) as an aware datetime
    (naive ones read as UTC); None stays None."""
    if epoch is None:
        return None
    if isinstance(epoch, str):
        epoch = _dt.datetime.fromisoformat(epoch.replace("Z", "+00:00"))
    if not isinstance(epoch, _dt.datetime):
        raise ValueError("epoch must be a datetime or an ISO 8601 string")
    if epoch.tzinfo is None:
        epoch = epoch.replace(tzinfo=_dt.UTC)
    return epoch


def sortie_runs(labels, n: int, uav: str) -> list[tuple[int, int, int]]:
    """``(k, start, stop)`` of each sortie k >= 1 in sample order; each must be one run."""
    lab = np.asarray(labels)
    if lab.shape != (n,):
        raise ValueError(f"sorties of {uav}: {lab.shape} labels for {n} samples")
    if not np.issubdtype(lab.dtype, np.integer):
        if not np.all(np.isfinite(lab)) or not np.all(lab == np.round(lab)):
            raise ValueError(f"sorties of {uav}: labels must be integers")
        lab = lab.astype(np.int64)
    runs = []
    edges = np.flatnonzero(np.diff(lab)) + 1
    for a, b in zip(np.r_[0, edges], np.r_[edges, n]):
        k = int(lab[a])
        if k < 1:
            continue
        if any(r[0] == k for r in runs):
            raise ValueError(f"sorties of {uav}: sortie {k} is not one contiguous run of samples")
        runs.append((k, int(a), int(b)))
    return runs


def gpx(
    tracks: Sequence[Track | Path3D], terrain, *, name: str, epoch=None, sorties: Sequence[Any] | None = None
) -> str:
    """GPX 1.1 with one ``<trk>`` per UAV, or per UAV and sortie (CalTopo, IGT4SAR, QGIS).

    Parameters
    ----------
    tracks : sequence of Track or Path3D
        Each becomes a ``<trk>`` named after its ``uav`` (``leader`` for a Path3D) with one
        ``<trkseg>`` of ``<trkpt lat= lon=>`` (7 decimals) and ``<ele>`` = altitude in the DEM's
        datum (2 decimals).
    terrain : Terrain
    name : str
        ``<metadata><name>``.
    epoch : datetime or ISO 8601 str, optional
        Launch time. Only if given, each point of a Track gets ``<time>`` = epoch + ``t`` (UTC,
        milliseconds). Never the wall clock, so the file is reproducible.
    sorties : sequence of array_like of int, optional
        One per track: shape (n,), the sortie number of each sample (the CSV's ``sortie``
        column); samples numbered 0 or less are left out (e.g. ground time between sorties).
        Each sortie k must be one contiguous run of samples and becomes its own ``<trk>`` named
        ``<uav> sortie <k>``, in sample order. Default: one ``<trk>`` per track, as before.

    Returns
    -------
    str, UTF-8 XML with a declaration, ``\\n`` line ends.

    Raises
    ------
    ValueError
        A bad ``epoch``; ``sorties`` not one label array of the track's length per track, or a
        sortie split in two runs.
    """
    return "".join(
        p if isinstance(p, str) else codecs.ascii_decode(p)[0]
        for p in gpx_pieces(tracks, terrain, name=name, epoch=epoch, sorties=sorties)
    )


def gpx_pieces(
    tracks: Sequence[Track | Path3D], terrain, *, name: str, epoch=None, sorties: Sequence[Any] | None = None
):
    """:func:`gpx`'s text as a sequence of pieces, to be written in order: ``str`` (UTF-8) or
    ASCII bytes (``uint8`` arrays: the points, as they are written, not decoded)."""
    ep = parse_epoch(epoch)
    tracks = list(tracks)
    if sorties is not None and len(sorties) != len(tracks):
        raise ValueError(f"sorties: {len(sorties)} label arrays for {len(tracks)} tracks")
    root = ET.Element(
        "gpx", {"version": "1.1", "creator": "fm2plan", "xmlns": "http://www.topografix.com/GPX/1/1"}
    )
    meta = ET.SubElement(root, "metadata")
    ET.SubElement(meta, "name").text = name
    ET.SubElement(
        meta, "desc"
    ).text = f"ele: altitude in the DEM's vertical datum ({terrain.vertical_datum}), metres"
    segments: list = []  # the <trkpt> text of each <trkseg>, in order
    for k, tr in enumerate(tracks):
        uav = getattr(tr, "uav", "leader" if k == 0 else f"path-{k}")
        xyz = np.asarray(tr.xyz, dtype=np.float64)
        t = getattr(tr, "t", None)
        if sorties is None:
            runs = [(None, 0, len(xyz))]
        else:
            runs = sortie_runs(sorties[k], len(xyz), uav)
        text, ends = _trkpts(terrain, xyz, t if ep is not None else None, ep)
        for s, a, b in runs:
            trk = ET.SubElement(root, "trk")
            ET.SubElement(trk, "name").text = uav if s is None else f"{uav} sortie {s}"
            seg = ET.SubElement(trk, "trkseg")
            if b > a:  # placeholder, replaced by the points after serialising
                seg.text = f"\0{len(segments)}\0"
                segments.append(text[ends[a - 1] if a else 0 : ends[b - 1]])
    ET.indent(root, space="  ")
    pieces = re.split("\0([0-9]+)\0", ET.tostring(root, encoding="unicode"))
    if [int(i) for i in pieces[1::2]] != list(range(len(segments))):
        raise ValueError("a track name holds NUL characters")
    yield '<?xml version="1.0" encoding="UTF-8"?>\n'
    for k in range(len(segments)):
        yield pieces[2 * k]
        yield segments[k]
        yield "\n    "
    yield pieces[-1] + "\n"


def _trkpts(terrain, xyz: np.ndarray, t, ep) -> tuple[np.ndarray | str, np.ndarray]:
    """The ``<trkpt>`` elements of every sample as ElementTree indents them inside a
    ``<trkseg>`` (each starting with its line break; ASCII bytes, or a str for the per-point
    path), and the offset just after each one.

    The numbers are written in one pass (:func:`fm2plan.io.tables.text_rows`) with the digits of
    ``f"{round(v, 7):.7f}"`` (``round`` is correctly rounded, so these are ``"%.7f" % v``'s);
    non-finite values take the per-point path, which gives the same text.
    """
    from fm2plan.io.tables import fixed_digits, text_rows

    n = len(xyz)
    if n == 0:
        return "", np.zeros(0, np.int64)
    lon, lat = terrain.to_lonlat(xyz[:, 0], xyz[:, 1])
    times = None
    if t is not None:
        times = np.array([iso_time(ep, v).encode() for v in np.asarray(t, float)[:n]])
        times = times.view(np.uint8).reshape(n, -1)
    digits = [fixed_digits(lat, 7), fixed_digits(lon, 7), fixed_digits(xyz[:, 2], 2)]
    if any(d is None for d in digits):
        return _trkpts_plain(lat, lon, xyz[:, 2], times)
    parts = [
        b'\n      <trkpt lat="',
        digits[0],
        b'" lon="',
        digits[1],
        b'">\n        <ele>',
        digits[2],
        b"</ele>",
    ]
    if times is not None:
        parts += [b"\n        <time>", times, b"</time>"]
    parts.append(b"\n      </trkpt>")
    return text_rows(parts, n)


def _trkpts_plain(lat, lon, alt, times) -> tuple[str, np.ndarray]:
    """:func:`_trkpts` one point at a time (non-finite values: ``nan``, ``inf``)."""
    rows = []
    for j in range(len(lat)):
        row = (
            f'\n      <trkpt lat="{round(float(lat[j]), 7):.7f}" '
            f'lon="{round(float(lon[j]), 7):.7f}">\n        '
            f"<ele>{round(float(alt[j]), 2):.2f}</ele>"
        )
        if times is not None:
            row += "\n        <time>" + times[j].tobytes().rstrip(b"\0").decode() + "</time>"
        rows.append(row + "\n      </trkpt>")
    return "".join(rows), np.cumsum([len(r) for r in rows]).astype(np.int64)


def vehicle_type(envelope, track: Track | None = None) -> int:
    """The MAVLink vehicle type of the flight plans: fixed wing or quadrotor; a surface leader's
    formation: a boat (the ship) or a submarine (ArduSub)."""
    kind = getattr(track, "vehicle", None)
    if kind == "surface":
        return MAV_TYPE_SURFACE_BOAT
    if kind == "underwater":
        return MAV_TYPE_SUBMARINE
    return MAV_TYPE_FIXED_WING if envelope.fixed_wing else MAV_TYPE_QUADROTOR


def _marine(job, track: Track) -> dict:
    """The keywords of a ship's or a submarine's plan: altitudes relative to the sea surface,
    ArduPilot (ArduRover boat, ArduSub) firmware."""
    if getattr(track, "vehicle", None) not in ("surface", "underwater"):
        return {}
    return {"surface_m": float(job.terrain.sea_level_m)}


def write_track_gpx(job, track: Track) -> None:
    """The ``gpx`` format's writer (:mod:`fm2plan.io.formats`): ``<uav>.gpx`` of one track, one
    GPX track per sortie (the ground rows labelled 0), into the job's staging folder."""
    labels = None
    if track.sortie is not None:
        labels = [np.where(track.phase == GROUND, 0, track.sortie)]
    job.put(
        f"{track.uav}.gpx",
        *gpx_pieces([track], job.terrain, name=f"{job.mission.name} {track.uav}", sorties=labels),
    )


def timed_plans(mission, track) -> bool:
    """Whether a UAV's ``.plan`` and ``.waypoints`` command its legs' planned speeds
    (:func:`qgc_plan` ``speeds``): under ``coverage.pattern: pos``, so that each UAV flies its
    legs when the plan does (the paper pattern keeps the waypoints only, the bytes of before; a
    ship's and its submarines' plans keep theirs). Such a plan holds up to one
    ``DO_CHANGE_SPEED`` per waypoint: the writer (``fm2plan.io.outputs``) keeps half the
    waypoints."""
    return mission.coverage.pattern == "pos" and getattr(track, "vehicle", None) not in (
        "surface",
        "underwater",
    )


def _timed(job, track: Track, indices) -> dict:
    """The leg speeds and the hold times ``track``'s plan commands (:func:`leg_commands`), as
    the writers' keywords; none where it commands none (:func:`timed_plans`)."""
    if not timed_plans(job.mission, track) or getattr(track, "t", None) is None:
        return {}
    xyz, idx = _selected(track, indices)
    t = np.asarray(track.t, dtype=np.float64)[idx]
    env = job.mission.envelope
    if env.fixed_wing:  # its airspeed: along the path, never under its minimum; it cannot hold
        return {"speeds": leg_speeds(xyz, t, slowest=env.min_speed_mps)}
    speeds, holds = leg_commands(xyz[:, :2], t)
    return {"speeds": speeds, "holds": holds}


def write_qgc_plan(job, track: Track, stem: str, indices, extra: dict) -> None:
    """The ``plan`` format's writer (:mod:`fm2plan.io.formats`): ``<stem>.plan`` (QGC JSON,
    :func:`qgc_plan`) of one UAV's sortie through the waypoint rows ``indices``; ``extra``:
    ``home``, ``takeoff``, ``landing``, ``rtl``, ``sortie`` of a sortie, empty otherwise."""
    from fm2plan.io import geojson

    env = job.mission.envelope
    marine = _marine(job, track)
    if marine:
        marine["firmware_type"] = MAV_AUTOPILOT_ARDUPILOTMEGA
    plan = qgc_plan(
        track,
        job.terrain,
        indices=indices,
        name=job.mission.name,
        cruise_speed_mps=env.cruise_speed_mps,
        vehicle_type=vehicle_type(env, track),
        **_timed(job, track, indices),
        **extra,
        **marine,
    )
    job.put(f"{stem}.plan", geojson.dumps(plan, indent=2))


def write_qgc_wpl(job, track: Track, stem: str, indices, extra: dict) -> None:
    """The ``waypoints`` format's writer (:mod:`fm2plan.io.formats`): ``<stem>.waypoints``
    (QGC WPL 110, :func:`qgc_wpl`), as :func:`write_qgc_plan` (the sortie number aside)."""
    wpl = {k: v for k, v in extra.items() if k != "sortie"}
    job.put(
        f"{stem}.waypoints",
        qgc_wpl(
            track,
            job.terrain,
            indices=indices,
            vehicle_type=vehicle_type(job.mission.envelope, track),
            **_timed(job, track, indices),
            **wpl,
            **_marine(job, track),
        ),
    )
