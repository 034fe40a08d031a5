"""The search a run reports, end to end: POS of the whole input against an independent
Monte-Carlo evaluation (tests/mc_pos.py), probability beyond the grid, the posterior, the camera."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import rasterio
import yaml
from rasterio.transform import from_origin
from typer.testing import CliRunner

from fm2plan.cli import app
from tests import golden
from tests.mc_pos import evaluate

runner = CliRunner()


@pytest.fixture(scope="module")
def golden_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("golden")
    m = golden.make_mission(folder)
    r = runner.invoke(app, ["run", str(m), "-q", "--overwrite"])
    assert r.exit_code == 0, r.output
    return m, folder / "out"


def test_reported_pos_agrees_with_an_independent_monte_carlo(golden_run):
    m, out = golden_run
    rep = json.loads((out / "report.json").read_text())["pos_curve"]
    mc = evaluate(m, out, n=20000, seed=3)
    assert abs(rep["final_pos"] - mc["pos"]) <= 0.03, (rep["final_pos"], mc["pos"])
    # the curve rises, and never above its definite-range limit by more than what the sensors
    # see at the first row (the limit charges track length only: its effort is 0 at t = 0)
    pos, lim = np.array(rep["pos"]), np.array(rep["limit_definite"])
    assert np.all(np.diff(pos) >= -1e-12)
    assert np.all(pos <= lim + pos[0] + 1e-9) and pos[-1] < lim[-1]
    assert np.all(np.array(rep["limit_stone"]) <= lim + 1e-9)
    # t50 is the first time POS reaches 0.5, read off the curve
    t = np.array(rep["t_s"])
    if rep["t50_s"] is not None:
        k = int(np.argmax(pos >= 0.5))
        assert t[k - 1] <= rep["t50_s"] <= t[k] + 1e-6
    assert 0 < rep["eta"]["25%"] <= 1.0 + 1e-9


def test_the_posterior_holds_the_mass_not_found(golden_run):
    m, out = golden_run
    rep = json.loads((out / "report.json").read_text())["pos_curve"]
    with rasterio.open(out / "posterior.tif") as src:
        a = src.read(1).astype(float)
        cell_km2 = abs(src.res[0] * src.res[1]) / 1e6
    total = a.sum() * cell_km2 + rep["poa_outside_grid"] / (1 - rep["found_mass"])
    assert total == pytest.approx(1.0, abs=1e-4)


def test_half_the_probability_beyond_the_grid_halves_the_pos(tmp_path):
    """A raster half off the DEM: the run warns, reports about half the POS and the share beyond."""
    crs = "EPSG:32619"
    west, north = 316_000.0, 4_904_600.0
    nx = ny = 60
    x = np.arange(nx) * 20.0
    h = 600 + 0.0 * x[None, :] + np.zeros((ny, 1))
    with rasterio.open(
        tmp_path / "dem.tif",
        "w",
        driver="GTiff",
        width=nx,
        height=ny,
        count=1,
        dtype="float32",
        crs=crs,
        transform=from_origin(west, north, 20, 20),
    ) as d:
        d.write(h.astype(np.float32), 1)
    # the probability: two equal blobs, one over the DEM and one 5 km east of it
    px = 50.0
    w = 160
    xs = west - 1000 + (np.arange(w) + 0.5) * px
    ys = north - (np.arange(40) + 0.5) * px
    X, Y = np.meshgrid(xs, ys)
    blob = lambda cx, cy: np.exp(-((X - cx) ** 2 + (Y - cy) ** 2) / (2 * 150.0**2))  # noqa: E731
    p = blob(west + 600, north - 600) + blob(west + 5600, north - 600)
    with rasterio.open(
        tmp_path / "poc.tif",
        "w",
        driver="GTiff",
        width=w,
        height=40,
        count=1,
        dtype="float32",
        crs=crs,
        transform=from_origin(west - 1000, north, px, px),
    ) as d:
        d.write(p.astype(np.float32), 1)
    mission = {
        "name": "half",
        "terrain": {"dem": "dem.tif", "cell_m": 20, "margin_m": 0},
        "probability": {"raster": "poc.tif"},
        "area": {"mass": 0.9},
        "coverage": {"lane_spacing_m": 60},
        "flight": {"height_agl_m": 50, "min_agl_m": 25},
        "output": {"dir": "out", "formats": ["csv", "posterior"]},
    }
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(mission))
    r = runner.invoke(app, ["run", str(tmp_path / "m.yaml")])
    assert r.exit_code == 0, r.output
    assert "of the probability lies beyond the planning grid" in r.output  # said once
    assert r.output.count("beyond the planning grid") == 1
    rep = json.loads((tmp_path / "out" / "report.json").read_text())["pos_curve"]
    assert rep["poa_outside_grid"] == pytest.approx(0.5, abs=0.05)
    assert rep["final_pos"] <= 0.5 + 1e-9 and rep["final_pos"] > 0.3
    mc = evaluate(tmp_path / "m.yaml", tmp_path / "out", n=20000, seed=1)
    assert abs(rep["final_pos"] - mc["pos"]) <= 0.03


def test_a_camera_narrower_than_the_lanes_finds_less_and_says_why(golden_run):
    """The golden plan's tracks seen by a camera whose footprint is narrower than the lanes."""
    from fm2plan.coverage.outcome import evaluate_search
    from fm2plan.coverage.sensors import CameraSensor, SwathSensor
    from fm2plan.mission import load_mission
    from fm2plan.plan import team

    m, _ = golden_run
    mission = load_mission(m)
    res = team.run(mission)
    prob, outside = res.input_prob
    swath = SwathSensor(80.0)
    cam = CameraSensor(hfov_deg=40.0, image_px=2000)  # 36 m wide at 50 m: lanes are 80
    assert cam.lane_spacing_m(50.0) < 80.0
    a, _ = evaluate_search(
        res.formation.tracks, swath, res.inputs.terrain, prob, poa_outside_grid=outside, height_agl_m=50.0
    )
    b, passes = evaluate_search(
        res.formation.tracks, cam, res.inputs.terrain, prob, poa_outside_grid=outside, height_agl_m=50.0
    )
    assert b.final_pos < a.final_pos
    # coverage ratio: sweep width over the lanes, under 1
    assert cam.sweep_width_at(50.0) / 80.0 < 0.5
    assert math.isfinite(float(passes.count().mean()))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["mount_washington", "mount_washington_sorties", "mh370"])
def test_shipped_configs_report_the_pos_the_monte_carlo_finds(tmp_path, name):
    from pathlib import Path

    mission = Path(__file__).resolve().parents[1] / "configs" / f"{name}.yaml"
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(mission), "--out", str(out), "-q"])
    assert r.exit_code == 0, r.output
    rep = json.loads((out / "report.json").read_text())["pos_curve"]
    mc = evaluate(mission, out, n=8000, seed=5, times=False)
    assert abs(rep["final_pos"] - mc["pos"]) <= 0.03, (rep["final_pos"], mc["pos"])


@pytest.mark.slow
def test_a_camera_on_mh370_finds_less_than_the_swath_and_the_report_says_why(tmp_path):
    """MH370's 20 km lanes flown at 800 m with a camera that sees 1.6 km of sea: the run warns
    that the lanes are wider than the sensor sees, reports the coverage ratio and the passes
    per cell, and finds far less than the swath the lanes were laid for would have (the
    Monte-Carlo evaluator on the same rows with a 20 km swath)."""
    from pathlib import Path

    configs = Path(__file__).resolve().parents[1] / "configs"
    m = yaml.safe_load((configs / "mh370.yaml").read_text())
    m["sensor"] = {"kind": "camera", "hfov_deg": 90.0, "image_px": 8000, "target_size_m": 2.0}
    m["output"] = {"dir": str(tmp_path / "out"), "formats": ["csv"]}
    for sec, key in (("terrain", "dem"), ("probability", "raster"), ("probability", "samples")):
        if key in m.get(sec, {}):
            m[sec][key] = str(configs / m[sec][key])
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(m))
    r = runner.invoke(app, ["run", str(tmp_path / "m.yaml")])
    assert r.exit_code == 0, r.output
    assert "is wider than the sensor sees at 800 m (1600.0 m)" in r.output
    rep = json.loads((tmp_path / "out" / "report.json").read_text())["pos_curve"]
    assert rep["sensor"] == "CameraSensor" and rep["coverage_ratio"] < 0.1 and rep["passes_per_zone_cell"] < 1
    swath = evaluate(tmp_path / "m.yaml", tmp_path / "out", n=8000, seed=6, times=False)
    assert rep["final_pos"] < 0.2 * swath["pos"], (rep["final_pos"], swath["pos"])
