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

This module imports numpy at import time only; :mod:`fm2plan.numerics.fm2` (numba kernels) loads on the
first FM² window.

Tuning constants (documented choices)
-------------------------------------
``REACH``
    A follower off its slot moves at most ``REACH`` times the leader's step per sample (1.5):
    room to catch up after a deformation; the timing then slows the whole formation so that no
    UAV exceeds ``max_speed_mps``.
``LEADER_W_FLOOR``
    The leader's speed cap is ``cruise_speed_mps * max(LEADER_W_FLOOR, c / c_ref)`` (0.3), with
    ``c`` its clearance to ``surface + min_agl_m`` and ``c_ref = min(saturation_m, height_agl_m -
    min_agl_m)``: full speed at its nominal height or where the gray level saturates.
``SEP_MARGIN``
    The shape never shrinks below ``s_min = SEP_MARGIN * min_separation_m / d_min`` (1.25), where
    ``d_min`` is the smallest distance between two UAVs of the undeformed shape (leader included).
``W_GOAL``
    A shrunk slot is accepted once its terrain gray level, relative to the leader's own, is at
    least ``W_GOAL`` (0.2). Relative, so that a shape flying along a uniform slope or low over the
    ground with its leader does not shrink, and one whose slot is closer to the terrain than the
    leader (valley walls, the uphill side) does.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

import numpy as np

from fm2plan.core.envelope import Envelope
from fm2plan.errors import InfeasibleError, InputError
from fm2plan.core.gridops import cone_lift, footprint_max, nearest
from fm2plan.core.geometry import arc_length, path_length, points_at
from fm2plan.core.measures import closest_approach, min_pairwise_distance
from fm2plan.core.model import Formation, Path3D, Track
from fm2plan.core.terrain import Terrain

log = logging.getLogger(__name__)

__all__ = ["formation", "default_window_m"]

REACH = 1.5
LEADER_W_FLOOR = 0.3
SEP_MARGIN = 1.25
W_GOAL = 0.2
_S_STEP = 0.05
_SAMPLE_CELLS = 0.5      # the leader moves this many voxels between two samples
_SLOPE_MARGIN = 0.9      # fixed-wing: path slopes kept within this fraction of rate / min speed
_TURN_MARGIN = 0.8       # fixed-wing: track curvature kept within this fraction of the limit
_DUBINS_MARGIN = 0.8     # fixed-wing: lane-end turns planned at this fraction of that curvature
_WALL = 1.0e7            # column height of a no-fly cell, metres (an obstacle at every altitude)
_ESCAPE = np.array([(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)
                    if (a, b, c) != (0, 0, 0)], dtype=float)
_ESCAPE /= np.linalg.norm(_ESCAPE, axis=1)[:, None]


# ---------------------------------------------------------------------------------------------
# public API


def default_window_m(*, cruise_speed_mps: float, cycle_s: float, min_separation_m: float,
                     cell_m: float) -> float:
    """Default half-width of the local FM² window, metres.

    ``0.5 * REACH * cruise_speed_mps * cycle_s + min_separation_m``, at least 4 cells: the window
    is centred between the UAV and its slot, so it holds a full cycle's flight at the reach of a
    follower plus room for the other UAVs' obstacle balls; :func:`formation` pads it by
    ``saturation_m`` for the gray-level ramp (demo: 0.5·1.5·12·5 + 50 = 95 m).
    """
    w = 0.5 * REACH * cruise_speed_mps * cycle_s + min_separation_m
    return float(max(w, 4.0 * cell_m))


def formation(leader: Path3D, terrain: Terrain, *, offsets, envelope: Envelope,
              min_separation_m: float, min_agl_m: float, height_agl_m: float, cycle_s: float,
              window_m: float | None, cell_z_m: float, saturation_m: float,
              forbidden: np.ndarray | None = None, obstacle_top: np.ndarray | None = None,
              progress: Callable[[float], None] | None = None,
              ends: Callable | None = None) -> Formation:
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
        bank, ceiling over the surface); every UAV's samples respect them.
    min_separation_m : float, metres
        Minimum distance between any two UAVs at every instant (hard), also the radius of the
        obstacle ball each UAV is in the others' maps.
    min_agl_m : float, metres
        Minimum height above the surface of every UAV at every sample (hard).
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
    forbidden : ndarray, shape (nx, ny), bool, optional
        Cells no UAV enters at any altitude (no-fly zones): walls of the FM² windows and of the
        clearance (the shape shrinks near them), and no sample or segment may touch one.
    obstacle_top : ndarray, shape (nx, ny), float64, optional
        Altitude to keep above in each cell because of the obstacles (with their clearance;
        -inf elsewhere): raised ground for the FM² windows, the clearance and every check.
    progress : callable, optional
        Called with the fraction of cycles done (0..1), about a hundred times.
    ends : callable, optional
        ``ends(pos) -> (pre, post, ground_pre, ground_post)``: samples every UAV flies before
        and after the formation's (``pos`` shape (U, K, 3); ``pre`` (U, a, 3) and ``post`` (U,
        b, 3), the take-off and the landing, :mod:`fm2plan.flight.sorties`) and which of their
        segments are on the ground (bool (U, a) and (U, b): no minimum speed). They are timed
        with the rest, from rest to rest, and are part of the tracks (``slot_error`` 0 there).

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
       where linear resampling would dip). A fixed-wing's path is raised where it would climb or
       descend more steeply than its rates allow at its minimum speed.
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
       Marching wave approximates it, and 10–30× cheaper on these windows), ``D`` =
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
       ``min_agl_m``, or, of holding and 26 escape steps, the one nearest the planned point. No
       admissible move raises InfeasibleError.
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
    from fm2plan.numerics.timing import time_optimal

    cfg = _Config.make(terrain, envelope=envelope, min_separation_m=min_separation_m,
                       min_agl_m=min_agl_m, height_agl_m=height_agl_m, cycle_s=cycle_s,
                       window_m=window_m, cell_z_m=cell_z_m, saturation_m=saturation_m)
    off = _offsets(offsets, min_separation_m)
    cfg.lateral = bool(off.size and np.any(off[:, 1] != 0.0))
    if forbidden is not None:
        forbidden = np.asarray(forbidden, dtype=bool)
        if forbidden.shape != terrain.grid.shape:
            raise InputError(f"forbidden mask shape {forbidden.shape} != grid "
                             f"{terrain.grid.shape}", "airspace.no_fly")
        cfg.forbidden = forbidden if forbidden.any() else None
    if obstacle_top is not None:
        obstacle_top = np.asarray(obstacle_top, dtype=np.float64)
        if obstacle_top.shape != terrain.grid.shape:
            raise InputError(f"obstacle_top shape {obstacle_top.shape} != grid "
                             f"{terrain.grid.shape}", "airspace.obstacles")
        cfg.obst = obstacle_top if np.isfinite(obstacle_top).any() else None
    pts = _leader_points(leader)
    # ground columns only where the formation can fly: cost scales with the mission, not the map
    reach = (float(np.linalg.norm(off, axis=1).max()) if off.size else 0.0) + 2.0 * cfg.window \
        + cfg.sat + cfg.reach * cfg.n_sub
    cfg.hcol = _column_heights(terrain, pts[:, :2], reach, forbidden=cfg.forbidden,
                               obstacle_top=cfg.obst, min_agl_m=cfg.min_agl)
    lead = _leader_samples(pts, terrain, cfg)
    cap = _leader_cap(lead, terrain, cfg)
    m = off.shape[0]
    if m == 0:
        pos = lead[None]
        slot_err = np.zeros((0, lead.shape[0]))
    elif cfg.env.fixed_wing:
        pos, slot_err = _fixed_wing_followers(lead, off, terrain, cfg)
    else:
        pos, slot_err = _multirotor_followers(lead, off, terrain, cfg, progress)
    if ends is None:
        t = time_optimal(pos, cfg.env, leader_cap=cap)
        return _result(t, pos, slot_err, terrain, cfg)
    pre, post, g_pre, g_post = ends(pos)
    a, b = pre.shape[1], post.shape[1]
    ground = np.concatenate([g_pre, np.zeros((pos.shape[0], pos.shape[1] - 1), bool), g_post],
                            axis=1)
    pos = np.concatenate([pre, pos, post], axis=1)
    cap = np.concatenate([np.full(a, np.inf), cap, np.full(b, np.inf)])
    slot_err = np.pad(slot_err, ((0, 0), (a, b)))
    t = time_optimal(pos, cfg.env, leader_cap=cap, rest_start=True, rest_end=True,
                     on_ground=ground)
    return _result(t, pos, slot_err, terrain, cfg)


# ---------------------------------------------------------------------------------------------
# configuration and validation


class _Config:
    """Validated scalars and derived sizes (plain attributes)."""

    @classmethod
    def make(cls, terrain, *, envelope, min_separation_m, min_agl_m, height_agl_m, cycle_s,
             window_m, cell_z_m, saturation_m) -> "_Config":
        if not isinstance(terrain, Terrain):
            raise InputError("terrain must be a fm2plan.inputs.terrain.Terrain", "formation")
        if not isinstance(envelope, Envelope):
            raise InputError("envelope must be a fm2plan.core.envelope.Envelope", "formation")
        vals = dict(min_separation_m=min_separation_m, min_agl_m=min_agl_m,
                    height_agl_m=height_agl_m, cycle_s=cycle_s, cell_z_m=cell_z_m,
                    saturation_m=saturation_m)
        for k, v in vals.items():
            try:
                ok = math.isfinite(float(v)) and float(v) > 0
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise InputError(f"{k} must be a finite number > 0, got {v!r}", "formation")
        if not float(min_agl_m) < float(height_agl_m):
            raise InputError(f"min_agl_m ({min_agl_m:g}) must be < height_agl_m "
                             f"({height_agl_m:g})", "formation")
        self = cls()
        self.env = envelope
        self.sep = float(min_separation_m)
        self.min_agl = float(min_agl_m)
        self.height_agl = float(height_agl_m)
        self.ceiling = math.inf if envelope.ceiling_agl_m is None else float(envelope.ceiling_agl_m)
        self.cycle = float(cycle_s)
        self.cell = float(terrain.grid.cell)
        self.cz = float(cell_z_m)
        self.sat = float(saturation_m)
        if window_m is None:
            window_m = default_window_m(cruise_speed_mps=envelope.cruise_speed_mps,
                                        cycle_s=self.cycle, min_separation_m=self.sep,
                                        cell_m=self.cell)
        try:
            w = float(window_m)
        except (TypeError, ValueError):
            w = float("nan")
        if not (math.isfinite(w) and w >= 2.0 * self.cell):
            raise InputError(f"window_m must be >= two cells ({2 * self.cell:g} m), got "
                             f"{window_m!r}", "formation")
        self.window = w
        self.h = _SAMPLE_CELLS * min(self.cell, self.cz)       # leader step per sample (at most)
        self.n_sub = max(1, math.ceil(envelope.cruise_speed_mps * self.cycle / self.h))
        self.reach = REACH * self.h                             # a follower's repair move
        # subgoals and climbs stay this far above the surface: half-way between min_agl_m and
        # height_agl_m (at most half the saturation, at least half a voxel)
        half = 0.5 * min(self.sat, self.height_agl - self.min_agl)
        self.z_floor = self.min_agl + max(0.5 * self.cz, half)
        self.hcol = None     # set by formation() for the area it flies over (_column_heights)
        self.forbidden = None
        self.obst = None
        self.lateral = False
        return self


class _Columns:
    """Column heights of the cells (:func:`_column_heights`): ``win`` over the cells
    ``[i0:i0 + win.shape[0], j0:j0 + win.shape[1]]`` where the formation can fly; elsewhere the
    cell-centre height of ``base``. In both, a no-fly cell is a wall (:data:`_WALL`) and an
    obstacle raised ground (its top with clearance, less ``min_agl``). Nothing map-sized is made:
    a large DEM around a small mission costs what the mission's window costs."""

    def __init__(self, win: np.ndarray, i0: int, j0: int, base: np.ndarray,
                 forbidden: np.ndarray | None, obst: np.ndarray | None, min_agl: float):
        self.win = np.ascontiguousarray(win, dtype=np.float64)
        self.i0, self.j0 = int(i0), int(j0)
        self.base = base
        self.forbidden = forbidden
        self.obst = obst
        self.min_agl = float(min_agl)
        self.shape = base.shape

    @classmethod
    def whole(cls, H: np.ndarray) -> "_Columns":
        """Given column heights of every cell."""
        return cls(H, 0, 0, H, None, None, 0.0)

    def __getitem__(self, key):
        """``[i0:i1, j0:j1]`` (slices with no step, or cell indices) as float64."""
        si, sj = key
        if not isinstance(si, slice) or not isinstance(sj, slice):
            ai = si if isinstance(si, slice) else slice(int(si), int(si) + 1)
            aj = sj if isinstance(sj, slice) else slice(int(sj), int(sj) + 1)
            out = self[ai, aj]
            return out[0 if ai is not si else slice(None), 0 if aj is not sj else slice(None)]
        i0, i1, _ = si.indices(self.shape[0])
        j0, j1, _ = sj.indices(self.shape[1])
        wi1 = self.i0 + self.win.shape[0]
        wj1 = self.j0 + self.win.shape[1]
        if self.i0 <= i0 and i1 <= wi1 and self.j0 <= j0 and j1 <= wj1:
            return self.win[i0 - self.i0:i1 - self.i0, j0 - self.j0:j1 - self.j0]
        out = _walls(np.array(self.base[i0:i1, j0:j1], dtype=np.float64), self.forbidden,
                     self.obst, self.min_agl, i0, i1, j0, j1)
        a0, a1 = max(i0, self.i0), min(i1, wi1)
        b0, b1 = max(j0, self.j0), min(j1, wj1)
        if a0 < a1 and b0 < b1:
            out[a0 - i0:a1 - i0, b0 - j0:b1 - j0] = self.win[a0 - self.i0:a1 - self.i0,
                                                             b0 - self.j0:b1 - self.j0]
        return out


def _column_heights(terrain: Terrain, xy: np.ndarray, reach_m: float, *,
                    forbidden: np.ndarray | None = None, obstacle_top: np.ndarray | None = None,
                    min_agl_m: float = 0.0) -> _Columns:
    """Highest bilinear ground over each cell's square near a path (:class:`_Columns`).

    Within ``reach_m`` (plus two cells) of the bounding box of ``xy`` the value is
    :func:`fm2plan.core.gridops.footprint_max`: a point clear of these columns is above the ground
    :meth:`Terrain.height_at` gives (the one the AGL invariant checks). Farther away, where no UAV
    of the formation can be, it is the cell-centre height (read from the DEM, not copied), so a
    large DEM around a small mission costs little. No-fly cells are walls as high as the sky,
    obstacles raised ground (their top, with clearance).
    """
    g = terrain.grid
    H = terrain.height
    fi, fj = g.xy_to_ij(xy[:, 0], xy[:, 1])
    r = math.ceil(reach_m / g.cell) + 2
    i0 = max(int(math.floor(float(fi.min()))) - r, 0)
    i1 = min(int(math.ceil(float(fi.max()))) + r + 1, g.nx)
    j0 = max(int(math.floor(float(fj.min()))) - r, 0)
    j1 = min(int(math.ceil(float(fj.max()))) + r + 1, g.ny)
    i1, j1 = max(i1, i0), max(j1, j0)
    win = np.zeros((i1 - i0, j1 - j0))
    if i0 < i1 and j0 < j1:
        win = footprint_max(H, i0, i1, j0, j1)
        if terrain.height_hi is not None:
            win = np.maximum(win, terrain.height_hi[i0:i1, j0:j1])
        win = _walls(win, forbidden, obstacle_top, min_agl_m, i0, i1, j0, j1)
    return _Columns(win, i0, j0, H, forbidden, obstacle_top, min_agl_m)


def _walls(h: np.ndarray, forbidden, obst, min_agl: float, i0: int, i1: int, j0: int,
           j1: int) -> np.ndarray:
    """Column heights ``h`` of cells [i0:i1, j0:j1] with their no-fly cells made walls
    (:data:`_WALL`) and their obstacles raised ground (top less ``min_agl``); ``h`` is changed."""
    if forbidden is not None:
        h[forbidden[i0:i1, j0:j1]] = _WALL
    if obst is not None:
        h = np.maximum(h, obst[i0:i1, j0:j1] - min_agl)
    return h


def _offsets(offsets, sep: float) -> np.ndarray:
    try:
        off = np.asarray(offsets if offsets is not None else (), dtype=float)
    except (TypeError, ValueError):
        raise InputError("offsets must be a sequence of (back, right, up) metres",
                         "formation.offsets_m") from None
    if off.size == 0:
        return np.zeros((0, 3))
    if off.ndim != 2 or off.shape[1] != 3 or not np.all(np.isfinite(off)):
        raise InputError(f"offsets must be (back, right, up) triples, got shape {off.shape}",
                         "formation.offsets_m")
    d = _shape_distances(off)
    if d.min() < sep:
        raise InputError(f"two UAVs of the shape are {d.min():.1f} m apart, below "
                         f"min_separation_m ({sep:g})", "formation.offsets_m")
    return off


def _shape_distances(off: np.ndarray) -> np.ndarray:
    """Distances between every pair of UAVs of the undeformed shape (leader at the origin)."""
    p = np.vstack([np.zeros((1, 3)), off])
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    return d[np.triu_indices(p.shape[0], 1)]


def _s_min(off: np.ndarray, sep: float) -> float:
    return float(min(1.0, SEP_MARGIN * sep / _shape_distances(off).min()))


def _leader_points(leader) -> np.ndarray:
    xyz = getattr(leader, "xyz", None)
    try:
        p = np.asarray(xyz, dtype=float)
    except (TypeError, ValueError):
        raise InputError("leader.xyz must be an (n, 3) array", "formation") from None
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 2 or not np.all(np.isfinite(p)):
        raise InputError(f"leader.xyz must be (n >= 2, 3) finite metres, got shape {p.shape}",
                         "formation")
    keep = np.ones(p.shape[0], bool)
    keep[1:] = np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-9
    p = p[keep]
    if p.shape[0] < 2:
        raise InputError("leader path has zero length", "formation")
    return p


# ---------------------------------------------------------------------------------------------
# geometry: clearance, leader samples, heading, scales, slots


def _clearance(terrain: Terrain, pts: np.ndarray, cfg, radius: float) -> np.ndarray:
    """Distance from points to the obstacle ``z <= ground + min_agl``, capped at ``radius``.

    The ground is taken as voxel columns (one per grid cell, top at ``cfg.hcol`` + ``min_agl``)
    within ``radius`` of the point, plus the bilinear ground right below the point
    (:func:`fm2plan._kernels.checks.clearance`).

    Parameters
    ----------
    pts : ndarray, shape (n, 3), metres

    Returns
    -------
    ndarray, shape (n,), metres in [0, radius]; 0 inside the obstacle.
    """
    from fm2plan._kernels.checks import clearance
    from fm2plan.runtime.threads import over_rows

    k = _checks(terrain, cfg)
    pts = np.ascontiguousarray(pts, dtype=np.float64)
    return over_rows(lambda q: clearance(q, k.hcol, k.surface, float(cfg.min_agl),
                                         float(radius)), pts, 20000)   # many: shared by threads


class _CheckArgs:
    """The arrays and flags the check kernels take, made once per configuration."""

    def __init__(self, terrain: Terrain, cfg):
        g = terrain.grid
        flat = terrain.flat_height
        has_lohi = terrain.height_lo is not None
        h = np.ascontiguousarray(terrain.height, dtype=np.float64)
        lo = np.ascontiguousarray(terrain.height_lo if has_lohi else h, dtype=np.float64)
        hi = np.ascontiguousarray(terrain.height_hi if has_lohi else h, dtype=np.float64)
        self.terrain = terrain
        self.surface = (h, float("nan") if flat is None else float(flat), lo, hi, has_lohi,
                        float(g.x0), float(g.y0), float(g.cell))
        self.hcol_of = cfg.hcol           # the configuration's columns these were made from
        cols = cfg.hcol
        if cols is None or isinstance(cols, np.ndarray):
            cols = _Columns.whole(np.ascontiguousarray(h if cols is None else cols,
                                                       dtype=np.float64))
        cf, co = cols.forbidden, cols.obst
        self.hcol = (cols.win, cols.i0, cols.j0, cols.base, cf is not None,
                     np.ascontiguousarray(np.zeros((1, 1), bool) if cf is None else cf,
                                          dtype=np.bool_),
                     co is not None,
                     np.ascontiguousarray(cols.win if co is None else co, dtype=np.float64),
                     float(cols.min_agl))
        self.has_obst = cfg.obst is not None
        self.obst = np.ascontiguousarray(cfg.obst if self.has_obst else h, dtype=np.float64)
        self.has_forb = cfg.forbidden is not None
        self.forb = np.ascontiguousarray(cfg.forbidden if self.has_forb
                                         else np.zeros((1, 1), bool), dtype=np.bool_)
        self.scalars = (float(cfg.min_agl), float(cfg.ceiling), float(cfg.cell))


def _checks(terrain: Terrain, cfg) -> _CheckArgs:
    k = getattr(cfg, "_check_args", None)
    if k is None or k.terrain is not terrain or k.hcol_of is not cfg.hcol:
        k = cfg._check_args = _CheckArgs(terrain, cfg)
    return k


def _w_terrain(terrain, pts, cfg) -> np.ndarray:
    return _clearance(terrain, pts, cfg, cfg.sat) / cfg.sat


def _leader_samples(pts: np.ndarray, terrain: Terrain, cfg) -> np.ndarray:
    """The leader path at equal arc length, a whole number of cycles, shape (n_cycles·n_sub + 1, 3).

    A fixed-wing's path is flown by curvature-limited pursuit (:func:`_fixed_wing_track`), raised
    where it climbs or descends more steeply than its rates allow at its minimum speed
    (:func:`_limit_slope`) and cut at equal horizontal steps; every sample is at least
    ``min_agl_m`` over the surface.
    """
    if cfg.env.fixed_wing:     # equal horizontal steps: its speed band is horizontal
        pts = _fixed_wing_track(pts, terrain, cfg)
        s = arc_length(pts[:, :2])
    else:
        s = arc_length(pts)
    n_cycles = max(1, math.ceil(s[-1] / (cfg.n_sub * cfg.h) - 1e-9))
    lead = points_at(pts, np.linspace(0.0, s[-1], n_cycles * cfg.n_sub + 1), s)
    ground = terrain.height_at(lead[:, 0], lead[:, 1])
    lo, hi = _sample_bounds(lead, terrain, cfg)
    floor = np.maximum(ground, hi) + cfg.min_agl
    low = lead[:, 2] < floor
    if low.any():
        log.info("formation: leader lifted to min_agl_m at %d of %d samples (max %.2f m)",
                 int(low.sum()), low.size, float((floor - lead[:, 2]).max()))
        lead[low, 2] = floor[low] + 1e-3
    if cfg.env.fixed_wing:     # its vertical profile, smoothed upward from the floors
        lead = _limit_slope(lead, cfg)
    top = np.minimum(ground, lo) + cfg.ceiling - 1e-3
    clash = floor + 1e-3 > top
    if clash.any():
        k = int(np.argmax(clash))
        raise InfeasibleError(f"the surface changes by {hi[k] - lo[k]:.0f} m within one step of "
                              f"the leader near ({lead[k, 0]:.0f}, {lead[k, 1]:.0f}): no height "
                              f"keeps min_agl_m ({cfg.min_agl:g}) and the ceiling "
                              f"({cfg.ceiling:g} m) there", "airspace.ceiling_agl_m")
    high = lead[:, 2] > top
    if high.any():
        if cfg.env.fixed_wing:
            k = int(np.argmax(lead[:, 2] - ground))
            raise InfeasibleError(f"a fixed-wing cannot follow the terrain at ({lead[k, 0]:.0f}, "
                                  f"{lead[k, 1]:.0f}) within its climb and descent rates under the "
                                  f"ceiling ({cfg.ceiling:g} m over the surface)",
                                  "airspace.ceiling_agl_m")
        log.info("formation: leader held under the ceiling at %d of %d samples", int(high.sum()),
                 high.size)
        lead[high, 2] = top[high]
    return lead


def _fixed_wing_track(pts: np.ndarray, terrain: Terrain, cfg) -> np.ndarray:
    """The leader path as a fixed-wing flies it: turns no tighter than its radius at min speed.

    1. The path, sampled every ``h``, is cut into *anchors*: runs where its curvature is at most
       half of ``1 / R`` (flyable as they are: lanes, transits, gentle curves), ``R`` the Dubins
       radius ``1 / (_DUBINS_MARGIN * kappa)``, ``kappa = _TURN_MARGIN * a / v_min²`` with ``a =
       min(max_accel_mps2, g tan(max_bank_deg))`` and ``v_min`` within the timing's margin (and the
       speed band when followers fly beside the leader).
    2. Consecutive anchors are joined by the shortest Dubins path of radius ``R``
       (:mod:`fm2plan.numerics.dubins`) from the end pose of one to the start pose of the next: a lane-end
       U-turn narrower than ``2 R`` becomes a bulb turn that enters the next lane on its line,
       outside the zone when the turnaround leaves room for it.
    3. Curvature-limited pure pursuit (:func:`fm2plan._kernels.pursuit.pursue`) of that path with a
       short look-ahead and a rate limit on the curvature, so the curvature is continuous.
    Each point keeps the height over the surface of the path where it comes from (interpolated
    along a Dubins join). A path with no anchor is pursued as it is.
    """
    from fm2plan.numerics import dubins
    from fm2plan._kernels.pursuit import pursue
    from fm2plan.numerics.timing import PLAN_MARGIN

    env = cfg.env.scaled(PLAN_MARGIN)
    a = min(env.max_accel_mps2, env.max_lateral_accel_mps2)
    # the slowest the leader can fly with followers inside the band, and the outer follower's
    # larger lateral acceleration (1 + delta times the leader's at the same turn rate)
    delta = _band(env) if cfg.lateral else 0.0
    kappa = _TURN_MARGIN * a * (1.0 - delta) ** 2 / ((1.0 + delta) * env.min_speed_mps ** 2)
    radius = 1.0 / (_DUBINS_MARGIN * kappa)
    s = arc_length(pts)
    dense = points_at(pts, np.linspace(0.0, s[-1], max(2, math.ceil(s[-1] / cfg.h) + 1)), s)
    agl_d = dense[:, 2] - terrain.height_at(dense[:, 0], dense[:, 1])
    runs = _anchors(dense[:, :2], 0.5 / radius, cfg.h)
    if runs:
        parts, agls = [], []
        for k, (i0, i1) in enumerate(runs):
            if k:
                j0, j1 = runs[k - 1][1], i0
                word, lengths = dubins.shortest(_pose(dense, j0, -1), _pose(dense, j1, +1), radius)
                join = dubins.sample(_pose(dense, j0, -1), word, lengths, radius, cfg.h)[1:-1, :2]
                f = np.linspace(0.0, 1.0, len(join) + 2)[1:-1]
                parts.append(join)
                agls.append(agl_d[j0] + f * (agl_d[j1] - agl_d[j0]))
            parts.append(dense[i0:i1 + 1, :2])
            agls.append(agl_d[i0:i1 + 1])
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


def _anchors(xy: np.ndarray, kappa_ok: float, h: float) -> list[tuple[int, int]]:
    """Index ranges (inclusive) of the runs of a polyline (sampled every ``h``) whose curvature,
    averaged over five samples, is at most ``kappa_ok``; runs shorter than three samples are
    left out."""
    if len(xy) < 5:
        return []
    d = np.diff(xy, axis=0)
    psi = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    k = np.abs(np.diff(psi)) / h                          # at the interior vertices 1..n-2
    k = np.concatenate([[0.0], _moving_average(k, 2), [0.0]])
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


def _pose(p: np.ndarray, i: int, side: int) -> tuple[float, float, float]:
    """(x, y, heading) at sample i, the heading from the two samples on one side (-1 before,
    +1 after) of it."""
    j = min(max(i + 2 * side, 0), len(p) - 1)
    a, b = (j, i) if side < 0 else (i, j)
    return float(p[i, 0]), float(p[i, 1]), math.atan2(p[b, 1] - p[a, 1], p[b, 0] - p[a, 0])


def _band(env: Envelope) -> float:
    """Fixed-wing: the share ``delta`` by which a follower's speed may differ from the leader's.

    A follower at lateral offset y on a turn of curvature k flies ``1 - k y`` times the leader's
    speed; with ``|k y| <= delta = (1 - sqrt(v_min / v_max)) / 2`` every UAV can stay within
    ``[v_min, v_max]`` at a leader speed inside the band.
    """
    return 0.5 * (1.0 - math.sqrt(env.min_speed_mps / env.max_speed_mps))


def _limit_slope(xyz: np.ndarray, cfg) -> np.ndarray:
    """A fixed-wing's vertical profile: raised where too steep, then smoothed upward.

    1. Two passes over the horizontal arc length: forward, no descent steeper than
       ``max_descent_mps / min_speed_mps``; backward, no climb steeper than ``max_climb_mps /
       min_speed_mps`` (both times ``_SLOPE_MARGIN``).
    2. A running maximum over ``±w`` then a moving average over ``±w`` (``w = cruise² / a``, the
       distance over which the vehicle can change its vertical speed): each point is at least as
       high as before (the average of maxima over windows that all contain it), and the slope
       changes gently enough for the acceleration limit at any speed of the band.
    3. Step 1 again. Only raises, so the height over the surface never decreases.
    """
    out = _slopes(xyz, cfg)
    env = cfg.env
    a = min(env.max_accel_mps2, env.max_lateral_accel_mps2)
    win = max(1, int(round(env.cruise_speed_mps ** 2 / a / cfg.h)))
    out[:, 2] = _moving_average(_running_max(out[:, 2], win), win)
    return _slopes(out, cfg)


def _slopes(xyz: np.ndarray, cfg) -> np.ndarray:
    env = cfg.env
    # the slowest a UAV can be made to fly: the minimum speed, or with followers inside the
    # speed band, the minimum speed of the slowest one scaled to the fastest (1 ± delta)
    delta = _band(env) if cfg.lateral else 0.0
    v = env.min_speed_mps * (1.0 + delta) / (1.0 - delta)
    up = _SLOPE_MARGIN * env.max_climb_mps / v
    down = _SLOPE_MARGIN * env.max_descent_mps / v
    out = xyz.copy()
    out[:, 2] = cone_lift(xyz[:, 2], arc_length(xyz[:, :2]), down=down, up=up)
    return out


def _leader_cap(lead: np.ndarray, terrain: Terrain, cfg) -> np.ndarray:
    """Leader speed cap per segment, m/s: cruise × max(LEADER_W_FLOOR, clearance / c_ref)."""
    ref = min(cfg.sat, cfg.height_agl - cfg.min_agl)
    w = np.maximum(LEADER_W_FLOOR, _clearance(terrain, lead, cfg, ref) / ref)
    if cfg.env.fixed_wing:
        w = np.ones_like(w)          # a fixed-wing flies its band; the clearance is the path's
    return cfg.env.cruise_speed_mps * np.minimum(w[:-1], w[1:])


def _headings(lead: np.ndarray, n_sub: int) -> np.ndarray:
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


def _frame(off: np.ndarray, head: np.ndarray) -> np.ndarray:
    """Offsets (back, right, up) in the leader's frame -> world displacements, shape (m, 3)."""
    hx, hy = float(head[0]), float(head[1])
    d = np.empty_like(off)
    d[:, 0] = -off[:, 0] * hx + off[:, 1] * hy
    d[:, 1] = -off[:, 0] * hy - off[:, 1] * hx
    d[:, 2] = off[:, 2]
    return d


def _subgoal_scales(lead: np.ndarray, head: np.ndarray, ks: np.ndarray, off: np.ndarray,
                    s_min: float, terrain, cfg) -> np.ndarray:
    """Each follower's scale at the leader samples ``ks``, shape (len(ks), m): the deformed
    subgoal's (:func:`fm2plan._kernels.checks.subgoal_scales`; the samples are independent, so
    they are shared between :func:`fm2plan.runtime.threads.threads`).

    At each sample the candidate subgoals lie on the rays from the leader to the slots, at scales
    from 1 down to ``s_min`` by ``_S_STEP``, clipped to the grid. A subgoal keeps the leader's
    height above its own ground (plus the shape's up offset), since each UAV's sensor footprint
    depends on its own height above ground, but strays at most ``height_agl_m`` from the rigid
    shape's altitude; where the ground rises more than that (a valley wall) the gray level there
    is low and the shape shrinks. A follower takes the largest scale, at most its slot's gray
    level relative to the leader's, whose gray level is at least ``W_GOAL``; when per-follower
    scales bring two subgoals within ``SEP_MARGIN`` separations (a line: the second follower
    shrunk onto the first), all take the smallest.
    """
    from fm2plan._kernels.checks import subgoal_scales
    from fm2plan.runtime.threads import over_rows

    scales = np.arange(1.0, s_min - 1e-9, -_S_STEP)
    if scales.size == 0 or scales[-1] > s_min + 1e-9:
        scales = np.append(scales, s_min)
    g = terrain.grid
    k = _checks(terrain, cfg)
    lead = np.ascontiguousarray(lead, dtype=np.float64)
    head = np.ascontiguousarray(head, dtype=np.float64)
    off = np.ascontiguousarray(off, dtype=np.float64)
    args = (off, scales, float(s_min), k.surface, k.hcol, float(cfg.min_agl), float(cfg.sat),
            float(cfg.height_agl), float(cfg.z_floor), float(SEP_MARGIN * cfg.sep), float(W_GOAL),
            float(g.x0 + (g.nx - 1) * g.cell), float(g.y0 + (g.ny - 1) * g.cell))
    ks = np.asarray(ks, dtype=np.int64)
    return over_rows(lambda part: subgoal_scales(lead, head, part, *args), ks, 256)


def _scales(lead: np.ndarray, head: np.ndarray, off: np.ndarray, s_min: float, terrain,
            cfg) -> np.ndarray:
    """Shape scale of every follower at every sample, shape (m, K) (module Notes 3)."""
    n = cfg.n_sub
    ends = np.arange(0, lead.shape[0], n)
    raw = _subgoal_scales(lead, head, ends, off, s_min, terrain, cfg)
    if raw.shape[0] > 1:
        pad = np.vstack([raw[:1], raw, raw[-1:]])
        raw = np.minimum(np.minimum(pad[:-2], pad[1:-1]), pad[2:])
    if raw.shape[0] == 1:
        return np.repeat(raw.T, lead.shape[0], axis=1)
    from scipy.interpolate import PchipInterpolator

    k = np.arange(lead.shape[0])
    return np.clip(PchipInterpolator(ends, raw, axis=0)(k).T, s_min, 1.0)


def _slots(lead: np.ndarray, head: np.ndarray, scale: np.ndarray, off: np.ndarray, terrain,
           cfg) -> np.ndarray:
    """Every follower's slot at every sample, shape (m, K, 3) (module Notes 4)."""
    m, K = scale.shape
    hx, hy = head[:, 0], head[:, 1]
    out = np.empty((m, K, 3))
    g = terrain.grid
    lead_agl = lead[:, 2] - terrain.height_at(lead[:, 0], lead[:, 1])
    for i in range(m):
        b, r, u = off[i]
        s = scale[i]
        x = lead[:, 0] + s * (-b * hx + r * hy)
        y = lead[:, 1] + s * (-b * hy - r * hx)
        x = np.clip(x, g.x0, g.x0 + (g.nx - 1) * g.cell)
        y = np.clip(y, g.y0, g.y0 + (g.ny - 1) * g.cell)
        out[i, :, 0] = x
        out[i, :, 1] = y
        out[i, :, 2] = _slot_z(x, y, lead[:, 2] + s * u, lead_agl + s * u, terrain, cfg)
    return out


def _slot_z(x, y, rigid, agl, terrain, cfg) -> np.ndarray:
    """Altitude of a follower's slots along its samples (x, y in sample order): ``agl`` over its
    own ground, within ``height_agl_m`` of the rigid altitude, at least ``z_floor`` over the
    surface, and on the segments to the neighbouring samples at least ``min_agl_m`` over and at
    most the ceiling above the surface (:func:`_sample_bounds`; the floor wins a conflict)."""
    ground = terrain.height_at(x, y)
    z = rigid + np.clip(ground + agl - rigid, -cfg.height_agl, cfg.height_agl)
    lo, hi = _sample_bounds(np.column_stack([x, y]), terrain, cfg)
    z = np.minimum(z, np.minimum(ground + cfg.ceiling, lo + cfg.ceiling) - 1e-3)
    return np.maximum(z, np.maximum(ground + cfg.z_floor, hi + cfg.min_agl + 1e-3))


def _segment_ground(xy: np.ndarray, terrain, cfg) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of the surface (:meth:`Terrain.bounds_at`) under each segment of a polyline, sampled
    every quarter cell or closer (the segment's ends included): lo, hi, shapes (n - 1, q); ``hi``
    counts an obstacle as ground reaching ``min_agl_m`` below its top (with clearance)."""
    d = np.hypot(*np.diff(xy[:, :2], axis=0).T)
    q = int(min(64, max(2, math.ceil(float(d.max(initial=0.0)) / (0.25 * cfg.cell)) + 1)))
    f = np.linspace(0.0, 1.0, q)
    a = xy[:-1, None, :2]
    pts = a + f[None, :, None] * (xy[1:, None, :2] - a)
    lo, hi = terrain.bounds_at(pts[..., 0], pts[..., 1])
    if cfg.obst is not None:     # an obstacle is ground that far up (its top, with clearance)
        hi = np.maximum(hi, _obstacle_at(pts, terrain, cfg) - cfg.min_agl)
    return lo, hi


def _sample_bounds(xy: np.ndarray, terrain, cfg) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest surface under the segments next to each sample, shapes (n,), (n,).

    A sample at least ``min_agl_m`` over the highest and at most the ceiling over the lowest keeps
    both on the whole segment to its neighbours when they do the same (z is linear there)."""
    if len(xy) < 2:
        return terrain.bounds_at(xy[:, 0], xy[:, 1])
    glo, ghi = _segment_ground(xy, terrain, cfg)
    lo_s, hi_s = glo.min(axis=1), ghi.max(axis=1)
    lo = np.minimum(np.concatenate([lo_s[:1], lo_s]), np.concatenate([lo_s, lo_s[-1:]]))
    hi = np.maximum(np.concatenate([hi_s[:1], hi_s]), np.concatenate([hi_s, hi_s[-1:]]))
    return lo, hi


def _segments_ok(p: np.ndarray, terrain, cfg) -> bool:
    """True when a polyline (n, 3) keeps ``min_agl_m`` over the highest and the ceiling over the
    lowest surface along its segments (sampled as :func:`_segment_ground`; one kernel,
    :func:`fm2plan._kernels.checks.segments_ok`)."""
    if len(p) < 2:
        lo, hi = terrain.bounds_at(p[:, 0], p[:, 1])
        return bool((p[:, 2] - hi).min() >= cfg.min_agl and (p[:, 2] - lo).max() <= cfg.ceiling)
    from fm2plan._kernels.checks import segments_ok

    k = _checks(terrain, cfg)
    return bool(segments_ok(np.ascontiguousarray(p, dtype=np.float64), k.surface, k.obst,
                            k.has_obst, k.forb, k.has_forb, *k.scalars))


def _lift(goals: np.ndarray, z: np.ndarray, terrain, cfg) -> np.ndarray:
    g = goals.copy()
    g[:, 2] = np.maximum(z, terrain.bounds_at(g[:, 0], g[:, 1])[1] + cfg.z_floor)
    return g


def _closest(L: np.ndarray, goals: np.ndarray) -> float:
    p = np.vstack([L[None], goals])
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    return float(d[np.triu_indices(p.shape[0], 1)].min())


def _clip_to_grid(p: np.ndarray, terrain) -> np.ndarray:
    g = terrain.grid
    q = p.copy()
    q[:, 0] = np.clip(q[:, 0], g.x0, g.x0 + (g.nx - 1) * g.cell)
    q[:, 1] = np.clip(q[:, 1], g.y0, g.y0 + (g.ny - 1) * g.cell)
    return q


# ---------------------------------------------------------------------------------------------
# multirotor followers: slots, FM² where they are not admissible, hard invariant


def _multirotor_followers(lead, off, terrain, cfg, progress):
    """Positions (m + 1, K, 3) of every UAV (leader first) and each follower's slot error."""
    m = off.shape[0]
    K = lead.shape[0]
    n = cfg.n_sub
    head = _headings(lead, n)
    s_min = _s_min(off, cfg.sep)
    slots = _slots(lead, head, _scales(lead, head, off, s_min, terrain, cfg), off, terrain, cfg)
    pos = np.empty((m + 1, K, 3))
    pos[0] = lead
    pos[1:, 0] = _initial(lead[0], head[0], off, s_min, slots[:, 0], terrain, cfg)
    n_cycles = (K - 1) // n
    every = max(1, n_cycles // 100)
    fade = 1.0 - _smoothstep(np.arange(1, n + 1) / n)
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
            seg = slots[i, k0 + 1:k1 + 1]
            if float(np.linalg.norm(dev)) < 1e-6:
                planned[i] = seg
                counts["slot"] += 1
                continue
            back = seg + fade[:, None] * dev[None]
            if _segments_ok(np.vstack([p[None], back]), terrain, cfg):
                planned[i] = back
                counts["return"] += 1
                continue
            others = np.vstack([lead[k1][None], np.delete(slots[:, k1], i, axis=0)])
            planned[i] = _plan_cycle(p, slots[i, k1], others, terrain, cfg)
            counts["fm2"] += 1
        pos[1:, k0 + 1:k1 + 1] = _enforce(pos[:, k0], lead[k0 + 1:k1 + 1], planned, terrain, cfg)
    log.info("formation: follower cycles on the slot %d, returning %d, FM² %d", counts["slot"],
             counts["return"], counts["fm2"])
    return pos, np.linalg.norm(pos[1:] - slots, axis=2)


def _smoothstep(f: np.ndarray) -> np.ndarray:
    return f * f * (3.0 - 2.0 * f)


def _initial(L, head, off, s_min, slot0, terrain, cfg) -> np.ndarray:
    """Followers' start positions: their slots, else the shape around the leader's first point."""
    for attempt in (slot0, _uniform(L, head, off, s_min, terrain, cfg),
                    _uniform(L, head, off, 1.0, terrain, cfg)):
        ok = True
        placed = [L]
        for g in attempt:
            if not _admissible(g[None], g, np.array(placed), np.array(placed), terrain, cfg)[0]:
                ok = False
                break
            placed.append(g)
        if ok:
            return attempt
    # last resort: one follower after the other, each on the undeformed shape lifted by whole
    # voxels until it keeps min_separation_m from the UAVs already placed
    placed = [L]
    lifts = np.arange(0.0, 4.0 * cfg.sep + cfg.cz, cfg.cz)
    for g in _uniform(L, head, off, 1.0, terrain, cfg):
        cands = np.repeat(g[None], lifts.size, axis=0)
        cands[:, 2] += lifts
        fixed = np.array(placed)
        ok = np.array([_admissible(c[None], c, fixed, fixed, terrain, cfg)[0] for c in cands])
        if not ok.any():
            raise InfeasibleError("cannot place the formation at the start of the leader path "
                                  "with min_separation_m and min_agl_m", "formation")
        placed.append(cands[int(np.argmax(ok))])
    return np.array(placed[1:])


def _uniform(L, head, off, s, terrain, cfg) -> np.ndarray:
    g = _clip_to_grid(L[None] + s * _frame(off, head), terrain)
    g[:, 2] = np.maximum(g[:, 2], terrain.bounds_at(g[:, 0], g[:, 1])[1] + cfg.z_floor)
    return g


def _plan_cycle(p: np.ndarray, goal: np.ndarray, others: np.ndarray, terrain, cfg) -> np.ndarray:
    """Planned positions of one follower at the cycle's samples, shape (n_sub, 3)."""
    from fm2plan.numerics import fm2

    g = terrain.grid
    H = cfg.hcol if isinstance(cfg.hcol, _Columns) else _Columns.whole(cfg.hcol)
    goal = goal.copy()
    # keep p and the goal inside the window (the goal becomes an intermediate goal)
    reach = 2.0 * (cfg.window - 2.0 * cfg.cell)
    dh = goal[:2] - p[:2]
    dist_h = float(np.hypot(dh[0], dh[1]))
    if dist_h > reach:
        goal = p + (goal - p) * (reach / dist_h)
    if _open_segment(p, goal, others, terrain, cfg):
        dist = min(cfg.reach * cfg.n_sub, float(np.linalg.norm(goal - p)))
        return _walk(np.vstack([p, goal]), dist, cfg.n_sub)
    centre = 0.5 * (p + goal)
    half = math.ceil(cfg.window / g.cell) + math.ceil(cfg.sat / g.cell)
    ci, cj = g.xy_to_ij(centre[0], centre[1])
    i0 = max(int(round(float(ci))) - half, 0)
    i1 = min(int(round(float(ci))) + half, g.nx - 1)
    j0 = max(int(round(float(cj))) - half, 0)
    j1 = min(int(round(float(cj))) + half, g.ny - 1)
    Hw = H[i0:i1 + 1, j0:j1 + 1]
    zmin = min(p[2], goal[2])
    zmax = max(p[2], goal[2])
    room = cfg.sat + 2.0 * cfg.cz         # vertical: the slab, the gray-level ramp around it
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
    free[pc] = True                        # the follower's own voxel is never an obstacle
    gc = tuple(np.clip(nearest(gs / h).astype(int), 0, shape - 1))
    if not free[gc]:
        gs = _nearest_free(free, pc, gs, h)
        if gs is None:
            return np.repeat(p[None], cfg.n_sub, axis=0)
    W = _velocity(free, h, cfg.sat)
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
    return _walk(path, min(cfg.reach * cfg.n_sub, path_length(path)), cfg.n_sub)


def _velocity(free: np.ndarray, h: np.ndarray, sat: float) -> np.ndarray:
    """First FM² potential ``W`` of a window: saturated distance to the nearest obstacle voxel.

    The exact Euclidean distance between voxel centres (:func:`scipy.ndimage.distance_transform_edt`,
    anisotropic sampling), the quantity :func:`fm2plan.numerics.fm2.velocity_map` approximates with a first
    Fast Marching wave (0 on obstacles, ``min(d / sat, 1)`` elsewhere); the paper (§3.2 step 2)
    allows either, and on these small windows the transform is exact and 10–30 times cheaper.
    """
    if free.all():
        return np.ones(free.shape)
    from scipy import ndimage

    d = ndimage.distance_transform_edt(free, sampling=h)
    return np.minimum(d / sat, 1.0)


def _open_segment(p, goal, others, terrain, cfg) -> bool:
    """True when the segment p -> goal lies where W = 1 (terrain and the other UAVs' balls)."""
    n = max(2, math.ceil(float(np.linalg.norm(goal - p)) / (0.5 * min(cfg.cell, cfg.cz))) + 1)
    seg = p[None] + np.linspace(0.0, 1.0, n)[:, None] * (goal - p)[None]
    d2 = ((seg[:, None, :] - others[None, :, :]) ** 2).sum(axis=2)
    if d2.min() < (cfg.sep + cfg.sat) ** 2:
        return False
    # cheap necessary condition first: the vertical clearance over the bilinear ground
    if np.any(seg[:, 2] - terrain.height_at(seg[:, 0], seg[:, 1]) < cfg.min_agl + cfg.sat):
        return False
    return bool(np.all(_clearance(terrain, seg, cfg, cfg.sat) >= cfg.sat))


def _nearest_free(free: np.ndarray, pc, target: np.ndarray, h: np.ndarray):
    """Metric centre of the free voxel nearest ``target`` connected to voxel ``pc``, or None."""
    from scipy import ndimage

    lab, _ = ndimage.label(free)
    comp = lab == lab[pc]
    idx = np.argwhere(comp)
    if idx.size == 0:
        return None
    c = idx * h
    return c[np.argmin(((c - target) ** 2).sum(axis=1))].astype(float)


def _walk(path: np.ndarray, dist: float, n: int) -> np.ndarray:
    """Points at arc lengths ``dist * j / n``, j = 1..n, along a polyline, shape (n, 3)."""
    return points_at(path, dist * np.arange(1, n + 1) / n)


# ---------------------------------------------------------------------------------------------
# hard invariant: separation over whole segments, height over the surface, ceiling


def _enforce(start: np.ndarray, lead: np.ndarray, planned: np.ndarray, terrain, cfg) -> np.ndarray:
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
    if _admissible_all(allp, terrain, cfg):
        return planned
    out = np.empty_like(planned)
    prev = start[1:].copy()
    prev_lead = start[0]
    for k in range(n):
        for i in range(m):
            # the leader and the followers already moved at sample k (their actual moves), the
            # later followers holding where they are (so that holding stays admissible for them)
            frm = np.vstack([prev_lead[None], prev[:i], prev[i + 1:]])
            to = np.vstack([lead[k][None], out[:i, k], prev[i + 1:]])
            out[i, k] = _choose(prev[i], planned[i, k], frm, to, terrain, cfg)
        prev = out[:, k].copy()
        prev_lead = lead[k]
    return out


def _admissible_all(allp: np.ndarray, terrain, cfg) -> bool:
    """Every UAV's samples (u, n + 1, 3), the first being the cycle's start, admissible: every
    segment over the surface within ``min_agl_m`` and the ceiling (:func:`_segments_ok`), and
    apart from the others over whole segments (closest approach of linear moves)."""
    from fm2plan._kernels.checks import admissible_all

    if allp.shape[1] < 2:                  # one sample each: the points themselves
        p = allp[:, 0]
        d = np.linalg.norm(p[:, None] - p[None], axis=2)[np.triu_indices(p.shape[0], 1)]
        return all(_segments_ok(allp[a], terrain, cfg) for a in range(allp.shape[0])) and \
            bool(np.all(d >= cfg.sep))
    k = _checks(terrain, cfg)
    return bool(admissible_all(np.ascontiguousarray(allp, dtype=np.float64), k.surface, k.obst,
                               k.has_obst, k.forb, k.has_forb, *k.scalars, float(cfg.sep)))


def _choose(prev, target, frm, to, terrain, cfg) -> np.ndarray:
    """First admissible move of one follower for one sample (see :func:`formation` Notes 6)."""
    step = cfg.reach
    d = target - prev
    n = float(np.linalg.norm(d))
    first = prev + d * (step / n) if n > step else target.copy()
    climbed = first.copy()    # climbed to min_agl_m, within the step (horizontal part shortened)
    climbed[2] = max(first[2], float(terrain.bounds_at(first[0], first[1])[1]) + cfg.min_agl + 1e-6)
    dz = climbed[2] - prev[2]
    if abs(dz) < step:
        dxy = climbed[:2] - prev[:2]
        nxy = float(np.hypot(dxy[0], dxy[1]))
        room = math.sqrt(step * step - dz * dz)
        if nxy > room:
            climbed[:2] = prev[:2] + dxy * (room / nxy)
    cands = np.vstack([first[None], climbed[None]])
    ok = _admissible(cands, prev, frm, to, terrain, cfg)
    if ok[0]:
        return first
    if ok[1]:
        return climbed
    rest = np.vstack([prev[None], prev[None] + step * _ESCAPE])
    ok = _admissible(rest, prev, frm, to, terrain, cfg)
    if not ok.any():
        raise InfeasibleError(f"a follower near ({prev[0]:.0f}, {prev[1]:.0f}, {prev[2]:.0f}) m "
                              "has no move keeping min_separation_m and min_agl_m", "formation")
    good = rest[ok]
    return good[np.argmin(((good - target) ** 2).sum(axis=1))]


def _admissible(c: np.ndarray, prev: np.ndarray, frm: np.ndarray, to: np.ndarray, terrain,
                cfg) -> np.ndarray:
    """Moves ``prev -> c[j]`` that keep the surface, the ceiling and the separation from UAVs
    moving ``frm -> to`` over the same interval, shape (nc,) bool."""
    f = np.linspace(0.0, 1.0, 5)
    seg = prev[None, None, :] + f[None, :, None] * (c[:, None, :] - prev[None, None, :])
    lo, hi = terrain.bounds_at(seg[..., 0], seg[..., 1])                     # (nc, 5)
    d = closest_approach(prev[None, None, :], c[:, None, :], frm[None], to[None]).min(axis=1)
    ok = (((seg[..., 2] - hi).min(axis=1) >= cfg.min_agl)
          & ((seg[..., 2] - lo).max(axis=1) <= cfg.ceiling) & (d >= cfg.sep))
    if cfg.forbidden is not None:
        ok &= ~_in_forbidden(seg, terrain, cfg).any(axis=1)
    if cfg.obst is not None:
        ok &= ~(seg[..., 2] <= _obstacle_at(seg, terrain, cfg)).any(axis=1)
    return ok


def _obstacle_at(pts: np.ndarray, terrain, cfg) -> np.ndarray:
    """Obstacle top (with clearance) at points (..., >= 2): their nearest cell's, -inf where none."""
    return cfg.obst[terrain.grid.nearest_ij(pts[..., 0], pts[..., 1])]


def _in_forbidden(pts: np.ndarray, terrain, cfg) -> np.ndarray:
    """True where points (..., >= 2) lie in a forbidden cell (their nearest cell, halves up)."""
    return cfg.forbidden[terrain.grid.nearest_ij(pts[..., 0], pts[..., 1])]


# ---------------------------------------------------------------------------------------------
# fixed-wing followers: the leader's track, offset


def _fixed_wing_followers(lead, off, terrain, cfg):
    """Fixed-wing followers on the leader's track offset by their slot, (m + 1, K, 3) and errors.

    ``back`` metres behind the leader along its track (the track extended straight before its
    start), ``right`` across it times an attenuation that keeps the offset curve's speed within
    the band ``[min_speed, max_speed]`` of the leader's in turns, ``up`` above; altitude as the
    slots' (:func:`_slot_z`), slopes limited like the leader's. The geometry must then keep the
    hard invariant as it is: a fixed-wing cannot hold or step aside.
    """
    env = cfg.env
    m = off.shape[0]
    K = lead.shape[0]
    s_lead = arc_length(lead[:, :2])
    # the track extended straight before its start (followers start behind the leader)
    ext = float(np.abs(off[:, 0]).max()) + cfg.h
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
    delta = _band(env)
    win = max(3, int(round(2.0 * float(np.abs(off[:, 1]).max() + cfg.sep) / cfg.h)))
    k_env = _running_max(np.abs(kappa), 2 * win)
    lead_agl = lead[:, 2] - terrain.height_at(lead[:, 0], lead[:, 1])
    pos = np.empty((m + 1, K, 3))
    pos[0] = lead
    for i in range(m):
        b, r, u = off[i]
        sq = s_lead - b
        base = np.column_stack([np.interp(sq, s_track, track[:, a]) for a in range(2)])
        hd = np.column_stack([np.interp(sq, s_track, heading[:, a]) for a in range(2)])
        kk = np.interp(sq, s_track, k_env)
        att = np.ones(K) if r == 0 else np.minimum(1.0, delta / np.maximum(kk * abs(r), 1e-12))
        att = _gaussian(att, 0.5 * win)
        lat = r * att
        xy = base + lat[:, None] * np.column_stack([hd[:, 1], -hd[:, 0]])
        rigid = np.interp(sq, s_lead, lead[:, 2]) + u
        z = _slot_z(xy[:, 0], xy[:, 1], rigid, np.interp(sq, s_lead, lead_agl) + u, terrain, cfg)
        pos[1 + i] = _limit_slope(np.column_stack([xy, z]), cfg)
    if not _admissible_all(pos, terrain, cfg):
        q = pos.reshape(-1, 3)
        agl = q[:, 2] - terrain.height_at(q[:, 0], q[:, 1])
        if agl.max() > cfg.ceiling:
            raise InfeasibleError(f"fixed-wing formation: a follower on the leader's offset track "
                                  f"would fly {agl.max():.0f} m over the surface, above the "
                                  f"ceiling ({cfg.ceiling:g} m)", "airspace.ceiling_agl_m")
        tracks = [Track(uav=str(a), t=np.arange(K, dtype=float), xyz=pos[a], agl=np.zeros(K),
                        rel_speed=np.zeros(K), speed_mps=np.zeros(K), vz_mps=np.zeros(K))
                  for a in range(m + 1)]
        raise InfeasibleError(f"fixed-wing formation: flying the leader's track offset by the "
                              f"shape, two UAVs come {min_pairwise_distance(tracks):.1f} m apart "
                              f"in the turns (min_separation_m {cfg.sep:g}); use a line "
                              "formation, a larger spacing_m, or wider lanes", "formation")
    rigid = _slots(lead, _headings(lead, cfg.n_sub), np.ones((m, K)), off, terrain, cfg)
    return pos, np.linalg.norm(pos[1:] - rigid, axis=2)


def _running_max(a: np.ndarray, win: int) -> np.ndarray:
    from scipy.ndimage import maximum_filter1d

    return maximum_filter1d(a, size=2 * win + 1, mode="nearest")


def _gaussian(a: np.ndarray, sigma: float) -> np.ndarray:
    from scipy.ndimage import gaussian_filter1d

    return gaussian_filter1d(a, sigma, mode="nearest")


def _moving_average(a: np.ndarray, win: int) -> np.ndarray:
    from scipy.ndimage import uniform_filter1d

    return uniform_filter1d(a, size=2 * win + 1, mode="nearest")


# ---------------------------------------------------------------------------------------------
# output


def _result(t: np.ndarray, pos: np.ndarray, slot_err: np.ndarray, terrain, cfg) -> Formation:
    """Tracks with AGL, gray level and planned speeds; measured minimum separation."""
    u, n, _ = pos.shape
    q = pos.reshape(-1, 3)
    agl = (q[:, 2] - terrain.height_at(q[:, 0], q[:, 1])).reshape(u, n)
    dist = _clearance(terrain, q, cfg, cfg.sat).reshape(u, n)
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
    tracks = [Track(uav=names[a], t=t.copy(), xyz=pos[a].copy(), agl=agl[a].copy(),
                    rel_speed=rel[a].copy(), speed_mps=np.linalg.norm(vel[a], axis=1),
                    vz_mps=vel[a, :, 2].copy()) for a in range(u)]
    min_sep = min_pairwise_distance(tracks) if u > 1 else float("nan")
    log.info("formation: %d UAVs, %d samples (%.1f s), min separation %.1f m, min AGL %.1f m",
             u, n, float(t[-1]), min_sep, float(agl.min()))
    return Formation(tracks=tracks, min_separation_m=min_sep,
                     slot_error_m={names[1 + i]: slot_err[i].copy() for i in range(u - 1)})
