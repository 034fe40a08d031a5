"""The leader of a formation: its samples at equal arc length and its speed cap.

:func:`fm2plan.flight.formation.formation` Notes 1 and 7: the leader's path is cut into samples
of equal arc length (a whole number of cycles), kept between ``min_agl_m`` and the ceiling over
the surface (a fixed-wing's flown as its track, :mod:`fm2plan.flight.formation.fixed_wing`), and
capped in speed by its clearance (``LEADER_W_FLOOR``).
"""

from __future__ import annotations

import logging
import math

import numpy as np

from fm2plan.core.geometry import arc_length, points_at, true_runs
from fm2plan.core.terrain import Terrain
from fm2plan.errors import InfeasibleError
from fm2plan.flight.formation.columns import clearance
from fm2plan.flight.formation.config import LEADER_W_FLOOR
from fm2plan.flight.formation.fixed_wing import fixed_wing_track, limit_slope
from fm2plan.flight.formation.geometry import tracking_gentle, vertical_bend
from fm2plan.flight.formation.safety import sample_bounds

log = logging.getLogger(__package__)  # the stage's logger, one name for all its modules

__all__ = ["TRACK_SLOWER", "TRACK_TOL", "leader_band", "leader_cap", "leader_samples", "tracked_survey"]


def leader_samples(pts: np.ndarray, terrain: Terrain, cfg) -> np.ndarray:
    """The leader path at equal arc length, a whole number of cycles, shape (n_cycles·n_sub + 1, 3).

    A fixed-wing's path is flown by curvature-limited pursuit
    (:func:`~fm2plan.flight.formation.fixed_wing.fixed_wing_track`), cut at equal horizontal
    steps, and given the lowest vertical profile over the track's heights that its climb and
    descent slopes allow under the ceiling
    (:func:`~fm2plan.flight.formation.fixed_wing.limit_slope`); every sample is at least
    ``min_agl_m`` over the surface.
    """
    if cfg.env.fixed_wing:  # equal horizontal steps: its speed band is horizontal
        pts = fixed_wing_track(pts, terrain, cfg)
        s = arc_length(pts[:, :2])
    else:
        s = arc_length(pts)
    n_cycles = max(1, math.ceil(s[-1] / (cfg.n_sub * cfg.h) - 1e-9))
    lead = points_at(pts, np.linspace(0.0, s[-1], n_cycles * cfg.n_sub + 1), s)
    ground, lo, hi, floor, top = leader_band(lead, terrain, cfg)
    low = lead[:, 2] < floor
    if low.any():
        log.info(
            "formation: leader lifted to min_agl_m at %d of %d samples (max %.2f m)",
            int(low.sum()),
            low.size,
            float((floor - lead[:, 2]).max()),
        )
        lead[low, 2] = floor[low] + 1e-3
    clash = floor + 1e-3 > top
    if clash.any():
        k = int(np.argmax(clash))
        raise InfeasibleError(
            f"the surface changes by {hi[k] - lo[k]:.0f} m within one step of "
            f"the leader near ({lead[k, 0]:.0f}, {lead[k, 1]:.0f}): no height "
            f"keeps min_agl_m ({cfg.min_agl:g}) and the ceiling "
            f"({cfg.ceiling:g} m) there",
            "airspace.ceiling_agl_m",
            at=(lead[k, 0], lead[k, 1]),
        )
    if cfg.env.fixed_wing:  # its vertical profile: the lowest over its floors that it can fly
        # the track's heights, at least the height asked over the ground below (the tube's
        # geodesic cuts across hollows), under the ceiling
        lead[:, 2] = np.minimum(np.maximum(lead[:, 2], ground + cfg.height_agl), top)
        target = lead
        lead, ok = limit_slope(target, cfg, None if math.isinf(cfg.ceiling) else top)
        if not ok:  # under the track's heights where the slopes leave no other way (min_agl_m kept)
            lead, ok = limit_slope(target, cfg, top, hard_floor=floor + 1e-3)
        if not ok:  # the lowest profile it can fly at all: where and by how much it is too high
            low = np.column_stack([lead[:, :2], floor + 1e-3])
            over = limit_slope(low, cfg)[0][:, 2] - top
            k = int(np.argmax(over))
            raise InfeasibleError(
                f"a fixed-wing cannot follow the terrain at ({lead[k, 0]:.0f}, "
                f"{lead[k, 1]:.0f}) within its climb and descent slopes under the "
                f"ceiling ({cfg.ceiling:g} m over the surface): its lowest profile there is "
                f"{over[k] + cfg.ceiling:.0f} m over the surface; a ceiling of about "
                f"{cfg.ceiling + float(over.max()):.0f} m would do",
                "airspace.ceiling_agl_m",
                at=(lead[k, 0], lead[k, 1]),
            )
    high = lead[:, 2] > top
    if high.any():
        log.info("formation: leader held under the ceiling at %d of %d samples", int(high.sum()), high.size)
        lead[high, 2] = top[high]
    return lead


def leader_band(lead: np.ndarray, terrain: Terrain, cfg):
    """The leader's band at its samples (K, 3): ``ground`` below each, the lowest and highest
    surface on the segments to its neighbours (``lo``, ``hi``: :func:`sample_bounds`), the
    ``floor`` ``min_agl_m`` over the highest and the ``top`` (1 mm under) the ceiling over the
    lowest; each (K,). A sample within it keeps both on the segments when its neighbours do."""
    ground = terrain.height_at(lead[:, 0], lead[:, 1])
    lo, hi = sample_bounds(lead, terrain, cfg)
    floor = np.maximum(ground, hi) + cfg.min_agl
    top = np.minimum(ground, lo) + cfg.ceiling - 1e-3
    return ground, lo, hi, floor, top


def leader_cap(lead: np.ndarray, terrain: Terrain, cfg) -> np.ndarray:
    """Leader speed cap per segment, m/s: cruise × max(LEADER_W_FLOOR, clearance / c_ref)."""
    ref = min(cfg.sat, cfg.height_agl - cfg.min_agl)
    w = np.maximum(LEADER_W_FLOOR, clearance(terrain, lead, cfg, ref) / ref)
    if cfg.env.fixed_wing:
        w = np.ones_like(w)  # a fixed-wing flies its band; the clearance is the path's
    return cfg.env.cruise_speed_mps * np.minimum(w[:-1], w[1:])


#: A survey run whose heights' median over its ground is more than this share off
#: ``height_agl_m`` is planned again bent as at a lower speed (:data:`TRACK_SLOWER`).
TRACK_TOL = 0.08
#: The speeds, shares of the cruise speed, at which :func:`_tracked` bends a run's profile in
#: turn (a bend four times the cruise speed's at most: the timing slows where it is taken).
TRACK_SLOWER = (0.7, 0.5)


def tracked_survey(lead: np.ndarray, on: np.ndarray | None, terrain: Terrain, cfg) -> np.ndarray:
    """A multirotor leader's heights (K,) that track ``height_agl_m`` over the ground below it
    on each run of ``on`` (K,) bool (its survey samples; None: all), its other samples kept.

    The tube's geodesic is centred on the free part of the tube, whose floor is the highest
    ground of each cell plus ``min_agl_m``, one lattice level up: over rough ground it rides
    the bumps (on random ridged DEMs 10–25 % over the height asked, median). Here each run's
    heights are the closest to ``ground + height_agl_m`` (:func:`tracking_gentle`, least
    absolute difference) within the floors and ceiling of :func:`leader_samples`
    (:func:`leader_band`: the highest and lowest surface on the segments to the neighbouring
    samples), whose vertical acceleration at the cruise speed stays within
    :data:`~fm2plan.flight.formation.geometry.VERTICAL_ACCEL_SHARE` of ``max_accel_mps2``
    (:func:`~fm2plan.flight.formation.geometry.vertical_bend`). A run whose heights' median
    is still more than :data:`TRACK_TOL` off the height asked (the cliffs and 120 % slopes of
    random ridged DEMs: 1.2-1.4 times it) is bent again as at lower speeds
    (:data:`TRACK_SLOWER`, :func:`_tracked`), where the timing then slows. A run that borders
    other samples starts and ends at their heights.
    A run whose program fails keeps its heights."""
    z = lead[:, 2].copy()
    n = len(z)
    ground, _, _, floor, top = leader_band(lead, terrain, cfg)
    floor = floor + 1e-3
    target = np.minimum(np.maximum(ground + cfg.height_agl, floor), top)
    bend = vertical_bend(cfg.env)
    failed = 0
    for a, b in true_runs(np.ones(n, bool) if on is None else on):
        fl, tp = floor[a:b].copy(), top[a:b].copy()
        if a > 0:
            fl[0] = tp[0] = z[a]
        if b < n:
            fl[-1] = tp[-1] = z[b - 1]
        got = _tracked(target[a:b], np.minimum(fl, tp), tp, ground[a:b], cfg, bend)
        if got is None:
            failed += 1
            continue
        z[a:b] = got
    if failed:
        log.info("formation: %d survey runs keep the tube's heights (no gentle profile tracks it)", failed)
    return z


def _tracked(target, floor, top, ground, cfg, bend) -> np.ndarray | None:
    """:func:`tracking_gentle` of one survey run at the cruise speed's ``bend``, and again at
    each of :data:`TRACK_SLOWER`'s speeds while the heights' median over ``ground`` is more than
    :data:`TRACK_TOL` off the height asked; None when the first program fails (a later one
    that fails keeps the heights before it)."""
    got = tracking_gentle(target, floor, top, cfg.h, bend)
    for share in TRACK_SLOWER:
        if got is None or abs(float(np.median(got - ground)) / cfg.height_agl - 1.0) <= TRACK_TOL:
            break
        again = tracking_gentle(target, floor, top, cfg.h, bend / share**2)
        if again is None:
            break
        got = again
    return got
