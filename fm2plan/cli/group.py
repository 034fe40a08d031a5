"""The Typer application the commands register on, and the error boundary: library errors ->
one line on stderr, exit 1. It imports no command (:mod:`fm2plan.cli.app` gathers them), so
no import cycle forms."""

from __future__ import annotations

import typer
from typer.core import TyperGroup

from fm2plan.errors import Fm2planError

_state = {"debug": False}


class _Fm2planGroup(TyperGroup):
    """The error boundary: a library error becomes one line on stderr and exit code 1. The
    root's ``--debug`` is taken anywhere on the line (``fm2plan validate m.yaml --debug``), as
    git takes its own options, up to a ``--``."""

    def parse_args(self, ctx, args):
        end = args.index("--") if "--" in args else len(args)
        if "--debug" in args[:end]:
            head = [a for a in args[:end] if a != "--debug"]
            args = ["--debug", *head, *args[end:]]
        return super().parse_args(ctx, args)

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except Fm2planError as e:
            if _state["debug"]:
                raise
            typer.echo(f"error: {e}", err=True)
            ctx.exit(1)
        finally:
            from fm2plan.cli.options import repeated_warnings

            repeated_warnings()  # each warning said once: the repeats' counts, at the end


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
def _root(
    debug: bool = typer.Option(
        False, "--debug", help="Show tracebacks on errors (anywhere on the line: fm2plan run m.yaml --debug)."
    ),
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
):
    _state["debug"] = debug
