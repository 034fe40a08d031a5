"""The formation's hard invariant: height over the surface, ceiling, no-fly cells, obstacles and
the separation between every two UAVs over whole segments between samples.

:func:`segments_ok` and :func:`admissible_all` check a planned cycle in one kernel pass each
(:mod:`fm2plan._kernels.checks`); :func:`enforce` replays a cycle that breaks the invariant move by
move (:func:`choose_move`, :func:`fm2plan.flight.formation.formation` Notes 6).
:func:`segment_ground` and :func:`sample_bounds` give the surface under segments, which the slots
and the leader's samples keep clear of.
"""

from __future__ import annotations

import math

import numpy as np

from fm2plan.core.measures import closest_approach
from fm2plan.errors import InfeasibleError
from fm2plan.flight.formation.columns import check_args

__all__ = [
    "ESCAPE",
    "admissible",
    "admissible_all",
    "choose_move",
    "enforce",
    "give_way",
    "in_forbidden",
    "obstacle_at",
    "sample_bounds",
    "segment_ground",
    "segments_ok",
]

#: The 26 unit escape steps of a follower with no admissible planned move (:func:`choose_move`).
ESCAPE = np.array(
    [(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1) if (a, b, c) != (0, 0, 0)],
    dtype=float,
)
ESCAPE /= np.linalg.norm(ESCAPE, axis=1)[:, None]


def segment_ground(xy: np.ndarray, terrain, cfg) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the surface (:meth:`Terrain.bounds_at`) under each segment of a polyline, sampled
    every quarter cell or closer (the segment's ends included): lo, hi, shapes (n - 1, q); ``hi``
    counts an obstacle as ground reaching ``min_agl_m`` below its top (with clearance)."""
    d = np.hypot(*np.diff(xy[:, :2], axis=0).T)
    q = int(min(64, max(2, math.ceil(float(d.max(initial=0.0)) / (0.25 * cfg.cell)) + 1)))
    f = np.linspace(0.0, 1.0, q)
    a = xy[:-1, None, :2]
    pts = a + f[None, :, None] * (xy[1:, None, :2] - a)
    lo, hi = terrain.bounds_at(pts[..., 0], pts[..., 1])
    if cfg.obst is not None:  # an obstacle is ground that far up (its top, with clearance)
        hi = np.maximum(hi, obstacle_at(pts, terrain, cfg) - cfg.min_agl)
    return lo, hi


def sample_bounds(xy: np.ndarray, terrain, cfg) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest surface under the segments next to each sample, shapes (n,), (n,).

    A sample at least ``min_agl_m`` over the highest and at most the ceiling over the lowest keeps
    both on the whole segment to its neighbours when they do the same (z is linear there)."""
    if len(xy) < 2:
        return terrain.bounds_at(xy[:, 0], xy[:, 1])
    glo, ghi = segment_ground(xy, terrain, cfg)
    lo_s, hi_s = glo.min(axis=1), ghi.max(axis=1)
    lo = np.minimum(np.concatenate([lo_s[:1], lo_s]), np.concatenate([lo_s, lo_s[-1:]]))
    hi = np.maximum(np.concatenate([hi_s[:1], hi_s]), np.concatenate([hi_s, hi_s[-1:]]))
    return lo, hi


def segments_ok(p: np.ndarray, terrain, cfg) -> bool:
    """True when a polyline (n, 3) keeps ``min_agl_m`` over the highest and the ceiling over the
    lowest surface along its segments (sampled as :func:`segment_ground`; one kernel,
    :func:`fm2plan._kernels.checks.segments_ok`)."""
    if len(p) < 2:
        lo, hi = terrain.bounds_at(p[:, 0], p[:, 1])
        return bool((p[:, 2] - hi).min() >= cfg.min_agl and (p[:, 2] - lo).max() <= cfg.ceiling)
    from fm2plan._kernels import checks as kernels

    k = check_args(terrain, cfg)
    return bool(
        kernels.segments_ok(
            np.ascontiguousarray(p, dtype=np.float64),
            k.surface,
            k.obst,
            k.has_obst,
            k.forb,
            k.has_forb,
            *k.scalars,
        )
    )


def enforce(start: np.ndarray, lead: np.ndarray, planned: np.ndarray, terrain, cfg) -> np.ndarray:
    """Followers' positions at the cycle's samples keeping separation and AGL, shape (m, n, 3).

    Parameters
    ----------
    start : ndarray, shape (m + 1, 3)
        Every UAV's position at the start of the cycle (leader first).
    lead : ndarray, shape (n, 3)
        The leader's positions at the cycle's samples.
    planned : ndarray, shape (m, n, 3)
        The followers' planned positions.
    """
    m, n, _ = planned.shape
    allp = np.concatenate([start[:, None], np.concatenate([lead[None], planned], axis=0)], axis=1)
    if admissible_all(allp, terrain, cfg):
        return planned
    out = np.empty_like(planned)
    prev = start[1:].copy()
    prev_lead = start[0]
    for k in range(n):
        out[:, k] = _sample_moves(prev, prev_lead, lead[k], planned[:, k], terrain, cfg)
        prev = out[:, k].copy()
        prev_lead = lead[k]
    return out


def _sample_moves(prev, prev_lead, lead_k, target, terrain, cfg) -> np.ndarray:
    """The followers' moves from ``prev`` (m, 3) toward ``target`` (m, 3) for one sample, the
    leader moving ``prev_lead -> lead_k``.

    Each follower in turn takes :func:`choose_move` against the leader's and the earlier
    followers' actual moves, the later followers holding where they are (so that holding stays
    admissible for them). Where a follower has no move so, another one first *gives way*
    (:func:`give_way`: its admissible step farthest from the follower with no move), then the
    others move in their order: a follower pressed by the leader against the one behind it (the
    leader flying back through its line, in a hairpin) has no move while that one holds. Only a
    sample with no move in the first pass is replanned, so a formation that plans without it
    is unchanged.
    """
    m = prev.shape[0]
    try:
        return _in_turn(prev, prev_lead, lead_k, target, range(m), None, terrain, cfg)
    except _NoMove as e:
        stuck, error = e.follower, e.error
    others = [j for j in range(m) if j != stuck]
    others.sort(key=lambda j: float(np.linalg.norm(prev[j] - prev[stuck])))
    for j in others:
        try:
            return _in_turn(prev, prev_lead, lead_k, target, range(m), (j, prev[stuck]), terrain, cfg)
        except _NoMove:
            continue
    raise error


class _NoMove(Exception):
    """Follower ``follower`` has no admissible move (:func:`_in_turn`)."""

    def __init__(self, follower: int, error: InfeasibleError):
        super().__init__(str(error))
        self.follower, self.error = follower, error


def _in_turn(prev, prev_lead, lead_k, target, order, first, terrain, cfg) -> np.ndarray:
    """One sample's moves (:func:`_sample_moves`): ``first = (j, point)``: follower ``j`` moves
    first, giving way to ``point`` (:func:`give_way`), then the others in ``order``."""
    m = prev.shape[0]
    out = prev.copy()
    moved = np.zeros(m, bool)
    seq = list(order)
    if first is not None:
        seq.remove(first[0])
        seq.insert(0, first[0])
    for i in seq:
        rest = np.flatnonzero(np.arange(m) != i)
        frm = np.vstack([prev_lead[None], prev[rest]])
        to = np.vstack([lead_k[None], np.where(moved[rest, None], out[rest], prev[rest])])
        try:
            if first is not None and i == first[0]:
                out[i] = give_way(prev[i], first[1], frm, to, terrain, cfg)
            else:
                out[i] = choose_move(prev[i], target[i], frm, to, terrain, cfg)
        except InfeasibleError as e:
            raise _NoMove(i, e) from None
        moved[i] = True
    return out


def give_way(prev, away, frm, to, terrain, cfg) -> np.ndarray:
    """Of holding and the 26 escape steps (:data:`ESCAPE`, one reach long), the admissible move
    of one follower farthest from ``away`` (the UAVs moving ``frm -> to``); InfeasibleError if
    none is admissible."""
    good = _escapes(prev, cfg.reach, frm, to, terrain, cfg)
    return good[np.argmax(((good - away) ** 2).sum(axis=1))]


def _escapes(prev, step, frm, to, terrain, cfg) -> np.ndarray:
    """Of holding at ``prev`` and the 26 escape steps of length ``step`` (:data:`ESCAPE`), the
    admissible ones, shape (k, 3); InfeasibleError if none is."""
    rest = np.vstack([prev[None], prev[None] + step * ESCAPE])
    ok = admissible(rest, prev, frm, to, terrain, cfg)
    if not ok.any():
        raise InfeasibleError(
            f"a follower near ({prev[0]:.0f}, {prev[1]:.0f}, {prev[2]:.0f}) m "
            "has no move keeping min_separation_m and min_agl_m",
            "formation",
        )
    return rest[ok]


def admissible_all(allp: np.ndarray, terrain, cfg) -> bool:
    """Every UAV's samples (u, n + 1, 3), the first being the cycle's start, admissible: every
    segment over the surface within ``min_agl_m`` and the ceiling (:func:`segments_ok`), and
    apart from the others over whole segments (closest approach of linear moves)."""
    from fm2plan._kernels import checks as kernels

    if allp.shape[1] < 2:  # one sample each: the points themselves
        p = allp[:, 0]
        d = np.linalg.norm(p[:, None] - p[None], axis=2)[np.triu_indices(p.shape[0], 1)]
        return all(segments_ok(allp[a], terrain, cfg) for a in range(allp.shape[0])) and bool(
            np.all(d >= cfg.sep)
        )
    k = check_args(terrain, cfg)
    return bool(
        kernels.admissible_all(
            np.ascontiguousarray(allp, dtype=np.float64),
            k.surface,
            k.obst,
            k.has_obst,
            k.forb,
            k.has_forb,
            *k.scalars,
            float(cfg.sep),
        )
    )


def choose_move(prev, target, frm, to, terrain, cfg) -> np.ndarray:
    """First admissible move of one follower for one sample (see
    :func:`fm2plan.flight.formation.formation` Notes 6)."""
    step = cfg.reach
    d = target - prev
    n = float(np.linalg.norm(d))
    first = prev + d * (step / n) if n > step else target.copy()
    climbed = first.copy()  # climbed to min_agl_m, within the step (horizontal part shortened)
    climbed[2] = max(first[2], float(terrain.bounds_at(first[0], first[1])[1]) + cfg.min_agl + 1e-6)
    dz = climbed[2] - prev[2]
    if abs(dz) < step:
        dxy = climbed[:2] - prev[:2]
        nxy = float(np.hypot(dxy[0], dxy[1]))
        room = math.sqrt(step * step - dz * dz)
        if nxy > room:
            climbed[:2] = prev[:2] + dxy * (room / nxy)
    cands = np.vstack([first[None], climbed[None]])
    ok = admissible(cands, prev, frm, to, terrain, cfg)
    if ok[0]:
        return first
    if ok[1]:
        return climbed
    good = _escapes(prev, step, frm, to, terrain, cfg)
    return good[np.argmin(((good - target) ** 2).sum(axis=1))]


def admissible(c: np.ndarray, prev: np.ndarray, frm: np.ndarray, to: np.ndarray, terrain, cfg) -> np.ndarray:
    """Moves ``prev -> c[j]`` that keep the surface, the ceiling and the separation from UAVs
    moving ``frm -> to`` over the same interval, shape (nc,) bool."""
    f = np.linspace(0.0, 1.0, 5)
    seg = prev[None, None, :] + f[None, :, None] * (c[:, None, :] - prev[None, None, :])
    lo, hi = terrain.bounds_at(seg[..., 0], seg[..., 1])  # (nc, 5)
    d = closest_approach(prev[None, None, :], c[:, None, :], frm[None], to[None]).min(axis=1)
    ok = (
        ((seg[..., 2] - hi).min(axis=1) >= cfg.min_agl)
        & ((seg[..., 2] - lo).max(axis=1) <= cfg.ceiling)
        & (d >= cfg.sep)
    )
    if cfg.forbidden is not None:
        ok &= ~in_forbidden(seg, terrain, cfg).any(axis=1)
    if cfg.obst is not None:
        ok &= ~(seg[..., 2] <= obstacle_at(seg, terrain, cfg)).any(axis=1)
    return ok


def obstacle_at(pts: np.ndarray, terrain, cfg) -> np.ndarray:
    """Obstacle top (with clearance) at points (..., >= 2): their nearest cell's, -inf where none."""
    return cfg.obst[terrain.grid.nearest_ij(pts[..., 0], pts[..., 1])]


def in_forbidden(pts: np.ndarray, terrain, cfg) -> np.ndarray:
    """True where points (..., >= 2) lie in a forbidden cell (their nearest cell, halves up)."""
    return cfg.forbidden[terrain.grid.nearest_ij(pts[..., 0], pts[..., 1])]
