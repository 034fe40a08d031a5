"""The briefing figures tested by what they draw (issue 25): the matplotlib Figure of each PNG
built from a small planned mission and its artists and labels read back, against references
computed apart from the drawing code: the no-fly ring (with its hole) and the sites transformed
from the mission's lon/lat with rasterio, the DEM's heights, the probability grid per km², the
CSV rows the run wrote (the track's length, its altitudes, its sortie column, its speeds).

Two missions on the golden DEM (tests/golden.py), planned once each (module fixtures): one
flown from a launch site in sorties (a no-fly zone with a hole, a mast), and the same split
between two teams.
"""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from fm2plan.io import figures, maps, outputs, plots
from tests import golden

# the golden DEM's planning frame (tests/golden.py: UTM 19N, 316.0-318.2 km E, 4902.8-4904.6 km N)
CRS = "EPSG:32619"
# a no-fly ring south-west of the zones, metres: the outer square and the hole inside it
NO_FLY_OUTER = [(316_120.0, 4_902_880.0), (316_680.0, 4_902_880.0), (316_680.0, 4_903_380.0)]
NO_FLY_OUTER += [(316_120.0, 4_903_380.0)]
NO_FLY_HOLE = [(316_300.0, 4_903_040.0), (316_500.0, 4_903_040.0), (316_500.0, 4_903_220.0)]
NO_FLY_HOLE += [(316_300.0, 4_903_220.0)]
LAUNCH_M = (317_050.0, 4_903_000.0)
MAST_M = (318_000.0, 4_904_350.0)


def _lonlat(points):
    from rasterio.warp import transform

    xs, ys = zip(*points)
    lon, lat = transform(CRS, "EPSG:4326", list(xs), list(ys))
    return [[round(a, 7), round(b, 7)] for a, b in zip(lon, lat)]


def _metric(lonlat):
    from rasterio.warp import transform

    lon, lat = zip(*lonlat)
    x, y = transform("EPSG:4326", CRS, list(lon), list(lat))
    return np.column_stack([x, y])


def _sortie_mission(folder: Path) -> Path:
    """The golden mission from a launch site, on a battery shorter than the survey, with a
    no-fly ring (a hole in it) and a mast."""
    path = golden.make_mission(folder)
    m = yaml.safe_load(path.read_text())
    outer, hole = _lonlat(NO_FLY_OUTER), _lonlat(NO_FLY_HOLE)
    no_fly = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {"name": "ring"},
                "geometry": {"type": "Polygon", "coordinates": [outer + outer[:1], hole + hole[:1]]},
            }
        ],
    }
    (folder / "no_fly.geojson").write_text(json.dumps(no_fly))
    mast = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {"name": "mast", "height_m": 60, "radius_m": 20},
                "geometry": {"type": "Point", "coordinates": _lonlat([MAST_M])[0]},
            }
        ],
    }
    (folder / "obstacles.geojson").write_text(json.dumps(mast))
    m["airspace"] = {"no_fly": "no_fly.geojson", "obstacles": "obstacles.geojson"}
    m["launch"] = {"at": _lonlat([LAUNCH_M])[0]}
    m["landing"] = {"return": "land"}
    m["flight"]["endurance_s"] = 900.0
    m["output"]["formats"] = ["csv", "png", "posterior", "html"]
    path.write_text(yaml.safe_dump(m, sort_keys=False))
    return path


class Planned:
    """A planned mission, its figures' data and the CSV rows written for it."""

    def __init__(self, folder: Path, path: Path):
        from fm2plan.mission import load_mission
        from fm2plan.plan import team as pipeline

        self.path = path
        self.mission = load_mission(path)
        self.result = pipeline.run(self.mission)
        form = self.result.formation
        bounds = form.sortie_bounds
        self.bounds = bounds
        self.out = folder / "out"
        outputs.write_outputs(self.mission, self.result, self.out, overwrite=True)
        self.data = figures.figure_data(self.mission, self.result, None, bounds)
        self.rows = {tr.uav: _read_csv(self.out / f"{tr.uav}.csv") for tr in form.tracks}


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    cols = {}
    for k in rows[0]:
        vals = [r[k] for r in rows]
        try:
            cols[k] = np.array(vals, dtype=np.float64)
        except ValueError:
            cols[k] = np.array(vals)
    return cols


@pytest.fixture(scope="module")
def sortie(tmp_path_factory) -> Planned:
    folder = tmp_path_factory.mktemp("figs-sortie")
    return Planned(folder, _sortie_mission(folder))


def _by_gid(ax, prefix: str) -> list:
    return [a for a in ax.get_children() if (a.get_gid() or "").startswith(prefix)]


def _lines(ax, prefix: str) -> list:
    return [a for a in ax.lines if (a.get_gid() or "").startswith(prefix)]


def _mission_fig(p: Planned):
    d = p.data
    return maps.mission_figure(
        d["terrain"],
        d["prob"],
        d["zones"],
        d["zigzag"],
        d["formation"],
        leader=d["leader"],
        airspace=d["airspace"],
        sites=d["sites"],
        title=d["title"],
    )


@pytest.fixture(scope="module")
def mission_fig(sortie):
    fig = _mission_fig(sortie)
    fig.canvas.draw()
    return fig


def test_the_map_draws_the_no_fly_ring_with_its_hole_where_the_mission_puts_it(sortie, mission_fig):
    ax = mission_fig.axes[0]
    (patch,) = _by_gid(ax, "no-fly")
    path = patch.get_path()
    starts = np.flatnonzero(path.codes == path.MOVETO)
    assert len(starts) == 2  # the outer ring and the hole
    # the rings the mission file gives (lon/lat), transformed back to the planning frame apart
    feature = json.loads((sortie.path.parent / "no_fly.geojson").read_text())["features"][0]
    want = [_metric(ring[:-1]) for ring in feature["geometry"]["coordinates"]]
    got = np.split(path.vertices * 1000.0, starts[1:])
    for ring, ref in zip(got, want):
        pts = ring[:-1] if len(ring) > len(ref) else ring  # the closing vertex
        d = np.hypot(pts[:, None, 0] - ref[None, :, 0], pts[:, None, 1] - ref[None, :, 1])
        assert d.min(axis=1).max() < 0.01 and d.min(axis=0).max() < 0.01  # same vertices, metres
    # the hole is open, the ring is filled: the pixels drawn (red in the ring, none in the hole)
    hole_c = np.mean(NO_FLY_HOLE, axis=0)
    ring_c = np.array([(NO_FLY_OUTER[0][0] + NO_FLY_HOLE[0][0]) / 2, hole_c[1]])
    outside = np.array([0.5 * (316_000.0 + NO_FLY_OUTER[0][0]), hole_c[1]])  # west of the ring
    hole = _redness(mission_fig, ax, hole_c)
    assert _redness(mission_fig, ax, ring_c) > hole + 25.0
    assert abs(hole - _redness(mission_fig, ax, outside)) < 5.0


def _redness(fig, ax, xy_m, half: int = 4) -> float:
    """Mean of R - (G + B) / 2 over a small window of the drawn figure around a planning point."""
    img = np.asarray(fig.canvas.buffer_rgba())[:, :, :3].astype(float)
    px, py = ax.transData.transform(np.asarray(xy_m) / 1000.0)
    r, c = int(round(img.shape[0] - py)), int(round(px))
    w = img[r - half : r + half + 1, c - half : c + half + 1]
    return float((w[:, :, 0] - 0.5 * (w[:, :, 1] + w[:, :, 2])).mean())


def test_the_map_marks_the_launch_site_and_the_mast(sortie, mission_fig):
    ax = mission_fig.axes[0]
    (mark,) = _lines(ax, "launch")
    at = _metric([sortie.mission.launch.at])[0]
    assert np.allclose([mark.get_xdata()[0], mark.get_ydata()[0]], at / 1000.0, atol=1e-6)
    assert mark.get_label() == "launch and landing"  # one site: landing.return is land
    # where the leader's CSV starts and ends (on the ground at the site)
    rows = sortie.rows["leader"]
    for k in (0, -1):
        assert math.hypot(rows["x_m"][k] - at[0], rows["y_m"][k] - at[1]) < 150.0
    (mast,) = _lines(ax, "obstacle")
    assert np.allclose([mast.get_xdata()[0], mast.get_ydata()[0]], np.array(MAST_M) / 1000.0, atol=1e-3)


def test_the_map_names_the_epsg_code_and_has_a_lon_lat_graticule(sortie, mission_fig):
    from rasterio.warp import transform

    ax = mission_fig.axes[0]
    assert "EPSG:32619" in ax.get_xlabel() and "UTM zone 19N" in ax.get_xlabel()
    assert "EPSG:32619" in ax.get_ylabel()
    meridians = _lines(ax, "graticule lon")
    parallels = _lines(ax, "graticule lat")
    assert len(meridians) >= 2 and len(parallels) >= 2
    for ln, which in [(m, 0) for m in meridians] + [(p, 1) for p in parallels]:
        value = float(ln.get_gid().split()[-1])
        ll = transform(CRS, "EPSG:4326", list(ln.get_xdata() * 1000.0), list(ln.get_ydata() * 1000.0))
        assert np.allclose(ll[which], value, atol=1e-7), ln.get_gid()
    # the longitudes as ticks on the top axis, where each meridian crosses the map's top edge
    top = [c for c in ax.child_axes if c.get_xlabel().startswith("longitude")][0]
    labels = [t.get_text() for t in top.get_xticklabels()]
    form = re.compile(r"(\d+)°(?:(\d\d(?:\.\d+)?)′)?W")
    assert labels and all(form.fullmatch(t) for t in labels), labels
    ymax = ax.get_ylim()[1] * 1000.0
    for x_km, text in zip(top.get_xticks(), labels):
        lon, _ = transform(CRS, "EPSG:4326", [x_km * 1000.0], [ymax])
        d, minutes = form.fullmatch(text).groups()
        assert abs(-(int(d) + float(minutes or 0) / 60.0) - lon[0]) < 1e-6, text


def test_the_contours_are_labelled_in_metres_within_the_dem(sortie, mission_fig):
    import rasterio

    with rasterio.open(sortie.path.parent / "dem.tif") as src:
        h = src.read(1)
    ax = mission_fig.axes[0]
    (cs,) = _by_gid(ax, "contours")
    texts = [t.get_text() for t in cs.labelTexts]
    assert len(texts) >= 3
    assert all(re.fullmatch(r"\d+ m", t) for t in texts), texts
    values = sorted({int(t[:-2]) for t in texts})
    assert all(h.min() < v < h.max() for v in values)
    assert set(values) <= {round(v) for v in cs.levels}
    step = np.diff(cs.levels).min()
    assert step in (10, 20, 25, 50, 100) and all(v % step == 0 for v in values)


def test_the_colour_bar_is_probability_per_km2_up_to_the_grids_maximum(sortie, mission_fig):
    ax = mission_fig.axes[0]
    (im,) = _by_gid(ax, "probability")
    cbar = im.colorbar
    assert cbar.ax.get_ylabel() == "probability per km²"
    cell_km2 = (sortie.mission.terrain.cell_m / 1000.0) ** 2
    want = float(np.max(sortie.result.prob)) / cell_km2
    assert math.isclose(im.norm.vmax, want, rel_tol=1e-12) and im.norm.vmin == 0.0
    # the posterior the run writes is per km² too: its prior (before any search) is the same unit
    assert 1.0 < want < 100.0  # a probability per km² of a 2 km² search, not per 400 m² cell


def _profile_fig(p: Planned):
    d = p.data
    return plots.profile_figure(
        d["terrain"],
        d["formation"].tracks[0],
        d["leader"],
        min_agl_m=d["min_agl_m"],
        ceiling_agl_m=d["ceiling_agl_m"],
        tube_radius_m=d["tube_radius_m"],
        title=d["title"],
    )


def test_the_profile_draws_every_curve_on_the_tracks_distance(sortie):
    fig = _profile_fig(sortie)
    ax = fig.axes[0]
    rows = sortie.rows["leader"]
    length_km = np.hypot(np.diff(rows["x_m"]), np.diff(rows["y_m"])).sum() / 1000.0
    curves = {ln.get_gid(): ln for ln in ax.lines if ln.get_gid() in ("ground", "flown", "ideal", "floor")}
    assert set(curves) == {"ground", "flown", "ideal", "floor"}
    x = curves["flown"].get_xdata()
    for ln in curves.values():
        assert np.array_equal(ln.get_xdata(), x), ln.get_gid()
    assert x[0] == 0.0 and abs(x[-1] - length_km) < 1e-4
    assert abs(ax.get_xlim()[1] - length_km) < 1e-4
    # the flown curve is the CSV's altitude, row by row (a short track: every row drawn)
    assert len(x) == len(rows["alt_m"]) and np.allclose(curves["flown"].get_ydata(), rows["alt_m"], atol=1e-3)
    # the ideal is the ground + height AGL where the leader surveys, and drawn nowhere else
    H = sortie.mission.flight.height_agl_m
    ground = curves["ground"].get_ydata()
    ideal = curves["ideal"].get_ydata()
    survey = rows["phase"] == "survey"
    assert np.isnan(ideal[~survey]).all()
    ok = np.isfinite(ideal)
    assert ok[survey].mean() > 0.9
    err = np.abs(ideal[ok] - (ground[ok] + H))
    assert np.median(err) < 3.0 and np.percentile(err, 95) < 15.0
    assert np.allclose(curves["floor"].get_ydata(), ground + sortie.mission.flight.min_agl_m)


def test_the_profile_of_a_sortie_mission_is_the_whole_flight_with_its_phases_and_sorties(sortie):
    fig = _profile_fig(sortie)
    ax = fig.axes[0]
    rows = sortie.rows["leader"]
    s_km = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(rows["x_m"]), np.diff(rows["y_m"])))]) / 1000.0
    assert (
        "whole flight" in ax.get_title()
        and f"{len(sortie.result.formation.sorties)} sorties" in ax.get_title()
    )
    labels = ax.get_legend_handles_labels()[1]
    for name in ("transit out", "return", "survey (unshaded)"):
        assert name in labels
    # a sortie line where the CSV's sortie column changes
    change = np.flatnonzero(rows["sortie"][1:] != rows["sortie"][:-1]) + 1
    lines = sorted(ln.get_xdata()[0] for ln in _lines(ax, "sortie "))
    assert len(change) == len(sortie.result.formation.sorties) - 1
    assert np.allclose(lines, s_km[change], atol=1e-4)


def test_the_map_the_page_and_the_posterior_share_one_probability_unit(sortie, mission_fig):
    """The page's probability heatmap (a grid this small is drawn cell for cell) holds the
    values of mission.png's colour scale, per km²; posterior.tif says it is per km²."""
    import rasterio

    from tests.test_viewer import _decode, _page_json

    d = _page_json((sortie.out / "mission.html").read_text(encoding="utf-8"))
    (heat,) = [t for t in d["map"]["data"] if (t.get("meta") or {}).get("layer") == "probability"]
    assert heat["colorbar"]["title"]["text"].replace("<br>", " ") == "probability per km²"
    (im,) = _by_gid(mission_fig.axes[0], "probability")
    z = _decode(heat["z"])
    assert math.isclose(float(np.nanmax(z)), im.norm.vmax, rel_tol=1e-6)  # float32 on the page
    with rasterio.open(sortie.out / "posterior.tif") as src:
        assert "km2" in (src.units[0] or "") + json.dumps(src.tags(1))


def _tick_texts(ax) -> list[str]:
    lo, hi = ax.get_xlim()
    return [t.get_text() for t, v in zip(ax.get_xticklabels(), ax.get_xticks()) if lo <= v <= hi]


def _hmm(seconds: float) -> str:
    m = int(round(seconds / 60.0))
    return f"{m // 60}:{m % 60:02d}"


@pytest.fixture(scope="module")
def speeds_fig(sortie):
    d = sortie.data
    fig = plots.speeds_figure(d["formation"], envelope=d["envelope"], bounds=d["bounds"], title=d["title"])
    fig.canvas.draw()
    return fig


@pytest.fixture(scope="module")
def distances_fig(sortie):
    d = sortie.data
    fig = plots.distances_figure(
        d["formation"], min_separation_m=d["min_separation_m"], bounds=d["bounds"], title=d["title"]
    )
    fig.canvas.draw()
    return fig


def test_every_time_axis_reads_h_mm(sortie, speeds_fig, distances_fig):
    pos = plots.pos_curve_figure([0.0, 1800.0, 5400.0], [0.0, 0.3, 0.6])
    pos.canvas.draw()
    for ax in speeds_fig.axes + distances_fig.axes + pos.axes:
        texts = _tick_texts(ax)
        assert len(texts) >= 3
        for text, v in zip(texts, [v for v in ax.get_xticks() if ax.get_xlim()[0] <= v <= ax.get_xlim()[1]]):
            assert re.fullmatch(r"\d+:\d\d", text) and text == _hmm(v), (text, v)
    for ax in (speeds_fig.axes[2], distances_fig.axes[0], pos.axes[0]):
        assert ax.get_xlabel() == "mission time (h:mm)"
    # the whole mission on the axis: its last CSV row
    end = sortie.rows["leader"]["t_s"][-1]
    assert abs(speeds_fig.axes[0].get_xlim()[1] - end) < 1.0


def test_sortie_boundaries_are_marked_where_the_csv_changes_sortie(sortie, speeds_fig, distances_fig):
    rows = sortie.rows["leader"]
    change = rows["t_s"][np.flatnonzero(rows["sortie"][1:] != rows["sortie"][:-1]) + 1]
    assert len(change) >= 2
    ends = [rows["t_s"][rows["sortie"] == k].max() for k in np.unique(rows["sortie"])]
    for ax in speeds_fig.axes + distances_fig.axes:
        at = np.array(sorted(ln.get_xdata()[0] for ln in _lines(ax, "sortie boundary")))
        for t in change:  # a line at each take-off of a new sortie (the CSV's change) ...
            assert np.abs(at - t).min() < 1.0, t
        for t in ends[:-1]:  # ... and at each touchdown before the battery swap (its wait ends)
            assert (at < t + 1.0).sum() >= 1
        assert len(at) == 2 * len(sortie.result.formation.sorties)


def test_speeds_are_a_median_line_in_a_min_max_band_per_time_bin(sortie, speeds_fig):
    rows = sortie.rows["leader"]
    for ax, col in zip(speeds_fig.axes[:3], ("rel_speed", "speed_mps", "vz_mps")):
        (band,) = [c for c in ax.collections if c.get_gid() == f"range {col} leader"]
        (med,) = _lines(ax, f"median {col} leader")
        v = np.vstack([p.vertices for p in band.get_paths()])
        y = rows[col]
        # the band reaches the series' extremes, the median stays inside it
        assert abs(v[:, 1].max() - y.max()) < 2e-3 and abs(v[:, 1].min() - y.min()) < 2e-3
        m = med.get_ydata()
        assert y.min() - 2e-3 <= m.min() and m.max() <= y.max() + 2e-3
        # each bin's median is the median of the CSV rows in it (bins of equal time)
        tc = med.get_xdata()
        w = tc[1] - tc[0]
        for k in range(0, len(tc), 37):
            inside = (rows["t_s"] >= tc[k] - w / 2) & (rows["t_s"] < tc[k] + w / 2)
            if inside.sum() >= 3:
                assert abs(m[k] - np.median(y[inside])) < 2e-3, (col, k)
        assert len(tc) < len(y)  # a summary, not every row


def test_distances_are_bands_whose_extremes_are_the_pairs_distances(sortie, distances_fig):
    rows = sortie.rows
    ax = distances_fig.axes[0]
    a, b = rows["leader"], rows["follower-1"]
    t = np.union1d(a["t_s"], b["t_s"])
    pa = np.column_stack([np.interp(t, a["t_s"], a[c]) for c in ("x_m", "y_m", "alt_m")])
    pb = np.column_stack([np.interp(t, b["t_s"], b[c]) for c in ("x_m", "y_m", "alt_m")])
    d = np.linalg.norm(pa - pb, axis=1)
    (band,) = [c for c in ax.collections if c.get_gid() == "range leader – follower-1"]
    v = np.vstack([p.vertices for p in band.get_paths()])
    assert abs(v[:, 1].max() - d.max()) < 0.5 and abs(v[:, 1].min() - d.min()) < 0.5
    (minimum,) = [ln for ln in ax.lines if ln.get_label().startswith("minimum")]
    assert minimum.get_ydata()[0] == sortie.mission.formation.min_separation_m


@pytest.fixture(scope="module")
def teams(tmp_path_factory):
    """The golden mission (no airspace) split between two teams, each from its own site."""
    from fm2plan.mission import load_mission
    from fm2plan.plan.teams import plan_teams

    folder = tmp_path_factory.mktemp("figs-teams")
    path = golden.make_mission(folder)
    m = yaml.safe_load(path.read_text())
    m.pop("coverage", None)
    m["coverage"] = {"lane_spacing_m": 80}
    west, east = _lonlat([(316_250.0, 4_903_500.0), (317_900.0, 4_902_950.0)])
    m["launch"] = {"at": west}
    m["teams"] = [{"name": "west", "launch": {"at": west}}, {"name": "east", "launch": {"at": east}}]
    m["output"]["formats"] = ["geojson"]
    path.write_text(yaml.safe_dump(m, sort_keys=False))
    mission = load_mission(path)
    tr = plan_teams(mission, workers=1)
    from fm2plan.io import team_outputs

    team_outputs.write(mission, tr, folder / "out", overwrite=True)
    return mission, tr, folder / "out"


def test_the_teams_map_fills_each_sector_and_marks_each_teams_site(teams):
    from fm2plan.io.team_outputs import teams_figure

    mission, tr, out = teams
    fig = teams_figure(mission, tr)
    ax = fig.axes[0]
    fc = json.loads((out / "mission.geojson").read_text())
    for team in mission.teams:
        rings = [
            _metric(f["geometry"]["coordinates"][0])
            for f in fc["features"]
            if f["properties"].get("kind") == "sector" and f["properties"]["team"] == team.name
        ]
        patches = _by_gid(ax, f"sector {team.name}")
        assert rings and len(patches) == len(rings)
        for patch in patches:
            v = patch.get_path().vertices * 1000.0
            # each drawn sector is one of the written ones, vertex for vertex (the GeoJSON's 7 decimals)
            assert any(
                len(r) == len(v)
                and np.abs(r - v).max() < 0.05
                or len(r) == len(v) + 1
                and np.abs(r[:-1] - v).max() < 0.05
                for r in rings
            ), team.name
        (mark,) = _lines(ax, f"launch {team.name}")
        at = _metric([team.launch.at])[0]
        assert np.allclose([mark.get_xdata()[0], mark.get_ydata()[0]], at / 1000.0, atol=1e-6)
    assert "EPSG:32619" in ax.get_xlabel()
    (im,) = _by_gid(ax, "probability")
    assert im.colorbar.ax.get_ylabel() == "probability per km²"
    (cs,) = _by_gid(ax, "contours")
    assert all(re.fullmatch(r"\d+ m", t.get_text()) for t in cs.labelTexts) and cs.labelTexts


def test_the_bins_are_each_bins_min_median_max_or_the_value_held_into_an_empty_one():
    """``style.binned`` (vectorised) against a loop over the bins, on random series with gaps."""
    from fm2plan.io.style import binned

    rng = np.random.default_rng(5)
    for trial in range(100):
        t = np.sort(rng.uniform(0.0, 1000.0, int(rng.integers(2, 300))))
        if trial % 3 == 0:  # a wait with no sample in it (a battery swap)
            t = np.concatenate([t[: len(t) // 2], t[len(t) // 2 :] + 5000.0])
        y = rng.normal(size=len(t))
        bins = int(rng.integers(1, 80))
        tc, lo, med, hi = binned(t, y, bins)
        edges = np.linspace(t[0], t[-1], bins + 1)
        assert np.allclose(tc, 0.5 * (edges[:-1] + edges[1:]))
        for k in range(bins):
            inside = (t >= edges[k]) & ((t < edges[k + 1]) | (k == bins - 1))
            if inside.any():
                v = y[inside]
                assert (lo[k], hi[k]) == (v.min(), v.max()) and math.isclose(med[k], np.median(v)), (trial, k)
            else:
                assert lo[k] == med[k] == hi[k] == y[t < edges[k]][-1], (trial, k)


def test_degrees_and_minutes():
    assert maps.degrees_minutes(-71.3, "EW") == "71°18′W"
    assert maps.degrees_minutes(88.0, "EW") == "88°E"
    assert maps.degrees_minutes(44.2625, "NS") == "44°15.75′N"
    assert maps.degrees_minutes(-35.5, "NS") == "35°30′S"


def test_a_crs_without_an_epsg_code_is_named_by_its_wkt():
    from rasterio.crs import CRS

    tm = "+proj=tmerc +lat_0=0 +lon_0=-71.37 +k=0.99985 +x_0=300000 +y_0=0 +datum=WGS84 +units=m"
    wkt = CRS.from_proj4(tm).to_wkt()
    named = re.sub(r'^PROJCS\["[^"]*"', 'PROJCS["Mount Washington grid"', wkt)
    assert maps.crs_label(named) == "Mount Washington grid, no EPSG code"
    assert maps.crs_label(wkt) == "planning CRS, no EPSG code"
    assert maps.crs_label(CRS.from_epsg(32619).to_wkt()) == "EPSG:32619 WGS 84 / UTM zone 19N"


def test_a_landing_site_apart_from_the_launch_has_its_own_marker(sortie):
    d = dict(sortie.data, sites={"launch": np.array(LAUNCH_M), "landing": np.array(MAST_M) - 300.0})
    ax = _mission_fig(_with(sortie, d)).axes[0]
    (launch,) = _lines(ax, "launch")
    (landing,) = _lines(ax, "landing")
    assert launch.get_label() == "launch" and landing.get_label() == "landing"
    assert np.allclose([landing.get_xdata()[0], landing.get_ydata()[0]], (np.array(MAST_M) - 300.0) / 1000.0)


def _with(p: Planned, data: dict) -> Planned:
    q = Planned.__new__(Planned)
    q.__dict__.update(p.__dict__, data=data)
    return q


def test_a_plan_in_sorties_does_not_draw_the_zigzags_unflown_links(sortie, mission_fig):
    """The zigzag's links between zones are flown only by a plan in one flight; in sorties the
    formation flies to and from its site instead (its tracks), so the map leaves them out."""
    from fm2plan.core.model import TRANSIT

    d = sortie.data
    assert (np.asarray(d["zigzag"].kind)[:-1] == TRANSIT).any()  # the zigzag has links
    assert int(np.max(d["formation"].tracks[0].sortie)) > 1  # the leader keeps its sorties
    ax = mission_fig.axes[0]
    assert _by_gid(ax, "zigzag") and not _by_gid(ax, "zigzag-link")
    assert "transit" not in [t.get_text() for t in mission_fig.legends[0].get_texts()]
    # the same zigzag without the sorties' tracks: its links drawn, dashed, on the zigzag's vertices
    fig = maps.mission_figure(d["terrain"], d["prob"], d["zones"], d["zigzag"], None, title=d["title"])
    (links,) = _by_gid(fig.axes[0], "zigzag-link")
    xy = np.asarray(d["zigzag"].xy) / 1000.0
    segs = np.stack([xy[:-1], xy[1:]], axis=1)[np.asarray(d["zigzag"].kind)[:-1] == TRANSIT]
    assert np.allclose(np.asarray(links.get_segments()), segs)
