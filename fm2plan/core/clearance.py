"""What a flight keeps clear of, as one value: the surface bounds, the no-fly cells, the obstacles.

A :class:`Clearance` is built once per (one-team) mission from its inputs
(:func:`fm2plan.plan.team.build_clearance`) and passed whole to every stage that shapes or checks a
path (:func:`fm2plan.flight.smooth.smooth`, :func:`fm2plan.flight.formation.formation`), so the
no-fly zones are rasterised once at each of their margins and the obstacles' tops once. Callers
without a mission (tests, benchmarks) make one with :meth:`Clearance.over`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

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

    The world a plan must respect, as one value: the stages take a ``clearance`` instead of
    loose ``min_agl_m`` / ``ceiling_agl_m`` / ``forbidden`` / ``obstacle_top`` keywords, and read
    ``min_agl_m``, ``ceiling_agl_m``, ``no_fly_flight`` and ``obstacle_top`` from it.

    The ceiling lives here, not in :class:`fm2plan.core.envelope.Envelope`: it is a rule of the
    airspace (``airspace.ceiling_agl_m``), a height over the surface like ``min_agl_m``, not
    something the vehicle can or cannot fly, and the smooth stage, which takes no envelope,
    needs it as much as the formation. The report still lists it in its ``envelope`` section
    (:class:`fm2plan.io.report.Limits` carries it there), so the report's bytes did not change.

    The surface bounds are the terrain's own arrays (:meth:`over` takes them from it): the
    stages keep reading them from the :class:`~fm2plan.core.terrain.Terrain`, whose
    ``height_at`` and ``surface_bounds`` use them, so that one array is read, not two copies
    that could disagree.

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
    band : fm2plan.flight.band.Band or None
        Under a ceiling, the band of every cell, its walls (cliffs higher than the band; they
        are in the ``no_fly_*`` masks, grown by the same margins) and the pieces they cut the
        grid into; None without a ceiling.
    """

    min_agl_m: float
    ceiling_agl_m: float | None = None
    height_lo: np.ndarray | None = None
    height_hi: np.ndarray | None = None
    no_fly_zones: np.ndarray | None = None
    no_fly_flight: np.ndarray | None = None
    no_fly_transit: np.ndarray | None = None
    obstacle_top: np.ndarray | None = None
    band: Any = None

    @classmethod
    def over(
        cls,
        terrain,
        *,
        min_agl_m: float,
        ceiling_agl_m: float | None = None,
        no_fly=None,
        obstacle_top: np.ndarray | None = None,
        band: Any = None,
    ) -> Clearance:
        """The clearance over ``terrain`` with these limits, no-fly cells and obstacle tops.

        One code path: :func:`fm2plan.plan.team.build_clearance` calls it with the mission's
        values (its no-fly zones rasterised at each margin, its obstacles' tops), tests and
        benchmarks with their own.

        Parameters
        ----------
        terrain : Terrain
            The planning surface; its bounds (``height_lo`` / ``height_hi``) are taken as they are.
        min_agl_m : float, metres
            The least height over the surface.
        ceiling_agl_m : float or None, metres
            The greatest height over the surface; None: none.
        no_fly : ndarray (nx, ny) bool, or tuple of three of them, or None
            The no-fly cells: one mask used at every margin (a caller that has rasterised its
            zones once), or ``(zones, flight, transit)`` grown at the margins of
            :func:`no_fly_margins_m`; None: no no-fly zones. Taken as given (the stages check
            their shape).
        obstacle_top : ndarray (nx, ny) float64 or None, metres
            Altitude to keep above per cell because of the obstacles (-inf where none).
        band : fm2plan.flight.band.Band or None
            The band under the ceiling (:func:`fm2plan.flight.band.band_of`), kept as given
            (its walls already in ``no_fly``).

        Returns
        -------
        Clearance
        """
        if no_fly is None:
            zones = flight = transit = None
        elif isinstance(no_fly, tuple):
            zones, flight, transit = no_fly
        else:
            zones = flight = transit = no_fly
        return cls(
            min_agl_m=min_agl_m,
            ceiling_agl_m=ceiling_agl_m,
            height_lo=terrain.height_lo,
            height_hi=terrain.height_hi,
            no_fly_zones=zones,
            no_fly_flight=flight,
            no_fly_transit=transit,
            obstacle_top=obstacle_top,
            band=band,
        )
