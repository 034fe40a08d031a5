"""The CLI's messages: help pages as rio's and git's read, the README's command table, the
interrupt line, full disks and coordinates far off the DEM (one line, exit 1)."""

from __future__ import annotations

import re
import shutil

import pytest
from typer.testing import CliRunner

from fm2plan.cli import app


def _commands():
    import typer.main

    group = typer.main.get_command(app)
    return group, dict(group.commands)


def _help(*args) -> str:
    r = CliRunner().invoke(app, [*args, "--help"], env={"COLUMNS": "200", "NO_COLOR": "1"}, color=False)
    assert r.exit_code == 0, r.output
    return r.output


def test_every_help_page_reads_like_rio():
    group, commands = _commands()
    pages = {"fm2plan": _help()} | {name: _help(name) for name in commands}
    for name, page in pages.items():
        assert "<bool>" not in page and "<str>" not in page and "<path>" not in page, name
        assert not re.search(r"<\w[\w ]*>", page), f"{name}: a type in angle brackets: {page}"
        assert not re.search(r"\{[a-z_]+\}", page), f"{name}: a lowercase {{metavar}}: {page}"
        assert not re.search(r"\{[A-Z_.]+\}", page), f"{name}: a braced {{METAVAR}}: {page}"
        assert "--help" in page
    for name, cmd in commands.items():
        page = pages[name]
        usage = next(line for line in page.splitlines() if "Usage:" in line)
        for p in cmd.params:
            if p.param_type_name == "argument":
                shown = p.metavar or p.name
                assert shown == shown.upper(), f"{name}: positional {shown} not in upper case"
                assert shown in usage, f"{name}: {shown} not on the usage line {usage!r}"
            elif p.param_type_name == "option":
                long = max(p.opts, key=len)
                line = next(x for x in page.splitlines() if long in x)
                if p.is_flag:  # a flag alone: `--overwrite`, nothing after it but its help
                    after = line.split(long, 1)[1].split()
                    assert not after or not after[0].isupper() or after[0].startswith("-"), line
                else:  # a value's metavar in upper case: `--out DIR`
                    assert re.search(re.escape(long) + r"(\s+-\w)?\s+[A-Z][A-Z_.]*\b", line), line


def test_flags_have_no_metavar_and_values_have_one():
    _, commands = _commands()
    run = _help("run")
    assert re.search(r"--out\s+DIR", run) and re.search(r"--workers\s+N", run)
    assert re.search(r"Usage: .*run \[OPTIONS\] MISSION\s*$", run, re.M)
    assert re.search(r"Usage: .*batch \[OPTIONS\] MISSION\.\.\.\s*$", _help("batch"), re.M)
    assert re.search(r"--mixture\s+FILE", _help("skeleton"))
    assert re.search(r"Usage: .*view \[OPTIONS\] OUTDIR\s*$", _help("view"), re.M)


def _interrupt_at(cmd: list[str], stage: str, cwd, clean=None) -> tuple[int, str]:
    """:func:`_interrupt_once`, again (up to 5 times, ``clean()`` between) when the signal came
    too late: on a loaded machine this process may read the progress lines only after the
    command has finished (exit 0), and a SIGINT during the interpreter's teardown (its handlers
    already restored to the default) kills it with -SIGINT, after its outputs were written
    whole."""
    import signal

    for _ in range(5):
        code, err = _interrupt_once(cmd, stage, cwd)
        # 0: the command had finished before the signal came (this process read its progress
        # late, the machine busy); -SIGINT: it came in the interpreter's teardown
        if code not in (0, -signal.SIGINT):
            break
        if clean is not None:
            clean()
    return code, err


def _interrupt_once(cmd: list[str], stage: str, cwd) -> tuple[int, str]:
    """Run ``fm2plan *cmd`` in its own process group, send it SIGINT (as Ctrl-C sends the
    whole group) once its progress shows ``stage`` running; its exit code and stderr."""
    import os
    import signal
    import subprocess
    import sys
    import time

    p = subprocess.Popen(
        [sys.executable, "-m", "fm2plan", *cmd],
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        text=True,
        cwd=cwd,
        start_new_session=True,
    )
    seen = []
    try:
        for line in p.stderr:
            seen.append(line)
            if line.startswith(stage):
                break
        else:
            raise AssertionError(f"{stage} never ran: {''.join(seen)}")
        time.sleep(0.3)  # inside the stage, not at its first line
        os.killpg(p.pid, signal.SIGINT)
        rest = p.stderr.read()
        return p.wait(timeout=120), "".join(seen) + rest
    finally:
        if p.poll() is None:
            p.kill()


@pytest.fixture(scope="module")
def golden_mission(tmp_path_factory):
    from tests import golden

    return golden.make_mission(tmp_path_factory.mktemp("golden"))


def _warm(golden_mission) -> None:
    """The command's kernels compiled and cached first (a fresh clone has none): a SIGINT while
    numba's LLVM compiles one meets LLVM's own signal handler, which ends the process (-2)
    before Python sees it; the stage timings are then the cached ones the tests count on."""
    import subprocess
    import sys

    warm = golden_mission.parent / "warm"
    cmd = [sys.executable, "-m", "fm2plan", "run", str(golden_mission), "-q", "--overwrite"]
    subprocess.run([*cmd, "--out", str(warm)], check=True, capture_output=True)
    shutil.rmtree(warm, True)


def test_an_interrupted_run_says_nothing_was_written_and_leaves_no_folder(golden_mission):
    _warm(golden_mission)
    out = golden_mission.parent / "out"
    code, err = _interrupt_at(
        ["run", str(golden_mission)], "[4/", golden_mission.parent, clean=lambda: shutil.rmtree(out, True)
    )
    assert code == 130, err
    last = err.strip().splitlines()[-1]
    assert last == f"interrupted: nothing written ({out.resolve()} not created)", err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert not out.exists()


def test_an_interrupted_stage_command_says_its_file_was_not_created(golden_mission, tmp_path):
    _warm(golden_mission)
    out = tmp_path / "formation.geojson"
    # the signal in the skeleton stage (0.7 s here): the golden mission's smoothing and formation
    # take 0.3 s together on a warm cache, so a signal 0.3 s into the smoothing met the
    # interpreter's teardown (its handlers back to the default: -SIGINT) on every retry
    code, err = _interrupt_at(
        ["formation", str(golden_mission), "-o", str(out)], "[2/", tmp_path, clean=lambda: out.unlink(True)
    )
    assert code == 130, err
    assert err.strip().splitlines()[-1] == f"interrupted: nothing written ({out} not created)", err
    assert list(tmp_path.iterdir()) == []


def test_an_interrupted_overwrite_leaves_the_earlier_outputs_as_they_were(golden_mission, tmp_path):
    out = tmp_path / "earlier"
    out.mkdir()
    (out / "report.json").write_text('{"an": "earlier run"}\n')
    (out / "notes.txt").write_text("the crew's notes\n")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    cmd = ["run", str(golden_mission), "--out", str(out), "--overwrite"]

    def restore():  # the run finished before the signal: the earlier outputs back
        shutil.rmtree(out)
        out.mkdir()
        for name, data in before.items():
            (out / name).write_bytes(data)

    code, err = _interrupt_at(cmd, "[5/", golden_mission.parent, clean=restore)
    assert code == 130, err
    assert err.strip().splitlines()[-1] == f"interrupted: nothing written ({out} left as it was)", err
    assert "Traceback" not in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # no stage folder left either


def _extents(text: str) -> list[tuple[float, float, float, float]]:
    """The ``lon W to E, lat S to N`` boxes in a message, as (W, S, E, N)."""
    num = r"(-?\d+\.\d+)"
    pat = rf"lon {num} to {num}, lat {num} to {num}"
    return [(float(w), float(s), float(e), float(n)) for w, e, s, n in re.findall(pat, text)]


def _gauss_raster(path, centre_lonlat, *, px=0.0005, n=40):
    """A probability GeoTIFF in EPSG:4326: a Gaussian blob, ``n``×``n`` pixels around a point."""
    import numpy as np
    import rasterio
    from rasterio.transform import from_origin

    lon0, lat0 = centre_lonlat
    t = from_origin(lon0 - 0.5 * n * px, lat0 + 0.5 * n * px, px, px)
    i = np.arange(n) - 0.5 * (n - 1)
    g = np.exp(-(i[None, :] ** 2 + i[:, None] ** 2) / (2 * (n / 6) ** 2)).astype(np.float32)
    with rasterio.open(
        path, "w", driver="GTiff", width=n, height=n, count=1, dtype="float32", crs="EPSG:4326", transform=t
    ) as dst:
        dst.write(g, 1)
    return path


def test_a_probability_raster_off_the_dem_fails_validate_and_run_with_both_extents(golden_mission, tmp_path):
    import rasterio
    import yaml
    from rasterio.warp import transform_bounds

    m = yaml.safe_load(golden_mission.read_text())
    dem = (golden_mission.parent / m["terrain"]["dem"]).resolve()
    with rasterio.open(dem) as src:
        dem_box = transform_bounds(src.crs, "EPSG:4326", *src.bounds, densify_pts=101)
    centre = (0.5 * (dem_box[0] + dem_box[2]), 0.5 * (dem_box[1] + dem_box[3]))
    on = _gauss_raster(tmp_path / "on.tif", centre)
    off = _gauss_raster(tmp_path / "off.tif", (centre[0] + 0.5, centre[1]))
    with rasterio.open(off) as src:
        off_box = tuple(src.bounds)

    def mission_with(raster):
        doc = dict(m, terrain=dict(m["terrain"], dem=str(dem)), probability={"raster": str(raster)})
        doc["coverage"] = {k: v for k, v in m["coverage"].items() if k != "start"}
        doc["output"] = dict(m["output"], dir=str(tmp_path / f"out-{raster.stem}"))
        p = tmp_path / f"{raster.stem}.yaml"
        p.write_text(yaml.safe_dump(doc))
        return p

    r = CliRunner().invoke(app, ["validate", str(mission_with(on))])
    assert r.exit_code == 0, r.output
    bad = mission_with(off)
    lines = []
    for cmd in (["validate", str(bad)], ["run", str(bad), "-q"]):
        r = CliRunner().invoke(app, cmd)
        assert r.exit_code == 1, r.output
        assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
        line = r.stderr.strip()
        assert line.startswith("error: probability.raster does not overlap the DEM"), line
        assert line.endswith(f"({off})")
        got = _extents(line)
        assert len(got) == 2, line
        assert got[0] == pytest.approx(off_box, abs=1e-5)  # the raster, as rasterio reads it
        assert got[1] == pytest.approx(dem_box, abs=1e-4)  # the DEM, in lon/lat
        lines.append(line)
    assert lines[0] == lines[1]  # run says what validate says
    assert not (tmp_path / "out-off").exists()


_FAR = {"lon 0 lat 0": (0.0, 0.0), "5 degrees east": (-66.29, 44.2636), "lat 95": (-71.29, 95.0)}
_FIELDS = ("launch.at", "landing.at", "coverage.start", "airspace.no_fly", "airspace.obstacles", "gaussians")


def _far_mission(m: dict, field: str, pt, folder) -> dict:
    """The golden mission with one user-given coordinate moved to ``pt``."""
    import json

    lon, lat = pt
    doc = dict(m, terrain=dict(m["terrain"], dem=str(folder.parent / m["terrain"]["dem"])))
    site = [-71.2915, 44.2636]  # on the DEM
    if field == "launch.at":
        doc["launch"] = {"at": [lon, lat]}
    elif field == "landing.at":
        doc["launch"], doc["landing"] = {"at": site}, {"at": [lon, lat]}
    elif field == "coverage.start":
        doc["coverage"] = dict(m["coverage"], start=[lon, lat])
    elif field == "airspace.no_fly":
        ring = [[lon, lat], [lon + 0.001, lat], [lon + 0.001, lat - 0.001], [lon, lat]]
        fc = {"type": "Polygon", "coordinates": [ring]}
        path = folder / "no_fly.geojson"
        path.write_text(json.dumps({"type": "FeatureCollection", "features": [_feature(fc, {})]}))
        doc["airspace"] = {"no_fly": str(path)}
    elif field == "airspace.obstacles":
        path = folder / "obstacles.geojson"
        fc = {"type": "Point", "coordinates": [lon, lat]}
        path.write_text(
            json.dumps({"type": "FeatureCollection", "features": [_feature(fc, {"height_m": 60})]})
        )
        doc["airspace"] = {"obstacles": str(path)}
    else:
        doc["probability"] = {
            "gaussians": {"crs": "EPSG:4326", "components": [{"mean": [lon, lat], "sigma_m": [200, 100]}]}
        }
    doc["output"] = dict(m["output"], dir=str(folder / "out"))
    return doc


def _feature(geometry, props):
    return {"type": "Feature", "properties": props, "geometry": geometry}


@pytest.mark.parametrize("where", list(_FAR))
@pytest.mark.parametrize("field", _FIELDS)
def test_a_coordinate_far_off_the_dem_is_one_line_naming_the_field(golden_mission, tmp_path, field, where):
    import yaml

    m = yaml.safe_load(golden_mission.read_text())
    folder = tmp_path / "m"
    folder.mkdir()
    doc = _far_mission(m, field, _FAR[where], folder)
    # tmp_path/m/../dem.tif: the golden DEM beside its mission
    doc["terrain"]["dem"] = str(golden_mission.parent / m["terrain"]["dem"])
    p = folder / "far.yaml"
    p.write_text(yaml.safe_dump(doc))
    key = "probability.gaussians" if field == "gaussians" else field
    for cmd in (["validate", str(p)], ["run", str(p), "-q"]):
        r = CliRunner().invoke(app, cmd)
        lines = r.stderr.strip().splitlines()
        assert r.exit_code == 1, (cmd, r.output)
        assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
        assert "Traceback" not in r.output
        assert key in lines[0], lines[0]
        assert not (folder / "out").exists()


@pytest.fixture
def full_disk(tmp_path):
    """A 64 KiB tmpfs (a disk the outputs cannot fit on); skipped where it cannot be mounted."""
    import shutil
    import subprocess

    d = tmp_path / "full"
    d.mkdir()
    if shutil.which("mount") is None:
        pytest.skip("no mount command")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(d)], capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    try:
        yield d
    finally:
        subprocess.run(["umount", str(d)], capture_output=True)


def _fm2plan(*args, cwd=None):
    import subprocess
    import sys

    return subprocess.run(
        [sys.executable, "-m", "fm2plan", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


def _one_error_line(r) -> str:
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr and len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    return lines[0]


def test_a_run_onto_a_full_disk_is_one_line_and_leaves_the_earlier_outputs(golden_mission, full_disk):
    out = full_disk / "out"
    out.mkdir()
    (out / "report.json").write_text('{"an": "earlier run"}\n')
    r = _fm2plan("run", golden_mission, "--out", out, "--overwrite", "-q")
    line = _one_error_line(r)
    assert line.startswith(f"error: no space left on device writing {out} ("), line
    assert line.endswith("; nothing written)"), line
    assert sorted(p.name for p in full_disk.rglob("*")) == ["out", "report.json"]  # no stage left
    assert (out / "report.json").read_text() == '{"an": "earlier run"}\n'


def test_a_batch_onto_a_full_disk_reports_the_mission_and_leaves_nothing(golden_mission, full_disk):
    r = _fm2plan("batch", golden_mission, "--out", full_disk / "b")
    assert r.returncode == 1 and "Traceback" not in r.stderr + r.stdout, r.stderr
    row = next(x for x in r.stdout.splitlines() if x.startswith(golden_mission.name))
    assert f"error: no space left on device writing {full_disk / 'b' / 'golden'} (" in row, row
    assert list(full_disk.iterdir()) == []


@pytest.mark.skipif(not __import__("os").path.exists("/dev/full"), reason="no /dev/full")
def test_a_stage_file_onto_a_full_device_is_one_line(golden_mission, tmp_path):
    """/dev/full: every write fails with ENOSPC (a real device, the seam of special files and of
    standard output)."""
    line = _one_error_line(_fm2plan("fit", golden_mission, "-o", "/dev/full", "-q"))
    assert line == "error: no space left on device writing /dev/full (nothing written)"
    with open("/dev/full", "w") as full:
        import subprocess
        import sys

        r = subprocess.run(
            [sys.executable, "-m", "fm2plan", "fit", str(golden_mission), "-q"],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            timeout=600,
        )
    line = _one_error_line(r)
    assert line == "error: no space left on device writing standard output (the output is cut short)"


def _readme_rows() -> dict[str, str]:
    """The README's command table: command name -> its first cell (the synopsis)."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    section = text.split("## Commands", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines():
        m = re.match(r"\| `fm2plan (\w+)([^`]*)` \|", line)
        if m:
            rows[m.group(1)] = m.group(1) + m.group(2).replace("\\|", "|")
    return rows


def test_the_readme_command_table_lists_every_command_and_its_options():
    group, commands = _commands()
    rows = _readme_rows()
    assert set(rows) == set(commands), f"README rows {sorted(rows)} vs commands {sorted(commands)}"
    for name, cmd in commands.items():
        synopsis = rows[name]
        shown = set(re.findall(r"(?<![\w-])(--?[a-z][\w-]*)", synopsis))
        real = set()
        for p in cmd.params:
            if p.param_type_name == "option":
                real |= set(p.opts)
            else:
                assert (p.metavar or p.name.upper()) in synopsis, f"{name}: {p.metavar} not in {synopsis!r}"
        # each option by one of its names (-o or --output), no option that does not exist
        for p in cmd.params:
            if p.param_type_name == "option":
                assert set(p.opts) & shown, f"README's {name} row lacks {p.opts[0]}: {synopsis!r}"
        assert shown <= real, f"README's {name} row names options that do not exist: {shown - real}"
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    for p in group.params:  # the root's own options are documented too
        assert max(p.opts, key=len) in readme, p.opts


def test_stage_commands_print_progress_as_run_does(golden_mission, tmp_path):
    out = tmp_path / "zz.geojson"
    r = CliRunner().invoke(app, ["zigzag", str(golden_mission), "-o", str(out)])
    assert r.exit_code == 0, r.output
    lines = [x for x in r.stderr.splitlines() if x.startswith("[")]
    assert lines == ["[1/3] fit", "[2/3] skeleton", "[3/3] zigzag"], r.stderr
    assert out.read_text().startswith("{")
    r = CliRunner().invoke(app, ["smooth", str(golden_mission), "--zigzag", str(out), "-q"])
    assert r.exit_code == 0 and r.stderr == "", r.stderr
    r = CliRunner().invoke(
        app, ["smooth", str(golden_mission), "--zigzag", str(out), "-o", str(tmp_path / "s")]
    )
    assert r.exit_code == 0, r.output
    assert [x for x in r.stderr.splitlines() if x.startswith("[")] == ["[1/1] smooth"], r.stderr


@pytest.fixture(scope="module")
def teams_mission(tmp_path_factory):
    """A two-team mission (tests/test_teams.py's scenario), CSV only, and a folder it was run to."""
    import yaml

    from tests.scenarios import make_scenario

    folder = tmp_path_factory.mktemp("teams")
    path = make_scenario(folder, 11, kind="ridged", vehicle="multirotor", shape="line")
    m = yaml.safe_load(path.read_text())
    m["output"]["formats"] = ["csv"]
    m["teams"] = {"count": 2}
    path.write_text(yaml.safe_dump(m, sort_keys=False))
    ok = folder / "ok"
    r = CliRunner().invoke(app, ["run", str(path), "--out", str(ok), "-q"])
    assert r.exit_code == 0, r.output
    return path, ok


def _pages(folder) -> int:
    """Bytes the files under ``folder`` take on a tmpfs (whole 4 KiB pages)."""
    return sum(-(-p.stat().st_size // 4096) * 4096 for p in folder.rglob("*") if p.is_file())


def _mount(d, size: int):
    import subprocess

    d.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(d)], capture_output=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")


def test_a_several_team_run_is_written_whole_or_not_at_all(teams_mission, tmp_path):
    """A disk with room for team-1's folder, not team-2's: team-1's committed files are taken
    back, the file of an earlier run that one of them replaced is put back, no folder is left."""
    import subprocess

    path, ok = teams_mission
    earlier = b"t_s,an earlier run\n"
    full = tmp_path / "full"
    _mount(full, _pages(ok / "team-1") + 3 * 4096)
    try:
        out = full / "out"
        (out / "team-1").mkdir(parents=True)
        (out / "team-1" / "leader.csv").write_bytes(earlier)
        r = _fm2plan("run", path, "--out", out, "--overwrite", "-q")
        line = _one_error_line(r)
        assert line.startswith(f"error: no space left on device writing {out / 'team-2'} ("), line
        left = sorted(str(p.relative_to(full)) for p in full.rglob("*"))
        assert left == ["out", "out/team-1", "out/team-1/leader.csv"], left
        assert (out / "team-1" / "leader.csv").read_bytes() == earlier
    finally:
        subprocess.run(["umount", str(full)], capture_output=True)


@pytest.mark.skipif(not __import__("os").path.exists("/dev/full"), reason="no /dev/full")
def test_a_page_onto_a_full_device_is_one_line(teams_mission, tmp_path):
    _, ok = teams_mission
    line = _one_error_line(_fm2plan("view", ok / "team-1", "-o", "/dev/full", "-q"))
    assert line == "error: no space left on device writing /dev/full (nothing written)"
