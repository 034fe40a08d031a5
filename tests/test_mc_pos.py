"""The Monte-Carlo evaluator itself (tests/mc_pos.py): it must find what an analytic case says."""

from __future__ import annotations

import math

import numpy as np
import pytest
import rasterio
import yaml
from rasterio.transform import from_origin

from tests.mc_pos import detection_times, draw_targets, evaluate


def _write_run(tmp_path, track_xy, t, width=100.0, prob="raster"):
    crs = "EPSG:32633"
    x0, y0 = 500_000.0, 5_000_000.0
    if prob == "raster":
        a = np.ones((40, 40), np.float32)  # uniform over a 4 km square of 100 m pixels
        with rasterio.open(
            tmp_path / "poc.tif",
            "w",
            driver="GTiff",
            width=40,
            height=40,
            count=1,
            dtype="float32",
            crs=crs,
            transform=from_origin(x0, y0 + 4000, 100, 100),
        ) as dst:
            dst.write(a, 1)
        p = {"raster": "poc.tif"}
    else:
        from rasterio.warp import transform

        lon, lat = transform(crs, "EPSG:4326", [x0 + 2000], [y0 + 2000])
        p = {
            "gaussians": {
                "crs": "EPSG:4326",
                "components": [{"mean": [lon[0], lat[0]], "sigma_m": [500, 500]}],
            }
        }
    m = {"name": "mc", "terrain": {"flat": 0.0}, "probability": p, "coverage": {"lane_spacing_m": width}}
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(m))
    out = tmp_path / "out"
    out.mkdir()
    (out / "report.json").write_text('{"crs": "%s"}' % crs)
    with open(out / "leader.csv", "w") as f:
        f.write("t_s,x_m,y_m\n")
        for tt, (x, y) in zip(t, track_xy):
            f.write(f"{tt},{x0 + x},{y0 + y}\n")
    return tmp_path / "m.yaml", out


def test_a_straight_track_over_a_uniform_square_finds_the_swept_fraction(tmp_path):
    m, out = _write_run(tmp_path, [(2000.0, -500.0), (2000.0, 4500.0)], [0.0, 500.0])
    r = evaluate(m, out, n=40000, seed=1)
    assert r["pos"] == pytest.approx(100.0 / 4000.0, abs=4 * r["stderr"])


def test_detection_time_is_the_entry_into_the_swath(tmp_path):
    m, out = _write_run(tmp_path, [(0.0, 0.0), (1000.0, 0.0)], [0.0, 100.0])
    tg = np.array([[500_500.0, 5_000_030.0], [500_500.0, 5_000_060.0]])
    first = detection_times(tg, out, 100.0)
    # within 50 m of y = 0: entry at x = 500 - sqrt(50² - 30²) = 460 m, at 10 m/s
    assert first[0] == pytest.approx(46.0) and math.isinf(first[1])


def test_gaussian_targets_have_their_sigma(tmp_path):
    m, _ = _write_run(tmp_path, [(0, 0), (1, 0)], [0, 1], prob="gaussians")
    tg = draw_targets(m, 20000, "EPSG:32633", seed=2)
    assert np.std(tg[:, 0]) == pytest.approx(500.0, rel=0.03)
    assert np.mean(tg[:, 1]) == pytest.approx(5_002_000.0, abs=15)


def test_the_fast_final_pos_is_the_exact_one(tmp_path):
    xy = [(0.0, 0.0), (1000.0, 0.0), (1000.0, 800.0), (3000.0, 2500.0)]
    m, out = _write_run(tmp_path, xy, [0.0, 100.0, 180.0, 400.0])
    a = evaluate(m, out, n=20000, seed=4)
    b = evaluate(m, out, n=20000, seed=4, times=False)
    assert abs(a["pos"] - b["pos"]) <= 2.0 / 20000
