"""PNG figures like the paper's: mission map (Fig. 9), path over terrain in 3D (Fig. 12), height
profile (Fig. 13), inter-UAV distances (Fig. 20), relative and real speeds (Figs 21–22); and the
probability of success against mission time (POS(t), the SAR metric).

Matplotlib is imported inside the functions (it is slow to import and not on the ``--help``
path). Figures are drawn on a bare :class:`matplotlib.figure.Figure` with the Agg canvas, which is
headless and leaves pyplot's global state (and any backend the caller chose) untouched; this is
the Agg backend without ``matplotlib.use``. Output is byte-for-byte reproducible: fixed size and
dpi, no ``Software`` metadata, no timestamps. Files are written through
:func:`fm2plan.io.staging.atomic_path`.

Plots are in the metric planning frame (x east, y north, km), the frame the planner works in.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from fm2plan.core import geometry
from fm2plan.core.model import TRANSIT, Formation, Path2D, Path3D, Zones
from fm2plan.io.staging import atomic_path
from fm2plan.io.style import COLORS, minmax

__all__ = [
    "DRAW_POINTS",
    "QUARTER_PIXELS",
    "drawn_points",
    "hours_minutes",
    "new_figure",
    "plot_3d",
    "plot_distances",
    "plot_mission",
    "plot_pos_curve",
    "plot_profile",
    "plot_speeds",
    "save_figure",
]

DPI = 110


def new_figure(size=(8.0, 6.0)):
    """A bare matplotlib figure on the Agg canvas, ``size`` inches at :data:`DPI`, with
    constrained layout (no pyplot state); write it with :func:`save_figure`."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig, path, overwrite: bool) -> None:
    """Lay the figure out once (constrained layout), then write it with one draw, as zlib
    level 1 (the pixels of the default level 6 in about half the time, files ~10 % larger).

    ``savefig`` of a figure with a layout engine draws it twice, once to lay it out and once to
    write it, each draw running the layout again; the layout is run here instead and the engine
    removed, so the figure is drawn once where the layout put it."""
    import matplotlib as mpl

    engine = fig.get_layout_engine()
    if engine is not None:
        engine.execute(fig)
        with mpl.rc_context({"figure.autolayout": False, "figure.constrained_layout.use": False}):
            fig.set_layout_engine(None)
    with atomic_path(path, overwrite=overwrite) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI, metadata={"Software": None}, pil_kwargs={"compress_level": 1})


# A long track is drawn from its vertices a quarter of a pixel or more off their chords (RDP, the
# viewer's kernel, :func:`fm2plan.io.thinning.thin_track`): the same line to the eye, a few
# thousand points where a 236,000-sample track had them all (and all their copies in matplotlib's
# transforms). Tracks of up to DRAW_POINTS samples are drawn whole.
DRAW_POINTS = 20000
_RASTER_CELLS = 1200  # rasters drawn from at most this many cells across (the map: ~800 px)
QUARTER_PIXELS = 4000  # a quarter pixel of a 1000-pixel axis: the data's span / 4000


def drawn_points(xyz, span_m: float, z_scale: float = 0.0) -> np.ndarray:
    """The rows of a track (n, 3) to draw: all of a short one; of a long one those that keep it
    within a quarter pixel (``span_m / 4000``) of itself, ``z`` counted ``z_scale`` times (0 for
    a map, the x/y span over the z span for a 3D box)."""
    p = np.asarray(xyz, dtype=np.float64)
    if len(p) <= DRAW_POINTS or not span_m > 0.0:
        return p
    from fm2plan.io.thinning import thin_track

    q = p.copy()
    q[:, 2] *= z_scale
    return p[thin_track(q, max_points=DRAW_POINTS, tolerance_m=span_m / QUARTER_PIXELS)]


def _km(v):
    return np.asarray(v, dtype=np.float64) / 1000.0


def _plot_zigzag(ax, zigzag: Path2D) -> None:
    """Transects solid, transits (kind TRANSIT at the segment's first vertex) dashed."""
    from matplotlib.collections import LineCollection

    xy = _km(zigzag.xy)
    segs = np.stack([xy[:-1], xy[1:]], axis=1)
    transit = np.asarray(zigzag.kind)[:-1] == TRANSIT
    if (~transit).any():
        ax.add_collection(LineCollection(segs[~transit], colors="#ffbf00", linewidths=0.9, label="zigzag"))
    if transit.any():
        ax.add_collection(
            LineCollection(
                segs[transit], colors="#ffbf00", linewidths=0.7, linestyles="dashed", label="transit"
            )
        )


def plot_mission(
    path_png: str | os.PathLike,
    terrain,
    prob=None,
    zones: Zones | None = None,
    zigzag: Path2D | None = None,
    formation: Formation | None = None,
    *,
    leader: Path3D | None = None,
    title: str = "",
    overwrite: bool = False,
) -> None:
    """Map of the mission (paper Fig. 9): probability, zones, medial axes, zigzag, tracks.

    Parameters
    ----------
    path_png : path-like
        Output PNG (``mission.png``).
    terrain : Terrain
        Planning grid; its heights are drawn as grey contours.
    prob : array_like, shape (nx, ny), optional
        Probability (mass or density) on the planning grid, drawn as a colour map.
    zones : Zones, optional
        Outlines (black) and medial axes (dashed).
    zigzag : Path2D, optional
        The lawnmower path (thin white-edged line).
    formation : Formation, optional
        One coloured ground track per UAV.
    leader : Path3D, optional
        The smoothed path, drawn when there is no formation.
    title : str
    overwrite : bool
    """
    g = terrain.grid
    xmin, ymin, xmax, ymax = g.bounds
    extent = (xmin / 1e3, xmax / 1e3, ymin / 1e3, ymax / 1e3)
    fig = new_figure((8.0, 7.0))
    ax = fig.add_subplot(1, 1, 1)
    # a raster larger than the figure has pixels is drawn from every k-th cell (what nearest
    # resampling shows anyway), not copied whole through matplotlib's image and contour stages
    k = max(1, math.ceil(max(g.nx, g.ny) / _RASTER_CELLS))
    if prob is not None:
        p = np.asarray(prob, dtype=np.float64)[::k, ::k]
        im = ax.imshow(p.T, origin="lower", extent=extent, cmap="viridis", interpolation="nearest")
        fig.colorbar(im, ax=ax, shrink=0.8, label="probability")
    h = np.asarray(terrain.height)[::k, ::k]
    if h.size and np.ptp(h) > 0 and min(h.shape) >= 2:
        ax.contour(_km(g.xs[::k]), _km(g.ys[::k]), h.T, levels=10, colors="0.5", linewidths=0.5)
    if zones is not None:
        for k, z in enumerate(zones.zones):
            o = np.asarray(z.outline)
            ax.plot(_km(o[:, 0]), _km(o[:, 1]), color="k", lw=1.2, label="zone" if k == 0 else None)
            a = np.asarray(z.axis)
            if len(a) >= 2:
                ax.plot(
                    _km(a[:, 0]),
                    _km(a[:, 1]),
                    color="w",
                    ls="--",
                    lw=1.2,
                    label="medial axis" if k == 0 else None,
                )
    if zigzag is not None and len(zigzag.xy) >= 2:
        _plot_zigzag(ax, zigzag)
    tracks: list[Any] = list(formation.tracks) if formation is not None else []
    if not tracks and leader is not None:
        tracks = [leader]
    span = 1000.0 * max(extent[1] - extent[0], extent[3] - extent[2])
    for k, tr in enumerate(tracks):
        xyz = drawn_points(tr.xyz, span)
        ax.plot(
            _km(xyz[:, 0]),
            _km(xyz[:, 1]),
            color=COLORS[k % len(COLORS)],
            lw=1.0,
            label=getattr(tr, "uav", "leader"),
        )
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.ticklabel_format(useOffset=False, style="plain")
    ax.set_xlabel("x (km, planning CRS)")
    ax.set_ylabel("y (km)")
    ax.set_title(title or "mission")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize=8, framealpha=0.8)
    save_figure(fig, path_png, overwrite)


def plot_3d(
    path_png: str | os.PathLike,
    terrain,
    formation: Formation | None = None,
    *,
    leader: Path3D | None = None,
    max_mesh: int = 60,
    title: str = "",
    overwrite: bool = False,
) -> None:
    """Path(s) over the terrain surface in 3D (paper Fig. 12).

    Parameters
    ----------
    path_png : path-like
    terrain : Terrain
        Drawn as a surface subsampled to at most ``max_mesh`` × ``max_mesh`` vertices.
    formation : Formation, optional
    leader : Path3D, optional
        Drawn (with its ideal lifted zigzag, dotted) when there is no formation.
    """
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the 3d projection)

    g = terrain.grid
    fig = new_figure((8.0, 6.5))
    # tracks are drawn after the surface and stay on top: the surface is a coarse mesh, and
    # mplot3d's per-artist depth sort would hide paths that fly 60 m above it
    ax = fig.add_subplot(1, 1, 1, projection="3d", computed_zorder=False)
    sx = max(1, int(np.ceil(g.nx / max_mesh)))
    sy = max(1, int(np.ceil(g.ny / max_mesh)))
    X, Y = g.mesh()
    seabed = getattr(terrain, "seabed", None)
    if seabed is not None:  # a ship and submarines (paper Fig. 23): the seabed under the sea
        ax.plot_surface(
            _km(X[::sx, ::sy]),
            _km(Y[::sx, ::sy]),
            np.asarray(seabed)[::sx, ::sy],
            cmap="Blues_r",
            linewidth=0,
            antialiased=False,
            alpha=0.8,
            zorder=0,
        )
    ax.plot_surface(
        _km(X[::sx, ::sy]),
        _km(Y[::sx, ::sy]),
        np.asarray(terrain.height)[::sx, ::sy],
        cmap="terrain",
        linewidth=0,
        antialiased=False,
        alpha=0.7 if seabed is None else 0.25,
        zorder=1,
    )
    tracks: list[Any] = list(formation.tracks) if formation is not None else []
    if not tracks and leader is not None:
        tracks = [leader]
        ideal = np.asarray(leader.ideal)
        if len(ideal):
            ax.plot(_km(ideal[:, 0]), _km(ideal[:, 1]), ideal[:, 2], color="k", ls=":", lw=0.8, label="ideal")
    span = float(max(g.nx, g.ny) * g.cell)
    zs = [np.asarray(terrain.height)[::sx, ::sy]] + [np.asarray(tr.xyz)[:, 2] for tr in tracks]
    if seabed is not None:
        zs.append(np.asarray(seabed)[::sx, ::sy])
    zspan = float(max(np.nanmax(z) for z in zs) - min(np.nanmin(z) for z in zs))
    for k, tr in enumerate(tracks):
        xyz = drawn_points(tr.xyz, span, span / zspan if zspan > 0 else 0.0)
        ax.plot(
            _km(xyz[:, 0]),
            _km(xyz[:, 1]),
            xyz[:, 2],
            color=COLORS[k % len(COLORS)],
            lw=1.0,
            label=getattr(tr, "uav", "leader"),
            zorder=3 + k,
        )
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.get_major_formatter().set_useOffset(False)
    ax.set_xlabel("x (km)")
    ax.set_ylabel("y (km)")
    ax.set_zlabel("altitude (m)")
    ax.view_init(elev=35, azim=-60)
    ax.set_title(title or "path over terrain")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", fontsize=8)
    save_figure(fig, path_png, overwrite)


def _along(xyz: np.ndarray) -> np.ndarray:
    """Horizontal distance along a path, metres."""
    return geometry.arc_length(np.asarray(xyz)[:, :2])


def plot_profile(
    path_png: str | os.PathLike,
    terrain,
    leader: Path3D,
    *,
    min_agl_m: float | None = None,
    title: str = "",
    overwrite: bool = False,
) -> None:
    """Terrain, ideal and smooth heights along the path (paper Fig. 13).

    Parameters
    ----------
    path_png : path-like
    terrain : Terrain
        Ground height under the smooth path (bilinear).
    leader : Path3D
        ``xyz`` (smooth path) and ``ideal`` (the lifted zigzag), each against its own horizontal
        distance flown, km.
    min_agl_m : float, optional
        Draws terrain + min_agl_m dashed.
    """
    xyz = np.asarray(leader.xyz, dtype=np.float64)
    s = _along(xyz)
    ground = terrain.height_at(xyz[:, 0], xyz[:, 1])
    fig = new_figure((10.0, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    ax.fill_between(_km(s), ground, np.nanmin(ground) - 10.0, color="#c8b48c", label="terrain")
    if min_agl_m is not None:
        ax.plot(
            _km(s), ground + min_agl_m, color="#8c564b", ls="--", lw=0.8, label=f"terrain + {min_agl_m:g} m"
        )
    ideal = np.asarray(leader.ideal, dtype=np.float64)
    if len(ideal):
        ax.plot(_km(_along(ideal)), ideal[:, 2], color="#1f77b4", lw=0.8, label="ideal")
    ax.plot(_km(s), xyz[:, 2], color="#d62728", lw=1.2, label="smooth")
    ax.set_xlabel("distance along the path (km)")
    ax.set_ylabel("altitude (m)")
    ax.set_title(title or "height profile")
    ax.legend(loc="upper right", fontsize=8)
    save_figure(fig, path_png, overwrite)


def plot_distances(
    path_png: str | os.PathLike,
    formation: Formation,
    *,
    min_separation_m: float | None = None,
    title: str = "",
    overwrite: bool = False,
) -> None:
    """Distance between every pair of UAVs over time, with the minimum separation (Fig. 20).

    Tracks on different time bases are interpolated onto the first track's times.
    """
    tracks = list(formation.tracks)
    fig = new_figure((9.0, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    if tracks:
        t = np.asarray(tracks[0].t, dtype=np.float64)
        pos = [np.stack([np.interp(t, tr.t, tr.xyz[:, k]) for k in range(3)], axis=1) for tr in tracks]
        c = 0
        for a in range(len(tracks)):
            for b in range(a + 1, len(tracks)):
                d = np.linalg.norm(pos[a] - pos[b], axis=1)
                ax.plot(
                    *minmax(t, d),
                    color=COLORS[c % len(COLORS)],
                    lw=1.0,
                    label=f"{tracks[a].uav} – {tracks[b].uav}",
                )
                c += 1
    if min_separation_m is not None:
        ax.axhline(min_separation_m, color="k", ls="--", lw=1.0, label=f"minimum {min_separation_m:g} m")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("distance (m)")
    ax.set_ylim(bottom=0.0)
    ax.set_title(title or "distances between UAVs")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize=8)
    save_figure(fig, path_png, overwrite)


def plot_speeds(
    path_png: str | os.PathLike,
    formation: Formation,
    *,
    envelope=None,
    title: str = "",
    overwrite: bool = False,
) -> None:
    """Per UAV over time: relative speed (FM² gray level, Fig. 21), planned speed with its limits
    and vertical rate with the climb and descent limits."""
    fig = new_figure((9.0, 8.0))
    ax1 = fig.add_subplot(3, 1, 1)
    ax2 = fig.add_subplot(3, 1, 2, sharex=ax1)
    ax3 = fig.add_subplot(3, 1, 3, sharex=ax1)
    for k, tr in enumerate(formation.tracks):
        col = COLORS[k % len(COLORS)]
        ax1.plot(*minmax(tr.t, tr.rel_speed), color=col, lw=0.8, label=tr.uav)
        ax2.plot(*minmax(tr.t, tr.speed_mps), color=col, lw=0.8, label=tr.uav)
        ax3.plot(*minmax(tr.t, tr.vz_mps), color=col, lw=0.8, label=tr.uav)
    if envelope is not None:
        ax2.axhline(
            envelope.max_speed_mps, color="k", ls="--", lw=1.0, label=f"max {envelope.max_speed_mps:g} m/s"
        )
        if envelope.cruise_speed_mps < envelope.max_speed_mps:
            ax2.axhline(
                envelope.cruise_speed_mps,
                color="0.4",
                ls=":",
                lw=1.0,
                label=f"cruise {envelope.cruise_speed_mps:g} m/s",
            )
        if envelope.fixed_wing:
            ax2.axhline(
                envelope.min_speed_mps,
                color="k",
                ls="-.",
                lw=1.0,
                label=f"min {envelope.min_speed_mps:g} m/s",
            )
        ax3.axhline(
            envelope.max_climb_mps, color="k", ls="--", lw=1.0, label=f"climb {envelope.max_climb_mps:g} m/s"
        )
        ax3.axhline(
            -envelope.max_descent_mps,
            color="k",
            ls="-.",
            lw=1.0,
            label=f"descent {envelope.max_descent_mps:g} m/s",
        )
    ax1.set_ylabel("relative speed")
    ax1.set_ylim(0.0, 1.05)
    ax2.set_ylabel("planned speed (m/s)")
    ax2.set_ylim(bottom=0.0)
    ax3.set_ylabel("vertical rate (m/s)")
    ax3.set_xlabel("time (s)")
    ax1.set_title(title or "relative speed, planned speed and vertical rate")
    for ax in (ax1, ax2, ax3):
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="lower right", fontsize=7, ncol=2)
    save_figure(fig, path_png, overwrite)


def hours_minutes(seconds: float, _pos=None) -> str:
    """Seconds as ``h:mm`` (negative times keep their sign); a matplotlib tick formatter."""
    sign = "-" if seconds < 0 else ""
    m = round(abs(seconds) / 60.0)
    return f"{sign}{m // 60}:{m % 60:02d}"


def _time_step(span_s: float) -> float:
    """A round tick step (1 min ... 12 h) giving at most about 10 ticks over ``span_s``."""
    for step in (60, 120, 300, 600, 900, 1800, 3600, 7200, 10800, 21600, 43200):
        if span_s / step <= 10:
            return float(step)
    return 86400.0 * max(1.0, np.ceil(span_s / 86400.0 / 10))


def plot_pos_curve(
    path_png: str | os.PathLike,
    t,
    pos,
    *,
    sortie_bounds=None,
    t50_s: float | None = None,
    t90_s: float | None = None,
    poa: float | None = None,
    limit_definite=None,
    limit_stone=None,
    title: str = "",
    overwrite: bool = False,
) -> None:
    """Cumulative probability of success POS(t) against mission time (``pos_curve.png``).

    Parameters
    ----------
    path_png : path-like
    t : array_like, shape (m,), seconds since launch, increasing
    pos : array_like, shape (m,), POS (0..1) at ``t`` (:func:`fm2plan.core.detection.pos_curve`)
    sortie_bounds : array_like, shape (k,), seconds, optional
        Drawn as vertical dotted lines (battery changes).
    t50_s, t90_s : float, optional
        Times POS reaches 0.5 and 0.9 (None: not reached, no mark).
    poa : float, optional
        The zones' POA, drawn dashed.
    limit_definite, limit_stone : array_like, shape (m,), optional
        The best POS any plan with the same effort could reach by each time (definite-range and
        exponential-law limits, :mod:`fm2plan.coverage.limits`), drawn thin.
    title : str
    overwrite : bool

    Notes
    -----
    POS is drawn in percent as a step function (it only grows when a new cell is seen), with the
    final POS and the 50 %/90 % marks; the time axis is in h:mm.
    """
    from matplotlib.ticker import FuncFormatter, MultipleLocator

    t = np.asarray(t, dtype=np.float64).ravel()
    pos = np.asarray(pos, dtype=np.float64).ravel()
    if t.shape != pos.shape:
        raise ValueError(f"t {t.shape} and pos {pos.shape} differ in shape")
    fig = new_figure((9.0, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    ax.set_ylim(0.0, 105.0)
    if len(t):
        final = float(pos[-1])
        ax.plot(
            t,
            100.0 * pos,
            color=COLORS[1],
            lw=1.4,
            drawstyle="steps-post",
            label=f"POS (final {100.0 * final:.1f} %)",
        )
        ax.axhline(100.0 * final, color=COLORS[1], ls=":", lw=0.8)
        for lim, style, name in ((limit_definite, "-", "definite-range"), (limit_stone, "-.", "Stone")):
            if lim is not None and len(lim) == len(t):
                ax.plot(
                    t,
                    100.0 * np.asarray(lim, float),
                    color="0.45",
                    ls=style,
                    lw=0.9,
                    label=f"limit, same effort ({name})",
                )
        if poa is not None:
            ax.axhline(100.0 * poa, color="k", ls="--", lw=0.8, label=f"POA {100.0 * poa:.1f} %")
        marks = ((0.5, t50_s, COLORS[2]), (0.9, t90_s, COLORS[0]))
        for frac, tm, col in marks:
            if tm is None:
                continue
            y = 100.0 * frac
            ax.plot(
                [t[0], tm, tm],
                [y, y, 0.0],
                color=col,
                ls="--",
                lw=0.9,
                label=f"POS {100 * frac:.0f} % at {hours_minutes(tm)}",
            )
            ax.plot([tm], [y], "o", color=col, ms=4)
        span = float(t[-1] - t[0])
        ax.set_xlim(t[0], t[-1] if span > 0 else t[0] + 60.0)
        ax.xaxis.set_major_locator(MultipleLocator(_time_step(max(span, 60.0))))
    else:
        ax.text(0.5, 0.5, "no timed track", transform=ax.transAxes, ha="center", va="center")
    for k, b in enumerate(
        np.asarray(sortie_bounds if sortie_bounds is not None else [], dtype=np.float64).ravel()
    ):
        ax.axvline(b, color="0.4", ls=":", lw=1.0, label="sortie boundary" if k == 0 else None)
    ax.xaxis.set_major_formatter(FuncFormatter(hours_minutes))
    ax.set_xlabel("mission time (h:mm)")
    ax.set_ylabel("POS (%)")
    ax.grid(True, color="0.9", lw=0.6)
    ax.set_title(title or "probability of success over time")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="lower right", fontsize=8)
    save_figure(fig, path_png, overwrite)
