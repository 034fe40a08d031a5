"""Tests of ``fm2plan.flight.smooth`` on synthetic terrain (flat sea, steep ridge, valley, massif).

Every yardstick here is computed independently of the stage: heights from the DEM array with
scipy's bilinear interpolator (not ``Terrain.height_at``), coverage from a swath around the
ground track, turn and climb angles from the resampled polyline, the tube from scipy's exact
Euclidean distance transform.

Golden file: ``tests/data/smooth_golden.npz``; regenerate on purpose only with
``python -m tests.test_smooth --regenerate``.
"""

from __future__ import annotations

import logging
import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fm2plan.core.clearance import Clearance
from fm2plan.core.model import TRANSECT, TRANSIT, Grid, Path2D
from fm2plan.core.terrain import Terrain
from fm2plan.coverage.patterns.zigzag import default_turnaround_m
from fm2plan.errors import InfeasibleError, InputError, MissionError
from fm2plan.flight import smooth as sm
from fm2plan.flight.smooth import lift, march
from fm2plan.flight.smooth.tube import tube_and_free, tube_region

GOLDEN = Path(__file__).parent / "data" / "smooth_golden.npz"
CELL = 15.0
PARAMS = dict(height_agl_m=60.0, min_agl_m=30.0, cell_z_m=15.0, tube_radius_m=45.0, saturation_m=30.0)
# The pipeline's automatic turnaround for these parameters (the lawnmowers below are extended by
# it where coverage is measured, as the zigzag stage extends its transects).
TURNAROUND = default_turnaround_m(
    tube_radius_m=PARAMS["tube_radius_m"], lane_spacing_m=150.0, cell_m=CELL, envelope=None
)
# Stated tolerance on the height above smooth ground: one vertical cell (the free part of the tube
# is quantised to cell_z_m levels, and the path flies through its middle).
AGL_TOL_M = 15.0


# ----------------------------------------------------------------------------------------------
# synthetic inputs and independent yardsticks


def lawnmower(x0, x1, y0, y1, spacing, *, along="y") -> Path2D:
    """Boustrophedon over a rectangle: transects along ``along``, ``spacing`` apart."""
    pts = []
    if along == "y":
        for k, x in enumerate(np.arange(x0, x1 + 1e-9, spacing)):
            a, b = (y0, y1) if k % 2 == 0 else (y1, y0)
            pts += [(x, a), (x, b)]
    else:
        for k, y in enumerate(np.arange(y0, y1 + 1e-9, spacing)):
            a, b = (x0, x1) if k % 2 == 0 else (x1, x0)
            pts += [(a, y), (b, y)]
    xy = np.array(pts, float)
    kind = np.full(len(xy), TRANSIT, np.int8)
    kind[0::2] = TRANSECT
    return Path2D(xy=xy, kind=kind, zone=np.ones(len(xy), np.int32), lane_spacing_m=float(spacing))


def with_turnaround(p: Path2D, by: float, *, ends: bool = True) -> Path2D:
    """``p`` with every transect end moved ``by`` metres further along its transect (an
    independent implementation of the zigzag's turnaround); ``ends=False`` leaves the path's
    first and last vertices where they are."""
    xy = p.xy.copy()
    for i in range(len(xy) - 1):
        if p.kind[i] != TRANSECT:
            continue
        a, b = p.xy[i], p.xy[i + 1]
        u = (b - a) / np.linalg.norm(b - a)
        if ends or i > 0:
            xy[i] = a - by * u
        if ends or i + 1 < len(xy) - 1:
            xy[i + 1] = b + by * u
    return Path2D(xy=xy, kind=p.kind, zone=p.zone, lane_spacing_m=p.lane_spacing_m)


def terrain(kind: str, nx=110, ny=100, x0=500_000.0, y0=4_900_000.0) -> Terrain:
    g = Grid("EPSG:32619", x0, y0, CELL, nx, ny)
    X, Y = g.mesh()
    u = (X - x0) / CELL
    v = (Y - y0) / CELL
    if kind == "sea":
        h = np.zeros(g.shape)
    elif kind == "ridge":  # a ridge along y, up to ~54° flanks, 400 m high
        h = 200.0 + 400.0 * np.exp(-(((u - nx / 2) * CELL / 250.0) ** 2))
    elif kind == "valley":  # a smooth valley along x, 250 m deep, gentle flanks (≤ 30°)
        h = 800.0 - 250.0 * np.exp(-(((v - ny / 2) * CELL / 400.0) ** 2)) + 0.02 * (X - x0)
    elif kind == "massif":  # 1,200 m of relief
        h = 300.0 + 1200.0 * np.exp(-(((u - nx / 2) ** 2 + (v - ny / 2) ** 2) * CELL**2) / (2 * 450.0**2))
    else:
        raise ValueError(kind)
    return Terrain.from_array(h, g)


def dem_height(t: Terrain, x, y) -> np.ndarray:
    """Bilinear DEM height, independently of Terrain.height_at."""
    from scipy.interpolate import RegularGridInterpolator

    f = RegularGridInterpolator((t.grid.xs, t.grid.ys), t.height, method="linear")
    return f(np.column_stack([np.asarray(x).ravel(), np.asarray(y).ravel()]))


def resample(p, step):
    p = np.asarray(p, float)
    d = np.linalg.norm(np.diff(p, axis=0), axis=1)
    p = p[np.concatenate([[True], d > 0])]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    n = max(int(math.ceil(s[-1] / step)), 1)
    t = np.linspace(0, s[-1], n + 1)
    return np.column_stack([np.interp(t, s, p[:, k]) for k in range(p.shape[1])])


def max_turn_deg_per_m(p, step=CELL):
    """Largest heading change between successive steps of the resampled polyline, per metre."""
    q = resample(p, step)
    d = np.diff(q, axis=0)
    u = d / np.linalg.norm(d, axis=1)[:, None]
    ang = np.degrees(np.arccos(np.clip((u[:-1] * u[1:]).sum(1), -1, 1)))
    return float(ang.max() / step)


def max_climb_deg(p, step=CELL):
    q = resample(p, step)
    d = np.diff(q, axis=0)
    return float(np.degrees(np.arctan2(np.abs(d[:, 2]), np.hypot(d[:, 0], d[:, 1]))).max())


def fine_grid(t: Terrain, k: int = 3) -> Grid:
    """The terrain's extent at cells ``k`` times smaller (coverage without knife edges)."""
    g = t.grid
    c = g.cell / k
    return Grid(g.crs, g.x0 - 0.5 * g.cell + 0.5 * c, g.y0 - 0.5 * g.cell + 0.5 * c, c, g.nx * k, g.ny * k)


def gaussian_poc(t: Terrain, centre, sigma):
    """Gaussian probability of containment per cell of :func:`fine_grid`."""
    X, Y = fine_grid(t).mesh()
    return np.exp(-((X - centre[0]) ** 2 + (Y - centre[1]) ** 2) / (2 * sigma**2))


def coverage(track_xy, width, t: Terrain, poc, grid: Grid | None = None) -> float:
    """POC-weighted share of the (fine) cells within width/2 of the ground track.

    The distance to the track is the distance to its points resampled every metre (a KD-tree;
    it exceeds the distance to the polyline by millimetres at the swath edge).
    """
    from scipy.spatial import cKDTree

    fg = grid or fine_grid(t)
    dense = resample(track_xy, 1.0)
    X, Y = fg.mesh()
    d, _ = cKDTree(dense).query(
        np.column_stack([X.ravel(), Y.ravel()]), distance_upper_bound=0.5 * width + 1.0
    )
    cov = (d <= 0.5 * width + 1e-3).reshape(X.shape)
    return float(poc[cov].sum() / poc.sum())


def test_coverage_yardstick_agrees_with_the_shared_checker(cases):
    """Cross-check of the KD-tree coverage against ``tests/checkers.swath_coverage`` (exact)."""
    checkers = pytest.importorskip("tests.checkers")
    t, p, out, info = cases["sea"]
    X, Y = t.grid.mesh()
    poc = np.exp(-((X - X.mean()) ** 2 + (Y - Y.mean()) ** 2) / (2 * 400.0**2))
    width = p.lane_spacing_m - 10.0  # no cell centre on the swath edge
    for track in (p.xy, out.xyz[:, :2]):
        ref = checkers.swath_coverage(track, width, t.grid, np.ones(t.grid.shape, bool), poc)[1]
        assert abs(coverage(track, width, t, poc, grid=t.grid) - ref) <= 1e-3


def with_clearance(t: Terrain, **kw) -> dict:
    """``kw`` with its ``min_agl_m``, ``ceiling_agl_m``, ``forbidden`` and ``obstacle_top`` made
    one ``clearance`` over ``t`` (what :func:`fm2plan.flight.smooth.smooth` takes)."""
    clearance = Clearance.over(
        t,
        min_agl_m=kw.pop("min_agl_m"),
        ceiling_agl_m=kw.pop("ceiling_agl_m", None),
        no_fly=kw.pop("forbidden", None),
        obstacle_top=kw.pop("obstacle_top", None),
    )
    return dict(kw, clearance=clearance)


def run(t: Terrain, p: Path2D, **kw):
    args = dict(PARAMS)
    args.update(kw)
    return sm.smooth_with_info(p, t, **with_clearance(t, **args))


# ----------------------------------------------------------------------------------------------
# cases (computed once per module: the numba kernels compile on the first)


def _case(kind, along="y", spacing=150.0):
    t = terrain(kind)
    g = t.grid
    x0, y0 = g.x0 + 10 * CELL, g.y0 + 10 * CELL
    x1, y1 = g.x0 + (g.nx - 11) * CELL, g.y0 + (g.ny - 11) * CELL
    p = with_turnaround(lawnmower(x0, x1, y0, y1, spacing, along=along), TURNAROUND)
    out, info = run(t, p)
    return t, p, out, info


@pytest.fixture(scope="module")
def cases():
    return {"sea": _case("sea"), "ridge": _case("ridge", along="x"), "valley": _case("valley", along="y")}


@pytest.mark.parametrize("kind", ["sea", "ridge", "valley"])
def test_never_below_min_agl_from_the_dem(cases, kind):
    t, p, out, info = cases[kind]
    h = dem_height(t, out.xyz[:, 0], out.xyz[:, 1])
    agl = out.xyz[:, 2] - h
    assert agl.min() >= PARAMS["min_agl_m"] - 1e-6
    np.testing.assert_allclose(out.agl, agl, atol=1e-6)
    # the safety raise is a last resort, not what keeps the path up: on smooth terrain it is unused
    if kind != "ridge":
        assert info["raised_points"] == 0
    assert info["max_raise_m"] <= PARAMS["cell_z_m"]


@pytest.mark.parametrize("kind", ["sea", "valley"])
def test_height_follows_the_desired_agl_over_smooth_terrain(cases, kind):
    t, p, out, info = cases[kind]
    agl = out.xyz[:, 2] - dem_height(t, out.xyz[:, 0], out.xyz[:, 1])
    assert np.abs(agl - PARAMS["height_agl_m"]).max() <= AGL_TOL_M
    # and on average much closer than the tolerance
    assert abs(np.median(agl) - PARAMS["height_agl_m"]) <= 0.5 * AGL_TOL_M


@pytest.mark.parametrize("kind", ["sea", "ridge", "valley"])
def test_ends_at_the_zigzag_ends_and_ideal_is_the_lifted_zigzag(cases, kind):
    t, p, out, info = cases[kind]
    np.testing.assert_allclose(out.xyz[0, :2], p.xy[0], atol=1e-6)
    np.testing.assert_allclose(out.xyz[-1, :2], p.xy[-1], atol=1e-6)
    ideal = out.ideal
    np.testing.assert_allclose(
        ideal[:, 2] - dem_height(t, ideal[:, 0], ideal[:, 1]), PARAMS["height_agl_m"], atol=1e-6
    )
    steps = np.linalg.norm(np.diff(ideal[:, :2], axis=0), axis=1)
    assert steps.max() <= CELL + 1e-9
    # every zigzag vertex is on the ideal path
    from tests.checkers import point_polyline_distance

    assert point_polyline_distance(p.xy, ideal[:, :2]).max() < 1e-6
    steps3 = np.linalg.norm(np.diff(out.xyz, axis=0), axis=1)
    assert steps3.max() <= CELL + 1e-6 and out.nz == info["nz"] > 0


@pytest.mark.parametrize("kind", ["sea", "ridge", "valley"])
def test_coverage_at_least_98_percent_of_the_zigzag(cases, kind):
    t, p, out, info = cases[kind]
    g = t.grid
    centre = (g.x0 + 0.5 * (g.nx - 1) * CELL, g.y0 + 0.5 * (g.ny - 1) * CELL)
    poc = gaussian_poc(t, centre, 400.0)
    raw = coverage(p.xy, p.lane_spacing_m, t, poc)
    smooth = coverage(out.xyz[:, :2], p.lane_spacing_m, t, poc)
    assert raw > 0.5
    assert smooth >= 0.98 * raw


@pytest.mark.parametrize("kind", ["sea", "ridge", "valley"])
def test_smoother_than_the_zigzag(cases, kind):
    t, p, out, info = cases[kind]
    turn_zz = max_turn_deg_per_m(out.ideal)
    turn = max_turn_deg_per_m(out.xyz)
    # zigzag corners turn 90° within two resampled steps; the smoothed U-turns take the tube's room
    assert turn_zz >= 45.0 / CELL - 1e-6
    assert turn <= 0.5 * turn_zz
    assert turn <= 1.6  # deg/m, a turn radius of 36 m or more
    climb = max_climb_deg(out.xyz)
    climb_ideal = max_climb_deg(out.ideal)
    if kind == "sea":
        assert climb <= 1.0
    else:
        # measured: ridge 59.5° vs 53.9° for the lifted zigzag, valley 30.9° vs 28.2°: the
        # path's height above ground varies by a few metres over a flank (cell_z_m levels)
        assert climb <= climb_ideal + 8.0


def test_ridge_climb_is_bounded_and_not_steeper_than_the_terrain_allows(cases):
    t, p, out, info = cases["ridge"]
    climb = max_climb_deg(out.xyz)
    assert climb <= 60.0


# ----------------------------------------------------------------------------------------------
# the tube


def test_tube_matches_an_exact_ellipsoid_dilation():
    """The sparse dilation equals a KD-tree query in the metric where the ellipsoid is a ball."""
    from scipy.spatial import cKDTree

    t = terrain("valley", nx=60, ny=50)
    g = t.grid
    cz, r, rz = 10.0, 40.0, 25.0
    rng = np.random.default_rng(3)
    xy = np.column_stack([g.x0 + rng.uniform(8, 50, 6) * CELL, g.y0 + rng.uniform(8, 40, 6) * CELL])
    dense, _, _ = lift.densify(xy, 0.5 * CELL)
    centre = np.column_stack([dense, t.height_at(dense[:, 0], dense[:, 1]) + 60.0])
    z0 = cz * math.floor((centre[:, 2].min() - 100) / cz)
    nz = int((centre[:, 2].max() + 100 - z0) / cz)
    reg = tube_region(centre, t, z0=z0, nz=nz, cz=cz, r=r, rz=rz)
    hm = lift.FootprintMax(t)
    tube, free = tube_and_free(centre, t, hm, reg, z0=z0, cz=cz, r=r, rz=rz, min_agl_m=30.0)
    a, b, c = np.meshgrid(*[np.arange(n) for n in reg.shape], indexing="ij")
    vox = np.column_stack(
        [
            g.x0 + (reg.i0 + a.ravel()) * CELL,
            g.y0 + (reg.j0 + b.ravel()) * CELL,
            z0 + (reg.k0 + c.ravel()) * cz,
        ]
    )
    scale = np.array([1 / r, 1 / r, 1 / rz])
    d, _ = cKDTree(centre * scale).query(vox * scale, distance_upper_bound=2.0)
    ref = (d <= 1.0 + 1e-9).reshape(reg.shape)
    assert tube.sum() > 100
    np.testing.assert_array_equal(tube, ref)
    # the region holds the tube with its one-voxel rim and no more than a couple of voxels extra
    assert not tube[0].any() and not tube[-1].any() and not tube[:, 0].any() and not tube[:, -1].any()
    span = [np.flatnonzero(tube.any(axis=tuple(a for a in range(3) if a != ax))) for ax in range(3)]
    for ax in range(3):
        assert reg.shape[ax] - (span[ax][-1] - span[ax][0] + 1) <= 6
    # free voxels are at least min_agl above the bilinear ground anywhere in their cell
    a, b, c = np.nonzero(free & tube)
    for dx, dy in [
        (-0.5, -0.5),
        (0.5, 0.5),
        (-0.5, 0.5),
        (0.5, -0.5),
        (0, 0),
        (0.5, 0),
        (0, -0.5),
        (0.2, 0.4),
        (-0.3, 0.1),
    ]:
        x = g.x0 + (reg.i0 + a + dx) * CELL
        y = g.y0 + (reg.j0 + b + dy) * CELL
        z = z0 + (reg.k0 + c) * cz
        inside = g.contains(x, y)
        assert np.all(z[inside] - dem_height(t, x[inside], y[inside]) >= 30.0 - 1e-6)


@pytest.mark.parametrize("walls", [[(5, 4)], [(5, 4), (4, 5)]], ids=["one-corner", "both-corners"])
def test_the_centre_chain_goes_round_or_over_a_wall_between_diagonal_cells(walls):
    """Two consecutive centre points in diagonal cells beside a wall one cell wide (a cliff
    narrower than a cell): the face-connected chain of the tube must not step through the wall
    cell below its floor, where the FMM has no way. It takes the other corner when that one is
    free, else climbs over the wall; every chain voxel is then free of the ground (the bilinear
    surface sampled here, not the planner's footprint kernel) and the chain joins its ends."""
    from scipy import ndimage

    from fm2plan.flight.smooth.tube import path_voxels

    h = np.zeros((10, 10))
    for w in walls:
        h[w] = 200.0
    t = Terrain(grid=Grid(x0=0.0, y0=0.0, cell=30.0, nx=10, ny=10, crs="EPSG:32633"), height=h)
    cz = 15.0
    centre = np.array([[4 * 30.0, 4 * 30.0, 150.0], [5 * 30.0, 5 * 30.0, 150.0]])
    z0, nz = 0.0, 30
    # a region tall enough to hold the level over the wall (the ellipsoids are left out: r = 0)
    reg = tube_region(centre, t, z0=z0, nz=nz, cz=cz, r=0.0, rz=120.0)
    hm = lift.FootprintMax(t)
    _, free = tube_and_free(centre, t, hm, reg, z0=z0, cz=cz, r=0.0, rz=120.0, min_agl_m=30.0)
    lo = np.array([reg.i0, reg.j0, reg.k0])
    chain = path_voxels(centre, t, z0, cz, free=free, lo=lo)
    # the ground the chain's voxels stand over, sampled densely on each cell's footprint
    for i, j, k in chain:
        f = np.linspace(-0.5, 0.5, 21)
        x, y = np.meshgrid((i + f) * 30.0, (j + f) * 30.0)
        ok = t.grid.contains(x.ravel(), y.ravel())
        ground = dem_height(t, x.ravel()[ok], y.ravel()[ok]).max()
        assert z0 + k * cz >= ground + 30.0 - 1e-6, ((i, j, k), ground)
    box = np.zeros(reg.shape, bool)
    box[tuple((chain - lo).T)] = True
    lab, _ = ndimage.label(box)  # 6-connected
    ends = [tuple(int(v) for v in c) for c in chain[:2] - lo]
    assert lab[ends[0]] and lab[ends[0]] == lab[ends[1]]
    over = [tuple(w) for w in walls]
    through = {(int(i), int(j)) for i, j, _ in chain} & set(over)
    assert bool(through) == (len(walls) == 2)  # round the wall when a corner is free
    # without the free voxels the chain steps straight through the wall cell below its floor
    bare = path_voxels(centre, t, z0, cz)
    assert any((int(i), int(j)) == (5, 4) and z0 + k * cz < 230.0 for i, j, k in bare)


def test_region_follows_the_path_not_the_map(caplog):
    """A 2,000×2,000-cell DEM with a small zigzag allocates only the tube's neighbourhood."""
    n = 2000
    g = Grid("EPSG:32619", 0.0, 0.0, CELL, n, n)
    # 1,000 m of relief over the map, gentle under the path
    i = np.arange(n)
    h = 500.0 + 500.0 * np.sin(i / 300.0)[:, None] * np.cos(i / 250.0)[None, :]
    t = Terrain.from_array(h, g)
    p = lawnmower(15_000.0, 15_600.0, 12_000.0, 12_900.0, 150.0)
    with caplog.at_level(logging.INFO, logger="fm2plan.flight.smooth"):
        out, info = run(t, p)
    tube_box = (600 + 2 * 45) / CELL * (900 + 2 * 45) / CELL  # x/y cells of the tube's box
    for reg in info["regions"]:
        assert reg.shape[0] * reg.shape[1] <= 1.3 * tube_box
    assert info["region_voxels"] <= 3 * tube_box * info["nz"]
    assert info["nz"] * PARAMS["cell_z_m"] < 0.6 * (h.max() - h.min())  # the map's relief is not allocated
    assert any(f"nz={info['nz']}" in r.getMessage() for r in caplog.records)
    agl = out.xyz[:, 2] - dem_height(t, out.xyz[:, 0], out.xyz[:, 1])
    assert agl.min() >= 30.0 - 1e-6


def test_1200_m_of_relief_fits_and_nz_is_reported():
    t = terrain("massif", nx=120, ny=120)
    g = t.grid
    p = lawnmower(g.x0 + 10 * CELL, g.x0 + 109 * CELL, g.y0 + 10 * CELL, g.y0 + 109 * CELL, 150.0)
    out, info = run(t, p)
    ground = dem_height(t, out.ideal[:, 0], out.ideal[:, 1])
    assert ground.max() - ground.min() > 1000.0
    z_lo = info["z0"]
    z_hi = info["z0"] + (out.nz - 1) * PARAMS["cell_z_m"]
    assert z_lo <= out.ideal[:, 2].min() - 30.0 and z_hi >= out.ideal[:, 2].max() + 30.0
    agl = out.xyz[:, 2] - dem_height(t, out.xyz[:, 0], out.xyz[:, 1])
    assert agl.min() >= 30.0 - 1e-6
    # on flanks up to ~58° the clearance from the slope (what W measures) exceeds the vertical
    # height above ground: the path flies higher there, but not wildly
    assert np.median(agl) <= 60.0 / math.cos(math.radians(58.0))


@pytest.mark.parametrize("seed", range(6))
def test_capped_tubes_of_adjacent_transects_are_not_connected(seed):
    """Two parallel transects at any heading and offset: their tubes (at the capped radius) are
    two separate face-connected components, so no wave can short-cut between them."""
    from scipy import ndimage

    rng = np.random.default_rng(seed)
    t = terrain("sea", nx=70, ny=70)
    g = t.grid
    spacing = float(rng.choice([60.0, 75.0, 90.0, 150.0]))
    r = lift.tube_radius(1e3, spacing, CELL)
    ang = rng.uniform(0, np.pi)
    u = np.array([np.cos(ang), np.sin(ang)])
    v = np.array([-u[1], u[0]])
    c = np.array([g.x0 + 35 * CELL, g.y0 + 35 * CELL]) + rng.uniform(-CELL, CELL, 2)
    lanes = []
    for o in (-0.5 * spacing, 0.5 * spacing):
        xy = np.array([c + o * v - 300 * u, c + o * v + 300 * u])
        d, _, _ = lift.densify(xy, 0.5 * CELL)
        lanes.append(np.column_stack([d, np.full(len(d), 60.0)]))
    both = np.vstack(lanes)
    z0, nz, cz = 0.0, 20, 15.0
    reg = tube_region(both, t, z0=z0, nz=nz, cz=cz, r=r, rz=30.0)
    hm = lift.FootprintMax(t)
    tubes = [tube_and_free(ln, t, hm, reg, z0=z0, cz=cz, r=r, rz=30.0, min_agl_m=30.0)[0] for ln in lanes]
    assert not (tubes[0] & tubes[1]).any()
    _, n = ndimage.label(tubes[0] | tubes[1])
    assert n == 2
    assert r >= 0.45 * spacing - 0.55 * CELL - 1e-9  # not reduced more than needed


def test_wide_tube_is_reduced_and_every_transect_is_visited(caplog):
    """A tube radius larger than the lane spacing would let the path short-cut between lanes."""
    t = terrain("valley", nx=80, ny=70)
    g = t.grid
    p = lawnmower(g.x0 + 8 * CELL, g.x0 + 70 * CELL, g.y0 + 8 * CELL, g.y0 + 60 * CELL, 90.0)
    with caplog.at_level(logging.WARNING, logger="fm2plan.flight.smooth"):
        out, info = run(t, p, tube_radius_m=120.0, saturation_m=60.0)
    assert info["tube_radius_m"] <= 0.45 * 90.0
    assert any("reduced" in r.getMessage() for r in caplog.records)
    from tests.checkers import point_polyline_distance

    track = out.xyz[:, :2]
    for k in range(0, len(p.xy) - 1, 2):  # every transect, along its middle 80 %
        a, b = p.xy[k], p.xy[k + 1]
        s = np.linspace(0.1, 0.9, 25)[:, None]
        d = point_polyline_distance(a + s * (b - a), track)
        assert d.max() <= 0.25 * p.lane_spacing_m, f"transect {k // 2} not followed"
    # and in the zigzag's order: the nearest path index along the transects increases
    mids = 0.5 * (p.xy[0::2] + p.xy[1::2])
    order = [int(np.argmin(np.linalg.norm(track - m, axis=1))) for m in mids]
    assert order == sorted(order)


@pytest.mark.parametrize("kind, along", [("valley", "y"), ("ridge", "x")])
def test_pieces_agree_with_one_wave_over_the_whole_tube(kind, along):
    """Planning in pieces joined past their joins gives the path of a single FM² wave."""
    t = terrain(kind, nx=80, ny=70)
    g = t.grid
    p = lawnmower(g.x0 + 8 * CELL, g.x0 + 70 * CELL, g.y0 + 8 * CELL, g.y0 + 60 * CELL, 150.0, along=along)
    one, i1 = run(t, p, piece_cells=1e6)
    many, i2 = run(t, p, piece_cells=40)
    assert i1["pieces"] == 1 and i2["pieces"] >= 8
    from scipy.spatial import cKDTree

    d, _ = cKDTree(resample(one.xyz, 1.0)).query(many.xyz)
    assert d.max() <= 0.5 * CELL  # measured: 2.4 m at most
    assert max_turn_deg_per_m(many.xyz) <= max_turn_deg_per_m(one.xyz) + 0.2


@pytest.mark.parametrize("kind", ["valley", "ridge"])
def test_pieces_made_ahead_in_threads_give_the_same_path(kind, monkeypatch):
    """The pieces' set-ups made ahead by other threads (``fm2plan.runtime.threads``) change nothing: the
    same bytes with 1, 2 and 3 threads, also when a set-up made without the start has to be made
    again (a region that the start enlarges)."""
    from fm2plan.runtime import threads as parallel

    t = terrain(kind, nx=80, ny=70)
    g = t.grid
    p = lawnmower(g.x0 + 8 * CELL, g.x0 + 70 * CELL, g.y0 + 8 * CELL, g.y0 + 60 * CELL, 150.0)
    runs = {}
    for n in (1, 2, 3):
        monkeypatch.setenv("FM2PLAN_THREADS", str(n))
        assert parallel.threads() == n
        runs[n], info = run(t, p, piece_cells=40)
        assert info["pieces"] >= 8
    assert runs[1].xyz.tobytes() == runs[2].xyz.tobytes() == runs[3].xyz.tobytes()
    made = []
    real = march.piece_setup
    shift = [False]

    def counted(centre, ends, *a, **kw):  # shifted: set-ups made ahead a cell off
        import dataclasses

        made.append(len(ends))
        got = real(centre, ends, *a, **kw)
        import threading

        if not shift[0] or not threading.current_thread().name.startswith("fm2plan-smooth"):
            return got
        return dataclasses.replace(got, reg=dataclasses.replace(got.reg, i0=got.reg.i0 + 1))

    monkeypatch.setattr(march, "piece_setup", counted)
    monkeypatch.setenv("FM2PLAN_THREADS", "2")
    run(t, p, piece_cells=40)
    ahead, again = made.count(1), made.count(2)
    assert ahead == info["pieces"] and again == 0  # every set-up made ahead is used
    made.clear()
    shift[0] = True
    redone, _ = run(t, p, piece_cells=40)
    assert redone.xyz.tobytes() == runs[1].xyz.tobytes()
    assert made.count(1) + made.count(2) == 2 * info["pieces"]  # every one made again
    with parallel.limited(1):
        assert parallel.threads() == 1


def test_path_on_the_grid_border():
    t = terrain("valley", nx=50, ny=40)
    g = t.grid
    xmin, ymin, xmax, ymax = g.bounds
    p = lawnmower(xmin + 1.0, xmax - 1.0, ymin + 1.0, ymax - 1.0, 150.0)
    out, info = run(t, p)
    agl = out.xyz[:, 2] - dem_height(
        t, np.clip(out.xyz[:, 0], g.x0, g.xs[-1]), np.clip(out.xyz[:, 1], g.y0, g.ys[-1])
    )
    assert agl.min() >= 30.0 - 1e-6
    assert np.all(g.contains(out.xyz[:, 0], out.xyz[:, 1]))
    np.testing.assert_allclose(out.xyz[[0, -1], :2], p.xy[[0, -1]], atol=1e-6)


def test_lanes_closer_than_the_grid_resolves_are_lifted_not_smoothed(caplog):
    """Lanes 30 m apart on 15 m cells cannot be kept apart by any tube wall: the stage says so
    and returns the lifted zigzag (same ground track, so the same coverage), still safe."""
    t = terrain("ridge", nx=60, ny=50)
    g = t.grid
    p = lawnmower(g.x0 + 8 * CELL, g.x0 + 50 * CELL, g.y0 + 8 * CELL, g.y0 + 40 * CELL, 30.0)
    with caplog.at_level(logging.WARNING, logger="fm2plan.flight.smooth"):
        out, info = run(t, p)
    assert any("not smoothed" in r.getMessage() for r in caplog.records)
    assert info["smoothed"] is False
    from tests.checkers import point_polyline_distance

    assert point_polyline_distance(out.xyz[:, :2], p.xy).max() < 1e-6
    assert point_polyline_distance(p.xy, out.xyz[:, :2]).max() < 1e-6
    agl = out.xyz[:, 2] - dem_height(t, out.xyz[:, 0], out.xyz[:, 1])
    assert agl.min() >= 30.0 - 1e-6 and np.all(out.xyz[:, 2] >= out.ideal[:, 2] - 1e-9)


def test_small_user_radius_still_smooths_safely():
    t = terrain("valley", nx=60, ny=50)
    g = t.grid
    p = lawnmower(g.x0 + 8 * CELL, g.x0 + 50 * CELL, g.y0 + 8 * CELL, g.y0 + 40 * CELL, 150.0)
    out, info = run(t, p, tube_radius_m=10.0)
    assert info["smoothed"] and info["tube_radius_m"] == 10.0
    agl = out.xyz[:, 2] - dem_height(t, out.xyz[:, 0], out.xyz[:, 1])
    assert agl.min() >= 30.0 - 1e-6
    poc = gaussian_poc(t, (g.x0 + 30 * CELL, g.y0 + 25 * CELL), 300.0)
    assert coverage(out.xyz[:, :2], 150.0, t, poc) >= 0.98 * coverage(p.xy, 150.0, t, poc)
    assert max_turn_deg_per_m(out.xyz) < max_turn_deg_per_m(out.ideal)


def test_anisotropic_voxels_on_flat_sea():
    t = terrain("sea", nx=70, ny=60)
    g = t.grid
    p = lawnmower(g.x0 + 8 * CELL, g.x0 + 60 * CELL, g.y0 + 8 * CELL, g.y0 + 50 * CELL, 150.0)
    out, info = run(t, p, cell_z_m=8.0)
    assert np.abs(out.agl - 60.0).max() <= 8.0
    assert out.agl.min() >= 30.0


def test_path_along_a_cliff_edge_is_raised_and_safe():
    """The lifted zigzag runs along the foot of a 250 m cliff, inside the cells next to it: the
    tube's centre is raised above them and every point of the path is safe."""
    g = Grid("EPSG:32619", 0.0, 0.0, CELL, 60, 40)
    X, Y = g.mesh()
    h = np.where(X > 15 * CELL, 250.0, 0.0)
    t = Terrain.from_array(h, g)
    xy = np.array([[15 * CELL, 10 * CELL], [15 * CELL, 30 * CELL], [45 * CELL, 30 * CELL]])
    p = Path2D(xy=xy, kind=np.array([0, 1, 0], np.int8), zone=np.ones(3, np.int32), lane_spacing_m=150.0)
    out, info = run(t, p)
    agl = out.xyz[:, 2] - dem_height(t, out.xyz[:, 0], out.xyz[:, 1])
    assert agl.min() >= 30.0 - 1e-6
    # the cell at the cliff foot has ground up to 125 m within its footprint: start raised above it
    assert out.xyz[0, 2] >= 125.0 + 30.0
    assert out.xyz[0, 2] > out.ideal[0, 2]
    np.testing.assert_allclose(out.xyz[-1, :2], xy[-1], atol=1e-6)


def test_parts_of_the_path_that_touch_are_not_short_cut():
    """Lane B runs one cell beside lane A but 1.6 km later along the path: their tubes would
    touch (one piece, one tube, one wave: the geodesic jumped from A to B and flew 526 m of the
    2460 m). They are narrowed to their voxel chains and planned in different pieces: the
    leader flies both, and the loop between."""
    from tests.checkers import point_polyline_distance

    t = terrain("sea")
    g = t.grid
    c = CELL
    xy = g.x0 + np.array([[20, 10], [20, 50], [45, 50], [45, 10], [21, 10], [21, 45]], float) * c
    xy[:, 1] += g.y0 - g.x0
    kind = np.array([TRANSECT, TRANSIT, TRANSECT, TRANSIT, TRANSECT, TRANSECT], np.int8)
    p = Path2D(xy=xy, kind=kind, zone=np.ones(len(xy), np.int32), lane_spacing_m=150.0)
    out, info = run(t, p)
    assert info["contacts"] > 0 and info["min_local_radius_m"] < CELL
    # lanes A and B, all of each but the rounded turns (2r + cell from a corner or an end)
    turn = np.array([0.0, 2 * PARAMS["tube_radius_m"] + CELL])
    for a, b in ((xy[0] + turn, xy[1] - turn), (xy[4] + turn, xy[5] - turn)):
        lane = a + np.linspace(0.0, 1.0, 200)[:, None] * (b - a)
        assert point_polyline_distance(lane, out.xyz[:, :2]).max() <= 0.05
    length = np.linalg.norm(np.diff(out.xyz[:, :2], axis=0), axis=1).sum()
    assert length >= 0.95 * np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()


def test_straights_are_flown_on_the_transect_lines():
    """In a tube of 1.5 cells the FM² geodesic alone drifts up to ~12 m off the lanes (measured);
    away from the corners the smoothed path is put back exactly on them."""
    t = terrain("valley")
    g = t.grid
    r = 1.5 * CELL
    sp = 2 * r + 1.2 * CELL
    centre = (g.x0 + 55 * CELL + 3.3, g.y0 + 50 * CELL - 7.1)
    p = rotated_lawnmower(centre, 900.0, 600.0, 17.0, sp)
    out, info = run(t, p, tube_radius_m=r)
    assert info["tube_radius_m"] == r
    for i in range(0, len(p.xy) - 1, 2):
        a, b = p.xy[i], p.xy[i + 1]
        u = (b - a) / np.linalg.norm(b - a)
        q = out.xyz[:, :2] - a
        along, side = q @ u, q @ np.array([-u[1], u[0]])
        mid = (along > 0.2 * 900.0) & (along < 0.8 * 900.0) & (np.abs(side) < 0.5 * sp)
        assert mid.sum() > 30 and np.abs(side[mid]).max() < 1e-6


def test_ceiling_is_never_exceeded_over_a_ridge(cases):
    """``ceiling_agl_m``: the band between the minimum height and the ceiling is the tube's free
    part; over the 54° flanks of the ridge the path stays in it, while without the ceiling it
    climbs above. (Voxels of 5 m: in 15 m ones a 50 m band over a flank rising 21 m per cell
    leaves adjacent columns no level in common, and the tube is cut.)"""
    t, p, _, _ = cases["ridge"]
    top, fine = 80.0, dict(cell_z_m=5.0)
    plain, _ = run(t, p, **fine)
    assert (plain.xyz[:, 2] - dem_height(t, plain.xyz[:, 0], plain.xyz[:, 1])).max() > top
    out, info = run(t, p, ceiling_agl_m=top, **fine)
    agl = out.xyz[:, 2] - dem_height(t, out.xyz[:, 0], out.xyz[:, 1])
    assert agl.max() <= top + 1e-6 and agl.min() >= PARAMS["min_agl_m"] - 1e-6
    # the band does the work, the final clamp only trims what the voxels' centres leave over
    assert info["max_lower_m"] <= fine["cell_z_m"]
    np.testing.assert_allclose(out.xyz[[0, -1], :2], p.xy[[0, -1]], atol=1e-6)


def test_a_ceiling_far_above_changes_nothing(cases):
    t, p, plain, _ = cases["valley"]
    out, info = run(t, p, ceiling_agl_m=1000.0)
    np.testing.assert_allclose(out.xyz, plain.xyz)
    assert info["lowered_points"] == 0


def test_ceiling_that_cuts_the_tube_names_the_ceiling():
    """Across a 250 m cliff the minimum height over the cliff's cell (125 m + 30 m above its foot)
    is above its foot plus a 100 m ceiling: no flyable band, an error naming the ceiling."""
    from fm2plan.errors import InfeasibleError

    g = Grid("EPSG:32619", 0.0, 0.0, CELL, 60, 40)
    X, _ = g.mesh()
    t = Terrain.from_array(np.where(X > 30 * CELL, 250.0, 0.0), g)
    xy = np.array([[10 * CELL, 20 * CELL], [50 * CELL, 20 * CELL]])
    p = Path2D(xy=xy, kind=np.array([0, 0], np.int8), zone=np.ones(2, np.int32), lane_spacing_m=150.0)
    run(t, p)  # without the ceiling it climbs the cliff
    with pytest.raises(InfeasibleError) as e:
        run(t, p, ceiling_agl_m=100.0)
    assert e.value.where == "airspace.ceiling_agl_m"
    # the message names the band needed at the cliff and a ceiling that works: it does
    m = re.search(
        r"near \((\d+), (\d+)\) m it needs a band of (\d+) m .*a ceiling of (\d+) m would work", str(e.value)
    )
    assert m, str(e.value)
    x, band, works = float(m.group(1)), float(m.group(3)), float(m.group(4))
    assert abs(x - 30 * CELL) <= 1.5 * CELL  # at the cliff
    assert band == works - PARAMS["min_agl_m"]
    run(t, p, ceiling_agl_m=works)
    with pytest.raises(InfeasibleError):
        run(t, p, ceiling_agl_m=works - 2 * PARAMS["cell_z_m"])
    with pytest.raises(MissionError) as e:
        run(t, p, ceiling_agl_m=PARAMS["min_agl_m"])
    assert e.value.where == "airspace.ceiling_agl_m"


def rotated_lawnmower(centre, length, width, angle_deg, spacing) -> Path2D:
    a = math.radians(angle_deg)
    u = np.array([math.cos(a), math.sin(a)])
    v = np.array([-u[1], u[0]])
    pts = []
    for k, o in enumerate(np.arange(-0.5 * width, 0.5 * width + 1e-9, spacing)):
        e0 = np.asarray(centre) + o * v - 0.5 * length * u
        e1 = np.asarray(centre) + o * v + 0.5 * length * u
        pts += [e0, e1] if k % 2 == 0 else [e1, e0]
    xy = np.array(pts)
    kind = np.full(len(xy), TRANSIT, np.int8)
    kind[0::2] = TRANSECT
    return Path2D(xy=xy, kind=kind, zone=np.ones(len(xy), np.int32), lane_spacing_m=float(spacing))


@settings(max_examples=8, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**16), angle=st.floats(0.0, 180.0), spacing=st.sampled_from([90.0, 120.0, 150.0]))
def test_random_hills_and_headings_keep_the_invariants(seed, angle, spacing):
    """Random smooth hills, any transect heading: safe, complete, smooth, and covering."""
    rng = np.random.default_rng(seed)
    g = Grid("EPSG:32619", 0.0, 0.0, CELL, 90, 90)
    X, Y = g.mesh()
    h = np.full(g.shape, 100.0)
    for _ in range(4):
        c = rng.uniform(0, 90 * CELL, 2)
        s2 = 2 * rng.uniform(150, 400) ** 2
        h += rng.uniform(-150, 300) * np.exp(-((X - c[0]) ** 2 + (Y - c[1]) ** 2) / s2)
    t = Terrain.from_array(h, g)
    p = rotated_lawnmower((45 * CELL + 7.3, 45 * CELL - 4.1), 700.0, 600.0, angle, spacing)
    p = with_turnaround(
        p,
        default_turnaround_m(
            tube_radius_m=PARAMS["tube_radius_m"], lane_spacing_m=spacing, cell_m=CELL, envelope=None
        ),
    )
    out, info = run(t, p)
    agl = out.xyz[:, 2] - dem_height(t, out.xyz[:, 0], out.xyz[:, 1])
    assert agl.min() >= 30.0 - 1e-6
    np.testing.assert_allclose(out.xyz[[0, -1], :2], p.xy[[0, -1]], atol=1e-6)
    assert max_turn_deg_per_m(out.xyz) <= 0.5 * max_turn_deg_per_m(out.ideal)
    # the search zone is the rectangle the unextended transects sweep (the turns lie beyond it)
    u = np.array([math.cos(math.radians(angle)), math.sin(math.radians(angle))])
    lanes = np.arange(-300.0, 300.0 + 1e-9, spacing)
    X, Y = fine_grid(t).mesh()
    q = np.stack([X - (45 * CELL + 7.3), Y - (45 * CELL - 4.1)], axis=-1)
    along, across = q @ u, q @ np.array([-u[1], u[0]])
    zone = (
        (np.abs(along) <= 350.0)
        & (across >= lanes[0] - 0.5 * spacing)
        & (across <= lanes[-1] + 0.5 * spacing)
    )
    poc = gaussian_poc(t, (45 * CELL, 45 * CELL), 300.0) * zone
    assert coverage(out.xyz[:, :2], spacing, t, poc) >= 0.98 * coverage(p.xy, spacing, t, poc)


@pytest.mark.parametrize(
    "kw, exc",
    [
        (dict(min_agl_m=70.0), MissionError),
        (dict(height_agl_m=-1.0), MissionError),
        (dict(cell_z_m=0.0), MissionError),
        (dict(tube_radius_m=float("nan")), MissionError),
        (dict(saturation_m=0), MissionError),
    ],
)
def test_bad_parameters_name_their_field(kw, exc):
    t = terrain("sea", nx=20, ny=20)
    p = lawnmower(t.grid.x0 + 30, t.grid.x0 + 200, t.grid.y0 + 30, t.grid.y0 + 200, 150.0)
    with pytest.raises(exc) as e:
        run(t, p, **kw)
    assert "." in str(e.value).split(":")[0]


def test_bad_paths_raise_input_errors():
    t = terrain("sea", nx=20, ny=20)
    g = t.grid
    one = Path2D(
        xy=np.array([[g.x0, g.y0]]),
        kind=np.zeros(1, np.int8),
        zone=np.ones(1, np.int32),
        lane_spacing_m=150.0,
    )
    off = lawnmower(g.x0, g.x0 + 5000.0, g.y0, g.y0 + 100.0, 150.0)
    same = Path2D(
        xy=np.array([[g.x0, g.y0]] * 3),
        kind=np.zeros(3, np.int8),
        zone=np.ones(3, np.int32),
        lane_spacing_m=150.0,
    )
    for p in (one, off, same):
        with pytest.raises(InputError):
            sm.smooth(p, t, **with_clearance(t, **PARAMS))


def test_heights_are_checked_where_the_path_flies_not_over_the_whole_map():
    """A hole (NaN) far from the path is never read: the same path as without it; a hole
    under the path is an input error of the smoothing."""
    t = terrain("valley", nx=80, ny=80)
    g = t.grid
    p = lawnmower(g.x0 + 5 * CELL, g.x0 + 25 * CELL, g.y0 + 5 * CELL, g.y0 + 25 * CELL, 150.0)
    plain = sm.smooth(p, t, **with_clearance(t, **PARAMS))
    far = t.height.copy()
    far[70:, 70:] = np.nan
    far_t = Terrain.from_array(far, g)
    got = sm.smooth(p, far_t, **with_clearance(far_t, **PARAMS))
    assert got.xyz.tobytes() == plain.xyz.tobytes()
    under = t.height.copy()
    under[15, 15] = np.nan
    with pytest.raises(InputError, match="under the path are not all finite"):
        under_t = Terrain.from_array(under, g)
        sm.smooth(p, under_t, **with_clearance(under_t, **PARAMS))


def test_public_smooth_equals_the_diagnostic_variant(cases):
    t, p, out, info = cases["valley"]
    again = sm.smooth(p, t, **with_clearance(t, **PARAMS))
    np.testing.assert_allclose(again.xyz, out.xyz)
    np.testing.assert_allclose(again.agl, out.agl)


# ----------------------------------------------------------------------------------------------
# golden case


def _golden_inputs():
    # the turns extended by the tube radius: the centre line the reference was computed from
    # when the smooth stage still moved the turns out itself (before the zigzag's turnaround)
    t = terrain("ridge", nx=60, ny=50)
    g = t.grid
    p = lawnmower(g.x0 + 6 * CELL, g.x0 + 53 * CELL, g.y0 + 6 * CELL, g.y0 + 43 * CELL, 120.0, along="x")
    return t, with_turnaround(p, PARAMS["tube_radius_m"], ends=False)


def test_golden_case():
    """Compared with the committed reference: same shape of path within 0.5 cell everywhere."""
    t, p = _golden_inputs()
    out = sm.smooth(p, t, **with_clearance(t, **PARAMS))
    ref = np.load(GOLDEN)
    assert out.nz == int(ref["nz"])
    from scipy.spatial import cKDTree

    a = resample(out.xyz, 1.0)
    b = resample(ref["xyz"], 1.0)
    hausdorff = max(cKDTree(b).query(a)[0].max(), cKDTree(a).query(b)[0].max())
    assert hausdorff <= 0.5 * CELL


def _regenerate():  # pragma: no cover - run on purpose
    t, p = _golden_inputs()
    out = sm.smooth(p, t, **with_clearance(t, **PARAMS))
    GOLDEN.parent.mkdir(exist_ok=True)
    np.savez_compressed(
        GOLDEN,
        xyz=out.xyz,
        agl=out.agl,
        nz=out.nz,
        zigzag=p.xy,
        params=np.array(list(PARAMS.values())),
        provenance=np.array("tests/test_smooth.py::_golden_inputs, python -m tests.test_smooth --regenerate"),
    )
    print(f"wrote {GOLDEN} ({len(out.xyz)} points)")


if __name__ == "__main__":  # pragma: no cover
    import sys

    if "--regenerate" in sys.argv:
        _regenerate()


def test_forbidden_cells_are_never_entered():
    """A no-fly block beside a lane: the smoothed path keeps out of it at every point; a block
    across the lane is refused."""
    from fm2plan.core.model import TRANSECT, Grid, Path2D
    from fm2plan.core.terrain import Terrain
    from fm2plan.flight.smooth import smooth

    g = Grid("EPSG:32619", 0.0, 0.0, 10.0, 120, 60)
    terrain = Terrain.from_array(np.zeros(g.shape), g)
    xy = np.array([[100.0, 300.0], [1100.0, 300.0]])
    path = Path2D(
        xy=xy,
        kind=np.array([TRANSECT, TRANSECT], np.int8),
        zone=np.array([1, 1], np.int32),
        lane_spacing_m=200.0,
    )
    X, Y = g.mesh()
    block = (np.abs(X - 600.0) < 100.0) & (Y >= 320.0)  # 20 m beside the lane, above it
    kw = dict(height_agl_m=60.0, cell_z_m=10.0, tube_radius_m=40.0, saturation_m=30.0)
    out = smooth(path, terrain, clearance=Clearance.over(terrain, min_agl_m=30.0, no_fly=block), **kw)

    def inside(p):
        i = np.clip(np.floor(p[:, 0] / g.cell + 0.5).astype(int), 0, g.nx - 1)
        j = np.clip(np.floor(p[:, 1] / g.cell + 0.5).astype(int), 0, g.ny - 1)
        return block[i, j]

    def dense(p):
        return np.vstack([a + np.linspace(0, 1, 20)[:, None] * (b - a) for a, b in zip(p[:-1], p[1:])])

    assert not inside(dense(out.xyz)).any()
    assert out.agl.min() >= 30.0 - 1e-9
    assert np.abs(out.xyz[:, 1] - 300.0).max() < 20.0  # still on the lane
    # a block across the lane cuts the tube: refused, never flown through
    with pytest.raises(InfeasibleError):
        across = Clearance.over(terrain, min_agl_m=30.0, no_fly=np.abs(X - 600.0) < 100.0)
        smooth(path, terrain, clearance=across, **kw)
