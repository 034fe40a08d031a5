"""Every UAV tracks its own height over the ground below it (issue 22, height tracking).

Rugged real-like missions (:func:`tests.mountains.make_mountain`: 3-arc-second DEMs over mountains
and canyons, with and without ceilings) are planned by ``fm2plan run``; the output CSV rows are
measured against the DEM file itself, sampled bilinearly in its own pixel frame with rasterio and
``scipy.ndimage.map_coordinates`` (no planner code): each UAV's median height over the surface
within ±10 % of ``flight.height_agl_m`` (multirotor) or at most 25 % above it (fixed-wing), no row
below ``min_agl_m`` and none above the ceiling.
"""

from __future__ import annotations

import csv
import os

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from fm2plan.cli import app
from tests.flight_checks import COVERAGE_ITEMS, check_run
from tests.mountains import make_mountain

runner = CliRunner()

CASES = [
    # (kind, vehicle, shape, request, seed)
    ("mountain", "fixed-wing", "line", "none", 1),
    ("mountain", "fixed-wing", "line", "150", 2),
    ("mountain", "fixed-wing", "line", "120", 3),
    ("canyon", "fixed-wing", "line", "none", 4),
    ("mountain", "fixed-wing", "triangle", "150", 2),
    ("mountain", "multirotor", "triangle", "none", 1),
    ("mountain", "multirotor", "triangle", "150", 2),
    # the fixed-wing's lane-end turns beside a cliff the band cuts out: the shortest Dubins join
    # crossed the cut (refused as "two UAVs come 25 m apart"); another word goes round it
    ("canyon", "fixed-wing", "triangle", "150", 1),
    # a triangle's follower closing in beside the other in a turn (they came 25 m apart): it
    # falls in behind where it closes in
    ("mountain", "fixed-wing", "triangle", "150", 3),
    # a follower's slot over a cliff the band cuts out (refused as crossing it): it closes in there
    ("canyon", "fixed-wing", "triangle", "150", 5),
    # a zone across a canyon 230 m deep that a fixed-wing cannot dive into between its walls: the
    # medial axis's transects flew the median 114 m over the ground for 60 m asked; its lanes
    # now run along the canyon (fm2plan.coverage.patterns.contours)
    ("canyon", "fixed-wing", "line", "none", 2),
]


def _rows(path):
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    phase = np.array([r.get("phase") or "survey" for r in rows])
    flying = ~np.isin(phase, ["takeoff", "landing", "ground"])
    cols = {k: np.array([float(r[k]) for r in rows])[flying] for k in ("lon", "lat", "alt_m")}
    return cols


def _surface(dem_path, lon, lat):
    """The DEM's own bilinear surface at lon/lat (pixel centres at half-integer indices)."""
    import rasterio
    from scipy.ndimage import map_coordinates

    with rasterio.open(dem_path) as src:
        assert src.crs.to_string() == "EPSG:4326"
        dem = src.read(1).astype(float)
        inv = ~src.transform
    col, row = inv * (np.asarray(lon), np.asarray(lat))
    return map_coordinates(dem, [np.asarray(row) - 0.5, np.asarray(col) - 0.5], order=1, mode="nearest")


def _random_cases(n: int) -> list[tuple]:
    """``n`` rugged missions on seeds no case above uses (100 + i): mountains and canyons in
    turn, both vehicles, the three requests (no ceiling, 120 m, 150 m) and the shapes rotating."""
    shapes = {
        "multirotor": ("triangle", "pyramid", "line", "leader-only"),
        "fixed-wing": ("line", "triangle", "leader-only"),
    }
    out = []
    for i in range(n):
        vehicle = ("multirotor", "fixed-wing")[(i // 2) % 2]
        pick = shapes[vehicle]
        out.append(
            (
                "mountain" if i % 2 == 0 else "canyon",
                vehicle,
                pick[(i // 4) % len(pick)],
                ("none", "120", "150")[i % 3],
                100 + i,
            )
        )
    return out


#: Random rugged missions beside the cases above (``FM2PLAN_RANDOM_MISSIONS`` widens the set).
RANDOM_CASES = _random_cases(max(12, int(os.environ.get("FM2PLAN_RANDOM_MISSIONS", "12"))))


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES, ids=lambda c: "-".join(map(str, c)))
def test_every_uav_tracks_its_height_over_its_own_ground(tmp_path, case):
    _plan_and_measure(tmp_path, *case)


@pytest.mark.slow
@pytest.mark.parametrize("case", RANDOM_CASES, ids=lambda c: "-".join(map(str, c)))
def test_random_rugged_missions_track_their_height_within_the_envelope(tmp_path, case):
    """The same measures on missions the planner was not tuned to, and the independent checker
    on every row: height over the DEM file (between rows too), the envelope, separation, the
    ceiling."""
    mission, out = _plan_and_measure(tmp_path, *case)
    v = [x for x in check_run(mission, out)["violations"] if not x.startswith(COVERAGE_ITEMS)]
    assert v == [], v[:20]


def _plan_and_measure(tmp_path, kind, vehicle, shape, request, seed):
    """``fm2plan run`` on the rugged mission; each UAV's median height over the DEM within the
    tolerance, none under ``min_agl_m`` nor over the ceiling. Returns (mission, output folder)."""
    mission = make_mountain(tmp_path, seed, kind=kind, vehicle=vehicle, shape=shape, request=request)
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(mission), "--out", str(out), "-q"])
    assert r.exit_code == 0, r.output
    m = yaml.safe_load(mission.read_text())
    h, hmin = float(m["flight"]["height_agl_m"]), float(m["flight"]["min_agl_m"])
    ceiling = (m.get("airspace") or {}).get("ceiling_agl_m")
    csvs = sorted(out.glob("*.csv"))
    n_followers = {"leader-only": 0, "pyramid": 4}.get(shape, 2)
    assert {p.stem for p in csvs} == {"leader"} | {f"follower-{k}" for k in range(1, n_followers + 1)}
    for p in csvs:
        a = _rows(p)
        agl = a["alt_m"] - _surface(tmp_path / "dem.tif", a["lon"], a["lat"])
        med = float(np.median(agl))
        if vehicle == "fixed-wing":
            assert h - 0.5 <= med <= 1.25 * h, (p.stem, med)
        else:
            assert 0.9 * h <= med <= 1.1 * h, (p.stem, med)
        assert agl.min() >= hmin - 0.5, (p.stem, float(agl.min()))
        if ceiling is not None:
            assert agl.max() <= float(ceiling) + 0.5, (p.stem, float(agl.max()))
    return mission, out


# --- cliffs beside the leader's track (the formation stage on synthetic terrain) --------------


def _trench_case(rows, cols, offsets):
    from fm2plan.core.clearance import Clearance
    from fm2plan.flight.formation import formation
    from tests.test_formation import FW, KW, _line, _path, _terrain

    h = np.zeros((160, 60))  # 10 m cells
    h[rows, cols] = -200.0  # a trench 200 m deep: deeper than the band under a 150 m ceiling
    ter = _terrain(h)
    kw = {**KW, "envelope": FW, "clearance": Clearance(min_agl_m=30.0, ceiling_agl_m=150.0)}
    return ter, kw, lambda: formation(_path(_line(100.0, 1500.0, 300.0), ter), ter, offsets=offsets, **kw)


def test_a_fixed_wing_follower_closes_in_over_a_trench_it_cannot_dive_into(caplog):
    from tests.test_formation import _triangle, check_formation

    # the trench lies under the right follower's lane (y 250-270; the leader flies y = 300)
    ter, kw, run = _trench_case(slice(60, 70), slice(25, 28), _triangle(80.0))
    with caplog.at_level("INFO", logger="fm2plan.flight.formation"):
        f = run()
    check_formation(f, ter, kw)  # min AGL, envelope, separation, from the tracks
    ceiling = kw["clearance"].ceiling_agl_m
    for tr in f.tracks:
        lo, _ = ter.bounds_at(tr.xyz[:, 0], tr.xyz[:, 1])
        assert (tr.xyz[:, 2] - lo).max() <= ceiling
        assert np.median(tr.agl) == pytest.approx(60.0, abs=1.0), tr.uav
    # follower-2 flies its slot (y = 260) away from the trench and closes in over it
    y, x = f.tracks[2].xyz[:, 1], f.tracks[2].xyz[:, 0]
    assert y.min() == pytest.approx(260.0, abs=0.5)
    assert y[(x > 590.0) & (x < 700.0)].min() >= 275.0
    np.testing.assert_allclose(f.tracks[1].xyz[:, 1], 340.0, atol=1e-6)
    assert "follower-2 closes in" in caplog.text
    assert "follower-1 closes in" not in caplog.text


def test_a_follower_with_no_legal_move_is_refused_where_and_why():
    from fm2plan.errors import InfeasibleError

    # a line follower behind the leader's start meets a trench the leader never flies over
    _, _, run = _trench_case(slice(2, 6), slice(29, 32), ((80.0, 0.0, 0.0),))
    msg = r"follower-1 cannot track the terrain near \(\d+, 300\) on the leader's track: .* above the ceiling"
    with pytest.raises(InfeasibleError, match=msg):
        run()
