"""The Typer application the commands register on, and the error boundary: library errors ->
one line on stderr, exit 1. It imports no command (:mod:`fm2plan.cli.app` gathers them), so
no import cycle forms."""

from __future__ import annotations

import typer
from typer.core import TyperArgument, TyperCommand, TyperGroup, TyperOption

from fm2plan.errors import Fm2planError

_state = {"debug": False, "untouched": None}


def untouched(what: str | None) -> None:
    """Say what an interrupt (Ctrl-C) now leaves as it was, for the one line the CLI prints then:
    ``interrupted: nothing written (<what>)``; ``None`` once the outputs are written."""
    _state["untouched"] = what


class _Option(TyperOption):
    """An option as rio's and git's help show it: a flag alone (``--overwrite``), a value with
    its metavar in upper case (``--out DIR``), never a type in angle brackets (``<bool>``)."""

    def display_type_rich(self, ctx):
        if self.is_flag or self.count:
            return None
        return self.metavar if self.metavar is not None else self.name.upper()


class _Argument(TyperArgument):
    """A positional as rio's help shows it: its metavar in upper case, bare when required
    (``MISSION``), in brackets when not; no type column."""

    def display_type_rich(self, ctx):
        return None

    def _usage_display_name(self) -> str:
        name = self.display_name_raw
        name = name if self.required else f"[{name}]"
        return name + ("..." if self.nargs != 1 and not name.endswith("...") else "")


class _PlainHelp:
    """Help pages without Typer's type labels: each parameter (and the help option) shown by
    :class:`_Option` / :class:`_Argument`; a positional's name is upper case."""

    def get_params(self, ctx):
        params = super().get_params(ctx)
        for p in params:
            if type(p) is TyperOption:
                p.__class__ = _Option
            elif type(p) is TyperArgument:
                p.__class__ = _Argument
                if p.metavar is None:
                    p.metavar = p.name.upper()
        return params


class Command(_PlainHelp, TyperCommand):
    """Every subcommand's class (its help as :class:`_PlainHelp` shows it)."""


class _Fm2planGroup(_PlainHelp, TyperGroup):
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
        _state["untouched"] = "no output begun"
        try:
            return super().invoke(ctx)
        except Fm2planError as e:
            if _state["debug"]:
                raise
            typer.echo(f"error: {e}", err=True)
            ctx.exit(1)
        except OSError as e:  # a write no seam turned into one line: a full disk, a quota
            import errno

            if _state["debug"] or e.errno not in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG):
                raise
            from fm2plan.io.staging import write_error

            typer.echo(f"error: {write_error(e, 'the outputs')}", err=True)
            ctx.exit(1)
        except KeyboardInterrupt:
            if _state["debug"]:
                raise
            what = _state["untouched"]
            typer.echo("interrupted" if what is None else f"interrupted: nothing written ({what})", err=True)
            ctx.exit(130)
        finally:
            from fm2plan.cli.options import repeated_warnings

            repeated_warnings()  # each warning said once: the repeats' counts, at the end


class _App(typer.Typer):
    """The application: its commands are :class:`Command` unless told otherwise."""

    def command(self, *args, cls=None, **kwargs):
        return super().command(*args, cls=cls or Command, **kwargs)


app = _App(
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
