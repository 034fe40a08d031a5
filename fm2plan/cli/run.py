"""``fm2plan run``: every stage, every output file; ``fm2plan batch``: many missions."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from fm2plan.cli import options as opt
from fm2plan.cli.group import app, untouched

WORKERS = typer.Option(
    None,
    "--workers",
    min=1,
    metavar="N",
    help="Processes planning teams (or missions) at once (default: the CPU count).",
)
SCHEDULER = typer.Option(
    None,
    "--scheduler",
    metavar="URL",
    envvar="FM2PLAN_SCHEDULER",
    help="Address of a Dask distributed scheduler to plan on "
    "(tcp://host:8786; needs pip install 'fm2plan\\[dask]').",
)


@app.command()
def run(
    mission: str = opt.MISSION,
    out: Path = typer.Option(None, "--out", metavar="DIR", help="Output folder (default: output.dir)."),
    workers: int = WORKERS,
    scheduler: str = SCHEDULER,
    overwrite: bool = opt.OVERWRITE,
    verbose: bool = opt.VERBOSE,
    quiet: bool = opt.QUIET,
):
    """Plan the whole mission: fit, skeleton, zigzag, smooth, formation; write all outputs."""
    opt.setup_logging(verbose, quiet)
    from fm2plan.mission import load_mission

    m = load_mission(mission)
    out_dir = Path(out) if out is not None else m.output.dir
    untouched(opt.left_as_it_was(out_dir))
    if m.teams:
        written, timings = _run_teams(
            m, out_dir, workers=workers, scheduler=scheduler, overwrite=overwrite, quiet=quiet
        )
    else:
        written, timings = _run_one(m, out_dir, scheduler=scheduler, overwrite=overwrite, quiet=quiet)
    untouched(None)
    if verbose:
        for stage, seconds in timings.items():
            typer.echo(f"  {stage:<10} {seconds:7.2f} s", err=True)
    if not quiet:
        typer.echo(f"wrote {len(written)} files to {out_dir}", err=True)
    sys.stdout.flush()


def _run_one(m, out_dir: Path, *, scheduler, overwrite: bool, quiet: bool):
    from fm2plan.io import outputs
    from fm2plan.plan import team as pipeline

    if scheduler:  # one team: nothing to distribute, but a bad address is an error
        from fm2plan.runtime.dask import connect

        connect(scheduler).close()
    names = outputs.planned_files(m)
    if out_dir.is_dir():  # an earlier run's sortie plans are the user's files too
        names += [p.name for p in outputs.stale_sortie_plans(m, out_dir, names)]
    from fm2plan.io.staging import new_folders, remove_folders

    made = new_folders(out_dir)
    outputs.check_outputs(out_dir, names, overwrite=overwrite)  # creates the folder
    progress = opt.Progress(pipeline.STAGES + ("outputs",), quiet=quiet)
    # the figures' process warms matplotlib up on the other core while this one plans
    figures = None
    try:
        if "png" in m.output.formats:
            from fm2plan.io import figures as F

            figures = F.start()
        result = pipeline.run(m, progress=progress)
        progress("outputs")
        written = outputs.write_outputs(m, result, out_dir, overwrite=overwrite, figures=figures)
    except BaseException:
        if figures is not None:
            figures.close()
        remove_folders(made)  # a run that failed leaves no folder it made (nothing is in them)
        raise
    if figures is not None:
        figures.close()
    progress.done()
    return written, result.timings_s


def _run_teams(m, out_dir: Path, *, workers, scheduler, overwrite: bool, quiet: bool):
    from fm2plan.io import team_outputs
    from fm2plan.io.staging import remove_folders
    from fm2plan.plan.teams import plan_teams
    from fm2plan.runtime.dask import connect

    client = connect(scheduler) if scheduler else None  # fail fast, before any planning
    made = team_outputs.folders_made(m, out_dir)
    try:
        try:
            team_outputs.check(m, out_dir, overwrite=overwrite)
            progress = opt.Progress(("fit", "sectors", "teams", "deconflict", "outputs"), quiet=quiet)
            tr = plan_teams(m, workers=workers, scheduler=client, progress=progress)
        finally:
            if client is not None:
                client.close()
        progress("outputs")
        written = team_outputs.write(m, tr, out_dir, overwrite=overwrite)
    except BaseException:
        remove_folders(made)  # a run that failed leaves no folder it made
        raise
    progress.done()
    return written, tr.timings_s


@app.command()
def batch(
    missions: list[str] = typer.Argument(..., help="Mission YAML files.", metavar="MISSION..."),
    out: Path = typer.Option(
        None,
        "--out",
        metavar="DIR",
        help="Folder of the outputs, one sub-folder per mission (default: each mission's output.dir).",
    ),
    workers: int = WORKERS,
    scheduler: str = SCHEDULER,
    overwrite: bool = opt.OVERWRITE,
    quiet: bool = opt.QUIET,
):
    """Plan many missions (what-if studies); one summary line each, a failing one does not stop the rest.

    Serially, in worker processes or on a Dask cluster."""
    opt.setup_logging(False, True)
    from fm2plan.plan.batch import plan_batch, summary_table

    untouched("by the missions in progress; each mission's folder is written whole or not at all")

    rows = plan_batch(missions, out=out, workers=workers, scheduler=scheduler, overwrite=overwrite)
    typer.echo(summary_table(rows))
    sys.stdout.flush()
    if any(r["status"] != "ok" for r in rows):
        raise typer.Exit(1)
