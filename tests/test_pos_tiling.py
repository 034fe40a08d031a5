"""Under ``coverage.pattern: pos`` the followers abreast tile the ground beside the leader's swath
(``formation(tiling=True)``): over rugged mountains (tests/mountains.py, 90 m DEMs) each keeps its
whole slot wherever that slot is legal, at its own height over its own ground.

Before, a follower strayed at most ``height_agl_m`` from the rigid shape's altitude and shrank
toward the leader by the paper's gray level: on these slopes the shape flew below 0.8 of itself
17–45 % of the time, and every shrink opened a gap between two lanes' swaths (on the sorties demo
the plan found 0.882 where the paper's finds 0.911; with whole slots 0.908).

Measured on the CSV rows only: each follower's horizontal distance to the leader at the same
instant against its slot's (the offsets of ``report.json``), its height over the DEM
(:func:`tests.flight_checks.check_run`, rasterio), and the probability of the independent
Monte-Carlo evaluator (tests/mc_pos.py).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from tests.flight_checks import check_run, read_track
from tests.mc_pos import evaluate
from tests.mountains import plan_mountain


def _flown_scale_share(out, low=0.8) -> dict:
    """Per follower: the share of the airborne time its distance to the leader is below ``low``
    of its slot's horizontal offset (rows at the leader's instants)."""
    rep = json.loads((out / "report.json").read_text())
    lead = read_track(out / "leader.csv")
    got = {}
    for u in rep["uavs"]:
        if u["uav"] == "leader":
            continue
        tr = read_track(out / f"{u['uav']}.csv")
        assert np.array_equal(tr["t_s"], lead["t_s"])  # the formation's common clock
        d = np.hypot(tr["x_m"] - lead["x_m"], tr["y_m"] - lead["y_m"])
        nominal = u["shape_scale"]["nominal_m"]
        dt = np.diff(lead["t_s"])
        below = (d[:-1] < low * nominal) & (d[1:] < low * nominal)
        got[u["uav"]] = float(dt[below].sum() / dt.sum())
    return got


@pytest.mark.parametrize("seed", [3, 9])
def test_followers_abreast_keep_their_whole_slots_over_mountains(tmp_path, seed):
    path, out = plan_mountain(tmp_path, seed, "pos")
    res = check_run(path, out)
    assert res["violations"] == []  # height over the DEM, envelope, separation, ceiling
    share = _flown_scale_share(out)
    assert max(share.values()) <= 0.1, share  # 0.17–0.45 with the paper's shrink
    h = yaml.safe_load(path.read_text())["flight"]["height_agl_m"]
    med = {u: f["median_agl_m"] for u, f in res["uavs"].items()}
    assert all(abs(v - h) <= 0.1 * h for v in med.values()), med
    got = evaluate(path, out, n=6000, seed=seed, times=False)["pos"]
    p_path, p_out = plan_mountain(tmp_path, seed, "paper")
    ref = evaluate(p_path, p_out, n=6000, seed=seed, times=False)["pos"]
    assert got >= ref - 0.02, (got, ref)  # the whole plan finds as much as the paper's
