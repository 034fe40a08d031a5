"""``mission.geojson``: the mission as an RFC 7946 FeatureCollection in lon/lat.

Positions are ``[lon, lat]`` (WGS 84, EPSG:4326, longitude first; RFC 7946 has no ``crs`` member)
rounded to 7 decimals (~1 cm); trajectory positions carry a third value, the altitude in the DEM's
vertical datum, rounded to 2 decimals (cm). The datum is named in ``properties.altitude_datum`` of
the collection (a foreign member) and of every trajectory feature. Polygons follow the right-hand
rule (exterior ring counter-clockwise in lon/lat).

Every feature has ``properties.kind`` ∈ {``zone``, ``medial_axis``, ``zigzag``, ``trajectory``};
trajectories also carry ``properties.uav`` (``leader``, ``follower-1``, ...).

Trajectories hold hundreds of thousands of positions: :func:`dumps` writes each one's text in
one pass from its rounded array, and a collection made with ``compact=True`` keeps only the
arrays (:class:`ArrayPositions`, no lists of floats), which :func:`dump` writes to a file piece
by piece, each trajectory's text dropped once written.

This module imports numpy and the standard library; the lon/lat conversion is
:meth:`fm2plan.core.terrain.Terrain.to_lonlat`.
"""

from __future__ import annotations

import codecs
import gc
import json
import math
import re
from itertools import chain
from typing import Any

import numpy as np

from fm2plan.core import geometry
from fm2plan.core.model import Formation, Path2D, Path3D, Zones

__all__ = [
    "DEG_DECIMALS",
    "ALT_DECIMALS",
    "ArrayPositions",
    "dump",
    "dumps",
    "lonlat_positions",
    "json_scalar",
    "mission_feature_collection",
    "polygon_ring",
    "ring_signed_area",
    "trajectory_feature",
    "write_mission_file",
]

DEG_DECIMALS = 7
ALT_DECIMALS = 2


def json_scalar(v: Any) -> Any:
    """A JSON-safe scalar: numpy scalars to Python, non-finite floats to None."""
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return v if math.isfinite(v) else None
    return v


def lonlat_positions(terrain, xy, z=None) -> list[list[float]]:
    """Metric points -> rounded GeoJSON positions.

    Parameters
    ----------
    terrain : Terrain
        Provides :meth:`to_lonlat` for the planning CRS.
    xy : array_like, shape (n, 2) or (n, 3), float, metres
        Planning-CRS points (a third column is ignored; pass ``z`` for altitudes).
    z : array_like, shape (n,), float, metres, optional
        Altitudes in the DEM's datum, appended as the third coordinate.

    Returns
    -------
    list of [lon, lat] or [lon, lat, alt], degrees (7 decimals) and metres (2 decimals).
    """
    p = np.asarray(xy, dtype=np.float64)
    if len(p) == 0:
        return []
    return _rounded_lonlat(terrain, p, z).tolist()


def _rounded_lonlat(terrain, p: np.ndarray, z, lonlat=None) -> np.ndarray:
    """(n, 2) or (n, 3) rounded lon, lat[, alt] of metric points ``p`` (n >= 1); ``lonlat``:
    their (lon, lat) when already converted."""
    lon, lat = terrain.to_lonlat(p[:, 0], p[:, 1]) if lonlat is None else lonlat
    cols = [np.round(np.asarray(lon, float), DEG_DECIMALS), np.round(np.asarray(lat, float), DEG_DECIMALS)]
    if z is not None:
        cols.append(np.round(np.asarray(z, dtype=np.float64), ALT_DECIMALS))
    return np.column_stack(cols)


def _positions_text(arr: np.ndarray, raw: bool = False) -> str | np.ndarray | None:
    """``json.dumps(arr.tolist(), separators=(",", ":"))`` of rounded positions (n >= 1),
    written in one pass (:func:`fm2plan.io.tables.text_rows`; ``raw``: as ASCII bytes, a
    ``uint8`` array); None if a number needs an exponent (or is not finite)."""
    from fm2plan.io.tables import repr_digits, text_rows

    digits = [
        repr_digits(arr[:, j], d)
        for j, d in zip(range(arr.shape[1]), (DEG_DECIMALS, DEG_DECIMALS, ALT_DECIMALS))
    ]
    if any(d is None for d in digits):
        return None
    parts: list = [b"["]
    for d in digits:
        parts += [d, b","]
    parts[-1] = b"],"
    buf, _ = text_rows(parts, len(arr), head=b"[")
    buf[-1] = ord("]")
    return buf if raw else codecs.ascii_decode(buf)[0]


class _Positions(list):
    """A trajectory's positions: a plain list of [lon, lat, alt] that also keeps the rounded
    array it was made from, so that :func:`dumps` writes its text in one pass
    (:func:`fm2plan.io.tables.text_rows`) instead of one float at a time. The array is used only
    while the list still holds exactly its numbers, as floats."""

    def __init__(self, arr: np.ndarray):
        # a million new lists set off the cyclic collector over and over (5x the time); they
        # hold floats only, so it is paused while they are made
        paused = gc.isenabled()
        gc.disable()
        try:
            super().__init__(arr.tolist())
        finally:
            if paused:
                gc.enable()
        self._arr = arr

    def _array(self) -> np.ndarray | None:
        """The rounded array when the list still holds exactly its numbers, else None."""
        arr = getattr(self, "_arr", None)
        if arr is None or len(self) != len(arr) or len(arr) == 0:
            return None
        if set(map(len, self)) != {arr.shape[1]} or set(map(type, chain.from_iterable(self))) != {float}:
            return None
        now = np.fromiter(chain.from_iterable(self), np.float64, arr.size)
        if not np.array_equal(now.view(np.int64), arr.reshape(-1).view(np.int64)):
            return None
        return arr

    def _compact_json(self) -> str | None:
        """The text ``json.dumps(self, separators=(",", ":"))`` gives, or None if the list no
        longer matches its array (or a number needs an exponent)."""
        arr = self._array()
        return None if arr is None else _positions_text(arr)


class ArrayPositions:
    """A trajectory's rounded positions kept as an (n, 2 or 3) array, not as lists (what
    :func:`mission_feature_collection` makes with ``compact=True``): :func:`dumps` and
    :func:`dump` write them as the list would be written; nothing else reads them.
    ``tolist()`` gives the list."""

    __slots__ = ("arr",)

    def __init__(self, arr: np.ndarray):
        self.arr = arr

    def __len__(self) -> int:
        return len(self.arr)

    def tolist(self) -> list:
        return self.arr.tolist()


def ring_signed_area(ring) -> float:
    """Shoelace signed area of a ring given as positions (first two values used); > 0 is CCW."""
    return geometry.ring_signed_area([q[:2] for q in ring])


def polygon_ring(terrain, outline) -> list[list[float]]:
    """A polygon's metric outline (n, 2) as a closed lon/lat ring, counter-clockwise (RFC 7946
    exterior rings; reverse it for a hole)."""
    ring = lonlat_positions(terrain, outline)
    if ring and ring[0] != ring[-1]:
        ring.append(list(ring[0]))
    if ring_signed_area(ring) < 0:
        ring.reverse()
    return ring


def trajectory_feature(terrain, uav: str, xyz, *, t=None, agl=None, extra=None) -> dict:
    """One ``kind: trajectory`` LineString feature with 3D positions.

    Parameters
    ----------
    terrain : Terrain
    uav : str
        ``leader``, ``follower-1``, ...
    xyz : array_like, shape (n, 3), float, metres
        Metric path; z is the altitude in the DEM's datum.
    t : array_like, shape (n,), float, seconds, optional
        Time stamps; the feature then carries ``duration_s``.
    agl : array_like, shape (n,), float, metres, optional
        Heights above ground; the feature then carries ``min_agl_m`` and ``max_agl_m``.
    extra : dict, optional
        More properties.
    """
    return _trajectory(terrain, uav, np.asarray(xyz, dtype=np.float64), t=t, agl=agl, extra=extra)


def _trajectory(
    terrain, uav: str, xyz: np.ndarray, *, t=None, agl=None, extra=None, lonlat=None, compact: bool = False
) -> dict:
    """:func:`trajectory_feature`; ``lonlat``: the points' (lon, lat) when already converted,
    ``compact``: the positions as :class:`ArrayPositions`."""
    props: dict[str, Any] = {
        "kind": "trajectory",
        "uav": uav,
        "altitude_datum": terrain.vertical_datum,
        "points": int(len(xyz)),
    }
    if t is not None and len(t):
        props["duration_s"] = json_scalar(round(float(t[-1] - t[0]), 3))
    if agl is not None and len(agl):
        props["min_agl_m"] = json_scalar(round(float(np.min(agl)), 2))
        props["max_agl_m"] = json_scalar(round(float(np.max(agl)), 2))
    props.update({k: json_scalar(v) for k, v in (extra or {}).items()})
    coords: Any = []
    if len(xyz):
        arr = _rounded_lonlat(terrain, xyz, xyz[:, 2], lonlat)
        coords = ArrayPositions(arr) if compact else _Positions(arr)
    return {"type": "Feature", "geometry": {"type": "LineString", "coordinates": coords}, "properties": props}


def mission_feature_collection(
    terrain,
    *,
    zones: Zones | None = None,
    zigzag: Path2D | None = None,
    formation: Formation | None = None,
    leader: Path3D | None = None,
    name: str = "",
    airspace=None,
    compact: bool = False,
) -> dict:
    """The mission as a GeoJSON FeatureCollection (RFC 7946).

    Parameters
    ----------
    terrain : Terrain
        Planning grid, CRS (for :meth:`to_lonlat`) and ``vertical_datum``.
    zones : Zones, optional
        One ``kind: zone`` Polygon (properties ``label``, ``area_m2``, ``poa``) and one
        ``kind: medial_axis`` LineString (``label``) per zone.
    zigzag : Path2D, optional
        One ``kind: zigzag`` LineString on the ground (2D positions; ``lane_spacing_m``).
    formation : Formation, optional
        One ``kind: trajectory`` LineString per track (3D positions; ``uav``, ``altitude_datum``,
        ``duration_s``, ``min_agl_m``, ``max_agl_m``), or per track and sortie (with ``sortie``)
        when the tracks have sorties.
    leader : Path3D, optional
        The smoothed leader path: written as the ``uav: leader`` trajectory only when
        ``formation`` has no ``leader`` track (e.g. after the ``smooth`` stage).
    name : str
        Mission name, a collection-level ``properties.name``.
    airspace : Airspace, optional
        Its no-fly polygons as ``kind: no_fly`` Polygon features and its obstacles as
        ``kind: obstacle`` Point / LineString features (``height_m``, ``radius_m``, ``name``).
    compact : bool, default False
        Keep each trajectory's positions as an :class:`ArrayPositions` (an array, not a million
        small lists) that only :func:`dumps` / :func:`dump` write: for writing the file.

    Returns
    -------
    dict
        ``{"type": "FeatureCollection", "properties": {...}, "features": [...]}``. Features come in
        the order zones, medial axes, zigzag, trajectories. The collection-level ``properties``
        (a foreign member) holds ``name``, ``altitude_datum`` and ``planning_crs``.
    """
    features: list[dict] = []
    if zones is not None:
        for z in zones.zones:
            features.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "Polygon", "coordinates": [polygon_ring(terrain, z.outline)]},
                    "properties": {
                        "kind": "zone",
                        "label": int(z.label),
                        "area_m2": json_scalar(round(float(z.area_m2), 1)),
                        "poa": json_scalar(float(z.poa)),
                    },
                }
            )
        for z in zones.zones:
            if len(z.axis) < 2:
                continue
            features.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "LineString", "coordinates": lonlat_positions(terrain, z.axis)},
                    "properties": {"kind": "medial_axis", "label": int(z.label)},
                }
            )
    if zigzag is not None and len(zigzag.xy) >= 2:
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "LineString", "coordinates": lonlat_positions(terrain, zigzag.xy)},
                "properties": {
                    "kind": "zigzag",
                    "lane_spacing_m": json_scalar(zigzag.lane_spacing_m),
                    "points": int(len(zigzag.xy)),
                },
            }
        )
    if airspace is not None and airspace.no_fly is not None:
        for poly in getattr(airspace.no_fly, "geoms", [airspace.no_fly]):
            rings = [polygon_ring(terrain, np.asarray(poly.exterior.coords))]
            rings += [polygon_ring(terrain, np.asarray(r.coords))[::-1] for r in poly.interiors]
            features.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "Polygon", "coordinates": rings},
                    "properties": {"kind": "no_fly", "area_m2": json_scalar(round(float(poly.area), 1))},
                }
            )
    for ob in airspace.obstacles if airspace is not None else ():
        pos = lonlat_positions(terrain, ob.xy)
        geom = (
            {"type": "Point", "coordinates": pos[0]}
            if ob.kind == "point"
            else {"type": "LineString", "coordinates": pos}
        )
        features.append(
            {
                "type": "Feature",
                "geometry": geom,
                "properties": {
                    "kind": "obstacle",
                    "name": ob.name,
                    "height_m": json_scalar(ob.height_m),
                    "radius_m": json_scalar(ob.radius_m),
                },
            }
        )
    tracks = list(formation.tracks) if formation is not None else []
    if leader is not None and not any(tr.uav == "leader" for tr in tracks):
        features.append(
            _trajectory(
                terrain, "leader", np.asarray(leader.xyz, np.float64), agl=leader.agl, compact=compact
            )
        )
    for tr in tracks:
        xyz = np.asarray(tr.xyz, dtype=np.float64)
        if tr.sortie is None:
            extra = None
            if tr.vehicle is not None:  # a ship or a submarine: its vehicle, a submarine's depths
                extra = {"vehicle": tr.vehicle}
                if tr.depth_m is not None and len(tr.depth_m):
                    extra |= {
                        "min_depth_m": round(float(np.min(tr.depth_m)), 2),
                        "max_depth_m": round(float(np.max(tr.depth_m)), 2),
                    }
            features.append(
                _trajectory(terrain, tr.uav, xyz, t=tr.t, agl=tr.agl, extra=extra, compact=compact)
            )
            continue
        lon, lat = terrain.to_lonlat(xyz[:, 0], xyz[:, 1])  # once for all its sorties
        for k in np.unique(tr.sortie):  # one trajectory per UAV and sortie
            r = np.flatnonzero(tr.sortie == k)
            features.append(
                _trajectory(
                    terrain,
                    tr.uav,
                    xyz[r],
                    t=tr.t[r],
                    agl=tr.agl[r],
                    extra={"sortie": int(k)},
                    lonlat=(lon[r], lat[r]),
                    compact=compact,
                )
            )
    props = {
        "name": name,
        "altitude_datum": terrain.vertical_datum,
        "planning_crs": terrain.grid.crs,
        "generator": "fm2plan",
    }
    if formation is not None:
        props["min_separation_m"] = json_scalar(formation.min_separation_m)
    return {"type": "FeatureCollection", "properties": props, "features": features}


def dumps(fc: dict, *, indent: int | None = None) -> str:
    """Serialise GeoJSON (or any fm2plan JSON) deterministically, ending with a newline.

    Keys keep their insertion order, non-ASCII is kept as UTF-8, and NaN/inf are refused
    (``ValueError``) because RFC 8259 JSON has no such values.
    """
    return "".join(_chunks(fc, indent))


def dump(fc: dict, f) -> None:
    """Write :func:`dumps` ``(fc)`` (compact) to the binary file ``f`` (UTF-8) piece by piece:
    each trajectory's positions are written as soon as they are made (as bytes), and dropped."""
    for piece in _chunks(fc, None, raw=True):
        f.write(piece.encode("utf-8") if isinstance(piece, str) else memoryview(piece))


def _chunks(fc: dict, indent: int | None, raw: bool = False):
    """The pieces of :func:`dumps`' text, in order (``raw``: the positions as ASCII bytes)."""
    sep = (",", ":") if indent is None else (",", ": ")
    found: list = []
    tag = f"\0fm2plan-positions-{id(found)}-"
    doc = _swap_positions(fc, found, tag) if indent is None else _listed(fc)
    out = json.dumps(doc, indent=indent, separators=sep, ensure_ascii=False, allow_nan=False) + "\n"
    if not found:
        yield out
        return
    # the placeholders are JSON strings: '"\u0000fm2plan-positions-<id>-<k>\u0000"'
    mark = json.dumps(tag)[:-1]
    pieces = re.split(re.escape(mark) + r"(\d+)\\u0000\"", out)
    if len(pieces) != 2 * len(found) + 1 or [int(k) for k in pieces[1::2]] != list(range(len(found))):
        yield (
            json.dumps(_listed(fc), indent=indent, separators=sep, ensure_ascii=False, allow_nan=False) + "\n"
        )
        return
    del out
    yield pieces[0]
    for k, arr in enumerate(found):
        found[k] = None
        yield _positions_text(arr, raw)
        yield pieces[2 * k + 2]


def _swap_positions(o: Any, found: list, tag: str) -> Any:
    """A copy of the dicts (and lists of dicts) of ``o`` where each trajectory's positions
    (:class:`_Positions`, :class:`ArrayPositions`) that can be written in one pass is a
    placeholder string ``tag + k``, its array being ``found[k]``; everything else is shared,
    not copied."""
    if isinstance(o, dict):
        return {k: _swap_positions(v, found, tag) for k, v in o.items()}
    if isinstance(o, (_Positions, ArrayPositions)):
        arr = o.arr if isinstance(o, ArrayPositions) else o._array()
        if arr is None or len(arr) == 0 or not _writable(arr):
            return o.tolist() if isinstance(o, ArrayPositions) else o
        found.append(arr)
        return f"{tag}{len(found) - 1}\0"
    if isinstance(o, list) and o and isinstance(o[0], dict):
        return [_swap_positions(v, found, tag) for v in o]
    return o


def _writable(arr: np.ndarray) -> bool:
    """Whether :func:`_positions_text` can write these positions (no exponent, all finite)."""
    from fm2plan.io.tables import repr_digits

    return all(
        repr_digits(arr[:, j], d) is not None
        for j, d in zip(range(arr.shape[1]), (DEG_DECIMALS, DEG_DECIMALS, ALT_DECIMALS))
    )


def _listed(o: Any) -> Any:
    """``o`` with every :class:`ArrayPositions` as its list (for ``json``)."""
    if isinstance(o, dict):
        return {k: _listed(v) for k, v in o.items()}
    if isinstance(o, ArrayPositions):
        return o.tolist()
    if isinstance(o, list) and o and isinstance(o[0], dict):
        return [_listed(v) for v in o]
    return o


def write_mission_file(job, fc: dict) -> None:
    """The ``geojson`` format's writer (:mod:`fm2plan.io.formats`): the mission's feature
    collection as ``mission.geojson`` (:func:`dump`) into the job's staging folder."""
    with open(job.stage / "mission.geojson", "wb") as f:
        dump(fc, f)
