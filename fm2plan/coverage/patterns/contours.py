"""Lanes along the contours: a fixed-wing's lanes turned where it cannot follow the ground across them.

The paper's transects cross each zone's medial axis. A fixed-wing climbs and descends at most
``up`` and ``down`` per metre at its cruise speed: across a canyon whose walls stand steeper than
that it cannot reach the floor before the far wall, and flies over the canyon at the rim's height,
the camera two or three times higher than asked. A pilot lays such lanes along the canyon.

:func:`contour_angles` predicts, for each zone, the height a fixed-wing flies over the ground
along its lanes (each lane's ground plus ``height_agl_m`` raised to the slope limits,
:func:`fm2plan.core.gridops.cone_lift`) and keeps the paper's transects unless their median is
more than :data:`EXCESS_SHARE` of the height asked above it. Then it tries straight lanes at
every :data:`ANGLE_STEP_DEG` (:func:`straight_transects`) that sweep as much of the zone, and
takes the heading of the least mean height (the median is blind to where a lane runs near a wall)
if its median is lower by at least :data:`GAIN_SHARE` of the height. The turns are left out of
the prediction: they are the same few per lane either way.

Multirotors and the ``paper`` pattern keep the paper's transects: a multirotor slows to keep its
height, and ``paper`` reproduces the paper's method.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from fm2plan.core.gridops import cone_lift
from fm2plan.core.model import Zones

log = logging.getLogger("fm2plan.coverage.patterns")

__all__ = [
    "ANGLE_STEP_DEG",
    "EXCESS_SHARE",
    "GAIN_SHARE",
    "contour_angles",
    "predicted_agl",
    "straight_transects",
]

#: The headings tried for straight lanes, degrees apart (0 to 180).
ANGLE_STEP_DEG = 15.0
#: The paper's transects are kept unless their predicted median height over the ground exceeds
#: the height asked by this share of it (the fixed-wing's tolerance, issue 22: at most 25 % above).
EXCESS_SHARE = 0.25
#: Straight lanes replace them only when their predicted median is lower by this share of the
#: height asked (a clear gain, not a change of heading for a few metres).
GAIN_SHARE = 0.25
#: Stretches of one line inside the zone less than this many cells apart are one lane (a notch of
#: the zone's cells on a near-tangent line, not a gap worth a turn).
MERGE_CELLS = 2.0
#: ... and when they sweep at least this share of the zone's cells the transects sweep.
SWEEP_SHARE = 0.98


def straight_transects(
    zmask: np.ndarray,
    grid,
    spacing: float,
    angle_deg: float,
    *,
    turnaround: float = 0.0,
    labels: np.ndarray | None = None,
    forbidden: np.ndarray | None = None,
) -> np.ndarray:
    """Parallel lanes at heading ``angle_deg`` (degrees counter-clockwise from +x), ``spacing``
    apart and centred on the zone, as an (n, 2, 2) array of metric end pairs in order across them
    (the shape of :func:`fm2plan.coverage.patterns.zigzag.zone_transects`' arrays). Each line is
    cut where it leaves the zone (the bilinear indicator below 0.5, as the transects' arms are);
    a line that leaves and enters again gives one lane per stretch inside. With ``turnaround``
    the ends on the zone's edge run on by it where no other zone or forbidden cell is (the
    transects' step 5)."""
    from scipy.ndimage import map_coordinates

    from fm2plan.coverage.patterns.zigzag import turnaround_arms

    ii, jj = np.nonzero(zmask)
    if not len(ii):
        return np.zeros((0, 2, 2))
    cell = grid.cell
    a = math.radians(angle_deg)
    u = np.array([math.cos(a), math.sin(a)])
    p = np.array([-u[1], u[0]])
    pts = np.column_stack([ii, jj]).astype(float)
    tp, tu = pts @ p, pts @ u
    sp = spacing / cell
    lo, hi = float(tp.min()) - 0.5, float(tp.max()) + 0.5
    n = max(1, int(math.ceil((hi - lo) / sp - 1e-9)))
    offsets = 0.5 * (lo + hi) + sp * (np.arange(n) - 0.5 * (n - 1))
    h = 0.25
    s = np.arange(float(tu.min()) - 1.0, float(tu.max()) + 1.0 + h, h)
    ind = zmask.astype(float)
    centres, halves = [], []
    for t in offsets:
        q = t * p[None, :] + s[:, None] * u[None, :]
        inside = map_coordinates(ind, q.T, order=1, mode="constant", cval=0.0) >= 0.5
        if not inside.any():
            continue
        edges = np.diff(np.concatenate([[0], inside.astype(np.int8), [0]]))
        runs = []
        for b, e in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
            s0, s1 = s[b] - 0.5 * h, s[e - 1] + 0.5 * h
            if runs and s0 - runs[-1][1] < MERGE_CELLS:  # a notch of the zone's cells: flown over
                runs[-1][1] = s1
            else:
                runs.append([s0, s1])
        for s0, s1 in runs:
            if s1 - s0 < 1.0:  # shorter than a cell: a corner of the zone
                continue
            centres.append(t * p + 0.5 * (s0 + s1) * u)
            halves.append(0.5 * (s1 - s0))
    if not centres:
        return np.zeros((0, 2, 2))
    c = np.asarray(centres)
    nr = np.broadcast_to(u, c.shape).copy()
    arms = np.column_stack([halves, halves])
    if turnaround > 0 and labels is not None:
        lab = labels[ii[0], jj[0]]
        free = (labels == 0) | (labels == lab)
        if forbidden is not None:
            free &= ~forbidden
        arms = turnaround_arms(c, nr, arms, np.ones_like(arms, bool), turnaround / cell, free.astype(float))
    a_end = c + arms[:, :1] * nr
    b_end = c - arms[:, 1:] * nr
    ends = np.stack([a_end, b_end], axis=1)
    return np.stack([grid.x0 + ends[..., 0] * cell, grid.y0 + ends[..., 1] * cell], axis=-1)


def predicted_agl(
    transects: np.ndarray, terrain, height_agl_m: float, *, up: float, down: float
) -> np.ndarray:
    """Heights over the ground a vehicle of climb ``up`` and descent ``down`` per metre flies
    along the lanes (every lane on its own, sampled every half cell), metres: each lane's ground
    plus ``height_agl_m`` raised to those slopes (the lowest profile that keeps the height asked
    everywhere), less the ground."""
    step = 0.5 * terrain.grid.cell
    out = []
    for a, b in np.asarray(transects, float).reshape(-1, 2, 2):
        L = float(np.hypot(*(b - a)))
        k = max(2, int(math.ceil(L / step)) + 1)
        f = np.linspace(0.0, 1.0, k)
        xy = a[None, :] + f[:, None] * (b - a)[None, :]
        inside = terrain.grid.contains(xy[:, 0], xy[:, 1])
        if inside.sum() < 2:
            continue
        xy, s = xy[inside], f[inside] * L
        g = terrain.height_at(xy[:, 0], xy[:, 1])
        out.append(cone_lift(g + height_agl_m, s, down=down, up=up) - g)
    return np.concatenate(out) if out else np.zeros(0)


def _swept(zmask: np.ndarray, transects: np.ndarray, grid, spacing: float) -> int:
    """The zone's cells within half a spacing (and half a cell) of a lane
    (:func:`fm2plan.coverage.detection.swath_mask` of each lane)."""
    from fm2plan.coverage.detection import swath_mask

    seen = np.zeros(zmask.shape, bool)
    for lane in np.asarray(transects, float).reshape(-1, 2, 2):
        seen |= swath_mask(lane, float(spacing) + grid.cell, grid, within=zmask)
    return int(seen.sum())


def contour_angles(
    zones: Zones,
    terrain,
    *,
    spacing: float,
    height_agl_m: float,
    up: float,
    down: float,
    turnaround: float = 0.0,
    forbidden: np.ndarray | None = None,
) -> dict[int, float]:
    """The zones whose lanes a vehicle of climb ``up`` and descent ``down`` per metre flies along
    the contours instead of across the medial axis, ``{label: heading in degrees}`` (module
    docstring); the others are not in it."""
    from dataclasses import replace

    from fm2plan.coverage.patterns.zigzag import zone_transects
    from fm2plan.errors import InputError

    H = float(height_agl_m)
    out: dict[int, float] = {}
    for z in zones.zones:
        one = replace(zones, zones=[z])
        try:
            _, (tr,) = zone_transects(one, spacing, turnaround_m=0.0, forbidden=forbidden)
        except (InputError, ValueError):
            continue
        agl = predicted_agl(tr, terrain, H, up=up, down=down)
        if not len(agl):
            continue
        med = float(np.median(agl))
        if med <= (1.0 + EXCESS_SHARE) * H:
            continue
        zmask = zones.labels == z.label
        need = SWEEP_SHARE * _swept(zmask, tr, zones.grid, spacing)
        best = None
        for ang in np.arange(0.0, 180.0, ANGLE_STEP_DEG):
            st = straight_transects(
                zmask, zones.grid, spacing, float(ang), labels=zones.labels, forbidden=forbidden
            )
            if not len(st) or _swept(zmask, st, zones.grid, spacing) < need:
                continue
            m = predicted_agl(st, terrain, H, up=up, down=down)
            if len(m) and (best is None or float(np.mean(m)) < best[2] - 1e-9):
                best = (float(np.median(m)), float(ang), float(np.mean(m)))
        if best is not None and best[0] <= med - GAIN_SHARE * H:
            out[int(z.label)] = best[1]
            log.info(
                "pos: zone %d: lanes along the contours at %.0f° (predicted median %.0f m over the "
                "ground, %.0f m across the medial axis, for %.0f m asked)",
                z.label,
                best[1],
                best[0],
                med,
                H,
            )
    return out
