"""Probability inputs: a probability-of-containment raster or a samples table, on the grid.

One input, one module (STYLE rule 11): this module reads and validates the mission's
``probability`` files -- a raster in any CRS and scale, or a CSV of lon/lat or x/y points with
optional weights -- and returns them on the planning grid (or in the planning frame) of a
:class:`fm2plan.core.terrain.Terrain`; :func:`probability_extent_lonlat` gives the lon/lat box
that sizes that grid. Rasters are still opened in one place, :mod:`fm2plan.inputs.raster`: its
:func:`~fm2plan.inputs.raster.open_raster` and :func:`~fm2plan.inputs.raster.read_band` and its
CRS, footprint and warp helpers are used here.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np

from fm2plan.errors import InputError
from fm2plan.inputs.raster import (
    is_geographic,
    open_raster,
    outer_bounds,
    outline_points,
    pixel_size_m,
    read_band,
    warp_to_grid,
)

log = logging.getLogger(__name__)


def read_probability_raster(path, grid, *, return_outside: bool = False):
    """Read a probability-of-containment raster onto the planning grid.

    Parameters
    ----------
    path : str or Path
        GeoTIFF, any CRS (including 0–360 longitudes), any scale (probabilities, percent,
        0–255, counts); band 1 is used.
    grid : Grid
        The planning grid.

    return_outside : bool
        Also return the share of the raster's mass that lies outside the grid.

    Returns
    -------
    prob : ndarray, shape (nx, ny), float64
        Probability mass per planning cell, ``[ix, iy]``, non-negative, summing to 1.
    outside : float
        Only with ``return_outside``: the share of the raster's own mass (density × area) beyond
        the grid, in [0, 1).

    Raises
    ------
    InputError
        Missing or unreadable file, no CRS, a negative value, no overlap with the grid, or no
        positive mass on it.

    Notes
    -----
    1. Nodata and NaN become 0; a negative value (other than nodata) is an error: a probability
       cannot be negative, and clipping it silently would hide a wrong file or nodata value.
    2. Values are taken as probability *per source pixel*. For a geographic raster, pixel area
       shrinks with cos(latitude), so values are divided by cos(latitude) first to get a
       quantity proportional to density.
    3. Reprojection onto the grid: ``average`` when the source pixels are less than half a
       planning cell (downsampling), else ``bilinear``; outside the raster the grid gets 0.
    4. Normalised to sum 1 on the grid (the share beyond it is returned with ``return_outside``;
       the outputs warn when more than 5 % of the probability lies beyond the grid).
    """
    path = Path(path)
    arr, transform, src_crs, _ = read_band(path, what="probability raster")
    valid = arr[~np.isnan(arr)]
    if valid.size and valid.min() < 0:
        raise InputError(f"probability raster has negative values (min {float(valid.min()):g})", str(path))
    arr = np.where(np.isfinite(arr) & (arr > 0), arr, 0.0)
    if not (arr > 0).any():
        raise InputError("probability raster has no positive value", str(path))
    rows = arr.shape[0]
    if src_crs.is_geographic:
        lat = transform.f + transform.e * (np.arange(rows) + 0.5)
        coslat = np.cos(np.radians(np.clip(lat, -89.9, 89.9)))
        arr = arr / coslat[:, None]
    px_m = pixel_size_m(transform, arr.shape, src_crs)
    gxmin, gymin, gxmax, gymax = grid.bounds
    sxmin, symin, sxmax, symax = outer_bounds(transform, arr.shape, src_crs, grid.crs)
    if sxmin >= gxmax or sxmax <= gxmin or symin >= gymax or symax <= gymin:
        raise InputError("probability raster does not overlap the planning grid", str(path))
    method = "average" if px_m < 0.5 * grid.cell else "bilinear"
    prob = warp_to_grid(arr, transform, src_crs, grid, resampling=method, fill=0.0)
    prob = np.where(np.isfinite(prob) & (prob > 0), prob, 0.0)
    total = prob.sum()
    if not total > 0:
        raise InputError("probability raster has no positive mass on the planning grid", str(path))
    # share of the raster's own mass that fell outside the grid (in density × area units)
    src_mass = arr.sum() * px_m * px_m
    kept = total * grid.cell_area
    outside = min(max(1.0 - kept / src_mass, 0.0), 1.0) if src_mass > 0 else 0.0
    return (prob / total, outside) if return_outside else prob / total


def read_samples(path, crs, terrain, *, return_weights: bool = False):
    """Read probability samples (e.g. drift-model particles) as metric points.

    Parameters
    ----------
    path : str or Path
        CSV with a header row. Columns ``lon,lat`` (degrees; in ``crs`` if it is geographic,
        else EPSG:4326) or ``x,y`` (in ``crs``), optionally ``weight`` (> 0). Other columns are
        ignored; blank lines and lines starting with ``#`` are skipped.
    crs : str
        CRS of ``x,y`` columns (``probability.samples_crs``).
    terrain : Terrain
        Its planning CRS is the target frame.
    return_weights : bool
        Also return the weights (ones when there is no ``weight`` column).

    Returns
    -------
    xy : ndarray, shape (n, 2), float64
        Points in the planning CRS, metres.
    weights : ndarray, shape (n,), float64
        Only with ``return_weights``.

    Raises
    ------
    InputError
        Missing/unreadable file, no usable header, or a bad row (file and line are named).
    """
    a, b, w, kind = _read_sample_table(Path(path))
    src = _samples_crs(kind, crs)
    from rasterio.warp import transform as _tx

    if kind == "lonlat":
        a = np.where(a > 180.0, a - 360.0, a)
    x, y = _tx(src, terrain.grid.crs, a.tolist(), b.tolist())
    xy = np.column_stack([np.asarray(x, float), np.asarray(y, float)])
    if not np.isfinite(xy).all():
        raise InputError(f"samples cannot be transformed to {terrain.grid.crs}", str(path))
    outside = int((~terrain.grid.contains(xy[:, 0], xy[:, 1])).sum())
    if outside:
        log.warning("%s: %d of %d samples lie outside the planning grid", Path(path).name, outside, len(xy))
    return (xy, w) if return_weights else xy


def check_on_dem(prob_cfg, dem) -> None:
    """The probability input overlaps the DEM (or one of its tiles), from the headers (and the
    samples' table) only: ``validate`` and ``run`` refuse it with the same line, both extents in
    lon/lat, before any planning.

    Parameters
    ----------
    prob_cfg : fm2plan.mission.ProbabilityConfig
    dem : path-like or sequence of them
        ``terrain.dem``.

    Raises
    ------
    InputError
        ``probability.<raster|samples|gaussians> does not overlap the DEM: ...`` naming both
        extents (the file named for a raster or samples).
    """
    from fm2plan.inputs.raster import extent_lonlat, lonlat_boxes_overlap, lonlat_extent_text, raster_paths

    dems = [extent_lonlat(p, "DEM") for p in raster_paths(dem)]
    if not dems:
        return
    box = probability_extent_lonlat(prob_cfg)
    if any(lonlat_boxes_overlap(box, d) for d in dems):
        return
    d = (min(b[0] for b in dems), min(b[1] for b in dems), max(b[2] for b in dems), max(b[3] for b in dems))
    if prob_cfg.raster is not None:
        key, what, where = "probability.raster", "the raster spans", str(prob_cfg.raster)
    elif prob_cfg.samples is not None:
        key, what, where = "probability.samples", "the samples span", str(prob_cfg.samples)
    else:
        key, what, where = "probability.gaussians", "the Gaussians' 4-sigma ellipses span", None
    raise InputError(
        f"{key} does not overlap the DEM: {what} {lonlat_extent_text(box)}; the DEM {lonlat_extent_text(d)}",
        where,
    )


def probability_extent_lonlat(prob_cfg) -> tuple[float, float, float, float]:
    """Lon/lat box of a probability input (sizes a flat-surface grid).

    Parameters
    ----------
    prob_cfg : fm2plan.mission.ProbabilityConfig

    Returns
    -------
    (lon_min, lat_min, lon_max, lat_max) : tuple of float, degrees
        Raster: its bounds (densified edges). Samples: their bounding box. Gaussians: the bounding
        boxes of each component's 4-sigma ellipse (metres turned to degrees at the mean:
        1° latitude = 111 320 m, 1° longitude = 111 320·cos(lat) m). Longitudes are −180..180
        unless the input's lie beyond 180 (0–360 inputs keep their convention).
    """
    from rasterio.warp import transform as _tx

    if prob_cfg.raster is not None:
        path = Path(prob_cfg.raster)
        with open_raster(path, "probability raster") as src:
            if src.crs is None:
                raise InputError("probability raster has no CRS", str(path))
            lon, lat = outline_points(
                src.transform, (src.height, src.width), src.crs, "EPSG:4326", centres=False
            )
            if src.crs.is_geographic and src.bounds.right > 180.0:
                lon = np.where(lon < 0.0, lon + 360.0, lon)
        return _box(lon, lat)
    if prob_cfg.samples is not None:
        a, b, _, kind = _read_sample_table(Path(prob_cfg.samples))
        src = _samples_crs(kind, prob_cfg.samples_crs)
        if kind == "lonlat" and is_geographic(src):
            return _box(a, b)
        lon, lat = _tx(src, "EPSG:4326", a.tolist(), b.tolist())
        return _box(np.asarray(lon), np.asarray(lat))
    if prob_cfg.gaussians:
        lons, lats = [], []
        crs = prob_cfg.gaussians_crs
        for g in prob_cfg.gaussians:
            mx, my = g.mean
            if not is_geographic(crs):
                (mx,), (my,) = _tx(crs, "EPSG:4326", [mx], [my])
            # half-sizes of the 4-sigma ellipse's bounding box, metres (east, north)
            s1, s2 = g.sigma_m
            a = math.radians(g.angle_deg)
            rx = 4.0 * math.hypot(s1 * math.cos(a), s2 * math.sin(a))
            ry = 4.0 * math.hypot(s1 * math.sin(a), s2 * math.cos(a))
            dlat = ry / 111320.0
            dlon = rx / (111320.0 * max(math.cos(math.radians(my)), 1e-3))
            lons += [mx - dlon, mx + dlon]
            lats += [my - dlat, my + dlat]
        return _box(np.asarray(lons), np.clip(np.asarray(lats), -90.0, 90.0))
    raise InputError("probability needs a raster, gaussians or samples", "probability")


# ---------------------------------------------------------------------------------------------
# helpers


def _read_sample_table(path: Path):
    """CSV -> (a, b, weights, kind) with kind ``lonlat`` or ``xy``."""
    import csv

    if not path.is_file():
        raise InputError("samples file not found", str(path))
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read samples: {e}", str(path)) from None
    rows = [(i + 1, r) for i, r in enumerate(csv.reader(text.splitlines()))]
    rows = [(n, r) for n, r in rows if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")]
    if not rows:
        raise InputError("samples file is empty", str(path))
    hline, header = rows[0]
    names = [c.strip().lower() for c in header]
    if "lon" in names and "lat" in names:
        kind, ka, kb = "lonlat", names.index("lon"), names.index("lat")
    elif "x" in names and "y" in names:
        kind, ka, kb = "xy", names.index("x"), names.index("y")
    else:
        raise InputError(
            f"line {hline}: header needs columns lon,lat or x,y (got {','.join(names)})", str(path)
        )
    kw = names.index("weight") if "weight" in names else None
    a, b, w = [], [], []
    for n, r in rows[1:]:
        try:
            va = float(r[ka])
            vb = float(r[kb])
            vw = float(r[kw]) if kw is not None else 1.0
        except (IndexError, ValueError):
            raise InputError(
                f"line {n}: expected numbers in columns "
                f"{names[ka]},{names[kb]}{',weight' if kw is not None else ''}",
                str(path),
            ) from None
        if not (math.isfinite(va) and math.isfinite(vb) and math.isfinite(vw)):
            raise InputError(f"line {n}: values must be finite", str(path))
        if kind == "lonlat" and not (-90.0 <= vb <= 90.0 and -180.0 <= va <= 360.0):
            raise InputError(f"line {n}: lon/lat out of range ({va}, {vb})", str(path))
        if vw <= 0:
            raise InputError(f"line {n}: weight must be > 0", str(path))
        a.append(va)
        b.append(vb)
        w.append(vw)
    if not a:
        raise InputError("samples file has a header but no rows", str(path))
    return np.asarray(a), np.asarray(b), np.asarray(w), kind


def _samples_crs(kind: str, crs) -> str:
    if kind == "lonlat":
        return crs if crs and is_geographic(crs) else "EPSG:4326"
    return crs


def _box(lon, lat) -> tuple[float, float, float, float]:
    lon = np.asarray(lon, float)
    lat = np.asarray(lat, float)
    ok = np.isfinite(lon) & np.isfinite(lat)
    if not ok.any():
        raise InputError("probability input has no finite coordinates")
    return (float(lon[ok].min()), float(lat[ok].min()), float(lon[ok].max()), float(lat[ok].max()))


def samples_on_grid(xy, weights, grid) -> tuple[np.ndarray, float]:
    """Weighted samples as probability mass per cell of ``grid`` (nearest cell centre).

    Parameters
    ----------
    xy : ndarray, shape (n, 2), float64, metres
        Points in the grid's CRS.
    weights : ndarray, shape (n,), float64, or None
        Their weights (ones when None).
    grid : Grid

    Returns
    -------
    prob : ndarray, shape (nx, ny), float64
        The samples' share in each cell (sums to ``1 - outside``).
    outside : float
        The share of the samples' weight beyond the grid.
    """
    xy = np.asarray(xy, np.float64)
    w = np.ones(len(xy)) if weights is None else np.asarray(weights, np.float64)
    inside = grid.contains(xy[:, 0], xy[:, 1])
    i, j = grid.nearest_ij(xy[inside, 0], xy[inside, 1])
    prob = np.zeros(grid.shape)
    np.add.at(prob, (i, j), w[inside])
    total = float(w.sum())
    return prob / total, float(w[~inside].sum()) / total
