"""Sorties: the survey cut at lane ends into flights that fit the battery, and their timeline.

A mission with ``launch`` is flown as sorties (planned by :func:`fm2plan.plan.sorties.plan_sorties`).
Each one is a single airborne path for the whole formation: take-off
(:mod:`fm2plan.flight.takeoff_landing`), transit from the site to where the survey resumes
(:mod:`fm2plan.flight.transit`), the survey (the zigzag's own vertices from the sortie's first
lane end to its last), the return and the landing. The formation stage times all of it in one
pass (:func:`fm2plan.numerics.timing.time_optimal`, from rest to rest), so every row of every
phase keeps the envelope. Between sorties the UAVs stand ``turnaround_s`` on the ground
(battery swap). The next sortie takes off from the landing site and resumes at the zigzag
vertex where the last one ended, so the union of the sorties' surveys is the zigzag, each lane
once. Under ``coverage.pattern: pos``, when every sortie starts and ends at the same site, they
are then flown in decreasing probability found per second of their turn (:func:`blackwell_order`).

Sortie boundaries fall at lane ends (:func:`lane_ends`: a zigzag vertex where a transect ends).
Under ``coverage.pattern: pos`` a long transect is cut in pieces first (:func:`split_lanes`,
:data:`RESUME_PIECE_S`), so a sortie may end within a lane and the next one resume there.
The greedy split takes, from each resume point, the farthest lane end whose estimated airborne
time fits the budget (:func:`endurance_budget_s`, :func:`last_fit`), plans that sortie and, if
the planned battery use (:func:`battery_s`: the longest of its UAVs, from its ground row before
lift-off to the one after touchdown) is over the budget, steps back one lane end and plans
again. Under ``coverage.pattern: pos`` the sortie that stepped back is then lengthened to the
farthest lane end before the one planned over the budget whose sortie, planned, fits
(bisection over :func:`extensions`): the step back scales every estimate by the ratio measured
on the longer sortie, and on rugged missions it ended first sorties 400 s early. Estimates
(:class:`fm2plan.flight.time_model.SortieEstimate`): the lifted zigzag timed as one UAV stopping
at every corner, the transits as their geodesic length around the no-fly zones, the take-offs
and landings at the vertical rates, all scaled by the largest ratio of planned to estimated
time seen so far.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from fm2plan.core.envelope import Envelope
from fm2plan.core.geometry import true_runs
from fm2plan.core.model import (
    GROUND,
    LANDING,
    RETURN,
    SURVEY,
    TAKEOFF,
    TRANSECT,
    TRANSIT_OUT,
    Formation,
    Path2D,
    Sortie,
    Track,
)
from fm2plan.errors import InfeasibleError
from fm2plan.flight.takeoff_landing import Ends, uav_name
from fm2plan.flight.transit import polyline_length

log = logging.getLogger(__name__)

#: a sortie is flown before one planned ahead of it when its probability per second is more
#: than ``1 + RATE_TOL`` times that one's (:func:`blackwell_order`)
RATE_TOL = 0.1

__all__ = [
    "CHECK_LANES",
    "ESTIMATE_DOUBT",
    "MORE_LANES",
    "LEGS",
    "RATE_TOL",
    "RESUME_PIECE_S",
    "airborne_s",
    "battery_s",
    "blackwell_order",
    "endurance_budget_s",
    "extensions",
    "grown_end",
    "lane_ends",
    "last_fit",
    "leg_times",
    "next_lane",
    "single_lane_sorties",
    "sortie_ends",
    "split_lanes",
    "stitch",
    "too_short",
]


def endurance_budget_s(flight) -> float | None:
    """The airborne time a sortie may use, seconds: ``endurance_s * (1 - reserve)`` of the
    mission's ``flight`` section; None without an endurance (one flight)."""
    return None if flight.endurance_s is None else flight.endurance_s * (1.0 - flight.reserve)


def lane_ends(path: Path2D) -> np.ndarray:
    """Zigzag vertices where a transect ends, or where one transect runs on into the next (a
    polyline lane's inner vertices, the ``pos`` pattern's strips), and the last vertex: where
    sorties may end (the next one resumes there)."""
    k = path.kind
    n = len(k)
    i = np.arange(1, n)
    ends = i[k[:-1] == TRANSECT]
    return np.unique(np.concatenate([ends, [n - 1]])).astype(int)


#: under ``coverage.pattern: pos`` a transect flown in more than this, seconds (one UAV over
#: the terrain, :class:`fm2plan.flight.time_model.TimeModel`), is cut into pieces
#: (:func:`split_lanes`) where a sortie may end and the next resume: a twelfth of a 30-minute
#: battery's budget. It does not depend on the endurance, so the endurance a too-short
#: message states plans the same pieces (a share of the budget did not: 650 s was refused
#: where 640 s had been stated)
RESUME_PIECE_S = 120.0


def split_lanes(path: Path2D, t_vertex: np.ndarray, piece_s: float) -> Path2D:
    """``path`` with each transect (a ``TRANSECT`` segment) flown in more than ``piece_s``
    seconds (``t_vertex``: the time at each vertex, :class:`fm2plan.flight.time_model.
    TimeModel`) cut into the fewest pieces of equal length, each flown in no more: vertices on
    the lane, of its kind and zone, where a sortie may end and the next resume
    (:func:`lane_ends`). A sortie that ended at lane ends only left room for a lane unused:
    on a canyon's long lanes its first sortie flew one lane in 986 s of a 1,440 s budget,
    the next lane alone needing 662 s of survey."""
    t = np.asarray(t_vertex, float)
    kind = np.asarray(path.kind)
    n = np.ones(len(kind) - 1, int)
    lane = kind[:-1] == TRANSECT
    n[lane] = np.maximum(1, np.ceil(np.diff(t)[lane] / piece_s - 1e-9)).astype(int)
    if np.all(n == 1):
        return path
    seg = np.repeat(np.arange(len(n)), n)  # the segment of each new vertex (all but the last)
    f = (np.arange(len(seg)) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n)
    xy = path.xy[seg] + f[:, None] * (path.xy[seg + 1] - path.xy[seg])
    return Path2D(
        xy=np.vstack([xy, path.xy[-1:]]),
        kind=np.concatenate([kind[seg], kind[-1:]]).astype(kind.dtype),
        zone=np.concatenate([np.asarray(path.zone)[seg], np.asarray(path.zone)[-1:]]),
        lane_spacing_m=path.lane_spacing_m,
    )


def last_fit(estimate, a: int, candidates, first: bool, ratio: float, budget_s: float) -> int:
    """The last of the lane ends ``candidates`` (ascending, after ``a``) whose estimated airborne
    time from ``a``, scaled by ``ratio``, fits ``budget_s``; the first candidate if none does.
    The candidates are tried from the last one back, and one whose lower bound
    (``estimate.airborne_at_least``, where the estimate has one) is over the budget is not
    estimated: the same answer without routing every return leg."""
    at_least = getattr(estimate, "airborne_at_least", None)
    for c in reversed(list(candidates)):
        if at_least is not None and ratio * at_least(a, c, first) > budget_s:
            continue
        if ratio * estimate.airborne(a, c, first) <= budget_s:
            return c
    return candidates[0]


def grown_end(estimate, a: int, b: int, candidates, first: bool, air_s: float, budget_s: float) -> int | None:
    """The farthest lane end of ``candidates`` after ``b`` that a sortie from ``a`` planned to
    ``b`` in ``air_s`` seconds airborne may be grown to, scaled by its own ratio of planned to
    estimated time, within ``budget_s``; None if none is. ``b`` was chosen on the previous
    sortie's ratio (:func:`last_fit`), which may overstate this one's: a rugged mission's first
    sortie ran 22 % over its estimate and the second, scaled by that, left its last lane to a
    sortie of its own (684 s airborne for 75 s of survey)."""
    more = np.asarray(candidates, int)
    more = more[more > b]
    if not len(more):
        return None
    own = air_s / max(estimate.airborne(a, b, first), 1e-9)
    c = last_fit(estimate, a, more, first, own, budget_s)
    return int(c) if own * estimate.airborne(a, c, first) <= budget_s else None


def extensions(path: Path2D, cuts, b: int, over: int) -> np.ndarray:
    """The lane ends of ``cuts`` after ``b`` and before ``over`` (ascending) to which a sortie
    ending at ``b`` may be lengthened: those whose extension, the zigzag from ``b`` to them,
    flies at least as far along transects as along links (a sortie is not lengthened by a link
    between two zones, which a fresh sortie from the site may shorten)."""
    cuts = np.asarray(cuts, int)
    c = cuts[(cuts > b) & (cuts < over)]
    return c[_along_lanes(path, c, b)]


def sortie_ends(path: Path2D, cuts, site) -> np.ndarray:
    """The lane ends of ``cuts`` (ascending) a sortie may end at, under ``pos``: the first one,
    and those it reaches before a link (from a lane end to the next lane's start) longer than
    the straight way from ``site`` (2,) to that lane. A fresh sortie from the site reaches the
    lanes beyond such a link at less cost, with all of them, instead of one sortie crossing
    it for a lane or two and the next one resuming behind it."""
    cuts = np.asarray(cuts, int)
    site = np.asarray(site, float)
    keep = 1
    for prev in cuts[:-1]:
        n = next_lane(path, int(prev))
        if polyline_length(path.xy[int(prev) : n + 1]) > float(np.hypot(*(path.xy[n] - site))):
            break
        keep += 1
    return cuts[:keep]


def _along_lanes(path: Path2D, c: np.ndarray, b: int) -> np.ndarray:
    """For each vertex of ``c`` (ascending, after ``b``): whether the zigzag from ``b`` to it
    flies at least as far along transects as along links."""
    if not len(c):
        return np.zeros(0, bool)
    seg = np.hypot(*np.diff(path.xy[b : int(c[-1]) + 1], axis=0).T)
    lane = path.kind[b : int(c[-1])] == TRANSECT
    on = np.concatenate([[0.0], np.cumsum(np.where(lane, seg, 0.0))])
    off = np.concatenate([[0.0], np.cumsum(np.where(lane, 0.0, seg))])
    k = c - b
    return on[k] >= off[k]


def next_lane(path: Path2D, i: int) -> int:
    """The first vertex at or after ``i`` that starts a transect (the last vertex if none)."""
    k = np.flatnonzero(path.kind[i:-1] == TRANSECT)
    return i + int(k[0]) if len(k) else len(path.kind) - 1


def airborne_s(form: Formation, ends: Ends) -> float:
    """A planned sortie's airborne time: the longest of its UAVs, lift-off to touchdown, seconds."""
    t = form.tracks[0].t
    return float(max(t[ends.touch_down[u]] - t[ends.lift_off[u]] for u in range(len(form.tracks))))


def battery_s(form: Formation, ends: Ends) -> float:
    """What a planned sortie takes of the battery budget, seconds: the longest of its UAVs, from
    its last row on the ground before lift-off to its first row on the ground after touchdown
    (:func:`airborne_s` widened to the rows around it, so that the rows show it within the
    budget whatever their spacing)."""
    t = form.tracks[0].t
    n = len(t) - 1
    return float(
        max(
            t[min(int(ends.touch_down[u]) + 1, n)] - t[max(int(ends.lift_off[u]) - 1, 0)]
            for u in range(len(form.tracks))
        )
    )


#: Single-lane sorties planned (the longest estimated) to state the minimum endurance.
CHECK_LANES = 3
#: With at most CHECK_LANES + MORE_LANES lanes every single-lane sortie is planned; with more, up
#: to MORE_LANES more single-lane sorties are planned while an estimated one (scaled by the largest
#: planned-to-estimated ratio and :data:`ESTIMATE_DOUBT`) could need more than the planned ones.
MORE_LANES = 24
ESTIMATE_DOUBT = 1.2


def single_lane_sorties(estimate, cuts) -> tuple[list[tuple[int, int, bool]], np.ndarray, np.ndarray]:
    """Every sortie of one lane: ``(a, b, first)`` of each (zigzag vertices, from the launch
    site), their estimated airborne times (``estimate.airborne``), seconds, and the indices of
    the :data:`CHECK_LANES` longest estimated (to plan, :func:`too_short`)."""
    starts = [0] + [next_lane(estimate.path, int(c)) for c in cuts[:-1]]
    lanes = [(int(a), int(b), i == 0) for i, (a, b) in enumerate(zip(starts, cuts)) if b > a]
    guess = np.array([estimate.airborne(a, b, f) for a, b, f in lanes])
    order = np.argsort(-guess)[:CHECK_LANES]
    return lanes, guess, order


# share added to the airborne time behind the minimum endurance stated when one is too short
MINIMUM_MARGIN = 0.02


#: The legs of a sortie, in order, as :func:`leg_times` names them.
LEGS = ("take-off", "transit out", "survey", "return", "landing")


def leg_times(form: Formation, ends: Ends, marks) -> dict[str, float]:
    """How long each leg (:data:`LEGS`) of a planned sortie lasts, seconds: the take-off from
    the first lift-off, the transit out and the return as the leader's phases, the landing to
    the last touchdown."""
    t = form.tracks[0].t
    _, (iB, iC) = _phases(form, ends, marks)
    a = ends.a
    e = min(len(t) - ends.b, len(t) - 1)  # the landing's first sample
    return dict(
        zip(
            LEGS,
            (
                float(t[a] - t[int(ends.lift_off.min())]),
                float(t[iB] - t[a]),
                float(t[iC] - t[iB]),
                float(t[e] - t[iC]),
                float(t[int(ends.touch_down.max())] - t[e]),
            ),
        )
    )


def too_short(
    guess,
    order,
    planned_s: dict,
    ratio,
    budget_s,
    reserve,
    planned,
    lane,
    *,
    lanes=None,
    legs=None,
    sortie=None,
) -> InfeasibleError:
    """The error for an endurance that cannot fly one lane, with the endurance that would: the
    longest single-lane sortie, planned for the :data:`CHECK_LANES` longest estimated lanes
    (``planned_s``: index in ``guess`` -> planned airborne time, seconds) and the failing one
    (``lane``, ``planned`` seconds), estimated (``guess``, scaled by the largest
    planned-to-estimated ratio, at least ``ratio``) for the rest.

    ``lanes`` (``(a, b, first)`` of each entry of ``guess``), ``legs`` (``lane`` or an index of
    ``guess`` -> :func:`leg_times` of its plan) and ``sortie`` (the number of the failing
    sortie) name the sortie, the lane and the leg that set the requirement."""
    worst, r = planned, ratio
    who = lane
    for i in order:
        if int(i) not in planned_s:
            continue
        air = planned_s[int(i)]
        if air > worst:
            worst, who = air, int(i)
        r = max(r, air / max(guess[i], 1e-9))
    rest = np.delete(guess, order)
    need = worst
    if rest.size and r * float(rest.max()) > worst:
        need = r * float(rest.max())
        who = int(np.delete(np.arange(len(guess)), order)[int(np.argmax(rest))])
    # the sorties of a run with that endurance are cut anew, and their smoothed legs can differ
    # from the single-lane plans above by a second or two: the endurance stated keeps a margin
    minimum = 10.0 * math.ceil(need * (1.0 + MINIMUM_MARGIN) / (1.0 - reserve) / 10.0)
    head = f"{budget_s / (1.0 - reserve):.0f} s is too short"
    if sortie is not None:
        head += f" for sortie {sortie}"
    # a sortie over by less than a second reads over in as many decimals as it takes (not
    # "1440 s airborne, over 1440 s")
    digits = next((d for d in range(3) if round(planned, d) > round(budget_s, d)), 3)
    text = (
        f"{head}: take-off, transit, one lane, return and landing (zigzag vertices {lane[0]}-"
        f"{lane[1]}) take {planned:.{digits}f} s airborne, over {budget_s:.{digits}f} s with the reserve"
    )
    if who != lane and lanes is not None:
        a, b = lanes[who][:2]
        text += f"; the longest one-lane sortie is zigzag vertices {a}-{b}, {need:.0f} s airborne"
    else:
        a, b = lane
    got = (legs or {}).get(who)
    if got is not None:
        named = dict(got)
        survey = f"survey lanes {a}-{b}"
        named[survey] = named.pop("survey")
        keys = ("take-off", "transit out", survey, "return", "landing")
        top = max(keys[1:4], key=named.get)
        text += " (" + ", ".join(f"{k} {named[k]:.0f} s" for k in keys) + f"): its {top} sets the requirement"
    elif who != lane:
        text += " (estimated)"
    return InfeasibleError(f"{text}; it needs at least about {minimum:.0f} s", "flight.endurance_s")


def _phases(form: Formation, ends: Ends, marks) -> tuple[np.ndarray, tuple[int, int]]:
    """Phase of every sample of every UAV of one sortie, shape (U, n) (``transit`` also on the
    links its survey flies as transits), and the samples where the leader starts and ends the
    survey."""
    U = len(form.tracks)
    n = form.tracks[0].t.shape[0]
    ph = np.full((U, n), SURVEY, np.int8)
    a, b = ends.a, ends.b
    K = n - a - b
    lead = form.tracks[0].xyz[a : a + K, :2]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(lead, axis=0).T))])
    s_out, s_back, pa, pb, links = marks
    r = s[-1]
    # the survey starts at the sample nearest its first vertex within the transit's reach, and
    # ends at the one nearest its last vertex within the return's reach (from the end)
    near_a = np.hypot(*(lead - pa).T) + np.where(s <= 1.2 * s_out + 200.0, 0.0, np.inf)
    near_b = np.hypot(*(lead - pb).T) + np.where(r - s <= 1.2 * s_back + 200.0, 0.0, np.inf)
    iB = int(np.argmin(near_a))
    iC = max(int(np.argmin(near_b)), iB)
    ph[:, a : a + iB] = TRANSIT_OUT
    ph[:, a + iC : a + K] = RETURN
    if links is not None and len(links) == K:
        # the links between zones its survey flies as transits (fm2plan.plan.links): the runs
        # of the leader's fast samples between the transit out and the return
        for i, j in true_runs(links):
            if i > iB and j < iC:
                ph[:, a + i : a + j] = TRANSIT_OUT
    for u in range(U):
        ph[u, : ends.lift_off[u]] = GROUND
        ph[u, ends.lift_off[u] : a] = TAKEOFF
        ph[u, a + K : ends.touch_down[u] + 1] = LANDING
        ph[u, ends.touch_down[u] + 1 :] = GROUND
    return ph, (a + iB, a + iC)


def blackwell_order(
    pods, prob: np.ndarray, airborne_s, turnaround_s: float, tol: float = RATE_TOL
) -> np.ndarray:
    """The order of independent sorties (each from the site back to it) by Blackwell's rule:
    decreasing probability found per second of the sortie's turn (``airborne_s`` plus the
    ``turnaround_s`` on the ground after it), which for jobs flown one after the other gives the
    least expected time to detection (Smith's rule, by the exchange of two neighbours).

    Greedy on the posterior: each next sortie is the one that finds the most of what the sorties
    before it left (``prob (1 - POD so far) pod_k``, the passes independent) per second; it goes
    before the first one left in the planned order only when its rate is more than ``1 + tol``
    times that one's (near ties keep the survey's own order).

    Parameters
    ----------
    pods : sequence of ndarray, each shape (nx, ny)
        Each sortie's POD per cell, alone.
    prob : ndarray, shape (nx, ny)
    airborne_s : sequence of float
    turnaround_s : float
    tol : float

    Returns
    -------
    ndarray of int64, a permutation of ``range(len(pods))``.
    """
    cost = np.asarray(airborne_s, float) + float(turnaround_s)
    left = np.asarray(prob, float).copy()  # the probability not yet found
    rest = list(range(len(pods)))
    order = []
    while rest:
        rate = {k: float((left * pods[k]).sum()) / max(float(cost[k]), 1e-9) for k in rest}
        best = max(rest, key=lambda k: rate[k])
        k = best if rate[best] > (1.0 + tol) * rate[rest[0]] else rest[0]
        order.append(k)
        rest.remove(k)
        left *= 1.0 - pods[k]
    return np.asarray(order, dtype=np.int64)


def stitch(pieces, terrain, turnaround_s: float, env: Envelope, *, endurance_budget) -> Formation:
    """One timeline of every UAV from the sorties, ``turnaround_s`` on the ground between."""
    from fm2plan.core.measures import min_pairwise_distance

    U = len(pieces[0][2].tracks)
    cols = {k: [[] for _ in range(U)] for k in ("t", "xyz", "rel", "ph", "so")}
    slot, scale, why = {}, {}, {}
    sorties = []
    t0 = 0.0
    for k, (a, b, form, ends, marks, _battery) in enumerate(pieces, start=1):
        ph, (iB, iC) = _phases(form, ends, marks)
        t = form.tracks[0].t
        for u, tr in enumerate(form.tracks):
            cols["t"][u].append(t + t0)
            cols["xyz"][u].append(tr.xyz)
            cols["rel"][u].append(tr.rel_speed)
            cols["ph"][u].append(ph[u])
            cols["so"][u].append(np.full(t.shape, k, np.int32))
            if u:
                slot.setdefault(tr.uav, []).append(form.slot_error_m.get(tr.uav, np.zeros_like(t)))
                scale.setdefault(tr.uav, []).append(form.shape_scale.get(tr.uav, np.full_like(t, np.nan)))
                why.setdefault(tr.uav, []).append(form.shape_reason.get(tr.uav, np.zeros(t.shape, np.int8)))
        lead = form.tracks[0]
        lift = int(ends.lift_off[0])
        touch = int(ends.touch_down[0])
        dist = float(np.linalg.norm(np.diff(lead.xyz[lift : touch + 1], axis=0), axis=1).sum())
        sorties.append(
            Sortie(
                number=k,
                t_start_s=t0 + float(t[int(ends.lift_off.min())]),
                t_end_s=t0 + float(t[int(ends.touch_down.max())]),
                airborne_s=airborne_s(form, ends),
                distance_m=dist,
                survey=(int(a), int(b)),
                survey_t_s=(t0 + float(t[iB]), t0 + float(t[iC])),
            )
        )
        t0 += float(t[-1]) + turnaround_s
    tracks = []
    for u in range(U):
        t = np.concatenate(cols["t"][u])
        xyz = np.concatenate(cols["xyz"][u])
        dt = np.diff(t)
        vel = np.diff(xyz, axis=0) / dt[:, None]
        vel = np.concatenate([vel, vel[-1:]])
        agl = xyz[:, 2] - terrain.height_at(xyz[:, 0], xyz[:, 1])
        tracks.append(
            Track(
                uav=uav_name(u),
                t=t,
                xyz=xyz,
                agl=agl,
                rel_speed=np.concatenate(cols["rel"][u]),
                speed_mps=np.linalg.norm(vel, axis=1),
                vz_mps=vel[:, 2].copy(),
                phase=np.concatenate(cols["ph"][u]),
                sortie=np.concatenate(cols["so"][u]),
            )
        )
    sep = min_pairwise_distance(tracks) if U > 1 else float("nan")
    log.info("sorties: %d, mission %.0f s, min separation %.1f m", len(sorties), float(tracks[0].t[-1]), sep)
    return Formation(
        tracks=tracks,
        min_separation_m=sep,
        slot_error_m={k: np.concatenate(v) for k, v in slot.items()},
        sorties=sorties,
        offsets_m=dict(pieces[0][2].offsets_m),
        shape_scale={k: np.concatenate(v) for k, v in scale.items()},
        shape_reason={k: np.concatenate(v) for k, v in why.items()},
    )
