"""``mission.html``: one self-contained page to brief a crew on a run (``fm2plan view``).

The page is built from a run's output folder alone, so a folder copied from another machine
can be viewed too:

=============== ===================================================================== ======
file            what the viewer takes from it                                         needed
=============== ===================================================================== ======
report.json     ``crs``, the UAVs in order, ``envelope``, ``limits``, ``pos_curve``   yes
<uav>.csv       every row: time, x/y, altitude, height over the surface, speeds; the  yes
                ``sortie`` and ``phase`` columns when they are there
mission.geojson zones, medial axes, zigzag, no-fly zones, obstacles, sectors, teams   no
viewer.npz      the surface and the probability, downsampled (:func:`surface_grid`)   no
=============== ===================================================================== ======

``viewer.npz`` is written by ``run`` with the ``html`` format: the DEM is not in the output
folder, and the page needs only a coarse copy of it. It holds ``x_m`` (nx,) and ``y_m`` (ny,)
(cell centres in the planning CRS, metres), ``height_m`` (nx, ny) (the surface, metres in the
DEM's datum), ``prob`` (nx, ny) (the probability mass of each coarse cell) and ``crs``; numpy
reads it (``np.load``), no pickle. Without it the page has no surface and no probability map.

The page embeds plotly.js (no CDN, no server: it opens from ``file://`` offline) and a small
script of its own that links the panels: a 3D view (surface, zones, medial axes, zigzag,
tracks), a map (probability, zones, tracks), a time slider with a play button moving every
UAV's marker, a readout of each UAV at that time, a legend toggling UAVs, teams, sorties and
layers in every panel at once, and time panels sharing one time axis (altitude, height over
the surface, distances between UAVs, speed, vertical rate, POS). Its size does not grow with
the mission's length: tracks are thinned (:func:`thin_track`), series drawn as per-bin minima
and maxima, the slider has at most :data:`ANIM_STEPS` positions and the surface at most
:data:`MAX_SURFACE` nodes a side. Same folder, same page bytes.

``run`` makes the page from what it writes (:func:`run_folder`: the report's text, the numbers
the CSVs hold as a reader parses them, the features), the same :class:`RunFolder` as
:func:`read_run` of the folder, without reading it back.

plotly is imported inside :func:`mission_html` only (for its plotly.js bundle).
"""

from __future__ import annotations

import base64
import io
import json
import logging
import math
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from fm2plan.errors import InputError, OutputError
from fm2plan.io.plots import _COLORS, _minmax

__all__ = ["ANIM_STEPS", "HTML_FILE", "MAX_SURFACE", "SURFACE_FILE", "RunFolder", "Surface",
           "TrackTable", "load_surface", "mission_html", "page_data", "read_run", "run_folder",
           "save_surface", "surface_grid", "thin_track"]

log = logging.getLogger(__name__)

HTML_FILE = "mission.html"
SURFACE_FILE = "viewer.npz"
MAX_SURFACE = 150          # nodes a side of the downsampled surface
TRACK_POINTS = 3000        # vertices of one UAV's drawn track (3D view and map) ...
SERIES_BINS = 1500         # bins of one time series (each drawn as its minimum and maximum) ...
FLEET_POINTS = 9000        # ... fewer with more UAVs: this many over all UAVs (at least 800)
FLEET_BINS = 4500          # ... and this many bins over all UAVs or pairs (at least 300)
ANIM_STEPS = 1000          # positions of the time slider
_NUMERIC = ("t_s", "x_m", "y_m", "alt_m", "agl_m", "rel_speed", "speed_mps", "vz_mps", "sortie")
_REQUIRED = ("t_s", "x_m", "y_m", "alt_m")
_PHASES = ("takeoff", "transit", "survey", "return", "landing", "ground")
_EARTH = [[0.0, "#e6e1cf"], [0.35, "#c9b98f"], [0.7, "#9c8a68"], [1.0, "#f4f1ea"]]
_PROB = [[0.0, "rgba(255,255,255,0)"], [0.15, "#e2e2e2"], [1.0, "#3a3a3a"]]
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


# ---------------------------------------------------------------------------------------------
# the folder's contents


@dataclass(frozen=True)
class Surface:
    """The surface and the probability on a coarse grid of the planning CRS.

    Parameters
    ----------
    x_m : ndarray, shape (nx,), float64
        Node x (east), metres, increasing.
    y_m : ndarray, shape (ny,), float64
        Node y (north), metres, increasing.
    height_m : ndarray, shape (nx, ny), float32
        Surface altitude at the nodes, metres, DEM datum (``[ix, iy]``).
    prob : ndarray, shape (nx, ny), float32, or None
        Probability mass of the coarse cell around each node.
    crs : str
        The planning CRS.
    """

    x_m: np.ndarray
    y_m: np.ndarray
    height_m: np.ndarray
    prob: np.ndarray | None
    crs: str

    def height_at(self, x, y) -> np.ndarray:
        """Bilinear surface altitude at metric points (clamped at the edge), metres."""
        from fm2plan.core.gridops import bilinear

        fi = np.interp(np.asarray(x, float), self.x_m, np.arange(len(self.x_m)))
        fj = np.interp(np.asarray(y, float), self.y_m, np.arange(len(self.y_m)))
        return bilinear(np.asarray(self.height_m, np.float64), fi, fj)


@dataclass(frozen=True)
class TrackTable:
    """One UAV's CSV rows.

    Parameters
    ----------
    uav : str
    columns : dict of str to ndarray, shape (n,), float64
        The numeric columns present (``t_s``, ``x_m``, ``y_m``, ``alt_m``, and when written
        ``agl_m``, ``rel_speed``, ``speed_mps``, ``vz_mps``, ``sortie``).
    phase : ndarray, shape (n,), str, or None
        The ``phase`` column when present.
    team : str or None
        The UAV's team (``properties.team`` of its trajectory feature).
    """

    uav: str
    columns: dict[str, np.ndarray]
    phase: np.ndarray | None = None
    team: str | None = None

    def __len__(self) -> int:
        return len(self.columns["t_s"])

    def col(self, name: str) -> np.ndarray:
        """A column, or NaN where the file does not have it."""
        c = self.columns.get(name)
        return c if c is not None else np.full(len(self), np.nan)

    @property
    def sortie(self) -> np.ndarray | None:
        s = self.columns.get("sortie")
        return None if s is None else s.astype(np.int64)


@dataclass(frozen=True)
class RunFolder:
    """What the viewer reads from an output folder (:func:`read_run`)."""

    name: str
    crs: str
    report: dict
    tracks: list[TrackTable]
    features: list[dict] = field(default_factory=list)
    surface: Surface | None = None


def surface_grid(terrain, prob=None, *, max_nodes: int = MAX_SURFACE) -> Surface:
    """Downsample the planning surface and probability for the viewer.

    Parameters
    ----------
    terrain : Terrain
        ``height`` (nx, ny) on ``grid``.
    prob : array_like, shape (nx, ny), float, optional
        Probability mass per planning cell.
    max_nodes : int
        At most this many nodes along each axis.

    Returns
    -------
    Surface
        Nodes every ``k``-th cell centre (``k = ceil(max(nx, ny) / max_nodes)``); the height is
        the planning surface's at the node, the probability the sum over the ``k`` × ``k``
        cells around it (mass is kept).
    """
    g = terrain.grid
    k = max(1, math.ceil(max(g.nx, g.ny) / max_nodes))
    h = np.asarray(terrain.height, dtype=np.float64)
    p = None
    if prob is not None:
        p = _block_sum(np.nan_to_num(np.asarray(prob, dtype=np.float64)), k)
        p = p.astype(np.float32)
    return Surface(x_m=g.xs[::k].astype(np.float64), y_m=g.ys[::k].astype(np.float64),
                   height_m=h[::k, ::k].astype(np.float32), prob=p, crs=str(g.crs))


def _block_sum(a: np.ndarray, k: int) -> np.ndarray:
    """Sum of ``a`` over the ``k`` × ``k`` block centred on every ``k``-th cell (the last block
    along an axis also takes the cells beyond it: the total is kept)."""
    if k == 1:
        return a.copy()
    for axis in (0, 1):
        starts = np.clip(np.arange(0, a.shape[axis], k) - k // 2, 0, None)
        a = np.add.reduceat(a, starts, axis=axis)
    return a


def save_surface(path, surface: Surface) -> None:
    """Write ``viewer.npz`` (the same bytes for the same surface: fixed zip time stamps)."""
    arrays = {"x_m": surface.x_m.astype(np.float64), "y_m": surface.y_m.astype(np.float64),
              "height_m": surface.height_m.astype(np.float32),
              "crs": np.array(surface.crs)}
    if surface.prob is not None:
        arrays["prob"] = surface.prob.astype(np.float32)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, a in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asarray(a, order="C"), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, buf.getvalue())


def load_surface(path) -> Surface:
    """Read ``viewer.npz`` written by :func:`save_surface`."""
    try:
        with np.load(path, allow_pickle=False) as z:
            x, y, h = z["x_m"], z["y_m"], z["height_m"]
            prob = z["prob"] if "prob" in z.files else None
            crs = str(z["crs"].reshape(-1)[0])
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as e:
        raise InputError(f"cannot read {SURFACE_FILE}: {e}", str(path)) from None
    if h.shape != (len(x), len(y)) or (prob is not None and prob.shape != h.shape):
        raise InputError(f"{SURFACE_FILE}: array shapes do not agree", str(path))
    return Surface(x_m=x, y_m=y, height_m=h, prob=prob, crs=crs)


def read_run(out_dir) -> RunFolder:
    """Read what the viewer needs from a run's output folder.

    Raises
    ------
    InputError
        Not a folder, no readable ``report.json``, a UAV's CSV missing or unreadable.
    """
    out = Path(out_dir)
    if not out.is_dir():
        raise InputError("output folder not found" if not out.exists() else "not a folder",
                         str(out))
    rep_path = out / "report.json"
    if not rep_path.is_file():
        raise InputError("no report.json: not an fm2plan output folder", str(out))
    try:
        report = json.loads(rep_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError(f"cannot read report.json: {e}", str(rep_path)) from None
    if not isinstance(report, dict) or not isinstance(report.get("crs"), str):
        raise InputError("report.json has no crs", str(rep_path))
    if isinstance(report.get("teams"), list) and not report.get("uavs"):
        return _read_teams(out, report)
    uavs = [u.get("uav") for u in report.get("uavs") or [] if isinstance(u, dict)]
    uavs = [u for u in uavs if isinstance(u, str)]
    if not uavs:
        raise InputError("report.json lists no UAV", str(rep_path))
    tracks = []
    for uav in uavs:
        p = out / f"{uav}.csv"
        if not p.is_file():
            raise InputError(f"{uav}.csv not found (the viewer needs the csv format)", str(out))
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as e:
            raise InputError(f"cannot read {p.name}: {e}", str(p)) from None
        tracks.append(_track_table(uav, text, str(p)))
    features: list[dict] | None = None
    gj = out / "mission.geojson"
    if gj.is_file():
        try:
            fc = json.loads(gj.read_text(encoding="utf-8"))
            features = [f for f in fc.get("features", []) if isinstance(f, dict)]
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, AttributeError) as e:
            raise InputError(f"cannot read mission.geojson: {e}", str(gj)) from None
    sp = out / SURFACE_FILE
    surface = load_surface(sp) if sp.is_file() else None
    return _folder(out, report, tracks, features, surface)


def _folder(out: Path, report: dict, tracks: list[TrackTable], features: list[dict] | None,
            surface: Surface | None) -> RunFolder:
    """A :class:`RunFolder` from what :func:`read_run` read (``features`` None: no
    mission.geojson), or from what ``run`` wrote, in memory (:func:`run_folder`)."""
    if features is None:
        features = []
        log.warning("no mission.geojson in %s: the page has no zones, axes or zigzag", out)
    teams = {}
    for f in features:
        props = f.get("properties") or {}
        if props.get("kind") == "trajectory" and props.get("team") is not None:
            teams[props.get("uav")] = str(props["team"])
    for u in report.get("uavs") or []:
        if isinstance(u, dict) and u.get("team") is not None:
            teams.setdefault(u.get("uav"), str(u["team"]))
    tracks = [replace(t, team=teams.get(t.uav)) for t in tracks]
    if surface is not None:
        if surface.crs != report["crs"]:
            raise InputError(f"{SURFACE_FILE} is in {surface.crs}, the report in {report['crs']}",
                             str(out / SURFACE_FILE))
    else:
        log.warning("no %s in %s: the page has no surface and no probability map",
                    SURFACE_FILE, out)
    features = _metric_features(features, report["crs"])
    return RunFolder(name=str(report.get("name") or out.name), crs=report["crs"],
                     report=report, tracks=tracks, features=features, surface=surface)


def run_folder(out_dir, report_text: str, tables: dict, features: list[dict] | None,
               surface: Surface | None) -> RunFolder:
    """What :func:`read_run` reads of an output folder, from what ``run`` is writing into it
    (the folder's files need not be read back).

    Parameters
    ----------
    out_dir : path-like
        The folder (names the run when the report does not).
    report_text : str
        ``report.json``'s text.
    tables : dict of str to (dict of str to ndarray, ndarray or None)
        Per UAV, the numeric columns of its CSV as read back and its ``phase`` column
        (:func:`fm2plan.io.tables.csv_values`).
    features : list of dict or None
        ``mission.geojson``'s features; trajectories need only their ``properties``. None:
        no mission.geojson.
    surface : Surface or None
        ``viewer.npz``'s.

    Returns
    -------
    RunFolder
        Equal to :func:`read_run` of the written folder: the report and the features go
        through JSON (their numbers are what a reader parses), the columns are the parsed
        numbers already.
    """
    out = Path(out_dir)
    report = json.loads(report_text)
    uavs = [u.get("uav") for u in report.get("uavs") or [] if isinstance(u, dict)]
    uavs = [u for u in uavs if isinstance(u, str)]
    if not uavs:
        raise InputError("report.json lists no UAV", str(out / "report.json"))
    tracks = []
    for uav in uavs:
        if uav not in tables:
            raise InputError(f"{uav}.csv not found (the viewer needs the csv format)", str(out))
        values, phase = tables[uav]
        cols = {c: np.ascontiguousarray(values[c], dtype=np.float64) for c in _NUMERIC
                if c in values}
        tracks.append(TrackTable(uav=uav, columns=cols, phase=phase))
    if features is not None:
        features = [_as_read(f) for f in features]
    return _folder(out, report, tracks, features, surface)


def _as_read(feature: dict) -> dict:
    """A feature as a JSON reader gets it back (a trajectory: without its positions)."""
    if (feature.get("properties") or {}).get("kind") == "trajectory":
        feature = {"type": feature.get("type"), "properties": feature.get("properties")}
    return json.loads(json.dumps(feature, allow_nan=False))


def _read_teams(out: Path, report: dict) -> RunFolder:
    """A several-team folder: every ``team-<k>`` folder's UAVs (named ``<team>/<uav>``, their
    team set), the top-level features (zones, sectors, airspace; not the per-team trajectories,
    the CSVs are the tracks) and the top-level surface. The limits and envelope are team 1's (the
    teams share the vehicle)."""
    tracks, runs = [], []
    for k, team in enumerate(report["teams"], start=1):
        name = str(team.get("name") if isinstance(team, dict) else f"team-{k}")
        run = read_run(out / f"team-{k}")
        runs.append(run)
        tracks += [replace(t, uav=f"{name}/{t.uav}", team=name) for t in run.tracks]
    first = runs[0]
    checks: dict = {}
    for run in runs:            # a check holds for the operation when it holds for every team
        for key, v in (run.report.get("checks") or {}).items():
            checks[key] = bool(checks.get(key, True) and v)
    seps = [v for v in (report.get("min_separation_within_m"),
                        report.get("min_separation_across_m")) if isinstance(v, (int, float))]
    merged = dict(first.report)
    merged.update(name=report.get("name") or out.name, pos_curve=None, checks=checks,
                  coverage={"formation": {"pos": report.get("pos")}},
                  min_separation_m=min(seps) if seps else None,
                  uavs=[{"uav": t.uav, "team": t.team} for t in tracks])
    features: list[dict] = []
    gj = out / "mission.geojson"
    if gj.is_file():
        try:
            fc = json.loads(gj.read_text(encoding="utf-8"))
            features = [f for f in fc.get("features", []) if isinstance(f, dict)
                        and (f.get("properties") or {}).get("kind") != "trajectory"]
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, AttributeError) as e:
            raise InputError(f"cannot read mission.geojson: {e}", str(gj)) from None
    surface = load_surface(out / SURFACE_FILE) if (out / SURFACE_FILE).is_file() \
        else first.surface
    return RunFolder(name=str(merged["name"]), crs=report["crs"], report=merged, tracks=tracks,
                     features=_metric_features(features, report["crs"]), surface=surface)


def _track_table(uav: str, text: str, where: str) -> TrackTable:
    lines = text.splitlines()
    if not lines:
        raise InputError(f"{uav}.csv is empty", where)
    header = [h.strip() for h in lines[0].split(",")]
    missing = [c for c in _REQUIRED if c not in header]
    if missing:
        raise InputError(f"{uav}.csv has no column {missing[0]}", where)
    rows = [ln for ln in lines[1:] if ln.strip()]
    num = [c for c in _NUMERIC if c in header]
    try:
        if rows:
            a = np.loadtxt(rows, delimiter=",", usecols=[header.index(c) for c in num],
                           dtype=np.float64, ndmin=2)
        else:
            a = np.zeros((0, len(num)))
        phase = None
        if "phase" in header:
            phase = (np.loadtxt(rows, delimiter=",", usecols=[header.index("phase")], dtype=str,
                                ndmin=1) if rows else np.zeros(0, dtype=str))
    except ValueError as e:
        raise InputError(f"cannot read {uav}.csv: {e}", where) from None
    cols = {c: np.ascontiguousarray(a[:, i]) for i, c in enumerate(num)}
    return TrackTable(uav=uav, columns=cols, phase=phase)


def _rings(geom: dict) -> list[list]:
    """Every ring or line of a GeoJSON geometry, as position lists."""
    t, c = geom.get("type"), geom.get("coordinates")
    if t == "Point":
        return [[c]]
    if t in ("LineString", "MultiPoint"):
        return [c]
    if t in ("Polygon", "MultiLineString"):
        return list(c)
    if t == "MultiPolygon":
        return [r for poly in c for r in poly]
    return []


def _metric_features(features: list[dict], crs: str) -> list[dict]:
    """The map features (not trajectories) with ``parts``: a list of (n, 2) metric arrays."""
    keep = [f for f in features
            if (f.get("properties") or {}).get("kind") not in (None, "trajectory")
            and isinstance(f.get("geometry"), dict)]
    try:
        parts = [[np.asarray(r, dtype=np.float64).reshape(-1, len(r[0]))[:, :2]
                  for r in _rings(f["geometry"]) if r] for f in keep]
    except (TypeError, ValueError, IndexError):
        raise InputError("mission.geojson has a malformed geometry") from None
    flat = [p for ps in parts for p in ps]
    if not flat:
        return []
    lonlat = np.concatenate(flat)
    from rasterio.warp import transform

    x, y = transform("EPSG:4326", crs, lonlat[:, 0].tolist(), lonlat[:, 1].tolist())
    xy = np.column_stack([x, y])
    out, k = [], 0
    for f, ps in zip(keep, parts):
        metric = []
        for p in ps:
            metric.append(xy[k:k + len(p)])
            k += len(p)
        out.append({"kind": f["properties"]["kind"], "properties": f["properties"],
                    "geometry_type": f["geometry"].get("type"), "parts": metric})
    return out


# ---------------------------------------------------------------------------------------------
# thinning


def thin_track(xyz, *, max_points: int = TRACK_POINTS, tolerance_m: float = 1.0) -> np.ndarray:
    """Indices of the vertices kept to draw a long track.

    Parameters
    ----------
    xyz : array_like, shape (n, 3), float, metres
    max_points : int
        At most this many vertices are kept.
    tolerance_m : float
        No chord is split for a deviation below this, metres.

    Returns
    -------
    ndarray, shape (m,), intp, increasing, with the first and last index.

    Notes
    -----
    Ramer–Douglas–Peucker in 3D, best first (Douglas and Peucker 1973): the chord whose farthest
    vertex deviates most is split first, so that the budget, when it runs out, leaves the
    smallest deviations; it stops when every dropped vertex is within ``tolerance_m`` of its
    chord. Then chords spanning more than four times the budget's share of rows are halved
    (while the budget lasts), so that hovering on a long straight lane still finds times along
    it.
    """
    return _thin(xyz, max_points, tolerance_m)[0]


def _thin(xyz, max_points: int, tolerance_m: float) -> tuple[np.ndarray, float]:
    """:func:`thin_track` and the largest deviation of a dropped vertex from its chord, m
    (a numba kernel, :func:`fm2plan._kernels.simplify.best_first`)."""
    from fm2plan._kernels.simplify import best_first

    p = np.asarray(xyz, dtype=np.float64)
    n = len(p)
    if n <= max_points:
        return np.arange(n), 0.0
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"xyz must have shape (n, 3), got {p.shape}")
    q = np.zeros((n, 3))
    q[:, :p.shape[1]] = p                   # a 2D track: z = 0 changes no distance
    max_gap = max(2, (4 * n) // max_points)
    keep = np.zeros(n, dtype=bool)
    size = 2 * max_points + 4
    key = best_first(q, int(max_points), float(tolerance_m) ** 2, max_gap, keep,
                     np.zeros(size), np.zeros(size, np.int64), np.zeros(size, np.int64),
                     np.zeros(size, np.int64))
    worst = math.sqrt(-key) if key < 0 else float(tolerance_m)
    return np.flatnonzero(keep).astype(np.intp), worst


# ---------------------------------------------------------------------------------------------
# the page


def _typed(a, dtype="f4") -> dict:
    """A plotly.js typed-array spec (``{dtype, bdata[, shape]}``, little-endian, base64)."""
    codes = {"f4": "<f4", "f8": "<f8", "i4": "<i4", "u1": "u1", "i2": "<i2"}
    v = np.ascontiguousarray(np.asarray(a), dtype=codes[dtype])
    spec = {"dtype": dtype, "bdata": base64.b64encode(v.tobytes()).decode("ascii")}
    if v.ndim > 1:
        spec["shape"] = ", ".join(str(s) for s in v.shape)
    return spec


def _hms(seconds: float) -> str:
    s = int(round(max(0.0, float(seconds))))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def _r(v, nd=1):
    """A rounded JSON number (None for NaN)."""
    v = float(v)
    return round(v, nd) if math.isfinite(v) else None


def _num(d: dict, *keys, default=None):
    """``d[k1][k2]...`` as a float, or ``default`` when missing or not a number."""
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return default
        d = d[k]
    if isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(d):
        return default
    return float(d)


def _segments(tr: TrackTable) -> list[tuple[int | None, np.ndarray]]:
    """(sortie, row indices) of each sortie in time order; (None, all rows) without sorties."""
    s = tr.sortie
    if s is None or not len(s):
        return [(None, np.arange(len(tr)))]
    return [(int(k), np.flatnonzero(s == k)) for k in sorted(set(s.tolist()))]


def _densify(xy: np.ndarray, step: float) -> np.ndarray:
    """Insert points so that no segment is longer than ``step``."""
    if len(xy) < 2 or step <= 0:
        return xy
    out = [xy[:1]]
    for a, b in zip(xy[:-1], xy[1:]):
        k = max(1, int(math.ceil(float(np.hypot(*(b - a))) / step)))
        out.append(a + (b - a) * (np.arange(1, k + 1)[:, None] / k))
    return np.concatenate(out)


class _Page:
    """Builds the three figures and the slider's table from a :class:`RunFolder`."""

    def __init__(self, run: RunFolder):
        self.run = run
        rep = run.report
        self.tracks = [t for t in run.tracks if len(t)]
        n = max(1, len(self.tracks))
        pairs = max(1, n * (n - 1) // 2)
        self.track_points = int(np.clip(FLEET_POINTS // n, 800, TRACK_POINTS))
        self.bins = int(np.clip(FLEET_BINS // n, 300, SERIES_BINS))
        self.pair_bins = int(np.clip(FLEET_BINS // pairs, 300, SERIES_BINS))
        self.colors = {t.uav: _COLORS[k % len(_COLORS)] for k, t in enumerate(run.tracks)}
        ts = [t.col("t_s") for t in self.tracks]
        self.t0 = float(min((a[0] for a in ts), default=0.0))
        self.t1 = float(max((a[-1] for a in ts), default=1.0))
        if self.t1 <= self.t0:
            self.t1 = self.t0 + 1.0
        # a date axis reads h:mm:ss up to a day (its origin one day after the epoch: plotly.js
        # reads a number of 1 to 4 digits on a date axis as a year); longer missions in hours
        self.date_axis = self.t1 < 86_400.0
        self.tscale = 1000.0 if self.date_axis else 1.0 / 3600.0
        self.toffset = 86_400_000.0 if self.date_axis else 0.0
        self.env = rep.get("envelope") if isinstance(rep.get("envelope"), dict) else {}
        self.limits = rep.get("limits") if isinstance(rep.get("limits"), dict) else {}
        self.sorties = sorted({int(s) for t in self.tracks if t.sortie is not None
                               for s in t.sortie.tolist()})
        self.teams = list(dict.fromkeys(t.team for t in run.tracks if t.team is not None))
        self.layers: dict[str, str] = {}
        self.deviation = 0.0               # of the drawn tracks from the CSV rows, metres
        s = run.surface
        z = [np.nanmin(t.col("alt_m")) for t in self.tracks] + \
            [np.nanmax(t.col("alt_m")) for t in self.tracks]
        if s is not None:
            z += [float(np.nanmin(s.height_m)), float(np.nanmax(s.height_m))]
        ground = [np.nanmin(t.col("alt_m") - t.col("agl_m")) for t in self.tracks]
        ground = [g for g in ground if np.isfinite(g)]
        self.floor = float(min(ground)) if ground else float(min(z, default=0.0))
        z = [v for v in z if np.isfinite(v)] or [0.0, 1.0]
        self.zlo, self.zhi = float(min(z + [self.floor])), float(max(z))
        self.lift = max(3.0, 0.01 * (self.zhi - self.zlo))

    def tx(self, t) -> np.ndarray:
        return np.asarray(t, dtype=np.float64) * self.tscale + self.toffset

    # --- 3D view and map -----------------------------------------------------------------

    def _drape(self, xy: np.ndarray) -> np.ndarray:
        s = self.run.surface
        if s is None:
            return np.full(len(xy), self.floor + self.lift)
        return s.height_at(xy[:, 0], xy[:, 1]) + self.lift

    def _lines(self, parts: list[np.ndarray], *, drape_step: float | None = None):
        """Parts joined into one (x km, y km, z m) polyline with NaN gaps."""
        xs, ys, zs = [], [], []
        for p in parts:
            q = _densify(p, drape_step) if drape_step else p
            xs += [q[:, 0] / 1e3, [np.nan]]
            ys += [q[:, 1] / 1e3, [np.nan]]
            zs += [self._drape(q), [np.nan]]
        if not xs:
            return None
        return (np.concatenate(xs[:-1]), np.concatenate(ys[:-1]), np.concatenate(zs[:-1]))

    def features(self):
        """Zones, medial axes, zigzag, sectors, no-fly zones and obstacles, in both panels."""
        s = self.run.surface
        step = 2.0 * float(s.x_m[1] - s.x_m[0]) if s is not None and len(s.x_m) > 1 else None
        # kind: (layer, legend label, line style, 2D fill)
        style = {
            "zone": ("zones", "zones", {"color": "#111111", "width": 2.5}, None),
            "medial_axis": ("axes", "medial axes", {"color": "#555555", "width": 1.5,
                                                    "dash": "dash"}, None),
            "zigzag": ("zigzag", "zigzag", {"color": "#e0a100", "width": 1.5}, None),
            "sector": ("sectors", "sectors", {"color": "#6b6b6b", "width": 1.5, "dash": "dot"},
                       "rgba(107,107,107,0.06)"),
            "no_fly": ("no_fly", "no-fly zones", {"color": "#b00020", "width": 2.5},
                       "rgba(176,0,32,0.15)"),
        }
        d3, d2 = [], []
        for f in self.run.features:
            if f["kind"] not in style:
                continue
            layer, label, line, fill = style[f["kind"]]
            parts = [p for p in f["parts"] if len(p) >= 2]
            if not parts:
                continue
            self.layers[layer] = label
            props = f["properties"]
            meta = {"layer": layer}
            name = f["kind"].replace("_", " ")
            if f["kind"] == "zone":
                poa = _num(props, "poa")
                name = f"zone {props.get('label', '')}" + (
                    f": POA {100 * poa:.1f} %" if poa is not None else "")
            if props.get("team") is not None and f["kind"] == "sector":
                meta["team"] = str(props["team"])
                name = f"sector of team {props['team']}"
            x, y, z = self._lines(parts, drape_step=step)
            d3.append({"type": "scatter3d", "mode": "lines", "name": name,
                       "x": _typed(x), "y": _typed(y), "z": _typed(z),
                       "line": {"color": line["color"], "width": line["width"] + 1.5},
                       "hoverinfo": "name", "meta": meta})
            x, y, _ = self._lines(parts)
            tr2 = {"type": "scatter", "mode": "lines", "name": name,
                   "x": _typed(x), "y": _typed(y), "line": dict(line),
                   "hovertemplate": f"{_escape(name)}<extra></extra>", "meta": meta}
            if fill:
                tr2.update(fill="toself", fillcolor=fill)
            d2.append(tr2)
        obs = [f for f in self.run.features if f["kind"] == "obstacle"]
        if obs:
            self.layers["obstacles"] = "obstacles"
            xs, ys, zs, px, py, ptext = [], [], [], [], [], []
            for f in obs:
                h = _num(f["properties"], "height_m", default=0.0)
                label = f"{f['properties'].get('name') or 'obstacle'} ({h:g} m)"
                for p in f["parts"]:
                    g = self._drape(p) - self.lift
                    if len(p) == 1:        # a mast: a vertical line to its top
                        xs += [p[0, 0] / 1e3] * 2 + [np.nan]
                        ys += [p[0, 1] / 1e3] * 2 + [np.nan]
                        zs += [g[0], g[0] + h, np.nan]
                        px.append(p[0, 0] / 1e3)
                        py.append(p[0, 1] / 1e3)
                        ptext.append(label)
                    else:                  # a power line at its height
                        q = _densify(p, step) if step else p
                        gq = self._drape(q) - self.lift
                        xs += list(q[:, 0] / 1e3) + [np.nan]
                        ys += list(q[:, 1] / 1e3) + [np.nan]
                        zs += list(gq + h) + [np.nan]
                        d2.append({"type": "scatter", "mode": "lines", "name": label,
                                   "x": _typed(p[:, 0] / 1e3), "y": _typed(p[:, 1] / 1e3),
                                   "line": {"color": "#000000", "width": 2, "dash": "dot"},
                                   "hoverinfo": "name", "meta": {"layer": "obstacles"}})
            d3.append({"type": "scatter3d", "mode": "lines", "name": "obstacles",
                       "x": _typed(xs), "y": _typed(ys), "z": _typed(zs),
                       "line": {"color": "#000000", "width": 5}, "hoverinfo": "skip",
                       "meta": {"layer": "obstacles"}})
            if px:
                d2.append({"type": "scatter", "mode": "markers", "name": "obstacles",
                           "x": px, "y": py, "text": ptext,
                           "marker": {"symbol": "x-thin", "size": 11, "color": "#000000",
                                      "line": {"width": 2, "color": "#000000"}},
                           "hovertemplate": "%{text}<extra></extra>",
                           "meta": {"layer": "obstacles"}})
        return d3, d2

    def _hover_rows(self, tr: TrackTable, idx: np.ndarray) -> list:
        t, alt, agl = tr.col("t_s")[idx], tr.col("alt_m")[idx], tr.col("agl_m")[idx]
        v, vz = tr.col("speed_mps")[idx], tr.col("vz_mps")[idx]
        ph = tr.phase[idx] if tr.phase is not None else None
        rows = []
        for k in range(len(idx)):
            row = [_hms(t[k]), _r(alt[k], 0), _r(agl[k], 0), _r(v[k], 1), _r(vz[k], 1)]
            if ph is not None:
                row.append(str(ph[k]))
            rows.append(row)
        return rows

    def tracks_traces(self):
        d3, d2 = [], []
        for tr in self.tracks:
            col = self.colors[tr.uav]
            xyz = np.column_stack([tr.col("x_m"), tr.col("y_m"), tr.col("alt_m")])
            segs = _segments(tr)
            for sortie, rows in segs:
                budget = max(50, int(self.track_points * len(rows) / len(tr)))
                kept, dev = _thin(xyz[rows], budget, 1.0)
                idx = rows[kept]
                self.deviation = max(self.deviation, dev)
                name = tr.uav if sortie is None else f"{tr.uav} · sortie {sortie}"
                meta = self._meta(tr.uav, sortie)
                hover = (f"<b>{name}</b> %{{customdata[0]}}"
                         + ("<br>%{customdata[5]}" if tr.phase is not None else "")
                         + "<br>altitude %{customdata[1]} m · over surface %{customdata[2]} m"
                         "<br>speed %{customdata[3]} m/s · vertical %{customdata[4]} m/s"
                         "<extra></extra>")
                cd = self._hover_rows(tr, idx)
                d3.append({"type": "scatter3d", "mode": "lines", "name": name,
                           "x": _typed(xyz[idx, 0] / 1e3), "y": _typed(xyz[idx, 1] / 1e3),
                           "z": _typed(xyz[idx, 2]), "line": {"color": col, "width": 4},
                           "customdata": cd, "hovertemplate": hover, "meta": meta})
                d2.append({"type": "scatter", "mode": "lines", "name": name,
                           "x": _typed(xyz[idx, 0] / 1e3), "y": _typed(xyz[idx, 1] / 1e3),
                           "line": {"color": col, "width": 1.6}, "customdata": cd,
                           "hovertemplate": hover, "meta": meta})
        return d3, d2

    def markers(self):
        """One marker per UAV in each panel, moved by the slider (the page's script sets them
        at the first step); in 3D with a line down to the surface below."""
        d3, d2 = [], []
        for tr in self.tracks:
            x, y, z = tr.col("x_m")[0] / 1e3, tr.col("y_m")[0] / 1e3, tr.col("alt_m")[0]
            meta = {"uav": tr.uav, "marker": True}
            hover = f"<b>{tr.uav}</b> %{{text}}<extra></extra>"
            d3.append({"type": "scatter3d", "mode": "lines+markers", "name": tr.uav,
                       "x": [x, x], "y": [y, y], "z": [z, z], "text": ["", ""],
                       "marker": {"size": [9, 0], "color": self.colors[tr.uav],
                                  "line": {"color": "#000000", "width": 2}},
                       "line": {"color": self.colors[tr.uav], "width": 3},
                       "hovertemplate": hover, "meta": meta})
            d2.append({"type": "scatter", "mode": "markers", "name": tr.uav,
                       "x": [x], "y": [y], "text": [""],
                       "marker": {"size": 12, "color": self.colors[tr.uav],
                                  "line": {"color": "#000000", "width": 1.5}},
                       "hovertemplate": hover, "meta": meta})
        return d3, d2

    def view3d(self) -> dict:
        s = self.run.surface
        data = []
        if s is not None:
            self.layers["surface"] = "surface"
            data.append({"type": "surface", "name": "surface", "x": _typed(s.x_m / 1e3),
                         "y": _typed(s.y_m / 1e3), "z": _typed(s.height_m.T),
                         "colorscale": _EARTH, "showscale": False,
                         "lighting": {"ambient": 0.75, "diffuse": 0.6, "specular": 0.05},
                         "hovertemplate": "surface %{z:.0f} m<extra></extra>",
                         "meta": {"layer": "surface"}})
        f3, _ = self._features
        t3, _ = self._tracks
        m3, _ = self._markers
        data += f3 + t3 + m3
        xr, yr = self._extent()
        lx, ly = (xr[1] - xr[0]) * 1e3, (yr[1] - yr[0]) * 1e3
        lz = max(1.0, self.zhi - self.zlo)
        exag = float(np.clip(0.3 * max(lx, ly) / lz, 1.0, 20.0))
        exag = round(exag, 1) if exag < 10 else round(exag)
        big = max(lx, ly)
        ztitle = "altitude (m)" + (f", vertical ×{exag:g}" if exag != 1 else "")
        layout = {
            "margin": {"l": 0, "r": 0, "t": 0, "b": 0}, "showlegend": False,
            "uirevision": "keep", "paper_bgcolor": "#ffffff",
            "scene": {"xaxis": {"title": {"text": "x (km)"}, "range": list(xr)},
                      "yaxis": {"title": {"text": "y (km)"}, "range": list(yr)},
                      "zaxis": {"title": {"text": ztitle}},
                      "aspectmode": "manual",
                      "aspectratio": {"x": lx / big, "y": ly / big, "z": exag * lz / big},
                      "camera": {"eye": {"x": 0.35, "y": -1.45, "z": 1.25}}},
        }
        return {"data": data, "layout": layout,
                "markers": list(range(len(data) - len(m3), len(data)))}

    def _extent(self):
        s = self.run.surface
        if s is not None:
            h = 0.5 * float(s.x_m[1] - s.x_m[0]) if len(s.x_m) > 1 else 0.0
            return ((float(s.x_m[0]) - h) / 1e3, (float(s.x_m[-1]) + h) / 1e3), \
                   ((float(s.y_m[0]) - h) / 1e3, (float(s.y_m[-1]) + h) / 1e3)
        x = np.concatenate([t.col("x_m") for t in self.tracks] or [np.zeros(1)])
        y = np.concatenate([t.col("y_m") for t in self.tracks] or [np.zeros(1)])
        pad = max(100.0, 0.05 * max(np.ptp(x), np.ptp(y)))
        return ((x.min() - pad) / 1e3, (x.max() + pad) / 1e3), \
               ((y.min() - pad) / 1e3, (y.max() + pad) / 1e3)

    def map(self) -> dict:
        s = self.run.surface
        data = []
        if s is not None and s.prob is not None:
            self.layers["probability"] = "probability"
            data.append({"type": "heatmap", "name": "probability", "x": _typed(s.x_m / 1e3),
                         "y": _typed(s.y_m / 1e3), "z": _typed(s.prob.T),
                         "colorscale": _PROB, "zsmooth": False,
                         "colorbar": {"title": {"text": "probability<br>per cell"},
                                      "thickness": 10, "len": 0.6, "x": 1.0, "xpad": 4},
                         "hovertemplate": "probability %{z:.2e}<extra></extra>",
                         "meta": {"layer": "probability"}})
        if s is not None and float(np.nanmax(s.height_m) - np.nanmin(s.height_m)) > 0:
            self.layers["surface"] = "surface"
            data.append({"type": "contour", "name": "surface", "x": _typed(s.x_m / 1e3),
                         "y": _typed(s.y_m / 1e3), "z": _typed(s.height_m.T),
                         "contours": {"coloring": "none", "showlabels": False},
                         "ncontours": 14, "line": {"color": "#a08760", "width": 0.7},
                         "showscale": False, "hoverinfo": "skip",
                         "meta": {"layer": "surface"}})
        _, f2 = self._features
        _, t2 = self._tracks
        _, m2 = self._markers
        data += f2 + t2 + m2
        xr, yr = self._extent()
        layout = {
            "margin": {"l": 55, "r": 10, "t": 10, "b": 40}, "showlegend": False,
            "uirevision": "keep", "hovermode": "closest", "plot_bgcolor": "#ffffff",
            "xaxis": {"title": {"text": "x (km)"}, "range": list(xr), "constrain": "domain",
                      "showgrid": False, "zeroline": False, "tickformat": ".1f"},
            "yaxis": {"title": {"text": "y (km)"}, "range": list(yr), "scaleanchor": "x",
                      "scaleratio": 1, "showgrid": False, "zeroline": False,
                      "tickformat": ".1f"},
        }
        return {"data": data, "layout": layout,
                "markers": list(range(len(data) - len(m2), len(data)))}

    # --- time panels -----------------------------------------------------------------------

    def _meta(self, uav: str, sortie: int | None) -> dict:
        """A UAV's trace tag; with its sortie when there are several (the legend's keys)."""
        meta: dict[str, Any] = {"uav": uav}
        if sortie is not None and len(self.sorties) > 1:
            meta["sortie"] = sortie
        return meta

    def _series(self, tr: TrackTable, y: np.ndarray, row: int, *, name: str,
                **style) -> list[dict]:
        """One UAV's series in time panel ``row``, per sortie, as per-bin minima and maxima."""
        out = []
        for sortie, rows in _segments(tr):
            if not np.isfinite(y[rows]).any():
                continue
            t, v = _minmax(tr.col("t_s")[rows], y[rows], bins=max(
                20, int(self.bins * len(rows) / len(tr))))
            meta = self._meta(tr.uav, sortie)
            trace = {"type": "scatter", "mode": "lines", "name": name,
                     "x": _typed(self.tx(t)), "y": _typed(v),
                     "line": {"color": self.colors[tr.uav], "width": 1.2},
                     "xaxis": "x" if row == 1 else f"x{row}", "yaxis": f"y{row}" if row > 1
                     else "y", "meta": meta}
            trace.update(style)
            out.append(trace)
        return out

    def _hline(self, y: float, row: int, text: str, color="#000000", dash="dash") -> tuple:
        ref = "" if row == 1 else str(row)
        shape = {"type": "line", "xref": f"x{ref} domain", "yref": f"y{ref}", "x0": 0, "x1": 1,
                 "y0": y, "y1": y, "line": {"color": color, "width": 1.2, "dash": dash}}
        ann = {"xref": f"x{ref} domain", "yref": f"y{ref}", "x": 1, "y": y, "text": text,
               "showarrow": False, "xanchor": "right", "yanchor": "bottom",
               "font": {"size": 10, "color": color}}
        return shape, ann

    def timeline(self) -> dict:
        panels = ["altitude (m)", "over surface (m)", "distance (m)", "speed (m/s)",
                  "vertical (m/s)"]
        pc = self.run.report.get("pos_curve")
        has_pos = isinstance(pc, dict) and isinstance(pc.get("t_s"), list) and pc["t_s"]
        if has_pos:
            panels.append("POS (%)")
        n = len(panels)
        data: list[dict] = []
        shapes: list[dict] = []
        anns: list[dict] = []
        hov = "%{y:.1f}"
        # 1 altitude, and the surface under the first UAV
        if self.tracks:
            lead = self.tracks[0]
            ground = lead.col("alt_m") - lead.col("agl_m")
            if np.isfinite(ground).any():
                base = float(np.nanmin(ground)) - 20.0
                for sortie, rows in _segments(lead):
                    t, v = _minmax(lead.col("t_s")[rows], ground[rows], bins=self.bins)
                    data.append({"type": "scatter", "mode": "lines", "name": "base",
                                 "x": _typed(self.tx(t[[0, -1]])), "y": [base, base],
                                 "line": {"width": 0}, "hoverinfo": "skip",
                                 "showlegend": False, "meta": self._meta(lead.uav, sortie)})
                    data.append({"type": "scatter", "mode": "lines",
                                 "name": f"surface under {lead.uav}",
                                 "x": _typed(self.tx(t)), "y": _typed(v),
                                 "fill": "tonexty", "fillcolor": "rgba(201,185,143,0.55)",
                                 "line": {"color": "#9c8a68", "width": 0.8},
                                 "hovertemplate": "%{y:.0f} m",
                                 "meta": self._meta(lead.uav, sortie)})
        for tr in self.tracks:
            data += self._series(tr, tr.col("alt_m"), 1, name=tr.uav,
                                 hovertemplate="%{y:.0f} m")
            data += self._series(tr, tr.col("agl_m"), 2, name=tr.uav,
                                 hovertemplate="%{y:.0f} m")
            data += self._series(tr, tr.col("speed_mps"), 4, name=tr.uav,
                                 hovertemplate=hov + " m/s")
            data += self._series(tr, tr.col("vz_mps"), 5, name=tr.uav,
                                 hovertemplate=hov + " m/s")
        lim = _num(self.limits, "min_agl_m")
        if lim is not None:
            sh, an = self._hline(lim, 2, f"min {lim:g} m", "#b00020")
            shapes.append(sh)
            anns.append(an)
        ceil = _num(self.env, "ceiling_agl_m")
        if ceil is not None:
            sh, an = self._hline(ceil, 2, f"ceiling {ceil:g} m", "#b00020", "dot")
            shapes.append(sh)
            anns.append(an)
        data += self._distances(shapes, anns)
        for key, text, dash in (("max_speed_mps", "max", "dash"), ("min_speed_mps", "min", "dot")):
            v = _num(self.env, key)
            if v is not None:
                sh, an = self._hline(v, 4, f"{text} {v:g} m/s", "#b00020", dash)
                shapes.append(sh)
                anns.append(an)
        for key, sign, text in (("max_climb_mps", 1, "climb"), ("max_descent_mps", -1, "descent")):
            v = _num(self.env, key)
            if v is not None:
                sh, an = self._hline(sign * v, 5, f"{text} {v:g} m/s", "#b00020")
                if sign < 0:
                    an["yanchor"] = "top"
                shapes.append(sh)
                anns.append(an)
        if has_pos:
            data += self._pos(pc, n, shapes, anns)
        gap = 0.035
        h = (1.0 - gap * (n - 1)) / n
        layout: dict[str, Any] = {
            "height": 150 * n + 70, "margin": {"l": 60, "r": 20, "t": 10, "b": 45},
            "showlegend": False, "hovermode": "x unified", "uirevision": "keep",
            "plot_bgcolor": "#ffffff", "shapes": shapes, "annotations": anns,
        }
        rng = [float(self.tx(self.t0)), float(self.tx(self.t1))]
        for i, title in enumerate(panels, start=1):
            ref = "" if i == 1 else str(i)
            top = 1.0 - (i - 1) * (h + gap)
            xa = {"anchor": f"y{ref}", "showticklabels": i == n, "showgrid": True,
                  "gridcolor": "#eeeeee", "range": rng, "showspikes": True,
                  "spikemode": "across", "spikethickness": 1, "spikecolor": "#888888"}
            if i > 1:
                xa["matches"] = "x"
            if self.date_axis:
                xa.update(type="date", tickformat="%H:%M", hoverformat="%H:%M:%S")
            else:
                xa.update(hoverformat=".2f", ticksuffix=" h")
            if i == n:
                xa["title"] = {"text": "mission time (h:mm)" if self.date_axis
                               else "mission time (h)"}
            layout[f"xaxis{ref}"] = xa
            layout[f"yaxis{ref}"] = {"domain": [top - h, top], "anchor": f"x{ref}",
                                     "title": {"text": title, "font": {"size": 11}},
                                     "gridcolor": "#eeeeee", "zeroline": False,
                                     "fixedrange": True}          # zoom in time only
        layout["yaxis3"]["rangemode"] = "tozero"
        layout["yaxis4"]["rangemode"] = "tozero"
        if has_pos:
            layout[f"yaxis{n}"]["range"] = [0, 100]
        return {"data": data, "layout": layout, "panels": panels}

    def _distances(self, shapes, anns) -> list[dict]:
        tracks = self.tracks
        lim = _num(self.limits, "min_separation_m")
        if lim is not None:
            sh, an = self._hline(lim, 3, f"min separation {lim:g} m", "#b00020")
            shapes.append(sh)
            anns.append(an)
        if len(tracks) < 2:
            return []
        t = tracks[0].col("t_s")
        same = all(len(tr) == len(t) and np.array_equal(tr.col("t_s"), t) for tr in tracks)
        pos = []
        for tr in tracks:
            p = np.column_stack([tr.col("x_m"), tr.col("y_m"), tr.col("alt_m")])
            if not same:
                p = np.column_stack([np.interp(t, tr.col("t_s"), p[:, k]) for k in range(3)])
            pos.append(p)
        out = []
        closest = np.full(len(t), np.inf)
        greys = ("#8a8a8a", "#b0b0b0", "#6e6e6e", "#c4c4c4", "#9c9c9c")
        c = 0
        for a in range(len(tracks)):
            for b in range(a + 1, len(tracks)):
                d = np.linalg.norm(pos[a] - pos[b], axis=1)
                closest = np.minimum(closest, d)
                tt, dd = _minmax(t, d, bins=self.pair_bins)
                name = f"{tracks[a].uav} – {tracks[b].uav}"
                out.append({"type": "scatter", "mode": "lines", "name": name,
                            "x": _typed(self.tx(tt)), "y": _typed(dd),
                            "line": {"color": greys[c % len(greys)], "width": 1},
                            "hovertemplate": "%{y:.0f} m", "xaxis": "x3", "yaxis": "y3",
                            "meta": {"uavs": [tracks[a].uav, tracks[b].uav]}})
                c += 1
        tt, dd = _minmax(t, closest, bins=SERIES_BINS)
        out.append({"type": "scatter", "mode": "lines", "name": "closest pair",
                    "x": _typed(self.tx(tt)), "y": _typed(dd),
                    "line": {"color": "#000000", "width": 1.6}, "hovertemplate": "%{y:.0f} m",
                    "xaxis": "x3", "yaxis": "y3", "meta": {"layer": "closest"}})
        k = int(np.argmin(closest))
        out.append({"type": "scatter", "mode": "markers+text", "name": "closest approach",
                    "x": [float(self.tx(t[k]))], "y": [_r(closest[k], 1)],
                    "text": [f"closest {closest[k]:.1f} m at {_hms(t[k])}"],
                    "textposition": "top right", "textfont": {"size": 10},
                    "marker": {"color": "#000000", "size": 7, "symbol": "triangle-up"},
                    "hoverinfo": "skip", "xaxis": "x3", "yaxis": "y3",
                    "meta": {"layer": "closest"}})
        self.layers["closest"] = "closest pair"
        return out

    def _pos(self, pc: dict, row: int, shapes, anns) -> list[dict]:
        t = np.asarray([v if isinstance(v, (int, float)) else np.nan for v in pc["t_s"]], float)
        p = np.asarray([v if isinstance(v, (int, float)) else np.nan
                        for v in pc.get("pos", [])], float)
        if len(p) != len(t):
            return []
        ref = str(row)
        out = [{"type": "scatter", "mode": "lines", "name": "POS",
                "x": _typed(self.tx(t)), "y": _typed(100.0 * p),
                "line": {"color": "#1f3a93", "width": 1.8}, "hovertemplate": "POS %{y:.1f} %",
                "xaxis": f"x{ref}", "yaxis": f"y{ref}", "fill": "tozeroy",
                "fillcolor": "rgba(31,58,147,0.08)", "meta": {"layer": "pos"}}]
        final = _num(pc, "final_pos")
        for key, frac in (("t50_s", 0.5), ("t90_s", 0.9)):
            v = _num(pc, key)
            if v is None:
                continue
            shapes.append({"type": "line", "xref": f"x{ref}", "yref": f"y{ref} domain",
                           "x0": float(self.tx(v)), "x1": float(self.tx(v)), "y0": 0, "y1": 1,
                           "line": {"color": "#1f3a93", "width": 1, "dash": "dot"}})
            anns.append({"xref": f"x{ref}", "yref": f"y{ref} domain", "x": float(self.tx(v)),
                         "y": 1, "text": f"{int(frac * 100)} % of final at {_hms(v)}",
                         "showarrow": False, "xanchor": "left", "yanchor": "top",
                         "font": {"size": 10, "color": "#1f3a93"}})
        if final is not None:
            sh, an = self._hline(100 * final, row, f"final {100 * final:.1f} %", "#1f3a93", "dot")
            an["yanchor"] = "top"
            shapes.append(sh)
            anns.append(an)
        self.layers["pos"] = "POS"
        return out

    # --- the slider's table ----------------------------------------------------------------

    def anim(self) -> dict:
        """Every UAV's state at :data:`ANIM_STEPS` evenly spaced times."""
        n = ANIM_STEPS
        T = np.linspace(self.t0, self.t1, n)
        uavs = []
        for tr in self.tracks:
            t = tr.col("t_s")
            i = np.clip(np.searchsorted(t, T, side="right") - 1, 0, len(t) - 1)
            j = np.minimum(i + 1, len(t) - 1)
            dt = t[j] - t[i]
            f = np.where(dt > 0, (T - t[i]) / np.where(dt > 0, dt, 1.0), 0.0)
            f = np.clip(f, 0.0, 1.0)
            s = tr.sortie
            if s is not None:       # on the ground between two sorties: held where it landed
                f = np.where(s[i] != s[j], 0.0, f)

            def lerp(c):
                return c[i] + f * (c[j] - c[i])

            d = {"uav": tr.uav,
                 "x": _typed(lerp(tr.col("x_m")) / 1e3), "y": _typed(lerp(tr.col("y_m")) / 1e3),
                 "z": _typed(lerp(tr.col("alt_m"))), "agl": _typed(lerp(tr.col("agl_m"))),
                 "speed": _typed(tr.col("speed_mps")[i]), "vz": _typed(tr.col("vz_mps")[i])}
            if tr.phase is not None:
                names = sorted(set(tr.phase.tolist()), key=lambda p: (
                    _PHASES.index(p) if p in _PHASES else len(_PHASES), p))
                code = {p: k for k, p in enumerate(names)}
                d["phases"] = names
                d["phase"] = _typed(np.array([code[p] for p in tr.phase[i]]), "u1")
            if s is not None:
                d["sortie"] = _typed(s[i], "i4")
            uavs.append(d)
        return {"t": _typed(T, "f8"), "uavs": uavs}

    def build(self) -> dict:
        self._features = self.features()
        self._tracks = self.tracks_traces()
        self._markers = self.markers()
        view3d, mapfig, timeline = self.view3d(), self.map(), self.timeline()
        rep = self.run.report
        order = ["surface", "probability", "zones", "axes", "zigzag", "sectors", "no_fly",
                 "obstacles", "closest", "pos"]
        layers = [{"key": k, "label": self.layers[k]} for k in order if k in self.layers]
        checks = rep.get("checks") if isinstance(rep.get("checks"), dict) else {}
        cov = _num(rep, "pos_curve", "final_pos")
        if cov is None:
            cov = _num(rep, "coverage", "formation", "pos")
        summary = {"uavs": len(self.run.tracks), "duration": _hms(self.t1 - self.t0),
                   "pos": None if cov is None else round(100 * cov, 1),
                   "min_separation_m": _num(rep, "min_separation_m"),
                   "checks": {k: bool(v) for k, v in checks.items() if isinstance(v, bool)},
                   "crs": self.run.crs, "deviation_m": round(self.deviation, 1),
                   "vehicle": self.env.get("vehicle") if isinstance(self.env, dict) else None}
        return {
            "name": self.run.name, "summary": summary,
            "time": {"t0": self.t0, "t1": self.t1, "scale": self.tscale,
                     "offset": self.toffset, "date": self.date_axis},
            "uavs": [{"name": t.uav, "color": self.colors[t.uav], "team": t.team}
                     for t in self.run.tracks],
            "teams": self.teams, "sorties": self.sorties if len(self.sorties) > 1 else [],
            "layers": layers, "anim": self.anim(),
            "view3d": view3d, "map": mapfig, "timeline": timeline,
        }


def page_data(run: RunFolder) -> dict:
    """The page's figures and tables as one JSON-ready dict (what :func:`mission_html` embeds)."""
    return _Page(run).build()


def mission_html(run: RunFolder) -> str:
    """The viewer page of a run, one self-contained HTML document.

    Parameters
    ----------
    run : RunFolder
        From :func:`read_run`.

    Returns
    -------
    str
        HTML with plotly.js, the data and the page's script inline: it needs no network.
    """
    try:
        from plotly.offline import get_plotlyjs
    except ImportError:  # pragma: no cover - plotly is a core dependency
        raise OutputError("the html page needs plotly: pip install plotly") from None
    from fm2plan import __version__

    data = json.dumps(page_data(run), separators=(",", ":"), allow_nan=False,
                      ensure_ascii=False)
    data = data.replace("</", "<\\/")
    title = _escape(run.name)
    return (_HTML.replace("%TITLE%", title).replace("%VERSION%", __version__)
            .replace("%CSS%", _CSS).replace("%PLOTLYJS%", get_plotlyjs())
            .replace("%APP%", _APP).replace("%DATA%", data))


def _escape(s: str) -> str:
    return (s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
            .replace('"', "&quot;"))


# ---------------------------------------------------------------------------------------------
# page template, style and script (the data goes in a JSON script element)

_HTML = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="generator" content="fm2plan %VERSION%">
<title>%TITLE% · fm2plan viewer</title>
<style>%CSS%</style>
</head>
<body>
<header><h1>%TITLE%</h1><div id="summary"></div></header>
<div id="controls">
  <button id="play" type="button" title="play / pause (space)">&#9654;</button>
  <input id="slider" type="range" min="0" max="0" value="0" step="1" aria-label="mission time">
  <span id="clock">0:00:00</span>
  <label>speed <select id="speed"></select></label>
</div>
<main>
  <div id="view3d" class="panel"></div>
  <div id="map" class="panel"></div>
  <aside id="side"><div id="legend"></div><table id="readout"></table></aside>
</main>
<div id="timeline-box" class="panel"><div id="timeline"></div><div id="cursor"></div></div>
<footer>fm2plan %VERSION% · planning CRS <span id="crs"></span> · the tracks are drawn within
<span id="deviation"></span> m of every CSV row and the series as per-bin minima and maxima (the
CSV files hold every row) · drag to turn the 3D view, scroll to zoom; drag across a time panel
to zoom in time (double-click: whole mission), click it to move the slider there.</footer>
<script>%PLOTLYJS%</script>
<script id="fm2plan-data" type="application/json">%DATA%</script>
<script>%APP%</script>
</body>
</html>
"""

_CSS = """
body{font:13px/1.35 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0;color:#222;
background:#f5f5f3}
header{display:flex;align-items:baseline;gap:18px;padding:8px 14px 2px;flex-wrap:wrap}
h1{font-size:18px;margin:0}
#summary span{margin-right:14px;white-space:nowrap}
.ok{color:#1a7f37}.bad{color:#b00020;font-weight:600}
#controls{display:flex;align-items:center;gap:10px;padding:6px 14px}
#slider{flex:1}
#play{width:38px;height:28px;font-size:15px;cursor:pointer}
#clock{font-variant-numeric:tabular-nums;min-width:9em}
main{display:grid;grid-template-columns:minmax(0,1.35fr) minmax(0,1fr) 290px;gap:8px;
padding:0 14px}
.panel{background:#fff;border:1px solid #ddd;border-radius:4px}
#view3d,#map{height:max(440px,58vh)}
#side{background:#fff;border:1px solid #ddd;border-radius:4px;padding:6px 8px;overflow:auto;
max-height:max(440px,58vh);box-sizing:border-box}
#legend h3{font-size:12px;margin:6px 0 2px;color:#555;text-transform:uppercase;
letter-spacing:.04em}
#legend label{display:flex;align-items:center;gap:6px;cursor:pointer;padding:1px 0}
#legend .team{font-weight:600}
#legend .member{padding-left:16px}
#legend .chips{display:flex;flex-wrap:wrap;gap:0 10px}
#legend .mini{font-size:10px;padding:0 5px;margin-left:4px;cursor:pointer;text-transform:none}
.sw{display:inline-block;width:18px;height:4px;border-radius:2px}
#readout{border-collapse:collapse;margin-top:8px;width:100%;font-size:12px;
font-variant-numeric:tabular-nums}
#readout th,#readout td{padding:1px 3px;text-align:right;border-bottom:1px solid #eee}
#readout th:first-child,#readout td:first-child{text-align:left;white-space:nowrap}
#timeline-box{margin:8px 14px;position:relative}
#cursor{position:absolute;width:0;border-left:1.5px solid #000;pointer-events:none;display:none}
footer{padding:4px 14px 12px;color:#666;font-size:12px}
@media (max-width:1100px){main{grid-template-columns:1fr}#side{max-height:none}}
"""

_APP = r"""
(function () {
  "use strict";
  var D = JSON.parse(document.getElementById("fm2plan-data").textContent);
  var TYPES = {f4: Float32Array, f8: Float64Array, i4: Int32Array, u1: Uint8Array,
               i2: Int16Array};
  function arr(spec) {
    var bin = atob(spec.bdata), n = bin.length, buf = new ArrayBuffer(n);
    var u8 = new Uint8Array(buf);
    for (var i = 0; i < n; i++) u8[i] = bin.charCodeAt(i);
    return new TYPES[spec.dtype](buf);
  }
  function hms(s) {
    s = Math.max(0, Math.round(s));
    var h = Math.floor(s / 3600), m = Math.floor(s % 3600 / 60), r = s % 60;
    return h + ":" + (m < 10 ? "0" : "") + m + ":" + (r < 10 ? "0" : "") + r;
  }
  function fix(v, d) { return isFinite(v) ? v.toFixed(d) : "–"; }
  function el(tag, attrs, text) {
    var e = document.createElement(tag);
    for (var k in attrs || {}) e.setAttribute(k, attrs[k]);
    if (text != null) e.textContent = text;
    return e;
  }

  var T = arr(D.anim.t), N = T.length, TS = D.time.scale, T0 = D.time.offset;
  var U = D.anim.uavs.map(function (u) {
    var o = {name: u.uav, x: arr(u.x), y: arr(u.y), z: arr(u.z), agl: arr(u.agl),
             speed: arr(u.speed), vz: arr(u.vz), phases: u.phases || null};
    o.phase = u.phase ? arr(u.phase) : null;
    o.sortie = u.sortie ? arr(u.sortie) : null;
    return o;
  });
  var color = {};
  D.uavs.forEach(function (u) { color[u.name] = u.color; });

  var state = {uav: {}, sortie: {}, layer: {}, k: 0, playing: false, pending: null};
  D.uavs.forEach(function (u) { state.uav[u.name] = true; });
  D.sorties.forEach(function (s) { state.sortie[s] = true; });
  D.layers.forEach(function (l) { state.layer[l.key] = true; });

  var gd3 = document.getElementById("view3d"), gdm = document.getElementById("map"),
      gdt = document.getElementById("timeline");
  var slider = document.getElementById("slider"), clock = document.getElementById("clock"),
      play = document.getElementById("play"), speed = document.getElementById("speed");
  var config = {responsive: true, displaylogo: false, scrollZoom: true};

  // ---- header
  (function summary() {
    var s = D.summary, box = document.getElementById("summary");
    var parts = [s.uavs + " UAV" + (s.uavs > 1 ? "s" : ""), "duration " + s.duration];
    if (s.vehicle) parts.unshift(s.vehicle);
    if (s.pos != null) parts.push("POS " + s.pos + " %");
    if (s.min_separation_m != null)
      parts.push("closest approach " + s.min_separation_m.toFixed(1) + " m");
    parts.forEach(function (p) { box.appendChild(el("span", {}, p)); });
    Object.keys(s.checks).forEach(function (k) {
      box.appendChild(el("span", {"class": s.checks[k] ? "ok" : "bad"},
                         k.replace(/_ok$/, "") + (s.checks[k] ? " ✓" : " ✗")));
    });
    document.getElementById("crs").textContent = s.crs;
    document.getElementById("deviation").textContent = s.deviation_m;
  })();

  // ---- visibility: a trace is shown when its UAV(s), sortie, team and layer are on
  function shown(meta) {
    if (!meta) return true;
    if (meta.layer && !state.layer[meta.layer]) return false;
    if (meta.uav && !state.uav[meta.uav]) return false;
    if (meta.uavs && !meta.uavs.every(function (u) { return state.uav[u]; })) return false;
    if (meta.team && !D.uavs.some(function (u) {
      return u.team === meta.team && state.uav[u.name]; })) return false;
    if (meta.sortie != null && !meta.marker && !state.sortie[meta.sortie]) return false;
    return true;
  }
  var visPending = false;
  function applyVisibility() {        // once a frame, however many boxes changed
    if (visPending) return;
    visPending = true;
    requestAnimationFrame(function () { visPending = false; restyleVisibility(); });
  }
  function restyleVisibility() {
    [gd3, gdm, gdt].forEach(function (gd) {
      var idx = [], vis = [];
      gd.data.forEach(function (tr, i) {
        var v = shown(tr.meta);
        if ((tr.visible !== false) !== v) { idx.push(i); vis.push(v); }
      });
      if (idx.length) Plotly.restyle(gd, {visible: vis}, idx);
    });
  }

  // ---- legend
  function box(checked, onchange) {
    var c = el("input", {type: "checkbox"});
    c.checked = checked;
    c.addEventListener("change", function () { onchange(c.checked); applyVisibility(); });
    return c;
  }
  function uavRow(u, cls) {
    var lab = el("label", {"class": cls || "", "data-uav": u.name});
    lab.appendChild(box(true, function (on) { state.uav[u.name] = on; syncTeams(); }));
    var sw = el("span", {"class": "sw"});
    sw.style.background = u.color;
    lab.appendChild(sw);
    lab.appendChild(document.createTextNode(u.name));
    return lab;
  }
  var teamBoxes = [];
  function syncTeams() {
    teamBoxes.forEach(function (tb) {
      var on = tb.members.filter(function (m) { return state.uav[m]; }).length;
      tb.box.checked = on === tb.members.length;
      tb.box.indeterminate = on > 0 && on < tb.members.length;
    });
  }
  (function legend() {
    var L = document.getElementById("legend");
    L.appendChild(el("h3", {}, D.teams.length ? "Teams and UAVs" : "UAVs"));
    var free = D.uavs.filter(function (u) { return u.team == null; });
    D.teams.forEach(function (team) {
      var members = D.uavs.filter(function (u) { return u.team === team; });
      var lab = el("label", {"class": "team", "data-team": team});
      var names = members.map(function (m) { return m.name; });
      var b = box(true, function (on) {
        names.forEach(function (m) { state.uav[m] = on; });
        L.querySelectorAll("label[data-uav]").forEach(function (x) {
          if (names.indexOf(x.dataset.uav) >= 0) x.querySelector("input").checked = on;
        });
      });
      teamBoxes.push({box: b, members: names});
      lab.appendChild(b);
      lab.appendChild(document.createTextNode("team " + team));
      L.appendChild(lab);
      members.forEach(function (u) { L.appendChild(uavRow(u, "member")); });
    });
    free.forEach(function (u) { L.appendChild(uavRow(u)); });
    if (D.sorties.length) {
      var h = el("h3", {}, "Sorties ");
      var chips = el("div", {"class": "chips"});
      function all(on) {
        return function () {
          D.sorties.forEach(function (s) { state.sortie[s] = on; });
          chips.querySelectorAll("input").forEach(function (c) { c.checked = on; });
          applyVisibility();
        };
      }
      [["all", true], ["none", false]].forEach(function (a) {
        var b = el("button", {type: "button", "class": "mini", "data-sorties": a[0]}, a[0]);
        b.addEventListener("click", all(a[1]));
        h.appendChild(b);
      });
      L.appendChild(h);
      D.sorties.forEach(function (s) {
        var lab = el("label", {"data-sortie": s, title: "sortie " + s});
        lab.appendChild(box(true, function (on) { state.sortie[s] = on; }));
        lab.appendChild(document.createTextNode(String(s)));
        chips.appendChild(lab);
      });
      L.appendChild(chips);
    }
    L.appendChild(el("h3", {}, "Layers"));
    D.layers.forEach(function (l) {
      var lab = el("label", {"data-layer": l.key});
      lab.appendChild(box(true, function (on) { state.layer[l.key] = on; }));
      lab.appendChild(document.createTextNode(l.label));
      L.appendChild(lab);
    });
  })();

  // ---- readout of every UAV at the slider's time
  var readout = document.getElementById("readout");
  (function () {
    var head = el("tr");
    ["UAV", "alt m", "AGL m", "m/s", "nearest m"].forEach(function (h) {
      head.appendChild(el("th", {}, h));
    });
    readout.appendChild(head);
    U.forEach(function (u) {
      var tr = el("tr", {"data-uav": u.name});
      var td = el("td");
      var sw = el("span", {"class": "sw"});
      sw.style.background = color[u.name];
      td.appendChild(sw);
      td.appendChild(document.createTextNode(" " + u.name));
      tr.appendChild(td);
      for (var i = 0; i < 4; i++) tr.appendChild(el("td"));
      readout.appendChild(tr);
    });
  })();
  function phaseOf(u, k) { return u.phase ? u.phases[u.phase[k]] : null; }
  function updateReadout(k) {
    var rows = readout.querySelectorAll("tr[data-uav]");
    U.forEach(function (u, i) {
      var best = Infinity, who = "";
      U.forEach(function (v, j) {
        if (i === j) return;
        var dx = (u.x[k] - v.x[k]) * 1000, dy = (u.y[k] - v.y[k]) * 1000, dz = u.z[k] - v.z[k];
        var d = Math.sqrt(dx * dx + dy * dy + dz * dz);
        if (d < best) { best = d; who = v.name; }
      });
      var c = rows[i].children, ph = phaseOf(u, k);
      c[0].title = ph ? ph : "";
      c[1].textContent = fix(u.z[k], 0);
      c[2].textContent = fix(u.agl[k], 0);
      c[3].textContent = fix(u.speed[k], 1);
      c[4].textContent = U.length > 1 ? fix(best, 0) : "–";
      c[4].title = who;
    });
  }
  function markerText(u, k) {
    var ph = phaseOf(u, k);
    return hms(T[k]) + (ph ? " · " + ph : "") + (u.sortie ? " · sortie " + u.sortie[k] : "") +
      "<br>altitude " + fix(u.z[k], 0) + " m · over surface " + fix(u.agl[k], 0) + " m" +
      "<br>speed " + fix(u.speed[k], 1) + " m/s · vertical " + fix(u.vz[k], 1) + " m/s";
  }

  // ---- moving the formation
  // the time cursor over the time panels: a line of its own (a layout shape would redraw
  // every series at each step)
  var cursor = document.getElementById("cursor");
  function placeCursor() {
    var fl = gdt._fullLayout, xa = fl && fl.xaxis;
    if (!xa || !xa.l2p) return;
    var px = xa._offset + xa.l2p(T[state.k] * TS + T0);
    cursor.style.left = px + "px";
    cursor.style.top = fl.margin.t + "px";
    cursor.style.height = (fl.height - fl.margin.t - fl.margin.b) + "px";
    cursor.style.display = px < xa._offset || px > xa._offset + xa._length ? "none" : "block";
  }
  // 3D: the UAV and a line down to the surface under it; map: the UAV
  function markerUpdate(k) {
    var m = {x3: [], y3: [], z3: [], t3: [], x: [], y: [], text: []};
    U.forEach(function (u) {
      var x = u.x[k], y = u.y[k], z = u.z[k], g = z - u.agl[k], txt = markerText(u, k);
      m.x3.push([x, x]); m.y3.push([y, y]); m.z3.push([z, isFinite(g) ? g : z]);
      m.t3.push([txt, txt]); m.x.push([x]); m.y.push([y]); m.text.push([txt]);
    });
    return m;
  }
  var ready = false;                 // the panels are plotted (before: nothing to restyle)
  function draw(k) {
    if (!ready) return;
    var m = markerUpdate(k);
    Plotly.restyle(gd3, {x: m.x3, y: m.y3, z: m.z3, text: m.t3}, D.view3d.markers);
    Plotly.restyle(gdm, {x: m.x, y: m.y, text: m.text}, D.map.markers);
    placeCursor();
    updateReadout(k);
  }
  function setStep(k) {
    k = Math.max(0, Math.min(N - 1, k | 0));
    state.k = k;
    slider.value = k;
    clock.textContent = hms(T[k]) + " / " + hms(T[N - 1]);
    if (state.pending == null) {
      state.pending = k;
      requestAnimationFrame(function () { var j = state.pending; state.pending = null; draw(j); });
    } else {
      state.pending = k;
    }
  }
  function stepOfTime(t) {
    var lo = 0, hi = N - 1;
    while (hi - lo > 1) { var mid = (lo + hi) >> 1; if (T[mid] < t) lo = mid; else hi = mid; }
    return (t - T[lo] < T[hi] - t) ? lo : hi;
  }

  var span = T[N - 1] - T[0];
  [1, 10, 30, 60, 120, 300, 600, 1200, 3600].forEach(function (v) {
    var o = el("option", {value: v}, "×" + v);
    speed.appendChild(o);
  });
  var pick = [1, 10, 30, 60, 120, 300, 600, 1200, 3600].filter(function (v) {
    return span / v >= 40; });
  speed.value = pick.length ? pick[pick.length - 1] : 1;
  // playing: the time runs at the chosen speed; the formation is redrawn at most every other
  // frame's duration (a slow software-rendered 3D view still answers the pause)
  var last = null, simT = 0, drawnAt = 0, frame = 16;
  function tick(now) {
    if (!state.playing) return;
    if (last != null) {
      simT += (now - last) / 1000 * Number(speed.value);
      frame = 0.8 * frame + 0.2 * (now - last);
    }
    last = now;
    if (simT >= T[N - 1]) { simT = T[N - 1]; setStep(N - 1); stop(); return; }
    if (now - drawnAt >= Math.min(1000, 2 * frame)) { drawnAt = now; setStep(stepOfTime(simT)); }
    requestAnimationFrame(tick);
  }
  function start() {
    if (state.k >= N - 1) setStep(0);
    state.playing = true; last = null; simT = T[state.k];
    play.innerHTML = "&#10073;&#10073;";
    requestAnimationFrame(tick);
  }
  function stop() { state.playing = false; play.innerHTML = "&#9654;"; }

  slider.max = N - 1;
  slider.addEventListener("input", function () { if (state.playing) simT = T[slider.value | 0];
                                                 setStep(slider.value | 0); });
  play.addEventListener("click", function () { if (state.playing) stop(); else start(); });
  document.addEventListener("keydown", function (e) {
    // space plays or pauses (a focused button or field handles its own keys)
    var own = ["INPUT", "SELECT", "BUTTON", "TEXTAREA"].indexOf(e.target.tagName) >= 0;
    if (e.code === "Space" && !own) {
      e.preventDefault(); if (state.playing) stop(); else start();
    }
  });

  // the markers start at the first step (set before plotting: no redraw)
  (function () {
    var m = markerUpdate(0);
    D.view3d.markers.forEach(function (i, j) {
      var tr = D.view3d.data[i];
      tr.x = m.x3[j]; tr.y = m.y3[j]; tr.z = m.z3[j]; tr.text = m.t3[j];
    });
    D.map.markers.forEach(function (i, j) {
      var tr = D.map.data[i];
      tr.x = m.x[j]; tr.y = m.y[j]; tr.text = m.text[j];
    });
  })();
  performance.mark("fm2plan:data");
  Plotly.newPlot(gdm, D.map.data, D.map.layout, config).then(function () {
    performance.mark("fm2plan:map");
    return Plotly.newPlot(gdt, D.timeline.data, D.timeline.layout, config);
  }).then(function () {
    performance.mark("fm2plan:timeline");
    return Plotly.newPlot(gd3, D.view3d.data, D.view3d.layout, config);
  }).then(function () {
    performance.mark("fm2plan:view3d");
    gdt.on("plotly_click", function (ev) {
      if (!ev.points || !ev.points.length) return;
      var x = ev.points[0].x;
      var t = ((typeof x === "string" ? Date.parse(x.replace(" ", "T") + "Z") : x) - T0) / TS;
      if (isFinite(t)) setStep(stepOfTime(t));
    });
    gdt.on("plotly_relayout", placeCursor);
    gdt.on("plotly_afterplot", placeCursor);
    ready = true;
    if (state.k) draw(state.k);      // the slider was moved while the panels were plotted
    clock.textContent = hms(T[state.k]) + " / " + hms(T[N - 1]);
    placeCursor();
    updateReadout(state.k);
    window.fm2plan = {data: D, setStep: setStep, state: state,
                      graphs: {view3d: gd3, map: gdm, timeline: gdt}};
    performance.mark("fm2plan:ready");
    document.body.setAttribute("data-ready", "1");
  });
})();
"""
