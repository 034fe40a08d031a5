"""FM² over the tube, piece by piece: where the path is cut, one piece's waves and geodesic,
and the joins.

Paper §3.1 steps 9–11. A long zigzag is planned in consecutive pieces of about ``PIECE_CELLS``
cells of path (:func:`piece_breaks`), each in its own region from where the previous one ended to
a goal past the join, cut at the join (:func:`cut_at`); :func:`march_pieces` runs them, the
start-independent part of each (:func:`piece_setup`: tube, free voxels, ``W``) made ahead in
threads.

Test hook: :func:`march_pieces` and :func:`plan_piece` look :func:`piece_setup` up in this module,
so a test can wrap it (``monkeypatch.setattr(march, "piece_setup", ...)``) to count or alter the
set-ups.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from fm2plan.core.gridops import nearest
from fm2plan.core.terrain import Terrain
from fm2plan.errors import InfeasibleError
from fm2plan.flight.smooth.lift import CloseParts, FootprintMax, column_point
from fm2plan.flight.smooth.tube import Region, holds, snap_free, tube_and_free, tube_region

log = logging.getLogger(__package__)  # the stage's logger, one name for all its modules

__all__ = [
    "PIECE_CELLS",
    "PieceSetup",
    "SetupsAhead",
    "cut_at",
    "march_pieces",
    "piece_breaks",
    "piece_setup",
    "plan_piece",
    "raise_cut",
]

#: Path length of one FM² piece, in cells (:func:`fm2plan.flight.smooth.smooth`, Pieces).
PIECE_CELLS = 160


def march_pieces(
    centre: np.ndarray,
    s: np.ndarray,
    breaks: list[int],
    near: CloseParts,
    terrain: Terrain,
    hfoot: FootprintMax,
    *,
    ext: float,
    H: float,
    Hmin: float,
    rz: float,
    top: float | None,
    z0: float,
    nz: int,
    cz: float,
    sat: float,
) -> tuple[list[np.ndarray], list[Region], int]:
    """The FM² geodesics of the pieces between consecutive ``breaks``, each from where the
    previous one ended (step 4 of :func:`fm2plan.flight.smooth.smooth`).

    Each piece is planned in the tube around ``centre[lo:hi]`` (its part of the centre line plus
    ``ext`` on both sides, radii ``near.radius(lo, hi)``: narrowed wherever another part of the
    path comes close, :meth:`~fm2plan.flight.smooth.lift.CloseParts.radius`) to a goal ``ext``
    past its join and cut where it crosses the plane through the join normal to the path
    (:func:`cut_at`); the start-independent set-ups are made ahead in threads
    (:class:`SetupsAhead`). A piece whose tube that cuts (InfeasibleError) is planned again
    narrowed only where two of its own points come close (``alone``): the other parts of the
    path are in other pieces, in tubes of their own, and cannot be short-cut to, while their
    narrowing can leave the bare chain of voxels next to a contact, which a mast or a slope
    beside it cuts (a pos route's transit passing through the start of a lane flown over a
    mast); the pieces that plan narrowed for the whole path keep their bytes.

    Returns
    -------
    pieces : list of (m_i, 3) float64, metres
        The pieces' points, the first point of every piece after the first left out (it is the
        last of the previous one): ``np.vstack(pieces)`` is the path.
    regions : list of Region
        Each piece's region of the lattice.
    tube_voxels : int
        The usable tube voxels of all pieces.
    """
    pieces = []
    regions = []
    tube_voxels = 0
    start = column_point(centre[0], terrain, hfoot, H, Hmin, rz, top)
    last = len(s) - 1
    jobs = []
    for a, b in zip(breaks[:-1], breaks[1:]):
        # plan past the join (overshoot) and cut there, so the path is not pinned at the join
        gi = last if b == last else min(int(np.searchsorted(s, s[b] + ext)), last)
        lo = int(np.searchsorted(s, s[a] - ext, side="left"))
        hi = int(np.searchsorted(s, s[gi] + ext, side="right"))
        goal = column_point(centre[gi], terrain, hfoot, H, Hmin, rz, top)
        jobs.append((b, lo, hi, goal, near.radius(lo, hi)))
    kw = dict(z0=z0, nz=nz, cz=cz, rz=rz, min_agl_m=Hmin, saturation_m=sat, ceiling_agl_m=top)
    with SetupsAhead(
        jobs,
        lambda job: piece_setup(centre[job[1] : job[2]], (job[3],), terrain, hfoot, r=job[4], **kw),
    ) as ahead:
        for k, (b, lo, hi, goal, rad) in enumerate(jobs):
            setup = ahead.get(k)
            try:
                pts, reg, ntube = plan_piece(
                    centre[lo:hi], start, goal, terrain, hfoot, r=rad, setup=setup, **kw
                )
            except InfeasibleError:
                alone = near.radius(lo, hi, alone=True)
                if np.array_equal(alone, rad):
                    raise
                # narrowed for parts of the path planned in other pieces, the tube was cut
                # (a bare chain of voxels beside a mast or a slope): narrowed for its own only
                log.info(
                    "smooth: the piece from (%.0f, %.0f) m is narrowed only for its own parts of the path "
                    "(%d points wider)",
                    start[0],
                    start[1],
                    int((alone > rad).sum()),
                )
                pts, reg, ntube = plan_piece(centre[lo:hi], start, goal, terrain, hfoot, r=alone, **kw)
            if b != last:
                pts = cut_at(pts, centre[b], centre[b + 1] - centre[b - 1], ext)
            regions.append(reg)
            tube_voxels += ntube
            pieces.append(pts if not pieces else pts[1:])
            start = pts[-1]

    return pieces, regions, tube_voxels


def piece_breaks(
    s: np.ndarray,
    corner_dist: np.ndarray,
    max_len: float,
    min_clear: float,
    split=(),
    split_clear: float | None = None,
) -> tuple[list[int], int]:
    """Indices of the joins between pieces (first and last point included), and how many
    ``split`` intervals could not be given one.

    A join lies at least ``min_clear`` metres of path from every corner. Every arc-length
    interval ``(lo, hi)`` of ``split`` holds a join where a point at least ``split_clear``
    (default ``min_clear``) from every corner exists in it: parts of the path that touch go to
    different pieces, with the fewest such joins (the intervals are stabbed in the order of their
    ends, each at its latest possible point). Between those, pieces are at most ``max_len`` long
    where such points exist, and never shorter than ``max_len / 4``.
    """
    n = len(s)
    cand = np.flatnonzero(corner_dist >= min_clear)
    cand_f = np.flatnonzero(corner_dist >= (min_clear if split_clear is None else split_clear))
    sc_f = s[cand_f]
    forced: list[int] = []
    missed = 0
    for lo_s, hi_s in sorted(split, key=lambda iv: iv[1]):
        if forced and lo_s < s[forced[-1]] < hi_s:
            continue
        k = int(np.searchsorted(sc_f, hi_s, side="left")) - 1
        if k >= 0 and sc_f[k] > lo_s:
            forced.append(int(cand_f[k]))
        else:
            missed += 1
    forced = sorted(set(forced))
    min_len = 0.25 * max_len
    out = [0]
    for end in forced + [n - 1]:
        c = cand[cand < end]
        sc = s[c]
        while s[end] - s[out[-1]] > max_len:
            cur = s[out[-1]]
            ok = c[(sc > cur + min_len) & (sc <= cur + max_len)]
            if ok.size:
                nxt = int(ok[-1])
            else:
                later = c[sc > cur + max_len]
                if not later.size:
                    break
                nxt = int(later[0])
            if s[end] - s[nxt] < min_len:
                break
            out.append(nxt)
        if end != out[-1]:
            out.append(end)
    return out, missed


def cut_at(pts: np.ndarray, join: np.ndarray, tangent: np.ndarray, near: float) -> np.ndarray:
    """``pts`` up to where it crosses the vertical plane through ``join`` normal to ``tangent``.

    Only crossings (from behind to ahead) within ``near`` metres of the join count; of those the
    nearest. The crossing point, interpolated, ends the returned polyline.
    """
    t = np.asarray(tangent[:2], float)
    t = t / np.hypot(t[0], t[1])
    proj = (pts[:, :2] - join[:2]) @ t
    k = np.flatnonzero((proj[:-1] < 0) & (proj[1:] >= 0)) + 1
    if k.size:
        w = proj[k] / (proj[k] - proj[k - 1])  # weight of the point behind
        c = w[:, None] * pts[k - 1] + (1.0 - w[:, None]) * pts[k]
        d = np.hypot(c[:, 0] - join[0], c[:, 1] - join[1])
        best = int(np.argmin(d))
        if d[best] <= near:
            return np.vstack([pts[: k[best]], c[best]])
    q = int(np.argmin(np.hypot(pts[:, 0] - join[0], pts[:, 1] - join[1])))
    log.debug("smooth: no crossing at the join (%.0f, %.0f) m; cut at the nearest point", join[0], join[1])
    return pts[: max(q, 1) + 1]


@dataclass(frozen=True)
class PieceSetup:
    """The part of a piece that does not depend on where it starts: its region, tube, free voxels
    and the velocity ``W`` (None when no tube voxel is free)."""

    reg: Region
    tube: np.ndarray
    free: np.ndarray
    usable: np.ndarray
    W: np.ndarray | None


def piece_setup(
    centre: np.ndarray,
    ends,
    terrain: Terrain,
    hfoot: FootprintMax,
    *,
    z0: float,
    nz: int,
    cz: float,
    r,
    rz: float,
    min_agl_m: float,
    saturation_m: float,
    ceiling_agl_m: float | None = None,
) -> PieceSetup:
    """Region around ``centre`` and the ``ends`` (the goal, and the start once known), tube, free
    voxels and ``W``: the saturated distance to the obstacles (tube wall, ground, ceiling)
    measured with the vertical spacing stretched by ``max(r) / rz``, the metric in which the
    tube's ellipsoids are balls (in the true metric a tube flatter than it is wide has a
    flat-topped ``W``, the ridge of an ellipse's distance map being a segment between its foci,
    on which the geodesic drifts sideways off the line)."""
    from fm2plan.numerics import fm2

    g = terrain.grid
    reg = tube_region(np.vstack([centre, *ends]), terrain, z0=z0, nz=nz, cz=cz, r=r, rz=rz)
    tube, free = tube_and_free(
        centre,
        terrain,
        hfoot,
        reg,
        z0=z0,
        cz=cz,
        r=r,
        rz=rz,
        min_agl_m=min_agl_m,
        ceiling_agl_m=ceiling_agl_m,
    )
    usable = tube & free
    W = None
    if usable.any():
        stretch = np.array([g.cell, g.cell, cz * max(float(np.max(r)), g.cell) / rz])
        W = fm2.velocity_map(free, spacing=stretch, saturation_m=saturation_m, mask=tube)
    return PieceSetup(reg, tube, free, usable, W)


class SetupsAhead:
    """The pieces' start-independent set-ups computed ahead in threads (:mod:`fm2plan.runtime.threads`)
    while this one plans the current piece; ``get(k)`` is piece k's (None with one thread)."""

    LOOKAHEAD = 2

    def __init__(self, jobs: list, make):
        from fm2plan.runtime.threads import threads

        self.jobs = jobs
        self.make = make
        self.n = threads() if len(jobs) > 1 else 1
        self.pool = None
        self.futures: dict = {}

    def __enter__(self) -> SetupsAhead:
        if self.n > 1:
            from concurrent.futures import ThreadPoolExecutor

            self.pool = ThreadPoolExecutor(max_workers=self.n - 1, thread_name_prefix="fm2plan-smooth")
        return self

    def __exit__(self, *exc) -> None:
        if self.pool is not None:
            for f in self.futures.values():
                f.cancel()
            self.pool.shutdown(wait=True)

    def get(self, k: int) -> PieceSetup | None:
        """Piece k's set-up (submitting the next ``LOOKAHEAD`` ones), None with one thread."""
        if self.pool is None:
            return None
        for i in range(k, min(k + 1 + self.LOOKAHEAD, len(self.jobs))):
            if i not in self.futures:
                self.futures[i] = self.pool.submit(self.make, self.jobs[i])
        return self.futures.pop(k).result()


def plan_piece(
    centre: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    terrain: Terrain,
    hfoot: FootprintMax,
    *,
    z0: float,
    nz: int,
    cz: float,
    r,
    rz: float,
    min_agl_m: float,
    saturation_m: float,
    ceiling_agl_m: float | None = None,
    setup: PieceSetup | None = None,
) -> tuple[np.ndarray, Region, int]:
    """FM² geodesic from ``start`` to ``goal`` inside the tube around ``centre`` (metric xyz).

    ``r`` is the tube radius at each centre point (or one value); ``W`` is made by
    :func:`piece_setup`, or taken from ``setup`` (made ahead without the start) when its region
    is the one with the start too (it is the same computation then).
    """
    from fm2plan.numerics import fm2

    g = terrain.grid
    kw = dict(
        z0=z0,
        nz=nz,
        cz=cz,
        r=r,
        rz=rz,
        min_agl_m=min_agl_m,
        saturation_m=saturation_m,
        ceiling_agl_m=ceiling_agl_m,
    )
    # the region of the tube and the goal; the start widens it only when its voxel is outside
    # (it lies in the tube, so hardly ever): the set-up made ahead without the start is then
    # the one needed
    reg = tube_region(np.vstack([centre, goal]), terrain, z0=z0, nz=nz, cz=cz, r=r, rz=rz)
    ends = (goal,)
    if not holds(reg, start, terrain, z0, cz):
        ends = (start, goal)
        reg = tube_region(np.vstack([centre, start, goal]), terrain, z0=z0, nz=nz, cz=cz, r=r, rz=rz)
    if setup is None or setup.reg != reg:
        setup = piece_setup(centre, ends, terrain, hfoot, **kw)
    tube, usable = setup.tube, setup.usable
    origin = np.array([g.x0 + reg.i0 * g.cell, g.y0 + reg.j0 * g.cell, z0 + reg.k0 * cz])
    h = np.array([g.cell, g.cell, cz])

    def cut(s_loc=None, g_loc=None):
        """Raise, naming the ceiling when the tube would be connected without it."""
        by_ceiling = False
        if ceiling_agl_m is not None:
            from scipy import ndimage

            _, free0 = tube_and_free(
                centre, terrain, hfoot, reg, z0=z0, cz=cz, r=r, rz=rz, min_agl_m=min_agl_m
            )
            ok0 = tube & free0
            if s_loc is None:
                by_ceiling = bool(ok0.any())
            else:
                lab, _ = ndimage.label(ok0)
                ends = [
                    tuple(np.clip(nearest(p / h).astype(int), 0, np.array(reg.shape) - 1))
                    for p in (s_loc, g_loc)
                ]
                by_ceiling = bool(lab[ends[0]] and lab[ends[0]] == lab[ends[1]])
        need = None
        if by_ceiling:
            from fm2plan.flight.band import band_of, ceiling_to_join

            band = band_of(terrain, min_agl_m=min_agl_m, ceiling_agl_m=ceiling_agl_m, cell_z_m=cz)
            ij = [tuple(int(v) for v in g.nearest_ij(p[0], p[1])) for p in (start, goal)]
            c, at = ceiling_to_join(band, ij[0], ij[1])
            x, y = g.ij_to_xy(*at)
            need = (c, (float(x), float(y)))
        raise_cut(start, goal, by_ceiling, need=need, min_agl_m=min_agl_m, ceiling_agl_m=ceiling_agl_m)

    if setup.W is None:
        cut()
    s_loc = snap_free(start - origin, usable, h)
    g_loc = snap_free(goal - origin, usable, h)
    D = fm2.arrival_map(setup.W, g_loc, spacing=h, mask=usable, stop_at=s_loc)
    si = tuple(np.clip(nearest(s_loc / h).astype(int), 0, np.array(reg.shape) - 1))
    if not np.isfinite(D[si]):
        cut(s_loc, g_loc)
    pts = fm2.geodesic(D, s_loc, g_loc, spacing=h, step=0.5)
    pts = pts + origin
    # exact joins: the first point is the start the caller gave (continuity between pieces)
    if np.any(np.abs(s_loc + origin - start) > 1e-9):
        pts = np.vstack([start, pts])
    return pts, reg, int(usable.sum())


def raise_cut(
    start: np.ndarray,
    goal: np.ndarray,
    by_ceiling: bool,
    *,
    need: tuple[float, tuple[float, float]] | None = None,
    min_agl_m: float = 0.0,
    ceiling_agl_m: float | None = None,
) -> None:
    """InfeasibleError for a tube whose ends are not connected, naming what cut it (``need``:
    the ceiling that would join the ends and where it is needed,
    :func:`fm2plan.flight.band.ceiling_to_join`)."""
    where = f"between ({start[0]:.0f}, {start[1]:.0f}) m and ({goal[0]:.0f}, {goal[1]:.0f}) m"
    if by_ceiling:
        works = ""
        if need is not None and ceiling_agl_m is not None and need[0] <= ceiling_agl_m:
            works = (
                " (a legal route exists off the path's tube: widen smoothing.tube_radius_m, or "
                "cut the zone there with airspace.no_fly)"
            )
        elif need is not None and math.isfinite(need[0]):
            c, (x, y) = need
            works = (
                f" (near ({x:.0f}, {y:.0f}) m it needs a band of {c - min_agl_m:.0f} m over "
                f"flight.min_agl_m: a ceiling of {c:.0f} m would work)"
            )
        at = need[1] if need is not None else (0.5 * (start[0] + goal[0]), 0.5 * (start[1] + goal[1]))
        raise InfeasibleError(
            f"no path under the ceiling {where}: the terrain rises faster than the band between "
            f"flight.min_agl_m and the ceiling allows{works}; raise airspace.ceiling_agl_m or "
            "lower flight.min_agl_m",
            "airspace.ceiling_agl_m",
            at=at,
        )
    raise InfeasibleError(
        f"the tube is cut by the terrain {where}; increase smoothing.tube_radius_m or "
        "flight.height_agl_m, or lower flight.min_agl_m",
        "smooth",
    )
