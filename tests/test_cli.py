"""CLI end to end on the golden mission: every command's exit codes, messages and outputs.

Runs the real pipeline (real GeoTIFF, real fits, real FM²) with Typer's CliRunner.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.io import outputs
from fm2plan.mission import load_mission
from tests import golden

runner = CliRunner()


def invoke(*args, input=None):
    return runner.invoke(app, [str(a) for a in args], input=input)


@pytest.fixture(scope="module")
def mission(tmp_path_factory) -> Path:
    return golden.make_mission(tmp_path_factory.mktemp("golden"))


@pytest.fixture(scope="module")
def run_out(mission) -> Path:
    r = invoke("run", mission, "-q")
    assert r.exit_code == 0, r.output
    return mission.parent / "out"


def _trajectories(fc: dict) -> dict[str, np.ndarray]:
    return {
        f["properties"]["uav"]: np.array(f["geometry"]["coordinates"])
        for f in fc["features"]
        if f["properties"]["kind"] == "trajectory"
    }


def test_run_writes_the_whole_output_set(run_out, mission):
    names = outputs.planned_files(load_mission(mission))
    assert sorted(p.name for p in run_out.iterdir()) == sorted(names)
    fc = json.loads((run_out / "mission.geojson").read_text())
    kinds = {f["properties"]["kind"] for f in fc["features"]}
    assert kinds == {"zone", "medial_axis", "zigzag", "trajectory"}
    assert set(_trajectories(fc)) == {"leader", "follower-1", "follower-2"}
    header = (run_out / "leader.csv").read_text().splitlines()[0]
    assert header == "t_s,x_m,y_m,lon,lat,alt_m,agl_m,rel_speed,speed_mps,vz_mps"
    assert (run_out / "leader.waypoints").read_text().startswith("QGC WPL 110")
    assert json.loads((run_out / "leader.plan").read_text())["fileType"] == "Plan"
    assert (run_out / "mission.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_run_output_matches_the_golden_files(run_out):
    problems = golden.compare(run_out)
    assert problems == [], "\n".join(problems[:10]) + "\n(make golden regenerates on purpose)"


def test_run_report_invariants(run_out, mission):
    m = load_mission(mission)
    rep = json.loads((run_out / "report.json").read_text())
    assert rep["crs"] == "EPSG:32619"
    assert rep["min_separation_m"] >= m.formation.min_separation_m - 1e-6
    for u in rep["uavs"]:
        assert u["min_agl_m"] >= m.flight.min_agl_m - 1e-6
    cov = rep["coverage"]
    assert cov["pos"] == pytest.approx(cov["poa_area"] * cov["pod"])
    assert cov["pod"] >= 0.9


def test_run_refuses_to_overwrite_and_leaves_files_untouched(run_out, mission):
    before = (run_out / "report.json").read_bytes()
    r = invoke("run", mission, "-q")
    assert r.exit_code == 1
    assert "output exists" in r.stderr and "--overwrite" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert (run_out / "report.json").read_bytes() == before


def test_run_same_mission_same_bytes(run_out, mission, tmp_path):
    r = invoke("run", mission, "--out", tmp_path / "again", "-q")
    assert r.exit_code == 0, r.output
    for name in outputs.planned_files(load_mission(mission)):
        if name == "report.json":
            a = json.loads((run_out / name).read_text())
            b = json.loads((tmp_path / "again" / name).read_text())
            a.pop("timings_s"), b.pop("timings_s")
            assert a == b
        else:
            assert (run_out / name).read_bytes() == (tmp_path / "again" / name).read_bytes(), name


def test_stage_pipeline_gives_the_same_trajectories_as_run(run_out, mission):
    r = invoke("fit", mission)
    assert r.exit_code == 0, r.stderr
    r = invoke("skeleton", mission, "--mixture", "-", input=r.stdout)
    assert r.exit_code == 0, r.stderr
    r = invoke("zigzag", mission, "--skeleton", "-", input=r.stdout)
    assert r.exit_code == 0, r.stderr
    r = invoke("smooth", mission, "--zigzag", "-", input=r.stdout)
    assert r.exit_code == 0, r.stderr
    r = invoke("formation", mission, "--leader", "-", input=r.stdout)
    assert r.exit_code == 0, r.stderr
    piped = _trajectories(json.loads(r.stdout))
    ran = _trajectories(json.loads((run_out / "mission.geojson").read_text()))
    assert set(piped) == set(ran)
    for uav in ran:
        np.testing.assert_array_equal(piped[uav], ran[uav])


def test_stage_without_input_computes_upstream_itself(mission):
    a = invoke("zigzag", mission)
    fit = invoke("fit", mission)
    sk = invoke("skeleton", mission, "--mixture", "-", input=fit.stdout)
    b = invoke("zigzag", mission, "--skeleton", "-", input=sk.stdout)
    assert a.exit_code == b.exit_code == 0
    assert a.stdout == b.stdout


def test_stage_output_file_and_overwrite(mission, tmp_path):
    out = tmp_path / "mix.json"
    r = invoke("fit", mission, "-o", out)
    assert r.exit_code == 0 and r.stdout == ""
    first = out.read_text()
    assert json.loads(first)["fm2plan"]["type"] == "mixture"
    r = invoke("fit", mission, "-o", out)
    assert r.exit_code == 1 and "--overwrite" in r.stderr
    assert invoke("fit", mission, "-o", out, "--overwrite").exit_code == 0
    assert out.read_text() == first


def test_stage_rejects_the_wrong_kind_of_file(mission, tmp_path):
    mix = tmp_path / "mix.json"
    invoke("fit", mission, "-o", mix)
    r = invoke("zigzag", mission, "--skeleton", mix)
    assert r.exit_code == 1
    assert r.stderr.startswith("error: ") and "expected" in r.stderr and str(mix) in r.stderr
    r = invoke("smooth", mission, "--zigzag", tmp_path / "nope.geojson")
    assert r.exit_code == 1 and "file not found" in r.stderr
    r = invoke("formation", mission, "--leader", "-", input="")
    assert r.exit_code == 1 and "standard input" in r.stderr
    r = invoke("skeleton", mission, "--mixture", "-", input="{not json")
    assert r.exit_code == 1 and r.stderr.startswith("error: ")


def test_validate_and_usage(mission):
    r = invoke("validate", mission)
    assert r.exit_code == 0 and "mission golden: ok" in r.stdout
    assert invoke("run").exit_code == 2
    assert invoke("fit", mission, "--bogus").exit_code == 2


def test_failing_stage_leaves_no_output(mission, tmp_path):
    text = mission.read_text().replace("area: {mass: 0.8}", "area: {density: 1.0}")
    bad = mission.parent / "impossible.yaml"
    bad.write_text(text)
    out = tmp_path / "never"
    r = invoke("run", bad, "--out", out, "-q")
    assert r.exit_code == 1
    assert r.stderr.startswith("error: ") and len(r.stderr.strip().splitlines()) == 1
    assert not out.exists() or list(out.iterdir()) == []


def test_unusable_output_folder_fails_before_planning(mission, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("mine")
    r = invoke("run", mission, "--out", blocker / "sub", "-q")
    assert r.exit_code == 1 and r.stderr.startswith("error: cannot create output folder")
    r = invoke("run", mission, "--out", blocker, "-q")
    assert r.exit_code == 1 and "output folder is a file" in r.stderr
    assert blocker.read_text() == "mine"
    out = tmp_path / "out"
    (out / "report.json").mkdir(parents=True)  # a folder where a file must go
    r = invoke("run", mission, "--out", out, "--overwrite", "-q")
    assert r.exit_code == 1 and "in the way of output report.json" in r.stderr


def test_output_to_a_fifo_or_device_is_written_not_replaced(mission, tmp_path):
    import os
    import stat
    import threading

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = {}
    reader = threading.Thread(target=lambda: got.setdefault("text", fifo.read_text()))
    reader.start()
    r = invoke("fit", mission, "-o", fifo, "--overwrite")
    reader.join(timeout=60)
    assert r.exit_code == 0, r.stderr
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)  # still a FIFO
    assert '"mixture"' in got["text"]
    assert invoke("fit", mission, "-o", "/dev/null").exit_code == 0
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_stage_file_of_another_grid_is_refused(mission, tmp_path):
    other = mission.parent / "coarser.yaml"
    other.write_text(mission.read_text().replace("cell_m: 20", "cell_m: 25"))
    sk = tmp_path / "zones.geojson"
    assert invoke("skeleton", mission, "-o", sk).exit_code == 0
    r = invoke("zigzag", other, "--skeleton", sk)
    assert r.exit_code == 1 and r.stderr.startswith("error: ") and str(sk) in r.stderr


def test_progress_lines_without_a_terminal(mission, tmp_path):
    r = invoke("run", mission, "--out", tmp_path / "p")
    assert r.exit_code == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if not ln.startswith("WARNING")]
    assert lines[:5] == ["[1/6] fit", "[2/6] skeleton", "[3/6] zigzag", "[4/6] smooth", "[5/6] formation"]
    assert "[5/6] formation 50%" in lines and lines[-2] == "[6/6] outputs"
    assert lines[-1].startswith("wrote ") and lines[-1].endswith(str(tmp_path / "p"))


def test_progress_starts_a_stage_again_at_its_number(capsys):
    """A replan (zones cut under a ceiling, then planned again) announces the skeleton again as
    stage 2, and the formation's fraction still names its stage (it once indexed past the end)."""
    from fm2plan.cli.options import Progress

    p = Progress(("fit", "skeleton", "zigzag", "smooth", "formation", "outputs"))
    for name in (
        "fit",
        "skeleton",
        "zigzag",
        "smooth",
        "formation",
        "skeleton",
        "zigzag",
        "smooth",
        "formation",
    ):
        p(name)
    p.fraction(0.5)
    err = capsys.readouterr().err.splitlines()
    assert err[5] == "[2/6] skeleton" and err[-2] == "[5/6] formation"
    assert err[-1] == "[5/6] formation 50%"


def test_debug_is_taken_after_the_subcommand_too(tmp_path):
    """``fm2plan validate x.yaml --debug`` (issue 25): the root's option anywhere on the line; with
    it a library error raises (a traceback), without it one line and exit 1."""
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nterrain: {dem: missing.tif}\n")
    r = CliRunner().invoke(app, ["validate", str(bad)])
    assert r.exit_code == 1 and r.stderr.startswith("error: ")
    r = CliRunner().invoke(app, ["validate", str(bad), "--debug"])
    assert r.exit_code == 1 and r.exception is not None and not isinstance(r.exception, SystemExit)
    r = CliRunner().invoke(app, ["--debug", "validate", str(bad)])
    assert r.exception is not None and not isinstance(r.exception, SystemExit)


def test_a_repeated_warning_is_said_once_with_its_count(capsys):
    import logging

    from fm2plan.cli import options as opt

    opt.setup_logging(False, False)
    log = logging.getLogger("fm2plan.test")
    for _ in range(61):
        log.warning("tube radius reduced from %g m to %g m", 45, 43.5)
    log.warning("another")
    opt.repeated_warnings()
    err = capsys.readouterr().err.splitlines()
    said = [ln for ln in err if "tube radius reduced" in ln]
    assert said == [
        "WARNING fm2plan.test: tube radius reduced from 45 m to 43.5 m",
        "WARNING fm2plan.test: tube radius reduced from 45 m to 43.5 m (repeated: 61 times in all)",
    ]
    assert sum("another" in ln for ln in err) == 1


def test_validate_checks_the_sites_on_the_dem_and_sums_up_a_sortie_mission(mission, tmp_path):
    """A launch site off the DEM is refused by validate (one line naming launch.at and the DEM's
    extent in lon/lat, read independently here with rasterio), not only after a run's
    planning; a sortie mission's summary names the site, the battery and the transit."""
    import rasterio
    import yaml
    from rasterio.warp import transform_bounds

    m = yaml.safe_load(mission.read_text())
    dem = (mission.parent / m["terrain"]["dem"]).resolve()
    with rasterio.open(dem) as src:
        w, s, e, n = transform_bounds(src.crs, "EPSG:4326", *src.bounds, densify_pts=21)
    far = dict(m, launch={"at": [0.0, 0.0]}, flight=dict(m["flight"], endurance_s=1800.0))
    bad = mission.parent / "far.yaml"
    bad.write_text(yaml.safe_dump(far))
    r = invoke("validate", bad)
    assert r.exit_code == 1 and r.stderr.startswith("error: launch.at: (0, 0) (lon, lat) is outside the DEM")
    assert f"lon {w:.5f} to {e:.5f}, lat {s:.5f} to {n:.5f}" in r.stderr
    ok = dict(far, launch={"at": [round(0.5 * (w + e), 6), round(0.5 * (s + n), 6)]})
    good = mission.parent / "near.yaml"
    good.write_text(yaml.safe_dump(ok))
    r = invoke("validate", good)
    assert r.exit_code == 0, r.stderr
    assert "  launch: (" in r.stdout and "  endurance: 1800 s per sortie" in r.stdout
    assert "  transit: auto" in r.stdout
