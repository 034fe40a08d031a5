"""Small lon/lat steps on a sphere of the mean degree length (for directions, not positions).

Positions are reprojected at the edges with the grid's CRS (rule 3); this helper only turns a
short metric step into degrees, to project a direction through the planning CRS.
"""

from __future__ import annotations

import math

__all__ = ["METRES_PER_DEGREE", "lonlat_step"]

#: Metres per degree of latitude (and of longitude at the equator).
METRES_PER_DEGREE = 111_320.0


def lonlat_step(lat_deg: float, bearing_deg: float, distance_m: float) -> tuple[float, float]:
    """``(dlon, dlat)``, degrees: a step of ``distance_m`` at ``lat_deg`` along the direction
    ``bearing_deg`` (counter-clockwise from east), on a sphere of :data:`METRES_PER_DEGREE`."""
    a = math.radians(bearing_deg)
    dlat = distance_m * math.sin(a) / METRES_PER_DEGREE
    dlon = distance_m * math.cos(a) / (METRES_PER_DEGREE * max(math.cos(math.radians(lat_deg)), 1e-6))
    return dlon, dlat
