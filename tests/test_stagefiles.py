"""Stage files (fm2plan.io.stagefiles): exact round trips through real files, helpful errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from rasterio.warp import transform as rio_transform

from fm2plan.core.model import Formation, Grid, Mixture, Path3D, Track
from fm2plan.errors import InputError
from fm2plan.io import stagefiles as sf
from fm2plan.io import staging as atomic
from tests.test_io import CRS, make_grid, make_terrain, make_track, make_zigzag, make_zones


@pytest.fixture(scope="module")
def terr():
    return make_terrain(make_grid())


def _roundtrip(tmp_path, name, text, load, **kw):
    f = atomic.write_text(tmp_path / name, text)
    return load(f.read_bytes(), source=str(f), **kw)


def _awkward(rng, shape):
    """Floats that do not survive a careless serialiser: many digits, tiny and huge."""
    a = rng.normal(0, 1, shape) * 10.0 ** rng.integers(-12, 4, shape)
    return a + 316000.123456789012


def test_mixture_roundtrip_exact(tmp_path, terr):
    rng = np.random.default_rng(7)
    k = 3
    A = rng.normal(0, 300, (k, 2, 2))
    cov = A @ A.transpose(0, 2, 1) + 1e3 * np.eye(2)
    w = rng.random(k)
    mix = Mixture(weights=w / w.sum(), means=_awkward(rng, (k, 2)), covariances=cov, bic=-1234.5)
    back = _roundtrip(tmp_path, "mix.json", sf.dump_mixture(mix, terr), sf.load_mixture, grid=terr.grid)
    for name in ("weights", "means", "covariances"):
        a, b = getattr(mix, name), getattr(back, name)
        assert a.dtype == b.dtype and np.array_equal(a, b), name
    assert back.bic == mix.bic
    # the GeoJSON points are the means in lon/lat
    doc = json.loads((tmp_path / "mix.json").read_text())
    pts = np.array([f["geometry"]["coordinates"] for f in doc["features"]])
    lon, lat = rio_transform(CRS, "EPSG:4326", mix.means[:, 0].tolist(), mix.means[:, 1].tolist())
    assert np.allclose(pts[:, 0], lon, atol=6e-8) and np.allclose(pts[:, 1], lat, atol=6e-8)
    # no bic, no terrain
    mix2 = Mixture(weights=mix.weights, means=mix.means, covariances=mix.covariances)
    assert sf.load_mixture(sf.dump_mixture(mix2)).bic is None


def test_zones_roundtrip_exact(tmp_path, terr):
    g = terr.grid
    zones = make_zones(g)
    rng = np.random.default_rng(1)
    labels = zones.labels.copy()
    labels[25:30, 20:28] = 2
    labels[rng.random(g.shape) < 0.05] = 3  # many short runs
    zones = type(zones)(grid=g, labels=labels, level=1.234567890123e-7, zones=zones.zones)
    back = _roundtrip(tmp_path, "zones.geojson", sf.dump_zones(zones, terr), sf.load_zones, grid=g)
    assert back.grid == g and back.level == zones.level
    assert back.labels.dtype == labels.dtype and np.array_equal(back.labels, labels)
    assert len(back.zones) == 1
    a, b = zones.zones[0], back.zones[0]
    assert (a.label, a.area_m2, a.poa) == (b.label, b.area_m2, b.poa)
    assert np.array_equal(a.axis, b.axis) and np.array_equal(a.outline, b.outline)
    doc = json.loads((tmp_path / "zones.geojson").read_text())
    assert {f["properties"]["kind"] for f in doc["features"]} == {"zone", "medial_axis"}
    assert doc["fm2plan"]["type"] == "zones"
    # run-length encoding is much smaller than the raster for blocky labels
    plain = make_zones(g)
    rle = json.loads(sf.dump_zones(plain))["fm2plan"]["labels_rle"]
    assert len(rle["values"]) < 0.1 * plain.labels.size


def test_path2d_roundtrip_exact(tmp_path, terr):
    zz = make_zigzag(terr.grid)
    rng = np.random.default_rng(2)
    zz = type(zz)(
        xy=zz.xy + rng.normal(0, 1e-3, zz.xy.shape), kind=zz.kind, zone=zz.zone, lane_spacing_m=90.00000000001
    )
    back = _roundtrip(tmp_path, "zz.geojson", sf.dump_path2d(zz, terr), sf.load_path2d, grid=terr.grid)
    assert np.array_equal(back.xy, zz.xy) and back.xy.dtype == np.float64
    assert np.array_equal(back.kind, zz.kind) and back.kind.dtype == np.int8
    assert np.array_equal(back.zone, zz.zone) and back.zone.dtype == np.int32
    assert back.lane_spacing_m == zz.lane_spacing_m


def test_path3d_roundtrip_exact(tmp_path, terr):
    tr = make_track(terr, seed=5)
    p = Path3D(xyz=tr.xyz, agl=tr.agl, ideal=tr.xyz[::3] + [0.0, 0.0, 1.0 / 3.0], nz=17)
    back = _roundtrip(tmp_path, "leader.geojson", sf.dump_path3d(p, terr), sf.load_path3d)
    for name in ("xyz", "agl", "ideal"):
        assert np.array_equal(getattr(back, name), getattr(p, name)), name
    assert back.nz == 17


def test_formation_roundtrip_exact_with_nan(tmp_path, terr):
    tracks = [make_track(terr, "leader", seed=1), make_track(terr, "follower-1", dy=-50, seed=2)]
    tr = tracks[1]
    rel = tr.rel_speed.copy()
    rel[3] = np.nan
    rel[4] = np.inf
    tracks[1] = Track(tr.uav, tr.t, tr.xyz, tr.agl, rel, tr.speed_mps, tr.vz_mps)
    form = Formation(tracks=tracks)  # min_separation_m = nan by default
    text = sf.dump_formation(form, terr)
    json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard JSON constant {c}"))
    back = _roundtrip(tmp_path, "f.geojson", text, sf.load_formation, grid=terr.grid)
    assert math.isnan(back.min_separation_m)
    assert [t.uav for t in back.tracks] == ["leader", "follower-1"]
    for a, b in zip(form.tracks, back.tracks):
        for name in ("t", "xyz", "agl", "rel_speed", "speed_mps", "vz_mps"):
            assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name
    doc = json.loads(text)
    kinds = [f["properties"]["kind"] for f in doc["features"]]
    assert kinds == ["trajectory", "trajectory"]
    assert sf.stage_kind(text) == "formation"


def test_wrong_kind_names_file_and_stages(tmp_path, terr):
    f = atomic.write_text(tmp_path / "zones.geojson", sf.dump_zones(make_zones(terr.grid), terr))
    with pytest.raises(InputError) as e:
        sf.load_path2d(f.read_text(), source=str(f))
    msg = str(e.value)
    assert "expected a zigzag file, got zones" in msg and str(f) in msg
    with pytest.raises(InputError, match="stdin"):
        sf.load_mixture(f.read_text(), source="-")


@pytest.mark.parametrize(
    "text,what",
    [
        ("", "empty"),
        ("{not json", "not JSON"),
        ('{"type": "FeatureCollection", "features": []}', "no 'fm2plan'|without an 'fm2plan'"),
        ("[1, 2]", "fm2plan"),
    ],
)
def test_malformed_inputs(text, what):
    with pytest.raises(InputError, match=what):
        sf.load_path3d(text, source="leader.geojson")


def test_truncated_and_tampered_payloads(terr):
    text = sf.dump_path3d(Path3D(xyz=np.zeros((4, 3)), agl=np.zeros(4), ideal=np.zeros((2, 3))))
    doc = json.loads(text)
    doc["fm2plan"]["xyz"]["data"] = doc["fm2plan"]["xyz"]["data"][:-1]
    with pytest.raises(InputError, match="malformed leader file"):
        sf.load_path3d(json.dumps(doc), source="x")
    doc = json.loads(text)
    del doc["fm2plan"]["agl"]
    with pytest.raises(InputError, match="malformed leader file.*agl"):
        sf.load_path3d(json.dumps(doc), source="x")
    doc = json.loads(text)
    doc["fm2plan"]["format"] = 99
    with pytest.raises(InputError, match="format"):
        sf.load_path3d(json.dumps(doc), source="x")
    doc = json.loads(sf.dump_zones(make_zones(terr.grid)))
    doc["fm2plan"]["labels_rle"]["counts"][0] += 1
    with pytest.raises(InputError, match="run lengths"):
        sf.load_zones(json.dumps(doc), source="z")


def test_grid_mismatch_is_refused(terr):
    text = sf.dump_path2d(make_zigzag(terr.grid), terr)
    other = Grid(crs=CRS, x0=terr.grid.x0 + 15.0, y0=terr.grid.y0, cell=30.0, nx=40, ny=30)
    with pytest.raises(InputError, match="different planning grid"):
        sf.load_path2d(text, source="zz", grid=other)
    utm18 = Grid(crs="EPSG:32618", x0=0, y0=0, cell=30.0, nx=40, ny=30)
    with pytest.raises(InputError, match="EPSG:32618"):
        sf.load_path2d(text, source="zz", grid=utm18)
    assert sf.load_path2d(text, source="zz", grid=terr.grid).xy.shape[1] == 2


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=50, deadline=None, derandomize=True)
@given(
    seed=st.integers(0, 2**32 - 1),
    nx=st.integers(1, 30),
    ny=st.integers(1, 30),
    k=st.integers(0, 5),
    p=st.floats(0.0, 1.0),
)
def test_labels_rle_property(seed, nx, ny, k, p):
    rng = np.random.default_rng(seed)
    g = Grid(crs=CRS, x0=0.0, y0=0.0, cell=10.0, nx=nx, ny=ny)
    labels = np.where(rng.random((nx, ny)) < p, rng.integers(0, k + 1, (nx, ny)), 0)
    labels = labels.astype(np.int32)
    z = make_zones(make_grid())
    zones = type(z)(grid=g, labels=labels, level=0.5, zones=[])
    back = sf.load_zones(sf.dump_zones(zones))
    assert back.labels.dtype == np.int32 and np.array_equal(back.labels, labels)
