"""Terrain: the DEM on the planning grid; the only module that opens rasters (rasterio).

A DEM in any CRS -- one file, a VRT, or a list of tiles mosaicked around the mission area -- is
reprojected once onto the metric planning grid (see :mod:`fm2plan.core.model` for the ``[ix, iy]``
array convention), its heights converted to metres and raised to the sea surface.
:class:`Terrain` gives heights of that surface at metric points by bilinear interpolation and
converts metric x/y to lon/lat and back.

Every raster the mission names is opened here (``_open`` / ``_read_band``); the other input
modules (:mod:`fm2plan.inputs.probability`) read through these helpers and the CRS, window and warp
helpers below, so a reader finds every ``rasterio.open`` in this file.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from fm2plan.errors import InputError
from fm2plan.core.gridops import bilinear
from fm2plan.core.model import Grid


@dataclass(frozen=True)
class Terrain:
    """Surface heights on the planning grid.

    Parameters
    ----------
    grid : Grid
        The metric planning grid.
    height : ndarray, shape (nx, ny), float64
        Altitude of the **surface** at cell centres, metres, in the DEM's vertical datum: the
        ground, or the sea surface where the ground (seabed) lies below ``sea_level_m``. Every
        height above ground (lift, tube, formation, ``agl_m``) is measured over it.
    vertical_datum : str
        What the altitudes are relative to (``"EGM96 geoid (DEM's datum)"``, ``"mean sea level"``).
    source : Path or None
        The DEM file (with tiles: the first tile read), or None for a flat surface.
    sea_level_m : float or None
        Sea level the surface was raised to, metres in the DEM's vertical datum; None: the DEM
        itself (inland depressions below sea level are kept).
    sea_cells : int
        Number of planning-grid cells raised to the sea surface.
    vertical_unit : str
        Unit of the file's heights before conversion to metres (``"metre"``, ``"foot"``,
        ``"US survey foot"``, ...).
    height_lo, height_hi : ndarray, shape (nx, ny), float64, or None
        Bounds of the DEM's own surface (bilinear between its pixel centres) over each planning
        cell's square, when the planning grid resamples the DEM (another CRS or cell size): the
        lowest and highest source pixel within one pixel of the cell's footprint. None: the
        planning surface is the DEM's own (an aligned copy, a flat surface, an array).
    tiles : tuple of Path
        The DEM files read, in mission order: the one file, or the tiles that intersect the
        mission area (the others are not read); empty for a flat surface or an array.
    """

    grid: Grid
    height: np.ndarray
    vertical_datum: str = "DEM vertical datum"
    source: Path | None = None
    sea_level_m: float | None = None
    sea_cells: int = 0
    vertical_unit: str = "metre"
    height_lo: np.ndarray | None = None
    height_hi: np.ndarray | None = None
    tiles: tuple[Path, ...] = ()

    @property
    def crs(self) -> str:
        return self.grid.crs

    def height_at(self, x, y) -> np.ndarray:
        """Ground altitude at metric points by bilinear interpolation (clamped at the grid edge).

        Parameters
        ----------
        x, y : array_like, float, metres
            Points in the planning CRS, any (broadcastable) shape.

        Returns
        -------
        ndarray, float64, the broadcast shape of ``x`` and ``y``, metres.
        """
        fi, fj = self.grid.xy_to_ij(x, y)
        c = self.flat_height
        if c is not None:        # a flat surface (the open sea): no interpolation to do
            fi, fj = np.broadcast_arrays(fi, fj)
            return np.where(np.isfinite(fi) & np.isfinite(fj), c, np.nan)
        return bilinear(self.height, fi, fj)

    @cached_property
    def flat_height(self) -> float | None:
        """The surface's one altitude when it is flat everywhere (the open sea), else None."""
        h = self.height
        if h.size and np.isfinite(h.flat[0]) and bool(np.all(h == h.flat[0])):
            return float(h.flat[0])
        return None

    def bounds_at(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Lowest and highest the surface can be at metric points, for safety margins.

        The bilinear planning surface (:meth:`height_at`) and, where the grid resamples the DEM,
        the DEM's own surface: bounded by :attr:`height_lo` / :attr:`height_hi` of the cell whose
        square holds the point (its nearest centre, halves up).

        Returns
        -------
        lo, hi : ndarray, float64, the broadcast shape of ``x`` and ``y``, metres.
        """
        h = self.height_at(x, y)
        if self.height_lo is None:
            return h, h
        i, j = self.grid.nearest_ij(x, y)
        return np.minimum(h, self.height_lo[i, j]), np.maximum(h, self.height_hi[i, j])

    def to_lonlat(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Metric planning-CRS points -> (lon, lat) in degrees (EPSG:4326)."""
        from rasterio.warp import transform

        x = np.atleast_1d(np.asarray(x, float))
        y = np.atleast_1d(np.asarray(y, float))
        lon, lat = transform(self.grid.crs, "EPSG:4326", x.ravel().tolist(), y.ravel().tolist())
        return np.asarray(lon).reshape(x.shape), np.asarray(lat).reshape(y.shape)

    def from_lonlat(self, lon, lat) -> tuple[np.ndarray, np.ndarray]:
        """(lon, lat) in degrees -> metric planning-CRS points. Longitudes 0–360 are accepted."""
        from rasterio.warp import transform

        lon = np.atleast_1d(np.asarray(lon, float))
        lat = np.atleast_1d(np.asarray(lat, float))
        lon = np.where(lon > 180.0, lon - 360.0, lon)
        x, y = transform("EPSG:4326", self.grid.crs, lon.ravel().tolist(), lat.ravel().tolist())
        return np.asarray(x).reshape(lon.shape), np.asarray(y).reshape(lat.shape)

    @classmethod
    def from_array(cls, height: np.ndarray, grid: Grid, *, vertical_datum: str = "synthetic",
                   source: Path | None = None, sea_level_m: float | None = None) -> "Terrain":
        """Wrap an (nx, ny) height array already on ``grid`` (tests, synthetic terrain).

        Parameters
        ----------
        height : array_like, shape (nx, ny), float, metres
            Ground (or seabed) altitude at cell centres, ``[ix, iy]``.
        grid : Grid
        vertical_datum : str
        source : Path, optional
        sea_level_m : float, optional
            Raise the surface to this sea level, metres, as :func:`load_terrain` does; None
            (the default) keeps ``height`` as given.
        """
        h = np.ascontiguousarray(height, dtype=np.float64)
        if h.shape != grid.shape:
            raise ValueError(f"height shape {h.shape} != grid shape {grid.shape}")
        h, n = sea_surface(h, sea_level_m)
        return cls(grid=grid, height=h, vertical_datum=vertical_datum, source=source,
                   sea_level_m=None if sea_level_m is None else float(sea_level_m), sea_cells=n)


def sea_surface(height: np.ndarray, sea_level_m: float | None) -> tuple[np.ndarray, int]:
    """The surface ``max(height, sea_level_m)`` and the number of cells raised to the sea.

    Parameters
    ----------
    height : ndarray, any shape, float64, metres
        Ground (seabed) altitudes.
    sea_level_m : float or None, metres
        In the same vertical datum as ``height``; None returns ``height`` unchanged.

    Returns
    -------
    surface : ndarray, the shape of ``height``, float64, metres
        A new array when any cell was raised, else ``height`` itself.
    raised : int
        Cells strictly below ``sea_level_m`` (a flat sea at the sea level raises none).
    """
    if sea_level_m is None:
        return height, 0
    sea = float(sea_level_m)
    if not math.isfinite(sea):
        raise ValueError(f"sea_level_m must be finite (got {sea_level_m!r})")
    below = height < sea
    n = int(np.count_nonzero(below))
    return (np.where(below, sea, height) if n else height), n


# ---------------------------------------------------------------------------------------------
# reading DEMs (and, through _open / _read_band, every raster)
#
# rasterio is imported inside the functions: this module is importable without it being loaded
# (the ``fm2plan --help`` path stays fast).

log = logging.getLogger(__name__)

#: A nodata hole (8-connected, counted in planning-grid cells) up to this size is filled from its
#: neighbours; a larger one inside the mission area is an error.
MAX_HOLE_CELLS = 64
# Largest planning grid accepted (a 5,000 x 5,000-cell DEM plus margin): beyond it a typo in
# terrain.cell_m would ask for tens of GB; the error says which key to raise.
MAX_GRID_CELLS = 30_000_000


def _check_grid_size(nx: int, ny: int, cell: float, where: str) -> None:
    if nx * ny > MAX_GRID_CELLS:
        raise InputError(f"planning grid of {nx}x{ny} cells of {cell:g} m is larger than "
                         f"{MAX_GRID_CELLS:,} cells; raise terrain.cell_m", where)

_METRES = ("metre", "meter", "m", "metres", "meters")

#: Vertical units a DEM's heights may be in: spelling (lower case, without spaces, ``_``, ``-``,
#: ``.`` and brackets) -> (name, metres per unit). An empty unit means metres.
_HEIGHT_UNITS: dict[str, tuple[str, float]] = {}
for _name, _factor, _spellings in (
        ("metre", 1.0, ("", "m", "metre", "meter", "metres", "meters")),
        ("foot", 0.3048, ("ft", "foot", "feet", "internationalfoot", "internationalfeet",
                          "intlfoot", "intlfeet", "footinternational", "ftintl", "intlft")),
        ("US survey foot", 1200.0 / 3937.0,
         ("ussurveyfoot", "ussurveyfeet", "surveyfoot", "surveyfeet", "usfoot", "usfeet",
          "ftus", "usft", "footus", "feetus", "footussurvey", "ussurveyft")),
        ("decimetre", 0.1, ("dm", "decimetre", "decimeter", "decimetres", "decimeters")),
        ("centimetre", 0.01, ("cm", "centimetre", "centimeter", "centimetres", "centimeters")),
        ("millimetre", 0.001, ("mm", "millimetre", "millimeter", "millimetres", "millimeters"))):
    for _s in _spellings:
        _HEIGHT_UNITS[_s] = (_name, _factor)
del _name, _factor, _spellings, _s
_DENSIFY = 64          # points per edge when a raster footprint is transformed to another CRS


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


def load_terrain(cfg, *, extent_lonlat=None) -> Terrain:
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
       centre of all of them) (:func:`utm_crs_for`).
    2. Tiles (:func:`_mosaic`): every tile's header is read for its footprint; the tiles whose
       window of the mission area (plus margin, padded by 3 pixels) is empty are not read.
       The others are mosaicked, only over that window, onto the pixel lattice of the first
       of them (its CRS and origin) at the finest of their resolutions: a tile on that
       lattice (same CRS, pixel size and whole-pixel offset: SRTM or Copernicus tiles, a DEM
       cut into pieces) is copied, any other is reprojected onto it with bilinear resampling,
       its nodata holes kept as holes. Where tiles overlap the first valid value wins (a
       reprojected tile's outer half pixel, where bilinear support is one-sided, only fills
       what no tile covers). Each tile's heights are converted to metres first (6.). The
       mosaic then stands for one DEM in the steps below, so tiles cut from one file give the
       file's surface exactly, across the seams too.
    3. Grid: the largest axis-aligned rectangle of whole cells inside the DEM footprint (the
       region between its outermost pixel centres, densified and transformed to the planning
       CRS). A projected DEM read in its own CRS keeps its own pixel edges as grid origin, so a
       DEM whose pixel size equals ``cell_m`` is copied without resampling.
    4. The DEM is reprojected once with bilinear resampling (``rasterio.warp.reproject``).
       Nodata and NaN pixels are holes; a grid cell whose bilinear support touches one is a
       hole too (found by warping the validity mask the same way).
    5. Holes on the grid are labelled as 8-connected regions. A region larger than
       :data:`MAX_HOLE_CELLS` cells inside the mission area (the whole grid when no extent is
       given) raises InputError. The others are filled by harmonic interpolation: the discrete
       Laplace equation (each hole cell = mean of its 4-neighbours) solved with the valid cells
       as boundary values, which reproduces planes exactly and is smooth elsewhere. Parts of
       the mosaic that no tile covers are holes like any other.
    6. Rows of a north-up raster run south; the result is flipped to ``[ix, iy]``.
    7. Vertical unit (:func:`dem_vertical_unit`), per file: the band's unit type, else the unit
       of the vertical part of a compound CRS, else metres. Feet (0.3048 m) and US survey feet
       (1200/3937 m) (also dm, cm, mm) are converted to metres when the band is read; a
       vertical CRS unit of another name is converted by the factor its WKT gives; any other
       band unit raises InputError.
    8. Surface: after hole filling, heights below ``cfg.sea_level_m`` (metres, in the DEM's
       vertical datum; default 0) are raised to it, so that a coastal DEM holding bathymetry
       gives the sea surface, not the seabed (:func:`sea_surface`). ``sea_level_m: None`` keeps
       the DEM as it is (inland depressions below sea level, e.g. the Dead Sea). Over
       ellipsoidal heights the sea is at the local geoid height, not at 0: set it. A flat
       surface below the sea level is raised the same way.
    9. Bounds (:attr:`Terrain.height_lo` / ``height_hi``), when the grid resamples the DEM or
       a tile was reprojected: from each file's own pixels (a reprojected tile's pixels are
       bounded before they are resampled), so they bound every tile's own bilinear surface.
    """
    if cfg.flat is not None:
        return _flat_terrain(cfg, extent_lonlat)
    paths = _dem_paths(cfg.dem)
    if not paths:
        raise InputError("terrain needs a DEM file or a flat altitude", "terrain")
    cell = float(cfg.cell_m)
    dem = _read_dem(paths, cfg, extent_lonlat)
    arr, transform, src_crs, dst_crs, where = (dem.arr, dem.transform, dem.crs, dem.plan_crs,
                                                dem.where)
    if np.isnan(arr).all():
        raise InputError("DEM holds only nodata" + (" in the mission area" if extent_lonlat
                                                    else ""), where)
    same = _same_crs(src_crs, dst_crs) and transform.b == 0 and transform.d == 0
    if same:
        # pixel edges of the DEM itself: an aligned copy when its pixel size is cell_m
        xmin, ymin, xmax, ymax = _edges(transform, arr.shape)
    else:
        xmin, ymin, xmax, ymax = _inner_bounds(transform, arr.shape, src_crs, dst_crs)
    area = dem.area
    if area is not None:
        cxmin, cymin, cxmax, cymax = area
        if cxmin >= xmax or cxmax <= xmin or cymin >= ymax or cymax <= ymin:
            raise InputError("the mission area does not overlap the DEM", where)
        if same:   # clip on whole DEM pixels so the grid stays aligned with them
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
        raise InputError(f"DEM covers fewer than 2x2 cells of {cell:g} m on the planning grid",
                         where)
    _check_grid_size(nx, ny, cell, where)
    if not same:   # centre the whole cells in the available rectangle
        xmin += 0.5 * ((xmax - xmin) - nx * cell)
        ymin += 0.5 * ((ymax - ymin) - ny * cell)
    grid = Grid(crs=dst_crs, x0=xmin + 0.5 * cell, y0=ymin + 0.5 * cell, cell=cell, nx=nx, ny=ny)
    height = _warp_to_grid(arr, transform, src_crs, grid, resampling="bilinear", fill=np.nan)
    bad = np.isnan(arr)
    if bad.any():
        # GDAL renormalises the bilinear weights over valid pixels, which extrapolates from one
        # side at a hole's rim; treat every cell whose support touches nodata as a hole instead
        support = _warp_to_grid((~bad).astype(np.float64), transform, src_crs, grid,
                                resampling="bilinear", fill=0.0)
        height[support < 0.999] = np.nan
    height = _fill_holes(height, grid, area, where, dem.name, tiled=len(dem.tiles) > 1)
    log.info("terrain %s: %dx%d cells of %g m in %s, heights %.0f..%.0f m", dem.name, nx, ny,
             cell, dst_crs, float(height.min()), float(height.max()))
    lo = hi = None
    if dem.resampled or not (same and math.isclose(abs(transform.a), cell)
                             and math.isclose(abs(transform.e), cell)):
        lo_src, hi_src = (dem.lo_src, dem.hi_src) if dem.lo_src is not None else _pixel_bounds(arr)
        lo, hi = _source_bounds(lo_src, hi_src, transform, src_crs, grid, height)
    height, raised = _surface(height, cfg.sea_level_m, dem.name)
    if lo is not None:
        lo, _ = sea_surface(lo, cfg.sea_level_m)
        hi, _ = sea_surface(hi, cfg.sea_level_m)
    return Terrain(grid=grid, height=height, vertical_datum=_vertical_datum(src_crs),
                   source=dem.tiles[0], sea_level_m=_sea(cfg), sea_cells=raised,
                   vertical_unit=dem.unit, height_lo=lo, height_hi=hi, tiles=dem.tiles)


def _pixel_bounds(arr) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest pixel within one pixel (3 × 3) of each pixel; NaN where all are nodata.

    The DEM's bilinear surface at a point is a mix of the four pixels around it, all within one
    pixel of the point, so these bound it over each pixel's square. Nodata pixels are left out.
    """
    from scipy.ndimage import maximum_filter, minimum_filter

    bad = np.isnan(arr)
    hi = maximum_filter(np.where(bad, -np.inf, arr), size=3, mode="nearest")
    lo = minimum_filter(np.where(bad, np.inf, arr), size=3, mode="nearest")
    return np.where(np.isfinite(lo), lo, np.nan), np.where(np.isfinite(hi), hi, np.nan)


def _source_bounds(lo_src, hi_src, transform, src_crs, grid, height):
    """Lowest and highest DEM pixel within one pixel of each planning cell's footprint.

    ``lo_src`` / ``hi_src`` (:func:`_pixel_bounds`, or a mosaic's own) are reprojected with
    GDAL's ``min`` / ``max`` resampling (every source pixel touching the cell), which bounds the
    DEM's bilinear surface over the cell. The filled holes' heights are in ``height``.

    Returns
    -------
    lo, hi : ndarray, shape (nx, ny), float64, metres
    """
    hi = _warp_to_grid(hi_src, transform, src_crs, grid, resampling="max", fill=np.nan)
    lo = _warp_to_grid(lo_src, transform, src_crs, grid, resampling="min", fill=np.nan)
    return np.fmin(lo, height), np.fmax(hi, height)


def dem_vertical_unit(dem) -> str:
    """The unit a DEM's heights are stored in, from the headers only (no band is read).

    Parameters
    ----------
    dem : str or Path, or sequence of them
        The DEM (GeoTIFF or any raster GDAL opens), or its tiles (every header is read).

    Returns
    -------
    str
        ``"metre"``, ``"foot"``, ``"US survey foot"``, ``"decimetre"``, ``"centimetre"`` or
        ``"millimetre"`` (or the name a compound CRS gives a unit with its own factor); for
        tiles in several units, those units in order, joined by ``" and "``.

    Raises
    ------
    InputError
        A file is missing or unreadable, or its unit is unknown (file and unit named).

    Notes
    -----
    The band's unit type (GDAL ``GetUnitType``; GDAL reports a GeoTIFF's vertical CRS unit
    there too) comes first; when it is empty, the vertical part of a compound CRS (its WKT
    ``UNIT``/``LENGTHUNIT``); when there is neither, metres.
    """
    paths = _dem_paths(dem)
    if not paths:
        raise InputError("terrain needs a DEM file", "terrain.dem")
    units = []
    for path in paths:
        with _open(path, "DEM") as src:
            band_unit = src.units[0] if src.units else None
            units.append(_vertical_unit(band_unit, src.crs, path)[0])
    return " and ".join(dict.fromkeys(units))


# ---------------------------------------------------------------------------------------------
# one DEM file, or tiles mosaicked around the mission area

#: Largest mosaic of DEM tiles (pixels at the finest tile resolution, 0.8 GB of float64).
MAX_MOSAIC_PIXELS = 100_000_000


@dataclass(frozen=True)
class _Dem:
    """A DEM read around the mission area: one file's window, or a mosaic of tiles.

    ``arr`` is (rows, cols) float64 in metres with NaN for nodata, georeferenced by
    ``transform`` / ``crs``; ``lo_src`` / ``hi_src`` (same shape) bound the tiles' own surfaces
    per pixel when a tile was reprojected (``resampled``), else None (:func:`_pixel_bounds`).
    """

    arr: np.ndarray
    transform: object
    crs: object
    plan_crs: str
    area: tuple[float, float, float, float] | None
    unit: str
    tiles: tuple[Path, ...]
    where: str                      # for errors: the file, or the tiles read
    name: str                       # for logs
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


def _dem_paths(dem) -> tuple[Path, ...]:
    """``TerrainConfig.dem`` as a tuple of paths: None, one path, or a sequence of them."""
    import os

    if dem is None:
        return ()
    if isinstance(dem, (str, os.PathLike)):
        return (Path(dem),)
    return tuple(Path(p) for p in dem)


def _read_dem(paths: tuple[Path, ...], cfg, extent_lonlat) -> _Dem:
    """Read one DEM's window of the mission area, or mosaic the tiles that intersect it."""
    margin = float(cfg.margin_m)
    if len(paths) == 1:
        path = paths[0]
        plan = {}

        def window_for(transform, shape, crs):
            # the planning CRS comes from the whole DEM; with a mission area only its window
            # is read
            plan["crs"] = _planning_crs(cfg.crs, crs, transform, shape, path)
            if extent_lonlat is None:
                return None
            plan["area"] = _extent_in(extent_lonlat, plan["crs"], margin)
            return _window(plan["area"], plan["crs"], transform, shape, crs, path)

        arr, transform, crs, band_unit = _read_band(path, what="DEM", window_for=window_for)
        arr, unit = _in_metres(arr, band_unit, crs, path)
        return _Dem(arr=arr, transform=transform, crs=crs, plan_crs=plan["crs"],
                    area=plan.get("area"), unit=unit, tiles=(path,), where=str(path),
                    name=path.name)

    tiles = [_tile_header(p) for p in paths]
    plan_crs = _checked_override(cfg.crs) if cfg.crs else _tiles_planning_crs(tiles)
    area = None if extent_lonlat is None else _extent_in(extent_lonlat, plan_crs, margin)
    hits = []
    for t in tiles:
        w = None if area is None else _window(area, plan_crs, t.transform, t.shape, t.crs,
                                              t.path, required=False)
        if area is None or w is not None:
            hits.append((t, w))
    if not hits:
        raise InputError("the mission area does not overlap any DEM tile", _tiles_label(paths))
    log.info("DEM: %d of %d tiles intersect the mission area", len(hits), len(tiles))
    if len(hits) == 1:
        t, w = hits[0]
        arr, transform, crs, band_unit = _read_band(t.path, what="DEM",
                                                    window_for=lambda *_: w)
        arr, unit = _in_metres(arr, band_unit, crs, t.path)
        return _Dem(arr=arr, transform=transform, crs=crs, plan_crs=plan_crs, area=area,
                    unit=unit, tiles=(t.path,), where=str(t.path), name=t.path.name)
    return _mosaic([t for t, _ in hits], plan_crs, area)


def _tile_header(path: Path) -> _Tile:
    with _open(path, "DEM") as src:
        if src.crs is None:
            raise InputError("DEM has no CRS (georeference it, e.g. gdal_edit.py -a_srs)",
                             str(path))
        return _Tile(path=path, crs=src.crs, transform=src.transform,
                     shape=(src.height, src.width))


def _in_metres(arr, band_unit, crs, path: Path) -> tuple[np.ndarray, str]:
    """A band's heights in metres (non-finite values as NaN) and the unit they were in."""
    unit, factor, found = _vertical_unit(band_unit, crs, path)
    if factor != 1.0:
        log.info("%s: heights in %s (%s), converted to metres", path.name, unit, found)
        arr = arr * factor
    return np.where(np.isfinite(arr), arr, np.nan), unit


def _tiles_label(paths) -> str:
    """``"4 DEM tiles: a.tif, b.tif, c.tif and 1 more in /data/dem"`` (for errors)."""
    names = ", ".join(p.name for p in paths[:3])
    if len(paths) > 3:
        names += f" and {len(paths) - 3} more"
    folder = f" in {paths[0].parent}" if len({p.parent for p in paths}) == 1 else ""
    return f"{len(paths)} DEM tiles: {names}{folder}"


def _tiles_planning_crs(tiles: list[_Tile]) -> str:
    """As :func:`_planning_crs` for one DEM: the first tile's CRS if metric, else the UTM zone
    of the centre of every tile's footprint (the whole DEM, not only the tiles read)."""
    first = tiles[0]
    if first.crs.is_projected and (first.crs.linear_units or "").lower() in _METRES:
        return _crs_string(first.crs)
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
    if _same_crs(t.crs, crs) and t.transform.b == 0 and t.transform.d == 0:
        return _edges(t.transform, t.shape)
    return _outer_bounds(t.transform, t.shape, t.crs, crs)


def _resolution_in(t: _Tile, crs) -> tuple[float, float]:
    """A tile's pixel size (x, y) in the units of ``crs``, at the tile's centre.

    In another CRS: the extents in ``crs`` of one pixel step along the tile's columns and rows
    (so a 15 m UTM pixel is about 0.00019° of longitude by 0.00014° of latitude at 44° N).
    """
    if _same_crs(t.crs, crs) and t.transform.b == 0 and t.transform.d == 0:
        return abs(t.transform.a), abs(t.transform.e)
    from rasterio.warp import transform as _tx

    rows, cols = t.shape
    c, r = 0.5 * cols, 0.5 * rows
    cs = np.array([c - 0.5, c + 0.5, c, c])
    rs = np.array([r, r, r - 0.5, r + 0.5])
    xs, ys = _apply(t.transform, cs, rs)
    x, y = _tx(t.crs, crs, xs.tolist(), ys.tolist())
    x, y = np.asarray(x, float), np.asarray(y, float)
    if crs.is_geographic:                       # a pixel across the antimeridian
        x = np.where(x - x[0] > 180.0, x - 360.0, np.where(x - x[0] < -180.0, x + 360.0, x))
    res = (max(abs(x[1] - x[0]), abs(x[3] - x[2])), max(abs(y[1] - y[0]), abs(y[3] - y[2])))
    if not (np.isfinite(res).all() and min(res) > 0):
        raise InputError(f"DEM tile cannot be located in {_crs_string(crs)}", str(t.path))
    return res


def _mosaic(tiles: list[_Tile], plan_crs: str, area) -> _Dem:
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
    _Dem
        The mosaic in metres, NaN where no tile has a valid value.

    Notes
    -----
    1. Lattice: the first tile's CRS and pixel origin, at the finest resolution of the tiles
       (per axis; a tile in another CRS counts with its pixel's extent in the first one's,
       :func:`_resolution_in`), so no tile is downsampled.
       A virtual raster on it spans every tile's footprint; the area's window on it is taken
       exactly as :func:`_window` takes one file's, so tiles cut from one DEM give that DEM's
       own window, pixel for pixel.
    2. A tile on the lattice (same CRS, north-up, same pixel size, whole-pixel offset) has its
       overlap with the window read and copied. Any other tile has its window of the mosaic
       read and reprojected with bilinear resampling (``rasterio.warp.reproject``); pixels
       whose bilinear support touches its nodata are nodata (as for one DEM), and the outer
       half pixel (support only on one side: GDAL extrapolates there) is kept apart as "rim".
    3. In mission order, each tile fills the mosaic pixels still without a value (the first
       valid value wins), then the rims fill what is left: a neighbour's real pixels always
       beat a reprojected tile's extrapolated edge, and abutting tiles leave no gap.
    4. Bounds: a reprojected tile's own pixels are bounded 3 × 3 (:func:`_pixel_bounds`)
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
        w = _window(area, plan_crs, vt, vshape, ref_crs, label)
        mt = vt * Affine.translation(w.col_off, w.row_off)
        shape = (int(w.height), int(w.width))
    if shape[0] * shape[1] > MAX_MOSAIC_PIXELS:
        raise InputError(f"the DEM tiles around the mission area make a mosaic of "
                         f"{shape[1]}x{shape[0]} pixels at the finest tile resolution (more than "
                         f"{MAX_MOSAIC_PIXELS:,}); resample the finest tiles or lower "
                         f"terrain.margin_m", label)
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
            arr, _, crs, band_unit = _read_band(t.path, what="DEM",
                                                window_for=lambda *_, w=win: w)
            arr, unit = _in_metres(arr, band_unit, crs, t.path)
            dst = mosaic[a0:a1, b0:b1]
            take = np.isnan(dst) & ~np.isnan(arr)
            dst[take] = arr[take]
        else:
            win = _window(_edges(mt, shape), ref_crs, t.transform, t.shape, t.crs, t.path,
                          required=False)
            if win is None:
                continue
            arr, tt, crs, band_unit = _read_band(t.path, what="DEM",
                                                 window_for=lambda *_, w=win: w)
            arr, unit = _in_metres(arr, band_unit, crs, t.path)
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
        lo_src, hi_src = _pixel_bounds(mosaic)
        lo_src, hi_src = np.fmin(lo_src, lo_m), np.fmax(hi_src, hi_m)
    read = tuple(read)
    log.info("DEM: %d tiles read and mosaicked (%s), %dx%d pixels", len(read),
             ", ".join(p.name for p in read), shape[1], shape[0])
    return _Dem(arr=mosaic, transform=mt, crs=ref_crs, plan_crs=plan_crs, area=area,
                unit=" and ".join(dict.fromkeys(units)), tiles=read,
                where=_tiles_label(read), name=f"{len(read)} DEM tiles", resampled=resampled,
                lo_src=lo_src, hi_src=hi_src)


def _lattice_offset(t: _Tile, crs, mt, rx: float, ry: float) -> tuple[int, int] | None:
    """(row, col) of a tile's first pixel on the mosaic lattice, or None if it is off it."""
    tr = t.transform
    if tr.b != 0 or tr.d != 0 or not _same_crs(t.crs, crs):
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
        return _reproject(a, transform, crs, dst_transform, shape, dst_crs,
                          resampling=resampling, fill=fill)

    bad = np.isnan(arr)
    vals = onto(arr, "bilinear", np.nan)
    ok = (~bad).astype(np.float64)
    if bad.any():
        vals[~(onto(ok, "bilinear", 0.0) >= 0.999)] = np.nan
    # a ring of invalid pixels around the window: support on it means the rim
    ring = np.pad(ok, 1, constant_values=0.0)
    inner = _reproject(ring, transform * Affine.translation(-1, -1), crs, dst_transform, shape,
                       dst_crs, resampling="bilinear", fill=0.0) >= 0.999
    inner &= ~np.isnan(vals)
    lo_t, hi_t = _pixel_bounds(arr)
    return vals, inner, onto(lo_t, "min", np.nan), onto(hi_t, "max", np.nan)


def _surface(height: np.ndarray, sea_level_m, name: str) -> tuple[np.ndarray, int]:
    height, raised = sea_surface(height, sea_level_m)
    if sea_level_m is not None:
        log.info("%s: %d of %d planning cells raised to the sea surface (%g m)", name, raised,
                 height.size, float(sea_level_m))
    return height, raised


def _sea(cfg) -> float | None:
    return None if cfg.sea_level_m is None else float(cfg.sea_level_m)


def _vertical_unit(band_unit, crs, path: Path) -> tuple[str, float, str]:
    """(unit name, metres per unit, where it was found) of a DEM's heights, or InputError."""
    import re

    band_unit = (band_unit or "").strip()
    if band_unit:
        known = _HEIGHT_UNITS.get(_unit_key(band_unit))
        if known is None:
            raise InputError(f"DEM heights are in unknown unit {band_unit!r} (expected metres, "
                             f"feet or US survey feet)", str(path))
        return known[0], known[1], f"band unit {band_unit!r}"
    wkt = crs.to_wkt() if crs is not None else ""
    cut = re.search(r"VERT(?:CRS|ICALCRS|_CS)\[", wkt)
    if cut:
        m = re.search(r'(?:LENGTHUNIT|UNIT)\["([^"]*)"(?:\s*,\s*([-+0-9.eE]+))?',
                      wkt[cut.end():])
        if m and m.group(1).strip():
            name = m.group(1).strip()
            known = _HEIGHT_UNITS.get(_unit_key(name))
            if known is not None:
                return known[0], known[1], f"vertical CRS unit {name!r}"
            # the CRS defines its unit by its factor: that is not an unknown unit
            try:
                factor = float(m.group(2)) if m.group(2) else math.nan
            except ValueError:
                factor = math.nan
            if math.isfinite(factor) and factor > 0:
                return name, factor, f"vertical CRS unit {name!r}"
            raise InputError(f"DEM heights are in unknown unit {name!r} (vertical CRS)",
                             str(path))
    return "metre", 1.0, "no unit given: metres"


def _unit_key(unit: str) -> str:
    """``"US survey foot"``, ``"us-ft"``, ``"foot_us"`` -> ``"ussurveyfoot"``, ``"usft"``, ..."""
    import re

    return re.sub(r"[\s_\-.()]", "", unit.lower())


# ---------------------------------------------------------------------------------------------
# helpers


def _open(path: Path, what: str):
    import rasterio
    from rasterio.errors import RasterioIOError

    if not path.is_file():
        raise InputError(f"{what} not found", str(path))
    try:
        return rasterio.open(path)
    except (RasterioIOError, OSError) as e:
        raise InputError(f"cannot read {what}: {str(e).splitlines()[0]}", str(path)) from None


def _read_band(path: Path, *, what: str, window_for=None):
    """Band 1 as float64 (row, col) with nodata as NaN, its transform, CRS and unit type.

    ``window_for(transform, (rows, cols), crs)`` may return a rasterio Window to read only part.
    """
    from rasterio.errors import RasterioError

    with _open(path, what) as src:
        if src.crs is None:
            raise InputError(f"{what} has no CRS (georeference it, e.g. gdal_edit.py -a_srs)",
                             str(path))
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


def _window(area, area_crs, transform, shape, src_crs, where, *, required: bool = True):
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
    x, y = _edge_points(from_bounds(*area, 1, 1), (1, 1), area_crs, src_crs, centres=False)
    if src_crs.is_geographic and _edges(transform, shape)[2] > 180.0:
        x = np.where(x < 0.0, x + 360.0, x)         # a 0-360 DEM
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        if not required:
            return None
        raise InputError("the mission area cannot be located on the DEM", str(where))
    inv = ~transform
    c, r = _apply(inv, x[ok], y[ok])
    c0 = max(0, int(math.floor(c.min())) - 3)
    c1 = min(cols, int(math.ceil(c.max())) + 3)
    r0 = max(0, int(math.floor(r.min())) - 3)
    r1 = min(rows, int(math.ceil(r.max())) + 3)
    if not required and (c1 <= c0 or r1 <= r0):
        return None
    if required and (c1 - c0 < 2 or r1 - r0 < 2):
        raise InputError("the mission area does not overlap the DEM", str(where))
    return Window(c0, r0, c1 - c0, r1 - r0)


def _apply(transform, col, row):
    """Pixel (col, row) -> CRS (x, y) for scalars or arrays (affine's ``*`` is deprecated)."""
    col = np.asarray(col, float)
    row = np.asarray(row, float)
    return (transform.a * col + transform.b * row + transform.c,
            transform.d * col + transform.e * row + transform.f)


def _is_geographic(crs) -> bool:
    from rasterio.crs import CRS

    try:
        return bool(CRS.from_user_input(crs).is_geographic)
    except Exception:  # noqa: BLE001 - rasterio raises several kinds for unknown CRS strings
        raise InputError(f"unknown CRS {crs!r}") from None


def _same_crs(a, b) -> bool:
    from rasterio.crs import CRS

    a, b = CRS.from_user_input(a), CRS.from_user_input(b)
    return a == b or _crs_string(a) == _crs_string(b)     # compound vs its horizontal part


def _crs_string(crs) -> str:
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
        codes = re.findall(r'(?:AUTHORITY|ID)\["EPSG",\s*"?(\d+)"?\]', wkt[:cut.start()])
        if codes:
            return f"EPSG:{codes[-1]}"
    return wkt


def _planning_crs(override, src_crs, transform, shape, path: Path) -> str:
    if override:
        return _checked_override(override)
    if src_crs.is_projected:
        units = (src_crs.linear_units or "").lower()
        if units in _METRES:
            return _crs_string(src_crs)
    lon, lat = _centre_lonlat(transform, shape, src_crs)
    return utm_crs_for(lon, lat)


def check_crs(value: str, where: str):
    """The rasterio CRS for a mission's CRS string; InputError naming ``where`` if unknown."""
    from rasterio.crs import CRS

    try:
        return CRS.from_user_input(value)
    except Exception:  # noqa: BLE001 - rasterio raises several kinds for unknown CRS strings
        raise InputError(f"unknown CRS {value!r}", where) from None


def _checked_override(override: str) -> str:
    c = check_crs(override, "terrain.crs")
    units = (c.linear_units or "").lower()
    if not c.is_projected or units not in _METRES:
        raise InputError(f"planning CRS must be projected in metres (got {override})",
                         "terrain.crs")
    return override


def _vertical_datum(crs) -> str:
    """Name of the vertical CRS of a compound CRS, else a generic label."""
    import re

    m = re.search(r'VERT(?:CRS|_CS)\["([^"]+)"', crs.to_wkt())
    return f"{m.group(1)} (DEM's vertical CRS)" if m else "DEM vertical datum"


def _centre_lonlat(transform, shape, crs) -> tuple[float, float]:
    from rasterio.warp import transform as _tx

    rows, cols = shape
    cx, cy = _apply(transform, cols / 2.0, rows / 2.0)
    if crs.is_geographic:
        return float(cx), float(cy)
    (lon,), (lat,) = _tx(crs, "EPSG:4326", [cx], [cy])
    return float(lon), float(lat)


def _edges(transform, shape) -> tuple[float, float, float, float]:
    rows, cols = shape
    x0, y0 = _apply(transform, 0.0, 0.0)
    x1, y1 = _apply(transform, cols, rows)
    return min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1)


def _edge_points(transform, shape, src_crs, dst_crs, *, centres: bool):
    """The raster outline (pixel edges or outermost pixel centres) transformed, densified."""
    from rasterio.warp import transform as _tx

    rows, cols = shape
    h = 0.5 if centres else 0.0
    t = np.linspace(0.0, 1.0, _DENSIFY)
    c0, c1 = h, cols - h
    r0, r1 = h, rows - h
    cs = np.concatenate([c0 + 0 * t, c1 + 0 * t, c0 + (c1 - c0) * t, c0 + (c1 - c0) * t])
    rs = np.concatenate([r0 + (r1 - r0) * t, r0 + (r1 - r0) * t, r0 + 0 * t, r1 + 0 * t])
    xs, ys = _apply(transform, cs, rs)
    x, y = _tx(src_crs, dst_crs, np.asarray(xs).tolist(), np.asarray(ys).tolist())
    return np.asarray(x, float), np.asarray(y, float)


def _inner_bounds(transform, shape, src_crs, dst_crs):
    """Axis-aligned rectangle inside the footprint of the outermost pixel centres."""
    x, y = _edge_points(transform, shape, src_crs, dst_crs, centres=True)
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise InputError(f"raster footprint cannot be transformed to {dst_crs}")
    n = _DENSIFY
    left, right, top_or_bottom_a, top_or_bottom_b = x[:n], x[n:2 * n], y[2 * n:3 * n], y[3 * n:]
    # rows r0 / r1: which is north depends on the sign of transform.e
    ya, yb = top_or_bottom_a, top_or_bottom_b
    if ya.mean() > yb.mean():
        top, bottom = ya, yb
    else:
        top, bottom = yb, ya
    if left.mean() > right.mean():
        left, right = right, left
    return float(left.max()), float(bottom.max()), float(right.min()), float(top.min())


def _outer_bounds(transform, shape, src_crs, dst_crs):
    x, y = _edge_points(transform, shape, src_crs, dst_crs, centres=False)
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        return (math.inf, math.inf, -math.inf, -math.inf)
    return float(x[ok].min()), float(y[ok].min()), float(x[ok].max()), float(y[ok].max())


def _pixel_size_m(transform, shape, crs) -> float:
    """Geometric-mean pixel size in metres (at the raster centre for geographic rasters)."""
    px = math.hypot(transform.a, transform.d)
    py = math.hypot(transform.b, transform.e)
    if crs.is_geographic:
        _, lat = _centre_lonlat(transform, shape, crs)
        return math.sqrt(px * 111320.0 * math.cos(math.radians(lat)) * py * 111320.0)
    return math.sqrt(px * py)


def _extent_in(extent_lonlat, dst_crs, margin_m: float):
    lon_min, lat_min, lon_max, lat_max = (float(v) for v in extent_lonlat)
    if not (lon_max > lon_min and lat_max > lat_min):
        raise InputError(f"empty mission extent {tuple(extent_lonlat)}")
    from rasterio.transform import from_bounds

    # a 1-pixel "raster" over the box, to reuse the densified outline
    t = from_bounds(lon_min, lat_min, lon_max, lat_max, 1, 1)
    from rasterio.crs import CRS

    x, y = _edge_points(t, (1, 1), CRS.from_epsg(4326), dst_crs, centres=False)
    return (float(x.min()) - margin_m, float(y.min()) - margin_m, float(x.max()) + margin_m,
            float(y.max()) + margin_m)


def _warp_to_grid(arr, transform, src_crs, grid, *, resampling: str, fill: float) -> np.ndarray:
    """Reproject a (row, col) array onto ``grid``; returns (nx, ny) float64, ``[ix, iy]``."""
    from rasterio.transform import from_origin

    xmin, _, _, ymax = grid.bounds
    dst = _reproject(arr, transform, src_crs, from_origin(xmin, ymax, grid.cell, grid.cell),
                     (grid.ny, grid.nx), grid.crs, resampling=resampling, fill=fill)
    # dst row 0 is the northern row: flip rows so the second axis runs north, then transpose
    return np.ascontiguousarray(dst[::-1, :].T)


def _reproject(arr, transform, src_crs, dst_transform, shape, dst_crs, *, resampling: str,
               fill: float) -> np.ndarray:
    """Reproject a (row, col) array onto a raster lattice; NaN in ``arr`` is nodata.

    Returns (rows, cols) = ``shape``, float64, ``fill`` where nothing lands."""
    from rasterio.enums import Resampling
    from rasterio.warp import reproject

    dst = np.full(shape, fill, dtype=np.float64)
    reproject(source=np.ascontiguousarray(arr, dtype=np.float64), destination=dst,
              src_transform=transform, src_crs=src_crs, dst_transform=dst_transform,
              dst_crs=dst_crs, src_nodata=np.nan, dst_nodata=fill if np.isnan(fill) else None,
              resampling=getattr(Resampling, resampling))
    return dst


def _fill_holes(height: np.ndarray, grid, area, where: str, name: str, *,
                tiled: bool = False) -> np.ndarray:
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
            in_area = ((xx >= area[0]) & (xx <= area[2]) & (yy >= area[1]) & (yy <= area[3]))
            inside = [k for k in big if (in_area & (labels == k)).any()]
        if inside:
            k = max(inside, key=lambda k: sizes[k])
            ii, jj = np.nonzero(labels == k)
            x, y = grid.ij_to_xy(ii.mean(), jj.mean())
            what = "DEM tiles leave a nodata hole (or gap)" if tiled else "DEM has a nodata hole"
            raise InputError(f"{what} of {sizes[k]} cells (> {MAX_HOLE_CELLS}) around "
                             f"x={float(x):.0f}, y={float(y):.0f} in the mission area", where)
        log.warning("%s: filling %d large nodata hole(s) outside the mission area", name,
                    len(big))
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
    a = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                   shape=(n, n)).tocsr()
    out = height.copy()
    out[ii, jj] = spsolve(a, rhs)
    return out


def _flat_terrain(cfg, extent_lonlat) -> Terrain:
    if extent_lonlat is None:
        raise InputError("a flat surface needs the extent of the probability input",
                         "terrain.flat")
    lon_min, lat_min, lon_max, lat_max = (float(v) for v in extent_lonlat)
    if cfg.crs:
        crs = _checked_override(cfg.crs)
    else:
        crs = utm_crs_for(0.5 * (lon_min + lon_max), 0.5 * (lat_min + lat_max))
    xmin, ymin, xmax, ymax = _extent_in(extent_lonlat, crs, float(cfg.margin_m))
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
    return Terrain(grid=grid, height=height, vertical_datum="mean sea level (flat surface)",
                   source=None, sea_level_m=_sea(cfg), sea_cells=raised)
