"""Sensors: what a UAV sees of the ground, and so how far apart its lanes are.

A :class:`Sensor` gives the width of ground one pass sweeps (the swath) at a height over the
ground, the lane spacing that tiles the ground with it, and the probability of detection of a
target at a lateral distance from the ground track (the detection law). The planner asks the
sensor, never the mission, for these figures: a new kind of sensor is one class here and one
line in :func:`fm2plan.mission.sensing.sensor_for` (the mission's sensor; the planner imports
both from :mod:`fm2plan.coverage.sensors`). The classes live in ``core`` so that the mission
itself can ask its lane width (the slots of a formation flown abreast).

Each sensor also gives its per-pass law to the detection kernel (:meth:`kernel_law`, the law's
code of :mod:`fm2plan._kernels.pod` and its parameters). Standard library only at import (the
mission schema takes :data:`DEFAULT_LANE_SPACING_M` from here on the ``--help`` path): numpy is
imported by the methods that use it.

Kinds
-----
:class:`SwathSensor`
    Definite range of a fixed width (``coverage.lane_spacing_m``): the target is seen, with certainty,
    within half the width of the track and never beyond it; lanes are one width apart.
:class:`FootprintSensor`
    A camera of field of view ``fov_deg`` looking straight down (``coverage.sensor``): the swath
    is the footprint ``2 h tan(fov/2)`` at the height ``h`` over the ground, lanes overlap by
    ``overlap`` of it, detection is definite within the footprint.
:class:`CameraSensor`
    A camera of ``hfov_deg`` and ``image_px`` across: the footprint comes from the actual height
    over the ground under it, and a target of ``target_size_m`` is detected, with probability
    ``p_detect`` per pass, only where it spans at least ``min_px`` pixels, which bounds the slant
    range (and so the height) of detection (NSARC UAS guidance: about 4 px to detect).
:class:`SweepWidthSensor`
    The IAMSAR way: a sweep width ``W`` from the tables and a detection law (Koopman):
    ``definite`` (everything within W/2), ``inverse-cube`` (lateral range curve
    ``1 - exp(-W² / (4π x²))``: parallel sweeps at spacing S give ``2Φ(√(π/2) W/S) - 1``) or
    ``exponential`` (each pass detects with ``1 - e⁻¹`` within W/2: ``1 - exp(-n)`` after n
    passes, ``1 - exp(-W/S)`` for lanes S <= W apart).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    import numpy as np

__all__ = [
    "DEFAULT_LANE_SPACING_M",
    "LAWS",
    "CameraSensor",
    "FootprintSensor",
    "Sensor",
    "SwathSensor",
    "SweepWidthSensor",
]

DEFAULT_LANE_SPACING_M = 150.0  # the swath sensor's lanes when coverage.lane_spacing_m is not given
LAWS = ("definite", "inverse-cube", "exponential")
# inverse cube: lateral ranges beyond the one where one pass detects with this probability are
# not searched (the far lanes of a parallel sweep then add 0.01 to the exponent at most)
INVERSE_CUBE_CUTOFF = 0.002
_DEFINITE, _INVERSE_CUBE, _CAMERA, _EXPONENTIAL = 0, 1, 2, 3  # fm2plan._kernels.pod


class Sensor(Protocol):
    """What the coverage planner needs of a sensor (all lengths in metres)."""

    def swath_m(self, height_agl_m: float) -> float:
        """Width of ground one pass sweeps at ``height_agl_m`` over the ground."""

    def lane_spacing_m(self, height_agl_m: float) -> float:
        """Distance between neighbouring lanes at ``height_agl_m``."""

    def sweep_width_at(self, height_agl_m: float) -> float:
        """Koopman's sweep width at ``height_agl_m``: the effort per metre of track that the
        limits of :mod:`fm2plan.coverage.limits` charge."""

    def pod(self, lateral_m: np.ndarray, height_agl_m: float) -> np.ndarray:
        """Probability of detection in one pass at lateral distances from the ground track."""

    def kernel_law(self) -> tuple[int, float, float, float, float, float]:
        """``(law, a, b, c, p0, reach_m)`` for :func:`fm2plan._kernels.pod.passes`."""


@dataclass(frozen=True)
class SwathSensor:
    """Definite-range sensor of width ``width_m``; lanes ``width_m`` apart.

    Parameters
    ----------
    width_m : float, metres, > 0
        Swept width (``coverage.lane_spacing_m``).
    """

    width_m: float

    def swath_m(self, height_agl_m: float) -> float:
        return float(self.width_m)

    def lane_spacing_m(self, height_agl_m: float) -> float:
        return float(self.width_m)

    def sweep_width_at(self, height_agl_m: float) -> float:
        return float(self.width_m)

    def pod(self, lateral_m, height_agl_m: float) -> np.ndarray:
        import numpy as np

        return (np.abs(np.asarray(lateral_m, float)) <= 0.5 * self.width_m).astype(float)

    def kernel_law(self):
        half = 0.5 * float(self.width_m)
        return _DEFINITE, half, 0.0, 0.0, 1.0, half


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

    def sweep_width_at(self, height_agl_m: float) -> float:
        return self.swath_m(height_agl_m)

    def pod(self, lateral_m, height_agl_m: float) -> np.ndarray:
        import numpy as np

        half = 0.5 * self.swath_m(height_agl_m)
        return (np.abs(np.asarray(lateral_m, float)) <= half).astype(float)

    def kernel_law(self):
        # the footprint at the actual height over the target's ground, no pixel limit
        return _CAMERA, 0.0, math.tan(math.radians(self.fov_deg) / 2), math.inf, 1.0, 1e7


@dataclass(frozen=True)
class CameraSensor:
    """Nadir camera with a pixel criterion (module notes).

    Parameters
    ----------
    hfov_deg : float, degrees, in (0, 180)
        Horizontal field of view, across the track.
    image_px : int
        Pixels across the image.
    target_size_m : float, metres
        Longest edge of the target (0.5: a person seen from above).
    min_px : float
        Pixels the target must span to be detected (4: NSARC UAS guidance).
    p_detect : float, in (0, 1]
        Probability of detection of one pass with the target in view.
    """

    hfov_deg: float
    image_px: int
    target_size_m: float = 0.5
    min_px: float = 4.0
    p_detect: float = 0.8

    @property
    def max_range_m(self) -> float:
        """Largest slant range at which the target spans ``min_px`` pixels: the pixel footprint
        at range r is ``2 r tan(hfov/2) / image_px``, so ``r <= target image_px / (min_px 2 tan)``;
        it is also the maximum detection height."""
        return (
            self.target_size_m
            * self.image_px
            / (self.min_px * 2.0 * math.tan(math.radians(self.hfov_deg) / 2))
        )

    def swath_m(self, height_agl_m: float) -> float:
        h = float(height_agl_m)
        r = self.max_range_m
        if h >= r:
            return 0.0
        return 2.0 * min(h * math.tan(math.radians(self.hfov_deg) / 2), math.sqrt(r * r - h * h))

    def lane_spacing_m(self, height_agl_m: float) -> float:
        return self.swath_m(height_agl_m)

    def sweep_width_at(self, height_agl_m: float) -> float:
        return float(self.p_detect) * self.swath_m(height_agl_m)

    def pod(self, lateral_m, height_agl_m: float) -> np.ndarray:
        import numpy as np

        x = np.abs(np.asarray(lateral_m, float))
        h = float(height_agl_m)
        t = math.tan(math.radians(self.hfov_deg) / 2)
        seen = (h > 0) & (x <= h * t) & (x * x + h * h <= self.max_range_m**2)
        return np.where(seen, self.p_detect, 0.0)

    def kernel_law(self):
        r = self.max_range_m
        return _CAMERA, 0.0, math.tan(math.radians(self.hfov_deg) / 2), r, float(self.p_detect), r


@dataclass(frozen=True)
class SweepWidthSensor:
    """A sweep width and a detection law (module notes).

    Parameters
    ----------
    sweep_width_m : float, metres, > 0
        Koopman's sweep width W (from the IAMSAR tables for the target, sensor and weather).
    law : {'definite', 'inverse-cube', 'exponential'}
        The lateral range curve of one pass.
    """

    sweep_width_m: float
    law: str = "inverse-cube"

    def swath_m(self, height_agl_m: float) -> float:
        return float(self.sweep_width_m)

    def lane_spacing_m(self, height_agl_m: float) -> float:
        return float(self.sweep_width_m)

    def sweep_width_at(self, height_agl_m: float) -> float:
        return float(self.sweep_width_m)

    def pod(self, lateral_m, height_agl_m: float) -> np.ndarray:
        import numpy as np

        x = np.abs(np.asarray(lateral_m, float))
        w = float(self.sweep_width_m)
        if self.law == "definite":
            return (x <= 0.5 * w).astype(float)
        if self.law == "exponential":
            return np.where(x <= 0.5 * w, -math.expm1(-1.0), 0.0)
        k = w * w / (4 * math.pi)
        with np.errstate(divide="ignore"):
            p = -np.expm1(-k / (x * x))
        return np.where(p >= INVERSE_CUBE_CUTOFF, p, 0.0)

    def kernel_law(self):
        w = float(self.sweep_width_m)
        if self.law == "definite":
            return _DEFINITE, 0.5 * w, 0.0, 0.0, 1.0, 0.5 * w
        if self.law == "exponential":
            return _EXPONENTIAL, 0.5 * w, 0.0, 0.0, -math.expm1(-1.0), 0.5 * w
        if self.law != "inverse-cube":
            raise ValueError(f"unknown detection law {self.law!r}; known: {', '.join(LAWS)}")
        k = w * w / (4 * math.pi)
        cut = math.sqrt(k / -math.log1p(-INVERSE_CUBE_CUTOFF))
        return _INVERSE_CUBE, k, 0.0, cut, 1.0, cut
