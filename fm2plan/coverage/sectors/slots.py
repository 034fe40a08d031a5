"""Zones cut into lane slots, and the pieces of a split made into sectors.

A zone's *slots* (:class:`ZoneSlots`, split Notes 1 of :func:`fm2plan.coverage.sectors.
split_sectors`) hold its one-team lanes in order along its medial axis and the cells nearest
each lane's station; a split assigns whole slots to teams, :func:`make_connected` makes every
team's piece of a zone one part, and :func:`owned_sectors` turns the cells' owners into
:class:`~fm2plan.coverage.sectors.estimate.Sector` values. The checks of the split's arguments
live here too.
"""

from __future__ import annotations

import itertools
import logging
import math
from dataclasses import dataclass

import numpy as np

from fm2plan.core.geometry import arc_length, path_length, points_at
from fm2plan.core.model import TRANSECT, Zone, Zones
from fm2plan.coverage.sectors.estimate import Sector, TeamTimeModel, survey_path
from fm2plan.errors import InputError, MissionError

log = logging.getLogger(__name__)

__all__ = [
    "ZoneSlots",
    "cell_xy",
    "cells_only",
    "check_inputs",
    "check_k",
    "check_launch",
    "make_connected",
    "nearest_order",
    "owned_sectors",
    "project",
    "sub_axis",
    "zone_dist",
    "zone_slots",
]


def cell_xy(zones: Zones, mask: np.ndarray) -> np.ndarray:
    """Centres of the cells of ``mask`` (nx, ny), (c, 2) metres, in ``np.nonzero`` order."""
    ii, jj = np.nonzero(mask)
    x, y = zones.grid.ij_to_xy(ii, jj)
    return np.column_stack([x, y])


def _boundary_xy(zones: Zones, mask: np.ndarray) -> np.ndarray:
    """Centres of a mask's edge cells (the least distance to it is reached there)."""
    from scipy.ndimage import binary_erosion

    edge = mask & ~binary_erosion(mask, border_value=0)
    return cell_xy(zones, edge if edge.any() else mask)


def _min_dist(a: np.ndarray, b: np.ndarray) -> float:
    from scipy.spatial import cKDTree

    if len(a) == 0 or len(b) == 0:
        return math.inf
    d, _ = cKDTree(b).query(a, k=1)
    return float(d.min())


def project(axis: np.ndarray, xy: np.ndarray, step_m: float) -> np.ndarray:
    """Arc length along an axis of the nearest point to each of ``xy`` (metres from the axis
    start, within ``step_m / 2``), the axis continued straight past both ends (negative before
    it, beyond its length after it); a closed axis is not continued.

    The skeleton ends every open axis with a straight segment along its end tangent: that is
    the continuation. The axis is resampled every ``step_m`` and each point takes the arc length
    of its nearest sample (``scipy.spatial.cKDTree``)."""
    from scipy.spatial import cKDTree

    from fm2plan.core.geometry import resample

    axis = np.asarray(axis, float)
    if len(xy) == 0 or path_length(axis) <= 0:
        return np.zeros(len(xy))
    reach = 0.0
    if not _closed(axis):
        reach = float(np.hypot(*np.ptp(np.vstack([xy, axis]), axis=0))) + step_m
        u0 = axis[0] - axis[1]
        u1 = axis[-1] - axis[-2]
        axis = np.vstack(
            [
                axis[0] + reach * u0 / max(np.linalg.norm(u0), 1e-12),
                axis,
                axis[-1] + reach * u1 / max(np.linalg.norm(u1), 1e-12),
            ]
        )
    dense = resample(axis, step_m)
    s = arc_length(dense)
    _, nearest = cKDTree(dense).query(xy, k=1)
    return s[nearest] - reach


def _closed(axis: np.ndarray) -> bool:
    return len(axis) > 2 and bool(np.allclose(axis[0], axis[-1]))


@dataclass
class ZoneSlots:
    """One zone cut into lane slots (split Notes 1): slot ``m`` holds the ``m``-th lane of the
    one-team zigzag along the axis and the cells whose projection on the axis is nearer its
    station than any other's."""

    zone: Zone
    mask: np.ndarray  # (nx, ny) bool
    ii: np.ndarray  # (c,) cell indices
    jj: np.ndarray
    t: np.ndarray  # (c,) arc length of each cell's projection on the axis, metres
    slot: np.ndarray  # (c,) slot of each cell
    bounds: np.ndarray  # (n + 1,) slot boundaries along the axis, metres
    lane_len: np.ndarray  # (n,) lane length (with the turnaround extensions), metres
    link: np.ndarray  # (n - 1,) link from lane m to lane m + 1, metres
    ends: np.ndarray  # (n, 2, 2) both ends of each lane, metres
    area: np.ndarray  # (n,) m²
    mass: float  # probability mass of the zone's cells
    edge_xy: np.ndarray  # centres of the zone's edge cells

    @property
    def n(self) -> int:
        return len(self.lane_len)

    @property
    def closed(self) -> bool:
        return _closed(np.asarray(self.zone.axis))


def zone_slots(zones: Zones, prob: np.ndarray, zone: Zone, model: TeamTimeModel) -> ZoneSlots:
    """``zone`` cut into lane slots (split Notes 1): its one-team zigzag's lanes ordered along
    its axis, each cell in the slot of the nearest station (a sliver without a lane: one empty
    lane at its middle)."""
    one = Zones(grid=zones.grid, labels=zones.labels, level=zones.level, zones=[zone])
    mask = zones.labels == zone.label
    ii, jj = np.nonzero(mask)
    xy = cell_xy(zones, mask)
    axis = np.asarray(zone.axis, float)
    t = project(axis, xy, 0.25 * zones.grid.cell)
    try:
        path = survey_path(one, model)
        seg = np.flatnonzero(path.kind[:-1] == TRANSECT)
        ends = np.stack([path.xy[seg], path.xy[seg + 1]], axis=1)  # (n, 2, 2)
    except InputError:  # no lane at all (a sliver): one empty lane at its middle
        c = xy.mean(axis=0)
        ends = np.array([[c, c]])
    station = project(axis, ends.mean(axis=1), 0.25 * zones.grid.cell)
    order = np.argsort(station, kind="stable")
    ends, station = ends[order], station[order]
    n = len(ends)
    mid = 0.5 * (station[1:] + station[:-1])
    w0 = station[1] - station[0] if n > 1 else model.lane_spacing_m
    w1 = station[-1] - station[-2] if n > 1 else model.lane_spacing_m
    bounds = np.concatenate([[station[0] - 0.5 * w0], mid, [station[-1] + 0.5 * w1]])
    slot = np.searchsorted(mid, t, side="right")
    # links: consecutive lanes are joined at their nearest ends (the zigzag's alternation)
    link = np.linalg.norm(ends[1:, :, None, :] - ends[:-1, None, :, :], axis=-1).min(axis=(1, 2))
    return ZoneSlots(
        zone=zone,
        mask=mask,
        ii=ii,
        jj=jj,
        t=t,
        slot=slot,
        bounds=bounds,
        lane_len=(
            np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)
            if model.path_timer is None
            else np.array([model.length_m(e) for e in ends])
        ),
        link=link,
        ends=ends,
        area=np.bincount(slot, minlength=n).astype(float) * zones.grid.cell_area,
        mass=float(prob[ii, jj].sum()),
        edge_xy=_boundary_xy(zones, mask),
    )


def cells_only(zones: Zones, prob: np.ndarray, zone: Zone) -> ZoneSlots:
    """A zone's cells and their projections on its axis, without lanes (one empty slot)."""
    mask = zones.labels == zone.label
    ii, jj = np.nonzero(mask)
    xy = cell_xy(zones, mask)
    t = project(np.asarray(zone.axis, float), xy, 0.25 * zones.grid.cell)
    c = xy.mean(axis=0)
    return ZoneSlots(
        zone=zone,
        mask=mask,
        ii=ii,
        jj=jj,
        t=t,
        slot=np.zeros(len(ii), np.intp),
        bounds=np.array([t.min(), t.max()]),
        lane_len=np.zeros(1),
        link=np.zeros(0),
        ends=np.array([[c, c]]),
        area=np.array([float(len(ii)) * zones.grid.cell_area]),
        mass=float(prob[ii, jj].sum()),
        edge_xy=_boundary_xy(zones, mask),
    )


def check_k(k, n_lanes: int | None) -> int:
    """``k`` as a number of teams, 1 .. ``n_lanes`` (when given); else a MissionError
    (``teams.count``)."""
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
        raise MissionError(f"must be a whole number of teams, got {k!r}", "teams.count")
    k = int(k)
    if k < 1:
        raise MissionError(f"must be >= 1, got {k}", "teams.count")
    if n_lanes is not None and k > n_lanes:
        raise MissionError(
            f"{k} teams but the zones hold only {n_lanes} lane(s) at this "
            "spacing: a sector needs at least one",
            "teams.count",
        )
    return k


def check_launch(launch_xy, k: int) -> list:
    """One launch site per team as ``(x, y)`` floats or None; else a MissionError
    (``teams.launch``)."""
    if launch_xy is None:
        return [None] * k
    sites = list(launch_xy)
    if len(sites) != k:
        raise MissionError(
            f"{len(sites)} launch site(s) for {k} teams: give one per team "
            "(None for a team that starts in the air)",
            "teams.launch",
        )
    out = []
    for p in sites:
        if p is None:
            out.append(None)
            continue
        q = np.asarray(p, float).reshape(-1)
        if q.shape != (2,) or not np.all(np.isfinite(q)):
            raise MissionError(f"a launch site must be a finite (x, y) point, got {p!r}", "teams.launch")
        out.append((float(q[0]), float(q[1])))
    return out


def check_inputs(zones: Zones, prob) -> np.ndarray:
    """``prob`` as a float array on the zones' grid, with at least one zone; else an
    InputError (``sectors``)."""
    prob = np.asarray(prob, float)
    if prob.shape != zones.grid.shape:
        raise InputError(f"prob has shape {prob.shape}, the grid {zones.grid.shape}", "sectors")
    if not zones.zones:
        raise InputError("no zone to split", "sectors")
    return prob


def zone_dist(slots: list[ZoneSlots]) -> np.ndarray:
    """Least distance between the edge cells of every two zones, (Z, Z) metres."""
    Z = len(slots)
    d = np.zeros((Z, Z))
    for a, b in itertools.combinations(range(Z), 2):
        d[a, b] = d[b, a] = _min_dist(slots[a].edge_xy, slots[b].edge_xy)
    return d


def nearest_order(dist: np.ndarray, start: int) -> tuple[int, ...]:
    """The zones in nearest-neighbour order from ``start`` on the distances ``dist`` (ties to
    the lower index)."""
    order, left = [start], set(range(len(dist))) - {start}
    while left:
        nxt = min(left, key=lambda b: (dist[order[-1], b], b))
        order.append(nxt)
        left.discard(nxt)
    return tuple(order)


def sub_axis(axis: np.ndarray, lo: float, hi: float, *, extend: bool) -> np.ndarray:
    """The part of a polyline between arc lengths ``lo < hi``; beyond its ends (``lo < 0`` or
    ``hi > L``) continued straight along its end segments when ``extend``, else clipped."""
    axis = np.asarray(axis, float)
    s = arc_length(axis)
    L = s[-1]
    a, b = max(lo, 0.0), min(hi, L)
    pts = [points_at(axis, [a], s), axis[(s > a) & (s < b)], points_at(axis, [b], s)]
    if extend and lo < 0:
        u = axis[0] - axis[1]
        pts.insert(0, (axis[0] - lo * u / max(np.linalg.norm(u), 1e-12))[None])
    if extend and hi > L:
        u = axis[-1] - axis[-2]
        pts.append((axis[-1] + (hi - L) * u / max(np.linalg.norm(u), 1e-12))[None])
    out = np.vstack(pts)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(out, axis=0), axis=1) > 1e-9])
    return out[keep]


def make_connected(owner: np.ndarray, slots: list[ZoneSlots]) -> None:
    """Split Notes 5, in place: every (team, zone) piece one 8-connected part; stray parts go to
    the neighbouring team they touch most."""
    from scipy import ndimage

    from fm2plan.coverage.zones import CONNECTIVITY

    structure = np.ones((3, 3), bool) if CONNECTIVITY == 8 else None
    for _ in range(64):
        moved = False
        for s in slots:
            i0, i1 = s.ii.min(), s.ii.max() + 1
            j0, j1 = s.jj.min(), s.jj.max() + 1
            zm = s.mask[i0:i1, j0:j1]
            own = owner[i0:i1, j0:j1]  # a view: edits land in owner
            for team in np.unique(own[zm]):
                lab, n = ndimage.label(zm & (own == team), structure=structure)
                if n <= 1:
                    continue
                sizes = ndimage.sum_labels(np.ones_like(lab), lab, np.arange(1, n + 1))
                keep = 1 + int(np.argmax(sizes))
                for c in range(1, n + 1):
                    if c == keep:
                        continue
                    part = lab == c
                    ring = ndimage.binary_dilation(part, structure=structure) & zm & ~part
                    nb = own[ring]
                    nb = nb[nb != team]
                    if len(nb):
                        vals, counts = np.unique(nb, return_counts=True)
                        own[part] = vals[np.argmax(counts)]
                        moved = True
        if not moved:
            return
    log.warning("sectors: some pieces are still in several parts after 64 passes")


def owned_sectors(
    zones: Zones, prob: np.ndarray, slots: list[ZoneSlots], owner: np.ndarray, k: int, axis_of
) -> list[Sector]:
    """Split Notes 6: one Sector per team from the cells' owners (``estimated_s`` NaN)."""
    from fm2plan.coverage.zones import zone_outline

    grid = zones.grid
    out = []
    for team in range(k):
        labels = np.zeros(grid.shape, np.int32)
        pieces = []
        for zi, s in enumerate(slots):
            sel = owner[s.ii, s.jj] == team
            if not sel.any():
                continue
            mask = np.zeros(grid.shape, bool)
            mask[s.ii[sel], s.jj[sel]] = True
            axis = None if sel.all() else axis_of(team, zi, s)
            if axis is None:
                axis, outline = s.zone.axis, s.zone.outline
            else:
                outline = zone_outline(mask, grid)
            share = float(prob[mask].sum()) / s.mass if s.mass > 0 else float(sel.mean())
            label = len(pieces) + 1
            labels[mask] = label
            pieces.append(
                Zone(
                    label=label,
                    area_m2=float(sel.sum()) * grid.cell_area,
                    poa=s.zone.poa * share,
                    axis=axis,
                    outline=outline,
                )
            )
        sz = Zones(grid=grid, labels=labels, level=zones.level, zones=pieces, excluded_poa=0.0)
        out.append(
            Sector(
                team=team,
                zones=sz,
                area_m2=sum(p.area_m2 for p in pieces),
                poa=sum(p.poa for p in pieces),
                estimated_s=math.nan,
            )
        )
    return out
