"""Flight plans for autopilots and SAR tools: QGroundControl ``.plan``, ``QGC WPL 110``
``.waypoints`` (Mission Planner / ArduPilot) and GPX 1.1.

Altitudes are **absolute**: MAVLink frame 0, ``MAV_FRAME_GLOBAL``, altitude above mean sea level,
taken to be the DEM's vertical datum (an EGM96/EGM2008 geoid height for SRTM/Copernicus DEMs, which
is what autopilots mean by AMSL). No takeoff, landing or return item is added: the operator adds
them in the ground station for the actual launch site.

An autopilot mission holds a bounded number of items (ArduPilot on small boards: a few hundred;
PX4 and QGC more), so trajectories are thinned first with :func:`thin_waypoints` (3D
Douglas–Peucker) at a tolerance no larger than the smoothing tube radius: the straight legs
between the kept waypoints stay within that distance of the planned path.

This module imports numpy and the standard library.
"""

from __future__ import annotations

import datetime as _dt
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ..model import Path3D, Track

__all__ = ["MAV_CMD_NAV_WAYPOINT", "MAV_FRAME_GLOBAL", "QGC_ALTITUDE_MODE_ABSOLUTE", "Thinning",
           "gpx", "qgc_plan", "qgc_wpl", "thin_waypoints"]

MAV_CMD_NAV_WAYPOINT = 16
MAV_FRAME_GLOBAL = 0             # global WGS 84 lat/lon, altitude above mean sea level
QGC_ALTITUDE_MODE_ABSOLUTE = 2   # QGroundControlQmlGlobal::AltitudeModeAbsolute (MAV_FRAME_GLOBAL)
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_FIXED_WING = 1
MAV_TYPE_QUADROTOR = 2
_FRAME_NOTE = ("altitudes are absolute: MAV_FRAME_GLOBAL (frame 0), metres above mean sea level "
               "in the DEM's vertical datum")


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


def _segment_distances(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances of points ``p`` (k, d) to the segment ``a``–``b``."""
    d = b - a
    dd = float(d @ d)
    if dd == 0.0:
        return np.linalg.norm(p - a, axis=1)
    t = np.clip((p - a) @ d / dd, 0.0, 1.0)
    return np.linalg.norm(p - a - t[:, None] * d, axis=1)


def _clear(terrain, a: np.ndarray, b: np.ndarray, floor_m: float, step_m: float,
           ceiling_m: float = math.inf) -> bool:
    """Whether the straight leg a–b stays at least ``floor_m`` above the surface and at most
    ``ceiling_m`` above it (:meth:`Terrain.bounds_at`: the highest and the lowest it can be)."""
    n = max(int(math.ceil(np.linalg.norm(b[:2] - a[:2]) / step_m)), 1)
    s = np.linspace(0.0, 1.0, n + 1)
    q = a[None, :] + s[:, None] * (b - a)[None, :]
    lo, hi = terrain.bounds_at(q[:, 0], q[:, 1])
    return bool((q[:, 2] - hi).min() >= floor_m - 1e-6 and (q[:, 2] - lo).max() <= ceiling_m + 1e-6)


def _douglas_peucker(p: np.ndarray, tol: float, terrain, min_agl_m: float, agl: np.ndarray | None,
                     step_m: float, ceiling_m: float = math.inf) -> np.ndarray:
    n = len(p)
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        dist = _segment_distances(p[i + 1:j], p[i], p[j])
        k = int(np.argmax(dist))
        ok = dist[k] <= tol
        if ok and terrain is not None:
            floor = min_agl_m if agl is None else min(min_agl_m, float(agl[i:j + 1].min()))
            top = ceiling_m if agl is None else max(ceiling_m, float(agl[i:j + 1].max()))
            ok = _clear(terrain, p[i], p[j], floor, step_m, top)
            if not ok and dist[k] == 0.0:
                k = (j - i) // 2 - 1
        if ok:
            continue
        m = i + 1 + k
        keep[m] = True
        stack.append((i, m))
        stack.append((m, j))
    return np.flatnonzero(keep).astype(np.int64)


def thin_waypoints(xyz, *, tolerance_m: float, max_points: int,
                   max_tolerance_m: float | None = None, terrain=None, min_agl_m: float = 0.0,
                   check_step_m: float | None = None,
                   ceiling_agl_m: float | None = None) -> Thinning:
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
    step = check_step_m if check_step_m is not None else (
        0.5 * terrain.grid.cell if terrain is not None else 1.0)
    agl = None
    if terrain is not None:
        agl = p[:, 2] - terrain.height_at(p[:, 0], p[:, 1])

    top = math.inf if ceiling_agl_m is None else float(ceiling_agl_m)

    def run(tol: float) -> np.ndarray:
        return _douglas_peucker(p, tol, terrain, min_agl_m, agl, step, top)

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


def _home(terrain, xyz: np.ndarray, home) -> tuple[float, float, float]:
    """Home (lat, lon, alt): metric ``(x, y[, z])`` or the ground below the first point."""
    if home is None:
        x, y = float(xyz[0, 0]), float(xyz[0, 1])
        z = float(terrain.height_at(x, y))
    else:
        x, y = float(home[0]), float(home[1])
        z = float(home[2]) if len(home) > 2 else float(terrain.height_at(x, y))
    lon, lat = terrain.to_lonlat([x], [y])
    return (round(float(lat[0]), 7), round(float(lon[0]), 7), round(z, 2))


def _lat_lon_alt(terrain, xyz: np.ndarray) -> list[tuple[float, float, float]]:
    lon, lat = terrain.to_lonlat(xyz[:, 0], xyz[:, 1])
    return [(round(float(b), 7), round(float(a), 7), round(float(z), 2))
            for a, b, z in zip(lon, lat, xyz[:, 2])]


def _speed(path, fallback: float | None) -> float:
    if fallback is not None:
        return float(fallback)
    s = getattr(path, "speed_mps", None)
    if s is not None and len(s) and np.isfinite(s).any():
        return round(float(np.nanmax(s)), 3)
    return 5.0


def qgc_plan(track: Track | Path3D, terrain, *, indices=None, home=None,
             cruise_speed_mps: float | None = None, hover_speed_mps: float | None = None,
             firmware_type: int = MAV_AUTOPILOT_PX4, vehicle_type: int = MAV_TYPE_QUADROTOR,
             accept_radius_m: float = 0.0, name: str = "") -> dict:
    """A QGroundControl plan (``.plan`` JSON) flying the track's waypoints.

    Every waypoint is a ``SimpleItem`` with ``command`` 16 (``MAV_CMD_NAV_WAYPOINT``) in
    ``frame`` 0 (**MAV_FRAME_GLOBAL: absolute altitude above mean sea level**, the DEM's datum;
    QGC ``AltitudeMode`` 2 = absolute) and ``params`` ``[hold_s, acceptRadius_m, passRadius_m,
    yaw, lat, lon, alt]`` with yaw ``null`` (keep heading as the autopilot decides).

    Parameters
    ----------
    track : Track or Path3D
        The UAV's path; ``xyz`` (n, 3) metres in the planning CRS.
    terrain : Terrain
        For lon/lat conversion, ground height at home, and the datum name.
    indices : array_like of int, optional
        Vertices to fly (from :func:`thin_waypoints`); default all.
    home : (x, y) or (x, y, z), metres, optional
        Planned home position in the planning CRS; default the ground below the first waypoint.
    cruise_speed_mps, hover_speed_mps : float, optional
        Default: the track's largest ``speed_mps`` (5 m/s for a Path3D).
    firmware_type : int, default 12 (MAV_AUTOPILOT_PX4; 3 = ArduPilot)
    vehicle_type : int, default 2 (MAV_TYPE_QUADROTOR; 1 = fixed wing)
    accept_radius_m : float, default 0 (autopilot default)
    name : str
        Mission name, kept in the ``fm2plan`` foreign member.

    Returns
    -------
    dict
        ``fileType: "Plan"``, ``version: 1``, ``groundStation: "fm2plan"``, ``mission`` (version 2),
        empty ``geoFence`` and ``rallyPoints``, and a ``fm2plan`` member stating the altitude frame
        in words (QGC ignores unknown keys).
    """
    xyz, idx = _selected(track, indices)
    cruise = _speed(track, cruise_speed_mps)
    hover = _speed(track, hover_speed_mps)
    items = []
    for k, (lat, lon, alt) in enumerate(_lat_lon_alt(terrain, xyz)):
        items.append({
            "AMSLAltAboveTerrain": None,
            "Altitude": alt,
            "AltitudeMode": QGC_ALTITUDE_MODE_ABSOLUTE,
            "autoContinue": True,
            "command": MAV_CMD_NAV_WAYPOINT,
            "doJumpId": k + 1,
            "frame": MAV_FRAME_GLOBAL,
            "params": [0, float(accept_radius_m), 0, None, lat, lon, alt],
            "type": "SimpleItem",
        })
    uav = getattr(track, "uav", "leader")
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "fm2plan",
        "mission": {
            "cruiseSpeed": cruise,
            "firmwareType": int(firmware_type),
            "globalPlanAltitudeMode": QGC_ALTITUDE_MODE_ABSOLUTE,
            "hoverSpeed": hover,
            "items": items,
            "plannedHomePosition": list(_home(terrain, xyz, home)),
            "vehicleType": int(vehicle_type),
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
        "fm2plan": {"comment": _FRAME_NOTE, "altitude_frame": "MAV_FRAME_GLOBAL",
                    "altitudeMode": "absolute", "altitude_datum": terrain.vertical_datum,
                    "planning_crs": terrain.grid.crs, "uav": uav, "name": name,
                    "source_indices": [int(i) for i in idx]},
    }


def qgc_wpl(track: Track | Path3D, terrain, *, indices=None, home=None) -> str:
    """A ``QGC WPL 110`` waypoint file (Mission Planner / ArduPilot), ``\\n`` line ends.

    Line 1 is the header ``QGC WPL 110``; then tab-separated rows
    ``seq current frame command p1 p2 p3 p4 lat lon alt autocontinue``. Row 0 is home
    (``current`` 1, the ground below the first waypoint unless ``home`` is given); rows 1..m are
    ``MAV_CMD_NAV_WAYPOINT`` (16) in frame 0 (**MAV_FRAME_GLOBAL, absolute altitude above mean sea
    level** in the DEM's datum). lat/lon have 7 decimals, altitudes 2.

    Parameters
    ----------
    track : Track or Path3D
    terrain : Terrain
    indices : array_like of int, optional
        Vertices to fly (from :func:`thin_waypoints`); default all.
    home : (x, y) or (x, y, z), metres, optional
        Home in the planning CRS.
    """
    xyz, _ = _selected(track, indices)
    rows = ["QGC WPL 110"]

    def row(seq, current, lat, lon, alt):
        return "\t".join([str(seq), str(current), str(MAV_FRAME_GLOBAL), str(MAV_CMD_NAV_WAYPOINT),
                          "0", "0", "0", "0", f"{lat:.7f}", f"{lon:.7f}", f"{alt:.2f}", "1"])

    rows.append(row(0, 1, *_home(terrain, xyz, home)))
    for k, (lat, lon, alt) in enumerate(_lat_lon_alt(terrain, xyz)):
        rows.append(row(k + 1, 0, lat, lon, alt))
    return "\n".join(rows) + "\n"


def _iso(epoch: _dt.datetime, seconds: float) -> str:
    t = epoch + _dt.timedelta(seconds=float(seconds))
    t = t.astimezone(_dt.timezone.utc)
    return t.strftime("%Y-%m-%dT%H:%M:%S.") + f"{t.microsecond // 1000:03d}Z"


def _epoch(epoch: Any) -> _dt.datetime | None:
    if epoch is None:
        return None
    if isinstance(epoch, str):
        epoch = _dt.datetime.fromisoformat(epoch.replace("Z", "+00:00"))
    if not isinstance(epoch, _dt.datetime):
        raise ValueError("epoch must be a datetime or an ISO 8601 string")
    if epoch.tzinfo is None:
        epoch = epoch.replace(tzinfo=_dt.timezone.utc)
    return epoch


def gpx(tracks: Sequence[Track | Path3D], terrain, *, name: str, epoch=None) -> str:
    """GPX 1.1 with one ``<trk>`` per UAV (CalTopo, IGT4SAR, QGIS).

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

    Returns
    -------
    str, UTF-8 XML with a declaration, ``\\n`` line ends.
    """
    ep = _epoch(epoch)
    root = ET.Element("gpx", {"version": "1.1", "creator": "fm2plan",
                              "xmlns": "http://www.topografix.com/GPX/1/1"})
    meta = ET.SubElement(root, "metadata")
    ET.SubElement(meta, "name").text = name
    ET.SubElement(meta, "desc").text = ("ele: altitude in the DEM's vertical datum "
                                        f"({terrain.vertical_datum}), metres")
    for k, tr in enumerate(tracks):
        uav = getattr(tr, "uav", "leader" if k == 0 else f"path-{k}")
        trk = ET.SubElement(root, "trk")
        ET.SubElement(trk, "name").text = uav
        seg = ET.SubElement(trk, "trkseg")
        xyz = np.asarray(tr.xyz, dtype=np.float64)
        t = getattr(tr, "t", None)
        for j, (lat, lon, alt) in enumerate(_lat_lon_alt(terrain, xyz)):
            pt = ET.SubElement(seg, "trkpt", {"lat": f"{lat:.7f}", "lon": f"{lon:.7f}"})
            ET.SubElement(pt, "ele").text = f"{alt:.2f}"
            if ep is not None and t is not None:
                ET.SubElement(pt, "time").text = _iso(ep, t[j])
    ET.indent(root, space="  ")
    body = ET.tostring(root, encoding="unicode")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + body + "\n"
