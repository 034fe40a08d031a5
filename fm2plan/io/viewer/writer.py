"""The ``html`` format's writer (:mod:`fm2plan.io.formats`): ``viewer.npz`` and ``mission.html``
made from what ``run`` writes, not read back (:func:`~fm2plan.io.viewer.folder.run_folder`)."""

from __future__ import annotations

from fm2plan.io.viewer.folder import HTML_FILE, SURFACE_FILE, run_folder, save_surface, surface_grid
from fm2plan.io.viewer.page import mission_html

__all__ = ["write_page"]


def write_page(job, report_text: str, features: list[dict] | None) -> None:
    """The coarse surface and the page into the job's staging folder.

    Parameters
    ----------
    job : fm2plan.io.formats.Job
    report_text : str
        ``report.json`` as written.
    features : list of dict or None
        The mission's features as the viewer reads them (trajectories with their properties
        only); None without them.
    """
    from fm2plan.io import tables

    terrain = job.result.inputs.terrain
    search = getattr(job, "search", None)
    surface = surface_grid(terrain, job.result.prob, pod=None if search is None else search.pod)
    save_surface(job.stage / SURFACE_FILE, surface)
    tabled = {tr.uav: tables.csv_values(tr) for tr in job.result.formation.tracks}
    run = run_folder(job.stage, report_text, tabled, features, surface)
    del tabled, features
    job.put(HTML_FILE, mission_html(run))
