"""What was actually flown: one UAV's track read from the log the field brings back.

One input, one module (STYLE rule 11): ``fm2plan update --flown FILE...`` names one file per UAV,
read here at the edge into a :class:`FlownTrack` (WGS 84 lon/lat, metres above mean sea level,
seconds) that the update command puts on the planning grid. The file kind is its suffix:

========= ======================================================== ===============================
suffix    read with, from                                          absolute time (``epoch_s``)
========= ======================================================== ===============================
``.csv``  fm2plan's own rows (``t_s``, ``lon``, ``lat``, ``alt_m``;  none
          other columns ignored, sortie columns included)
``.gpx``  gpxpy: every ``<trkpt>`` of every ``<trk>`` in order       the points' ``<time>``
          (``<ele>``: altitude above mean sea level, as fm2plan
          writes it)
``.tlog`` pymavlink: ``GLOBAL_POSITION_INT`` (``lat``/``lon``       the 64-bit µs prefix of each
          1e-7°, ``alt`` mm AMSL, ``time_boot_ms``) or, without      record (MAVProxy, Mission
          any, ``GPS_RAW_INT`` (``fix_type`` >= 3, ``time_usec``)    Planner, QGroundControl)
``.bin``  pymavlink's DFReader: ArduPilot dataflash ``GPS``           GPS week and milliseconds,
          (instance 0, ``Status`` >= 3, a 3D fix) or, without one,   through DFReader's clock
          ``POS`` (the EKF position); ``TimeUS``
``.ulg``  pyulog: PX4 ``vehicle_global_position`` (``lat``, ``lon``   ``time_utc_usec`` of
          degrees, ``alt`` AMSL, ``timestamp`` µs) or, without it,   ``vehicle_gps_position`` (or
          the GPS (``vehicle_gps_position``, else ``sensor_gps``,    ``sensor_gps``)
          ``fix_type`` >= 3)
========= ======================================================== ===============================

Rules applied to every kind, after reading (so a track means the same whatever its file):

- **No fix.** A position at exactly 0°, 0° is a receiver without a fix (autopilots log zeros
  then), and so are non-finite values and the samples the file marks without a 3D fix (a
  ``.tlog`` ``GPS_RAW_INT`` or ``.ulg`` GPS ``fix_type`` < 3, a ``.bin`` ``GPS`` ``Status`` < 3,
  a ``.ulg`` position flagged ``lat_lon_valid`` / ``alt_valid`` false): they are dropped. A file
  with none left is refused (``no GPS fix``); one with some left is read, and the update says
  how much of the plan it covers.
- **Time.** ``t_s`` runs from the first kept fix. Repeated samples (the same time twice: a
  message heard over two links, a logger writing one fix twice) are dropped, the first kept; in a
  ``.tlog`` a message repeated later (the same ``time_boot_ms`` and position heard late on a
  second link) is dropped too, and a message the link delivered late (up to 5 s behind the one
  before it, a radio's retry: seen in real telemetry logs) is put back in its place by the
  vehicle's time. A real step back in time (a reboot mid-log, two logs pasted
  together, rows out of order) is refused, naming the sample, and so is a step forward of more
  than a day between two fixes (a damaged time: a ``.bin`` has no checksum).
- **Truncation.** A log cut short (the battery pulled before the logger closed the file) is read
  up to its last whole record: the fixes before the cut are what was flown. A file with no
  readable record of its kind at all (random bytes, another format under the suffix, a file cut
  inside its header) is refused.
- **Untimed GPX.** fm2plan's own GPX has no ``<time>`` (it is written without a launch time):
  such a file is read with ``timed`` False, ``t_s`` the point index (0, 1, 2, ...: an order, not
  seconds) and ``epoch_s`` None. A GPX with times on some points only is refused.

Every refusal is an :class:`~fm2plan.errors.InputError` of one line naming the file.

This module imports numpy and the standard library at import time; gpxpy, pymavlink and pyulog
inside the reader that needs them (``fm2plan --help`` imports none of them).
"""

from __future__ import annotations

import contextlib
import csv
import io
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fm2plan.errors import InputError

__all__ = ["FlownTrack", "read_flown", "SUFFIXES"]

#: The file kinds :func:`read_flown` reads, by suffix (lower case), and their ``source`` names.
SUFFIXES = {".csv": "csv", ".gpx": "gpx", ".tlog": "tlog", ".bin": "bin", ".ulg": "ulg"}

# the CSV columns read (fm2plan.io.tables.TRACK_COLUMNS holds them among others)
_CSV_COLUMNS = ("t_s", "lon", "lat", "alt_m")
# a position this close to 0°, 0° (half the 1e-7° step of the integer formats) is "no fix"
_ZERO_DEG = 0.5e-7
# absolute times before 2000-01-01 are a clock never set (a GPS week 0, a GCS clock at 1970)
_EPOCH_MIN_S = 946_684_800.0
# a step forward longer than this between two fixes is a damaged time, not a flight, seconds
_MAX_STEP_S = 86_400.0
# how late a .tlog's link may deliver a message (a retry), seconds of the vehicle's clock
_LATE_S = 5.0
# PX4's GPS topics, the selected (or blended) receiver first
_ULOG_GPS_TOPICS = ("vehicle_gps_position", "sensor_gps")
# a 3D fix: DataFlash GPS Status (AP_GPS::GPS_OK_FIX_3D and better), PX4 fix_type
_GPS_FIX_3D = 3


@dataclass(frozen=True)
class FlownTrack:
    """One UAV's flown track, as its log recorded it.

    Parameters
    ----------
    name : str
        The UAV it is: the CSV's file stem (``leader.csv`` -> ``leader``), the GPX ``<trk><name>``
        (fm2plan's ``leader sortie 2`` read as ``leader``) or the file stem; the file stem for
        ``.tlog``, ``.bin`` and ``.ulg``.
    path : Path
        The file it came from.
    source : {"csv", "gpx", "tlog", "bin", "ulg"}
        The file kind.
    t_s : ndarray, shape (n,), float64, seconds
        Time since the first fix, strictly increasing (0 first). For an untimed GPX (``timed``
        False): the point index.
    lon, lat : ndarray, shape (n,), float64, degrees
        WGS 84 (EPSG:4326).
    alt_m : ndarray, shape (n,), float64, metres
        Altitude above mean sea level: the DEM's vertical datum, as fm2plan's CSV ``alt_m``.
    epoch_s : float or None
        UNIX time (seconds since 1970-01-01 UTC) of ``t_s == 0`` if the file has absolute time,
        else None.
    timed : bool
        False only for a GPX without ``<time>``: ``t_s`` is then an order, not seconds.
    """

    name: str
    path: Path
    source: str
    t_s: np.ndarray
    lon: np.ndarray
    lat: np.ndarray
    alt_m: np.ndarray
    epoch_s: float | None
    timed: bool = True

    @property
    def duration_s(self) -> float:
        """Seconds from the first fix to the last (0 for one fix)."""
        return float(self.t_s[-1]) if len(self.t_s) else 0.0


def read_flown(path: Path) -> FlownTrack:
    """Read one flown log into a :class:`FlownTrack`, its kind chosen by the file's suffix.

    Parameters
    ----------
    path : Path
        ``.csv`` (fm2plan rows), ``.gpx``, ``.tlog`` (MAVLink telemetry), ``.bin`` (ArduPilot
        dataflash) or ``.ulg`` (PX4 ULog); the suffix in any case.

    Returns
    -------
    FlownTrack

    Raises
    ------
    InputError
        One line naming the file: an unknown suffix, a missing or unreadable file, no position
        message, no GPS fix (every position at 0°, 0°), a step back in time, positions out of
        range, a CSV without its columns, a GPX with several UAVs' tracks.

    Notes
    -----
    The module docstring gives the rules shared by every kind (no-fix samples dropped,
    repeated samples dropped, a step back refused, truncated logs read to their last record).
    """
    path = Path(path)
    source = SUFFIXES.get(path.suffix.lower())
    if source is None:
        kinds = ", ".join(SUFFIXES)
        raise InputError(
            f"unknown flown-log kind {path.suffix or '(no suffix)'!r}: expected {kinds}", str(path)
        )
    if not path.is_file():
        raise InputError("flown log not found", str(path))
    if path.stat().st_size == 0:
        raise InputError("empty file", str(path))
    reader = {"csv": _read_csv, "gpx": _read_gpx, "tlog": _read_tlog, "bin": _read_bin, "ulg": _read_ulg}
    return reader[source](path)


# ---------------------------------------------------------------------------------------------
# the shared rules


def _track(
    path: Path,
    source: str,
    name: str,
    t,
    lon,
    lat,
    alt,
    *,
    epoch_base: float | None = None,
    what: str,
    valid=None,
    timed: bool = True,
) -> FlownTrack:
    """The rules of the module docstring applied to one file's samples.

    ``t`` is in the file's own clock (seconds); ``epoch_base`` the UNIX time of that clock's 0,
    or None; ``what`` names the position messages for the error of a file without any;
    ``valid`` an optional (n,) bool of the samples the file itself says hold a fix.
    """
    where = str(path)
    t = np.asarray(t, np.float64)
    lon = np.asarray(lon, np.float64)
    lat = np.asarray(lat, np.float64)
    alt = np.asarray(alt, np.float64)
    if len(t) == 0:
        raise InputError(f"no position messages ({what})", where)
    if not np.all(np.isfinite(t)):
        k = int(np.flatnonzero(~np.isfinite(t))[0])
        raise InputError(f"sample {k + 1} has no time", where)
    fix = np.isfinite(lon) & np.isfinite(lat) & np.isfinite(alt)
    fix &= ~((np.abs(lon) < _ZERO_DEG) & (np.abs(lat) < _ZERO_DEG))
    if valid is not None:
        fix &= np.asarray(valid, bool)
    if not fix.any():
        raise InputError(f"no GPS fix: all {len(t)} positions are at 0,0 or marked invalid", where)
    t, lon, lat, alt = t[fix], lon[fix], lat[fix], alt[fix]
    bad = np.flatnonzero((np.abs(lat) > 90.0) | (np.abs(lon) > 180.0))
    if len(bad):
        k = int(bad[0])
        raise InputError(
            f"position out of range at sample {k + 1}: lon {lon[k]:.7f}, lat {lat[k]:.7f}", where
        )
    dt = np.diff(t)
    odd = np.flatnonzero((dt < 0.0) | (dt > _MAX_STEP_S))
    if len(odd):  # the first of them: a damaged time makes a jump forward, then one back
        k = int(odd[0]) + 1
        if dt[k - 1] < 0.0:
            raise _backwards(where, t, k)
        raise InputError(
            f"time jumps {dt[k - 1] / 3600.0:.0f} h forward at fix {k + 1} of {len(t)} (a damaged record?)",
            where,
        )
    keep = np.r_[True, dt > 0.0]
    t, lon, lat, alt = t[keep], lon[keep], lat[keep], alt[keep]
    epoch = None if epoch_base is None else float(epoch_base + t[0])
    return FlownTrack(
        name=name,
        path=path,
        source=source,
        t_s=t - t[0],
        lon=lon,
        lat=lat,
        alt_m=alt,
        epoch_s=epoch,
        timed=timed,
    )


def _backwards(where: str, t: np.ndarray, k: int) -> InputError:
    """The error of fix ``k`` (0-based) of ``t`` earlier than the fix before it."""
    return InputError(
        f"time goes backwards at fix {k + 1} of {len(t)}: {t[k] - t[0]:.3f} s after "
        f"{t[k - 1] - t[0]:.3f} s (a reboot, or two logs in one file?)",
        where,
    )


@contextlib.contextmanager
def _quiet():
    """Keep the log libraries' prints off the terminal: pyulog's warnings on stdout (which carries
    data, ``-o -``) and DFReader's line per damaged byte on stderr (thousands for a damaged log)."""
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        yield


@contextlib.contextmanager
def _quiet_fd2():
    """:func:`_quiet` and file descriptor 2 sent to the null device: pymavlink's fast dataflash
    indexer (C) writes a line per damaged byte with ``fprintf(stderr)``."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
        with _quiet():
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _why(e: BaseException) -> str:
    """A library's exception as a short clause for a one-line error."""
    lines = str(e).strip().splitlines()
    return (lines[0] if lines else type(e).__name__)[:120]


def _robust_offset(clock_s: np.ndarray, unix_s: np.ndarray) -> float | None:
    """The UNIX time of a clock's 0 from pairs (clock time, UNIX time) of the same instants: the
    median difference (a ground station's receive times jitter by the link's latency); None
    when the UNIX times are a clock never set."""
    ok = np.isfinite(unix_s) & (unix_s > _EPOCH_MIN_S)
    if not ok.any():
        return None
    return float(np.median(unix_s[ok] - clock_s[ok]))


# ---------------------------------------------------------------------------------------------
# the readers, one per kind


def _read_csv(path: Path) -> FlownTrack:
    """fm2plan's CSV rows: ``t_s``, ``lon``, ``lat``, ``alt_m`` by header name."""
    where = str(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read the CSV: {_why(e)}", where) from None
    rows = csv.reader(io.StringIO(text))
    header = next(rows, None)
    if header is None:
        raise InputError("empty CSV", where)
    header = [h.strip() for h in header]
    missing = [c for c in _CSV_COLUMNS if c not in header]
    if missing:
        raise InputError(
            f"not fm2plan CSV rows: no column {', '.join(missing)} (header: {','.join(header)[:80]})", where
        )
    from fm2plan.inputs.csvtable import csv_columns

    fast = csv_columns(path, header, list(_CSV_COLUMNS))  # plain decimals: a numba kernel
    if fast is not None:
        a = fast[0]
        return _track(path, "csv", path.stem, a[:, 0], a[:, 1], a[:, 2], a[:, 3], what="CSV rows")
    cols = [header.index(c) for c in _CSV_COLUMNS]
    need = max(cols) + 1
    values = []
    for line, row in enumerate(rows, start=2):
        if not row:
            continue
        if len(row) < need:
            raise InputError(f"line {line}: {len(row)} fields, the header has {len(header)}", where)
        try:
            values.append([float(row[c]) for c in cols])
        except ValueError:
            bad = next(c for c in cols if not _is_float(row[c]))
            raise InputError(f"line {line}: {header[bad]} {row[bad][:20]!r} is not a number", where) from None
    a = np.array(values, np.float64).reshape(-1, 4)
    return _track(path, "csv", path.stem, a[:, 0], a[:, 1], a[:, 2], a[:, 3], what="CSV rows")


def _is_float(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _read_gpx(path: Path) -> FlownTrack:
    """GPX ``<trk>`` points with gpxpy; fm2plan's ``<uav> sortie <k>`` tracks are one UAV's."""
    import gpxpy

    where = str(path)
    try:
        with open(path, encoding="utf-8") as f:
            g = gpxpy.parse(f)
    except Exception as e:  # gpxpy's GPXException, the XML parser's, a decoding error, ...
        raise InputError(f"not a readable GPX file: {_why(e)}", where) from None
    names, points = [], []
    for trk in g.tracks:
        if trk.name:
            names.append(re.sub(r" sortie [0-9]+$", "", trk.name.strip()))
        for seg in trk.segments:
            points.extend(seg.points)
    uavs = list(dict.fromkeys(names))
    if len(uavs) > 1:
        raise InputError(f"tracks of several UAVs ({', '.join(uavs)}): give one file per UAV", where)
    if not points:
        raise InputError("no position messages (no <trkpt> in any <trk>)", where)
    no_ele = [k for k, p in enumerate(points) if p.elevation is None]
    if no_ele:
        raise InputError(f"{len(no_ele)} of {len(points)} track points have no <ele> (altitude)", where)
    times = [p.time for p in points]
    untimed = sum(t is None for t in times)
    if 0 < untimed < len(points):
        raise InputError(f"{untimed} of {len(points)} track points have no <time>", where)
    lon = [p.longitude for p in points]
    lat = [p.latitude for p in points]
    alt = [p.elevation for p in points]
    name = uavs[0] if uavs else path.stem
    if untimed:
        return _track(
            path, "gpx", name, np.arange(len(points)), lon, lat, alt, what="GPX track points", timed=False
        )
    unix = np.array([_unix(t) for t in times], np.float64)
    return _track(path, "gpx", name, unix, lon, lat, alt, epoch_base=0.0, what="GPX track points")


def _unix(t) -> float:
    """A GPX time (aware, or naive read as UTC) as UNIX seconds."""
    import datetime as _dt

    if t.tzinfo is None:
        t = t.replace(tzinfo=_dt.UTC)
    return t.timestamp()


def _read_tlog(path: Path) -> FlownTrack:
    """MAVLink telemetry log with pymavlink: ``GLOBAL_POSITION_INT`` (times from
    ``time_boot_ms``) or, without any, ``GPS_RAW_INT`` with a 3D fix (``time_usec``); the epoch
    from the records' µs prefixes (or ``time_usec`` when it is UNIX time)."""
    where = str(path)
    from pymavlink import mavutil

    # per message kind: (system id, receive time s, vehicle time s, lat 1e-7°, lon 1e-7°, alt mm, fix)
    found: dict[str, list] = {"GLOBAL_POSITION_INT": [], "GPS_RAW_INT": []}
    n_msgs, n_bad = 0, 0
    try:
        with _quiet():
            log = mavutil.mavlink_connection(
                str(path), dialect="ardupilotmega", robust_parsing=True, notimestamps=False
            )
            try:
                while True:
                    m = log.recv_msg()
                    if m is None:
                        break
                    typ = m.get_type()
                    if typ == "BAD_DATA":
                        n_bad += 1
                        continue
                    n_msgs += 1
                    if typ == "GLOBAL_POSITION_INT":
                        row = (m.time_boot_ms * 1e-3, m.lat, m.lon, m.alt, True)
                    elif typ == "GPS_RAW_INT":
                        row = (m.time_usec * 1e-6, m.lat, m.lon, m.alt, m.fix_type >= _GPS_FIX_3D)
                    else:
                        continue
                    found[typ].append((m.get_srcSystem(), m._timestamp, *row))
            finally:
                log.close()
    except Exception as e:  # pymavlink raises bare Exceptions on broken input
        raise InputError(f"not a readable MAVLink telemetry log: {_why(e)}", where) from None
    what = (
        "GLOBAL_POSITION_INT" if found["GLOBAL_POSITION_INT"] or not found["GPS_RAW_INT"] else "GPS_RAW_INT"
    )
    rows = found[what]
    if not rows and n_bad > n_msgs:  # random bytes hold the odd message that passes its CRC
        raise InputError(
            f"not a MAVLink telemetry log: {n_bad} unreadable records, {n_msgs} MAVLink messages", where
        )
    if n_msgs == 0:
        raise InputError("not a MAVLink telemetry log (no MAVLink message in it)", where)
    if not rows:
        raise InputError(
            f"no position messages (GLOBAL_POSITION_INT or GPS_RAW_INT) among {n_msgs} MAVLink messages",
            where,
        )
    systems: dict[int, int] = {}
    for r in rows:
        systems[r[0]] = systems.get(r[0], 0) + 1
    if len(systems) > 1:
        ids = ", ".join(f"{s} ({c} positions)" for s, c in sorted(systems.items()))
        raise InputError(
            f"positions of several vehicles (system ids {ids}): give one log per UAV "
            "(pymavlink's mavlogdump.py --source-system N -o uav-N.tlog splits it)",
            where,
        )
    a = np.array([r[1:] for r in rows], np.float64)
    # the same message heard twice (two links, a repeat): drop the later copies wherever they are
    _, first = np.unique(a[:, 1:5], axis=0, return_index=True)
    a = a[np.sort(first)]
    t = a[:, 1]
    # a radio link delivers a message late now and then (a retry): put it back in its place by
    # the vehicle's time; a longer step back is a reboot or two logs in one file
    back = np.flatnonzero(np.diff(t) < -_LATE_S)
    if len(back):
        raise _backwards(where, t, int(back[0]) + 1)
    order = np.argsort(t, kind="stable")
    a, t = a[order], t[order]
    # GPS_RAW_INT's time_usec is UNIX time once the receiver has it, else time since boot
    epoch = 0.0 if t[0] > _EPOCH_MIN_S else _robust_offset(t, a[:, 0])
    return _track(
        path,
        "tlog",
        path.stem,
        t,
        a[:, 3] * 1e-7,
        a[:, 2] * 1e-7,
        a[:, 4] * 1e-3,
        epoch_base=epoch,
        what=what,
        valid=a[:, 5] > 0,
    )


def _read_bin(path: Path) -> FlownTrack:
    """ArduPilot dataflash: ``GPS`` instance 0 with a 3D fix, else ``POS``, with DFReader."""
    where = str(path)
    from pymavlink import DFReader

    gps, pos = [], []
    try:
        with _quiet_fd2():
            log = DFReader.DFReader_binary(str(path), zero_time_base=False)
            try:
                known = {f.name for f in log.formats.values()} - {"FMT"}
                while True:
                    m = log.recv_match(type=["GPS", "POS"])
                    if m is None:
                        break
                    if m.get_type() == "GPS":
                        if getattr(m, "I", 0) != 0:
                            continue
                        gps.append((_time_us(m), m.Lat, m.Lng, m.Alt, m.Status))
                    else:
                        pos.append((_time_us(m), m.Lat, m.Lng, m.Alt, _GPS_FIX_3D))
                clock = log.clock
            finally:
                log.close()
    except Exception as e:  # DFReader raises bare Exceptions on broken input
        raise InputError(f"not a readable ArduPilot dataflash log: {_why(e)}", where) from None
    if not known:
        raise InputError("not an ArduPilot dataflash log (no FMT message in it)", where)
    # DFReader's clock: the UNIX time of TimeUS 0 when a GPS message gave the GPS week and time
    base = getattr(clock, "timebase", 0.0) if isinstance(clock, DFReader.DFReaderClock_usec) else 0.0
    base = float(base) if base and base > _EPOCH_MIN_S else None
    fixed = [r for r in gps if r[4] >= _GPS_FIX_3D]
    rows, what = (fixed, "GPS") if fixed or not pos else (pos, "POS")
    if not rows:
        what = "GPS or POS"
        if gps:  # GPS records, none with a 3D fix
            raise InputError(f"no GPS fix: all {len(gps)} GPS records have Status < 3", where)
    a = np.array(rows, np.float64).reshape(-1, 5)
    t = a[:, 0] * 1e-6
    return _track(path, "bin", path.stem, t, a[:, 2], a[:, 1], a[:, 3], epoch_base=base, what=what)


def _time_us(m) -> int:
    """A dataflash record's time since boot, µs: ``TimeUS``, or ``TimeMS`` of logs before 2015."""
    us = getattr(m, "TimeUS", None)
    return int(us) if us is not None else 1000 * int(m.TimeMS)


def _read_ulg(path: Path) -> FlownTrack:
    """PX4 ULog with pyulog: ``vehicle_global_position`` (the estimator's), else the GPS topic
    (``vehicle_gps_position``, then ``sensor_gps``: samples with a 3D fix); the epoch from the
    GPS's UTC time."""
    where = str(path)
    import pyulog

    topics = ["vehicle_global_position", *_ULOG_GPS_TOPICS]
    try:
        with _quiet():
            ulog = pyulog.ULog(str(path), topics)
    except Exception as e:  # pyulog raises ULogException, struct errors, ... on broken input
        raise InputError(f"not a readable PX4 ULog: {_why(e)}", where) from None
    if ulog.file_corruption:
        # pyulog skips what it cannot parse and loses its place without sync markers: the rest
        # of the file may be gone, so a damaged ULog is refused rather than read in part
        raise InputError("corrupt PX4 ULog: pyulog found damaged records", where)
    data = {d.name: d.data for d in ulog.data_list if d.multi_id == 0 and len(d.data.get("timestamp", ()))}
    epoch = None
    for topic in _ULOG_GPS_TOPICS:
        g = data.get(topic)
        if g is not None and "time_utc_usec" in g:
            utc = g["time_utc_usec"].astype(np.float64)
            set_ = utc > 0
            epoch = _robust_offset(g["timestamp"][set_] * 1e-6, utc[set_] * 1e-6)
            if epoch is not None:
                break
    pos = data.get("vehicle_global_position")
    if pos is not None:
        for f in ("lat", "lon", "alt"):
            if f not in pos:
                raise InputError(f"vehicle_global_position has no field {f}", where)
        valid = np.ones(len(pos["timestamp"]), bool)
        for f in ("lat_lon_valid", "alt_valid"):
            if f in pos:
                valid &= pos[f].astype(bool)
        lon, lat, alt, what = pos["lon"], pos["lat"], pos["alt"], "vehicle_global_position"
    else:
        topic = next((k for k in _ULOG_GPS_TOPICS if k in data), None)
        if topic is None:
            raise InputError(
                f"no position messages (vehicle_global_position, {', '.join(_ULOG_GPS_TOPICS)})", where
            )
        pos = data[topic]
        if "latitude_deg" in pos:  # PX4 1.14 and later: degrees and metres as doubles
            lon, lat, alt = pos["longitude_deg"], pos["latitude_deg"], pos["altitude_msl_m"]
        elif "lat" in pos:  # before: 1e-7 degree and millimetre integers
            lon, lat, alt = (
                pos[k].astype(np.float64) * f for k, f in (("lon", 1e-7), ("lat", 1e-7), ("alt", 1e-3))
            )
        else:
            raise InputError(f"{topic} has no latitude field", where)
        valid = pos["fix_type"] >= _GPS_FIX_3D if "fix_type" in pos else None
        what = topic
    return _track(
        path,
        "ulg",
        path.stem,
        pos["timestamp"].astype(np.float64) * 1e-6,
        lon,
        lat,
        alt,
        epoch_base=epoch,
        what=what,
        valid=valid,
    )
