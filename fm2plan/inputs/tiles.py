"""DEM tiles: the tiles that intersect the mission area, mosaicked on read.

A DEM given as a list of tiles (SRTM or Copernicus 1° tiles, a DEM cut into pieces, tiles in
several CRSs or resolutions) is read only where it meets the mission area:
:func:`read_tiles` reads every tile's header, skips the tiles away from the area and mosaics
the others onto the first one's pixel lattice, so that the mosaic stands for one DEM in
:func:`fm2plan.inputs.dem.load_terrain`. :class:`DemWindow` is what either reader returns.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fm2plan.errors import InputError
from fm2plan.inputs.raster import (
    METRE_NAMES,
    apply_affine,
    area_window,
    checked_planning_crs,
    crs_string,
    extent_in_crs,
    open_raster,
    outer_bounds,
    pixel_bounds,
    pixel_edges,
    read_band,
    reproject_array,
    same_crs,
    utm_crs_for,
)
from fm2plan.inputs.units import in_metres

__all__ = ["MAX_MOSAIC_PIXELS", "DemWindow", "read_tiles"]

log = logging.getLogger(__name__)

#: Largest mosaic of DEM tiles (pixels at the finest tile resolution, 0.8 GB of float64).
MAX_MOSAIC_PIXELS = 100_000_000


@dataclass(frozen=True)
class DemWindow:
    """A DEM read around the mission area: one file's window, or a mosaic of tiles.

    ``arr`` is (rows, cols) float64 in metres with NaN for nodata, georeferenced by
    ``transform`` / ``crs``; ``lo_src`` / ``hi_src`` (same shape) bound the tiles' own surfaces
    per pixel when a tile was reprojected (``resampled``), else None (:func:`pixel_bounds`).
    """

    arr: np.ndarray
    transform: object
    crs: object
    plan_crs: str
    area: tuple[float, float, float, float] | None
    unit: str
    tiles: tuple[Path, ...]
    where: str  # for errors: the file, or the tiles read
    name: str  # for logs
    resampled: bool = False
    lo_src: np.ndarray | None = None
    hi_src: np.ndarray | None = None


@dataclass(frozen=True)
class _Tile:
    """A DEM tile's header: its footprint, without its pixels."""

    path: Path
    crs: object
    transform: object
    shape: tuple[int, int]


def read_tiles(paths: tuple[Path, ...], *, crs: str | None, extent_lonlat, margin_m: float) -> DemWindow:
    """Read the DEM tiles that intersect the mission area, mosaicked when more than one does.

    Parameters
    ----------
    paths : tuple of Path
        The tiles, in mission order (two or more).
    crs : str or None
        ``terrain.crs``, the planning CRS override; None: the first tile's CRS if it is projected
        in metres, else the UTM zone of the centre of all the tiles.
    extent_lonlat : tuple of 4 float or None
        ``(lon_min, lat_min, lon_max, lat_max)`` of the mission area, degrees; None: every tile
        is read.
    margin_m : float
        Margin around the mission area, metres (``terrain.margin_m``).

    Returns
    -------
    DemWindow
        One tile's window when only one intersects the area, else the mosaic (:func:`_mosaic`).

    Raises
    ------
    InputError
        No tile intersects the area, a tile is unreadable or has no CRS, or the mosaic would be
        larger than :data:`MAX_MOSAIC_PIXELS`.
    """
    tiles = [_tile_header(p) for p in paths]
    plan_crs = checked_planning_crs(crs) if crs else _tiles_planning_crs(tiles)
    area = None if extent_lonlat is None else extent_in_crs(extent_lonlat, plan_crs, margin_m)
    hits = []
    for t in tiles:
        w = (
            None
            if area is None
            else area_window(area, plan_crs, t.transform, t.shape, t.crs, t.path, required=False)
        )
        if area is None or w is not None:
            hits.append((t, w))
    if not hits:
        raise InputError("the mission area does not overlap any DEM tile", _tiles_label(paths))
    log.info("DEM: %d of %d tiles intersect the mission area", len(hits), len(tiles))
    if len(hits) == 1:
        t, w = hits[0]
        arr, transform, src_crs, band_unit = read_band(t.path, what="DEM", window_for=lambda *_: w)
        arr, unit = in_metres(arr, band_unit, src_crs, t.path)
        return DemWindow(
            arr=arr,
            transform=transform,
            crs=src_crs,
            plan_crs=plan_crs,
            area=area,
            unit=unit,
            tiles=(t.path,),
            where=str(t.path),
            name=t.path.name,
        )
    return _mosaic([t for t, _ in hits], plan_crs, area)


def _tile_header(path: Path) -> _Tile:
    with open_raster(path, "DEM") as src:
        if src.crs is None:
            raise InputError("DEM has no CRS (georeference it, e.g. gdal_edit.py -a_srs)", str(path))
        return _Tile(path=path, crs=src.crs, transform=src.transform, shape=(src.height, src.width))


def _tiles_label(paths) -> str:
    """``"4 DEM tiles: a.tif, b.tif, c.tif and 1 more in /data/dem"`` (for errors)."""
    names = ", ".join(p.name for p in paths[:3])
    if len(paths) > 3:
        names += f" and {len(paths) - 3} more"
    folder = f" in {paths[0].parent}" if len({p.parent for p in paths}) == 1 else ""
    return f"{len(paths)} DEM tiles: {names}{folder}"


def _tiles_planning_crs(tiles: list[_Tile]) -> str:
    """As :func:`fm2plan.inputs.raster.planning_crs` for one DEM: the first tile's CRS if
    metric, else the UTM zone of the centre of every tile's footprint (the whole DEM, not only
    the tiles read)."""
    first = tiles[0]
    if first.crs.is_projected and (first.crs.linear_units or "").lower() in METRE_NAMES:
        return crs_string(first.crs)
    boxes = np.array([_footprint_in(t, first.crs) for t in tiles])
    ok = np.isfinite(boxes).all(axis=1)
    if not ok.any():
        raise InputError("DEM tiles cannot be located", _tiles_label([t.path for t in tiles]))
    b = boxes[ok]
    cx = 0.5 * (b[:, 0].min() + b[:, 2].max())
    cy = 0.5 * (b[:, 1].min() + b[:, 3].max())
    lon, lat = cx, cy
    if not first.crs.is_geographic:
        from rasterio.warp import transform as _tx

        (lon,), (lat,) = _tx(first.crs, "EPSG:4326", [cx], [cy])
    return utm_crs_for(lon, lat)


def _footprint_in(t: _Tile, crs) -> tuple[float, float, float, float]:
    """A tile's pixel-edge bounding box in ``crs`` (exact in its own CRS, else densified)."""
    if same_crs(t.crs, crs) and t.transform.b == 0 and t.transform.d == 0:
        return pixel_edges(t.transform, t.shape)
    return outer_bounds(t.transform, t.shape, t.crs, crs)


def _resolution_in(t: _Tile, crs) -> tuple[float, float]:
    """A tile's pixel size (x, y) in the units of ``crs``, at the tile's centre.

    In another CRS: the extents in ``crs`` of one pixel step along the tile's columns and rows
    (so a 15 m UTM pixel is about 0.00019° of longitude by 0.00014° of latitude at 44° N).
    """
    if same_crs(t.crs, crs) and t.transform.b == 0 and t.transform.d == 0:
        return abs(t.transform.a), abs(t.transform.e)
    from rasterio.warp import transform as _tx

    rows, cols = t.shape
    c, r = 0.5 * cols, 0.5 * rows
    cs = np.array([c - 0.5, c + 0.5, c, c])
    rs = np.array([r, r, r - 0.5, r + 0.5])
    xs, ys = apply_affine(t.transform, cs, rs)
    x, y = _tx(t.crs, crs, xs.tolist(), ys.tolist())
    x, y = np.asarray(x, float), np.asarray(y, float)
    if crs.is_geographic:  # a pixel across the antimeridian
        x = np.where(x - x[0] > 180.0, x - 360.0, np.where(x - x[0] < -180.0, x + 360.0, x))
    res = (max(abs(x[1] - x[0]), abs(x[3] - x[2])), max(abs(y[1] - y[0]), abs(y[3] - y[2])))
    if not (np.isfinite(res).all() and min(res) > 0):
        raise InputError(f"DEM tile cannot be located in {crs_string(crs)}", str(t.path))
    return res


def _mosaic(tiles: list[_Tile], plan_crs: str, area) -> DemWindow:
    """Mosaic DEM tiles over the mission area's window onto the first tile's pixel lattice.

    Parameters
    ----------
    tiles : list of _Tile
        The tiles that intersect the area (at least two), in mission order.
    plan_crs : str
        The planning CRS ``area`` is in.
    area : tuple of 4 float or None
        ``(xmin, ymin, xmax, ymax)`` in ``plan_crs``, metres; None: all of the tiles.

    Returns
    -------
    DemWindow
        The mosaic in metres, NaN where no tile has a valid value.

    Notes
    -----
    1. Lattice: the first tile's CRS and pixel origin, at the finest resolution of the tiles
       (per axis; a tile in another CRS counts with its pixel's extent in the first one's,
       :func:`_resolution_in`), so no tile is downsampled.
       A virtual raster on it spans every tile's footprint; the area's window on it is taken
       exactly as :func:`area_window` takes one file's, so tiles cut from one DEM give that DEM's
       own window, pixel for pixel.
    2. A tile on the lattice (same CRS, north-up, same pixel size, whole-pixel offset) has its
       overlap with the window read and copied. Any other tile has its window of the mosaic
       read and reprojected with bilinear resampling (``rasterio.warp.reproject``); pixels
       whose bilinear support touches its nodata are nodata (as for one DEM), and the outer
       half pixel (support only on one side: GDAL extrapolates there) is kept apart as "rim".
    3. In mission order, each tile fills the mosaic pixels still without a value (the first
       valid value wins), then the rims fill what is left: a neighbour's real pixels always
       beat a reprojected tile's extrapolated edge, and abutting tiles leave no gap.
    4. Bounds: a reprojected tile's own pixels are bounded 3 × 3 (:func:`pixel_bounds`)
       before ``min`` / ``max`` resampling onto the lattice, so ``lo_src`` / ``hi_src`` bound
       its own bilinear surface, not only the resampled one; copied pixels are bounded as
       those of one DEM.
    """
    from rasterio.transform import Affine
    from rasterio.windows import Window

    ref = tiles[0]
    ref_crs = ref.crs
    res = np.array([_resolution_in(t, ref_crs) for t in tiles])
    rx, ry = float(res[:, 0].min()), float(res[:, 1].min())
    rt = ref.transform
    if rt.b == 0 and rt.d == 0 and rt.a > 0 and rt.e < 0:
        ox, oy = rt.c, rt.f
    else:
        ox, _, _, oy = _footprint_in(ref, ref_crs)
    boxes = np.array([_footprint_in(t, ref_crs) for t in tiles])
    boxes = boxes[np.isfinite(boxes).all(axis=1)]
    c0 = math.floor((boxes[:, 0].min() - ox) / rx + 1e-6)
    c1 = math.ceil((boxes[:, 2].max() - ox) / rx - 1e-6)
    r0 = math.floor((oy - boxes[:, 3].max()) / ry + 1e-6)
    r1 = math.ceil((oy - boxes[:, 1].min()) / ry - 1e-6)
    vt = Affine(rx, 0.0, ox + c0 * rx, 0.0, -ry, oy - r0 * ry)
    vshape = (r1 - r0, c1 - c0)
    label = _tiles_label([t.path for t in tiles])
    if area is None:
        mt, shape = vt, vshape
    else:
        w = area_window(area, plan_crs, vt, vshape, ref_crs, label)
        mt = vt * Affine.translation(w.col_off, w.row_off)
        shape = (int(w.height), int(w.width))
    if shape[0] * shape[1] > MAX_MOSAIC_PIXELS:
        raise InputError(
            f"the DEM tiles around the mission area make a mosaic of "
            f"{shape[1]}x{shape[0]} pixels at the finest tile resolution (more than "
            f"{MAX_MOSAIC_PIXELS:,}); resample the finest tiles or lower "
            f"terrain.margin_m",
            label,
        )
    mosaic = np.full(shape, np.nan)
    lo_m = hi_m = rim = rim_lo = rim_hi = None
    read, units = [], []
    for t in tiles:
        off = _lattice_offset(t, ref_crs, mt, rx, ry)
        if off is not None:
            dr, dc = off
            a0, a1 = max(0, dr), min(shape[0], dr + t.shape[0])
            b0, b1 = max(0, dc), min(shape[1], dc + t.shape[1])
            if a1 <= a0 or b1 <= b0:
                continue
            win = Window(b0 - dc, a0 - dr, b1 - b0, a1 - a0)
            arr, _, crs, band_unit = read_band(t.path, what="DEM", window_for=lambda *_, w=win: w)
            arr, unit = in_metres(arr, band_unit, crs, t.path)
            dst = mosaic[a0:a1, b0:b1]
            take = np.isnan(dst) & ~np.isnan(arr)
            dst[take] = arr[take]
        else:
            win = area_window(
                pixel_edges(mt, shape), ref_crs, t.transform, t.shape, t.crs, t.path, required=False
            )
            if win is None:
                continue
            arr, tt, crs, band_unit = read_band(t.path, what="DEM", window_for=lambda *_, w=win: w)
            arr, unit = in_metres(arr, band_unit, crs, t.path)
            vals, inner, lo_t, hi_t = _onto_lattice(arr, tt, crs, mt, shape, ref_crs)
            if lo_m is None:
                lo_m, hi_m, rim, rim_lo, rim_hi = (np.full(shape, np.nan) for _ in range(5))
            take = np.isnan(mosaic) & inner
            mosaic[take], lo_m[take], hi_m[take] = vals[take], lo_t[take], hi_t[take]
            edge = np.isnan(rim) & ~inner & ~np.isnan(vals)
            rim[edge], rim_lo[edge], rim_hi[edge] = vals[edge], lo_t[edge], hi_t[edge]
        read.append(t.path)
        units.append(unit)
    if not read:
        raise InputError("the mission area does not overlap any DEM tile", label)
    resampled = lo_m is not None
    lo_src = hi_src = None
    if resampled:
        gap = np.isnan(mosaic) & ~np.isnan(rim)
        mosaic[gap], lo_m[gap], hi_m[gap] = rim[gap], rim_lo[gap], rim_hi[gap]
        lo_src, hi_src = pixel_bounds(mosaic)
        lo_src, hi_src = np.fmin(lo_src, lo_m), np.fmax(hi_src, hi_m)
    read = tuple(read)
    log.info(
        "DEM: %d tiles read and mosaicked (%s), %dx%d pixels",
        len(read),
        ", ".join(p.name for p in read),
        shape[1],
        shape[0],
    )
    return DemWindow(
        arr=mosaic,
        transform=mt,
        crs=ref_crs,
        plan_crs=plan_crs,
        area=area,
        unit=" and ".join(dict.fromkeys(units)),
        tiles=read,
        where=_tiles_label(read),
        name=f"{len(read)} DEM tiles",
        resampled=resampled,
        lo_src=lo_src,
        hi_src=hi_src,
    )


def _lattice_offset(t: _Tile, crs, mt, rx: float, ry: float) -> tuple[int, int] | None:
    """(row, col) of a tile's first pixel on the mosaic lattice, or None if it is off it."""
    tr = t.transform
    if tr.b != 0 or tr.d != 0 or not same_crs(t.crs, crs):
        return None
    if not (math.isclose(tr.a, rx, rel_tol=1e-9) and math.isclose(-tr.e, ry, rel_tol=1e-9)):
        return None
    dc = (tr.c - mt.c) / rx
    dr = (mt.f - tr.f) / ry
    if abs(dc - round(dc)) > 1e-6 or abs(dr - round(dr)) > 1e-6:
        return None
    return round(dr), round(dc)


def _onto_lattice(arr, transform, crs, dst_transform, shape, dst_crs):
    """Reproject a tile's window onto the mosaic lattice (bilinear), with its rim and bounds.

    Returns
    -------
    vals : ndarray, ``shape``, float64
        NaN outside the tile and where the bilinear support touches nodata.
    inner : ndarray, ``shape``, bool
        Pixels whose bilinear support lies wholly on valid tile pixels (not the rim).
    lo, hi : ndarray, ``shape``, float64
        ``min`` / ``max`` resampling of the tile's 3 × 3 pixel bounds.
    """
    from rasterio.transform import Affine

    def onto(a, resampling, fill):
        return reproject_array(
            a, transform, crs, dst_transform, shape, dst_crs, resampling=resampling, fill=fill
        )

    bad = np.isnan(arr)
    vals = onto(arr, "bilinear", np.nan)
    ok = (~bad).astype(np.float64)
    if bad.any():
        vals[~(onto(ok, "bilinear", 0.0) >= 0.999)] = np.nan
    # a ring of invalid pixels around the window: support on it means the rim
    ring = np.pad(ok, 1, constant_values=0.0)
    inner = (
        reproject_array(
            ring,
            transform * Affine.translation(-1, -1),
            crs,
            dst_transform,
            shape,
            dst_crs,
            resampling="bilinear",
            fill=0.0,
        )
        >= 0.999
    )
    inner &= ~np.isnan(vals)
    lo_t, hi_t = pixel_bounds(arr)
    return vals, inner, onto(lo_t, "min", np.nan), onto(hi_t, "max", np.nan)
