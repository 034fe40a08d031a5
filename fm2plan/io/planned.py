"""A run's plan read back from its output folder: each UAV's planned rows and the zones.

What ``fm2plan update`` compares the flights with. :func:`read_planned` reads only what that
needs: the UAVs of ``report.json``, the ``t_s``, ``x_m``, ``y_m``, ``alt_m`` (and ``sortie``,
``phase``) columns of their CSVs, and the zone features of ``mission.geojson`` (each parsed alone: the
trajectories, most of the file, are not parsed). A several-team folder is read with the viewer's
reader (:func:`fm2plan.io.viewer.folder.read_run`: UAVs named ``<team>/<uav>``).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fm2plan.core.model import PHASES, SURVEY, Track
from fm2plan.errors import InputError

__all__ = ["PlannedRun", "planned_track", "read_planned"]

_COLUMNS = ("t_s", "x_m", "y_m", "alt_m")
_ZONE = re.compile(r'"kind"\s*:\s*"zone"')
_FEATURE = '{"type":"Feature"'  # how mission.geojson opens each feature (fm2plan.io.geojson)


@dataclass(frozen=True)
class PlannedRun:
    """The plan of a run's folder.

    Parameters
    ----------
    name : str
        The mission's name (``report.json``).
    crs : str
        The planning CRS.
    tracks : dict of str to Track
        Each UAV's planned rows (``agl``, speeds: NaN; ``phase``/``sortie`` with a launch site).
    zones : list of dict
        Per zone: ``properties`` (``label``, ``poa``, ...) and ``parts``, its rings as ``(n, 2)``
        metric arrays in ``crs``.
    """

    name: str
    crs: str
    tracks: dict
    zones: list


def _phase_codes() -> dict[int, int]:
    """The first two bytes of each phase name (all different) -> its index in PHASES."""
    return {b[0] * 256 + b[1]: k for k, b in enumerate(p.encode() for p in PHASES)}


def _columns(path: Path, header: list[str], cols: list[str], text: str | None):
    """The ``cols`` as float64 columns and the ``text`` column's phase indexes (or None), by
    :func:`fm2plan.inputs.csvtable.csv_columns`; None when ``numpy.loadtxt`` must read them."""
    from fm2plan.inputs.csvtable import csv_columns

    got = csv_columns(path, header, cols, text)
    if got is None:
        return None
    values, codes = got
    phase = None
    if codes is not None:
        known = _phase_codes()
        seen, inv = np.unique(codes, return_inverse=True)
        idx = np.array([known.get(int(c), -1) for c in seen], np.int64)
        if (idx < 0).any():
            return None
        phase = idx[inv].astype(np.int8)
    return values, phase


def planned_track(path: Path, uav: str) -> Track:
    """One UAV's planned rows from its CSV (``t_s``, ``x_m``, ``y_m``, ``alt_m``, with a launch
    site ``sortie`` and ``phase``) as a Track; InputError when a column is missing or unreadable."""
    try:
        with open(path, encoding="utf-8") as f:
            header = [h.strip() for h in f.readline().split(",")]
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read {path.name}: {e}", str(path)) from None
    missing = [c for c in _COLUMNS if c not in header]
    if missing:
        raise InputError(f"{path.name} has no column {missing[0]}", str(path))
    cols = list(_COLUMNS) + (["sortie"] if "sortie" in header else [])
    text = "phase" if "phase" in header else None
    got = _columns(path, header, cols, text)
    if got is not None:
        a, phase = got
    else:
        try:
            use = [header.index(c) for c in cols]
            a = np.loadtxt(path, delimiter=",", skiprows=1, usecols=use, dtype=np.float64, ndmin=2)
            phase = None
            if text is not None:
                k = header.index(text)
                names = np.loadtxt(path, delimiter=",", skiprows=1, usecols=[k], dtype=str, ndmin=1)
                idx = {p: k for k, p in enumerate(PHASES)}
                phase = np.array([idx.get(str(p), SURVEY) for p in names], np.int8)
        except ValueError as e:
            raise InputError(f"cannot read {path.name}: {e}", str(path)) from None
    n = len(a)
    nan = np.full(n, np.nan)
    return Track(
        uav=uav,
        t=np.ascontiguousarray(a[:, 0]),
        xyz=np.ascontiguousarray(a[:, 1:4]),
        agl=nan,
        rel_speed=np.ones(n),
        speed_mps=nan,
        vz_mps=nan,
        phase=phase,
        sortie=a[:, 4].astype(np.int32) if "sortie" in cols else None,
    )


def _zone_features(path: Path) -> list[dict]:
    """The ``kind: zone`` features of a ``mission.geojson``: each found by its ``"kind": "zone"``
    member and parsed from the start of its feature, so that the trajectories (most of the file)
    are never parsed."""
    try:
        text = path.read_text(encoding="utf-8")
        dec = json.JSONDecoder()
        out = []
        for m in _ZONE.finditer(text):
            start = text.rfind(_FEATURE, 0, m.start())
            if start < 0:
                continue
            f, _ = dec.raw_decode(text, start)
            if isinstance(f, dict) and (f.get("properties") or {}).get("kind") == "zone":
                out.append(f)
        return out
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise InputError(f"cannot read mission.geojson: {e}", str(path)) from None


def _metric(zones: list[dict], crs: str) -> list[dict]:
    from rasterio.warp import transform

    out = []
    for f in zones:
        g = f.get("geometry") or {}
        polys = g.get("coordinates") or []
        if g.get("type") == "Polygon":
            polys = [polys]
        elif g.get("type") != "MultiPolygon":
            continue
        parts = []
        for poly in polys:
            for ring in poly:
                r = np.asarray(ring, np.float64).reshape(-1, len(ring[0]))[:, :2] if ring else None
                if r is None or len(r) < 3:
                    continue
                x, y = transform("EPSG:4326", crs, r[:, 0].tolist(), r[:, 1].tolist())
                parts.append(np.column_stack([x, y]))
        out.append({"properties": f.get("properties") or {}, "parts": parts})
    return out


def read_planned(folder) -> PlannedRun:
    """Read the plan of a run's output folder (``report.json``, the UAVs' CSVs and, when there,
    ``mission.geojson``'s zones).

    Raises
    ------
    InputError
        No readable ``report.json``, no UAV in it, a UAV's CSV missing or unreadable.
    """
    out = Path(folder)
    rep_path = out / "report.json"
    try:
        report = json.loads(rep_path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError("no report.json: not an fm2plan output folder", str(out)) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError(f"cannot read report.json: {e}", str(rep_path)) from None
    if not isinstance(report, dict) or not isinstance(report.get("crs"), str):
        raise InputError("report.json has no crs", str(rep_path))
    crs, name = report["crs"], str(report.get("name") or out.name)
    if isinstance(report.get("teams"), list) and not report.get("uavs"):
        return _teams(out, crs, name)
    uavs = [u.get("uav") for u in report.get("uavs") or [] if isinstance(u, dict)]
    uavs = [u for u in uavs if isinstance(u, str)]
    if not uavs:
        raise InputError("report.json lists no UAV", str(rep_path))
    tracks = {}
    for u in uavs:
        p = out / f"{u}.csv"
        if not p.is_file():
            raise InputError(f"{u}.csv not found (the update needs the run's csv format)", str(out))
        tracks[u] = planned_track(p, u)
    gj = out / "mission.geojson"
    zones = _metric(_zone_features(gj), crs) if gj.is_file() else []
    return PlannedRun(name=name, crs=crs, tracks=tracks, zones=zones)


def _teams(out: Path, crs: str, name: str) -> PlannedRun:
    import logging

    from fm2plan.io.viewer.folder import read_run

    viewer_log = logging.getLogger("fm2plan.io.viewer")
    level = viewer_log.level
    viewer_log.setLevel(logging.ERROR)  # the page's missing parts are not the update's business
    try:
        run = read_run(out)
    finally:
        viewer_log.setLevel(level)
    tracks = {}
    for t in run.tracks:
        c = t.columns
        n = len(t)
        phase = None
        if t.phase is not None:
            idx = {q: k for k, q in enumerate(PHASES)}
            phase = np.array([idx.get(str(q), SURVEY) for q in t.phase], np.int8)
        tracks[t.uav] = Track(
            uav=t.uav,
            t=c["t_s"],
            xyz=np.column_stack([c["x_m"], c["y_m"], c["alt_m"]]),
            agl=np.full(n, np.nan),
            rel_speed=np.ones(n),
            speed_mps=np.full(n, np.nan),
            vz_mps=np.full(n, np.nan),
            phase=phase,
            sortie=None if t.sortie is None else t.sortie.astype(np.int32),
        )
    zones = [f for f in run.features if f.get("kind") == "zone"]
    return PlannedRun(name=name, crs=crs, tracks=tracks, zones=zones)
