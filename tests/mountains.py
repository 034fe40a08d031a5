"""Rugged real-like missions for the height issue: coarse SRTM-like DEMs, canyons with cliffs.

:func:`make_mountain` writes, in a folder, a DEM GeoTIFF like the ones SAR teams download
(SRTM / Copernicus GLO-90: 3 arc-second pixels in EPSG:4326, about 74–92 m on the ground), a
probability of containment (Gaussians in the YAML) and a mission YAML, and returns the YAML's path.
Same seed and options, same bytes (one ``numpy.random.Generator``).

Terrain kinds
-------------
``mountain``
    A ridged massif of 500–900 m relief, slopes of 20–45 % over kilometres, cut by valleys.
``canyon``
    A plateau cut by a canyon 120–260 m deep whose walls stand at 60–75° (narrower than a DEM
    pixel, as on SRTM over real canyons), with a mesa above the rim.

Missions: a multirotor or a fixed-wing formation (``triangle`` / ``line`` / ``leader-only``) at
30 m planning cells, the requests the issue names (60 m over 30 m under a 120 m ceiling, 80 m
over 40 m under a 150 m ceiling, or no ceiling), optionally a launch site 5–7 km from the zones
with a 30-minute battery.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from tests.scenarios import _M_PER_DEG, _ridged, _value_noise, _write_tif

__all__ = ["MOUNTAIN_KINDS", "make_mountain"]

MOUNTAIN_KINDS = ("mountain", "canyon")
ARCSEC3 = 3.0 / 3600.0


def _mountain(rng, X, Y, size):
    relief = rng.uniform(500.0, 900.0)
    h = relief * _ridged(rng, X, Y, wavelength=rng.uniform(0.35, 0.6) * size, octaves=6)
    h += 0.25 * relief * (_value_noise(rng, X, Y, 0.8 * size) + 1.0)
    return h - h.min() + rng.uniform(300.0, 1800.0)


def _canyon(rng, X, Y, size, px):
    base = rng.uniform(900.0, 1600.0)
    h = base + 60.0 * _ridged(rng, X, Y, wavelength=0.5 * size, octaves=4)
    th = rng.uniform(0.0, math.pi)
    along = X * math.cos(th) + Y * math.sin(th)
    across = -X * math.sin(th) + Y * math.cos(th)
    wiggle = rng.uniform(200.0, 600.0) * np.sin(2 * math.pi * along / (rng.uniform(0.6, 1.2) * size))
    depth = rng.uniform(120.0, 260.0)
    half = rng.uniform(250.0, 450.0)
    wall = depth / math.tan(math.radians(rng.uniform(60.0, 75.0)))  # horizontal width of a wall
    d = np.abs(across - wiggle) - half  # < 0 inside the canyon floor
    h -= depth * np.clip(1.0 - d / max(wall, 1.0), 0.0, 1.0)
    # a mesa standing above the rim beside the canyon
    mx, my = rng.uniform(-0.15, 0.15, 2) * size
    r = np.hypot(X - mx, Y - my)
    h += rng.uniform(80.0, 160.0) * np.clip((rng.uniform(250.0, 400.0) - r) / 40.0, 0.0, 1.0)
    return h


def make_mountain(
    folder: Path,
    seed: int,
    *,
    kind: str = "mountain",
    vehicle: str = "multirotor",
    shape: str = "triangle",
    request: str = "120",
    launch_km: float | None = None,
    endurance_s: float | None = None,
    pattern: str | None = None,
    formats: tuple[str, ...] | None = None,
) -> Path:
    """Write a rugged mission into ``folder``; return the mission YAML path.

    ``request``: ``"120"`` (60 m over 30 m, ceiling 120 m), ``"150"`` (80/40, ceiling 150 m) or
    ``"none"`` (60/30, no ceiling). ``launch_km``: a launch site that far from the zones' centre.
    ``pattern``, ``formats``: ``coverage.pattern`` and ``output.formats`` (None: the pattern's
    default, and GeoJSON, CSV and plans).
    """
    import yaml
    from rasterio.transform import from_origin

    rng = np.random.default_rng([22_022, int(seed), MOUNTAIN_KINDS.index(kind)])
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    lat0 = float(np.round(rng.uniform(-45.0, 50.0), 3))
    lon0 = float(np.round(rng.uniform(-120.0, 150.0), 3))
    n = 160
    dlat = ARCSEC3
    dlon = ARCSEC3
    coslat = math.cos(math.radians(lat0))
    px = dlat * _M_PER_DEG
    west, north = lon0 - 0.5 * n * dlon, lat0 + 0.5 * n * dlat
    t = from_origin(round(west, 7), round(north, 7), dlon, dlat)
    c, r = np.meshgrid(np.arange(n) + 0.5, np.arange(n) + 0.5)
    X = (t.c + t.a * c - lon0) * _M_PER_DEG * coslat
    Y = (t.f + t.e * r - lat0) * _M_PER_DEG
    size = n * px * min(1.0, coslat)
    h = _mountain(rng, X, Y, size) if kind == "mountain" else _canyon(rng, X, Y, size, px)
    _write_tif(folder / "dem.tif", h, "EPSG:4326", t)

    def lonlat(x, y):
        return [round(float(lon0 + x / (_M_PER_DEG * coslat)), 6), round(float(lat0 + y / _M_PER_DEG), 6)]

    comps = []
    for _ in range(int(rng.integers(1, 3))):
        cx, cy = rng.uniform(-0.08, 0.08, 2) * size
        major = rng.uniform(300.0, 500.0)
        comps.append(
            {
                "mean": lonlat(cx, cy),
                "sigma_m": [round(float(major), 1), round(float(major * rng.uniform(0.5, 0.9)), 1)],
                "angle_deg": round(float(rng.uniform(-90.0, 90.0)), 1),
                "weight": round(float(rng.uniform(0.5, 1.0)), 3),
            }
        )
    height, floor, ceiling = {"120": (60.0, 30.0, 120.0), "150": (80.0, 40.0, 150.0)}.get(
        request, (60.0, 30.0, None)
    )
    fixed = vehicle == "fixed-wing"
    flight = {"height_agl_m": height, "min_agl_m": floor, "vehicle": vehicle}
    if fixed:
        flight.update(max_speed_mps=22.0, cruise_speed_mps=16.0)
    else:
        flight.update(max_speed_mps=12.0)
    if endurance_s is not None:
        flight["endurance_s"] = float(endurance_s)
    lane = 150.0 if fixed else 120.0
    formation = {
        "shape": shape,
        "spacing_m": 80.0 if fixed else 60.0,
        "min_separation_m": 30.0,
        "cycle_s": 5.0,
    }
    mission = {
        "name": f"{kind}-{vehicle}-{request}-{seed}",
        "seed": int(seed),
        "terrain": {"dem": "dem.tif", "cell_m": 30.0, "cell_z_m": 15.0, "margin_m": 600.0},
        "probability": {"gaussians": {"crs": "EPSG:4326", "components": comps}, "components": len(comps)},
        "area": {"mass": 0.6},
        "coverage": {"lane_spacing_m": lane},
        "flight": flight,
        "smoothing": {"tube_radius_m": 45.0, "saturation_m": 30.0},
        "formation": formation,
        "output": {"dir": "out", "formats": ["geojson", "csv", "plan"]},
    }
    if pattern is not None:
        mission["coverage"]["pattern"] = pattern
    if formats is not None:
        mission["output"]["formats"] = list(formats)
    if ceiling is not None:
        mission["airspace"] = {"ceiling_agl_m": ceiling}
    if launch_km is not None:
        a = rng.uniform(0.0, 2 * math.pi)
        mission["launch"] = {"at": lonlat(1000.0 * launch_km * math.cos(a), 1000.0 * launch_km * math.sin(a))}
        mission["terrain"]["margin_m"] = 1000.0 * launch_km + 1000.0
    path = folder / "mission.yaml"
    text = (
        f"# rugged scenario: kind={kind}, vehicle={vehicle}, request={request}, seed={seed} "
        "(tests/mountains.py)\n"
    )
    path.write_text(text + yaml.safe_dump(mission, sort_keys=False, default_flow_style=None, width=100))
    return path


def plan_mountain(
    folder: Path,
    seed: int,
    pattern: str,
    *,
    shape: str = "triangle",
    request: str = "120",
    formats: tuple[str, ...] = ("geojson", "csv"),
) -> tuple[Path, Path]:
    """:func:`make_mountain` under ``coverage.pattern: pattern``, planned by ``fm2plan run`` in
    process (``--workers 1``) into ``folder / out-<pattern>``; the mission written as
    ``<pattern>.yaml``. Returns the mission's path and the output folder."""
    import yaml
    from typer.testing import CliRunner

    from fm2plan.cli import app

    y = make_mountain(folder, seed, shape=shape, request=request)
    m = yaml.safe_load(y.read_text())
    m["coverage"]["pattern"] = pattern
    m["output"]["formats"] = list(formats)
    path = Path(folder) / f"{pattern}.yaml"
    path.write_text(yaml.safe_dump(m, sort_keys=False))
    out = Path(folder) / f"out-{pattern}"
    r = CliRunner().invoke(app, ["run", str(path), "--out", str(out), "-q", "--workers", "1"])
    assert r.exit_code == 0, r.output
    return path, out


def canyon_from_site(folder: Path, seed: int = 41) -> Path:
    """The canyon pyramid of the 2 km set (seed 41, no ceiling) from a site 2 km away with a
    30-minute battery, under ``pos``, writing GeoJSON and CSV: a wide shape down and out of a
    230 m canyon whose lanes take up to 660 s of survey (issues 22 and 24); ``seed``: another
    canyon of the set, the same way."""
    return make_mountain(
        folder,
        seed,
        kind="canyon",
        request="none",
        shape="pyramid",
        launch_km=2.0,
        endurance_s=1800.0,
        pattern="pos",
        formats=("geojson", "csv"),
    )
