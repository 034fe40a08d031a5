"""The vehicle envelope: what a UAV of the mission can fly (STYLE rule 12).

One frozen value built from the mission's ``flight`` section and passed to every
stage that times or shapes a path; the timing (:mod:`fm2plan.numerics.timing`) plans within it and the
tests' checkers read the same value. Standard library only (it is on the ``--help`` path).

Defaults come from the autopilots' own parameters:

============  =========  ===========  =========  ===========================================
vehicle       climb m/s  descent m/s  accel m/s²  source
============  =========  ===========  =========  ===========================================
multirotor    3          1.5          2.5        PX4 ``MPC_Z_V_AUTO_UP`` / ``MPC_Z_V_AUTO_DN``,
                                                 ArduCopter ``WPNAV_ACCEL``
fixed-wing    5          5            2.5        ArduPlane / PX4 TECS climb and sink limits
surface       --         --           0.5        a small survey vessel (ArduRover boat); it
                                                 keeps to the sea surface and turns no
                                                 tighter than ``flight.turn_radius_m``
underwater    0.5        0.5          0.5        a mini-submarine / ROV (ArduSub); speed
                                                 about 2-4 m/s (``formation.followers``)
============  =========  ===========  =========  ===========================================

A fixed-wing also has a minimum speed (default 0.75 × cruise, cf. ArduPlane ``AIRSPEED_MIN`` 9 of
cruise 12) and a bank limit (default 30°): its turn radius is at least ``v² / (g tan φ)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Envelope", "FOLLOWER_VEHICLES", "VEHICLES", "VEHICLE_DEFAULTS", "MIN_SPEED_SHARE", "G"]

G = 9.80665
VEHICLES = ("multirotor", "fixed-wing", "surface")
#: The vehicles a follower of ``formation.followers`` may be (a surface leader's followers).
FOLLOWER_VEHICLES = ("underwater",)
#: Per vehicle kind, the defaults of the limits that depend on it (the table above), m/s, m/s²
#: and degrees. The only place they are written: :class:`Envelope`'s fields and the mission's
#: ``flight`` section (:mod:`fm2plan.mission`) read them.
VEHICLE_DEFAULTS = {
    "multirotor": {"max_climb_mps": 3.0, "max_descent_mps": 1.5, "max_accel_mps2": 2.5},
    "fixed-wing": {"max_climb_mps": 5.0, "max_descent_mps": 5.0, "max_accel_mps2": 2.5, "max_bank_deg": 30.0},
    # a vessel keeps to the surface: its climb and descent are the formation's (its followers')
    "surface": {
        "max_climb_mps": 0.5,
        "max_descent_mps": 0.5,
        "max_accel_mps2": 0.5,
        "max_speed_mps": 5.0,
        "turn_radius_m": 30.0,
    },
    "underwater": {"max_climb_mps": 0.5, "max_descent_mps": 0.5, "max_accel_mps2": 0.5, "max_speed_mps": 3.0},
}
#: A fixed-wing's default minimum speed, as a share of its cruise speed.
MIN_SPEED_SHARE = 0.75
_MULTIROTOR = VEHICLE_DEFAULTS["multirotor"]


@dataclass(frozen=True)
class Envelope:
    """Limits every UAV of the mission respects between any two consecutive output rows.

    Parameters
    ----------
    vehicle : {"multirotor", "fixed-wing", "surface", "underwater"}
        A surface vessel and an underwater vehicle are timed as a multirotor is (they can
        slow down and turn); a vessel's turn radius enters as a lateral acceleration
        (:meth:`fm2plan.mission.schema.Mission.envelope`).
    max_speed_mps : float, m/s
        Hard cap on the 3D speed of every UAV at every instant.
    cruise_speed_mps : float, m/s
        Survey speed the leader aims for (<= ``max_speed_mps``).
    max_climb_mps, max_descent_mps : float, m/s
        Vertical rate limits (both positive numbers).
    max_accel_mps2 : float, m/s²
        Limit on the magnitude of the 3D acceleration.
    min_speed_mps : float, m/s
        Fixed-wing: lowest horizontal speed (it never hovers); 0 for a multirotor.
    max_bank_deg : float or None, degrees
        Fixed-wing: bank limit, which sets the minimum turn radius; None for a multirotor.

    Notes
    -----
    The ceiling over the surface (``airspace.ceiling_agl_m``) is not here: it is a rule of the
    airspace, kept with the other heights over the surface in
    :class:`fm2plan.core.clearance.Clearance` (its docstring says why).
    """

    vehicle: str = "multirotor"
    max_speed_mps: float = 12.0
    cruise_speed_mps: float = max_speed_mps
    max_climb_mps: float = _MULTIROTOR["max_climb_mps"]
    max_descent_mps: float = _MULTIROTOR["max_descent_mps"]
    max_accel_mps2: float = _MULTIROTOR["max_accel_mps2"]
    min_speed_mps: float = 0.0
    max_bank_deg: float | None = None

    @property
    def fixed_wing(self) -> bool:
        return self.vehicle == "fixed-wing"

    @property
    def max_lateral_accel_mps2(self) -> float:
        """Largest horizontal acceleration normal to the track: ``g tan(bank)`` (inf: no bank limit)."""
        if self.max_bank_deg is None:
            return math.inf
        return G * math.tan(math.radians(self.max_bank_deg))

    def min_turn_radius_m(self, speed_mps: float) -> float:
        """Smallest turn radius at a speed: ``v² / min(g tan φ, max_accel)`` (0 at rest)."""
        a = min(self.max_lateral_accel_mps2, self.max_accel_mps2)
        return float(speed_mps) ** 2 / a

    def transit_speed_mps(self, closed: bool) -> float:
        """The speed a formation's transits are flown at: a closed shape's (a multirotor's under
        ``coverage.pattern: pos``) the maximum, "cruise at max speed" (issue 22; its flight
        plans command it), the others (a fixed-wing, the paper pattern's bytes) the cruise
        speed. :class:`fm2plan.flight.transit.TransitLevel` times its legs at it and the
        formation flies its fast samples at it."""
        return self.max_speed_mps if closed else self.cruise_speed_mps

    def scaled(self, factor: float) -> Envelope:
        """The same envelope with every rate and acceleration limit times ``factor`` (a planning
        margin below the hard limits); the minimum speed is divided by it."""
        f = float(factor)
        bank = self.max_bank_deg
        if bank is not None:
            bank = math.degrees(math.atan(f * math.tan(math.radians(bank))))
        return Envelope(
            vehicle=self.vehicle,
            max_speed_mps=self.max_speed_mps * f,
            cruise_speed_mps=min(self.cruise_speed_mps, self.max_speed_mps * f),
            max_climb_mps=self.max_climb_mps * f,
            max_descent_mps=self.max_descent_mps * f,
            max_accel_mps2=self.max_accel_mps2 * f,
            min_speed_mps=self.min_speed_mps / f if f > 0 else self.min_speed_mps,
            max_bank_deg=bank,
        )

    def as_dict(self) -> dict:
        """Plain dict for the report (the limits the plan was made for; the report adds the
        ceiling, :class:`fm2plan.io.report.Limits`)."""
        d = {
            "vehicle": self.vehicle,
            "max_speed_mps": self.max_speed_mps,
            "cruise_speed_mps": self.cruise_speed_mps,
            "max_climb_mps": self.max_climb_mps,
            "max_descent_mps": self.max_descent_mps,
            "max_accel_mps2": self.max_accel_mps2,
        }
        if self.fixed_wing:
            d["min_speed_mps"] = self.min_speed_mps
            d["max_bank_deg"] = self.max_bank_deg
            d["min_turn_radius_m"] = self.min_turn_radius_m(self.min_speed_mps)
        return d
