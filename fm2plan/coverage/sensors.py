"""Sensors: what a UAV sees of the ground, and so how far apart its lanes are.

The planner's one door to the sensors: the sensor classes (:mod:`fm2plan.core.sensors`), the
mission's sensor and lane widths (:mod:`fm2plan.mission.sensing`), and :func:`spacing_warning`.
"""

from __future__ import annotations

from fm2plan.core.sensors import (
    INVERSE_CUBE_CUTOFF,
    LAWS,
    CameraSensor,
    FootprintSensor,
    Sensor,
    SwathSensor,
    SweepWidthSensor,
)
from fm2plan.mission.sensing import lane_spacing_of, route_spacing_of, sensor_for

__all__ = [
    "INVERSE_CUBE_CUTOFF",
    "LAWS",
    "CameraSensor",
    "FootprintSensor",
    "Sensor",
    "SwathSensor",
    "SweepWidthSensor",
    "lane_spacing_of",
    "route_spacing_of",
    "sensor_for",
    "spacing_warning",
]


def spacing_warning(mission) -> str | None:
    """One line when ``coverage.lane_spacing_m`` is wider than the sensor sees at the flight
    height (gaps between the lanes no pass covers), with the spacing that would cover it all."""
    c = mission.coverage
    if c.lane_spacing_m is None or (mission.sensor.kind == "swath" and c.sensor is None):
        return None
    h = mission.flight.height_agl_m
    full = sensor_for(mission).lane_spacing_m(h)
    if c.lane_spacing_m <= full * (1 + 1e-9):
        return None
    return (
        f"coverage.lane_spacing_m {c.lane_spacing_m:g} m is wider than the sensor sees at {h:g} m "
        f"({full:.1f} m): lanes {full:.1f} m apart would cover the ground between them"
    )
