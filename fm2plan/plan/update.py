"""``fm2plan update``: debrief the flown sorties into the posterior and the next mission.

:func:`update` rebuilds what a run planned on (the planning grid, the terrain and the probability
input, exactly as :mod:`fm2plan.plan.team` loads them), reads the flown logs
(:func:`fm2plan.inputs.flown.read_flown`), matches each to a UAV of the run, measures them with the
mission's sensor (:func:`fm2plan.coverage.debrief.debrief`: the detection passes the run's own
``posterior.tif`` comes from, at the heights flown over the ground below, with the line of sight)
and compares them with the planned rows (:func:`fm2plan.coverage.debrief.gaps`).
:func:`write_update` writes ``posterior.tif``, ``pod.tif``, ``update.json`` and ``mission.yaml``
(the same mission on the posterior) in one commit (:mod:`fm2plan.io.staging`).

A RUNDIR is a run's output folder (``report.json`` and the UAV CSVs) or an earlier update's folder
(``update.json``, which names its run): updates then chain, the posterior of the posterior being
the posterior of all the flights (:mod:`fm2plan.coverage.debrief`).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fm2plan.core.model import GROUND
from fm2plan.errors import InputError, MissionError, OutputError
from fm2plan.mission import Mission

log = logging.getLogger(__name__)

__all__ = [
    "FILES",
    "UPDATE_FILE",
    "RunInfo",
    "Update",
    "next_mission",
    "read_run_info",
    "update",
    "write_update",
]

UPDATE_FILE = "update.json"
FILES = ("posterior.tif", "pod.tif", UPDATE_FILE, "mission.yaml")
PARTIAL_SHARE = 0.95  # a log covering less of its planned track than this is partial
MAX_SPREAD_S = 86_400.0  # logs of one update start within a day of each other
NEXT_OUTPUT_DIR = "next"  # the next mission's output.dir, relative to the update's folder


@dataclass(frozen=True)
class RunInfo:
    """What an update reads of a run's folder.

    Parameters
    ----------
    folder : Path
        The folder given (a run's or an update's).
    run_dir : Path
        The run whose planned rows the flights are compared with.
    uavs : tuple of str
        The run's UAVs.
    planned : dict of str to Track
        Each UAV's planned rows (planning CRS).
    crs : str
    name : str
        The run's mission name.
    zones : list of dict
        The zone features of the run's ``mission.geojson`` (lon/lat GeoJSON geometries).
    previous : dict or None
        An earlier update's ``update.json`` when ``folder`` is an update's.
    """

    folder: Path
    run_dir: Path
    uavs: tuple[str, ...]
    planned: dict
    crs: str
    name: str
    zones: list
    previous: dict | None = None


def read_run_info(folder) -> RunInfo:
    """Read a run's (or an earlier update's) folder.

    Raises
    ------
    InputError
        Not a folder, neither ``report.json`` nor ``update.json`` in it, or a UAV's CSV missing.
    """
    from fm2plan.io.planned import read_planned

    folder = Path(folder)
    if not folder.is_dir():
        raise InputError("run folder not found" if not folder.exists() else "not a folder", str(folder))
    previous = None
    run_dir = folder
    upd = folder / UPDATE_FILE
    if not (folder / "report.json").is_file() and upd.is_file():
        try:
            previous = json.loads(upd.read_text(encoding="utf-8"))
            run_dir = Path(previous["run_dir"])
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError) as e:
            raise InputError(f"cannot read {UPDATE_FILE}: {e}", str(upd)) from None
    if not (run_dir / "report.json").is_file():
        raise InputError(
            "not a run's output folder (no report.json) nor an update's (no update.json)", str(folder)
        )
    run = read_planned(run_dir)
    planned = run.tracks
    return RunInfo(
        folder=folder,
        run_dir=run_dir.resolve(),
        uavs=tuple(planned),
        planned=planned,
        crs=run.crs,
        name=run.name,
        zones=run.zones,
        previous=previous,
    )


def match_uavs(flown, names, uavs) -> list[str]:
    """The UAV of each flown log: its ``--as`` name when given (``names[k]`` not None), else its
    own name (the file's stem); a UAV may have several logs (several sorties). Raises InputError
    naming the log and the plan's UAVs when a name matches none."""
    out = []
    for k, f in enumerate(flown):
        want = names[k] if k < len(names) and names[k] is not None else f.name
        if want not in uavs:
            how = (
                f"--as {want}"
                if k < len(names) and names[k] is not None
                else f"{f.path.name} (name {want!r})"
            )
            raise InputError(
                f"{how} matches no UAV of the plan (its UAVs: {', '.join(uavs)}); name the file after "
                "one or give --as",
                str(f.path),
            )
        out.append(want)
    return out


def zone_labels(zones: list, grid) -> np.ndarray | None:
    """The run's zones (metric rings, :func:`fm2plan.io.planned.read_planned`) on ``grid``:
    a cell is in a zone when its centre is inside an odd number of the zone's rings (exterior
    rings and holes alike, of a Polygon or a MultiPolygon), or None without zones."""
    if not zones:
        return None
    from rasterio.features import rasterize
    from rasterio.transform import from_origin

    west = grid.x0 - 0.5 * grid.cell
    north = grid.y0 + (grid.ny - 0.5) * grid.cell
    transform = from_origin(west, north, grid.cell, grid.cell)
    labels = np.zeros((grid.ny, grid.nx), np.int32)
    for f in zones:
        lab = (f.get("properties") or {}).get("label")
        if not isinstance(lab, int) or lab <= 0:
            continue
        inside = np.zeros((grid.ny, grid.nx), bool)
        for ring in f.get("parts") or ():
            if len(ring) < 3:
                continue
            geom = {"type": "Polygon", "coordinates": [np.asarray(ring).tolist()]}
            inside ^= (
                rasterize([(geom, 1)], out_shape=inside.shape, transform=transform, fill=0, dtype="uint8") > 0
            )
        labels[inside] = lab
    if not labels.any():
        return None
    return np.ascontiguousarray(labels[::-1].T)


def input_probability(mission: Mission, inputs) -> tuple[np.ndarray, float]:
    """The probability input on the planning grid as the run measured its search on
    (:attr:`fm2plan.plan.team.Result.input_prob`)."""
    from fm2plan.plan.team import Result, fit_stage

    res = Result(inputs=inputs)
    if mission.probability.gaussians is not None:
        res.mixture = fit_stage(mission, inputs)
    return res.input_prob


def _check_days(logs) -> None:
    """Logs that say when they were flown must be of one search: none more than
    :data:`MAX_SPREAD_S` from the median start of them (the plan itself has no date)."""
    ep = [(f, f.epoch_s) for f in logs if f.epoch_s is not None]
    if len(ep) < 2:
        return
    mid = float(np.median([e for _, e in ep]))
    for f, e in ep:
        if abs(e - mid) > MAX_SPREAD_S:
            import datetime as dt

            day = dt.datetime.fromtimestamp(e, dt.UTC).strftime("%Y-%m-%d %H:%M")
            other = dt.datetime.fromtimestamp(mid, dt.UTC).strftime("%Y-%m-%d %H:%M")
            raise InputError(
                f"the log starts {day} UTC, the other logs around {other} UTC: a log from another day "
                "(debrief each day's flights in an update of its own)",
                str(f.path),
            )


def _source_update(mission: Mission) -> dict | None:
    """When the mission's probability raster is an update's ``posterior.tif``: that update's
    ``update.json`` (its ``posterior_outside_grid``, the share beyond the grid a raster cannot
    hold, and its ``pos_total``, the chain's POS so far), else None."""
    r = mission.probability.raster
    if r is None or Path(r).name != "posterior.tif":
        return None
    upd = Path(r).parent / UPDATE_FILE
    try:
        d = json.loads(upd.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return d if isinstance(d, dict) else None


def _reported_pod(run_dir: Path, grid, prob_run: np.ndarray) -> np.ndarray | None:
    """The POD the run reported per cell, from its own ``posterior.tif`` and found mass
    (:func:`fm2plan.coverage.debrief.pod_from_posterior`; ``prob_run``: the probability the run
    measured its plan on), or None when the run wrote no posterior on this very grid."""
    from fm2plan.coverage.debrief import pod_from_posterior
    from fm2plan.inputs.raster import read_band

    tif = run_dir / "posterior.tif"
    try:
        rep = json.loads((run_dir / "report.json").read_text(encoding="utf-8"))
        found = float(rep["pos_curve"]["found_mass"])
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError, ValueError):
        return None
    if not tif.is_file():
        return None
    arr, t, crs, _ = read_band(tif, what="the run's posterior.tif")
    west = grid.x0 - 0.5 * grid.cell
    north = grid.y0 + (grid.ny - 0.5) * grid.cell
    same = (
        arr.shape == (grid.ny, grid.nx)
        and math.isclose(t.a, grid.cell)
        and math.isclose(-t.e, grid.cell)
        and abs(t.c - west) < 1e-6 * grid.cell
        and abs(t.f - north) < 1e-6 * grid.cell
        and crs == grid.crs
    )
    if not same:
        return None
    post = np.nan_to_num(arr[::-1].T) * (grid.cell_area / 1e6)
    return pod_from_posterior(prob_run, post, found)


def _fraction(v) -> float | None:
    return float(v) if isinstance(v, (int, float)) and 0.0 <= v < 1.0 else None


@dataclass(frozen=True)
class Update:
    """An update's values (what :func:`write_update` writes)."""

    mission: Mission
    run: RunInfo
    terrain: object
    result: object  # Debrief
    summary: dict


def update(mission: Mission, rundir, flown_paths, as_names=None) -> Update:
    """Debrief flown logs against a run.

    Parameters
    ----------
    mission : Mission
        The mission the run was planned from (or the update's ``mission.yaml``).
    rundir : path-like
        The run's output folder, or an earlier update's.
    flown_paths : sequence of path-like
        One flown log per UAV.
    as_names : sequence of str or None, optional
        The UAV of each log, in order (None: the log's own name).

    Raises
    ------
    InputError
        A bad log (unreadable, off the planning grid), a name that matches no UAV, a RUNDIR that
        is not a run.
    MissionError
        The run was planned from another mission or in another CRS.
    """
    from fm2plan.coverage import debrief as D
    from fm2plan.inputs.flown import read_flown
    from fm2plan.mission.sensing import lane_spacing_of, sensor_for
    from fm2plan.plan.team import load_inputs

    flown_paths = [Path(p) for p in flown_paths]
    if not flown_paths:
        raise InputError("no flown log given (--flown FILE)", "--flown")
    names = list(as_names or [])
    if len(names) > len(flown_paths):
        raise InputError(f"{len(names)} --as names for {len(flown_paths)} flown logs", "--as")
    run = read_run_info(rundir)
    logs = [read_flown(p) for p in flown_paths]
    uav_of = match_uavs(logs, names, run.uavs)
    if run.name != mission.name and (run.previous is None or run.previous.get("mission") != mission.name):
        raise MissionError(
            f"the run in {run.folder} was planned from mission {run.name!r}, not this one", "name"
        )
    inputs = load_inputs(mission)
    terrain = inputs.terrain
    grid = terrain.grid
    if str(run.crs) != str(grid.crs):
        raise MissionError(f"the run was planned in {run.crs}, this mission plans in {grid.crs}", "terrain")
    prob, outside = input_probability(mission, inputs)
    source = _source_update(mission)
    if run.previous is not None and source is None:
        raise MissionError(
            f"{run.folder} is an update's folder: debrief against its mission.yaml (the posterior), "
            "not the mission before it",
            "probability.raster",
        )
    carried = None if source is None else _fraction(source.get("posterior_outside_grid"))
    if carried is not None:  # the posterior of an update: the mass beyond the grid it still holds
        prob, outside = inputs.prob * (1.0 - carried), carried
    sensor = sensor_for(mission)
    _check_days(logs)
    epochs = [f.epoch_s for f in logs]
    if len(logs) > 1 and all(e is not None for e in epochs):  # one clock: the logs' times since the first
        first = min(epochs)
        logs = [dataclasses.replace(f, t_s=f.t_s + (e - first)) for f, e in zip(logs, epochs)]
    tracks = [tr for f, u in zip(logs, uav_of) for tr in D.flown_tracks(f, terrain, u)]
    labels = zone_labels(run.zones, grid)
    res = D.debrief(tracks, sensor, terrain, prob, poa_outside_grid=outside, zone_labels=labels)
    planned = [run.planned[u] for u in run.uavs]
    # the plan's POD as the run reported it, from its posterior and the probability it measured
    # its plan on: this mission's input as read (without the mass an update carried beyond the
    # grid); not through an update's folder, whose run was measured on an earlier map
    pod_planned = None
    if run.previous is None:
        pod_planned = _reported_pod(
            run.run_dir, grid, input_probability(mission, inputs)[0] if carried else prob
        )
    if pod_planned is None:  # no posterior.tif of the run on this map and grid: measure the planned rows
        from fm2plan.coverage.pod import pass_events

        pod_planned = pass_events(planned, sensor, grid, terrain.height).pod()
    found_planned = float((prob * pod_planned).sum())
    lane = lane_spacing_of(mission)
    air = [np.asarray(tr.phase) != GROUND for tr in tracks]
    fxy = np.concatenate([np.asarray(tr.xyz)[a, :2] for tr, a in zip(tracks, air)] or [np.zeros((0, 2))])
    fagl = np.concatenate([np.asarray(tr.agl)[a] for tr, a in zip(tracks, air)] or [np.zeros(0)])
    # the leaders fly the lanes (one per team): their planned rows are where the gaps are looked for
    leaders = [u for u in run.uavs if u == "leader" or u.endswith("/leader")] or [run.uavs[0]]
    holes = [
        dict(uav=u, **g)
        for u in leaders
        for g in D.gaps(run.planned[u], res.pod, pod_planned, grid, fxy, fagl, lane)
    ]
    per_uav = []
    for u in run.uavs:
        mine = [k for k, v in enumerate(uav_of) if v == u]
        plan_t = np.asarray(run.planned[u].t)
        entry = {
            "uav": u,
            "files": [str(logs[k].path) for k in mine],
            "planned_duration_s": float(plan_t[-1] - plan_t[0]) if len(plan_t) else 0.0,
        }
        if not mine:
            per_uav.append(dict(entry, flown=False, pos=0.0, planned_share_flown=0.0, partial=True))
            continue
        pieces = [tr for tr in tracks if tr.uav == u]
        on = [np.asarray(tr.phase) != GROUND for tr in pieces]
        xy = np.concatenate([np.asarray(tr.xyz)[m, :2] for tr, m in zip(pieces, on)])
        agl = np.concatenate([np.asarray(tr.agl)[m] for tr, m in zip(pieces, on)])
        share = D.track_share_near(run.planned[u], xy, 0.5 * lane)
        entry.update(
            flown=True,
            sources=sorted({logs[k].source for k in mine}),
            rows=int(sum(len(logs[k].t_s) for k in mine)),
            rows_searching=int(len(xy)),
            pieces=len(pieces),
            duration_s=float(sum(logs[k].t_s[-1] - logs[k].t_s[0] for k in mine)),
            planned_share_flown=share,
            partial=bool(share < PARTIAL_SHARE),
            median_agl_m=float(np.median(agl)) if len(agl) else None,
            epoch_s=[logs[k].epoch_s for k in mine],
            pos=res.found_per_uav.get(u, 0.0),
        )
        per_uav.append(entry)
    short = [f"{p['uav']} {100 * p['planned_share_flown']:.0f}%" for p in per_uav if p["partial"]]
    if short:
        log.warning(
            "partial logs (share of the planned track flown): %s; update.json says so", ", ".join(short)
        )
    zones = (
        [
            dict(z, planned_pos=float((prob[labels == z["label"]] * pod_planned[labels == z["label"]]).sum()))
            for z in res.zones
        ]
        if labels is not None
        else []
    )
    prev_total = None if source is None else _fraction(source.get("pos_total"))
    total = res.found if prev_total is None else 1.0 - (1.0 - float(prev_total)) * (1.0 - res.found)
    cell_km2 = grid.cell_area / 1e6
    summary = {
        "mission": mission.name,
        "mission_file": str(mission.source) if mission.source else None,
        "run_dir": str(run.run_dir),
        "from": str(Path(rundir).resolve()),
        "crs": grid.crs,
        "grid": {"nx": grid.nx, "ny": grid.ny, "cell_m": grid.cell, "x0": grid.x0, "y0": grid.y0},
        "sensor": type(sensor).__name__,
        "uavs": list(run.uavs),
        "pos": res.found,
        "found_mass": res.found,
        "pos_planned": found_planned,
        "pos_total": total,
        "poa_outside_grid": res.poa_outside_grid,
        "posterior_outside_grid": res.posterior_outside_grid,
        "posterior_mass_on_grid": float(res.posterior.sum()),
        "searched_km2": {
            "pod_ge_0_5": float((res.pod >= 0.5).sum() * cell_km2),
            "pod_ge_0_9": float((res.pod >= 0.9).sum() * cell_km2),
        },
        "per_uav": per_uav,
        "zones": zones,
        "gaps": [dict(g, **_lonlat_ends(terrain, g)) for g in holes],
        "partial": any(p.get("partial") for p in per_uav),
        "pos_curve": {"t_s": [round(float(t), 3) for t in res.pos_t_s], "pos": [float(p) for p in res.pos]},
        "previous": source and {k: source.get(k) for k in ("from", "pos", "pos_total")},
    }
    return Update(mission=mission, run=run, terrain=terrain, result=res, summary=summary)


def _lonlat_ends(terrain, g: dict) -> dict:
    lon, lat = terrain.to_lonlat(
        np.array([g["xy_start"][0], g["xy_end"][0]]), np.array([g["xy_start"][1], g["xy_end"][1]])
    )
    return {
        "lonlat_start": [round(float(lon[0]), 7), round(float(lat[0]), 7)],
        "lonlat_end": [round(float(lon[1]), 7), round(float(lat[1]), 7)],
    }


def next_mission(mission: Mission, out_dir: Path, *, uavs: int | None = None) -> str:
    """The next mission's YAML: the mission's own file with ``probability.raster: posterior.tif``
    (its other probability keys but the input's kind kept), every file path rewritten relative to
    ``out_dir`` (where the YAML goes) and ``output.dir: next``; launch, teams and the rest as they
    were. ``uavs``: the UAVs left (a lost UAV, a battery short): the formation keeps the leader and
    the first ``uavs - 1`` followers' slots (``shape: custom``, or ``leader-only`` for one)."""
    import yaml

    if mission.source is None:
        raise MissionError("the mission was not read from a file: no next mission can be written", "mission")
    src = Path(mission.source)
    raw = yaml.safe_load(src.read_text(encoding="utf-8"))
    base = src.parent
    out_dir = Path(out_dir).resolve()

    def rel(p):
        q = Path(os.path.expanduser(str(p)))
        full = q if q.is_absolute() else base / q
        return os.path.relpath(os.path.normpath(str(full)), out_dir)

    terrain = raw.get("terrain") or {}
    if terrain.get("dem") is not None:
        d = terrain["dem"]
        terrain["dem"] = [rel(x) for x in d] if isinstance(d, list) else rel(d)
    air = raw.get("airspace") or {}
    for k in ("no_fly", "obstacles"):
        if air.get(k) is not None:
            air[k] = rel(air[k])
    prob = dict(raw.get("probability") or {})
    for k in ("raster", "gaussians", "samples", "crs"):
        prob.pop(k, None)
    raw["probability"] = {"raster": "posterior.tif", **prob}
    out = dict(raw.get("output") or {})
    out["dir"] = NEXT_OUTPUT_DIR
    raw["output"] = out
    if uavs is not None:
        have = 1 + len(mission.offsets)
        if not 1 <= uavs < have:
            raise MissionError(
                f"--uavs {uavs}: the formation has {have} UAVs; give 1 to {have - 1}", "--uavs"
            )
        form = dict(raw.get("formation") or {})
        if uavs == 1:
            form["shape"] = "leader-only"
            form.pop("offsets_m", None)
        else:
            form["shape"] = "custom"
            form["offsets_m"] = [[float(v) for v in o] for o in mission.offsets[: uavs - 1]]
        raw["formation"] = form
    head = (
        f"# The next search of {mission.name}: written by `fm2plan update` from {src.name}, its probability\n"
        "# the posterior after the flights debriefed in update.json. `fm2plan run mission.yaml` plans it.\n"
    )
    return head + yaml.safe_dump(raw, sort_keys=False, allow_unicode=True)


def default_out(rundir) -> Path:
    """The update's folder when ``--out`` is not given: ``RUNDIR/update``."""
    return Path(rundir) / "update"


def write_update(upd: Update, out_dir, *, overwrite: bool = False, uavs: int | None = None) -> list[Path]:
    """Write ``posterior.tif``, ``pod.tif``, ``update.json`` and ``mission.yaml`` into ``out_dir``
    together (nothing is written when any of them fails; an existing file is replaced only with
    ``overwrite``); ``uavs``: the next mission's formation size (:func:`next_mission`)."""
    from fm2plan.io import geojson
    from fm2plan.io.rasters import write_grid_tif
    from fm2plan.io.staging import check_writable, commit, staged_folder

    out_dir = Path(out_dir)
    check_writable([out_dir / n for n in FILES], overwrite=overwrite)
    text = next_mission(upd.mission, out_dir, uavs=uavs)
    made = []
    d = out_dir.absolute()
    while not d.exists() and d != d.parent:
        made.append(d)
        d = d.parent
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        grid = upd.terrain.grid
        with staged_folder(out_dir) as stage:
            per_km2 = upd.result.posterior / (grid.cell_area / 1e6)
            write_grid_tif(
                stage / "posterior.tif", per_km2, grid, description="posterior probability", unit="1/km2"
            )
            write_grid_tif(
                stage / "pod.tif",
                upd.result.pod,
                grid,
                description="probability of detection of the flights",
                unit="1",
            )
            (stage / UPDATE_FILE).write_text(geojson.dumps(upd.summary, indent=2), encoding="utf-8")
            (stage / "mission.yaml").write_text(text, encoding="utf-8")
            if not overwrite:
                check_writable([out_dir / n for n in FILES], overwrite=False)
            return commit(stage, out_dir, FILES)
    except BaseException as e:
        for m in made:  # a failed update leaves no folder it made
            try:
                m.rmdir()
            except OSError:
                break
        if isinstance(e, OSError):
            raise OutputError(f"cannot write the update: {e}", str(out_dir)) from None
        raise
