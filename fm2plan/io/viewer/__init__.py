"""``mission.html``: one self-contained page to brief a crew on a run (``fm2plan view``).

The page is built from a run's output folder alone, so a folder copied from another machine
can be viewed too:

=============== ===================================================================== ======
file            what the viewer takes from it                                         needed
=============== ===================================================================== ======
report.json     ``crs``, the UAVs in order, ``envelope``, ``limits``, ``pos_curve``   yes
<uav>.csv       every row: time, x/y, altitude, height over the surface, speeds; the  yes
                ``sortie`` and ``phase`` columns when they are there
mission.geojson zones, medial axes, zigzag, no-fly zones, obstacles, sectors, teams   no
viewer.npz      the surface and the probability, downsampled (:func:`surface_grid`)   no
=============== ===================================================================== ======

``viewer.npz`` is written by ``run`` with the ``html`` format: the DEM is not in the output
folder, and the page needs only a coarse copy of it. It holds ``x_m`` (nx,) and ``y_m`` (ny,)
(cell centres in the planning CRS, metres), ``height_m`` (nx, ny) (the surface, metres in the
DEM's datum), ``prob`` (nx, ny) (the probability mass of each coarse cell) and ``crs``; numpy
reads it (``np.load``), no pickle. Without it the page has no surface and no probability map.

The page embeds plotly.js (no CDN, no server: it opens from ``file://`` offline) and a small
script of its own that links the panels: a 3D view (surface, zones, medial axes, zigzag,
tracks), a map (probability, zones, tracks), a time slider with a play button moving every
UAV's marker, a readout of each UAV at that time, a legend toggling UAVs, teams, sorties and
layers in every panel at once, and time panels sharing one time axis (altitude, height over
the surface, distances between UAVs, speed, vertical rate, POS). Its size does not grow with
the mission's length: tracks are thinned (:func:`thin_track`), series drawn as per-bin minima
and maxima, the slider has at most :data:`ANIM_STEPS` positions and the surface at most
:data:`MAX_SURFACE` nodes a side. Same folder, same page bytes.

``run`` makes the page from what it writes (:func:`run_folder`: the report's text, the numbers
the CSVs hold as a reader parses them, the features), the same :class:`RunFolder` as
:func:`read_run` of the folder, without reading it back.

plotly is imported inside :func:`mission_html` only (for its plotly.js bundle).

The package: :mod:`~fm2plan.io.viewer.folder` reads the folder, :mod:`~fm2plan.io.viewer.page`
builds the page, :mod:`~fm2plan.io.viewer.writer` writes it for ``run`` (the ``html`` format),
``static/`` holds the page's template, style and script; the track thinning is
:mod:`fm2plan.io.thinning`, shared with the PNG figures.
"""

from fm2plan.io.thinning import TRACK_POINTS, thin_track
from fm2plan.io.viewer.folder import (
    HTML_FILE,
    MAX_SURFACE,
    SURFACE_FILE,
    RunFolder,
    Surface,
    TrackTable,
    load_surface,
    read_run,
    run_folder,
    save_surface,
    surface_grid,
)
from fm2plan.io.viewer.page import ANIM_STEPS, mission_html, page_data
from fm2plan.io.viewer.writer import write_page

__all__ = [
    "ANIM_STEPS",
    "HTML_FILE",
    "MAX_SURFACE",
    "SURFACE_FILE",
    "TRACK_POINTS",
    "RunFolder",
    "Surface",
    "TrackTable",
    "load_surface",
    "mission_html",
    "page_data",
    "read_run",
    "run_folder",
    "save_surface",
    "surface_grid",
    "thin_track",
    "write_page",
]
