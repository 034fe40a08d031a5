"""Transit at a transit level (issue 22): the ``transit`` keys, and the legs between a launch site
and the survey judged against the DEM read independently (rasterio and bilinear sampling in
:class:`tests.flight_checks.Surface`, not the planner's terrain).

The fast tests build real rugged missions (:func:`tests.mountains.make_mountain`, launch sites
5–7 km from the zones) and fly the straight leg from the site to the zones' centre as the
sorties do (:func:`fm2plan.flight.time_model.transit_leg`); the slow one runs ``fm2plan run`` and
checks the CSV rows.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.errors import MissionError
from fm2plan.mission import load_mission
from tests.flight_checks import Surface
from tests.mountains import make_mountain
from tests.sortie_checks import assert_transit_budget

runner = CliRunner()


def _leg(path: Path):
    """The mission, its terrain, envelope, transit level and the lifted straight leg from the
    launch site to the probability's first component (n, 3)."""
    from fm2plan.flight.time_model import lifted_xyz
    from fm2plan.flight.transit import TransitLevel
    from fm2plan.plan.team import build_clearance, load_inputs

    m = load_mission(path)
    inputs = load_inputs(m)
    t = inputs.terrain
    clearance = build_clearance(m, inputs)
    level = TransitLevel.of(m, clearance, m.offsets, cell_m=t.grid.cell)
    x0, y0 = t.from_lonlat(np.array([m.launch.at[0]]), np.array([m.launch.at[1]]))
    data = yaml.safe_load(path.read_text())
    lon, lat = data["probability"]["gaussians"]["components"][0]["mean"]
    x1, y1 = t.from_lonlat(np.array([lon]), np.array([lat]))
    xy = np.array([[x0[0], y0[0]], [x1[0], y1[0]]])
    p, _ = lifted_xyz(xy, t, m.flight.height_agl_m)
    return m, t, level, p


def _dense(xyz: np.ndarray, n: int = 8) -> np.ndarray:
    """Points along the polyline, ``n`` per segment (between the vertices too)."""
    f = np.linspace(0.0, 1.0, n, endpoint=False)
    a, b = xyz[:-1], xyz[1:]
    pts = (a[:, None, :] + f[None, :, None] * (b - a)[:, None, :]).reshape(-1, 3)
    return np.vstack([pts, xyz[-1:]])


def _budget_s(xyz: np.ndarray, max_speed_mps: float) -> float:
    return 1.5 * float(np.hypot(*np.diff(xyz[:, :2], axis=0).T).sum()) / max_speed_mps + 120.0


@pytest.mark.parametrize(
    "seed,km,request_,vehicle",
    [
        (5, 6.0, "none", "multirotor"),
        (6, 5.0, "120", "multirotor"),
        (7, 7.0, "none", "multirotor"),
        (8, 6.0, "150", "multirotor"),
        (3, 6.0, "none", "fixed-wing"),
    ],
)
def test_level_legs_clear_the_dem_keep_the_ceiling_and_fit_the_budget(tmp_path, seed, km, request_, vehicle):
    from fm2plan.flight.time_model import path_seconds, transit_leg

    shape = "line" if vehicle == "fixed-wing" else "triangle"
    path = make_mountain(
        tmp_path, seed, request=request_, vehicle=vehicle, shape=shape, launch_km=km, endurance_s=1800.0
    )
    m, t, level, p = _leg(path)
    env = m.envelope
    surface = Surface(m.terrain, t.crs)
    z = transit_leg(p, t, env, level)
    leg = np.column_stack([p[:, :2], z])
    q = _dense(leg)[1:-1]  # the ends are the terrain-following leg's own
    agl = q[:, 2] - surface(q[:, 0], q[:, 1])
    assert np.nanmin(agl) >= m.flight.min_agl_m - 1.0, np.nanmin(agl)
    if m.airspace.ceiling_agl_m is not None:
        assert np.nanmax(agl) <= m.airspace.ceiling_agl_m + 1.0, np.nanmax(agl)
    # timed within the envelope (speed, vertical rates, acceleration), as fast as the budget
    took = path_seconds(leg, env)
    assert took <= _budget_s(leg, env.max_speed_mps), (took, _budget_s(leg, env.max_speed_mps))
    assert took <= path_seconds(p, env) + 1e-6  # never slower than following the terrain


def test_a_level_without_a_ceiling_is_flown_level_with_ramps_within_the_rates(tmp_path):
    path = make_mountain(tmp_path, 5, request="none", launch_km=6.0, endurance_s=1800.0)
    m, t, level, p = _leg(path)
    z = level.profile(p, t)
    ds = np.hypot(*np.diff(p[:, :2], axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(ds)])
    top = np.isclose(z, z.max(), atol=1e-6)
    assert s[top].max() - s[top].min() > 0.3 * s[-1]  # a level cruise over much of the leg
    assert z.max() > p[:, 2].max()  # above the terrain-following leg's highest point
    # the ramps (where the level leg is above the terrain-following one) keep within the rates
    # at the cruise speed; elsewhere it is that leg itself
    v = m.envelope.cruise_speed_mps
    slope = np.diff(z) / np.maximum(ds, 1e-9)
    ramp = (z[:-1] > p[:-1, 2] + 1.0) & (z[1:] > p[1:, 2] + 1.0)
    assert slope[ramp].max() <= m.envelope.max_climb_mps / v + 1e-6
    assert slope[ramp].min() >= -m.envelope.max_descent_mps / v - 1e-6
    assert np.all((z >= p[:, 2] - 1e-6) | ~ramp.any())


@pytest.mark.parametrize("seed,km", [(5, 6.0), (7, 7.0), (9, 5.0)])
def test_the_lowest_fast_leg_is_as_fast_and_flies_lower_than_the_level(tmp_path, seed, km):
    """Without a ceiling the level clears the highest ridge; the lowest of the fastest legs
    (``band(low=True)``) takes no more time in the LP's model (3 % with the accelerations), stays over the DEM
    (read independently) by ``min_agl_m``, and flies no higher than the level anywhere and
    lower on the whole: the height asked where the rates let it. Taking it for a level leg
    would make it fail."""
    from fm2plan.flight.time_model import path_seconds

    path = make_mountain(tmp_path, seed, request="none", launch_km=km, endurance_s=1800.0)
    m, t, level, p = _leg(path)
    env = m.envelope
    surface = Surface(m.terrain, t.crs)
    fast, low = level.band(p, t), level.band(p, t, low=True)
    leg = np.column_stack([p[:, :2], low])
    # as fast in the LP's model; with the accelerations of its extra ups and downs within 3 %
    assert path_seconds(leg, env) <= path_seconds(np.column_stack([p[:, :2], fast]), env) * 1.03
    q = _dense(leg)[1:-1]
    agl = q[:, 2] - surface(q[:, 0], q[:, 1])
    assert np.nanmin(agl) >= m.flight.min_agl_m - 1.0, np.nanmin(agl)
    ds = np.hypot(*np.diff(p[:, :2], axis=0).T)
    mean = lambda z: float(np.sum(0.5 * (z[1:] + z[:-1]) * ds) / ds.sum())  # noqa: E731
    assert mean(low) < mean(fast) - 5.0, (mean(low), mean(fast))
    assert mean(low) < mean(level.profile(p, t)) - 5.0
    # where the ground lets it, at the height asked over the formation's highest ground
    here = surface(p[:, 0], p[:, 1])
    assert np.nanmedian(low - here) < np.nanmedian(fast - here)


def _mission_file(tmp_path: Path, transit) -> Path:
    path = make_mountain(tmp_path, 1, request="none", launch_km=5.0)
    data = yaml.safe_load(path.read_text())
    data["transit"] = transit
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.mark.parametrize(
    "transit,expected",
    [
        ({"mode": "fast"}, "transit.mode: must be one of auto, level, terrain (got 'fast')"),
        ({"mode": "terrain", "altitude_m": 900}, "transit.altitude_m: is only used with mode: level"),
        ({"altitude_m": "high"}, "transit.altitude_m: must be a number"),
        ({"modes": "level"}, "transit.modes: unknown key"),
    ],
)
def test_transit_keys_are_validated_naming_the_field(tmp_path, transit, expected):
    path = _mission_file(tmp_path, transit)
    with pytest.raises(MissionError) as e:
        load_mission(path)
    assert str(e.value).startswith(expected), str(e.value)
    r = runner.invoke(app, ["validate", str(path)])
    assert r.exit_code == 1, r.output
    lines = [x for x in r.output.strip().splitlines() if x.strip()]
    assert len(lines) == 1 and expected in lines[0], r.output


def test_transit_needs_a_launch_site_and_defaults_to_auto(tmp_path):
    path = _mission_file(tmp_path, {"mode": "level", "altitude_m": 2500})
    m = load_mission(path)
    assert (m.transit.mode, m.transit.altitude_m) == ("level", 2500.0)
    data = yaml.safe_load(path.read_text())
    del data["transit"]
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    assert load_mission(path).transit.mode == "auto"
    del data["launch"]
    data["transit"] = {"mode": "level"}
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(MissionError, match=r"^transit: needs a launch site"):
        load_mission(path)


def _rows(out: Path, uav: str) -> dict:
    rows = list(csv.DictReader((out / f"{uav}.csv").open()))
    cols = {k: np.array([float(r[k]) for r in rows]) for k in ("t_s", "x_m", "y_m", "alt_m", "sortie")}
    cols["phase"] = np.array([r["phase"] for r in rows])
    return cols


@pytest.mark.slow
@pytest.mark.parametrize("request_", ["none", "120"])
def test_planned_transits_on_csv_rows_clear_the_dem_and_fit_the_budget(tmp_path, request_):
    path = make_mountain(tmp_path, 5, request=request_, launch_km=6.0)
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(path), "--out", str(out), "-q"])
    assert r.exit_code == 0, r.output
    m = load_mission(path)
    crs = __import__("json").loads((out / "report.json").read_text())["crs"]
    surface = Surface(m.terrain, crs)
    report = {u["uav"]: u for u in __import__("json").loads((out / "report.json").read_text())["uavs"]}
    for uav in ("leader", "follower-1", "follower-2"):
        a = _rows(out, uav)
        # the survey keeps the height asked (the sensor's); the report gives it apart from the
        # transit legs, which fly a transit level where that is faster
        sv = a["phase"] == "survey"
        med = float(np.median(a["alt_m"][sv] - surface(a["x_m"][sv], a["y_m"][sv])))
        assert abs(med / m.flight.height_agl_m - 1.0) <= 0.10, (uav, med)
        assert report[uav]["median_agl_survey_m"] == pytest.approx(med, abs=1.5)
        fly = np.isin(a["phase"], ["transit", "return"])
        xyz = np.column_stack([a["x_m"], a["y_m"], a["alt_m"]])
        seg = fly[:-1] & fly[1:]
        q = np.vstack([_dense(xyz[i : i + 2], 6) for i in np.flatnonzero(seg)])
        agl = q[:, 2] - surface(q[:, 0], q[:, 1])
        assert np.nanmin(agl) >= m.flight.min_agl_m - 1.0, (uav, np.nanmin(agl))
        if m.airspace.ceiling_agl_m is not None:
            assert np.nanmax(agl) <= m.airspace.ceiling_agl_m + 1.0, (uav, np.nanmax(agl))
        if uav == "leader":
            assert_transit_budget(a, m.envelope.max_speed_mps)


def test_a_rugged_site_missions_sorties_fit_the_transit_budget_on_the_rows(tmp_path):
    """A rugged mountain mission under a 120 m ceiling from a site 2 km away, with a 30-minute
    battery, under ``pos`` (the generator's seed 3: four sorties down a 360 m slope at the
    multirotor's 1.5 m/s): on the leader's CSV rows every sortie's transit and return take at
    most 1.5 × their ground length / max_speed_mps + 120 s (issue 22). Its fourth sortie took
    1.03 of it while the lowest fast leg held its level over dips up to 400 m long
    (:data:`fm2plan.flight.transit.LOW_WEIGHT` 1e-5)."""
    path = make_mountain(
        tmp_path, 3, launch_km=2.0, endurance_s=1800.0, pattern="pos", formats=("geojson", "csv")
    )
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(path), "--out", str(out), "-q", "--workers", "1"])
    assert r.exit_code == 0, r.output
    m = load_mission(path)
    a = _rows(out, "leader")
    assert len(np.unique(a["sortie"])) >= 3
    assert_transit_budget(a, m.envelope.max_speed_mps)


def test_the_endurance_stated_names_sortie_and_leg_and_plans_when_used(tmp_path):
    """The too-short message names the failing sortie, the lane and the leg that set the
    requirement, and the endurance it states plans (the round trip a user makes)."""
    path = make_mountain(tmp_path, 5, request="120", launch_km=6.0, endurance_s=1200.0)
    r = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "a"), "-q"])
    assert r.exit_code == 1, r.output
    text = r.output.strip().splitlines()[-1]
    assert re.search(r"too short for sortie \d+: ", text), text
    assert re.search(r"transit out \d+ s, survey lanes \d+-\d+ \d+ s, return \d+ s", text), text
    assert re.search(r"its (transit out|survey lanes \d+-\d+|return) sets the requirement", text), text
    assert "(flight.endurance_s)" in text, text
    need = float(re.search(r"at least about (\d+) s", text).group(1))
    assert need > 1200.0
    data = yaml.safe_load(path.read_text())
    data["flight"]["endurance_s"] = need
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    r = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "b"), "-q"])
    assert r.exit_code == 0, r.output
    report = __import__("json").loads((tmp_path / "b" / "report.json").read_text())
    budget = need * (1.0 - load_mission(path).flight.reserve)
    assert all(s["airborne_s"] <= budget + 1e-6 for s in report["sorties"]), report["sorties"]


def test_a_transit_altitude_that_does_not_clear_the_route_is_refused_naming_it(tmp_path):
    path = _mission_file(tmp_path, {"mode": "level", "altitude_m": -100.0})
    r = runner.invoke(app, ["run", str(path), "--out", str(tmp_path / "o"), "-q"])
    assert r.exit_code == 1, r.output
    line = r.output.strip().splitlines()[-1]
    assert re.search(r"transit\.altitude_m: -100 m does not clear the (transit|return)", line), line
    assert "it needs at least" in line, line


def test_a_closed_shapes_transits_are_flown_at_the_maximum_speed_and_its_survey_at_the_cruise(tmp_path):
    """Issue 22: "cruise at max speed". A rugged mission from a site 2 km away under ``pos``
    (a multirotor's closed shape) whose ``cruise_speed_mps`` is 8 m/s of a 12 m/s maximum:
    on every UAV's CSV rows, speeds taken from the rows' positions and times, the transit and
    return are flown faster than the cruise speed for at least half their time and never over
    the maximum, the leader's survey never over the cruise speed; the independent checker
    passes; the flight plans command those speeds (a DO_CHANGE_SPEED over the cruise speed on
    the way out). At the cruise speed (the transits of before) no transit row was over 8 m/s."""
    from tests.flight_checks import check_run

    path = make_mountain(
        tmp_path, 4, launch_km=2.0, endurance_s=3600.0, pattern="pos", formats=("geojson", "csv", "plan")
    )
    doc = yaml.safe_load(path.read_text())
    doc["flight"]["cruise_speed_mps"] = 8.0
    path.write_text(yaml.safe_dump(doc))
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(path), "--out", str(out), "-q", "--workers", "1"])
    assert r.exit_code == 0, r.output
    assert check_run(path, out)["violations"] == []
    m = load_mission(path)
    vmax, cruise = m.envelope.max_speed_mps, m.envelope.cruise_speed_mps
    assert cruise == pytest.approx(8.0) and vmax > 1.4 * cruise
    for uav in ("leader", "follower-1", "follower-2"):
        a = _rows(out, uav)
        d = np.diff(np.column_stack([a["x_m"], a["y_m"], a["alt_m"]]), axis=0)
        dt = np.diff(a["t_s"])
        v = np.linalg.norm(d, axis=1) / dt
        fly = np.isin(a["phase"], ["transit", "return"])
        seg = fly[:-1] & fly[1:]
        assert float(dt[seg & (v > 1.05 * cruise)].sum()) >= 0.5 * float(dt[seg].sum()), uav
        assert float(v[seg].max()) <= vmax * 1.02, uav
        if uav == "leader":  # the followers speed up and slow down about their slots
            # (the segment from a transit's last row into the survey still slows down)
            on = a["phase"] == "survey"
            sv = on[:-1] & on[1:] & np.concatenate([[True], on[:-2]])
            assert float(v[sv].max()) <= cruise * 1.02, uav
        plans = sorted(out.glob(f"{uav}*.plan"))
        assert plans
        for p in plans:
            items = __import__("json").loads(p.read_text())["mission"]["items"]
            speeds = [it["params"][1] for it in items if it["command"] == 178]
            assert max(speeds) > 1.1 * cruise, (p.name, max(speeds))
