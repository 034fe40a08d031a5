"""``fm2plan schema``: the JSON Schema of the mission file, for editors."""

from __future__ import annotations

import typer

from fm2plan.cli import options as opt
from fm2plan.cli.group import app


@app.command()
def schema(
    output: str = typer.Option(
        "-", "--out", "--output", "-o", metavar="FILE", help="File to write, or - for stdout."
    ),
    overwrite: bool = opt.OVERWRITE,
):
    """Print the JSON Schema of the mission file, for editors to complete and check missions.

    Draft 2020-12, generated from the mission schema; the README says how to use it with the
    YAML language server (a modeline, or VS Code's yaml.schemas).
    """
    from fm2plan.mission.json_schema import schema_text

    if output != "-" and not opt.special_file(output):
        from fm2plan.io.staging import check_writable

        check_writable([output], overwrite=overwrite)
    opt.write_output(schema_text(), output, overwrite)
