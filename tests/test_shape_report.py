"""The shape that is flown and the heights over the ground, as report.json gives them, against the
CSV rows of real runs recomputed here.

- Each follower's shape scale (its horizontal distance to the leader over its nominal offset's),
  time-weighted from the rows: min, median, share below 0.8; the warning exactly when the
  formation is below 0.8 more than 10 % of the time.
- A flat-sea pyramid (the MH370 case in small): the followers fly their whole shape, 50 m below
  the leader as configured, with no warning (the shape used to shrink to its minimum there).
- Each UAV's max and median AGL over the DEM's own bilinear surface (rasterio + scipy on the
  DEM file), and the 120 m warning without a ceiling exactly when a row is above 120 m.
"""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from fm2plan.cli import app
from tests import golden
from tests.mountains import make_mountain

runner = CliRunner()


def _rows(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    out = {k: np.array([float(r[k]) for r in rows]) for k in ("t_s", "x_m", "y_m", "alt_m", "agl_m")}
    # in the air: every row but take-off, landing and on the ground (all rows without a launch)
    out["air"] = np.array([r.get("phase", "survey") not in ("takeoff", "landing", "ground") for r in rows])
    out["transit"] = np.array([r.get("phase", "survey") in ("transit", "return") for r in rows])
    return out


def _closes_on_transit(mission: dict) -> bool:
    """Under ``coverage.pattern: pos`` (the default) a multirotor from a launch site closes its
    shape on the transits: the shape is measured on the other rows (README, sorties)."""
    pos = (mission.get("coverage") or {}).get("pattern", "pos") == "pos"
    fixed = (mission.get("flight") or {}).get("vehicle") == "fixed-wing"
    return pos and not fixed and bool(mission.get("launch"))


def _run(yaml_path: Path) -> tuple[Path, dict, str]:
    out = yaml_path.parent / "out"
    r = runner.invoke(app, ["run", str(yaml_path), "--out", str(out), "--overwrite"])
    assert r.exit_code == 0, r.output
    return out, json.loads((out / "report.json").read_text()), r.output


def _nominal(mission: dict) -> dict[str, float]:
    """The followers' nominal horizontal distances to the leader: the paper's shapes from their
    definition (README), and under ``coverage.pattern: pos`` (the default) a triangle's and a
    pyramid's slots moved abreast, one lane (two for a pyramid's outer pair) to a side, as far
    back as before."""
    f = mission["formation"]
    s = float(f["spacing_m"])
    pos = (mission.get("coverage") or {}).get("pattern", "pos") == "pos"
    lane = float((mission.get("coverage") or {}).get("lane_spacing_m", 150.0))
    if f["shape"] == "triangle":
        if pos:
            d = math.hypot(s * math.cos(math.radians(30.0)), lane)
            return {"follower-1": d, "follower-2": d}
        return {"follower-1": s, "follower-2": s}  # 30° either side, s from the leader
    if f["shape"] == "line":
        return {"follower-1": s, "follower-2": 2 * s}
    if f["shape"] == "pyramid":
        if pos:
            near, far = math.hypot(s / 2, lane), math.hypot(1.5 * s, 2 * lane)
        else:
            near, far = math.hypot(s / 2, s / 2), math.hypot(1.5 * s, s / 2)
        return {"follower-1": near, "follower-2": near, "follower-3": far, "follower-4": far}
    raise AssertionError(f["shape"])


def _time_median(v: np.ndarray, w: np.ndarray) -> float:
    """The value where half the time is reached (values sorted), by a loop, as a check."""
    order = sorted(range(len(v)), key=lambda k: v[k])
    half, acc = 0.5 * float(w.sum()), 0.0
    for k in order:
        acc += w[k]
        if acc >= half:
            return float(v[k])
    raise AssertionError


def _check_shape(out: Path, rep: dict, mission: dict) -> float:
    """The report's shape stats against the rows; returns the formation's share below 0.8."""
    lead = _rows(out / "leader.csv")
    dt = np.append(np.diff(lead["t_s"]), 0.0)  # each row's time: to the next one
    below_any = np.zeros(len(dt), bool)
    air_any = np.zeros(len(dt), bool)
    stats = {u["uav"]: u for u in rep["uavs"]}
    # without a site, the long links between zones flown closed (report: shape.links)
    links = np.zeros(len(dt), bool)
    for a, b in (rep.get("shape") or {}).get("links", []):
        links |= (lead["t_s"] >= a - 5e-4) & (lead["t_s"] <= b + 5e-4)  # the CSV's ms
    for name, nominal in _nominal(mission).items():
        f = _rows(out / f"{name}.csv")
        assert np.array_equal(f["t_s"], lead["t_s"])  # one time base
        air = f["air"] & ~f["transit"] if _closes_on_transit(mission) else f["air"] & ~links
        scale = np.hypot(f["x_m"] - lead["x_m"], f["y_m"] - lead["y_m"])[air] / nominal
        w = dt[air]
        got = stats[name]["shape_scale"]
        tol = 3e-3 / nominal  # the CSVs' millimetres
        assert got["min"] == pytest.approx(scale.min(), abs=tol)
        assert got["median"] == pytest.approx(_time_median(scale, w), abs=max(tol, 2e-3))
        below = scale < 0.8 - 1e-4  # a shape flown at 0.8 exactly (its scales step by 0.05) is not below
        assert got["share_below"] == pytest.approx(w[below].sum() / w.sum(), abs=2e-3)
        assert sum(got["reasons"].values()) == pytest.approx(got["share_below"], abs=1e-9)
        assert (got["reason"] is None) == (not got["reasons"])
        below_any[np.flatnonzero(air)[below]] = True
        air_any |= air
    share = float(dt[below_any].sum() / dt[air_any].sum())
    assert rep["shape"]["share_below"] == pytest.approx(share, abs=2e-3)
    if _closes_on_transit(mission) or links.any():  # the rows left out: the transits, flown closed
        for name in _nominal(mission):
            f = _rows(out / f"{name}.csv")
            shut = f["air"] & (f["transit"] if _closes_on_transit(mission) else links)
            got = next(u for u in rep["uavs"] if u["uav"] == name)["shape_scale"]
            assert got["share_transit"] == pytest.approx(dt[shut].sum() / dt[f["air"]].sum(), abs=2e-3)
    return share


def _shape_warnings(rep: dict) -> list[str]:
    return [w for w in rep["warnings"] if "of its shape" in w]


def test_shape_stats_and_warning_follow_the_rows(tmp_path):
    """A canyon (the shape shrinks between the walls), a mountain, one flown from a launch site
    (take-off, landing and the ground left out) and the golden mission: the stats are the rows',
    and the warning is there exactly when the rows are below 0.8 over 10 % of the time, naming
    the cause and a mission key."""
    shares = []
    cases = (("canyon", 1, None), ("mountain", 3, None), ("mountain", 2, 1.5))  # the last from a launch site
    for k, (kind, seed, launch_km) in enumerate(cases + (("golden", 0, None),)):
        if kind == "golden":  # the golden mission's triangle: below 0.8 less often
            y = golden.make_mission(tmp_path / "golden")
        else:
            y = make_mountain(
                tmp_path / f"m{k}", seed, kind=kind, shape="triangle", request="none", launch_km=launch_km
            )
        m = yaml.safe_load(y.read_text())
        m["output"]["formats"] = ["csv"]
        y.write_text(yaml.safe_dump(m))
        out, rep, log = _run(y)
        share = _check_shape(out, rep, m)
        shares.append(share)
        if launch_km is not None:  # take-off and landing rows there, and left out
            assert not _rows(out / "leader.csv")["air"].all()
        warned = _shape_warnings(rep)
        assert len(warned) == (1 if share > 0.10 else 0), (share, warned)
        if warned:
            w = warned[0]
            said = float(re.search(r"of its shape ([0-9.]+)% of the time", w).group(1))
            assert said == pytest.approx(100 * share, abs=0.3)
            cause = rep["shape"]["reason"]
            assert f"cause: {cause}" in w and rep["shape"]["key"] in w
            assert rep["shape"]["key"].split(".")[0] in {"formation", "smoothing", "airspace", "terrain"}
            assert w in log  # and logged by the run
    assert max(shares) > 0.10  # the test sees a warned case (the sea pyramid is one not warned)


MH370_SMALL = """\
name: sea-pyramid
seed: 7
terrain: {flat: 0.0, cell_m: 30, cell_z_m: 15, margin_m: 600}
probability:
  gaussians:
    crs: EPSG:4326
    components:
      - {mean: [92.0, -35.0], sigma_m: [500, 250], angle_deg: 30, weight: 1.0}
  components: 1
area: {mass: 0.5}
coverage: {lane_spacing_m: 150}
flight: {height_agl_m: 100, min_agl_m: 30, max_speed_mps: 12}
smoothing: {tube_radius_m: 45, saturation_m: 60}
formation: {shape: pyramid, spacing_m: 100, min_separation_m: 40, cycle_s: 5}
output: {dir: out, formats: [csv]}
"""


def test_a_pyramid_over_the_open_sea_flies_its_whole_shape(tmp_path):
    """Nothing to avoid over a flat sea: every follower at scale 1, no shape warning. Before, the
    followers' designed height below the leader read as terrain near the slots and the shape
    shrank to its minimum (0.4 here; MH370: 0.433)."""
    y = tmp_path / "mission.yaml"
    y.write_text(MH370_SMALL)
    out, rep, _ = _run(y)
    m = yaml.safe_load(MH370_SMALL)
    assert _check_shape(out, rep, m) == 0.0
    assert not _shape_warnings(rep)
    lead = _rows(out / "leader.csv")
    for name in _nominal(m):
        s = next(u for u in rep["uavs"] if u["uav"] == name)["shape_scale"]
        assert s["median"] == pytest.approx(1.0, abs=1e-6) and s["min"] > 0.999
        f = _rows(out / f"{name}.csv")
        # vertically: the paper's pyramid 50 m below by design, but not under the slots' floor
        # half-way between min_agl_m and height_agl_m (60 m: 40 m below the leader); abreast
        # (pos, the default) every UAV at the flight height
        pos = (m.get("coverage") or {}).get("pattern", "pos") == "pos"
        want = 0.0 if pos else 40.0
        assert np.median(lead["alt_m"] - f["alt_m"]) == pytest.approx(want, abs=0.5)
        assert f["agl_m"].min() >= 30.0


def _dem_ground(dem: Path, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The DEM's bilinear surface at metric points (pixel centres at half-integers)."""
    import rasterio
    from scipy.ndimage import map_coordinates

    with rasterio.open(dem) as src:
        h = src.read(1).astype(np.float64)
        col, row = ~src.transform * (x, y)
    return map_coordinates(h, [np.asarray(row) - 0.5, np.asarray(col) - 0.5], order=1, mode="nearest")


@pytest.mark.parametrize("height", [50.0, 125.0])
def test_heights_over_the_ground_and_the_120_m_warning(tmp_path, height):
    """The golden DEM (a UTM grid the planning grid copies), flown at 50 m and at 125 m without
    a ceiling: each UAV's max and median AGL are the rows' over the DEM's surface, and the 120 m
    warning names exactly the UAVs whose rows exceed 120 m, with their maximum."""
    y = golden.make_mission(tmp_path)
    m = yaml.safe_load(y.read_text())
    m["flight"].update(height_agl_m=height, min_agl_m=min(height / 2, 40.0))
    m["output"]["formats"] = ["csv"]
    y.write_text(yaml.safe_dump(m))
    out, rep, log = _run(y)
    high = {}
    for u in rep["uavs"]:
        r = _rows(out / f"{u['uav']}.csv")
        agl = r["alt_m"] - _dem_ground(tmp_path / "dem.tif", r["x_m"], r["y_m"])
        assert np.abs(agl - r["agl_m"]).max() < 0.01  # the rows' AGL is over the same surface
        assert u["max_agl_m"] == pytest.approx(agl.max(), abs=2e-3)
        assert u["median_agl_m"] == pytest.approx(np.median(agl), abs=2e-3)
        if agl.max() > 120.0:
            high[u["uav"]] = agl.max()
    warned = [w for w in rep["warnings"] if "120 m" in w]
    assert bool(high) == (height > 120.0)  # the test sees both cases
    assert len(warned) == (1 if high else 0)
    if high:
        for name, top in high.items():
            assert f"{name} {top:.1f} m" in warned[0]
        assert "airspace.ceiling_agl_m" in warned[0] and warned[0] in log
        from fm2plan.io import viewer  # the page's header lists the report's warnings

        assert viewer.page_data(viewer.read_run(out))["summary"]["warnings"] == rep["warnings"]
    # with a ceiling there is no such warning
    if high:
        m["airspace"] = {"ceiling_agl_m": 180.0}
        y.write_text(yaml.safe_dump(m))
        _, rep2, _ = _run(y)
        assert not [w for w in rep2["warnings"] if "120 m" in w]


# --- the formation stage's scale and reason, on analytic terrains --------------------------


def _stage(H, y_lead: float, offsets, *, no_fly=None):
    from fm2plan.core.clearance import Clearance
    from fm2plan.core.envelope import Envelope
    from fm2plan.core.model import SHAPE_REASONS, Grid, Path3D
    from fm2plan.core.terrain import Terrain
    from fm2plan.flight.formation import formation

    terrain = Terrain.from_array(H, Grid("EPSG:32619", 0.0, 0.0, 10.0, H.shape[0], H.shape[1]))
    x = np.linspace(300.0, 1200.0, 161)
    xy = np.column_stack([x, np.full_like(x, y_lead)])
    z = terrain.height_at(xy[:, 0], xy[:, 1]) + 60.0
    xyz = np.column_stack([xy, z])
    f = formation(
        Path3D(xyz=xyz, agl=np.full(len(z), 60.0), ideal=xyz.copy()),
        terrain,
        offsets=offsets,
        envelope=Envelope(max_speed_mps=10.0, cruise_speed_mps=10.0),
        min_separation_m=40.0,
        height_agl_m=60.0,
        cycle_s=4.0,
        window_m=None,
        cell_z_m=10.0,
        saturation_m=30.0,
        clearance=Clearance(min_agl_m=30.0, no_fly_flight=no_fly),
    )
    reasons = {}
    for name, s in f.shape_scale.items():
        why = f.shape_reason[name]
        assert s.shape == why.shape == f.tracks[0].t.shape
        assert np.all(why[s < 1.0 - 1e-9] != 0)  # a reason wherever the shape is reduced
        assert np.all((s < 1.0 - 1e-9)[(why != 0) & (why != 4)])  # and grid_edge (clipped) only at 1
        reasons[name] = {SHAPE_REASONS[c] for c in np.unique(why)}
    return f, reasons


TRIANGLE = (
    (60.0 * math.cos(math.radians(30.0)), -30.0, 0.0),
    (60.0 * math.cos(math.radians(30.0)), 30.0, 0.0),
)


def test_the_stage_names_why_the_shape_shrinks():
    flat = np.zeros((150, 60))
    # open flat ground, a pyramid below the leader by design: whole shape, no reason
    h = 25.0
    pyramid = ((h, -h, -h), (h, h, -h), (50 + h, -h, -h), (50 + h, h, -h))
    f, reasons = _stage(flat, 300.0, pyramid)
    assert all(r == {"none"} for r in reasons.values())
    assert all(np.nanmin(s) == 1.0 for s in f.shape_scale.values())
    # no-fly cells 10 m beyond either follower's slot, along the middle of the line
    no_fly = np.zeros((150, 60), bool)
    no_fly[60:90, 35:] = True  # y >= 345 (cell edges at 345)
    no_fly[60:90, :26] = True  # y <= 255
    f, reasons = _stage(flat, 300.0, TRIANGLE, no_fly=no_fly)
    assert set().union(*reasons.values()) >= {"none", "no_fly"}
    # the line 15 m from the grid's south edge: the follower on that side is clipped to it
    f, reasons = _stage(flat, 15.0, TRIANGLE)
    assert "grid_edge" in set().union(*reasons.values())
    # a wall of terrain beside the line (its foot 10 m beyond a slot): the terrain
    wall = np.zeros((150, 60))
    wall[60:90, 35:] = 200.0
    f, reasons = _stage(wall, 300.0, TRIANGLE)
    assert "terrain" in set().union(*reasons.values())
    # the formation stage file keeps them
    from fm2plan.io.stagefiles import dump_formation, load_formation

    back = load_formation(dump_formation(f))
    assert back.offsets_m == f.offsets_m
    for name in f.shape_scale:
        assert np.array_equal(back.shape_scale[name], f.shape_scale[name], equal_nan=True)
        assert np.array_equal(back.shape_reason[name], f.shape_reason[name])
        assert back.shape_reason[name].dtype == np.int8
