"""The ``pos`` pattern: the densest ground of all zones first, in the order that finds the target soonest.

The lanes are the paper's transects (:func:`fm2plan.coverage.patterns.zigzag.zone_transects`),
at the spacing the caller gives (under ``coverage.pattern: pos`` the formation's whole width,
:func:`fm2plan.mission.sensing.route_spacing_of`). Two things change:

* **Density levels.** The lanes are cut where they leave the ground above a few density levels
  (:data:`LEVELS`, each the level above which the zones' cells hold a given share of their
  probability: the highest-density region at that share, the ground the definite-range limit
  searches first). A zone becomes pieces: its lanes' parts above the first level (its core), then
  per further level the parts on either side of the level before (two pieces, the lanes with no
  ground above the level before going to the nearer side). The pieces partition every lane, so
  together they fly what the whole zones fly; a cut inside a lane is overrun by the turnaround on
  both pieces, so that the formation's turns there leave no gap.
* **Folds.** Where a piece's last lane folds back to the next piece at an acute angle, or the
  link into a piece folds back onto its first lane, a sideways step squares the corner
  (:func:`square_folds`), which the smoothing would cut inside.
* **Slivers.** A zone holding less than :data:`MIN_ZONE_SHARE` of the probability is left out
  (on the sorties demo a 39-cell zone of 0.0002 cost a sortie of its own).
* **Order.** The pieces, the way each is flown and where in it the flight starts are chosen for
  the least **expected time to detection** (the area under 1 - POS(t)), the transit from the
  launch point and between the pieces included, instead of the least length. The cores of all
  zones come first when their links are worth it, and the periphery later.

Each segment carries the probability of the cells nearest to it in its zone (``p``). A piece can
be flown in ``4 + 4 J`` ways: the paper's four (from either end, entered on either side), and for
each of ``J`` start lanes (the piece's densest lanes) a sweep from there to one end and back from
the lane before it to the other end.

Notes
-----
With ``p_z`` the probability of piece ``z``, the expected time to detection of an order is
``E = Σ_z p_z T_z + c_z``, with ``T_z`` the flight distance at which piece ``z`` is entered and
``c_z = Σ_lanes p_lane d_lane`` (``d_lane``: distance from the piece's entry to the lane's middle)
for the way it is flown. Written leg by leg, a leg of length ``ℓ`` flown while the pieces not yet
entered hold ``R`` costs ``ℓ R``; ``R`` depends only on the set of pieces already visited, so the
order is exact by dynamic programming over subsets (Held–Karp with the weights of the
deliveryman problem) for up to :data:`EXACT_MAX_PIECES` pieces; beyond, level by level (densest
first), each exact or greedy on Blackwell's ratio ``p_z / (hop + inner)``. Without transits this
is Smith's (and Blackwell's) rule: pieces in decreasing ``p q / cost``. The costs are seconds of
flight over the terrain when a ``path_timer`` is given (the planner's one time model: the climbs
and descents of a mountain count), else lengths.

References
----------
D. Blackwell, "Notes on Sequential Search", 1962 (the ratio ``p q / c``); L. D. Stone, *Theory of
Optimal Search*, 1975, ch. 2 and 4.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from fm2plan.core.geometry import path_length
from fm2plan.core.model import TRANSECT, TRANSIT, Path2D, Zones
from fm2plan.coverage.patterns.detection import (
    ETA_MARKS,
    nearest_goals,
    route_times,
    swept_detection_s,
    swept_eta,
    swept_first,
)
from fm2plan.coverage.patterns.zigzag import held_karp_sequence, join_route, route_inputs, zone_transects
from fm2plan.errors import InputError

log = logging.getLogger(__name__)

__all__ = [
    "DETOUR",
    "EXACT_MAX_PIECES",
    "LEVELS",
    "LEVEL_CHOICES",
    "LEVEL_MARGIN",
    "EARLY_SHARE",
    "LEVEL_TIE",
    "MIN_ZONE_SHARE",
    "START_LANES",
    "band_lanes",
    "level_pieces",
    "onto_grid",
    "pos_route",
    "square_folds",
]

EXACT_MAX_PIECES = 10  # exact order up to this many pieces (per level beyond), greedy beyond
START_LANES = 2  # J: the densest lanes tried as a piece's first lane (besides its two ends)
DETOUR = 3.0  # a transit across a no-fly zone is costed this many times its straight length
MIN_ZONE_SHARE = 1e-3  # a zone holding less of the lanes' probability is not flown (a sliver)
LEVELS = (0.5,)  # the density levels the lanes are cut at: shares of the zones' probability above
# the cuts pos_route tries when not told one, keeping the route of least swept_detection_s
LEVEL_CHOICES: tuple[tuple[float, ...], ...] = ((0.5,), (0.6,), (0.7,), (0.8,))
LEVEL_MARGIN = 0.0  # a cut other than the first must beat the first's expected detection by this share
LEVEL_TIE = 1e-3  # expectations within this share of each other are a tie: the lower cut is kept
START_FOLD_COS = math.cos(math.radians(30.0))  # a link into a piece folds back: turns over 150°
EARLY_SHARE = 0.8  # nor give up the first quarter: its model eta there at least this share of the best


@dataclass(frozen=True)
class _Way:
    """One way of flying a zone: vertices, kinds, the lanes' probability ``c`` term and length."""

    verts: np.ndarray
    kinds: np.ndarray
    weighted: float  # Σ p_lane × distance from the entry to the lane's middle
    length: float


def pos_route(
    zones: Zones,
    *,
    lane_spacing_m: float,
    prob: np.ndarray,
    start_xy=None,
    turnaround_m: float = 0.0,
    forbidden: np.ndarray | None = None,
    path_timer=None,
    start_lanes: int = START_LANES,
    levels: tuple[float, ...] | None = None,
    zone_spacing: dict[int, float] | None = None,
    lane_angles: dict[int, float] | None = None,
) -> Path2D:
    """The zones' lanes, cut at density levels, in the order of least expected time to detection
    (module Notes).

    Parameters
    ----------
    zones : Zones
        Zones with medial axes (output of ``skeleton``).
    lane_spacing_m : float, metres, > 0
        Spacing of the route's lanes.
    prob : ndarray, shape (nx, ny), float64
        Probability (any scale) per planning cell: what each lane can find.
    start_xy : array_like, shape (2,), metres, optional
        Launch point: the transit from it counts as flight before the first lane.
    turnaround_m : float, metres, >= 0
        Also how far a lane's piece runs on past a cut into the next level's ground.
    forbidden : ndarray, shape (nx, ny), bool, optional
        As for :func:`fm2plan.coverage.patterns.zigzag.zigzag`.
    path_timer : object with ``vertex_times(xy)`` and ``seconds(xy)``, optional
        The flight time of polylines over the terrain
        (:class:`fm2plan.flight.time_model.TimeModel`): the ways and the lanes' middles are timed
        with it, and each transit as its straight length times the ratio of time to length of
        the straight line between the two pieces' (or the start's and the piece's) entry points,
        times :data:`DETOUR` when that line crosses a ``forbidden`` cell (flown around it).
        Without it every cost is a length (the one cruise speed).
    start_lanes : int, >= 0
        How many of a piece's densest lanes are tried as its first lane (0: the paper's four
        ways only).
    levels : tuple of float in (0, 1), increasing, optional
        The density levels the lanes are cut at, as the share of the zones' probability held by
        the cells above each level (``()``: every zone flown whole). None: each cut of
        :data:`LEVEL_CHOICES` is planned and the route of least expected time to detection on
        the probability within reach of the zones kept
        (:func:`~fm2plan.coverage.patterns.detection.swept_detection_s`, to the longest route's
        end), of the cuts whose modelled POS over the limit at a quarter of their duration is
        at least :data:`EARLY_SHARE` of the best one's and whose route stays on the grid; the
        first cut unless another's is less by :data:`LEVEL_MARGIN` of it, and of two within
        :data:`LEVEL_TIE` of each other the lower one; then, without ``start_xy``, of the
        cuts within ``NEAR_SHARE`` of that one's expectation, the one whose modelled POS over
        the limit best meets the marks' goals
        (:func:`~fm2plan.coverage.patterns.detection.nearest_goals`; decisions.md); with
        ``zone_spacing``, :data:`LEVELS`.
    lane_angles : dict of int to float, optional
        Zones flown in straight lanes at these headings (degrees) instead of the transects
        across their medial axes (:func:`~fm2plan.coverage.patterns.contours.contour_angles`:
        a fixed-wing's lanes along a canyon).

    Returns
    -------
    Path2D
        Tagged as :func:`~fm2plan.coverage.patterns.zigzag.zigzag` tags its path; a zone's
        pieces carry its label.
    """
    spacing, turnaround, start = route_inputs(lane_spacing_m, turnaround_m, start_xy)
    prob = np.asarray(prob, float)
    if prob.shape != zones.labels.shape:
        raise InputError(f"probability grid {prob.shape} is not the zones' {zones.labels.shape}", "prob")
    if zone_spacing is None:
        labels, trs = zone_transects(zones, spacing, turnaround_m=turnaround, forbidden=forbidden)
        widths = [spacing] * len(labels)
    else:
        from fm2plan.coverage.patterns.lanes import zone_lanes

        labels, trs = zone_lanes(zones, zone_spacing, turnaround_m=turnaround, forbidden=forbidden)
        widths = [min(spacing, float(zone_spacing[lab])) for lab in labels]
    if lane_angles:
        from fm2plan.coverage.patterns.contours import straight_transects

        trs = [
            tr
            if lab not in lane_angles
            else straight_transects(
                zones.labels == lab,
                zones.grid,
                w,
                float(lane_angles[lab]),
                turnaround=turnaround,
                labels=zones.labels,
                forbidden=forbidden,
            )
            for lab, tr, w in zip(labels, trs, widths)
        ]
    trs = [
        band_lanes(zones, lab, tr, width_m=w, turnaround_m=turnaround, forbidden=forbidden)
        for lab, tr, w in zip(labels, trs, widths)
    ]
    args = (zones, labels, trs, spacing, prob, start, turnaround, forbidden, path_timer, int(start_lanes))
    if levels is None and zone_spacing is not None:
        # under a budget (coverage.budget_s) the allocation's lane times are the cut at LEVELS'
        # (within 5 %); a deeper cut's strips would fly another length than the one allocated
        levels = LEVELS
    if levels is not None:
        return onto_grid(_route_at(tuple(levels), *args), zones.grid)
    paths = [_route_at(lv, *args) for lv in LEVEL_CHOICES]
    times = [route_times(path, start, path_timer) for path in paths]
    horizon = max(float(t[-1]) for t in times)
    # the probability the routes can sweep: the zones and a sweep and a turnaround around them
    # (a team's zones: not the other teams' ground, which no cut of these zones finds)
    from scipy.ndimage import binary_dilation

    reach = int(np.ceil((spacing + turnaround) / zones.grid.cell))
    p_near = np.where(binary_dilation(zones.labels > 0, iterations=max(reach, 1)), prob, 0.0)
    seen = [swept_first(path, zones.grid, spacing, t, within=p_near > 0) for path, t in zip(paths, times)]
    e = [
        swept_detection_s(path, p_near, zones.grid, spacing, t, horizon, first=f)
        for path, t, f in zip(paths, times, seen)
    ]
    marks = [
        swept_eta(path, p_near, zones.grid, spacing, t, shares=ETA_MARKS, first=f, start=start)
        for path, t, f in zip(paths, times, seen)
    ]
    early = [mk[0] for mk in marks]
    for lv, ek, mk, t in zip(LEVEL_CHOICES, e, marks, times):
        log.info(
            "pos: levels %s: expected detection %.1f %s to %.0f, model eta at 25/50/75 %% %s, duration %.0f",
            lv,
            ek,
            "m" if path_timer is None else "s",
            horizon,
            "/".join(f"{v:.3f}" for v in mk),
            t[-1],
        )
    # a cut that gives up the first quarter (its eta there under EARLY_SHARE of the best) is not
    # taken for a better expectation later; of the others the least expectation, the first cut
    # unless another's is less by LEVEL_MARGIN of it
    # (a cut whose route leaves the planning grid, its strips' passes half a sweep beyond a zone
    # at the grid's edge, is not flyable there: not taken)
    on_grid = [bool(zones.grid.contains(*np.asarray(path.xy, float).T).all()) for path in paths]
    eligible = [k for k in range(len(paths)) if on_grid[k] and early[k] >= EARLY_SHARE * max(early)]
    best = 0
    for k in eligible:
        better = e[k] < (1.0 - LEVEL_TIE) * e[best] and e[k] < (1.0 - LEVEL_MARGIN) * e[0]
        if k > 0 and (better or not on_grid[best]):
            best = k
    # then the one of those as good on the expectation that best meets the marks, where the
    # route's times are the flight's: from a launch site the sorties' returns and battery swaps
    # come later, and the model's marks are not the flight's (decisions.md)
    if start is None:
        best = nearest_goals(best, e, marks, eligible)
    return onto_grid(paths[best], zones.grid)


def onto_grid(path: Path2D, grid) -> Path2D:
    """``path`` with each vertex off the planning grid moved to the nearest point one cell inside
    its edges (the same path when every vertex is on it).

    A strip's pass half a sweep beyond a zone at the grid's edge, or a lane run on past the zone
    by the turnaround, can leave the grid, where nothing can be smoothed: the chooser of
    :func:`pos_route` avoids such a cut, and when every cut leaves it (a random depression
    mission of the tests: one vertex on each) the route is pulled in there instead of refused."""
    xy = np.asarray(path.xy, float)
    inside = grid.contains(xy[:, 0], xy[:, 1])
    if inside.all():
        return path
    xmin, ymin, xmax, ymax = grid.bounds
    c = float(grid.cell)
    moved = xy.copy()
    moved[~inside, 0] = np.clip(xy[~inside, 0], xmin + c, xmax - c)
    moved[~inside, 1] = np.clip(xy[~inside, 1], ymin + c, ymax - c)
    log.info("pos: %d route vertex(es) off the planning grid moved one cell inside it", int((~inside).sum()))
    return replace(path, xy=moved)


def _route_at(
    levels, zones, labels, trs, spacing, prob, start, turnaround, forbidden, path_timer, start_lanes
) -> Path2D:
    """:func:`pos_route` at the density ``levels``, over the zones' lanes ``trs`` (inputs checked)."""
    pieces = level_pieces(
        zones,
        labels,
        trs,
        prob,
        levels=levels,
        overrun_m=turnaround,
        pass_width_m=spacing,
        forbidden=forbidden,
    )
    total = float(sum(pc.p.sum() for pc in pieces))
    if not total > 0:  # nothing to find: every lane weighs the same
        pieces = [_Piece(pc.label, pc.level, pc.units, np.ones(len(pc.units))) for pc in pieces]
        total = float(sum(len(pc.units) for pc in pieces))
    pieces = [_Piece(pc.label, pc.level, pc.units, pc.p / total) for pc in pieces]
    share = {lab: sum(float(pc.p.sum()) for pc in pieces if pc.label == lab) for lab in labels}
    skip = {lab for lab, v in share.items() if v < MIN_ZONE_SHARE}
    if skip and len(skip) < len(share):
        log.info(
            "pos: zone(s) %s not flown: %.2g of the probability (under %.2g each)",
            sorted(skip),
            sum(share[lab] for lab in skip),
            MIN_ZONE_SHARE,
        )
        pieces = [pc for pc in pieces if pc.label not in skip]
    ways = [_ways(pc.units, pc.p, path_timer, int(start_lanes)) for pc in pieces]
    pz = np.array([pc.p.sum() for pc in pieces])
    blocked = None
    if forbidden is not None and np.any(forbidden):
        from scipy.ndimage import binary_erosion

        # the cells route_links flies around (not the forbidden edge, where lanes may end)
        blocked = (zones.grid, binary_erosion(np.asarray(forbidden, bool), iterations=1, border_value=0))
    seq = _order(ways, pz, np.array([pc.level for pc in pieces]), start, path_timer, blocked)
    log.info(
        "pos: %d piece(s) of %d zone(s) in the order %s (probabilities %s)",
        len(seq),
        len(labels),
        [f"{pieces[z].label}.{pieces[z].level}" for z, _ in seq],
        ", ".join(f"{pz[z]:.3f}" for z, _ in seq),
    )
    flown = [(ways[z][v].verts, ways[z][v].kinds) for z, v in seq]
    flown = square_folds(flown, zones.grid, forbidden, 2.0 * turnaround)
    return join_route(
        flown, [pieces[z].label for z, _ in seq], zones.grid, spacing, forbidden, turnaround=turnaround
    )


def square_folds(
    flown: list[tuple[np.ndarray, np.ndarray]], grid, forbidden: np.ndarray | None, step_m: float
) -> list[tuple[np.ndarray, np.ndarray]]:
    """The pieces' ways with a sideways step added where the link to the next piece folds back.

    A piece that ends on a lane whose link to the next piece turns back by more than 90° (the
    core's last lane to a side piece's strip behind it, a strip's end to a zone behind) makes an
    acute corner, which the smoothing rounds far inside the corner (its tube's two legs overlap
    over their last ``r / sin(angle / 2)``): the leader leaves the lane a hundred metres before
    its end, the corner's zone ground unswept (on the airspace mission of the tests, 61 m off
    the lane at most, and 81 m off a strip's last pass). A step of ``step_m`` at right angles
    to the lane, toward the next piece's side, makes it two corners of 90° (or less acute),
    each rounded within ``r`` of its vertex; none where the step would leave the grid or cross
    a ``forbidden`` cell.

    Parameters
    ----------
    flown : list of (vertices (m, 2) metres, kinds (m,) int8)
        The pieces' ways in the order flown (:func:`~fm2plan.coverage.patterns.zigzag.join_route`).
    grid : Grid
    forbidden : ndarray, shape (nx, ny), bool, optional
    step_m : float, metres
        The step (twice the turnaround: two corners, each rounded within the turnaround); 0:
        none.

    Returns
    -------
    list of (vertices, kinds)
        ``flown`` with one ``TRANSIT`` vertex added at the end of each such piece, and one
        before the first vertex of each piece whose first lane the link into it turns back
        onto by more than 150° (:data:`START_FOLD_COS`; the link arrives heading against the
        lane: at 1.0 N w the sea pyramid of the tests flew back along its own track there for
        40 m, its followers off their slots for a minute), at right angles to the lane on the
        side the link comes from. Not at 90° as at a lane's end: over the coast and the budget
        missions of the tests, steps at 131–145° made a follower's move infeasible and cut the
        leader's swath under 98 % of the zigzag's.
    """
    out = list(flown)
    if not step_m > 0:
        return out
    for n in range(len(out) - 1):
        verts, kinds = out[n]
        if len(verts) < 2 or kinds[-2] != TRANSECT:
            continue
        e = np.asarray(verts[-1], float)
        u = e - verts[-2]
        length = float(np.linalg.norm(u))
        w = np.asarray(out[n + 1][0][0], float) - e
        if length <= 0 or not float(np.dot(u, w)) < 0.0:
            continue
        step = _side_step(e, u / length, w, step_m, grid, forbidden)
        if step is None:
            continue
        out[n] = (np.vstack([verts, step]), np.append(kinds, np.int8(TRANSIT)).astype(kinds.dtype))
    for n in range(1, len(out)):
        verts, kinds = out[n]
        if len(verts) < 2 or kinds[0] != TRANSECT:
            continue
        s = np.asarray(verts[0], float)
        u = np.asarray(verts[1], float) - s
        length = float(np.linalg.norm(u))
        came = np.asarray(out[n - 1][0][-1], float)
        into = s - came
        if length <= 0 or not float(np.dot(u, into)) < -START_FOLD_COS * length * float(np.linalg.norm(into)):
            continue
        step = _side_step(s, u / length, came - s, step_m, grid, forbidden)
        if step is None:
            continue
        out[n] = (np.vstack([step, verts]), np.insert(kinds, 0, np.int8(TRANSIT)).astype(kinds.dtype))
    return out


def _side_step(at: np.ndarray, u: np.ndarray, toward: np.ndarray, step_m: float, grid, forbidden):
    """The point ``step_m`` from ``at`` at right angles to the unit direction ``u``, on the side
    of ``toward``; None where it leaves the grid or the step crosses a ``forbidden`` cell."""
    side = np.array([-u[1], u[0]])
    if float(np.dot(toward, side)) < 0.0:
        side = -side
    step = at + float(step_m) * side
    if not grid.contains(step[0], step[1]) or (
        forbidden is not None and np.any(forbidden) and _crosses(np.array([at, step]), grid, forbidden)
    ):
        return None
    return step


def band_lanes(
    zones: Zones,
    label: int,
    tr: np.ndarray,
    *,
    width_m: float,
    turnaround_m: float = 0.0,
    forbidden: np.ndarray | None = None,
) -> np.ndarray:
    """A zone's transects lengthened to the zone's ground their whole sweep crosses.

    The paper's transects end where their centre line leaves the zone (plus the turnaround). A
    sweep as wide as the lanes are apart also crosses the zone beside that line, where the
    zone's edge runs obliquely (at its rounded ends most): each transect is lengthened, never
    shortened, to the farthest cell of the zone nearer its line than any other transect's and
    within half ``width_m`` of it, plus ``turnaround_m``; a lengthening stops a cell short of the
    cells next to a ``forbidden`` cell, and of the grid's edge.

    Parameters
    ----------
    zones : Zones
    label : int
    tr : ndarray, shape (n, 2, 2), metres
        The zone's transects (:func:`~fm2plan.coverage.patterns.zigzag.zone_transects`).
    width_m, turnaround_m : float, metres
    forbidden : ndarray, shape (nx, ny), bool, optional

    Returns
    -------
    ndarray, shape (n, 2, 2), metres
    """
    g = zones.grid
    tr = np.asarray(tr, float)
    ii, jj = np.nonzero(zones.labels == label)
    if len(tr) == 0 or len(ii) == 0:
        return tr
    P = np.column_stack(g.ij_to_xy(ii, jj))
    a, b = tr[:, 0], tr[:, 1]
    L = np.linalg.norm(b - a, axis=1)
    u = (b - a) / np.maximum(L, 1e-9)[:, None]
    rel = P[None, :, :] - a[:, None, :]  # (n, m, 2)
    t = np.einsum("nmk,nk->nm", rel, u)
    d = np.abs(rel[..., 0] * u[:, None, 1] - rel[..., 1] * u[:, None, 0])
    near = np.argmin(d, axis=0)
    out = tr.copy()
    half = 0.5 * float(width_m) + 0.5 * g.cell
    near_forbidden = None
    if forbidden is not None and np.any(forbidden):
        from scipy.ndimage import binary_dilation

        # sampled lines can skip a cell they clip at its corner: keep off its neighbours too
        near_forbidden = binary_dilation(np.asarray(forbidden, bool))
    for k in range(len(tr)):
        mine = (near == k) & (d[k] <= half)
        if not mine.any() or L[k] <= 0:
            continue
        lo = min(0.0, float(t[k, mine].min()) - turnaround_m)
        hi = max(float(L[k]), float(t[k, mine].max()) + turnaround_m)
        lo = -_free_run(a[k], -u[k], -lo, g, near_forbidden)
        hi = L[k] + _free_run(b[k], u[k], hi - L[k], g, near_forbidden)
        out[k] = [a[k] + lo * u[k], a[k] + hi * u[k]]
    return out


def _free_run(p: np.ndarray, u: np.ndarray, length: float, grid, forbidden) -> float:
    """How far from ``p`` along ``u`` (at most ``length``) the line stays on the grid and off
    ``forbidden`` cells, a cell short of the first one that is not."""
    if length <= 0:
        return 0.0
    s = np.arange(0.25 * grid.cell, length + 0.25 * grid.cell, 0.25 * grid.cell)
    s = np.minimum(s, length)
    q = p[None, :] + s[:, None] * u[None, :]
    bad = ~grid.contains(q[:, 0], q[:, 1])
    if forbidden is not None and np.any(forbidden):
        i, j = grid.nearest_ij(q[:, 0], q[:, 1])
        bad |= np.asarray(forbidden, bool)[i, j]
    if not bad.any():
        return float(length)
    return float(max(0.0, s[int(np.argmax(bad))] - grid.cell))


@dataclass(frozen=True)
class _Piece:
    """The ground of one zone between two density levels, flown as one boustrophedon of units."""

    label: int
    level: int  # 0: the densest ground
    units: list[np.ndarray]  # (m, 2) metres each, in lane order: a lane's segment, or a strip's pass
    p: np.ndarray  # (n,) probability of each unit's ground


def level_pieces(
    zones: Zones,
    labels: list[int],
    trs: list[np.ndarray],
    prob: np.ndarray,
    *,
    levels: tuple[float, ...] = LEVELS,
    overrun_m: float = 0.0,
    pass_width_m: float | None = None,
    forbidden: np.ndarray | None = None,
) -> list[_Piece]:
    """The zones' lanes cut at density levels into pieces (module Notes, "Density levels").

    Parameters
    ----------
    zones : Zones
    labels : list of int
    trs : list of ndarray, shape (n, 2, 2), metres
        Each zone's transects (:func:`~fm2plan.coverage.patterns.zigzag.zone_transects`).
    prob : ndarray, shape (nx, ny), float64
    levels : tuple of float in (0, 1)
        Shares of the zones' probability held by the cells above each density level.
    overrun_m : float, metres, >= 0
        A segment cut inside its lane runs on this far past the cut.
    pass_width_m : float, metres, optional
        The width one pass sweeps (the lane spacing): consecutive cut segments of a side no
        longer than it (and two overruns) are one strip, flown in one pass along it, run on
        half the width past the first and last, instead of one lane each. The pass runs half
        the width out from the cut, where the segment is that long (its sweep reaching past
        the zone's edge by what the segment is shorter than the width), else at the lane's end.
        None: no strips.
    forbidden : ndarray, shape (nx, ny), bool, optional
        A strip whose pass would cross these cells or their neighbours is flown lane by lane.

    Returns
    -------
    list of _Piece
        Per zone, the piece of its densest level first, then per further level the ground on
        the lanes' first side of the level before and on their second side; the segments'
        sample points partition every lane, so all pieces together fly every lane once (each
        cut overrun twice).
    """
    g = zones.grid
    levels = tuple(float(x) for x in levels)
    if any(not (0.0 < x < 1.0) for x in levels) or list(levels) != sorted(set(levels)):
        raise InputError(f"levels must increase inside (0, 1), got {levels!r}", "levels")
    inside = np.isin(zones.labels, labels) & (prob > 0)
    d = np.sort(prob[inside])[::-1]
    thr = []
    if d.size and levels:
        cum = np.cumsum(d) / d.sum()
        thr = [float(d[min(int(np.searchsorted(cum, x)), d.size - 1)]) for x in levels]
    nlev = len(thr) + 1
    near_forbidden = None
    if forbidden is not None and np.any(forbidden):
        from scipy.ndimage import binary_dilation

        # a strip's sampled pass can skip a cell it clips at its corner: its neighbours count too
        near_forbidden = binary_dilation(np.asarray(forbidden, bool))
    out: list[_Piece] = []
    for lab, tr in zip(labels, trs):
        samples = [_samples(a, b, g.cell) for a, b in tr]
        pts = np.vstack(samples)
        first = np.concatenate([[0], np.cumsum([len(q) for q in samples])])
        ii, jj = np.nonzero(zones.labels == lab)
        X, Y = g.ij_to_xy(ii, jj)
        _, near = cKDTree(pts).query(np.column_stack([X, Y]))
        mass = np.bincount(near, weights=prob[ii, jj], minlength=len(pts))
        peak = np.zeros(len(pts))
        np.maximum.at(peak, near, prob[ii, jj])
        # per lane and level: the hull [lo, hi] of its samples at or above the level (nested)
        hull = np.full((len(tr), nlev, 2), -1, np.int64)
        for k in range(len(tr)):
            pk = peak[first[k] : first[k + 1]]
            m = len(pk)
            prev = None
            for lv in range(nlev):
                if lv < len(thr):
                    on = np.flatnonzero(pk >= thr[lv])
                    h = (int(on[0]), int(on[-1])) if on.size else None
                else:
                    h = (0, m - 1)
                if prev is not None:
                    h = prev if h is None else (min(h[0], prev[0]), max(h[1], prev[1]))
                if h is not None:
                    hull[k, lv] = h
                prev = h
        for lv in range(nlev):
            inner_lanes = np.flatnonzero(hull[:, lv - 1, 0] >= 0) if lv else np.array([], int)
            mid = float(inner_lanes.mean()) if inner_lanes.size else np.inf
            sides: list[list[tuple[int, int, int]]] = [[], []]  # (lane, lo, hi) samples
            for k in range(len(tr)):
                lo, hi = hull[k, lv]
                if lo < 0:
                    continue
                if lv == 0 or hull[k, lv - 1, 0] < 0:
                    sides[0 if k < mid else 1].append((k, int(lo), int(hi)))
                    continue
                plo, phi = hull[k, lv - 1]
                if lo < plo:
                    sides[0].append((k, int(lo), int(plo) - 1))
                if phi < hi:
                    sides[1].append((k, int(phi) + 1, int(hi)))
            for si, side in enumerate(sides):
                if not side:
                    continue
                segs, p, cut = [], [], []
                for k, lo, hi in side:
                    segs.append(_cut(tr[k], samples[k], lo, hi, overrun_m))
                    p.append(float(mass[first[k] + lo : first[k] + hi + 1].sum()))
                    cut.append(lv > 0 and hull[k, lv - 1, 0] >= 0)
                units, up = _strips(
                    segs, p, [k for k, _, _ in side], cut, si, pass_width_m, overrun_m, g, near_forbidden
                )
                out.append(_Piece(int(lab), lv, units, np.array(up)))
    return out


def _strips(segs, p, lanes, cut, side, width, overrun, grid, forbidden):
    """Runs of two or more consecutive lanes' cut segments no longer than ``width`` (besides
    their overrun past the cut and the turnaround past the zone, ``overrun`` each) as one pass
    each (:func:`level_pieces`); the other segments as they are. ``side`` 0: the segments end at
    their cut, 1: they start there."""
    units, up = [], []
    n = len(segs)
    short = [
        width is not None and c and float(np.linalg.norm(s[1] - s[0])) <= width + 2.0 * overrun
        for s, c in zip(segs, cut)
    ]
    k = 0
    while k < n:
        e = k
        while e + 1 < n and short[k] and short[e + 1] and lanes[e + 1] == lanes[e] + 1:
            e += 1
        strip = None
        if e > k:
            strip = _strip_pass([segs[j] for j in range(k, e + 1)], side, float(width), overrun)
            if forbidden is not None and _crosses(strip, grid, forbidden):
                strip = None
        if strip is not None:
            units.append(strip)
            up.append(float(sum(p[k : e + 1])))
        else:
            for j in range(k, e + 1):
                units.append(np.asarray(segs[j], float))
                up.append(float(p[j]))
        k = e + 1
    return units, up


def _strip_pass(segs, side: int, width: float, overrun: float) -> np.ndarray:
    """The pass along a strip of cut segments: through the point half ``width`` out from each
    cut (at most the segment's outer end), run on half ``width`` past the first and last."""
    mids = []
    for sg in segs:
        a, b = np.asarray(sg, float)
        inner, outer = (b, a) if side == 0 else (a, b)
        L = float(np.linalg.norm(outer - inner))
        u = (outer - inner) / max(L, 1e-9)
        c = inner + min(overrun, L) * u  # the cut itself
        mids.append(c + min(0.5 * width, max(L - min(overrun, L), 0.0)) * u)
    mids = np.array(mids)
    h = 0.5 * width
    d0 = mids[0] - mids[1]
    d1 = mids[-1] - mids[-2]
    head = mids[0] + h * d0 / max(float(np.linalg.norm(d0)), 1e-9)
    tail = mids[-1] + h * d1 / max(float(np.linalg.norm(d1)), 1e-9)
    return np.vstack([head, mids, tail])


def _crosses(line: np.ndarray, grid, forbidden: np.ndarray) -> bool:
    """Whether the polyline passes over a ``forbidden`` cell (or off the grid)."""
    pts = np.vstack([_samples(a, b, grid.cell) for a, b in zip(line[:-1], line[1:])])
    if not np.all(grid.contains(pts[:, 0], pts[:, 1])):
        return True
    i, j = grid.nearest_ij(pts[:, 0], pts[:, 1])
    return bool(np.asarray(forbidden, bool)[i, j].any())


def _cut(lane: np.ndarray, q: np.ndarray, lo: int, hi: int, overrun: float) -> np.ndarray:
    """The part of ``lane`` (2, 2) its samples ``q`` ``lo..hi`` stand for: from half-way to the
    sample before ``lo`` to half-way to the one after ``hi`` (the lane's ends at its first and
    last sample), run on ``overrun`` past a cut inside the lane; shape (2, 2)."""
    a, b = lane
    L = float(np.linalg.norm(b - a))
    if L <= 0:
        return lane.copy()
    s = np.linalg.norm(q - a, axis=1)
    m = len(q)
    s0 = 0.0 if lo == 0 else max(0.0, 0.5 * (s[lo - 1] + s[lo]) - overrun)
    s1 = L if hi == m - 1 else min(L, 0.5 * (s[hi] + s[hi + 1]) + overrun)
    u = (b - a) / L
    return np.array([a + s0 * u, a + s1 * u])


def _samples(a: np.ndarray, b: np.ndarray, step: float) -> np.ndarray:
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / (0.5 * step))) + 1)
    f = np.linspace(0.0, 1.0, n)[:, None]
    return a[None, :] + f * (b - a)[None, :]


def _fly(units: list[np.ndarray], order: list[int], side: int, lane_p: np.ndarray, timer=None) -> _Way:
    """The units ``order`` of one piece flown in turn, the first entered at end ``side``, each
    next one at its end nearest the previous exit; with ``timer`` its costs are seconds."""
    verts, kinds, weighted, s = [], [], 0.0, 0.0
    prev = None
    ends = []
    for m, k in enumerate(order):
        u = units[k]
        if m == 0:
            if side:
                u = u[::-1]
        elif np.linalg.norm(u[-1] - prev) < np.linalg.norm(u[0] - prev):
            u = u[::-1]
        if prev is not None:
            s += float(np.linalg.norm(u[0] - prev))
        lane = path_length(u)
        weighted += lane_p[k] * (s + 0.5 * lane)
        s += lane
        ends.append((len(verts), len(verts) + len(u) - 1))
        verts += list(u)
        kinds += [TRANSECT] * (len(u) - 1) + [TRANSIT]
        prev = u[-1]
    v = np.array(verts)
    kinds = np.array(kinds, np.int8)
    if timer is None:
        return _Way(verts=v, kinds=kinds, weighted=weighted, length=path_length(v))
    t = np.asarray(timer.vertex_times(v), float)
    mid = np.array([0.5 * (t[i] + t[j]) for i, j in ends])
    return _Way(verts=v, kinds=kinds, weighted=float(np.dot(lane_p[order], mid)), length=float(t[-1]))


def _ways(
    units: list[np.ndarray], lane_p: np.ndarray, timer=None, start_lanes: int = START_LANES
) -> list[_Way]:
    """The paper's four ways, then from each of the ``start_lanes`` densest inner units out to
    either end and back to the other (module docstring)."""
    n = len(units)
    fwd, rev = list(range(n)), list(range(n - 1, -1, -1))
    out = [_fly(units, o, side, lane_p, timer) for o in (fwd, rev) for side in (0, 1)]
    inner = [int(k) for k in np.argsort(-lane_p, kind="stable") if 0 < k < n - 1][:start_lanes]
    for j in inner:
        up = list(range(j, n)) + list(range(j - 1, -1, -1))
        down = list(range(j, -1, -1)) + list(range(j + 1, n))
        out += [_fly(units, o, side, lane_p, timer) for o in (up, down) for side in (0, 1)]
    return out


# ---------------------------------------------------------------------------------- order


def _order(
    ways: list[list[_Way]], pz: np.ndarray, level: np.ndarray, start, timer=None, blocked=None
) -> list[tuple[int, int]]:
    """The (piece, way) sequence: level by level, densest first, each level's pieces in the order
    of least expected detection distance (or time with ``timer``, module Notes) from where the
    level before ended."""
    seq: list[tuple[int, int]] = []
    at = start
    for lv in np.unique(level):
        idx = np.flatnonzero(level == lv)
        later = float(pz[level > lv].sum())
        part = _order_set(ways, idx, pz, later, at, timer, blocked)
        seq += part
        z, v = part[-1]
        at = ways[z][v].verts[-1]
    return seq


def _order_set(ways, idx: np.ndarray, pz: np.ndarray, later: float, start, timer, blocked=None):
    """:func:`_order` of the pieces ``idx`` alone, ``later``: the probability of the pieces
    flown after them (it weighs every leg the same)."""
    k = len(idx)
    V = max(len(ways[i]) for i in idx)
    inner = np.zeros((k, V))
    cterm = np.full((k, V), np.inf)  # a piece with fewer ways: the missing ones never chosen
    entry = np.zeros((k, V, 2))
    exit_ = np.zeros((k, V, 2))
    for z, i in enumerate(idx):
        for v, w in enumerate(ways[i]):
            inner[z, v] = w.length
            cterm[z, v] = w.weighted
            entry[z, v] = w.verts[0]
            exit_[z, v] = w.verts[-1]
    hop = np.linalg.norm(exit_[:, :, None, None, :] - entry[None, None, :, :, :], axis=-1)
    first = np.zeros((k, V)) if start is None else np.linalg.norm(entry - start, axis=-1)
    if timer is not None:  # seconds per metre of each transit, from one timed line per pair
        hop = hop * _pace(timer, exit_[:, 0], entry[:, 0])[:, None, :, None]
        if start is not None:
            first = first * _pace(timer, np.asarray(start, float)[None], entry[:, 0])[0][:, None]
    if blocked is not None:  # a transit across a no-fly zone is flown around it
        for z in range(k):
            if start is not None and _crosses(np.array([np.asarray(start, float), entry[z, 0]]), *blocked):
                first[z] *= DETOUR
            for z2 in range(k):
                if z != z2 and _crosses(np.array([exit_[z, 0], entry[z2, 0]]), *blocked):
                    hop[z, :, z2, :] *= DETOUR
    p = pz[idx]
    if k <= EXACT_MAX_PIECES:
        seq = _order_exact(inner, cterm, hop, first, p, later)
    else:
        seq = _order_greedy(inner, cterm, hop, first, p)
    return [(int(idx[z]), v) for z, v in seq]


def _pace(timer, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Seconds per metre of the straight line from each point of ``a`` (m, 2) to each of ``b``
    (k, 2), timed over the terrain, shape (m, k); a pair closer than a metre at the median pace."""
    out = np.full((len(a), len(b)), np.nan)
    for i, p in enumerate(a):
        for j, q in enumerate(b):
            d = float(np.linalg.norm(q - p))
            if d >= 1.0:
                out[i, j] = float(timer.seconds(np.array([p, q]))) / d
    fill = float(np.nanmedian(out)) if np.isfinite(out).any() else 1.0
    return np.where(np.isfinite(out), out, fill)


def _order_exact(inner, cterm, hop, first, pz, later: float = 0.0) -> list[tuple[int, int]]:
    """Held–Karp over (visited set, last piece, last way) of ``Σ legs ℓ R(visited) + c``."""
    k, V = inner.shape
    full = (1 << k) - 1
    masks = np.arange(1 << k)
    bits = (masks[:, None] >> np.arange(k)[None, :]) & 1
    rest = later + float(pz.sum()) - bits @ pz  # R(mask): the probability not yet entered
    rest = np.maximum(rest, 0.0)
    dp = np.full((1 << k, k, V), np.inf)
    arg = np.full((1 << k, k, V, 2), -1, np.int64)
    for z in range(k):
        dp[1 << z, z] = first[z] * (later + float(pz.sum())) + inner[z] * rest[1 << z] + cterm[z]
    for mask in range(1, full + 1):
        cur = dp[mask]
        if not np.isfinite(cur).any():
            continue
        cand = cur[:, :, None, None] + hop * rest[mask]  # (k, V, k, V)
        flat = cand.reshape(k * V, k, V)
        best = flat.argmin(axis=0)
        val = flat.min(axis=0)
        for z2 in range(k):
            if mask >> z2 & 1:
                continue
            m2 = mask | (1 << z2)
            tot = val[z2] + inner[z2] * rest[m2] + cterm[z2]
            better = tot < dp[m2, z2]
            if np.any(better):
                dp[m2, z2] = np.where(better, tot, dp[m2, z2])
                bz, bv = np.divmod(best[z2], V)
                arg[m2, z2, better, 0] = bz[better]
                arg[m2, z2, better, 1] = bv[better]
    return held_karp_sequence(dp, arg, full)


def _order_greedy(inner, cterm, hop, first, pz) -> list[tuple[int, int]]:
    """Blackwell's rule with the transit: from where the flight is, the (zone, way) of largest
    ``p_z / (hop + inner)``."""
    k, V = inner.shape
    left = set(range(k))
    seq: list[tuple[int, int]] = []
    cost = first
    while left:
        best, pick = -np.inf, None
        for z in sorted(left):
            c = np.where(np.isfinite(cterm[z]), cost[z] + inner[z], np.inf)
            v = int(np.argmin(c))
            ratio = pz[z] / max(float(c[v]), 1e-9)
            if ratio > best:
                best, pick = ratio, (z, v)
        seq.append(pick)
        left.discard(pick[0])
        cost = hop[pick[0], pick[1]]
    return seq
