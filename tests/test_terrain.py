"""Terrain input: DEMs in any CRS onto the metric planning grid (probability inputs:
``tests/test_probability.py``; DEM tiles: ``tests/test_tiles.py``).

References are analytic: a plane h = A + B*(x - X0) + C*(y - Y0) in UTM 19N metres is written to
GeoTIFFs in several CRSs and dtypes; bilinear reprojection of a plane is exact up to float32
rounding and the (tiny) curvature of the CRS transformation.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
from rasterio.transform import from_origin

from fm2plan.core.terrain import Terrain
from fm2plan.errors import InputError
from fm2plan.inputs.dem import MAX_HOLE_CELLS, load_terrain
from fm2plan.inputs.probability import read_probability_raster
from fm2plan.inputs.raster import utm_crs_for
from fm2plan.mission import TerrainConfig
from tests.conftest import PLANE, UTM19, X0, Y0, plane
from tests.rasters import pixel_centres, pixel_xy, to_crs

ROOT = Path(__file__).resolve().parents[1]


def _plane_error(terrain: Terrain, interior: int = 0) -> float:
    xx, yy = terrain.grid.mesh()
    err = np.abs(terrain.height - plane(xx, yy))
    if interior:
        err = err[interior:-interior, interior:-interior]
    return float(err.max())


# --- utm_crs_for -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "lon, lat, expected",
    [
        (-71.30, 44.27, "EPSG:32619"),  # Mount Washington: zone 19 (72°W..66°W)
        (288.70, 44.27, "EPSG:32619"),  # the same in 0-360 longitudes
        (92.80, -35.60, "EPSG:32746"),  # southern Indian Ocean: zone 46 south
        (3.0, 0.0, "EPSG:32631"),  # equator belongs to the north
        (-180.0, -1.0, "EPSG:32701"),
        (179.99, 10.0, "EPSG:32660"),
        (180.0, 10.0, "EPSG:32601"),  # 180° wraps to -180°
    ],
)
def test_utm_zone(lon, lat, expected):
    assert utm_crs_for(lon, lat) == expected


# --- DEMs --------------------------------------------------------------------------------------


def test_projected_dem_same_cell_is_copied_exactly(plane_dem_utm):
    path, t = plane_dem_utm
    ter = load_terrain(TerrainConfig(dem=path, cell_m=15.0))
    g = ter.grid
    assert g.crs == UTM19
    assert (g.nx, g.ny) == (80, 60)
    # the SW cell centre is half a pixel inside the DEM's west and south edges
    assert g.x0 == pytest.approx(t.c + 7.5)
    assert g.y0 == pytest.approx(t.f - 60 * 15.0 + 7.5)
    assert _plane_error(ter) < 1e-3
    assert ter.source == path


def test_projected_dem_resampled_to_coarser_cells(plane_dem_utm):
    path, _ = plane_dem_utm
    ter = load_terrain(TerrainConfig(dem=path, cell_m=25.0))
    assert ter.grid.cell == 25.0
    assert (ter.grid.nx, ter.grid.ny) == (48, 36)  # 1200 m x 900 m of 25 m cells
    # GDAL's downsampling bilinear kernel is not exactly symmetric at non-integer ratios: allow
    # the height of a 0.1-cell shift along the slope
    assert _plane_error(ter, interior=1) < 0.1 * 25.0 * math.hypot(PLANE[1], PLANE[2])


def test_height_at_metric_points_matches_plane(plane_dem_utm):
    path, _ = plane_dem_utm
    ter = load_terrain(TerrainConfig(dem=path, cell_m=15.0))
    rng = np.random.default_rng(1)
    xmin, ymin, xmax, ymax = ter.grid.bounds
    x = rng.uniform(xmin + 10, xmax - 10, 500)
    y = rng.uniform(ymin + 10, ymax - 10, 500)
    np.testing.assert_allclose(ter.height_at(x, y), plane(x, y), atol=1e-3)


def test_orientation_with_an_asymmetric_dem(write_tif):
    """One tall peak in the north-east and a pit in the south-west land where written."""
    t = from_origin(X0, Y0 + 40 * 10.0, 10.0, 10.0)  # 40 rows x 50 cols of 10 m
    a = np.full((40, 50), 100.0, np.float32)
    a[5, 40] = 900.0  # row 5 from the top (north), column 40 from the west (east)
    a[33, 4] = -50.0  # south-west (kept: no sea surface)
    ter = load_terrain(TerrainConfig(dem=write_tif("asym.tif", a, UTM19, t), cell_m=10.0, sea_level_m=None))
    i, j = np.unravel_index(np.argmax(ter.height), ter.height.shape)
    assert (i, j) == (40, 40 - 1 - 5)
    i, j = np.unravel_index(np.argmin(ter.height), ter.height.shape)
    assert (i, j) == (4, 40 - 1 - 33)
    # and in metres: the peak pixel's centre
    px, py = pixel_xy(t, 40.5, 5.5)
    assert ter.height_at(px, py) == pytest.approx(900.0)
    assert ter.height_at(*pixel_xy(t, 4.5, 33.5)) == pytest.approx(-50.0)


@pytest.mark.parametrize("lon360", [False, True])
def test_geographic_dem_to_local_utm(plane_dem_lonlat, lon360):
    path, t = plane_dem_lonlat(lon360=lon360)
    ter = load_terrain(TerrainConfig(dem=path, cell_m=15.0))
    assert ter.grid.crs == "EPSG:32619"
    assert _plane_error(ter) < 0.01
    # the grid lies inside the DEM's footprint
    lon, lat = ter.to_lonlat(*ter.grid.ij_to_xy([0, ter.grid.nx - 1], [0, ter.grid.ny - 1]))
    west = t.c - (360.0 if lon360 else 0.0)
    assert west < lon[0] < lon[1] < west + 60 * 0.0002
    assert t.f - 40 * 0.0002 < lat[0] < lat[1] < t.f
    # a ~1.3 km x 0.9 km DEM gives about that many 15 m cells
    assert 0.8 * 60 * 0.0002 * 111320 * math.cos(math.radians(44.3)) / 15 < ter.grid.nx


def test_geographic_dem_coarser_cells_and_crs_override(plane_dem_lonlat):
    path, _ = plane_dem_lonlat()
    ter = load_terrain(TerrainConfig(dem=path, cell_m=30.0))
    assert _plane_error(ter) < 0.1
    # an explicit planning CRS (zone 18, off the DEM's zone) is honoured
    ter18 = load_terrain(TerrainConfig(dem=path, cell_m=30.0, crs="EPSG:32618"))
    assert ter18.grid.crs == "EPSG:32618"
    x18, y18 = ter18.grid.mesh()
    x19, y19 = to_crs("EPSG:32618", UTM19, x18, y18)
    np.testing.assert_allclose(ter18.height, plane(x19, y19), atol=0.1)


def test_int16_dem_with_small_nodata_holes_is_filled(write_tif):
    t = from_origin(X0 - 600.0, Y0 + 450.0, 15.0, 15.0)
    x, y = pixel_centres(t, (60, 80))
    h = plane(x, y)
    a = np.rint(h).astype(np.int16)
    a[10:13, 20:23] = -32768  # a 3x3 hole
    a[40, 60] = -32768  # a single cell
    a[59, 0:4] = -32768  # at the southern edge
    path = write_tif("int16.tif", a, UTM19, t, nodata=-32768, dtype="int16")
    ter = load_terrain(TerrainConfig(dem=path, cell_m=15.0))
    assert np.isfinite(ter.height).all()
    xx, yy = ter.grid.mesh()
    err = np.abs(ter.height - plane(xx, yy))
    assert err.max() < 0.5 + 2 * 0.05 * 15.0  # integer rounding + a couple of cells of slope
    # away from the holes the integer heights are copied as written
    ix, iy = ter.grid.xy_to_ij(*pixel_xy(t, 40.5, 30.5))
    assert ter.height[int(round(float(ix))), int(round(float(iy)))] == a[30, 40]


def test_float32_nan_holes_are_filled(write_tif):
    t = from_origin(X0, Y0, 20.0, 20.0)
    x, y = pixel_centres(t, (30, 30))
    a = plane(x, y).astype(np.float32)
    a[14:17, 14:17] = np.nan
    ter = load_terrain(TerrainConfig(dem=write_tif("nan.tif", a, UTM19, t), cell_m=20.0))
    assert np.isfinite(ter.height).all()
    # harmonic fill reproduces a plane exactly (up to float32 rounding)
    assert _plane_error(ter) < 1e-3


def test_large_hole_is_an_error_naming_the_file(write_tif):
    t = from_origin(X0, Y0, 15.0, 15.0)
    a = np.full((60, 60), 500.0, np.float32)
    a[20:35, 20:35] = -9999.0  # 225 cells > MAX_HOLE_CELLS
    assert 15 * 15 > MAX_HOLE_CELLS
    path = write_tif("holey.tif", a, UTM19, t, nodata=-9999.0)
    with pytest.raises(InputError, match="nodata hole") as e:
        load_terrain(TerrainConfig(dem=path, cell_m=15.0))
    assert "holey.tif" in str(e.value)


def test_large_hole_outside_the_mission_area_is_filled(write_tif):
    t = from_origin(X0, Y0, 15.0, 15.0)
    a = np.full((60, 60), 500.0, np.float32)
    a[0:15, 45:60] = -9999.0  # north-east corner
    path = write_tif("corner.tif", a, UTM19, t, nodata=-9999.0)
    # mission area: the south-west quarter, without margin -> the grid is clipped to it
    lon, lat = to_crs(UTM19, "EPSG:4326", [X0 + 30, X0 + 300], [Y0 - 870, Y0 - 600])
    ext = (lon[0], lat[0], lon[1], lat[1])
    ter = load_terrain(TerrainConfig(dem=path, cell_m=15.0, margin_m=0.0), extent_lonlat=ext)
    assert np.allclose(ter.height, 500.0)
    assert ter.grid.nx < 60 and ter.grid.ny < 60
    xmin, ymin, xmax, ymax = ter.grid.bounds
    assert xmin <= X0 + 30 and xmax >= X0 + 300 and ymin <= Y0 - 870 and ymax >= Y0 - 600
    # the same hole inside a whole-DEM mission area is an error
    with pytest.raises(InputError, match="corner.tif"):
        load_terrain(
            TerrainConfig(dem=path, cell_m=15.0, margin_m=0.0), extent_lonlat=(-72.0, 43.0, -70.0, 45.0)
        )


def test_mission_area_outside_the_dem(plane_dem_utm):
    path, _ = plane_dem_utm
    with pytest.raises(InputError, match="does not overlap"):
        load_terrain(TerrainConfig(dem=path), extent_lonlat=(10.0, 10.0, 10.1, 10.1))


def test_missing_unreadable_and_unreferenced_dems(tmp_path, write_tif):
    with pytest.raises(InputError, match="nope.tif"):
        load_terrain(TerrainConfig(dem=tmp_path / "nope.tif"))
    bad = tmp_path / "bad.tif"
    bad.write_text("not a tiff")
    with pytest.raises(InputError, match="bad.tif"):
        load_terrain(TerrainConfig(dem=bad))
    import rasterio

    nocrs = tmp_path / "nocrs.tif"
    with rasterio.open(nocrs, "w", driver="GTiff", width=4, height=4, count=1, dtype="float32") as dst:
        dst.write(np.zeros((1, 4, 4), np.float32))
    with pytest.raises(InputError, match="no CRS"):
        load_terrain(TerrainConfig(dem=nocrs))


# --- flat surface ------------------------------------------------------------------------------


def test_flat_surface_covers_extent_plus_margin():
    ext = (92.0, -36.0, 93.0, -35.0)
    ter = load_terrain(TerrainConfig(flat=0.0, cell_m=1000.0, margin_m=5000.0), extent_lonlat=ext)
    g = ter.grid
    assert g.crs == "EPSG:32746"
    assert ter.source is None and "flat" in ter.vertical_datum
    assert np.all(ter.height == 0.0) and ter.height.shape == (g.nx, g.ny)
    # every point of the extent's outline is inside the grid by at least the margin
    t = np.linspace(0, 1, 50)
    lon = np.concatenate([92 + t, 92 + t, 92 + 0 * t, 93 + 0 * t])
    lat = np.concatenate([-36 + 0 * t, -35 + 0 * t, -36 + t, -36 + t])
    x, y = ter.from_lonlat(lon, lat)
    xmin, ymin, xmax, ymax = g.bounds
    assert (x - xmin).min() >= 5000 - 1e-6 and (xmax - x).min() >= 5000 - 1e-6
    assert (y - ymin).min() >= 5000 - 1e-6 and (ymax - y).min() >= 5000 - 1e-6
    # ... and not much more (one cell of rounding)
    assert (x - xmin).min() < 5000 + 1000 and (ymax - y).min() < 5000 + 1000
    # round trip lon/lat <-> metres
    lon2, lat2 = ter.to_lonlat(x, y)
    np.testing.assert_allclose(lon2, lon, atol=1e-9)
    np.testing.assert_allclose(lat2, lat, atol=1e-9)


def test_flat_surface_needs_an_extent():
    with pytest.raises(InputError, match="extent"):
        load_terrain(TerrainConfig(flat=12.5))


def test_flat_surface_height_and_crs_override():
    ter = load_terrain(
        TerrainConfig(flat=12.5, cell_m=200.0, crs="EPSG:32619", margin_m=0.0),
        extent_lonlat=(-71.35, 44.25, -71.25, 44.30),
    )
    assert ter.grid.crs == "EPSG:32619"
    assert ter.height_at(ter.grid.x0 + 333.0, ter.grid.y0 + 444.0) == 12.5


# --- demo data ---------------------------------------------------------------------------------


def _demo_script():
    spec = importlib.util.spec_from_file_location("make_demo_data", ROOT / "scripts" / "make_demo_data.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_demo_dem_is_regenerated_identically_and_is_a_massif():
    import rasterio

    mod = _demo_script()
    with rasterio.open(ROOT / "dem" / "mount_washington.tif") as src:
        committed = src.read(1)
        assert src.crs.to_epsg() == 32619
        assert (src.width, src.height) == (550, 550) and src.res == (15.0, 15.0)
        cx, cy = src.xy(275, 275)
    np.testing.assert_allclose(mod.massif(), committed, atol=0.11)  # 0.1 m rounding flips
    lon, lat = to_crs(UTM19, "EPSG:4326", [cx], [cy])
    assert abs(lat[0] - 44.27) < 0.03 and abs(lon[0] + 71.30) < 0.03
    assert committed.max() - committed.min() > 1000.0
    assert 1800 < committed.max() < 2000 and committed.min() < 600
    # a real massif: the summit is a local maximum well inside, slopes vary, no spikes
    r, c = np.unravel_index(np.argmax(committed), committed.shape)
    assert 100 < r < 450 and 100 < c < 450
    gy, gx = np.gradient(committed.astype(float), 15.0)
    slope = np.degrees(np.arctan(np.hypot(gx, gy)))
    assert np.percentile(slope, 90) > 20 and slope.max() < 80

    with rasterio.open(ROOT / "configs" / "poc_mount_washington.tif") as src:
        assert src.crs.to_epsg() == 4326
        committed_poc = src.read(1)
    p, _, _ = mod.poc_raster()
    assert np.abs(p.astype(int) - committed_poc.astype(int)).max() <= 1


def test_demo_poc_on_the_demo_grid_matches_the_three_gaussians():
    mod = _demo_script()
    ter = load_terrain(TerrainConfig(dem=ROOT / "dem" / "mount_washington.tif", cell_m=15.0))
    p = read_probability_raster(ROOT / "configs" / "poc_mount_washington.tif", ter.grid)
    xx, yy = ter.grid.mesh()
    cx, cy = mod.dem_centre_xy()
    ref = mod.mixture_density(xx - cx, yy - cy)
    ref /= ref.sum()
    assert np.abs(p - ref).sum() < 0.02
    for g in mod.GAUSSIANS:  # each component's mass lies around its own mean
        near = np.hypot(xx - cx - g[0], yy - cy - g[1]) < 2.5 * g[2]
        assert p[near].sum() == pytest.approx(g[5] / sum(q[5] for q in mod.GAUSSIANS), abs=0.03)


@pytest.mark.parametrize("lon360", [False, True])
def test_mission_area_reads_only_its_window(plane_dem_lonlat, lon360):
    path, t = plane_dem_lonlat(lon360=lon360, name=f"win{lon360}.tif")
    full = load_terrain(TerrainConfig(dem=path, cell_m=15.0))
    # a box in the middle of the DEM, extent given in -180..180 longitudes
    west = t.c - (360.0 if lon360 else 0.0)
    ext = (west + 0.004, t.f - 0.005, west + 0.007, t.f - 0.003)
    ter = load_terrain(TerrainConfig(dem=path, cell_m=15.0, margin_m=30.0), extent_lonlat=ext)
    assert ter.grid.crs == full.grid.crs
    assert ter.grid.nx * ter.grid.ny < 0.5 * full.grid.nx * full.grid.ny
    assert _plane_error(ter) < 0.01
    # the box plus its margin is on the grid
    t_ = np.linspace(0, 1, 20)
    lon = np.concatenate([ext[0] + 0 * t_, ext[2] + 0 * t_, ext[0] + (ext[2] - ext[0]) * t_])
    lat = np.concatenate([ext[1] + (ext[3] - ext[1]) * t_, ext[1] + (ext[3] - ext[1]) * t_, ext[1] + 0 * t_])
    x, y = ter.from_lonlat(lon, lat)
    xmin, ymin, xmax, ymax = ter.grid.bounds
    assert (x > xmin + 15).all() and (x < xmax - 15).all()
    assert (y > ymin + 15).all() and (y < ymax - 15).all()


def test_compound_crs_dem_keeps_heights_and_names_the_vertical_datum(write_tif):
    t = from_origin(X0 - 600.0, Y0 + 450.0, 15.0, 15.0)
    x, y = pixel_centres(t, (60, 80))
    path = write_tif("navd88.tif", plane(x, y).astype(np.float32), "EPSG:32619+5703", t)
    ter = load_terrain(TerrainConfig(dem=path, cell_m=15.0))
    assert ter.grid.crs == "EPSG:32619"
    assert (ter.grid.nx, ter.grid.ny) == (80, 60)
    assert "NAVD88" in ter.vertical_datum
    assert _plane_error(ter) < 1e-3


def test_oversized_planning_grid_is_refused_before_allocating(plane_dem_utm):
    # A typo such as cell_m: 0.05 must not ask for tens of GB: the error names the key to raise.
    extent = (-71.40, 44.20, -71.20, 44.35)  # ~16 km x 17 km
    with pytest.raises(InputError, match=r"larger than 30,000,000 cells; raise terrain.cell_m"):
        load_terrain(TerrainConfig(flat=0.0, cell_m=2.0, margin_m=0.0), extent_lonlat=extent)
    g = load_terrain(TerrainConfig(flat=0.0, cell_m=20.0, margin_m=0.0), extent_lonlat=extent).grid
    assert g.nx * g.ny < 30_000_000
    with pytest.raises(InputError, match=r"raise terrain.cell_m \("):
        load_terrain(TerrainConfig(dem=plane_dem_utm[0], cell_m=0.05))
