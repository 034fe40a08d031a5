"""``report.json``: what was planned and how good it is, measured with :mod:`fm2plan.core.measures` and
:mod:`fm2plan.coverage.detection`.

The numbers are recomputed from the typed values (tracks, paths, zones, probability), never taken
from the stages' own bookkeeping, so the report is an independent check of the plan.

Keys
----
``name``, ``crs`` (the planning CRS: x_m/y_m of the CSVs), ``altitude_datum``;
``grid``: ``nx``, ``ny``, ``nz``, ``cells`` (= nx·ny·max(nz, 1)), ``cell_m``, ``x0``, ``y0``;
``terrain``: ``vertical_unit`` (of the DEM file; heights are converted to metres),
``sea_level_m`` (null: off) and ``sea_cells`` (planning cells raised to the sea surface);
``envelope``: the vehicle limits the plan was made for (:class:`fm2plan.core.envelope.Envelope`)
and the ceiling (:func:`envelope_section`);
``uavs``: per UAV ``length_m``, ``duration_s``, ``min_agl_m``, ``max_agl_m``, ``median_agl_m`` (over
the ground below it, the surface's bilinear height; min and median over the rows in the air; with
sorties also ``median_agl_survey_m`` and ``median_agl_transit_m``, over the survey and over the
transit and return legs),
``max_turn_deg_per_m``, ``max_climb_deg``, ``mean_speed_mps``, the envelope it uses
(:func:`fm2plan.core.measures.envelope_metrics`: ``max_speed_mps``, ``max_climb_mps``,
``max_descent_mps``, ``accel_p99_mps2``, ``accel_max_mps2``, ``min_turn_radius_m``,
``max_curvature_per_m``, ...), for followers ``slot_error_rms_m`` and ``slot_error_max_m``
(distance to the deformed slot) and ``shape_scale`` (the shape flown: :func:`shape_summary`),
``waypoints`` (if given);
``shape``: the formation's share of time with a follower below ``SHAPE_LOW`` of its shape, the
main reason and the key that changes it (null without followers);
``coverage``: ``swath_m``, ``poa_area``, ``pod``, ``pos`` (leader ground track),
``not_searchable_poa`` (the probability of the search level that lies in no-fly zones, or on
or beyond cliffs higher than the band under the ceiling: ``beyond_cliffs_poa``, given when not
0), ``zigzag`` (the same for the raw zigzag), ``formation`` (union of all UAVs' ground tracks);
``allocation`` (``coverage.pattern`` other than ``paper``, which also names it in ``coverage``
as ``pattern``): the effort, lane spacing, POD and POS found per zone (:func:`allocation_summary`);
``pos_curve``: POS(t), the cumulative probability of success against mission time
(:func:`pos_curve_summary`): ``of`` (``formation``: the union of every UAV's swath when there are
followers, else ``leader``), ``swath_m``, ``t_s`` and ``pos`` (≤ ~500 samples), ``final_pos``
(equal to the coverage ``pos`` of the same timed tracks: ``formation.pos``), ``t50_s`` and
``t90_s`` (first times POS reaches 50 % / 90 % of ``final_pos``); null without timed tracks;
``min_separation_m`` (smallest distance between two UAVs, null for one UAV);
``limits`` and ``checks`` (``agl_ok``, ``separation_ok``, ``envelope_ok``); ``warnings``: one
sentence each (:func:`shape_warning`: below ``SHAPE_LOW`` of the shape more than
``SHAPE_WARN_SHARE`` of the time; :func:`height_warning`: above ``OPEN_CATEGORY_AGL_M`` with no
ceiling), also logged by ``fm2plan run``; ``timings_s`` per stage.
Non-finite numbers are written as null.

This module imports numpy and the standard library (scipy lazily through metrics).

Size: one document's keys, each computed where it is described above; the shape stats and their
warning live in :mod:`fm2plan.io.shape_stats` (read from the same rows; their names are
re-exported here).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from fm2plan.core import geometry, measures
from fm2plan.core.model import (
    LOW_PHASES,
    RETURN,
    SURVEY,
    TRANSIT_OUT,
    Formation,
    Grid,
    Path2D,
    Path3D,
    Zones,
)
from fm2plan.coverage import detection
from fm2plan.io.shape_stats import (
    SHAPE_LOW,
    SHAPE_REDUCED,
    SHAPE_TOL,
    SHAPE_WARN_SHARE,
    shape_summary,
    shape_warning,
    weighted_median,
)

__all__ = [
    "OPEN_CATEGORY_AGL_M",
    "REACH_SHORT",
    "SHAPE_LOW",
    "SHAPE_REDUCED",
    "SHAPE_TOL",
    "SHAPE_WARN_SHARE",
    "Limits",
    "allocation_summary",
    "height_warning",
    "reach_warning",
    "shadow_warning",
    "shape_summary",
    "shape_warning",
    "weighted_median",
    "envelope_section",
    "Search",
    "coverage_summary",
    "json_clean",
    "mission_report",
    "pos_curve_summary",
    "search_curve",
    "sortie_summary",
    "uav_summary",
]


#: Without ``airspace.ceiling_agl_m``, a UAV above this height over the ground below it is warned
#: about: the open category's limit in the EU (Regulation 2019/947) and the US (14 CFR 107.51).
OPEN_CATEGORY_AGL_M = 120.0


def json_clean(v: Any, nd: int | None = None) -> Any:
    """``v`` with plain Python values only, for ``json.dumps``: mappings (keys as str), lists,
    bools, ints and floats (non-finite to None, rounded to ``nd`` decimals when given)."""
    if isinstance(v, Mapping):
        return {str(k): json_clean(x, nd) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [json_clean(x, nd) for x in v]
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if not math.isfinite(v):
            return None
        return round(v, nd) if nd is not None else v
    return v


def uav_summary(
    uav: str,
    xyz,
    *,
    t=None,
    agl=None,
    terrain=None,
    turn_resample_m: float = 10.0,
    waypoints: int | None = None,
    slot_error=None,
) -> dict:
    """Per-UAV metrics.

    Parameters
    ----------
    uav : str
    xyz : array_like, shape (n, 3), float, metres
    t : array_like, shape (n,), seconds, optional
    agl : array_like, shape (n,), metres, optional
        Used only when ``terrain`` is not given.
    terrain : Terrain, optional
        If given, AGL is recomputed as ``z - terrain.height_at(x, y)`` (independent of the stages).
    turn_resample_m : float
        Resampling step of the turn-rate metric, metres.
    waypoints : int, optional
        Number of flight-plan waypoints after thinning.
    slot_error : array_like, shape (n,), metres, optional
        A follower's distance to its deformed slot at every sample.
    """
    xyz = np.asarray(xyz, dtype=np.float64)
    if terrain is not None:
        agl = xyz[:, 2] - terrain.height_at(xyz[:, 0], xyz[:, 1])
    length = geometry.path_length(xyz)
    out: dict[str, Any] = {
        "uav": uav,
        "points": int(len(xyz)),
        "length_m": length,
        "duration_s": None,
        "mean_speed_mps": None,
    }
    if t is not None and len(t) > 1:
        dur = float(t[-1] - t[0])
        out["duration_s"] = dur
        out["mean_speed_mps"] = length / dur if dur > 0 else None
    out["min_agl_m"] = float(np.min(agl)) if agl is not None and len(agl) else None
    out["max_agl_m"] = float(np.max(agl)) if agl is not None and len(agl) else None
    out["median_agl_m"] = float(np.median(agl)) if agl is not None and len(agl) else None
    out["max_turn_deg_per_m"] = measures.max_turn_deg_per_m(xyz, turn_resample_m)
    out["max_climb_deg"] = measures.max_climb_deg(xyz)
    if t is not None:
        out.update(measures.envelope_metrics(t, xyz))
    if slot_error is not None and len(slot_error):
        e = np.asarray(slot_error, dtype=np.float64)
        out["slot_error_rms_m"] = float(np.sqrt(np.mean(e * e)))
        out["slot_error_max_m"] = float(e.max())
    if waypoints is not None:
        out["waypoints"] = int(waypoints)
    return out


def height_warning(uavs, ceiling_agl_m: float | None) -> str | None:
    """Without a ceiling, the warning naming every UAV whose highest row is above
    ``OPEN_CATEGORY_AGL_M`` over the ground below it, with that maximum; None otherwise."""
    if ceiling_agl_m is not None:
        return None
    high = [(u["uav"], u["max_agl_m"]) for u in uavs if (u.get("max_agl_m") or 0.0) > OPEN_CATEGORY_AGL_M]
    if not high:
        return None
    names = ", ".join(f"{n} {v:.1f} m" for n, v in high)
    return (
        f"no airspace.ceiling_agl_m and UAVs fly above {OPEN_CATEGORY_AGL_M:g} m over the ground "
        f"(the open-category limit): highest {names}; set airspace.ceiling_agl_m or lower "
        "flight.height_agl_m"
    )


#: A warning when the terrain hides more than this share of the probability the swaths cross
#: from the sensor (:func:`shadow_warning`).
SHADOW_SHARE = 0.05


def shadow_warning(pos_curve: dict | None) -> str | None:
    """The warning that the terrain hides from the sensor more than :data:`SHADOW_SHARE` of the
    probability the swaths cross (``pos_curve``'s ``hidden_by_terrain`` over it and
    ``found_mass``): valley walls and the far sides of ridges, which a camera does not see and the
    POS does not count. It names the keys that narrow the view's angle: the lanes closer
    (``coverage.lane_spacing_m``) or the flight higher (``flight.height_agl_m``). None otherwise."""
    if not pos_curve:
        return None
    hidden = float(pos_curve.get("hidden_by_terrain") or 0.0)
    crossed = hidden + float(pos_curve.get("found_mass") or 0.0)
    if crossed <= 0.0 or hidden <= SHADOW_SHARE * crossed:
        return None
    return (
        f"the terrain hides {100.0 * hidden / crossed:.0f}% of the probability the swaths cross "
        f"from the sensor ({hidden:.3f} of the whole, behind valley walls and ridges; the POS does "
        "not count it): fly the lanes closer (coverage.lane_spacing_m) or higher (flight.height_agl_m)"
    )


#: A warning when the plan's final POS is short of the definite-range limit at its end (what
#: the same flight time could find over the densest ground) by more than this, and the zones
#: hold less than that limit less this: the region asked for is what caps the search.
REACH_SHORT = 0.1


def reach_warning(pos_curve: dict | None, zones: list[dict], area, not_searchable: float = 0.0) -> str | None:
    """The warning that the region asked for, not the flight time, caps the plan's POS: the
    zones (``zones``, the report's, with their ``poa``) hold less of the probability than the
    same flight time could find (``pos_curve``'s last ``limit_definite``), and the plan ends
    short of that limit, both by more than :data:`REACH_SHORT`; it names ``area.mass``. None
    otherwise, and for zones that are not the whole region ``area.mass`` asked for (with
    ``not_searchable``, the POA cut out of them, within :data:`REACH_SHORT` of it: a team's
    sector holds part of it) or an ``area.density`` region. On a rugged mission with
    ``area.mass`` 0.6 the plan found 0.76 by its end where its flight time could have found
    0.99, and nothing said why."""
    if not pos_curve or not pos_curve.get("limit_definite") or not zones or area is None:
        return None
    if area.density is not None or area.mass is None:
        return None
    held = sum(float(z["poa"]) for z in zones)
    if held + not_searchable < area.mass - REACH_SHORT:
        return None
    limit = float(pos_curve["limit_definite"][-1])
    final = float(pos_curve["pos"][-1])
    if held >= limit - REACH_SHORT or final >= limit - REACH_SHORT:
        return None
    return (
        f"the zones hold {held:.2f} of the probability (area.mass {area.mass:g}) and the plan "
        f"finds {final:.2f} by its end, where its flight time could find {limit:.2f} over the "
        "densest ground (the definite-range limit): raise area.mass to search more of it"
    )


def envelope_section(envelope, ceiling_agl_m: float | None) -> dict | None:
    """The report's ``envelope`` section: the vehicle limits
    (:meth:`fm2plan.core.envelope.Envelope.as_dict`) and, last, the ceiling when there is one;
    None without an envelope."""
    if envelope is None:
        return None
    d = envelope.as_dict()
    if ceiling_agl_m is not None:
        d["ceiling_agl_m"] = ceiling_agl_m
    return d


def _within(u: Mapping, env) -> bool:
    """True when one UAV's measured envelope (``uav_summary``) is within the limits."""
    tol = 1.0 + 1e-6
    ok = u["max_speed_mps"] is None or (
        u["max_speed_mps"] <= env.max_speed_mps * tol
        and u["max_climb_mps"] <= env.max_climb_mps * tol
        and u["max_descent_mps"] <= env.max_descent_mps * tol
        and u["accel_max_mps2"] <= env.max_accel_mps2 * tol
    )
    if ok and env.fixed_wing and u["min_horizontal_speed_mps"] is not None:
        ok = u["min_horizontal_speed_mps"] >= env.min_speed_mps / tol
    return bool(ok)


def coverage_summary(
    zones: Zones,
    prob,
    swath_m: float,
    *,
    leader=None,
    zigzag: Path2D | None = None,
    formation: Formation | None = None,
) -> dict:
    """POA / POD / POS of the leader's ground track, the raw zigzag and the whole formation.

    Parameters
    ----------
    zones : Zones
        Grid and labels of the search zones.
    prob : array_like, shape (nx, ny), float
        Probability mass per cell on ``zones.grid`` (density × cell area).
    swath_m : float
        Sensor swath width on the ground, metres (the lane spacing when no sensor is given).
    leader : Path3D or Track, optional
    zigzag : Path2D, optional
    formation : Formation, optional
        The union of all tracks' ground tracks is scored as ``formation``.
    """
    g = zones.grid

    def cov(xy):
        c = detection.swath_coverage(xy, swath_m, g, prob, zones.labels)
        return {"poa_area": c["poa_area"], "pod": c["pod"], "pos": c["pos"]}

    out: dict[str, Any] = {"swath_m": float(swath_m)}
    lead_xyz = None
    if leader is not None:
        lead_xyz = leader.xyz
    elif formation is not None and formation.tracks:
        lead_xyz = formation.tracks[0].xyz
    if lead_xyz is not None:
        out.update(cov(np.asarray(lead_xyz)[:, :2]))
    else:
        c = cov(np.zeros((0, 2)))
        out.update({"poa_area": c["poa_area"], "pod": None, "pos": None})
    if zigzag is not None:
        out["zigzag"] = cov(zigzag.xy)
    if formation is not None and len(formation.tracks) > 1:
        out["formation"] = cov([np.asarray(tr.xyz)[:, :2] for tr in formation.tracks])
    return out


def pos_curve_summary(
    zones: Zones,
    prob,
    swath_m: float,
    formation: Formation | None,
    *,
    sortie_bounds=None,
    n_points: int = 500,
) -> dict | None:
    """POS(t) of the whole formation (every UAV searches), or of the leader when it flies alone.

    Parameters
    ----------
    zones : Zones
    prob : array_like, shape (nx, ny), float
        Probability mass per cell on ``zones.grid``.
    swath_m : float
        Sensor swath width on the ground, metres.
    formation : Formation or None
        The timed tracks (one time base since launch).
    sortie_bounds : array_like, shape (k,), seconds, optional
        Sortie boundary times, sampled exactly on the curve.
    n_points : int
        Evenly spaced samples of the curve.

    Returns
    -------
    dict or None
        ``of``, ``swath_m``, ``t_s`` (rounded to ms), ``pos`` (rounded to 1e-9), ``final_pos``,
        ``t50_s``, ``t90_s`` (:func:`fm2plan.core.detection.pos_curve`); None without a timed track.
    """
    tracks = list(formation.tracks) if formation is not None else []
    if not tracks:
        return None
    c = detection.pos_curve(
        [tr.t for tr in tracks],
        [np.asarray(tr.xyz)[:, :2] for tr in tracks],
        swath_m,
        zones.grid,
        prob,
        zones.labels,
        sortie_bounds=sortie_bounds,
        n_points=n_points,
    )
    return {
        "of": "formation" if len(tracks) > 1 else "leader",
        "swath_m": float(swath_m),
        "t_s": [round(float(v), 3) for v in c["t_s"]],
        "pos": [round(float(v), 9) for v in c["pos"]],
        "final_pos": c["final_pos"],
        "t50_s": c["t50_s"],
        "t90_s": c["t90_s"],
    }


def search_curve(search, *, of: str) -> dict:
    """The ``pos_curve`` section from a plan's search (:class:`fm2plan.coverage.outcome.SearchResult`).

    POS(t) of the whole probability input (mass outside the zones counts where the tracks sweep
    it, mass beyond the planning grid is never found), with the definite-range and Stone limits of
    the same effort, the efficiency at shares of the duration, the times to POS 0.5 and 0.9, the
    expected time to detection, and the sensor's figures: its kind, sweep width, the lanes, the
    coverage ratio (sweep width / lane spacing) and the mean passes per zone cell; the mass found
    and the mass the swaths cross that the terrain hides from the sensor (``hidden_by_terrain``).
    """
    o = search.outcome
    lane = float(search.lane_spacing_m)
    return {
        "of": of,
        "sensor": type(search.sensor).__name__,
        "sweep_width_m": round(float(search.sweep_width_m), 3),
        "lane_spacing_m": lane,
        "coverage_ratio": round(float(search.sweep_width_m) / lane, 4) if lane > 0 else None,
        "passes_per_zone_cell": round(float(search.passes_per_zone_cell), 3),
        "t_s": [round(float(v), 3) for v in o.t_s],
        "pos": [round(float(v), 9) for v in o.pos],
        "limit_definite": [round(float(v), 9) for v in o.limit_definite],
        "limit_stone": [round(float(v), 9) for v in o.limit_stone],
        **o.summary(),
        "found_mass": round(float(search.found), 9),
        "hidden_by_terrain": round(float(search.hidden_by_terrain), 9),
    }


def sortie_summary(
    formation: Formation,
    zones: Zones,
    prob,
    swath_m: float,
    *,
    endurance_s: float | None = None,
    pos_curve: Mapping | None = None,
) -> list[dict]:
    """One entry per sortie: ``number``, ``start_s`` / ``end_s`` (first lift-off, last
    touchdown), ``airborne_s`` (the longest of its UAVs), ``battery_used`` (airborne over the
    endurance, None without one), ``distance_m`` (the leader's), ``survey_vertices`` (the zigzag
    vertices it surveys, first and last), ``survey_start_s`` / ``survey_end_s`` and
    ``poa_searched``: with the report's ``pos_curve``, the POS the sortie adds (the curve at its
    end less at the previous one's: the sorties' shares add up to the final POS); without, the
    probability its survey rows' swaths, every UAV's, sweep (POA × POD)."""
    out = []
    curve = None
    if pos_curve is not None and pos_curve.get("t_s"):
        curve = (np.asarray(pos_curve["t_s"], float), np.asarray(pos_curve["pos"], float))
    before = 0.0  # nothing is searched before the first lift-off, nor on the ground between
    for s in formation.sorties:
        if curve is not None:
            at_end = float(np.interp(s.t_end_s, *curve))
            searched, before = at_end - before, at_end
        else:
            xy = []
            for tr in formation.tracks:
                r = (tr.sortie == s.number) & (tr.phase == SURVEY)
                if r.sum() >= 2:
                    xy.append(np.asarray(tr.xyz)[r, :2])
            c = detection.swath_coverage(xy, swath_m, zones.grid, prob, zones.labels) if xy else None
            searched = c["pos"] if c is not None else 0.0
        out.append(
            {
                "number": s.number,
                "start_s": s.t_start_s,
                "end_s": s.t_end_s,
                "airborne_s": s.airborne_s,
                "battery_used": (s.airborne_s / endurance_s if endurance_s else None),
                "distance_m": s.distance_m,
                "survey_vertices": list(s.survey),
                "survey_start_s": s.survey_t_s[0],
                "survey_end_s": s.survey_t_s[1],
                "poa_searched": searched,
            }
        )
    return out


@dataclass(frozen=True)
class Search:
    """What the coverage is scored on: the zones, the probability on their grid and the sensor's
    swath (:func:`coverage_summary`, :func:`pos_curve_summary`, :func:`sortie_summary`).

    Parameters
    ----------
    zones : Zones
        Listed in the report (``zones``) whether or not the coverage is scored.
    prob : array_like, shape (nx, ny), optional
        Probability mass per cell on ``zones.grid``.
    swath_m : float, optional
        Sensor swath width, metres.
    """

    zones: Zones
    prob: Any = None
    swath_m: float | None = None


@dataclass(frozen=True)
class Limits:
    """The mission's limits the report lists (``limits``, ``envelope``) and checks the plan
    against (``checks``).

    Parameters
    ----------
    min_agl_m, min_separation_m : float, optional
        Height over the surface in the air and distance between UAVs, metres.
    envelope : Envelope, optional
        The vehicle limits; every timed UAV is checked against them.
    ceiling_agl_m : float, optional
        The ceiling over the surface, metres (``airspace.ceiling_agl_m``, the clearance's):
        listed last in the ``envelope`` section, beside the vehicle limits the plan was made for.
    endurance_s : float, optional
        Flight endurance, seconds (the sorties' margins).
    """

    min_agl_m: float | None = None
    min_separation_m: float | None = None
    envelope: Any = None
    endurance_s: float | None = None
    ceiling_agl_m: float | None = None


def allocation_summary(
    zones: Zones,
    prob,
    swath_m: float,
    formation: Formation,
    *,
    pattern: str,
    spacing_m: float,
    budget=None,
    survey_s: float | None = None,
) -> dict:
    """``allocation``: where the search effort went, zone by zone.

    Parameters
    ----------
    zones : Zones
    prob : array_like, shape (nx, ny), float
        Probability mass per cell (density × cell area).
    swath_m : float, metres
        One UAV's swath (the lane spacing of one UAV).
    formation : Formation
        Its airborne rows (``phase`` not on the ground) are scored, every UAV's.
    pattern : str
        ``coverage.pattern``.
    spacing_m : float, metres
        Spacing of the formation's lanes.
    budget : fm2plan.coverage.budget.Allocation, optional
        Stone's allocation of ``coverage.budget_s``: its per-zone figures and a ``budget``
        section (:meth:`~fm2plan.coverage.budget.Allocation.report`).
    survey_s : float, seconds, optional
        The planned survey time: the route's lanes at cruise speed.

    Returns
    -------
    dict
        ``pattern``, ``lane_spacing_m`` and ``zones``: per zone ``label``, ``poa``, ``effort_m2``
        (the swath times every UAV's airborne ground track over the zone's cells: the effort
        ``Z = W L`` of search theory), ``coverage`` (effort over the zone's area), ``spacing_m``
        (of its lanes), ``pod`` (the share of its probability within half a swath of a UAV's
        track) and ``pos`` (the probability found there: ``poa × pod``).
    """
    g = zones.grid
    prob = np.asarray(prob, float)
    labels = np.asarray(zones.labels)
    inside = labels > 0
    seen = np.zeros(g.shape, bool)
    length = {int(z.label): 0.0 for z in zones.zones}
    for tr in formation.tracks:
        xy = np.asarray(tr.xyz, float)[:, :2]
        air = np.ones(len(xy), bool) if tr.phase is None else ~np.isin(tr.phase, LOW_PHASES)
        seg_air = air[:-1] & air[1:]
        # the track's airborne runs, swept apart (a ground leg between two sorties is no swath)
        for a, b in geometry.true_runs(seg_air):
            seen |= detection.swath_mask(xy[a : b + 1], swath_m, g, within=inside)
        if len(xy) < 2:
            continue
        mid = 0.5 * (xy[1:] + xy[:-1])
        seg = np.linalg.norm(np.diff(xy, axis=0), axis=1)
        i, j = g.nearest_ij(mid[:, 0], mid[:, 1])
        lab = np.where(g.contains(mid[:, 0], mid[:, 1]) & seg_air, labels[i, j], 0)
        for z in length:
            length[z] += float(seg[lab == z].sum())
    out = []
    for z in zones.zones:
        cells = labels == z.label
        poa = float(prob[cells].sum())
        found = float(prob[cells & seen].sum())
        effort = float(swath_m) * length[int(z.label)]
        out.append(
            {
                "label": int(z.label),
                "poa": poa,
                "effort_m2": effort,
                "coverage": effort / float(z.area_m2) if z.area_m2 > 0 else None,
                "spacing_m": float(spacing_m),
                "pod": found / poa if poa > 0 else None,
                "pos": found,
            }
        )
    rep = {"pattern": str(pattern), "lane_spacing_m": float(spacing_m), "zones": out}
    if budget is not None:
        rep["budget"] = budget.report(out, survey_s)
    return rep


def mission_report(
    *,
    crs: str,
    grid: Grid,
    nz: int = 0,
    formation: Formation | None = None,
    leader: Path3D | None = None,
    zigzag: Path2D | None = None,
    search: Search | None = None,
    coverage: Mapping | None = None,
    limits: Limits | None = None,
    timings_s: Mapping[str, float] | None = None,
    terrain=None,
    waypoints: Mapping[str, int] | None = None,
    turn_resample_m: float | None = None,
    name: str = "",
    pos_curve: Mapping | None = None,
    sortie_bounds=None,
    allocation: Mapping | None = None,
) -> dict:
    """The report as a JSON-ready dict (see the module docstring for the keys).

    Parameters
    ----------
    crs : str
        The planning CRS.
    grid : Grid
        The planning grid.
    nz : int
        Vertical levels of the 3D smoothing grid (0 if none).
    formation : Formation, optional
        Per-UAV metrics for every track, and the measured ``min_separation_m``.
    leader : Path3D, optional
        Scored as ``leader`` when ``formation`` has no track (leader-only runs without timing).
    zigzag : Path2D, optional
        Scored for coverage comparison.
    search : Search, optional
        The zones, the probability and the swath the coverage is scored on.
    coverage : mapping, optional
        A precomputed ``coverage`` section; otherwise it is computed when ``search`` has a
        probability and a swath (:func:`coverage_summary`).
    limits : Limits, optional
        The mission's limits; the report checks the measured values against them.
    timings_s : mapping of str to float, optional
        Wall time per stage, seconds.
    terrain : Terrain, optional
        If given, AGL is recomputed from the terrain (independent check); also names the datum.
    waypoints : mapping of uav to int, optional
        Flight-plan waypoint counts after thinning.
    turn_resample_m : float, optional
        Resampling step of the turn-rate metric; default one planning cell.
    name : str
        Mission name.
    pos_curve : mapping, optional
        A precomputed ``pos_curve`` section (:func:`pos_curve_summary`, e.g. shared with the
        plot); otherwise it is computed when ``search`` has a probability and a swath and
        ``formation`` is timed.
    sortie_bounds : array_like, shape (k,), seconds, optional
        Sortie boundary times, sampled exactly on the computed ``pos_curve``.
    allocation : mapping, optional
        The ``allocation`` section (:func:`allocation_summary`), also naming the pattern in
        ``coverage``; None (the paper's pattern) writes neither, so that the paper's runs keep
        their bytes.
    """
    zones = search.zones if search is not None else None
    prob = search.prob if search is not None else None
    swath_m = search.swath_m if search is not None else None
    limits = limits if limits is not None else Limits()
    min_agl_m, min_separation_m = limits.min_agl_m, limits.min_separation_m
    envelope, endurance_s = limits.envelope, limits.endurance_s
    step = float(turn_resample_m) if turn_resample_m else float(grid.cell)
    wp = dict(waypoints or {})
    uavs = []
    tracks = list(formation.tracks) if formation is not None else []
    for tr in tracks:
        u = uav_summary(
            tr.uav,
            tr.xyz,
            t=tr.t,
            agl=tr.agl,
            terrain=terrain,
            turn_resample_m=step,
            waypoints=wp.get(tr.uav),
            slot_error=formation.slot_error_m.get(tr.uav),
        )
        if tr.phase is not None:  # the height limit holds in the air, not on the ground
            air = ~np.isin(tr.phase, LOW_PHASES)
            agl = (
                tr.xyz[:, 2] - terrain.height_at(tr.xyz[:, 0], tr.xyz[:, 1])
                if terrain is not None
                else tr.agl
            )
            u["min_agl_m"] = float(agl[air].min()) if air.any() else None
            u["median_agl_m"] = float(np.median(agl[air])) if air.any() else None
            # with sorties: over the survey alone (the height asked is the sensor's) and over
            # the transit and return legs (flown at a transit level where that is faster)
            for key, phases in (("survey", (SURVEY,)), ("transit", (TRANSIT_OUT, RETURN))):
                sel = np.isin(tr.phase, phases)
                u[f"median_agl_{key}_m"] = float(np.median(agl[sel])) if sel.any() else None
            if wp:
                u["waypoints"] = {
                    k: v for k, v in wp.items() if k == tr.uav or k.startswith(tr.uav + "-sortie")
                }
        uavs.append(u)
    if not tracks and leader is not None:
        uavs.append(
            uav_summary(
                "leader",
                leader.xyz,
                agl=leader.agl,
                terrain=terrain,
                turn_resample_m=step,
                waypoints=wp.get("leader"),
            )
        )
    sep = measures.min_pairwise_distance(tracks) if len(tracks) > 1 else None
    if coverage is None and zones is not None and prob is not None and swath_m is not None:
        coverage = coverage_summary(zones, prob, swath_m, leader=leader, zigzag=zigzag, formation=formation)
    if pos_curve is None and zones is not None and prob is not None and swath_m is not None:
        pos_curve = pos_curve_summary(zones, prob, swath_m, formation, sortie_bounds=sortie_bounds)
    shape = shape_summary(formation) if formation is not None else {}
    for u in uavs:
        if u["uav"] in shape.get("followers", {}):
            u["shape_scale"] = shape["followers"][u["uav"]]
    warnings = [w for w in (shape_warning(shape), height_warning(uavs, limits.ceiling_agl_m)) if w]
    min_agl = [u["min_agl_m"] for u in uavs if u["min_agl_m"] is not None]
    checks: dict[str, Any] = {}
    if min_agl_m is not None and min_agl:
        checks["agl_ok"] = bool(min(min_agl) >= min_agl_m - 1e-6)
    if min_separation_m is not None and sep is not None:
        checks["separation_ok"] = bool(sep >= min_separation_m - 1e-6)
    if envelope is not None and tracks:
        checks["envelope_ok"] = all(_within(u, envelope) for u in uavs)
    rep: dict[str, Any] = {
        "name": name,
        "crs": crs,
        "altitude_datum": terrain.vertical_datum if terrain is not None else None,
        "grid": {
            "nx": int(grid.nx),
            "ny": int(grid.ny),
            "nz": int(nz),
            "cells": int(grid.nx) * int(grid.ny) * max(int(nz), 1),
            "cell_m": float(grid.cell),
            "x0": float(grid.x0),
            "y0": float(grid.y0),
        },
        "zones": (
            [{"label": int(z.label), "area_m2": float(z.area_m2), "poa": float(z.poa)} for z in zones.zones]
            if zones is not None
            else []
        ),
        "terrain": (
            {
                "vertical_unit": getattr(terrain, "vertical_unit", "metre"),
                "sea_level_m": getattr(terrain, "sea_level_m", None),
                "sea_cells": int(getattr(terrain, "sea_cells", 0)),
            }
            if terrain is not None
            else None
        ),
        "envelope": envelope_section(envelope, limits.ceiling_agl_m),
        "uavs": uavs,
        "coverage": (
            dict(coverage, not_searchable_poa=float(zones.excluded_poa + zones.unreachable_poa))
            | ({"beyond_cliffs_poa": float(zones.unreachable_poa)} if zones.unreachable_poa else {})
            if coverage is not None and zones is not None
            else dict(coverage)
            if coverage is not None
            else None
        ),
        "pos_curve": dict(pos_curve) if pos_curve is not None else None,
        **({"allocation": dict(allocation)} if allocation is not None else {}),
        "sorties": (
            sortie_summary(formation, zones, prob, swath_m, endurance_s=endurance_s, pos_curve=pos_curve)
            if formation is not None
            and formation.sorties
            and zones is not None
            and prob is not None
            and swath_m is not None
            else []
        ),
        "shape": {k: v for k, v in shape.items() if k != "followers"} or None,
        "min_separation_m": sep,
        "limits": {"min_agl_m": min_agl_m, "min_separation_m": min_separation_m},
        "warnings": warnings,
        "checks": checks,
        "timings_s": {str(k): round(float(v), 3) for k, v in (timings_s or {}).items()},
    }
    if allocation is not None and rep["coverage"] is not None:
        rep["coverage"]["pattern"] = allocation["pattern"]
    return json_clean(rep)
