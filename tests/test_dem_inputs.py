"""DEMs the code was not tuned to, end to end: a coastal DEM whose sea is nodata
(``terrain.nodata``) and a DEM whose CRS is given only as WKT (a national grid, no EPSG code)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
import yaml
from rasterio.transform import from_origin
from typer.testing import CliRunner

from fm2plan.cli import app
from tests.rasters import to_crs, write_geotiff

PX = 25.0  # DEM pixel = planning cell, metres
ROWS, COLS = 60, 80
COAST_COL = 44  # columns from here east are the sea (nodata)


def _land(rows=ROWS, cols=COLS):
    """Heights (row, col), metres: hills rising west from a low coast at COAST_COL."""
    r, c = np.mgrid[0:rows, 0:cols].astype(float)
    h = 8.0 + 4.0 * (COAST_COL - c) + 40.0 * np.exp(-((r - 25) ** 2 + (c - 20) ** 2) / 120.0)
    return h


def _mission(folder: Path, dem: Path, centre_lonlat, **terrain) -> Path:
    doc = {
        "name": "coast",
        "seed": 3,
        "terrain": {"dem": str(dem), "cell_m": PX, "cell_z_m": 10, "margin_m": 200, **terrain},
        "probability": {
            "gaussians": {
                "crs": "EPSG:4326",
                "components": [{"mean": list(centre_lonlat), "sigma_m": [220, 120], "angle_deg": 80}],
            },
            "components": 1,
        },
        "area": {"mass": 0.7},
        "coverage": {"lane_spacing_m": 80},
        "flight": {"height_agl_m": 50, "min_agl_m": 25, "max_speed_mps": 10},
        "smoothing": {"tube_radius_m": 30, "saturation_m": 20},
        "formation": {"shape": "triangle", "spacing_m": 60, "min_separation_m": 30, "cycle_s": 4},
        "output": {"dir": str(folder / "out"), "formats": ["csv"]},
    }
    p = folder / "m.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


def _rows(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def _bilinear(z_rowcol, transform, x, y):
    """The raster's bilinear surface at points of its CRS (pixel centres as nodes), independent
    of fm2plan (scipy's RegularGridInterpolator)."""
    from scipy.interpolate import RegularGridInterpolator

    rows, cols = z_rowcol.shape
    xs = transform.c + transform.a * (np.arange(cols) + 0.5)
    ys = transform.f + transform.e * (np.arange(rows) + 0.5)  # decreasing
    f = RegularGridInterpolator((ys[::-1], xs), z_rowcol[::-1], bounds_error=False, fill_value=None)
    return f(np.column_stack([y, x]))


@pytest.fixture
def coastal_dem(tmp_path):
    """A UTM 19N coastal DEM: land west of COAST_COL, the sea east of it as nodata (-9999)."""
    t = from_origin(316_000.0, 4_904_600.0, PX, PX)
    h = _land()
    dem = np.where(np.arange(COLS)[None, :] >= COAST_COL, -9999.0, h).astype(np.float32)
    path = write_geotiff(tmp_path / "coast.tif", dem, "EPSG:32619", t, nodata=-9999.0)
    # the mission's centre: on the coast line, mid-height
    xc = t.c + PX * COAST_COL
    yc = t.f - PX * ROWS / 2
    lon, lat = to_crs("EPSG:32619", "EPSG:4326", [xc], [yc])
    return path, t, h, (round(float(lon[0]), 6), round(float(lat[0]), 6))


def test_coastal_dem_with_nodata_sea_fails_naming_the_key_and_plans_with_sea(coastal_dem, tmp_path):
    path, t, h, centre = coastal_dem
    r = CliRunner().invoke(app, ["run", str(_mission(tmp_path, path, centre)), "-q"])
    assert r.exit_code == 1, r.output
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and "Traceback" not in line
    assert line.startswith("error: DEM has a nodata hole") and "terrain.nodata: sea" in line, line
    assert not (tmp_path / "out").exists()

    sea_level = 2.0
    m = _mission(tmp_path, path, centre, nodata="sea", sea_level_m=sea_level)
    r = CliRunner().invoke(app, ["validate", str(m)])
    assert r.exit_code == 0 and "sea level 2 m, nodata cells are the sea" in r.stdout, r.output
    r = CliRunner().invoke(app, ["run", str(m), "-q"])
    assert r.exit_code == 0, r.output
    # the surface: max(DEM, sea) with the sea's nodata pixels at its level, bilinear between
    # pixel centres, computed here from the raster's own values
    ground_px = np.where(np.arange(COLS)[None, :] >= COAST_COL, sea_level, h)
    seen_sea = seen_land = False
    for uav in ("leader", "follower-1", "follower-2"):
        rows = _rows(tmp_path / "out" / f"{uav}.csv")
        ground = np.maximum(_bilinear(ground_px, t, rows["x_m"], rows["y_m"]), sea_level)
        agl = rows["alt_m"] - ground
        assert agl.min() >= 25.0 - 0.5, f"{uav}: {agl.min():.2f} m over the surface"
        col = (rows["x_m"] - t.c) / PX
        seen_sea |= bool((col > COAST_COL + 1).any())
        seen_land |= bool((col < COAST_COL - 1).any())
    assert seen_sea and seen_land  # the plan flies over both the sea and the land


def test_nodata_sea_needs_a_sea_level(coastal_dem, tmp_path):
    path, _, _, centre = coastal_dem
    m = _mission(tmp_path, path, centre, nodata="sea", sea_level_m=None)
    r = CliRunner().invoke(app, ["validate", str(m)])
    assert r.exit_code == 1 and r.stderr.strip().startswith("error: terrain.nodata: sea needs"), r.stderr
    m = _mission(tmp_path, path, centre, nodata="ocean")
    r = CliRunner().invoke(app, ["validate", str(m)])
    assert r.exit_code == 1 and "terrain.nodata: must be one of error, sea" in r.stderr, r.stderr


def test_a_dem_whose_crs_is_only_wkt_plans_and_gives_true_lon_lat(tmp_path):
    """A custom transverse Mercator (a national grid's kind) written as WKT: no EPSG code."""
    import rasterio
    from rasterio.crs import CRS
    from rasterio.warp import transform as warp

    proj = (
        "+proj=tmerc +lat_0=44 +lon_0=-71.1 +k=0.99985 +x_0=300000 +y_0=100000 +ellps=GRS80 +units=m +no_defs"
    )
    crs = CRS.from_proj4(proj)
    wkt = crs.to_wkt()
    x0, y0 = warp("EPSG:4326", crs, [-71.29], [44.27])
    t = from_origin(x0[0] - PX * COLS / 2, y0[0] + PX * ROWS / 2, PX, PX)
    path = write_geotiff(tmp_path / "grid.tif", (_land() + 300.0).astype(np.float32), wkt, t)
    with rasterio.open(path) as src:
        assert src.crs.to_epsg() is None  # only the WKT
        file_crs = src.crs
    xc, yc = t.c + PX * COLS / 2, t.f - PX * ROWS / 2
    lon, lat = warp(file_crs, "EPSG:4326", [xc], [yc])
    m = _mission(tmp_path, path, (round(lon[0], 6), round(lat[0], 6)))
    r = CliRunner().invoke(app, ["run", str(m), "-q"])
    assert r.exit_code == 0, r.output
    import json

    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert CRS.from_user_input(report["crs"]) == file_crs  # planned in the national grid itself
    rows = _rows(tmp_path / "out" / "leader.csv")
    ref_lon, ref_lat = warp(file_crs, "EPSG:4326", rows["x_m"].tolist(), rows["y_m"].tolist())
    # the rows' x/y are in the DEM's own grid: their lon/lat are the grid's inverse projection
    assert np.abs(np.asarray(ref_lon) - rows["lon"]).max() < 1e-6
    assert np.abs(np.asarray(ref_lat) - rows["lat"]).max() < 1e-6
    # and over its DEM: every row at least min_agl over the bilinear surface
    ground = _bilinear(_land() + 300.0, t, rows["x_m"], rows["y_m"])
    assert (rows["alt_m"] - ground).min() >= 25.0 - 0.5
