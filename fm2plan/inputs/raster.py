"""Rasters: the one place they are opened, and the CRS, window and reprojection helpers.

Every raster the mission names -- the DEM or its tiles (:mod:`fm2plan.inputs.dem`,
:mod:`fm2plan.inputs.tiles`), the probability raster (:mod:`fm2plan.inputs.probability`) -- is
opened by :func:`open_raster` and its band read by :func:`read_band`, so a reader finds every
``rasterio.open`` in this file. The helpers below locate a raster in another CRS (its outline,
footprint, pixel size), choose the metric planning CRS, take the window of a raster that covers
the mission area and reproject a raster onto the planning grid.

Raster arrays are ``(row, col)`` as read; arrays on the planning grid are ``[ix, iy]``
(:mod:`fm2plan.core.model`). rasterio is imported inside the functions: this module is
importable without it being loaded (the ``fm2plan --help`` path stays fast).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fm2plan.errors import InputError

__all__ = [
    "METRE_NAMES",
    "apply_affine",
    "area_window",
    "centre_lonlat",
    "check_crs",
    "checked_planning_crs",
    "crs_string",
    "extent_in_crs",
    "inner_bounds",
    "is_geographic",
    "open_raster",
    "outer_bounds",
    "outline_points",
    "pixel_bounds",
    "pixel_edges",
    "pixel_size_m",
    "planning_crs",
    "raster_paths",
    "read_band",
    "reproject_array",
    "same_crs",
    "utm_crs_for",
    "warp_to_grid",
]

#: Linear unit names of a CRS that mean metres (lower case).
METRE_NAMES = ("metre", "meter", "m", "metres", "meters")
_DENSIFY = 64  # points per edge when a raster footprint is transformed to another CRS


def open_raster(path: Path, what: str):
    """Open a raster for reading: the one ``rasterio.open`` of fm2plan.

    Parameters
    ----------
    path : Path
        Any raster GDAL opens (GeoTIFF, VRT, ...).
    what : str
        What the file is (``"DEM"``, ``"probability raster"``), named in errors.

    Returns
    -------
    rasterio.io.DatasetReader
        Open; use it as a context manager.

    Raises
    ------
    InputError
        The file is missing or GDAL cannot open it (the file is named).
    """
    import rasterio
    from rasterio.errors import RasterioIOError

    if not path.is_file():
        raise InputError(f"{what} not found", str(path))
    try:
        return rasterio.open(path)
    except (RasterioIOError, OSError) as e:
        raise InputError(f"cannot read {what}: {str(e).splitlines()[0]}", str(path)) from None


def read_band(path: Path, *, what: str, window_for=None):
    """Band 1 as float64 (row, col) with nodata as NaN, its transform, CRS and unit type.

    ``window_for(transform, (rows, cols), crs)`` may return a rasterio Window to read only part;
    the transform returned is then the window's. InputError when the file has no CRS or its band
    cannot be read.

    Returns
    -------
    arr : ndarray, shape (rows, cols), float64
    transform : affine.Affine
    crs : rasterio.crs.CRS
    unit : str or None
        The band's unit type (GDAL ``GetUnitType``), None when it has none.
    """
    from rasterio.errors import RasterioError

    with open_raster(path, what) as src:
        if src.crs is None:
            raise InputError(f"{what} has no CRS (georeference it, e.g. gdal_edit.py -a_srs)", str(path))
        window = None
        if window_for is not None:
            window = window_for(src.transform, (src.height, src.width), src.crs)
        try:
            band = src.read(1, masked=True, window=window)
        except (RasterioError, OSError) as e:
            raise InputError(f"cannot read {what}: {str(e).splitlines()[0]}", str(path)) from None
        arr = np.ma.filled(band.astype(np.float64), np.nan)
        transform = src.transform if window is None else src.window_transform(window)
        return arr, transform, src.crs, (src.units[0] if src.units else None)


def extent_lonlat(path: Path, what: str) -> tuple[float, float, float, float]:
    """A raster's extent in lon/lat ``(west, south, east, north)``, degrees, from its header only
    (its densified pixel-edge outline); a 0–360 geographic raster keeps its convention.

    Raises
    ------
    InputError
        The file cannot be opened or has no CRS.
    """
    path = Path(path)
    with open_raster(path, what) as src:
        if src.crs is None:
            raise InputError(f"{what} has no CRS (georeference it, e.g. gdal_edit.py -a_srs)", str(path))
        lon, lat = outline_points(src.transform, (src.height, src.width), src.crs, "EPSG:4326", centres=False)
        if src.crs.is_geographic and src.bounds.right > 180.0:
            lon = np.where(lon < 0.0, lon + 360.0, lon)
    ok = np.isfinite(lon) & np.isfinite(lat)
    if not ok.any():
        raise InputError(f"{what} cannot be located in lon/lat", str(path))
    return float(lon[ok].min()), float(lat[ok].min()), float(lon[ok].max()), float(lat[ok].max())


def lonlat_boxes_overlap(a, b) -> bool:
    """Whether two lon/lat boxes ``(west, south, east, north)`` share an area (either may use
    0–360 longitudes)."""
    if a[1] >= b[3] or a[3] <= b[1]:
        return False
    return any(a[0] + k < b[2] and a[2] + k > b[0] for k in (-360.0, 0.0, 360.0))


def lonlat_extent_text(box) -> str:
    """``lon W to E, lat S to N`` of a lon/lat box, five decimals (about a metre)."""
    return f"lon {box[0]:.5f} to {box[2]:.5f}, lat {box[1]:.5f} to {box[3]:.5f}"


def raster_paths(dem) -> tuple[Path, ...]:
    """``TerrainConfig.dem`` as a tuple of paths: None, one path, or a sequence of them."""
    import os

    if dem is None:
        return ()
    if isinstance(dem, (str, os.PathLike)):
        return (Path(dem),)
    return tuple(Path(p) for p in dem)


def area_window(area, area_crs, transform, shape, src_crs, where, *, required: bool = True):
    """The source window (whole pixels, padded by 3) that covers a metric box.

    Parameters
    ----------
    area : tuple of 4 float
        ``(xmin, ymin, xmax, ymax)`` in ``area_crs``.
    area_crs, src_crs : CRS
    transform, shape : the raster's affine transform and (rows, cols)
    where : str or Path
        Named in errors.
    required : bool
        True: InputError when the box misses the raster (or covers less than 2 × 2 pixels).
        False: None when the window is empty (a DEM tile away from the mission area).

    Returns
    -------
    rasterio.windows.Window or None
    """
    from rasterio.transform import from_bounds
    from rasterio.windows import Window

    rows, cols = shape
    x, y = outline_points(from_bounds(*area, 1, 1), (1, 1), area_crs, src_crs, centres=False)
    if src_crs.is_geographic and pixel_edges(transform, shape)[2] > 180.0:
        x = np.where(x < 0.0, x + 360.0, x)  # a 0-360 DEM
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        if not required:
            return None
        raise InputError("the mission area cannot be located on the DEM", str(where))
    inv = ~transform
    c, r = apply_affine(inv, x[ok], y[ok])
    c0 = max(0, int(math.floor(c.min())) - 3)
    c1 = min(cols, int(math.ceil(c.max())) + 3)
    r0 = max(0, int(math.floor(r.min())) - 3)
    r1 = min(rows, int(math.ceil(r.max())) + 3)
    if not required and (c1 <= c0 or r1 <= r0):
        return None
    if required and (c1 - c0 < 2 or r1 - r0 < 2):
        raise InputError("the mission area does not overlap the DEM", str(where))
    return Window(c0, r0, c1 - c0, r1 - r0)


def apply_affine(transform, col, row):
    """Pixel (col, row) -> CRS (x, y) for scalars or arrays (affine's ``*`` is deprecated).

    With the inverse transform (``~transform``) it maps CRS (x, y) to fractional (col, row).
    """
    col = np.asarray(col, float)
    row = np.asarray(row, float)
    return (
        transform.a * col + transform.b * row + transform.c,
        transform.d * col + transform.e * row + transform.f,
    )


def is_geographic(crs) -> bool:
    """Whether a CRS (string or CRS) is geographic (lon/lat); InputError if it is unknown."""
    from rasterio.crs import CRS

    try:
        return bool(CRS.from_user_input(crs).is_geographic)
    except Exception:  # noqa: BLE001 - rasterio raises several kinds for unknown CRS strings
        raise InputError(f"unknown CRS {crs!r}") from None


def same_crs(a, b) -> bool:
    """Whether two CRSs are equal, a compound CRS counting as its horizontal part."""
    from rasterio.crs import CRS

    a, b = CRS.from_user_input(a), CRS.from_user_input(b)
    return a == b or crs_string(a) == crs_string(b)  # compound vs its horizontal part


def crs_string(crs) -> str:
    """An authority string when the CRS has one (``EPSG:32619``), else WKT.

    For a compound CRS (horizontal + vertical) the horizontal part's EPSG code is used when it
    can be found: the planning frame is 2-D.
    """
    import re

    epsg = crs.to_epsg()
    if epsg:
        return f"EPSG:{epsg}"
    wkt = crs.to_wkt()
    cut = re.search(r"VERT(?:CRS|_CS)\[", wkt)
    if cut:
        codes = re.findall(r'(?:AUTHORITY|ID)\["EPSG",\s*"?(\d+)"?\]', wkt[: cut.start()])
        if codes:
            return f"EPSG:{codes[-1]}"
    return wkt


def utm_crs_for(lon: float, lat: float) -> str:
    """The UTM zone (WGS 84) that contains a point, as an EPSG string.

    Parameters
    ----------
    lon, lat : float, degrees
        Longitude (−180..180 or 0..360) and latitude.

    Returns
    -------
    str
        ``"EPSG:326zz"`` north of the equator, ``"EPSG:327zz"`` south of it (zz = zone 01..60).

    Notes
    -----
    Zones are the regular 6° bands ``zone = floor((lon + 180) / 6) + 1``; the Norway and Svalbard
    exceptions are not applied (any zone is a valid metric frame, these are merely less local).
    """
    lon = float(lon)
    lat = float(lat)
    if not (math.isfinite(lon) and math.isfinite(lat)):
        raise InputError(f"cannot choose a UTM zone for lon={lon}, lat={lat}")
    lon = (lon + 180.0) % 360.0 - 180.0
    zone = min(int(math.floor((lon + 180.0) / 6.0)) + 1, 60)
    return f"EPSG:{32600 + zone if lat >= 0.0 else 32700 + zone}"


def check_crs(value: str, where: str):
    """The rasterio CRS for a mission's CRS string; InputError naming ``where`` if unknown."""
    from rasterio.crs import CRS

    try:
        return CRS.from_user_input(value)
    except Exception:  # noqa: BLE001 - rasterio raises several kinds for unknown CRS strings
        raise InputError(f"unknown CRS {value!r}", where) from None


def planning_crs(override, src_crs, transform, shape, path: Path) -> str:
    """The metric planning CRS for one raster: ``override`` (``terrain.crs``) if given, else
    the raster's own CRS if it is projected in metres, else the UTM zone of its centre."""
    if override:
        return checked_planning_crs(override)
    if src_crs.is_projected:
        units = (src_crs.linear_units or "").lower()
        if units in METRE_NAMES:
            return crs_string(src_crs)
    lon, lat = centre_lonlat(transform, shape, src_crs)
    return utm_crs_for(lon, lat)


def checked_planning_crs(override: str) -> str:
    """``terrain.crs`` as given, once checked to be a CRS projected in metres (else InputError)."""
    c = check_crs(override, "terrain.crs")
    units = (c.linear_units or "").lower()
    if not c.is_projected or units not in METRE_NAMES:
        raise InputError(f"planning CRS must be projected in metres (got {override})", "terrain.crs")
    return override


def centre_lonlat(transform, shape, crs) -> tuple[float, float]:
    """(lon, lat) in degrees of a raster's centre (``shape`` is (rows, cols))."""
    from rasterio.warp import transform as _tx

    rows, cols = shape
    cx, cy = apply_affine(transform, cols / 2.0, rows / 2.0)
    if crs.is_geographic:
        return float(cx), float(cy)
    (lon,), (lat,) = _tx(crs, "EPSG:4326", [cx], [cy])
    return float(lon), float(lat)


def pixel_edges(transform, shape) -> tuple[float, float, float, float]:
    """``(xmin, ymin, xmax, ymax)`` of a raster's outer pixel edges, in its own CRS."""
    rows, cols = shape
    x0, y0 = apply_affine(transform, 0.0, 0.0)
    x1, y1 = apply_affine(transform, cols, rows)
    return min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1)


def outline_points(transform, shape, src_crs, dst_crs, *, centres: bool):
    """The raster outline (pixel edges or outermost pixel centres) transformed, densified."""
    from rasterio.warp import transform as _tx

    rows, cols = shape
    h = 0.5 if centres else 0.0
    t = np.linspace(0.0, 1.0, _DENSIFY)
    c0, c1 = h, cols - h
    r0, r1 = h, rows - h
    cs = np.concatenate([c0 + 0 * t, c1 + 0 * t, c0 + (c1 - c0) * t, c0 + (c1 - c0) * t])
    rs = np.concatenate([r0 + (r1 - r0) * t, r0 + (r1 - r0) * t, r0 + 0 * t, r1 + 0 * t])
    xs, ys = apply_affine(transform, cs, rs)
    x, y = _tx(src_crs, dst_crs, np.asarray(xs).tolist(), np.asarray(ys).tolist())
    return np.asarray(x, float), np.asarray(y, float)


def inner_bounds(transform, shape, src_crs, dst_crs):
    """Axis-aligned rectangle inside the footprint of the outermost pixel centres."""
    x, y = outline_points(transform, shape, src_crs, dst_crs, centres=True)
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise InputError(f"raster footprint cannot be transformed to {dst_crs}")
    n = _DENSIFY
    left, right, top_or_bottom_a, top_or_bottom_b = x[:n], x[n : 2 * n], y[2 * n : 3 * n], y[3 * n :]
    # rows r0 / r1: which is north depends on the sign of transform.e
    ya, yb = top_or_bottom_a, top_or_bottom_b
    if ya.mean() > yb.mean():
        top, bottom = ya, yb
    else:
        top, bottom = yb, ya
    if left.mean() > right.mean():
        left, right = right, left
    return float(left.max()), float(bottom.max()), float(right.min()), float(top.min())


def outer_bounds(transform, shape, src_crs, dst_crs):
    """Bounding box in ``dst_crs`` of a raster's pixel-edge outline (densified); an empty box
    ``(inf, inf, -inf, -inf)`` when no point of it can be transformed."""
    x, y = outline_points(transform, shape, src_crs, dst_crs, centres=False)
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        return (math.inf, math.inf, -math.inf, -math.inf)
    return float(x[ok].min()), float(y[ok].min()), float(x[ok].max()), float(y[ok].max())


def pixel_size_m(transform, shape, crs) -> float:
    """Geometric-mean pixel size in metres (at the raster centre for geographic rasters)."""
    px = math.hypot(transform.a, transform.d)
    py = math.hypot(transform.b, transform.e)
    if crs.is_geographic:
        _, lat = centre_lonlat(transform, shape, crs)
        return math.sqrt(px * 111320.0 * math.cos(math.radians(lat)) * py * 111320.0)
    return math.sqrt(px * py)


def extent_in_crs(extent_lonlat, dst_crs, margin_m: float):
    """A lon/lat box in ``dst_crs`` (densified edges), grown by ``margin_m`` on every side.

    Parameters
    ----------
    extent_lonlat : tuple of 4 float
        ``(lon_min, lat_min, lon_max, lat_max)``, degrees.
    dst_crs : str or CRS
        A metric CRS.
    margin_m : float, metres

    Returns
    -------
    tuple of 4 float
        ``(xmin, ymin, xmax, ymax)`` in ``dst_crs``.
    """
    lon_min, lat_min, lon_max, lat_max = (float(v) for v in extent_lonlat)
    if not (lon_max > lon_min and lat_max > lat_min):
        raise InputError(f"empty mission extent {tuple(extent_lonlat)}")
    from rasterio.transform import from_bounds

    # a 1-pixel "raster" over the box, to reuse the densified outline
    t = from_bounds(lon_min, lat_min, lon_max, lat_max, 1, 1)
    from rasterio.crs import CRS

    x, y = outline_points(t, (1, 1), CRS.from_epsg(4326), dst_crs, centres=False)
    return (
        float(x.min()) - margin_m,
        float(y.min()) - margin_m,
        float(x.max()) + margin_m,
        float(y.max()) + margin_m,
    )


def warp_to_grid(arr, transform, src_crs, grid, *, resampling: str, fill: float) -> np.ndarray:
    """Reproject a (row, col) array onto ``grid``; returns (nx, ny) float64, ``[ix, iy]``."""
    from rasterio.transform import from_origin

    xmin, _, _, ymax = grid.bounds
    dst = reproject_array(
        arr,
        transform,
        src_crs,
        from_origin(xmin, ymax, grid.cell, grid.cell),
        (grid.ny, grid.nx),
        grid.crs,
        resampling=resampling,
        fill=fill,
    )
    # dst row 0 is the northern row: flip rows so the second axis runs north, then transpose
    return np.ascontiguousarray(dst[::-1, :].T)


def reproject_array(
    arr, transform, src_crs, dst_transform, shape, dst_crs, *, resampling: str, fill: float
) -> np.ndarray:
    """Reproject a (row, col) array onto a raster lattice; NaN in ``arr`` is nodata.

    Returns (rows, cols) = ``shape``, float64, ``fill`` where nothing lands."""
    from rasterio.enums import Resampling
    from rasterio.warp import reproject

    dst = np.full(shape, fill, dtype=np.float64)
    reproject(
        source=np.ascontiguousarray(arr, dtype=np.float64),
        destination=dst,
        src_transform=transform,
        src_crs=src_crs,
        dst_transform=dst_transform,
        dst_crs=dst_crs,
        src_nodata=np.nan,
        dst_nodata=fill if np.isnan(fill) else None,
        resampling=getattr(Resampling, resampling),
    )
    return dst


def pixel_bounds(arr) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest pixel within one pixel (3 × 3) of each pixel; NaN where all are nodata.

    The DEM's bilinear surface at a point is a mix of the four pixels around it, all within one
    pixel of the point, so these bound it over each pixel's square. Nodata pixels are left out.
    """
    from scipy.ndimage import maximum_filter, minimum_filter

    bad = np.isnan(arr)
    hi = maximum_filter(np.where(bad, -np.inf, arr), size=3, mode="nearest")
    lo = minimum_filter(np.where(bad, np.inf, arr), size=3, mode="nearest")
    return np.where(np.isfinite(lo), lo, np.nan), np.where(np.isfinite(hi), hi, np.nan)
