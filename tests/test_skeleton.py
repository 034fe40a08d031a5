"""Stage skeleton: HDR zones and medial axes against analytic ellipses and arcs."""

from __future__ import annotations

import numpy as np
import pytest

from fm2plan.core.model import Grid
from fm2plan.coverage.fit import from_gaussians, mixture_grid
from fm2plan.coverage.zones import skeleton
from fm2plan.errors import InputError
from tests.checkers import polyline_length

CELL = 20.0
GRID = Grid("EPSG:32619", 0.0, 0.0, CELL, 200, 200)


def _unit(deg):
    return np.array([np.cos(np.radians(deg)), np.sin(np.radians(deg))])


def _axis_angle(axis):
    """Undirected angle (deg, in [0, 180)) of the principal direction of the axis points."""
    c = axis - axis.mean(axis=0)
    w, v = np.linalg.eigh(c.T @ c)
    d = v[:, 1]
    return np.degrees(np.arctan2(d[1], d[0])) % 180.0


def _angle_diff(a, b):
    d = abs(a - b) % 180.0
    return min(d, 180.0 - d)


def _nearest_label(labels, grid, pts):
    i = np.clip(np.rint((pts[:, 0] - grid.x0) / grid.cell).astype(int), 0, grid.nx - 1)
    j = np.clip(np.rint((pts[:, 1] - grid.y0) / grid.cell).astype(int), 0, grid.ny - 1)
    return labels[i, j]


@pytest.mark.parametrize("angle", [0.0, 30.0, 117.0])
def test_ellipse_axis_is_major_axis(angle):
    s1, s2, mass = 500.0, 150.0, 0.9
    centre = np.array([2000.0, 2000.0])
    m = from_gaussians([centre], [[s1, s2]], [angle], [1.0])
    zs = skeleton(m, GRID, mass=mass)
    assert len(zs.zones) == 1
    z = zs.zones[0]
    # analytic HDR of a 2D Gaussian: mass inside q = 1 - exp(-q/2) -> level = (1-mass)/(2π s1 s2)
    q = -2.0 * np.log(1.0 - mass)
    level = (1.0 - mass) / (2 * np.pi * s1 * s2)
    assert abs(zs.level / level - 1) < 0.02
    a, b = s1 * np.sqrt(q), s2 * np.sqrt(q)
    assert abs(z.area_m2 / (np.pi * a * b) - 1) < 0.02
    assert abs(z.poa - mass) < 0.005
    # axis: the major diameter of the level-set ellipse (ends extended to the zone edge, whose
    # raster boundary lies within half a cell of the ellipse) -> expected length 2a.
    assert _angle_diff(_axis_angle(z.axis), angle) < 2.0
    chord = z.axis[-1] - z.axis[0]
    assert _angle_diff(np.degrees(np.arctan2(chord[1], chord[0])) % 180, angle) < 2.0
    assert abs(polyline_length(z.axis) / (2 * a) - 1) < 0.05
    assert abs(np.linalg.norm(chord) / (2 * a) - 1) < 0.05
    # it runs along the major axis line: small perpendicular offset from it
    n = _unit(angle + 90)
    assert np.abs((z.axis - centre) @ n).max() < 1.5 * CELL
    # its ends are the two tips
    ends = np.sort((z.axis[[0, -1]] - centre) @ _unit(angle))
    assert np.allclose(ends, [-a, a], atol=CELL)


def test_density_level_and_mass_level_agree():
    m = from_gaussians([[2000, 2000]], [[400, 200]], [45], [1])
    by_mass = skeleton(m, GRID, mass=0.8)
    by_density = skeleton(m, GRID, density=by_mass.level)
    assert np.array_equal(by_mass.labels, by_density.labels)


def test_hdr_level_holds_the_mass():
    m = from_gaussians([[1200, 1500], [2800, 2600]], [[300, 150], [250, 250]], [20, 0], [0.6, 0.4])
    zs = skeleton(m, GRID, mass=0.7)
    p = mixture_grid(m, GRID)
    p = p / p.sum()
    X, Y = GRID.mesh()
    f = m.density(X, Y)
    assert p[f >= zs.level].sum() >= 0.7 - 1e-12
    assert p[f > zs.level].sum() < 0.7
    assert abs(sum(z.poa for z in zs.zones) - p[zs.labels > 0].sum()) < 1e-9
    # zones are sorted by POA, labels 1..n
    poas = [z.poa for z in zs.zones]
    assert poas == sorted(poas, reverse=True)
    assert [z.label for z in zs.zones] == list(range(1, len(zs.zones) + 1))
    assert set(np.unique(zs.labels)) == set(range(len(zs.zones) + 1))


def test_disjoint_zones_one_axis_each():
    means = [[800, 900], [3000, 1000], [1900, 3000]]
    angles = [10.0, 60.0, 135.0]
    m = from_gaussians(means, [[300, 100], [250, 110], [280, 90]], angles, [1, 1, 1])
    zs = skeleton(m, GRID, mass=0.8)
    assert len(zs.zones) == 3
    for z in zs.zones:
        zmask = zs.labels == z.label
        cx, cy = GRID.ij_to_xy(*np.nonzero(zmask))
        k = int(np.argmin(np.linalg.norm(np.array(means) - [cx.mean(), cy.mean()], axis=1)))
        assert _angle_diff(_axis_angle(z.axis), angles[k]) < 2.0
        # the axis lies in its own zone (ends on the edge: allow the last vertex either side)
        lab = _nearest_label(zs.labels, GRID, z.axis[1:-1])
        assert np.all(lab == z.label)
        assert abs(z.area_m2 - zmask.sum() * CELL**2) < 1e-6
    assert abs(sum(z.poa for z in zs.zones) - 0.8) < 0.01


def test_outline_is_closed_ccw_ring_of_the_zone():
    m = from_gaussians([[2000, 2000]], [[400, 200]], [30], [1])
    zs = skeleton(m, GRID, mass=0.85)
    ring = zs.zones[0].outline
    assert np.array_equal(ring[0], ring[-1])
    x, y = ring[:, 0], ring[:, 1]
    area = 0.5 * np.sum(x[:-1] * y[1:] - x[1:] * y[:-1])
    assert area > 0
    # the ring runs half-way between inside and outside cell centres: its area is the cell
    # count's up to the cut corners (a fraction of a cell per boundary cell)
    assert abs(area / zs.zones[0].area_m2 - 1) < 0.03
    # every vertex is within a cell of a zone cell centre and of an outside cell centre
    lab = _nearest_label(zs.labels, GRID, ring)
    assert np.mean(lab == 1) > 0.2 and np.mean(lab == 0) > 0.2


def _arc_mixture(R=1200.0, centre=(2000.0, 2600.0), a0=200.0, a1=340.0, k=8, radial=80.0):
    th = np.radians(np.linspace(a0, a1, k))
    c = np.asarray(centre)
    means = c + R * np.column_stack([np.cos(th), np.sin(th)])
    return from_gaussians(means, [[180.0, radial]], np.degrees(th) + 90, np.ones(k)), c, R


def test_arc_zone_gives_curved_axis_along_the_arc():
    m, c, R = _arc_mixture()
    zs = skeleton(m, GRID, mass=0.85)
    assert len(zs.zones) == 1
    axis = zs.zones[0].axis
    r = np.linalg.norm(axis - c, axis=1)
    # along the arc: the axis stays within 2 cells of the circle through the means
    # (the density ridge of the mixture lies slightly inside R: the components overlap)
    assert np.abs(r - R).max() < 2 * CELL
    # and sweeps (almost) all of it: angular extent vs the means' 200..340 degrees
    ang = np.degrees(np.unwrap(np.arctan2(axis[:, 1] - c[1], axis[:, 0] - c[0])))
    assert np.ptp(ang) > 0.95 * 140.0
    # curved: its sagitta is that of the arc it follows
    chord = axis[-1] - axis[0]
    nrm = np.array([-chord[1], chord[0]]) / np.linalg.norm(chord)
    sag = np.abs((axis - axis[0]) @ nrm).max()
    half = np.radians(np.ptp(ang) / 2)
    assert abs(sag / (R * (1 - np.cos(half))) - 1) < 0.1


def test_specks_are_dropped():
    # a narrow spike whose level set is a cell or two, next to a big zone
    m = from_gaussians([[1500, 1500], [3500, 3500]], [[300, 200], [6.0, 6.0]], [0, 0], [0.999, 0.001])
    X, Y = GRID.mesh()
    zs = skeleton(m, GRID, density=3e-7)
    f = m.density(X, Y)
    assert (f[170:180, 170:180] >= 3e-7).sum() in (1, 2, 3)  # the spike is above the level...
    assert len(zs.zones) == 1  # ...but no zone
    assert zs.labels[170:180, 170:180].max() == 0


def test_errors():
    m = from_gaussians([[2000, 2000]], [[300, 200]], [0], [1])
    with pytest.raises(InputError):
        skeleton(m, GRID, density=1.0)  # above the peak density
    with pytest.raises(InputError):
        skeleton(m, GRID, mass=0.5, density=1e-7)
    with pytest.raises(InputError):
        skeleton(m, GRID)
    with pytest.raises(InputError):
        skeleton(m, GRID, mass=1.5)


def test_ring_zone_gets_a_closed_axis_around_the_hole():
    m, c, R = _arc_mixture(R=1000.0, centre=(2000.0, 2000.0), a0=0.0, a1=337.5, k=16, radial=90.0)
    zs = skeleton(m, GRID, mass=0.85)
    assert len(zs.zones) == 1
    axis = zs.zones[0].axis
    assert np.allclose(axis[0], axis[-1])
    r = np.linalg.norm(axis - c, axis=1)
    assert np.abs(r - R).max() < 2 * CELL
    ang = np.degrees(np.unwrap(np.arctan2(axis[:, 1] - c[1], axis[:, 0] - c[0])))
    assert abs(abs(ang[-1] - ang[0]) - 360.0) < 1.0  # once around


def test_forbidden_cells_clip_the_zones_and_their_poa_is_reported():
    from fm2plan.coverage.fit import from_gaussians

    g = Grid("EPSG:32619", 0.0, 0.0, 20.0, 120, 80)
    mix = from_gaussians(
        np.array([[1200.0, 800.0]]), np.array([[400.0, 150.0]]), np.array([0.0]), np.array([1.0])
    )
    free = skeleton(mix, g, mass=0.8)
    X, Y = g.mesh()
    band = np.abs(X - 1200.0) < 100.0  # a no-fly strip across the middle
    cut = skeleton(mix, g, mass=0.8, forbidden=band)
    assert cut.level == free.level  # the level is the whole grid's
    assert not (cut.labels[band] > 0).any()
    assert len(cut.zones) == 2  # the strip splits the ellipse
    # POA: searchable + excluded = the uncut zones' POA (brute force on the density)
    m = mix.density(X, Y)
    m = m / m.sum()
    inside = free.labels > 0
    assert cut.excluded_poa == pytest.approx(m[inside & band].sum(), rel=1e-9)
    assert sum(z.poa for z in cut.zones) + cut.excluded_poa == pytest.approx(
        sum(z.poa for z in free.zones), rel=1e-9
    )
    with pytest.raises(InputError, match="no-fly zones cover every search zone"):
        skeleton(mix, g, mass=0.8, forbidden=np.ones(g.shape, bool))
