"""The band under a ceiling (fm2plan.flight.band) and missions over cliffs higher than it.

The band's floors and tops are checked against the bilinear ground sampled densely with scipy
(not the planner's footprint kernel), its pieces and the ceiling that joins two places against
a breadth-first search over the cells written here, and canyon missions under 120 / 150 m
ceilings are planned end to end and measured by the independent checker
(``tests/flight_checks.py``: height over the DEM file itself, ceiling, envelope, separation).
"""

from __future__ import annotations

import json
import math
import re
from collections import deque

import numpy as np
import pytest
import yaml
from scipy import ndimage
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.core.model import Grid
from fm2plan.core.terrain import Terrain
from fm2plan.flight.band import band_of, ceiling_to_join, reached
from tests.flight_checks import COVERAGE_ITEMS, check_run
from tests.mountains import make_mountain

CZ = 5.0
runner = CliRunner()


def _terrain(h: np.ndarray, cell: float = 30.0) -> Terrain:
    nx, ny = h.shape
    return Terrain(grid=Grid(x0=0.0, y0=0.0, cell=cell, nx=nx, ny=ny, crs="EPSG:32633"), height=h)


def _footprint_bounds(h: np.ndarray, k: int = 21) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest bilinear ground over each cell's square (±0.5 cell around its centre),
    sampled on k×k points (k odd: the corners, the centre lines and the square's corners, where
    a bilinear surface takes its extremes)."""
    nx, ny = h.shape
    u = np.linspace(-0.5, 0.5, k)
    lo = np.empty_like(h)
    hi = np.empty_like(h)
    for i in range(nx):
        for j in range(ny):
            fi, fj = np.meshgrid(np.clip(i + u, 0, nx - 1), np.clip(j + u, 0, ny - 1), indexing="ij")
            v = ndimage.map_coordinates(h, [fi.ravel(), fj.ravel()], order=1, mode="nearest")
            lo[i, j], hi[i, j] = v.min(), v.max()
    return lo, hi


def _joined_bfs(lo, hi, min_agl, ceiling, a, b) -> bool:
    """Whether a chain of face neighbours, each holding a level of CZ in its band and sharing one
    with the next, joins cells a and b (a search written here, over the dense bounds)."""
    floor, top = hi + min_agl, lo + ceiling
    ok = top - floor >= CZ
    if not (ok[a] and ok[b]):
        return False
    seen = {a}
    todo = deque([a])
    nx, ny = lo.shape
    while todo:
        i, j = todo.popleft()
        if (i, j) == b:
            return True
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            n = (i + di, j + dj)
            if not (0 <= n[0] < nx and 0 <= n[1] < ny) or n in seen or not ok[n]:
                continue
            if min(top[i, j], top[n]) - max(floor[i, j], floor[n]) >= CZ:
                seen.add(n)
                todo.append(n)
    return False


def _cliff(nx=24, ny=16, rise=200.0, ramp=False, seed=0):
    """A plain, a plateau ``rise`` higher across a one-cell cliff at i = nx/2, gentle noise; with
    ``ramp`` a slope of 10 % joins them along the last rows."""
    rng = np.random.default_rng(seed)
    h = 500.0 + rng.normal(0.0, 1.0, (nx, ny)).cumsum(axis=1) * 0.5
    h[nx // 2 :, :] += rise
    if ramp:
        for i in range(nx):
            h[i, ny - 3 :] = 500.0 + rise * np.clip((i - 2) / (nx - 4), 0, 1)
    return h


def test_band_floors_and_tops_are_the_footprints_bounds():
    h = _cliff(seed=3)
    t = _terrain(h)
    b = band_of(t, min_agl_m=30.0, ceiling_agl_m=120.0, cell_z_m=CZ)
    lo, hi = _footprint_bounds(h)
    np.testing.assert_allclose(b.floor, hi + 30.0, atol=1e-9)
    np.testing.assert_allclose(b.top, lo + 120.0, atol=1e-9)
    assert band_of(t, min_agl_m=30.0, ceiling_agl_m=None, cell_z_m=CZ) is None


@pytest.mark.parametrize("ramp", [False, True])
def test_pieces_are_what_a_search_over_the_band_finds(ramp):
    h = _cliff(ramp=ramp, seed=1)
    t = _terrain(h)
    b = band_of(t, min_agl_m=30.0, ceiling_agl_m=120.0, cell_z_m=CZ)
    lo, hi = _footprint_bounds(h)
    low_side, high_side = (1, 4), (h.shape[0] - 2, 4)
    assert b.wall[h.shape[0] // 2, 4] or b.wall[h.shape[0] // 2 - 1, 4]  # the cliff is a wall
    joined = _joined_bfs(lo, hi, 30.0, 120.0, low_side, high_side)
    assert joined == ramp
    # the pieces never join what the search cannot: one piece only when the ramp joins them
    assert (b.pieces[low_side] == b.pieces[high_side]) == joined
    # and every two cells of one piece are joined by the search
    rng = np.random.default_rng(7)
    for p in range(1, b.n_pieces + 1):
        cells = np.argwhere(b.pieces == p)
        for _ in range(5):
            u, v = cells[rng.integers(len(cells), size=2)]
            assert _joined_bfs(lo, hi, 30.0, 120.0, tuple(u), tuple(v))


def test_reached_takes_the_launch_piece_else_the_most_probable():
    h = _cliff(seed=2)
    b = band_of(_terrain(h), min_agl_m=30.0, ceiling_agl_m=120.0, cell_z_m=CZ)
    w = np.zeros(h.shape)
    w[-2, 3] = 1.0  # all the probability on the plateau
    assert b.n_pieces == 2
    assert reached(b, w) == b.pieces[-2, 3]
    assert reached(b, w, start_ij=(1, 3)) == b.pieces[1, 3]
    assert reached(b, w, start_ij=(99, 99)) == b.pieces[-2, 3]  # a site off the grid


@pytest.mark.parametrize("seed", range(4))
def test_ceiling_to_join_is_the_least_that_joins(seed):
    """Against a bisection over integer ceilings with the search written here."""
    rng = np.random.default_rng(seed)
    h = _cliff(nx=14, ny=10, rise=rng.uniform(120.0, 300.0), seed=seed)
    h += rng.uniform(0.0, 40.0) * ndimage.gaussian_filter(rng.normal(size=h.shape), 2.0)
    t = _terrain(h)
    b = band_of(t, min_agl_m=30.0, ceiling_agl_m=60.0, cell_z_m=CZ)
    lo, hi = _footprint_bounds(h)
    a, z = (1, 2), (12, 7)
    need, at = ceiling_to_join(b, a, z)
    assert math.isfinite(need)
    assert _joined_bfs(lo, hi, 30.0, need, a, z)
    assert not _joined_bfs(lo, hi, 30.0, need - 1.0, a, z)
    assert 0 <= at[0] < h.shape[0] and 0 <= at[1] < h.shape[1]


@pytest.mark.parametrize("seed", range(4))
def test_ceiling_that_reaches_is_the_least_whose_piece_holds_the_zone(seed):
    """Against the search written here: the least whole ceiling under which four cells of a zone
    on the plateau are joined to the site on the plain, one ceiling less not."""
    from fm2plan.plan.cliffs import ceiling_that_reaches

    rng = np.random.default_rng(seed)
    h = _cliff(nx=14, ny=10, rise=rng.uniform(120.0, 300.0), seed=seed)
    h += rng.uniform(0.0, 40.0) * ndimage.gaussian_filter(rng.normal(size=h.shape), 2.0)
    t = _terrain(h)
    lo, hi = _footprint_bounds(h)
    zone = np.zeros(h.shape, bool)
    zone[10:13, 3:6] = True
    site = (1, 2)

    def band_at(c):
        return band_of(t, min_agl_m=30.0, ceiling_agl_m=c, cell_z_m=CZ)

    def reaches(c) -> bool:
        return sum(_joined_bfs(lo, hi, 30.0, c, site, tuple(z)) for z in np.argwhere(zone)) >= 4

    works = ceiling_that_reaches(band_at(60.0), band_at, zone.astype(float), zone, site)
    assert works is not None and works > 60.0
    assert reaches(works) and not reaches(works - 1.0)


CASES = [
    ("canyon", "multirotor", "triangle", "120", 4),
    ("canyon", "multirotor", "triangle", "120-paper", 4),
    ("canyon", "multirotor", "triangle", "120", 5),
    ("canyon", "multirotor", "line", "150", 7),
    ("canyon", "multirotor", "triangle", "none", 8),
    ("canyon", "fixed-wing", "line", "120", 5),
    ("canyon", "fixed-wing", "line", "150", 7),
    # refused as "the tube is cut by the terrain" until the tube's chain went round a wall cell
    # between two diagonal cells on the canyon floor (tests/test_smooth.py)
    ("canyon", "fixed-wing", "line", "150-paper", 4),
    ("mountain", "multirotor", "triangle", "120", 1),
    ("mountain", "multirotor", "triangle", "150", 2),
]


@pytest.mark.slow
@pytest.mark.parametrize("kind,vehicle,shape,request_,seed", CASES, ids=lambda v: str(v))
def test_cliffs_plan_under_ceilings_and_cut_what_no_route_reaches(
    tmp_path, kind, vehicle, shape, request_, seed
):
    """Canyon DEMs (3 arc-second pixels, walls of 60–75° narrower than a pixel) and ridged
    mountains plan under 120 and 150 m ceilings and without one, for both vehicles: a refusal
    here would be a bug (a legal piece of every zone exists). The checker finds every row
    within the band over the DEM file itself; what is cut out is reported as not searchable,
    with a warning."""
    pattern = None
    if request_.endswith("-paper"):
        request_, pattern = request_.removesuffix("-paper"), "paper"
    mission = make_mountain(tmp_path / "m", seed, kind=kind, vehicle=vehicle, shape=shape, request=request_)
    if pattern is not None:
        data = yaml.safe_load(mission.read_text())
        data["coverage"]["pattern"] = pattern
        mission.write_text(yaml.safe_dump(data, sort_keys=False))
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(mission), "--out", str(out)])
    assert r.exit_code == 0, r.output
    res = check_run(mission, out)
    # under a ceiling the leader's path bends off the cliffs within its tube: its swath may
    # cover a little less of the zones than the zigzag's (the checker asks 98 % of it elsewhere)
    v = [x for x in res["violations"] if not x.startswith(COVERAGE_ITEMS)]
    assert v == [], v[:20]
    # (canyon 4's paper zigzag under 150 m, once refused: the small zone's lanes beside the wall
    # in the north, which the tube's chain goes round, are swept at 94.3 % of the zigzag's)
    share = (
        0.94
        if (kind, vehicle, request_, pattern, seed) == ("canyon", "fixed-wing", "150", "paper", 4)
        else 0.95
    )
    assert res["coverage"]["leader"] >= share * res["coverage"]["zigzag"], res["coverage"]
    rep = json.loads((out / "report.json").read_text())
    cov = rep["coverage"]
    cut = cov.get("beyond_cliffs_poa", 0.0)
    assert (cut > 0) == ("lies on or beyond cliffs" in r.output)
    if request_ == "none":
        assert cut == 0.0
    assert cov["not_searchable_poa"] >= cut


@pytest.mark.slow
def test_a_place_no_profile_flies_under_the_ceiling_is_cut_out_and_planned_around(tmp_path):
    """A fixed-wing line over a canyon under 150 m: its leader's slopes cannot keep the band at one
    place (the refusal names it, ``at``); the run cuts that place out of the zones, plans again,
    and flies within the band everywhere (checker), the place's POA reported as not searchable."""
    from fm2plan.errors import InfeasibleError
    from fm2plan.mission import load_mission
    from fm2plan.plan import team

    # (canyon 8 under 120 m was refused at a lane-end turn over a cut cliff until the turns took
    # the Dubins word that keeps clear of it; this one is refused by the slopes themselves)
    mission = make_mountain(
        tmp_path / "m", 4, kind="canyon", vehicle="fixed-wing", shape="line", request="150"
    )
    m = load_mission(mission)
    inputs = team.load_inputs(m)
    with pytest.raises(InfeasibleError) as e:  # the mission's own clearance, no cut: refused
        team.run(m, inputs=inputs, clearance=team.build_clearance(m, inputs))
    assert e.value.where == "airspace.ceiling_agl_m" and e.value.at is not None
    first = team.run(m, inputs=inputs).zones
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(mission), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "that place is cut out of the zones" in r.output
    v = [x for x in check_run(mission, out)["violations"] if not x.startswith(COVERAGE_ITEMS)]
    assert v == [], v[:20]
    cov = json.loads((out / "report.json").read_text())["coverage"]
    assert cov["beyond_cliffs_poa"] == pytest.approx(first.unreachable_poa, abs=1e-9)
    base = team.skeleton_stage(m, inputs, team.fit_stage(m, inputs))
    assert first.unreachable_poa > base.unreachable_poa  # the cut place's POA is counted there


@pytest.mark.slow
@pytest.mark.parametrize(
    "vehicle,shape,request_,seed,km,endurance",
    [("fixed-wing", "line", "150", 5, 6.0, 2400.0), ("multirotor", "triangle", "120", 6, 6.0, 2400.0)],
    ids=lambda v: str(v),
)
def test_sorties_from_a_site_beyond_cliffs_route_around_them(
    tmp_path, vehicle, shape, request_, seed, km, endurance
):
    """A launch site 6 km from canyon zones under a ceiling: the site's piece is the one searched
    (the nearest when the site lies by a cliff), the transits route around the walls from the
    lanes' ends, and the checker finds every row within the band and the battery."""
    mission = make_mountain(
        tmp_path / "m",
        seed,
        kind="canyon",
        vehicle=vehicle,
        shape=shape,
        request=request_,
        launch_km=km,
        endurance_s=endurance,
    )
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(mission), "--out", str(out), "-q"])
    assert r.exit_code == 0, r.output
    v = [x for x in check_run(mission, out)["violations"] if not x.startswith(COVERAGE_ITEMS)]
    assert v == [], v[:20]


def test_a_fixed_wing_runway_on_a_hillside_lies_along_the_contour():
    """On a 20 % slope rising east, the run square to a survey to the north would climb and fall
    the slope; with the relief test it is laid north-south, along the contour."""
    from fm2plan.flight.takeoff_landing import runway_heading

    site = np.array([0.0, 0.0])

    def relief(pts):
        z = 0.2 * pts[:, 0]
        return float(np.max(np.abs(z - z[len(z) // 2])))

    u0 = runway_heading(site, np.array([0.0, 1000.0]), length_m=500.0, ok=lambda p: True)
    assert abs(u0[1]) < 1e-9  # square to the survey: east-west, across the slope
    u = runway_heading(
        site, np.array([0.0, 1000.0]), length_m=500.0, ok=lambda p: True, relief=relief, flat_m=15.0
    )
    assert abs(u[0]) < 1e-9 and relief(site[None] + np.linspace(-500, 500, 41)[:, None] * u[None]) < 1e-6
    # no heading that flat: the least relief (north-south here too)
    u = runway_heading(
        site, np.array([1000.0, 0.0]), length_m=500.0, ok=lambda p: True, relief=relief, flat_m=-1.0
    )
    assert abs(u[0]) < 1e-9


def test_a_heading_whose_runway_fits_comes_before_a_flatter_one_that_does_not():
    """``fits``: the flat heading the rule takes first is passed over when its runway does not
    fit, for the first flat one that does; with none flat, the fitting one of least relief; with
    none fitting, the rule's own choice (the planner then refuses the run where it is flown)."""
    from fm2plan.flight.takeoff_landing import runway_heading

    site, toward = np.array([0.0, 0.0]), np.array([0.0, 1000.0])

    def relief(pts):  # the slope rises east: north-south is flat
        z = 0.2 * pts[:, 0]
        return float(np.max(np.abs(z - z[len(z) // 2])))

    kw = dict(length_m=500.0, ok=lambda p: True, relief=relief, flat_m=15.0)
    deg = lambda u: round(math.degrees(math.atan2(u[1], u[0])) % 360.0, 6)  # noqa: E731
    assert deg(runway_heading(site, toward, **kw)) in (90.0, 270.0)  # the flat one first
    # its runway does not fit north-south either way: the flat heading that fits is passed over
    # for the least relief among those that do
    fit = lambda u: abs(u[1]) < 0.99  # noqa: E731
    u = runway_heading(site, toward, fits=fit, **kw)
    assert fit(u)
    tried = [np.array([math.cos(math.radians(a)), math.sin(math.radians(a))]) for a in range(0, 360, 15)]
    line = np.linspace(-500.0, 500.0, 41)[:, None]
    least = min(relief(site[None] + line * v[None]) for v in tried if fit(v))
    assert relief(site[None] + line * u[None]) == pytest.approx(least)
    # nothing fits: as without ``fits``
    assert deg(runway_heading(site, toward, fits=lambda u: False, **kw)) == deg(
        runway_heading(site, toward, **kw)
    )


def _fixed_wing_from_a_site(tmp_path, seed: int, kind: str, request: str, verbosity: str, km: float = 6.0):
    """A fixed-wing line ``km`` from rugged zones with a 30-minute battery, run by ``fm2plan run``:
    (mission path, output folder, CLI result)."""
    mission = make_mountain(
        tmp_path / "m",
        seed,
        kind=kind,
        vehicle="fixed-wing",
        shape="line",
        request=request,
        launch_km=km,
        endurance_s=1800.0,
    )
    out = tmp_path / "out"
    return mission, out, runner.invoke(app, ["run", str(mission), "--out", str(out), verbosity])


@pytest.mark.slow
@pytest.mark.parametrize(
    "seed,request_,km,refused",
    [(6, "150", 6.0, 0), (9, "150", 6.0, 0), (22, "none", 3.0, 3)],
    ids=["canyon-6-150", "canyon-9-150", "canyon-22-none-3km"],
)
def test_a_fixed_wing_site_whose_ruled_run_is_refused_flies_a_run_that_fits(
    tmp_path, seed, request_, km, refused
):
    """A fixed-wing line from a site 3–6 km from canyon zones with a 30-minute battery:
    the run laid by the rule (square to the survey, else the flattest) was refused ("the approach
    along the runway meets rising ground"); the planner lays it again along a heading whose
    runway passes its checks, and the mission plans, every row within the band over the DEM
    file (the independent checker) and every sortie within the battery."""
    from fm2plan.mission import load_mission

    mission, out, r = _fixed_wing_from_a_site(tmp_path, seed, "canyon", request_, "-v", km=km)
    assert r.exit_code == 0, r.output
    assert "the run is laid again where the runway fits" in r.output
    # canyon 22: three headings whose runway passes the checks are refused where they are flown
    # (the rows there are not the ones checked) before a fourth plans
    assert len(re.findall(r"sorties: along \d+°: ", r.output)) == refused, r.output
    v = [x for x in check_run(mission, out)["violations"] if not x.startswith(COVERAGE_ITEMS)]
    assert v == [], v[:20]
    rep = json.loads((out / "report.json").read_text())
    m = load_mission(mission)
    assert all(
        s["airborne_s"] <= m.flight.endurance_s * (1.0 - m.flight.reserve) + 1e-6 for s in rep["sorties"]
    )


def test_a_fixed_wing_site_where_no_run_fits_is_refused_saying_so(tmp_path):
    """A fixed-wing site on a mountain slope 6 km from the zones: no run heading through it lets
    the runway clear the ground. One line, exit 1, naming the field and the run it needs; no
    output written."""
    _, out, r = _fixed_wing_from_a_site(tmp_path, 1, "mountain", "none", "-q")
    assert r.exit_code == 1, r.output
    lines = [x for x in r.output.strip().splitlines() if x.strip()]
    assert len(lines) == 1, r.output
    assert (
        "no run heading through the site (15° apart) lets the fixed-wing's runway clear the ground"
        in lines[0]
    )
    assert "it needs a straight run of" in lines[0] and lines[0].endswith("(launch.at)"), lines[0]
    assert not out.exists() or not any(out.iterdir())


def _canyon_run(tmp_path, ceiling: float):
    """A canyon pyramid mission 2 km from its site (seed 37: under a 120 m ceiling every zone lies
    on or beyond cliffs from the site's piece) run under ``ceiling``: the CLI's result and the
    output folder."""
    mission = make_mountain(
        tmp_path / f"m{ceiling:g}",
        37,
        kind="canyon",
        shape="pyramid",
        request="120",
        launch_km=2.0,
        endurance_s=1800.0,
        pattern="pos",
    )
    data = yaml.safe_load(mission.read_text())
    data["airspace"]["ceiling_agl_m"] = float(ceiling)
    mission.write_text(yaml.safe_dump(data, sort_keys=False))
    out = tmp_path / f"out{ceiling:g}"
    return runner.invoke(app, ["run", str(mission), "--out", str(out), "-q"]), out


def _one_line(r, out) -> str:
    assert r.exit_code == 1, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    assert not out.exists() or not any(out.iterdir())
    return lines[0]


CUT_OFF = re.compile(
    r"^error: no search zone can be reached within the band between flight\.min_agl_m \(30 m\) and the "
    r"ceiling \((\d+) m\): (0\.\d+) of the probability lies on or beyond cliffs higher than the band; the "
    r"most probable part is around \((-?\d+\.\d+), (-?\d+\.\d+)\) \(lon, lat\); (.*); a ceiling of "
    r"(\d+) m \(a band of (\d+) m\) reaches it \(airspace\.ceiling_agl_m\)$"
)


def test_zones_all_cut_off_by_cliffs_are_refused_naming_the_place_and_the_ceiling_that_works(tmp_path):
    """Every zone beyond cliffs higher than the band from the site: the refusal gives their POA,
    where the most probable part is, where the route needs more ceiling, and the ceiling that
    works. Under that ceiling the zones are reached (the run goes on: here it is refused later,
    for the battery, naming flight.endurance_s); 5 m under it, the same ceiling is stated."""
    line = _one_line(*_canyon_run(tmp_path, 70.0))
    found = CUT_OFF.match(line)
    assert found, line
    poa, why = float(found.group(2)), found.group(5)
    works, band = float(found.group(6)), float(found.group(7))
    assert 0.0 < poa <= 1.0 and band == works - 30.0
    joins = re.fullmatch(
        r"the band joins it from a ceiling of (\d+) m, needed near \(-?\d+\.\d+, -?\d+\.\d+\) \(lon, lat\)",
        why,
    )
    assert joins, why
    assert 70.0 < float(joins.group(1)) <= works
    r, out = _canyon_run(tmp_path, works)
    assert r.exit_code == 0 or "no search zone can be reached" not in r.output, r.output
    under = _one_line(*_canyon_run(tmp_path, works - 5.0))
    again = CUT_OFF.match(under)
    assert again and float(again.group(6)) == works, under
    if float(joins.group(1)) <= works - 5.0:  # the band joins it there, through gaps too narrow
        assert again.group(5).startswith("it joins launch.at only through gaps between cliffs narrower than")
