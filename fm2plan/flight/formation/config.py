"""Configuration of the formation stage: the validated parameters, built complete once.

:func:`configure` checks every scalar, the shape's offsets and the airspace masks, derives the
sizes of the stage (the leader's step per sample, samples per cycle, a follower's reach, the
height floor of subgoals) and the ground columns under the area the formation can fly over
(:func:`fm2plan.flight.formation.columns.column_heights`), and returns one frozen
:class:`FormationConfig` that every module of the stage reads.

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
``S_STEP``
    The candidate scales of a subgoal go from 1 down to ``s_min`` by this step (0.05).
``SAMPLE_CELLS``
    The leader moves this many voxels (the smaller of ``cell`` and ``cell_z_m``) between two
    samples (0.5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fm2plan.core.clearance import Clearance
from fm2plan.core.envelope import Envelope
from fm2plan.core.terrain import Terrain
from fm2plan.errors import InputError
from fm2plan.flight.formation.columns import CheckArgs, Columns, column_heights

__all__ = [
    "LEADER_W_FLOOR",
    "REACH",
    "SAMPLE_CELLS",
    "SEP_MARGIN",
    "S_STEP",
    "W_GOAL",
    "FormationConfig",
    "configure",
    "default_window_m",
    "leader_points",
    "min_scale",
    "shape_distances",
    "shape_offsets",
]

REACH = 1.5
LEADER_W_FLOOR = 0.3
SEP_MARGIN = 1.25
W_GOAL = 0.2
S_STEP = 0.05
SAMPLE_CELLS = 0.5


def default_window_m(
    *, cruise_speed_mps: float, cycle_s: float, min_separation_m: float, cell_m: float
) -> float:
    """Default half-width of the local FM² window, metres.

    ``0.5 * REACH * cruise_speed_mps * cycle_s + min_separation_m``, at least 4 cells: the window
    is centred between the UAV and its slot, so it holds a full cycle's flight at the reach of a
    follower plus room for the other UAVs' obstacle balls;
    :func:`fm2plan.flight.formation.formation` pads it by ``saturation_m`` for the gray-level
    ramp (demo: 0.5·1.5·12·5 + 50 = 95 m).
    """
    w = 0.5 * REACH * cruise_speed_mps * cycle_s + min_separation_m
    return float(max(w, 4.0 * cell_m))


@dataclass(frozen=True, eq=False)
class FormationConfig:
    """Validated parameters and derived sizes of one formation (metres, seconds).

    Made by :func:`configure`; never changed afterwards (a variant is a new value:
    :func:`dataclasses.replace`).

    Attributes
    ----------
    env : Envelope
        The vehicle limits.
    sep, min_agl, height_agl, ceiling : float
        ``min_separation_m``, ``min_agl_m``, ``height_agl_m`` and the ceiling over the surface
        (inf without one).
    cycle, cell, cz, sat, window : float
        ``cycle_s``, the grid cell, ``cell_z_m``, ``saturation_m`` and the FM² window's
        half-width ``window_m``.
    h : float
        The leader's step per sample (at most): ``SAMPLE_CELLS * min(cell, cz)``.
    n_sub : int
        Samples per cycle: ``ceil(cruise_speed_mps * cycle / h)``.
    reach : float
        A follower's largest move per sample: ``REACH * h``.
    z_floor : float
        Height over the surface that subgoals and climbs keep: half-way between ``min_agl`` and
        ``height_agl`` (at most half the saturation, at least half a voxel).
    offsets : ndarray, shape (m, 3), float64
        The followers' validated (back, right, up) offsets (:func:`shape_offsets`).
    lateral : bool
        Some follower flies beside the leader (a non-zero ``right`` offset).
    forbidden : ndarray (nx, ny) bool or None
        No-fly cells (None when there are none).
    obst : ndarray (nx, ny) float64 or None
        Obstacle tops with clearance (None when there are none).
    hcol : Columns, ndarray (nx, ny) or None
        Ground columns (:func:`~fm2plan.flight.formation.columns.column_heights`) under the area
        the formation can fly over; None: the cell-centre heights.
    checks : CheckArgs or None
        The check kernels' arguments made from the above.
    """

    env: Envelope
    sep: float
    min_agl: float
    height_agl: float
    ceiling: float
    cycle: float
    cell: float
    cz: float
    sat: float
    window: float
    h: float
    n_sub: int
    reach: float
    z_floor: float
    offsets: np.ndarray
    lateral: bool = False
    forbidden: np.ndarray | None = None
    obst: np.ndarray | None = None
    hcol: Columns | np.ndarray | None = None
    checks: CheckArgs | None = None
    keep_up: bool = False  # the slots keep their whole up offset as the shape shrinks
    tiling: bool = False  # the swaths tile the ground: whole slots where safe, over their own ground
    compact: bool = False  # on the transits (``hold``) the shape closes to its smallest scale
    track: bool = False  # the leader's survey heights track height_agl_m over its ground


def configure(
    terrain: Terrain,
    *,
    envelope: Envelope,
    min_separation_m: float,
    height_agl_m: float,
    cycle_s: float,
    window_m: float | None,
    cell_z_m: float,
    saturation_m: float,
    clearance: Clearance,
    offsets=(),
    path_xy: np.ndarray | None = None,
) -> FormationConfig:
    """The formation's configuration, validated and complete.

    Parameters
    ----------
    terrain : Terrain
    envelope, min_separation_m, height_agl_m, cycle_s, window_m, cell_z_m, saturation_m, \
clearance, offsets
        As :func:`fm2plan.flight.formation.formation` takes them (``clearance``: its
        ``min_agl_m``, ``ceiling_agl_m``, ``no_fly_flight`` and ``obstacle_top``).
    path_xy : ndarray, shape (n, 2), metres, optional
        The leader's path: the ground columns are made within the formation's reach of it (the
        largest offset, twice the window, the saturation and a cycle's reach). None: no columns
        (``hcol`` None, the cell-centre heights).

    Returns
    -------
    FormationConfig

    Raises
    ------
    InputError
        A parameter out of range, malformed offsets or two UAVs of the shape closer than
        ``min_separation_m``, a mask of the wrong shape.
    """
    if not isinstance(terrain, Terrain):
        raise InputError("terrain must be a fm2plan.core.terrain.Terrain", "formation")
    if not isinstance(envelope, Envelope):
        raise InputError("envelope must be a fm2plan.core.envelope.Envelope", "formation")
    if not isinstance(clearance, Clearance):
        raise InputError("clearance must be a fm2plan.core.clearance.Clearance", "formation")
    min_agl_m = clearance.min_agl_m
    forbidden, obstacle_top = clearance.no_fly_flight, clearance.obstacle_top
    vals = dict(
        min_separation_m=min_separation_m,
        min_agl_m=min_agl_m,
        height_agl_m=height_agl_m,
        cycle_s=cycle_s,
        cell_z_m=cell_z_m,
        saturation_m=saturation_m,
    )
    for k, v in vals.items():
        try:
            ok = math.isfinite(float(v)) and float(v) > 0
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise InputError(f"{k} must be a finite number > 0, got {v!r}", "formation")
    if not float(min_agl_m) < float(height_agl_m):
        raise InputError(f"min_agl_m ({min_agl_m:g}) must be < height_agl_m ({height_agl_m:g})", "formation")
    sep = float(min_separation_m)
    min_agl = float(min_agl_m)
    height_agl = float(height_agl_m)
    ceiling = math.inf if clearance.ceiling_agl_m is None else float(clearance.ceiling_agl_m)
    cycle = float(cycle_s)
    cell = float(terrain.grid.cell)
    cz = float(cell_z_m)
    sat = float(saturation_m)
    if window_m is None:
        window_m = default_window_m(
            cruise_speed_mps=envelope.cruise_speed_mps, cycle_s=cycle, min_separation_m=sep, cell_m=cell
        )
    try:
        w = float(window_m)
    except (TypeError, ValueError):
        w = float("nan")
    if not (math.isfinite(w) and w >= 2.0 * cell):
        raise InputError(f"window_m must be >= two cells ({2 * cell:g} m), got {window_m!r}", "formation")
    h = SAMPLE_CELLS * min(cell, cz)  # leader step per sample (at most)
    n_sub = max(1, math.ceil(envelope.cruise_speed_mps * cycle / h))
    reach = REACH * h  # a follower's repair move
    # subgoals and climbs stay this far above the surface: half-way between min_agl_m and
    # height_agl_m (at most half the saturation, at least half a voxel)
    half = 0.5 * min(sat, height_agl - min_agl)
    z_floor = min_agl + max(0.5 * cz, half)
    off = shape_offsets(offsets, min_separation_m)
    lateral = bool(off.size and np.any(off[:, 1] != 0.0))
    if forbidden is not None:
        forbidden = np.asarray(forbidden, dtype=bool)
        if forbidden.shape != terrain.grid.shape:
            raise InputError(
                f"forbidden mask shape {forbidden.shape} != grid {terrain.grid.shape}", "airspace.no_fly"
            )
        forbidden = forbidden if forbidden.any() else None
    obst = None
    if obstacle_top is not None:
        obstacle_top = np.asarray(obstacle_top, dtype=np.float64)
        if obstacle_top.shape != terrain.grid.shape:
            raise InputError(
                f"obstacle_top shape {obstacle_top.shape} != grid {terrain.grid.shape}", "airspace.obstacles"
            )
        obst = obstacle_top if np.isfinite(obstacle_top).any() else None
    hcol = None
    if path_xy is not None:
        # ground columns only where the formation can fly: cost scales with the mission, not
        # the map
        extent = (
            (float(np.linalg.norm(off, axis=1).max()) if off.size else 0.0) + 2.0 * w + sat + reach * n_sub
        )
        hcol = column_heights(
            terrain, path_xy, extent, forbidden=forbidden, obstacle_top=obst, min_agl_m=min_agl
        )
    checks = CheckArgs(
        terrain, hcol=hcol, obst=obst, forbidden=forbidden, min_agl=min_agl, ceiling=ceiling, cell=cell
    )
    return FormationConfig(
        env=envelope,
        sep=sep,
        min_agl=min_agl,
        height_agl=height_agl,
        ceiling=ceiling,
        cycle=cycle,
        cell=cell,
        cz=cz,
        sat=sat,
        window=w,
        h=h,
        n_sub=n_sub,
        reach=reach,
        z_floor=z_floor,
        offsets=off,
        lateral=lateral,
        forbidden=forbidden,
        obst=obst,
        hcol=hcol,
        checks=checks,
    )


def shape_offsets(offsets, sep: float) -> np.ndarray:
    """The followers' offsets as an (m, 3) float64 array (m may be 0), validated.

    Raises InputError when they are not (back, right, up) triples of finite metres, or when two
    UAVs of the undeformed shape (leader included) are closer than ``sep``.
    """
    try:
        off = np.asarray(offsets if offsets is not None else (), dtype=float)
    except (TypeError, ValueError):
        raise InputError(
            "offsets must be a sequence of (back, right, up) metres", "formation.offsets_m"
        ) from None
    if off.size == 0:
        return np.zeros((0, 3))
    if off.ndim != 2 or off.shape[1] != 3 or not np.all(np.isfinite(off)):
        raise InputError(
            f"offsets must be (back, right, up) triples, got shape {off.shape}", "formation.offsets_m"
        )
    d = shape_distances(off)
    if d.min() < sep:
        raise InputError(
            f"two UAVs of the shape are {d.min():.1f} m apart, below min_separation_m ({sep:g})",
            "formation.offsets_m",
        )
    return off


def shape_distances(off: np.ndarray) -> np.ndarray:
    """Distances between every pair of UAVs of the undeformed shape (leader at the origin)."""
    p = np.vstack([np.zeros((1, 3)), off])
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    return d[np.triu_indices(p.shape[0], 1)]


def transit_scale(off: np.ndarray, sep: float) -> float:
    """The shape's scale on a compact transit (:func:`fm2plan.flight.formation.formation`
    ``compact_transit``): its smallest, :func:`min_scale` (1 without a follower)."""
    off = np.asarray(off, float).reshape(-1, 3)
    return min_scale(off, sep) if len(off) else 1.0


def min_scale(off: np.ndarray, sep: float) -> float:
    """Smallest scale of the shape: ``s_min = min(1, SEP_MARGIN * sep / d_min)``, ``d_min`` the
    smallest distance between two UAVs of the undeformed shape."""
    return float(min(1.0, SEP_MARGIN * sep / shape_distances(off).min()))


def leader_points(leader) -> np.ndarray:
    """The leader path's points (n >= 2, 3) float64, repeated points dropped; InputError when
    malformed or of zero length."""
    xyz = getattr(leader, "xyz", None)
    try:
        p = np.asarray(xyz, dtype=float)
    except (TypeError, ValueError):
        raise InputError("leader.xyz must be an (n, 3) array", "formation") from None
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 2 or not np.all(np.isfinite(p)):
        raise InputError(f"leader.xyz must be (n >= 2, 3) finite metres, got shape {p.shape}", "formation")
    keep = np.ones(p.shape[0], bool)
    keep[1:] = np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-9
    p = p[keep]
    if p.shape[0] < 2:
        raise InputError("leader path has zero length", "formation")
    return p
