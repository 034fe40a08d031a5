"""A mission with a launch site flown as sorties: cut, planned and stitched (orchestration).

The survey is cut at lane ends into flights that fit the battery (:mod:`fm2plan.flight.sorties`,
module notes). Each sortie's transit out, survey and return are three 2D paths
(:mod:`fm2plan.flight.transit`), smoothed apart (:func:`fm2plan.flight.smooth.smooth`), joined,
and planned as one flight of the whole formation with its take-off and landing
(:func:`fm2plan.flight.formation.formation` with :class:`fm2plan.flight.takeoff_landing.Ends`).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

import numpy as np

from fm2plan.core.clearance import Clearance
from fm2plan.core.model import TRANSIT, Formation, Path2D, Path3D
from fm2plan.errors import InfeasibleError
from fm2plan.flight import sorties as S
from fm2plan.flight.formation.config import transit_scale
from fm2plan.flight.sites import sortie_sites
from fm2plan.flight.takeoff_landing import STAGGER, Ends, runway_lengths
from fm2plan.flight.time_model import SortieEstimate, TimeModel, transit_path
from fm2plan.flight.transit import (
    STUB_TURN_DEG,
    TransitLevel,
    arrival,
    departure,
    joined,
    path2d,
    polyline_length,
    route_transit,
    turn_width,
)
from fm2plan.plan.links import linked_pieces
from fm2plan.plan.options import formation_options, smooth_options

log = logging.getLogger(__name__)

__all__ = ["plan_sorties"]


def plan_sorties(
    mission,
    inputs,
    zigzag: Path2D,
    clearance: Clearance,
    progress: Callable[[float], None] | None = None,
    *,
    prob: np.ndarray | None = None,
) -> Formation:
    """The whole mission, launch to last landing, as one timeline of every UAV.

    Parameters
    ----------
    mission : Mission
        A one-team mission with ``launch``.
    inputs : Inputs
        Its inputs (:func:`fm2plan.plan.team.load_inputs`).
    zigzag : Path2D
        The survey (``zigzag`` stage).
    clearance : Clearance
        Its clearance (:func:`fm2plan.plan.team.clearance`).
    progress : callable, optional
        Called with the share of the zigzag planned (0..1) after each sortie.
    prob : ndarray, shape (nx, ny), optional
        The probability per planning cell the zones were drawn from
        (:func:`fm2plan.plan.team.zone_weight`): with it, under
        ``coverage.pattern: pos`` the sorties, when each starts and ends at the same site, are
        flown in decreasing probability found per second, each sortie's passes measured with the
        mission's sensor as the report measures them (:func:`fm2plan.flight.sorties.blackwell_order`).

    Returns
    -------
    Formation
        Tracks of the whole timeline with ``phase`` and ``sortie``; ``sorties`` one per flight.

    Raises
    ------
    InfeasibleError
        The endurance is too short for one lane (naming ``flight.endurance_s`` and the minimum
        endurance that would do), or a take-off or landing cannot be flown.
    """
    terrain = inputs.terrain

    def sites_of(**kw):
        return sortie_sites(mission, terrain, inputs.airspace, zigzag, clearance, **kw)

    try:
        return _plan_sorties(mission, inputs, zigzag, clearance, progress, prob=prob, sites=sites_of())
    except InfeasibleError as e:
        if not (mission.envelope.fixed_wing and _runway_refusal(e)):
            raise
        first = e
    # the run the rule laid at the site (square to the survey, else the flattest) cannot take the
    # runway's climb-out or approach: lay it along a heading where the runway fits, and if that
    # plan is refused too, along the next such heading (RUNWAY_TRIES at most)
    from fm2plan.flight.sites import among, run_check, runway_checker

    log.info("sorties: %s; the run is laid again where the runway fits", first.message)
    fits = runway_checker(mission, terrain, clearance)
    tried: list[np.ndarray] = []
    last = None
    for _ in range(RUNWAY_TRIES):
        sites = sites_of(fit_runway=True, exclude=tuple(tried))
        u = sites.u_launch
        if among(u, tried) or not (fits(sites.launch, u) or fits(sites.launch, u, spread=False)):
            break  # no heading left whose runway fits
        try:
            return _plan_sorties(mission, inputs, zigzag, clearance, progress, prob=prob, sites=sites)
        except InfeasibleError as again:
            last = again
            tried.append(u)
            log.info(
                "sorties: along %.0f°: %s",
                (90.0 - math.degrees(math.atan2(u[1], u[0]))) % 360.0,
                again.message,
            )
    if last is not None:
        raise last  # laid where its runway fits, the plan is refused further on
    length, _ = run_check(mission, terrain, clearance)
    raise InfeasibleError(
        f"{first.message}: no run heading through the site (15° apart) lets the fixed-wing's "
        f"runway clear the ground; it needs a straight run of {2 * length:.0f} m on even ground "
        "(or a multirotor)",
        first.where,
    ) from None


#: Headings whose runway fits tried at a fixed-wing's site after the rule's run is refused.
RUNWAY_TRIES = 4


def _runway_refusal(e: InfeasibleError) -> bool:
    """A refusal of a fixed-wing's runway at its site (its climb-out or approach)."""
    return e.where == "launch.at" and e.at is None and "runway" in e.message


def _plan_sorties(mission, inputs, zigzag, clearance, progress, *, prob, sites) -> Formation:
    """:func:`plan_sorties` from the launch and landing ``sites``
    (:func:`fm2plan.flight.sites.sortie_sites`: where their runs are laid)."""
    from fm2plan.flight.formation import formation, sample_mask
    from fm2plan.flight.smooth import smooth

    terrain = inputs.terrain
    f = mission.flight
    env = mission.envelope
    min_separation_m = mission.formation.min_separation_m
    tube_radius_m = mission.smoothing.tube_radius_m
    cell_z_m = mission.terrain.cell_z_m
    budget_s = S.endurance_budget_s(f)
    room = clearance.no_fly_transit
    obstacle_top = clearance.obstacle_top
    smooth_kw = smooth_options(mission, clearance)
    formation_kw = formation_options(mission, clearance)

    def route(xy):
        return route_transit(xy, room, inputs.grid)

    off = np.asarray(mission.offsets, float).reshape(-1, 3)
    step = 0.5 * min(float(terrain.grid.cell), float(cell_z_m))
    stub, glide, roll = runway_lengths(
        env,
        off,
        height_agl_m=f.height_agl_m,
        cycle_s=mission.formation.cycle_s,
        tube_radius_m=tube_radius_m,
        cell_m=terrain.grid.cell,
        cell_z_m=cell_z_m,
    )
    ends_gap = glide + roll
    turn_w = turn_width(
        off,
        lane_spacing_m=zigzag.lane_spacing_m,
        tube_radius_m=tube_radius_m,
        cell_m=terrain.grid.cell,
        min_separation_m=min_separation_m,
    )

    # under pos a multirotor's UAVs climb and descend at the sites all at once, from their own
    # spots, it turns at a stub's end toward a target up to STUB_TURN_DEG without the U-turn
    # lane, and it flies its transits with its shape closed, their bounds those of each UAV's
    # own slot (a fixed-wing, and the paper pattern's bytes, keep one after the other, the
    # square rule, the whole shape and the formation's reach)
    together = mission.coverage.pattern == "pos" and not env.fixed_wing
    closed = off * transit_scale(off, min_separation_m) if together else off
    transit = TransitLevel.of(mission, clearance, closed, cell_m=terrain.grid.cell, per_slot=together)
    turn_deg = STUB_TURN_DEG if together else 90.0
    V = zigzag.xy
    cuts = S.lane_ends(zigzag)
    est = SortieEstimate(
        TimeModel(terrain, env, float(f.height_agl_m)),
        zigzag,
        sites,
        stub_m=stub,
        ends_gap_m=ends_gap,
        n_uav=1 + len(off),
        room=room,
        grid=inputs.grid,
        transit=transit,
        together=together,
    )

    def leg(p: Path3D, where: str) -> Path3D:
        """The smoothed leg ``p`` at its transit level (``transit.mode``)."""
        return transit_path(p, terrain, env, transit, where=where)

    def plan(a: int, b: int, first: bool):
        site_from = sites.launch if first else sites.landing
        u_from = sites.u_launch if first else sites.u_landing
        n_from = sites.n_launch if first else sites.n_landing
        site_to, u_to = sites.landing, sites.u_landing
        start = site_from + ends_gap * u_from
        end = site_to - ends_gap * u_to
        out = route(np.vstack([start, *departure(start, u_from, stub, V[a], turn_w, n_from, turn_deg), V[a]]))
        back_leg = route(
            np.vstack([V[b], *arrival(end, u_to, stub, V[b], turn_w, sites.n_landing, turn_deg), end])
        )
        # three paths smoothed apart, so a transit crossing the survey's lanes keeps its whole
        # tube (where parts of one path come close the tube narrows); the survey piece is the
        # zigzag's own vertices
        survey_kind = zigzag.kind[a : b + 1].copy()
        survey_kind[-1] = TRANSIT
        parts = [
            (out, np.full(len(out), TRANSIT, np.int8)),
            (V[a : b + 1], survey_kind),
            (back_leg, np.full(len(back_leg), TRANSIT, np.int8)),
        ]
        survey = None
        if together:  # its long links between zones flown as transits (fm2plan.plan.links)
            survey = linked_pieces(mission, inputs, path2d(*parts[1], zigzag.lane_spacing_m), clearance)
        if survey is None:
            survey = [smooth(path2d(*parts[1], zigzag.lane_spacing_m), terrain, **smooth_kw)], [False]
        out_leg, back = (
            smooth(path2d(xy, k, zigzag.lane_spacing_m), terrain, **smooth_kw) for xy, k in parts[::2]
        )
        # the transits at their level are flown at their speed (TransitLevel.speed_mps: under pos
        # a multirotor's the envelope's maximum, else the cruise speed; the survey at its clearance's)
        leader = joined(
            [leg(out_leg, "transit out"), *survey[0], leg(back, "return")], [True, *survey[1], True]
        )
        fast = leader.fast
        key_from = "launch" if first and not same_site else "landing"
        ends = Ends(
            terrain,
            env,
            step_m=step,
            sep=min_separation_m,
            u_from=u_from,
            u_to=u_to,
            glide_m=glide,
            roll_m=roll,
            obstacle_top=obstacle_top,
            home_from=homes.get(key_from),
            home_to=homes.get("landing"),
            same_site=same_site,
            stagger=0.0 if together else STAGGER,
        )
        form = formation(
            leader, terrain, ends=ends, full_speed=fast, compact_transit=together, **formation_kw
        )
        if not env.fixed_wing:
            ends.keys = (key_from, "landing")
        links = None
        if len(survey[0]) > 1:  # its survey's links flown as transits, on the leader's samples
            K = len(form.tracks[0].t) - ends.a - ends.b
            links = sample_mask(leader, fast, K)
        return form, ends, (polyline_length(out), polyline_length(back_leg), V[a], V[b], links)

    def too_short(air, a, b, first, failed):
        lanes, guess, order = S.single_lane_sorties(est, cuts)
        planned, legs = {}, {(a, b): S.leg_times(*failed)}

        def plan_lane(i):
            a_, b_, f_ = lanes[int(i)]
            if (a_, b_) == (a, b):
                return
            form_, ends_, marks_ = plan(a_, b_, f_)
            planned[int(i)] = S.battery_s(form_, ends_)
            legs[int(i)] = S.leg_times(form_, ends_, marks_)

        if len(lanes) <= S.CHECK_LANES + S.MORE_LANES:  # few lanes: plan every one
            order = np.argsort(-guess)
        for i in order:
            plan_lane(i)
        # a lane only estimated could set the figure: plan it too (a few times at most), so the
        # figure and the message are those of planned sorties
        for _ in range(S.MORE_LANES):
            seen = [int(i) for i in order] + list(planned)
            ratio_ = max([air / est.airborne(a, b, first)] + [planned[i] / guess[i] for i in planned])
            rest = [i for i in range(len(guess)) if i not in seen]
            worst = max([air] + list(planned.values()))
            if not rest:
                break
            i = max(rest, key=lambda j: guess[j])
            if S.ESTIMATE_DOUBT * ratio_ * guess[i] <= worst:
                break
            order = np.append(order, i)
            plan_lane(i)
        return S.too_short(
            guess,
            order,
            planned,
            air / est.airborne(a, b, first),
            budget_s,
            f.reserve,
            air,
            (a, b),
            lanes=lanes,
            legs=legs,
            sortie=len(pieces) + 1,
        )

    homes: dict = {}  # a multirotor's ground spots at each site, fixed by its first sortie
    same_site = bool(np.allclose(sites.launch, sites.landing))
    pieces = []
    # under pos a sortie that stepped back is lengthened again (module fm2plan.flight.sorties);
    # the paper pattern keeps the split, and the bytes, of before
    lengthen = mission.coverage.pattern == "pos"
    a, first, ratio = 0, True, 1.0
    n_last = len(V) - 1
    while a < n_last:
        later = cuts[cuts > a]
        if budget_s is None:
            b = n_last
        else:
            if lengthen:
                # under pos a sortie does not cross a link a fresh sortie from the site would
                # fly more cheaply (S.sortie_ends)
                later = S.sortie_ends(zigzag, later, sites.landing)
            b = S.last_fit(est, a, later, first, ratio, budget_s)
        over = None  # the lane end last planned over the budget
        while True:
            form, ends, marks = plan(a, b, first)
            air = S.battery_s(form, ends)
            if budget_s is None or air <= budget_s:
                break
            if b == later[0]:
                raise too_short(air, a, b, first, (form, ends, marks))
            over = b
            r = air / est.airborne(a, b, first)
            b = S.last_fit(est, a, later[later < b], first, r, budget_s)
            log.info(
                "sorties: %.0f s airborne is over the %.0f s budget; ending the sortie "
                "earlier, at zigzag vertex %d",
                air,
                budget_s,
                b,
            )
        if lengthen and over is None and budget_s is not None and b < n_last:
            # grown on its own ratio of planned to estimated time: the previous sortie's, which
            # chose b, may overstate this one's (a last lane left for a sortie of its own)
            c = S.grown_end(est, a, b, later, first, air, budget_s)
            if c is not None:
                got = plan(a, c, first)
                air_c = S.battery_s(got[0], got[1])
                if air_c <= budget_s:
                    b, (form, ends, marks), air = c, got, air_c
                else:
                    over = c
        if lengthen and over is not None:
            # the lane ends the step back skipped, planned by bisection: the largest that fits
            between = S.extensions(zigzag, cuts, b, over)
            while len(between):
                c = int(between[len(between) // 2])
                got = plan(a, c, first)
                air_c = S.battery_s(got[0], got[1])
                if air_c <= budget_s:
                    b, (form, ends, marks), air = c, got, air_c
                    between = between[between > c]
                else:
                    between = between[between < c]
        ratio = air / max(est.airborne(a, b, first), 1e-9)
        if not env.fixed_wing:
            homes.setdefault(ends.keys[0], ends.spots_from)
            homes.setdefault(ends.keys[1], ends.spots_to)
        pieces.append((a, b, form, ends, marks, air))
        log.info("sortie %d: zigzag vertices %d-%d, %.0f s airborne", len(pieces), a, b, air)
        if progress is not None:
            progress(b / n_last)
        # the next sortie resumes where the next lane starts: the link to it is its transit
        a, first = S.next_lane(zigzag, b), False
    pos = mission.coverage.pattern == "pos" and prob is not None
    if pos and len(pieces) > 1 and _interchangeable(sites, same_site):
        from fm2plan.coverage.pod import pass_events
        from fm2plan.coverage.sensors import sensor_for

        sensor = sensor_for(mission)
        pods = [pass_events(p[2].tracks, sensor, inputs.grid, terrain.height).pod() for p in pieces]
        order = S.blackwell_order(pods, prob, [p[5] for p in pieces], f.turnaround_s)
        if np.any(order != np.arange(len(pieces))):
            log.info(
                "sorties: flown in the order %s of probability found per second", [int(k) + 1 for k in order]
            )
            pieces = [pieces[int(k)] for k in order]
    return S.stitch(pieces, terrain, f.turnaround_s, env, endurance_budget=budget_s)


def _interchangeable(sites, same_site: bool) -> bool:
    """Every sortie planned from the site back to it the same way, whichever it is flown: one
    site for launch and landing, with the same runway and U-turn side."""

    def same(a, b) -> bool:
        return (a is None and b is None) or (a is not None and b is not None and bool(np.allclose(a, b)))

    return same_site and same(sites.u_launch, sites.u_landing) and same(sites.n_launch, sites.n_landing)
