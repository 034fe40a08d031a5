"""Signed distance and travel time from the zero level set of a function, as scikit-fmm computes them.

:func:`distance` and :func:`travel_time` take scikit-fmm's arguments and return its kind of
result (``skfmm.distance(phi, dx, order=..., narrow=...)``, ``skfmm.travel_time(phi, speed,
...)``), computed by the Fast Marching kernels of :mod:`fm2plan._kernels.fmm` (the same march as
:func:`fm2plan.numerics.fmm.travel_time`, which starts from source *cells* instead). A scikit-fmm
user can write ``from fm2plan.numerics import levelset as skfmm`` for the features listed below.

The front starts from the zero contour of ``phi``, located between cells by linear interpolation
(the cells next to it get their distance to it, fixed), and is marched outwards on both sides.
Array convention as in scikit-fmm: ``phi[i0, i1(, i2)]`` with ``dx[a]`` the cell size along axis
``a``.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np

from fm2plan.errors import InputError

log = logging.getLogger(__name__)

__all__ = ["distance", "travel_time"]

# Speeds below the machine epsilon are treated as 0 (masked), as scikit-fmm does.
_SPEED_EPS = np.finfo(np.float64).eps


def distance(phi, dx: float | Sequence[float] = 1.0, order: int = 2, narrow: float = 0.0):
    """Signed distance from the zero contour of ``phi`` (scikit-fmm's ``distance``).

    Parameters
    ----------
    phi : array_like or numpy.ma.MaskedArray, shape (n0,), (n0, n1) or (n0, n1, n2), float
        Level-set function: the boundary is its zero contour, the sign of the result is its
        sign. Masked cells are neither computed nor read (walls of the domain).
    dx : float or sequence of float, optional
        Cell size, one value or one per axis, > 0. Default 1.
    order : {1, 2}, optional
        Order of the upwind finite differences. Default 2.
    narrow : float, optional
        Half-width of a narrow band, >= 0: the march stops before freezing a distance above it
        and the cells beyond are masked. 0 (default): no limit.

    Returns
    -------
    ndarray or numpy.ma.MaskedArray, shape of ``phi``, float64
        Signed distance to the zero contour, in the units of ``dx``: negative where
        ``phi < 0``. A masked array (data 0 under the mask) if some cell was not computed
        (masked, beyond ``narrow``, or in a region with no zero contour), else a plain array.

    Raises
    ------
    InputError
        On a wrong dimension (only 1 to 3 axes), dtype, ``dx``, ``order`` or ``narrow``; a NaN or
        infinite ``phi``; no zero contour in ``phi``.

    Notes
    -----
    1. Initial values (fixed): 0 where ``phi == 0``; on each cell with a face neighbour of the
       other sign, per axis the smallest ``dx_a phi / (phi - phi_n)`` over such neighbours,
       ``d_a``, combined as ``1 / sqrt(sum_a 1 / d_a^2)``.
    2. Each side is marched from the fixed cells (those of the other side taking part with their
       negative value, so that a second-order stencil across the contour extrapolates the signed
       function), first or second order, with the neighbour and tie rules of
       :func:`fm2plan.numerics.fmm.travel_time` (Sethian 1996).

    Differences from scikit-fmm: its ``periodic`` boundaries, ``extension_velocities`` and
    ``self_test`` are not supported, nor arrays of more than 3 axes. Errors are
    :class:`fm2plan.errors.InputError` (not ``ValueError``). The update solves the quadratic
    over the upwind axes only (those below the solution) and keeps a second-order value only if
    causal, so values can differ from scikit-fmm's by the schemes' discretisation error; on
    scikit-fmm's own examples they agree to its test tolerances (``tests/test_fmm_peer.py``).

    References
    ----------
    .. [1] J. A. Sethian, "A fast marching level set method for monotonically advancing fronts",
       PNAS 93(4), 1591-1595, 1996.
    .. [2] scikit-fmm, https://github.com/scikit-fmm/scikit-fmm (``skfmm.distance``).
    """
    return _levelset(phi, None, dx, order, narrow, signed=True)


def travel_time(phi, speed, dx: float | Sequence[float] = 1.0, order: int = 2, narrow: float = 0.0):
    """Travel time from the zero contour of ``phi`` at local ``speed`` (scikit-fmm's ``travel_time``).

    Parameters
    ----------
    phi : array_like or numpy.ma.MaskedArray, shape (n0,), (n0, n1) or (n0, n1, n2), float
        Level-set function whose zero contour is the start of the front; masked cells are
        neither computed nor read.
    speed : array_like or numpy.ma.MaskedArray, shape of ``phi``, float
        Front speed per cell (length per time in the units of ``dx``). Cells with a speed below
        the machine epsilon (2.2e-16), or masked, are masked like masked ``phi`` cells, as
        scikit-fmm does (its overflow guard).
    dx : float or sequence of float, optional
        Cell size, one value or one per axis, > 0. Default 1.
    order : {1, 2}, optional
        Order of the upwind finite differences. Default 2.
    narrow : float, optional
        Largest travel time to compute, >= 0; the cells beyond are masked. 0 (default): no
        limit.

    Returns
    -------
    ndarray or numpy.ma.MaskedArray, shape of ``phi``, float64
        Travel time (>= 0 on both sides of the contour). A masked array (data 0 under the mask)
        if some cell was not computed (masked, speed below epsilon, beyond ``narrow``,
        unreachable), else a plain array.

    Raises
    ------
    InputError
        As :func:`distance`, and on a ``speed`` of another shape, a non-numeric or NaN speed.

    Notes
    -----
    As :func:`distance`, with initial values ``d / speed`` on the cells next to the contour and
    the update ``sum_a k_a (T - v_a)^2 = 1 / speed^2``. The cells of the other side take part
    in a second-order stencil across the contour with their time negated, as in scikit-fmm.

    Not supported (scikit-fmm has them): ``periodic`` boundaries, ``extension_velocities``,
    ``self_test``, more than 3 axes. A masked ``speed`` is honoured (scikit-fmm ignores its
    mask).

    References
    ----------
    .. [1] J. A. Sethian, *Level Set Methods and Fast Marching Methods*, 2nd ed., ch. 8,
       Cambridge University Press, 1999.
    .. [2] scikit-fmm, https://github.com/scikit-fmm/scikit-fmm (``skfmm.travel_time``).
    """
    return _levelset(phi, speed, dx, order, narrow, signed=False)


# --- helpers ----------------------------------------------------------------------------------


def _levelset(phi, speed, dx, order, narrow, *, signed):
    from fm2plan._kernels import fmm as k

    phi, ok = _as_phi(phi)
    shape_in = phi.shape
    if phi.ndim == 1:  # the 2D kernel on an (n, 1) grid
        phi = phi[:, None]
        ok = None if ok is None else ok[:, None]
    h = _dx(dx, len(shape_in))
    h2 = np.append(h, 1.0) if len(shape_in) == 1 else h
    if order not in (1, 2) or isinstance(order, bool):
        raise InputError(f"order must be 1 or 2, got {order!r}", "order")
    narrow = float(narrow)
    if not narrow >= 0.0:
        raise InputError(f"narrow must be >= 0, got {narrow!r}", "narrow")
    if phi.size >= 2**31 - 1:
        raise InputError(f"grid of {phi.size} cells is too large (limit 2**31 - 2)", "phi")
    F = None
    if speed is not None:
        F, fok = _as_speed(speed, shape_in)
        F = F.reshape(phi.shape)
        fok = fok.reshape(phi.shape)
        ok = fok if ok is None else ok & fok

    flat = phi.reshape(-1)
    okf = None if ok is None else ok.reshape(-1)
    zero = np.flatnonzero(flat == 0.0)
    if okf is not None:
        zero = zero[okf[zero]]
    border, d = _contour_distance(phi, ok, h2)
    if zero.size == 0 and border.size == 0:
        raise InputError("the array phi contains no zero contour (no zero level set)", "phi")
    if F is not None:
        d /= F.reshape(-1)[border]
    uniform = F is None or _uniform(F, ok)
    if F is None:
        flat_speed = np.ones(1)
    elif uniform:
        flat_speed = F.reshape(-1)[border[:1] if border.size else zero[:1]].copy()
    else:
        flat_speed = F.reshape(-1)
    shape3 = np.ones(3, dtype=np.int64)
    shape3[: phi.ndim] = phi.shape
    h3 = np.ones(3)
    h3[: phi.ndim] = h2
    tmax = narrow if narrow > 0.0 else np.inf

    # Fixed cells: the zero cells (0) and the cells next to the contour (d).
    fixed = np.concatenate([zero, border]).astype(np.int64)
    positive = np.concatenate([np.zeros(zero.size, dtype=bool), flat[border] > 0.0])
    dist = np.concatenate([np.zeros(zero.size), d])
    out = np.full(flat.shape[0], np.inf)
    for side in (1.0, -1.0):
        own = flat > 0.0 if side > 0 else flat < 0.0
        if okf is not None:
            own &= okf
        n_border = int(np.count_nonzero(positive[zero.size :] if side > 0 else ~positive[zero.size :]))
        if np.count_nonzero(own) == n_border:
            continue  # no cell to compute on this side
        state = np.zeros(flat.shape[0], dtype=np.int32)  # OUT
        np.copyto(state, k.FAR, where=own)
        state[fixed] = k.FAR
        # the other side's cells take part with their value negated
        values = np.where(positive == (side > 0), dist, -dist)
        values[: zero.size] = 0.0
        T = np.full(flat.shape[0], np.inf)
        frozen = k.march(
            T,
            state,
            flat_speed,
            0 if uniform else 1,
            shape3,
            h3,
            phi.ndim,
            int(order),
            fixed,
            values,
            0,
            0,
            tmax,
        )
        if frozen < 0:
            raise InputError(f"the front outgrew {k.MAX_HEAP} cells", "phi")
        if signed and side < 0:
            np.negative(T, out=T)
        np.copyto(out, T, where=own)
        log.debug("levelset: side %+d, %d of %d cells frozen (order %d)", side, frozen, T.size, order)
    # the fixed cells keep their values (also beyond ``narrow``)
    out[zero] = 0.0
    out[border] = np.where(positive[zero.size :] | (not signed), d, -d)
    out = out.reshape(shape_in)
    done = np.isfinite(out)
    if done.all():
        return out
    out[~done] = 0.0
    return np.ma.MaskedArray(out, ~done)


def _as_phi(phi) -> tuple[np.ndarray, np.ndarray | None]:
    """``phi`` as a float64 array and its usable cells (not masked; None: all)."""
    ok = None
    if isinstance(phi, np.ma.MaskedArray):
        mask = np.ma.getmaskarray(phi)
        data = np.asarray(phi.data)
        if mask.any():
            ok = ~mask
    else:
        data = np.asarray(phi)
    if data.dtype == bool or not (
        np.issubdtype(data.dtype, np.floating) or np.issubdtype(data.dtype, np.integer)
    ):
        raise InputError(f"phi must be an array of real numbers, got {data.dtype}", "phi")
    if data.ndim not in (1, 2, 3):
        raise InputError(f"phi must have 1 to 3 axes, got {data.ndim}", "phi")
    if min(data.shape) < 1:
        raise InputError(f"phi is empty (shape {data.shape})", "phi")
    data = np.ascontiguousarray(data, dtype=np.float64)
    bad = ~np.isfinite(data)
    if ok is not None:
        bad &= ok
    if bad.any():
        raise InputError("phi must be finite (mask the cells to leave out)", "phi")
    return data, ok


def _as_speed(speed, shape) -> tuple[np.ndarray, np.ndarray]:
    """``speed`` as a float64 array of ``shape`` and its usable cells (>= eps, not masked)."""
    mask = np.ma.getmaskarray(speed) if isinstance(speed, np.ma.MaskedArray) else None
    F = np.asarray(speed.data if isinstance(speed, np.ma.MaskedArray) else speed)
    if F.dtype == bool or not (np.issubdtype(F.dtype, np.floating) or np.issubdtype(F.dtype, np.integer)):
        raise InputError(f"speed must be an array of real numbers, got {F.dtype}", "speed")
    if F.shape != tuple(shape):
        raise InputError(f"phi and speed must have the same shape ({tuple(shape)} and {F.shape})", "speed")
    F = np.ascontiguousarray(F, dtype=np.float64)
    bad = ~np.isfinite(F)
    if mask is not None:
        bad &= ~mask
    if bad.any():
        raise InputError("speed must be finite (mask the cells to leave out)", "speed")
    ok = F >= _SPEED_EPS
    if mask is not None:
        ok &= ~mask
    return F, ok


def _uniform(F, ok) -> bool:
    lo = F.min(where=ok, initial=np.inf)
    hi = F.max(where=ok, initial=-np.inf)
    return bool(lo == hi) or lo == np.inf


def _dx(dx, ndim: int) -> np.ndarray:
    h = np.asarray(dx, dtype=np.float64).reshape(-1)
    if h.size == 1:
        h = np.repeat(h, ndim)
    if h.size != ndim:
        raise InputError(f"dx must be of length len(phi.shape) ({ndim}), got {h.size}", "dx")
    if not np.all(np.isfinite(h)) or np.any(h <= 0):
        raise InputError(f"dx must be finite and greater than zero, got {tuple(h.tolist())}", "dx")
    return h


def _contour_distance(phi, ok, h) -> tuple[np.ndarray, np.ndarray]:
    """Flat indices of the cells next to the zero contour, and their distance to it.

    Per axis the smallest linear-interpolation distance ``h_a phi / (phi - phi_n)`` to a face
    neighbour ``n`` of the other sign (both usable; a zero never crosses), combined over the axes
    as ``sqrt(1 / sum_a 1 / d_a^2)`` (scikit-fmm's ``initializeFrozen``). Work beyond the one
    pass per axis and direction is in the number of such cells.
    """
    nd = phi.ndim
    cells, inv = [], []
    for a in range(nd):
        if phi.shape[a] < 2:
            continue
        lo = [slice(None)] * nd
        hi = [slice(None)] * nd
        lo[a] = slice(None, -1)
        hi[a] = slice(1, None)
        idx, dist = [], []
        for c, n, shift in ((tuple(lo), tuple(hi), 0), (tuple(hi), tuple(lo), 1)):
            pc = phi[c]
            pn = phi[n]
            cross = pc * pn < 0.0
            if ok is not None:
                cross &= ok[c] & ok[n]
            where = np.nonzero(cross)
            vc = pc[where]
            vn = pn[where]
            coords = list(where)
            coords[a] = coords[a] + shift
            idx.append(np.ravel_multi_index(tuple(coords), phi.shape))
            dist.append(h[a] * vc / (vc - vn))
        idx = np.concatenate(idx)
        dist = np.concatenate(dist)
        if idx.size == 0:
            continue
        o = np.argsort(idx, kind="stable")
        idx, dist = idx[o], dist[o]
        first = np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])
        dmin = np.minimum.reduceat(dist, first)
        cells.append(idx[first])
        inv.append(1.0 / dmin / dmin)
    if not cells:
        return np.empty(0, dtype=np.int64), np.empty(0)
    idx = np.concatenate(cells)
    inv = np.concatenate(inv)
    o = np.argsort(idx, kind="stable")  # per cell the axes in order, as scikit-fmm sums them
    idx, inv = idx[o], inv[o]
    first = np.flatnonzero(np.r_[True, idx[1:] != idx[:-1]])
    dsum = np.add.reduceat(inv, first)
    return idx[first].astype(np.int64), np.sqrt(1.0 / dsum)
