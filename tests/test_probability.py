"""Probability inputs: rasters of any CRS and scale onto the planning grid, samples, extents.

References are analytic: a Gaussian defined in UTM 19N metres is sampled on rasters in other
CRSs and scales; its centroid and second moments must survive the reprojection.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rasterio.transform import from_origin

from fm2plan.core.model import Grid
from fm2plan.core.terrain import Terrain
from fm2plan.errors import InputError
from fm2plan.inputs.probability import probability_extent_lonlat, read_probability_raster, read_samples
from fm2plan.mission import GaussianSpec, ProbabilityConfig
from tests.conftest import UTM19, X0, Y0
from tests.rasters import pixel_centres, to_crs

# --- probability rasters -----------------------------------------------------------------------


def _utm_grid(cell=30.0, n=(200, 160)) -> Grid:
    return Grid(crs=UTM19, x0=X0 - 3000.0 + cell / 2, y0=Y0 - 2400.0 + cell / 2, cell=cell, nx=n[0], ny=n[1])


def _gaussian_poc_lonlat(
    write_tif, mu, sig, name="poc.tif", scale=255, res=0.0004, dtype="uint8", lon360=False
):
    """A Gaussian defined in UTM metres, sampled on an EPSG:4326 raster as mass per pixel."""
    lon0, lat0 = to_crs(UTM19, "EPSG:4326", [X0], [Y0])
    shift = 360.0 if lon360 else 0.0
    t = from_origin(float(lon0[0]) - 0.05 + shift, float(lat0[0]) + 0.035, res, res)
    rows, cols = int(0.07 / res), int(0.1 / res)
    lon, lat = pixel_centres(t, (rows, cols))
    x, y = to_crs("EPSG:4326", UTM19, lon - shift, lat)
    dens = np.exp(-0.5 * (((x - mu[0]) / sig[0]) ** 2 + ((y - mu[1]) / sig[1]) ** 2))
    v = dens * np.cos(np.radians(lat))
    v = scale * v / v.max()
    return write_tif(name, v, "EPSG:4326", t, dtype=dtype), t


@pytest.mark.parametrize("lon360", [False, True])
def test_probability_raster_reprojection_keeps_the_centroid(write_tif, lon360):
    mu = (X0 + 400.0, Y0 - 250.0)
    sig = (500.0, 300.0)
    path, _ = _gaussian_poc_lonlat(write_tif, mu, sig, dtype="float32", lon360=lon360)
    g = _utm_grid()
    p = read_probability_raster(path, g)
    assert p.shape == g.shape and p.dtype == np.float64
    assert p.min() >= 0.0 and p.sum() == pytest.approx(1.0)
    xx, yy = g.mesh()
    cx, cy = (p * xx).sum(), (p * yy).sum()
    assert abs(cx - mu[0]) < 0.1 * g.cell and abs(cy - mu[1]) < 0.1 * g.cell
    # second moments too: the grid holds the same ellipse
    assert math.sqrt((p * (xx - cx) ** 2).sum()) == pytest.approx(sig[0], rel=0.02)
    assert math.sqrt((p * (yy - cy) ** 2).sum()) == pytest.approx(sig[1], rel=0.02)


def test_probability_raster_scale_is_irrelevant_and_downsampling_averages(write_tif):
    mu, sig = (X0 - 800.0, Y0 + 500.0), (400.0, 400.0)
    p8, _ = _gaussian_poc_lonlat(write_tif, mu, sig, name="u8.tif", scale=250, dtype="uint8")
    pf, _ = _gaussian_poc_lonlat(write_tif, mu, sig, name="pct.tif", scale=37.5, dtype="float32")
    coarse = _utm_grid(cell=150.0, n=(40, 32))  # pixels ~32-44 m -> 'average' path
    a = read_probability_raster(p8, coarse)
    b = read_probability_raster(pf, coarse)
    assert np.abs(a - b).sum() < 0.02  # uint8 quantisation only
    xx, yy = coarse.mesh()
    assert abs((b * xx).sum() - mu[0]) < 0.1 * coarse.cell
    assert abs((b * yy).sum() - mu[1]) < 0.1 * coarse.cell


def test_probability_raster_nodata_is_zero_and_negatives_are_an_error(write_tif):
    t = from_origin(X0 - 3000.0, Y0 + 2400.0, 60.0, 60.0)
    x, y = pixel_centres(t, (80, 100))
    base = np.exp(-0.5 * (((x - X0) / 600) ** 2 + ((y - Y0) / 600) ** 2)).astype(np.float32)
    dirty = base.copy()
    dirty[:10, :] = np.nan  # NaN in the north
    dirty[-10:, -10:] = -1.0  # declared nodata (negative) in the south-east
    g = _utm_grid()
    clean = read_probability_raster(
        write_tif(
            "clean.tif",
            base
            * (np.arange(80)[:, None] >= 10)
            * ~((np.arange(80)[:, None] >= 70) & (np.arange(100)[None, :] >= 90)),
            UTM19,
            t,
        ),
        g,
    )
    got = read_probability_raster(write_tif("dirty.tif", dirty, UTM19, t, nodata=-1.0), g)
    np.testing.assert_allclose(got, clean, atol=1e-12)
    # a negative value that is not nodata is refused, not clipped
    bad = base.copy()
    bad[40, 50] = -0.3
    path = write_tif("negative.tif", bad, UTM19, t, nodata=-1.0)
    with pytest.raises(InputError, match=r"negative values \(min -0\.3\) \(.*negative\.tif\)"):
        read_probability_raster(path, g)


def test_probability_raster_errors(write_tif, tmp_path):
    g = _utm_grid()
    t = from_origin(0.0, 10.0, 0.01, 0.01)  # off Africa, far from the grid
    with pytest.raises(InputError, match="does not overlap"):
        read_probability_raster(write_tif("far.tif", np.ones((20, 20), np.float32), "EPSG:4326", t), g)
    t = from_origin(X0 - 3000.0, Y0 + 2400.0, 60.0, 60.0)
    with pytest.raises(InputError, match="no positive"):
        read_probability_raster(write_tif("zero.tif", np.zeros((20, 20), np.float32), UTM19, t), g)
    with pytest.raises(InputError, match="missing.tif"):
        read_probability_raster(tmp_path / "missing.tif", g)


# --- samples -----------------------------------------------------------------------------------


def _flat_terrain() -> Terrain:
    return Terrain.from_array(np.zeros((100, 100)), _utm_grid(cell=60.0, n=(100, 100)))


def test_samples_lonlat_and_xy(tmp_path):
    ter = _flat_terrain()
    rng = np.random.default_rng(3)
    x = X0 + rng.normal(0, 500, 50)
    y = Y0 + rng.normal(0, 300, 50)
    lon, lat = to_crs(UTM19, "EPSG:4326", x, y)
    f = tmp_path / "ll.csv"
    f.write_text(
        "# drift particles\nid,lon,lat,weight\n"
        + "".join(f"{i},{a:.9f},{b:.9f},{i + 1}\n" for i, (a, b) in enumerate(zip(lon, lat)))
    )
    xy, w = read_samples(f, "EPSG:4326", ter, return_weights=True)
    np.testing.assert_allclose(xy, np.column_stack([x, y]), atol=0.01)
    np.testing.assert_array_equal(w, np.arange(1, 51))
    # 0-360 longitudes
    f360 = tmp_path / "ll360.csv"
    f360.write_text("lon,lat\n" + "".join(f"{a + 360:.9f},{b:.9f}\n" for a, b in zip(lon, lat)))
    np.testing.assert_allclose(read_samples(f360, "EPSG:4326", ter), xy, atol=0.01)
    # x,y in another metric CRS (zone 18)
    x18, y18 = to_crs(UTM19, "EPSG:32618", x, y)
    fxy = tmp_path / "xy.csv"
    fxy.write_text("x,y\n" + "".join(f"{a:.4f},{b:.4f}\n" for a, b in zip(x18, y18)))
    np.testing.assert_allclose(read_samples(fxy, "EPSG:32618", ter), xy, atol=0.01)


@pytest.mark.parametrize(
    "text, match",
    [
        ("lon,lat\n-71.3,44.2\n-71.3,oops\n", "line 3"),
        ("lon,lat\n-71.3\n", "line 2"),
        ("lon,lat\n-71.3,95\n", "line 2: lon/lat out of range"),
        ("a,b\n1,2\n", "line 1: header"),
        ("lon,lat,weight\n-71.3,44.2,0\n", "weight must be > 0"),
        ("lon,lat\n", "no rows"),
    ],
)
def test_bad_samples_name_file_and_line(tmp_path, text, match):
    f = tmp_path / "s.csv"
    f.write_text(text)
    with pytest.raises(InputError, match=match) as e:
        read_samples(f, "EPSG:4326", _flat_terrain())
    assert "s.csv" in str(e.value)


# --- extents -----------------------------------------------------------------------------------


def test_probability_extent_of_gaussians_samples_and_raster(tmp_path, write_tif):
    g = GaussianSpec(mean=(92.0, -35.0), sigma_m=(10000.0, 5000.0), angle_deg=0.0)
    ext = probability_extent_lonlat(ProbabilityConfig(gaussians=(g,)))
    dlon = 4 * 10000.0 / (111320.0 * math.cos(math.radians(35.0)))
    dlat = 4 * 5000.0 / 111320.0
    assert ext == pytest.approx((92 - dlon, -35 - dlat, 92 + dlon, -35 + dlat))
    # rotated by 90 degrees, the box swaps
    g90 = GaussianSpec(mean=(92.0, -35.0), sigma_m=(10000.0, 5000.0), angle_deg=90.0)
    e90 = probability_extent_lonlat(ProbabilityConfig(gaussians=(g90,)))
    assert (e90[3] - e90[1]) == pytest.approx(2 * 4 * 10000.0 / 111320.0)

    f = tmp_path / "s.csv"
    f.write_text("lon,lat\n90.5,-36\n91.25,-34.5\n90.75,-35\n")
    assert probability_extent_lonlat(ProbabilityConfig(samples=f)) == (90.5, -36, 91.25, -34.5)

    t = from_origin(-71.4, 44.3, 0.001, 0.001)
    r = write_tif("r.tif", np.ones((50, 100), np.float32), "EPSG:4326", t)
    assert probability_extent_lonlat(ProbabilityConfig(raster=r)) == pytest.approx(
        (-71.4, 44.25, -71.3, 44.3)
    )
