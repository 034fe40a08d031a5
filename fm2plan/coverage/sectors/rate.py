"""Sectors balanced on the probability rate (``coverage.pattern: pos`` with several teams).

Balanced on time alone, two teams finish together, but one may hold twice the other's
probability in the same time: the operation's POS(t) then rises at the slower team's pace on
half its ground. Here each run of the chain (a candidate sector, :mod:`.partition`) costs its
team's time per its fair share of the probability, ``R = T / (p / (P / k))`` (``T`` the run's
estimated time, ``p`` its probability, ``P`` all of it, ``k`` teams): the least largest ``R``
makes the teams' probability per second (``p / T``) as equal as the chain allows. Runs longer
than :data:`RATE_SLACK` over the time-balanced makespan are not allowed, so that the rate is
not bought with a much later end.

Even rates are not the operation's goal by themselves: on the demo with two teams they made
its POS(t) slower (t50 1,711 → 2,251 s) while on the sorties-teams demo much faster (2,287 →
729 s). The rate split is kept only when it does not raise :func:`expected_cost`, the teams'
expected times to detection summed, each team flying its densest bins first.
"""

from __future__ import annotations

import numpy as np

__all__ = ["RATE_SLACK", "bin_mass", "expected_cost", "rate_costs"]

#: a rate-balanced sector may take this share longer than the time-balanced makespan
RATE_SLACK = 0.15


def bin_mass(ch, slots, prob: np.ndarray) -> np.ndarray:
    """Probability of each bin of the chain ``ch``: the cells of its lanes' slots, shape (n,)."""
    per_zone = {}
    out = np.zeros(len(ch.lanes))
    for b, (zi, lanes) in enumerate(zip(ch.zone, ch.lanes)):
        zi = int(zi)
        if zi not in per_zone:
            s = slots[zi]
            per_zone[zi] = np.bincount(s.slot, weights=prob[s.ii, s.jj], minlength=s.n)
        out[b] = float(per_zone[zi][np.asarray(lanes, int)].sum())
    return out


def rate_costs(C: np.ndarray, mass: np.ndarray, k: int, cap_s: float) -> np.ndarray:
    """The runs' costs ``R[t, i, j] = C[t, i, j] / (p(i..j-1) / (P / k))`` where the run's time
    ``C`` is at most ``cap_s``, else inf; ``C`` as :func:`.partition.cost_matrices` gives it.

    Parameters
    ----------
    C : ndarray, shape (sites, n + 1, n + 1), seconds
    mass : ndarray, shape (n,)
        Each bin's probability (:func:`bin_mass`).
    k : int
        Teams.
    cap_s : float, seconds
        The longest run allowed.
    """
    pm = np.concatenate([[0.0], np.cumsum(np.asarray(mass, float))])
    total = float(pm[-1])
    if not total > 0:
        return C
    p = pm[None, :] - pm[:, None]  # p[i, j]: bins i .. j-1
    share = np.maximum(p / (total / k), 1e-12)
    with np.errstate(invalid="ignore"):
        R = np.where(np.isfinite(C) & (C <= cap_s), C / share[None], np.inf)
    return R


def expected_cost(ch, model, C: np.ndarray, mass: np.ndarray, cuts, teams) -> float:
    """The teams' expected time to detection, summed (seconds × probability), of the runs
    ``cuts[r] .. cuts[r + 1]`` flown by ``teams[r]``, each flown densest bin first as the pos
    pattern does: a bin of probability ``q`` is found half-way through it, after the transit
    out and the denser bins, the time stretched to the run's estimate ``C`` (its sorties'
    transits and swaps).

    Parameters
    ----------
    ch : Chain
    model : TeamTimeModel
    C : ndarray, shape (sites, n + 1, n + 1)
        As in :func:`rate_costs` (one matrix for interchangeable teams).
    mass : ndarray, shape (n,)
    cuts, teams : the partition's runs and the team of each.
    """
    v = float(model.cruise_mps)
    tau = np.asarray(ch.length, float) / v + np.asarray(ch.count, float) * float(model.turn_s)
    q = np.asarray(mass, float)
    out = 0.0
    for r, t in enumerate(teams):
        a, b = int(cuts[r]), int(cuts[r + 1])
        site = t if C.shape[0] > 1 else 0
        run_q, run_t = q[a:b], tau[a:b]
        transit = float(ch.d_in[site, a]) / v
        flown = transit + float(run_t.sum())
        stretch = float(C[site, a, b]) / flown if flown > 0 and np.isfinite(C[site, a, b]) else 1.0
        order = np.argsort(-run_q / np.maximum(run_t, 1e-9), kind="stable")
        before = np.concatenate([[0.0], np.cumsum(run_t[order])[:-1]])
        out += float(np.sum(run_q[order] * stretch * (transit + before + 0.5 * run_t[order])))
    return out
