"""The pipeline on the other kinds of input: drift samples over a flat sea, leader only; a line."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from fm2plan.core.measures import min_pairwise_distance
from fm2plan.mission import load_mission
from fm2plan.plan import team as pipeline
from tests.scenarios import DRIFT_ORIGIN, drift_mission


def _drift_mission(tmp_path, shape="leader-only", n=3000, seed=5):
    """Drift-model particles (lon, lat) from two clouds 6 km apart off the coast, on a flat sea."""
    return load_mission(drift_mission(tmp_path, shape=shape, n=n, seed=seed)), DRIFT_ORIGIN


def test_drift_samples_over_a_flat_sea_leader_only(tmp_path):
    m, (lon0, lat0) = _drift_mission(tmp_path)
    res = pipeline.run(m)
    g = res.inputs.grid
    assert g.crs == "EPSG:32629"  # the local UTM zone of the samples
    assert res.mixture.k == 2
    assert sorted(np.round(res.mixture.weights, 1)) == [0.3, 0.7]
    assert len(res.zones.zones) == 2  # two disjoint clouds, two zones
    # the leader flies at the flight height over the sea, never below the minimum
    agl = res.formation.tracks[0].agl
    assert [t.uav for t in res.formation.tracks] == ["leader"]
    assert agl.min() >= m.flight.min_agl_m
    assert np.median(agl) == pytest.approx(m.flight.height_agl_m, abs=m.terrain.cell_z_m)
    # the heavier cloud is where the particles were released
    x0, y0 = res.inputs.terrain.from_lonlat(lon0, lat0)
    heavy = res.mixture.means[int(np.argmax(res.mixture.weights))]
    assert np.hypot(heavy[0] - x0[0], heavy[1] - y0[0]) < 2 * g.cell


def test_drift_mission_is_deterministic_and_a_line_keeps_separation(tmp_path):
    m, _ = _drift_mission(tmp_path, shape="line")
    a = pipeline.run(m)
    b = pipeline.run(m)
    for ta, tb in zip(a.formation.tracks, b.formation.tracks):
        np.testing.assert_array_equal(ta.xyz, tb.xyz)
    assert [t.uav for t in a.formation.tracks] == ["leader", "follower-1", "follower-2"]
    assert min_pairwise_distance(a.formation.tracks) >= m.formation.min_separation_m


def test_sample_weights_count(tmp_path):
    # two equal clouds of particles, the eastern ones three times as heavy: the fitted mixture
    # must weigh them 1:3, not 1:1
    rng = np.random.default_rng(9)
    lat0, lon0 = 43.5, -9.5
    k_lon = 111_320.0 * np.cos(np.radians(lat0))
    rows = ["lon,lat,weight"]
    for dx, w in ((0.0, 1.0), (5000.0, 3.0)):
        xy = rng.normal([dx, 0.0], [500.0, 250.0], size=(800, 2))
        rows += [f"{lon0 + x / k_lon:.6f},{lat0 + y / 111_320.0:.6f},{w}" for x, y in xy]
    (tmp_path / "w.csv").write_text("\n".join(rows) + "\n")
    p = tmp_path / "w.yaml"
    p.write_text(
        yaml.safe_dump(
            {
                "name": "weighted",
                "terrain": {"flat": 0.0, "cell_m": 50, "margin_m": 1000},
                "probability": {"samples": "w.csv", "components": 2},
            }
        )
    )
    m = load_mission(p)
    inputs = pipeline.load_inputs(m)
    mix = pipeline.fit_stage(m, inputs)
    x0, _ = inputs.terrain.from_lonlat(lon0, lat0)
    east = int(np.argmax(mix.means[:, 0]))
    assert mix.means[east, 0] - x0[0] == pytest.approx(5000.0, abs=100.0)
    assert mix.weights[east] == pytest.approx(0.75, abs=0.03)


@pytest.mark.parametrize(
    "section, where",
    [
        ({"samples": "s.csv", "crs": "EPSG:999999"}, "probability.crs"),
        (
            {"gaussians": {"crs": "FOO:1", "components": [{"mean": [0, 0], "sigma_m": [10, 5]}]}},
            "probability.gaussians.crs",
        ),
    ],
)
def test_unknown_crs_is_an_error_naming_the_field(tmp_path, section, where):
    from fm2plan.errors import InputError

    (tmp_path / "s.csv").write_text("x,y\n1,2\n3,4\n5,6\n")
    p = tmp_path / "m.yaml"
    p.write_text(yaml.safe_dump({"name": "c", "terrain": {"flat": 0.0}, "probability": section}))
    with pytest.raises(InputError, match=rf"unknown CRS .*\({where}\)"):
        pipeline.load_inputs(load_mission(p))


def test_large_dem_is_read_only_around_the_search_area(tmp_path):
    # a 12 km DEM with a big nodata hole far from a small search area: the planning grid is the
    # area plus terrain.margin_m, and the hole does not matter
    import rasterio
    from rasterio.transform import from_origin

    n, cell = 400, 30.0
    west, north = 300_000.0, 4_910_000.0
    h = np.fromfunction(lambda r, c: 400.0 + 0.02 * c * cell + 0.01 * r * cell, (n, n))
    h[:60, :60] = -9999.0  # 3,600 nodata cells in a corner
    with rasterio.open(
        tmp_path / "big.tif",
        "w",
        driver="GTiff",
        width=n,
        height=n,
        count=1,
        dtype="float32",
        crs="EPSG:32619",
        nodata=-9999.0,
        transform=from_origin(west, north, cell, cell),
    ) as dst:
        dst.write(h.astype(np.float32), 1)
    from rasterio.warp import transform as warp

    (lon,), (lat,) = warp("EPSG:32619", "EPSG:4326", [west + 8000.0], [north - 8000.0])
    p = tmp_path / "m.yaml"
    p.write_text(
        yaml.safe_dump(
            {
                "name": "big",
                "terrain": {"dem": "big.tif", "cell_m": 30, "margin_m": 500},
                "probability": {
                    "gaussians": {
                        "components": [{"mean": [lon, lat], "sigma_m": [300, 150], "angle_deg": 30}]
                    }
                },
            }
        )
    )
    inputs = pipeline.load_inputs(load_mission(p))
    g = inputs.grid
    assert g.nx * g.ny < 0.1 * n * n
    xmin, ymin, xmax, ymax = g.bounds
    assert xmin <= west + 8000.0 - 4 * 300 and xmax >= west + 8000.0 + 4 * 300
    assert np.all(np.isfinite(inputs.terrain.height))
    # heights are the DEM's plane where the grid is
    x, y = g.mesh()
    expect = 400.0 + 0.02 * (x - west - 0.5 * cell) + 0.01 * (north - y - 0.5 * cell)
    np.testing.assert_allclose(inputs.terrain.height, expect, atol=0.05)
