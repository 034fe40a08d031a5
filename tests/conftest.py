"""Shared fixtures: small GeoTIFFs built in ``tmp_path`` (see ``tests/rasters.py``)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.rasters import pixel_centres, to_crs, write_geotiff

# a plane h = A + B*(x - X0) + C*(y - Y0) in UTM 19N metres, around Mount Washington
UTM19 = "EPSG:32619"
X0, Y0 = 316_000.0, 4_904_000.0
PLANE = (1000.0, 0.05, -0.03)  # A m, B m/m (rises east), C m/m (falls north)


def plane(x, y, a=PLANE):
    """The reference plane at UTM 19N points, metres."""
    return a[0] + a[1] * (np.asarray(x) - X0) + a[2] * (np.asarray(y) - Y0)


@pytest.fixture
def plane_dem_utm(tmp_path):
    """Float32 UTM 19N DEM of :func:`plane`, 80x60 pixels of 15 m; returns (path, transform)."""
    from rasterio.transform import from_origin

    t = from_origin(X0 - 600.0, Y0 + 450.0, 15.0, 15.0)
    x, y = pixel_centres(t, (60, 80))
    path = write_geotiff(tmp_path / "plane_utm.tif", plane(x, y).astype(np.float32), UTM19, t)
    return path, t


@pytest.fixture
def plane_dem_lonlat(tmp_path):
    """Factory: float32 EPSG:4326 DEM of :func:`plane` (evaluated at the UTM image of each
    pixel centre), 0.0002° pixels; ``lon360=True`` writes 0–360 longitudes."""
    from rasterio.transform import from_origin

    def make(lon360: bool = False, name: str = "plane_ll.tif"):
        lon0, lat0 = to_crs(UTM19, "EPSG:4326", [X0], [Y0])
        west = float(lon0[0]) - 0.006
        north = float(lat0[0]) + 0.004
        t = from_origin(west + (360.0 if lon360 else 0.0), north, 0.0002, 0.0002)
        lon, lat = pixel_centres(t, (40, 60))
        x, y = to_crs("EPSG:4326", UTM19, lon - (360.0 if lon360 else 0.0), lat)
        return write_geotiff(tmp_path / name, plane(x, y).astype(np.float32), "EPSG:4326", t), t

    return make


@pytest.fixture
def write_tif(tmp_path):
    """Factory ``write_tif(name, array_rowcol, crs, transform, nodata=None, dtype=None)``."""

    def make(name, array_rowcol, crs, transform, nodata=None, dtype=None):
        return write_geotiff(tmp_path / name, array_rowcol, crs, transform, nodata=nodata, dtype=dtype)

    return make
