"""Formation: followers planned cycle by cycle with FM², a deformable shape, then one flyable timing.

Paper §3.2 (Figs 14–16, 19–23). The leader flies the smoothed path of the ``smooth`` stage. The
stage works in two steps, so that what it proves about the geometry survives the timing:

1. **Geometry on a common parameter.** The leader's path is cut into samples of equal arc length
   (half a voxel); ``n_sub`` samples make a cycle (``cycle_s`` of flight at the cruise speed). Every
   follower gets one position per sample. Its *slot* is the leader's position plus its offset in
   the leader's frame, shrunk toward the leader where the gray level ``W`` of the terrain is low
   (paper Fig. 14c–d), at its own height over its own ground. Where the slot is admissible the
   follower flies it; where it is not (two slots too close, the follower pushed off it), the
   follower's partial path for the cycle is the paper's: FM² (``W`` then ``D``) in a local 3D
   window in which the terrain and the *other* UAVs are obstacles, toward the slot at the end of
   the cycle; in open air that path is the straight segment, and the slot itself is the limit of
   such segments as the cycle shrinks, which is why flying the slot is the FM² answer there. Every
   sample is then checked (height over the surface, ceiling, and the separation between every two
   UAVs over each whole segment between samples, exactly) and repaired move by move if needed.
2. **Timing.** :func:`fm2plan.numerics.timing.time_optimal` gives every sample one time for all UAVs, as
   fast as the vehicle envelope allows every UAV at once (speed, climb, descent, acceleration; a
   fixed-wing's minimum speed and turn radius). The relative positions at every instant, hence the
   separation, are those of step 1. The leader flies at its cruise speed scaled by its clearance
   (``LEADER_W_FLOOR``) and slows wherever a follower (the outside UAV of a turn) needs it.

A fixed-wing cannot hover or fly back to a slot, so its followers fly the leader's own track
offset by their slot: ``back`` metres behind along the track, ``right`` across it (reduced in
turns so that no follower's speed leaves the band between the minimum and the maximum speed) and
``up`` above; a geometry that breaks the separation or the band is refused with an
InfeasibleError, never written.

Modules
-------
:mod:`~fm2plan.flight.formation.config`
    the validated configuration (:class:`~fm2plan.flight.formation.config.FormationConfig`, built
    once by :func:`~fm2plan.flight.formation.config.configure`) and the tuning constants
    (``REACH``, ``LEADER_W_FLOOR``, ``SEP_MARGIN``, ``W_GOAL``: documented there);
:mod:`~fm2plan.flight.formation.columns`
    the terrain as ground columns, the gray level's clearance, the check kernels' arguments;
:mod:`~fm2plan.flight.formation.safety`
    the hard invariant checks and the move-by-move repair;
:mod:`~fm2plan.flight.formation.geometry`
    headings, shape scales, slots;
:mod:`~fm2plan.flight.formation.leader`
    the leader's samples and speed cap;
:mod:`~fm2plan.flight.formation.multirotor`, :mod:`~fm2plan.flight.formation.fixed_wing`
    the followers of each vehicle kind (and the fixed-wing leader's track).

The package imports numpy at import time only; :mod:`fm2plan.numerics.fm2` (numba kernels) loads on
the first FM² window.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from fm2plan.core.clearance import Clearance
from fm2plan.core.envelope import Envelope
from fm2plan.core.measures import min_pairwise_distance
from fm2plan.core.model import Formation, Path3D, Track
from fm2plan.core.terrain import Terrain
from fm2plan.errors import InfeasibleError
from fm2plan.flight.formation import columns
from fm2plan.flight.formation.config import (
    LEADER_W_FLOOR,
    REACH,
    SEP_MARGIN,
    W_GOAL,
    FormationConfig,
    configure,
    default_window_m,
    leader_points,
)
from fm2plan.flight.formation.fixed_wing import fixed_wing_followers
from fm2plan.flight.formation.geometry import smoothed_up, transit_halves
from fm2plan.flight.formation.leader import leader_cap, leader_samples, tracked_survey
from fm2plan.flight.formation.multirotor import multirotor_followers

log = logging.getLogger(__name__)

__all__ = [
    "LEADER_W_FLOOR",
    "REACH",
    "SEP_MARGIN",
    "W_GOAL",
    "FormationConfig",
    "configure",
    "default_window_m",
    "formation",
    "formation_result",
    "sample_mask",
    "transit_hold",
]


def formation(
    leader: Path3D,
    terrain: Terrain,
    *,
    offsets,
    envelope: Envelope,
    min_separation_m: float,
    height_agl_m: float,
    cycle_s: float,
    window_m: float | None,
    cell_z_m: float,
    saturation_m: float,
    clearance: Clearance,
    progress: Callable[[float], None] | None = None,
    ends: Callable | None = None,
    full_speed: np.ndarray | None = None,
    keep_depth: bool = False,
    tiling: bool = False,
    compact_transit: bool = False,
    track_height: bool = False,
) -> Formation:
    """Time-synchronised, flyable tracks of a leader and its followers in a deformable formation.

    Parameters
    ----------
    leader : Path3D
        The smoothed leader path, ``xyz`` shape (n, 3) float64, metres (z: altitude in the DEM's
        datum), n >= 2.
    terrain : Terrain
        The surface (max of the DEM and the sea); the local windows use its grid cells in x and y.
    offsets : sequence of (back, right, up), metres
        One offset per follower in the leader's frame: ``back`` opposite the heading, ``right``
        the heading rotated −90° in the horizontal plane, ``up`` = +z. Empty: leader only.
    envelope : Envelope
        The vehicle limits (speeds, vertical rates, acceleration, fixed-wing minimum speed and
        bank); every UAV's samples respect them.
    min_separation_m : float, metres
        Minimum distance between any two UAVs at every instant (hard), also the radius of the
        obstacle ball each UAV is in the others' maps.
    height_agl_m : float, metres
        Nominal flight height above the surface (the vertical reference is the leader's altitude,
        which the smooth stage put at about this height).
    cycle_s : float, seconds
        Replanning cycle at cruise speed: every cycle each follower gets a new slot.
    window_m : float or None, metres
        Half-width of the local FM² window in x and y; None: :func:`default_window_m`.
    cell_z_m : float, metres
        Vertical size of the local voxels (x and y: ``terrain.grid.cell``).
    saturation_m : float, metres
        Distance at which the gray level ``W`` saturates to 1 (as in the smooth stage).
    clearance : Clearance
        What every UAV keeps clear of (:class:`fm2plan.core.clearance.Clearance`; without a
        mission :meth:`~fm2plan.core.clearance.Clearance.over`). Read:

        ``min_agl_m``
            Minimum height above the surface of every UAV at every sample (hard).
        ``ceiling_agl_m``
            Highest height above the surface of every UAV (None: none).
        ``no_fly_flight``
            Cells no UAV enters at any altitude (no-fly zones; None: none): walls of the FM²
            windows and of the gray level (the shape shrinks near them), and no sample or
            segment may touch one.
        ``obstacle_top``
            Altitude to keep above in each cell because of the obstacles (with their clearance;
            -inf elsewhere; None: none): raised ground for the FM² windows, the gray level and
            every check.
    progress : callable, optional
        Called with the fraction of cycles done (0..1), about a hundred times.
    ends : callable, optional
        ``ends(pos) -> (pre, post, ground_pre, ground_post)``: samples every UAV flies before
        and after the formation's (``pos`` shape (U, K, 3); ``pre`` (U, a, 3) and ``post`` (U,
        b, 3), the take-off and the landing, :mod:`fm2plan.flight.sorties`) and which of their
        segments are on the ground (bool (U, a) and (U, b): no minimum speed). They are timed
        with the rest, from rest to rest, and are part of the tracks (``slot_error`` 0 there).
    full_speed : ndarray, shape (n,), bool, optional
        Per vertex of ``leader.xyz``: where the leader flies its cruise speed (with
        ``compact_transit``, the envelope's maximum: a closed shape's transits) whatever its
        clearance (a sortie's transit at its transit level, :mod:`fm2plan.plan.sorties`): the
        clearance cap (``LEADER_W_FLOOR``, Notes 7) is the paper's recommended speed near the
        terrain, while every sample keeps the hard checks of Notes 6 at any speed.
    keep_depth : bool, default False
        The slots keep their whole ``up`` offset as the shape shrinks (Notes 4 with ``up_i`` for
        ``s up_i``): a surface leader's submarines keep their depth below it
        (:mod:`fm2plan.flight.maritime`) while the shape narrows.
    tiling : bool, default False
        The followers' swaths tile the ground beside the leader's (``coverage.pattern: pos``,
        :func:`fm2plan.mission.sensing.abreast_offsets`): a shrunk slot leaves a gap between
        the lanes, so a follower keeps its whole slot wherever that slot is safe (Notes 3: its
        clearance at least ``z_floor - min_agl_m``, the ``saturation`` case), and its slot
        follows its own ground however far that is from the rigid shape's altitude (Notes 4),
        as every UAV's sensor footprint depends on its own height over its ground. The hard
        invariant of Notes 6 is the same.
    compact_transit : bool, default False
        A multirotor formation closes its shape on the ``full_speed`` samples (the sortie's
        transits, ``coverage.pattern: pos``): every follower's scale goes down to
        :func:`~fm2plan.flight.formation.config.transit_scale` (the smallest that keeps
        ``SEP_MARGIN`` separations) as the followers hold the shape's level there, and back
        to the survey's over the same fade (:func:`transit_hold`), its reason ``transit``
        (:data:`fm2plan.core.model.SHAPE_REASONS`). Close together the UAVs fly over nearly the
        same ground: no follower meets its floor or the ceiling over a side slope the leader's
        level clears, and none flies the outside of a turn.
    track_height : bool, default False
        The leader's survey heights track ``height_agl_m`` over its ground (``coverage.pattern:
        pos``): a multirotor's are the nearest to it that keep the floors and the ceiling on the
        segments and a vertical acceleration at the cruise speed within
        :data:`~fm2plan.flight.formation.geometry.VERTICAL_ACCEL_SHARE` of ``max_accel_mps2``
        (:func:`~fm2plan.flight.formation.leader.tracked_survey`; its speed cap stays the
        tube's, the clearance where FM² found the path); a fixed-wing's survey points are set
        to the height asked before its lowest flyable profile is taken over them
        (:func:`~fm2plan.flight.formation.leader.leader_samples`), where they were the tube's.
        The tube's geodesic is centred in the free part of its tube, whose floor over rough
        ground is the highest ground of a cell plus ``min_agl_m``: on random ridged DEMs it flew
        10–35 % over the height asked (median). Where the tracked heights leave a follower no
        move (the followers' InfeasibleError, ``where`` "formation"), the formation is planned
        again on the tube's heights. Without:
        the tube's heights (the paper's).

    Returns
    -------
    Formation
        ``tracks[0]`` is ``"leader"``, then ``"follower-1"``, ...; all tracks share ``t``, shape
        (n_t,), seconds (:func:`fm2plan.numerics.timing.time_optimal`). ``speed_mps`` and ``vz_mps`` are
        the planned 3D speed and vertical rate of the segment that starts at each sample (the
        last sample repeats the last segment's); ``rel_speed`` is the gray level ``W`` at the UAV
        (its distance to ``surface + min_agl_m`` and to the other UAVs' balls of radius
        ``min_separation_m``, over ``saturation_m``, clipped to [0, 1]), the paper's
        recommended relative speed (Figs 21–22). ``min_separation_m`` is the measured minimum
        pairwise distance at any instant (nan with no follower); ``slot_error`` holds each
        follower's distance to its slot at every sample.

    Raises
    ------
    InputError
        Malformed leader, offsets or parameters; two UAVs of the undeformed shape closer than
        ``min_separation_m``.
    InfeasibleError
        No move keeps every UAV ``min_separation_m`` apart and ``min_agl_m`` above the surface,
        or a fixed-wing cannot fly the geometry within its envelope.

    Notes
    -----
    1. Leader samples: the path resampled at equal arc length ``h <= 0.5 min(cell, cell_z_m)``,
       ``n_sub = ceil(cruise_speed_mps * cycle_s / h)`` per cycle (lifted to ``min_agl_m``
       where linear resampling would dip). A fixed-wing's profile is the lowest over its path's
       heights that its climb and descent slopes at its minimum speed and its vertical
       acceleration allow (under the ceiling); its followers' are the lowest over their own
       ground plus ``height_agl_m`` (plus their slot's ``up``).
    2. Heading: the horizontal direction from the leader's position one cycle before to one cycle
       after (a smoothed tangent, so zigzag turns rotate the shape gradually).
    3. Scale of follower i at the end of each cycle: ``s_i = clip(W(g(1)), s_min, 1)``, then
       decreased by 0.05 until ``W(g(s_i)) >= W_GOAL`` (or ``s_min``), where ``W`` is the terrain
       gray level at the slot divided by the leader's own; if the scales differ and bring two
       slots (or one and the leader) closer than ``SEP_MARGIN * min_separation_m``, the whole
       shape takes the smallest scale. The scales are smoothed over the cycles (a running
       minimum over the neighbouring cycles, so the shape shrinks before the obstacle, not at
       it) and interpolated monotonically (PCHIP) to every sample.
    4. Slot of follower i at sample k: ``L_k + s_i(k) R(heading_k) offset_i``; its z keeps the
       leader's height over its own ground (plus ``s up_i``), at most ``height_agl_m`` from the
       rigid shape's altitude, at least ``min_agl_m + f`` over the surface (``f = max(cell_z_m
       / 2, min(saturation_m, height_agl_m - min_agl_m) / 2)``) and under the ceiling.
    5. A follower on its slot at the start of a cycle flies the slot through the cycle. One off
       it (after a repair) returns to it along the slot displaced by its offset, the offset
       fading smoothly to zero over the cycle, when that stays clear of the terrain; otherwise
       its path is FM² in a local window: voxels ``cell × cell × cell_z_m`` of half-width
       ``window_m`` centred between the follower and its slot at the end of the cycle, padded by
       ``saturation_m``; obstacles the voxels at or below ``column + min_agl_m`` (column: the
       highest bilinear surface over the cell) and balls of radius ``min_separation_m`` around
       the other UAVs where they will be at the end of the cycle; ``W`` = the exact saturated
       distance to the obstacles (Euclidean distance transform; exact where a first Fast
       Marching wave approximates it, and cheaper on these windows), ``D`` =
       :func:`~fm2plan.numerics.fm2.arrival_map` from the slot, kept to the slab of voxels between the
       two altitudes (so the path does not bulge up to the faster air), the path
       :func:`~fm2plan.numerics.fm2.geodesic`, walked at ``REACH`` leader steps per sample at most. When
       the straight segment keeps ``saturation_m`` from every obstacle, ``W = 1`` along it and it
       *is* the FM² path: the marches are skipped.
    6. Hard invariant, checked over every segment between two samples: height over the surface
       ``>= min_agl_m`` and under the ceiling at the samples, and for every two UAVs the
       smallest distance between them while both move linearly over the segment ``>=
       min_separation_m`` (exact, not only at the samples). If a planned cycle breaks it, the
       samples are replayed one by one; each follower in turn takes the first admissible move
       (against the leader's and the earlier followers' actual moves and the later followers
       holding) of: the planned point (shortened to the reach), the same point climbed to
       ``min_agl_m``, or, of holding and 26 escape steps, the one nearest the planned point.
       Where a follower has none (pressed by the leader, flying back along its own track in a
       hairpin, against the follower behind it, which holds), the sample is replayed with another
       follower moving first to give way (of holding and the escape steps, the admissible one
       farthest from it; :func:`~fm2plan.flight.formation.safety.give_way`). No admissible move
       then raises InfeasibleError.
    7. Timing: :func:`fm2plan.numerics.timing.time_optimal` over every UAV's samples, with the leader's
       clearance cap (``LEADER_W_FLOOR``); a multirotor starts and ends at rest.

    References
    ----------
    .. [1] J. A. Sethian, "A fast marching level set method for monotonically advancing fronts",
       PNAS 93(4), 1591–1595, 1996.
    .. [2] Fast Marching Techniques for Teaming UAV's Applications in Complex Terrain (the
       paper), §3.2.
    .. [3] H. Pham, Q.-C. Pham, "A New Approach to Time-Optimal Path Parameterization Based on
       Reachability Analysis", IEEE Trans. Robotics 34(3), 2018.
    """
    pts = leader_points(leader)
    fast = _sample_mask(leader, pts, full_speed)
    cfg = configure(
        terrain,
        envelope=envelope,
        min_separation_m=min_separation_m,
        height_agl_m=height_agl_m,
        cycle_s=cycle_s,
        window_m=window_m,
        cell_z_m=cell_z_m,
        saturation_m=saturation_m,
        clearance=clearance,
        offsets=offsets,
        path_xy=pts[:, :2],
    )
    if keep_depth or tiling or compact_transit or track_height:
        cfg = replace(cfg, keep_up=keep_depth, tiling=tiling, compact=compact_transit, track=track_height)
    try:
        return _planned(pts, fast, terrain, cfg, progress, ends)
    except InfeasibleError as e:
        if not cfg.track or e.where != "formation":  # not the followers' own refusal
            raise
        # the tube's heights, the plan of before, where the tracked ones leave no move
        log.info("formation: tracking the ground, %s; the survey flies the tube's heights", e.message)
        return _planned(pts, fast, terrain, replace(cfg, track=False), progress, ends)


def _planned(pts: np.ndarray, fast: np.ndarray | None, terrain: Terrain, cfg, progress, ends) -> Formation:
    """The body of :func:`formation` once configured: the leader's samples (``pts``, its
    points; ``fast``, its transit points or None), the followers and the timing."""
    from fm2plan.numerics.timing import time_optimal

    off = cfg.offsets
    if cfg.track and cfg.env.fixed_wing:  # its survey's heights: the height asked, as low as it can fly
        pts = pts.copy()
        survey = slice(None) if fast is None else ~fast
        pts[survey, 2] = terrain.height_at(pts[survey, 0], pts[survey, 1]) + cfg.height_agl
    lead = leader_samples(pts, terrain, cfg)
    seg = None
    if fast is not None and not cfg.env.fixed_wing:
        seg = _on_samples(pts, fast, len(lead))
    cap = leader_cap(lead, terrain, cfg)  # the tube's: its clearance where FM² found the path
    if cfg.track and not cfg.env.fixed_wing:
        lead[:, 2] = tracked_survey(lead, None if seg is None else ~seg, terrain, cfg)
    hold = None
    if seg is not None:
        cap = np.where(seg[:-1] & seg[1:], cfg.env.transit_speed_mps(cfg.compact), cap)
        hold = transit_hold(seg, cfg, lead[:, 2] if cfg.compact else None)
        # the transits, gentle in z (a closed shape's leader: the lowest gentle profile)
        lead[:, 2] = smoothed_up(lead, hold, terrain, cfg, lowest=cfg.compact)
    m = off.shape[0]
    if m == 0:
        pos = lead[None]
        slot_err = np.zeros((0, lead.shape[0]))
        shape = (np.zeros((0, lead.shape[0])), np.zeros((0, lead.shape[0]), np.int8))
    elif cfg.env.fixed_wing:
        pos, slot_err = fixed_wing_followers(lead, off, terrain, cfg)
        shape = track_scales(pos, off)
    else:
        pos, slot_err, shape = multirotor_followers(lead, off, terrain, cfg, progress, hold=hold)
    if ends is None:
        t = time_optimal(pos, cfg.env, leader_cap=cap)
        return formation_result(t, pos, slot_err, terrain, cfg, shape)
    pre, post, g_pre, g_post = ends(pos)
    a, b = pre.shape[1], post.shape[1]
    ground = np.concatenate([g_pre, np.zeros((pos.shape[0], pos.shape[1] - 1), bool), g_post], axis=1)
    pos = np.concatenate([pre, pos, post], axis=1)
    cap = np.concatenate([np.full(a, np.inf), cap, np.full(b, np.inf)])
    slot_err = np.pad(slot_err, ((0, 0), (a, b)))
    shape = (
        np.pad(shape[0], ((0, 0), (a, b)), constant_values=np.nan),
        np.pad(shape[1], ((0, 0), (a, b))),
    )
    t = time_optimal(pos, cfg.env, leader_cap=cap, rest_start=True, rest_end=True, on_ground=ground)
    return formation_result(t, pos, slot_err, terrain, cfg, shape)


def transit_hold(fast: np.ndarray, cfg, z: np.ndarray | None = None) -> np.ndarray:
    """Per leader sample, how far (0..1) the followers hold the shape's level instead of their
    own ground (:func:`~fm2plan.flight.formation.geometry.slot_z`): 1 on the ``fast`` samples
    (the transits), fading to 0 toward the survey over the distance in which a follower can
    change its height by twice ``height_agl_m`` at its descent rate and the cruise speed.

    ``z`` (K,), optional (a closed shape's transits, ``cfg.compact``): the leader's heights. A
    transit that comes down (or climbs) more than twice ``height_agl_m`` at its survey's end
    is then held closed, on the shape's level, until the leader is within twice
    ``height_agl_m`` of its height at the survey's end; it opens (or closes) as the leader
    comes from twice ``height_agl_m`` to ``height_agl_m`` over it, and the distance fade has
    the rest. Opened on the way down a canyon, its outer slots followed their own ground down
    the wall while the leader waited for them (a canyon's transit at 1.8 × its budget); a
    shallower descent keeps the distance fade alone, whose open shape sweeps the zone it comes
    down onto.
    """
    from scipy.ndimage import distance_transform_edt

    if fast.all():
        return np.ones(len(fast))
    ramp_m = 2.0 * cfg.height_agl * cfg.env.cruise_speed_mps / cfg.env.max_descent_mps
    d = distance_transform_edt(fast) * cfg.h
    hold = np.clip(d / ramp_m, 0.0, 1.0)
    if z is None:
        return hold
    z = np.asarray(z, float)
    for a, b, at in transit_halves(fast):
        # held while the leader is still far from its height at the survey's end of the half:
        # from that end, the farthest so far
        far = np.abs(z[a:b] - z[at]) / cfg.height_agl - 1.0
        far = np.maximum.accumulate(far) if at < a else np.maximum.accumulate(far[::-1])[::-1]
        hold[a:b] = np.maximum(hold[a:b], np.clip(far, 0.0, 1.0))
    return hold


def sample_mask(leader, mask, n: int) -> np.ndarray | None:
    """``mask`` (per vertex of ``leader.xyz``, as ``full_speed``) on the ``n`` leader samples of
    a multirotor's :func:`formation` without its ends: each sample takes the mask of the vertex
    its segment starts at; None when the mask does not fit the path."""
    pts = leader_points(leader)
    on = _sample_mask(leader, pts, mask)
    return None if on is None else _on_samples(pts, on, n)


def _on_samples(pts: np.ndarray, on: np.ndarray, n: int) -> np.ndarray:
    """``on`` (per point of ``pts``) on ``n`` samples at equal arc length along them
    (:func:`~fm2plan.flight.formation.leader.leader_samples`, a multirotor's)."""
    from fm2plan.core.geometry import arc_length

    s_pts = arc_length(pts)
    at = np.searchsorted(s_pts, np.linspace(0.0, s_pts[-1], n), side="right") - 1
    return on[np.clip(at, 0, len(on) - 1)]


def _sample_mask(leader, pts: np.ndarray, mask) -> np.ndarray | None:
    """``mask`` (per vertex of ``leader.xyz``) on the points :func:`leader_points` keeps."""
    if mask is None:
        return None
    p = np.asarray(leader.xyz, float)
    keep = np.ones(p.shape[0], bool)
    keep[1:] = np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-9
    out = np.asarray(mask, bool)[keep]
    return out if len(out) == len(pts) else None


def track_scales(pos: np.ndarray, off: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A fixed-wing formation's shape scale and reason codes, both shape (m, K): each follower's
    horizontal distance to the leader over its offset's (the offsets along the leader's track and
    reduced across it in turns), ``turns`` where below 1 (0.1 % tolerance); 1 for an offset
    straight up."""
    from fm2plan.core.model import SHAPE_REASONS

    nominal = np.hypot(off[:, 0], off[:, 1])
    d = np.linalg.norm(pos[1:, :, :2] - pos[:1, :, :2], axis=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(nominal[:, None] > 0.0, np.minimum(d / nominal[:, None], 1.0), 1.0)
    why = np.where(scale < 1.0 - 1e-3, SHAPE_REASONS.index("turns"), 0).astype(np.int8)
    return scale, why


def formation_result(
    t: np.ndarray, pos: np.ndarray, slot_err: np.ndarray, terrain, cfg, shape=None
) -> Formation:
    """The formation's tracks from the timed samples: AGL, gray level, planned speeds, the
    measured minimum separation, each follower's slot error and shape.

    Parameters
    ----------
    t : ndarray, shape (n,), seconds
    pos : ndarray, shape (u, n, 3), metres
        Every UAV's samples, leader first.
    slot_err : ndarray, shape (u - 1, n), metres
    terrain : Terrain
    cfg : FormationConfig
    shape : (ndarray, ndarray), each shape (u - 1, n), optional
        Each follower's planned shape scale (float64, NaN off the formation's samples) and its
        reason codes (int8, :data:`fm2plan.core.model.SHAPE_REASONS`); None: none kept.
    """
    u, n, _ = pos.shape
    q = pos.reshape(-1, 3)
    agl = (q[:, 2] - terrain.height_at(q[:, 0], q[:, 1])).reshape(u, n)
    dist = columns.clearance(terrain, q, cfg, cfg.sat).reshape(u, n)
    if u > 1:
        pair = np.full((u, n), np.inf)
        for a in range(u):
            for b in range(a + 1, u):
                dab = np.linalg.norm(pos[a] - pos[b], axis=1)
                pair[a] = np.minimum(pair[a], dab)
                pair[b] = np.minimum(pair[b], dab)
        dist = np.minimum(dist, np.maximum(pair - cfg.sep, 0.0))
    rel = np.clip(dist / cfg.sat, 0.0, 1.0)
    dt = np.diff(t)
    vel = np.diff(pos, axis=1) / dt[None, :, None]
    vel = np.concatenate([vel, vel[:, -1:]], axis=1)
    names = ["leader"] + [f"follower-{i}" for i in range(1, u)]
    tracks = [
        Track(
            uav=names[a],
            t=t.copy(),
            xyz=pos[a].copy(),
            agl=agl[a].copy(),
            rel_speed=rel[a].copy(),
            speed_mps=np.linalg.norm(vel[a], axis=1),
            vz_mps=vel[a, :, 2].copy(),
        )
        for a in range(u)
    ]
    min_sep = min_pairwise_distance(tracks) if u > 1 else float("nan")
    log.info(
        "formation: %d UAVs, %d samples (%.1f s), min separation %.1f m, min AGL %.1f m",
        u,
        n,
        float(t[-1]),
        min_sep,
        float(agl.min()),
    )
    return Formation(
        tracks=tracks,
        min_separation_m=min_sep,
        slot_error_m={names[1 + i]: slot_err[i].copy() for i in range(u - 1)},
        offsets_m={names[1 + i]: tuple(float(v) for v in cfg.offsets[i]) for i in range(u - 1)},
        shape_scale={} if shape is None else {names[1 + i]: shape[0][i].copy() for i in range(u - 1)},
        shape_reason={} if shape is None else {names[1 + i]: shape[1][i].copy() for i in range(u - 1)},
    )
