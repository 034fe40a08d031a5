"""The split of the zones into sectors balanced on the teams' estimated times (:func:`split_sectors`)."""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence

import numpy as np

from fm2plan.core.geometry import path_length
from fm2plan.core.model import TRANSECT, Path2D, Zone, Zones
from fm2plan.coverage.sectors.estimate import (
    Sector,
    TeamTimeModel,
    path_time,
    separation_strip_m,
    survey_path,
)
from fm2plan.coverage.sectors.partition import (
    MAX_BINS,
    SUBSET_DP_MAX_TEAMS,
    SUBSET_DP_MAX_WORK,
    better,
    chain,
    cost_matrices,
    orientations,
    partition_identical,
    partition_ordered,
    partition_teams,
    zone_orders,
)
from fm2plan.coverage.sectors.slots import (
    ZoneSlots,
    check_inputs,
    check_k,
    check_launch,
    make_connected,
    owned_sectors,
    sub_axis,
    zone_dist,
    zone_slots,
)
from fm2plan.errors import InfeasibleError, InputError, MissionError

log = logging.getLogger(__name__)

__all__ = ["split_sectors"]

_AXIS_INSET = 0.25  # a cut piece's axis: this many lanes short at each end


def split_sectors(
    zones: Zones,
    prob: np.ndarray,
    k: int,
    *,
    lane_spacing_m: float,
    cruise_mps: float,
    gap_m: float,
    launch_xy: Sequence[tuple[float, float] | None] | None = None,
    sortie_s: float | None = None,
    turnaround_s: float = 0.0,
    turn_s: float = 0.0,
    lane_end_m: float = 0.0,
    path_timer=None,
    balance: str = "time",
) -> list[Sector]:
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
    lane_spacing_m : float, metres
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
    balance : {'time', 'rate'}
        ``time``: the least makespan (Notes 4); ``rate``: then, among the splits no run of
        which is over :data:`~fm2plan.coverage.sectors.rate.RATE_SLACK` longer than that
        makespan, the one whose teams' probability per second is the most even
        (:mod:`fm2plan.coverage.sectors.rate`).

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
    1. Lane slots: each zone's one-team zigzag (at ``lane_spacing_m``, with ``lane_end_m``) gives its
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
    counts (``benchmarks/equal_area.py`` is that baseline); no code of it is used. Paper §3.1
    (lanes across the medial axis).
    """
    prob = check_inputs(zones, prob)
    model = TeamTimeModel.make(
        lane_spacing_m, cruise_mps, sortie_s, turnaround_s, turn_s, lane_end_m, path_timer
    )
    k = check_k(k, None)
    launch = check_launch(launch_xy, k)
    slots = [zone_slots(zones, prob, z, model) for z in zones.zones]
    n_lanes = sum(s.n for s in slots)
    k = check_k(k, n_lanes)
    gap = float(gap_m)
    strip = separation_strip_m(gap, model.lane_spacing_m)
    if strip > 0 and k > 1:
        log.warning(
            "sectors: neighbouring teams' lanes are %.4g m apart, %.4g m less than the "
            "gap of %.4g m: fly the lanes next to a cut at different times, or widen "
            "the lanes",
            model.lane_spacing_m,
            strip,
            gap,
        )
    group = max(1, math.ceil(n_lanes / MAX_BINS))
    distinct = len(set(launch)) > 1
    sites = launch if distinct else [launch[0]]
    zdist = zone_dist(slots)

    def split(C, ch):
        if not distinct:
            return partition_identical(C, k)
        if k <= SUBSET_DP_MAX_TEAMS and (1 << k) * k * C.shape[1] ** 2 <= SUBSET_DP_MAX_WORK:
            return partition_teams(C)
        return partition_ordered(C, ch)

    best = None
    chains = [
        chain(order, orientations(order, slots), slots, zdist, sites, group) for order in zone_orders(zdist)
    ]
    for ch in chains:
        res = split(cost_matrices(ch, model), ch)
        if res is not None and (best is None or better(res, best[1])):
            best = (ch, res)
    if balance == "rate" and best is not None and k > 1:
        best = _rate_split(best, chains, split, model, slots, prob, k)
    if best is None:
        if sortie_s is not None:
            raise InfeasibleError(
                f"no split into {k} sectors lets every team reach its sector "
                f"and back within a sortie of {float(sortie_s):.0f} s",
                "flight.endurance_s",
            )
        raise MissionError(f"the zones cannot be split into {k} sectors", "teams.count")
    ch, (makespan, shortest, cuts, teams) = best

    owner = np.full(zones.grid.shape, -1, np.int32)
    ranges = {}  # (team, zone) -> (first slot, last slot)
    for r, team in enumerate(teams):
        for b in range(cuts[r], cuts[r + 1]):
            zi = int(ch.zone[b])
            s = slots[zi]
            sel = np.isin(s.slot, ch.lanes[b])
            owner[s.ii[sel], s.jj[sel]] = team
            lo, hi = int(ch.lanes[b].min()), int(ch.lanes[b].max())
            plo, phi = ranges.get((team, zi), (lo, hi))
            ranges[(team, zi)] = (min(plo, lo), max(phi, hi))
    make_connected(owner, slots)
    log.info(
        "sectors: %d team(s), estimated makespan %.0f s, shortest %.0f s (zone order %s)",
        k,
        makespan,
        shortest,
        [slots[z].zone.label for z in ch.order],
    )

    def axis_of(team, zi, s: ZoneSlots):
        lo, hi = ranges[(team, zi)]
        if lo == 0 and hi == s.n - 1:
            return None  # the whole zone: its own axis
        w = np.diff(s.bounds)
        reach = model.lane_spacing_m * _reach_lanes(s, model.lane_spacing_m)
        a = s.bounds[lo] + _AXIS_INSET * w[lo] - (reach if lo > 0 else 0.0)
        b = s.bounds[hi + 1] - _AXIS_INSET * w[hi] + (reach if hi < s.n - 1 else 0.0)
        return sub_axis(s.zone.axis, a, b, extend=not s.closed)

    out = []
    for s in owned_sectors(zones, prob, slots, owner, k, axis_of):
        sz, path = _with_lanes(s.zones, model)
        out.append(
            Sector(
                team=s.team,
                zones=sz,
                area_m2=s.area_m2,
                poa=s.poa,
                estimated_s=path_time(path, model, launch[s.team]),
            )
        )
    return out


def _rate_split(best, chains, split, model, slots, prob, k):
    """The split of least largest time per fair share of probability among the chains, its runs
    within :data:`~fm2plan.coverage.sectors.rate.RATE_SLACK` of the time-balanced makespan
    ``best``'s; ``best`` (makespan first) when none is found or when it finds the target later
    by :func:`~fm2plan.coverage.sectors.rate.expected_cost`. Same returns, the makespan and
    shortest time of the chosen runs."""
    from fm2plan.coverage.sectors.rate import RATE_SLACK, bin_mass, expected_cost, rate_costs

    cap = float(best[1][0]) * (1.0 + RATE_SLACK)
    found = None
    for ch in chains:
        C = cost_matrices(ch, model)
        res = split(rate_costs(C, bin_mass(ch, slots, prob), k, cap), ch)
        if res is not None and (found is None or better(res, found[2])):
            found = (ch, C, res)
    if found is None:
        return best
    ch, C, (worst, _, cuts, teams) = found
    times = [float(C[t if C.shape[0] > 1 else 0, cuts[r], cuts[r + 1]]) for r, t in enumerate(teams)]
    mine = expected_cost(ch, model, C, bin_mass(ch, slots, prob), cuts, teams)
    bch, bres = best
    theirs = expected_cost(
        bch, model, cost_matrices(bch, model), bin_mass(bch, slots, prob), bres[2], bres[3]
    )
    log.info(
        "sectors: balanced on probability rate: largest time per fair share %.0f s, makespan "
        "%.0f s (time-balanced %.0f s), expected time to detection %.4g s (time-balanced %.4g s)%s",
        worst,
        max(times),
        bres[0],
        mine,
        theirs,
        "" if mine <= theirs else ": the time-balanced split kept",
    )
    if mine > theirs:
        return best
    return ch, (max(times), min(times), cuts, teams)


def _with_lanes(zones: Zones, model: TeamTimeModel) -> tuple[Zones, Path2D]:
    """A sector's zones and their zigzag, where every piece has a lane: a sliver piece whose
    stations all miss it (the one-team plan's lane at a zone's very tip, alone in a sector)
    gets its own medial axis from the skeleton stage instead."""
    from fm2plan.coverage.zones import zone_axis

    try:
        path = survey_path(zones, model)
        flown = set(np.unique(path.zone[path.kind == TRANSECT]).tolist())
    except InputError:
        flown = set()
    missing = [p for p in zones.zones if p.label not in flown]
    if not missing:
        return zones, path
    pieces = [
        Zone(
            label=p.label,
            area_m2=p.area_m2,
            poa=p.poa,
            outline=p.outline,
            axis=zone_axis(zones.labels == p.label, zones.grid) if p in missing else p.axis,
        )
        for p in zones.zones
    ]
    fixed = Zones(
        grid=zones.grid,
        labels=zones.labels,
        level=zones.level,
        zones=pieces,
        excluded_poa=zones.excluded_poa,
        unreachable_poa=zones.unreachable_poa,
    )
    return fixed, survey_path(fixed, model)


def _reach_lanes(s: ZoneSlots, lane_spacing_m: float) -> int:
    """Whole lanes a cut piece's axis runs on past a cut into its neighbour (split Notes 6):
    more than the zigzag's tangent window (the larger of the lane and the zone's half-width)."""
    half = 0.5 * s.zone.area_m2 / max(path_length(s.zone.axis), 1e-9)
    return 1 + math.ceil(max(lane_spacing_m, half) / lane_spacing_m)
