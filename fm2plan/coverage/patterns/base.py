"""The :class:`Pattern` protocol and the registry of patterns."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from fm2plan.core.model import Path2D, Zones

__all__ = ["PATTERNS", "Pattern", "PosPattern", "ZigzagPattern", "pattern_for"]


class Pattern(Protocol):
    """A route over the search zones.

    ``route`` returns a :class:`~fm2plan.core.model.Path2D` whose ``kind`` marks the lanes
    (``TRANSECT``) and the links (``TRANSIT``), on the zones' planning grid (metres).
    """

    name: str

    def route(
        self,
        zones: Zones,
        *,
        lane_spacing_m: float,
        start_xy=None,
        turnaround_m: float = 0.0,
        forbidden: np.ndarray | None = None,
        prob: np.ndarray | None = None,
        path_timer=None,
    ) -> Path2D:
        """The route over ``zones`` with lanes ``lane_spacing_m`` apart (``prob``: probability
        per planning cell, and ``path_timer``: the flight time of a polyline, for the patterns
        that order by probability per second)."""


@dataclass(frozen=True)
class ZigzagPattern:
    """The paper's pattern (§3.1 steps 4-6): :func:`fm2plan.coverage.patterns.zigzag.zigzag`."""

    name: str = "paper"

    def route(
        self,
        zones: Zones,
        *,
        lane_spacing_m: float,
        start_xy=None,
        turnaround_m: float = 0.0,
        forbidden: np.ndarray | None = None,
        prob: np.ndarray | None = None,
        path_timer=None,
    ) -> Path2D:
        from fm2plan.coverage.patterns.zigzag import zigzag

        return zigzag(
            zones,
            lane_spacing_m=lane_spacing_m,
            start_xy=start_xy,
            turnaround_m=turnaround_m,
            forbidden=forbidden,
        )


@dataclass(frozen=True)
class PosPattern:
    """The zones' densest ground first, in the order of least expected time to detection:
    :func:`fm2plan.coverage.patterns.pos.pos_route` (``prob`` required; ``start_lanes``: a
    piece's densest lanes tried as its first, :data:`fm2plan.coverage.patterns.pos.START_LANES`;
    ``levels``: the density levels the lanes are cut at, None: the best of
    :data:`~fm2plan.coverage.patterns.pos.LEVEL_CHOICES`, ``()`` flies every zone whole;
    ``zone_spacing``: each zone's own lane spacing, the zones not in it not flown,
    :func:`fm2plan.coverage.budget.stone_allocation`; ``lane_angles``: zones flown in straight
    lanes at a heading, :func:`fm2plan.coverage.patterns.contours.contour_angles`)."""

    name: str = "pos"
    start_lanes: int | None = None  # None: START_LANES
    levels: tuple[float, ...] | None = None  # None: the best of LEVEL_CHOICES
    zone_spacing: tuple[tuple[int, float], ...] | None = None  # (label, spacing): coverage.budget_s
    lane_angles: tuple[tuple[int, float], ...] = ()  # (label, heading in degrees): contours.contour_angles

    def route(
        self,
        zones: Zones,
        *,
        lane_spacing_m: float,
        start_xy=None,
        turnaround_m: float = 0.0,
        forbidden: np.ndarray | None = None,
        prob: np.ndarray | None = None,
        path_timer=None,
    ) -> Path2D:
        from fm2plan.coverage.patterns.pos import pos_route

        if prob is None:
            raise ValueError("the pos pattern needs the probability per cell (prob)")
        return pos_route(
            zones,
            lane_spacing_m=lane_spacing_m,
            prob=prob,
            start_xy=start_xy,
            turnaround_m=turnaround_m,
            forbidden=forbidden,
            path_timer=path_timer,
            **({} if self.start_lanes is None else {"start_lanes": self.start_lanes}),
            **({} if self.levels is None else {"levels": tuple(self.levels)}),
            **({} if self.zone_spacing is None else {"zone_spacing": dict(self.zone_spacing)}),
            **({"lane_angles": dict(self.lane_angles)} if self.lane_angles else {}),
        )


PATTERNS: dict[str, Pattern] = {"paper": ZigzagPattern(), "pos": PosPattern()}


def pattern_for(name: str = "paper") -> Pattern:
    """The registered pattern called ``name`` (KeyError names the known ones)."""
    try:
        return PATTERNS[name]
    except KeyError:
        raise KeyError(f"unknown coverage pattern {name!r}; known: {', '.join(PATTERNS)}") from None
