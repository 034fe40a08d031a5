"""The output set of ``fm2plan run``: names, pre-flight checks and an all-or-nothing write.

Every file is first rendered into a staging folder inside the output folder; only when all of them
exist are they renamed into place (``os.replace``, atomic per file), so an error in any stage or
writer leaves no half-written output and nothing of the user's is touched without ``overwrite``.

The files are written one at a time, each dropped once written (the trajectories' text goes to
disk as it is made). The figures are drawn in another process (:mod:`fm2plan.io.figures`) while
this one writes the rest; the viewer page is made from the values the other files are written
from (the numbers a reader parses back from them), not by reading the folder back; each track is
converted to lon/lat once for the CSV, GPX and GeoJSON writers.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from fm2plan.errors import OutputError
from fm2plan.runtime.memory import give_back
from fm2plan.mission import Mission
from fm2plan.core.model import GROUND

PLOTS = ("mission.png", "terrain_3d.png", "profile.png", "distances.png", "speeds.png",
         "pos_curve.png")
MAX_WAYPOINTS = 500


def uav_names(mission: Mission) -> list[str]:
    """``leader``, ``follower-1``, ... as the formation stage names the tracks."""
    return ["leader"] + [f"follower-{i + 1}" for i in range(len(mission.offsets))]


def planned_files(mission: Mission, n_sorties: int = 1) -> list[str]:
    """File names ``run`` writes for this mission's formats (report.json always); flight plans
    per sortie when there are several (:func:`sortie_plan_names`)."""
    fm = mission.output.formats
    names = []
    if "geojson" in fm:
        names.append("mission.geojson")
    for uav in uav_names(mission):
        for fmt, ext in (("csv", "csv"), ("gpx", "gpx")):
            if fmt in fm:
                names.append(f"{uav}.{ext}")
        for fmt in ("plan", "waypoints"):
            if fmt in fm:
                names.extend(f"{stem}.{fmt}" for stem in sortie_plan_names(uav, n_sorties))
    if "png" in fm:
        names.extend(PLOTS)
    if "html" in fm:
        names.extend(("mission.html", "viewer.npz"))
    names.append("report.json")
    return names


def stale_sortie_plans(mission: Mission, out_dir: Path, names: list[str]) -> list[Path]:
    """Per-sortie flight plans in ``out_dir`` from an earlier run that this one does not write
    (``<uav>-sortie<k>.plan`` / ``.waypoints``): refused without ``--overwrite`` before planning,
    removed with it (a crew must never load a sortie of an older plan)."""
    keep = set(names)
    out = []
    for uav in uav_names(mission):
        for ext in ("plan", "waypoints"):
            out += [p for p in sorted(Path(out_dir).glob(f"{uav}-sortie*.{ext}"))
                    if p.name not in keep and p.is_file()]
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
            raise OutputError(f"output exists: {taken[0]}{more}; use --overwrite to replace",
                              str(out_dir))


def write_outputs(mission: Mission, result, out_dir: Path, *, overwrite: bool,
                  figures=None) -> list[Path]:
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

    Returns
    -------
    list of Path
        The files written.
    """
    out_dir = Path(out_dir)
    names = planned_files(mission, len(result.formation.sorties))
    check_outputs(out_dir, names, overwrite=overwrite)
    stage = Path(tempfile.mkdtemp(prefix=".fm2plan-", dir=out_dir))
    drawing: list = [figures] if figures is not None else []
    try:
        _render(mission, result, stage, figures, drawing)
        for d in drawing:
            d.wait()
        missing = [n for n in names if not (stage / n).exists()]
        if missing:
            raise OutputError(f"internal: {missing[0]} was not rendered", str(out_dir))
        written = []
        for n in names:
            os.replace(stage / n, out_dir / n)
            written.append(out_dir / n)
        for old in stale_sortie_plans(mission, out_dir, names):   # only with --overwrite
            old.unlink()
        return written
    except BaseException:
        for d in drawing:            # no drawing may go on into the stage once it is removed
            d.close()
        raise
    finally:
        for d in drawing:
            if d is not figures:
                d.close()
        shutil.rmtree(stage, ignore_errors=True)


def sortie_plan_names(uav: str, n_sorties: int) -> list[str]:
    """Flight-plan stems of one UAV: ``<uav>`` for one flight, ``<uav>-sortie<k>`` for more."""
    if n_sorties <= 1:
        return [uav]
    return [f"{uav}-sortie{k}" for k in range(1, n_sorties + 1)]


def _flight_plans(mission: Mission, form, terrain, put) -> dict[str, int]:
    """Write the QGC ``.plan`` and ``.waypoints`` files of every UAV (and sortie) the formats
    ask for with ``put(name, text)``; returns the waypoint counts.

    With sorties each plan flies the sortie's airborne part (transit, survey, return), thinned:
    ``NAV_TAKEOFF`` to the top of the UAV's climb (its first transit sample), the waypoints, then
    ``NAV_LAND`` at its ground spot, or ``NAV_RETURN_TO_LAUNCH`` with ``landing.return: rtl``;
    home is the ground spot it takes off from.
    """
    from fm2plan.core.model import LOW_PHASES
    from fm2plan.io import flightplans, geojson

    fm = mission.output.formats
    env = mission.envelope
    vtype = flightplans.MAV_TYPE_FIXED_WING if env.fixed_wing else flightplans.MAV_TYPE_QUADROTOR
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
                extra = dict(home=tuple(home), takeoff=tuple(tr.xyz[rows[0]]),
                             landing=tuple(tr.xyz[mine[-1]]), rtl=rtl, sortie=k if n > 1 else None)
                budget = MAX_WAYPOINTS - 2
            th = flightplans.thin_waypoints(
                tr.xyz[rows], tolerance_m=0.5 * mission.smoothing.tube_radius_m,
                max_points=budget, max_tolerance_m=mission.smoothing.tube_radius_m,
                terrain=terrain, min_agl_m=mission.flight.min_agl_m,
                ceiling_agl_m=mission.airspace.ceiling_agl_m)
            idx = rows[np.asarray(th.indices, int)]
            counts[stem] = int(len(idx))
            if "plan" in fm:
                plan = flightplans.qgc_plan(tr, terrain, indices=idx, name=mission.name,
                                            cruise_speed_mps=env.cruise_speed_mps,
                                            vehicle_type=vtype, **extra)
                put(f"{stem}.plan", geojson.dumps(plan, indent=2))
            if "waypoints" in fm:
                wpl = {k2: v for k2, v in extra.items() if k2 != "sortie"}
                put(f"{stem}.waypoints", flightplans.qgc_wpl(tr, terrain, indices=idx,
                                                             vehicle_type=vtype, **wpl))
    return counts


class _LonLatOnce:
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
    from fm2plan.io import flightplans, geojson, report, tables

    fm = mission.output.formats
    html = "html" in fm
    terrain = _LonLatOnce(result.inputs.terrain)
    form = result.formation
    prob = result.prob
    bounds = [t for s in form.sorties for t in (s.t_start_s, s.t_end_s)] or None
    here = "png" in fm and F.data_bytes(result) > F.BESIDE_MAX_BYTES
    if here and figures is not None:
        figures.close()                      # its memory back before this process's peak
        figures = None
    later = "png" in fm and figures is not None
    if later:
        figures.submit(F.figure_data(mission, result, None, bounds), stage, curve_later=True)
    curve = report.pos_curve_summary(result.zones, prob, mission.lane_m, form,
                                     sortie_bounds=bounds)
    if later:
        figures.send_curve(curve)
    elif "png" in fm and not here:           # forked now, with everything
        d = F.fork_draw(F.figure_data(mission, result, curve, bounds), stage)
        if d is not None:
            drawing.append(d)

    def put(name: str, *pieces) -> None:
        """Write a file of pieces: str (UTF-8) or ASCII bytes (uint8 arrays)."""
        with open(stage / name, "wb") as f:
            for p in pieces:
                f.write(p.encode("utf-8") if isinstance(p, str) else memoryview(p))

    counts = _flight_plans(mission, form, terrain, put) if {"plan", "waypoints"} & set(fm) \
        else {}
    # the viewer page is made of what the folder's files hold (as `fm2plan view` reads them):
    # from the values written here, not read back
    features = None
    if "geojson" in fm or html:
        fc = geojson.mission_feature_collection(terrain, zones=result.zones, zigzag=result.zigzag,
                                                formation=form, leader=result.leader,
                                                name=mission.name,
                                                airspace=result.inputs.airspace, compact=True)
        if "geojson" in fm:
            with open(stage / "mission.geojson", "wb") as f:
                geojson.dump(fc, f)
        # the viewer reads the trajectories' properties only (the CSVs are its tracks)
        features = [{"type": f["type"], "properties": f["properties"]}
                    if f["properties"].get("kind") == "trajectory" else f
                    for f in fc["features"]]
        del fc

    def track_files():
        for tr in form.tracks:
            if "csv" in fm:
                put(f"{tr.uav}.csv", tables.csv_bytes(tr, terrain))
            if "gpx" in fm:
                labels = None
                if tr.sortie is not None:
                    labels = [np.where(tr.phase == GROUND, 0, tr.sortie)]
                put(f"{tr.uav}.gpx", *flightplans.gpx_pieces([tr], terrain,
                                                             name=f"{mission.name} {tr.uav}",
                                                             sorties=labels))
        terrain.forget()

    if here:
        # a big plan: one writer at a time and the figures last, each after the one before has
        # handed its memory back (mh370_fine: 530 MB at most, 550-576 MB with the writers in
        # two threads; 0.3-1 s more)
        _report_and_page(mission, result, stage, put, counts, curve, features)
        del features
        give_back()
        track_files()
        give_back()
        F.draw(F.figure_data(mission, result, curve, bounds), stage)
        return
    # the CSVs and GPX files (their text written by a numba kernel that releases the GIL) in a
    # thread, while this one makes the report and the page
    tracks = _Background(track_files)
    try:
        _report_and_page(mission, result, stage, put, counts, curve, features)
    finally:
        tracks.join()           # also on an error: nothing writes once the stage is removed
    tracks.result()


class _Background:
    """``fn()`` in a thread; :meth:`result` raises its error."""

    def __init__(self, fn):
        import threading

        self._error = None

        def run():
            try:
                fn()
            except BaseException as e:   # noqa: BLE001 - raised again by result()
                self._error = e

        self._thread = threading.Thread(target=run, name="fm2plan-outputs", daemon=True)
        self._thread.start()

    def join(self) -> None:
        self._thread.join()

    def result(self) -> None:
        self.join()
        if self._error is not None:
            raise self._error


def _report_and_page(mission: Mission, result, stage: Path, put, counts: dict, curve,
                     features) -> None:
    """``report.json`` and, with the html format, ``viewer.npz`` and ``mission.html``."""
    from fm2plan.io import geojson, report, tables

    fm = mission.output.formats
    terrain = result.inputs.terrain
    form = result.formation
    prob = result.prob
    rep = report.mission_report(
        crs=terrain.grid.crs, grid=terrain.grid, nz=result.leader.nz, formation=form,
        leader=result.leader, zigzag=result.zigzag, zones=result.zones, prob=prob,
        swath_m=mission.lane_m, timings_s=result.timings_s, min_agl_m=mission.flight.min_agl_m,
        min_separation_m=mission.formation.min_separation_m, terrain=terrain,
        waypoints=counts, name=mission.name, envelope=mission.envelope,
        pos_curve=curve, endurance_s=mission.flight.endurance_s)
    rep_text = geojson.dumps(rep, indent=2)
    put("report.json", rep_text)
    if "html" in fm:
        from fm2plan.io import viewer

        surface = viewer.surface_grid(terrain, prob)
        viewer.save_surface(stage / viewer.SURFACE_FILE, surface)
        tabled = {tr.uav: tables.csv_values(tr) for tr in form.tracks}
        run = viewer.run_folder(stage, rep_text, tabled, features, surface)
        del tabled, features
        put(viewer.HTML_FILE, viewer.mission_html(run))
