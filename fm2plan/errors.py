"""Exceptions raised by the fm2plan library.

The library raises only subclasses of :class:`Fm2planError`; the command line
catches them, prints one line ``error: <what> (<where>)`` and exits 1.
"""

from __future__ import annotations


class Fm2planError(Exception):
    """Base class of every error fm2plan raises on purpose.

    Parameters
    ----------
    message : str
        What went wrong, in one line.
    where : str, optional
        The field, file or stage it concerns (``flight.height_agl_m``,
        ``dem/mount_washington.tif``).
    """

    def __init__(self, message: str, where: str | None = None):
        super().__init__(message)
        self.message = message
        self.where = where

    def __str__(self) -> str:
        if self.where:
            return f"{self.message} ({self.where})"
        return self.message


class MissionError(Fm2planError):
    """The mission file is malformed: a field is missing, unknown or out of range.

    ``where`` is the dotted field (``flight.height_agl_m``); ``file`` the mission file, once known.
    The field comes first: ``flight.height_agl_m: must be > 0 (mission.yaml)``.
    """

    def __init__(self, message: str, where: str | None = None, file: str | None = None):
        super().__init__(message, where)
        self.file = file

    def __str__(self) -> str:
        text = f"{self.where}: {self.message}" if self.where else self.message
        return f"{text} ({self.file})" if self.file else text


class InputError(Fm2planError):
    """An input file (DEM, probability raster, samples, stage output) cannot be used."""


class InfeasibleError(Fm2planError):
    """The planner cannot produce a path: goal unreachable, start inside an obstacle, ...

    ``at``: where, as ``(x, y)`` metres in the planning CRS, when the refusal is about one place
    (a cliff no profile clears under the ceiling): the planner then cuts that place out of the
    zones and plans again (:func:`fm2plan.plan.team.run`) before it gives up.
    """

    def __init__(self, message: str, where: str | None = None, at: tuple[float, float] | None = None):
        super().__init__(message, where)
        self.at = None if at is None else (float(at[0]), float(at[1]))


class OutputError(Fm2planError):
    """An output cannot be written (exists without ``--overwrite``, folder not writable)."""
