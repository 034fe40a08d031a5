"""The terrain value: surface heights on the planning grid (:class:`Terrain`).

The DEM (or a flat surface) is read onto the metric planning grid by
:func:`fm2plan.inputs.dem.load_terrain` (see :mod:`fm2plan.core.model` for the ``[ix, iy]`` array
convention); :class:`Terrain` gives the heights of that surface at metric points by bilinear
interpolation and converts metric x/y to lon/lat and back. :func:`sea_surface` raises heights to
the sea level, for the reader and for :meth:`Terrain.from_array` alike.

rasterio is imported inside the lon/lat conversions only: this module is importable without it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from fm2plan.core.gridops import bilinear
from fm2plan.core.model import Grid

__all__ = ["Terrain", "sea_surface"]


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
        exact minimum and maximum of that bilinear surface over the square's footprint in the
        DEM (:func:`fm2plan.inputs.dem.surface_bounds`; for a mosaic of reprojected tiles, the
        source pixels within one pixel of it). None: the planning surface is the DEM's own (an
        aligned copy, a flat surface, an array).
    tiles : tuple of Path
        The DEM files read, in mission order: the one file, or the tiles that intersect the
        mission area (the others are not read); empty for a flat surface or an array.
    seabed : ndarray, shape (nx, ny), float64, or None
        The DEM itself at cell centres (the seabed under the sea surface, the ground on land),
        metres, when kept for a surface leader's planning (``load_terrain(keep_seabed=True)``);
        None otherwise.
    seabed_hi : ndarray, shape (nx, ny), float64, or None
        The highest the DEM's own surface is over each cell's square (``height_hi`` before the
        sea raised it), with ``seabed`` when the grid resamples the DEM; None otherwise.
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
    seabed: np.ndarray | None = None
    seabed_hi: np.ndarray | None = None

    @property
    def crs(self) -> str:
        """The planning CRS (the grid's)."""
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
        if c is not None:  # a flat surface (the open sea): no interpolation to do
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
    def from_array(
        cls,
        height: np.ndarray,
        grid: Grid,
        *,
        vertical_datum: str = "synthetic",
        source: Path | None = None,
        sea_level_m: float | None = None,
    ) -> Terrain:
        """Wrap an (nx, ny) height array already on ``grid`` (tests, synthetic terrain).

        Parameters
        ----------
        height : array_like, shape (nx, ny), float, metres
            Ground (or seabed) altitude at cell centres, ``[ix, iy]``.
        grid : Grid
        vertical_datum : str
        source : Path, optional
        sea_level_m : float, optional
            Raise the surface to this sea level, metres, as
            :func:`fm2plan.inputs.dem.load_terrain` does; None
            (the default) keeps ``height`` as given.
        """
        h = np.ascontiguousarray(height, dtype=np.float64)
        if h.shape != grid.shape:
            raise ValueError(f"height shape {h.shape} != grid shape {grid.shape}")
        h, n = sea_surface(h, sea_level_m)
        return cls(
            grid=grid,
            height=h,
            vertical_datum=vertical_datum,
            source=source,
            sea_level_m=None if sea_level_m is None else float(sea_level_m),
            sea_cells=n,
        )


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
