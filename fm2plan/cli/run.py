"""``fm2plan run``: every stage, every output file."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from . import options as opt
from .app import app


@app.command()
def run(mission: str = opt.MISSION,
        out: Path = typer.Option(None, "--out", help="Output folder (default: output.dir)."),
        overwrite: bool = opt.OVERWRITE, verbose: bool = opt.VERBOSE, quiet: bool = opt.QUIET):
    """Plan the whole mission: fit, skeleton, zigzag, smooth, formation; write all outputs."""
    opt.setup_logging(verbose, quiet)
    from ..mission import load_mission

    m = load_mission(mission)
    from .. import pipeline
    from ..io import outputs

    out_dir = Path(out) if out is not None else m.output.dir
    names = outputs.planned_files(m)
    if out_dir.is_dir():      # an earlier run's sortie plans are the user's files too
        names += [p.name for p in outputs.stale_sortie_plans(m, out_dir, names)]
    outputs.check_outputs(out_dir, names, overwrite=overwrite)
    progress = opt.Progress(pipeline.STAGES + ("outputs",), quiet=quiet)
    result = pipeline.run(m, progress=progress)
    progress("outputs")
    written = outputs.write_outputs(m, result, out_dir, overwrite=overwrite)
    progress.done()
    if verbose:
        for stage, seconds in result.timings_s.items():
            typer.echo(f"  {stage:<10} {seconds:7.2f} s", err=True)
    if not quiet:
        typer.echo(f"wrote {len(written)} files to {out_dir}", err=True)
    sys.stdout.flush()
