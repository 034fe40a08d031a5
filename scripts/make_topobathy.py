"""Make the maritime demo DEM: a synthetic coastal topobathy GeoTIFF (land and seabed in one raster).

Run from the repository root (the output is committed; rerun only on purpose)::

    .venv/bin/python scripts/make_topobathy.py            # writes configs/coast_topobathy.tif
    .venv/bin/python scripts/make_topobathy.py --out DIR  # writes it into DIR instead

Output
------
``configs/coast_topobathy.tif``
    240 x 200 cells of 25 m (6 x 5 km), float32 metres (rounded to 0.1 m) above mean sea level,
    EPSG:32630 (UTM 30N), near 37.6°N 0.65°W (off a Mediterranean cape). SYNTHETIC, not survey
    data: hills up to ~90 m on the west, a wiggly coast, a shelf falling eastwards to ~-140 m, a
    shoal rising to ~-28 m in the middle of the search area (where the submarines' pyramid must
    rise and deform), a small rocky islet (a cell or two above the sea) to the north, and seeded
    fractal roughness. ``configs/coast_ship.yaml`` plans a ship and four mini-submarines over it
    (paper Fig. 23).

Everything derives from ``SEED``; the same numpy/scipy give the same array.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

SEED = 2323
NX, NY = 240, 200  # columns (east), rows (north)
CELL = 25.0  # metres
CRS = "EPSG:32630"
WEST, NORTH = 680_000.0, 4_167_000.0  # UTM 30N pixel edges (~37.6°N 0.65°W)


def _noise(rng: np.random.Generator, ny: int, nx: int, base: int, octaves: int) -> np.ndarray:
    """Fractal value noise in [-1, 1], shape (ny, nx)."""
    from scipy.ndimage import zoom

    out = np.zeros((ny, nx))
    amp, total = 1.0, 0.0
    for o in range(octaves):
        k = base * 2**o
        coarse = rng.uniform(-1.0, 1.0, (k + 1, k + 1))
        z = zoom(coarse, ((ny - 1) / k + 1e-9, (nx - 1) / k + 1e-9), order=3)[:ny, :nx]
        out += amp * z
        total += amp
        amp *= 0.5
    return out / total


def topobathy(seed: int = SEED, nx: int = NX, ny: int = NY, cell: float = CELL) -> np.ndarray:
    """The DEM, metres, shape (ny, nx), raster order (row 0 north)."""
    rng = np.random.default_rng(seed)
    x = (np.arange(nx) + 0.5) * cell  # metres from the west edge
    y = (np.arange(ny)[::-1] + 0.5) * cell  # metres from the south edge (row 0 north)
    X, Y = np.meshgrid(x, y)
    w, h = nx * cell, ny * cell
    # the coast: a north-south line a fifth of the way in, wiggling by ~300 m
    coast = 0.2 * w + 250.0 * np.sin(2 * np.pi * Y / (0.6 * h)) + 120.0 * np.sin(2 * np.pi * Y / (0.17 * h))
    d = X - coast  # metres offshore (negative on land)
    land = 90.0 * np.tanh(-d / 900.0) * (0.7 + 0.3 * np.cos(2 * np.pi * Y / h))
    shelf = -140.0 * (1.0 - np.exp(-d / 1400.0))
    # a shoal in the middle of the search area, its top cut at ~-28 m
    sx, sy = 0.58 * w, 0.45 * h
    shoal = 110.0 * np.exp(-(((X - sx) / 450.0) ** 2 + ((Y - sy) / 320.0) ** 2))
    sea = np.maximum(shelf, np.minimum(shelf + shoal, -28.0))
    z = np.where(d < 0, land, sea)
    # a small islet to the north-east of the shoal
    ix, iy = 0.5 * w, 0.85 * h
    islet = 150.0 * np.exp(-(((X - ix) / 120.0) ** 2 + ((Y - iy) / 100.0) ** 2))
    z = np.where(d > 0, z + islet, z)
    z += 4.0 * _noise(rng, ny, nx, 6, 4)
    return np.round(z, 1).astype(np.float32)


def main(argv=None) -> None:
    import rasterio
    from rasterio.transform import from_origin

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("configs"), help="folder to write into")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    z = topobathy()
    path = args.out / "coast_topobathy.tif"
    profile = dict(
        driver="GTiff",
        width=NX,
        height=NY,
        count=1,
        dtype="float32",
        crs=CRS,
        transform=from_origin(WEST, NORTH, CELL, CELL),
        compress="deflate",
        predictor=3,
    )
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(z, 1)
    print(f"{path}: {NX} x {NY} cells of {CELL:g} m, {float(z.min()):.1f} .. {float(z.max()):.1f} m")


if __name__ == "__main__":
    main()
