"""Tests of the Fast Marching Square planner, :mod:`fm2plan.numerics.fm2`.

References used (independent of ``fm2plan.numerics.fmm``): straight lines and symmetry on open maps and
corridors; ``scipy.ndimage.label`` (face connectivity, as the FMM stencil) for feasibility;
``scipy.ndimage.distance_transform_edt`` / a k-d tree of obstacle centres for clearance and for
the best achievable (bottleneck) clearance; a grid Dijkstra (``scipy.sparse.csgraph``) with
16-connected moves for path lengths; the FMM-only path (speed 1 everywhere) for the clearance and
smoothness gains.

Golden case: ``tests/data/fm2_maze_golden.npz`` holds the FM² path through a small serpentine
maze. Regenerate it only on purpose, after reviewing the change, with::

    .venv/bin/python -m tests.test_fm2 --regenerate
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from fm2plan.errors import InfeasibleError, InputError
from fm2plan.numerics import fm2

GOLDEN = Path(__file__).parent / "data" / "fm2_maze_golden.npz"


# ----------------------------------------------------------------------------------------------
# helpers (references and checkers)


def nearest_cells(path, spacing, shape):
    """Nearest cell index of each metric path point, shape (n, ndim) int."""
    idx = np.rint(np.asarray(path) / np.asarray(spacing, float)).astype(int)
    return np.clip(idx, 0, np.asarray(shape) - 1)


def check_path(path, start, goal, free, spacing, *, max_jump_cells=1.5):
    """Invariants of every planned path: exact ends, each point's nearest cell free (W > 0 there),
    consecutive points at most ``max_jump_cells`` apart per axis (no teleport through walls)."""
    path = np.asarray(path)
    h = np.broadcast_to(np.asarray(spacing, float), (free.ndim,))
    assert path.ndim == 2 and path.shape[1] == free.ndim
    np.testing.assert_allclose(path[0], start)
    np.testing.assert_allclose(path[-1], goal)
    idx = nearest_cells(path, h, free.shape)
    assert free[tuple(idx.T)].all(), "a path point's nearest cell is an obstacle"
    jumps = np.abs(np.diff(path, axis=0)) / h
    assert jumps.max() <= max_jump_cells


def on_centres(path, spacing=1.0):
    """Fraction of the interior path points that sit exactly on cell centres (discrete fallback
    steps of the descent; the continuous descent lands on sub-cell positions)."""
    q = np.asarray(path)[1:-1] / np.asarray(spacing, float)
    return float(np.all(np.abs(q - np.round(q)) < 1e-9, axis=1).mean())


def path_length(path):
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def resample(path, ds):
    """Points every ``ds`` metres of arc length (the end point dropped if closer)."""
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))]
    t = np.arange(0.0, s[-1], ds)
    return np.column_stack([np.interp(t, s, path[:, a]) for a in range(path.shape[1])])


def max_turn_deg(path, ds):
    """Largest angle between successive steps of the path resampled every ``ds`` metres."""
    q = resample(path, ds)
    d = np.diff(q, axis=0)
    d /= np.linalg.norm(d, axis=1)[:, None]
    cos = np.clip((d[1:] * d[:-1]).sum(axis=1), -1.0, 1.0)
    return float(np.degrees(np.arccos(cos)).max())


def clearance(path, free, spacing):
    """Metric distance of each path point to the nearest obstacle cell centre (k-d tree)."""
    obst = np.argwhere(~free) * np.asarray(spacing, float)
    return cKDTree(obst).query(path)[0]


def bottleneck_clearance(free, s_cell, g_cell):
    """Largest r (cells) such that start and goal are face-connected through cells whose
    Euclidean distance to the nearest obstacle centre is >= r (the best achievable minimum
    clearance on the cell centres)."""
    edt = ndimage.distance_transform_edt(free)
    for r in np.unique(edt[edt > 0])[::-1]:
        lab = ndimage.label(edt >= r)[0]
        if lab[s_cell] and lab[s_cell] == lab[g_cell]:
            return float(r)
    return 0.0


def dijkstra_length(free, s_cell, g_cell, spacing=1.0):
    """Shortest path length through free cell centres with 16-connected moves (offsets (1,0),
    (1,1), (2,1) and symmetries); a move is allowed when every cell its segment crosses,
    sampled finely, is free. Over-estimates the Euclidean shortest path by <= ~2.7 %."""
    nx, ny = free.shape
    offs = {
        (a * sx, b * sy)
        for a, b in [(1, 0), (0, 1), (1, 1), (2, 1), (1, 2)]
        for sx in (-1, 1)
        for sy in (-1, 1)
    }
    ids = np.arange(nx * ny).reshape(nx, ny)
    rows, cols, w = [], [], []
    ii, jj = np.nonzero(free)
    for dx, dy in offs:
        ti, tj = ii + dx, jj + dy
        ok = (ti >= 0) & (ti < nx) & (tj >= 0) & (tj < ny)
        si, sj, ti, tj = ii[ok], jj[ok], ti[ok], tj[ok]
        good = free[ti, tj].copy()
        for t in np.linspace(0.0, 1.0, 9)[1:-1]:
            pi = np.rint(si + t * dx + 1e-9).astype(int)
            pj = np.rint(sj + t * dy + 1e-9).astype(int)
            good &= free[pi, pj]
        rows.append(ids[si[good], sj[good]])
        cols.append(ids[ti[good], tj[good]])
        w.append(np.full(good.sum(), math.hypot(dx, dy) * spacing))
    g = coo_matrix(
        (np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(nx * ny, nx * ny)
    ).tocsr()
    return float(dijkstra(g, indices=ids[s_cell])[ids[g_cell]])


def fmm_only_path(free, start, goal, spacing):
    """The FMM-only path: the same descent on the arrival time at speed 1 in free space."""
    D = fm2.arrival_map(free.astype(float), goal, spacing=spacing)
    return fm2.geodesic(D, start, goal, spacing=spacing)


def clutter_boxes(shape, n, size, seed):
    """Random axis-aligned box obstacles (cells), seeded."""
    rng = np.random.default_rng(seed)
    free = np.ones(shape, bool)
    for _ in range(n):
        lo = [rng.integers(0, s) for s in shape]
        ext = [rng.integers(size[0], size[1] + 1) for _ in shape]
        free[tuple(slice(a, a + e) for a, e in zip(lo, ext))] = False
    return free


def maze():
    """A 64 x 40 serpentine maze: border walls and three internal walls with alternating gaps."""
    free = np.ones((64, 40), bool)
    free[0, :] = free[-1, :] = free[:, 0] = free[:, -1] = False
    for k, x in enumerate((16, 32, 48)):
        free[x : x + 2, :] = False
        if k % 2 == 0:
            free[x : x + 2, 30:39] = True  # gap at the top
        else:
            free[x : x + 2, 1:10] = True  # gap at the bottom
    return free, (4.0, 4.0), (59.0, 35.0)


def maze_plan():
    free, s, g = maze()
    return fm2.plan(free, s, g, spacing=1.0, saturation_m=5.0)


def hausdorff(a, b):
    ta, tb = cKDTree(a), cKDTree(b)
    return max(tb.query(a)[0].max(), ta.query(b)[0].max())


# ----------------------------------------------------------------------------------------------
# velocity map


def test_velocity_map_matches_exact_distance():
    free = clutter_boxes((50, 40), 8, (2, 6), seed=3)
    sat = 8.0
    W = fm2.velocity_map(free, spacing=1.0, saturation_m=sat)
    ref = np.minimum(ndimage.distance_transform_edt(free) / sat, 1.0)
    assert W.min() == 0.0 and W.max() <= 1.0
    assert np.all(W[~free] == 0) and np.all(W[free] > 0)
    # FMM distance is a first/second order approximation of the Euclidean distance
    assert np.abs(W - ref).max() <= 0.6 / sat


def test_velocity_map_anisotropic_spacing_and_no_obstacle():
    free = np.ones((20, 20, 12), bool)
    np.testing.assert_array_equal(fm2.velocity_map(free, spacing=2.0, saturation_m=5.0), 1.0)
    free[:, :, 0] = False  # a floor
    h = (3.0, 3.0, 0.5)
    W = fm2.velocity_map(free, spacing=h, saturation_m=4.0)
    np.testing.assert_allclose(W[5, 5, :], np.minimum(np.arange(12) * 0.5 / 4.0, 1.0), atol=1e-9)


def test_velocity_map_mask_is_a_wall():
    free = np.ones((30, 30), bool)
    mask = np.zeros_like(free)
    mask[5:25, 10:21] = True  # an 11-cell wide tube
    W = fm2.velocity_map(free, spacing=1.0, saturation_m=10.0, mask=mask)
    assert np.all(W[~mask] == 0)
    ref = np.minimum(ndimage.distance_transform_edt(mask) / 10.0, 1.0)
    assert np.abs(W - ref).max() <= 0.06
    # the centre line of the tube is the fastest
    assert np.all(W[15, 15] >= W[15, 10:21])


# ----------------------------------------------------------------------------------------------
# open maps: straight lines and lengths


@pytest.mark.parametrize("spacing", [1.0, (2.0, 0.5)])
def test_open_map_2d_is_the_straight_line(spacing):
    free = np.ones((60, 50), bool)
    h = np.broadcast_to(np.asarray(spacing, float), (2,))
    start = np.array([3.0, 7.0]) * h
    goal = np.array([55.0, 41.0]) * h
    path = fm2.plan(free, start, goal, spacing=spacing, saturation_m=5.0)
    check_path(path, start, goal, free, spacing)
    u = (goal - start) / np.linalg.norm(goal - start)
    rel = path - start
    off = np.abs(rel[:, 0] * u[1] - rel[:, 1] * u[0])
    # isotropic: within 0.3 cell; at aspect ratio 4 the FMM's own error dominates (the descent on
    # the exact distance stays within 0.03 m): within half a coarse cell
    assert off.max() <= (0.3 * h.min() if h[0] == h[1] else 0.5 * h.max())
    assert path_length(path) <= 1.005 * np.linalg.norm(goal - start)


def test_open_map_3d_anisotropic_is_the_straight_line():
    free = np.ones((30, 24, 16), bool)
    h = np.array([2.0, 2.0, 0.5])
    start = np.array([2.0, 3.0, 1.0]) * h
    goal = np.array([27.0, 20.0, 14.0]) * h
    path = fm2.plan(free, start, goal, spacing=h, saturation_m=3.0)
    check_path(path, start, goal, free, h)
    u = (goal - start) / np.linalg.norm(goal - start)
    rel = path - start
    off = np.linalg.norm(rel - np.outer(rel @ u, u), axis=1)
    # aspect ratio 4: the FMM's error dominates (see the 2D case)
    assert off.max() <= 0.5 * h.max()
    assert path_length(path) <= 1.005 * np.linalg.norm(goal - start)


def test_length_close_to_dijkstra_on_an_open_map():
    # a few small obstacles far apart: FM² pays little length for its clearance there
    free = np.ones((90, 70), bool)
    for x, y in [(25, 20), (45, 40), (65, 50), (30, 55)]:
        free[x - 2 : x + 3, y - 2 : y + 3] = False
    s, g = (3, 4), (86, 66)
    path = fm2.plan(free, s, g, spacing=1.0, saturation_m=3.0)
    check_path(path, s, g, free, 1.0)
    ref = dijkstra_length(free, s, g)
    L = path_length(path)
    # 16-connected Dijkstra over-estimates the Euclidean shortest path by <= 2.7 %
    assert ref / 1.027 <= L <= 1.04 * ref, (L, ref)


# ----------------------------------------------------------------------------------------------
# safety and smoothness against the FMM-only path


def walled(free):
    """The same map with a one-cell wall around the border (paper Fig. 6 maps are closed)."""
    free = free.copy()
    for a in range(free.ndim):
        idx = [slice(None)] * free.ndim
        idx[a] = [0, -1]
        free[tuple(idx)] = False
    return free


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_clearance_gain_on_cluttered_maps(seed):
    free = clutter_boxes((80, 60), 12, (3, 9), seed=seed)
    s, g = (6, 6), (73, 53)
    free[:13, :13] = True
    free[-13:, -13:] = True
    free = walled(free)
    lab = ndimage.label(free)[0]
    assert lab[s] == lab[g]  # the seeds are chosen connected
    sat = 8.0
    path = fm2.plan(free, s, g, spacing=1.0, saturation_m=sat)
    check_path(path, s, g, free, 1.0)
    base = fmm_only_path(free, s, g, 1.0)
    check_path(base, s, g, free, 1.0)
    c_fm2 = clearance(path, free, 1.0).min()
    c_fmm = clearance(base, free, 1.0).min()
    best = bottleneck_clearance(free, s, g)
    # FM² reaches most of the best achievable clearance (up to the saturation distance), the
    # FMM-only path hugs corners at about one cell
    assert c_fm2 >= 0.6 * min(best, sat), (c_fm2, best)
    assert c_fmm <= 1.5 and c_fm2 >= 3.0 * c_fmm, (c_fm2, c_fmm)
    # smooth: the turn between successive one-cell steps stays small
    assert max_turn_deg(path, 1.0) <= 15.0
    # a sub-cell descent, not a cell-to-cell walk
    assert on_centres(path) <= 0.02


def test_smoother_than_the_fmm_only_path_in_the_maze():
    free, s, g = maze()
    path = maze_plan()
    base = fmm_only_path(free, s, g, 1.0)
    t_fm2, t_fmm = max_turn_deg(path, 1.0), max_turn_deg(base, 1.0)
    # the FMM-only path turns round the wall ends within a cell or two; FM² makes its U-turns
    # on a radius of a few cells (about 15 degrees per cell)
    assert t_fm2 <= 20.0 and t_fmm >= 3.0 * t_fm2, (t_fm2, t_fmm)
    c_fm2, c_fmm = clearance(path, free, 1.0).min(), clearance(base, free, 1.0).min()
    assert c_fmm <= 1.0 and c_fm2 >= 3.0, (c_fm2, c_fmm)
    assert on_centres(path) <= 0.02


def test_corridor_path_keeps_to_the_centre_line():
    free = np.zeros((80, 21), bool)
    free[:, 5:16] = True  # an 11-cell corridor, centre line y = 10
    path = fm2.plan(free, (2.0, 10.0), (77.0, 10.0), spacing=1.0, saturation_m=10.0)
    check_path(path, (2.0, 10.0), (77.0, 10.0), free, 1.0)
    assert np.abs(path[:, 1] - 10.0).max() <= 0.25


def test_3d_wall_with_a_hole_anisotropic():
    h = np.array([2.0, 2.0, 1.0])
    free = np.ones((24, 24, 20), bool)
    free[11:13, :, :] = False
    free[11:13, 14:19, 12:18] = True  # a 5 x 6 cell hole (10 m x 6 m)
    s = np.array([3.0, 3.0, 2.0]) * h
    g = np.array([21.0, 5.0, 3.0]) * h
    path = fm2.plan(free, s, g, spacing=h, saturation_m=4.0)
    check_path(path, s, g, free, h)
    # the path goes through the hole, near its centre (y = 16 cells, z = 14.5 cells)
    cross = path[np.argmin(np.abs(path[:, 0] / h[0] - 11.5))] / h
    assert 14.0 <= cross[1] <= 18.0 and 12.0 <= cross[2] <= 17.0, cross
    c = clearance(path, free, h)
    base = fmm_only_path(free, s, g, h)
    assert c[3:-3].min() > clearance(base, free, h)[3:-3].min()


# ----------------------------------------------------------------------------------------------
# stop_at, geodesic details


def test_stop_at_leaves_cells_beyond_the_start_unreached():
    free = clutter_boxes((70, 50), 8, (3, 7), seed=5)
    s, g = (20, 25), (60, 30)
    free[18:23, 23:28] = True
    free[58:63, 28:33] = True
    W = fm2.velocity_map(free, spacing=1.0, saturation_m=6.0)
    full = fm2.arrival_map(W, g, spacing=1.0)
    cut = fm2.arrival_map(W, g, spacing=1.0, stop_at=s)
    d_start = full[s]
    assert np.isfinite(cut[s])
    reached = np.isfinite(cut)
    # everything beyond the start (by more than a cell's time) is unreached, earlier cells agree
    assert not np.any(reached & (full > d_start + 1.0 / W[free].min()))
    assert np.isinf(cut[np.isfinite(full) & (full > 1.5 * d_start)]).all()
    early = full < 0.9 * d_start
    np.testing.assert_array_equal(cut[early], full[early])
    p_cut = fm2.geodesic(cut, s, g, spacing=1.0)
    p_full = fm2.geodesic(full, s, g, spacing=1.0)
    check_path(p_cut, s, g, free, 1.0)
    assert hausdorff(p_cut, p_full) <= 0.5


def test_geodesic_arrives_next_to_masked_faces():
    # D computed in a tube only: the descent meets inf faces on both sides
    free = np.ones((60, 40), bool)
    mask = np.zeros_like(free)
    mask[2:58, 18:23] = True
    mask[40:45, 5:23] = True
    s, g = (4.0, 20.0), (42.0, 6.0)
    path = fm2.plan(free, s, g, spacing=1.0, saturation_m=3.0, mask=mask)
    check_path(path, s, g, mask, 1.0)


def test_geodesic_plateau_uses_the_discrete_fallback():
    # a D with a flat region: the continuous step has no direction there
    D = np.add.outer(np.arange(30.0), np.zeros(10))
    D[10:20, :] = 10.0
    path = fm2.geodesic(D, (25.0, 5.0), (0.0, 5.0), spacing=1.0)
    assert np.all(np.diff(path[:, 0]) <= 1e-12)
    np.testing.assert_allclose(path[-1], (0.0, 5.0))


def test_goal_as_cells_and_degenerate_paths():
    free = clutter_boxes((30, 25), 5, (2, 5), seed=2)
    free[10, 12] = True
    W = fm2.velocity_map(free, spacing=1.5, saturation_m=4.0)
    cells = np.zeros_like(free)
    cells[10, 12] = True
    np.testing.assert_array_equal(
        fm2.arrival_map(W, cells, spacing=1.5), fm2.arrival_map(W, (15.0, 18.0), spacing=1.5)
    )
    D = fm2.arrival_map(W, (15.0, 18.0), spacing=1.5)
    one = fm2.geodesic(D, (15.0, 18.0), (15.0, 18.0), spacing=1.5)
    np.testing.assert_array_equal(one, [[15.0, 18.0]])
    two = fm2.geodesic(D, (15.3, 18.4), (15.0, 18.0), spacing=1.5)
    np.testing.assert_array_equal(two, [[15.3, 18.4], [15.0, 18.0]])


def test_geodesic_resumes_across_buffer_chunks(monkeypatch):
    free, s, g = maze()
    W = fm2.velocity_map(free, spacing=1.0, saturation_m=5.0)
    D = fm2.arrival_map(W, g, spacing=1.0)
    whole = fm2.geodesic(D, s, g, spacing=1.0)
    monkeypatch.setattr(fm2, "_CHUNK", 17)
    chunked = fm2.geodesic(D, s, g, spacing=1.0)
    assert len(chunked) == len(whole)
    np.testing.assert_allclose(chunked, whole, atol=1e-9)


def test_geodesic_on_a_corrupt_map_raises_instead_of_hanging():
    # noise has local minima everywhere: the descent must give up with InfeasibleError
    D = np.random.default_rng(7).random((30, 20, 6)) + 1.0
    D[25, 15, 3] = 0.0
    with pytest.raises(InfeasibleError, match="did not arrive"):
        fm2.geodesic(D, (2.0, 2.0, 2.0), (25.0, 15.0, 3.0), spacing=1.0)


# ----------------------------------------------------------------------------------------------
# errors


def test_errors():
    free = np.ones((20, 20), bool)
    free[8:12, :] = False
    with pytest.raises(InfeasibleError, match="start .* obstacle"):
        fm2.plan(free, (9.0, 3.0), (2.0, 2.0), spacing=1.0, saturation_m=3.0)
    with pytest.raises(InfeasibleError, match="goal .* obstacle"):
        fm2.plan(free, (2.0, 3.0), (10.2, 2.0), spacing=1.0, saturation_m=3.0)
    with pytest.raises(InfeasibleError, match="unreachable"):
        fm2.plan(free, (2.0, 3.0), (16.0, 2.0), spacing=1.0, saturation_m=3.0)
    with pytest.raises(InputError, match="outside the grid"):
        fm2.plan(free, (2.0, 30.0), (2.0, 2.0), spacing=1.0, saturation_m=3.0)
    with pytest.raises(InputError):
        fm2.plan(free, (2.0, 3.0, 1.0), (2.0, 2.0), spacing=1.0, saturation_m=3.0)
    with pytest.raises(InputError):
        fm2.velocity_map(free, spacing=1.0, saturation_m=0.0)
    mask = np.ones_like(free)
    mask[:, 10:] = False
    with pytest.raises(InfeasibleError, match="outside the mask"):
        fm2.plan(free, (2.0, 3.0), (2.0, 15.0), spacing=1.0, saturation_m=3.0, mask=mask)
    with pytest.raises(InfeasibleError, match="unreachable"):
        fm2.geodesic(np.full((5, 5), np.inf), (1.0, 1.0), (3.0, 3.0), spacing=1.0)


# ----------------------------------------------------------------------------------------------
# random obstacle maps (hypothesis, derandomised; maps from a drawn seed)


def _random_case(shape, seed, density):
    rng = np.random.default_rng(seed)
    free = rng.random(shape) >= density
    free = ndimage.binary_opening(free) | (rng.random(shape) < 0.3) & free  # some walls, some dots
    cells = np.argwhere(free)
    if len(cells) < 2:
        return None
    a, b = rng.choice(len(cells), 2, replace=False)
    return free, tuple(cells[a]), tuple(cells[b])


def _check_random(shape, spacing, seed, density, sat_cells):
    case = _random_case(shape, seed, density)
    if case is None:
        return
    free, sc, gc = case
    h = np.broadcast_to(np.asarray(spacing, float), (len(shape),))
    rng = np.random.default_rng(seed + 1)  # sub-cell start and goal, same nearest cells
    s = (np.asarray(sc, float) + rng.uniform(-0.45, 0.45, len(shape))) * h
    g = (np.asarray(gc, float) + rng.uniform(-0.45, 0.45, len(shape))) * h
    lab = ndimage.label(free)[0]
    if lab[sc] == lab[gc]:
        path = fm2.plan(free, s, g, spacing=h, saturation_m=sat_cells * h.max())
        check_path(path, s, g, free, h)
    else:
        with pytest.raises(InfeasibleError, match="unreachable"):
            fm2.plan(free, s, g, spacing=h, saturation_m=sat_cells * h.max())


_HYP = settings(
    max_examples=100, derandomize=True, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)


@_HYP
@given(
    seed=st.integers(0, 2**31 - 1),
    density=st.floats(0.1, 0.55),
    spacing=st.sampled_from([1.0, (1.0, 2.0), (0.5, 0.5)]),
    sat_cells=st.sampled_from([1.0, 2.0, 6.0]),
)
def test_random_maps_2d_arrive_iff_connected(seed, density, spacing, sat_cells):
    _check_random((24, 18), spacing, seed, density, sat_cells)


@_HYP
@given(
    seed=st.integers(0, 2**31 - 1),
    density=st.floats(0.1, 0.6),
    spacing=st.sampled_from([1.0, (2.0, 2.0, 1.0), (1.0, 1.0, 3.0)]),
    sat_cells=st.sampled_from([1.0, 2.0, 6.0]),
)
def test_random_maps_3d_arrive_iff_connected(seed, density, spacing, sat_cells):
    _check_random((10, 9, 7), spacing, seed, density, sat_cells)


# ----------------------------------------------------------------------------------------------
# golden maze


def test_maze_golden():
    free, s, g = maze()
    path = maze_plan()
    check_path(path, s, g, free, 1.0)
    ref = np.load(GOLDEN)["path"]
    assert hausdorff(path, ref) <= 1.0
    # independent of the file: the path passes each gap through its middle
    for x, (lo, hi) in zip((16.5, 32.5, 48.5), ((30, 38), (1, 9), (30, 38))):
        y = path[np.argmin(np.abs(path[:, 0] - x)), 1]
        assert abs(y - 0.5 * (lo + hi)) <= 1.0, (x, y)


def _regenerate():
    GOLDEN.parent.mkdir(parents=True, exist_ok=True)
    path = maze_plan()
    np.savez_compressed(GOLDEN, path=np.round(path, 4))
    print(f"wrote {GOLDEN} ({len(path)} points)")


if __name__ == "__main__":
    if "--regenerate" in sys.argv[1:]:
        _regenerate()
    else:
        print(__doc__)
