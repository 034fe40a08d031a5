"""Run the stages of a mission in order (no file output).

Each ``*_stage`` function takes the mission, the shared :class:`Inputs` and the previous stage's
typed value, and returns the next one; :func:`run` chains them. The CLI's stage subcommands call the
same functions, so a shell pipeline of subcommands and ``fm2plan run`` compute the same values.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from functools import cached_property
from typing import Callable

import numpy as np

from fm2plan.errors import InfeasibleError, InputError
from fm2plan.runtime.memory import give_back
from fm2plan.mission import Mission
from fm2plan.core.model import Formation, Grid, Mixture, Path2D, Path3D, Zones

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
    """

    terrain: object
    prob: np.ndarray | None = None
    samples: np.ndarray | None = None
    weights: np.ndarray | None = None
    airspace: object | None = None
    # masks derived from the inputs once (no-fly cells, obstacle tops), shared by the stages
    derived: dict = field(default_factory=dict, compare=False, repr=False)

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

    @cached_property
    def prob(self) -> np.ndarray:
        """Probability mass per cell: the raster's if one was given, else the mixture's
        (computed once, after the fit)."""
        if self.inputs.prob is not None:
            return self.inputs.prob
        from fm2plan.coverage.fit import mixture_grid

        return mixture_grid(self.mixture, self.inputs.grid)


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
    # the planning grid covers the probability input plus terrain.margin_m: a flat surface is
    # made that size, a DEM is read only in that window (a large DEM around a small search
    # area costs what the area costs, and its far-away nodata holes do not matter)
    extent = P.probability_extent_lonlat(p)
    sites = [s for s in (mission.launch and mission.launch.at,
                         mission.landing and mission.landing.at) if s]
    if sites:     # the grid holds the crew's sites too (a valley launch beside the area)
        lon = [extent[0], extent[2]] + [s[0] for s in sites]
        lat = [extent[1], extent[3]] + [s[1] for s in sites]
        extent = (min(lon), min(lat), max(lon), max(lat))
    terrain = load_terrain(mission.terrain, extent_lonlat=extent)
    prob = samples = weights = None
    if p.raster is not None:
        prob = P.read_probability_raster(p.raster, terrain.grid)
    elif p.samples is not None:
        samples, weights = P.read_samples(p.samples, p.samples_crs, terrain, return_weights=True)
    airspace = None
    if mission.airspace.no_fly is not None or mission.airspace.obstacles is not None:
        from fm2plan.inputs.airspace import read_airspace

        airspace = read_airspace(mission.airspace, terrain)
    return Inputs(terrain=terrain, prob=prob, samples=samples, weights=weights,
                  airspace=airspace)


def _no_fly(mission: Mission, inputs: Inputs, *, room: bool | str) -> np.ndarray | None:
    """Cells of the no-fly zones, grown by half a cell diagonal (so a point whose nearest cell is
    free is outside them) and, with ``room``, by the room the formation keeps around its lanes:
    the shape's widest offset, the tube radius and a cell (zones and links keep that far); with
    ``room="transit"`` by the shape's widest offset and a cell (transits and the sites' runways:
    the formation shrinks by the walls)."""
    a = inputs.airspace
    if a is None or a.no_fly is None:
        return None
    g = inputs.grid
    margin = 0.5 * math.sqrt(2.0) * g.cell
    widest = max((math.hypot(o[0], o[1]) for o in mission.offsets), default=0.0)
    if room == "transit":
        margin += widest + g.cell
    elif room:
        margin += widest + mission.smoothing.tube_radius_m + g.cell
    key = ("no_fly", round(margin, 6))      # teams with other shapes need other margins
    if key not in inputs.derived:
        inputs.derived[key] = a.no_fly_mask(g, margin_m=margin)
    return inputs.derived[key]


def _obstacle_top(mission: Mission, inputs: Inputs) -> np.ndarray | None:
    a = inputs.airspace
    if a is None or not a.obstacles:
        return None
    key = ("obstacles", mission.formation.min_separation_m)
    if key not in inputs.derived:
        inputs.derived[key] = a.obstacle_tops(inputs.terrain, mission.formation.min_separation_m)
    return inputs.derived[key]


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
            a = math.radians(g.angle_deg)
            dlat = 1000.0 * math.sin(a) / 111_320.0
            dlon = 1000.0 * math.cos(a) / (111_320.0 * max(math.cos(math.radians(lat)), 1e-6))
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
        return fit.fit_samples(inputs.samples, weights=inputs.weights, components=p.components,
                               max_components=p.max_components, seed=mission.seed,
                               n_samples=p.n_samples)
    if inputs.prob is None:
        raise InputError("no probability input", "probability")
    return fit.fit_raster(inputs.prob, inputs.grid, components=p.components,
                          max_components=p.max_components, n_samples=p.n_samples, seed=mission.seed)


def skeleton_stage(mission: Mission, inputs: Inputs, mixture: Mixture) -> Zones:
    """Mixture -> zones above the probability level and their medial axes."""
    from fm2plan.coverage.zones import skeleton

    a = mission.area
    return skeleton(mixture, inputs.grid, mass=a.mass, density=a.density,
                    forbidden=_no_fly(mission, inputs, room=True))


def turnaround_m(mission: Mission, inputs: Inputs) -> float:
    """``coverage.turnaround_m``, or its default for the tube and the vehicle."""
    from fm2plan.coverage.patterns.zigzag import default_turnaround_m

    ta = mission.coverage.turnaround_m
    if ta is None:
        ta = default_turnaround_m(tube_radius_m=mission.smoothing.tube_radius_m,
                                  spacing_m=mission.lane_m, cell_m=inputs.grid.cell,
                                  envelope=mission.envelope)
    return ta


def zigzag_stage(mission: Mission, inputs: Inputs, zones: Zones,
                 others: np.ndarray | None = None) -> Path2D:
    """Zones -> lawnmower path of least length (``others``: cells of other teams' sectors,
    which the links between this sector's pieces go around)."""
    from fm2plan.coverage.patterns.zigzag import zigzag

    start = None
    at = mission.coverage.start or (mission.launch.at if mission.launch else None)
    if at is not None:
        x, y = inputs.terrain.from_lonlat(*at)
        start = (float(x[0]), float(y[0]))
        g = inputs.grid
        if not bool(g.contains(*start)):
            xmin, ymin, xmax, ymax = g.bounds
            off = math.hypot(max(xmin - start[0], 0.0, start[0] - xmax),
                             max(ymin - start[1], 0.0, start[1] - ymax))
            log.warning("coverage.start is %.1f km outside the planning grid; the path still "
                        "starts at the transect end nearest to it", off / 1000.0)
    ta = turnaround_m(mission, inputs)
    forbidden = _no_fly(mission, inputs, room=True)
    if others is not None and others.any():
        forbidden = others if forbidden is None else (forbidden | others)
    return zigzag(zones, spacing_m=mission.lane_m, start_xy=start, turnaround_m=ta,
                  forbidden=forbidden)


def smooth_stage(mission: Mission, inputs: Inputs, path: Path2D) -> Path3D:
    """Zigzag -> smooth, safe 3D leader path over the terrain."""
    from fm2plan.flight.smooth import smooth

    f, s = mission.flight, mission.smoothing
    return smooth(path, inputs.terrain, height_agl_m=f.height_agl_m, min_agl_m=f.min_agl_m,
                  cell_z_m=mission.terrain.cell_z_m, tube_radius_m=s.tube_radius_m,
                  saturation_m=s.saturation_m, ceiling_agl_m=mission.airspace.ceiling_agl_m,
                  forbidden=_no_fly(mission, inputs, room=False),
                  obstacle_top=_obstacle_top(mission, inputs))


def formation_stage(mission: Mission, inputs: Inputs, leader: Path3D,
                    progress: Callable[[float], None] | None = None, *,
                    zigzag: Path2D | None = None) -> Formation:
    """Leader path -> time-synchronised tracks of the whole formation.

    With a launch site the survey is flown as sorties from take-off to landing
    (:mod:`fm2plan.flight.sorties`): the zigzag is cut at lane ends, and each sortie's transit,
    survey and return smoothed and planned as one flight (``zigzag`` is computed from the
    mission when not given).
    """
    from fm2plan.flight.formation import formation

    f, fo = mission.flight, mission.formation
    kw = dict(offsets=mission.offsets, envelope=mission.envelope,
              min_separation_m=fo.min_separation_m, min_agl_m=f.min_agl_m,
              height_agl_m=f.height_agl_m, cycle_s=fo.cycle_s, window_m=fo.window_m,
              cell_z_m=mission.terrain.cell_z_m, saturation_m=mission.smoothing.saturation_m,
              forbidden=_no_fly(mission, inputs, room=False),
              obstacle_top=_obstacle_top(mission, inputs))
    if mission.launch is None:
        form = formation(leader, inputs.terrain, progress=progress, **kw)
    else:
        if zigzag is None:
            zigzag = run(mission, until="zigzag", inputs=inputs).zigzag
        form = _sorties(mission, inputs, zigzag,
                        lambda path, ends: formation(path, inputs.terrain, ends=ends, **kw),
                        progress)
    _check_airspace(form, inputs)
    return form


def sites(mission: Mission, inputs: Inputs, zigzag: Path2D):
    """The launch and landing points on the planning grid, checked, and their runway headings
    (:class:`fm2plan.flight.sorties.Sites`)."""
    from fm2plan.flight.sorties import Sites, runway_heading, runway_lengths, turn_width

    terrain = inputs.terrain
    g = inputs.grid
    forbidden = _no_fly(mission, inputs, room="transit")

    def place(at, field):
        x, y = terrain.from_lonlat(*at)
        p = np.array([float(x[0]), float(y[0])])
        if not bool(g.contains(*p)):
            raise InputError(f"({at[0]:g}, {at[1]:g}) is outside the DEM", field)
        a = inputs.airspace
        if a is not None and a.no_fly is not None and bool(a.in_no_fly(p[:1], p[1:])[0]):
            raise InputError(f"({at[0]:g}, {at[1]:g}) is inside a no-fly zone", field)
        top = _obstacle_top(mission, inputs)
        ground = float(terrain.height_at(p[:1], p[1:])[0])
        if not np.isfinite(ground):
            raise InputError(f"({at[0]:g}, {at[1]:g}) has no terrain height", field)
        if top is not None:
            i, j = g.nearest_ij(p[0], p[1])
            if np.isfinite(top[i, j]) and top[i, j] > ground:
                raise InputError(f"({at[0]:g}, {at[1]:g}) is inside an obstacle (or within "
                                 "min_separation_m of it)", field)
        sea = terrain.sea_level_m
        if sea is not None and ground <= float(sea) + 1e-6:
            log.warning("%s (%g, %g) is on the sea: the UAVs take off from and land on a "
                        "vessel there", field, at[0], at[1])
        return p

    launch = place(mission.launch.at, "launch.at")
    landing = launch if mission.landing.at is None else place(mission.landing.at, "landing.at")
    stub, glide, roll = runway_lengths(
        mission.envelope, mission.offsets, height_agl_m=mission.flight.height_agl_m,
        cycle_s=mission.formation.cycle_s, tube_radius_m=mission.smoothing.tube_radius_m,
        cell_m=g.cell, cell_z_m=mission.terrain.cell_z_m)
    length = stub + glide + roll + g.cell
    w = turn_width(mission.offsets, spacing_m=mission.lane_m,
                   tube_radius_m=mission.smoothing.tube_radius_m, cell_m=g.cell,
                   min_separation_m=mission.formation.min_separation_m)

    def ok(pts):
        # the run and the two lanes a U-turn may take beside it (:func:`turn_width`)
        u = pts[-1] - pts[0]
        n = np.array([-u[1], u[0]]) / max(float(np.hypot(*u)), 1e-9)
        pts = np.vstack([pts, pts + w * n, pts - w * n])
        if not bool(np.all(g.contains(pts[:, 0], pts[:, 1]))):
            return False
        if forbidden is None:
            return True
        i, j = g.nearest_ij(pts[:, 0], pts[:, 1])
        return not bool(forbidden[i, j].any())

    centre = zigzag.xy.mean(axis=0)
    u_l = runway_heading(launch, centre, length_m=length, ok=ok)
    u_d = u_l if landing is launch else runway_heading(landing, centre, length_m=length, ok=ok)
    return Sites(launch=launch, landing=landing, u_launch=u_l, u_landing=u_d)


def _sorties(mission: Mission, inputs: Inputs, zigzag: Path2D, formation_fn, progress):
    from fm2plan.flight.smooth import smooth
    from fm2plan.flight.sorties import plan_sorties
    from fm2plan.coverage.routing import route_links

    f, s = mission.flight, mission.smoothing
    room = _no_fly(mission, inputs, room="transit")

    def route(xy):
        if room is None:
            return xy
        kind = np.full(len(xy), 1, np.int8)
        return route_links(xy, kind, np.zeros(len(xy), np.int32), room, inputs.grid)[0]

    def smooth_fn(path):
        return smooth(path, inputs.terrain, height_agl_m=f.height_agl_m, min_agl_m=f.min_agl_m,
                      cell_z_m=mission.terrain.cell_z_m, tube_radius_m=s.tube_radius_m,
                      saturation_m=s.saturation_m, ceiling_agl_m=mission.airspace.ceiling_agl_m,
                      forbidden=_no_fly(mission, inputs, room=False),
                      obstacle_top=_obstacle_top(mission, inputs))

    budget = None if f.endurance_s is None else f.endurance_s * (1.0 - f.reserve)
    return plan_sorties(zigzag, inputs.terrain, sites=sites(mission, inputs, zigzag),
                        offsets=mission.offsets, envelope=mission.envelope,
                        min_separation_m=mission.formation.min_separation_m,
                        height_agl_m=f.height_agl_m, cycle_s=mission.formation.cycle_s,
                        tube_radius_m=s.tube_radius_m, cell_z_m=mission.terrain.cell_z_m,
                        budget_s=budget, turnaround_s=f.turnaround_s, reserve=f.reserve,
                        smooth_fn=smooth_fn, formation_fn=formation_fn, route_fn=route,
                        obstacle_top=_obstacle_top(mission, inputs), progress=progress)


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
            raise InfeasibleError(f"{tr.uav} would enter a no-fly zone near ({x:.0f}, {y:.0f}) "
                                  f"at t = {tr.t[k[0]]:.0f} s", "airspace.no_fly")


def run(mission: Mission, *, until: str = "formation",
        progress: Callable[[str], None] | None = None, inputs: Inputs | None = None) -> Result:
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
    """
    if until not in STAGES:
        raise ValueError(f"until must be one of {STAGES}")
    t0 = time.perf_counter()
    if inputs is None:
        inputs = load_inputs(mission)
    result = Result(inputs=inputs)
    result.timings_s["inputs"] = time.perf_counter() - t0
    steps = [
        ("fit", lambda: fit_stage(mission, inputs), "mixture"),
        ("skeleton", lambda: skeleton_stage(mission, inputs, result.mixture), "zones"),
        ("zigzag", lambda: zigzag_stage(mission, inputs, result.zones), "zigzag"),
        ("smooth", lambda: smooth_stage(mission, inputs, result.zigzag), "leader"),
        ("formation", lambda: formation_stage(mission, inputs, result.leader,
                                              getattr(progress, "fraction", None),
                                              zigzag=result.zigzag), "formation"),
    ]
    for name, fn, attr in steps:
        if progress is not None:
            progress(name)
        t = time.perf_counter()
        setattr(result, attr, fn())
        give_back()           # the stage's temporaries: out of the resident set
        result.timings_s[name] = time.perf_counter() - t
        log.info("%s: %.2f s", name, result.timings_s[name])
        if name == until:
            break
    return result
