"""``fm2plan update``: the posterior from what was flown, checked against references that share
no code with the planner.

The mission is small and real: a tilted plane (nothing blocks the view), a probability raster on
the DEM's own pixels (so the prior mass of each planning cell is known exactly: the raster's
value over its sum), the definite-range swath sensor. The flights are the plan's own rows: the
first half, with GPS noise, a lost link and an early stop. References:

- a Monte-Carlo over targets drawn from the raster (:mod:`tests.mc_pos`), a target found when a
  flown segment passes within half the swath;
- the distance of each cell centre from the flown segments (a KD-tree over the densified
  segments): cells well inside a swath are emptied, cells well outside every swath keep
  ``prior / (1 - found)``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import rasterio
import yaml
from rasterio.transform import from_origin
from scipy.spatial import cKDTree
from typer.testing import CliRunner

from fm2plan.cli import app
from tests.mc_pos import draw_targets, found_by_end
from tests.rasters import write_geotiff

runner = CliRunner()

CRS = "EPSG:32619"
WEST, NORTH, CELL, NX, NY = 316_000.0, 4_904_600.0, 20.0, 100, 80
LANE = 80.0
UAVS = ("leader", "follower-1", "follower-2")

MISSION = {
    "name": "debrief",
    "seed": 5,
    "terrain": {"dem": "dem.tif", "cell_m": CELL, "cell_z_m": 10},
    "probability": {"raster": "prior.tif", "components": "auto"},
    "area": {"mass": 0.8},
    "coverage": {"lane_spacing_m": LANE, "start": None},
    "flight": {"height_agl_m": 50, "min_agl_m": 25, "max_speed_mps": 10},
    "smoothing": {"tube_radius_m": 30, "saturation_m": 20},
    "formation": {"shape": "triangle", "spacing_m": 60, "min_separation_m": 30, "cycle_s": 4},
    "output": {"dir": "out", "formats": ["geojson", "csv", "posterior"]},
}


def _xy_to_lonlat(x, y):
    from rasterio.warp import transform

    lon, lat = transform(CRS, "EPSG:4326", list(map(float, x)), list(map(float, y)))
    return np.asarray(lon), np.asarray(lat)


def _lonlat_to_xy(lon, lat):
    from rasterio.warp import transform

    x, y = transform("EPSG:4326", CRS, list(map(float, lon)), list(map(float, lat)))
    return np.asarray(x), np.asarray(y)


def make_mission(folder: Path) -> Path:
    """The plane DEM, the two-blob prior on the DEM's pixels and the mission YAML."""
    folder.mkdir(parents=True, exist_ok=True)
    t = from_origin(WEST, NORTH, CELL, CELL)
    x = WEST + CELL * (np.arange(NX) + 0.5)
    y = NORTH - CELL * (np.arange(NY) + 0.5)
    X, Y = np.meshgrid(x, y)
    write_geotiff(
        folder / "dem.tif", (700.0 + 0.04 * (X - WEST) - 0.02 * (NORTH - Y)).astype(np.float32), CRS, t
    )
    u, v = (X - WEST) / (NX * CELL), (NORTH - Y) / (NY * CELL)
    p = np.exp(-((u - 0.35) ** 2 / 0.012 + (v - 0.4) ** 2 / 0.03)) + 0.7 * np.exp(
        -((u - 0.7) ** 2 / 0.01 + (v - 0.6) ** 2 / 0.02)
    )
    write_geotiff(folder / "prior.tif", p.astype(np.float32), CRS, t)
    lon, lat = _xy_to_lonlat([WEST + 150.0], [NORTH - NY * CELL + 150.0])
    m = dict(MISSION, coverage={"lane_spacing_m": LANE, "start": [float(lon[0]), float(lat[0])]})
    path = folder / "mission.yaml"
    path.write_text(yaml.safe_dump(m, sort_keys=False))
    return path


def read_rows(path: Path) -> dict[str, np.ndarray]:
    a = np.genfromtxt(path, delimiter=",", names=True, dtype=None, encoding="utf-8")
    return {n: np.asarray(a[n], np.float64) for n in a.dtype.names if a[n].dtype.kind in "fiu"}


def write_flown(path: Path, t, x, y, alt) -> Path:
    """fm2plan's CSV columns (x, y and lon, lat of the same points)."""
    lon, lat = _xy_to_lonlat(x, y)
    lines = ["t_s,x_m,y_m,lon,lat,alt_m"]
    lines += ["%.3f,%.3f,%.3f,%.9f,%.9f,%.3f" % r for r in zip(t, x, y, lon, lat, alt)]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


def fly(out: Path, folder: Path, *, seed: int, share=(0.0, 0.5), gap=(0.2, 0.25), noise_m: float = 2.0):
    """Each UAV's rows between ``share`` of its rows, with noise, a lost link over ``gap`` (shares
    of the rows), as a flown CSV per UAV (named after it) in ``folder``; also each continuous
    piece as its own CSV under ``folder/pieces`` (the Monte-Carlo's segments)."""
    rng = np.random.default_rng(seed)
    files = []
    for uav in UAVS:
        r = read_rows(out / f"{uav}.csv")
        n = len(r["t_s"])
        a, b = int(share[0] * n), int(share[1] * n)
        keep = np.zeros(n, bool)
        keep[a:b] = True
        g0, g1 = int(gap[0] * n), int(gap[1] * n)
        cut = a < g0 < b
        if cut:
            keep[g0:g1] = False
        idx = np.flatnonzero(keep)
        t = r["t_s"][idx]
        x = r["x_m"][idx] + rng.normal(0, noise_m, len(idx))
        y = r["y_m"][idx] + rng.normal(0, noise_m, len(idx))
        z = r["alt_m"][idx] + rng.normal(0, 1.0, len(idx))
        files.append(write_flown(folder / f"{uav}.csv", t, x, y, z))
        pieces = np.split(np.arange(len(idx)), np.flatnonzero(np.diff(idx) > 1) + 1)
        for k, p in enumerate(pieces):
            write_flown(folder / "pieces" / f"{uav}-{k}.csv", t[p], x[p], y[p], z[p])
    return files


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    folder = tmp_path_factory.mktemp("debrief")
    m = make_mission(folder)
    r = runner.invoke(app, ["run", str(m), "-q"])
    assert r.exit_code == 0, r.output
    return folder, m, folder / "out"


@pytest.fixture(scope="module")
def first(planned):
    folder, m, out = planned
    files = fly(out, folder / "flown1", seed=1)
    r = runner.invoke(app, ["update", str(m), str(out), "--flown", *map(str, files), "-q"])
    assert r.exit_code == 0, r.output
    return out / "update", files


def _grid_masses(path: Path) -> np.ndarray:
    """A GeoTIFF per km² on the 20 m lattice as masses per cell, raster order."""
    with rasterio.open(path) as src:
        assert src.crs.to_string() == CRS and src.transform.a == CELL
        return src.read(1).astype(np.float64) * CELL * CELL / 1e6


def _distance_to_flights(pieces: Path) -> np.ndarray:
    """Distance of each DEM pixel centre (raster order) from the flown segments, metres."""
    pts = []
    for p in sorted(pieces.glob("*.csv")):
        r = read_rows(p)
        xy = np.column_stack([np.atleast_1d(r["x_m"]), np.atleast_1d(r["y_m"])])
        for a, b in zip(xy[:-1], xy[1:]):
            n = max(1, int(np.ceil(np.hypot(*(b - a)) / 1.0)))
            pts.append(a + np.linspace(0, 1, n + 1)[:, None] * (b - a))
        pts.append(xy)
    tree = cKDTree(np.vstack(pts))
    x = WEST + CELL * (np.arange(NX) + 0.5)
    y = NORTH - CELL * (np.arange(NY) + 0.5)
    X, Y = np.meshgrid(x, y)
    d, _ = tree.query(np.column_stack([X.ravel(), Y.ravel()]))
    return d.reshape(X.shape)


def test_the_mass_found_agrees_with_a_monte_carlo_and_the_posterior_holds_the_rest(planned, first):
    folder, m, _ = planned
    upd, _ = first
    s = json.loads((upd / "update.json").read_text())
    targets = draw_targets(m, 40_000, CRS, seed=9)
    mc = found_by_end(targets, folder / "flown1" / "pieces", LANE).mean()
    assert 0.1 < s["pos"] < 0.9  # half the plan, a gap: some but not all
    # the grid, the terrain, the probability and the sensor rebuilt as the run had them: the
    # planned rows give the run's own POS
    rep = json.loads((planned[2] / "report.json").read_text())["pos_curve"]
    assert s["pos_planned"] == pytest.approx(rep["final_pos"], abs=2e-6)
    assert s["pos"] == pytest.approx(mc, abs=0.02), (s["pos"], mc)
    post = _grid_masses(upd / "posterior.tif")
    assert post.sum() + s["posterior_outside_grid"] == pytest.approx(1.0, abs=1e-5)
    # a search only takes mass away: before renormalising, no cell holds more than before
    prior = rasterio.open(folder / "prior.tif").read(1).astype(np.float64)
    prior /= prior.sum()
    assert np.all(post * (1.0 - s["pos"]) <= prior * (1 + 1e-6) + 1e-12)
    assert s["partial"] and all(u["partial"] for u in s["per_uav"])
    assert all(0.4 < u["planned_share_flown"] < 0.75 for u in s["per_uav"])
    assert all(u["pieces"] == 2 for u in s["per_uav"])  # the lost link cut each log


def test_the_reduction_is_under_the_swaths_and_nothing_changes_far_away(planned, first):
    folder, _, _ = planned
    upd, _ = first
    s = json.loads((upd / "update.json").read_text())
    prior = rasterio.open(folder / "prior.tif").read(1).astype(np.float64)
    prior /= prior.sum()
    post = _grid_masses(upd / "posterior.tif")
    d = _distance_to_flights(folder / "flown1" / "pieces")
    half = 0.5 * LANE
    under = d < half - 1.0
    far = d > half + 1.0
    assert under.sum() > 500 and far.sum() > 500
    assert np.abs(post[under]).max() <= 1e-6 * post.max()
    np.testing.assert_allclose(post[far], prior[far] / (1.0 - s["pos"]), rtol=2e-6, atol=1e-12)
    # the found mass is the prior under the swaths (the rim's cells are shared)
    rim = ~under & ~far
    assert prior[under].sum() <= s["pos"] <= prior[under].sum() + prior[rim].sum()


def test_two_debriefs_compose_into_one(planned, first):
    folder, m, out = planned
    upd1, files1 = first
    files2 = fly(out, folder / "flown2", seed=2, share=(0.5, 0.8), gap=(0.0, 0.0))
    r = runner.invoke(
        app, ["update", str(upd1 / "mission.yaml"), str(upd1), "--flown", *map(str, files2), "-q"]
    )
    assert r.exit_code == 0, r.output
    both = folder / "both"
    args = ["update", str(m), str(out), "--out", str(both), "--flown", *map(str, files1 + files2)]
    r = runner.invoke(app, [*args, "-q"])
    assert r.exit_code == 0, r.output
    chained = upd1 / "update"
    a = _grid_masses(chained / "posterior.tif")
    b = _grid_masses(both / "posterior.tif")
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-7 * b.max())
    s2 = json.loads((chained / "update.json").read_text())
    s12 = json.loads((both / "update.json").read_text())
    assert s2["pos_total"] == pytest.approx(s12["pos"], abs=1e-6)
    assert s12["pos"] > json.loads((upd1 / "update.json").read_text())["pos"]
    # what the plan would find of the posterior: the plan's POD (Bayes backwards from the run's
    # own posterior, computed here) over the first update's posterior
    prior = rasterio.open(folder / "prior.tif").read(1).astype(np.float64)
    prior /= prior.sum()
    found = json.loads((out / "report.json").read_text())["pos_curve"]["found_mass"]
    pod_plan = np.clip(1.0 - _grid_masses(out / "posterior.tif") * (1.0 - found) / prior, 0.0, 1.0)
    post1 = _grid_masses(upd1 / "posterior.tif")
    assert s2["pos_planned"] == pytest.approx(float((post1 * pod_plan).sum()), abs=1e-5)
    # the next mission is the same mission on the posterior, its paths valid from its folder
    nxt = yaml.safe_load((upd1 / "mission.yaml").read_text())
    assert nxt["probability"]["raster"] == "posterior.tif"
    assert (upd1 / nxt["terrain"]["dem"]).resolve() == (folder / "dem.tif").resolve()
    assert nxt["formation"] == MISSION["formation"] and nxt["flight"] == MISSION["flight"]


def test_the_next_plan_skips_what_was_searched_and_pos_continues(planned, first):
    folder, m, out = planned
    upd, files = first
    r = runner.invoke(app, ["run", str(upd / "mission.yaml"), "-q"])
    assert r.exit_code == 0, r.output
    nxt = upd / "next"
    pod = rasterio.open(upd / "pod.tif").read(1)

    def zone_share_searched(run_dir):
        from fm2plan.mission import load_mission
        from fm2plan.plan.team import load_inputs
        from fm2plan.plan.update import read_run_info, zone_labels

        grid = load_inputs(load_mission(m)).terrain.grid
        lab = zone_labels(read_run_info(run_dir).zones, grid)[:, ::-1].T  # raster order
        return float((pod[lab > 0] >= 0.9).mean())

    assert zone_share_searched(out) > 0.3
    assert zone_share_searched(nxt) < 0.05
    # the second plan flown in full after the first flights: the POS on the prior is the first's
    # plus (1 - first) times the second plan's on the posterior
    f1 = json.loads((upd / "update.json").read_text())["pos"]
    f2 = json.loads((nxt / "report.json").read_text())["pos_curve"]["final_pos"]
    plan2 = [str(nxt / f"{u}.csv") for u in UAVS]
    args = ["update", str(m), str(out), "--out", str(folder / "loop"), "--flown", *map(str, files), *plan2]
    args += [a for u in UAVS * 2 for a in ("--as", u)]
    r = runner.invoke(app, [*args, "-q"])
    assert r.exit_code == 0, r.output
    combined = json.loads((folder / "loop" / "update.json").read_text())["pos"]
    assert combined == pytest.approx(f1 + (1.0 - f1) * f2, abs=0.01), (combined, f1, f2)


@pytest.mark.parametrize(
    "case",
    ["unknown-name", "bad-as", "not-a-run", "other-area", "exists", "prior-on-update", "backwards", "no-lat"],
)
def test_bad_input_is_one_line_and_writes_nothing(planned, first, tmp_path, case):
    folder, m, out = planned
    _, files = first
    r = read_rows(files[0])
    dest = tmp_path / "u"
    args = ["update", str(m), str(out), "--out", str(dest), "--flown"]
    if case == "unknown-name":
        f = write_flown(tmp_path / "drone7.csv", r["t_s"], r["x_m"], r["y_m"], r["alt_m"])
        args += [str(f)]
        want = "leader, follower-1, follower-2"
    elif case == "bad-as":
        args += [str(files[0]), "--as", "wingman"]
        want = "wingman"
    elif case == "not-a-run":
        args[2] = str(tmp_path)
        args += [str(files[0])]
        want = "not a run"
    elif case == "other-area":
        lon, lat = _xy_to_lonlat(r["x_m"], r["y_m"])
        x, y = _lonlat_to_xy(lon + 1.0, lat)
        f = write_flown(tmp_path / "leader.csv", r["t_s"], x, y, r["alt_m"])
        args += [str(f)]
        want = "another area"
    elif case == "backwards":
        t = r["t_s"].copy()
        t[100:] -= 30.0
        args += [str(write_flown(tmp_path / "leader.csv", t, r["x_m"], r["y_m"], r["alt_m"]))]
        want = "backwards"
    elif case == "no-lat":
        f = tmp_path / "leader.csv"
        f.write_text("t_s,lon,alt_m\n0,1,2\n")
        args += [str(f)]
        want = "no column lat"
    elif case == "prior-on-update":
        args[2] = str(first[0])  # an update's folder, with the mission before it
        args += [str(files[0])]
        want = "mission.yaml"
    else:
        dest.mkdir()
        (dest / "update.json").write_text("{}")
        args += [str(files[0])]
        want = "--overwrite"
    res = runner.invoke(app, args)
    assert res.exit_code == 1, res.output
    lines = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and want in lines[0], res.output
    if case == "exists":
        assert sorted(p.name for p in dest.iterdir()) == ["update.json"]
        assert (dest / "update.json").read_text() == "{}"
    else:
        assert not dest.exists()


def test_the_same_flight_as_csv_and_as_tlog_gives_the_same_posterior(planned, first, tmp_path):
    pytest.importorskip("pymavlink")
    flownlogs = pytest.importorskip("tests.flownlogs")
    folder, m, out = planned
    _, files = first
    tlogs = []
    for f in files:
        r = read_rows(f)
        tlogs.append(
            flownlogs.write_tlog(tmp_path / f"{f.stem}.tlog", r["t_s"], r["lon"], r["lat"], r["alt_m"])
        )
    r = runner.invoke(
        app, ["update", str(m), str(out), "--out", str(tmp_path / "t"), "--flown", *map(str, tlogs)]
    )
    assert r.exit_code == 0, r.output
    a = _grid_masses(out / "update" / "posterior.tif")
    b = _grid_masses(tmp_path / "t" / "posterior.tif")
    assert np.abs(a - b).sum() <= 0.01 * a.sum()


def test_gaps_say_not_flown_and_not_detected():
    """A straight planned lane over a row of cells: its first third flown and found, its middle
    flown over but not detected (too high: the flights' POD there is 0), its last third not flown."""
    from fm2plan.core.model import Grid, Track
    from fm2plan.coverage.debrief import gaps

    g = Grid(crs=CRS, x0=5.0, y0=5.0, cell=10.0, nx=90, ny=3)
    x = np.linspace(5.0, 895.0, 300)
    n = len(x)
    lane = Track(
        "leader",
        np.arange(n, dtype=float),
        np.column_stack([x, np.full(n, 15.0), np.full(n, 60.0)]),
        np.full(n, 60.0),
        np.ones(n),
        np.ones(n),
        np.zeros(n),
    )
    want = np.zeros(g.shape)
    want[:, 1] = 1.0
    got = np.zeros(g.shape)
    got[:30, 1] = 1.0
    fx = np.linspace(5.0, 595.0, 200)  # flown over the first two thirds, 400 m above the ground
    out = gaps(
        lane, got, want, g, np.column_stack([fx, np.full(len(fx), 16.0)]), np.full(len(fx), 400.0), 20.0
    )
    assert [o["reason"] for o in out] == ["not detected", "not flown"]
    assert out[0]["xy_start"][0] == pytest.approx(300.0, abs=10) and out[0]["flown_agl_m"] == 400.0
    assert out[1]["xy_end"][0] == pytest.approx(895.0) and "flown_agl_m" not in out[1]
    assert sum(o["length_m"] for o in out) == pytest.approx(600.0, abs=15)


def test_a_several_team_run_is_debriefed_by_team_and_uav(planned, tmp_path):
    folder, m, _ = planned
    text = yaml.safe_load(m.read_text())
    text["teams"] = {"count": 2}
    text["output"]["dir"] = str(tmp_path / "out")
    tm = folder / "teams.yaml"
    tm.write_text(yaml.safe_dump(text, sort_keys=False))
    r = runner.invoke(app, ["run", str(tm), "-q"])
    assert r.exit_code == 0, r.output
    out = tmp_path / "out"
    flown = str(out / "team-1" / "leader.csv")
    r = runner.invoke(app, ["update", str(tm), str(out), "--flown", flown, "-q"])
    assert r.exit_code == 1 and "team-1/leader" in r.output  # a bare "leader" is not enough
    r = runner.invoke(app, ["update", str(tm), str(out), "--flown", flown, "--as", "team-1/leader", "-q"])
    assert r.exit_code == 0, r.output
    s = json.loads((out / "update" / "update.json").read_text())
    assert s["pos_planned"] == pytest.approx(json.loads((out / "report.json").read_text())["pos"], abs=2e-6)
    assert [u["uav"] for u in s["per_uav"] if u["flown"]] == ["team-1/leader"]
    assert {g["uav"] for g in s["gaps"]} == {"team-2/leader"}  # team 2 flew nothing
    assert yaml.safe_load((out / "update" / "mission.yaml").read_text())["teams"] == {"count": 2}


def test_a_lane_flown_too_high_is_a_gap_not_detected(planned, tmp_path):
    """A camera mission (the target must span 10 pixels: a slant range of ~170 m): the first
    quarter of the plan flown 250 m higher than planned sees nothing there, and update.json says
    so, with the height flown; the second quarter at the planned height is found as planned."""
    folder, _, _ = planned
    text = yaml.safe_load((folder / "mission.yaml").read_text())
    text["coverage"].pop("lane_spacing_m")
    text["sensor"] = {"kind": "camera", "hfov_deg": 60, "image_px": 4000, "target_size_m": 0.5, "min_px": 10}
    text["output"]["dir"] = str(tmp_path / "out")
    cm = folder / "camera.yaml"
    cm.write_text(yaml.safe_dump(text, sort_keys=False))
    r = runner.invoke(app, ["run", str(cm), "-q"])
    assert r.exit_code == 0, r.output
    out = tmp_path / "out"
    logs = {}
    for up in (0.0, 250.0):
        files = []
        for uav in UAVS:
            rows = read_rows(out / f"{uav}.csv")
            n = len(rows["t_s"]) // 2
            alt = rows["alt_m"][:n] + np.where(np.arange(n) < n // 2, up, 0.0)
            files.append(
                write_flown(
                    tmp_path / f"up{up:g}" / f"{uav}.csv",
                    rows["t_s"][:n],
                    rows["x_m"][:n],
                    rows["y_m"][:n],
                    alt,
                )
            )
        dest = tmp_path / f"u{up:g}"
        r = runner.invoke(
            app, ["update", str(cm), str(out), "--out", str(dest), "--flown", *map(str, files), "-q"]
        )
        assert r.exit_code == 0, r.output
        logs[up] = json.loads((dest / "update.json").read_text())
    low, high = logs[0.0], logs[250.0]
    assert high["pos"] < 0.8 * low["pos"]
    reasons = [g["reason"] for g in high["gaps"]]
    assert "not detected" in reasons and "not flown" in reasons
    seen = [g for g in high["gaps"] if g["reason"] == "not detected"]
    assert all(g["flown_agl_m"] > 250.0 for g in seen)
    assert not [g for g in low["gaps"] if g["reason"] == "not detected"]
    assert sum(g["length_m"] for g in seen) > 500.0


def test_the_share_of_a_planned_track_flown():
    from fm2plan.core.model import GROUND, SURVEY, Track
    from fm2plan.coverage.debrief import track_share_near

    x = np.r_[0.0, 0.0, np.linspace(0.0, 1000.0, 51), 1000.0]
    n = len(x)
    phase = np.full(n, SURVEY, np.int8)
    phase[[0, -1]] = GROUND  # ground time at both ends does not count
    xyz = np.column_stack([x, np.zeros(n), np.full(n, 50.0)])
    lane = Track(
        "leader",
        np.arange(n, dtype=float),
        xyz,
        np.full(n, 50.0),
        np.ones(n),
        np.ones(n),
        np.zeros(n),
        phase=phase,
    )
    flown = np.column_stack([np.linspace(0.0, 300.0, 400), np.full(400, 5.0)])
    # 0..300 m flown, and the planned points within 20 m of its end: (300 + 20) / 1000
    assert track_share_near(lane, flown, 20.0) == pytest.approx(0.32, abs=0.005)
    assert track_share_near(lane, flown + [0.0, 40.0], 20.0) == 0.0  # beside the lane, not on it


def test_the_whole_plan_flown_is_credited_what_the_run_reported(planned, tmp_path):
    """The plan's own rows as the flown logs (lon/lat to 1e-7°, altitudes to the mm): the grid,
    terrain, probability and sensor rebuilt as the run had them give its reported POS."""
    _, m, out = planned
    files = [str(out / f"{u}.csv") for u in UAVS]
    r = runner.invoke(
        app, ["update", str(m), str(out), "--out", str(tmp_path / "u"), "--flown", *files, "-q"]
    )
    assert r.exit_code == 0, r.output
    s = json.loads((tmp_path / "u" / "update.json").read_text())
    rep = json.loads((out / "report.json").read_text())["pos_curve"]
    assert s["pos"] == pytest.approx(rep["final_pos"], abs=2e-3)
    assert not s["gaps"] and not s["partial"]
    assert all(z["pos"] == pytest.approx(z["planned_pos"], abs=2e-3) for z in s["zones"])


def test_a_log_from_another_day_is_refused(planned, first, tmp_path):
    pytest.importorskip("pymavlink")
    flownlogs = pytest.importorskip("tests.flownlogs")
    _, m, out = planned
    _, files = first
    day = 1_767_225_600.0
    tlogs = []
    for f, epoch in zip(files, (day, day + 3600.0, day + 3 * 86_400.0)):
        r = read_rows(f)
        tlogs.append(
            flownlogs.write_tlog(tmp_path / f"{f.stem}.tlog", r["t_s"], r["lon"], r["lat"], r["alt_m"], epoch)
        )
    dest = tmp_path / "u"
    res = runner.invoke(app, ["update", str(m), str(out), "--out", str(dest), "--flown", *map(str, tlogs)])
    assert res.exit_code == 1
    lines = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "another day" in lines[0] and "follower-2.tlog" in lines[0], res.output
    assert not dest.exists()
    # the first two, an hour apart, are one search: their times on one clock
    res = runner.invoke(
        app, ["update", str(m), str(out), "--out", str(dest), "--flown", *map(str, tlogs[:2]), "-q"]
    )
    assert res.exit_code == 0, res.output
    s = json.loads((dest / "update.json").read_text())
    assert s["pos_curve"]["t_s"][-1] == pytest.approx(3600.0 + read_rows(files[1])["t_s"][-1], abs=1.0)


def test_a_lost_uav_leaves_the_next_mission_the_others(planned, first, tmp_path):
    from fm2plan.mission import load_mission

    _, m, out = planned
    _, files = first
    dest = tmp_path / "u"
    args = ["update", str(m), str(out), "--out", str(dest), "--flown", *map(str, files), "-q"]
    r = runner.invoke(app, [*args, "--uavs", "3"])
    assert r.exit_code == 1 and "--uavs" in r.output and not dest.exists()
    r = runner.invoke(app, [*args, "--uavs", "2"])
    assert r.exit_code == 0, r.output
    before, after = load_mission(m), load_mission(dest / "mission.yaml")
    assert after.formation.shape == "custom" and after.offsets == before.offsets[:1]
    assert after.flight == before.flight and after.probability.raster == (dest / "posterior.tif").resolve()
    r = runner.invoke(app, [*args, "--uavs", "1", "--overwrite"])
    assert r.exit_code == 0, r.output
    assert load_mission(dest / "mission.yaml").offsets == ()
