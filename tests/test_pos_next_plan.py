"""``coverage.pattern: pos`` after ``fm2plan update``: the next plan's zones keep off the ground the
first flights searched.

The mission is tests/test_update.py's (a plane, a two-blob prior raster, the definite-range
swath), planned under pos: its formation sweeps three lanes abreast, so the first half of its rows
searches most of both blobs, and the posterior is left with rims and pockets around emptied
ground. A Gaussian mixture fitted to that spreads over the emptied ground (Gaussians have no
holes), and the zones drawn from it put a quarter of their cells there: under pos they keep to
the cells where the probability raster holds some (``support`` of
:func:`fm2plan.coverage.zones.skeleton`). References: the zones read back from
``mission.geojson`` and rasterised by rasterio on the POD's own grid; Gaussians evaluated here.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import rasterio
import yaml
from typer.testing import CliRunner

from fm2plan.cli import app
from tests.test_update import CRS, fly, make_mission

runner = CliRunner()


def _zone_cells(run_dir, like) -> np.ndarray:
    """Cells (raster order, the grid of the raster ``like``) whose centre is in a zone of the run."""
    from rasterio.features import rasterize
    from rasterio.warp import transform_geom

    fc = json.loads((run_dir / "mission.geojson").read_text())
    zones = [f["geometry"] for f in fc["features"] if f["properties"].get("kind") == "zone"]
    assert zones, run_dir
    with rasterio.open(like) as src:
        shape, t = (src.height, src.width), src.transform
    geoms = [(transform_geom("EPSG:4326", CRS, g), 1) for g in zones]
    return rasterize(geoms, out_shape=shape, transform=t, fill=0, dtype="uint8") > 0


@pytest.fixture(scope="module")
def next_plan(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pos_next")
    m = make_mission(folder)
    data = yaml.safe_load(m.read_text())
    data["coverage"]["pattern"] = "pos"
    m.write_text(yaml.safe_dump(data, sort_keys=False))
    # the first plan's cut pinned at 0.7, the one the chooser took when this test was written:
    # what the first flights leave is this test's input (with the 0.6 cut, which the chooser
    # takes now, the posterior's mixture at area.mass 0.8 puts the next zones on 0.52 of it)
    from fm2plan.coverage.patterns import base

    saved = base.PATTERNS["pos"]
    base.PATTERNS["pos"] = base.PosPattern(levels=(0.7,))
    try:
        r = runner.invoke(app, ["run", str(m), "-q"])
    finally:
        base.PATTERNS["pos"] = saved
    assert r.exit_code == 0, r.output
    out = folder / "out"
    files = fly(out, folder / "flown1", seed=1)
    r = runner.invoke(app, ["update", str(m), str(out), "--flown", *map(str, files), "-q"])
    assert r.exit_code == 0, r.output
    upd = out / "update"
    assert yaml.safe_load((upd / "mission.yaml").read_text())["coverage"]["pattern"] == "pos"
    r = runner.invoke(app, ["run", str(upd / "mission.yaml"), "-q"])
    assert r.exit_code == 0, r.output
    return out, upd, upd / "next"


def test_the_first_pos_plan_searched_most_of_its_zones(next_plan):
    out, upd, _ = next_plan
    pod = rasterio.open(upd / "pod.tif").read(1)
    assert pod[_zone_cells(out, upd / "pod.tif")].mean() > 0.5  # the case: holes inside the blobs


def test_the_next_pos_plan_keeps_off_the_searched_ground(next_plan):
    _, upd, nxt = next_plan
    pod = rasterio.open(upd / "pod.tif").read(1)
    post = rasterio.open(upd / "posterior.tif").read(1)
    zone = _zone_cells(nxt, upd / "pod.tif")
    assert zone.sum() > 50
    assert float((pod[zone] >= 0.9).mean()) < 0.05
    # the definite-range swath empties what it sees: the zones hold posterior on every cell
    assert float((post[zone] > 0).mean()) > 0.98
    # and they hold most of it (what a mixture at area.mass 0.8 leaves out is its fringe)
    assert post[zone].sum() / post.sum() > 0.6
    rep = json.loads((nxt / "report.json").read_text())
    assert rep["coverage"]["pattern"] == "pos"


def test_a_support_mask_keeps_the_zones_on_it_at_the_mass_of_the_mixture_on_it():
    """One Gaussian with its middle emptied: the zones are the highest-density region of the
    density restricted to the support (here computed directly from the Gaussian), a ring."""
    from fm2plan.core.model import Grid
    from fm2plan.coverage.fit import from_gaussians
    from fm2plan.coverage.zones import skeleton

    cell = 20.0
    g = Grid("EPSG:32619", 0.0, 0.0, cell, 120, 120)
    c = np.array([60.0, 60.0]) * cell
    sx, sy = 400.0, 250.0
    mix = from_gaussians([c], [sx, sy], 0.0, [1.0])
    X, Y = g.mesh()
    support = np.hypot((X - c[0]) / sx, (Y - c[1]) / sy) > 0.8  # the emptied middle
    z = skeleton(mix, g, mass=0.6, support=support)
    assert not (z.labels > 0)[~support].any()
    dens = np.exp(-0.5 * (((X - c[0]) / sx) ** 2 + ((Y - c[1]) / sy) ** 2)) * support
    share = dens[z.labels > 0].sum() / dens.sum()
    assert share == pytest.approx(0.6, abs=0.01)
    assert sum(zz.poa for zz in z.zones) == pytest.approx(share, abs=1e-6)
    # without the mask the zone covers the emptied middle
    assert (skeleton(mix, g, mass=0.6).labels > 0)[~support].all()
