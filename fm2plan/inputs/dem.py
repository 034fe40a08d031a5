"""The DEM on the planning grid: :func:`load_terrain` reads the mission's terrain.

A DEM in any CRS -- one file, a VRT, or a list of tiles mosaicked around the mission area
(:mod:`fm2plan.inputs.tiles`) -- is reprojected once onto the metric planning grid, its heights
converted to metres (:mod:`fm2plan.inputs.units`), its nodata holes filled and raised to the sea
surface; a flat surface (the open sea) is made on a grid around the mission area. The result is a
:class:`fm2plan.core.terrain.Terrain`. Rasters are opened through :mod:`fm2plan.inputs.raster`.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np

from fm2plan.core.model import Grid
from fm2plan.core.terrain import Terrain, sea_surface
from fm2plan.errors import InputError
from fm2plan.inputs.raster import (
    area_window,
    checked_planning_crs,
    extent_in_crs,
    inner_bounds,
    pixel_edges,
    planning_crs,
    raster_paths,
    read_band,
    same_crs,
    utm_crs_for,
    warp_to_grid,
)
from fm2plan.inputs.tiles import DemWindow, read_tiles
from fm2plan.inputs.units import in_metres

__all__ = ["MAX_GRID_CELLS", "MAX_HOLE_CELLS", "load_terrain", "surface_bounds"]

log = logging.getLogger(__name__)

#: A nodata hole (8-connected, counted in planning-grid cells) up to this size is filled from its
#: neighbours; a larger one inside the mission area is an error.
MAX_HOLE_CELLS = 64
#: Largest planning grid accepted (a 5,000 x 5,000-cell DEM plus margin): beyond it a typo in
#: ``terrain.cell_m`` would ask for tens of GB; the error says which key to raise.
MAX_GRID_CELLS = 30_000_000


def load_terrain(cfg, *, extent_lonlat=None, keep_seabed: bool = False) -> Terrain:
    """Read the mission's terrain onto its metric planning grid.

    Parameters
    ----------
    cfg : fm2plan.mission.TerrainConfig
        ``dem`` (one raster in any CRS -- a GeoTIFF, a VRT -- or a sequence of DEM tiles; a
        single path is accepted too) or ``flat`` (a constant altitude, metres), ``cell_m``,
        ``crs`` (planning CRS override) and ``margin_m``.
    extent_lonlat : tuple of 4 float, optional
        ``(lon_min, lat_min, lon_max, lat_max)`` of the mission area, degrees (see
        :func:`fm2plan.inputs.probability.probability_extent_lonlat`). Required for a flat surface.
        With a DEM only the window covering this extent plus ``cfg.margin_m`` is read (tiles
        outside it are not read at all), the planning grid is clipped to it (never beyond the
        DEM), and only holes inside that area are errors.
    keep_seabed : bool, default False
        Keep the DEM's heights before the sea surface raised them (``Terrain.seabed``,
        ``Terrain.seabed_hi``): a surface leader's planning reads the coast and the seabed.

    Returns
    -------
    Terrain
        ``height`` is the surface, (nx, ny) float64, metres, indexed ``[ix, iy]`` (x east,
        y north), cell ``(ix, iy)`` centred at ``(x0 + ix*cell, y0 + iy*cell)``;
        ``sea_level_m``, ``sea_cells``, ``vertical_unit`` and ``tiles`` say how it was made.

    Raises
    ------
    InputError
        A DEM file is missing or unreadable, has no CRS, its heights are in an unknown unit,
        the DEM does not overlap the mission area, or the area touches a nodata hole (or a gap
        between tiles) larger than :data:`MAX_HOLE_CELLS` cells.

    Notes
    -----
    1. Planning CRS: ``cfg.crs`` if given; else the DEM's own CRS if it is projected in metres
       (with tiles: the first tile's); else the UTM zone of the DEM's centre (with tiles: the
       centre of all of them) (:func:`fm2plan.inputs.raster.utm_crs_for`).
    2. Tiles (:func:`fm2plan.inputs.tiles.read_tiles`): every tile's header is read for its
       footprint; the tiles whose window of the mission area (plus margin, padded by 3 pixels) is
       empty are not read. The others are mosaicked, only over that window, onto the pixel lattice
       of the first of them (its CRS and origin) at the finest of their resolutions: a tile on that
       lattice (same CRS, pixel size and whole-pixel offset: SRTM or Copernicus tiles, a DEM cut
       into pieces) is copied, any other is reprojected onto it with bilinear resampling, its
       nodata holes kept as holes. Where tiles overlap the first valid value wins (a reprojected
       tile's outer half pixel, where bilinear support is one-sided, only fills what no tile
       covers). Each tile's heights are converted to metres first (6.). The mosaic then stands for
       one DEM in the steps below, so tiles cut from one file give the file's surface exactly,
       across the seams too.
    3. Grid: the largest axis-aligned rectangle of whole cells inside the DEM footprint (the region
       between its outermost pixel centres, densified and transformed to the planning CRS). A
       projected DEM read in its own CRS keeps its own pixel edges as grid origin, so a DEM whose
       pixel size equals ``cell_m`` is copied without resampling.
    4. The DEM is reprojected once with bilinear resampling (``rasterio.warp.reproject``). Nodata
       and NaN pixels are holes; a grid cell whose bilinear support touches one is a hole too
       (found by warping the validity mask the same way).
    5. Holes on the grid are labelled as 8-connected regions. A region larger than
       :data:`MAX_HOLE_CELLS` cells inside the mission area (the whole grid when no extent is
       given) raises InputError. The others are filled by harmonic interpolation: the discrete
       Laplace equation (each hole cell = mean of its 4-neighbours) solved with the valid cells as
       boundary values, which reproduces planes exactly and is smooth elsewhere. Parts of the
       mosaic that no tile covers are holes like any other.
    6. Rows of a north-up raster run south; the result is flipped to ``[ix, iy]``.
    7. Vertical unit (:func:`fm2plan.inputs.units.dem_vertical_unit`), per file: the band's unit
       type, else the unit of the vertical part of a compound CRS, else metres. Feet (0.3048 m) and
       US survey feet (1200/3937 m) (also dm, cm, mm) are converted to metres when the band is
       read; a vertical CRS unit of another name is converted by the factor its WKT gives; any
       other band unit raises InputError.
    8. Surface: after hole filling, heights below ``cfg.sea_level_m`` (metres, in the DEM's
       vertical datum; default 0) are raised to it, so that a coastal DEM holding bathymetry gives
       the sea surface, not the seabed (:func:`fm2plan.core.terrain.sea_surface`). ``sea_level_m:
       None`` keeps the DEM as it is (inland depressions below sea level, e.g. the Dead Sea). Over
       ellipsoidal heights the sea is at the local geoid height, not at 0: set it. A flat surface
       below the sea level is raised the same way.
    9. Bounds (:attr:`~fm2plan.core.terrain.Terrain.height_lo` / ``height_hi``), when the grid
       resamples the DEM or a tile was reprojected: from each file's own pixels (a reprojected
       tile's pixels are bounded before they are resampled), so they bound every tile's own
       bilinear surface.
    """
    if cfg.flat is not None:
        return _flat_terrain(cfg, extent_lonlat)
    paths = raster_paths(cfg.dem)
    if not paths:
        raise InputError("terrain needs a DEM file or a flat altitude", "terrain")
    cell = float(cfg.cell_m)
    dem = _read_dem(paths, cfg, extent_lonlat)
    arr, transform, src_crs, dst_crs, where = (dem.arr, dem.transform, dem.crs, dem.plan_crs, dem.where)
    if cfg.nodata == "sea":  # nodata is the sea: its surface, before resampling
        sea_px = np.isnan(arr)
        if sea_px.any():
            arr = np.where(sea_px, float(cfg.sea_level_m), arr)
            log.info("%s: %d nodata pixel(s) taken as the sea surface", dem.name, int(sea_px.sum()))
    if np.isnan(arr).all():
        raise InputError("DEM holds only nodata" + (" in the mission area" if extent_lonlat else ""), where)
    same = same_crs(src_crs, dst_crs) and transform.b == 0 and transform.d == 0
    if same:
        # pixel edges of the DEM itself: an aligned copy when its pixel size is cell_m
        xmin, ymin, xmax, ymax = pixel_edges(transform, arr.shape)
    else:
        xmin, ymin, xmax, ymax = inner_bounds(transform, arr.shape, src_crs, dst_crs)
    area = dem.area
    if area is not None:
        cxmin, cymin, cxmax, cymax = area
        if cxmin >= xmax or cxmax <= xmin or cymin >= ymax or cymax <= ymin:
            raise InputError("the mission area does not overlap the DEM", where)
        if same:  # clip on whole DEM pixels so the grid stays aligned with them
            px = abs(transform.a)
            xmin = xmin + max(0.0, math.floor((cxmin - xmin) / px)) * px
            ymin = ymin + max(0.0, math.floor((cymin - ymin) / px)) * px
            xmax = xmax - max(0.0, math.floor((xmax - cxmax) / px)) * px
            ymax = ymax - max(0.0, math.floor((ymax - cymax) / px)) * px
        else:
            xmin, ymin = max(xmin, cxmin), max(ymin, cymin)
            xmax, ymax = min(xmax, cxmax), min(ymax, cymax)
    nx = int(math.floor((xmax - xmin) / cell + 1e-6))
    ny = int(math.floor((ymax - ymin) / cell + 1e-6))
    if nx < 2 or ny < 2:
        raise InputError(f"DEM covers fewer than 2x2 cells of {cell:g} m on the planning grid", where)
    _check_grid_size(nx, ny, cell, where)
    if not same:  # centre the whole cells in the available rectangle
        xmin += 0.5 * ((xmax - xmin) - nx * cell)
        ymin += 0.5 * ((ymax - ymin) - ny * cell)
    grid = Grid(crs=dst_crs, x0=xmin + 0.5 * cell, y0=ymin + 0.5 * cell, cell=cell, nx=nx, ny=ny)
    height = warp_to_grid(arr, transform, src_crs, grid, resampling="bilinear", fill=np.nan)
    bad = np.isnan(arr)
    if bad.any():
        # GDAL renormalises the bilinear weights over valid pixels, which extrapolates from one
        # side at a hole's rim; treat every cell whose support touches nodata as a hole instead
        support = warp_to_grid(
            (~bad).astype(np.float64), transform, src_crs, grid, resampling="bilinear", fill=0.0
        )
        height[support < 0.999] = np.nan
    height = _fill_holes(height, grid, area, where, dem.name, tiled=len(dem.tiles) > 1)
    log.info(
        "terrain %s: %dx%d cells of %g m in %s, heights %.0f..%.0f m",
        dem.name,
        nx,
        ny,
        cell,
        dst_crs,
        float(height.min()),
        float(height.max()),
    )
    lo = hi = None
    if dem.resampled or not (
        same and math.isclose(abs(transform.a), cell) and math.isclose(abs(transform.e), cell)
    ):
        if dem.lo_src is not None:  # a mosaic of reprojected tiles: each tile's own pixels
            lo, hi = _source_bounds(dem.lo_src, dem.hi_src, transform, src_crs, grid, height)
        else:
            lo, hi = surface_bounds(arr, transform, src_crs, grid, height)
    seabed = height.copy() if keep_seabed else None
    seabed_hi = hi.copy() if keep_seabed and hi is not None else None
    height, raised = _surface(height, cfg.sea_level_m, dem.name)
    if lo is not None:
        lo, _ = sea_surface(lo, cfg.sea_level_m)
        hi, _ = sea_surface(hi, cfg.sea_level_m)
    return Terrain(
        grid=grid,
        height=height,
        vertical_datum=_vertical_datum(src_crs),
        source=dem.tiles[0],
        sea_level_m=_sea(cfg),
        sea_cells=raised,
        vertical_unit=dem.unit,
        height_lo=lo,
        height_hi=hi,
        tiles=dem.tiles,
        seabed=seabed,
        seabed_hi=seabed_hi,
    )


def _read_dem(paths: tuple[Path, ...], cfg, extent_lonlat) -> DemWindow:
    """Read one DEM's window of the mission area, or mosaic the tiles that intersect it."""
    margin = float(cfg.margin_m)
    if len(paths) == 1:
        path = paths[0]
        plan = {}

        def window_for(transform, shape, crs):
            # the planning CRS comes from the whole DEM; with a mission area only its window
            # is read
            plan["crs"] = planning_crs(cfg.crs, crs, transform, shape, path)
            if extent_lonlat is None:
                return None
            plan["area"] = extent_in_crs(extent_lonlat, plan["crs"], margin)
            return area_window(plan["area"], plan["crs"], transform, shape, crs, path)

        arr, transform, crs, band_unit = read_band(path, what="DEM", window_for=window_for)
        arr, unit = in_metres(arr, band_unit, crs, path)
        return DemWindow(
            arr=arr,
            transform=transform,
            crs=crs,
            plan_crs=plan["crs"],
            area=plan.get("area"),
            unit=unit,
            tiles=(path,),
            where=str(path),
            name=path.name,
        )

    return read_tiles(paths, crs=cfg.crs, extent_lonlat=extent_lonlat, margin_m=margin)


def surface_bounds(arr, transform, src_crs, grid, height):
    """Exact lowest and highest of the DEM's own bilinear surface over each planning cell.

    Each cell's square (the footprint :meth:`fm2plan.core.model.Grid.nearest_ij` gives it) is
    mapped into the DEM's pixel coordinates by its four corners (a quadrilateral there: straight
    edges, the projection's curvature over one cell is far below a millimetre), and the
    surface's extremes over it are found exactly (:func:`fm2plan._kernels.bounds.quad_bounds`):
    at its corners, where its edges cross the pixel-centre lines, at the stationary points of
    the edges' quadratics, and at the pixel centres inside it. A 30 m cell on a 90 m DEM is
    bounded by the surface over those 30 m, not by the pixels of a 270 m window. Dual cells
    touching nodata have no surface; there, and for the filled holes, the planning height at
    the cell's centre (``height``) joins the bounds.

    Parameters
    ----------
    arr : ndarray (rows, cols) float64, metres
        The DEM window read, NaN at nodata.
    transform : Affine
        Its geotransform (pixel edges).
    src_crs : CRS
        Its CRS.
    grid : Grid
        The planning grid.
    height : ndarray (nx, ny) float64
        The planning surface at the cells' centres.

    Returns
    -------
    lo, hi : ndarray, shape (nx, ny), float64, metres
    """
    from rasterio.warp import transform as warp_points

    from fm2plan._kernels.bounds import quad_bounds

    half = 0.5 * grid.cell
    xs = grid.x0 - half + grid.cell * np.arange(grid.nx + 1)
    ys = grid.y0 - half + grid.cell * np.arange(grid.ny + 1)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    if not same_crs(grid.crs, src_crs):
        tx, ty = warp_points(grid.crs, src_crs, X.ravel().tolist(), Y.ravel().tolist())
        X = np.asarray(tx, dtype=np.float64).reshape(X.shape)
        Y = np.asarray(ty, dtype=np.float64).reshape(Y.shape)
    col, row = ~transform * (X, Y)
    cu = np.ascontiguousarray(np.asarray(col, dtype=np.float64) - 0.5)
    cv = np.ascontiguousarray(np.asarray(row, dtype=np.float64) - 0.5)
    lo = np.empty(grid.shape)
    hi = np.empty(grid.shape)
    quad_bounds(np.ascontiguousarray(arr, dtype=np.float64), cu, cv, lo, hi)
    return np.fmin(lo, height), np.fmax(hi, height)


def _source_bounds(lo_src, hi_src, transform, src_crs, grid, height):
    """Lowest and highest DEM pixel within one pixel of each planning cell's footprint.

    ``lo_src`` / ``hi_src`` (:func:`pixel_bounds`, or a mosaic's own) are reprojected with
    GDAL's ``min`` / ``max`` resampling (every source pixel touching the cell), which bounds the
    DEM's bilinear surface over the cell. The filled holes' heights are in ``height``.

    Returns
    -------
    lo, hi : ndarray, shape (nx, ny), float64, metres
    """
    hi = warp_to_grid(hi_src, transform, src_crs, grid, resampling="max", fill=np.nan)
    lo = warp_to_grid(lo_src, transform, src_crs, grid, resampling="min", fill=np.nan)
    return np.fmin(lo, height), np.fmax(hi, height)


def _fill_holes(height: np.ndarray, grid, area, where: str, name: str, *, tiled: bool = False) -> np.ndarray:
    """Fill NaN holes harmonically; a large hole in ``area`` raises InputError naming ``where``.

    ``tiled``: the DEM is a mosaic, whose holes may be gaps between tiles (said in the error).
    """
    hole = np.isnan(height)
    if not hole.any():
        return height
    from scipy import ndimage

    labels, n = ndimage.label(hole, structure=np.ones((3, 3), bool))
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    big = [k for k in range(1, n + 1) if sizes[k] > MAX_HOLE_CELLS]
    if big:
        if area is None:
            inside = big
        else:
            xx, yy = grid.mesh()
            in_area = (xx >= area[0]) & (xx <= area[2]) & (yy >= area[1]) & (yy <= area[3])
            inside = [k for k in big if (in_area & (labels == k)).any()]
        if inside:
            k = max(inside, key=lambda k: sizes[k])
            ii, jj = np.nonzero(labels == k)
            x, y = grid.ij_to_xy(ii.mean(), jj.mean())
            what = "DEM tiles leave a nodata hole (or gap)" if tiled else "DEM has a nodata hole"
            raise InputError(
                f"{what} of {sizes[k]} cells (> {MAX_HOLE_CELLS}) around "
                f"x={float(x):.0f}, y={float(y):.0f} in the mission area; if it is the sea, set "
                "terrain.nodata: sea (its surface at terrain.sea_level_m)",
                where,
            )
        log.warning("%s: filling %d large nodata hole(s) outside the mission area", name, len(big))
    log.info("%s: filling %d nodata cell(s) from their neighbours", name, int(hole.sum()))
    return _harmonic_fill(height, hole)


def _harmonic_fill(height: np.ndarray, hole: np.ndarray) -> np.ndarray:
    """Solve the discrete Laplace equation on ``hole`` cells with the valid cells as boundary.

    Each hole cell equals the mean of its 4-neighbours inside the grid (a sparse linear
    system, one unknown per hole cell). Planes are reproduced exactly.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.linalg import spsolve

    nx, ny = height.shape
    ii, jj = np.nonzero(hole)
    n = ii.size
    index = np.full(height.shape, -1, dtype=np.int64)
    index[ii, jj] = np.arange(n)
    rows, cols, vals = [np.arange(n)], [np.arange(n)], []
    diag = np.zeros(n)
    rhs = np.zeros(n)
    for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        ni, nj = ii + di, jj + dj
        inside = (ni >= 0) & (ni < nx) & (nj >= 0) & (nj < ny)
        diag += inside
        k = np.nonzero(inside)[0]
        nbr = index[ni[k], nj[k]]
        unknown = nbr >= 0
        rows.append(k[unknown])
        cols.append(nbr[unknown])
        vals.append(-np.ones(int(unknown.sum())))
        known = k[~unknown]
        np.add.at(rhs, known, height[ni[known], nj[known]])
    vals.insert(0, diag)
    a = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsr()
    out = height.copy()
    out[ii, jj] = spsolve(a, rhs)
    return out


def _flat_terrain(cfg, extent_lonlat) -> Terrain:
    if extent_lonlat is None:
        raise InputError("a flat surface needs the extent of the probability input", "terrain.flat")
    lon_min, lat_min, lon_max, lat_max = (float(v) for v in extent_lonlat)
    if cfg.crs:
        crs = checked_planning_crs(cfg.crs)
    else:
        crs = utm_crs_for(0.5 * (lon_min + lon_max), 0.5 * (lat_min + lat_max))
    xmin, ymin, xmax, ymax = extent_in_crs(extent_lonlat, crs, float(cfg.margin_m))
    cell = float(cfg.cell_m)
    nx = max(2, int(math.ceil((xmax - xmin) / cell)))
    ny = max(2, int(math.ceil((ymax - ymin) / cell)))
    _check_grid_size(nx, ny, cell, "terrain.cell_m")
    # centre the whole cells on the box
    x0 = 0.5 * (xmin + xmax) - 0.5 * (nx - 1) * cell
    y0 = 0.5 * (ymin + ymax) - 0.5 * (ny - 1) * cell
    grid = Grid(crs=crs, x0=x0, y0=y0, cell=cell, nx=nx, ny=ny)
    if nx * ny > 4_000_000:
        log.warning("flat grid of %dx%d cells is large; consider a larger terrain.cell_m", nx, ny)
    height = np.full(grid.shape, float(cfg.flat), dtype=np.float64)
    height, raised = _surface(height, cfg.sea_level_m, "flat surface")
    return Terrain(
        grid=grid,
        height=height,
        vertical_datum="mean sea level (flat surface)",
        source=None,
        sea_level_m=_sea(cfg),
        sea_cells=raised,
    )


def _check_grid_size(nx: int, ny: int, cell: float, where: str) -> None:
    if nx * ny > MAX_GRID_CELLS:
        raise InputError(
            f"planning grid of {nx}x{ny} cells of {cell:g} m is larger than "
            f"{MAX_GRID_CELLS:,} cells; raise terrain.cell_m",
            where,
        )


def _surface(height: np.ndarray, sea_level_m, name: str) -> tuple[np.ndarray, int]:
    height, raised = sea_surface(height, sea_level_m)
    if sea_level_m is not None:
        log.info(
            "%s: %d of %d planning cells raised to the sea surface (%g m)",
            name,
            raised,
            height.size,
            float(sea_level_m),
        )
    return height, raised


def _sea(cfg) -> float | None:
    return None if cfg.sea_level_m is None else float(cfg.sea_level_m)


def _vertical_datum(crs) -> str:
    """Name of the vertical CRS of a compound CRS, else a generic label."""
    import re

    m = re.search(r'VERT(?:CRS|_CS)\["([^"]+)"', crs.to_wkt())
    return f"{m.group(1)} (DEM's vertical CRS)" if m else "DEM vertical datum"
