"""Formation stage: invariants (separation, AGL), shape keeping, deformation in a valley.

References are independent of the code under test: analytic leader timing, the analytic leader
frame of a straight or circular path, and invariant checkers that recompute distances and heights
from the returned tracks with ``Terrain.height_at``.
"""

from __future__ import annotations

import dataclasses
import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fm2plan.core.clearance import Clearance
from fm2plan.core.envelope import Envelope
from fm2plan.core.measures import min_pairwise_distance
from fm2plan.core.model import Grid, Path3D, Track
from fm2plan.core.terrain import Terrain
from fm2plan.errors import InputError
from fm2plan.flight.formation import config, formation, multirotor, safety
from fm2plan.flight.formation.columns import column_heights

from .checkers import envelope_violations

CELL = 10.0
ENV = Envelope(max_speed_mps=10.0, cruise_speed_mps=10.0)  # multirotor defaults 3 / 1.5 / 2.5
KW = dict(
    envelope=ENV,
    min_separation_m=40.0,
    height_agl_m=60.0,
    cycle_s=4.0,
    window_m=None,
    cell_z_m=10.0,
    saturation_m=30.0,
    # the test terrains have no DEM bounds, so one clearance fits every one of them
    clearance=Clearance(min_agl_m=30.0),
)


def _terrain(H: np.ndarray) -> Terrain:
    return Terrain.from_array(H, Grid("EPSG:32619", 0.0, 0.0, CELL, H.shape[0], H.shape[1]))


def _path(xy: np.ndarray, terrain: Terrain, agl: float = 60.0) -> Path3D:
    z = terrain.height_at(xy[:, 0], xy[:, 1]) + agl
    xyz = np.column_stack([xy, z])
    return Path3D(xyz=xyz, agl=np.full(len(z), agl), ideal=xyz.copy())


def _line(x0, x1, y, n=161) -> np.ndarray:
    x = np.linspace(x0, x1, n)
    return np.column_stack([x, np.full_like(x, y)])


def _triangle(s: float):
    back = s * math.cos(math.radians(30.0))
    return ((back, -s / 2, 0.0), (back, s / 2, 0.0))


def _pyramid(s: float):
    h = s / 2
    return ((h, -h, -h), (h, h, -h), (s + h, -h, -h), (s + h, h, -h))


# --- invariant checkers (recompute from the returned tracks) ----------------------------------


def check_formation(f, terrain: Terrain, kw=KW) -> None:
    t = f.tracks[0].t
    assert np.all(np.diff(t) > 0)
    for tr in f.tracks:
        assert np.array_equal(tr.t, t), "tracks must share one time base"
        assert tr.xyz.shape == (t.size, 3)
        agl = tr.xyz[:, 2] - terrain.height_at(tr.xyz[:, 0], tr.xyz[:, 1])
        assert agl.min() >= kw["clearance"].min_agl_m - 1e-9, f"{tr.uav} below min_agl_m: {agl.min():.2f}"
        np.testing.assert_allclose(tr.agl, agl, atol=1e-9)
        assert np.all((tr.rel_speed >= 0) & (tr.rel_speed <= 1))
        step = np.linalg.norm(np.diff(tr.xyz, axis=0), axis=1) / np.diff(t)
        np.testing.assert_allclose(tr.speed_mps[:-1], step, rtol=1e-9)
        np.testing.assert_allclose(tr.vz_mps[:-1], np.diff(tr.xyz[:, 2]) / np.diff(t), atol=1e-9)
        assert envelope_violations(t, tr.xyz, kw["envelope"]) == [], tr.uav
    if len(f.tracks) > 1:
        dmin = min_pairwise(f)
        assert dmin >= kw["min_separation_m"] - 1e-9, f"separation {dmin:.2f} m"
        assert f.min_separation_m == pytest.approx(dmin)


def min_pairwise(f) -> float:
    """Closest approach of any two UAVs at any instant (straight flight between samples)."""
    pos = np.stack([tr.xyz for tr in f.tracks])
    d = np.inf
    for a in range(len(pos)):
        for b in range(a + 1, len(pos)):
            r = pos[a] - pos[b]  # relative position at the samples
            r0, dr = r[:-1], np.diff(r, axis=0)  # r(s) = r0 + s dr, s in [0, 1]
            dd = (dr * dr).sum(axis=1)
            s = np.clip(-(r0 * dr).sum(axis=1) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
            closest = np.linalg.norm(r0 + s[:, None] * dr, axis=1)
            d = min(d, float(closest.min()), float(np.linalg.norm(r[-1])))
    return d


def frame_targets(lead: np.ndarray, heading: np.ndarray, off) -> np.ndarray:
    """Undeformed positions of the followers, shape (m, n, 3), from an analytic heading (n, 2)."""
    out = []
    for b, r, u in off:
        right = np.column_stack([heading[:, 1], -heading[:, 0]])
        xy = lead[:, :2] - b * heading + r * right
        out.append(np.column_stack([xy, lead[:, 2] + u]))
    return np.stack(out)


# --- tests ------------------------------------------------------------------------------------


@pytest.mark.parametrize("sat", [30.0, 100.0])
def test_leader_only_timing_is_analytic(sat):
    # flat ground, 45 m up, min_agl 30: clearance 15 m. The leader's speed saturates at the
    # nominal clearance (height 60 - min 30 = 30 m) or saturation_m if lower: 15/30 = 0.5 of
    # the cruise speed either way; the recommended speed is W = 15/saturation_m. From rest to
    # rest at the acceleration limit (within the planning margin): the trapezoidal profile.
    from fm2plan.numerics.timing import PLAN_MARGIN

    terrain = _terrain(np.zeros((120, 40)))
    leader = _path(_line(100.0, 1000.0, 200.0), terrain, agl=45.0)
    f = formation(leader, terrain, offsets=(), **{**KW, "saturation_m": sat})
    assert [tr.uav for tr in f.tracks] == ["leader"]
    assert math.isnan(f.min_separation_m)
    tr = f.tracks[0]
    v, a = 0.5 * ENV.cruise_speed_mps, PLAN_MARGIN * ENV.max_accel_mps2
    ramp = v / a
    T = 900.0 / v + ramp  # trapezoid: cruise time plus one ramp
    assert tr.t[-1] == pytest.approx(T, rel=0.01)
    tt = np.clip(tr.t, 0.0, T)
    x_ref = 100.0 + np.where(
        tt < ramp,
        0.5 * a * tt**2,
        np.where(tt > T - ramp, 900.0 - 0.5 * a * (T - tt) ** 2, 0.5 * a * ramp**2 + v * (tt - ramp)),
    )
    # finite differences from rest: the first sample is flown at the speed reached over it, so the
    # discrete profile leads the continuous one by up to one sample's length
    np.testing.assert_allclose(tr.xyz[:, 0], x_ref, atol=float(np.diff(tr.xyz[:, 0]).max()))
    np.testing.assert_allclose(tr.xyz[:, 1:], [[200.0, 45.0]] * len(tr.t), atol=1e-9)
    np.testing.assert_allclose(tr.rel_speed, 15.0 / sat, atol=1e-12)
    mid = (tr.t > ramp + 1.0) & (tr.t < T - ramp - 1.0)
    np.testing.assert_allclose(tr.speed_mps[mid], v, rtol=1e-9)
    check_formation(f, terrain)


@pytest.mark.parametrize("curved", [False, True])
def test_open_terrain_keeps_shape(curved):
    spacing = 100.0
    off = _triangle(spacing)
    terrain = _terrain(np.zeros((160, 160)))
    if curved:  # counter-clockwise arc of radius 500 m around (800, 800)
        a = np.linspace(-math.pi / 2, 0.35 * math.pi, 400)
        xy = np.column_stack([800 + 500 * np.cos(a), 800 + 500 * np.sin(a)])
    else:
        xy = _line(200.0, 1400.0, 800.0)
    f = formation(_path(xy, terrain), terrain, offsets=off, **KW)
    check_formation(f, terrain)
    lead = f.tracks[0].xyz
    if curved:
        r = lead[:, :2] - 800.0
        heading = np.column_stack([-r[:, 1], r[:, 0]]) / np.linalg.norm(r, axis=1)[:, None]
    else:
        heading = np.tile([1.0, 0.0], (len(lead), 1))
    ref = frame_targets(lead, heading, off)
    got = np.stack([tr.xyz for tr in f.tracks[1:]])
    moving = np.linalg.norm(np.diff(lead, axis=0), axis=1) > 0
    sel = np.nonzero(moving)[0][2 * 5 :]  # after a 2-cycle transient, while the leader flies
    err = np.linalg.norm(got[:, sel] - ref[:, sel], axis=2)
    rms = float(np.sqrt((err**2).mean()))
    print(f"RMS offset error ({'curved' if curved else 'straight'}): {rms:.2f} m")
    assert rms < 0.1 * spacing, f"RMS offset error {rms:.1f} m"  # the requirement
    assert rms < (0.03 if curved else 0.01) * spacing  # measured: 0.8 m, 0.0 m


def test_fm2_path_matches_straight_shortcut(monkeypatch):
    """In open terrain the FM² geodesic of a cycle is (to a fraction of a cell) the straight
    shortcut: the two branches of plan_cycle agree."""
    terrain = _terrain(np.zeros((140, 60)))
    cfg = dataclasses.replace(
        config.configure(terrain, **KW), hcol=column_heights(terrain, np.array([[600.0, 300.0]]), 500.0)
    )
    p, goal = np.array([500.0, 280.0, 60.0]), np.array([545.0, 310.0, 64.0])
    others = np.array([[700.0, 300.0, 60.0]])
    fast = multirotor.plan_cycle(p, goal, others, terrain, cfg)
    monkeypatch.setattr(multirotor, "open_segment", lambda *a: False)
    slow = multirotor.plan_cycle(p, goal, others, terrain, cfg)
    assert np.abs(fast - slow).max() < 0.5 * CELL
    assert np.linalg.norm(slow[-1] - goal) < 0.5 * CELL


def test_valley_deforms_and_recovers():
    # a 100 m wide valley between 200 m cliffs for x in [800, 1200]; the formation is 120 m wide
    g = Grid("EPSG:32619", 0.0, 0.0, CELL, 200, 60)
    X, Y = g.mesh()
    H = np.where((X >= 800) & (X <= 1200) & (np.abs(Y - 300) > 50), 200.0, 0.0)
    terrain = Terrain.from_array(H, g)
    spacing = 120.0
    f = formation(_path(_line(200.0, 1800.0, 300.0), terrain), terrain, offsets=_triangle(spacing), **KW)
    check_formation(f, terrain)
    lead, f1, f2 = (tr.xyz for tr in f.tracks)
    spread = np.hypot(f1[:, 0] - f2[:, 0], f1[:, 1] - f2[:, 1])
    before = lead[:, 0] < 700
    inside = (np.minimum(f1[:, 0], f2[:, 0]) > 820) & (lead[:, 0] < 1180)
    after = np.minimum(f1[:, 0], f2[:, 0]) > 1200 + spacing
    assert inside.sum() > 10 and after.sum() > 10
    np.testing.assert_allclose(spread[before], spacing, rtol=0.02)
    assert spread[inside].max() < 0.7 * spacing  # shrinks inside (100 m valley, walls)
    np.testing.assert_allclose(spread[after], spacing, rtol=0.05)  # and recovers
    # the followers stay in the valley (between the cliffs), not over them
    for p in (f1, f2):
        assert np.all(np.abs(p[inside, 1] - 300.0) < 50.0)


def test_pyramid_followers_stay_below_leader():
    terrain = _terrain(np.zeros((150, 60)))
    leader = _path(_line(300.0, 1200.0, 300.0, n=91), terrain)
    f = formation(leader, terrain, offsets=_pyramid(100.0), **KW)
    check_formation(f, terrain)
    assert len(f.tracks) == 5
    # up = -50 m puts them at 10 m AGL: floored half-way between min_agl_m and height_agl_m
    # (45 m, 15 m below the leader); the FM² path may rise at most one voxel level (10 m) above
    # the higher of its two ends within a cycle
    min_agl = KW["clearance"].min_agl_m
    floor = min_agl + 0.5 * (KW["height_agl_m"] - min_agl)
    zl = f.tracks[0].xyz[:, 2]
    for tr in f.tracks[1:]:
        dz = tr.xyz[:, 2] - zl
        assert dz.max() <= floor + KW["cell_z_m"] - 60.0 + 1e-6  # below at every sample
        assert tr.agl.min() >= floor - 1e-6


def _bumps(seed: int, shape=(120, 70)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    X, Y = np.meshgrid(np.arange(shape[0]) * CELL, np.arange(shape[1]) * CELL, indexing="ij")
    H = np.zeros(shape)
    for _ in range(5):
        cx, cy = rng.uniform(0, shape[0] * CELL), rng.uniform(0, shape[1] * CELL)
        H += rng.uniform(20, 90) * np.exp(-((X - cx) ** 2 + (Y - cy) ** 2) / (2 * 120.0**2))
    return H


def _custom(seed: int, sep: float):
    """1–3 random offsets (back, right, up), pairwise (and from the leader) at least ``sep``."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 4))
    while True:
        off = np.column_stack([rng.uniform(-80, 160, n), rng.uniform(-120, 120, n), rng.uniform(-40, 40, n)])
        if config.shape_distances(off).min() >= sep:
            return tuple(map(tuple, off))


@settings(
    max_examples=int(os.environ.get("FM2PLAN_HYPOTHESIS_N", "8")),
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    seed=st.integers(0, 10_000),
    shape=st.sampled_from(["line", "triangle", "pyramid", "custom"]),
    bend=st.floats(-0.6, 0.6),
    cycle_s=st.sampled_from([2.0, 4.0, 7.0]),
    sep=st.sampled_from([30.0, 40.0]),
)
def test_invariants_on_random_terrain(seed, shape, bend, cycle_s, sep):
    kw = {**KW, "cycle_s": cycle_s, "min_separation_m": sep}
    terrain = _terrain(_bumps(seed))
    # a curving leader path (a U-ish turn for large |bend|) at 60 m above the ground
    a = np.linspace(0.0, 1.0, 120)
    xy = np.column_stack([250 + 700 * a, 350 + 250 * bend * np.sin(math.pi * a * 1.5)])
    off = {
        "line": ((100.0, 0.0, 0.0), (200.0, 0.0, 0.0)),
        "triangle": _triangle(100.0),
        "pyramid": _pyramid(100.0),
    }.get(shape) or _custom(seed, sep)
    f = formation(_path(xy, terrain), terrain, offsets=off, **kw)
    assert len(f.tracks) == 1 + len(off)
    check_formation(f, terrain, kw)


def test_rejects_bad_inputs():
    terrain = _terrain(np.zeros((60, 40)))
    leader = _path(_line(100.0, 400.0, 200.0, n=31), terrain)
    with pytest.raises(InputError, match="min_separation_m"):
        formation(leader, terrain, offsets=((20.0, 0.0, 0.0),), **KW)
    one = Path3D(xyz=leader.xyz[:1], agl=leader.agl[:1], ideal=leader.ideal[:1])
    with pytest.raises(InputError):
        formation(one, terrain, offsets=(), **KW)
    with pytest.raises(InputError, match="window_m"):
        formation(leader, terrain, offsets=_triangle(100.0), **{**KW, "window_m": 5.0})
    with pytest.raises(InputError, match="height_agl_m"):
        formation(leader, terrain, offsets=(), **{**KW, "clearance": Clearance(min_agl_m=70.0)})


def test_column_heights_bound_the_bilinear_ground():
    # brute force: the maximum of Terrain.height_at over each cell's square, densely sampled
    rng = np.random.default_rng(3)
    H = rng.normal(size=(7, 6)) * 10.0
    terrain = _terrain(H)
    everywhere = np.array([[0.0, 0.0]])
    col = column_heights(terrain, everywhere, reach_m=100 * CELL)
    u = np.linspace(-0.5, 0.5, 41) * CELL
    for i in range(H.shape[0]):
        for j in range(H.shape[1]):
            X, Y = np.meshgrid(i * CELL + u, j * CELL + u)
            assert col[i, j] == pytest.approx(terrain.height_at(X, Y).max(), abs=1e-9)
    # far from the path (beyond the reach) the columns are the plain cell heights
    big = _terrain(rng.normal(size=(60, 50)) * 10.0)
    col = column_heights(big, np.array([[0.0, 0.0]]), reach_m=2 * CELL)
    r = 2 + 2 + 1  # ceil(reach / cell) + 2, + the end cell
    assert np.array_equal(col[r:, :], big.height[r:, :])
    assert np.all(col[:4, :4] >= big.height[:4, :4])


def test_window_velocity_edt_matches_fm2_velocity_map():
    # the windows' W (exact distance transform) against fm2.velocity_map (first FMM wave)
    from fm2plan.numerics import fm2

    rng = np.random.default_rng(7)
    h = np.array([10.0, 10.0, 10.0])
    x, y, z = np.meshgrid(*(np.arange(n) * 10.0 for n in (21, 19, 12)), indexing="ij")
    ground = 20.0 + 15.0 * np.sin(x / 60.0) * np.cos(y / 80.0)
    free = z > ground
    for _ in range(2):
        c = rng.uniform([40, 40, 60], [160, 140, 90])
        free &= (x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2 >= 40.0**2
    w_edt = multirotor.window_velocity(free, h, 30.0)
    w_fmm = fm2.velocity_map(free, spacing=h, saturation_m=30.0)
    assert np.array_equal(w_edt == 0, ~free)
    err = np.abs(w_edt - w_fmm)[free] * 30.0  # metres
    # the FMM's worst case is its first step off a corner, where three sources give h/sqrt(3)
    # for an exact distance h: (1 - 1/sqrt(3)) h = 4.2 m at 10 m voxels; typical errors are small
    assert err.max() <= (1 - 1 / math.sqrt(3)) * 10.0 + 1e-6
    assert np.median(err) < 0.5


def test_invariant_repair_when_planned_paths_cross():
    # two followers planned straight through each other (and one through the ground), the
    # leader standing still between them: the repaired samples keep every invariant
    terrain = _terrain(np.zeros((60, 40)))
    cfg = config.configure(terrain, **KW)
    n = cfg.n_sub
    lead = np.tile([300.0, 200.0, 60.0], (n, 1))
    a0, b0 = np.array([240.0, 150.0, 60.0]), np.array([360.0, 150.0, 60.0])
    frac = np.arange(1, n + 1)[:, None] / n
    planned = np.stack([a0 + frac * (b0 - a0), b0 + frac * (a0 - b0)])
    planned[1, :, 2] = np.linspace(60.0, 10.0, n)  # and the second one dives
    out = safety.enforce(np.vstack([lead[0], a0, b0]), lead, planned, terrain, cfg)
    assert not np.allclose(out, planned)  # the repair did act
    allp = np.concatenate(
        [np.vstack([lead[:1], a0[None], b0[None]]).reshape(3, 1, 3), np.concatenate([lead[None], out])],
        axis=1,
    )  # (3, n + 1, 3)
    for u in range(3):
        agl = allp[u, :, 2] - terrain.height_at(allp[u, :, 0], allp[u, :, 1])
        assert agl.min() >= KW["clearance"].min_agl_m
        step = np.linalg.norm(np.diff(allp[u], axis=0), axis=1)
        assert step.max() <= cfg.reach + 1e-9
    # the separation holds between the samples too (linear motion, exact closest approach)
    tracks = [
        Track(
            uav=str(u),
            t=np.arange(n + 1.0),
            xyz=allp[u],
            agl=np.zeros(n + 1),
            rel_speed=np.zeros(n + 1),
            speed_mps=np.zeros(n + 1),
            vz_mps=np.zeros(n + 1),
        )
        for u in range(3)
    ]
    assert min_pairwise_distance(tracks) >= KW["min_separation_m"]
    # the first follower did advance toward its target
    assert np.linalg.norm(out[0, -1] - b0) < np.linalg.norm(a0 - b0) - 0.25 * cfg.reach * n


FW = Envelope(
    vehicle="fixed-wing",
    max_speed_mps=16.0,
    cruise_speed_mps=14.0,
    max_climb_mps=5.0,
    max_descent_mps=5.0,
    max_accel_mps2=2.5,
    min_speed_mps=10.5,
    max_bank_deg=30.0,
)


def test_fixed_wing_line_flies_the_leader_track_within_its_envelope():
    # an S of two 250 m-radius arcs over bumps: every UAV within the band, the bank limit, the
    # climb and descent rates, never holding still, and the separation kept at every instant
    terrain = _terrain(_bumps(4, shape=(220, 140)))
    a = np.linspace(0.0, math.pi, 300)
    xy = np.vstack(
        [
            np.column_stack([600 + 250 * np.cos(math.pi - a), 600 + 250 * np.sin(a)]),
            np.column_stack([1100 + 250 * np.cos(math.pi - a), 600 - 250 * np.sin(a)]),
        ]
    )
    kw = {**KW, "envelope": FW, "min_separation_m": 40.0}
    f = formation(_path(xy, terrain), terrain, offsets=((100.0, 0.0, 0.0), (200.0, 0.0, 0.0)), **kw)
    check_formation(f, terrain, kw)
    for tr in f.tracks:
        vh = np.hypot(*np.diff(tr.xyz[:, :2], axis=0).T) / np.diff(tr.t)
        assert vh.min() >= FW.min_speed_mps - 1e-9
    # the followers fly (a cut of) the leader's own track: within a metre of it
    from .checkers import point_polyline_distance

    for tr in f.tracks[1:]:
        late = tr.t > 60.0
        assert point_polyline_distance(tr.xyz[late, :2], f.tracks[0].xyz[:, :2]).max() < 1.0


def test_fixed_wing_triangle_in_tight_turns_falls_in_behind():
    # lanes 120 m apart: a rigid triangle 100 m wide cannot turn there as fixed-wings (the speed
    # band draws both followers in toward the leader's track, where they met: it was refused);
    # the second follower falls in behind the first through the turn
    from fm2plan.core.measures import min_pairwise_distance

    terrain = _terrain(np.zeros((160, 100)))
    xy = np.vstack([_line(200.0, 1200.0, 300.0), _line(1200.0, 200.0, 420.0)])
    kw = {**KW, "envelope": FW}
    f = formation(_path(xy, terrain), terrain, offsets=_triangle(100.0), **kw)
    check_formation(f, terrain, kw)  # min AGL, envelope, separation, from the tracks
    assert min_pairwise_distance(f.tracks) >= KW["min_separation_m"]
    for tr in f.tracks:  # within the fixed-wing's speed band throughout
        v = np.linalg.norm(np.diff(tr.xyz, axis=0), axis=1) / np.diff(tr.t)
        assert v.min() >= FW.min_speed_mps - 1e-6 and v.max() <= FW.max_speed_mps + 1e-6, tr.uav
    # in the turn (x > 1200) follower-2 is further behind the leader than follower-1
    lead, f1, f2 = (tr.xyz for tr in f.tracks)
    turn = lead[:, 0] > 1150.0
    d1 = np.linalg.norm(f1[turn, :2] - lead[turn, :2], axis=1)
    d2 = np.linalg.norm(f2[turn, :2] - lead[turn, :2], axis=1)
    assert d2.max() > d1.max() + KW["min_separation_m"]


def test_no_fly_cells_are_never_entered_and_shrink_the_shape():
    # a leader flying 40 m from a no-fly block; its triangle is 100 m wide: the follower on the
    # block's side keeps out of it (the shape shrinks there) and every invariant holds
    terrain = _terrain(np.zeros((200, 80)))
    X, Y = terrain.grid.mesh()
    block = (X > 700.0) & (X < 1100.0) & (Y > 340.0)
    kw = {**KW, "clearance": Clearance.over(terrain, min_agl_m=30.0, no_fly=block)}
    f = formation(_path(_line(200.0, 1700.0, 300.0), terrain), terrain, offsets=_triangle(100.0), **kw)
    check_formation(f, terrain)
    g = terrain.grid
    for tr in f.tracks:
        p = tr.xyz
        q = np.vstack([a + np.linspace(0, 1, 12)[:, None] * (b - a) for a, b in zip(p[:-1], p[1:])])
        i = np.clip(np.floor((q[:, 0] - g.x0) / g.cell + 0.5).astype(int), 0, g.nx - 1)
        j = np.clip(np.floor((q[:, 1] - g.y0) / g.cell + 0.5).astype(int), 0, g.ny - 1)
        assert not block[i, j].any(), tr.uav
    # without the block the left follower (y = 350) would fly through it
    free = formation(_path(_line(200.0, 1700.0, 300.0), terrain), terrain, offsets=_triangle(100.0), **KW)
    left = max(free.tracks[1:], key=lambda tr: tr.xyz[:, 1].mean())
    x, y = left.xyz[:, 0], left.xyz[:, 1]
    assert np.any((x > 720) & (x < 1080) & (y > 345))
