"""The figures' worker process (:mod:`fm2plan.io.figures`): started before planning, sent the plan,
it draws the PNGs in the staging folder; its errors come back as one line, and a failed or
aborted run leaves no process and no folder behind.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.core.envelope import Envelope
from fm2plan.core.model import Formation, Path3D
from fm2plan.errors import OutputError
from fm2plan.io import figures, outputs
from tests import golden
from tests.test_io import make_grid, make_terrain, make_track, make_zigzag, make_zones

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="the worker is forked")
runner = CliRunner()


def children() -> list[int]:
    """Processes this one started that are still there (zombies included)."""
    pids = []
    for task in Path(f"/proc/{os.getpid()}/task").iterdir():
        try:
            pids += [int(p) for p in (task / "children").read_text().split()]
        except OSError:
            pass
    return pids


def _data() -> dict:
    g = make_grid()
    terr = make_terrain(g)
    lead = make_track(terr, "leader", seed=1)
    f1 = make_track(terr, "follower-1", dx=-60.0, dy=-40.0, seed=2)
    form = Formation(tracks=[lead, f1])
    zones = make_zones(g)
    mission = SimpleNamespace(
        name="worker",
        flight=SimpleNamespace(min_agl_m=30.0),
        formation=SimpleNamespace(min_separation_m=20.0),
        smoothing=SimpleNamespace(tube_radius_m=20.0),
        envelope=Envelope(),
    )
    result = SimpleNamespace(
        inputs=SimpleNamespace(terrain=terr),
        formation=form,
        leader=Path3D(xyz=lead.xyz, agl=lead.agl, ideal=lead.xyz, nz=4),
        prob=np.where(zones.labels > 0, 1.0, 0.1) / 1000.0,
        zones=zones,
        zigzag=make_zigzag(g),
    )
    curve = {"t_s": [0.0, 300.0, 600.0], "pos": [0.0, 0.2, 0.5], "t50_s": 300.0, "t90_s": 550.0}
    return figures.figure_data(mission, result, curve, [0.0, 600.0])


@pytest.fixture(scope="module")
def data() -> dict:
    return _data()


def test_the_worker_draws_the_same_figures_as_this_process(data, tmp_path):
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir()
    there.mkdir()
    figures.draw(data, here)
    with figures.start() as w:
        w.submit(data, there)
        w.wait()
        w.submit(data, tmp_path / "again")  # a second job: the same process
        w.wait()
    assert sorted(p.name for p in there.iterdir()) == sorted(outputs.PLOTS)
    for name in outputs.PLOTS:
        a = (here / name).read_bytes()
        assert a[:8] == b"\x89PNG\r\n\x1a\n" and a == (there / name).read_bytes(), name
        assert a == (tmp_path / "again" / name).read_bytes()
    assert children() == []


def test_a_drawing_error_comes_back_as_one_line(data, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("mine")
    w = figures.start()
    try:
        w.submit(data, blocker)  # a file where the folder must be
        with pytest.raises(OutputError) as e:
            w.wait()
        msg = str(e.value)
        assert msg.startswith("drawing the figures failed: ") and "\n" not in msg
        w.submit(data, tmp_path)  # the worker is still there
        w.wait()
    finally:
        w.close()
    assert blocker.read_text() == "mine" and (tmp_path / "mission.png").is_file()
    assert children() == []


def test_the_curve_sent_later_draws_the_same_figures(data, tmp_path):
    here, there, bad = tmp_path / "here", tmp_path / "there", tmp_path / "bad"
    here.mkdir()
    there.mkdir()
    bad.write_text("a file")
    figures.draw(data, here)
    later = dict(data, curve=None)
    with figures.start() as w:
        w.submit(later, bad, curve_later=True)  # fails before it reads the curve
        w.send_curve(data["curve"])
        with pytest.raises(OutputError, match="drawing the figures failed"):
            w.wait()
        w.submit(later, there, curve_later=True)  # the pipe holds no stale curve
        w.send_curve(data["curve"])
        w.wait()
    for name in outputs.PLOTS:
        assert (here / name).read_bytes() == (there / name).read_bytes(), name
    assert children() == []


def test_closing_a_drawing_worker_stops_it_at_once(data, tmp_path):
    w = figures.start()
    w.submit(data, tmp_path)
    t = time.perf_counter()
    w.close()
    assert time.perf_counter() - t < 3.0 and children() == []
    w.close()  # again: nothing to do


def test_a_worker_whose_parent_goes_away_exits(tmp_path):
    w = figures.start()
    proc = w.abandon()  # as when this process dies
    proc.join(timeout=30)
    assert proc.exitcode == 0
    assert children() == []


def test_a_dead_worker_is_an_output_error(data, tmp_path):
    w = figures.start()
    try:
        w.process.kill()
        w.process.join()
        with pytest.raises(OutputError, match="drawing the figures failed"):
            w.submit(data, tmp_path)
            w.wait()
    finally:
        w.close()
    assert children() == []


def test_fork_draw_without_a_worker(data, tmp_path):
    d = figures.fork_draw(data, tmp_path)
    d.wait()
    d.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(outputs.PLOTS)
    assert children() == []


@pytest.fixture(scope="module")
def mission(tmp_path_factory) -> Path:
    return golden.make_mission(tmp_path_factory.mktemp("worker"))


def test_a_failing_mission_leaves_no_process_and_no_folder(mission, tmp_path):
    bad = mission.parent / "impossible.yaml"
    bad.write_text(mission.read_text().replace("area: {mass: 0.8}", "area: {density: 1.0}"))
    out = tmp_path / "never" / "here"
    r = runner.invoke(app, ["run", str(bad), "--out", str(out), "-q"])
    assert r.exit_code == 1 and r.stderr.startswith("error: ")
    assert len(r.stderr.strip().splitlines()) == 1
    assert not out.exists() and not out.parent.exists() and tmp_path.exists()
    assert children() == []
    mine = tmp_path / "mine"  # a folder that was there stays
    mine.mkdir()
    r = runner.invoke(app, ["run", str(bad), "--out", str(mine), "-q"])
    assert r.exit_code == 1 and mine.is_dir() and children() == []


def test_a_failing_output_stops_the_drawing_and_leaves_no_staging(mission, tmp_path, monkeypatch):
    from fm2plan.io import report

    def broken(*a, **k):
        raise OutputError("the report broke", "report.json")

    monkeypatch.setattr(report, "mission_report", broken)
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(mission), "--out", str(out), "-q"])
    assert r.exit_code == 1 and "the report broke" in r.stderr
    assert not out.exists() and children() == []


def test_a_failing_track_file_is_an_error_and_leaves_nothing(mission, tmp_path, monkeypatch):
    from fm2plan.io import tables

    def broken(*a, **k):
        raise OutputError("the csv broke", "leader.csv")

    monkeypatch.setattr(tables, "csv_bytes", broken)  # written in a thread of its own
    out = tmp_path / "out"
    r = runner.invoke(app, ["run", str(mission), "--out", str(out), "-q"])
    assert r.exit_code == 1 and "the csv broke" in r.stderr
    assert not out.exists() and children() == []


def test_a_run_leaves_no_process(mission, tmp_path):
    out = tmp_path / "ok"
    r = runner.invoke(app, ["run", str(mission), "--out", str(out), "-q"])
    assert r.exit_code == 0, r.output
    assert (out / "mission.png").is_file() and children() == []
    assert not [p for p in out.iterdir() if p.name.startswith(".fm2plan-")]


def test_a_big_plan_is_drawn_here_after_the_other_files(mission, tmp_path, monkeypatch):
    """Above ``BESIDE_MAX_BYTES`` the worker is closed and the figures are drawn in this process
    once every other file is written (one process's memory): the same PNG bytes as beside."""
    beside = tmp_path / "beside"
    r = runner.invoke(app, ["run", str(mission), "--out", str(beside), "-q"])
    assert r.exit_code == 0, r.output
    seen = []
    real = figures.draw

    def draw(data, stage, curve=None):
        seen.append((os.getpid(), children(), sorted(p.name for p in Path(stage).iterdir())))
        return real(data, stage, curve)

    monkeypatch.setattr(figures, "BESIDE_MAX_BYTES", 0)
    monkeypatch.setattr(figures, "draw", draw)
    here = tmp_path / "here"
    r = runner.invoke(app, ["run", str(mission), "--out", str(here), "-q"])
    assert r.exit_code == 0, r.output
    assert len(seen) == 1
    pid, kids, present = seen[0]
    assert pid == os.getpid() and kids == []  # here, no worker beside
    others = {p.name for p in beside.iterdir()} - set(outputs.PLOTS)
    assert others and others <= set(present) and not set(outputs.PLOTS) & set(present)
    assert sorted(p.name for p in here.iterdir()) == sorted(p.name for p in beside.iterdir())
    for name in outputs.PLOTS:
        assert (here / name).read_bytes() == (beside / name).read_bytes(), name
    assert children() == []


def test_the_figure_data_size_counts_what_is_sent(data):
    """``data_bytes`` (what decides beside or here) against the arrays ``figure_data`` holds."""
    g = make_grid()
    terr = make_terrain(g)
    lead = make_track(terr, "leader", seed=1)
    f1 = make_track(terr, "follower-1", dx=-60.0, dy=-40.0, seed=2)
    result = SimpleNamespace(
        inputs=SimpleNamespace(terrain=terr),
        formation=Formation(tracks=[lead, f1]),
        leader=Path3D(xyz=lead.xyz, agl=lead.agl, ideal=lead.xyz, nz=4),
    )
    sent = sum(
        a.nbytes
        for tr in data["formation"].tracks
        for a in (tr.t, tr.xyz, tr.rel_speed, tr.speed_mps, tr.vz_mps)
    )
    sent += data["leader"].xyz.nbytes + data["prob"].nbytes + data["terrain"].height.nbytes
    assert figures.data_bytes(result) == sent
