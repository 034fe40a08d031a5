"""The plain baseline of the teams' split: ``k`` sectors of equal area (what DARP balances).

:func:`fm2plan.coverage.sectors.split_sectors` balances the teams' estimated times; this
baseline cuts the zones into runs of equal cell count along their medial axes, and is what
``bench_teams.py`` prints beside it (and ``tests/test_sectors.py`` compares it with). It is not
part of a plan.

References
----------
Kapoutsis, Chatzichristofis, Kosmatopoulos, "DARP: Divide Areas Algorithm for Optimal
Multi-Robot Coverage Path Planning", J. Intell. Robot. Syst. 86 (2017); no code of it is used.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

from fm2plan.core.geometry import path_length
from fm2plan.core.model import Zones
from fm2plan.coverage.sectors import Sector, TeamTimeModel
from fm2plan.coverage.sectors.estimate import path_time, survey_path
from fm2plan.coverage.sectors.slots import (
    ZoneSlots,
    cell_xy,
    cells_only,
    check_inputs,
    check_k,
    check_launch,
    make_connected,
    nearest_order,
    owned_sectors,
    sub_axis,
    zone_dist,
)
from fm2plan.coverage.sensors import lane_spacing_of

__all__ = ["equal_area_balance", "equal_area_split"]


def equal_area_split(
    zones: Zones,
    prob: np.ndarray,
    k: int,
    *,
    gap_m: float,
    lane_spacing_m: float | None = None,
    cruise_mps: float | None = None,
    launch_xy: Sequence[tuple[float, float] | None] | None = None,
    sortie_s: float | None = None,
    turnaround_s: float = 0.0,
    turn_s: float = 0.0,
    lane_end_m: float = 0.0,
    path_timer=None,
) -> list[Sector]:
    """The plain baseline: ``k`` sectors of equal area, cut across the medial axes.

    Parameters
    ----------
    zones, prob, k, gap_m
        As in :func:`fm2plan.coverage.sectors.split_sectors` (``gap_m`` is not used: the cuts fall where
        the area says).
    lane_spacing_m, cruise_mps, launch_xy, sortie_s, turnaround_s, turn_s, lane_end_m, path_timer
        Only to estimate each sector's time (:func:`fm2plan.coverage.sectors.estimate_time_s`; NaN without
        ``lane_spacing_m`` and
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
    directions as in :func:`fm2plan.coverage.sectors.split_sectors` Notes 2) and their cells sorted along
    it by their
    projection on the axis; the sorted cells are cut into ``k`` runs of equal cell count (what
    DARP balances). Pieces are made connected as in :func:`fm2plan.coverage.sectors.split_sectors`, and
    each gets the
    parent axis over its cells' projections (no lane alignment). With launch sites the sectors
    go to the teams in the assignment of least makespan (every permutation up to 7 teams, else
    the assignment of least total time): the baseline is plain in its cuts only.
    """
    prob = check_inputs(zones, prob)
    k = check_k(k, int(np.count_nonzero(zones.labels > 0)))
    launch = check_launch(launch_xy, k)
    timed = lane_spacing_m is not None and cruise_mps is not None
    model = TeamTimeModel.make(
        lane_spacing_m if timed else 1.0,
        cruise_mps if timed else 1.0,
        sortie_s,
        turnaround_s,
        turn_s,
        lane_end_m,
        path_timer if timed else None,
    )
    slots = [cells_only(zones, prob, z) for z in zones.zones]
    dist = zone_dist(slots)
    order = nearest_order(dist, 0)
    keys, cells = [], []
    for c, zi in enumerate(order):
        t = slots[zi].t
        if c > 0:  # walk each zone from the end nearer the previous zone
            prev = slots[order[c - 1]]
            last_xy = cell_xy(zones, prev.mask)[np.argmax(keys[-1][:, 1])]
            xy = cell_xy(zones, slots[zi].mask)
            if np.hypot(*(xy[np.argmax(t)] - last_xy)) < np.hypot(*(xy[np.argmin(t)] - last_xy)):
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
    make_connected(owner, slots)

    def axis_of(team, zi, s: ZoneSlots):
        t = s.t[owner[s.ii, s.jj] == team]
        lo = 0.0 if t.min() <= s.t.min() else float(t.min())
        hi = path_length(s.zone.axis) if t.max() >= s.t.max() else float(t.max())
        return sub_axis(s.zone.axis, lo, hi, extend=False) if hi > lo else None

    base = owned_sectors(zones, prob, slots, owner, k, axis_of)
    if not timed:
        return base
    paths = [survey_path(s.zones, model) for s in base]
    T = np.array([[path_time(p, model, launch[t]) for p in paths] for t in range(k)])
    if len(set(launch)) <= 1:
        perm = list(range(k))
    elif k <= 7:
        perm = min(itertools.permutations(range(k)), key=lambda p: (max(T[t, p[t]] for t in range(k)), p))
    else:
        from scipy.optimize import linear_sum_assignment

        _, perm = linear_sum_assignment(np.where(np.isfinite(T), T, 1e300))
    return [
        Sector(
            team=t,
            zones=base[perm[t]].zones,
            area_m2=base[perm[t]].area_m2,
            poa=base[perm[t]].poa,
            estimated_s=float(T[t, perm[t]]),
        )
        for t in range(k)
    ]


def equal_area_balance(mission, inputs, zones, prob, missions=None) -> float:
    """Longest over shortest estimated team time of the equal-area split of ``zones`` into the
    mission's teams, timed as :func:`fm2plan.plan.teams.plan_teams` times its own sectors (the
    same gap, launch sites, sorties, lane ends and time model over the terrain).

    Parameters
    ----------
    mission : Mission
        With ``teams``.
    inputs : Inputs
    zones : Zones
        The whole search zones (``skeleton`` stage).
    prob : ndarray, shape (nx, ny), float
        Probability mass per cell.
    missions : list of Mission, optional
        The teams' own missions (a ``TeamsResult``'s ``missions``: teams sharing a launch site
        stand side by side); default ``mission.team_mission(k)`` for every team.
    """
    from fm2plan.core.clearance import widest_offset_m
    from fm2plan.coverage.sectors import balance
    from fm2plan.flight.sorties import endurance_budget_s
    from fm2plan.flight.time_model import TimeModel
    from fm2plan.plan import team as pipeline

    K = len(mission.teams)
    if missions is None:
        missions = [mission.team_mission(k) for k in range(K)]
    launches = []
    for m in missions:
        if m.launch is None:
            launches.append(None)
        else:
            x, y = inputs.terrain.from_lonlat(*m.launch.at)
            launches.append((float(x[0]), float(y[0])))
    widest = max((widest_offset_m(m.offsets) for m in missions), default=0.0)
    gap = mission.formation.min_separation_m + 2.0 * widest
    f = mission.flight
    timer = TimeModel(inputs.terrain, mission.envelope, f.height_agl_m)
    return balance(
        equal_area_split(
            zones,
            prob,
            K,
            gap_m=gap,
            lane_spacing_m=lane_spacing_of(mission),
            cruise_mps=mission.envelope.cruise_speed_mps,
            launch_xy=launches,
            sortie_s=endurance_budget_s(f),
            turnaround_s=f.turnaround_s,
            lane_end_m=pipeline.turnaround_m(mission, inputs),
            path_timer=timer,
        )
    )
