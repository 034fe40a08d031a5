"""Stage ``zigzag``: zones with medial axes → one lawnmower path on the ground.

Paper §3.1 steps 4–6: points at equal arc-length steps along each medial axis, transects
perpendicular to the axis through them ending where the zone ends (then extended beyond it by
the turnaround, so that the turns are flown outside the zone), transect ends joined
alternately into a zigzag, and the zones visited in the order (and with the entry end and
direction) that minimises the total length.

All geometry is metric, on the planning grid of the zones (``[ix, iy]``, axis 0 east).

Test hooks (``tests/contracts.py``): the zone orders ``_order_exact`` (Held–Karp) and
``_order_heuristic`` (greedy + 2-opt), which the tests compare with each other and brute force.
"""

from __future__ import annotations

import itertools
import logging

import numpy as np

from fm2plan.core.geometry import arc_length, path_length, points_at
from fm2plan.core.gridops import march_to_edge
from fm2plan.core.model import TRANSECT, TRANSIT, Path2D, Zones
from fm2plan.coverage.routing import route_links
from fm2plan.errors import InputError

log = logging.getLogger(__name__)

__all__ = [
    "default_turnaround_m",
    "held_karp_sequence",
    "join_route",
    "route_inputs",
    "turnaround_arms",
    "zigzag",
    "zone_transects",
]

EXACT_MAX_ZONES = 8  # exact (Held–Karp) zone order up to this many zones, greedy + 2-opt beyond
GAP_TOLERANCE = 1.25  # insert transects where neighbours are farther apart than this × spacing
FAN_FRACTION = 0.5  # curved axes: lane gap = spacing at this fraction of the convex-side arm
_TRIM_MARGIN = 0.05  # crossing transects are cut this many cells short of their crossing


def default_turnaround_m(*, tube_radius_m: float, lane_spacing_m: float, cell_m: float, envelope) -> float:
    """The turnaround that keeps the smoothed turns out of the zones (``coverage.turnaround_m``
    left automatic).

    Parameters
    ----------
    tube_radius_m : float, metres
        ``smoothing.tube_radius_m``.
    lane_spacing_m : float, metres
        Lane spacing (the sensor swath).
    cell_m : float, metres
        Planning grid cell.
    envelope : Envelope or None
        The vehicle (:class:`fm2plan.core.envelope.Envelope`); None is a multirotor.

    Returns
    -------
    float, metres: ``r + cell`` with ``r = min(tube_radius_m, lane_spacing_m / 2)``, and for a
    fixed-wing at least its turn radius at cruise speed,
    ``envelope.min_turn_radius_m(envelope.cruise_speed_mps)``.

    Notes
    -----
    The smooth stage rounds each turn inside a tube of radius at most ``r`` (it caps the radius
    below half the spacing) and puts its path back on the zigzag's line from ``r`` of a corner
    on (fully from ``2r + cell``): a transect extended ``r + cell`` beyond the zone edge is flown
    on its line, or within a few metres of it, wherever it is inside the zone. Measured over
    250 random missions (``benchmarks/bench_turnaround.py``), the smoothed leader's
    POC-weighted swath coverage as a fraction of the zigzag's: min 99.1 %, none under 98 %
    (with no turnaround: min 91.2 %, 39 under 98 %; with ``r`` alone two under 98 %; with
    ``2r + cell`` the same minimum for 8 % more flying). A fixed-wing banks into its turn no
    earlier than its turn radius before the corner (the tangent point of its arc), so its
    transects are extended at least that far. A multirotor's turns are shaped by the tube only
    (it slows down for them).

    References
    ----------
    QGroundControl survey pattern, "turnaround distance" (10 m multirotor, 30 m fixed-wing by
    default there).
    """
    r = min(float(tube_radius_m), 0.5 * float(lane_spacing_m))
    ta = max(r, 0.0) + float(cell_m)
    if envelope is not None and envelope.fixed_wing:
        ta = max(ta, float(envelope.min_turn_radius_m(envelope.cruise_speed_mps)))
    return ta


def route_inputs(lane_spacing_m, turnaround_m, start_xy) -> tuple[float, float, np.ndarray | None]:
    """A route's lane spacing, turnaround and start checked (:func:`zigzag` and the ``pos``
    pattern's :func:`~fm2plan.coverage.patterns.pos.pos_route`): floats and a finite (2,) point
    or None.

    Raises
    ------
    InputError
        A spacing not > 0, a turnaround not >= 0, or a start that is not a finite point.
    """
    spacing = float(lane_spacing_m)
    if not (np.isfinite(spacing) and spacing > 0):
        raise InputError("spacing must be > 0", "coverage.lane_spacing_m")
    turnaround = float(turnaround_m)
    if not (np.isfinite(turnaround) and turnaround >= 0):
        raise InputError(f"must be a number >= 0, got {turnaround_m!r}", "coverage.turnaround_m")
    start = None
    if start_xy is not None:
        start = np.asarray(start_xy, dtype=float).reshape(-1)
        if start.shape != (2,) or not np.all(np.isfinite(start)):
            raise InputError("start must be a finite (x, y) point", "coverage.start")
    return spacing, turnaround, start


def zigzag(
    zones: Zones,
    *,
    lane_spacing_m: float,
    start_xy=None,
    turnaround_m: float = 0.0,
    forbidden: np.ndarray | None = None,
) -> Path2D:
    """Boustrophedon coverage path over every zone, in the order of least total length.

    Parameters
    ----------
    zones : Zones
        Zones with medial axes (output of ``skeleton``).
    lane_spacing_m : float
        Track spacing (lane width), metres, > 0.
    start_xy : array_like, shape (2,), float, metres, optional
        Launch point: the path starts at the transect end nearest to it.
    turnaround_m : float, metres, >= 0
        Every transect end on the zone edge is extended this far beyond it, along the transect
        (``coverage.turnaround_m``; :func:`default_turnaround_m` when the mission leaves it
        automatic), so that the turn to the next transect is flown outside the zone.
    forbidden : ndarray, shape (nx, ny), bool, optional
        Cells no path may cross (no-fly zones grown by the room the formation keeps): the
        turnaround extensions stop at them, and a link that would cross them is replaced by the
        FM² path around them (:func:`fm2plan.numerics.fm2.plan` on the grid, saturation two cells).

    Returns
    -------
    Path2D
        ``xy`` (n, 2) metres; ``kind[i]`` and ``zone[i]`` describe the segment
        ``xy[i] → xy[i+1]``: ``TRANSECT`` with the zone's label along a transect, ``TRANSIT`` with
        the zone's label on the link between two transects of a zone, ``TRANSIT`` with label 0
        between zones. The last vertex repeats the tags of the last segment.

    Raises
    ------
    InputError
        Non-positive spacing, a bad ``start_xy``, a negative ``turnaround_m``, or no zone with a
        usable transect.

    Notes
    -----
    Per zone:

    1. Stations at equal arc-length steps ``spacing`` along the axis, centred: ``n = ceil(L/s)``
       stations with the first and last at ``(L - (n-1) s)/2`` (≤ s/2) from the axis ends.
       On a curved axis (curvature κ) the transects fan out on the convex side, where lanes
       ``u`` out from the axis are ``s (1 + κ u)`` apart. The steps are therefore equal in the
       weighted arc length ``∫ (1 + 0.5 |κ| ℓ_convex) ds`` (ℓ_convex: the convex-side arm), so
       the lane gap equals ``s`` half-way out on the convex side: the slivers left between
       lanes shrink from about ``w/(4R)`` to ``w/(16R)`` of the area (half-width w, radius R)
       for about ``w/(2R)`` more transect length. On a straight axis this is plain arc length.
    2. Transect through each station along the local normal of the axis; each arm ends where the
       zone ends: march at 1/4 cell along the normal on the bilinear interpolation of the zone's
       indicator (``labels == label``) and bisect its 0.5 crossing (sub-cell, the same boundary
       as the zone outline). A station outside its zone gives no transect.
    3. Safety net for sharp bends: where two neighbours are still farther apart than
       ``1.25 s`` (greatest distance of an end of one from the other's line) extra stations are
       inserted evenly between them (straight axes are unaffected).
    4. Transects that cross (concave side) are both cut 0.05 cell short of the crossing, until
       no two cross.
    A closed axis (a ring zone; first point == last) is walked from its seam like an open one:
    the centring leaves a gap ≤ s across the seam.

    5. Turnaround (QGroundControl's survey "turnaround distance"): each end on the zone edge
       (not one cut short in step 4) is moved ``turnaround_m`` further along its transect, the
       extension being part of the transect (``TRANSECT``). An extension stops at the planning
       grid's outer edge and at the edge of another zone (the same sub-cell boundary as step 2),
       and where two extensions would cross (converging lanes) both are cut 0.05 cell short of
       the crossing. It lies outside the zone, so the transects' sweep of the zone is the same;
       only the links between lane ends now run outside it too, where along the edge they had
       swept the fan gaps of a curved zone (measured on 250 random missions: the zigzag's
       POC-weighted coverage changes by -0.4 % to +1.1 %, median +0.03 %).
    6. The ends are joined alternately (boustrophedon). A zone can be flown in four ways:
       from either end of the axis, starting on either side; each has an entry, an exit and a
       length.

    Order: the zones, their direction and entry side minimise transects + links + straight
    transits between zones — exactly by dynamic programming over subsets (Held–Karp) for up to
    8 zones, by greedy nearest neighbour and 2-opt of the order (with exact variant choice for a
    given order) beyond. With ``start_xy`` the first zone and way are fixed to the entry nearest
    to it and the rest is optimised as above.

    References
    ----------
    Paper §3.1 steps 4–6.
    """
    spacing, turnaround, start = route_inputs(lane_spacing_m, turnaround_m, start_xy)

    labels_used, trs = zone_transects(zones, spacing, turnaround_m=turnaround, forbidden=forbidden)
    ways = [_variants(tr) for tr in trs]

    k = len(ways)
    entry = np.array([[w[0][0] for w in zw] for zw in ways])  # (k, 4, 2)
    exit_ = np.array([[w[0][-1] for w in zw] for zw in ways])  # (k, 4, 2)
    inner = np.array([[path_length(w[0]) for w in zw] for zw in ways])  # (k, 4)
    hop = np.linalg.norm(exit_[:, :, None, None, :] - entry[None, None, :, :, :], axis=-1)
    first = None
    if start is not None:
        d = np.linalg.norm(entry - start, axis=-1)
        first = tuple(int(v) for v in np.unravel_index(np.argmin(d), d.shape))
    if k <= EXACT_MAX_ZONES:
        seq = _order_exact(inner, hop, first)
    else:
        seq = _order_heuristic(inner, hop, first)
    return join_route(
        [ways[zi][v] for zi, v in seq],
        [labels_used[zi] for zi, _ in seq],
        zones.grid,
        spacing,
        forbidden,
        turnaround=turnaround,
    )


def zone_transects(
    zones: Zones, lane_spacing_m: float, *, turnaround_m: float = 0.0, forbidden: np.ndarray | None = None
) -> tuple[list[int], list[np.ndarray]]:
    """Every zone's transects (:func:`zigzag` Notes steps 1-5).

    Parameters
    ----------
    zones : Zones
    lane_spacing_m, turnaround_m : float, metres
    forbidden : ndarray, shape (nx, ny), bool, optional

    Returns
    -------
    labels : list of int
        The zones that have a transect, in the order of ``zones.zones``.
    transects : list of ndarray, shape (n, 2, 2), float64, metres
        Their transects in order along the axis, each as its (left end, right end).

    Raises
    ------
    InputError
        No zone has a usable transect.
    """
    grid = zones.grid
    trs, labels_used = [], []
    for z in zones.zones:
        tr = _zone_transects(
            zones.labels == z.label,
            z.axis,
            grid,
            float(lane_spacing_m),
            turnaround=float(turnaround_m),
            labels=zones.labels,
            forbidden=forbidden,
        )
        if len(tr) == 0:
            log.warning("zigzag: zone %d has no transect (axis outside the zone?)", z.label)
            continue
        trs.append(tr)
        labels_used.append(z.label)
        log.debug("zigzag: zone %d, %d transects", z.label, len(tr))
    if not trs:
        raise InputError("no zone has a usable transect", "zigzag")
    return labels_used, trs


def join_route(
    pieces: list[tuple[np.ndarray, np.ndarray]],
    labels: list[int],
    grid,
    lane_spacing_m: float,
    forbidden: np.ndarray | None = None,
    *,
    turnaround: float = 0.0,
) -> Path2D:
    """The zones' ways, in the order flown, joined into one route.

    Parameters
    ----------
    pieces : list of (vertices (m, 2) metres, kinds (m,) int8)
        Each zone's way (its transects and the links between them), in the order flown.
    labels : list of int
        Their zones' labels.
    grid : Grid
    lane_spacing_m : float, metres
        The route's lane spacing (:attr:`Path2D.lane_spacing_m`).
    forbidden : ndarray, shape (nx, ny), bool, optional
        Links crossing these cells are routed around them (:func:`route_links`).
    turnaround : float, metres
        For the log line only.

    Returns
    -------
    Path2D, tagged as :func:`zigzag` says.
    """
    xy, kind, zone = [], [], []
    for n, ((verts, kinds), lab) in enumerate(zip(pieces, labels)):
        kk = kinds.copy()
        zz = np.full(len(verts), lab, np.int32)
        if n < len(pieces) - 1:
            kk[-1] = TRANSIT
            zz[-1] = 0
        else:
            kk[-1] = kk[-2] if len(kk) > 1 else TRANSECT
        xy.append(verts)
        kind.append(kk)
        zone.append(zz)
    xy = np.vstack(xy)
    kind = np.concatenate(kind).astype(np.int8)
    zone = np.concatenate(zone).astype(np.int32)
    if forbidden is not None and np.any(forbidden):
        xy, kind, zone = route_links(xy, kind, zone, np.asarray(forbidden, bool), grid)
    total = path_length(xy)
    log.info(
        "zigzag: %d zone(s), %d vertices, %.0f m (%.0f m of transects, turnaround %.4g m)",
        len(pieces),
        len(xy),
        total,
        _length_kind(xy, kind, TRANSECT),
        turnaround,
    )
    return Path2D(xy=xy, kind=kind, zone=zone, lane_spacing_m=float(lane_spacing_m))


# ----------------------------------------------------------------------------------- geometry


def _length_kind(xy, kind, which) -> float:
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    return float(seg[kind[:-1] == which].sum())


def _stations(axis: np.ndarray, s_at: np.ndarray, h: float):
    """Points and unit left normals of a polyline at arc lengths ``s_at`` (tangent over ±h)."""
    s = arc_length(axis)

    def at(t):
        return points_at(axis, t, s)  # clamped at the ends

    c = at(s_at)
    tan = at(s_at + h) - at(s_at - h)
    nrm = np.linalg.norm(tan, axis=1, keepdims=True)
    tan = np.where(nrm > 0, tan / np.where(nrm > 0, nrm, 1.0), np.array([1.0, 0.0]))
    normal = np.column_stack([-tan[:, 1], tan[:, 0]])
    return c, normal


def _line_dist(p: np.ndarray, c: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Distance of points p from the lines through c along unit n (all (m, 2))."""
    return np.abs((p[:, 0] - c[:, 0]) * n[:, 1] - (p[:, 1] - c[:, 1]) * n[:, 0])


def _zone_transects(
    zmask: np.ndarray,
    axis_xy: np.ndarray,
    grid,
    spacing: float,
    *,
    turnaround: float = 0.0,
    labels: np.ndarray | None = None,
    forbidden: np.ndarray | None = None,
) -> np.ndarray:
    """Transects of one zone as an (n, 2, 2) array of metric end pairs (left end, right end),
    in order along the axis (Notes steps 1–5 of :func:`zigzag`).

    ``labels`` (the zones' label raster, needed when ``turnaround`` > 0 metres) tells where the
    other zones are: extensions stop at their edge."""
    ii, jj = np.nonzero(zmask)
    if len(ii) == 0 or len(axis_xy) == 0:
        return np.zeros((0, 2, 2))
    pad = 2
    i0, j0 = ii.min() - pad, jj.min() - pad
    ind = np.zeros((ii.max() - i0 + 1 + pad, jj.max() - j0 + 1 + pad))
    ind[ii - i0, jj - j0] = 1.0
    cell = grid.cell
    ax = np.column_stack([(axis_xy[:, 0] - grid.x0) / cell - i0, (axis_xy[:, 1] - grid.y0) / cell - j0])
    sp = spacing / cell
    max_len = float(ind.shape[0] + ind.shape[1])
    L = path_length(ax)
    if L <= 0:
        ax = np.vstack([ax[:1], ax[:1] + [1e-6, 0.0]])
        L = 1e-6
    h = max(0.5, min(sp, L / 4.0))

    def build(st):
        c, nr = _stations(ax, st, h)
        arms = np.column_stack([march_to_edge(ind, c, nr, max_len), march_to_edge(ind, c, -nr, max_len)])
        return c, nr, arms

    # step 1: equal steps of a fan-weighted arc length (plain arc length on a straight axis)
    sf = np.linspace(0.0, L, max(2, int(np.ceil(L)) + 1))
    _, nf, af = build(sf)
    # tangents over ±max(spacing, median half-width): the local direction at the zone's scale
    h = max(0.5, min(max(sp, 0.5 * float(np.median(af.sum(axis=1)))), L / 4.0))
    _, nf, af = build(sf)
    theta = np.unwrap(np.arctan2(-nf[:, 0], nf[:, 1]))  # tangent = normal turned -90°
    kappa = np.gradient(theta, sf) if len(sf) > 2 else np.zeros_like(sf)
    fan = 1.0 + FAN_FRACTION * np.maximum(0.0, np.maximum(kappa * af[:, 1], -kappa * af[:, 0]))
    sigma = np.concatenate([[0.0], np.cumsum(0.5 * (fan[1:] + fan[:-1]) * np.diff(sf))])
    total = sigma[-1]
    n = max(1, int(np.ceil(total / sp - 1e-9)))
    st = np.interp((total - (n - 1) * sp) / 2.0 + sp * np.arange(n), sigma, sf)

    c, nr, arms = build(st)
    for _ in range(3):  # step 3: fill fan-out gaps
        if len(st) < 2:
            break
        a_end = c + arms[:, :1] * nr
        b_end = c - arms[:, 1:] * nr
        g = np.max(
            np.column_stack(
                [
                    _line_dist(a_end[:-1], c[1:], nr[1:]),
                    _line_dist(b_end[:-1], c[1:], nr[1:]),
                    _line_dist(a_end[1:], c[:-1], nr[:-1]),
                    _line_dist(b_end[1:], c[:-1], nr[:-1]),
                ]
            ),
            axis=1,
        )
        extra = np.ceil(g / sp - 1e-9).astype(int) - 1
        extra[g <= GAP_TOLERANCE * sp] = 0
        if not np.any(extra > 0):
            break
        new = [
            st[i] + (st[i + 1] - st[i]) * np.arange(1, e + 1) / (e + 1) for i, e in enumerate(extra) if e > 0
        ]
        st = np.sort(np.concatenate([st] + new))
        c, nr, arms = build(st)

    keep = arms.sum(axis=1) > 1e-9
    c, nr, arms = c[keep], nr[keep], arms[keep]
    raw = arms
    arms = _trim_crossings(c, nr, arms)
    keep = arms.sum(axis=1) > 1e-9
    c, nr, arms, raw = c[keep], nr[keep], arms[keep], raw[keep]
    if turnaround > 0:  # step 5
        lab = labels[ii[0], jj[0]]
        free = (labels == 0) | (labels == lab)
        if forbidden is not None:
            free &= ~forbidden
        free = free.astype(float)
        arms = turnaround_arms(c + [i0, j0], nr, arms, arms >= raw, turnaround / cell, free)
    a_end = c + arms[:, :1] * nr
    b_end = c - arms[:, 1:] * nr
    ends = np.stack([a_end, b_end], axis=1)  # (n, 2, 2) in sub-grid cells
    x = grid.x0 + (ends[..., 0] + i0) * cell
    y = grid.y0 + (ends[..., 1] + j0) * cell
    return np.stack([x, y], axis=-1)


def turnaround_arms(
    c: np.ndarray, nr: np.ndarray, arms: np.ndarray, on_edge: np.ndarray, length: float, free: np.ndarray
) -> np.ndarray:
    """Arms lengthened by the turnaround (Notes step 5), all in cells of the whole grid.

    ``c`` (n, 2) stations and ``nr`` (n, 2) unit normals in fractional grid indices, ``arms``
    (n, 2) the left/right arm lengths, ``on_edge`` (n, 2) which arm ends lie on the zone edge,
    ``length`` the turnaround, ``free`` (nx, ny) 1 where an extension may go (no other zone).
    """
    ext = np.where(on_edge, float(length), 0.0)
    for side, sgn in ((0, 1.0), (1, -1.0)):
        go = ext[:, side] > 0
        if not go.any():
            continue
        d = sgn * nr[go]
        ends = c[go] + arms[go, side : side + 1] * d
        # march_to_edge stops at the grid's outer edge too (the indicator is 0 beyond it)
        room = march_to_edge(free, ends, d, float(length) + 1.0)
        ext[go, side] = np.minimum(ext[go, side], np.maximum(room - 1e-6, 0.0))
    return _trim_crossings(c, nr, arms + ext, floor=arms)


def _trim_crossings(
    c: np.ndarray, nr: np.ndarray, arms: np.ndarray, floor: np.ndarray | None = None
) -> np.ndarray:
    """Shorten arms until no two transects cross (Notes step 4). arms (n, 2): left, right.

    With ``floor`` (n, 2) (arms known not to cross: the turnaround's, Notes step 5) an arm is
    cut only where the crossing lies beyond its floor, and never below it.
    """
    arms = arms.copy()
    n = len(c)
    if n < 2:
        return arms
    iu, ju = np.triu_indices(n, 1)
    for _ in range(4 * n):
        # c_i + t n_i = c_j + u n_j  ->  [n_i, -n_j] [t, u]^T = c_j - c_i
        ni, nj = nr[iu], nr[ju]
        det = -(ni[:, 0] * nj[:, 1] - ni[:, 1] * nj[:, 0])
        ok = np.abs(det) > 1e-12
        dc = c[ju] - c[iu]
        safe = np.where(ok, det, 1.0)
        t = (dc[:, 0] * -nj[:, 1] - dc[:, 1] * -nj[:, 0]) / safe
        u = (ni[:, 0] * dc[:, 1] - ni[:, 1] * dc[:, 0]) / safe
        hit = ok & (t < arms[iu, 0]) & (t > -arms[iu, 1]) & (u < arms[ju, 0]) & (u > -arms[ju, 1])
        if not np.any(hit):
            break
        for p in np.flatnonzero(hit):
            i, j, ti, uj = iu[p], ju[p], t[p], u[p]
            # re-check with the arms as already trimmed in this sweep
            if not (-arms[i, 1] < ti < arms[i, 0] and -arms[j, 1] < uj < arms[j, 0]):
                continue
            side_i = 0 if ti >= 0 else 1
            side_j = 0 if uj >= 0 else 1
            if floor is None:
                arms[i, side_i] = max(abs(ti) - _TRIM_MARGIN, 0.0)
                arms[j, side_j] = max(abs(uj) - _TRIM_MARGIN, 0.0)
                continue
            for q, tq, sq in ((i, ti, side_i), (j, uj, side_j)):
                if abs(tq) > floor[q, sq]:
                    arms[q, sq] = max(abs(tq) - _TRIM_MARGIN, floor[q, sq])
    return arms


def _variants(tr: np.ndarray):
    """The four ways to fly a zone's transects (n, 2, 2) as (vertices (2n, 2), kinds (2n,)).

    Way ``2*rev + side``: transects in axis order (rev=0) or reversed, the first one entered at
    its left (side=0) or right end; the ends are joined alternately.
    """
    out = []
    for rev in (0, 1):
        seq = tr[::-1] if rev else tr
        for side in (0, 1):
            verts = []
            for m, t in enumerate(seq):
                a, b = (t[0], t[1]) if (m + side) % 2 == 0 else (t[1], t[0])
                verts += [a, b]
            kinds = np.tile(np.array([TRANSECT, TRANSIT], np.int8), len(seq))
            out.append((np.array(verts), kinds))
    return out


# -------------------------------------------------------------------------------------- order


def _order_exact(inner: np.ndarray, hop: np.ndarray, first):
    """Held–Karp over (visited set, last zone, last way). inner (k, 4); hop (k, 4, k, 4).

    Returns the optimal sequence of (zone, way)."""
    k, V = inner.shape
    full = (1 << k) - 1
    dp = np.full((1 << k, k, V), np.inf)
    arg = np.full((1 << k, k, V, 2), -1, np.int64)
    if first is None:
        for z in range(k):
            dp[1 << z, z, :] = inner[z]
    else:
        dp[1 << first[0], first[0], first[1]] = inner[first[0], first[1]]
    for mask in range(1, full + 1):
        cur = dp[mask]
        if not np.isfinite(cur).any():
            continue
        cand = cur[:, :, None, None] + hop + inner[None, None, :, :]  # (k, V, k, V)
        flat = cand.reshape(k * V, k, V)
        best = flat.argmin(axis=0)
        val = flat.min(axis=0)
        for z2 in range(k):
            if mask >> z2 & 1:
                continue
            m2 = mask | (1 << z2)
            better = val[z2] < dp[m2, z2]
            if np.any(better):
                dp[m2, z2] = np.where(better, val[z2], dp[m2, z2])
                bz, bv = np.divmod(best[z2], V)
                arg[m2, z2, better, 0] = bz[better]
                arg[m2, z2, better, 1] = bv[better]
    return held_karp_sequence(dp, arg, full)


def held_karp_sequence(dp: np.ndarray, arg: np.ndarray, full: int) -> list[tuple[int, int]]:
    """The ``(zone, way)`` sequence of a Held–Karp table: from the least cost of the full set
    ``dp[full]`` (k, V), back through the predecessors ``arg[mask, zone, way]`` ((zone, way),
    -1 at the first); in flight order. Shared by the patterns' exact orders."""
    k, V = dp.shape[1], dp.shape[2]
    z, v = np.unravel_index(np.argmin(dp[full]), (k, V))
    seq = [(int(z), int(v))]
    mask = full
    while True:
        pz, pv = arg[mask, seq[-1][0], seq[-1][1]]
        if pz < 0:
            break
        mask &= ~(1 << seq[-1][0])
        seq.append((int(pz), int(pv)))
    return seq[::-1]


def _chain(order, inner, hop, first):
    """Best ways for a fixed zone order (DP along the chain); returns (cost, [(zone, way)])."""
    V = inner.shape[1]
    z0 = order[0]
    cost = inner[z0].copy()
    if first is not None:
        cost = np.where(np.arange(V) == first[1], cost, np.inf)
    back = []
    for a, b in zip(order[:-1], order[1:]):
        cand = cost[:, None] + hop[a, :, b, :] + inner[b][None, :]
        back.append(cand.argmin(axis=0))
        cost = cand.min(axis=0)
    v = int(np.argmin(cost))
    total = float(cost[v])
    ways = [v]
    for bk in reversed(back):
        ways.append(int(bk[ways[-1]]))
    ways = ways[::-1]
    return total, list(zip(order, ways))


def _order_heuristic(inner: np.ndarray, hop: np.ndarray, first):
    """Greedy nearest-neighbour order, then 2-opt on the order (ways chosen exactly per order)."""
    k, V = inner.shape
    if first is not None:
        z, v = first
    else:
        z, v = 0, 0
    order = [z]
    left = set(range(k)) - {z}
    while left:
        nxt = min(left, key=lambda b: hop[order[-1], v, b, :].min())
        v = int(hop[order[-1], v, nxt, :].argmin())
        order.append(nxt)
        left.discard(nxt)
    best, seq = _chain(order, inner, hop, first)
    lo = 1 if first is not None else 0
    improved = True
    while improved:
        improved = False
        for i, j in itertools.combinations(range(lo, k), 2):
            cand = order[:i] + order[i : j + 1][::-1] + order[j + 1 :]
            cost, cseq = _chain(cand, inner, hop, first)
            if cost < best - 1e-9:
                best, seq, order, improved = cost, cseq, cand, True
    return seq
