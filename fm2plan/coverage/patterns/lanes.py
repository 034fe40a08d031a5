"""A zone's own lane spacing: the paper's transects zone by zone (``coverage.budget_s``)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from fm2plan.core.model import Zones
from fm2plan.coverage.patterns.zigzag import zone_transects
from fm2plan.errors import InputError

__all__ = ["zone_lanes"]


def zone_lanes(
    zones: Zones,
    spacing: dict[int, float],
    *,
    turnaround_m: float = 0.0,
    forbidden: np.ndarray | None = None,
) -> tuple[list[int], list[np.ndarray]]:
    """The transects of the zones in ``spacing``, each at its own spacing
    (:func:`~fm2plan.coverage.patterns.zigzag.zone_transects` zone by zone); the other zones
    have none. Same returns as ``zone_transects``."""
    labels: list[int] = []
    trs: list[np.ndarray] = []
    for z in zones.zones:
        s = spacing.get(int(z.label))
        if s is None:
            continue
        try:
            lab, tr = zone_transects(
                replace(zones, zones=[z]), float(s), turnaround_m=turnaround_m, forbidden=forbidden
            )
        except InputError:  # no usable transect at this spacing
            continue
        labels += lab
        trs += tr
    if not labels:
        raise InputError("no zone with effort under the budget has a usable transect", "coverage.budget_s")
    return labels, trs
