"""DEM tiles: ``terrain.dem`` as a list or a glob, mosaicked on read around the mission area.

Real GeoTIFFs in ``tmp_path``. The reference surface is analytic,

    f(x, y) = 1000 + 0.05 (x - X0) - 0.03 (y - Y0) + A sin(k (x - X0)) cos(k (y - Y0))

in UTM 19N metres (k = 2π / 900 m): a slope with hills, so that a tile placed one pixel off, a
seam filled from one side or a height left in feet shows by metres. Tiles cut from one file on
its own pixel lattice must give that file's planning surface exactly; tiles in another CRS or
resolution are resampled, and their error is bounded by the bilinear interpolation error
(see :func:`_resampling_bound`).
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np
import pytest
import rasterio
import yaml
from rasterio.errors import RasterioIOError
from rasterio.transform import from_origin
from rasterio.windows import Window
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.core.terrain import Terrain
from fm2plan.errors import InputError, MissionError
from fm2plan.inputs.dem import load_terrain
from fm2plan.inputs.units import dem_vertical_unit
from fm2plan.mission import TerrainConfig, load_mission
from tests.conftest import UTM19, X0, Y0
from tests.rasters import pixel_centres, to_crs, write_geotiff

FOOT = 0.3048
A_M = 50.0  # hill amplitude, metres
K = 2.0 * math.pi / 900.0  # hill wavenumber, 1/m
#: Largest second directional derivative of f: the Hessian of A sin(kx) cos(ky) has the
#: eigenvalues -A k² (sin kx cos ky ± cos kx sin ky), of magnitude <= A k².
CURVATURE = A_M * K * K
#: Largest slope of f: the plane's, plus A k for the hills.
GRADIENT = math.hypot(0.05, 0.03) + A_M * K
T = from_origin(X0 - 900.0, Y0 + 900.0, 15.0, 15.0)  # the whole DEM: 120 x 120 px of 15 m
SHAPE = (120, 120)


def f(x, y):
    x = np.asarray(x, float) - X0
    y = np.asarray(y, float) - Y0
    return 1000.0 + 0.05 * x - 0.03 * y + A_M * np.sin(K * x) * np.cos(K * y)


def _bilinear_bound(*pixels_m) -> float:
    """Error bound of bilinear interpolation stages, metres.

    Bilinear interpolation on a lattice of spacings (hu, hv) (in metres, along its own axes)
    errs by at most (hu² + hv²) · M / 8 on a function whose second directional derivatives are
    at most M (:data:`CURVATURE`); interpolating values that already err by e is a convex
    combination, adding at most e. So stages add up: ``pixels_m`` is one (hu, hv) per stage.
    """
    return CURVATURE / 8.0 * sum(hu * hu + hv * hv for hu, hv in pixels_m)


def _resampling_bound(*pixels_m) -> float:
    """Error bound of GDAL reprojection stages (``rasterio.warp.reproject``), metres.

    The bilinear bound plus GDAL's approximate coordinate transformer, which places each
    destination pixel within 0.125 source pixels (its default error threshold) of where the
    exact transformation puts it: at most 0.125 · max(hu, hv) · :data:`GRADIENT` per stage.
    """
    slack = sum(0.125 * max(hu, hv) * GRADIENT for hu, hv in pixels_m)
    return _bilinear_bound(*pixels_m) + slack


def _whole(tmp_path, dtype=np.float32) -> Path:
    """The whole DEM: f at the pixel centres of :data:`T`, UTM 19N."""
    x, y = pixel_centres(T, SHAPE)
    name = f"whole_{np.dtype(dtype).name}.tif"
    return write_geotiff(tmp_path / name, f(x, y).astype(dtype), UTM19, T)


def _cut(src: Path, folder: Path, rows=(0, 60, 120), cols=(0, 60, 120), stem="t") -> list[Path]:
    """Cut a GeoTIFF into tiles on its own pixel lattice (row-major: NW, NE, SW, SE)."""
    folder.mkdir(exist_ok=True)
    out = []
    with rasterio.open(src) as s:
        for i in range(len(rows) - 1):
            for j in range(len(cols) - 1):
                w = Window(cols[j], rows[i], cols[j + 1] - cols[j], rows[i + 1] - rows[i])
                out.append(
                    write_geotiff(
                        folder / f"{stem}{i}{j}.tif",
                        s.read(1, window=w),
                        s.crs,
                        s.window_transform(w),
                        nodata=s.nodata,
                    )
                )
    return out


def _extent(x0, x1, y0, y1, crs=UTM19):
    lon, lat = to_crs(crs, "EPSG:4326", [x0, x1], [y0, y1])
    return (float(min(lon)), float(min(lat)), float(max(lon)), float(max(lat)))


#: A mission area across the tile edges: the four tiles of the 2 x 2 cut meet at (X0, Y0).
ACROSS = _extent(X0 - 200.0, X0 + 250.0, Y0 - 300.0, Y0 + 150.0)


def _load(dem, extent=ACROSS, **kw) -> Terrain:
    kw.setdefault("cell_m", 15.0)
    kw.setdefault("margin_m", 0.0)
    return load_terrain(TerrainConfig(dem=dem, **kw), extent_lonlat=extent)


def _same_surface(a: Terrain, b: Terrain, atol: float = 0.0) -> None:
    assert a.grid.crs == b.grid.crs and (a.grid.nx, a.grid.ny) == (b.grid.nx, b.grid.ny)
    assert a.grid.x0 == pytest.approx(b.grid.x0, abs=1e-6)
    assert a.grid.y0 == pytest.approx(b.grid.y0, abs=1e-6)
    np.testing.assert_allclose(a.height, b.height, rtol=0, atol=atol)
    assert (a.height_lo is None) == (b.height_lo is None)
    if a.height_lo is not None:
        np.testing.assert_allclose(a.height_lo, b.height_lo, rtol=0, atol=atol)
        np.testing.assert_allclose(a.height_hi, b.height_hi, rtol=0, atol=atol)


# --- tiles of one file --------------------------------------------------------------------------


@pytest.mark.parametrize("cell, crs", [(15.0, None), (20.0, None), (15.0, "EPSG:32618")])
def test_2x2_tiles_give_the_whole_file_surface_across_the_edges(tmp_path, cell, crs):
    whole = _whole(tmp_path)
    tiles = _cut(whole, tmp_path / "tiles")
    ref = _load(whole, cell_m=cell, crs=crs)
    ter = _load(tuple(tiles), cell_m=cell, crs=crs)
    # aligned (15 m in its own CRS), resampled (20 m) or reprojected (zone 18): exactly the same
    _same_surface(ter, ref)
    assert ter.tiles == tuple(tiles) and ter.source == tiles[0]  # the area touches all four
    xx, yy = to_crs(ter.grid.crs, UTM19, *ter.grid.mesh())
    assert xx.min() < X0 < xx.max() and yy.min() < Y0 < yy.max()  # ... across both seams
    if cell == 15.0 and crs is None:
        np.testing.assert_array_equal(ter.height, f(xx, yy).astype(np.float32))
    # and with no mission area: the whole mosaic
    _same_surface(
        load_terrain(TerrainConfig(dem=tuple(tiles), cell_m=cell, crs=crs)),
        load_terrain(TerrainConfig(dem=whole, cell_m=cell, crs=crs)),
    )


def test_2x2_geographic_tiles_give_the_whole_file_surface(tmp_path):
    # SRTM / Copernicus-like: EPSG:4326 tiles on one lattice, planned in the local UTM zone
    lon0, lat0 = to_crs(UTM19, "EPSG:4326", [X0], [Y0])
    t = from_origin(float(lon0[0]) - 0.012, float(lat0[0]) + 0.009, 0.0002, 0.00015)
    lon, lat = pixel_centres(t, SHAPE)
    x, y = to_crs("EPSG:4326", UTM19, lon, lat)
    whole = write_geotiff(tmp_path / "whole_ll.tif", f(x, y).astype(np.float32), "EPSG:4326", t)
    tiles = _cut(whole, tmp_path / "ll")
    ext = _extent(
        float(lon0[0]) - 0.003,
        float(lon0[0]) + 0.004,
        float(lat0[0]) - 0.002,
        float(lat0[0]) + 0.003,
        crs="EPSG:4326",
    )
    ref = _load(whole, extent=ext)
    ter = _load(tuple(tiles), extent=ext)
    assert ter.grid.crs == ref.grid.crs == UTM19 and len(ter.tiles) == 4
    _same_surface(ter, ref, atol=1e-6)
    # a VRT over the same tiles (GDAL mosaics it) still works and agrees
    vrt = tmp_path / "ll" / "mosaic.vrt"
    _write_vrt(vrt, tiles, t, SHAPE)
    _same_surface(_load(vrt, extent=ext), ref, atol=1e-6)


def _write_vrt(vrt: Path, tiles, t, shape) -> None:
    """A hand-written ``gdalbuildvrt`` of tiles on the lattice of ``t``."""
    sources = []
    for p in tiles:
        with rasterio.open(p) as s:
            c = round((s.transform.c - t.c) / t.a)
            r = round((s.transform.f - t.f) / t.e)
            sources.append(
                f'<SimpleSource><SourceFilename relativeToVRT="1">{p.name}</SourceFilename>'
                f'<SourceBand>1</SourceBand><SrcRect xOff="0" yOff="0" xSize="{s.width}" '
                f'ySize="{s.height}"/><DstRect xOff="{c}" yOff="{r}" xSize="{s.width}" '
                f'ySize="{s.height}"/></SimpleSource>'
            )
            wkt = s.crs.to_wkt()
    vrt.write_text(
        f'<VRTDataset rasterXSize="{shape[1]}" rasterYSize="{shape[0]}">'
        f"<SRS>{escape(wkt)}</SRS><GeoTransform>{t.c!r}, {t.a!r}, 0, {t.f!r}, 0, {t.e!r}"
        '</GeoTransform><VRTRasterBand dataType="Float32" band="1">'
        + "".join(sources)
        + "</VRTRasterBand></VRTDataset>"
    )


def test_a_glob_and_a_list_give_the_same_tiles_and_surface(tmp_path):
    tiles = _cut(_whole(tmp_path), tmp_path / "tiles")
    base = {
        "name": "tiles",
        "probability": {
            "gaussians": {
                "components": [
                    {"mean": [(ACROSS[0] + ACROSS[2]) / 2, (ACROSS[1] + ACROSS[3]) / 2], "sigma_m": [60, 40]}
                ]
            }
        },
    }
    by_glob = _mission(tmp_path, base, {"dem": "tiles/t*.tif"})
    listed = [f"tiles/{p.name}" for p in reversed(tiles)]  # a list keeps its own order
    by_list = _mission(tmp_path, base, {"dem": listed})
    tiles = [p.resolve() for p in tiles]
    assert by_glob.terrain.dem == tuple(tiles)  # sorted, resolved to the YAML
    assert by_list.terrain.dem == tuple(reversed(tiles))
    mixed = _mission(
        tmp_path, base, {"dem": ["tiles/t1*.tif", "tiles/t00.tif", "tiles/t01.tif", "tiles/t00.tif"]}
    )
    assert mixed.terrain.dem == (tiles[2], tiles[3], tiles[0], tiles[1])  # duplicates once
    a = load_terrain(by_glob.terrain, extent_lonlat=ACROSS)
    b = load_terrain(by_list.terrain, extent_lonlat=ACROSS)
    _same_surface(a, b)  # the tiles do not overlap: their order does not matter
    assert set(a.tiles) == set(b.tiles) == set(tiles)


def _mission(tmp_path, base: dict, terrain: dict):
    p = tmp_path / "m.yaml"
    p.write_text(yaml.safe_dump({**base, "terrain": {"cell_m": 15.0, **terrain}}))
    return load_mission(p)


# --- only the tiles around the area are read --------------------------------------------------


def _corrupt_pixels(path: Path) -> None:
    """Overwrite every compressed block of a GeoTIFF: its header stays, its pixels are garbage."""
    with rasterio.open(path) as s:
        blocks = [
            (
                int(s.get_tag_item(f"BLOCK_OFFSET_{j}_{i}", "TIFF", bidx=1)),
                int(s.get_tag_item(f"BLOCK_SIZE_{j}_{i}", "TIFF", bidx=1)),
            )
            for (i, j), _ in s.block_windows(1)
        ]
    data = bytearray(path.read_bytes())
    for offset, size in blocks:
        data[offset : offset + size] = b"\xff" * size
    path.write_bytes(bytes(data))


def test_a_tile_far_from_the_area_is_not_read(tmp_path):
    tiles = _cut(_whole(tmp_path), tmp_path / "tiles")
    t_far = from_origin(X0 + 20_000.0, Y0 + 900.0, 15.0, 15.0)  # 20 km east
    far = write_geotiff(tmp_path / "tiles" / "far.tif", np.full((60, 60), 700.0, np.float32), UTM19, t_far)
    _corrupt_pixels(far)
    with rasterio.open(far) as s, pytest.raises(RasterioIOError):
        s.read(1, window=Window(0, 0, 2, 2))  # reading it would raise
    ter = _load((*tiles, far))
    assert far not in ter.tiles and len(ter.tiles) == 4
    _same_surface(ter, _load(tuple(tiles)))
    # a mission area next to it reads it, and the error names it (the test above can fail)
    near_far = _extent(X0 + 20_100.0, X0 + 20_400.0, Y0 + 100.0, Y0 + 400.0)
    with pytest.raises(InputError, match=r"cannot read DEM.*far\.tif"):
        _load((*tiles, far), extent=near_far)
    # only the area's tiles are read: an area inside the north-west tile reads that one only
    ter = _load((*tiles, far), extent=_extent(X0 - 700.0, X0 - 300.0, Y0 + 300.0, Y0 + 700.0))
    assert ter.tiles == (tiles[0],)


def test_an_unreadable_tile_header_is_an_error_naming_it(tmp_path):
    # the footprint of a tile is in its header, which is read for every tile (as gdalbuildvrt)
    tiles = _cut(_whole(tmp_path), tmp_path / "tiles")
    bad = tmp_path / "tiles" / "bad.tif"
    bad.write_text("not a tiff")
    with pytest.raises(InputError, match=r"cannot read DEM.*bad\.tif"):
        _load((*tiles, bad))
    nocrs = tmp_path / "tiles" / "nocrs.tif"
    with rasterio.open(nocrs, "w", driver="GTiff", width=4, height=4, count=1, dtype="float32") as dst:
        dst.write(np.zeros((1, 4, 4), np.float32))
    with pytest.raises(InputError, match=r"no CRS.*nocrs\.tif"):
        _load((*tiles, nocrs))


def test_a_missing_tile_is_a_gap_and_a_gap_in_the_area_is_an_error(tmp_path):
    tiles = _cut(_whole(tmp_path), tmp_path / "tiles")
    three = (tiles[0], tiles[1], tiles[2])  # no south-east tile
    with pytest.raises(InputError, match=r"nodata hole \(or gap\)") as e:
        _load(three)  # the area covers part of it
    assert "3 DEM tiles" in str(e.value)
    # away from the gap (the two northern tiles, across their seam) the surface is the file's
    ext = _extent(X0 - 500.0, X0 + 100.0, Y0 + 60.0, Y0 + 500.0)
    ref = _load(_whole(tmp_path), extent=ext)
    ter = _load(three, extent=ext)
    _same_surface(ter, ref)


def test_an_area_off_every_tile_is_an_error(tmp_path):
    tiles = _cut(_whole(tmp_path), tmp_path / "tiles")
    with pytest.raises(InputError, match=r"does not overlap any DEM tile \(4 DEM tiles: t00"):
        _load(tuple(tiles), extent=(10.0, 10.0, 10.1, 10.1))


# --- tiles in other CRSs, resolutions and units -----------------------------------------------


def _west(tmp_path, dtype=np.float32) -> Path:
    """The whole DEM's western 64 columns (to x = X0 + 60 m): UTM 19N, 15 m."""
    return _cut(_whole(tmp_path, dtype), tmp_path / "w", cols=(0, 64), rows=(0, 120), stem="west")[0]


def _east_lonlat(tmp_path, unit: str | None = None, scale: float = 1.0):
    """f on an EPSG:4326 tile of 0.0002° x 0.00015° (about 16 m x 17 m) from x = X0 - 30 m.

    It overlaps :func:`_west` by about 90 m (tiles overlap as SRTM's do); returns (path,
    transform, pixel size in metres)."""
    lon0, lat0 = to_crs(UTM19, "EPSG:4326", [X0 - 30.0], [Y0 + 950.0])
    lon1, lat1 = to_crs(UTM19, "EPSG:4326", [X0 + 950.0], [Y0 - 950.0])
    t = from_origin(float(lon0[0]), float(lat0[0]), 0.0002, 0.00015)
    shape = (int((lat0[0] - lat1[0]) / 0.00015) + 1, int((lon1[0] - lon0[0]) / 0.0002) + 1)
    lon, lat = pixel_centres(t, shape)
    x, y = to_crs("EPSG:4326", UTM19, lon, lat)
    path = write_geotiff(tmp_path / f"east_ll_{unit}.tif", f(x, y) / scale, "EPSG:4326", t)
    if unit:
        with rasterio.open(path, "r+") as dst:
            dst.set_band_unit(1, unit)
    # its pixel spacings in metres: between neighbouring centres, the largest over the tile
    du = np.hypot(np.diff(x, axis=1), np.diff(y, axis=1)).max()
    dv = np.hypot(np.diff(x, axis=0), np.diff(y, axis=0)).max()
    return path, t, (float(du), float(dv))


def _east_coarse(tmp_path) -> tuple[Path, object]:
    """f on a UTM 19N tile of 30 m pixels from x = X0 - 30 m (another resolution, same CRS)."""
    t = from_origin(X0 - 30.0, Y0 + 930.0, 30.0, 30.0)
    x, y = pixel_centres(t, (64, 34))
    return write_geotiff(tmp_path / "east_30m.tif", f(x, y), UTM19, t), t


def _own_surface(path: Path, x, y) -> np.ndarray:
    """A tile's own bilinear surface at UTM 19N points (scipy, in the tile's pixel space)."""
    from scipy.interpolate import RegularGridInterpolator

    with rasterio.open(path) as s:
        arr = s.read(1).astype(float)
        tr, crs = s.transform, s.crs
    u, v = to_crs(UTM19, crs, x, y)
    col = (np.asarray(u) - tr.c) / tr.a - 0.5
    row = (np.asarray(v) - tr.f) / tr.e - 0.5
    interp = RegularGridInterpolator((np.arange(arr.shape[0]), np.arange(arr.shape[1])), arr)
    return interp(np.column_stack([row.ravel(), col.ravel()])).reshape(np.shape(x))


@pytest.mark.parametrize("order", ["west first", "east first"])
@pytest.mark.parametrize("kind", ["EPSG:4326", "30 m"])
def test_tiles_in_two_crss_and_resolutions_are_mosaicked(tmp_path, kind, order):
    west = _west(tmp_path)
    if kind == "EPSG:4326":
        east, _, east_px = _east_lonlat(tmp_path)
    else:
        east, _ = _east_coarse(tmp_path)
        east_px = (30.0, 30.0)
    tiles = (west, east) if order == "west first" else (east, west)
    area = _extent(X0 - 500.0, X0 + 500.0, Y0 - 500.0, Y0 + 500.0)
    ter = _load(tiles, extent=area)
    ref = _load(_whole(tmp_path), extent=area)  # the single file: f at its pixel centres
    assert ter.tiles == tiles and ter.grid.crs == UTM19
    xx, yy = ter.grid.mesh()
    err = np.abs(ter.height - f(xx, yy))
    # the bound: the east tile resampled once onto the mosaic lattice (the first tile's CRS and
    # the finest resolution, here never coarser than the east tile's pixels), and, unless the
    # mosaic is on the planning grid's lattice (west first: UTM 19N, 15 m, copied), once more
    # onto the grid; the west tile, when not first, is resampled twice at <= its 15 m. The
    # 0.01 m slack covers the float32 west tile.
    if order == "west first":
        bound = _resampling_bound(east_px)
        assert ter.grid == ref.grid  # and equal to the file's where copied
        west_only = xx < X0 - 60.0
        np.testing.assert_allclose(ter.height[west_only], ref.height[west_only], atol=1e-4)
        assert np.abs(ter.height - ref.height).max() <= bound + 0.01
    else:
        bound = _resampling_bound(east_px, east_px)
    assert err.max() <= bound + 0.01
    assert err.max() > 1e-3  # resampled, not a copy of the truth
    # the bounds hold each tile's OWN bilinear surface (away from the overlap, where one wins)
    rng = np.random.default_rng(7)
    xs = rng.uniform(X0 - 480.0, X0 + 480.0, 4000)
    ys = rng.uniform(Y0 - 480.0, Y0 + 480.0, 4000)
    lo, hi = ter.bounds_at(xs, ys)
    for tile, sel in ((west, xs < X0 - 60.0), (east, xs > X0 + 90.0)):
        own = _own_surface(tile, xs[sel], ys[sel])
        assert (lo[sel] <= own + 1e-6).all() and (own <= hi[sel] + 1e-6).all()


@pytest.mark.parametrize("east", ["same lattice", "EPSG:4326"])
def test_a_tile_in_feet_next_to_one_in_metres(tmp_path, east):
    west = _west(tmp_path, np.float64)
    if east == "same lattice":
        x, y = pixel_centres(T, SHAPE)
        feet = write_geotiff(tmp_path / "ft.tif", f(x, y) / FOOT, UTM19, T)
        metres_tile = _cut(
            _whole(tmp_path, np.float64), tmp_path / "m", cols=(60, 120), rows=(0, 120), stem="e"
        )[0]
        feet_tile = _cut(feet, tmp_path / "f", cols=(60, 120), rows=(0, 120), stem="e")[0]
        with rasterio.open(feet_tile, "r+") as tile:
            tile.set_band_unit(1, "ft")
    else:
        metres_tile, _, _ = _east_lonlat(tmp_path)
        feet_tile, _, _ = _east_lonlat(tmp_path, unit="foot", scale=FOOT)
    assert dem_vertical_unit(feet_tile) == "foot"
    metres = _load((west, metres_tile))
    ter = _load((west, feet_tile))
    assert ter.vertical_unit == "metre and foot" and metres.vertical_unit == "metre"
    _same_surface(ter, metres, atol=1e-6)
    assert dem_vertical_unit((west, feet_tile)) == "metre and foot"
    # the test can fail: left in feet, the east heights would be 3.28 times too high
    east_cells = ter.grid.mesh()[0] > X0 + 90.0
    assert (ter.height[east_cells] > 900.0).all() and (ter.height[east_cells] < 1100.0).all()
    if east == "same lattice":
        xx, yy = ter.grid.mesh()
        np.testing.assert_allclose(ter.height, f(xx, yy), atol=1e-6)


# --- the mission key --------------------------------------------------------------------------


def _yaml(tmp_path, dem) -> Path:
    p = tmp_path / "m.yaml"
    p.write_text(
        yaml.safe_dump(
            {
                "name": "tiles",
                "terrain": {"dem": dem},
                "probability": {
                    "gaussians": {"components": [{"mean": [-71.30, 44.27], "sigma_m": [200, 100]}]}
                },
            }
        )
    )
    return p


@pytest.mark.parametrize(
    "dem, field, message",
    [
        ("tiles/*.tif", "terrain.dem", "no file matches 'tiles/*.tif'"),
        ("n4[0-5]w07?.tif", "terrain.dem", "no file matches 'n4[0-5]w07?.tif'"),
        (["a.tif", "missing.tif"], "terrain.dem[1]", "file not found"),
        (["a.tif", "none/*.tif"], "terrain.dem[1]", "no file matches 'none/*.tif'"),
        (["a.tif", 3], "terrain.dem[1]", "must be a file path"),
        ([], "terrain.dem", "must be a file path, a list of them or a glob pattern"),
        ("missing.tif", "terrain.dem", "file not found"),
    ],
)
def test_bad_dem_keys_name_the_field(tmp_path, dem, field, message):
    write_geotiff(tmp_path / "a.tif", np.zeros((4, 4), np.float32), UTM19, T)
    (tmp_path / "tiles").mkdir()
    (tmp_path / "tiles" / "readme.txt").write_text("a folder without tiles")
    with pytest.raises(MissionError) as e:
        load_mission(_yaml(tmp_path, dem))
    assert str(e.value).startswith(f"{field}: {message}")


def test_one_dem_is_a_one_tuple_that_prints_as_the_file(tmp_path):
    p = write_geotiff(tmp_path / "a.tif", np.zeros((4, 4), np.float32), UTM19, T).resolve()
    m = load_mission(_yaml(tmp_path, "a.tif"))
    assert m.terrain.dem == (p,) and str(m.terrain.dem) == str(p)
    assert load_mission(_yaml(tmp_path, ["a.tif"])).terrain.dem == (p,)
    assert load_mission(_yaml(tmp_path, "a.t?f")).terrain.dem == (p,)


def test_validate_says_how_many_tiles_and_their_units(tmp_path):
    tiles = _cut(_whole(tmp_path), tmp_path / "tiles")
    with rasterio.open(tiles[3], "r+") as dst:
        dst.set_band_unit(1, "ft")
    r = CliRunner().invoke(app, ["validate", str(_yaml(tmp_path, "tiles/*.tif"))])
    assert r.exit_code == 0, r.output
    lines = r.stdout.splitlines()
    folder = (tmp_path / "tiles").resolve()
    assert any(
        line.startswith(
            f"  terrain: 4 DEM tiles: t00.tif, t01.tif, t10.tif and 1 more in {folder}, cell 15 m"
        )
        for line in lines
    ), lines
    assert "  heights: metre and foot (converted to metres), sea level 0 m" in lines
    shutil.rmtree(tmp_path / "tiles")
    r = CliRunner().invoke(app, ["validate", str(_yaml(tmp_path, "tiles/*.tif"))])
    assert r.exit_code == 1 and "terrain.dem: no file matches 'tiles/*.tif'" in r.stderr


@pytest.mark.parametrize("reproject", [False, True])
def test_overlapping_tiles_the_first_valid_value_wins(tmp_path, reproject):
    x, y = pixel_centres(T, SHAPE)
    h = f(x, y)
    p = h[:, :80].copy()
    p[50:56, 50:56] = -9999.0  # a hole inside the overlap
    q = h[:, 40:] + 100.0  # distinguishable where it wins
    first = write_geotiff(tmp_path / "p.tif", p, UTM19, T, nodata=-9999.0)
    t_q = T * T.translation(40, 0)
    second = write_geotiff(tmp_path / "q.tif", q, UTM19, t_q)
    crs = "EPSG:32618" if reproject else None
    cfg = {"cell_m": 15.0, "crs": crs}
    ter = load_terrain(TerrainConfig(dem=(first, second), **cfg))
    swapped = load_terrain(TerrainConfig(dem=(second, first), **cfg))
    at = to_crs(UTM19, ter.grid.crs, x, y)  # the pixel centres on the grid
    xmin, ymin, xmax, ymax = ter.grid.bounds
    on_grid = (at[0] > xmin + 15) & (at[0] < xmax - 15) & (at[1] > ymin + 15) & (at[1] < ymax - 15)
    overlap = np.zeros(SHAPE, bool)
    overlap[:, 45:75] = True  # away from the overlap's edges
    overlap &= on_grid
    assert overlap.sum() > 1500
    near_hole = np.zeros(SHAPE, bool)
    near_hole[47:59, 47:59] = True
    # copied: exact; reprojected onto zone 18 and read back at points (bilinear, exact CRS)
    tol = _resampling_bound((15.0, 15.0)) + _bilinear_bound((15.0, 15.0)) if reproject else 1e-6
    got = ter.height_at(*at)
    np.testing.assert_allclose(got[overlap & ~near_hole], h[overlap & ~near_hole], atol=tol)
    assert np.all(got[51:55, 51:55] > h[51:55, 51:55] + 100.0 - tol)  # filled from q
    np.testing.assert_allclose(swapped.height_at(*at)[overlap], h[overlap] + 100.0, atol=tol)


def test_a_reprojected_tiles_edge_never_beats_a_neighbours_pixels(tmp_path):
    # first: a 30 m tile at 500 m (resampled onto the 15 m lattice of the finest tile); second:
    # a 15 m tile at 1000 m (copied) overlapping it by 600 m, with the same rows
    t30 = from_origin(X0 - 300.0, Y0 + 900.0, 30.0, 30.0)
    coarse = write_geotiff(tmp_path / "c30.tif", np.full((60, 40), 500.0), UTM19, t30)
    t15 = from_origin(X0 - 900.0, Y0 + 900.0, 15.0, 15.0)
    fine = write_geotiff(tmp_path / "f15.tif", np.full((120, 80), 1000.0), UTM19, t15)
    ter = load_terrain(TerrainConfig(dem=(coarse, fine), cell_m=15.0, sea_level_m=None))
    assert ter.grid.cell == 15.0 and ter.grid.nx == 120 and ter.grid.ny == 120
    xx, yy = ter.grid.mesh()
    # the coarse tile's own bilinear surface spans its outermost pixel centres; beyond them,
    # within its outer half pixel, GDAL extrapolates: that rim only fills what no tile covers
    inside = (xx > X0 - 285.0) & (xx < X0 + 885.0) & (yy < Y0 + 885.0) & (yy > Y0 - 885.0)
    expected = np.where(inside | (xx > X0 + 300.0), 500.0, 1000.0)
    np.testing.assert_array_equal(ter.height, expected)
    assert ((xx > X0 - 300.0) & ~inside & (xx < X0 + 300.0)).sum() > 0  # the rim is there
    assert (ter.height[xx > X0 + 885.0] == 500.0).all()  # and fills the edge
