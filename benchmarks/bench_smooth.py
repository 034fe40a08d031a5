"""Benchmark of the smoothing stage at the paper's scale (§3.1, Figs 7–8): not a test.

The demo DEM (``dem/mount_washington.tif``, a synthetic massif with 1,000+ m of relief) on a
550×550 grid of 15 m cells and on a 750×750 grid of 11 m cells (the paper's "more resolution"),
with a dense zigzag: three rotated lawnmower zones at 75 m spacing (half the demo's 150 m)
joined by transits. Prints, per grid: path length, pieces, nz, voxels touched, warm wall time
(the numba kernels compiled by a first run), and the peak of Python/numpy allocations during
the timed call (tracemalloc) and the process's maximum RSS.

Run: ``.venv/bin/python benchmarks/bench_smooth.py`` (about a minute on 2 cores).
"""

from __future__ import annotations

import math
import resource
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fm2plan.core.clearance import Clearance  # noqa: E402
from fm2plan.core.model import TRANSECT, TRANSIT, Path2D  # noqa: E402
from fm2plan.flight.smooth import smooth_with_info  # noqa: E402
from fm2plan.inputs.dem import load_terrain  # noqa: E402
from fm2plan.mission import TerrainConfig  # noqa: E402

PARAMS = dict(height_agl_m=60.0, tube_radius_m=30.0, saturation_m=30.0)
MIN_AGL_M = 30.0
SPACING = 75.0


def lawnmower(centre, length, width, angle_deg, spacing):
    """Vertices and kinds of a boustrophedon over a rotated rectangle."""
    a = math.radians(angle_deg)
    u = np.array([math.cos(a), math.sin(a)])  # along the transects
    v = np.array([-u[1], u[0]])
    pts, kinds = [], []
    offs = np.arange(-0.5 * width, 0.5 * width + 1e-9, spacing)
    for k, o in enumerate(offs):
        e0 = np.asarray(centre) + o * v - 0.5 * length * u
        e1 = np.asarray(centre) + o * v + 0.5 * length * u
        a0, a1 = (e0, e1) if k % 2 == 0 else (e1, e0)
        pts += [a0, a1]
        kinds += [TRANSECT, TRANSIT]
    return pts, kinds


def dense_zigzag(grid) -> Path2D:
    W = grid.nx * grid.cell
    H = grid.ny * grid.cell
    zones = [
        ((0.30 * W, 0.62 * H), 0.28 * W, 0.16 * H, 35.0),
        ((0.62 * W, 0.70 * H), 0.22 * W, 0.14 * H, -20.0),
        ((0.55 * W, 0.30 * H), 0.30 * W, 0.18 * H, 10.0),
    ]
    pts, kinds, zone = [], [], []
    for z, (c, L, Wd, ang) in enumerate(zones, start=1):
        p, k = lawnmower((grid.x0 + c[0], grid.y0 + c[1]), L, Wd, ang, SPACING)
        pts += p
        kinds += k
        zone += [z] * len(p)
    kinds[-1] = TRANSECT
    return Path2D(
        xy=np.array(pts), kind=np.array(kinds, np.int8), zone=np.array(zone, np.int32), lane_spacing_m=SPACING
    )


def measure(grids=((550, 15.0), (750, 11.0))) -> list[dict]:
    """Smooth the dense zigzag on each ``(n, cell)`` grid; print a line per grid and return them."""
    dem = ROOT / "dem" / "mount_washington.tif"
    print(
        f"{'grid':>9} {'cell':>5} {'path km':>8} {'pieces':>6} {'nz':>4} {'tube vox':>9} "
        f"{'region vox':>10} {'largest region':>16} {'warm s':>7} {'peak MiB':>8} {'maxRSS MiB':>10}"
    )
    rows = []
    for n, cell in grids:
        terrain = load_terrain(TerrainConfig(dem=dem, cell_m=cell, cell_z_m=cell))
        terrain = type(terrain).from_array(
            terrain.height[:n, :n],
            type(terrain.grid)(
                terrain.grid.crs,
                terrain.grid.x0,
                terrain.grid.y0,
                cell,
                min(n, terrain.grid.nx),
                min(n, terrain.grid.ny),
            ),
        )
        path = dense_zigzag(terrain.grid)
        kw = dict(PARAMS, cell_z_m=cell, clearance=Clearance.over(terrain, min_agl_m=MIN_AGL_M))
        smooth_with_info(path, terrain, **kw)  # compile / warm up
        t0 = time.perf_counter()
        out, info = smooth_with_info(path, terrain, **kw)
        dt = time.perf_counter() - t0
        tracemalloc.start()
        smooth_with_info(path, terrain, **kw)
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        length = np.linalg.norm(np.diff(out.xyz, axis=0), axis=1).sum() / 1000
        big = max(info["regions"], key=lambda r: r.size).shape
        print(
            f"{terrain.grid.nx:>4}×{terrain.grid.ny:<4} {cell:>5g} {length:>8.1f} {info['pieces']:>6} "
            f"{info['nz']:>4} {info['tube_voxels']:>9} {info['region_voxels']:>10} {str(big):>16} "
            f"{dt:>7.2f} {peak:>8.1f} {rss:>10.0f}"
        )
        print(
            f"          agl min {out.agl.min():.1f} m, median {np.median(out.agl):.1f} m, "
            f"raised points {info['raised_points']}, relief under the path "
            f"{np.ptp(out.ideal[:, 2]):.0f} m",
            flush=True,
        )
        rows.append(
            dict(
                grid=f"{terrain.grid.nx}×{terrain.grid.ny}",
                cell=cell,
                km=length,
                pieces=info["pieces"],
                nz=info["nz"],
                tube_voxels=info["tube_voxels"],
                warm_s=dt,
                peak_mib=peak,
                max_rss_mib=rss,
            )
        )
    return rows


def figures(quick: bool = False) -> list[dict]:
    """The warm seconds per grid as rows of the common table (``quick``: the 550×550 grid only).
    No goal: the paper's scale, to follow over time."""
    from _figures import figure

    grids = ((550, 15.0),) if quick else ((550, 15.0), (750, 11.0))
    return [
        figure(
            f"smooth {r['grid']} ({r['cell']:g} m), dense 75 m zigzag, warm",
            r["warm_s"],
            "s",
            note=f"{r['km']:.0f} km of path, {r['pieces']} pieces, nz {r['nz']}, "
            f"{r['tube_voxels']:,} tube voxels, peak alloc {r['peak_mib']:.0f} MiB",
        )
        for r in measure(grids)
    ]


def main() -> None:
    measure()


if __name__ == "__main__":
    main()
