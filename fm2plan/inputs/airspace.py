"""Airspace inputs: no-fly zones and obstacles from GeoJSON files, on the metric planning frame.

One input, one module (STYLE rule 11): ``airspace.no_fly`` and ``airspace.obstacles`` name GeoJSON
files (RFC 7946: WGS 84 longitude, latitude) that are read and validated here, at the edge, and
returned as metric geometry in the planning CRS of the mission's
:class:`~fm2plan.core.terrain.Terrain`.

- **No-fly zones**: Polygon and MultiPolygon features (holes allowed). No UAV ever enters them,
  at any altitude, transit included; the search zones are clipped by them.
- **Obstacles**: Point features (a mast, a wind turbine) with ``properties.height_m`` (above the
  ground) and optional ``radius_m`` (default 30), and LineString features (a power line) with
  ``height_m``: parts of the 3D occupancy every UAV keeps at least ``min_separation_m`` from.

Every error is an :class:`~fm2plan.errors.InputError` naming the file and the feature.

This module imports numpy and the standard library at import time; shapely on first use.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fm2plan.core.geometry import arc_length, points_at
from fm2plan.errors import InputError

__all__ = ["Airspace", "Obstacle", "read_airspace", "read_no_fly", "read_obstacles", "DEFAULT_RADIUS_M"]

#: Radius of a Point obstacle without ``radius_m``, metres.
DEFAULT_RADIUS_M = 30.0


@dataclass(frozen=True)
class Obstacle:
    """One obstacle in the planning frame.

    Parameters
    ----------
    kind : {"point", "line"}
        A mast or turbine (vertical cylinder) or a power line (its wires, a vertical wall of the
        line's width from the ground to its height).
    xy : ndarray, shape (n, 2), float64, metres
        The point (n = 1) or the line's vertices.
    height_m : float, metres
        Top above the ground.
    radius_m : float, metres
        Horizontal radius of the occupied volume around ``xy`` (0 for a line: the wires).
    name : str
        ``properties.name`` if given, else ``"obstacle <index>"``.
    """

    kind: str
    xy: np.ndarray
    height_m: float
    radius_m: float
    name: str


@dataclass(frozen=True)
class Airspace:
    """The mission's airspace on the planning frame.

    Parameters
    ----------
    no_fly : shapely geometry or None
        The union of the no-fly polygons, metres in the planning CRS.
    obstacles : tuple of Obstacle
    ceiling_agl_m : float or None
        ``airspace.ceiling_agl_m``.
    """

    no_fly: object | None = None
    obstacles: tuple[Obstacle, ...] = ()
    ceiling_agl_m: float | None = None

    def no_fly_mask(self, grid, *, margin_m: float = 0.0) -> np.ndarray:
        """Cells of a grid whose centre lies in a no-fly zone grown by ``margin_m``, (nx, ny) bool."""
        if self.no_fly is None:
            return np.zeros(grid.shape, dtype=bool)
        import shapely

        geom = self.no_fly.buffer(margin_m) if margin_m > 0 else self.no_fly
        X, Y = grid.mesh()
        return shapely.contains_xy(geom, X, Y) | shapely.intersects_xy(geom.boundary, X, Y)

    def obstacle_tops(self, terrain, clearance_m: float) -> np.ndarray | None:
        """Altitude every UAV keeps above, per planning cell, because of the obstacles.

        A cell whose centre lies within ``radius_m + clearance_m`` (plus half a cell diagonal)
        of an obstacle's axis (the point, or the wires sampled every half cell) gets
        ``base + height_m + clearance_m``, ``base`` the highest the ground can be read at the
        obstacle: the bilinear surface there (and the DEM's own over the cell,
        :meth:`~fm2plan.core.terrain.Terrain.bounds_at`) or the value of the cell that holds it
        (the DEM pixel's, where the grid is the DEM's), which differ by up to a metre on a
        slope; others -inf.
        Planning treats it as raised ground: a UAV flies over the obstacle with
        ``clearance_m`` to spare, or around it. None without obstacles.

        Returns
        -------
        ndarray, shape (nx, ny), float64, metres (altitude in the DEM's datum), or None.
        """
        if not self.obstacles:
            return None
        g = terrain.grid
        out = np.full(g.shape, -np.inf)
        half_diag = 0.5 * math.sqrt(2.0) * g.cell
        for ob in self.obstacles:
            pts = ob.xy
            if ob.kind == "line" and len(pts) > 1:
                s = arc_length(pts)
                q = np.linspace(0.0, s[-1], max(2, int(math.ceil(s[-1] / (0.5 * g.cell))) + 1))
                pts = points_at(pts, q, s)
            r = ob.radius_m + clearance_m + half_diag
            ci, cj = g.nearest_ij(pts[:, 0], pts[:, 1])
            base = np.maximum(terrain.bounds_at(pts[:, 0], pts[:, 1])[1], terrain.height[ci, cj])
            top = base + ob.height_m + clearance_m
            k = int(math.ceil(r / g.cell))
            for (x, y), t in zip(pts, top):
                ci, cj = int(round((x - g.x0) / g.cell)), int(round((y - g.y0) / g.cell))
                i0, i1 = max(ci - k, 0), min(ci + k + 1, g.nx)
                j0, j1 = max(cj - k, 0), min(cj + k + 1, g.ny)
                if i0 >= i1 or j0 >= j1:
                    continue
                xs = g.x0 + g.cell * np.arange(i0, i1)
                ys = g.y0 + g.cell * np.arange(j0, j1)
                near = (xs[:, None] - x) ** 2 + (ys[None, :] - y) ** 2 <= r * r
                out[i0:i1, j0:j1] = np.where(near, np.maximum(out[i0:i1, j0:j1], t), out[i0:i1, j0:j1])
        return out

    def in_no_fly(self, x, y) -> np.ndarray:
        """True where metric points lie inside (or on the edge of) a no-fly zone."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        if self.no_fly is None:
            return np.zeros(np.broadcast(x, y).shape, dtype=bool)
        import shapely

        return shapely.intersects_xy(self.no_fly, x, y)


def read_airspace(cfg, terrain) -> Airspace:
    """The airspace of a mission (``mission.airspace``) on the terrain's planning frame.

    A file none of whose features lies on the planning grid is refused (a file made for
    another place, or longitude and latitude swapped): one line naming the key and both extents
    in lon/lat. A file of a whole region, some of its features far away, is taken."""
    no_fly = read_no_fly(cfg.no_fly, terrain) if cfg.no_fly is not None else None
    obstacles = read_obstacles(cfg.obstacles, terrain) if cfg.obstacles is not None else ()
    g = terrain.grid
    x0, y0, x1, y1 = g.bounds
    if no_fly is not None:
        import shapely

        if not no_fly.intersects(shapely.box(x0, y0, x1, y1)):
            _off_grid("airspace.no_fly", "no-fly zone", cfg.no_fly, terrain)
    if obstacles:
        near = [
            ob
            for ob in obstacles
            if np.any(
                (ob.xy[:, 0] >= x0 - ob.radius_m)
                & (ob.xy[:, 0] <= x1 + ob.radius_m)
                & (ob.xy[:, 1] >= y0 - ob.radius_m)
                & (ob.xy[:, 1] <= y1 + ob.radius_m)
            )
        ]
        if not near:
            _off_grid("airspace.obstacles", "obstacle", cfg.obstacles, terrain)
    return Airspace(no_fly=no_fly, obstacles=obstacles, ceiling_agl_m=cfg.ceiling_agl_m)


def file_extent_lonlat(path, what: str) -> tuple[float, float, float, float]:
    """The lon/lat box ``(west, south, east, north)`` of every position in a GeoJSON file's
    features (read as given, not validated: :func:`read_no_fly` / :func:`read_obstacles` do)."""
    pts = []

    def walk(c):
        if isinstance(c, (list, tuple)) and len(c) >= 2 and all(isinstance(v, (int, float)) for v in c[:2]):
            pts.append((float(c[0]), float(c[1])))
        elif isinstance(c, (list, tuple)):
            for v in c:
                walk(v)

    for f in _features(Path(path), what):
        walk((f.get("geometry") or {}).get("coordinates"))
    if not pts:
        raise InputError(f"no {what} position in the file", str(path))
    a = np.array(pts)
    return float(a[:, 0].min()), float(a[:, 1].min()), float(a[:, 0].max()), float(a[:, 1].max())


def check_on_dem(cfg, dem_boxes) -> None:
    """``validate``'s check of the airspace files against the DEM's lon/lat extent (its tiles'
    boxes): a file none of whose features lies on the DEM is refused, naming the key and both
    extents; a position outside lon/lat ranges too."""
    from fm2plan.inputs.raster import lonlat_boxes_overlap, lonlat_extent_text

    for key, what, path in (
        ("airspace.no_fly", "no-fly zones", cfg.no_fly),
        ("airspace.obstacles", "obstacles", cfg.obstacles),
    ):
        if path is None:
            continue
        box = file_extent_lonlat(path, what)
        if box[1] < -90.0 or box[3] > 90.0 or box[0] < -180.0 or box[2] > 360.0:
            raise InputError(
                f"{key}: coordinates must be longitude, latitude in degrees (RFC 7946)", str(path)
            )
        if dem_boxes and not any(lonlat_boxes_overlap(box, d) for d in dem_boxes):
            d = tuple(f(b[i] for b in dem_boxes) for i, f in enumerate((min, min, max, max)))
            raise InputError(
                f"{key}: none of the {what} lies on the DEM: the file's features span "
                f"{lonlat_extent_text(box)}; the DEM {lonlat_extent_text(d)}",
                str(path),
            )


def _off_grid(key: str, what: str, path, terrain) -> None:
    """Raise: no feature of the file at ``key`` lies on the planning grid (both extents named)."""
    lon = np.array(file_extent_lonlat(path, what))[[0, 2]]
    lat = np.array(file_extent_lonlat(path, what))[[1, 3]]
    g = terrain.grid
    x0, y0, x1, y1 = g.bounds
    t = np.linspace(0.0, 1.0, 21)
    gx = np.concatenate([x0 + (x1 - x0) * t, x0 + (x1 - x0) * t, x0 + 0 * t, x1 + 0 * t])
    gy = np.concatenate([y0 + 0 * t, y1 + 0 * t, y0 + (y1 - y0) * t, y0 + (y1 - y0) * t])
    glon, glat = terrain.to_lonlat(gx, gy)
    raise InputError(
        f"{key}: no {what} lies on the planning grid: the file's features span lon {lon.min():.5f} to "
        f"{lon.max():.5f}, lat {lat.min():.5f} to {lat.max():.5f}; the grid lon {np.min(glon):.5f} to "
        f"{np.max(glon):.5f}, lat {np.min(glat):.5f} to {np.max(glat):.5f}",
        str(path),
    )


def read_no_fly(path, terrain):
    """No-fly polygons of a GeoJSON file as one metric shapely geometry.

    Parameters
    ----------
    path : str or Path
        GeoJSON FeatureCollection (or a single Feature) of Polygon / MultiPolygon features,
        RFC 7946 longitude / latitude.
    terrain : Terrain
        Its planning CRS is the target frame (:meth:`Terrain.from_lonlat`).

    Returns
    -------
    shapely Polygon or MultiPolygon, metres; self-intersecting rings are repaired
    (``shapely.make_valid``).

    Raises
    ------
    InputError
        Not GeoJSON, no polygon, another geometry type, coordinates outside lon/lat ranges.
    """
    import shapely
    from shapely.geometry import MultiPolygon, Polygon

    path = Path(path)
    polys = []
    for i, f in enumerate(_features(path, "no-fly zones")):
        g = f.get("geometry") or {}
        kind = g.get("type")
        where = f"{path} (feature {i})"
        if kind == "Polygon":
            rings_list = [g.get("coordinates")]
        elif kind == "MultiPolygon":
            rings_list = g.get("coordinates")
        else:
            raise InputError(f"no-fly zones must be Polygon or MultiPolygon features, not {kind}", where)
        if not isinstance(rings_list, list) or not rings_list:
            raise InputError("polygon without coordinates", where)
        for rings in rings_list:
            if not isinstance(rings, list) or not rings:
                raise InputError("polygon without rings", where)
            metric = [_metric(ring, terrain, where, min_points=4) for ring in rings]
            polys.append(Polygon(metric[0], metric[1:]))
    if not polys:
        raise InputError("no no-fly polygon in the file", str(path))
    geom = shapely.make_valid(MultiPolygon(polys) if len(polys) > 1 else polys[0])
    geom = shapely.unary_union(
        [p for p in getattr(geom, "geoms", [geom]) if p.geom_type in ("Polygon", "MultiPolygon")]
    )
    if geom.is_empty or geom.area <= 0:
        raise InputError("the no-fly polygons have no area", str(path))
    return geom


def read_obstacles(path, terrain) -> tuple[Obstacle, ...]:
    """Obstacles of a GeoJSON file (Point and LineString features with ``height_m``).

    Parameters
    ----------
    path : str or Path
        GeoJSON FeatureCollection (or a single Feature), RFC 7946 longitude / latitude. Points
        may have ``radius_m`` (> 0, default :data:`DEFAULT_RADIUS_M`); lines are taken as wires.
    terrain : Terrain

    Returns
    -------
    tuple of Obstacle

    Raises
    ------
    InputError
        Not GeoJSON, a feature of another type, a missing or non-positive ``height_m``, a bad
        ``radius_m``, coordinates outside lon/lat ranges (the message names the feature).
    """
    path = Path(path)
    out = []
    for i, f in enumerate(_features(path, "obstacles")):
        g = f.get("geometry") or {}
        kind = g.get("type")
        props = f.get("properties") or {}
        where = f"{path} (feature {i})"
        name = str(props.get("name", f"obstacle {i}"))
        height = _positive(props.get("height_m"), "height_m", where)
        if kind == "Point":
            xy = _metric([g.get("coordinates")], terrain, where, min_points=1)
            r = props.get("radius_m", DEFAULT_RADIUS_M)
            out.append(Obstacle("point", xy, height, _positive(r, "radius_m", where), name))
        elif kind == "LineString":
            xy = _metric(g.get("coordinates"), terrain, where, min_points=2)
            out.append(Obstacle("line", xy, height, 0.0, name))
        else:
            raise InputError(f"obstacles must be Point or LineString features, not {kind}", where)
    if not out:
        raise InputError("no obstacle in the file", str(path))
    return tuple(out)


# ---------------------------------------------------------------------------------------------
# helpers


def _features(path: Path, what: str) -> list[dict]:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{what} file not found", str(path)) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise InputError(f"{what} file is not GeoJSON: {str(e).splitlines()[0]}", str(path)) from None
    if not isinstance(doc, dict):
        raise InputError(f"{what} file is not GeoJSON (no object)", str(path))
    if doc.get("type") == "Feature":
        return [doc]
    if doc.get("type") != "FeatureCollection" or not isinstance(doc.get("features"), list):
        raise InputError(f"{what} file is not a GeoJSON FeatureCollection", str(path))
    feats = doc["features"]
    for i, f in enumerate(feats):
        if not isinstance(f, dict) or f.get("type") != "Feature":
            raise InputError("not a GeoJSON Feature", f"{path} (feature {i})")
    return feats


def _positive(v, key: str, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise InputError(f"{key} must be a number > 0 (got {v!r})", where)
    return float(v)


def _metric(coords, terrain, where: str, *, min_points: int) -> np.ndarray:
    """Lon/lat positions -> metric (n, 2) in the planning CRS, validated."""
    try:
        a = np.asarray(coords, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("coordinates must be [lon, lat] positions", where) from None
    if a.ndim != 2 or a.shape[1] < 2 or len(a) < min_points or not np.all(np.isfinite(a)):
        raise InputError(f"coordinates must be at least {min_points} [lon, lat] positions", where)
    lon, lat = a[:, 0], a[:, 1]
    if np.any(np.abs(lat) > 90.0) or np.any(lon < -180.0) or np.any(lon > 360.0):
        raise InputError("coordinates must be longitude, latitude in degrees (RFC 7946)", where)
    x, y = terrain.from_lonlat(lon, lat)
    return np.column_stack([x, y])
