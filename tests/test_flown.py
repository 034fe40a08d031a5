"""Flown logs read back: files written by the real libraries (pymavlink's packing, gpxpy) or by hand
in the documented layouts (ULog, dataflash) and read by :func:`fm2plan.inputs.flown.read_flown`
through pymavlink, DFReader, pyulog and gpxpy, compared with the flight they were made from.

The flight is the golden plan's own rows (``tests/data/golden/leader.csv``) with GPS noise, a gap
and an early stop (:func:`tests.flownlogs.flown_from_rows`); the reference values are the source
arrays, the tolerances each format's quantisation.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fm2plan.errors import InputError
from fm2plan.inputs.flown import FlownTrack, read_flown
from tests import flownlogs as fl

GOLDEN_CSV = Path(__file__).parent / "data" / "golden" / "leader.csv"
EPOCH = 1_780_000_000.25  # 2026-05-28, the UNIX time of the first fix
WRITERS = {
    "csv": fl.write_csv,
    "gpx": fl.write_gpx,
    "tlog": fl.write_tlog,
    "bin": fl.write_bin,
    "ulg": fl.write_ulog,
}
# (lon/lat degrees, alt metres, time seconds) each kind keeps: 1e-7° integers (a half step of
# rounding), mm / cm integers, ms / µs clocks; the CSV's 7 and 3 decimals; GPX and ULog doubles
# (ULog alt a float32)
QUANTUM = {
    "csv": (0.5e-7, 0.5e-3, 0.5e-3),
    "gpx": (1e-12, 1e-9, 1e-6),
    "tlog": (0.5e-7, 0.5e-3, 1e-3),
    "bin": (0.5e-7, 0.5e-2, 1e-6),
    "ulg": (1e-12, 1e-3, 1e-6),
    "pos": (0.5e-7, 1e-3, 1e-6),  # a dataflash POS: 1e-7° integers, a float32 altitude
    "ulg-int": (0.5e-7, 0.5e-3, 1e-6),  # older PX4 GPS topics: 1e-7° and mm integers
}
# the kinds that carry absolute time, and how closely: the tlog's prefix is the ground station's
# receive time (the writer's 4 ms of latency); the GPS week/ms of a .bin
EPOCH_TOL = {"gpx": 1e-6, "tlog": 0.01, "bin": 1e-3, "ulg": 1e-6}


@pytest.fixture(scope="module")
def rows():
    return fl.read_rows(GOLDEN_CSV)


@pytest.fixture(scope="module")
def flight(rows):
    """The plan flown with 2 m GPS noise, a 30 s lost link and a stop at 60 % of the plan."""
    stop = 0.6 * rows["t_s"][-1]
    return fl.flown_from_rows(rows, np.random.default_rng(7), gaps=((300.0, 330.0),), stop_s=stop)


def _check_same(tr: FlownTrack, t, lon, lat, alt, kind: str):
    q_deg, q_alt, q_t = QUANTUM[kind]
    assert tr.t_s.dtype == tr.lon.dtype == tr.lat.dtype == tr.alt_m.dtype == np.float64
    assert tr.t_s[0] == 0.0 and np.all(np.diff(tr.t_s) > 0)
    assert len(tr.t_s) == len(t)
    np.testing.assert_allclose(tr.lon, lon, rtol=0, atol=q_deg + 1e-12)
    np.testing.assert_allclose(tr.lat, lat, rtol=0, atol=q_deg + 1e-12)
    np.testing.assert_allclose(tr.alt_m, alt, rtol=0, atol=q_alt + 1e-9)
    np.testing.assert_allclose(tr.t_s, t - t[0], rtol=0, atol=q_t + 1e-9)


# ---------------------------------------------------------------------------------------------
# each kind, written by its library or in its documented layout, read back


@pytest.mark.parametrize("kind", list(WRITERS))
def test_each_kind_reads_back_the_flight_it_was_written_from(tmp_path, flight, kind):
    t, lon, lat, alt = flight
    # the flight has its gap and early stop: the reader must keep them, not fill them
    assert np.max(np.diff(t)) > 30.0
    path = WRITERS[kind](tmp_path / f"leader.{kind}", t, lon, lat, alt, EPOCH)
    tr = read_flown(path)
    assert (tr.name, tr.source, tr.path, tr.timed) == ("leader", kind, path, True)
    _check_same(tr, t, lon, lat, alt, kind)
    if kind == "csv":
        assert tr.epoch_s is None
    else:
        assert abs(tr.epoch_s - EPOCH) <= EPOCH_TOL[kind]


def test_mavlink1_tlog_reads_as_mavlink2(tmp_path, flight):
    t, lon, lat, alt = flight
    p = fl.write_tlog(tmp_path / "leader.tlog", t, lon, lat, alt, EPOCH, version=1)
    assert p.read_bytes()[8] == 0xFE  # the MAVLink 1 start byte after the first time prefix
    tr = read_flown(p)
    _check_same(tr, t, lon, lat, alt, "tlog")
    assert abs(tr.epoch_s - EPOCH) <= EPOCH_TOL["tlog"]


@pytest.mark.parametrize("unix_time", [False, True])
def test_tlog_without_global_position_reads_gps_raw_int(tmp_path, flight, unix_time):
    """A link that streams only the raw GPS: ``GPS_RAW_INT`` with a 3D fix, its ``time_usec``
    since boot (the epoch from the prefixes) or UNIX time (the epoch from it)."""
    t, lon, lat, alt = flight
    fix = np.full(len(t), 3)
    fix[:15] = 1
    fix[100:104] = 2
    p = fl.write_tlog(
        tmp_path / "leader.tlog", t, lon, lat, alt, EPOCH, message="GPS_RAW_INT", fix=fix, unix_time=unix_time
    )
    tr = read_flown(p)
    k = fix >= 3
    _check_same(tr, *(np.asarray(v)[k] for v in (t, lon, lat, alt)), "ulg-int")
    assert abs(tr.epoch_s - (EPOCH + t[15])) <= (1e-6 if unix_time else EPOCH_TOL["tlog"])


def test_the_plan_csv_itself_is_read_column_by_column(rows):
    tr = read_flown(GOLDEN_CSV)
    assert (tr.name, tr.source, tr.epoch_s) == ("leader", "csv", None)
    np.testing.assert_array_equal(tr.t_s, rows["t_s"] - rows["t_s"][0])
    for got, col in ((tr.lon, "lon"), (tr.lat, "lat"), (tr.alt_m, "alt_m")):
        np.testing.assert_array_equal(got, rows[col])


def test_sortie_csv_columns_are_ignored_and_repeated_rows_dropped(tmp_path, rows):
    """A sortie mission's CSV (``sortie``, ``phase`` after the numbers) with a row written twice,
    saved by a spreadsheet (a UTF-8 byte-order mark first)."""
    lines = GOLDEN_CSV.read_text().splitlines()
    out = [lines[0] + ",sortie,phase"]
    for k, line in enumerate(lines[1:]):
        out.append(line + (",1,takeoff" if k < 5 else ",1,survey"))
    out.insert(50, out[49])  # row 49 twice
    p = tmp_path / "follower-1.csv"
    p.write_text("\n".join(out) + "\n", encoding="utf-8-sig")
    tr = read_flown(p)
    assert tr.name == "follower-1"
    np.testing.assert_array_equal(tr.lat, rows["lat"])
    np.testing.assert_array_equal(tr.t_s, rows["t_s"] - rows["t_s"][0])


def test_the_same_flight_as_csv_and_tlog_gives_the_same_positions(tmp_path, flight):
    t, lon, lat, alt = flight
    a = read_flown(fl.write_csv(tmp_path / "leader.csv", t, lon, lat, alt))
    b = read_flown(fl.write_tlog(tmp_path / "leader.tlog", t, lon, lat, alt, EPOCH))
    assert len(a.t_s) == len(b.t_s)
    # both quantised to 1e-7° (CSV 7 decimals, MAVLink int32 1e-7°): within one step of each other
    np.testing.assert_allclose(a.lon, b.lon, rtol=0, atol=1e-7 + 1e-12)
    np.testing.assert_allclose(a.lat, b.lat, rtol=0, atol=1e-7 + 1e-12)
    np.testing.assert_allclose(a.alt_m, b.alt_m, rtol=0, atol=1e-3 + 1e-9)
    np.testing.assert_allclose(a.t_s, b.t_s, rtol=0, atol=1.5e-3)


def test_fm2plan_own_gpx_reads_as_its_uav_without_time(tmp_path, rows):
    """The ``gpx`` output as fm2plan writes it (one ``<trk>`` per sortie, no ``<time>``) through
    the real writer and a real planning frame (the golden plan's UTM zone)."""
    from fm2plan.core.model import Grid, Track
    from fm2plan.core.terrain import Terrain
    from fm2plan.io.flightplans import gpx

    grid = Grid(crs="EPSG:32619", x0=316_010.0, y0=4_902_810.0, cell=20.0, nx=110, ny=90)
    terrain = Terrain.from_array(np.zeros(grid.shape), grid)
    n = len(rows["t_s"])
    xyz = np.column_stack([rows["x_m"], rows["y_m"], rows["alt_m"]])
    z = np.zeros(n)
    track = Track("leader", rows["t_s"], xyz, z, z, z, z)
    sortie = np.where(np.arange(n) < n // 2, 1, 2)
    sortie[n // 2 - 3 : n // 2 + 3] = 0  # on the ground between the two: left out of the GPX
    p = tmp_path / "flown.gpx"
    p.write_text(gpx([track], terrain, name="golden leader", sorties=[sortie]))
    assert p.read_text().count("<trk>") == 2
    tr = read_flown(p)
    keep = sortie > 0
    assert (tr.name, tr.timed, tr.epoch_s) == ("leader", False, None)
    np.testing.assert_array_equal(tr.t_s, np.arange(keep.sum()))
    # x_m, y_m (3 decimals) projected again: the 7th decimal may turn the other way
    np.testing.assert_allclose(tr.lon, rows["lon"][keep], rtol=0, atol=1e-7 + 1e-12)
    np.testing.assert_allclose(tr.lat, rows["lat"][keep], rtol=0, atol=1e-7 + 1e-12)
    np.testing.assert_allclose(tr.alt_m, rows["alt_m"][keep], rtol=0, atol=0.005 + 1e-9)


def test_gpx_without_a_track_name_takes_the_file_stem(tmp_path, flight):
    t, lon, lat, alt = flight
    tr = read_flown(fl.write_gpx(tmp_path / "follower-2.gpx", t, lon, lat, alt, EPOCH, name=None))
    assert tr.name == "follower-2"


# ---------------------------------------------------------------------------------------------
# fixes without a position, repeats, truncation


@pytest.mark.parametrize("kind", ["csv", "gpx", "tlog", "bin", "ulg"])
def test_fixes_at_zero_zero_are_dropped_and_the_rest_kept(tmp_path, flight, kind):
    t, lon, lat, alt = (np.array(v) for v in flight)
    lost = np.zeros(len(t), bool)
    lost[:40] = True  # waiting for a fix on the ground
    lost[200:210] = True  # a dropout in flight
    lon[lost] = 0.0
    lat[lost] = 0.0
    tr = read_flown(WRITERS[kind](tmp_path / f"leader.{kind}", t, lon, lat, alt, EPOCH))
    k = ~lost
    _check_same(tr, t[k], lon[k], lat[k], alt[k], kind)
    if kind != "csv":  # t_s == 0 at the first kept fix
        assert abs(tr.epoch_s - (EPOCH + t[40])) <= EPOCH_TOL[kind]


def test_bin_gps_records_without_a_3d_fix_are_dropped(tmp_path, flight):
    t, lon, lat, alt = flight
    status = np.full(len(t), 3)
    status[:25] = 1  # no fix yet: ArduPilot logs the last position it has
    status[25:30] = 2  # a 2D fix
    tr = read_flown(fl.write_bin(tmp_path / "leader.bin", t, lon, lat, alt, EPOCH, status=status))
    _check_same(tr, t[30:], lon[30:], lat[30:], alt[30:], "bin")


def test_bin_without_gps_reads_pos(tmp_path, flight):
    t, lon, lat, alt = flight
    tr = read_flown(fl.write_bin(tmp_path / "leader.bin", t, lon, lat, alt, EPOCH, message="POS"))
    _check_same(tr, t, lon, lat, alt, "pos")
    assert tr.epoch_s is None  # POS has no GPS time


def test_ulog_samples_flagged_invalid_are_dropped(tmp_path, flight):
    t, lon, lat, alt = flight
    valid = np.ones(len(t), bool)
    valid[100:130] = False
    tr = read_flown(fl.write_ulog(tmp_path / "leader.ulg", t, lon, lat, alt, EPOCH, valid=valid))
    _check_same(tr, t[valid], lon[valid], lat[valid], alt[valid], "ulg")


@pytest.mark.parametrize("position, kind", [("gps_deg", "ulg"), ("gps_int", "ulg-int")])
def test_ulog_without_a_global_position_reads_the_gps(tmp_path, flight, position, kind):
    """Logs whose estimator position was not logged (PX4's GPS topic: 1.14's degrees, or older
    1e-7° / mm integers); samples without a 3D fix dropped."""
    t, lon, lat, alt = flight
    fix = np.full(len(t), 3)
    fix[:20] = 0
    fix[300:305] = 2
    p = fl.write_ulog(tmp_path / "leader.ulg", t, lon, lat, alt, EPOCH, position=position, fix=fix)
    tr = read_flown(p)
    k = fix >= 3
    _check_same(tr, *(np.asarray(v)[k] for v in (t, lon, lat, alt)), kind)
    assert abs(tr.epoch_s - (EPOCH + t[20])) <= 1e-6


def test_ulog_without_gps_time_has_no_epoch(tmp_path, flight):
    t, lon, lat, alt = flight
    tr = read_flown(fl.write_ulog(tmp_path / "leader.ulg", t, lon, lat, alt, None))
    assert tr.epoch_s is None
    _check_same(tr, t, lon, lat, alt, "ulg")


def test_tlog_messages_heard_twice_are_dropped(tmp_path, flight):
    """Two telemetry links: every fix logged twice, the second copy 0.3 s late (after the next)."""
    t, lon, lat, alt = (np.asarray(v) for v in flight)
    boot = np.round((120.0 + t) * 1e3).astype(np.int64)
    order = np.argsort(np.r_[t, t + 0.3], kind="stable")
    tt = np.r_[t, t + 0.3][order]
    two = [np.r_[v, v][order] for v in (lon, lat, alt, boot)]
    p = fl.write_tlog(tmp_path / "leader.tlog", tt, *two[:3], EPOCH, time_boot_ms=two[3])
    tr = read_flown(p)
    _check_same(tr, t, lon, lat, alt, "tlog")


def test_tlog_messages_delivered_late_are_put_back_in_order(tmp_path, flight):
    """A radio link retries: some fixes arrive up to 3 s after later ones (seen in real tlogs);
    the log's records stay in receive order, the track in the vehicle's time order."""
    t, lon, lat, alt = (np.asarray(v) for v in flight)
    rng = np.random.default_rng(5)
    recv = t + 0.004
    late = rng.choice(len(t), 40, replace=False)
    recv[late] += rng.uniform(0.5, 3.0, len(late))
    order = np.argsort(recv, kind="stable")
    boot = np.round((120.0 + t) * 1e3).astype(np.int64)
    assert np.any(np.diff(boot[order]) < 0)  # the log is out of the vehicle's order
    cols = [v[order] for v in (t, lon, lat, alt, boot, recv)]
    p = fl.write_tlog(tmp_path / "leader.tlog", *cols[:4], EPOCH, time_boot_ms=cols[4], received=cols[5])
    tr = read_flown(p)
    _check_same(tr, t, lon, lat, alt, "tlog")
    assert abs(tr.epoch_s - EPOCH) <= EPOCH_TOL["tlog"]  # the median receive delay: most are 4 ms


@pytest.mark.parametrize("kind", ["tlog", "bin", "ulg"])
def test_a_log_cut_short_is_read_up_to_its_last_whole_record(tmp_path, flight, kind):
    t, lon, lat, alt = flight
    path = WRITERS[kind](tmp_path / f"leader.{kind}", t, lon, lat, alt, EPOCH)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2 + 5])  # the logger stopped mid-record
    tr = read_flown(path)
    n = len(tr.t_s)
    assert 0.3 * len(t) < n < 0.7 * len(t)
    _check_same(tr, t[:n], lon[:n], lat[:n], alt[:n], kind)


# ---------------------------------------------------------------------------------------------
# bad input: one line naming the file


def _refused(path: Path, *words: str) -> str:
    with pytest.raises(InputError) as e:
        read_flown(path)
    msg = str(e.value)
    assert "\n" not in msg and str(path) in msg, msg
    for w in words:
        assert w in msg, msg
    return msg


@pytest.mark.parametrize("kind", list(WRITERS))
def test_random_bytes_are_refused(tmp_path, kind):
    p = tmp_path / f"leader.{kind}"
    p.write_bytes(np.random.default_rng(1).bytes(30_000))
    _refused(p)


@pytest.mark.parametrize("kind", list(WRITERS))
def test_an_empty_file_is_refused(tmp_path, kind):
    p = tmp_path / f"leader.{kind}"
    p.write_bytes(b"")
    _refused(p, "empty")


@pytest.mark.parametrize("kind", ["tlog", "bin", "ulg"])
def test_another_kind_under_the_suffix_is_refused(tmp_path, flight, kind):
    t, lon, lat, alt = flight
    other = {"tlog": fl.write_ulog, "bin": fl.write_gpx, "ulg": fl.write_bin}[kind]
    p = other(tmp_path / f"leader.{kind}", t, lon, lat, alt, EPOCH)
    _refused(p)


@pytest.mark.parametrize("kind", ["tlog", "bin", "ulg"])
def test_a_file_cut_inside_its_header_is_refused(tmp_path, flight, kind):
    t, lon, lat, alt = flight
    path = WRITERS[kind](tmp_path / f"leader.{kind}", t, lon, lat, alt, EPOCH)
    path.write_bytes(path.read_bytes()[:30])
    _refused(path)


def test_damaged_ulog_is_refused(tmp_path, flight):
    t, lon, lat, alt = flight
    path = fl.write_ulog(tmp_path / "leader.ulg", t, lon, lat, alt, EPOCH)
    data = path.read_bytes()
    mid = len(data) // 3
    path.write_bytes(data[:mid] + b"\x07" * 5 + data[mid:])  # 5 stray bytes: the records after misalign
    _refused(path, "corrupt")
    path.write_bytes(data[:mid] + b"\xff" * 7 + data[mid + 7 :])  # 7 bytes overwritten in a record
    _refused(path)


def test_damaged_bin_time_is_refused(tmp_path, flight):
    t, lon, lat, alt = (np.array(v) for v in flight)
    t[100] += 5e6  # a flipped bit in one TimeUS: 58 days forward, then back
    _refused(fl.write_bin(tmp_path / "leader.bin", t, lon, lat, alt, EPOCH), "fix 101", "forward")


def test_logs_without_position_messages_are_refused(tmp_path, flight):
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    t = flight[0]
    # a tlog of heartbeats only (a link that never sent positions)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    beats = b"".join(
        int((EPOCH + s) * 1e6).to_bytes(8, "big") + mav.heartbeat_encode(2, 3, 81, 4, 4).pack(mav)
        for s in range(20)
    )
    p = tmp_path / "hb.tlog"
    p.write_bytes(beats)
    _refused(p, "GLOBAL_POSITION_INT or GPS_RAW_INT")
    # a ULog whose only topic is the GPS time
    p = fl.write_ulog(tmp_path / "gps.ulg", t[:0], t[:0], t[:0], t[:0], EPOCH)
    _refused(p, "vehicle_global_position")
    # a dataflash log with its formats but no record
    p = fl.write_bin(tmp_path / "fmt.bin", t[:0], t[:0], t[:0], t[:0], EPOCH)
    _refused(p, "GPS or POS")
    # a GPX of waypoints, no track
    p = tmp_path / "wpt.gpx"
    p.write_text(
        '<?xml version="1.0"?>\n<gpx version="1.1" creator="t" xmlns="http://www.topografix.com/GPX/1/1">'
        '<wpt lat="44.26" lon="-71.30"><ele>700</ele></wpt></gpx>\n'
    )
    _refused(p, "trkpt")
    # a CSV of its header alone
    p = tmp_path / "leader.csv"
    p.write_text(GOLDEN_CSV.read_text().splitlines()[0] + "\n")
    _refused(p, "no position")


@pytest.mark.parametrize("kind", list(WRITERS))
def test_a_log_with_no_fix_is_refused(tmp_path, flight, kind):
    t, lon, lat, alt = flight
    z = np.zeros(len(t))
    _refused(WRITERS[kind](tmp_path / f"leader.{kind}", t, z, z, alt, EPOCH), "no GPS fix")


def test_bin_gps_without_a_3d_fix_is_refused(tmp_path, flight):
    t, lon, lat, alt = flight
    p = fl.write_bin(tmp_path / "leader.bin", t, lon, lat, alt, EPOCH, status=np.ones(len(t)))
    _refused(p, "no GPS fix", "Status")


@pytest.mark.parametrize("kind", list(WRITERS))
def test_time_going_backwards_is_refused(tmp_path, flight, kind):
    t, lon, lat, alt = (np.array(v) for v in flight)
    t[500:] -= 100.0  # a reboot, or a second log appended
    msg = _refused(WRITERS[kind](tmp_path / f"leader.{kind}", t, lon, lat, alt, EPOCH), "backwards")
    assert "fix 501 " in msg


def test_tlog_of_several_vehicles_is_refused(tmp_path, flight):
    t, lon, lat, alt = flight
    a = fl.write_tlog(tmp_path / "a.tlog", t, lon, lat, alt, EPOCH, sysid=1).read_bytes()
    lon = np.asarray(lon) + 0.002  # the second UAV 160 m to the east
    b = fl.write_tlog(tmp_path / "b.tlog", t, lon, lat, alt, EPOCH, sysid=2).read_bytes()
    p = tmp_path / "both.tlog"
    p.write_bytes(a + b)
    _refused(p, "several vehicles", "1 (", "2 (", "mavlogdump.py --source-system")
    # split as the message says, with pymavlink's own tool: each part is one vehicle's flight
    tool = Path(sys.executable).parent / "mavlogdump.py"
    if not tool.exists():
        pytest.skip("mavlogdump.py is not installed beside this Python")
    part = tmp_path / "uav-2.tlog"
    cmd = [sys.executable, str(tool), "--source-system", "2", "-o", str(part), str(p)]
    subprocess.run(cmd, check=True, capture_output=True)
    tr = read_flown(part)
    _check_same(tr, t, lon, lat, alt, "tlog")
    assert abs(tr.epoch_s - EPOCH) <= EPOCH_TOL["tlog"]


def test_gpx_of_several_uavs_is_refused(tmp_path, flight):
    import gpxpy

    t, lon, lat, alt = flight
    g = gpxpy.parse(fl.write_gpx(tmp_path / "a.gpx", t, lon, lat, alt, EPOCH, name="leader").read_text())
    h = gpxpy.parse(fl.write_gpx(tmp_path / "b.gpx", t, lon, lat, alt, EPOCH, name="follower-1").read_text())
    g.tracks.extend(h.tracks)
    p = tmp_path / "both.gpx"
    p.write_text(g.to_xml())
    _refused(p, "leader", "follower-1")


def test_gpx_with_time_on_some_points_only_is_refused(tmp_path, flight):
    import gpxpy

    t, lon, lat, alt = flight
    g = gpxpy.parse(fl.write_gpx(tmp_path / "a.gpx", t, lon, lat, alt, EPOCH).read_text())
    g.tracks[0].segments[0].points[10].time = None
    p = tmp_path / "leader.gpx"
    p.write_text(g.to_xml())
    _refused(p, "1 of", "<time>")


def test_csv_errors_name_the_line_and_column(tmp_path):
    lines = GOLDEN_CSV.read_text().splitlines()
    p = tmp_path / "leader.csv"
    p.write_text("\n".join(["t_s,x_m,y_m,lat,alt_m", *lines[1:5]]) + "\n")
    _refused(p, "no column lon")
    bad = lines[3].split(",")
    bad[4] = "north"
    p.write_text("\n".join([lines[0], lines[1], lines[2], ",".join(bad)]) + "\n")
    _refused(p, "line 4", "lat", "north")


def test_unknown_suffix_and_missing_file_are_refused(tmp_path):
    p = tmp_path / "leader.kml"
    p.write_text("<kml/>")
    _refused(p, "'.kml'", ".tlog")
    _refused(tmp_path / "absent.tlog", "not found")


def test_importing_the_readers_loads_no_log_library():
    code = (
        "import sys, fm2plan.inputs.flown, fm2plan.cli; "
        "print(sorted(m for m in ('gpxpy', 'pymavlink', 'pyulog') if m in sys.modules))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "[]"


# ---------------------------------------------------------------------------------------------
# the shared rules as invariants, on random logs


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    steps=st.lists(st.sampled_from([0.0, 0.1, 0.5, 1.0, 7.0, 45.0]), min_size=1, max_size=60),
    lost=st.lists(st.booleans(), min_size=61, max_size=61),
    kind=st.sampled_from(["tlog", "bin", "ulg"]),
)
def test_repeats_and_lost_fixes_leave_the_first_fix_of_each_time(tmp_path_factory, steps, lost, kind):
    """Any log of non-decreasing times, some fixes at 0,0: the track is the fixes with a position,
    the first of each time, in order, times from the first of them (or refused if none)."""
    t = np.r_[0.0, np.cumsum(steps)]
    n = len(t)
    k = np.arange(n)
    lon = -71.30 + 1e-4 * k
    lat = 44.26 + 2e-4 * np.sin(k)
    alt = 700.0 + 0.5 * k
    gone = np.asarray(lost[:n])
    lon[gone] = 0.0
    lat[gone] = 0.0
    path = WRITERS[kind](tmp_path_factory.mktemp("h") / f"u.{kind}", t, lon, lat, alt, EPOCH)
    keep = ~gone
    if not keep.any():
        _refused(path, "no GPS fix")
        return
    tk = t[keep]
    first = np.r_[True, np.diff(tk) > 0]
    want = tuple(v[keep][first] for v in (t, lon, lat, alt))
    tr = read_flown(path)
    _check_same(tr, *want, kind)
    assert abs(tr.epoch_s - (EPOCH + want[0][0])) <= EPOCH_TOL[kind]
