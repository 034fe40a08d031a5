"""What a flight keeps clear of, as one value: the surface bounds, the no-fly cells, the obstacles.

A :class:`Clearance` is built once per (one-team) mission from its inputs
(:func:`fm2plan.plan.team.clearance`) and read by every stage that shapes or checks a path, so
the no-fly zones are rasterised once at each of their margins and the obstacles' tops once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Clearance", "no_fly_margins_m", "widest_offset_m"]


def widest_offset_m(offsets) -> float:
    """Horizontal reach of the formation's farthest slot from the leader, metres (0 alone).

    Parameters
    ----------
    offsets : sequence of (back, right, up), metres
        The formation's slots.
    """
    return max((math.hypot(o[0], o[1]) for o in offsets), default=0.0)


def no_fly_margins_m(cell_m: float, offsets, tube_radius_m: float) -> tuple[float, float, float]:
    """How far the no-fly zones are grown, metres: ``(zones, flight, transit)``.

    Every margin holds half a cell diagonal (so a point whose nearest cell is free is outside
    the zones). The zones and the links between lanes keep the formation's room around its
    lanes besides (the widest offset, the tube radius and a cell); the transits and the sites'
    runways the widest offset and a cell (the formation shrinks by the walls); the smoothing
    and the formation stages (``flight``) nothing more.
    """
    margin = 0.5 * math.sqrt(2.0) * cell_m
    widest = widest_offset_m(offsets)
    return (margin + (widest + tube_radius_m + cell_m), margin, margin + (widest + cell_m))


@dataclass(frozen=True)
class Clearance:
    """Surface bounds, no-fly cells at their margins, obstacle tops and height limits.

    Parameters
    ----------
    min_agl_m : float, metres
        The least height over the surface (``flight.min_agl_m``).
    ceiling_agl_m : float or None, metres
        The greatest height over the surface (``airspace.ceiling_agl_m``), None: none.
    height_lo, height_hi : ndarray, shape (nx, ny), float64, or None
        The DEM's own bounds under each planning cell (:class:`fm2plan.core.terrain.Terrain`).
    no_fly_zones : ndarray, shape (nx, ny), bool, or None
        No-fly cells grown by the room the formation keeps around its lanes (zones, zigzag
        links; :func:`no_fly_margins_m`); None without no-fly zones.
    no_fly_flight : ndarray, shape (nx, ny), bool, or None
        No-fly cells grown by half a cell diagonal (smoothing, formation).
    no_fly_transit : ndarray, shape (nx, ny), bool, or None
        No-fly cells grown by the widest offset and a cell (transits, the sites' runways).
    obstacle_top : ndarray, shape (nx, ny), float64, or None, metres
        The altitude every UAV keeps above, per cell, because of the obstacles (with
        ``min_separation_m`` to spare); None without obstacles.
    """

    min_agl_m: float
    ceiling_agl_m: float | None = None
    height_lo: np.ndarray | None = None
    height_hi: np.ndarray | None = None
    no_fly_zones: np.ndarray | None = None
    no_fly_flight: np.ndarray | None = None
    no_fly_transit: np.ndarray | None = None
    obstacle_top: np.ndarray | None = None
