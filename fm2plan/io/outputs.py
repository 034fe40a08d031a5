"""The output set of ``fm2plan run``: names, pre-flight checks and an all-or-nothing write.

Every file is first rendered into a staging folder inside the output folder; only when all of them
exist are they renamed into place (``os.replace``, atomic per file), so an error in any stage or
writer leaves no half-written output and nothing of the user's is touched without ``overwrite``.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from ..errors import OutputError
from ..mission import Mission
from ..model import GROUND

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


def write_outputs(mission: Mission, result, out_dir: Path, *, overwrite: bool) -> list[Path]:
    """Render every output of ``result`` and move them into ``out_dir`` together.

    Returns
    -------
    list of Path
        The files written.
    """
    out_dir = Path(out_dir)
    names = planned_files(mission, len(result.formation.sorties))
    check_outputs(out_dir, names, overwrite=overwrite)
    stage = Path(tempfile.mkdtemp(prefix=".fm2plan-", dir=out_dir))
    try:
        _render(mission, result, stage)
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
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def sortie_plan_names(uav: str, n_sorties: int) -> list[str]:
    """Flight-plan stems of one UAV: ``<uav>`` for one flight, ``<uav>-sortie<k>`` for more."""
    if n_sorties <= 1:
        return [uav]
    return [f"{uav}-sortie{k}" for k in range(1, n_sorties + 1)]


def _flight_plans(mission: Mission, form, terrain) -> tuple[dict[str, str], dict[str, int]]:
    """QGC ``.plan`` and ``.waypoints`` texts of every UAV (and sortie), and the waypoint counts.

    With sorties each plan flies the sortie's airborne part (transit, survey, return), thinned:
    ``NAV_TAKEOFF`` to the top of the UAV's climb (its first transit sample), the waypoints, then
    ``NAV_LAND`` at its ground spot, or ``NAV_RETURN_TO_LAUNCH`` with ``landing.return: rtl``;
    home is the ground spot it takes off from.
    """
    from ..model import LOW_PHASES
    from . import flightplans, geojson

    env = mission.envelope
    vtype = flightplans.MAV_TYPE_FIXED_WING if env.fixed_wing else flightplans.MAV_TYPE_QUADROTOR
    rtl = mission.landing is not None and mission.landing.mode == "rtl"
    n = max(1, len(form.sorties))
    out, counts = {}, {}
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
            plan = flightplans.qgc_plan(tr, terrain, indices=idx, name=mission.name,
                                        cruise_speed_mps=env.cruise_speed_mps, vehicle_type=vtype,
                                        **extra)
            out[f"{stem}.plan"] = geojson.dumps(plan, indent=2)
            wpl = {k2: v for k2, v in extra.items() if k2 != "sortie"}
            out[f"{stem}.waypoints"] = flightplans.qgc_wpl(tr, terrain, indices=idx,
                                                          vehicle_type=vtype, **wpl)
    return out, counts


def _plots(mission: Mission, result, stage: Path, curve: dict | None, bounds) -> None:
    """The PNG figures of a run (:data:`PLOTS`) into ``stage``; ``curve`` is the report's
    ``pos_curve`` section, ``bounds`` the sortie boundaries."""
    from . import plots

    terrain = result.inputs.terrain
    form = result.formation
    curve = curve or {"t_s": [], "pos": [], "t50_s": None, "t90_s": None}
    title = mission.name
    plots.plot_mission(stage / "mission.png", terrain, result.prob, result.zones,
                       result.zigzag, form, leader=result.leader, title=title)
    plots.plot_3d(stage / "terrain_3d.png", terrain, form, leader=result.leader, title=title)
    plots.plot_profile(stage / "profile.png", terrain, result.leader,
                       min_agl_m=mission.flight.min_agl_m, title=title)
    plots.plot_distances(stage / "distances.png", form,
                         min_separation_m=mission.formation.min_separation_m, title=title)
    plots.plot_speeds(stage / "speeds.png", form, envelope=mission.envelope, title=title)
    poa = float(result.prob[result.zones.labels > 0].sum())
    plots.plot_pos_curve(stage / "pos_curve.png", curve["t_s"], curve["pos"],
                         t50_s=curve["t50_s"], t90_s=curve["t90_s"], poa=poa, title=title,
                         sortie_bounds=bounds)


def _in_parallel(fn, *args):
    """Run ``fn(*args)`` in a forked process (drawing is GIL-bound Python: a thread would not
    use the other core) while this one renders the rest; returns the join, which re-raises the
    child's error in one line. Where fork is not available, runs it here."""
    import multiprocessing as mp

    if "fork" not in mp.get_all_start_methods():
        fn(*args)
        return lambda: None
    ctx = mp.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)

    def child():
        try:
            fn(*args)
            send.send(None)
        except BaseException as e:          # noqa: BLE001 - reported to the parent
            send.send(f"{type(e).__name__}: {e}")

    proc = ctx.Process(target=child, daemon=True)
    proc.start()

    def join():
        err = recv.recv() if recv.poll(None) else "no answer"
        proc.join()
        if err is not None or proc.exitcode != 0:
            raise OutputError(f"drawing the figures failed: {err or proc.exitcode}", "png")

    return join


def _render(mission: Mission, result, stage: Path) -> None:
    from . import flightplans, geojson, report, tables

    fm = mission.output.formats
    terrain = result.inputs.terrain
    form = result.formation
    tracks = list(form.tracks)
    # the POS curve (for the report and a figure) before the fork, then the figures beside the
    # other files
    bounds = [t for s in form.sorties for t in (s.t_start_s, s.t_end_s)] or None
    curve = report.pos_curve_summary(result.zones, result.prob, mission.lane_m, form,
                                     sortie_bounds=bounds)
    plotting = _in_parallel(_plots, mission, result, stage, curve, bounds) \
        if "png" in fm else None
    plans, counts = _flight_plans(mission, form, terrain) if {"plan", "waypoints"} & set(fm) \
        else ({}, {})

    def put(name: str, text: str) -> None:
        (stage / name).write_text(text, encoding="utf-8")

    # the viewer page reads the folder's files (as `fm2plan view` does): with html, the GeoJSON
    # and CSVs are rendered into the stage even when not asked for, and discarded with it
    if "geojson" in fm or "html" in fm:
        fc = geojson.mission_feature_collection(terrain, zones=result.zones, zigzag=result.zigzag,
                                                formation=form, leader=result.leader,
                                                name=mission.name,
                                                airspace=result.inputs.airspace)
        put("mission.geojson", geojson.dumps(fc))
    for tr in tracks:
        if "csv" in fm or "html" in fm:
            put(f"{tr.uav}.csv", tables.track_csv(tr, terrain))
        if "gpx" in fm:
            labels = None
            if tr.sortie is not None:
                labels = [np.where(tr.phase == GROUND, 0, tr.sortie)]
            put(f"{tr.uav}.gpx", flightplans.gpx([tr], terrain, name=f"{mission.name} {tr.uav}",
                                                 sorties=labels))
    for name, text in plans.items():
        if name.endswith(".plan") and "plan" in fm or name.endswith(".waypoints") and \
                "waypoints" in fm:
            put(name, text)
    rep = report.mission_report(
        crs=terrain.grid.crs, grid=terrain.grid, nz=result.leader.nz, formation=form,
        leader=result.leader, zigzag=result.zigzag, zones=result.zones, prob=result.prob,
        swath_m=mission.lane_m, timings_s=result.timings_s, min_agl_m=mission.flight.min_agl_m,
        min_separation_m=mission.formation.min_separation_m, terrain=terrain,
        waypoints=counts, name=mission.name,
        envelope=mission.envelope, pos_curve=curve, endurance_s=mission.flight.endurance_s)
    put("report.json", geojson.dumps(rep, indent=2))
    if "html" in fm:
        from . import viewer

        viewer.save_surface(stage / viewer.SURFACE_FILE, viewer.surface_grid(terrain, result.prob))
        put(viewer.HTML_FILE, viewer.mission_html(viewer.read_run(stage)))
    if plotting is not None:
        plotting()
