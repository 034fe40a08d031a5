"""Transit: the formation's way between a site and the survey, as a 2D path to smooth.

From the site the formation flies the site's straight *stub* (so it leaves and comes back with
the same heading, and every UAV lands where it took off from), then, when the survey is behind
the stub, a U-turn onto a parallel lane (:func:`turn_width` to the side), then a route around
the no-fly zones (:func:`route_transit`, :func:`fm2plan.coverage.routing.route_links`). The
pieces are smoothed apart in 3D (:func:`fm2plan.flight.smooth.smooth`) and joined
(:func:`joined`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from fm2plan.core.geometry import in_frame
from fm2plan.core.model import Path2D, Path3D

__all__ = [
    "RAMP_SHARE",
    "STUB_TURN_DEG",
    "TransitLevel",
    "arrival",
    "departure",
    "joined",
    "path2d",
    "polyline_length",
    "route_transit",
    "turn_width",
]


#: Under ``pos`` a multirotor flies from a site's stub straight toward its target, or into the
#: stub from its source, when the turn there is at most this (degrees); beyond it, and for a
#: fixed-wing at 90°, the U-turn lane of :func:`departure` / :func:`arrival`.
STUB_TURN_DEG = 135.0


def turn_width(
    offsets, *, lane_spacing_m: float, tube_radius_m: float, cell_m: float, min_separation_m: float
) -> float:
    """A target behind a site's stub is reached by a U-turn onto a parallel lane this far to its
    side (as between the survey's lanes), never back along the stub itself: a lane spacing, two
    tube radii and two cells, or the shape's width and a separation."""
    off = np.asarray(offsets, float).reshape(-1, 3)
    widest = float(np.abs(off[:, 1]).max(initial=0.0)) if off.size else 0.0
    return max(
        float(lane_spacing_m), 2.0 * tube_radius_m + 2.0 * float(cell_m), 2.0 * widest + min_separation_m
    )


def path2d(xy: np.ndarray, kind: np.ndarray, lane_spacing_m: float) -> Path2D:
    """``xy`` (n, 2) with its segment kinds as a :class:`Path2D` to smooth, repeated vertices
    (closer than a micrometre) dropped."""
    keep = np.concatenate([[True], np.hypot(*np.diff(xy, axis=0).T) > 1e-6])
    return Path2D(
        xy=xy[keep], kind=kind[keep], zone=np.zeros(int(keep.sum()), np.int32), lane_spacing_m=lane_spacing_m
    )


def joined(paths: list[Path3D], fast: list[bool] | None = None) -> Path3D:
    """One path from smoothed pieces that end where the next starts (the junction kept once;
    where two ends differ in height the climb or descent between them is the join). ``fast``,
    optional: per piece, whether it is flown as a transit; the path's ``fast`` mask is then its
    pieces' (a junction kept once is the piece's before it)."""
    xyz = [paths[0].xyz]
    agl = [paths[0].agl]
    mask = [np.full(len(paths[0].xyz), bool(fast[0]))] if fast is not None else []
    for i, p in enumerate(paths[1:], start=1):
        same = np.linalg.norm(p.xyz[0] - xyz[-1][-1]) < 1e-6
        xyz.append(p.xyz[1:] if same else p.xyz)
        agl.append(p.agl[1:] if same else p.agl)
        if fast is not None:
            mask.append(np.full(len(xyz[-1]), bool(fast[i])))
    return Path3D(
        xyz=np.vstack(xyz),
        agl=np.concatenate(agl),
        ideal=np.vstack([p.ideal for p in paths]),
        nz=max(p.nz for p in paths),
        fast=np.concatenate(mask) if fast is not None else None,
    )


def _side(u: np.ndarray, d: np.ndarray) -> np.ndarray:
    """The unit normal of ``u`` on the side of ``d``."""
    n = np.array([-u[1], u[0]])
    return n if float(n @ d) >= 0 else -n


def departure(start, u, stub, target, w, side=None, max_turn_deg: float = 90.0) -> list[np.ndarray]:
    """Vertices after ``start``: the stub's end, then, if ``target`` is behind it (the turn
    there toward it over ``max_turn_deg``), a U-turn onto the lane ``w`` to the target's side
    (or to ``side``, a unit normal of ``u``, where only that side is clear:
    :func:`fm2plan.flight.sites.sortie_sites`), flown back to abreast of the start."""
    e = start + stub * u
    if _turn_ok(target - e, u, max_turn_deg, side):
        return [e]
    n = _side(u, target - start) if side is None else np.asarray(side, float)
    return [e, e + w * n, start + w * n]


def arrival(end, u, stub, source, w, side=None, max_turn_deg: float = 90.0) -> list[np.ndarray]:
    """Vertices before ``end``: the approach's start, preceded, if ``source`` is ahead of it
    (the turn there onto the approach over ``max_turn_deg``), by the lane ``w`` to the source's
    side (or to ``side``, as for :func:`departure`) flown from abreast of the end back to it."""
    q = end - stub * u
    if _turn_ok(q - source, u, max_turn_deg, side):
        return [q]
    n = _side(u, source - end) if side is None else np.asarray(side, float)
    return [end + w * n, q + w * n, q]


def _turn_ok(d: np.ndarray, u: np.ndarray, max_turn_deg: float, side) -> bool:
    """True when flying along ``d`` straight after (or before) the stub's heading ``u`` turns
    at most ``max_turn_deg`` (at 90°: ``d`` not against ``u``); with only one clear ``side``
    (a unit normal of ``u``), the square rule."""
    n = float(np.hypot(*d))
    if n <= 1e-9:
        return True
    if max_turn_deg <= 90.0 or side is not None:
        return float(d @ u) >= 0.0
    return float(d @ u) / n >= math.cos(math.radians(max_turn_deg))


def polyline_length(xy: np.ndarray) -> float:
    """Length of the polyline ``xy`` (n, 2), metres (the transits' lengths the phases read)."""
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


def route_transit(xy: np.ndarray, room: np.ndarray | None, grid) -> np.ndarray:
    """The polyline ``xy`` (n, 2) with its segments routed around the cells of ``room`` (the
    no-fly zones grown by the formation's widest offset and a cell), as links between lanes are
    (:func:`fm2plan.coverage.routing.route_links`); ``xy`` itself without no-fly zones."""
    from fm2plan.coverage.routing import route_links

    if room is None:
        return xy
    room = _open_ends(xy, room, grid)
    kind = np.full(len(xy), 1, np.int8)
    return route_links(xy, kind, np.zeros(len(xy), np.int32), room, grid)[0]


def _open_ends(xy: np.ndarray, room: np.ndarray, grid) -> np.ndarray:
    """``room`` opened around the polyline's two ends where they lie in it (a lane's end by a
    cliff of the band, :mod:`fm2plan.flight.band`, whose room is narrower than the
    formation's): the disc up to the nearest free cell and a cell more, so that the leg leaves
    and reaches its ends as the lanes' own turns do. Unchanged where the ends are free (no-fly
    zones keep the lanes' ends out of their room)."""
    out = None
    for p in (xy[0], xy[-1]):
        i, j = (int(v) for v in grid.nearest_ij(p[0], p[1]))
        if not (0 <= i < room.shape[0] and 0 <= j < room.shape[1]) or not room[i, j]:
            continue
        free = np.argwhere(~room)
        if not len(free):
            return room
        d = float(np.min(np.hypot(free[:, 0] - i, free[:, 1] - j))) + 1.0
        ii, jj = np.ogrid[: room.shape[0], : room.shape[1]]
        if out is None:
            out = room.copy()
        out &= ~((ii - i) ** 2 + (jj - j) ** 2 <= d * d)
    return room if out is None else out


#: A level transit climbs and descends at most this share of the vertical rates at the cruise
#: speed (so it is flown at that speed, with room for the followers' own ground).
RAMP_SHARE = 0.8
#: The band's floors over the formation's reach are soft: metres of flight per metre of leg
#: and metre under them (:meth:`TransitLevel.band`).
SOFT_FLOOR = 0.05
#: The lowest fast leg's cost of a metre above its aim, per metre of leg (:meth:`TransitLevel.band`
#: with ``low``): a tenth of the straightness weight, so that the leg follows a dip in the ground
#: longer than about 40 m (its vertical travel ``2 D`` at 1e-3 against ``D W / 2`` metres held
#: over it), where at a hundredth it held its level over dips up to about 400 m long; and far
#: below a metre of flight, so that it never trades flight time. On the
#: rugged site missions the leader's median height over all rows came down by up to 1.7 m,
#: and two sorties from 1.03 to 0.98 and 1.00 of the transit budget (issue 22).
LOW_WEIGHT = 1e-4
#: Kept over each UAV's own floor and under its ceiling by :meth:`TransitLevel.slot_bounds`,
#: metres: the bounds are those of the cells the UAV and its segments are over, exact, and the
#: formation's hard checks hold every sample and segment whatever the profile.
SLOT_MARGIN_M = 1.0
#: The fastest leg's vertical bends (:meth:`TransitLevel.band` with ``curve_m``): a change of
#: slope over a metre of leg beyond this share of ``1 / curve_m`` (the vertical acceleration
#: at the cruise speed) costs CURVE_WEIGHT metres of flight per unit of slope. Without it the
#: LP, blind to the acceleration, takes among equally fast legs one with near-vertical steps,
#: which the formation flies 20-50 % slower than the LP counts.
CURVE_SHARE = 0.5
CURVE_WEIGHT = 20.0


@dataclass(frozen=True)
class TransitLevel:
    """How the sorties fly between a site and the survey: at a transit level, or over the terrain.

    A level transit climbs once from where the leg starts to a level that clears the route by
    ``min_agl_m`` (over the highest surface within the formation's reach of the route, and the
    obstacles' tops), cruises there and descends once to where the leg ends
    (:meth:`profile`). Under a ceiling the level is held under ``ceiling_agl_m`` over the lowest
    surface within that reach: where the ceiling forbids it the leg keeps below the ceiling's
    slope-limited envelope, down to the terrain-following path (a piecewise mix). ``mode``:
    ``"level"``, ``"terrain"`` (the smoothed terrain-following leg as it is) or ``"auto"`` (the
    faster of the two, timed by :func:`fm2plan.flight.time_model.path_seconds`).

    Parameters
    ----------
    mode : str
        ``transit.mode``.
    altitude_m : float or None, metres
        ``transit.altitude_m``: the level's altitude above the datum (None: the lowest level
        that clears the route).
    reach_m : float, metres
        Horizontal reach of the formation around the leader (widest offset, a tube radius and a
        cell): the surface within it is under some UAV.
    below_m : float, metres
        How far the lowest slot is below the leader (0 or more).
    min_agl_m, ceiling_agl_m : float, float or None, metres
    up_slope, down_slope : float
        Largest climb and descent per metre of the level's ramps.
    margin_m : float, metres
        Kept over the floors and under the ceiling's tops (a vertical cell).
    obstacle_top : ndarray (nx, ny) float64 or None, metres
    offsets : ndarray (m, 3) float64 or None, metres
        The followers' slots (back, right, up) (:meth:`formation_xyz`).
    follower_floor_m : float, metres
        How high over its ground a follower keeps at least (the formation's ``z_floor``).
    per_slot_m : float or None, metres
        None: the floors and ceilings of :meth:`bounds` are over a disc of ``reach_m`` around
        the leader. A length (``coverage.pattern: pos``, a multirotor: the formation's cycle at
        the legs' speed): over each UAV's own slot along the leg instead (its heading the leg's
        direction from this far behind to this far ahead, as the formation's frame turns), a
        cell around it, each UAV at the shape's level (:meth:`slot_bounds`).
    curve_m : float or None, metres
        None: :meth:`band` counts no acceleration. A length (with ``per_slot_m``: the cruise
        speed squared over ``max_accel_mps2``): :meth:`band` prices the leg's vertical bends
        beyond ``CURVE_SHARE / curve_m`` per metre (``CURVE_WEIGHT``), so that of equally fast
        legs it flies a smooth one, not steps the formation would fly slower.
    lift_m : float, metres
        ``height_agl_m - min_agl_m``: how far above its floors the lowest fast leg
        (:meth:`band` with ``low=True``) aims, so that it flies the survey's height where the
        vertical rates let it.
    speed_mps : float or None, m/s
        The legs' speed: with ``per_slot_m`` (a closed shape's transits) the envelope's maximum,
        "cruise at max speed" (issue 22), else its cruise speed (:meth:`envelope`).
    """

    mode: str
    altitude_m: float | None
    reach_m: float
    below_m: float
    min_agl_m: float
    ceiling_agl_m: float | None
    up_slope: float
    down_slope: float
    margin_m: float
    obstacle_top: np.ndarray | None = None
    offsets: np.ndarray | None = None
    follower_floor_m: float = 0.0
    lift_m: float = 0.0
    per_slot_m: float | None = None
    curve_m: float | None = None
    speed_mps: float | None = None

    @classmethod
    def of(cls, mission, clearance, offsets, *, cell_m: float, per_slot: bool = False) -> TransitLevel:
        """The mission's transit (``transit.mode``, ``transit.altitude_m``) with its vehicle's
        ramps and its formation's reach; ``per_slot``: its bounds over each UAV's own slot
        (``per_slot_m``, the formation's cycle at the legs' speed, the envelope's maximum)."""
        from fm2plan.core.clearance import widest_offset_m

        env = mission.envelope
        off = np.asarray(offsets, float).reshape(-1, 3)
        v = env.transit_speed_mps(per_slot)
        return cls(
            mode=mission.transit.mode,
            altitude_m=mission.transit.altitude_m,
            reach_m=widest_offset_m(off) + mission.smoothing.tube_radius_m + float(cell_m),
            below_m=float(max(0.0, -off[:, 2].min(initial=0.0))) if off.size else 0.0,
            min_agl_m=float(clearance.min_agl_m),
            ceiling_agl_m=clearance.ceiling_agl_m,
            up_slope=RAMP_SHARE * env.max_climb_mps / v,
            down_slope=RAMP_SHARE * env.max_descent_mps / v,
            margin_m=float(mission.terrain.cell_z_m),
            obstacle_top=clearance.obstacle_top,
            offsets=off,
            follower_floor_m=float(clearance.min_agl_m)
            + max(
                0.5 * float(mission.terrain.cell_z_m),
                0.5 * min(mission.smoothing.saturation_m, mission.flight.height_agl_m - clearance.min_agl_m),
            ),
            lift_m=max(0.0, float(mission.flight.height_agl_m) - float(clearance.min_agl_m)),
            per_slot_m=float(mission.formation.cycle_s) * v if per_slot else None,
            curve_m=v * v / float(env.max_accel_mps2) if per_slot else None,
            speed_mps=float(v),
        )

    def envelope(self, env):
        """``env`` with the legs' speed (:attr:`speed_mps`) as its cruise speed: what they are
        timed at."""
        if self.speed_mps is None or self.speed_mps == env.cruise_speed_mps:
            return env
        return replace(env, cruise_speed_mps=min(float(self.speed_mps), env.max_speed_mps))

    def bounds(self, xy: np.ndarray, terrain) -> tuple[np.ndarray, np.ndarray]:
        """The lowest altitude a level may have over each point of ``xy`` (n, 2) (the highest
        surface within the reach, plus ``min_agl_m``, the lowest slot and the margin; the
        obstacles' tops), and the highest (the lowest surface within the reach plus the
        ceiling, less the margin; +inf without one), metres."""
        from scipy.ndimage import maximum_filter, minimum_filter

        from fm2plan.flight.smooth.lift import FootprintMax

        if self.per_slot_m is not None:
            return self.slot_bounds(xy, terrain)
        g = terrain.grid
        k = int(math.ceil(self.reach_m / g.cell)) + 1
        ii, jj = g.nearest_ij(xy[:, 0], xy[:, 1])
        nx, ny = terrain.height.shape
        i0, i1 = max(int(ii.min()) - k, 0), min(int(ii.max()) + k + 1, nx)
        j0, j1 = max(int(jj.min()) - k, 0), min(int(jj.max()) + k + 1, ny)
        fm = FootprintMax(terrain)
        hi = maximum_filter(fm.crop(i0, i1, j0, j1), size=2 * k + 1, mode="nearest")
        floor = hi[ii - i0, jj - j0] + self.min_agl_m + self.below_m + self.margin_m
        if self.obstacle_top is not None:
            top = maximum_filter(self.obstacle_top[i0:i1, j0:j1], size=2 * k + 1, mode="nearest")
            floor = np.maximum(floor, top[ii - i0, jj - j0] + self.margin_m)
        if self.ceiling_agl_m is None:
            return floor, np.full(len(xy), np.inf)
        lo = minimum_filter(fm.crop_min(i0, i1, j0, j1), size=2 * k + 1, mode="nearest")
        return floor, lo[ii - i0, jj - j0] + self.ceiling_agl_m - self.margin_m

    def slot_bounds(self, xy: np.ndarray, terrain) -> tuple[np.ndarray, np.ndarray]:
        """The floor and top of :meth:`slot_levels`."""
        floor, top, _ = self.slot_levels(xy, terrain)
        return floor, top

    def slot_levels(
        self, xy: np.ndarray, terrain, *, below: bool = False
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`bounds` over each UAV's own slot: the lowest altitude the leader may fly over
        each point of ``xy`` (n, 2) with every UAV at the shape's level (the leader at ``z``,
        follower ``i`` at ``z + up_i``), the highest, and the altitude that puts every UAV at
        least at the height asked (``min_agl_m + lift_m``) over the ground right below it (the
        lowest fast leg's aim, :meth:`band` with ``low``: soft, the floors hold), metres. Under
        a ceiling the aim is over the highest ground of the cells its segments cross, as the
        floor, unless ``below``: there, a leg aimed lower follows more of the dips within the
        band, which the formation flies slower than the programme counts (a rugged site
        mission's sortie at 1.03 of the transit budget, where it is at 0.97), so both are
        offered and timed with the formation
        (:func:`~fm2plan.flight.time_model.transit_leg`); without one, over the ground below:
        on a mountain mission 6 km from its site the leader's median height over its transits
        out came down from 82.5 to 70.8 m for 60 m asked (over all its rows from 63.8 to
        61.3 m), in the same times.

        Each UAV's floor is the highest surface (:class:`~fm2plan.flight.smooth.lift.FootprintMax`:
        the DEM's own bilinear surface) over the cell it is in at this point and at the two
        neighbouring points (its segments to them cross those cells), plus its own clearance
        (``min_agl_m`` for the leader, ``follower_floor_m`` for a follower, which is what it
        keeps over its ground), ``SLOT_MARGIN_M`` and the obstacles' tops; its top the lowest
        surface there plus the ceiling, less the margin. A follower's position is its slot in
        the leader's frame in two frames, both taken as the frame turns between them: heading
        along the leg from ``per_slot_m`` behind to ``per_slot_m`` ahead (the formation's
        headings, :func:`fm2plan.flight.formation.geometry.headings`), and along the leg's
        local direction. The leader's floor and top are the maximum and the minimum over the
        UAVs.
        """
        from scipy.ndimage import maximum_filter1d, minimum_filter1d

        from fm2plan.core.geometry import arc_length, points_at
        from fm2plan.flight.formation.geometry import clip_to_grid
        from fm2plan.flight.smooth.lift import FootprintMax

        xy = np.asarray(xy, float)
        g = terrain.grid
        off = np.zeros((0, 3)) if self.offsets is None else np.asarray(self.offsets, float).reshape(-1, 3)
        pts = [(xy, self.min_agl_m, 0.0)]
        if len(off) and len(xy) >= 2:
            s = arc_length(xy)
            cycle = points_at(xy, s + self.per_slot_m, s) - points_at(xy, s - self.per_slot_m, s)
            for d in (cycle, np.gradient(xy, axis=0)):
                n = np.hypot(d[:, 0], d[:, 1])
                head = np.where((n > 1e-9)[:, None], d / np.maximum(n, 1e-12)[:, None], np.array([1.0, 0.0]))
                pts += [
                    (np.column_stack(in_frame(xy, head, b, r)), self.follower_floor_m, float(u))
                    for b, r, u in off
                ]
        allp = np.vstack([p for p, _, _ in pts])
        ii, jj = g.nearest_ij(allp[:, 0], allp[:, 1])
        i0, i1 = int(ii.min()), int(ii.max()) + 1
        j0, j1 = int(jj.min()), int(jj.max()) + 1
        fm = FootprintMax(terrain)
        hi = fm.crop(i0, i1, j0, j1)
        tops = None if self.obstacle_top is None else self.obstacle_top[i0:i1, j0:j1]
        lo = None if self.ceiling_agl_m is None else fm.crop_min(i0, i1, j0, j1)
        n = len(xy)
        floor = np.full(n, -np.inf)
        ceil = np.full(n, np.inf)
        aim = np.full(n, -np.inf)
        at0 = 0
        for p, clear, u in pts:
            a, b = ii[at0 : at0 + len(p)] - i0, jj[at0 : at0 + len(p)] - j0
            at0 += len(p)
            f = hi[a, b] + clear + SLOT_MARGIN_M - u
            if tops is not None:
                f = np.maximum(f, tops[a, b] + SLOT_MARGIN_M - u)
            # the segments to the neighbouring points cross their cells too
            floor = np.maximum(floor, maximum_filter1d(f, size=3, mode="nearest"))
            # the height asked (the lowest fast leg's aim; soft: the floors hold) over the
            # ground right below each UAV; under a ceiling over the highest ground of the cells
            # its segments cross, as its floor
            if lo is None or below:
                q = clip_to_grid(p, terrain)
                asked = terrain.height_at(q[:, 0], q[:, 1]) + self.min_agl_m + self.lift_m - u
            else:
                asked = hi[a, b] + self.min_agl_m + self.lift_m + SLOT_MARGIN_M - u
                asked = maximum_filter1d(asked, size=3, mode="nearest")
            aim = np.maximum(aim, asked)
            if lo is not None:
                c = lo[a, b] + self.ceiling_agl_m - SLOT_MARGIN_M - u
                ceil = np.minimum(ceil, minimum_filter1d(c, size=3, mode="nearest"))
        return floor, ceil, aim

    def profile(self, xyz: np.ndarray, terrain, *, where: str = "transit") -> np.ndarray:
        """Altitudes of a level transit along the leg ``xyz`` (n, 3) (a terrain-following,
        safe path: the smoothed leg), metres; its ends kept.

        The level ``z_T`` (``altitude_m``, or the highest of the floors of :meth:`bounds` over
        the leg) is reached from the first point and left for the last within the ramps'
        slopes, held under the ceiling's envelope (the tops of :meth:`bounds` lowered to those
        slopes), and never below the lower of the leg itself and the floors raised to those
        slopes: where the ceiling forbids the level the leg flies at the ceiling's envelope,
        down to the terrain-following leg.

        Raises
        ------
        MissionError
            ``transit.altitude_m`` does not clear the route by ``min_agl_m`` or is above the
            ceiling over it.
        """
        from fm2plan.core.gridops import cone_lift
        from fm2plan.errors import MissionError

        z = np.asarray(xyz[:, 2], float)
        n = len(z)
        if n < 3:
            return z.copy()
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xyz[:, :2], axis=0).T))])
        L = s[-1]
        up, down = self.up_slope, self.down_slope
        floor, top = self.bounds(xyz[:, :2], terrain)
        z0, z1 = z[0], z[-1]
        # the level part: where the ramps from both ends reach it
        zt = float(floor.max()) if self.altitude_m is None else float(self.altitude_m)
        cand = np.clip(zt, z0 - down * s, z0 + up * s)
        cand = np.clip(cand, z1 - up * (L - s), z1 + down * (L - s))
        if self.altitude_m is not None:
            level = np.abs(cand - zt) < 1e-6
            if float(floor.max()) > zt:  # the level is the one that clears the whole route
                k = int(np.argmax(floor))
                raise MissionError(
                    f"{zt:.0f} m does not clear the {where} by min_agl_m ({self.min_agl_m:g} m) "
                    f"near ({xyz[k, 0]:.0f}, {xyz[k, 1]:.0f}): it needs at least {floor.max():.0f} m",
                    "transit.altitude_m",
                )
            if level.any() and float((zt - top)[level].max()) > 0.0:
                k = int(np.argmax(np.where(level, zt - top, -np.inf)))
                raise MissionError(
                    f"{zt:.0f} m is above airspace.ceiling_agl_m over the {where} near "
                    f"({xyz[k, 0]:.0f}, {xyz[k, 1]:.0f}): at most {top[level].min():.0f} m there",
                    "transit.altitude_m",
                )
        lower = np.minimum(z, cone_lift(floor, s, down=down, up=up))
        if np.isfinite(top).any():
            cap = -cone_lift(-top, s, down=up, up=down)
            cand = np.minimum(cand, cap)
        out = np.maximum(lower, cand)
        out[0], out[-1] = z0, z1
        return out

    def band(self, xyz: np.ndarray, terrain, *, low: bool = False, below: bool = False) -> np.ndarray:
        """Altitudes of the fastest leg along ``xyz`` (n, 3) (the smoothed terrain-following leg)
        within the band between the floors and the ceiling of :meth:`bounds`, metres; its ends
        kept. Where the band is empty over the formation's reach the leg keeps its own altitude.
        ``low``: among the fastest legs, the lowest one, no lower than ``lift_m`` over the floors
        (the survey's height over the highest ground within the reach; with ``per_slot_m`` the
        height asked over the ground right below each UAV, under a ceiling over the highest
        ground of its cells unless ``below``: :meth:`slot_levels`) where it can keep that:
        over rolling ground as fast as the level and flown at the height asked, not a level
        over the valleys at the height of the highest ridge.

        Notes
        -----
        Flown at the legs' speed ``v`` (:attr:`speed_mps`) and at most ``up_slope · v`` up and
        ``down_slope · v`` down, segment ``i`` (``ds_i`` long, climbing ``dz_i``) takes ``max(ds_i,
        dz_i / up, -dz_i / down) / v``: a convex, piecewise-linear time. Its minimum over the
        altitudes within the band is a linear programme (HiGHS, :func:`scipy.optimize.linprog`), with
        the vertical travel ``sum |dz_i|`` added at a small weight so that among equally fast profiles
        the straightest is flown (a level where the band allows one); with ``low``, each metre above
        ``floor + lift_m`` costs LOW_WEIGHT per metre of leg, small enough that no time is given for
        it. With ``curve_m`` each change of slope between two segments beyond ``CURVE_SHARE`` times
        their mean length over ``curve_m`` costs CURVE_WEIGHT metres per unit (the formation's
        vertical acceleration, which the LP does not count). Under a ceiling this is what the descent
        rate allows: where the ground falls faster than the descent slope the leg starts down early,
        inside the band, instead of hugging the ceiling.
        """
        from scipy.optimize import linprog
        from scipy.sparse import bmat, diags, identity

        z = np.asarray(xyz[:, 2], float)
        n = len(z)
        if n < 3:
            return z.copy()
        ds = np.hypot(*np.diff(xyz[:, :2], axis=0).T)
        if self.per_slot_m is not None:
            floor, top, aim = self.slot_levels(xyz[:, :2], terrain, below=below)
        else:
            floor, top = self.bounds(xyz[:, :2], terrain)
            aim = floor + self.lift_m
        lo = np.minimum(floor, z)
        hi = np.maximum(top, z)
        lo[0] = hi[0] = z[0]
        lo[-1] = hi[-1] = z[-1]
        m = n - 1
        # the floors over the whole formation's reach are soft (below them a follower meets its
        # own floor and the formation slows to its ground's ups and downs): each metre under
        # them costs SOFT_FLOOR metres of flight per metre of leg
        soft = np.where(floor <= top, floor, lo)
        around = 0.5 * (np.concatenate([ds, [0.0]]) + np.concatenate([[0.0], ds]))
        D = diags([-np.ones(m), np.ones(m)], [0, 1], shape=(m, n), format="csr")  # dz
        eye = identity(m, format="csr")
        rows = [
            [D / self.up_slope, -eye, None, None],  # dz / up <= tau
            [-D / self.down_slope, -eye, None, None],  # -dz / down <= tau
            [D, None, -eye, None],  # |dz| <= w
            [-D, None, -eye, None],
            [-identity(n), None, None, -identity(n)],  # soft - z <= slack
        ]
        weight = 1e-3
        c = [np.zeros(n), np.ones(m), np.full(m, weight), SOFT_FLOOR * around]
        free = np.full(m, np.inf)
        bounds = [
            np.column_stack([lo, hi]),
            np.column_stack([ds, free]),
            np.column_stack([np.zeros(m), free]),
            np.column_stack([np.zeros(n), np.full(n, np.inf)]),
        ]
        b = [np.zeros(4 * m), -soft]
        if low:  # z - (floor + lift) <= above, each metre of it at LOW_WEIGHT per metre of leg
            rows = [r + [None] for r in rows] + [[identity(n), None, None, None, -identity(n)]]
            c.append(LOW_WEIGHT * around)
            bounds.append(np.column_stack([np.zeros(n), np.full(n, np.inf)]))
            b.append(np.maximum(np.maximum(aim, floor), lo))
        if self.curve_m is not None and n >= 3:
            # |slope change| <= CURVE_SHARE ds / curve_m + bend, each unit of bend at CURVE_WEIGHT
            G = (diags(1.0 / np.maximum(ds, 1e-9)) @ D).tocsr()
            G = (G[1:] - G[:-1]).tocsr()  # (m - 1, n)
            width = len(rows[0])
            rows = [r + [None] for r in rows]
            rows += [
                [G] + [None] * (width - 1) + [-identity(m - 1)],
                [-G] + [None] * (width - 1) + [-identity(m - 1)],
            ]
            c.append(np.full(m - 1, CURVE_WEIGHT))
            bounds.append(np.column_stack([np.zeros(m - 1), np.full(m - 1, np.inf)]))
            bend = CURVE_SHARE * 0.5 * (ds[1:] + ds[:-1]) / self.curve_m
            b += [bend, bend]
        A = bmat(rows, format="csr")
        c = np.concatenate(c)
        bounds = np.vstack(bounds)
        b = np.concatenate(b)
        res = linprog(c, A_ub=A, b_ub=b, bounds=bounds, method="highs")
        if res.status != 0:  # cannot happen: the leg itself is feasible; keep it
            return z.copy()
        out = np.clip(res.x[:n], lo, hi)
        out[0], out[-1] = z[0], z[-1]
        return out

    def formation_xyz(self, xyz: np.ndarray, terrain) -> np.ndarray:
        """Every UAV's rough position along the leader's leg ``xyz`` (n, 3), shape (1 + m, n, 3),
        metres: each follower at its slot in the leader's frame (heading along the leg), at the
        shape's level (as the formation holds it on a transit) but at least
        ``follower_floor_m`` over its own ground and under the ceiling over it: what the
        formation's timing meets (:func:`fm2plan.flight.time_model.transit_leg`)."""
        xyz = np.asarray(xyz, float)
        off = np.zeros((0, 3)) if self.offsets is None else np.asarray(self.offsets, float).reshape(-1, 3)
        out = np.empty((1 + len(off), len(xyz), 3))
        out[0] = xyz
        if not len(off) or len(xyz) < 2:
            out[1:] = xyz
            return out
        d = np.gradient(xyz[:, :2], axis=0)
        norm = np.hypot(d[:, 0], d[:, 1])
        d = d / np.maximum(norm, 1e-9)[:, None]
        g = terrain.grid
        for i, (b, r, u) in enumerate(off, start=1):
            x, y = in_frame(xyz[:, :2], d, b, r)
            x = np.clip(x, g.x0, g.x0 + (g.nx - 1) * g.cell)
            y = np.clip(y, g.y0, g.y0 + (g.ny - 1) * g.cell)
            ground = terrain.height_at(x, y)
            z = np.maximum(xyz[:, 2] + u, ground + self.follower_floor_m)
            if self.ceiling_agl_m is not None:
                z = np.minimum(z, ground + self.ceiling_agl_m)
            out[i] = np.column_stack([x, y, z])
        return out
