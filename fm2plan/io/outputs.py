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

from ..errors import OutputError
from ..mission import Mission

PLOTS = ("mission.png", "terrain_3d.png", "profile.png", "distances.png", "speeds.png",
         "pos_curve.png")
MAX_WAYPOINTS = 500


def uav_names(mission: Mission) -> list[str]:
    """``leader``, ``follower-1``, ... as the formation stage names the tracks."""
    return ["leader"] + [f"follower-{i + 1}" for i in range(len(mission.offsets))]


def planned_files(mission: Mission) -> list[str]:
    """File names ``run`` writes for this mission's formats (report.json always)."""
    fm = mission.output.formats
    names = []
    if "geojson" in fm:
        names.append("mission.geojson")
    for uav in uav_names(mission):
        for fmt, ext in (("csv", "csv"), ("plan", "plan"), ("waypoints", "waypoints"),
                         ("gpx", "gpx")):
            if fmt in fm:
                names.append(f"{uav}.{ext}")
    if "png" in fm:
        names.extend(PLOTS)
    names.append("report.json")
    return names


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
    names = planned_files(mission)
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
        return written
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _render(mission: Mission, result, stage: Path) -> None:
    from . import flightplans, geojson, report, tables

    fm = mission.output.formats
    terrain = result.inputs.terrain
    form = result.formation
    tracks = list(form.tracks)
    thin = {}
    for tr in tracks:
        thin[tr.uav] = flightplans.thin_waypoints(
            tr.xyz, tolerance_m=0.5 * mission.smoothing.tube_radius_m, max_points=MAX_WAYPOINTS,
            max_tolerance_m=mission.smoothing.tube_radius_m, terrain=terrain,
            min_agl_m=mission.flight.min_agl_m, ceiling_agl_m=mission.airspace.ceiling_agl_m)

    def put(name: str, text: str) -> None:
        (stage / name).write_text(text, encoding="utf-8")

    if "geojson" in fm:
        fc = geojson.mission_feature_collection(terrain, zones=result.zones, zigzag=result.zigzag,
                                                formation=form, leader=result.leader,
                                                name=mission.name,
                                                airspace=result.inputs.airspace)
        put("mission.geojson", geojson.dumps(fc))
    for tr in tracks:
        idx = thin[tr.uav].indices
        if "csv" in fm:
            put(f"{tr.uav}.csv", tables.track_csv(tr, terrain))
        if "plan" in fm:
            env = mission.envelope
            plan = flightplans.qgc_plan(
                tr, terrain, indices=idx, name=mission.name,
                cruise_speed_mps=env.cruise_speed_mps,
                vehicle_type=(flightplans.MAV_TYPE_FIXED_WING if env.fixed_wing
                              else flightplans.MAV_TYPE_QUADROTOR))
            put(f"{tr.uav}.plan", geojson.dumps(plan, indent=2))
        if "waypoints" in fm:
            put(f"{tr.uav}.waypoints", flightplans.qgc_wpl(tr, terrain, indices=idx))
        if "gpx" in fm:
            put(f"{tr.uav}.gpx", flightplans.gpx([tr], terrain, name=f"{mission.name} {tr.uav}"))
    curve = report.pos_curve_summary(result.zones, result.prob, mission.lane_m, form)
    if "png" in fm:
        from . import plots

        title = mission.name
        plots.plot_mission(stage / "mission.png", terrain, result.prob, result.zones,
                           result.zigzag, form, leader=result.leader, title=title)
        plots.plot_3d(stage / "terrain_3d.png", terrain, form, leader=result.leader, title=title)
        plots.plot_profile(stage / "profile.png", terrain, result.leader,
                           min_agl_m=mission.flight.min_agl_m, title=title)
        plots.plot_distances(stage / "distances.png", form,
                             min_separation_m=mission.formation.min_separation_m, title=title)
        plots.plot_speeds(stage / "speeds.png", form, envelope=mission.envelope, title=title)
        c = curve or {"t_s": [], "pos": [], "t50_s": None, "t90_s": None}
        poa = float(result.prob[result.zones.labels > 0].sum())
        plots.plot_pos_curve(stage / "pos_curve.png", c["t_s"], c["pos"], t50_s=c["t50_s"],
                             t90_s=c["t90_s"], poa=poa, title=title)
    rep = report.mission_report(
        crs=terrain.grid.crs, grid=terrain.grid, nz=result.leader.nz, formation=form,
        leader=result.leader, zigzag=result.zigzag, zones=result.zones, prob=result.prob,
        swath_m=mission.lane_m, timings_s=result.timings_s, min_agl_m=mission.flight.min_agl_m,
        min_separation_m=mission.formation.min_separation_m, terrain=terrain,
        waypoints={u: int(len(t.indices)) for u, t in thin.items()}, name=mission.name,
        envelope=mission.envelope, pos_curve=curve)
    put("report.json", geojson.dumps(rep, indent=2))
