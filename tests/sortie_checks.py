"""Helpers of ``tests/test_sorties.py``: sortie missions written as files, and independent
measurements of a sortie run read back from its output files.

Setting up (:func:`sortie_scenario`) uses the library once, before any run, to see where the
search zones fall on a random scenario of :mod:`tests.scenarios`, so that the no-fly polygon cuts
across part of a zone, the mast stands inside one and the launch site is outside every zone, on
the map and clear of both. Everything measured afterwards (:func:`read_rows`, :func:`sorties_of`,
:func:`phase_runs`, :func:`cylinder_distance`, :func:`swath_area`, ...) reads only the output
files (CSV rows, ``report.json``, ``mission.geojson``) with numpy, shapely and rasterio.
"""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import yaml

__all__ = [
    "PHASE_ORDER",
    "assert_transit_budget",
    "cylinder_distance",
    "features",
    "lonlat_polygon",
    "phase_runs",
    "phases_in_order",
    "read_rows",
    "segment_samples",
    "sortie_scenario",
    "sorties_of",
    "swath_area",
    "to_crs",
    "write_mission",
    "zone_polygons",
]

#: A sortie's phases in the order they are flown (``ground`` may also open and close it).
PHASE_ORDER = ("takeoff", "transit", "survey", "return", "landing")
_SORTIE_RE = re.compile(r"^(ground,)*takeoff,transit,survey(,transit,survey)*,return,landing(,ground)*$")


# ---------------------------------------------------------------------------------------------
# writing the missions


def write_mission(path: Path, mission: dict) -> Path:
    path = Path(path)
    path.write_text(yaml.safe_dump(mission, sort_keys=False, default_flow_style=None, width=100))
    return path


def _geojson(path: Path, features: list[dict]) -> Path:
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    return path


def lonlat_polygon(terrain, xy: np.ndarray) -> list[list[float]]:
    """A closed lon/lat ring (rounded to 7 decimals) of metric vertices ``xy`` (n, 2)."""
    lon, lat = terrain.to_lonlat(xy[:, 0], xy[:, 1])
    ring = [[round(float(a), 7), round(float(b), 7)] for a, b in zip(lon, lat)]
    return ring + [ring[0]]


def sortie_scenario(
    folder: Path,
    seed: int,
    *,
    kind: str,
    vehicle: str,
    shape: str,
    no_fly: bool = True,
    mast: bool = True,
    clear_m: float = 700.0,
) -> dict:
    """A random scenario with a launch site, a no-fly polygon across part of the largest zone
    and a mast inside it.

    Returns
    -------
    dict
        ``mission`` (the YAML as a dict, without ``launch`` / ``flight.endurance_s``; its
        airspace file paths are absolute), ``launch`` ([lon, lat]), ``no_fly`` (the lon/lat
        ring or None), ``mast`` (dict ``lonlat``, ``height_m``, ``radius_m`` or None),
        ``folder``, ``lane_spacing_m``, and for the bad-input tests ``zone_point`` (a lon/lat inside the
        no-fly polygon) and ``mast_near`` (a lon/lat 5 m from the mast).
    """
    from scipy.ndimage import distance_transform_edt

    from fm2plan.mission import load_mission
    from fm2plan.plan import team as pipeline
    from tests.scenarios import make_scenario

    folder = Path(folder)
    path = make_scenario(folder, seed, kind=kind, vehicle=vehicle, shape=shape)
    m = yaml.safe_load(path.read_text())
    m["output"]["formats"] = ["geojson", "csv", "plan", "waypoints", "gpx"]
    write_mission(path, m)

    r = pipeline.run(load_mission(path), until="skeleton")
    g, terrain = r.inputs.grid, r.inputs.terrain
    X, Y = g.mesh()
    lab = r.zones.labels
    big = np.argmax(np.bincount(lab[lab > 0].ravel()))
    zx, zy = X[lab == big], Y[lab == big]
    x0, x1, y0, y1 = zx.min(), zx.max(), zy.min(), zy.max()
    out = {
        "folder": folder,
        "lane_spacing_m": float(m["coverage"]["lane_spacing_m"]),
        "no_fly": None,
        "mast": None,
    }
    airspace = dict(m.get("airspace") or {})
    nf_xy = None
    if no_fly:
        # a strip across the west fifth of the zone, from 300 m outside it
        xa, xb = x0 - 300.0, x0 + 0.2 * (x1 - x0)
        ya, yb = y0 + 0.4 * (y1 - y0), y0 + 0.6 * (y1 - y0)
        nf_xy = np.array([[xa, ya], [xb, ya], [xb, yb], [xa, yb]])
        ring = lonlat_polygon(terrain, nf_xy)
        poly = {"type": "Polygon", "coordinates": [ring]}
        _geojson(
            folder / "nofly.geojson",
            [{"type": "Feature", "geometry": poly, "properties": {"name": "school"}}],
        )
        airspace["no_fly"] = str(folder / "nofly.geojson")
        out["no_fly"] = ring
        c = nf_xy.mean(axis=0)
        lon, lat = terrain.to_lonlat(c[:1], c[1:])
        out["zone_point"] = [float(lon[0]), float(lat[0])]
    mast_xy = None
    if mast:
        # inside the zone, east of its centre: sticks through the flight level
        target = np.array([x0 + 0.7 * (x1 - x0), 0.5 * (y0 + y1)])
        k = np.argmin(np.hypot(zx - target[0], zy - target[1]))
        mast_xy = np.array([zx[k], zy[k]])
        lon, lat = terrain.to_lonlat(mast_xy[:1], mast_xy[1:])
        h = float(m["flight"]["height_agl_m"]) + 30.0
        out["mast"] = {
            "lonlat": [round(float(lon[0]), 7), round(float(lat[0]), 7)],
            "height_m": h,
            "radius_m": 30.0,
        }
        point = {"type": "Point", "coordinates": out["mast"]["lonlat"]}
        _geojson(
            folder / "obstacles.geojson",
            [{"type": "Feature", "geometry": point, "properties": {"name": "mast", "height_m": h}}],
        )
        airspace["obstacles"] = str(folder / "obstacles.geojson")
        lon, lat = terrain.to_lonlat(mast_xy[:1] + 5.0, mast_xy[1:])
        out["mast_near"] = [float(lon[0]), float(lat[0])]
    if airspace:
        m["airspace"] = airspace

    # the launch: outside every zone by 150 m, ``clear_m`` from the no-fly strip, 300 m from the
    # mast, 30 % of the map from its edges; the nearest such cell to the zones
    d = distance_transform_edt(lab == 0) * g.cell
    edge = np.minimum.reduce([X - g.bounds[0], g.bounds[2] - X, Y - g.bounds[1], g.bounds[3] - Y])
    ok = (d > 150.0) & (edge > 0.3 * min(g.nx, g.ny) * g.cell)
    if nf_xy is not None:
        from shapely import Polygon, distance

        ok &= distance(Polygon(nf_xy), _points(X, Y)) > clear_m
    if mast_xy is not None:
        ok &= np.hypot(X - mast_xy[0], Y - mast_xy[1]) > 300.0
    sea = terrain.sea_level_m
    if sea is not None and kind != "flat_sea":
        ok &= terrain.height > sea + 1.0
    i = np.flatnonzero(ok.ravel())
    assert len(i), "no launch site on this scenario"
    k = i[np.argmin(d.ravel()[i])]
    lon, lat = terrain.to_lonlat(X.ravel()[k : k + 1], Y.ravel()[k : k + 1])
    out["launch"] = [round(float(lon[0]), 7), round(float(lat[0]), 7)]
    out["mission"] = m
    return out


def _points(X, Y):
    import shapely

    return shapely.points(X, Y)


# ---------------------------------------------------------------------------------------------
# reading a run back


def assert_transit_budget(a: dict, max_speed_mps: float) -> None:
    """On one UAV's CSV rows (:func:`read_rows`) every sortie's transit and return (the segments
    between two such rows) take at most 1.5 × their ground length / ``max_speed_mps`` + 120 s
    (issue 22's budget, the shared checker's rule)."""
    fly = np.isin(a["phase"], ["transit", "return"])
    seg = fly[:-1] & fly[1:]
    xy = np.column_stack([a["x_m"], a["y_m"]])
    for k in np.unique(a["sortie"]):
        s = seg & (a["sortie"][:-1] == k)
        took = float(np.diff(a["t_s"])[s].sum())
        length = float(np.hypot(*np.diff(xy, axis=0)[s].T).sum())
        assert took <= 1.5 * length / max_speed_mps + 120.0, (k, took, length)


def read_rows(path: Path) -> dict:
    """A ``<uav>.csv`` as float columns, ``sortie`` as int and ``phase`` as str arrays."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    out = {}
    for k in rows[0]:
        if k == "phase":
            out[k] = np.array([r[k] for r in rows])
        elif k == "sortie":
            out[k] = np.array([int(r[k]) for r in rows])
        else:
            out[k] = np.array([float(r[k]) for r in rows])
    return out


def lift_touch(rows: dict, idx: np.ndarray) -> tuple[int, int]:
    """Row indices of lift-off and touchdown measured on the altitudes alone: the last row at
    the sortie's first (ground) altitude before the UAV rises, the first row back at its last
    (ground) altitude after it comes down (1 cm)."""
    z = rows["alt_m"][idx]
    up = np.flatnonzero(z > z[0] + 0.01)
    down = np.flatnonzero(z > z[-1] + 0.01)
    return int(idx[up[0] - 1]), int(idx[down[-1] + 1])


def sorties_of(rows: dict) -> list[np.ndarray]:
    """Row indices of each sortie, in order (the ``sortie`` column's values 1..K)."""
    s = rows["sortie"]
    return [np.flatnonzero(s == k) for k in range(1, int(s.max()) + 1)]


def phase_runs(phases) -> list[str]:
    """The phases with consecutive repeats collapsed: ``[ground, takeoff, transit, ...]``."""
    out = []
    for p in phases:
        if not out or out[-1] != p:
            out.append(str(p))
    return out


def phases_in_order(phases) -> bool:
    """ground*, takeoff, transit, survey, return, landing, ground* — each once, in that order,
    but for the links between zones a survey flies as transits (survey, transit, survey)."""
    return bool(_SORTIE_RE.match(",".join(phase_runs(phases))))


def cylinder_distance(p: np.ndarray, centre, radius: float, base: float, top: float) -> np.ndarray:
    """Euclidean distance from points ``p`` (n, 3) to the solid vertical cylinder of ``radius``
    around ``centre`` (x, y) between the altitudes ``base`` and ``top`` (0 inside)."""
    p = np.asarray(p, float)
    dh = np.maximum(np.hypot(p[:, 0] - centre[0], p[:, 1] - centre[1]) - radius, 0.0)
    dz = np.maximum.reduce([p[:, 2] - top, base - p[:, 2], np.zeros(len(p))])
    return np.hypot(dh, dz)


def segment_samples(p: np.ndarray, n: int = 11) -> np.ndarray:
    """``n`` evenly spaced points of every segment between consecutive rows ``p`` (m, k)."""
    p = np.asarray(p, float)
    s = np.linspace(0.0, 1.0, n)[None, :, None]
    return (p[:-1, None, :] + s * (p[1:, None, :] - p[:-1, None, :])).reshape(-1, p.shape[1])


def features(outdir: Path, kind: str) -> list[dict]:
    fc = json.loads((Path(outdir) / "mission.geojson").read_text())
    return [f for f in fc["features"] if f["properties"]["kind"] == kind]


def to_crs(crs: str, lon, lat) -> tuple[np.ndarray, np.ndarray]:
    """lon/lat to the report's planning CRS with rasterio.warp directly."""
    from rasterio.warp import transform

    x, y = transform("EPSG:4326", crs, list(map(float, np.ravel(lon))), list(map(float, np.ravel(lat))))
    return np.asarray(x), np.asarray(y)


def zone_polygons(outdir: Path, crs: str):
    """The union of the ``zone`` polygons of mission.geojson in the planning CRS (shapely)."""
    from shapely.geometry import Polygon, shape
    from shapely.ops import unary_union

    polys = []
    for f in features(outdir, "zone"):
        g = shape(f["geometry"])
        for poly in getattr(g, "geoms", [g]):
            rings = []
            for ring in [poly.exterior, *poly.interiors]:
                c = np.asarray(ring.coords)
                x, y = to_crs(crs, c[:, 0], c[:, 1])
                rings.append(np.column_stack([x, y]))
            polys.append(Polygon(rings[0], rings[1:]))
    return unary_union(polys)


def swath_area(lines: list[np.ndarray], width: float, zones) -> float:
    """Area (m²) of the zones within ``width / 2`` of the polylines (flat buffers)."""
    from shapely.geometry import LineString
    from shapely.ops import unary_union

    parts = [LineString(xy).buffer(0.5 * width) for xy in lines if len(xy) >= 2]
    return float(unary_union(parts).intersection(zones).area)
