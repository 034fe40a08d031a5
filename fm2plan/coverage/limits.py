"""The best any plan could do with the same search effort: the yardsticks of POS(t).

Effort by time t is ``Z(t) = W x L(t)``: the sensor's sweep width times the airborne ground track
of all UAVs by then (an area, m²). Two limits bound the probability of success that any plan with
that effort could reach on a probability map of cells:

definite range
    A cookie-cutter sensor finds everything in the area it sweeps, so the best is the mass of
    the densest region of area ``Z``: cells sorted by density, area accumulated against mass
    (the last cell taken in part).
exponential law (Stone, *Theory of Optimal Search*, uniformly optimal plans)
    POD = 1 - exp(-e) for coverage ``e``; the optimal coverage is ``e(x) = [ln(p(x)/λ)]⁺`` with
    ``∫ e dA = Z``, and the optimal POS is ``∫_{p>λ} (p - λ) dA``. On cells, ``λ`` follows
    exactly from a sort (water-filling): with the ``j`` densest cells active,
    ``ln λ = (Σ_{i≤j} ln d_i - Z/a) / j``.

Both are functions of the effort only, so one call gives the limit at every time of a curve.
Probability outside the planning grid cannot be searched here: it counts as not found.

References
----------
L. D. Stone, *Theory of Optimal Search*, 2nd ed., ORSA 1989, ch. II-III.
B. O. Koopman, *Search and Screening*, Pergamon 1980.
"""

from __future__ import annotations

import numpy as np

__all__ = ["definite_range_limit", "limits", "stone_limit"]


def _sorted_cells(prob, cell_area_m2: float) -> tuple[np.ndarray, float]:
    p = np.asarray(prob, dtype=np.float64).ravel()
    if not np.all(np.isfinite(p)) or (p < 0).any():
        raise ValueError("prob must be finite and >= 0")
    a = float(cell_area_m2)
    if not a > 0:
        raise ValueError(f"cell_area_m2 must be > 0, got {cell_area_m2!r}")
    p = p[p > 0]
    p.sort()
    return p[::-1], a


def _definite(p: np.ndarray, cum: np.ndarray, a: float, z: np.ndarray) -> np.ndarray:
    j = np.minimum(np.floor(z / a).astype(np.int64), len(p))
    part = np.where(j < len(p), p[np.minimum(j, max(len(p) - 1, 0))] if len(p) else 0.0, 0.0)
    return np.where(j > 0, cum[np.maximum(j - 1, 0)], 0.0) + (z - j * a) / a * part


def _stone(p: np.ndarray, cum: np.ndarray, a: float, z: np.ndarray) -> np.ndarray:
    if len(p) == 0:
        return np.zeros_like(z)
    S = np.log(p)  # then Σ_{i<=j} ln d_i, in place (a big grid's cells: few temporaries)
    np.cumsum(S, out=S)
    j = np.arange(1, len(p) + 1, dtype=np.float64)
    j *= np.log(a)
    S -= j
    del j

    def z_at(j):  # the effort at which cell j (0-based) becomes active: a (S_j - (j+1) ln d_j)
        return a * (S[j] - (j + 1) * (np.log(p[j]) - np.log(a)))

    # k = the number of active cells: the last j with Z_j <= z, by bisection (Z_j grows with j)
    lo = np.zeros(z.shape, np.int64)  # Z_0 = 0 <= z
    hi = np.full(z.shape, len(p) - 1, np.int64)
    top = z_at(hi) <= z
    lo[top] = hi[top]
    while True:
        open_ = hi - lo > 1
        if not open_.any():
            break
        mid = (lo + hi) // 2
        ok = z_at(mid) <= z
        lo = np.where(open_ & ok, mid, lo)
        hi = np.where(open_ & ~ok, mid, hi)
    k = lo + 1
    lam = np.exp((S[k - 1] - z / a) / k)
    return np.where(z > 0, np.maximum(cum[k - 1] - k * a * lam, 0.0), 0.0)


def definite_range_limit(prob, cell_area_m2: float, effort_m2) -> np.ndarray:
    """Mass of the densest region of area ``effort_m2``: the definite-range limit of POS.

    Parameters
    ----------
    prob : array_like, float
        Probability of each cell (any shape; the mass, not the density), >= 0. Its sum may be
        below 1: the rest lies where no plan can search.
    cell_area_m2 : float
        Area of one cell, m².
    effort_m2 : array_like, float, m²
        Sweep width times ground track, one value or one per time.

    Returns
    -------
    ndarray, float64, the shape of ``effort_m2``
        The limit, in [0, sum(prob)].
    """
    return limits(prob, cell_area_m2, effort_m2)[0]


def stone_limit(prob, cell_area_m2: float, effort_m2) -> np.ndarray:
    """Stone's optimal POS under the exponential detection law for effort ``effort_m2``.

    Parameters
    ----------
    prob : array_like, float
        Probability of each cell (mass), >= 0.
    cell_area_m2 : float
        Area of one cell, m².
    effort_m2 : array_like, float, m²
        Total effort ``Z`` (sweep width times track length), one value or one per time.

    Returns
    -------
    ndarray, float64, the shape of ``effort_m2``
        ``Σ_{d_i > λ} a (d_i - λ)`` with ``λ`` from the water-filling of the module notes.

    Notes
    -----
    With densities ``d_1 >= d_2 >= ...`` (``d = p / a``), the effort at which the ``j``-th cell
    becomes active is ``Z_j = a Σ_{i<j} ln(d_i / d_j)``. For ``Z_j <= Z < Z_{j+1}`` the ``j``
    densest cells are active, ``ln λ = (S_j - Z/a)/j`` with ``S_j = Σ_{i≤j} ln d_i``, and the
    POS is ``Σ_{i≤j} p_i - j a λ``.
    """
    return limits(prob, cell_area_m2, effort_m2)[1]


def limits(prob, cell_area_m2: float, effort_m2) -> tuple[np.ndarray, np.ndarray]:
    """Both limits at once (one sort of the cells): ``(definite_range, stone)``."""
    p, a = _sorted_cells(prob, cell_area_m2)
    z = np.maximum(np.asarray(effort_m2, dtype=np.float64), 0.0)
    cum = np.cumsum(p)
    return _definite(p, cum, a, z), _stone(p, cum, a, z)
