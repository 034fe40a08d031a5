"""Property tests over random realistic missions (issue 11, "Tests that could have caught it").

Each scenario of ``tests/scenarios.py`` (seeded: the same missions in CI every run) is planned with
``fm2plan run`` through Typer's CliRunner and its output folder measured by the independent checker
``tests/flight_checks.py``: height over the surface from the raster itself, the vehicle envelope
from the CSV rows, separation measured continuously, the leader's swath coverage against the
zigzag's, no point inside the terrain, and each UAV's median height over the DEM against the height
asked. ``FM2PLAN_RANDOM_MISSIONS=40 make test`` widens the set (the
default eight cover every terrain kind, both vehicles and every shape). Rugged missions from
launch sites 3-7 km away (``tests/mountains.py``) are planned too: three every run, a quarter of
``FM2PLAN_RANDOM_MISSIONS`` with it.

The checker itself is tested first on hand-made output folders with known violations: a checker
that cannot fail proves nothing.
"""

from __future__ import annotations

import json
import math
import os
import traceback
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.coverage.sensors import lane_spacing_of
from fm2plan.mission import load_mission
from tests.flight_checks import COVERAGE_RATIO, Surface, check_run, min_distance_linear
from tests.mc_pos import evaluate
from tests.scenarios import KINDS, SHAPES, VEHICLES, make_scenario, scenario_choice
from tests.sortie_checks import assert_transit_budget, read_rows

N_MISSIONS = int(os.environ.get("FM2PLAN_RANDOM_MISSIONS", "8"))
# and always seed 17 (a depression, multirotor pyramid): every density cut of its pos route put
# a vertex off the planning grid, and the run was refused (pos.onto_grid)
SEEDS = sorted(set(range(N_MISSIONS)) | {17})
runner = CliRunner()


def _checks(res: dict) -> set[str]:
    """The names of the checks that failed (each violation starts with its check's name)."""
    return {v.split(" ", 1)[0] for v in res["violations"]}


# ---------------------------------------------------------------------------------------------
# hand-made output folders: the checker must pass a good run and catch each kind of bad one

CRS = "EPSG:32633"
X0, Y0 = 500_000.0, 5_000_000.0  # lon 15°, lat ~45.1°


def _lonlat(x, y):
    from rasterio.warp import transform

    lon, lat = transform(CRS, "EPSG:4326", np.ravel(x).tolist(), np.ravel(y).tolist())
    return np.asarray(lon), np.asarray(lat)


def _zigzag(lane=100.0, side=400.0, nlanes=4):
    """Vertices of a lawnmower over the square [X0, X0+side] × [Y0, Y0+side]."""
    pts = []
    for k in range(nlanes):
        x = X0 + (k + 0.5) * lane
        ys = (Y0, Y0 + side) if k % 2 == 0 else (Y0 + side, Y0)
        pts += [(x, ys[0]), (x, ys[1])]
    return np.array(pts)


def _walk(vertices, speed=10.0, dt=1.0, alt=60.0, t0=0.0):
    """Rows (t, x, y, z) at constant speed along a polyline, every ``dt`` seconds."""
    v = np.asarray(vertices, float)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(v, axis=0), axis=1))])
    t = np.arange(0.0, s[-1] / speed + 1e-9, dt)
    d = t * speed
    x = np.interp(d, s, v[:, 0])
    y = np.interp(d, s, v[:, 1])
    return t + t0, x, y, np.full_like(t, alt)


MISSION_BASE = {
    "name": "hand-made",
    "probability": {"gaussians": {"crs": "EPSG:4326", "components": [{"mean": None, "sigma_m": [150, 150]}]}},
    "coverage": {"lane_spacing_m": 100.0},
    "flight": {"height_agl_m": 60.0, "min_agl_m": 30.0, "max_speed_mps": 12.0, "max_accel_mps2": 15.0},
    "formation": {
        "shape": "custom",
        "spacing_m": 100.0,
        "offsets_m": [[80.0, 0.0, 0.0]],
        "min_separation_m": 40.0,
    },
    "output": {"dir": "out", "formats": ["geojson", "csv"]},
}


def _write_run(
    folder: Path,
    tracks: dict,
    *,
    terrain=None,
    flight=None,
    formation=None,
    zigzag=None,
    surface_for_agl=None,
) -> tuple[Path, Path]:
    """A mission YAML and an output folder as ``fm2plan run`` would write them."""
    import yaml

    folder.mkdir(parents=True, exist_ok=True)
    m = json.loads(json.dumps(MISSION_BASE))
    lon, lat = _lonlat([X0 + 200.0], [Y0 + 200.0])
    m["probability"]["gaussians"]["components"][0]["mean"] = [float(lon[0]), float(lat[0])]
    m["terrain"] = terrain or {"flat": 0.0}
    m["flight"].update(flight or {})
    if formation is not None:
        m["formation"] = formation
    mission = folder / "mission.yaml"
    mission.write_text(yaml.safe_dump(m, sort_keys=False))
    out = folder / "out"
    out.mkdir(exist_ok=True)
    zz = _zigzag() if zigzag is None else zigzag
    ring = np.array([(X0, Y0), (X0 + 400, Y0), (X0 + 400, Y0 + 400), (X0, Y0 + 400), (X0, Y0)])
    feats = []
    rl = _lonlat(ring[:, 0], ring[:, 1])
    feats.append(
        {
            "type": "Feature",
            "properties": {"kind": "zone"},
            "geometry": {"type": "Polygon", "coordinates": [np.column_stack(rl).tolist()]},
        }
    )
    zl = _lonlat(zz[:, 0], zz[:, 1])
    feats.append(
        {
            "type": "Feature",
            "properties": {"kind": "zigzag"},
            "geometry": {"type": "LineString", "coordinates": np.column_stack(zl).tolist()},
        }
    )
    (out / "mission.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    (out / "report.json").write_text(json.dumps({"crs": CRS}))
    for name, (t, x, y, z, *phase) in tracks.items():
        lo, la = _lonlat(x, y)
        ground = surface_for_agl(x, y) if surface_for_agl is not None else np.zeros_like(x)
        head = "t_s,x_m,y_m,lon,lat,alt_m,agl_m,speed_mps" + (",phase" if phase else "")
        lines = [head]
        for k in range(len(t)):
            row = (
                f"{t[k]:.3f},{x[k]:.3f},{y[k]:.3f},{lo[k]:.7f},{la[k]:.7f},{z[k]:.2f},"
                f"{z[k] - ground[k]:.2f},10.000"
            )
            lines.append(row + (f",{phase[0][k]}" if phase else ""))
        (out / f"{name}.csv").write_text("\n".join(lines) + "\n")
    return mission, out


def _good_tracks():
    """A leader flying the zigzag at 10 m/s and a follower 8 s behind it on the same path."""
    lt, lx, ly, lz = _walk(_zigzag())
    k = 8
    return {"leader": (lt, lx, ly, lz), "follower-1": (lt[:-k] + k, lx[:-k], ly[:-k], lz[:-k])}


def test_checker_passes_a_flyable_run(tmp_path):
    mission, out = _write_run(tmp_path, _good_tracks())
    res = check_run(mission, out)
    assert res["violations"] == []
    assert res["uavs"]["leader"]["max_speed_mps"] == pytest.approx(10.0, abs=0.01)
    assert 40.0 < res["separation"]["min_m"] < 80.0
    assert res["coverage"]["leader"] == pytest.approx(res["coverage"]["zigzag"])
    assert res["coverage"]["zigzag"] > 0.99


def test_checker_reports_speed_accel_agl_and_phase_exemption(tmp_path):
    tracks = _good_tracks()
    t, x, y, z = (a.copy() for a in tracks["leader"])
    t[20:] -= 0.4  # 10 m in 0.6 s: 16.7 m/s > 12
    x[100], y[100] = x[98], y[98]  # a jitter: back and forth around the slot
    z[150] = 20.0  # below min_agl 30 over the flat sea
    tracks["leader"] = (t, x, y, z)
    mission, out = _write_run(tmp_path, tracks)
    res = check_run(mission, out)
    assert {"speed", "accel", "agl"} <= _checks(res), res["violations"]
    assert not any(v.startswith("speed follower-1") for v in res["violations"])

    # the same low row is allowed when it is flagged as landing
    t, x, y, z = (a.copy() for a in _good_tracks()["leader"])
    z[-1] = 0.0
    phase = np.array(["survey"] * len(t), dtype=object)
    phase[-1] = "landing"
    tracks = _good_tracks()
    tracks["leader"] = (t, x, y, z, phase)
    # 60 m to 0 in one second is still a descent the envelope forbids
    mission, out = _write_run(tmp_path / "landing", tracks, flight={"max_descent_mps": 100.0})
    res = check_run(mission, out)
    assert "agl" not in _checks(res) and "descent" not in _checks(res), res["violations"]


def test_checker_reports_a_leader_that_stops_short_of_the_zigzag(tmp_path):
    """A leader whose track ends before the zigzag's last lane does (a formation stage that drops
    the path's end) is reported; the flyable run is not (:func:`test_checker_passes_a_flyable_run`)."""
    tracks = _good_tracks()
    t, x, y, z = tracks["leader"]
    k = int(0.7 * len(t))
    tracks["leader"] = (t[:k], x[:k], y[:k], z[:k])
    tracks["follower-1"] = tuple(a[: k - 8] for a in tracks["follower-1"])
    mission, out = _write_run(tmp_path, tracks)
    ends = [v for v in check_run(mission, out)["violations"] if v.startswith("ends")]
    assert len(ends) == 1 and ends[0].startswith("ends leader: it ends"), ends


def test_checker_reports_climb_descent_and_ceiling(tmp_path):
    tracks = _good_tracks()
    t, x, y, z = (a.copy() for a in tracks["leader"])
    z[50:60] = 60.0 + 4.0 * np.arange(1, 11)  # climbs 4 m/s > 3 (multirotor default)
    z[60:] = 100.0
    z[150:170] = 100.0 - 2.0 * np.arange(1, 21)  # descends 2 m/s > 1.5
    z[170:] = 60.0
    tracks["leader"] = (t, x, y, z)
    mission, out = _write_run(tmp_path, tracks, flight={"max_accel_mps2": 50.0})
    (tmp_path / "mission.yaml").write_text(
        (tmp_path / "mission.yaml").read_text() + "airspace: {ceiling_agl_m: 90}\n"
    )
    res = check_run(mission, out)
    assert {"climb", "descent", "ceiling"} <= _checks(res), res["violations"]


def test_checker_measures_separation_between_rows(tmp_path):
    """Two UAVs cross between their rows: every row pair is 40 m apart, the minimum is 5 m."""
    t = np.arange(0.0, 41.0, 4.0)
    lead = (t, X0 + 10.0 * t, np.full_like(t, Y0 + 200.0), np.full_like(t, 60.0))
    foll = (t, X0 + 440.0 - 10.0 * t, np.full_like(t, Y0 + 205.0), np.full_like(t, 60.0))
    mission, out = _write_run(tmp_path, {"leader": lead, "follower-1": foll})
    res = check_run(mission, out)
    rows = np.hypot(lead[1] - foll[1], lead[2] - foll[2])
    assert rows.min() > 40.0  # a row-by-row check would pass
    assert res["separation"]["min_m"] == pytest.approx(5.0, abs=0.01)
    assert "separation" in _checks(res)


def test_min_distance_linear_is_exact():
    rng = np.random.default_rng(3)
    d0 = rng.normal(0, 50, size=(200, 3))
    d1 = rng.normal(0, 50, size=(200, 3))
    s = np.linspace(0, 1, 20001)[None, :, None]
    brute = np.linalg.norm(d0[:, None] + s * (d1 - d0)[:, None], axis=2).min(axis=1)
    got = min_distance_linear(d0, d1)
    assert np.all(got <= brute + 1e-9)
    np.testing.assert_allclose(got, brute, atol=0.02)


def test_checker_reports_lost_coverage(tmp_path):
    tracks = _good_tracks()
    half = tracks["leader"][1] < X0 + 200.0  # the leader skips the eastern two lanes
    tracks["leader"] = tuple(a[half] for a in tracks["leader"])
    tracks.pop("follower-1")
    mission, out = _write_run(tmp_path, tracks, formation={"shape": "leader-only"})
    res = check_run(mission, out)
    assert res["coverage"]["leader"] < 0.6 < 0.99 < res["coverage"]["zigzag"]
    # and it ends two lanes short of where the zigzag does
    assert _checks(res) == {"coverage", "ends"}, res["violations"]


def test_checker_fixed_wing_turns_and_stall(tmp_path):
    """A 20 m circle at 15 m/s needs 11 m/s² (> g tan 30° = 5.7) and a 20 m radius (< 39.7 m)."""
    ang = np.arange(0.0, 2 * np.pi, 0.75)  # 15 m/s on r = 20 m: 0.75 rad/s
    t1 = np.arange(len(ang), dtype=float)
    cx, cy = X0 + 200.0, Y0 + 200.0
    x = np.concatenate([cx + 20 * np.cos(ang), cx + 20 + 8.0 * np.arange(1, 11)])
    y = np.concatenate([cy + 20 * np.sin(ang), np.full(10, cy)])
    t = np.concatenate([t1, t1[-1] + np.arange(1, 11)])
    mission, out = _write_run(
        tmp_path,
        {"leader": (t, x, y, np.full_like(t, 60.0))},
        formation={"shape": "leader-only"},
        flight={
            "vehicle": "fixed-wing",
            "max_speed_mps": 16.0,
            "cruise_speed_mps": 15.0,
            "min_speed_mps": 11.0,
            "max_accel_mps2": 50.0,
        },
    )
    res = check_run(mission, out)
    assert {"lateral_accel", "turn_radius", "min_speed"} <= _checks(res), res["violations"]
    assert res["uavs"]["leader"]["min_turn_radius_m"] <= 20.01


def test_checker_finds_terrain_between_rows_and_reads_the_surface(tmp_path):
    """A 2-cell wall 150 m high between two rows 60 m over the ground on either side."""
    from rasterio.transform import from_origin

    from tests.rasters import write_geotiff

    h = np.full((40, 40), 100.0, np.float32)  # 20 m cells from (X0 - 200, Y0 + 600)
    h[:, 20:22] = 250.0  # x in [X0 + 200, X0 + 240)
    dem = write_geotiff(tmp_path / "wall.tif", h, CRS, from_origin(X0 - 200, Y0 + 600, 20, 20))
    t = np.arange(0.0, 6.0)
    x = X0 + 150.0 + 25.0 * t  # 25 m steps: rows at 175 and 250 jump the wall
    x[2:] += 30.0
    y = np.full_like(t, Y0 + 200.0)
    z = np.full_like(t, 160.0)
    z[[2, 3]] = 320.0  # over the wall the rows are high enough...
    x[2], x[3] = X0 + 205.0, X0 + 235.0
    z[2] = 160.0  # ...but this row and its segment are inside it
    cfg = SimpleNamespace(dem=dem, flat=None, sea_level_m=0.0)
    mission, out = _write_run(
        tmp_path,
        {"leader": (t, x, y, z)},
        terrain={"dem": "wall.tif"},
        formation={"shape": "leader-only"},
        flight={
            "max_speed_mps": 100.0,
            "max_climb_mps": 150.0,
            "max_descent_mps": 150.0,
            "max_accel_mps2": 50.0,
        },
        surface_for_agl=Surface(cfg, CRS),
    )
    res = check_run(mission, out)
    assert {"agl", "terrain"} <= _checks(res), res["violations"]

    # bathymetry, depressions and feet: the surface the heights are kept over
    sea = np.full((10, 10), -50.0, np.float32)
    p = write_geotiff(tmp_path / "sea.tif", sea, CRS, from_origin(X0, Y0 + 200, 20, 20))
    at = ([X0 + 100.0], [Y0 + 100.0])
    assert Surface(SimpleNamespace(dem=p, flat=None, sea_level_m=0.0), CRS)(*at)[0] == 0.0
    assert Surface(SimpleNamespace(dem=p, flat=None, sea_level_m=None), CRS)(*at)[0] == -50.0
    import rasterio

    ft = tmp_path / "feet.tif"
    with rasterio.open(
        ft,
        "w",
        driver="GTiff",
        width=10,
        height=10,
        count=1,
        dtype="float32",
        crs=CRS,
        transform=from_origin(X0, Y0 + 200, 20, 20),
    ) as dst:
        dst.write(np.full((10, 10), 1000.0, np.float32), 1)
        dst.set_band_unit(1, "ft")
    assert Surface(SimpleNamespace(dem=ft, flat=None, sea_level_m=0.0), CRS)(*at)[0] == pytest.approx(304.8)


# ---------------------------------------------------------------------------------------------
# the generator


def test_scenario_choice_covers_every_kind_vehicle_and_shape():
    picks = [scenario_choice(i) for i in range(8)]
    assert {k for k, _, _ in picks} == set(KINDS)
    assert {v for _, v, _ in picks} == set(VEHICLES)
    assert {s for _, _, s in picks} == set(SHAPES)
    assert [scenario_choice(i) for i in range(40)] == [scenario_choice(i) for i in range(40)]


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def test_generator_is_deterministic(tmp_path):
    for seed in range(5):
        kind, vehicle, shape = scenario_choice(seed)
        a = make_scenario(tmp_path / f"a{seed}", seed, kind=kind, vehicle=vehicle, shape=shape)
        b = make_scenario(tmp_path / f"b{seed}", seed, kind=kind, vehicle=vehicle, shape=shape)
        assert _files(a.parent) == _files(b.parent), seed
    c = make_scenario(tmp_path / "c", 1, kind=scenario_choice(0)[0])
    assert _files(c.parent) != _files(tmp_path / "a0")
    d = make_scenario(tmp_path / "d", 17)  # everything drawn from the seed
    e = make_scenario(tmp_path / "e", 17)
    assert _files(d.parent) == _files(e.parent)


@pytest.mark.parametrize("seed", range(max(N_MISSIONS, 10)))
def test_generator_makes_what_it_promises(tmp_path, seed):
    import rasterio

    kind, vehicle, shape = scenario_choice(seed)
    path = make_scenario(tmp_path, seed, kind=kind, vehicle=vehicle, shape=shape)
    m = load_mission(path)  # every key is one fm2plan parses
    f, fo = m.flight, m.formation
    assert f.vehicle == vehicle and fo.shape == shape
    assert 40 <= f.height_agl_m <= 120 and 0.4 < f.min_agl_m / f.height_agl_m < 0.6
    if vehicle == "fixed-wing":
        assert 12 <= f.cruise_speed_mps <= 18 and f.max_speed_mps >= f.cruise_speed_mps
    assert fo.min_separation_m < 0.8 * fo.spacing_m
    pts = [(0.0, 0.0, 0.0), *m.offsets]
    if len(pts) > 1:
        closest = min(math.dist(a, b) for i, a in enumerate(pts) for b in pts[i + 1 :])
        assert closest >= fo.min_separation_m
    assert 3 <= fo.cycle_s <= 8
    assert 4 <= lane_spacing_of(m) / m.terrain.cell_m <= 10 + 1e-9
    assert 0.5 <= m.area.mass <= 0.7
    assert set(m.output.formats) >= {"geojson", "csv"} and m.output.dir == path.parent / "out"
    if kind == "flat_sea":
        assert m.terrain.flat == 0.0 and m.terrain.dem is None
        return
    with rasterio.open(m.terrain.dem[0]) as src:
        h = src.read(1).astype(float)
        unit = src.units[0]
        assert src.dtypes[0] == "float32" and 120 <= src.width <= 200 and 120 <= src.height <= 200
        assert src.crs.to_string() == "EPSG:4326" or 32601 <= src.crs.to_epsg() <= 32660
    if kind == "coast":
        assert m.terrain.sea_level_m == 0.0
        assert -200.0 <= h.min() < -10.0 and h.max() > 50.0
    elif kind == "depression":
        assert m.terrain.sea_level_m is None and h.min() < -140.0
    else:
        assert h.min() > 0.0
        jump = max(np.abs(np.diff(h, axis=0)).max(), np.abs(np.diff(h, axis=1)).max())
        assert jump * (0.3048 if kind == "feet" else 1.0) > 20.0  # the cliff
    assert (unit or "") == ("ft" if kind == "feet" else "")


# ---------------------------------------------------------------------------------------------
# full runs


def _run_output(r) -> str:
    text = r.output
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        text += "".join(traceback.format_exception(r.exception))
    return text


def _lowest_slope_profile(floor: np.ndarray, d: np.ndarray, up: float, down: float) -> np.ndarray:
    """The lowest heights over ``floor`` (n,) that climb at most ``up`` and descend at most
    ``down`` per metre between points ``d`` (n - 1,) metres apart: a descent pass forward, a climb
    pass backward (no bound on the slope's change, so any flyable profile is at or over it)."""
    z = np.array(floor, float)
    for i in range(1, len(z)):
        z[i] = max(z[i], z[i - 1] - down * d[i - 1])
    for i in range(len(z) - 2, -1, -1):
        z[i] = max(z[i], z[i + 1] - up * d[i])
    return z


def _heights_tracked(mission: Path, out: Path, phase: str | None = None) -> None:
    """Every UAV's median height over the DEM (:class:`tests.flight_checks.Surface`, the raster
    itself and the sea) on its airborne rows (``phase``: on that phase's rows only) is its own height asked,
    ``flight.height_agl_m`` plus its slot's up offset: within ±10 % for a multirotor; for a
    fixed-wing at most 25 % over it, or where its climb and descent at its minimum speed force
    more, within 10 % of the height asked over the lowest profile they allow over its rows."""
    import csv

    m = load_mission(mission)
    H = m.flight.height_agl_m
    ups = [0.0] + [float(o[2]) for o in m.planning_offsets]
    names = ["leader"] + [f"follower-{i}" for i in range(1, len(ups))]
    surf = Surface(m.terrain, json.loads((out / "report.json").read_text())["crs"])
    env = m.envelope
    for name, up in zip(names, ups):
        rows = list(csv.DictReader(open(out / f"{name}.csv")))
        ph = np.array([r.get("phase") or "survey" for r in rows])
        x, y, z = (np.array([float(r[k]) for r in rows]) for k in ("x_m", "y_m", "alt_m"))
        g = surf(x, y)  # the surface: the ground or the sea over it
        keep = (ph == phase) if phase else ~np.isin(ph, ["takeoff", "landing", "ground"])
        med, asked = float(np.median((z - g)[keep])), H + up
        if not env.fixed_wing:
            assert abs(med - asked) <= 0.1 * asked, (name, med, asked)
            continue
        low = _lowest_slope_profile(
            g + asked,
            np.hypot(np.diff(x), np.diff(y)),
            env.max_climb_mps / env.min_speed_mps,
            env.max_descent_mps / env.min_speed_mps,
        )
        lowest = float(np.median((low - g)[keep]))
        assert 0.98 * asked <= med <= max(1.25 * asked, lowest + 0.1 * asked), (name, med, asked, lowest)


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS, ids=lambda s: f"{s}-" + "-".join(scenario_choice(s)))
def test_random_mission_is_flyable_and_safe(tmp_path, seed):
    kind, vehicle, shape = scenario_choice(seed)
    mission = make_scenario(tmp_path / "scenario", seed, kind=kind, vehicle=vehicle, shape=shape)
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(mission), "--out", str(out), "-q"])
    assert r.exit_code == 0, f"{mission}\n{mission.read_text()}\n{_run_output(r)}"
    res = check_run(mission, out)
    v = res["violations"]
    assert v == [], f"{len(v)} violations on {mission}:\n" + "\n".join(v[:40])
    cov = res["coverage"]
    assert cov["leader"] >= COVERAGE_RATIO * cov["zigzag"], cov
    _heights_tracked(mission, out)
    # the reported POS, with what the terrain hides added back, is what an independent
    # Monte-Carlo evaluation finds on the whole input (it has no line of sight: every target
    # within half the swath of a row is found); the shadow is the report's own and is never
    # negative (seed 72: 0.742 found and 0.051 hidden, where the evaluator finds 0.797)
    rep = json.loads((out / "report.json").read_text())
    mc = evaluate(mission, out, n=8000, seed=seed)
    curve = rep["pos_curve"]
    assert curve["hidden_by_terrain"] >= 0.0
    seen = curve["final_pos"] + curve["hidden_by_terrain"]
    assert abs(seen - mc["pos"]) <= 0.03, (curve["final_pos"], curve["hidden_by_terrain"], mc["pos"])


@pytest.mark.slow
def test_on_120_percent_slopes_every_uav_flies_the_height_asked_over_its_own_ground(tmp_path):
    """The generator's seed 174 (a `feet` DEM, 120 % slopes, a multirotor triangle): the leader's
    survey runs that miss the height asked are bent again as at lower speeds, and each follower
    tracks the height asked over its own ground. Before, its UAVs flew 1.12, 1.19 and 1.08 times
    the height asked (median over the DEM); the independent checker passes the rows."""
    seed = 174
    kind, vehicle, shape = scenario_choice(seed)
    mission = make_scenario(tmp_path / "scenario", seed, kind=kind, vehicle=vehicle, shape=shape)
    assert (kind, vehicle) == ("feet", "multirotor")
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(mission), "--out", str(out), "-q"])
    assert r.exit_code == 0, _run_output(r)
    assert check_run(mission, out)["violations"] == []
    _heights_tracked(mission, out)


@pytest.mark.slow
@pytest.mark.parametrize("seed,kind,shape", [(101, "ridged", "triangle"), (102, "flat_sea", "pyramid")])
def test_fixed_wing_side_by_side_shapes_fly_or_are_refused(tmp_path, seed, kind, shape):
    """A fixed-wing triangle or pyramid cannot keep its shape through a U-turn narrower than the
    shape: the planner either flies it within every invariant or refuses it with one line that
    says why; it never writes a plan that breaks one."""
    mission = make_scenario(tmp_path / "scenario", seed, kind=kind, vehicle="fixed-wing", shape=shape)
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(mission), "--out", str(out), "-q"])
    if r.exit_code != 0:
        assert r.exit_code == 1, _run_output(r)
        line = r.output.strip().splitlines()[-1]
        assert line.startswith("error: fixed-wing formation") and "\n" not in line.strip(), line
        assert not out.exists() or not any(out.iterdir())  # nothing half-written
        return
    res = check_run(mission, out)
    assert res["violations"] == [], res["violations"][:20]


SORTIE_SCENARIOS = [
    (201, "ridged", "multirotor", "triangle"),
    (202, "coast", "multirotor", "line"),
    (203, "depression", "multirotor", "custom"),
    (204, "flat_sea", "fixed-wing", "line"),
]


def _airborne_by_sortie(track) -> dict[int, float]:
    """Lift-off to touchdown of one UAV per sortie, from its rows: the first row that leaves
    the ground phase to the first ground row after its landing."""
    import csv

    rows = list(csv.DictReader(open(track)))
    t = np.array([float(r["t_s"]) for r in rows])
    so = np.array([int(r["sortie"]) for r in rows])
    ph = np.array([r["phase"] for r in rows])
    out = {}
    for k in np.unique(so):
        i = np.flatnonzero(so == k)
        air = i[ph[i] != "ground"]
        last = air[-1] + 1 if air[-1] + 1 < len(t) and so[air[-1] + 1] == k else air[-1]
        first = air[0] - 1 if air[0] > 0 and so[air[0] - 1] == k else air[0]
        out[int(k)] = float(t[last] - t[first])
    return out


@pytest.mark.slow
@pytest.mark.parametrize("seed,kind,vehicle,shape", SORTIE_SCENARIOS, ids=lambda v: str(v))
def test_random_sorties_fly_within_the_battery(tmp_path, seed, kind, vehicle, shape):
    """Launch-to-landing sorties on random terrain: one flight first, then an endurance of about
    60 % of it (raised to the minimum the planner states when one lane needs more): every
    invariant of the checker holds on every row, and every UAV's lift-off-to-touchdown time of
    every sortie, measured on its rows, is within endurance × (1 − reserve)."""
    import re

    import yaml

    from tests.scenarios import add_launch

    mission = make_scenario(tmp_path / "scenario", seed, kind=kind, vehicle=vehicle, shape=shape)
    add_launch(mission)
    out = tmp_path / "one"
    r = runner.invoke(app, ["run", str(mission), "--out", str(out), "-q"])
    assert r.exit_code == 0, f"{mission.read_text()}\n{_run_output(r)}"
    one = json.loads((out / "report.json").read_text())["sorties"]
    assert len(one) == 1
    assert check_run(mission, out)["violations"] == []
    endurance = math.ceil(0.6 * one[0]["airborne_s"] / 0.8)
    m = yaml.safe_load(mission.read_text())
    for attempt in range(2):
        m["flight"]["endurance_s"] = endurance
        mission.write_text(yaml.safe_dump(m, sort_keys=False))
        out = tmp_path / f"sorties{attempt}"
        r = runner.invoke(app, ["run", str(mission), "--out", str(out), "-q"])
        if r.exit_code == 0:
            break
        line = r.output.strip().splitlines()[-1]
        assert r.exit_code == 1 and "flight.endurance_s" in line, _run_output(r)
        endurance = int(re.search(r"at least about (\d+) s", line).group(1)) + 10
    assert r.exit_code == 0, _run_output(r)
    res = check_run(mission, out)
    assert res["violations"] == [], res["violations"][:20]
    _heights_tracked(mission, out, phase="survey")  # the transits fly a level where it is faster
    rep = json.loads((out / "report.json").read_text())
    budget = endurance * 0.8
    for uav in rep["uavs"]:
        per = _airborne_by_sortie(out / f"{uav['uav']}.csv")
        assert len(per) == len(rep["sorties"])
        assert max(per.values()) <= budget + 1e-3, (uav["uav"], per, budget)
    if attempt == 0:
        assert len(rep["sorties"]) >= 2


#: The far-site missions every run plans (kind, vehicle, shape, request, site km, endurance s,
#: seed of tests/mountains.py): a triangle over mountains, a multirotor alone across a canyon's
#: plateau, a fixed-wing alone under 120 m; FM2PLAN_RANDOM_MISSIONS widens the set with draws.
FAR_TABLE = (
    ("mountain", "multirotor", "triangle", "120", 5.0, 1800.0, 51),
    ("canyon", "multirotor", "leader-only", "none", 5.6, 2400.0, 52),
    ("mountain", "fixed-wing", "leader-only", "120", 6.2, 2400.0, 33),
)
N_FAR = max(len(FAR_TABLE), N_MISSIONS // 4)


def far_choice(i: int) -> tuple:
    """The i-th far-site mission: :data:`FAR_TABLE`, then seeded draws over both terrain kinds,
    both vehicles, their shapes, the three requests, sites 3-7 km away and 30-60 min batteries."""
    if i < len(FAR_TABLE):
        return FAR_TABLE[i]
    rng = np.random.default_rng([777, i])
    kind = ("mountain", "canyon")[int(rng.integers(2))]
    vehicle = ("multirotor", "fixed-wing")[int(rng.integers(2))]
    shapes = ("line", "leader-only")
    if vehicle == "multirotor":
        shapes = ("triangle", "line", "leader-only", "pyramid")
    shape = shapes[int(rng.integers(len(shapes)))]
    request_ = ("120", "150", "none")[int(rng.integers(3))]
    km = round(float(rng.uniform(3.0, 7.0)), 1)
    endurance = (1800.0, 2400.0, 3600.0)[int(rng.integers(3))]
    return kind, vehicle, shape, request_, km, endurance, int(rng.integers(1, 60))


@pytest.mark.slow
@pytest.mark.parametrize("i", range(N_FAR), ids=lambda i: str(far_choice(i)[:6]))
def test_random_far_sites_fly_within_every_invariant_or_are_refused_in_one_line(tmp_path, i):
    """A rugged mission (tests/mountains.py: coarse 3″ DEMs, mountains or canyons with cliffs)
    from a launch site 3-7 km from its zones. Refused, it exits 1 with one line naming a key
    and writes nothing; refused on the battery, the endurance that line states plans. Planned,
    every invariant of the independent checker holds on every row, every UAV flies its survey
    at the height asked, every UAV's lift-off to touchdown fits the battery less its reserve, and
    over mountains each sortie's transit and return take at most 1.5 × their ground length /
    max speed + 120 s (issue 22)."""
    import re

    import yaml

    from tests.mountains import make_mountain

    kind, vehicle, shape, request_, km, endurance, seed = far_choice(i)
    y = make_mountain(
        tmp_path / "m",
        seed,
        kind=kind,
        vehicle=vehicle,
        shape=shape,
        request=request_,
        launch_km=km,
        endurance_s=endurance,
        pattern="pos",
        formats=("geojson", "csv", "plan"),
    )
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(y), "--out", str(out), "-q", "--workers", "1"])
    line = r.output.strip().splitlines()[-1] if r.output.strip() else ""
    stated = re.search(r"at least about (\d+) s", line)
    if r.exit_code == 1 and stated and line.endswith("(flight.endurance_s)"):
        # the endurance the line states plans (its sorties cut anew)
        m = yaml.safe_load(y.read_text())
        m["flight"]["endurance_s"] = endurance = float(stated.group(1))
        y.write_text(yaml.safe_dump(m, sort_keys=False))
        r = runner.invoke(app, ["run", str(y), "--out", str(out), "-q", "--workers", "1"])
        assert r.exit_code == 0, _run_output(r)
    if r.exit_code != 0:
        assert r.exit_code == 1, _run_output(r)
        # the key named at its end, "(airspace.ceiling_agl_m)", or first, "launch.at: ... is
        # outside the DEM" (the generator's map is not widened for a site that far at every
        # latitude)
        key = r"[a-z_]+(\.[a-z_]+)*"
        assert re.fullmatch(rf"error: ({key}: .*|.*\({key}\))", line), line
        assert not out.exists() or not any(out.iterdir())  # nothing half-written
        return
    res = check_run(y, out)
    assert res["violations"] == [], res["violations"][:20]
    _heights_tracked(y, out, phase="survey")
    rep = json.loads((out / "report.json").read_text())
    mission = load_mission(y)
    budget = endurance * (1.0 - mission.flight.reserve)
    for uav in rep["uavs"]:
        per = _airborne_by_sortie(out / f"{uav['uav']}.csv")
        assert max(per.values()) <= budget + 1e-3, (uav["uav"], per, budget)
    if kind != "mountain":
        return
    assert_transit_budget(read_rows(out / "leader.csv"), mission.envelope.max_speed_mps)
