"""Terrain: the only module that opens rasters (rasterio).

A DEM in any CRS is reprojected once onto the metric planning grid (see :mod:`fm2plan.model` for
the ``[ix, iy]`` array convention), its heights converted to metres and raised to the sea surface.
:class:`Terrain` gives heights of that surface at metric points by bilinear interpolation and
converts metric x/y to lon/lat and back.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InputError
from .gridops import bilinear
from .model import Grid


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
        The DEM file, or None for a flat surface.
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
        return bilinear(self.height, fi, fj)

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
        from .gridops import nearest

        fi, fj = self.grid.xy_to_ij(x, y)
        i = np.clip(nearest(fi), 0, self.grid.nx - 1).astype(np.intp)
        j = np.clip(nearest(fj), 0, self.grid.ny - 1).astype(np.intp)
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
# reading DEMs and probability rasters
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
        ``dem`` (a GeoTIFF in any CRS) or ``flat`` (a constant altitude, metres), ``cell_m``,
        ``crs`` (planning CRS override) and ``margin_m``.
    extent_lonlat : tuple of 4 float, optional
        ``(lon_min, lat_min, lon_max, lat_max)`` of the mission area, degrees (see
        :func:`probability_extent_lonlat`). Required for a flat surface. With a DEM only the
        window covering this extent plus ``cfg.margin_m`` is read, the planning grid is clipped
        to it (never beyond the DEM), and only holes inside that area are errors.

    Returns
    -------
    Terrain
        ``height`` is the surface, (nx, ny) float64, metres, indexed ``[ix, iy]`` (x east,
        y north), cell ``(ix, iy)`` centred at ``(x0 + ix*cell, y0 + iy*cell)``;
        ``sea_level_m``, ``sea_cells`` and ``vertical_unit`` say how it was made.

    Raises
    ------
    InputError
        The DEM is missing or unreadable, has no CRS, its heights are in an unknown unit, it
        does not overlap the mission area, or the area touches a nodata hole larger than
        :data:`MAX_HOLE_CELLS` cells.

    Notes
    -----
    1. Planning CRS: ``cfg.crs`` if given; else the DEM's own CRS if it is projected in metres;
       else the UTM zone of the DEM's centre (:func:`utm_crs_for`).
    2. Grid: the largest axis-aligned rectangle of whole cells inside the DEM footprint (the
       region between its outermost pixel centres, densified and transformed to the planning
       CRS). A projected DEM read in its own CRS keeps its own pixel edges as grid origin, so a
       DEM whose pixel size equals ``cell_m`` is copied without resampling.
    3. The DEM is reprojected once with bilinear resampling (``rasterio.warp.reproject``).
       Nodata and NaN pixels are holes; a grid cell whose bilinear support touches one is a
       hole too (found by warping the validity mask the same way).
    4. Holes on the grid are labelled as 8-connected regions. A region larger than
       :data:`MAX_HOLE_CELLS` cells inside the mission area (the whole grid when no extent is
       given) raises InputError. The others are filled by harmonic interpolation: the discrete
       Laplace equation (each hole cell = mean of its 4-neighbours) solved with the valid cells
       as boundary values, which reproduces planes exactly and is smooth elsewhere.
    5. Rows of a north-up raster run south; the result is flipped to ``[ix, iy]``.
    6. Vertical unit (:func:`dem_vertical_unit`): the band's unit type, else the unit of the
       vertical part of a compound CRS, else metres. Feet (0.3048 m) and US survey feet
       (1200/3937 m) (also dm, cm, mm) are converted to metres when the band is read; a
       vertical CRS unit of another name is converted by the factor its WKT gives; any other
       band unit raises InputError.
    7. Surface: after hole filling, heights below ``cfg.sea_level_m`` (metres, in the DEM's
       vertical datum; default 0) are raised to it, so that a coastal DEM holding bathymetry
       gives the sea surface, not the seabed (:func:`sea_surface`). ``sea_level_m: None`` keeps
       the DEM as it is (inland depressions below sea level, e.g. the Dead Sea). Over
       ellipsoidal heights the sea is at the local geoid height, not at 0: set it. A flat
       surface below the sea level is raised the same way.
    """
    if cfg.flat is not None:
        return _flat_terrain(cfg, extent_lonlat)
    if cfg.dem is None:
        raise InputError("terrain needs a DEM file or a flat altitude", "terrain")
    path = Path(cfg.dem)
    cell = float(cfg.cell_m)
    plan = {}

    def window_for(transform, shape, crs):
        # the planning CRS comes from the whole DEM; with a mission area only its window is read
        plan["crs"] = _planning_crs(cfg.crs, crs, transform, shape, path)
        if extent_lonlat is None:
            return None
        plan["area"] = _extent_in(extent_lonlat, plan["crs"], float(cfg.margin_m))
        return _window(plan["area"], plan["crs"], transform, shape, crs, path)

    arr, transform, src_crs, band_unit = _read_band(path, what="DEM", window_for=window_for)
    unit, factor, found = _vertical_unit(band_unit, src_crs, path)
    if factor != 1.0:
        log.info("%s: heights in %s (%s), converted to metres", path.name, unit, found)
        arr = arr * factor
    dst_crs = plan["crs"]
    arr = np.where(np.isfinite(arr), arr, np.nan)
    if np.isnan(arr).all():
        raise InputError("DEM holds only nodata" + (" in the mission area" if extent_lonlat
                                                    else ""), str(path))
    same = _same_crs(src_crs, dst_crs) and transform.b == 0 and transform.d == 0
    if same:
        # pixel edges of the DEM itself: an aligned copy when its pixel size is cell_m
        xmin, ymin, xmax, ymax = _edges(transform, arr.shape)
    else:
        xmin, ymin, xmax, ymax = _inner_bounds(transform, arr.shape, src_crs, dst_crs)
    area = plan.get("area")
    if area is not None:
        cxmin, cymin, cxmax, cymax = area
        if cxmin >= xmax or cxmax <= xmin or cymin >= ymax or cymax <= ymin:
            raise InputError("the mission area does not overlap the DEM", str(path))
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
                         str(path))
    _check_grid_size(nx, ny, cell, str(path))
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
    height = _fill_holes(height, grid, area, path)
    log.info("terrain %s: %dx%d cells of %g m in %s, heights %.0f..%.0f m", path.name, nx, ny,
             cell, dst_crs, float(height.min()), float(height.max()))
    lo = hi = None
    if not (same and math.isclose(abs(transform.a), cell) and math.isclose(abs(transform.e), cell)):
        lo, hi = _source_bounds(arr, transform, src_crs, grid, height)
    height, raised = _surface(height, cfg.sea_level_m, path.name)
    if lo is not None:
        lo, _ = sea_surface(lo, cfg.sea_level_m)
        hi, _ = sea_surface(hi, cfg.sea_level_m)
    return Terrain(grid=grid, height=height, vertical_datum=_vertical_datum(src_crs), source=path,
                   sea_level_m=_sea(cfg), sea_cells=raised, vertical_unit=unit, height_lo=lo,
                   height_hi=hi)


def _source_bounds(arr, transform, src_crs, grid, height) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest DEM pixel within one pixel of each planning cell's footprint.

    The DEM's bilinear surface at a point is a mix of the four pixels around it, all within one
    pixel of the point: a 3 × 3 minimum / maximum filter of the pixels, reprojected with GDAL's
    ``min`` / ``max`` resampling (every source pixel touching the cell), bounds it over the cell.
    Nodata pixels are left out (the filled holes' heights are in ``height``)."""
    from scipy.ndimage import maximum_filter, minimum_filter

    bad = np.isnan(arr)
    hi_src = maximum_filter(np.where(bad, -np.inf, arr), size=3, mode="nearest")
    lo_src = minimum_filter(np.where(bad, np.inf, arr), size=3, mode="nearest")
    hi_src = np.where(np.isfinite(hi_src), hi_src, np.nan)
    lo_src = np.where(np.isfinite(lo_src), lo_src, np.nan)
    hi = _warp_to_grid(hi_src, transform, src_crs, grid, resampling="max", fill=np.nan)
    lo = _warp_to_grid(lo_src, transform, src_crs, grid, resampling="min", fill=np.nan)
    return np.fmin(lo, height), np.fmax(hi, height)


def dem_vertical_unit(path) -> str:
    """The unit a DEM's heights are stored in, from its header only (no band is read).

    Parameters
    ----------
    path : str or Path
        The DEM (GeoTIFF or any raster GDAL opens).

    Returns
    -------
    str
        ``"metre"``, ``"foot"``, ``"US survey foot"``, ``"decimetre"``, ``"centimetre"`` or
        ``"millimetre"`` (or the name a compound CRS gives a unit with its own factor).

    Raises
    ------
    InputError
        The file is missing or unreadable, or its unit is unknown (file and unit named).

    Notes
    -----
    The band's unit type (GDAL ``GetUnitType``; GDAL reports a GeoTIFF's vertical CRS unit
    there too) comes first; when it is empty, the vertical part of a compound CRS (its WKT
    ``UNIT``/``LENGTHUNIT``); when there is neither, metres.
    """
    path = Path(path)
    with _open(path, "DEM") as src:
        band_unit = src.units[0] if src.units else None
        return _vertical_unit(band_unit, src.crs, path)[0]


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


def read_probability_raster(path, grid) -> np.ndarray:
    """Read a probability-of-containment raster onto the planning grid.

    Parameters
    ----------
    path : str or Path
        GeoTIFF, any CRS (including 0–360 longitudes), any scale (probabilities, percent,
        0–255, counts); band 1 is used.
    grid : Grid
        The planning grid.

    Returns
    -------
    ndarray, shape (nx, ny), float64
        Probability mass per planning cell, ``[ix, iy]``, non-negative, summing to 1.

    Raises
    ------
    InputError
        Missing or unreadable file, no CRS, a negative value, no overlap with the grid, or no
        positive mass on it.

    Notes
    -----
    1. Nodata and NaN become 0; a negative value (other than nodata) is an error: a probability
       cannot be negative, and clipping it silently would hide a wrong file or nodata value.
    2. Values are taken as probability *per source pixel*. For a geographic raster, pixel area
       shrinks with cos(latitude), so values are divided by cos(latitude) first to get a
       quantity proportional to density.
    3. Reprojection onto the grid: ``average`` when the source pixels are less than half a
       planning cell (downsampling), else ``bilinear``; outside the raster the grid gets 0.
    4. Normalised to sum 1 on the grid (mass outside the grid is dropped; the dropped share is
       logged when it is over 1%).
    """
    path = Path(path)
    arr, transform, src_crs, _ = _read_band(path, what="probability raster")
    valid = arr[~np.isnan(arr)]
    if valid.size and valid.min() < 0:
        raise InputError(f"probability raster has negative values (min {float(valid.min()):g})",
                         str(path))
    arr = np.where(np.isfinite(arr) & (arr > 0), arr, 0.0)
    if not (arr > 0).any():
        raise InputError("probability raster has no positive value", str(path))
    rows = arr.shape[0]
    if src_crs.is_geographic:
        lat = transform.f + transform.e * (np.arange(rows) + 0.5)
        coslat = np.cos(np.radians(np.clip(lat, -89.9, 89.9)))
        arr = arr / coslat[:, None]
    px_m = _pixel_size_m(transform, arr.shape, src_crs)
    gxmin, gymin, gxmax, gymax = grid.bounds
    sxmin, symin, sxmax, symax = _outer_bounds(transform, arr.shape, src_crs, grid.crs)
    if sxmin >= gxmax or sxmax <= gxmin or symin >= gymax or symax <= gymin:
        raise InputError("probability raster does not overlap the planning grid", str(path))
    method = "average" if px_m < 0.5 * grid.cell else "bilinear"
    prob = _warp_to_grid(arr, transform, src_crs, grid, resampling=method, fill=0.0)
    prob = np.where(np.isfinite(prob) & (prob > 0), prob, 0.0)
    total = prob.sum()
    if not total > 0:
        raise InputError("probability raster has no positive mass on the planning grid", str(path))
    # share of the raster's own mass that fell outside the grid (in density × area units)
    src_mass = arr.sum() * px_m * px_m
    kept = total * grid.cell_area
    if src_mass > 0 and kept < 0.99 * src_mass:
        log.warning("%s: about %.0f%% of the probability lies outside the planning grid",
                    path.name, 100.0 * (1.0 - kept / src_mass))
    return prob / total


def read_samples(path, crs, terrain, *, return_weights: bool = False):
    """Read probability samples (e.g. drift-model particles) as metric points.

    Parameters
    ----------
    path : str or Path
        CSV with a header row. Columns ``lon,lat`` (degrees; in ``crs`` if it is geographic,
        else EPSG:4326) or ``x,y`` (in ``crs``), optionally ``weight`` (> 0). Other columns are
        ignored; blank lines and lines starting with ``#`` are skipped.
    crs : str
        CRS of ``x,y`` columns (``probability.samples_crs``).
    terrain : Terrain
        Its planning CRS is the target frame.
    return_weights : bool
        Also return the weights (ones when there is no ``weight`` column).

    Returns
    -------
    xy : ndarray, shape (n, 2), float64
        Points in the planning CRS, metres.
    weights : ndarray, shape (n,), float64
        Only with ``return_weights``.

    Raises
    ------
    InputError
        Missing/unreadable file, no usable header, or a bad row (file and line are named).
    """
    a, b, w, kind = _read_sample_table(Path(path))
    src = _samples_crs(kind, crs)
    from rasterio.warp import transform as _tx

    if kind == "lonlat":
        a = np.where(a > 180.0, a - 360.0, a)
    x, y = _tx(src, terrain.grid.crs, a.tolist(), b.tolist())
    xy = np.column_stack([np.asarray(x, float), np.asarray(y, float)])
    if not np.isfinite(xy).all():
        raise InputError(f"samples cannot be transformed to {terrain.grid.crs}", str(path))
    outside = int((~terrain.grid.contains(xy[:, 0], xy[:, 1])).sum())
    if outside:
        log.warning("%s: %d of %d samples lie outside the planning grid", Path(path).name,
                    outside, len(xy))
    return (xy, w) if return_weights else xy


def probability_extent_lonlat(prob_cfg) -> tuple[float, float, float, float]:
    """Lon/lat box of a probability input (sizes a flat-surface grid).

    Parameters
    ----------
    prob_cfg : fm2plan.mission.ProbabilityConfig

    Returns
    -------
    (lon_min, lat_min, lon_max, lat_max) : tuple of float, degrees
        Raster: its bounds (densified edges). Samples: their bounding box. Gaussians: the bounding
        boxes of each component's 4-sigma ellipse (metres turned to degrees at the mean:
        1° latitude = 111 320 m, 1° longitude = 111 320·cos(lat) m). Longitudes are −180..180 unless the input's lie
        beyond 180 (0–360 inputs keep their convention).
    """
    from rasterio.warp import transform as _tx

    if prob_cfg.raster is not None:
        path = Path(prob_cfg.raster)
        with _open(path, "probability raster") as src:
            if src.crs is None:
                raise InputError("probability raster has no CRS", str(path))
            lon, lat = _edge_points(src.transform, (src.height, src.width), src.crs,
                                    "EPSG:4326", centres=False)
            if src.crs.is_geographic and src.bounds.right > 180.0:
                lon = np.where(lon < 0.0, lon + 360.0, lon)
        return _box(lon, lat)
    if prob_cfg.samples is not None:
        a, b, _, kind = _read_sample_table(Path(prob_cfg.samples))
        src = _samples_crs(kind, prob_cfg.samples_crs)
        if kind == "lonlat" and _is_geographic(src):
            return _box(a, b)
        lon, lat = _tx(src, "EPSG:4326", a.tolist(), b.tolist())
        return _box(np.asarray(lon), np.asarray(lat))
    if prob_cfg.gaussians:
        lons, lats = [], []
        crs = prob_cfg.gaussians_crs
        for g in prob_cfg.gaussians:
            mx, my = g.mean
            if not _is_geographic(crs):
                (mx,), (my,) = _tx(crs, "EPSG:4326", [mx], [my])
            # half-sizes of the 4-sigma ellipse's bounding box, metres (east, north)
            s1, s2 = g.sigma_m
            a = math.radians(g.angle_deg)
            rx = 4.0 * math.hypot(s1 * math.cos(a), s2 * math.sin(a))
            ry = 4.0 * math.hypot(s1 * math.sin(a), s2 * math.cos(a))
            dlat = ry / 111320.0
            dlon = rx / (111320.0 * max(math.cos(math.radians(my)), 1e-3))
            lons += [mx - dlon, mx + dlon]
            lats += [my - dlat, my + dlat]
        return _box(np.asarray(lons), np.clip(np.asarray(lats), -90.0, 90.0))
    raise InputError("probability needs a raster, gaussians or samples", "probability")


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


def _window(area, area_crs, transform, shape, src_crs, path: Path):
    """The source window (whole pixels, padded by 3) that covers a metric box, or InputError."""
    from rasterio.transform import from_bounds
    from rasterio.windows import Window

    rows, cols = shape
    x, y = _edge_points(from_bounds(*area, 1, 1), (1, 1), area_crs, src_crs, centres=False)
    if src_crs.is_geographic and _edges(transform, shape)[2] > 180.0:
        x = np.where(x < 0.0, x + 360.0, x)         # a 0-360 DEM
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.any():
        raise InputError("the mission area cannot be located on the DEM", str(path))
    inv = ~transform
    c, r = _apply(inv, x[ok], y[ok])
    c0 = max(0, int(math.floor(c.min())) - 3)
    c1 = min(cols, int(math.ceil(c.max())) + 3)
    r0 = max(0, int(math.floor(r.min())) - 3)
    r1 = min(rows, int(math.ceil(r.max())) + 3)
    if c1 - c0 < 2 or r1 - r0 < 2:
        raise InputError("the mission area does not overlap the DEM", str(path))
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
    from rasterio.enums import Resampling
    from rasterio.transform import from_origin
    from rasterio.warp import reproject

    xmin, _, _, ymax = grid.bounds
    dst = np.full((grid.ny, grid.nx), fill, dtype=np.float64)
    reproject(source=np.ascontiguousarray(arr, dtype=np.float64), destination=dst,
              src_transform=transform, src_crs=src_crs,
              dst_transform=from_origin(xmin, ymax, grid.cell, grid.cell), dst_crs=grid.crs,
              src_nodata=np.nan, dst_nodata=fill if np.isnan(fill) else None,
              resampling=getattr(Resampling, resampling))
    # dst row 0 is the northern row: flip rows so the second axis runs north, then transpose
    return np.ascontiguousarray(dst[::-1, :].T)


def _fill_holes(height: np.ndarray, grid, area, path: Path) -> np.ndarray:
    """Fill NaN holes harmonically; a large hole in ``area`` raises InputError."""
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
            raise InputError(f"DEM has a nodata hole of {sizes[k]} cells (> {MAX_HOLE_CELLS}) "
                             f"around x={float(x):.0f}, y={float(y):.0f} in the mission area",
                             str(path))
        log.warning("%s: filling %d large nodata hole(s) outside the mission area", path.name,
                    len(big))
    log.info("%s: filling %d nodata cell(s) from their neighbours", path.name, int(hole.sum()))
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


def _read_sample_table(path: Path):
    """CSV -> (a, b, weights, kind) with kind ``lonlat`` or ``xy``."""
    import csv

    if not path.is_file():
        raise InputError("samples file not found", str(path))
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read samples: {e}", str(path)) from None
    rows = [(i + 1, r) for i, r in enumerate(csv.reader(text.splitlines()))]
    rows = [(n, r) for n, r in rows if r and any(c.strip() for c in r)
            and not r[0].lstrip().startswith("#")]
    if not rows:
        raise InputError("samples file is empty", str(path))
    hline, header = rows[0]
    names = [c.strip().lower() for c in header]
    if "lon" in names and "lat" in names:
        kind, ka, kb = "lonlat", names.index("lon"), names.index("lat")
    elif "x" in names and "y" in names:
        kind, ka, kb = "xy", names.index("x"), names.index("y")
    else:
        raise InputError(f"line {hline}: header needs columns lon,lat or x,y (got "
                         f"{','.join(names)})", str(path))
    kw = names.index("weight") if "weight" in names else None
    a, b, w = [], [], []
    for n, r in rows[1:]:
        try:
            va = float(r[ka])
            vb = float(r[kb])
            vw = float(r[kw]) if kw is not None else 1.0
        except (IndexError, ValueError):
            raise InputError(f"line {n}: expected numbers in columns "
                             f"{names[ka]},{names[kb]}{',weight' if kw is not None else ''}",
                             str(path)) from None
        if not (math.isfinite(va) and math.isfinite(vb) and math.isfinite(vw)):
            raise InputError(f"line {n}: values must be finite", str(path))
        if kind == "lonlat" and not (-90.0 <= vb <= 90.0 and -180.0 <= va <= 360.0):
            raise InputError(f"line {n}: lon/lat out of range ({va}, {vb})", str(path))
        if vw <= 0:
            raise InputError(f"line {n}: weight must be > 0", str(path))
        a.append(va)
        b.append(vb)
        w.append(vw)
    if not a:
        raise InputError("samples file has a header but no rows", str(path))
    return np.asarray(a), np.asarray(b), np.asarray(w), kind


def _samples_crs(kind: str, crs) -> str:
    if kind == "lonlat":
        return crs if crs and _is_geographic(crs) else "EPSG:4326"
    return crs


def _box(lon, lat) -> tuple[float, float, float, float]:
    lon = np.asarray(lon, float)
    lat = np.asarray(lat, float)
    ok = np.isfinite(lon) & np.isfinite(lat)
    if not ok.any():
        raise InputError("probability input has no finite coordinates")
    return (float(lon[ok].min()), float(lat[ok].min()), float(lon[ok].max()),
            float(lat[ok].max()))
