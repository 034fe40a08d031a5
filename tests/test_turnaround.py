"""Coverage kept at the turns (issue 11 §4): the zigzag's transects are extended beyond the zone
edges by the turnaround, so that the smoothed leader's rounded turns are flown outside the zones.

Two kinds of test: the geometry of the extension on hand-made zones (ends moved by exactly the
turnaround along their transect, clipped at the grid edge, stopped at another zone, never
crossing), and a property test over seeded random missions (Gaussian mixtures of 1–4 elongated
components, chained into curved zones, over flat and hilly terrain, lane spacings of 3–15 cells,
tube radii of 20–90 m, both vehicles) asserting that the smoothed leader's POC-weighted swath
coverage is at least 98 % of the zigzag's, measured with the independent ``tests.checkers``.

``random_mission`` is also the generator of ``benchmarks/bench_turnaround.py``.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from fm2plan.core.clearance import Clearance
from fm2plan.core.envelope import Envelope
from fm2plan.core.model import Grid, Zone, Zones
from fm2plan.core.terrain import Terrain
from fm2plan.coverage.fit import from_gaussians, mixture_grid
from fm2plan.coverage.patterns.zigzag import default_turnaround_m, zigzag
from fm2plan.coverage.zones import skeleton
from fm2plan.errors import InputError
from fm2plan.flight.smooth import smooth_with_info
from fm2plan.flight.smooth.lift import tube_radius
from fm2plan.flight.smooth.lines import lock_band
from tests.checkers import swath_coverage, transect_segments, transects_cross

CELL = 20.0
GRID = Grid("EPSG:32619", 0.0, 0.0, CELL, 120, 100)
FLIGHT = dict(height_agl_m=60.0, cell_z_m=15.0, saturation_m=30.0)
MIN_AGL_M = 30.0


# ----------------------------------------------------------------------------------------------
# hand-made zones


def _rect_zones(boxes, grid=GRID) -> Zones:
    """Zones that are rectangles of cells ``(i0, i1, j0, j1)`` (half-open), each with a straight
    axis along x through its middle from edge to edge: transects run along y."""
    labels = np.zeros(grid.shape, np.int32)
    zones = []
    for lab, (i0, i1, j0, j1) in enumerate(boxes, start=1):
        labels[i0:i1, j0:j1] = lab
        x0, y = grid.ij_to_xy(i0 - 0.5, 0.5 * (j0 + j1 - 1))
        x1, _ = grid.ij_to_xy(i1 - 0.5, 0.0)
        axis = np.array([[x0, y], [x1, y]], float)
        zones.append(
            Zone(
                label=lab,
                area_m2=(i1 - i0) * (j1 - j0) * grid.cell_area,
                poa=1.0,
                axis=axis,
                outline=np.zeros((0, 2)),
            )
        )
    return Zones(grid=grid, labels=labels, level=1.0, zones=zones)


def _label_at(zs: Zones, p) -> int:
    i, j = np.rint((np.asarray(p) - [zs.grid.x0, zs.grid.y0]) / zs.grid.cell).astype(int)
    if not (0 <= i < zs.grid.nx and 0 <= j < zs.grid.ny):
        return -1
    return int(zs.labels[i, j])


def test_ends_move_by_exactly_the_turnaround_along_the_transect():
    zs = _rect_zones([(20, 90, 30, 70)])
    ta = 70.0
    plain = zigzag(zs, lane_spacing_m=100.0)
    ext = zigzag(zs, lane_spacing_m=100.0, turnaround_m=ta)
    assert len(ext.xy) == len(plain.xy)
    np.testing.assert_array_equal(ext.kind, plain.kind)  # an extension is transect
    np.testing.assert_array_equal(ext.zone, plain.zone)
    segs0, segs1 = transect_segments(plain), transect_segments(ext)
    assert len(segs0) == len(segs1) >= 10
    for (a0, b0, _), (a1, b1, _) in zip(segs0, segs1):
        u = (b0 - a0) / np.linalg.norm(b0 - a0)
        np.testing.assert_allclose(a1, a0 - ta * u, atol=1e-6)
        np.testing.assert_allclose(b1, b0 + ta * u, atol=1e-6)
        # the extensions lie outside the zone, the zone's part of the transect is unchanged
        for p, q in ((a1, a0), (b1, b0)):
            for t in np.linspace(0.1, 1.0, 8):
                assert _label_at(zs, q + t * (p - q) + 0.5 * CELL * (p - q) / ta) == 0
    # the zone's sweep is the same (the links along the edge now run outside it)
    prob = (zs.labels > 0).astype(float)
    c0 = swath_coverage(plain.xy, 100.0, GRID, zs.labels, prob)
    c1 = swath_coverage(ext.xy, 100.0, GRID, zs.labels, prob)
    assert c1[1] >= c0[1] - 1e-9 and c1[1] >= 0.98


def test_extension_is_clipped_at_the_grid_edge():
    zs = _rect_zones([(20, 90, 1, 40)])  # 1 cell from the south edge
    ta = 100.0
    plain = zigzag(zs, lane_spacing_m=100.0)
    ext = zigzag(zs, lane_spacing_m=100.0, turnaround_m=ta)
    xmin, ymin, xmax, ymax = GRID.bounds
    assert np.all(GRID.contains(ext.xy[:, 0], ext.xy[:, 1]))
    for (a0, b0, _), (a1, b1, _) in zip(transect_segments(plain), transect_segments(ext)):
        u = (b0 - a0) / np.linalg.norm(b0 - a0)
        for p0, p1, sgn in ((a0, a1, -1.0), (b0, b1, 1.0)):
            moved = (p1 - p0) @ (sgn * u)
            np.testing.assert_allclose(p1, p0 + moved * sgn * u, atol=1e-6)  # along the transect
            if sgn * u[1] < 0:  # towards the south edge: clipped
                assert moved < ta and abs(p1[1] - ymin) < 1e-3
            else:
                assert abs(moved - ta) < 1e-6


def test_extension_stops_at_another_zone():
    zs = _rect_zones([(20, 90, 10, 40), (20, 90, 44, 80)])  # 4 cells apart in y
    ext = zigzag(zs, lane_spacing_m=100.0, turnaround_m=200.0)
    plain = zigzag(zs, lane_spacing_m=100.0)
    assert transects_cross(ext) == []
    ends0 = {lab: [] for lab in (1, 2)}
    for a, b, lab in transect_segments(plain):
        ends0[lab] += [a, b]
    for a, b, lab in transect_segments(ext):
        for p in (a, b):
            other = 3 - lab
            # never inside the other zone, and the ends facing it stop at its edge (y of the gap)
            assert _label_at(zs, p) in (0, lab)
            for q in np.linspace(0.0, 1.0, 9):
                c = a + q * (b - a)
                assert _label_at(zs, c) != other
    gap_lo, gap_hi = GRID.ij_to_xy(0, 39.5)[1], GRID.ij_to_xy(0, 43.5)[1]
    ys = np.array([p[1] for a, b, _ in transect_segments(ext) for p in (a, b)])
    facing = ys[(ys > gap_lo - 1.0) & (ys < gap_hi + 1.0)]
    assert len(facing) >= 10
    assert np.all((facing >= gap_lo - 1e-6) & (facing <= gap_hi + 1e-6))


def test_converging_lanes_are_extended_without_crossing():
    # a thick horseshoe: transects fan out on the outside, are trimmed where they meet inside
    th = np.radians(np.linspace(0.0, 200.0, 9))
    means = np.array([1200.0, 1000.0]) + 450.0 * np.column_stack([np.cos(th), np.sin(th)])
    m = from_gaussians(means, [[180.0, 160.0]], np.degrees(th) + 90, np.ones(9))
    zs = skeleton(m, GRID, mass=0.85)
    plain = zigzag(zs, lane_spacing_m=80.0)
    ext = zigzag(zs, lane_spacing_m=80.0, turnaround_m=150.0)
    assert transects_cross(plain) == [] and transects_cross(ext) == []
    # every original transect is a part of its extended one
    for (a0, b0, _), (a1, b1, _) in zip(transect_segments(plain), transect_segments(ext)):
        d = b1 - a1
        for p in (a0, b0):
            t = (p - a1) @ d / (d @ d)
            assert -1e-9 <= t <= 1 + 1e-9
            assert np.linalg.norm(a1 + t * d - p) < 1e-6
    prob = mixture_grid(m, GRID)
    c0 = swath_coverage(plain.xy, 80.0, GRID, zs.labels, prob)[1]
    c1 = swath_coverage(ext.xy, 80.0, GRID, zs.labels, prob)[1]
    assert abs(c1 - c0) < 0.01


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf")])
def test_bad_turnaround_names_its_key(bad):
    zs = _rect_zones([(20, 90, 30, 70)])
    with pytest.raises(InputError) as e:
        zigzag(zs, lane_spacing_m=100.0, turnaround_m=bad)
    assert e.value.where == "coverage.turnaround_m"


def test_default_turnaround():
    mr = Envelope()
    assert default_turnaround_m(
        tube_radius_m=45.0, lane_spacing_m=150.0, cell_m=15.0, envelope=mr
    ) == pytest.approx(60.0)
    # the tube cannot be wider than half the spacing
    assert default_turnaround_m(
        tube_radius_m=90.0, lane_spacing_m=100.0, cell_m=10.0, envelope=None
    ) == pytest.approx(60.0)
    fw = Envelope(
        vehicle="fixed-wing",
        max_speed_mps=22.0,
        cruise_speed_mps=20.0,
        min_speed_mps=15.0,
        max_bank_deg=30.0,
        max_accel_mps2=2.5,
    )
    r_turn = 20.0**2 / 2.5  # accel-limited: 160 m
    assert default_turnaround_m(
        tube_radius_m=45.0, lane_spacing_m=150.0, cell_m=15.0, envelope=fw
    ) == pytest.approx(r_turn)
    slow = Envelope(
        vehicle="fixed-wing", max_speed_mps=8.0, cruise_speed_mps=6.0, min_speed_mps=4.5, max_bank_deg=30.0
    )
    assert default_turnaround_m(
        tube_radius_m=45.0, lane_spacing_m=150.0, cell_m=15.0, envelope=slow
    ) == pytest.approx(60.0)
    # the default reaches at least as far as the smooth stage starts putting its path back on
    # the lines (plus a cell), whatever radius it keeps
    for r in (10.0, 30.0, 45.0, 90.0, 400.0):
        for sp in (30.0, 60.0, 150.0, 300.0):
            for cell in (5.0, 15.0, 30.0):
                used = tube_radius(r, sp, cell)
                lock_from = lock_band(used, cell)[0]
                assert (
                    default_turnaround_m(tube_radius_m=r, lane_spacing_m=sp, cell_m=cell, envelope=None)
                    >= lock_from + cell - 1e-9
                )


# ----------------------------------------------------------------------------------------------
# random missions


def random_mission(seed: int) -> SimpleNamespace:
    """A seeded random mission on a synthetic terrain: ``grid``, ``mixture``, ``terrain``,
    ``lane_spacing_m``, ``tube_radius_m``, ``mass``, ``envelope``, ``relief`` ("flat" | "hills").

    1–4 Gaussian components, elongated (minor/major 0.25–1), chained along a drifting heading so
    that they merge into curved zones (or, for some, placed anywhere: several zones); 160×160
    cells of 10, 15 or 20 m; flat ground or 2–6 random hills and hollows (up to 500 m); a lane
    spacing of 3–15 cells; a tube radius of 20–90 m; a multirotor or (one in four) a fixed-wing.
    """
    rng = np.random.default_rng(seed)
    cell = float(rng.choice([10.0, 15.0, 20.0]))
    n = 160
    grid = Grid("EPSG:32619", 0.0, 0.0, cell, n, n)
    L = n * cell
    k = int(rng.integers(1, 5))
    heading = rng.uniform(0, 180)
    means, sig, ang = [], [], []
    for i in range(k):
        if i == 0:
            p = rng.uniform(0.3 * L, 0.7 * L, 2)
        else:
            heading += rng.uniform(-50, 50)
            step = rng.uniform(0.08, 0.2) * L
            p = means[-1] + step * np.array(
                [math.cos(math.radians(heading)), math.sin(math.radians(heading))]
            )
            if rng.random() < 0.3:
                p = rng.uniform(0.2 * L, 0.8 * L, 2)
        means.append(np.clip(p, 0.15 * L, 0.85 * L))
        s1 = rng.uniform(0.04, 0.12) * L
        sig.append([s1, s1 * rng.uniform(0.25, 1.0)])
        ang.append(heading + rng.uniform(-20, 20))
    mixture = from_gaussians(np.array(means), np.array(sig), np.array(ang), rng.uniform(0.5, 1.5, k))
    X, Y = grid.mesh()
    if rng.random() < 0.4:
        h, relief = np.zeros(grid.shape), "flat"
    else:
        h, relief = np.full(grid.shape, 300.0), "hills"
        for _ in range(int(rng.integers(2, 7))):
            c = rng.uniform(0, L, 2)
            s = rng.uniform(0.05, 0.3) * L
            d2 = (X - c[0]) ** 2 + (Y - c[1]) ** 2
            h = h + rng.uniform(-200, 500) * np.exp(-d2 / (2 * s * s))
    spacing = cell * float(rng.integers(3, 16))
    radius = float(rng.choice([20.0, 30.0, 45.0, 60.0, 90.0]))
    mass = float(rng.uniform(0.75, 0.92))
    if rng.random() < 0.25:
        cruise = float(rng.uniform(12.0, 20.0))
        env = Envelope(
            vehicle="fixed-wing",
            max_speed_mps=cruise * 1.2,
            cruise_speed_mps=cruise,
            min_speed_mps=0.75 * cruise,
            max_bank_deg=30.0,
            max_climb_mps=5.0,
            max_descent_mps=5.0,
        )
    else:
        env = Envelope()
    return SimpleNamespace(
        seed=seed,
        grid=grid,
        mixture=mixture,
        terrain=Terrain.from_array(h, grid),
        lane_spacing_m=spacing,
        tube_radius_m=radius,
        mass=mass,
        envelope=env,
        relief=relief,
    )


def plan(ms: SimpleNamespace, turnaround_m: float | None = None):
    """Zones, zigzag (default turnaround unless given), smoothed leader and info of a mission,
    as the pipeline runs those stages."""
    zs = skeleton(ms.mixture, ms.grid, mass=ms.mass)
    ta = turnaround_m
    if ta is None:
        ta = default_turnaround_m(
            tube_radius_m=ms.tube_radius_m,
            lane_spacing_m=ms.lane_spacing_m,
            cell_m=ms.grid.cell,
            envelope=ms.envelope,
        )
    path = zigzag(zs, lane_spacing_m=ms.lane_spacing_m, start_xy=(ms.grid.x0, ms.grid.y0), turnaround_m=ta)
    clearance = Clearance.over(ms.terrain, min_agl_m=MIN_AGL_M)
    leader, info = smooth_with_info(
        path, ms.terrain, tube_radius_m=ms.tube_radius_m, clearance=clearance, **FLIGHT
    )
    return zs, path, leader, info


@pytest.mark.parametrize("seed", range(12))
def test_leader_keeps_98_percent_of_the_zigzag_coverage(seed):
    ms = random_mission(seed)
    zs, path, leader, info = plan(ms)
    prob = mixture_grid(ms.mixture, ms.grid)
    zz = swath_coverage(path.xy, ms.lane_spacing_m, ms.grid, zs.labels, prob)[1]
    lead = swath_coverage(leader.xyz[:, :2], ms.lane_spacing_m, ms.grid, zs.labels, prob)[1]
    assert zz >= 0.95
    assert lead >= 0.98 * zz, (ms.relief, ms.lane_spacing_m, ms.tube_radius_m, zz, lead)
    # the turnaround changes the zigzag's own sweep of the zones by a sliver at most (the links
    # between lane ends now run outside the zone: the fan gaps of curved zones at their edge)
    plain = zigzag(zs, lane_spacing_m=ms.lane_spacing_m, start_xy=(ms.grid.x0, ms.grid.y0))
    zz0 = swath_coverage(plain.xy, ms.lane_spacing_m, ms.grid, zs.labels, prob)[1]
    assert zz >= zz0 - 0.01
    assert np.all(ms.grid.contains(path.xy[:, 0], path.xy[:, 1]))
    assert transects_cross(path) == []
