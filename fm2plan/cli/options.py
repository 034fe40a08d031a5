"""Options shared by the subcommands (as rasterio's ``rio/options.py``)."""

from __future__ import annotations

import logging
import sys

import typer

MISSION = typer.Argument(..., help="Mission YAML file.", metavar="MISSION")
OUTPUT = typer.Option("-", "--output", "-o", help="Output file, or - for stdout.", metavar="FILE")
OVERWRITE = typer.Option(False, "--overwrite", help="Replace existing output files.")
VERBOSE = typer.Option(False, "--verbose", "-v", help="Log details and per-stage timings.")
QUIET = typer.Option(False, "--quiet", "-q", help="Only errors on stderr.")


def special_file(output: str) -> bool:
    """Whether ``output`` is an existing target that is not a regular file (a FIFO, /dev/stdout,
    /dev/null): it is written to directly, never replaced by a rename."""
    import os
    import stat

    try:
        return not stat.S_ISREG(os.stat(output).st_mode) and not os.path.isdir(output)
    except OSError:
        return False


def write_output(text: str, output: str, overwrite: bool) -> None:
    """Write a command's text to ``output``: stdout for ``-``, straight into a special file
    (:func:`special_file`), else atomically (:func:`fm2plan.io.staging.write_text`); a final
    newline is added when missing."""
    if output == "-":
        sys.stdout.write(text)
        if not text.endswith("\n"):
            sys.stdout.write("\n")
        sys.stdout.flush()
        return
    if special_file(output):
        with open(output, "w", encoding="utf-8") as f:
            f.write(text if text.endswith("\n") else text + "\n")
        return
    from fm2plan.io.staging import write_text

    write_text(output, text if text.endswith("\n") else text + "\n", overwrite=overwrite)


def setup_logging(verbose: bool, quiet: bool) -> None:
    """fm2plan's own log at INFO with ``-v``; other libraries stay at WARNING; ``-q``: errors only."""
    logging.basicConfig(
        level=logging.ERROR if quiet else logging.WARNING,
        stream=sys.stderr,
        format="%(levelname)s %(name)s: %(message)s",
        force=True,
    )
    logging.getLogger("fm2plan").setLevel(
        logging.INFO if verbose else logging.ERROR if quiet else logging.WARNING
    )


class Progress:
    """Stage progress on stderr: one rewritten line on a terminal, plain lines otherwise."""

    def __init__(self, stages: tuple[str, ...], *, quiet: bool = False):
        self.stages = stages
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self.n = 0
        self.quarter = 0

    def __call__(self, name: str) -> None:
        if self.quiet:
            return
        # a stage's own number: a replan (the zones cut under a ceiling) starts again at its stage
        self.n = self.stages.index(name) + 1 if name in self.stages else self.n + 1
        self.quarter = 0
        msg = f"[{self.n}/{len(self.stages)}] {name}"
        if self.tty:
            bar = "#" * self.n + "." * (len(self.stages) - self.n)
            sys.stderr.write(f"\r{bar} {msg:<30}")
            sys.stderr.flush()
        else:
            sys.stderr.write(msg + "\n")

    def fraction(self, f: float) -> None:
        """Progress within the current stage: the bar's line on a terminal, quarters otherwise."""
        if self.quiet:
            return
        name = self.stages[self.n - 1] if self.n else ""
        if self.tty:
            bar = "#" * self.n + "." * (len(self.stages) - self.n)
            sys.stderr.write(f"\r{bar} [{self.n}/{len(self.stages)}] {name} {100 * f:3.0f}%   ")
            sys.stderr.flush()
        else:
            q = int(4 * f)
            if q > self.quarter:
                self.quarter = q
                sys.stderr.write(f"[{self.n}/{len(self.stages)}] {name} {25 * q}%\n")

    def done(self) -> None:
        if self.tty and not self.quiet and self.n:
            sys.stderr.write("\n")
