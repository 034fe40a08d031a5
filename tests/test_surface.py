"""The surface: max(DEM, sea level), heights in feet and US survey feet converted to metres.

Real GeoTIFFs written with rasterio in ``tmp_path``; a DEM whose pixel size equals ``cell_m`` in
its own projected CRS is copied onto the planning grid without resampling, so the expected
surfaces are exact.
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np
import pytest
import rasterio
import yaml
from rasterio.crs import CRS
from rasterio.transform import from_origin
from rasterio.warp import transform as warp_transform
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.core.model import Grid
from fm2plan.core.terrain import Terrain, sea_surface
from fm2plan.errors import InputError, MissionError
from fm2plan.inputs.dem import load_terrain
from fm2plan.inputs.units import dem_vertical_unit
from fm2plan.mission import TerrainConfig, load_mission
from tests.conftest import UTM19, X0, Y0, plane
from tests.rasters import pixel_centres, write_geotiff

FOOT = 0.3048
US_FOOT = 1200.0 / 3937.0
T = from_origin(X0 - 600.0, Y0 + 450.0, 15.0, 15.0)  # 60 rows x 80 cols of 15 m
SHAPE = (60, 80)


def _grid_order(a_rowcol: np.ndarray) -> np.ndarray:
    """Raster order (row 0 north) -> planning order ``[ix, iy]`` (iy 0 south)."""
    return np.asarray(a_rowcol, np.float64)[::-1, :].T


def _coast() -> np.ndarray:
    """A coast running north-south: seabed to −120 m in the west, land to +117 m in the east.

    Integer metres (exact in float32); a few land cells at exactly 0 m (the shore itself).
    """
    cols = np.arange(SHAPE[1])
    rows = np.arange(SHAPE[0])
    return (3.0 * (cols[None, :] - 40) + 0.0 * rows[:, None]).astype(np.float32)


def _write(path: Path, arr, crs=UTM19, unit: str | None = None) -> Path:
    write_geotiff(path, arr, crs, T)
    if unit is not None:
        with rasterio.open(path, "r+") as dst:
            dst.set_band_unit(1, unit)
    return path


def _dem(tmp_path, name, arr, crs=UTM19, unit=None, sea=0.0) -> Terrain:
    path = _write(tmp_path / name, arr, crs=crs, unit=unit)
    return load_terrain(TerrainConfig(dem=path, cell_m=15.0, sea_level_m=sea))


# --- the sea surface -------------------------------------------------------------------------


def test_coastal_dem_with_bathymetry_gives_the_sea_surface(tmp_path):
    dem = _coast()
    assert (dem < 0).any() and (dem == 0).any() and (dem > 0).any()
    ter = _dem(tmp_path, "coast.tif", dem)
    expected = _grid_order(np.maximum(dem, 0.0))
    np.testing.assert_array_equal(ter.height, expected)
    assert ter.sea_cells == int((dem < 0).sum()) == 40 * 60  # the shore at 0 m is not raised
    assert ter.sea_level_m == 0.0 and ter.vertical_unit == "metre"
    # a point over the sea is on the sea surface, one over land on the ground
    x_sea, x_land = X0 - 600.0 + 15.0 * 10.5, X0 - 600.0 + 15.0 * 60.5
    assert ter.height_at(x_sea, Y0) == pytest.approx(0.0)
    assert ter.height_at(x_land, Y0) == pytest.approx(3.0 * 20)


def test_sea_level_off_keeps_the_seabed_and_another_level_is_used_as_given(tmp_path):
    dem = _coast()
    off = _dem(tmp_path, "coast.tif", dem, sea=None)
    np.testing.assert_array_equal(off.height, _grid_order(dem))
    assert off.sea_cells == 0 and off.sea_level_m is None
    assert off.height.min() == pytest.approx(-120.0)
    # a vertical datum whose sea surface is at +6 m (e.g. a geoid above the DEM's zero)
    high = load_terrain(TerrainConfig(dem=tmp_path / "coast.tif", cell_m=15.0, sea_level_m=6.0))
    np.testing.assert_array_equal(high.height, _grid_order(np.maximum(dem, 6.0)))
    assert high.sea_cells == int((dem < 6.0).sum()) == 42 * 60


def test_sea_surface_inside_a_mission_window(tmp_path):
    # only the window around the mission area is read; the count is of planning-grid cells
    path = _write(tmp_path / "coast.tif", _coast())
    lon, lat = warp_transform(UTM19, "EPSG:4326", [X0 - 300, X0 + 150], [Y0 - 150, Y0])
    ter = load_terrain(
        TerrainConfig(dem=path, cell_m=15.0, margin_m=0.0), extent_lonlat=(lon[0], lat[0], lon[1], lat[1])
    )
    xx, _ = ter.grid.mesh()
    ground = 3.0 * ((xx - (X0 - 600.0)) / 15.0 - 0.5 - 40)
    np.testing.assert_allclose(ter.height, np.maximum(ground, 0.0), atol=1e-9)
    assert ter.sea_cells == int((ground < 0).sum()) > 0
    assert ter.sea_cells < ter.grid.nx * ter.grid.ny


def test_flat_surfaces_and_from_array():
    extent = (-71.31, 44.26, -71.29, 44.28)
    sea = load_terrain(TerrainConfig(flat=0.0, cell_m=50.0), extent_lonlat=extent)
    assert (sea.height == 0.0).all() and sea.sea_cells == 0 and sea.sea_level_m == 0.0
    low = load_terrain(TerrainConfig(flat=-10.0, cell_m=50.0), extent_lonlat=extent)
    assert (low.height == 0.0).all() and low.sea_cells == low.height.size
    kept = load_terrain(TerrainConfig(flat=-10.0, cell_m=50.0, sea_level_m=None), extent_lonlat=extent)
    assert (kept.height == -10.0).all() and kept.sea_cells == 0

    g = Grid(UTM19, 0.0, 0.0, 10.0, 3, 2)
    h = np.array([[-5.0, 1.0], [2.0, -0.5], [0.0, 7.0]])
    assert (Terrain.from_array(h, g).height == h).all()  # default: unchanged
    t = Terrain.from_array(h, g, sea_level_m=0.0)
    np.testing.assert_array_equal(t.height, np.maximum(h, 0.0))
    assert t.sea_cells == 2 and t.sea_level_m == 0.0
    surface, n = sea_surface(h, 1.0)
    assert n == 3 and (surface == np.maximum(h, 1.0)).all() and (h[0, 0] == -5.0)
    with pytest.raises(ValueError, match="finite"):
        sea_surface(h, float("nan"))


# --- vertical units ----------------------------------------------------------------------------


def _plane_rowcol() -> np.ndarray:
    x, y = pixel_centres(T, SHAPE)
    return plane(x, y).astype(np.float32)


@pytest.mark.parametrize(
    "unit, factor, name",
    [
        ("ft", FOOT, "foot"),
        ("foot", FOOT, "foot"),
        ("feet", FOOT, "foot"),
        ("international foot", FOOT, "foot"),
        ("US survey foot", US_FOOT, "US survey foot"),
        ("ftUS", US_FOOT, "US survey foot"),
        ("us-ft", US_FOOT, "US survey foot"),
        ("foot_us", US_FOOT, "US survey foot"),
        ("m", 1.0, "metre"),
        ("metre", 1.0, "metre"),
        ("meters", 1.0, "metre"),
        ("cm", 0.01, "centimetre"),
    ],
)
def test_band_unit_is_converted_to_metres(tmp_path, unit, factor, name):
    a = _plane_rowcol()
    metres = _dem(tmp_path, "m.tif", a, sea=None)
    other = _dem(tmp_path, "u.tif", a, unit=unit, sea=None)
    assert metres.vertical_unit == "metre"
    assert other.vertical_unit == name
    assert dem_vertical_unit(tmp_path / "u.tif") == name
    np.testing.assert_allclose(other.height, metres.height * factor, rtol=0, atol=1e-6)
    if factor != 1.0:
        assert np.abs(other.height - metres.height).max() > 1.0  # the test can fail


def test_sea_level_is_applied_in_metres_after_conversion(tmp_path):
    # 3 ft = 0.9144 m is below a 1 m sea; 4 ft = 1.2192 m is above it
    a = np.full(SHAPE, 4.0, np.float32)
    a[:, :10] = 3.0
    a[:, :5] = -300.0
    ter = _dem(tmp_path, "ft.tif", a, unit="ft", sea=1.0)
    assert ter.sea_cells == 10 * SHAPE[0]
    np.testing.assert_allclose(ter.height, _grid_order(np.maximum(a * FOOT, 1.0)), atol=1e-9)


def test_unknown_unit_names_the_file_and_the_unit(tmp_path):
    path = _write(tmp_path / "furlongs.tif", _plane_rowcol(), unit="furlong")
    with pytest.raises(
        InputError,
        match=r"^DEM heights are in unknown unit 'furlong' .*"
        r"\(.*furlongs\.tif\)$",
    ):
        load_terrain(TerrainConfig(dem=path, cell_m=15.0))
    with pytest.raises(InputError, match="unknown unit 'furlong'"):
        dem_vertical_unit(path)


@pytest.mark.parametrize(
    "crs, factor, name",
    [
        ("EPSG:32619+6360", US_FOOT, "US survey foot"),  # NAVD88 height (ftUS)
        ("EPSG:32619+8228", FOOT, "foot"),  # NAVD88 height (ft)
        ("EPSG:32619+5703", 1.0, "metre"),  # NAVD88 height (m)
    ],
)
def test_compound_crs_vertical_unit_in_a_geotiff(tmp_path, crs, factor, name):
    a = _plane_rowcol()
    metres = _dem(tmp_path, "m.tif", a, sea=None)
    ter = _dem(tmp_path, "compound.tif", a, crs=crs, sea=None)
    assert ter.vertical_unit == name and "NAVD88" in ter.vertical_datum
    np.testing.assert_allclose(ter.height, metres.height * factor, rtol=0, atol=1e-6)


def test_compound_crs_unit_without_a_band_unit(tmp_path):
    # GDAL reports a GeoTIFF's vertical unit as the band unit; a VRT over a plain GeoTIFF with a
    # compound CRS has none, so the unit must come from the CRS's WKT
    a = _plane_rowcol()
    metres = _dem(tmp_path, "m.tif", a, sea=None)
    wkt = CRS.from_user_input("EPSG:32619+6360").to_wkt()
    vrt = tmp_path / "ftus.vrt"
    vrt.write_text(
        f'<VRTDataset rasterXSize="{SHAPE[1]}" rasterYSize="{SHAPE[0]}">\n'
        f"  <SRS>{escape(wkt)}</SRS>\n"
        f"  <GeoTransform>{T.c}, {T.a}, 0, {T.f}, 0, {T.e}</GeoTransform>\n"
        '  <VRTRasterBand dataType="Float32" band="1"><SimpleSource>\n'
        '    <SourceFilename relativeToVRT="1">m.tif</SourceFilename><SourceBand>1</SourceBand>\n'
        "  </SimpleSource></VRTRasterBand>\n</VRTDataset>\n"
    )
    with rasterio.open(vrt) as src:
        assert not src.units[0] and "VERT_CS" in src.crs.to_wkt()  # the case under test
    ter = load_terrain(TerrainConfig(dem=vrt, cell_m=15.0, sea_level_m=None))
    assert ter.vertical_unit == "US survey foot"
    np.testing.assert_allclose(ter.height, metres.height * US_FOOT, rtol=0, atol=1e-6)


# --- validate ----------------------------------------------------------------------------------


def _mission(tmp_path, terrain: dict) -> Path:
    p = tmp_path / "m.yaml"
    p.write_text(
        yaml.safe_dump(
            {
                "name": "coast",
                "terrain": terrain,
                "probability": {
                    "gaussians": {"components": [{"mean": [-71.30, 44.27], "sigma_m": [200, 100]}]}
                },
            }
        )
    )
    return p


def test_validate_prints_the_unit_read_and_the_sea_level(tmp_path):
    runner = CliRunner()
    _write(tmp_path / "ftus.tif", _coast(), unit="ftUS")
    r = runner.invoke(app, ["validate", str(_mission(tmp_path, {"dem": "ftus.tif"}))])
    assert r.exit_code == 0, r.output
    assert "  heights: US survey foot (converted to metres), sea level 0 m" in r.stdout.splitlines()

    _write(tmp_path / "m.tif", _coast())
    r = runner.invoke(app, ["validate", str(_mission(tmp_path, {"dem": "m.tif", "sea_level_m": None}))])
    assert r.exit_code == 0, r.output
    assert "  heights: metres, sea level off" in r.stdout.splitlines()

    r = runner.invoke(app, ["validate", str(_mission(tmp_path, {"flat": 0.0, "sea_level_m": 2.5}))])
    assert r.exit_code == 0, r.output
    assert "  heights: metres (flat), sea level 2.5 m" in r.stdout.splitlines()

    _write(tmp_path / "furlong.tif", _coast(), unit="furlong")
    r = runner.invoke(app, ["validate", str(_mission(tmp_path, {"dem": "furlong.tif"}))])
    assert r.exit_code == 1
    assert r.stderr.strip().splitlines() == [
        f"error: DEM heights are in unknown unit 'furlong' (expected metres, feet or US survey "
        f"feet) ({tmp_path / 'furlong.tif'})"
    ]


# --- the mission key ---------------------------------------------------------------------------


def test_mission_sea_level_key(tmp_path):
    assert load_mission(_mission(tmp_path, {"flat": 0.0})).terrain.sea_level_m == 0.0
    m = load_mission(_mission(tmp_path, {"flat": 0.0, "sea_level_m": None}))
    assert m.terrain.sea_level_m is None
    m = load_mission(_mission(tmp_path, {"flat": 0.0, "sea_level_m": -0.4}))
    assert m.terrain.sea_level_m == pytest.approx(-0.4)
    with pytest.raises(MissionError, match=r"terrain\.sea_level_m"):
        load_mission(_mission(tmp_path, {"flat": 0.0, "sea_level_m": "x"}))
