"""The chain of lane bins and its partition into the teams' runs (split Notes 2-4).

The zones' slots are laid end to end in one order (:func:`zone_orders`, :func:`orientations`,
:func:`chain`); every run of the chain has a cost per team (:func:`cost_matrices`, the
:class:`~fm2plan.coverage.sectors.estimate.TeamTimeModel` from prefix sums), and dynamic
programming finds the runs of least makespan, then of the largest shortest time
(:func:`partition_identical`, :func:`partition_teams`, :func:`partition_ordered`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from fm2plan.coverage.sectors.estimate import TeamTimeModel
from fm2plan.coverage.sectors.slots import ZoneSlots, nearest_order

__all__ = [
    "MAX_BINS",
    "SUBSET_DP_MAX_TEAMS",
    "SUBSET_DP_MAX_WORK",
    "Chain",
    "better",
    "chain",
    "cost_matrices",
    "orientations",
    "partition_identical",
    "partition_ordered",
    "partition_teams",
    "zone_orders",
]

_EXACT_ORDERS_MAX_ZONES = 5  # every zone order up to this many zones, nearest-neighbour beyond
SUBSET_DP_MAX_TEAMS = 8  # teams with their own launch sites: exact assignment up to this
SUBSET_DP_MAX_WORK = 2e8  # ... and up to this many cell updates (2^k k bins²)
MAX_BINS = 600  # lanes are grouped beyond this many (the partition is O(bins²))
_REL = 1e-9  # relative tolerance on makespans


def zone_orders(dist: np.ndarray) -> list[tuple[int, ...]]:
    """Zone orders to try: all of them (up to reversal) for a few zones, else nearest-neighbour
    chains from every zone."""
    z = len(dist)
    if z <= _EXACT_ORDERS_MAX_ZONES:
        return [p for p in itertools.permutations(range(z)) if z < 2 or p[0] < p[-1]]
    return [nearest_order(dist, start) for start in range(z)]


def orientations(order, slots: list[ZoneSlots]) -> tuple[bool, ...]:
    """Per zone of the order: walk its lanes backwards? Chosen so that consecutive zones meet at
    their nearest end lanes (Viterbi over the two ways of each zone)."""
    ends = [np.array([s.ends[0].mean(axis=0), s.ends[-1].mean(axis=0)]) for s in slots]
    cost = np.zeros(2)  # way 0: forward (exit at the last lane), 1: backward
    back = []
    for a, b in itertools.pairwise(order):
        exit_a = ends[a][::-1]  # exit point of a for ways 0, 1
        d = np.linalg.norm(exit_a[:, None, :] - ends[b][None, :, :], axis=-1)
        cand = cost[:, None] + d
        back.append(cand.argmin(axis=0))
        cost = cand.min(axis=0)
    w = [int(np.argmin(cost))]
    for bk in reversed(back):
        w.append(int(bk[w[-1]]))
    return tuple(bool(v) for v in w[::-1])


@dataclass
class Chain:
    """The lane bins of every zone laid end to end in one order (split Notes 2)."""

    order: tuple[int, ...]
    zone: np.ndarray  # (n,) zone index of each bin
    lanes: list  # (n,) the zone's lane (slot) indices each bin holds
    length: np.ndarray  # (n,) lanes of the bin and the links between them, metres
    step: np.ndarray  # (n,) from bin b to bin b + 1: link within a zone, hop between zones
    count: np.ndarray  # (n,) lanes per bin
    area: np.ndarray  # (n,) m²
    d_in: np.ndarray  # (sites, n) launch site to the nearer end of the bin's first lane, m
    d_out: np.ndarray  # (sites, n) ... of its last lane


def chain(order, reverse, slots: list[ZoneSlots], zdist: np.ndarray, sites, group: int) -> Chain:
    """The zones' slots in ``order`` (each walked backwards where ``reverse`` says), ``group``
    lanes to a bin, with the distances of every bin's end lanes to each of ``sites``."""
    zone, lanes, length, step, count, area, d_in, d_out = [], [], [], [], [], [], [], []
    pts = [None if p is None else np.asarray(p, float) for p in sites]
    for c, (zi, rev) in enumerate(zip(order, reverse)):
        s = slots[zi]
        idx = np.arange(s.n)[::-1] if rev else np.arange(s.n)
        link = np.concatenate([s.link, [0.0]])  # link[m]: lane m -> m + 1
        for a in range(0, s.n, group):
            g = idx[a : a + group]
            lo, hi = int(g.min()), int(g.max())
            zone.append(zi)
            lanes.append(g)
            length.append(float(s.lane_len[g].sum() + link[lo:hi].sum()))
            # to the next bin of this zone: the link across the boundary
            nxt = idx[a + group] if a + group < s.n else None
            step.append(float(link[min(int(g[-1]), int(nxt))]) if nxt is not None else 0.0)
            count.append(len(g))
            area.append(float(s.area[g].sum()))
            d_in.append([_dist_to_lane(p, s.ends[g[0]]) for p in pts])
            d_out.append([_dist_to_lane(p, s.ends[g[-1]]) for p in pts])
        if c + 1 < len(order):
            step[-1] = float(zdist[zi, order[c + 1]])
    return Chain(
        order=tuple(order),
        zone=np.array(zone),
        lanes=lanes,
        length=np.array(length),
        step=np.array(step),
        count=np.array(count, float),
        area=np.array(area),
        d_in=np.array(d_in, float).T.reshape(len(sites), -1),
        d_out=np.array(d_out, float).T.reshape(len(sites), -1),
    )


def _dist_to_lane(p, ends: np.ndarray) -> float:
    if p is None:  # no launch site
        return 0.0
    return float(np.linalg.norm(ends - p, axis=1).min())


def cost_matrices(ch: Chain, model: TeamTimeModel) -> np.ndarray:
    """Time of team t flying bins ``i .. j-1`` of the chain as ``C[t, i, j]`` on (n + 1, n + 1);
    inf off the upper triangle (j <= i) and for runs without cells (split Notes 3)."""
    n = len(ch.length)
    i, j = np.triu_indices(n)  # runs of bins i..j inclusive
    pl = np.concatenate([[0.0], np.cumsum(ch.length)])
    ps = np.concatenate([[0.0], np.cumsum(ch.step)])
    pn = np.concatenate([[0.0], np.cumsum(ch.count)])
    pa = np.concatenate([[0.0], np.cumsum(ch.area)])
    survey = pl[j + 1] - pl[i] + ps[j] - ps[i]
    lanes = pn[j + 1] - pn[i]
    empty = (pa[j + 1] - pa[i]) <= 0
    C = np.full((ch.d_in.shape[0], n + 1, n + 1), np.inf)
    for k in range(ch.d_in.shape[0]):
        t = model.time_s(survey, lanes, ch.d_in[k, i] + ch.d_out[k, j])
        C[k, i, j + 1] = np.where(empty, np.inf, t)
    return C


def partition_identical(C: np.ndarray, k: int):
    """Split bins 0..n into k runs for interchangeable teams (``C`` of shape (1, n+1, n+1)):
    the least makespan, then among those the largest shortest run. Returns
    (makespan, shortest, cuts, teams) or None."""
    return _partition_sequence(C, [0] * k, teams=list(range(k)))


def _partition_sequence(C: np.ndarray, which: list[int], teams: list[int]):
    """The runs flown in chain order by the cost matrices ``C[which[r]]`` (r = 0 .. k-1)."""
    n = C.shape[1] - 1
    dp = np.full(n + 1, np.inf)
    dp[0] = 0.0
    for w in which:
        dp = np.min(np.maximum(dp[:, None], C[w]), axis=0)
    best = float(dp[n])
    if not np.isfinite(best):
        return None
    cap = best * (1 + _REL) + 1e-9
    dq = np.full(n + 1, -np.inf)
    dq[0] = np.inf
    arg = []
    for w in which:
        cand = np.minimum(dq[:, None], np.where(C[w] <= cap, C[w], -np.inf))
        arg.append(np.argmax(cand, axis=0))
        dq = np.max(cand, axis=0)
    cuts = [n]
    for a in reversed(arg):
        cuts.append(int(a[cuts[-1]]))
    return best, float(dq[n]), cuts[::-1], teams


def partition_teams(C: np.ndarray):
    """As :func:`partition_identical` for teams with their own costs ``C[t]``, choosing which
    team flies which run too: dynamic programming over the subsets of teams used."""
    K, n1, _ = C.shape
    n = n1 - 1
    full = (1 << K) - 1
    dp = np.full((1 << K, n + 1), np.inf)  # pass 1: least makespan
    dp[0, 0] = 0.0
    for mask in range(full):
        if not np.isfinite(dp[mask]).any():
            continue
        for t in range(K):
            if not mask >> t & 1:
                m2 = mask | (1 << t)
                dp[m2] = np.minimum(dp[m2], np.min(np.maximum(dp[mask][:, None], C[t]), axis=0))
    best = float(dp[full, n])
    if not np.isfinite(best):
        return None
    D = np.where(C <= best * (1 + _REL) + 1e-9, C, -np.inf)
    dq = np.full((1 << K, n + 1), -np.inf)  # pass 2: largest shortest run
    dq[0, 0] = np.inf
    arg_i = np.zeros((1 << K, n + 1), np.int64)
    arg_t = np.full((1 << K, n + 1), -1, np.int64)
    cols = np.arange(n + 1)
    for mask in range(full):
        if not (dq[mask] > -np.inf).any():
            continue
        for t in range(K):
            if mask >> t & 1:
                continue
            cand = np.minimum(dq[mask][:, None], D[t])
            i = np.argmax(cand, axis=0)
            v = cand[i, cols]
            m2 = mask | (1 << t)
            better = v > dq[m2]
            dq[m2] = np.where(better, v, dq[m2])
            arg_i[m2, better] = i[better]
            arg_t[m2, better] = t
    cuts, teams, mask = [n], [], full
    while mask:
        t = int(arg_t[mask, cuts[-1]])
        teams.append(t)
        cuts.append(int(arg_i[mask, cuts[-1]]))
        mask &= ~(1 << t)
    return best, float(dq[full, n]), cuts[::-1], teams[::-1]


def partition_ordered(C: np.ndarray, ch: Chain):
    """Many teams with their own sites: they take the runs in the chain order of the bin nearest
    to each launch site."""
    perm = [int(t) for t in np.argsort(np.argmin(ch.d_in, axis=1), kind="stable")]
    return _partition_sequence(C, perm, teams=perm)


def better(res, than) -> bool:
    """Least makespan first, then the largest shortest time."""
    tol = _REL * max(than[0], 1.0)
    if res[0] < than[0] - tol:
        return True
    return res[0] <= than[0] + tol and res[1] > than[1] + _REL * max(than[1], 1.0)
