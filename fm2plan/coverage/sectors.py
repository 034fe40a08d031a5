"""Several teams at once: the search zones split into sectors balanced on flight time (issue 13).

The zones of :func:`fm2plan.coverage.zones.skeleton` are split into ``K`` sectors, one per team.
The sectors **tile** the zones (every zone cell belongs to exactly one sector); a sector holds one
connected piece of every zone it flies (several whole disjoint zones, part of one, or the end of
one and the start of the next); and the split balances the teams' *estimated mission times*
(:func:`estimate_time_s`: the lanes, links and hops of the sector's own zigzag at cruise speed,
turns, transit from the team's launch site, sorties), not their areas. Every sector is a
:class:`~fm2plan.core.model.Zones` of its own, one zone (with its medial axis) per piece, that the
existing stages plan as a mission of its own (:func:`fm2plan.coverage.patterns.zigzag.zigzag` lays its
lanes perpendicular to the pieces' axes).

A tiling, not a strip between sectors
-------------------------------------
Zones are cut only *between two lanes of the one-team plan*: across the medial axis, half-way
between two of the zigzag's stations. A cut piece's axis is the parent axis over its lanes and on
past its cuts (:func:`split_sectors` Notes 6), so its own zigzag lays the same lanes at the same
stations as the one-team zigzag. The lanes of two neighbouring sectors are then parallel to
their cut, one lane spacing apart across it, and the union of the sectors' lanes is the one-team
plan's lanes: the union's coverage is the one-team coverage and nothing is flown twice. A strip
of ``gap_m`` removed along each cut would lose its probability instead. When ``gap_m`` (the
minimum separation plus the formation's width) exceeds the lane spacing, the lanes on either side
of a cut are closer than ``gap_m`` by
:func:`separation_strip_m`: the split still tiles (coverage first), says so in a warning, and
those lanes must then be flown at different times (or the lanes widened).
:func:`path_separation_m` measures the separation the sectors' paths keep.

This module imports numpy (scipy, shapely and the skeleton and zigzag stages lazily).
"""

from __future__ import annotations

import itertools
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from fm2plan.errors import InfeasibleError, InputError, MissionError
from fm2plan.core.geometry import arc_length, path_length, points_at
from fm2plan.core.model import TRANSECT, Path2D, Zone, Zones

log = logging.getLogger(__name__)

__all__ = ["PathTimer", "Sector", "balance", "equal_area_split", "estimate_time_s", "path_separation_m",
           "separation_strip_m", "split_sectors"]

_EXACT_ORDERS_MAX_ZONES = 5     # every zone order up to this many zones, nearest-neighbour beyond
_SUBSET_DP_MAX_TEAMS = 8        # teams with their own launch sites: exact assignment up to this
_SUBSET_DP_MAX_WORK = 2e8       # ... and up to this many cell updates (2^k k bins²)
_MAX_BINS = 600                 # lanes are grouped beyond this many (the partition is O(bins²))
_REL = 1e-9                     # relative tolerance on makespans
_AXIS_INSET = 0.25              # a cut piece's axis: this many lanes short at each end


@dataclass(frozen=True)
class Sector:
    """One team's share of the search zones.

    Parameters
    ----------
    team : int
        0-based team index (the index into ``launch_xy``).
    zones : Zones
        The sector as zones of their own on the same grid: ``labels`` (nx, ny) int32, 0 outside
        the sector, and one :class:`~fm2plan.core.model.Zone` per connected piece (part of an original
        zone, or a whole one) with its own medial axis, area, outline and POA.
    area_m2 : float
        Area of the sector, m².
    poa : float
        Probability of the sector: the share of the original zones' POA its cells hold (0..1).
    estimated_s : float
        The team's estimated mission time, seconds (:func:`estimate_time_s` of ``zones``).
    """

    team: int
    zones: Zones
    area_m2: float
    poa: float
    estimated_s: float


# ------------------------------------------------------------------------------- time estimate

class PathTimer(Protocol):
    """What times a polyline flown over the terrain: the flight layer's one time model
    (:class:`fm2plan.flight.time_model.TimeModel`) implements it, so the sectors are balanced
    on the time the flights take without coverage importing flight."""

    def seconds(self, xy: np.ndarray) -> float:
        """Time to fly the polyline ``xy`` (n, 2), seconds."""

@dataclass(frozen=True)
class _TimeModel:
    """The parameters of :func:`estimate_time_s`, validated once."""

    lane_m: float
    cruise_mps: float
    sortie_s: float | None = None
    turnaround_s: float = 0.0
    turn_s: float = 0.0
    lane_end_m: float = 0.0
    # times a polyline over the terrain (vertical rates included), when given: lanes and paths
    # are then measured by it (as the distance flown at cruise speed in that time)
    path_timer: PathTimer | None = None

    @classmethod
    def make(cls, lane_m, cruise_mps, sortie_s=None, turnaround_s=0.0, turn_s=0.0,
             lane_end_m=0.0, path_timer=None) -> _TimeModel:
        lane = float(lane_m)
        if not (math.isfinite(lane) and lane > 0):
            raise InputError(f"must be > 0, got {lane_m!r}", "coverage.spacing_m")
        v = float(cruise_mps)
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"must be > 0, got {cruise_mps!r}", "flight.cruise_speed_mps")
        if sortie_s is not None:
            sortie_s = float(sortie_s)
            if not (math.isfinite(sortie_s) and sortie_s > 0):
                raise InputError(f"must be > 0, got {sortie_s!r}", "flight.endurance_s")
        for name, val, where in (("turnaround_s", turnaround_s, "flight.turnaround_s"),
                                 ("turn_s", turn_s, "turn_s"),
                                 ("lane_end_m", lane_end_m, "coverage.turnaround_m")):
            if not (math.isfinite(float(val)) and float(val) >= 0):
                raise InputError(f"{name} must be >= 0, got {val!r}", where)
        return cls(lane, v, sortie_s, float(turnaround_s), float(turn_s), float(lane_end_m),
                   path_timer)

    def length_m(self, xy: np.ndarray) -> float:
        """A polyline's length, or with ``path_timer`` the distance flown at the cruise speed
        in the time it takes over the terrain."""
        if self.path_timer is None:
            return float(path_length(xy))
        return float(self.path_timer.seconds(np.asarray(xy, float))) * self.cruise_mps

    def time_s(self, survey_m, lanes, transit_m):
        """Mission time, seconds (vectorised): ``survey_m`` flown over the zones (lanes, links,
        hops), ``lanes`` turns, ``transit_m`` out to the zones and back (0 without a site)."""
        work = (np.asarray(survey_m, float) / self.cruise_mps
                + np.asarray(lanes, float) * self.turn_s)
        tr = np.asarray(transit_m, float) / self.cruise_mps
        if self.sortie_s is None:
            return work + tr
        cap = self.sortie_s - tr
        with np.errstate(divide="ignore", invalid="ignore"):
            n = np.where(cap > 0, np.ceil(work / np.where(cap > 0, cap, 1.0) - 1e-12), np.inf)
        ok = np.isfinite(n)
        n = np.where(ok, np.maximum(n, 1.0), 1.0)
        return np.where(ok, work + n * tr + (n - 1.0) * self.turnaround_s, np.inf)


def _survey_path(zones: Zones, model: _TimeModel) -> Path2D:
    """The zigzag the estimate measures: every zone of ``zones``, no start point (the transit
    out and back is symmetric in the path's direction), the lanes extended by ``lane_end_m``."""
    from fm2plan.coverage.patterns.zigzag import zigzag

    return zigzag(zones, spacing_m=model.lane_m, turnaround_m=model.lane_end_m)


def _path_time(path: Path2D, model: _TimeModel, launch_xy) -> float:
    lanes = int(np.count_nonzero(path.kind[:-1] == TRANSECT))
    transit = 0.0
    if launch_xy is not None:
        p = np.asarray(launch_xy, float)
        transit = float(np.hypot(*(path.xy[0] - p)) + np.hypot(*(path.xy[-1] - p)))
    return float(model.time_s(model.length_m(path.xy), lanes, transit))


def estimate_time_s(zones: Zones, *, lane_m: float, cruise_mps: float,
                    launch_xy: tuple[float, float] | None = None, sortie_s: float | None = None,
                    turnaround_s: float = 0.0, turn_s: float = 0.0,
                    lane_end_m: float = 0.0, path_timer=None) -> float:
    """Estimated mission time of one team flying every zone of ``zones``.

    Parameters
    ----------
    zones : Zones
        The team's zones (a :class:`Sector`'s ``zones``, or a whole mission's), with axes.
    lane_m : float, metres
        Lane spacing (``coverage.spacing_m``).
    cruise_mps : float, m/s
        Survey and transit speed.
    launch_xy : (float, float), metres, optional
        The team's launch site in the planning frame; None: the plan starts and ends in the air
        at the zones (no transit).
    sortie_s : float, seconds, optional
        Airborne time one sortie may last (endurance less reserve); None: one flight.
    turnaround_s : float, seconds
        Ground time between two sorties (battery swap).
    turn_s : float, seconds
        Extra time per lane for its turn (the slowing down a multirotor needs), on top of the
        link's length at cruise speed.
    lane_end_m : float, metres
        The zigzag's turnaround (``coverage.turnaround_m``): lanes flown this far past the zone.
    path_timer : PathTimer, optional
        Times the lanes and the path over the terrain (vertical rates included); they are then
        measured as the distance flown at ``cruise_mps`` in that time. None: their lengths.

    Returns
    -------
    float, seconds.

    Raises
    ------
    InputError
        A non-positive lane spacing or speed, a negative time or length, no zone with a lane.

    Notes
    -----
    1. Survey: the length ``S`` of the zones' own zigzag (:func:`fm2plan.coverage.patterns.zigzag.zigzag`
       at ``lane_m`` with ``lane_end_m``): its ``n`` lanes (about ``area / lane_m`` in all, plus
       the extensions), the links between them (about ``lane_m`` each) and the hops between
       zones, in the zigzag's order of least length. Work ``W = S / cruise + n turn_s``.
    2. Transit ``τ``: from the launch site to the zigzag's first point and back from its last,
       at cruise speed (0 without a site; the same in either direction of the path).
    3. One flight: ``T = W + τ``. Sorties of ``sortie_s``: each flies out and back (``τ``)
       and surveys ``sortie_s - τ`` (inf when that is not positive), so
       ``m = ceil(W / (sortie_s - τ))`` sorties and ``T = W + m τ + (m - 1) turnaround_s``.

    Ground speed changes (climbs, turns slowed by the envelope) and the smoothing are not
    modelled: the estimate ranks and balances sectors, the timing stage times them.
    """
    model = _TimeModel.make(lane_m, cruise_mps, sortie_s, turnaround_s, turn_s, lane_end_m,
                            path_timer)
    return _path_time(_survey_path(zones, model), model, launch_xy)


def balance(sectors: Sequence[Sector]) -> float:
    """Longest over shortest estimated team time (1 is perfect; inf if a team has none)."""
    t = np.array([s.estimated_s for s in sectors], float)
    if len(t) == 0:
        raise ValueError("no sector")
    lo = float(t.min())
    return float(t.max()) / lo if lo > 0 else math.inf


def separation_strip_m(gap_m: float, lane_m: float) -> float:
    """How much closer than ``gap_m`` the lanes of two neighbouring sectors are, metres.

    Neighbouring sectors of :func:`split_sectors` fly their lanes next to a shared cut one lane
    spacing apart; a strip this wide between them would be needed to keep ``gap_m`` (0 when
    ``lane_m >= gap_m``: the tiling keeps the gap by itself).
    """
    return max(0.0, float(gap_m) - float(lane_m))


def path_separation_m(paths, *, lanes_only: bool = False) -> float:
    """Least distance between the ground tracks of different teams, metres.

    Parameters
    ----------
    paths : sequence of Path2D or array_like (n, 2)
        One ground track per team (e.g. each sector's zigzag).
    lanes_only : bool
        Measure between the lanes (``TRANSECT`` segments of Path2D tracks) only, not the links
        and hops between them.

    Returns
    -------
    float, metres (inf for fewer than two tracks).
    """
    import shapely

    geoms = []
    for p in paths:
        xy = np.asarray(getattr(p, "xy", p), float)[:, :2]
        if lanes_only and isinstance(p, Path2D):
            seg = np.flatnonzero(p.kind[:-1] == TRANSECT)
            geoms.append(shapely.MultiLineString([xy[i:i + 2] for i in seg]))
        else:
            geoms.append(shapely.LineString(xy) if len(xy) > 1 else shapely.Point(xy[0]))
    best = math.inf
    for a, b in itertools.combinations(range(len(geoms)), 2):
        best = min(best, float(shapely.distance(geoms[a], geoms[b])))
    return best


# ------------------------------------------------------------------------------ the lane slots

def _cell_xy(zones: Zones, mask: np.ndarray) -> np.ndarray:
    ii, jj = np.nonzero(mask)
    x, y = zones.grid.ij_to_xy(ii, jj)
    return np.column_stack([x, y])


def _boundary_xy(zones: Zones, mask: np.ndarray) -> np.ndarray:
    """Centres of a mask's edge cells (the least distance to it is reached there)."""
    from scipy.ndimage import binary_erosion

    edge = mask & ~binary_erosion(mask, border_value=0)
    return _cell_xy(zones, edge if edge.any() else mask)


def _min_dist(a: np.ndarray, b: np.ndarray) -> float:
    from scipy.spatial import cKDTree

    if len(a) == 0 or len(b) == 0:
        return math.inf
    d, _ = cKDTree(b).query(a, k=1)
    return float(d.min())


def _project(axis: np.ndarray, xy: np.ndarray, step_m: float) -> np.ndarray:
    """Arc length along an axis of the nearest point to each of ``xy`` (metres from the axis
    start, within ``step_m / 2``), the axis continued straight past both ends (negative before
    it, beyond its length after it); a closed axis is not continued.

    The skeleton ends every open axis with a straight segment along its end tangent: that is
    the continuation. The axis is resampled every ``step_m`` and each point takes the arc length
    of its nearest sample (``scipy.spatial.cKDTree``)."""
    from scipy.spatial import cKDTree

    from fm2plan.core.geometry import resample

    axis = np.asarray(axis, float)
    if len(xy) == 0 or path_length(axis) <= 0:
        return np.zeros(len(xy))
    reach = 0.0
    if not _closed(axis):
        reach = float(np.hypot(*np.ptp(np.vstack([xy, axis]), axis=0))) + step_m
        u0 = axis[0] - axis[1]
        u1 = axis[-1] - axis[-2]
        axis = np.vstack([axis[0] + reach * u0 / max(np.linalg.norm(u0), 1e-12), axis,
                          axis[-1] + reach * u1 / max(np.linalg.norm(u1), 1e-12)])
    dense = resample(axis, step_m)
    s = arc_length(dense)
    _, nearest = cKDTree(dense).query(xy, k=1)
    return s[nearest] - reach


def _closed(axis: np.ndarray) -> bool:
    return len(axis) > 2 and bool(np.allclose(axis[0], axis[-1]))


@dataclass
class _ZoneSlots:
    """One zone cut into lane slots (split Notes 1): slot ``m`` holds the ``m``-th lane of the
    one-team zigzag along the axis and the cells whose projection on the axis is nearer its
    station than any other's."""

    zone: Zone
    mask: np.ndarray          # (nx, ny) bool
    ii: np.ndarray            # (c,) cell indices
    jj: np.ndarray
    t: np.ndarray             # (c,) arc length of each cell's projection on the axis, metres
    slot: np.ndarray          # (c,) slot of each cell
    bounds: np.ndarray        # (n + 1,) slot boundaries along the axis, metres
    lane_len: np.ndarray      # (n,) lane length (with the turnaround extensions), metres
    link: np.ndarray          # (n - 1,) link from lane m to lane m + 1, metres
    ends: np.ndarray          # (n, 2, 2) both ends of each lane, metres
    area: np.ndarray          # (n,) m²
    mass: float               # probability mass of the zone's cells
    edge_xy: np.ndarray       # centres of the zone's edge cells

    @property
    def n(self) -> int:
        return len(self.lane_len)

    @property
    def closed(self) -> bool:
        return _closed(np.asarray(self.zone.axis))


def _zone_slots(zones: Zones, prob: np.ndarray, zone: Zone, model: _TimeModel) -> _ZoneSlots:
    one = Zones(grid=zones.grid, labels=zones.labels, level=zones.level, zones=[zone])
    mask = zones.labels == zone.label
    ii, jj = np.nonzero(mask)
    xy = _cell_xy(zones, mask)
    axis = np.asarray(zone.axis, float)
    t = _project(axis, xy, 0.25 * zones.grid.cell)
    try:
        path = _survey_path(one, model)
        seg = np.flatnonzero(path.kind[:-1] == TRANSECT)
        ends = np.stack([path.xy[seg], path.xy[seg + 1]], axis=1)          # (n, 2, 2)
    except InputError:                  # no lane at all (a sliver): one empty lane at its middle
        c = xy.mean(axis=0)
        ends = np.array([[c, c]])
    station = _project(axis, ends.mean(axis=1), 0.25 * zones.grid.cell)
    order = np.argsort(station, kind="stable")
    ends, station = ends[order], station[order]
    n = len(ends)
    mid = 0.5 * (station[1:] + station[:-1])
    w0 = station[1] - station[0] if n > 1 else model.lane_m
    w1 = station[-1] - station[-2] if n > 1 else model.lane_m
    bounds = np.concatenate([[station[0] - 0.5 * w0], mid, [station[-1] + 0.5 * w1]])
    slot = np.searchsorted(mid, t, side="right")
    # links: consecutive lanes are joined at their nearest ends (the zigzag's alternation)
    link = np.linalg.norm(ends[1:, :, None, :] - ends[:-1, None, :, :], axis=-1).min(axis=(1, 2))
    return _ZoneSlots(zone=zone, mask=mask, ii=ii, jj=jj, t=t, slot=slot, bounds=bounds,
                      lane_len=(np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)
                                if model.path_timer is None
                                else np.array([model.length_m(e) for e in ends])), link=link,
                      ends=ends,
                      area=np.bincount(slot, minlength=n).astype(float) * zones.grid.cell_area,
                      mass=float(prob[ii, jj].sum()), edge_xy=_boundary_xy(zones, mask))


def _check_k(k, n_lanes: int | None) -> int:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
        raise MissionError(f"must be a whole number of teams, got {k!r}", "teams.count")
    k = int(k)
    if k < 1:
        raise MissionError(f"must be >= 1, got {k}", "teams.count")
    if n_lanes is not None and k > n_lanes:
        raise MissionError(f"{k} teams but the zones hold only {n_lanes} lane(s) at this "
                           "spacing: a sector needs at least one", "teams.count")
    return k


def _check_launch(launch_xy, k: int) -> list:
    if launch_xy is None:
        return [None] * k
    sites = list(launch_xy)
    if len(sites) != k:
        raise MissionError(f"{len(sites)} launch site(s) for {k} teams: give one per team "
                           "(None for a team that starts in the air)", "teams.launch")
    out = []
    for p in sites:
        if p is None:
            out.append(None)
            continue
        q = np.asarray(p, float).reshape(-1)
        if q.shape != (2,) or not np.all(np.isfinite(q)):
            raise MissionError(f"a launch site must be a finite (x, y) point, got {p!r}",
                               "teams.launch")
        out.append((float(q[0]), float(q[1])))
    return out


def _check_inputs(zones: Zones, prob) -> np.ndarray:
    prob = np.asarray(prob, float)
    if prob.shape != zones.grid.shape:
        raise InputError(f"prob has shape {prob.shape}, the grid {zones.grid.shape}", "sectors")
    if not zones.zones:
        raise InputError("no zone to split", "sectors")
    return prob


def _zone_dist(slots: list[_ZoneSlots]) -> np.ndarray:
    Z = len(slots)
    d = np.zeros((Z, Z))
    for a, b in itertools.combinations(range(Z), 2):
        d[a, b] = d[b, a] = _min_dist(slots[a].edge_xy, slots[b].edge_xy)
    return d


# ---------------------------------------------------------------------------------- the chain

def _zone_orders(dist: np.ndarray) -> list[tuple[int, ...]]:
    """Zone orders to try: all of them (up to reversal) for a few zones, else nearest-neighbour
    chains from every zone."""
    z = len(dist)
    if z <= _EXACT_ORDERS_MAX_ZONES:
        return [p for p in itertools.permutations(range(z)) if z < 2 or p[0] < p[-1]]
    return [_nearest_order(dist, start) for start in range(z)]


def _nearest_order(dist: np.ndarray, start: int) -> tuple[int, ...]:
    order, left = [start], set(range(len(dist))) - {start}
    while left:
        nxt = min(left, key=lambda b: (dist[order[-1], b], b))
        order.append(nxt)
        left.discard(nxt)
    return tuple(order)


def _orientations(order, slots: list[_ZoneSlots]) -> tuple[bool, ...]:
    """Per zone of the order: walk its lanes backwards? Chosen so that consecutive zones meet at
    their nearest end lanes (Viterbi over the two ways of each zone)."""
    ends = [np.array([s.ends[0].mean(axis=0), s.ends[-1].mean(axis=0)]) for s in slots]
    cost = np.zeros(2)                      # way 0: forward (exit at the last lane), 1: backward
    back = []
    for a, b in itertools.pairwise(order):
        exit_a = ends[a][::-1]                                   # exit point of a for ways 0, 1
        d = np.linalg.norm(exit_a[:, None, :] - ends[b][None, :, :], axis=-1)
        cand = cost[:, None] + d
        back.append(cand.argmin(axis=0))
        cost = cand.min(axis=0)
    w = [int(np.argmin(cost))]
    for bk in reversed(back):
        w.append(int(bk[w[-1]]))
    return tuple(bool(v) for v in w[::-1])


@dataclass
class _Chain:
    """The lane bins of every zone laid end to end in one order (split Notes 2)."""

    order: tuple[int, ...]
    zone: np.ndarray     # (n,) zone index of each bin
    lanes: list          # (n,) the zone's lane (slot) indices each bin holds
    length: np.ndarray   # (n,) lanes of the bin and the links between them, metres
    step: np.ndarray     # (n,) from bin b to bin b + 1: link within a zone, hop between zones
    count: np.ndarray    # (n,) lanes per bin
    area: np.ndarray     # (n,) m²
    d_in: np.ndarray     # (sites, n) launch site to the nearer end of the bin's first lane, m
    d_out: np.ndarray    # (sites, n) ... of its last lane


def _chain(order, reverse, slots: list[_ZoneSlots], zdist: np.ndarray, sites,
           group: int) -> _Chain:
    zone, lanes, length, step, count, area, d_in, d_out = [], [], [], [], [], [], [], []
    pts = [None if p is None else np.asarray(p, float) for p in sites]
    for c, (zi, rev) in enumerate(zip(order, reverse)):
        s = slots[zi]
        idx = np.arange(s.n)[::-1] if rev else np.arange(s.n)
        link = np.concatenate([s.link, [0.0]])          # link[m]: lane m -> m + 1
        for a in range(0, s.n, group):
            g = idx[a:a + group]
            lo, hi = int(g.min()), int(g.max())
            zone.append(zi)
            lanes.append(g)
            length.append(float(s.lane_len[g].sum() + link[lo:hi].sum()))
            # to the next bin of this zone: the link across the boundary
            nxt = idx[a + group] if a + group < s.n else None
            step.append(float(link[min(int(g[-1]), int(nxt))]) if nxt is not None else 0.0)
            count.append(len(g))
            area.append(float(s.area[g].sum()))
            d_in.append([_dist_to_lane(p, s.ends[g[0]]) for p in pts])
            d_out.append([_dist_to_lane(p, s.ends[g[-1]]) for p in pts])
        if c + 1 < len(order):
            step[-1] = float(zdist[zi, order[c + 1]])
    return _Chain(order=tuple(order), zone=np.array(zone), lanes=lanes,
                  length=np.array(length), step=np.array(step), count=np.array(count, float),
                  area=np.array(area), d_in=np.array(d_in, float).T.reshape(len(sites), -1),
                  d_out=np.array(d_out, float).T.reshape(len(sites), -1))


def _dist_to_lane(p, ends: np.ndarray) -> float:
    if p is None:                        # no launch site
        return 0.0
    return float(np.linalg.norm(ends - p, axis=1).min())


def _cost_matrices(ch: _Chain, model: _TimeModel) -> np.ndarray:
    """Time of team t flying bins ``i .. j-1`` of the chain as ``C[t, i, j]`` on (n + 1, n + 1);
    inf off the upper triangle (j <= i) and for runs without cells (split Notes 3)."""
    n = len(ch.length)
    i, j = np.triu_indices(n)                            # runs of bins i..j inclusive
    pl = np.concatenate([[0.0], np.cumsum(ch.length)])
    ps = np.concatenate([[0.0], np.cumsum(ch.step)])
    pn = np.concatenate([[0.0], np.cumsum(ch.count)])
    pa = np.concatenate([[0.0], np.cumsum(ch.area)])
    survey = pl[j + 1] - pl[i] + ps[j] - ps[i]
    lanes = pn[j + 1] - pn[i]
    empty = (pa[j + 1] - pa[i]) <= 0
    C = np.full((ch.d_in.shape[0], n + 1, n + 1), np.inf)
    for k in range(ch.d_in.shape[0]):
        t = model.time_s(survey, lanes, ch.d_in[k, i] + ch.d_out[k, j])
        C[k, i, j + 1] = np.where(empty, np.inf, t)
    return C


# ------------------------------------------------------------------------------ the partition

def _partition_identical(C: np.ndarray, k: int):
    """Split bins 0..n into k runs for interchangeable teams (``C`` of shape (1, n+1, n+1)):
    the least makespan, then among those the largest shortest run. Returns
    (makespan, shortest, cuts, teams) or None."""
    return _partition_sequence(C, [0] * k, teams=list(range(k)))


def _partition_sequence(C: np.ndarray, which: list[int], teams: list[int]):
    """The runs flown in chain order by the cost matrices ``C[which[r]]`` (r = 0 .. k-1)."""
    n = C.shape[1] - 1
    dp = np.full(n + 1, np.inf)
    dp[0] = 0.0
    for w in which:
        dp = np.min(np.maximum(dp[:, None], C[w]), axis=0)
    best = float(dp[n])
    if not np.isfinite(best):
        return None
    cap = best * (1 + _REL) + 1e-9
    dq = np.full(n + 1, -np.inf)
    dq[0] = np.inf
    arg = []
    for w in which:
        cand = np.minimum(dq[:, None], np.where(C[w] <= cap, C[w], -np.inf))
        arg.append(np.argmax(cand, axis=0))
        dq = np.max(cand, axis=0)
    cuts = [n]
    for a in reversed(arg):
        cuts.append(int(a[cuts[-1]]))
    return best, float(dq[n]), cuts[::-1], teams


def _partition_teams(C: np.ndarray):
    """As :func:`_partition_identical` for teams with their own costs ``C[t]``, choosing which
    team flies which run too: dynamic programming over the subsets of teams used."""
    K, n1, _ = C.shape
    n = n1 - 1
    full = (1 << K) - 1
    dp = np.full((1 << K, n + 1), np.inf)               # pass 1: least makespan
    dp[0, 0] = 0.0
    for mask in range(full):
        if not np.isfinite(dp[mask]).any():
            continue
        for t in range(K):
            if not mask >> t & 1:
                m2 = mask | (1 << t)
                dp[m2] = np.minimum(dp[m2], np.min(np.maximum(dp[mask][:, None], C[t]), axis=0))
    best = float(dp[full, n])
    if not np.isfinite(best):
        return None
    D = np.where(C <= best * (1 + _REL) + 1e-9, C, -np.inf)
    dq = np.full((1 << K, n + 1), -np.inf)              # pass 2: largest shortest run
    dq[0, 0] = np.inf
    arg_i = np.zeros((1 << K, n + 1), np.int64)
    arg_t = np.full((1 << K, n + 1), -1, np.int64)
    cols = np.arange(n + 1)
    for mask in range(full):
        if not (dq[mask] > -np.inf).any():
            continue
        for t in range(K):
            if mask >> t & 1:
                continue
            cand = np.minimum(dq[mask][:, None], D[t])
            i = np.argmax(cand, axis=0)
            v = cand[i, cols]
            m2 = mask | (1 << t)
            better = v > dq[m2]
            dq[m2] = np.where(better, v, dq[m2])
            arg_i[m2, better] = i[better]
            arg_t[m2, better] = t
    cuts, teams, mask = [n], [], full
    while mask:
        t = int(arg_t[mask, cuts[-1]])
        teams.append(t)
        cuts.append(int(arg_i[mask, cuts[-1]]))
        mask &= ~(1 << t)
    return best, float(dq[full, n]), cuts[::-1], teams[::-1]


def _partition_ordered(C: np.ndarray, ch: _Chain):
    """Many teams with their own sites: they take the runs in the chain order of the bin nearest
    to each launch site."""
    perm = [int(t) for t in np.argsort(np.argmin(ch.d_in, axis=1), kind="stable")]
    return _partition_sequence(C, perm, teams=perm)


def _better(res, than) -> bool:
    """Least makespan first, then the largest shortest time."""
    tol = _REL * max(than[0], 1.0)
    if res[0] < than[0] - tol:
        return True
    return res[0] <= than[0] + tol and res[1] > than[1] + _REL * max(than[1], 1.0)


# ------------------------------------------------------------------------------- the sectors

def split_sectors(zones: Zones, prob: np.ndarray, k: int, *, lane_m: float, cruise_mps: float,
                  gap_m: float, launch_xy: Sequence[tuple[float, float] | None] | None = None,
                  sortie_s: float | None = None, turnaround_s: float = 0.0,
                  turn_s: float = 0.0, lane_end_m: float = 0.0,
                  path_timer=None) -> list[Sector]:
    """Split the zones into ``k`` contiguous sectors balanced on the teams' mission times.

    Parameters
    ----------
    zones : Zones
        The search zones with their medial axes (output of ``skeleton``).
    prob : ndarray, shape (nx, ny), float
        Probability mass per cell (the pipeline's ``result.prob``): shares each zone's POA among
        its pieces.
    k : int
        Number of teams, 1 .. the number of lanes of the one-team plan (``teams.count``).
    lane_m : float, metres
        Lane spacing.
    cruise_mps : float, m/s
        The teams' cruise speed.
    gap_m : float, metres
        Distance the teams must keep (minimum separation plus the formation's width): compared
        with the lane spacing the cuts keep (module docstring; a warning when larger).
    launch_xy : sequence of k (x, y) or None, metres, optional
        Each team's launch site in the planning frame (None: that team starts in the air).
    sortie_s, turnaround_s, turn_s, lane_end_m, path_timer
        As in :func:`estimate_time_s`.

    Returns
    -------
    list of Sector
        One per team, in team order (``team`` 0 .. k-1). Their ``labels`` tile the zones: every
        zone cell is in exactly one sector.

    Raises
    ------
    MissionError
        ``k`` < 1, not an integer, or more than the one-team plan's lanes (``teams.count``);
        launch sites not one per team (``teams.launch``).
    InputError
        A non-positive lane spacing or speed, a bad ``prob``.
    InfeasibleError
        With sorties: no split lets every team reach its sector and back within ``sortie_s``.

    Notes
    -----
    1. Lane slots: each zone's one-team zigzag (at ``lane_m``, with ``lane_end_m``) gives its
       lanes in order along the axis; slot ``m`` holds lane ``m`` and the zone cells whose
       projection on the axis (to a quarter cell; the axis continued past its ends)
       falls between the mid-points to the neighbouring stations. A sector takes whole slots,
       so every cut falls between two lanes, across the axis. (A cut inside a lane would make
       both teams fly that lane across the whole zone.) Beyond 600 lanes, a few consecutive
       lanes form one bin of the partition.
    2. Chain: the zones' slots end to end in one order (every order up to reversal for up to 5
       zones, nearest-neighbour orders beyond), each zone's direction chosen so that consecutive
       zones meet at their nearest end lanes. A sector is a run of the chain: part of a zone,
       whole zones, or the end of one zone and the start of the next; disjoint zones go whole to
       one team whenever that balances best (the cut then falls between two zones).
    3. Cost of a run for team t, from prefix sums: its lanes' lengths, the links between them,
       the hops between its zones (least distance between their cells), its lane count, and the
       transit from t's site to the nearer end of its first lane and from its last lane —
       :func:`estimate_time_s`'s model of the run's own zigzag.
    4. Partition: dynamic programming over the chain, first for the least makespan (longest
       team time), then among those for the largest shortest team time. Interchangeable teams
       (no launch sites, or all at one place) need ``O(k n²)`` for ``n`` slots; teams with their
       own sites also choose which run each flies, over the subsets of teams (``O(2^k k n²)``,
       up to 8 teams and 2·10⁸ updates; beyond, teams take the runs in the chain order of their
       launch sites).
       The best chain wins (least makespan, then the largest shortest time).
    5. Cells go to their slot's team. A piece the projection left in several parts keeps its
       largest part and gives the others to the neighbouring team they touch most, until every
       piece is one 8-connected part (as the zones are).
    6. Each piece becomes a zone of its sector: a whole zone keeps its axis and outline; a cut
       piece gets the parent axis over its slots, a quarter lane short of each slot end
       (:data:`_AXIS_INSET`), then continued by whole lanes past each cut into the neighbour
       (beyond the zigzag's tangent window) and straight past the zone's tip for an end piece.
       Its own zigzag then lays the one-team lanes: the stations centred on that axis are the
       one-team stations, those past a cut fall outside the piece and give no lane, and the
       lanes next to a cut are perpendicular to the axis there as in the one-team plan (not
       turned by a one-sided tangent). The piece also gets the outline of its cells and the
       zone's POA times its share of the zone's probability mass (the sectors' POA sum to the
       zones'). ``estimated_s`` is :func:`estimate_time_s` of the sector.

    References
    ----------
    Kapoutsis, Chatzichristofis, Kosmatopoulos, "DARP: Divide Areas Algorithm for Optimal
    Multi-Robot Coverage Path Planning", J. Intell. Robot. Syst. 86 (2017), which balances cell
    counts (:func:`equal_area_split` is that baseline); no code of it is used. Paper §3.1
    (lanes across the medial axis).
    """
    prob = _check_inputs(zones, prob)
    model = _TimeModel.make(lane_m, cruise_mps, sortie_s, turnaround_s, turn_s, lane_end_m,
                            path_timer)
    k = _check_k(k, None)
    launch = _check_launch(launch_xy, k)
    slots = [_zone_slots(zones, prob, z, model) for z in zones.zones]
    n_lanes = sum(s.n for s in slots)
    k = _check_k(k, n_lanes)
    gap = float(gap_m)
    strip = separation_strip_m(gap, model.lane_m)
    if strip > 0 and k > 1:
        log.warning("sectors: neighbouring teams' lanes are %.4g m apart, %.4g m less than the "
                    "gap of %.4g m: fly the lanes next to a cut at different times, or widen "
                    "the lanes", model.lane_m, strip, gap)
    group = max(1, math.ceil(n_lanes / _MAX_BINS))
    distinct = len(set(launch)) > 1
    sites = launch if distinct else [launch[0]]
    zdist = _zone_dist(slots)
    best = None
    for order in _zone_orders(zdist):
        ch = _chain(order, _orientations(order, slots), slots, zdist, sites, group)
        C = _cost_matrices(ch, model)
        if not distinct:
            res = _partition_identical(C, k)
        elif k <= _SUBSET_DP_MAX_TEAMS and (1 << k) * k * C.shape[1] ** 2 <= _SUBSET_DP_MAX_WORK:
            res = _partition_teams(C)
        else:
            res = _partition_ordered(C, ch)
        if res is not None and (best is None or _better(res, best[1])):
            best = (ch, res)
    if best is None:
        if sortie_s is not None:
            raise InfeasibleError(f"no split into {k} sectors lets every team reach its sector "
                                  f"and back within a sortie of {float(sortie_s):.0f} s",
                                  "flight.endurance_s")
        raise MissionError(f"the zones cannot be split into {k} sectors", "teams.count")
    ch, (makespan, shortest, cuts, teams) = best

    owner = np.full(zones.grid.shape, -1, np.int32)
    ranges = {}                                     # (team, zone) -> (first slot, last slot)
    for r, team in enumerate(teams):
        for b in range(cuts[r], cuts[r + 1]):
            zi = int(ch.zone[b])
            s = slots[zi]
            sel = np.isin(s.slot, ch.lanes[b])
            owner[s.ii[sel], s.jj[sel]] = team
            lo, hi = int(ch.lanes[b].min()), int(ch.lanes[b].max())
            plo, phi = ranges.get((team, zi), (lo, hi))
            ranges[(team, zi)] = (min(plo, lo), max(phi, hi))
    _make_connected(owner, slots)
    log.info("sectors: %d team(s), estimated makespan %.0f s, shortest %.0f s (zone order %s)",
             k, makespan, shortest, [slots[z].zone.label for z in ch.order])

    def axis_of(team, zi, s: _ZoneSlots):
        lo, hi = ranges[(team, zi)]
        if lo == 0 and hi == s.n - 1:
            return None                                     # the whole zone: its own axis
        w = np.diff(s.bounds)
        reach = model.lane_m * _reach_lanes(s, model.lane_m)
        a = s.bounds[lo] + _AXIS_INSET * w[lo] - (reach if lo > 0 else 0.0)
        b = s.bounds[hi + 1] - _AXIS_INSET * w[hi] + (reach if hi < s.n - 1 else 0.0)
        return _sub_axis(s.zone.axis, a, b, extend=not s.closed)

    out = []
    for s in _sectors(zones, prob, slots, owner, k, axis_of):
        sz, path = _with_lanes(s.zones, model)
        out.append(Sector(team=s.team, zones=sz, area_m2=s.area_m2, poa=s.poa,
                          estimated_s=_path_time(path, model, launch[s.team])))
    return out


def _with_lanes(zones: Zones, model: _TimeModel) -> tuple[Zones, Path2D]:
    """A sector's zones and their zigzag, where every piece has a lane: a sliver piece whose
    stations all miss it (the one-team plan's lane at a zone's very tip, alone in a sector)
    gets its own medial axis from the skeleton stage instead."""
    from fm2plan.coverage.zones import zone_axis

    try:
        path = _survey_path(zones, model)
        flown = set(np.unique(path.zone[path.kind == TRANSECT]).tolist())
    except InputError:
        flown = set()
    missing = [p for p in zones.zones if p.label not in flown]
    if not missing:
        return zones, path
    pieces = [Zone(label=p.label, area_m2=p.area_m2, poa=p.poa, outline=p.outline,
                   axis=zone_axis(zones.labels == p.label, zones.grid) if p in missing else p.axis)
              for p in zones.zones]
    fixed = Zones(grid=zones.grid, labels=zones.labels, level=zones.level, zones=pieces,
                  excluded_poa=zones.excluded_poa)
    return fixed, _survey_path(fixed, model)


def _reach_lanes(s: _ZoneSlots, lane_m: float) -> int:
    """Whole lanes a cut piece's axis runs on past a cut into its neighbour (split Notes 6):
    more than the zigzag's tangent window (the larger of the lane and the zone's half-width)."""
    half = 0.5 * s.zone.area_m2 / max(path_length(s.zone.axis), 1e-9)
    return 1 + math.ceil(max(lane_m, half) / lane_m)


def _sub_axis(axis: np.ndarray, lo: float, hi: float, *, extend: bool) -> np.ndarray:
    """The part of a polyline between arc lengths ``lo < hi``; beyond its ends (``lo < 0`` or
    ``hi > L``) continued straight along its end segments when ``extend``, else clipped."""
    axis = np.asarray(axis, float)
    s = arc_length(axis)
    L = s[-1]
    a, b = max(lo, 0.0), min(hi, L)
    pts = [points_at(axis, [a], s), axis[(s > a) & (s < b)], points_at(axis, [b], s)]
    if extend and lo < 0:
        u = axis[0] - axis[1]
        pts.insert(0, (axis[0] - lo * u / max(np.linalg.norm(u), 1e-12))[None])
    if extend and hi > L:
        u = axis[-1] - axis[-2]
        pts.append((axis[-1] + (hi - L) * u / max(np.linalg.norm(u), 1e-12))[None])
    out = np.vstack(pts)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(out, axis=0), axis=1) > 1e-9])
    return out[keep]


def _make_connected(owner: np.ndarray, slots: list[_ZoneSlots]) -> None:
    """Split Notes 5, in place: every (team, zone) piece one 8-connected part; stray parts go to
    the neighbouring team they touch most."""
    from scipy import ndimage

    from fm2plan.coverage.zones import CONNECTIVITY

    structure = np.ones((3, 3), bool) if CONNECTIVITY == 8 else None
    for _ in range(64):
        moved = False
        for s in slots:
            i0, i1 = s.ii.min(), s.ii.max() + 1
            j0, j1 = s.jj.min(), s.jj.max() + 1
            zm = s.mask[i0:i1, j0:j1]
            own = owner[i0:i1, j0:j1]                   # a view: edits land in owner
            for team in np.unique(own[zm]):
                lab, n = ndimage.label(zm & (own == team), structure=structure)
                if n <= 1:
                    continue
                sizes = ndimage.sum_labels(np.ones_like(lab), lab, np.arange(1, n + 1))
                keep = 1 + int(np.argmax(sizes))
                for c in range(1, n + 1):
                    if c == keep:
                        continue
                    part = lab == c
                    ring = ndimage.binary_dilation(part, structure=structure) & zm & ~part
                    nb = own[ring]
                    nb = nb[nb != team]
                    if len(nb):
                        vals, counts = np.unique(nb, return_counts=True)
                        own[part] = vals[np.argmax(counts)]
                        moved = True
        if not moved:
            return
    log.warning("sectors: some pieces are still in several parts after 64 passes")


def _sectors(zones: Zones, prob: np.ndarray, slots: list[_ZoneSlots], owner: np.ndarray, k: int,
             axis_of) -> list[Sector]:
    """Split Notes 6: one Sector per team from the cells' owners (``estimated_s`` NaN)."""
    from fm2plan.coverage.zones import zone_outline

    grid = zones.grid
    out = []
    for team in range(k):
        labels = np.zeros(grid.shape, np.int32)
        pieces = []
        for zi, s in enumerate(slots):
            sel = owner[s.ii, s.jj] == team
            if not sel.any():
                continue
            mask = np.zeros(grid.shape, bool)
            mask[s.ii[sel], s.jj[sel]] = True
            axis = None if sel.all() else axis_of(team, zi, s)
            if axis is None:
                axis, outline = s.zone.axis, s.zone.outline
            else:
                outline = zone_outline(mask, grid)
            share = float(prob[mask].sum()) / s.mass if s.mass > 0 else float(sel.mean())
            label = len(pieces) + 1
            labels[mask] = label
            pieces.append(Zone(label=label, area_m2=float(sel.sum()) * grid.cell_area,
                               poa=s.zone.poa * share, axis=axis, outline=outline))
        sz = Zones(grid=grid, labels=labels, level=zones.level, zones=pieces, excluded_poa=0.0)
        out.append(Sector(team=team, zones=sz, area_m2=sum(p.area_m2 for p in pieces),
                          poa=sum(p.poa for p in pieces), estimated_s=math.nan))
    return out


# --------------------------------------------------------------------------- the plain baseline

def equal_area_split(zones: Zones, prob: np.ndarray, k: int, *, gap_m: float,
                     lane_m: float | None = None, cruise_mps: float | None = None,
                     launch_xy: Sequence[tuple[float, float] | None] | None = None,
                     sortie_s: float | None = None, turnaround_s: float = 0.0,
                     turn_s: float = 0.0, lane_end_m: float = 0.0,
                     path_timer=None) -> list[Sector]:
    """The plain baseline: ``k`` sectors of equal area, cut across the medial axes.

    Parameters
    ----------
    zones, prob, k, gap_m
        As in :func:`split_sectors` (``gap_m`` is not used: the cuts fall where the area says).
    lane_m, cruise_mps, launch_xy, sortie_s, turnaround_s, turn_s, lane_end_m
        Only to estimate each sector's time (:func:`estimate_time_s`; NaN without ``lane_m`` and
        ``cruise_mps``) and to give each sector the team that flies it soonest.

    Returns
    -------
    list of Sector, in team order.

    Raises
    ------
    MissionError
        ``k`` < 1 or not an integer, or more teams than cells (``teams.count``).

    Notes
    -----
    The zones are laid end to end in a nearest-neighbour order (from the zone of highest POA,
    directions as in :func:`split_sectors` Notes 2) and their cells sorted along it by their
    projection on the axis; the sorted cells are cut into ``k`` runs of equal cell count (what
    DARP balances). Pieces are made connected as in :func:`split_sectors`, and each gets the
    parent axis over its cells' projections (no lane alignment). With launch sites the sectors
    go to the teams in the assignment of least makespan (every permutation up to 7 teams, else
    the assignment of least total time): the baseline is plain in its cuts only.
    """
    prob = _check_inputs(zones, prob)
    k = _check_k(k, int(np.count_nonzero(zones.labels > 0)))
    launch = _check_launch(launch_xy, k)
    timed = lane_m is not None and cruise_mps is not None
    model = _TimeModel.make(lane_m if timed else 1.0, cruise_mps if timed else 1.0, sortie_s,
                            turnaround_s, turn_s, lane_end_m,
                            path_timer if timed else None)
    slots = [_cells_only(zones, prob, z) for z in zones.zones]
    dist = _zone_dist(slots)
    order = _nearest_order(dist, 0)
    keys, cells = [], []
    for c, zi in enumerate(order):
        t = slots[zi].t
        if c > 0:       # walk each zone from the end nearer the previous zone
            prev = slots[order[c - 1]]
            last_xy = _cell_xy(zones, prev.mask)[np.argmax(keys[-1][:, 1])]
            xy = _cell_xy(zones, slots[zi].mask)
            if (np.hypot(*(xy[np.argmax(t)] - last_xy))
                    < np.hypot(*(xy[np.argmin(t)] - last_xy))):
                t = -t
        keys.append(np.column_stack([np.full(len(t), c), t]))
        cells.append(np.column_stack([np.full(len(t), zi), np.arange(len(t))]))
    keys, cells = np.vstack(keys), np.vstack(cells)
    srt = np.lexsort((keys[:, 1], keys[:, 0]))
    share = np.minimum((np.arange(len(srt)) * k) // len(srt), k - 1).astype(np.int32)
    owner = np.full(zones.grid.shape, -1, np.int32)
    zi_sorted, ci_sorted = cells[srt, 0], cells[srt, 1]
    for zi, s in enumerate(slots):
        sel = zi_sorted == zi
        owner[s.ii[ci_sorted[sel]], s.jj[ci_sorted[sel]]] = share[sel]
    _make_connected(owner, slots)

    def axis_of(team, zi, s: _ZoneSlots):
        t = s.t[owner[s.ii, s.jj] == team]
        lo = 0.0 if t.min() <= s.t.min() else float(t.min())
        hi = path_length(s.zone.axis) if t.max() >= s.t.max() else float(t.max())
        return _sub_axis(s.zone.axis, lo, hi, extend=False) if hi > lo else None

    base = _sectors(zones, prob, slots, owner, k, axis_of)
    if not timed:
        return base
    paths = [_survey_path(s.zones, model) for s in base]
    T = np.array([[_path_time(p, model, launch[t]) for p in paths] for t in range(k)])
    if len(set(launch)) <= 1:
        perm = list(range(k))
    elif k <= 7:
        perm = min(itertools.permutations(range(k)),
                   key=lambda p: (max(T[t, p[t]] for t in range(k)), p))
    else:
        from scipy.optimize import linear_sum_assignment

        _, perm = linear_sum_assignment(np.where(np.isfinite(T), T, 1e300))
    return [Sector(team=t, zones=base[perm[t]].zones, area_m2=base[perm[t]].area_m2,
                   poa=base[perm[t]].poa, estimated_s=float(T[t, perm[t]])) for t in range(k)]


def _cells_only(zones: Zones, prob: np.ndarray, zone: Zone) -> _ZoneSlots:
    """A zone's cells and their projections on its axis, without lanes (one empty slot)."""
    mask = zones.labels == zone.label
    ii, jj = np.nonzero(mask)
    xy = _cell_xy(zones, mask)
    t = _project(np.asarray(zone.axis, float), xy, 0.25 * zones.grid.cell)
    c = xy.mean(axis=0)
    return _ZoneSlots(zone=zone, mask=mask, ii=ii, jj=jj, t=t, slot=np.zeros(len(ii), np.intp),
                      bounds=np.array([t.min(), t.max()]), lane_len=np.zeros(1),
                      link=np.zeros(0), ends=np.array([[c, c]]),
                      area=np.array([float(len(ii)) * zones.grid.cell_area]),
                      mass=float(prob[ii, jj].sum()), edge_xy=_boundary_xy(zones, mask))
