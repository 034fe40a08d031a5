"""Under ``coverage.pattern: pos`` a sortie that stepped back a lane end is lengthened again to the
farthest lane end whose sortie, planned, fits the battery (:func:`fm2plan.flight.sorties.extensions`,
:func:`fm2plan.plan.sorties.plan_sorties`).

The step back scales every estimate by the ratio of planned to estimated time measured on the
longer sortie. On a rugged mountain with a site 2 km away and a 30-minute battery, the first
sortie was ended after 1,345 s airborne of 1,440 at the lane end before the one planned over the
budget, where a farther one fits, and the mission took three sorties where two do.

* :func:`extensions` against a loop over the same definition, on random routes.
* A run with the lengthening against the same run without it: it passes the independent
  checker; every sortie's airborne time, from its rows, within the battery budget; the surveys
  still chain over the whole zigzag; fewer sorties, or the first one longer, and a shorter
  mission.
* A sortie that fits with time left is grown on its own ratio of planned to estimated time
  (:func:`fm2plan.flight.sorties.grown_end`): the same checks against the run without it, one
  sortie fewer, a shorter mission and the final POS within 0.01.
* Long lanes are cut in pieces where a sortie may end (:func:`fm2plan.flight.sorties.split_lanes`
  against a loop over its definition); on a canyon's long lanes a sortie ends within one and
  the next resumes there: the same checks against the run with whole lanes, fewer sorties, a
  shorter mission, POS 0.5 sooner and the final POS within 0.01.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.core.model import TRANSECT, TRANSIT, Path2D
from fm2plan.flight import sorties as S
from tests.flight_checks import check_run
from tests.mountains import canyon_from_site, make_mountain

runner = CliRunner()


@pytest.mark.parametrize("seed", range(8))
def test_extensions_are_the_lane_ends_reached_along_lanes_at_least_as_far_as_along_links(seed):
    rng = np.random.default_rng(seed)
    n = 40
    xy = np.cumsum(rng.normal(0.0, 200.0, (n, 2)), axis=0)
    kind = np.where(rng.random(n) < 0.6, TRANSECT, TRANSIT).astype(np.int8)
    path = Path2D(xy=xy, kind=kind, zone=np.ones(n, np.int32), lane_spacing_m=100.0)
    cuts = S.lane_ends(path)
    b, over = int(cuts[2]), int(cuts[-2])
    got = S.extensions(path, cuts, b, over)
    want = []
    for c in cuts:
        if not b < c < over:
            continue
        on = sum(np.hypot(*(xy[j + 1] - xy[j])) for j in range(b, c) if kind[j] == TRANSECT)
        off = sum(np.hypot(*(xy[j + 1] - xy[j])) for j in range(b, c) if kind[j] != TRANSECT)
        if on >= off:
            want.append(int(c))
    assert got.tolist() == want
    assert S.extensions(path, cuts, over, b).tolist() == []


def _rows_by_sortie(path):
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    out = {}
    for r in rows:
        out.setdefault(int(r["sortie"]), []).append(r)
    return out


def _run(tmp_path, name, y):
    out = tmp_path / name
    r = runner.invoke(app, ["run", str(y), "--out", str(out), "-q", "--workers", "1"])
    assert r.exit_code == 0, r.output
    return out


def test_a_sortie_that_stepped_back_is_lengthened_within_the_battery(tmp_path, monkeypatch):
    # seed 11: seed 10's first sortie no longer stepped back once the followers tracked the
    # height asked over their own ground (session 23); seed 11's does (13 → 14 lane ends)
    y, budget = _rugged_sorties(tmp_path, 11)
    longer = _run(tmp_path, "longer", y)
    with monkeypatch.context() as mp:
        mp.setattr(S, "extensions", lambda *a, **k: np.zeros(0, int))
        plain = _run(tmp_path, "plain", y)
    reports = {}
    assert check_run(y, longer)["violations"] == []
    for out in (longer, plain):
        reports[out.name] = _within_battery_and_chained(out, budget)["sorties"]
    new, old = reports["longer"], reports["plain"]
    assert max(s["survey_vertices"][1] for s in new) == max(s["survey_vertices"][1] for s in old)
    first_new = min(new, key=lambda s: s["survey_vertices"][0])
    first_old = min(old, key=lambda s: s["survey_vertices"][0])
    assert first_new["survey_vertices"][1] > first_old["survey_vertices"][1]
    assert len(new) <= len(old)
    assert max(s["end_s"] for s in new) < max(s["end_s"] for s in old)


def test_a_sortie_with_time_left_is_grown_on_its_own_ratio(tmp_path, monkeypatch):
    """A rugged mission whose first sortie ran 22 % over its estimate: the second sortie, its
    lane ends chosen on that ratio, had time left and left its last lane to a third sortie
    (684 s airborne for 75 s of survey). Grown on its own ratio (:func:`S.grown_end`) it
    takes that lane: the same checks as above against the run without the growth, the final
    POS within 0.01, fewer sorties, a shorter mission."""
    y, budget = _rugged_sorties(tmp_path, 9)
    grown = _run(tmp_path, "grown", y)
    with monkeypatch.context() as mp:
        mp.setattr(S, "grown_end", lambda *a, **k: None)
        plain = _run(tmp_path, "plain", y)
    assert check_run(y, grown)["violations"] == []
    reports = {}
    for out in (grown, plain):
        reports[out.name] = _within_battery_and_chained(out, budget)
    new, old = reports["grown"], reports["plain"]
    assert max(s["survey_vertices"][1] for s in new["sorties"]) == max(
        s["survey_vertices"][1] for s in old["sorties"]
    )
    assert len(new["sorties"]) < len(old["sorties"])
    assert max(s["end_s"] for s in new["sorties"]) < max(s["end_s"] for s in old["sorties"])
    assert new["pos_curve"]["final_pos"] >= old["pos_curve"]["final_pos"] - 0.01


def _within_battery_and_chained(out, budget: float) -> dict:
    """The run's report, once checked: the battery from the rows (each sortie's airborne rows,
    not on the ground, every UAV, within ``budget``), and the surveys chained over the zigzag,
    each sortie resuming after the last one's end (no lane skipped: the checker's coverage)."""
    rep = json.loads((out / "report.json").read_text())
    for csv_path in out.glob("*.csv"):
        for k, rows in _rows_by_sortie(csv_path).items():
            air = [float(r["t_s"]) for r in rows if r["phase"] not in ("ground",)]
            assert air[-1] - air[0] <= budget + 1e-6, (out.name, csv_path.name, k, air[-1] - air[0])
    v = [s["survey_vertices"] for s in sorted(rep["sorties"], key=lambda s: s["survey_vertices"][0])]
    assert v[0][0] == 0
    for (_, b), (a, _) in zip(v[:-1], v[1:]):
        assert b <= a
    return rep


def _rugged_sorties(tmp_path, seed: int):
    """A rugged mission (``tests/mountains.py``) from a site 2 km away with a 30-minute battery,
    under ``pos``, and its airborne budget per sortie, seconds."""
    y = make_mountain(tmp_path, seed, launch_km=2.0, endurance_s=1800.0)
    m = yaml.safe_load(y.read_text())
    m["coverage"]["pattern"] = "pos"
    m["output"]["formats"] = ["geojson", "csv"]
    y.write_text(yaml.safe_dump(m, sort_keys=False))
    budget = float(m["flight"]["endurance_s"]) * (1.0 - float(m["flight"].get("reserve", 0.2)))
    return y, budget


@pytest.mark.parametrize("seed", range(6))
def test_split_lanes_cuts_each_long_transect_into_equal_pieces(seed):
    """:func:`S.split_lanes` on random routes and vertex times against a loop over its
    definition: every vertex kept, in order; each transect flown in ``dt`` seconds cut into
    ``ceil(dt / piece_s)`` pieces of equal length on it, of its kind and zone; links whole; the
    same polyline; every old lane end still a lane end, and every cut one too."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(5, 40))
    xy = np.cumsum(rng.normal(0.0, 300.0, (n, 2)), axis=0)
    kind = np.where(rng.random(n) < 0.6, TRANSECT, TRANSIT).astype(np.int8)
    zone = rng.integers(0, 4, n).astype(np.int32)
    path = Path2D(xy=xy, kind=kind, zone=zone, lane_spacing_m=100.0)
    t = np.concatenate([[0.0], np.cumsum(rng.gamma(1.0, 100.0, n - 1))])
    piece = 60.0
    got = S.split_lanes(path, t, piece)
    want_xy, want_kind, want_zone, old_at = [], [], [], []
    for i in range(n - 1):
        old_at.append(len(want_xy))
        k = math.ceil((t[i + 1] - t[i]) / piece) if kind[i] == TRANSECT else 1
        for j in range(k):
            want_xy.append(xy[i] + (j / k) * (xy[i + 1] - xy[i]))
            want_kind.append(kind[i])
            want_zone.append(zone[i])
    old_at.append(len(want_xy))
    want_xy.append(xy[-1])
    want_kind.append(kind[-1])
    want_zone.append(zone[-1])
    np.testing.assert_allclose(got.xy, np.array(want_xy), atol=1e-9)
    assert got.kind.tolist() == want_kind and got.zone.tolist() == want_zone
    assert got.kind.dtype == kind.dtype and got.lane_spacing_m == path.lane_spacing_m
    seg = lambda p: np.hypot(*np.diff(p, axis=0).T).sum()  # noqa: E731
    assert seg(got.xy) == pytest.approx(seg(xy))
    new_ends = set(S.lane_ends(got).tolist())
    assert {old_at[int(c)] for c in S.lane_ends(path)} <= new_ends
    cut = {i for i in range(1, len(want_xy) - 1) if i not in old_at and want_kind[i - 1] == TRANSECT}
    assert cut <= new_ends


def test_a_sortie_may_end_within_a_long_lane(tmp_path, monkeypatch):
    """A pyramid over a canyon from a site 2 km away with a 30-minute battery: canyon 41's lanes
    took up to 660 s of survey, so ending sorties at lane ends only left a first sortie of one
    lane in 986 s of the 1,440 s budget (this test now flies canyon 58). With the lanes cut in
    pieces (:data:`S.RESUME_PIECE_S`) a sortie ends within a lane and the next one resumes at
    that vertex; against the same mission
    with whole lanes: the independent checker passes, every sortie within the battery on its
    rows, the surveys chained, fewer sorties, a shorter mission, POS 0.5 sooner, and the final
    POS within 0.01."""
    # canyon 58: canyon 41's sorties all end at lane ends since the followers track the height
    # asked over their own ground (session 23; pieces still save it a sortie, 5 against 6)
    y = canyon_from_site(tmp_path, seed=58)
    m = yaml.safe_load(y.read_text())
    budget = float(m["flight"]["endurance_s"]) * (1.0 - float(m["flight"].get("reserve", 0.2)))
    pieces = _run(tmp_path, "pieces", y)
    with monkeypatch.context() as mp:
        mp.setattr(S, "RESUME_PIECE_S", math.inf)
        whole = _run(tmp_path, "whole", y)
    assert check_run(y, pieces)["violations"] == []
    new, old = (_within_battery_and_chained(out, budget) for out in (pieces, whole))
    ranges = [tuple(s["survey_vertices"]) for s in new["sorties"]]
    # a sortie ends where another resumes: within a lane
    assert {b for _, b in ranges} & {a for a, _ in ranges}, ranges
    assert len(new["sorties"]) < len(old["sorties"])
    assert max(s["end_s"] for s in new["sorties"]) < max(s["end_s"] for s in old["sorties"])
    assert new["pos_curve"]["t50_s"] < old["pos_curve"]["t50_s"]
    assert new["pos_curve"]["final_pos"] >= old["pos_curve"]["final_pos"] - 0.01
