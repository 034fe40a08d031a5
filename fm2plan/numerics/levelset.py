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


def travel_time(phi, speed, dx: float | Sequence[float] = 1.0, order: int = 2,
                narrow: float = 0.0):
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
        phi, ok = phi[:, None], ok[:, None]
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
        ok &= fok.reshape(phi.shape)

    zero = ok & (phi == 0.0)
    d = _contour_distance(phi, ok, h2)  # inf off the cells next to the contour
    border = np.isfinite(d)
    if not (zero.any() or border.any()):
        raise InputError("the array phi contains no zero contour (no zero level set)", "phi")
    if F is not None:
        d[border] /= F[border]
    uniform = F is None or _uniform(F, ok)
    flat_speed = np.ones(1) if F is None else (F[ok][:1].copy() if uniform else F.reshape(-1))
    shape3 = np.ones(3, dtype=np.int64)
    shape3[: phi.ndim] = phi.shape
    h3 = np.ones(3)
    h3[: phi.ndim] = h2
    tmax = narrow if narrow > 0.0 else np.inf

    out = np.zeros(phi.shape)
    done = zero | border
    out[border] = np.where(phi[border] < 0, -d[border], d[border]) if signed else d[border]
    for side in (1.0, -1.0):
        own = ok & (side * phi > 0.0)
        inner = own & ~border
        if not inner.any():
            continue
        # Fixed cells: the contour's cells, the other side's with their value negated.
        fixed = np.flatnonzero((zero | border).reshape(-1))
        values = np.where((side * phi).reshape(-1)[fixed] > 0, d.reshape(-1)[fixed],
                          -d.reshape(-1)[fixed])
        values[zero.reshape(-1)[fixed]] = 0.0
        state = np.where((own | zero | border).reshape(-1), k.FAR, k.OUT).astype(np.int32)
        T = np.full(phi.size, np.inf)
        frozen = k.march(T, state, flat_speed, 0 if uniform else 1, shape3, h3, phi.ndim,
                         int(order), fixed.astype(np.int64), values, 0, 0, tmax)
        if frozen < 0:
            raise InputError(f"the front outgrew {k.MAX_HEAP} cells", "phi")
        T = T.reshape(phi.shape)
        got = inner & np.isfinite(T)
        out[got] = side * T[got] if signed else T[got]
        done |= got
        log.debug("levelset: side %+d, %d of %d cells frozen (order %d)", side, frozen, T.size, order)
    out = out.reshape(shape_in)
    done = done.reshape(shape_in)
    if done.all():
        return out
    out[~done] = 0.0
    return np.ma.MaskedArray(out, ~done)


def _as_phi(phi) -> tuple[np.ndarray, np.ndarray]:
    """``phi`` as a float64 array and its usable cells (not masked)."""
    if isinstance(phi, np.ma.MaskedArray):
        ok = ~np.ma.getmaskarray(phi)
        data = np.asarray(phi.data)
    else:
        data = np.asarray(phi)
        ok = None
    if data.dtype == bool or not (np.issubdtype(data.dtype, np.floating)
                                  or np.issubdtype(data.dtype, np.integer)):
        raise InputError(f"phi must be an array of real numbers, got {data.dtype}", "phi")
    if data.ndim not in (1, 2, 3):
        raise InputError(f"phi must have 1 to 3 axes, got {data.ndim}", "phi")
    if min(data.shape) < 1:
        raise InputError(f"phi is empty (shape {data.shape})", "phi")
    data = np.ascontiguousarray(data, dtype=np.float64)
    ok = np.ones(data.shape, dtype=bool) if ok is None else ok.copy()
    if not np.all(np.isfinite(data[ok])):
        raise InputError("phi must be finite (mask the cells to leave out)", "phi")
    return data, ok


def _as_speed(speed, shape) -> tuple[np.ndarray, np.ndarray]:
    """``speed`` as a float64 array of ``shape`` and its usable cells (>= eps, not masked)."""
    mask = np.ma.getmaskarray(speed) if isinstance(speed, np.ma.MaskedArray) else None
    F = np.asarray(speed.data if isinstance(speed, np.ma.MaskedArray) else speed)
    if F.dtype == bool or not (np.issubdtype(F.dtype, np.floating)
                               or np.issubdtype(F.dtype, np.integer)):
        raise InputError(f"speed must be an array of real numbers, got {F.dtype}", "speed")
    if F.shape != tuple(shape):
        raise InputError(f"phi and speed must have the same shape ({tuple(shape)} and {F.shape})",
                         "speed")
    F = np.ascontiguousarray(F, dtype=np.float64)
    ok = F >= _SPEED_EPS
    if mask is not None:
        ok &= ~mask
    if np.isnan(F[~mask] if mask is not None else F).any():
        raise InputError("speed must not be NaN", "speed")
    if np.isinf(F[ok]).any():
        raise InputError("speed must be finite", "speed")
    return F, ok


def _uniform(F, ok) -> bool:
    vals = F[ok]
    return vals.size == 0 or bool(np.all(vals == vals[0]))


def _dx(dx, ndim: int) -> np.ndarray:
    h = np.asarray(dx, dtype=np.float64).reshape(-1)
    if h.size == 1:
        h = np.repeat(h, ndim)
    if h.size != ndim:
        raise InputError(f"dx must be of length len(phi.shape) ({ndim}), got {h.size}", "dx")
    if not np.all(np.isfinite(h)) or np.any(h <= 0):
        raise InputError(f"dx must be finite and greater than zero, got {tuple(h.tolist())}", "dx")
    return h


def _contour_distance(phi, ok, h) -> np.ndarray:
    """Distance from each cell next to the zero contour to it (``inf`` elsewhere).

    Per axis the smallest linear-interpolation distance ``h_a phi / (phi - phi_n)`` to a face
    neighbour ``n`` of the other sign (both usable, neither zero), combined over the axes as
    ``sqrt(1 / sum_a 1 / d_a^2)`` (scikit-fmm's ``initializeFrozen``).
    """
    nd = phi.ndim
    dsum = np.zeros(phi.shape)
    live = ok & (phi != 0.0)
    for a in range(nd):
        if phi.shape[a] < 2:
            continue
        best = np.full(phi.shape, np.inf)
        lo = [slice(None)] * nd
        hi = [slice(None)] * nd
        lo[a] = slice(None, -1)
        hi[a] = slice(1, None)
        for c, n in ((tuple(lo), tuple(hi)), (tuple(hi), tuple(lo))):
            pc = phi[c]
            pn = phi[n]
            cross = live[c] & ok[n] & (pc * pn < 0.0)
            with np.errstate(divide="ignore", invalid="ignore"):
                dist = np.where(cross, h[a] * pc / (pc - pn), np.inf)
            view = best[c]
            np.minimum(view, dist, out=view)
        hit = np.isfinite(best)
        dsum[hit] += 1.0 / best[hit] / best[hit]
    out = np.full(phi.shape, np.inf)
    hit = dsum > 0.0
    out[hit] = np.sqrt(1.0 / dsum[hit])
    return out
