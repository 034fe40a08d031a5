"""Multirotor followers: on their slots where admissible, FM² in local windows where not.

:func:`fm2plan.flight.formation.formation` Notes 5–6: a follower on its slot flies it through
the cycle; one off it returns along the slot displaced by a fading offset, or plans the cycle
with FM² in a local 3D window (:func:`plan_cycle`) in which the terrain and the other UAVs are
obstacles; every cycle is then made to keep the hard invariant
(:func:`fm2plan.flight.formation.safety.enforce`).

Test hook: :func:`plan_cycle` looks :func:`open_segment` up in this module, so a test can
replace it (``monkeypatch.setattr(multirotor, "open_segment", ...)``) to force the FM² branch.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from fm2plan.core.geometry import path_length, points_at
from fm2plan.core.gridops import nearest
from fm2plan.errors import InfeasibleError
from fm2plan.flight.formation.columns import Columns, clearance
from fm2plan.flight.formation.config import min_scale
from fm2plan.flight.formation.geometry import (
    clip_to_grid,
    frame_offsets,
    headings,
    shape_scales,
    slot_positions,
)
from fm2plan.flight.formation.safety import admissible, enforce, segments_ok

log = logging.getLogger(__package__)  # the stage's logger, one name for all its modules

__all__ = [
    "compact_scales",
    "initial_positions",
    "multirotor_followers",
    "nearest_free",
    "open_segment",
    "plan_cycle",
    "smoothstep",
    "uniform_shape",
    "walk",
    "window_velocity",
]


def multirotor_followers(lead, off, terrain, cfg, progress, *, hold=None):
    """Positions (m + 1, K, 3) of every UAV (leader first), each follower's slot error (m, K) and
    its shape scale and reason code (m, K) (:func:`~fm2plan.flight.formation.geometry.shape_scales`);
    ``hold``: per sample, how far the slots hold the shape's level (:func:`slot_positions`)."""
    m = off.shape[0]
    K = lead.shape[0]
    n = cfg.n_sub
    head = headings(lead, n)
    s_min = min_scale(off, cfg.sep)
    scale, why = shape_scales(lead, head, off, s_min, terrain, cfg)
    if cfg.compact and hold is not None:
        scale, why = compact_scales(scale, why, hold, s_min)
    slots = slot_positions(lead, head, scale, off, terrain, cfg, hold=hold)
    pos = np.empty((m + 1, K, 3))
    pos[0] = lead
    pos[1:, 0] = initial_positions(lead[0], head[0], off, s_min, slots[:, 0], terrain, cfg)
    n_cycles = (K - 1) // n
    every = max(1, n_cycles // 100)
    fade = 1.0 - smoothstep(np.arange(1, n + 1) / n)
    counts = {"slot": 0, "return": 0, "fm2": 0}
    for c in range(n_cycles):
        if progress is not None and c % every == 0:
            progress(c / n_cycles)
        k0 = c * n
        k1 = k0 + n
        planned = np.empty((m, n, 3))
        for i in range(m):
            p = pos[1 + i, k0]
            dev = p - slots[i, k0]
            seg = slots[i, k0 + 1 : k1 + 1]
            if float(np.linalg.norm(dev)) < 1e-6:
                planned[i] = seg
                counts["slot"] += 1
                continue
            back = seg + fade[:, None] * dev[None]
            if segments_ok(np.vstack([p[None], back]), terrain, cfg):
                planned[i] = back
                counts["return"] += 1
                continue
            others = np.vstack([lead[k1][None], np.delete(slots[:, k1], i, axis=0)])
            planned[i] = plan_cycle(p, slots[i, k1], others, terrain, cfg)
            counts["fm2"] += 1
        pos[1:, k0 + 1 : k1 + 1] = enforce(pos[:, k0], lead[k0 + 1 : k1 + 1], planned, terrain, cfg)
    log.info(
        "formation: follower cycles on the slot %d, returning %d, FM² %d",
        counts["slot"],
        counts["return"],
        counts["fm2"],
    )
    return pos, np.linalg.norm(pos[1:] - slots, axis=2), (scale, why)


def compact_scales(scale, why, hold, s_min: float):
    """The shape's scales (m, K) and reasons closed on a transit: at most ``1 - hold (1 -
    s_min)`` per sample (``hold`` (K,) 0..1, :func:`fm2plan.flight.formation.transit_hold`), the reason
    ``transit`` where that lowers them (:func:`fm2plan.flight.formation.formation`
    ``compact_transit``)."""
    from fm2plan.core.model import SHAPE_REASONS

    cap = 1.0 - np.asarray(hold, float)[None, :] * (1.0 - s_min)
    lower = cap < scale - 1e-9
    why = np.where(lower, np.int8(SHAPE_REASONS.index("transit")), why).astype(np.int8)
    return np.minimum(scale, cap), why


def smoothstep(f: np.ndarray) -> np.ndarray:
    """``3 f² - 2 f³``: 0 at 0, 1 at 1, flat at both."""
    return f * f * (3.0 - 2.0 * f)


def initial_positions(L, head, off, s_min, slot0, terrain, cfg) -> np.ndarray:
    """Followers' start positions: their slots, else the shape around the leader's first point."""
    for attempt in (
        slot0,
        uniform_shape(L, head, off, s_min, terrain, cfg),
        uniform_shape(L, head, off, 1.0, terrain, cfg),
    ):
        ok = True
        placed = [L]
        for g in attempt:
            if not admissible(g[None], g, np.array(placed), np.array(placed), terrain, cfg)[0]:
                ok = False
                break
            placed.append(g)
        if ok:
            return attempt
    # last resort: one follower after the other, each on the undeformed shape lifted by whole
    # voxels until it keeps min_separation_m from the UAVs already placed
    placed = [L]
    lifts = np.arange(0.0, 4.0 * cfg.sep + cfg.cz, cfg.cz)
    for g in uniform_shape(L, head, off, 1.0, terrain, cfg):
        cands = np.repeat(g[None], lifts.size, axis=0)
        cands[:, 2] += lifts
        fixed = np.array(placed)
        ok = np.array([admissible(c[None], c, fixed, fixed, terrain, cfg)[0] for c in cands])
        if not ok.any():
            raise InfeasibleError(
                "cannot place the formation at the start of the leader path "
                "with min_separation_m and min_agl_m",
                "formation",
            )
        placed.append(cands[int(np.argmax(ok))])
    return np.array(placed[1:])


def uniform_shape(L, head, off, s, terrain, cfg) -> np.ndarray:
    """The shape scaled by ``s`` around the leader point ``L`` (heading ``head``), clipped to the
    grid and at least ``z_floor`` over the surface, shape (m, 3)."""
    g = clip_to_grid(L[None] + s * frame_offsets(off, head), terrain)
    g[:, 2] = np.maximum(g[:, 2], terrain.bounds_at(g[:, 0], g[:, 1])[1] + cfg.z_floor)
    return g


def plan_cycle(p: np.ndarray, goal: np.ndarray, others: np.ndarray, terrain, cfg) -> np.ndarray:
    """Planned positions of one follower at the cycle's samples, shape (n_sub, 3)."""
    from fm2plan.numerics import fm2

    g = terrain.grid
    H = cfg.hcol if isinstance(cfg.hcol, Columns) else Columns.whole(cfg.hcol)
    goal = goal.copy()
    # keep p and the goal inside the window (the goal becomes an intermediate goal)
    reach = 2.0 * (cfg.window - 2.0 * cfg.cell)
    dh = goal[:2] - p[:2]
    dist_h = float(np.hypot(dh[0], dh[1]))
    if dist_h > reach:
        goal = p + (goal - p) * (reach / dist_h)
    if open_segment(p, goal, others, terrain, cfg):
        dist = min(cfg.reach * cfg.n_sub, float(np.linalg.norm(goal - p)))
        return walk(np.vstack([p, goal]), dist, cfg.n_sub)
    centre = 0.5 * (p + goal)
    half = math.ceil(cfg.window / g.cell) + math.ceil(cfg.sat / g.cell)
    ci, cj = g.xy_to_ij(centre[0], centre[1])
    i0 = max(int(round(float(ci))) - half, 0)
    i1 = min(int(round(float(ci))) + half, g.nx - 1)
    j0 = max(int(round(float(cj))) - half, 0)
    j1 = min(int(round(float(cj))) + half, g.ny - 1)
    Hw = H[i0 : i1 + 1, j0 : j1 + 1]
    zmin = min(p[2], goal[2])
    zmax = max(p[2], goal[2])
    room = cfg.sat + 2.0 * cfg.cz  # vertical: the slab, the gray-level ramp around it
    zlo = max(zmin - room, float(Hw.min()) + cfg.min_agl - cfg.cz)
    k0 = math.floor(zlo / cfg.cz)
    k1 = math.ceil((zmax + room) / cfg.cz)
    xs = g.x0 + np.arange(i0, i1 + 1) * g.cell
    ys = g.y0 + np.arange(j0, j1 + 1) * g.cell
    zs = np.arange(k0, k1 + 1) * cfg.cz
    free = zs[None, None, :] > (Hw[:, :, None] + cfg.min_agl)
    for o in others:
        # a ball never swallows the follower itself (it may lie within min_separation_m of
        # another UAV's *future* position): shrink it to keep one and a half cells of room
        r = min(cfg.sep, float(np.linalg.norm(p - o)) - 1.5 * max(g.cell, cfg.cz))
        if r <= 0.0:
            continue
        dx2 = (xs - o[0]) ** 2
        dy2 = (ys - o[1]) ** 2
        dz2 = (zs - o[2]) ** 2
        ball = dx2[:, None, None] + dy2[None, :, None] + dz2[None, None, :] < r * r
        free &= ~ball
    origin = np.array([xs[0], ys[0], zs[0]])
    h = np.array([g.cell, g.cell, cfg.cz])
    shape = np.array(free.shape)
    ps = np.clip(p - origin, 0.0, (shape - 1) * h)
    gs = np.clip(goal - origin, 0.0, (shape - 1) * h)
    pc = tuple(np.clip(nearest(ps / h).astype(int), 0, shape - 1))
    free[pc] = True  # the follower's own voxel is never an obstacle
    gc = tuple(np.clip(nearest(gs / h).astype(int), 0, shape - 1))
    if not free[gc]:
        gs = nearest_free(free, pc, gs, h)
        if gs is None:
            return np.repeat(p[None], cfg.n_sub, axis=0)
    W = window_velocity(free, h, cfg.sat)
    # the second wave keeps to the slab between the two altitudes (one level of play): without
    # it the path bulges toward the faster air above and back each cycle; if the slab is
    # blocked (other UAVs' balls across a narrow passage), the whole window
    slab = (zs >= zmin - cfg.cz - 1e-9) & (zs <= zmax + cfg.cz + 1e-9)
    path = None
    for mask in (np.broadcast_to(slab[None, None, :], free.shape), None):
        try:
            D = fm2.arrival_map(W, gs, spacing=h, stop_at=ps, mask=mask)
            path = fm2.geodesic(D, ps, gs, spacing=h) + origin
            break
        except InfeasibleError as e:
            log.debug("formation: %s (%s)", e, "slab" if mask is not None else "window")
    if path is None:
        return np.repeat(p[None], cfg.n_sub, axis=0)
    path[0] = p
    return walk(path, min(cfg.reach * cfg.n_sub, path_length(path)), cfg.n_sub)


def window_velocity(free: np.ndarray, h: np.ndarray, sat: float) -> np.ndarray:
    """First FM² potential ``W`` of a window: saturated distance to the nearest obstacle voxel.

    The exact Euclidean distance between voxel centres
    (:func:`scipy.ndimage.distance_transform_edt`, anisotropic sampling), the quantity
    :func:`fm2plan.numerics.fm2.velocity_map` approximates with a first Fast Marching wave (0 on
    obstacles, ``min(d / sat, 1)`` elsewhere); the paper (§3.2 step 2) allows either, and on these
    small windows the transform is exact and cheaper (``docs/decisions.md``).
    """
    if free.all():
        return np.ones(free.shape)
    from scipy import ndimage

    d = ndimage.distance_transform_edt(free, sampling=h)
    return np.minimum(d / sat, 1.0)


def open_segment(p, goal, others, terrain, cfg) -> bool:
    """True when the segment p -> goal lies where W = 1 (terrain and the other UAVs' balls)."""
    n = max(2, math.ceil(float(np.linalg.norm(goal - p)) / (0.5 * min(cfg.cell, cfg.cz))) + 1)
    seg = p[None] + np.linspace(0.0, 1.0, n)[:, None] * (goal - p)[None]
    d2 = ((seg[:, None, :] - others[None, :, :]) ** 2).sum(axis=2)
    if d2.min() < (cfg.sep + cfg.sat) ** 2:
        return False
    # cheap necessary condition first: the vertical clearance over the bilinear ground
    if np.any(seg[:, 2] - terrain.height_at(seg[:, 0], seg[:, 1]) < cfg.min_agl + cfg.sat):
        return False
    return bool(np.all(clearance(terrain, seg, cfg, cfg.sat) >= cfg.sat))


def nearest_free(free: np.ndarray, pc, target: np.ndarray, h: np.ndarray):
    """Metric centre of the free voxel nearest ``target`` connected to voxel ``pc``, or None."""
    from scipy import ndimage

    lab, _ = ndimage.label(free)
    comp = lab == lab[pc]
    idx = np.argwhere(comp)
    if idx.size == 0:
        return None
    c = idx * h
    return c[np.argmin(((c - target) ** 2).sum(axis=1))].astype(float)


def walk(path: np.ndarray, dist: float, n: int) -> np.ndarray:
    """Points at arc lengths ``dist * j / n``, j = 1..n, along a polyline, shape (n, 3)."""
    return points_at(path, dist * np.arange(1, n + 1) / n)
