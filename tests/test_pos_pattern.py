"""``coverage.pattern: pos``: the formation as one wide sensor, lanes in the order of probability
found per second; ``paper`` unchanged.

Measured from the runs' CSV rows only: the ground the UAVs' swaths cover (a shapely union of the
tracks buffered by half a lane), the Monte-Carlo POS of tests/mc_pos.py, and the flight checks of
tests/flight_checks.py.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.coverage.sensors import lane_spacing_of, route_spacing_of
from fm2plan.errors import MissionError
from fm2plan.mission import load_mission, parse_mission
from fm2plan.mission.sensing import ABREAST_SPACING
from tests import golden
from tests.flight_checks import check_run
from tests.mc_pos import evaluate

runner = CliRunner()


def _base(tmp_path: Path, **formation) -> dict:
    (tmp_path / "dem.tif").write_bytes(b"placeholder")  # existence is all the loader checks
    return {
        "name": "pos-test",
        "terrain": {"dem": "dem.tif", "cell_m": 20},
        "probability": {"gaussians": {"components": [{"mean": [-71.3, 44.27], "sigma_m": [300, 200]}]}},
        "coverage": {"lane_spacing_m": 80, "pattern": "pos"},
        "formation": {"shape": "triangle", "spacing_m": 60, "min_separation_m": 30, **formation},
        "output": {"dir": "out", "formats": ["geojson", "csv"]},
    }


# ------------------------------------------------------------------------------------ the key


def test_the_pattern_defaults_to_pos_and_reads_paper(tmp_path):
    data = _base(tmp_path)
    data["coverage"]["pattern"] = "paper"
    assert parse_mission(data, tmp_path).coverage.pattern == "paper"
    del data["coverage"]["pattern"]
    assert parse_mission(data, tmp_path).coverage.pattern == "pos"


@pytest.mark.parametrize("bad", ["POS", "lawnmower", 3, "", None, ["pos"]])
def test_a_bad_pattern_is_one_error_naming_the_key(tmp_path, bad):
    data = _base(tmp_path)
    data["coverage"]["pattern"] = bad
    with pytest.raises(MissionError) as e:
        parse_mission(data, tmp_path)
    assert e.value.where == "coverage.pattern"


def test_lanes_too_narrow_for_the_separation_abreast_is_an_error_naming_the_pattern(tmp_path):
    # a pyramid abreast puts its front pair 2 lanes apart: 2 x 20 m < 50 m
    data = _base(tmp_path, shape="pyramid", spacing_m=100, min_separation_m=50)
    data["coverage"]["lane_spacing_m"] = 20
    with pytest.raises(MissionError, match="abreast") as e:
        parse_mission(data, tmp_path)
    assert e.value.where == "coverage.pattern"
    data["coverage"]["pattern"] = "paper"  # the paper's pyramid is fine
    assert parse_mission(data, tmp_path).coverage.pattern == "paper"


@pytest.mark.parametrize(
    ("shape", "offsets", "abreast"),
    [
        ("triangle", None, 3),
        ("pyramid", None, 5),
        ("line", None, 1),
        ("leader-only", None, 1),
        ("custom", [[60, -80, 0], [60, 80, 0]], 3),  # symmetric, one lane apart
        ("custom", [[60, 0, 0], [60, 80, 0]], 1),  # one-sided: a boustrophedon would leave gaps
        ("custom", [[60, -100, 0], [60, 100, 0]], 1),  # not one lane apart
    ],
)
def test_the_formation_flies_its_lanes_abreast(tmp_path, shape, offsets, abreast):
    data = _base(tmp_path, shape=shape, spacing_m=100)
    if offsets is not None:
        data["formation"]["offsets_m"] = offsets
    pos = parse_mission(data, tmp_path)
    w = lane_spacing_of(pos)
    assert w == 80.0
    # the formation's lanes overlap a little (the followers' slots shrink over terrain)
    assert route_spacing_of(pos) == pytest.approx(abreast * w * (ABREAST_SPACING if abreast > 1 else 1.0))
    rights = sorted(round(o[1], 6) for o in pos.offsets)
    if shape == "triangle":
        assert rights == [-w, w]
    if shape == "pyramid":
        assert rights == [-2 * w, -w, w, 2 * w]
    data["coverage"]["pattern"] = "paper"
    paper = parse_mission(data, tmp_path)
    assert route_spacing_of(paper) == w
    if shape in ("line", "leader-only", "custom"):
        assert pos.offsets == paper.offsets
    else:  # back offsets are the shape's own; every UAV at the flight height (its lane's width)
        assert [o[0] for o in pos.offsets] == [o[0] for o in paper.offsets]
        assert all(o[2] == 0.0 for o in pos.offsets)
        if shape == "pyramid":  # the paper's pyramid flies its followers below the leader
            assert all(o[2] < 0.0 for o in paper.offsets)


# ------------------------------------------------------------------------------- the lanes tile


def _rows(path: Path) -> np.ndarray:
    with open(path, newline="") as f:
        return np.array([[float(r["x_m"]), float(r["y_m"])] for r in csv.DictReader(f)])


def new_ground_per_m(outdir: Path, w: float) -> tuple[float, float, int]:
    """Area of the union of every UAV's swath (its rows' ground track buffered by w/2, flat
    ends) per metre of the leader's ground track; the same for the leader alone; the UAVs."""
    from shapely.geometry import LineString
    from shapely.ops import unary_union

    tracks = [LineString(_rows(p)) for p in sorted(outdir.glob("*.csv"))]
    lead = LineString(_rows(outdir / "leader.csv"))
    union = unary_union([t.buffer(w / 2, cap_style="flat") for t in tracks])
    return union.area / lead.length, lead.buffer(w / 2, cap_style="flat").area / lead.length, len(tracks)


def _golden_pos(folder: Path, *, flat: bool) -> Path:
    m = golden.make_mission(folder)
    data = yaml.safe_load(m.read_text())
    data["coverage"]["pattern"] = "pos"
    data["output"]["formats"] = ["geojson", "csv"]
    if flat:
        data["terrain"] = {"flat": 600.0, "cell_m": 20, "cell_z_m": 10}
    p = folder / "pos.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


@pytest.mark.parametrize("flat", [True, False], ids=["flat", "hilly"])
def test_pos_lanes_tile_the_ground_with_every_uav(tmp_path, flat, monkeypatch):
    """Each zone flown whole (no density levels: the cuts add links), every metre of the
    formation's path sweeps nearly its lanes' spacing of new ground."""
    from fm2plan.coverage.patterns import base

    monkeypatch.setitem(base.PATTERNS, "pos", base.PosPattern(levels=()))
    m = _golden_pos(tmp_path, flat=flat)
    r = runner.invoke(app, ["run", str(m), "-q", "--overwrite"])
    assert r.exit_code == 0, r.output
    out = tmp_path / "out"
    w = lane_spacing_of(load_mission(m))
    per_m, leader_alone, n = new_ground_per_m(out, w)
    assert n == 3
    assert leader_alone <= 1.05 * w  # one UAV sweeps one lane width per metre (the measure's unit)
    assert per_m >= 0.9 * route_spacing_of(load_mission(m)) >= 0.8 * n * w, (per_m / w, n)
    assert check_run(m, out)["violations"] == []


# ------------------------------------------------------------------------------------ the order

TWO_ZONES = """\
name: two-zones
seed: 5
terrain: {{flat: 0.0, cell_m: 20, margin_m: 400}}
probability:
  gaussians:
    components:
      - {{mean: [-71.300, 44.270], sigma_m: [160, 120], weight: 0.2}}
      - {{mean: [-71.270, 44.270], sigma_m: [160, 120], weight: 0.8}}
area: {{mass: 0.85}}
coverage: {{lane_spacing_m: 80, start: [-71.312, 44.270], pattern: {pattern}}}
flight: {{height_agl_m: 50, min_agl_m: 25, max_speed_mps: 10}}
smoothing: {{tube_radius_m: 30, saturation_m: 20}}
formation: {{shape: leader-only}}
output: {{dir: out-{pattern}, formats: [geojson, csv]}}
"""


def _pos_at(first: np.ndarray, t: float) -> float:
    return float((first <= t).mean())


def test_pos_order_finds_the_target_sooner_than_the_paper(tmp_path):
    """The low-probability zone lies nearer the start: the paper flies it first (least length),
    ``pos`` goes on to the likely zone first. The independent Monte-Carlo POS of ``pos`` is ahead
    at a quarter and at half of the paper's duration, and its final POS is the same."""
    runs = {}
    for pattern in ("paper", "pos"):
        m = tmp_path / f"{pattern}.yaml"
        m.write_text(TWO_ZONES.format(pattern=pattern))
        r = runner.invoke(app, ["run", str(m), "-q", "--overwrite"])
        assert r.exit_code == 0, r.output
        out = tmp_path / f"out-{pattern}"
        assert check_run(m, out)["violations"] == []
        assert len(json.loads((out / "report.json").read_text())["zones"]) == 2
        runs[pattern] = evaluate(m, out, n=6000, seed=2)
    paper, pos = runs["paper"], runs["pos"]
    T = paper["end_s"]
    for share in (0.25, 0.5):
        a, b = _pos_at(paper["first"], share * T), _pos_at(pos["first"], share * T)
        assert b >= a + 0.15, (share, a, b)
    assert pos["pos"] >= paper["pos"] - 0.02
    # the expected time to detection (the order's objective) is shorter
    et = {k: float(np.where(np.isfinite(v["first"]), v["first"], v["end_s"]).mean()) for k, v in runs.items()}
    assert et["pos"] < 0.8 * et["paper"], et


def test_the_zigzag_stage_alone_gives_the_runs_route(tmp_path):
    """``fm2plan zigzag`` from a skeleton file has no mixture: it fits again (seeded) and orders
    the lanes by the same probability as ``run``."""
    from fm2plan.plan.team import load_inputs, run, zigzag_stage

    m = load_mission(_golden_pos(tmp_path, flat=True))
    inputs = load_inputs(m)
    whole = run(m, until="zigzag", inputs=inputs)
    alone = zigzag_stage(m, inputs, whole.zones)
    np.testing.assert_array_equal(alone.xy, whole.zigzag.xy)
    np.testing.assert_array_equal(alone.kind, whole.zigzag.kind)
    assert (
        alone.lane_spacing_m
        == whole.zigzag.lane_spacing_m
        == pytest.approx(3 * ABREAST_SPACING * lane_spacing_of(m))
    )


def test_a_fixed_wing_keeps_its_shape_under_pos(tmp_path):
    """Followers a lane to the side of a fixed-wing's U-turn would fly below its minimum speed:
    its triangle keeps the paper's slots and lanes (only the order changes)."""
    data = _base(tmp_path)
    data["flight"] = {"vehicle": "fixed-wing", "cruise_speed_mps": 16, "max_speed_mps": 20}
    pos = parse_mission(data, tmp_path)
    data["coverage"]["pattern"] = "paper"
    paper = parse_mission(data, tmp_path)
    assert pos.offsets == paper.offsets and route_spacing_of(pos) == lane_spacing_of(pos)


def test_validate_names_the_pattern_and_the_formations_lanes(tmp_path):
    m = _golden_pos(tmp_path, flat=False)
    r = runner.invoke(app, ["validate", str(m)])
    assert r.exit_code == 0, r.output
    assert f"pattern: pos, the formation's lanes {3 * ABREAST_SPACING * 80:.1f} m apart" in r.stdout
    r = runner.invoke(app, ["validate", str(golden.make_mission(tmp_path / "paper"))])
    assert r.exit_code == 0 and "pattern" not in r.stdout
