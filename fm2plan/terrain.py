"""Terrain: the only module that opens rasters (rasterio).

A DEM in any CRS is reprojected once onto the metric planning grid (see :mod:`fm2plan.model` for
the ``[ix, iy]`` array convention). :class:`Terrain` gives heights at metric points by bilinear
interpolation and converts metric x/y to lon/lat and back.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .model import Grid


@dataclass(frozen=True)
class Terrain:
    """Ground heights on the planning grid.

    Parameters
    ----------
    grid : Grid
        The metric planning grid.
    height : ndarray, shape (nx, ny), float64
        Ground altitude at cell centres, metres, in the DEM's vertical datum.
    vertical_datum : str
        What the altitudes are relative to (``"EGM96 geoid (DEM's datum)"``, ``"mean sea level"``).
    source : Path or None
        The DEM file, or None for a flat surface.
    """

    grid: Grid
    height: np.ndarray
    vertical_datum: str = "DEM vertical datum"
    source: Path | None = None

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
        fi, fj = np.broadcast_arrays(fi, fj)
        nx, ny = self.height.shape
        fi = np.clip(fi, 0.0, nx - 1.0)
        fj = np.clip(fj, 0.0, ny - 1.0)
        i0 = np.minimum(np.floor(fi).astype(np.intp), max(nx - 2, 0))
        j0 = np.minimum(np.floor(fj).astype(np.intp), max(ny - 2, 0))
        i1 = np.minimum(i0 + 1, nx - 1)
        j1 = np.minimum(j0 + 1, ny - 1)
        a = fi - i0
        b = fj - j0
        h = self.height
        return ((1 - a) * (1 - b) * h[i0, j0] + a * (1 - b) * h[i1, j0]
                + (1 - a) * b * h[i0, j1] + a * b * h[i1, j1])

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
                   source: Path | None = None) -> "Terrain":
        """Wrap an (nx, ny) height array already on ``grid`` (tests, synthetic terrain)."""
        h = np.ascontiguousarray(height, dtype=np.float64)
        if h.shape != grid.shape:
            raise ValueError(f"height shape {h.shape} != grid shape {grid.shape}")
        return cls(grid=grid, height=h, vertical_datum=vertical_datum, source=source)
