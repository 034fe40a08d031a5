"""The ideal path and the tube's size: the zigzag densified and lifted over the terrain, the
tube's radius (capped for the lane spacing, narrowed where parts of the path come close), the
floor its centre line keeps (ground footprints, obstacles) and the heights of its joins.

Paper §3.1 steps 7–8.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from fm2plan.core.geometry import arc_length
from fm2plan.core.gridops import cone_lift, footprint_max
from fm2plan.core.model import Path3D
from fm2plan.core.terrain import Terrain

log = logging.getLogger(__package__)  # the stage's logger, one name for all its modules

__all__ = [
    "CONTACT_CELLS",
    "CORNER_DEG",
    "CloseParts",
    "DENSIFY_CELLS",
    "MAX_RADIUS_FRACTION",
    "WALL_CELLS",
    "FootprintMax",
    "column_point",
    "densify",
    "floor_under",
    "lifted_only",
    "local_radius",
    "over_obstacles",
    "tube_radius",
]

#: Largest tube radius, as a fraction of the track spacing, that keeps adjacent transects apart.
MAX_RADIUS_FRACTION = 0.45
#: Densification step of the 2D path, in cells.
DENSIFY_CELLS = 0.5
#: A vertex turning by more than this is a corner (joins between pieces keep away from corners).
CORNER_DEG = 10.0
#: Tubes of two parts of the path this many cells (plus both radii) apart share no voxel face.
WALL_CELLS = 1.1
#: Parts of the path closer than this many cells have touching voxel chains whatever the radius.
CONTACT_CELLS = 3.1


def tube_radius(radius_m: float, lane_spacing_m: float, cell: float) -> float:
    """The tube radius actually used: short enough to keep adjacent transects in separate tubes.

    Two transects ``lane_spacing_m`` apart must not have face-adjacent tube voxels: tube voxels lie
    within ``r`` of their transect and face neighbours are one cell apart, so ``2 r + cell <
    spacing`` is needed: ``r <= (spacing - 1.1 cell) / 2``, and at most ``0.45 spacing``.
    """
    if not (math.isfinite(lane_spacing_m) and lane_spacing_m > 0):
        return radius_m
    cap = min(MAX_RADIUS_FRACTION * lane_spacing_m, 0.5 * (lane_spacing_m - WALL_CELLS * cell))
    if radius_m <= cap:
        return radius_m
    r = max(cap, 0.0)
    if r >= cell:
        log.warning(
            "smooth: tube radius reduced from %.4g m to %.4g m so that adjacent transects "
            "%.4g m apart stay in separate tubes",
            radius_m,
            r,
            lane_spacing_m,
        )
    return r


def densify(xy: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points every ``step`` metres or less along a polyline, every vertex kept.

    Returns
    -------
    dense : (m, 2) float64, metres
    corner_dist : (m,) float64, metres
        Arc length to the nearest corner vertex (turn > ``CORNER_DEG``; the two ends count).
    s : (m,) float64, metres
        Arc length from the first point.
    """
    seg = np.diff(xy, axis=0)
    seglen = np.hypot(seg[:, 0], seg[:, 1])
    nsub = np.maximum(np.ceil(seglen / step).astype(np.intp), 1)
    parts = []
    for p, d, n in zip(xy[:-1], seg, nsub):
        t = np.arange(n)[:, None] / n
        parts.append(p + t * d)
    parts.append(xy[-1:])
    dense = np.vstack(parts)
    sv = arc_length(xy)  # arc length at the vertices
    s = arc_length(dense)
    # corner vertices
    u = seg / seglen[:, None]
    cosang = np.clip(np.einsum("ij,ij->i", u[:-1], u[1:]), -1.0, 1.0)
    turn = np.degrees(np.arccos(cosang))
    corner = np.concatenate([[True], turn > CORNER_DEG, [True]])
    sc = sv[corner]
    k = np.clip(np.searchsorted(sc, s), 1, len(sc) - 1)
    corner_dist = np.minimum(np.abs(s - sc[k - 1]), np.abs(sc[k] - s))
    return dense, corner_dist, s


def local_radius(pts: np.ndarray, s: np.ndarray, r: float, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Tube radius at every centre-line point, and the pairs of points whose chains touch.

    Parameters
    ----------
    pts : (n, 2) float64, metres
        The densified centre line (x, y).
    s : (n,) float64, metres
        Its arc length.
    r : float, metres
        The tube radius (already capped for the lane spacing by :func:`tube_radius`).
    cell : float, metres

    Returns
    -------
    radius : (n,) float64, metres
        ``min(r, (c - 1.1 cell) / 2)`` with ``c`` the point's clearance: its distance to the
        nearest *other part* of the path (a point more than ``K = √2 (2r + 1.1 cell)`` away
        along the path). Two such parts then never have face-adjacent tube voxels, exactly as
        :func:`tube_radius` keeps two parallel lanes apart, wherever they come close: converging
        lanes of a curved zone, a transit passing a zone, a ring's seam. ``K`` is the arc length
        within which a 90° corner's two legs stay within ``2r + 1.1 cell`` of each other, so a
        corner alone never narrows the tube (an acute one does, near its vertex). This is the
        radius of one tube around the whole path (:meth:`CloseParts.radius`; a piece whose tube
        it cuts is narrowed for the parts of the path in the piece only).
    contacts : (m, 2) intp
        Pairs ``(i, j)``, ``i < j``, of such other parts closer than 3.1 cells: their chains of
        path voxels alone touch, so no radius keeps them apart; they must be planned in
        different pieces (:func:`piece_breaks`).
    """
    near = CloseParts.of(pts, s, r, cell)
    return near.radius(), near.contacts


class CloseParts:
    """The pairs of points of different parts of a centre line that come close, and the tube
    radius they leave (:func:`local_radius`), for the whole line or the part of it one piece's
    tube is made of.

    Attributes
    ----------
    n : int
        Points of the centre line.
    r, cell : float, metres
        The tube radius and the cell.
    pairs : (m, 2) intp
        Pairs ``(i, j)``, ``i < j``, of points more than ``√2 (2r + 1.1 cell)`` apart along the
        path and less than ``2r + 1.1 cell`` apart.
    dist : (m,) float64, metres
        Their distances.
    """

    def __init__(self, n: int, r: float, cell: float, pairs: np.ndarray, dist: np.ndarray):
        self.n, self.r, self.cell = int(n), float(r), float(cell)
        self.pairs = pairs
        self.dist = dist
        self._whole: np.ndarray | None = None

    @classmethod
    def of(cls, pts: np.ndarray, s: np.ndarray, r: float, cell: float) -> CloseParts:
        """The close parts of the centre line ``pts`` (n, 2) metres of arc length ``s``."""
        from scipy.spatial import cKDTree

        n = len(pts)
        reach = 2.0 * r + WALL_CELLS * cell
        pairs = np.zeros((0, 2), np.intp)
        if n >= 2 and reach > 0:
            found = cKDTree(pts).query_pairs(reach * (1.0 - 1e-9), output_type="ndarray")
            if len(found):
                pairs = np.sort(found, axis=1).astype(np.intp)
                pairs = pairs[np.abs(s[pairs[:, 0]] - s[pairs[:, 1]]) > math.sqrt(2.0) * reach]
        dist = np.hypot(*(pts[pairs[:, 0]] - pts[pairs[:, 1]]).T) if len(pairs) else np.zeros(0)
        return cls(n, r, cell, pairs, dist)

    @property
    def contacts(self) -> np.ndarray:
        """(m, 2) intp: the pairs closer than ``CONTACT_CELLS`` cells (chains that touch)."""
        return self.pairs[self.dist < CONTACT_CELLS * self.cell]

    def radius(self, lo: int = 0, hi: int | None = None, *, alone: bool = False) -> np.ndarray:
        """Tube radius at points ``lo..hi-1``, (hi-lo,) metres.

        Parameters
        ----------
        lo, hi : int
            The points of one piece's tube (default: all).
        alone : bool
            False: the radius of one tube around the whole path (:func:`local_radius`), every
            close part of the path narrowing it, in the piece or not. True: the radius of a tube
            made of points ``lo..hi-1`` alone: only the pairs with both points in the range
            narrow it; a part of the path outside it is planned in another piece, in a tube of
            its own, and cannot be short-cut to (the narrowing it brings, down to the bare chain
            of voxels next to a contact, is for nothing there: a mast or the ground beside that
            chain cuts the tube).
        """
        hi = self.n if hi is None else int(hi)
        if not alone:
            if self._whole is None:
                self._whole = self._narrowed(self.pairs, self.dist, self.n)
            return self._whole[lo:hi].copy()
        inside = np.all((self.pairs >= lo) & (self.pairs < hi), axis=1)
        return self._narrowed(self.pairs[inside] - lo, self.dist[inside], hi - lo)

    def _narrowed(self, pairs: np.ndarray, dist: np.ndarray, n: int) -> np.ndarray:
        """``min(r, (c - 1.1 cell) / 2)`` at n points, ``c`` each one's least distance in ``pairs``."""
        radius = np.full(n, self.r)
        if not len(pairs):
            return radius
        clear = np.full(n, np.inf)
        np.minimum.at(clear, pairs[:, 0], dist)
        np.minimum.at(clear, pairs[:, 1], dist)
        return np.minimum(radius, np.maximum(0.5 * (clear - WALL_CELLS * self.cell), 0.0))


class FootprintMax:
    """Highest bilinear ground over each cell's footprint (:func:`fm2plan.core.gridops.footprint_max`),
    computed on crops, on demand; with the terrain's bounds of the DEM's own surface
    (``height_hi`` / ``height_lo``) where the planning grid resamples it, and the forbidden cells
    (no-fly zones)."""

    def __init__(
        self, terrain: Terrain, forbidden: np.ndarray | None = None, obstacle_top: np.ndarray | None = None
    ):
        self.h = terrain.height
        self.hi = terrain.height_hi
        self.lo = terrain.height_lo
        self.forbidden = forbidden
        self.top = obstacle_top
        self._neg = None

    def crop(self, i0: int, i1: int, j0: int, j1: int) -> np.ndarray:
        """(i1-i0, j1-j0) float64 array of the footprint maxima for cells [i0:i1, j0:j1], metres."""
        m = footprint_max(self.h, i0, i1, j0, j1)
        return m if self.hi is None else np.maximum(m, self.hi[i0:i1, j0:j1])

    def crop_min(self, i0: int, i1: int, j0: int, j1: int) -> np.ndarray:
        """The footprint minima (lowest bilinear ground) for cells [i0:i1, j0:j1], metres."""
        if self._neg is None:
            self._neg = -np.asarray(self.h, dtype=np.float64)
        m = -footprint_max(self._neg, i0, i1, j0, j1)
        return m if self.lo is None else np.minimum(m, self.lo[i0:i1, j0:j1])

    def blocked(self, i0: int, i1: int, j0: int, j1: int) -> np.ndarray | None:
        """Forbidden cells [i0:i1, j0:j1] (bool), or None when there are none."""
        return None if self.forbidden is None else self.forbidden[i0:i1, j0:j1]

    def obstacles(self, i0: int, i1: int, j0: int, j1: int) -> np.ndarray | None:
        """Obstacle tops of cells [i0:i1, j0:j1] (metres, -inf where none), or None."""
        return None if self.top is None else self.top[i0:i1, j0:j1]

    def at(self, i: int, j: int) -> float:
        """The footprint maximum of cell (i, j), metres."""
        return float(self.crop(i, i + 1, j, j + 1)[0, 0])


def column_point(
    p: np.ndarray,
    terrain: Terrain,
    hfoot: FootprintMax,
    H: float,
    Hmin: float,
    rz: float,
    top: float | None = None,
) -> np.ndarray:
    """A start/end/join point: (x, y) of ``p``, z at the middle of the free part of its tube column.

    The tube spans ``p[2] ± rz``; its free part starts at the footprint's highest ground plus
    ``Hmin``, so a point the terrain pushes below the minimum height is raised, and ends at the
    footprint's lowest ground plus ``top`` (the ceiling), if given.
    """
    i, j = (int(v) for v in terrain.grid.nearest_ij(p[0], p[1]))
    lo = max(p[2] - rz, hfoot.at(i, j) + Hmin)
    hi = p[2] + rz
    if top is not None:
        hi = min(hi, float(hfoot.crop_min(i, i + 1, j, j + 1)[0, 0]) + top)
    z = 0.5 * (lo + hi) if hi > lo else lo
    return np.array([p[0], p[1], z])


def floor_under(terrain: Terrain, pts: np.ndarray) -> np.ndarray:
    """Highest ground over the footprint of each point's nearest cell, (n,) metres: the bilinear
    planning surface's, or the DEM's own bound there (``height_hi``) when it is higher — the
    floor the tube's free voxels keep (:class:`FootprintMax`)."""
    ii, jj = terrain.grid.nearest_ij(pts[:, 0], pts[:, 1])
    i0, j0 = int(ii.min()), int(jj.min())
    crop = FootprintMax(terrain).crop(i0, int(ii.max()) + 1, j0, int(jj.max()) + 1)
    return crop[ii - i0, jj - j0]


def over_obstacles(pts: np.ndarray, s: np.ndarray, top: np.ndarray, terrain: Terrain) -> np.ndarray:
    """Altitude the tube's centre line keeps over the obstacles along a path, (n,) metres.

    Each point's obstacle top (its nearest cell's, with clearance; -inf where none), spread along
    the path as a 45° cone (``max_k top_k - |s - s_k|``, two passes), so the centre line climbs
    to clear a mast before reaching it and comes down after it, instead of jumping.
    """
    return cone_lift(top[terrain.grid.nearest_ij(pts[:, 0], pts[:, 1])], s, down=1.0, up=1.0)


def lifted_only(
    xy: np.ndarray,
    terrain: Terrain,
    ideal: np.ndarray,
    *,
    H: float,
    Hmin: float,
    cz: float,
    top: float | None = None,
) -> tuple[Path3D, dict]:
    """The lifted zigzag itself (every vertex kept), at least ``Hmin`` above its cells' footprints
    (and at most ``top`` above the surface), and the diagnostics of
    :func:`fm2plan.flight.smooth.smooth_with_info` (``smoothed`` False): what is flown where the
    lanes are too close to keep apart in a tube."""
    p = ideal.copy()
    p[:, 2] = np.maximum(p[:, 2], floor_under(terrain, p) + Hmin)
    if top is not None:
        p[:, 2] = np.minimum(p[:, 2], terrain.height_at(p[:, 0], p[:, 1]) + top)
    agl = p[:, 2] - terrain.height_at(p[:, 0], p[:, 1])
    z0 = cz * math.floor((p[:, 2].min() - H) / cz)
    nz = int(math.ceil((p[:, 2].max() + H - z0) / cz)) + 1
    info = {
        "smoothed": False,
        "nz": nz,
        "z0": z0,
        "pieces": 0,
        "regions": [],
        "tube_voxels": 0,
        "region_voxels": 0,
        "raised_points": 0,
        "max_raise_m": 0.0,
        "tube_radius_m": 0.0,
    }
    return Path3D(xyz=p, agl=agl, ideal=ideal, nz=nz), info
