"""The band between the floor and the ceiling, cell by cell: where a flight can be, and what it joins.

Under ``airspace.ceiling_agl_m`` every planning cell has a band of altitudes a UAV may hold over
the whole of its footprint: from its *floor* (the highest ground over the footprint, or the
obstacles' tops, plus ``flight.min_agl_m``) to its *top* (the lowest ground plus the ceiling),
the very values the smoothing tube's free voxels keep (:func:`fm2plan.flight.smooth.tube.tube_and_free`).
A flight crosses from a cell to its face neighbour at one altitude, so two neighbours are
*joined* when their bands share at least one level of the vertical lattice (an overlap of
``cell_z_m``). A cliff higher than the band is where neighbours are not joined.

:func:`band_of` marks the *walls*: cells whose own band is empty, and the higher side of every
pair of neighbours that is not joined. Every other pair of neighbours is then joined, so the
cells off the walls fall into *pieces* (4-connected components) inside each of which a legal
route joins any two cells, and between which none does. The planner cuts the walls out of the
zones and routes around them as around no-fly zones (:func:`fm2plan.plan.team.build_clearance`);
a zone's parts in the piece the flight cannot reach are reported as not searchable
(:func:`reached`). :func:`ceiling_to_join` gives the least ceiling under which a legal route
joins two places (a minimax path over the cells, exact on the lattice): what a refusal names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Band", "JoinTree", "band_of", "ceiling_to_join", "grow", "join_tree", "reached"]


#: The face neighbours of a 2D array, as index pairs ``(a, b)``: ``x[a]`` and ``x[b]`` are the
#: cells and their next along axis 0, then along axis 1.
_NEIGHBOURS = (
    ((slice(None, -1), slice(None)), (slice(1, None), slice(None))),
    ((slice(None), slice(None, -1)), (slice(None), slice(1, None))),
)


@dataclass(frozen=True)
class Band:
    """The band of every planning cell under a ceiling, its walls and pieces.

    Parameters
    ----------
    floor, top : ndarray, shape (nx, ny), float64, metres
        Lowest and highest altitude a UAV may hold over the cell's whole footprint.
    low : ndarray, shape (nx, ny), float64, metres
        The lowest ground over the cell's footprint (``top`` is ``low + ceiling_agl_m``).
    wall : ndarray, shape (nx, ny), bool
        Cells no legal route enters or crosses into their higher neighbour.
    pieces : ndarray, shape (nx, ny), int32
        0 on the walls and within the margin kept from them, else the piece (1, 2, ...; the
        largest first).
    min_agl_m, ceiling_agl_m, cell_z_m, margin_m : float, metres
        The limits, the vertical lattice's step and the margin the band was made for.
    """

    floor: np.ndarray
    top: np.ndarray
    low: np.ndarray
    wall: np.ndarray
    pieces: np.ndarray
    min_agl_m: float
    ceiling_agl_m: float
    cell_z_m: float
    margin_m: float = 0.0

    @property
    def n_pieces(self) -> int:
        """The number of pieces."""
        return int(self.pieces.max(initial=0))


def band_of(
    terrain,
    *,
    min_agl_m: float,
    ceiling_agl_m: float | None,
    cell_z_m: float,
    obstacle_top: np.ndarray | None = None,
    margin_m: float = 0.0,
    cut: np.ndarray | None = None,
) -> Band | None:
    """The band of ``terrain``'s cells between ``min_agl_m`` and ``ceiling_agl_m``.

    Parameters
    ----------
    terrain : Terrain
        The planning surface with its bounds of the DEM's own (``height_lo`` / ``height_hi``).
    min_agl_m, ceiling_agl_m : float, metres
        The limits; None for the ceiling: no band (everything above the floor is free).
    cell_z_m : float, metres
        The vertical lattice's step: two bands are joined when they overlap by at least that.
    obstacle_top : ndarray (nx, ny) float64 or None, metres
        Altitudes to keep above (obstacles with their clearance; -inf where none).
    margin_m : float, metres
        The room kept from the walls: the pieces are the components of the cells whose centre
        lies farther than that from every wall cell's (what a route kept that far from the walls
        can join).
    cut : ndarray (nx, ny) bool or None
        Cells made walls besides (places where a vehicle's profile cannot keep the band, found
        by a stage that refused them: :func:`fm2plan.plan.team.run`).

    Returns
    -------
    Band or None
        None without a ceiling.
    """
    if ceiling_agl_m is None:
        return None
    from scipy import ndimage

    from fm2plan.flight.smooth.lift import FootprintMax

    g = terrain.grid
    fp = FootprintMax(terrain)
    high = fp.crop(0, g.nx, 0, g.ny)
    low = fp.crop_min(0, g.nx, 0, g.ny)
    floor = high + float(min_agl_m)
    if obstacle_top is not None:
        floor = np.maximum(floor, obstacle_top)
    top = low + float(ceiling_agl_m)
    cz = float(cell_z_m)
    wall = ~(top - floor >= cz)  # an empty band (NaN ground too)
    for a, b in _NEIGHBOURS:
        joined = np.minimum(top[a], top[b]) - np.maximum(floor[a], floor[b]) >= cz
        apart = ~joined
        # the higher side of a pair that is not joined becomes wall
        a_high = floor[a] >= floor[b]
        wall[a] |= apart & a_high
        wall[b] |= apart & ~a_high
    if cut is not None:
        wall |= cut
    lab, n = ndimage.label(~grow(wall, margin_m, g.cell))
    if n > 1:  # the largest piece first (stable: ties by first cell)
        sizes = np.bincount(lab.ravel(), minlength=n + 1)[1:]
        order = np.argsort(-sizes, kind="stable")
        remap = np.zeros(n + 1, np.int32)
        remap[order + 1] = np.arange(1, n + 1, dtype=np.int32)
        lab = remap[lab]
    return Band(
        floor=floor,
        top=top,
        low=low,
        wall=wall,
        pieces=lab.astype(np.int32),
        min_agl_m=float(min_agl_m),
        ceiling_agl_m=float(ceiling_agl_m),
        cell_z_m=cz,
        margin_m=float(margin_m),
    )


def grow(mask: np.ndarray, margin_m: float, cell_m: float) -> np.ndarray:
    """``mask`` with every cell whose centre lies within ``margin_m`` of a masked cell's centre."""
    if not mask.any() or margin_m <= 0:
        return mask.copy()
    from scipy import ndimage

    return ndimage.distance_transform_edt(~mask, sampling=cell_m) <= margin_m


def reached(band: Band, weight: np.ndarray, start_ij: tuple[int, int] | None = None) -> int:
    """The piece a flight searches: the launch site's (``start_ij``; the nearest piece when the
    site lies by a cliff, within the room kept from it), else, without a site on the grid, the
    one holding the most ``weight`` (the probability), ties to the largest piece.

    Returns
    -------
    int
        The piece's label (0 when every cell is wall).
    """
    p = band.pieces
    if start_ij is not None:
        i, j = start_ij
        if 0 <= i < p.shape[0] and 0 <= j < p.shape[1]:
            if p[i, j] > 0:
                return int(p[i, j])
            if p.any():  # a site by a cliff (within the room kept from it): the nearest piece
                from scipy import ndimage

                _, (ii, jj) = ndimage.distance_transform_edt(p == 0, return_indices=True)
                return int(p[ii[i, j], jj[i, j]])
    n = band.n_pieces
    if n == 0:
        return 0
    w = np.bincount(p.ravel(), weights=np.nan_to_num(weight).ravel(), minlength=n + 1)[1:]
    return int(np.argmax(w)) + 1


def ceiling_to_join(
    band: Band, a_ij: tuple[int, int], b_ij: tuple[int, int], *, tree: JoinTree | None = None
) -> tuple[float, tuple[int, int]]:
    """The least ceiling under which a legal route joins cells ``a_ij`` and ``b_ij``, and where
    along that route it is needed.

    Every cell needs ``floor - low + cell_z_m`` of ceiling to hold a level of its own, and every
    pair of neighbours ``max(floors) + cell_z_m - min(lows)`` to share one; the answer is the
    least, over the routes, of the largest such need along the route (a minimax path: the
    largest edge on the path of a minimum spanning tree).

    Returns
    -------
    ceiling : float, metres
        Rounded up to the metre; inf when no ceiling joins them (the ground is not finite).
    at : (int, int)
        The cell where the route needs it.
    """
    t = join_tree(band, a_ij) if tree is None or tree.source != tuple(a_ij) else tree
    return t.ceiling(b_ij)


@dataclass(frozen=True)
class JoinTree:
    """The minimax routes from one cell to every other (:func:`join_tree`): each cell's
    predecessor towards ``source`` on a minimum spanning tree of the needs, and the need of
    the edge to it."""

    source: tuple[int, int]
    pred: np.ndarray  # (n,) int, -9999 where unreached (scipy's convention)
    up: np.ndarray  # (n,) float, metres: the need of the edge to the predecessor
    own: np.ndarray  # (nx, ny) float, metres: each cell's own need
    floor: np.ndarray  # (nx, ny) float, metres

    def ceiling(self, b_ij: tuple[int, int]) -> tuple[float, tuple[int, int]]:
        """:func:`ceiling_to_join` from ``source`` to ``b_ij``."""
        ny = self.own.shape[1]
        s = self.source[0] * ny + self.source[1]
        v = int(b_ij[0]) * ny + int(b_ij[1])
        if s != v and self.pred[v] < 0:
            return math.inf, (int(b_ij[0]), int(b_ij[1]))
        own, floor = self.own.ravel(), self.floor.ravel()
        worst, at = float(own[s]), s
        if own[v] > worst:
            worst, at = float(own[v]), v
        while v != s:
            u = int(self.pred[v])
            if self.up[v] > worst:
                worst, at = float(self.up[v]), v if floor[v] >= floor[u] else u
            v = u
        return float(math.ceil(worst - 1e-9)), (int(at // ny), int(at % ny))


def join_tree(band: Band, a_ij: tuple[int, int]) -> JoinTree:
    """The minimax routes from ``a_ij`` (:class:`JoinTree`), made once for many targets."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order, minimum_spanning_tree

    cz = band.cell_z_m
    floor0 = band.floor - band.min_agl_m  # the floor's ground (or obstacle) part
    nx, ny = floor0.shape
    idx = np.arange(nx * ny).reshape(nx, ny)
    own = np.where(np.isfinite(floor0 - band.low), band.floor - band.low + cz, np.inf)
    rows, cols, w = [], [], []
    for a, b in _NEIGHBOURS:
        need = np.maximum(band.floor[a], band.floor[b]) + cz - np.minimum(band.low[a], band.low[b])
        need = np.maximum(need, np.maximum(own[a], own[b]))
        rows.append(idx[a].ravel())
        cols.append(idx[b].ravel())
        w.append(need.ravel())
    rows, cols, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
    ok = np.isfinite(w)
    base = float(w[ok].min()) - 1.0 if ok.any() else 0.0  # csgraph drops zero weights
    graph = coo_matrix((w[ok] - base, (rows[ok], cols[ok])), shape=(nx * ny, nx * ny)).tocsr()
    tree = minimum_spanning_tree(graph)
    tree = (tree + tree.T).tocsr()
    s = int(idx[tuple(a_ij)])
    _, pred = breadth_first_order(tree, s, directed=False, return_predecessors=True)
    up = np.full(nx * ny, -np.inf)
    has = np.flatnonzero(pred >= 0)
    if len(has):
        up[has] = np.asarray(tree[pred[has], has]).ravel() + base
    return JoinTree(source=(int(a_ij[0]), int(a_ij[1])), pred=pred, up=up, own=own, floor=band.floor)
