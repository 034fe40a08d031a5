"""A launch site with room for a wide formation's U-turn lanes on one side of its run only.

The sortie mission of ``tests/test_figures_content.py`` (the golden DEM, a launch 200 m from
the map's southern edge, a no-fly ring to the west) under ``coverage.pattern: pos``: the
triangle abreast flies lanes 216 m apart, so the lanes a U-turn at the site may take lie 216 m
to either side of the run, and the southern one is off the map. The run is then laid with its
northern side clear and every U-turn there takes it (``sortie_sites``); before, the mission
was refused ("no straight run of 384 m through the site ...")."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import yaml
from shapely.geometry import Point, Polygon
from typer.testing import CliRunner

from fm2plan.cli import app
from tests.test_figures_content import NO_FLY_HOLE, NO_FLY_OUTER, _sortie_mission

runner = CliRunner()
SOUTH_EDGE_M = 4_902_800.0  # the golden DEM's southern edge (tests/golden.py)


def _rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    folder = tmp_path_factory.mktemp("runway-side")
    path = _sortie_mission(folder)
    m = yaml.safe_load(path.read_text())
    m["coverage"]["pattern"] = "pos"
    m["output"]["formats"] = ["csv"]
    path.write_text(yaml.safe_dump(m, sort_keys=False))
    out = folder / "out"
    r = runner.invoke(app, ["run", str(path), "--out", str(out), "-q"])
    assert r.exit_code == 0, r.output
    return {p.stem: _rows(p) for p in out.glob("*.csv") if p.stem not in ("pos_curve",)}


def test_a_site_with_one_clear_side_plans_and_every_row_stays_on_the_map_and_off_the_ring(planned):
    ring = Polygon(NO_FLY_OUTER, [NO_FLY_HOLE])
    assert {"leader", "follower-1", "follower-2"} <= set(planned)
    for uav, rows in planned.items():
        xy = np.array([[float(r["x_m"]), float(r["y_m"])] for r in rows])
        # the southern lanes beside the run would be off the map: no row goes there
        assert xy[:, 1].min() >= SOUTH_EDGE_M, uav
        inside = [tuple(p) for p in xy if ring.contains(Point(p))]
        assert not inside, (uav, inside[:3])


def test_a_u_turn_given_a_side_takes_it_whatever_the_targets_side():
    from fm2plan.flight.transit import arrival, departure

    start, u, stub, w = np.array([0.0, 0.0]), np.array([1.0, 0.0]), 100.0, 216.0
    north = np.array([0.0, 1.0])
    behind_south = np.array([-500.0, -300.0])  # behind the stub, on the southern side
    # by default the lane beside the run is on the target's side; given a side, on that one
    assert departure(start, u, stub, behind_south, w)[1][1] == pytest.approx(-w)
    legs = departure(start, u, stub, behind_south, w, north)
    assert [p[1] for p in legs[1:]] == [pytest.approx(w), pytest.approx(w)]
    assert np.allclose(legs[0], start + stub * u)
    ahead_south = np.array([500.0, -300.0])  # a source ahead of the approach's start
    assert arrival(start, u, stub, ahead_south, w)[0][1] == pytest.approx(-w)
    legs = arrival(start, u, stub, ahead_south, w, north)
    assert [p[1] for p in legs[:2]] == [pytest.approx(w), pytest.approx(w)]
    assert np.allclose(legs[-1], start - stub * u)
