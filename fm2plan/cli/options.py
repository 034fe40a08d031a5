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


def left_as_it_was(target) -> str:
    """What an interrupt leaves of ``target`` (a file or folder; ``-`` for stdout), for the
    line ``interrupted: nothing written (...)``."""
    import os

    if str(target) == "-":
        return "nothing printed"
    if os.path.exists(target):
        return f"{target} left as it was"
    return f"{target} not created"


def write_output(text: str, output: str, overwrite: bool) -> None:
    """Write a command's text to ``output``: stdout for ``-``, straight into a special file
    (:func:`special_file`), else atomically (:func:`fm2plan.io.staging.write_text`); a final
    newline is added when missing."""
    from fm2plan.io.staging import write_text, writing

    if output == "-":
        try:
            sys.stdout.write(text)
            if not text.endswith("\n"):
                sys.stdout.write("\n")
            sys.stdout.flush()
        except OSError as e:  # what went out before is cut short: said so, not "nothing written"
            from fm2plan.errors import OutputError
            from fm2plan.io.staging import write_error

            raise OutputError(write_error(e, "standard output").message, "the output is cut short") from None
        return
    if special_file(output):
        with writing(output), open(output, "w", encoding="utf-8") as f:
            f.write(text if text.endswith("\n") else text + "\n")
        return

    write_text(output, text if text.endswith("\n") else text + "\n", overwrite=overwrite)


class _Once(logging.Filter):
    """Each warning once: a repeat of the same message (same logger, same text) is held back
    and counted; :meth:`summary` gives one line per repeated warning with its count."""

    def __init__(self):
        super().__init__()
        self.counts: dict[tuple[str, str], int] = {}

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno < logging.WARNING or record.levelno >= logging.ERROR:
            return True
        key = (record.name, record.getMessage())
        n = self.counts.get(key, 0) + 1
        self.counts[key] = n
        return n == 1

    def summary(self) -> list[str]:
        return [
            f"WARNING {name}: {msg} (repeated: {n} times in all)"
            for (name, msg), n in self.counts.items()
            if n > 1
        ]


_ONCE = _Once()


def repeated_warnings() -> None:
    """Write, once a command is done, each warning that was held back with its count
    (:class:`_Once`), then forget them."""
    lines = _ONCE.summary()
    _ONCE.counts.clear()
    for line in lines:
        sys.stderr.write(line + "\n")


def setup_logging(verbose: bool, quiet: bool) -> None:
    """fm2plan's own log at INFO with ``-v``; other libraries stay at WARNING; ``-q``: errors only.
    Each warning is said once; repeats are counted and summed up when the command ends
    (:func:`repeated_warnings`)."""
    logging.basicConfig(
        level=logging.ERROR if quiet else logging.WARNING,
        stream=sys.stderr,
        format="%(levelname)s %(name)s: %(message)s",
        force=True,
    )
    _ONCE.counts.clear()
    for h in logging.getLogger().handlers:
        if _ONCE not in h.filters:
            h.addFilter(_ONCE)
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
