"""The shape a formation flies, from its rows: each follower's shape scale over time, the reasons
it was reduced, and the warning when it flies below :data:`SHAPE_LOW` of its shape for long
(``report.json``'s ``shape`` section and each follower's ``shape_scale``, :mod:`fm2plan.io.report`).

Rows of the closed transits of a ``pos`` multirotor (reason ``transit``) are left out of the
stats and counted as ``share_transit``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from fm2plan.core.model import LOW_PHASES, RETURN, SHAPE_REASON_KEYS, SHAPE_REASONS, TRANSIT_OUT, Formation

__all__ = [
    "SHAPE_LOW",
    "SHAPE_REDUCED",
    "SHAPE_TOL",
    "SHAPE_WARN_SHARE",
    "shape_summary",
    "shape_warning",
    "weighted_median",
]


#: A follower flies "below its shape" where its shape scale is under this.
SHAPE_LOW = 0.8
#: The formation is warned about when it flies below its shape more than this share of the time.
SHAPE_WARN_SHARE = 0.10
#: A follower's shape counts as reduced (and its reason as kept) below this scale.
SHAPE_REDUCED = 0.99
#: "Below" a scale is below it by more than this: the planner's scales are multiples of 0.05,
#: so a shape flown at exactly 0.8 for a while is not below 0.8 for the rounding of a distance.
SHAPE_TOL = 1e-4


def weighted_median(v, w) -> float | None:
    """The smallest value of ``v`` at which the cumulative weight ``w`` (in the order of ``v``)
    reaches half the total; None when the total weight is not positive."""
    v = np.asarray(v, dtype=np.float64)
    w = np.asarray(w, dtype=np.float64)
    total = float(w.sum())
    if not v.size or not total > 0.0:
        return None
    o = np.argsort(v, kind="stable")
    c = np.cumsum(w[o])
    return float(v[o][int(np.searchsorted(c, 0.5 * total))])


def _row_times(t: np.ndarray) -> np.ndarray:
    """Each row's time: to the next row (the last row's is 0), seconds."""
    dt = np.zeros(len(t))
    dt[:-1] = np.diff(t)
    return dt


def shape_summary(formation: Formation) -> dict:
    """The shape flown: each follower's shape scale over time, from the rows.

    The scale of a follower at a row is its horizontal distance to the leader (the leader's
    position at the row's time) over its nominal offset's horizontal length
    (``formation.offsets_m``): 1 the whole shape, less where the shape is shrunk (the rows'
    heights follow each UAV's own ground, so only the horizontal shape is the shape's). It is
    measured on the formation's rows in the air (neither take-off, landing nor on the ground)
    and, where it closes its shape on the transits on purpose (reason ``transit``), outside its
    transit and return rows (their time share is ``share_transit``); each row counts for the
    time to the next row. A row's reason is the formation stage's
    (``formation.shape_reason``) where its planned scale is reduced, ``off_slot`` where the
    planned scale is whole but the row's is below ``SHAPE_REDUCED`` (the follower away from its
    slot).

    Returns
    -------
    dict
        ``followers``: per follower ``nominal_m`` (the offset's horizontal length), ``min``,
        ``median`` (time-weighted), ``share_below`` (the share of its time below ``SHAPE_LOW``,
        by more than ``SHAPE_TOL``),
        ``share_reduced`` and ``reduced_reasons`` (the same below ``SHAPE_REDUCED``, by reason),
        ``share_transit`` (where closed for the transits: the share of its time in the air so),
        ``reasons`` (reason -> share of its time below ``SHAPE_LOW`` for it) and ``reason``
        (the one with the most time below, None when never below); ``low`` (``SHAPE_LOW``),
        ``share_below`` (the share of the formation's time with some follower below: on the
        leader's rows when the followers share its times, else the largest follower share),
        ``reason`` (the reason with the most such time) and ``key`` (the mission key that
        changes it, :data:`fm2plan.core.model.SHAPE_REASON_KEYS`). Empty without a follower.
    """
    tracks = list(formation.tracks) if formation is not None else []
    if len(tracks) < 2 or not formation.offsets_m:
        return {}
    lead = tracks[0]
    lt = np.asarray(lead.t, dtype=np.float64)
    followers: dict[str, dict] = {}
    low_rows = []  # per follower: (rows used, below SHAPE_LOW, reason codes)
    link_rows = _link_rows(tracks, formation)
    for tr in tracks[1:]:
        off = formation.offsets_m.get(tr.uav)
        if off is None:
            continue
        nominal = float(math.hypot(off[0], off[1]))
        if nominal <= 0.0:
            continue
        t = np.asarray(tr.t, dtype=np.float64)
        xy = np.asarray(tr.xyz)[:, :2]
        same = lt.shape == t.shape and bool(np.array_equal(lt, t))
        lxy = (
            np.asarray(lead.xyz)[:, :2]
            if same
            else np.column_stack([np.interp(t, lt, np.asarray(lead.xyz)[:, a]) for a in range(2)])
        )
        scale = np.hypot(*(xy - lxy).T) / nominal
        planned = formation.shape_scale.get(tr.uav)
        use = np.ones(len(t), bool) if planned is None else np.isfinite(planned)
        if tr.phase is not None:
            use &= ~np.isin(tr.phase, LOW_PHASES)
        code = formation.shape_reason.get(tr.uav)
        code = np.zeros(len(t), np.int64) if code is None else np.asarray(code, np.int64).copy()
        code[(code == 0) & (scale < SHAPE_REDUCED - SHAPE_TOL)] = SHAPE_REASONS.index("off_slot")
        # a shape closed on purpose for the transits (reason ``transit``): measured on the rest
        if tr.phase is None:  # without sorties: the links between zones (:func:`_link_rows`)
            legs = link_rows if same and link_rows is not None else np.zeros(len(t), bool)
        else:  # the transit and return rows
            legs = np.isin(tr.phase, (TRANSIT_OUT, RETURN))
        shut = bool((code == SHAPE_REASONS.index("transit")).any()) and bool(legs.any())
        closed = use & legs if shut else np.zeros(len(t), bool)
        closed_s = float((_row_times(t) * closed).sum())
        use &= ~closed
        w = _row_times(t) * use
        total = float(w.sum())
        if not use.any() or not total > 0.0:
            continue
        below = use & (scale < SHAPE_LOW - SHAPE_TOL)
        reduced = use & (scale < SHAPE_REDUCED - SHAPE_TOL)

        def shares(rows):
            return {
                SHAPE_REASONS[c]: float(w[rows & (code == c)].sum() / total)
                for c in range(len(SHAPE_REASONS))
                if (rows & (code == c)).any()
            }

        reasons = shares(below)
        followers[tr.uav] = {
            "nominal_m": nominal,
            "min": float(scale[use].min()),
            "median": weighted_median(scale[use], w[use]),
            "share_below": float(w[below].sum() / total),
            "share_reduced": float(w[reduced].sum() / total),
            "reduced_reasons": shares(reduced),
            "reasons": reasons,
            "reason": max(reasons, key=reasons.get) if reasons else None,
        } | ({"share_transit": closed_s / (closed_s + total)} if shut else {})
        low_rows.append((same, use, below, code))
    if not followers:
        return {}
    if all(r[0] for r in low_rows):
        use = np.logical_or.reduce([r[1] for r in low_rows])
        below = np.logical_or.reduce([r[2] for r in low_rows])
        w = _row_times(lt) * use
        share = float(w[below].sum() / w.sum()) if w.sum() > 0 else 0.0
        first = np.full(len(lt), -1)  # each row's reason: the first follower below's
        for _, _, b, code in low_rows:
            take = b & (first < 0)
            first[take] = code[take]
        times = {int(c): float(w[first == c].sum()) for c in np.unique(first[first >= 0])}
        reason = SHAPE_REASONS[max(times, key=times.get)] if times else None
    else:
        share = max(f["share_below"] for f in followers.values())
        worst = max(followers.values(), key=lambda f: f["share_below"])
        reason = worst["reason"]
    return {
        "low": SHAPE_LOW,
        "share_below": share,
        "reason": reason,
        "key": SHAPE_REASON_KEYS.get(reason) if reason else None,
        "followers": followers,
    } | ({"links": _runs_s(lt, link_rows)} if link_rows is not None and link_rows.any() else {})


def _link_rows(tracks, formation) -> np.ndarray | None:
    """Without sorties (no phases), the leader's rows on the links flown closed as transits
    (:mod:`fm2plan.plan.links`): where some follower's reason is ``transit`` (its followers
    share its time base); None with sorties."""
    lead = tracks[0]
    if lead.phase is not None:
        return None
    n = len(lead.t)
    shut = np.zeros(n, bool)
    for tr in tracks[1:]:
        code = formation.shape_reason.get(tr.uav)
        if code is not None and len(code) == n:
            shut |= np.asarray(code) == SHAPE_REASONS.index("transit")
    return shut


def _runs_s(t: np.ndarray, rows: np.ndarray) -> list[list[float]]:
    """The runs of ``rows`` as ``[first row's time, last row's time]``, seconds (to the ms, as the CSVs)."""
    from fm2plan.core.geometry import true_runs

    return [[round(float(t[a]), 3), round(float(t[b - 1]), 3)] for a, b in true_runs(rows)]


_REASON_TEXT = {
    "terrain": "the ground or obstacles near the slots",
    "no_fly": "a no-fly zone near the slots",
    "saturation": "the gray level's ramp only, the slots being clear of the surface in metres",
    "grid_edge": "the edge of the planning grid",
    "turns": "the fixed-wing turns",
    "off_slot": "followers held off their slots by the separation and height repairs",
}
# which way to change the key of each reason
_REASON_CHANGE = {
    "terrain": "a smaller {key}",
    "no_fly": "{key}",
    "saturation": "a smaller {key}",
    "grid_edge": "a larger {key}",
    "turns": "a smaller {key}",
    "off_slot": "{key}",
}


def shape_warning(shape: Mapping) -> str | None:
    """The warning when the formation flies below ``SHAPE_LOW`` of its shape more than
    ``SHAPE_WARN_SHARE`` of the time (:func:`shape_summary`), naming the cause and the key to
    change; None otherwise."""
    if not shape or not shape.get("share_below", 0.0) > SHAPE_WARN_SHARE:
        return None
    reason = shape.get("reason")
    worst = min(shape["followers"].items(), key=lambda kv: kv[1]["median"])
    change = _REASON_CHANGE.get(reason, "{key}").format(key=shape.get("key"))
    return (
        f"the formation flies below {SHAPE_LOW:g} of its shape {100.0 * shape['share_below']:.1f}% "
        f"of the time ({worst[0]}: median scale {worst[1]['median']:.3f}, min {worst[1]['min']:.3f}); "
        f"cause: {reason} ({_REASON_TEXT.get(reason, reason)}); to fly it whole, {change}"
    )
