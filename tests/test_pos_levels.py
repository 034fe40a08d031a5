"""``coverage.pattern: pos`` flies the zones' dense cores first and their periphery later.

Two measures that do not use the planner's own probability bookkeeping: the ground the lanes'
sweeps cover (a shapely union of the 2D route's lanes buffered by half their spacing, against the
zone cells' probability), and the independent Monte-Carlo POS of tests/mc_pos.py on the runs'
CSV rows.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.core.model import TRANSECT
from fm2plan.coverage.patterns import base
from fm2plan.coverage.patterns.pos import LEVEL_CHOICES, LEVELS, level_pieces, pos_route
from fm2plan.coverage.patterns.zigzag import zone_transects
from fm2plan.mission import load_mission
from tests.flight_checks import check_run
from tests.mc_pos import evaluate

runner = CliRunner()

# one wide zone of two unequal bumps, the launch point off its low end
MISSION = """\
name: levels
seed: 3
terrain: {{flat: 0.0, cell_m: 20, margin_m: 400}}
probability:
  gaussians:
    components:
      - {{mean: [-71.300, 44.270], sigma_m: [700, 450], angle_deg: 20, weight: 0.6}}
      - {{mean: [-71.284, 44.274], sigma_m: [450, 350], weight: 0.4}}
area: {{mass: 0.9}}
coverage: {{lane_spacing_m: 100, start: [-71.322, 44.262], pattern: pos}}
flight: {{height_agl_m: 50, min_agl_m: 25, max_speed_mps: 12}}
smoothing: {{tube_radius_m: 30, saturation_m: 20}}
formation: {{shape: leader-only}}
output: {{dir: {out}, formats: [geojson, csv]}}
"""


def _mission(tmp_path, out="out"):
    p = tmp_path / f"{out}.yaml"
    p.write_text(MISSION.format(out=out))
    return p


def _swept(path, width):
    from shapely.geometry import LineString
    from shapely.ops import unary_union

    xy, k = path.xy, path.kind
    lanes = [LineString(xy[i : i + 2]) for i in np.flatnonzero(k[:-1] == TRANSECT)]
    return unary_union([ln.buffer(width / 2, cap_style="flat") for ln in lanes])


def _covered(area, zones, prob) -> float:
    from shapely import contains_xy

    ii, jj = np.nonzero(zones.labels > 0)
    x, y = zones.grid.ij_to_xy(ii, jj)
    inside = contains_xy(area, x, y)
    return float(prob[ii, jj][inside].sum() / prob[ii, jj].sum())


@pytest.fixture(scope="module")
def staged(tmp_path_factory):
    from fm2plan.plan.team import load_inputs, run

    tmp = tmp_path_factory.mktemp("levels")
    m = load_mission(_mission(tmp))
    whole = run(m, until="zigzag", inputs=load_inputs(m))
    return m, whole


def test_the_pieces_sweep_what_the_whole_zones_sweep(staged):
    """Cut at the density levels, the lanes' sweeps still cover the zones' probability (the
    strips' passes included), and the first level's pieces hold the densest ground."""
    m, whole = staged
    zones, prob = whole.zones, whole.prob
    w = whole.zigzag.lane_spacing_m
    cut = pos_route(zones, lane_spacing_m=w, prob=prob, levels=LEVELS)
    flat = pos_route(zones, lane_spacing_m=w, prob=prob, levels=())
    c_cut = _covered(_swept(cut, w), zones, prob)
    c_flat = _covered(_swept(flat, w), zones, prob)
    assert c_flat > 0.97, c_flat
    assert c_cut >= c_flat - 0.005, (c_cut, c_flat)
    # the first level: the cells above its density hold LEVELS[0] of the zones' mass; its pieces'
    # sweeps, a smaller area than the zones', hold at least that much
    labels, trs = zone_transects(zones, w)
    pieces = level_pieces(zones, labels, trs, prob, levels=LEVELS, pass_width_m=w)
    core = [pc for pc in pieces if pc.level == 0]
    assert core and all(pc.level in (0, 1) for pc in pieces)
    from shapely.geometry import LineString
    from shapely.ops import unary_union

    area = unary_union([LineString(u).buffer(w / 2, cap_style="flat") for pc in core for u in pc.units])
    assert _covered(area, zones, prob) >= LEVELS[0] - 0.02
    zone_area = float((zones.labels > 0).sum()) * zones.grid.cell_area
    assert area.area < 0.75 * zone_area


def test_the_densest_first_finds_more_at_a_quarter_of_the_time(tmp_path, monkeypatch):
    """The independent Monte-Carlo POS: at a quarter and half of the whole-zone plan's duration
    the density-first plan (one cut, at :data:`LEVELS`) has found more, and its final POS is the
    same within 0.02. The default plan (the cut of :data:`LEVEL_CHOICES` of least modelled
    expected detection time) finds the target no later on average, over the same targets, than
    the one cut or the whole zones."""
    assert LEVEL_CHOICES[0] == LEVELS  # the reference cut the others must beat
    runs = {}
    for name, pattern in (
        ("cut", base.PosPattern(levels=LEVELS)),
        ("whole", base.PosPattern(levels=())),
        ("auto", base.PosPattern()),
    ):
        monkeypatch.setitem(base.PATTERNS, "pos", pattern)
        m = _mission(tmp_path, out=f"out-{name}")
        r = runner.invoke(app, ["run", str(m), "-q", "--overwrite", "--workers", "1"])
        assert r.exit_code == 0, r.output
        out = tmp_path / f"out-{name}"
        assert check_run(m, out)["violations"] == []
        runs[name] = evaluate(m, out, n=6000, seed=4)
        _check_allocation(json.loads((out / "report.json").read_text()))
    T = runs["whole"]["end_s"]
    for share in (0.25, 0.5):
        a = float((runs["whole"]["first"] <= share * T).mean())
        b = float((runs["cut"]["first"] <= share * T).mean())
        assert b >= a + 0.05, (share, a, b)
    assert runs["cut"]["pos"] >= runs["whole"]["pos"] - 0.02
    assert runs["auto"]["pos"] >= runs["whole"]["pos"] - 0.02
    # expected time to detection up to the whole-zone plan's end (a target not found by then
    # counts that long): the same targets for all three plans, so the comparison is paired
    e = {k: float(np.minimum(np.asarray(r["first"], float), T).mean()) for k, r in runs.items()}
    assert e["auto"] <= e["cut"] + 0.005 * T and e["cut"] < e["whole"], e


def _check_allocation(rep: dict) -> None:
    """The report names the pattern, and its zones' POS add up to the formation's coverage POS
    (computed apart, over the union of the UAVs' swaths); effort is the swath times the track."""
    assert rep["coverage"]["pattern"] == "pos"
    al = rep["allocation"]
    assert al["pattern"] == "pos" and al["lane_spacing_m"] > 0
    zs = al["zones"]
    assert [z["label"] for z in zs] == [z["label"] for z in rep["zones"]]
    # one UAV: the coverage scores the smoothed path, the allocation the timed track's rows
    cov = rep["coverage"].get("formation") or rep["coverage"]
    exact = "formation" in rep["coverage"]
    assert sum(z["pos"] for z in zs) == pytest.approx(cov["pos"], abs=1e-9 if exact else 1e-3)
    for z, zone in zip(zs, rep["zones"]):
        assert z["poa"] == pytest.approx(zone["poa"], rel=1e-4)
        assert 0.0 <= z["pod"] <= 1.0 and z["pos"] == pytest.approx(z["poa"] * z["pod"])
        assert z["coverage"] == pytest.approx(z["effort_m2"] / zone["area_m2"])
    # one UAV: its effort over all zones is at most its track length times the swath
    length = sum(u["length_m"] for u in rep["uavs"])
    assert 0 < sum(z["effort_m2"] for z in zs) <= rep["coverage"]["swath_m"] * length + 1e-6


def test_a_sortie_may_end_inside_a_strip_but_not_on_a_link():
    """Sorties end where a transect ends or runs on into the next (a strip's inner vertices),
    never on a link's inner vertex."""
    from fm2plan.core.model import TRANSIT, Path2D
    from fm2plan.flight.sorties import lane_ends

    xy = np.array([[0, 0], [100, 0], [100, 50], [150, 60], [200, 80], [300, 80], [300, 150], [0, 150]], float)
    kind = np.array([TRANSECT, TRANSIT, TRANSECT, TRANSECT, TRANSECT, TRANSIT, TRANSIT, TRANSECT], np.int8)
    p = Path2D(xy=xy, kind=kind, zone=np.ones(len(xy), np.int32), lane_spacing_m=50.0)
    ends = lane_ends(p).tolist()
    assert ends == [1, 3, 4, 5, 7]  # 3, 4: inside the strip 2-5; 6: a link's corner


def test_band_lanes_only_lengthen_and_stop_short_of_forbidden_cells(staged):
    """Each lane keeps its line and its old ends inside its new ones; with the cells just past
    the old ends forbidden, no lane reaches a forbidden cell; the sweeps then cover at least the
    zone probability the paper's lanes covered."""
    from fm2plan.coverage.patterns.pos import band_lanes

    m, whole = staged
    zones, prob = whole.zones, whole.prob
    w = whole.zigzag.lane_spacing_m
    labels, trs = zone_transects(zones, w)
    g = zones.grid
    for lab, tr in zip(labels, trs):
        out = band_lanes(zones, lab, tr, width_m=w, turnaround_m=30.0)
        assert out.shape == tr.shape
        for (a, b), (a2, b2) in zip(tr, out):
            u = (b - a) / np.linalg.norm(b - a)
            for p in (a2, b2):  # on the old line
                assert abs((p - a) @ np.array([-u[1], u[0]])) < 1e-6
            s = sorted([(a2 - a) @ u, (b2 - a) @ u])
            assert s[0] <= 1e-9 and s[1] >= np.linalg.norm(b - a) - 1e-9
        # forbid a ring of cells two to four cells outside the zone: the added parts keep off it
        from scipy.ndimage import binary_dilation

        zone = zones.labels == lab
        ring = binary_dilation(zone, iterations=4) & ~binary_dilation(zone, iterations=2)
        fenced = band_lanes(zones, lab, tr, width_m=w, turnaround_m=300.0, forbidden=ring)
        longer = 0
        for (a, b), (a2, b2) in zip(tr, fenced):
            for p, q in ((a, a2), (b, b2)):
                if np.linalg.norm(q - p) < 1e-9:
                    continue
                longer += 1
                pts = p[None] + np.linspace(0, 1, 200)[:, None] * (q - p)[None]
                i, j = g.nearest_ij(pts[:, 0], pts[:, 1])
                assert not ring[i, j].any()
        assert longer > 0
        wide = _covered(_swept_lanes(out, w), zones, prob)
        narrow = _covered(_swept_lanes(tr, w), zones, prob)
        assert wide >= narrow - 1e-9


def _swept_lanes(tr, width):
    from shapely.geometry import LineString
    from shapely.ops import unary_union

    return unary_union([LineString(s).buffer(width / 2, cap_style="flat") for s in tr])


def test_the_order_counts_a_transit_across_a_no_fly_zone_as_a_detour():
    """Two pieces of equal probability: the nearer one lies beyond a wall of forbidden cells;
    costed straight it comes first, costed as a detour the other one does."""
    from fm2plan.core.model import Grid
    from fm2plan.coverage.patterns.pos import DETOUR, _order_set, _ways

    g = Grid(crs="EPSG:32619", x0=-3000.0, y0=-1000.0, nx=301, ny=101, cell=20.0)
    wall = np.zeros(g.shape, bool)
    wall[175:180, :] = True  # x from 500 to 580 m
    near = [np.array([[1000.0, -200.0], [1000.0, 200.0]]), np.array([[1100.0, 200.0], [1100.0, -200.0]])]
    far = [np.array([[-1500.0, -200.0], [-1500.0, 200.0]]), np.array([[-1600.0, 200.0], [-1600.0, -200.0]])]
    p = np.array([0.25, 0.25])
    ways = [_ways(near, p), _ways(far, p)]
    pz = np.array([0.5, 0.5])
    start = np.array([0.0, 0.0])
    assert DETOUR * 1000.0 > 1500.0
    assert [z for z, _ in _order_set(ways, np.arange(2), pz, 0.0, start, None)] == [0, 1]
    assert [z for z, _ in _order_set(ways, np.arange(2), pz, 0.0, start, None, (g, wall))] == [1, 0]


def test_expected_detection_is_the_time_a_cell_is_first_swept():
    """Each cell is found the first time the route passes within half the sweep of it: with the
    mass on two cells of the two lanes, the expectation is the route's distance to the point
    half a sweep before each (launch transit, first lane, link, second lane) weighed by their
    mass, and a cell the route never sweeps counts the horizon."""
    from fm2plan.core.model import TRANSIT, Grid, Path2D
    from fm2plan.coverage.patterns.detection import route_times, swept_detection_s

    g = Grid(crs="EPSG:32619", x0=0.0, y0=0.0, cell=10.0, nx=10, ny=12)
    xy = np.array([[0.0, 0.0], [90.0, 0.0], [90.0, 20.0], [0.0, 20.0]])
    path = Path2D(
        xy=xy,
        kind=np.array([TRANSECT, TRANSIT, TRANSECT, TRANSIT], np.int8),
        zone=np.ones(4, np.int32),
        lane_spacing_m=20.0,
    )
    prob = np.zeros(g.shape)
    prob[3, 2] = 3.0  # x = 30 on the second lane: swept from x = 35, 90 + 20 + 55 m into the route
    prob[7, 0] = 1.0  # x = 70 on the first lane: swept from x = 65
    start = (-10.0, 0.0)  # 10 m before the route
    t = route_times(path, start, None)
    want = (3.0 * (10 + 165) + 1.0 * (10 + 65)) / 4.0
    assert swept_detection_s(path, prob, g, 10.0, t, 1000.0) == pytest.approx(want, abs=1.0)
    assert swept_detection_s(path, prob, g, 10.0, t - 10.0, 1000.0) == pytest.approx(want - 10.0, abs=1.0)
    prob[5, 11] = 4.0  # y = 110: never swept, found at the horizon
    want = (3.0 * 175 + 1.0 * 75 + 4.0 * 1000.0) / 8.0
    assert swept_detection_s(path, prob, g, 10.0, t, 1000.0) == pytest.approx(want, abs=1.0)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [2, 4])
def test_the_chosen_cut_finds_sooner_than_every_other_over_mountains(tmp_path, monkeypatch, seed):
    """Rugged triangles (tests/mountains.py; the zones' lanes three lanes apart, a swept margin
    beyond each zone) where the 0.5 cut is not the best: the default's choice, made on the
    whole probability the formation's sweep reaches, has the least expected time to detection
    of all the cuts by the independent Monte-Carlo evaluator (the same targets, a common
    horizon, within 1 %). Not so everywhere: over seeds 1–28 (lanes 1.0 N w apart) the choice
    is within 1 % of the best cut's on 20, and 1.1–8.4 % over it on the others (seed 8 the
    most); at 0.9 N w these were seeds 9 and 11, where 0.5 is now the best."""
    import yaml

    from tests.mountains import make_mountain

    y = make_mountain(tmp_path / "m", seed, request="120")
    m = yaml.safe_load(y.read_text())
    m["output"]["formats"] = ["geojson", "csv"]
    y.write_text(yaml.safe_dump(m, sort_keys=False))
    runs = {}
    for name, pattern in [(str(lv), base.PosPattern(levels=lv)) for lv in LEVEL_CHOICES] + [
        ("auto", base.PosPattern())
    ]:
        monkeypatch.setitem(base.PATTERNS, "pos", pattern)
        out = tmp_path / f"out-{name}"
        r = runner.invoke(app, ["run", str(y), "--out", str(out), "-q", "--workers", "1"])
        assert r.exit_code == 0, r.output
        runs[name] = evaluate(y, out, n=4000, seed=1)
    H = max(r["end_s"] for r in runs.values())
    e = {k: float(np.minimum(np.asarray(r["first"], float), H).mean()) for k, r in runs.items()}
    assert e["auto"] <= 1.01 * min(v for k, v in e.items() if k != "auto"), e
    assert e["auto"] < 0.99 * e[str(LEVEL_CHOICES[0])], e  # the first cut was not the best here


def test_the_models_eta_counts_the_transit_as_the_limit_does():
    """POS over the definite-range limit, as the independent evaluator counts it from take-off:
    a straight lane over uniform probability, reached after a transit as long as half of it.
    At a quarter of the whole time the formation is still in transit (nothing found, the limit
    has its effort): 0. At half, it has flown a quarter of the lane, the limit counts the
    transit too. Without the start both clocks run from the lane: every cell swept is the
    densest there is (the sweep half its width ahead of the formation: a little over 1)."""
    from fm2plan.core.model import Grid, Path2D
    from fm2plan.coverage.patterns.detection import route_times, swept_eta

    g = Grid(crs="EPSG:32619", x0=0.0, y0=0.0, cell=10.0, nx=200, ny=3)
    xy = np.array([[500.0, 10.0], [1500.0, 10.0]])
    path = Path2D(
        xy=xy, kind=np.array([TRANSECT, TRANSECT], np.int8), zone=np.ones(2, np.int32), lane_spacing_m=30.0
    )
    prob = np.zeros(g.shape)
    prob[50:150, :] = 1.0  # the lane's cells, three across: the lane sweeps them all
    start = (0.0, 10.0)
    t = route_times(path, start, None)  # metres: 500 of transit, then the lane
    assert t[0] == pytest.approx(500.0) and t[-1] == pytest.approx(1500.0)
    q25, q50 = swept_eta(path, prob, g, 30.0, t, shares=(0.25, 0.5), start=start)
    assert q25 == pytest.approx(0.0, abs=1e-9)
    found = (250.0 + 15.0) / 1000.0  # the lane's first 250 m of 1000 and half a sweep ahead
    limit = min(1.0, 750.0 * 30.0 / (1000.0 * 30.0))  # the densest 750 m × 30 m of the lane's
    assert q50 == pytest.approx(found / limit, abs=0.015)  # a cell: 0.013
    alone = swept_eta(path, prob, g, 30.0, t - t[0], shares=(0.25, 0.5))  # half a sweep ahead
    assert alone == pytest.approx([265.0 / 250.0, 515.0 / 500.0], abs=0.03)


def test_of_cuts_as_good_on_the_expectation_the_one_meeting_the_marks_is_flown(tmp_path, monkeypatch):
    """Rugged seed 28 (tests/mountains.py, a triangle under 120 m): the 0.5 cut has the least
    modelled expected detection, the 0.8 cut is within 0.25 % of it, and flown the 0.5 cut
    misses 0.8 of the definite-range limit at half its duration (by the project's evaluator
    0.794). Of cuts within NEAR_SHARE on the expectation the default takes the one whose
    modelled POS over the limit best meets ETA_GOALS at ETA_MARKS. Judged by the independent
    Monte-Carlo evaluator's detection times over the report's limit at each plan's own marks:
    the default meets every goal, where the choice by the expectation alone does not, and its
    final POS is no lower (within 0.02)."""
    from fm2plan.coverage.patterns import detection
    from tests.mountains import plan_mountain

    def marks(path, out):
        curve = json.loads((out / "report.json").read_text())["pos_curve"]
        t, lim = np.asarray(curve["t_s"], float), np.asarray(curve["limit_definite"], float)
        mc = evaluate(path, out, n=4000, seed=2)
        first = np.asarray(mc["first"], float)
        at = [t[0] + q * (t[-1] - t[0]) for q in detection.ETA_MARKS]
        return [float((first <= x).mean()) / float(np.interp(x, t, lim)) for x in at], mc["pos"]

    got = {}
    for name, near in (("expectation", 0.0), ("default", detection.NEAR_SHARE)):
        monkeypatch.setattr(detection, "NEAR_SHARE", near)
        path, out = plan_mountain(tmp_path / name, 28, "pos")
        got[name] = marks(path, out)
    assert detection.goal_ratio(got["expectation"][0]) < 1.0, got  # the situation
    assert detection.goal_ratio(got["default"][0]) >= 1.0, got
    assert got["default"][1] >= got["expectation"][1] - 0.02, got
