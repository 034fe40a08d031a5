"""Several teams at once: the search zones split into sectors balanced on flight time.

The zones of :func:`fm2plan.coverage.zones.skeleton` are split into ``K`` sectors, one per team.
The sectors **tile** the zones (every zone cell belongs to exactly one sector); a sector holds one
connected piece of every zone it flies (several whole disjoint zones, part of one, or the end of
one and the start of the next); and the split balances the teams' *estimated mission times*
(:func:`estimate_time_s`: the lanes, links and hops of the sector's own zigzag at cruise speed,
turns, transit from the team's launch site, sorties), not their areas. Every sector is a
:class:`~fm2plan.core.model.Zones` of its own, one zone (with its medial axis) per piece, that the
existing stages plan as a mission of its own (:func:`fm2plan.coverage.patterns.zigzag.zigzag` lays its
lanes perpendicular to the pieces' axes).

A tiling, not a strip between sectors
-------------------------------------
Zones are cut only *between two lanes of the one-team plan*: across the medial axis, half-way
between two of the zigzag's stations. A cut piece's axis is the parent axis over its lanes and on
past its cuts (:func:`split_sectors` Notes 6), so its own zigzag lays the same lanes at the same
stations as the one-team zigzag. The lanes of two neighbouring sectors are then parallel to
their cut, one lane spacing apart across it, and the union of the sectors' lanes is the one-team
plan's lanes: the union's coverage is the one-team coverage and nothing is flown twice. A strip
of ``gap_m`` removed along each cut would lose its probability instead. When ``gap_m`` (the
minimum separation plus the formation's width) exceeds the lane spacing, the lanes on either side
of a cut are closer than ``gap_m`` by
:func:`separation_strip_m`: the split still tiles (coverage first), says so in a warning, and
those lanes must then be flown at different times (or the lanes widened).
:func:`path_separation_m` measures the separation the sectors' paths keep.

The package: :mod:`~fm2plan.coverage.sectors.estimate` (the time estimate and the measures of a
split), :mod:`~fm2plan.coverage.sectors.slots` (lane slots, the checks, the sectors from the
cells' owners), :mod:`~fm2plan.coverage.sectors.partition` (the chain and its partition) and
:mod:`~fm2plan.coverage.sectors.split` (:func:`split_sectors`). It imports numpy (scipy,
shapely and the skeleton and zigzag stages lazily).
"""

from fm2plan.coverage.sectors.estimate import (
    PathTimer,
    Sector,
    TeamTimeModel,
    balance,
    estimate_time_s,
    path_separation_m,
    separation_strip_m,
)
from fm2plan.coverage.sectors.split import split_sectors

__all__ = [
    "PathTimer",
    "Sector",
    "TeamTimeModel",
    "balance",
    "estimate_time_s",
    "path_separation_m",
    "separation_strip_m",
    "split_sectors",
]
