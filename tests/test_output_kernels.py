"""The output stage's numba kernels and array shortcuts against the numpy / scipy versions they
replaced (kept here as oracles, as they were): the same swath masks, detection times, flight-plan
waypoints and viewer vertices bit for bit, on random inputs and edge cases; and the shortcuts of
the writers (lon/lat once, CSV numbers without parsing, the compact GeoJSON) giving the same
bytes.
"""

from __future__ import annotations

import heapq
import io
import json
import math

import numpy as np
import pytest

from fm2plan.core import geometry
from fm2plan.core.model import Formation, Grid, Path3D, Track
from fm2plan.core.terrain import Terrain
from fm2plan.coverage import detection
from fm2plan.io import flightplans, geojson, outputs, tables, thinning

CRS = "EPSG:32619"


# ---------------------------------------------------------------------------------------------
# oracles: the replaced implementations, verbatim but for names


def _numpy_dot_fuses() -> bool:
    """True when numpy's 3-vector dot product rounds as ``fma(u2, v2, fma(u1, v1, u0 v0))``
    (OpenBLAS on x86-64 with FMA): the flight-plan and viewer thinning kernels reproduce that, so
    they equal the numpy versions bit for bit only there (their own results do not depend on the
    machine)."""
    u = np.array([-1.0, 1.0 + 2.0**-30, 0.0])
    v = np.array([1.0, 1.0 - 2.0**-30, 0.0])
    return float(u @ v) == -(2.0**-60)


needs_fused_dot = pytest.mark.skipif(
    not _numpy_dot_fuses(), reason="numpy's dot does not fuse multiply-adds here"
)


def old_swath_mask(p, width_m, grid, cand):
    from scipy.spatial import cKDTree

    out = np.zeros(grid.shape, dtype=bool)
    if len(p) == 0 or not cand.any():
        return out
    h = min(width_m, grid.cell) / 20.0
    samples = np.concatenate([geometry.resample(p, h), p]) if len(p) > 1 else p
    ii, jj = np.nonzero(cand)
    cx, cy = grid.ij_to_xy(ii, jj)
    dist, _ = cKDTree(samples).query(np.stack([cx, cy], axis=1), k=1)
    ok = dist <= math.hypot(0.5 * width_m, 0.5 * h)
    out[ii[ok], jj[ok]] = True
    return out


def old_timed_samples(t, p, h):
    s = geometry.arc_length(p)
    if len(p) < 2 or s[-1] <= 0:
        return p, t
    q = geometry.resample(p, h)
    sq = np.linspace(0.0, s[-1], len(q))
    j = np.clip(np.searchsorted(s, sq, side="right") - 1, 0, len(s) - 2)
    ds = s[j + 1] - s[j]
    frac = np.clip(np.where(ds > 0, (sq - s[j]) / np.where(ds > 0, ds, 1.0), 0.0), 0.0, 1.0)
    tq = t[j] + frac * (t[j + 1] - t[j])
    xy = np.concatenate([q, p])
    tt = np.concatenate([tq, t])
    order = np.argsort(tt, kind="stable")
    return xy[order], tt[order]


def old_first_hit_times(tree_c, c, xy, t, radius, block, chunk=16384):
    from scipy.spatial import cKDTree

    out = np.full(len(c), np.inf)
    n = len(xy)
    if n == 0 or len(c) == 0:
        return out
    nb = -(-n // block)
    pad = nb * block - n
    xyb = np.concatenate([xy, np.repeat(xy[-1:], pad, axis=0)]).reshape(nb, block, 2)
    tb = np.concatenate([t, np.repeat(t[-1:], pad)]).reshape(nb, block)
    mid = xyb[:, block // 2]
    rho = np.sqrt(((xyb - mid[:, None, :]) ** 2).sum(axis=2)).max(axis=1)
    slack = 1e-6
    pairs = tree_c.sparse_distance_matrix(
        cKDTree(mid), radius + float(rho.max()) + slack, output_type="ndarray"
    )
    i, j = pairs["i"], pairs["j"]
    ok = pairs["v"] <= radius + rho[j] + slack
    i, j = i[ok], j[ok]
    order = np.lexsort((j, i))
    i, j = i[order], j[order]
    start = np.searchsorted(i, np.arange(len(c)), side="left")
    end = np.searchsorted(i, np.arange(len(c)), side="right")
    cell = np.nonzero(end > start)[0]
    ptr, end = start[cell], end[cell]
    r2 = radius * radius
    xb, yb = xyb[:, :, 0], xyb[:, :, 1]
    while len(cell):
        found = np.zeros(len(cell), dtype=bool)
        for a in range(0, len(cell), chunk):
            sl = slice(a, a + chunk)
            jb = j[ptr[sl]]
            cs = cell[sl]
            d2 = xb[jb] - c[cs, 0, None]
            d2 *= d2
            dy = yb[jb] - c[cs, 1, None]
            d2 += dy * dy
            hit = d2 <= r2
            k = hit.argmax(axis=1)
            rows = np.arange(len(jb))
            f = hit[rows, k]
            found[sl] = f
            out[cs[f]] = tb[jb[f], k[f]]
        live = ~found
        cell, ptr, end = cell[live], ptr[live] + 1, end[live]
        more = ptr < end
        cell, ptr, end = cell[more], ptr[more], end[more]
    return out


def old_detection_time(t, path_xy, width_m, grid, within=None):
    from scipy.spatial import cKDTree

    tracks = detection._tracks(t, path_xy)
    cand = np.ones(grid.shape, bool) if within is None else np.asarray(within, bool)
    seen = np.zeros(grid.shape, dtype=bool)
    for _, p in tracks:
        seen |= old_swath_mask(np.ascontiguousarray(p), width_m, grid, cand)
    out = np.full(grid.shape, np.inf)
    ii, jj = np.nonzero(seen)
    if len(ii) == 0:
        return out
    cx, cy = grid.ij_to_xy(ii, jj)
    c = np.stack([cx, cy], axis=1)
    tree = cKDTree(c)
    h = min(width_m, grid.cell) / 20.0
    radius = math.hypot(0.5 * width_m, 0.5 * h) + 1e-6
    block = int(np.clip(radius / (2.0 * h), 8, 256))
    best = np.full(len(c), np.inf)
    for tk, p in tracks:
        xy, ts = old_timed_samples(tk, p, h)
        np.minimum(best, old_first_hit_times(tree, c, xy, ts, radius, block), out=best)
    out[ii, jj] = best
    return out


def old_segment_distances(p, a, b):
    d = b - a
    dd = float(d @ d)
    if dd == 0.0:
        return np.linalg.norm(p - a, axis=1)
    t = np.clip((p - a) @ d / dd, 0.0, 1.0)
    return np.linalg.norm(p - a - t[:, None] * d, axis=1)


def old_clear(terrain, a, b, floor_m, step_m, ceiling_m=math.inf):
    n = max(int(math.ceil(np.linalg.norm(b[:2] - a[:2]) / step_m)), 1)
    s = np.linspace(0.0, 1.0, n + 1)
    q = a[None, :] + s[:, None] * (b - a)[None, :]
    lo, hi = terrain.bounds_at(q[:, 0], q[:, 1])
    return bool((q[:, 2] - hi).min() >= floor_m - 1e-6 and (q[:, 2] - lo).max() <= ceiling_m + 1e-6)


def old_douglas_peucker(p, tol, terrain, min_agl_m, agl, step_m, ceiling_m=math.inf):
    n = len(p)
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        dist = old_segment_distances(p[i + 1 : j], p[i], p[j])
        k = int(np.argmax(dist))
        ok = dist[k] <= tol
        if ok and terrain is not None:
            floor = min_agl_m if agl is None else min(min_agl_m, float(agl[i : j + 1].min()))
            top = ceiling_m if agl is None else max(ceiling_m, float(agl[i : j + 1].max()))
            ok = old_clear(terrain, p[i], p[j], floor, step_m, top)
            if not ok and dist[k] == 0.0:
                k = (j - i) // 2 - 1
        if ok:
            continue
        m = i + 1 + k
        keep[m] = True
        stack.append((i, m))
        stack.append((m, j))
    return np.flatnonzero(keep).astype(np.int64)


def old_thin_waypoints(
    xyz,
    *,
    tolerance_m,
    max_points,
    max_tolerance_m=None,
    terrain=None,
    min_agl_m=0.0,
    check_step_m=None,
    ceiling_agl_m=None,
):
    p = np.asarray(xyz, dtype=np.float64)
    hi = tolerance_m if max_tolerance_m is None else float(max_tolerance_m)
    if len(p) <= 2:
        return flightplans.Thinning(
            np.arange(len(p), dtype=np.int64), float(tolerance_m), len(p) <= max_points
        )
    step = (
        check_step_m
        if check_step_m is not None
        else (0.5 * terrain.grid.cell if terrain is not None else 1.0)
    )
    agl = None
    if terrain is not None:
        agl = p[:, 2] - terrain.height_at(p[:, 0], p[:, 1])
    top = math.inf if ceiling_agl_m is None else float(ceiling_agl_m)

    def run(tol):
        return old_douglas_peucker(p, tol, terrain, min_agl_m, agl, step, top)

    idx = run(tolerance_m)
    if len(idx) <= max_points:
        return flightplans.Thinning(idx, float(tolerance_m), True)
    idx_hi = run(hi)
    if len(idx_hi) > max_points:
        return flightplans.Thinning(idx_hi, hi, False)
    lo, best, best_tol = tolerance_m, idx_hi, hi
    while best_tol - lo > 1e-3 * best_tol + 1e-6 and len(best) < max_points:
        mid = 0.5 * (lo + best_tol)
        cand = run(mid)
        if len(cand) <= max_points:
            best, best_tol = cand, mid
        else:
            lo = mid
    return flightplans.Thinning(best, float(best_tol), True)


def old_thin(xyz, max_points, tolerance_m):
    p = np.asarray(xyz, dtype=np.float64)
    n = len(p)
    if n <= max_points:
        return np.arange(n), 0.0
    max_gap = max(2, (4 * n) // max_points)
    tol2 = float(tolerance_m) ** 2
    keep = [0, n - 1]
    heap = []

    def push(a, b):
        if b - a < 2:
            return
        seg = p[b] - p[a]
        q = p[a + 1 : b] - p[a]
        L2 = float(seg @ seg)
        if L2 > 0:
            s = np.minimum(np.maximum(q @ seg / L2, 0.0), 1.0)
            r = q - s[:, None] * seg
        else:
            r = q
        d2 = np.einsum("ij,ij->i", r, r)
        i = int(np.argmax(d2))
        if d2[i] > tol2:
            heapq.heappush(heap, (-float(d2[i]), a, b, a + 1 + i))
        elif b - a > max_gap:
            heapq.heappush(heap, (0.0, a, b, (a + b) // 2))

    push(0, n - 1)
    while heap and len(keep) < max_points:
        _, a, b, m = heapq.heappop(heap)
        keep.append(m)
        push(a, m)
        push(m, b)
    worst = math.sqrt(max(-heap[0][0], 0.0)) if heap and heap[0][0] < 0 else float(tolerance_m)
    return np.array(sorted(keep), dtype=np.intp), worst


# ---------------------------------------------------------------------------------------------
# random inputs


def _grid(rng, nx=None, ny=None, cell=None) -> Grid:
    cell = float(cell if cell is not None else rng.choice([7.5, 15.0, 30.0, 500.0]))
    return Grid(
        crs=CRS,
        x0=316_000.0 + rng.uniform(-50, 50),
        y0=4_905_000.0 + rng.uniform(-50, 50),
        cell=cell,
        nx=int(nx or rng.integers(5, 90)),
        ny=int(ny or rng.integers(5, 90)),
    )


def _track(rng, g: Grid, n: int, *, repeats=False) -> np.ndarray:
    """A wandering ground track over (and a little beyond) the grid."""
    span = np.array([g.nx, g.ny]) * g.cell
    start = np.array([g.x0, g.y0]) + rng.uniform(-0.1, 1.1, 2) * span
    steps = rng.normal(size=(n, 2)) * rng.uniform(0.05, 0.6) * g.cell
    steps += rng.normal(size=2) * 0.3 * g.cell  # a drift: lanes, not a blob
    p = start + np.cumsum(steps, axis=0)
    if repeats and n > 3:  # hovering: repeated vertices
        p = np.repeat(p, rng.integers(1, 4, n), axis=0)
    return p


@pytest.mark.parametrize("seed", range(12))
def test_swath_mask_is_the_kd_tree_mask(seed):
    rng = np.random.default_rng(seed)
    g = _grid(rng)
    for k in range(4):
        p = _track(rng, g, int(rng.integers(1, 120)), repeats=k == 2)
        width = float(g.cell * rng.choice([0.3, 1.0, 2.5, 7.0]))
        cand = rng.random(g.shape) < (1.0 if k % 2 else 0.6)
        got = detection._swath_mask(np.ascontiguousarray(p), width, g, cand)
        want = old_swath_mask(np.ascontiguousarray(p), width, g, cand)
        assert np.array_equal(got, want), (seed, k)


def test_swath_mask_edge_cases():
    g = Grid(crs=CRS, x0=0.0, y0=0.0, cell=10.0, nx=30, ny=20)
    everywhere = np.ones(g.shape, bool)
    cases = [
        np.zeros((0, 2)),  # no track
        np.array([[50.0, 50.0]]),  # one point
        np.array([[50.0, 50.0]] * 5),  # a hover, never moving
        np.array([[0.0, 0.0], [290.0, 0.0]]),  # along the first row of centres
        np.array([[5.0, 5.0], [5.0, 185.0]]),  # between two columns
        np.array([[-500.0, -500.0], [-400.0, -450.0]]),  # off the grid
        np.array([[-100.0, 95.0], [400.0, 95.0]]),  # across it, beyond both ends
        np.array([[100.0, 100.0], [100.0 + 1e-9, 100.0]]),  # a tiny step
    ]
    for p in cases:
        for width in (10.0, 20.0, 35.0, 400.0):  # radius exactly on centres: 20 -> 10 m
            got = detection._swath_mask(np.ascontiguousarray(p), width, g, everywhere)
            want = old_swath_mask(np.ascontiguousarray(p), width, g, everywhere)
            assert np.array_equal(got, want), (p, width)
    assert not detection._swath_mask(cases[1], 10.0, g, np.zeros(g.shape, bool)).any()


@pytest.mark.parametrize("seed", range(10))
def test_detection_time_is_the_block_search(seed):
    rng = np.random.default_rng(100 + seed)
    g = _grid(rng)
    k = int(rng.integers(1, 4))
    ts, xys = [], []
    for j in range(k):
        p = _track(rng, g, int(rng.integers(2, 150)), repeats=j == 1)
        seg = np.hypot(*np.diff(p, axis=0).T)
        dt = np.where(seg > 0, seg / rng.uniform(2.0, 20.0), rng.uniform(0, 30, len(seg)))
        ts.append(rng.uniform(0, 50) + np.concatenate([[0.0], np.cumsum(dt)]))
        xys.append(p)
    width = float(g.cell * rng.choice([0.5, 1.0, 3.0, 6.0]))
    within = rng.random(g.shape) < 0.8
    detection._SWATHS.clear()
    got = detection.detection_time(ts, xys, width, g, within=within)
    want = old_detection_time(ts, xys, width, g, within=within)
    assert np.array_equal(got, want)
    assert np.isfinite(got).any()
    one = detection.detection_time(ts[0], xys[0], width, g)
    assert np.array_equal(one, old_detection_time(ts[0], xys[0], width, g))


@pytest.mark.parametrize("seed", range(6))
def test_swath_kernels_on_a_lattice_of_exact_ties(seed):
    # coordinates on a lattice of quarter cells and a squared radius of quarters: many centres
    # exactly at the reach radius of a sample, where "<=" and "<" part; jumps, and walks of
    # small steps that the kernels' run-keeping skips over (brute force over every pair)
    from fm2plan._kernels.swath import first_times, swath_and_times, swath_cells

    rng = np.random.default_rng(seed)
    nx, ny = int(rng.integers(3, 25)), int(rng.integers(3, 25))
    for lim in (0.0, 1.0, 2.0, 6.25, 25.0, 50.0, 200.0):
        n = 200
        if seed % 2:
            xs = rng.integers(-3, nx + 3, n).astype(float)
            ys = rng.integers(-3, ny + 3, n).astype(float)
        else:
            xs = rng.integers(-2, nx + 2) + np.cumsum(rng.integers(-1, 2, n) * 0.25)
            ys = rng.integers(-2, ny + 2) + np.cumsum(rng.integers(-1, 2, n) * 0.25)
        ts = np.cumsum(rng.integers(0, 3, n)).astype(float)
        if seed % 3 == 0:
            ts[n // 2 :] -= ts[n // 2] + 1.0  # times going back once
        cand = rng.random((nx, ny)) < 0.9
        I, J = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
        d2 = (I[..., None] - xs) ** 2 + (J[..., None] - ys) ** 2
        within = d2 <= lim
        want_mask = within.any(axis=2) & cand
        want_t = np.where(within, ts, np.inf).min(axis=2)
        want_t[~cand] = np.inf
        out = np.zeros((nx, ny), bool)
        swath_cells(xs, ys, lim, 0.0, 0.0, 1.0, cand, out, *detection._scratch(nx))
        best = np.full((nx, ny), np.inf)
        first_times(xs, ys, ts, lim, 0.0, 0.0, 1.0, cand, best, *detection._scratch(nx))
        assert np.array_equal(out, want_mask) and np.array_equal(best, want_t), lim
        # both in one pass, the times reaching farther (cells between the two radii)
        for wider in (lim, lim + 0.0625, lim + 1.0, lim + 3.0):
            out = np.zeros((nx, ny), bool)
            best = np.full((nx, ny), np.inf)
            swath_and_times(xs, ys, ts, lim, wider, 0.0, 0.0, 1.0, cand, out, best, *detection._scratch(nx))
            want_w = np.where(d2 <= wider, ts, np.inf).min(axis=2)
            want_w[~cand] = np.inf
            assert np.array_equal(out, want_mask) and np.array_equal(best, want_w), wider
    for r in (5.0, 0.1, 2500.0, math.hypot(2500.0, 12.5)):
        lim = detection._root_limit(r)
        assert math.sqrt(lim) <= r < math.sqrt(math.nextafter(lim, math.inf))


def test_detection_time_of_a_track_going_back_in_time_order():
    # the samples of a track are its resampled points then its vertices: the kernel's skipping
    # of cells an earlier sample reached must not assume the times only grow
    g = Grid(crs=CRS, x0=0.0, y0=0.0, cell=10.0, nx=40, ny=10)
    p = np.array([[0.0, 50.0], [390.0, 50.0], [0.0, 52.0]])
    t = np.array([0.0, 100.0, 200.0])
    got = detection.detection_time(t, p, 30.0, g)
    assert np.array_equal(got, old_detection_time(t, p, 30.0, g))


def test_row_norms_arc_length_and_resample_are_bit_for_bit():
    rng = np.random.default_rng(7)
    for it in range(60):
        n = int(rng.integers(1, 2000))
        d = int(rng.integers(2, 4))
        p = np.cumsum(rng.normal(size=(n, d)) * 10 ** rng.uniform(-2, 4), axis=0) + 1e6
        if it % 3 == 0:
            p = np.repeat(p, rng.integers(1, 3, n), axis=0)
        diff = np.diff(p, axis=0)
        assert np.array_equal(geometry.row_norms(diff), np.linalg.norm(diff, axis=1))
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(diff, axis=1))])
        assert np.array_equal(geometry.arc_length(p), s)
        step = 10 ** rng.uniform(-1, 3)
        keep = np.concatenate([[True], np.linalg.norm(diff, axis=1) > 0])
        q = p[keep]
        if len(q) >= 2:
            sq = geometry.arc_length(q)
            m = max(int(math.ceil(sq[-1] / step - 1e-9)), 1)
            want = geometry.points_at(q, np.linspace(0.0, sq[-1], m + 1), sq)
            assert np.array_equal(geometry.resample(p, step), want)


# ---------------------------------------------------------------------------------------------
# flight-plan thinning


def _wiggly3d(rng, n):
    s = np.linspace(0, 1, n)
    x = 316_000.0 + 3000 * s
    y = 4_905_000.0 + 400 * np.sin(rng.uniform(3, 12) * s) + np.cumsum(rng.normal(0, 0.6, n))
    z = 600 + 40 * np.cos(5 * s) + np.cumsum(rng.normal(0, 0.3, n))
    return np.stack([x, y, z], axis=1)


def _hills(bounded: bool) -> Terrain:
    g = Grid(crs=CRS, x0=315_900.0, y0=4_904_500.0, cell=20.0, nx=170, ny=60)
    X, Y = g.mesh()
    h = (
        500.0
        + 150.0 * np.exp(-((X - 317_200.0) ** 2) / (2 * 200.0**2))
        - 90.0 * np.exp(-((X - 318_200.0) ** 2 + (Y - 4_905_100.0) ** 2) / (2 * 300.0**2))
    )
    t = Terrain.from_array(h, g)
    if bounded:
        from dataclasses import replace

        t = replace(t, height_lo=h - 3.0, height_hi=h + 4.0)
    return t


@needs_fused_dot
@pytest.mark.parametrize("seed", range(6))
def test_thin_waypoints_keeps_the_same_vertices(seed):
    rng = np.random.default_rng(200 + seed)
    p = _wiggly3d(rng, int(rng.integers(50, 2500)))
    for tol, k, top in ((0.5, 10_000, None), (5.0, 60, 45.0), (0.5, 3, 2.0), (30.0, 40, 30.0)):
        kw = dict(tolerance_m=tol, max_points=k, max_tolerance_m=top)
        assert _same(old_thin_waypoints(p, **kw), flightplans.thin_waypoints(p, **kw))
        assert _same(old_thin_waypoints(p[:, :2], **kw), flightplans.thin_waypoints(p[:, :2], **kw))


@needs_fused_dot
@pytest.mark.parametrize("bounded", [False, True])
@pytest.mark.parametrize("ceiling", [None, 120.0])
def test_thin_waypoints_with_terrain_keeps_the_same_vertices(bounded, ceiling):
    terr = _hills(bounded)
    rng = np.random.default_rng(11)
    for n in (40, 700, 3000):
        p = _wiggly3d(rng, n)
        for agl in (
            60.0 + rng.normal(0, 3, n),  # well clear
            35.0 + 20.0 * np.sin(np.linspace(0, 30, n)),  # below the floor at times
            80.0 + 45.0 * np.sin(np.linspace(0, 9, n)),
        ):  # above the ceiling at times
            p[:, 2] = terr.height_at(p[:, 0], p[:, 1]) + agl
            for tol in (0.5, 20.0, 1e6):
                kw = dict(
                    tolerance_m=tol,
                    max_points=200,
                    max_tolerance_m=max(tol, 45.0),
                    terrain=terr,
                    min_agl_m=33.0,
                    ceiling_agl_m=ceiling,
                )
                assert _same(old_thin_waypoints(p, **kw), flightplans.thin_waypoints(p, **kw))
    # a straight leg over a ridge: every vertex on the chord, split in the middle
    x = np.linspace(316_000.0, 318_800.0, 301)
    y = np.full_like(x, 4_905_100.0)
    p = np.stack([x, y, np.full_like(x, 700.0)], axis=1)
    kw = dict(tolerance_m=1e6, max_points=1000, terrain=terr, min_agl_m=30.0)
    assert _same(old_thin_waypoints(p, **kw), flightplans.thin_waypoints(p, **kw))
    flat = Terrain.from_array(np.zeros((50, 40)), Grid(CRS, 316_000.0, 4_905_000.0, 100.0, 50, 40))
    p = _wiggly3d(rng, 800)
    kw = dict(tolerance_m=5.0, max_points=100, max_tolerance_m=50.0, terrain=flat, min_agl_m=10.0)
    assert _same(old_thin_waypoints(p, **kw), flightplans.thin_waypoints(p, **kw))


def _same(a, b) -> bool:
    return np.array_equal(a.indices, b.indices) and a.tolerance_m == b.tolerance_m and a.fits == b.fits


@needs_fused_dot
def test_thin_waypoints_of_a_real_track(scene_track):
    terr, tr = scene_track
    kw = dict(tolerance_m=22.5, max_points=120, max_tolerance_m=45.0, terrain=terr, min_agl_m=30.0)
    assert _same(old_thin_waypoints(tr.xyz, **kw), flightplans.thin_waypoints(tr.xyz, **kw))


@pytest.fixture(scope="module")
def scene_track():
    from tests.test_io import make_terrain, make_track

    terr = make_terrain()
    return terr, make_track(terr, n=3000, seed=5)


# ---------------------------------------------------------------------------------------------
# viewer thinning


@needs_fused_dot
@pytest.mark.parametrize("seed", range(8))
def test_viewer_thinning_keeps_the_same_vertices(seed):
    rng = np.random.default_rng(300 + seed)
    p = _wiggly3d(rng, int(rng.integers(100, 20_000)))
    for budget in (50, 800, 3000):
        for tol in (0.0, 1.0, 25.0):
            a, wa = old_thin(p, budget, tol)
            b, wb = thinning.thin_with_deviation(p, budget, tol)
            assert np.array_equal(a, b) and wa == wb, (budget, tol)
    a, wa = old_thin(p[:, :2], 200, 1.0)
    b, wb = thinning.thin_with_deviation(p[:, :2], 200, 1.0)
    assert np.array_equal(a, b) and wa == wb


@needs_fused_dot
def test_viewer_thinning_ties_split_in_the_same_order():
    # a lawnmower of identical lanes, and a hover on a straight line: many equal deviations
    # and halved chords, where only the order of the heap decides what the budget keeps
    lanes = []
    for k in range(12):
        x = np.linspace(0.0, 1000.0, 200)
        lanes.append(np.stack([x if k % 2 == 0 else x[::-1], np.full(200, 100.0 * k), np.zeros(200)], axis=1))
    p = np.concatenate(lanes)
    hover = np.repeat(
        np.stack([np.linspace(0, 500, 50), np.zeros(50), np.full(50, 60.0)], axis=1), 40, axis=0
    )
    s = np.linspace(0, 1, 300)  # a wiggle then a long hover: the budget runs out halving
    wiggle = np.stack([300 * s, 30 * np.sin(40 * s), np.zeros(300)], axis=1)
    both = np.concatenate(
        [
            wiggle,
            np.repeat(
                np.stack([300 + np.linspace(0, 500, 50), np.zeros(50), np.zeros(50)], axis=1), 60, axis=0
            ),
        ]
    )
    for q in (p, hover, np.concatenate([p, hover + 2000.0]), both):
        for budget in (3, 5, 8, 13, 19, 30, 64, 68, 400):
            for tol in (1.0, 5.0):
                a, wa = old_thin(q, budget, tol)
                b, wb = thinning.thin_with_deviation(q, budget, tol)
                assert np.array_equal(a, b) and wa == wb, (budget, tol)


# ---------------------------------------------------------------------------------------------
# the writers' shortcuts


def test_csv_numbers_are_what_a_reader_parses():
    from tests.test_io import make_terrain, make_track

    terr = make_terrain()
    tr = make_track(terr, n=500, seed=2)
    rng = np.random.default_rng(1)
    tr = Track(
        uav=tr.uav,
        t=tr.t,
        xyz=tr.xyz,
        agl=tr.agl,
        rel_speed=np.where(rng.random(500) < 0.1, -0.0, tr.rel_speed),
        speed_mps=tr.speed_mps,
        vz_mps=-np.abs(rng.normal(0, 1e-4, 500)),
    )
    raw = tables.csv_bytes(tr, terr)
    text = raw if isinstance(raw, str) else bytes(raw).decode()
    assert text == tables.track_csv(tr, terr)
    lines = text.splitlines()
    want = np.loadtxt(lines[1:], delimiter=",", dtype=np.float64, ndmin=2)
    values, phase = tables.csv_values(tr)
    assert phase is None and "lon" not in values
    for k, name in enumerate(tables.TRACK_COLUMNS):
        if name not in ("lon", "lat"):
            assert np.array_equal(values[name].view(np.int64), want[:, k].view(np.int64)), name
    # a value that is not finite: the text is written one value at a time, as are the numbers
    bad = Track(
        uav="x",
        t=tr.t,
        xyz=tr.xyz,
        agl=np.where(np.arange(500) == 7, np.nan, tr.agl),
        rel_speed=tr.rel_speed,
        speed_mps=tr.speed_mps,
        vz_mps=tr.vz_mps,
    )
    text = tables.track_csv(bad, terr)
    want = np.loadtxt(text.splitlines()[1:], delimiter=",", dtype=np.float64, ndmin=2)
    got = tables.csv_values(bad)[0]["agl_m"]
    assert np.array_equal(got, want[:, 6], equal_nan=True) and np.isnan(got[7])


def test_compact_geojson_is_written_as_the_lists_would_be(tmp_path):
    from tests.test_io import make_terrain, make_track, make_zigzag, make_zones

    terr = make_terrain()
    g = terr.grid
    form = Formation(tracks=[make_track(terr, n=400, seed=1), make_track(terr, "follower-1", n=400, seed=2)])
    leader = Path3D(xyz=form.tracks[0].xyz, agl=form.tracks[0].agl, ideal=form.tracks[0].xyz)
    kw = dict(zones=make_zones(g), zigzag=make_zigzag(g), formation=form, leader=leader, name="x")
    lists = geojson.mission_feature_collection(terr, **kw)
    compact = geojson.mission_feature_collection(outputs.LonLatOnce(terr), compact=True, **kw)
    f = io.BytesIO()
    geojson.dump(compact, f)
    text = f.getvalue().decode("utf-8")
    assert text == geojson.dumps(lists) == geojson.dumps(compact)
    assert json.loads(text) == json.loads(json.dumps(lists))


def test_lonlat_once_converts_a_view_once_and_others_each_time():
    from tests.test_io import make_terrain

    terr = make_terrain()
    calls = []

    class Counting:
        grid = terr.grid

        def to_lonlat(self, x, y):
            calls.append(len(np.atleast_1d(x)))
            return terr.to_lonlat(x, y)

    once = outputs.LonLatOnce(Counting())
    xyz = np.random.default_rng(0).normal(size=(50, 3)) * 100 + [316_500.0, 4_905_500.0, 0.0]
    a = once.to_lonlat(xyz[:, 0], xyz[:, 1])
    b = once.to_lonlat(xyz[:, 0], xyz[:, 1])
    assert calls == [50] and all(np.array_equal(u, v) for u, v in zip(a, b))
    ref = terr.to_lonlat(xyz[:, 0], xyz[:, 1])
    assert all(np.array_equal(u, v) for u, v in zip(a, ref))
    once.to_lonlat(xyz[:10, 0], xyz[:10, 1])  # another view: converted
    once.to_lonlat([1.0], [2.0])  # not an array's view: each time
    once.to_lonlat([1.0], [2.0])
    assert calls == [50, 10, 1, 1]
    assert once.grid is terr.grid
