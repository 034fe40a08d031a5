"""``fm2plan update``: the posterior from what was flown, and the next mission from it."""

from __future__ import annotations

from pathlib import Path

import typer

from fm2plan.cli import options as opt
from fm2plan.cli.group import app


@app.command()
def update(
    mission: str = opt.MISSION,
    rundir: Path = typer.Argument(
        ..., help="The run's output folder (or an earlier update's).", metavar="RUNDIR"
    ),
    more: list[Path] = typer.Argument(None, help="More flown logs, given after the first.", metavar="FILE"),
    flown: list[Path] = typer.Option(
        None,
        "--flown",
        help="A flown log (a CSV of rows, GPX, .tlog, .bin, .ulg), one per UAV or sortie; more may follow.",
        metavar="FILE",
    ),
    as_: list[str] = typer.Option(
        None, "--as", help="The UAV of each flown log, in order (default: the file's name).", metavar="UAV"
    ),
    out: Path = typer.Option(None, "--out", help="Output folder (default: RUNDIR/update).", metavar="DIR"),
    uavs: int = typer.Option(
        None,
        "--uavs",
        min=1,
        help="UAVs left for the next mission: the leader and the first N-1 followers' slots.",
        metavar="N",
    ),
    overwrite: bool = opt.OVERWRITE,
    verbose: bool = opt.VERBOSE,
    quiet: bool = opt.QUIET,
):
    """Debrief flown logs: POD of what was flown, the posterior (posterior.tif), POS and gaps
    (update.json) and the next mission on the posterior (mission.yaml)."""
    opt.setup_logging(verbose, quiet)
    from fm2plan.mission import load_mission
    from fm2plan.plan.update import default_out, write_update
    from fm2plan.plan.update import update as debrief

    files = list(flown or []) + list(more or [])
    if not files:
        raise typer.BadParameter("give at least one flown log", param_hint="--flown")
    m = load_mission(mission)
    out_dir = Path(out) if out is not None else default_out(rundir)
    if uavs is not None:  # a bad --uavs before any work
        from fm2plan.plan.update import next_mission

        next_mission(m, out_dir, uavs=uavs)
    if not overwrite:  # fail before any work when the outputs exist
        from fm2plan.io.staging import check_writable
        from fm2plan.plan.update import FILES

        check_writable([out_dir / n for n in FILES], overwrite=False)
    upd = debrief(m, rundir, files, list(as_ or []))
    write_update(upd, out_dir, overwrite=overwrite, uavs=uavs)
    s = upd.summary
    if not quiet:
        typer.echo(
            f"POS of the flights {s['pos']:.3f} (planned {s['pos_planned']:.3f}), {len(s['gaps'])} gaps; "
            f"wrote {out_dir}/posterior.tif, update.json, mission.yaml",
            err=True,
        )
