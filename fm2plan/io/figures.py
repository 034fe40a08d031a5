"""The PNG figures of a run (:data:`fm2plan.io.outputs.PLOTS`), drawn beside the other outputs.

Drawing is GIL-bound Python, and a cold process spends about as long importing matplotlib,
loading its fonts and making its first draws as it then spends drawing: so ``fm2plan run``
starts a worker process (:func:`start`, forked) before it plans, which imports and warms
matplotlib on the otherwise idle second core. When the plan is ready the parent sends it only
what the figures read (:func:`figure_data`: tracks, terrain heights, probability, zones)
through a pipe, arrays out of band (pickle protocol 5, no copy in the parent), with the staging
folder to write them in, then the POS curve once it is computed (the other figures are drawn
meanwhile); the worker writes the PNGs there and answers with None or one line of error. A
pipeline that fails (or is interrupted) closes the worker: it exits without a word and leaves no
file. Without a worker the figures are drawn in a process forked when the plan is ready (cold),
and without ``fork`` in this process. A big plan (:data:`BESIDE_MAX_BYTES`) is drawn in this
process after the other files, the worker closed first: slower by the drawing's time, but one
process's memory instead of two.

This module imports the standard library only; matplotlib is imported by the drawing.
"""

from __future__ import annotations

import os
import pickle
import signal
from dataclasses import replace
from pathlib import Path

from fm2plan.errors import OutputError

__all__ = [
    "BESIDE_MAX_BYTES",
    "FigureWorker",
    "data_bytes",
    "draw",
    "figure_data",
    "fork_draw",
    "sites_of",
    "start",
]

# A plan whose figures read more than this is drawn in the planning process itself, after its
# other files (one process, its memory bounded): a worker beside it would hold a copy of it all
# while this process peaks writing the rest (mh370_fine: 90 MB of figure data; the worker grew
# to 300 MB beside a 550 MB parent). The demo (7 MB) and MH370 (20 MB) are drawn beside.
BESIDE_MAX_BYTES = 50_000_000


def _no_curve(curve: dict | None) -> dict:
    return curve or {"t_s": [], "pos": [], "t50_s": None, "t90_s": None}


def data_bytes(result) -> int:
    """Bytes of the arrays :func:`figure_data` would hold: the tracks' columns drawn (and the
    leader's phase and sortie columns), the leader's samples and the two rasters (heights,
    probability)."""
    tracks = result.formation.tracks
    n = sum(len(tr.t) for tr in tracks)
    lead = tracks[0] if tracks else None
    cols = 0
    if lead is not None:
        cols = sum(a.nbytes for a in (lead.phase, lead.sortie) if a is not None)
    leader = result.leader
    cells = result.inputs.terrain.grid.nx * result.inputs.terrain.grid.ny
    return 8 * (7 * n + (0 if leader is None else 3 * len(leader.xyz)) + 2 * cells) + cols


def sites_of(mission, terrain) -> dict:
    """The mission's launch and landing sites in the planning frame, metres (empty without a
    launch site; the landing is the launch site unless ``landing.at`` is given)."""
    import numpy as np

    launch = getattr(mission, "launch", None)
    if launch is None or getattr(launch, "at", None) is None:
        return {}

    def xy(at):
        x, y = terrain.from_lonlat(*at)
        return np.array([float(x[0]), float(y[0])])

    out = {"launch": xy(launch.at)}
    landing = getattr(mission, "landing", None)
    at = getattr(landing, "at", None) if landing is not None else None
    out["landing"] = xy(at) if at is not None else out["launch"]
    return out


def figure_data(mission, result, curve: dict | None, bounds) -> dict:
    """What :func:`draw` needs of a planned mission, and nothing else (the tracks without the
    columns the figures do not read, the leader's with its phases and sorties for the profile;
    the zones without their label grid).

    Parameters
    ----------
    mission : Mission
    result : pipeline.Result
    curve : dict or None
        The report's ``pos_curve`` section (:func:`fm2plan.io.report.pos_curve_summary`);
        None without a timed track (or when it is sent later: :meth:`FigureWorker.submit`).
    bounds : list of float or None
        Sortie boundary times, seconds.
    """
    import numpy as np

    terrain = result.inputs.terrain
    form = result.formation
    empty = np.zeros(0)
    tracks = [
        replace(tr, agl=empty) if k == 0 else replace(tr, agl=empty, phase=None, sortie=None)
        for k, tr in enumerate(form.tracks)
    ]
    leader = result.leader
    airspace = getattr(result.inputs, "airspace", None)
    return {
        "title": mission.name,
        "terrain": replace(terrain, height_lo=None, height_hi=None),
        "prob": np.ascontiguousarray(result.prob),
        "zones": replace(result.zones, labels=np.zeros((0, 0), np.int32)),
        "zigzag": result.zigzag,
        "formation": replace(form, tracks=tracks, slot_error_m={}, sorties=[]),
        "leader": replace(leader, agl=empty) if leader is not None else None,
        "airspace": airspace,
        "sites": sites_of(mission, terrain),
        "min_agl_m": mission.flight.min_agl_m,
        "ceiling_agl_m": getattr(airspace, "ceiling_agl_m", None),
        "tube_radius_m": float(mission.smoothing.tube_radius_m),
        "min_separation_m": mission.formation.min_separation_m,
        "envelope": mission.envelope,
        "poa": float(result.prob[result.zones.labels > 0].sum()),
        "curve": curve,
        "bounds": bounds,
    }


def draw(data: dict, stage: Path, curve=None) -> None:
    """The figures of :func:`figure_data` into the folder ``stage`` (:data:`PLOTS` names);
    ``curve`` (a callable giving the POS curve section, e.g. waiting for it) replaces
    ``data["curve"]``, asked for only when the other figures are drawn."""
    from fm2plan.io import maps, plots

    stage = Path(stage)
    terrain, form, leader, title = data["terrain"], data["formation"], data["leader"], data["title"]
    maps.plot_mission(
        stage / "mission.png",
        terrain,
        data["prob"],
        data["zones"],
        data["zigzag"],
        form,
        leader=leader,
        airspace=data.get("airspace"),
        sites=data.get("sites"),
        title=title,
    )
    plots.plot_3d(stage / "terrain_3d.png", terrain, form, leader=leader, title=title)
    plots.plot_profile(
        stage / "profile.png",
        terrain,
        leader,
        track=form.tracks[0] if form.tracks else None,
        min_agl_m=data["min_agl_m"],
        ceiling_agl_m=data.get("ceiling_agl_m"),
        tube_radius_m=data.get("tube_radius_m", 0.0),
        title=title,
    )
    bounds = data["bounds"]
    plots.plot_distances(
        stage / "distances.png", form, min_separation_m=data["min_separation_m"], bounds=bounds, title=title
    )
    plots.plot_speeds(stage / "speeds.png", form, envelope=data["envelope"], bounds=bounds, title=title)
    curve = _no_curve(curve() if curve is not None else data["curve"])
    plots.plot_pos_curve(
        stage / "pos_curve.png",
        curve["t_s"],
        curve["pos"],
        t50_s=curve["t50_s"],
        t90_s=curve["t90_s"],
        poa=data["poa"],
        limit_definite=curve.get("limit_definite"),
        limit_stone=curve.get("limit_stone"),
        title=title,
        sortie_bounds=data["bounds"],
    )


def _warm_up() -> None:
    """Import matplotlib and make one small figure of each kind (fonts, text layout, the 3D
    axes, the PNG encoder): what a cold process pays on its first figures."""
    import io

    import mpl_toolkits.mplot3d  # noqa: F401  (the 3d projection)
    import numpy as np

    from fm2plan.io import plots

    fig = plots.new_figure((2.0, 1.5))
    ax = fig.add_subplot(1, 2, 1)
    ax.plot(np.arange(3.0), np.arange(3.0), label="x")
    ax.set_title("warm-up")
    ax.set_xlabel("x (km)")
    ax.legend(loc="upper right", fontsize=8)
    ax3 = fig.add_subplot(1, 2, 2, projection="3d", computed_zorder=False)
    X, Y = np.meshgrid(np.arange(3.0), np.arange(3.0))
    ax3.plot_surface(X, Y, X * Y, cmap="terrain", linewidth=0, antialiased=False)
    fig.savefig(io.BytesIO(), format="png", dpi=plots.DPI, metadata={"Software": None})


# ---------------------------------------------------------------------------------------------
# the worker process


def _one_line(e: BaseException) -> str:
    return " ".join(f"{type(e).__name__}: {e}".split())


def _send(conn, obj) -> None:
    """``obj`` through ``conn``: its pickle (protocol 5), then each array's bytes as they are."""
    buffers: list = []
    head = pickle.dumps(obj, protocol=5, buffer_callback=buffers.append)
    conn.send((len(buffers), head))
    for b in buffers:
        conn.send_bytes(b.raw())


def _recv(conn):
    n, head = conn.recv()
    return pickle.loads(head, buffers=[conn.recv_bytes() for _ in range(n)])


def _serve(conn, parent_end) -> None:
    """The worker: warm up, then draw each job ``(data, stage, curve_later)`` (then the POS
    curve) and answer None or one line of error; exit on a None job or when the parent is
    gone."""
    parent_end.close()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles ^C and closes us
    try:
        try:
            _warm_up()
            warm = None
        except Exception as e:  # noqa: BLE001 - reported with the first job
            warm = _one_line(e)
        while True:
            job = _recv(conn)
            if job is None:
                break
            data, stage, later = job
            pending = [later]  # the POS curve still to come through the pipe

            def curve():
                pending[0] = False
                return conn.recv()

            try:
                if warm is not None:
                    raise RuntimeError(warm)
                draw(data, stage, curve if later else None)
                conn.send(None)
            except Exception as e:  # noqa: BLE001 - reported to the parent in one line
                if pending[0]:
                    conn.recv()  # the curve the parent sends all the same
                conn.send(_one_line(e))
            del data, job
    except (EOFError, OSError, KeyboardInterrupt):
        pass  # the parent is gone or closed us: nothing to say
    finally:
        conn.close()
        os._exit(0)


class FigureWorker:
    """A warm drawing process (:func:`start`): :meth:`submit` the figures of a plan, :meth:`wait`
    for them, :meth:`close` it (always, also when planning failed)."""

    def __init__(self, proc, conn):
        self._proc = proc
        self._conn = conn
        self._busy = False

    @property
    def process(self):
        """The worker process (:class:`multiprocessing.Process`); None once closed."""
        return self._proc

    def abandon(self):
        """Close this end of the pipe and forget the worker without stopping it, as when this
        process dies: the worker sees its pipe closed and exits by itself. Returns its process
        (to join); :meth:`close` does nothing afterwards."""
        proc, self._proc = self._proc, None
        self._conn.close()
        return proc

    def submit(self, data: dict, stage: Path, *, curve_later: bool = False) -> None:
        """Send the figures' data (:func:`figure_data`) and the folder to write them in; with
        ``curve_later`` the POS curve follows (:meth:`send_curve`): the other figures are drawn
        meanwhile."""
        try:
            _send(self._conn, (data, str(stage), bool(curve_later)))
        except (OSError, ValueError) as e:
            raise OutputError(f"drawing the figures failed: the worker is gone ({e})", "png") from None
        self._busy = True

    def send_curve(self, curve: dict | None) -> None:
        """The POS curve section of a job submitted with ``curve_later``."""
        try:
            self._conn.send(curve)
        except (OSError, ValueError) as e:
            raise OutputError(f"drawing the figures failed: the worker is gone ({e})", "png") from None

    def wait(self) -> None:
        """Wait for the submitted figures; raises :class:`OutputError` with the worker's
        error."""
        if not self._busy:
            return
        self._busy = False
        try:
            err = self._conn.recv()
        except (EOFError, OSError):
            code = self._proc.exitcode
            err = f"the worker exited ({code if code is not None else 'no answer'})"
        if err is not None:
            raise OutputError(f"drawing the figures failed: {err}", "png")

    def close(self) -> None:
        """Stop the worker (at once when it is still drawing: its folder is going away) and
        reap it."""
        proc, conn = self._proc, self._conn
        if proc is None:
            return
        self._proc = None
        if self._busy and proc.is_alive():
            proc.terminate()
        elif proc.is_alive():
            try:
                conn.send((0, pickle.dumps(None)))
            except (OSError, ValueError):
                pass
        conn.close()
        proc.join(timeout=0.5)
        if proc.is_alive():  # still warming up (it writes nothing then)
            proc.terminate()
            proc.join(timeout=5.0)
        if proc.is_alive():
            proc.kill()
            proc.join()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _draw_once(conn, parent_end, data: dict, stage: str) -> None:
    """A process forked with the figures' data: draw them, answer, exit."""
    parent_end.close()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        try:
            draw(data, stage)
            conn.send(None)
        except Exception as e:  # noqa: BLE001 - reported to the parent in one line
            conn.send(_one_line(e))
    except (OSError, KeyboardInterrupt):
        pass
    finally:
        conn.close()
        os._exit(0)


def fork_draw(data: dict, stage: Path) -> FigureWorker | None:
    """Draw the figures in a process forked now (it has the data already: nothing is sent);
    returns its handle to :meth:`FigureWorker.wait` on, or None after drawing them here where
    fork is not available."""
    import multiprocessing as mp

    if "fork" not in mp.get_all_start_methods():
        draw(data, stage)
        return None
    ctx = mp.get_context("fork")
    try:
        here, there = ctx.Pipe(duplex=True)
        proc = ctx.Process(
            target=_draw_once, args=(there, here, data, str(stage)), daemon=True, name="fm2plan-figures"
        )
        proc.start()
    except OSError:  # no process to spare
        draw(data, stage)
        return None
    there.close()
    w = FigureWorker(proc, here)
    w._busy = True
    return w


def start() -> FigureWorker | None:
    """Fork the drawing worker (it warms matplotlib at once); None where fork is unavailable."""
    import multiprocessing as mp

    if "fork" not in mp.get_all_start_methods():
        return None
    ctx = mp.get_context("fork")
    try:
        here, there = ctx.Pipe(duplex=True)
        proc = ctx.Process(target=_serve, args=(there, here), daemon=True, name="fm2plan-figures")
        proc.start()
    except OSError:  # no process to spare: the figures are drawn later
        return None
    there.close()
    return FigureWorker(proc, here)
