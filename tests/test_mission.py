"""Mission loading: typed values, path resolution, and one field named per malformed mission."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from fm2plan.coverage.sensors import lane_spacing_of
from fm2plan.errors import MissionError
from fm2plan.mission import load_mission, parse_mission


def _base(tmp_path: Path) -> dict:
    (tmp_path / "dem.tif").write_bytes(b"placeholder")  # existence is all the loader checks
    (tmp_path / "poc.tif").write_bytes(b"placeholder")
    return {
        "name": "unit-test",
        "seed": 3,
        "terrain": {"dem": "dem.tif", "cell_m": 20, "cell_z_m": 10},
        "probability": {"raster": "poc.tif", "components": "auto", "max_components": 5},
        "area": {"mass": 0.8},
        "coverage": {"lane_spacing_m": 120, "start": [-71.3, 44.27]},
        "flight": {"height_agl_m": 80, "min_agl_m": 40, "max_speed_mps": 10},
        "smoothing": {"tube_radius_m": 40, "saturation_m": 25},
        "formation": {"shape": "triangle", "spacing_m": 90, "min_separation_m": 45},
        "output": {"dir": "out", "formats": ["geojson", "csv"]},
    }


def _write(tmp_path: Path, data: dict) -> Path:
    p = tmp_path / "m.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_full_mission_loads_with_values_and_resolved_paths(tmp_path):
    m = load_mission(_write(tmp_path, _base(tmp_path)))
    assert m.name == "unit-test" and m.seed == 3
    assert m.terrain.dem == ((tmp_path / "dem.tif").resolve(),)
    assert m.probability.raster == (tmp_path / "poc.tif").resolve()
    assert m.output.dir == (tmp_path / "out").resolve()
    assert m.terrain.cell_m == 20.0 and m.terrain.cell_z_m == 10.0
    assert m.area.mass == 0.8 and m.area.density is None
    assert m.coverage.start == (-71.3, 44.27)
    assert lane_spacing_of(m) == 120.0
    assert m.output.formats == ("geojson", "csv")


def test_paths_resolve_against_the_yaml_folder_not_the_cwd(tmp_path, monkeypatch):
    sub = tmp_path / "cfg"
    sub.mkdir()
    data = _base(tmp_path)
    data["terrain"]["dem"] = "../dem.tif"
    data["probability"]["raster"] = "../poc.tif"
    p = sub / "m.yaml"
    p.write_text(yaml.safe_dump(data))
    monkeypatch.chdir(Path("/"))
    m = load_mission(p)
    assert m.terrain.dem == ((tmp_path / "dem.tif").resolve(),)


def test_defaults_fill_optional_sections(tmp_path):
    data = {
        "name": "x",
        "terrain": {"flat": 0.0},
        "probability": {"gaussians": {"components": [{"mean": [100.0, -30.0], "sigma_m": [5000, 2000]}]}},
    }
    m = parse_mission(data, tmp_path)
    assert m.terrain.flat == 0.0 and m.terrain.dem is None
    assert m.terrain.cell_z_m == m.terrain.cell_m == 15.0
    assert m.area.mass == 0.9
    assert m.formation.shape == "leader-only" and m.offsets == ()
    assert m.output.dir == (tmp_path / "out" / "x").resolve()
    assert m.probability.gaussians[0].sigma_m == (5000.0, 2000.0)


def test_sensor_lane_is_footprint_times_one_minus_overlap(tmp_path):
    data = _base(tmp_path)
    data["coverage"] = {"sensor": {"fov_deg": 60, "overlap": 0.25}}
    m = parse_mission(data, tmp_path)
    footprint = 2 * 80 * math.tan(math.radians(30))
    assert lane_spacing_of(m) == pytest.approx(footprint * 0.75)


def test_shapes_give_offsets_with_the_declared_spacing(tmp_path):
    data = _base(tmp_path)
    data["coverage"]["pattern"] = "paper"
    m = parse_mission(data, tmp_path)
    (b1, r1, u1), (b2, r2, u2) = m.offsets
    assert math.hypot(b1, r1) == pytest.approx(90.0)  # leader-follower distance
    assert abs(r1 - r2) == pytest.approx(90.0)  # equilateral triangle
    # under the default pattern (pos) the same triangle flies abreast: each follower one lane
    # (coverage.lane_spacing_m) to a side, as far back as in the paper's shape
    del data["coverage"]["pattern"]
    m = parse_mission(data, tmp_path)
    assert m.coverage.pattern == "pos"
    (p1, q1, _), (p2, q2, _) = m.offsets
    assert sorted([q1, q2]) == [pytest.approx(-120.0), pytest.approx(120.0)]
    assert (p1, p2) == (pytest.approx(b1), pytest.approx(b2))
    data["formation"] = {"shape": "pyramid", "spacing_m": 100}
    data["coverage"]["pattern"] = "paper"
    m = parse_mission(data, tmp_path)
    assert len(m.offsets) == 4 and all(up < 0 for _, _, up in m.offsets)
    data["formation"] = {"shape": "custom", "offsets_m": [[-100, -80, 0], [-100, 80, 0]]}
    assert parse_mission(data, tmp_path).offsets == ((-100.0, -80.0, 0.0), (-100.0, 80.0, 0.0))


def _set(d: dict, dotted: str, value):
    keys = dotted.split(".")
    for k in keys[:-1]:
        d = d.setdefault(k, {})
    if value is _DELETE:
        del d[keys[-1]]
    else:
        d[keys[-1]] = value


_DELETE = object()

MALFORMED = [
    ("flight.height_agl_m", -5, "flight.height_agl_m: must be > 0"),
    ("flight.min_agl_m", 100, "flight.min_agl_m: must be < flight.height_agl_m"),
    ("flight.max_speed_mps", "fast", "flight.max_speed_mps: must be a number"),
    ("terrain.cell_m", 0, "terrain.cell_m: must be > 0"),
    ("terrain.dem", "missing.tif", "terrain.dem: file not found"),
    ("terrain.flat", 0.0, "terrain: needs exactly one of dem | flat"),
    ("terrain.celll_m", 15, "terrain.celll_m: unknown key"),
    ("probability.samples", "poc.tif", "probability: needs exactly one of raster | gaussians | samples"),
    ("probability.components", 0, "probability.components: must be 'auto' or an integer >= 1"),
    ("probability.components", 9, "probability.components: must be <= max_components"),
    ("area.mass", 1.5, "area.mass: must be < 1"),
    ("area.density", 1e-6, "area: needs exactly one of mass | density"),
    ("coverage.lane_spacing_m", -1, "coverage.lane_spacing_m: must be > 0"),
    ("coverage.start", [200, 95], "coverage.start: latitude must be within"),
    ("coverage.start", "here", "coverage.start: must be a list of two numbers"),
    ("coverage.sensor", {"fov_deg": 200}, "coverage: needs exactly one of lane_spacing_m | sensor"),
    ("smoothing.tube_radius_m", 0, "smoothing.tube_radius_m: must be > 0"),
    ("formation.shape", "diamond", "formation.shape: must be one of"),
    ("formation.offsets_m", [[1, 2]], "formation.offsets_m: is only used with shape: custom"),
    ("output.formats", ["shp"], "output.formats: unknown format 'shp'"),
    ("name", "bad name/with slash", "name: must be letters"),
    ("seed", -1, "seed: must be >= 0"),
    ("speling", 1, "speling: unknown key"),
    ("terrain", _DELETE, "terrain: is required"),
    ("formation.spacing_m", 30, "formation.spacing_m: two UAVs of the shape are 30 m apart"),
    # physical bounds and the vehicle envelope (issue 11)
    ("flight.max_speed_mps", 3e8, "flight.max_speed_mps: must be <= 150"),
    ("flight.height_agl_m", 60000, "flight.height_agl_m: must be <= 10000"),
    ("flight.max_accel_mps2", 80, "flight.max_accel_mps2: must be <= 50"),
    ("flight.max_climb_mps", 0, "flight.max_climb_mps: must be > 0"),
    ("flight.max_descent_mps", -1, "flight.max_descent_mps: must be > 0"),
    ("flight.cruise_speed_mps", 11, "flight.cruise_speed_mps: must be <= flight.max_speed_mps"),
    ("flight.vehicle", "blimp", "flight.vehicle: must be one of multirotor, fixed-wing"),
    ("flight.min_speed_mps", 5, "flight.min_speed_mps: is only used with vehicle: fixed-wing"),
    ("flight.max_bank_deg", 30, "flight.max_bank_deg: is only used with vehicle: fixed-wing"),
    ("terrain.sea_level_m", "sea", "terrain.sea_level_m: must be a number"),
    ("coverage.turnaround_m", -3, "coverage.turnaround_m: must be >= 0"),
    ("airspace.ceiling_agl_m", 50, "airspace.ceiling_agl_m: flight.height_agl_m (80) plus"),
    ("airspace.floor_m", 50, "airspace.floor_m: unknown key"),
    ("formation.min_separation_m", 1e6, "formation.min_separation_m: must be <= 10000"),
    # sorties and airspace (issue 12)
    ("flight.endurance_s", 1800, "flight.endurance_s: needs a launch site"),
    ("flight.endurance_s", -5, "flight.endurance_s: must be > 0"),
    ("launch", {"where": [1, 2]}, "launch.at: is required"),
    ("launch", {"at": [200, 95]}, "launch.at: latitude must be within"),
    ("landing", {"return": "rtl"}, "landing: needs a launch site"),
    ("flight.reserve", 1.5, "flight.reserve: must be < 1"),
    ("airspace.no_fly", "missing.geojson", "airspace.no_fly: file not found"),
]


def test_vehicle_defaults_are_the_autopilots(tmp_path):
    data = _base(tmp_path)
    m = load_mission(_write(tmp_path, data))
    e = m.envelope
    assert (e.vehicle, e.max_climb_mps, e.max_descent_mps, e.max_accel_mps2) == ("multirotor", 3.0, 1.5, 2.5)
    assert e.cruise_speed_mps == e.max_speed_mps == 10.0 and e.min_speed_mps == 0.0
    data["flight"].update(vehicle="fixed-wing", max_speed_mps=16, cruise_speed_mps=12)
    data["airspace"] = {"ceiling_agl_m": 120}
    m = load_mission(_write(tmp_path, data))
    e = m.envelope
    assert (e.max_climb_mps, e.max_descent_mps, e.max_accel_mps2) == (5.0, 5.0, 2.5)
    assert e.min_speed_mps == 9.0 and e.max_bank_deg == 30.0 and m.airspace.ceiling_agl_m == 120.0
    # the minimum turn radius at the minimum speed: v^2 / min(g tan(bank), max_accel)
    assert e.min_turn_radius_m(9.0) == pytest.approx(81.0 / 2.5)


@pytest.mark.parametrize(
    "key,value,expected",
    [
        ("min_speed_mps", 13, "flight.min_speed_mps: must be < flight.cruise_speed_mps"),
        ("max_bank_deg", 85, "flight.max_bank_deg: must be < 80"),
    ],
)
def test_fixed_wing_keys_are_validated(tmp_path, key, value, expected):
    data = _base(tmp_path)
    data["flight"].update(vehicle="fixed-wing", max_speed_mps=16, cruise_speed_mps=12)
    data["flight"][key] = value
    with pytest.raises(MissionError) as e:
        load_mission(_write(tmp_path, data))
    assert str(e.value).startswith(expected), str(e.value)


@pytest.mark.parametrize("field,value,expected", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_missions_name_the_field(tmp_path, field, value, expected):
    data = _base(tmp_path)
    if field == "formation.spacing_m":
        # the paper's triangle, 30 m a side; under pos its followers fly abreast a lane (120 m) out
        data["coverage"]["pattern"] = "paper"
    _set(data, field, value)
    with pytest.raises(MissionError) as e:
        load_mission(_write(tmp_path, data))
    assert str(e.value).startswith(expected), str(e.value)


def test_custom_shape_offsets_must_be_triples(tmp_path):
    data = _base(tmp_path)
    data["formation"] = {"shape": "custom", "offsets_m": [[1, 2, 3], [4, 5]]}
    with pytest.raises(MissionError, match=r"^formation.offsets_m\[1\]: must be \[back, right, up\]"):
        parse_mission(data, tmp_path)
    data["formation"] = {"shape": "custom"}
    with pytest.raises(MissionError, match=r"^formation.offsets_m: is required"):
        parse_mission(data, tmp_path)


def test_gaussian_component_errors_name_the_index(tmp_path):
    data = _base(tmp_path)
    data["probability"] = {
        "gaussians": {
            "components": [{"mean": [10, 20], "sigma_m": [100, 50]}, {"mean": [10, 20], "sigma_m": [50, 100]}]
        }
    }
    with pytest.raises(MissionError, match=r"probability.gaussians.components\[1\].sigma_m: major"):
        parse_mission(data, tmp_path)


def test_not_yaml_and_missing_file_name_the_file(tmp_path):
    p = tmp_path / "broken.yaml"
    p.write_text("name: [unclosed\n")
    with pytest.raises(MissionError, match="not valid YAML"):
        load_mission(p)
    with pytest.raises(MissionError, match="mission file not found"):
        load_mission(tmp_path / "nope.yaml")
    p.write_text("- just\n- a list\n")
    with pytest.raises(MissionError, match="must be a YAML mapping"):
        load_mission(p)


def test_custom_offsets_closer_than_the_separation_name_offsets(tmp_path):
    data = _base(tmp_path)
    data["formation"] = {
        "shape": "custom",
        "offsets_m": [[-60, -20, 0], [-60, 20, 0]],
        "min_separation_m": 50,
    }
    with pytest.raises(MissionError, match=r"^formation.offsets_m: two UAVs of the shape are 40 m"):
        parse_mission(data, tmp_path)
