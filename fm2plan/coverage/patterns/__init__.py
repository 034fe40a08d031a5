"""Coverage patterns: a :class:`Pattern` turns the search zones into one ground route.

A pattern is one module here plus one line in :data:`PATTERNS`. Today's pattern is the paper's
zigzag (:mod:`fm2plan.coverage.patterns.zigzag`): transects across each zone's medial axis,
zones in the order of least length; ``pos`` (:mod:`fm2plan.coverage.patterns.pos`) flies the same
transects in the order of least expected time to detection. Fields2Cover adds a route order the same way
(``route_planning/spiral_order.h``: one small subclass of a base order).
"""

from __future__ import annotations

from fm2plan.coverage.patterns.base import PATTERNS, Pattern, PosPattern, ZigzagPattern, pattern_for

__all__ = ["PATTERNS", "Pattern", "PosPattern", "ZigzagPattern", "pattern_for"]
