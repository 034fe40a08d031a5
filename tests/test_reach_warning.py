"""The warning that the region asked for, not the flight time, caps a plan's POS
(:func:`fm2plan.io.report.reach_warning`).

- The rule on synthetic curves: it warns only when the zones hold less of the probability than
  the same flight time could find at the end (the definite-range limit), and the plan ends short
  of it, both by more than :data:`~fm2plan.io.report.REACH_SHORT`; never for an ``area.density``
  region or for zones that are part of the region asked (a team's sector).
- A rugged mission under ``area.mass`` 0.6: report.json carries the warning, with the zones'
  POA, the final POS and the limit of its own sections; flown again with ``area.mass`` raised as
  the warning says, it finds more by its end, and the warning is gone.
"""

from __future__ import annotations

import json
import re
from types import SimpleNamespace

import pytest
import yaml
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.io.report import REACH_SHORT, reach_warning
from tests.mountains import make_mountain

runner = CliRunner()


def _curve(final: float, limit: float) -> dict:
    return {"t_s": [0.0, 1.0], "pos": [0.0, final], "limit_definite": [0.0, limit]}


@pytest.mark.parametrize(
    "held,final,limit,mass,density,cut,warns",
    [
        (0.60, 0.76, 0.99, 0.6, None, 0.0, True),  # capped by the region
        (0.60, 0.76, 0.99, 0.6, 1e-6, 0.0, False),  # a density region: its mass was not asked
        (0.30, 0.35, 0.99, 0.6, None, 0.0, False),  # a team's sector: part of the region
        (0.45, 0.50, 0.99, 0.6, None, 0.15, True),  # the rest of it cut out (not searchable)
        (0.90, 0.95, 0.99, 0.9, None, 0.0, False),  # the zones hold about the limit
        (0.60, 0.92, 0.99, 0.6, None, 0.0, False),  # the plan ends near the limit
        (0.60, 0.62, 0.68, 0.6, None, 0.0, False),  # the flight time is what caps it
    ],
)
def test_the_rule(held, final, limit, mass, density, cut, warns):
    area = SimpleNamespace(mass=None if density else mass, density=density)
    zones = [{"poa": held / 2}, {"poa": held / 2}]
    w = reach_warning(_curve(final, limit), zones, area, cut)
    assert (w is not None) == warns
    # the rule itself, written out: both gaps over REACH_SHORT, the zones the whole region asked
    whole = density is None and held + cut >= mass - REACH_SHORT
    assert warns == (whole and limit - held > REACH_SHORT and limit - final > REACH_SHORT)
    if warns:
        assert f"{held:.2f}" in w and f"{final:.2f}" in w and f"{limit:.2f}" in w
        assert "raise area.mass" in w and "\n" not in w


def _run(folder, mass: float):
    y = make_mountain(folder, 11, pattern="pos", formats=("geojson", "csv"))
    m = yaml.safe_load(y.read_text())
    m["area"] = {"mass": mass}
    y.write_text(yaml.safe_dump(m, sort_keys=False))
    out = folder / "out"
    r = runner.invoke(app, ["run", str(y), "--out", str(out), "--workers", "1"])
    assert r.exit_code == 0, r.output
    return json.loads((out / "report.json").read_text()), r.output


def test_a_mission_capped_by_its_area_says_so_and_raising_it_finds_more(tmp_path):
    rep, said = _run(tmp_path / "small", 0.6)
    (w,) = [w for w in rep["warnings"] if "area.mass" in w]
    assert w in said  # on the terminal too
    held = sum(z["poa"] for z in rep["zones"])
    pc = rep["pos_curve"]
    got = [float(v) for v in re.findall(r"(\d\.\d\d)", w)]
    assert got[:3] == [round(held, 2), round(pc["pos"][-1], 2), round(pc["limit_definite"][-1], 2)]
    assert pc["limit_definite"][-1] - held > REACH_SHORT
    wide, _ = _run(tmp_path / "wide", 0.95)
    assert not [w for w in wide["warnings"] if "area.mass" in w]
    assert wide["pos_curve"]["final_pos"] > rep["pos_curve"]["final_pos"] + REACH_SHORT
