"""The output set of ``fm2plan run``: names, pre-flight checks and an all-or-nothing write.

Every file is first rendered into a staging folder inside the output folder; only when all of them
exist are they renamed into place (``os.replace``, atomic per file), so an error in any stage or
writer leaves no half-written output and nothing of the user's is touched without ``overwrite``.

The files are written one at a time, each dropped once written (the trajectories' text goes to
disk as it is made). The figures are drawn in another process (:mod:`fm2plan.io.figures`) while
this one writes the rest; the viewer page is made from the values the other files are written
from (the numbers a reader parses back from them), not by reading the folder back; each track is
converted to lon/lat once for the CSV, GPX and GeoJSON writers.

Which files a format writes, and with which writer, is the table of :mod:`fm2plan.io.formats`;
this module calls the writers of each scope at their place and commits the staging folder
(:func:`fm2plan.io.staging.commit`).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from fm2plan.core.model import TRANSECT
from fm2plan.coverage.sensors import lane_spacing_of, route_spacing_of
from fm2plan.errors import OutputError
from fm2plan.io import formats
from fm2plan.io.formats import PLOTS, Job, sortie_plan_names
from fm2plan.io.staging import commit, remove, staged_folder, writing
from fm2plan.mission import Mission
from fm2plan.runtime.memory import give_back

__all__ = [
    "MAX_WAYPOINTS",
    "PLOTS",
    "LonLatOnce",
    "check_outputs",
    "planned_files",
    "sortie_plan_names",
    "stale_sortie_plans",
    "uav_names",
    "write_outputs",
]

log = logging.getLogger(__name__)

# a warning when more than this share of the probability lies beyond the planning grid
OUTSIDE_WARN = 0.05
MAX_WAYPOINTS = 500


def uav_names(mission: Mission) -> list[str]:
    """``leader``, ``follower-1``, ... as the formation stage names the tracks."""
    return ["leader"] + [f"follower-{i + 1}" for i in range(len(mission.offsets))]


def planned_files(mission: Mission, n_sorties: int = 1) -> list[str]:
    """File names ``run`` writes for this mission's formats (report.json always); flight plans
    per sortie when there are several (:func:`fm2plan.io.formats.planned_files`)."""
    return formats.planned_files(mission.output.formats, uav_names(mission), n_sorties)


def stale_sortie_plans(mission: Mission, out_dir: Path, names: list[str]) -> list[Path]:
    """Per-sortie flight plans in ``out_dir`` from an earlier run that this one does not write
    (``<uav>-sortie<k>.plan`` / ``.waypoints``: the ``flight_plan`` formats' files): refused
    without ``--overwrite`` before planning, removed with it (a crew must never load a sortie of
    an older plan)."""
    keep = set(names)
    out = []
    plans = [t for f in formats.REGISTRY if f.scope == "flight_plan" for t in f.files]
    for uav in uav_names(mission):
        for t in plans:
            out += [
                p
                for p in sorted(Path(out_dir).glob(t.format(stem=f"{uav}-sortie*")))
                if p.name not in keep and p.is_file()
            ]
    return out


def check_outputs(out_dir: Path, names: list[str], *, overwrite: bool) -> None:
    """Fail before any work if an output exists (without ``overwrite``) or the folder is unusable.

    The folder is created here (empty) so that an unwritable place is reported before planning.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError("output folder is a file", str(out_dir))
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot create output folder: {e.strerror}", str(out_dir)) from None
    if not os.access(out_dir, os.W_OK):
        raise OutputError("output folder is not writable", str(out_dir))
    taken = [n for n in names if (out_dir / n).is_dir()]
    if taken:
        raise OutputError(f"a folder is in the way of output {taken[0]}", str(out_dir))
    if not overwrite:
        taken = [n for n in names if (out_dir / n).exists()]
        if taken:
            more = f" and {len(taken) - 1} more" if len(taken) > 1 else ""
            raise OutputError(f"output exists: {taken[0]}{more}; use --overwrite to replace", str(out_dir))


def write_outputs(
    mission: Mission, result, out_dir: Path, *, overwrite: bool, figures=None, undo=None
) -> list[Path]:
    """Render every output of ``result`` and move them into ``out_dir`` together.

    Parameters
    ----------
    mission : Mission
    result : pipeline.Result
    out_dir : Path
    overwrite : bool
    figures : fm2plan.io.figures.FigureWorker, optional
        A warm drawing process (:func:`fm2plan.io.figures.start`, started before planning)
        that draws the PNGs while this process writes the rest; without it they are drawn in
        a process forked now (or here, without fork). A plan too big to draw beside
        (:data:`fm2plan.io.figures.BESIDE_MAX_BYTES`) is drawn here after the other files, the
        worker closed first. The caller closes it (it is closed here too when writing fails:
        nothing may draw into the staging folder once it is removed).
    undo : fm2plan.io.staging.Undo, optional
        The operation this folder is one part of (a several-team run,
        :func:`fm2plan.io.staging.transaction`): what it replaces is kept until the end.

    Returns
    -------
    list of Path
        The files written.
    """
    out_dir = Path(out_dir)
    names = planned_files(mission, len(result.formation.sorties))
    check_outputs(out_dir, names, overwrite=overwrite)
    drawing: list = [figures] if figures is not None else []
    with writing(out_dir), staged_folder(out_dir) as stage:
        try:
            _render(mission, result, stage, figures, drawing)
            for d in drawing:
                d.wait()
            written = commit(stage, out_dir, names, undo=undo)
            for old in stale_sortie_plans(mission, out_dir, names):  # only with --overwrite
                remove(old, undo=undo)
            return written
        except BaseException:
            for d in drawing:  # no drawing may go on into the stage once it is removed
                d.close()
            raise
        finally:
            for d in drawing:
                if d is not figures:
                    d.close()


def _flight_plans(job: Job, writers: list) -> dict[str, int]:
    """Write the flight plans of every UAV (and sortie) with the ``flight_plan`` formats'
    ``writers`` (:mod:`fm2plan.io.formats`), from one thinning of the waypoints they share;
    returns the waypoint counts.

    With sorties each plan flies the sortie's airborne part (transit, survey, return), thinned:
    ``NAV_TAKEOFF`` to the top of the UAV's climb (its first transit sample), the waypoints, then
    ``NAV_LAND`` at its ground spot, or ``NAV_RETURN_TO_LAUNCH`` with ``landing.return: rtl``;
    home is the ground spot it takes off from.
    """
    from fm2plan.core.model import LOW_PHASES
    from fm2plan.io import flightplans

    mission, form, terrain = job.mission, job.result.formation, job.terrain
    rtl = mission.landing is not None and mission.landing.mode == "rtl"
    n = max(1, len(form.sorties))
    counts = {}
    for tr in form.tracks:
        stems = sortie_plan_names(tr.uav, n)
        for k, stem in enumerate(stems, start=1):
            if tr.sortie is None:
                rows = np.arange(len(tr.t))
                extra = {}
                budget = MAX_WAYPOINTS
            else:
                mine = np.flatnonzero(tr.sortie == k)
                rows = mine[~np.isin(tr.phase[mine], LOW_PHASES)]
                home = tr.xyz[mine[0]]
                extra = dict(
                    home=tuple(home),
                    takeoff=tuple(tr.xyz[rows[0]]),
                    landing=tuple(tr.xyz[mine[-1]]),
                    rtl=rtl,
                    sortie=k if n > 1 else None,
                )
                budget = MAX_WAYPOINTS - 2
            thin = dict(
                tolerance_m=0.5 * mission.smoothing.tube_radius_m,
                max_tolerance_m=mission.smoothing.tube_radius_m,
                terrain=terrain,
                min_agl_m=mission.flight.min_agl_m,
                ceiling_agl_m=mission.airspace.ceiling_agl_m,
            )
            if flightplans.timed_plans(mission, tr):  # up to one speed item per waypoint
                budget = (budget + 1) // 2
            if tr.vehicle is not None:  # a ship or a submarine: no height over the surface to keep
                thin = dict(tolerance_m=0.5 * mission.smoothing.tube_radius_m)
                if tr.depth_m is not None:  # the legs stay within a quarter of its seabed clearance
                    c = mission.follower_vehicles[int(tr.uav.split("-")[-1]) - 1].seabed_clearance_m
                    thin = dict(tolerance_m=min(thin["tolerance_m"], 0.25 * c), max_tolerance_m=0.5 * c)
            th = flightplans.thin_waypoints(tr.xyz[rows], max_points=budget, **thin)
            idx = rows[np.asarray(th.indices, int)]
            counts[stem] = int(len(idx))
            for write in writers:
                write(job, tr, stem, idx, extra)
    return counts


class LonLatOnce:
    """The run's terrain, converting the same points to lon/lat once: the CSV, GPX and GeoJSON
    writers convert each track in turn, as views of its ``xyz`` columns. A conversion is kept
    for views of an array (found again by the array, its offset, shape and strides; the array
    is held, so its memory is not reused); other points are converted each time. Everything
    else is the terrain's."""

    def __init__(self, terrain):
        self._terrain = terrain
        self._done: dict = {}

    def __getattr__(self, name):
        return getattr(self._terrain, name)

    @staticmethod
    def _key(a):
        if not isinstance(a, np.ndarray) or a.base is None or a.dtype != np.float64:
            return None
        return (id(a.base), a.__array_interface__["data"][0], a.shape, a.strides)

    def forget(self) -> None:
        """Drop the conversions kept (and the arrays held)."""
        self._done.clear()

    def to_lonlat(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        kx, ky = self._key(x), self._key(y)
        if kx is None or ky is None:
            return self._terrain.to_lonlat(x, y)
        hit = self._done.get((kx, ky))
        if hit is None:
            lon, lat = self._terrain.to_lonlat(x, y)
            hit = self._done[(kx, ky)] = (lon, lat, x.base, y.base)
        return hit[0].copy(), hit[1].copy()


def _render(mission: Mission, result, stage: Path, figures, drawing: list) -> None:
    """Every output into ``stage``, one file at a time.

    The figures are drawn by ``figures`` (a warm worker) or by a process forked here, added to
    ``drawing`` (the caller waits for them, and closes them on an error). A worker gets its data
    first and the POS curve when it is computed: it draws the other figures meanwhile. A big
    plan's files are written one at a time and its figures drawn here last (the worker closed
    first): one process, its memory bounded.
    """
    from fm2plan.io import figures as F
    from fm2plan.io import geojson, report

    fm = mission.output.formats
    drawn = formats.chosen(fm, "figures")  # the PNGs (one format): drawn beside the rest
    draw = drawn[0].load() if drawn else None
    terrain = LonLatOnce(result.inputs.terrain)
    form = result.formation
    bounds = form.sortie_bounds
    here = bool(drawn) and F.data_bytes(result) > F.BESIDE_MAX_BYTES
    if here and figures is not None:
        figures.close()  # its memory back before this process's peak
        figures = None
    later = bool(drawn) and figures is not None
    if later:
        figures.submit(F.figure_data(mission, result, None, bounds), stage, curve_later=True)
    search = plan_search(mission, result, bounds)
    curve = report.search_curve(search, of="formation" if len(form.tracks) > 1 else "leader")
    if later:
        figures.send_curve(curve)
    elif drawn and not here:  # forked now, with everything
        d = F.fork_draw(F.figure_data(mission, result, curve, bounds), stage)
        if d is not None:
            drawing.append(d)

    job = Job(mission, result, stage, terrain, search)
    for f in formats.chosen(fm, "search"):
        f.load()(job, search)
    plan_writers = [f.load() for f in formats.chosen(fm, "flight_plan")]
    counts = _flight_plans(job, plan_writers) if plan_writers else {}
    # the viewer page is made of what the folder's files hold (as `fm2plan view` reads them):
    # from the values written here, not read back
    features = None
    if any(f.features for f in formats.chosen(fm)):
        fc = geojson.mission_feature_collection(
            terrain,
            zones=result.zones,
            zigzag=result.zigzag,
            formation=form,
            leader=result.leader,
            name=mission.name,
            airspace=result.inputs.airspace,
            compact=True,
        )
        for f in formats.chosen(fm, "features"):
            f.load()(job, fc)
        # the viewer reads the trajectories' properties only (the CSVs are its tracks)
        features = [
            {"type": f["type"], "properties": f["properties"]}
            if f["properties"].get("kind") == "trajectory"
            else f
            for f in fc["features"]
        ]
        del fc
    track_writers = [f.load() for f in formats.chosen(fm, "track")]

    def track_files():
        for tr in form.tracks:
            for write in track_writers:
                write(job, tr)
        terrain.forget()

    if here:
        # a big plan: one writer at a time and the figures last, each after the one before has
        # handed its memory back
        _report_and_page(job, counts, curve, features)
        del features
        give_back()
        track_files()
        give_back()
        draw(F.figure_data(mission, result, curve, bounds), stage)
        return
    # the CSVs and GPX files (their text written by a numba kernel that releases the GIL) in a
    # thread, while this one makes the report and the page
    tracks = _Background(track_files)
    try:
        _report_and_page(job, counts, curve, features)
    finally:
        tracks.join()  # also on an error: nothing writes once the stage is removed
    tracks.result()


def plan_search(mission: Mission, result, sortie_bounds=None):
    """The search the plan flies: every pass of every UAV over the probability input with the
    mission's sensor, POS(t) beside its limits, POD and the posterior
    (:class:`fm2plan.coverage.outcome.SearchResult`). Warns when more than 5 % of the probability
    lies beyond the planning grid, where no plan here can find it."""
    from fm2plan.coverage.outcome import SearchResult, evaluate_search, posterior, terrain_shadow
    from fm2plan.coverage.sensors import sensor_for

    prob, outside = result.input_prob
    if outside > OUTSIDE_WARN:
        log.warning(
            "%.0f%% of the probability lies beyond the planning grid: it cannot be found by this "
            "plan (poa_outside_grid in report.json); widen terrain.margin_m or give a larger DEM",
            100.0 * outside,
        )
    sensor = sensor_for(mission)
    h = mission.flight.height_agl_m
    form = result.formation
    labels = result.zones.labels if result.zones is not None else None
    tracks = form.tracks
    if mission.maritime:  # the swaths as planned over the surface (the sonar's range is not modelled)
        from fm2plan.flight.maritime import search_tracks

        tracks = search_tracks(tracks, result.inputs.terrain, h)
    outcome, passes = evaluate_search(
        tracks,
        sensor,
        result.inputs.terrain,
        prob,
        poa_outside_grid=outside,
        zone_labels=labels,
        height_agl_m=h,
        extra_times=sortie_bounds,
    )
    pod = passes.pod()
    counts = passes.count()
    del passes  # the events are not kept: the outputs hold the grids, in float32
    hidden = 0.0 if mission.maritime else terrain_shadow(tracks, sensor, result.inputs.terrain, prob, pod)
    post, found = posterior(prob, pod, poa_outside_grid=outside)
    in_zones = labels > 0 if labels is not None else np.ones(counts.shape, bool)
    per_cell = float(counts[in_zones].mean()) if in_zones.any() else 0.0
    del counts, in_zones
    return SearchResult(
        outcome=outcome,
        pod=pod.astype(np.float32),
        posterior=post.astype(np.float32),
        found=found,
        sensor=sensor,
        lane_spacing_m=lane_spacing_of(mission),
        sweep_width_m=sensor.sweep_width_at(h),
        passes_per_zone_cell=per_cell,
        hidden_by_terrain=hidden,
    )


class _Background:
    """``fn()`` in a thread; :meth:`result` raises its error."""

    def __init__(self, fn):
        import threading

        self._error = None

        def run():
            try:
                fn()
            except BaseException as e:  # noqa: BLE001 - raised again by result()
                self._error = e

        self._thread = threading.Thread(target=run, name="fm2plan-outputs", daemon=True)
        self._thread.start()

    def join(self) -> None:
        self._thread.join()

    def result(self) -> None:
        self.join()
        if self._error is not None:
            raise self._error


def _report_and_page(job: Job, counts: dict, curve, features) -> None:
    """``report.json`` and the ``page`` formats' files (with the html format ``viewer.npz`` and
    ``mission.html``)."""
    from fm2plan.io import geojson, report

    mission, result = job.mission, job.result
    terrain = result.inputs.terrain
    form = result.formation
    prob = result.prob
    rep = report.mission_report(
        crs=terrain.grid.crs,
        grid=terrain.grid,
        nz=result.leader.nz,
        formation=form,
        leader=result.leader,
        zigzag=result.zigzag,
        search=report.Search(result.zones, prob, lane_spacing_of(mission)),
        limits=report.Limits(
            min_agl_m=mission.flight.min_agl_m,
            min_separation_m=mission.formation.min_separation_m,
            envelope=mission.envelope,
            endurance_s=mission.flight.endurance_s,
            ceiling_agl_m=mission.airspace.ceiling_agl_m,
        ),
        timings_s=result.timings_s,
        terrain=terrain,
        waypoints=counts,
        name=mission.name,
        pos_curve=curve,
        allocation=(
            report.allocation_summary(
                result.zones,
                prob,
                lane_spacing_of(mission),
                form,
                pattern=mission.coverage.pattern,
                spacing_m=route_spacing_of(mission),
                **_budget_of(mission, result, prob),
            )
            if mission.coverage.pattern != "paper" and form is not None and prob is not None
            else None
        ),
    )
    if mission.maritime:  # heights are the ship's surface and the submarines' depth bands
        from fm2plan.flight.maritime import maritime_summary

        sea = maritime_summary(form, terrain, mission)
        checks = sea.pop("checks")
        # the heights over the surface and the formation's one envelope do not apply: each
        # vehicle is checked in its own band and envelope
        rep["checks"].pop("agl_ok", None)
        rep["checks"]["envelope_ok"] = checks.pop("vehicles_envelope_ok")
        rep["checks"] |= checks
        rep["maritime"] = report.json_clean(sea)
    cov = rep.get("coverage") or {}
    reach = report.reach_warning(
        rep.get("pos_curve"), rep.get("zones") or [], mission.area, cov.get("not_searchable_poa") or 0.0
    )
    if reach:
        rep["warnings"].append(reach)
    shadow = report.shadow_warning(rep.get("pos_curve"))
    if shadow:
        rep["warnings"].append(shadow)
    for w in rep.get("warnings") or ():
        log.warning("%s", w)
    rep_text = geojson.dumps(rep, indent=2)
    job.put(formats.REPORT_FILE, rep_text)
    for f in formats.chosen(mission.output.formats, "page"):
        f.load()(job, rep_text, features)


def _budget_of(mission, result, prob) -> dict:
    """``allocation_summary``'s ``budget`` and ``survey_s`` under ``coverage.budget_s`` (the
    allocation the zigzag stage flew: the same pure function of the mission and the zones)."""
    if mission.coverage.budget_s is None or result.zones is None or result.zigzag is None:
        return {}
    from fm2plan.coverage.budget import mission_allocation

    al = mission_allocation(mission, result.zones, prob, result.zones.grid.cell)
    z = result.zigzag
    seg = np.linalg.norm(np.diff(np.asarray(z.xy, float), axis=0), axis=1)
    lanes = float(seg[np.asarray(z.kind)[:-1] == TRANSECT].sum())
    return {"budget": al, "survey_s": lanes / mission.envelope.cruise_speed_mps}
