"""Issue 28 property tests: a ship and four mini-submarines planned on random coastal topobathy DEMs.

Each example writes its own DEM (a coast, a shelf, a shoal rising into the submarines' band, noise)
as a GeoTIFF in a temporary folder, plans it with ``fm2plan run`` and checks every row with the
independent checker :mod:`tests.maritime_checks`, which reads only the CSV rows and the GeoTIFF:

- the ship on the sea surface, at least ``surface.coast_clearance_m`` from land, rows and between;
- every submarine inside its depth band (``min_depth_m`` below the surface, ``seabed_clearance_m``
  above the seabed), rows and between;
- 3D separation between every two vehicles, exact between rows;
- each vehicle within its own speed, vertical rates and acceleration, the ship within its turn
  radius.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from fm2plan.cli import app
from tests import maritime_checks as mc
from tests.rasters import write_geotiff

CRS = "EPSG:32630"
WEST, NORTH, CELL = 680_000.0, 4_167_000.0, 25.0
NX, NY = 76, 64  # columns, rows
SHIP_V, SUB_V, SUB_VZ = 3.0, 2.2, 0.4
SHIP_A, SUB_A = 0.4, 0.5  # the ship's max_accel_mps2, the submarines' default
TURN_R = 30.0  # the ship's turn_radius_m
MIN_DEPTH, CLEARANCE, COAST, SEP = 5.0, 8.0, 100.0, 30.0


def coastal_dem(
    seed: int, coast_frac: float, shelf_m: float, shoal_top_m: float, shoal_at=None
) -> np.ndarray:
    """A random coastal topobathy surface (raster order), metres: land to the west, a shelf
    falling to ``-shelf_m`` eastwards, a shoal rising to ``shoal_top_m`` offshore (at random, or
    at ``shoal_at``, shares of the width and height from the south-west corner), noise."""
    rng = np.random.default_rng(seed)
    x = (np.arange(NX) + 0.5) * CELL
    y = (np.arange(NY)[::-1] + 0.5) * CELL
    X, Y = np.meshgrid(x, y)
    w, h = NX * CELL, NY * CELL
    phase = rng.uniform(0, 2 * np.pi)
    coast = coast_frac * w + 60.0 * np.sin(2 * np.pi * Y / (0.7 * h) + phase)
    d = X - coast
    land = 40.0 * np.tanh(-d / 300.0)
    shelf = -shelf_m * (1.0 - np.exp(-d / 500.0))
    sx, sy = rng.uniform(0.55, 0.8) * w, rng.uniform(0.3, 0.7) * h
    if shoal_at is not None:
        sx, sy = shoal_at[0] * w, shoal_at[1] * h
    bump = np.exp(-(((X - sx) / 180.0) ** 2 + ((Y - sy) / 140.0) ** 2))
    sea = shelf + bump * (shoal_top_m - shelf).clip(min=0)
    z = np.where(d < 0, land, sea) + rng.normal(0.0, 0.6, X.shape)
    return z.astype(np.float32)


def mission_yaml(
    dem: Path,
    lon: float,
    lat: float,
    angle: float,
    min_depth: float = MIN_DEPTH,
    clearance: float = CLEARANCE,
) -> str:
    return f"""
name: sea
seed: 5
terrain: {{dem: {dem.name}, cell_m: {CELL}, cell_z_m: 10, margin_m: 500, sea_level_m: 0.0}}
probability:
  gaussians:
    components: [{{mean: [{lon:.6f}, {lat:.6f}], sigma_m: [220, 130], angle_deg: {angle:.1f}}}]
area: {{mass: 0.5}}
coverage: {{lane_spacing_m: 100}}
flight: {{vehicle: surface, max_speed_mps: {SHIP_V}, max_accel_mps2: {SHIP_A}, turn_radius_m: {TURN_R},
          height_agl_m: 60, min_agl_m: 30}}
surface: {{coast_clearance_m: {COAST}}}
smoothing: {{tube_radius_m: 40, saturation_m: 40}}
formation:
  shape: pyramid
  spacing_m: 60
  min_separation_m: {SEP}
  cycle_s: 20
  followers: {{vehicle: underwater, max_speed_mps: {SUB_V}, max_climb_mps: {SUB_VZ},
              max_descent_mps: {SUB_VZ}, min_depth_m: {min_depth}, seabed_clearance_m: {clearance}}}
output: {{dir: out, formats: [csv, geojson, plan, waypoints]}}
"""


def plan(
    folder: Path,
    seed: int,
    coast_frac: float,
    shelf_m: float,
    shoal_top_m: float,
    angle: float,
    shoal_at=None,
    band: tuple[float, float] = (MIN_DEPTH, CLEARANCE),
):
    from rasterio.transform import from_origin
    from rasterio.warp import transform

    dem = write_geotiff(
        folder / "dem.tif",
        coastal_dem(seed, coast_frac, shelf_m, shoal_top_m, shoal_at),
        CRS,
        from_origin(WEST, NORTH, CELL, CELL),
    )
    # the search area offshore, in the middle of the water
    cx = WEST + (coast_frac + 1.0) / 2 * NX * CELL
    cy = NORTH - 0.5 * NY * CELL
    (lon,), (lat,) = transform(CRS, "EPSG:4326", [cx], [cy])
    (folder / "m.yaml").write_text(mission_yaml(dem, lon, lat, angle, *band))
    r = CliRunner().invoke(app, ["run", str(folder / "m.yaml"), "-q", "--workers", "1"])
    assert r.exit_code == 0, r.output
    return dem, folder / "out"


LIMITS = dict(
    ship_v=SHIP_V,
    sub_v=SUB_V,
    sub_vz=SUB_VZ,
    ship_a=SHIP_A,
    sub_a=SUB_A,
    turn_r=TURN_R,
    min_depth=MIN_DEPTH,
    clearance=CLEARANCE,
    coast=COAST,
    sep=SEP,
)


def check_plan(dem_path: Path, out: Path, lim: dict = LIMITS) -> dict:
    """Every invariant of the module docstring, from the CSV rows and the DEM alone."""
    dem = mc.Dem(dem_path)
    names = ["leader"] + [f"follower-{k}" for k in range(1, 5)]
    tracks = {}
    for n in names:
        rows = mc.read_rows(out / f"{n}.csv")
        t, p = mc.positions(rows, dem)
        tracks[n] = (t, p)
        v, up, down = mc.rates(t, p)
        if n == "leader":
            dist, off = mc.ship_coast_distance(p, dem, 0.0)
            assert off <= 1e-3, f"the ship leaves the surface by {off} m"
            assert dist >= lim["coast"] - 0.05, f"the ship comes {dist:.1f} m from land"
            assert v <= lim["ship_v"] * 1.001 + 0.01
            assert mc.max_accel(t, p) <= lim["ship_a"] * 1.01 + 0.01
            # its turns no tighter than its radius (5 % for the rows' corners)
            assert mc.min_turn_radius(p) >= 0.95 * lim["turn_r"], mc.min_turn_radius(p)
        else:
            assert "depth_m" in rows
            np.testing.assert_allclose(rows["depth_m"], -rows["alt_m"], atol=2e-3)
            depth, clear = mc.depth_band(p, dem, 0.0)
            assert depth >= lim["min_depth"] - 2e-3, f"{n} at {depth:.3f} m deep"
            assert clear >= lim["clearance"] - 2e-3, f"{n} {clear:.3f} m above the seabed"
            assert v <= lim["sub_v"] * 1.001 + 0.01, f"{n} at {v:.3f} m/s"
            vz = lim["sub_vz"] * 1.001 + 2e-3
            assert up <= vz and down <= vz, (n, up, down)
            assert mc.max_accel(t, p) <= lim["sub_a"] * 1.01 + 0.01, n
    sep = mc.min_separation_3d(list(tracks.values()))
    assert sep >= lim["sep"] - 0.02, f"two vehicles {sep:.2f} m apart"
    return {n: tracks[n] for n in names}


_SETTINGS = settings(
    max_examples=10,
    derandomize=True,
    deadline=None,
    phases=[Phase.explicit, Phase.generate],  # no shrinking: a failure is printed as it is found
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@_SETTINGS
@given(
    seed=st.integers(0, 10_000),
    coast_frac=st.floats(0.12, 0.3),
    shelf_m=st.floats(60.0, 110.0),
    shoal_top_m=st.floats(-40.0, -14.0),
    angle=st.floats(-80.0, 80.0),
    min_depth=st.floats(2.0, 10.0),
    clearance=st.floats(4.0, 12.0),
)
def test_ship_and_submarines_keep_their_bands_on_random_coasts(
    seed, coast_frac, shelf_m, shoal_top_m, angle, min_depth, clearance
):
    with tempfile.TemporaryDirectory() as d:
        dem, out = plan(Path(d), seed, coast_frac, shelf_m, shoal_top_m, angle, band=(min_depth, clearance))
        tracks = check_plan(dem, out, LIMITS | {"min_depth": min_depth, "clearance": clearance})
        rep = json.loads((out / "report.json").read_text())
        assert rep["checks"]["depth_band_ok"] and rep["checks"]["coast_ok"] and rep["checks"]["envelope_ok"]
        # the nominal depth (the pyramid's 30 m) is flown where the water is deep enough
        for k in range(1, 5):
            assert -tracks[f"follower-{k}"][1][:, 2].min() >= 30.0 - 1e-3


def test_the_pyramid_rises_over_a_shoal(tmp_path):
    """On a shoal 22 m deep under the search area the submarines come up (at least 10 m above
    their 30 m nominal depth) and fly their nominal depth where the water is deep again."""
    dem, out = plan(tmp_path, 7, 0.15, 100.0, -22.0, 0.0, shoal_at=(0.575, 0.5))
    tracks = check_plan(dem, out)
    d = np.concatenate([-tracks[f"follower-{k}"][1][:, 2] for k in range(1, 5)])
    assert d.min() <= 30.0 - 10.0, d.min()
    assert d.max() >= 30.0 - 1e-3


@pytest.mark.parametrize("seed", [3])
def test_the_plan_files_are_relative_to_the_surface(tmp_path, seed):
    """ArduSub's .plan: frame 3 (relative to home on the surface), negative altitudes, the
    submarine vehicle type; the ship's a boat at 0."""
    _, out = plan(tmp_path, seed, 0.2, 90.0, -35.0, 30.0)
    sub = json.loads((out / "follower-1.plan").read_text())
    ship = json.loads((out / "leader.plan").read_text())
    assert sub["mission"]["vehicleType"] == 12 and ship["mission"]["vehicleType"] == 11
    alts = [it["params"][6] for it in sub["mission"]["items"]]
    assert all(it["frame"] == 3 and it["AltitudeMode"] == 1 for it in sub["mission"]["items"])
    assert max(alts) <= -MIN_DEPTH + 1e-6
    assert all(it["params"][6] == 0 for it in ship["mission"]["items"])
    rows = (out / "follower-1.waypoints").read_text().splitlines()
    assert rows[0] == "QGC WPL 110" and all(r.split("\t")[2] == "3" for r in rows[2:])


def test_a_coast_where_a_u_turn_climb_met_the_band_top(tmp_path):
    """Found by a 12-example run of the property above: the formation planner parted two
    submarines in a U-turn by a long climb, above the ship, that the band's top (``min_depth_m``)
    cut, and no room was left in the band to part them (27.4 m apart for 30). The plan's ceiling
    at the ship's level (``plan.team.build_clearance``) keeps the climbs below it."""
    dem, out = plan(tmp_path, 1683, 0.3, 79.68425467844125, -38.038069750929004, 0.0)
    check_plan(dem, out)


def test_the_shipped_coast_mission_plans_and_holds(tmp_path):
    """configs/coast_ship.yaml (paper Fig. 23) plans with ``fm2plan run`` and every row holds on
    its committed topobathy DEM, with the limits the config states."""
    root = Path(__file__).resolve().parents[1]
    r = CliRunner().invoke(
        app,
        ["run", str(root / "configs" / "coast_ship.yaml"), "-q", "--workers", "1", "--out", str(tmp_path)],
    )
    assert r.exit_code == 0, r.output
    lim = dict(
        ship_v=4.0,
        sub_v=2.5,
        sub_vz=0.5,
        ship_a=0.4,
        sub_a=0.3,
        turn_r=40.0,
        min_depth=8.0,
        clearance=10.0,
        coast=150.0,
        sep=40.0,
    )
    tracks = check_plan(root / "configs" / "coast_topobathy.tif", tmp_path, lim)
    # the submarines rise over the shoal (~-28 m) and fly the pyramid's 45 m where it is deep
    d = np.concatenate([-tracks[f"follower-{k}"][1][:, 2] for k in range(1, 5)])
    assert d.min() < 25.0 and d.max() >= 45.0 - 1e-3
    rep = json.loads((tmp_path / "report.json").read_text())
    assert all(rep["checks"].values()), rep["checks"]
    # the viewer draws the seabed (its own layer) under the sea surface
    import re

    page = (tmp_path / "mission.html").read_text()
    assert re.search(r'"name":\s*"seabed"', page) and re.search(r'"key":\s*"seabed"', page)
    # its timeline draws the seabed under the ship (not the sea surface it sails on), below every
    # submarine's depth there; and no min_agl_m line
    import base64

    start = page.index('<script id="fm2plan-data" type="application/json">')
    start = page.index(">", start) + 1
    data = json.loads(page[start : page.index("</script>", start)])
    trace = next(t for t in data["timeline"]["data"] if t.get("name") == "seabed under leader")
    bed = np.frombuffer(base64.b64decode(trace["y"]["bdata"]), "<f4")
    import rasterio

    with rasterio.open(root / "configs" / "coast_topobathy.tif") as ds:
        dem = ds.read(1)
    assert float(bed.max()) < 0.0 and float(bed.min()) >= float(dem.min()) - 1.0
    deepest_sub = min(float(tracks[f"follower-{k}"][1][:, 2].min()) for k in range(1, 5))
    assert float(bed.min()) < deepest_sub
    assert not any("min 30 m" in a.get("text", "") for a in data["timeline"]["layout"].get("annotations", []))
