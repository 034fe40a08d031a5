"""``fm2plan view``: the interactive mission page of a run's output folder."""

from __future__ import annotations

from pathlib import Path

import typer

from fm2plan.cli import options as opt
from fm2plan.cli.group import app, untouched


@app.command()
def view(
    outdir: Path = typer.Argument(..., help="Output folder of `fm2plan run`.", metavar="OUTDIR"),
    output: str = typer.Option(
        None,
        "--output",
        "-o",
        metavar="FILE",
        help="Page to write (default OUTDIR/mission.html; - for stdout).",
    ),
    overwrite: bool = opt.OVERWRITE,
    verbose: bool = opt.VERBOSE,
    quiet: bool = opt.QUIET,
):
    """Write the interactive mission page (one HTML file, works offline) from an output folder."""
    opt.setup_logging(verbose, quiet)
    from fm2plan.io import viewer
    from fm2plan.io.staging import check_writable

    target = output if output is not None else str(outdir / viewer.HTML_FILE)
    untouched(opt.left_as_it_was(target))
    if target != "-" and not opt.special_file(target):
        check_writable([target], overwrite=overwrite)
    html = viewer.mission_html(viewer.read_run(outdir))
    opt.write_output(html, target, overwrite)
    untouched(None)
    if not quiet and target != "-":
        typer.echo(f"wrote {target} ({len(html.encode()) / 1e6:.1f} MB)", err=True)
