"""``coverage.budget_s``: Stone's allocation of a survey time among the zones (pattern ``pos``).

Checked against an independent water-filling of the exponential law's optimum (a sort, not a
bisection: SEARCH.md), against the planned route's own lanes (the budget met), and with the
independent Monte-Carlo detection of tests/mc_pos.py (POS at the budget not below uniform lanes
for the same time).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.core.model import TRANSECT
from fm2plan.coverage.budget import fit_budget, stone_allocation, stone_lambda
from fm2plan.coverage.fit import from_gaussians, mixture_grid
from fm2plan.coverage.patterns.pos import pos_route
from fm2plan.coverage.zones import skeleton
from fm2plan.errors import MissionError
from fm2plan.mission import parse_mission
from tests.flight_checks import check_run
from tests.mc_pos import detection_times, draw_targets
from tests.test_zigzag import GRID

runner = CliRunner()

# three zones of unequal weight and size: a budget that leaves the lightest one out
MIX = from_gaussians(
    [[800, 900], [3000, 1000], [1900, 3000]],
    [[300, 100], [250, 110], [280, 90]],
    [10, 60, 135],
    [0.6, 0.3, 0.1],
)


def _water_fill(area: np.ndarray, poa: np.ndarray, effort: float) -> float:
    """λ of the exponential law's optimum by a sort: with the ``j`` densest zones active,
    ``ln λ = (Σ A_i ln d_i − Z) / Σ A_i``, the ``j`` whose λ lies between the ``j``-th and the
    next density."""
    d = poa / area
    order = np.argsort(-d)
    for j in range(1, len(d) + 1):
        top = order[:j]
        loglam = (np.sum(area[top] * np.log(d[top])) - effort) / np.sum(area[top])
        nxt = d[order[j]] if j < len(d) else 0.0
        if math.exp(loglam) >= nxt:
            return math.exp(loglam)
    raise AssertionError("no λ")


def _zones():
    prob = mixture_grid(MIX, GRID)
    return skeleton(MIX, GRID, mass=0.8), prob


@pytest.mark.parametrize("budget_s", [300.0, 900.0, 4000.0])
def test_stone_allocation_matches_the_water_filling_optimum(budget_s):
    zs, prob = _zones()
    W, v = 80.0, 10.0
    al = stone_allocation(zs, prob, width_m=W, speed_mps=v, budget_s=budget_s)
    labels = zs.labels
    total = prob[labels > 0].sum()
    area = np.array([z.area_m2 for z in zs.zones])
    poa = np.array([prob[labels == z.label].sum() / total for z in zs.zones])
    lam = _water_fill(area, poa, W * v * budget_s)
    assert al.lam == pytest.approx(lam, rel=1e-9)
    for ze, a, p in zip(al.zones, area, poa):
        c = max(math.log(p / a / lam), 0.0)  # the optimal effort density ln(p/λ)/W, times W
        assert ze.coverage == pytest.approx(c, rel=1e-7, abs=1e-12)
        if c > 0:
            assert ze.spacing_m == pytest.approx(W / c, rel=1e-7)
            # the marginal detection rate is λ wherever effort goes
            assert p / a * math.exp(-ze.coverage) == pytest.approx(lam, rel=1e-7)
        else:
            assert ze.spacing_m is None and p / a <= lam * (1 + 1e-9)
    # the effort is the budget's
    assert sum(ze.area_m2 * ze.coverage for ze in al.zones) == pytest.approx(W * v * budget_s, rel=1e-9)
    assert al.time_s == pytest.approx(budget_s, rel=1e-9)
    if budget_s == 300.0:
        assert sum(ze.coverage > 0 for ze in al.zones) < len(al.zones)  # the budget leaves one out


def test_stone_lambda_of_one_zone_is_closed_form():
    # one zone: Z = A ln(d/λ)  =>  λ = d exp(-Z/A)
    assert stone_lambda([2.0e6], [0.7], 3.0e6) == pytest.approx(0.7 / 2.0e6 * math.exp(-1.5), rel=1e-10)


@pytest.mark.parametrize("budget_s", [500.0, 1500.0])
def test_the_routes_lanes_take_the_budget(budget_s):
    """The fitted allocation flown by the pos pattern: its lanes (TRANSECT segments) at cruise
    speed take the budget, within 5 %; more budget, never sparser lanes."""
    zs, prob = _zones()
    W, v, ta = 80.0, 10.0, 40.0
    al = fit_budget(zs, prob, width_m=W, speed_mps=v, budget_s=budget_s, turnaround_m=ta, min_spacing_m=20.0)
    path = pos_route(zs, lane_spacing_m=W, prob=prob, turnaround_m=ta, zone_spacing=al.spacing())
    seg = np.linalg.norm(np.diff(path.xy, axis=0), axis=1)
    survey = seg[path.kind[:-1] == TRANSECT].sum() / v
    assert survey == pytest.approx(budget_s, rel=0.05)
    flown = set(np.unique(path.zone[path.kind == TRANSECT])) - {0}
    assert flown == set(al.spacing())
    big = fit_budget(zs, prob, width_m=W, speed_mps=v, budget_s=2 * budget_s, turnaround_m=ta)
    for lab, s in al.spacing().items():
        assert big.spacing()[lab] <= s * (1 + 1e-9)


TWO_ZONES = """\
name: budget
seed: 5
terrain: {{flat: 0.0, cell_m: 20, margin_m: 400}}
probability:
  gaussians:
    components:
      - {{mean: [-71.300, 44.270], sigma_m: [160, 120], weight: 0.2}}
      - {{mean: [-71.270, 44.270], sigma_m: [160, 120], weight: 0.8}}
area: {{mass: 0.85}}
coverage: {{lane_spacing_m: {spacing}, turnaround_m: 40, start: [-71.312, 44.270], pattern: pos{budget}}}
flight: {{height_agl_m: 50, min_agl_m: 25, max_speed_mps: 10}}
smoothing: {{tube_radius_m: 30, saturation_m: 20}}
formation: {{shape: leader-only}}
output: {{dir: out-{name}, formats: [geojson, csv]}}
"""


def _uniform_spacing(mission_path: Path, budget_s: float, speed: float, turnaround: float) -> float:
    """The one spacing at which the pos pattern's lanes over all the mission's zones take
    ``budget_s`` (bisection on the lane model of the budget's fit)."""
    from fm2plan.coverage.budget import survey_length_m
    from fm2plan.mission import load_mission
    from fm2plan.plan.team import run

    res = run(load_mission(mission_path), until="skeleton")
    zs, prob = res.zones, res.prob
    lo, hi = 20.0, 5000.0
    for _ in range(40):
        s = math.sqrt(lo * hi)
        t = survey_length_m(zs, prob, {z.label: s for z in zs.zones}, width_m=s, turnaround_m=turnaround)
        lo, hi = (s, hi) if t / speed > budget_s else (lo, s)
    return math.sqrt(lo * hi)


def test_pos_at_the_budget_beats_uniform_lanes_for_the_same_time(tmp_path):
    """Stone's allocation against the same sensor on lanes of one spacing over every zone whose
    survey takes as long, both in the pos order: the independent Monte-Carlo POS
    (tests/mc_pos.py, definite range of the 80 m sensor) at the end of the budget is higher;
    the report's budget is met by the planned survey."""
    W, B, v = 80.0, 400.0, 10.0
    m = tmp_path / "stone.yaml"
    m.write_text(TWO_ZONES.format(spacing=W, budget=f", budget_s: {B}", name="stone"))
    r = runner.invoke(app, ["run", str(m), "-q", "--overwrite"])
    assert r.exit_code == 0, r.output
    out = tmp_path / "out-stone"
    assert check_run(m, out)["violations"] == []
    rep = json.loads((out / "report.json").read_text())
    alloc = rep["allocation"]
    assert alloc["budget"]["survey_s"] == pytest.approx(B, rel=0.05)
    rows = {z["label"]: z for z in alloc["zones"]}
    heavy = max(rows.values(), key=lambda z: z["poa"])
    light = min(rows.values(), key=lambda z: z["poa"])
    assert heavy["spacing_m"] is not None and heavy["expected_pos"] > 0
    assert light["spacing_m"] is None  # the budget goes to the likely zone
    uniform = _uniform_spacing(m, B, v, 40.0)
    assert uniform > W  # the budget is short of covering everything
    u = tmp_path / "uniform.yaml"
    u.write_text(TWO_ZONES.format(spacing=round(uniform, 1), budget="", name="uniform"))
    r = runner.invoke(app, ["run", str(u), "-q", "--overwrite"])
    assert r.exit_code == 0, r.output
    uout = tmp_path / "out-uniform"
    targets = draw_targets(m, 8000, rep["crs"], seed=3)
    t_stone = detection_times(targets, out, W)
    t_uni = detection_times(targets, uout, W)  # the same 80 m sensor on the uniform lanes
    pos_stone, pos_uni = float(np.isfinite(t_stone).mean()), float(np.isfinite(t_uni).mean())
    assert pos_stone >= pos_uni + 0.02, (pos_stone, pos_uni)


def test_the_budget_is_read_only_with_the_pos_pattern(tmp_path):
    (tmp_path / "dem.tif").write_bytes(b"placeholder")
    data = {
        "name": "budget",
        "terrain": {"dem": "dem.tif", "cell_m": 20},
        "probability": {"gaussians": {"components": [{"mean": [-71.3, 44.27], "sigma_m": [300, 200]}]}},
        "coverage": {"pattern": "pos", "budget_s": 1200},
    }
    assert parse_mission(data, tmp_path).coverage.budget_s == 1200.0
    # pos is the default pattern: a budget alone is read
    assert parse_mission({**data, "coverage": {"budget_s": 900}}, tmp_path).coverage.budget_s == 900.0
    bads = ({"pattern": "paper", "budget_s": 1200}, {"pattern": "pos", "budget_s": 0})
    for bad in bads:
        with pytest.raises(MissionError) as e:
            parse_mission({**data, "coverage": bad}, tmp_path)
        assert e.value.where == "coverage.budget_s"
    del data["coverage"]["budget_s"]
    assert parse_mission(data, tmp_path).coverage.budget_s is None


def test_a_bad_budget_is_one_line_and_nothing_written(tmp_path: Path):
    m = tmp_path / "bad.yaml"
    m.write_text(TWO_ZONES.format(spacing=80, budget=", budget_s: -5", name="bad"))
    r = runner.invoke(app, ["run", str(m), "-q"])
    assert r.exit_code == 1
    assert "coverage.budget_s" in r.output and "Traceback" not in r.output
    assert not (tmp_path / "out-bad").exists()


def test_definite_range_covers_the_densest_zones_whole_first():
    """Definite range (POD = min(c, 1)): every zone denser than the one the budget ends in is
    covered once (lanes W apart), that one gets the rest, the others nothing."""
    zs, prob = _zones()
    W, v, B = 80.0, 10.0, 700.0
    al = stone_allocation(zs, prob, width_m=W, speed_mps=v, budget_s=B, law="definite")
    dens = {ze.label: ze.poa / ze.area_m2 for ze in al.zones}
    cov = {ze.label: ze.coverage for ze in al.zones}
    order = sorted(dens, key=dens.get, reverse=True)
    left = W * v * B
    for lab in order:
        ze = next(z for z in al.zones if z.label == lab)
        want = min(1.0, max(left, 0.0) / ze.area_m2)
        assert cov[lab] == pytest.approx(want, rel=1e-9, abs=1e-12)
        assert ze.pod == pytest.approx(min(want, 1.0))
        left -= want * ze.area_m2
    assert 0 < sum(c < 1 for c in cov.values()) < len(cov)  # the budget ends inside the zones
    assert sum(ze.area_m2 * ze.coverage for ze in al.zones) == pytest.approx(W * v * B, rel=1e-9)
