"""Mission schema: the frozen dataclasses a mission file becomes, its constants and defaults.

One dataclass per section; each field is named as the YAML key and as the keyword of the function
it feeds (STYLE rule 5), and its default here is the key's default, written once (rule 18): the
loader (:mod:`fm2plan.mission.load`) reads it from the class (``FlightConfig.height_agl_m``), and
the keys of the vehicle envelope take theirs from :class:`fm2plan.core.envelope.Envelope` and
:data:`~fm2plan.core.envelope.VEHICLE_DEFAULTS`. Defaults that depend on another key (a
fixed-wing's minimum speed, ``terrain.cell_z_m``, ``flight.cruise_speed_mps``) are computed by
the loader from that key.

Each field that is a YAML key is declared with :func:`key`: its meaning, unit, kind and limits
(``gt``, ``ge``, ``lt``, ``le``, ``choices``), and when it is required or only used, all in the
field's metadata (a :class:`Key`). That declaration is the one schema of the mission file: the
loader reads its limits and choices from it, and :mod:`fm2plan.mission.json_schema` turns it into
the JSON Schema that ``fm2plan schema`` prints. The rules over several keys of a section
(exactly one of, at most one of) are the tables :data:`EXACTLY_ONE` and :data:`AT_MOST_ONE`; the
checks that compare two values (``min_agl_m < height_agl_m``, the shape's separation) and the
files' existence stay in the loader alone.

Size: the one schema of the mission file -- a declaration of every key with its meaning, unit,
limits and condition (about a hundred keys, most of ten lines); split across modules, the
sections would no longer be read, nor the JSON Schema generated, from one place.

Standard library only (it is on the ``--help`` path).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import MISSING, dataclass, field, replace
from pathlib import Path
from typing import Any

from fm2plan.core.envelope import FOLLOWER_VEHICLES, VEHICLE_DEFAULTS, VEHICLES, Envelope
from fm2plan.core.sensors import DEFAULT_LANE_SPACING_M

__all__ = [
    "AT_MOST_ONE",
    "DEFAULT_LANE_SPACING_M",
    "DEFAULT_OUTPUT_DIR",
    "DEFAULT_SEED",
    "DEFAULT_TEAM_NAME",
    "EMPTY_IS_ABSENT",
    "EXACTLY_ONE",
    "FORMATS",
    "KINDS",
    "LAT_RANGE",
    "LON_RANGE",
    "MAX_ACCEL_MPS2",
    "MAX_BANK_DEG",
    "MAX_ENDURANCE_S",
    "MAX_HEIGHT_M",
    "MAX_SPEED_MPS",
    "MAX_TEAMS",
    "NAME_PATTERN",
    "PATTERN_NAMES",
    "RENAMED",
    "SHAPES",
    "AirspaceConfig",
    "AreaConfig",
    "CoverageConfig",
    "DemFiles",
    "FlightConfig",
    "FollowerConfig",
    "FormationConfig",
    "GaussianSpec",
    "Key",
    "LandingConfig",
    "LaunchConfig",
    "Mission",
    "OutputConfig",
    "ProbabilityConfig",
    "SensorConfig",
    "SmoothingConfig",
    "SurfaceConfig",
    "TeamConfig",
    "NODATA_MODES",
    "TerrainConfig",
    "TRANSIT_MODES",
    "TransitConfig",
    "key",
    "yaml_keys",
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
#: A ``lonlat`` key's ranges, degrees (longitudes 0-360 too, as some DEMs give them).
LON_RANGE = (-180.0, 360.0)
LAT_RANGE = (-90.0, 90.0)
#: The mission's and the teams' names: they name output files.
NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]*$"
SENSOR_KINDS = ("swath", "camera", "sweep_width")
#: ``coverage.pattern``: the paper's zigzag of least length, or the formation swept abreast in the
#: order of probability found per second (:mod:`fm2plan.coverage.patterns`)
PATTERN_NAMES = ("paper", "pos")
DETECTION_LAWS = ("definite", "inverse-cube", "exponential")
TRANSIT_MODES = ("auto", "level", "terrain")
LANDING_RETURNS = ("land", "rtl")

#: What a key's value is in YAML (:attr:`Key.kind`); each kind has one parser in the loader and
#: one JSON Schema fragment (:mod:`fm2plan.mission.json_schema`).
KINDS = (
    "number",  # a finite number within the key's limits
    "integer",  # an integer (not a bool) >= the key's ge
    "choice",  # a string among the key's choices
    "name",  # a string matching NAME_PATTERN
    "file",  # the path of a file that exists (relative: to the YAML's folder)
    "files",  # a file, a list of files, or a glob pattern (terrain.dem)
    "folder",  # a folder path (need not exist)
    "crs",  # a CRS string such as EPSG:4326, or an EPSG code
    "lonlat",  # [lon, lat] in degrees: lon within [-180, 360], lat within [-90, 90]
    "pair",  # two numbers (each within the key's limits)
    "triples",  # a non-empty list of [back, right, up], metres (each within the key's limits)
    "formats",  # a list drawn from the key's choices
    "auto_or_integer",  # "auto" or an integer >= the key's ge
    "section",  # a mapping: the keys of Key.section
    "gaussians",  # {crs, components: [GaussianSpec, ...]}
    "teams",  # {count: K} or a list of TeamConfig mappings
    "followers",  # one mapping of Key.section or a non-empty list of them (formation.followers)
)


@dataclass(frozen=True)
class Key:
    """The declaration of one YAML key, held in its field's metadata (``metadata["key"]``).

    Attributes
    ----------
    doc : str
        What the key means (the JSON Schema's ``description``).
    kind : str
        One of :data:`KINDS`.
    unit : str
        Unit of its value (``"m"``, ``"m/s"``), empty when it has none.
    gt, ge, lt, le : float or None
        Limits of a number (exclusive ``gt``/``lt``, inclusive ``ge``/``le``).
    choices : tuple of str or None
        The allowed strings of a ``choice`` (or the items of ``formats``).
    name : str or None
        The YAML key when it differs from the field's name (``landing.return`` is ``mode``).
    nullable : bool
        ``null`` is a value of its own (``terrain.sea_level_m: null`` turns it off).
    required : bool
        The key must be given (under ``when``: when that condition holds).
    when : tuple or None
        ``(sibling, values)``: the key is only used when the sibling key of the same section is
        one of ``values`` (its default counting when it is not given), else it is an error; or
        ``(sibling, None)``: only used when the sibling is given. A dotted sibling
        (``"flight.vehicle"``) is a key of another top-level section (a section given empty
        counts as not given).
    needs : str or None
        A top-level section that must be given (not empty) with this key.
    default : Any
        The YAML default (:func:`key` sets it to the field's default unless given; ``MISSING``
        when the key has none).
    default_doc : str or None
        The default in words when it depends on another key (``"cell_m"``).
    section : type or None
        The dataclass of a ``section`` (and of the items of ``gaussians``, ``teams`` and
        ``followers``).
    """

    doc: str
    kind: str
    unit: str = ""
    gt: float | None = None
    ge: float | None = None
    lt: float | None = None
    le: float | None = None
    choices: tuple[str, ...] | None = None
    name: str | None = None
    nullable: bool = False
    required: bool = False
    when: tuple[str, tuple[str, ...] | None] | None = None
    needs: str | None = None
    default: Any = None  # FIELD_DEFAULT unless given (set in key())
    default_doc: str | None = None
    section: type | None = None

    @property
    def bounds(self) -> dict[str, float]:
        """The limits given, as keywords of the loader's number checks."""
        return {k: v for k in ("gt", "ge", "lt", "le") if (v := getattr(self, k)) is not None}


def key(value: Any = MISSING, /, **spec: Any) -> Any:
    """A dataclass field that is a YAML key: ``value`` is the field's default, the keywords make
    its :class:`Key` (``key(15.0, kind="number", unit="m", gt=0, doc=...)``)."""
    if spec.get("kind") not in KINDS:
        raise ValueError(f"unknown key kind {spec.get('kind')!r}")
    spec.setdefault("default", value)
    k = Key(**spec)
    if value is MISSING:
        return field(metadata={"key": k})
    return field(default=value, metadata={"key": k})


def yaml_keys(cls: type) -> dict[str, tuple[dataclasses.Field, Key]]:
    """The YAML keys of a section's dataclass, in declaration order: key -> (field, Key)."""
    out = {}
    for f in dataclasses.fields(cls):
        k = f.metadata.get("key")
        if k is not None:
            out[k.name or f.name] = (f, k)
    return out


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


_CELL_M = 15.0
NODATA_MODES = ("error", "sea")


@dataclass(frozen=True)
class TerrainConfig:
    """The ``terrain`` section: the surface flown over and the planning grid."""

    dem: tuple[Path, ...] | None = key(
        None,
        kind="files",
        unit="path, list or glob",
        doc="DEM GeoTIFF (or VRT) in any CRS, or its tiles: a list of files or a glob pattern "
        '("tiles/*.tif"), mosaicked on read around the area; instead of terrain.flat',
    )
    flat: float | None = key(
        None,
        kind="number",
        unit="m",
        doc="instead of terrain.dem: a flat surface at this altitude (sea: 0.0)",
    )
    cell_m: float = key(_CELL_M, kind="number", unit="m", gt=0, doc="planning cell in x and y")
    cell_z_m: float = key(
        _CELL_M,
        kind="number",
        unit="m",
        gt=0,
        default_doc="terrain.cell_m",
        doc="vertical cell of the 3D smoothing grid",
    )
    crs: str | None = key(
        None,
        kind="crs",
        nullable=True,
        default_doc="the DEM's CRS if metric, else the local UTM zone",
        doc="planning CRS override (projected, metres), e.g. EPSG:32619",
    )
    margin_m: float = key(
        1000.0,
        kind="number",
        unit="m",
        ge=0,
        doc="margin around the probability input: the planning grid's box",
    )
    sea_level_m: float | None = key(
        0.0,
        kind="number",
        unit="m",
        ge=-MAX_HEIGHT_M,
        le=MAX_HEIGHT_M,
        nullable=True,
        doc="every height is kept over max(DEM, sea level), in the DEM's vertical datum; null turns "
        "it off (inland depressions below sea level)",
    )
    nodata: str = key(
        "error",
        kind="choice",
        choices=NODATA_MODES,
        doc="the DEM's nodata cells in the area: error (a hole is an error) or sea (the sea surface at "
        "terrain.sea_level_m, which must not be null)",
    )


@dataclass(frozen=True)
class GaussianSpec:
    """One component of ``probability.gaussians.components``."""

    mean: tuple[float, float] = key(
        kind="pair", required=True, doc="centre, in probability.gaussians.crs (lon, lat by default)"
    )
    sigma_m: tuple[float, float] = key(
        kind="pair", unit="m", gt=0, required=True, doc="major, minor standard deviations (major >= minor)"
    )
    angle_deg: float = key(0.0, kind="number", unit="°", doc="major axis, counter-clockwise from east")
    weight: float = key(1.0, kind="number", gt=0, doc="relative weight of the component")


@dataclass(frozen=True)
class ProbabilityConfig:
    """The ``probability`` section: where the lost person may be (one of three inputs)."""

    raster: Path | None = key(
        None,
        kind="file",
        unit="path",
        doc="probability-of-containment GeoTIFF, any CRS, any scale (normalised)",
    )
    gaussians: tuple[GaussianSpec, ...] | None = key(
        None,
        kind="gaussians",
        section=GaussianSpec,
        doc="a Gaussian mixture: {crs: EPSG:4326, components: [{mean: [lon, lat], sigma_m: [major, "
        "minor], angle_deg, weight}]}",
    )
    gaussians_crs: str = "EPSG:4326"  # probability.gaussians.crs
    samples: Path | None = key(
        None,
        kind="file",
        unit="path",
        doc="CSV of points, header lon,lat or x,y (+ optional weight), e.g. drift-model particles",
    )
    samples_crs: str = key(
        "EPSG:4326", kind="crs", name="crs", when=("samples", None), doc="CRS of samples given as x,y"
    )
    components: int | str = key(
        "auto", kind="auto_or_integer", ge=1, doc='mixture size: "auto" (BIC) or an integer <= max_components'
    )
    max_components: int = key(8, kind="integer", ge=1, doc='upper bound of components for "auto"')
    n_samples: int = key(20000, kind="integer", ge=100, doc="raster input: weighted draws fed to the EM fit")


@dataclass(frozen=True)
class AreaConfig:
    """The ``area`` section: the region searched (at most one of its keys)."""

    mass: float | None = key(
        0.9,
        kind="number",
        unit="0..1",
        gt=0,
        lt=1,
        doc="search the smallest region holding this probability mass",
    )
    density: float | None = key(
        None, kind="number", unit="1/m²", gt=0, doc="instead of mass: the region above this mixture density"
    )


@dataclass(frozen=True)
class SensorConfig:
    """``coverage.sensor``: a camera footprint that sets the lanes."""

    fov_deg: float = key(
        kind="number", unit="°", gt=0, lt=180, required=True, doc="field of view across the track"
    )
    overlap: float = key(
        0.2, kind="number", unit="0..1", ge=0, lt=1, doc="share of a footprint the next lane overlaps"
    )


@dataclass(frozen=True)
class DetectionSensorConfig:
    """The ``sensor`` section: what a UAV detects (``fm2plan.coverage.sensors``)."""

    kind: str = key(
        "swath",
        kind="choice",
        choices=SENSOR_KINDS,
        doc="what a UAV detects, for the POS of the report: swath (definite range as wide as the lanes), "
        "camera or sweep_width",
    )
    hfov_deg: float | None = key(
        None,
        kind="number",
        unit="°",
        gt=0,
        lt=180,
        required=True,
        when=("kind", ("camera",)),
        doc="with kind camera: field of view across the track",
    )
    image_px: int | None = key(
        None,
        kind="integer",
        unit="px",
        ge=1,
        required=True,
        when=("kind", ("camera",)),
        doc="with kind camera: pixels across the image",
    )
    target_size_m: float = key(
        0.5,
        kind="number",
        unit="m",
        gt=0,
        le=100,
        when=("kind", ("camera",)),
        doc="with kind camera: size of the target",
    )
    min_px: float = key(
        4.0,
        kind="number",
        unit="px",
        gt=0,
        le=10_000,
        when=("kind", ("camera",)),
        doc="with kind camera: pixels the target must span to be detected (NSARC UAS guidance)",
    )
    p_detect: float = key(
        0.8,
        kind="number",
        unit="0..1",
        gt=0,
        le=1,
        when=("kind", ("camera",)),
        doc="with kind camera: probability of detection of one pass with the target in view",
    )
    sweep_width_m: float | None = key(
        None,
        kind="number",
        unit="m",
        gt=0,
        le=MAX_HEIGHT_M * 10,
        required=True,
        when=("kind", ("sweep_width",)),
        doc="with kind sweep_width: the IAMSAR sweep width W",
    )
    law: str = key(
        "inverse-cube",
        kind="choice",
        choices=DETECTION_LAWS,
        when=("kind", ("sweep_width",)),
        doc="with kind sweep_width: Koopman's detection law",
    )


@dataclass(frozen=True)
class CoverageConfig:
    """The ``coverage`` section: the lanes and the pattern flown over the zones."""

    lane_spacing_m: float | None = key(
        None,
        kind="number",
        unit="m",
        gt=0,
        default_doc=f"from the sensor ({DEFAULT_LANE_SPACING_M:g} for a swath)",
        doc="lane (track) spacing; instead of coverage.sensor",
    )
    sensor: SensorConfig | None = key(
        None,
        kind="section",
        section=SensorConfig,
        doc="instead of lane_spacing_m: {fov_deg, overlap}, lane = 2·h·tan(fov/2)·(1 − overlap)",
    )
    start: tuple[float, float] | None = key(
        None,
        kind="lonlat",
        unit="[lon, lat]",
        nullable=True,
        doc="the path starts at the end nearest this point",
    )
    turnaround_m: float | None = key(
        None,
        kind="number",
        unit="m",
        ge=0,
        le=MAX_HEIGHT_M,
        default_doc="from the tube radius (and a fixed-wing's turn radius)",
        doc="transects are extended this far beyond the zone edge, for the turn to happen outside it",
    )
    pattern: str = key(
        "pos",
        kind="choice",
        choices=PATTERN_NAMES,
        doc="pos: the formation sweeps abreast as one wide sensor, the densest ground first, in the order "
        "of least expected time to detection; paper: the paper's zigzag of least length",
    )
    budget_s: float | None = key(
        None,
        kind="number",
        unit="s",
        gt=0,
        when=("pattern", ("pos",)),
        default_doc="none: every zone at the formation's width",
        doc="survey time available (the lanes' flight): shared among the zones by Stone's allocation",
    )


@dataclass(frozen=True)
class FlightConfig:
    """The ``flight`` section: heights, the vehicle envelope and the batteries."""

    height_agl_m: float = key(
        60.0, kind="number", unit="m", gt=0, le=MAX_HEIGHT_M, doc="flight height above the ground"
    )
    min_agl_m: float = key(
        30.0,
        kind="number",
        unit="m",
        gt=0,
        default_doc="30, at most half of height_agl_m",
        doc="never below this height above the surface (< height_agl_m)",
    )
    # the envelope's keys: defaults from core.envelope (per vehicle: VEHICLE_DEFAULTS)
    vehicle: str = key(
        Envelope.vehicle,
        kind="choice",
        choices=VEHICLES,
        doc="the UAVs' kind; surface: the leader is a vessel on the sea surface, its followers are "
        "formation.followers",
    )
    max_speed_mps: float = key(
        Envelope.max_speed_mps,
        kind="number",
        unit="m/s",
        gt=0,
        le=MAX_SPEED_MPS,
        default_doc=f"{Envelope.max_speed_mps:g}, surface {VEHICLE_DEFAULTS['surface']['max_speed_mps']:g}",
        doc="hard cap on every UAV's 3D speed at every instant",
    )
    cruise_speed_mps: float = key(
        Envelope.cruise_speed_mps,
        kind="number",
        unit="m/s",
        gt=0,
        le=MAX_SPEED_MPS,
        default_doc="flight.max_speed_mps",
        doc="survey speed the leader aims for (<= max_speed_mps)",
    )
    max_climb_mps: float = key(
        Envelope.max_climb_mps,
        kind="number",
        unit="m/s",
        gt=0,
        le=MAX_SPEED_MPS,
        default_doc="multirotor 3, fixed-wing 5, surface 0.5",
        doc="climb rate limit (PX4 MPC_Z_V_AUTO_UP; ArduPlane/PX4 TECS)",
    )
    max_descent_mps: float = key(
        Envelope.max_descent_mps,
        kind="number",
        unit="m/s",
        gt=0,
        le=MAX_SPEED_MPS,
        default_doc="multirotor 1.5, fixed-wing 5, surface 0.5",
        doc="descent rate limit (PX4 MPC_Z_V_AUTO_DN; TECS sink)",
    )
    max_accel_mps2: float = key(
        Envelope.max_accel_mps2,
        kind="number",
        unit="m/s²",
        gt=0,
        le=MAX_ACCEL_MPS2,
        default_doc=f"{Envelope.max_accel_mps2:g}, surface {VEHICLE_DEFAULTS['surface']['max_accel_mps2']:g}",
        doc="limit on the magnitude of the 3D acceleration (ArduCopter WPNAV_ACCEL)",
    )
    min_speed_mps: float = key(
        Envelope.min_speed_mps,
        kind="number",
        unit="m/s",
        gt=0,
        when=("vehicle", ("fixed-wing",)),
        default_doc="0.75 × cruise_speed_mps",
        doc="fixed-wing only: lowest horizontal speed (ArduPlane AIRSPEED_MIN), < cruise_speed_mps",
    )
    max_bank_deg: float | None = key(
        Envelope.max_bank_deg,
        kind="number",
        unit="°",
        gt=0,
        lt=MAX_BANK_DEG,
        when=("vehicle", ("fixed-wing",)),
        default=VEHICLE_DEFAULTS["fixed-wing"]["max_bank_deg"],
        doc="fixed-wing only: bank limit; the turn radius is at least v² / (g tan φ)",
    )
    turn_radius_m: float | None = key(
        None,
        kind="number",
        unit="m",
        gt=0,
        le=MAX_HEIGHT_M,
        when=("vehicle", ("surface",)),
        default=VEHICLE_DEFAULTS["surface"]["turn_radius_m"],
        doc="surface only: the vessel's tightest turn; its track is remade to turn no tighter",
    )
    endurance_s: float | None = key(
        None,
        kind="number",
        unit="s",
        gt=0,
        le=MAX_ENDURANCE_S,
        needs="launch",
        default_doc="none: one flight",
        doc="with launch: the airborne time one battery allows; the survey is cut into sorties",
    )
    reserve: float = key(
        0.2, kind="number", unit="0..1", ge=0, lt=1, doc="share of the endurance kept in reserve"
    )
    turnaround_s: float = key(
        600.0,
        kind="number",
        unit="s",
        ge=0,
        le=MAX_ENDURANCE_S,
        doc="ground time between sorties (battery swap)",
    )


@dataclass(frozen=True)
class AirspaceConfig:
    """The ``airspace`` section: the ceiling, the no-fly zones and the obstacles."""

    ceiling_agl_m: float | None = key(
        None,
        kind="number",
        unit="m",
        gt=0,
        le=MAX_HEIGHT_M,
        default_doc="none",
        doc="no UAV ever higher than this over the surface (e.g. 120)",
    )
    no_fly: Path | None = key(
        None,
        kind="file",
        unit="path",
        default_doc="none",
        doc="GeoJSON (RFC 7946, lon/lat) of Polygon / MultiPolygon features no UAV ever enters",
    )
    obstacles: Path | None = key(
        None,
        kind="file",
        unit="path",
        default_doc="none",
        doc="GeoJSON of Point (masts; height_m, optional radius_m) and LineString (power lines; height_m) "
        "features every UAV keeps min_separation_m from",
    )


@dataclass(frozen=True)
class TransitConfig:
    """The ``transit`` section: how sorties fly between the site and the survey
    (:class:`fm2plan.flight.transit.TransitLevel`)."""

    mode: str = key(
        "auto",
        kind="choice",
        choices=TRANSIT_MODES,
        doc="level: climb once, cruise level, descend once; terrain: follow it at height_agl_m; auto: "
        "per leg the fastest",
    )
    altitude_m: float | None = key(
        None,
        kind="number",
        unit="m (DEM datum)",
        ge=-MAX_HEIGHT_M,
        le=MAX_HEIGHT_M,
        when=("mode", ("level", "auto")),
        default_doc="the lowest that clears",
        doc="with mode level or auto: the level's altitude",
    )


@dataclass(frozen=True)
class LaunchConfig:
    """The ``launch`` section: the crew's site."""

    at: tuple[float, float] = key(
        kind="lonlat", unit="[lon, lat]", required=True, doc="the UAVs take off there and land there"
    )


@dataclass(frozen=True)
class LandingConfig:
    """The ``landing`` section (with a launch site)."""

    at: tuple[float, float] | None = key(
        None, kind="lonlat", unit="[lon, lat]", default_doc="the launch site", doc="where the UAVs land"
    )
    mode: str = key(
        "land",
        kind="choice",
        choices=LANDING_RETURNS,
        name="return",
        doc="land (NAV_LAND at the landing site) or rtl (NAV_RETURN_TO_LAUNCH)",
    )


@dataclass(frozen=True)
class SmoothingConfig:
    """The ``smoothing`` section: the 3D tube and the FM² velocity map."""

    tube_radius_m: float = key(
        45.0, kind="number", unit="m", gt=0, doc="radius of the 3D tube around the lifted zigzag"
    )
    saturation_m: float = key(
        30.0,
        kind="number",
        unit="m",
        gt=0,
        doc="FM² saturation distance of W (clearance beyond which speed is full)",
    )


@dataclass(frozen=True)
class SurfaceConfig:
    """The ``surface`` section: a surface leader's (``flight.vehicle: surface``) room from the coast."""

    coast_clearance_m: float = key(
        100.0,
        kind="number",
        unit="m",
        ge=0,
        le=MAX_HEIGHT_M * 10,
        doc="the vessel's least distance from land (the DEM at or above terrain.sea_level_m)",
    )


_UNDERWATER = VEHICLE_DEFAULTS["underwater"]


@dataclass(frozen=True)
class FollowerConfig:
    """One follower's vehicle (``formation.followers[i]``): an underwater vehicle below a
    surface leader, with its own limits and its depth band."""

    vehicle: str = key(
        FOLLOWER_VEHICLES[0], kind="choice", choices=FOLLOWER_VEHICLES, doc="the follower's kind"
    )
    max_speed_mps: float = key(
        _UNDERWATER["max_speed_mps"],
        kind="number",
        unit="m/s",
        gt=0,
        le=MAX_SPEED_MPS,
        doc="cap on its 3D speed (> its vertical rates)",
    )
    max_climb_mps: float = key(
        _UNDERWATER["max_climb_mps"],
        kind="number",
        unit="m/s",
        gt=0,
        le=MAX_SPEED_MPS,
        doc="climb rate limit",
    )
    max_descent_mps: float = key(
        _UNDERWATER["max_descent_mps"],
        kind="number",
        unit="m/s",
        gt=0,
        le=MAX_SPEED_MPS,
        doc="descent (dive) rate limit",
    )
    max_accel_mps2: float = key(
        _UNDERWATER["max_accel_mps2"],
        kind="number",
        unit="m/s²",
        gt=0,
        le=MAX_ACCEL_MPS2,
        doc="limit on the magnitude of its 3D acceleration",
    )
    min_depth_m: float = key(
        5.0, kind="number", unit="m", ge=0, le=MAX_HEIGHT_M, doc="least depth below the sea surface"
    )
    seabed_clearance_m: float = key(
        10.0, kind="number", unit="m", gt=0, le=MAX_HEIGHT_M, doc="least height above the seabed"
    )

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
    """The ``formation`` section: the shape the UAVs fly."""

    shape: str = key("leader-only", kind="choice", choices=SHAPES, doc="the formation's shape")
    spacing_m: float = key(
        100.0,
        kind="number",
        unit="m",
        gt=0,
        le=MAX_HEIGHT_M,
        doc="leader–follower distance of the built-in shapes",
    )
    offsets_m: tuple[tuple[float, float, float], ...] | None = key(
        None,
        kind="triples",
        unit="m",
        ge=-MAX_HEIGHT_M,
        le=MAX_HEIGHT_M,
        required=True,
        when=("shape", ("custom",)),
        doc="custom only: [[back, right, up], ...] per follower in the leader's frame",
    )
    min_separation_m: float = key(
        50.0, kind="number", unit="m", gt=0, le=MAX_HEIGHT_M, doc="minimum distance between any two UAVs"
    )
    cycle_s: float = key(5.0, kind="number", unit="s", gt=0, le=3600, doc="replanning cycle of the followers")
    window_m: float | None = key(
        None,
        kind="number",
        unit="m",
        gt=0,
        default_doc="from the speed, the cycle and the shape",
        doc="half-width of each follower's local FM² window",
    )
    followers: tuple[FollowerConfig, ...] | None = key(
        None,
        kind="followers",
        section=FollowerConfig,
        when=("flight.vehicle", ("surface",)),
        doc="with flight.vehicle surface (required when the shape has followers): the vehicles below "
        "the vessel, one mapping (every follower) or a list of "
        "them, one per follower in the shape's order: {vehicle: underwater, max_speed_mps, max_climb_mps, "
        "max_descent_mps, max_accel_mps2, min_depth_m, seabed_clearance_m}",
    )


@dataclass(frozen=True)
class OutputConfig:
    """The ``output`` section."""

    dir: Path = key(kind="folder", unit="path", default_doc="out/<name>", doc="output folder")
    formats: tuple[str, ...] = key(
        FORMATS, kind="formats", choices=FORMATS, doc="the output formats written (default: all)"
    )


@dataclass(frozen=True)
class TeamConfig:
    """One item of ``teams``."""

    name: str = key(kind="name", default_doc="team-<k>", doc="the team's name (names its output folder)")
    launch: LaunchConfig | None = key(
        None, kind="section", section=LaunchConfig, doc="the team's site (default: the mission's)"
    )
    formation: FormationConfig | None = key(
        None, kind="section", section=FormationConfig, doc="the team's formation (default: the mission's)"
    )


@dataclass(frozen=True)
class Mission:
    """A mission file: the top-level keys and sections."""

    name: str = key(
        kind="name",
        required=True,
        doc="mission name: letters, digits, '.', '_', '-' (names the default output folder)",
    )
    seed: int = key(
        kind="integer",
        ge=0,
        default=DEFAULT_SEED,
        doc="seed of every random step (same mission, same output)",
    )
    terrain: TerrainConfig = key(kind="section", section=TerrainConfig, required=True, doc="the surface")
    probability: ProbabilityConfig = key(
        kind="section", section=ProbabilityConfig, required=True, doc="the probability input"
    )
    area: AreaConfig = key(kind="section", section=AreaConfig, doc="the region searched")
    coverage: CoverageConfig = key(kind="section", section=CoverageConfig, doc="the lanes and the pattern")
    flight: FlightConfig = key(kind="section", section=FlightConfig, doc="heights, envelope, batteries")
    smoothing: SmoothingConfig = key(kind="section", section=SmoothingConfig, doc="the 3D path's smoothing")
    formation: FormationConfig = key(kind="section", section=FormationConfig, doc="the formation")
    output: OutputConfig = key(kind="section", section=OutputConfig, doc="the outputs")
    airspace: AirspaceConfig = key(
        AirspaceConfig(), kind="section", section=AirspaceConfig, doc="ceiling, no-fly zones, obstacles"
    )
    sensor: DetectionSensorConfig = key(
        DetectionSensorConfig(), kind="section", section=DetectionSensorConfig, doc="what a UAV detects"
    )
    launch: LaunchConfig | None = key(
        None,
        kind="section",
        section=LaunchConfig,
        doc="the crew's site; without it the plan starts and ends in the air over the area",
    )
    landing: LandingConfig | None = key(
        None, kind="section", section=LandingConfig, needs="launch", doc="with launch: where the UAVs land"
    )
    transit: TransitConfig = key(
        TransitConfig(),
        kind="section",
        section=TransitConfig,
        needs="launch",
        doc="with launch: the sorties' legs to and from the site",
    )
    teams: tuple[TeamConfig, ...] = key(
        (),
        kind="teams",
        section=TeamConfig,
        ge=1,
        le=MAX_TEAMS,
        default_doc="one team",
        doc="{count: K} or a list of teams [{name, launch: {at}, formation: {...}}, ...]: one sector each",
    )
    surface: SurfaceConfig | None = key(
        None,
        kind="section",
        section=SurfaceConfig,
        when=("flight.vehicle", ("surface",)),
        doc="with flight.vehicle surface: the vessel's room from the coast",
    )
    source: Path | None = None  # the YAML file it was read from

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
        whole lane widths, at the flight height (below a surface leader at their depths:
        :func:`fm2plan.mission.sensing.abreast_offsets`). A fixed-wing keeps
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

            return abreast_offsets(f.shape, s, lane_spacing_of(self), level=not self.maritime)
        if f.shape == "line":
            return ((s, 0.0, 0.0), (2 * s, 0.0, 0.0))
        if f.shape == "triangle":
            half = s * math.sin(math.radians(30.0))
            back = s * math.cos(math.radians(30.0))
            return ((back, -half, 0.0), (back, half, 0.0))
        # pyramid: four followers in a square behind and below the leader (paper Fig. 23)
        h = s / 2
        return ((h, -h, -h), (h, h, -h), (s + h, -h, -h), (s + h, h, -h))


#: Per section, the keys of which a mission gives exactly one (the loader's "needs exactly one of",
#: the JSON Schema's ``oneOf``).
EXACTLY_ONE = {"terrain": ("dem", "flat"), "probability": ("raster", "gaussians", "samples")}
#: Per section, the keys of which a mission gives at most one (``area``: none is the default mass).
AT_MOST_ONE = {"area": ("mass", "density"), "coverage": ("lane_spacing_m", "spacing_m", "sensor")}
#: The sections an empty mapping leaves as not given (their keys' ``required`` holds only in a
#: mapping that is not empty): ``launch: {}`` is no launch site.
EMPTY_IS_ABSENT = (AreaConfig, LaunchConfig, LandingConfig, TransitConfig)
#: Old names still read (with a warning): ``section.old`` -> the key it now is.
RENAMED = {"coverage.spacing_m": "lane_spacing_m"}
