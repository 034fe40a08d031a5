"""Mission file: YAML -> validated, typed :class:`Mission`.

One dataclass per section; each key equals the keyword of the function it feeds (STYLE rule 5).
Relative paths are resolved against the folder of the YAML file. Every error is a
:class:`~fm2plan.errors.MissionError` naming the field (``flight.height_agl_m: must be > 0``), and
unknown keys are errors, so a typo is never silently ignored.

This module imports yaml and the standard library only (it is on the ``--help`` path).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from fm2plan.core.envelope import DEFAULTS, VEHICLES, Envelope
from fm2plan.errors import MissionError

SHAPES = ("leader-only", "line", "triangle", "pyramid", "custom")
# Physical bounds: a value beyond them is a typo or a unit mistake, never a vehicle.
MAX_SPEED_MPS = 150.0
MAX_HEIGHT_M = 10_000.0
MAX_ACCEL_MPS2 = 50.0
MAX_BANK_DEG = 80.0
MAX_ENDURANCE_S = 1.0e6
FORMATS = ("geojson", "csv", "plan", "waypoints", "gpx", "png", "html")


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
    dem: tuple[Path, ...] | None = None   # one DEM (GeoTIFF, VRT; any CRS) or its tiles: DemFiles
    flat: float | None = None     # altitude of a flat surface (sea: 0.0), metres
    cell_m: float = 15.0          # planning cell in x and y, metres
    cell_z_m: float = 15.0        # vertical cell of the smoothing grid, metres
    crs: str | None = None        # planning CRS override (default: DEM's if metric, else local UTM)
    margin_m: float = 1000.0      # margin around the probability input (the grid box), metres
    sea_level_m: float | None = 0.0  # heights are kept over max(DEM, sea level); None: off


@dataclass(frozen=True)
class GaussianSpec:
    mean: tuple[float, float]         # in probability.gaussians.crs (lon, lat by default)
    sigma_m: tuple[float, float]      # major, minor standard deviations, metres
    angle_deg: float = 0.0            # major axis, degrees counter-clockwise from east
    weight: float = 1.0


@dataclass(frozen=True)
class ProbabilityConfig:
    raster: Path | None = None
    gaussians: tuple[GaussianSpec, ...] | None = None
    gaussians_crs: str = "EPSG:4326"
    samples: Path | None = None
    samples_crs: str = "EPSG:4326"
    components: int | str = "auto"    # "auto" (BIC) or a fixed number
    max_components: int = 8
    n_samples: int = 20000            # raster input: weighted draws fed to the EM fit


@dataclass(frozen=True)
class AreaConfig:
    mass: float | None = 0.9
    density: float | None = None


@dataclass(frozen=True)
class SensorConfig:
    fov_deg: float
    overlap: float = 0.2


@dataclass(frozen=True)
class CoverageConfig:
    spacing_m: float | None = 150.0
    sensor: SensorConfig | None = None
    start: tuple[float, float] | None = None   # lon, lat
    turnaround_m: float | None = None          # transects extended beyond the zone edge (None: auto)


@dataclass(frozen=True)
class FlightConfig:
    height_agl_m: float = 60.0
    min_agl_m: float = 30.0
    vehicle: str = "multirotor"
    max_speed_mps: float = 12.0
    cruise_speed_mps: float = 12.0
    max_climb_mps: float = 3.0
    max_descent_mps: float = 1.5
    max_accel_mps2: float = 2.5
    min_speed_mps: float = 0.0          # fixed-wing only
    max_bank_deg: float | None = None   # fixed-wing only
    endurance_s: float | None = None    # airborne time one battery allows; None: one sortie
    reserve: float = 0.2                # share of the endurance kept in reserve
    turnaround_s: float = 600.0         # ground time between sorties (battery swap)


@dataclass(frozen=True)
class AirspaceConfig:
    ceiling_agl_m: float | None = None
    no_fly: Path | None = None        # GeoJSON (RFC 7946) of Polygon / MultiPolygon features
    obstacles: Path | None = None     # GeoJSON of Point / LineString features with height_m


@dataclass(frozen=True)
class LaunchConfig:
    at: tuple[float, float]           # lon, lat of the crew's site


@dataclass(frozen=True)
class LandingConfig:
    at: tuple[float, float] | None = None     # lon, lat; None: the launch site
    mode: str = "land"                        # "land" (NAV_LAND) or "rtl" (NAV_RETURN_TO_LAUNCH)


@dataclass(frozen=True)
class SmoothingConfig:
    tube_radius_m: float = 45.0
    saturation_m: float = 30.0


@dataclass(frozen=True)
class FormationConfig:
    shape: str = "leader-only"
    spacing_m: float = 100.0
    offsets_m: tuple[tuple[float, float, float], ...] | None = None   # [back, right, up]
    min_separation_m: float = 50.0
    cycle_s: float = 5.0              # replanning cycle, seconds of flight
    window_m: float | None = None     # local FM² window half-width (default from spacing)


@dataclass(frozen=True)
class OutputConfig:
    dir: Path
    formats: tuple[str, ...] = FORMATS


@dataclass(frozen=True)
class TeamConfig:
    name: str
    launch: LaunchConfig | None = None          # None: the mission's launch site (if any)
    formation: FormationConfig | None = None    # None: the mission's formation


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
    launch: LaunchConfig | None = None     # None: the plan starts and ends in the air
    landing: LandingConfig | None = None   # with a launch: where the UAVs land (default there)
    teams: tuple[TeamConfig, ...] = ()     # empty: one team (the formation above)
    source: Path | None = None        # the YAML file it was read from

    def team_mission(self, k: int) -> "Mission":
        """Team ``k`` (0-based) as a one-team mission of its own: its launch site (landing
        there) and formation, a seed derived from the mission's and ``k`` (the same whichever
        way the teams are planned), output in ``<dir>/team-<k+1>``."""
        import numpy as np

        t = self.teams[k]
        launch = t.launch or self.launch
        landing = LandingConfig(mode=self.landing.mode if self.landing else "land") \
            if t.launch is not None else self.landing
        seed = int(np.random.SeedSequence([self.seed, k]).generate_state(1)[0] % 2**31)
        return replace(self, name=f"{self.name}-{t.name}", seed=seed,
                       formation=t.formation or self.formation, launch=launch, landing=landing,
                       output=replace(self.output, dir=self.output.dir / f"team-{k + 1}"),
                       teams=())

    @property
    def envelope(self) -> Envelope:
        """The vehicle envelope every UAV of the mission is planned within."""
        f = self.flight
        return Envelope(vehicle=f.vehicle, max_speed_mps=f.max_speed_mps,
                        cruise_speed_mps=f.cruise_speed_mps, max_climb_mps=f.max_climb_mps,
                        max_descent_mps=f.max_descent_mps, max_accel_mps2=f.max_accel_mps2,
                        min_speed_mps=f.min_speed_mps, max_bank_deg=f.max_bank_deg,
                        ceiling_agl_m=self.airspace.ceiling_agl_m)

    @property
    def lane_m(self) -> float:
        """Track spacing: ``coverage.spacing_m`` or the sensor footprint × (1 − overlap)."""
        c = self.coverage
        if c.sensor is not None:
            footprint = 2.0 * self.flight.height_agl_m * math.tan(math.radians(c.sensor.fov_deg) / 2)
            return footprint * (1.0 - c.sensor.overlap)
        assert c.spacing_m is not None
        return c.spacing_m

    @property
    def offsets(self) -> tuple[tuple[float, float, float], ...]:
        """Follower offsets [back, right, up] in the leader's frame, metres."""
        f = self.formation
        s = f.spacing_m
        if f.shape == "custom":
            return f.offsets_m or ()
        if f.shape == "leader-only":
            return ()
        if f.shape == "line":
            return ((s, 0.0, 0.0), (2 * s, 0.0, 0.0))
        if f.shape == "triangle":
            half = s * math.sin(math.radians(30.0))
            back = s * math.cos(math.radians(30.0))
            return ((back, -half, 0.0), (back, half, 0.0))
        # pyramid: four followers in a square behind and below the leader (paper Fig. 23)
        h = s / 2
        return ((h, -h, -h), (h, h, -h), (s + h, -h, -h), (s + h, h, -h))


# ---------------------------------------------------------------------------------------------
# reading


class _Section:
    """Pops keys from one mapping, naming the field in every error; unknown keys are errors."""

    def __init__(self, data: Any, where: str):
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise MissionError("must be a mapping", where or "mission")
        self.data = dict(data)
        self.where = where

    def path(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = None) -> Any:
        return self.data.pop(key, default)

    def number(self, key: str, default: Any = None, *, gt: float | None = None,
               ge: float | None = None, lt: float | None = None, le: float | None = None,
               required: bool = False) -> float | None:
        if key not in self.data:
            if required:
                raise MissionError("is required", self.path(key))
            return default
        v = self.data.pop(key)
        return _number(v, self.path(key), gt=gt, ge=ge, lt=lt, le=le)

    def integer(self, key: str, default: Any = None, *, ge: int | None = None) -> int | None:
        if key not in self.data:
            return default
        v = self.data.pop(key)
        if isinstance(v, bool) or not isinstance(v, int):
            raise MissionError("must be an integer", self.path(key))
        if ge is not None and v < ge:
            raise MissionError(f"must be >= {ge}", self.path(key))
        return v

    def string(self, key: str, default: Any = None, *, required: bool = False) -> str | None:
        if key not in self.data:
            if required:
                raise MissionError("is required", self.path(key))
            return default
        v = self.data.pop(key)
        if not isinstance(v, str) or not v.strip():
            raise MissionError("must be a non-empty string", self.path(key))
        return v

    def section(self, key: str) -> "_Section":
        return _Section(self.data.pop(key, None), self.path(key))

    def done(self) -> None:
        if self.data:
            key = sorted(map(str, self.data))[0]
            raise MissionError("unknown key", self.path(key))


def _number(v: Any, where: str, *, gt=None, ge=None, lt=None, le=None) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise MissionError("must be a number", where)
    v = float(v)
    if not math.isfinite(v):
        raise MissionError("must be finite", where)
    if gt is not None and not v > gt:
        raise MissionError(f"must be > {gt:g}", where)
    if ge is not None and not v >= ge:
        raise MissionError(f"must be >= {ge:g}", where)
    if lt is not None and not v < lt:
        raise MissionError(f"must be < {lt:g}", where)
    if le is not None and not v <= le:
        raise MissionError(f"must be <= {le:g}", where)
    return v


def _pair(v: Any, where: str, *, gt: float | None = None) -> tuple[float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise MissionError("must be a list of two numbers", where)
    return (_number(v[0], f"{where}[0]", gt=gt), _number(v[1], f"{where}[1]", gt=gt))


def _lonlat(v: Any, where: str) -> tuple[float, float]:
    lon, lat = _pair(v, where)
    if not -90.0 <= lat <= 90.0:
        raise MissionError("latitude must be within [-90, 90]", where)
    if not -180.0 <= lon <= 360.0:
        raise MissionError("longitude must be within [-180, 360]", where)
    return lon, lat


def _file(base: Path, v: Any, where: str) -> Path:
    if not isinstance(v, str) or not v.strip():
        raise MissionError("must be a file path", where)
    p = Path(v).expanduser()
    if not p.is_absolute():
        p = base / p
    p = Path(_normpath(p))
    if not p.is_file():
        raise MissionError(f"file not found: {p}", where)
    return p


_GLOB = re.compile(r"[*?\[]")


def _dem_files(base: Path, v: Any, where: str) -> DemFiles:
    """``terrain.dem``: a file, a list of files, or a glob pattern (``*``, ``?``, ``[``).

    Each string holding a glob character is a pattern, resolved against ``base`` (the YAML
    folder) and expanded to the files it matches, sorted (``**`` matches sub-folders); any
    other string is one file that must exist. A list is taken in order (each item a file or a
    pattern), a file named twice is kept once. Errors name ``terrain.dem`` or
    ``terrain.dem[i]``.
    """
    if isinstance(v, list):
        if not v:
            raise MissionError("must be a file path, a list of them or a glob pattern", where)
        items = [(f"{where}[{i}]", x) for i, x in enumerate(v)]
    else:
        items = [(where, v)]
    out: list[Path] = []
    for w, x in items:
        if isinstance(x, str) and _GLOB.search(x):
            out += _glob_files(base, x, w)
        else:
            out.append(_file(base, x, w))
    return DemFiles(dict.fromkeys(out))


def _glob_files(base: Path, pattern: str, where: str) -> list[Path]:
    import glob

    p = Path(pattern).expanduser()
    full = str(p) if p.is_absolute() else str(Path(glob.escape(str(base))) / p)
    found = sorted({Path(_normpath(Path(m))) for m in glob.glob(full, recursive=True)
                    if Path(m).is_file()}, key=str)
    if not found:
        raise MissionError(f"no file matches {pattern!r} (in {base})", where)
    return found


def _normpath(p: Path) -> str:
    import os

    return os.path.normpath(str(p))


def _crs_string(v: Any, where: str) -> str:
    if not isinstance(v, (str, int)) or isinstance(v, bool):
        raise MissionError("must be a CRS string such as EPSG:4326", where)
    s = f"EPSG:{v}" if isinstance(v, int) else v.strip()
    if not s:
        raise MissionError("must be a CRS string such as EPSG:4326", where)
    return s


def _exactly_one(sec: _Section, keys: tuple[str, ...]) -> str:
    present = [k for k in keys if sec.has(k)]
    if len(present) != 1:
        names = " | ".join(keys)
        got = ", ".join(present) if present else "none"
        raise MissionError(f"needs exactly one of {names} (got {got})", sec.where)
    return present[0]


def _terrain(sec: _Section, base: Path) -> TerrainConfig:
    kind = _exactly_one(sec, ("dem", "flat"))
    dem = _dem_files(base, sec.raw("dem"), sec.path("dem")) if kind == "dem" else None
    flat = sec.number("flat") if kind == "flat" else None
    cell = sec.number("cell_m", 15.0, gt=0)
    cell_z = sec.number("cell_z_m", cell, gt=0)
    crs = sec.raw("crs")
    if crs is not None:
        crs = _crs_string(crs, sec.path("crs"))
    margin = sec.number("margin_m", 1000.0, ge=0)
    sea = 0.0
    if sec.has("sea_level_m"):
        v = sec.raw("sea_level_m")
        sea = None if v is None else _number(v, sec.path("sea_level_m"), ge=-MAX_HEIGHT_M,
                                                le=MAX_HEIGHT_M)
    sec.done()
    return TerrainConfig(dem=dem, flat=flat, cell_m=cell, cell_z_m=cell_z, crs=crs, margin_m=margin,
                         sea_level_m=sea)


def _gaussians(v: Any, where: str) -> tuple[tuple[GaussianSpec, ...], str]:
    sec = _Section(v, where)
    crs = _crs_string(sec.raw("crs", "EPSG:4326"), sec.path("crs"))
    comps = sec.raw("components")
    if not isinstance(comps, list) or not comps:
        raise MissionError("must be a non-empty list", sec.path("components"))
    out = []
    for i, c in enumerate(comps):
        cs = _Section(c, f"{sec.path('components')}[{i}]")
        if not cs.has("mean"):
            raise MissionError("is required", cs.path("mean"))
        mean = _pair(cs.raw("mean"), cs.path("mean"))
        if crs.upper() in ("EPSG:4326", "OGC:CRS84"):
            mean = _lonlat(mean, cs.path("mean"))
        if not cs.has("sigma_m"):
            raise MissionError("is required", cs.path("sigma_m"))
        sigma = _pair(cs.raw("sigma_m"), cs.path("sigma_m"), gt=0)
        if sigma[1] > sigma[0]:
            raise MissionError("major (first) must be >= minor (second)", cs.path("sigma_m"))
        angle = cs.number("angle_deg", 0.0)
        weight = cs.number("weight", 1.0, gt=0)
        cs.done()
        out.append(GaussianSpec(mean=mean, sigma_m=sigma, angle_deg=angle, weight=weight))
    sec.done()
    return tuple(out), crs


def _probability(sec: _Section, base: Path) -> ProbabilityConfig:
    kind = _exactly_one(sec, ("raster", "gaussians", "samples"))
    raster = _file(base, sec.raw("raster"), sec.path("raster")) if kind == "raster" else None
    gaussians, gcrs = (None, "EPSG:4326")
    if kind == "gaussians":
        gaussians, gcrs = _gaussians(sec.raw("gaussians"), sec.path("gaussians"))
    samples = _file(base, sec.raw("samples"), sec.path("samples")) if kind == "samples" else None
    scrs = _crs_string(sec.raw("crs", "EPSG:4326"), sec.path("crs")) if kind == "samples" else "EPSG:4326"
    comps = sec.raw("components", "auto")
    if comps != "auto":
        if isinstance(comps, bool) or not isinstance(comps, int) or comps < 1:
            raise MissionError("must be 'auto' or an integer >= 1", sec.path("components"))
    max_comps = sec.integer("max_components", 8, ge=1)
    if isinstance(comps, int) and comps > max_comps:
        raise MissionError(f"must be <= max_components ({max_comps})", sec.path("components"))
    n = sec.integer("n_samples", 20000, ge=100)
    sec.done()
    return ProbabilityConfig(raster=raster, gaussians=gaussians, gaussians_crs=gcrs,
                             samples=samples, samples_crs=scrs, components=comps,
                             max_components=max_comps, n_samples=n)


def _area(sec: _Section) -> AreaConfig:
    if not sec.data:
        return AreaConfig()
    kind = _exactly_one(sec, ("mass", "density"))
    mass = sec.number("mass", gt=0, lt=1) if kind == "mass" else None
    density = sec.number("density", gt=0) if kind == "density" else None
    sec.done()
    return AreaConfig(mass=mass, density=density)


def _coverage(sec: _Section) -> CoverageConfig:
    if sec.has("spacing_m") and sec.has("sensor"):
        raise MissionError("needs exactly one of spacing_m | sensor (got spacing_m, sensor)",
                           sec.where)
    sensor = None
    spacing = None
    if sec.has("sensor"):
        ss = sec.section("sensor")
        fov = ss.number("fov_deg", gt=0, lt=180, required=True)
        overlap = ss.number("overlap", 0.2, ge=0, lt=1)
        ss.done()
        sensor = SensorConfig(fov_deg=fov, overlap=overlap)
    else:
        spacing = sec.number("spacing_m", 150.0, gt=0)
    start = sec.raw("start")
    if start is not None:
        start = _lonlat(start, sec.path("start"))
    turnaround = sec.number("turnaround_m", None, ge=0, le=MAX_HEIGHT_M)
    sec.done()
    return CoverageConfig(spacing_m=spacing, sensor=sensor, start=start, turnaround_m=turnaround)


def _flight(sec: _Section) -> FlightConfig:
    h = sec.number("height_agl_m", 60.0, gt=0, le=MAX_HEIGHT_M)
    m = sec.number("min_agl_m", min(30.0, h / 2), gt=0)
    if m >= h:
        raise MissionError(f"must be < flight.height_agl_m ({h:g})", sec.path("min_agl_m"))
    vehicle = sec.string("vehicle", "multirotor")
    if vehicle not in VEHICLES:
        raise MissionError(f"must be one of {', '.join(VEHICLES)} (got {vehicle!r})",
                           sec.path("vehicle"))
    fixed = vehicle == "fixed-wing"
    v = sec.number("max_speed_mps", 12.0, gt=0, le=MAX_SPEED_MPS)
    cruise = sec.number("cruise_speed_mps", v, gt=0, le=MAX_SPEED_MPS)
    if cruise > v:
        raise MissionError(f"must be <= flight.max_speed_mps ({v:g})", sec.path("cruise_speed_mps"))
    climb0, descent0, accel0 = DEFAULTS[vehicle]
    climb = sec.number("max_climb_mps", climb0, gt=0, le=MAX_SPEED_MPS)
    descent = sec.number("max_descent_mps", descent0, gt=0, le=MAX_SPEED_MPS)
    accel = sec.number("max_accel_mps2", accel0, gt=0, le=MAX_ACCEL_MPS2)
    vmin, bank = 0.0, None
    for key in ("min_speed_mps", "max_bank_deg"):
        if sec.has(key) and not fixed:
            raise MissionError("is only used with vehicle: fixed-wing", sec.path(key))
    if fixed:
        vmin = sec.number("min_speed_mps", 0.75 * cruise, gt=0)
        if vmin >= cruise:
            raise MissionError(f"must be < flight.cruise_speed_mps ({cruise:g})",
                               sec.path("min_speed_mps"))
        bank = sec.number("max_bank_deg", 30.0, gt=0, lt=MAX_BANK_DEG)
    endurance = sec.number("endurance_s", None, gt=0, le=MAX_ENDURANCE_S)
    reserve = sec.number("reserve", 0.2, ge=0, lt=1)
    turnaround = sec.number("turnaround_s", 600.0, ge=0, le=MAX_ENDURANCE_S)
    sec.done()
    return FlightConfig(height_agl_m=h, min_agl_m=m, vehicle=vehicle, max_speed_mps=v,
                        cruise_speed_mps=cruise, max_climb_mps=climb, max_descent_mps=descent,
                        max_accel_mps2=accel, min_speed_mps=vmin, max_bank_deg=bank,
                        endurance_s=endurance, reserve=reserve, turnaround_s=turnaround)


def _airspace(sec: _Section, base: Path) -> AirspaceConfig:
    ceiling = sec.number("ceiling_agl_m", None, gt=0, le=MAX_HEIGHT_M)
    no_fly = _file(base, sec.raw("no_fly"), sec.path("no_fly")) if sec.has("no_fly") else None
    obstacles = (_file(base, sec.raw("obstacles"), sec.path("obstacles"))
                 if sec.has("obstacles") else None)
    sec.done()
    return AirspaceConfig(ceiling_agl_m=ceiling, no_fly=no_fly, obstacles=obstacles)


def _launch(sec: _Section) -> LaunchConfig | None:
    if not sec.data:
        return None
    if not sec.has("at"):
        raise MissionError("is required", sec.path("at"))
    at = _lonlat(sec.raw("at"), sec.path("at"))
    sec.done()
    return LaunchConfig(at=at)


def _landing(sec: _Section, launch: LaunchConfig | None) -> LandingConfig | None:
    if not sec.data:
        return LandingConfig() if launch is not None else None
    if launch is None:
        raise MissionError("needs a launch site (launch: {at: [lon, lat]})", sec.where)
    at = _lonlat(sec.raw("at"), sec.path("at")) if sec.has("at") else None
    mode = sec.string("return", "land")
    if mode not in ("land", "rtl"):
        raise MissionError(f"must be land or rtl (got {mode!r})", sec.path("return"))
    if mode == "rtl" and at is not None and at != launch.at:
        raise MissionError("rtl returns to the launch site: drop landing.at or use return: land",
                           sec.path("return"))
    sec.done()
    return LandingConfig(at=at, mode=mode)


def _smoothing(sec: _Section) -> SmoothingConfig:
    r = sec.number("tube_radius_m", 45.0, gt=0)
    s = sec.number("saturation_m", 30.0, gt=0)
    sec.done()
    return SmoothingConfig(tube_radius_m=r, saturation_m=s)


def _formation(sec: _Section) -> FormationConfig:
    shape = sec.string("shape", "leader-only")
    if shape not in SHAPES:
        raise MissionError(f"must be one of {', '.join(SHAPES)} (got {shape!r})", sec.path("shape"))
    spacing = sec.number("spacing_m", 100.0, gt=0, le=MAX_HEIGHT_M)
    offsets = None
    if sec.has("offsets_m"):
        raw = sec.raw("offsets_m")
        where = sec.path("offsets_m")
        if shape != "custom":
            raise MissionError("is only used with shape: custom", where)
        if not isinstance(raw, list) or not raw:
            raise MissionError("must be a non-empty list of [back, right, up]", where)
        rows = []
        for i, o in enumerate(raw):
            if not isinstance(o, (list, tuple)) or len(o) != 3:
                raise MissionError("must be [back, right, up] in metres", f"{where}[{i}]")
            rows.append(tuple(_number(v, f"{where}[{i}][{j}]", ge=-MAX_HEIGHT_M, le=MAX_HEIGHT_M)
                              for j, v in enumerate(o)))
        offsets = tuple(rows)
    elif shape == "custom":
        raise MissionError("is required with shape: custom", sec.path("offsets_m"))
    sep = sec.number("min_separation_m", 50.0, gt=0, le=MAX_HEIGHT_M)
    cycle = sec.number("cycle_s", 5.0, gt=0, le=3600)
    window = sec.number("window_m", None, gt=0)
    sec.done()
    return FormationConfig(shape=shape, spacing_m=spacing, offsets_m=offsets, min_separation_m=sep,
                           cycle_s=cycle, window_m=window)


def _output(sec: _Section, base: Path, name: str) -> OutputConfig:
    d = sec.raw("dir", f"out/{name}")
    if not isinstance(d, str) or not d.strip():
        raise MissionError("must be a folder path", sec.path("dir"))
    p = Path(d).expanduser()
    if not p.is_absolute():
        p = Path(_normpath(base / p))
    formats = sec.raw("formats", list(FORMATS))
    if not isinstance(formats, list) or not all(isinstance(f, str) for f in formats):
        raise MissionError(f"must be a list drawn from {', '.join(FORMATS)}", sec.path("formats"))
    for f in formats:
        if f not in FORMATS:
            raise MissionError(f"unknown format {f!r} (known: {', '.join(FORMATS)})",
                               sec.path("formats"))
    sec.done()
    return OutputConfig(dir=p, formats=tuple(dict.fromkeys(formats)))


_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


def parse_mission(data: Any, base: Path, source: Path | None = None) -> Mission:
    """Validate a mission given as a mapping; relative paths resolve against ``base``."""
    top = _Section(data, "")
    name = top.string("name", required=True)
    if not _NAME.match(name):
        raise MissionError("must be letters, digits, '.', '_' or '-' (it names output files)", "name")
    seed = top.integer("seed", 0, ge=0)
    if not top.has("terrain"):
        raise MissionError("is required", "terrain")
    if not top.has("probability"):
        raise MissionError("is required", "probability")
    terrain = _terrain(top.section("terrain"), base)
    probability = _probability(top.section("probability"), base)
    area = _area(top.section("area"))
    coverage = _coverage(top.section("coverage"))
    flight = _flight(top.section("flight"))
    smoothing = _smoothing(top.section("smoothing"))
    formation = _formation(top.section("formation"))
    output = _output(top.section("output"), base, name)
    airspace = _airspace(top.section("airspace"), base)
    launch = _launch(top.section("launch"))
    landing = _landing(top.section("landing"), launch)
    teams = _teams(top.raw("teams", None) if top.has("teams") else None)
    top.done()
    if flight.endurance_s is not None and launch is None:
        raise MissionError("needs a launch site (launch: {at: [lon, lat]}): sorties take off "
                           "and land there", "flight.endurance_s")
    m = Mission(name=name, seed=seed, terrain=terrain, probability=probability, area=area,
                coverage=coverage, flight=flight, smoothing=smoothing, formation=formation,
                output=output, airspace=airspace, launch=launch, landing=landing, teams=teams,
                source=source)
    _check_shape_separation(m)
    for k, t in enumerate(teams):
        if t.formation is not None:
            try:
                _check_shape_separation(replace(m, formation=t.formation))
            except MissionError as e:
                raise MissionError(e.message, f"teams[{k}].{e.where}") from None
    _check_ceiling(m)
    return m


MAX_TEAMS = 64


def _teams(raw) -> tuple[TeamConfig, ...]:
    """``teams: {count: K}`` or ``teams: [{name, launch: {at}, formation: {...}}, ...]``."""
    if raw is None:
        return ()
    if isinstance(raw, dict):
        sec = _Section(raw, "teams")
        if not sec.has("count"):
            raise MissionError("is required", "teams.count")
        k = sec.integer("count", ge=1)
        if k > MAX_TEAMS:
            raise MissionError(f"must be <= {MAX_TEAMS}", "teams.count")
        sec.done()
        return tuple(TeamConfig(name=f"team-{i + 1}") for i in range(k))
    if not isinstance(raw, list) or not raw:
        raise MissionError("must be {count: K} or a non-empty list of teams", "teams")
    if len(raw) > MAX_TEAMS:
        raise MissionError(f"must hold at most {MAX_TEAMS} teams", "teams")
    out, names = [], set()
    for i, item in enumerate(raw):
        sec = _Section(item, f"teams[{i}]")
        name = sec.string("name", f"team-{i + 1}")
        if not _NAME.match(name):
            raise MissionError("must be letters, digits, '.', '_' or '-'", sec.path("name"))
        if name in names:
            raise MissionError(f"team name {name!r} is used twice", sec.path("name"))
        names.add(name)
        launch = _launch(sec.section("launch"))
        formation = _formation(sec.section("formation")) if sec.has("formation") else None
        sec.done()
        out.append(TeamConfig(name=name, launch=launch, formation=formation))
    return tuple(out)


def _check_ceiling(m: Mission) -> None:
    """The flight height plus the formation's vertical offsets must fit under the ceiling."""
    c = m.airspace.ceiling_agl_m
    if c is None:
        return
    ups = [o[2] for o in m.offsets]
    top = m.flight.height_agl_m + max([0.0, *ups])
    if top > c:
        raise MissionError(f"flight.height_agl_m ({m.flight.height_agl_m:g}) plus the formation's "
                           f"highest offset ({max([0.0, *ups]):g}) is {top:g} m, above the ceiling "
                           f"({c:g} m)", "airspace.ceiling_agl_m")


def _check_shape_separation(m: Mission) -> None:
    """The undeformed shape must keep min_separation_m between every two UAVs (leader at 0)."""
    pts = [(0.0, 0.0, 0.0), *m.offsets]
    sep = m.formation.min_separation_m
    closest = min((math.dist(a, b) for i, a in enumerate(pts) for b in pts[i + 1:]),
                  default=math.inf)
    if closest < sep:
        field = "formation.offsets_m" if m.formation.shape == "custom" else "formation.spacing_m"
        raise MissionError(f"two UAVs of the shape are {closest:g} m apart, closer than "
                           f"formation.min_separation_m ({sep:g} m)", field)


def load_mission(path: str | Path) -> Mission:
    """Read and validate a mission YAML file.

    Raises
    ------
    MissionError
        The file is missing, is not YAML, or a field is malformed (the message names it).
    """
    import yaml

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionError("mission file not found", file=str(p)) from None
    except (OSError, UnicodeDecodeError) as e:
        raise MissionError(f"cannot read mission file: {e}", file=str(p)) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        raise MissionError(f"not valid YAML{at}", file=str(p)) from None
    if not isinstance(data, dict):
        raise MissionError("must be a YAML mapping of sections", file=str(p))
    try:
        return parse_mission(data, p.resolve().parent, source=p.resolve())
    except MissionError as e:
        e.file = str(p)
        raise
