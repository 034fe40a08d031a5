"""The estimated mission time of a team flying a set of zones, and measures of a split.

:func:`estimate_time_s` times the zones' own zigzag at cruise speed (or with a
:class:`PathTimer`, over the terrain), the transit from the team's launch site and the sorties;
the split (:func:`fm2plan.coverage.sectors.split_sectors`) balances it. :func:`balance`,
:func:`separation_strip_m` and :func:`path_separation_m` measure a split.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from fm2plan.core.geometry import path_length
from fm2plan.core.model import TRANSECT, Path2D, Zones
from fm2plan.errors import InputError

__all__ = [
    "PathTimer",
    "Sector",
    "TeamTimeModel",
    "balance",
    "estimate_time_s",
    "path_separation_m",
    "path_time",
    "separation_strip_m",
    "survey_path",
]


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


class PathTimer(Protocol):
    """What times a polyline flown over the terrain: the flight layer's one time model
    (:class:`fm2plan.flight.time_model.TimeModel`) implements it, so the sectors are balanced
    on the time the flights take without coverage importing flight."""

    def seconds(self, xy: np.ndarray) -> float:
        """Time to fly the polyline ``xy`` (n, 2), seconds."""


@dataclass(frozen=True)
class TeamTimeModel:
    """The parameters of :func:`estimate_time_s`, validated once."""

    lane_spacing_m: float
    cruise_mps: float
    sortie_s: float | None = None
    turnaround_s: float = 0.0
    turn_s: float = 0.0
    lane_end_m: float = 0.0
    # times a polyline over the terrain (vertical rates included), when given: lanes and paths
    # are then measured by it (as the distance flown at cruise speed in that time)
    path_timer: PathTimer | None = None

    @classmethod
    def make(
        cls,
        lane_spacing_m,
        cruise_mps,
        sortie_s=None,
        turnaround_s=0.0,
        turn_s=0.0,
        lane_end_m=0.0,
        path_timer=None,
    ) -> TeamTimeModel:
        lane = float(lane_spacing_m)
        if not (math.isfinite(lane) and lane > 0):
            raise InputError(f"must be > 0, got {lane_spacing_m!r}", "coverage.lane_spacing_m")
        v = float(cruise_mps)
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"must be > 0, got {cruise_mps!r}", "flight.cruise_speed_mps")
        if sortie_s is not None:
            sortie_s = float(sortie_s)
            if not (math.isfinite(sortie_s) and sortie_s > 0):
                raise InputError(f"must be > 0, got {sortie_s!r}", "flight.endurance_s")
        for name, val, where in (
            ("turnaround_s", turnaround_s, "flight.turnaround_s"),
            ("turn_s", turn_s, "turn_s"),
            ("lane_end_m", lane_end_m, "coverage.turnaround_m"),
        ):
            if not (math.isfinite(float(val)) and float(val) >= 0):
                raise InputError(f"{name} must be >= 0, got {val!r}", where)
        return cls(lane, v, sortie_s, float(turnaround_s), float(turn_s), float(lane_end_m), path_timer)

    def length_m(self, xy: np.ndarray) -> float:
        """A polyline's length, or with ``path_timer`` the distance flown at the cruise speed
        in the time it takes over the terrain."""
        if self.path_timer is None:
            return float(path_length(xy))
        return float(self.path_timer.seconds(np.asarray(xy, float))) * self.cruise_mps

    def time_s(self, survey_m, lanes, transit_m):
        """Mission time, seconds (vectorised): ``survey_m`` flown over the zones (lanes, links,
        hops), ``lanes`` turns, ``transit_m`` out to the zones and back (0 without a site)."""
        work = np.asarray(survey_m, float) / self.cruise_mps + np.asarray(lanes, float) * self.turn_s
        tr = np.asarray(transit_m, float) / self.cruise_mps
        if self.sortie_s is None:
            return work + tr
        cap = self.sortie_s - tr
        with np.errstate(divide="ignore", invalid="ignore"):
            n = np.where(cap > 0, np.ceil(work / np.where(cap > 0, cap, 1.0) - 1e-12), np.inf)
        ok = np.isfinite(n)
        n = np.where(ok, np.maximum(n, 1.0), 1.0)
        return np.where(ok, work + n * tr + (n - 1.0) * self.turnaround_s, np.inf)


def survey_path(zones: Zones, model: TeamTimeModel) -> Path2D:
    """The zigzag the estimate measures: every zone of ``zones``, no start point (the transit
    out and back is symmetric in the path's direction), the lanes extended by ``lane_end_m``."""
    from fm2plan.coverage.patterns.zigzag import zigzag

    return zigzag(zones, lane_spacing_m=model.lane_spacing_m, turnaround_m=model.lane_end_m)


def path_time(path: Path2D, model: TeamTimeModel, launch_xy) -> float:
    """Estimated mission time of the zigzag ``path`` flown from ``launch_xy`` (None: no
    transit), seconds (:func:`estimate_time_s` Notes)."""
    lanes = int(np.count_nonzero(path.kind[:-1] == TRANSECT))
    transit = 0.0
    if launch_xy is not None:
        p = np.asarray(launch_xy, float)
        transit = float(np.hypot(*(path.xy[0] - p)) + np.hypot(*(path.xy[-1] - p)))
    return float(model.time_s(model.length_m(path.xy), lanes, transit))


def estimate_time_s(
    zones: Zones,
    *,
    lane_spacing_m: float,
    cruise_mps: float,
    launch_xy: tuple[float, float] | None = None,
    sortie_s: float | None = None,
    turnaround_s: float = 0.0,
    turn_s: float = 0.0,
    lane_end_m: float = 0.0,
    path_timer=None,
) -> float:
    """Estimated mission time of one team flying every zone of ``zones``.

    Parameters
    ----------
    zones : Zones
        The team's zones (a :class:`Sector`'s ``zones``, or a whole mission's), with axes.
    lane_spacing_m : float, metres
        Lane spacing (``coverage.lane_spacing_m``).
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
       at ``lane_spacing_m`` with ``lane_end_m``): its ``n`` lanes (about ``area / lane_spacing_m`` in all,
       plus
       the extensions), the links between them (about ``lane_spacing_m`` each) and the hops between
       zones, in the zigzag's order of least length. Work ``W = S / cruise + n turn_s``.
    2. Transit ``τ``: from the launch site to the zigzag's first point and back from its last,
       at cruise speed (0 without a site; the same in either direction of the path).
    3. One flight: ``T = W + τ``. Sorties of ``sortie_s``: each flies out and back (``τ``)
       and surveys ``sortie_s - τ`` (inf when that is not positive), so
       ``m = ceil(W / (sortie_s - τ))`` sorties and ``T = W + m τ + (m - 1) turnaround_s``.

    Ground speed changes (climbs, turns slowed by the envelope) and the smoothing are not
    modelled: the estimate ranks and balances sectors, the timing stage times them.
    """
    model = TeamTimeModel.make(
        lane_spacing_m, cruise_mps, sortie_s, turnaround_s, turn_s, lane_end_m, path_timer
    )
    return path_time(survey_path(zones, model), model, launch_xy)


def balance(sectors: Sequence[Sector]) -> float:
    """Longest over shortest estimated team time (1 is perfect; inf if a team has none)."""
    t = np.array([s.estimated_s for s in sectors], float)
    if len(t) == 0:
        raise ValueError("no sector")
    lo = float(t.min())
    return float(t.max()) / lo if lo > 0 else math.inf


def separation_strip_m(gap_m: float, lane_spacing_m: float) -> float:
    """How much closer than ``gap_m`` the lanes of two neighbouring sectors are, metres.

    Neighbouring sectors of :func:`split_sectors` fly their lanes next to a shared cut one lane
    spacing apart; a strip this wide between them would be needed to keep ``gap_m`` (0 when
    ``lane_spacing_m >= gap_m``: the tiling keeps the gap by itself).
    """
    return max(0.0, float(gap_m) - float(lane_spacing_m))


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
            geoms.append(shapely.MultiLineString([xy[i : i + 2] for i in seg]))
        else:
            geoms.append(shapely.LineString(xy) if len(xy) > 1 else shapely.Point(xy[0]))
    best = math.inf
    for a, b in itertools.combinations(range(len(geoms)), 2):
        best = min(best, float(shapely.distance(geoms[a], geoms[b])))
    return best
