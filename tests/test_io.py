"""Output writers (fm2plan.io) and mission metrics, checked with independent parsers.

Files are written for real into ``tmp_path`` and read back with ``json``, ``csv``,
``xml.etree`` and plain line parsing; lon/lat are checked against ``rasterio.warp.transform``
called directly; metrics against analytic values.
"""

from __future__ import annotations

import csv
import datetime as dt
import io
import json
import math
import os
import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from rasterio.warp import transform as rio_transform

from fm2plan.core import geometry, measures
from fm2plan.core.model import Formation, Grid, Path2D, Path3D, Track, Zone, Zones
from fm2plan.core.terrain import Terrain
from fm2plan.coverage import detection
from fm2plan.errors import OutputError
from fm2plan.io import flightplans, geojson, report, tables
from fm2plan.io import staging as atomic

CRS = "EPSG:32619"  # UTM 19N (Mount Washington)


# ---------------------------------------------------------------------------------------------
# small synthetic values, built by hand


def make_grid(nx=40, ny=30, cell=30.0) -> Grid:
    return Grid(crs=CRS, x0=316000.0, y0=4905000.0, cell=cell, nx=nx, ny=ny)


def make_terrain(grid: Grid | None = None) -> Terrain:
    g = grid or make_grid()
    X, Y = g.mesh()
    cx, cy = g.x0 + 0.5 * g.nx * g.cell, g.y0 + 0.5 * g.ny * g.cell
    h = 1200.0 + 300.0 * np.exp(-((X - cx) ** 2 + (Y - cy) ** 2) / (2 * 200.0**2))
    return Terrain.from_array(h, g, vertical_datum="EGM96 geoid (test)")


def make_track(terrain: Terrain, uav="leader", n=200, dx=0.0, dy=0.0, seed=0) -> Track:
    g = terrain.grid
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, n)
    x = g.x0 + 50 + dx + s * (g.nx - 4) * g.cell
    y = g.y0 + 0.5 * g.ny * g.cell + dy + 150.0 * np.sin(6 * np.pi * s)
    z = terrain.height_at(x, y) + 60.0 + rng.normal(0.0, 0.5, n)
    xyz = np.stack([x, y, z], axis=1)
    t = s * 600.0
    rel = 0.5 + 0.5 * np.cos(s * 7.0) ** 2
    vel = np.diff(xyz, axis=0) / np.diff(t)[:, None]
    vel = np.vstack([vel, vel[-1:]])
    return Track(
        uav=uav,
        t=t,
        xyz=xyz,
        agl=z - terrain.height_at(x, y),
        rel_speed=rel,
        speed_mps=np.linalg.norm(vel, axis=1),
        vz_mps=vel[:, 2],
    )


def make_zones(grid: Grid, *, clockwise=False) -> Zones:
    labels = np.zeros(grid.shape, dtype=np.int32)
    labels[5:20, 5:15] = 1
    xmin, ymin = grid.x0 + 4.5 * grid.cell, grid.y0 + 4.5 * grid.cell
    xmax, ymax = grid.x0 + 19.5 * grid.cell, grid.y0 + 14.5 * grid.cell
    ring = np.array([[xmin, ymin], [xmax, ymin], [xmax, ymax], [xmin, ymax], [xmin, ymin]])
    if clockwise:
        ring = ring[::-1].copy()
    axis = np.array([[xmin + 30, 0.5 * (ymin + ymax)], [xmax - 30, 0.5 * (ymin + ymax)]])
    z = Zone(label=1, area_m2=150.0 * grid.cell_area, poa=0.61, axis=axis, outline=ring)
    return Zones(grid=grid, labels=labels, level=1e-7, zones=[z])


def make_zigzag(grid: Grid) -> Path2D:
    xs = [grid.x0 + 5 * grid.cell, grid.x0 + 19 * grid.cell]
    pts = []
    for k, y in enumerate(grid.y0 + grid.cell * np.arange(5, 15, 3)):
        a, b = xs if k % 2 == 0 else xs[::-1]
        pts += [[a, y], [b, y]]
    xy = np.array(pts)
    kind = np.array([0, 1] * (len(pts) // 2), dtype=np.int8)
    return Path2D(xy=xy, kind=kind, zone=np.ones(len(pts), dtype=np.int32), lane_spacing_m=90.0)


def ref_lonlat(x, y):
    lon, lat = rio_transform(CRS, "EPSG:4326", list(map(float, x)), list(map(float, y)))
    return np.asarray(lon), np.asarray(lat)


def dist_to_polyline(p, poly):
    """Independent distance of a point (d,) or points (n, d) to a polyline (m, d): brute force
    over all segments, point-to-segment."""
    p = np.atleast_2d(np.asarray(p, float))
    a, b = poly[:-1], poly[1:]
    ab = b - a  # (m-1, d)
    L = np.einsum("ij,ij->i", ab, ab)
    ap = p[:, None, :] - a[None, :, :]  # (n, m-1, d)
    t = np.where(L > 0, np.einsum("nij,ij->ni", ap, ab) / np.where(L > 0, L, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    d = np.linalg.norm(ap - t[..., None] * ab[None], axis=2)
    return d.min(axis=1) if len(p) > 1 else float(d.min())


# ---------------------------------------------------------------------------------------------
# atomic writes


def test_write_text_refuses_overwrite_and_names_file(tmp_path):
    f = tmp_path / "sub" / "report.json"
    atomic.write_text(f, "one\n")
    assert f.read_text() == "one\n"
    with pytest.raises(OutputError) as e:
        atomic.write_text(f, "two\n")
    assert "report.json" in str(e.value) and "use --overwrite" in str(e.value)
    assert f.read_text() == "one\n"
    atomic.write_text(f, "two\n", overwrite=True)
    assert f.read_text() == "two\n"
    assert sorted(os.listdir(f.parent)) == ["report.json"]  # no temporaries left


def test_atomic_path_error_leaves_nothing(tmp_path):
    f = tmp_path / "mission.png"
    with pytest.raises(RuntimeError):
        with atomic.atomic_path(f) as tmp:
            tmp.write_bytes(b"half a file")
            assert tmp.parent == tmp_path and tmp != f
            raise RuntimeError("boom")
    assert os.listdir(tmp_path) == []
    # an existing file survives an error during an overwrite
    f.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic.atomic_path(f, overwrite=True) as tmp:
            tmp.write_bytes(b"new")
            raise RuntimeError("boom")
    assert f.read_bytes() == b"old" and os.listdir(tmp_path) == ["mission.png"]


def test_atomic_path_refuses_target_created_meanwhile(tmp_path):
    f = tmp_path / "a.csv"
    with pytest.raises(OutputError):
        with atomic.atomic_path(f) as tmp:
            tmp.write_text("mine")
            f.write_text("someone else's")
    assert f.read_text() == "someone else's"
    assert os.listdir(tmp_path) == ["a.csv"]


def test_written_file_mode_follows_umask(tmp_path):
    f = atomic.write_text(tmp_path / "x.txt", "x")
    old = os.umask(0)
    os.umask(old)
    assert (os.stat(f).st_mode & 0o777) == (0o666 & ~old)


def test_check_writable_fails_before_work(tmp_path):
    paths = [tmp_path / "out" / "a.csv", tmp_path / "out" / "b.gpx"]
    atomic.check_writable(paths, overwrite=False)  # nothing exists: fine, folder made later
    atomic.write_text(paths[1], "x")
    with pytest.raises(OutputError, match="use --overwrite"):
        atomic.check_writable(paths, overwrite=False)
    atomic.check_writable(paths, overwrite=True)
    atomic.write_text(paths[0], "x")
    with pytest.raises(OutputError, match="2 output files exist"):
        atomic.check_writable(paths, overwrite=False)
    with pytest.raises(OutputError, match="folder"):
        atomic.check_writable([tmp_path / "out"], overwrite=True)


# ---------------------------------------------------------------------------------------------
# GeoJSON


@pytest.fixture(scope="module")
def scene():
    g = make_grid()
    terr = make_terrain(g)
    lead = make_track(terr, "leader", seed=1)
    f1 = make_track(terr, "follower-1", dx=-60.0, dy=-40.0, seed=2)
    form = Formation(tracks=[lead, f1], min_separation_m=measures.min_pairwise_distance([lead, f1]))
    return g, terr, form


def _decimals(v: float) -> int:
    s = repr(float(v))
    if "e" in s or "E" in s:
        return 99
    return len(s.split(".")[1]) if "." in s else 0


def test_geojson_mission_file(tmp_path, scene):
    g, terr, form = scene
    zones = make_zones(g, clockwise=True)  # the writer must fix the orientation
    fc = geojson.mission_feature_collection(
        terr, zones=zones, zigzag=make_zigzag(g), formation=form, name="t1"
    )
    f = atomic.write_text(tmp_path / "mission.geojson", geojson.dumps(fc))
    doc = json.loads(f.read_text(encoding="utf-8"))
    assert doc["type"] == "FeatureCollection" and "crs" not in doc
    assert doc["properties"]["altitude_datum"] == terr.vertical_datum
    kinds = [ft["properties"]["kind"] for ft in doc["features"]]
    assert set(kinds) == {"zone", "medial_axis", "zigzag", "trajectory"}
    assert [
        ft["properties"]["uav"] for ft in doc["features"] if ft["properties"]["kind"] == "trajectory"
    ] == ["leader", "follower-1"]
    for ft in doc["features"]:
        kind = ft["properties"]["kind"]
        geom = ft["geometry"]
        coords = geom["coordinates"][0] if geom["type"] == "Polygon" else geom["coordinates"]
        for c in coords:
            assert _decimals(c[0]) <= 7 and _decimals(c[1]) <= 7
            if len(c) == 3:
                assert _decimals(c[2]) <= 2
        if kind == "zone":
            ring = np.array(coords)
            assert np.array_equal(ring[0], ring[-1])
            shoelace = 0.5 * np.sum(ring[:-1, 0] * ring[1:, 1] - ring[1:, 0] * ring[:-1, 1])
            assert shoelace > 0, "exterior ring must be counter-clockwise (RFC 7946)"
            assert ft["properties"]["poa"] == pytest.approx(0.61)
            assert ft["properties"]["area_m2"] == pytest.approx(150 * 900.0)
            # the ring is the outline, reversed, in lon/lat
            ol = zones.zones[0].outline[::-1]
            lon, lat = ref_lonlat(ol[:, 0], ol[:, 1])
            assert np.allclose(ring[:, 0], lon, atol=6e-8) and np.allclose(ring[:, 1], lat, atol=6e-8)
        if kind == "trajectory":
            assert ft["properties"]["altitude_datum"] == terr.vertical_datum
            tr = form.tracks[0] if ft["properties"]["uav"] == "leader" else form.tracks[1]
            c = np.array(coords)
            lon, lat = ref_lonlat(tr.xyz[:, 0], tr.xyz[:, 1])
            assert c.shape == (len(tr.xyz), 3)
            assert np.max(np.abs(c[:, 0] - lon)) <= 5.1e-8
            assert np.max(np.abs(c[:, 1] - lat)) <= 5.1e-8
            assert np.max(np.abs(c[:, 2] - tr.xyz[:, 2])) <= 0.0051
            assert ft["properties"]["duration_s"] == pytest.approx(600.0)


def test_geojson_refuses_nan_and_is_stable(scene):
    g, terr, form = scene
    fc = geojson.mission_feature_collection(terr, formation=form)
    assert geojson.dumps(fc) == geojson.dumps(json.loads(geojson.dumps(fc)))
    with pytest.raises(ValueError):
        geojson.dumps({"a": float("nan")})


def test_geojson_leader_only(scene):
    g, terr, form = scene
    tr = form.tracks[0]
    p3 = Path3D(xyz=tr.xyz, agl=tr.agl, ideal=tr.xyz, nz=5)
    fc = geojson.mission_feature_collection(terr, leader=p3)
    assert [f["properties"]["uav"] for f in fc["features"]] == ["leader"]
    # a formation with a leader track wins over the Path3D (no duplicate leader)
    fc = geojson.mission_feature_collection(terr, leader=p3, formation=form)
    assert [f["properties"]["uav"] for f in fc["features"]] == ["leader", "follower-1"]


# ---------------------------------------------------------------------------------------------
# CSV


def test_track_csv(tmp_path, scene):
    g, terr, form = scene
    tr = form.tracks[1]
    f = atomic.write_text(tmp_path / "follower-1.csv", tables.track_csv(tr, terr))
    text = f.read_text()
    assert text.splitlines()[0] == "t_s,x_m,y_m,lon,lat,alt_m,agl_m,rel_speed,speed_mps,vz_mps"
    with open(f, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(tr.t)
    col = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    lon, lat = ref_lonlat(tr.xyz[:, 0], tr.xyz[:, 1])
    assert np.max(np.abs(col["lon"] - lon)) <= 5.1e-8
    assert np.max(np.abs(col["lat"] - lat)) <= 5.1e-8
    assert np.allclose(col["x_m"], tr.xyz[:, 0], atol=5e-4)
    assert np.allclose(col["y_m"], tr.xyz[:, 1], atol=5e-4)
    assert np.allclose(col["alt_m"], tr.xyz[:, 2], atol=5e-4)
    assert np.allclose(col["agl_m"], tr.agl, atol=5e-3)
    assert np.allclose(col["t_s"], tr.t, atol=5e-4)
    assert np.allclose(col["speed_mps"], tr.speed_mps, atol=5e-4)
    assert np.allclose(col["vz_mps"], tr.vz_mps, atol=5e-4)
    assert np.allclose(col["rel_speed"], tr.rel_speed, atol=5e-5)


# ---------------------------------------------------------------------------------------------
# thinning and flight plans


def _wiggly(n=1500, seed=3):
    rng = np.random.default_rng(seed)
    s = np.linspace(0, 1, n)
    x = 3000 * s
    y = 400 * np.sin(9 * s) + np.cumsum(rng.normal(0, 0.6, n))
    z = 100 + 40 * np.cos(5 * s) + np.cumsum(rng.normal(0, 0.3, n))
    return np.stack([x, y, z], axis=1)


@pytest.mark.parametrize("tol", [0.5, 5.0, 30.0])
def test_thinning_stays_within_tolerance(tol):
    p = _wiggly()
    res = flightplans.thin_waypoints(p, tolerance_m=tol, max_points=10_000)
    idx = res.indices
    assert res.fits and res.tolerance_m == tol
    assert idx[0] == 0 and idx[-1] == len(p) - 1 and np.all(np.diff(idx) > 0)
    thin = p[idx]
    worst = dist_to_polyline(p, thin).max()
    assert worst <= tol + 1e-9
    assert len(idx) < len(p)


def test_thinning_bounded_count_raises_tolerance_only_to_limit():
    p = _wiggly()
    loose = flightplans.thin_waypoints(p, tolerance_m=0.5, max_points=10_000)
    k = len(loose.indices) // 4
    res = flightplans.thin_waypoints(p, tolerance_m=0.5, max_points=k, max_tolerance_m=45.0)
    assert res.fits and len(res.indices) <= k and 0.5 < res.tolerance_m <= 45.0
    thin = p[res.indices]
    assert dist_to_polyline(p, thin).max() <= res.tolerance_m + 1e-9
    # impossible within the tube: says so, and never loosens beyond the tube radius
    bad = flightplans.thin_waypoints(p, tolerance_m=0.5, max_points=3, max_tolerance_m=2.0)
    assert not bad.fits and bad.tolerance_m == 2.0 and len(bad.indices) > 3
    thin = p[bad.indices]
    assert dist_to_polyline(p, thin).max() <= 2.0 + 1e-9
    # without max_tolerance_m the tolerance is not raised at all
    same = flightplans.thin_waypoints(p, tolerance_m=0.5, max_points=k)
    assert not same.fits and same.tolerance_m == 0.5


def test_thinning_with_terrain_never_cuts_through_a_ridge():
    g = Grid(crs=CRS, x0=316000.0, y0=4905000.0, cell=10.0, nx=200, ny=20)
    X, Y = g.mesh()
    h = 500.0 + 200.0 * np.exp(-((X - (g.x0 + 1000.0)) ** 2) / (2 * 150.0**2))
    terr = Terrain.from_array(h, g)
    x = np.linspace(g.x0 + 5, g.x0 + 1985, 400)
    y = np.full_like(x, g.y0 + 95.0)
    z = terr.height_at(x, y) + 50.0
    p = np.stack([x, y, z], axis=1)
    free = flightplans.thin_waypoints(p, tolerance_m=1e6, max_points=1000)
    assert len(free.indices) == 2  # a huge tolerance alone keeps the end points only
    res = flightplans.thin_waypoints(p, tolerance_m=1e6, max_points=1000, terrain=terr, min_agl_m=30.0)
    thin = p[res.indices]
    for a, b in zip(thin[:-1], thin[1:]):
        s = np.linspace(0, 1, 200)[:, None]
        q = a + s * (b - a)
        assert np.all(q[:, 2] - terr.height_at(q[:, 0], q[:, 1]) >= 30.0 - 1e-6)


def test_thinning_keeps_a_ceiling_over_a_valley():
    # a path 50 m over a valley 200 m deep: one straight leg across would fly 250 m over its floor
    g = Grid(crs=CRS, x0=316000.0, y0=4905000.0, cell=10.0, nx=200, ny=20)
    X, Y = g.mesh()
    h = 700.0 - 200.0 * np.exp(-((X - (g.x0 + 1000.0)) ** 2) / (2 * 150.0**2))
    terr = Terrain.from_array(h, g)
    x = np.linspace(g.x0 + 5, g.x0 + 1985, 400)
    y = np.full_like(x, g.y0 + 95.0)
    p = np.stack([x, y, terr.height_at(x, y) + 50.0], axis=1)
    loose = flightplans.thin_waypoints(p, tolerance_m=1e6, max_points=1000, terrain=terr, min_agl_m=30.0)
    assert len(loose.indices) == 2  # without a ceiling the straight leg is accepted
    res = flightplans.thin_waypoints(
        p, tolerance_m=1e6, max_points=1000, terrain=terr, min_agl_m=30.0, ceiling_agl_m=120.0
    )
    thin = p[res.indices]
    for a, b in zip(thin[:-1], thin[1:]):
        q = a + np.linspace(0, 1, 200)[:, None] * (b - a)
        agl = q[:, 2] - terr.height_at(q[:, 0], q[:, 1])
        assert agl.max() <= 120.0 + 1e-6 and agl.min() >= 30.0 - 1e-6


def test_qgc_plan(tmp_path, scene):
    g, terr, form = scene
    tr = form.tracks[0]
    idx = flightplans.thin_waypoints(tr.xyz, tolerance_m=10.0, max_points=100).indices
    plan = flightplans.qgc_plan(tr, terr, indices=idx)
    f = atomic.write_text(tmp_path / "leader.plan", geojson.dumps(plan, indent=2))
    doc = json.loads(f.read_text())
    assert doc["fileType"] == "Plan" and doc["version"] == 1
    assert doc["groundStation"] == "fm2plan"
    assert doc["geoFence"]["polygons"] == [] and doc["geoFence"]["circles"] == []
    assert doc["rallyPoints"]["points"] == []
    m = doc["mission"]
    for k in ("cruiseSpeed", "hoverSpeed", "firmwareType", "vehicleType"):
        assert k in m
    assert m["cruiseSpeed"] == pytest.approx(tr.speed_mps.max(), abs=1e-3)
    items = m["items"]
    assert len(items) == len(idx)
    lon, lat = ref_lonlat(tr.xyz[idx, 0], tr.xyz[idx, 1])
    for k, it in enumerate(items):
        assert it["type"] == "SimpleItem" and it["command"] == 16 and it["frame"] == 0
        assert it["AltitudeMode"] == 2  # QGC absolute
        p = it["params"]
        assert len(p) == 7
        assert abs(p[4] - lat[k]) <= 5.1e-8 and abs(p[5] - lon[k]) <= 5.1e-8
        assert abs(p[6] - tr.xyz[idx[k], 2]) <= 0.0051
        assert it["Altitude"] == p[6]
    home = m["plannedHomePosition"]
    assert abs(home[0] - lat[0]) <= 5.1e-8 and abs(home[1] - lon[0]) <= 5.1e-8
    assert home[2] == pytest.approx(float(terr.height_at(tr.xyz[0, 0], tr.xyz[0, 1])), abs=0.01)
    assert "MAV_FRAME_GLOBAL" in doc["fm2plan"]["comment"]


def test_qgc_wpl(tmp_path, scene):
    g, terr, form = scene
    tr = form.tracks[1]
    idx = np.arange(0, len(tr.t), 7)
    f = atomic.write_text(tmp_path / "follower-1.waypoints", flightplans.qgc_wpl(tr, terr, indices=idx))
    lines = f.read_text().split("\n")
    assert lines[0] == "QGC WPL 110" and lines[-1] == ""
    rows = [ln.split("\t") for ln in lines[1:-1]]
    assert len(rows) == len(idx) + 1
    assert all(len(r) == 12 for r in rows)
    assert [int(r[0]) for r in rows] == list(range(len(rows)))
    assert [int(r[1]) for r in rows] == [1] + [0] * len(idx)
    assert {r[2] for r in rows} == {"0"} and {r[3] for r in rows} == {"16"}
    assert {r[11] for r in rows} == {"1"}
    lat = np.array([float(r[8]) for r in rows[1:]])
    lon = np.array([float(r[9]) for r in rows[1:]])
    alt = np.array([float(r[10]) for r in rows[1:]])
    rl, rt = ref_lonlat(tr.xyz[idx, 0], tr.xyz[idx, 1])
    assert np.max(np.abs(lat - rt)) <= 1e-7 and np.max(np.abs(lon - rl)) <= 1e-7
    assert np.max(np.abs(alt - tr.xyz[idx, 2])) <= 0.0051


def test_gpx(tmp_path, scene):
    g, terr, form = scene
    ns = {"g": "http://www.topografix.com/GPX/1/1"}
    f = atomic.write_text(tmp_path / "mission.gpx", flightplans.gpx(form.tracks, terr, name="t"))
    root = ET.parse(f).getroot()
    assert root.tag == "{http://www.topografix.com/GPX/1/1}gpx" and root.get("version") == "1.1"
    trks = root.findall("g:trk", ns)
    assert [t.find("g:name", ns).text for t in trks] == ["leader", "follower-1"]
    for trk, tr in zip(trks, form.tracks):
        pts = trk.findall("g:trkseg/g:trkpt", ns)
        assert len(pts) == len(tr.t)
        lat = np.array([float(p.get("lat")) for p in pts])
        lon = np.array([float(p.get("lon")) for p in pts])
        ele = np.array([float(p.find("g:ele", ns).text) for p in pts])
        rl, rt = ref_lonlat(tr.xyz[:, 0], tr.xyz[:, 1])
        assert np.max(np.abs(lat - rt)) <= 1e-7 and np.max(np.abs(lon - rl)) <= 1e-7
        assert np.max(np.abs(ele - tr.xyz[:, 2])) <= 0.0051
        assert all(p.find("g:time", ns) is None for p in pts)  # no wall clock
    # with an epoch: times follow t_s
    text = flightplans.gpx(form.tracks[:1], terr, name="t", epoch="2024-05-01T10:00:00Z")
    assert text == flightplans.gpx(
        form.tracks[:1], terr, name="t", epoch=dt.datetime(2024, 5, 1, 10, tzinfo=dt.UTC)
    )
    pts = ET.fromstring(text).findall("g:trk/g:trkseg/g:trkpt", ns)
    times = [dt.datetime.fromisoformat(p.find("g:time", ns).text.replace("Z", "+00:00")) for p in pts]
    secs = np.array([(t - times[0]).total_seconds() for t in times])
    assert np.allclose(secs, form.tracks[0].t - form.tracks[0].t[0], atol=1e-3)


# ---------------------------------------------------------------------------------------------
# metrics against analytic values


def test_helix_length_and_climb():
    R, c, turns = 50.0, 8.0, 3.0  # radius, rise per radian
    th = np.linspace(0, 2 * np.pi * turns, 20001)
    xyz = np.stack([R * np.cos(th), R * np.sin(th), c * th], axis=1)
    exact = th[-1] * math.hypot(R, c)
    assert geometry.path_length(xyz) == pytest.approx(exact, rel=1e-6)
    assert measures.max_climb_deg(xyz) == pytest.approx(math.degrees(math.atan2(c, R)), abs=1e-3)
    # 3D curvature of a helix: R / (R² + c²)
    kappa = R / (R * R + c * c)
    assert measures.max_turn_deg_per_m(xyz, 1.0) == pytest.approx(math.degrees(kappa), rel=1e-3)


@pytest.mark.parametrize("R", [20.0, 150.0])
def test_turn_rate_of_circle(R):
    th = np.linspace(0, 2 * np.pi, 5000)
    xy = np.stack([R * np.cos(th), R * np.sin(th)], axis=1)
    assert measures.max_turn_deg_per_m(xy, 2.0) == pytest.approx(math.degrees(1 / R), rel=5e-3)
    assert measures.max_turn_deg_per_m(np.array([[0, 0], [100.0, 0]]), 2.0) == 0.0


def test_min_pairwise_distance_catches_pass_between_samples():
    t = np.array([0.0, 10.0])
    a = np.array([[-100.0, 0, 50], [100.0, 0, 50]])
    b = np.array([[100.0, 7.0, 50], [-100.0, 7.0, 50]])
    mk = lambda u, xyz: Track(u, t, xyz, np.zeros(2), np.ones(2), np.ones(2), np.zeros(2))  # noqa: E731
    assert measures.min_pairwise_distance([mk("a", a), mk("b", b)]) == pytest.approx(7.0)
    assert measures.min_pairwise_distance([mk("a", a)]) == math.inf
    # different time bases: b sampled at 0, 5, 10 (same motion)
    tb = np.array([0.0, 5.0, 10.0])
    b3 = np.array([[100.0, 7.0, 50], [0.0, 7.0, 50], [-100.0, 7.0, 50]])
    trb = Track("b", tb, b3, np.zeros(3), np.ones(3), np.ones(3), np.zeros(3))
    assert measures.min_pairwise_distance([mk("a", a), trb]) == pytest.approx(7.0)


def test_swath_coverage_straight_path_over_uniform_rectangle():
    g = Grid(crs=CRS, x0=0.5, y0=0.5, cell=1.0, nx=120, ny=60)  # cell centres at k + 0.5
    labels = np.zeros(g.shape, dtype=np.int32)
    labels[10:110, 10:50] = 1  # 100 x 40 cells, x in [10, 110], y in [10, 50]
    prob = np.zeros(g.shape)
    prob[labels > 0] = 0.8 / 4000.0
    path = np.array([[-5.0, 30.2], [130.0, 30.2]])  # crosses the whole zone
    c = detection.swath_coverage(path, 10.0, g, prob, labels)
    # swath y in [25.2, 35.2] holds centres 25.5 .. 34.5: 10 rows of 100 cells
    assert c["poa_area"] == pytest.approx(0.8)
    assert c["pod"] == pytest.approx(1000 / 4000)
    assert c["pos"] == pytest.approx(0.8 * 0.25)
    # two parallel lanes 10 m apart: POD doubles; the union never double-counts
    p2 = np.array([[-5.0, 40.2], [130.0, 40.2]])
    c2 = detection.swath_coverage([path, p2], 10.0, g, prob, labels)
    assert c2["pod"] == pytest.approx(0.5)
    c3 = detection.swath_coverage([path, path], 10.0, g, prob, labels)
    assert c3["pod"] == pytest.approx(0.25)
    # path ending in the middle: round cap of radius 5 at x = 60.2
    p4 = np.array([[-5.0, 30.2], [60.2, 30.2]])
    mask = detection.swath_mask(p4, 10.0, g, within=labels > 0)
    X, Y = g.mesh()
    d = np.where(X <= 60.2, np.abs(Y - 30.2), np.hypot(X - 60.2, Y - 30.2))
    assert np.array_equal(mask, (d <= 5.0) & (labels > 0))


def test_mission_report(scene):
    g, terr, form = scene
    zones = make_zones(g)
    zig = make_zigzag(g)
    prob = np.where(zones.labels > 0, 0.9 / 150.0, 0.0)
    rep = report.mission_report(
        crs=g.crs,
        grid=g,
        nz=12,
        formation=form,
        zigzag=zig,
        search=report.Search(zones, prob, 90.0),
        timings_s={"fit": 1.23456, "smooth": 2.0},
        limits=report.Limits(min_agl_m=30.0, min_separation_m=20.0),
        terrain=terr,
        waypoints={"leader": 40},
    )
    text = json.dumps(rep, allow_nan=False)
    rep = json.loads(text)
    assert rep["crs"] == CRS
    assert rep["grid"] == {
        "nx": 40,
        "ny": 30,
        "nz": 12,
        "cells": 40 * 30 * 12,
        "cell_m": 30.0,
        "x0": g.x0,
        "y0": g.y0,
    }
    lead = rep["uavs"][0]
    tr = form.tracks[0]
    seg = np.linalg.norm(np.diff(tr.xyz, axis=0), axis=1).sum()
    assert lead["uav"] == "leader" and lead["length_m"] == pytest.approx(seg)
    assert lead["duration_s"] == pytest.approx(600.0)
    assert lead["min_agl_m"] == pytest.approx(tr.agl.min()) and lead["waypoints"] == 40
    assert lead["max_agl_m"] == pytest.approx(tr.agl.max())
    assert lead["max_turn_deg_per_m"] > 0
    # independent separation: dense resampling of both tracks on a fine common time base
    tt = np.linspace(0, 600, 60001)
    pa = np.stack([np.interp(tt, tr.t, tr.xyz[:, k]) for k in range(3)], 1)
    f1 = form.tracks[1]
    pb = np.stack([np.interp(tt, f1.t, f1.xyz[:, k]) for k in range(3)], 1)
    brute = np.linalg.norm(pa - pb, axis=1).min()
    assert rep["min_separation_m"] == pytest.approx(brute, abs=1e-3)
    cov = rep["coverage"]
    assert cov["poa_area"] == pytest.approx(0.9)
    assert 0 <= cov["pod"] <= 1 and cov["pos"] == pytest.approx(cov["poa_area"] * cov["pod"])
    assert cov["formation"]["pod"] >= cov["pod"] - 1e-12
    assert cov["zigzag"]["pod"] > 0.5
    assert rep["timings_s"] == {"fit": 1.235, "smooth": 2.0}
    assert rep["checks"]["agl_ok"] is bool(tr.agl.min() >= 30.0 and f1.agl.min() >= 30.0)


# ---------------------------------------------------------------------------------------------
# plots (light: valid, deterministic PNGs)

PNG = b"\x89PNG\r\n\x1a\n"


def test_plots_are_valid_and_deterministic(tmp_path, scene):
    from fm2plan.io import maps, plots

    g, terr, form = scene
    zones = make_zones(g)
    prob = np.where(zones.labels > 0, 1.0, 0.1)
    tr = form.tracks[0]
    leader = Path3D(xyz=tr.xyz, agl=tr.agl, ideal=tr.xyz + [0, 0, 5.0], nz=4)
    for k in (1, 2):
        maps.plot_mission(tmp_path / f"m{k}.png", terr, prob, zones, make_zigzag(g), form)
        plots.plot_3d(tmp_path / f"d{k}.png", terr, form)
        plots.plot_profile(tmp_path / f"p{k}.png", terr, leader, min_agl_m=30.0)
        plots.plot_distances(tmp_path / f"s{k}.png", form, min_separation_m=20.0)
        plots.plot_speeds(tmp_path / f"v{k}.png", form)
    for stem in "mdpsv":
        a = (tmp_path / f"{stem}1.png").read_bytes()
        b = (tmp_path / f"{stem}2.png").read_bytes()
        assert a[:8] == PNG and len(a) > 1000 and b"Software" not in a
        assert a == b, f"{stem}: PNG bytes differ between two identical calls"
    with pytest.raises(OutputError):
        plots.plot_speeds(tmp_path / "v1.png", form)
    assert not [n for n in os.listdir(tmp_path) if n.endswith(".tmp")]


def test_no_long_decimals_in_raw_geojson_text(scene):
    g, terr, form = scene
    text = geojson.dumps(geojson.mission_feature_collection(terr, formation=form))
    coords = re.findall(r"\[(-?\d+\.\d+),(-?\d+\.\d+),(-?\d+(?:\.\d+)?)\]", text)
    assert coords
    for lon, lat, alt in coords:
        assert len(lon.split(".")[1]) <= 7 and len(lat.split(".")[1]) <= 7
        assert "." not in alt or len(alt.split(".")[1]) <= 2


# ---------------------------------------------------------------------------------------------
# properties and import hygiene

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(2, 120), tol=st.floats(0.0, 50.0))
def test_thinning_property(seed, n, tol):
    rng = np.random.default_rng(seed)
    p = np.cumsum(rng.normal(0, 20, (n, 3)), axis=0)
    p[rng.random(n) < 0.1] = p[0]  # repeated points and returns to the start
    res = flightplans.thin_waypoints(p, tolerance_m=tol, max_points=n)
    idx = res.indices
    assert res.fits and idx[0] == 0 and idx[-1] == n - 1 and np.all(np.diff(idx) > 0)
    thin = p[idx]
    if len(thin) == 1:
        thin = np.vstack([thin, thin])
    assert dist_to_polyline(p, thin).max() <= tol + 1e-9


def test_importing_writers_loads_no_heavy_module():
    import subprocess
    import sys

    code = (
        "import sys, fm2plan.io.plots, fm2plan.io.geojson, fm2plan.io.flightplans, "
        "fm2plan.io.tables, fm2plan.io.report, fm2plan.io.stagefiles, fm2plan.io.staging, "
        "fm2plan.io.formats, fm2plan.io.outputs, fm2plan.io.viewer, fm2plan.io.team_outputs; "
        "bad = [m for m in ('matplotlib', 'rasterio', 'scipy', 'numba') if m in sys.modules]; "
        "print(','.join(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_track_csv_text_equals_a_row_by_row_writer(scene):
    # the vectorised writer against the plain one: csv.writer, one formatted value at a time
    g, terr, form = scene
    tr = form.tracks[1]
    lon, lat = terr.to_lonlat(tr.xyz[:, 0], tr.xyz[:, 1])
    cols = (
        tr.t,
        tr.xyz[:, 0],
        tr.xyz[:, 1],
        lon,
        lat,
        tr.xyz[:, 2],
        tr.agl,
        tr.rel_speed,
        tr.speed_mps,
        tr.vz_mps,
    )
    fmts = (
        "{:.3f}",
        "{:.3f}",
        "{:.3f}",
        "{:.7f}",
        "{:.7f}",
        "{:.3f}",
        "{:.2f}",
        "{:.4f}",
        "{:.3f}",
        "{:.3f}",
    )
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(tables.TRACK_COLUMNS)
    for row in zip(*cols):
        w.writerow([f.format(v) for f, v in zip(fmts, row)])
    assert tables.track_csv(tr, terr) == buf.getvalue()


# ---------------------------------------------------------------------------------------------
# the one-pass text writers against plain references (issue 15)

# values whose text is easy to get wrong: ties of the binary value (0.125 at 2 decimals,
# odd sixteenths at 3), values just below a tie (2.675, 1.0005), negative zero and tiny
# negatives ("-0.000"), carries (9.9995, 999.9995)
_AWKWARD = np.array(
    [
        0.0,
        -0.0,
        0.0005,
        1.0005,
        2.675,
        0.125,
        -0.125,
        0.0625,
        0.1875,
        1e-9,
        -1e-9,
        -0.0004,
        0.5,
        1.5,
        2.5,
        -2.5,
        9.9995,
        999.9995,
        123456.0625,
        -71.30000005,
        44.00000015,
    ]
)


def _awkward_column(n, rng, scale):
    v = rng.normal(0.0, 1.0, n) * scale
    whole = rng.random(n) < 0.1
    v[whole] = np.round(v[whole])
    k = rng.integers(0, n, len(_AWKWARD))
    v[k] = _AWKWARD
    v[rng.random(n) < 0.05] = rng.integers(-4000, 4000) / 16.0
    return v


@pytest.mark.parametrize("decimals", [0, 2, 3, 4, 7])
def test_fixed_digits_equal_python_formatting(decimals):
    rng = np.random.default_rng(decimals)
    v = np.concatenate(
        [
            _AWKWARD,
            rng.normal(0, 1, 20000) * 10.0 ** rng.integers(-6, 7, 20000),
            np.arange(-3000, 3000) / 16.0,
            np.arange(0, 3000) * 0.0005,
            np.arange(0, 3000) * 0.001,
        ]
    )
    v = v[np.abs(v) * 10.0**decimals < 1e15]
    buf, ends = tables.text_rows([tables.fixed_digits(v, decimals), b"\n"], len(v))
    text = buf.tobytes().decode("ascii")
    assert text == "".join("%.*f\n" % (decimals, x) for x in v)
    assert ends[-1] == len(text) and np.all(np.diff(ends) > 0)
    assert tables.fixed_digits(np.array([1.0, np.nan]), decimals) is None
    assert tables.fixed_digits(np.array([1e16]), decimals) is None


@pytest.mark.parametrize("decimals", [2, 7])
def test_repr_digits_equal_json_of_numpy_round(decimals):
    rng = np.random.default_rng(10 + decimals)
    v = np.concatenate([_AWKWARD, rng.normal(0, 1, 20000) * 10.0 ** rng.integers(-3, 6, 20000)])
    r = np.round(v, decimals)
    v = v[(r == 0) | (np.abs(r) >= 1e-4)]
    buf, _ = tables.text_rows([tables.repr_digits(v, decimals), b"\n"], len(v))
    assert buf.tobytes().decode() == "".join(repr(float(x)) + "\n" for x in np.round(v, decimals))
    assert tables.repr_digits(np.array([1.5e-5]), 7) is None  # repr: 1.5e-05


def _reference_csv(tr, terr) -> str:
    """Row by row: csv.writer, one formatted value at a time (sortie and phase too)."""
    lon, lat = terr.to_lonlat(tr.xyz[:, 0], tr.xyz[:, 1])
    cols = [
        tr.t,
        tr.xyz[:, 0],
        tr.xyz[:, 1],
        lon,
        lat,
        tr.xyz[:, 2],
        tr.agl,
        tr.rel_speed,
        tr.speed_mps,
        tr.vz_mps,
    ]
    fmts = [
        "{:.3f}",
        "{:.3f}",
        "{:.3f}",
        "{:.7f}",
        "{:.7f}",
        "{:.3f}",
        "{:.2f}",
        "{:.4f}",
        "{:.3f}",
        "{:.3f}",
    ]
    head = list(tables.TRACK_COLUMNS)
    if tr.phase is not None:
        from fm2plan.core.model import PHASES

        cols += [tr.sortie, [PHASES[p] for p in tr.phase]]
        fmts += ["{:d}", "{}"]
        head += list(tables.SORTIE_COLUMNS)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(head)
    for row in zip(*cols):
        w.writerow([f.format(v) for f, v in zip(fmts, row)])
    return buf.getvalue()


@pytest.mark.parametrize("sorties", [False, True])
def test_track_csv_awkward_values_equal_a_row_by_row_writer(scene, sorties):
    g, terr, form = scene
    base = form.tracks[0]
    n = len(base.t)
    rng = np.random.default_rng(5)
    xyz = base.xyz.copy()
    xyz[:, 2] = 1300.0 + _awkward_column(n, rng, 10.0)
    extra = {}
    if sorties:
        extra = {
            "phase": rng.integers(0, 6, n).astype(np.int8),
            "sortie": rng.integers(0, 12, n).astype(np.int32),
        }
    tr = Track(
        uav="x",
        t=np.abs(_awkward_column(n, rng, 300.0)),
        xyz=xyz,
        agl=_awkward_column(n, rng, 50.0),
        rel_speed=np.abs(_awkward_column(n, rng, 0.5)),
        speed_mps=_awkward_column(n, rng, 8.0),
        vz_mps=_awkward_column(n, rng, 1.0),
        **extra,
    )
    assert tables.track_csv(tr, terr) == _reference_csv(tr, terr)
    # non-finite values take the %-format path: the same text, "nan" included
    bad = Track(**{**tr.__dict__, "agl": np.where(np.arange(n) == 3, np.nan, tr.agl)})
    text = tables.track_csv(bad, terr)
    assert text == _reference_csv(bad, terr) and ",nan," in text
    empty = Track(**{k: (v[:0] if isinstance(v, np.ndarray) else v) for k, v in tr.__dict__.items()})
    assert tables.track_csv(empty, terr) == _reference_csv(empty, terr)


def test_geojson_dumps_equals_json_dumps(scene):
    g, terr, form = scene
    fc = geojson.mission_feature_collection(
        terr, zones=make_zones(g), zigzag=make_zigzag(g), formation=form, name="t"
    )

    def ref(doc):
        return json.dumps(doc, separators=(",", ":"), ensure_ascii=False, allow_nan=False) + "\n"

    assert geojson.dumps(fc) == ref(fc)
    assert (
        geojson.dumps(fc, indent=2)
        == json.dumps(fc, indent=2, separators=(",", ": "), ensure_ascii=False, allow_nan=False) + "\n"
    )
    # negative zero and awkward altitudes; a position near lon 0 needs an exponent (1e-05)
    xyz = form.tracks[0].xyz.copy()
    xyz[:, 2] = _awkward_column(len(xyz), np.random.default_rng(8), 100.0)
    f = geojson.trajectory_feature(terr, "x", xyz)
    doc = {"type": "FeatureCollection", "features": [f]}
    assert geojson.dumps(doc) == ref(doc) and "-0.0]" in ref(doc)
    # the positions edited after the feature was made: the text follows the list
    coords = f["geometry"]["coordinates"]
    coords[5][2] = 7
    coords[6][0] = 1.5e-05
    coords.append([1.0, 2.0, 3.0])
    assert geojson.dumps(doc) == ref(doc) and ",7]" in geojson.dumps(doc)
    coords.reverse()
    assert geojson.dumps(doc) == ref(doc)


def _reference_gpx(tracks, terrain, *, name, epoch=None, sorties=None) -> str:
    """The ElementTree writer, one element per point (the writer before issue 15)."""
    ep = flightplans.parse_epoch(epoch)
    root = ET.Element(
        "gpx", {"version": "1.1", "creator": "fm2plan", "xmlns": "http://www.topografix.com/GPX/1/1"}
    )
    meta = ET.SubElement(root, "metadata")
    ET.SubElement(meta, "name").text = name
    ET.SubElement(
        meta, "desc"
    ).text = f"ele: altitude in the DEM's vertical datum ({terrain.vertical_datum}), metres"
    for k, tr in enumerate(tracks):
        uav = getattr(tr, "uav", "leader" if k == 0 else f"path-{k}")
        xyz = np.asarray(tr.xyz, dtype=np.float64)
        t = getattr(tr, "t", None)
        runs = (
            [(None, 0, len(xyz))] if sorties is None else flightplans.sortie_runs(sorties[k], len(xyz), uav)
        )
        lla = flightplans.lat_lon_alt(terrain, xyz)
        for s, a, b in runs:
            trk = ET.SubElement(root, "trk")
            ET.SubElement(trk, "name").text = uav if s is None else f"{uav} sortie {s}"
            seg = ET.SubElement(trk, "trkseg")
            for j in range(a, b):
                lat, lon, alt = lla[j]
                pt = ET.SubElement(seg, "trkpt", {"lat": f"{lat:.7f}", "lon": f"{lon:.7f}"})
                ET.SubElement(pt, "ele").text = f"{alt:.2f}"
                if ep is not None and t is not None:
                    ET.SubElement(pt, "time").text = flightplans.iso_time(ep, t[j])
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def test_gpx_text_equals_the_element_tree_writer(scene):
    g, terr, form = scene
    tr = form.tracks[1]
    xyz = tr.xyz.copy()
    xyz[:, 2] = _awkward_column(len(xyz), np.random.default_rng(9), 100.0)
    odd = Track(**{**tr.__dict__, "uav": "a<&>b", "xyz": xyz})
    p3 = Path3D(xyz=xyz[:7], agl=tr.agl[:7], ideal=xyz[:7], nz=3)
    empty = Path3D(xyz=np.zeros((0, 3)), agl=np.zeros(0), ideal=np.zeros((0, 3)), nz=1)
    for tracks, kw in [
        (form.tracks, {}),
        ([odd, p3, empty], {}),
        (form.tracks, {"epoch": "2024-05-01T10:00:00.0005+02:00"}),
        ([odd], {"sorties": [np.repeat([0, 1, 1, 0, 3, 2], 50)[: len(xyz)]]}),
    ]:
        assert flightplans.gpx(tracks, terr, name="n & m", **kw) == _reference_gpx(
            tracks, terr, name="n & m", **kw
        )
    bad = Track(**{**tr.__dict__, "xyz": np.where(np.arange(len(xyz))[:, None] == 2, np.nan, xyz)})
    assert flightplans.gpx([bad], terr, name="n") == _reference_gpx([bad], terr, name="n")
