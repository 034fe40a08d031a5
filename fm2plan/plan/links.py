"""Long links between zones flown as transits (``coverage.pattern: pos``, a multirotor).

A ``pos`` zigzag links its zones, and the density levels within them, by links of up to a few
kilometres: on the demo 20 km of its 62, flown over the terrain at the survey's height, at
7 m/s for a 12 m/s vehicle (one UAV by the time model). Here the zigzag is smoothed in pieces
(:func:`fm2plan.flight.smooth.smooth`): the survey between two long links, and each long link
on its own, lifted to its transit level (:func:`fm2plan.flight.time_model.transit_leg`:
``transit.mode``, by default the fastest profile for the whole formation), and joined
(:func:`fm2plan.flight.transit.joined`). Without ``airspace.ceiling_agl_m`` a link keeps under
the open category's 120 m over the ground (where the survey flies under it). The formation
flies the links at the envelope's maximum speed with its shape closed
(:func:`fm2plan.flight.formation.formation` ``full_speed``, as the sorties' transits).

With a launch site each sortie's survey is pieced so (:func:`linked_pieces`,
:func:`fm2plan.plan.sorties.plan_sorties`) between its transit out and its return, and the
rows of its links say ``transit``.
"""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np

from fm2plan.core.clearance import Clearance
from fm2plan.core.geometry import true_runs
from fm2plan.core.model import TRANSIT, Path2D, Path3D

log = logging.getLogger(__name__)

__all__ = ["LINK_LANES", "link_runs", "linked_leader", "linked_pieces"]

#: a run of links between transects longer than this many lane spacings is flown as a transit
LINK_LANES = 3.0


def link_runs(path: Path2D, min_m: float) -> list[tuple[int, int]]:
    """The runs of ``TRANSIT`` segments of ``path`` longer than ``min_m`` in all, as vertex
    ranges ``(a, b)`` (the link from vertex ``a`` to vertex ``b``)."""
    kind = np.asarray(path.kind)
    seg = np.hypot(*np.diff(path.xy, axis=0).T)
    runs = []
    for a, b in true_runs(kind[:-1] == TRANSIT):
        if float(seg[a:b].sum()) > min_m:
            runs.append((int(a), int(b)))
    return runs


def linked_leader(mission, inputs, path: Path2D, clearance: Clearance) -> Path3D | None:
    """The leader's path over ``path`` with its long links (:func:`link_runs`, over
    :data:`LINK_LANES` lane spacings) smoothed apart and lifted to their transit level, its
    ``fast`` mask on them; None when it has none."""
    from fm2plan.flight.transit import joined

    got = linked_pieces(mission, inputs, path, clearance)
    return None if got is None else joined(*got)


def linked_pieces(
    mission, inputs, path: Path2D, clearance: Clearance
) -> tuple[list[Path3D], list[bool]] | None:
    """The smoothed pieces of :func:`linked_leader`, in order, and whether each is a link
    flown as a transit; None when ``path`` has no long link (or a piece did not reach its
    ends). A sortie's survey (:func:`fm2plan.plan.sorties.plan_sorties`) joins them between
    its transit and its return."""
    from fm2plan.flight.formation.config import transit_scale
    from fm2plan.flight.smooth import smooth
    from fm2plan.flight.time_model import transit_path
    from fm2plan.flight.transit import TransitLevel, path2d
    from fm2plan.io.report import OPEN_CATEGORY_AGL_M
    from fm2plan.plan.options import smooth_options

    runs = link_runs(path, LINK_LANES * path.lane_spacing_m)
    if not runs:
        return None
    terrain = inputs.terrain
    env = mission.envelope
    off = np.asarray(mission.offsets, float).reshape(-1, 3)
    closed = off * transit_scale(off, mission.formation.min_separation_m)
    transit = TransitLevel.of(mission, clearance, closed, cell_m=terrain.grid.cell, per_slot=True)
    transit = replace(transit, altitude_m=None)  # transit.altitude_m is the sorties' level
    top = float(mission.flight.height_agl_m) + max(0.0, float(off[:, 2].max(initial=0.0)))
    if transit.ceiling_agl_m is None and top < OPEN_CATEGORY_AGL_M:
        # no higher than the open category's limit where the survey flies under it: a level
        # over a valley flew the demo's links 317-351 m over the ground
        transit = replace(transit, ceiling_agl_m=OPEN_CATEGORY_AGL_M)
    kw = smooth_options(mission, clearance)
    V, kind, lane = path.xy, np.asarray(path.kind), path.lane_spacing_m
    pieces, fast, ends = [], [], []
    start = 0

    def flown(i, j):  # a piece with some length (a repeated vertex is not one)
        return j > i and float(np.hypot(*np.diff(V[i : j + 1], axis=0).T).sum()) > 1e-6

    for a, b in [*runs, (len(V) - 1, None)]:
        if flown(start, a):  # the survey up to the link
            k = kind[start : a + 1].copy()
            k[-1] = TRANSIT
            pieces.append(smooth(path2d(V[start : a + 1], k, lane), terrain, **kw))
            fast.append(False)
            ends.append((V[start], V[a]))
        if b is None:
            break
        p = smooth(path2d(V[a : b + 1], np.full(b - a + 1, TRANSIT, np.int8), lane), terrain, **kw)
        pieces.append(transit_path(p, terrain, env, transit, where="link"))
        fast.append(True)
        ends.append((V[a], V[b]))
        start = b
    cell = float(terrain.grid.cell)
    if any(
        len(p.xyz) < 2 or max(np.hypot(*(p.xyz[0, :2] - e0)), np.hypot(*(p.xyz[-1, :2] - e1))) > cell
        for p, (e0, e1) in zip(pieces, ends)
    ):
        # a piece the smoothing did not bring from its start to its end (a short survey between
        # two links routed around a no-fly zone, smoothed to a point): the path smoothed whole,
        # its links flown as survey
        log.info("links: a piece smoothed short of its ends; the links are flown as survey")
        return None
    return pieces, fast
