"""Validation of the smooth stage's inputs: parameters named by their mission keys, the zigzag,
the heights it is lifted over."""

from __future__ import annotations

import math

import numpy as np

from fm2plan.core.model import TRANSECT, Path2D
from fm2plan.core.terrain import Terrain
from fm2plan.errors import InputError, MissionError

__all__ = ["check_heights", "check_params", "check_path"]


def check_params(height_agl_m, min_agl_m, cell_z_m, tube_radius_m, saturation_m, ceiling_agl_m=None) -> None:
    """MissionError, naming the mission key, for a parameter out of range: every length a
    finite number > 0, ``min_agl_m < height_agl_m``, a ceiling above ``min_agl_m``."""
    for _name, key, v in (
        ("height_agl_m", "flight.height_agl_m", height_agl_m),
        ("min_agl_m", "flight.min_agl_m", min_agl_m),
        ("cell_z_m", "terrain.cell_z_m", cell_z_m),
        ("tube_radius_m", "smoothing.tube_radius_m", tube_radius_m),
        ("saturation_m", "smoothing.saturation_m", saturation_m),
    ):
        if not (isinstance(v, (int, float, np.floating, np.integer)) and math.isfinite(v) and v > 0):
            raise MissionError(f"must be a number > 0, got {v!r}", key)
    if min_agl_m >= height_agl_m:
        raise MissionError(f"must be < flight.height_agl_m ({height_agl_m:g})", "flight.min_agl_m")
    if ceiling_agl_m is not None:
        c = ceiling_agl_m
        if not (isinstance(c, (int, float, np.floating, np.integer)) and math.isfinite(c) and c > min_agl_m):
            raise MissionError(
                f"must be a number > flight.min_agl_m ({min_agl_m:g}), got {c!r}", "airspace.ceiling_agl_m"
            )


def check_path(path: Path2D, terrain: Terrain) -> tuple[np.ndarray, np.ndarray]:
    """The zigzag's vertices (n >= 2, 2) float64 and kinds (n,), repeated vertices dropped;
    InputError when malformed, of zero length or outside the terrain grid."""
    xy = np.asarray(path.xy, dtype=float)
    if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) < 2:
        raise InputError(
            f"zigzag path must be an (n >= 2, 2) array of vertices, got shape {xy.shape}", "smooth"
        )
    if not np.all(np.isfinite(xy)):
        raise InputError("zigzag path has non-finite vertices", "smooth")
    kind = np.asarray(path.kind).reshape(-1)
    if kind.shape != (len(xy),):
        kind = np.full(len(xy), TRANSECT, np.int8)
    keep = np.concatenate([[True], np.any(np.diff(xy, axis=0) != 0, axis=1)])
    xy = xy[keep]
    kind = kind[keep]
    if len(xy) < 2:
        raise InputError("zigzag path has zero length", "smooth")
    inside = terrain.grid.contains(xy[:, 0], xy[:, 1])
    if not inside.all():
        k = int(np.flatnonzero(~inside)[0])
        raise InputError(
            f"zigzag vertex {k} ({xy[k, 0]:.1f}, {xy[k, 1]:.1f}) m lies outside the terrain grid", "smooth"
        )
    return xy, kind


def check_heights(terrain: Terrain, xy: np.ndarray, margin_m: float) -> None:
    """The heights within ``margin_m`` of the path's bounding box (all that the smoothing reads:
    its regions are the tube's, ``r`` plus two cells) are finite; the rest of the map is not
    read, and checking all of it would cost what a small search costs."""
    g = terrain.grid
    (i0, i1), (j0, j1) = g.nearest_ij(
        np.array([xy[:, 0].min() - margin_m, xy[:, 0].max() + margin_m]),
        np.array([xy[:, 1].min() - margin_m, xy[:, 1].max() + margin_m]),
    )
    if not np.isfinite(terrain.height[i0 : i1 + 1, j0 : j1 + 1]).all():
        raise InputError("terrain heights under the path are not all finite", "smooth")
