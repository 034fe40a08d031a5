"""POD per cell from tracks (fm2plan.coverage.pod) against analytic results and a brute force.

The brute force shares no code with the kernel: it walks densely sampled tracks cell by cell in
Python with the sensors' own lateral-range functions (``Sensor.pod``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import norm

from fm2plan.core.model import GROUND, SURVEY, Grid, Track
from fm2plan.coverage.pod import pass_events
from fm2plan.coverage.sensors import CameraSensor, SwathSensor, SweepWidthSensor

CELL = 10.0


def _grid(n=60):
    return Grid("EPSG:32633", 0.0, 0.0, CELL, n, n)


def _track(xy, z, speed=10.0, name="u", phase=None):
    xy = np.asarray(xy, float)
    s = np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    t = s / speed
    zz = np.broadcast_to(np.asarray(z, float), (len(xy),)).copy()
    xyz = np.column_stack([xy, zz])
    zero = np.zeros(len(t))
    ph = None if phase is None else np.asarray(phase, np.int8)
    return Track(name, t, xyz, zz.copy(), zero, zero + speed, zero, ph)


def _lanes(xs, y0, y1, z):
    pts = []
    for k, x in enumerate(xs):
        ys = (y0, y1) if k % 2 == 0 else (y1, y0)
        pts += [(x, ys[0]), (x, ys[1])]
    return _track(pts, z)


def _brute_pod(tracks, sensor, grid, ground, step=1.0):
    """POD per cell: dense samples, passes (runs of in-view samples split where the track comes
    back, the kernel's definition), p at the closest sample of each pass."""
    pod = np.zeros(grid.shape)
    xs, ys = grid.xs, grid.ys
    for tr in tracks:
        # dense samples along the polyline
        p = tr.xyz
        samples = [p[0]]
        for a, b in zip(p[:-1], p[1:]):
            n = max(1, int(math.ceil(np.hypot(*(b - a)[:2]) / step)))
            for f in np.arange(1, n + 1) / n:
                samples.append(a + f * (b - a))
        S = np.array(samples)
        for i, cx in enumerate(xs):
            for j, cy in enumerate(ys):
                d = np.hypot(S[:, 0] - cx, S[:, 1] - cy)
                h = S[:, 2] - ground[i, j]
                pk = np.array([sensor.pod(np.array([dd]), hh)[0] for dd, hh in zip(d, h)])
                seen = pk > 0
                miss = 1.0
                open_, dmin, kmin, risen = False, 0.0, 0, False
                for k in range(len(seen) + 1):
                    if k < len(seen) and seen[k] and open_ and not (risen and d[k] < d[k - 1]):
                        if d[k] < dmin:
                            dmin, kmin = d[k], k
                        elif d[k] > 2 * dmin + grid.cell:
                            risen = True
                        continue
                    if open_:  # the pass ends before k
                        miss *= 1 - pk[kmin]
                        open_ = False
                    if k < len(seen) and seen[k]:
                        open_, dmin, kmin, risen = True, d[k], k, False
                pod[i, j] = 1 - (1 - pod[i, j]) * miss
    return pod


def test_a_straight_track_over_a_uniform_square_sweeps_its_strip():
    g = _grid()
    ground = np.zeros(g.shape)
    w = 80.0
    tr = _track([(300.0, -50.0), (300.0, 650.0)], 60.0)
    ev = pass_events([tr], SwathSensor(w), g, ground)
    pod = ev.pod()
    strip = np.abs(g.xs - 300.0) <= w / 2
    assert np.array_equal(pod, np.broadcast_to(strip[:, None], g.shape).astype(float))
    prob = np.full(g.shape, 1.0 / pod.size)
    # POD = swept fraction: the strip's cells over all cells
    assert ev.pos_at(prob, [1e9])[0] == pytest.approx(strip.sum() / g.nx, rel=1e-12)


@pytest.mark.parametrize(
    "sensor",
    [
        SwathSensor(70.0),
        CameraSensor(hfov_deg=60, image_px=600),
        SweepWidthSensor(40.0, "inverse-cube"),
        SweepWidthSensor(50.0, "exponential"),
    ],
)
def test_kernel_matches_the_brute_force_on_random_tracks(sensor):
    rng = np.random.default_rng(5)
    g = _grid(24)
    ground = rng.uniform(0, 5, g.shape)
    tracks = []
    for u in range(2):
        xy = rng.uniform(0, 240, (5, 2))
        tracks.append(_track(xy, 45.0 + 10 * u, name=f"u{u}"))
    got = pass_events(tracks, sensor, g, ground, step_m=1.0, line_of_sight=False).pod()
    want = _brute_pod(tracks, sensor, g, ground, step=1.0)
    # run boundaries can differ by a sample where a cell is at the edge of the view
    assert np.abs(got - want).max() <= 0.35
    assert np.mean(np.abs(got - want) > 1e-2) < 0.02  # the brute force samples points
    assert got.sum() == pytest.approx(want.sum(), rel=0.02)


def test_repeated_passes_accumulate():
    g = _grid()
    ground = np.zeros(g.shape)
    cam = CameraSensor(hfov_deg=90, image_px=2000, p_detect=0.8)
    tr = _track([(300.0, -100.0), (300.0, 700.0), (302.0, 700.0), (302.0, -100.0)], 50.0)
    pod = pass_events([tr], cam, g, ground).pod()
    assert pod[30, 30] == pytest.approx(1 - 0.2**2)
    ev = pass_events([tr], cam, g, ground)
    assert ev.count()[30, 30] == 2


def test_camera_footprint_and_maximum_detection_height():
    g = _grid(100)
    ground = np.zeros(g.shape)
    cam = CameraSensor(hfov_deg=80, image_px=1000, target_size_m=0.5, min_px=4, p_detect=1.0)
    t = math.tan(math.radians(40))
    r_max = 0.5 * 1000 / (4 * 2 * t)  # 74.5 m: the target spans 4 px there
    assert cam.max_range_m == pytest.approx(r_max)
    for h in (20.0, 40.0, 60.0):
        tr = _track([(500.0, -100.0), (500.0, 1100.0)], h)
        pod = pass_events([tr], cam, g, ground).pod()
        half = min(h * t, math.sqrt(max(r_max**2 - h * h, 0)))
        seen = np.abs(g.xs - 500.0) <= half
        assert np.array_equal(pod[:, 50] > 0, seen), h
        assert cam.swath_m(h) == pytest.approx(2 * half)
    tr = _track([(500.0, -100.0), (500.0, 1100.0)], r_max + 1.0)  # too high to detect
    assert pass_events([tr], cam, g, ground).pod().max() == 0.0
    assert cam.swath_m(r_max + 1.0) == 0.0


def test_a_ridge_hides_the_far_slope_from_a_low_uav():
    g = _grid(80)
    x = g.xs[:, None] + 0 * g.ys[None, :]
    ground = np.where(np.abs(x - 400.0) < 15.0, 60.0, 0.0)  # a 60 m wall at x = 400
    cam = CameraSensor(hfov_deg=150, image_px=8000, p_detect=1.0)
    tr = _track([(360.0, -50.0), (360.0, 850.0)], 40.0)  # 40 m up, west of the wall
    pod_los = pass_events([tr], cam, g, ground).pod()
    pod_no = pass_events([tr], cam, g, ground, line_of_sight=False).pod()
    far = (g.xs > 430.0) & (g.xs < 480.0)
    near = (g.xs > 330.0) & (g.xs < 375.0)
    assert pod_no[far, 10:70].min() == 1.0  # in the cone
    assert pod_los[far, 10:70].max() == 0.0  # behind the wall
    assert pod_los[near, 10:70].min() == 1.0


@pytest.mark.parametrize(
    "law, want",
    [
        ("inverse-cube", 2 * norm.cdf(math.sqrt(math.pi / 2)) - 1),
        ("exponential", 1 - math.exp(-1.0)),
        ("definite", 1.0),
    ],
)
def test_parallel_sweeps_at_coverage_one_give_koopmans_pod(law, want):
    w = 40.0
    g = Grid("EPSG:32633", 0.0, 0.0, 4.0, 300, 100)
    ground = np.zeros(g.shape)
    tr = _lanes(np.arange(-400.0, 1600.0, w) + 0.5, -50.0, 450.0, 30.0)
    pod = pass_events([tr], SweepWidthSensor(w, law), g, ground).pod()
    core = pod[75:225, 20:80]  # away from the ends of the lanes
    assert core.mean() == pytest.approx(want, abs=0.01)


def test_ground_phase_does_not_search_and_pos_rises_in_time():
    g = _grid()
    ground = np.zeros(g.shape)
    xy = [(100.0, -50.0), (100.0, 650.0), (400.0, 650.0), (400.0, -50.0)]
    tr = _track(xy, 50.0, phase=[SURVEY, SURVEY, GROUND, GROUND])
    ev = pass_events([tr], SwathSensor(60.0), g, ground)
    pod = ev.pod()
    assert pod[10, 30] == 1.0 and pod[40, 30] == 0.0  # x = 100 flown, x = 400 on the ground
    prob = np.random.default_rng(1).random(g.shape)
    prob /= prob.sum()
    times = np.linspace(0, tr.t[-1], 50)
    pos = ev.pos_at(prob, times)
    assert np.all(np.diff(pos) >= 0)
    assert pos[-1] == pytest.approx((prob * pod).sum(), rel=1e-12)
    # POS at the time the track reaches half of the first lane: about half that lane's mass
    half = ev.pos_at(prob, [tr.t[1] / 2])[0]
    lane = (prob * pod).sum()
    assert 0.4 * lane < half < 0.6 * lane


def test_strips_of_rows_give_the_same_passes(monkeypatch):
    """The state is kept for one strip of grid rows at a time (a big grid's memory): any strip
    size gives the same passes."""
    from fm2plan.coverage import pod as podmod

    rng = np.random.default_rng(8)
    g = _grid(40)
    ground = rng.uniform(0, 20, g.shape)
    tracks = [_track(rng.uniform(0, 400, (6, 2)), 60.0 + 5 * u, name=f"u{u}") for u in range(2)]
    cam = CameraSensor(hfov_deg=70, image_px=3000, p_detect=0.7)
    whole = pass_events(tracks, cam, g, ground)
    monkeypatch.setattr(podmod, "STRIP_CELLS", 7 * g.nx)  # strips of 7 rows
    strips = pass_events(tracks, cam, g, ground)
    assert np.array_equal(whole.pod(), strips.pod()) and np.array_equal(whole.count(), strips.count())
    assert np.array_equal(np.sort(whole.t), np.sort(strips.t))
