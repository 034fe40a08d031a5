"""The EGM96 geoid: the DEM's altitudes as WGS 84 ellipsoidal heights.

The geoid's height above the WGS 84 ellipsoid (the undulation N) converts the DEM's altitudes
(heights above the geoid, "above mean sea level") to ellipsoidal heights, the reference a GNSS
receiver gives and DJI's ``executeHeightMode: WGS84`` flies (:mod:`fm2plan.io.wpml`):
``h = H + N``.

The model is the NGA/NASA EGM96 geoid on its 15' grid (``egm96_15.gtx`` as PROJ distributes it:
721 x 1440 nodes from 90°S, 180°W; the US government's work, public domain), shipped as the
package file ``data/egm96_15.npz`` in centimetres (int16: within 5 mm of the grid) and
interpolated bilinearly (:class:`scipy.interpolate.RegularGridInterpolator`), as PROJ does.
Against the spherical-harmonic values NGA publishes with the model (its test points, in
``tests/test_wpml_kml.py``), the result is within 0.06 m.

The DEM's heights are taken to be EGM96 heights: SRTM's are; Copernicus GLO-30's are EGM2008
heights, within about 1 m of EGM96 ones almost everywhere (the project has no EGM2008 grid).
"""

from __future__ import annotations

import functools
from importlib import resources

import numpy as np

__all__ = [
    "GEOID_FILE",
    "GEOID_MODEL",
    "datum_caveat",
    "egm96_undulation_m",
    "ellipsoid_height_m",
    "geoid_height_m",
]

GEOID_MODEL = "EGM96"
GEOID_FILE = "egm96_15.npz"


@functools.cache
def _interpolator():
    from scipy.interpolate import RegularGridInterpolator

    with resources.files("fm2plan.inputs").joinpath("data", GEOID_FILE).open("rb") as f:
        z = np.load(f)
        n = z["n_cm"].astype(np.float64) / 100.0
        lat0, lon0, step = float(z["lat0"]), float(z["lon0"]), float(z["step"])
    rows, cols = n.shape
    n = np.concatenate([n, n[:, :1]], axis=1)  # 180°E repeats 180°W: no gap at the antimeridian
    lat = lat0 + step * np.arange(rows)
    lon = lon0 + step * np.arange(cols + 1)
    return RegularGridInterpolator((lat, lon), n, method="linear")


def egm96_undulation_m(lon, lat) -> np.ndarray:
    """EGM96 geoid height above the WGS 84 ellipsoid at points, metres.

    Parameters
    ----------
    lon, lat : array_like, shape (n,), float, degrees
        WGS 84 longitude (any range: wrapped to [-180, 180)) and latitude ([-90, 90]).

    Returns
    -------
    ndarray, shape (n,), float64, metres (N: ellipsoidal height of the geoid).

    Raises
    ------
    ValueError
        A latitude outside [-90, 90] or a non-finite coordinate.
    """
    lon = np.atleast_1d(np.asarray(lon, dtype=np.float64))
    lat = np.atleast_1d(np.asarray(lat, dtype=np.float64))
    if lon.shape != lat.shape:
        raise ValueError(f"lon and lat must have one shape, got {lon.shape} and {lat.shape}")
    if not (np.isfinite(lon).all() and np.isfinite(lat).all()):
        raise ValueError("lon and lat must be finite")
    if (np.abs(lat) > 90.0).any():
        raise ValueError("latitudes must lie in [-90, 90]")
    wrapped = np.mod(lon + 180.0, 360.0) - 180.0
    return _interpolator()(np.column_stack([lat, wrapped]))


def ellipsoid_height_m(lon, lat, height_m) -> np.ndarray:
    """WGS 84 ellipsoidal heights of points given in EGM96 heights: ``h = H + N``, metres."""
    return np.asarray(height_m, dtype=np.float64) + egm96_undulation_m(lon, lat)


def geoid_height_m(lon, lat, ellipsoid_m) -> np.ndarray:
    """EGM96 heights of points given in WGS 84 ellipsoidal heights: ``H = h - N``, metres."""
    return np.asarray(ellipsoid_m, dtype=np.float64) - egm96_undulation_m(lon, lat)


def datum_caveat(vertical_datum: str) -> str | None:
    """What to tell the user when the DEM names a vertical CRS other than EGM96 (its heights are
    still taken as EGM96 heights); None when it names EGM96 or none (the usual DEM).

    Parameters
    ----------
    vertical_datum : str
        :attr:`fm2plan.core.terrain.Terrain.vertical_datum` (``"<name> (DEM's vertical CRS)"`` for
        a DEM with a compound CRS).
    """
    tag = " (DEM's vertical CRS)"
    if not vertical_datum.endswith(tag) or GEOID_MODEL.lower() in vertical_datum.lower():
        return None
    name = vertical_datum[: -len(tag)]
    return (
        f"the DEM's heights are in {name}, taken as {GEOID_MODEL} heights for the WGS 84 ellipsoidal "
        f"heights of the DJI routes (EGM2008 and national height datums differ from {GEOID_MODEL} by "
        "up to a metre or two): check the heights against a known point before flying"
    )
