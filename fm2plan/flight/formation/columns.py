"""Ground columns of the formation stage: the terrain as one voxel column per grid cell.

A point clear of a cell's column is above every bilinear ground :meth:`Terrain.height_at` gives
over that cell, so the gray level ``W`` (:func:`clearance`) and the local FM² windows
(:mod:`fm2plan.flight.formation.multirotor`) see the ground the AGL invariant checks. No-fly cells
are walls (:data:`WALL`), obstacles raised ground. :class:`CheckArgs` holds these columns and the
surface in the form the check kernels (:mod:`fm2plan._kernels.checks`) take.
"""

from __future__ import annotations

import math

import numpy as np

from fm2plan.core.gridops import footprint_max
from fm2plan.core.terrain import Terrain

__all__ = ["WALL", "CheckArgs", "Columns", "check_args", "clearance", "column_heights", "walls"]

#: Column height of a no-fly cell, metres (an obstacle at every altitude).
WALL = 1.0e7


class Columns:
    """Column heights of the cells (:func:`column_heights`): ``win`` over the cells
    ``[i0:i0 + win.shape[0], j0:j0 + win.shape[1]]`` where the formation can fly; elsewhere the
    cell-centre height of ``base``. In both, a no-fly cell is a wall (:data:`WALL`) and an
    obstacle raised ground (its top with clearance, less ``min_agl``). Nothing map-sized is made:
    a large DEM around a small mission costs what the mission's window costs."""

    def __init__(
        self,
        win: np.ndarray,
        i0: int,
        j0: int,
        base: np.ndarray,
        forbidden: np.ndarray | None,
        obst: np.ndarray | None,
        min_agl: float,
    ):
        self.win = np.ascontiguousarray(win, dtype=np.float64)
        self.i0, self.j0 = int(i0), int(j0)
        self.base = base
        self.forbidden = forbidden
        self.obst = obst
        self.min_agl = float(min_agl)
        self.shape = base.shape

    @classmethod
    def whole(cls, H: np.ndarray) -> Columns:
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
            return self.win[i0 - self.i0 : i1 - self.i0, j0 - self.j0 : j1 - self.j0]
        out = walls(
            np.array(self.base[i0:i1, j0:j1], dtype=np.float64),
            self.forbidden,
            self.obst,
            self.min_agl,
            i0,
            i1,
            j0,
            j1,
        )
        a0, a1 = max(i0, self.i0), min(i1, wi1)
        b0, b1 = max(j0, self.j0), min(j1, wj1)
        if a0 < a1 and b0 < b1:
            out[a0 - i0 : a1 - i0, b0 - j0 : b1 - j0] = self.win[
                a0 - self.i0 : a1 - self.i0, b0 - self.j0 : b1 - self.j0
            ]
        return out


def column_heights(
    terrain: Terrain,
    xy: np.ndarray,
    reach_m: float,
    *,
    forbidden: np.ndarray | None = None,
    obstacle_top: np.ndarray | None = None,
    min_agl_m: float = 0.0,
) -> Columns:
    """Highest bilinear ground over each cell's square near a path (:class:`Columns`).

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
        win = walls(win, forbidden, obstacle_top, min_agl_m, i0, i1, j0, j1)
    return Columns(win, i0, j0, H, forbidden, obstacle_top, min_agl_m)


def walls(h: np.ndarray, forbidden, obst, min_agl: float, i0: int, i1: int, j0: int, j1: int) -> np.ndarray:
    """Column heights ``h`` of cells [i0:i1, j0:j1] with their no-fly cells made walls
    (:data:`WALL`) and their obstacles raised ground (top less ``min_agl``); ``h`` is changed."""
    if forbidden is not None:
        h[forbidden[i0:i1, j0:j1]] = WALL
    if obst is not None:
        h = np.maximum(h, obst[i0:i1, j0:j1] - min_agl)
    return h


class CheckArgs:
    """The arrays and flags the check kernels (:mod:`fm2plan._kernels.checks`) take.

    Made once per configuration (:func:`fm2plan.flight.formation.config.configure` stores them
    in :attr:`FormationConfig.checks`); :func:`check_args` makes new ones for a configuration
    they were not made from.

    Parameters
    ----------
    terrain : Terrain
    hcol : Columns, ndarray (nx, ny) float64 or None
        Column heights (None: the cell-centre heights of ``terrain``).
    obst : ndarray (nx, ny) float64 or None
        Obstacle tops with clearance (-inf where none).
    forbidden : ndarray (nx, ny) bool or None
        No-fly cells.
    min_agl, ceiling, cell : float, metres
    """

    def __init__(
        self, terrain: Terrain, *, hcol, obst, forbidden, min_agl: float, ceiling: float, cell: float
    ):
        g = terrain.grid
        flat = terrain.flat_height
        has_lohi = terrain.height_lo is not None
        h = np.ascontiguousarray(terrain.height, dtype=np.float64)
        lo = np.ascontiguousarray(terrain.height_lo if has_lohi else h, dtype=np.float64)
        hi = np.ascontiguousarray(terrain.height_hi if has_lohi else h, dtype=np.float64)
        self.terrain = terrain
        self.surface = (
            h,
            float("nan") if flat is None else float(flat),
            lo,
            hi,
            has_lohi,
            float(g.x0),
            float(g.y0),
            float(g.cell),
        )
        # what these were made from (:meth:`made_for`)
        self.hcol_of, self.obst_of, self.forbidden_of = hcol, obst, forbidden
        cols = hcol
        if cols is None or isinstance(cols, np.ndarray):
            cols = Columns.whole(np.ascontiguousarray(h if cols is None else cols, dtype=np.float64))
        cf, co = cols.forbidden, cols.obst
        self.hcol = (
            cols.win,
            cols.i0,
            cols.j0,
            cols.base,
            cf is not None,
            np.ascontiguousarray(np.zeros((1, 1), bool) if cf is None else cf, dtype=np.bool_),
            co is not None,
            np.ascontiguousarray(cols.win if co is None else co, dtype=np.float64),
            float(cols.min_agl),
        )
        self.has_obst = obst is not None
        self.obst = np.ascontiguousarray(obst if self.has_obst else h, dtype=np.float64)
        self.has_forb = forbidden is not None
        self.forb = np.ascontiguousarray(
            forbidden if self.has_forb else np.zeros((1, 1), bool), dtype=np.bool_
        )
        self.scalars = (float(min_agl), float(ceiling), float(cell))

    def made_for(self, terrain: Terrain, cfg) -> bool:
        """True when these are the arguments of ``cfg`` over ``terrain`` (same arrays, same
        scalars)."""
        return (
            self.terrain is terrain
            and self.hcol_of is cfg.hcol
            and self.obst_of is cfg.obst
            and self.forbidden_of is cfg.forbidden
            and self.scalars == (float(cfg.min_agl), float(cfg.ceiling), float(cfg.cell))
        )


def check_args(terrain: Terrain, cfg) -> CheckArgs:
    """The check kernels' arguments of a configuration: ``cfg.checks`` when they were made for
    it and ``terrain``, else new ones (a configuration changed with :func:`dataclasses.replace`)."""
    k = cfg.checks
    if k is None or not k.made_for(terrain, cfg):
        k = CheckArgs(
            terrain,
            hcol=cfg.hcol,
            obst=cfg.obst,
            forbidden=cfg.forbidden,
            min_agl=cfg.min_agl,
            ceiling=cfg.ceiling,
            cell=cfg.cell,
        )
    return k


def clearance(terrain: Terrain, pts: np.ndarray, cfg, radius: float) -> np.ndarray:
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
    from fm2plan._kernels import checks as kernels
    from fm2plan.runtime.threads import over_rows

    k = check_args(terrain, cfg)
    pts = np.ascontiguousarray(pts, dtype=np.float64)
    # many points: shared by threads
    return over_rows(
        lambda q: kernels.clearance(q, k.hcol, k.surface, float(cfg.min_agl), float(radius)), pts, 20000
    )
