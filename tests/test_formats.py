"""The output format registry (fm2plan.io.formats) and the staging commit (fm2plan.io.staging)."""

from __future__ import annotations

import inspect

import pytest

from fm2plan.errors import OutputError
from fm2plan.io import formats, staging
from fm2plan.mission import FORMATS


def test_the_registry_names_the_formats_the_mission_accepts():
    names = [f.name for f in formats.REGISTRY]
    assert sorted(names) == sorted(FORMATS) and len(set(names)) == len(names)


def test_every_format_has_a_known_scope_and_a_writer_that_loads():
    for f in formats.REGISTRY:
        assert f.scope in formats.SCOPES, f
        w = f.load()
        assert callable(w), f
        n = {"features": 2, "track": 2, "flight_plan": 5, "search": 2, "page": 3, "figures": 2}[f.scope]
        params = [p for p in inspect.signature(w).parameters.values() if p.default is inspect.Parameter.empty]
        assert len(params) == n, (f.name, params)
    assert len(formats.chosen(FORMATS, "figures")) == 1


def test_planned_files_are_grouped_by_uav_in_the_registry_order():
    names = formats.planned_files(FORMATS, ["leader", "follower-1"], 2)
    assert names == (
        ["mission.geojson", "mission.kml"]
        + [
            f"{u}{s}"
            for u in ("leader", "follower-1")
            for s in (
                ".csv",
                ".gpx",
                "-sortie1.plan",
                "-sortie2.plan",
                "-sortie1.waypoints",
                "-sortie2.waypoints",
                "-sortie1.kmz",
                "-sortie2.kmz",
            )
        ]
        + ["posterior.tif"]
        + list(formats.PLOTS)
        + ["mission.html", "viewer.npz", "report.json"]
    )
    assert formats.planned_files(("html", "csv"), ["leader"]) == [
        "leader.csv",
        "mission.html",
        "viewer.npz",
        "report.json",
    ]
    assert formats.planned_files((), ["leader"]) == ["report.json"]


def test_commit_moves_the_staged_files_or_nothing(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    with staging.staged_folder(out) as stage:
        (stage / "a.txt").write_text("a")
        with pytest.raises(OutputError, match="b.txt was not rendered"):
            staging.commit(stage, out, ["a.txt", "b.txt"])
        assert not (out / "a.txt").exists()
        (stage / "b.txt").write_text("b")
        assert staging.commit(stage, out, ["a.txt", "b.txt"]) == [out / "a.txt", out / "b.txt"]
    assert sorted(p.name for p in out.iterdir()) == ["a.txt", "b.txt"]  # the stage is gone
