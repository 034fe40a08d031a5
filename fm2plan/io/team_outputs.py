"""The output set of a several-team run: one folder per team, and the whole operation on top.

``<out>/team-<k>/`` holds every file of a one-team run (:mod:`fm2plan.io.outputs`) for team k's
own mission. The top level holds ``mission.geojson`` (the zones, every team's sector as
``kind: sector`` with ``team``, ``poa``, ``estimated_s``, and every team's zigzag and
trajectories with a ``team`` property), ``report.json`` (``teams`` and the totals) and
``mission.png`` (sectors and tracks coloured by team), with the kml format ``mission.kml``
(:mod:`fm2plan.io.kml`: the zones, the sectors, every team's tracks). As for one team, nothing is written when
any output exists without ``overwrite``, and each folder is written all at once.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fm2plan.coverage.sensors import lane_spacing_of
from fm2plan.io import formats, outputs
from fm2plan.io.staging import commit, new_folders, staged_folder, transaction, writing
from fm2plan.mission import Mission

TOP = ("mission.geojson", "report.json", "mission.png")
ETA_TIMES = 200  # samples of the teams' POS(t) for their η in the operation's report
HTML = formats.BY_NAME["html"].files  # with the html format: the whole operation's page
KML = formats.BY_NAME["kml"].files  # with the kml format: the whole operation for Google Earth


def top_files(mission: Mission) -> list[str]:
    """The top-level files of a several-team run: :data:`TOP`, the KML with the kml format and
    the page with the html format."""
    fm = mission.output.formats
    return list(TOP) + (list(KML) if "kml" in fm else []) + (list(HTML) if "html" in fm else [])


def team_dirs(mission: Mission, out_dir: Path) -> list[Path]:
    return [Path(out_dir) / f"team-{k + 1}" for k in range(len(mission.teams))]


def check(mission: Mission, out_dir: Path, *, overwrite: bool) -> None:
    """Fail before any work when an output exists (without ``overwrite``)."""
    outputs.check_outputs(out_dir, top_files(mission), overwrite=overwrite)
    for k, d in enumerate(team_dirs(mission, out_dir)):
        m = mission.team_mission(k)
        names = outputs.planned_files(m)
        if d.is_dir():
            names += [p.name for p in outputs.stale_sortie_plans(m, d, names)]
        outputs.check_outputs(d, names, overwrite=overwrite)


def write(mission: Mission, tr, out_dir: Path, *, overwrite: bool) -> list[Path]:
    """Every team's folder, then the top-level files. Returns the files written."""
    out_dir = Path(out_dir)
    check(mission, out_dir, overwrite=overwrite)
    with transaction(out_dir) as undo:  # the teams and the top level: whole or not at all
        return _write(mission, tr, out_dir, overwrite=overwrite, undo=undo)


def folders_made(mission: Mission, out_dir: Path) -> list[Path]:
    """The folders a several-team run into ``out_dir`` would make (each team's, then the output
    folder's own chain), deepest first: what a failed run removes (:func:`fm2plan.io.staging.
    remove_folders`, each chain as long as its folders are empty)."""
    return [d for t in team_dirs(mission, out_dir) for d in new_folders(t)[:1]] + new_folders(out_dir)


def _write(mission: Mission, tr, out_dir: Path, *, overwrite: bool, undo) -> list[Path]:
    written = []
    for m, r, d in zip(tr.missions, tr.results, team_dirs(mission, out_dir)):
        written += outputs.write_outputs(m, r, d, overwrite=overwrite, undo=undo)
    with writing(out_dir), staged_folder(out_dir) as stage:
        _render_top(mission, tr, stage)
        if "html" in mission.output.formats:  # read back the team folders, as `view`
            from fm2plan.io import viewer

            viewer.save_surface(
                stage / viewer.SURFACE_FILE, viewer.surface_grid(tr.inputs.terrain, tr.results[0].prob)
            )
            (stage / viewer.HTML_FILE).write_text(
                viewer.mission_html(_view_folder(stage, out_dir)), encoding="utf-8"
            )
        written += commit(stage, out_dir, top_files(mission), undo=undo)
    return written


def _view_folder(stage: Path, out_dir: Path):
    """The operation as the viewer reads it: the staged top-level files with the written team
    folders (read where they are)."""
    import json

    from fm2plan.io import viewer

    report = json.loads((stage / "report.json").read_text(encoding="utf-8"))
    links = []
    try:
        for k in range(len(report["teams"])):
            link = stage / f"team-{k + 1}"
            link.symlink_to((out_dir / f"team-{k + 1}").resolve(), target_is_directory=True)
            links.append(link)
        return viewer.read_run(stage)
    finally:
        for link in links:
            link.unlink()


def feature_collection(mission: Mission, tr) -> dict:
    """The whole operation as one RFC 7946 FeatureCollection (module notes)."""
    from fm2plan.io import geojson

    terrain = tr.inputs.terrain
    fc = geojson.mission_feature_collection(
        terrain, zones=tr.zones, name=mission.name, airspace=tr.inputs.airspace
    )
    feats = fc["features"]
    for s, team in zip(tr.sectors, mission.teams):
        for z in s.zones.zones:
            feats.append(
                {
                    "type": "Feature",
                    "geometry": {
                        "type": "Polygon",
                        "coordinates": [geojson.polygon_ring(terrain, z.outline)],
                    },
                    "properties": {
                        "kind": "sector",
                        "team": team.name,
                        "poa": geojson.json_scalar(float(s.poa)),
                        "estimated_s": geojson.json_scalar(round(float(s.estimated_s), 1)),
                        "area_m2": geojson.json_scalar(round(float(s.area_m2), 1)),
                    },
                }
            )
    for r, team in zip(tr.results, mission.teams):
        sub = geojson.mission_feature_collection(terrain, zigzag=r.zigzag, formation=r.formation)
        for f in sub["features"]:
            f["properties"]["team"] = team.name
            feats.append(f)
    fc["properties"]["teams"] = len(mission.teams)
    fc["properties"]["min_separation_m"] = geojson.json_scalar(_min_within(tr))
    return fc


def _min_within(tr) -> float:
    vals = [r.formation.min_separation_m for r in tr.results if np.isfinite(r.formation.min_separation_m)]
    return float(min(vals)) if vals else float("nan")


def report(mission: Mission, tr) -> dict:
    """``teams`` (per team: sector area, POA, estimated and planned duration, delay, POS, sorties)
    and the totals: makespan, POS of every team's tracks, minimum separation within and across
    teams, the balance of the split (estimated and planned). The POS figures are those of the
    teams' own reports: the whole probability input, every pass of every UAV with the mission's
    sensor (:func:`fm2plan.coverage.outcome.evaluate_search`), and ``hidden_by_terrain`` what the
    terrain hides of the probability every swath crosses
    (:func:`fm2plan.coverage.outcome.terrain_shadow`); ``coverage`` keeps the zones' swath
    coverage of the union (``poa``, ``pos``). Under ``coverage.pattern: pos`` each team
    and the operation also get ``search``: η(t) (POS over the definite-range limit of the same
    effort at 25/50/75/100 % of the duration), ``t_half_s`` (to half the final POS), ``t50_s``
    and ``final_pos``, and the operation the spread of the teams' ``t_half_s``."""
    from fm2plan.coverage import detection
    from fm2plan.coverage.outcome import evaluate_search, terrain_shadow
    from fm2plan.coverage.sensors import sensor_for
    from fm2plan.io import report as rp

    g = tr.inputs.grid
    prob = tr.results[0].prob
    prob_in, outside = tr.results[0].input_prob
    sensor = sensor_for(mission)

    def searched(tracks, n_times: int = 2):
        return evaluate_search(
            tracks,
            sensor,
            tr.inputs.terrain,
            prob_in,
            poa_outside_grid=outside,
            height_agl_m=mission.flight.height_agl_m,
            n_times=n_times,
        )

    def found(tracks, n_times: int = 2):
        out, _ = searched(tracks, n_times)
        return out if n_times > 2 else out.final_pos

    def rate(tracks) -> dict:
        """η(t) at the shares of the duration, the time to half the final POS, the final POS."""
        out = found(tracks, ETA_TIMES)
        o = out.summary()
        half = out.time_to(0.5 * out.final_pos) if out.final_pos > 0 else None
        return {"eta": o["eta"], "t_half_s": half, "t50_s": o["t50_s"], "final_pos": o["final_pos"]}

    teams = []
    every = []
    for s, r, team, d in zip(tr.sectors, tr.results, mission.teams, tr.delays_s):
        tracks = r.formation.tracks
        every += [np.asarray(t.xyz)[:, :2] for t in tracks]
        c = detection.swath_coverage(
            [np.asarray(t.xyz)[:, :2] for t in tracks], lane_spacing_of(mission), g, prob, tr.zones.labels
        )
        t0 = float(tracks[0].t[0])
        t1 = max(float(t.t[-1]) for t in tracks)
        teams.append(
            {
                "name": team.name,
                "sector_area_m2": float(s.area_m2),
                "poa": float(s.poa),
                "estimated_s": float(s.estimated_s),
                "start_s": t0,
                "end_s": t1,
                "duration_s": t1 - t0,
                "delay_s": float(d),
                "pos": found(tracks),
                **({"search": rate(tracks)} if mission.coverage.pattern == "pos" else {}),
                "coverage_pos": c["pos"],
                "sorties": len(r.formation.sorties),
                "min_separation_m": r.formation.min_separation_m,
                "uavs": len(tracks),
            }
        )
    alltracks = [t for r in tr.results for t in r.formation.tracks]
    whole, passes = searched(alltracks)
    hidden = terrain_shadow(alltracks, sensor, tr.inputs.terrain, prob_in, passes.pod())
    del passes
    union = detection.swath_coverage(every, lane_spacing_of(mission), g, prob, tr.zones.labels)
    dur = [t["duration_s"] for t in teams]
    est = [t["estimated_s"] for t in teams]
    rep = {
        "name": mission.name,
        "crs": g.crs,
        "teams": teams,
        "makespan_s": max(t["end_s"] for t in teams),
        "pos": whole.final_pos,
        "hidden_by_terrain": hidden,
        "poa_outside_grid": outside,
        "poa": union["poa_area"],
        "coverage": {"poa": union["poa_area"], "pos": union["pos"]},
        "min_separation_within_m": _min_within(tr),
        "min_separation_across_m": tr.min_separation_across_m,
        "balance": {
            "estimated": max(est) / min(est) if min(est) > 0 else None,
            "planned": max(dur) / min(dur) if min(dur) > 0 else None,
        },
        "limits": {"min_separation_m": mission.formation.min_separation_m},
        **({"search": _operation_rate(teams, rate(alltracks))} if mission.coverage.pattern == "pos" else {}),
        "timings_s": {k: round(float(v), 3) for k, v in tr.timings_s.items()},
    }
    return rp.json_clean(rep)


def _operation_rate(teams: list[dict], whole: dict) -> dict:
    """The operation's ``search``: η(t), t50 and final POS of every team's tracks together, and
    the spread of the teams' times to half their own final POS (latest over earliest)."""
    t50 = [t["search"]["t_half_s"] for t in teams]
    ok = [v for v in t50 if v is not None]
    spread = max(ok) / min(ok) if len(ok) == len(t50) and min(ok) > 0 else None
    return {**whole, "teams_t_half_spread": spread}


def _render_top(mission: Mission, tr, stage: Path) -> None:
    from fm2plan.io import geojson

    fc = feature_collection(mission, tr)
    (stage / "mission.geojson").write_text(geojson.dumps(fc), encoding="utf-8")
    if "kml" in mission.output.formats:
        from fm2plan.io import kml

        tracks = [(team.name, t) for r, team in zip(tr.results, mission.teams) for t in r.formation.tracks]
        sites = [
            s
            for k, team in enumerate(mission.teams)
            for s in kml.mission_sites(mission.team_mission(k), team.name)
        ]
        text = kml.mission_kml(tr.inputs.terrain, fc["features"], tracks, name=mission.name, sites=sites)
        (stage / KML[0]).write_text(text, encoding="utf-8")
    del fc
    (stage / "report.json").write_text(geojson.dumps(report(mission, tr), indent=2), encoding="utf-8")
    plot_teams(stage / "mission.png", mission, tr)


def plot_teams(path_png, mission: Mission, tr) -> None:
    """``mission.png`` of the whole operation: :func:`teams_figure` written to ``path_png``."""
    from fm2plan.io import plots

    plots.save_figure(teams_figure(mission, tr), path_png, True)


def teams_figure(mission: Mission, tr):
    """Sectors filled and tracks drawn in each team's colour over the probability per km², on
    the mission map's base (:func:`fm2plan.io.maps.base_map`: labelled contours, no-fly zones,
    obstacles, graticule, the CRS named), each team's launch site marked in its colour."""
    import matplotlib

    from fm2plan.io import maps, plots
    from fm2plan.io.figures import sites_of

    terrain = tr.inputs.terrain
    g = terrain.grid
    xmin, ymin, xmax, ymax = g.bounds
    fig = plots.new_figure(maps.map_size(g))
    ax = fig.add_subplot(1, 1, 1)
    d = maps.per_km2(tr.results[0].prob, g.cell)
    top = float(np.nanmax(d)) if d.size and np.isfinite(d).any() else 1.0
    im = ax.imshow(
        d.T,
        origin="lower",
        extent=(xmin / 1e3, xmax / 1e3, ymin / 1e3, ymax / 1e3),
        cmap="Greys",
        alpha=0.6,
        vmin=0.0,
        vmax=top if top > 0 else 1.0,
        zorder=0,
    )
    im.set_gid("probability")
    fig.colorbar(im, cax=ax.inset_axes([1.2, 0.0, 0.035, 1.0]), label="probability per km²")
    maps.base_map(
        fig,
        ax,
        terrain,
        airspace=getattr(tr.inputs, "airspace", None),
        contour_color="0.55",
        graticule_color="0.35",
    )
    colours = matplotlib.colormaps["tab10"]
    for k, (s, r, team) in enumerate(zip(tr.sectors, tr.results, mission.teams)):
        c = colours(k % 10)
        for j, z in enumerate(s.zones.zones):
            (patch,) = ax.fill(
                z.outline[:, 0] / 1e3,
                z.outline[:, 1] / 1e3,
                color=c,
                alpha=0.25,
                lw=0,
                label=f"{team.name} sector" if j == 0 else None,
                zorder=2,
            )
            patch.set_gid(f"sector {team.name}")
            ax.plot(z.outline[:, 0] / 1e3, z.outline[:, 1] / 1e3, color=c, lw=1.0, zorder=2)
        for i, t in enumerate(r.formation.tracks):
            ax.plot(
                t.xyz[:, 0] / 1e3,
                t.xyz[:, 1] / 1e3,
                color=c,
                lw=0.6 if i else 0.9,
                label=f"{team.name} ({len(r.formation.tracks)} UAVs)" if i == 0 else None,
                zorder=5,
            )
        site = sites_of(mission.team_mission(k), terrain).get("launch")
        if site is not None:
            (a,) = ax.plot(
                [site[0] / 1e3],
                [site[1] / 1e3],
                ls="none",
                marker="P",
                ms=10,
                mfc=c,
                mec="k",
                zorder=6,
                label=f"{team.name} launch",
            )
            a.set_gid(f"launch {team.name}")
    ax.set_title(f"{mission.name}: {len(mission.teams)} teams")
    maps.map_legend(fig, ax)
    return fig
