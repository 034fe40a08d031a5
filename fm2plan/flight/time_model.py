"""One flight-time estimator: a polyline flown over the terrain by one UAV within the envelope.

:class:`TimeModel` times a 2D polyline lifted ``height_agl_m`` over the surface, as one UAV
that stops at every vertex (a multirotor's worst case, and a fixed-wing's without its minimum
speed) within the envelope's speeds, vertical rates and acceleration
(:func:`fm2plan.numerics.timing.time_optimal`). Every estimate of the planner reads it:

- the teams' sectors (:func:`fm2plan.coverage.sectors.split_sectors` takes it as its
  ``path_timer``: any object with ``seconds(xy)``, so coverage never imports flight);
- the sorties' cut at lane ends (:class:`SortieEstimate`: the survey's vertex times, the
  transits routed around the no-fly zones, the take-offs and landings).

The formation stage times the plan itself; these estimates only rank and cut.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace

import numpy as np

from fm2plan.core.envelope import Envelope
from fm2plan.core.model import Path2D, Path3D

log = logging.getLogger(__name__)

__all__ = [
    "SortieEstimate",
    "TimeModel",
    "lifted_times",
    "lifted_xyz",
    "formation_seconds",
    "path_seconds",
    "path_times",
    "transit_leg",
    "transit_path",
]


def lifted_xyz(xy: np.ndarray, terrain, height_agl_m: float) -> tuple[np.ndarray, np.ndarray]:
    """The polyline ``xy`` (n, 2) sampled every planning cell and lifted ``height_agl_m`` over
    the surface, (m, 3) metres (repeated points dropped), and the sample of each vertex."""
    xy = np.asarray(xy, float)
    step = terrain.grid.cell
    pts, at = [xy[:1]], [0]
    for i in range(len(xy) - 1):
        n = max(1, math.ceil(np.hypot(*(xy[i + 1] - xy[i])) / step))
        f = np.arange(1, n + 1) / n
        pts.append(xy[i][None] + f[:, None] * (xy[i + 1] - xy[i])[None])
        at.append(at[-1] + n)
    p = np.vstack(pts)
    keep = np.concatenate([[True], np.hypot(*np.diff(p, axis=0).T) > 0])
    idx = np.cumsum(keep) - 1  # repeated vertices share a sample
    p = p[keep]
    z = terrain.height_at(p[:, 0], p[:, 1]) + height_agl_m
    return np.column_stack([p, z]), idx[np.asarray(at)]


def path_times(xyz: np.ndarray, env: Envelope) -> np.ndarray:
    """Time at each point of the 3D path ``xyz`` (n, 3) flown by one UAV within ``env``'s
    speeds (at most its cruise speed), vertical rates and acceleration, stopping at its ends (a
    multirotor's worst case, and a fixed-wing's without its minimum speed), seconds."""
    from fm2plan.numerics.timing import time_optimal

    if len(xyz) < 2:
        return np.zeros(len(xyz))
    env = replace(env, vehicle="multirotor", min_speed_mps=0.0)
    cap = np.full(len(xyz) - 1, env.cruise_speed_mps)
    return time_optimal(np.asarray(xyz, float)[None], env, leader_cap=cap)


def formation_seconds(pos: np.ndarray, env: Envelope) -> float:
    """Time for every UAV to fly its path of ``pos`` (U, n, 3) together (one time per sample,
    as the formation is timed), within ``env`` as :func:`path_times` does, seconds."""
    from fm2plan.numerics.timing import time_optimal

    pos = np.asarray(pos, float)
    if pos.shape[1] < 2:
        return 0.0
    env = replace(env, vehicle="multirotor", min_speed_mps=0.0)
    cap = np.full(pos.shape[1] - 1, env.cruise_speed_mps)
    return float(time_optimal(pos, env, leader_cap=cap)[-1])


def path_seconds(xyz: np.ndarray, env: Envelope) -> float:
    """Time to fly the whole 3D path ``xyz`` (:func:`path_times`), seconds."""
    return float(path_times(xyz, env)[-1])


def lifted_times(xy: np.ndarray, terrain, env: Envelope, height_agl_m: float) -> np.ndarray:
    """Time at each vertex of the polyline ``xy`` flown ``height_agl_m`` over the surface by one
    UAV within ``env``'s speeds, vertical rates and acceleration (stopping at every vertex: a
    multirotor's worst case, and a fixed-wing's without its minimum speed), seconds from the
    first vertex (:class:`TimeModel`)."""
    xy = np.asarray(xy, float)
    p, at = lifted_xyz(xy, terrain, height_agl_m)
    if len(p) < 2:
        return np.zeros(len(xy))
    return path_times(p, env)[at]


def transit_path(p: Path3D, terrain, env: Envelope, transit, *, where: str = "transit") -> Path3D:
    """The smoothed leg ``p`` at the altitudes :func:`transit_leg` gives it, its heights over
    ``terrain`` with them (a sortie's transit and return, a link between zones)."""
    z = transit_leg(p.xyz, terrain, env, transit, where=where)
    xyz = np.column_stack([p.xyz[:, :2], z])
    return Path3D(xyz=xyz, agl=z - terrain.height_at(xyz[:, 0], xyz[:, 1]), ideal=p.ideal, nz=p.nz)


def transit_leg(xyz: np.ndarray, terrain, env: Envelope, transit, *, where: str = "transit") -> np.ndarray:
    """The altitudes a transit leg flies along ``xyz`` (n, 3) (its terrain-following path),
    metres: ``transit.mode`` ``terrain`` keeps them, ``level`` takes the transit level's
    (:meth:`fm2plan.flight.transit.TransitLevel.profile`), ``auto`` the fastest of
    those two, of the fastest profile between the floors and the ceiling and of the lowest of
    the fastest (:meth:`fm2plan.flight.transit.TransitLevel.band`) for the whole formation, its
    followers at their slots (:meth:`fm2plan.flight.transit.TransitLevel.formation_xyz`) timed
    with the leader (:func:`formation_seconds`); of options as fast (within :data:`TIE_SHARE`
    or a second) the one nearest the height asked (the mean of every UAV's distance from it over
    its own ground, over the leg's samples): the height asked where flying it costs no time. The
    lowest was flown before, which took legs under the height asked too: a leader alone from a
    far site over a plateau flew a level at 45 m over it for 60 m asked (47.8 m over all its
    rows), and 57.5 m now. Under a ceiling the
    lowest fast leg is offered with both of its aims (``below``), over the cells' highest ground
    and over the ground right below each UAV: on a rugged mission 2 km from its site under a
    120 m ceiling the leader's median height over all its rows went from 66.1 to 65.4 m for 60 m
    asked, its transits as fast."""
    z = np.asarray(xyz[:, 2], float)
    if transit is None or transit.mode == "terrain":
        return z.copy()
    level = transit.profile(xyz, terrain, where=where)
    if transit.mode == "level":
        return level

    fly = transit.envelope(env)  # at the legs' speed

    asked = transit.min_agl_m + transit.lift_m

    def judged(o) -> tuple[float, float]:
        """The formation's time on the leg at altitudes ``o``, and every UAV's mean distance
        from the height asked over its own ground."""
        pos = transit.formation_xyz(np.column_stack([xyz[:, :2], o]), terrain)
        q = pos.reshape(-1, 3)
        off = float(np.mean(np.abs(q[:, 2] - terrain.height_at(q[:, 0], q[:, 1]) - asked)))
        return formation_seconds(pos, fly), off

    options = [z.copy(), level, transit.band(xyz, terrain)]
    scores = [judged(o) for o in options]
    # the lowest of the fastest legs is as fast as the fastest one for the leader: worth its LP
    # only when that one is as fast as the best for the whole formation
    best = min(sc[0] for sc in scores)
    if scores[2][0] <= best + max(1.0, TIE_SHARE * best):
        low = [transit.band(xyz, terrain, low=True)]
        if transit.ceiling_agl_m is not None and transit.per_slot_m is not None:
            low.append(transit.band(xyz, terrain, low=True, below=True))
        options += low
        scores += [judged(o) for o in low]
    else:
        options.append(options[2])
        scores.append((np.inf, np.inf))
    t, off_asked = (np.array(v) for v in zip(*scores))
    # the fastest, and among those as fast (within TIE_SHARE or a second) the nearest the
    # height asked (mean over every UAV's samples)
    fast = t <= t.min() + max(1.0, TIE_SHARE * t.min())
    k = int(np.argmin(np.where(fast, off_asked, np.inf)))
    log.debug(
        "%s: %s (%.0f s; %s)",
        where,
        _KINDS[k],
        t[k],
        ", ".join(f"{name} {s:.0f} s {d:.1f} m" for name, s, d in zip(_KINDS, t, off_asked)),
    )
    return options[k]


_KINDS = ("terrain", "level", "band", "low", "below")
#: Transit options within this share of the fastest are as fast (:func:`transit_leg`): the one
#: nearest the height asked is flown. The lowest fast leg is often 2-3 s over the fastest on a
#: 450 s leg (the formation's real time, which its programme does not count); at 0.5 % the
#: higher one won those, and on mountain missions 6 km from their sites the leader flew 83-89 m
#: over its ground (median, all rows) for 60 m asked, 75-83 m at 1 %, its transits at most 8 s
#: longer (0.6 %).
TIE_SHARE = 0.01


@dataclass(frozen=True)
class TimeModel:
    """Flight time of polylines over ``terrain`` at ``height_agl_m`` within ``envelope``.

    Parameters
    ----------
    terrain : Terrain
        The planning surface (``height_at``, ``grid.cell``: the sampling step).
    envelope : Envelope
    height_agl_m : float, metres
        The flight height over the surface.
    """

    terrain: object
    envelope: Envelope
    height_agl_m: float

    def vertex_times(self, xy: np.ndarray) -> np.ndarray:
        """Time at each vertex of ``xy`` (n, 2), seconds from the first (:func:`lifted_times`)."""
        return lifted_times(xy, self.terrain, self.envelope, self.height_agl_m)

    def seconds(self, xy: np.ndarray) -> float:
        """Time to fly the whole polyline ``xy`` (n, 2), seconds."""
        return float(self.vertex_times(xy)[-1])


class SortieEstimate:
    """Airborne-time estimates of candidate sorties of one zigzag.

    The survey from vertex ``a`` to ``b`` timed on the lifted zigzag (:class:`TimeModel`), the
    transit out to ``a`` and back from ``b`` as the routed legs (:func:`fm2plan.flight.transit.
    route_transit`) at their transit level where it is flown (:func:`transit_leg`), and a fixed
    part: the stubs at the cruise speed and the take-off and landing at the vertical rates (one
    UAV after the other for a multirotor; a fixed-wing's runway at its minimum speed).

    Parameters
    ----------
    model : TimeModel
    zigzag : Path2D
    sites : Sites
        Launch and landing points (:class:`fm2plan.flight.takeoff_landing.Sites`).
    stub_m, ends_gap_m : float, metres
        The sites' stub, and a fixed-wing's glide and roll (:func:`fm2plan.flight.
        takeoff_landing.runway_lengths`).
    n_uav : int
        UAVs of the formation.
    room : ndarray (nx, ny) bool or None
        The cells the transits go around (None: straight).
    grid : Grid
    transit : TransitLevel or None
        How the legs are flown (:class:`fm2plan.flight.transit.TransitLevel`; None: over the
        terrain).
    together : bool
        A multirotor formation climbs and descends at the sites all at once (``pos``), not one
        UAV after the other.
    """

    def __init__(
        self,
        model: TimeModel,
        zigzag: Path2D,
        sites,
        *,
        stub_m: float,
        ends_gap_m: float,
        n_uav: int,
        room,
        grid,
        transit=None,
        together: bool = False,
    ):
        env = model.envelope
        height_agl_m = model.height_agl_m
        self.model = model
        self.xy = zigzag.xy
        self.path = zigzag
        self.t_vertex = model.vertex_times(self.xy)
        v = env.cruise_speed_mps
        # a multirotor's climbs and descents one after the other, or all at once (``together``)
        ups = 1 if together else n_uav
        vertical = height_agl_m * ups * (1.0 / env.max_climb_mps + 1.0 / env.max_descent_mps)
        if env.fixed_wing:
            vertical = 2.0 * ends_gap_m / env.min_speed_mps
        self.fixed = vertical + 2.0 * stub_m / v
        self.sites = sites
        self.room = room
        self.grid = grid
        self.transit = transit
        self._legs: dict = {}

    def _leg(self, a, b) -> float:
        from fm2plan.flight.transit import route_transit

        key = (tuple(np.round(a, 3)), tuple(np.round(b, 3)))
        if key not in self._legs:
            r = route_transit(np.vstack([a, b]), self.room, self.grid)
            m = self.model
            p, _ = lifted_xyz(r, m.terrain, m.height_agl_m)
            p[:, 2] = transit_leg(p, m.terrain, m.envelope, self.transit)
            if self.transit is None:
                self._legs[key] = path_seconds(p, m.envelope)
            else:
                fly = self.transit.envelope(m.envelope)  # at the legs' speed
                self._legs[key] = formation_seconds(self.transit.formation_xyz(p, m.terrain), fly)
        return self._legs[key]

    def airborne(self, a: int, b: int, first: bool) -> float:
        """Estimated airborne time of the sortie surveying zigzag vertices ``a`` to ``b``
        (``first``: from the launch site, else from the landing site), seconds."""
        s = self.sites
        frm = s.launch if first else s.landing
        legs = self._leg(frm, self.xy[a]) + self._leg(self.xy[b], s.landing)
        return self.fixed + legs + float(self.t_vertex[b] - self.t_vertex[a])

    def airborne_at_least(self, a: int, b: int, first: bool) -> float:
        """A lower bound of :meth:`airborne` that routes no return leg: that leg at least its
        straight length at the envelope's maximum speed, seconds (what :func:`fm2plan.flight.
        sorties.last_fit` skips candidates by)."""
        s = self.sites
        frm = s.launch if first else s.landing
        back = float(np.hypot(*(np.asarray(s.landing, float) - self.xy[b])))
        back /= self.model.envelope.max_speed_mps * (1.0 + 1e-9)
        return self.fixed + self._leg(frm, self.xy[a]) + back + float(self.t_vertex[b] - self.t_vertex[a])
