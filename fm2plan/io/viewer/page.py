"""The page builder of the viewer: the figures, tables and script of ``mission.html`` made from
a :class:`~fm2plan.io.viewer.folder.RunFolder` (:mod:`fm2plan.io.viewer` notes).

The page's template, style and script are package files (``static/viewer.html``, ``viewer.css``,
``viewer.js``) read with :mod:`importlib.resources`; the data goes in a JSON script element.

Size: one builder of one page: the 3D view, the map, the timeline panels and the slider's table
share the run's tracks, thinning and time axis (``_Page``); split by figure they would pass
that state around instead.
"""

from __future__ import annotations

import base64
import json
import math
from importlib import resources
from typing import Any

import numpy as np

from fm2plan.errors import OutputError
from fm2plan.io.style import COLORS, minmax
from fm2plan.io.thinning import TRACK_POINTS, thin_with_deviation
from fm2plan.io.viewer.folder import RunFolder, TrackTable

__all__ = ["ANIM_STEPS", "FLEET_BINS", "FLEET_POINTS", "SERIES_BINS", "hms", "mission_html", "page_data"]

# One UAV's track is drawn from at most fm2plan.io.thinning.TRACK_POINTS vertices and each of its
# time series from SERIES_BINS bins (each drawn as its minimum and maximum); with more UAVs from
# fewer: FLEET_POINTS vertices over all UAVs (at least 800 each) and FLEET_BINS bins over all UAVs
# or pairs (at least 300 each).
SERIES_BINS = 1500
FLEET_POINTS = 9000
FLEET_BINS = 4500
ANIM_STEPS = 1000  # positions of the time slider
_PHASES = ("takeoff", "transit", "survey", "return", "landing", "ground")
_EARTH = [[0.0, "#e6e1cf"], [0.35, "#c9b98f"], [0.7, "#9c8a68"], [1.0, "#f4f1ea"]]
_PROB = [[0.0, "rgba(255,255,255,0)"], [0.15, "#e2e2e2"], [1.0, "#3a3a3a"]]


def _typed(a, dtype="f4") -> dict:
    """A plotly.js typed-array spec (``{dtype, bdata[, shape]}``, little-endian, base64)."""
    codes = {"f4": "<f4", "f8": "<f8", "i4": "<i4", "u1": "u1", "i2": "<i2"}
    v = np.ascontiguousarray(np.asarray(a), dtype=codes[dtype])
    spec = {"dtype": dtype, "bdata": base64.b64encode(v.tobytes()).decode("ascii")}
    if v.ndim > 1:
        spec["shape"] = ", ".join(str(s) for s in v.shape)
    return spec


def hms(seconds: float) -> str:
    """``h:mm:ss`` of a duration rounded to the second (negative: ``0:00:00``), as the page's
    clock and readout show it."""
    s = int(round(max(0.0, float(seconds))))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def _r(v, nd=1):
    """A rounded JSON number (None for NaN)."""
    v = float(v)
    return round(v, nd) if math.isfinite(v) else None


def _num(d: dict, *keys, default=None):
    """``d[k1][k2]...`` as a float, or ``default`` when missing or not a number."""
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return default
        d = d[k]
    if isinstance(d, bool) or not isinstance(d, (int, float)) or not math.isfinite(d):
        return default
    return float(d)


def _segments(tr: TrackTable) -> list[tuple[int | None, np.ndarray]]:
    """(sortie, row indices) of each sortie in time order; (None, all rows) without sorties."""
    s = tr.sortie
    if s is None or not len(s):
        return [(None, np.arange(len(tr)))]
    return [(int(k), np.flatnonzero(s == k)) for k in sorted(set(s.tolist()))]


def _densify(xy: np.ndarray, step: float) -> np.ndarray:
    """Insert points so that no segment is longer than ``step``."""
    if len(xy) < 2 or step <= 0:
        return xy
    out = [xy[:1]]
    for a, b in zip(xy[:-1], xy[1:]):
        k = max(1, int(math.ceil(float(np.hypot(*(b - a))) / step)))
        out.append(a + (b - a) * (np.arange(1, k + 1)[:, None] / k))
    return np.concatenate(out)


class _Page:
    """Builds the three figures and the slider's table from a :class:`RunFolder`."""

    def __init__(self, run: RunFolder):
        self.run = run
        rep = run.report
        self.tracks = [t for t in run.tracks if len(t)]
        n = max(1, len(self.tracks))
        pairs = max(1, n * (n - 1) // 2)
        self.track_points = int(np.clip(FLEET_POINTS // n, 800, TRACK_POINTS))
        self.bins = int(np.clip(FLEET_BINS // n, 300, SERIES_BINS))
        self.pair_bins = int(np.clip(FLEET_BINS // pairs, 300, SERIES_BINS))
        self.colors = {t.uav: COLORS[k % len(COLORS)] for k, t in enumerate(run.tracks)}
        ts = [t.col("t_s") for t in self.tracks]
        self.t0 = float(min((a[0] for a in ts), default=0.0))
        self.t1 = float(max((a[-1] for a in ts), default=1.0))
        if self.t1 <= self.t0:
            self.t1 = self.t0 + 1.0
        # a date axis reads h:mm:ss up to a day (its origin one day after the epoch: plotly.js
        # reads a number of 1 to 4 digits on a date axis as a year); longer missions in hours
        self.date_axis = self.t1 < 86_400.0
        self.tscale = 1000.0 if self.date_axis else 1.0 / 3600.0
        self.toffset = 86_400_000.0 if self.date_axis else 0.0
        self.env = rep.get("envelope") if isinstance(rep.get("envelope"), dict) else {}
        self.limits = rep.get("limits") if isinstance(rep.get("limits"), dict) else {}
        self.sorties = sorted(
            {int(s) for t in self.tracks if t.sortie is not None for s in t.sortie.tolist()}
        )
        self.teams = list(dict.fromkeys(t.team for t in run.tracks if t.team is not None))
        self.layers: dict[str, str] = {}
        self.deviation = 0.0  # of the drawn tracks from the CSV rows, metres
        s = run.surface
        z = [np.nanmin(t.col("alt_m")) for t in self.tracks] + [
            np.nanmax(t.col("alt_m")) for t in self.tracks
        ]
        if s is not None:
            z += [float(np.nanmin(s.height_m)), float(np.nanmax(s.height_m))]
            if s.seabed_m is not None:
                z.append(float(np.nanmin(s.seabed_m)))
        ground = [np.nanmin(t.col("alt_m") - t.col("agl_m")) for t in self.tracks]
        ground = [g for g in ground if np.isfinite(g)]
        self.floor = float(min(ground)) if ground else float(min(z, default=0.0))
        z = [v for v in z if np.isfinite(v)] or [0.0, 1.0]
        self.zlo, self.zhi = float(min(z + [self.floor])), float(max(z))
        self.lift = max(3.0, 0.01 * (self.zhi - self.zlo))

    def tx(self, t) -> np.ndarray:
        return np.asarray(t, dtype=np.float64) * self.tscale + self.toffset

    # --- 3D view and map -----------------------------------------------------------------

    def _drape(self, xy: np.ndarray) -> np.ndarray:
        s = self.run.surface
        if s is None:
            return np.full(len(xy), self.floor + self.lift)
        return s.height_at(xy[:, 0], xy[:, 1]) + self.lift

    def _lines(self, parts: list[np.ndarray], *, drape_step: float | None = None):
        """Parts joined into one (x km, y km, z m) polyline with NaN gaps."""
        xs, ys, zs = [], [], []
        for p in parts:
            q = _densify(p, drape_step) if drape_step else p
            xs += [q[:, 0] / 1e3, [np.nan]]
            ys += [q[:, 1] / 1e3, [np.nan]]
            zs += [self._drape(q), [np.nan]]
        if not xs:
            return None
        return (np.concatenate(xs[:-1]), np.concatenate(ys[:-1]), np.concatenate(zs[:-1]))

    def features(self):
        """Zones, medial axes, zigzag, sectors, no-fly zones and obstacles, in both panels."""
        s = self.run.surface
        step = 2.0 * float(s.x_m[1] - s.x_m[0]) if s is not None and len(s.x_m) > 1 else None
        # kind: (layer, legend label, line style, 2D fill)
        style = {
            "zone": ("zones", "zones", {"color": "#111111", "width": 2.5}, None),
            "medial_axis": ("axes", "medial axes", {"color": "#555555", "width": 1.5, "dash": "dash"}, None),
            "zigzag": ("zigzag", "zigzag", {"color": "#e0a100", "width": 1.5}, None),
            "sector": (
                "sectors",
                "sectors",
                {"color": "#6b6b6b", "width": 1.5, "dash": "dot"},
                "rgba(107,107,107,0.06)",
            ),
            "no_fly": ("no_fly", "no-fly zones", {"color": "#b00020", "width": 2.5}, "rgba(176,0,32,0.15)"),
        }
        d3, d2 = [], []
        for f in self.run.features:
            if f["kind"] not in style:
                continue
            layer, label, line, fill = style[f["kind"]]
            parts = [p for p in f["parts"] if len(p) >= 2]
            if not parts:
                continue
            self.layers[layer] = label
            props = f["properties"]
            meta = {"layer": layer}
            name = f["kind"].replace("_", " ")
            if f["kind"] == "zone":
                poa = _num(props, "poa")
                name = f"zone {props.get('label', '')}" + (
                    f": POA {100 * poa:.1f} %" if poa is not None else ""
                )
            if props.get("team") is not None and f["kind"] == "sector":
                meta["team"] = str(props["team"])
                name = f"sector of team {props['team']}"
            x, y, z = self._lines(parts, drape_step=step)
            d3.append(
                {
                    "type": "scatter3d",
                    "mode": "lines",
                    "name": name,
                    "x": _typed(x),
                    "y": _typed(y),
                    "z": _typed(z),
                    "line": {"color": line["color"], "width": line["width"] + 1.5},
                    "hoverinfo": "name",
                    "meta": meta,
                }
            )
            x, y, _ = self._lines(parts)
            tr2 = {
                "type": "scatter",
                "mode": "lines",
                "name": name,
                "x": _typed(x),
                "y": _typed(y),
                "line": dict(line),
                "hovertemplate": f"{_escape(name)}<extra></extra>",
                "meta": meta,
            }
            if fill:
                tr2.update(fill="toself", fillcolor=fill)
            d2.append(tr2)
        obs = [f for f in self.run.features if f["kind"] == "obstacle"]
        if obs:
            self.layers["obstacles"] = "obstacles"
            xs, ys, zs, px, py, ptext = [], [], [], [], [], []
            for f in obs:
                h = _num(f["properties"], "height_m", default=0.0)
                label = f"{f['properties'].get('name') or 'obstacle'} ({h:g} m)"
                for p in f["parts"]:
                    g = self._drape(p) - self.lift
                    if len(p) == 1:  # a mast: a vertical line to its top
                        xs += [p[0, 0] / 1e3] * 2 + [np.nan]
                        ys += [p[0, 1] / 1e3] * 2 + [np.nan]
                        zs += [g[0], g[0] + h, np.nan]
                        px.append(p[0, 0] / 1e3)
                        py.append(p[0, 1] / 1e3)
                        ptext.append(label)
                    else:  # a power line at its height
                        q = _densify(p, step) if step else p
                        gq = self._drape(q) - self.lift
                        xs += list(q[:, 0] / 1e3) + [np.nan]
                        ys += list(q[:, 1] / 1e3) + [np.nan]
                        zs += list(gq + h) + [np.nan]
                        d2.append(
                            {
                                "type": "scatter",
                                "mode": "lines",
                                "name": label,
                                "x": _typed(p[:, 0] / 1e3),
                                "y": _typed(p[:, 1] / 1e3),
                                "line": {"color": "#000000", "width": 2, "dash": "dot"},
                                "hoverinfo": "name",
                                "meta": {"layer": "obstacles"},
                            }
                        )
            d3.append(
                {
                    "type": "scatter3d",
                    "mode": "lines",
                    "name": "obstacles",
                    "x": _typed(xs),
                    "y": _typed(ys),
                    "z": _typed(zs),
                    "line": {"color": "#000000", "width": 5},
                    "hoverinfo": "skip",
                    "meta": {"layer": "obstacles"},
                }
            )
            if px:
                d2.append(
                    {
                        "type": "scatter",
                        "mode": "markers",
                        "name": "obstacles",
                        "x": px,
                        "y": py,
                        "text": ptext,
                        "marker": {
                            "symbol": "x-thin",
                            "size": 11,
                            "color": "#000000",
                            "line": {"width": 2, "color": "#000000"},
                        },
                        "hovertemplate": "%{text}<extra></extra>",
                        "meta": {"layer": "obstacles"},
                    }
                )
        return d3, d2

    def _hover_rows(self, tr: TrackTable, idx: np.ndarray) -> list:
        t, alt, agl = tr.col("t_s")[idx], tr.col("alt_m")[idx], tr.col("agl_m")[idx]
        v, vz = tr.col("speed_mps")[idx], tr.col("vz_mps")[idx]
        ph = tr.phase[idx] if tr.phase is not None else None
        rows = []
        for k in range(len(idx)):
            row = [hms(t[k]), _r(alt[k], 0), _r(agl[k], 0), _r(v[k], 1), _r(vz[k], 1)]
            if ph is not None:
                row.append(str(ph[k]))
            rows.append(row)
        return rows

    def tracks_traces(self):
        d3, d2 = [], []
        for tr in self.tracks:
            col = self.colors[tr.uav]
            xyz = np.column_stack([tr.col("x_m"), tr.col("y_m"), tr.col("alt_m")])
            segs = _segments(tr)
            for sortie, rows in segs:
                budget = max(50, int(self.track_points * len(rows) / len(tr)))
                kept, dev = thin_with_deviation(xyz[rows], budget, 1.0)
                idx = rows[kept]
                self.deviation = max(self.deviation, dev)
                name = tr.uav if sortie is None else f"{tr.uav} · sortie {sortie}"
                meta = self._meta(tr.uav, sortie)
                hover = (
                    f"<b>{name}</b> %{{customdata[0]}}"
                    + ("<br>%{customdata[5]}" if tr.phase is not None else "")
                    + "<br>altitude %{customdata[1]} m · over surface %{customdata[2]} m"
                    "<br>speed %{customdata[3]} m/s · vertical %{customdata[4]} m/s"
                    "<extra></extra>"
                )
                cd = self._hover_rows(tr, idx)
                d3.append(
                    {
                        "type": "scatter3d",
                        "mode": "lines",
                        "name": name,
                        "x": _typed(xyz[idx, 0] / 1e3),
                        "y": _typed(xyz[idx, 1] / 1e3),
                        "z": _typed(xyz[idx, 2]),
                        "line": {"color": col, "width": 4},
                        "customdata": cd,
                        "hovertemplate": hover,
                        "meta": meta,
                    }
                )
                d2.append(
                    {
                        "type": "scatter",
                        "mode": "lines",
                        "name": name,
                        "x": _typed(xyz[idx, 0] / 1e3),
                        "y": _typed(xyz[idx, 1] / 1e3),
                        "line": {"color": col, "width": 1.6},
                        "customdata": cd,
                        "hovertemplate": hover,
                        "meta": meta,
                    }
                )
        return d3, d2

    def markers(self):
        """One marker per UAV in each panel, moved by the slider (the page's script sets them
        at the first step); in 3D with a line down to the surface below."""
        d3, d2 = [], []
        for tr in self.tracks:
            x, y, z = tr.col("x_m")[0] / 1e3, tr.col("y_m")[0] / 1e3, tr.col("alt_m")[0]
            meta = {"uav": tr.uav, "marker": True}
            hover = f"<b>{tr.uav}</b> %{{text}}<extra></extra>"
            d3.append(
                {
                    "type": "scatter3d",
                    "mode": "lines+markers",
                    "name": tr.uav,
                    "x": [x, x],
                    "y": [y, y],
                    "z": [z, z],
                    "text": ["", ""],
                    "marker": {
                        "size": [9, 0],
                        "color": self.colors[tr.uav],
                        "line": {"color": "#000000", "width": 2},
                    },
                    "line": {"color": self.colors[tr.uav], "width": 3},
                    "hovertemplate": hover,
                    "meta": meta,
                }
            )
            d2.append(
                {
                    "type": "scatter",
                    "mode": "markers",
                    "name": tr.uav,
                    "x": [x],
                    "y": [y],
                    "text": [""],
                    "marker": {
                        "size": 12,
                        "color": self.colors[tr.uav],
                        "line": {"color": "#000000", "width": 1.5},
                    },
                    "hovertemplate": hover,
                    "meta": meta,
                }
            )
        return d3, d2

    def view3d(self) -> dict:
        s = self.run.surface
        data = []
        if s is not None:
            self.layers["surface"] = "surface"
            data.append(
                {
                    "type": "surface",
                    "name": "surface",
                    "x": _typed(s.x_m / 1e3),
                    "y": _typed(s.y_m / 1e3),
                    "z": _typed(s.height_m.T),
                    "colorscale": _EARTH,
                    "showscale": False,
                    "lighting": {"ambient": 0.75, "diffuse": 0.6, "specular": 0.05},
                    "hovertemplate": "surface %{z:.0f} m<extra></extra>",
                    "meta": {"layer": "surface"},
                }
            )
            if s.seabed_m is not None:  # a ship and submarines: the sea surface seen through
                data[-1] |= {"opacity": 0.35, "name": "sea surface and land"}
                self.layers["seabed"] = "seabed"
                data.insert(
                    0,
                    {
                        "type": "surface",
                        "name": "seabed",
                        "x": _typed(s.x_m / 1e3),
                        "y": _typed(s.y_m / 1e3),
                        "z": _typed(s.seabed_m.T),
                        "colorscale": "Blues",
                        "reversescale": True,
                        "showscale": False,
                        "hovertemplate": "seabed %{z:.0f} m<extra></extra>",
                        "meta": {"layer": "seabed"},
                    },
                )
        f3, _ = self._features
        t3, _ = self._tracks
        m3, _ = self._markers
        data += f3 + t3 + m3
        xr, yr = self._extent()
        lx, ly = (xr[1] - xr[0]) * 1e3, (yr[1] - yr[0]) * 1e3
        lz = max(1.0, self.zhi - self.zlo)
        exag = float(np.clip(0.3 * max(lx, ly) / lz, 1.0, 20.0))
        exag = round(exag, 1) if exag < 10 else round(exag)
        big = max(lx, ly)
        ztitle = "altitude (m)" + (f", vertical ×{exag:g}" if exag != 1 else "")
        layout = {
            "margin": {"l": 0, "r": 0, "t": 0, "b": 0},
            "showlegend": False,
            "uirevision": "keep",
            "paper_bgcolor": "#ffffff",
            "scene": {
                "xaxis": {"title": {"text": "x (km)"}, "range": list(xr)},
                "yaxis": {"title": {"text": "y (km)"}, "range": list(yr)},
                "zaxis": {"title": {"text": ztitle}},
                "aspectmode": "manual",
                "aspectratio": {"x": lx / big, "y": ly / big, "z": exag * lz / big},
                "camera": {"eye": {"x": 0.35, "y": -1.45, "z": 1.25}},
            },
        }
        return {"data": data, "layout": layout, "markers": list(range(len(data) - len(m3), len(data)))}

    def _extent(self):
        s = self.run.surface
        if s is not None:
            h = 0.5 * float(s.x_m[1] - s.x_m[0]) if len(s.x_m) > 1 else 0.0
            return ((float(s.x_m[0]) - h) / 1e3, (float(s.x_m[-1]) + h) / 1e3), (
                (float(s.y_m[0]) - h) / 1e3,
                (float(s.y_m[-1]) + h) / 1e3,
            )
        x = np.concatenate([t.col("x_m") for t in self.tracks] or [np.zeros(1)])
        y = np.concatenate([t.col("y_m") for t in self.tracks] or [np.zeros(1)])
        pad = max(100.0, 0.05 * max(np.ptp(x), np.ptp(y)))
        return ((x.min() - pad) / 1e3, (x.max() + pad) / 1e3), ((y.min() - pad) / 1e3, (y.max() + pad) / 1e3)

    def map(self) -> dict:
        s = self.run.surface
        data = []
        if s is not None and s.prob is not None:
            self.layers["probability"] = "probability"
            # per km², as mission.png and posterior.tif (Surface.prob_per_km2)
            data.append(
                {
                    "type": "heatmap",
                    "name": "probability",
                    "x": _typed(s.x_m / 1e3),
                    "y": _typed(s.y_m / 1e3),
                    "z": _typed(s.prob_per_km2().T),
                    "colorscale": _PROB,
                    "zsmooth": False,
                    "colorbar": {
                        "title": {"text": "probability<br>per km²"},
                        "thickness": 10,
                        "len": 0.6,
                        "x": 1.0,
                        "xpad": 4,
                    },
                    "hovertemplate": "probability %{z:.3g} per km²<extra></extra>",
                    "meta": {"layer": "probability"},
                }
            )
        if s is not None and s.pod is not None:
            self.layers["pod"] = "POD"
            data.append(
                {
                    "type": "heatmap",
                    "name": "POD",
                    "x": _typed(s.x_m / 1e3),
                    "y": _typed(s.y_m / 1e3),
                    "z": _typed(s.pod.T),
                    "zmin": 0.0,
                    "zmax": 1.0,
                    "colorscale": "Greens",
                    "zsmooth": False,
                    "opacity": 0.6,
                    "visible": False,  # the layer starts off (it hides the probability)
                    "showscale": False,
                    "hovertemplate": "POD %{z:.2f}<extra></extra>",
                    "meta": {"layer": "pod"},
                }
            )
        if s is not None and float(np.nanmax(s.height_m) - np.nanmin(s.height_m)) > 0:
            self.layers["surface"] = "surface"
            data.append(
                {
                    "type": "contour",
                    "name": "surface",
                    "x": _typed(s.x_m / 1e3),
                    "y": _typed(s.y_m / 1e3),
                    "z": _typed(s.height_m.T),
                    "contours": {"coloring": "none", "showlabels": False},
                    "ncontours": 14,
                    "line": {"color": "#a08760", "width": 0.7},
                    "showscale": False,
                    "hoverinfo": "skip",
                    "meta": {"layer": "surface"},
                }
            )
        _, f2 = self._features
        _, t2 = self._tracks
        _, m2 = self._markers
        data += f2 + t2 + m2
        xr, yr = self._extent()
        layout = {
            "margin": {"l": 55, "r": 10, "t": 10, "b": 40},
            "showlegend": False,
            "uirevision": "keep",
            "hovermode": "closest",
            "plot_bgcolor": "#ffffff",
            "xaxis": {
                "title": {"text": "x (km)"},
                "range": list(xr),
                "constrain": "domain",
                "showgrid": False,
                "zeroline": False,
                "tickformat": ".1f",
            },
            "yaxis": {
                "title": {"text": "y (km)"},
                "range": list(yr),
                "scaleanchor": "x",
                "scaleratio": 1,
                "showgrid": False,
                "zeroline": False,
                "tickformat": ".1f",
            },
        }
        return {"data": data, "layout": layout, "markers": list(range(len(data) - len(m2), len(data)))}

    # --- time panels -----------------------------------------------------------------------

    def _meta(self, uav: str, sortie: int | None) -> dict:
        """A UAV's trace tag; with its sortie when there are several (the legend's keys)."""
        meta: dict[str, Any] = {"uav": uav}
        if sortie is not None and len(self.sorties) > 1:
            meta["sortie"] = sortie
        return meta

    def _series(self, tr: TrackTable, y: np.ndarray, row: int, *, name: str, **style) -> list[dict]:
        """One UAV's series in time panel ``row``, per sortie, as per-bin minima and maxima."""
        out = []
        for sortie, rows in _segments(tr):
            if not np.isfinite(y[rows]).any():
                continue
            t, v = minmax(tr.col("t_s")[rows], y[rows], bins=max(20, int(self.bins * len(rows) / len(tr))))
            meta = self._meta(tr.uav, sortie)
            trace = {
                "type": "scatter",
                "mode": "lines",
                "name": name,
                "x": _typed(self.tx(t)),
                "y": _typed(v),
                "line": {"color": self.colors[tr.uav], "width": 1.2},
                "xaxis": "x" if row == 1 else f"x{row}",
                "yaxis": f"y{row}" if row > 1 else "y",
                "meta": meta,
            }
            trace.update(style)
            out.append(trace)
        return out

    def _hline(self, y: float, row: int, text: str, color="#000000", dash="dash") -> tuple:
        ref = "" if row == 1 else str(row)
        shape = {
            "type": "line",
            "xref": f"x{ref} domain",
            "yref": f"y{ref}",
            "x0": 0,
            "x1": 1,
            "y0": y,
            "y1": y,
            "line": {"color": color, "width": 1.2, "dash": dash},
        }
        ann = {
            "xref": f"x{ref} domain",
            "yref": f"y{ref}",
            "x": 1,
            "y": y,
            "text": text,
            "showarrow": False,
            "xanchor": "right",
            "yanchor": "bottom",
            "font": {"size": 10, "color": color},
        }
        return shape, ann

    def timeline(self) -> dict:
        panels = ["altitude (m)", "over surface (m)", "distance (m)", "speed (m/s)", "vertical (m/s)"]
        pc = self.run.report.get("pos_curve")
        has_pos = isinstance(pc, dict) and isinstance(pc.get("t_s"), list) and pc["t_s"]
        if has_pos:
            panels.append("POS (%)")
        n = len(panels)
        data: list[dict] = []
        shapes: list[dict] = []
        anns: list[dict] = []
        hov = "%{y:.1f}"
        # 1 altitude, and the surface under the first UAV
        surf = self.run.surface
        sea = surf is not None and surf.seabed_m is not None  # a ship and submarines
        if self.tracks:
            lead = self.tracks[0]
            ground = lead.col("alt_m") - lead.col("agl_m")
            if sea:  # the seabed under the ship, not the sea surface it sails on
                ground = surf.height_at(lead.col("x_m"), lead.col("y_m"), seabed=True)
            if np.isfinite(ground).any():
                base = float(np.nanmin(ground)) - 20.0
                for sortie, rows in _segments(lead):
                    t, v = minmax(lead.col("t_s")[rows], ground[rows], bins=self.bins)
                    data.append(
                        {
                            "type": "scatter",
                            "mode": "lines",
                            "name": "base",
                            "x": _typed(self.tx(t[[0, -1]])),
                            "y": [base, base],
                            "line": {"width": 0},
                            "hoverinfo": "skip",
                            "showlegend": False,
                            "meta": self._meta(lead.uav, sortie),
                        }
                    )
                    data.append(
                        {
                            "type": "scatter",
                            "mode": "lines",
                            "name": f"{'seabed' if sea else 'surface'} under {lead.uav}",
                            "x": _typed(self.tx(t)),
                            "y": _typed(v),
                            "fill": "tonexty",
                            "fillcolor": "rgba(120,140,160,0.55)" if sea else "rgba(201,185,143,0.55)",
                            "line": {"color": "#5f7387" if sea else "#9c8a68", "width": 0.8},
                            "hovertemplate": "%{y:.0f} m",
                            "meta": self._meta(lead.uav, sortie),
                        }
                    )
        for tr in self.tracks:
            data += self._series(tr, tr.col("alt_m"), 1, name=tr.uav, hovertemplate="%{y:.0f} m")
            data += self._series(tr, tr.col("agl_m"), 2, name=tr.uav, hovertemplate="%{y:.0f} m")
            data += self._series(tr, tr.col("speed_mps"), 4, name=tr.uav, hovertemplate=hov + " m/s")
            data += self._series(tr, tr.col("vz_mps"), 5, name=tr.uav, hovertemplate=hov + " m/s")
        lim = None if sea else _num(self.limits, "min_agl_m")  # a vessel's depths have their own bands
        if lim is not None:
            sh, an = self._hline(lim, 2, f"min {lim:g} m", "#b00020")
            shapes.append(sh)
            anns.append(an)
        ceil = _num(self.env, "ceiling_agl_m")
        if ceil is not None:
            sh, an = self._hline(ceil, 2, f"ceiling {ceil:g} m", "#b00020", "dot")
            shapes.append(sh)
            anns.append(an)
        data += self._distances(shapes, anns)
        for key, text, dash in (("max_speed_mps", "max", "dash"), ("min_speed_mps", "min", "dot")):
            v = _num(self.env, key)
            if v is not None:
                sh, an = self._hline(v, 4, f"{text} {v:g} m/s", "#b00020", dash)
                shapes.append(sh)
                anns.append(an)
        for key, sign, text in (("max_climb_mps", 1, "climb"), ("max_descent_mps", -1, "descent")):
            v = _num(self.env, key)
            if v is not None:
                sh, an = self._hline(sign * v, 5, f"{text} {v:g} m/s", "#b00020")
                if sign < 0:
                    an["yanchor"] = "top"
                shapes.append(sh)
                anns.append(an)
        if has_pos:
            data += self._pos(pc, n, shapes, anns)
        gap = 0.035
        h = (1.0 - gap * (n - 1)) / n
        layout: dict[str, Any] = {
            "height": 150 * n + 70,
            "margin": {"l": 60, "r": 20, "t": 10, "b": 45},
            "showlegend": False,
            "hovermode": "x unified",
            "uirevision": "keep",
            "plot_bgcolor": "#ffffff",
            "shapes": shapes,
            "annotations": anns,
        }
        rng = [float(self.tx(self.t0)), float(self.tx(self.t1))]
        for i, title in enumerate(panels, start=1):
            ref = "" if i == 1 else str(i)
            top = 1.0 - (i - 1) * (h + gap)
            xa = {
                "anchor": f"y{ref}",
                "showticklabels": i == n,
                "showgrid": True,
                "gridcolor": "#eeeeee",
                "range": rng,
                "showspikes": True,
                "spikemode": "across",
                "spikethickness": 1,
                "spikecolor": "#888888",
            }
            if i > 1:
                xa["matches"] = "x"
            if self.date_axis:
                xa.update(type="date", tickformat="%H:%M", hoverformat="%H:%M:%S")
            else:
                xa.update(hoverformat=".2f", ticksuffix=" h")
            if i == n:
                xa["title"] = {"text": "mission time (h:mm)" if self.date_axis else "mission time (h)"}
            layout[f"xaxis{ref}"] = xa
            layout[f"yaxis{ref}"] = {
                "domain": [top - h, top],
                "anchor": f"x{ref}",
                "title": {"text": title, "font": {"size": 11}},
                "gridcolor": "#eeeeee",
                "zeroline": False,
                "fixedrange": True,
            }  # zoom in time only
        layout["yaxis3"]["rangemode"] = "tozero"
        layout["yaxis4"]["rangemode"] = "tozero"
        if has_pos:
            layout[f"yaxis{n}"]["range"] = [0, 100]
        return {"data": data, "layout": layout, "panels": panels}

    def _distances(self, shapes, anns) -> list[dict]:
        tracks = self.tracks
        lim = _num(self.limits, "min_separation_m")
        if lim is not None:
            sh, an = self._hline(lim, 3, f"min separation {lim:g} m", "#b00020")
            shapes.append(sh)
            anns.append(an)
        if len(tracks) < 2:
            return []
        t = tracks[0].col("t_s")
        same = all(len(tr) == len(t) and np.array_equal(tr.col("t_s"), t) for tr in tracks)
        pos = []
        for tr in tracks:
            p = np.column_stack([tr.col("x_m"), tr.col("y_m"), tr.col("alt_m")])
            if not same:
                p = np.column_stack([np.interp(t, tr.col("t_s"), p[:, k]) for k in range(3)])
            pos.append(p)
        out = []
        closest = np.full(len(t), np.inf)
        greys = ("#8a8a8a", "#b0b0b0", "#6e6e6e", "#c4c4c4", "#9c9c9c")
        c = 0
        for a in range(len(tracks)):
            for b in range(a + 1, len(tracks)):
                d = np.linalg.norm(pos[a] - pos[b], axis=1)
                closest = np.minimum(closest, d)
                tt, dd = minmax(t, d, bins=self.pair_bins)
                name = f"{tracks[a].uav} – {tracks[b].uav}"
                out.append(
                    {
                        "type": "scatter",
                        "mode": "lines",
                        "name": name,
                        "x": _typed(self.tx(tt)),
                        "y": _typed(dd),
                        "line": {"color": greys[c % len(greys)], "width": 1},
                        "hovertemplate": "%{y:.0f} m",
                        "xaxis": "x3",
                        "yaxis": "y3",
                        "meta": {"uavs": [tracks[a].uav, tracks[b].uav]},
                    }
                )
                c += 1
        tt, dd = minmax(t, closest, bins=SERIES_BINS)
        out.append(
            {
                "type": "scatter",
                "mode": "lines",
                "name": "closest pair",
                "x": _typed(self.tx(tt)),
                "y": _typed(dd),
                "line": {"color": "#000000", "width": 1.6},
                "hovertemplate": "%{y:.0f} m",
                "xaxis": "x3",
                "yaxis": "y3",
                "meta": {"layer": "closest"},
            }
        )
        k = int(np.argmin(closest))
        out.append(
            {
                "type": "scatter",
                "mode": "markers+text",
                "name": "closest approach",
                "x": [float(self.tx(t[k]))],
                "y": [_r(closest[k], 1)],
                "text": [f"closest {closest[k]:.1f} m at {hms(t[k])}"],
                "textposition": "top right",
                "textfont": {"size": 10},
                "marker": {"color": "#000000", "size": 7, "symbol": "triangle-up"},
                "hoverinfo": "skip",
                "xaxis": "x3",
                "yaxis": "y3",
                "meta": {"layer": "closest"},
            }
        )
        self.layers["closest"] = "closest pair"
        return out

    def _pos(self, pc: dict, row: int, shapes, anns) -> list[dict]:
        t = np.asarray([v if isinstance(v, (int, float)) else np.nan for v in pc["t_s"]], float)
        p = np.asarray([v if isinstance(v, (int, float)) else np.nan for v in pc.get("pos", [])], float)
        if len(p) != len(t):
            return []
        ref = str(row)
        out = [
            {
                "type": "scatter",
                "mode": "lines",
                "name": "POS",
                "x": _typed(self.tx(t)),
                "y": _typed(100.0 * p),
                "line": {"color": "#1f3a93", "width": 1.8},
                "hovertemplate": "POS %{y:.1f} %",
                "xaxis": f"x{ref}",
                "yaxis": f"y{ref}",
                "fill": "tozeroy",
                "fillcolor": "rgba(31,58,147,0.08)",
                "meta": {"layer": "pos"},
            }
        ]
        # the best any plan with the same effort could find by then (report's pos_curve)
        for key, name, dash in (
            ("limit_definite", "limit (definite range)", "solid"),
            ("limit_stone", "limit (Stone, exponential)", "dashdot"),
        ):
            lim = pc.get(key)
            if isinstance(lim, list) and len(lim) == len(t):
                q = np.asarray([v if isinstance(v, (int, float)) else np.nan for v in lim], float)
                out.append(
                    {
                        "type": "scatter",
                        "mode": "lines",
                        "name": name,
                        "x": _typed(self.tx(t)),
                        "y": _typed(100.0 * q),
                        "line": {"color": "#7f7f7f", "width": 1.0, "dash": dash},
                        "hovertemplate": name + " %{y:.1f} %",
                        "xaxis": f"x{ref}",
                        "yaxis": f"y{ref}",
                        "meta": {"layer": "pos"},
                    }
                )
        final = _num(pc, "final_pos")
        for key, frac in (("t50_s", 0.5), ("t90_s", 0.9)):
            v = _num(pc, key)
            if v is None:
                continue
            shapes.append(
                {
                    "type": "line",
                    "xref": f"x{ref}",
                    "yref": f"y{ref} domain",
                    "x0": float(self.tx(v)),
                    "x1": float(self.tx(v)),
                    "y0": 0,
                    "y1": 1,
                    "line": {"color": "#1f3a93", "width": 1, "dash": "dot"},
                }
            )
            anns.append(
                {
                    "xref": f"x{ref}",
                    "yref": f"y{ref} domain",
                    "x": float(self.tx(v)),
                    "y": 1,
                    "text": f"POS {int(frac * 100)} % at {hms(v)}",
                    "showarrow": False,
                    "xanchor": "left",
                    "yanchor": "top",
                    "font": {"size": 10, "color": "#1f3a93"},
                }
            )
        if final is not None:
            sh, an = self._hline(100 * final, row, f"final {100 * final:.1f} %", "#1f3a93", "dot")
            an["yanchor"] = "top"
            shapes.append(sh)
            anns.append(an)
        self.layers["pos"] = "POS"
        return out

    # --- the slider's table ----------------------------------------------------------------

    def anim(self) -> dict:
        """Every UAV's state at :data:`ANIM_STEPS` evenly spaced times."""
        n = ANIM_STEPS
        T = np.linspace(self.t0, self.t1, n)
        uavs = []
        for tr in self.tracks:
            t = tr.col("t_s")
            i = np.clip(np.searchsorted(t, T, side="right") - 1, 0, len(t) - 1)
            j = np.minimum(i + 1, len(t) - 1)
            dt = t[j] - t[i]
            f = np.where(dt > 0, (T - t[i]) / np.where(dt > 0, dt, 1.0), 0.0)
            f = np.clip(f, 0.0, 1.0)
            s = tr.sortie
            if s is not None:  # on the ground between two sorties: held where it landed
                f = np.where(s[i] != s[j], 0.0, f)

            def lerp(c):
                return c[i] + f * (c[j] - c[i])

            d = {
                "uav": tr.uav,
                "x": _typed(lerp(tr.col("x_m")) / 1e3),
                "y": _typed(lerp(tr.col("y_m")) / 1e3),
                "z": _typed(lerp(tr.col("alt_m"))),
                "agl": _typed(lerp(tr.col("agl_m"))),
                "speed": _typed(tr.col("speed_mps")[i]),
                "vz": _typed(tr.col("vz_mps")[i]),
            }
            if tr.phase is not None:
                names = sorted(
                    set(tr.phase.tolist()),
                    key=lambda p: (_PHASES.index(p) if p in _PHASES else len(_PHASES), p),
                )
                code = {p: k for k, p in enumerate(names)}
                d["phases"] = names
                d["phase"] = _typed(np.array([code[p] for p in tr.phase[i]]), "u1")
            if s is not None:
                d["sortie"] = _typed(s[i], "i4")
            uavs.append(d)
        return {"t": _typed(T, "f8"), "uavs": uavs}

    def build(self) -> dict:
        self._features = self.features()
        self._tracks = self.tracks_traces()
        self._markers = self.markers()
        view3d, mapfig, timeline = self.view3d(), self.map(), self.timeline()
        rep = self.run.report
        order = [
            "surface",
            "seabed",
            "probability",
            "pod",
            "zones",
            "axes",
            "zigzag",
            "sectors",
            "no_fly",
            "obstacles",
            "closest",
            "pos",
        ]
        layers = [{"key": k, "label": self.layers[k]} for k in order if k in self.layers]
        for layer in layers:
            if layer["key"] == "pod":  # off at first: it hides the probability under it
                layer["on"] = False
        checks = rep.get("checks") if isinstance(rep.get("checks"), dict) else {}
        cov = _num(rep, "pos_curve", "final_pos")
        if cov is None:
            cov = _num(rep, "coverage", "formation", "pos")
        summary = {
            "uavs": len(self.run.tracks),
            "duration": hms(self.t1 - self.t0),
            "pos": None if cov is None else round(100 * cov, 1),
            "min_separation_m": _num(rep, "min_separation_m"),
            "checks": {k: bool(v) for k, v in checks.items() if isinstance(v, bool)},
            "crs": self.run.crs,
            "deviation_m": round(self.deviation, 1),
            "vehicle": self.env.get("vehicle") if isinstance(self.env, dict) else None,
            "warnings": [w for w in (rep.get("warnings") or []) if isinstance(w, str)],
        }
        return {
            "name": self.run.name,
            "summary": summary,
            "time": {
                "t0": self.t0,
                "t1": self.t1,
                "scale": self.tscale,
                "offset": self.toffset,
                "date": self.date_axis,
            },
            "uavs": [{"name": t.uav, "color": self.colors[t.uav], "team": t.team} for t in self.run.tracks],
            "teams": self.teams,
            "sorties": self.sorties if len(self.sorties) > 1 else [],
            "layers": layers,
            "anim": self.anim(),
            "view3d": view3d,
            "map": mapfig,
            "timeline": timeline,
        }


def page_data(run: RunFolder) -> dict:
    """The page's figures and tables as one JSON-ready dict (what :func:`mission_html` embeds)."""
    return _Page(run).build()


def mission_html(run: RunFolder) -> str:
    """The viewer page of a run, one self-contained HTML document.

    Parameters
    ----------
    run : RunFolder
        From :func:`~fm2plan.io.viewer.folder.read_run` or
        :func:`~fm2plan.io.viewer.folder.run_folder`.

    Returns
    -------
    str
        HTML with plotly.js, the data and the page's script inline: it needs no network.
    """
    try:
        from plotly.offline import get_plotlyjs
    except ImportError:  # pragma: no cover - plotly is a core dependency
        raise OutputError("the html page needs plotly: pip install plotly") from None
    from fm2plan import __version__

    data = json.dumps(page_data(run), separators=(",", ":"), allow_nan=False, ensure_ascii=False)
    data = data.replace("</", "<\\/")
    title = _escape(run.name)
    return (
        _static("viewer.html")
        .replace("%TITLE%", title)
        .replace("%VERSION%", __version__)
        .replace("%CSS%", _static("viewer.css"))
        .replace("%PLOTLYJS%", get_plotlyjs())
        .replace("%APP%", _static("viewer.js"))
        .replace("%DATA%", data)
    )


def _escape(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;").replace('"', "&quot;")


def _static(name: str) -> str:
    """A file of the page (``static/<name>``: the template, the style or the script), as shipped
    with the package."""
    return resources.files("fm2plan.io.viewer").joinpath("static", name).read_text(encoding="utf-8")
