"""Tests of fm2plan.numerics.fmm against analytic distances, scikit-fmm, grid Dijkstra and invariants.

Bounds used against the brute-force references (``tests/naive.py``), and why they hold:

* **Upper bound: 4-connected (6 in 3D) Dijkstra** with edge cost ``h / F[entered cell]``. Every
  update of the marcher is at most ``t1 + h / F`` for the frozen face neighbour ``t1`` it comes
  from (the first-order quadratic only goes below its one-axis root when more axes join; the
  second-order update is discarded above that step; start-band cells may be lowered by it), so
  by induction over the Dijkstra order ``T <= D4`` exactly (up to rounding, and the relative
  1e-10 by which the order-2 tie rules let the second-order value pass that step).
* **Lower bound: free-space travel time** ``|x - s| / max(F)``: no continuous path is shorter
  than the straight line, obstacles only lengthen it. The marcher may dip below the true value
  by its discretisation error only (first order never does for one point source in a constant
  speed; second order by under a quarter of a cell here), hence a small tolerance; where fronts
  from different sources meet (shocks) the first-order update can dip by up to about
  ``(1 - 1/sqrt(ndim)) h``, the tolerance used for many sources. The 8-connected Dijkstra is *not*
  a valid bound either way (it overestimates the Euclidean length by up to 8 %, the eikonal
  solution can be above it along axes).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fm2plan.errors import InputError
from fm2plan.numerics.fmm import distance, travel_time
from tests.naive import dijkstra_grid, euclidean_distance

skfmm = pytest.importorskip("skfmm")

SETTINGS = dict(max_examples=40, deadline=None, derandomize=True)


def _radius(shape, centre, spacing=1.0):
    return euclidean_distance(shape, np.array([centre]), spacing)


def _mean_rel_far(T, r, far=100.0):
    sel = r > far
    assert sel.sum() > 1000
    return float(np.mean(np.abs(T[sel] - r[sel]) / r[sel]))


# --- accuracy vs the analytic distance ---------------------------------------------------------


@pytest.mark.parametrize("order, tol", [(1, 0.006), (2, 0.001)])
def test_point_source_2d_matches_euclidean_far_field(order, tol):
    shape, c = (301, 301), (150, 150)
    r = _radius(shape, c)
    T = travel_time(np.ones(shape), np.array([c]), order=order)
    assert _mean_rel_far(T, r) <= tol
    assert T[c] == 0.0


@pytest.mark.parametrize("order, tol", [(1, 0.006), (2, 0.001)])
def test_point_source_3d_matches_euclidean_far_field(order, tol):
    # scikit-fmm: 1.06 % at order 1 on this grid; the wide order-1 start band brings this code
    # to about 0.53 % (0.82 % with a band of 3 cells).
    shape, c = (141, 141, 41), (0, 0, 0)
    r = _radius(shape, c)
    T = travel_time(np.ones(shape), np.array([c]), order=order)
    assert _mean_rel_far(T, r) <= tol


@pytest.mark.parametrize("ndim", [2, 3])
def test_second_order_converges_faster_on_refinement(ndim, monkeypatch):
    # Same physical domain (side 2 m), cells of 1/20 and 1/40 m: the error of order 2 must drop
    # by more than that of order 1 and be smaller at each resolution. The schemes are compared
    # with the same start band (the wide order-1 band would cover most of these small grids).
    import fm2plan.numerics.fmm as fmm_module

    monkeypatch.setitem(fmm_module._BAND_RADIUS, 1, fmm_module._BAND_RADIUS[2])
    errs = {}
    for n in (21, 41) if ndim == 3 else (41, 81):
        h = 2.0 / (n - 1)
        shape = (n,) * ndim
        c = (n // 2,) * ndim
        r = _radius(shape, c, h)
        far = r > 0.5
        for order in (1, 2):
            T = travel_time(np.full(shape, 2.0), np.array([c]), spacing=h, order=order)
            errs[order, n] = np.mean(np.abs(2.0 * T[far] - r[far]))  # speed 2 -> T = r / 2
    (n1, n2) = sorted({k[1] for k in errs})
    for n in (n1, n2):
        assert errs[2, n] < errs[1, n]
    # (Not a clean factor 4: the point source is singular and the start band is a fixed number
    # of cells, so its physical size shrinks with h.)
    assert errs[2, n1] / errs[2, n2] > errs[1, n1] / errs[1, n2]


def test_start_band_is_exact_around_a_point_source():
    shape, c = (21, 21, 21), (10, 10, 10)
    r = _radius(shape, c, (1.0, 2.0, 0.5))
    for order in (1, 2):
        T = travel_time(np.full(shape, 4.0), np.array([c]), spacing=(1.0, 2.0, 0.5), order=order)
        near = (np.abs(np.indices(shape) - np.reshape(c, (3, 1, 1, 1))).max(axis=0)) <= 1
        np.testing.assert_allclose(T[near], r[near] / 4.0, rtol=1e-12)


def test_distance_of_a_single_obstacle_is_euclidean_and_zero_on_obstacles():
    obst = np.zeros((101, 81), dtype=bool)
    obst[30, 40] = True
    obst[70:75, 10:12] = True
    d = distance(obst, spacing=0.5, order=2)
    exact = euclidean_distance(obst.shape, obst, 0.5)
    assert np.all(d[obst] == 0.0)
    far = exact > 5.0
    assert np.mean(np.abs(d[far] - exact[far]) / exact[far]) < 0.003
    # Never above the 4-connected distance.
    d4 = dijkstra_grid(np.ones(obst.shape), obst, 0.5, 4)
    assert np.all(d <= d4 + 1e-9)


@pytest.mark.parametrize("order", [1, 2])
def test_distance_3d_between_euclidean_and_face_dijkstra(order):
    rng = np.random.default_rng(2)
    obst = np.zeros((14, 12, 9), dtype=bool)
    obst[tuple(rng.integers(0, (14, 12, 9), size=(6, 3)).T)] = True
    obst[3:6, 2:9, 4] = True  # a plate: many sources, radius-1 start band
    h = (1.0, 0.8, 1.5)
    d = distance(obst, spacing=h, order=order)
    exact = euclidean_distance(obst.shape, obst, h)
    d6 = dijkstra_grid(np.ones(obst.shape), obst, h, 6)
    assert np.all(d[obst] == 0.0)
    assert np.all(d <= d6 + 1e-9)
    # Where the fronts of two obstacles meet (a shock) the update combines neighbours reached
    # from different obstacles as if they were one plane wave, and dips below the distance by
    # up to about (1 - 1/sqrt(3)) h; elsewhere the scheme error is far smaller.
    assert np.all(d >= exact - (1 - 1 / np.sqrt(3)) * max(h))
    assert np.mean(np.abs(d - exact)[exact > 3]) / np.mean(exact[exact > 3]) < 0.02


def test_distance_without_obstacles_is_inf():
    d = distance(np.zeros((5, 6), dtype=bool))
    assert np.all(np.isinf(d))


# --- variable speed vs scikit-fmm and references ------------------------------------------------


def _random_speed(shape, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(0.5, 2.0, size=shape)


def _layered_speed(shape):
    layers = np.array([1.0, 3.0, 0.5, 2.0])
    idx = (np.arange(shape[0]) * len(layers)) // shape[0]
    return np.broadcast_to(layers[idx].reshape((-1,) + (1,) * (len(shape) - 1)), shape).copy()


@pytest.mark.parametrize("kind", ["layered", "random"])
@pytest.mark.parametrize("shape", [(121, 101), (41, 37, 29)])
def test_variable_speed_agrees_with_scikit_fmm(kind, shape):
    speed = _layered_speed(shape) if kind == "layered" else _random_speed(shape, seed=7)
    c = tuple(s // 3 for s in shape)
    phi = _radius(shape, c)  # zero exactly at the source cell centre, as our point source
    sk = {o: skfmm.travel_time(phi, speed, order=o) for o in (1, 2)}
    scheme_gap = np.mean(np.abs(sk[1] - sk[2]))
    for order in (1, 2):
        T = travel_time(speed, np.array([c]), order=order)
        assert np.all(np.isfinite(T))
        gap = np.mean(np.abs(T - sk[order]))
        assert gap <= scheme_gap, (order, gap, scheme_gap)


@pytest.mark.parametrize("order", [1, 2])
def test_uniform_speed_shortcut_gives_the_same_numbers_as_a_speed_array(order):
    # A uniform speed is marched with one scalar; a single different value in a cell sealed off
    # by obstacles forces the per-cell path without changing the reachable field.
    shape = (40, 33, 9)
    speed = np.full(shape, 2.5)
    T_uniform = travel_time(speed, np.array([[7, 20, 4]]), order=order, spacing=(1.0, 0.5, 2.0))
    sealed = speed.copy()
    sealed[30:33, 1:4, 0:3] = 0.0
    sealed[31, 2, 1] = 0.7
    T_array = travel_time(sealed, np.array([[7, 20, 4]]), order=order, spacing=(1.0, 0.5, 2.0))
    open_ = sealed == 2.5
    same = travel_time(
        np.where(open_, 2.5, 0.0), np.array([[7, 20, 4]]), order=order, spacing=(1.0, 0.5, 2.0)
    )
    np.testing.assert_array_equal(T_array, same)
    assert np.isinf(T_array[31, 2, 1])
    # Away from the sealed block the fields agree exactly with the all-uniform one.
    far = np.ones(shape, dtype=bool)
    far[26:, :8, :] = False
    np.testing.assert_array_equal(T_array[far], T_uniform[far])


def test_layered_plane_wave_is_exact_at_order_one():
    shape = (40, 7)
    speed = _layered_speed(shape)
    src = np.zeros(shape, dtype=bool)
    src[0, :] = True
    T = travel_time(speed, src, spacing=0.25, order=1)
    # Plane wave along axis 0: T[i] = sum_{k=1..i} h / F[k] (slowness of the entered cell).
    expect = np.concatenate([[0.0], np.cumsum(0.25 / speed[1:, 0])])
    np.testing.assert_allclose(T, np.repeat(expect[:, None], shape[1], axis=1), rtol=1e-12)


@pytest.mark.parametrize("order", [1, 2])
def test_layered_plane_wave_is_accurate_at_both_orders_and_exact_in_layers(order):
    # Across a jump of speed the one-cell step is exact; inside a layer the second-order
    # stencil is exact for a linear T, so the error stays at the jumps only.
    shape = (80, 5, 3)
    speed = _layered_speed(shape)
    src = np.zeros(shape, dtype=bool)
    src[0] = True
    T = travel_time(speed, src, order=order)
    expect = np.concatenate([[0.0], np.cumsum(1.0 / speed[1:, 0, 0])])
    err = np.abs(T[:, 2, 1] - expect)
    assert err.max() <= (1e-9 if order == 1 else 0.5 / speed.min())
    np.testing.assert_allclose(T, T[:, :1, :1] * np.ones(shape), rtol=1e-12)  # stays planar


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize(
    "shape, c, spacing", [((60, 50, 20), (25, 20, 8), (1.0, 0.7, 1.9)), ((70, 45), (60, 5), (0.3, 1.0))]
)
def test_monotone_along_every_axis_away_from_the_source(order, shape, c, spacing):
    # Constant speed: on every grid line along an axis, T grows strictly away from the cell
    # closest to the source (a variable speed can move that minimum, so it is not used here).
    T = travel_time(np.full(shape, 1.5), np.array([c]), order=order, spacing=spacing)
    for axis in range(len(shape)):
        d = np.moveaxis(np.diff(T, axis=axis), axis, 0)
        assert np.all(d[c[axis] :] > 0)
        assert np.all(d[: c[axis]] < 0)


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("seed", range(6))
def test_between_free_space_time_and_grid_dijkstra(order, seed):
    rng = np.random.default_rng(seed)
    shape = (24, 19) if seed % 2 == 0 else (9, 8, 7)
    if seed < 4:
        speed = rng.uniform(0.3, 3.0, size=shape)
    else:  # low and wildly varying speed: the second-order update must stay robust
        speed = 10.0 ** rng.uniform(-4.0, 0.0, size=shape)
    speed[rng.random(shape) < 0.2] = 0.0
    c = tuple(int(v) for v in rng.integers(0, shape))
    speed[c] = 1.0
    T = travel_time(speed, np.array([c]), spacing=(0.7,) + (1.3,) * (len(shape) - 1), order=order)
    h = (0.7,) + (1.3,) * (len(shape) - 1)
    d4 = dijkstra_grid(speed, np.array([c]), h, 2 * len(shape))
    assert np.array_equal(np.isinf(T), np.isinf(d4))  # same reachable set (face connectivity)
    fin = np.isfinite(T)
    assert np.all(T[fin] <= d4[fin] * (1 + 1e-12))
    lower = _radius(shape, c, h) / speed.max()
    assert np.all(T[fin] >= lower[fin] - 0.25 * min(h) / speed.max())


# --- masks and early stop ------------------------------------------------------------------------


@pytest.mark.parametrize("order", [1, 2])
def test_all_true_mask_is_identical_and_mask_is_respected(order):
    shape = (50, 40)
    speed = _random_speed(shape, seed=11)
    src = np.array([[10, 12]])
    full = travel_time(speed, src, order=order)
    same = travel_time(speed, src, order=order, mask=np.ones(shape, dtype=bool))
    np.testing.assert_array_equal(full, same)
    mask = np.zeros(shape, dtype=bool)
    mask[5:30, 3:35] = True
    mask[20, 3:25] = False  # a wall inside the tube
    T = travel_time(speed, src, order=order, mask=mask)
    assert np.all(np.isinf(T[~mask]))
    assert np.all(np.isfinite(T[mask]))
    # The mask acts as an obstacle outside: identical to speed 0 there.
    blocked = np.where(mask, speed, 0.0)
    np.testing.assert_array_equal(T, travel_time(blocked, src, order=order))
    if order == 1:  # first order is monotone in its data: fewer cells, later arrival
        assert np.all(T[mask] >= full[mask] - 1e-12)


def test_distance_mask_ignores_obstacles_outside():
    obst = np.zeros((30, 30), dtype=bool)
    obst[5, 5] = obst[25, 25] = True
    mask = np.zeros_like(obst)
    mask[:15, :15] = True
    d = distance(obst, mask=mask)
    assert np.all(np.isinf(d[~mask]))
    # Only the obstacle inside the mask counts: the same as the travel time from it in the mask.
    np.testing.assert_array_equal(d, travel_time(np.ones(obst.shape), np.array([[5, 5]]), mask=mask))
    exact = euclidean_distance(obst.shape, np.array([[5, 5]]))
    assert np.all(d[mask] <= dijkstra_grid(np.ones(obst.shape), np.array([[5, 5]]), 1.0, 4)[mask] + 1e-12)
    assert np.all(d[mask] >= exact[mask] - 0.25)


@pytest.mark.parametrize("order", [1, 2])
def test_stop_at_stops_early_with_exact_stop_cells(order):
    shape = (120, 90)
    speed = _random_speed(shape, seed=5)
    src = np.array([[10, 10]])
    full = travel_time(speed, src, order=order)
    stop = np.array([[30, 40], [45, 12]])
    T = travel_time(speed, src, order=order, stop_at=stop)
    assert T[30, 40] == full[30, 40] and T[45, 12] == full[45, 12]
    t_stop = max(full[30, 40], full[45, 12])
    fin = np.isfinite(T)
    np.testing.assert_array_equal(T[fin], full[fin])  # what is computed is final
    assert np.all(T[fin] <= t_stop)
    assert np.all(np.isinf(T[full > t_stop]))
    assert fin.sum() < 0.5 * T.size


def test_stop_at_boolean_and_unreachable_stop_runs_to_completion():
    speed = np.ones((20, 20))
    speed[10, :] = 0.0
    stop = np.zeros((20, 20), dtype=bool)
    stop[15, 15] = True  # on the other side of a full wall
    T = travel_time(speed, np.array([[2, 2]]), stop_at=stop)
    assert np.all(np.isfinite(T[:10])) and np.all(np.isinf(T[10:]))


# --- hypothesis properties -----------------------------------------------------------------------


@st.composite
def problems(draw, ndim=None):
    ndim = draw(st.sampled_from([2, 3])) if ndim is None else ndim
    side = 12 if ndim == 2 else 6
    shape = tuple(draw(st.integers(2, side)) for _ in range(ndim))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    speed = rng.uniform(0.2, 5.0, size=shape)
    speed[rng.random(shape) < draw(st.sampled_from([0.0, 0.15, 0.3]))] = 0.0
    k = draw(st.integers(1, 3))
    src = np.stack([rng.integers(0, s, size=k) for s in shape], axis=1)
    speed[tuple(src.T)] = rng.uniform(0.2, 5.0, size=k)
    order = draw(st.sampled_from([1, 2]))
    return speed, src, order


@settings(**SETTINGS)
@given(problems())
def test_property_nonnegative_zero_at_sources_inf_where_unreachable(p):
    speed, src, order = p
    T = travel_time(speed, src, order=order)
    assert T.dtype == np.float64 and T.shape == speed.shape
    assert np.all(T[tuple(src.T)] == 0.0)
    assert not np.any(np.isnan(T))
    assert np.all(T >= 0.0)
    assert np.all(np.isinf(T[speed == 0]))
    d4 = dijkstra_grid(speed, src, 1.0, 2 * speed.ndim)
    assert np.array_equal(np.isinf(T), np.isinf(d4))
    assert np.all(T[(T > 0) & np.isfinite(T)] > 0)


@settings(**SETTINGS)
@given(problems())
def test_property_triangle_inequality(p):
    speed, src, order = p
    a = src[:1]
    T_a = travel_time(speed, a, order=order)
    reach = np.argwhere(np.isfinite(T_a))
    b = reach[len(reach) // 2][None, :]
    T_b = travel_time(speed, b, order=order)
    fin = np.isfinite(T_a)
    # T_a(x) <= T_a(b) + T_b(x), up to the scheme error (a fraction of the largest cell step).
    slack = 1.0 / speed[speed > 0].min()
    assert np.all(T_a[fin] <= T_a[tuple(b[0])] + T_b[fin] + 0.5 * slack)
    # Symmetry of the two-point times, up to one cell step (the update uses the slowness of
    # the cell entered, so a -> b and b -> a differ by about |1/F_a - 1/F_b| h).
    assert abs(T_a[tuple(b[0])] - T_b[tuple(a[0])]) <= slack + 1e-9


@settings(**SETTINGS)
@given(problems(), st.floats(0.1, 10.0), st.floats(0.1, 10.0))
def test_property_spacing_scales(p, h, g):
    speed, src, order = p
    base = travel_time(speed, src, order=order)
    scaled = travel_time(speed, src, order=order, spacing=h)
    np.testing.assert_allclose(scaled, h * base, rtol=1e-9)
    # Per-axis: stretching every axis by g equals the scalar spacing g...
    per_axis = travel_time(speed, src, order=order, spacing=(g,) * speed.ndim)
    np.testing.assert_allclose(per_axis, g * base, rtol=1e-9)
    # ...and a speed scaled by g is the same as spacing divided by g.
    np.testing.assert_allclose(travel_time(speed * g, src, order=order), base / g, rtol=1e-9)


@settings(**SETTINGS)
@given(problems(ndim=2), st.floats(0.2, 5.0))
def test_property_per_axis_spacing_on_a_line(p, h1):
    speed, src, order = p
    # A one-cell-wide strip along axis 1: only that axis spacing matters.
    strip = speed[:1].copy()
    strip[:] = 1.0
    s = np.array([[0, 0]])
    T = travel_time(strip, s, order=order, spacing=(7.0, h1))
    np.testing.assert_allclose(T[0], h1 * np.arange(strip.shape[1]), rtol=1e-12)


# --- input validation ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(speed=np.ones(5), sources=np.array([[1]])), "2D or 3D"),
        (dict(speed=-np.ones((4, 4)), sources=np.array([[1, 1]])), "finite and >= 0"),
        (dict(speed=np.full((4, 4), np.nan), sources=np.array([[1, 1]])), "finite and >= 0"),
        (dict(speed=np.ones((4, 4)), sources=np.array([[4, 1]])), "outside the grid"),
        (dict(speed=np.ones((4, 4)), sources=np.array([[1, 1, 1]])), r"shape \(n, 2\)"),
        (dict(speed=np.ones((4, 4)), sources=np.zeros((4, 5), bool)), "differs from the grid"),
        (dict(speed=np.ones((4, 4)), sources=np.zeros((4, 4), bool)), "no source"),
        (dict(speed=np.ones((4, 4)), sources=np.array([[1, 1]]), order=3), "order must be 1 or 2"),
        (dict(speed=np.ones((4, 4)), sources=np.array([[1, 1]]), spacing=(1, 2, 3)), "spacing"),
        (dict(speed=np.ones((4, 4)), sources=np.array([[1, 1]]), spacing=0.0), "spacing"),
        (dict(speed=np.ones((4, 4)), sources=np.array([[1, 1]]), mask=np.ones((4, 3), bool)), "mask shape"),
        (dict(speed=np.eye(4), sources=np.array([[0, 1]])), "speed is 0"),
        (
            dict(speed=np.ones((4, 4)), sources=np.array([[0, 1]]), mask=np.eye(4, dtype=bool)),
            "outside the mask",
        ),
        (
            dict(speed=np.ones((4, 4)), sources=np.array([[1, 1]]), stop_at=np.array([[9, 9]])),
            "outside the grid",
        ),
    ],
)
def test_input_errors(kwargs, match):
    with pytest.raises(InputError, match=match):
        travel_time(**kwargs)


def test_distance_input_errors():
    with pytest.raises(InputError, match="boolean"):
        distance(np.zeros((3, 3)))
    with pytest.raises(InputError, match="2D or 3D"):
        distance(np.zeros(3, dtype=bool))


def test_import_compiles_nothing():
    import subprocess
    import sys

    code = (
        "import sys, fm2plan.numerics.fmm, fm2plan;"
        "assert 'numba' not in sys.modules, 'numba imported';"
        "assert 'fm2plan._kernels.fmm' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("seed", range(4))
def test_cluttered_map_within_the_octile_band_of_grid_dijkstra(order, seed):
    # Constant speed among random blocks. The 8-connected grid distance D8 overestimates the
    # continuous geodesic G by at most the octile factor 1/cos(22.5°)... (= 1.0824) and never
    # underestimates it, so G is in [D8 / 1.0824, D8]; T must lie in that band up to the
    # scheme's error (a few %), and never above the 4-connected distance D4.
    rng = np.random.default_rng(100 + seed)
    speed = np.ones((60, 50))
    for _ in range(14):
        i, j = rng.integers(0, 55), rng.integers(0, 45)
        speed[i : i + rng.integers(2, 9), j : j + rng.integers(2, 9)] = 0.0
    speed[2:5, 2:5] = 1.0
    src = np.array([[3, 3]])
    T = travel_time(speed, src, spacing=0.5, order=order)
    d8 = dijkstra_grid(speed, src, 0.5, 8)
    d4 = dijkstra_grid(speed, src, 0.5, 4)
    fin = np.isfinite(d8) & (d8 > 5.0)
    octile = 1.0 / np.cos(np.pi / 8)
    assert np.all(T[fin] >= d8[fin] / octile * (1 - 0.03))
    assert np.all(T[np.isfinite(d4)] <= d4[np.isfinite(d4)] * (1 + 1e-12))
    # and on average T sits well inside the band, near the continuous value
    assert np.mean(T[fin] / d8[fin]) < 0.99


# --- kernel details (issue 15: frozen-only T, one-pass state set-up) ----------------------------


def test_first_bad_speed_is_the_one_reported():
    # The state pass has no early exit; a second pass finds the first bad cell in flat order.
    speed = np.ones((5, 6))
    speed[4, 5] = np.nan
    speed[3, 1] = -1.0
    speed[2, 2] = np.inf
    with pytest.raises(InputError, match=r"at cell \(2, 2\)"):
        travel_time(speed, np.array([[0, 0]]))
    speed[2, 2] = 0.0
    with pytest.raises(InputError, match=r"-1\.0 at cell \(3, 1\)"):
        travel_time(speed, np.array([[0, 0]]))


@pytest.mark.parametrize("order", [1, 2])
def test_adjacent_sources_mask_and_stop_leave_only_final_values(order):
    # Adjacent sources are TRIAL with T = 0 before they are popped; a neighbour must not read
    # them as frozen early, and cells left TRIAL by stop_at must end inf, never a tentative value.
    rng = np.random.default_rng(11)
    shape = (30, 26, 12)
    speed = rng.uniform(0.5, 2.0, size=shape)
    speed[rng.random(shape) < 0.1] = 0.0
    src = np.array([[10, 10, 5], [10, 11, 5], [11, 10, 5], [10, 10, 6]])
    speed[tuple(src.T)] = 1.0
    mask = np.ones(shape, dtype=bool)
    mask[:, 20:, :] = False
    full = travel_time(speed, src, order=order, mask=mask)
    assert np.all(full[tuple(src.T)] == 0.0)
    assert not np.any(np.isnan(full)) and np.all(full >= 0.0)
    assert np.all(np.isinf(full[~mask]))
    reached = np.flatnonzero(np.isfinite(full))
    stop_cell = reached[np.argsort(full.reshape(-1)[reached])[reached.size // 2]]  # the median time
    stop = np.array([np.unravel_index(stop_cell, shape)])
    T = travel_time(speed, src, order=order, mask=mask, stop_at=stop)
    fin = np.isfinite(T)
    np.testing.assert_array_equal(T[fin], full[fin])
    assert T[tuple(stop[0])] == full[tuple(stop[0])]
    assert np.all(T[fin] <= full[tuple(stop[0])]) and fin.sum() < 0.75 * reached.size
    # The same field with the same sources listed twice and in another order.
    again = travel_time(speed, np.concatenate([src[::-1], src]), order=order, mask=mask)
    np.testing.assert_array_equal(again, full)


# --- bit equality with a plain reference (issue 15: the kernel may get faster, never different) --


def _reference_solve(va, ka, vb, kb, vc, kc, rhs):
    """The upwind quadratic, with the same floating-point operations as the kernel's."""
    import math

    if vb < va:
        va, ka, vb, kb = vb, kb, va, ka
    if vc < vb:
        vb, kb, vc, kc = vc, kc, vb, kb
        if vb < va:
            va, ka, vb, kb = vb, kb, va, ka
    if va == np.inf:
        return np.inf
    db = vb - va
    if db * db * ka >= rhs:
        return va + math.sqrt(rhs / ka)
    a, b, cc = ka + kb, kb * db, kb * db * db - rhs
    d = b * b - a * cc
    if d < 0.0:
        return -1.0
    u = (b + math.sqrt(d)) / a
    dc = vc - va
    if dc < u:
        a, b, cc = a + kc, b + kc * dc, cc + kc * dc * dc
        d = b * b - a * cc
        if d < 0.0:
            return -1.0
        u = (b + math.sqrt(d)) / a
    return va + u


def _reference_travel_time(speed, sources, spacing, order, mask=None, stop_at=None):
    """Fast Marching as documented in :func:`fm2plan.numerics.fmm.travel_time`, in plain Python.

    Cell tuples, a dict of tentative values and ``heapq`` with lazy deletion instead of the
    kernel's flat arrays and indexed 8-ary heap; the same arithmetic step for step (exact start
    band, frozen-only ``T``, first- and second-order update and its fallbacks, the order-2
    update of the cells two steps away, the tie rules and batches), so the same bits: the order
    in which cells of *equal* value are frozen does not matter (order 2 freezes them as one
    batch; at order 1 the result does not depend on it).
    """
    import heapq
    import itertools
    import math

    TIE = 1e-10  # fm2plan._kernels.fmm.TIE

    nd = speed.ndim
    shp = speed.shape
    h = np.broadcast_to(np.asarray(spacing, dtype=float), (nd,)).tolist()
    k = [1.0 / (x * x) for x in h]
    ok = speed > 0 if mask is None else (speed > 0) & mask
    src = list(dict.fromkeys(tuple(int(v) for v in s) for s in sources))
    full = 12 if order == 1 else 2
    budget = max(8 * speed.size, 64 * (2 * full + 1) ** nd)
    radius = full
    while radius > 1 and len(src) * (2 * radius + 1) ** nd > budget:
        radius -= 1
    stop = set() if stop_at is None else {tuple(int(v) for v in s) for s in stop_at if ok[tuple(s)]}

    def inside(c):
        return all(0 <= c[a] < shp[a] for a in range(nd))

    def shifted(c, a, by):
        return c[:a] + (c[a] + by,) + c[a + 1 :]

    def box(lo, hi):
        return tuple(slice(max(a, 0), b + 1) for a, b in zip(lo, hi))

    # Sources and the exact start band (T = 0 on sources during the set-up, as in the kernel).
    setup = np.full(shp, np.inf)
    tentative = {}
    for s in src:
        setup[s] = tentative[s] = 0.0
    fixed = set(src)
    band = set()
    for s in src:
        if not any(
            inside(n) and ok[n] and setup[n] != 0.0
            for a in range(nd)
            for n in (shifted(s, a, -1), shifted(s, a, 1))
        ):
            continue  # no computable non-source face neighbour
        rad = radius
        for r in range(2, radius + 1):
            near = box([c - r for c in s], [c + r for c in s])
            if np.any(ok[near] & (speed[near] != speed[s])):
                rad = r - 1
                break
        clear = bool(np.all(ok[box([c - rad for c in s], [c + rad for c in s])]))
        for o in itertools.product(range(-rad, rad + 1), repeat=nd):
            n = tuple(c + d for c, d in zip(s, o))
            if not any(o) or not inside(n) or not ok[n]:
                continue
            dist = math.sqrt(sum((d * x) ** 2 for d, x in zip(o, h)))
            t = dist * 0.5 * (1.0 / speed[s] + 1.0 / speed[n])
            if t >= setup[n]:
                continue
            if not clear and not np.all(ok[box(np.minimum(s, n), np.maximum(s, n))]):
                continue
            setup[n] = tentative[n] = t
            band.add(n)

    def update(c, tcur):
        """Recompute the neighbours of the frozen cell ``c`` (value ``tcur``)."""
        near = [(shifted(c, a, by), None) for a in range(nd) for by in (-1, 1)]
        if order == 2:  # the cells two steps away, behind a frozen cell
            near += [(shifted(c, a, 2 * by), shifted(c, a, by)) for a in range(nd) for by in (-1, 1)]
        for n, mid in near:
            if not inside(n) or not ok[n] or np.isfinite(T[n]) or n in fixed:
                continue
            if mid is not None and (not np.isfinite(T[mid]) or n not in tentative or n in band):
                continue
            second = order == 2 and n not in band
            t1, t2 = [np.inf] * 3, [np.inf] * 3
            for a in range(nd):
                m = n[a]
                tm = T[shifted(n, a, -1)] if m > 0 else np.inf
                tp = T[shifted(n, a, 1)] if m < shp[a] - 1 else np.inf
                if tp < tm:
                    t1[a] = tp
                    if second and m < shp[a] - 2:
                        t2[a] = T[shifted(n, a, 2)]
                else:
                    t1[a] = tm
                    if second and m > 1 and tm < np.inf:
                        t2[a] = T[shifted(n, a, -2)]
                if second and tm < np.inf and tp < np.inf and abs(tp - tm) <= TIE * abs(t1[a]):  # a tie
                    if tp < tm:
                        bq = T[shifted(n, a, -2)] if m > 1 else np.inf
                    else:
                        bq = T[shifted(n, a, 2)] if m < shp[a] - 2 else np.inf
                    lim = t1[a] + TIE * abs(t1[a])
                    if bq <= lim and (t2[a] > lim or bq > t2[a]):
                        t2[a] = bq
            if nd == 2:
                k2, h2 = 1.0, 1.0  # the kernel pads a third axis of spacing 1, never upwind
            else:
                k2, h2 = k[2], h[2]
            kk, hh = k[:2] + [k2], h[:2] + [h2]
            rhs = 1.0 / (speed[n] * speed[n])
            t = -1.0
            if order == 2:
                w = [t2[a] <= t1[a] + TIE * abs(t1[a]) and t1[a] < np.inf for a in range(3)]
                if any(w):
                    v = [(4.0 * t1[a] - t2[a]) / 3.0 if w[a] else t1[a] for a in range(3)]
                    q = [2.25 * kk[a] if w[a] else kk[a] for a in range(3)]
                    t = _reference_solve(v[0], q[0], v[1], q[1], v[2], q[2], rhs)
                    g = math.sqrt(rhs)
                    tt = t - TIE * t
                    if t < tcur - TIE * abs(tcur) or any(tt > t1[a] + g * hh[a] for a in range(3)):
                        t = -1.0
            if t < 0.0:
                t = _reference_solve(t1[0], kk[0], t1[1], kk[1], t1[2], kk[2], rhs)
            if t < tentative.get(n, np.inf):
                tentative[n] = t
                heapq.heappush(heap, (t, n))

    # The march: T holds frozen values only.
    T = np.full(shp, np.inf)
    heap = [(t, c) for c, t in tentative.items()]
    heapq.heapify(heap)
    left = len(stop)
    while heap:
        # A batch: the smallest value and, at order 2, every value equal to it to rounding, all
        # frozen before their neighbours are recomputed.
        tfirst, c = heapq.heappop(heap)
        if tentative.get(c) != tfirst or np.isfinite(T[c]):
            continue
        lim = tfirst + TIE * abs(tfirst)
        batch = []
        stopped = False
        while True:
            T[c] = tentative.pop(c)
            batch.append(c)
            if c in stop:
                left -= 1
                if left == 0:
                    stopped = True
                    break
            nxt = None
            while order == 2 and heap:
                t, c2 = heap[0]
                if tentative.get(c2) != t or np.isfinite(T[c2]):
                    heapq.heappop(heap)
                    continue
                if t <= lim:
                    heapq.heappop(heap)
                    nxt = c2
                break
            if nxt is None:
                break
            c = nxt
        if stopped:
            break
        for c in batch:
            update(c, T[c])
    return T


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("case", ["plain", "mask", "stop"])
@pytest.mark.parametrize("shape", [(37, 29), (13, 11, 9)])
def test_same_bits_as_a_plain_reference_with_a_random_speed(order, case, shape):
    rng = np.random.default_rng(sum(shape) + order)
    speed = rng.uniform(0.3, 3.0, size=shape)
    speed[rng.random(shape) < 0.15] = 0.0
    src = np.stack([rng.integers(0, s, size=3) for s in shape], axis=1)
    speed[tuple(src.T)] = 1.0
    spacing = (0.7, 1.3, 1.1)[: len(shape)]
    mask = stop = None
    if case == "mask":
        mask = rng.random(shape) < 0.85
        mask[tuple(src.T)] = True
    if case == "stop":
        stop = np.stack([rng.integers(0, s, size=2) for s in shape], axis=1)
    T = travel_time(speed, src, spacing=spacing, order=order, mask=mask, stop_at=stop)
    ref = _reference_travel_time(speed, src, spacing, order, mask, stop)
    np.testing.assert_array_equal(T, ref)
    if case == "stop":  # the march did stop early
        full = travel_time(speed, src, spacing=spacing, order=order)
        assert np.isinf(T).sum() > np.isinf(full).sum()


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize(
    "shape, c, spacing", [((61, 47), (3, 40), (1.0, 0.7)), ((25, 25, 15), (12, 12, 7), (1.0, 0.7, 1.3))]
)
def test_same_bits_as_a_plain_reference_from_a_point_source(order, shape, c, spacing):
    # A uniform speed: the scalar-speed path and the wide order-1 start band.
    T = travel_time(np.full(shape, 1.7), np.array([c]), spacing=spacing, order=order)
    ref = _reference_travel_time(np.full(shape, 1.7), np.array([c]), spacing, order)
    np.testing.assert_array_equal(T, ref)


# --- many sources, extreme speeds --------------------------------------------------------------


def _ring_sources(n, count, radius):
    c = (n - 1) / 2
    ang = 2 * np.pi * np.arange(count) / count
    pts = np.stack([np.round(c + radius * np.cos(ang)), np.round(c + radius * np.sin(ang))], axis=1)
    return np.unique(pts.astype(int), axis=0)


@pytest.mark.parametrize("order", [1, 2])
def test_many_sources_keep_the_start_band(order):
    # Beyond 64 sources each point still gets its exact start band: the mean error against the
    # exact distance stays that of 64 sources (it was 2-4x larger with a radius-1 band).
    shape = (301, 301)
    err = {}
    for count in (64, 65, 650):
        src = _ring_sources(shape[0], count, 100)
        T = travel_time(np.ones(shape), src, order=order)
        err[count] = float(np.mean(np.abs(T - euclidean_distance(shape, src))))
    assert err[65] <= 1.1 * err[64]
    assert err[650] <= 1.1 * err[64]


@pytest.mark.parametrize("order", [1, 2])
def test_many_sources_3d_keep_the_start_band(order):
    shape = (61, 61, 21)
    rng = np.random.default_rng(3)
    err = {}
    for count in (64, 65, 200):
        src = np.stack([rng.integers(0, s, size=count) for s in shape], axis=1)
        T = travel_time(np.ones(shape), src, order=order)
        err[count] = float(np.mean(np.abs(T - euclidean_distance(shape, src))))
    assert err[65] <= 1.5 * err[64]
    assert err[200] <= 1.5 * err[64]


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("v", [1e-200, 1e-160, 1e-300, 1e160, 1e200, 1e300])
def test_extreme_uniform_speeds_give_finite_times(order, v):
    shape, c = (40, 33), (5, 7)
    ref = travel_time(np.ones(shape), np.array([c]), order=order)
    T = travel_time(np.full(shape, v), np.array([c]), order=order)
    assert np.isfinite(T).all() and T[c] == 0.0
    np.testing.assert_allclose(T * v, ref, rtol=1e-12)
    T3 = travel_time(np.full((9, 8, 7), v), np.array([(4, 4, 3)]), order=order, spacing=(1.0, 2.0, 0.5))
    assert np.isfinite(T3).all() and (T3[T3 > 0] > 0).all()
