"""Run the stages of a mission in order (no file output).

Each ``*_stage`` function takes the mission, the shared :class:`Inputs` and the previous stage's
typed value, and returns the next one; :func:`run` chains them. The CLI's stage subcommands call the
same functions, so a shell pipeline of subcommands and ``fm2plan run`` compute the same values.
What the flights keep clear of (the no-fly cells at each margin, the obstacles' tops) is one
:class:`~fm2plan.core.clearance.Clearance` built once per mission (:func:`build_clearance`) and
passed to the stages that need it.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from fm2plan.core.clearance import Clearance
from fm2plan.core.geodesy import lonlat_step
from fm2plan.core.model import Formation, Grid, Mixture, Path2D, Path3D, Zones
from fm2plan.coverage.sensors import route_spacing_of
from fm2plan.errors import InfeasibleError, InputError
from fm2plan.mission import Mission
from fm2plan.plan.options import formation_options, smooth_options
from fm2plan.runtime.memory import give_back

log = logging.getLogger(__name__)

STAGES = ("fit", "skeleton", "zigzag", "smooth", "formation")


@dataclass(frozen=True)
class Inputs:
    """What the stages read from the mission's files, once.

    Parameters
    ----------
    terrain : Terrain
        Heights on the planning grid.
    prob : ndarray, shape (nx, ny), float64, or None
        Probability mass per cell from a probability raster (sums to 1), else None.
    samples : ndarray, shape (n, 2), float64, or None
        Metric sample points from a samples file, else None.
    weights : ndarray, shape (n,), float64, or None
        The samples' ``weight`` column, if the file has one.
    airspace : Airspace or None
        No-fly zones and obstacles on the planning frame (:mod:`fm2plan.inputs.airspace`), when the
        mission names them.
    prob_outside : float
        With a raster: the share of its mass beyond the planning grid (``prob`` is renormalised
        to 1 on the grid for the fit and the zones).
    """

    terrain: object
    prob: np.ndarray | None = None
    samples: np.ndarray | None = None
    weights: np.ndarray | None = None
    airspace: object | None = None
    prob_outside: float = 0.0

    @property
    def grid(self) -> Grid:
        return self.terrain.grid


@dataclass
class Result:
    """Every stage's value and the time it took, seconds."""

    inputs: Inputs
    mixture: Mixture | None = None
    zones: Zones | None = None
    zigzag: Path2D | None = None
    leader: Path3D | None = None
    formation: Formation | None = None
    timings_s: dict[str, float] = field(default_factory=dict)
    cuts: list = field(default_factory=list)  # (at (x, y) m, why): places cut out under the ceiling

    @cached_property
    def prob(self) -> np.ndarray:
        """Probability mass per cell: the raster's if one was given, else the mixture's
        (computed once, after the fit)."""
        if self.inputs.prob is not None:
            return self.inputs.prob
        from fm2plan.coverage.fit import mixture_grid

        return mixture_grid(self.mixture, self.inputs.grid)

    @cached_property
    def input_prob(self) -> tuple[np.ndarray, float]:
        """The probability INPUT as given, on the planning grid, and its share beyond the grid.

        What the search is measured on (the whole distribution, not the fit nor the zones): the
        raster's cell masses scaled to the share on the grid, the samples' weights per cell, or
        the Gaussians' masses (the mixture is the input); ``prob.sum() + outside == 1``.
        """
        inp = self.inputs
        if inp.prob is not None:
            return inp.prob * (1.0 - inp.prob_outside), inp.prob_outside
        if inp.samples is not None:
            from fm2plan.inputs.probability import samples_on_grid

            return samples_on_grid(inp.samples, inp.weights, inp.grid)
        p = self.prob
        return p, max(0.0, 1.0 - float(p.sum()))


def check_on_dem(mission: Mission) -> None:
    """Every place the mission names lies on its DEM, from the files' headers (and the airspace
    and samples files) only, before any planning: the launch and landing sites,
    ``coverage.start``, the probability input and the airspace files. Else one line naming the
    field and both extents in lon/lat. ``validate`` and ``run`` both call it; a flat surface
    (no DEM) has nothing to check.

    Raises
    ------
    MissionError
        A site or ``coverage.start`` off the DEM.
    InputError
        The probability input or an airspace file off the DEM (:func:`fm2plan.inputs.
        probability.check_on_dem`, :func:`fm2plan.inputs.airspace.check_on_dem`).
    """
    from fm2plan.errors import MissionError
    from fm2plan.inputs import airspace
    from fm2plan.inputs import probability as P
    from fm2plan.inputs.raster import extent_lonlat, lonlat_extent_text, raster_paths

    if mission.terrain.dem is None:
        return
    boxes = [extent_lonlat(p, "DEM") for p in raster_paths(mission.terrain.dem)]
    whole = tuple(f(b[i] for b in boxes) for i, f in enumerate((min, min, max, max)))
    points = []
    if mission.launch is not None:
        points.append(("launch.at", mission.launch.at))
    if mission.landing is not None and mission.landing.at is not None:
        points.append(("landing.at", mission.landing.at))
    if mission.coverage.start is not None:
        points.append(("coverage.start", mission.coverage.start))

    def inside(lon, lat, box):
        w, s_, e, n = box
        return s_ <= lat <= n and any(w <= x <= e for x in (lon, lon % 360.0, lon % 360.0 - 360.0))

    for key, (lon, lat) in points:
        if not any(inside(lon, lat, b) for b in boxes):
            raise MissionError(
                f"({lon:g}, {lat:g}) (lon, lat) is outside the DEM, which spans {lonlat_extent_text(whole)}",
                key,
            )
    P.check_on_dem(mission.probability, mission.terrain.dem)
    if mission.airspace.no_fly is not None or mission.airspace.obstacles is not None:
        airspace.check_on_dem(mission.airspace, boxes)


def load_inputs(mission: Mission) -> Inputs:
    """Read the DEM (or make the flat surface) and the probability input onto the planning grid."""
    from fm2plan.inputs import probability as P
    from fm2plan.inputs.dem import load_terrain
    from fm2plan.inputs.raster import check_crs

    p = mission.probability
    if p.samples is not None:
        check_crs(p.samples_crs, "probability.crs")
    if p.gaussians is not None:
        check_crs(p.gaussians_crs, "probability.gaussians.crs")
    check_on_dem(mission)  # the lines `validate` gives, before any reading
    # the planning grid covers the probability input plus terrain.margin_m: a flat surface is
    # made that size, a DEM is read only in that window (a large DEM around a small search
    # area costs what the area costs, and its far-away nodata holes do not matter)
    extent = P.probability_extent_lonlat(p)
    sites = [s for s in (mission.launch and mission.launch.at, mission.landing and mission.landing.at) if s]
    if sites:  # the grid holds the crew's sites too (a valley launch beside the area)
        lon = [extent[0], extent[2]] + [s[0] for s in sites]
        lat = [extent[1], extent[3]] + [s[1] for s in sites]
        extent = (min(lon), min(lat), max(lon), max(lat))
    terrain = load_terrain(mission.terrain, extent_lonlat=extent, keep_seabed=mission.maritime)
    if mission.maritime:
        from fm2plan.flight.maritime import check_water

        check_water(terrain, mission)
    prob = samples = weights = None
    outside = 0.0
    if p.raster is not None:
        prob, outside = P.read_probability_raster(p.raster, terrain.grid, return_outside=True)
    elif p.samples is not None:
        samples, weights = P.read_samples(p.samples, p.samples_crs, terrain, return_weights=True)
    airspace = None
    if mission.airspace.no_fly is not None or mission.airspace.obstacles is not None:
        from fm2plan.inputs.airspace import read_airspace

        airspace = read_airspace(mission.airspace, terrain)
    return Inputs(
        terrain=terrain, prob=prob, samples=samples, weights=weights, airspace=airspace, prob_outside=outside
    )


def clearance_key(mission: Mission) -> tuple:
    """The fields of ``mission`` that :func:`build_clearance` reads (with the inputs): two
    missions with the same key on the same inputs have the same clearance."""
    return (
        tuple(tuple(float(v) for v in o) for o in mission.offsets),
        mission.smoothing.tube_radius_m,
        mission.formation.min_separation_m,
        mission.flight.min_agl_m,
        mission.airspace.ceiling_agl_m,
    )


def wall_margins_m(mission: Mission, cell_m: float) -> tuple[float, float, float]:
    """How far the walls of the band (cliffs higher than it, :mod:`fm2plan.flight.band`) are
    grown, metres: ``(zones, flight, transit)``.

    The no-fly zones' ``flight`` margin (:func:`fm2plan.core.clearance.no_fly_margins_m`) for
    the smoothing, the formation, the transits and the runways; for the zones and the links
    between them the tube's radius and a cell besides (room for the leader's tube and its
    turns; a fixed-wing's turn radius too), not the formation's widest offset. A
    follower that would cross a wall shrinks the shape by it (the formation stage keeps it out
    of the ``flight`` cells), so the zones between cliffs are not eaten by the shape's room (a
    canyon's floor is often narrower than twice that).
    """
    from fm2plan.core.clearance import no_fly_margins_m

    _, flight, _ = no_fly_margins_m(cell_m, mission.offsets, mission.smoothing.tube_radius_m)
    room = mission.smoothing.tube_radius_m + cell_m
    env = mission.envelope
    if env.fixed_wing:  # its track swings out of the tube in turns by up to its turn radius
        room += env.min_turn_radius_m(env.cruise_speed_mps)
    # the transits and the sites' runways: the flight margin and a cell, room for the tube of
    # a leg routed along a wall (the legs open the room around their ends, which the lanes'
    # turnarounds may bring nearer: :func:`fm2plan.flight.transit.route_transit`)
    return (flight + room, flight, flight + cell_m)


def build_clearance(mission: Mission, inputs: Inputs, *, cut: np.ndarray | None = None) -> Clearance:
    """What ``mission``'s flights keep clear of (:class:`fm2plan.core.clearance.Clearance`),
    computed once from its inputs: the no-fly cells at each margin the stages use
    (:func:`fm2plan.core.clearance.no_fly_margins_m`; a team's shape sets its margins) and the
    obstacles' tops with ``min_separation_m`` to spare. ``cut``: cells made walls of the band
    besides its cliffs (places a stage could not fly under the ceiling: :func:`run`)."""
    from fm2plan.core.clearance import no_fly_margins_m
    from fm2plan.flight.band import band_of, grow

    a = inputs.airspace
    g = inputs.grid
    t = inputs.terrain
    no_fly = top = None
    margins = no_fly_margins_m(g.cell, mission.offsets, mission.smoothing.tube_radius_m)
    if a is not None and a.no_fly is not None:
        no_fly = tuple(a.no_fly_mask(g, margin_m=m) for m in margins)
    if a is not None and a.obstacles:
        top = a.obstacle_tops(t, mission.formation.min_separation_m)
    if mission.maritime:  # land and shallow water: kept clear of as no-fly zones are
        from fm2plan.flight.maritime import blocked_cells

        need = max((f.min_depth_m + f.seabed_clearance_m for f in mission.follower_vehicles), default=0.0)
        sea = blocked_cells(
            t,
            sea_level_m=t.sea_level_m,
            coast_clearance_m=mission.surface.coast_clearance_m,
            depth_needed_m=need,
        )
        if sea.any():
            grown = tuple(grow(sea, m, g.cell) for m in margins)
            no_fly = grown if no_fly is None else tuple(n | w for n, w in zip(no_fly, grown))
            log.info("surface: %d cell(s) of land or shallow water kept clear of", int(sea.sum()))
        if mission.follower_vehicles and t.seabed is not None:
            from fm2plan.flight.maritime import seabed_floor

            floor = seabed_floor(t, mission)
            top = floor if top is None else np.maximum(top, floor)
    wall_margins = wall_margins_m(mission, g.cell)
    band = band_of(
        t,
        min_agl_m=mission.flight.min_agl_m,
        ceiling_agl_m=mission.airspace.ceiling_agl_m,
        cell_z_m=mission.terrain.cell_z_m,
        obstacle_top=top,
        margin_m=wall_margins[0],
        cut=cut,
    )
    if band is not None and band.wall.any():
        # cliffs higher than the band: kept clear of as no-fly zones are
        walls = tuple(grow(band.wall, m, g.cell) for m in wall_margins)
        no_fly = walls if no_fly is None else tuple(n | w for n, w in zip(no_fly, walls))
        log.info(
            "band: %d cell(s) of cliff higher than the band between flight.min_agl_m and the "
            "ceiling; %d piece(s) between them",
            int(band.wall.sum()),
            band.n_pieces,
        )
    ceiling = mission.airspace.ceiling_agl_m
    if mission.maritime and mission.follower_vehicles:
        # no submarine above the ship (planned level at the lift): the sea surface, lifted
        ceiling = mission.planning_height_m + 0.5 * mission.terrain.cell_z_m
    return Clearance.over(
        t,
        min_agl_m=mission.flight.min_agl_m,
        ceiling_agl_m=ceiling,
        no_fly=no_fly,
        obstacle_top=top,
        band=band,
    )


def _gaussian_params(mission: Mission, inputs: Inputs):
    """Means in the planning frame; major-axis angles corrected for grid convergence."""
    terrain = inputs.terrain
    p = mission.probability
    comps = p.gaussians
    mx, my = [], []
    angles = []
    for g in comps:
        if p.gaussians_crs.upper() in ("EPSG:4326", "OGC:CRS84"):
            lon, lat = g.mean
            x, y = terrain.from_lonlat(lon, lat)
            # direction of the major axis in the grid: project a 1 km step taken along the true bearing
            dlon, dlat = lonlat_step(lat, g.angle_deg, 1000.0)
            x2, y2 = terrain.from_lonlat(lon + dlon, lat + dlat)
            angles.append(math.degrees(math.atan2(float(y2[0] - y[0]), float(x2[0] - x[0]))))
        else:
            from rasterio.warp import transform

            xs, ys = transform(p.gaussians_crs, terrain.grid.crs, [g.mean[0]], [g.mean[1]])
            x, y = np.array(xs), np.array(ys)
            angles.append(g.angle_deg)
        mx.append(float(x[0]))
        my.append(float(y[0]))
    means = np.column_stack([mx, my])
    sigma = np.array([g.sigma_m for g in comps], float)
    weights = np.array([g.weight for g in comps], float)
    return means, sigma, np.array(angles), weights


def fit_stage(mission: Mission, inputs: Inputs) -> Mixture:
    """Probability input -> Gaussian mixture in the planning frame."""
    from fm2plan.coverage import fit

    p = mission.probability
    if p.gaussians is not None:
        means, sigma, angles, weights = _gaussian_params(mission, inputs)
        return fit.from_gaussians(means, sigma, angles, weights)
    if inputs.samples is not None:
        return fit.fit_samples(
            inputs.samples,
            weights=inputs.weights,
            components=p.components,
            max_components=p.max_components,
            seed=mission.seed,
            n_samples=p.n_samples,
        )
    if inputs.prob is None:
        raise InputError("no probability input", "probability")
    return fit.fit_raster(
        inputs.prob,
        inputs.grid,
        components=p.components,
        max_components=p.max_components,
        n_samples=p.n_samples,
        seed=mission.seed,
    )


def skeleton_stage(
    mission: Mission, inputs: Inputs, mixture: Mixture, *, clearance: Clearance | None = None
) -> Zones:
    """Mixture -> zones above the probability level and their medial axes (``clearance``: the
    mission's, :func:`build_clearance`, built here when not given); under ``coverage.pattern:
    pos`` only over the cells where a probability raster holds some (``support`` of
    :func:`fm2plan.coverage.zones.skeleton`)."""
    from fm2plan.coverage.zones import skeleton
    from fm2plan.plan.cliffs import cut_off, warn_beyond_cliffs

    if clearance is None:
        clearance = build_clearance(mission, inputs)
    a = mission.area
    # pos sweeps the ground a raster gives probability to (it weighs its lanes by it): the cells
    # that hold nothing (a posterior's searched ground, which the mixture fitted to it spreads
    # over) hold no zone; paper keeps the mixture's level set (its outputs of before the key)
    support = None
    if inputs.prob is not None and mission.coverage.pattern == "pos":
        support = np.asarray(inputs.prob) > 0
    band = clearance.band
    cut = weight = main = start = None
    if band is not None and band.wall.any():
        from fm2plan.coverage.fit import mixture_grid
        from fm2plan.flight.band import reached

        weight = mixture_grid(mixture, inputs.grid)
        start = _start_cell(mission, inputs)
        main = reached(band, weight, start)
        cut = band.pieces != main  # the walls, the room kept from them, the pieces not searched

    def zones_of(unreachable):
        return skeleton(
            mixture,
            inputs.grid,
            mass=a.mass,
            density=a.density,
            forbidden=clearance.no_fly_zones,
            unreachable=unreachable,
            support=support,
        )

    try:
        zones = zones_of(cut)
    except InputError as e:
        if cut is None or e.where not in ("airspace.ceiling_agl_m", "area"):
            raise
        # nothing the cliffs leave to search (no zone, or only specks, on the searched piece):
        # say where the zones are and the ceiling that would join them, when the zones without
        # the cliffs' cut are searchable at all
        try:
            whole = zones_of(None)
        except InputError:
            raise e from None
        from fm2plan.flight.band import band_of

        def band_at(ceiling: float):
            # the mission's band under another ceiling (without the places a stage cut out
            # under this one: a higher ceiling may fly them)
            return band_of(
                inputs.terrain,
                min_agl_m=mission.flight.min_agl_m,
                ceiling_agl_m=ceiling,
                cell_z_m=mission.terrain.cell_z_m,
                obstacle_top=clearance.obstacle_top,
                margin_m=band.margin_m,
            )

        raise cut_off(
            mission, inputs, band, weight, whole, main, clearance.no_fly_zones, start, band_at
        ) from None
    if cut is not None and zones.unreachable_poa > 0:
        warn_beyond_cliffs(mission, inputs, band, weight, zones, main)
    return zones


def _start_cell(mission: Mission, inputs: Inputs) -> tuple[int, int] | None:
    """The launch site's planning cell (the coverage start's without one), or None."""
    at = mission.launch.at if mission.launch else mission.coverage.start
    if at is None:
        return None
    x, y = inputs.terrain.from_lonlat(*at)
    if not bool(inputs.grid.contains(float(x[0]), float(y[0]))):
        return None
    i, j = inputs.grid.nearest_ij(float(x[0]), float(y[0]))
    return int(i), int(j)


def turnaround_m(mission: Mission, inputs: Inputs) -> float:
    """``coverage.turnaround_m``, or its default for the tube and the vehicle (at the spacing of
    the formation's path lanes, :func:`fm2plan.mission.sensing.route_spacing_of`)."""
    from fm2plan.coverage.patterns.zigzag import default_turnaround_m

    ta = mission.coverage.turnaround_m
    if ta is None:
        ta = default_turnaround_m(
            tube_radius_m=mission.smoothing.tube_radius_m,
            lane_spacing_m=route_spacing_of(mission),
            cell_m=inputs.grid.cell,
            envelope=mission.envelope,
        )
    return ta


def zigzag_stage(
    mission: Mission,
    inputs: Inputs,
    zones: Zones,
    others: np.ndarray | None = None,
    *,
    clearance: Clearance | None = None,
    prob: np.ndarray | None = None,
) -> Path2D:
    """Zones -> the route of the mission's ``coverage.pattern`` (``paper``: the paper's zigzag of
    least length; ``pos``: the formation's full width, in the order of probability found per
    second; ``others``: cells of other teams' sectors, which the links between this sector's
    pieces go around). ``prob``: the probability per planning cell (:attr:`Result.prob`), which
    ``pos`` orders by; computed from the mission when not given."""
    from fm2plan.coverage.patterns import pattern_for

    start = None
    at = mission.coverage.start or (mission.launch.at if mission.launch else None)
    if at is not None:
        x, y = inputs.terrain.from_lonlat(*at)
        start = (float(x[0]), float(y[0]))
        g = inputs.grid
        if not bool(g.contains(*start)):
            xmin, ymin, xmax, ymax = g.bounds
            off = math.hypot(
                max(xmin - start[0], 0.0, start[0] - xmax), max(ymin - start[1], 0.0, start[1] - ymax)
            )
            log.warning(
                "coverage.start is %.1f km outside the planning grid; the path still "
                "starts at the transect end nearest to it",
                off / 1000.0,
            )
    ta = turnaround_m(mission, inputs)
    if clearance is None:
        clearance = build_clearance(mission, inputs)
    forbidden = clearance.no_fly_zones
    if others is not None and others.any():
        forbidden = others if forbidden is None else (forbidden | others)
    pattern = mission.coverage.pattern
    if pattern != "pos":
        return pattern_for(pattern).route(
            zones,
            lane_spacing_m=route_spacing_of(mission),
            start_xy=start,
            turnaround_m=ta,
            forbidden=forbidden,
        )
    from fm2plan.flight.sorties import RESUME_PIECE_S, split_lanes
    from fm2plan.flight.time_model import TimeModel

    if prob is None:
        prob = zone_weight(mission, inputs)
    route = pattern_for(pattern)
    if mission.envelope.fixed_wing:
        # a fixed-wing turns back onto the link from a zone's last lane to the lanes before its
        # first one at its full turn radius, which the time model (stops at vertices) does not
        # see: on a mountain mission it made the time to POS 0.5 7 % later; the four ways only.
        # And its zones flown whole (no density levels): its turns are Dubins joins of its turn
        # radius between lanes that end beyond the zone by at least that radius, a bulb where
        # two lanes are closer than its diameter; the pieces' cut lanes end inside the zone and
        # their links and strips' passes turn onto lanes of the same line or at a cut within a
        # turn radius of the band's cliffs, which it cannot fly there (on a canyon under a 150 m
        # ceiling from a site 6 km away, a bulb turn over a cliff cut the site's piece off and
        # the mission was refused). Its shape keeps one lane, so the pos order of the zones and
        # of their ways is what pos changes for it.
        route = replace(route, start_lanes=0, levels=())
        # and where it cannot follow the ground across a zone's transects (a canyon's walls
        # steeper than its slopes), that zone's lanes along the contours
        from fm2plan.coverage.patterns.contours import contour_angles

        env = mission.envelope
        angles = contour_angles(
            zones,
            inputs.terrain,
            spacing=route_spacing_of(mission),
            height_agl_m=mission.flight.height_agl_m,
            up=env.max_climb_mps / env.cruise_speed_mps,
            down=env.max_descent_mps / env.cruise_speed_mps,
            forbidden=forbidden,
        )
        if angles:
            route = replace(route, lane_angles=tuple(sorted(angles.items())))
    if mission.coverage.budget_s is not None:
        from fm2plan.coverage.budget import mission_allocation

        al = mission_allocation(mission, zones, prob, inputs.grid.cell)
        log.info(
            "coverage.budget_s %.0f s: Stone's allocation (lambda %.3g), zones %s at spacings %s m",
            al.budget_s,
            al.lam,
            sorted(al.spacing()),
            ", ".join(f"{s:.0f}" for _, s in sorted(al.spacing().items())),
        )
        route = replace(route, zone_spacing=tuple(sorted(al.spacing().items())))
    timer = TimeModel(inputs.terrain, mission.envelope, mission.flight.height_agl_m)
    path = route.route(
        zones,
        lane_spacing_m=route_spacing_of(mission),
        start_xy=start,
        turnaround_m=ta,
        forbidden=forbidden,
        prob=prob,
        path_timer=timer,
    )
    if mission.launch is not None and mission.flight.endurance_s is not None and not mission.maritime:
        # the sorties may end within a long lane, and the next one resume there
        path = split_lanes(path, timer.vertex_times(path.xy), RESUME_PIECE_S)
    return path


def zone_weight(mission: Mission, inputs: Inputs) -> np.ndarray:
    """The probability per planning cell the zones were drawn from (:attr:`Result.prob`): the
    raster's, else the mixture's (fitted again: the fit is seeded, so it is the run's)."""
    if inputs.prob is not None:
        return inputs.prob
    from fm2plan.coverage.fit import mixture_grid

    return mixture_grid(fit_stage(mission, inputs), inputs.grid)


def smooth_stage(
    mission: Mission, inputs: Inputs, path: Path2D, *, clearance: Clearance | None = None
) -> Path3D:
    """Zigzag -> smooth, safe 3D leader path over the terrain."""
    from fm2plan.flight.smooth import smooth

    if clearance is None:
        clearance = build_clearance(mission, inputs)
    leader = None
    pos = mission.coverage.pattern == "pos"
    if pos and mission.launch is None and not mission.maritime and not mission.envelope.fixed_wing:
        from fm2plan.plan.links import linked_leader

        # its long links between zones flown as transits (fm2plan.plan.links)
        leader = linked_leader(mission, inputs, path, clearance)
    if leader is None:
        leader = smooth(path, inputs.terrain, **smooth_options(mission, clearance))
    if mission.maritime:  # a ship: level on the water (the plan's lift above it, flight.maritime)
        from fm2plan.flight.maritime import level_leader, turn_limited

        r = mission.flight.turn_radius_m
        if r:  # its turns no tighter than its radius, where that keeps clear of land and shallows
            g = inputs.grid
            xy = turn_limited(leader.xyz[:, :2], r, 0.25 * g.cell)
            mask = clearance.no_fly_flight
            i, j = g.nearest_ij(xy[:, 0], xy[:, 1])
            inside = bool(g.contains(xy[:, 0], xy[:, 1]).all())
            if inside and (mask is None or not mask[np.asarray(i, int), np.asarray(j, int)].any()):
                z = np.full((len(xy), 1), float(leader.xyz[0, 2]))
                leader = replace(leader, xyz=np.hstack([xy, z]), agl=np.zeros(len(xy)))
            else:
                log.warning(
                    "smooth: the ship's turns widened to flight.turn_radius_m (%g m) would reach land, "
                    "shallow water or the grid's edge: it turns as the smoothing made it",
                    r,
                )
        leader = level_leader(leader, inputs.terrain, mission.planning_height_m)
    return leader


def formation_stage(
    mission: Mission,
    inputs: Inputs,
    leader: Path3D,
    progress: Callable[[float], None] | None = None,
    *,
    zigzag: Path2D | None = None,
    clearance: Clearance | None = None,
    prob: np.ndarray | None = None,
) -> Formation:
    """Leader path -> time-synchronised tracks of the whole formation.

    With a launch site the survey is flown as sorties from take-off to landing
    (:func:`fm2plan.plan.sorties.plan_sorties`): the zigzag is cut at lane ends, and each
    sortie's transit, survey and return smoothed and planned as one flight (``zigzag`` is
    computed from the mission when not given).
    """
    from fm2plan.flight.formation import formation
    from fm2plan.plan.sorties import plan_sorties

    if clearance is None:
        clearance = build_clearance(mission, inputs)
    if mission.launch is None or mission.maritime:
        fast = leader.fast
        form = formation(
            leader,
            inputs.terrain,
            progress=progress,
            full_speed=fast,
            compact_transit=fast is not None,
            **formation_options(mission, clearance),
        )
    else:
        if zigzag is None:
            zigzag = run(mission, until="zigzag", inputs=inputs).zigzag
        if prob is None and mission.coverage.pattern == "pos":
            prob = zone_weight(mission, inputs)  # the sorties' order (the stage run alone)
        form = plan_sorties(mission, inputs, zigzag, clearance, progress, prob=prob)
    _check_airspace(form, inputs)
    if mission.maritime:
        from fm2plan.flight.maritime import submerge

        form = submerge(form, inputs.terrain, mission)
    return form


def _check_airspace(form: Formation, inputs: Inputs) -> None:
    """Never a plan that enters a no-fly zone: every UAV's samples and the segments between them
    (every half cell) checked against the polygons themselves."""
    a = inputs.airspace
    if a is None or a.no_fly is None:
        return
    step = 0.5 * inputs.grid.cell
    for tr in form.tracks:
        p = tr.xyz[:, :2]
        d = np.hypot(*np.diff(p, axis=0).T)
        n = int(min(64, max(2, math.ceil(float(d.max(initial=0.0)) / step) + 1)))
        f = np.linspace(0.0, 1.0, n)
        q = p[:-1, None, :] + f[None, :, None] * (p[1:, None, :] - p[:-1, None, :])
        bad = a.in_no_fly(q[..., 0], q[..., 1])
        if bad.any():
            k = np.argwhere(bad)[0]
            x, y = q[k[0], k[1]]
            raise InfeasibleError(
                f"{tr.uav} would enter a no-fly zone near ({x:.0f}, {y:.0f}) at t = {tr.t[k[0]]:.0f} s",
                "airspace.no_fly",
            )


def run(
    mission: Mission,
    *,
    until: str = "formation",
    progress: Callable[[str], None] | None = None,
    inputs: Inputs | None = None,
    clearance: Clearance | None = None,
) -> Result:
    """Run the stages in order up to and including ``until``.

    Parameters
    ----------
    mission : Mission
    until : {"fit", "skeleton", "zigzag", "smooth", "formation"}
    progress : callable, optional
        Called with each stage's name as it starts; if it has a ``fraction`` method, the
        formation stage (the long one) reports its progress there too (0..1).
    inputs : Inputs, optional
        Already loaded inputs of this mission (:func:`load_inputs`).
    clearance : Clearance, optional
        Its clearance (:func:`build_clearance`), built by the first stage that needs it when not
        given.
    """
    if until not in STAGES:
        raise ValueError(f"until must be one of {STAGES}")
    from fm2plan.coverage.sensors import spacing_warning

    warn = spacing_warning(mission)
    if warn:
        log.warning("%s", warn)
    t0 = time.perf_counter()
    if inputs is None:
        inputs = load_inputs(mission)
    result = Result(inputs=inputs)
    result.timings_s["inputs"] = time.perf_counter() - t0
    built: list[Clearance] = [] if clearance is None else [clearance]

    def clr() -> Clearance:  # built once, by the first stage that needs it
        if not built:
            built.append(build_clearance(mission, inputs))
        return built[0]

    steps = [
        ("fit", lambda: fit_stage(mission, inputs), "mixture"),
        ("skeleton", lambda: skeleton_stage(mission, inputs, result.mixture, clearance=clr()), "zones"),
        (
            "zigzag",
            lambda: zigzag_stage(
                mission,
                inputs,
                result.zones,
                clearance=clr(),
                prob=result.prob if mission.coverage.pattern == "pos" else None,
            ),
            "zigzag",
        ),
        ("smooth", lambda: smooth_stage(mission, inputs, result.zigzag, clearance=clr()), "leader"),
        (
            "formation",
            lambda: formation_stage(
                mission,
                inputs,
                result.leader,
                getattr(progress, "fraction", None),
                zigzag=result.zigzag,
                clearance=clr(),
                prob=result.prob if mission.coverage.pattern == "pos" else None,
            ),
            "formation",
        ),
    ]
    cut = None
    k = 0
    while k < len(steps):
        name, fn, attr = steps[k]
        if progress is not None:
            progress(name)
        t = time.perf_counter()
        try:
            setattr(result, attr, fn())
        except InfeasibleError as e:
            # a place no profile can fly under the ceiling: cut it out like a cliff and plan
            # the zones again, up to CUT_TRIES places, when the mission's clearance is its own
            if e.at is None or e.where != "airspace.ceiling_agl_m" or clearance is not None:
                raise
            if k < 1 or mission.airspace.ceiling_agl_m is None or len(result.cuts) >= CUT_TRIES:
                raise
            cut = _cut_at(mission, inputs, cut, e.at)
            result.cuts.append((e.at, e.message))
            log.warning(
                "%s: %s; that place is cut out of the zones (not searchable) and the zones are planned again",
                name,
                e.message,
            )
            built[:] = [build_clearance(mission, inputs, cut=cut)]
            k = 1  # from the skeleton
            continue
        give_back()  # the stage's temporaries: out of the resident set
        result.timings_s[name] = result.timings_s.get(name, 0.0) + time.perf_counter() - t
        log.info("%s: %.2f s", name, result.timings_s[name])
        if name == until:
            break
        k += 1
    return result


CUT_TRIES = 6  # places cut out of the zones before a refusal under the ceiling stands


def _cut_at(mission: Mission, inputs: Inputs, cut: np.ndarray | None, at: tuple[float, float]) -> np.ndarray:
    """``cut`` (cells made walls of the band) with the disc around ``at`` a refusal named:
    the leader's room from a wall (:func:`wall_margins_m`) and the formation's widest offset."""
    from fm2plan.core.clearance import widest_offset_m

    g = inputs.grid
    if cut is None:
        cut = np.zeros(g.shape, bool)
    X, Y = g.mesh()
    r = wall_margins_m(mission, g.cell)[0] + widest_offset_m(mission.offsets)
    return cut | (np.hypot(X - at[0], Y - at[1]) <= r)
