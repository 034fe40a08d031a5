"""POS(t): each cell's first-detection time along timed ground tracks, the cumulative probability of
success, its report section and its plot.

The reference is a brute force independent of fm2plan.coverage.detection: every track segment densified every
``DELTA`` metres with linearly interpolated times, and for each cell the first sample within
``width / 2`` of its centre (a loop over cells, vectorised over samples).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from fm2plan.core.model import Formation, Grid, Track, Zones
from fm2plan.coverage import detection
from fm2plan.errors import OutputError
from fm2plan.io import outputs, plots, report
from tests.checkers import point_polyline_distance

CRS = "EPSG:32619"
DELTA = 0.02  # brute-force sample spacing, metres


def brute_detection_time(t, xy, width, grid, inside) -> np.ndarray:
    """First time a sample of the densified track lies within width/2 of each inside cell."""
    t = np.asarray(t, float)
    xy = np.asarray(xy, float)
    st, sx, sy = [t[:1]], [xy[:1, 0]], [xy[:1, 1]]
    for k in range(len(xy) - 1):
        n = max(math.ceil(np.hypot(*(xy[k + 1] - xy[k])) / DELTA), 1)
        u = np.arange(1, n + 1) / n
        st.append(t[k] + u * (t[k + 1] - t[k]))
        sx.append(xy[k, 0] + u * (xy[k + 1, 0] - xy[k, 0]))
        sy.append(xy[k, 1] + u * (xy[k + 1, 1] - xy[k, 1]))
    st, sx, sy = (np.concatenate(v) for v in (st, sx, sy))
    out = np.full(grid.shape, np.inf)
    for i, j in zip(*np.nonzero(inside)):
        cx, cy = grid.x0 + i * grid.cell, grid.y0 + j * grid.cell
        near = np.nonzero(np.hypot(sx - cx, sy - cy) <= 0.5 * width)[0]
        if len(near):
            out[i, j] = st[near[0]]
    return out


def timed(xy, speeds, hover=None):
    """Vertex times of a polyline flown at ``speeds[k]`` on segment k (m/s); ``hover`` maps a
    vertex index to a wait there (the vertex is repeated)."""
    xy = np.asarray(xy, float)
    seg = np.hypot(*np.diff(xy, axis=0).T)
    t = np.concatenate([[0.0], np.cumsum(seg / np.asarray(speeds, float))])
    for k, wait in sorted((hover or {}).items(), reverse=True):
        xy = np.insert(xy, k + 1, xy[k], axis=0)
        t = np.insert(t + np.where(np.arange(len(t)) > k, wait, 0.0), k + 1, t[k] + wait)
    return t, xy


def gaussian_scene(nx=40, ny=30, cell=10.0):
    g = Grid(crs=CRS, x0=5.0, y0=5.0, cell=cell, nx=nx, ny=ny)
    X, Y = g.mesh()
    d = np.exp(-0.5 * (((X - 210.0) / 90.0) ** 2 + ((Y - 150.0) / 60.0) ** 2))
    labels = (d > 0.15).astype(np.int32)
    prob = d / d.sum() * 0.97  # mass on the grid: 0.97 (3 % lies off the grid)
    return g, labels, prob


# a track with a hover, a slow leg, a corner and a second pass over part of the zone
TRACK_XY = [(-20.0, 133.7), (180.3, 141.1), (260.9, 221.4), (361.2, 170.2), (222.2, 92.8), (51.7, 180.6)]
TRACK_V = [12.0, 4.0, 9.0, 15.0, 6.0]


def test_detection_time_matches_the_brute_force():
    g, labels, _ = gaussian_scene()
    t, xy = timed(TRACK_XY, TRACK_V, hover={1: 30.0})
    width = 37.0
    got = detection.detection_time(t, xy, width, g, within=labels > 0)
    want = brute_detection_time(t, xy, width, g, labels > 0)
    assert np.isfinite(want).sum() > 200  # the test sees many cells
    # the seen set is swath_mask's, a superset of the exact swath by a sliver of h²/(4·width)
    assert np.array_equal(np.isfinite(got), detection.swath_mask(xy, width, g, labels > 0))
    assert np.all(np.isfinite(got[np.isfinite(want)]))
    h = min(width, g.cell) / 20.0
    extra = np.isfinite(got) & ~np.isfinite(want)
    if extra.any():
        ii, jj = np.nonzero(extra)
        d = point_polyline_distance(np.column_stack(g.ij_to_xy(ii, jj)), xy)
        assert np.all(d <= math.hypot(0.5 * width, 0.5 * h) + 1e-9)
    # times: swath_mask samples every h metres and its radius exceeds width/2 by at most h/2
    both = np.isfinite(want)
    tol = (h + DELTA) / min(TRACK_V) + 1e-9
    err = np.abs(got[both] - want[both])
    assert err.max() <= tol, (err.max(), tol)
    assert np.all(~np.isfinite(got[labels == 0]))  # outside `within`: never seen


def test_a_hover_is_seen_when_it_starts():
    g = Grid(crs=CRS, x0=0.0, y0=0.0, cell=1.0, nx=60, ny=5)
    t = np.array([0.0, 100.0, 110.0])
    xy = np.array([[0.0, 0.0], [0.0, 0.0], [50.0, 0.0]])  # waits 100 s at the start
    tau = detection.detection_time(t, xy, 10.0, g)
    assert tau[0, 0] == 0.0 and tau[5, 0] == 0.0
    # (20, 0) enters the 5 m swath at x = 15, i.e. 100 + 15 / 5 s
    assert tau[20, 0] == pytest.approx(103.0, abs=0.05 / 5.0 + 1e-9)
    assert np.isinf(tau[56, 0])


@pytest.mark.parametrize("n_tracks", [1, 3])
def test_pos_curve_is_monotone_and_ends_at_the_coverage_pos(n_tracks):
    g, labels, prob = gaussian_scene(nx=60, ny=45, cell=7.0)
    rng = np.random.default_rng(5)
    ts, xys = [], []
    for _ in range(n_tracks):
        pts = np.column_stack([rng.uniform(0, 420, 12), rng.uniform(0, 315, 12)])
        t, xy = timed(pts, rng.uniform(3.0, 15.0, 11))
        ts.append(t)
        xys.append(xy)
    one = n_tracks == 1
    c = detection.pos_curve(ts[0] if one else ts, xys[0] if one else xys, 40.0, g, prob, labels, n_points=300)
    cov = detection.swath_coverage(xys[0] if one else xys, 40.0, g, prob, labels)
    assert c["final_pos"] == pytest.approx(cov["pos"], abs=1e-9)
    assert c["poa_area"] == pytest.approx(cov["poa_area"], abs=1e-12)
    assert 0.2 < c["final_pos"] < c["poa_area"]  # partial cover: a real test
    t_s, pos = c["t_s"], c["pos"]
    assert len(t_s) == 300 and np.all(np.diff(t_s) > 0)
    assert t_s[0] == min(t[0] for t in ts) and t_s[-1] == max(t[-1] for t in ts)
    assert np.all(np.diff(pos) >= 0) and pos[0] >= 0
    assert pos[-1] == pytest.approx(c["final_pos"], abs=1e-12)
    # pos at each sample time is the mass of the cells seen by then
    tau = detection.detection_time(ts[0] if one else ts, xys[0] if one else xys, 40.0, g, within=labels > 0)
    for k in (0, 37, 150, 299):
        assert pos[k] == pytest.approx(prob[tau <= t_s[k]].sum(), abs=1e-12)
    # t50 / t90 are the exact first times the curve reaches 50 % / 90 % of its final value
    for frac, tf in ((0.5, c["t50_s"]), (0.9, c["t90_s"])):
        target = frac * c["final_pos"]
        assert prob[tau < tf].sum() < target <= prob[tau <= tf].sum() + 1e-15
        assert np.all(pos[t_s < tf] < target) and np.all(pos[t_s >= tf] >= target - 1e-15)
    assert c["t50_s"] < c["t90_s"]


def test_straight_track_over_a_uniform_zone_gives_a_linear_pos():
    g = Grid(crs=CRS, x0=0.5, y0=0.5, cell=1.0, nx=120, ny=60)  # cell centres at k + 0.5
    labels = np.zeros(g.shape, dtype=np.int32)
    labels[10:110, 10:50] = 1  # x in [10, 110], y in [10, 50]
    p = 0.8 / 4000.0
    prob = np.where(labels > 0, p, 0.0)
    v, y0, x_start = 8.0, 30.2, -5.0
    x = np.linspace(x_start, 130.0, 271)  # a vertex every 0.5 m
    t = (x - x_start) / v
    xy = np.column_stack([x, np.full_like(x, y0)])
    w = 10.0
    h = min(w, g.cell) / 20.0
    R = math.hypot(0.5 * w, 0.5 * h)
    tau = detection.detection_time(t, xy, w, g, within=labels > 0)
    # analytic: the centre (cx, cy) enters the swath's round front at x = cx - sqrt(R² - dy²)
    X, Y = g.mesh()
    dy = np.abs(Y - y0)
    swept = (labels > 0) & (dy <= R)
    assert swept.sum() == 1000  # 10 rows of 100 cells
    exact = (X - np.sqrt(np.maximum(R * R - dy * dy, 0.0)) - x_start) / v
    assert np.all(np.isinf(tau[~swept]))
    assert np.abs(tau[swept] - exact[swept]).max() <= h / v + 1e-9
    c = detection.pos_curve(t, xy, w, g, prob, labels, n_points=500)
    assert c["final_pos"] == pytest.approx(0.8 * 0.25, abs=1e-12)
    # while the front is inside the zone POS grows linearly: 10 rows × p per metre flown, plus
    # the front's mean lead; each row is a step function within half a cell of its line
    rows = np.unique(dy[swept])
    lead = np.sqrt(R * R - rows**2)
    xt = x_start + v * c["t_s"]
    mid = (xt > 15.0) & (xt < 100.0)
    linear = p * np.sum(xt[mid, None] + lead[None, :] - 10.0, axis=1)
    assert mid.sum() > 250
    assert np.abs(c["pos"][mid] - linear).max() <= 5.0 * p + 10 * p * h + 1e-12
    slope = np.polyfit(c["t_s"][mid], c["pos"][mid], 1)[0]
    assert slope == pytest.approx(10 * p * v, rel=2e-3)
    # half of the swept mass once x(t) + mean lead - 10 = 50
    t50 = (60.0 - lead.mean() - x_start) / v
    assert c["t50_s"] == pytest.approx(t50, abs=0.5 / v + h / v)
    assert c["t90_s"] == pytest.approx((100.0 - lead.mean() - x_start) / v, abs=0.5 / v + h / v)


def test_the_union_of_two_tracks_is_at_least_each_alone():
    g, labels, prob = gaussian_scene()
    ta, a = timed([(0.0, 120.0), (400.0, 130.0), (380.0, 180.0)], [10.0, 10.0])
    tb, b = timed([(200.0, 0.0), (220.0, 300.0), (40.0, 280.0)], [8.0, 8.0])
    tb = tb * (ta[-1] / tb[-1])  # the same time span: the same sample times
    w = 30.0
    both = detection.detection_time([ta, tb], [a, b], w, g, within=labels > 0)
    da = detection.detection_time(ta, a, w, g, within=labels > 0)
    db = detection.detection_time(tb, b, w, g, within=labels > 0)
    assert np.array_equal(both, np.minimum(da, db))
    cu = detection.pos_curve([ta, tb], [a, b], w, g, prob, labels)
    ca = detection.pos_curve(ta, a, w, g, prob, labels)
    cb = detection.pos_curve(tb, b, w, g, prob, labels)
    np.testing.assert_allclose(cu["t_s"], ca["t_s"])
    np.testing.assert_allclose(cu["t_s"], cb["t_s"])
    assert np.all(cu["pos"] >= np.maximum(ca["pos"], cb["pos"]) - 1e-15)
    assert cu["final_pos"] > max(ca["final_pos"], cb["final_pos"])
    assert cu["final_pos"] == pytest.approx(
        detection.swath_coverage([a, b], w, g, prob, labels)["pos"], abs=1e-9
    )


def test_sortie_bounds_are_on_the_curve_and_bad_inputs_are_refused():
    g, labels, prob = gaussian_scene()
    t, xy = timed(TRACK_XY, TRACK_V)
    c = detection.pos_curve(t, xy, 30.0, g, prob, labels, sortie_bounds=[33.3, 1e9], n_points=50)
    assert 33.3 in c["t_s"] and 1e9 not in c["t_s"] and len(c["t_s"]) == 51
    empty = detection.pos_curve(t, xy + 1e4, 30.0, g, prob, labels)
    assert empty["final_pos"] == 0.0 and empty["t50_s"] is None and not empty["pos"].any()
    with pytest.raises(ValueError):
        detection.pos_curve(t[:-1], xy, 30.0, g, prob, labels)
    with pytest.raises(ValueError):
        detection.pos_curve(t[::-1], xy, 30.0, g, prob, labels)
    with pytest.raises(ValueError):
        detection.detection_time([t, t], [xy], 30.0, g)


def _track(uav, t, xy, z=500.0):
    n = len(t)
    xyz = np.column_stack([xy, np.full(n, z)])
    return Track(
        uav=uav,
        t=t,
        xyz=xyz,
        agl=np.full(n, 50.0),
        rel_speed=np.ones(n),
        speed_mps=np.full(n, 10.0),
        vz_mps=np.zeros(n),
    )


def test_report_pos_curve_section():
    g, labels, prob = gaussian_scene()
    zones = Zones(grid=g, labels=labels, level=0.0, zones=[])
    t, xy = timed(TRACK_XY, TRACK_V)
    lead = _track("leader", t, xy)
    f1 = _track("follower-1", t, xy + [0.0, -40.0])
    form = Formation(tracks=[lead, f1])
    rep = report.mission_report(
        crs=CRS, grid=g, formation=form, search=report.Search(zones, prob, 30.0), sortie_bounds=[100.0]
    )
    rep = json.loads(json.dumps(rep, allow_nan=False))
    pc = rep["pos_curve"]
    assert pc["of"] == "formation" and pc["swath_m"] == 30.0
    assert pc["final_pos"] == pytest.approx(rep["coverage"]["formation"]["pos"], abs=1e-9)
    assert len(pc["t_s"]) == len(pc["pos"]) <= 501 and 100.0 in pc["t_s"]
    assert pc["t_s"][0] <= pc["t50_s"] < pc["t90_s"] <= pc["t_s"][-1]
    assert pc["pos"][-1] == pytest.approx(pc["final_pos"], abs=1e-9)
    alone = report.mission_report(
        crs=CRS, grid=g, formation=Formation(tracks=[lead]), search=report.Search(zones, prob, 30.0)
    )
    assert alone["pos_curve"]["of"] == "leader"
    assert alone["pos_curve"]["final_pos"] == pytest.approx(alone["coverage"]["pos"], abs=1e-9)
    assert pc["final_pos"] > alone["pos_curve"]["final_pos"]
    assert report.mission_report(crs=CRS, grid=g)["pos_curve"] is None


def _pixels(path):
    from matplotlib.image import imread

    img = imread(path)
    assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 600
    return img[..., :3]


def test_pos_curve_png_is_written_drawn_and_deterministic(tmp_path):
    g, labels, prob = gaussian_scene()
    t, xy = timed(TRACK_XY, TRACK_V)
    c = detection.pos_curve(t, xy, 30.0, g, prob, labels)
    for name in ("a.png", "b.png"):
        plots.plot_pos_curve(
            tmp_path / name,
            c["t_s"],
            c["pos"],
            sortie_bounds=[60.0],
            t50_s=c["t50_s"],
            t90_s=c["t90_s"],
            poa=c["poa_area"],
            title="x",
        )
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()
    img = _pixels(tmp_path / "a.png")
    assert img.std() > 0.05  # not blank
    # the curve colour (_COLORS[1], #1f77b4) is on the canvas
    blue = np.all(np.abs(img - np.array([0x1F, 0x77, 0xB4]) / 255.0) < 0.08, axis=2)
    assert blue.sum() > 200
    plots.plot_pos_curve(tmp_path / "empty.png", [], [])  # still a valid PNG
    assert _pixels(tmp_path / "empty.png").std() > 0.0
    with pytest.raises(OutputError):
        plots.plot_pos_curve(tmp_path / "a.png", c["t_s"], c["pos"])
    hm = plots.hours_minutes
    assert hm(0) == "0:00" and hm(8940) == "2:29" and hm(3599.9) == "1:00"


def test_pos_curve_png_is_in_the_output_set():
    assert "pos_curve.png" in outputs.PLOTS
