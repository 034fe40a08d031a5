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

import numpy as np

from fm2plan.core.clearance import Clearance
from fm2plan.core.model import Path2D
from fm2plan.coverage.sensors import route_spacing_of
from fm2plan.errors import InfeasibleError, InputError
from fm2plan.flight.takeoff_landing import Sites, runway_heading, runway_lengths
from fm2plan.flight.transit import turn_width

log = logging.getLogger(__name__)

__all__ = ["place_site", "sortie_sites"]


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


def sortie_sites(mission, terrain, airspace, zigzag: Path2D, clearance: Clearance) -> Sites:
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
    """
    g = terrain.grid
    forbidden = clearance.no_fly_transit
    top = clearance.obstacle_top
    launch = place_site(mission.launch.at, "launch.at", terrain, airspace, top)
    landing = (
        launch
        if mission.landing.at is None
        else place_site(mission.landing.at, "landing.at", terrain, airspace, top)
    )
    stub, glide, roll = runway_lengths(
        mission.envelope,
        mission.offsets,
        height_agl_m=mission.flight.height_agl_m,
        cycle_s=mission.formation.cycle_s,
        tube_radius_m=mission.smoothing.tube_radius_m,
        cell_m=g.cell,
        cell_z_m=mission.terrain.cell_z_m,
    )
    length = stub + glide + roll + g.cell
    w = turn_width(
        mission.offsets,
        lane_spacing_m=route_spacing_of(mission),
        tube_radius_m=mission.smoothing.tube_radius_m,
        cell_m=g.cell,
        min_separation_m=mission.formation.min_separation_m,
    )

    def clear(pts, sides) -> bool:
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

    relief = None
    if mission.envelope.fixed_wing:

        def relief(pts):  # how far the ground along the run strays from the site's
            z = terrain.height_at(pts[:, 0], pts[:, 1])
            return float(np.max(np.abs(z - z[len(z) // 2])))

    kw = dict(length_m=length, relief=relief, flat_m=FLAT_RUN_SHARE * mission.flight.height_agl_m)
    centre = zigzag.xy.mean(axis=0)

    def heading(site):
        """The run's heading at ``site`` and the side its U-turns take (None: the target's)."""
        try:
            return runway_heading(site, centre, ok=lambda pts: clear(pts, (1, -1)), **kw), None
        except InfeasibleError as both:
            # a wide formation's lanes beside the run may not fit on both sides (a site by a
            # no-fly zone): one clear side, which every U-turn at this site then takes
            for s in (1, -1):
                try:
                    u = runway_heading(site, centre, ok=lambda pts, s=s: clear(pts, (s,)), **kw)
                except InfeasibleError:
                    continue
                return u, s * np.array([-u[1], u[0]])
            raise both

    u_l, n_l = heading(launch)
    u_d, n_d = (u_l, n_l) if landing is launch else heading(landing)
    return Sites(launch=launch, landing=landing, u_launch=u_l, u_landing=u_d, n_launch=n_l, n_landing=n_d)
