"""What the cliffs higher than the band cut off from the search, told to the user.

Under a ceiling the band's walls (:mod:`fm2plan.flight.band`) split the ground into pieces; the
zones on pieces no legal route joins to the searched one are not searchable
(:func:`fm2plan.plan.team.skeleton_stage`). :func:`warn_beyond_cliffs` warns where they are, with
their POA and the ceiling that would join each; :func:`cut_off` is the refusal when nothing is
left to search. Both take the mission's ``inputs`` (:class:`fm2plan.plan.team.Inputs`).
"""

from __future__ import annotations

import logging
import math

import numpy as np

from fm2plan.errors import InfeasibleError
from fm2plan.mission import Mission

log = logging.getLogger(__name__)

__all__ = ["cut_off", "warn_beyond_cliffs"]


def cut_off(
    mission: Mission,
    inputs,
    band,
    weight: np.ndarray,
    zones,
    main: int,
    forbidden,
    start_ij: tuple[int, int] | None,
) -> InfeasibleError:
    """The refusal of a mission whose zones (``zones``, drawn without the cliffs' cut) all lie on
    or beyond cliffs higher than the band from the searched piece ``main``: their probability,
    the most probable cell beyond them, and the ceiling under which a legal route joins it to
    the launch site (the searched piece without one) and where along that route it is needed
    (:func:`fm2plan.flight.band.ceiling_to_join`), or, where the band joins them under the
    ceiling already, the gaps narrower than the room kept from the walls. ``forbidden``: the
    no-fly zones' cells, or None; ``start_ij``: the launch site's cell, or None."""
    from fm2plan.flight.band import ceiling_to_join

    g = inputs.grid
    mn = weight / weight.sum()
    beyond = (weight / g.cell_area >= zones.level) & (band.pieces != main)
    if forbidden is not None:
        beyond &= ~np.asarray(forbidden, bool)
    poa = float(mn[beyond].sum())

    def most(where) -> tuple[int, int]:  # the most probable cell of ``where``
        k = np.unravel_index(int(np.argmax(np.where(where, mn, -1.0))), mn.shape)
        return int(k[0]), int(k[1])

    a_ij = start_ij
    if a_ij is None or band.pieces[a_ij] != main:
        a_ij = most(band.pieces == main)
    b_ij = most(beyond)
    lon, lat = inputs.terrain.to_lonlat(*g.ij_to_xy(*b_ij))
    need, at = ceiling_to_join(band, a_ij, b_ij)
    head = (
        f"no search zone can be reached within the band between flight.min_agl_m ({band.min_agl_m:g} m) "
        f"and the ceiling ({band.ceiling_agl_m:g} m): {poa:.3f} of the probability lies on or beyond "
        f"cliffs higher than the band"
    )
    where = f"; the most probable part is around ({float(lon[0]):.5f}, {float(lat[0]):.5f}) (lon, lat)"
    if not math.isfinite(need):
        return InfeasibleError(head + where + ", and no ceiling joins it", "airspace.ceiling_agl_m")
    if need <= band.ceiling_agl_m:
        # the band joins them, through gaps narrower than the room the lanes keep from the walls
        key = "launch.at" if mission.launch is not None else "coverage.start"
        return InfeasibleError(
            head + where + f"; it joins {key} only through gaps between cliffs narrower than "
            f"{2 * band.margin_m:.0f} m (the room the lanes keep from them: the leader's tube, "
            "smoothing.tube_radius_m, and a cell)",
            key,
        )
    alon, alat = inputs.terrain.to_lonlat(*g.ij_to_xy(*at))
    return InfeasibleError(
        head
        + where
        + f"; a ceiling of {need:.0f} m (a band of {need - band.min_agl_m:.0f} m) would join it, needed near "
        f"({float(alon[0]):.5f}, {float(alat[0]):.5f}) (lon, lat)",
        "airspace.ceiling_agl_m",
    )


def warn_beyond_cliffs(mission: Mission, inputs, band, weight: np.ndarray, zones, main: int) -> None:
    """A warning on the zones' probability cut out by the cliffs: how much, how much of it on the
    walls and within the room kept from them, and each piece no route reaches from the searched
    one ``main`` (where, its POA, and the ceiling that would join it:
    :func:`fm2plan.flight.band.ceiling_to_join`)."""
    from fm2plan.flight.band import ceiling_to_join, join_tree

    g = inputs.grid
    mn = weight / weight.sum()
    level_set = weight / g.cell_area >= zones.level
    inside = np.where(band.pieces == main, mn, -1.0)
    a_ij = tuple(int(v) for v in np.unravel_index(int(np.argmax(inside)), inside.shape))
    tree = None
    on_walls = float(mn[level_set & band.wall].sum())
    near = float(mn[level_set & (band.pieces == 0) & ~band.wall].sum())
    parts = []
    for p in range(1, band.n_pieces + 1):
        cells = level_set & (band.pieces == p)
        poa = float(mn[cells].sum())
        if p == main or poa < 1e-3:
            continue
        b_ij = np.unravel_index(int(np.argmax(np.where(cells, mn, -1.0))), mn.shape)
        lon, lat = inputs.terrain.to_lonlat(*g.ij_to_xy(*b_ij))
        tree = tree or join_tree(band, a_ij)
        need, at = ceiling_to_join(band, a_ij, b_ij, tree=tree)
        if not math.isfinite(need):
            joins = "no ceiling joins it"
        elif need > band.ceiling_agl_m:
            xa, ya = g.ij_to_xy(*at)
            joins = (
                f"a ceiling of {need:.0f} m would join it (needed near ({float(xa):.0f}, {float(ya):.0f}) m)"
            )
        else:
            joins = (
                f"it joins the rest only through gaps between cliffs narrower than {2 * band.margin_m:.0f} m"
            )
        parts.append(f"{poa:.3f} around ({float(lon[0]):.5f}, {float(lat[0]):.5f}) (lon, lat): {joins}")
    log.warning(
        "zones: %.3f of the probability lies on or beyond cliffs higher than the band between "
        "flight.min_agl_m (%g m) and airspace.ceiling_agl_m (%g m) over %g m cells, and is not "
        "searchable: %.3f on them, %.3f within %.0f m of them%s",
        zones.unreachable_poa,
        band.min_agl_m,
        band.ceiling_agl_m,
        g.cell,
        on_walls,
        near,
        band.margin_m,
        "".join(f"; {p}" for p in parts) if parts else "",
    )
