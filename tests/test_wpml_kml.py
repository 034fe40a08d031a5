"""The formats SAR teams load (issue 25): DJI WPML route files (``.kmz``) and ``mission.kml``,
read back as their clients read them.

One small three-UAV mission with a launch site and four sorties is planned once with ``fm2plan
run``. Its KMZ files are opened with :mod:`zipfile` and parsed with lxml (DJI's element names and
namespace written here from DJI's WPML documentation, not taken from the writer); every waypoint
is matched to a row of the UAV's CSV (position to the CSV's decimals, altitude in both height
references), the CSV's airborne rows must lie within the thinning tolerance of the straight legs,
and the waypoint count of each sortie must be the ``.plan``'s. ``mission.kml`` is parsed with
fastkml, validated against the OGC KML 2.2 schema: its zones must be mission.geojson's polygons,
its tracks the CSV's rows (absolute altitudes).

The EGM96 geoid heights are checked against the test values NGA publishes with the model
(computed from its spherical harmonics, not from the grid the project ships).
"""

from __future__ import annotations

import csv
import json
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml
from fastkml import kml as fkml  # dev extra: a missing install fails here, it is never skipped
from lxml import etree
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.inputs.geoid import datum_caveat, egm96_undulation_m, ellipsoid_height_m, geoid_height_m
from fm2plan.io import formats, team_outputs
from fm2plan.io.kml import TRACK_TOLERANCE_M, mission_kml
from fm2plan.io.wpml import wpml_documents
from fm2plan.mission import load_mission
from tests.scenarios import add_launch, make_scenario
from tests.test_flightplans_clients import sortie_track
from tests.test_io import dist_to_polyline, make_grid, make_terrain, make_track

runner = CliRunner()
NS = {"kml": "http://www.opengis.net/kml/2.2", "wpml": "http://www.dji.com/wpmz/1.0.2"}
DEG_TOL = 5.1e-8  # 7 decimals, in the CSV and in both files
ALT_TOL = 0.0056  # the CSV's 3 decimals against the files' 2
LOW = ("takeoff", "landing", "ground")

# NGA's EGM96 test points (lat, lon east, N metres): the spherical-harmonic values published with
# the model's interpolation program (INTPT.DAT / OUTINTPT.DAT); the 15' grid is within 0.1 m
NGA_EGM96 = [
    (38.6281550, 269.7791550, -31.628),
    (-14.6212170, 305.0211140, -2.969),
    (46.8743190, 102.4487290, -43.575),
    (-23.6174460, 133.8747120, 15.871),
    (38.6254730, 359.9995000, 50.066),
    (-0.4667440, 0.0023000, 17.329),
]


# ---------------------------------------------------------------------------------------------
# the EGM96 geoid


def test_egm96_undulations_match_ngas_test_points():
    lat, lon, n = (np.array(c) for c in zip(*NGA_EGM96))
    got = egm96_undulation_m(lon, lat)  # longitudes east of 180 wrap
    assert np.abs(got - n).max() < 0.1, got - n
    assert np.allclose(egm96_undulation_m(lon - 360.0, lat), got)
    h = ellipsoid_height_m(lon, lat, np.full(len(lon), 1000.0))
    assert np.allclose(h - 1000.0, got) and np.allclose(geoid_height_m(lon, lat, h), 1000.0)
    with pytest.raises(ValueError, match="latitudes"):
        egm96_undulation_m([0.0], [91.0])
    # a DEM naming another vertical CRS is told about; EGM96 or none is the datum the routes assume
    assert datum_caveat("EGM96 height (DEM's vertical CRS)") is None
    assert datum_caveat("DEM vertical datum") is None
    assert "EGM2008 height" in datum_caveat("EGM2008 height (DEM's vertical CRS)")


# ---------------------------------------------------------------------------------------------
# one run with a launch site and sorties


def read_csv(path: Path) -> dict:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    out = {k: np.array([float(r[k]) for r in rows]) for k in ("t_s", "x_m", "y_m", "lon", "lat", "alt_m")}
    out["sortie"] = np.array([int(r["sortie"]) for r in rows])
    out["phase"] = np.array([r["phase"] for r in rows])
    return out


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sar")
    path = make_scenario(folder / "s", 201, kind="ridged", vehicle="multirotor", shape="line")
    add_launch(path, endurance_s=3000.0, formats=("geojson", "csv", "plan", "kml", "wpml"))
    out = folder / "out"
    out.mkdir()
    stale = out / "leader-sortie9.kmz"  # a sortie of an older plan: refused, then removed
    stale.write_bytes(b"PK")
    r = runner.invoke(app, ["run", str(path), "--out", str(out), "-q"])
    assert r.exit_code == 1 and "leader-sortie9.kmz" in r.output and "--overwrite" in r.output
    assert sorted(p.name for p in out.iterdir()) == ["leader-sortie9.kmz"]
    r = runner.invoke(app, ["run", str(path), "--out", str(out), "-q", "--overwrite"])
    assert r.exit_code == 0, r.output + repr(r.exception)
    assert not stale.exists()
    return load_mission(path), out


def _sorties(out: Path) -> int:
    """How many sorties the run flies: its report's, and the leader's CSV rows' highest."""
    n = len(json.loads((out / "report.json").read_text())["sorties"])
    assert int(read_csv(out / "leader.csv")["sortie"].max()) == n
    return n


def kmz_documents(path: Path):
    with zipfile.ZipFile(path) as z:
        assert z.testzip() is None
        assert sorted(z.namelist()) == ["wpmz/template.kml", "wpmz/waylines.wpml"]
        return tuple(etree.fromstring(z.read(n)) for n in ("wpmz/template.kml", "wpmz/waylines.wpml"))


def wpml(el, path: str) -> str:
    found = el.find(path, NS)
    assert found is not None, path
    return found.text


def match_rows(c: dict, rows: np.ndarray, lon, lat, alt) -> np.ndarray:
    """The CSV row (of ``rows``, in order) each position is, matched greedily forward."""
    got, start = [], 0
    for lo, la, h in zip(lon, lat, alt):
        cand = rows[start:]
        ok = (
            (np.abs(c["lon"][cand] - lo) <= DEG_TOL)
            & (np.abs(c["lat"][cand] - la) <= DEG_TOL)
            & (np.abs(c["alt_m"][cand] - h) <= ALT_TOL)
        )
        assert ok.any(), (lo, la, h)
        k = int(np.flatnonzero(ok)[0])
        got.append(cand[k])
        start += k + 1
    return np.asarray(got)


def test_every_kmz_waypoint_is_a_csv_row_in_both_height_references(run):
    mission, out = run
    n = _sorties(out)
    assert n >= 2
    names = formats.planned_files(mission.output.formats, ["leader", "follower-1", "follower-2"], n)
    assert sorted(p.name for p in out.iterdir()) == sorted(names)
    finish = {"land": "autoLand", "rtl": "goHome"}[mission.landing.mode if mission.landing else "land"]
    tube = mission.smoothing.tube_radius_m
    n_kmz = landing_rows = 0
    for uav in ("leader", "follower-1", "follower-2"):
        c = read_csv(out / f"{uav}.csv")
        for k in range(1, n + 1):
            stem = f"{uav}-sortie{k}"
            template, waylines = kmz_documents(out / f"{stem}.kmz")
            n_kmz += 1
            mine = np.flatnonzero(c["sortie"] == k)
            air = mine[~np.isin(c["phase"][mine], LOW)]
            home_alt = c["alt_m"][mine[0]]
            for doc in (template, waylines):
                assert wpml(doc, "kml:Document/wpml:missionConfig/wpml:finishAction") == finish
                sec = float(wpml(doc, "kml:Document/wpml:missionConfig/wpml:takeOffSecurityHeight"))
                assert sec == pytest.approx(c["alt_m"][air[0]] - home_alt, abs=0.011)
            assert wpml(template, ".//wpml:waylineCoordinateSysParam/wpml:heightMode") == "EGM96"
            assert wpml(waylines, "kml:Document/kml:Folder/wpml:executeHeightMode") == "WGS84"
            t_pm = template.findall("kml:Document/kml:Folder/kml:Placemark", NS)
            w_pm = waylines.findall("kml:Document/kml:Folder/kml:Placemark", NS)
            plan = json.loads((out / f"{stem}.plan").read_text())
            n_plan = sum(1 for it in plan["mission"]["items"] if it["command"] == 16)
            # a follower flies level to its ground spot before it descends: autoLand needs a
            # last waypoint above it
            spot = mine[-1]
            off = np.hypot(c["x_m"][air[-1]] - c["x_m"][spot], c["y_m"][air[-1]] - c["y_m"][spot])
            above = off > 1.0
            landing_rows += int(above)
            assert len(t_pm) == len(w_pm) == n_plan + int(above) >= 2, stem
            pos = np.array(
                [[float(v) for v in wpml(p, "kml:Point/kml:coordinates").split(",")] for p in t_pm]
            )
            assert np.array_equal(
                pos, [[float(v) for v in wpml(p, "kml:Point/kml:coordinates").split(",")] for p in w_pm]
            )
            assert [int(wpml(p, "wpml:index")) for p in w_pm] == list(range(len(w_pm)))
            h = np.array([float(wpml(p, "wpml:height")) for p in t_pm])
            h_ell = np.array([float(wpml(p, "wpml:ellipsoidHeight")) for p in t_pm])
            exe = np.array([float(wpml(p, "wpml:executeHeight")) for p in w_pm])
            flown = np.flatnonzero(np.isin(np.arange(len(c["t_s"])), mine) & (c["phase"] != "ground"))
            flown = flown[flown >= air[0]]
            rows = match_rows(c, flown, pos[:, 0], pos[:, 1], h)
            assert rows[0] == air[0] and rows[len(rows) - 1 - int(above)] == air[-1]
            if above:  # above the ground spot, at the last airborne altitude: a landing row
                assert c["phase"][rows[-1]] == "landing"
                assert (
                    np.hypot(c["x_m"][rows[-1]] - c["x_m"][spot], c["y_m"][rows[-1]] - c["y_m"][spot]) < 0.01
                )
                rows = rows[:-1]
            # WGS 84 ellipsoidal = EGM96 height + the geoid's undulation there
            assert np.abs(h_ell - h - egm96_undulation_m(pos[:, 0], pos[:, 1])).max() <= 0.011
            assert np.array_equal(exe, h_ell)
            # the straight legs stay within the thinning's tolerance of every airborne sample
            p = np.column_stack([c["x_m"], c["y_m"], c["alt_m"]])
            assert dist_to_polyline(p[air], p[rows]).max() <= tube + 0.01
            # each leg flown in its planned time
            leg = np.linalg.norm(np.diff(p[rows], axis=0), axis=1) / np.diff(c["t_s"][rows])
            v = np.array([float(wpml(q, "wpml:waypointSpeed")) for q in w_pm])
            assert np.abs(v[: len(leg)] - np.clip(leg, 0.1, 15.0)).max() <= 0.02
            rth = float(wpml(waylines, "kml:Document/wpml:missionConfig/wpml:globalRTHHeight"))
            assert rth == pytest.approx(h.max() - home_alt, abs=0.02)
    assert n_kmz == 3 * n and landing_rows > 0  # every UAV's sorties; the followers' landings checked


def kml_folders(doc) -> dict:
    return {f.name: f for f in doc.features}


def test_mission_kml_is_valid_and_holds_the_zones_and_the_csv_tracks(run):
    mission, out = run
    k = fkml.KML.parse(out / "mission.kml", validate=True)  # the OGC KML 2.2 schema
    doc = k.features[0]
    assert doc.name == mission.name and "absolute" in doc.description
    top = kml_folders(doc)
    assert list(top) == ["Zones", "Sites", "Tracks"]  # no no-fly zones, obstacles or sectors here
    (site,) = top["Sites"].features  # landing at the launch site
    assert site.name == "launch" and site.kml_geometry.geometry.coords[0][:2] == mission.launch.at
    fc = json.loads((out / "mission.geojson").read_text())
    zones = [f for f in fc["features"] if f["properties"]["kind"] == "zone"]
    assert len(top["Zones"].features) == len(zones) >= 1
    for pm, z in zip(top["Zones"].features, zones):
        assert pm.name == f"zone {z['properties']['label']}"
        assert pm.kml_geometry.altitude_mode.value == "clampToGround"
        poly = pm.kml_geometry.geometry
        assert np.allclose(np.array(poly.exterior.coords)[:, :2], np.array(z["geometry"]["coordinates"][0]))
        assert len(list(poly.interiors)) == len(z["geometry"]["coordinates"]) - 1
    uavs = kml_folders(top["Tracks"])
    assert list(uavs) == ["leader", "follower-1", "follower-2"]
    for uav, folder in uavs.items():
        c = read_csv(out / f"{uav}.csv")
        p = np.column_stack([c["x_m"], c["y_m"], c["alt_m"]])
        assert [pm.name for pm in folder.features] == [
            f"{uav} sortie {s}" for s in range(1, _sorties(out) + 1)
        ]
        for s, pm in enumerate(folder.features, start=1):
            line = pm.kml_geometry
            assert line.altitude_mode.value == "absolute"
            xyz = np.array(line.geometry.coords)
            mine = np.flatnonzero((c["sortie"] == s) & (c["phase"] != "ground"))
            rows = match_rows(c, mine, xyz[:, 0], xyz[:, 1], xyz[:, 2])
            assert rows[0] == mine[0] and rows[-1] == mine[-1]
            tol = float(re.search(r"every one within ([0-9.]+) m", pm.description).group(1))
            assert tol == TRACK_TOLERANCE_M  # a short track: fits at the tolerance
            assert dist_to_polyline(p[mine], p[rows]).max() <= tol + 0.01
            assert len(rows) < 0.7 * len(mine)  # thinned: a multirotor's climbs and lanes are straight


# ---------------------------------------------------------------------------------------------
# the finish action and the take-off without a run


def test_finish_action_follows_landing_return_and_the_launch_site():
    terrain = make_terrain(make_grid())
    g = terrain.grid
    launch = (g.x0 + 3.5 * g.cell, g.y0 + 3.5 * g.cell)
    tr, sortie, phase = sortie_track(terrain, launch=launch, n_sorties=1)
    air = np.flatnonzero((sortie == 1) & np.isin(phase, ["transit", "survey", "return"]))
    home = (*launch, float(terrain.height_at(*launch)))
    kw = dict(
        indices=air[::5], cruise_speed_mps=20.0, tolerance_m=10.0, home=home, takeoff=tuple(tr.xyz[air[0]])
    )

    def config(doc: str, tag: str) -> str:
        return wpml(etree.fromstring(doc.encode()), f"kml:Document/wpml:missionConfig/wpml:{tag}")

    for rtl, action in ((True, "goHome"), (False, "autoLand")):
        template, waylines = wpml_documents(tr, terrain, rtl=rtl, landing=None if rtl else launch, **kw)
        assert config(template, "finishAction") == config(waylines, "finishAction") == action
        assert float(config(waylines, "takeOffSecurityHeight")) == pytest.approx(
            tr.xyz[air[0], 2] - home[2], abs=0.006
        )
        assert float(config(waylines, "globalTransitionalSpeed")) == 15.0  # DJI's limit, not 20
    # a landing site off the last waypoint: one more waypoint above it (autoLand lands there)
    spot = (launch[0] + 50.0, launch[1])
    _, waylines = wpml_documents(tr, terrain, landing=spot, **kw)
    pms = etree.fromstring(waylines.encode()).findall("kml:Document/kml:Folder/kml:Placemark", NS)
    assert len(pms) == len(kw["indices"]) + 1
    lon, lat = terrain.to_lonlat([spot[0]], [spot[1]])
    assert wpml(pms[-1], "kml:Point/kml:coordinates") == f"{lon[0]:.7f},{lat[0]:.7f}"
    assert wpml(pms[-1], "wpml:executeHeight") == wpml(pms[-2], "wpml:executeHeight")
    # no launch site: the plan ends in the air, the pilot takes over; the climb is min_agl_m
    free = make_track(terrain)
    _, waylines = wpml_documents(free, terrain, indices=[0, 50, 199], cruise_speed_mps=8.0, tolerance_m=5.0)
    assert config(waylines, "finishAction") == "noAction"
    assert float(config(waylines, "takeOffSecurityHeight")) == 30.0
    xyz = free.xyz[[0, 50, 199]]
    low = terrain.height_at(xyz[:, 0], xyz[:, 1]).min()
    assert float(config(waylines, "globalRTHHeight")) == pytest.approx(xyz[:, 2].max() - low, abs=0.006)


# ---------------------------------------------------------------------------------------------
# several teams: the sectors and every team's tracks at the top


def test_a_teams_kml_holds_each_sector_and_each_teams_tracks(tmp_path, run):
    from dataclasses import replace

    from fm2plan.io import geojson

    terrain = make_terrain(make_grid())
    g = terrain.grid
    square = np.array([[g.x0 + 60, g.y0 + 60], [g.x0 + 600, g.y0 + 60], [g.x0 + 600, g.y0 + 500]])
    feats = []
    for k, dx in enumerate((0.0, 500.0), start=1):
        ring = geojson.polygon_ring(terrain, square + [dx, 0.0])
        feats.append(
            {
                "type": "Feature",
                "geometry": {"type": "Polygon", "coordinates": [ring]},
                "properties": {
                    "kind": "sector",
                    "team": f"team-{k}",
                    "poa": 0.4,
                    "estimated_s": 3600.0,
                    "area_m2": 1e5,
                },
            }
        )
    outer = geojson.polygon_ring(terrain, square + [0.0, 300.0])
    hole = geojson.polygon_ring(terrain, 0.5 * square + [g.x0 / 2 + 100, g.y0 / 2 + 350])[::-1]
    no_fly = {
        "type": "Feature",
        "geometry": {"type": "Polygon", "coordinates": [outer, hole]},
        "properties": {"kind": "no_fly", "area_m2": 1e5},
    }
    mast = {
        "type": "Feature",
        "geometry": {"type": "Point", "coordinates": outer[0][:2]},
        "properties": {"kind": "obstacle", "name": "mast", "height_m": 80.0, "radius_m": 30.0},
    }
    tracks = [("team-1", make_track(terrain)), ("team-2", make_track(terrain, dy=90.0, seed=1))]
    sites = [("launch team-1", (outer[1][0], outer[1][1]))]
    text = mission_kml(terrain, [*feats, no_fly, mast], tracks, name="two teams", sites=sites)
    path = tmp_path / "mission.kml"
    path.write_text(text, encoding="utf-8")
    doc = fkml.KML.parse(path, validate=True).features[0]
    top = kml_folders(doc)
    assert list(top) == ["Sectors", "No-fly zones", "Obstacles", "Sites", "Tracks"]
    (nf,) = top["No-fly zones"].features
    (inner,) = nf.kml_geometry.geometry.interiors
    assert np.allclose(np.array(nf.kml_geometry.geometry.exterior.coords)[:, :2], outer)
    assert np.allclose(np.array(inner.coords)[:, :2], hole)  # the hole kept
    (ob,) = top["Obstacles"].features
    assert ob.name == "mast" and ob.kml_geometry.geometry.coords[0][:2] == tuple(outer[0][:2])
    assert [pm.name for pm in top["Sites"].features] == ["launch team-1"]
    for pm, f in zip(top["Sectors"].features, feats):
        assert pm.name == f"sector {f['properties']['team']}"
        assert np.allclose(
            np.array(pm.kml_geometry.geometry.exterior.coords)[:, :2], f["geometry"]["coordinates"][0]
        )
    teams = kml_folders(top["Tracks"])
    assert list(teams) == ["team team-1", "team team-2"]
    for (_, tr), folder in zip(tracks, teams.values()):
        (uav,) = folder.features
        (pm,) = uav.features
        xyz = np.array(pm.kml_geometry.geometry.coords)
        assert 2 <= len(xyz) <= len(tr.t)
        assert np.abs(xyz[[0, -1], 2] - tr.xyz[[0, -1], 2]).max() <= 0.0051
    # with the kml format a teams run writes it at the top, beside mission.geojson
    m = run[0]
    assert team_outputs.top_files(replace(m, output=replace(m.output, formats=("kml",))))[-1] == "mission.kml"
    assert "mission.kml" not in team_outputs.top_files(replace(m, output=replace(m.output, formats=("csv",))))


def test_an_existing_mission_kml_is_refused_without_overwrite(tmp_path):
    path = make_scenario(tmp_path / "s", 201, kind="ridged", vehicle="multirotor", shape="leader-only")
    m = yaml.safe_load(path.read_text())
    m["output"]["formats"] = ["csv", "kml"]
    path.write_text(yaml.safe_dump(m, sort_keys=False))
    out = tmp_path / "out"
    out.mkdir()
    (out / "mission.kml").write_text("mine")
    r = runner.invoke(app, ["run", str(path), "--out", str(out), "-q"])
    assert r.exit_code == 1 and "mission.kml" in r.output and "--overwrite" in r.output
    assert (out / "mission.kml").read_text() == "mine" and sorted(p.name for p in out.iterdir()) == [
        "mission.kml"
    ]
