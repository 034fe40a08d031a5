"""Mission loading: YAML -> validated, typed :class:`~fm2plan.mission.schema.Mission`.

Relative paths are resolved against the folder of the YAML file. Every error is a
:class:`~fm2plan.errors.MissionError` naming the field (``flight.height_agl_m: must be > 0``), and
unknown keys are errors, so a typo is never silently ignored. A key's default, limits and choices
are read from its declaration in :mod:`fm2plan.mission.schema` (``key(...)`` on its field, the
one schema the JSON Schema of ``fm2plan schema`` is generated from too); only the defaults that
depend on another key (``min_agl_m``, ``cruise_speed_mps``, ``cell_z_m``, a fixed-wing's
``min_speed_mps``, a surface vessel's limits) and the rules over two keys are written here.

This module imports yaml and the standard library only (it is on the ``--help`` path).
"""

from __future__ import annotations

import logging
import math
import re
from dataclasses import MISSING, replace
from pathlib import Path
from typing import Any

from fm2plan.core.envelope import MIN_SPEED_SHARE, VEHICLE_DEFAULTS
from fm2plan.errors import MissionError
from fm2plan.mission.schema import (
    AT_MOST_ONE,
    DEFAULT_OUTPUT_DIR,
    DEFAULT_TEAM_NAME,
    EXACTLY_ONE,
    LAT_RANGE,
    LON_RANGE,
    NAME_PATTERN,
    RENAMED,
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
    yaml_keys,
)

__all__ = ["load_mission", "parse_mission"]


log = logging.getLogger(__name__)


_SCHEMA = object()  # a default "as declared in the schema"


class _Section:
    """Pops keys from one mapping, naming the field in every error; unknown keys are errors.

    ``cls`` is the section's dataclass: a key's limits, choices and default are read from its
    declaration (:class:`fm2plan.mission.schema.Key`), never written here.
    """

    def __init__(self, data: Any, where: str, cls: type | None = None):
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise MissionError("must be a mapping", where or "mission")
        self.data = dict(data)
        self.where = where
        self.keys = yaml_keys(cls) if cls is not None else {}

    def spec(self, key: str):
        """The key's declaration (:class:`~fm2plan.mission.schema.Key`)."""
        return self.keys[key][1]

    def _default(self, key: str, default: Any) -> Any:
        if default is not _SCHEMA:
            return default
        d = self.spec(key).default
        return None if d is MISSING else d

    def used(self, key: str, sibling_value: Any) -> bool:
        """Whether ``key`` is used given the value of the sibling its declaration's ``when``
        names (for ``(sibling, None)``: whether the sibling is given)."""
        when = self.spec(key).when
        if when is None:
            return True
        values = when[1]
        return sibling_value is not None if values is None else sibling_value in values

    def only_with(self, sibling: str) -> list[str]:
        """The keys used only with some values of ``sibling`` (their ``when`` names it)."""
        return [k for k, (_, s) in self.keys.items() if s.when is not None and s.when[0] == sibling]

    def path(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def has(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, default: Any = None) -> Any:
        return self.data.pop(key, default)

    def number(self, key: str, default: Any = _SCHEMA, *, required: bool = False) -> float | None:
        """A number within the key's declared limits (its declared default when not given)."""
        spec = self.spec(key)
        if key not in self.data:
            if required:
                raise MissionError("is required", self.path(key))
            return self._default(key, default)
        v = self.data.pop(key)
        if v is None and spec.nullable:
            return None
        return _number(v, self.path(key), **spec.bounds)

    def integer(self, key: str, default: Any = _SCHEMA) -> int | None:
        """An integer >= the key's declared ``ge``."""
        if key not in self.data:
            return self._default(key, default)
        v = self.data.pop(key)
        return _integer(v, self.path(key), self.spec(key).ge)

    def choice(self, key: str, message: str = "must be one of {choices}, got {value!r}") -> str:
        """One of the key's declared choices; ``message`` may use ``{choices}`` (joined by
        commas), ``{alternatives}`` (joined by "or") and ``{value}``."""
        spec = self.spec(key)
        v = self.string(key, self._default(key, _SCHEMA))
        if v not in spec.choices:
            choices = ", ".join(spec.choices)
            alternatives = " or ".join(spec.choices)
            raise MissionError(
                message.format(choices=choices, alternatives=alternatives, value=v), self.path(key)
            )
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

    def done(self) -> None:
        if self.data:
            key = sorted(map(str, self.data))[0]
            raise MissionError("unknown key", self.path(key))


def _integer(v: Any, where: str, ge: float | None) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise MissionError("must be an integer", where)
    if ge is not None and v < ge:
        raise MissionError(f"must be >= {ge:g}", where)
    return v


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


def _pair(v: Any, where: str, **bounds: float) -> tuple[float, float]:
    if not isinstance(v, (list, tuple)) or len(v) != 2:
        raise MissionError("must be a list of two numbers", where)
    return (_number(v[0], f"{where}[0]", **bounds), _number(v[1], f"{where}[1]", **bounds))


def _lonlat(v: Any, where: str) -> tuple[float, float]:
    lon, lat = _pair(v, where)
    for value, (lo, hi), name in ((lat, LAT_RANGE, "latitude"), (lon, LON_RANGE, "longitude")):
        if not lo <= value <= hi:
            raise MissionError(f"{name} must be within [{lo:g}, {hi:g}]", where)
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
    kind = _exactly_one(sec, EXACTLY_ONE["terrain"])
    dem = _dem_files(base, sec.raw("dem"), sec.path("dem")) if kind == "dem" else None
    flat = sec.number("flat") if kind == "flat" else None
    cell = sec.number("cell_m")
    cell_z = sec.number("cell_z_m", cell)
    crs = sec.raw("crs")
    if crs is not None:
        crs = _crs_string(crs, sec.path("crs"))
    margin = sec.number("margin_m")
    sea = sec.number("sea_level_m")
    nodata = sec.choice("nodata", "must be one of {choices} (got {value!r})")
    if nodata == "sea" and sea is None:
        raise MissionError(
            "sea needs terrain.sea_level_m (the sea surface's height), not null", sec.path("nodata")
        )
    sec.done()
    return TerrainConfig(
        dem=dem,
        flat=flat,
        cell_m=cell,
        cell_z_m=cell_z,
        crs=crs,
        margin_m=margin,
        sea_level_m=sea,
        nodata=nodata,
    )


def _gaussians(v: Any, where: str) -> tuple[tuple[GaussianSpec, ...], str]:
    sec = _Section(v, where)
    crs = _crs_string(sec.raw("crs", ProbabilityConfig.gaussians_crs), sec.path("crs"))
    comps = sec.raw("components")
    if not isinstance(comps, list) or not comps:
        raise MissionError("must be a non-empty list", sec.path("components"))
    out = []
    for i, c in enumerate(comps):
        cs = _Section(c, f"{sec.path('components')}[{i}]", GaussianSpec)
        if not cs.has("mean"):
            raise MissionError("is required", cs.path("mean"))
        mean = _pair(cs.raw("mean"), cs.path("mean"), **cs.spec("mean").bounds)
        if crs.upper() in ("EPSG:4326", "OGC:CRS84"):
            mean = _lonlat(mean, cs.path("mean"))
        if not cs.has("sigma_m"):
            raise MissionError("is required", cs.path("sigma_m"))
        sigma = _pair(cs.raw("sigma_m"), cs.path("sigma_m"), **cs.spec("sigma_m").bounds)
        if sigma[1] > sigma[0]:
            raise MissionError("major (first) must be >= minor (second)", cs.path("sigma_m"))
        angle = cs.number("angle_deg")
        weight = cs.number("weight")
        cs.done()
        out.append(GaussianSpec(mean=mean, sigma_m=sigma, angle_deg=angle, weight=weight))
    sec.done()
    return tuple(out), crs


def _probability(sec: _Section, base: Path) -> ProbabilityConfig:
    kind = _exactly_one(sec, EXACTLY_ONE["probability"])
    raster = _file(base, sec.raw("raster"), sec.path("raster")) if kind == "raster" else None
    gaussians, gcrs = (None, ProbabilityConfig.gaussians_crs)
    if kind == "gaussians":
        gaussians, gcrs = _gaussians(sec.raw("gaussians"), sec.path("gaussians"))
    samples = _file(base, sec.raw("samples"), sec.path("samples")) if kind == "samples" else None
    scrs = ProbabilityConfig.samples_crs
    if sec.used("crs", samples):  # else an unknown key
        scrs = _crs_string(sec.raw("crs", scrs), sec.path("crs"))
    comps = sec.raw("components", ProbabilityConfig.components)
    if comps != "auto":
        ge = sec.spec("components").ge
        if isinstance(comps, bool) or not isinstance(comps, int) or comps < ge:
            raise MissionError(f"must be 'auto' or an integer >= {ge:g}", sec.path("components"))
    max_comps = sec.integer("max_components")
    if isinstance(comps, int) and comps > max_comps:
        raise MissionError(f"must be <= max_components ({max_comps})", sec.path("components"))
    n = sec.integer("n_samples")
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
    kind = _exactly_one(sec, AT_MOST_ONE["area"])
    mass = sec.number("mass") if kind == "mass" else None
    density = sec.number("density") if kind == "density" else None
    sec.done()
    return AreaConfig(mass=mass, density=density)


def _coverage(sec: _Section) -> CoverageConfig:
    for old, new in _renamed(sec):
        if sec.has(new):
            raise MissionError(
                f"needs exactly one of {new} | {old} (got both; {old} is its old name)", sec.where
            )
        log.warning("%s: deprecated, use %s (same meaning)", sec.path(old), sec.path(new))
        sec.data[new] = sec.data.pop(old)
    if sec.has("lane_spacing_m") and sec.has("sensor"):
        raise MissionError(
            "needs exactly one of lane_spacing_m | sensor (got lane_spacing_m, sensor)", sec.where
        )
    sensor = None
    spacing = None
    if sec.has("sensor"):
        ss = _Section(sec.raw("sensor"), sec.path("sensor"), SensorConfig)
        fov = ss.number("fov_deg", required=ss.spec("fov_deg").required)
        overlap = ss.number("overlap")
        ss.done()
        sensor = SensorConfig(fov_deg=fov, overlap=overlap)
    else:
        spacing = sec.number("lane_spacing_m")
    start = sec.raw("start")
    if start is not None:
        start = _lonlat(start, sec.path("start"))
    turnaround = sec.number("turnaround_m")
    pattern = sec.choice("pattern")
    budget = sec.number("budget_s")
    if budget is not None and pattern != "pos":
        raise MissionError("is only used with coverage.pattern: pos", sec.path("budget_s"))
    sec.done()
    return CoverageConfig(
        lane_spacing_m=spacing,
        sensor=sensor,
        start=start,
        turnaround_m=turnaround,
        pattern=pattern,
        budget_s=budget,
    )


def _renamed(sec: _Section) -> list[tuple[str, str]]:
    """The old names given in this section: (old, new) pairs (:data:`~fm2plan.mission.schema.RENAMED`)."""
    out = []
    for dotted, new in RENAMED.items():
        where, _, old = dotted.rpartition(".")
        if where == sec.where and sec.has(old):
            out.append((old, new))
    return out


def _sensor(sec: _Section, coverage: CoverageConfig) -> DetectionSensorConfig:
    kind = sec.choice("kind")
    out = {"kind": kind}
    if kind == "camera" and coverage.sensor is not None:
        raise MissionError("give the camera once: sensor (kind camera) or coverage.sensor", "coverage.sensor")
    for key in sec.only_with("kind"):  # the keys of another kind are left: unknown keys
        spec = sec.spec(key)
        if not sec.used(key, kind):
            continue
        if spec.kind == "choice":
            out[key] = sec.choice(key)
        elif spec.kind == "integer":
            n = sec.integer(key)
            if n is None and spec.required:
                raise MissionError("is required for a camera", sec.path(key))
            out[key] = n
        else:
            out[key] = sec.number(key, required=spec.required)
    sec.done()
    return DetectionSensorConfig(**out)


def _flight(sec: _Section) -> FlightConfig:
    h = sec.number("height_agl_m")
    m = sec.number("min_agl_m", min(FlightConfig.min_agl_m, h / 2))
    if m >= h:
        raise MissionError(f"must be < flight.height_agl_m ({h:g})", sec.path("min_agl_m"))
    vehicle = sec.choice("vehicle", "must be one of {choices} (got {value!r})")
    fixed = vehicle == "fixed-wing"
    d = VEHICLE_DEFAULTS[vehicle]
    v = sec.number("max_speed_mps", d.get("max_speed_mps", _SCHEMA))
    cruise = sec.number("cruise_speed_mps", v)
    if cruise > v:
        raise MissionError(f"must be <= flight.max_speed_mps ({v:g})", sec.path("cruise_speed_mps"))
    climb = sec.number("max_climb_mps", d["max_climb_mps"])
    descent = sec.number("max_descent_mps", d["max_descent_mps"])
    accel = sec.number("max_accel_mps2", d["max_accel_mps2"])
    vmin, bank = FlightConfig.min_speed_mps, FlightConfig.max_bank_deg
    for key in sec.only_with("vehicle"):
        if sec.has(key) and not sec.used(key, vehicle):
            only = " or ".join(sec.spec(key).when[1])
            raise MissionError(f"is only used with vehicle: {only}", sec.path(key))
    if fixed:
        vmin = sec.number("min_speed_mps", MIN_SPEED_SHARE * cruise)
        if vmin >= cruise:
            raise MissionError(f"must be < flight.cruise_speed_mps ({cruise:g})", sec.path("min_speed_mps"))
        bank = sec.number("max_bank_deg", d["max_bank_deg"])
    turn = sec.number("turn_radius_m") if sec.used("turn_radius_m", vehicle) else None
    endurance = sec.number("endurance_s")
    reserve = sec.number("reserve")
    turnaround = sec.number("turnaround_s")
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
    ceiling = sec.number("ceiling_agl_m")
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
    mode = sec.choice("return", "must be {alternatives} (got {value!r})")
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
    mode = sec.choice("mode", "must be one of {choices} (got {value!r})")
    alt = sec.number("altitude_m")
    if alt is not None and not sec.used("altitude_m", mode):
        only = " or ".join(sec.spec("altitude_m").when[1])
        raise MissionError(
            f"is only used with mode: {only} (terrain follows the ground)", sec.path("altitude_m")
        )
    sec.done()
    return TransitConfig(mode=mode, altitude_m=alt)


def _smoothing(sec: _Section) -> SmoothingConfig:
    r = sec.number("tube_radius_m")
    s = sec.number("saturation_m")
    sec.done()
    return SmoothingConfig(tube_radius_m=r, saturation_m=s)


def _formation(sec: _Section) -> FormationConfig:
    shape = sec.choice("shape", "must be one of {choices} (got {value!r})")
    spacing = sec.number("spacing_m")
    offsets = None
    spec = sec.spec("offsets_m")
    if sec.has("offsets_m"):
        raw = sec.raw("offsets_m")
        where = sec.path("offsets_m")
        if not sec.used("offsets_m", shape):
            raise MissionError(f"is only used with shape: {' or '.join(spec.when[1])}", where)
        if not isinstance(raw, list) or not raw:
            raise MissionError("must be a non-empty list of [back, right, up]", where)
        rows = []
        for i, o in enumerate(raw):
            if not isinstance(o, (list, tuple)) or len(o) != 3:
                raise MissionError("must be [back, right, up] in metres", f"{where}[{i}]")
            rows.append(tuple(_number(v, f"{where}[{i}][{j}]", **spec.bounds) for j, v in enumerate(o)))
        offsets = tuple(rows)
    elif spec.required and sec.used("offsets_m", shape):
        raise MissionError(f"is required with shape: {shape}", sec.path("offsets_m"))
    sep = sec.number("min_separation_m")
    cycle = sec.number("cycle_s")
    window = sec.number("window_m")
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
    in the order of the shape's slots (:func:`_check_followers` checks the count); each item's
    keys as :class:`~fm2plan.mission.schema.FollowerConfig` declares them."""
    cls = sec.spec("followers").section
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
    for w, x in items:
        if not isinstance(x, dict):
            raise MissionError("must be a mapping of the follower's keys", w)
        fs = _Section(x, w, cls)
        vehicle = fs.choice("vehicle", "must be one of {choices} (got {value!r})")
        v = fs.number("max_speed_mps")
        climb = fs.number("max_climb_mps")
        descent = fs.number("max_descent_mps")
        if max(climb, descent) >= v:
            raise MissionError(
                f"the vertical rates must be below max_speed_mps ({v:g})",
                fs.path("max_climb_mps" if climb >= v else "max_descent_mps"),
            )
        accel = fs.number("max_accel_mps2")
        depth = fs.number("min_depth_m")
        clear = fs.number("seabed_clearance_m")
        fs.done()
        out.append(
            cls(
                vehicle=vehicle,
                max_speed_mps=v,
                max_climb_mps=climb,
                max_descent_mps=descent,
                max_accel_mps2=accel,
                min_depth_m=depth,
                seabed_clearance_m=clear,
            )
        )
    return tuple(out)


def _only_with(spec) -> str:
    """ "is only used with flight.vehicle: surface": a key's ``when`` in words."""
    sibling, values = spec.when
    return f"is only used with {sibling}: {' or '.join(values)}"


def _surface(sec: _Section, flight: FlightConfig, spec) -> SurfaceConfig | None:
    """The ``surface`` section; ``spec`` is its declaration (used only with a surface leader)."""
    if flight.vehicle not in spec.when[1]:
        if sec.data:
            raise MissionError(_only_with(spec), sec.where)
        return None
    c = sec.number("coast_clearance_m")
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


_FOLLOWERS = yaml_keys(FormationConfig)["followers"][1]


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
        raise MissionError(_only_with(_FOLLOWERS), f"{where}.followers")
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
    known = sec.spec("formats").choices
    formats = sec.raw("formats", list(OutputConfig.formats))
    if not isinstance(formats, list) or not all(isinstance(f, str) for f in formats):
        raise MissionError(f"must be a list drawn from {', '.join(known)}", sec.path("formats"))
    for f in formats:
        if f not in known:
            raise MissionError(f"unknown format {f!r} (known: {', '.join(known)})", sec.path("formats"))
    sec.done()
    return OutputConfig(dir=p, formats=tuple(dict.fromkeys(formats)))


_NAME = re.compile(NAME_PATTERN)


def _section(top: _Section, key: str) -> _Section:
    """The top-level section ``key``, with its dataclass from the mission's declaration."""
    return _Section(top.raw(key), top.path(key), top.spec(key).section)


def parse_mission(data: Any, base: Path, source: Path | None = None) -> Mission:
    """Validate a mission given as a mapping; relative paths resolve against ``base``."""
    top = _Section(data, "", Mission)
    name = top.string("name", required=top.spec("name").required)
    if not _NAME.match(name):
        raise MissionError("must be letters, digits, '.', '_' or '-' (it names output files)", "name")
    seed = top.integer("seed")
    for key, (_, spec) in top.keys.items():
        if spec.kind == "section" and spec.required and not top.has(key):
            raise MissionError("is required", key)
    terrain = _terrain(_section(top, "terrain"), base)
    probability = _probability(_section(top, "probability"), base)
    area = _area(_section(top, "area"))
    coverage = _coverage(_section(top, "coverage"))
    sensor = _sensor(_section(top, "sensor"), coverage)
    flight = _flight(_section(top, "flight"))
    smoothing = _smoothing(_section(top, "smoothing"))
    formation = _formation(_section(top, "formation"))
    output = _output(_section(top, "output"), base, name)
    airspace = _airspace(_section(top, "airspace"), base)
    launch = _launch(_section(top, "launch"))
    landing = _landing(_section(top, "landing"), launch)
    transit = _transit(_section(top, "transit"), launch)
    teams = _teams(top.raw("teams", None) if top.has("teams") else None, top.spec("teams"))
    surface = _surface(_section(top, "surface"), flight, top.spec("surface"))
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
            _check_followers(replace(m, formation=t.formation, teams=()), f"teams[{k}].formation")
            try:
                _check_shape_separation(replace(m, formation=t.formation))
            except MissionError as e:
                raise MissionError(e.message, f"teams[{k}].{e.where}") from None
    _check_ceiling(m)
    return m


def _teams(raw, spec) -> tuple[TeamConfig, ...]:
    """``teams: {count: K}`` or ``teams: [{name, launch: {at}, formation: {...}}, ...]``; ``spec``
    is the key's declaration (its ``ge``/``le`` bound the number of teams)."""
    if raw is None:
        return ()
    most = int(spec.le)
    if isinstance(raw, dict):
        sec = _Section(raw, "teams")
        if not sec.has("count"):
            raise MissionError("is required", "teams.count")
        k = _integer(sec.raw("count"), sec.path("count"), spec.ge)
        if k > most:
            raise MissionError(f"must be <= {most}", "teams.count")
        sec.done()
        return tuple(TeamConfig(name=DEFAULT_TEAM_NAME.format(k=i + 1)) for i in range(k))
    if not isinstance(raw, list) or not raw:
        raise MissionError("must be {count: K} or a non-empty list of teams", "teams")
    if len(raw) > most:
        raise MissionError(f"must hold at most {most} teams", "teams")
    out, names = [], set()
    for i, item in enumerate(raw):
        sec = _Section(item, f"teams[{i}]", TeamConfig)
        name = sec.string("name", DEFAULT_TEAM_NAME.format(k=i + 1))
        if not _NAME.match(name):
            raise MissionError("must be letters, digits, '.', '_' or '-'", sec.path("name"))
        if name in names:
            raise MissionError(f"team name {name!r} is used twice", sec.path("name"))
        names.add(name)
        launch = _launch(_section(sec, "launch"))
        formation = _formation(_section(sec, "formation")) if sec.has("formation") else None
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
