"""The folder reader of the viewer: a run's output folder (or what ``run`` writes into it) as one
:class:`RunFolder`, and the coarse surface ``viewer.npz`` (:mod:`fm2plan.io.viewer` notes).
"""

from __future__ import annotations

import io
import json
import logging
import math
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from fm2plan.errors import InputError

__all__ = [
    "HTML_FILE",
    "MAX_SURFACE",
    "SURFACE_FILE",
    "RunFolder",
    "Surface",
    "TrackTable",
    "load_surface",
    "read_run",
    "run_folder",
    "save_surface",
    "surface_grid",
]

log = logging.getLogger("fm2plan.io.viewer")

HTML_FILE = "mission.html"
SURFACE_FILE = "viewer.npz"
MAX_SURFACE = 150  # nodes a side of the downsampled surface
_NUMERIC = ("t_s", "x_m", "y_m", "alt_m", "agl_m", "rel_speed", "speed_mps", "vz_mps", "sortie")
_REQUIRED = ("t_s", "x_m", "y_m", "alt_m")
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
    pod : ndarray, shape (nx, ny), float32, or None
        The plan's probability of detection, mean over the coarse cell around each node.
    seabed_m : ndarray, shape (nx, ny), float32, or None
        A surface leader's mission: the DEM itself at the nodes (the seabed under the sea
        surface ``height_m``), drawn below it; None otherwise.
    area_km2 : ndarray, shape (nx, ny), float32, or None
        Ground area of the coarse cell around each node, km² (None: the nodes' spacing squared).
    """

    x_m: np.ndarray
    y_m: np.ndarray
    height_m: np.ndarray
    prob: np.ndarray | None
    crs: str
    pod: np.ndarray | None = None
    seabed_m: np.ndarray | None = None
    area_km2: np.ndarray | None = None

    def prob_per_km2(self) -> np.ndarray | None:
        """The probability per km² at each node (mass over the coarse cell's area): the unit of
        ``posterior.tif`` and of ``mission.png``'s colour bar."""
        if self.prob is None:
            return None
        area = self.area_km2
        if area is None:
            dx = float(np.diff(self.x_m).mean()) if len(self.x_m) > 1 else 1.0
            dy = float(np.diff(self.y_m).mean()) if len(self.y_m) > 1 else dx
            area = np.full(self.prob.shape, dx * dy / 1e6)
        return (np.asarray(self.prob, np.float64) / np.asarray(area, np.float64)).astype(np.float32)

    def height_at(self, x, y, *, seabed: bool = False) -> np.ndarray:
        """Bilinear surface altitude at metric points (clamped at the edge), metres; with
        ``seabed`` the seabed's (the DEM below the sea; requires :attr:`seabed_m`)."""
        from fm2plan.core.gridops import bilinear

        fi = np.interp(np.asarray(x, float), self.x_m, np.arange(len(self.x_m)))
        fj = np.interp(np.asarray(y, float), self.y_m, np.arange(len(self.y_m)))
        grid = self.seabed_m if seabed else self.height_m
        return bilinear(np.asarray(grid, np.float64), fi, fj)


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


def surface_grid(terrain, prob=None, *, pod=None, max_nodes: int = MAX_SURFACE) -> Surface:
    """Downsample the planning surface and probability for the viewer.

    Parameters
    ----------
    terrain : Terrain
        ``height`` (nx, ny) on ``grid``.
    prob : array_like, shape (nx, ny), float, optional
        Probability mass per planning cell.
    pod : array_like, shape (nx, ny), float, optional
        The plan's POD per planning cell (averaged over the coarse cell).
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
    p = area = None
    if prob is not None:
        p = _block_sum(np.nan_to_num(np.asarray(prob, dtype=np.float64)), k)
        p = p.astype(np.float32)
        area = (_block_sum(np.ones(g.shape), k) * (g.cell * g.cell / 1e6)).astype(np.float32)
    d = None
    if pod is not None:
        ones = _block_sum(np.ones(g.shape), k)
        d = (_block_sum(np.nan_to_num(np.asarray(pod, dtype=np.float64)), k) / ones).astype(np.float32)
    seabed = getattr(terrain, "seabed", None)
    return Surface(
        x_m=g.xs[::k].astype(np.float64),
        y_m=g.ys[::k].astype(np.float64),
        height_m=h[::k, ::k].astype(np.float32),
        prob=p,
        crs=str(g.crs),
        pod=d,
        seabed_m=None if seabed is None else np.asarray(seabed)[::k, ::k].astype(np.float32),
        area_km2=area,
    )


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
    arrays = {
        "x_m": surface.x_m.astype(np.float64),
        "y_m": surface.y_m.astype(np.float64),
        "height_m": surface.height_m.astype(np.float32),
        "crs": np.array(surface.crs),
    }
    if surface.prob is not None:
        arrays["prob"] = surface.prob.astype(np.float32)
    if surface.pod is not None:
        arrays["pod"] = surface.pod.astype(np.float32)
    if surface.seabed_m is not None:
        arrays["seabed_m"] = surface.seabed_m.astype(np.float32)
    if surface.area_km2 is not None:
        arrays["area_km2"] = surface.area_km2.astype(np.float32)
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
            pod = z["pod"] if "pod" in z.files else None
            seabed = z["seabed_m"] if "seabed_m" in z.files else None
            area = z["area_km2"] if "area_km2" in z.files else None
            crs = str(z["crs"].reshape(-1)[0])
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as e:
        raise InputError(f"cannot read {SURFACE_FILE}: {e}", str(path)) from None
    if h.shape != (len(x), len(y)) or any(
        a is not None and a.shape != h.shape for a in (prob, pod, seabed, area)
    ):
        raise InputError(f"{SURFACE_FILE}: array shapes do not agree", str(path))
    return Surface(x_m=x, y_m=y, height_m=h, prob=prob, crs=crs, pod=pod, seabed_m=seabed, area_km2=area)


def read_run(out_dir) -> RunFolder:
    """Read what the viewer needs from a run's output folder.

    Raises
    ------
    InputError
        Not a folder, no readable ``report.json``, a UAV's CSV missing or unreadable.
    """
    out = Path(out_dir)
    if not out.is_dir():
        raise InputError("output folder not found" if not out.exists() else "not a folder", str(out))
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


def _folder(
    out: Path, report: dict, tracks: list[TrackTable], features: list[dict] | None, surface: Surface | None
) -> RunFolder:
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
            raise InputError(
                f"{SURFACE_FILE} is in {surface.crs}, the report in {report['crs']}", str(out / SURFACE_FILE)
            )
    else:
        log.warning("no %s in %s: the page has no surface and no probability map", SURFACE_FILE, out)
    features = _metric_features(features, report["crs"])
    return RunFolder(
        name=str(report.get("name") or out.name),
        crs=report["crs"],
        report=report,
        tracks=tracks,
        features=features,
        surface=surface,
    )


def run_folder(
    out_dir, report_text: str, tables: dict, features: list[dict] | None, surface: Surface | None
) -> RunFolder:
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
        cols = {c: np.ascontiguousarray(values[c], dtype=np.float64) for c in _NUMERIC if c in values}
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
    for run in runs:  # a check holds for the operation when it holds for every team
        for key, v in (run.report.get("checks") or {}).items():
            checks[key] = bool(checks.get(key, True) and v)
    seps = [
        v
        for v in (report.get("min_separation_within_m"), report.get("min_separation_across_m"))
        if isinstance(v, (int, float))
    ]
    merged = dict(first.report)
    merged.update(
        name=report.get("name") or out.name,
        pos_curve=None,
        checks=checks,
        coverage={"formation": {"pos": report.get("pos")}},
        min_separation_m=min(seps) if seps else None,
        uavs=[{"uav": t.uav, "team": t.team} for t in tracks],
    )
    features: list[dict] = []
    gj = out / "mission.geojson"
    if gj.is_file():
        try:
            fc = json.loads(gj.read_text(encoding="utf-8"))
            features = [
                f
                for f in fc.get("features", [])
                if isinstance(f, dict) and (f.get("properties") or {}).get("kind") != "trajectory"
            ]
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, AttributeError) as e:
            raise InputError(f"cannot read mission.geojson: {e}", str(gj)) from None
    surface = load_surface(out / SURFACE_FILE) if (out / SURFACE_FILE).is_file() else first.surface
    return RunFolder(
        name=str(merged["name"]),
        crs=report["crs"],
        report=merged,
        tracks=tracks,
        features=_metric_features(features, report["crs"]),
        surface=surface,
    )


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
            a = np.loadtxt(
                rows, delimiter=",", usecols=[header.index(c) for c in num], dtype=np.float64, ndmin=2
            )
        else:
            a = np.zeros((0, len(num)))
        phase = None
        if "phase" in header:
            phase = (
                np.loadtxt(rows, delimiter=",", usecols=[header.index("phase")], dtype=str, ndmin=1)
                if rows
                else np.zeros(0, dtype=str)
            )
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
    keep = [
        f
        for f in features
        if (f.get("properties") or {}).get("kind") not in (None, "trajectory")
        and isinstance(f.get("geometry"), dict)
    ]
    try:
        parts = [
            [
                np.asarray(r, dtype=np.float64).reshape(-1, len(r[0]))[:, :2]
                for r in _rings(f["geometry"])
                if r
            ]
            for f in keep
        ]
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
            metric.append(xy[k : k + len(p)])
            k += len(p)
        out.append(
            {
                "kind": f["properties"]["kind"],
                "properties": f["properties"],
                "geometry_type": f["geometry"].get("type"),
                "parts": metric,
            }
        )
    return out
