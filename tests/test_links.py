"""Long links between zones flown as transits (:mod:`fm2plan.plan.links`; ``coverage.pattern:
pos``, a multirotor, no launch site).

- :func:`~fm2plan.plan.links.link_runs` against a loop over its definition on random routes.
- A rugged mission under a 120 m ceiling whose zones are joined by long links, against the same
  mission with its links flown as survey (``LINK_LANES`` infinite): the independent checker
  passes; the followers close their shape on the links (``share_transit``) and the shape warning
  stays quiet; every UAV's median height over the DEM within 10 % of the height asked, on all
  its rows; the mission shorter, the expected time to detection sooner, the final POS within
  0.01.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.core.model import TRANSECT, TRANSIT, Path2D
from fm2plan.plan import links as L
from tests.flight_checks import check_run
from tests.mountains import make_mountain

runner = CliRunner()
OPEN_CATEGORY_M = 120.0  # the EU's and the US's limit of open flight over the ground


@pytest.mark.parametrize("seed", range(6))
def test_link_runs_are_the_runs_of_links_longer_than_the_length(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(4, 50))
    xy = np.cumsum(rng.normal(0.0, 200.0, (n, 2)), axis=0)
    kind = np.where(rng.random(n) < 0.5, TRANSECT, TRANSIT).astype(np.int8)
    path = Path2D(xy=xy, kind=kind, zone=np.zeros(n, np.int32), lane_spacing_m=100.0)
    min_m = float(rng.uniform(100.0, 600.0))
    want, i = [], 0
    while i < n - 1:
        if kind[i] != TRANSIT:
            i += 1
            continue
        j = i
        while j < n - 1 and kind[j] == TRANSIT:
            j += 1
        if sum(np.hypot(*(xy[k + 1] - xy[k])) for k in range(i, j)) > min_m:
            want.append((i, j))
        i = j
    assert L.link_runs(path, min_m) == want


def _run(tmp_path, name, y):
    out = tmp_path / name
    r = runner.invoke(app, ["run", str(y), "--out", str(out), "-q", "--workers", "1"])
    assert r.exit_code == 0, r.output
    return out, json.loads((out / "report.json").read_text())


def test_a_rugged_mission_flies_its_long_links_as_transits(tmp_path, monkeypatch):
    y = make_mountain(tmp_path, 8, pattern="pos", formats=("geojson", "csv"))
    m = yaml.safe_load(y.read_text())
    h = float(m["flight"]["height_agl_m"])
    out, rep = _run(tmp_path, "links", y)
    with monkeypatch.context() as mp:
        mp.setattr(L, "LINK_LANES", np.inf)
        plain, old = _run(tmp_path, "plain", y)
    res = check_run(y, out)
    assert res["violations"] == []
    for uav, facts in res["uavs"].items():
        assert abs(facts["median_agl_m"] / h - 1.0) <= 0.1, (uav, facts["median_agl_m"])
    followers = [u for u in rep["uavs"] if u["uav"] != "leader"]
    assert followers and all(u["shape_scale"]["share_transit"] > 0.05 for u in followers)
    assert all("share_transit" not in u.get("shape_scale", {}) for u in old["uavs"])
    assert not [w for w in rep["warnings"] if "of its shape" in w]
    end = rep["uavs"][0]["duration_s"]
    assert end < 0.97 * old["uavs"][0]["duration_s"]
    assert rep["pos_curve"]["expected_time_s"] < old["pos_curve"]["expected_time_s"]
    assert rep["pos_curve"]["final_pos"] >= old["pos_curve"]["final_pos"] - 0.01


def test_without_a_ceiling_the_links_keep_under_120_m(tmp_path):
    """The Mount Washington demo under ``pos`` (no ceiling): its long links flown as transits keep
    every UAV at or under the open category's 120 m over the DEM (the independent checker's
    surface), with no warning. Levelled over its valleys they flew 317–351 m, and a follower
    that began a link on a ridge and held that height (the sorties' rim fill) 225 m."""
    configs = Path(__file__).resolve().parent.parent / "configs"
    m = yaml.safe_load((configs / "mount_washington.yaml").read_text())
    m["terrain"]["dem"] = str((configs / m["terrain"]["dem"]).resolve())
    m["probability"]["raster"] = str((configs / m["probability"]["raster"]).resolve())
    m["coverage"]["pattern"] = "pos"
    m["output"] = {"formats": ["geojson", "csv"]}
    y = tmp_path / "mission.yaml"
    y.write_text(yaml.safe_dump(m, sort_keys=False))
    out, rep = _run(tmp_path, "out", y)
    assert "airspace" not in m and rep["envelope"].get("ceiling_agl_m") is None
    assert len(rep["shape"]["links"]) >= 5
    res = check_run(y, out)
    assert res["violations"] == []
    for uav, facts in res["uavs"].items():
        assert facts["max_agl_m"] <= OPEN_CATEGORY_M + 0.5, (uav, facts["max_agl_m"])
    assert rep["warnings"] == []
