"""The ``fm2plan`` application: the commands gathered on :data:`fm2plan.cli.group.app` (each
registers itself when imported; imports are light: typer only), and the console-script entry
point."""

from __future__ import annotations

import sys

import typer

from fm2plan.cli import run as _run  # noqa: F401
from fm2plan.cli import stages as _stages  # noqa: F401
from fm2plan.cli import update as _update  # noqa: F401

# in the order `fm2plan --help` lists them
from fm2plan.cli import validate as _validate  # noqa: F401,I001

# isort: split
from fm2plan.cli import schema as _schema  # noqa: F401

# isort: split
from fm2plan.cli import view as _view  # noqa: F401
from fm2plan.cli.group import app

__all__ = ["app", "main"]


def main() -> None:
    """Console-script entry point: usage errors exit 2 (click), library errors exit 1."""
    from fm2plan.runtime.threads import one_blas_thread

    one_blas_thread()  # before any command imports NumPy
    try:
        app()
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        sys.exit(130)
