"""Make the demo data: a synthetic Mount Washington DEM and its probability-of-containment raster.

Run from the repository root (outputs are committed; rerun only on purpose)::

    .venv/bin/python scripts/make_demo_data.py            # writes dem/ and configs/ files
    .venv/bin/python scripts/make_demo_data.py --out DIR  # writes both files into DIR instead

Outputs
-------
``dem/mount_washington.tif``
    550 x 550 cells of 15 m, float32 metres (rounded to 0.1 m), EPSG:32619 (UTM 19N), centred
    near 44.27°N 71.30°W. SYNTHETIC: a massif shaped like the Presidential Range (a SW-NE main
    ridge, a ~1,900 m summit, side spurs, glacial cirques, notches at ~500-650 m) built from
    analytic shapes plus seeded ridged fractal noise. It is not survey data.
``configs/poc_mount_washington.tif``
    Probability of containment of three disjoint elongated Gaussians (as in the paper's Fig. 9),
    written on purpose in a different CRS (EPSG:4326, 0.0005° pixels) and scale (uint8, peak
    250) than the DEM, to exercise reprojection and normalisation.

Everything derives from ``SEED``; the same numpy/scipy give the same arrays.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

SEED = 20140308
N = 550  # cells per side
CELL = 15.0  # metres
CRS = "EPSG:32619"
WEST, NORTH = 312_300.0, 4_908_600.0  # UTM 19N pixel edges (centre ~44.27°N 71.30°W)
SUMMIT_M, FLOOR_M = 1_910.0, 480.0

# Three disjoint Gaussians, metres relative to the DEM centre: (dx, dy, sigma_major, sigma_minor,
# angle_deg counter-clockwise from east, weight).
GAUSSIANS = (
    (-2200.0, 1900.0, 800.0, 280.0, 35.0, 0.40),
    (2100.0, 1300.0, 650.0, 250.0, -50.0, 0.25),
    (-300.0, -2300.0, 900.0, 300.0, 10.0, 0.35),
)
POC_RES_DEG = 0.0005
POC_PEAK = 250


def _octave_noise(
    rng: np.random.Generator, n: int, base: int, octaves: int, gain: float = 0.5, ridged: bool = False
) -> np.ndarray:
    """Sum of smooth value-noise octaves on an (n, n) array, roughly in [-1, 1] (or [0, 1])."""
    from scipy import ndimage

    out = np.zeros((n, n))
    amp, total = 1.0, 0.0
    for k in range(octaves):
        m = base * 2**k + 4
        coarse = rng.standard_normal((m, m))
        t = np.linspace(1.5, m - 2.5, n)  # sample inside, away from the spline's edges
        r, c = np.meshgrid(t, t, indexing="ij")
        layer = ndimage.map_coordinates(coarse, [r, c], order=3, mode="nearest")
        layer /= 1.5
        if ridged:
            layer = (1.0 - np.minimum(np.abs(layer), 1.0)) ** 2
        out += amp * layer
        total += amp
        amp *= gain
    return out / total


def _ridge_distance(px: np.ndarray, py: np.ndarray, x: np.ndarray, y: np.ndarray):
    """Distance from points (x, y) to a polyline and the along-line coordinate there, km."""
    best = np.full(x.shape, np.inf)
    along = np.zeros(x.shape)
    s0 = 0.0
    for i in range(len(px) - 1):
        ax, ay, bx, by = px[i], py[i], px[i + 1], py[i + 1]
        vx, vy = bx - ax, by - ay
        ln = np.hypot(vx, vy)
        t = np.clip(((x - ax) * vx + (y - ay) * vy) / (ln * ln), 0.0, 1.0)
        d = np.hypot(x - (ax + t * vx), y - (ay + t * vy))
        closer = d < best
        best = np.where(closer, d, best)
        along = np.where(closer, s0 + t * ln, along)
        s0 += ln
    return best, along


def massif(seed: int = SEED) -> np.ndarray:
    """The synthetic Presidential-Range-like massif.

    Returns
    -------
    ndarray, shape (550, 550), float32
        Heights in raster order (row 0 north, column 0 west), metres, rounded to 0.1 m.
    """
    from scipy import ndimage

    rng = np.random.default_rng(seed)
    c = (np.arange(N) + 0.5) * CELL / 1000.0 - N * CELL / 2000.0  # km from the centre
    x = c[None, :]
    y = -c[:, None]  # row 0 is north
    x, y = np.broadcast_arrays(x, y)

    # main ridge SW -> NE through the summit at the origin, a little sinuous
    rx = np.array([-5.2, -3.6, -2.1, -0.9, 0.0, 1.1, 2.2, 3.2, 4.4, 5.5])
    ry = np.array([-4.4, -3.3, -2.0, -0.8, 0.0, 0.9, 2.1, 2.9, 3.5, 4.3])
    d, s = _ridge_distance(rx, ry, x, y)
    # the along-ridge coordinate jumps where the nearest segment changes: smooth it (300 m)
    s = ndimage.gaussian_filter(s, 20.0, mode="nearest")
    s0 = _ridge_distance(rx, ry, np.zeros(1), np.zeros(1))[1][0]  # summit's ridge coordinate
    # crest height along the ridge: a col-and-peak sequence (Monroe, Washington, Clay, Jefferson,
    # Adams, Madison) over a crest that falls off towards both ends
    peaks = (
        (-3.9, 330.0, 0.7),
        (-2.3, 520.0, 0.6),
        (0.0, 780.0, 0.8),
        (1.5, 540.0, 0.5),
        (2.8, 640.0, 0.6),
        (4.0, 680.0, 0.6),
        (5.1, 520.0, 0.5),
    )
    crest = 560.0 * np.exp(-(((s - s0) / 6.0) ** 2))
    for sp, amp, w in peaks:
        crest += amp * np.exp(-(((s - s0 - sp) / w) ** 2))
    # cross profile: steep upper slopes, concave lower slopes
    width = 1.45 + 0.35 * np.cos((s - s0) * 0.9)
    h = crest * np.exp(-((d / width) ** 1.6))

    # spurs: Boott Spur (SE), Nelson Crag (E), the Ammonoosuc ridge (W), Castellated ridge (N);
    # the landscape takes the higher of the main ridge and each spur (no pile-up at the summit)
    for ang, length, amp, w in (
        (-40.0, 3.6, 1050.0, 0.55),
        (15.0, 3.2, 900.0, 0.5),
        (195.0, 3.8, 1000.0, 0.6),
        (100.0, 2.6, 850.0, 0.45),
    ):
        a = np.radians(ang)
        ex, ey = 0.4 * np.cos(a), 0.4 * np.sin(a)
        ds, ss = _ridge_distance(np.array([ex, length * np.cos(a)]), np.array([ey, length * np.sin(a)]), x, y)
        h = np.maximum(h, amp * np.exp(-ss / (0.6 * length)) * np.exp(-((ds / w) ** 1.5)))

    # glacial cirques and ravines: Tuckerman (SE), Huntington (E), Great Gulf (N), Ammonoosuc
    for cx, cy, depth, r in (
        (1.1, -1.2, 260.0, 0.55),
        (1.4, 0.2, 200.0, 0.45),
        (0.7, 1.9, 330.0, 0.9),
        (-1.6, 0.5, 180.0, 0.6),
        (3.3, 1.9, 210.0, 0.6),
    ):
        h -= depth * np.exp(-(((x - cx) ** 2 + (y - cy) ** 2) / (r * r)))

    # valleys: Pinkham Notch (N-S, east) and the Ammonoosuc / Crawford side (west), a base tilt
    base = 120.0 + 25.0 * x - 10.0 * y
    base -= 110.0 * np.exp(-(((x - 3.4 + 0.25 * y) / 0.9) ** 2))
    base -= 90.0 * np.exp(-(((x + 3.2 - 0.2 * y) / 1.0) ** 2))
    h += base

    # texture: ridged fractal noise where the slopes are high, gentle noise in the valleys
    frac = np.clip(h / 1100.0, 0.0, 1.0)
    rough = _octave_noise(rng, N, 5, 6, gain=0.6, ridged=True)
    smooth = _octave_noise(rng, N, 3, 4, gain=0.5)
    h += 420.0 * frac**1.2 * (rough - rough.mean()) + 90.0 * smooth

    h = FLOOR_M + (h - h.min()) * (SUMMIT_M - FLOOR_M) / (h.max() - h.min())
    return np.round(h, 1).astype(np.float32)


def dem_transform():
    from rasterio.transform import from_origin

    return from_origin(WEST, NORTH, CELL, CELL)


def dem_centre_xy() -> tuple[float, float]:
    return WEST + N * CELL / 2.0, NORTH - N * CELL / 2.0


def poc_raster():
    """The POC raster: (array uint8 (rows, cols), transform, crs) in EPSG:4326.

    Notes
    -----
    Each pixel holds the mixture density at its centre (evaluated in UTM metres) times the
    pixel's ground area, scaled so the largest value is ``POC_PEAK``; values below 1 are 0.
    """
    from rasterio.transform import from_origin
    from rasterio.warp import transform as _tx

    cx, cy = dem_centre_xy()
    half = N * CELL / 2.0
    lon, lat = _tx(
        CRS,
        "EPSG:4326",
        [cx - half, cx + half, cx - half, cx + half],
        [cy - half, cy - half, cy + half, cy + half],
    )
    west = np.floor(min(lon) / POC_RES_DEG) * POC_RES_DEG
    east = np.ceil(max(lon) / POC_RES_DEG) * POC_RES_DEG
    south = np.floor(min(lat) / POC_RES_DEG) * POC_RES_DEG
    north = np.ceil(max(lat) / POC_RES_DEG) * POC_RES_DEG
    cols = int(round((east - west) / POC_RES_DEG))
    rows = int(round((north - south) / POC_RES_DEG))
    t = from_origin(west, north, POC_RES_DEG, POC_RES_DEG)
    cc, rr = np.meshgrid(np.arange(cols) + 0.5, np.arange(rows) + 0.5)
    plon = t.a * cc + t.b * rr + t.c
    plat = t.d * cc + t.e * rr + t.f
    px, py = _tx("EPSG:4326", CRS, plon.ravel().tolist(), plat.ravel().tolist())
    px = np.asarray(px).reshape(rows, cols) - cx
    py = np.asarray(py).reshape(rows, cols) - cy
    dens = mixture_density(px, py)
    area = np.cos(np.radians(plat))  # pixel ground area, up to a constant
    v = dens * area
    v = np.floor(POC_PEAK * v / v.max() + 0.5)
    return v.astype(np.uint8), t, "EPSG:4326"


def mixture_density(dx, dy) -> np.ndarray:
    """Density (per m²) of :data:`GAUSSIANS` at offsets (metres) from the DEM centre."""
    out = np.zeros(np.shape(dx))
    wsum = sum(g[5] for g in GAUSSIANS)
    for mx, my, s1, s2, ang, w in GAUSSIANS:
        a = np.radians(ang)
        u = (dx - mx) * np.cos(a) + (dy - my) * np.sin(a)
        v = -(dx - mx) * np.sin(a) + (dy - my) * np.cos(a)
        out += (w / wsum) * np.exp(-0.5 * ((u / s1) ** 2 + (v / s2) ** 2)) / (2 * np.pi * s1 * s2)
    return out


def write_all(dem_path: Path, poc_path: Path) -> None:
    import rasterio

    dem_path.parent.mkdir(parents=True, exist_ok=True)
    poc_path.parent.mkdir(parents=True, exist_ok=True)
    h = massif()
    with rasterio.open(
        dem_path,
        "w",
        driver="GTiff",
        width=N,
        height=N,
        count=1,
        dtype="float32",
        crs=CRS,
        transform=dem_transform(),
        compress="deflate",
        predictor=3,
        nodata=-9999.0,
    ) as dst:
        dst.write(h, 1)
        dst.update_tags(SOURCE="synthetic massif, scripts/make_demo_data.py", SEED=str(SEED), UNITS="metres")
    p, t, crs = poc_raster()
    with rasterio.open(
        poc_path,
        "w",
        driver="GTiff",
        width=p.shape[1],
        height=p.shape[0],
        count=1,
        dtype="uint8",
        crs=crs,
        transform=t,
        compress="deflate",
    ) as dst:
        dst.write(p, 1)
        dst.update_tags(
            SOURCE="three Gaussians, scripts/make_demo_data.py",
            SCALE=f"0..{POC_PEAK}, relative probability per pixel",
        )


def main(argv=None) -> None:
    root = Path(__file__).resolve().parents[1]
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--out",
        type=Path,
        default=None,
        help="write both files into this folder instead of dem/ and configs/",
    )
    args = ap.parse_args(argv)
    if args.out is None:
        dem, poc = root / "dem" / "mount_washington.tif", root / "configs" / "poc_mount_washington.tif"
    else:
        dem, poc = args.out / "mount_washington.tif", args.out / "poc_mount_washington.tif"
    write_all(dem, poc)
    print(f"wrote {dem}\nwrote {poc}")


if __name__ == "__main__":
    main()
