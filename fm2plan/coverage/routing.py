"""Routes between lanes and zones: links that would cross a no-fly zone are replaced by FM² paths around it.

Used by the patterns (links between transects and zones) and by the sorties (transit legs from
the launch site), on the planning grid (metric, ``[ix, iy]``).
"""

from __future__ import annotations

import logging

import numpy as np

from fm2plan.core.model import TRANSIT
from fm2plan.errors import InfeasibleError

log = logging.getLogger(__name__)

__all__ = ["route_links"]


def route_links(xy, kind, zone, forbidden, grid):
    """Links (``TRANSIT`` segments) that cross forbidden cells replaced by FM² paths around them.

    A segment crosses when a point of it, sampled every quarter cell, has its nearest cell
    forbidden and not on the forbidden region's edge (lane ends stop at that edge). The detour is
    :func:`fm2plan.numerics.fm2.plan` on the whole grid (free = not forbidden,
    saturation two cells: it keeps clear of the forbidden edge), its vertices ``TRANSIT`` with the
    link's zone label. A link end inside forbidden cells raises InfeasibleError.
    """
    from scipy.ndimage import binary_erosion

    from fm2plan.numerics import fm2

    # lane ends stop on the forbidden edge (their nearest cell may be an edge cell): only the
    # cells a cell inside the edge count as crossed; a detour keeps off every forbidden cell but
    # its two ends' own
    inner = binary_erosion(forbidden, iterations=1, border_value=0)
    cell = float(grid.cell)
    origin = np.array([grid.x0, grid.y0])
    out_xy, out_kind, out_zone = [xy[:1]], [kind[:1]], [zone[:1]]
    routed = 0
    for i in range(len(xy) - 1):
        a, b = xy[i], xy[i + 1]
        seg_xy = b[None]
        seg_k, seg_z = kind[i + 1 : i + 2], zone[i + 1 : i + 2]
        if kind[i] == TRANSIT:
            n = max(2, int(np.ceil(np.hypot(*(b - a)) / (0.25 * cell))) + 1)
            q = a[None] + np.linspace(0.0, 1.0, n)[:, None] * (b - a)[None]
            ij = np.column_stack(grid.nearest_ij(q[:, 0], q[:, 1]))
            if inner[ij[:, 0], ij[:, 1]].any():
                free = ~forbidden
                free[tuple(ij[0])] = free[tuple(ij[-1])] = True
                try:
                    path = (
                        fm2.plan(free, a - origin, b - origin, spacing=cell, saturation_m=2.0 * cell) + origin
                    )
                except InfeasibleError as e:
                    raise InfeasibleError(
                        f"no way around the no-fly zones from ({a[0]:.0f}, "
                        f"{a[1]:.0f}) to ({b[0]:.0f}, {b[1]:.0f}): {e}",
                        "airspace.no_fly",
                    ) from None
                path = path[1:]
                path[-1] = b
                seg_xy = path
                seg_k = np.concatenate([np.full(len(path) - 1, TRANSIT, np.int8), kind[i + 1 : i + 2]])
                seg_z = np.concatenate([np.full(len(path) - 1, zone[i], np.int32), zone[i + 1 : i + 2]])
                routed += 1
        out_xy.append(seg_xy)
        out_kind.append(seg_k)
        out_zone.append(seg_z)
    if routed:
        log.info("routing: %d link(s) routed around the no-fly zones", routed)
    return (
        np.vstack(out_xy),
        np.concatenate(out_kind).astype(np.int8),
        np.concatenate(out_zone).astype(np.int32),
    )
