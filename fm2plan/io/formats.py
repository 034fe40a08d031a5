"""The output formats of ``fm2plan run``: one table, :data:`REGISTRY`, naming for each format a
mission may list (``output.formats``) the files it writes and the function that writes them.

Adding a format is one writer module plus one line in :data:`REGISTRY`, and its name in
:data:`fm2plan.mission.FORMATS` (the schema the mission is validated against; the mission layer
must not import this one, so the names are kept there too, and a test checks that both agree).

A format's ``scope`` says when :func:`fm2plan.io.outputs.write_outputs` calls its writer, and
with what (``job`` is a :class:`Job`):

=========== ================================================= =================================
scope       when                                              the writer's call
=========== ================================================= =================================
features    once, with the mission's feature collection       ``writer(job, fc)``
            (built once for every format with ``features``)
track       once per UAV track, in a thread beside the report ``writer(job, track)``
flight_plan once per UAV and sortie, after the one thinning   ``writer(job, track, stem,
            of its waypoints these formats share              indices, extra)``
search      once, with the plan's search outcome              ``writer(job, search)``
            (:class:`fm2plan.coverage.outcome.SearchResult`)
page        once, after ``report.json``                       ``writer(job, report_text,
                                                              features)``
figures     in another process (:mod:`fm2plan.io.figures`)   ``writer(data, stage)``
=========== ================================================= =================================

A format's ``files`` are names or templates: ``{uav}`` is replaced by each UAV's name
(:func:`fm2plan.io.outputs.uav_names`), ``{stem}`` by each of its flight-plan stems
(:func:`sortie_plan_names`). Writers are named ``"module:function"`` and imported when first
used: this module imports no writer, so that reading the table (``fm2plan run --help``, the
pre-flight checks) loads neither numba nor matplotlib.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = [
    "BY_NAME",
    "PLOTS",
    "REGISTRY",
    "REPORT_FILE",
    "SCOPES",
    "Format",
    "Job",
    "chosen",
    "planned_files",
    "sortie_plan_names",
]

PLOTS = ("mission.png", "terrain_3d.png", "profile.png", "distances.png", "speeds.png", "pos_curve.png")
REPORT_FILE = "report.json"  # written by every run, whatever the formats
SCOPES = ("features", "track", "flight_plan", "search", "page", "figures")


@dataclass(frozen=True)
class Format:
    """One output format: its name in the mission, the files it writes, when and by what.

    Parameters
    ----------
    name : str
        The name a mission lists in ``output.formats``.
    files : tuple of str
        File names, or templates with ``{uav}`` or ``{stem}`` (module notes).
    scope : str
        One of :data:`SCOPES`: when the writer is called, and with what (module notes).
    writer : str
        ``"module:function"``, imported by :meth:`load`.
    features : bool
        The writer reads the mission's feature collection (it is built when any chosen
        format does).
    """

    name: str
    files: tuple[str, ...]
    scope: str
    writer: str
    features: bool = False

    @property
    def per_uav(self) -> bool:
        """Whether the format writes files per UAV (``{uav}`` or ``{stem}`` templates)."""
        return any("{uav}" in f or "{stem}" in f for f in self.files)

    def file_names(self, uav: str | None = None, n_sorties: int = 1) -> list[str]:
        """The names of the files written (of ``uav``, for a per-UAV format)."""
        out = []
        for f in self.files:
            if "{stem}" in f:
                out += [f.format(stem=s) for s in sortie_plan_names(uav, n_sorties)]
            elif "{uav}" in f:
                out.append(f.format(uav=uav))
            else:
                out.append(f)
        return out

    def load(self) -> Callable:
        """The writer function (its module imported now)."""
        module, _, name = self.writer.partition(":")
        return getattr(importlib.import_module(module), name)


REGISTRY: tuple[Format, ...] = (
    Format(
        "geojson", ("mission.geojson",), "features", "fm2plan.io.geojson:write_mission_file", features=True
    ),
    Format("kml", ("mission.kml",), "features", "fm2plan.io.kml:write_mission_kml", features=True),
    Format("csv", ("{uav}.csv",), "track", "fm2plan.io.tables:write_track_csv"),
    Format("gpx", ("{uav}.gpx",), "track", "fm2plan.io.flightplans:write_track_gpx"),
    Format("plan", ("{stem}.plan",), "flight_plan", "fm2plan.io.flightplans:write_qgc_plan"),
    Format("waypoints", ("{stem}.waypoints",), "flight_plan", "fm2plan.io.flightplans:write_qgc_wpl"),
    Format("wpml", ("{stem}.kmz",), "flight_plan", "fm2plan.io.wpml:write_wpml_kmz"),
    Format("posterior", ("posterior.tif",), "search", "fm2plan.io.rasters:write_posterior"),
    Format("png", PLOTS, "figures", "fm2plan.io.figures:draw"),
    Format("html", ("mission.html", "viewer.npz"), "page", "fm2plan.io.viewer:write_page", features=True),
)
BY_NAME = {f.name: f for f in REGISTRY}


def chosen(formats: Iterable[str], scope: str | None = None) -> list[Format]:
    """The registry's formats named in ``formats`` (of one ``scope``), in the registry's order
    (the order their files are written in)."""
    names = set(formats)
    return [f for f in REGISTRY if f.name in names and (scope is None or f.scope == scope)]


def sortie_plan_names(uav: str, n_sorties: int) -> list[str]:
    """Flight-plan stems of one UAV: ``<uav>`` for one flight, ``<uav>-sortie<k>`` for more."""
    if n_sorties <= 1:
        return [uav]
    return [f"{uav}-sortie{k}" for k in range(1, n_sorties + 1)]


def planned_files(formats: Iterable[str], uavs: Sequence[str], n_sorties: int = 1) -> list[str]:
    """Every file the chosen ``formats`` write, then ``report.json``.

    The files come in the registry's order, the per-UAV formats' files gathered UAV by UAV
    where the first of them stands: ``mission.geojson``, ``leader.csv``, ``leader.gpx``,
    ``leader.plan``, ..., ``follower-1.csv``, ..., the figures, the page, the report.
    """
    fmts = chosen(formats)
    names: list[str] = []
    uav_block = True
    for f in fmts:
        if not f.per_uav:
            names += f.file_names()
        elif uav_block:
            uav_block = False
            for uav in uavs:
                for g in fmts:
                    if g.per_uav:
                        names += g.file_names(uav, n_sorties)
    names.append(REPORT_FILE)
    return names


@dataclass
class Job:
    """What a writer is given: the run, the staging folder its files go into, and the terrain
    converting points to lon/lat (:class:`fm2plan.io.outputs.LonLatOnce`, shared by the
    writers, so that each track is converted once).

    Parameters
    ----------
    mission : fm2plan.mission.Mission
    result : fm2plan.plan.team.Result
    stage : Path
        The staging folder (:func:`fm2plan.io.staging.staged_folder`).
    terrain : fm2plan.io.outputs.LonLatOnce
    search : fm2plan.coverage.outcome.SearchResult, optional
        The plan's search (POD, posterior), for the writers that show it.
    """

    mission: Any
    result: Any
    stage: Path
    terrain: Any
    search: Any = None

    def put(self, name: str, *pieces) -> None:
        """Write the file ``name`` of pieces: str (UTF-8) or ASCII bytes (uint8 arrays)."""
        try:
            with open(self.stage / name, "wb") as f:
                for p in pieces:
                    f.write(p.encode("utf-8") if isinstance(p, str) else memoryview(p))
        except OSError as e:  # a full disk: the file named in the one line
            if e.filename is None:
                e.filename = str(self.stage / name)
            raise
