"""Stage subcommands: each reads the previous stage's output (file or ``-``) and writes its own.

Without the ``--mixture``/``--skeleton``/... option a subcommand computes the earlier stages itself,
so ``fm2plan zigzag m.yaml`` and ``fm2plan fit m.yaml | fm2plan skeleton m.yaml --mixture - |
fm2plan zigzag m.yaml --skeleton -`` print the same path.
"""

from __future__ import annotations

import sys

import typer

from . import options as opt
from .app import app


def _read(source: str, what: str) -> tuple[str, str]:
    from ..errors import InputError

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


def _write(text: str, output: str, overwrite: bool) -> None:
    if output == "-":
        sys.stdout.write(text)
        if not text.endswith("\n"):
            sys.stdout.write("\n")
        sys.stdout.flush()
        return
    from ..io.atomic import write_text

    write_text(output, text if text.endswith("\n") else text + "\n", overwrite=overwrite)


def _stage(mission_path: str, upstream: str | None, until: str, verbose: bool, quiet: bool,
           output: str, overwrite: bool):
    """Shared body: load the mission and inputs, get the upstream value, run one stage, write."""
    opt.setup_logging(verbose, quiet)
    from .. import pipeline
    from ..io import stagefiles as sf
    from ..io.atomic import check_writable
    from ..mission import load_mission

    m = load_mission(mission_path)
    if output != "-":
        check_writable([output], overwrite=overwrite)
    inputs = pipeline.load_inputs(m)
    t = inputs.terrain
    order = pipeline.STAGES
    i = order.index(until)
    if upstream is None:
        # compute everything up to here in memory
        if i == 0:
            value = pipeline.fit_stage(m, inputs)
        else:
            res = pipeline.run(m, until=until)
            value = {"fit": res.mixture, "skeleton": res.zones, "zigzag": res.zigzag,
                     "smooth": res.leader, "formation": res.formation}[until]
    else:
        loaders = {"skeleton": (sf.load_mixture, "mixture"), "zigzag": (sf.load_zones, "skeleton"),
                   "smooth": (sf.load_path2d, "zigzag"), "formation": (sf.load_path3d, "leader")}
        load, what = loaders[until]
        text, src = _read(upstream, what)
        prev = load(text, source=src)
        run_one = {"skeleton": pipeline.skeleton_stage, "zigzag": pipeline.zigzag_stage,
                   "smooth": pipeline.smooth_stage, "formation": pipeline.formation_stage}[until]
        value = run_one(m, inputs, prev)
    dump = {"fit": sf.dump_mixture, "skeleton": sf.dump_zones, "zigzag": sf.dump_path2d,
            "smooth": sf.dump_path3d, "formation": sf.dump_formation}[until]
    _write(dump(value, t), output, overwrite)


@app.command()
def fit(mission: str = opt.MISSION, output: str = opt.OUTPUT, overwrite: bool = opt.OVERWRITE,
        verbose: bool = opt.VERBOSE, quiet: bool = opt.QUIET):
    """Fit a Gaussian mixture to the probability input (mixture JSON)."""
    _stage(mission, None, "fit", verbose, quiet, output, overwrite)


@app.command()
def skeleton(mission: str = opt.MISSION,
             mixture: str = typer.Option(None, "--mixture", help="Mixture JSON from `fit` (or -)."),
             output: str = opt.OUTPUT, overwrite: bool = opt.OVERWRITE,
             verbose: bool = opt.VERBOSE, quiet: bool = opt.QUIET):
    """Search zones above the probability level and their medial axes (GeoJSON)."""
    _stage(mission, mixture, "skeleton", verbose, quiet, output, overwrite)


@app.command()
def zigzag(mission: str = opt.MISSION,
           skeleton: str = typer.Option(None, "--skeleton", help="GeoJSON from `skeleton` (or -)."),
           output: str = opt.OUTPUT, overwrite: bool = opt.OVERWRITE,
           verbose: bool = opt.VERBOSE, quiet: bool = opt.QUIET):
    """Lawnmower coverage path across the zones (GeoJSON)."""
    _stage(mission, skeleton, "zigzag", verbose, quiet, output, overwrite)


@app.command()
def smooth(mission: str = opt.MISSION,
           zigzag: str = typer.Option(None, "--zigzag", help="GeoJSON from `zigzag` (or -)."),
           output: str = opt.OUTPUT, overwrite: bool = opt.OVERWRITE,
           verbose: bool = opt.VERBOSE, quiet: bool = opt.QUIET):
    """Lift the zigzag over the terrain and smooth it with FM² in a 3D tube (GeoJSON)."""
    _stage(mission, zigzag, "smooth", verbose, quiet, output, overwrite)


@app.command()
def formation(mission: str = opt.MISSION,
              leader: str = typer.Option(None, "--leader", help="GeoJSON from `smooth` (or -)."),
              output: str = opt.OUTPUT, overwrite: bool = opt.OVERWRITE,
              verbose: bool = opt.VERBOSE, quiet: bool = opt.QUIET):
    """Plan the followers cycle by cycle with FM² (GeoJSON trajectories)."""
    _stage(mission, leader, "formation", verbose, quiet, output, overwrite)
