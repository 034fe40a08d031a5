"""The terrain's bounds per planning cell are the exact extremes of the DEM's own surface there.

Reference: the DEM's bilinear surface sampled densely over each cell's square, in the DEM's own
pixel coordinates (rasterio transforms + ``scipy.ndimage.map_coordinates``, no planner code). The
bounds must hold every sample (safety) and be no wider than the samples' spread plus what the
sampling step can miss (exactness: a bound over a 3 × 3 pixel window is caught on every slope).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rasterio.transform import from_origin

from fm2plan.inputs.dem import load_terrain
from fm2plan.mission.schema import TerrainConfig
from tests.rasters import write_geotiff

N_SAMPLE = 41  # samples a side of each cell's square


def _rugged(rng, rows, cols, px, cliff=True):
    """A rough surface: slopes of tens of percent, and a cliff of 150 m inside one pixel."""
    y, x = np.mgrid[0:rows, 0:cols] * px
    h = 400.0 * np.sin(x / 900.0 + rng.uniform(0, 6)) * np.cos(y / 1300.0) + 0.25 * x
    h += rng.normal(0.0, 12.0, size=h.shape)
    if cliff:
        h += 150.0 * (x + 0.6 * y > 0.5 * cols * px)
    return h + 1200.0


def _dense_extremes(path, ter, cells):
    import rasterio
    from rasterio.warp import transform as warp_points
    from scipy.ndimage import map_coordinates

    with rasterio.open(path) as src:
        dem = src.read(1).astype(float)
        tr, crs = src.transform, src.crs
    g = ter.grid
    out = []
    s = (np.arange(N_SAMPLE) / (N_SAMPLE - 1) - 0.5) * g.cell
    for i, j in cells:
        cx, cy = g.x0 + i * g.cell, g.y0 + j * g.cell
        X, Y = np.meshgrid(cx + s, cy + s)
        lon, lat = warp_points(g.crs, crs, X.ravel().tolist(), Y.ravel().tolist())
        col, row = ~tr * (np.asarray(lon), np.asarray(lat))
        v = map_coordinates(dem, [row - 0.5, col - 0.5], order=1, mode="nearest")
        out.append((v.min(), v.max()))
    return np.array(out)


@pytest.mark.parametrize(
    "case",
    [
        # (DEM crs, DEM pixel in metres, planning cell): SRTM-like 3" under 30 m cells, a fine UTM
        # DEM under coarser cells, a coarse UTM DEM under finer cells in another UTM zone
        ("EPSG:4326", 92.6, 30.0),
        ("EPSG:32633", 10.0, 30.0),
        ("EPSG:32632", 90.0, 25.0),
    ],
)
def test_bounds_are_the_surface_extremes_over_each_cell(tmp_path, case):
    crs, px, cell = case
    rng = np.random.default_rng(int(px * 10))
    rows = cols = int(math.ceil(9000.0 / px))
    h = _rugged(rng, rows, cols, px)
    if crs == "EPSG:4326":
        d = 3.0 / 3600.0
        t = from_origin(14.5, 46.5, d, d)
    else:
        t = from_origin(500_000.0, 5_150_000.0, px, px)
    path = write_geotiff(tmp_path / "dem.tif", h, crs, t)
    planning = "EPSG:32633"
    ter = load_terrain(TerrainConfig(dem=(path,), cell_m=cell, crs=planning))
    assert ter.height_lo is not None
    g = ter.grid
    cells = [(int(i), int(j)) for i, j in zip(rng.integers(1, g.nx - 1, 250), rng.integers(1, g.ny - 1, 250))]
    dense = _dense_extremes(path, ter, cells)
    lo = np.array([ter.height_lo[c] for c in cells])
    hi = np.array([ter.height_hi[c] for c in cells])
    # safety: every sample of the real surface within the bounds
    assert np.all(lo <= dense[:, 0] + 1e-6) and np.all(hi >= dense[:, 1] - 1e-6)
    # exactness: beyond the samples by no more than the surface can move within a sample step
    grad = np.abs(np.diff(h, axis=0)).max() / px + np.abs(np.diff(h, axis=1)).max() / px
    miss = grad * cell / (N_SAMPLE - 1)
    assert np.all(dense[:, 0] - lo <= miss) and np.all(hi - dense[:, 1] <= miss)
    # and the typical cell is as wide as its own relief, not a 3 × 3 pixel window's
    assert np.median(hi - lo) <= np.median(dense[:, 1] - dense[:, 0]) + 2.0 * miss


def test_bounds_on_a_slope_are_the_cell_relief(tmp_path):
    """A plane tilted 20 % on a 3" DEM: a 30 m cell spans 6 m (its own bilinear relief, the
    plane's rise over the cell's diagonal extent), not the ~55 m of a 270 m window."""
    d = 3.0 / 3600.0
    lat0 = 46.5
    rows = cols = 100
    t = from_origin(14.5, lat0, d, d)
    m_lon = 111_320.0 * math.cos(math.radians(lat0 - 50 * d)) * d
    h = 900.0 + 0.2 * m_lon * np.arange(cols)[None, :].repeat(rows, 0)
    path = write_geotiff(tmp_path / "dem.tif", h, "EPSG:4326", t)
    ter = load_terrain(TerrainConfig(dem=(path,), cell_m=30.0, crs="EPSG:32633"))
    w = (ter.height_hi - ter.height_lo)[5:-5, 5:-5]
    # the plane rises 0.2 m per metre east; a cell's square, slightly rotated by the grid
    # convergence, spans 30 m east plus its rotation's share
    assert np.all(w <= 0.2 * 30.0 * 1.05 + 1e-6) and np.all(w >= 0.2 * 30.0 * 0.95)
