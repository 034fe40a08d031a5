"""What the terrain hides from the sensor (``pos_curve.hidden_by_terrain``), against geometry.

A straight track at a constant height beside a wall taller than it: every cell on the wall (its
top above the flight) or behind it within the sensor's reach of the track is hidden, and nothing
in front of it. The reference is the cells' own distances to the track (shapely's), not the
detection kernel's.
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
from shapely.geometry import LineString, Point
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.core.model import Grid, Track
from fm2plan.coverage.outcome import terrain_shadow
from fm2plan.coverage.pod import pass_events
from fm2plan.coverage.sensors import SwathSensor
from fm2plan.io.report import SHADOW_SHARE, shadow_warning

CELL = 10.0
N = 60


def _track(y: float, z: float) -> Track:
    xy = np.column_stack([np.linspace(100.0, 500.0, 81), np.full(81, y)])
    t = np.arange(81, dtype=float)
    zz = np.full(81, z)
    zero = np.zeros(81)
    return Track("leader", t, np.column_stack([xy, zz]), zz.copy(), zero, zero + 5.0, zero, None)


@pytest.mark.parametrize("wall_y", [275.0, 345.0])
def test_the_cells_on_and_behind_a_wall_taller_than_the_flight_are_the_hidden_ones(wall_y):
    grid = Grid("EPSG:32633", 0.0, 0.0, CELL, N, N)
    ground = np.zeros(grid.shape)
    j_wall = int(round(wall_y / CELL))
    ground[:, j_wall] = 200.0  # a wall along x, higher than the 60 m flown
    prob = np.full(grid.shape, 1.0 / (N * N))
    sensor = SwathSensor(width_m=236.0)
    track = _track(250.0, 60.0)
    terrain = SimpleNamespace(grid=grid, height=ground)
    pod = pass_events([track], sensor, grid, ground).pod()
    hidden = terrain_shadow([track], sensor, terrain, prob, pod)
    line = LineString(track.xyz[:, :2])
    behind = [
        (i, j)
        for i in range(N)
        for j in range(j_wall, N)
        if line.distance(Point(i * CELL, j * CELL)) <= 0.5 * sensor.width_m
    ]
    assert behind, "the wall is within the reach"
    assert hidden == pytest.approx(len(behind) / (N * N), abs=2.0 / (N * N))
    open_pod = pass_events([track], sensor, grid, ground, line_of_sight=False).pod()
    assert not (open_pod - pod)[:, :j_wall].any()  # nothing in front of the wall is hidden
    # and nothing hides over flat ground
    flat = np.zeros(grid.shape)
    pod_flat = pass_events([track], sensor, grid, flat).pod()
    assert terrain_shadow([track], sensor, SimpleNamespace(grid=grid, height=flat), prob, pod_flat) == 0.0


def test_the_warning_names_the_share_and_the_keys_past_its_threshold():
    assert shadow_warning({"found_mass": 0.8, "hidden_by_terrain": 0.8 * SHADOW_SHARE * 0.9}) is None
    w = shadow_warning({"found_mass": 0.742, "hidden_by_terrain": 0.051})
    assert w is not None and "6%" in w and "0.051" in w
    assert "coverage.lane_spacing_m" in w and "flight.height_agl_m" in w


def test_a_run_over_steep_valleys_reports_what_the_walls_hide(tmp_path):
    """A random depression mission (the suite's generator, seed 72): the report's shadow is what the
    independent Monte-Carlo evaluator (no line of sight) finds beyond the reported POS, and the
    run warns about it."""
    from tests.mc_pos import evaluate
    from tests.scenarios import make_scenario, scenario_choice

    kind, vehicle, shape = scenario_choice(72)
    mission = make_scenario(tmp_path / "scenario", 72, kind=kind, vehicle=vehicle, shape=shape)
    out = tmp_path / "out"
    r = CliRunner().invoke(app, ["run", str(mission), "--out", str(out), "-q"])
    assert r.exit_code == 0, r.output
    rep = json.loads((out / "report.json").read_text())
    curve = rep["pos_curve"]
    mc = evaluate(mission, out, n=8000, seed=72)
    assert curve["hidden_by_terrain"] > SHADOW_SHARE * curve["found_mass"]
    assert abs(curve["final_pos"] - mc["pos"]) > 0.03  # the walls matter here
    assert abs(curve["final_pos"] + curve["hidden_by_terrain"] - mc["pos"]) <= 0.015
    assert any("the terrain hides" in w for w in rep["warnings"])
