"""Sensors: what a UAV sees of the ground, and so how far apart its lanes are.

A :class:`Sensor` gives the width of ground one pass sweeps (the swath) at a height over the
ground, the lane spacing that tiles the ground with it, and the probability of detection of a
target at a lateral distance from the ground track (the detection law). The planner asks the
sensor, never the mission, for these figures: a new kind of sensor is one class here and one
line in :func:`sensor_for`.

Kinds
-----
:class:`SwathSensor`
    Definite range of a fixed width (``coverage.spacing_m``): the target is seen, with certainty,
    within half the width of the track and never beyond it; lanes are one width apart.
:class:`FootprintSensor`
    A camera of field of view ``fov_deg`` looking straight down (``coverage.sensor``): the swath
    is the footprint ``2 h tan(fov/2)`` at the height ``h`` over the ground, lanes overlap by
    ``overlap`` of it, detection is definite within the footprint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

__all__ = ["FootprintSensor", "Sensor", "SwathSensor", "sensor_for"]


class Sensor(Protocol):
    """What the coverage planner needs of a sensor (all lengths in metres)."""

    def swath_m(self, height_agl_m: float) -> float:
        """Width of ground one pass sweeps at ``height_agl_m`` over the ground."""

    def lane_spacing_m(self, height_agl_m: float) -> float:
        """Distance between neighbouring lanes at ``height_agl_m``."""

    def pod(self, lateral_m: np.ndarray, height_agl_m: float) -> np.ndarray:
        """Probability of detection in one pass at lateral distances from the ground track."""


@dataclass(frozen=True)
class SwathSensor:
    """Definite-range sensor of width ``width_m``; lanes ``width_m`` apart.

    Parameters
    ----------
    width_m : float, metres, > 0
        Swept width (``coverage.spacing_m``).
    """

    width_m: float

    def swath_m(self, height_agl_m: float) -> float:
        return float(self.width_m)

    def lane_spacing_m(self, height_agl_m: float) -> float:
        return float(self.width_m)

    def pod(self, lateral_m, height_agl_m: float) -> np.ndarray:
        return (np.abs(np.asarray(lateral_m, float)) <= 0.5 * self.width_m).astype(float)


@dataclass(frozen=True)
class FootprintSensor:
    """Nadir camera: swath = the footprint ``2 h tan(fov/2)``, lanes ``(1 - overlap)`` of it apart.

    Parameters
    ----------
    fov_deg : float, degrees, in (0, 180)
        Field of view across the track.
    overlap : float, in [0, 1)
        Share of the footprint that neighbouring lanes share.
    """

    fov_deg: float
    overlap: float = 0.2

    def swath_m(self, height_agl_m: float) -> float:
        return 2.0 * height_agl_m * math.tan(math.radians(self.fov_deg) / 2)

    def lane_spacing_m(self, height_agl_m: float) -> float:
        return self.swath_m(height_agl_m) * (1.0 - self.overlap)

    def pod(self, lateral_m, height_agl_m: float) -> np.ndarray:
        half = 0.5 * self.swath_m(height_agl_m)
        return (np.abs(np.asarray(lateral_m, float)) <= half).astype(float)


def sensor_for(coverage) -> Sensor:
    """The sensor a mission's ``coverage`` section describes.

    Parameters
    ----------
    coverage : fm2plan.mission.CoverageConfig
        ``sensor`` (field of view and overlap) when given, else ``spacing_m``.

    Returns
    -------
    Sensor
    """
    if coverage.sensor is not None:
        return FootprintSensor(fov_deg=coverage.sensor.fov_deg, overlap=coverage.sensor.overlap)
    return SwathSensor(width_m=coverage.spacing_m)
