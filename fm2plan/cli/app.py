"""Typer application and the error boundary: library errors -> one line on stderr, exit 1."""

from __future__ import annotations

import sys

import typer
from typer.core import TyperGroup

from fm2plan.errors import Fm2planError

_state = {"debug": False}


class _Fm2planGroup(TyperGroup):
    """The error boundary: a library error becomes one line on stderr and exit code 1."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except Fm2planError as e:
            if _state["debug"]:
                raise
            typer.echo(f"error: {e}", err=True)
            ctx.exit(1)


app = typer.Typer(
    cls=_Fm2planGroup,
    name="fm2plan",
    help="Plan search-and-rescue coverage flights for UAV formations over real terrain (FM²).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        from fm2plan import __version__

        typer.echo(f"fm2plan {__version__}")
        raise typer.Exit()


@app.callback()
def _root(debug: bool = typer.Option(False, "--debug", help="Show tracebacks on errors."),
          version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")):
    _state["debug"] = debug


@app.command()
def validate(
    mission: str = typer.Argument(..., help="Mission YAML file."),
    print_output_dir: bool = typer.Option(False, "--print-output-dir",
                                          help="Print only the resolved output folder."),
):
    """Check a mission file and print a summary (exit 1 with the field named if it is invalid)."""
    from fm2plan.mission import load_mission

    m = load_mission(mission)
    if print_output_dir:
        typer.echo(str(m.output.dir))
        return
    src = m.terrain.dem if m.terrain.dem is not None else f"flat {m.terrain.flat:g} m"
    typer.echo(f"mission {m.name}: ok")
    typer.echo(f"  terrain: {src}, cell {m.terrain.cell_m:g} m, z cell {m.terrain.cell_z_m:g} m")
    if m.terrain.dem is not None:
        from fm2plan.inputs.units import dem_vertical_unit

        unit = dem_vertical_unit(m.terrain.dem)        # the header only: no band is read
        unit = "metres" if unit == "metre" else f"{unit} (converted to metres)"
    else:
        unit = "metres (flat)"
    sea = m.terrain.sea_level_m
    sea = "off" if sea is None else f"{sea:g} m"
    typer.echo(f"  heights: {unit}, sea level {sea}")
    typer.echo(f"  lane: {m.lane_m:.1f} m, flight {m.flight.height_agl_m:g} m AGL")
    typer.echo(f"  formation: {m.formation.shape} ({len(m.offsets)} followers)")
    typer.echo(f"  output: {m.output.dir}")


# the subcommands register themselves on `app` (imports are light: typer only)
from fm2plan.cli import run as _run  # noqa: E402,F401
from fm2plan.cli import stages as _stages  # noqa: E402,F401
from fm2plan.cli import view as _view  # noqa: E402,F401


def main() -> None:
    """Console-script entry point: usage errors exit 2 (click), library errors exit 1."""
    from fm2plan.runtime.threads import one_blas_thread

    one_blas_thread()          # before any command imports NumPy
    try:
        app()
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        sys.exit(130)
