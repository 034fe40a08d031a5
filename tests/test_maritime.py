"""Issue 28: a surface leader's mission -- its keys, the one-line refusals naming the field, and the
formation's values (the envelope every member can keep, the depth profile within the band)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.errors import MissionError
from fm2plan.flight.maritime import depth_profile
from fm2plan.mission.load import parse_mission
from tests.rasters import write_geotiff

BASE = {
    "name": "sea",
    "terrain": {"dem": "dem.tif", "cell_m": 25},
    "probability": {"gaussians": {"components": [{"mean": [-0.92, 37.6], "sigma_m": [200, 100]}]}},
    "flight": {"vehicle": "surface", "max_speed_mps": 3.0, "turn_radius_m": 30},
    "surface": {"coast_clearance_m": 100},
    "formation": {
        "shape": "pyramid",
        "spacing_m": 60,
        "min_separation_m": 30,
        "followers": {"vehicle": "underwater", "max_speed_mps": 2.0, "min_depth_m": 5},
    },
}


def _mission(tmp_path: Path, **changes):
    (tmp_path / "dem.tif").write_bytes(b"")
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    for key, value in changes.items():
        sec, _, field = key.partition("__")
        if not field:
            data[sec] = value
        elif value is None:
            data[sec].pop(field, None)
        else:
            data[sec][field] = value
    return parse_mission(data, tmp_path)


def test_the_formation_moves_at_what_every_member_can_keep(tmp_path):
    m = _mission(tmp_path)
    env = m.envelope
    # the submarines' 2 m/s less room for their 0.5 m/s vertical rate, under the ship's 3 m/s
    assert env.max_speed_mps == pytest.approx(np.sqrt(2.0**2 - 0.5**2))
    # the ship's turn radius caps the lateral acceleration at cruise speed
    assert env.max_accel_mps2 <= env.cruise_speed_mps**2 / 30 + 1e-12
    assert len(m.follower_vehicles) == 4 and all(f.vehicle == "underwater" for f in m.follower_vehicles)
    # the plan is lifted above the sea by the deepest slot's depth (a translation, lowered after)
    assert m.planning_height_m == pytest.approx(m.flight.height_agl_m + 30.0)


@pytest.mark.parametrize(
    "changes, where",
    [
        ({"flight__turn_radius_m": -1}, "flight.turn_radius_m"),
        ({"formation__followers": None}, "formation.followers"),
        ({"formation__followers": [{"vehicle": "underwater"}] * 3}, "formation.followers"),
        ({"formation__followers": {"vehicle": "rov"}}, "formation.followers.vehicle"),
        (
            {"formation__followers": {"max_climb_mps": 3.0, "max_speed_mps": 2.0}},
            "formation.followers.max_climb_mps",
        ),
        ({"terrain": {"flat": -50.0}}, "formation.followers"),
        ({"terrain": {"dem": "dem.tif", "sea_level_m": None}}, "terrain.sea_level_m"),
        ({"surface__coast_clearance_m": -5}, "surface.coast_clearance_m"),
        ({"flight__endurance_s": 3600, "launch": {"at": [-0.92, 37.6]}}, "flight.endurance_s"),
    ],
)
def test_bad_surface_missions_name_the_field(tmp_path, changes, where):
    with pytest.raises(MissionError) as e:
        _mission(tmp_path, **changes)
    assert e.value.where == where, str(e.value)


def test_surface_keys_need_a_surface_leader(tmp_path):
    with pytest.raises(MissionError) as e:
        _mission(tmp_path, flight={"vehicle": "multirotor"})
    assert e.value.where == "surface"
    with pytest.raises(MissionError) as e:
        _mission(tmp_path, flight={"vehicle": "multirotor"}, surface=None)
    assert e.value.where == "formation.followers"
    with pytest.raises(MissionError) as e:
        _mission(tmp_path, flight={"vehicle": "multirotor", "turn_radius_m": 20}, surface=None)
    assert e.value.where == "flight.turn_radius_m"


def test_depth_profile_keeps_the_band_and_the_rates():
    """Against a brute-force reference: the least rate-limited function above the floor is
    ``max_j lo_j - rate |t_i - t_j|`` (climb toward a later high point, descend after one)."""
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.5, 4.0, 300))
    lo = -40 + 25 * np.exp(-(((t - t.mean()) / 60) ** 2)) + rng.normal(0, 1.5, t.size)
    z = depth_profile(t, lo, -30.0, -5.0, climb_mps=0.4, descent_mps=0.25)
    dt = t[:, None] - t[None, :]
    ref = np.max(np.where(dt >= 0, lo[None, :] - 0.25 * dt, lo[None, :] + 0.4 * dt), axis=1)
    np.testing.assert_allclose(z, np.maximum(ref, -30.0), atol=1e-9)
    assert np.all(z >= lo - 1e-9) and np.all(z <= -5.0)
    vz = np.diff(z) / np.diff(t)
    assert vz.max() <= 0.4 + 1e-9 and vz.min() >= -0.25 - 1e-9


def _dem(tmp_path: Path, z_rowcol) -> Path:
    from rasterio.transform import from_origin

    return write_geotiff(
        tmp_path / "dem.tif",
        np.asarray(z_rowcol, np.float32),
        "EPSG:32630",
        from_origin(680_000, 4_167_000, 25, 25),
    )


def _yaml(tmp_path: Path, extra: str = "", followers: str | None = None) -> Path:
    from rasterio.warp import transform

    (lon,), (lat,) = transform("EPSG:32630", "EPSG:4326", [681_000.0], [4_166_200.0])
    fol = followers or "{vehicle: underwater, min_depth_m: 5, seabed_clearance_m: 8}"
    text = f"""
name: sea
terrain: {{dem: dem.tif, cell_m: 25, margin_m: 300}}
probability: {{gaussians: {{components: [{{mean: [{lon:.6f}, {lat:.6f}], sigma_m: [150, 100]}}]}}}}
flight: {{vehicle: surface, max_speed_mps: 3}}
formation: {{shape: pyramid, spacing_m: 60, min_separation_m: 30, followers: {fol}}}
output: {{dir: out, formats: [csv]}}
{extra}"""
    (tmp_path / "m.yaml").write_text(text)
    return tmp_path / "m.yaml"


def _run(path: Path):
    r = CliRunner().invoke(app, ["run", str(path), "-q", "--workers", "1"])
    return r.exit_code, r.output.strip()


def test_a_dem_without_bathymetry_is_refused_in_one_line(tmp_path):
    _dem(tmp_path, np.full((64, 80), 3.0) + np.arange(80)[None, :] * 0.1)
    code, out = _run(_yaml(tmp_path))
    assert code == 1 and len(out.splitlines()) == 1 and "terrain.dem" in out and "bathymetry" in out, out
    assert not (tmp_path / "out").exists()


def test_a_depth_band_deeper_than_the_water_is_refused(tmp_path):
    _dem(tmp_path, np.full((64, 80), -20.0))
    code, out = _run(
        _yaml(tmp_path, followers="{vehicle: underwater, min_depth_m: 15, seabed_clearance_m: 8}")
    )
    assert code == 1 and len(out.splitlines()) == 1 and "formation.followers[0]" in out, out
    assert "water column" in out


def test_a_launch_on_land_is_refused(tmp_path):
    from rasterio.warp import transform

    z = np.full((64, 80), -60.0)
    z[:, :15] = 20.0  # land on the west
    _dem(tmp_path, z)
    (lon,), (lat,) = transform("EPSG:32630", "EPSG:4326", [680_100.0], [4_166_200.0])
    code, out = _run(_yaml(tmp_path, extra=f"launch: {{at: [{lon:.6f}, {lat:.6f}]}}\n"))
    assert code == 1 and len(out.splitlines()) == 1 and "launch.at" in out and "on land" in out, out


def test_a_submarine_track_keeps_its_vehicle_and_depths_through_a_stage_file():
    from fm2plan.core.model import Formation, Track
    from fm2plan.io.stagefiles import dump_formation, load_formation

    rng = np.random.default_rng(1)
    n = 7
    tr = Track(
        uav="follower-1",
        t=np.cumsum(rng.uniform(1, 2, n)),
        xyz=rng.normal(size=(n, 3)),
        agl=rng.normal(size=n),
        rel_speed=rng.uniform(0, 1, n),
        speed_mps=rng.uniform(0, 2, n),
        vz_mps=rng.normal(size=n),
        vehicle="underwater",
        depth_m=rng.uniform(5, 50, n),
    )
    back = load_formation(dump_formation(Formation(tracks=[tr]))).tracks[0]
    assert back.vehicle == "underwater"
    np.testing.assert_array_equal(back.depth_m, tr.depth_m)
    # an aircraft's track has neither (its stage file is as before)
    plain = load_formation(
        dump_formation(Formation(tracks=[Track(**{**tr.__dict__, "vehicle": None, "depth_m": None})]))
    )
    assert plain.tracks[0].vehicle is None and plain.tracks[0].depth_m is None
    assert "depth_m" not in dump_formation(Formation(tracks=[plain.tracks[0]]))
