"""Fast Marching Square (FM²): the velocity potential W, the arrival potential D and the geodesic.

FM² runs the Fast Marching Method twice (paper §2, "The Fast Marching Square Method"; §3.2 steps
1–4): a first wave from every obstacle cell gives the distance to the nearest obstacle, saturated
into a velocity map ``W`` in [0, 1]; a second wave from the goal at speed ``W`` gives the arrival
time ``D``, a funnel with a single minimum; gradient descent on ``D`` from the start gives a path
that is smooth and keeps away from obstacles.

Coordinates
-----------
Every point (``start``, ``goal``, path points) is metric in the array's axis order: cell
``(i, j[, k])`` has its centre at ``(i*dx, j*dy[, k*dz])`` with ``spacing = (dx, dy[, dz])``.
A point belongs to its *nearest cell* (rounding each index coordinate). Points must lie in the grid
(within half a cell of the border cell centres).

Safety
------
Every point of a path returned by :func:`geodesic` has a nearest cell with finite ``D``, hence
``W > 0`` there: the descent never puts a point on an obstacle cell (or outside the mask). The
straight pieces between points are not checked, except the last one to the goal.

Connectivity
------------
The FMM stencil couples face neighbours only, so two free cells touching by an edge or a corner
are not connected: free space is face-connected (4-connected in 2D, 6-connected in 3D), as
``scipy.ndimage.label`` with its default structure.

This module imports numpy only at import time; the FMM and the numba descent kernel load on
first use.

References
----------
.. [1] J. A. Sethian, "A fast marching level set method for monotonically advancing fronts",
   PNAS 93(4), 1591–1595, 1996.
.. [2] Fast Marching Techniques for Teaming UAV's Applications in Complex Terrain (the paper,
   ``/work/shared/paper.md``), §2 and §3.2.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from fm2plan.errors import InfeasibleError, InputError

log = logging.getLogger(__name__)

__all__ = ["velocity_map", "arrival_map", "geodesic", "plan"]

_CHUNK = 1 << 16  # descent steps per kernel call (bounded output buffer)


# ----------------------------------------------------------------------------------------------
# validation helpers


def _spacing(spacing, ndim: int) -> np.ndarray:
    from fm2plan.numerics.fmm import grid_spacing  # one rule for both waves (fmm imports no numba)

    return grid_spacing(spacing, ndim)


def _grid_array(a, name: str, dtype=None) -> np.ndarray:
    a = np.asarray(a) if dtype is None else np.asarray(a, dtype=dtype)
    if a.ndim not in (2, 3):
        raise InputError(f"{name} must be a 2D or 3D array, got shape {a.shape}", name)
    if min(a.shape) < 1:
        raise InputError(f"{name} is empty, shape {a.shape}", name)
    return a


def _mask(mask, shape, name: str = "mask") -> np.ndarray | None:
    if mask is None:
        return None
    m = np.asarray(mask)
    if m.shape != tuple(shape):
        raise InputError(f"{name} shape {m.shape} differs from the grid shape {tuple(shape)}", name)
    if m.dtype != bool:
        raise InputError(f"{name} must be a boolean array, got {m.dtype}", name)
    return m


def _index_point(point, h: np.ndarray, shape, name: str) -> np.ndarray:
    """Metric point -> fractional index coordinates; InputError when malformed or off the grid."""
    p = np.asarray(point, dtype=float).reshape(-1)
    if p.shape != (len(shape),) or not np.all(np.isfinite(p)):
        raise InputError(f"{name} must be {len(shape)} finite metric coordinates, got {point!r}", name)
    ip = p / h
    if np.any(ip < -0.5) or np.any(ip > np.asarray(shape) - 0.5):
        raise InputError(
            f"{name} {tuple(p.tolist())} m lies outside the grid "
            f"(extent {tuple(((np.asarray(shape) - 1) * h).tolist())} m)",
            name,
        )
    return ip


def _nearest_cell(ip: np.ndarray, shape) -> tuple[int, ...]:
    return tuple(int(min(max(math.floor(v + 0.5), 0), n - 1)) for v, n in zip(ip, shape))


def _fmt(point) -> str:
    return "(" + ", ".join(f"{v:g}" for v in np.asarray(point, float).reshape(-1)) + ") m"


# ----------------------------------------------------------------------------------------------
# public API


def velocity_map(free, *, spacing, saturation_m: float, mask=None) -> np.ndarray:
    """First FM² potential: the saturated distance to the nearest obstacle.

    Parameters
    ----------
    free : (nx, ny) or (nx, ny, nz) bool array
        True on free cells, False on obstacle cells.
    spacing : float or sequence of float, metres
        Cell size, one value or one per axis.
    saturation_m : float, metres
        Distance at which the velocity saturates to 1 (> 0).
    mask : bool array of the same shape, optional
        Cells that may be used (a tube around a path). Cells outside the mask count as obstacles:
        the mask border is a wall the first wave starts from, so the path keeps to the middle of
        the tube (paper §3.1 step 9).

    Returns
    -------
    W : float64 array of the same shape, dimensionless
        ``min(distance / saturation_m, 1)`` in [0, 1]: 0 on obstacles (and outside the mask), 1
        everywhere when there is no obstacle. The grid border is *not* an obstacle.

    Notes
    -----
    1. Obstacles = ``~free`` (or'ed with ``~mask``).
    2. Only obstacle cells face-adjacent to a free cell can feed the FMM update of a free cell,
       so the wave is computed on the free cells plus that obstacle rim
       (:func:`fm2plan.numerics.fmm.distance`, second order, Sethian 1996).
    3. Saturate: ``W = min(d / saturation_m, 1)``, ``W = 0`` on obstacles.

    References
    ----------
    Paper §2 (potential W) and §3.2 step 2.
    """
    from scipy import ndimage

    from fm2plan.numerics import fmm

    free = _grid_array(free, "free").astype(bool)
    h = _spacing(spacing, free.ndim)
    if not (np.isfinite(saturation_m) and saturation_m > 0):
        raise InputError(f"saturation_m must be > 0, got {saturation_m!r}", "saturation_m")
    m = _mask(mask, free.shape)
    ok = free if m is None else free & m
    obstacles = ~ok
    W = np.zeros(free.shape, dtype=float)
    if not ok.any():
        return W
    if not obstacles.any():
        W[...] = 1.0
        return W
    rim = obstacles & ndimage.binary_dilation(ok)
    d = fmm.distance(rim, spacing=h, mask=ok | rim)
    d = np.asarray(d, dtype=float)
    W[ok] = np.minimum(d[ok] / float(saturation_m), 1.0)
    # a free cell the wave never reached (no obstacle in its component) is fully fast
    W[ok & ~np.isfinite(d)] = 1.0
    return W


def arrival_map(W, goal, *, spacing, mask=None, stop_at=None) -> np.ndarray:
    """Second FM² potential: arrival time of a wave from the goal at speed ``W``.

    Parameters
    ----------
    W : (nx, ny) or (nx, ny, nz) float array, dimensionless
        Speed, >= 0; 0 is an obstacle. Usually :func:`velocity_map`.
    goal : sequence of ndim float (metres) or bool array of W's shape
        The goal as a metric point (the wave starts from its nearest cell) or as a set of source
        cells.
    spacing : float or sequence of float, metres
    mask : bool array of W's shape, optional
        Cells the wave may enter; others stay inf.
    stop_at : sequence of ndim float (metres) or bool array of W's shape, optional
        The march may stop once these cells are frozen. For a metric point, its nearest cell and
        the corners of the cell it lies in are used, so the descent from it has finite values
        around it. Cells frozen later stay inf.

    Returns
    -------
    D : float64 array of W's shape, seconds at unit speed (metres / speed)
        0 at the goal cell, inf where unreached, on obstacles, outside the mask and beyond
        ``stop_at``.

    Raises
    ------
    InfeasibleError
        The goal cell is an obstacle (``W == 0``) or outside the mask.

    References
    ----------
    Paper §2 (potential D), §3.1 step 10 (stop when the wave reaches the start), Sethian 1996.
    """
    from fm2plan.numerics import fmm

    W = _grid_array(W, "W", dtype=float)
    h = _spacing(spacing, W.ndim)
    m = _mask(mask, W.shape)
    if not np.all(np.isfinite(W)) or np.any(W < 0):
        raise InputError("W must be finite and >= 0", "W")
    usable = W > 0 if m is None else (W > 0) & m
    if isinstance(goal, np.ndarray) and goal.dtype == bool:
        src = _mask(goal, W.shape, "goal")
        if not (src & usable).any():
            raise InfeasibleError("every goal cell is inside an obstacle or outside the mask")
        src = src & usable
    else:
        gi = _nearest_cell(_index_point(goal, h, W.shape, "goal"), W.shape)
        if not usable[gi]:
            raise InfeasibleError(f"goal {_fmt(goal)} is inside an obstacle or outside the mask")
        src = np.zeros(W.shape, dtype=bool)
        src[gi] = True
    stop = None
    if stop_at is not None:
        if isinstance(stop_at, np.ndarray) and stop_at.dtype == bool:
            stop = _mask(stop_at, W.shape, "stop_at") & usable
        else:
            sp = _index_point(stop_at, h, W.shape, "stop_at")
            stop = np.zeros(W.shape, dtype=bool)
            lo = [min(max(int(math.floor(v)), 0), max(n - 2, 0)) for v, n in zip(sp, W.shape)]
            sl = tuple(slice(l0, min(l0 + 2, n)) for l0, n in zip(lo, W.shape))
            stop[sl] = True
            stop[_nearest_cell(sp, W.shape)] = True
            stop &= usable
        if not stop.any():
            stop = None
    D = fmm.travel_time(W, src, spacing=h, mask=m, stop_at=stop)
    return np.asarray(D, dtype=float)


def geodesic(D, start, goal, *, spacing, step: float = 0.5) -> np.ndarray:
    """Gradient-descent path on an arrival-time map, from ``start`` to ``goal``.

    Parameters
    ----------
    D : (nx, ny) or (nx, ny, nz) float array
        Arrival time from the goal (inf where unreached), e.g. :func:`arrival_map`.
    start, goal : sequence of ndim float, metres
        Metric points; ``goal`` should be the point ``D`` was computed from.
    spacing : float or sequence of float, metres
    step : float, cells
        Length of one descent step in units of the smallest cell size (0 < step <= 1).

    Returns
    -------
    path : (n, ndim) float64 array, metres
        Points from exactly ``start`` to exactly ``goal``, about ``step * min(spacing)`` apart
        (sub-cell positions, not cell centres); a single point when ``start == goal``.

    Raises
    ------
    InfeasibleError
        ``D`` is inf at the start's nearest cell (the goal is unreachable), or the descent did not
        arrive within the iteration cap.

    Notes
    -----
    Numba kernel :func:`fm2plan._kernels.descent._descend`:

    1. The gradient at a point is the multilinear interpolation of the node gradients of the
       finite corners of its cell (central differences, one-sided next to inf neighbours, i.e.
       the faces of obstacles, masks and unreached regions).
    2. Heun (RK2) steps of metric length ``step * min(spacing)`` along the normalised negative
       gradient; a step whose nearest cell has inf ``D`` is rejected.
    3. On a plateau, a rejected step or when the interpolated ``D`` stops decreasing, one discrete
       step to the face neighbour with the least ``D``: FMM gives every frozen non-source cell a
       lower face neighbour (there are no local minima), so the descent always arrives.
    4. Within one cell (max-norm) of the goal, when the straight segment to it (sampled every
       0.1 cell) stays on finite cells, the goal itself is appended (snap). A local minimum of
       ``D`` within 3 cells of the goal (a source, or the exact start band of the FMM where
       ``W`` varies) is finished the same way, on points ``step`` apart.
    5. Cap: ``4 D(start) / step_length + 20 * diagonal_cells / step + 64`` iterations
       (``D(start)`` bounds the geodesic's length since ``W <= 1``).
    """
    D = _grid_array(D, "D", dtype=float)
    h = _spacing(spacing, D.ndim)
    if not (np.isfinite(step) and 0 < step <= 1):
        raise InputError(f"step must be in (0, 1] cells, got {step!r}", "step")
    s = _index_point(start, h, D.shape, "start")
    g = _index_point(goal, h, D.shape, "goal")
    d0 = D[_nearest_cell(s, D.shape)]
    if not np.isfinite(d0):
        raise InfeasibleError(f"goal {_fmt(goal)} is unreachable from start {_fmt(start)}")
    if not np.isfinite(D[_nearest_cell(g, D.shape)]):
        raise InfeasibleError(f"goal {_fmt(goal)} lies on an unreached cell of D")

    from fm2plan._kernels.descent import ARRIVED, CAP, _descend

    ndim = D.ndim
    D3 = np.ascontiguousarray(D if ndim == 3 else D[:, :, None])
    h3 = np.ones(3)
    h3[:ndim] = h
    s3 = np.zeros(3)
    s3[:ndim] = s
    g3 = np.zeros(3)
    g3[:ndim] = g
    steplen = float(step * h.min())
    diag = math.sqrt(sum(n * n for n in D.shape))
    max_iter = int(min(4.0 * d0 / steplen, 4.0 * D.size / step) + 20.0 * diag / step + 64)
    # fixed-size buffer, the descent resumed from its last point while the cap allows: memory
    # stays bounded whatever the cap; room is kept for a straight finish (<= 3 cells per axis)
    reserve = int(math.ceil(3.0 * float(np.linalg.norm(h3)) / steplen)) + 2
    rows = min(max_iter, _CHUNK) + reserve + 2
    out = np.empty((rows, 3))
    pieces = []
    left = max_iter
    p = s3
    while True:
        it = min(left, rows - reserve - 2)
        n, status = _descend(D3, h3, p, g3, steplen, it, out)
        pieces.append(out[(1 if pieces else 0) : n, :ndim].copy())
        left -= it
        if status != CAP or left <= 0:
            break
        p = out[n - 1].copy()
    if status != ARRIVED:
        why = "iteration cap reached" if status == CAP else "stuck at a minimum away from the goal"
        raise InfeasibleError(f"geodesic descent from {_fmt(start)} did not arrive at {_fmt(goal)} ({why})")
    pts = np.concatenate(pieces) if len(pieces) > 1 else pieces[0]
    if np.any(np.abs(pts[-1] - g) > 1e-12):
        pts = np.vstack([pts, g[None, :]])
    path = pts * h
    path[0] = np.asarray(start, float).reshape(-1)
    path[-1] = np.asarray(goal, float).reshape(-1)
    if log.isEnabledFor(logging.DEBUG):
        centres = int(np.all(pts == np.round(pts), axis=1).sum())
        log.debug(
            "geodesic: %d points (%d on cell centres: discrete fallback steps), cap %d",
            len(path),
            centres,
            max_iter,
        )
    return path


def plan(free, start, goal, *, spacing, saturation_m: float, mask=None) -> np.ndarray:
    """FM² path from ``start`` to ``goal`` on an obstacle map: W, then D, then the geodesic.

    Parameters
    ----------
    free : (nx, ny) or (nx, ny, nz) bool array
        True on free cells.
    start, goal : sequence of ndim float, metres
        Metric points (cell index × spacing).
    spacing : float or sequence of float, metres
    saturation_m : float, metres
        Saturation distance of the velocity map (see :func:`velocity_map`).
    mask : bool array of the same shape, optional
        Usable cells (a tube); outside counts as obstacle.

    Returns
    -------
    path : (n, ndim) float64 array, metres
        From exactly ``start`` to exactly ``goal``.

    Raises
    ------
    InfeasibleError
        The start or goal is inside an obstacle or outside the mask, or the goal is unreachable
        from the start.

    Notes
    -----
    :func:`velocity_map`, :func:`arrival_map` with ``stop_at=start`` (paper §3.1 step 10), then
    :func:`geodesic` (paper §3.2 steps 1–4).
    """
    free = _grid_array(free, "free").astype(bool)
    h = _spacing(spacing, free.ndim)
    m = _mask(mask, free.shape)
    usable = free if m is None else free & m
    for name, pt in (("start", start), ("goal", goal)):
        c = _nearest_cell(_index_point(pt, h, free.shape, name), free.shape)
        if not usable[c]:
            where = "an obstacle" if free[c] == 0 else "outside the mask"
            raise InfeasibleError(f"{name} {_fmt(pt)} is inside {where} (cell {c})")
    W = velocity_map(free, spacing=h, saturation_m=saturation_m, mask=m)
    D = arrival_map(W, goal, spacing=h, mask=m, stop_at=start)
    if not np.isfinite(D[_nearest_cell(_index_point(start, h, free.shape, "start"), free.shape)]):
        raise InfeasibleError(
            f"goal {_fmt(goal)} is unreachable from start {_fmt(start)} (no free connection)"
        )
    return geodesic(D, start, goal, spacing=h)
