"""Launch-to-landing sorties (issue 12), run as a user runs them and judged from the output files.

One random ridged scenario of :mod:`tests.scenarios` (a multirotor line of three) gets a launch
site beside its search zone, a no-fly strip across part of the zone and a mast inside it
(:func:`tests.sortie_checks.sortie_scenario`). It is planned with ``fm2plan run`` three times:

- ``one``: with the launch and no endurance (one sortie), to measure its airborne time;
- ``sorties``: with an endurance whose budget (``endurance × (1 − reserve)``) is 60 % of that
  airborne time, a reserve of 0.25 and a turnaround of 420 s (not the defaults): several sorties;
- ``single``: without launch or endurance (the plan starts and ends in the air), the zigzag started
  at the same end (``coverage.start`` at the launch site), for the resume-exactness comparison.

Every check reads only the files (CSV rows, ``report.json``, ``mission.geojson``, the flight plans
through pymavlink, gpxpy and JSON) and compares them with its own computation: the battery budget
and the turnaround measured on the rows, the no-fly strip and the mast from the files this test
wrote (shapely, lon/lat; a solid cylinder), heights over the DEM read with rasterio
(:class:`tests.flight_checks.Surface`), swath coverage with shapely buffers. A fixed-wing sortie
over a flat sea and the inputs ``fm2plan run`` must refuse complete the set.

Tests marked ``xfail(strict=True)`` are product bugs found here (each reason says what is wrong);
they fail today and turn into errors the day the bug is fixed, to be unmarked then.
"""

from __future__ import annotations

import copy
import itertools
import json
import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.coverage.sensors import lane_spacing_of
from tests import sortie_checks as sc
from tests.flight_checks import Surface, check_run

runner = CliRunner()

SEED, KIND, SHAPE = 0, "ridged", "line"
UAVS = ("leader", "follower-1", "follower-2")
RESERVE = 0.25
TURNAROUND_S = 420.0
SHARE = 0.6  # the sorties' budget, as a share of the one sortie's airborne time
GROUND_TOL_M = 5.0  # a ground spot against our own DEM sampling (the planner resamples it)
FLYING = ("transit", "survey", "return")


def run(mission: dict, folder: Path, name: str):
    """``fm2plan run`` of ``mission`` written as ``<name>.yaml``, into ``folder/<name>``."""
    path = sc.write_mission(Path(folder) / f"{name}.yaml", mission)
    out = Path(folder) / name
    r = runner.invoke(app, ["run", str(path), "--out", str(out), "-q"])
    return path, out, r


def _launched(scenario: dict, **flight) -> dict:
    m = copy.deepcopy(scenario["mission"])
    m["launch"] = {"at": list(scenario["launch"])}
    m["flight"].update(flight)
    return m


def _load(path: Path, out: Path) -> SimpleNamespace:
    from fm2plan.mission import load_mission

    rep = json.loads((out / "report.json").read_text())
    m = load_mission(path)
    return SimpleNamespace(
        path=path,
        out=out,
        report=rep,
        crs=rep["crs"],
        mission=m,
        rows={u: sc.read_rows(out / f"{u}.csv") for u in UAVS},
        surface=Surface(m.terrain, rep["crs"]),
    )


# ---------------------------------------------------------------------------------------------
# the runs (module scope: each is planned once and judged by many tests)


@pytest.fixture(scope="module")
def scenario(tmp_path_factory):
    s = sc.sortie_scenario(
        tmp_path_factory.mktemp("sorties"), SEED, kind=KIND, vehicle="multirotor", shape=SHAPE
    )
    # the paper's zigzag: these tests read each sortie against the lanes it owns, one lane apart
    # (under pos a sortie may end inside a strip's pass: tests/test_pos_levels.py; and the
    # random missions' sorties fly pos: tests/test_random_missions.py)
    s["mission"].setdefault("coverage", {})["pattern"] = "paper"
    return s


@pytest.fixture(scope="module")
def one(scenario):
    path, out, r = run(_launched(scenario), scenario["folder"], "one")
    assert r.exit_code == 0, r.output
    return _load(path, out)


@pytest.fixture(scope="module")
def sorties(scenario, one):
    assert len(one.report["sorties"]) == 1
    air = one.report["sorties"][0]["airborne_s"]
    endurance = math.ceil(SHARE * air / (1.0 - RESERVE))
    m = _launched(scenario, endurance_s=endurance, reserve=RESERVE, turnaround_s=TURNAROUND_S)
    path, out, r = run(m, scenario["folder"], "sorties")
    assert r.exit_code == 0, r.output
    res = _load(path, out)
    res.endurance = endurance
    res.budget = endurance * (1.0 - RESERVE)
    res.K = len(res.report["sorties"])
    assert res.K >= 2, res.report["sorties"]
    return res


@pytest.fixture(scope="module")
def single(scenario):
    m = copy.deepcopy(scenario["mission"])
    m["coverage"].setdefault("start", list(scenario["launch"]))
    path, out, r = run(m, scenario["folder"], "single")
    assert r.exit_code == 0, r.output
    return _load(path, out)


def _per_sortie(run_, fn):
    """``fn(uav, k, rows, idx)`` for every UAV and sortie (idx: the rows of sortie k)."""
    return {
        (u, k): fn(u, k, rows, idx)
        for u, rows in run_.rows.items()
        for k, idx in enumerate(sc.sorties_of(rows), start=1)
    }


# ---------------------------------------------------------------------------------------------
# 1. the multirotor sorties: battery, ground time, airspace, heights, phases


@pytest.mark.parametrize("which", ["one", "sorties"])
def test_sortie_runs_pass_the_independent_checker(which, request):
    """Envelope between rows, heights over the DEM (take-off, landing and ground rows exempt),
    separation between the UAVs over the whole timeline, lon/lat, coverage."""
    run_ = request.getfixturevalue(which)
    res = check_run(run_.path, run_.out)
    assert res["violations"] == [], res["violations"][:20]
    assert set(res["uavs"]) == set(UAVS)
    assert res["separation"]["min_m"] >= run_.mission.formation.min_separation_m - 0.01


def test_the_output_folder_holds_one_flight_plan_per_uav_and_sortie(sorties):
    names = {"mission.geojson", "report.json"}
    for u in UAVS:
        names |= {f"{u}.csv", f"{u}.gpx"}
        names |= {f"{u}-sortie{k}.{ext}" for k in range(1, sorties.K + 1) for ext in ("plan", "waypoints")}
    assert {p.name for p in sorties.out.iterdir()} == names


def test_sortie_numbers_run_from_one_and_phases_come_in_order(sorties):
    for u, rows in sorties.rows.items():
        s = rows["sortie"]
        assert s[0] == 1 and s[-1] == sorties.K, u
        assert set(np.diff(s)) <= {0, 1}, f"{u}: sortie numbers not contiguous"
        assert set(rows["phase"]) <= {"ground", *sc.PHASE_ORDER}, set(rows["phase"])
        for k, idx in enumerate(sc.sorties_of(rows), start=1):
            runs = sc.phase_runs(rows["phase"][idx])
            assert sc.phases_in_order(rows["phase"][idx]), (u, k, runs)


def test_every_uav_is_airborne_within_the_battery_budget(sorties):
    """Lift-off to touchdown on the rows, two ways: the altitudes alone, and the widest reading
    of the phases (the last ground row before the take-off to the first ground row after the
    landing); both within endurance × (1 − reserve)."""

    def measure(u, k, rows, idx):
        a, b = sc.lift_touch(rows, idx)
        ph = rows["phase"][idx]
        first = np.flatnonzero(ph == "takeoff")[0]
        last = np.flatnonzero(ph == "landing")[-1]
        first = first - 1 if first > 0 else first
        last = last + 1 if last + 1 < len(idx) else last
        t = rows["t_s"]
        return t[b] - t[a], t[idx[last]] - t[idx[first]]

    got = _per_sortie(sorties, measure)
    for key, (physical, widest) in got.items():
        assert physical <= widest + 1e-9, key
        assert widest <= sorties.budget + 1e-3, (key, widest, sorties.budget)
    # the budget is used: a sortie is not cut far shorter than it has to be
    assert max(p for p, _ in got.values()) > 0.5 * sorties.budget


def test_the_uavs_stand_turnaround_s_on_the_ground_between_sorties(sorties):
    for u, rows in sorties.rows.items():
        per = sc.sorties_of(rows)
        t = rows["t_s"]
        for k in range(len(per) - 1):
            _, down = sc.lift_touch(rows, per[k])
            up, _ = sc.lift_touch(rows, per[k + 1])
            assert t[up] - t[down] >= TURNAROUND_S - 1e-3, (u, k + 1, t[up] - t[down])
            # on the ground, at rest, in between (the rows of one sortie)
            for a, b in ((down, per[k][-1]), (per[k + 1][0], up)):
                seg = np.arange(a, b + 1)
                xyz = np.column_stack([rows["x_m"][seg], rows["y_m"][seg], rows["alt_m"][seg]])
                assert np.abs(xyz - xyz[0]).max() < 1e-3, (u, k + 1)
                agl = xyz[0, 2] - sorties.surface(xyz[:1, 0], xyz[:1, 1])[0]
                assert abs(agl) <= GROUND_TOL_M, (u, k + 1, agl)


def test_no_row_or_segment_enters_the_no_fly_strip(sorties, scenario):
    from shapely import intersects_xy
    from shapely.geometry import Polygon

    poly = Polygon(scenario["no_fly"])
    for u, rows in sorties.rows.items():
        q = sc.segment_samples(np.column_stack([rows["lon"], rows["lat"]]), 21)
        assert not intersects_xy(poly, q[:, 0], q[:, 1]).any(), u


def test_every_row_and_segment_keeps_min_separation_from_the_mast(sorties, scenario):
    mast = scenario["mast"]
    (mx,), (my,) = sc.to_crs(sorties.crs, [mast["lonlat"][0]], [mast["lonlat"][1]])
    base = float(sorties.surface(np.array([mx]), np.array([my]))[0])
    sep = sorties.mission.formation.min_separation_m
    closest = math.inf
    for u, rows in sorties.rows.items():
        p = np.column_stack([rows["x_m"], rows["y_m"], rows["alt_m"]])
        d_rows = sc.cylinder_distance(p, (mx, my), mast["radius_m"], base, base + mast["height_m"])
        d_seg = sc.cylinder_distance(
            sc.segment_samples(p, 11), (mx, my), mast["radius_m"], base, base + mast["height_m"]
        )
        assert d_rows.min() >= sep - 0.5, (u, d_rows.min())
        assert d_seg.min() >= sep - 1.0, (u, d_seg.min())
        closest = min(closest, d_rows.min())
    # the mast is in the way: somebody passes within a few separations of it
    assert closest < 4 * sep, closest


def test_min_agl_holds_on_every_row_but_take_off_landing_and_ground(sorties):
    h = sorties.mission.flight.min_agl_m
    for u, rows in sorties.rows.items():
        agl = rows["alt_m"] - sorties.surface(rows["x_m"], rows["y_m"])
        fly = np.isin(rows["phase"], FLYING)
        assert agl[fly].min() >= h - 0.5, (u, agl[fly].min())
        # the exemption is needed: the take-off and landing rows go down to the ground
        low = np.isin(rows["phase"], ("takeoff", "landing"))
        assert abs(agl[low].min()) <= GROUND_TOL_M, u


def test_multirotors_climb_vertically_leader_first_from_separate_spots(sorties):
    """Take-off and landing columns are vertical; the UAVs lift off one after the other, leader
    first, and touch down in the same order; their ground spots are min_separation_m apart."""
    sep = sorties.mission.formation.min_separation_m
    for k in range(1, sorties.K + 1):
        lift, touch, spots = [], [], []
        for u in UAVS:
            rows = sorties.rows[u]
            idx = sc.sorties_of(rows)[k - 1]
            for phase in ("takeoff", "landing"):
                # a vertical column over the ground spot, and (when the formation's first or
                # last sample is not straight above it) a short level move at the column's top
                i = idx[rows["phase"][idx] == phase]
                xy = np.column_stack([rows["x_m"][i], rows["y_m"][i]])
                z = rows["alt_m"][i]
                spot = xy[0] if phase == "takeoff" else xy[-1]
                col = np.hypot(*(xy - spot).T) < 1e-3
                assert col.sum() >= 2, (u, k, phase, "no column")
                level = ~col
                if level.any():
                    assert np.ptp(z[level]) < 0.05 + 1e-3, (u, k, phase, "move not level")
                    assert np.hypot(*(xy[level] - spot).T).max() < 30.0, (u, k, phase)
                    top = z[col].max() if phase == "takeoff" else z[col].max()
                    assert abs(z[level].mean() - top) < 0.05 + 1e-3, (u, k, phase)
            a, b = sc.lift_touch(rows, idx)
            lift.append(rows["t_s"][a])
            touch.append(rows["t_s"][b])
            spots.append((rows["x_m"][a], rows["y_m"][a]))
        assert lift == sorted(lift) and len(set(lift)) == len(lift), (k, lift)
        assert touch == sorted(touch) and len(set(touch)) == len(touch), (k, touch)
        for i in range(len(spots)):
            for j in range(i + 1, len(spots)):
                assert math.dist(spots[i], spots[j]) >= sep - 1e-3, (k, i, j)


def test_every_uav_lands_where_it_took_off_and_takes_off_there_again(sorties):
    for u, rows in sorties.rows.items():
        per = sc.sorties_of(rows)
        xy = np.column_stack([rows["x_m"], rows["y_m"]])
        for k, idx in enumerate(per, start=1):
            assert math.dist(xy[idx[0]], xy[idx[-1]]) <= 1.0, (u, k)
            if k < len(per):
                assert math.dist(xy[idx[-1]], xy[per[k][0]]) <= 1.0, (u, k)


# ---------------------------------------------------------------------------------------------
# 2. resume exactness: the sorties' surveys are the single flight's lanes, each once


def _survey_lines(run_, uav="leader") -> list[list[np.ndarray]]:
    """Per sortie, the ground tracks of its survey rows (one polyline per run of rows)."""
    rows = run_.rows[uav]
    xy = np.column_stack([rows["x_m"], rows["y_m"]])
    out = []
    for idx in sc.sorties_of(rows):
        i = idx[rows["phase"][idx] == "survey"]
        cuts = np.flatnonzero(np.diff(i) > 1) + 1
        out.append([xy[part] for part in np.split(i, cuts)])
    return out


def _zigzag_xy(run_) -> np.ndarray:
    (f,) = sc.features(run_.out, "zigzag")
    c = np.asarray(f["geometry"]["coordinates"], float)
    x, y = sc.to_crs(run_.crs, c[:, 0], c[:, 1])
    return np.column_stack([x, y])


def test_the_sorties_survey_the_single_flights_lanes(sorties, single):
    lane = lane_spacing_of(sorties.mission)
    zones = sc.zone_polygons(sorties.out, sorties.crs)
    zones_single = sc.zone_polygons(single.out, single.crs)
    assert zones.symmetric_difference(zones_single).area <= 1e-3 * zones.area
    assert np.allclose(_zigzag_xy(sorties), _zigzag_xy(single), atol=0.05)
    lines = [ln for per in _survey_lines(sorties) for ln in per]
    rows = single.rows["leader"]
    one_line = [np.column_stack([rows["x_m"], rows["y_m"]])]
    got = sc.swath_area(lines, lane, zones)
    ref = sc.swath_area(one_line, lane, zones)
    assert abs(got - ref) <= 0.01 * ref, (got, ref)
    assert got >= 0.9 * zones.area, (got, zones.area)


def test_each_lane_is_surveyed_by_exactly_one_sortie(sorties):
    """The report's survey ranges tile the zigzag (first vertex 0, last the zigzag's last, each
    range after the previous one), and on the rows every zigzag segment at least a lane long
    is flown in survey by the sortie whose range holds it, and by no other (a segment is flown
    by a sortie when 80 % of its middle points lie within a quarter lane of that sortie's survey
    track, its corners apart); a segment between two ranges, by none."""
    from shapely import MultiLineString, Point

    V = _zigzag_xy(sorties)
    ranges = [tuple(s["survey_vertices"]) for s in sorties.report["sorties"]]
    assert ranges[0][0] == 0 and ranges[-1][1] == len(V) - 1, ranges
    for (a0, b0), (a1, b1) in itertools.pairwise(ranges):
        assert a0 < b0 < a1 < b1, ranges
    lane = lane_spacing_of(sorties.mission)
    tracks = [MultiLineString(per) for per in _survey_lines(sorties)]
    checked = 0
    for i in range(len(V) - 1):
        if math.dist(V[i], V[i + 1]) < lane:
            continue
        # the middle of the segment: the rounded turns cut its corners
        pts = V[i] + np.linspace(0.2, 0.8, 13)[:, None] * (V[i + 1] - V[i])
        flown = {
            k
            for k, tr in enumerate(tracks, start=1)
            if np.mean([tr.distance(Point(*p)) <= 0.25 * lane for p in pts]) >= 0.8
        }
        owner = {k for k, (a, b) in enumerate(ranges, start=1) if a <= i and i + 1 <= b}
        assert flown == owner, (i, flown, owner, ranges)
        checked += 1
    assert checked >= 4


# ---------------------------------------------------------------------------------------------
# 3. real clients: pymavlink, QGroundControl's plan format, gpxpy, shapely


def _mav():
    from pymavlink import mavutil

    return mavutil.mavlink


def test_every_waypoints_file_loads_in_pymavlink(sorties):
    from pymavlink import mavwp

    MAV = _mav()
    for u, rows in sorties.rows.items():
        for k, idx in enumerate(sc.sorties_of(rows), start=1):
            loader = mavwp.MAVWPLoader()
            n = loader.load(str(sorties.out / f"{u}-sortie{k}.waypoints"))
            wps = [loader.wp(i) for i in range(n)]
            cmds = [w.command for w in wps]
            assert n >= 4 and cmds[1] == MAV.MAV_CMD_NAV_TAKEOFF, (u, k, cmds[:3])
            assert cmds[-1] == MAV.MAV_CMD_NAV_LAND, (u, k, cmds[-1])
            assert set(cmds[2:-1]) == {MAV.MAV_CMD_NAV_WAYPOINT}, (u, k)
            assert all(w.frame == MAV.MAV_FRAME_GLOBAL for w in wps)
            home, land = wps[0], wps[-1]
            a, b = idx[0], idx[-1]
            assert abs(home.x - rows["lat"][a]) < 2e-7 and abs(home.y - rows["lon"][a]) < 2e-7
            assert abs(home.z - rows["alt_m"][a]) < 0.011
            assert abs(land.x - rows["lat"][b]) < 2e-7 and abs(land.y - rows["lon"][b]) < 2e-7
            assert abs(land.z - rows["alt_m"][b]) < 0.011
            # every waypoint is one of the sortie's airborne rows
            fly = idx[np.isin(rows["phase"][idx], FLYING)]
            # (a point the sortie flies over twice, the stub out and back at its transit
            # levels, has one row per pass: any of them)
            for w in wps[2:-1]:
                d = np.abs(rows["lat"][fly] - w.x) + np.abs(rows["lon"][fly] - w.y)
                near = fly[d < 4e-7]
                assert len(near) and np.abs(rows["alt_m"][near] - w.z).min() < 0.011, (u, k, w.seq)


def test_every_plan_file_is_a_qgc_plan_with_mavlink_commands(sorties):
    MAV = _mav()
    for u, rows in sorties.rows.items():
        for k, idx in enumerate(sc.sorties_of(rows), start=1):
            doc = json.loads((sorties.out / f"{u}-sortie{k}.plan").read_text())
            assert doc["fileType"] == "Plan"
            m = doc["mission"]
            a = idx[0]
            lat, lon, alt = m["plannedHomePosition"]
            assert abs(lat - rows["lat"][a]) < 2e-7 and abs(lon - rows["lon"][a]) < 2e-7
            assert abs(alt - rows["alt_m"][a]) < 0.011
            cmds = [it["command"] for it in m["items"]]
            assert cmds[0] == MAV.MAV_CMD_NAV_TAKEOFF and cmds[-1] == MAV.MAV_CMD_NAV_LAND
            assert set(cmds[1:-1]) == {MAV.MAV_CMD_NAV_WAYPOINT}
            assert all(it["frame"] == MAV.MAV_FRAME_GLOBAL for it in m["items"])
            b = idx[-1]
            la, lo, al = m["items"][-1]["params"][4:7]
            assert abs(la - rows["lat"][b]) < 2e-7 and abs(lo - rows["lon"][b]) < 2e-7
            assert abs(al - rows["alt_m"][b]) < 0.011
            assert m["vehicleType"] == MAV.MAV_TYPE_QUADROTOR


def test_every_gpx_loads_in_gpxpy_with_one_track_per_sortie(sorties):
    import gpxpy

    for u, rows in sorties.rows.items():
        g = gpxpy.parse((sorties.out / f"{u}.gpx").read_text())
        assert len(g.tracks) == sorties.K, u
        for k, (trk, idx) in enumerate(zip(g.tracks, sc.sorties_of(rows)), start=1):
            pts = [p for s in trk.segments for p in s.points]
            lat = np.array([p.latitude for p in pts])
            lon = np.array([p.longitude for p in pts])
            ele = np.array([p.elevation for p in pts])
            assert len(pts) >= 10
            # the points are rows of this sortie, none of another
            mine = np.column_stack([rows["lat"][idx], rows["lon"][idx], rows["alt_m"][idx]])
            for q in np.column_stack([lat, lon, ele])[:: max(1, len(pts) // 50)]:
                d = np.abs(mine[:, :2] - q[:2]).sum(axis=1) + np.abs(mine[:, 2] - q[2]) * 1e-5
                assert d.min() < 4e-7, (u, k, q)
            assert ele.max() > rows["alt_m"][idx].min() + sorties.mission.flight.min_agl_m


def test_mission_geojson_holds_the_airspace_and_one_trajectory_per_uav_and_sortie(sorties, scenario):
    from shapely.geometry import Polygon, shape

    fc = json.loads((sorties.out / "mission.geojson").read_text())
    for f in fc["features"]:
        assert shape(f["geometry"]).is_valid, f["properties"]["kind"]
    (nf,) = sc.features(sorties.out, "no_fly")
    mine = Polygon(scenario["no_fly"])
    assert shape(nf["geometry"]).symmetric_difference(mine).area <= 1e-3 * mine.area
    (ob,) = sc.features(sorties.out, "obstacle")
    assert ob["geometry"]["type"] == "Point"
    assert math.dist(ob["geometry"]["coordinates"][:2], scenario["mast"]["lonlat"]) < 1e-6
    assert ob["properties"]["height_m"] == pytest.approx(scenario["mast"]["height_m"])
    assert ob["properties"]["radius_m"] == pytest.approx(30.0)
    traj = sc.features(sorties.out, "trajectory")
    keys = sorted((f["properties"]["uav"], f["properties"]["sortie"]) for f in traj)
    assert keys == sorted((u, k) for u in UAVS for k in range(1, sorties.K + 1))
    for f in traj:
        rows = sorties.rows[f["properties"]["uav"]]
        idx = sc.sorties_of(rows)[f["properties"]["sortie"] - 1]
        c = np.asarray(f["geometry"]["coordinates"])
        assert len(c) == len(idx)
        assert np.abs(c[:, 0] - rows["lon"][idx]).max() < 2e-7
        assert np.abs(c[:, 1] - rows["lat"][idx]).max() < 2e-7


def test_rtl_plans_end_with_return_to_launch(scenario):
    """With ``landing: {return: rtl}`` every plan ends with NAV_RETURN_TO_LAUNCH (20)."""
    from pymavlink import mavwp

    m = _launched(scenario)
    m["landing"] = {"return": "rtl"}
    _path, out, r = run(m, scenario["folder"], "rtl")
    assert r.exit_code == 0, (r.exit_code, r.stderr, r.exception)
    MAV = _mav()
    for u in UAVS:
        loader = mavwp.MAVWPLoader()
        n = loader.load(str(out / f"{u}.waypoints"))
        assert loader.wp(n - 1).command == MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH
        doc = json.loads((out / f"{u}.plan").read_text())
        assert doc["mission"]["items"][-1]["command"] == MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH


# ---------------------------------------------------------------------------------------------
# 4. report.json: the sorties and the POS curve against the rows


def test_report_sorties_match_the_rows(sorties):
    rep = sorties.report["sorties"]
    assert [s["number"] for s in rep] == list(range(1, sorties.K + 1))
    for k, s in enumerate(rep, start=1):
        lifts, touches = [], []
        for rows in sorties.rows.values():
            a, b = sc.lift_touch(rows, sc.sorties_of(rows)[k - 1])
            lifts.append(rows["t_s"][a])
            touches.append(rows["t_s"][b])
        air = max(b - a for a, b in zip(lifts, touches))
        assert s["airborne_s"] == pytest.approx(air, abs=0.01), k
        assert s["battery_used"] == pytest.approx(s["airborne_s"] / sorties.endurance, rel=1e-9)
        assert s["battery_used"] <= 1.0 - RESERVE + 1e-6
        assert s["start_s"] == pytest.approx(min(lifts), abs=0.01)
        assert s["end_s"] == pytest.approx(max(touches), abs=0.01)
        lead = sorties.rows["leader"]
        idx = sc.sorties_of(lead)[k - 1]
        i = idx[lead["phase"][idx] == "survey"]
        assert s["survey_start_s"] == pytest.approx(lead["t_s"][i[0]], abs=0.01)
        # a row's phase is that of the segment it starts: the survey ends at the row after its
        # last one (the first return row, at the sortie's last zigzag vertex)
        assert s["survey_end_s"] == pytest.approx(lead["t_s"][i[-1] + 1], abs=0.01)
        a, b = sc.lift_touch(lead, idx)
        p = np.column_stack([lead["x_m"], lead["y_m"], lead["alt_m"]])[a : b + 1]
        assert s["distance_m"] == pytest.approx(np.linalg.norm(np.diff(p, axis=0), axis=1).sum(), rel=2e-3)


def test_report_poa_searched_is_each_sorties_share_of_the_final_pos(sorties):
    """Each sortie's ``poa_searched`` is the probability first found during it: an independent
    Monte-Carlo evaluation (tests/mc_pos.py: targets drawn from the mission's input, found when
    a CSV segment passes within half a lane) counts the targets found in each sortie's window;
    the shares add up to the final POS."""
    from tests.mc_pos import detection_times, draw_targets, swath_width_m

    targets = draw_targets(sorties.path, 6000, sorties.crs, seed=2)
    first = detection_times(targets, sorties.out, swath_width_m(sorties.path))
    rep = sorties.report["sorties"]
    for s in rep:
        mc = float(((first >= s["start_s"] - 1e-6) & (first <= s["end_s"] + 1e-6)).mean())
        assert s["poa_searched"] == pytest.approx(mc, abs=0.03), (s["number"], s["poa_searched"], mc)
    final = sorties.report["pos_curve"]["final_pos"]
    assert sum(s["poa_searched"] for s in rep) == pytest.approx(final, abs=1e-6)


def test_report_pos_curve_rises_while_surveying_and_not_on_the_ground(sorties):
    pc = sorties.report["pos_curve"]
    t, pos = np.asarray(pc["t_s"]), np.asarray(pc["pos"])
    end = max(rows["t_s"][-1] for rows in sorties.rows.values())
    assert np.all(np.diff(t) > 0) and np.all(np.diff(pos) >= -1e-12)
    assert 0.0 < pc["t50_s"] <= end and (pc["t90_s"] is None) == (pc["final_pos"] < 0.9)
    assert pos[-1] == pytest.approx(pc["final_pos"], rel=1e-6)
    assert np.interp(pc["t50_s"], t, pos) == pytest.approx(0.5, rel=0.02)  # the time POS reaches 0.5
    rep = sorties.report["sorties"]
    for s, nxt in itertools.pairwise(rep):  # every UAV on the ground: POS stands still
        flat = (t >= s["end_s"]) & (t <= nxt["start_s"])
        assert flat.sum() >= 1
        assert np.ptp(pos[flat]) <= 1e-9, (s["number"], pos[flat])


# ---------------------------------------------------------------------------------------------
# 5. a fixed-wing sortie from a vessel on a flat sea


@pytest.fixture(scope="module")
def fixed_wing(tmp_path_factory):
    s = sc.sortie_scenario(
        tmp_path_factory.mktemp("fixed_wing"),
        2,
        kind="flat_sea",
        vehicle="fixed-wing",
        shape="line",
        no_fly=False,
        mast=False,
    )
    path, out, r = run(_launched(s), s["folder"], "one")
    assert r.exit_code == 0, r.output
    res = _load(path, out)
    res.scenario = s
    return res


def test_fixed_wing_sortie_passes_the_checker_and_keeps_its_min_speed(fixed_wing):
    res = check_run(fixed_wing.path, fixed_wing.out)
    assert res["violations"] == [], res["violations"][:20]
    env = fixed_wing.mission.envelope
    for u, rows in fixed_wing.rows.items():
        t = rows["t_s"]
        vh = np.hypot(np.diff(rows["x_m"]), np.diff(rows["y_m"])) / np.diff(t)
        fly = np.isin(rows["phase"][:-1], FLYING) & np.isin(rows["phase"][1:], FLYING)
        assert vh[fly].min() >= env.min_speed_mps * 0.995, (u, vh[fly].min())
        # airborne take-off and landing rows too (the climb-out and the approach)
        agl = rows["alt_m"] - fixed_wing.surface(rows["x_m"], rows["y_m"])
        up = (agl[:-1] > 1.0) & (agl[1:] > 1.0)
        assert vh[up].min() >= env.min_speed_mps * 0.995, (u, vh[up].min())


def test_fixed_wing_rolls_on_the_surface_along_a_straight_runway(fixed_wing):
    """Take-off: from a standstill on the sea surface (flat 0.0), a roll on it, then a climb-out
    on the same straight line; the landing mirrors it."""
    h = fixed_wing.mission.flight.height_agl_m
    for u, rows in fixed_wing.rows.items():
        for k, idx in enumerate(sc.sorties_of(rows), start=1):
            ph = rows["phase"][idx]
            for seq in (idx[ph == "takeoff"], idx[ph == "landing"][::-1]):
                z = rows["alt_m"][seq]
                assert abs(z[0]) <= 0.01, (u, k)
                assert np.sum(np.abs(z) <= 0.01) >= 3 and z[-1] > 0.5 * h, (u, k, z[:3], z[-1])
                assert np.all(np.diff(z) >= -0.01), (u, k, "climb-out not monotone")
                xy = np.column_stack([rows["x_m"][seq], rows["y_m"][seq]])
                d = xy[-1] - xy[0]
                n = np.array([-d[1], d[0]]) / np.hypot(*d)
                assert np.abs((xy - xy[0]) @ n).max() <= 1.0, (u, k, "runway not straight")
            # the whole sortie starts at its first take-off row and ends at its last landing row
            assert ph[0] == "takeoff" and ph[-1] == "landing", (u, k)


def _first_steps(rows: dict, idx: np.ndarray):
    """(distance, duration) of the first step off the ground and the last step onto it."""
    a, b = sc.lift_touch(rows, idx) if (rows["phase"][idx] == "ground").any() else (idx[0], idx[-1])
    p = np.column_stack([rows["x_m"], rows["y_m"], rows["alt_m"]])
    t = rows["t_s"]
    return [
        (float(np.linalg.norm(p[a + 1] - p[a])), float(t[a + 1] - t[a])),
        (float(np.linalg.norm(p[b] - p[b - 1])), float(t[b] - t[b - 1])),
    ]


@pytest.mark.parametrize("which", ["multirotor", "fixed-wing"])
def test_take_off_starts_and_landing_ends_at_rest_within_max_accel(which, request):
    run_ = request.getfixturevalue("sorties" if which == "multirotor" else "fixed_wing")
    amax = run_.mission.envelope.max_accel_mps2
    worst = 0.0
    for rows in run_.rows.values():
        for idx in sc.sorties_of(rows):
            for step, dt in _first_steps(rows, idx):
                worst = max(worst, step / (0.5 * amax * dt * dt))
    assert worst <= 1.05, f"a first step {worst:.2f}x what max_accel_mps2 allows from rest"


# ---------------------------------------------------------------------------------------------
# product bugs found on other random scenarios (each a launch a crew could pick)


def test_a_launch_300_m_from_a_no_fly_zone_is_planned(tmp_path):
    s = sc.sortie_scenario(tmp_path, SEED, kind=KIND, vehicle="multirotor", shape=SHAPE, clear_m=300.0)
    _path, _out, r = run(_launched(s), tmp_path, "near")
    assert r.exit_code == 0, r.output


def test_a_fixed_wing_departure_u_turn_stays_on_the_map(tmp_path):
    s = sc.sortie_scenario(
        tmp_path, 1, kind="flat_sea", vehicle="fixed-wing", shape="line", no_fly=False, mast=False
    )
    _path, _out, r = run(_launched(s), tmp_path, "uturn")
    assert r.exit_code == 0, r.output


# ---------------------------------------------------------------------------------------------
# 6. inputs fm2plan run refuses: exit 1, one line naming the field, nothing written


def _off_the_dem(folder: Path) -> list[float]:
    import rasterio
    from rasterio.warp import transform

    with rasterio.open(folder / "dem.tif") as src:
        b, crs = src.bounds, src.crs
        w = b.right - b.left
        (lon,), (lat,) = transform(crs, "EPSG:4326", [b.left - 0.3 * w], [b.bottom - 0.3 * w])
    return [lon, lat]


def _bad(scenario, case: str) -> tuple[dict, str]:
    m = _launched(scenario)
    if case == "launch_in_no_fly":
        m["launch"]["at"] = scenario["zone_point"]
        return m, "launch.at"
    if case == "launch_off_the_dem":
        m["launch"]["at"] = _off_the_dem(scenario["folder"])
        return m, "launch.at"
    if case == "launch_at_the_mast":
        m["launch"]["at"] = scenario["mast_near"]
        return m, "launch.at"
    if case == "endurance_without_launch":
        del m["launch"]
        m["flight"]["endurance_s"] = 3600.0
        return m, "flight.endurance_s"
    if case == "no_fly_over_every_zone":
        del m["launch"]
        return m, "airspace.no_fly"
    raise ValueError(case)


def _refused(r, out: Path, field: str) -> str:
    assert r.exit_code == 1, (r.exit_code, r.output)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert field in lines[0] and lines[0].startswith("error: "), lines[0]
    assert not out.exists() or not any(out.iterdir()), sorted(out.iterdir())
    return lines[0]


@pytest.mark.parametrize(
    "case",
    [
        "launch_in_no_fly",
        "launch_off_the_dem",
        "launch_at_the_mast",
        "endurance_without_launch",
        "no_fly_over_every_zone",
    ],
)
def test_bad_sortie_inputs_are_refused_naming_the_field(scenario, one, case):
    m, field = _bad(scenario, case)
    if case == "no_fly_over_every_zone":
        # one polygon over every zone of the run, 200 m beyond them
        zones = sc.zone_polygons(one.out, one.crs).buffer(200.0).envelope
        from rasterio.warp import transform

        x, y = np.asarray(zones.exterior.coords).T
        lon, lat = transform(one.crs, "EPSG:4326", list(x), list(y))
        p = scenario["folder"] / "nofly_all.geojson"
        p.write_text(
            json.dumps(
                {
                    "type": "FeatureCollection",
                    "features": [
                        {
                            "type": "Feature",
                            "properties": {},
                            "geometry": {
                                "type": "Polygon",
                                "coordinates": [[[a, b] for a, b in zip(lon, lat)]],
                            },
                        }
                    ],
                }
            )
        )
        m["airspace"]["no_fly"] = str(p)
    _path, out, r = run(m, scenario["folder"], f"bad_{case}")
    _refused(r, out, field)


def test_too_short_an_endurance_states_a_minimum_that_plans(scenario):
    m = _launched(scenario, endurance_s=200.0)
    _path, out, r = run(m, scenario["folder"], "short")
    line = _refused(r, out, "flight.endurance_s")
    found = re.search(r"at least about (\d+(?:\.\d+)?) s", line)
    assert found, line
    minimum = math.ceil(float(found.group(1)))
    assert minimum > 200.0
    m["flight"]["endurance_s"] = minimum
    _path, out, r = run(m, scenario["folder"], "minimum")
    assert r.exit_code == 0, (minimum, r.output)
    rep = json.loads((out / "report.json").read_text())
    assert max(s["airborne_s"] for s in rep["sorties"]) <= minimum * 0.8 + 1e-3


def test_last_fit_with_a_lower_bound_is_the_brute_force_answer():
    """``last_fit`` skips candidates by the estimate's lower bound and tries them from the last
    one back: over random estimates (times not monotone in the lane end, bounds anywhere below
    them) it returns what checking every candidate returns, and estimates fewer of them."""
    from fm2plan.flight import sorties as S

    rng = np.random.default_rng(22)
    saved = 0
    for _ in range(300):
        n = int(rng.integers(1, 30))
        cands = np.sort(rng.choice(np.arange(1, 200), n, replace=False))
        t = np.cumsum(rng.uniform(0.0, 100.0, 200)) + rng.uniform(-50.0, 50.0, 200)
        low = t - rng.uniform(0.0, 300.0, 200)
        calls = []

        class Est:
            def airborne(self, a, b, first):
                calls.append(b)
                return float(t[b])

            def airborne_at_least(self, a, b, first):
                return float(low[b])

        ratio, budget = float(rng.uniform(0.8, 1.3)), float(rng.uniform(0.0, t[-1]))
        fits = [c for c in cands if ratio * t[c] <= budget]
        want = fits[-1] if fits else cands[0]
        assert S.last_fit(Est(), 0, cands, True, ratio, budget) == want
        saved += n - len(calls)
    assert saved > 0
