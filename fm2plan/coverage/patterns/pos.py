"""The ``pos`` pattern: the zones' lanes flown in the order that finds the target soonest.

The lanes are the paper's transects (:func:`fm2plan.coverage.patterns.zigzag.zone_transects`),
at the spacing the caller gives (under ``coverage.pattern: pos`` the formation's whole width,
:func:`fm2plan.mission.sensing.route_spacing_of`). What changes is the order: the zones, the way
each one is flown and where in it the flight starts are chosen for the least **expected time to
detection** (the area under 1 - POS(t)), the transit from the launch point and between the
zones included, instead of the least length.

Each lane carries the probability of the cells nearest to it in its zone (``prob``). A zone can
be flown in ``4 + 4 J`` ways: the paper's four (from either end of the axis, entered on either
side), and for each of ``J`` start lanes (the zone's densest lanes) a sweep from there to one end
of the zone and back from the lane before it to the other end (its density peak found first, for
one more link across the part already flown).

Notes
-----
With ``p_z`` the probability of zone ``z``, the expected time to detection of an order is
``E = Σ_z p_z T_z + c_z``, with ``T_z`` the flight distance at which zone ``z`` is entered and
``c_z = Σ_lanes p_lane d_lane`` (``d_lane``: distance from the zone's entry to the lane's middle)
for the way it is flown. Written leg by leg, a leg of length ``ℓ`` flown while the zones not yet
entered hold ``R`` costs ``ℓ R``; ``R`` depends only on the set of zones already visited, so the
order is exact by dynamic programming over subsets (Held–Karp with the weights of the
deliveryman problem) for up to :data:`EXACT_MAX_ZONES` zones, greedy on Blackwell's ratio
``p_z / (hop + inner)`` beyond. Without transits this is Smith's (and Blackwell's) rule: zones in
decreasing ``p q / cost``. The costs are seconds of flight over the terrain when a
``path_timer`` is given (the planner's one time model: the climbs and descents of a mountain
count), else lengths.

References
----------
D. Blackwell, "Notes on Sequential Search", 1962 (the ratio ``p q / c``); L. D. Stone, *Theory of
Optimal Search*, 1975, ch. 2 and 4.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from fm2plan.core.geometry import path_length
from fm2plan.core.model import TRANSECT, TRANSIT, Path2D, Zones
from fm2plan.coverage.patterns.zigzag import held_karp_sequence, join_route, zone_transects
from fm2plan.errors import InputError

log = logging.getLogger(__name__)

__all__ = ["EXACT_MAX_ZONES", "START_LANES", "expected_detection_m", "pos_route"]

EXACT_MAX_ZONES = 8  # exact order up to this many zones, greedy on Blackwell's ratio beyond
START_LANES = 2  # J: the densest lanes tried as a zone's first lane (besides its two ends)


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
) -> Path2D:
    """The zones' lanes in the order of least expected time to detection (module Notes).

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
    forbidden : ndarray, shape (nx, ny), bool, optional
        As for :func:`fm2plan.coverage.patterns.zigzag.zigzag`.
    path_timer : object with ``vertex_times(xy)`` and ``seconds(xy)``, optional
        The flight time of polylines over the terrain
        (:class:`fm2plan.flight.time_model.TimeModel`): the ways and the lanes' middles are timed
        with it, and each transit as its straight length times the ratio of time to length of
        the straight line between the two zones' (or the start's and the zone's) entry points.
        Without it every cost is a length (the one cruise speed).
    start_lanes : int, >= 0
        How many of a zone's densest lanes are tried as its first lane (0: the paper's four
        ways only).

    Returns
    -------
    Path2D
        Tagged as :func:`~fm2plan.coverage.patterns.zigzag.zigzag` tags its path.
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
    prob = np.asarray(prob, float)
    if prob.shape != zones.labels.shape:
        raise InputError(f"probability grid {prob.shape} is not the zones' {zones.labels.shape}", "prob")
    labels, trs = zone_transects(zones, spacing, turnaround_m=turnaround, forbidden=forbidden)
    lane_p = [_lane_mass(zones, lab, tr, prob) for lab, tr in zip(labels, trs)]
    total = float(sum(p.sum() for p in lane_p))
    if not total > 0:  # nothing to find: every lane weighs the same
        lane_p = [np.ones(len(tr)) for tr in trs]
        total = float(sum(len(tr) for tr in trs))
    lane_p = [p / total for p in lane_p]
    ways = [_ways(tr, p, path_timer, int(start_lanes)) for tr, p in zip(trs, lane_p)]
    pz = np.array([p.sum() for p in lane_p])
    seq = _order(ways, pz, start, path_timer)
    log.info(
        "pos: %d zone(s) in the order %s (zone probabilities %s)",
        len(seq),
        [labels[z] for z, _ in seq],
        ", ".join(f"{pz[z]:.3f}" for z, _ in seq),
    )
    pieces = [(ways[z][v].verts, ways[z][v].kinds) for z, v in seq]
    return join_route(
        pieces, [labels[z] for z, _ in seq], zones.grid, spacing, forbidden, turnaround=turnaround
    )


def expected_detection_m(path: Path2D, prob: np.ndarray, grid, start_xy=None) -> float:
    """Distance flown until detection, expected over the zones' probability (what the order
    minimises; a test hook): each zone cell is found when the transect nearest to it (its lane)
    is flown half-way. Metres, the probability normalised over the cells the lanes reach."""
    xy = np.asarray(path.xy, float)
    seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    s0 = np.concatenate([[0.0], np.cumsum(seg)])
    lanes = np.flatnonzero(path.kind[:-1] == TRANSECT)
    if start_xy is not None:
        s0 = s0 + float(np.linalg.norm(xy[0] - np.asarray(start_xy, float)))
    mids, at = [], []
    for i in lanes:
        mids.append(_samples(xy[i], xy[i + 1], grid.cell))
        at.append(np.full(len(mids[-1]), s0[i] + 0.5 * seg[i]))
    tree = cKDTree(np.vstack(mids))
    when = np.concatenate(at)
    ii, jj = np.nonzero(prob > 0)
    X, Y = grid.ij_to_xy(ii, jj)
    _, k = tree.query(np.column_stack([X, Y]))
    p = prob[ii, jj]
    return float((p * when[k]).sum() / p.sum())


# ---------------------------------------------------------------------------------- lanes


def _samples(a: np.ndarray, b: np.ndarray, step: float) -> np.ndarray:
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / (0.5 * step))) + 1)
    f = np.linspace(0.0, 1.0, n)[:, None]
    return a[None, :] + f * (b - a)[None, :]


def _lane_mass(zones: Zones, label: int, tr: np.ndarray, prob: np.ndarray) -> np.ndarray:
    """Probability of each transect's lane: the zone's cells nearest to it, shape (n,)."""
    g = zones.grid
    ii, jj = np.nonzero(zones.labels == label)
    pts, owner = [], []
    for k, (a, b) in enumerate(tr):
        q = _samples(a, b, g.cell)
        pts.append(q)
        owner.append(np.full(len(q), k))
    tree = cKDTree(np.vstack(pts))
    X, Y = g.ij_to_xy(ii, jj)
    _, near = tree.query(np.column_stack([X, Y]))
    return np.bincount(np.concatenate(owner)[near], weights=prob[ii, jj], minlength=len(tr))


def _fly(tr: np.ndarray, order: list[int], side: int, lane_p: np.ndarray, timer=None) -> _Way:
    """The lanes ``order`` of one zone flown in turn, the first entered at end ``side``, each next
    one at its end nearest the previous exit; with ``timer`` its costs are seconds."""
    verts, weighted, s = [], 0.0, 0.0
    prev = None
    for m, k in enumerate(order):
        a, b = tr[k]
        if m == 0:
            if side:
                a, b = b, a
        elif np.linalg.norm(b - prev) < np.linalg.norm(a - prev):
            a, b = b, a
        if prev is not None:
            s += float(np.linalg.norm(a - prev))
        lane = float(np.linalg.norm(b - a))
        weighted += lane_p[k] * (s + 0.5 * lane)
        s += lane
        verts += [a, b]
        prev = b
    kinds = np.tile(np.array([TRANSECT, TRANSIT], np.int8), len(order))
    v = np.array(verts)
    if timer is None:
        return _Way(verts=v, kinds=kinds, weighted=weighted, length=path_length(v))
    t = np.asarray(timer.vertex_times(v), float)
    mid = 0.5 * (t[0::2] + t[1::2])
    return _Way(verts=v, kinds=kinds, weighted=float(np.dot(lane_p[order], mid)), length=float(t[-1]))


def _ways(tr: np.ndarray, lane_p: np.ndarray, timer=None, start_lanes: int = START_LANES) -> list[_Way]:
    """The paper's four ways, then from each of the ``start_lanes`` densest inner lanes out to
    either end and back to the other (module docstring)."""
    n = len(tr)
    fwd, rev = list(range(n)), list(range(n - 1, -1, -1))
    out = [_fly(tr, o, side, lane_p, timer) for o in (fwd, rev) for side in (0, 1)]
    inner = [int(k) for k in np.argsort(-lane_p, kind="stable") if 0 < k < n - 1][:start_lanes]
    for j in inner:
        up = list(range(j, n)) + list(range(j - 1, -1, -1))
        down = list(range(j, -1, -1)) + list(range(j + 1, n))
        out += [_fly(tr, o, side, lane_p, timer) for o in (up, down) for side in (0, 1)]
    return out


# ---------------------------------------------------------------------------------- order


def _order(ways: list[list[_Way]], pz: np.ndarray, start, timer=None) -> list[tuple[int, int]]:
    """The (zone, way) sequence of least expected detection distance, or time with ``timer``
    (module Notes)."""
    k = len(ways)
    V = max(len(w) for w in ways)
    inner = np.zeros((k, V))
    cterm = np.full((k, V), np.inf)  # a zone with fewer ways: the missing ones never chosen
    entry = np.zeros((k, V, 2))
    exit_ = np.zeros((k, V, 2))
    for z, zw in enumerate(ways):
        for v, w in enumerate(zw):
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
    if k <= EXACT_MAX_ZONES:
        return _order_exact(inner, cterm, hop, first, pz)
    return _order_greedy(inner, cterm, hop, first, pz)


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


def _order_exact(inner, cterm, hop, first, pz) -> list[tuple[int, int]]:
    """Held–Karp over (visited set, last zone, last way) of ``Σ legs ℓ R(visited) + c``."""
    k, V = inner.shape
    full = (1 << k) - 1
    masks = np.arange(1 << k)
    bits = (masks[:, None] >> np.arange(k)[None, :]) & 1
    rest = 1.0 - bits @ pz  # R(mask): the probability of the zones not yet entered
    rest = np.maximum(rest, 0.0)
    dp = np.full((1 << k, k, V), np.inf)
    arg = np.full((1 << k, k, V, 2), -1, np.int64)
    for z in range(k):
        dp[1 << z, z] = first[z] * 1.0 + inner[z] * rest[1 << z] + cterm[z]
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
