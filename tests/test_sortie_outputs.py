"""Per-sortie flight plans of an earlier run are the user's files: refused without --overwrite,
removed with it (a crew must never load a sortie of an older plan)."""

from __future__ import annotations

from typer.testing import CliRunner

from fm2plan.cli import app
from tests.scenarios import add_launch, make_scenario

runner = CliRunner()


def test_stale_sortie_plans_are_refused_then_removed(tmp_path):
    mission = make_scenario(tmp_path / "s", 201, kind="ridged", vehicle="multirotor", shape="leader-only")
    add_launch(mission, formats=("geojson", "csv", "plan", "waypoints"))
    out = tmp_path / "out"
    out.mkdir()
    stale = out / "leader-sortie9.plan"
    stale.write_text("{}")
    r = runner.invoke(app, ["run", str(mission), "--out", str(out), "-q"])
    assert r.exit_code == 1
    assert "leader-sortie9.plan" in r.output and "--overwrite" in r.output
    assert sorted(p.name for p in out.iterdir()) == ["leader-sortie9.plan"]  # nothing written
    r = runner.invoke(app, ["run", str(mission), "--out", str(out), "-q", "--overwrite"])
    assert r.exit_code == 0, r.output
    assert not stale.exists()
    assert (out / "leader.plan").exists() and (out / "leader.waypoints").exists()
