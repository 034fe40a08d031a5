"""Sectors balanced on the probability rate (``balance="rate"``, ``coverage.pattern: pos`` with
teams): checked on the sectors' own POA and estimated times (each sector's own zigzag timed),
against the time-balanced split of the same zones."""

from __future__ import annotations

import numpy as np
import pytest

from fm2plan.coverage.sectors import split_sectors
from fm2plan.coverage.sectors.rate import RATE_SLACK, bin_mass, rate_costs
from tests.test_sectors import _mission, check_tiling


@pytest.fixture(scope="module")
def lopsided(tmp_path_factory):
    """One long zone, its probability piled at the west end: a narrow heavy Gaussian inside a
    broad light one."""
    comps = [
        ((-2500.0, 0.0), (700.0, 450.0), 0.0, 0.7),
        ((0.0, 0.0), (3200.0, 600.0), 0.0, 0.3),
    ]
    z = _mission(tmp_path_factory.mktemp("lopsided"), "lopsided", comps, cell_m=40, lane_spacing_m=200)
    assert len(z[0].zones) == 1
    return z


def _rates(sectors):
    return np.array([s.poa / s.estimated_s for s in sectors])


@pytest.mark.parametrize("k", [2, 3])
def test_rate_balance_evens_the_teams_probability_per_second(lopsided, k):
    zones, prob, lane = lopsided
    kw = {"lane_spacing_m": lane, "cruise_mps": 12.0, "gap_m": 0.5 * lane}
    by_time = split_sectors(zones, prob, k, **kw)
    by_rate = split_sectors(zones, prob, k, balance="rate", **kw)
    check_tiling(zones, by_time, k)
    check_tiling(zones, by_rate, k)
    rt, rr = _rates(by_time), _rates(by_rate)
    spread_t, spread_r = rt.max() / rt.min(), rr.max() / rr.min()
    assert spread_t > 1.5  # the time split leaves one team far slower at finding
    # kept only when the teams' Σ POA × time (the expected time to detection of even rises,
    # here from each sector's own zigzag timed) is not worse; else the time split is kept
    cost_t = sum(s.poa * s.estimated_s for s in by_time)
    cost_r = sum(s.poa * s.estimated_s for s in by_rate)
    assert cost_r <= cost_t * 1.02, (cost_t, cost_r)
    same = all(np.array_equal(a.zones.labels > 0, b.zones.labels > 0) for a, b in zip(by_time, by_rate))
    if k == 2:  # here the rate split is taken, and evens the rates
        assert not same
    if not same:
        assert spread_r < 0.9 * spread_t, (spread_t, spread_r)
    # not bought with a much later end
    mt = max(s.estimated_s for s in by_time)
    mr = max(s.estimated_s for s in by_rate)
    assert mr <= mt * (1 + RATE_SLACK) * 1.05
    # the POA is the zones', however split
    assert sum(s.poa for s in by_rate) == pytest.approx(sum(s.poa for s in by_time))


def test_rate_costs_are_time_per_fair_share_within_the_cap():
    rng = np.random.default_rng(4)
    n = 7
    mass = rng.random(n)
    C = np.full((1, n + 1, n + 1), np.inf)
    for i in range(n):
        for j in range(i + 1, n + 1):
            C[0, i, j] = 100.0 * (j - i) + rng.random()
    cap = 350.0
    R = rate_costs(C, mass, 2, cap)
    fair = mass.sum() / 2
    for i in range(n):
        for j in range(n + 1):
            if j > i and C[0, i, j] <= cap:
                assert R[0, i, j] == pytest.approx(C[0, i, j] * fair / mass[i:j].sum())
            else:
                assert R[0, i, j] == np.inf


def test_bin_mass_sums_to_the_zones_probability(lopsided):
    from fm2plan.coverage.sectors.estimate import TeamTimeModel
    from fm2plan.coverage.sectors.partition import chain, orientations, zone_orders
    from fm2plan.coverage.sectors.slots import zone_dist, zone_slots

    zones, prob, lane = lopsided
    model = TeamTimeModel.make(lane, 12.0, None, 0.0, 0.0, 0.0, None)
    slots = [zone_slots(zones, prob, z, model) for z in zones.zones]
    zd = zone_dist(slots)
    order = zone_orders(zd)[0]
    ch = chain(order, orientations(order, slots), slots, zd, [None], 1)
    m = bin_mass(ch, slots, prob)
    assert m.sum() == pytest.approx(prob[zones.labels > 0].sum())
    assert (m >= 0).all() and m.max() > 3 * np.median(m)  # the heavy end


def test_the_operations_report_gives_each_teams_rate_as_the_rows_show(tmp_path):
    """``pattern: pos`` with two teams: the operation's ``search`` per team (η at four shares,
    the time to half its final POS) and the spread of those times; each team's time to half
    its POS agrees with the independent Monte-Carlo of its own CSV rows (tests/mc_pos.py)."""
    import json

    import yaml
    from typer.testing import CliRunner

    from fm2plan.cli import app
    from tests.mc_pos import detection_times, draw_targets, swath_width_m
    from tests.scenarios import make_scenario

    path = make_scenario(tmp_path, 11, kind="ridged", vehicle="multirotor", shape="leader-only")
    m = yaml.safe_load(path.read_text())
    m["output"]["formats"] = ["geojson", "csv"]
    m.setdefault("coverage", {})["pattern"] = "pos"
    m["teams"] = {"count": 2}
    path.write_text(yaml.safe_dump(m, sort_keys=False))
    out = tmp_path / "out"
    r = CliRunner().invoke(app, ["run", str(path), "--out", str(out), "-q", "--workers", "1"])
    assert r.exit_code == 0, r.output
    rep = json.loads((out / "report.json").read_text())
    op = rep["search"]
    assert set(op["eta"]) == {"25%", "50%", "75%", "100%"}
    assert all(v is None or 0 < v <= 1.0 + 1e-6 for v in op["eta"].values())
    targets = draw_targets(path, 8000, rep["crs"], seed=5)
    w = swath_width_m(path)
    halves = []
    for k, team in enumerate(rep["teams"], start=1):
        s = team["search"]
        assert set(s["eta"]) == set(op["eta"]) and s["final_pos"] <= op["final_pos"] + 1e-9
        first = detection_times(targets, out / f"team-{k}", w)
        found = np.sort(first[np.isfinite(first)])
        mc_half = float(found[len(found) // 2])  # half of what the team finds
        assert s["t_half_s"] == pytest.approx(mc_half, rel=0.15, abs=0.03 * team["duration_s"])
        halves.append(s["t_half_s"])
    assert op["teams_t_half_spread"] == pytest.approx(max(halves) / min(halves))
