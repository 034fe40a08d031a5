"""Small real GeoTIFFs for tests (no mocks): write arrays with rasterio, analytic surfaces.

``array_rowcol`` is in raster order: row 0 is the NORTHERN row (for a north-up transform),
column 0 the western column — the opposite of the planning grid's ``[ix, iy]`` order.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_geotiff(
    path, array_rowcol, crs, transform, nodata=None, dtype=None, compress: str | None = "deflate"
) -> Path:
    """Write a single-band GeoTIFF.

    Parameters
    ----------
    path : str or Path
    array_rowcol : ndarray, shape (rows, cols)
        Values in raster order (row 0 north for a north-up ``transform``).
    crs : str
        ``"EPSG:32619"``, ``"EPSG:4326"``, a PROJ string or WKT.
    transform : affine.Affine
        Pixel -> CRS transform (``rasterio.transform.from_origin(west, north, dx, dy)``).
    nodata : float, optional
    dtype : numpy dtype or str, optional
        Defaults to the array's dtype; integer types are rounded first.

    Returns
    -------
    Path
    """
    import rasterio

    arr = np.asarray(array_rowcol)
    if arr.ndim != 2:
        raise ValueError("array_rowcol must be 2-D (rows, cols)")
    dtype = np.dtype(dtype or arr.dtype)
    if np.issubdtype(dtype, np.integer) and not np.issubdtype(arr.dtype, np.integer):
        arr = np.rint(
            np.where(np.isnan(arr), 0, arr) if nodata is None else np.where(np.isnan(arr), nodata, arr)
        )
    profile = dict(
        driver="GTiff",
        width=arr.shape[1],
        height=arr.shape[0],
        count=1,
        dtype=dtype.name,
        crs=crs,
        transform=transform,
    )
    if nodata is not None:
        profile["nodata"] = nodata
    if compress:
        profile["compress"] = compress
    path = Path(path)
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(arr.astype(dtype), 1)
    return path


def pixel_centres(transform, shape):
    """CRS coordinates (x, y) of every pixel centre, each shape (rows, cols)."""
    rows, cols = shape
    c, r = np.meshgrid(np.arange(cols) + 0.5, np.arange(rows) + 0.5)
    t = transform
    x = t.a * c + t.b * r + t.c
    y = t.d * c + t.e * r + t.f
    return np.asarray(x, float), np.asarray(y, float)


def pixel_xy(transform, col, row):
    """CRS coordinates of fractional pixel positions (col, row); (0.5, 0.5) is the NW centre."""
    t = transform
    return (t.a * col + t.b * row + t.c, t.d * col + t.e * row + t.f)


def to_crs(src, dst, x, y):
    """Transform arrays of points between CRSs (rasterio.warp), keeping their shape."""
    from rasterio.warp import transform

    x = np.asarray(x, float)
    y = np.asarray(y, float)
    tx, ty = transform(src, dst, x.ravel().tolist(), y.ravel().tolist())
    return np.asarray(tx).reshape(x.shape), np.asarray(ty).reshape(y.shape)
