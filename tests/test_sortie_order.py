"""Under ``coverage.pattern: pos`` the sorties from one site are flown in decreasing probability
found per second (:func:`fm2plan.flight.sorties.blackwell_order`).

The zigzag's order is chosen before the survey is cut into sorties: on a rugged mountain with a
site 2 km away the fourth sortie found twice as much per second as the third (0.087 then 0.165
of the probability per hour), and on the two-team Mount Washington mission the south-east
team's first sortie found 0.135 and its second 0.192, so that the plan reached 0.51 of the
definite-range limit at a quarter of its time (0.63 in that order).

* The order against brute force: with sorties that search apart, the greedy order is the
  permutation of least expected time to detection (Smith's rule), and near ties keep the
  planned order.
* The run's rows against the independent Monte-Carlo evaluator (tests/mc_pos.py): the share of
  the targets each sortie finds per second of its turn never rises by more than the tolerance.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.flight.sorties import RATE_TOL, blackwell_order
from tests.flight_checks import check_run, read_track
from tests.mc_pos import evaluate
from tests.mountains import make_mountain

runner = CliRunner()


def _expected_start_cost(order, mass, cost) -> float:
    """Σ mass_k x (the time sortie k starts): the expected time to detection up to a constant
    (each sortie's own time to its finds does not depend on the order)."""
    t, e = 0.0, 0.0
    for k in order:
        e += mass[k] * t
        t += cost[k]
    return e


@pytest.mark.parametrize("seed", range(6))
def test_apart_sorties_are_ordered_as_brute_force_finds_best(seed):
    rng = np.random.default_rng(seed)
    n = 5
    prob = rng.random((n, 8))
    prob /= prob.sum()
    pods = []
    for k in range(n):  # sortie k searches row k of the grid only
        p = np.zeros((n, 8))
        p[k] = rng.uniform(0.2, 1.0, 8)
        pods.append(p)
    air = rng.uniform(300.0, 1500.0, n)
    ta = 600.0
    mass = [float((prob * p).sum()) for p in pods]
    cost = air + ta
    order = blackwell_order(pods, prob, air, ta, tol=0.0)
    best = min(_expected_start_cost(o, mass, cost) for o in itertools.permutations(range(n)))
    assert _expected_start_cost(order, mass, cost) == pytest.approx(best, rel=1e-12)
    assert sorted(order.tolist()) == list(range(n))


def test_a_sortie_overtakes_only_beyond_the_tolerance():
    prob = np.full((2, 1), 0.5)
    pods = [np.array([[1.0], [0.0]]), np.array([[0.0], [1.0]])]
    air = np.array([1000.0, 1000.0])
    near = [pods[0], (1.0 + 0.5 * RATE_TOL) * pods[1]]
    assert blackwell_order(near, prob, air, 0.0).tolist() == [0, 1]  # a near tie: as planned
    far = [pods[0], np.minimum(1.0, (1.0 + 2.0 * RATE_TOL) * pods[1])]
    far[0] = far[0] / (1.0 + 2.0 * RATE_TOL)
    assert blackwell_order(far, prob, air, 0.0).tolist() == [1, 0]


def test_overlapping_sorties_count_what_is_left():
    """The second sortie re-sweeps the first's ground: after the first it finds nothing, so the
    third, slower but on new ground, goes before it."""
    prob = np.array([[0.6], [0.4]])
    pods = [np.array([[1.0], [0.0]]), np.array([[1.0], [0.0]]), np.array([[0.0], [1.0]])]
    order = blackwell_order(pods, prob, [1000.0, 1000.0, 1500.0], 0.0)
    assert order.tolist() == [0, 2, 1]


def test_the_sorties_of_a_mountain_run_find_less_per_second_one_after_the_other(tmp_path):
    y = make_mountain(
        tmp_path, 2, launch_km=2.0, endurance_s=1500.0, pattern="pos", formats=("geojson", "csv")
    )
    m = yaml.safe_load(y.read_text())
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(y), "--out", str(out), "-q", "--workers", "1"])
    assert r.exit_code == 0, r.output
    assert check_run(y, out)["violations"] == []
    lead = read_track(out / "leader.csv")
    so = np.array([int(s) for s in _column(out / "leader.csv", "sortie")])
    assert so.max() >= 3  # the case: several sorties from one site (4 before the stub-turn rule)
    res = evaluate(y, out, n=8000, seed=2)
    first = np.asarray(res["first"], float)
    ta = float(m["flight"].get("turnaround_s", 0.0))
    rates, noise = [], []
    for k in range(1, so.max() + 1):
        t = lead["t_s"][so == k]
        found = float(np.mean((first >= t[0]) & (first <= t[-1])))
        turn = t[-1] - t[0] + ta
        rates.append(found / turn)
        noise.append(3.0 * np.sqrt(found * (1.0 - found) / first.size) / turn)  # 3 sigma of the draw
    assert rates[0] > 0.0
    for k in range(len(rates) - 1):  # in the zigzag's order: 0.165 / h after 0.087 / h
        assert rates[k + 1] <= (1.0 + RATE_TOL) * rates[k] + noise[k + 1], np.round(np.array(rates) * 3600, 3)


def _column(path, name):
    import csv

    with open(path, newline="") as fh:
        return [row[name] for row in csv.DictReader(fh)]
