"""The launch and landing sites of a mission, placed on the planning grid and checked.

A site must be on the DEM, outside the no-fly zones and the obstacles (with their clearance),
and on ground with a height; on the sea it is a vessel's deck (a warning). Each gets the heading
of the straight run the formation leaves and lands along
(:func:`fm2plan.flight.takeoff_landing.runway_heading`), clear of the map's edge and of the no-fly
zones together with the lanes a U-turn beside it may take (:func:`fm2plan.flight.transit.
turn_width`).
"""

from __future__ import annotations

import logging
import math

import numpy as np

from fm2plan.core.clearance import Clearance
from fm2plan.core.model import Path2D
from fm2plan.coverage.sensors import route_spacing_of
from fm2plan.errors import InfeasibleError, InputError
from fm2plan.flight.takeoff_landing import Sites, runway_heading, runway_lengths
from fm2plan.flight.transit import turn_width

log = logging.getLogger(__name__)

__all__ = [
    "among",
    "place_site",
    "run_check",
    "runway_checker",
    "runway_fits",
    "sortie_sites",
]


def place_site(at, field: str, terrain, airspace, obstacle_top) -> np.ndarray:
    """The lon/lat point ``at`` on the planning grid, (2,) metres, checked.

    Raises
    ------
    InputError
        Naming ``field``: the point is off the DEM, inside a no-fly zone, without a terrain
        height, or inside an obstacle (or within its clearance).
    """
    g = terrain.grid
    x, y = terrain.from_lonlat(*at)
    p = np.array([float(x[0]), float(y[0])])
    if not bool(g.contains(*p)):
        raise InputError(f"({at[0]:g}, {at[1]:g}) is outside the DEM", field)
    a = airspace
    if a is not None and a.no_fly is not None and bool(a.in_no_fly(p[:1], p[1:])[0]):
        raise InputError(f"({at[0]:g}, {at[1]:g}) is inside a no-fly zone", field)
    top = obstacle_top
    ground = float(terrain.height_at(p[:1], p[1:])[0])
    if not np.isfinite(ground):
        raise InputError(f"({at[0]:g}, {at[1]:g}) has no terrain height", field)
    if top is not None:
        i, j = g.nearest_ij(p[0], p[1])
        if np.isfinite(top[i, j]) and top[i, j] > ground:
            raise InputError(
                f"({at[0]:g}, {at[1]:g}) is inside an obstacle (or within min_separation_m of it)", field
            )
    sea = terrain.sea_level_m
    if sea is not None and ground <= float(sea) + 1e-6:
        log.warning(
            "%s (%g, %g) is on the sea: the UAVs take off from and land on a vessel there",
            field,
            at[0],
            at[1],
        )
    return p


#: A fixed-wing's run is laid square to the survey when the ground along it strays at most this
#: share of ``flight.height_agl_m`` from the site's; else along the heading of least relief.
FLAT_RUN_SHARE = 0.25


def _runway_lengths(mission, cell_m: float) -> tuple[float, float, float]:
    """The mission's ``(stub, glide, roll)`` at its sites (:func:`runway_lengths`), metres."""
    return runway_lengths(
        mission.envelope,
        mission.offsets,
        height_agl_m=mission.flight.height_agl_m,
        cycle_s=mission.formation.cycle_s,
        tube_radius_m=mission.smoothing.tube_radius_m,
        cell_m=cell_m,
        cell_z_m=mission.terrain.cell_z_m,
    )


def run_check(mission, terrain, clearance: Clearance):
    """``(length, clear)``: how far a site's straight run reaches on either side of it, metres
    (the stub, a fixed-wing's climb-out and roll, and a cell), and ``clear(points, sides=(1, -1))``:
    True when the run's ``points`` (n, 2) and the lanes a U-turn may take beside it on ``sides``
    (+1 left of its heading, -1 right, :func:`turn_width` away) are on the map and out of the
    transits' no-fly cells."""
    g = terrain.grid
    forbidden = clearance.no_fly_transit
    stub, glide, roll = _runway_lengths(mission, g.cell)
    length = stub + glide + roll + g.cell
    w = turn_width(
        mission.offsets,
        lane_spacing_m=route_spacing_of(mission),
        tube_radius_m=mission.smoothing.tube_radius_m,
        cell_m=g.cell,
        min_separation_m=mission.formation.min_separation_m,
    )

    def clear(pts, sides=(1, -1)) -> bool:
        # the run and the lanes a U-turn may take beside it (:func:`turn_width`) on ``sides``
        # (+1: left of the run's heading, -1: right)
        u = pts[-1] - pts[0]
        n = np.array([-u[1], u[0]]) / max(float(np.hypot(*u)), 1e-9)
        pts = np.vstack([pts, *(pts + s * w * n for s in sides)])
        if not bool(np.all(g.contains(pts[:, 0], pts[:, 1]))):
            return False
        if forbidden is None:
            return True
        i, j = g.nearest_ij(pts[:, 0], pts[:, 1])
        return not bool(forbidden[i, j].any())

    return length, clear


def sortie_sites(
    mission,
    terrain,
    airspace,
    zigzag: Path2D,
    clearance: Clearance,
    *,
    fit_runway: bool = False,
    exclude: tuple = (),
) -> Sites:
    """The mission's launch and landing points on the planning grid, checked
    (:func:`place_site`), and their runway headings, square to the direction of the survey's
    centre (:class:`fm2plan.flight.takeoff_landing.Sites`).

    Parameters
    ----------
    mission : Mission
        With ``launch`` (``landing.at`` None: land at the launch site).
    terrain : Terrain
    airspace : Airspace or None
    zigzag : Path2D
        The survey (its centre sets the runways' first heading).
    clearance : Clearance
        The no-fly cells at the transits' margin and the obstacle tops.
    fit_runway : bool
        A fixed-wing's run laid where its runway fits (:func:`runway_checker`; the planner asks
        for it when the run laid by the rule was refused), not only the flattest one.
    exclude : tuple of unit (2,) arrays
        With ``fit_runway``, headings not to take (tried and refused further on).
    """
    top = clearance.obstacle_top
    launch = place_site(mission.launch.at, "launch.at", terrain, airspace, top)
    landing = (
        launch
        if mission.landing.at is None
        else place_site(mission.landing.at, "landing.at", terrain, airspace, top)
    )
    length, clear = run_check(mission, terrain, clearance)

    relief = None
    if mission.envelope.fixed_wing:

        def relief(pts):  # how far the ground along the run strays from the site's
            z = terrain.height_at(pts[:, 0], pts[:, 1])
            return float(np.max(np.abs(z - z[len(z) // 2])))

    kw = dict(length_m=length, relief=relief, flat_m=FLAT_RUN_SHARE * mission.flight.height_agl_m)
    centre = zigzag.xy.mean(axis=0)
    checker = (
        runway_checker(mission, terrain, clearance) if fit_runway and mission.envelope.fixed_wing else None
    )
    fits = None
    if checker is not None:

        def fits(p, u, spread: bool = True) -> bool:
            return not among(u, exclude) and checker(p, u, spread=spread)

    def heading(site):
        """The run's heading at ``site`` and the side its U-turns take (None: the target's): a
        fixed-wing's first one whose runway fits all headings near it (:func:`runway_checker`),
        else its first one whose runway fits its own heading, else the flattest."""
        if fits is None:
            return _heading(site, None)
        got = _heading(site, lambda u: fits(site, u))
        if fits(site, got[0]):
            return got
        return _heading(site, lambda u: fits(site, u, spread=False))

    def _heading(site, fit):
        try:
            return runway_heading(site, centre, ok=lambda pts: clear(pts, (1, -1)), fits=fit, **kw), None
        except InfeasibleError as both:
            # a wide formation's lanes beside the run may not fit on both sides (a site by a
            # no-fly zone): one clear side, which every U-turn at this site then takes
            for s in (1, -1):
                try:
                    u = runway_heading(site, centre, ok=lambda pts, s=s: clear(pts, (s,)), fits=fit, **kw)
                except InfeasibleError:
                    continue
                return u, s * np.array([-u[1], u[0]])
            raise both

    u_l, n_l = heading(launch)
    u_d, n_d = (u_l, n_l) if landing is launch else heading(landing)
    return Sites(launch=launch, landing=landing, u_launch=u_l, u_landing=u_d, n_launch=n_l, n_landing=n_d)


def among(u, headings) -> bool:
    """True when the unit heading ``u`` is within a degree of one of ``headings``."""
    return any(float(np.dot(u, v)) > math.cos(math.radians(1.0)) for v in headings)


#: A runway fits a heading when it fits that heading turned this far either way (degrees): the
#: planner lays each UAV's run along its first heading, which the smoothing bends toward the survey.
FIT_SPREAD_DEG = 15.0
FIT_SPREAD_STEPS = 2


def runway_checker(mission, terrain, clearance: Clearance):
    """``fits(site, u)``: :func:`runway_fits` for the mission's fixed-wing formation, its runway's
    climb-out and roll (:func:`~fm2plan.flight.takeoff_landing.runway_lengths`) and the checks of
    :class:`~fm2plan.flight.takeoff_landing.Ends` the planner runs."""
    from fm2plan.flight.takeoff_landing import Ends

    env = mission.envelope
    g = terrain.grid
    _, glide, roll = _runway_lengths(mission, g.cell)
    step = 0.5 * min(float(g.cell), float(mission.terrain.cell_z_m))

    def factory(u):
        return Ends(
            terrain,
            env,
            step_m=step,
            sep=mission.formation.min_separation_m,
            u_from=u,
            u_to=u,
            glide_m=glide,
            roll_m=roll,
            obstacle_top=clearance.obstacle_top,
        )

    def fits_one(site, u) -> bool:
        return runway_fits(
            site, u, factory, mission.offsets, terrain, mission.flight.height_agl_m, step, glide + roll
        )

    def fits(site, u, spread: bool = True) -> bool:
        # the smoothed path leaves the stub turning toward the survey, and each UAV's runway is
        # laid along its own first (last) heading: with ``spread`` the run must fit every
        # heading within FIT_SPREAD_DEG of ``u`` (FIT_SPREAD_STEPS steps either way), and ``u``
        # a cell to either side
        if not spread:
            return fits_one(site, u)
        side = np.array([-u[1], u[0]]) * g.cell
        for k in [0, *(s * j for j in range(1, FIT_SPREAD_STEPS + 1) for s in (1, -1))]:
            a = math.radians(FIT_SPREAD_DEG * k / FIT_SPREAD_STEPS)
            v = np.array([math.cos(a) * u[0] - math.sin(a) * u[1], math.sin(a) * u[0] + math.cos(a) * u[1]])
            if not fits_one(site, v):
                return False
        # and a cell to either side (the smoothed rows there stray that far from the run's line)
        return fits_one(site + side, u) and fits_one(site - side, u)

    return fits


def runway_fits(
    site, u, ends_factory, offsets, terrain, height_agl_m: float, step_m: float, gap_m: float
) -> bool:
    """True when the formation takes off from and lands at ``site`` (2,) along heading ``u``
    (unit (2,)) without a refusal of its runway. The runway is flown as the planner flies it: the
    roll from the site, the climb-out to the survey's first rows ``gap_m`` (the climb-out and the
    roll) ahead along ``u``, and the approach from as far behind. The formation's rows there
    (the leader on the run, each follower at its offset (back, right, up), all at
    ``height_agl_m`` over their ground or the leader's height and their ``up``, the higher) are
    given to the same checks the planner runs (``ends_factory(u)``: a
    :class:`~fm2plan.flight.takeoff_landing.Ends` for that heading)."""
    off = np.asarray(offsets, float).reshape(-1, 3)
    u = np.asarray(u, float)
    right = np.array([u[1], -u[0]])
    g = terrain.grid

    def rows(at):
        xy = np.vstack([at[None, :], at[None, :] - off[:, :1] * u[None, :] + off[:, 1:2] * right[None, :]])
        if not bool(np.all(g.contains(xy[:, 0], xy[:, 1]))):
            return None
        z = terrain.height_at(xy[:, 0], xy[:, 1]) + float(height_agl_m)
        z[1:] = np.maximum(z[1:], z[0] + off[:, 2])
        return np.column_stack([xy, z])

    step = np.append(step_m * u, 0.0)[None, :]
    first, last = rows(site + gap_m * u), rows(site - gap_m * u)
    if first is None or last is None:
        return False
    pos = np.stack([first, first + step, last - step, last], axis=1)  # (U, 4, 3), along u
    try:
        ends_factory(u)(pos)
    except InfeasibleError:
        return False
    return True
