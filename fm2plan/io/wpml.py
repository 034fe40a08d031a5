"""DJI WPML route files (``.kmz``) for DJI Pilot 2 and FlightHub 2: one per UAV and sortie.

A WPML file is a zip holding ``wpmz/template.kml`` (the route as DJI Pilot 2 edits it) and
``wpmz/waylines.wpml`` (what the aircraft executes), KML 2.2 documents with DJI's
``http://www.dji.com/wpmz/1.0.2`` elements, as DJI's Cloud API documentation specifies them
("DJI WPML": Overview, Template.kml, Waylines.wpml, Common Elements). Each holds one waypoint
route (``templateType: waypoint``) through the same thinned waypoints as the ``.plan`` and
``.waypoints`` files (:func:`fm2plan.io.outputs._flight_plans`: every planned sample within the
tolerance of the straight legs, the legs clear of the terrain).

Altitudes
---------
The DEM's heights are taken as EGM96 heights (:mod:`fm2plan.inputs.geoid`: what the other flight
plans call AMSL), and every waypoint carries both references DJI defines:

* ``template.kml``: ``wpml:heightMode`` **EGM96**, ``wpml:height`` = the planned altitude ``H``
  (the CSV's ``alt_m``), and ``wpml:ellipsoidHeight`` = ``H + N``, N the EGM96 geoid height above
  the WGS 84 ellipsoid at the waypoint (:func:`fm2plan.inputs.geoid.egm96_undulation_m`);
* ``waylines.wpml``: ``wpml:executeHeightMode`` **WGS84** (ellipsoidal), ``wpml:executeHeight`` =
  ``H + N``: the aircraft flies the GNSS height, not a height above its take-off point, so a
  take-off from another spot than planned changes nothing of the route's altitudes.

Flight
------
* speeds: ``wpml:autoFlightSpeed`` and ``globalTransitionalSpeed`` the cruise speed; each
  waypoint's ``wpml:waypointSpeed`` the straight leg to the next over the planned time between
  them, so each waypoint is reached when the plan (and the rest of the formation) expects it;
  at most :data:`DJI_MAX_SPEED_MPS`;
* heading: ``followWayline`` (the nose, and a fixed camera, along the course);
* turns: ``toPointAndPassWithContinuityCurvature`` with ``useStraightLine`` 1 (flies through each
  waypoint without stopping, the legs as straight as the aircraft can: the legs the terrain check
  passed), each turn started at most ``wpml:waypointTurnDampingDist`` before its waypoint (the
  thinning tolerance, or less than half the shorter leg);
* take-off: ``wpml:takeOffSecurityHeight`` (relative to the take-off point) is the planned climb
  (the first waypoint is its top, above the launch site); ``flyToWaylineMode: safely``. Without a
  launch site the climb is ``flight.min_agl_m`` and the route starts at its first waypoint;
* end: ``wpml:finishAction`` ``goHome`` with ``landing.return: rtl``, ``autoLand`` with ``land``
  (the last waypoint is above the landing site: one is added there, at the altitude of the last,
  when a follower's plan flies level to its ground spot before it descends), ``noAction``
  without a launch site (the plan ends in the air: the pilot takes over);
* ``globalRTHHeight`` (relative to the take-off point): the highest waypoint above the launch
  site, or without one above the lowest ground under the waypoints (a return home is then at
  least as high as the route wherever the UAV took off from); ``exitOnRCLost: goContinue``
  (the route is the deconflicted plan).

The aircraft is declared as a DJI M30T (``droneEnumValue`` 67, sub 1, camera 53): DJI Pilot 2
converts a route to the aircraft it is loaded on. DJI's aircraft are multirotors.

This module imports numpy and the standard library.
"""

from __future__ import annotations

import io
import logging
import math
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Sequence

import numpy as np

from fm2plan.core.model import Track

__all__ = [
    "DJI_MAX_SPEED_MPS",
    "FINISH_ACTIONS",
    "KMZ_FILES",
    "WPML_NS",
    "finish_action",
    "write_wpml_kmz",
    "wpml_documents",
    "wpml_kmz",
]

WPML_NS = "http://www.dji.com/wpmz/1.0.2"
KML_NS = "http://www.opengis.net/kml/2.2"
KMZ_FILES = ("wpmz/template.kml", "wpmz/waylines.wpml")
DJI_MAX_SPEED_MPS = 15.0  # wpml:globalTransitionalSpeed [0, 15]; the enterprise aircraft's route limit
SECURITY_HEIGHT_RANGE_M = (2.0, 1500.0)  # wpml:takeOffSecurityHeight
MIN_SPEED_MPS = 0.1  # wpml:waypointSpeed must be > 0
MIN_TURN_DAMPING_M = 0.01  # wpml:waypointTurnDampingDist must be > 0
DRONE = (67, 1)  # M30T: wpml:droneEnumValue, wpml:droneSubEnumValue
PAYLOAD = (53, 0)  # M30T camera: wpml:payloadEnumValue, wpml:payloadPositionIndex
TURN_MODE = "toPointAndPassWithContinuityCurvature"
HEADING_MODE = "followWayline"
LANDING_SAME_SPOT_M = 1.0  # autoLand: farther than this from the last waypoint, one more above it
FINISH_ACTIONS = {"rtl": "goHome", "land": "autoLand", None: "noAction"}
# a zip entry's time: fixed, so that a plan gives the same bytes every run
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)

log = logging.getLogger(__name__)

ET.register_namespace("", KML_NS)
ET.register_namespace("wpml", WPML_NS)


def finish_action(landing_mode: str | None) -> str:
    """``wpml:finishAction`` for a mission's ``landing.return`` (``rtl``, ``land``; None: the
    plan has no launch site and ends in the air)."""
    try:
        return FINISH_ACTIONS[landing_mode]
    except KeyError:
        raise ValueError(f"landing mode must be rtl, land or None, got {landing_mode!r}") from None


def _num(v: float, nd: int = 2) -> str:
    """A number as WPML writes it: rounded, without trailing zeros."""
    s = f"{round(float(v), nd):.{nd}f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _w(parent, tag: str, text=None):
    e = ET.SubElement(parent, f"{{{WPML_NS}}}{tag}")
    if text is not None:
        e.text = text if isinstance(text, str) else _num(text)
    return e


def _k(parent, tag: str, text: str | None = None):
    e = ET.SubElement(parent, f"{{{KML_NS}}}{tag}")
    if text is not None:
        e.text = text
    return e


def _leg_speeds(xyz: np.ndarray, t: np.ndarray, cruise: float) -> np.ndarray:
    """Speed of each leg from a waypoint to the next: its straight length over the planned time
    (the last waypoint repeats the leg before; one waypoint: the cruise speed), in
    ``[MIN_SPEED_MPS, DJI_MAX_SPEED_MPS]``."""
    if len(xyz) < 2:
        return np.full(len(xyz), min(cruise, DJI_MAX_SPEED_MPS))
    d = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
    dt = np.diff(t)
    v = np.where(dt > 0, d / np.where(dt > 0, dt, 1.0), cruise)
    v = np.r_[v, v[-1]]
    return np.clip(v, MIN_SPEED_MPS, DJI_MAX_SPEED_MPS)


def _turn_damping(xyz: np.ndarray, tolerance_m: float) -> np.ndarray:
    """How far before each waypoint its turn may start: the thinning tolerance, or less than
    half the shorter of its legs (DJI: a leg must be longer than its two turns' distances)."""
    if len(xyz) < 2:
        return np.full(len(xyz), max(tolerance_m, MIN_TURN_DAMPING_M))
    d = np.linalg.norm(np.diff(xyz[:, :2], axis=0), axis=1)
    shorter = np.minimum(np.r_[d[0], d], np.r_[d, d[-1]])
    return np.maximum(np.minimum(tolerance_m, 0.45 * shorter), MIN_TURN_DAMPING_M)


def _mission_config(parent, *, finish: str, security_m: float, speed: float, rth_m: float) -> None:
    mc = _w(parent, "missionConfig")
    _w(mc, "flyToWaylineMode", "safely")
    _w(mc, "finishAction", finish)
    _w(mc, "exitOnRCLost", "goContinue")
    _w(mc, "executeRCLostAction", "goBack")
    _w(mc, "takeOffSecurityHeight", security_m)
    _w(mc, "globalTransitionalSpeed", speed)
    _w(mc, "globalRTHHeight", rth_m)
    di = _w(mc, "droneInfo")
    _w(di, "droneEnumValue", str(DRONE[0]))
    _w(di, "droneSubEnumValue", str(DRONE[1]))
    pi = _w(mc, "payloadInfo")
    _w(pi, "payloadEnumValue", str(PAYLOAD[0]))
    _w(pi, "payloadPositionIndex", str(PAYLOAD[1]))


def _heading(parent, tag: str) -> None:
    hp = _w(parent, tag)
    _w(hp, "waypointHeadingMode", HEADING_MODE)
    _w(hp, "waypointHeadingPathMode", "followBadArc")


def _turn(parent, damping_m: float) -> None:
    tp = _w(parent, "waypointTurnParam")
    _w(tp, "waypointTurnMode", TURN_MODE)
    _w(tp, "waypointTurnDampingDist", damping_m)


def _text(root, comment: str) -> str:
    ET.indent(root, space="  ")
    body = ET.tostring(root, encoding="unicode")
    comment = comment.replace("--", "- -")  # no "--" in an XML comment
    return f'<?xml version="1.0" encoding="UTF-8"?>\n<!-- {comment} -->\n{body}\n'


def wpml_documents(
    track: Track,
    terrain,
    *,
    indices: Sequence[int],
    cruise_speed_mps: float,
    tolerance_m: float,
    home=None,
    takeoff=None,
    landing=None,
    rtl: bool = False,
    min_agl_m: float = 30.0,
    name: str = "",
    sortie: int | None = None,
) -> tuple[str, str]:
    """``template.kml`` and ``waylines.wpml`` of one UAV's route (module notes).

    Parameters
    ----------
    track : Track
    terrain : Terrain
        ``to_lonlat`` and ``height_at`` of the planning grid.
    indices : sequence of int
        The track's rows flown as waypoints, in order (:func:`fm2plan.io.flightplans.thin_waypoints`).
    cruise_speed_mps : float
        ``wpml:autoFlightSpeed`` and the transit speed to the first waypoint.
    tolerance_m : float
        The thinning tolerance: the farthest a turn starts before its waypoint.
    home : (x, y[, z]), optional
        The launch site (metric; z defaults to the surface): take-off height and RTH height are
        measured from it. None: a plan that starts and ends in the air (``noAction``).
    takeoff : (x, y, z), optional
        The top of the climb (the first waypoint): ``takeOffSecurityHeight`` is its height above
        ``home``.
    landing : (x, y[, z]), optional
        Where the UAV lands (``autoLand``); ``rtl``: it returns to ``home`` (``goHome``).
    min_agl_m : float
        The take-off climb without a launch site, metres.
    name, sortie
        Written in the header comment.

    Returns
    -------
    (str, str)
        The two XML documents (UTF-8 text, declaration first).
    """
    from fm2plan.inputs.geoid import GEOID_MODEL, egm96_undulation_m

    idx = np.asarray(indices, dtype=np.int64)
    if idx.ndim != 1 or len(idx) == 0:
        raise ValueError("indices must be a non-empty 1D array")
    xyz = np.asarray(track.xyz, dtype=np.float64)[idx]
    t = np.asarray(track.t, dtype=np.float64)[idx]
    if home is not None and landing is not None and not rtl:
        # autoLand descends where the route ends: a last waypoint above the landing site, at the
        # last one's altitude, as the plan's landing flies level over its ground spot first
        off = math.hypot(float(landing[0]) - xyz[-1, 0], float(landing[1]) - xyz[-1, 1])
        if off > LANDING_SAME_SPOT_M:
            v = (
                float(np.linalg.norm(xyz[-1] - xyz[-2]) / (t[-1] - t[-2]))
                if len(t) > 1 and t[-1] > t[-2]
                else 0.0
            )
            v = min(max(v, 1.0), float(cruise_speed_mps))
            xyz = np.vstack([xyz, [float(landing[0]), float(landing[1]), xyz[-1, 2]]])
            t = np.r_[t, t[-1] + off / v]
    lon, lat = terrain.to_lonlat(xyz[:, 0], xyz[:, 1])
    lon, lat = np.round(np.asarray(lon, float), 7), np.round(np.asarray(lat, float), 7)
    h_geoid = np.round(xyz[:, 2], 2)
    h_ell = np.round(xyz[:, 2] + egm96_undulation_m(lon, lat), 2)
    speed = min(float(cruise_speed_mps), DJI_MAX_SPEED_MPS)
    legs = _leg_speeds(xyz, t, speed)
    damping = _turn_damping(xyz, float(tolerance_m))
    lo, hi = SECURITY_HEIGHT_RANGE_M
    if home is not None:
        hx, hy = float(home[0]), float(home[1])
        hz = float(home[2]) if len(home) > 2 else float(terrain.height_at(hx, hy))
        top = float(takeoff[2]) if takeoff is not None else float(xyz[0, 2])
        security = min(max(top - hz, lo), hi)
        rth = min(max(float(xyz[:, 2].max()) - hz, lo), hi)
        finish = finish_action("rtl" if rtl else "land")
    else:
        security = min(max(float(min_agl_m), lo), hi)
        # the take-off point is the pilot's: from any ground under the route, RTH flies at least
        # as high as the highest waypoint
        ground = float(np.min(terrain.height_at(xyz[:, 0], xyz[:, 1])))
        rth = min(max(float(xyz[:, 2].max()) - ground, lo), hi)
        finish = finish_action(None)
    what = f"{name} {track.uav}" + (f" sortie {sortie}" if sortie is not None else "")
    comment = (
        f"fm2plan: {what.strip()}; {len(xyz)} waypoints. Heights: template.kml wpml:height in "
        f"{GEOID_MODEL} (the DEM's datum: {terrain.vertical_datum}), wpml:ellipsoidHeight and "
        f"waylines.wpml wpml:executeHeight WGS 84 ellipsoidal = height + {GEOID_MODEL} geoid "
        "undulation; metres"
    )

    def config(doc):
        _mission_config(doc, finish=finish, security_m=security, speed=speed, rth_m=rth)

    def point(pm, k):
        pt = _k(pm, "Point")
        _k(pt, "coordinates", f"{lon[k]:.7f},{lat[k]:.7f}")
        _w(pm, "index", str(k))

    # template.kml
    root = ET.Element(f"{{{KML_NS}}}kml")
    doc = _k(root, "Document")
    _w(doc, "author", "fm2plan")
    config(doc)
    folder = _k(doc, "Folder")
    _w(folder, "templateType", "waypoint")
    _w(folder, "templateId", "0")
    cs = _w(folder, "waylineCoordinateSysParam")
    _w(cs, "coordinateMode", "WGS84")
    _w(cs, "heightMode", GEOID_MODEL)
    _w(cs, "positioningType", "GPS")
    _w(folder, "autoFlightSpeed", speed)
    _w(folder, "globalHeight", security)  # relative to take-off; unused (useGlobalHeight 0)
    _w(folder, "gimbalPitchMode", "manual")
    _heading(folder, "globalWaypointHeadingParam")
    _w(folder, "globalWaypointTurnMode", TURN_MODE)
    _w(folder, "globalUseStraightLine", "1")
    for k in range(len(xyz)):
        pm = _k(folder, "Placemark")
        point(pm, k)
        _w(pm, "ellipsoidHeight", float(h_ell[k]))
        _w(pm, "height", float(h_geoid[k]))
        _w(pm, "useGlobalHeight", "0")
        _w(pm, "useGlobalSpeed", "0")
        _w(pm, "waypointSpeed", float(legs[k]))
        _w(pm, "useGlobalHeadingParam", "1")
        _w(pm, "useGlobalTurnParam", "0")
        _turn(pm, float(damping[k]))
        _w(pm, "useStraightLine", "1")
    template = _text(root, comment)

    # waylines.wpml
    root = ET.Element(f"{{{KML_NS}}}kml")
    doc = _k(root, "Document")
    config(doc)
    folder = _k(doc, "Folder")
    _w(folder, "templateId", "0")
    _w(folder, "executeHeightMode", "WGS84")
    _w(folder, "waylineId", "0")
    _w(folder, "autoFlightSpeed", speed)
    for k in range(len(xyz)):
        pm = _k(folder, "Placemark")
        point(pm, k)
        _w(pm, "executeHeight", float(h_ell[k]))
        _w(pm, "waypointSpeed", float(legs[k]))
        _heading(pm, "waypointHeadingParam")
        _turn(pm, float(damping[k]))
        _w(pm, "useStraightLine", "1")
    waylines = _text(root, comment)
    return template, waylines


def wpml_kmz(template: str, waylines: str) -> bytes:
    """The ``.kmz`` (a deflated zip) of the two documents, at :data:`KMZ_FILES`."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for path, text in zip(KMZ_FILES, (template, waylines)):
            info = zipfile.ZipInfo(path, date_time=_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, text.encode("utf-8"))
    return buf.getvalue()


def write_wpml_kmz(job, track: Track, stem: str, indices, extra: dict) -> None:
    """The ``wpml`` format's writer (:mod:`fm2plan.io.formats`): ``<stem>.kmz`` of one UAV's
    sortie through the waypoint rows ``indices``; ``extra``: ``home``, ``takeoff``, ``landing``,
    ``rtl``, ``sortie`` of a sortie, empty for a plan without a launch site."""
    from fm2plan.inputs.geoid import datum_caveat

    m = job.mission
    caveat = datum_caveat(job.terrain.vertical_datum)
    if caveat and stem in ("leader", "leader-sortie1"):  # once per run
        log.warning("%s", caveat)
    template, waylines = wpml_documents(
        track,
        job.terrain,
        indices=indices,
        cruise_speed_mps=m.envelope.cruise_speed_mps,
        tolerance_m=0.5 * m.smoothing.tube_radius_m,
        min_agl_m=m.flight.min_agl_m,
        name=m.name,
        **extra,
    )
    job.put(f"{stem}.kmz", wpml_kmz(template, waylines))
