"""The mission viewer (``mission.html``, ``fm2plan view``): what the page holds, built from the
output folder alone, and the page itself in headless Chromium from ``file://`` with the network
off (no console error, panels drawn with the tracks' colours, the slider moving the markers).

The browser tests need Debian's ``chromium`` and the ``playwright`` package (the ``dev`` extra);
without them they are skipped locally (``apt-get install chromium``) and fail on CI.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.errors import InputError
from fm2plan.io import outputs, viewer
from fm2plan.io.viewer.page import hms
from fm2plan.mission import FORMATS, load_mission
from tests import golden

runner = CliRunner()
ROOT = Path(__file__).resolve().parent.parent
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def _mission(folder: Path, formats: str) -> Path:
    p = golden.make_mission(folder)
    text = p.read_text()
    old = "formats: [geojson, csv, plan, waypoints, gpx, posterior, png]"
    assert old in text
    p.write_text(text.replace(old, f"formats: [{formats}]"))
    return p


def _run(mission: Path) -> Path:
    r = runner.invoke(app, ["run", str(mission), "-q"])
    assert r.exit_code == 0, r.output
    return mission.parent / "out"


@pytest.fixture(scope="module")
def run_out(tmp_path_factory) -> Path:
    """The golden mission run with the files the viewer reads and the page."""
    return _run(_mission(tmp_path_factory.mktemp("viewer"), "geojson, csv, html"))


def _decode(spec) -> np.ndarray:
    if not isinstance(spec, dict):
        return np.asarray(spec, dtype=float)
    dt = {"f4": "<f4", "f8": "<f8", "i4": "<i4", "u1": "u1", "i2": "<i2"}[spec["dtype"]]
    a = np.frombuffer(base64.b64decode(spec["bdata"]), dtype=dt)
    if "shape" in spec:
        a = a.reshape([int(s) for s in spec["shape"].split(",")])
    return a


def _page_json(html: str) -> dict:
    start = html.index('<script id="fm2plan-data" type="application/json">')
    start = html.index(">", start) + 1
    return json.loads(html[start : html.index("</script>", start)])


# ---------------------------------------------------------------------------------------------
# without a browser


def test_html_is_a_default_format_and_names_two_outputs(tmp_path):
    assert "html" in FORMATS
    m = load_mission(_mission(tmp_path, "html"))
    names = outputs.planned_files(m)
    assert names == ["mission.html", "viewer.npz", "report.json"]


def test_thin_track_keeps_the_shape_within_the_tolerance():
    rng = np.random.default_rng(3)
    s = np.linspace(0.0, 20_000.0, 40_000)
    xyz = np.column_stack([s, 800.0 * np.sin(s / 900.0), 50.0 * np.cos(s / 130.0)])
    xyz += rng.normal(0.0, 0.05, xyz.shape)
    idx = viewer.thin_track(xyz, max_points=2500, tolerance_m=1.0)
    assert idx[0] == 0 and idx[-1] == len(xyz) - 1 and np.all(np.diff(idx) > 0)
    assert len(idx) <= 2500
    # every dropped vertex lies near the chord between the kept vertices around it (an
    # independent check: distance to the segment, computed per vertex)
    worst = 0.0
    for a, b in zip(idx[:-1], idx[1:]):
        p, q = xyz[a], xyz[b]
        r = xyz[a + 1 : b]
        if not len(r):
            continue
        u = np.clip((r - p) @ (q - p) / max((q - p) @ (q - p), 1e-12), 0.0, 1.0)
        worst = max(worst, float(np.linalg.norm(r - (p + u[:, None] * (q - p)), axis=1).max()))
    assert worst < 8.0  # the tolerance doubled at most three times from 1 m
    assert np.diff(idx).max() <= 4 * len(xyz) // 2500  # hover finds vertices along lanes
    assert len(viewer.thin_track(xyz[:100])) == 100  # short tracks are kept whole


def test_surface_grid_keeps_the_probability_mass_and_the_node_heights(tmp_path):
    from fm2plan.core.model import Grid
    from fm2plan.core.terrain import Terrain

    g = Grid(crs="EPSG:32619", x0=316_000.0, y0=4_900_000.0, cell=15.0, nx=371, ny=263)
    X, Y = g.mesh()
    terrain = Terrain.from_array(500.0 + 0.01 * (X - g.x0) + 0.02 * (Y - g.y0), g)
    prob = np.random.default_rng(1).random(g.shape)
    prob /= prob.sum()
    s = viewer.surface_grid(terrain, prob, max_nodes=150)
    assert max(s.height_m.shape) <= 150 and s.height_m.shape == s.prob.shape
    assert s.prob.sum() == pytest.approx(1.0, rel=1e-5)
    k = 3  # ceil(371 / 150)
    np.testing.assert_allclose(s.x_m, g.xs[::k])
    np.testing.assert_allclose(s.height_m, terrain.height[::k, ::k], rtol=1e-6)
    np.testing.assert_allclose(s.height_at([s.x_m[5]], [s.y_m[7]]), [s.height_m[5, 7]], rtol=1e-6)
    # per km²: a node's mass over its cells' area, the cells counted by brute force
    dens = s.prob_per_km2()
    for i, j in [(0, 0), (5, 7), (len(s.x_m) - 1, len(s.y_m) - 1)]:
        near = (np.abs(X - s.x_m[i]) <= (k // 2) * g.cell + 1e-6) & (
            np.abs(Y - s.y_m[j]) <= (k // 2) * g.cell + 1e-6
        )
        assert dens[i, j] == pytest.approx(prob[near].sum() / (near.sum() * g.cell**2 / 1e6), rel=1e-5)
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    viewer.save_surface(a, s)
    time.sleep(1.1)  # a zip time stamp would differ
    viewer.save_surface(b, s)
    assert a.read_bytes() == b.read_bytes()
    r = viewer.load_surface(a)
    assert r.crs == "EPSG:32619"
    np.testing.assert_array_equal(r.prob, s.prob)
    np.testing.assert_array_equal(r.prob_per_km2(), dens)
    with np.load(a, allow_pickle=False) as z:  # plain numpy, no pickle
        assert set(z.files) == {"x_m", "y_m", "height_m", "prob", "area_km2", "crs"}


def test_run_writes_the_page_and_view_rebuilds_the_same_bytes(run_out, tmp_path):
    page = (run_out / "mission.html").read_text(encoding="utf-8")
    assert (run_out / "viewer.npz").is_file()
    r = runner.invoke(app, ["view", str(run_out), "-o", str(tmp_path / "again.html"), "-q"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "again.html").read_text(encoding="utf-8") == page
    # a folder copied elsewhere is viewed the same
    copy = tmp_path / "copied"
    shutil.copytree(run_out, copy)
    assert viewer.mission_html(viewer.read_run(copy)) == page
    # self-contained: plotly.js inline, nothing fetched
    assert "<script src" not in page and "<link" not in page
    assert "plotly.js v" in page[: page.index('id="fm2plan-data"')]
    assert len(page.encode()) < 10e6


def test_view_refuses_to_overwrite_and_writes_to_stdout(run_out):
    r = runner.invoke(app, ["view", str(run_out)])
    assert r.exit_code == 1
    assert "mission.html exists" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = runner.invoke(app, ["view", str(run_out), "-o", "-"])
    assert r.exit_code == 0
    assert r.stdout.startswith("<!DOCTYPE html>")


def test_the_page_holds_every_panel_with_consistent_colours(run_out):
    import plotly.graph_objects as go

    d = _page_json((run_out / "mission.html").read_text(encoding="utf-8"))
    uavs = [u["name"] for u in d["uavs"]]
    assert uavs == ["leader", "follower-1", "follower-2"]
    color = {u["name"]: u["color"] for u in d["uavs"]}
    assert len(set(color.values())) == 3
    for key in ("view3d", "map", "timeline"):
        fig = d[key]
        go.Figure(data=fig["data"], layout=fig["layout"])  # every attribute is plotly's
        for tr in fig["data"]:
            u = (tr.get("meta") or {}).get("uav")
            if u and tr["name"] in uavs:
                c = (tr.get("line") or {}).get("color") or tr["marker"]["color"]
                assert c == color[u], (key, tr["name"])
    kinds3 = {(t["type"], (t.get("meta") or {}).get("layer")) for t in d["view3d"]["data"]}
    assert ("surface", "surface") in kinds3
    assert {("scatter3d", "zones"), ("scatter3d", "axes"), ("scatter3d", "zigzag")} <= kinds3
    surf = next(t for t in d["view3d"]["data"] if t["type"] == "surface")
    assert max(_decode(surf["z"]).shape) <= viewer.MAX_SURFACE
    assert any(t["type"] == "heatmap" for t in d["map"]["data"])
    # hover on a track: UAV, time, altitude, height over the surface, speed
    tr3 = [t for t in d["view3d"]["data"] if (t.get("meta") or {}).get("uav") and not t["meta"].get("marker")]
    assert len(tr3) == 3
    for t in tr3:
        h = t["hovertemplate"]
        assert t["meta"]["uav"] in h and "altitude" in h and "over surface" in h
        assert "speed" in h
        assert len(t["customdata"]) == len(_decode(t["x"]))
        assert t["customdata"][0][0] == "0:00:00"
    panels = d["timeline"]["panels"]
    assert panels == [
        "altitude (m)",
        "over surface (m)",
        "distance (m)",
        "speed (m/s)",
        "vertical (m/s)",
        "POS (%)",
    ]
    # the limits drawn: minimum separation, speed, climb and descent, minimum AGL
    texts = " ".join(a["text"] for a in d["timeline"]["layout"]["annotations"])
    for s in ("min separation 30 m", "max 10 m/s", "climb 3 m/s", "descent 1.5 m/s", "min 25 m"):
        assert s in texts
    names = {t["name"] for t in d["timeline"]["data"]}
    assert {
        "leader – follower-1",
        "leader – follower-2",
        "follower-1 – follower-2",
        "closest pair",
        "POS",
    } <= names
    # the slider's table: evenly spaced times over the mission, one state per UAV
    t = _decode(d["anim"]["t"])
    assert len(t) == viewer.ANIM_STEPS and t[0] == 0.0
    rep = json.loads((run_out / "report.json").read_text())
    assert t[-1] == pytest.approx(rep["uavs"][0]["duration_s"], abs=1e-3)
    lead = np.loadtxt(run_out / "leader.csv", delimiter=",", skiprows=1)
    x = _decode(d["anim"]["uavs"][0]["x"]) * 1e3
    np.testing.assert_allclose(x, np.interp(t, lead[:, 0], lead[:, 1]), atol=0.05)


def _with_sorties(src: Path, dst: Path) -> Path:
    """A copy of a run whose CSVs gain ``sortie`` and ``phase`` and whose UAVs are in teams."""
    shutil.copytree(src, dst)
    for f in dst.glob("*.csv"):
        lines = f.read_text().splitlines()
        n = len(lines) - 1
        out = [lines[0] + ",sortie,phase"]
        for i, ln in enumerate(lines[1:]):
            sortie = 1 if i < n // 2 else 2
            phase = "takeoff" if i in (0, n // 2) else "landing" if i in (n // 2 - 1, n - 1) else "survey"
            out.append(f"{ln},{sortie},{phase}")
        f.write_text("\n".join(out) + "\n")
    gj = dst / "mission.geojson"
    fc = json.loads(gj.read_text())
    for feat in fc["features"]:
        p = feat["properties"]
        if p["kind"] == "trajectory":
            p["team"] = "A" if p["uav"] == "leader" else "B"
        if p["kind"] == "zone" and p["label"] == 1:
            fc["features"].append(
                {
                    "type": "Feature",
                    "geometry": feat["geometry"],
                    "properties": {"kind": "sector", "team": "A"},
                }
            )
    gj.write_text(json.dumps(fc))
    return dst


def test_sorties_phases_and_teams_are_read_when_present(run_out, tmp_path):
    run = viewer.read_run(_with_sorties(run_out, tmp_path / "sorties"))
    assert [t.team for t in run.tracks] == ["A", "B", "B"]
    assert set(run.tracks[0].phase) == {"takeoff", "survey", "landing"}
    d = viewer.page_data(run)
    assert d["sorties"] == [1, 2] and d["teams"] == ["A", "B"]
    tracks = [
        t for t in d["view3d"]["data"] if (t.get("meta") or {}).get("uav") and not t["meta"].get("marker")
    ]
    assert sorted((t["meta"]["uav"], t["meta"]["sortie"]) for t in tracks) == sorted(
        (u, s) for u in ("leader", "follower-1", "follower-2") for s in (1, 2)
    )
    assert all("%{customdata[5]}" in t["hovertemplate"] for t in tracks)  # the phase
    assert tracks[0]["customdata"][0][5] == "takeoff"
    assert any((t.get("meta") or {}).get("team") == "A" for t in d["map"]["data"])
    series = [t for t in d["timeline"]["data"] if (t.get("meta") or {}).get("sortie")]
    assert {t["meta"]["sortie"] for t in series} == {1, 2}
    a = d["anim"]["uavs"][0]
    assert a["phases"][0] == "takeoff" and set(a["phases"]) == {"takeoff", "survey", "landing"}
    assert set(_decode(a["sortie"]).tolist()) == {1, 2}


def test_html_alone_still_views_zones_and_keeps_only_its_files(tmp_path):
    out = _run(_mission(tmp_path, "html"))
    assert sorted(p.name for p in out.iterdir()) == ["mission.html", "report.json", "viewer.npz"]
    d = _page_json((out / "mission.html").read_text(encoding="utf-8"))
    assert any((t.get("meta") or {}).get("layer") == "zones" for t in d["map"]["data"])
    # without the CSVs the folder cannot be viewed again: one line, exit 1
    r = runner.invoke(app, ["view", str(out), "-o", str(tmp_path / "x.html")])
    assert r.exit_code == 1
    assert r.stderr.strip() == (f"error: leader.csv not found (the viewer needs the csv format) ({out})")


def test_view_of_a_bad_folder_is_one_line_exit_1_and_usage_errors_exit_2(tmp_path, run_out):
    r = runner.invoke(app, ["view", str(tmp_path / "nope")])
    assert r.exit_code == 1
    assert r.stderr.strip() == f"error: output folder not found ({tmp_path / 'nope'})"
    (tmp_path / "empty").mkdir()
    r = runner.invoke(app, ["view", str(tmp_path / "empty")])
    assert r.exit_code == 1 and "no report.json" in r.stderr
    assert not (tmp_path / "empty" / "mission.html").exists()
    bad = tmp_path / "bad"
    shutil.copytree(run_out, bad)
    (bad / "follower-1.csv").write_text("t_s,x_m\n0,1\n")
    with pytest.raises(InputError, match="follower-1.csv has no column y_m"):
        viewer.read_run(bad)
    assert runner.invoke(app, ["view"]).exit_code == 2
    assert runner.invoke(app, ["view", str(run_out), "--no-such-option"]).exit_code == 2


def test_a_folder_without_surface_or_geojson_gives_a_page_of_tracks(run_out, tmp_path):
    bare = tmp_path / "bare"
    shutil.copytree(run_out, bare)
    (bare / "viewer.npz").unlink()
    (bare / "mission.geojson").unlink()
    (bare / "mission.html").unlink()
    r = runner.invoke(app, ["view", str(bare), "-q"])
    assert r.exit_code == 0, r.output
    d = _page_json((bare / "mission.html").read_text(encoding="utf-8"))
    assert not any(t["type"] in ("surface", "heatmap") for t in d["view3d"]["data"] + d["map"]["data"])
    assert sum(1 for t in d["map"]["data"] if (t.get("meta") or {}).get("uav")) == 6


def test_a_leader_alone_and_a_report_without_curves(run_out, tmp_path):
    solo = tmp_path / "solo"
    shutil.copytree(run_out, solo)
    rep = json.loads((solo / "report.json").read_text())
    rep["uavs"] = rep["uavs"][:1]
    for key in ("pos_curve", "envelope", "limits", "checks"):
        rep.pop(key)
    (solo / "report.json").write_text(json.dumps(rep))
    d = viewer.page_data(viewer.read_run(solo))
    json.dumps(d, allow_nan=False)
    assert [u["name"] for u in d["uavs"]] == ["leader"] and len(d["anim"]["uavs"]) == 1
    assert d["timeline"]["panels"][-1] == "vertical (m/s)"  # no POS curve
    assert not any(" – " in t["name"] for t in d["timeline"]["data"])
    assert d["timeline"]["layout"]["annotations"] == []  # no limits known


# ---------------------------------------------------------------------------------------------
# in a real browser


def _chromium() -> str:
    path = os.environ.get("FM2PLAN_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
    why = None
    if path is None:
        why = "headless Chromium not found: apt-get install chromium (or set FM2PLAN_CHROMIUM)"
    else:
        try:
            import playwright.sync_api  # noqa: F401
        except ImportError:
            why = "playwright not installed: pip install -e '.[dev]'"
    if why:
        if os.environ.get("CI"):
            pytest.fail(why)
        pytest.skip(why)
    return path


@pytest.fixture(scope="module")
def browser():
    path = _chromium()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=path, args=CHROMIUM_ARGS)
        yield b
        b.close()


class _Page:
    """A page opened from ``file://`` with every other request refused, its console recorded."""

    def __init__(self, browser, html: Path, width=1400, height=950):
        self.ctx = browser.new_context(viewport={"width": width, "height": height}, offline=True)
        self.page = self.ctx.new_page()
        self.errors: list[str] = []
        self.requests: list[str] = []
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))

        def route(r):
            if r.request.url.startswith("file:"):
                r.continue_()
            else:
                self.requests.append(r.request.url)
                r.abort()

        self.page.route("**/*", route)
        self.page.goto(html.resolve().as_uri())
        self.page.wait_for_selector("body[data-ready='1']", timeout=60_000)
        self.ready_ms = self.page.evaluate("performance.getEntriesByName('fm2plan:ready')[0].startTime")

    def close(self):
        self.ctx.close()

    def js(self, expr, arg=None):
        return self.page.evaluate(expr, arg)

    def shot(self, selector: str) -> np.ndarray:
        import io

        from PIL import Image

        png = self.page.locator(selector).screenshot()
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def _count(img: np.ndarray, hexcolor: str, tol: int = 10) -> int:
    rgb = np.array([int(hexcolor[i : i + 2], 16) for i in (1, 3, 5)])
    return int((np.abs(img - rgb).max(axis=2) <= tol).sum())


# every trace of a UAV hidden in every panel
HIDDEN = """() => Object.values(fm2plan.graphs).every(g => g.data.filter(t => t.meta && t.meta.uav)
                                                             .every(t => t.visible === false))"""
MARKERS = """() => {
  const g = fm2plan.graphs, d = fm2plan.data;
  return {v3: d.view3d.markers.map(i => [g.view3d.data[i].x[0], g.view3d.data[i].y[0],
                                          g.view3d.data[i].z[0]]),
          map: d.map.markers.map(i => [g.map.data[i].x[0], g.map.data[i].y[0]]),
          k: fm2plan.state.k, clock: document.getElementById('clock').textContent};
}"""


def test_the_page_in_headless_chromium_offline(browser, run_out):
    page = _Page(browser, run_out / "mission.html")
    try:
        assert page.errors == [] and page.requests == []
        d = _page_json((run_out / "mission.html").read_text(encoding="utf-8"))
        colors = [u["color"] for u in d["uavs"]]
        # the 3D view and the map are drawn, with every track's colour in them
        counts = {}
        for sel in ("#view3d", "#map"):
            img = page.shot(sel)
            assert img.std() > 20, f"{sel} is blank"
            counts[sel] = [_count(img, c) for c in colors]
            assert min(counts[sel]) > 150, (sel, counts[sel])
        # moving the slider moves the markers, in both panels, to the table's positions
        before = page.js(MARKERS)
        assert before["k"] == 0 and before["clock"].startswith("0:00:00")
        k = 600
        page.page.locator("#slider").fill(str(k))
        page.page.wait_for_function("fm2plan.state.k === %d && fm2plan.state.pending === null" % k)
        page.page.wait_for_timeout(100)
        after = page.js(MARKERS)
        for i, u in enumerate(d["anim"]["uavs"]):
            want = [float(_decode(u[c])[k]) for c in ("x", "y", "z")]
            np.testing.assert_allclose(after["v3"][i], want, rtol=1e-6)
            np.testing.assert_allclose(after["map"][i], want[:2], rtol=1e-6)
            assert np.hypot(*np.subtract(after["map"][i], before["map"][i])) > 0.05  # > 50 m
        t = _decode(d["anim"]["t"])[k]
        assert after["clock"].startswith(hms(t))
        readout = page.js(
            "[...document.querySelectorAll('#readout tr[data-uav] td')].map(td => td.textContent)"
        )
        assert readout[2] == f"{float(_decode(d['anim']['uavs'][0]['agl'])[k]):.0f}"
        # play moves the time on, pause stops it (the key: a click waits for a quiet frame,
        # and software WebGL is slow to redraw a playing 3D view)
        page.page.locator("#play").click()
        page.page.wait_for_function("fm2plan.state.k > %d" % k, timeout=10_000)
        page.page.keyboard.press("Space")
        page.page.wait_for_function("fm2plan.state.playing === false", timeout=10_000)
        # the legend hides the UAVs in every panel: their colours go (markers and tracks)
        for u in d["uavs"]:
            page.page.locator(f"#legend label[data-uav='{u['name']}'] input").uncheck()
        page.page.wait_for_function(HIDDEN)
        for sel in ("#view3d", "#map"):
            off = [_count(page.shot(sel), c) for c in colors]
            assert all(o < 0.2 * c for o, c in zip(off, counts[sel])), (sel, off, counts[sel])
        assert page.errors == [] and page.requests == []
        print(f"page ready in {page.ready_ms:.0f} ms")
        assert page.ready_ms < 20_000
    finally:
        page.close()


def test_sortie_and_team_legend_in_chromium(browser, run_out, tmp_path):
    folder = _with_sorties(run_out, tmp_path / "sorties")
    r = runner.invoke(app, ["view", str(folder), "--overwrite", "-q"])
    assert r.exit_code == 0, r.output
    page = _Page(browser, folder / "mission.html")
    try:
        assert page.errors == [] and page.requests == []
        vis = """(s) => fm2plan.graphs.view3d.data.filter(t => t.meta && t.meta.sortie === s
                      && !t.meta.marker).map(t => t.visible !== false)"""
        page.page.locator("#legend label[data-sortie='2'] input").uncheck()
        page.page.wait_for_function("(s) => !(%s)(s).some(Boolean)" % vis, arg=2)
        assert all(page.js(vis, 1))
        page.page.locator("#legend button[data-sorties='all']").click()
        page.page.wait_for_function("(s) => (%s)(s).every(Boolean)" % vis, arg=2)
        team = """(name) => fm2plan.graphs.map.data.filter(t => t.meta && (t.meta.uav === name
                      || t.meta.team === 'A') && !t.meta.marker).map(t => t.visible !== false)"""
        page.page.locator("#legend label[data-team='A'] input").uncheck()
        page.page.wait_for_function("(n) => !(%s)(n).some(Boolean)" % team, arg="leader")
        assert not any(page.js(team, "leader"))  # the team's UAV and its sector
        assert page.js("document.querySelector(\"label[data-uav='leader'] input\").checked") is False
        assert page.errors == []
    finally:
        page.close()


@pytest.mark.slow
def test_the_demo_page_is_at_most_10_mb_and_opens(browser, tmp_path):
    from dataclasses import replace

    from fm2plan.plan import team as pipeline

    m = load_mission(ROOT / "configs" / "mount_washington.yaml")
    m = replace(m, output=replace(m.output, formats=("html",)))  # the page only
    outputs.write_outputs(m, pipeline.run(m), tmp_path, overwrite=False)
    html = tmp_path / "mission.html"
    size = html.stat().st_size
    page = _Page(browser, html, width=1500, height=1000)
    try:
        assert page.errors == [] and page.requests == []
        print(f"demo page {size / 1e6:.2f} MB, ready in {page.ready_ms:.0f} ms")
    finally:
        page.close()
    assert size <= 10e6
