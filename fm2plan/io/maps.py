"""The mission map (``mission.png``, paper Fig. 9) and the base every map of a mission is
drawn on (:func:`base_map`, also the several-team map of :mod:`fm2plan.io.team_outputs`): the
terrain's contours labelled in metres, the no-fly zones with their holes, the obstacles, the
launch and landing sites, a lon/lat graticule (meridians and parallels computed with the planning
CRS's own transform, :meth:`fm2plan.core.terrain.Terrain.from_lonlat`), the planning CRS named
by its EPSG code, and the probability per km² (the unit of the viewer page and ``posterior.tif``).

Artists that tests read back carry a ``gid``: ``probability``, ``contours``, ``no-fly``,
``obstacle <name>``, ``launch``, ``landing``, ``graticule lon <value>``, ``graticule lat <value>``.
Matplotlib is imported inside the functions, as in :mod:`fm2plan.io.plots`.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from fm2plan.core.model import TRANSIT, Formation, Path2D, Path3D, Zones
from fm2plan.io.plots import drawn_points, new_figure, save_figure
from fm2plan.io.style import COLORS

__all__ = [
    "base_map",
    "contour_levels",
    "crs_label",
    "degrees_minutes",
    "graticule",
    "map_legend",
    "map_size",
    "mission_figure",
    "per_km2",
    "plot_mission",
]

_RASTER_CELLS = 1200  # rasters drawn from at most this many cells across (the map: ~800 px)


def _km(v):
    return np.asarray(v, dtype=np.float64) / 1000.0


def _plot_zigzag(ax, zigzag: Path2D, *, links: bool = True) -> None:
    """Transects solid, transits (kind TRANSIT at the segment's first vertex) dashed; without
    ``links`` the transits are not drawn (a plan in sorties flies other ones: to and from its
    site, drawn by the tracks)."""
    from matplotlib.collections import LineCollection

    xy = _km(zigzag.xy)
    segs = np.stack([xy[:-1], xy[1:]], axis=1)
    transit = np.asarray(zigzag.kind)[:-1] == TRANSIT
    if (~transit).any():
        ax.add_collection(
            LineCollection(segs[~transit], colors="#ffbf00", linewidths=0.9, label="zigzag", gid="zigzag")
        )
    if transit.any() and links:
        ax.add_collection(
            LineCollection(
                segs[transit],
                colors="#ffbf00",
                linewidths=0.7,
                linestyles="dashed",
                label="transit",
                gid="zigzag-link",
            )
        )


def crs_label(crs: str) -> str:
    """The planning CRS as axis labels name it: ``EPSG:32619 WGS 84 / UTM zone 19N``; a CRS
    without an EPSG code (a national grid given as WKT only) by its WKT name and ``no EPSG
    code``."""
    import re

    from rasterio.crs import CRS

    try:
        c = CRS.from_user_input(crs)
    except Exception:  # noqa: BLE001 - a label, never an error
        return "planning CRS"
    m = re.match(r'\s*[A-Z_]+\["([^"]+)"', c.to_wkt())
    name = m.group(1) if m and m.group(1).lower() not in ("unknown", "unnamed", "") else "planning CRS"
    epsg = c.to_epsg()
    return f"EPSG:{epsg} {name}" if epsg else f"{name}, no EPSG code"


def per_km2(prob, cell_m: float) -> np.ndarray:
    """Probability mass per cell as probability per km² (what the viewer and
    ``posterior.tif`` show): ``prob / cell area in km²``."""
    return np.asarray(prob, dtype=np.float64) / (cell_m * cell_m / 1e6)


#: Graticule steps tried, arc minutes: the first giving at most :data:`_GRATICULE_LINES` lines.
_GRATICULE_MINUTES = (0.25, 0.5, 1, 2, 5, 10, 15, 30, 60, 120, 300, 600, 1200, 1800)
_GRATICULE_LINES = 6


def _graticule_step(span_deg: float) -> float:
    """A round graticule step in degrees: at most :data:`_GRATICULE_LINES` lines over ``span_deg``."""
    for m in _GRATICULE_MINUTES:
        if span_deg * 60.0 / m <= _GRATICULE_LINES:
            return m / 60.0
    return 30.0


def degrees_minutes(value: float, hemispheres: str) -> str:
    """A longitude or latitude as ``71°18′W`` (``hemispheres``: ``"EW"`` or ``"NS"``), minutes
    with decimals when the value is not on a whole minute, none on a whole degree (``88°E``)."""
    h = hemispheres[0] if value >= 0 else hemispheres[1]
    total = round(abs(value) * 60.0, 4)
    d = int(total // 60)
    m = total - 60 * d
    mm = (
        f"{m:02.0f}"
        if abs(m - round(m)) < 1e-6
        else f"{m:04.1f}"
        if abs(m * 10 - round(m * 10)) < 1e-4
        else f"{m:05.2f}"
    )
    return f"{d}°{h}" if mm == "00" else f"{d}°{mm}′{h}"


def graticule(terrain, n: int = 64) -> tuple[list, list]:
    """Meridians and parallels over the planning grid, in the planning frame.

    Returns
    -------
    meridians, parallels : list of (float, ndarray (n, 2) metres)
        Each line's longitude (latitude) in degrees and its points, from the planning CRS's own
        transform (:meth:`Terrain.from_lonlat`, PROJ through rasterio), ``n`` points across the
        grid's lon/lat extent (the extent of its edges, sampled).
    """
    xmin, ymin, xmax, ymax = terrain.grid.bounds
    f = np.linspace(0.0, 1.0, n)
    ex = np.concatenate(
        [xmin + (xmax - xmin) * f, np.full(n, xmax), xmax - (xmax - xmin) * f, np.full(n, xmin)]
    )
    ey = np.concatenate(
        [np.full(n, ymin), ymin + (ymax - ymin) * f, np.full(n, ymax), ymax - (ymax - ymin) * f]
    )
    lon, lat = terrain.to_lonlat(ex, ey)
    ok = np.isfinite(lon) & np.isfinite(lat)
    if not ok.any():
        return [], []
    lon0, lon1 = float(lon[ok].min()), float(lon[ok].max())
    lat0, lat1 = float(lat[ok].min()), float(lat[ok].max())
    out = []
    for a0, a1, b0, b1, is_lon in ((lon0, lon1, lat0, lat1, True), (lat0, lat1, lon0, lon1, False)):
        step = _graticule_step(a1 - a0)
        vals = step * np.arange(np.ceil(a0 / step - 1e-9), np.floor(a1 / step + 1e-9) + 1)
        lines = []
        b = np.linspace(b0, b1, n)
        for v in vals:
            lo, la = (np.full(n, v), b) if is_lon else (b, np.full(n, v))
            x, y = terrain.from_lonlat(lo, la)
            lines.append((float(v), np.column_stack([x, y])))
        out.append(lines)
    return out[0], out[1]


def _edge_crossing(line: np.ndarray, axis: int, at: float) -> float | None:
    """Where a graticule line crosses ``coordinate[axis] == at`` (the other coordinate), or None."""
    c = line[:, axis]
    d = c - at
    k = np.flatnonzero(np.sign(d[:-1]) * np.sign(d[1:]) <= 0)
    if not len(k):
        return None
    i = int(k[0])
    w = 0.0 if d[i] == d[i + 1] else d[i] / (d[i] - d[i + 1])
    return float(line[i, 1 - axis] + w * (line[i + 1, 1 - axis] - line[i, 1 - axis]))


def _draw_graticule(ax, terrain, color: str = "0.9") -> None:
    """Meridians and parallels (dotted), their values as ticks on the top and right axes."""
    xmin, ymin, xmax, ymax = terrain.grid.bounds
    meridians, parallels = graticule(terrain)
    ticks = {"top": ([], []), "right": ([], [])}
    for lines, side, axis, at, hem in (
        (meridians, "top", 1, ymax, "EW"),
        (parallels, "right", 0, xmax, "NS"),
    ):
        for v, line in lines:
            (ln,) = ax.plot(_km(line[:, 0]), _km(line[:, 1]), color=color, ls=(0, (1, 3)), lw=0.7, zorder=1.5)
            ln.set_gid(f"graticule {'lon' if hem == 'EW' else 'lat'} {v!r}")
            c = _edge_crossing(line, axis, at)
            lo, hi = (xmin, xmax) if side == "top" else (ymin, ymax)
            if c is not None and lo <= c <= hi:
                ticks[side][0].append(c / 1e3)
                ticks[side][1].append(degrees_minutes(v, hem))
    top = ax.secondary_xaxis("top")
    top.set_xticks(ticks["top"][0], labels=ticks["top"][1], fontsize=7)
    top.set_xlabel("longitude (WGS 84)", fontsize=8)
    right = ax.secondary_yaxis("right")
    right.set_yticks(ticks["right"][0], labels=ticks["right"][1], fontsize=7)
    right.set_ylabel("latitude (WGS 84)", fontsize=8)


def contour_levels(height) -> np.ndarray:
    """Round contour heights (metres) strictly inside the range of ``height``: 5–10 of them."""
    from matplotlib.ticker import MaxNLocator

    h = np.asarray(height, dtype=np.float64)
    lo, hi = float(np.nanmin(h)), float(np.nanmax(h))
    lv = MaxNLocator(nbins=9, steps=[1, 2, 2.5, 5, 10]).tick_values(lo, hi)
    return lv[(lv > lo) & (lv < hi)]


def _ring_path(poly):
    """A shapely polygon as one matplotlib path in km: exterior counter-clockwise, holes
    clockwise (holes stay empty under the nonzero fill rule)."""
    from matplotlib.path import Path as MPath
    from shapely.geometry.polygon import orient

    p = orient(poly, 1.0)
    rings = [p.exterior, *p.interiors]
    return MPath.make_compound_path(*(MPath(_km(np.asarray(r.coords)[:, :2]), closed=True) for r in rings))


def _polygons(geom) -> list:
    if geom is None or geom.is_empty:
        return []
    if geom.geom_type == "Polygon":
        return [geom]
    return [p for g in getattr(geom, "geoms", []) for p in _polygons(g)]


def _draw_airspace(ax, airspace) -> None:
    """No-fly zones (hatched red, holes open) and obstacles (masts as a marker in their radius,
    lines as their wires)."""
    from matplotlib.patches import Circle, PathPatch

    if airspace is None:
        return
    for k, poly in enumerate(_polygons(airspace.no_fly)):
        patch = PathPatch(
            _ring_path(poly),
            facecolor=(0.84, 0.15, 0.16, 0.22),
            edgecolor="#b2182b",
            hatch="///",
            lw=1.2,
            zorder=2.5,
            label="no-fly zone" if k == 0 else None,
        )
        patch.set_gid("no-fly")
        ax.add_patch(patch)
    for k, ob in enumerate(airspace.obstacles):
        xy = _km(ob.xy)
        label = "obstacle" if k == 0 else None
        if ob.kind == "line" and len(xy) > 1:
            (a,) = ax.plot(xy[:, 0], xy[:, 1], color="k", lw=1.6, ls="-", marker="|", zorder=6.5, label=label)
        else:
            if ob.radius_m > 0:
                ax.add_patch(
                    Circle(
                        tuple(xy[0]), ob.radius_m / 1e3, facecolor="none", edgecolor="k", lw=0.8, zorder=6.5
                    )
                )
            (a,) = ax.plot(
                xy[:1, 0],
                xy[:1, 1],
                ls="none",
                marker="^",
                ms=7,
                mfc="#ffd92f",
                mec="k",
                zorder=6.5,
                label=label,
            )
        a.set_gid(f"obstacle {ob.name}")


def _draw_sites(ax, sites: dict | None) -> None:
    """The launch and landing sites (one marker when they are one place)."""
    if not sites:
        return
    launch, landing = sites.get("launch"), sites.get("landing")
    same = launch is not None and landing is not None and np.allclose(launch, landing)
    marks = []
    if launch is not None:
        marks.append(("launch", launch, "launch and landing" if same else "launch", "P"))
    if landing is not None and not same:
        marks.append(("landing", landing, "landing", "X"))
    for gid, p, label, marker in marks:
        (a,) = ax.plot(
            [p[0] / 1e3],
            [p[1] / 1e3],
            ls="none",
            marker=marker,
            ms=10,
            mfc="#ff7f00",
            mec="k",
            mew=1.0,
            zorder=6,
            label=label,
        )
        a.set_gid(gid)


def map_size(grid) -> tuple[float, float]:
    """Figure size (inches) of a map of ``grid``: 8 wide, as tall as the equal-aspect map with
    its titles, lon/lat ticks and the legend under it need."""
    h = 5.4 * grid.ny / max(grid.nx, 1) + 2.0
    return (8.0, float(min(max(h, 4.5), 10.5)))


def map_legend(fig, ax) -> None:
    """The map's legend under it, across the figure (the map keeps every pixel)."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        fig.legend(
            handles,
            labels,
            loc="outside lower center",
            ncol=min(5, len(handles)),
            fontsize=7,
            facecolor="0.88",
        )


def base_map(
    fig,
    ax,
    terrain,
    *,
    airspace=None,
    sites: dict | None = None,
    contour_color: str = "0.8",
    graticule_color: str = "0.9",
) -> None:
    """What every map of a mission shows under its own layers: the terrain's contours labelled
    in metres, the no-fly zones and obstacles, the launch and landing sites, a lon/lat graticule
    with its values on the top and right axes, and the planning CRS named in the axis labels."""
    g = terrain.grid
    xmin, ymin, xmax, ymax = g.bounds
    k = max(1, math.ceil(max(g.nx, g.ny) / _RASTER_CELLS))
    h = np.asarray(terrain.height)[::k, ::k]
    if h.size and min(h.shape) >= 2 and np.isfinite(h).any() and np.nanmax(h) > np.nanmin(h):
        levels = contour_levels(h)
        if len(levels):
            cs = ax.contour(
                _km(g.xs[::k]),
                _km(g.ys[::k]),
                h.T,
                levels=levels,
                colors=contour_color,
                linewidths=0.5,
                zorder=1.2,
            )
            cs.set_gid("contours")
            ax.clabel(cs, levels=levels, fmt=lambda v: f"{v:.0f} m", fontsize=6.5, inline=True)
    _draw_airspace(ax, airspace)
    _draw_sites(ax, sites)
    ax.set_xlim(xmin / 1e3, xmax / 1e3)
    ax.set_ylim(ymin / 1e3, ymax / 1e3)
    ax.set_aspect("equal")
    ax.ticklabel_format(useOffset=False, style="plain")
    name = crs_label(g.crs)
    ax.set_xlabel(f"x east (km, {name})")
    ax.set_ylabel(f"y north (km, {name.split(' ')[0] if name.startswith('EPSG:') else 'same CRS'})")
    _draw_graticule(ax, terrain, graticule_color)


def mission_figure(
    terrain,
    prob=None,
    zones: Zones | None = None,
    zigzag: Path2D | None = None,
    formation: Formation | None = None,
    *,
    leader: Path3D | None = None,
    airspace=None,
    sites: dict | None = None,
    title: str = "",
):
    """The mission map (paper Fig. 9) as a :class:`~matplotlib.figure.Figure`: probability per
    km², the labelled contours, zones, medial axes, zigzag, tracks, no-fly zones, obstacles,
    launch and landing sites, graticule (:func:`base_map`).

    Parameters
    ----------
    terrain : Terrain
        Planning grid; its heights are drawn as contours labelled in metres.
    prob : array_like, shape (nx, ny), optional
        Probability mass per planning cell, drawn as probability per km² (:func:`per_km2`), the
        unit of the viewer page and ``posterior.tif``.
    zones : Zones, optional
        Outlines (black) and medial axes (dashed).
    zigzag : Path2D, optional
    formation : Formation, optional
        One coloured ground track per UAV.
    leader : Path3D, optional
        The smoothed path, drawn when there is no formation.
    airspace : Airspace, optional
        No-fly zones (holes open) and obstacles.
    sites : dict, optional
        ``{"launch": (x, y), "landing": (x, y)}``, metres in the planning frame.
    title : str
    """
    g = terrain.grid
    xmin, ymin, xmax, ymax = g.bounds
    extent = (xmin / 1e3, xmax / 1e3, ymin / 1e3, ymax / 1e3)
    fig = new_figure(map_size(g))
    ax = fig.add_subplot(1, 1, 1)
    # a raster larger than the figure has pixels is drawn from every k-th cell (what nearest
    # resampling shows anyway), not copied whole through matplotlib's image and contour stages;
    # the colour scale is the whole raster's
    k = max(1, math.ceil(max(g.nx, g.ny) / _RASTER_CELLS))
    if prob is not None:
        d = per_km2(prob, g.cell)
        top = float(np.nanmax(d)) if d.size and np.isfinite(d).any() else 1.0
        im = ax.imshow(
            d[::k, ::k].T,
            origin="lower",
            extent=extent,
            cmap="viridis",
            interpolation="nearest",
            vmin=0.0,
            vmax=top if top > 0 else 1.0,
            zorder=0,
        )
        im.set_gid("probability")
        # beside the map itself (an inset follows the equal-aspect box), past the lat ticks
        cax = ax.inset_axes([1.2, 0.0, 0.035, 1.0])
        fig.colorbar(im, cax=cax, label="probability per km²")
    base_map(fig, ax, terrain, airspace=airspace, sites=sites)
    if zones is not None:
        for j, z in enumerate(zones.zones):
            o = np.asarray(z.outline)
            ax.plot(_km(o[:, 0]), _km(o[:, 1]), color="k", lw=1.2, label="zone" if j == 0 else None, zorder=3)
            a = np.asarray(z.axis)
            if len(a) >= 2:
                ax.plot(
                    _km(a[:, 0]),
                    _km(a[:, 1]),
                    color="w",
                    ls="--",
                    lw=1.2,
                    label="medial axis" if j == 0 else None,
                    zorder=3,
                )
    tracks: list[Any] = list(formation.tracks) if formation is not None else []
    if zigzag is not None and len(zigzag.xy) >= 2:
        sorties = [tr.sortie for tr in tracks if getattr(tr, "sortie", None) is not None]
        several = bool(sorties) and int(np.max(sorties[0])) > 1
        _plot_zigzag(ax, zigzag, links=not several)
    if not tracks and leader is not None:
        tracks = [leader]
    span = 1000.0 * max(extent[1] - extent[0], extent[3] - extent[2])
    for j, tr in enumerate(tracks):
        xyz = drawn_points(tr.xyz, span)
        ax.plot(
            _km(xyz[:, 0]),
            _km(xyz[:, 1]),
            color=COLORS[j % len(COLORS)],
            lw=1.0,
            label=getattr(tr, "uav", "leader"),
            zorder=5,
        )
    ax.set_title(title or "mission")
    map_legend(fig, ax)
    return fig


def plot_mission(
    path_png: str | os.PathLike,
    terrain,
    prob=None,
    zones: Zones | None = None,
    zigzag: Path2D | None = None,
    formation: Formation | None = None,
    *,
    leader: Path3D | None = None,
    airspace=None,
    sites: dict | None = None,
    title: str = "",
    overwrite: bool = False,
) -> None:
    """``mission.png``: :func:`mission_figure` written to ``path_png``."""
    fig = mission_figure(
        terrain, prob, zones, zigzag, formation, leader=leader, airspace=airspace, sites=sites, title=title
    )
    save_figure(fig, path_png, overwrite)
