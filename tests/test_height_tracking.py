"""Every UAV tracks its own height over the ground below it (issue 22, height tracking).

Rugged real-like missions (:func:`tests.mountains.make_mountain`: 3-arc-second DEMs over mountains
and canyons, with and without ceilings) are planned by ``fm2plan run``; the output CSV rows are
measured against the DEM file itself, sampled bilinearly in its own pixel frame with rasterio and
``scipy.ndimage.map_coordinates`` (no planner code): each UAV's median height over the surface
within ±10 % of ``flight.height_agl_m`` (multirotor) or at most 25 % above it (fixed-wing), no row
below ``min_agl_m`` and none above the ceiling.
"""

from __future__ import annotations

import csv

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from fm2plan.cli import app
from tests.mountains import make_mountain

runner = CliRunner()

CASES = [
    # (kind, vehicle, shape, request, seed)
    ("mountain", "fixed-wing", "line", "none", 1),
    ("mountain", "fixed-wing", "line", "150", 2),
    ("mountain", "fixed-wing", "line", "120", 3),
    ("canyon", "fixed-wing", "line", "none", 4),
    ("mountain", "fixed-wing", "triangle", "150", 2),
    ("mountain", "multirotor", "triangle", "none", 1),
    ("mountain", "multirotor", "triangle", "150", 2),
]


def _rows(path):
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    phase = np.array([r.get("phase") or "survey" for r in rows])
    flying = ~np.isin(phase, ["takeoff", "landing", "ground"])
    cols = {k: np.array([float(r[k]) for r in rows])[flying] for k in ("lon", "lat", "alt_m")}
    return cols


def _surface(dem_path, lon, lat):
    """The DEM's own bilinear surface at lon/lat (pixel centres at half-integer indices)."""
    import rasterio
    from scipy.ndimage import map_coordinates

    with rasterio.open(dem_path) as src:
        assert src.crs.to_string() == "EPSG:4326"
        dem = src.read(1).astype(float)
        inv = ~src.transform
    col, row = inv * (np.asarray(lon), np.asarray(lat))
    return map_coordinates(dem, [np.asarray(row) - 0.5, np.asarray(col) - 0.5], order=1, mode="nearest")


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES, ids=lambda c: "-".join(map(str, c)))
def test_every_uav_tracks_its_height_over_its_own_ground(tmp_path, case):
    kind, vehicle, shape, request, seed = case
    mission = make_mountain(tmp_path, seed, kind=kind, vehicle=vehicle, shape=shape, request=request)
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(mission), "--out", str(out), "-q"])
    assert r.exit_code == 0, r.output
    m = yaml.safe_load(mission.read_text())
    h, hmin = float(m["flight"]["height_agl_m"]), float(m["flight"]["min_agl_m"])
    ceiling = (m.get("airspace") or {}).get("ceiling_agl_m")
    csvs = sorted(out.glob("*.csv"))
    expected = {"leader"} | ({"follower-1", "follower-2"} if shape != "leader-only" else set())
    assert {p.stem for p in csvs} == expected
    for p in csvs:
        a = _rows(p)
        agl = a["alt_m"] - _surface(tmp_path / "dem.tif", a["lon"], a["lat"])
        med = float(np.median(agl))
        if vehicle == "fixed-wing":
            assert h - 0.5 <= med <= 1.25 * h, (p.stem, med)
        else:
            assert 0.9 * h <= med <= 1.1 * h, (p.stem, med)
        assert agl.min() >= hmin - 0.5, (p.stem, float(agl.min()))
        if ceiling is not None:
            assert agl.max() <= float(ceiling) + 0.5, (p.stem, float(agl.max()))
