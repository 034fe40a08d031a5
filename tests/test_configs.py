"""Every mission in configs/ loads, and its terrain and probability input resolve."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from fm2plan.coverage.sensors import lane_spacing_of
from fm2plan.inputs.dem import load_terrain
from fm2plan.inputs.probability import probability_extent_lonlat, read_probability_raster, read_samples
from fm2plan.mission import load_mission

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))
#: The speed benchmark's big mission (issue 15): large on purpose, not run by the tests.
BENCHMARK_CONFIGS = {"mh370_fine"}


def test_there_are_demo_missions():
    names = {p.name for p in CONFIGS}
    assert {"mount_washington.yaml", "mh370.yaml"} <= names


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_config_loads_and_resolves(path):
    m = load_mission(path)
    ext = probability_extent_lonlat(m.probability)
    ter = load_terrain(m.terrain, extent_lonlat=ext)
    g = ter.grid
    if path.stem in BENCHMARK_CONFIGS:
        assert g.nx * g.ny <= 2000 * 2000, "the benchmark mission's grid grew"
    else:
        assert g.nx * g.ny <= 600 * 600, "demo grids must stay small enough to run quickly"
    assert np.isfinite(ter.height).all()
    p = m.probability
    if p.raster is not None:
        prob = read_probability_raster(p.raster, g)
        assert prob.sum() == pytest.approx(1.0)
        # the grid holds the search area: little probability sits on the grid's outer ring
        ring = prob.copy()
        ring[1:-1, 1:-1] = 0.0
        assert ring.sum() < 1e-3
    elif p.samples is not None:
        xy = read_samples(p.samples, p.samples_crs, ter)
        assert g.contains(xy[:, 0], xy[:, 1]).all()
    else:
        lon = [c.mean[0] for c in p.gaussians]
        lat = [c.mean[1] for c in p.gaussians]
        if p.gaussians_crs.upper() == "EPSG:4326":
            x, y = ter.from_lonlat(lon, lat)
        else:
            x, y = np.asarray(lon), np.asarray(lat)
        # every component's 3-sigma ellipse lies inside the grid
        xmin, ymin, xmax, ymax = g.bounds
        for xi, yi, c in zip(x, y, p.gaussians):
            s1, s2 = c.sigma_m
            a = np.radians(c.angle_deg)
            rx = 3.0 * np.hypot(s1 * np.cos(a), s2 * np.sin(a))
            ry = 3.0 * np.hypot(s1 * np.sin(a), s2 * np.cos(a))
            assert xmin + rx < xi < xmax - rx and ymin + ry < yi < ymax - ry
    if m.coverage.start is not None:
        sx, sy = ter.from_lonlat(*m.coverage.start)
        assert g.contains(sx, sy).all(), "the launch point lies on the planning grid"
    # the lanes are at least two cells apart, and the followers stay above min_agl
    assert lane_spacing_of(m) >= 2 * g.cell
    for k, (_, _, up) in enumerate(m.offsets):
        if m.maritime:  # a submarine: its slot's depth inside its band
            assert -up >= m.follower_vehicles[k].min_depth_m
        else:
            assert m.flight.height_agl_m + up > m.flight.min_agl_m


def test_mount_washington_uses_every_contract_key():
    """Issue 2 item 3 lists these keys; the demo mission shows each one (offsets_m needs
    shape: custom and is shown commented out)."""
    path = next(p for p in CONFIGS if p.name == "mount_washington.yaml")
    data = yaml.safe_load(path.read_text())
    expected = {
        "": {
            "name",
            "seed",
            "terrain",
            "probability",
            "area",
            "coverage",
            "flight",
            "smoothing",
            "formation",
            "output",
        },
        "terrain": {"dem", "cell_m", "cell_z_m"},
        "probability": {"raster", "components", "max_components"},
        "area": {"mass"},
        "coverage": {"lane_spacing_m", "start"},
        "flight": {"height_agl_m", "min_agl_m", "max_speed_mps"},
        "smoothing": {"tube_radius_m", "saturation_m"},
        "formation": {"shape", "spacing_m", "min_separation_m"},
        "output": {"dir", "formats"},
    }
    for section, keys in expected.items():
        have = set(data) if section == "" else set(data[section])
        assert keys <= have, f"{section or 'top level'} lacks {sorted(keys - have)}"
    assert "offsets_m:" in path.read_text()
    m = load_mission(path)
    assert m.formation.shape == "triangle"
    assert m.output.dir.parts[-2:] == ("out", "mount-washington")
    assert [p.name for p in m.terrain.dem] == ["mount_washington.tif"]


def test_mh370_is_a_long_curved_maritime_zone():
    m = load_mission(next(p for p in CONFIGS if p.name == "mh370.yaml"))
    assert m.terrain.flat == 0.0 and m.terrain.dem is None
    assert m.formation.shape == "pyramid" and len(m.offsets) == 4
    assert all(up < 0 for _, _, up in m.offsets)  # the followers are below the leader
    ter = load_terrain(m.terrain, extent_lonlat=probability_extent_lonlat(m.probability))
    x, y = ter.from_lonlat(
        [c.mean[0] for c in m.probability.gaussians], [c.mean[1] for c in m.probability.gaussians]
    )
    xy = np.column_stack([x, y])
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    assert seg.sum() > 300e3  # hundreds of km of arc
    sig = np.array([c.sigma_m[0] for c in m.probability.gaussians])
    assert (seg < 2.5 * sig[:-1]).all()  # neighbours overlap
    # curved: the means leave the chord between the end means by more than a minor sigma
    a, b = xy[0], xy[-1]
    d = np.abs(np.cross(b - a, xy - a)) / np.linalg.norm(b - a)
    assert d.max() > 2 * max(c.sigma_m[1] for c in m.probability.gaussians)


def test_demo_fit_recovers_the_three_gaussians_of_the_poc_raster():
    """The Mount Washington mission's raster is made from three known Gaussians (in another
    CRS): `fit` through the mission must find three, means within one cell, weights ±0.03."""
    import importlib.util

    from fm2plan.plan import team as pipeline

    spec = importlib.util.spec_from_file_location("make_demo_data", ROOT / "scripts" / "make_demo_data.py")
    demo = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(demo)
    m = load_mission(ROOT / "configs" / "mount_washington.yaml")
    inputs = pipeline.load_inputs(m)
    mix = pipeline.fit_stage(m, inputs)
    assert mix.k == 3
    cx, cy = demo.dem_centre_xy()
    wsum = sum(g[5] for g in demo.GAUSSIANS)
    cell = inputs.grid.cell
    for dx, dy, s1, s2, ang, w in demo.GAUSSIANS:
        i = int(np.argmin(np.hypot(mix.means[:, 0] - cx - dx, mix.means[:, 1] - cy - dy)))
        assert np.hypot(mix.means[i, 0] - cx - dx, mix.means[i, 1] - cy - dy) <= cell
        assert mix.weights[i] == pytest.approx(w / wsum, abs=0.03)
        # and the major axis: the covariance's eigen-decomposition gives sigma and angle
        evals, evecs = np.linalg.eigh(mix.covariances[i])
        assert np.sqrt(evals[1]) == pytest.approx(s1, rel=0.05)
        assert np.sqrt(evals[0]) == pytest.approx(s2, rel=0.05)
        a = np.degrees(np.arctan2(evecs[1, 1], evecs[0, 1]))
        assert (a - ang + 90.0) % 180.0 - 90.0 == pytest.approx(0.0, abs=2.0)
