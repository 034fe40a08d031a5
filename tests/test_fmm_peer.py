"""fm2plan's level-set Fast Marching against scikit-fmm, on scikit-fmm's own examples.

scikit-fmm's test suite is the doctest of ``skfmm.testing`` (examples from FiPy, PyLSMLIB and
scikit-fmm itself). Each case below re-states one of those examples for the features
:mod:`fm2plan.numerics.levelset` supports (masks, ``dx`` scalar or per axis, order 1 and 2,
travel time, both signs of ``phi``, the narrow band) and checks our result against the
example's expected values where it states them, with its tolerance, and against scikit-fmm's
own output on the same input. Not covered (not supported): periodic boundaries, extension
velocities, ``self_test``, arrays of more than 3 axes.

Then symmetry: a symmetric input must give a symmetric answer at order 2 (squares, cubes, 2x2
source blocks, rings; flips and transposes), to 1e-6 cells, for the point-source functions of
:mod:`fm2plan.numerics.fmm` and the level-set ones.
"""

from __future__ import annotations

import numpy as np
import pytest

from fm2plan.errors import InputError
from fm2plan.numerics import fmm, levelset

skfmm = pytest.importorskip("skfmm")


def _both(fn, *args, **kw):
    """Our result and scikit-fmm's on the same arguments."""
    ours = getattr(levelset, fn)(*args, **kw)
    theirs = getattr(skfmm, fn)(*args, **kw)
    return ours, theirs


def _same(ours, theirs, **tol):
    assert np.ma.isMaskedArray(ours) == np.ma.isMaskedArray(theirs)
    if np.ma.isMaskedArray(theirs):
        np.testing.assert_array_equal(np.ma.getmaskarray(ours), np.ma.getmaskarray(theirs))
        ours, theirs = ours.filled(0.0), theirs.filled(0.0)
    np.testing.assert_allclose(ours, theirs, **tol)


def _disc(n=50, r=0.5):
    X, Y = np.meshgrid(np.linspace(-1, 1, n), np.linspace(-1, 1, n))
    return X, Y, X**2 + Y**2 - r**2, 2.0 / (n - 1)


# --- 1D examples ------------------------------------------------------------------------------


@pytest.mark.parametrize("dx", [0.5, 1e-10])
def test_1d_step(dx):
    phi = np.array([-1.0] * 4 + [1.0] * 4)
    ours, theirs = _both("distance", phi, dx=dx)
    np.testing.assert_allclose(ours, (np.arange(8) - 3.5) * dx, rtol=1e-5, atol=1e-8 * dx)
    _same(ours, theirs, rtol=1e-12)


def test_1d_opposite_normals():
    ours, theirs = _both("distance", np.array([-1.0, 1.0, -1.0]))
    np.testing.assert_allclose(ours, [-0.5, 0.5, -0.5])
    _same(ours, theirs)


def test_1d_two_and_six_points():
    np.testing.assert_array_equal(levelset.distance([-1, 1]), [-0.5, 0.5])
    np.testing.assert_allclose(levelset.distance([-1, -1, -1, 1, 1, 1]), [-2.5, -1.5, -0.5, 0.5, 1.5, 2.5])
    np.testing.assert_allclose(levelset.distance([1, 1, 1, -1, -1, -1]), [2.5, 1.5, 0.5, -0.5, -1.5, -2.5])


@pytest.mark.parametrize("dx", [1, [2], 2, 2.0])
def test_1d_zero_cell(dx):
    h = float(np.ravel(dx)[0])
    np.testing.assert_array_equal(levelset.distance([-1, 0, 1], dx=dx), [-h, 0, h])
    np.testing.assert_array_equal(levelset.travel_time([1, 0, -1], [1, 1, 1], dx=dx), [h, 0, h])
    np.testing.assert_array_equal(levelset.travel_time([-1, 0, 1], [1, 1, 1], dx=dx), [h, 0, h])


def test_1d_travel_time():
    np.testing.assert_allclose(
        levelset.travel_time([0, 1, 1, 1, 1], [2, 2, 2, 2, 2]), [0, 0.5, 1.0, 1.5, 2.0]
    )
    np.testing.assert_array_equal(levelset.travel_time([1, 0, -1], [2, 2, 2]), [0.5, 0, 0.5])
    for phi in ([1, 1, 1, -1, -1, -1], [-1, -1, -1, 1, 1, 1]):
        t = levelset.travel_time(phi, np.ones(6))
        np.testing.assert_allclose(t, [2.5, 1.5, 0.5, 0.5, 1.5, 2.5])


def test_1d_travel_time_is_the_unsigned_distance():
    phi = np.arange(-5, 5) + 0.499
    d, t = levelset.distance(phi), levelset.travel_time(phi, np.ones_like(phi))
    np.testing.assert_allclose(t, np.abs(d))
    _same(d, skfmm.distance(phi))


def test_1d_linspace():
    X = np.linspace(-1.0, 1.0, 100)
    phi = np.sign(X)
    ours, theirs = _both("distance", phi, 2.0 / 99)
    np.testing.assert_allclose(ours, X)
    _same(ours, theirs, rtol=1e-9, atol=1e-12)


def test_all_zero():
    np.testing.assert_array_equal(levelset.distance([0, 0]), [0, 0])
    np.testing.assert_array_equal(levelset.travel_time([0, 0], [1, 1]), [0, 0])


# --- 2D examples ------------------------------------------------------------------------------


def test_diagonal_band_negative_side():
    # FiPy's bug: negative neighbours must be compared by absolute distance.
    phi = np.ones((10, 10))
    i, j = np.indices(phi.shape)
    phi[np.abs(i - j) <= 3] = -1
    ours, theirs = _both("distance", phi, order=1)
    for c, v in [(1, -2.70464), (2, -2.50873), (3, -2.47487), (6, -2.47487), (7, -2.50873), (8, -2.70464)]:
        np.testing.assert_allclose(ours[c, c], v, atol=1e-4)
    _same(ours, theirs, rtol=1e-9)


def test_pathological_trial_values_with_dx_per_axis():
    dx, dy = 1.0, 2.0
    vbl = -dx * dy / np.sqrt(dx**2 + dy**2) / 2.0
    vbr, vml = dx / 2, dy / 2.0
    dsq = dx**2 + dy**2
    vmr = (vbr * dx**2 + vml * dy**2 + np.sqrt(max((dx * dy) ** 2 * (dsq - (vbr - vml) ** 2), 0))) / dsq
    phi = np.array(((-1.0, 1.0, -1.0), (1.0, 1.0, 1.0)))
    ours, theirs = _both("distance", phi, dx=(dx, dy), order=1)
    np.testing.assert_allclose(ours, ((vbl, vml, vbl), (vbr, vmr, vbr)))
    _same(ours, theirs, rtol=1e-9)


FIPY = np.array(((-1, -1, 1, 1), (-1, -1, 1, 1), (1, 1, 1, 1), (1, 1, 1, 1)), dtype=float)
FIPY_O1 = [
    [-1.20710678, -0.5, 0.5, 1.5],
    [-0.5, -0.35355339, 0.5, 1.5],
    [0.5, 0.5, 1.20710678, 2.04532893],
    [1.5, 1.5, 2.04532893, 2.75243571],
]
FIPY_O2 = [
    [-1.30473785, -0.5, 0.5, 1.49923009],
    [-0.5, -0.35355339, 0.5, 1.45118446],
    [0.5, 0.5, 0.97140452, 1.76215286],
    [1.49923009, 1.45118446, 1.76215286, 2.33721352],
]


@pytest.mark.parametrize("order, answer", [(1, FIPY_O1), (2, FIPY_O2)])
def test_fipy_square(order, answer):
    d, sd = _both("distance", FIPY, order=order)
    np.testing.assert_allclose(d, answer, rtol=1e-7)
    _same(d, sd, rtol=1e-9)
    t, st = _both("travel_time", FIPY, np.ones_like(FIPY), order=order)
    np.testing.assert_allclose(t, np.abs(answer), rtol=1e-7)
    _same(t, st, rtol=1e-9)


def test_second_order_redistance_lsmlib():
    # A second distance of a distance: needs the update of the cells two steps away.
    phi = levelset.distance([[-1, -1, -1, -1], [1, 1, -1, -1], [1, 1, -1, -1], [1, 1, -1, -1]], order=2)
    phi = levelset.distance(phi, order=2)
    answer = np.array(
        [
            [-0.5, -0.58578644, -1.08578644, -1.85136395],
            [0.5, 0.29289322, -0.58578644, -1.54389939],
            [1.30473785, 0.5, -0.5, -1.5],
            [1.49547948, 0.5, -0.5, -1.5],
        ]
    )
    # Cell (3, 0): scikit-fmm's 1.4955 solves the quadratic over every frozen axis, also axis 0
    # whose extrapolated value (1.57) is above the solution; the upwind rule drops it and gives
    # 1.5, the exact distance to the contour (the vertical line 1.5 cells away).
    exact = answer.copy()
    exact[3, 0] = 1.5
    np.testing.assert_allclose(phi, exact, rtol=1e-7)


def test_second_order_two_steps_away_is_updated():
    phi = np.array([[-1, 1, 1, 1, 1, -1], [-1, -1, -1, -1, -1, -1], [-1, -1, -1, -1, -1, -1]], float)
    phi = levelset.distance(phi)
    assert phi[2, 2] == phi[2, 3]
    phi = levelset.distance(phi)
    assert phi[2, 2] == phi[2, 3]


def test_circle_11x11_order_1():
    n = 11
    y, x = np.mgrid[0:n, 0:n] + 0.5
    phi = np.where((x - n / 2) ** 2 + (y - n / 2) ** 2 < (n / 4) ** 2, 1.0, -1.0)
    ours, theirs = _both("distance", phi, dx=1.0, order=1)
    _same(ours, theirs, rtol=1e-9)
    dX = 0.5
    m1 = dX * dX / np.sqrt(2 * dX**2)
    # cells next to the contour, as stated by the example
    np.testing.assert_allclose(
        [ours[4, 2], ours[4, 3], ours[5, 3], ours[3, 3], ours[3, 5]], [-dX, m1, dX, -m1, dX]
    )


def test_rectangle_with_dx_per_axis_order_1():
    dx, dy, n = 0.5, 2.0, 5
    y, x = np.mgrid[0:n, 0:n]
    x, y = x * dx + dx / 2, y * dy + dy / 2
    Lx, Ly = n * dx, n * dy
    phi = np.where((Lx / 3 < x) & (x < 2 * Lx / 3) & (Ly / 3 < y) & (y < 2 * Ly / 3), 1.0, -1.0)
    ours, theirs = _both("distance", phi, dx=(dy, dx), order=1)
    _same(ours, theirs, rtol=1e-9)
    np.testing.assert_allclose(ours[2, 2], dx * dy / np.sqrt(dx**2 + dy**2) / 2)
    np.testing.assert_allclose([ours[2, 1], ours[1, 2], ours[0, 2]], [-dx / 2, -dy / 2, -3 * dy / 2])


@pytest.mark.parametrize("order", [1, 2])
def test_circular_level_set(order):
    X, Y, phi, dx = _disc()
    ours, theirs = _both("distance", phi, dx, order=order)
    np.testing.assert_allclose(ours, np.sqrt(X**2 + Y**2) - 0.5, atol=dx)
    _same(ours, theirs, rtol=1e-9, atol=1e-12)


def test_planar_level_set():
    X, Y, _, dx = _disc()
    phi = np.ones_like(X)
    phi[0, :] = -1
    ours, theirs = _both("distance", phi, dx)
    np.testing.assert_allclose(ours, Y + 1 - dx / 2.0)
    _same(ours, theirs, rtol=1e-9)


def test_masked_input_casts_a_shadow():
    X, Y, _, dx = _disc()
    phi = np.ones_like(X)
    phi[0, 0] = -1
    mask = (np.abs(X) < 0.25) & (np.abs(Y) < 0.25)
    d0 = np.asarray(levelset.distance(phi, dx)).copy()
    d = levelset.distance(np.ma.MaskedArray(phi.copy(), mask), dx)
    assert np.ma.isMaskedArray(d)
    np.testing.assert_array_equal(d.mask, mask)
    d0[mask] = 0
    dd = d.filled(0.0)
    diff = int((np.abs(d0 - dd) > 0.001).sum())
    assert 635 < diff < 645
    _same(d, skfmm.distance(np.ma.MaskedArray(phi.copy(), mask), dx), rtol=1e-9, atol=1e-12)


def test_eikonal_travel_time():
    X, Y, phi, dx = _disc()
    speed = np.full_like(phi, 2.0)
    ours, theirs = _both("travel_time", phi, speed, dx)
    np.testing.assert_allclose(ours, 0.5 * np.abs(np.sqrt(X**2 + Y**2) - 0.5), atol=dx)
    np.testing.assert_allclose(ours, np.abs(levelset.distance(phi, dx)) / 2, rtol=1e-12)
    # scikit-fmm's travel time checks t2 <= t1 before negating a t2 across the contour, so it
    # uses second order there less often than its own distance(); ours is |distance| / speed.
    _same(ours, theirs, atol=0.05 * dx)


def test_non_square_grid_and_dx_per_axis():
    nx, ny = 50, 250
    X, Y = np.meshgrid(np.linspace(-1, 1, ny), np.linspace(-1, 1, nx))
    phi = X**2 + Y**2 - 0.25
    dx = [2.0 / (nx - 1), 2.0 / (ny - 1)]
    ours, theirs = _both("distance", phi, dx)
    np.testing.assert_allclose(ours, np.sqrt(X**2 + Y**2) - 0.5, atol=1.3 * max(dx))
    # with cells 5 times longer on one axis, the upwind rule (axes above the solution left out)
    # and scikit-fmm's (every frozen axis in) part more often
    _same(ours, theirs, atol=0.25 * max(dx))
    exact = np.sqrt(X**2 + Y**2) - 0.5
    assert np.mean(np.abs(ours - exact)) <= 1.05 * np.mean(np.abs(theirs - exact))


def test_travel_time_with_two_speeds_order_1_and_2():
    X, _, phi, dx = _disc()
    speed = np.where(X > 0, 1.8, 1.0)
    for order in (1, 2):
        ours, theirs = _both("travel_time", phi, speed, dx, order=order)
        # the update rules differ where the speed changes (upwind axes only, causality)
        _same(ours, theirs, atol=0.1 * dx)


def test_3d_corner():
    n = 15
    X = np.linspace(-1, 1, n)
    phi = np.ones((n, n, n))
    phi[0, 0, 0] = -1.0
    dx = 2.0 / (n - 1)
    ours, theirs = _both("distance", phi, dx)
    exact = np.sqrt((X + 1) ** 2 + (X + 1)[:, None] ** 2 + (X + 1)[:, None, None] ** 2)
    np.testing.assert_allclose(ours, exact, atol=dx)
    _same(ours, theirs, rtol=1e-9, atol=1e-12)


def test_3d_sphere_both_orders_and_signs():
    n = 31
    g = np.linspace(-1, 1, n)
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    phi = np.sqrt(X**2 + Y**2 + Z**2) - 0.55
    dx = 2.0 / (n - 1)
    for order in (1, 2):
        ours, theirs = _both("distance", phi, dx, order=order)
        np.testing.assert_allclose(ours, phi, atol=dx)
        _same(ours, theirs, atol=0.02 * dx)
        ours, theirs = _both("travel_time", -phi, np.full_like(phi, 3.0), dx, order=order)
        np.testing.assert_allclose(ours, np.abs(phi) / 3.0, atol=dx / 3.0)
        _same(ours, theirs, atol=0.05 * dx)


# --- masks, small speeds, narrow band ---------------------------------------------------------


def test_small_speeds_are_masked():
    t = levelset.travel_time([-1, -1, 0, 1, 1], [1, 1, 1, 1, 0])
    assert np.ma.isMaskedArray(t)
    np.testing.assert_array_equal(t.data[:-1], [2, 1, 0, 1])
    np.testing.assert_array_equal(t.mask, [False, False, False, False, True])
    t2 = levelset.travel_time([-1, -1, 0, 1, 1], [1, 1, 1, 1, 1e-300])
    np.testing.assert_array_equal(t, t2)
    np.testing.assert_array_equal(t2.mask, t.mask)


def test_mask_cuts_off_the_solution():
    d = levelset.distance(np.ma.MaskedArray([1, 1, 1, 0], [False, True, False, False]))
    np.testing.assert_array_equal(d.mask, [True, True, False, False])
    np.testing.assert_array_equal(d.filled(0.0), [0, 0, 1, 0])


def test_masked_travel_time_with_slow_cells():
    phi = np.array([[1, -1, -1], [0, 0, -1], [0, 0, 1]])
    speed = np.array([[1, 0.01, 0.1], [0, 0, 1.0], [0, 0, 1.0]])
    mphi = np.ma.MaskedArray(phi, phi == 0)
    ours, theirs = _both("travel_time", mphi, speed)
    np.testing.assert_allclose(ours.filled(0.0), ((0.5, 50, 7.5), (0, 0, 0.5), (0, 0, 0.5)))
    _same(ours, theirs, rtol=1e-9)


def test_slow_contour_cell_is_not_zero():
    # scikit-fmm issue 18
    phi = np.array(
        [
            [1, 1, -1, -1, -1, -1, 1],
            [3, 1, -1, -1, -1, -1, 1],
            [3, 3, 1, 1, 1, 1, 3],
            [3, 3, 3, 3, 3, 3, 3],
            [3, 3, 3, 3, 3, 3, 3],
        ],
        float,
    )
    speed = np.ones_like(phi)
    speed[0, 2:6] = [0.057, 0.128, 0.037, 0.039]
    speed[1, 2:6] = [0.199, 0.408, 0.997, 0.688]
    ours, theirs = _both("travel_time", phi, speed)
    assert ours[0][3] != 0
    _same(ours, theirs, rtol=1e-2)


@pytest.mark.parametrize(
    "a",
    [
        np.array(
            [
                [[600, 399, 641], [607, 605, 796], [602, 641, 797], [602, 658, 814]],
                [[272, -1, 398], [208, 282, 539], [209, 285, 513], [208, 298, 519]],
                [[-19, 51, 307], [-191, 2, 403], [-171, 5, 325], [-172, 3, 318]],
            ]
        ),
        np.array([[399, -1, 51, 10.0], [605, 282, 2, -3], [641, 285, 5, -100], [658, 298, 3, -3]]),
    ],
)
def test_no_spurious_zeros(a):
    # scikit-fmm pull request 57
    d = levelset.distance(a)
    assert not (d == 0).any()
    _same(d, skfmm.distance(a), rtol=1e-2)


def test_narrow_band_1d():
    d = levelset.distance(np.array([-1, -1, -1, 1, 1, 1]), narrow=1.0)
    np.testing.assert_array_equal(d.data[2:-2], [-0.5, 0.5])
    np.testing.assert_array_equal(d.mask, [True, True, False, False, True, True])


def test_narrow_band_2d():
    X, Y, phi, dx = _disc()
    band = 5 * dx
    d2, s2 = _both("distance", phi, dx, narrow=band)
    assert type(d2) is np.ma.MaskedArray and (d2 < band).all()
    _same(d2, s2, rtol=1e-9, atol=1e-12)
    full = levelset.distance(phi, dx, narrow=1000 * dx)
    assert not np.ma.isMaskedArray(full)
    np.testing.assert_allclose(full, np.sqrt(X**2 + Y**2) - 0.5, atol=dx)
    speed = np.where(X > 0, 1.8, 1.0)
    t2 = levelset.travel_time(phi, speed, dx, narrow=band)
    assert type(t2) is np.ma.MaskedArray and (t2 < band).all()
    np.testing.assert_array_equal(t2.mask, skfmm.travel_time(phi, speed, dx, narrow=band).mask)
    mask = np.abs(X) < 0.25
    d3 = levelset.distance(np.ma.masked_array(phi, mask), dx, narrow=band)
    assert d3.mask[mask].all() and d3.mask.sum() > mask.sum()


# --- errors -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "call",
    [
        lambda: levelset.distance([[-1, 1], [1, 1]], dx=(1, 2, 3)),
        lambda: levelset.distance([0, 0, 1, 0, 0], [0, 0, 1, 0, 0]),
        lambda: levelset.distance([1, 0, 1, 1], 0),
        lambda: levelset.distance([-1, 1], order=0),
        lambda: levelset.distance([-1, 1], order=3),
        lambda: levelset.distance([1, 1]),
        lambda: levelset.distance(np.array(["a", "b"])),
        lambda: levelset.distance([-1, 1], narrow=-1),
        lambda: levelset.travel_time([-1, 1], [2]),
        lambda: levelset.travel_time([-1, 1], [2, 2], [2, 2, 2, 2]),
        lambda: levelset.distance(np.zeros((2, 2, 2, 2)) - 1),
    ],
)
def test_errors(call):
    with pytest.raises(InputError):
        call()


# --- symmetric inputs give symmetric answers --------------------------------------------------


def _images(a):
    """The flips along each axis and the transposes of the first two axes (and of the last two)."""
    out = [a[::-1], a[:, ::-1], a.swapaxes(0, 1)]
    if a.ndim == 3:
        out += [a[:, :, ::-1], a.swapaxes(1, 2), a.swapaxes(0, 2)]
    return out


def _assert_symmetric(make, inp):
    """``make`` of each image of ``inp`` (which must be one of its own images) is that image of
    ``make(inp)``: here, since ``inp`` is symmetric, ``make(inp)`` equals its images."""
    out = np.asarray(make(inp))
    for img, img_in in zip(_images(out), _images(inp)):
        np.testing.assert_array_equal(img_in, inp)  # the input is symmetric
        assert np.max(np.abs(np.where(np.isfinite(out), out - img, 0.0))) < 1e-6


def _square(n, lo, hi, ndim):
    a = np.zeros((n,) * ndim, dtype=bool)
    a[(slice(lo, hi),) * ndim] = True
    return a


def _ring(n, radius, count):
    c = (n - 1) / 2
    ang = 2 * np.pi * np.arange(count) / count
    a = np.zeros((n, n), dtype=bool)
    a[np.round(c + radius * np.cos(ang)).astype(int), np.round(c + radius * np.sin(ang)).astype(int)] = True
    return a


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize(
    "ndim, n, lo, hi", [(2, 41, 18, 23), (2, 40, 15, 25), (3, 25, 10, 15), (3, 24, 8, 16)]
)
def test_symmetric_obstacle_square_and_cube(order, ndim, n, lo, hi):
    _assert_symmetric(lambda a: fmm.distance(a, order=order), _square(n, lo, hi, ndim))


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("ndim, n", [(2, 40), (3, 26)])
def test_symmetric_2x2_source_block(order, ndim, n):
    src = _square(n, n // 2 - 1, n // 2 + 1, ndim)
    _assert_symmetric(lambda a: fmm.travel_time(np.ones(a.shape), a, order=order), src)
    _assert_symmetric(lambda a: fmm.distance(a, order=order), src)


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("count, radius", [(64, 100), (128, 60), (400, 100)])
def test_symmetric_ring_of_sources(order, count, radius):
    ring = _ring(301, radius, count)
    _assert_symmetric(lambda a: fmm.travel_time(np.ones(a.shape), a, order=order), ring)
    _assert_symmetric(lambda a: fmm.distance(a, order=order), ring)


@pytest.mark.parametrize("order", [1, 2])
def test_symmetric_ring_in_a_symmetric_speed(order):
    ring = _ring(121, 40, 32)
    i, j = np.indices(ring.shape) - 60
    speed = 1.0 + 0.5 * np.cos(np.hypot(i, j) / 9.0)
    T = fmm.travel_time(speed, ring, order=order)
    for img in _images(T):
        assert np.max(np.abs(np.where(np.isfinite(T), T - img, 0.0))) < 1e-6


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("ndim, n", [(2, 40), (3, 24)])
def test_symmetric_level_sets(order, ndim, n):
    g = np.arange(n) - (n - 1) / 2
    grids = np.meshgrid(*([g] * ndim), indexing="ij")
    square = np.max(np.abs(np.stack(grids)), axis=0) - n / 5  # a square / cube contour
    ball = np.sqrt(sum(x**2 for x in grids)) - n / 4
    for phi in (square, ball, -ball):
        _assert_symmetric(lambda a: levelset.distance(a, order=order), phi)
        _assert_symmetric(lambda a: levelset.travel_time(a, np.full(a.shape, 2.0), order=order), phi)
