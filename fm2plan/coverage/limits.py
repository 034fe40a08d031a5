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

__all__ = ["definite_range_limit", "stone_limit"]


def _sorted_cells(prob, cell_area_m2: float) -> tuple[np.ndarray, float]:
    p = np.asarray(prob, dtype=np.float64).ravel()
    if not np.all(np.isfinite(p)) or (p < 0).any():
        raise ValueError("prob must be finite and >= 0")
    a = float(cell_area_m2)
    if not a > 0:
        raise ValueError(f"cell_area_m2 must be > 0, got {cell_area_m2!r}")
    p = p[p > 0]
    return np.sort(p)[::-1], a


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
    p, a = _sorted_cells(prob, cell_area_m2)
    z = np.maximum(np.asarray(effort_m2, dtype=np.float64), 0.0)
    cum = np.concatenate([[0.0], np.cumsum(p)])
    nxt = np.concatenate([p, [0.0]])  # the cell taken in part (none beyond the last)
    j = np.minimum(np.floor(z / a).astype(np.int64), len(p))
    return cum[j] + (z - j * a) / a * nxt[j]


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
    p, a = _sorted_cells(prob, cell_area_m2)
    z = np.maximum(np.asarray(effort_m2, dtype=np.float64), 0.0)
    if len(p) == 0:
        return np.zeros_like(z)
    ld = np.log(p / a)
    S = np.cumsum(ld)
    j = np.arange(1, len(p) + 1)
    Zj = a * (S - j * ld)  # effort at which cell j (1-based) becomes active
    k = np.searchsorted(Zj, z, side="right")  # number of active cells, >= 1
    k = np.clip(k, 1, len(p))
    lam = np.exp((S[k - 1] - z / a) / k)
    cum = np.cumsum(p)
    return np.maximum(cum[k - 1] - k * a * lam, 0.0)
