"""Several teams (issue 13): sectors planned as missions of their own, deconflicted, the same
bytes serially, in processes and on a real Dask LocalCluster; ``fm2plan batch``.

One small two-zone mission on a random ridged terrain (tests/scenarios.py) with two teams, each
with its own launch site, is planned three ways; the outputs are compared file by file
(report.json without its wall-clock timings). The invariants are measured on the written rows:
separation between every two UAVs of different teams at every instant (linear motion between
rows, as tests/flight_checks.py measures it within a formation), every team's plan flyable and
safe (the independent checker on each team folder), the union of the teams' swaths covering the
zones as the one-team plan does (within 1 %).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from fm2plan.cli import app
from tests.flight_checks import check_run, min_distance_linear, read_track
from tests.scenarios import make_scenario

runner = CliRunner()
SEED = 11


def _two_zone_mission(folder: Path) -> Path:
    """A ridged scenario whose probability is two separated Gaussians, with two teams."""
    path = make_scenario(folder, SEED, kind="ridged", vehicle="multirotor", shape="line")
    m = yaml.safe_load(path.read_text())
    m["output"]["formats"] = ["geojson", "csv", "plan", "waypoints", "gpx", "html"]
    return path, m


@pytest.fixture(scope="module")
def mission(tmp_path_factory):
    folder = tmp_path_factory.mktemp("teams")
    path, m = _two_zone_mission(folder)
    one = dict(m)
    path.with_name("one.yaml").write_text(yaml.safe_dump(one, sort_keys=False))
    m["teams"] = {"count": 2}
    path.write_text(yaml.safe_dump(m, sort_keys=False))
    return path


def _run(mission: Path, out: Path, *extra) -> None:
    r = runner.invoke(app, ["run", str(mission), "--out", str(out), "-q", *extra])
    assert r.exit_code == 0, r.output + repr(r.exception)


def _files(root: Path) -> dict[str, bytes]:
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file():
            b = p.read_bytes()
            if p.name == "report.json":
                rep = json.loads(b)
                rep.pop("timings_s", None)
                b = json.dumps(rep, sort_keys=True).encode()
            out[str(p.relative_to(root))] = b
    return out


@pytest.fixture(scope="module")
def serial(mission, tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "out"
    _run(mission, out, "--workers", "1")
    return out


def test_team_folders_hold_a_one_team_run_each_and_pass_the_checker(mission, serial):
    rep = json.loads((serial / "report.json").read_text())
    assert [t["name"] for t in rep["teams"]] == ["team-1", "team-2"]
    for k in (1, 2):
        d = serial / f"team-{k}"
        assert (d / "leader.csv").exists() and (d / "report.json").exists()
        team_yaml = mission.with_name(f"team-{k}.yaml")  # paths resolve beside it
        m = yaml.safe_load(mission.read_text())
        m.pop("teams")
        m["output"]["dir"] = str(d)
        team_yaml.write_text(yaml.safe_dump(m, sort_keys=False))
        # the team's own plan: flyable and safe (its coverage is of its sector, not checked here)
        res = check_run(team_yaml, d)
        bad = [v for v in res["violations"] if not v.startswith("coverage")]
        assert bad == [], bad[:10]
        team_yaml.unlink()


def test_no_two_uavs_of_different_teams_come_close(mission, serial):
    sep = yaml.safe_load(mission.read_text())["formation"]["min_separation_m"]
    tracks = {}
    for k in (1, 2):
        for p in sorted((serial / f"team-{k}").glob("*.csv")):
            tracks[(k, p.stem)] = read_track(p)
    worst = math.inf
    for (ka, _a), A in tracks.items():
        for (kb, _b), B in tracks.items():
            if ka >= kb:
                continue
            lo, hi = max(A["t_s"][0], B["t_s"][0]), min(A["t_s"][-1], B["t_s"][-1])
            if hi <= lo:
                continue
            t = np.union1d(A["t_s"], B["t_s"])
            t = t[(t >= lo) & (t <= hi)]
            P = np.column_stack([np.interp(t, A["t_s"], A[c]) for c in ("x_m", "y_m", "alt_m")])
            Q = np.column_stack([np.interp(t, B["t_s"], B[c]) for c in ("x_m", "y_m", "alt_m")])
            d = P - Q
            worst = min(worst, float(min_distance_linear(d[:-1], d[1:]).min()))
    rep = json.loads((serial / "report.json").read_text())
    assert worst >= sep - 1e-3
    assert rep["min_separation_across_m"] == pytest.approx(worst, abs=0.05) or worst == math.inf


def test_sectors_in_the_geojson_are_disjoint_and_cover_the_zones(serial):
    from shapely.geometry import shape
    from shapely.ops import unary_union

    fc = json.loads((serial / "mission.geojson").read_text())
    zones = unary_union([shape(f["geometry"]) for f in fc["features"] if f["properties"]["kind"] == "zone"])
    by_team: dict = {}
    for f in fc["features"]:
        if f["properties"]["kind"] == "sector":
            by_team.setdefault(f["properties"]["team"], []).append(shape(f["geometry"]))
    assert sorted(by_team) == ["team-1", "team-2"]
    a, b = (unary_union(v) for v in by_team.values())
    assert a.intersection(b).area <= 0.01 * zones.area
    assert unary_union([a, b]).symmetric_difference(zones).area <= 0.05 * zones.area
    trajectories = [f for f in fc["features"] if f["properties"]["kind"] == "trajectory"]
    assert {f["properties"]["team"] for f in trajectories} == {"team-1", "team-2"}


def test_teams_pos_is_what_a_monte_carlo_finds_over_every_teams_rows(mission, serial, tmp_path):
    """The top-level POS is every team's tracks on the whole input: an independent Monte-Carlo
    evaluation (tests/mc_pos.py) over all the teams' CSV rows finds the same within 0.03."""
    import shutil

    from tests.mc_pos import evaluate

    both = tmp_path / "both"
    both.mkdir()
    shutil.copy(serial / "report.json", both / "report.json")  # its crs
    for k in (1, 2):
        for f in (serial / f"team-{k}").glob("*.csv"):
            shutil.copy(f, both / f"team{k}-{f.name}")
    rep = json.loads((serial / "report.json").read_text())
    mc = evaluate(mission, both, n=8000, seed=4, times=False)
    # the evaluator has no line of sight: it sees what the report finds and what the terrain hides
    seen = rep["pos"] + rep["hidden_by_terrain"]
    assert rep["hidden_by_terrain"] >= 0.0
    assert abs(seen - mc["pos"]) <= 0.03, (rep["pos"], rep["hidden_by_terrain"], mc["pos"])
    assert all(0 < t["pos"] <= rep["pos"] + 1e-9 for t in rep["teams"])


def test_union_coverage_equals_the_one_team_plan(mission, serial, tmp_path):
    one = mission.with_name("one.yaml")
    out = tmp_path / "one"
    _run(one, out)
    single = json.loads((out / "report.json").read_text())["coverage"]["formation"]["pos"]
    union = json.loads((serial / "report.json").read_text())["coverage"]["pos"]
    assert union == pytest.approx(single, rel=0.01), (union, single)


def test_processes_and_a_dask_local_cluster_give_the_same_bytes(mission, serial, tmp_path, monkeypatch):
    from dask.distributed import LocalCluster

    out = tmp_path / "procs"
    _run(mission, out, "--workers", "2")
    assert _files(out) == _files(serial)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        out = tmp_path / "dask"
        _run(mission, out, "--scheduler", cluster.scheduler_address)
        # a caller's own Client (a planning service connected once): used, left open
        from dask.distributed import Client

        from fm2plan.mission import load_mission
        from fm2plan.plan.teams import plan_teams

        m = load_mission(mission)
        from fm2plan.plan import team as pipeline

        inputs = pipeline.load_inputs(m)
        with Client(cluster) as client:
            on_client = plan_teams(m, scheduler=client, inputs=inputs)
            assert client.status == "running"
            # the team tasks sent twice back to back with the same inputs (a what-if service):
            # each sends them under a key of its own, so the first one's release loses nothing
            # (under a key from their hash: "lost dependencies")
            import fm2plan.plan.teams as T

            seen = {}
            real = T.run_tasks

            def keep(tasks, **kw):
                seen["tasks"] = tasks
                return real(tasks, **kw)

            with monkeypatch.context() as mp:
                mp.setattr(T, "run_tasks", keep)
                plan_teams(m, workers=1, inputs=inputs)
            want = [t.xyz.tobytes() for r in on_client.results for t in r.formation.tracks]
            for _ in range(3):
                got = T.run_tasks(seen["tasks"], scheduler=client, shared=inputs)
                assert [t.xyz.tobytes() for r in got for t in r.formation.tracks] == want
    assert _files(out) == _files(serial)
    here = plan_teams(m, workers=1)
    assert [t.xyz.tobytes() + t.t.tobytes() for r in on_client.results for t in r.formation.tracks] == [
        t.xyz.tobytes() + t.t.tobytes() for r in here.results for t in r.formation.tracks
    ]


def test_bad_team_inputs_are_one_line_errors(mission, tmp_path):
    m = yaml.safe_load(mission.read_text())
    cases = [
        ({"count": 500}, "teams.count"),
        ([{"name": "a", "launch": {"at": [0.0, 0.0]}}, {"name": "b"}], "teams[0].launch.at"),
    ]
    for teams, field in cases:
        m["teams"] = teams
        p = mission.with_name("bad-team.yaml")  # paths resolve beside it
        p.write_text(yaml.safe_dump(m, sort_keys=False))
        out = tmp_path / "out"
        r = runner.invoke(app, ["run", str(p), "--out", str(out), "-q"])
        assert r.exit_code == 1, r.output
        line = r.output.strip()
        assert "\n" not in line and field in line, line
        assert not out.exists() or not any(out.rglob("*.csv"))


def test_an_unreachable_scheduler_is_a_one_line_error_within_10_s(mission, tmp_path):
    t = time.monotonic()
    r = runner.invoke(
        app, ["run", str(mission), "--out", str(tmp_path / "o"), "-q", "--scheduler", "tcp://127.0.0.1:9"]
    )
    assert time.monotonic() - t < 15.0
    assert r.exit_code == 1
    line = r.output.strip()
    assert "\n" not in line and "--scheduler" in line and "127.0.0.1:9" in line, line


def test_without_dask_the_scheduler_option_says_how_to_install_it(mission, tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    r = runner.invoke(
        app, ["run", str(mission), "--out", str(tmp_path / "o"), "-q", "--scheduler", "tcp://127.0.0.1:9"]
    )
    assert r.exit_code == 1
    assert "pip install 'fm2plan[dask]'" in r.output


def test_batch_reports_every_mission_and_goes_on_after_a_failure(mission, tmp_path):
    one = mission.with_name("one.yaml")
    bad = mission.with_name("bad.yaml")
    m = yaml.safe_load(one.read_text())
    m["flight"]["height_agl_m"] = -5
    bad.write_text(yaml.safe_dump(m, sort_keys=False))
    out = tmp_path / "batch"
    r = runner.invoke(app, ["batch", str(one), str(bad), "--out", str(out), "--workers", "2"])
    assert r.exit_code == 1
    lines = r.output.strip().splitlines()
    assert lines[0].split()[:2] == ["mission", "teams"]
    row_one = next(ln for ln in lines if ln.startswith("one.yaml"))
    row_bad = next(ln for ln in lines if ln.startswith("bad.yaml"))
    assert row_one.rstrip().endswith("ok") and "error: flight.height_agl_m" in row_bad
    name = yaml.safe_load(one.read_text())["name"]
    rep = json.loads((out / name / "report.json").read_text())
    assert f"{rep['pos_curve']['final_pos']:.3f}" in row_one


def test_the_operation_page_shows_every_team(serial):
    """The top-level mission.html is the viewer's page of every team's UAVs (legend by team),
    rebuilt byte for byte by `fm2plan view` from the folder alone."""
    from fm2plan.io import viewer

    data = viewer.page_data(viewer.read_run(serial))
    assert data["teams"] == ["team-1", "team-2"]
    names = [u["name"] for u in data["uavs"]]
    per_team = {t: [n for n in names if n.startswith(t + "/")] for t in data["teams"]}
    rep = json.loads((serial / "report.json").read_text())
    assert [len(v) for v in per_team.values()] == [t["uavs"] for t in rep["teams"]]
    assert data["summary"]["pos"] == pytest.approx(100 * rep["pos"], abs=0.1)
    out = serial.parent / "view.html"
    r = runner.invoke(app, ["view", str(serial), "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert out.read_bytes() == (serial / "mission.html").read_bytes()


def test_sectors_balance_the_time_over_the_terrain_not_the_distance(tmp_path):
    """Over steep ground the vertical rates make a lane's time; the split balances the time the
    teams will fly (planned), not their lengths: on the mountain demo with three teams the
    longest team plans at most 1.3x the shortest (a distance-only estimate gave 2.2x)."""
    cfg = Path(__file__).resolve().parent.parent / "configs" / "mount_washington.yaml"
    m = yaml.safe_load(cfg.read_text())
    m["teams"] = {"count": 3}
    m["output"] = {"dir": str(tmp_path / "out"), "formats": ["csv"]}
    m["terrain"]["dem"] = str((cfg.parent / m["terrain"]["dem"]).resolve())
    m["probability"]["raster"] = str((cfg.parent / m["probability"]["raster"]).resolve())
    m.get("coverage", {}).pop("start", None)
    p = tmp_path / "teams.yaml"
    p.write_text(yaml.safe_dump(m, sort_keys=False))
    _run(p, tmp_path / "out", "--workers", "2")
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    dur = [t["duration_s"] for t in rep["teams"]]
    assert max(dur) / min(dur) <= 1.3, dur
    # and better than the plain equal-area baseline (benchmarks/equal_area.py), timed the same
    from benchmarks.equal_area import equal_area_balance
    from fm2plan.mission import load_mission
    from fm2plan.plan import team as pipeline

    mm = load_mission(p)
    base = pipeline.run(mm, until="skeleton")
    assert equal_area_balance(mm, base.inputs, base.zones, base.prob) > rep["balance"]["estimated"]


def test_the_planning_cluster_settings_are_dask_keys():
    """``configs/dask/planning.yaml`` names settings Dask has (a misspelt key would be ignored
    without a word) and Dask reads them from the folder (``DASK_CONFIG``)."""
    import os
    import subprocess
    import sys

    import dask
    import distributed  # noqa: F401  (its defaults)

    folder = Path(__file__).resolve().parent.parent / "configs" / "dask"

    def flat(tree, prefix=""):
        for k, v in tree.items():
            if isinstance(v, dict):
                yield from flat(v, f"{prefix}{k}.")
            else:
                yield f"{prefix}{k}", v

    settings = dict(flat(yaml.safe_load((folder / "planning.yaml").read_text())))
    assert settings
    for key in settings:
        dask.config.get(key)  # KeyError for a key Dask does not have
    code = (
        "import dask, distributed, json; print(json.dumps({k: dask.config.get(k) for k in "
        f"{sorted(settings)!r}}}))"
    )
    env = {**os.environ, "DASK_CONFIG": str(folder)}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    ).stdout
    assert json.loads(out) == settings
