"""``<uav>.csv``: one row per trajectory sample.

Columns (header exactly ``t_s,x_m,y_m,lon,lat,alt_m,agl_m,rel_speed,speed_mps,vz_mps``):

========== ===================================================================== ========
column     meaning                                                               decimals
========== ===================================================================== ========
t_s        time since launch, seconds                                            3
x_m, y_m   easting / northing in the planning CRS (named in report.json), metres 3
lon, lat   WGS 84 degrees (EPSG:4326)                                            7
alt_m      altitude in the DEM's vertical datum, metres                          3
agl_m      height above the surface (max of the DEM and the sea), metres         2
rel_speed  recommended relative speed (FM² velocity at the UAV), 0..1            4
speed_mps  planned 3D speed from this row to the next, metres per second         3
vz_mps     planned vertical rate from this row to the next, metres per second    3
sortie     with a launch site: the sortie of the row, 1, 2, ...                  -
phase      with a launch site: takeoff, transit, survey, return, landing or       -
           ground (``flight.min_agl_m`` holds on every row but takeoff, landing
           and ground)
========== ===================================================================== ========

This module imports numpy and the standard library.
"""

from __future__ import annotations


import numpy as np

from itertools import chain

from ..model import PHASES, Track

__all__ = ["TRACK_COLUMNS", "SORTIE_COLUMNS", "track_csv"]

TRACK_COLUMNS = ("t_s", "x_m", "y_m", "lon", "lat", "alt_m", "agl_m", "rel_speed", "speed_mps",
                 "vz_mps")
_FORMATS = ("%.3f", "%.3f", "%.3f", "%.7f", "%.7f", "%.3f", "%.2f", "%.4f", "%.3f", "%.3f")
SORTIE_COLUMNS = ("sortie", "phase")


def track_csv(track: Track, terrain) -> str:
    """One UAV's track as CSV text (``\\n`` line ends, header first).

    Parameters
    ----------
    track : Track
        ``t`` (n,), ``xyz`` (n, 3), ``agl``, ``rel_speed``, ``speed_mps`` (n,), float64.
    terrain : Terrain
        For :meth:`to_lonlat` of the planning CRS.

    Returns
    -------
    str
    """
    xyz = np.asarray(track.xyz, dtype=np.float64)
    lon, lat = terrain.to_lonlat(xyz[:, 0], xyz[:, 1]) if len(xyz) else (np.zeros(0), np.zeros(0))
    cols = (track.t, xyz[:, 0], xyz[:, 1], lon, lat, xyz[:, 2], track.agl, track.rel_speed,
            track.speed_mps, track.vz_mps)
    cols = [np.asarray(c, dtype=np.float64) for c in cols]
    n = len(xyz)
    for name, c in zip(TRACK_COLUMNS, cols):
        if c.shape != (n,):
            raise ValueError(f"track {track.uav}: column {name} has shape {c.shape}, expected ({n},)")
    # one %-format of the whole table (no per-row Python loop): the same text as formatting
    # each value with its column's format
    if track.phase is None:
        row = ",".join(_FORMATS) + "\n"
        return ",".join(TRACK_COLUMNS) + "\n" + (row * n) % tuple(
            np.column_stack(cols).ravel().tolist())
    sortie = np.asarray(track.sortie, dtype=np.int64)
    phase = np.asarray(track.phase, dtype=np.int64)
    if sortie.shape != (n,) or phase.shape != (n,):
        raise ValueError(f"track {track.uav}: sortie/phase must have shape ({n},)")
    lists = [c.tolist() for c in cols] + [sortie.tolist(), np.array(PHASES)[phase].tolist()]
    row = ",".join(_FORMATS + ("%d", "%s")) + "\n"
    return (",".join(TRACK_COLUMNS + SORTIE_COLUMNS) + "\n"
            + (row * n) % tuple(chain.from_iterable(zip(*lists))))
