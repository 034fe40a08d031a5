"""Several teams at once: balanced sectors, each planned as a mission of its own, deconflicted.

``teams`` in the mission (:class:`fm2plan.mission.TeamConfig`) splits the search zones into one
sector per team (:func:`fm2plan.coverage.sectors.split_sectors`, balanced on each team's estimated
mission time). Every team is then a one-team mission (:meth:`Mission.team_mission`: its launch,
formation and a seed derived from the mission's and its index) whose zigzag, smooth and
formation stages (with sorties when it has a launch site) run on its sector alone. The teams are
independent once the sectors exist, so they are planned in parallel:

- serially (``workers=1``),
- in a local process pool (``workers=N``, default the CPU count),
- or on an existing Dask distributed cluster (``scheduler="tcp://host:8786"``): the planning
  inputs (the DEM window on the planning grid, the probability, the airspace) are sent to the
  workers as data (``Client.scatter``), never as paths that exist only here.

Each team's plan is a pure function of its inputs, so the three ways give the same bytes.

Deconfliction: every two UAVs of different teams are checked over the common timeline (the
closest approach of two linearly moving points over every common interval, as within a
formation). A team whose tracks come closer than ``min_separation_m`` to an earlier team's is
delayed, by whole steps of :data:`DELAY_STEP_S`, until none does (at most
:data:`MAX_DELAY_STEPS`; beyond that the plan is refused, never written).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from fm2plan.core.clearance import widest_offset_m
from fm2plan.core.model import Formation, Track
from fm2plan.coverage.sensors import route_spacing_of
from fm2plan.errors import Fm2planError, InfeasibleError
from fm2plan.mission import Mission

log = logging.getLogger(__name__)

#: A team in conflict with an earlier one starts this much later, step by step.
DELAY_STEP_S = 60.0
MAX_DELAY_STEPS = 240


@dataclass
class TeamsResult:
    """The plan of every team and what ties them together."""

    inputs: object  # pipeline.Inputs
    mixture: object
    zones: object  # the whole search zones
    sectors: list  # fm2plan.coverage.sectors.Sector, one per team
    missions: list[Mission]  # each team's own mission
    results: list  # pipeline.Result per team (inputs attached)
    delays_s: list[float]  # start delay of each team
    min_separation_across_m: float = math.inf
    timings_s: dict[str, float] = field(default_factory=dict)

    @property
    def makespan_s(self) -> float:
        return max((float(r.formation.tracks[0].t[-1]) for r in self.results), default=0.0)


def plan_team(mission: Mission, inputs, zones, others=None, clearance=None):
    """One team's zigzag, smooth and formation stages on its sector (a pure function of its
    arguments: the worker task of every executor). ``clearance``: the team's
    (:func:`fm2plan.plan.team.build_clearance`), built here when not given. Returns a
    ``pipeline.Result`` without its inputs and zones (the caller has them)."""
    import time

    from fm2plan.plan import team as pipeline

    result = pipeline.Result(inputs=None, zones=zones)
    t = time.perf_counter()
    if clearance is None:  # the team's shape sets its margins
        clearance = pipeline.build_clearance(mission, inputs)
    prob = pipeline.zone_weight(mission, inputs) if mission.coverage.pattern == "pos" else None
    result.zigzag = pipeline.zigzag_stage(
        mission, inputs, zones, others=others, clearance=clearance, prob=prob
    )
    result.timings_s["zigzag"] = time.perf_counter() - t
    t = time.perf_counter()
    result.leader = pipeline.smooth_stage(mission, inputs, result.zigzag, clearance=clearance)
    result.timings_s["smooth"] = time.perf_counter() - t
    t = time.perf_counter()
    result.formation = pipeline.formation_stage(
        mission, inputs, result.leader, zigzag=result.zigzag, clearance=clearance, prob=prob
    )
    result.timings_s["formation"] = time.perf_counter() - t
    result.zones = None  # the caller has them: not sent back from a worker
    return result


def _team_task(args):
    """One team's plan with one BLAS thread and one thread of our own (:mod:`fm2plan.runtime.threads`):
    two processes on two cores would otherwise each spin two, and the same thread count every
    way keeps the same bytes. An :class:`Fm2planError` is returned, not raised (carried back
    whole, with its field name and message)."""
    from threadpoolctl import threadpool_limits

    from fm2plan.runtime.threads import limited

    try:
        with threadpool_limits(limits=1), limited(1):
            return plan_team(*args)
    except Fm2planError as e:  # carried back whole (field names, messages)
        return e


def run_tasks(
    tasks: Sequence[tuple], *, workers: int | None = None, scheduler=None, shared=None, weights=None
) -> list:
    """Every team's plan (:func:`plan_team` of each ``(mission, inputs, zones, others,
    clearance)``)
    serially, on ``workers`` cores (:func:`fm2plan.runtime.pool.run_tasks`) or on a Dask cluster
    (:func:`fm2plan.runtime.dask.run_on_dask`); results in task order, an error as a value.
    ``shared`` is the inputs object, sent once to a cluster; ``weights`` (e.g. the sectors'
    estimated times) balance the cores."""
    if scheduler is not None and scheduler != "":
        from fm2plan.runtime.dask import run_on_dask

        return run_on_dask(_team_task, tasks, scheduler, shared, weights)
    from fm2plan.runtime.pool import run_tasks as run_local

    return run_local(_team_task, tasks, workers=workers, weights=weights)


def plan_teams(
    mission: Mission,
    *,
    workers: int | None = None,
    scheduler=None,
    progress: Callable[[str], None] | None = None,
    inputs=None,
) -> TeamsResult:
    """Every team's plan, deconflicted (module notes). ``scheduler``: a Dask scheduler's address,
    or a ``dask.distributed.Client`` to plan with (kept open: a service planning many missions
    connects once).

    Raises
    ------
    MissionError, InputError, InfeasibleError
        As the one-team stages, the first team's error naming its team (``teams[k]``).
    """
    import time

    from fm2plan.coverage.sectors import split_sectors
    from fm2plan.flight.sorties import endurance_budget_s
    from fm2plan.flight.time_model import TimeModel
    from fm2plan.plan import team as pipeline

    timings = {}
    t0 = time.perf_counter()
    if inputs is None:
        inputs = pipeline.load_inputs(mission)
    timings["inputs"] = time.perf_counter() - t0
    if progress is not None:
        progress("fit")
    t = time.perf_counter()
    t = time.perf_counter()
    clearance = pipeline.build_clearance(mission, inputs)
    t_clearance = time.perf_counter() - t
    base = pipeline.run(mission, until="skeleton", inputs=inputs, clearance=clearance)
    timings["fit"] = base.timings_s.get("fit", 0.0)
    timings["skeleton"] = base.timings_s.get("skeleton", 0.0) + t_clearance
    if progress is not None:
        progress("sectors")
    t = time.perf_counter()
    K = len(mission.teams)
    missions = _apart([mission.team_mission(k) for k in range(K)], inputs)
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
    # over the terrain: vertical rates count on a mountain
    timer = TimeModel(inputs.terrain, mission.envelope, mission.flight.height_agl_m)
    sectors = split_sectors(
        base.zones,
        base.prob,
        K,
        lane_spacing_m=route_spacing_of(mission),
        cruise_mps=mission.envelope.cruise_speed_mps,
        gap_m=gap,
        launch_xy=launches,
        sortie_s=endurance_budget_s(f),
        turnaround_s=f.turnaround_s,
        lane_end_m=pipeline.turnaround_m(mission, inputs),
        path_timer=timer,
        balance="rate" if mission.coverage.pattern == "pos" else "time",
    )
    timings["sectors"] = time.perf_counter() - t
    if progress is not None:
        progress("teams")
    t = time.perf_counter()
    # the links between a sector's pieces go around the other teams' cells
    cells = [s.zones.labels > 0 for s in sectors]
    # each team's clearance, built here once per shape for the local executors (their workers
    # inherit it); Dask workers build their own (a clearance holds grid-sized arrays the
    # scattered inputs do not carry)
    clearances: list = [None] * K
    if scheduler is None or scheduler == "":
        built = {pipeline.clearance_key(mission): clearance}
        for k, m in enumerate(missions):
            key = pipeline.clearance_key(m)
            if key not in built:
                built[key] = pipeline.build_clearance(m, inputs)
            clearances[k] = built[key]
    tasks = [
        (
            missions[k],
            inputs,
            sectors[k].zones,
            np.logical_or.reduce([c for j, c in enumerate(cells) if j != k]) if K > 1 else None,
            clearances[k],
        )
        for k in range(K)
    ]
    out = run_tasks(
        tasks, workers=workers, scheduler=scheduler, shared=inputs, weights=[s.estimated_s for s in sectors]
    )
    for k, r in enumerate(out):
        if isinstance(r, Fm2planError):
            where = f"teams[{k}]" + (f".{r.where}" if getattr(r, "where", None) else "")
            raise type(r)(f"{mission.teams[k].name}: {r.message}", where) from None
        r.inputs = inputs
        r.mixture = base.mixture
        r.zones = sectors[k].zones
    timings["teams"] = time.perf_counter() - t
    if progress is not None:
        progress("deconflict")
    t = time.perf_counter()
    delays, sep = deconflict([r.formation for r in out], mission.formation.min_separation_m)
    for r, d in zip(out, delays):
        if d:
            r.formation = shifted(r.formation, d)
    timings["deconflict"] = time.perf_counter() - t
    return TeamsResult(
        inputs=inputs,
        mixture=base.mixture,
        zones=base.zones,
        sectors=sectors,
        missions=missions,
        results=out,
        delays_s=delays,
        min_separation_across_m=sep,
        timings_s=timings,
    )


def _apart(missions: list[Mission], inputs) -> list[Mission]:
    """Teams that share a launch site stand side by side there: the j-th one of a site moves
    ``j`` times the room of a formation (its width and two separations) east (west when the map
    ends), so no two teams' UAVs ever stand at the same spot."""
    from fm2plan.mission import LaunchConfig

    t = inputs.terrain
    seen: dict = {}
    out = []
    for m in missions:
        if m.launch is None:
            out.append(m)
            continue
        j = seen.get(m.launch.at, 0)
        seen[m.launch.at] = j + 1
        if j == 0:
            out.append(m)
            continue
        room = widest_offset_m(m.offsets) * 2.0 + 3.0 * m.formation.min_separation_m
        x, y = t.from_lonlat(*m.launch.at)
        for sign in (1.0, -1.0):
            nx = float(x[0]) + sign * j * room
            if bool(t.grid.contains(nx, float(y[0]))):
                break
        lon, lat = t.to_lonlat(nx, float(y[0]))
        at = (round(float(lon[0]), 7), round(float(lat[0]), 7))
        log.info(
            "teams: %s stands %.0f m %s of the shared launch site",
            m.name,
            j * room,
            "east" if sign > 0 else "west",
        )
        out.append(replace(m, launch=LaunchConfig(at=at)))
    return out


def shifted(form: Formation, delay_s: float) -> Formation:
    """The same plan starting ``delay_s`` later (every time and sortie moved)."""
    tracks = [replace(tr, t=tr.t + delay_s) for tr in form.tracks]
    sorties = [
        replace(
            s,
            t_start_s=s.t_start_s + delay_s,
            t_end_s=s.t_end_s + delay_s,
            survey_t_s=(s.survey_t_s[0] + delay_s, s.survey_t_s[1] + delay_s),
        )
        for s in form.sorties
    ]
    return replace(form, tracks=tracks, sorties=sorties)


def cross_separation(a: Sequence[Track], b: Sequence[Track]) -> float:
    """Smallest distance between any UAV of ``a`` and any of ``b`` at any common instant (both
    moving linearly between their rows: :func:`fm2plan.core.measures.min_pairwise_distance` of each
    pair, the same bits, as one kernel walking both time bases); inf when they share no time."""
    from fm2plan._kernels.checks import pair_min_distance

    best = math.inf
    for p in a:
        tp, xp = np.ascontiguousarray(p.t, np.float64), np.ascontiguousarray(p.xyz, np.float64)
        for q in b:
            if max(p.t[0], q.t[0]) <= min(p.t[-1], q.t[-1]):
                best = min(
                    best,
                    pair_min_distance(
                        tp,
                        xp,
                        np.ascontiguousarray(q.t, np.float64),
                        np.ascontiguousarray(q.xyz, np.float64),
                        best,
                    ),
                )
    return best


def deconflict(forms: Sequence[Formation], min_separation_m: float) -> tuple[list[float], float]:
    """Start delays (seconds, whole :data:`DELAY_STEP_S`) that keep every two UAVs of different
    teams ``min_separation_m`` apart, and the smallest such distance with them.

    Team 0 starts at 0; each next team takes the first delay under which it keeps clear of every
    earlier team (already placed). :func:`cross_separation` skips the stretches of time where
    two UAVs' bounding boxes are already farther apart than the least distance found.
    """
    delays: list[float] = []
    placed: list[Formation] = []
    worst = math.inf
    for k, f in enumerate(forms):
        for step in range(MAX_DELAY_STEPS + 1):
            d = step * DELAY_STEP_S
            g = shifted(f, d) if d else f
            sep = min((cross_separation(g.tracks, h.tracks) for h in placed), default=math.inf)
            if sep >= min_separation_m:
                break
        else:
            raise InfeasibleError(
                f"team {k + 1} comes within {sep:.0f} m of another team's UAVs "
                f"whatever its start delay (up to "
                f"{MAX_DELAY_STEPS * DELAY_STEP_S:.0f} s)",
                "teams",
            )
        if d:
            log.info("teams: team %d starts %.0f s later (deconfliction)", k + 1, d)
        delays.append(d)
        placed.append(g)
        worst = min(worst, sep)
    return delays, worst
