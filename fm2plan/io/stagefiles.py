"""Stage files: every stage value as JSON text, so CLI stages compose over pipes.

``fm2plan fit m.yaml | fm2plan skeleton m.yaml --mixture - | ...`` must give the same
trajectories as an in-memory ``run``. Each stage file is a GeoJSON FeatureCollection (lon/lat
geometry for people and GIS, written only when a Terrain is given) with a foreign member
``"fm2plan"`` holding the value itself at full precision::

    {"type": "FeatureCollection", "features": [...],
     "fm2plan": {"type": "zones", "format": 1, "grid": {...}, "level": ..., "labels_rle": ..., ...}}

The loaders read only the ``fm2plan`` member, so the round trip is exact: floats are written with
Python's shortest round-trip ``repr`` (17 significant digits at most), arrays as
``{"dtype", "shape", "data"}`` with non-finite values spelled ``"nan"``, ``"inf"``, ``"-inf"``, and
the zone label raster run-length encoded. Every loader raises :class:`~fm2plan.errors.InputError`
naming the stage file on malformed input or the wrong kind of file
(``expected a zigzag file, got zones``).

This module imports numpy and the standard library.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from fm2plan.core.model import Formation, Grid, Mixture, Path2D, Path3D, Track, Zone, Zones
from fm2plan.errors import InputError
from fm2plan.io import geojson as _gj

__all__ = [
    "FORMAT",
    "KINDS",
    "dump_formation",
    "dump_mixture",
    "dump_path2d",
    "dump_path3d",
    "dump_zones",
    "load_formation",
    "load_mixture",
    "load_path2d",
    "load_path3d",
    "load_zones",
    "stage_kind",
]

FORMAT = 1
# the stage that writes each kind of file, for messages
KINDS = {
    "mixture": "fit",
    "zones": "skeleton",
    "zigzag": "zigzag",
    "leader": "smooth",
    "formation": "formation",
}


# ---------------------------------------------------------------------------------------------
# encoding helpers

_NONFINITE = {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}


def _f(v: float | None) -> Any:
    if v is None:
        return None
    v = float(v)
    if math.isfinite(v):
        return v
    return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")


def _unf(v: Any, where: str) -> float | None:
    if v is None:
        return None
    if isinstance(v, str):
        if v in _NONFINITE:
            return _NONFINITE[v]
        raise ValueError(f"{where}: not a number: {v!r}")
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ValueError(f"{where}: not a number: {v!r}")
    return float(v)


def _arr(a: np.ndarray) -> dict:
    a = np.asarray(a)
    if a.dtype.kind == "f":
        a = a.astype(np.float64, copy=False)
        flat = a.ravel().tolist()
        if not np.isfinite(a).all():
            flat = [_f(v) for v in flat]
    elif a.dtype.kind in "iub":
        flat = a.ravel().tolist()
    else:
        raise TypeError(f"cannot encode an array of dtype {a.dtype}")
    return {
        "dtype": a.dtype.str.lstrip("<>|=") if a.dtype.kind != "b" else "bool",
        "shape": list(a.shape),
        "data": flat,
    }


_DTYPES = {
    "f8": np.float64,
    "f4": np.float32,
    "i8": np.int64,
    "i4": np.int32,
    "i2": np.int16,
    "i1": np.int8,
    "u1": np.uint8,
    "u2": np.uint16,
    "u4": np.uint32,
    "u8": np.uint64,
    "bool": np.bool_,
}


def _unarr(d: Any, where: str, *, ndim: int | None = None, cols: int | None = None) -> np.ndarray:
    if not isinstance(d, dict) or not {"dtype", "shape", "data"} <= d.keys():
        raise ValueError(f"{where}: expected an array object with dtype, shape and data")
    dt = _DTYPES.get(d["dtype"])
    if dt is None:
        raise ValueError(f"{where}: unknown dtype {d['dtype']!r}")
    shape = d["shape"]
    if not isinstance(shape, list) or not all(isinstance(s, int) and s >= 0 for s in shape):
        raise ValueError(f"{where}: bad shape {shape!r}")
    data = d["data"]
    if not isinstance(data, list) or len(data) != int(np.prod(shape, dtype=np.int64)):
        raise ValueError(f"{where}: data length does not match shape {shape}")
    if dt is np.float64 or dt is np.float32:
        vals = [_NONFINITE[v] if isinstance(v, str) and v in _NONFINITE else v for v in data]
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            raise ValueError(f"{where}: non-numeric entries")
        a = np.array(vals, dtype=dt)
    else:
        if not all(isinstance(v, (int, bool)) for v in data):
            raise ValueError(f"{where}: non-integer entries")
        a = np.array(data, dtype=dt)
    a = a.reshape(shape)
    if ndim is not None and a.ndim != ndim:
        raise ValueError(f"{where}: expected {ndim} dimensions, got shape {tuple(a.shape)}")
    if cols is not None and a.shape[-1] != cols:
        raise ValueError(f"{where}: expected {cols} columns, got shape {tuple(a.shape)}")
    return a


def _rle(labels: np.ndarray) -> dict:
    """Run-length encoding of a C-ordered integer raster: ``values`` and ``counts``."""
    flat = np.asarray(labels).ravel()
    if flat.size == 0:
        return {
            "dtype": flat.dtype.str.lstrip("<>|="),
            "shape": list(labels.shape),
            "values": [],
            "counts": [],
        }
    edges = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    starts = np.concatenate([[0], edges])
    counts = np.diff(np.concatenate([starts, [flat.size]]))
    return {
        "dtype": flat.dtype.str.lstrip("<>|="),
        "shape": list(labels.shape),
        "values": flat[starts].tolist(),
        "counts": counts.tolist(),
    }


def _unrle(d: Any, where: str) -> np.ndarray:
    if not isinstance(d, dict) or not {"dtype", "shape", "values", "counts"} <= d.keys():
        raise ValueError(f"{where}: expected a run-length object")
    dt = _DTYPES.get(d["dtype"])
    if dt is None:
        raise ValueError(f"{where}: unknown dtype {d['dtype']!r}")
    values, counts, shape = d["values"], d["counts"], d["shape"]
    if (
        not isinstance(values, list)
        or not isinstance(counts, list)
        or len(values) != len(counts)
        or not isinstance(shape, list)
    ):
        raise ValueError(f"{where}: values and counts must be lists of equal length")
    if not all(isinstance(c, int) and c > 0 for c in counts):
        raise ValueError(f"{where}: counts must be positive integers")
    if sum(counts) != int(np.prod(shape, dtype=np.int64)):
        raise ValueError(f"{where}: run lengths do not add up to shape {shape}")
    return np.repeat(np.array(values, dtype=dt), counts).reshape(shape)


def _grid(g: Grid) -> dict:
    return {
        "crs": g.crs,
        "x0": float(g.x0),
        "y0": float(g.y0),
        "cell": float(g.cell),
        "nx": int(g.nx),
        "ny": int(g.ny),
    }


def _ungrid(d: Any, where: str) -> Grid:
    if not isinstance(d, dict):
        raise ValueError(f"{where}: expected a grid object")
    try:
        return Grid(
            crs=str(d["crs"]),
            x0=float(d["x0"]),
            y0=float(d["y0"]),
            cell=float(d["cell"]),
            nx=int(d["nx"]),
            ny=int(d["ny"]),
        )
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{where}: bad grid ({e})") from None


def _document(kind: str, payload: dict, features: list[dict], terrain) -> str:
    head: dict[str, Any] = {"type": kind, "format": FORMAT}
    if terrain is not None:
        head["grid"] = _grid(terrain.grid)
        head["vertical_datum"] = terrain.vertical_datum
    head.update(payload)
    fc: dict[str, Any] = {"type": "FeatureCollection", "features": features, "fm2plan": head}
    return json.dumps(fc, separators=(",", ":"), ensure_ascii=False, allow_nan=False) + "\n"


def stage_kind(text: str | bytes, *, source: str = "-") -> str:
    """The kind of a stage file (``mixture``, ``zones``, ``zigzag``, ``leader``, ``formation``)."""
    return _open(text, None, source, None)["type"]


def _open(text: str | bytes, kind: str | None, source: str, grid: Grid | None) -> dict:
    where = "stdin" if source in ("-", "") else str(source)
    what = f"a {kind} file" if kind else "a stage file"
    if isinstance(text, bytes):
        try:
            text = text.decode("utf-8")
        except UnicodeDecodeError:
            raise InputError(f"expected {what}, got bytes that are not UTF-8", where) from None
    if not text.strip():
        raise InputError(f"expected {what}, got an empty input", where)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise InputError(f"expected {what}, got text that is not JSON (line {e.lineno})", where) from None
    head = doc.get("fm2plan") if isinstance(doc, dict) else None
    if not isinstance(head, dict) or "type" not in head:
        raise InputError(
            f"expected {what}, got JSON without an 'fm2plan' member (not written by an fm2plan stage)", where
        )
    got = head["type"]
    if kind is not None and got != kind:
        raise InputError(
            f"expected {what}, got {got} (written by 'fm2plan {KINDS.get(got, got)}'"
            f", not 'fm2plan {KINDS[kind]}')",
            where,
        )
    if head.get("format") != FORMAT:
        raise InputError(
            f"unsupported {got} file format {head.get('format')!r} (this fm2plan reads format {FORMAT})",
            where,
        )
    if grid is not None:
        stored = head.get("grid")
        if stored is None:
            return head
        try:
            g = _ungrid(stored, "grid")
        except ValueError as e:
            raise InputError(f"malformed {got} file: {e}", where) from None
        if g.crs != grid.crs:
            raise InputError(f"{got} file was planned in {g.crs}, this mission plans in {grid.crs}", where)
        if g != grid:
            raise InputError(
                f"{got} file was made on a different planning grid "
                f"({g.nx}x{g.ny} cells of {g.cell:g} m at {g.x0:g}, {g.y0:g}; "
                f"expected {grid.nx}x{grid.ny} of {grid.cell:g} m at {grid.x0:g}, "
                f"{grid.y0:g})",
                where,
            )
    return head


def _guard(kind: str, source: str):
    """Turn decoding errors (KeyError, ValueError, TypeError) into one InputError."""
    where = "stdin" if source in ("-", "") else str(source)

    class _G:
        def __enter__(self):
            return self

        def __exit__(self, et, e, tb):
            if et in (KeyError, ValueError, TypeError, IndexError):
                detail = f"missing {e}" if et is KeyError else str(e)
                raise InputError(f"malformed {kind} file: {detail}", where) from None
            return False

    return _G()


# ---------------------------------------------------------------------------------------------
# mixture


def dump_mixture(mixture: Mixture, terrain=None) -> str:
    """A ``mixture`` stage file: weights (k,), means (k, 2) m, covariances (k, 2, 2) m², bic.

    With ``terrain``, each component is also a GeoJSON Point at its mean (``kind: component``,
    ``weight``, ``sigma_major_m``, ``sigma_minor_m``).
    """
    feats = []
    if terrain is not None and mixture.k:
        pos = _gj.lonlat_positions(terrain, np.asarray(mixture.means))
        for w, cov, p in zip(mixture.weights, mixture.covariances, pos):
            ev = np.sqrt(np.clip(np.linalg.eigvalsh(cov), 0.0, None))
            feats.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "Point", "coordinates": p},
                    "properties": {
                        "kind": "component",
                        "weight": float(w),
                        "sigma_major_m": round(float(ev[-1]), 2),
                        "sigma_minor_m": round(float(ev[0]), 2),
                    },
                }
            )
    payload = {
        "weights": _arr(mixture.weights),
        "means": _arr(mixture.means),
        "covariances": _arr(mixture.covariances),
        "bic": _f(mixture.bic),
    }
    return _document("mixture", payload, feats, terrain)


def load_mixture(text: str | bytes, *, source: str = "-", grid: Grid | None = None) -> Mixture:
    """Read a ``mixture`` stage file (see :func:`dump_mixture`).

    Raises
    ------
    InputError
        Not JSON, not a mixture file, malformed, or planned on another CRS/grid than ``grid``.
    """
    h = _open(text, "mixture", source, grid)
    with _guard("mixture", source):
        w = _unarr(h["weights"], "weights", ndim=1).astype(np.float64)
        m = _unarr(h["means"], "means", ndim=2, cols=2).astype(np.float64)
        c = _unarr(h["covariances"], "covariances", ndim=3, cols=2).astype(np.float64)
        if not (len(w) == len(m) == len(c)) or c.shape[1] != 2:
            raise ValueError("weights, means and covariances disagree on the number of components")
        return Mixture(weights=w, means=m, covariances=c, bic=_unf(h.get("bic"), "bic"))


# ---------------------------------------------------------------------------------------------
# zones


def dump_zones(zones: Zones, terrain=None) -> str:
    """A ``zones`` stage file: grid, level, RLE labels raster and each zone's axis and outline.

    With ``terrain``, the zones and medial axes are also GeoJSON features as in
    ``mission.geojson``.
    """
    feats = _gj.mission_feature_collection(terrain, zones=zones)["features"] if terrain is not None else []
    payload = {
        "zones_grid": _grid(zones.grid),
        "level": _f(zones.level),
        "excluded_poa": _f(zones.excluded_poa),
        "labels_rle": _rle(zones.labels),
        "zones": [
            {
                "label": int(z.label),
                "area_m2": _f(z.area_m2),
                "poa": _f(z.poa),
                "axis": _arr(z.axis),
                "outline": _arr(z.outline),
            }
            for z in zones.zones
        ],
    }
    if zones.unreachable_poa:  # under a ceiling, beyond cliffs higher than the band
        payload["unreachable_poa"] = _f(zones.unreachable_poa)
    return _document("zones", payload, feats, terrain)


def load_zones(text: str | bytes, *, source: str = "-", grid: Grid | None = None) -> Zones:
    """Read a ``zones`` stage file (see :func:`dump_zones`).

    ``grid`` (the mission's planning grid), if given, must equal the grid the file was written
    on; an InputError says how they differ.
    """
    h = _open(text, "zones", source, grid)
    with _guard("zones", source):
        g = _ungrid(h["zones_grid"], "zones_grid")
        labels = _unrle(h["labels_rle"], "labels_rle")
        if labels.shape != g.shape:
            raise ValueError(f"labels shape {labels.shape} != grid shape {g.shape}")
        zs = []
        for k, z in enumerate(h["zones"]):
            zs.append(
                Zone(
                    label=int(z["label"]),
                    area_m2=_unf(z["area_m2"], f"zones[{k}]"),
                    poa=_unf(z["poa"], f"zones[{k}]"),
                    axis=_unarr(z["axis"], f"zones[{k}].axis", ndim=2, cols=2),
                    outline=_unarr(z["outline"], f"zones[{k}].outline", ndim=2, cols=2),
                )
            )
        return Zones(
            grid=g,
            labels=labels,
            level=_unf(h["level"], "level"),
            zones=zs,
            excluded_poa=_unf(h.get("excluded_poa", 0.0), "excluded_poa") or 0.0,
            unreachable_poa=_unf(h.get("unreachable_poa", 0.0), "unreachable_poa") or 0.0,
        )


# ---------------------------------------------------------------------------------------------
# zigzag


def dump_path2d(path: Path2D, terrain=None) -> str:
    """A ``zigzag`` stage file: xy (n, 2) m, kind (n,) int8, zone (n,) int32, lane_spacing_m."""
    feats = _gj.mission_feature_collection(terrain, zigzag=path)["features"] if terrain is not None else []
    payload = {
        "xy": _arr(path.xy),
        "kind": _arr(path.kind),
        "zone": _arr(path.zone),
        "lane_spacing_m": _f(path.lane_spacing_m),
    }
    return _document("zigzag", payload, feats, terrain)


def load_path2d(text: str | bytes, *, source: str = "-", grid: Grid | None = None) -> Path2D:
    """Read a ``zigzag`` stage file (see :func:`dump_path2d`)."""
    h = _open(text, "zigzag", source, grid)
    with _guard("zigzag", source):
        xy = _unarr(h["xy"], "xy", ndim=2, cols=2)
        kind = _unarr(h["kind"], "kind", ndim=1)
        zone = _unarr(h["zone"], "zone", ndim=1)
        if not (len(xy) == len(kind) == len(zone)):
            raise ValueError("xy, kind and zone differ in length")
        return Path2D(xy=xy, kind=kind, zone=zone, lane_spacing_m=_unf(h["lane_spacing_m"], "lane_spacing_m"))


# ---------------------------------------------------------------------------------------------
# leader (smooth 3D path)


def dump_path3d(path: Path3D, terrain=None) -> str:
    """A ``leader`` stage file: xyz (n, 3) m, agl (n,) m, ideal (m, 3) m, nz."""
    feats = _gj.mission_feature_collection(terrain, leader=path)["features"] if terrain is not None else []
    payload = {"xyz": _arr(path.xyz), "agl": _arr(path.agl), "ideal": _arr(path.ideal), "nz": int(path.nz)}
    return _document("leader", payload, feats, terrain)


def load_path3d(text: str | bytes, *, source: str = "-", grid: Grid | None = None) -> Path3D:
    """Read a ``leader`` stage file (see :func:`dump_path3d`)."""
    h = _open(text, "leader", source, grid)
    with _guard("leader", source):
        xyz = _unarr(h["xyz"], "xyz", ndim=2, cols=3)
        agl = _unarr(h["agl"], "agl", ndim=1)
        ideal = _unarr(h["ideal"], "ideal", ndim=2, cols=3)
        if len(agl) != len(xyz):
            raise ValueError("xyz and agl differ in length")
        return Path3D(xyz=xyz, agl=agl, ideal=ideal, nz=int(h.get("nz", 0)))


# ---------------------------------------------------------------------------------------------
# formation

_TRACK_ARRAYS = ("t", "xyz", "agl", "rel_speed", "speed_mps", "vz_mps")


def dump_formation(formation: Formation, terrain=None) -> str:
    """A ``formation`` stage file: every Track's arrays and ``min_separation_m``.

    With ``terrain``, each track is also a ``kind: trajectory`` feature as in
    ``mission.geojson``, so the last stage's output opens directly in QGIS.
    """
    feats = (
        _gj.mission_feature_collection(terrain, formation=formation)["features"]
        if terrain is not None
        else []
    )
    payload = {
        "min_separation_m": _f(formation.min_separation_m),
        "slot_error_m": {k: _arr(v) for k, v in formation.slot_error_m.items()},
        "offsets_m": {k: list(v) for k, v in formation.offsets_m.items()},
        "shape_scale": {k: _arr(v) for k, v in formation.shape_scale.items()},
        "shape_reason": {k: _arr(v) for k, v in formation.shape_reason.items()},
        "tracks": [
            {
                "uav": tr.uav,
                **{k: _arr(getattr(tr, k)) for k in _TRACK_ARRAYS},
                # a ship's or a submarine's (flight.vehicle: surface): its vehicle and depths
                **({"vehicle": tr.vehicle} if tr.vehicle is not None else {}),
                **({"depth_m": _arr(tr.depth_m)} if tr.depth_m is not None else {}),
            }
            for tr in formation.tracks
        ],
    }
    return _document("formation", payload, feats, terrain)


def load_formation(text: str | bytes, *, source: str = "-", grid: Grid | None = None) -> Formation:
    """Read a ``formation`` stage file (see :func:`dump_formation`)."""
    h = _open(text, "formation", source, grid)
    with _guard("formation", source):
        tracks = []
        for k, d in enumerate(h["tracks"]):
            arrs = {name: _unarr(d[name], f"tracks[{k}].{name}") for name in _TRACK_ARRAYS}
            n = len(arrs["t"])
            if arrs["xyz"].shape != (n, 3) or any(
                arrs[a].shape != (n,) for a in ("agl", "rel_speed", "speed_mps", "vz_mps")
            ):
                raise ValueError(f"tracks[{k}]: arrays disagree in length")
            if not isinstance(d["uav"], str):
                raise ValueError(f"tracks[{k}].uav must be a string")
            vehicle = d.get("vehicle")
            if vehicle is not None and not isinstance(vehicle, str):
                raise ValueError(f"tracks[{k}].vehicle must be a string")
            depth = _unarr(d["depth_m"], f"tracks[{k}].depth_m", ndim=1) if "depth_m" in d else None
            if depth is not None and depth.shape != (n,):
                raise ValueError(f"tracks[{k}]: arrays disagree in length")
            tracks.append(Track(uav=d["uav"], **arrs, vehicle=vehicle, depth_m=depth))
        slot = {
            str(k): _unarr(v, f"slot_error_m.{k}", ndim=1) for k, v in (h.get("slot_error_m") or {}).items()
        }
        shape = {
            key: {str(k): _unarr(v, f"{key}.{k}", ndim=1) for k, v in (h.get(key) or {}).items()}
            for key in ("shape_scale", "shape_reason")
        }
        offsets = {}
        for k, v in (h.get("offsets_m") or {}).items():
            if not (isinstance(v, list) and len(v) == 3):
                raise ValueError(f"offsets_m.{k} must be [back, right, up]")
            offsets[str(k)] = tuple(float(x) for x in v)
        return Formation(
            tracks=tracks,
            min_separation_m=_unf(h.get("min_separation_m"), "min_separation_m"),
            slot_error_m=slot,
            offsets_m=offsets,
            shape_scale=shape["shape_scale"],
            shape_reason={k: v.astype(np.int8) for k, v in shape["shape_reason"].items()},
        )
