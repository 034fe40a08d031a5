"""An independent checker of a surface leader's formation (issue 28), sharing no code with fm2plan.

It reads only the output CSV rows (``lon``, ``lat``, ``alt_m``, ``t_s``, ``depth_m``) and the DEM
GeoTIFF (rasterio), projects lon/lat to the DEM's CRS itself and samples the DEM by its own
bilinear interpolation between pixel centres. Between rows the vehicles move linearly (as the rows
are read): every check is made on the rows and on points every quarter pixel between them.

Checks (each returns the worst value found, the caller compares with the limit):

- :func:`ship_coast_distance`: the ship's least distance from land (the bilinear DEM at or above
  the sea level, supersampled every quarter pixel) and its largest distance from the sea surface;
- :func:`depth_band`: a submarine's least depth below the surface and least height above the seabed;
- :func:`min_separation_3d`: the least 3D distance between any two vehicles, exact between rows;
- :func:`rates`: a vehicle's largest 3D speed, climb and descent rates between rows;
- :func:`max_accel`: its largest 3D acceleration, from the velocities of consecutive segments;
- :func:`min_turn_radius`: the ship's tightest turn, circles through points along its track.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np


class Dem:
    """A single-band north-up GeoTIFF and its bilinear surface between pixel centres."""

    def __init__(self, path: Path):
        import rasterio

        with rasterio.open(path) as ds:
            self.z = ds.read(1).astype(np.float64)
            self.crs = ds.crs
            t = ds.transform
        assert t.b == 0 and t.d == 0 and t.e < 0, "north-up DEM expected"
        self.west, self.north, self.dx, self.dy = t.c, t.f, t.a, -t.e

    def bilinear(self, x, y) -> np.ndarray:
        x, y = np.asarray(x, float), np.asarray(y, float)
        c = (x - self.west) / self.dx - 0.5
        r = (self.north - y) / self.dy - 0.5
        rows, cols = self.z.shape
        c = np.clip(c, 0, cols - 1)
        r = np.clip(r, 0, rows - 1)
        c0 = np.minimum(np.floor(c).astype(int), cols - 2)
        r0 = np.minimum(np.floor(r).astype(int), rows - 2)
        fc, fr = c - c0, r - r0
        z = self.z
        top = z[r0, c0] * (1 - fc) + z[r0, c0 + 1] * fc
        bot = z[r0 + 1, c0] * (1 - fc) + z[r0 + 1, c0 + 1] * fc
        return top * (1 - fr) + bot * fr

    def to_xy(self, lon, lat) -> tuple[np.ndarray, np.ndarray]:
        from rasterio.warp import transform

        lon, lat = np.asarray(lon, float).tolist(), np.asarray(lat, float).tolist()
        x, y = transform("EPSG:4326", self.crs, lon, lat)
        return np.asarray(x), np.asarray(y)


def read_rows(path: Path) -> dict[str, np.ndarray]:
    """The CSV's numeric columns by name."""
    with open(path, newline="") as f:
        rd = csv.DictReader(f)
        rows = list(rd)
        names = rd.fieldnames
    return {k: np.array([float(r[k]) for r in rows]) for k in names if k not in ("phase",)}


def positions(rows, dem: Dem) -> tuple[np.ndarray, np.ndarray]:
    """Times (n,) and positions (n, 3) in the DEM's CRS (x, y from lon/lat; z = alt_m)."""
    x, y = dem.to_xy(rows["lon"], rows["lat"])
    return rows["t_s"], np.column_stack([x, y, rows["alt_m"]])


def densify(p: np.ndarray, step: float) -> np.ndarray:
    """The rows and points at most ``step`` apart on the straight segments between them."""
    out = [p[:1]]
    for a, b in zip(p[:-1], p[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(b[:2] - a[:2]) / step)))
        f = np.arange(1, n + 1)[:, None] / n
        out.append(a + f * (b - a))
    return np.vstack(out)


def ship_coast_distance(p: np.ndarray, dem: Dem, sea: float) -> tuple[float, float]:
    """(least distance from land, metres; largest |alt - sea|, metres) of the ship's path."""
    from scipy.spatial import cKDTree

    step = 0.25 * dem.dx
    rows, cols = dem.z.shape
    xs = dem.west + dem.dx * 0.5 + np.arange(0, cols - 1 + 1e-9, 0.25) * dem.dx
    ys = dem.north - dem.dy * 0.5 - np.arange(0, rows - 1 + 1e-9, 0.25) * dem.dy
    X, Y = np.meshgrid(xs, ys)
    land = dem.bilinear(X.ravel(), Y.ravel()) >= sea
    q = densify(p, step)
    off = float(np.abs(p[:, 2] - sea).max())
    if not land.any():
        return float("inf"), off
    tree = cKDTree(np.column_stack([X.ravel()[land], Y.ravel()[land]]))
    d, _ = tree.query(q[:, :2])
    # the nearest land sample is at most half a sample diagonal beyond the coast
    return float(d.min()) - 0.5 * np.sqrt(2) * step, off


def depth_band(p: np.ndarray, dem: Dem, sea: float) -> tuple[float, float]:
    """(least depth below the surface, least height above the seabed), metres, on the rows and
    between them."""
    q = densify(p, 0.25 * dem.dx)
    return float((sea - q[:, 2]).min()), float((q[:, 2] - dem.bilinear(q[:, 0], q[:, 1])).min())


def min_separation_3d(tracks: list[tuple[np.ndarray, np.ndarray]]) -> float:
    """The least distance between any two vehicles, exact for linear motion between rows (the
    tracks share their row times)."""
    best = np.inf
    for i in range(len(tracks)):
        for j in range(i + 1, len(tracks)):
            (ta, a), (tb, b) = tracks[i], tracks[j]
            assert np.allclose(ta, tb), "tracks on one time base expected"
            d0 = (a - b)[:-1]
            v = (a - b)[1:] - d0
            vv = (v * v).sum(1)
            tau = np.where(vv > 0, np.clip(-(d0 * v).sum(1) / np.where(vv > 0, vv, 1), 0, 1), 0)
            m = np.linalg.norm(d0 + tau[:, None] * v, axis=1)
            best = min(best, float(m.min()), float(np.linalg.norm(a[-1] - b[-1])))
    return best


def rates(t: np.ndarray, p: np.ndarray) -> tuple[float, float, float]:
    """(largest 3D speed, climb rate, descent rate) between rows, m/s."""
    dt = np.diff(t)
    ok = dt > 0
    d = np.diff(p, axis=0)[ok] / dt[ok, None]
    return float(np.linalg.norm(d, axis=1).max()), float(d[:, 2].max()), float(-d[:, 2].min())


def max_accel(t: np.ndarray, p: np.ndarray) -> float:
    """The largest 3D acceleration, m/s²: the change of velocity between consecutive segments over
    the time between their midpoints."""
    dt = np.diff(t)
    ok = dt > 0
    t, p = np.r_[t[:1], t[1:][ok]], np.vstack([p[:1], p[1:][ok]])
    v = np.diff(p, axis=0) / np.diff(t)[:, None]
    mid = 0.5 * (t[1:] + t[:-1])
    if len(v) < 2:
        return 0.0
    return float((np.linalg.norm(np.diff(v, axis=0), axis=1) / np.diff(mid)).max())


def min_turn_radius(p: np.ndarray, step: float = 5.0) -> float:
    """The smallest radius of the circles through three consecutive points ``step`` metres apart
    along the horizontal track (linear between rows), metres."""
    xy = p[:, :2]
    d = np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    s = np.arange(0.0, d[-1], step)
    q = np.column_stack([np.interp(s, d, xy[:, 0]), np.interp(s, d, xy[:, 1])])
    a, b, c = q[:-2], q[1:-1], q[2:]
    ab, bc, ca = (np.linalg.norm(u, axis=1) for u in (b - a, c - b, a - c))
    cross = np.abs((b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0])
    r = ab * bc * ca / np.maximum(2.0 * cross, 1e-12)
    return float(r.min()) if len(r) else float("inf")
