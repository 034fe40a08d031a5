"""Mission loading: YAML -> validated, typed :class:`~fm2plan.mission.schema.Mission`.

Relative paths are resolved against the folder of the YAML file. Every error is a
:class:`~fm2plan.errors.MissionError` naming the field (``flight.height_agl_m: must be > 0``), and
unknown keys are errors, so a typo is never silently ignored. A key's default is read from its
field in :mod:`fm2plan.mission.schema` (``FlightConfig.height_agl_m``); only the defaults that
depend on another key (``min_agl_m``, ``cruise_speed_mps``, ``cell_z_m``, a fixed-wing's
``min_speed_mps``) are computed here.

This module imports yaml and the standard library only (it is on the ``--help`` path).
"""

from __future__ import annotations

import logging
import math
import re
from dataclasses import replace
from pathlib import Path
from typing import Any

from fm2plan.core.envelope import FOLLOWER_VEHICLES, MIN_SPEED_SHARE, VEHICLE_DEFAULTS, VEHICLES
from fm2plan.errors import MissionError
from fm2plan.mission.schema import (
    DEFAULT_OUTPUT_DIR,
    DEFAULT_SEED,
    DEFAULT_TEAM_NAME,
    DETECTION_LAWS,
    FORMATS,
    MAX_ACCEL_MPS2,
    MAX_BANK_DEG,
    MAX_ENDURANCE_S,
    MAX_HEIGHT_M,
    MAX_SPEED_MPS,
    MAX_TEAMS,
    PATTERN_NAMES,
    SENSOR_KINDS,
    SHAPES,
    TRANSIT_MODES,
    AirspaceConfig,
    AreaConfig,
    CoverageConfig,
    DemFiles,
    DetectionSensorConfig,
    FlightConfig,
    FollowerConfig,
    FormationConfig,
    GaussianSpec,
    LandingConfig,
    LaunchConfig,
    Mission,
    OutputConfig,
    ProbabilityConfig,
    SensorConfig,
    SmoothingConfig,
    SurfaceConfig,
    TeamConfig,
    TerrainConfig,
    TransitConfig,
)

__all__ = ["load_mission", "parse_mission"]


log = logging.getLogger(__name__)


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

    def number(
        self,
        key: str,
        default: Any = None,
        *,
        gt: float | None = None,
        ge: float | None = None,
        lt: float | None = None,
        le: float | None = None,
        required: bool = False,
    ) -> float | None:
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

    def section(self, key: str) -> _Section:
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
    found = sorted(
        {Path(_normpath(Path(m))) for m in glob.glob(full, recursive=True) if Path(m).is_file()}, key=str
    )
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
    cell = sec.number("cell_m", TerrainConfig.cell_m, gt=0)
    cell_z = sec.number("cell_z_m", cell, gt=0)
    crs = sec.raw("crs")
    if crs is not None:
        crs = _crs_string(crs, sec.path("crs"))
    margin = sec.number("margin_m", TerrainConfig.margin_m, ge=0)
    sea = TerrainConfig.sea_level_m
    if sec.has("sea_level_m"):
        v = sec.raw("sea_level_m")
        sea = None if v is None else _number(v, sec.path("sea_level_m"), ge=-MAX_HEIGHT_M, le=MAX_HEIGHT_M)
    sec.done()
    return TerrainConfig(
        dem=dem, flat=flat, cell_m=cell, cell_z_m=cell_z, crs=crs, margin_m=margin, sea_level_m=sea
    )


def _gaussians(v: Any, where: str) -> tuple[tuple[GaussianSpec, ...], str]:
    sec = _Section(v, where)
    crs = _crs_string(sec.raw("crs", ProbabilityConfig.gaussians_crs), sec.path("crs"))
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
        angle = cs.number("angle_deg", GaussianSpec.angle_deg)
        weight = cs.number("weight", GaussianSpec.weight, gt=0)
        cs.done()
        out.append(GaussianSpec(mean=mean, sigma_m=sigma, angle_deg=angle, weight=weight))
    sec.done()
    return tuple(out), crs


def _probability(sec: _Section, base: Path) -> ProbabilityConfig:
    kind = _exactly_one(sec, ("raster", "gaussians", "samples"))
    raster = _file(base, sec.raw("raster"), sec.path("raster")) if kind == "raster" else None
    gaussians, gcrs = (None, ProbabilityConfig.gaussians_crs)
    if kind == "gaussians":
        gaussians, gcrs = _gaussians(sec.raw("gaussians"), sec.path("gaussians"))
    samples = _file(base, sec.raw("samples"), sec.path("samples")) if kind == "samples" else None
    scrs = ProbabilityConfig.samples_crs
    if kind == "samples":
        scrs = _crs_string(sec.raw("crs", scrs), sec.path("crs"))
    comps = sec.raw("components", ProbabilityConfig.components)
    if comps != "auto":
        if isinstance(comps, bool) or not isinstance(comps, int) or comps < 1:
            raise MissionError("must be 'auto' or an integer >= 1", sec.path("components"))
    max_comps = sec.integer("max_components", ProbabilityConfig.max_components, ge=1)
    if isinstance(comps, int) and comps > max_comps:
        raise MissionError(f"must be <= max_components ({max_comps})", sec.path("components"))
    n = sec.integer("n_samples", ProbabilityConfig.n_samples, ge=100)
    sec.done()
    return ProbabilityConfig(
        raster=raster,
        gaussians=gaussians,
        gaussians_crs=gcrs,
        samples=samples,
        samples_crs=scrs,
        components=comps,
        max_components=max_comps,
        n_samples=n,
    )


def _area(sec: _Section) -> AreaConfig:
    if not sec.data:
        return AreaConfig()
    kind = _exactly_one(sec, ("mass", "density"))
    mass = sec.number("mass", gt=0, lt=1) if kind == "mass" else None
    density = sec.number("density", gt=0) if kind == "density" else None
    sec.done()
    return AreaConfig(mass=mass, density=density)


def _coverage(sec: _Section) -> CoverageConfig:
    if sec.has("spacing_m"):  # the key's name before the one vocabulary
        if sec.has("lane_spacing_m"):
            raise MissionError(
                "needs one of lane_spacing_m | spacing_m (spacing_m is its old name)", sec.where
            )
        log.warning("%s: deprecated, use coverage.lane_spacing_m (same meaning)", sec.path("spacing_m"))
        sec.data["lane_spacing_m"] = sec.data.pop("spacing_m")
    if sec.has("lane_spacing_m") and sec.has("sensor"):
        raise MissionError(
            "needs exactly one of lane_spacing_m | sensor (got lane_spacing_m, sensor)", sec.where
        )
    sensor = None
    spacing = None
    if sec.has("sensor"):
        ss = sec.section("sensor")
        fov = ss.number("fov_deg", gt=0, lt=180, required=True)
        overlap = ss.number("overlap", SensorConfig.overlap, ge=0, lt=1)
        ss.done()
        sensor = SensorConfig(fov_deg=fov, overlap=overlap)
    else:
        spacing = sec.number("lane_spacing_m", CoverageConfig.lane_spacing_m, gt=0)
    start = sec.raw("start")
    if start is not None:
        start = _lonlat(start, sec.path("start"))
    turnaround = sec.number("turnaround_m", CoverageConfig.turnaround_m, ge=0, le=MAX_HEIGHT_M)
    pattern = sec.string("pattern", CoverageConfig.pattern)
    if pattern not in PATTERN_NAMES:
        raise MissionError(f"must be one of {', '.join(PATTERN_NAMES)}, got {pattern!r}", sec.path("pattern"))
    sec.done()
    return CoverageConfig(
        lane_spacing_m=spacing, sensor=sensor, start=start, turnaround_m=turnaround, pattern=pattern
    )


def _sensor(sec: _Section, coverage: CoverageConfig) -> DetectionSensorConfig:
    d = DetectionSensorConfig
    kind = sec.string("kind", d.kind)
    if kind not in SENSOR_KINDS:
        raise MissionError(f"must be one of {', '.join(SENSOR_KINDS)}, got {kind!r}", sec.path("kind"))
    out = {"kind": kind}
    if kind == "camera":
        if coverage.sensor is not None:
            raise MissionError(
                "give the camera once: sensor (kind camera) or coverage.sensor", "coverage.sensor"
            )
        out["hfov_deg"] = sec.number("hfov_deg", gt=0, lt=180, required=True)
        n = sec.integer("image_px", ge=1)
        if n is None:
            raise MissionError("is required for a camera", sec.path("image_px"))
        out["image_px"] = n
        out["target_size_m"] = sec.number("target_size_m", d.target_size_m, gt=0, le=100)
        out["min_px"] = sec.number("min_px", d.min_px, gt=0, le=10_000)
        out["p_detect"] = sec.number("p_detect", d.p_detect, gt=0, le=1)
    elif kind == "sweep_width":
        out["sweep_width_m"] = sec.number("sweep_width_m", gt=0, le=MAX_HEIGHT_M * 10, required=True)
        law = sec.string("law", d.law)
        if law not in DETECTION_LAWS:
            raise MissionError(f"must be one of {', '.join(DETECTION_LAWS)}, got {law!r}", sec.path("law"))
        out["law"] = law
    sec.done()
    return DetectionSensorConfig(**out)


def _flight(sec: _Section) -> FlightConfig:
    h = sec.number("height_agl_m", FlightConfig.height_agl_m, gt=0, le=MAX_HEIGHT_M)
    m = sec.number("min_agl_m", min(FlightConfig.min_agl_m, h / 2), gt=0)
    if m >= h:
        raise MissionError(f"must be < flight.height_agl_m ({h:g})", sec.path("min_agl_m"))
    vehicle = sec.string("vehicle", FlightConfig.vehicle)
    if vehicle not in VEHICLES:
        raise MissionError(f"must be one of {', '.join(VEHICLES)} (got {vehicle!r})", sec.path("vehicle"))
    fixed = vehicle == "fixed-wing"
    d = VEHICLE_DEFAULTS[vehicle]
    v_default = d.get("max_speed_mps", FlightConfig.max_speed_mps)
    v = sec.number("max_speed_mps", v_default, gt=0, le=MAX_SPEED_MPS)
    cruise = sec.number("cruise_speed_mps", v, gt=0, le=MAX_SPEED_MPS)
    if cruise > v:
        raise MissionError(f"must be <= flight.max_speed_mps ({v:g})", sec.path("cruise_speed_mps"))
    climb = sec.number("max_climb_mps", d["max_climb_mps"], gt=0, le=MAX_SPEED_MPS)
    descent = sec.number("max_descent_mps", d["max_descent_mps"], gt=0, le=MAX_SPEED_MPS)
    accel = sec.number("max_accel_mps2", d["max_accel_mps2"], gt=0, le=MAX_ACCEL_MPS2)
    vmin, bank = FlightConfig.min_speed_mps, FlightConfig.max_bank_deg
    for key in ("min_speed_mps", "max_bank_deg"):
        if sec.has(key) and not fixed:
            raise MissionError("is only used with vehicle: fixed-wing", sec.path(key))
    if fixed:
        vmin = sec.number("min_speed_mps", MIN_SPEED_SHARE * cruise, gt=0)
        if vmin >= cruise:
            raise MissionError(f"must be < flight.cruise_speed_mps ({cruise:g})", sec.path("min_speed_mps"))
        bank = sec.number("max_bank_deg", d["max_bank_deg"], gt=0, lt=MAX_BANK_DEG)
    turn = FlightConfig.turn_radius_m
    if sec.has("turn_radius_m") and vehicle != "surface":
        raise MissionError("is only used with vehicle: surface", sec.path("turn_radius_m"))
    if vehicle == "surface":
        turn = sec.number("turn_radius_m", d["turn_radius_m"], gt=0, le=MAX_HEIGHT_M)
    endurance = sec.number("endurance_s", FlightConfig.endurance_s, gt=0, le=MAX_ENDURANCE_S)
    reserve = sec.number("reserve", FlightConfig.reserve, ge=0, lt=1)
    turnaround = sec.number("turnaround_s", FlightConfig.turnaround_s, ge=0, le=MAX_ENDURANCE_S)
    sec.done()
    return FlightConfig(
        height_agl_m=h,
        min_agl_m=m,
        vehicle=vehicle,
        max_speed_mps=v,
        cruise_speed_mps=cruise,
        max_climb_mps=climb,
        max_descent_mps=descent,
        max_accel_mps2=accel,
        min_speed_mps=vmin,
        max_bank_deg=bank,
        turn_radius_m=turn,
        endurance_s=endurance,
        reserve=reserve,
        turnaround_s=turnaround,
    )


def _airspace(sec: _Section, base: Path) -> AirspaceConfig:
    ceiling = sec.number("ceiling_agl_m", AirspaceConfig.ceiling_agl_m, gt=0, le=MAX_HEIGHT_M)
    no_fly = _file(base, sec.raw("no_fly"), sec.path("no_fly")) if sec.has("no_fly") else None
    obstacles = _file(base, sec.raw("obstacles"), sec.path("obstacles")) if sec.has("obstacles") else None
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
    mode = sec.string("return", LandingConfig.mode)
    if mode not in ("land", "rtl"):
        raise MissionError(f"must be land or rtl (got {mode!r})", sec.path("return"))
    if mode == "rtl" and at is not None and at != launch.at:
        raise MissionError(
            "rtl returns to the launch site: drop landing.at or use return: land", sec.path("return")
        )
    sec.done()
    return LandingConfig(at=at, mode=mode)


def _transit(sec: _Section, launch: LaunchConfig | None) -> TransitConfig:
    if not sec.data:
        return TransitConfig()
    if launch is None:
        raise MissionError("needs a launch site (launch: {at: [lon, lat]}): transits fly from it", sec.where)
    mode = sec.string("mode", TransitConfig.mode)
    if mode not in TRANSIT_MODES:
        raise MissionError(f"must be one of {', '.join(TRANSIT_MODES)} (got {mode!r})", sec.path("mode"))
    alt = sec.number("altitude_m", TransitConfig.altitude_m, ge=-MAX_HEIGHT_M, le=MAX_HEIGHT_M)
    if alt is not None and mode == "terrain":
        raise MissionError(
            "is only used with mode: level or auto (terrain follows the ground)", sec.path("altitude_m")
        )
    sec.done()
    return TransitConfig(mode=mode, altitude_m=alt)


def _smoothing(sec: _Section) -> SmoothingConfig:
    r = sec.number("tube_radius_m", SmoothingConfig.tube_radius_m, gt=0)
    s = sec.number("saturation_m", SmoothingConfig.saturation_m, gt=0)
    sec.done()
    return SmoothingConfig(tube_radius_m=r, saturation_m=s)


def _formation(sec: _Section) -> FormationConfig:
    shape = sec.string("shape", FormationConfig.shape)
    if shape not in SHAPES:
        raise MissionError(f"must be one of {', '.join(SHAPES)} (got {shape!r})", sec.path("shape"))
    spacing = sec.number("spacing_m", FormationConfig.spacing_m, gt=0, le=MAX_HEIGHT_M)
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
            rows.append(
                tuple(
                    _number(v, f"{where}[{i}][{j}]", ge=-MAX_HEIGHT_M, le=MAX_HEIGHT_M)
                    for j, v in enumerate(o)
                )
            )
        offsets = tuple(rows)
    elif shape == "custom":
        raise MissionError("is required with shape: custom", sec.path("offsets_m"))
    sep = sec.number("min_separation_m", FormationConfig.min_separation_m, gt=0, le=MAX_HEIGHT_M)
    cycle = sec.number("cycle_s", FormationConfig.cycle_s, gt=0, le=3600)
    window = sec.number("window_m", FormationConfig.window_m, gt=0)
    followers = _followers(sec) if sec.has("followers") else None
    sec.done()
    return FormationConfig(
        shape=shape,
        spacing_m=spacing,
        offsets_m=offsets,
        min_separation_m=sep,
        cycle_s=cycle,
        window_m=window,
        followers=followers,
    )


def _followers(sec: _Section) -> tuple[FollowerConfig, ...]:
    """``formation.followers``: one mapping (every follower) or a list of them, one per follower
    in the order of the shape's slots (:func:`_check_followers` checks the count)."""
    raw = sec.raw("followers")
    where = sec.path("followers")
    items = [(where, raw)] if isinstance(raw, dict) else None
    if items is None:
        if not isinstance(raw, list) or not raw:
            raise MissionError(
                "must be a mapping (every follower) or a non-empty list, one per follower", where
            )
        items = [(f"{where}[{i}]", x) for i, x in enumerate(raw)]
    out = []
    d = FollowerConfig
    for w, x in items:
        fs = _Section(x, w)
        vehicle = fs.string("vehicle", d.vehicle)
        if vehicle not in FOLLOWER_VEHICLES:
            raise MissionError(
                f"must be one of {', '.join(FOLLOWER_VEHICLES)} (got {vehicle!r})", fs.path("vehicle")
            )
        v = fs.number("max_speed_mps", d.max_speed_mps, gt=0, le=MAX_SPEED_MPS)
        climb = fs.number("max_climb_mps", d.max_climb_mps, gt=0, le=MAX_SPEED_MPS)
        descent = fs.number("max_descent_mps", d.max_descent_mps, gt=0, le=MAX_SPEED_MPS)
        if max(climb, descent) >= v:
            raise MissionError(
                f"the vertical rates must be below max_speed_mps ({v:g})",
                fs.path("max_climb_mps" if climb >= v else "max_descent_mps"),
            )
        accel = fs.number("max_accel_mps2", d.max_accel_mps2, gt=0, le=MAX_ACCEL_MPS2)
        depth = fs.number("min_depth_m", d.min_depth_m, ge=0, le=MAX_HEIGHT_M)
        clear = fs.number("seabed_clearance_m", d.seabed_clearance_m, gt=0, le=MAX_HEIGHT_M)
        fs.done()
        out.append(
            FollowerConfig(
                vehicle=vehicle,
                max_speed_mps=v,
                max_climb_mps=climb,
                max_descent_mps=descent,
                max_accel_mps2=accel,
                min_depth_m=depth,
                seabed_clearance_m=clear,
            )
        )
    return tuple(out) if isinstance(raw, list) else (out[0],)


def _surface(sec: _Section, flight: FlightConfig) -> SurfaceConfig | None:
    if flight.vehicle != "surface":
        if sec.data:
            raise MissionError("is only used with flight.vehicle: surface", sec.where)
        return None
    c = sec.number("coast_clearance_m", SurfaceConfig.coast_clearance_m, ge=0, le=MAX_HEIGHT_M * 10)
    sec.done()
    return SurfaceConfig(coast_clearance_m=c)


def _check_maritime(m: Mission) -> None:
    """What a surface leader's mission needs that a DEM is not read for (the checks on the water
    itself: :func:`fm2plan.flight.maritime.check_water`)."""
    if m.terrain.sea_level_m is None:
        raise MissionError("a surface leader needs the sea level (got null)", "terrain.sea_level_m")
    if m.follower_vehicles and m.terrain.dem is None:
        raise MissionError(
            "an underwater follower needs a topobathy DEM (terrain.dem): terrain.flat has no seabed",
            "formation.followers",
        )
    if m.teams:
        raise MissionError("teams of a surface leader are not planned yet: plan one formation", "teams")
    if m.flight.endurance_s is not None:
        raise MissionError("sorties of a surface leader are not planned yet", "flight.endurance_s")
    if m.landing is not None and m.landing.at is not None:
        raise MissionError("a surface leader's plan ends at sea: drop landing.at", "landing.at")
    for k, fv in enumerate(m.follower_vehicles):
        depth = -float(m.offsets[k][2])
        if depth < fv.min_depth_m:
            log.warning(
                "formation.followers[%d]: the shape puts it %g m deep, above min_depth_m (%g): it is "
                "kept at %g m",
                k,
                depth,
                fv.min_depth_m,
                fv.min_depth_m,
            )


def _check_followers(m: Mission, where: str = "formation") -> Mission:
    """``formation.followers`` against the shape and the leader: one entry (for every follower)
    or one per follower; only under a surface leader, which needs them when it has followers.
    Returns the mission with one entry per follower."""
    fo = m.formation
    n = len(m.offsets)
    if fo.followers is None:
        if m.maritime and n:
            raise MissionError(
                "is required with flight.vehicle: surface (the vehicles below the ship, e.g. "
                "[{vehicle: underwater}])",
                f"{where}.followers",
            )
        return m
    if not m.maritime:
        raise MissionError("is only used with flight.vehicle: surface", f"{where}.followers")
    if len(fo.followers) == 1 and n != 1:
        fo = replace(fo, followers=fo.followers * n)
    if len(fo.followers) != n:
        raise MissionError(
            f"has {len(fo.followers)} entries, the shape has {n} follower(s)", f"{where}.followers"
        )
    return replace(m, formation=fo)


def _output(sec: _Section, base: Path, name: str) -> OutputConfig:
    d = sec.raw("dir", DEFAULT_OUTPUT_DIR.format(name=name))
    if not isinstance(d, str) or not d.strip():
        raise MissionError("must be a folder path", sec.path("dir"))
    p = Path(d).expanduser()
    if not p.is_absolute():
        p = Path(_normpath(base / p))
    formats = sec.raw("formats", list(OutputConfig.formats))
    if not isinstance(formats, list) or not all(isinstance(f, str) for f in formats):
        raise MissionError(f"must be a list drawn from {', '.join(FORMATS)}", sec.path("formats"))
    for f in formats:
        if f not in FORMATS:
            raise MissionError(f"unknown format {f!r} (known: {', '.join(FORMATS)})", sec.path("formats"))
    sec.done()
    return OutputConfig(dir=p, formats=tuple(dict.fromkeys(formats)))


_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


def parse_mission(data: Any, base: Path, source: Path | None = None) -> Mission:
    """Validate a mission given as a mapping; relative paths resolve against ``base``."""
    top = _Section(data, "")
    name = top.string("name", required=True)
    if not _NAME.match(name):
        raise MissionError("must be letters, digits, '.', '_' or '-' (it names output files)", "name")
    seed = top.integer("seed", DEFAULT_SEED, ge=0)
    if not top.has("terrain"):
        raise MissionError("is required", "terrain")
    if not top.has("probability"):
        raise MissionError("is required", "probability")
    terrain = _terrain(top.section("terrain"), base)
    probability = _probability(top.section("probability"), base)
    area = _area(top.section("area"))
    coverage = _coverage(top.section("coverage"))
    sensor = _sensor(top.section("sensor"), coverage)
    flight = _flight(top.section("flight"))
    smoothing = _smoothing(top.section("smoothing"))
    formation = _formation(top.section("formation"))
    output = _output(top.section("output"), base, name)
    airspace = _airspace(top.section("airspace"), base)
    launch = _launch(top.section("launch"))
    landing = _landing(top.section("landing"), launch)
    transit = _transit(top.section("transit"), launch)
    teams = _teams(top.raw("teams", None) if top.has("teams") else None)
    surface = _surface(top.section("surface"), flight)
    top.done()
    if flight.endurance_s is not None and launch is None:
        raise MissionError(
            "needs a launch site (launch: {at: [lon, lat]}): sorties take off and land there",
            "flight.endurance_s",
        )
    m = Mission(
        name=name,
        seed=seed,
        terrain=terrain,
        probability=probability,
        area=area,
        coverage=coverage,
        flight=flight,
        smoothing=smoothing,
        formation=formation,
        output=output,
        airspace=airspace,
        sensor=sensor,
        launch=launch,
        landing=landing,
        transit=transit,
        teams=teams,
        source=source,
        surface=surface,
    )
    m = _check_followers(m)
    if m.maritime:
        _check_maritime(m)
    _check_shape_separation(m)
    for k, t in enumerate(teams):
        if t.formation is not None:
            try:
                _check_shape_separation(replace(m, formation=t.formation))
            except MissionError as e:
                raise MissionError(e.message, f"teams[{k}].{e.where}") from None
    _check_ceiling(m)
    return m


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
        return tuple(TeamConfig(name=DEFAULT_TEAM_NAME.format(k=i + 1)) for i in range(k))
    if not isinstance(raw, list) or not raw:
        raise MissionError("must be {count: K} or a non-empty list of teams", "teams")
    if len(raw) > MAX_TEAMS:
        raise MissionError(f"must hold at most {MAX_TEAMS} teams", "teams")
    out, names = [], set()
    for i, item in enumerate(raw):
        sec = _Section(item, f"teams[{i}]")
        name = sec.string("name", DEFAULT_TEAM_NAME.format(k=i + 1))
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
        raise MissionError(
            f"flight.height_agl_m ({m.flight.height_agl_m:g}) plus the formation's "
            f"highest offset ({max([0.0, *ups]):g}) is {top:g} m, above the ceiling "
            f"({c:g} m)",
            "airspace.ceiling_agl_m",
        )


def _check_shape_separation(m: Mission) -> None:
    """The undeformed shape must keep min_separation_m between every two UAVs (leader at 0)."""
    pts = [(0.0, 0.0, 0.0), *m.planning_offsets]
    sep = m.formation.min_separation_m
    closest = min((math.dist(a, b) for i, a in enumerate(pts) for b in pts[i + 1 :]), default=math.inf)
    if closest < sep:
        field = "formation.offsets_m" if m.formation.shape == "custom" else "formation.spacing_m"
        abreast = ""
        if m.coverage.pattern == "pos" and m.formation.shape in ("triangle", "pyramid"):
            field = "coverage.pattern"
            abreast = " (coverage.pattern pos flies the followers abreast at whole lane widths)"
        raise MissionError(
            f"two UAVs of the shape are {closest:g} m apart, closer than "
            f"formation.min_separation_m ({sep:g} m){abreast}",
            field,
        )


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
