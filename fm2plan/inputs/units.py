"""Vertical units of a DEM's heights: which unit a file is in, and its heights in metres.

A DEM's heights may be stored in metres, feet, US survey feet (or dm, cm, mm). The unit is read
from the band's unit type, else from the vertical part of a compound CRS, else taken as metres
(:func:`dem_vertical_unit`); :func:`in_metres` converts a band when it is read. An unknown unit
is an InputError naming the file and the unit.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np

from fm2plan.errors import InputError
from fm2plan.inputs.raster import open_raster, raster_paths

__all__ = ["dem_vertical_unit", "in_metres"]

log = logging.getLogger(__name__)

#: Vertical units a DEM's heights may be in: spelling (lower case, without spaces, ``_``, ``-``,
#: ``.`` and brackets) -> (name, metres per unit). An empty unit means metres.
_HEIGHT_UNITS: dict[str, tuple[str, float]] = {}
for _name, _factor, _spellings in (
    ("metre", 1.0, ("", "m", "metre", "meter", "metres", "meters")),
    (
        "foot",
        0.3048,
        (
            "ft",
            "foot",
            "feet",
            "internationalfoot",
            "internationalfeet",
            "intlfoot",
            "intlfeet",
            "footinternational",
            "ftintl",
            "intlft",
        ),
    ),
    (
        "US survey foot",
        1200.0 / 3937.0,
        (
            "ussurveyfoot",
            "ussurveyfeet",
            "surveyfoot",
            "surveyfeet",
            "usfoot",
            "usfeet",
            "ftus",
            "usft",
            "footus",
            "feetus",
            "footussurvey",
            "ussurveyft",
        ),
    ),
    ("decimetre", 0.1, ("dm", "decimetre", "decimeter", "decimetres", "decimeters")),
    ("centimetre", 0.01, ("cm", "centimetre", "centimeter", "centimetres", "centimeters")),
    ("millimetre", 0.001, ("mm", "millimetre", "millimeter", "millimetres", "millimeters")),
):
    for _s in _spellings:
        _HEIGHT_UNITS[_s] = (_name, _factor)
del _name, _factor, _spellings, _s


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
    paths = raster_paths(dem)
    if not paths:
        raise InputError("terrain needs a DEM file", "terrain.dem")
    units = []
    for path in paths:
        with open_raster(path, "DEM") as src:
            band_unit = src.units[0] if src.units else None
            units.append(_vertical_unit(band_unit, src.crs, path)[0])
    return " and ".join(dict.fromkeys(units))


def in_metres(arr, band_unit, crs, path: Path) -> tuple[np.ndarray, str]:
    """A band's heights in metres (non-finite values as NaN) and the unit they were in."""
    unit, factor, found = _vertical_unit(band_unit, crs, path)
    if factor != 1.0:
        log.info("%s: heights in %s (%s), converted to metres", path.name, unit, found)
        arr = arr * factor
    return np.where(np.isfinite(arr), arr, np.nan), unit


def _vertical_unit(band_unit, crs, path: Path) -> tuple[str, float, str]:
    """(unit name, metres per unit, where it was found) of a DEM's heights, or InputError."""
    import re

    band_unit = (band_unit or "").strip()
    if band_unit:
        known = _HEIGHT_UNITS.get(_unit_key(band_unit))
        if known is None:
            raise InputError(
                f"DEM heights are in unknown unit {band_unit!r} (expected metres, feet or US survey feet)",
                str(path),
            )
        return known[0], known[1], f"band unit {band_unit!r}"
    wkt = crs.to_wkt() if crs is not None else ""
    cut = re.search(r"VERT(?:CRS|ICALCRS|_CS)\[", wkt)
    if cut:
        m = re.search(r'(?:LENGTHUNIT|UNIT)\["([^"]*)"(?:\s*,\s*([-+0-9.eE]+))?', wkt[cut.end() :])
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
            raise InputError(f"DEM heights are in unknown unit {name!r} (vertical CRS)", str(path))
    return "metre", 1.0, "no unit given: metres"


def _unit_key(unit: str) -> str:
    """``"US survey foot"``, ``"us-ft"``, ``"foot_us"`` -> ``"ussurveyfoot"``, ``"usft"``, ..."""
    import re

    return re.sub(r"[\s_\-.()]", "", unit.lower())
