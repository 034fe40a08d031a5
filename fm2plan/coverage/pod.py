"""Probability of detection per cell from flown tracks, and the POS over time it gives.

Every pass of every UAV over every cell of the probability grid is found from the tracks
(:func:`pass_events`): work in proportion to the track length times the cells in view of one
sample, never to the map times the time. Passes combine independently,
``POD = 1 - Π (1 - p_pass)`` (:meth:`Passes.pod`), and the probability of success by time ``t`` is
``Σ_cells prob × POD_t`` (:meth:`Passes.pos_at`): the mass of the whole probability input found by
then. The sensor gives the per-pass law (:mod:`fm2plan.coverage.sensors`); the ground under the
cells (the surface: max(DEM, sea level)) gives the height of the UAV over the target and blocks
the line of sight.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fm2plan.core.model import GROUND, Grid, Track

__all__ = ["Passes", "pass_events", "samples_of"]

STRIP_CELLS = 500_000  # cells of per-cell state at a time (pass_events)
SHARP_COS = math.cos(math.radians(30.0))  # corners sharper than this are sampled exactly


@dataclass(frozen=True)
class Passes:
    """The detection passes of a plan over a grid.

    Parameters
    ----------
    shape : (int, int)
        The grid's ``(nx, ny)``.
    cell : ndarray, shape (n,), int32
        Flat index ``i * ny + j`` of the cell each pass sees.
    t : ndarray, shape (n,), float64, seconds
        When the pass starts seeing the cell; sorted.
    p : ndarray, shape (n,), float64
        Probability of detection of that pass, in (0, 1].
    uav : ndarray, shape (n,), int32
        Index of the track that flew the pass.
    """

    shape: tuple[int, int]
    cell: np.ndarray
    t: np.ndarray
    p: np.ndarray
    uav: np.ndarray

    def pod(self) -> np.ndarray:
        """POD per cell, ``(nx, ny)`` float64: ``1 - Π (1 - p)`` over the passes."""
        miss = np.zeros(self.shape[0] * self.shape[1])
        with np.errstate(divide="ignore"):  # a certain pass: log(0)
            np.add.at(miss, self.cell, np.log1p(-np.minimum(self.p, 1.0)))
        return (-np.expm1(miss)).reshape(self.shape)

    def count(self) -> np.ndarray:
        """Passes per cell, ``(nx, ny)`` int64."""
        return np.bincount(self.cell, minlength=self.shape[0] * self.shape[1]).reshape(self.shape)

    def pos_at(self, prob: np.ndarray, times) -> np.ndarray:
        """Probability mass of ``prob`` (``(nx, ny)``, cell masses) found by each of ``times``.

        Each pass multiplies its cell's survival ``1 - POD`` by ``1 - p``; the mass found at that
        pass is ``prob × survival_before × p``. The curve is their running sum, read at
        ``times`` (seconds).
        """
        flat = np.asarray(prob, np.float64).ravel()
        order = np.lexsort((self.t, self.cell))  # by cell, then time
        c = self.cell[order]
        p = np.minimum(self.p[order], 1.0)
        lm = np.log1p(-np.minimum(p, 1.0 - 1e-15))  # a certain pass leaves 1e-15 of the cell
        cs = np.cumsum(lm)
        start = np.r_[True, c[1:] != c[:-1]] if len(c) else np.zeros(0, bool)
        head = np.maximum.accumulate(np.where(start, np.arange(len(c)), 0))
        before = cs - lm - np.where(head > 0, cs[head - 1], 0.0)  # log survival before the pass
        gain = np.empty(len(p))
        gain[order] = flat[c] * np.exp(before) * p
        cum = np.cumsum(gain)  # passes are sorted by time
        k = np.searchsorted(self.t, np.asarray(times, np.float64), side="right")
        return np.where(k > 0, cum[np.maximum(k - 1, 0)], 0.0)


def samples_of(track: Track, step_m: float) -> tuple[np.ndarray, ...]:
    """A track resampled every ``step_m`` of horizontal distance, at its first and last row and
    at its sharp corners.

    Rows closer than the step are merged, longer row segments split; positions, heights and
    times are linear in the distance along the track between rows.

    Returns
    -------
    x, y, z, t : ndarray, float64
        Positions (metres) and times (seconds).
    air : ndarray, bool
        Whether the segment from each sample to the next is airborne (the row segment its start
        lies on has both rows off the ground phase).
    """
    t = np.asarray(track.t, np.float64)
    p = np.asarray(track.xyz, np.float64)
    if len(t) < 2:
        return p[:, 0], p[:, 1], p[:, 2], t, np.zeros(len(t), bool)
    on = np.ones(len(t), bool) if track.phase is None else np.asarray(track.phase) != GROUND
    seg_air = on[:-1] & on[1:]
    # distance along the track, growing a micrometre per second where the UAV stands still
    # (take-off, ground time): strictly increasing, so times interpolate right across them
    s = np.r_[0.0, np.cumsum(np.hypot(np.diff(p[:, 0]), np.diff(p[:, 1])))] + 1e-6 * (t - t[0])
    n = max(1, int(np.ceil(s[-1] / step_m)))
    q = np.linspace(0.0, s[-1], n + 1)
    # and every sharp corner (over 30°), which a chord between samples would cut
    d = np.diff(p[:, :2], axis=0)
    dot = (d[:-1] * d[1:]).sum(axis=1)
    norm = np.hypot(*d[:-1].T) * np.hypot(*d[1:].T)
    sharp = np.flatnonzero((norm > 0) & (dot < SHARP_COS * norm)) + 1
    if len(sharp):
        q = np.union1d(q, s[sharp])
    seg = np.clip(np.searchsorted(s, q, side="right") - 1, 0, len(s) - 2)
    x = np.interp(q, s, p[:, 0])
    y = np.interp(q, s, p[:, 1])
    z = np.interp(q, s, p[:, 2])
    ts = np.interp(q, s, t)
    return x, y, z, ts, seg_air[seg]


def pass_events(
    tracks: Sequence[Track],
    sensor,
    grid: Grid,
    ground: np.ndarray,
    *,
    step_m: float | None = None,
    line_of_sight: bool = True,
) -> Passes:
    """Every detection pass of ``tracks`` over the cells of ``grid``.

    Parameters
    ----------
    tracks : sequence of Track
        The flown (or planned) tracks; samples in the ``ground`` phase do not search.
    sensor : Sensor
        Its :meth:`kernel_law` gives the law and its parameters (:mod:`fm2plan.coverage.sensors`).
    grid : Grid
        The probability grid (cell centres at ``x0 + i cell``, ``y0 + j cell``).
    ground : ndarray, shape (nx, ny), float64, metres
        The surface at the cell centres (the target's height; it also blocks the view).
    step_m : float, optional
        Track sampling step, metres; default a third of the cell and of the sensor's reach.
    line_of_sight : bool
        Check the view from the UAV to the target against ``ground`` (default True).

    Returns
    -------
    Passes
        Sorted by time.
    """
    from fm2plan._kernels.pod import passes as _passes

    ground = np.ascontiguousarray(ground, dtype=np.float64)
    if ground.shape != grid.shape:
        raise ValueError(f"ground has shape {ground.shape}, the grid {grid.shape}")
    law, a, b, c, p0, reach = sensor.kernel_law()
    cell = float(grid.cell)
    step = float(step_m) if step_m else max(min(cell, reach) / 3.0, 1e-3)
    nx, ny = grid.shape
    # the grid's rows in strips of at most STRIP_CELLS cells: the per-cell state (33 bytes a
    # cell, in the smallest types that hold it) is that of one strip at a time
    ns = max(1, min(ny, STRIP_CELLS // max(nx, 1)))
    ncell = nx * ns
    first = np.zeros(ncell, np.int32)
    last = np.full(ncell, -1, np.int32)
    best = np.zeros(ncell, np.int32)
    best_f = np.zeros(ncell, np.float32)
    best_d2 = np.zeros(ncell, np.float64)
    prev_d2 = np.zeros(ncell, np.float32)
    risen = np.zeros(ncell, np.int8)
    touched = np.zeros(ncell, np.int32)
    gmin, gmax = float(ground.min()), float(ground.max())
    cells, times, probs, uavs = [], [], [], []
    for u, tr in enumerate(tracks):
        x, y, z, t, air = samples_of(tr, step)
        for j_lo in range(0, ny, ns):
            j_hi = min(ny, j_lo + ns)
            cap = max(1024, 4 * len(x))
            while True:
                ev_c = np.empty(cap, np.int32)
                ev_t = np.empty(cap, np.float64)
                ev_p = np.empty(cap, np.float64)
                counts = np.zeros(1, np.int64)
                last[:] = -1
                _passes(
                    x,
                    y,
                    z,
                    t,
                    air,
                    ground,
                    float(grid.x0),
                    float(grid.y0),
                    cell,
                    int(law),
                    float(a),
                    float(b),
                    float(c),
                    float(p0),
                    float(reach),
                    gmin,
                    gmax,
                    bool(line_of_sight),
                    j_lo,
                    j_hi,
                    first,
                    last,
                    best,
                    best_f,
                    best_d2,
                    prev_d2,
                    risen,
                    touched,
                    ev_c,
                    ev_t,
                    ev_p,
                    counts,
                )
                if counts[0] <= cap:
                    break
                cap = int(counts[0])
            n = int(counts[0])
            cells.append(ev_c[:n].copy())  # copies: the buffers (up to 4 events a sample) go
            times.append(ev_t[:n].copy())
            probs.append(ev_p[:n].copy())
            del ev_c, ev_t, ev_p
            uavs.append(np.full(n, u, np.int32))

    def cat(v, d):
        return np.concatenate(v) if v else np.zeros(0, d)

    cell_a, t_a, p_a, u_a = (
        cat(cells, np.int32),
        cat(times, np.float64),
        cat(probs, np.float64),
        cat(uavs, np.int32),
    )
    order = np.argsort(t_a, kind="stable")
    return Passes((nx, ny), cell_a[order], t_a[order], p_a[order], u_a[order])
