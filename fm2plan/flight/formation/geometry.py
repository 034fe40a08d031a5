"""Geometry of the formation: the leader's frame, the shape's scales and the followers' slots.

The heading at each leader sample is a smoothed tangent (:func:`headings`); each follower's slot
is the leader's position plus its offset in that frame (:func:`frame_offsets`), shrunk toward the
leader where the terrain's gray level is low (:func:`subgoal_scales`, :func:`shape_scales`), at
its own height over its own ground (:func:`slot_z`): :func:`fm2plan.flight.formation.formation`
Notes 2–4.
"""

from __future__ import annotations

import math

import numpy as np

from fm2plan.core.geometry import in_frame, true_runs
from fm2plan.flight.formation.columns import check_args
from fm2plan.flight.formation.config import S_STEP, SEP_MARGIN, W_GOAL
from fm2plan.flight.formation.safety import sample_bounds

__all__ = [
    "KNOT_M",
    "VERTICAL_ACCEL_SHARE",
    "clip_to_grid",
    "even_rates",
    "filled_dips",
    "frame_offsets",
    "gentle_knots",
    "headings",
    "lowest_gentle",
    "no_dips_to_top",
    "shape_scales",
    "slot_positions",
    "slot_z",
    "smoothed_up",
    "subgoal_scales",
    "tracking_gentle",
    "transit_halves",
    "vertical_bend",
]


def headings(lead: np.ndarray, n_sub: int) -> np.ndarray:
    """Unit horizontal heading per sample, shape (n_t, 2): from one cycle before to one after."""
    n = lead.shape[0]
    idx = np.arange(n)
    a = lead[np.clip(idx + n_sub, 0, n - 1), :2] - lead[np.clip(idx - n_sub, 0, n - 1), :2]
    norm = np.linalg.norm(a, axis=1)
    ok = norm > 1e-6
    if not ok.any():
        h = np.zeros((n, 2))
        h[:, 0] = 1.0
        return h
    a[ok] /= norm[ok, None]
    # carry the last good heading over stops (forward, then backward for a leading gap)
    good = np.where(ok, idx, -1)
    good = np.maximum.accumulate(good)
    first = int(np.argmax(ok))
    good[good < 0] = first
    return a[good]


def frame_offsets(off: np.ndarray, head: np.ndarray) -> np.ndarray:
    """Offsets (back, right, up) in the leader's frame -> world displacements, shape (m, 3)."""
    hx, hy = float(head[0]), float(head[1])
    d = np.empty_like(off)
    d[:, 0] = -off[:, 0] * hx + off[:, 1] * hy
    d[:, 1] = -off[:, 0] * hy - off[:, 1] * hx
    d[:, 2] = off[:, 2]
    return d


def subgoal_scales(
    lead: np.ndarray, head: np.ndarray, ks: np.ndarray, off: np.ndarray, s_min: float, terrain, cfg
) -> tuple[np.ndarray, np.ndarray]:
    """Each follower's scale at the leader samples ``ks`` and why it is reduced, both shape
    (len(ks), m): the deformed subgoal's (:func:`fm2plan._kernels.checks.subgoal_scales`; the
    samples are independent, so they are shared between :func:`fm2plan.runtime.threads.threads`)
    and its code in :data:`fm2plan.core.model.SHAPE_REASONS` (int8).

    At each sample the candidate subgoals lie on the rays from the leader to the slots, at scales
    from 1 down to ``s_min`` by ``S_STEP``, clipped to the grid. A subgoal keeps the leader's
    height above its own ground (plus the shape's up offset), since each UAV's sensor footprint
    depends on its own height above ground, but strays at most ``height_agl_m`` from the rigid
    shape's altitude; where the ground rises more than that (a valley wall) the gray level there
    is low and the shape shrinks. The gray level of a subgoal is taken relative to the one it
    would have over a uniform surface (the leader's clearance plus the shape's up offset): a
    follower flown below the leader by design (a pyramid) keeps its shape over the open sea.
    A follower takes the largest scale, at most that relative gray level, whose relative gray
    level is at least ``W_GOAL``; when per-follower scales bring two subgoals within
    ``SEP_MARGIN`` separations (a line: the second follower shrunk onto the first), all take the
    smallest.
    """
    from fm2plan._kernels import checks as kernels
    from fm2plan.runtime.threads import over_rows

    scales = np.arange(1.0, s_min - 1e-9, -S_STEP)
    if scales.size == 0 or scales[-1] > s_min + 1e-9:
        scales = np.append(scales, s_min)
    g = terrain.grid
    k = check_args(terrain, cfg)
    lead = np.ascontiguousarray(lead, dtype=np.float64)
    head = np.ascontiguousarray(head, dtype=np.float64)
    off = np.ascontiguousarray(off, dtype=np.float64)
    args = (
        off,
        scales,
        float(s_min),
        k.surface,
        k.hcol,
        float(cfg.min_agl),
        float(cfg.sat),
        float(cfg.height_agl),
        float(cfg.z_floor),
        float(SEP_MARGIN * cfg.sep),
        float(W_GOAL),
        float(g.x0 + (g.nx - 1) * g.cell),
        float(g.y0 + (g.ny - 1) * g.cell),
        bool(cfg.keep_up),
        bool(cfg.tiling),
    )
    ks = np.asarray(ks, dtype=np.int64)
    out = over_rows(lambda part: kernels.subgoal_scales(lead, head, part, *args), ks, 256)
    return out[:, 0], out[:, 1].astype(np.int8)


def shape_scales(
    lead: np.ndarray, head: np.ndarray, off: np.ndarray, s_min: float, terrain, cfg
) -> tuple[np.ndarray, np.ndarray]:
    """Shape scale of every follower at every sample and why it is reduced, both shape (m, K)
    (:func:`fm2plan.flight.formation.formation` Notes 3; the codes of
    :data:`fm2plan.core.model.SHAPE_REASONS`, int8: at each sample the reason of the cycle end
    that sets the scale there, ``none`` where the scale is 1; ``grid_edge`` wherever the slot is
    clipped to the grid, whatever its scale)."""
    n = cfg.n_sub
    K = lead.shape[0]
    ends = np.arange(0, K, n)
    raw, why = subgoal_scales(lead, head, ends, off, s_min, terrain, cfg)
    if raw.shape[0] > 1:
        # running minimum over the neighbouring cycles, each keeping the reason of its minimum
        pad = np.vstack([raw[:1], raw, raw[-1:]])
        pwhy = np.vstack([why[:1], why, why[-1:]])
        three = np.stack([pad[:-2], pad[1:-1], pad[2:]])
        pick = np.argmin(three, axis=0)
        raw = np.take_along_axis(three, pick[None], axis=0)[0]
        why = np.take_along_axis(np.stack([pwhy[:-2], pwhy[1:-1], pwhy[2:]]), pick[None], axis=0)[0]
    if raw.shape[0] == 1:
        return np.repeat(raw.T, K, axis=1), np.repeat(why.T, K, axis=1)
    from scipy.interpolate import PchipInterpolator

    k = np.arange(K)
    scale = np.clip(PchipInterpolator(ends, raw, axis=0)(k).T, s_min, 1.0)
    # each sample: the reason of the lower of the two cycle ends around it
    j = np.clip(np.searchsorted(ends, k, side="right") - 1, 0, ends.size - 1)
    j1 = np.minimum(j + 1, ends.size - 1)
    low = np.where(raw[j1] < raw[j], j1[:, None], j[:, None])  # (K, m)
    reason = np.take_along_axis(why, low, axis=0).T.copy()
    reason[scale >= 1.0 - 1e-9] = 0
    return scale, _grid_edge(lead, head, off, scale, reason, terrain)


def _grid_edge(lead, head, off, scale, reason, terrain) -> np.ndarray:
    """``reason`` with ``grid_edge`` where a follower's slot at its scale lies beyond the grid
    (:func:`slot_positions` clips it there: the shape flown is smaller than its scale)."""
    from fm2plan._kernels.checks import WHY_GRID_EDGE

    g = terrain.grid
    for i, (b, r, _) in enumerate(off):
        x, y = in_frame(lead, head, b, r, scale[i])
        out = (x < g.x0) | (x > g.x0 + (g.nx - 1) * g.cell) | (y < g.y0) | (y > g.y0 + (g.ny - 1) * g.cell)
        reason[i, out] = WHY_GRID_EDGE
    return reason


def slot_positions(
    lead: np.ndarray, head: np.ndarray, scale: np.ndarray, off: np.ndarray, terrain, cfg, *, hold=None
) -> np.ndarray:
    """Every follower's slot at every sample, shape (m, K, 3)
    (:func:`fm2plan.flight.formation.formation` Notes 4); ``hold`` (K,) 0..1, optional: how far
    the slots hold the shape's level (:func:`slot_z`) besides where the leader flies high."""
    m, K = scale.shape
    out = np.empty((m, K, 3))
    g = terrain.grid
    lead_agl = lead[:, 2] - terrain.height_at(lead[:, 0], lead[:, 1])
    transits = None
    if hold is not None:
        from scipy.ndimage import binary_propagation

        # each transit with the survey samples next to it where the leader already flies
        # over the height asked (climbing out, or still coming down)
        transits = binary_propagation(hold > 0, mask=(hold > 0) | (lead_agl > cfg.height_agl))
        # the sorties' legs from and to the sites (runs at the track's ends), not the links
        # between zones within it
        for a, b in true_runs(transits):
            if a > 0 and b < K:
                transits[a:b] = False
    for i in range(m):
        b, r, u = off[i]
        s = scale[i]
        x, y = in_frame(lead, head, b, r, s)
        x = np.clip(x, g.x0, g.x0 + (g.nx - 1) * g.cell)
        y = np.clip(y, g.y0, g.y0 + (g.ny - 1) * g.cell)
        out[i, :, 0] = x
        out[i, :, 1] = y
        su = u if cfg.keep_up else s * u
        rigid = lead[:, 2] + su
        if cfg.track:
            # a survey tracking the height asked: each follower tracks it over its own ground,
            # holding the shape's level only on the transits (on 120 % slopes a follower at the
            # leader's height over its ground, blended toward that level where the leader rode
            # high, flew 1.1-1.7 times the height asked)
            held = np.zeros(K) if hold is None else np.asarray(hold, float)
            agl = cfg.height_agl + su
        else:
            held = np.clip(lead_agl / cfg.height_agl - 1.0, 0.0, 1.0)
            if hold is not None:
                held = np.maximum(held, hold)
            agl = lead_agl + su
        out[i, :, 2] = slot_z(x, y, rigid, agl, terrain, cfg, hold=held)
        if hold is not None:
            # a closed shape (cfg.compact) smooths only what its slots rise over the shape's
            # level, the leader's profile (gentle already) kept; otherwise the slots' heights
            base = rigid if cfg.compact else None
            out[i, :, 2] = smoothed_up(out[i], hold, terrain, cfg, base=base)
            if cfg.compact and not math.isfinite(cfg.ceiling):
                out[i, :, 2] = no_dips_to_top(
                    out[i, :, 2], lead[:, 2], transits, min_dip_m=0.5 * cfg.height_agl
                )
    return out


def transit_halves(on: np.ndarray) -> list[tuple[int, int, int]]:
    """Each run of ``on`` (K,) bool (a transit) split between the surveys at its ends, as
    ``(lo, hi, at)``: the samples ``lo:hi`` nearer the survey sample ``at`` (``lo - 1`` before
    the run, ``hi`` after it). A run with a survey at one end only goes toward it whole; one
    with none (the whole track) is left out."""
    k = len(on)
    halves = []
    for a, b in true_runs(on):
        mid = (a + b) // 2 if a > 0 and b < k else (b if a > 0 else a)
        if a > 0 and mid > a:
            halves.append((a, mid, a - 1))
        if b < k and b > mid:
            halves.append((mid, b, b))
    return halves


def no_dips_to_top(
    z: np.ndarray, lead_z: np.ndarray, on: np.ndarray, *, even: bool = True, min_dip_m: float = 0.0
) -> np.ndarray:
    """A follower's heights ``z`` (K,) on each run of ``on`` (a transit), without the dips it
    would climb out of again, beyond the leader's own, between the survey and the leader's
    highest point on the run's half nearer to it: there ``z`` is raised to the lower of its
    highest before and its highest after (the profile's dips filled), less each dip of the
    leader's own (:func:`filled_dips` of ``lead_z`` less ``lead_z``) deeper than ``min_dip_m``
    that the follower flies whole with it (its heights ``z`` nowhere over the filled profile
    less the dip by more than ``min_dip_m``; where its own floors rise higher into the dip it
    is held over, as before).

    Out of a canyon a follower whose slot ended the survey on the rim holds its height until the
    shape's level has climbed to it, where it would go down the wall to the leader's level and
    climb back with it (the formation waits for it on the way down); into one, it comes down
    once, to its slot on the wall. Where the leader's level itself dips (a valley on a site's
    transit the leader comes down into and climbs out of at its own rates), the follower flies
    the dip with it: it once held the height before the valley, 130-200 m over its ground on a
    mountain site's legs (the followers' median height over all their rows 77-79 m for 60 m
    asked, 61-64 m now, in the same times). A dip copied where a follower's floor rises far
    into it makes climbs and descents of its own, which the formation waits for (on a canyon's
    return, a sortie over the battery); ``min_dip_m`` (half ``height_agl_m``, the rim's bound
    of what a follower comes down to climb again) leaves the leader's small ups and downs to
    the filled profile and bounds those of the follower's own. Held over whole where a floor
    rose a metre into the dip, another mountain site's followers flew 110 / 119 m over their
    ground (median, all rows; 95 / 92 m with the bound, the leader's own 89 m). ``even``: each
    span's filled climb and descent are spread evenly over its samples (:func:`even_rates`)
    before the leader's dips are taken off."""
    out = np.array(z, dtype=float)
    lead_z = np.asarray(lead_z, dtype=float)
    for a, b, at in transit_halves(on):
        top = a + int(np.argmax(lead_z[a:b]))
        # from the survey before to the leader's top, or from the top to the survey after
        lo, hi = (a, top + 1) if at < a else (top, b)
        w = out[lo:hi]
        lw = lead_z[lo:hi]
        f = filled_dips(w)
        if even:
            f = even_rates(f, lw)
        dip = filled_dips(lw) - lw
        for c, d in true_runs(dip > 1e-9):
            # a dip the follower flies with the leader, its own floors rising into it by no
            # more than min_dip_m (a climb and descent of its own of at most that)
            if dip[c:d].max() <= min_dip_m or np.any(w[c:d] > f[c:d] - dip[c:d] + min_dip_m + 1e-6):
                dip[c:d] = 0.0
        out[lo:hi] = np.maximum(w, f - dip)
    return out


def filled_dips(w: np.ndarray) -> np.ndarray:
    """The profile ``w`` (n,) with its dips filled: each sample raised to the lower of the
    highest sample before it and the highest after it (the lowest profile over ``w`` that
    rises to its highest sample, then falls)."""
    w = np.asarray(w, dtype=float)
    if not len(w):
        return w.copy()
    return np.minimum(np.maximum.accumulate(w), np.maximum.accumulate(w[::-1])[::-1])


def even_rates(w: np.ndarray, lead: np.ndarray | None = None) -> np.ndarray:
    """A dip-free profile ``w`` (n,) (rising to its highest sample, then falling) with its climb
    and its descent each spread evenly over the samples: the lowest profile over ``w``, with
    the same ends, whose descent at each sample after the top is at most the larger of a rate
    and the leader's own descent there (its climb before the top: its mirror), the rate the
    least that reaches the last sample from the top (the first from it) without going under
    ``w``. ``lead`` (n,), optional: the leader's heights on the same samples (none: the rate
    alone).

    The formation is timed on one parameter for all its UAVs, so the vertical moves of two
    followers add up when they fall on different samples: on a canyon's transit one follower
    came down 34 m in one sample while the others waited, and another one 13 m in an earlier
    sample while the first waited. Spread evenly, each follower's descent takes about its own
    time at its rate, flown at the same time as the others'. Where the leader comes down a
    wall, that sample's time is the leader's descent already: a follower coming down as much
    costs nothing, where at the even rate alone it was left 80 m over the leader at the
    canyon's floor, the formation waiting there for it."""
    w = np.asarray(w, dtype=float)
    n = len(w)
    out = w.copy()
    if n < 3:
        return out
    top = int(np.argmax(w))
    lz = np.zeros(n) if lead is None else np.asarray(lead, dtype=float)
    for seg, lseg, flip in ((w[top:], lz[top:], False), (w[: top + 1][::-1], lz[: top + 1][::-1], True)):
        m = len(seg)
        if m < 2:
            continue
        k = np.arange(m, dtype=float)
        free = np.maximum(-np.diff(lseg), 0.0)  # the leader's descent into each sample

        def lowest(rate, seg=seg, free=free):
            # the lowest profile over seg falling at most max(rate, free) into each sample
            c = np.concatenate([[0.0], np.cumsum(np.maximum(rate, free))])
            return np.maximum(np.maximum.accumulate(seg + c) - c, seg)

        hi = float(np.max((seg[:-1] - seg[-1]) / (m - 1 - k[:-1])))  # enough with no leader
        lo = 0.0
        if free.any():
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if lowest(mid)[-1] <= seg[-1] + 1e-9 else (mid, hi)
        even = lowest(hi)
        even[-1] = seg[-1]  # reached by the rate's choice; kept exact against rounding
        if flip:
            out[: top + 1] = even[::-1]
        else:
            out[top:] = even
    return out


def smoothed_up(
    xyz: np.ndarray, weight: np.ndarray, terrain, cfg, *, base=None, lowest: bool = False
) -> np.ndarray:
    """Heights of the samples ``xyz`` (K, 3) smoothed upward where ``weight`` (K,) is 1 (a
    transit): a running maximum then a moving average over ``±w`` samples (``w = cruise² /
    max_accel``, as a fixed-wing's profile, :func:`fm2plan.flight.formation.fixed_wing.limit_slope`),
    so that the vertical speed changes gently enough for the acceleration limit at the cruise
    speed; never lower than before. Under a ceiling the heights are kept (smoothed upward they
    would meet it, and the ceiling's clip makes new bends).

    ``base`` (K,), optional: a profile gentle already (a follower's shape level, the leader's
    smoothed heights and its offset): only the heights' excess over it is smoothed, so that a
    follower flies the leader's climbs and descents where its own ground allows, instead of
    the running maximum's ``w`` ahead of every rise (on the sorties demo's transits 40–100 m
    higher than the leader on the mountain's flanks).

    ``lowest``: instead of the running maximum, the lowest profile over the heights whose
    vertical acceleration at the cruise speed stays within :data:`VERTICAL_ACCEL_SHARE` of
    ``max_accel_mps2`` (:func:`lowest_gentle`): the running maximum lifts every climb and
    descent by its slope times ``w`` (the sorties demo's leader by 36–63 m, median, over its
    transits)."""
    from scipy.ndimage import maximum_filter1d, uniform_filter1d

    z = xyz[:, 2]
    if not np.any(weight > 0) or math.isfinite(cfg.ceiling):
        return z.copy()
    env = cfg.env
    win = max(1, int(round(env.cruise_speed_mps**2 / env.max_accel_mps2 / cfg.h)))
    size = 2 * win + 1
    weight = np.asarray(weight, float)
    if lowest and base is None:
        return z + weight * (lowest_gentle(z, weight > 0, cfg.h, vertical_bend(env)) - z)
    e = z if base is None else z - np.asarray(base, float)
    up = uniform_filter1d(maximum_filter1d(e, size=size, mode="nearest"), size=size, mode="nearest")
    out = z + weight * (up - e)
    return out


#: The share of ``max_accel_mps2`` a transit's profile may take vertically at the cruise speed
#: (:func:`smoothed_up` with ``lowest``); on the sorties demo 0.3 to 0.8 give the same times
#: within 3 s and the same heights within 1 m.
VERTICAL_ACCEL_SHARE = 0.5
#: The knots' spacing of :func:`lowest_gentle`'s profile, metres.
KNOT_M = 10.0


def vertical_bend(env) -> float:
    """The slope change per metre a profile flown at the cruise speed may take: a vertical
    acceleration of :data:`VERTICAL_ACCEL_SHARE` of ``max_accel_mps2`` (``bend`` of
    :func:`lowest_gentle` and :func:`tracking_gentle`)."""
    return VERTICAL_ACCEL_SHARE * env.max_accel_mps2 / env.cruise_speed_mps**2


def lowest_gentle(z: np.ndarray, on: np.ndarray, h: float, bend: float, knot_m: float = KNOT_M) -> np.ndarray:
    """The lowest profile at or over the heights ``z`` (K,), samples ``h`` metres apart, on each
    run of ``on`` (K,) bool, whose slope changes by at most ``bend`` per metre (a vertical
    acceleration of ``bend * v²`` at speed ``v``); ``z`` elsewhere. Each run's profile is
    :func:`gentle_knots`' broken line; the samples take it or ``z``, whichever is higher. A run
    whose program fails keeps ``z`` (the timing then slows where it must)."""
    out = np.array(z, dtype=float)
    for a, b in true_runs(on):
        got = gentle_knots(out[a:b], h, bend, knot_m)
        if got is not None:
            u, y = got
            out[a:b] = np.maximum(out[a:b], np.interp(np.arange(b - a), u, y))
    return out


def gentle_knots(seg: np.ndarray, h: float, bend: float, knot_m: float = KNOT_M):
    """The knots of the lowest broken line over the heights ``seg`` (n,), samples ``h`` metres
    apart, whose slope changes by at most ``bend`` per metre: ``(u, y)``, the knots' places in
    samples (evenly spaced, at most ``knot_m`` apart) and heights; None for fewer than three
    knots or when the program fails.

    A linear program (scipy's HiGHS) minimises the sum of the knots' heights with the line over
    every sample (each sample's interpolation between its two knots at least its height) and
    every knot's second difference within ``bend * H²`` (``H`` the knots' spacing)."""
    from scipy.optimize import linprog
    from scipy.sparse import coo_matrix, diags, vstack

    n = len(seg)
    m = int(math.ceil((n - 1) * h / knot_m)) + 1 if n > 1 else 1
    if m < 3:
        return None
    u = np.linspace(0.0, n - 1.0, m)
    t = np.arange(n, dtype=float)
    k = np.minimum(np.searchsorted(u, t, side="right") - 1, m - 2)  # each sample's first knot
    lam = (t - u[k]) / (u[k + 1] - u[k])
    rows = np.concatenate([np.arange(n), np.arange(n)])
    over = coo_matrix((np.concatenate([lam - 1.0, -lam]), (rows, np.concatenate([k, k + 1]))), shape=(n, m))
    spacing = (n - 1) * h / (m - 1)
    d2 = diags([np.ones(m - 2), -2.0 * np.ones(m - 2), np.ones(m - 2)], [0, 1, 2], shape=(m - 2, m))
    res = linprog(
        np.ones(m),
        A_ub=vstack([over, d2, -d2]).tocsr(),
        b_ub=np.concatenate([-np.asarray(seg, float), np.full(2 * (m - 2), bend * spacing * spacing)]),
        bounds=[(None, None)] * m,
        method="highs",
    )
    if res.status != 0:
        return None
    return u, np.asarray(res.x, float)


#: Samples per linear program of :func:`tracking_gentle` (each program is pinned to the last one's
#: two final heights): HiGHS takes about 0.05 s for 2,000 samples, and its time grows faster than
#: the samples do.
TRACK_CHUNK = 2000


def tracking_gentle(
    target: np.ndarray, floor: np.ndarray, top: np.ndarray, h: float, bend: float, chunk: int = TRACK_CHUNK
) -> np.ndarray | None:
    """Heights (K,) at samples ``h`` metres apart that stay within ``[floor, top]`` (K,), whose
    slope changes by at most ``bend`` per metre (a vertical acceleration of ``bend * v²`` at speed
    ``v``), and that are as close to ``target`` (K,) as those allow: the least sum of absolute
    differences, so that over a run where the bounds do not bind the heights are the target and
    their median is the target's. None when a program fails (the bounds cross, or a ceiling
    leaves no gentle way: the caller keeps its heights).

    A linear program per ``chunk`` samples (scipy's HiGHS) in the heights' excess ``p`` and
    shortfall ``q`` (both >= 0) over the target clipped into the bounds, ``t``: ``z = t + p - q``,
    the least sum of ``p + q``, the second differences of ``z`` within ``bend * h²``, and
    ``p <= top - t``, ``q <= t - floor`` (at an optimum one of the two is 0, so these are the
    bounds on ``z``; clipping the target moves every feasible ``z``'s sum by the same amount).
    Each chunk after the first starts at the previous one's last two heights (its value and
    slope)."""
    from scipy.optimize import linprog
    from scipy.sparse import diags, hstack, vstack

    target = np.asarray(target, float)
    floor = np.asarray(floor, float)
    top = np.asarray(top, float)
    n = len(target)
    if n < 3 or bool((floor > top).any()):
        return None
    out = np.empty(n)
    a = 0
    while a < n:
        b = min(n, a + chunk)
        if n - b < 3:  # no stub of a chunk at the end
            b = n
        lo, hi = floor[a:b].copy(), top[a:b].copy()
        if a:  # pinned to the previous chunk: its value and slope carry on
            lo[:2] = hi[:2] = out[a : a + 2]
        t = np.minimum(np.maximum(target[a:b], lo), hi)
        k = b - a
        d2 = diags([np.ones(k - 2), -2.0 * np.ones(k - 2), np.ones(k - 2)], [0, 1, 2], shape=(k - 2, k))
        pq = hstack([d2, -d2])
        base = d2 @ t
        res = linprog(
            np.ones(2 * k),
            A_ub=vstack([pq, -pq]).tocsr(),
            b_ub=np.concatenate([bend * h * h - base, bend * h * h + base]),
            bounds=np.column_stack([np.zeros(2 * k), np.concatenate([hi - t, t - lo])]),
            method="highs",
        )
        if res.status != 0:
            return None
        out[a:b] = np.clip(t + res.x[:k] - res.x[k:], lo, hi)
        a = b if b == n else b - 2
    return out


def slot_z(x, y, rigid, agl, terrain, cfg, *, hold=0.0) -> np.ndarray:
    """Altitude of a follower's slots along its samples (x, y in sample order): ``agl`` over its
    own ground, within ``height_agl_m`` of the rigid altitude, at least ``z_floor`` over the
    surface, and on the segments to the neighbouring samples at least ``min_agl_m`` over and at
    most the ceiling above the surface (:func:`sample_bounds`; the floor wins a conflict).

    ``hold`` (0..1 per sample) blends toward the rigid altitude: where the leader flies a
    transit level (at twice ``height_agl_m`` over its ground or more, ``hold`` 1) the followers
    hold the shape's level instead of their own ground's ups and downs, which would set the
    whole formation's pace by their vertical rates; the floors and the ceiling still apply."""
    ground = terrain.height_at(x, y)
    stray = math.inf if cfg.tiling else cfg.height_agl
    z = rigid + (1.0 - hold) * np.clip(ground + agl - rigid, -stray, stray)
    lo, hi = sample_bounds(np.column_stack([x, y]), terrain, cfg)
    z = np.minimum(z, np.minimum(ground + cfg.ceiling, lo + cfg.ceiling) - 1e-3)
    return np.maximum(z, np.maximum(ground + cfg.z_floor, hi + cfg.min_agl + 1e-3))


def clip_to_grid(p: np.ndarray, terrain) -> np.ndarray:
    """Points (n, 3) with x and y clipped to the grid's cell centres (a copy)."""
    g = terrain.grid
    q = p.copy()
    q[:, 0] = np.clip(q[:, 0], g.x0, g.x0 + (g.nx - 1) * g.cell)
    q[:, 1] = np.clip(q[:, 1], g.y0, g.y0 + (g.ny - 1) * g.cell)
    return q
