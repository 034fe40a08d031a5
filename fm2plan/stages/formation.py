"""Formation: followers planned cycle by cycle with FM², a deformable shape and mutual repulsion.

Paper §3.2 (Figs 14–16, 19–23). The leader flies the smoothed path of the ``smooth`` stage;
every ``cycle_s`` seconds each follower gets a partial goal (the leader's position plus its
offset in the leader's frame, shrunk toward the leader where the gray level ``W`` is low) and a
partial path: FM² (``W`` then ``D``) in a local 3D window around it, in which the terrain and
the *other* UAVs are obstacles. All tracks share one time base.

Cost: with the demo's 5 s cycle and the default window (95 m half-width, 19 × 19 cells of 15 m,
about 8–12 levels of 15 m), the Mount Washington demo's 82.7 km leader path takes about 3 s
(``benchmarks/bench_formation.py``: 30 km over synthetic hills in about 1 s; MH370's 5430 km
with 60 s cycles about 16 s).

This module imports numpy at import time only; :mod:`fm2plan.fm2` (numba kernels) loads on the
first call with followers.

Tuning constants (documented choices)
-------------------------------------
``CATCH_UP``
    A follower may fly up to ``CATCH_UP * max_speed_mps`` (1.5×) to catch up after a
    deformation or a turn; the leader never exceeds ``max_speed_mps``.
``LEADER_W_FLOOR``
    The leader flies at ``max_speed_mps * max(LEADER_W_FLOOR, c / c_ref)`` (0.3), with ``c`` its
    clearance to ``terrain + min_agl_m`` and ``c_ref = min(saturation_m, height_agl_m -
    min_agl_m)``: full speed at its nominal height or where the gray level saturates, slower
    closer to the terrain, never stalling.
``SEP_MARGIN``
    The shape never shrinks below ``s_min = SEP_MARGIN * min_separation_m / d_min`` (1.25), where
    ``d_min`` is the smallest distance between two UAVs of the undeformed shape (leader included).
``W_GOAL``
    A shrunk subgoal is accepted once its terrain gray level is at least ``W_GOAL`` (0.2).
``RELATIVE_W``
    The subgoal's gray level is taken relative to the leader's own (True): a shape flying
    along a uniform slope or low over the ground with its leader does not shrink; one whose
    subgoal is closer to the terrain than the leader (valley walls, the uphill side) does.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
import math

import numpy as np

from fm2plan.errors import InfeasibleError, InputError
from fm2plan.gridops import footprint_max, nearest
from fm2plan.metrics import min_pairwise_distance, path_length
from fm2plan.model import Formation, Path3D, Track
from fm2plan.terrain import Terrain

log = logging.getLogger(__name__)

__all__ = ["formation", "default_window_m"]

CATCH_UP = 1.5
LEADER_W_FLOOR = 0.3
SEP_MARGIN = 1.25
W_GOAL = 0.2
RELATIVE_W = True
_S_STEP = 0.05
_W_METHOD = "edt"        # first potential of the windows: "edt" (exact) or "fmm" (fm2)
_SHORTCUT = True         # skip the FMMs when the straight segment lies where W = 1 (exact)
_SAMPLE_CELLS = 0.5      # a UAV moves at most this many cells between two samples
_ESCAPE = np.array([(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)
                    if (a, b, c) != (0, 0, 0)], dtype=float)
_ESCAPE /= np.linalg.norm(_ESCAPE, axis=1)[:, None]


# ---------------------------------------------------------------------------------------------
# public API


def default_window_m(*, max_speed_mps: float, cycle_s: float, min_separation_m: float,
                     cell_m: float) -> float:
    """Default half-width of the local FM² window, metres.

    ``0.5 * CATCH_UP * max_speed_mps * cycle_s + min_separation_m``, at least 4 cells: the
    window is centred between the UAV and its subgoal, so it holds a full cycle's flight at the
    catch-up speed plus room for the other UAVs' obstacle balls; :func:`formation` pads it by
    ``saturation_m`` for the gray-level ramp (demo: 0.5·18·5 + 50 = 95 m, 7 + 2 cells each side
    of the centre cell at 15 m: a 19 × 19-cell window).
    """
    w = 0.5 * CATCH_UP * max_speed_mps * cycle_s + min_separation_m
    return float(max(w, 4.0 * cell_m))


def formation(leader: Path3D, terrain: Terrain, *, offsets, max_speed_mps: float,
              min_separation_m: float, min_agl_m: float, height_agl_m: float, cycle_s: float,
              window_m: float | None, cell_z_m: float, saturation_m: float,
              progress: Callable[[float], None] | None = None) -> Formation:
    """Time-synchronised tracks of a leader and its followers flying in a deformable formation.

    Parameters
    ----------
    leader : Path3D
        The smoothed leader path, ``xyz`` shape (n, 3) float64, metres (z: altitude in the DEM's
        datum), n >= 2.
    terrain : Terrain
        Ground heights; the local windows use its grid cells in x and y.
    offsets : sequence of (back, right, up), metres
        One offset per follower in the leader's frame: ``back`` opposite the heading, ``right``
        the heading rotated −90° in the horizontal plane, ``up`` = +z. Empty: leader only.
    max_speed_mps : float, m/s
        Maximum speed of the UAVs (followers may reach ``CATCH_UP`` times it to catch up).
    min_separation_m : float, metres
        Minimum distance between any two UAVs at every common time (hard), also the radius of
        the obstacle ball each UAV is in the others' maps.
    min_agl_m : float, metres
        Minimum height above ground of every UAV at every sample (hard).
    height_agl_m : float, metres
        Nominal flight height above ground (only validated: the vertical reference is the
        leader's altitude, which the smooth stage put at about this height).
    cycle_s : float, seconds
        Replanning cycle: every cycle each follower gets a new subgoal and FM² path.
    window_m : float or None, metres
        Half-width of the local FM² window in x and y; None: :func:`default_window_m`.
    cell_z_m : float, metres
        Vertical size of the local voxels (x and y: ``terrain.grid.cell``).
    saturation_m : float, metres
        Distance at which the gray level ``W`` saturates to 1 (as in the smooth stage).
    progress : callable, optional
        Called with the fraction of cycles done (0..1), about a hundred times.

    Returns
    -------
    Formation
        ``tracks[0]`` is ``"leader"``, then ``"follower-1"``, ...; all tracks share ``t``, shape
        (n_t,), seconds, ``n_sub = ceil(CATCH_UP * max_speed_mps * cycle_s / (0.5 * h))``
        samples per cycle with ``h = min(cell, cell_z_m)`` (a UAV moves at most half a voxel
        between samples; demo: 12 per 5 s cycle). ``rel_speed`` is the gray level ``W`` at the
        UAV at that time (its distance to ``terrain + min_agl_m`` and to the other UAVs' balls of
        radius ``min_separation_m``, over ``saturation_m``, clipped to [0, 1]) and
        ``speed_mps = rel_speed * max_speed_mps``,
        the recommended speed (paper Figs 21–22); the flown speed follows from ``xyz`` and ``t``.
        ``min_separation_m`` is the measured minimum pairwise distance (nan with no follower).

    Raises
    ------
    InputError
        Malformed leader, offsets or parameters; two UAVs of the undeformed shape closer than
        ``min_separation_m``.
    InfeasibleError
        No move keeps every UAV ``min_separation_m`` apart and ``min_agl_m`` above the ground
        (the formation cannot be placed at the start, or a UAV is trapped).

    Notes
    -----
    1. Leader timing: the path is densified to half a voxel; its speed is
       ``max_speed_mps * max(LEADER_W_FLOOR, min(1, c / c_ref))`` with ``c`` the exact distance
       to the ground columns ``z <= column + min_agl_m`` (see 4) and ``c_ref =
       min(saturation_m, height_agl_m - min_agl_m)`` (the gray level ``W`` where the saturation
       is below the nominal clearance; otherwise full speed at the nominal height, not a leader
       slowed everywhere by a wide saturation); it is resampled on the common time base (and
       lifted to ``min_agl_m`` where linear resampling would dip).
    2. Heading: the horizontal direction from the leader's position one cycle before to one cycle
       after (a smoothed tangent, so zigzag turns rotate the shape gradually).
    3. Subgoal of follower i for the end of the cycle: ``L + s_i R(heading) offset_i``;
       ``s_i = clip(W(g(1)), s_min, 1)``, then decreased by 0.05 until ``W(g(s_i)) >= W_GOAL``
       (or ``s_min``), where ``W`` is the terrain gray level at the subgoal's x, y and the
       *leader's* altitude, divided by the leader's own (``RELATIVE_W``): the shape shrinks
       toward the leader near terrain (valleys, slopes) and recovers when the gray level does
       (paper Fig. 14c–d). If the scales differ and bring two subgoals (or one and the leader)
       closer than ``SEP_MARGIN * min_separation_m``, the whole shape takes the smallest scale.
       Its z is floored at ``ground + min_agl_m + f``, with
       ``f = max(cell_z_m / 2, min(saturation_m, height_agl_m - min_agl_m) / 2)``.
    4. Local map of follower i (paper §3.2 steps 1–2): voxels ``cell × cell × cell_z_m`` in a
       window of half-width ``window_m`` centred between the follower and its subgoal, padded by
       ``saturation_m``; obstacles are the voxels with centre at or below ``column + min_agl_m``
       (column: the highest bilinear ground over the cell, so FM² free space is above the
       ground the AGL invariant checks) and balls of radius ``min_separation_m`` around the
       other UAVs where they will be at the end of the cycle (the leader's known position, the
       other followers' subgoals: obstacles at the start of the cycle would sit on the subgoals
       of a line formation); a ball is shrunk to keep 1.5 voxels from the follower itself. A
       subgoal in an obstacle moves to the nearest free voxel reachable from the follower.
    5. FM² in the window: ``W`` is the saturated distance to the nearest obstacle voxel, as
       :func:`fm2plan.fm2.velocity_map` defines it, computed by an exact Euclidean distance
       transform (the paper's step 2 allows it; exact, and 10–30× cheaper than a first FMM wave
       on these windows); ``D`` is :func:`~fm2plan.fm2.arrival_map` (Fast Marching) from the
       subgoal, stopped at the follower and kept to the slab of voxels within one level of the
       follower's and the subgoal's altitudes, so the path does not bulge up toward the faster
       air every cycle (the whole window if the slab is blocked; holding if that is too); the
       path is :func:`~fm2plan.fm2.geodesic`. The follower flies along it at
       ``min(length / cycle_s, CATCH_UP * max_speed_mps)``. Shortcut: when the straight
       segment to the subgoal keeps ``saturation_m`` from the terrain obstacle and from the
       other UAVs' balls, ``W = 1`` along it and ``W <= 1`` everywhere, so it *is* the
       minimum-time FM² path and the marches are skipped (most cycles in open terrain).
    6. Start: the followers start on their subgoals for the leader's first point (else on the
       uniformly shrunk or the undeformed shape, else one by one lifted by whole voxels until
       clear of the UAVs already placed).
    7. Hard invariant, checked at every sample of the cycle: pairwise distance >=
       ``min_separation_m`` and AGL >= ``min_agl_m``. If the planned cycle violates it, the
       samples are replayed one by one; at each one the followers (in order) take the first
       admissible move (AGL, and separation from the leader, from the followers that moved at
       this sample and from the later followers where they still are, so that holding stays
       admissible for them) of: the planned point (shortened to the speed cap), the same point
       climbed to ``min_agl_m`` (its horizontal part shortened to keep the speed cap), or, of
       holding and 26 escape steps, the one nearest the planned point. No admissible move
       raises InfeasibleError.

    References
    ----------
    .. [1] J. A. Sethian, "A fast marching level set method for monotonically advancing fronts",
       PNAS 93(4), 1591–1595, 1996.
    .. [2] Fast Marching Techniques for Teaming UAV's Applications in Complex Terrain (the
       paper, ``/work/shared/paper.md``), §3.2.
    """
    cfg = _Config.make(terrain, max_speed_mps=max_speed_mps, min_separation_m=min_separation_m,
                       min_agl_m=min_agl_m, height_agl_m=height_agl_m, cycle_s=cycle_s,
                       window_m=window_m, cell_z_m=cell_z_m, saturation_m=saturation_m)
    off = _offsets(offsets, min_separation_m)
    pts = _leader_points(leader)
    # ground columns only where the formation can fly: cost scales with the mission, not the map
    reach = (float(np.linalg.norm(off, axis=1).max()) if off.size else 0.0) + 2.0 * cfg.window \
        + cfg.sat + cfg.vcap * cfg.cycle
    cfg.hcol = _column_heights(terrain, pts[:, :2], reach)
    t, lead = _leader_schedule(pts, terrain, cfg)
    m = off.shape[0]
    if m == 0:
        pos = lead[None]
        return _result(t, pos, terrain, cfg)
    head = _headings(lead, cfg.n_sub)
    s_min = _s_min(off, min_separation_m)
    pos = np.empty((m + 1, t.shape[0], 3))
    pos[0] = lead
    pos[1:, 0] = _initial(lead[0], head[0], off, s_min, terrain, cfg)
    n_cycles = (t.shape[0] - 1) // cfg.n_sub
    every = max(1, n_cycles // 100)
    for c in range(n_cycles):
        if progress is not None and c % every == 0:
            progress(c / n_cycles)
        k0 = c * cfg.n_sub
        k1 = k0 + cfg.n_sub
        goals, _ = _subgoals(lead[k1], head[k1], off, s_min, terrain, cfg)
        planned = np.empty((m, cfg.n_sub, 3))
        for i in range(m):
            others = np.vstack([lead[k1][None], np.delete(goals, i, axis=0)])
            planned[i] = _plan_cycle(pos[1 + i, k0], goals[i], others, terrain, cfg)
        pos[1:, k0 + 1:k1 + 1] = _enforce(pos[:, k0], lead[k0 + 1:k1 + 1], planned, terrain, cfg)
    return _result(t, pos, terrain, cfg)


# ---------------------------------------------------------------------------------------------
# configuration and validation


class _Config:
    """Validated scalars and derived sizes (plain attributes)."""

    @classmethod
    def make(cls, terrain, *, max_speed_mps, min_separation_m, min_agl_m, height_agl_m, cycle_s,
             window_m, cell_z_m, saturation_m) -> "_Config":
        if not isinstance(terrain, Terrain):
            raise InputError("terrain must be a fm2plan.terrain.Terrain", "formation")
        vals = dict(max_speed_mps=max_speed_mps, min_separation_m=min_separation_m,
                    min_agl_m=min_agl_m, height_agl_m=height_agl_m, cycle_s=cycle_s,
                    cell_z_m=cell_z_m, saturation_m=saturation_m)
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
        self.vmax = float(max_speed_mps)
        self.vcap = CATCH_UP * self.vmax
        self.sep = float(min_separation_m)
        self.min_agl = float(min_agl_m)
        self.height_agl = float(height_agl_m)
        self.cycle = float(cycle_s)
        self.cell = float(terrain.grid.cell)
        self.cz = float(cell_z_m)
        self.sat = float(saturation_m)
        if window_m is None:
            window_m = default_window_m(max_speed_mps=self.vmax, cycle_s=self.cycle,
                                        min_separation_m=self.sep, cell_m=self.cell)
        try:
            w = float(window_m)
        except (TypeError, ValueError):
            w = float("nan")
        if not (math.isfinite(w) and w >= 2.0 * self.cell):
            raise InputError(f"window_m must be >= two cells ({2 * self.cell:g} m), got "
                             f"{window_m!r}", "formation")
        self.window = w
        h = _SAMPLE_CELLS * min(self.cell, self.cz)
        self.n_sub = max(1, math.ceil(self.vcap * self.cycle / h))
        self.dt = self.cycle / self.n_sub
        # Separation is checked at the samples; between two samples two UAVs moving straight at
        # most r = 2 vcap dt relative to each other come closer by at most r^2 / (8 sep): the
        # samples keep that much more, so the separation holds at every instant, not only at
        # the samples (metrics.min_pairwise_distance measures it continuously).
        self.sep_check = self.sep + (2.0 * self.vcap * self.dt) ** 2 / (8.0 * self.sep)
        # subgoals and climbs stay this far above the ground: half-way between min_agl_m and
        # height_agl_m (at most half the saturation, at least half a voxel)
        half = 0.5 * min(self.sat, self.height_agl - self.min_agl)
        self.z_floor = self.min_agl + max(0.5 * self.cz, half)
        self.hcol = None     # set by formation() for the area it flies over (_column_heights)
        return self


def _column_heights(terrain: Terrain, xy: np.ndarray, reach_m: float) -> np.ndarray:
    """Highest bilinear ground over each cell's square near a path, shape of ``terrain.height``.

    Within ``reach_m`` (plus two cells) of the bounding box of ``xy`` the value is
    :func:`fm2plan.gridops.footprint_max`: a point clear of these columns is above the ground
    :meth:`Terrain.height_at` gives (the one the AGL invariant checks). Farther away, where no UAV
    of the formation can be, it is the cell-centre height (one copy, no arithmetic), so a large
    DEM around a small mission costs little.
    """
    g = terrain.grid
    H = terrain.height
    out = np.array(H, dtype=np.float64, copy=True)
    fi, fj = g.xy_to_ij(xy[:, 0], xy[:, 1])
    r = math.ceil(reach_m / g.cell) + 2
    i0 = max(int(math.floor(float(fi.min()))) - r, 0)
    i1 = min(int(math.ceil(float(fi.max()))) + r + 1, g.nx)
    j0 = max(int(math.floor(float(fj.min()))) - r, 0)
    j1 = min(int(math.ceil(float(fj.max()))) + r + 1, g.ny)
    if i0 < i1 and j0 < j1:
        out[i0:i1, j0:j1] = footprint_max(H, i0, i1, j0, j1)
    return out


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
# geometry: clearance, leader timing, heading, subgoals


def _clearance(terrain: Terrain, pts: np.ndarray, cfg, radius: float) -> np.ndarray:
    """Distance from points to the obstacle ``z <= ground + min_agl``, capped at ``radius``.

    The ground is taken as voxel columns (one per grid cell, top at ``cfg.hcol`` + ``min_agl``)
    within ``radius`` of the point, plus the bilinear ground right below the point.

    Parameters
    ----------
    pts : ndarray, shape (n, 3), metres

    Returns
    -------
    ndarray, shape (n,), metres in [0, radius]; 0 inside the obstacle.
    """
    g = terrain.grid
    H = cfg.hcol
    min_agl = cfg.min_agl
    nx, ny = H.shape
    r = max(1, math.ceil(radius / g.cell))
    di, dj = np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1), indexing="ij")
    di = di.ravel()
    dj = dj.ravel()
    out = np.empty(pts.shape[0])
    half = 0.5 * g.cell
    for a in range(0, pts.shape[0], 8192):
        p = pts[a:a + 8192]
        fi, fj = g.xy_to_ij(p[:, 0], p[:, 1])
        ii = np.clip(nearest(fi).astype(np.intp)[:, None] + di, 0, nx - 1)
        jj = np.clip(nearest(fj).astype(np.intp)[:, None] + dj, 0, ny - 1)
        dx = np.maximum(np.abs(p[:, 0:1] - (g.x0 + ii * g.cell)) - half, 0.0)
        dy = np.maximum(np.abs(p[:, 1:2] - (g.y0 + jj * g.cell)) - half, 0.0)
        dz = np.maximum(p[:, 2:3] - (H[ii, jj] + min_agl), 0.0)
        d = np.sqrt(dx * dx + dy * dy + dz * dz).min(axis=1)
        dv = np.maximum(p[:, 2] - terrain.height_at(p[:, 0], p[:, 1]) - min_agl, 0.0)
        out[a:a + 8192] = np.minimum(np.minimum(d, dv), radius)
    return out


def _w_terrain(terrain, pts, cfg) -> np.ndarray:
    return _clearance(terrain, pts, cfg, cfg.sat) / cfg.sat


def _leader_schedule(pts: np.ndarray, terrain: Terrain, cfg) -> tuple[np.ndarray, np.ndarray]:
    """Common time base and the leader's positions on it.

    Returns
    -------
    t : ndarray, shape (n_cycles * n_sub + 1,), seconds
    lead : ndarray, shape (n_t, 3), metres
    """
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    n_in = np.maximum(1, np.ceil(seg / (0.5 * min(cfg.cell, cfg.cz))).astype(int))
    fr = [np.arange(k) / k for k in n_in]
    dense = np.vstack([pts[i] + f[:, None] * (pts[i + 1] - pts[i]) for i, f in enumerate(fr)]
                      + [pts[-1:]])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(dense, axis=0), axis=1))])
    ref = min(cfg.sat, cfg.height_agl - cfg.min_agl)
    v = cfg.vmax * np.maximum(LEADER_W_FLOOR, _clearance(terrain, dense, cfg, ref) / ref)
    ds = np.diff(s)
    tt = np.concatenate([[0.0], np.cumsum(ds * 0.5 * (1.0 / v[:-1] + 1.0 / v[1:]))])
    n_cycles = max(1, math.ceil(tt[-1] / cfg.cycle - 1e-9))
    t = np.arange(n_cycles * cfg.n_sub + 1) * cfg.dt
    sk = np.interp(t, tt, s)
    lead = np.column_stack([np.interp(sk, s, dense[:, a]) for a in range(3)])
    floor = terrain.height_at(lead[:, 0], lead[:, 1]) + cfg.min_agl
    low = lead[:, 2] < floor
    if low.any():
        log.warning("formation: leader lifted to min_agl_m at %d of %d samples (max %.2f m)",
                    int(low.sum()), low.size, float((floor - lead[:, 2]).max()))
        lead[low, 2] = floor[low] + 1e-6
    return t, lead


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


def _subgoals(L: np.ndarray, head: np.ndarray, off: np.ndarray, s_min: float, terrain, cfg):
    """Deformed subgoals of all followers for a leader position; returns (goals (m,3), s (m,))."""
    d = _frame(off, head)
    m = off.shape[0]
    scales = np.arange(1.0, s_min - 1e-9, -_S_STEP)
    if scales.size == 0 or scales[-1] > s_min + 1e-9:
        scales = np.append(scales, s_min)
    cand = L[None, None, :] + scales[None, :, None] * d[:, None, :]       # (m, ns, 3)
    cand = _clip_to_grid(cand.reshape(-1, 3), terrain).reshape(m, scales.size, 3)
    # Terrain following, bounded: a subgoal keeps the leader's height above its own ground (plus
    # the shape's up offset), since each UAV's sensor footprint depends on its own height above
    # ground, but strays at most height_agl_m from the rigid shape's altitude; where the ground
    # rises more than that (a valley wall) the gray level there is low and the shape shrinks.
    lead_agl = float(L[2] - terrain.height_at(L[0:1], L[1:2])[0])
    ground = terrain.height_at(cand[..., 0], cand[..., 1])                # (m, ns)
    rigid = cand[..., 2]
    follow = ground + lead_agl + scales[None, :] * d[:, None, 2]
    cand[..., 2] = rigid + np.clip(follow - rigid, -cfg.height_agl, cfg.height_agl)
    ev = np.vstack([L[None], cand.reshape(-1, 3)])   # gray level at the subgoals
    w_all = _w_terrain(terrain, ev, cfg)
    if RELATIVE_W:                          # ... relative to the leader's own gray level
        w_ref = max(float(w_all[0]), 1e-3)
        w = np.minimum(w_all[1:] / w_ref, 1.0).reshape(m, scales.size)
    else:
        w = w_all[1:].reshape(m, scales.size)
    s0 = np.clip(w[:, 0], s_min, 1.0)
    s = np.full(m, s_min)
    choice = np.full(m, scales.size - 1)
    for i in range(m):
        ok = np.nonzero((scales <= s0[i] + 1e-9) & (w[i] >= W_GOAL))[0]
        if ok.size:
            choice[i] = ok[0]
            s[i] = scales[ok[0]]
    goals = _lift(cand[np.arange(m), choice], cand[np.arange(m), choice, 2], terrain, cfg)
    if m > 1 and s.min() < s.max() and _closest(L, goals) < SEP_MARGIN * cfg.sep:
        # per-follower scales brought two subgoals together (a line: the second follower
        # shrunk onto the first): shrink the whole shape by the smallest scale instead
        s[:] = s.min()
        k = int(np.argmin(np.abs(scales - s[0])))
        goals = _lift(cand[:, k], cand[:, k, 2], terrain, cfg)
    return goals, s


def _lift(goals: np.ndarray, z: np.ndarray, terrain, cfg) -> np.ndarray:
    g = goals.copy()
    g[:, 2] = np.maximum(z, terrain.height_at(g[:, 0], g[:, 1]) + cfg.z_floor)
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


def _initial(L, head, off, s_min, terrain, cfg) -> np.ndarray:
    """Followers' start positions: the deformed shape around the leader's first point."""
    goals, s = _subgoals(L, head, off, s_min, terrain, cfg)
    for attempt in (goals, _uniform(L, head, off, float(s.min()), terrain, cfg),
                    _uniform(L, head, off, 1.0, terrain, cfg)):
        allp = np.vstack([L[None], attempt])
        d = np.linalg.norm(allp[:, None] - allp[None], axis=2)[np.triu_indices(allp.shape[0], 1)]
        agl = attempt[:, 2] - terrain.height_at(attempt[:, 0], attempt[:, 1])
        if d.min() >= cfg.sep_check and agl.min() >= cfg.min_agl:
            return attempt
    # last resort: one follower after the other, each on the undeformed shape lifted by whole
    # voxels until it keeps min_separation_m from the UAVs already placed
    placed = [L]
    lifts = np.arange(0.0, 4.0 * cfg.sep + cfg.cz, cfg.cz)
    for g in _uniform(L, head, off, 1.0, terrain, cfg):
        cands = np.repeat(g[None], lifts.size, axis=0)
        cands[:, 2] += lifts
        ok = _admissible(cands, np.array(placed), terrain, cfg)
        if not ok.any():
            raise InfeasibleError("cannot place the formation at the start of the leader path "
                                  "with min_separation_m and min_agl_m", "formation")
        placed.append(cands[int(np.argmax(ok))])
    return np.array(placed[1:])


def _uniform(L, head, off, s, terrain, cfg) -> np.ndarray:
    g = _clip_to_grid(L[None] + s * _frame(off, head), terrain)
    g[:, 2] = np.maximum(g[:, 2], terrain.height_at(g[:, 0], g[:, 1]) + cfg.z_floor)
    return g


# ---------------------------------------------------------------------------------------------
# one follower, one cycle: local map, FM², walk along the geodesic


def _plan_cycle(p: np.ndarray, goal: np.ndarray, others: np.ndarray, terrain, cfg) -> np.ndarray:
    """Planned positions of one follower at the cycle's samples, shape (n_sub, 3)."""
    from fm2plan import fm2

    g = terrain.grid
    H = cfg.hcol
    goal = goal.copy()
    # keep p and the goal inside the window (the goal becomes an intermediate goal)
    reach = 2.0 * (cfg.window - 2.0 * cfg.cell)
    dh = goal[:2] - p[:2]
    dist_h = float(np.hypot(dh[0], dh[1]))
    if dist_h > reach:
        goal = p + (goal - p) * (reach / dist_h)
    if _SHORTCUT and _open_segment(p, goal, others, terrain, cfg):
        dist = min(cfg.vcap * cfg.cycle, float(np.linalg.norm(goal - p)))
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
    return _walk(path, min(cfg.vcap * cfg.cycle, path_length(path)), cfg.n_sub)


def _velocity(free: np.ndarray, h: np.ndarray, sat: float) -> np.ndarray:
    """First FM² potential ``W`` of a window: saturated distance to the nearest obstacle voxel.

    ``_W_METHOD == "edt"``: the exact Euclidean distance between voxel centres
    (:func:`scipy.ndimage.distance_transform_edt`, anisotropic sampling); ``"fmm"``:
    :func:`fm2plan.fm2.velocity_map` (the first Fast Marching wave). Same quantity and
    convention (0 on obstacles, ``min(d / sat, 1)`` elsewhere); the paper (§3.2 step 2) allows
    either. The EDT is exact where the FMM approximates it, and 10–30 times cheaper on these
    small windows.
    """
    if _W_METHOD == "fmm" or free.all():
        from fm2plan import fm2

        return fm2.velocity_map(free, spacing=h, saturation_m=sat)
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
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    q = dist * np.arange(1, n + 1) / n
    return np.column_stack([np.interp(q, s, path[:, a]) for a in range(3)])


# ---------------------------------------------------------------------------------------------
# hard invariant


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
    allp = np.concatenate([lead[None], planned], axis=0)            # (m+1, n, 3)
    if _admissible_all(allp, terrain, cfg):
        return planned
    out = np.empty_like(planned)
    prev = start[1:].copy()
    step = cfg.vcap * cfg.dt
    for k in range(n):
        for i in range(m):
            # the leader and the followers already moved at sample k, and the later followers
            # where they are now (so that holding stays admissible for them)
            fixed = np.vstack([lead[k][None], out[:i, k], prev[i + 1:]])
            out[i, k] = _choose(prev[i], planned[i, k], fixed, step, terrain, cfg)
        prev = out[:, k].copy()
    return out


def _admissible_all(allp: np.ndarray, terrain, cfg) -> bool:
    q = allp.reshape(-1, 3)
    agl = q[:, 2] - terrain.height_at(q[:, 0], q[:, 1])
    if agl.min() < cfg.min_agl:
        return False
    u = allp.shape[0]
    for a in range(u):
        for b in range(a + 1, u):
            if np.min(np.sum((allp[a] - allp[b]) ** 2, axis=1)) < cfg.sep_check ** 2:
                return False
    return True


def _choose(prev, target, fixed, step, terrain, cfg) -> np.ndarray:
    """First admissible move of one follower for one sample (see :func:`formation` Notes 7)."""
    d = target - prev
    n = float(np.linalg.norm(d))
    first = prev + d * (step / n) if n > step else target.copy()
    climbed = first.copy()    # climbed to min_agl_m, within the step (horizontal part shortened)
    climbed[2] = max(first[2], float(terrain.height_at(first[0], first[1])) + cfg.min_agl + 1e-6)
    dz = climbed[2] - prev[2]
    if abs(dz) < step:
        dxy = climbed[:2] - prev[:2]
        nxy = float(np.hypot(dxy[0], dxy[1]))
        room = math.sqrt(step * step - dz * dz)
        if nxy > room:
            climbed[:2] = prev[:2] + dxy * (room / nxy)
    cands = np.vstack([first[None], climbed[None]])
    ok = _admissible(cands, fixed, terrain, cfg)
    if ok[0]:
        return first
    if ok[1]:
        return climbed
    rest = np.vstack([prev[None], prev[None] + step * _ESCAPE])
    ok = _admissible(rest, fixed, terrain, cfg)
    if not ok.any():
        raise InfeasibleError(f"a follower near ({prev[0]:.0f}, {prev[1]:.0f}, {prev[2]:.0f}) m "
                              "has no move keeping min_separation_m and min_agl_m", "formation")
    good = rest[ok]
    return good[np.argmin(((good - target) ** 2).sum(axis=1))]


def _admissible(c: np.ndarray, fixed: np.ndarray, terrain, cfg) -> np.ndarray:
    agl = c[:, 2] - terrain.height_at(c[:, 0], c[:, 1])
    d2 = ((c[:, None, :] - fixed[None, :, :]) ** 2).sum(axis=2).min(axis=1)
    return (agl >= cfg.min_agl) & (d2 >= cfg.sep_check ** 2)


# ---------------------------------------------------------------------------------------------
# output


def _result(t: np.ndarray, pos: np.ndarray, terrain, cfg) -> Formation:
    """Tracks with AGL, gray level and recommended speed; measured minimum separation."""
    u, n, _ = pos.shape
    q = pos.reshape(-1, 3)
    agl = (q[:, 2] - terrain.height_at(q[:, 0], q[:, 1])).reshape(u, n)
    dist = _clearance(terrain, q, cfg, cfg.sat).reshape(u, n)
    min_sep = float("nan")
    if u > 1:
        pair = np.full((u, n), np.inf)
        for a in range(u):
            for b in range(a + 1, u):
                dab = np.linalg.norm(pos[a] - pos[b], axis=1)
                pair[a] = np.minimum(pair[a], dab)
                pair[b] = np.minimum(pair[b], dab)
        dist = np.minimum(dist, np.maximum(pair - cfg.sep, 0.0))
    rel = np.clip(dist / cfg.sat, 0.0, 1.0)
    names = ["leader"] + [f"follower-{i}" for i in range(1, u)]
    tracks = [Track(uav=names[a], t=t.copy(), xyz=pos[a].copy(), agl=agl[a].copy(),
                    rel_speed=rel[a].copy(), speed_mps=rel[a] * cfg.vmax) for a in range(u)]
    if u > 1:   # at any instant, not only at the samples
        min_sep = min_pairwise_distance(tracks)
    if u > 1:
        log.info("formation: %d UAVs, %d samples (%.1f s), min separation %.1f m, min AGL %.1f m",
                 u, n, float(t[-1]), min_sep, float(agl.min()))
    return Formation(tracks=tracks, min_separation_m=min_sep)
