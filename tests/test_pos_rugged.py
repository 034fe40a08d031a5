"""The pos pattern over rugged mountains (tests/mountains.py, 90 m DEMs), judged by the
independent Monte-Carlo evaluator (tests/mc_pos.py) against the paper's pattern on the same
mission and the same targets.

* A pyramid abreast flies every UAV at the flight height: its followers 30 m below the leader
  (the paper's pyramid) sat at the minimum height over the slopes, the shape flew at 0.30 of
  itself 99 % of the time with its lanes five lanes apart, and the plan found 0.58 where the
  paper's finds 0.76.
* Over a triangle's rugged missions the density-first order finds the target sooner than the
  paper's zigzag, with the whole plan finding as much (within 0.02).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from tests.flight_checks import check_run
from tests.mc_pos import evaluate
from tests.mountains import plan_mountain

FORMATS = ("geojson", "csv", "plan")


def test_a_pyramid_abreast_over_mountains_flies_its_shape_at_the_flight_height(tmp_path):
    got = {}
    for pattern in ("pos", "paper"):
        path, out = plan_mountain(tmp_path, 28, pattern, shape="pyramid", request="none", formats=FORMATS)
        assert check_run(path, out)["violations"] == []
        got[pattern] = evaluate(path, out, n=6000, seed=5, times=False)["pos"]
        if pattern == "pos":
            rep = json.loads((out / "report.json").read_text())
            scales = [u["shape_scale"]["median"] for u in rep["uavs"] if u["uav"] != "leader"]
            assert min(scales) >= 0.8, scales
            med = {u["uav"]: u["median_agl_m"] for u in rep["uavs"]}
            h = yaml.safe_load(path.read_text())["flight"]["height_agl_m"]
            assert all(abs(v - h) <= 0.1 * h for v in med.values()), med  # every UAV at its height
    assert got["pos"] >= got["paper"] - 0.02, got


@pytest.mark.parametrize("seed", [5, 9])
def test_over_mountains_pos_finds_sooner_and_as_much_as_the_paper(tmp_path, seed):
    runs = {}
    for pattern in ("pos", "paper"):
        path, out = plan_mountain(tmp_path, seed, pattern, formats=FORMATS)
        runs[pattern] = evaluate(path, out, n=6000, seed=seed)
    T = max(r["end_s"] for r in runs.values())
    e = {k: float(np.minimum(np.asarray(r["first"], float), T).mean()) for k, r in runs.items()}
    assert e["pos"] < 0.8 * e["paper"], e  # the expected time to detection, paired targets
    assert runs["pos"]["pos"] >= runs["paper"]["pos"] - 0.02, {k: r["pos"] for k, r in runs.items()}
