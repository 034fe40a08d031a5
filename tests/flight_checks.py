"""Independent checker of a ``fm2plan run`` output folder: is every trajectory flyable and safe?

:func:`check_run` measures, from the output files alone, what the issue-11 acceptance asks for and
returns the measured facts with a list of violations. It shares no algorithm with the planner: it
re-reads the DEM with rasterio and samples it with its own bilinear interpolation, measures the
envelope by finite differences of the CSV rows, the separation exactly between linearly moving
points, and the swath coverage on its own raster of the zones. From the project it reads only the
*limits* of the mission (``load_mission(path)``: its values and ``.envelope``, STYLE rule 12).

Checks (each violation is a string that starts with the check's name)
---------------------------------------------------------------------
``missing``         an expected file or column is absent (one ``<uav>.csv`` per UAV of the shape).
``time``            ``t_s`` not strictly increasing.
``outside_dem``     a row or segment sample more than half a DEM pixel outside the DEM (or on
                    nodata): its height cannot be verified.
``agl``             a row less than ``min_agl_m − 0.5 m`` over the surface (rows whose optional
                    ``phase`` is ``takeoff``, ``landing`` or ``ground`` are exempt).
``terrain``         a point of a segment between rows below the surface (each segment sampled at
                    half-pixel steps of the DEM; segments touching an exempt row are exempt).
``ceiling``         a row or segment sample more than ``ceiling_agl_m + 0.5 m`` over the surface.
``speed``           3D speed between consecutive rows > ``max_speed_mps`` × 1.005.
``climb``/``descent`` vertical rate > ``max_climb_mps`` / ``max_descent_mps`` × 1.005.
``accel``           |Δv| / Δt_mid of consecutive row velocities > ``max_accel_mps2`` × 1.02.
``min_speed``       fixed-wing: horizontal speed < ``min_speed_mps`` × 0.995 (exempt phases apart).
``lateral_accel``   fixed-wing: the part of Δv/Δt normal to the track > g·tan(``max_bank_deg``)
                    × 1.02.
``turn_radius``     fixed-wing: circumradius of three consecutive rows < v² / (1.02 g tan(bank)).
``separation``      two UAVs closer than ``min_separation_m`` at some instant (both tracks linear
                    between their rows, minimum over every interval of the union of their times).
``coverage``        the leader's swath keeps < 98 % of the zigzag's POC-weighted coverage; under
                    ``coverage.pattern: pos`` (the formation sweeps as one wide sensor) the union
                    of every UAV's swath keeps < 98 % of the zigzag's swept as wide as its
                    lanes are apart (the ``lane_spacing_m`` of its GeoJSON feature).
``lonlat``          the ``lon``/``lat`` columns are > 1 m from ``x_m``/``y_m`` in the report's CRS.
``agl_column``      the ``agl_m`` column differs from the height over the surface by > 10 m at the
                    90th percentile (the planner samples its own resampled grid; a seabed or a
                    feet-as-metres surface differs by tens to thousands of metres).
``precision``       the CSV's decimals are too coarse for the row spacing to verify the acceleration
                    (the median rounding allowance, below, exceeds half of ``max_accel_mps2``).

Rounding: every rate is judged on the bound the printed decimals allow (each column's decimals are
read from the file: ``t_s`` 1 ms, ``x_m``/``y_m`` 1 mm, ``alt_m`` 1 cm today). A limit is violated
only when even the most favourable unrounded values would break it, e.g. the speed is
``(|Δp| − e_p) / (Δt + e_t)`` with ``e_p``, ``e_t`` the largest rounding errors of a difference;
the relative tolerances above come on top. At rows 1/3 s apart this allows about 0.35 m/s² on the
acceleration and 0.04 m/s on a speed of 10 m/s; ``facts[...]['accel_allowance_mps2']`` reports it.

Surface: the DEM's heights (converted from feet / US survey feet when the band unit says so) raised
to ``max(DEM, sea_level_m)`` unless the mission says ``sea_level_m: null``; a flat mission's
constant. Bilinear between pixel centres, clamped to the edge pixels.

Coverage: the zones (``kind: zone`` polygons of ``mission.geojson``) are rasterised on a grid of
``lane / 10`` (2–10 m) cells; a cell is covered when its centre is within ``lane / 2`` of a
polyline (the leader's ``x_m``/``y_m`` rows, or each ``kind: zigzag`` line); each cell weighs the
probability density of the mission's own input there (raster value, Gaussian mixture or smoothed
sample histogram), never the planner's fitted mixture.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from fm2plan.coverage.sensors import lane_spacing_of

__all__ = [
    "check_run",
    "read_track",
    "min_distance_linear",
    "swath_mask",
    "Surface",
    "COVERAGE_RATIO",
    "AGL_TOL_M",
]

AGL_TOL_M = 0.5
SPEED_TOL = 1.005
ACCEL_TOL = 1.02
MIN_SPEED_TOL = 0.995
COVERAGE_RATIO = 0.98
#: how the coverage violations start: the leader's, and under pos the formation's
COVERAGE_ITEMS = ("coverage leader", "coverage formation")
LONLAT_TOL_M = 1.0
AGL_COLUMN_TOL_M = 10.0  # on the 90th percentile: the planner samples its own resampled grid
PRECISION_SHARE = 0.5  # median rounding allowance > this share of max_accel: unverified
EXEMPT_PHASES = ("takeoff", "landing", "ground")
REQUIRED = ("t_s", "x_m", "y_m", "lon", "lat", "alt_m", "agl_m")
_FT = {
    "ft": 0.3048,
    "foot": 0.3048,
    "feet": 0.3048,
    "international foot": 0.3048,
    "foot (international)": 0.3048,
    "intl foot": 0.3048,
    "us survey foot": 1200.0 / 3937.0,
    "us survey feet": 1200.0 / 3937.0,
    "us_survey_foot": 1200.0 / 3937.0,
    "ftus": 1200.0 / 3937.0,
    "us-ft": 1200.0 / 3937.0,
    "foot_us": 1200.0 / 3937.0,
    "us foot": 1200.0 / 3937.0,
}
_METRE = ("", "m", "metre", "meter", "metres", "meters")


def _warp(src, dst, x, y):
    """Transform coordinate arrays between CRSs (rasterio.warp); identity when equal."""
    from rasterio.crs import CRS
    from rasterio.warp import transform

    x = np.asarray(x, float)
    y = np.asarray(y, float)
    if CRS.from_user_input(src) == CRS.from_user_input(dst) or x.size == 0:
        return x, y
    tx, ty = transform(src, dst, x.ravel(), y.ravel())
    return np.reshape(np.asarray(tx, float), x.shape), np.reshape(np.asarray(ty, float), x.shape)


# ---------------------------------------------------------------------------------------------
# the surface


class Surface:
    """Height of the surface (metres) at planning-CRS points, read from the mission's own DEM.

    Parameters
    ----------
    terrain : fm2plan.mission.TerrainConfig
        ``dem`` (path) or ``flat`` (metres), and ``sea_level_m`` (None: no sea surface).
    crs : str
        The planning CRS of the points given to :meth:`__call__` (``report.json`` → ``crs``).
    """

    def __init__(self, terrain, crs: str):
        self.crs = crs
        self.sea = terrain.sea_level_m
        self.flat = terrain.flat
        self.unit = "metre"
        self.step_m = math.inf
        if terrain.dem is None:
            return
        import rasterio

        dems = (terrain.dem,) if isinstance(terrain.dem, (str, Path)) else tuple(terrain.dem)
        if len(dems) != 1:
            raise NotImplementedError("the checker reads one DEM file, not tiles")
        with rasterio.open(dems[0]) as src:
            h = src.read(1).astype(np.float64)
            nodata = src.nodata
            unit = (src.units[0] or "").strip() if src.units else ""
            self.dem_crs = src.crs
            self.inv = ~src.transform
            t = src.transform
            self.geographic = bool(src.crs.is_geographic)
            self.lon360 = self.geographic and src.bounds.right > 180.0
            lat = 0.5 * (src.bounds.top + src.bounds.bottom)
        if nodata is not None:
            h[h == nodata] = np.nan
        key = unit.lower()
        if key in _FT:
            h *= _FT[key]
        elif key not in _METRE:
            raise ValueError(f"{terrain.dem}: unknown vertical unit {unit!r}")
        self.unit = unit or "metre"
        self.h = h
        dx, dy = math.hypot(t.a, t.d), math.hypot(t.b, t.e)
        if self.geographic:
            dx *= 111_320.0 * math.cos(math.radians(lat))
            dy *= 111_320.0
        self.step_m = 0.5 * min(dx, dy)  # half a pixel: the segment sampling step

    def ground(self, x, y) -> np.ndarray:
        """DEM height (metres, NaN outside the DEM by more than half a pixel or on nodata)."""
        x = np.asarray(x, float)
        if self.flat is not None:
            return np.full(x.shape, float(self.flat))
        X, Y = _warp(self.crs, self.dem_crs, x, y)
        if self.lon360:
            X = np.where(X < 0.0, X + 360.0, X)
        a, b, c, d, e, f = self.inv.a, self.inv.b, self.inv.c, self.inv.d, self.inv.e, self.inv.f
        col = a * X + b * Y + c - 0.5  # pixel-centre convention: centre of (0, 0) at 0.5
        row = d * X + e * Y + f - 0.5
        rows, cols = self.h.shape
        outside = (row < -1.0) | (row > rows) | (col < -1.0) | (col > cols) | ~np.isfinite(row)
        r = np.clip(np.nan_to_num(row), 0.0, rows - 1.0)
        q = np.clip(np.nan_to_num(col), 0.0, cols - 1.0)
        r0 = np.minimum(np.floor(r).astype(np.int64), max(rows - 2, 0))
        c0 = np.minimum(np.floor(q).astype(np.int64), max(cols - 2, 0))
        r1 = np.minimum(r0 + 1, rows - 1)
        c1 = np.minimum(c0 + 1, cols - 1)
        wr, wc = r - r0, q - c0
        h = self.h
        out = (1 - wr) * ((1 - wc) * h[r0, c0] + wc * h[r0, c1]) + wr * (
            (1 - wc) * h[r1, c0] + wc * h[r1, c1]
        )
        return np.where(outside, np.nan, out)

    def __call__(self, x, y) -> np.ndarray:
        g = self.ground(x, y)
        return g if self.sea is None else np.maximum(g, float(self.sea))


# ---------------------------------------------------------------------------------------------
# reading


def read_track(path: Path) -> dict:
    """One ``<uav>.csv``: float64 columns, ``phase`` strings (or None), each column's decimals."""
    text = Path(path).read_text()
    lines = text.splitlines()
    header = lines[0].strip().split(",")
    missing = [c for c in REQUIRED if c not in header]
    if missing:
        raise KeyError(f"{Path(path).name} lacks columns {missing}")
    idx = {c: header.index(c) for c in header}
    body = [ln for ln in lines[1:] if ln.strip()]
    use = [idx[c] for c in REQUIRED]
    if body:
        import io

        data = np.loadtxt(io.StringIO("\n".join(body)), delimiter=",", usecols=use, ndmin=2, dtype=np.float64)
    else:
        data = np.zeros((0, len(use)))
    out = {c: data[:, k] for k, c in enumerate(REQUIRED)}
    out["phase"] = np.array([ln.split(",")[idx["phase"]].strip() for ln in body]) if "phase" in idx else None
    probe = body[:1000] + body[-1000:]
    dec = {}
    for c in REQUIRED:
        k = idx[c]
        best = 0
        for ln in probe:
            s = ln.split(",")[k]
            if "e" in s.lower():
                best = max(best, 6)
            elif "." in s:
                best = max(best, len(s) - s.index(".") - 1)
        dec[c] = best
    out["decimals"] = dec
    return out


def _features(outdir: Path, kind: str) -> list[dict]:
    p = outdir / "mission.geojson"
    if not p.exists():
        return []
    fc = json.loads(p.read_text())
    return [f for f in fc.get("features", []) if (f.get("properties") or {}).get("kind") == kind]


def _lines_of(geom) -> list[np.ndarray]:
    t, c = geom["type"], geom["coordinates"]
    if t == "LineString":
        return [np.asarray(c, float)[:, :2]]
    if t == "MultiLineString":
        return [np.asarray(part, float)[:, :2] for part in c]
    return []


def _polygons_of(geom) -> list[list[np.ndarray]]:
    t, c = geom["type"], geom["coordinates"]
    if t == "Polygon":
        return [[np.asarray(r, float)[:, :2] for r in c]]
    if t == "MultiPolygon":
        return [[np.asarray(r, float)[:, :2] for r in poly] for poly in c]
    return []


# ---------------------------------------------------------------------------------------------
# geometry kernels (vectorised)


def min_distance_linear(d0, d1) -> np.ndarray:
    """Minimum norm of ``d0 + s (d1 − d0)`` over s in [0, 1], row by row.

    Parameters
    ----------
    d0, d1 : array_like, shape (m, k), metres
        Relative positions of two UAVs at the start and end of each interval (both moving
        linearly in between, so their difference does too).

    Returns
    -------
    ndarray, shape (m,), metres — exact.
    """
    d0 = np.asarray(d0, float)
    e = np.asarray(d1, float) - d0
    ee = (e * e).sum(axis=1)
    s = np.where(ee > 0, -(d0 * e).sum(axis=1) / np.where(ee > 0, ee, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)
    return np.linalg.norm(d0 + s[:, None] * e, axis=1)


def _densify(pts: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Split each segment of a polyline into pieces no longer than ``step``: (starts, ends)."""
    a, b = pts[:-1], pts[1:]
    seg = b - a
    n = np.maximum(1, np.ceil(np.linalg.norm(seg, axis=1) / step).astype(np.int64))
    rep = np.repeat(np.arange(len(a)), n)
    first = np.repeat(np.cumsum(n) - n, n)
    k = np.arange(rep.size) - first
    f0 = (k / n[rep])[:, None]
    f1 = ((k + 1) / n[rep])[:, None]
    return a[rep] + f0 * seg[rep], a[rep] + f1 * seg[rep]


def swath_mask(
    polylines, x_min: float, y_max: float, cell: float, shape, radius: float, out=None
) -> np.ndarray:
    """Cells of a north-up grid whose centre lies within ``radius`` of any polyline.

    Parameters
    ----------
    polylines : list of array_like, each shape (n, 2), metres
    x_min, y_max : float
        West and north edges of the grid; the centre of cell (r, c) is
        ``(x_min + (c + 0.5) cell, y_max − (r + 0.5) cell)``.
    cell : float
    shape : (rows, cols)
    radius : float, metres (a 1 mm slack is added)
    out : ndarray of bool, optional
        Updated in place.

    Returns
    -------
    ndarray of bool, shape ``shape``.
    """
    rows, cols = shape
    mask = np.zeros(shape, bool) if out is None else out
    half = int(math.ceil(radius / cell)) + 2
    dr, dc = np.meshgrid(np.arange(-half, half + 1), np.arange(-half, half + 1), indexing="ij")
    dr, dc = dr.ravel(), dc.ravel()
    keep = (np.hypot(dr, dc) - 1.5) * cell <= radius + cell  # stencil disc (with slack)
    dr, dc = dr[keep], dc[keep]
    x_max, y_min = x_min + cols * cell, y_max - rows * cell
    for pts in polylines:
        pts = np.asarray(pts, float).reshape(-1, 2)
        if len(pts) == 1:
            pts = np.vstack([pts, pts])
        if len(pts) < 2:
            continue
        A, B = _densify(pts, cell)
        lo, hi = np.minimum(A, B), np.maximum(A, B)
        near = (
            (hi[:, 0] >= x_min - radius)
            & (lo[:, 0] <= x_max + radius)
            & (hi[:, 1] >= y_min - radius)
            & (lo[:, 1] <= y_max + radius)
        )
        A, B = A[near], B[near]
        M = 0.5 * (A + B)
        rm = np.floor((y_max - M[:, 1]) / cell).astype(np.int64)
        cm = np.floor((M[:, 0] - x_min) / cell).astype(np.int64)
        chunk = max(1, 3_000_000 // len(dr))
        for s in range(0, len(A), chunk):
            R = rm[s : s + chunk, None] + dr[None, :]
            C = cm[s : s + chunk, None] + dc[None, :]
            ok = (R >= 0) & (R < rows) & (C >= 0) & (C < cols)
            px = x_min + (C + 0.5) * cell
            py = y_max - (R + 0.5) * cell
            a = A[s : s + chunk, None, :]
            ab = B[s : s + chunk, None, :] - a
            apx, apy = px - a[..., 0], py - a[..., 1]
            den = (ab**2).sum(-1)
            t = np.clip(
                np.where(den > 0, (apx * ab[..., 0] + apy * ab[..., 1]) / np.where(den > 0, den, 1.0), 0.0),
                0.0,
                1.0,
            )
            d = np.hypot(apx - t * ab[..., 0], apy - t * ab[..., 1])
            hit = ok & (d <= radius + 1e-3)
            mask[R[hit], C[hit]] = True
    return mask


# ---------------------------------------------------------------------------------------------
# the checks


def _err(decimals: int) -> float:
    """Largest rounding error of a value printed with that many decimals."""
    return 0.5 * 10.0 ** (-decimals)


def _first(mask: np.ndarray, t: np.ndarray) -> str:
    k = int(np.flatnonzero(mask)[0])
    return f"first at t={t[min(k, len(t) - 1)]:.2f} s, {int(mask.sum())} times"


def _check_track(uav: str, tr: dict, env, surface: Surface, m, viol: list) -> dict:
    """Height over the surface and envelope of one UAV, from its rows."""
    t = tr["t_s"]
    P = np.column_stack([tr["x_m"], tr["y_m"], tr["alt_m"]])
    n = len(t)
    facts: dict = {"rows": n}
    if n < 2:
        viol.append(f"missing {uav}: {n} rows")
        return facts
    phase = tr["phase"]
    exempt = np.isin(phase, EXEMPT_PHASES) if phase is not None else np.zeros(n, bool)
    facts["duration_s"] = float(t[-1] - t[0])
    dt = np.diff(t)
    facts["dt_median_s"] = float(np.median(dt))
    if np.any(dt <= 0):
        viol.append(f"time {uav}: t_s not strictly increasing ({_first(dt <= 0, t)})")
    good = dt > 0
    dts = np.where(good, dt, np.nan)

    # ---- height over the surface: rows, then segments sampled at half-pixel steps ----
    h_min = m.flight.min_agl_m
    surf = surface(P[:, 0], P[:, 1])
    agl = P[:, 2] - surf
    if np.isnan(surf).any():
        viol.append(f"outside_dem {uav}: {int(np.isnan(surf).sum())} rows outside the DEM or on nodata")
    flying = ~exempt & np.isfinite(agl)
    if flying.any():
        facts["min_agl_m"] = float(agl[flying].min())
        facts["max_agl_m"] = float(agl[flying].max())
        facts["median_agl_m"] = float(np.median(agl[flying]))
        low = flying & (agl < h_min - AGL_TOL_M)
        if low.any():
            k = int(np.argmin(np.where(flying, agl, np.inf)))
            viol.append(
                f"agl {uav}: {int(low.sum())} rows below min_agl_m {h_min:g} m over the "
                f"surface (worst {agl[k]:.2f} m at t={t[k]:.2f} s, x={P[k, 0]:.1f}, "
                f"y={P[k, 1]:.1f})"
            )
    seg_agl = np.zeros(0)
    seg_t = np.zeros(0)
    if surface.flat is None and math.isfinite(surface.step_m):
        L = np.hypot(*np.diff(P[:, :2], axis=0).T)
        nsub = np.ceil(L / surface.step_m).astype(np.int64)
        inner = np.maximum(nsub - 1, 0)
        seg = np.repeat(np.arange(n - 1), inner)
        first = np.repeat(np.cumsum(inner) - inner, inner)
        f = ((np.arange(seg.size) - first + 1) / np.maximum(nsub[seg], 1))[:, None]
        Q = P[seg] + f * (P[seg + 1] - P[seg])
        seg_ok = ~(exempt[seg] | exempt[seg + 1])
        Q, seg = Q[seg_ok], seg[seg_ok]
        s2 = surface(Q[:, 0], Q[:, 1])
        if np.isnan(s2).any():
            viol.append(
                f"outside_dem {uav}: {int(np.isnan(s2).sum())} segment samples outside the DEM or on nodata"
            )
        seg_agl = Q[:, 2] - s2
        seg_t = t[seg] + f[seg_ok, 0] * dt[seg]
        finite = np.isfinite(seg_agl)
        seg_agl, seg_t = seg_agl[finite], seg_t[finite]
        if seg_agl.size:
            facts["min_agl_between_rows_m"] = float(seg_agl.min())
            under = seg_agl < 0.0
            if under.any():
                k = int(np.argmin(seg_agl))
                viol.append(
                    f"terrain {uav}: {int(under.sum())} points between rows inside the "
                    f"terrain (worst {seg_agl[k]:.2f} m at t={seg_t[k]:.2f} s)"
                )
    ceiling = m.airspace.ceiling_agl_m
    if ceiling is not None:
        allh = np.concatenate([agl[np.isfinite(agl)], seg_agl])
        if allh.size and allh.max() > ceiling + AGL_TOL_M:
            viol.append(
                f"ceiling {uav}: up to {allh.max():.1f} m over the surface > "
                f"ceiling_agl_m {ceiling:g} m ({int((allh > ceiling + AGL_TOL_M).sum())} "
                f"samples)"
            )

    # ---- the agl_m column and the lon/lat columns against our own numbers ----
    col = tr["agl_m"] - agl
    col = col[np.isfinite(col) & ~exempt]
    if col.size:
        facts["agl_column_median_diff_m"] = float(np.median(np.abs(col)))
        facts["agl_column_p90_diff_m"] = float(np.percentile(np.abs(col), 90))
        facts["agl_column_max_diff_m"] = float(np.abs(col).max())
        if facts["agl_column_p90_diff_m"] > AGL_COLUMN_TOL_M:
            viol.append(
                f"agl_column {uav}: agl_m differs from the height over the surface by "
                f"{facts['agl_column_p90_diff_m']:.1f} m (90th percentile; max "
                f"{facts['agl_column_max_diff_m']:.1f} m)"
            )
    sub = np.unique(np.linspace(0, n - 1, min(n, 3000)).astype(np.int64))
    lon, lat = _warp(surface.crs, "EPSG:4326", P[sub, 0], P[sub, 1])
    dlon = (tr["lon"][sub] - lon + 180.0) % 360.0 - 180.0
    err = np.hypot(dlon * 111_320.0 * np.cos(np.radians(lat)), (tr["lat"][sub] - lat) * 111_320.0)
    facts["lonlat_max_err_m"] = float(err.max())
    if err.max() > LONLAT_TOL_M:
        viol.append(f"lonlat {uav}: lon/lat columns up to {err.max():.1f} m from x_m/y_m")

    # ---- the envelope from consecutive rows, judged on the bound the decimals allow ----
    dec = tr["decimals"]
    qt, qxy, qz = _err(dec["t_s"]), _err(dec["x_m"]), _err(dec["alt_m"])
    e_t = 2 * qt  # error of a time difference
    e_xy = 2 * math.sqrt(2) * qxy  # of a horizontal displacement's length
    e_z = 2 * qz
    e_p = math.hypot(e_xy, e_z)
    dP = np.diff(P, axis=0)
    dxy = np.hypot(dP[:, 0], dP[:, 1])
    d3 = np.linalg.norm(dP, axis=1)
    v = dP / dts[:, None]
    speed = d3 / dts
    vh = dxy / dts
    vz = dP[:, 2] / dts
    facts["max_speed_mps"] = float(np.nanmax(speed))
    facts["max_climb_mps"] = float(max(0.0, np.nanmax(vz)))
    facts["max_descent_mps"] = float(max(0.0, -np.nanmin(vz)))
    with np.errstate(invalid="ignore"):
        v_lo = np.maximum(d3 - e_p, 0.0) / (dts + e_t)
        bad = v_lo > env.max_speed_mps * SPEED_TOL
        if bad.any():
            viol.append(
                f"speed {uav}: up to {np.nanmax(speed):.2f} m/s > max_speed_mps "
                f"{env.max_speed_mps:g} ({_first(bad, t)})"
            )
        climb_lo = (dP[:, 2] - e_z) / (dts + e_t)
        bad = climb_lo > env.max_climb_mps * SPEED_TOL
        if bad.any():
            viol.append(
                f"climb {uav}: up to {np.nanmax(vz):.2f} m/s > max_climb_mps "
                f"{env.max_climb_mps:g} ({_first(bad, t)})"
            )
        desc_lo = (-dP[:, 2] - e_z) / (dts + e_t)
        bad = desc_lo > env.max_descent_mps * SPEED_TOL
        if bad.any():
            viol.append(
                f"descent {uav}: up to {-np.nanmin(vz):.2f} m/s > max_descent_mps "
                f"{env.max_descent_mps:g} ({_first(bad, t)})"
            )
        if n >= 3:
            tm = 0.5 * (t[2:] - t[:-2])
            dv_err = (e_p + speed * e_t) / np.maximum(dts - e_t, 1e-12)
            dv = np.linalg.norm(np.diff(v, axis=0), axis=1)
            acc = dv / tm
            allow = (dv_err[1:] + dv_err[:-1]) / tm
            acc_lo = np.maximum(dv - dv_err[1:] - dv_err[:-1], 0.0) / (tm + qt)
            facts["accel_p99_mps2"] = float(np.nanpercentile(acc, 99))
            facts["accel_max_mps2"] = float(np.nanmax(acc))
            facts["accel_allowance_mps2"] = float(np.nanmedian(allow))
            bad = acc_lo > env.max_accel_mps2 * ACCEL_TOL
            if bad.any():
                viol.append(
                    f"accel {uav}: up to {np.nanmax(acc):.2f} m/s² > max_accel_mps2 "
                    f"{env.max_accel_mps2:g} ({_first(bad, t[1:])})"
                )
            if np.nanmedian(allow) > PRECISION_SHARE * env.max_accel_mps2:
                viol.append(
                    f"precision {uav}: rows {np.median(dt):.3f} s apart printed with "
                    f"{dec['t_s']}/{dec['x_m']}/{dec['alt_m']} decimals (t_s/x_m/alt_m) "
                    f"leave {np.nanmedian(allow):.2f} m/s² of rounding on the "
                    f"acceleration: write more decimals or rows further apart"
                )

        # ---- fixed-wing: minimum speed, lateral acceleration, turn radius ----
        if env.fixed_wing:
            air = ~(exempt[1:] | exempt[:-1])
            vh_hi = (dxy + e_xy) / np.maximum(dts - e_t, 1e-12)
            if air.any():
                facts["min_hspeed_mps"] = float(np.nanmin(vh[air]))
            bad = air & (vh_hi < env.min_speed_mps * MIN_SPEED_TOL)
            if bad.any():
                viol.append(
                    f"min_speed {uav}: down to {np.nanmin(vh[air]):.2f} m/s < "
                    f"min_speed_mps {env.min_speed_mps:g} ({_first(bad, t)})"
                )
            lim = env.max_lateral_accel_mps2
            if n >= 3 and math.isfinite(lim):
                w = dP[:, :2] / dts[:, None]
                u = w[:-1] + w[1:]
                un = np.linalg.norm(u, axis=1)
                dw = np.diff(w, axis=0)
                cross = np.abs(u[:, 0] * dw[:, 1] - u[:, 1] * dw[:, 0]) / np.where(un > 0, un, 1.0)
                dvh_err = (e_xy + vh * e_t) / np.maximum(dts - e_t, 1e-12)
                alat = np.where(un > 0, cross / tm, 0.0)
                alat_lo = np.where(
                    un > 0, np.maximum(cross - dvh_err[1:] - dvh_err[:-1], 0.0) / (tm + qt), 0.0
                )
                air3 = air[1:] & air[:-1]
                facts["lateral_accel_max_mps2"] = float(np.nanmax(np.where(air3, alat, 0.0)))
                bad = air3 & (alat_lo > lim * ACCEL_TOL)
                if bad.any():
                    viol.append(
                        f"lateral_accel {uav}: up to {np.nanmax(alat[air3]):.2f} m/s² > "
                        f"g·tan(max_bank_deg {env.max_bank_deg:g}) = {lim:.2f} "
                        f"({_first(bad, t[1:])})"
                    )
                # circumradius of three consecutive rows against v² / (g tan(bank))
                a_len, b_len = dxy[:-1], dxy[1:]
                c_len = np.hypot(*(P[2:, :2] - P[:-2, :2]).T)
                s1, s2 = dP[:-1, :2], dP[1:, :2]
                theta = np.arctan2(np.abs(s1[:, 0] * s2[:, 1] - s1[:, 1] * s2[:, 0]), (s1 * s2).sum(axis=1))
                dth = e_xy / np.maximum(a_len, 1e-9) + e_xy / np.maximum(b_len, 1e-9)
                sin_lo = np.minimum(
                    np.sin(np.clip(theta - dth, 0.0, math.pi)), np.sin(np.clip(theta + dth, 0.0, math.pi))
                )
                sin_t = np.sin(theta)
                radius = np.where(sin_t > 0, c_len / (2 * np.maximum(sin_t, 1e-300)), np.inf)
                r_hi = np.where(sin_lo > 0, (c_len + e_xy) / (2 * np.maximum(sin_lo, 1e-300)), np.inf)
                vh_lo = np.maximum(dxy - e_xy, 0.0) / (dts + e_t)
                v_turn = np.minimum(vh_lo[:-1], vh_lo[1:])
                need = v_turn**2 / (lim * ACCEL_TOL)
                turning = air3 & (a_len > 0) & (b_len > 0)
                if turning.any():
                    facts["min_turn_radius_m"] = float(np.nanmin(np.where(turning, radius, np.inf)))
                bad = turning & (r_hi < need)
                if bad.any():
                    k = int(np.flatnonzero(bad)[0])
                    viol.append(
                        f"turn_radius {uav}: radius {radius[k]:.1f} m at "
                        f"{vh[k]:.1f} m/s < v²/(g·tan {env.max_bank_deg:g}°) = "
                        f"{vh[k] ** 2 / lim:.1f} m ({_first(bad, t[1:])})"
                    )
    return facts


def _separation(tracks: dict, min_sep: float, viol: list) -> dict:
    """Exact minimum distance of every pair, both tracks linear between their rows."""
    names = sorted(tracks)
    out: dict = {"pairs": {}}
    best = math.inf
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            A, B = tracks[a], tracks[b]
            if len(A["t_s"]) < 2 or len(B["t_s"]) < 2:
                continue
            t0 = max(A["t_s"][0], B["t_s"][0])
            t1 = min(A["t_s"][-1], B["t_s"][-1])
            if t1 < t0:
                viol.append(f"separation {a}/{b}: the two tracks share no time")
                continue
            ts = np.union1d(np.concatenate([A["t_s"], B["t_s"]]), [t0, t1])
            ts = ts[(ts >= t0) & (ts <= t1)]
            d = np.column_stack(
                [
                    np.interp(ts, A["t_s"], A[k]) - np.interp(ts, B["t_s"], B[k])
                    for k in ("x_m", "y_m", "alt_m")
                ]
            )
            dist = min_distance_linear(d[:-1], d[1:]) if len(ts) > 1 else np.linalg.norm(d, axis=1)
            k = int(np.argmin(dist))
            dmin = float(dist[k])
            out["pairs"][f"{a}/{b}"] = {"min_m": dmin, "t_s": float(ts[k])}
            best = min(best, dmin)
            qa, qb = A["decimals"], B["decimals"]
            allow = sum(math.sqrt(2 * _err(q["x_m"]) ** 2 + _err(q["alt_m"]) ** 2) for q in (qa, qb))
            if dmin < min_sep - allow:
                viol.append(
                    f"separation {a}/{b}: {dmin:.2f} m < min_separation_m {min_sep:g} m near t={ts[k]:.2f} s"
                )
    out["min_m"] = best if math.isfinite(best) else None
    return out


def _density(m, crs: str, x: np.ndarray, y: np.ndarray, lane: float) -> np.ndarray:
    """The mission's probability input (any scale) at planning-CRS points."""
    p = m.probability
    if p.raster is not None:
        import rasterio

        with rasterio.open(p.raster) as src:
            v = src.read(1).astype(np.float64)
            if src.nodata is not None:
                v[v == src.nodata] = 0.0
            inv = ~src.transform
            rcrs = src.crs
            lon360 = src.crs.is_geographic and src.bounds.right > 180.0
        v[~np.isfinite(v) | (v < 0)] = 0.0
        X, Y = _warp(crs, rcrs, x, y)
        if lon360:
            X = np.where(X < 0, X + 360.0, X)
        col = np.floor(inv.a * X + inv.b * Y + inv.c).astype(np.int64)
        row = np.floor(inv.d * X + inv.e * Y + inv.f).astype(np.int64)
        ok = (row >= 0) & (row < v.shape[0]) & (col >= 0) & (col < v.shape[1])
        r = np.clip(row, 0, v.shape[0] - 1)
        return np.where(ok, v[r, np.clip(col, 0, v.shape[1] - 1)], 0.0)
    if p.gaussians is not None:
        out = np.zeros_like(x)
        total = sum(g.weight for g in p.gaussians)
        for g in p.gaussians:
            mx, my = _warp(p.gaussians_crs, crs, [g.mean[0]], [g.mean[1]])
            a = math.radians(g.angle_deg)
            dx, dy = x - mx[0], y - my[0]
            u = dx * math.cos(a) + dy * math.sin(a)
            w = -dx * math.sin(a) + dy * math.cos(a)
            s1, s2 = g.sigma_m
            out += g.weight / total / (2 * math.pi * s1 * s2) * np.exp(-0.5 * ((u / s1) ** 2 + (w / s2) ** 2))
        return out
    # samples: a histogram on a lane-sized lattice, smoothed by a lane
    import csv

    from scipy.ndimage import gaussian_filter

    with open(p.samples, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if rows and "lon" in rows[0]:
        sx, sy = _warp("EPSG:4326", crs, [float(r["lon"]) for r in rows], [float(r["lat"]) for r in rows])
    else:
        sx, sy = _warp(p.samples_crs, crs, [float(r["x"]) for r in rows], [float(r["y"]) for r in rows])
    wts = np.array([float(r.get("weight") or 1.0) for r in rows])
    x0, y0 = min(sx.min(), x.min()) - 3 * lane, min(sy.min(), y.min()) - 3 * lane
    nx = int((max(sx.max(), x.max()) + 3 * lane - x0) // lane) + 1
    ny = int((max(sy.max(), y.max()) + 3 * lane - y0) // lane) + 1
    hist = np.zeros((nx, ny))
    np.add.at(hist, (((sx - x0) // lane).astype(int), ((sy - y0) // lane).astype(int)), wts)
    hist = gaussian_filter(hist, 1.0)
    return hist[((x - x0) // lane).astype(int), ((y - y0) // lane).astype(int)]


def _coverage(m, crs: str, outdir: Path, leader: dict | None, viol: list, tracks=None) -> dict:
    """POC-weighted share of the zones within lane/2 of the leader's track and of the zigzag;
    under ``coverage.pattern: pos``, within lane/2 of any UAV's track (``tracks``) and within
    half the zigzag's own lane spacing of it."""
    from rasterio.features import rasterize
    from rasterio.transform import from_origin

    lane = float(lane_spacing_of(m))
    zones = []
    for f in _features(outdir, "zone"):
        for poly in _polygons_of(f["geometry"]):
            rings = []
            for ring in poly:
                X, Y = _warp("EPSG:4326", crs, ring[:, 0], ring[:, 1])
                rings.append(np.column_stack([X, Y]))
            zones.append(rings)
    zig = []
    zig_spacing = []  # the formation's lane spacing the zigzag declares
    for f in _features(outdir, "zigzag"):
        zig_spacing.append(float(f.get("properties", {}).get("lane_spacing_m", lane)))
        for ln in _lines_of(f["geometry"]):
            X, Y = _warp("EPSG:4326", crs, ln[:, 0], ln[:, 1])
            zig.append(np.column_stack([X, Y]))
    if not zones or not zig or leader is None:
        viol.append("missing coverage: no zone, zigzag or leader track to measure it")
        return {}
    if m.launch is None:  # no sorties: the leader flies the zigzag from its start to its end
        reach = float(m.smoothing.tube_radius_m) + 2.0 * float(m.terrain.cell_m or 0.0)
        lead = np.column_stack([leader["x_m"], leader["y_m"]])
        for name, a, b in (("starts", lead[0], zig[0][0]), ("ends", lead[-1], zig[-1][-1])):
            gap = float(np.hypot(*(a - b)))
            if gap > reach:
                viol.append(
                    f"ends leader: it {name} {gap:.0f} m from where the zigzag {name} "
                    f"(more than the tube radius and two cells, {reach:.0f} m)"
                )
    allxy = np.vstack([r for z in zones for r in z])
    x_min, y_min = allxy.min(axis=0)
    x_max, y_max = allxy.max(axis=0)
    cell = min(max(lane / 10.0, 2.0), 10.0)
    while ((x_max - x_min) / cell + 3) * ((y_max - y_min) / cell + 3) > 3e6:
        cell *= 1.25
    x_min, y_max = x_min - cell, y_max + cell
    shape = (int(math.ceil((y_max - y_min) / cell)) + 2, int(math.ceil((x_max - x_min) / cell)) + 2)
    geoms = [{"type": "Polygon", "coordinates": [r.tolist() for r in z]} for z in zones]
    inside = rasterize(
        [(g, 1) for g in geoms],
        out_shape=shape,
        transform=from_origin(x_min, y_max, cell, cell),
        fill=0,
        dtype="uint8",
    ).astype(bool)
    r, c = np.nonzero(inside)
    px = x_min + (c + 0.5) * cell
    py = y_max - (r + 0.5) * cell
    w = _density(m, crs, px, py, lane)
    if not np.isfinite(w).all() or w.sum() <= 0:
        w = np.ones_like(px)
    whole = bool(tracks) and m.coverage.pattern == "pos"
    flown = list(tracks.values()) if whole else [leader]
    half = 0.5 * (max(zig_spacing + [lane]) if whole else lane)
    cov_lead = swath_mask(
        [np.column_stack([t["x_m"], t["y_m"]]) for t in flown], x_min, y_max, cell, shape, 0.5 * lane
    )[r, c]
    cov_zig = swath_mask(zig, x_min, y_max, cell, shape, half)[r, c]
    out = {
        "formation": whole,
        "swath_m": lane,
        "cell_m": cell,
        "zone_km2": float(inside.sum() * cell * cell / 1e6),
        "leader": float(w[cov_lead].sum() / w.sum()),
        "zigzag": float(w[cov_zig].sum() / w.sum()),
        "leader_area": float(cov_lead.mean()),
        "zigzag_area": float(cov_zig.mean()),
    }
    out["ratio"] = out["leader"] / out["zigzag"] if out["zigzag"] > 0 else math.nan
    if out["leader"] < COVERAGE_RATIO * out["zigzag"]:
        who = (
            f"{COVERAGE_ITEMS[1]}: its UAVs' swaths cover"
            if whole
            else f"{COVERAGE_ITEMS[0]}: its swath covers"
        )
        viol.append(
            f"{who} {out['leader']:.1%} of the zones' POC vs "
            f"the zigzag's {out['zigzag']:.1%} (< {COVERAGE_RATIO:.0%} of it)"
        )
    return out


def check_run(mission_path: Path, outdir: Path) -> dict:
    """Measure a ``fm2plan run`` output folder against its mission's limits.

    Parameters
    ----------
    mission_path : Path
        The mission YAML (its limits, DEM, probability input and shape are read from it).
    outdir : Path
        The folder ``fm2plan run`` wrote: ``<uav>.csv`` per UAV, ``mission.geojson``,
        ``report.json`` (for ``crs``, the planning CRS of ``x_m``/``y_m``).

    Returns
    -------
    dict
        ``violations``: list of str, each starting with the check's name (module docstring);
        ``uavs``: per-UAV facts (``min_agl_m``, ``max_speed_mps``, ``accel_p99_mps2``, ...);
        ``separation``: ``min_m`` and per pair; ``coverage``: ``leader``, ``zigzag``, ``ratio``;
        ``crs``, ``surface_unit``.
    """
    from fm2plan.mission import load_mission

    mission_path, outdir = Path(mission_path), Path(outdir)
    m = load_mission(mission_path)
    env = m.envelope
    viol: list[str] = []
    rep_path = outdir / "report.json"
    crs = None
    if rep_path.exists():
        crs = json.loads(rep_path.read_text()).get("crs")
    if crs is None:
        viol.append(
            "missing report.json (or its crs): x_m/y_m taken in the DEM's or the flat mission's local UTM CRS"
        )
        crs = _fallback_crs(m, outdir)
    surface = Surface(m.terrain, crs)
    names = ["leader"] + [f"follower-{k + 1}" for k in range(len(m.offsets))]
    for p in sorted(outdir.glob("*.csv")):  # any other track the run wrote is checked too
        with p.open() as fh:
            header = fh.read(4)
        if p.stem not in names and header == "t_s,":
            names.append(p.stem)
    tracks, facts = {}, {}
    for u in names:
        p = outdir / f"{u}.csv"
        if not p.exists():
            viol.append(f"missing {u}.csv")
            continue
        try:
            tracks[u] = read_track(p)
        except KeyError as e:
            viol.append(f"missing {e.args[0]}")
            continue
        facts[u] = _check_track(u, tracks[u], env, surface, m, viol)
    sep = _separation(tracks, m.formation.min_separation_m, viol) if len(tracks) > 1 else {}
    cov = _coverage(m, crs, outdir, tracks.get("leader"), viol, tracks=tracks)
    return {
        "violations": viol,
        "uavs": facts,
        "separation": sep,
        "coverage": cov,
        "crs": crs,
        "surface_unit": surface.unit,
    }


def _fallback_crs(m, outdir: Path) -> str:
    if m.terrain.dem is not None:
        import rasterio

        dem = m.terrain.dem
        with rasterio.open(dem if isinstance(dem, (str, Path)) else dem[0]) as src:
            if src.crs.is_projected:
                return src.crs.to_string()
    p = outdir / "leader.csv"
    lon = lat = 0.0
    if p.exists():
        tr = read_track(p)
        lon, lat = float(np.median(tr["lon"])), float(np.median(tr["lat"]))
    zone = int((lon + 180.0) // 6) % 60 + 1
    return f"EPSG:{(32600 if lat >= 0 else 32700) + zone}"
