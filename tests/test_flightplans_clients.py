"""Flight plans read back as real clients read them.

``.waypoints`` are loaded with pymavlink (``mavwp.MAVWPLoader``, what MAVProxy and many scripts
use) and every item is packed as the ``MISSION_ITEM_INT`` an upload sends; ``.gpx`` with gpxpy;
``.plan`` JSON is checked against pymavlink's MAVLink enums (not our constants) and against the
rules QGroundControl's loader applies (``MissionItem::load``, ``MissionController``). The sortie
plans use a hand-built two-sortie timeline (ground, take-off, transit, survey, return, landing,
ground); lon/lat are checked against ``rasterio.warp.transform`` called directly.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import itertools
import json
from pathlib import Path

import gpxpy  # dev extra: a missing install fails here, it is never skipped
import numpy as np
import pytest
from pymavlink import mavutil, mavwp
from pymavlink.dialects.v20 import common as mavlink2

from fm2plan.core.model import Track
from fm2plan.io import flightplans, geojson
from fm2plan.io import staging as atomic
from tests.test_io import make_grid, make_terrain, make_track, ref_lonlat

MAV = mavutil.mavlink
CMD = {
    name: MAV.enums["MAV_CMD"][v].name
    for name, v in (
        ("takeoff", MAV.MAV_CMD_NAV_TAKEOFF),
        ("waypoint", MAV.MAV_CMD_NAV_WAYPOINT),
        ("land", MAV.MAV_CMD_NAV_LAND),
        ("rtl", MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH),
    )
}
GOLDEN = Path(__file__).parent / "data" / "golden"
EPOCH = "2024-05-01T10:00:00Z"
LAT_TOL = 5.1e-8  # 7 decimals written
ALT_TOL = 0.0051  # 2 decimals written
AGL = 60.0


# ---------------------------------------------------------------------------------------------
# a two-sortie timeline, built by hand


def sortie_track(terrain, uav="leader", *, launch, landing=None, n_sorties=2, dy=0.0):
    """One UAV's whole timeline: per sortie ground -> vertical take-off -> transit -> survey
    lanes -> return -> vertical landing, then ground time. Returns the Track, the per-sample
    sortie number (0 on the ground between sorties) and the phase names."""
    g = terrain.grid
    landing = launch if landing is None else landing
    z_launch = float(terrain.height_at(*launch))
    z_land = float(terrain.height_at(*landing))
    pts, phase, sortie = [], [], []

    def add(xy, z, ph, k):
        pts.append((float(xy[0]), float(xy[1]), float(z)))
        phase.append(ph)
        sortie.append(k)

    def leg(a, b, n, ph, k):
        for s in np.linspace(0.0, 1.0, n)[1:]:
            x, y = a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])
            add((x, y), float(terrain.height_at(x, y)) + AGL, ph, k)

    xs = (g.x0 + 8 * g.cell, g.x0 + (g.nx - 8) * g.cell)
    for k in range(1, n_sorties + 1):
        y = g.y0 + (8 + 6 * k) * g.cell + dy
        add(launch, z_launch, "ground", 0)
        for z in np.linspace(z_launch, z_launch + AGL, 7)[1:]:
            add(launch, z, "takeoff", k)
        start, end = (xs[0], y), (xs[1], y)
        leg(launch, start, 12, "transit", k)
        leg(start, end, 40, "survey", k)
        leg(end, (xs[0], y + 3 * g.cell), 40, "survey", k)
        leg((xs[0], y + 3 * g.cell), landing, 14, "return", k)
        top = pts[-1][2]
        for z in np.linspace(top, z_land, 7)[1:]:
            add(landing, z, "landing", k)
        add(landing, z_land, "ground", 0)
    xyz = np.array(pts)
    seg = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
    dt_s = np.where(seg > 0, seg / 8.0, 30.0)  # 8 m/s in the air, 30 s on the ground
    t = np.r_[0.0, np.cumsum(dt_s)]
    vel = np.diff(xyz, axis=0) / dt_s[:, None]
    vel = np.vstack([vel, vel[-1:]])
    tr = Track(
        uav=uav,
        t=t,
        xyz=xyz,
        agl=xyz[:, 2] - terrain.height_at(xyz[:, 0], xyz[:, 1]),
        rel_speed=np.ones(len(t)),
        speed_mps=np.linalg.norm(vel, axis=1),
        vz_mps=vel[:, 2],
    )
    return tr, np.array(sortie), np.array(phase)


def sortie_plan_args(tr, sortie, phase, k, *, launch, landing=None, rtl=False):
    """What the sortie work passes for sortie k: the thinned airborne (transit, survey, return)
    vertices, the launch site, the top of the climb and the landing site."""
    air = np.flatnonzero((sortie == k) & np.isin(phase, ["transit", "survey", "return"]))
    assert np.all(np.diff(air) == 1)
    thin = flightplans.thin_waypoints(tr.xyz[air], tolerance_m=5.0, max_points=200)
    idx = air[thin.indices]
    top = np.flatnonzero((sortie == k) & (phase == "takeoff"))[-1]
    kw = {"indices": idx, "home": launch, "takeoff": tuple(tr.xyz[top]), "rtl": rtl}
    if not rtl or landing is not None:
        kw["landing"] = launch if landing is None else landing
    return kw


@pytest.fixture(scope="module")
def terrain():
    return make_terrain(make_grid())


@pytest.fixture(scope="module")
def launch(terrain):
    g = terrain.grid
    return (g.x0 + 3.5 * g.cell, g.y0 + 3.5 * g.cell)


@pytest.fixture(scope="module")
def landing_elsewhere(terrain):
    g = terrain.grid
    return (g.x0 + (g.nx - 3.5) * g.cell, g.y0 + 4.5 * g.cell)


def lat_lon(x, y):
    lon, lat = ref_lonlat(np.atleast_1d(x), np.atleast_1d(y))
    return lat, lon


# ---------------------------------------------------------------------------------------------
# independent checkers


def as_mission_item_int(w):
    """Pack a loaded item as the MISSION_ITEM_INT an upload sends (lat/lon in degE7), decode it
    back; returns (lat, lon, alt) as the autopilot receives them."""
    mav = mavlink2.MAVLink(None)
    x, y = round(w.x * 1e7), round(w.y * 1e7)
    msg = mavlink2.MAVLink_mission_item_int_message(
        1,
        1,
        w.seq,
        w.frame,
        w.command,
        w.current,
        w.autocontinue,
        w.param1,
        w.param2,
        w.param3,
        w.param4,
        x,
        y,
        w.z,
        0,
    )
    got = mav.decode(bytearray(msg.pack(mav)))
    assert (got.seq, got.command, got.frame, got.x, got.y) == (w.seq, w.command, w.frame, x, y)
    return got.x / 1e7, got.y / 1e7, got.z


def qgc_item_problems(item) -> list[str]:
    """What QGroundControl's ``MissionItem::load`` (v2 JSON) would refuse in a SimpleItem."""
    bad = []
    for key, kind in (
        ("type", str),
        ("frame", int),
        ("command", int),
        ("params", list),
        ("autoContinue", bool),
    ):
        if not isinstance(item.get(key), kind) or (kind is int and isinstance(item[key], bool)):
            bad.append(f"{key} missing or not {kind.__name__}")
    if item.get("type") != "SimpleItem":
        bad.append("type must be SimpleItem")
    p = item.get("params", [])
    if len(p) != 7:
        bad.append("params must hold 7 values")
    if any(v is not None and not isinstance(v, (int, float)) for v in p[:4]):
        bad.append("params 1-4 must be numbers or null")
    if any(not isinstance(v, (int, float)) for v in p[4:]):
        bad.append("params 5-7 must be numbers")
    alt_keys = {"AltitudeMode", "Altitude", "AMSLAltAboveTerrain"} & set(item)
    if alt_keys and len(alt_keys) != 3:
        bad.append("AltitudeMode, Altitude and AMSLAltAboveTerrain go together")
    return bad


def check_plan_document(doc, *, vehicle_type):
    """Top level and mission keys of a QGC plan (Plan File Format, MissionController v2)."""
    assert doc["fileType"] == "Plan" and doc["version"] == 1
    assert doc["groundStation"] == "fm2plan"
    assert doc["geoFence"]["version"] == 2 and doc["rallyPoints"]["version"] == 2
    m = doc["mission"]
    assert m["version"] == 2
    for k in (
        "cruiseSpeed",
        "hoverSpeed",
        "firmwareType",
        "vehicleType",
        "items",
        "plannedHomePosition",
        "globalPlanAltitudeMode",
    ):
        assert k in m, k
    assert m["firmwareType"] in MAV.enums["MAV_AUTOPILOT"]
    assert MAV.enums["MAV_AUTOPILOT"][m["firmwareType"]].name == "MAV_AUTOPILOT_PX4"
    assert m["vehicleType"] == vehicle_type and m["vehicleType"] in MAV.enums["MAV_TYPE"]
    assert len(m["plannedHomePosition"]) == 3
    assert m["items"], "QGC needs at least one item"
    for it in m["items"]:
        assert qgc_item_problems(it) == [], it
        assert it["command"] in MAV.enums["MAV_CMD"]
        assert it["frame"] in MAV.enums["MAV_FRAME"]
    assert [it["doJumpId"] for it in m["items"]] == list(range(1, len(m["items"]) + 1))
    assert all(it["autoContinue"] is True for it in m["items"])
    return m


# ---------------------------------------------------------------------------------------------
# sortie plans

CASES = [  # (ending, vehicle_type)
    ("land_at_launch", flightplans.MAV_TYPE_QUADROTOR),
    ("land_elsewhere", flightplans.MAV_TYPE_FIXED_WING),
    ("rtl", flightplans.MAV_TYPE_QUADROTOR),
]


@pytest.fixture(scope="module", params=CASES, ids=[c[0] for c in CASES])
def case(request, terrain, launch, landing_elsewhere):
    ending, vtype = request.param
    land = landing_elsewhere if ending == "land_elsewhere" else None
    tr, sortie, phase = sortie_track(terrain, launch=launch, landing=land)
    return ending, vtype, tr, sortie, phase, land


@pytest.mark.parametrize("k", [1, 2])
def test_sortie_waypoints_load_in_pymavlink(tmp_path, terrain, launch, case, k):
    ending, vtype, tr, sortie, phase, land = case
    kw = sortie_plan_args(tr, sortie, phase, k, launch=launch, landing=land, rtl=ending == "rtl")
    f = atomic.write_text(
        tmp_path / f"leader-sortie{k}.waypoints", flightplans.qgc_wpl(tr, terrain, vehicle_type=vtype, **kw)
    )
    loader = mavwp.MAVWPLoader()
    n = loader.load(str(f))
    idx = kw["indices"]
    assert n == loader.count() == 1 + 1 + len(idx) + 1
    wps = [loader.wp(i) for i in range(n)]
    assert [w.seq for w in wps] == list(range(n))
    assert [w.current for w in wps] == [1] + [0] * (n - 1)
    assert all(w.autocontinue == 1 for w in wps)
    names = [MAV.enums["MAV_CMD"][w.command].name for w in wps]
    end = CMD["rtl"] if ending == "rtl" else CMD["land"]
    assert names == [CMD["waypoint"], CMD["takeoff"]] + [CMD["waypoint"]] * len(idx) + [end]

    # home row: the launch site on the ground
    hlat, hlon = lat_lon(*launch)
    home = wps[0]
    assert home.frame == MAV.MAV_FRAME_GLOBAL
    assert abs(home.x - hlat[0]) <= LAT_TOL and abs(home.y - hlon[0]) <= LAT_TOL
    assert abs(home.z - float(terrain.height_at(*launch))) <= ALT_TOL
    # take-off: at the top of the climb, absolute, pitch by vehicle type
    to = wps[1]
    tx, ty, tz = kw["takeoff"]
    tlat, tlon = lat_lon(tx, ty)
    assert to.frame == MAV.MAV_FRAME_GLOBAL
    assert abs(to.x - tlat[0]) <= LAT_TOL and abs(to.y - tlon[0]) <= LAT_TOL
    assert abs(to.z - tz) <= ALT_TOL
    assert to.param1 == (15.0 if vtype == flightplans.MAV_TYPE_FIXED_WING else 0.0)
    # waypoints: the planned vertices
    lat, lon = lat_lon(tr.xyz[idx, 0], tr.xyz[idx, 1])
    for j, w in enumerate(wps[2:-1]):
        assert w.frame == MAV.MAV_FRAME_GLOBAL
        assert abs(w.x - lat[j]) <= LAT_TOL and abs(w.y - lon[j]) <= LAT_TOL
        assert abs(w.z - tr.xyz[idx[j], 2]) <= ALT_TOL
    # the end
    last = wps[-1]
    if ending == "rtl":
        assert last.frame == MAV.MAV_FRAME_MISSION
        assert (last.param1, last.param2, last.param3, last.param4, last.x, last.y, last.z) == (0,) * 7
        assert not loader.is_location_wp(last)
    else:
        site = land or launch
        llat, llon = lat_lon(*site)
        assert last.frame == MAV.MAV_FRAME_GLOBAL
        assert abs(last.x - llat[0]) <= LAT_TOL and abs(last.y - llon[0]) <= LAT_TOL
        assert abs(last.z - float(terrain.height_at(*site))) <= ALT_TOL  # ground level
        assert last.param1 == 0 and last.param2 == 0
    # what an upload sends (MISSION_ITEM_INT, degE7) is what was written
    for w in wps:
        x, y, z = as_mission_item_int(w)
        assert abs(x - w.x) <= LAT_TOL and abs(y - w.y) <= LAT_TOL and abs(z - w.z) <= 1e-3
    # pymavlink writes back the same mission
    f2 = tmp_path / "resaved.waypoints"
    loader.save(str(f2))
    again = mavwp.MAVWPLoader()
    assert again.load(str(f2)) == n
    assert [again.wp(i).command for i in range(n)] == [w.command for w in wps]


@pytest.mark.parametrize("k", [1, 2])
def test_sortie_plan_matches_mavlink_and_qgc(tmp_path, terrain, launch, case, k):
    ending, vtype, tr, sortie, phase, land = case
    kw = sortie_plan_args(tr, sortie, phase, k, launch=launch, landing=land, rtl=ending == "rtl")
    plan = flightplans.qgc_plan(tr, terrain, vehicle_type=vtype, name="t", sortie=k, **kw)
    f = atomic.write_text(tmp_path / f"leader-sortie{k}.plan", geojson.dumps(plan, indent=2))
    doc = json.loads(f.read_text(encoding="utf-8"))
    m = check_plan_document(doc, vehicle_type=vtype)
    items = m["items"]
    idx = kw["indices"]
    assert len(items) == 1 + len(idx) + 1
    names = [MAV.enums["MAV_CMD"][it["command"]].name for it in items]
    end = CMD["rtl"] if ending == "rtl" else CMD["land"]
    assert names == [CMD["takeoff"]] + [CMD["waypoint"]] * len(idx) + [end]

    hlat, hlon = lat_lon(*launch)
    home = m["plannedHomePosition"]
    assert abs(home[0] - hlat[0]) <= LAT_TOL and abs(home[1] - hlon[0]) <= LAT_TOL
    assert abs(home[2] - float(terrain.height_at(*launch))) <= ALT_TOL
    assert m["globalPlanAltitudeMode"] == flightplans.QGC_ALTITUDE_MODE_ABSOLUTE

    located = items if ending != "rtl" else items[:-1]
    for it in located:
        assert it["frame"] == MAV.MAV_FRAME_GLOBAL
        assert it["AltitudeMode"] == 2 and it["Altitude"] == it["params"][6]
        assert it["params"][3] is None  # yaw NaN: autopilot's heading mode
    to = items[0]["params"]
    tx, ty, tz = kw["takeoff"]
    tlat, tlon = lat_lon(tx, ty)
    assert to[0] == (15.0 if vtype == flightplans.MAV_TYPE_FIXED_WING else 0.0)
    assert to[1] == 0 and to[2] == 0
    assert abs(to[4] - tlat[0]) <= LAT_TOL and abs(to[5] - tlon[0]) <= LAT_TOL
    assert abs(to[6] - tz) <= ALT_TOL
    lat, lon = lat_lon(tr.xyz[idx, 0], tr.xyz[idx, 1])
    for j, it in enumerate(items[1:-1]):
        p = it["params"]
        assert p[:3] == [0, 0.0, 0]
        assert abs(p[4] - lat[j]) <= LAT_TOL and abs(p[5] - lon[j]) <= LAT_TOL
        assert abs(p[6] - tr.xyz[idx[j], 2]) <= ALT_TOL
    last = items[-1]
    if ending == "rtl":
        assert last["frame"] == MAV.MAV_FRAME_MISSION and last["params"] == [0] * 7
        assert "Altitude" not in last and "AltitudeMode" not in last
    else:
        site = land or launch
        llat, llon = lat_lon(*site)
        p = last["params"]
        assert p[:3] == [0, 0, 0]
        assert abs(p[4] - llat[0]) <= LAT_TOL and abs(p[5] - llon[0]) <= LAT_TOL
        assert abs(p[6] - float(terrain.height_at(*site))) <= ALT_TOL
    fm = doc["fm2plan"]
    assert fm["sortie"] == k and fm["source_indices"] == [int(i) for i in idx]
    assert fm["altitude_frame"] == "MAV_FRAME_GLOBAL"


def test_plan_and_waypoints_hold_the_same_items(terrain, launch, case):
    ending, vtype, tr, sortie, phase, land = case
    kw = sortie_plan_args(tr, sortie, phase, 1, launch=launch, landing=land, rtl=ending == "rtl")
    items = flightplans.qgc_plan(tr, terrain, vehicle_type=vtype, **kw)["mission"]["items"]
    rows = [
        r.split("\t") for r in flightplans.qgc_wpl(tr, terrain, vehicle_type=vtype, **kw).splitlines()[2:]
    ]
    assert len(rows) == len(items)
    for it, r in zip(items, rows):
        assert int(r[3]) == it["command"] and int(r[2]) == it["frame"]
        want = [0.0 if v is None else float(v) for v in it["params"]]
        assert np.allclose([float(v) for v in r[4:11]], want, atol=1e-9)


def _fly(xy, legs):
    """Arrival time at each waypoint ``xy`` (n, 2) from the first, every straight horizontal leg
    flown at the speed in force: ``legs`` (n,) the speed commanded before each waypoint (NaN:
    none), as an autopilot runs a DO_CHANGE_SPEED before navigating to the next waypoint."""
    out, v = [0.0], None
    for k in range(1, len(xy)):
        if np.isfinite(legs[k]):
            v = float(legs[k])
        out.append(out[-1] + float(np.hypot(*(xy[k] - xy[k - 1]))) / v)
    return np.array(out)


@pytest.mark.parametrize("seed", range(12))
def test_leg_speeds_reach_every_waypoint_within_the_tolerance(seed):
    """On random routes whose planned speeds drift slowly (where a rule on the speed's change
    alone, each leg's speed kept while within 5 % of the one in force, lets the arrivals drift by
    12-37 s on these routes) or jump between 1 and 20 m/s, every waypoint flown at the
    commanded speeds is reached within ARRIVAL_TOLERANCE_S of its planned time."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(50, 400))
    xy = np.cumsum(rng.normal(0.0, 60.0, (n, 2)), axis=0)
    d = np.hypot(*np.diff(xy, axis=0).T)
    if seed % 2:
        v = 7.0 + 4.0 * np.sin(np.linspace(0.0, rng.uniform(2.0, 12.0), n - 1) + rng.uniform(0.0, 6.0))
    else:
        v = rng.uniform(1.0, 20.0, n - 1)
    dt = d / v
    t = np.concatenate([[0.0], np.cumsum(dt)])
    legs = flightplans.leg_speeds(xy, t)
    assert np.isnan(legs[0]) and np.isfinite(legs[1:]).all()
    assert legs[1:].min() >= flightplans.MIN_COMMANDED_SPEED_MPS
    assert legs[1:].max() <= (d / dt).max() + 0.006  # never faster than the plan's fastest leg
    err = _fly(xy, legs) - t
    assert np.abs(err).max() <= flightplans.ARRIVAL_TOLERANCE_S + 0.05, np.abs(err).max()
    if seed % 2:  # a slow drift needs a command every few legs only
        assert np.sum(np.diff(legs[1:]) != 0) < 0.5 * (n - 1)


@pytest.mark.parametrize("seed", range(4))
def test_a_fixed_wings_leg_speeds_are_along_its_path_and_never_under_its_minimum(seed):
    """A fixed-wing's airspeed is along its path: with 3D points the legs are their 3D lengths
    (climbing legs reach their waypoints on time at those speeds), and no command is under
    ``slowest`` (its minimum speed) even where the plan's leg is slower."""
    rng = np.random.default_rng(50 + seed)
    n = 200
    p = np.cumsum(np.column_stack([rng.normal(0.0, 150.0, (n, 2)), rng.normal(0.0, 15.0, n)]), axis=0)
    d = np.linalg.norm(np.diff(p, axis=0), axis=1)
    v = rng.uniform(12.0, 22.0, n - 1)
    v[rng.random(n - 1) < 0.05] = 10.0  # a leg slower than the minimum
    t = np.concatenate([[0.0], np.cumsum(d / v)])
    legs = flightplans.leg_speeds(p, t, slowest=12.0)
    assert legs[1:].min() >= 12.0
    arrive = np.concatenate([[0.0], np.cumsum(d / legs[1:])])
    fine = np.cumsum(v < 12.0) == 0  # up to the first leg it cannot fly as slow
    assert np.abs(arrive - t)[np.r_[True, fine]].max() <= flightplans.ARRIVAL_TOLERANCE_S + 0.05


@pytest.mark.parametrize("seed", range(4))
def test_a_leg_planned_under_the_slowest_speed_is_waited_out_at_its_waypoint(tmp_path, terrain, seed):
    """A multirotor's leg planned slower than MIN_COMMANDED_SPEED_MPS (a follower waiting for the
    formation) is flown at that speed and its waypoint reached early: the time left is held
    there (``NAV_WAYPOINT`` param 1, read back with pymavlink), so every departure is within
    ARRIVAL_TOLERANCE_S of the plan; a hold is only where the plan's leg is that slow. Without
    holds the arrival after such a leg is early by up to its wait."""
    rng = np.random.default_rng(70 + seed)
    n = 150
    g = terrain.grid
    xy = np.column_stack(
        [
            g.x0 + g.cell * (0.3 * g.nx + np.cumsum(rng.uniform(-1.0, 1.0, n))),
            g.y0 + g.cell * (0.3 * g.ny + np.cumsum(rng.uniform(-1.0, 1.0, n))),
        ]
    )
    d = np.hypot(*np.diff(xy, axis=0).T)
    v = rng.uniform(2.0, 12.0, n - 1)
    slow = rng.random(n - 1) < 0.08
    v[slow] = 0.1
    t = np.concatenate([[0.0], np.cumsum(d / v)])
    speeds, holds = flightplans.leg_commands(xy, t)
    assert (holds >= 0).all() and holds[0] == 0
    assert (holds[1:][~slow] == 0).all()  # only after a leg the plan flies that slowly
    assert (holds > 0).any()
    depart = [0.0]
    for k in range(1, n):
        depart.append(depart[-1] + d[k - 1] / speeds[k] + holds[k])
    assert np.abs(np.array(depart) - t).max() <= flightplans.ARRIVAL_TOLERANCE_S + 0.1
    plain = flightplans.leg_speeds(xy, t)
    assert np.abs(_fly(xy, plain) - t).max() > 10.0
    # written and read back: each waypoint row's param 1 is its hold
    z = terrain.height_at(xy[:, 0], xy[:, 1]) + AGL
    tr = dataclasses.replace(make_track(terrain, n=n), t=t, xyz=np.column_stack([xy, z]))
    f = atomic.write_text(
        tmp_path / "hold.waypoints", flightplans.qgc_wpl(tr, terrain, speeds=speeds, holds=holds)
    )
    loader = mavwp.MAVWPLoader()
    m = loader.load(str(f))
    rows = [loader.wp(i) for i in range(1, m) if loader.wp(i).command == MAV.MAV_CMD_NAV_WAYPOINT]
    assert len(rows) == n
    assert np.allclose([w.param1 for w in rows], holds, atol=1e-6)


def test_timed_sortie_plans_load_in_pymavlink_and_reach_each_waypoint_on_time(
    tmp_path, terrain, launch, case
):
    """With ``speeds`` the .waypoints (pymavlink) and the .plan hold a DO_CHANGE_SPEED (pymavlink's
    MAV_CMD 178, frame MISSION, the speed type of the vehicle, throttle -1) before each waypoint
    where the speed changes, the waypoints as without, each packed as an upload sends it; flown
    at those speeds the waypoints are reached within ARRIVAL_TOLERANCE_S of the timeline."""
    ending, vtype, tr, sortie, phase, land = case
    kw = sortie_plan_args(tr, sortie, phase, 1, launch=launch, landing=land, rtl=ending == "rtl")
    idx = kw["indices"]
    legs = flightplans.leg_speeds(tr.xyz[idx, :2], tr.t[idx])
    f = atomic.write_text(
        tmp_path / "timed.waypoints", flightplans.qgc_wpl(tr, terrain, vehicle_type=vtype, speeds=legs, **kw)
    )
    loader = mavwp.MAVWPLoader()
    n = loader.load(str(f))
    wps = [loader.wp(i) for i in range(n)]
    speed_type = (
        MAV.SPEED_TYPE_AIRSPEED if vtype == flightplans.MAV_TYPE_FIXED_WING else MAV.SPEED_TYPE_GROUNDSPEED
    )
    changes = [w for w in wps if w.command == MAV.MAV_CMD_DO_CHANGE_SPEED]
    assert changes, "no speed commanded"
    for w in changes:
        assert w.frame == MAV.MAV_FRAME_MISSION and not loader.is_location_wp(w)
        assert (w.param1, w.param3) == (speed_type, -1) and w.param2 > 0
        as_mission_item_int(w)
    # the located rows are those of the plan without speeds
    plain = mavwp.MAVWPLoader()
    f0 = atomic.write_text(
        tmp_path / "plain.waypoints", flightplans.qgc_wpl(tr, terrain, vehicle_type=vtype, **kw)
    )
    m = plain.load(str(f0))
    assert [(w.command, w.x, w.y, w.z) for w in wps if w.command != MAV.MAV_CMD_DO_CHANGE_SPEED] == [
        (w.command, w.x, w.y, w.z) for w in (plain.wp(i) for i in range(m))
    ]
    # fly the waypoint rows (after the take-off) at the speed in force before each
    commanded, speed = [], np.nan
    for w in wps[2:]:
        if w.command == MAV.MAV_CMD_DO_CHANGE_SPEED:
            speed = w.param2
        elif w.command == MAV.MAV_CMD_NAV_WAYPOINT:
            commanded.append(speed)
            speed = np.nan
    assert len(commanded) == len(idx)
    err = _fly(tr.xyz[idx, :2], np.array(commanded)) - (tr.t[idx] - tr.t[idx[0]])
    assert np.abs(err).max() <= flightplans.ARRIVAL_TOLERANCE_S + 0.05, np.abs(err).max()
    # the .plan: the same items, as QGC loads them
    doc = flightplans.qgc_plan(tr, terrain, vehicle_type=vtype, speeds=legs, **kw)
    items = check_plan_document(doc, vehicle_type=vtype)["items"]
    assert [it["command"] for it in items] == [w.command for w in wps[1:]]
    for it in items:
        if it["command"] == MAV.MAV_CMD_DO_CHANGE_SPEED:
            assert it["frame"] == MAV.MAV_FRAME_MISSION and "Altitude" not in it


def test_sortie_gpx_reads_in_gpxpy(tmp_path, terrain, launch):
    lead, s1, ph1 = sortie_track(terrain, "leader", launch=launch)
    g = terrain.grid
    beside = (launch[0] + 2 * g.cell, launch[1])
    fol, s2, ph2 = sortie_track(terrain, "follower-1", launch=beside, dy=40.0)
    labels = [np.where(ph1 == "ground", 0, s1), np.where(ph2 == "ground", 0, s2)]
    text = flightplans.gpx([lead, fol], terrain, name="t", epoch=EPOCH, sorties=labels)
    f = atomic.write_text(tmp_path / "mission.gpx", text)
    with open(f, encoding="utf-8") as fh:
        doc = gpxpy.parse(fh)
    assert doc.version == "1.1" and doc.name == "t"
    assert [t.name for t in doc.tracks] == [
        "leader sortie 1",
        "leader sortie 2",
        "follower-1 sortie 1",
        "follower-1 sortie 2",
    ]
    t0 = dt.datetime(2024, 5, 1, 10, tzinfo=dt.UTC)
    for trk in doc.tracks:
        uav, _, k = trk.name.split(" ")
        tr, lab = (lead, labels[0]) if uav == "leader" else (fol, labels[1])
        sel = np.flatnonzero(lab == int(k))
        assert len(trk.segments) == 1
        pts = trk.segments[0].points
        assert len(pts) == len(sel)
        lat, lon = lat_lon(tr.xyz[sel, 0], tr.xyz[sel, 1])
        assert np.max(np.abs([p.latitude for p in pts] - lat)) <= LAT_TOL
        assert np.max(np.abs([p.longitude for p in pts] - lon)) <= LAT_TOL
        assert np.max(np.abs([p.elevation for p in pts] - tr.xyz[sel, 2])) <= ALT_TOL
        secs = np.array([(p.time - t0).total_seconds() for p in pts])
        assert np.all(np.diff(secs) > 0), "times must increase strictly"
        assert np.allclose(secs, tr.t[sel], atol=1e-3)
    # sortie 2 starts after sortie 1 ends (the battery swap in between)
    for a, b in ((0, 1), (2, 3)):
        assert doc.tracks[b].get_time_bounds().start_time > doc.tracks[a].get_time_bounds().end_time
    # without an epoch: no <time>, never the wall clock
    doc = gpxpy.parse(flightplans.gpx([lead], terrain, name="t", sorties=labels[:1]))
    assert all(p.time is None for p in doc.tracks[0].segments[0].points)


# ---------------------------------------------------------------------------------------------
# today's single-flight outputs parse the same way


@pytest.fixture(scope="module")
def legacy(terrain):
    tr = make_track(terrain, "leader", seed=1)
    idx = flightplans.thin_waypoints(tr.xyz, tolerance_m=10.0, max_points=100).indices
    return tr, idx


def test_legacy_waypoints_load_in_pymavlink(tmp_path, terrain, legacy):
    tr, idx = legacy
    text = flightplans.qgc_wpl(tr, terrain, indices=idx)
    assert text == flightplans.qgc_wpl(tr, terrain, indices=idx, takeoff=None, landing=None, rtl=False)
    f = atomic.write_text(tmp_path / "leader.waypoints", text)
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(f)) == len(idx) + 1
    wps = [loader.wp(i) for i in range(loader.count())]
    assert {MAV.enums["MAV_CMD"][w.command].name for w in wps} == {CMD["waypoint"]}
    assert [w.current for w in wps] == [1] + [0] * len(idx)
    lat, lon = lat_lon(tr.xyz[idx, 0], tr.xyz[idx, 1])
    assert abs(wps[0].x - lat[0]) <= LAT_TOL and abs(wps[0].y - lon[0]) <= LAT_TOL
    assert abs(wps[0].z - float(terrain.height_at(*tr.xyz[idx[0], :2]))) <= ALT_TOL
    for j, w in enumerate(wps[1:]):
        assert abs(w.x - lat[j]) <= LAT_TOL and abs(w.y - lon[j]) <= LAT_TOL
        assert abs(w.z - tr.xyz[idx[j], 2]) <= ALT_TOL
        as_mission_item_int(w)


def test_legacy_plan_and_gpx(tmp_path, terrain, legacy):
    tr, idx = legacy
    plan = flightplans.qgc_plan(tr, terrain, indices=idx)
    assert plan == flightplans.qgc_plan(
        tr, terrain, indices=idx, takeoff=None, landing=None, rtl=False, sortie=None
    )
    m = check_plan_document(json.loads(geojson.dumps(plan)), vehicle_type=2)
    assert {it["command"] for it in m["items"]} == {MAV.MAV_CMD_NAV_WAYPOINT}
    assert "sortie" not in plan["fm2plan"]
    text = flightplans.gpx([tr], terrain, name="t", epoch=EPOCH)
    assert text == flightplans.gpx([tr], terrain, name="t", epoch=EPOCH, sorties=None)
    doc = gpxpy.parse(text)
    assert [t.name for t in doc.tracks] == ["leader"]
    pts = doc.tracks[0].segments[0].points
    assert len(pts) == len(tr.t)
    assert all(b.time > a.time for a, b in itertools.pairwise(pts))
    # all samples labelled sortie 1: the same points, the track renamed
    one = gpxpy.parse(
        flightplans.gpx([tr], terrain, name="t", epoch=EPOCH, sorties=[np.ones(len(tr.t), int)])
    )
    assert one.tracks[0].name == "leader sortie 1"
    assert [(p.latitude, p.longitude, p.elevation, p.time) for p in one.tracks[0].segments[0].points] == [
        (p.latitude, p.longitude, p.elevation, p.time) for p in pts
    ]


def test_golden_outputs_parse_as_real_clients_do(tmp_path):
    loader = mavwp.MAVWPLoader()
    n = loader.load(str(GOLDEN / "leader.waypoints"))
    assert n > 2 and loader.wp(0).current == 1
    assert {loader.wp(i).command for i in range(n)} == {MAV.MAV_CMD_NAV_WAYPOINT}
    doc = json.loads((GOLDEN / "follower-2.plan").read_text(encoding="utf-8"))
    m = check_plan_document(doc, vehicle_type=doc["mission"]["vehicleType"])
    assert {it["command"] for it in m["items"]} == {MAV.MAV_CMD_NAV_WAYPOINT}


# ---------------------------------------------------------------------------------------------
# refused arguments


def test_bad_sortie_arguments_are_refused(terrain, launch, landing_elsewhere):
    tr, sortie, phase = sortie_track(terrain, launch=launch)
    kw = sortie_plan_args(tr, sortie, phase, 1, launch=launch)
    with pytest.raises(ValueError, match="takeoff must be"):
        flightplans.qgc_plan(tr, terrain, **{**kw, "takeoff": launch})
    with pytest.raises(ValueError, match="rtl returns to the launch site"):
        flightplans.qgc_wpl(tr, terrain, indices=kw["indices"], rtl=True)
    with pytest.raises(ValueError, match="from home"):
        flightplans.qgc_plan(tr, terrain, **{**kw, "rtl": True, "landing": landing_elsewhere})
    # rtl with a landing at the launch site is fine, and the same as without it
    a = flightplans.qgc_plan(tr, terrain, **{**kw, "rtl": True})
    b = flightplans.qgc_plan(tr, terrain, **{**kw, "rtl": True, "landing": None})
    assert a == b and a["mission"]["items"][-1]["command"] == MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH
    with pytest.raises(ValueError, match="landing must be"):
        flightplans.qgc_plan(tr, terrain, **{**kw, "landing": (1.0,)})
    with pytest.raises(ValueError, match="label arrays for"):
        flightplans.gpx([tr], terrain, name="t", sorties=[sortie, sortie])
    with pytest.raises(ValueError, match="labels for"):
        flightplans.gpx([tr], terrain, name="t", sorties=[sortie[:-1]])
    split = np.where(sortie == 2, 1, sortie)  # "sortie 1" before and after a ground stop
    with pytest.raises(ValueError, match="not one contiguous run"):
        flightplans.gpx([tr], terrain, name="t", sorties=[split])
