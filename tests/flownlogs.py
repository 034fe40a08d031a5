"""Flown logs for tests: a flight made from a plan's own rows, written in each kind the field brings.

- :func:`read_rows` reads fm2plan CSV rows with numpy alone (the independent reference of
  :func:`fm2plan.inputs.flown.read_flown`);
- :func:`flown_from_rows` makes a flight of them: GPS noise, gaps (a lost link), an early stop;
- writers, each ``(path, t, lon, lat, alt, epoch=None, ...)`` with ``t`` seconds since the first
  fix, ``lon``/``lat`` WGS 84 degrees, ``alt`` metres above mean sea level and ``epoch`` the UNIX
  time of ``t == 0`` (or None):

  - :func:`write_csv`: fm2plan's CSV columns (``t_s,x_m,y_m,lon,lat,alt_m``);
  - :func:`write_gpx`: GPX 1.1 by gpxpy;
  - :func:`write_tlog`: a MAVLink telemetry log, each message packed by pymavlink's MAVLink 2
    ``ardupilotmega`` dialect and prefixed with its 8-byte big-endian µs UNIX time, as MAVProxy
    writes ``.tlog`` files; ``GLOBAL_POSITION_INT`` between ``HEARTBEAT`` and ``ATTITUDE``;
  - :func:`write_bin`: an ArduPilot dataflash log written by hand in its documented layout
    (``0xA3 0x95 <type>`` then the packed fields; ``FMT`` records first, then ``GPS`` or
    ``POS``), read back by pymavlink's DFReader;
  - :func:`write_ulog`: a PX4 ULog written by hand in its documented layout (header, flag bits,
    ``F`` formats, ``A`` subscriptions, ``D`` data of ``vehicle_global_position`` and
    ``sensor_gps``), read back by pyulog.

The update command's tests produce each kind from a plan's rows with these.
"""

from __future__ import annotations

import datetime as dt
import math
import struct
from pathlib import Path

import numpy as np

# GPS time 0 (1980-01-06) in UNIX seconds, and GPS - UTC since 2017
GPS_EPOCH_UNIX = 315_964_800
GPS_LEAP_S = 18
EARTH_M_PER_DEG = 111_320.0


# ---------------------------------------------------------------------------------------------
# a flight from a plan's rows


def read_rows(path: Path) -> dict[str, np.ndarray]:
    """fm2plan CSV rows as numpy arrays by column name (numbers only: ``phase`` is left out)."""
    a = np.genfromtxt(path, delimiter=",", names=True, dtype=None, encoding="utf-8")
    return {n: np.asarray(a[n], np.float64) for n in a.dtype.names if a[n].dtype.kind in "fiu"}


def flown_from_rows(
    rows: dict[str, np.ndarray],
    rng: np.random.Generator,
    *,
    noise_m: float = 2.0,
    noise_z_m: float = 3.0,
    gaps: tuple[tuple[float, float], ...] = (),
    stop_s: float | None = None,
    rate_hz: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A flight of a plan's rows: ``(t, lon, lat, alt)`` as a log would record it.

    Parameters
    ----------
    rows : dict
        ``t_s``, ``lon``, ``lat``, ``alt_m`` of :func:`read_rows`.
    rng : numpy Generator
    noise_m, noise_z_m : float
        Standard deviation of the horizontal (each axis) and vertical GPS noise, metres.
    gaps : sequence of (t0, t1)
        Plan times with no fix logged (a lost link), seconds.
    stop_s : float, optional
        The flight ends here (a battery, a recall): no fix after it.
    rate_hz : float, optional
        Resample the plan at this fix rate (linear between its rows); default: the rows' times.
    """
    t = np.asarray(rows["t_s"], np.float64)
    lon, lat, alt = (np.asarray(rows[k], np.float64) for k in ("lon", "lat", "alt_m"))
    if rate_hz is not None:
        tt = np.arange(t[0], t[-1], 1.0 / rate_hz)
        lon, lat, alt = (np.interp(tt, t, v) for v in (lon, lat, alt))
        t = tt
    keep = np.ones(len(t), bool)
    if stop_s is not None:
        keep &= t <= stop_s
    for a, b in gaps:
        keep &= ~((t >= a) & (t <= b))
    t, lon, lat, alt = t[keep], lon[keep], lat[keep], alt[keep]
    n = len(t)
    east, north = rng.normal(0.0, noise_m, (2, n))
    lat = lat + north / EARTH_M_PER_DEG
    lon = lon + east / (EARTH_M_PER_DEG * np.cos(np.radians(lat)))
    alt = alt + rng.normal(0.0, noise_z_m, n)
    return t - t[0], lon, lat, alt


# ---------------------------------------------------------------------------------------------
# writers


def write_csv(path: Path, t, lon, lat, alt, epoch=None, *, crs: str = "EPSG:32619") -> Path:
    """fm2plan's CSV columns ``t_s,x_m,y_m,lon,lat,alt_m`` (x, y in ``crs``; ``epoch`` unused: the
    CSV has none), with the CSV's decimals."""
    from rasterio.warp import transform

    x, y = transform("EPSG:4326", crs, list(map(float, lon)), list(map(float, lat)))
    lines = ["t_s,x_m,y_m,lon,lat,alt_m"]
    for r in zip(t, x, y, lon, lat, alt):
        lines.append("%.3f,%.3f,%.3f,%.7f,%.7f,%.3f" % r)
    path.write_text("\n".join(lines) + "\n")
    return path


def write_gpx(path: Path, t, lon, lat, alt, epoch=None, *, name: str | None = "leader") -> Path:
    """GPX 1.1 by gpxpy: one ``<trk>`` named ``name`` (None: no name), ``<ele>`` = ``alt`` and,
    with an ``epoch``, ``<time>`` = epoch + t (UTC, microseconds)."""
    import gpxpy.gpx

    g = gpxpy.gpx.GPX()
    trk = gpxpy.gpx.GPXTrack(name=name)
    seg = gpxpy.gpx.GPXTrackSegment()
    for k in range(len(t)):
        when = None
        if epoch is not None:
            when = dt.datetime.fromtimestamp(0, dt.UTC) + dt.timedelta(
                microseconds=round((epoch + t[k]) * 1e6)
            )
        seg.points.append(
            gpxpy.gpx.GPXTrackPoint(float(lat[k]), float(lon[k]), elevation=float(alt[k]), time=when)
        )
    trk.segments.append(seg)
    g.tracks.append(trk)
    path.write_text(g.to_xml())
    return path


def write_tlog(
    path: Path,
    t,
    lon,
    lat,
    alt,
    epoch=None,
    *,
    boot_s: float = 120.0,
    sysid: int = 1,
    time_boot_ms=None,
    extra: bool = True,
    version: int = 2,
    received=None,
    message: str = "GLOBAL_POSITION_INT",
    fix=None,
    unix_time: bool = False,
) -> Path:
    """A MAVLink telemetry log of ``GLOBAL_POSITION_INT`` (lat/lon 1e-7°, alt mm AMSL), packed
    by pymavlink, each record prefixed with its big-endian µs UNIX time (``epoch`` + t; without
    an epoch, the ground station's clock at 2026-01-01).

    ``boot_s``: the autopilot's time since boot at the first fix (``time_boot_ms`` = boot + t,
    unless ``time_boot_ms`` gives them); ``received``: each record's receive time, seconds after
    the epoch (default t + 4 ms: the link's latency); ``extra``: a ``HEARTBEAT`` each second and an
    ``ATTITUDE`` beside each fix, as real logs hold; ``version``: MAVLink 2 frames (``0xFD``) or
    MAVLink 1 (``0xFE``, older radios and firmware); ``message="GPS_RAW_INT"``: the raw GPS
    instead (``time_usec`` = boot + t in µs, or the UNIX time with ``unix_time`` and an epoch;
    ``fix_type`` 3 unless ``fix`` gives one per fix).
    """
    if version == 1:
        from pymavlink.dialects.v10 import ardupilotmega as mavlink
    else:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
    base = 1_767_225_600.0 if epoch is None else float(epoch)
    boot = (
        np.round((boot_s + np.asarray(t, float)) * 1e3).astype(np.int64)
        if time_boot_ms is None
        else np.asarray(time_boot_ms, np.int64)
    )
    out = bytearray()

    def put(msg, when_s: float) -> None:
        out.extend(struct.pack(">Q", round(when_s * 1e6)))
        out.extend(msg.pack(mav))

    last_beat = -math.inf
    for k in range(len(t)):
        when = base + (float(t[k]) + 0.004 if received is None else float(received[k]))
        if extra and t[k] - last_beat >= 1.0:
            put(mav.heartbeat_encode(2, 3, 81, 4, 4), when - 0.002)
            last_beat = t[k]
        if message == "GPS_RAW_INT":
            us = round(((float(epoch) if unix_time else boot_s) + float(t[k])) * 1e6)
            ft = 3 if fix is None else int(fix[k])
            la, lo, al = round(float(lat[k]) * 1e7), round(float(lon[k]) * 1e7), round(float(alt[k]) * 1e3)
            msg = mav.gps_raw_int_encode(us, ft, la, lo, al, 80, 120, 1000, 9000, 14)
        else:
            msg = mav.global_position_int_encode(
                int(boot[k]),
                round(float(lat[k]) * 1e7),
                round(float(lon[k]) * 1e7),
                round(float(alt[k]) * 1e3),
                round(50.0 * 1e3),
                0,
                0,
                0,
                65535,
            )
        put(msg, when)
        if extra:
            put(mav.attitude_encode(int(boot[k]) + 1, 0.01, -0.02, 1.5, 0.0, 0.0, 0.0), when + 0.001)
    path.write_bytes(bytes(out))
    return path


def _gps_week_ms(unix_s: float) -> tuple[int, int]:
    gps = unix_s - GPS_EPOCH_UNIX + GPS_LEAP_S
    week = int(gps // 604_800)
    return week, round((gps - week * 604_800) * 1e3)


# dataflash: (name, type id, struct of the fields, format letters, columns)
_DF_HEAD = b"\xa3\x95"
_DF_FMT = (128, "<BB4s16s64s", "BBnNZ", "Type,Length,Name,Format,Columns")
_DF_GPS = (
    130,
    "<QBBIHBhiiiffffB",
    "QBBIHBcLLeffffB",
    "TimeUS,I,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,VZ,Yaw,U",
)
_DF_POS = (131, "<Qiifff", "QLLfff", "TimeUS,Lat,Lng,Alt,RelHomeAlt,RelOriginAlt")


def _df_fmt(type_id: int, name: str, st: str, letters: str, columns: str) -> bytes:
    length = 3 + struct.calcsize(st)
    return (
        _DF_HEAD
        + bytes([128])
        + struct.pack("<BB4s16s64s", type_id, length, name.encode(), letters.encode(), columns.encode())
    )


def write_bin(
    path: Path,
    t,
    lon,
    lat,
    alt,
    epoch=None,
    *,
    boot_s: float = 30.0,
    message: str = "GPS",
    status=None,
) -> Path:
    """An ArduPilot dataflash log of ``GPS`` (or ``POS``) records: ``FMT`` of FMT and the
    message, then one record per fix (``TimeUS`` = boot + t; GPS ``Lat``/``Lng`` 1e-7°, ``Alt``
    cm AMSL, ``GWk``/``GMS`` from the epoch (0 without one), ``Status`` 3 = 3D fix unless
    ``status`` gives one per fix; POS ``Alt`` float metres)."""
    out = bytearray(_df_fmt(_DF_FMT[0], "FMT", *_DF_FMT[1:]))
    tid, st, letters, cols = _DF_GPS if message == "GPS" else _DF_POS
    out += _df_fmt(tid, message, st, letters, cols)
    for k in range(len(t)):
        us = round((boot_s + float(t[k])) * 1e6)
        la, lo = round(float(lat[k]) * 1e7), round(float(lon[k]) * 1e7)
        if message == "GPS":
            week, ms = (0, 0) if epoch is None else _gps_week_ms(float(epoch) + float(t[k]))
            s = 3 if status is None else int(status[k])
            rec = struct.pack(
                st, us, 0, s, ms, week, 14, 80, la, lo, round(float(alt[k]) * 100), 10.0, 90.0, 0.0, 0.0, 1
            )
        else:
            rec = struct.pack(st, us, la, lo, float(alt[k]), 50.0, 50.0)
        out += _DF_HEAD + bytes([tid]) + rec
    path.write_bytes(bytes(out))
    return path


# ULog: https://docs.px4.io/main/en/dev_log/ulog_file_format.html
_ULOG_MAGIC = b"ULog\x01\x12\x35"
_ULOG_POS = (
    "vehicle_global_position:uint64_t timestamp;double lat;double lon;float alt;float alt_ellipsoid;"
    "bool lat_lon_valid;bool alt_valid;uint8_t[6] _padding0;"
)
# the GPS topic: the time only (beside a global position), PX4 >= 1.14's degrees, older integers
_ULOG_GPS = "sensor_gps:uint64_t timestamp;uint64_t time_utc_usec;uint8_t fix_type;uint8_t[7] _padding0;"
_ULOG_GPS_DEG = (
    "sensor_gps:uint64_t timestamp;uint64_t time_utc_usec;double latitude_deg;double longitude_deg;"
    "double altitude_msl_m;uint8_t fix_type;uint8_t[7] _padding0;"
)
_ULOG_GPS_INT = (
    "vehicle_gps_position:uint64_t timestamp;uint64_t time_utc_usec;int32_t lat;int32_t lon;int32_t alt;"
    "uint8_t fix_type;uint8_t[3] _padding0;"
)


def _ulog_msg(kind: str, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), ord(kind)) + payload


def write_ulog(
    path: Path,
    t,
    lon,
    lat,
    alt,
    epoch=None,
    *,
    boot_s: float = 45.0,
    valid=None,
    gps_every: int = 5,
    position: str = "global",
    fix=None,
) -> Path:
    """A PX4 ULog written message by message in the documented layout (a message's trailing
    ``_padding`` field declared in its format but not logged, as PX4 does).

    ``position``:

    - ``"global"``: ``vehicle_global_position`` (``lat``/``lon`` double degrees, ``alt`` float
      AMSL, ``timestamp`` µs since boot = boot + t; ``lat_lon_valid``/``alt_valid`` True unless
      ``valid`` gives one flag per fix) and, with an epoch, ``sensor_gps`` every ``gps_every``
      fixes with ``time_utc_usec``;
    - ``"gps_deg"``: ``sensor_gps`` alone, PX4 1.14's fields (``latitude_deg``,
      ``longitude_deg``, ``altitude_msl_m`` doubles) at every fix;
    - ``"gps_int"``: ``vehicle_gps_position`` alone, older PX4's fields (``lat``/``lon`` int32
      1e-7°, ``alt`` int32 mm) at every fix.

    GPS ``fix_type`` 3 (a 3D fix) unless ``fix`` gives one per fix; ``time_utc_usec`` 0 without
    an epoch.
    """
    out = bytearray(_ULOG_MAGIC + b"\x01" + struct.pack("<Q", round(boot_s * 1e6)))
    out += _ulog_msg("B", bytes(16) + struct.pack("<3Q", 0, 0, 0))  # flag bits: none set
    key = b"char[3] sys_name"
    out += _ulog_msg("I", bytes([len(key)]) + key + b"PX4")
    gps_fmt = {"global": _ULOG_GPS, "gps_deg": _ULOG_GPS_DEG, "gps_int": _ULOG_GPS_INT}[position]
    out += _ulog_msg("F", _ULOG_POS.encode())
    out += _ulog_msg("F", gps_fmt.encode())
    out += _ulog_msg("A", struct.pack("<BH", 0, 0) + b"vehicle_global_position")
    out += _ulog_msg("A", struct.pack("<BH", 0, 1) + gps_fmt.split(":")[0].encode())
    for k in range(len(t)):
        us = round((boot_s + float(t[k])) * 1e6)
        utc = 0 if epoch is None else round((float(epoch) + float(t[k])) * 1e6)
        ft = 3 if fix is None else int(fix[k])
        if position == "global":
            ok = True if valid is None else bool(valid[k])
            rec = struct.pack(
                "<QddffBB", us, float(lat[k]), float(lon[k]), float(alt[k]), float(alt[k]) + 28.0, ok, ok
            )
            out += _ulog_msg("D", struct.pack("<H", 0) + rec)
            if epoch is not None and k % gps_every == 0:
                out += _ulog_msg("D", struct.pack("<H", 1) + struct.pack("<QQB", us, utc, ft))
        elif position == "gps_deg":
            rec = struct.pack("<QQdddB", us, utc, float(lat[k]), float(lon[k]), float(alt[k]), ft)
            out += _ulog_msg("D", struct.pack("<H", 1) + rec)
        else:
            la, lo, al = round(float(lat[k]) * 1e7), round(float(lon[k]) * 1e7), round(float(alt[k]) * 1e3)
            out += _ulog_msg("D", struct.pack("<H", 1) + struct.pack("<QQiiiB", us, utc, la, lo, al, ft))
    path.write_bytes(bytes(out))
    return path
