"""Stage zigzag: coverage, no crossing transects, length, and the optimal zone order."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from fm2plan.core.model import TRANSECT, TRANSIT, Grid, Zone, Zones
from fm2plan.coverage.fit import from_gaussians, mixture_grid
from fm2plan.coverage.patterns.zigzag import _order_exact, _order_heuristic, zigzag
from fm2plan.coverage.zones import skeleton
from fm2plan.errors import InputError
from tests.checkers import polyline_length, swath_coverage, transect_segments, transects_cross

CELL = 20.0
GRID = Grid("EPSG:32619", 0.0, 0.0, CELL, 200, 200)


def _arc(R=1200.0, centre=(2000.0, 2600.0), a0=200.0, a1=340.0, k=8, radial=80.0):
    th = np.radians(np.linspace(a0, a1, k))
    means = np.asarray(centre) + R * np.column_stack([np.cos(th), np.sin(th)])
    return from_gaussians(means, [[180.0, radial]], np.degrees(th) + 90, np.ones(k))


CASES = {
    "ellipse": (from_gaussians([[2000, 2000]], [[500, 150]], [30], [1]), 0.9, 100.0),
    "three": (
        from_gaussians(
            [[800, 900], [3000, 1000], [1900, 3000]],
            [[300, 100], [250, 110], [280, 90]],
            [10, 60, 135],
            [1, 1, 1],
        ),
        0.8,
        80.0,
    ),
    "arc": (_arc(), 0.85, 80.0),  # half-width / radius ≈ 0.1
    "wide_arc": (_arc(radial=140.0), 0.85, 80.0),  # ≈ 0.17: lanes fan out on the convex side
    "ring": (
        _arc(R=1000.0, centre=(2000.0, 2000.0), a0=0.0, a1=337.5, k=16, radial=90.0),
        0.85,
        80.0,
    ),  # closed axis around a hole
}


def _seg_kinds(path):
    seg = np.linalg.norm(np.diff(path.xy, axis=0), axis=1)
    return seg, path.kind[:-1], path.zone[:-1]


@pytest.mark.parametrize("name", list(CASES))
def test_swath_covers_each_zone_no_crossings_length(name):
    m, mass, sp = CASES[name]
    zs = skeleton(m, GRID, mass=mass)
    path = zigzag(zs, lane_spacing_m=sp)
    prob = mixture_grid(m, GRID)
    for z in zs.zones:
        area_frac, poa_frac = swath_coverage(path.xy, sp, GRID, zs.labels, prob, zone=z.label)
        assert area_frac >= 0.98, (z.label, area_frac)
        assert poa_frac >= 0.98, (z.label, poa_frac)
    assert transects_cross(path) == []
    # length: transects ≈ area / spacing (lanes spaced `spacing` apart), plus every transit
    seg, kind, _ = _seg_kinds(path)
    transits = seg[kind == TRANSIT].sum()
    area = sum(z.area_m2 for z in zs.zones)
    assert abs(polyline_length(path.xy) / (area / sp + transits) - 1) < 0.10
    assert abs(seg[kind == TRANSECT].sum() / (area / sp) - 1) < 0.10


def test_tags_and_transects_inside_their_zone():
    m, mass, sp = CASES["three"]
    zs = skeleton(m, GRID, mass=mass)
    path = zigzag(zs, lane_spacing_m=sp)
    assert path.xy.shape == (len(path.kind), 2) and path.zone.shape == path.kind.shape
    assert path.kind.dtype == np.int8 and path.zone.dtype == np.int32
    assert path.lane_spacing_m == sp
    _, kind, zone = _seg_kinds(path)
    assert set(np.unique(kind)) <= {TRANSECT, TRANSIT}
    assert np.all(kind[zone == 0] == TRANSIT)  # label 0 only between zones
    assert np.sum(zone == 0) == len(zs.zones) - 1  # one hop between consecutive zones
    # each zone is flown in one go
    runs = [k for k, _ in itertools.groupby(zone[zone > 0])]
    assert sorted(runs) == [z.label for z in zs.zones]
    for a, b, lab in transect_segments(path):
        t = np.linspace(0.02, 0.98, 25)[:, None]
        pts = a + t * (b - a)
        i = np.rint((pts[:, 0] - GRID.x0) / CELL).astype(int)
        j = np.rint((pts[:, 1] - GRID.y0) / CELL).astype(int)
        # every point is next to a cell of its zone (the sub-cell edge cuts raster corners) ...
        near = np.zeros(len(i), bool)
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                near |= zs.labels[i + di, j + dj] == lab
        assert near.all()
        # ... and long transects run inside it
        if np.linalg.norm(b - a) > 4 * CELL:
            assert np.mean(zs.labels[i, j] == lab) > 0.9


def test_straight_axis_lanes_are_parallel_at_spacing_and_end_on_the_edge():
    m, mass, sp = CASES["ellipse"]
    zs = skeleton(m, GRID, mass=mass)
    path = zigzag(zs, lane_spacing_m=sp)
    segs = transect_segments(path)
    u = np.radians(30.0)
    along = np.array([np.cos(u), np.sin(u)])  # the ellipse's major axis
    mids = np.array([(a + b) / 2 for a, b, _ in segs])
    dirs = np.array([(b - a) / np.linalg.norm(b - a) for a, b, _ in segs])
    assert np.all(np.abs(dirs @ along) < np.sin(np.radians(3.0)))  # perpendicular to it
    pos = np.sort((mids - [2000.0, 2000.0]) @ along)
    assert np.allclose(np.diff(pos), sp, rtol=0.03)
    # the first and last lanes are within half a spacing (+ a cell) of the zone tips
    a = 500.0 * np.sqrt(-2 * np.log(0.1))
    assert -a < pos[0] < -a + sp / 2 + CELL and a - sp / 2 - CELL < pos[-1] < a
    # transect ends sit on the zone edge: one cell back is inside, one cell on is outside
    lab = zs.labels
    ok_in = ok_out = 0
    for a_, b_, _ in segs:
        for p, q in ((a_, b_), (b_, a_)):
            d = (p - q) / np.linalg.norm(p - q)
            for s, want in ((-1.0, True), (1.0, False)):
                x = p + s * CELL * d
                i, j = np.rint((x - [GRID.x0, GRID.y0]) / CELL).astype(int)
                inside = 0 <= i < GRID.nx and 0 <= j < GRID.ny and lab[i, j] == 1
                if inside == want:
                    ok_in += want
                    ok_out += not want
    assert ok_in >= 0.95 * 2 * len(segs) and ok_out >= 0.95 * 2 * len(segs)


def test_tight_bend_transects_are_trimmed_not_crossing():
    # a horseshoe so thick that normals from its axis meet inside it
    m = _arc(R=450.0, centre=(2000.0, 2000.0), a0=0.0, a1=200.0, k=9, radial=160.0)
    zs = skeleton(m, GRID, mass=0.85)
    assert len(zs.zones) == 1
    path = zigzag(zs, lane_spacing_m=80.0)
    assert transects_cross(path) == []
    # the fan-out on the outside of the bend is filled by extra lanes
    area_frac, poa_frac = swath_coverage(path.xy, 80.0, GRID, zs.labels, mixture_grid(m, GRID))
    assert area_frac >= 0.98 and poa_frac >= 0.98


# ------------------------------------------------------------------------- order, brute force


def _zone_transects_from_path(path, label):
    """Transect end pairs of one zone in flight order, from the path itself, each given on the
    same side first (the flight alternates direction: undo it on every second transect)."""
    trs = [(a, b) for a, b, lab in transect_segments(path) if lab == label]
    return [(a, b) if m % 2 == 0 else (b, a) for m, (a, b) in enumerate(trs)]


def _ways(trs):
    """Independent: the four boustrophedon flights of ordered transects -> (entry, exit, length)."""
    out = []
    for seq in (trs, trs[::-1]):
        for side in (0, 1):
            pts = []
            for m, (a, b) in enumerate(seq):
                pts += [a, b] if (m + side) % 2 == 0 else [b, a]
            out.append((pts[0], pts[-1], polyline_length(np.array(pts))))
    return out


def _brute_force(ways, first_entry=None):
    k = len(ways)
    best = np.inf
    for perm in itertools.permutations(range(k)):
        for choice in itertools.product(range(4), repeat=k):
            if first_entry is not None and not np.allclose(ways[perm[0]][choice[0]][0], first_entry):
                continue
            cost = 0.0
            prev = None
            for z, v in zip(perm, choice):
                en, ex, ln = ways[z][v]
                if prev is not None:
                    cost += np.linalg.norm(en - prev)
                cost += ln
                prev = ex
            best = min(best, cost)
    return best


def _small_zones(seed, k=4):
    rng = np.random.default_rng(seed)
    means = []
    while len(means) < k:
        p = rng.uniform(600, 3400, 2)
        if all(np.linalg.norm(p - q) > 900 for q in means):
            means.append(p)
    sig = np.column_stack([rng.uniform(150, 260, k), rng.uniform(70, 120, k)])
    return from_gaussians(means, sig, rng.uniform(0, 180, k), np.ones(k))


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("with_start", [False, True])
def test_zone_order_is_brute_force_optimum(seed, with_start):
    m = _small_zones(seed)
    zs = skeleton(m, GRID, mass=0.8)
    assert len(zs.zones) == 4
    start = np.array([100.0, 3900.0]) if with_start else None
    path = zigzag(zs, lane_spacing_m=120.0, start_xy=start)
    ways = [_ways(_zone_transects_from_path(path, z.label)) for z in zs.zones]
    first = None
    if with_start:
        entries = np.array([w[0] for zw in ways for w in zw])
        first = entries[np.argmin(np.linalg.norm(entries - start, axis=1))]
        assert np.allclose(path.xy[0], first)
    best = _brute_force(ways, first)
    assert abs(polyline_length(path.xy) - best) < 1e-6 * best


def test_exact_and_heuristic_orders_on_random_costs():
    rng = np.random.default_rng(5)
    k, V = 5, 4
    entry = rng.uniform(0, 100, (k, V, 2))
    exit_ = rng.uniform(0, 100, (k, V, 2))
    inner = rng.uniform(10, 50, (k, V))
    hop = np.linalg.norm(exit_[:, :, None, None] - entry[None, None], axis=-1)

    def cost(seq):
        c = sum(inner[z, v] for z, v in seq)
        return c + sum(hop[a, va, b, vb] for (a, va), (b, vb) in zip(seq[:-1], seq[1:]))

    best = min(
        cost(list(zip(p, ch)))
        for p in itertools.permutations(range(k))
        for ch in itertools.product(range(V), repeat=k)
    )
    exact = _order_exact(inner, hop, None)
    assert sorted(z for z, _ in exact) == list(range(k))
    assert abs(cost(exact) - best) < 1e-9
    heur = _order_heuristic(inner, hop, None)
    assert sorted(z for z, _ in heur) == list(range(k))
    assert cost(heur) >= best - 1e-9 and cost(heur) < 1.5 * best
    fixed = _order_exact(inner, hop, (3, 2))
    assert fixed[0] == (3, 2)
    best_fixed = min(
        cost([(3, 2)] + list(zip(p, ch)))
        for p in itertools.permutations([0, 1, 2, 4])
        for ch in itertools.product(range(V), repeat=k - 1)
    )
    assert abs(cost(fixed) - best_fixed) < 1e-9


def test_many_zones_use_the_heuristic_and_visit_all():
    rng = np.random.default_rng(11)
    means = np.array([[x, y] for x in (500, 1500, 2500, 3500) for y in (700, 2000, 3300)], float)
    means += rng.uniform(-100, 100, means.shape)
    m = from_gaussians(means, [[150, 70]], rng.uniform(0, 180, len(means)), np.ones(len(means)))
    zs = skeleton(m, GRID, mass=0.8)
    assert len(zs.zones) == 12
    path = zigzag(zs, lane_spacing_m=80.0)
    prob = mixture_grid(m, GRID)
    _, kind, zone = _seg_kinds(path)
    assert sorted(k for k, _ in itertools.groupby(zone[zone > 0])) == list(range(1, 13))
    for z in zs.zones:
        assert swath_coverage(path.xy, 80.0, GRID, zs.labels, prob, zone=z.label)[0] >= 0.98
    # inter-zone transits of a sensible tour on a 4x3 lattice with ~1000-1300 m pitch
    hops = np.linalg.norm(np.diff(path.xy, axis=0), axis=1)[zone == 0]
    assert hops.sum() < 11 * 1400.0


def test_bad_arguments():
    m, mass, _ = CASES["ellipse"]
    zs = skeleton(m, GRID, mass=mass)
    with pytest.raises(InputError):
        zigzag(zs, lane_spacing_m=0.0)
    with pytest.raises(InputError):
        zigzag(zs, lane_spacing_m=100.0, start_xy=[1.0, np.nan])


def test_sharp_corner_transects_trimmed_so_none_cross():
    # a hand-built L-shaped zone with a sharp-cornered axis: normals of the two legs meet
    # inside the zone, so untrimmed transects near the corner would cross
    labels = np.zeros(GRID.shape, np.int32)
    labels[40:150, 40:70] = 1  # horizontal leg, 600 m thick
    labels[120:150, 40:160] = 1  # vertical leg
    cx, cy = GRID.ij_to_xy(np.array([40, 135, 135]), np.array([55, 55, 160]))
    axis = np.column_stack([cx, cy])
    axis[0, 0] -= 0.5 * CELL
    axis[-1, 1] += 0.5 * CELL
    zone = Zone(
        label=1, area_m2=float((labels == 1).sum()) * CELL**2, poa=1.0, axis=axis, outline=np.zeros((0, 2))
    )
    zs = Zones(grid=GRID, labels=labels, level=1.0, zones=[zone])
    path = zigzag(zs, lane_spacing_m=80.0)
    assert transects_cross(path) == []
    trimmed = 0
    for a, b, _ in transect_segments(path):
        for p, q in ((a, b), (b, a)):
            x = p + 1.5 * CELL * (p - q) / np.linalg.norm(p - q)
            i, j = np.rint((x - [GRID.x0, GRID.y0]) / CELL).astype(int)
            trimmed += bool(labels[i, j] == 1)
    assert trimmed >= 2  # some transects were cut short of the zone edge
    prob = labels.astype(float)
    area_frac, _ = swath_coverage(path.xy, 80.0, GRID, labels, prob)
    assert area_frac >= 0.95


def test_chain_from_a_raster_on_a_utm_grid():
    from fm2plan.coverage.fit import fit_raster

    g = Grid("EPSG:32619", 310000.0, 4890000.0, 20.0, 200, 200)
    truth = from_gaussians(
        [[311000, 4891000], [312800, 4892900], [313100, 4891200]],
        [[300, 120], [250, 200], [200, 100]],
        [30, -20, 80],
        [0.5, 0.3, 0.2],
    )
    raster = mixture_grid(truth, g)
    mix = fit_raster(raster, g, components=3, n_samples=6000, seed=0)
    zs = skeleton(mix, g, mass=0.8)
    assert len(zs.zones) == 3
    # the zones of the fitted mixture hold the requested mass of the *input* raster
    assert abs(raster[zs.labels > 0].sum() / raster.sum() - 0.8) < 0.02
    path = zigzag(zs, lane_spacing_m=90.0, start_xy=(310000.0, 4890000.0))
    for z in zs.zones:
        area_frac, poa_frac = swath_coverage(path.xy, 90.0, g, zs.labels, raster, zone=z.label)
        assert area_frac >= 0.98 and poa_frac >= 0.98
    assert transects_cross(path) == []
    assert np.all(g.contains(path.xy[:, 0], path.xy[:, 1]))


def test_links_are_routed_around_forbidden_cells():
    """Two zones with a no-fly block between them: the link between the zones goes around it,
    no sample of the path in a forbidden cell, its length within the 8-connected grid Dijkstra's
    octile band, and the transects are those of the run without the block."""
    from fm2plan.core.model import TRANSECT, TRANSIT
    from fm2plan.coverage.patterns.zigzag import zigzag
    from tests.naive import dijkstra_grid

    g = Grid("EPSG:32619", 0.0, 0.0, 20.0, 150, 80)
    mix = from_gaussians(
        np.array([[500.0, 800.0], [2500.0, 800.0]]),
        np.array([[250.0, 120.0], [250.0, 120.0]]),
        np.array([90.0, 90.0]),
        np.array([0.5, 0.5]),
    )
    X, Y = g.mesh()
    block = (np.abs(X - 1500.0) < 200.0) & (Y > 200.0)
    zones = skeleton(mix, g, mass=0.7)
    free_path = zigzag(zones, lane_spacing_m=100.0)
    path = zigzag(zones, lane_spacing_m=100.0, forbidden=block)
    # transects unchanged
    tr = lambda p: p.xy[:-1][p.kind[:-1] == TRANSECT]  # noqa: E731
    np.testing.assert_allclose(tr(path), tr(free_path))
    # never in a forbidden cell
    xy = path.xy
    for a, b in zip(xy[:-1], xy[1:]):
        q = a + np.linspace(0, 1, 50)[:, None] * (b - a)
        i = np.clip(np.floor(q[:, 0] / g.cell + 0.5).astype(int), 0, g.nx - 1)
        j = np.clip(np.floor(q[:, 1] / g.cell + 0.5).astype(int), 0, g.ny - 1)
        assert not block[i, j].any()
    # the link between the zones against grid Dijkstra around the block
    k = np.nonzero((path.kind[:-1] == TRANSIT) & (path.zone[:-1] == 0))[0]
    a, b = path.xy[k[0]], path.xy[k[-1] + 1]
    link = float(np.linalg.norm(np.diff(path.xy[k[0] : k[-1] + 2], axis=0), axis=1).sum())
    src = tuple(np.round(a / g.cell).astype(int))
    dst = tuple(np.round(b / g.cell).astype(int))
    D = dijkstra_grid(np.where(block, 0.0, 1.0), [src], spacing=g.cell, connectivity=8)
    ref = float(D[dst])
    # octile distances overestimate the Euclidean shortest path by at most 8 %; FM² keeps two
    # cells of clearance from the block, which costs a little more
    assert 0.9 * ref <= link <= 1.15 * ref, (link, ref)
    assert link > np.linalg.norm(b - a) + 50.0  # it did go around
