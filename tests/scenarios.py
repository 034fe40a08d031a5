"""Seeded random scenarios: realistic synthetic terrains and missions written as real files.

:func:`make_scenario` writes, in a folder, a DEM GeoTIFF (unless the terrain is a flat sea), often a
probability-of-containment GeoTIFF, and a mission YAML using only keys that ``fm2plan.mission``
parses; it returns the YAML's path. The same seed gives the same bytes (no global seeding; one
``numpy.random.Generator`` per scenario, STYLE rule 10).

Terrain kinds (:data:`KINDS`)
-----------------------------
``ridged``
    Ridged fractal noise (sum of octaves of ``(1 - |n|)²`` over bicubic value noise), a main ridge
    line cut by a pass (saddle), a meandering valley and a cliff: a step of 50–200 m across a
    random straight line, less than one cell wide. All heights above sea level.
``coast``
    Land rising from a wiggly shoreline (sometimes with a sea cliff), sea cells holding bathymetry
    down to −200 m. The mission keeps the default sea level (0, sometimes written explicitly):
    heights are to be kept over the sea *surface*, not the seabed. The search area straddles the
    shore.
``depression``
    An inland basin whose floor lies 150–430 m below sea level inside a rim of hills (the Dead Sea
    kind); the mission says ``terrain: {sea_level_m: null}`` so the floor is ground.
``flat_sea``
    ``terrain: {flat: 0.0}``, no DEM: open sea.
``feet``
    A ``ridged`` DEM whose heights are in international feet, band unit ``ft``.

DEMs are float32, 120–200 cells a side of 15–30 m, in a UTM zone (EPSG:326xx) or, one time in
four, in EPSG:4326 (square cells in degrees, twice as wide above 50°). Probability: 1–3
Gaussians, written either as a GeoTIFF (the DEM's CRS or EPSG:4326; float32 or uint8) or as
``probability.gaussians`` in the YAML.

The mission: ``flight.height_agl_m`` 40–120 with ``min_agl_m`` about half; a ``multirotor`` or a
``fixed-wing`` (cruise 12–18 m/s, ``max_speed_mps`` ≥ cruise) with random or default envelope
values; a formation shape among :data:`SHAPES` whose ``min_separation_m`` is below 0.8 × the
spacing (custom offsets are at least ``spacing_m`` apart; a fixed-wing's trail within a quarter lane
of the leader's track); lanes of 4–10 planning cells (6–10 for a fixed-wing); ``cycle_s`` 3–8;
``area.mass`` 0.5–0.7 over zones of ~0.3–1.3 km² so that one ``fm2plan run`` takes seconds;
sometimes ``airspace.ceiling_agl_m`` (30–80 m above the formation's top), a ``coverage.start`` and
the ``plan`` / ``waypoints`` formats.

:func:`scenario_choice` gives the (kind, vehicle, shape) of the i-th scenario of a test set: the
first eight cover every kind, both vehicles and every shape.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

__all__ = [
    "KINDS",
    "VEHICLES",
    "SHAPES",
    "FIXED_WING_SHAPES",
    "DRIFT_ORIGIN",
    "drift_mission",
    "make_scenario",
    "scenario_choice",
]

KINDS = ("ridged", "coast", "depression", "flat_sea", "feet")
VEHICLES = ("multirotor", "fixed-wing")
SHAPES = ("leader-only", "line", "triangle", "pyramid", "custom")
FOOT_M = 0.3048
_M_PER_DEG = 111_320.0


#: The first eight scenarios of a test set: every kind, both vehicles, every shape.
_TABLE = (
    ("ridged", "multirotor", "triangle"),
    ("coast", "fixed-wing", "line"),
    ("depression", "multirotor", "pyramid"),
    ("flat_sea", "fixed-wing", "custom"),
    ("feet", "multirotor", "line"),
    ("ridged", "fixed-wing", "leader-only"),
    ("coast", "multirotor", "custom"),
    ("depression", "fixed-wing", "line"),
)
#: Shapes a fixed-wing formation flies in the test sets: trailing ones. A rigid lateral offset
#: larger than the turn radius times (1 − min/cruise speed) cannot be flown through a U-turn at
#: all, so a triangle or pyramid of fixed-wings is a deformation problem of its own;
#: :func:`make_scenario` still makes them when asked.
FIXED_WING_SHAPES = ("leader-only", "line", "custom")


def scenario_choice(i: int) -> tuple[str, str, str]:
    """A deterministic (kind, vehicle, shape) for the i-th scenario of a test set.

    Indices 0–7 are a fixed table covering every kind, both vehicles and every shape; beyond, the
    kinds cycle, the vehicles alternate and the shapes rotate (fixed-wing: trailing shapes only).
    """
    if i < len(_TABLE):
        return _TABLE[i]
    kind = KINDS[i % 5]
    vehicle = VEHICLES[(i + i // 5) % 2]
    shapes = FIXED_WING_SHAPES if vehicle == "fixed-wing" else SHAPES
    return kind, vehicle, shapes[(i // 2) % len(shapes)]


# ---------------------------------------------------------------------------------------------
# noise and terrain features, on a local metric plane (x east, y north, metres)


def _value_noise(rng, X, Y, wavelength):
    """Bicubic value noise in [-1, 1] at points (X, Y): random lattice of the given wavelength."""
    from scipy.ndimage import map_coordinates

    x0, y0 = X.min(), Y.min()
    nx = int(math.ceil((X.max() - x0) / wavelength)) + 4
    ny = int(math.ceil((Y.max() - y0) / wavelength)) + 4
    lattice = rng.uniform(-1.0, 1.0, size=(nx, ny))
    u = (X - x0) / wavelength + 1.5
    v = (Y - y0) / wavelength + 1.5
    out = map_coordinates(lattice, [u.ravel(), v.ravel()], order=3, mode="nearest")
    return np.clip(out.reshape(X.shape), -1.0, 1.0)


def _ridged(rng, X, Y, wavelength, octaves=5, gain=0.5):
    """Ridged fractal noise in [0, 1]: sum of ``gain^o · (1 - |n_o|)²``, wavelength halving."""
    total = np.zeros_like(X)
    amp, norm = 1.0, 0.0
    for o in range(octaves):
        n = _value_noise(rng, X, Y, wavelength / 2**o)
        total += amp * (1.0 - np.abs(n)) ** 2
        norm += amp
        amp *= gain
    total /= norm
    return (total - total.min()) / max(float(np.ptp(total)), 1e-9)


def _line_frame(rng, X, Y, spread):
    """Coordinates along and across a random line through a point near the centre."""
    cx = rng.uniform(-spread, spread)
    cy = rng.uniform(-spread, spread)
    th = rng.uniform(0.0, math.pi)
    along = (X - cx) * math.cos(th) + (Y - cy) * math.sin(th)
    across = -(X - cx) * math.sin(th) + (Y - cy) * math.cos(th)
    return along, across


def _ridged_terrain(rng, X, Y, cell, size):
    """Ridged massif with a ridge cut by a pass, a meandering valley and a 50–200 m cliff."""
    relief = rng.uniform(250.0, 700.0)
    base = rng.uniform(80.0, 1500.0)
    h = relief * _ridged(rng, X, Y, wavelength=rng.uniform(0.35, 0.7) * size)
    # a main ridge line, cut by a pass (a saddle) somewhere along it
    along, across = _line_frame(rng, X, Y, 0.2 * size)
    rw = rng.uniform(200.0, 450.0)
    ridge = rng.uniform(120.0, 300.0) * np.exp(-((across / rw) ** 2))
    u0 = rng.uniform(-0.25, 0.25) * size
    notch = np.exp(-(((along - u0) / rng.uniform(150.0, 300.0)) ** 2))
    h += ridge * (1.0 - rng.uniform(0.6, 0.9) * notch)
    # a meandering valley
    along, across = _line_frame(rng, X, Y, 0.25 * size)
    lam = rng.uniform(0.5, 1.2) * size
    amp, phase = rng.uniform(50.0, 250.0), rng.uniform(0, 2 * math.pi)
    wiggle = amp * np.sin(2 * math.pi * along / lam + phase)
    vw = rng.uniform(120.0, 300.0)
    h -= rng.uniform(60.0, 220.0) * np.exp(-(((across - wiggle) / vw) ** 2))
    # a cliff: a step across a straight line, narrower than a cell
    along, across = _line_frame(rng, X, Y, 0.3 * size)
    step = rng.uniform(50.0, 200.0)
    h += step * 0.5 * (1.0 + np.tanh(across / (rng.uniform(0.25, 0.6) * cell)))
    return h - h.min() + base


def _coast_terrain(rng, X, Y, cell, size):
    """Land rising from a wiggly shoreline; sea cells hold bathymetry down to −200 m.

    Returns the heights and the signed distance to the shore (positive inland), metres.
    """
    th = rng.uniform(0.0, 2 * math.pi)
    off = rng.uniform(-0.1, 0.1) * size
    along = -X * math.sin(th) + Y * math.cos(th)
    d = X * math.cos(th) + Y * math.sin(th) - off
    d = d - rng.uniform(40.0, 200.0) * np.sin(
        2 * math.pi * along / rng.uniform(0.4, 1.0) / size + rng.uniform(0, 2 * math.pi)
    )
    d = d - 120.0 * _value_noise(rng, X, Y, 0.25 * size)
    land_relief = rng.uniform(150.0, 500.0)
    rough = _ridged(rng, X, Y, wavelength=rng.uniform(0.3, 0.6) * size, octaves=4)
    land = (
        1.0 + rng.uniform(0.03, 0.15) * d + land_relief * rough * (1.0 - np.exp(-np.maximum(d, 0.0) / 600.0))
    )
    if rng.random() < 0.5:  # a sea cliff at the shore
        land = land + rng.uniform(15.0, 80.0) * 0.5 * (1.0 + np.tanh(d / (0.4 * cell)))
    depth = (
        np.minimum(200.0, rng.uniform(0.04, 0.2) * (-d)) * (1.0 + 0.15 * _value_noise(rng, X, Y, 0.2 * size))
        + 0.5
    )
    sea = -np.minimum(depth, 200.0)
    return np.where(d >= 0.0, land, sea), d


def _depression_terrain(rng, X, Y, cell, size):
    """An inland basin whose floor lies below sea level inside a rim of hills.

    Returns the heights and the basin's (centre x, centre y, radius).
    """
    cx, cy = rng.uniform(-0.1, 0.1, size=2) * size
    radius = rng.uniform(0.22, 0.32) * size
    floor = rng.uniform(-430.0, -150.0)
    rim = rng.uniform(0.0, 350.0)
    r = np.hypot((X - cx) / rng.uniform(0.8, 1.0), (Y - cy) / rng.uniform(0.8, 1.0)) / radius
    bowl = 1.0 / (1.0 + np.exp((r - 1.0) / 0.12))  # 1 on the floor, 0 beyond the rim
    hills = rng.uniform(80.0, 300.0) * _ridged(rng, X, Y, wavelength=0.4 * size, octaves=4)
    h = rim + hills * (1.0 - bowl) + (floor - rim) * bowl
    h += 8.0 * _value_noise(rng, X, Y, 0.1 * size)  # a gently uneven floor
    return h, (cx, cy, radius)


# ---------------------------------------------------------------------------------------------
# frames: the local metric plane placed on Earth


class _Frame:
    """A local metric plane (x east, y north, metres) at a place, with its raster CRS."""

    def __init__(self, rng, geographic: bool):
        self.lat0 = float(np.round(rng.uniform(5.0, 62.0), 3))
        self.lon0 = float(np.round(rng.uniform(-170.0, 170.0), 3))
        zone = int((self.lon0 + 180.0) // 6) + 1
        self.utm = f"EPSG:{32600 + zone}"
        self.geographic = geographic
        from rasterio.warp import transform

        ex, ey = transform("EPSG:4326", self.utm, [self.lon0], [self.lat0])
        self.x0 = float(np.round(ex[0], -1))
        self.y0 = float(np.round(ey[0], -1))

    @property
    def crs(self) -> str:
        return "EPSG:4326" if self.geographic else self.utm

    def to_crs(self, crs, x, y):
        """Local metres -> coordinates in ``crs`` (the UTM zone, or EPSG:4326)."""
        from rasterio.warp import transform

        x = np.asarray(x, float)
        y = np.asarray(y, float)
        if self.geographic:  # the local plane is the lon/lat plane, scaled
            X = self.lon0 + x / (_M_PER_DEG * math.cos(math.radians(self.lat0)))
            Y = self.lat0 + y / _M_PER_DEG
            src = "EPSG:4326"
        else:
            X, Y, src = self.x0 + x, self.y0 + y, self.utm
        if crs == src:
            return X, Y
        tx, ty = transform(src, crs, X.ravel().tolist(), Y.ravel().tolist())
        return np.reshape(tx, x.shape), np.reshape(ty, x.shape)

    def from_crs(self, crs, X, Y):
        """Coordinates in ``crs`` -> local metres."""
        from rasterio.warp import transform

        X = np.asarray(X, float)
        Y = np.asarray(Y, float)
        if self.geographic:
            if crs != "EPSG:4326":
                lon, lat = transform(crs, "EPSG:4326", X.ravel().tolist(), Y.ravel().tolist())
                X, Y = np.reshape(lon, X.shape), np.reshape(lat, X.shape)
            return (
                (X - self.lon0) * _M_PER_DEG * math.cos(math.radians(self.lat0)),
                (Y - self.lat0) * _M_PER_DEG,
            )
        if crs != self.utm:
            ex, ey = transform(crs, self.utm, X.ravel().tolist(), Y.ravel().tolist())
            X, Y = np.reshape(ex, X.shape), np.reshape(ey, X.shape)
        return X - self.x0, Y - self.y0

    def raster_grid(self, crs, half_w, half_h, res_m, centre=(0.0, 0.0)):
        """A north-up raster (transform, rows, cols) in ``crs`` covering a local box."""
        from rasterio.transform import from_origin

        cx, cy = centre
        if crs == "EPSG:4326":
            d = res_m / _M_PER_DEG
            (w, e), (s, n) = self._lonlat_bounds(cx, cy, half_w, half_h)
            cols = int(math.ceil((e - w) / d))
            rows = int(math.ceil((n - s) / d))
            return from_origin(round(w, 7), round(n, 7), d, d), rows, cols
        cols = int(math.ceil(2 * half_w / res_m))
        rows = int(math.ceil(2 * half_h / res_m))
        X0, Y0 = self.to_crs(crs, np.array([cx - half_w]), np.array([cy + half_h]))
        t = from_origin(float(np.round(X0[0], 1)), float(np.round(Y0[0], 1)), res_m, res_m)
        return t, rows, cols

    def dem_grid(self, n, cell):
        """An n×n north-up DEM grid centred on the local origin: (transform, width_m, height_m).

        Projected: square cells of ``cell`` metres. EPSG:4326: square cells of ``cell / 111 320``
        degrees, longitude spacing doubled above 50° (as Copernicus GLO-30 widens it), so the
        raster is narrower in metres than tall.
        """
        from rasterio.transform import from_origin

        if not self.geographic:
            t = from_origin(self.x0 - 0.5 * n * cell, self.y0 + 0.5 * n * cell, cell, cell)
            return t, n * cell, n * cell
        d = cell / _M_PER_DEG
        dlon = d * (2.0 if self.lat0 > 50.0 else 1.0)
        width = n * dlon * _M_PER_DEG * math.cos(math.radians(self.lat0))
        lon, lat = self.to_crs("EPSG:4326", np.array([-0.5 * width]), np.array([0.5 * n * cell]))
        return from_origin(float(lon[0]), float(lat[0]), dlon, d), width, n * cell

    def _lonlat_bounds(self, cx, cy, half_w, half_h):
        xs = np.array([cx - half_w, cx + half_w, cx - half_w, cx + half_w, cx, cx])
        ys = np.array([cy - half_h, cy - half_h, cy + half_h, cy + half_h, cy - half_h, cy + half_h])
        lon, lat = self.to_crs("EPSG:4326", xs, ys)
        return (float(lon.min()), float(lon.max())), (float(lat.min()), float(lat.max()))


def _pixel_local(frame, crs, transform, rows, cols):
    """Local metric coordinates (x, y) of every pixel centre, each shape (rows, cols)."""
    c, r = np.meshgrid(np.arange(cols) + 0.5, np.arange(rows) + 0.5)
    X = transform.c + transform.a * c + transform.b * r
    Y = transform.f + transform.d * c + transform.e * r
    return frame.from_crs(crs, X, Y)


def _write_tif(path, array, crs, transform, *, unit=None, dtype="float32"):
    import rasterio

    arr = np.asarray(array)
    with rasterio.open(
        path,
        "w",
        driver="GTiff",
        width=arr.shape[1],
        height=arr.shape[0],
        count=1,
        dtype=dtype,
        crs=crs,
        transform=transform,
        compress="deflate",
    ) as dst:
        dst.write(arr.astype(dtype), 1)
        if unit is not None:
            dst.set_band_unit(1, unit)


# ---------------------------------------------------------------------------------------------
# probability


def _components(rng, centres, size):
    """1–3 Gaussian components (local metres) around the candidate centres, sized to the DEM."""
    n = int(rng.integers(1, 4))
    spread = min(400.0, 0.1 * size)
    out = []
    for k in range(n):
        cx, cy = centres[k % len(centres)]
        major = rng.uniform(220.0, max(230.0, min(500.0, size / 6.0)))
        minor = major * rng.uniform(0.4, 1.0)
        out.append(
            dict(
                mean=(cx + rng.uniform(-spread, spread), cy + rng.uniform(-spread, spread)),
                sigma=(major, minor),
                angle=rng.uniform(-90.0, 90.0),
                weight=rng.uniform(0.5, 1.0),
            )
        )
    return out


def _density(comps, X, Y):
    """Mixture density (unnormalised) at local points."""
    out = np.zeros_like(X)
    for c in comps:
        a = math.radians(c["angle"])
        dx, dy = X - c["mean"][0], Y - c["mean"][1]
        u = dx * math.cos(a) + dy * math.sin(a)
        v = -dx * math.sin(a) + dy * math.cos(a)
        s1, s2 = c["sigma"]
        out += c["weight"] / (s1 * s2) * np.exp(-0.5 * ((u / s1) ** 2 + (v / s2) ** 2))
    return out


def _probability(rng, folder, frame, comps, prefer_raster):
    """The mission's ``probability`` section: a GeoTIFF of the mixture or its components."""
    if not prefer_raster:
        items = []
        for c in comps:
            lon, lat = frame.to_crs("EPSG:4326", np.array([c["mean"][0]]), np.array([c["mean"][1]]))
            items.append(
                {
                    "mean": [round(float(lon[0]), 6), round(float(lat[0]), 6)],
                    "sigma_m": [round(c["sigma"][0], 1), round(c["sigma"][1], 1)],
                    "angle_deg": round(c["angle"], 1),
                    "weight": round(c["weight"], 3),
                }
            )
        return {"gaussians": {"crs": "EPSG:4326", "components": items}}
    crs = "EPSG:4326" if rng.random() < 0.4 else frame.crs
    xs = [c["mean"][0] for c in comps]
    ys = [c["mean"][1] for c in comps]
    reach = 3.5 * max(c["sigma"][0] for c in comps)
    cx, cy = 0.5 * (min(xs) + max(xs)), 0.5 * (min(ys) + max(ys))
    half_w = 0.5 * (max(xs) - min(xs)) + reach
    half_h = 0.5 * (max(ys) - min(ys)) + reach
    res = float(rng.choice([20.0, 30.0, 40.0, 50.0]))
    t, rows, cols = frame.raster_grid(crs, half_w, half_h, res, centre=(cx, cy))
    X, Y = _pixel_local(frame, crs, t, rows, cols)
    p = _density(comps, X, Y)
    if rng.random() < 0.3:  # uint8 0..250, as many SAR tools export
        _write_tif(folder / "poc.tif", np.rint(250.0 * p / p.max()), crs, t, dtype="uint8")
    else:
        _write_tif(folder / "poc.tif", p / p.sum(), crs, t)
    return {"raster": "poc.tif", "n_samples": 5000}


# ---------------------------------------------------------------------------------------------
# the mission


def _round(v, nd=1):
    return float(round(float(v), nd))


def _formation(rng, shape, height, min_agl, vehicle, lane):
    fixed = vehicle == "fixed-wing"
    if shape == "pyramid":  # followers half a spacing below the leader: keep them aloft
        spacing = rng.uniform(40.0, max(42.0, 2.0 * (height - min_agl) - 10.0))
    else:
        spacing = rng.uniform(60.0 if fixed else 40.0, 120.0)
    spacing = _round(spacing, 0)
    closest = spacing * (math.sqrt(3.0) / 2.0 if shape == "pyramid" else 1.0)
    sep = _round(min(rng.uniform(0.35, 0.75) * spacing, 0.79 * spacing, 0.95 * closest), 0)
    f = {
        "shape": shape,
        "spacing_m": spacing,
        "min_separation_m": max(sep, 10.0),
        "cycle_s": _round(rng.choice([3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 3.5, 4.5]), 1),
    }
    if shape == "custom":
        # multirotor: anywhere behind and beside the leader; fixed-wing: trailing, within a
        # quarter lane of the leader's track
        n = int(rng.integers(1, 4 if fixed else 5))
        back = (1.0, 1.0 + 1.4 * n) if fixed else (0.5, 2.5)
        side = 0.25 * lane if fixed else 1.5 * spacing
        pts = [np.zeros(3)]
        for _ in range(10_000):
            if len(pts) == n + 1:
                break
            cand = np.array(
                [rng.uniform(*back) * spacing, rng.uniform(-side, side), rng.uniform(-10.0, 10.0)]
            ).round(1)
            if min(np.linalg.norm(cand - p) for p in pts) >= spacing:
                pts.append(cand)
        f["offsets_m"] = [[float(v) for v in p] for p in pts[1:]]
    return f


def _flight(rng, vehicle, shape):
    lo = 70.0 if shape == "pyramid" else 40.0
    h = _round(rng.uniform(lo, 120.0), 0)
    fl = {"height_agl_m": h, "min_agl_m": _round(h * rng.uniform(0.45, 0.55), 0), "vehicle": vehicle}
    if vehicle == "fixed-wing":
        cruise = _round(rng.uniform(12.0, 18.0), 1)
        fl["max_speed_mps"] = _round(cruise + rng.uniform(0.0, 6.0), 1)
        fl["cruise_speed_mps"] = cruise
        if rng.random() < 0.5:
            fl["min_speed_mps"] = _round(cruise * rng.uniform(0.62, 0.8), 1)
        if rng.random() < 0.5:
            fl["max_bank_deg"] = _round(rng.uniform(25.0, 40.0), 0)
        if rng.random() < 0.5:
            fl["max_climb_mps"] = _round(rng.uniform(3.0, 6.0), 1)
            fl["max_descent_mps"] = _round(rng.uniform(3.0, 6.0), 1)
    else:
        vmax = _round(rng.uniform(8.0, 15.0), 1)
        fl["max_speed_mps"] = vmax
        if rng.random() < 0.5:
            fl["cruise_speed_mps"] = _round(vmax * rng.uniform(0.7, 1.0), 1)
        if rng.random() < 0.5:
            fl["max_climb_mps"] = _round(rng.uniform(2.0, 5.0), 1)
            fl["max_descent_mps"] = _round(rng.uniform(1.0, 3.0), 1)
    if rng.random() < 0.5:
        fl["max_accel_mps2"] = _round(rng.uniform(1.5, 4.0), 1)
    return fl


def make_scenario(
    folder: Path, seed: int, *, kind: str | None = None, vehicle: str | None = None, shape: str | None = None
) -> Path:
    """Write a random terrain and mission into ``folder``; return the mission YAML path.

    Parameters
    ----------
    folder : Path
        Created if missing. Receives ``mission.yaml``, ``dem.tif`` (not for ``flat_sea``) and, for
        a raster probability, ``poc.tif``; the mission's ``output.dir`` is ``out`` inside it.
    seed : int
        Seeds every random draw (and the mission's own ``seed``); same seed and options, same bytes.
    kind : str, optional
        One of :data:`KINDS`; default drawn from the seed.
    vehicle : str, optional
        ``multirotor`` or ``fixed-wing``; default drawn from the seed.
    shape : str, optional
        One of :data:`SHAPES`; default drawn from the seed.

    Returns
    -------
    Path
        The mission YAML.
    """
    import yaml

    rng = np.random.default_rng([20_111, int(seed)])
    # the three choices are always drawn, so an override leaves every other draw unchanged
    kind_d, vehicle_d, shape_d = (str(rng.choice(KINDS)), str(rng.choice(VEHICLES)), str(rng.choice(SHAPES)))
    kind, vehicle, shape = kind or kind_d, vehicle or vehicle_d, shape or shape_d
    if kind not in KINDS or vehicle not in VEHICLES or shape not in SHAPES:
        raise ValueError(f"unknown kind/vehicle/shape: {kind!r}, {vehicle!r}, {shape!r}")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)

    geographic = kind != "flat_sea" and rng.random() < 0.25
    frame = _Frame(rng, geographic)
    cell = _round(rng.uniform(15.0, 30.0), 0)
    n = int(rng.integers(120, 201))
    size = n * cell
    terrain: dict = {}
    centres = None
    step_m = 0.0  # the largest rise of the surface over two pixels (sets a fair ceiling)
    if kind == "flat_sea":
        terrain["flat"] = 0.0
    else:
        t, width, height = frame.dem_grid(n, cell)
        size = min(width, height)
        X, Y = _pixel_local(frame, frame.crs, t, n, n)
        unit = None
        if kind in ("ridged", "feet"):
            h = _ridged_terrain(rng, X, Y, cell, size)
            if kind == "feet":
                h, unit = h / FOOT_M, "ft"
        elif kind == "coast":
            h, d = _coast_terrain(rng, X, Y, cell, size)
            # search around the shore: centres on cells close to the shoreline
            near = np.argwhere((np.abs(d) < 150.0) & (np.abs(X) < 0.2 * size) & (np.abs(Y) < 0.2 * size))
            if len(near):
                pick = near[rng.integers(0, len(near), size=2)]
                centres = [(float(X[r, c]), float(Y[r, c])) for r, c in pick]
        else:
            h, (cx, cy, radius) = _depression_terrain(rng, X, Y, cell, size)
            centres = [(cx + rng.uniform(-0.5, 0.5) * radius, cy + rng.uniform(-0.5, 0.5) * radius)]
            terrain["sea_level_m"] = None
        _write_tif(folder / "dem.tif", h, frame.crs, t, unit=unit)
        hm = h * FOOT_M if unit == "ft" else h
        if terrain.get("sea_level_m", 0.0) is not None:
            hm = np.maximum(hm, 0.0)
        step_m = float(max(np.abs(hm[2:] - hm[:-2]).max(), np.abs(hm[:, 2:] - hm[:, :-2]).max()))
        dem_h, dem_px = hm, cell
        terrain = {"dem": "dem.tif", **terrain}
        if kind == "coast" and rng.random() < 0.3:
            terrain["sea_level_m"] = 0.0
    if centres is None:
        centres = [tuple(rng.uniform(-0.1, 0.1, size=2) * size)]
    comps = _components(rng, centres, size)
    cell_m = _round(rng.uniform(15.0, 30.0), 0)
    terrain["cell_m"] = cell_m
    terrain["cell_z_m"] = _round(cell_m * rng.choice([0.5, 0.75, 1.0]), 1)
    terrain["margin_m"] = _round(rng.uniform(300.0, 600.0), 0)

    probability = _probability(rng, folder, frame, comps, prefer_raster=rng.random() < 0.5)
    probability["components"] = "auto" if rng.random() < 0.5 else len(comps)
    probability["max_components"] = 4

    flight = _flight(rng, vehicle, shape)
    lane_cells = int(rng.integers(6 if vehicle == "fixed-wing" else 4, 11))
    lane = _round(lane_cells * cell_m, 0)
    formation = _formation(rng, shape, flight["height_agl_m"], flight["min_agl_m"], vehicle, lane)
    coverage: dict = {"lane_spacing_m": lane}
    if rng.random() < 0.4:
        c = comps[0]["mean"]
        lon, lat = frame.to_crs(
            "EPSG:4326",
            np.array([c[0] + rng.uniform(-600.0, 600.0)]),
            np.array([c[1] + rng.uniform(-600.0, 600.0)]),
        )
        coverage["start"] = [round(float(lon[0]), 6), round(float(lat[0]), 6)]
    tube = _round(max(1.5 * cell_m, rng.uniform(0.25, 0.42) * lane), 0)
    smoothing = {"tube_radius_m": tube, "saturation_m": _round(tube * rng.uniform(0.5, 0.8), 0)}
    formats = ["geojson", "csv"] + [f for f in ("plan", "waypoints") if rng.random() < 0.3]

    mission = {
        "name": f"random-{kind}-{seed}",
        "seed": int(seed),
        "terrain": terrain,
        "probability": probability,
        "area": {"mass": _round(rng.uniform(0.5, 0.7), 2)},
        "coverage": coverage,
        "flight": flight,
        "smoothing": smoothing,
        "formation": formation,
        "output": {"dir": "out", "formats": formats},
    }
    if rng.random() < 0.3:
        ups = [o[2] for o in formation.get("offsets_m", [])]
        top = flight["height_agl_m"] + max([0.0, *ups])
        # a ceiling a UAV can keep: the band between min_agl_m and the ceiling must hold the
        # largest rise of the surface within a sample step or two (a cliff higher than the band
        # is refused by the planner, rightly: no height keeps both over its edge)
        ceiling = max(top + rng.uniform(30.0, 80.0), flight["min_agl_m"] + 1.5 * step_m + 20.0)
        if vehicle == "fixed-wing" and step_m > 0.0:
            # a fixed-wing smooths its height over about v² / a: the band must hold the relief
            # within that distance
            from scipy.ndimage import maximum_filter, minimum_filter

            v = float(flight.get("max_speed_mps", 12.0))
            a = float(flight.get("max_accel_mps2", 2.5))
            w = max(3, 2 * int(math.ceil(2.0 * v * v / a / dem_px)) + 1)
            relief = float((maximum_filter(dem_h, w) - minimum_filter(dem_h, w)).max())
            ceiling = max(ceiling, flight["min_agl_m"] + relief + 30.0)
        mission["airspace"] = {"ceiling_agl_m": _round(ceiling, 0)}
    path = folder / "mission.yaml"
    text = (
        f"# random scenario: kind={kind}, vehicle={vehicle}, shape={shape}, seed={seed} "
        f"(tests/scenarios.py)\n"
    )
    text += yaml.safe_dump(mission, sort_keys=False, default_flow_style=None, width=100)
    path.write_text(text)
    return path


def add_launch(
    mission_path: Path,
    *,
    endurance_s: float | None = None,
    formats=("geojson", "csv", "plan", "waypoints", "gpx"),
) -> tuple[float, float]:
    """Put a launch site on a scenario's mission (and an endurance when given); return it.

    The site is the cell nearest the search zones that lies at least 150 m outside them, at
    least 30 % of the map's width from its edges (room for a fixed-wing's runway) and, where the
    map has land, on land: where a crew would stand. Deterministic (no draw).
    """
    import yaml
    from scipy.ndimage import distance_transform_edt

    from fm2plan.mission import load_mission
    from fm2plan.plan import team as pipeline

    m = yaml.safe_load(Path(mission_path).read_text())
    r = pipeline.run(load_mission(mission_path), until="skeleton")
    t = r.inputs.terrain
    g = r.inputs.grid
    X, Y = g.mesh()
    away = distance_transform_edt(r.zones.labels == 0) * g.cell
    xmin, ymin, xmax, ymax = g.bounds
    edge = np.minimum.reduce([X - xmin, xmax - X, Y - ymin, ymax - Y])
    ok = (away > 150.0) & (edge > 0.3 * min(g.nx, g.ny) * g.cell)
    if t.sea_level_m is not None and (t.height > t.sea_level_m + 1.0).any():
        ok &= t.height > t.sea_level_m + 1.0
    cand = np.flatnonzero(ok.ravel())
    k = int(cand[np.argmin(away.ravel()[cand])]) if len(cand) else int(np.argmax(edge.ravel()))
    lon, lat = t.to_lonlat(X.ravel()[k], Y.ravel()[k])
    site = (round(float(lon[0]), 7), round(float(lat[0]), 7))
    m["launch"] = {"at": list(site)}
    if endurance_s is not None:
        m["flight"]["endurance_s"] = float(endurance_s)
    m["output"]["formats"] = list(formats)
    Path(mission_path).write_text(yaml.safe_dump(m, sort_keys=False))
    return site


def drift_mission(
    folder: Path, *, shape: str = "leader-only", n: int = 3000, seed: int = 5, pattern: str | None = None
) -> Path:
    """A drift model's particles (lon, lat; ``n`` of them, drawn with ``seed``) in two clouds
    6 km apart off the Galician coast, on a flat sea, written as ``drift.csv`` with a mission
    (``drift.yaml``, its path returned) that fits a mixture to them: 80 m over the sea, lanes
    300 m apart, a formation of ``shape`` 150 m wide; ``pattern``: its ``coverage.pattern``
    (None: the key left out). The drift-particle maritime mission of issue 24's list."""
    import yaml

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    lat0, lon0 = DRIFT_ORIGIN[1], DRIFT_ORIGIN[0]
    m_per_deg_lon = _M_PER_DEG * math.cos(math.radians(lat0))
    a = rng.normal([0.0, 0.0], [900.0, 350.0], size=(2 * n // 3, 2))
    b = rng.normal([6000.0, 1500.0], [600.0, 300.0], size=(n // 3, 2))
    xy = np.vstack([a, b])
    lon = lon0 + xy[:, 0] / m_per_deg_lon
    lat = lat0 + xy[:, 1] / _M_PER_DEG
    lines = ["lon,lat"] + [f"{x:.6f},{y:.6f}" for x, y in zip(lon, lat)]
    (folder / "drift.csv").write_text("\n".join(lines) + "\n")
    mission = {
        "name": "drift",
        "seed": 3,
        "terrain": {"flat": 0.0, "cell_m": 50, "cell_z_m": 20, "margin_m": 1500},
        "probability": {"samples": "drift.csv", "components": "auto", "max_components": 4},
        "area": {"mass": 0.8},
        "coverage": {"lane_spacing_m": 300},
        "flight": {"height_agl_m": 80, "min_agl_m": 40, "max_speed_mps": 15},
        "smoothing": {"tube_radius_m": 100, "saturation_m": 60},
        "formation": {"shape": shape, "spacing_m": 150, "min_separation_m": 60},
    }
    if pattern is not None:
        mission["coverage"]["pattern"] = pattern
    path = folder / "drift.yaml"
    path.write_text(yaml.safe_dump(mission))
    return path


#: Where :func:`drift_mission`'s first cloud is centred (lon, lat).
DRIFT_ORIGIN = (-9.5, 43.5)
