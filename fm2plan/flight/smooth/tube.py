"""The tube: the voxels of the smoothing lattice within the ellipsoids around the centre line,
and those of them free of the ground, the ceiling, the no-fly cells and the obstacles.

Paper §3.1 step 8. Everything is done on a :class:`Region` (a crop of the lattice around one piece
of the tube), built sparsely, so the cost follows the tube, never the map.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from fm2plan.core.gridops import nearest
from fm2plan.core.terrain import Terrain
from fm2plan.errors import InfeasibleError
from fm2plan.flight.smooth.lift import FootprintMax

log = logging.getLogger(__package__)  # the stage's logger, one name for all its modules

__all__ = ["Region", "holds", "path_voxels", "snap_free", "tube_and_free", "tube_region"]


@dataclass(frozen=True)
class Region:
    """A box of the smoothing lattice: voxel (a, b, c) of the box is lattice voxel (i0+a, j0+b, k0+c).

    Lattice voxel (i, j, k) has its centre at ``(grid.x0 + i*cell, grid.y0 + j*cell, z0 + k*cell_z)``.
    """

    i0: int
    j0: int
    k0: int
    shape: tuple[int, int, int]

    @property
    def size(self) -> int:
        """Number of voxels."""
        return int(np.prod(self.shape))


def path_voxels(centre: np.ndarray, terrain: Terrain, z0: float, cz: float, free=None, lo=None) -> np.ndarray:
    """Lattice voxels (i, j, k) nearest to the points, made face-connected in path order.

    Where two consecutive voxels differ along several axes, the voxels in between are added
    (up first, then x, then y, then down), so a chain of them is 6-connected as the FMM needs.
    With ``free`` (a region's free voxels, the region starting at lattice voxel ``lo``), a step
    that the default order would take through a voxel that is not free is taken the other way
    round (y, then x) when that corner is free, or else over the blocked voxel: up in the column
    it leaves to the lowest free level of the column it enters. Beside a cliff narrower than a
    cell, the corner cell between two diagonal neighbours can hold the wall (its floor far
    above both points): the chain then goes round it or over it, as the aircraft would.
    """
    g = terrain.grid
    v = np.column_stack(
        [
            nearest((centre[:, 0] - g.x0) / g.cell),
            nearest((centre[:, 1] - g.y0) / g.cell),
            nearest((centre[:, 2] - z0) / cz),
        ]
    ).astype(np.intp)
    v[:, 0] = np.clip(v[:, 0], 0, g.nx - 1)
    v[:, 1] = np.clip(v[:, 1], 0, g.ny - 1)
    keep = np.concatenate([[True], np.any(np.diff(v, axis=0) != 0, axis=1)])
    v = v[keep]
    jumps = np.flatnonzero(np.abs(np.diff(v, axis=0)).sum(axis=1) > 1)
    if not jumps.size:
        return v
    ok = _free_lookup(free, lo)
    extra = []
    for q in jumps:
        a = v[q].copy()
        b = v[q + 1]
        while a[2] < b[2]:
            a[2] += 1
            extra.append(a.copy())
        axes = (0, 1)
        if ok is not None and a[0] != b[0] and a[1] != b[1]:
            sx = np.sign(b[:2] - a[:2]).astype(np.intp)
            by_x = (a[0] + sx[0], a[1], a[2])
            by_y = (a[0], a[1] + sx[1], a[2])
            if ok(by_x) is False and ok(by_y) is True:
                axes = (1, 0)
        for ax in axes:
            while a[ax] != b[ax]:
                nxt = a.copy()
                nxt[ax] += 1 if b[ax] > a[ax] else -1
                if ok is not None and ok(tuple(nxt)) is False:
                    k = _lowest_free(free, lo, nxt)
                    while k is not None and a[2] < k:  # over it: climb where it stands
                        a[2] += 1
                        extra.append(a.copy())
                    nxt[2] = a[2]
                a = nxt
                extra.append(a.copy())
        while a[2] > b[2]:
            a[2] -= 1
            extra.append(a.copy())
    return np.vstack([v, np.asarray(extra, dtype=np.intp).reshape(-1, 3)])


def _free_lookup(free, lo):
    """``ok(ijk)``: True / False for a lattice voxel inside the region of ``free``, None outside
    it (or None without ``free``)."""
    if free is None:
        return None
    lo = np.asarray(lo, dtype=np.intp)
    shape = np.asarray(free.shape)

    def ok(ijk):
        c = np.asarray(ijk, dtype=np.intp) - lo
        if np.any(c < 0) or np.any(c >= shape):
            return None
        return bool(free[tuple(c)])

    return ok


def _lowest_free(free, lo, ijk) -> int | None:
    """The lowest lattice level above voxel ``ijk`` whose voxel in that column is free, or None."""
    c = np.asarray(ijk, dtype=np.intp) - np.asarray(lo, dtype=np.intp)
    if np.any(c[:2] < 0) or np.any(c[:2] >= np.asarray(free.shape[:2])):
        return None
    col = free[c[0], c[1], max(int(c[2]), 0) :]
    hit = np.flatnonzero(col)
    return None if not hit.size else int(lo[2]) + max(int(c[2]), 0) + int(hit[0])


def tube_region(
    centre: np.ndarray, terrain: Terrain, *, z0: float, nz: int, cz: float, r, rz: float
) -> Region:
    """Bounding region of the tube around ``centre`` points (metric x, y, z), plus one voxel.

    Parameters
    ----------
    centre : (m, 3) float64, metres
    terrain : Terrain
    z0, nz, cz : the z lattice (origin metres, levels, cell metres)
    r : float or (m,) float64, metres
        Horizontal semi-axis of the tube (its largest value sizes the region).
    rz : float, metres
        Vertical semi-axis of the tube.

    Returns
    -------
    Region
        Index offsets into the lattice and the shape, clipped to ``terrain.grid`` × ``nz``. Its
        size follows the tube's extent, not the map's.
    """
    g = terrain.grid
    ri = int(math.floor(float(np.max(r)) / g.cell + 1e-9)) + 2
    rk = int(math.floor(rz / cz + 1e-9)) + 2
    fi = (centre[:, 0] - g.x0) / g.cell
    fj = (centre[:, 1] - g.y0) / g.cell
    fk = (centre[:, 2] - z0) / cz
    i0 = max(int(math.floor(fi.min())) - ri, 0)
    i1 = min(int(math.ceil(fi.max())) + ri, g.nx - 1)
    j0 = max(int(math.floor(fj.min())) - ri, 0)
    j1 = min(int(math.ceil(fj.max())) + ri, g.ny - 1)
    k0 = max(int(math.floor(fk.min())) - rk, 0)
    k1 = min(int(math.ceil(fk.max())) + rk, nz - 1)
    return Region(i0, j0, k0, (i1 - i0 + 1, j1 - j0 + 1, k1 - k0 + 1))


def tube_and_free(
    centre: np.ndarray,
    terrain: Terrain,
    hfoot: FootprintMax,
    reg: Region,
    *,
    z0: float,
    cz: float,
    r,
    rz: float,
    min_agl_m: float,
    ceiling_agl_m: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Boolean tube and free voxels of a region, both of shape ``reg.shape``.

    The tube is the union of the ellipsoids of semi-axes ``(r_i, r_i, rz)`` (``r`` one radius, or
    one per point: :func:`local_radius`) centred on the points themselves (not on their voxels,
    so the free part of the tube is not biased by rounding), plus the face-connected chain of the
    points' nearest voxels; it is built sparsely (work ∝ tube voxels). A voxel is free when its
    centre is at least ``min_agl_m`` above the highest bilinear ground over its cell's footprint
    and, with ``ceiling_agl_m``, at most that above the lowest.
    """
    g = terrain.grid
    lo = np.array([reg.i0, reg.j0, reg.k0])
    shape = np.array(reg.shape)
    free = _free(terrain, hfoot, reg, z0=z0, cz=cz, min_agl_m=min_agl_m, ceiling_agl_m=ceiling_agl_m)
    tube = np.zeros(reg.shape, dtype=bool)
    chain = path_voxels(centre, terrain, z0, cz, free=free, lo=lo) - lo
    ok = np.all((chain >= 0) & (chain < shape), axis=1)
    tube[tuple(chain[ok].T)] = True
    rr = np.broadcast_to(np.asarray(r, dtype=float), (len(centre),))
    use = rr > 0
    if use.any() and rz > 0:
        centre, rr = centre[use], rr[use]
        ni = int(math.floor(float(rr.max()) / g.cell)) + 1
        nk = int(math.floor(rz / cz)) + 1
        from fm2plan._kernels.gridops import dilate_ellipsoids

        h = np.array([g.cell, g.cell, cz])
        org = np.array([g.x0, g.y0, z0])
        dilate_ellipsoids(
            tube,
            np.ascontiguousarray(centre, dtype=np.float64),
            np.ascontiguousarray(rr, dtype=np.float64),
            lo.astype(np.int64),
            org,
            h,
            ni,
            nk,
            float(rz),
        )
    return tube, free


def _free(terrain, hfoot, reg, *, z0, cz, min_agl_m, ceiling_agl_m):
    """The region's free voxels (:func:`tube_and_free`)."""
    m3 = hfoot.crop(reg.i0, reg.i0 + reg.shape[0], reg.j0, reg.j0 + reg.shape[1])
    zk = z0 + cz * (reg.k0 + np.arange(reg.shape[2]))
    free = zk[None, None, :] >= (m3 + min_agl_m)[:, :, None]
    if ceiling_agl_m is not None:
        low = hfoot.crop_min(reg.i0, reg.i0 + reg.shape[0], reg.j0, reg.j0 + reg.shape[1])
        free &= zk[None, None, :] <= (low + ceiling_agl_m)[:, :, None]
    nofly = hfoot.blocked(reg.i0, reg.i0 + reg.shape[0], reg.j0, reg.j0 + reg.shape[1])
    if nofly is not None:
        free &= ~nofly[:, :, None]
    tops = hfoot.obstacles(reg.i0, reg.i0 + reg.shape[0], reg.j0, reg.j0 + reg.shape[1])
    if tops is not None:
        free &= zk[None, None, :] > tops[:, :, None]
    return free


def holds(reg: Region, p: np.ndarray, terrain: Terrain, z0: float, cz: float) -> bool:
    """True when the voxel nearest to metric point ``p`` is in the region."""
    g = terrain.grid
    i = math.floor((p[0] - g.x0) / g.cell + 0.5) - reg.i0
    j = math.floor((p[1] - g.y0) / g.cell + 0.5) - reg.j0
    k = math.floor((p[2] - z0) / cz + 0.5) - reg.k0
    return 0 <= i < reg.shape[0] and 0 <= j < reg.shape[1] and 0 <= k < reg.shape[2]


def snap_free(p: np.ndarray, usable: np.ndarray, h: np.ndarray) -> np.ndarray:
    """``p`` (region metres) if its nearest voxel is usable, else the nearest usable voxel centre."""
    c = np.clip(nearest(p / h).astype(int), 0, np.array(usable.shape) - 1)
    if usable[tuple(c)]:
        return p
    cells = np.argwhere(usable)
    if not len(cells):
        raise InfeasibleError("the tube has no voxel above the minimum height", "smooth")
    d = np.linalg.norm((cells - p / h) * h, axis=1)
    q = cells[int(np.argmin(d))] * h
    level = logging.WARNING if d.min() > 2.0 * h.max() else logging.DEBUG
    log.log(level, "smooth: point moved %.1f m to the nearest free tube voxel", float(d.min()))
    return q.astype(float)
