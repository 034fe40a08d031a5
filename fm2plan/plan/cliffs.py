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

__all__ = ["ceiling_that_reaches", "cut_off", "warn_beyond_cliffs"]


def cut_off(
    mission: Mission,
    inputs,
    band,
    weight: np.ndarray,
    zones,
    main: int,
    forbidden,
    start_ij: tuple[int, int] | None,
    band_at,
) -> InfeasibleError:
    """The refusal of a mission whose zones (``zones``, drawn without the cliffs' cut) all lie on
    or beyond cliffs higher than the band from the searched piece ``main``: their probability,
    the most probable cell beyond them, where a legal route to it needs more ceiling
    (:func:`fm2plan.flight.band.ceiling_to_join`; or the gaps narrower than the room kept from
    the walls, where the band joins it under the ceiling already), and the ceiling that would
    work (:func:`ceiling_that_reaches`). ``forbidden``: the no-fly zones' cells, or None;
    ``start_ij``: the launch site's cell, or None; ``band_at``: the mission's band under another
    ceiling (ceiling -> :class:`fm2plan.flight.band.Band`)."""
    from fm2plan.flight.band import ceiling_to_join

    g = inputs.grid
    mn = weight / weight.sum()
    level_set = weight / g.cell_area >= zones.level
    if forbidden is not None:
        level_set &= ~np.asarray(forbidden, bool)
    beyond = level_set & (band.pieces != main)
    poa = float(mn[beyond].sum())

    a_ij = start_ij
    if a_ij is None or band.pieces[a_ij] != main:
        a_ij = _most_probable(mn, band.pieces == main)
    b_ij = _most_probable(mn, beyond)
    need, at = ceiling_to_join(band, a_ij, b_ij)
    text = (
        f"no search zone can be reached within the band between flight.min_agl_m ({band.min_agl_m:g} m) "
        f"and the ceiling ({band.ceiling_agl_m:g} m): {poa:.3f} of the probability lies on or beyond "
        f"cliffs higher than the band; the most probable part is around {_lonlat(inputs, b_ij)}"
    )
    if not math.isfinite(need):
        return InfeasibleError(text + ", and no ceiling joins it", "airspace.ceiling_agl_m")
    key = "launch.at" if mission.launch is not None else "coverage.start"
    if need <= band.ceiling_agl_m:
        text += (
            f"; it joins {key} only through gaps between cliffs narrower than {2 * band.margin_m:.0f} m "
            "(the room the lanes keep from them: the leader's tube, smoothing.tube_radius_m, and a cell)"
        )
    else:
        text += f"; the band joins it from a ceiling of {need:.0f} m, needed near {_lonlat(inputs, at)}"
    works = ceiling_that_reaches(band, band_at, weight, level_set, start_ij)
    if works is None:
        return InfeasibleError(text, key if need <= band.ceiling_agl_m else "airspace.ceiling_agl_m")
    return InfeasibleError(
        text + f"; a ceiling of {works:.0f} m (a band of {works - band.min_agl_m:.0f} m) reaches it",
        "airspace.ceiling_agl_m",
    )


def ceiling_that_reaches(band, band_at, weight: np.ndarray, level_set: np.ndarray, start_ij) -> float | None:
    """The least whole ceiling, metres, under which the piece searched from ``start_ij``
    (:func:`fm2plan.flight.band.reached`, with the room kept from the walls) holds at least
    :data:`fm2plan.coverage.zones.MIN_ZONE_CELLS` cells of ``level_set``: a bisection over
    ``band_at`` (the band under a ceiling; its walls only shrink as the ceiling rises), between
    ``band``'s ceiling and one over the whole relief (where no cell is a wall). None when even
    that one does not reach them."""
    from fm2plan.coverage.zones import MIN_ZONE_CELLS
    from fm2plan.flight.band import reached

    def reaches(c: float) -> bool:
        b = band_at(c)
        return int((level_set & (b.pieces == reached(b, weight, start_ij))).sum()) >= MIN_ZONE_CELLS

    lo = int(math.floor(band.ceiling_agl_m))
    relief = float(np.nanmax(band.floor) - np.nanmin(band.low))
    if not math.isfinite(relief):
        return None
    hi = max(lo + 1, int(math.ceil(relief + band.cell_z_m)) + 1)
    if not reaches(float(hi)):
        return None
    while hi - lo > 1:  # reaches(hi), not reaches(lo)
        mid = (lo + hi) // 2
        if reaches(float(mid)):
            hi = mid
        else:
            lo = mid
    return float(hi)


def warn_beyond_cliffs(mission: Mission, inputs, band, weight: np.ndarray, zones, main: int) -> None:
    """A warning on the zones' probability cut out by the cliffs: how much, how much of it on the
    walls and within the room kept from them, and each piece no route reaches from the searched
    one ``main`` (where, its POA, and the ceiling that would join it:
    :func:`fm2plan.flight.band.ceiling_to_join`)."""
    from fm2plan.flight.band import ceiling_to_join, join_tree

    g = inputs.grid
    mn = weight / weight.sum()
    level_set = weight / g.cell_area >= zones.level
    a_ij = _most_probable(mn, band.pieces == main)
    tree = None
    on_walls = float(mn[level_set & band.wall].sum())
    near = float(mn[level_set & (band.pieces == 0) & ~band.wall].sum())
    parts = []
    for p in range(1, band.n_pieces + 1):
        cells = level_set & (band.pieces == p)
        poa = float(mn[cells].sum())
        if p == main or poa < 1e-3:
            continue
        b_ij = _most_probable(mn, cells)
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
        parts.append(f"{poa:.3f} around {_lonlat(inputs, b_ij)}: {joins}")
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


def _most_probable(mn: np.ndarray, where: np.ndarray) -> tuple[int, int]:
    """The cell of ``where`` (bool, the grid's shape) where ``mn`` (the probability) is highest."""
    k = np.unravel_index(int(np.argmax(np.where(where, mn, -1.0))), mn.shape)
    return int(k[0]), int(k[1])


def _lonlat(inputs, ij) -> str:
    """A planning cell's centre as the messages give it: ``(lon, lat) (lon, lat)``, 5 decimals."""
    lon, lat = inputs.terrain.to_lonlat(*inputs.grid.ij_to_xy(*ij))
    return f"({float(lon[0]):.5f}, {float(lat[0]):.5f}) (lon, lat)"
