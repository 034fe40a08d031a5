"""Lanes along the contours (fm2plan.coverage.patterns.contours): a fixed-wing's lanes turned
where it cannot follow the ground across the paper's transects.

The straight lanes are checked against the zone's cells (every cell within half a spacing of a
lane, the lanes at the heading asked and a spacing apart, their ends on the zone's edge), the
predicted heights against a brute-force upper envelope of slope cones written here, and the
choice on a trench: across it the medial axis's transects cannot keep the height, along it they
can.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fm2plan.core.model import Grid, Zone, Zones
from fm2plan.core.terrain import Terrain
from fm2plan.coverage.patterns.contours import contour_angles, predicted_agl, straight_transects

CELL = 30.0


def _grid(nx=60, ny=60) -> Grid:
    return Grid(x0=0.0, y0=0.0, cell=CELL, nx=nx, ny=ny, crs="EPSG:32633")


def _zones(mask: np.ndarray, axis: np.ndarray) -> Zones:
    labels = mask.astype(np.int32)
    area = float(mask.sum()) * CELL * CELL
    z = Zone(label=1, area_m2=area, poa=0.5, axis=axis, outline=np.zeros((0, 2)))
    return Zones(grid=_grid(*mask.shape), labels=labels, level=1e-7, zones=[z])


def _cells_near(mask: np.ndarray, tr: np.ndarray, reach: float) -> np.ndarray:
    """Brute force: for every zone cell, the distance to the nearest lane segment."""
    ii, jj = np.nonzero(mask)
    p = np.column_stack([ii * CELL, jj * CELL])
    best = np.full(len(p), np.inf)
    for a, b in tr:
        d = b - a
        t = np.clip(((p - a) @ d) / max(float(d @ d), 1e-12), 0.0, 1.0)
        best = np.minimum(best, np.hypot(*(p - (a + t[:, None] * d)).T))
    return best <= reach


@pytest.mark.parametrize("angle", [0.0, 30.0, 90.0, 135.0])
def test_straight_lanes_tile_a_disc_at_the_heading_asked(angle):
    ii, jj = np.mgrid[0:60, 0:60]
    mask = np.hypot(ii - 30.0, jj - 29.0) <= 18.0
    spacing = 150.0
    tr = straight_transects(mask, _grid(), spacing, angle)
    # run on by a turnaround past the zone's edge (as the pipeline's lanes), every cell is swept
    ran = straight_transects(mask, _grid(), spacing, angle, turnaround=150.0, labels=mask.astype(np.int32))
    u = np.array([math.cos(math.radians(angle)), math.sin(math.radians(angle))])
    d = tr[:, 1] - tr[:, 0]
    d /= np.hypot(d[:, 0], d[:, 1])[:, None]
    np.testing.assert_allclose(np.abs(d @ u), 1.0, atol=1e-9)  # along the heading
    off = tr[:, 0] @ np.array([-u[1], u[0]])
    np.testing.assert_allclose(np.diff(np.sort(off)), spacing, atol=1e-6)  # a spacing apart
    # every cell of the disc within half a spacing (and half a cell) of a lane run on
    assert _cells_near(mask, ran, 0.5 * spacing + 0.5 * CELL).all()
    ext = np.hypot(*(ran[:, 1] - ran[:, 0]).T) - np.hypot(*(tr[:, 1] - tr[:, 0]).T)
    np.testing.assert_allclose(ext, 300.0, atol=1e-6)  # by the turnaround at both ends
    # the ends on the disc's edge: its cells reach 18 cells from the centre, the bilinear
    # indicator's 0.5 line runs 0.5 to 1.5 cells beyond their centres along the pixelated rim
    r_end = np.hypot(tr[..., 0] / CELL - 30.0, tr[..., 1] / CELL - 29.0)
    assert np.all((r_end >= 17.0) & (r_end <= 19.5)), r_end


def test_a_line_leaving_and_entering_a_zone_again_gives_a_lane_per_stretch():
    mask = np.zeros((60, 60), bool)
    mask[10:50, 10:20] = True  # a U: two arms joined at the bottom
    mask[10:50, 40:50] = True
    mask[10:20, 10:50] = True
    tr = straight_transects(mask, _grid(), 150.0, 90.0)  # lanes along +y, across the arms' gap
    assert _cells_near(mask, tr, 75.0 + 0.5 * CELL).all()  # straight edges: swept without a turnaround
    # no lane crosses the gap between the arms (cells i 20..49, j 20..39 are outside)
    mid = 0.5 * (tr[:, 0] + tr[:, 1])
    gap = (mid[:, 0] > 20.5 * CELL) & (mid[:, 1] > 20.5 * CELL) & (mid[:, 1] < 39.5 * CELL)
    assert not gap.any()
    lines = np.round(tr[:, 0, 0], 6)
    assert any(np.sum(lines == x) == 2 for x in np.unique(lines))  # one line, two lanes


def test_predicted_heights_are_the_upper_envelope_of_slope_cones():
    rng = np.random.default_rng(4)
    h = 200.0 * rng.random((40, 40))
    t = Terrain(grid=_grid(40, 40), height=h)
    tr = np.array([[[60.0, 100.0], [1100.0, 900.0]], [[200.0, 1000.0], [1000.0, 150.0]]])
    up, down, H = 0.2, 0.3, 60.0
    got = predicted_agl(tr, t, H, up=up, down=down)
    want = []
    for a, b in tr:
        L = float(np.hypot(*(b - a)))
        k = int(math.ceil(L / (0.5 * CELL))) + 1
        f = np.linspace(0.0, 1.0, k)
        xy = a + f[:, None] * (b - a)
        g = t.height_at(xy[:, 0], xy[:, 1])
        s = f * L
        z = np.array(
            [
                max(
                    g[j] + H - (down * (s[i] - s[j]) if s[j] <= s[i] else up * (s[j] - s[i]))
                    for j in range(k)
                )
                for i in range(k)
            ]
        )
        want.append(z - g)
    np.testing.assert_allclose(got, np.concatenate(want), atol=1e-6)
    assert got.min() >= H - 1e-9


def _trench(angle_deg: float):
    """A plateau at 1000 m cut by a trench 200 m deep and 450 m wide along heading
    ``angle_deg`` (a fixed-wing descending 5 m/s at 16 m/s needs 640 m to reach its floor), and a
    square zone 750 m wide across it, mostly over the trench, whose medial axis runs along the
    trench (its transects across it)."""
    ii, jj = np.mgrid[0:60, 0:60].astype(float)
    a = math.radians(angle_deg)
    across = -(ii - 30.0) * math.sin(a) + (jj - 30.0) * math.cos(a)
    h = np.where(np.abs(across) * CELL <= 225.0, 800.0, 1000.0)
    mask = (np.abs(ii - 30.0) <= 12) & (np.abs(jj - 30.0) <= 12)
    u = np.array([math.cos(a), math.sin(a)])
    axis = np.array([30.0 * CELL - 360.0 * u, 30.0 * CELL + 360.0 * u])  # along the trench
    return Terrain(grid=_grid(), height=h), _zones(mask, axis)


@pytest.mark.parametrize("angle", [0.0, 45.0, 90.0])
def test_lanes_across_a_trench_a_fixed_wing_cannot_dive_into_turn_along_it(angle):
    t, zones = _trench(angle)
    got = contour_angles(zones, t, spacing=150.0, height_agl_m=60.0, up=5.0 / 16.0, down=5.0 / 16.0)
    assert set(got) == {1}
    assert min(abs(got[1] - angle), 180.0 - abs(got[1] - angle)) < 1e-9
    # a vehicle steep enough to follow the walls keeps the paper's transects
    assert contour_angles(zones, t, spacing=150.0, height_agl_m=60.0, up=10.0, down=10.0) == {}
