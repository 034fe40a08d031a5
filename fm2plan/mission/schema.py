"""Mission schema: the frozen dataclasses a mission file becomes, its constants and defaults.

One dataclass per section; each field is named as the YAML key and as the keyword of the function
it feeds (STYLE rule 5), and its default here is the key's default, written once (rule 18): the
loader (:mod:`fm2plan.mission.load`) reads it from the class (``FlightConfig.height_agl_m``), and
the keys of the vehicle envelope take theirs from :class:`fm2plan.core.envelope.Envelope` and
:data:`~fm2plan.core.envelope.VEHICLE_DEFAULTS`. Defaults that depend on another key (a
fixed-wing's minimum speed, ``terrain.cell_z_m``, ``flight.cruise_speed_mps``) are computed by
the loader from that key.

Standard library only (it is on the ``--help`` path).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from fm2plan.core.envelope import VEHICLE_DEFAULTS, Envelope
from fm2plan.core.sensors import DEFAULT_LANE_SPACING_M

__all__ = [
    "DEFAULT_LANE_SPACING_M",
    "DEFAULT_OUTPUT_DIR",
    "DEFAULT_SEED",
    "DEFAULT_TEAM_NAME",
    "FORMATS",
    "MAX_ACCEL_MPS2",
    "MAX_BANK_DEG",
    "MAX_ENDURANCE_S",
    "MAX_HEIGHT_M",
    "MAX_SPEED_MPS",
    "MAX_TEAMS",
    "PATTERN_NAMES",
    "SHAPES",
    "AirspaceConfig",
    "AreaConfig",
    "CoverageConfig",
    "DemFiles",
    "FlightConfig",
    "FollowerConfig",
    "FormationConfig",
    "GaussianSpec",
    "LandingConfig",
    "LaunchConfig",
    "Mission",
    "OutputConfig",
    "ProbabilityConfig",
    "SensorConfig",
    "SmoothingConfig",
    "SurfaceConfig",
    "TeamConfig",
    "TerrainConfig",
    "TRANSIT_MODES",
    "TransitConfig",
]

SHAPES = ("leader-only", "line", "triangle", "pyramid", "custom")
# Physical bounds: a value beyond them is a typo or a unit mistake, never a vehicle.
MAX_SPEED_MPS = 150.0
MAX_HEIGHT_M = 10_000.0
MAX_ACCEL_MPS2 = 50.0
MAX_BANK_DEG = 80.0
MAX_ENDURANCE_S = 1.0e6
FORMATS = ("geojson", "csv", "plan", "waypoints", "gpx", "posterior", "png", "html", "kml", "wpml")
MAX_TEAMS = 64
#: Share of an underwater follower's vertical rates its formation is planned with (Mission.envelope).
PLAN_VERTICAL_SHARE = 0.5
#: Defaults of the keys that no dataclass field holds: ``seed``, ``output.dir`` (formatted with
#: the mission's name) and a team's ``name`` (formatted with its 1-based number).
DEFAULT_SEED = 0
DEFAULT_OUTPUT_DIR = "out/{name}"
DEFAULT_TEAM_NAME = "team-{k}"


class DemFiles(tuple):
    """``terrain.dem``: the DEM file, or its tiles in order -- a tuple of :class:`~pathlib.Path`.

    A tuple like any other (``dem[0]``, ``len(dem)``, ``== (path,)``) that prints as the file,
    or as ``"4 DEM tiles: a.tif, b.tif, c.tif and 1 more in /data/dem"``.
    """

    __slots__ = ()

    def __str__(self) -> str:
        if len(self) == 1:
            return str(self[0])
        names = ", ".join(p.name for p in self[:3])
        if len(self) > 3:
            names += f" and {len(self) - 3} more"
        folder = f" in {self[0].parent}" if len({p.parent for p in self}) == 1 else ""
        return f"{len(self)} DEM tiles: {names}{folder}"


@dataclass(frozen=True)
class TerrainConfig:
    dem: tuple[Path, ...] | None = None  # one DEM (GeoTIFF, VRT; any CRS) or its tiles: DemFiles
    flat: float | None = None  # altitude of a flat surface (sea: 0.0), metres
    cell_m: float = 15.0  # planning cell in x and y, metres
    cell_z_m: float = cell_m  # vertical cell of the smoothing grid, metres (default: cell_m)
    crs: str | None = None  # planning CRS override (default: DEM's if metric, else local UTM)
    margin_m: float = 1000.0  # margin around the probability input (the grid box), metres
    sea_level_m: float | None = 0.0  # heights are kept over max(DEM, sea level); None: off


@dataclass(frozen=True)
class GaussianSpec:
    mean: tuple[float, float]  # in probability.gaussians.crs (lon, lat by default)
    sigma_m: tuple[float, float]  # major, minor standard deviations, metres
    angle_deg: float = 0.0  # major axis, degrees counter-clockwise from east
    weight: float = 1.0


@dataclass(frozen=True)
class ProbabilityConfig:
    raster: Path | None = None
    gaussians: tuple[GaussianSpec, ...] | None = None
    gaussians_crs: str = "EPSG:4326"
    samples: Path | None = None
    samples_crs: str = "EPSG:4326"
    components: int | str = "auto"  # "auto" (BIC) or a fixed number
    max_components: int = 8
    n_samples: int = 20000  # raster input: weighted draws fed to the EM fit


@dataclass(frozen=True)
class AreaConfig:
    mass: float | None = 0.9
    density: float | None = None


@dataclass(frozen=True)
class SensorConfig:
    fov_deg: float
    overlap: float = 0.2


SENSOR_KINDS = ("swath", "camera", "sweep_width")
#: ``coverage.pattern``: the paper's zigzag of least length, or the formation swept abreast in the
#: order of probability found per second (:mod:`fm2plan.coverage.patterns`)
PATTERN_NAMES = ("paper", "pos")
DETECTION_LAWS = ("definite", "inverse-cube", "exponential")


@dataclass(frozen=True)
class DetectionSensorConfig:
    """The ``sensor`` section: what a UAV detects (``fm2plan.coverage.sensors``)."""

    kind: str = "swath"  # swath: definite range of the lane spacing
    hfov_deg: float | None = None  # camera
    image_px: int | None = None  # camera
    target_size_m: float = 0.5  # camera: a person seen from above
    min_px: float = 4.0  # camera: pixels to detect (NSARC UAS guidance)
    p_detect: float = 0.8  # camera: probability of detection of one pass in view
    sweep_width_m: float | None = None  # sweep_width
    law: str = "inverse-cube"  # sweep_width


@dataclass(frozen=True)
class CoverageConfig:
    lane_spacing_m: float | None = None  # None: from the sensor (DEFAULT_LANE_SPACING_M for a swath)
    sensor: SensorConfig | None = None
    start: tuple[float, float] | None = None  # lon, lat
    turnaround_m: float | None = None  # transects extended beyond the zone edge (None: auto)
    pattern: str = "paper"  # PATTERN_NAMES: the paper's zigzag, or the POS-rate sweep abreast


@dataclass(frozen=True)
class FlightConfig:
    height_agl_m: float = 60.0
    min_agl_m: float = 30.0  # when not given: at most half of height_agl_m
    # the envelope's keys: defaults from core.envelope (per vehicle: VEHICLE_DEFAULTS)
    vehicle: str = Envelope.vehicle
    max_speed_mps: float = Envelope.max_speed_mps
    cruise_speed_mps: float = Envelope.cruise_speed_mps  # when not given: max_speed_mps
    max_climb_mps: float = Envelope.max_climb_mps
    max_descent_mps: float = Envelope.max_descent_mps
    max_accel_mps2: float = Envelope.max_accel_mps2
    min_speed_mps: float = Envelope.min_speed_mps  # fixed-wing only (MIN_SPEED_SHARE × cruise)
    max_bank_deg: float | None = Envelope.max_bank_deg  # fixed-wing only
    turn_radius_m: float | None = None  # surface only (VEHICLE_DEFAULTS["surface"])
    endurance_s: float | None = None  # airborne time one battery allows; None: one sortie
    reserve: float = 0.2  # share of the endurance kept in reserve
    turnaround_s: float = 600.0  # ground time between sorties (battery swap)


@dataclass(frozen=True)
class AirspaceConfig:
    ceiling_agl_m: float | None = None
    no_fly: Path | None = None  # GeoJSON (RFC 7946) of Polygon / MultiPolygon features
    obstacles: Path | None = None  # GeoJSON of Point / LineString features with height_m


TRANSIT_MODES = ("auto", "level", "terrain")


@dataclass(frozen=True)
class TransitConfig:
    """The ``transit`` section: how sorties fly between the site and the survey
    (:class:`fm2plan.flight.transit.TransitLevel`)."""

    mode: str = "auto"  # level: climb once, cruise level, descend once; terrain: follow it; auto: faster
    altitude_m: float | None = None  # the level's altitude above the datum (None: lowest that clears)


@dataclass(frozen=True)
class LaunchConfig:
    at: tuple[float, float]  # lon, lat of the crew's site


@dataclass(frozen=True)
class LandingConfig:
    at: tuple[float, float] | None = None  # lon, lat; None: the launch site
    mode: str = "land"  # "land" (NAV_LAND) or "rtl" (NAV_RETURN_TO_LAUNCH)


@dataclass(frozen=True)
class SmoothingConfig:
    tube_radius_m: float = 45.0
    saturation_m: float = 30.0


@dataclass(frozen=True)
class SurfaceConfig:
    """The ``surface`` section: a surface leader's (``flight.vehicle: surface``) room from the coast."""

    coast_clearance_m: float = 100.0  # least distance from land (DEM at or above sea level), metres


@dataclass(frozen=True)
class FollowerConfig:
    """One follower's vehicle (``formation.followers[i]``): an underwater vehicle below a
    surface leader, with its own limits and its depth band."""

    vehicle: str = "underwater"
    max_speed_mps: float = VEHICLE_DEFAULTS["underwater"]["max_speed_mps"]
    max_climb_mps: float = VEHICLE_DEFAULTS["underwater"]["max_climb_mps"]
    max_descent_mps: float = VEHICLE_DEFAULTS["underwater"]["max_descent_mps"]
    max_accel_mps2: float = VEHICLE_DEFAULTS["underwater"]["max_accel_mps2"]
    min_depth_m: float = 5.0  # least depth below the sea surface, metres
    seabed_clearance_m: float = 10.0  # least height above the seabed, metres

    @property
    def envelope(self) -> Envelope:
        """This follower's own limits."""
        return Envelope(
            vehicle=self.vehicle,
            max_speed_mps=self.max_speed_mps,
            cruise_speed_mps=self.max_speed_mps,
            max_climb_mps=self.max_climb_mps,
            max_descent_mps=self.max_descent_mps,
            max_accel_mps2=self.max_accel_mps2,
        )


@dataclass(frozen=True)
class FormationConfig:
    shape: str = "leader-only"
    spacing_m: float = 100.0
    offsets_m: tuple[tuple[float, float, float], ...] | None = None  # [back, right, up]
    min_separation_m: float = 50.0
    cycle_s: float = 5.0  # replanning cycle, seconds of flight
    window_m: float | None = None  # local FM² window half-width (default from spacing)
    followers: tuple[FollowerConfig, ...] | None = None  # per follower; None: the leader's vehicle


@dataclass(frozen=True)
class OutputConfig:
    dir: Path
    formats: tuple[str, ...] = FORMATS


@dataclass(frozen=True)
class TeamConfig:
    name: str
    launch: LaunchConfig | None = None  # None: the mission's launch site (if any)
    formation: FormationConfig | None = None  # None: the mission's formation


@dataclass(frozen=True)
class Mission:
    name: str
    seed: int
    terrain: TerrainConfig
    probability: ProbabilityConfig
    area: AreaConfig
    coverage: CoverageConfig
    flight: FlightConfig
    smoothing: SmoothingConfig
    formation: FormationConfig
    output: OutputConfig
    airspace: AirspaceConfig = field(default_factory=AirspaceConfig)
    sensor: DetectionSensorConfig = field(default_factory=DetectionSensorConfig)
    launch: LaunchConfig | None = None  # None: the plan starts and ends in the air
    landing: LandingConfig | None = None  # with a launch: where the UAVs land (default there)
    transit: TransitConfig = field(default_factory=TransitConfig)  # sorties' legs to and from the site
    teams: tuple[TeamConfig, ...] = ()  # empty: one team (the formation above)
    source: Path | None = None  # the YAML file it was read from
    surface: SurfaceConfig | None = None  # with flight.vehicle: surface

    def team_mission(self, k: int) -> Mission:
        """Team ``k`` (0-based) as a one-team mission of its own: its launch site (landing
        there) and formation, a seed derived from the mission's and ``k`` (the same whichever
        way the teams are planned), output in ``<dir>/team-<k+1>``."""
        import numpy as np

        t = self.teams[k]
        launch = t.launch or self.launch
        landing = (
            LandingConfig(mode=self.landing.mode if self.landing else LandingConfig.mode)
            if t.launch is not None
            else self.landing
        )
        seed = int(np.random.SeedSequence([self.seed, k]).generate_state(1)[0] % 2**31)
        return replace(
            self,
            name=f"{self.name}-{t.name}",
            seed=seed,
            formation=t.formation or self.formation,
            launch=launch,
            landing=landing,
            output=replace(self.output, dir=self.output.dir / f"team-{k + 1}"),
            teams=(),
        )

    @property
    def envelope(self) -> Envelope:
        """The vehicle envelope every UAV of the mission is planned within.

        A surface leader's formation moves at what every member can keep: the least of the
        vessel's and its followers' speeds (each follower's horizontal speed leaves room for
        its vertical rate within its 3D speed: ``sqrt(v² - vz²)``) and accelerations; the
        vessel's turn radius ``R`` caps the lateral acceleration at cruise speed, ``v² / R``.
        """
        f = self.flight
        if self.maritime:
            v, cruise, acc = f.max_speed_mps, f.cruise_speed_mps, f.max_accel_mps2
            climb, descent = f.max_climb_mps, f.max_descent_mps
            for fv in self.follower_vehicles:
                vz = max(fv.max_climb_mps, fv.max_descent_mps)
                vh = math.sqrt(max(fv.max_speed_mps**2 - vz**2, 0.0))
                v, cruise = min(v, vh), min(cruise, vh)
                acc = min(acc, fv.max_accel_mps2)
                # half its vertical rates: the rest is room for the band's corrections after the
                # plan (flight.maritime.submerge); it also makes the planner part two submarines
                # sideways rather than by a long climb toward the surface
                climb = min(climb, PLAN_VERTICAL_SHARE * fv.max_climb_mps)
                descent = min(descent, PLAN_VERTICAL_SHARE * fv.max_descent_mps)
            if f.turn_radius_m:
                acc = min(acc, cruise**2 / f.turn_radius_m)
            return Envelope(
                vehicle=f.vehicle,
                max_speed_mps=v,
                cruise_speed_mps=cruise,
                max_climb_mps=climb,
                max_descent_mps=descent,
                max_accel_mps2=acc,
            )
        return Envelope(
            vehicle=f.vehicle,
            max_speed_mps=f.max_speed_mps,
            cruise_speed_mps=f.cruise_speed_mps,
            max_climb_mps=f.max_climb_mps,
            max_descent_mps=f.max_descent_mps,
            max_accel_mps2=f.max_accel_mps2,
            min_speed_mps=f.min_speed_mps,
            max_bank_deg=f.max_bank_deg,
        )

    @property
    def fixed_wing(self) -> bool:
        """The mission's UAVs are fixed-wing."""
        return self.flight.vehicle == "fixed-wing"

    @property
    def maritime(self) -> bool:
        """The leader is a surface vessel (``flight.vehicle: surface``)."""
        return self.flight.vehicle == "surface"

    @property
    def follower_vehicles(self) -> tuple[FollowerConfig, ...]:
        """Each follower's vehicle (``formation.followers``), in the order of :attr:`offsets`;
        empty when the followers are the leader's kind."""
        return self.formation.followers or ()

    @property
    def planning_offsets(self) -> tuple[tuple[float, float, float], ...]:
        """The offsets the formation is planned with (:attr:`offsets`)."""
        return self.offsets

    @property
    def planning_height_m(self) -> float:
        """The leader's planned height over the surface: ``flight.height_agl_m``; under a surface
        leader the formation is planned in the air, lifted by this height above the sea, with
        its followers ``flight.height_agl_m`` above the sea at their nominal depth and the
        seabed lifted with them as a floor (:func:`fm2plan.flight.maritime.seabed_floor`); the
        plan is then lowered by it (:func:`fm2plan.flight.maritime.submerge`). A translation
        keeps every distance and rate."""
        h = self.flight.height_agl_m
        if not self.maritime:
            return h
        return h + max([0.0, *(-float(o[2]) for o in self.offsets)])

    @property
    def offsets(self) -> tuple[tuple[float, float, float], ...]:
        """Follower offsets [back, right, up] in the leader's frame, metres; under
        ``coverage.pattern: pos`` a multirotor triangle's and pyramid's followers fly abreast at
        whole lane widths (:func:`fm2plan.mission.sensing.abreast_offsets`). A fixed-wing keeps
        its shape: followers a lane or more to the side of its U-turns between neighbouring
        lanes would fly below its minimum speed on the inside of the turn."""
        f = self.formation
        s = f.spacing_m
        if f.shape == "custom":
            return f.offsets_m or ()
        if f.shape == "leader-only":
            return ()
        if self.coverage.pattern == "pos" and f.shape in ("triangle", "pyramid") and not self.fixed_wing:
            from fm2plan.mission.sensing import abreast_offsets, lane_spacing_of

            return abreast_offsets(f.shape, s, lane_spacing_of(self))
        if f.shape == "line":
            return ((s, 0.0, 0.0), (2 * s, 0.0, 0.0))
        if f.shape == "triangle":
            half = s * math.sin(math.radians(30.0))
            back = s * math.cos(math.radians(30.0))
            return ((back, -half, 0.0), (back, half, 0.0))
        # pyramid: four followers in a square behind and below the leader (paper Fig. 23)
        h = s / 2
        return ((h, -h, -h), (h, h, -h), (s + h, -h, -h), (s + h, h, -h))
