"""``<uav>.csv``: one row per trajectory sample.

Columns (header exactly ``t_s,x_m,y_m,lon,lat,alt_m,agl_m,rel_speed,speed_mps,vz_mps``):

========== ===================================================================== ========
column     meaning                                                               decimals
========== ===================================================================== ========
t_s        time since launch, seconds                                            3
x_m, y_m   easting / northing in the planning CRS (named in report.json), metres 3
lon, lat   WGS 84 degrees (EPSG:4326)                                            7
alt_m      altitude in the DEM's vertical datum, metres                          3
agl_m      height above the surface (max of the DEM and the sea), metres         2
rel_speed  recommended relative speed (FM² velocity at the UAV), 0..1            4
speed_mps  planned 3D speed from this row to the next, metres per second         3
vz_mps     planned vertical rate from this row to the next, metres per second    3
depth_m    an underwater vehicle's depth below the sea surface (positive down),  3
           metres; only in its own table (``formation.followers``)
sortie     with a launch site: the sortie of the row, 1, 2, ...                  -
phase      with a launch site: takeoff, transit, survey, return, landing or       -
           ground (``flight.min_agl_m`` holds on every row but takeoff, landing
           and ground)
========== ===================================================================== ========

The text is exactly that of formatting each value with its column's format (``"%.3f" % v``,
``"%d"``, ``"%s"``), written without a per-row Python loop: :func:`fixed_digits` rounds each
column to the integers of its last decimal as Python does, and :func:`text_rows` writes them in
one pass of a small numba kernel (:mod:`fm2plan._kernels.text`) into one buffer. The GeoJSON and
GPX writers use the same two functions. :func:`csv_bytes` gives that buffer undecoded (to be
written as it is) and :func:`csv_values` the numbers a reader parses back from the text,
without writing it (what the viewer page is made of).

This module imports numpy and the standard library (numba on the first table written).
"""

from __future__ import annotations

import codecs
from itertools import chain
from typing import NamedTuple

import numpy as np

from fm2plan.core.model import PHASES, Track

__all__ = [
    "CSV_FORMATS",
    "TRACK_COLUMNS",
    "SORTIE_COLUMNS",
    "Digits",
    "csv_bytes",
    "csv_values",
    "fixed_digits",
    "repr_digits",
    "text_rows",
    "track_csv",
    "write_track_csv",
]

TRACK_COLUMNS = ("t_s", "x_m", "y_m", "lon", "lat", "alt_m", "agl_m", "rel_speed", "speed_mps", "vz_mps")
# the printf format of each of TRACK_COLUMNS (the CSV's decimals)
CSV_FORMATS = ("%.3f", "%.3f", "%.3f", "%.7f", "%.7f", "%.3f", "%.2f", "%.4f", "%.3f", "%.3f")
_DECIMALS = tuple(int(f[2:-1]) for f in CSV_FORMATS)
DEPTH_COLUMN, DEPTH_FORMAT = "depth_m", "%.3f"  # an underwater vehicle's table only
SORTIE_COLUMNS = ("sortie", "phase")
# the phase names as NUL-padded bytes, one row per phase (text_rows skips the padding)
_PHASE_BYTES = np.array(
    [list(p.encode().ljust(max(map(len, PHASES)), b"\0")) for p in PHASES], dtype=np.uint8
)


def track_csv(track: Track, terrain) -> str:
    """One UAV's track as CSV text (``\\n`` line ends, header first).

    Parameters
    ----------
    track : Track
        ``t`` (n,), ``xyz`` (n, 3), ``agl``, ``rel_speed``, ``speed_mps`` (n,), float64.
    terrain : Terrain
        For :meth:`to_lonlat` of the planning CRS.

    Returns
    -------
    str
    """
    text = csv_bytes(track, terrain)
    return text if isinstance(text, str) else codecs.ascii_decode(text)[0]


def csv_bytes(track: Track, terrain) -> np.ndarray | str:
    """:func:`track_csv`'s text as ASCII bytes (an ``(m,)`` uint8 array), not decoded; a str
    when a value is not finite (written one at a time)."""
    xyz = np.asarray(track.xyz, dtype=np.float64)
    lon, lat = terrain.to_lonlat(xyz[:, 0], xyz[:, 1]) if len(xyz) else (np.zeros(0), np.zeros(0))
    cols = (
        track.t,
        xyz[:, 0],
        xyz[:, 1],
        lon,
        lat,
        xyz[:, 2],
        track.agl,
        track.rel_speed,
        track.speed_mps,
        track.vz_mps,
    )
    names, formats = TRACK_COLUMNS, CSV_FORMATS
    if track.depth_m is not None:
        cols += (track.depth_m,)
        names, formats = names + (DEPTH_COLUMN,), formats + (DEPTH_FORMAT,)
    cols = [np.asarray(c, dtype=np.float64) for c in cols]
    n = len(xyz)
    for name, c in zip(names, cols):
        if c.shape != (n,):
            raise ValueError(f"track {track.uav}: column {name} has shape {c.shape}, expected ({n},)")
    if track.phase is not None:
        sortie = np.asarray(track.sortie, dtype=np.int64)
        phase = np.asarray(track.phase, dtype=np.int64)
        if sortie.shape != (n,) or phase.shape != (n,):
            raise ValueError(f"track {track.uav}: sortie/phase must have shape ({n},)")
    if n == 0:
        return ",".join(names + (SORTIE_COLUMNS if track.phase is not None else ())) + "\n"
    digits = [fixed_digits(c, int(f[2:-1])) for c, f in zip(cols, formats)]
    if any(d is None for d in digits):
        return _plain_csv(track, cols, n, names, formats)
    parts: list = []
    for d in digits:
        parts += [d, b","]
    header = names
    if track.phase is None:
        parts[-1] = b"\n"
    else:
        header += SORTIE_COLUMNS
        parts += [Digits(np.abs(sortie), sortie < 0, 0), b",", _PHASE_BYTES[phase], b"\n"]
    return text_rows(parts, n, head=(",".join(header) + "\n").encode())[0]


def csv_values(track: Track) -> tuple[dict, np.ndarray | None]:
    """The numbers of :func:`track_csv` but ``lon``/``lat`` as a reader parses them back from
    the text (``float("%.3f" % v)``, what ``fm2plan view`` reads of the file), with ``sortie``
    when there are sorties, and the ``phase`` column (or None); the text is not written.

    From a column's integer digits ``q`` (:func:`fixed_digits`), ``± q / 10**d`` is the float
    nearest the decimal the text holds (``q`` and ``10**d`` are exact and IEEE division is
    correctly rounded): the very value ``float()`` parses.
    """
    xyz = np.asarray(track.xyz, dtype=np.float64)
    source = dict(
        zip(
            TRACK_COLUMNS,
            (
                track.t,
                xyz[:, 0],
                xyz[:, 1],
                None,
                None,
                xyz[:, 2],
                track.agl,
                track.rel_speed,
                track.speed_mps,
                track.vz_mps,
            ),
        )
    )
    out = {}
    for name, f, d in zip(TRACK_COLUMNS, CSV_FORMATS, _DECIMALS):
        if source[name] is not None:
            out[name] = _parsed(np.asarray(source[name], dtype=np.float64), f, d)
    if track.depth_m is not None:
        out[DEPTH_COLUMN] = _parsed(np.asarray(track.depth_m, dtype=np.float64), DEPTH_FORMAT, 3)
    phase = None
    if track.phase is not None:
        out["sortie"] = np.asarray(track.sortie, dtype=np.int64).astype(np.float64)
        phase = np.array(PHASES)[np.asarray(track.phase, dtype=np.int64)]
    return out, phase


def _parsed(c: np.ndarray, fmt: str, decimals: int) -> np.ndarray:
    """``float(fmt % v)`` for each value: from its digits (:func:`fixed_digits`), else one
    value at a time."""
    d = fixed_digits(c, decimals)
    if d is None:
        return np.array([float(fmt % v) for v in c.tolist()], dtype=np.float64)
    v = d.q.astype(np.float64)
    v /= 10.0**d.decimals
    np.negative(v, out=v, where=d.neg)
    return v


def _plain_csv(track: Track, cols: list[np.ndarray], n: int, names=TRACK_COLUMNS, formats=CSV_FORMATS) -> str:
    """The table by one %-format of every value: the reference text, used for non-finite values
    or numbers too large for :func:`fixed_digits` (the fast writer gives the same text)."""
    if track.phase is None:
        row = ",".join(formats) + "\n"
        return ",".join(names) + "\n" + (row * n) % tuple(np.column_stack(cols).ravel().tolist())
    lists = [c.tolist() for c in cols] + [
        np.asarray(track.sortie, dtype=np.int64).tolist(),
        np.array(PHASES)[np.asarray(track.phase)].tolist(),
    ]
    row = ",".join(formats + ("%d", "%s")) + "\n"
    return ",".join(names + SORTIE_COLUMNS) + "\n" + (row * n) % tuple(chain.from_iterable(zip(*lists)))


# ---------------------------------------------------------------------------------------------
# numbers as text, one column at a time (also used by the GeoJSON and GPX writers)


class Digits(NamedTuple):
    """A column of numbers as the integers of their last decimal, for :func:`text_rows`.

    Attributes
    ----------
    q : ndarray, shape (n,), int64
        Magnitudes in units of ``10**-decimals`` (< 1e15).
    neg : ndarray, shape (n,), bool
        Write a ``-`` first (negative zero included).
    decimals : int
    strip : bool
        Drop the fraction's trailing zeros, keeping one digit (``repr`` of a rounded float).
    """

    q: np.ndarray
    neg: np.ndarray
    decimals: int
    strip: bool = False


_Q_MAX = 1e15  # magnitudes below it have at most 15 digits: exact in float64 and int64


def fixed_digits(values, decimals: int) -> Digits | None:
    """The digits of ``"%.{decimals}f" % v`` for each value, or None if one is non-finite or too
    large (``|v| * 10**decimals >= 1e15``).

    Python rounds the exact binary value half to even. ``rint(|v| * 10**d)`` gives the same
    integer unless the product lies within its rounding error (at most ``2**-53`` relative) of a
    half: those rare values (ties such as 0.125 at two decimals, or 2.675, just below one) are
    formatted by Python itself.
    """
    v = np.asarray(values, dtype=np.float64)
    a = np.abs(v)
    s = a * 10.0**decimals
    if not np.all(s < _Q_MAX):
        return None
    r = np.rint(s)
    q = r.astype(np.int64)
    if s.size:
        tol = float(s.max()) * 2.0**-51 + 2.0**-60
        for i in np.flatnonzero(np.abs(s - r) >= 0.5 - tol).tolist():
            q[i] = int(("%.*f" % (decimals, a[i])).replace(".", ""))
    return Digits(q, np.signbit(v), int(decimals))


def repr_digits(values, decimals: int) -> Digits | None:
    """The digits of ``repr(float(np.round(v, decimals)))`` for each value (the shortest text of
    a float, e.g. ``44.27``, ``1200.0``, ``-0.0``), or None if one needs an exponent (``1e-05``),
    is non-finite or too large.

    ``np.round(v, d)`` is ``rint(v * 10**d) / 10**d``: the float nearest to a decimal of at most
    15 digits, whose shortest text is that decimal.
    """
    f = 10.0**decimals
    r = np.rint(np.asarray(values, dtype=np.float64) * f)
    a = np.abs(r)
    if not np.all(a < _Q_MAX) or np.any((a > 0) & (a < f * 1e-4)):
        return None
    return Digits(a.astype(np.int64), np.signbit(r), int(decimals), True)


def text_rows(parts, n: int, *, head: bytes = b"") -> tuple[np.ndarray, np.ndarray]:
    """``head`` then ``n`` rows of text, each the concatenation of ``parts``, in one buffer.

    Parameters
    ----------
    parts : sequence of bytes, Digits or ndarray
        ``bytes``: a literal (ASCII), the same in every row; :class:`Digits`: one number per row;
        ``ndarray`` (n, w) uint8: per-row ASCII bytes, NUL bytes skipped (padding).
    n : int
    head : bytes
        ASCII text written first (a header).

    Returns
    -------
    buf : ndarray, shape (m,), uint8
        The text (``codecs.ascii_decode(buf)[0]``).
    ends : ndarray, shape (n,), int64
        Offset just after each row in ``buf``.
    """
    from fm2plan._kernels.text import LITERAL, NUMBER, RAW, write_rows

    kind, arg, lits, lit_off, nums, raws, width = [], [], [], [0], [], [], 0
    for p in parts:
        if isinstance(p, (bytes, bytearray)):
            kind.append(LITERAL), arg.append(len(lits))
            lits.append(bytes(p)), lit_off.append(lit_off[-1] + len(p))
            width += len(p)
        elif isinstance(p, Digits):
            kind.append(NUMBER), arg.append(len(nums))
            nums.append(p)
            top = int(p.q.max()) if n else 0
            width += 2 + max(len(str(top)), p.decimals + 1)
        else:
            m = np.asarray(p, dtype=np.uint8)
            kind.append(RAW), arg.append(len(raws))
            raws.append(m)
            width += m.shape[1]
    q = np.array([d.q for d in nums], dtype=np.int64).reshape(len(nums), n)
    neg = np.array([d.neg for d in nums], dtype=np.bool_).reshape(len(nums), n)
    dec = np.array([d.decimals for d in nums], dtype=np.int64)
    strip = np.array([d.strip for d in nums], dtype=np.bool_)
    raw_w = [r.shape[1] for r in raws]
    raw = np.ascontiguousarray(np.hstack(raws)) if raws else np.zeros((n, 0), np.uint8)
    raw_off = np.cumsum([0] + raw_w).astype(np.int64)
    out = np.empty(len(head) + width * n, dtype=np.uint8)
    out[: len(head)] = np.frombuffer(head, np.uint8)
    ends = np.empty(n, dtype=np.int64)
    size = write_rows(
        np.array(kind, np.int64),
        np.array(arg, np.int64),
        np.frombuffer(b"".join(lits) or b"\0", np.uint8),
        np.array(lit_off, np.int64),
        q,
        neg,
        dec,
        strip,
        raw,
        raw_off,
        n,
        out,
        len(head),
        ends,
    )
    return out[:size], ends


def write_track_csv(job, track: Track) -> None:
    """The ``csv`` format's writer (:mod:`fm2plan.io.formats`): ``<uav>.csv`` of one track
    (:func:`csv_bytes`) into the job's staging folder."""
    job.put(f"{track.uav}.csv", csv_bytes(track, job.terrain))
