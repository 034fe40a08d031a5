"""What a UAV actually flew, read from a file the field produces (:func:`read_flown`).

This version reads fm2plan's own CSV rows only (``t_s``, ``lon``, ``lat``, ``alt_m`` columns; other
columns are ignored): the track as a :class:`FlownTrack` in lon/lat, altitudes in the DEM's datum.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fm2plan.errors import InputError

__all__ = ["FlownTrack", "read_flown"]

_CSV_COLUMNS = ("t_s", "lon", "lat", "alt_m")


@dataclass(frozen=True)
class FlownTrack:
    """One UAV's flown track.

    Parameters
    ----------
    name : str
        The UAV's name as the file gives it (the file's stem for a CSV).
    path : Path
        The file read.
    source : str
        ``csv``, ``gpx``, ``tlog``, ``bin`` or ``ulg``.
    t_s : ndarray, shape (n,), float64, seconds
        Time since the first row, non-decreasing.
    lon, lat : ndarray, shape (n,), float64, degrees
    alt_m : ndarray, shape (n,), float64, metres
        Altitude above mean sea level (the DEM's datum).
    epoch_s : float or None
        UNIX time of the first row when the file says it.
    """

    name: str
    path: Path
    source: str
    t_s: np.ndarray
    lon: np.ndarray
    lat: np.ndarray
    alt_m: np.ndarray
    epoch_s: float | None


def read_flown(path: Path) -> FlownTrack:
    """Read a flown track.

    Parameters
    ----------
    path : Path
        fm2plan CSV rows (a header with ``t_s``, ``lon``, ``lat``, ``alt_m``).

    Raises
    ------
    InputError
        Missing or unreadable file, an unknown format, a missing column, no row, a value that is
        not a number, or times that go backwards.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("flown file not found", str(path))
    if path.suffix.lower() != ".csv":
        raise InputError(f"unknown flown-log format {path.suffix!r} (this build reads .csv)", str(path))
    from fm2plan.inputs.csvtable import csv_columns

    try:
        with open(path, encoding="utf-8") as f:
            first = f.readline()
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read flown file: {e}", str(path)) from None
    if not first.strip():
        raise InputError("flown file is empty", str(path))
    header = [h.strip() for h in first.split(",")]
    missing = [c for c in _CSV_COLUMNS if c not in header]
    if missing:
        raise InputError(f"flown CSV has no column {missing[0]}", str(path))
    got = csv_columns(path, header, list(_CSV_COLUMNS))  # plain decimals: the fast path
    if got is not None:
        a = got[0]
    else:
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
            rows = [ln for ln in lines[1:] if ln.strip() and not ln.lstrip().startswith("#")]
            use = [header.index(c) for c in _CSV_COLUMNS]
            a = np.loadtxt(rows, delimiter=",", usecols=use, dtype=np.float64, ndmin=2) if rows else None
        except (OSError, UnicodeDecodeError, ValueError) as e:
            raise InputError(f"cannot read flown CSV: {e}", str(path)) from None
    if a is None or not len(a):
        raise InputError("flown CSV has no row", str(path))
    if not np.isfinite(a).all():
        raise InputError("flown CSV has a value that is not a finite number", str(path))
    t = a[:, 0]
    if (np.diff(t) < 0).any():
        k = int(np.flatnonzero(np.diff(t) < 0)[0]) + 2
        raise InputError(f"flown CSV's t_s goes backwards at row {k}", str(path))
    return FlownTrack(
        name=path.stem,
        path=path,
        source="csv",
        t_s=t - t[0],
        lon=a[:, 1].copy(),
        lat=a[:, 2].copy(),
        alt_m=a[:, 3].copy(),
        epoch_s=None,
    )
