"""Take-off and landing: the sites, their runway headings and the blocks every UAV flies there.

1. **Take-off.** The UAVs stand at the ground footprints of their slots at the start of the
   formation (every two at least ``min_separation_m`` apart). A multirotor climbs vertically, one
   UAV after the other (leader first; under ``pos`` all at once: ``Ends(stagger=0)``), within
   ``max_climb_mps``; a fixed-wing rolls from rest
   along the site's runway heading and climbs out along it, all UAVs at once on parallel lines.
2. **Landing**: the take-off reversed (multirotors one after the other, in the take-off order,
   so every UAV is airborne for about the same time).

:class:`Ends` builds both blocks of one sortie for ``formation(..., ends=)``
(:func:`fm2plan.flight.formation.formation`), which times them with the rest of the flight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fm2plan.core.envelope import Envelope
from fm2plan.errors import InfeasibleError

__all__ = [
    "GLIDE_SHARE",
    "ROLL_SHARE",
    "STAGGER",
    "STUB_CYCLES",
    "Ends",
    "Sites",
    "runway_heading",
    "runway_lengths",
    "uav_name",
]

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

    launch: np.ndarray  # (2,)
    landing: np.ndarray  # (2,)
    u_launch: np.ndarray  # (2,) unit
    u_landing: np.ndarray  # (2,) unit
    # the side of the run every U-turn there takes, (2,) unit normal; None: the target's side
    n_launch: np.ndarray | None = None
    n_landing: np.ndarray | None = None


def runway_heading(
    site: np.ndarray, toward: np.ndarray, *, length_m: float, ok, relief=None, flat_m: float = 0.0, fits=None
) -> np.ndarray:
    """Unit heading of the straight run through ``site``: square to the direction of
    ``toward`` (so the departure and the approach are on either side of the site), turned in
    15° steps until ``ok(points)`` holds for the run's two ends and its samples.

    With ``relief`` (a fixed-wing's run: ``relief(points)`` is how far the ground along it
    strays from the site's, metres), the first such heading whose relief is at most ``flat_m``,
    else the one of least relief: on a hillside the run lies along the contour, as a pilot
    lays it, so the climb-out and the approach do not meet the rising ground. With ``fits``
    (``fits(u)``: the formation's runway along ``u`` passes the checks of :class:`Ends`,
    :func:`fm2plan.flight.sites.runway_fits`) a heading that fits comes first: the first flat one
    that fits, else the fitting one of least relief, else as without it (the run is then refused
    where it is flown)."""
    d = np.asarray(toward, float) - site
    base = math.atan2(d[1], d[0]) + 0.5 * math.pi if np.hypot(*d) > 0 else 0.0
    f = np.linspace(-1.0, 1.0, 41)
    best = fit_best = flat = None
    for k in range(24):
        a = base + math.radians(15.0 * ((k + 1) // 2) * (1 if k % 2 else -1)) if k else base
        u = np.array([math.cos(a), math.sin(a)])
        pts = site[None] + (f * length_m)[:, None] * u[None]
        if ok(pts):
            if relief is None:
                return u
            r = float(relief(pts))
            good = fits is None or bool(fits(u))
            if r <= flat_m and good:
                return u
            if r <= flat_m and flat is None:
                flat = u
            if best is None or r < best[0]:
                best = (r, u)
            if good and fits is not None and (fit_best is None or r < fit_best[0]):
                fit_best = (r, u)
    if fit_best is not None:
        return fit_best[1]
    if flat is not None:
        return flat
    if best is not None:
        return best[1]
    raise InfeasibleError(
        f"no straight run of {2 * length_m:.0f} m through the site at "
        f"({site[0]:.0f}, {site[1]:.0f}) stays on the map and out of the no-fly "
        "zones (the formation leaves and lands along it)",
        "launch.at",
    )


def runway_lengths(
    env: Envelope,
    offsets,
    *,
    height_agl_m: float,
    cycle_s: float,
    tube_radius_m: float,
    cell_m: float,
    cell_z_m: float,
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


class Ends:
    """The take-off and landing blocks of one sortie (``formation(..., ends=)``).

    Called with the formation's first and last rows, it returns the samples every UAV flies
    before and after them and which of those are on the ground; it then holds, per UAV, the
    sample index of its lift-off and touchdown within the sortie (``lift_off``,
    ``touch_down``) and, for a multirotor, its ground spots at each site (``spots_from``,
    ``spots_to``)."""

    def __init__(
        self,
        terrain,
        env: Envelope,
        *,
        step_m: float,
        sep: float,
        u_from,
        u_to,
        glide_m: float,
        roll_m: float,
        obstacle_top=None,
        home_from=None,
        home_to=None,
        same_site: bool = False,
        stagger: float = STAGGER,
    ):
        self.terrain = terrain
        self.stagger = float(stagger)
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
        self.lift_off = self.touch_down = None  # per UAV: sample index within the sortie
        self.keys = None  # a multirotor's sites (take-off, landing), named by the caller

    def __call__(self, pos: np.ndarray):
        U, K, _ = pos.shape
        if self.env.fixed_wing:
            # along each UAV's own first (last) heading: no kink where the runway meets the path
            pre, gp, lift = self._runway(pos[:, 0], -_unit(pos[:, 1, :2] - pos[:, 0, :2]), takeoff=True)
            post, gq, touch = self._runway(pos[:, -1], _unit(pos[:, -1, :2] - pos[:, -2, :2]), takeoff=False)
        else:
            pre, gp, lift = self._columns(pos[:, 0], self.home_from, takeoff=True)
            home_to = self.home_to
            if home_to is None and self.same_site:  # land where they took off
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
                        f"{uav_name(i)} and {uav_name(j)} would stand {d:.0f} m apart on the ground "
                        f"(< min_separation_m {self.sep:g}): the shape's slots must be that far "
                        "apart horizontally to take off from the ground (a larger spacing_m)",
                        "formation",
                    )
        if self.obst is not None:
            ii, jj = t.grid.nearest_ij(xy[:, 0], xy[:, 1])
            top = self.obst[ii, jj]
            bad = np.isfinite(top) & (top > z)
            if bad.any():
                i = int(np.argmax(bad))
                raise InfeasibleError(
                    f"{uav_name(i)} would take off or land within "
                    f"min_separation_m of an obstacle at ({xy[i, 0]:.0f}, "
                    f"{xy[i, 1]:.0f}): move the site",
                    "launch.at",
                )
        return np.column_stack([xy, z])

    # ---- multirotor: vertical columns, one UAV after the other -----------------------------

    def _columns(self, top: np.ndarray, home, *, takeoff: bool):
        """Samples of the UAVs climbing (or descending) between their ground spots and ``top``
        (U, 3), staggered: leader first, each next one starting when the one before is
        ``stagger`` (:data:`STAGGER`) of its way (0: all at once). The spots
        are ``home`` (U, 2) when given, and a short move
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
        lift = top[:, 2] - t.height_at(top[:, 0], top[:, 1])  # keep that height over it
        above = np.column_stack([xy, np.maximum(top[:, 2], g[:, 2] + 0.5 * lift)])  # level
        z0, z1 = (g[:, 2], above[:, 2]) if takeoff else (above[:, 2], g[:, 2])
        n = np.maximum(2, np.ceil(np.abs(z1 - z0) / self.h).astype(int) + 1)  # samples a climb
        start = np.zeros(U, int)
        for u in range(1, U):
            lag = int(math.ceil(self.stagger * (n[u - 1] - 1)))
            start[u] = start[u - 1] + (max(1, lag) if self.stagger > 0.0 else 0)
        end = start + n - 1  # the sample each UAV reaches its end point
        m = int(end.max()) + 1
        k = np.arange(m)[None, :]
        f = np.clip((k - start[:, None]) / (n - 1)[:, None], 0.0, 1.0)  # (U, m)
        col = np.repeat((g if takeoff else above)[:, None, :], m, axis=1).copy()
        col[:, :, 2] = z0[:, None] + f * (z1 - z0)[:, None]
        shift = float(np.linalg.norm(above - top, axis=1).max())
        move = np.zeros((U, 0, 3))
        if shift > 1e-6:  # all at once, a few metres at most
            r = max(2, math.ceil(shift / self.h) + 1)
            w = np.linspace(0.0, 1.0, r)[None, :, None]
            a_, b_ = (above, top) if takeoff else (top, above)
            move = a_[:, None, :] + w * (b_ - a_)[:, None, :]
        if takeoff:
            out = np.concatenate([col, move[:, 1:]], axis=1)[:, :-1]  # then the formation's 0
            mark = start  # the sample each lifts off from
        else:
            out = np.concatenate([move[:, :-1], col], axis=1)[:, 1:]  # after its last sample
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
                    f"{uav_name(k)}: the ground along the fixed-wing runway is {-dz:.0f} m above "
                    f"the flight path where the {'climb-out' if takeoff else 'approach'} meets "
                    "it: move the site",
                    "launch.at",
                )
            if slope * vmin > 0.95 * rate:
                raise InfeasibleError(
                    f"{uav_name(k)}: a fixed-wing {'climb-out' if takeoff else 'approach'} of "
                    f"{self.glide:.0f} m cannot {'climb' if takeoff else 'descend'} {dz:.0f} m "
                    f"within {'max_climb_mps' if takeoff else 'max_descent_mps'} {rate:g} "
                    "(the ground rises along the runway): move the site",
                    "launch.at",
                )
            surf = t.height_at(glide[1:, 0], glide[1:, 1])
            if np.any(gz[1:] < surf - 1e-6):
                raise InfeasibleError(
                    f"{uav_name(k)}: the fixed-wing "
                    f"{'climb-out' if takeoff else 'approach'} along the "
                    "runway meets rising ground: move the site",
                    "launch.at",
                )
            p = np.vstack([np.column_stack([roll, rz]), np.column_stack([glide[1:], gz[1:]])])
            out[k] = p[:-1] if takeoff else p[::-1][1:]
        nseg = out.shape[1]
        ground = np.zeros((U, nseg), bool)
        if takeoff:
            ground[:, : nr - 1] = True
            mark = np.zeros(U, int)
        else:
            ground[:, nseg - (nr - 1) :] = True
            mark = np.full(U, nseg - 1)
        return out, ground, mark


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


def uav_name(i: int) -> str:
    """The name of UAV ``i`` of a formation: ``"leader"``, then ``"follower-1"``, ..."""
    return "leader" if i == 0 else f"follower-{i}"
