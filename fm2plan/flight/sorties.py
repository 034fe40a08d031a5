"""Launch-to-landing sorties: the survey cut at lane ends into flights that fit the battery.

A mission with ``launch`` is flown as sorties. Each one is a single airborne path for the whole
formation, planned by the ``smooth`` and ``formation`` stages like the survey itself:

1. **Take-off.** The UAVs stand at the ground footprints of their slots at the start of the
   formation (every two at least ``min_separation_m`` apart). A multirotor climbs vertically, one
   UAV after the other (leader first), within ``max_climb_mps``; a fixed-wing rolls from rest
   along the site's runway heading and climbs out along it, all UAVs at once on parallel lines.
2. **Transit** from the site to where the survey resumes: the site's straight *stub* (so the
   formation leaves and comes back with the same heading, and every UAV lands where it took off
   from), then a route around the no-fly zones (:func:`fm2plan.coverage.routing.route_links`), lifted
   and smoothed in 3D over the surface at the flight height with the survey lanes (FM² in a tube,
   :func:`fm2plan.flight.smooth.smooth`).
3. **Survey**: the zigzag's own vertices from the sortie's first lane end to its last.
4. **Return** to the landing site's stub and **landing**, the take-off reversed (multirotors one
   after the other, in the take-off order, so every UAV is airborne for about the same time).

The formation stage times all of it in one pass (:func:`fm2plan.numerics.timing.time_optimal`, from rest
to rest), so every row of every phase keeps the envelope. Between sorties the UAVs stand
``turnaround_s`` on the ground (battery swap). The next sortie takes off from the landing site
and resumes at the zigzag vertex where the last one ended, so the union of the sorties' surveys
is the zigzag, each lane once.

Sortie boundaries fall at lane ends (a zigzag vertex where a transect ends). The greedy split
takes, from each resume point, the farthest lane end whose estimated airborne time fits
``endurance_s * (1 - reserve)``, plans that sortie and, if the planned airborne time (the
longest of its UAVs, lift-off to touchdown) is over the budget, steps back one lane end and
plans again. Estimates: the lifted zigzag timed as one UAV stopping at every corner, the transits
as their geodesic length around the no-fly zones at the cruise speed, the take-offs and landings
at the vertical rates, all scaled by the largest ratio of planned to estimated time seen so far.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from fm2plan.core.envelope import Envelope
from fm2plan.errors import InfeasibleError
from fm2plan.core.model import (GROUND, LANDING, RETURN, SURVEY, TAKEOFF, TRANSECT, TRANSIT, TRANSIT_OUT,
                     Formation, Path2D, Path3D, Sortie, Track)

log = logging.getLogger(__name__)

#: A multirotor starts its climb (descent) when the one before it is this share of its way.
STAGGER = 0.5
#: Straight stub at each site, in formation cycles beyond the deepest slot and the tube's turn.
STUB_CYCLES = 1.0
#: A fixed-wing climbs out (and descends on approach) at most this share of the steepest slope
#: its vertical rates allow at its minimum speed.
GLIDE_SHARE = 0.8
#: Its roll is this many times the distance it needs to reach its minimum speed at full
#: acceleration.
ROLL_SHARE = 1.5


@dataclass(frozen=True)
class Sites:
    """Where the UAVs take off and land, metric, and the runway heading at each."""

    launch: np.ndarray      # (2,)
    landing: np.ndarray     # (2,)
    u_launch: np.ndarray    # (2,) unit
    u_landing: np.ndarray   # (2,) unit


def lane_ends(path: Path2D) -> np.ndarray:
    """Zigzag vertices where a transect ends (and the last vertex): where sorties may end."""
    k = path.kind
    n = len(k)
    i = np.arange(1, n)
    ends = i[(k[:-1] == TRANSECT) & ((i == n - 1) | (k[1:] == TRANSIT))]
    return np.unique(np.concatenate([ends, [n - 1]])).astype(int)


def runway_heading(site: np.ndarray, toward: np.ndarray, *, length_m: float, ok) -> np.ndarray:
    """Unit heading of the straight run through ``site``: square to the direction of
    ``toward`` (so the departure and the approach are on either side of the site), turned in
    15° steps until ``ok(points)`` holds for the run's two ends and its samples."""
    d = np.asarray(toward, float) - site
    base = math.atan2(d[1], d[0]) + 0.5 * math.pi if np.hypot(*d) > 0 else 0.0
    f = np.linspace(-1.0, 1.0, 41)
    for k in range(24):
        a = base + math.radians(15.0 * ((k + 1) // 2) * (1 if k % 2 else -1)) if k else base
        u = np.array([math.cos(a), math.sin(a)])
        pts = site[None] + (f * length_m)[:, None] * u[None]
        if ok(pts):
            return u
    raise InfeasibleError(f"no straight run of {2 * length_m:.0f} m through the site at "
                          f"({site[0]:.0f}, {site[1]:.0f}) stays on the map and out of the no-fly "
                          "zones (the formation leaves and lands along it)", "launch.at")


def runway_lengths(env: Envelope, offsets, *, height_agl_m: float, cycle_s: float,
                   tube_radius_m: float, cell_m: float, cell_z_m: float
                   ) -> tuple[float, float, float]:
    """``(stub, glide, roll)``, metres: the straight stub the formation flies at each site (the
    deepest slot, :data:`STUB_CYCLES` cycles at the cruise speed, the tube's turn and a cell),
    and for a fixed-wing the climb-out (approach) and the ground roll before (after) it; a
    multirotor's glide and roll are 0. The site needs ``stub + glide + roll`` of clear straight
    run on either side."""
    off = np.asarray(offsets, float).reshape(-1, 3)
    back = float(max(off[:, 0].max(initial=0.0), 0.0)) if off.size else 0.0
    stub = back + STUB_CYCLES * env.cruise_speed_mps * cycle_s + 2.0 * tube_radius_m + cell_m
    if not env.fixed_wing:
        return stub, 0.0, 0.0
    up = float(max(off[:, 2].max(initial=0.0), 0.0)) if off.size else 0.0
    dz = height_agl_m + up + 2.0 * cell_z_m
    vmin = env.min_speed_mps
    slope = GLIDE_SHARE * min(env.max_climb_mps, env.max_descent_mps) / vmin
    glide = 0.5 * math.pi * dz / slope
    roll = ROLL_SHARE * vmin * vmin / (2.0 * 0.9 * env.max_accel_mps2)
    return stub, glide, roll


def turn_width(offsets, *, spacing_m: float, tube_radius_m: float, cell_m: float,
               min_separation_m: float) -> float:
    """A target behind a site's stub is reached by a U-turn onto a parallel lane this far to its
    side (as between the survey's lanes), never back along the stub itself: a lane spacing, two
    tube radii and two cells, or the shape's width and a separation."""
    off = np.asarray(offsets, float).reshape(-1, 3)
    widest = float(np.abs(off[:, 1]).max(initial=0.0)) if off.size else 0.0
    return max(float(spacing_m), 2.0 * tube_radius_m + 2.0 * float(cell_m),
               2.0 * widest + min_separation_m)


class _Ends:
    """The take-off and landing blocks of one sortie (``formation(..., ends=)``)."""

    def __init__(self, terrain, env: Envelope, *, step_m: float, sep: float, u_from, u_to,
                 glide_m: float, roll_m: float, obstacle_top=None, home_from=None, home_to=None,
                 same_site: bool = False):
        self.terrain = terrain
        self.same_site = same_site
        # a multirotor's ground spots, (U, 2), when an earlier sortie fixed them at that site
        self.home_from = home_from
        self.home_to = home_to
        self.env = env
        self.h = float(step_m)
        self.sep = float(sep)
        self.u_from = np.asarray(u_from, float)
        self.u_to = np.asarray(u_to, float)
        self.glide = float(glide_m)
        self.roll = float(roll_m)
        self.obst = obstacle_top
        self.a = self.b = 0
        self.lift_off = self.touch_down = None    # per UAV: sample index within the sortie

    def __call__(self, pos: np.ndarray):
        U, K, _ = pos.shape
        if self.env.fixed_wing:
            # along each UAV's own first (last) heading: no kink where the runway meets the path
            pre, gp, lift = self._runway(pos[:, 0], -_unit(pos[:, 1, :2] - pos[:, 0, :2]),
                                         takeoff=True)
            post, gq, touch = self._runway(pos[:, -1], _unit(pos[:, -1, :2] - pos[:, -2, :2]),
                                           takeoff=False)
        else:
            pre, gp, lift = self._columns(pos[:, 0], self.home_from, takeoff=True)
            home_to = self.home_to
            if home_to is None and self.same_site:    # land where they took off
                home_to = self.spots_from
            post, gq, touch = self._columns(pos[:, -1], home_to, takeoff=False)
        self.a, self.b = pre.shape[1], post.shape[1]
        self.lift_off = lift
        self.touch_down = self.a + K + touch
        return pre, post, gp, gq

    # ---- ground spots ----------------------------------------------------------------------

    def _spots(self, xy: np.ndarray) -> np.ndarray:
        """Ground points under ``xy`` (U, 2), checked: apart, clear of obstacles (on the sea they
        are the deck of a vessel)."""
        t = self.terrain
        z = t.height_at(xy[:, 0], xy[:, 1])
        U = len(xy)
        for i in range(U):
            for j in range(i + 1, U):
                d = float(np.hypot(*(xy[i] - xy[j])))
                if d < self.sep:
                    raise InfeasibleError(
                        f"{_name(i)} and {_name(j)} would stand {d:.0f} m apart on the ground "
                        f"(< min_separation_m {self.sep:g}): the shape's slots must be that far "
                        "apart horizontally to take off from the ground (a larger spacing_m)",
                        "formation")
        if self.obst is not None:
            ii, jj = t.grid.nearest_ij(xy[:, 0], xy[:, 1])
            top = self.obst[ii, jj]
            bad = np.isfinite(top) & (top > z)
            if bad.any():
                i = int(np.argmax(bad))
                raise InfeasibleError(f"{_name(i)} would take off or land within "
                                      f"min_separation_m of an obstacle at ({xy[i, 0]:.0f}, "
                                      f"{xy[i, 1]:.0f}): move the site", "launch.at")
        return np.column_stack([xy, z])

    # ---- multirotor: vertical columns, one UAV after the other -----------------------------

    def _columns(self, top: np.ndarray, home, *, takeoff: bool):
        """Samples of the UAVs climbing (or descending) between their ground spots and ``top``
        (U, 3), staggered: leader first, each next one starting when the one before is
        :data:`STAGGER` of its way. The spots are ``home`` (U, 2) when given, and a short move
        at altitude joins the top of each column to ``top`` (so every sortie takes off and lands
        at the same spots); else the footprints of ``top``. Returns (samples (U, n, 3),
        on_ground (U, n), per UAV the block index of its lift-off or touchdown sample)."""
        U = top.shape[0]
        xy = top[:, :2].copy() if home is None else np.asarray(home, float)
        g = self._spots(xy)
        if takeoff:
            self.spots_from = xy
        else:
            self.spots_to = xy
        t = self.terrain
        lift = top[:, 2] - t.height_at(top[:, 0], top[:, 1])       # keep that height over it
        above = np.column_stack([xy, np.maximum(top[:, 2], g[:, 2] + 0.5 * lift)])   # level
        z0, z1 = (g[:, 2], above[:, 2]) if takeoff else (above[:, 2], g[:, 2])
        n = np.maximum(2, np.ceil(np.abs(z1 - z0) / self.h).astype(int) + 1)   # samples a climb
        start = np.zeros(U, int)
        for u in range(1, U):
            start[u] = start[u - 1] + max(1, int(math.ceil(STAGGER * (n[u - 1] - 1))))
        end = start + n - 1                         # the sample each UAV reaches its end point
        m = int(end.max()) + 1
        k = np.arange(m)[None, :]
        f = np.clip((k - start[:, None]) / (n - 1)[:, None], 0.0, 1.0)          # (U, m)
        col = np.repeat((g if takeoff else above)[:, None, :], m, axis=1).copy()
        col[:, :, 2] = z0[:, None] + f * (z1 - z0)[:, None]
        shift = float(np.linalg.norm(above - top, axis=1).max())
        move = np.zeros((U, 0, 3))
        if shift > 1e-6:                            # all at once, a few metres at most
            r = max(2, math.ceil(shift / self.h) + 1)
            w = np.linspace(0.0, 1.0, r)[None, :, None]
            a_, b_ = (above, top) if takeoff else (top, above)
            move = a_[:, None, :] + w * (b_ - a_)[:, None, :]
        if takeoff:
            out = np.concatenate([col, move[:, 1:]], axis=1)[:, :-1]   # then the formation's 0
            mark = start           # the sample each lifts off from
        else:
            out = np.concatenate([move[:, :-1], col], axis=1)[:, 1:]   # after its last sample
            mark = max(move.shape[1] - 1, 0) + end - 1
        return out, np.zeros((U, out.shape[1]), bool), mark

    # ---- fixed-wing: a roll and a climb-out (an approach and a roll) along the runway ------

    def _runway(self, end: np.ndarray, u_back: np.ndarray, *, takeoff: bool):
        """Samples from the ground roll to ``end`` (U, 3) (take-off; ``u_back`` points from
        ``end`` back toward the roll) or from ``end`` to the stop (landing; ``u_back`` is the
        approach heading)."""
        U = end.shape[0]
        lift_xy = end[:, :2] + self.glide * u_back
        stop_xy = lift_xy + self.roll * u_back
        g_lift = self._spots(lift_xy)
        g_stop = self._spots(stop_xy)
        nr = max(2, math.ceil(self.roll / self.h) + 1)
        ng = max(2, math.ceil(self.glide / self.h) + 1)
        t = self.terrain
        rate = self.env.max_climb_mps if takeoff else self.env.max_descent_mps
        vmin = max(self.env.min_speed_mps, 1e-9)
        out = np.empty((U, nr + ng - 2, 3))
        for k in range(U):
            # from the stop (roll start) to the end point: roll on the ground, then the glide
            fr = np.linspace(0.0, 1.0, nr)
            roll = g_stop[k, :2][None] + fr[:, None] * (g_lift[k, :2] - g_stop[k, :2])[None]
            rz = t.height_at(roll[:, 0], roll[:, 1])
            fg = np.linspace(0.0, 1.0, ng)
            glide = g_lift[k, :2][None] + fg[:, None] * (end[k, :2] - g_lift[k, :2])[None]
            dz = end[k, 2] - g_lift[k, 2]
            gz = g_lift[k, 2] + dz * 0.5 * (1.0 - np.cos(np.pi * fg))
            slope = 0.5 * np.pi * abs(dz) / self.glide
            if dz <= 0:
                raise InfeasibleError(
                    f"{_name(k)}: the ground along the fixed-wing runway is {-dz:.0f} m above "
                    f"the flight path where the {'climb-out' if takeoff else 'approach'} meets "
                    "it: move the site", "launch.at")
            if slope * vmin > 0.95 * rate:
                raise InfeasibleError(
                    f"{_name(k)}: a fixed-wing {'climb-out' if takeoff else 'approach'} of "
                    f"{self.glide:.0f} m cannot {'climb' if takeoff else 'descend'} {dz:.0f} m "
                    f"within {'max_climb_mps' if takeoff else 'max_descent_mps'} {rate:g} "
                    "(the ground rises along the runway): move the site", "launch.at")
            surf = t.height_at(glide[1:, 0], glide[1:, 1])
            if np.any(gz[1:] < surf - 1e-6):
                raise InfeasibleError(f"{_name(k)}: the fixed-wing "
                                      f"{'climb-out' if takeoff else 'approach'} along the "
                                      "runway meets rising ground: move the site", "launch.at")
            p = np.vstack([np.column_stack([roll, rz]), np.column_stack([glide[1:], gz[1:]])])
            out[k] = p[:-1] if takeoff else p[::-1][1:]
        nseg = out.shape[1]
        ground = np.zeros((U, nseg), bool)
        if takeoff:
            ground[:, :nr - 1] = True
            mark = np.zeros(U, int)
        else:
            ground[:, nseg - (nr - 1):] = True
            mark = np.full(U, nseg - 1)
        return out, ground, mark


def _path2d(xy: np.ndarray, kind: np.ndarray, spacing_m: float) -> Path2D:
    keep = np.concatenate([[True], np.hypot(*np.diff(xy, axis=0).T) > 1e-6])
    return Path2D(xy=xy[keep], kind=kind[keep], zone=np.zeros(int(keep.sum()), np.int32),
                  spacing_m=spacing_m)


def _joined(paths: list[Path3D]) -> Path3D:
    """One path from smoothed pieces that end where the next starts (the junction kept once;
    where two ends differ in height the climb or descent between them is the join)."""
    xyz = [paths[0].xyz]
    agl = [paths[0].agl]
    for p in paths[1:]:
        same = np.linalg.norm(p.xyz[0] - xyz[-1][-1]) < 1e-6
        xyz.append(p.xyz[1:] if same else p.xyz)
        agl.append(p.agl[1:] if same else p.agl)
    return Path3D(xyz=np.vstack(xyz), agl=np.concatenate(agl),
                  ideal=np.vstack([p.ideal for p in paths]), nz=max(p.nz for p in paths))


def _side(u: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The unit normal of ``u`` on the side of ``d``."""
    n = np.array([-u[1], u[0]])
    return n if float(n @ d) >= 0 else -n


def _departure(start, u, stub, target, w) -> list[np.ndarray]:
    """Vertices after ``start``: the stub's end, then, if ``target`` is behind it, a U-turn
    onto the lane ``w`` to the target's side, flown back to abreast of the start."""
    e = start + stub * u
    if float((target - e) @ u) >= 0.0:
        return [e]
    n = _side(u, target - start)
    return [e, e + w * n, start + w * n]


def _arrival(end, u, stub, source, w) -> list[np.ndarray]:
    """Vertices before ``end``: the approach's start, preceded, if ``source`` is ahead of it,
    by the lane ``w`` to the source's side flown from abreast of the end back to it."""
    q = end - stub * u
    if float((source - q) @ u) <= 0.0:
        return [q]
    n = _side(u, source - end)
    return [end + w * n, q + w * n, q]


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


def _length(xy: np.ndarray) -> float:
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


def _name(i: int) -> str:
    return "leader" if i == 0 else f"follower-{i}"


def plan_sorties(zigzag: Path2D, terrain, *, sites: Sites, offsets, envelope: Envelope,
                 min_separation_m: float, height_agl_m: float, cycle_s: float,
                 tube_radius_m: float, cell_z_m: float, budget_s: float | None,
                 turnaround_s: float, reserve: float,
                 smooth_fn: Callable[[Path2D], Path3D],
                 formation_fn: Callable[[Path3D, Callable], Formation],
                 route_fn: Callable[[np.ndarray], np.ndarray],
                 obstacle_top=None, progress: Callable[[float], None] | None = None
                 ) -> Formation:
    """The whole mission, launch to last landing, as one timeline of every UAV.

    Parameters
    ----------
    zigzag : Path2D
        The survey (``zigzag`` stage).
    terrain : Terrain
    sites : Sites
        Launch and landing points and their runway headings (:func:`runway_heading`).
    offsets : sequence of (back, right, up)
        The formation's slots (to size the stubs).
    envelope : Envelope
    min_separation_m, height_agl_m, cycle_s, tube_radius_m, cell_z_m : float
        As in the mission.
    budget_s : float or None, seconds
        The airborne time a sortie may use, ``endurance_s * (1 - reserve)``; None: one sortie.
    turnaround_s : float, seconds
        Ground time between sorties.
    reserve : float
        The mission's reserve (for the minimum endurance an error states).
    smooth_fn, formation_fn : callable
        The ``smooth`` stage on a 2D path, and the ``formation`` stage on a 3D one with the
        ``ends`` of :func:`fm2plan.flight.formation.formation`.
    route_fn : callable
        ``route_fn(xy (n, 2)) -> (m, 2)``: the same polyline with its segments routed around the
        no-fly zones.
    obstacle_top : ndarray (nx, ny), optional
        The obstacles' tops with their clearance (no take-off column there).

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
    env = envelope
    off = np.asarray(offsets, float).reshape(-1, 3)
    step = 0.5 * min(float(terrain.grid.cell), float(cell_z_m))
    stub, glide, roll = runway_lengths(env, off, height_agl_m=height_agl_m, cycle_s=cycle_s,
                                       tube_radius_m=tube_radius_m, cell_m=terrain.grid.cell,
                                       cell_z_m=cell_z_m)
    ends_gap = glide + roll
    turn_w = turn_width(off, spacing_m=zigzag.spacing_m, tube_radius_m=tube_radius_m,
                        cell_m=terrain.grid.cell, min_separation_m=min_separation_m)

    V = zigzag.xy
    cuts = lane_ends(zigzag)
    est = _Estimator(zigzag, terrain, env, sites, height_agl_m=height_agl_m, stub_m=stub,
                     ends_gap_m=ends_gap, n_uav=1 + len(off), route_fn=route_fn)

    def plan(a: int, b: int, first: bool):
        site_from = sites.launch if first else sites.landing
        u_from = sites.u_launch if first else sites.u_landing
        site_to, u_to = sites.landing, sites.u_landing
        start = site_from + ends_gap * u_from
        end = site_to - ends_gap * u_to
        out = route_fn(np.vstack([start, *_departure(start, u_from, stub, V[a], turn_w), V[a]]))
        back_leg = route_fn(np.vstack([V[b], *_arrival(end, u_to, stub, V[b], turn_w), end]))
        # three paths smoothed apart, so a transit crossing the survey's lanes keeps its whole
        # tube (where parts of one path come close the tube narrows); the survey piece is the
        # zigzag's own vertices
        survey_kind = zigzag.kind[a:b + 1].copy()
        survey_kind[-1] = TRANSIT
        parts = [(out, np.full(len(out), TRANSIT, np.int8)), (V[a:b + 1], survey_kind),
                 (back_leg, np.full(len(back_leg), TRANSIT, np.int8))]
        leader = _joined([smooth_fn(_path2d(xy, k, zigzag.spacing_m)) for xy, k in parts])
        key_from = "launch" if first and not same_site else "landing"
        ends = _Ends(terrain, env, step_m=step, sep=min_separation_m, u_from=u_from, u_to=u_to,
                     glide_m=glide, roll_m=roll, obstacle_top=obstacle_top,
                     home_from=homes.get(key_from), home_to=homes.get("landing"),
                     same_site=same_site)
        form = formation_fn(leader, ends)
        if not env.fixed_wing:
            ends.keys = (key_from, "landing")
        return form, ends, (_length(out), _length(back_leg), V[a], V[b])

    homes: dict = {}      # a multirotor's ground spots at each site, fixed by its first sortie
    same_site = bool(np.allclose(sites.launch, sites.landing))
    pieces = []
    a, first, ratio = 0, True, 1.0
    n_last = len(V) - 1
    while a < n_last:
        later = cuts[cuts > a]
        if budget_s is None:
            b = n_last
        else:
            fits = [c for c in later if ratio * est.airborne(a, c, first) <= budget_s]
            b = fits[-1] if fits else later[0]
        while True:
            form, ends, marks = plan(a, b, first)
            air = _airborne(form, ends)
            if budget_s is None or air <= budget_s:
                break
            if b == later[0]:
                raise _too_short(est, cuts, air / est.airborne(a, b, first), budget_s, reserve,
                                 air, (a, b), lambda a_, b_, f_: _airborne(*plan(a_, b_, f_)[:2]))
            r = air / est.airborne(a, b, first)
            earlier = later[later < b]
            fits = [c for c in earlier if r * est.airborne(a, c, first) <= budget_s]
            b = fits[-1] if fits else earlier[0]
            log.info("sorties: %.0f s airborne is over the %.0f s budget; ending the sortie "
                     "earlier, at zigzag vertex %d", air, budget_s, b)
        ratio = air / max(est.airborne(a, b, first), 1e-9)
        if not env.fixed_wing:
            homes.setdefault(ends.keys[0], ends.spots_from)
            homes.setdefault(ends.keys[1], ends.spots_to)
        pieces.append((a, b, form, ends, marks, air))
        log.info("sortie %d: zigzag vertices %d-%d, %.0f s airborne", len(pieces), a, b, air)
        if progress is not None:
            progress(b / n_last)
        # the next sortie resumes where the next lane starts: the link to it is its transit
        a, first = _next_lane(zigzag, b), False
    return _stitch(pieces, terrain, turnaround_s, env, endurance_budget=budget_s)


def _next_lane(path: Path2D, i: int) -> int:
    """The first vertex at or after ``i`` that starts a transect (the last vertex if none)."""
    k = np.flatnonzero(path.kind[i:-1] == TRANSECT)
    return i + int(k[0]) if len(k) else len(path.kind) - 1


def _airborne(form: Formation, ends: _Ends) -> float:
    t = form.tracks[0].t
    return float(max(t[ends.touch_down[u]] - t[ends.lift_off[u]] for u in range(len(form.tracks))))


#: Single-lane sorties planned (the longest estimated) to state the minimum endurance.
CHECK_LANES = 3


def _too_short(est, cuts, ratio, budget_s, reserve, planned, lane, plan_air) -> InfeasibleError:
    """The error for an endurance that cannot fly one lane, with the endurance that would: the
    longest single-lane sortie, planned for the :data:`CHECK_LANES` longest estimated lanes and
    the failing one, estimated (scaled by the largest planned-to-estimated ratio) for the rest."""
    starts = [0] + [_next_lane(est.path, int(c)) for c in cuts[:-1]]
    lanes = [(int(a), int(b), i == 0) for i, (a, b) in enumerate(zip(starts, cuts)) if b > a]
    guess = np.array([est.airborne(a, b, f) for a, b, f in lanes])
    order = np.argsort(-guess)[:CHECK_LANES]
    worst, r = planned, ratio
    for i in order:
        a, b, f = lanes[int(i)]
        if (a, b) == tuple(lane):
            continue
        air = plan_air(a, b, f)
        worst = max(worst, air)
        r = max(r, air / max(guess[i], 1e-9))
    rest = np.delete(guess, order)
    need = max(worst, r * float(rest.max()) if rest.size else 0.0)
    minimum = 10.0 * math.ceil(need / (1.0 - reserve) / 10.0)
    return InfeasibleError(f"{budget_s / (1.0 - reserve):.0f} s is too short for take-off, "
                           f"transit, one lane, return and landing (zigzag vertices {lane[0]}-"
                           f"{lane[1]}: {planned:.0f} s airborne, over {budget_s:.0f} s with the "
                           f"reserve); it needs at least about {minimum:.0f} s",
                           "flight.endurance_s")


def lifted_times(xy: np.ndarray, terrain, env: Envelope, height_agl_m: float) -> np.ndarray:
    """Time at each vertex of the polyline ``xy`` flown ``height_agl_m`` over the surface by one
    UAV within ``env``'s speeds, vertical rates and acceleration (stopping at every vertex: a
    multirotor's worst case, and a fixed-wing's without its minimum speed), seconds from the
    first vertex. The estimates of the sorties and of the teams' sectors."""
    from fm2plan.numerics.timing import time_optimal

    env = replace(env, vehicle="multirotor", min_speed_mps=0.0)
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
    if keep.sum() < 2:
        return np.zeros(len(xy))
    idx = np.cumsum(keep) - 1                     # repeated vertices share a sample
    p = p[keep]
    z = terrain.height_at(p[:, 0], p[:, 1]) + height_agl_m
    cap = np.full(len(p) - 1, env.cruise_speed_mps)
    t = time_optimal(np.column_stack([p, z])[None], env, leader_cap=cap)
    return t[idx[np.asarray(at)]]


class _Estimator:
    """Airborne-time estimates of candidate sorties (module notes): the lifted polylines timed
    as one UAV that stops at every corner, within the envelope's speeds and vertical rates."""

    def __init__(self, zigzag: Path2D, terrain, env: Envelope, sites: Sites, *,
                 height_agl_m: float, stub_m: float, ends_gap_m: float, n_uav: int, route_fn):
        self.env = env
        self.terrain = terrain
        self.height = float(height_agl_m)
        self.xy = zigzag.xy
        self.path = zigzag
        self.t_vertex = self._timed(self.xy)
        v = env.cruise_speed_mps
        vertical = height_agl_m * n_uav * (1.0 / env.max_climb_mps + 1.0 / env.max_descent_mps)
        if env.fixed_wing:
            vertical = 2.0 * ends_gap_m / env.min_speed_mps
        self.fixed = vertical + 2.0 * stub_m / v
        self.sites = sites
        self.route_fn = route_fn
        self._legs: dict = {}

    def _timed(self, xy: np.ndarray) -> np.ndarray:
        """Time at each vertex of ``xy`` lifted to the flight height, seconds from the first."""
        return lifted_times(xy, self.terrain, self.env, self.height)

    def _leg(self, a, b) -> float:
        key = (tuple(np.round(a, 3)), tuple(np.round(b, 3)))
        if key not in self._legs:
            r = self.route_fn(np.vstack([a, b]))
            self._legs[key] = float(self._timed(r)[-1])
        return self._legs[key]

    def airborne(self, a: int, b: int, first: bool) -> float:
        s = self.sites
        frm = s.launch if first else s.landing
        legs = self._leg(frm, self.xy[a]) + self._leg(self.xy[b], s.landing)
        return self.fixed + legs + float(self.t_vertex[b] - self.t_vertex[a])


def _phases(form: Formation, ends: _Ends, marks) -> tuple[np.ndarray, tuple[int, int]]:
    """Phase of every sample of every UAV of one sortie, shape (U, n), and the samples where
    the leader starts and ends the survey."""
    U = len(form.tracks)
    n = form.tracks[0].t.shape[0]
    ph = np.full((U, n), SURVEY, np.int8)
    a, b = ends.a, ends.b
    K = n - a - b
    lead = form.tracks[0].xyz[a:a + K, :2]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(lead, axis=0).T))])
    s_out, s_back, pa, pb = marks
    r = s[-1]
    # the survey starts at the sample nearest its first vertex within the transit's reach, and
    # ends at the one nearest its last vertex within the return's reach (from the end)
    near_a = np.hypot(*(lead - pa).T) + np.where(s <= 1.2 * s_out + 200.0, 0.0, np.inf)
    near_b = np.hypot(*(lead - pb).T) + np.where(r - s <= 1.2 * s_back + 200.0, 0.0, np.inf)
    iB = int(np.argmin(near_a))
    iC = max(int(np.argmin(near_b)), iB)
    ph[:, a:a + iB] = TRANSIT_OUT
    ph[:, a + iC:a + K] = RETURN
    for u in range(U):
        ph[u, :ends.lift_off[u]] = GROUND
        ph[u, ends.lift_off[u]:a] = TAKEOFF
        ph[u, a + K:ends.touch_down[u] + 1] = LANDING
        ph[u, ends.touch_down[u] + 1:] = GROUND
    return ph, (a + iB, a + iC)


def _stitch(pieces, terrain, turnaround_s: float, env: Envelope, *, endurance_budget) -> Formation:
    """One timeline of every UAV from the sorties, ``turnaround_s`` on the ground between."""
    from fm2plan.core.measures import min_pairwise_distance

    U = len(pieces[0][2].tracks)
    cols = {k: [[] for _ in range(U)] for k in ("t", "xyz", "rel", "ph", "so")}
    slot = {}
    sorties = []
    t0 = 0.0
    for k, (a, b, form, ends, marks, air) in enumerate(pieces, start=1):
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
        lead = form.tracks[0]
        lift = int(ends.lift_off[0])
        touch = int(ends.touch_down[0])
        dist = float(np.linalg.norm(np.diff(lead.xyz[lift:touch + 1], axis=0), axis=1).sum())
        sorties.append(Sortie(number=k, t_start_s=t0 + float(t[int(ends.lift_off.min())]),
                              t_end_s=t0 + float(t[int(ends.touch_down.max())]),
                              airborne_s=air, distance_m=dist, survey=(int(a), int(b)),
                              survey_t_s=(t0 + float(t[iB]), t0 + float(t[iC]))))
        t0 += float(t[-1]) + turnaround_s
    tracks = []
    for u in range(U):
        t = np.concatenate(cols["t"][u])
        xyz = np.concatenate(cols["xyz"][u])
        dt = np.diff(t)
        vel = np.diff(xyz, axis=0) / dt[:, None]
        vel = np.concatenate([vel, vel[-1:]])
        agl = xyz[:, 2] - terrain.height_at(xyz[:, 0], xyz[:, 1])
        tracks.append(Track(uav=_name(u), t=t, xyz=xyz, agl=agl,
                            rel_speed=np.concatenate(cols["rel"][u]),
                            speed_mps=np.linalg.norm(vel, axis=1), vz_mps=vel[:, 2].copy(),
                            phase=np.concatenate(cols["ph"][u]),
                            sortie=np.concatenate(cols["so"][u])))
    sep = min_pairwise_distance(tracks) if U > 1 else float("nan")
    log.info("sorties: %d, mission %.0f s, min separation %.1f m", len(sorties),
             float(tracks[0].t[-1]), sep)
    return Formation(tracks=tracks, min_separation_m=sep,
                     slot_error_m={k: np.concatenate(v) for k, v in slot.items()},
                     sorties=sorties)
