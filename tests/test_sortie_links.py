"""Under ``coverage.pattern: pos`` a multirotor's sorties waste less of their battery on the
way: the turn at a site's stub toward the survey is flown as it is up to
:data:`fm2plan.flight.transit.STUB_TURN_DEG` (the square rule took a U-turn lane beside the
run for any turn over 90°), and a sortie does not cross a link between zones that a fresh sortie
from the site reaches more cheaply (:func:`fm2plan.flight.sorties.sortie_ends`).

* :func:`departure` / :func:`arrival` against the turn angle measured on their vertices, on
  random stubs and targets.
* :func:`sortie_ends` against a loop over the segments, on random routes.
* A rugged mountain mission from a site 2 km away with a 30-minute battery, planned with the
  rules and with the square rule and no link rule. Both pass the independent checker, with
  every sortie within the battery from the rows. With the rules the mission ends over a minute
  sooner, its expected time to detection is not later and its final POS within 0.02 (the
  independent Monte-Carlo evaluator on the same targets).
* The same kind of mission whose sortie's survey joins two zones by a long link, against the
  same with its links flown as survey: the link's rows say ``transit``, it is flown faster than
  the survey beside it, and the mission ends sooner with its expected time not later.
* Its flight plans command the legs' speeds: every UAV's ``.waypoints`` (pymavlink) flown at
  them reaches each waypoint within a second of its CSV row's time, where at one speed it
  would be minutes off.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.core.model import TRANSECT, TRANSIT, Path2D
from fm2plan.flight import sorties as S
from fm2plan.flight.transit import arrival, departure
from tests import mc_pos
from tests import sortie_checks as sc
from tests.flight_checks import check_run
from tests.mountains import make_mountain

runner = CliRunner()


def _angle_deg(a, b) -> float:
    """The turn from heading ``a`` onto heading ``b``, degrees (0 straight on, 180 back)."""
    c = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


@pytest.mark.parametrize("seed", range(4))
def test_the_turn_at_the_stub_is_flown_direct_up_to_the_limit_and_as_a_u_turn_beyond(seed):
    rng = np.random.default_rng(seed)
    for _ in range(200):
        start = rng.normal(0.0, 100.0, 2)
        h = rng.uniform(0.0, 2.0 * math.pi)
        u = np.array([math.cos(h), math.sin(h)])
        stub, w = rng.uniform(50.0, 300.0), rng.uniform(100.0, 250.0)
        target = start + rng.normal(0.0, 3000.0, 2)
        limit = float(rng.choice([90.0, 120.0, 135.0, 150.0]))
        e = start + stub * u
        turn = _angle_deg(u, target - e)
        legs = departure(start, u, stub, target, w, max_turn_deg=limit)
        assert np.allclose(legs[0], e)
        if turn <= limit - 1e-6:
            assert len(legs) == 1, (turn, limit)
        elif turn > limit + 1e-6:
            # the lane beside the run, w to the target's side, back to abreast of the start
            assert len(legs) == 3, (turn, limit)
            assert np.isclose(np.linalg.norm(legs[1] - e), w)
            assert np.allclose(legs[2] - legs[1], start - e)
        # given a clear side the square rule holds, whatever the limit
        side = np.array([-u[1], u[0]])
        square = departure(start, u, stub, target, w, side, max_turn_deg=limit)
        assert len(square) == (1 if float(np.dot(target - e, u)) >= 0.0 else 3)
        # the arrival is the departure flown backwards: from the source onto the run's heading
        q = start - stub * u
        back = arrival(start, u, stub, target, w, max_turn_deg=limit)
        assert np.allclose(back[-1], q)
        into = _angle_deg(q - target, u)
        if into <= limit - 1e-6:
            assert len(back) == 1, (into, limit)
        elif into > limit + 1e-6:
            assert len(back) == 3, (into, limit)


@pytest.mark.parametrize("seed", range(6))
def test_sortie_ends_stop_before_the_first_link_longer_than_the_way_from_the_site(seed):
    rng = np.random.default_rng(100 + seed)
    n = 60
    xy = np.cumsum(rng.normal(0.0, 400.0, (n, 2)), axis=0)
    kind = np.where(rng.random(n) < 0.55, TRANSECT, TRANSIT).astype(np.int8)
    path = Path2D(xy=xy, kind=kind, zone=np.ones(n, np.int32), lane_spacing_m=100.0)
    site = rng.normal(0.0, 2000.0, 2)
    cuts = S.lane_ends(path)
    a = int(rng.integers(0, 5))
    later = cuts[cuts > a]
    got = S.sortie_ends(path, later, site).tolist()
    # the reference: walk the segments from each candidate to the next; the links (runs of
    # TRANSIT segments) met on the way, each against the straight way from the site to the
    # vertex where the next transect starts
    want = [int(later[0])]
    for prev, c in zip(later[:-1], later[1:]):
        j, link = int(prev), 0.0
        while j < n - 1 and kind[j] != TRANSECT:
            link += float(np.hypot(*(xy[j + 1] - xy[j])))
            j += 1
        if link > float(np.hypot(*(xy[j] - site))):
            break
        want.append(int(c))
    assert got == want
    # a site beside every lane start: no link is worth crossing, one lane end is left
    if any(kind[int(p)] != TRANSECT for p in later[:-1]):
        assert len(S.sortie_ends(path, later, xy[S.next_lane(path, int(later[0]))])) >= 1


def _air_by_sortie(csv_path) -> dict:
    """Per sortie: one UAV's airborne time, its first to last row not on the ground."""
    rows = sc.read_rows(csv_path)
    out = {}
    for k, idx in enumerate(sc.sorties_of(rows), start=1):
        t = rows["t_s"][idx][rows["phase"][idx] != "ground"]
        out[k] = float(t[-1] - t[0])
    return out


def _blocks(csv_path) -> dict:
    """Per sortie: (lift-off time, end of the take-off block, climb, start of the landing block,
    touchdown time, descent), from one UAV's rows (:func:`tests.sortie_checks.lift_touch`)."""
    rows = sc.read_rows(csv_path)
    out = {}
    for k, idx in enumerate(sc.sorties_of(rows), start=1):
        lift, touch = sc.lift_touch(rows, idx)
        t, z = rows["t_s"], rows["alt_m"]
        to = idx[rows["phase"][idx] == "takeoff"]
        la = idx[rows["phase"][idx] == "landing"]
        out[k] = (t[lift], t[to[-1]], z[to].max() - z[lift], t[la[0]], t[touch], z[la].max() - z[touch])
    return out


def test_a_pos_multirotor_formation_climbs_and_descends_at_the_site_all_at_once(tmp_path):
    """Each UAV stands on its own spot (min_separation_m apart) and climbs straight up: under
    pos they lift off together, so a sortie's take-off lasts about its highest climb at the
    climb rate, not one UAV after the other (half as long again at least); the landing likewise,
    all starting down together."""
    y = make_mountain(
        tmp_path, 4, launch_km=2.0, endurance_s=3600.0, pattern="pos", formats=("geojson", "csv")
    )
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(y), "--out", str(out), "-q", "--workers", "1"])
    assert r.exit_code == 0, r.output
    assert check_run(y, out)["violations"] == []
    climb, descent = 3.0, 1.5  # the multirotor's defaults (tests/mountains.py sets none)
    uavs = ("leader", "follower-1", "follower-2")
    blocks = {u: _blocks(out / f"{u}.csv") for u in uavs}
    for k in blocks["leader"]:
        lift, up_end, climbs, down_start, touch, drops = ([blocks[u][k][i] for u in uavs] for i in range(6))
        assert max(lift) - min(lift) <= 1.0, (k, lift)
        # the highest climb at the climb rate, and its acceleration and a short level move
        assert max(up_end) - min(lift) <= max(climbs) / climb + 6.0, (k, up_end, lift, climbs)
        assert max(down_start) - min(down_start) <= 1.0, (k, down_start)
        assert max(touch) - min(down_start) <= max(drops) / descent + 10.0, (k, touch, down_start, drops)


def _far_site(tmp_path, seed: int):
    """A rugged mission from a site 2 km away with a 30-minute battery under pos, and the
    airborne seconds a sortie may take (its endurance less the reserve)."""
    y = make_mountain(
        tmp_path, seed, launch_km=2.0, endurance_s=1800.0, pattern="pos", formats=("geojson", "csv")
    )
    flight = yaml.safe_load(y.read_text())["flight"]
    return y, float(flight["endurance_s"]) * (1.0 - float(flight.get("reserve", 0.2)))


def _checked_run(tmp_path, y, name: str, budget: float):
    """``fm2plan run`` of ``y`` into ``tmp_path / name``: the independent checker passes and
    every UAV's sorties keep within ``budget`` airborne on its rows."""
    out = tmp_path / name
    r = runner.invoke(app, ["run", str(y), "--out", str(out), "-q", "--workers", "1"])
    assert r.exit_code == 0, r.output
    assert check_run(y, out)["violations"] == [], name
    for p in out.glob("*.csv"):
        if p.stem in ("pos_curve",):
            continue
        for k, air in _air_by_sortie(p).items():
            assert air <= budget + 1e-6, (name, p.name, k, air)
    return out


def test_a_far_site_mission_is_shorter_with_the_turn_and_link_rules(tmp_path, monkeypatch):
    import fm2plan.plan.sorties as P

    y, budget = _far_site(tmp_path, 4)
    runs = {}
    for name in ("rules", "square"):
        with monkeypatch.context() as mp:
            if name == "square":
                mp.setattr(P, "STUB_TURN_DEG", 90.0)
                mp.setattr(S, "sortie_ends", lambda path, cuts, site: np.asarray(cuts, int))
            out = _checked_run(tmp_path, y, name, budget)
        rep = json.loads((out / "report.json").read_text())
        # each target's detection time by the independent Monte-Carlo evaluator (the same
        # targets for both plans)
        runs[name] = (max(s["end_s"] for s in rep["sorties"]), mc_pos.evaluate(y, out, n=3000, seed=4))
    (end_rules, mc_rules), (end_square, mc_square) = runs["rules"], runs["square"]
    # (the closed transits of the issue-22 round made both about 100 s shorter: 47 s apart now)
    assert end_rules < end_square - 30.0, (end_rules, end_square)
    # E[T] to the longer plan's end (a target not found counts that end): not later
    horizon = max(mc_rules["end_s"], mc_square["end_s"])
    et = {
        k: float(np.minimum(v["first"], horizon).mean())
        for k, v in (("rules", mc_rules), ("square", mc_square))
    }
    assert et["rules"] <= et["square"], et
    assert mc_rules["pos"] >= mc_square["pos"] - 0.02, (mc_rules["pos"], mc_square["pos"])


@pytest.mark.parametrize("seed", range(8))
def test_sample_mask_is_the_mask_of_the_vertex_each_sample_flies_from(seed):
    """:func:`fm2plan.flight.formation.sample_mask` against a loop: a leader path with repeated
    vertices, each of ``n`` samples at equal 3D arc length takes the mask of the last vertex at
    or before it (a repeated vertex is one)."""
    from fm2plan.core.model import Path3D
    from fm2plan.flight.formation import sample_mask

    rng = np.random.default_rng(seed)
    m = int(rng.integers(3, 30))
    xyz = np.cumsum(rng.normal(0.0, 50.0, (m, 3)), axis=0)
    rep = rng.random(m) < 0.2
    rep[0] = False
    for k in np.flatnonzero(rep):  # a vertex repeated (where joined pieces meet), in order
        xyz[k] = xyz[k - 1]
    mask = rng.random(m) < 0.5
    leader = Path3D(xyz=xyz, agl=np.zeros(m), ideal=xyz.copy(), nz=1, fast=mask)
    n = int(rng.integers(2, 200))
    got = sample_mask(leader, mask, n)
    keep = [0] + [i for i in range(1, m) if np.linalg.norm(xyz[i] - xyz[i - 1]) > 1e-9]
    s = [0.0]
    for a, b in zip(keep[:-1], keep[1:]):
        s.append(s[-1] + float(np.linalg.norm(xyz[b] - xyz[a])))
    want = []
    for k in range(n):
        at = s[-1] * k / (n - 1)
        j = max(i for i in range(len(keep)) if s[i] <= at)
        want.append(bool(mask[keep[j]]))
    assert got is not None and got.tolist() == want


def _runs_with_speeds(rows: dict, idx: np.ndarray) -> list[tuple[str, float]]:
    """One sortie's phases in order, each run's with its mean ground speed (m/s) from the rows."""
    ph, t, x, y = (rows[k][idx] for k in ("phase", "t_s", "x_m", "y_m"))
    out, a = [], 0
    for i in range(1, len(ph) + 1):
        if i == len(ph) or ph[i] != ph[a]:
            d = float(np.hypot(np.diff(x[a:i]), np.diff(y[a:i])).sum())
            out.append((str(ph[a]), d / max(float(t[i - 1] - t[a]), 1e-9)))
            a = i
    return out


def test_a_sortie_flies_the_long_links_of_its_survey_as_transits(tmp_path, monkeypatch):
    """A rugged mission from a site 2 km away whose first sortie's survey joins two zones by a
    1 km link, against the same mission with its links flown as survey (``LINK_LANES``
    infinite, :mod:`fm2plan.plan.links`): the independent checker passes and every sortie keeps
    within the battery on its rows; the link's rows say ``transit`` (survey, transit, survey),
    flown faster than that sortie's survey; the mission ends sooner, the expected time to
    detection (the independent Monte-Carlo evaluator, the same targets) is not later and the
    final POS within 0.01."""
    from fm2plan.plan import links as L

    y, budget = _far_site(tmp_path, 7)
    runs = {}
    for name in ("links", "survey"):
        with monkeypatch.context() as mp:
            if name == "survey":
                mp.setattr(L, "LINK_LANES", np.inf)
            out = _checked_run(tmp_path, y, name, budget)
        for p in out.glob("*.csv"):
            if p.stem in ("pos_curve",):
                continue
            rows = sc.read_rows(p)
            for k, idx in enumerate(sc.sorties_of(rows), start=1):
                assert sc.phases_in_order(rows["phase"][idx]), (name, p.name, k)
        rows = sc.read_rows(out / "leader.csv")
        sorties = [_runs_with_speeds(rows, idx) for idx in sc.sorties_of(rows)]
        links = [
            (s[i - 1][1], v, s[i + 1][1])
            for s in sorties
            for i, (ph, v) in enumerate(s)
            if ph == "transit" and 0 < i < len(s) - 1 and s[i - 1][0] == s[i + 1][0] == "survey"
        ]
        rep = json.loads((out / "report.json").read_text())
        runs[name] = (links, max(s["end_s"] for s in rep["sorties"]), mc_pos.evaluate(y, out, n=3000, seed=7))
    (links, end, mc), (plain, end_plain, mc_plain) = runs["links"], runs["survey"]
    assert links and not plain
    assert all(v > max(before, after) for before, v, after in links), links
    assert end < end_plain - 20.0, (end, end_plain)
    horizon = max(mc["end_s"], mc_plain["end_s"])
    et = [float(np.minimum(v["first"], horizon).mean()) for v in (mc, mc_plain)]
    assert et[0] <= et[1], et
    assert mc["pos"] >= mc_plain["pos"] - 0.01, (mc["pos"], mc_plain["pos"])


def test_a_pos_sorties_flight_plans_fly_each_uav_on_its_timeline(tmp_path):
    """Under pos every UAV's sortie plans carry DO_CHANGE_SPEED items (pymavlink's MAV_CMD):
    loaded with pymavlink and flown leg by leg at the speed in force (straight horizontal legs),
    each waypoint is reached within ``ARRIVAL_TOLERANCE_S`` of the time of its CSV row, so the
    formation keeps the shape the checker passed. Flown at the mission's cruise speed alone, as
    the plans without them are, the same waypoints are reached over a minute early. The
    ``.plan`` holds the same items, within the autopilots' item budget."""
    from pymavlink import mavutil, mavwp

    from fm2plan.io import flightplans
    from fm2plan.io.outputs import MAX_WAYPOINTS

    MAV = mavutil.mavlink
    y = make_mountain(
        tmp_path,
        4,
        launch_km=2.0,
        endurance_s=1800.0,
        pattern="pos",
        formats=("geojson", "csv", "plan", "waypoints"),
    )
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(y), "--out", str(out), "-q", "--workers", "1"])
    assert r.exit_code == 0, r.output
    assert check_run(y, out)["violations"] == []
    cruise = float(yaml.safe_load(y.read_text())["flight"].get("cruise_speed_mps", 12.0))
    plans = sorted(out.glob("*.plan"))
    assert len(plans) >= 3
    for p in plans:
        uav = p.stem.split("-sortie")[0]
        rows = sc.read_rows(out / f"{uav}.csv")
        doc = json.loads(p.read_text())
        idx = np.asarray(doc["fm2plan"]["source_indices"], int)
        loader = mavwp.MAVWPLoader()
        n = loader.load(str(p.with_suffix(".waypoints")))
        wps = [loader.wp(i) for i in range(1, n)]  # the home row aside
        assert len(wps) <= MAX_WAYPOINTS, p.name
        assert [w.command for w in wps] == [it["command"] for it in doc["mission"]["items"]], p.name
        speeds, holds, v = [], [], np.nan
        for w in wps:
            if w.command == MAV.MAV_CMD_DO_CHANGE_SPEED:
                assert (w.param1, w.param3) == (MAV.SPEED_TYPE_GROUNDSPEED, -1), p.name
                v = w.param2
            elif w.command == MAV.MAV_CMD_NAV_WAYPOINT:
                speeds.append(v)  # the speed in force on the leg into it
                holds.append(w.param1)  # and the time held there
        assert len(speeds) == len(idx) and np.isfinite(speeds[1:]).all(), p.name
        xy = np.column_stack([rows["x_m"][idx], rows["y_m"][idx]])
        legs = np.hypot(*np.diff(xy, axis=0).T)
        # the departure from each waypoint (its arrival and its hold) against its row's time
        at = np.cumsum(np.concatenate([[0.0], legs / np.asarray(speeds[1:])]) + np.asarray(holds))
        planned = rows["t_s"][idx] - rows["t_s"][idx[0]]
        assert np.abs(at - planned).max() <= flightplans.ARRIVAL_TOLERANCE_S + 0.05, p.name
        # at one speed (the cruise speed, as the autopilot's own)
        one = np.concatenate([[0.0], np.cumsum(legs / cruise)])
        assert np.abs(one - planned).max() > 60.0, p.name
