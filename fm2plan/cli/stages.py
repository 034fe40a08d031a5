"""Stage subcommands: each reads the previous stage's output (file or ``-``) and writes its own.

Without the ``--mixture``/``--skeleton``/... option a subcommand computes the earlier stages itself,
so ``fm2plan zigzag m.yaml`` and ``fm2plan fit m.yaml | fm2plan skeleton m.yaml --mixture - |
fm2plan zigzag m.yaml --skeleton -`` print the same path.
"""

from __future__ import annotations

import sys

import typer

from fm2plan.cli import options as opt
from fm2plan.cli.group import app, untouched


def _read(source: str, what: str) -> tuple[str, str]:
    from fm2plan.errors import InputError

    if source == "-":
        text = sys.stdin.read()
        if not text.strip():
            raise InputError(f"no {what} on standard input", "-")
        return text, "<stdin>"
    try:
        with open(source, encoding="utf-8") as f:
            return f.read(), source
    except FileNotFoundError:
        raise InputError(f"{what} file not found", source) from None
    except OSError as e:
        raise InputError(f"cannot read {what} file: {e.strerror}", source) from None


# per stage: (its input option's stage file loader, what the file holds, the function that runs it
# on that value) and the dumper of its own output
_UPSTREAM = {
    "skeleton": ("load_mixture", "mixture", "skeleton_stage"),
    "zigzag": ("load_zones", "skeleton", "zigzag_stage"),
    "smooth": ("load_path2d", "zigzag", "smooth_stage"),
    "formation": ("load_path3d", "leader", "formation_stage"),
}
_DUMP = {
    "fit": "dump_mixture",
    "skeleton": "dump_zones",
    "zigzag": "dump_path2d",
    "smooth": "dump_path3d",
    "formation": "dump_formation",
}
_VALUE = {
    "fit": "mixture",
    "skeleton": "zones",
    "zigzag": "zigzag",
    "smooth": "leader",
    "formation": "formation",
}


def _stage(
    mission_path: str,
    upstream: str | None,
    until: str,
    verbose: bool,
    quiet: bool,
    output: str,
    overwrite: bool,
):
    """Shared body: load the mission and inputs, get the upstream value, run one stage, write."""
    opt.setup_logging(verbose, quiet)
    from fm2plan.io import stagefiles as sf
    from fm2plan.io.staging import check_writable
    from fm2plan.mission import load_mission
    from fm2plan.plan import team as pipeline

    m = load_mission(mission_path)
    untouched(opt.left_as_it_was(output))
    if output != "-" and not opt.special_file(output):
        check_writable([output], overwrite=overwrite)
    inputs = pipeline.load_inputs(m)
    if upstream is None:  # compute everything up to here in memory, with run's progress lines
        progress = opt.Progress(pipeline.STAGES[: pipeline.STAGES.index(until) + 1], quiet=quiet)
        value = getattr(pipeline.run(m, until=until, inputs=inputs, progress=progress), _VALUE[until])
    else:
        load, what, run_one = _UPSTREAM[until]
        text, src = _read(upstream, what)
        # a stage file made for another grid or CRS is refused, not silently reused
        prev = getattr(sf, load)(text, source=src, grid=inputs.grid)
        progress = opt.Progress((until,), quiet=quiet)
        progress(until)
        if until == "formation":  # the long one: its progress within the stage too
            value = pipeline.formation_stage(m, inputs, prev, progress.fraction)
        else:
            value = getattr(pipeline, run_one)(m, inputs, prev)
    progress.done()
    opt.write_output(getattr(sf, _DUMP[until])(value, inputs.terrain), output, overwrite)
    untouched(None)


@app.command()
def fit(
    mission: str = opt.MISSION,
    output: str = opt.OUTPUT,
    overwrite: bool = opt.OVERWRITE,
    verbose: bool = opt.VERBOSE,
    quiet: bool = opt.QUIET,
):
    """Fit a Gaussian mixture to the probability input (mixture JSON)."""
    _stage(mission, None, "fit", verbose, quiet, output, overwrite)


@app.command()
def skeleton(
    mission: str = opt.MISSION,
    mixture: str = typer.Option(None, "--mixture", metavar="FILE", help="Mixture JSON from `fit` (or -)."),
    output: str = opt.OUTPUT,
    overwrite: bool = opt.OVERWRITE,
    verbose: bool = opt.VERBOSE,
    quiet: bool = opt.QUIET,
):
    """Search zones above the probability level and their medial axes (GeoJSON)."""
    _stage(mission, mixture, "skeleton", verbose, quiet, output, overwrite)


@app.command()
def zigzag(
    mission: str = opt.MISSION,
    skeleton: str = typer.Option(None, "--skeleton", metavar="FILE", help="GeoJSON from `skeleton` (or -)."),
    output: str = opt.OUTPUT,
    overwrite: bool = opt.OVERWRITE,
    verbose: bool = opt.VERBOSE,
    quiet: bool = opt.QUIET,
):
    """Lawnmower coverage path across the zones (GeoJSON)."""
    _stage(mission, skeleton, "zigzag", verbose, quiet, output, overwrite)


@app.command()
def smooth(
    mission: str = opt.MISSION,
    zigzag: str = typer.Option(None, "--zigzag", metavar="FILE", help="GeoJSON from `zigzag` (or -)."),
    output: str = opt.OUTPUT,
    overwrite: bool = opt.OVERWRITE,
    verbose: bool = opt.VERBOSE,
    quiet: bool = opt.QUIET,
):
    """Lift the zigzag over the terrain and smooth it with FM² in a 3D tube (GeoJSON)."""
    _stage(mission, zigzag, "smooth", verbose, quiet, output, overwrite)


@app.command()
def formation(
    mission: str = opt.MISSION,
    leader: str = typer.Option(None, "--leader", metavar="FILE", help="GeoJSON from `smooth` (or -)."),
    output: str = opt.OUTPUT,
    overwrite: bool = opt.OVERWRITE,
    verbose: bool = opt.VERBOSE,
    quiet: bool = opt.QUIET,
):
    """Plan the followers cycle by cycle with FM² (GeoJSON trajectories)."""
    _stage(mission, leader, "formation", verbose, quiet, output, overwrite)
