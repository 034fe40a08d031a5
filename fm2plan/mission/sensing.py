"""The sensor a mission describes, its lane width, and the formation's lanes under each pattern.

:func:`sensor_for` turns the ``sensor`` / ``coverage`` sections into one of the sensors of
:mod:`fm2plan.core.sensors`; :func:`lane_spacing_of` is the lane width of one UAV. Under
``coverage.pattern: pos`` the formation sweeps as one wide sensor: :func:`abreast_offsets` puts
the built-in shapes' followers side by side at whole lane widths across the track, and
:func:`route_spacing_of` is the spacing of the formation's own lanes, as many lane widths as
the UAVs it flies abreast (:func:`abreast_columns`).
"""

from __future__ import annotations

import logging
import math

from fm2plan.core.sensors import (
    DEFAULT_LANE_SPACING_M,
    CameraSensor,
    FootprintSensor,
    Sensor,
    SwathSensor,
    SweepWidthSensor,
)

log = logging.getLogger(__name__)

__all__ = ["abreast_columns", "abreast_offsets", "lane_spacing_of", "route_spacing_of", "sensor_for"]

_COLUMN_TOL = 1e-6  # relative: two lateral offsets this close are one column
#: The formation's lanes under ``coverage.pattern: pos`` are this share of ``N w`` apart: the
#: UAVs' swaths tile the ground with the sensor's own overlap (``w``, the lane width, already
#: holds it). It was 0.9 while the followers flew their slots shrunk toward the leader over
#: terrain (0.9 of their offset at the median on the demo); they now hold the whole offset on the
#: straight parts, and at 0.9 the new ground per metre of the demo's lanes was 0.89 N w
#: (decisions.md).
ABREAST_SPACING = 1.0


def sensor_for(mission) -> Sensor:
    """The detection sensor of a mission.

    Parameters
    ----------
    mission : fm2plan.mission.Mission
        Its ``sensor`` section (``kind``: ``swath``, ``camera`` or ``sweep_width``); a ``swath``
        is the footprint of ``coverage.sensor`` when that is given, else a definite range as wide
        as the lanes.

    Returns
    -------
    Sensor
    """
    s = mission.sensor
    if s.kind == "camera":
        return CameraSensor(
            hfov_deg=s.hfov_deg,
            image_px=s.image_px,
            target_size_m=s.target_size_m,
            min_px=s.min_px,
            p_detect=s.p_detect,
        )
    if s.kind == "sweep_width":
        return SweepWidthSensor(sweep_width_m=s.sweep_width_m, law=s.law)
    c = mission.coverage
    if c.sensor is not None:
        return FootprintSensor(fov_deg=c.sensor.fov_deg, overlap=c.sensor.overlap)
    return SwathSensor(width_m=lane_spacing_of(mission))


def lane_spacing_of(mission) -> float:
    """The mission's lane spacing, metres: ``coverage.lane_spacing_m`` when given, else the lanes
    of its sensor at ``flight.height_agl_m`` (a camera's detection width, a sweep width, the
    footprint × (1 − overlap) of ``coverage.sensor``), else the swath default.

    Parameters
    ----------
    mission : fm2plan.mission.Mission
    """
    c = mission.coverage
    if c.lane_spacing_m is not None:
        return c.lane_spacing_m
    if mission.sensor.kind != "swath" or c.sensor is not None:
        return sensor_for(mission).lane_spacing_m(mission.flight.height_agl_m)
    return DEFAULT_LANE_SPACING_M


def abreast_offsets(
    shape: str, spacing_m: float, lane_m: float, *, level: bool = True
) -> tuple[tuple[float, float, float], ...]:
    """The built-in shapes' followers under ``coverage.pattern: pos``: their ``back`` kept, their
    ``right`` offset moved to a whole number of lane widths, so that every UAV flies its own lane
    of the formation's sweep, and (``level``) all of them at the flight height: each UAV's lane
    is as wide as the spacing assumes only at that height over its ground (a camera's footprint
    shrinks with its height), and a pyramid's followers flown ``spacing_m / 2`` below the leader
    would sit at the minimum height over rough ground, where the shape collapses (rugged
    mountain missions: the pyramid at 0.30 of its shape 99 % of the time, a final POS of 0.58
    against 0.89 level). ``level`` False (a surface leader: the pyramid's ``up`` offsets are its
    submarines' depths) keeps the ``up`` offsets.

    Parameters
    ----------
    shape : str
        ``formation.shape``; ``leader-only``, ``line`` (no lateral spread) and ``custom`` (the
        user's slots) are returned as they are (empty here: the caller keeps its own).
    spacing_m : float, metres
        ``formation.spacing_m`` (the ``back`` and ``up`` offsets).
    lane_m : float, metres
        One UAV's lane width (:func:`lane_spacing_of`).
    level : bool
        The followers' ``up`` offsets 0 (aerial formations), else the shape's.

    Returns
    -------
    tuple of (back, right, up), metres: ``triangle`` at ``right = ±w``; ``pyramid`` with its
    front pair at ``±w`` and its rear pair at ``±2w`` (five UAVs abreast).
    """
    s, w = float(spacing_m), float(lane_m)
    if shape == "triangle":
        back = s * math.cos(math.radians(30.0))
        return ((back, -w, 0.0), (back, w, 0.0))
    if shape == "pyramid":
        h = s / 2
        u = 0.0 if level else -h
        return ((h, -w, u), (h, w, u), (s + h, -2 * w, u), (s + h, 2 * w, u))
    return ()


def abreast_columns(offsets, lane_m: float) -> int:
    """How many lanes the formation sweeps side by side: the UAVs' lateral offsets (leader at 0)
    as columns; when they are symmetric about the leader and one lane width apart (every lane of
    the sweep flown by one UAV in either direction of a boustrophedon) their number, else 1.

    Parameters
    ----------
    offsets : sequence of (back, right, up), metres
    lane_m : float, metres
    """
    w = float(lane_m)
    tol = _COLUMN_TOL * max(w, 1.0)
    cols: list[float] = [0.0]
    for o in offsets:
        r = float(o[1])
        if all(abs(r - c) > tol for c in cols):
            cols.append(r)
    cols.sort()
    if len(cols) == 1:
        return 1
    steps = [b - a for a, b in zip(cols[:-1], cols[1:])]
    symmetric = all(abs(a + b) <= tol for a, b in zip(cols, cols[::-1]))
    if symmetric and all(abs(d - w) <= tol for d in steps):
        return len(cols)
    return 1


def route_spacing_of(mission) -> float:
    """Spacing of the formation's path lanes, metres: one UAV's lane width under
    ``coverage.pattern: paper``; under ``pos`` that width times the UAVs flown abreast
    (:func:`abreast_columns` of the mission's slots), so that all their swaths tile the ground
    with the sensor's overlap and each UAV sweeps new ground.

    Parameters
    ----------
    mission : fm2plan.mission.Mission
    """
    w = lane_spacing_of(mission)
    if mission.coverage.pattern != "pos":
        return w
    n = abreast_columns(mission.offsets, w)
    if n == 1 and mission.formation.shape == "custom" and any(abs(float(o[1])) > 0 for o in mission.offsets):
        log.warning(
            "coverage.pattern pos: the formation's slots are not %.1f m lanes abreast, symmetric about "
            "the leader; its lanes stay %.1f m apart",
            w,
            w,
        )
    return n * w if n == 1 else ABREAST_SPACING * n * w
