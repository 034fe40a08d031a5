"""PNG figures like the paper's: path over terrain in 3D (Fig. 12), height profile (Fig. 13),
inter-UAV distances (Fig. 20), relative and real speeds (Figs 21–22); and the probability of
success against mission time (POS(t), the SAR metric). The mission map (Fig. 9) is
:mod:`fm2plan.io.maps`, drawn with this module's figure, saving and thinning helpers.

Each figure is made by a ``*_figure`` function returning the
:class:`~matplotlib.figure.Figure` (tests read its artists back; those they look for carry a
``gid``), and written by its ``plot_*`` function. Every time axis is mission time in ``h:mm``
(:func:`time_axis`), long series are drawn as each time bin's median and range
(:func:`fm2plan.io.style.binned`), sortie boundaries as vertical lines (:func:`sortie_lines`).

Matplotlib is imported inside the functions (it is slow to import and not on the ``--help``
path). Figures are drawn on a bare :class:`matplotlib.figure.Figure` with the Agg canvas, which is
headless and leaves pyplot's global state (and any backend the caller chose) untouched; this is
the Agg backend without ``matplotlib.use``. Output is byte-for-byte reproducible: fixed size and
dpi, no ``Software`` metadata, no timestamps. Files are written through
:func:`fm2plan.io.staging.atomic_path`.

Plots are in the metric planning frame (x east, y north, km), the frame the planner works in.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from fm2plan.core import geometry
from fm2plan.core.model import (
    GROUND,
    LANDING,
    PHASES,
    RETURN,
    SURVEY,
    TAKEOFF,
    TRANSIT_OUT,
    Formation,
    Path3D,
)
from fm2plan.io.staging import atomic_path
from fm2plan.io.style import COLORS, binned

__all__ = [
    "DRAW_POINTS",
    "PROFILE_POINTS",
    "QUARTER_PIXELS",
    "distances_figure",
    "drawn_points",
    "hours_minutes",
    "ideal_on_track",
    "new_figure",
    "plot_3d",
    "plot_distances",
    "plot_pos_curve",
    "plot_profile",
    "plot_speeds",
    "pos_curve_figure",
    "profile_figure",
    "save_figure",
    "sortie_lines",
    "speeds_figure",
    "time_axis",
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


#: A profile of more samples than this is drawn from each bin's extremes (shared by its curves).
PROFILE_POINTS = 20000
_PROFILE_BINS = 2500

# the phases shaded on the profile (the survey is left clear)
_PHASE_SHADES = {
    TAKEOFF: "0.82",
    TRANSIT_OUT: "#cfe0f1",
    RETURN: "#f7dcc0",
    LANDING: "0.82",
    GROUND: "0.92",
}


def _profile_index(z: np.ndarray, ground: np.ndarray) -> np.ndarray:
    """The samples a long profile is drawn from, one index set for all its curves: each bin's
    first sample and the extremes of the flown altitude and of the ground in it, and the last
    sample (so the axis ends at the track's length)."""
    n = len(z)
    if n <= PROFILE_POINTS:
        return np.arange(n)
    edges = np.linspace(0, n, _PROFILE_BINS + 1).astype(int)
    starts = edges[:-1]
    keep = [starts, np.array([n - 1])]
    for v in (z, ground):
        w = np.where(np.isfinite(v), v, np.nan)
        # each bin's arg-extremes: the samples sorted by (bin, value), each bin's first
        b_of = np.repeat(np.arange(len(starts)), np.diff(edges))
        order = np.lexsort((np.nan_to_num(w, nan=np.inf), b_of))
        keep.append(order[starts])
        order = np.lexsort((-np.nan_to_num(w, nan=-np.inf), b_of))
        keep.append(order[starts])
    return np.unique(np.concatenate(keep))


def _runs(v: np.ndarray) -> list[tuple[int, int, int]]:
    """Runs of equal values: (value, first index, last index)."""
    v = np.asarray(v)
    if not len(v):
        return []
    cut = np.flatnonzero(v[1:] != v[:-1]) + 1
    a = np.concatenate([[0], cut])
    b = np.concatenate([cut - 1, [len(v) - 1]])
    return [(int(v[i]), int(i), int(j)) for i, j in zip(a, b)]


def ideal_on_track(xy: np.ndarray, ideal: np.ndarray, tol_m: float) -> np.ndarray:
    """The ideal path's altitude (the lifted zigzag: ground + height AGL under it) at each point
    of a flown track: that of the nearest ideal sample, NaN where none lies within ``tol_m``.

    The ideal's altitude is a function of its horizontal position only, so the nearest sample
    gives it where the track crosses the ideal path twice.
    """
    from scipy.spatial import cKDTree

    ideal = np.asarray(ideal, dtype=np.float64)
    if not len(ideal) or not len(xy):
        return np.full(len(xy), np.nan)
    d, j = cKDTree(ideal[:, :2]).query(np.asarray(xy, dtype=np.float64)[:, :2])
    return np.where(d <= tol_m, ideal[j, 2], np.nan)


def profile_figure(
    terrain,
    track=None,
    leader: Path3D | None = None,
    *,
    min_agl_m: float | None = None,
    ceiling_agl_m: float | None = None,
    tube_radius_m: float = 0.0,
    title: str = "",
):
    """Ground, flown altitude and the ideal altitude along the leader's track (paper Fig. 13),
    every curve against one axis: the horizontal distance flown along the track.

    Parameters
    ----------
    terrain : Terrain
        Ground height under the track (bilinear).
    track : Track, optional
        The leader's timed track (the CSV's rows); with ``phase`` (a mission from a launch
        site) the whole flight is drawn, take-off, transit, return and landing shaded and the
        sorties marked. Without it the smoothed ``leader`` path is the track.
    leader : Path3D, optional
        Its ``ideal`` (the lifted zigzag) is drawn on the track's axis where the track surveys:
        :func:`ideal_on_track` within ``tube_radius_m`` plus two cells.
    min_agl_m, ceiling_agl_m : float, optional
        The floor (ground + min AGL, dashed) and the airspace ceiling (ground + ceiling, dotted).
    tube_radius_m : float
    title : str
    """
    if track is not None:
        xyz = np.asarray(track.xyz, dtype=np.float64)
        phase = None if track.phase is None else np.asarray(track.phase)
        sortie = None if track.sortie is None else np.asarray(track.sortie)
    elif leader is not None:
        xyz = np.asarray(leader.xyz, dtype=np.float64)
        phase = sortie = None
    else:
        raise ValueError("a profile needs a track or a leader path")
    s = geometry.arc_length(xyz[:, :2]) if len(xyz) else np.zeros(0)
    ground = terrain.height_at(xyz[:, 0], xyz[:, 1])
    ideal = None
    if leader is not None and len(np.asarray(leader.ideal)):
        ideal = ideal_on_track(xyz, leader.ideal, tube_radius_m + 2.0 * terrain.grid.cell)
        if phase is not None:
            ideal = np.where(phase == SURVEY, ideal, np.nan)
    idx = _profile_index(xyz[:, 2], ground)
    x = _km(s[idx])
    fig = new_figure((10.0, 5.2))
    ax = fig.add_subplot(1, 1, 1)
    g = ground[idx]
    low = float(np.nanmin(g)) - 10.0 if len(g) and np.isfinite(g).any() else 0.0
    fill = ax.fill_between(x, g, low, color="#c8b48c", label="terrain", zorder=1)
    fill.set_gid("terrain")
    (a,) = ax.plot(x, g, color="#8c6d3f", lw=0.6, zorder=1.5)
    a.set_gid("ground")
    if min_agl_m is not None:
        (a,) = ax.plot(
            x, g + min_agl_m, color="#8c564b", ls="--", lw=0.8, label=f"floor: terrain + {min_agl_m:g} m"
        )
        a.set_gid("floor")
    if ceiling_agl_m is not None:
        (a,) = ax.plot(
            x, g + ceiling_agl_m, color="k", ls=":", lw=0.9, label=f"ceiling: terrain + {ceiling_agl_m:g} m"
        )
        a.set_gid("ceiling")
    if ideal is not None and np.isfinite(ideal).any():
        (a,) = ax.plot(
            x, ideal[idx], color="#1f77b4", lw=0.8, ls=(0, (4, 2)), label="ideal (lifted zigzag)", zorder=5
        )
        a.set_gid("ideal")
    (a,) = ax.plot(x, xyz[idx, 2], color="#d62728", lw=1.1, label="flown (leader)", zorder=4)
    a.set_gid("flown")
    if phase is not None and len(s):
        seen = set()
        for p, i, j in _runs(phase):
            if p not in _PHASE_SHADES or s[j] <= s[i]:
                continue
            name = PHASES[p] if PHASES[p] != "transit" else "transit out"
            ax.axvspan(
                s[i] / 1e3,
                s[j] / 1e3,
                color=_PHASE_SHADES[p],
                lw=0,
                zorder=0.5,
                label=name if name not in seen else None,
            )
            seen.add(name)
        if seen:
            ax.axvspan(0.0, 0.0, facecolor="white", edgecolor="0.6", lw=0.6, label="survey (unshaded)")
    n_sorties = 0
    if sortie is not None and len(s):
        runs = _runs(sortie)
        n_sorties = len(runs)
        for k, (num, i, _j) in enumerate(runs):
            if k:
                ln = ax.axvline(
                    s[i] / 1e3, color="0.3", ls="-.", lw=0.9, label="sortie start" if k == 1 else None
                )
                ln.set_gid(f"sortie {num}")
            ax.text(
                s[i] / 1e3,
                1.0,
                f" sortie {num}",
                transform=ax.get_xaxis_transform(),
                fontsize=7,
                va="top",
                ha="left",
                color="0.25",
            )
    if len(x):
        ax.set_xlim(0.0, max(float(x[-1]), 1e-3))
    ax.set_ylim(bottom=low)
    ax.set_xlabel("horizontal distance flown along the leader's track (km)")
    ax.set_ylabel("altitude (m)")
    what = (
        f"the leader's whole flight ({n_sorties} sortie{'s' if n_sorties != 1 else ''}: take-off, transit, "
        "survey, return, landing)"
        if phase is not None
        else "the leader's height along its track"
    )
    ax.set_title(f"{title}: {what}" if title else f"height profile: {what}", fontsize=10)
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=min(5, len(handles)), fontsize=7)
    return fig


def plot_profile(
    path_png: str | os.PathLike,
    terrain,
    leader: Path3D | None = None,
    *,
    track=None,
    min_agl_m: float | None = None,
    ceiling_agl_m: float | None = None,
    tube_radius_m: float = 0.0,
    title: str = "",
    overwrite: bool = False,
) -> None:
    """``profile.png``: :func:`profile_figure` written to ``path_png``."""
    fig = profile_figure(
        terrain,
        track,
        leader,
        min_agl_m=min_agl_m,
        ceiling_agl_m=ceiling_agl_m,
        tube_radius_m=tube_radius_m,
        title=title,
    )
    save_figure(fig, path_png, overwrite)


def time_axis(ax, t0: float, t1: float) -> None:
    """An axis of mission time in ``h:mm`` (:func:`hours_minutes`) with round steps
    (:func:`_time_step`), from ``t0`` to ``t1`` seconds."""
    from matplotlib.ticker import FuncFormatter, MultipleLocator

    span = float(t1 - t0)
    ax.set_xlim(t0, t1 if span > 0 else t0 + 60.0)
    ax.xaxis.set_major_locator(MultipleLocator(_time_step(max(span, 60.0))))
    ax.xaxis.set_major_formatter(FuncFormatter(hours_minutes))
    ax.set_xlabel("mission time (h:mm)")


def sortie_lines(ax, bounds, *, label: bool = True) -> None:
    """Vertical dotted lines at the sortie boundaries (seconds), the first one labelled."""
    for k, b in enumerate(np.asarray(bounds if bounds is not None else [], dtype=np.float64).ravel()):
        ln = ax.axvline(
            b, color="0.4", ls=":", lw=1.0, label="sortie boundary" if (k == 0 and label) else None
        )
        ln.set_gid("sortie boundary")


_BAND_BINS = 400  # time bins of the speed and distance figures (a bin: ~2 pixels)


def _band(ax, t, y, color, label, gid: str) -> None:
    """Each time bin's minimum to maximum (filled) and its median (a line)."""
    tc, lo, med, hi = binned(t, y, _BAND_BINS)
    band = ax.fill_between(tc, lo, hi, color=color, alpha=0.25, lw=0)
    band.set_gid(f"range {gid}")
    (ln,) = ax.plot(tc, med, color=color, lw=0.9, label=label)
    ln.set_gid(f"median {gid}")


def _series_span(tracks) -> tuple[float, float]:
    ts = [np.asarray(tr.t, dtype=np.float64) for tr in tracks if len(tr.t)]
    if not ts:
        return 0.0, 60.0
    return min(float(t[0]) for t in ts), max(float(t[-1]) for t in ts)


def distances_figure(
    formation: Formation,
    *,
    min_separation_m: float | None = None,
    bounds=None,
    title: str = "",
):
    """Distance between every pair of UAVs over mission time (Fig. 20): per time bin its range
    (filled) and median (line), the minimum separation, the sortie boundaries; time in h:mm.

    Tracks on different time bases are interpolated onto the first track's times.
    """
    tracks = list(formation.tracks)
    fig = new_figure((10.0, 4.5))
    ax = fig.add_subplot(1, 1, 1)
    if len(tracks) > 1:
        # positions are linear between samples: the distances are evaluated at every sample of
        # the first track and on a regular grid (a wait on the ground is sampled at its ends)
        t = np.asarray(tracks[0].t, dtype=np.float64)
        t = np.union1d(t, np.linspace(t[0], t[-1], 4 * _BAND_BINS)) if len(t) > 1 else t
        pos = [np.stack([np.interp(t, tr.t, tr.xyz[:, k]) for k in range(3)], axis=1) for tr in tracks]
        c = 0
        for a in range(len(tracks)):
            for b in range(a + 1, len(tracks)):
                d = np.linalg.norm(pos[a] - pos[b], axis=1)
                name = f"{tracks[a].uav} – {tracks[b].uav}"
                _band(ax, t, d, COLORS[c % len(COLORS)], name, name)
                c += 1
    else:
        ax.text(0.5, 0.5, "one UAV: no distances", transform=ax.transAxes, ha="center", va="center")
    if min_separation_m is not None:
        ax.axhline(min_separation_m, color="k", ls="--", lw=1.0, label=f"minimum {min_separation_m:g} m")
    sortie_lines(ax, bounds)
    time_axis(ax, *_series_span(tracks))
    ax.set_ylabel("distance (m)")
    ax.set_ylim(bottom=0.0)
    what = "distances between UAVs (median per time bin, range shaded)"
    ax.set_title(f"{title}: {what}" if title else what, fontsize=10)
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncol=min(5, len(handles)), fontsize=7)
    return fig


def plot_distances(
    path_png: str | os.PathLike,
    formation: Formation,
    *,
    min_separation_m: float | None = None,
    bounds=None,
    title: str = "",
    overwrite: bool = False,
) -> None:
    """``distances.png``: :func:`distances_figure` written to ``path_png``."""
    fig = distances_figure(formation, min_separation_m=min_separation_m, bounds=bounds, title=title)
    save_figure(fig, path_png, overwrite)


def speeds_figure(formation: Formation, *, envelope=None, bounds=None, title: str = ""):
    """Per UAV over mission time: relative speed (FM² gray level, Fig. 21), planned speed with
    its limits and vertical rate with the climb and descent limits; per time bin the range
    (filled) and the median (line), the sortie boundaries; time in h:mm."""
    fig = new_figure((10.0, 8.0))
    ax1 = fig.add_subplot(3, 1, 1)
    ax2 = fig.add_subplot(3, 1, 2, sharex=ax1)
    ax3 = fig.add_subplot(3, 1, 3, sharex=ax1)
    for k, tr in enumerate(formation.tracks):
        col = COLORS[k % len(COLORS)]
        _band(ax1, tr.t, tr.rel_speed, col, tr.uav, f"rel_speed {tr.uav}")
        _band(ax2, tr.t, tr.speed_mps, col, tr.uav, f"speed_mps {tr.uav}")
        _band(ax3, tr.t, tr.vz_mps, col, tr.uav, f"vz_mps {tr.uav}")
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
    for ax in (ax1, ax2, ax3):
        sortie_lines(ax, bounds, label=ax is ax1)
    time_axis(ax3, *_series_span(formation.tracks))
    ax1.set_ylabel("relative speed")
    ax1.set_ylim(0.0, 1.05)
    ax2.set_ylabel("planned speed (m/s)")
    ax2.set_ylim(bottom=0.0)
    ax3.set_ylabel("vertical rate (m/s)")
    what = "relative speed, planned speed and vertical rate (median per time bin, range shaded)"
    ax1.set_title(f"{title}: {what}" if title else what, fontsize=10)
    for ax in (ax1, ax2, ax3):
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    return fig


def plot_speeds(
    path_png: str | os.PathLike,
    formation: Formation,
    *,
    envelope=None,
    bounds=None,
    title: str = "",
    overwrite: bool = False,
) -> None:
    """``speeds.png``: :func:`speeds_figure` written to ``path_png``."""
    save_figure(speeds_figure(formation, envelope=envelope, bounds=bounds, title=title), path_png, overwrite)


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


def pos_curve_figure(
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
):
    """Cumulative probability of success POS(t) against mission time (``pos_curve.png``), as
    a :class:`~matplotlib.figure.Figure`.

    Parameters
    ----------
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

    Notes
    -----
    POS is drawn in percent as a step function (it only grows when a new cell is seen), with the
    final POS and the 50 %/90 % marks; the time axis is in h:mm.
    """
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
        time_axis(ax, float(t[0]), float(t[-1]))
    else:
        ax.text(0.5, 0.5, "no timed track", transform=ax.transAxes, ha="center", va="center")
        time_axis(ax, 0.0, 60.0)
    sortie_lines(ax, sortie_bounds)
    ax.set_ylabel("POS (%)")
    ax.grid(True, color="0.9", lw=0.6)
    ax.set_title(title or "probability of success over time")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="lower right", fontsize=8)
    return fig


def plot_pos_curve(
    path_png: str | os.PathLike,
    t,
    pos,
    *,
    overwrite: bool = False,
    **kw,
) -> None:
    """``pos_curve.png``: :func:`pos_curve_figure` (same keywords) written to ``path_png``."""
    save_figure(pos_curve_figure(t, pos, **kw), path_png, overwrite)
