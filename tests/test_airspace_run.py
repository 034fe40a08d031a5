"""A whole run with a no-fly zone across part of a search zone and a mast: never entered, kept
clear of, reported (the golden mission's terrain; files written and read back)."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from fm2plan.cli import app
from tests import golden

runner = CliRunner()
# a 300 m square over the west side of the first Gaussian, a 90 m mast near the second
NO_FLY = [
    [-71.2990, 44.2645],
    [-71.2952, 44.2645],
    [-71.2952, 44.2672],
    [-71.2990, 44.2672],
    [-71.2990, 44.2645],
]
MAST = [-71.2844, 44.2590]


def _rows(path):
    with open(path, newline="") as fh:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]


@pytest.fixture(scope="module")
def run_out(tmp_path_factory):
    folder = tmp_path_factory.mktemp("airspace")
    mission = golden.make_mission(folder)
    (folder / "nofly.geojson").write_text(
        json.dumps(
            {
                "type": "FeatureCollection",
                "features": [
                    {
                        "type": "Feature",
                        "properties": {"name": "hospital"},
                        "geometry": {"type": "Polygon", "coordinates": [NO_FLY]},
                    }
                ],
            }
        )
    )
    (folder / "obstacles.geojson").write_text(
        json.dumps(
            {
                "type": "FeatureCollection",
                "features": [
                    {
                        "type": "Feature",
                        "properties": {"height_m": 90, "radius_m": 20, "name": "mast"},
                        "geometry": {"type": "Point", "coordinates": MAST},
                    }
                ],
            }
        )
    )
    text = mission.read_text() + "airspace: {no_fly: nofly.geojson, obstacles: obstacles.geojson}\n"
    mission.write_text(text)
    out = folder / "out"
    r = runner.invoke(app, ["run", str(mission), "--out", str(out), "-q"])
    assert r.exit_code == 0, r.output
    return mission, out


def test_no_uav_enters_the_no_fly_zone(run_out):
    from shapely import intersects_xy
    from shapely.geometry import Polygon

    _, out = run_out
    poly = Polygon(NO_FLY)
    for f in sorted(out.glob("*.csv")):
        rows = _rows(f)
        lon = np.array([r["lon"] for r in rows])
        lat = np.array([r["lat"] for r in rows])
        # the rows and the straight segments between them, every tenth of a segment
        s = np.linspace(0, 1, 11)[:, None]
        qlon = (lon[:-1] + s * np.diff(lon)).ravel()
        qlat = (lat[:-1] + s * np.diff(lat)).ravel()
        assert not intersects_xy(poly, qlon, qlat).any(), f.name


def test_every_uav_keeps_clear_of_the_mast(run_out):
    from rasterio.warp import transform

    mission, out = run_out
    rep = json.loads((out / "report.json").read_text())
    (mx,), (my,) = transform("EPSG:4326", rep["crs"], [MAST[0]], [MAST[1]])
    sep = 30.0  # the golden mission's min_separation_m
    import rasterio

    with rasterio.open(mission.parent / "dem.tif") as src:
        base = float(next(src.sample([(mx, my)]))[0])
    top = base + 90.0
    for f in sorted(out.glob("*.csv")):
        rows = _rows(f)
        x = np.array([r["x_m"] for r in rows])
        y = np.array([r["y_m"] for r in rows])
        z = np.array([r["alt_m"] for r in rows])
        dh = np.maximum(np.hypot(x - mx, y - my) - 20.0, 0.0)
        d = np.where(z <= top, dh, np.hypot(dh, z - top))
        assert d.min() >= sep - 0.5, (f.name, d.min())


def test_report_and_geojson_show_the_airspace(run_out):
    _, out = run_out
    rep = json.loads((out / "report.json").read_text())
    assert rep["coverage"]["not_searchable_poa"] > 0.01  # part of a zone was cut away
    assert rep["checks"]["envelope_ok"] and rep["checks"]["separation_ok"]
    fc = json.loads((out / "mission.geojson").read_text())
    kinds = [f["properties"]["kind"] for f in fc["features"]]
    assert "no_fly" in kinds and "obstacle" in kinds
    mast = next(f for f in fc["features"] if f["properties"]["kind"] == "obstacle")
    assert mast["geometry"]["type"] == "Point" and mast["properties"]["height_m"] == 90
    assert math.dist(mast["geometry"]["coordinates"][:2], MAST) < 1e-6
