"""The formation stage's check kernels (:mod:`fm2plan._kernels.checks`) against the NumPy code they
replaced, kept here as the oracle: the same answers, bit for bit, on random surfaces with the
DEM's own bounds, flat seas, obstacles, no-fly cells and ceilings, near every threshold."""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from fm2plan.core.clearance import Clearance
from fm2plan.core.envelope import Envelope
from fm2plan.core.gridops import nearest
from fm2plan.core.measures import closest_approach as np_closest_approach
from fm2plan.core.model import Grid
from fm2plan.core.terrain import Terrain
from fm2plan.flight.formation import columns, config, geometry, safety

CELL = 25.0


# --- the NumPy versions (as in fm2plan 7d0dced) ----------------------------------------------


def _old_clearance(terrain, pts, cfg, radius):
    g = terrain.grid
    H = cfg.hcol
    nx, ny = H.shape
    r = max(1, math.ceil(radius / g.cell))
    di, dj = np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1), indexing="ij")
    di = di.ravel()
    dj = dj.ravel()
    out = np.empty(pts.shape[0])
    half = 0.5 * g.cell
    for a in range(0, pts.shape[0], 8192):
        p = pts[a : a + 8192]
        fi, fj = g.xy_to_ij(p[:, 0], p[:, 1])
        ii = np.clip(nearest(fi).astype(np.intp)[:, None] + di, 0, nx - 1)
        jj = np.clip(nearest(fj).astype(np.intp)[:, None] + dj, 0, ny - 1)
        dx = np.maximum(np.abs(p[:, 0:1] - (g.x0 + ii * g.cell)) - half, 0.0)
        dy = np.maximum(np.abs(p[:, 1:2] - (g.y0 + jj * g.cell)) - half, 0.0)
        dz = np.maximum(p[:, 2:3] - (H[ii, jj] + cfg.min_agl), 0.0)
        d = np.sqrt(dx * dx + dy * dy + dz * dz).min(axis=1)
        dv = np.maximum(p[:, 2] - terrain.bounds_at(p[:, 0], p[:, 1])[1] - cfg.min_agl, 0.0)
        out[a : a + 8192] = np.minimum(np.minimum(d, dv), radius)
    return out


def _old_segment_ground(xy, terrain, cfg):
    d = np.hypot(*np.diff(xy[:, :2], axis=0).T)
    q = int(min(64, max(2, math.ceil(float(d.max(initial=0.0)) / (0.25 * cfg.cell)) + 1)))
    f = np.linspace(0.0, 1.0, q)
    a = xy[:-1, None, :2]
    pts = a + f[None, :, None] * (xy[1:, None, :2] - a)
    lo, hi = terrain.bounds_at(pts[..., 0], pts[..., 1])
    if cfg.obst is not None:
        hi = np.maximum(hi, cfg.obst[terrain.grid.nearest_ij(pts[..., 0], pts[..., 1])] - cfg.min_agl)
    return lo, hi


def _old_segments_ok(p, terrain, cfg):
    glo, ghi = _old_segment_ground(p, terrain, cfg)
    f = np.linspace(0.0, 1.0, glo.shape[1])
    z = p[:-1, 2:3] + f[None, :] * (p[1:, 2:3] - p[:-1, 2:3])
    if not ((z - ghi).min() >= cfg.min_agl and (z - glo).max() <= cfg.ceiling):
        return False
    if cfg.forbidden is not None:
        q = p[:-1, None, :2] + f[None, :, None] * (p[1:, None, :2] - p[:-1, None, :2])
        return not cfg.forbidden[terrain.grid.nearest_ij(q[..., 0], q[..., 1])].any()
    return True


def _old_admissible_all(allp, terrain, cfg):
    u = allp.shape[0]
    if not all(_old_segments_ok(allp[a], terrain, cfg) for a in range(u)):
        return False
    for a in range(u):
        for b in range(a + 1, u):
            d = np_closest_approach(allp[a, :-1], allp[a, 1:], allp[b, :-1], allp[b, 1:])
            if d.min() < cfg.sep:
                return False
    return True


# --- random surfaces ---------------------------------------------------------------------------


def _surface(rng, kind: str):
    nx, ny = 48, 40
    grid = Grid("EPSG:32633", 1000.0, -500.0, CELL, nx, ny)
    x = np.arange(nx)[:, None] * CELL
    y = np.arange(ny)[None, :] * CELL
    if kind == "flat":
        H = np.full((nx, ny), 0.0)
    else:
        H = 200.0 + 80.0 * np.sin(x / 170.0) * np.cos(y / 130.0) + rng.normal(0, 6.0, (nx, ny))
        H[20:24, :] += 120.0  # a cliff band
    lo = hi = None
    if kind == "resampled":  # the DEM's own surface around each cell
        lo = H - rng.uniform(0.0, 15.0, H.shape)
        hi = H + rng.uniform(0.0, 15.0, H.shape)
    terrain = Terrain(grid=grid, height=H, height_lo=lo, height_hi=hi)
    obst = forbidden = None
    if kind in ("resampled", "hills"):
        obst = np.full(H.shape, -np.inf)
        obst[30, 10] = H[30, 10] + 100.0
        obst[5:7, 30:33] = H[5:7, 30:33] + 60.0
        forbidden = np.zeros(H.shape, bool)
        forbidden[40:44, 5:12] = True
    hcol = H + rng.uniform(0.0, 10.0, H.shape)
    clearance = Clearance.over(
        terrain,
        min_agl_m=30.0,
        ceiling_agl_m=120.0 if kind != "flat" else None,
        no_fly=forbidden,
        obstacle_top=obst,
    )
    cfg = config.configure(
        terrain,
        envelope=Envelope(),
        min_separation_m=40.0,
        height_agl_m=60.0,
        cycle_s=4.0,
        window_m=None,
        cell_z_m=10.0,
        saturation_m=45.0,
        clearance=clearance,
    )
    return terrain, dataclasses.replace(cfg, hcol=hcol)


def _points(rng, terrain, n, spread=40.0):
    g = terrain.grid
    x = rng.uniform(g.x0 - 2 * CELL, g.x0 + (g.nx + 1) * CELL, n)
    y = rng.uniform(g.y0 - 2 * CELL, g.y0 + (g.ny + 1) * CELL, n)
    z = terrain.height_at(x, y) + rng.uniform(-20.0, 40.0 + spread, n) + 30.0
    return np.column_stack([x, y, z])


KINDS = ["hills", "resampled", "flat"]


@pytest.mark.parametrize("kind", KINDS)
def test_clearance_is_the_numpy_clearance(kind):
    rng = np.random.default_rng(1)
    terrain, cfg = _surface(rng, kind)
    pts = _points(rng, terrain, 3000)
    for radius in (10.0, 30.0, 75.0):
        new = columns.clearance(terrain, pts, cfg, radius)
        old = _old_clearance(terrain, pts, cfg, radius)
        assert np.array_equal(new, old)
        assert (new == 0.0).any() and ((new > 0.0) & (new < radius)).any()
        if radius == 10.0:
            assert (new == radius).any()  # capped ones too


@pytest.mark.parametrize("kind", KINDS)
def test_segments_ok_is_the_numpy_check(kind):
    rng = np.random.default_rng(2)
    terrain, cfg = _surface(rng, kind)
    answers = []
    for _ in range(400):
        n = int(rng.integers(2, 9))
        start = _points(rng, terrain, 1, spread=10.0)[0]
        steps = rng.normal(0.0, rng.choice([3.0, 15.0, 60.0]), (n - 1, 3))
        steps[:, 2] *= 0.2
        p = np.vstack([start, start + np.cumsum(steps, axis=0)])
        new = safety.segments_ok(p, terrain, cfg)
        assert new == _old_segments_ok(p, terrain, cfg), p
        answers.append(new)
    assert 0.1 < np.mean(answers) < 0.9  # both answers happen: the thresholds are hit


@pytest.mark.parametrize("kind", KINDS)
def test_admissible_all_is_the_numpy_check(kind):
    rng = np.random.default_rng(3)
    terrain, cfg = _surface(rng, kind)
    answers = []
    for _ in range(300):
        u = int(rng.integers(2, 6))
        n = int(rng.integers(2, 7))
        start = _points(rng, terrain, 1, spread=0.0)[0] + [0.0, 0.0, 40.0]
        offsets = rng.normal(0.0, 45.0, (u, 1, 3))
        offsets[..., 2] *= 0.1
        moves = np.cumsum(rng.normal(0.0, 6.0, (u, n, 3)), axis=1)
        allp = start + offsets + moves
        new = safety.admissible_all(allp, terrain, cfg)
        assert new == _old_admissible_all(allp, terrain, cfg)
        answers.append(new)
    assert 0.05 < np.mean(answers) < 0.95


def test_closest_approach_kernel_is_the_numpy_one():
    from fm2plan._kernels.checks import closest_approach

    rng = np.random.default_rng(4)
    a0, a1, b0, b1 = rng.normal(0.0, 50.0, (4, 5000, 3))
    b1[:100] = b0[:100] + (a1[:100] - a0[:100])  # parallel moves: v = 0
    got = closest_approach(a0, a1, b0, b1)
    assert np.array_equal(got, np_closest_approach(a0, a1, b0, b1))
    # and against an independent dense sampling of the interval
    tau = np.linspace(0.0, 1.0, 2001)[:, None, None]
    dense = np.linalg.norm((a0 - b0) + tau * ((a1 - b1) - (a0 - b0)), axis=2).min(axis=0)
    assert np.all(got <= dense + 1e-9) and np.all(dense - got < 0.05)


def _old_lift(goals, z, terrain, cfg):
    g = goals.copy()
    g[:, 2] = np.maximum(z, terrain.bounds_at(g[:, 0], g[:, 1])[1] + cfg.z_floor)
    return g


def _old_closest(L, goals):
    p = np.vstack([L[None], goals])
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    return float(d[np.triu_indices(p.shape[0], 1)].min())


def _old_subgoal_scale(L, head, off, s_min, terrain, cfg):
    """``formation._subgoals(...)[1]`` as it was (NumPy, one leader sample)."""
    d = geometry.frame_offsets(off, head)
    m = off.shape[0]
    scales = np.arange(1.0, s_min - 1e-9, -config.S_STEP)
    if scales.size == 0 or scales[-1] > s_min + 1e-9:
        scales = np.append(scales, s_min)
    cand = L[None, None, :] + scales[None, :, None] * d[:, None, :]
    cand = geometry.clip_to_grid(cand.reshape(-1, 3), terrain).reshape(m, scales.size, 3)
    lead_agl = float(L[2] - terrain.height_at(L[0:1], L[1:2])[0])
    ground = terrain.height_at(cand[..., 0], cand[..., 1])
    rigid = cand[..., 2]
    follow = ground + lead_agl + scales[None, :] * d[:, None, 2]
    cand[..., 2] = rigid + np.clip(follow - rigid, -cfg.height_agl, cfg.height_agl)
    ev = np.vstack([L[None], cand.reshape(-1, 3)])
    c_all = _old_clearance(terrain, ev, cfg, cfg.sat)
    # relative to the gray level the slot would have over a uniform surface: the leader's
    # clearance plus the shape's up offset at that scale
    w_ref = np.maximum(np.minimum(c_all[0] + scales[None, :] * d[:, None, 2], cfg.sat) / cfg.sat, 1e-3)
    w = np.minimum(c_all[1:].reshape(m, scales.size) / cfg.sat / w_ref, 1.0)
    s0 = np.clip(w[:, 0], s_min, 1.0)
    s = np.full(m, s_min)
    choice = np.full(m, scales.size - 1)
    for i in range(m):
        ok = np.nonzero((scales <= s0[i] + 1e-9) & (w[i] >= config.W_GOAL))[0]
        if ok.size:
            choice[i] = ok[0]
            s[i] = scales[ok[0]]
    goals = _old_lift(cand[np.arange(m), choice], cand[np.arange(m), choice, 2], terrain, cfg)
    if m > 1 and s.min() < s.max() and _old_closest(L, goals) < config.SEP_MARGIN * cfg.sep:
        s[:] = s.min()
    return s


SHAPES = {
    "triangle": [(52.0, -30.0, 0.0), (52.0, 30.0, 0.0)],
    "pyramid": [(30.0, -30.0, -30.0), (30.0, 30.0, -30.0), (90.0, -30.0, -30.0), (90.0, 30.0, -30.0)],
    "line": [(60.0, 0.0, 0.0), (120.0, 0.0, 0.0), (180.0, 0.0, 0.0)],
}


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("shape", sorted(SHAPES))
def test_subgoal_scales_are_the_numpy_ones(kind, shape, monkeypatch):
    rng = np.random.default_rng(5)
    terrain, cfg = _surface(rng, kind)
    assert (cfg.height_agl, cfg.sat) == (60.0, 45.0)
    assert cfg.z_floor == cfg.min_agl + 0.5 * min(cfg.sat, cfg.height_agl - cfg.min_agl)
    off = np.array(SHAPES[shape])
    s_min = config.min_scale(off, cfg.sep)
    n = 600
    lead = _points(rng, terrain, n, spread=30.0)
    lead[:, 2] = terrain.height_at(lead[:, 0], lead[:, 1]) + rng.uniform(40.0, 90.0, n)
    ang = rng.uniform(0.0, 2.0 * math.pi, n)
    head = np.column_stack([np.cos(ang), np.sin(ang)])
    ks = np.arange(n)
    want = np.array([_old_subgoal_scale(lead[k], head[k], off, s_min, terrain, cfg) for k in ks])
    for threads in ("1", "2"):
        monkeypatch.setenv("FM2PLAN_THREADS", threads)
        got, why = geometry.subgoal_scales(lead, head, ks, off, s_min, terrain, cfg)
        assert np.array_equal(got, want)
        assert np.all((why == 0) == (got == 1.0))  # a reason exactly where the shape shrinks
    if kind != "flat":
        assert (want < 1.0).any() and (want == 1.0).any()  # shrunk and whole shapes


def test_clearance_of_many_points_shared_by_threads_is_the_same(monkeypatch):
    rng = np.random.default_rng(7)
    terrain, cfg = _surface(rng, "resampled")
    pts = _points(rng, terrain, 50000)
    monkeypatch.setenv("FM2PLAN_THREADS", "1")
    one = columns.clearance(terrain, pts, cfg, 30.0)
    monkeypatch.setenv("FM2PLAN_THREADS", "2")
    two = columns.clearance(terrain, pts, cfg, 30.0)
    assert np.array_equal(one, two) and np.array_equal(one, _old_clearance(terrain, pts, cfg, 30.0))


def _old_column_heights(terrain, xy, reach_m, forbidden, obst, min_agl):
    """The map-sized column heights as formation() made them before the window."""
    from fm2plan.core.gridops import footprint_max

    g = terrain.grid
    H = terrain.height
    out = np.array(H, dtype=np.float64, copy=True)
    fi, fj = g.xy_to_ij(xy[:, 0], xy[:, 1])
    r = math.ceil(reach_m / g.cell) + 2
    i0 = max(int(math.floor(float(fi.min()))) - r, 0)
    i1 = min(int(math.ceil(float(fi.max()))) + r + 1, g.nx)
    j0 = max(int(math.floor(float(fj.min()))) - r, 0)
    j1 = min(int(math.ceil(float(fj.max()))) + r + 1, g.ny)
    if i0 < i1 and j0 < j1:
        out[i0:i1, j0:j1] = footprint_max(H, i0, i1, j0, j1)
        if terrain.height_hi is not None:
            out[i0:i1, j0:j1] = np.maximum(out[i0:i1, j0:j1], terrain.height_hi[i0:i1, j0:j1])
    out[forbidden] = columns.WALL
    return np.maximum(out, obst - min_agl)


@pytest.mark.parametrize("kind", ["hills", "resampled"])
def test_windowed_columns_are_the_map_sized_ones(kind):
    """Column heights kept only over the formation's window (elsewhere read from the DEM with
    walls and obstacles) give every crop and every clearance of the map-sized array."""
    rng = np.random.default_rng(8)
    terrain, cfg = _surface(rng, kind)
    xy = np.array([[1000.0 + 10 * CELL, -500.0 + 12 * CELL], [1000.0 + 20 * CELL, -500.0 + 18 * CELL]])
    cols = columns.column_heights(
        terrain, xy, 4 * CELL, forbidden=cfg.forbidden, obstacle_top=cfg.obst, min_agl_m=cfg.min_agl
    )
    full = _old_column_heights(terrain, xy, 4 * CELL, cfg.forbidden, cfg.obst, cfg.min_agl)
    nx, ny = full.shape
    assert cols.win.size < full.size  # a window, not the map
    assert np.array_equal(cols[0:nx, 0:ny], full)
    for _ in range(50):
        i0, i1 = np.sort(rng.integers(0, nx + 1, 2))
        j0, j1 = np.sort(rng.integers(0, ny + 1, 2))
        assert np.array_equal(cols[i0:i1, j0:j1], full[i0:i1, j0:j1])
    assert cols[3, 4] == full[3, 4]
    pts = _points(rng, terrain, 4000)  # also far outside the window
    cfg = dataclasses.replace(cfg, hcol=full)
    want = columns.clearance(terrain, pts, cfg, 45.0)
    assert np.array_equal(want, _old_clearance(terrain, pts, cfg, 45.0))
    cfg = dataclasses.replace(cfg, hcol=cols)
    assert np.array_equal(columns.clearance(terrain, pts, cfg, 45.0), want)


def _walk(rng, n, t0, dt, hold=False):
    """A track of ``n`` rows from ``t0``: random steps in time (a repeated time with ``hold``)
    and in space."""
    steps = rng.uniform(0.2, 2.0, n - 1) * dt
    if hold:
        steps[rng.integers(0, n - 1, 3)] = 0.0  # a row repeated at the same time
    t = t0 + np.concatenate([[0.0], np.cumsum(steps)])
    xyz = np.cumsum(rng.normal(0.0, 15.0, (n, 3)), axis=0) + rng.normal(0.0, 50.0, 3)
    return SimpleNamespace(t=t, xyz=xyz)


@pytest.mark.parametrize("case", ["offset", "same", "inside", "touch", "apart", "hold"])
def test_pair_min_distance_is_the_numpy_one(case):
    """The deconfliction's kernel against ``metrics.min_pairwise_distance`` (union of times,
    np.interp, closest approach), bit for bit, on time bases that overlap in every way."""
    from fm2plan._kernels.checks import pair_min_distance
    from fm2plan.core.measures import min_pairwise_distance

    rng = np.random.default_rng(["offset", "same", "inside", "touch", "apart", "hold"].index(case))
    for _ in range(40):
        a = _walk(rng, int(rng.integers(2, 300)), 0.0, 1.0, hold=case == "hold")
        if case == "same":
            b = SimpleNamespace(t=a.t.copy(), xyz=a.xyz + rng.normal(0.0, 30.0, a.xyz.shape))
        elif case == "inside":
            b = _walk(rng, 20, a.t[0] + 0.3 * (a.t[-1] - a.t[0]), 0.01 * (a.t[-1] - a.t[0]))
        elif case == "touch":  # one common instant
            b = _walk(rng, 50, a.t[-1], 1.0)
        elif case == "apart":
            b = _walk(rng, 50, a.t[-1] + 1.0, 1.0)
        else:
            b = _walk(rng, int(rng.integers(2, 300)), rng.uniform(-50.0, 50.0), 0.7, hold=case == "hold")
        got = pair_min_distance(a.t, a.xyz, b.t, b.xyz)
        if max(a.t[0], b.t[0]) > min(a.t[-1], b.t[-1]):
            assert got == math.inf and case in ("apart", "offset", "hold")
            continue
        want = min_pairwise_distance([a, b])
        assert got == want, (got, want)
        assert got == pair_min_distance(b.t, b.xyz, a.t, a.xyz) or case == "same"
        # a bound (the least distance of the pairs before) prunes windows, never the answer
        for bound in (want * (1 + 1e-12), want, 0.5 * want, rng.uniform(0.0, 3.0) * want):
            assert pair_min_distance(a.t, a.xyz, b.t, b.xyz, bound) == min(bound, want)


def test_pair_min_distance_finds_a_close_pass_between_far_windows():
    """Two tracks far apart but for one crossing: the windows away from it are skipped, the
    crossing's is walked, and the answer is the analytic closest approach (straight passes)."""
    from fm2plan._kernels.checks import pair_min_distance

    t = np.linspace(0.0, 1000.0, 5001)
    a = np.stack([t * 10.0, np.zeros_like(t), np.full_like(t, 100.0)], axis=1)  # along x
    tb = np.linspace(0.0, 1000.0, 3001)
    b = np.stack(
        [np.full_like(tb, 6000.0), (tb - 600.0) * 10.0, np.full_like(tb, 137.0)], axis=1
    )  # along y, crosses x = 6000 at t = 600 (a there)
    assert pair_min_distance(t, a, tb, b) == pytest.approx(37.0, abs=1e-9)
    assert pair_min_distance(t, a, tb, b, 1e4) == pytest.approx(37.0, abs=1e-9)
