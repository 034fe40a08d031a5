"""Fixed-wing formations: the leader's flyable track and the followers on it, offset.

A fixed-wing cannot hover or fly back to a slot: the leader's path is flown by curvature-limited
pursuit with Dubins joins at the lane ends (:func:`fixed_wing_track`), its vertical profile the
lowest over the track's heights that the climb and descent slopes at the minimum speed and the
vertical acceleration allow (:func:`limit_slope`), and the followers fly that track offset by
their slot (:func:`fixed_wing_followers`), the lateral offset reduced in turns so that every UAV's
speed stays within the band between the minimum and the maximum speed (:func:`speed_band`), each
at its own height over its own ground (:func:`follower_profile`). A geometry that breaks the hard
invariant is refused.

Why the lowest profile: a profile raised by a running maximum then a moving average over the
acceleration distance ``w`` (the earlier design) sits ``w`` times the slope above a floor on every
slope, and a follower given the leader's raised height over the ground and smoothed again sits
higher still (measured on 3-arc-second mountain DEMs at 60 m asked: leader 71.8 m, followers
79.8 m median, and refusals under a 150 m ceiling). The least-area profile within the same slope
and slope-change limits (a linear programme, :func:`fm2plan.numerics.profile.lowest_profile`)
only leaves the floor where the vehicle cannot follow it.

Tuning constants (documented choices)
-------------------------------------
``SLOPE_MARGIN``
    Path slopes are kept within this fraction of rate / minimum speed (0.9).
``TURN_MARGIN``
    Track curvature is kept within this fraction of the vehicle's limit (0.8).
``DUBINS_MARGIN``
    Lane-end turns are planned at this fraction of that curvature (0.8).
``CLOSE_IN_STEPS``
    Rounds of closing a follower in on the leader's track where its profile breaks the
    ceiling (4: half, a quarter, an eighth of its lateral offset, then on the track).
"""

from __future__ import annotations

import logging
import math

import numpy as np

from fm2plan.core.envelope import Envelope
from fm2plan.core.geometry import arc_length, points_at
from fm2plan.core.measures import min_distance_of
from fm2plan.core.terrain import Terrain
from fm2plan.errors import InfeasibleError
from fm2plan.flight.formation.geometry import headings, slot_positions
from fm2plan.flight.formation.safety import admissible_all, sample_bounds

__all__ = [
    "CLOSE_IN_STEPS",
    "DUBINS_MARGIN",
    "LOOP_EXCESS",
    "SLOPE_MARGIN",
    "TURN_MARGIN",
    "anchors",
    "fixed_wing_followers",
    "fixed_wing_track",
    "follower_profile",
    "gaussian",
    "limit_slope",
    "moving_average",
    "pose",
    "running_max",
    "slope_limits",
    "speed_band",
]

log = logging.getLogger(__package__)

SLOPE_MARGIN = 0.9
#: Rounds of closing in on the leader's track where a follower's profile breaks the ceiling
#: (halving its lateral offset there each round, the last one onto the track).
CLOSE_IN_STEPS = 4
TURN_MARGIN = 0.8
DUBINS_MARGIN = 0.8


def fixed_wing_track(pts: np.ndarray, terrain: Terrain, cfg) -> np.ndarray:
    """The leader path as a fixed-wing flies it: turns no tighter than its radius at min speed.

    1. The path, sampled every ``h``, is cut into *anchors*: runs where its curvature is at most
       half of ``1 / R`` (flyable as they are: lanes, transits, gentle curves), ``R`` the Dubins
       radius ``1 / (DUBINS_MARGIN * kappa)``, ``kappa = TURN_MARGIN * a / v_min²`` with ``a =
       min(max_accel_mps2, g tan(max_bank_deg))`` and ``v_min`` within the timing's margin (and the
       speed band when followers fly beside the leader).
    2. Consecutive anchors are joined by the shortest Dubins path of radius ``R``
       (:mod:`fm2plan.numerics.dubins`) from the end pose of one to the start pose of the next: a lane-end
       U-turn narrower than ``2 R`` becomes a bulb turn that enters the next lane on its line,
       outside the zone when the turnaround leaves room for it. An anchor shorter than ``2 R``
       that the join to it reaches only by a loop over a forbidden cell (the straight middle of
       such a U-turn's link) is flown through by one join from the anchor before to the one
       after (:func:`_reachable`).
    3. Curvature-limited pure pursuit (:func:`fm2plan._kernels.pursuit.pursue`) of that path with a
       short look-ahead and a rate limit on the curvature, so the curvature is continuous.
    Each point keeps the height over the surface of the path where it comes from (interpolated
    along a Dubins join). A path with no anchor is pursued as it is, and so are its parts before
    the first anchor and after the last.
    """
    from fm2plan._kernels.pursuit import pursue
    from fm2plan.numerics.timing import PLAN_MARGIN

    env = cfg.env.scaled(PLAN_MARGIN)
    a = min(env.max_accel_mps2, env.max_lateral_accel_mps2)
    # the slowest the leader can fly with followers inside the band, and the outer follower's
    # larger lateral acceleration (1 + delta times the leader's at the same turn rate)
    delta = speed_band(env) if cfg.lateral else 0.0
    kappa = TURN_MARGIN * a * (1.0 - delta) ** 2 / ((1.0 + delta) * env.min_speed_mps**2)
    radius = 1.0 / (DUBINS_MARGIN * kappa)
    s = arc_length(pts)
    dense = points_at(pts, np.linspace(0.0, s[-1], max(2, math.ceil(s[-1] / cfg.h) + 1)), s)
    agl_d = dense[:, 2] - terrain.height_at(dense[:, 0], dense[:, 1])
    runs = _reachable(anchors(dense[:, :2], 0.5 / radius, cfg.h), dense, radius, terrain, cfg)
    if runs:
        # before the first anchor and after the last the path is pursued as it is (a path
        # that bends from its start, a small zone's U-turns, has its first anchor inside it:
        # dropping that lead-in left the leader a few metres of track)
        first, last = runs[0][0], runs[-1][1]
        parts, agls = [dense[:first, :2]], [agl_d[:first]]
        for k, (i0, i1) in enumerate(runs):
            if k:
                j0, j1 = runs[k - 1][1], i0
                join = _join(pose(dense, j0, -1), pose(dense, j1, +1), radius, terrain, cfg)
                f = np.linspace(0.0, 1.0, len(join) + 2)[1:-1]
                parts.append(join)
                agls.append(agl_d[j0] + f * (agl_d[j1] - agl_d[j0]))
            parts.append(dense[i0 : i1 + 1, :2])
            agls.append(agl_d[i0 : i1 + 1])
        parts.append(dense[last + 1 :, :2])
        agls.append(agl_d[last + 1 :])
        path = np.vstack(parts)
        agl_p = np.concatenate(agls)
        look = max(2.0 * cfg.h, 0.25 * radius)
    else:
        path, agl_p, look = dense[:, :2], agl_d, max(2.0 * cfg.h, 1.0 / kappa)
    keep = np.concatenate([[True], np.hypot(*np.diff(path, axis=0).T) > 1e-9])
    path, agl_p = path[keep], agl_p[keep]
    sp = arc_length(path)
    q = np.linspace(0.0, sp[-1], max(2, math.ceil(sp[-1] / cfg.h) + 1))
    path, agl_p = points_at(path, q, sp), np.interp(q, sp, agl_p)
    n = path.shape[0]
    xy = np.empty((3 * n + 8, 2))
    idx = np.empty(3 * n + 8, dtype=np.int64)
    k = pursue(np.ascontiguousarray(path), cfg.h, look, kappa, kappa / (0.5 * look), xy, idx)
    xy, idx = xy[:k], idx[:k]
    z = terrain.height_at(xy[:, 0], xy[:, 1]) + np.maximum(agl_p[idx], cfg.z_floor)
    return np.column_stack([xy, z])


#: A Dubins join that turns this much more than the path it replaces (radians) loops around
#: (:func:`_reachable`); the tightest lane-to-lane bulb turn (two lanes on one line) turns 4π/3
#: more than the U-turn's π.
LOOP_EXCESS = 1.4 * math.pi


def _join(a, b, radius: float, terrain: Terrain, cfg) -> np.ndarray:
    """The inner points (every ``cfg.h``) of the Dubins join from pose ``a`` to ``b``: the
    shortest word whose points keep out of the forbidden cells (:func:`_off_limits`: the no-fly
    zones and the band's cliffs), the shortest one if every word crosses them (the formation's
    check then names the place). Where the shortest is clear it is the join, as before."""
    from fm2plan.numerics import dubins

    ways = dubins.words(a, b, radius)
    for k, (word, lengths) in enumerate(ways):
        join = dubins.sample(a, word, lengths, radius, cfg.h)[1:-1, :2]
        if not _off_limits(join, terrain, cfg):
            if k:
                log.info(
                    "formation: fixed-wing: the turn at (%.0f, %.0f) m is flown %s (%.0f m), the "
                    "shorter ones crossing a no-fly cell",
                    a[0],
                    a[1],
                    word,
                    sum(lengths),
                )
            return join
    word, lengths = ways[0]
    return dubins.sample(a, word, lengths, radius, cfg.h)[1:-1, :2]


def _turning(word: str, lengths, radius: float) -> float:
    """The total turning (radians) of a Dubins word of piece ``lengths`` (metres)."""
    return sum(abs(float(v)) for c, v in zip(word, lengths) if c != "S") / radius


def _reachable(runs, dense: np.ndarray, radius: float, terrain: Terrain, cfg) -> list[tuple[int, int]]:
    """The anchors :func:`fixed_wing_track` joins: ``runs`` without an anchor shorter than
    ``2 radius`` that the join from the anchor before reaches only by looping around (a Dubins
    join turning :data:`LOOP_EXCESS` more than the path between them) over a forbidden cell.

    Such an anchor is the short straight piece of a link between two lanes less than ``2
    radius`` apart (a U-turn whose two corners the smoothing rounded apart), which a fixed-wing
    cannot enter by a quarter turn at its first corner: the join circles once more, hundreds
    of metres beyond the lane's end, and where that circle crosses a no-fly zone (a cliff the
    band cuts out) no UAV may fly it. The lane before is then joined to the anchor after it by
    one bulb turn, as any U-turn narrower than ``2 radius`` is. A loop that stays clear is
    kept (it is flyable; the plans that have one are unchanged). The first and last anchors
    are kept."""
    from fm2plan.numerics import dubins

    if len(runs) < 3:
        return list(runs)
    kept = [runs[0]]
    for k in range(1, len(runs)):
        i0, i1 = runs[k]
        if k < len(runs) - 1 and (i1 - i0) * cfg.h < 2.0 * radius:
            a, b = pose(dense, kept[-1][1], -1), pose(dense, i0, +1)
            word, lengths = dubins.shortest(a, b, radius)
            net = abs(math.remainder(b[2] - a[2], 2.0 * math.pi))
            if _turning(word, lengths, radius) - net >= LOOP_EXCESS and _off_limits(
                dubins.sample(a, word, lengths, radius, cfg.h)[:, :2], terrain, cfg
            ):
                log.info(
                    "formation: fixed-wing: the short straight at (%.0f, %.0f) m is flown through "
                    "by one bulb turn (the join to it loops over a no-fly cell)",
                    dense[i0, 0],
                    dense[i0, 1],
                )
                continue
        kept.append(runs[k])
    return kept


def _in_forbidden(xy: np.ndarray, terrain: Terrain, cfg) -> np.ndarray:
    """Which of the points (n, 2) lie in a forbidden cell (all False without any)."""
    if cfg.forbidden is None:
        return np.zeros(len(xy), bool)
    from fm2plan.flight.formation.safety import in_forbidden

    return np.asarray(in_forbidden(xy, terrain, cfg), bool)


def _segments_forbidden(xy: np.ndarray, terrain: Terrain, cfg, n: int = 8) -> np.ndarray:
    """Which of the points (n, 2) have a forbidden cell on themselves or on the segments to
    their neighbours (``n`` points along each, as the checks sample them)."""
    bad = _in_forbidden(xy, terrain, cfg)
    if len(xy) < 2 or cfg.forbidden is None:
        return bad
    f = np.linspace(0.0, 1.0, n + 1)[1:-1]
    q = xy[:-1, None, :] + f[None, :, None] * (xy[1:] - xy[:-1])[:, None, :]
    seg = _in_forbidden(q.reshape(-1, 2), terrain, cfg).reshape(len(xy) - 1, len(f)).any(axis=1)
    bad[:-1] |= seg
    bad[1:] |= seg
    return bad


def _off_limits(xy: np.ndarray, terrain: Terrain, cfg) -> bool:
    """Whether any of the points (n, 2) lies in a forbidden cell (``cfg.forbidden``: the no-fly
    zones and the band's cliffs), where no UAV may fly: a track through one is refused, so
    avoiding it changes no plan that was made."""
    return bool(_in_forbidden(xy, terrain, cfg).any())


def anchors(xy: np.ndarray, kappa_ok: float, h: float) -> list[tuple[int, int]]:
    """Index ranges (inclusive) of the runs of a polyline (sampled every ``h``) whose curvature,
    averaged over five samples, is at most ``kappa_ok``; runs shorter than three samples are
    left out."""
    if len(xy) < 5:
        return []
    d = np.diff(xy, axis=0)
    psi = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    k = np.abs(np.diff(psi)) / h  # at the interior vertices 1..n-2
    k = np.concatenate([[0.0], moving_average(k, 2), [0.0]])
    ok = k <= kappa_ok
    runs, i, n = [], 0, len(ok)
    while i < n:
        if not ok[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and ok[j + 1]:
            j += 1
        if j - i >= 2:
            runs.append((i, j))
        i = j + 1
    return runs


def pose(p: np.ndarray, i: int, side: int) -> tuple[float, float, float]:
    """(x, y, heading) at sample i, the heading from the two samples on one side (-1 before,
    +1 after) of it."""
    j = min(max(i + 2 * side, 0), len(p) - 1)
    a, b = (j, i) if side < 0 else (i, j)
    return float(p[i, 0]), float(p[i, 1]), math.atan2(p[b, 1] - p[a, 1], p[b, 0] - p[a, 0])


def speed_band(env: Envelope) -> float:
    """Fixed-wing: the share ``delta`` by which a follower's speed may differ from the leader's.

    A follower at lateral offset y on a turn of curvature k flies ``1 - k y`` times the leader's
    speed; with ``|k y| <= delta = (1 - sqrt(v_min / v_max)) / 2`` every UAV can stay within
    ``[v_min, v_max]`` at a leader speed inside the band.
    """
    return 0.5 * (1.0 - math.sqrt(env.min_speed_mps / env.max_speed_mps))


def slope_limits(cfg) -> tuple[float, float, float]:
    """A fixed-wing's profile limits per metre flown: climb ``up``, descent ``down`` and slope change.

    ``up = SLOPE_MARGIN * max_climb_mps / v`` and ``down = SLOPE_MARGIN * max_descent_mps / v``,
    ``v`` the slowest speed a UAV can be made to fly (the minimum speed, or with followers beside
    the leader, the minimum speed of the slowest one scaled to the fastest, :func:`speed_band`);
    the slope swings from a full climb to a full descent over at most ``2 w``, ``w = cruise² / a``
    the distance over which the vehicle can change its vertical speed (``a = min(max_accel_mps2,
    g tan(max_bank_deg))``): ``curvature = (up + down) / (2 w)``.
    """
    env = cfg.env
    delta = speed_band(env) if cfg.lateral else 0.0
    v = env.min_speed_mps * (1.0 + delta) / (1.0 - delta)
    up = SLOPE_MARGIN * env.max_climb_mps / v
    down = SLOPE_MARGIN * env.max_descent_mps / v
    a = min(env.max_accel_mps2, env.max_lateral_accel_mps2)
    w = env.cruise_speed_mps**2 / a
    return up, down, (up + down) / (2.0 * w)


def limit_slope(xyz: np.ndarray, cfg, top=None, hard_floor=None) -> tuple[np.ndarray, bool]:
    """A fixed-wing's vertical profile: the lowest at or above ``xyz[:, 2]`` that it can fly.

    The least-area profile over the heights of ``xyz`` (its floor: the ground plus the height
    asked, at least ``min_agl_m`` over the highest surface) within the climb and descent slopes
    and the slope change of :func:`slope_limits` over the horizontal arc length, and under ``top``
    when one is given (:func:`fm2plan.numerics.profile.lowest_profile`). With ``hard_floor`` the
    heights of ``xyz`` are a target it dips under only where the limits and ``top`` leave no
    other way, never under ``hard_floor``; without, it only raises.

    Returns
    -------
    ndarray, shape (n, 3)
        ``xyz`` with the profile's heights (a copy).
    bool
        False when no such profile keeps under ``top``; the heights are then the lowest profile
        without it (they exceed ``top`` somewhere).
    """
    from fm2plan.numerics.profile import lowest_profile

    up, down, curv = slope_limits(cfg)
    out = xyz.copy()
    s = arc_length(xyz[:, :2])
    keep = np.concatenate([[True], np.diff(s) > 1e-9])
    grp = np.cumsum(keep) - 1

    def merged(v, how):  # repeated points share a value (the highest floor, the lowest top)
        if v is None:
            return None
        v = np.asarray(v, dtype=float)
        if keep.all():
            return v
        r = np.full(int(keep.sum()), -np.inf if how is np.maximum else np.inf)
        how.at(r, grp, v)
        return r

    z, ok = lowest_profile(
        merged(xyz[:, 2], np.maximum),
        s[keep],
        up=up,
        down=down,
        curvature=curv,
        top=merged(top, np.minimum),
        hard_floor=merged(hard_floor, np.maximum),
    )
    z = z[grp]
    out[:, 2] = np.maximum(z, xyz[:, 2] if hard_floor is None else np.minimum(hard_floor, xyz[:, 2]))
    return out, ok


def fixed_wing_followers(lead, off, terrain, cfg):
    """Fixed-wing followers on the leader's track offset by their slot, (m + 1, K, 3) and errors.

    ``back`` metres behind the leader along its track (the track extended straight before its
    start), ``right`` across it times an attenuation that keeps the offset curve's speed within
    the band ``[min_speed, max_speed]`` of the leader's in turns, ``up`` above its own ground:
    each follower tracks ``height_agl_m + up`` over the ground below it with the lowest profile
    its slopes allow (:func:`follower_profile`), as the leader does. Where no such profile stays
    under the ceiling (a cliff beside the leader's track), the follower closes in toward the
    leader's track there (shrinking its lateral offset, down to falling in behind the leader on
    its track, where the leader's own profile is legal) and the profile is planned again. The
    geometry must then keep the hard invariant as it is: a fixed-wing cannot hold or step aside.
    Where two followers of one rank (a triangle's) close in at the same place they would meet
    on the track: the later ones then fall in behind, :data:`TRAIL_SEP` min separations further
    back each where they close in, easing back within half the speed band (:func:`_trail`).
    """
    env = cfg.env
    m = off.shape[0]
    K = lead.shape[0]
    s_lead = arc_length(lead[:, :2])
    trail = TRAIL_SEP * float(cfg.sep) * max(m - 1, 0)
    # the track extended straight before its start (followers start behind the leader)
    ext = float(np.abs(off[:, 0]).max()) + trail + cfg.h
    d0 = lead[1, :2] - lead[0, :2]
    d0 /= max(float(np.linalg.norm(d0)), 1e-12)
    pre = lead[0, :2][None] - np.linspace(ext, 0.0, 33)[:-1, None] * d0[None]
    track = np.vstack([pre, lead[:, :2]])
    s_track = np.concatenate([np.linspace(-ext, 0.0, 33)[:-1], s_lead])
    heading = np.gradient(track, s_track, axis=0)
    heading /= np.maximum(np.linalg.norm(heading, axis=1), 1e-12)[:, None]
    psi = np.unwrap(np.arctan2(heading[:, 1], heading[:, 0]))
    kappa = np.gradient(psi, s_track)
    # speed band: a follower at lateral offset y on a turn of curvature k flies (1 - k y) times
    # the leader's speed; keep |k y| within half the band left by max/min speed
    delta = speed_band(env)
    win = max(3, int(round(2.0 * float(np.abs(off[:, 1]).max() + cfg.sep) / cfg.h)))
    k_env = running_max(np.abs(kappa), 2 * win)
    geo = (s_lead, s_track, track, heading, k_env, delta, win)
    pos = np.empty((m + 1, K, 3))
    pos[0] = lead
    keeps, shares = [], []
    for i in range(m):
        pos[1 + i], keep, share = _follower(i, off[i], geo, terrain, cfg)
        keeps.append(keep)
        shares.append(share)
    if not admissible_all(pos, terrain, cfg):
        moved = _trail(pos, off, keeps, shares, geo, terrain, cfg)
        if moved is not None and admissible_all(moved, terrain, cfg):
            pos = moved
        else:
            raise InfeasibleError(*_why(pos, terrain, cfg), "formation")
    rigid = slot_positions(lead, headings(lead, cfg.n_sub), np.ones((m, K)), off, terrain, cfg)
    return pos, np.linalg.norm(pos[1:] - rigid, axis=2)


#: How far behind one another (in min separations) followers of one rank fall in on the
#: leader's track where they close in at the same place (:func:`fixed_wing_followers`).
TRAIL_SEP = 1.5


def _follower(i: int, slot, geo, terrain: Terrain, cfg, keep=None, extra=None):
    """Follower ``i``'s positions (K, 3) at its ``slot`` (back, right, up) and the share of its
    lateral offset kept (K,) (:func:`fixed_wing_followers`). ``keep``: that share, given (no
    closing in planned again); ``extra`` (K,): metres further back along the track."""
    s_lead, s_track, track, heading, k_env, delta, win = geo
    K = len(s_lead)
    b, r, u = (float(v) for v in slot)
    sq = s_lead - b - (0.0 if extra is None else extra)
    base = np.column_stack([np.interp(sq, s_track, track[:, a]) for a in range(2)])
    hd = np.column_stack([np.interp(sq, s_track, heading[:, a]) for a in range(2)])
    normal = np.column_stack([hd[:, 1], -hd[:, 0]])
    kk = np.interp(sq, s_track, k_env)
    att = np.ones(K) if r == 0 else np.minimum(1.0, delta / np.maximum(kk * abs(r), 1e-12))
    att = gaussian(att, 0.5 * win)
    if keep is not None:
        p, _ = follower_profile(base + (r * att * keep)[:, None] * normal, u, terrain, cfg)
        return p, keep, att * keep
    keep = np.ones(K)  # the share of the lateral offset kept (1: the slot; 0: on the track)
    for attempt in range(CLOSE_IN_STEPS + 1):
        xy = base + (r * att * keep)[:, None] * normal
        p, bad = follower_profile(xy, u, terrain, cfg)
        # a slot over a forbidden cell (a cliff the band cuts out, a no-fly zone) closes in as
        # one over the ceiling does: the leader's track behind it keeps out of them
        nofly = np.flatnonzero(_segments_forbidden(xy, terrain, cfg))
        if bad is None and not len(nofly):
            break
        where_bad = nofly if bad is None else np.union1d(bad, nofly)
        if bad is None and (r == 0 or attempt == CLOSE_IN_STEPS or keep[where_bad].max() <= 0.0):
            k = int(nofly[0])
            raise InfeasibleError(
                f"fixed-wing formation: follower-{i + 1} near ({xy[k, 0]:.0f}, {xy[k, 1]:.0f}) "
                "crosses a no-fly cell (a no-fly zone or a cliff the band cuts out) even closed "
                "in on the leader's track; use a line formation or a smaller spacing_m",
                "formation",
                at=(xy[k, 0], xy[k, 1]),
            )
        if r == 0 or attempt == CLOSE_IN_STEPS or keep[where_bad].max() <= 0.0:
            lo, _ = sample_bounds(p[:, :2], terrain, cfg)
            over = p[bad, 2] - np.minimum(terrain.height_at(p[bad, 0], p[bad, 1]), lo[bad])
            k = int(bad[np.argmax(over)])
            where = "on the leader's track" if r == 0 else "even closed in on the leader's track"
            raise InfeasibleError(
                f"fixed-wing formation: follower-{i + 1} cannot track the terrain near "
                f"({p[k, 0]:.0f}, {p[k, 1]:.0f}) {where}: the lowest profile keeping "
                f"min_agl_m ({cfg.min_agl:g} m) within its climb and descent slopes is "
                f"{over.max():.0f} m over the surface below there, above the ceiling "
                f"({cfg.ceiling:g} m)",
                "airspace.ceiling_agl_m",
                at=(p[k, 0], p[k, 1]),
            )
        # close in where the profile breaks the ceiling, from ``win`` samples before to
        # ``win`` after, blending in and out over a Gaussian of ``win / 2`` samples (its
        # ±3 sigma outside that stretch, so the stretch itself closes in in full)
        near = np.zeros(K)
        near[where_bad] = 1.0
        near = running_max(near, win + int(math.ceil(1.5 * win)))
        step = 0.5 if attempt < CLOSE_IN_STEPS - 1 else 0.0
        keep = np.minimum(keep, gaussian(keep * (1.0 - near * (1.0 - step)), 0.5 * win))
        keep[keep > 1.0 - 1e-6] = 1.0
    if keep.min() < 0.99:
        log.info(
            "formation: follower-%d closes in on the leader's track at %d of %d samples "
            "(down to %.0f %% of its lateral offset) to stay under the ceiling",
            i + 1,
            int((keep < 0.99).sum()),
            K,
            100.0 * float(keep.min()),
        )
    return p, keep, att * keep


def _trail(pos, off, keeps, shares, geo, terrain: Terrain, cfg):
    """The formation with followers of one rank (equal ``back``, a triangle's two) that would
    meet beside each other falling in behind on the track where any of them gives up lateral
    offset: closing in (``keeps``) or drawn in by the turns' speed band (``shares``, the share
    of the offset flown). The ``k``-th of the rank (from 0) trails ``k`` ``TRAIL_SEP`` min
    separations further back, times the most offset any of the rank gives up there, eased
    over a Gaussian long enough that the along-track rate stays within half the speed band.
    None when no follower moves."""
    s_lead, s_track, track, heading, k_env, delta, win = geo
    out, changed = pos.copy(), False
    ds = max(float(s_lead[-1]) / max(len(s_lead) - 1, 1), 1e-9)
    for rank in np.unique(off[:, 0]):
        members = [i for i in range(len(off)) if off[i, 0] == rank]
        if len(members) < 2 or min(float(shares[i].min()) for i in members) >= 0.99:
            continue
        given = np.max([1.0 - shares[i] for i in members], axis=0)
        for k, i in enumerate(members[1:], start=1):
            extra_m = TRAIL_SEP * float(cfg.sep) * k
            # a step eased by a Gaussian of sigma rises at most 1 / (sigma sqrt(2 pi)) per metre
            sigma_m = extra_m / (math.sqrt(2.0 * math.pi) * 0.5 * delta)
            ramp = gaussian(running_max(given, 2 * win), sigma_m / ds)
            out[1 + i], _, _ = _follower(i, off[i], geo, terrain, cfg, keep=keeps[i], extra=extra_m * ramp)
            changed = True
            log.info(
                "formation: follower-%d falls in %.0f m behind where its rank gives up its lateral offset",
                i + 1,
                extra_m,
            )
    return out if changed else None


def _why(pos, terrain: Terrain, cfg) -> tuple[str]:
    """The message of a formation that breaks the hard invariant: which UAV, where and why
    (the surface, the ceiling, a no-fly cell, or two UAVs too close)."""
    from fm2plan.flight.formation.safety import segments_ok

    names = ["leader"] + [f"follower-{i}" for i in range(1, pos.shape[0])]
    for a in range(pos.shape[0]):
        p = pos[a]
        if segments_ok(p, terrain, cfg):
            continue
        lo_k, hi_k = 0, len(p) - 1  # bisect to the first segment that fails
        while hi_k - lo_k > 1:
            mid = (lo_k + hi_k) // 2
            if segments_ok(p[: mid + 1], terrain, cfg):
                lo_k = mid
            else:
                hi_k = mid
        # the worst point of that segment (the kernel samples it a quarter cell apart or closer)
        f = np.linspace(0.0, 1.0, 65)[:, None]
        q = p[hi_k - 1] + f * (p[hi_k] - p[hi_k - 1])
        lo, hi = terrain.bounds_at(q[:, 0], q[:, 1])
        nofly = _in_forbidden(q[:, :2], terrain, cfg)
        if nofly.any():
            k = int(np.argmax(nofly))
            why = "crosses a no-fly cell (a no-fly zone or a cliff the band cuts out)"
        elif float((q[:, 2] - lo).max()) > cfg.ceiling:
            k = int(np.argmax(q[:, 2] - lo))
            why = f"would fly {q[k, 2] - lo[k]:.0f} m over the surface, above the ceiling"
            why += f" ({cfg.ceiling:g} m)"
        else:
            k = int(np.argmin(q[:, 2] - hi))
            why = f"would fly {q[k, 2] - hi[k]:.0f} m over the surface (or an obstacle), under"
            why += f" min_agl_m ({cfg.min_agl:g} m)"
        x, y = q[k, 0], q[k, 1]
        return (
            f"fixed-wing formation: on the leader's track offset by the shape, {names[a]} near "
            f"({x:.0f}, {y:.0f}) {why}; use a line formation or a smaller spacing_m",
        )
    return (
        f"fixed-wing formation: flying the leader's track offset by the shape, two UAVs come "
        f"{min_distance_of(pos):.1f} m apart (min_separation_m {cfg.sep:g}); use a line "
        "formation, a larger spacing_m, or wider lanes",
    )


def follower_profile(xy: np.ndarray, up: float, terrain: Terrain, cfg):
    """A fixed-wing follower's samples over its own ground: ``(n, 3)`` and where they break the ceiling.

    The floor is ``height_agl_m + up`` over the ground below each sample, at least ``z_floor``
    over it and ``min_agl_m`` over the highest surface next to it (:func:`sample_bounds`); the
    top is the ceiling over the lowest; the heights are the lowest profile over the floor within
    the slopes (:func:`limit_slope`), dipping under the height asked (never under ``min_agl_m``)
    where no profile over it stays under the ceiling. Returns the samples and None, or the
    samples of the lowest profile it can fly at all (over ``min_agl_m``, without the ceiling)
    and the indices where that is above the ceiling.
    """
    ground = terrain.height_at(xy[:, 0], xy[:, 1])
    lo, hi = sample_bounds(xy, terrain, cfg)
    floor = np.maximum(ground + max(cfg.height_agl + up, cfg.z_floor), hi + cfg.min_agl + 1e-3)
    top = np.minimum(ground, lo) + cfg.ceiling - 1e-3
    if math.isinf(cfg.ceiling):
        return limit_slope(np.column_stack([xy, floor]), cfg)[0], None
    target = np.column_stack([xy, np.minimum(floor, np.maximum(top, hi + cfg.min_agl + 1e-3))])
    p, ok = limit_slope(target, cfg, top)
    if not ok:  # under the height asked where the slopes leave no other way under the ceiling
        p, ok = limit_slope(target, cfg, top, hard_floor=hi + cfg.min_agl + 1e-3)
    if ok:
        return p, None
    # the lowest profile it can fly at all (over min_agl_m): where it is above the ceiling
    low = limit_slope(np.column_stack([xy, hi + cfg.min_agl + 1e-3]), cfg)[0]
    bad = np.flatnonzero(low[:, 2] > top)
    if bad.size == 0:  # numerically at the top: where the target profile is above it
        bad = np.flatnonzero(p[:, 2] > top - 1e-6)
    return low, bad


def running_max(a: np.ndarray, win: int) -> np.ndarray:
    """Maximum of ``a`` over ``±win`` samples (the ends repeated)."""
    from scipy.ndimage import maximum_filter1d

    return maximum_filter1d(a, size=2 * win + 1, mode="nearest")


def gaussian(a: np.ndarray, sigma: float) -> np.ndarray:
    """``a`` smoothed by a Gaussian of ``sigma`` samples (the ends repeated)."""
    from scipy.ndimage import gaussian_filter1d

    return gaussian_filter1d(a, sigma, mode="nearest")


def moving_average(a: np.ndarray, win: int) -> np.ndarray:
    """Mean of ``a`` over ``±win`` samples (the ends repeated)."""
    from scipy.ndimage import uniform_filter1d

    return uniform_filter1d(a, size=2 * win + 1, mode="nearest")
