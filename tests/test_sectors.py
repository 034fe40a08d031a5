"""Sectors for several teams (fm2plan.coverage.sectors): a tiling of the zones balanced on flight time.

Zones come from the real stages (``pipeline.run(..., until="skeleton")``) on small missions
written into a temporary folder: a long curved zone (a banana of Gaussians along an arc), three
disjoint zones of unequal size, three of equal size; and on the two demo missions.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy import ndimage

from benchmarks.equal_area import equal_area_split
from fm2plan.core.model import TRANSECT
from fm2plan.coverage.detection import swath_coverage
from fm2plan.coverage.patterns.zigzag import zigzag
from fm2plan.coverage.sectors import (
    balance,
    estimate_time_s,
    path_separation_m,
    separation_strip_m,
    split_sectors,
)
from fm2plan.coverage.sensors import lane_spacing_of
from fm2plan.errors import InfeasibleError, MissionError
from fm2plan.mission import load_mission
from fm2plan.plan import team as pipeline

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
LON0, LAT0 = 9.0, 44.0
M_LAT = 111_320.0
M_LON = M_LAT * math.cos(math.radians(LAT0))


def _mission(folder: Path, name: str, components, *, cell_m, lane_spacing_m, mass=0.8):
    comps = [
        {
            "mean": [float(LON0 + x / M_LON), float(LAT0 + y / M_LAT)],
            "sigma_m": [float(v) for v in sig],
            "angle_deg": float(ang),
            "weight": float(w),
        }
        for (x, y), sig, ang, w in components
    ]
    doc = {
        "name": name,
        "seed": 1,
        "terrain": {"flat": 0.0, "cell_m": cell_m, "margin_m": 1000},
        "probability": {"gaussians": {"crs": "EPSG:4326", "components": comps}},
        "area": {"mass": mass},
        "coverage": {"lane_spacing_m": lane_spacing_m},
        "flight": {"height_agl_m": 60, "min_agl_m": 30, "max_speed_mps": 12},
    }
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc))
    res = pipeline.run(load_mission(path), until="skeleton")
    return res.zones, res.prob, float(lane_spacing_m)


@pytest.fixture(scope="module")
def banana(tmp_path_factory):
    """A long curved zone: seven Gaussians along 140° of a 6 km circle, axes along the arc."""
    comps = []
    for deg in np.linspace(200.0, 340.0, 7):
        a = math.radians(deg)
        comps.append(((6000.0 * math.cos(a), 6000.0 * math.sin(a)), (1400.0, 450.0), deg + 90.0, 1.0))
    z = _mission(tmp_path_factory.mktemp("banana"), "banana", comps, cell_m=40, lane_spacing_m=200)
    assert len(z[0].zones) == 1
    return z


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    """Three disjoint zones of unequal size (about 4 : 2 : 1 in area)."""
    comps = [
        ((0.0, 0.0), (1300.0, 500.0), 30.0, 0.55),
        ((4500.0, 2500.0), (900.0, 350.0), -40.0, 0.28),
        ((1500.0, -3500.0), (650.0, 250.0), 80.0, 0.17),
    ]
    z = _mission(tmp_path_factory.mktemp("three"), "three", comps, cell_m=30, lane_spacing_m=120)
    assert len(z[0].zones) == 3
    return z


@pytest.fixture(scope="module")
def equal3(tmp_path_factory):
    """Three disjoint zones of the same size."""
    comps = [
        ((0.0, 0.0), (900.0, 350.0), 20.0, 1.0),
        ((5000.0, 0.0), (900.0, 350.0), 20.0, 1.0),
        ((2500.0, 4000.0), (900.0, 350.0), 20.0, 1.0),
    ]
    z = _mission(tmp_path_factory.mktemp("equal3"), "equal3", comps, cell_m=30, lane_spacing_m=120)
    assert len(z[0].zones) == 3
    return z


@pytest.fixture(scope="module")
def demo():
    """The two demo missions' zones: MH370 (one long arc) and Mount Washington (three zones)."""
    out = {}
    for name in ("mh370", "mount_washington"):
        m = load_mission(CONFIGS / f"{name}.yaml")
        res = pipeline.run(m, until="skeleton")
        out[name] = (res.zones, res.prob, lane_spacing_of(m), m.flight.cruise_speed_mps)
    return out


def _split(z, k, **kw):
    zones, prob, lane = z
    kw.setdefault("gap_m", 0.5 * lane)
    return split_sectors(zones, prob, k, lane_spacing_m=lane, cruise_mps=12.0, **kw)


def _makespan(sectors):
    return max(s.estimated_s for s in sectors)


def check_tiling(zones, sectors, k):
    """Invariants of any split: k sectors in team order, disjoint, their union the zone cells,
    one 8-connected piece per original zone they take, POA and area conserved."""
    assert [s.team for s in sectors] == list(range(k))
    inside = zones.labels > 0
    count = sum((s.zones.labels > 0).astype(int) for s in sectors)
    assert count.max() == 1  # disjoint
    assert np.array_equal(count == 1, inside)  # every zone cell, nothing else
    eight = np.ones((3, 3), bool)
    for s in sectors:
        lab = s.zones.labels
        assert lab.dtype == np.int32 and s.zones.grid == zones.grid
        assert [p.label for p in s.zones.zones] == list(range(1, len(s.zones.zones) + 1))
        parents = []
        for p in s.zones.zones:
            piece = lab == p.label
            assert ndimage.label(piece, structure=eight)[1] == 1  # connected
            parent = np.unique(zones.labels[piece])
            assert len(parent) == 1  # inside one zone
            parents.append(int(parent[0]))
            assert p.area_m2 == pytest.approx(piece.sum() * zones.grid.cell_area)
            assert p.axis.ndim == 2 and p.axis.shape[1] == 2 and len(p.axis) >= 2
        assert len(set(parents)) == len(parents)  # one piece per zone
        assert s.area_m2 == pytest.approx(sum(p.area_m2 for p in s.zones.zones))
        assert s.poa == pytest.approx(sum(p.poa for p in s.zones.zones))
        assert np.isfinite(s.estimated_s) and s.estimated_s > 0
    assert sum(s.poa for s in sectors) == pytest.approx(sum(z.poa for z in zones.zones), rel=1e-12)
    assert sum(s.area_m2 for s in sectors) == pytest.approx(inside.sum() * zones.grid.cell_area)


# ---------------------------------------------------------------------------------- invariants


@pytest.mark.parametrize("case", ["banana", "three"])
@pytest.mark.parametrize("k", [1, 2, 3, 4, 5])
def test_sectors_tile_the_zones(case, k, request):
    z = request.getfixturevalue(case)
    sectors = _split(z, k)
    check_tiling(z[0], sectors, k)


def test_equal_area_split_tiles_the_zones_in_equal_areas(banana, three):
    for zones, prob, lane in (banana, three):
        sectors = equal_area_split(zones, prob, 3, gap_m=0.0, lane_spacing_m=lane, cruise_mps=12.0)
        check_tiling(zones, sectors, 3)
        areas = [s.area_m2 for s in sectors]
        assert max(areas) / min(areas) < 1.05
        untimed = equal_area_split(zones, prob, 3, gap_m=0.0)
        assert all(math.isnan(s.estimated_s) for s in untimed)  # no time model given
        assert [s.area_m2 for s in untimed] == areas


def test_one_team_is_the_whole_mission(three):
    zones, _, lane = three
    (s,) = _split(three, 1)
    assert np.array_equal(s.zones.labels > 0, zones.labels > 0)
    assert len(s.zones.zones) == 3
    # the whole zones keep their own axes
    assert sorted(len(p.axis) for p in s.zones.zones) == sorted(len(q.axis) for q in zones.zones)
    assert s.estimated_s == pytest.approx(estimate_time_s(zones, lane_spacing_m=lane, cruise_mps=12.0))


def test_deterministic(banana):
    a, b = _split(banana, 3), _split(banana, 3)
    for sa, sb in zip(a, b):
        assert np.array_equal(sa.zones.labels, sb.zones.labels)
        assert sa.estimated_s == sb.estimated_s


# ------------------------------------------------------------------------------------ balance


@pytest.mark.parametrize("k", [2, 3, 4])
def test_balanced_on_a_long_curved_zone(banana, k):
    sectors = _split(banana, k)
    assert balance(sectors) <= 1.15
    # cut across the axis: every sector is one piece of the arc
    assert all(len(s.zones.zones) == 1 for s in sectors)


@pytest.mark.parametrize("k", [2, 3, 4])
def test_balanced_on_disjoint_zones_of_unequal_size(three, k):
    assert balance(_split(three, k)) <= 1.15


def test_disjoint_zones_go_whole_when_that_balances(equal3):
    zones = equal3[0]
    sectors = _split(equal3, 3)
    for s in sectors:
        assert len(s.zones.zones) == 1  # one zone each, whole: no cut at all
        parent = int(np.unique(zones.labels[s.zones.labels > 0])[0])
        assert np.array_equal(s.zones.labels > 0, zones.labels == parent)
    assert balance(sectors) < 1.1


def test_different_launch_sites_beat_the_equal_area_split(three):
    zones, prob, lane = three
    g = zones.grid
    xmin, ymin, xmax, ymax = g.bounds
    sites = [(xmin, ymin), (xmax, ymax), (xmin, ymax)]
    kw = {"lane_spacing_m": lane, "cruise_mps": 12.0, "launch_xy": sites, "gap_m": 0.5 * lane}
    ours = split_sectors(zones, prob, 3, **kw)
    plain = equal_area_split(zones, prob, 3, **kw)
    check_tiling(zones, ours, 3)
    assert _makespan(ours) < _makespan(plain)
    assert balance(ours) < balance(plain)
    assert balance(ours) <= 1.15
    # the estimate of each sector is its team's: from its own launch site
    for s in ours:
        assert s.estimated_s == pytest.approx(
            estimate_time_s(s.zones, lane_spacing_m=lane, cruise_mps=12.0, launch_xy=sites[s.team])
        )


def test_demo_missions_four_teams(demo):
    """The bench goal: balance <= 1.15 with four teams, and a shorter mission than the plain
    equal-area split, on MH370 (one arc) and Mount Washington (three zones)."""
    for name, (zones, prob, lane, v) in demo.items():
        kw = {"lane_spacing_m": lane, "cruise_mps": v, "gap_m": lane}
        ours = split_sectors(zones, prob, 4, **kw)
        plain = equal_area_split(zones, prob, 4, **kw)
        check_tiling(zones, ours, 4)
        assert balance(ours) <= 1.15, name
        assert balance(ours) < balance(plain), name
        assert _makespan(ours) < _makespan(plain), name


# ------------------------------------------------------------------------- the planned lanes


@pytest.mark.parametrize("case,k", [("banana", 3), ("three", 4)])
def test_sector_zigzags_cover_like_one_team(case, k, request):
    """Each sector is planned by the zigzag stage as a mission of its own; their union covers
    the zones as the one-team zigzag does, flies as many lanes, and neighbouring teams' lanes
    stay about one lane spacing apart."""
    zones, prob, lane = request.getfixturevalue(case)
    sectors = _split((zones, prob, lane), k)
    paths = [zigzag(s.zones, lane_spacing_m=lane) for s in sectors]
    one = zigzag(zones, lane_spacing_m=lane)
    pod_one = swath_coverage(one.xy, lane, zones.grid, prob, zones.labels)["pod"]
    pod_union = swath_coverage([p.xy for p in paths], lane, zones.grid, prob, zones.labels)["pod"]
    assert pod_union == pytest.approx(pod_one, rel=0.01)
    lanes = [int(np.count_nonzero(p.kind[:-1] == TRANSECT)) for p in paths]
    assert abs(sum(lanes) - int(np.count_nonzero(one.kind[:-1] == TRANSECT))) <= k - 1
    # lanes of different teams no closer than consecutive lanes of the one-team plan
    seg = np.flatnonzero(one.kind[:-1] == TRANSECT)
    same = one.zone[seg[:-1]] == one.zone[seg[1:]]
    closest = min(
        path_separation_m([one.xy[i : i + 2], one.xy[j : j + 2]])
        for i, j, ok in zip(seg[:-1], seg[1:], same)
        if ok
    )
    assert path_separation_m(paths, lanes_only=True) >= 0.95 * min(closest, lane)
    # every sector's own coverage of its own cells is complete too
    for s, p in zip(sectors, paths):
        cov = swath_coverage(p.xy, lane, zones.grid, prob, s.zones.labels)
        assert cov["pod"] > 0.98


# ------------------------------------------------------------------------------- the estimate


def test_estimate_is_the_zigzag_at_cruise_speed(three):
    zones, _, lane = three
    path = zigzag(zones, lane_spacing_m=lane, turnaround_m=30.0)
    length = float(np.linalg.norm(np.diff(path.xy, axis=0), axis=1).sum())
    n = int(np.count_nonzero(path.kind[:-1] == TRANSECT))
    kw = {"lane_spacing_m": lane, "cruise_mps": 10.0, "lane_end_m": 30.0}
    assert estimate_time_s(zones, **kw) == pytest.approx(length / 10.0)
    assert estimate_time_s(zones, turn_s=4.0, **kw) == pytest.approx(length / 10.0 + 4.0 * n)
    site = (zones.grid.x0, zones.grid.y0)
    tau = (np.hypot(*(path.xy[0] - site)) + np.hypot(*(path.xy[-1] - site))) / 10.0
    w = length / 10.0
    assert estimate_time_s(zones, launch_xy=site, **kw) == pytest.approx(w + tau)
    # sorties: each flies out and back; the survey is cut into ceil(W / (budget - tau)) sorties
    budget = tau + w / 2.5
    m = math.ceil(w / (budget - tau))
    assert m == 3
    got = estimate_time_s(zones, launch_xy=site, sortie_s=budget, turnaround_s=600.0, **kw)
    assert got == pytest.approx(w + m * tau + (m - 1) * 600.0)
    assert math.isinf(estimate_time_s(zones, launch_xy=site, sortie_s=0.9 * tau, **kw))


def test_sorties_are_balanced_or_refused(three):
    zones, _, lane = three
    xmin, ymin, xmax, ymax = zones.grid.bounds
    sites = [(xmin, ymin), (xmax, ymax)]
    one = estimate_time_s(zones, lane_spacing_m=lane, cruise_mps=12.0)
    sectors = _split(three, 2, launch_xy=sites, sortie_s=one / 3, turnaround_s=900.0)
    check_tiling(zones, sectors, 2)
    assert balance(sectors) <= 1.15
    with pytest.raises(InfeasibleError) as e:
        _split(three, 2, launch_xy=sites, sortie_s=1.0)
    assert e.value.where == "flight.endurance_s"


# -------------------------------------------------------------------------------- bad inputs


@pytest.mark.parametrize("k", [0, -2, 2.5, True, "3"])
def test_bad_team_count(three, k):
    with pytest.raises(MissionError) as e:
        _split(three, k)
    assert e.value.where == "teams.count"


def test_more_teams_than_lanes(three):
    zones, _, lane = three
    lanes = int(np.count_nonzero(zigzag(zones, lane_spacing_m=lane).kind[:-1] == TRANSECT))
    sectors = _split(three, lanes)  # one lane each still works
    check_tiling(zones, sectors, lanes)
    with pytest.raises(MissionError) as e:
        _split(three, lanes + 1)
    assert e.value.where == "teams.count" and "lane" in e.value.message


def test_launch_sites_one_per_team(three):
    with pytest.raises(MissionError) as e:
        _split(three, 3, launch_xy=[(0.0, 0.0)])
    assert e.value.where == "teams.launch"


def test_gap_wider_than_the_lanes_still_tiles_and_warns(three, caplog):
    lane = three[2]
    assert separation_strip_m(0.5 * lane, lane) == 0.0
    assert separation_strip_m(2.0 * lane, lane) == pytest.approx(lane)
    with caplog.at_level(logging.WARNING, logger="fm2plan.coverage.sectors"):
        sectors = _split(three, 3, gap_m=2.0 * lane)
    check_tiling(three[0], sectors, 3)
    assert any("less than the gap" in r.getMessage() for r in caplog.records)
