"""Fast Marching Method: arrival times of a front on a 2D or 3D grid (Sethian 1996).

The public functions coerce and validate their inputs, allocate the output and the cell states,
and call the jitted kernels of :mod:`fm2plan._kernels.fmm` (imported on first call, so importing
this module compiles nothing).

Array convention: ``[ix, iy(, iz)]``, axis 0 east, axis 1 north, axis 2 up (``docs/CONTRACTS.md``);
``spacing`` gives the cell size per axis in metres, so times are in seconds for speeds in m/s.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np

from fm2plan.errors import InputError

log = logging.getLogger(__name__)

__all__ = ["distance", "grid_spacing", "travel_time"]

# Chebyshev radius of the exact start band per scheme order (see ``_kernels.fmm._start_band``).
# travel_time() gives it to every source while the band stays within _BAND_WORK cell visits per
# grid cell (or 64 full bands, whichever is more), else the largest radius that fits; distance()
# gives it to at most 64 obstacle cells, radius 1 beyond (an obstacle is a region whose front is
# locally flat; the face and diagonal neighbours get exact values).
_BAND_RADIUS = {1: 12, 2: 2}
_POINT_SOURCES = 64
_BAND_WORK = 8
# A uniform speed outside this range is marched at its mantissa (a power of two scaled out of
# it, exactly): 1 / speed**2 would overflow or lose bits as a subnormal.
_SPEED_RANGE = (1e-150, 1e150)
# Cell states, the same values as in ``fm2plan._kernels.fmm`` (kept here so that importing this
# module does not import numba).
_OUT, _FAR, _STOP = 0, 2, 4
_NO_VALUES = np.empty(0)


def travel_time(
    speed: np.ndarray,
    sources: np.ndarray,
    *,
    spacing: float | Sequence[float] = 1.0,
    order: int = 2,
    mask: np.ndarray | None = None,
    stop_at: np.ndarray | None = None,
) -> np.ndarray:
    """Arrival time of a front leaving ``sources`` at local ``speed`` (Fast Marching).

    Solves the eikonal equation ``|grad T| F = 1`` with ``T = 0`` on the sources.

    Parameters
    ----------
    speed : ndarray, shape (n0, n1) or (n0, n1, n2), float
        Front speed per cell, m/s (any unit of length per time consistent with ``spacing``).
        ``> 0`` where travel is allowed, ``0`` for obstacles. Negative, NaN or infinite values
        are rejected.
    sources : ndarray, bool of ``speed.shape`` or int of shape (k, ndim)
        Cells where ``T = 0``. Each must have ``speed > 0`` (and lie in ``mask``).
    spacing : float or sequence of float, optional
        Cell size, metres; one value or one per axis. Default 1.
    order : {1, 2}, optional
        Order of the upwind finite differences. Default 2; second order falls back to first
        order per cell where its stencil is not available or its update is not causal.
    mask : ndarray, bool of ``speed.shape``, optional
        Cells that may be computed. The others stay ``inf`` and are never read or written; work
        then scales with the number of masked cells (plus one pass to allocate the output).
    stop_at : ndarray, bool of ``speed.shape`` or int of shape (k, ndim), optional
        Stop the march as soon as all of these cells are frozen (final). Cells not yet frozen
        then stay ``inf``. Stop cells that cannot be computed (speed 0, outside the mask) are
        ignored; one in a region the front cannot reach makes the march run to completion.

    Returns
    -------
    ndarray, shape of ``speed``, float64
        Arrival times, seconds (``spacing / speed`` units); ``inf`` where the front does not
        arrive (obstacles, outside the mask, unreachable, beyond the stop front).

    Raises
    ------
    InputError
        On a wrong shape, dimension, dtype, order or spacing; a negative, NaN or infinite speed;
        a source out of bounds, on speed 0 or outside the mask; no source at all.

    Notes
    -----
    1. States: FAR where ``speed > 0`` (in ``mask``), OUT elsewhere (never touched again).
    2. Sources get ``T = 0``; every computable cell within Chebyshev distance 12 (order 1) or 2
       (order 2) of a point source gets the straight-line time ``|d| (1/F_s + 1/F) / 2`` (exact
       for a constant speed: the *exact start band*), which removes the diagonal bias of a front
       started from a single cell. The first-order error grows with the log of the distance
       over the band radius, so order 1 gets the wider band: 0.53 % instead of 0.82 % mean
       error beyond 100 cells in 3D (scikit-fmm: 1.06 %). The radius shrinks to the largest
       ball over which the speed equals the source speed (at least 1: the face and diagonal
       neighbours). Every source gets the band, however many there are, as long as the bands
       cost at most 8 cell visits per grid cell (or 64 full bands, if more); beyond that the
       radius shrinks until they do (a source region pays for its boundary cells only: sources
       with no computable non-source face neighbour seed no band). Band cells may only be
       lowered by first-order updates (the second-order stencil is inaccurate at the source
       singularity).
    3. Dijkstra-like march: freeze the smallest tentative cell (indexed 8-ary heap with
       decrease-key) and recompute its face neighbours from their frozen neighbours by the upwind
       quadratic
       ``sum_axes k_a (T - v_a)^2 = 1 / F^2`` (first order: ``v = t1``, ``k = 1/h^2``; second
       order: ``v = (4 t1 - t2) / 3``, ``k = 9 / (4 h^2)`` where two upwind cells are frozen and
       ``t2 <= t1``), over the axes whose value is below the solution. A second-order value
       that is below the value just frozen (not causal) or above ``t1 + h / F`` on some axis is
       replaced by the first-order one: this keeps order 2 robust on low and sharply varying
       speeds and keeps ``T`` never above the 4-connected (6 in 3D) grid Dijkstra time.
    4. Order 2 does not depend on ties (which of two equal keys is popped first), so a
       symmetric input gives a symmetric answer: the cells of equal value (to a relative
       1e-10) are frozen as one batch before any neighbour is recomputed; when a cell freezes,
       the TRIAL cells two steps beyond it along each axis are recomputed too (their stencil on
       that axis has just become complete, as in scikit-fmm); where both neighbours along an
       axis are equal, the stencil beyond the one giving the smaller extrapolated value is
       used; and ``t2 <= t1``, causality and the ``t1 + h / F`` bound are tested to the same
       1e-10, so that values equal but for rounding (mirror images computed in another order,
       a straight front whose second-order value is ``t1 + h / F``) take the same branch: the
       result is then also invariant, to rounding, under a scaling of the spacing or the speed.
       Order 1 needs none of this: its update only falls as cells freeze, whatever their order.

    A uniform speed below 1e-150 or above 1e150 (whose ``1 / F^2`` would overflow or lose
    bits) is marched at its mantissa and the times scaled back by the power of two, exactly:
    times stay finite down to the smallest positive speed.

    Work and memory: ``T`` and the int32 states are full-size (one pass each); with a ``mask``
    every other pass (validation, state set-up, the march) visits only the masked cells. A
    uniform speed is detected in the state pass and marched as a scalar.

    References
    ----------
    .. [1] J. A. Sethian, "A fast marching level set method for monotonically advancing fronts",
       PNAS 93(4), 1591-1595, 1996.
    .. [2] J. A. Sethian, *Level Set Methods and Fast Marching Methods*, 2nd ed., ch. 8
       (second-order scheme), Cambridge University Press, 1999.
    """
    speed = _as_speed(speed)
    shape = speed.shape
    if speed.size >= 2**31 - 1:
        raise InputError(f"grid of {speed.size} cells is too large (limit 2**31 - 2)", "speed")
    ndim = speed.ndim
    h = grid_spacing(spacing, ndim)
    order = _order(order)
    flat_speed = speed.reshape(-1)
    cells = _mask_cells(mask, shape)
    state, uniform = _states(flat_speed, cells, shape)
    src = _cells(sources, shape, "sources")
    if src.size == 0:
        raise InputError("no source cell", "sources")
    bad = src[(state[src] & 3) == _OUT]
    if bad.size:
        where = "speed is 0" if cells is None or flat_speed[bad[0]] == 0 else "outside the mask"
        raise InputError(
            f"source {tuple(int(v) for v in np.unravel_index(bad[0], shape))} cannot be computed ({where})",
            "sources",
        )
    T = np.full(flat_speed.shape[0], np.inf)
    nstop = _mark_stops(stop_at, shape, state)
    radius = _band_radius(order, src.size, T.size, len(shape))
    if uniform is not None:  # one speed everywhere: march with a scalar (same numbers)
        scale = 0
        if not _SPEED_RANGE[0] < uniform < _SPEED_RANGE[1]:
            uniform, scale = np.frexp(uniform)  # uniform = mantissa * 2**scale, exactly
        _run(T, state, np.array([uniform]), 0, shape, h, order, src, nstop, radius)
        if scale:
            T = np.ldexp(T, -int(scale))  # T of the true speed, as exact as the march
    else:
        _run(T, state, flat_speed, 1, shape, h, order, src, nstop, radius)
    return T.reshape(shape)


def distance(
    obstacles: np.ndarray,
    *,
    spacing: float | Sequence[float] = 1.0,
    order: int = 2,
    mask: np.ndarray | None = None,
) -> np.ndarray:
    """Distance to the nearest obstacle cell (Fast Marching at unit speed).

    The first wave of Fast Marching Square: every obstacle cell is a source.

    Parameters
    ----------
    obstacles : ndarray, bool, shape (n0, n1) or (n0, n1, n2)
        True on obstacle cells.
    spacing : float or sequence of float, optional
        Cell size, metres; one value or one per axis. Default 1.
    order : {1, 2}, optional
        Scheme order, as in :func:`travel_time`. Default 2.
    mask : ndarray, bool of ``obstacles.shape``, optional
        Cells that may be computed; obstacles outside the mask are ignored and the cells outside
        stay ``inf``.

    Returns
    -------
    ndarray, shape of ``obstacles``, float64
        Distance from the centre of the nearest obstacle cell, metres along the front (0 on
        obstacles). All ``inf`` if there is no obstacle (in the mask).

    Raises
    ------
    InputError
        On a wrong shape, dimension, order or spacing.

    Notes
    -----
    Same march as :func:`travel_time` with one constant speed (no speed array is allocated).
    Interior obstacle cells, whose face neighbours are all obstacles, do not seed a start band.
    Obstacles are regions, not points: with more than 64 obstacle cells the start band has
    radius 1 (a region's front is locally flat; the face and diagonal neighbours of its cells get
    exact values). For the distance to many *points*, use :func:`travel_time` at unit speed,
    which gives every point the full band. For the signed distance to the zero level set of a
    function, see :func:`fm2plan.numerics.levelset.distance`.
    """
    obstacles = np.asarray(obstacles)
    if obstacles.ndim not in (2, 3):
        raise InputError(f"obstacles must be 2D or 3D, got {obstacles.ndim}D", "obstacles")
    if obstacles.dtype != bool:
        raise InputError(f"obstacles must be a boolean array, got {obstacles.dtype}", "obstacles")
    shape = obstacles.shape
    if obstacles.size >= 2**31 - 1:
        raise InputError(f"grid of {obstacles.size} cells is too large (limit 2**31 - 2)", "obstacles")
    h = grid_spacing(spacing, obstacles.ndim)
    order = _order(order)
    one = np.ones(1)
    cells = _mask_cells(mask, shape)
    if cells is None:
        state = np.full(obstacles.size, _FAR, dtype=np.int32)
        src = np.flatnonzero(obstacles)
    else:
        state = np.zeros(obstacles.size, dtype=np.int32)  # OUT; pages untouched outside the mask
        state[cells] = _FAR
        src = cells[obstacles.reshape(-1)[cells]]
    T = np.full(obstacles.size, np.inf)
    if src.size:
        radius = _BAND_RADIUS[order] if src.size <= _POINT_SOURCES else 1
        _run(T, state, one, 0, shape, h, order, src, 0, radius)
    return T.reshape(shape)


# --- helpers ----------------------------------------------------------------------------------


def _band_radius(order, nsrc, ncell, ndim) -> int:
    """Start-band radius of travel_time(): the full one while ``nsrc`` bands stay affordable."""
    full = _BAND_RADIUS[order]
    budget = max(_BAND_WORK * ncell, _POINT_SOURCES * (2 * full + 1) ** ndim)
    radius = full
    while radius > 1 and nsrc * (2 * radius + 1) ** ndim > budget:
        radius -= 1
    return radius


def _run(T, state, flat_speed, sstride, shape, h, order, src, nstop, radius):
    from fm2plan._kernels import fmm as k

    shape3 = np.ones(3, dtype=np.int64)
    shape3[: len(shape)] = shape
    h3 = np.ones(3)
    h3[: len(shape)] = h
    # The heap holds at most one entry per cell; only on a grid larger than the heap limit could
    # the sources and their start band (which are put on the heap before the march checks its
    # size) overflow the heap positions kept in the int32 state word.
    band = src.size * (2 * radius + 1) ** len(shape)
    if T.size >= k.MAX_HEAP - 1024 and band >= k.MAX_HEAP - 1024:
        raise InputError(
            f"{src.size} source cells on a grid of {T.size} cells: their start band "
            f"could exceed the front limit of {k.MAX_HEAP} cells",
            "sources",
        )
    frozen = k.march(
        T,
        state,
        flat_speed,
        sstride,
        shape3,
        h3,
        len(shape),
        order,
        src.astype(np.int64, copy=False),
        _NO_VALUES,
        radius,
        nstop,
        np.inf,
    )
    if frozen < 0:
        raise InputError(f"the front outgrew {k.MAX_HEAP} cells; use a mask or a coarser grid", "speed")
    log.debug("fmm: %d of %d cells frozen (order %d)", frozen, T.size, order)


def _as_speed(speed) -> np.ndarray:
    speed = np.asarray(speed)
    if speed.ndim not in (2, 3):
        raise InputError(f"speed must be 2D or 3D, got {speed.ndim}D", "speed")
    if speed.dtype == bool or not (
        np.issubdtype(speed.dtype, np.floating) or np.issubdtype(speed.dtype, np.integer)
    ):
        raise InputError(f"speed must be a real number array, got {speed.dtype}", "speed")
    if min(speed.shape) < 1:
        raise InputError(f"speed is empty (shape {speed.shape})", "speed")
    return np.ascontiguousarray(speed, dtype=np.float64)


def grid_spacing(spacing, ndim: int) -> np.ndarray:
    """The grid spacing per axis, ``(ndim,)`` float64 > 0, from a scalar or one value per axis
    (the one rule of both Fast Marching waves, :mod:`fm2plan.numerics.fm2` included)."""
    h = np.asarray(spacing, dtype=np.float64).reshape(-1)
    if h.size == 1:
        h = np.repeat(h, ndim)
    if h.size != ndim:
        raise InputError(f"spacing needs 1 or {ndim} values, got {h.size}", "spacing")
    if not np.all(np.isfinite(h)) or np.any(h <= 0):
        raise InputError(f"spacing must be finite and > 0, got {tuple(h.tolist())}", "spacing")
    return h


def _order(order) -> int:
    if order not in (1, 2) or isinstance(order, bool):
        raise InputError(f"order must be 1 or 2, got {order!r}", "order")
    return int(order)


def _mask_cells(mask, shape) -> np.ndarray | None:
    """Flat indices of the masked cells, or None without a mask."""
    if mask is None:
        return None
    mask = np.asarray(mask)
    if mask.shape != tuple(shape):
        raise InputError(f"mask shape {mask.shape} differs from the grid shape {tuple(shape)}", "mask")
    if mask.dtype != bool:
        raise InputError(f"mask must be a boolean array, got {mask.dtype}", "mask")
    return np.flatnonzero(mask)


def _states(flat_speed, cells, shape) -> tuple[np.ndarray, float | None]:
    """Cell states from the speed (and mask), and the speed if it is one value everywhere."""
    from fm2plan._kernels import fmm as k

    if cells is None:
        state = np.empty(flat_speed.shape[0], dtype=np.int32)
        bad, uniform, value = k.init_state_all(flat_speed, state)
    else:
        state = np.zeros(flat_speed.shape[0], dtype=np.int32)  # OUT; pages untouched outside the mask
        bad, uniform, value = k.init_state_masked(flat_speed, cells.astype(np.int64, copy=False), state)
    if bad >= 0:
        cell = tuple(int(v) for v in np.unravel_index(bad, shape))
        raise InputError(f"speed must be finite and >= 0, got {flat_speed[bad]} at cell {cell}", "speed")
    return state, (float(value) if uniform and value > 0 else None)


def _cells(cells, shape, name: str) -> np.ndarray:
    """Flat indices from a boolean array of ``shape`` or an (n, ndim) integer array."""
    cells = np.asarray(cells)
    if cells.dtype == bool:
        if cells.shape != tuple(shape):
            raise InputError(f"{name} shape {cells.shape} differs from the grid shape {tuple(shape)}", name)
        return np.flatnonzero(cells)
    if not np.issubdtype(cells.dtype, np.integer):
        raise InputError(
            f"{name} must be a boolean array or (n, {len(shape)}) integer indices, got {cells.dtype}", name
        )
    if cells.ndim == 1 and cells.size == len(shape):
        cells = cells.reshape(1, -1)
    if cells.ndim != 2 or cells.shape[1] != len(shape):
        raise InputError(f"{name} indices must have shape (n, {len(shape)}), got {cells.shape}", name)
    dims = np.asarray(shape)
    outside = np.any((cells < 0) | (cells >= dims), axis=1)
    if outside.any():
        raise InputError(
            f"{name} cell {tuple(int(v) for v in cells[outside][0])} is outside the grid {tuple(shape)}", name
        )
    return np.ravel_multi_index(tuple(cells.T), shape).astype(np.int64)


def _mark_stops(stop_at, shape, state) -> int:
    if stop_at is None:
        return 0
    stop = np.unique(_cells(stop_at, shape, "stop_at"))
    stop = stop[(state[stop] & 3) != _OUT]
    state[stop] |= _STOP
    return int(stop.size)
