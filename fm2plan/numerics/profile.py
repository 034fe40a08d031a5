"""The lowest vertical profile over a floor within slope and curvature limits (a linear programme).

A fixed-wing tracks its height over the ground as closely as its climb and descent slopes let it:
its profile is the lowest one at or above a floor (the ground plus the height asked, and the
minimum height over the highest surface) that climbs at most ``up`` and descends at most ``down``
per metre flown, and whose slope changes by at most ``curvature`` per metre (the vertical
acceleration the vehicle can give it). With the slopes alone that profile is the lower envelope of
cones on the floor, :func:`fm2plan.core.gridops.cone_lift`; the curvature bound makes it a
linear programme, solved by HiGHS (:func:`scipy.optimize.linprog`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["DIP_COST", "lowest_profile"]

#: The cost of a metre below a soft floor, in metres above it (:func:`lowest_profile`).
DIP_COST = 100.0


def lowest_profile(
    floor,
    s,
    *,
    up: float,
    down: float,
    curvature: float,
    top=None,
    hard_floor=None,
) -> tuple[np.ndarray, bool]:
    """The lowest profile over ``floor`` (least area over ``s``) within the slope and curvature limits.

    Parameters
    ----------
    floor : array_like, shape (n,), float, metres
        Lowest allowed height at each point.
    s : array_like, shape (n,), float, metres, strictly increasing
        Distance along the path.
    up, down : float, > 0
        Largest climb and descent per metre of ``s``.
    curvature : float, > 0, 1/m
        Largest change of the slope per metre of ``s`` (either way).
    top : array_like, shape (n,), float, optional
        Highest allowed height at each point (None: none).
    hard_floor : array_like, shape (n,), float, optional
        With it, ``floor`` is a target: the profile may dip below it, never below
        ``hard_floor``, each metre of dip costing ``DIP_COST`` metres of height above (so it
        dips only where the limits or ``top`` leave no other way). None: ``floor`` is hard.

    Returns
    -------
    z : ndarray, shape (n,), float64
        The profile: ``floor <= z`` (and ``z <= top`` when feasible), never below ``floor``.
    feasible : bool
        False when no profile keeps ``top``: ``z`` is then the lowest profile without it (the
        caller finds where it exceeds ``top``).

    Notes
    -----
    Variables ``y = z - floor >= 0``; minimise ``sum(w y)`` (``w`` the trapezoid weights of ``s``)
    subject to ``-down ds <= dz <= up ds`` on every segment and ``|dz_i / ds_i - dz_{i-1} /
    ds_{i-1}| <= curvature (ds_i + ds_{i-1}) / 2`` at every interior point. Without ``top`` it is
    always feasible (a raised constant profile is). Minimising the area is the least total height
    over the floor; with the slope limits only, the solution is the pointwise lowest profile
    (:func:`~fm2plan.core.gridops.cone_lift`). With ``hard_floor`` the variables are ``y = z -
    hard_floor >= 0`` and the dips ``t >= floor - z``, ``t >= 0``, the objective ``sum(w (y +
    DIP_COST t))``.
    """
    from scipy import sparse
    from scipy.optimize import linprog

    f = np.asarray(floor, dtype=np.float64)
    s = np.asarray(s, dtype=np.float64)
    n = f.size
    soft = hard_floor is not None
    base = np.minimum(np.asarray(hard_floor, dtype=np.float64), f) if soft else f
    if n < 3:
        from fm2plan.core.gridops import cone_lift

        z = cone_lift(f, s, down=down, up=up)
        return z, top is None or bool(np.all(z <= np.asarray(top, dtype=np.float64)))
    ds = np.diff(s)
    i = np.arange(n - 1)
    ones = np.ones(n - 1)
    rows, cols = np.concatenate([i, i]), np.concatenate([i, i + 1])
    d1 = sparse.csr_matrix((np.concatenate([-ones, ones]), (rows, cols)), shape=(n - 1, n))
    g = sparse.diags(1.0 / ds) @ d1  # slopes, (n - 1, n)
    d2 = g[1:] - g[:-1]  # slope changes at the interior points, (n - 2, n)
    db = d1 @ base
    c = curvature * 0.5 * (ds[1:] + ds[:-1])
    a_ub = sparse.vstack([d1, -d1, d2, -d2])
    b_ub = np.concatenate([up * ds - db, down * ds + db, c - d2 @ base, c + d2 @ base])
    w = np.zeros(n)
    w[:-1] += 0.5 * ds
    w[1:] += 0.5 * ds
    w = w / w.sum()
    cost = w
    if soft:  # dips t >= f - z = (f - base) - y, as -y - t <= base - f
        eye = sparse.identity(n, format="csr")
        a_ub = sparse.vstack(
            [sparse.hstack([a_ub, sparse.csr_matrix((a_ub.shape[0], n))]), sparse.hstack([-eye, -eye])]
        )
        b_ub = np.concatenate([b_ub, base - f])
        cost = np.concatenate([w, DIP_COST * w])
    a_ub = a_ub.tocsc()
    m = cost.size

    def solve(hi):
        ub = np.full(m, np.inf)
        if hi is not None:
            ub[:n] = hi
        return linprog(cost, A_ub=a_ub, b_ub=b_ub, bounds=np.column_stack([np.zeros(m), ub]), method="highs")

    feasible = True
    res = None
    if top is not None:
        hi = np.asarray(top, dtype=np.float64) - base
        if np.all(hi >= 0.0):
            res = solve(hi)
        if res is None or res.status != 0:
            feasible = False
            res = None
    if res is None:
        res = solve(None)
        if res.status != 0:  # numerically stuck: the slope-limited envelope is a feasible fallback
            from fm2plan.core.gridops import cone_lift

            return cone_lift(f, s, down=down, up=up), feasible
    # HiGHS keeps the constraints to its tolerances: never return below the floor
    return base + np.maximum(res.x[:n], 0.0), feasible
