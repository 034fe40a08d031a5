"""Benchmark of the formation stage on a synthetic demo-sized mission.

Triangle formation (spacing 100 m, min separation 50 m), leader at 60 m above hilly synthetic
terrain (15 m cells) on a ~30 km lawnmower at 12 m/s, cycle 5 s, default window. Prints the
wall time (second run, after numba's cache is warm), the window, the samples and the measured
minimum separation and AGL.

Run: ``.venv/bin/python benchmarks/bench_formation.py [--km 30]``.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from fm2plan.core.clearance import Clearance
from fm2plan.core.envelope import Envelope
from fm2plan.core.model import Grid, Path3D
from fm2plan.core.terrain import Terrain
from fm2plan.flight import formation as fmod


def demo_case(km: float = 30.0, seed: int = 0):
    """Synthetic hilly terrain and a lawnmower leader path of about ``km`` kilometres."""
    rng = np.random.default_rng(seed)
    cell = 15.0
    lane = 150.0
    length = 2800.0
    n_lanes = max(2, int(round(km * 1000.0 / (length + lane))))
    nx = int((length + 800.0) / cell)
    ny = int((n_lanes * lane + 800.0) / cell)
    grid = Grid("EPSG:32619", 0.0, 0.0, cell, nx, ny)
    X, Y = grid.mesh()
    H = np.zeros(grid.shape)
    for _ in range(12):
        cx, cy = rng.uniform(0, nx * cell), rng.uniform(0, ny * cell)
        H += rng.uniform(30, 120) * np.exp(-((X - cx) ** 2 + (Y - cy) ** 2) / (2 * 350.0**2))
    terrain = Terrain.from_array(H, grid)
    pts = []
    x0, x1 = 400.0, 400.0 + length
    for k in range(n_lanes):
        y = 400.0 + k * lane
        xs = np.arange(x0, x1, 10.0)
        if k % 2:
            xs = xs[::-1]
        pts.append(np.column_stack([xs, np.full_like(xs, y)]))
        if k < n_lanes - 1:  # half-circle turn to the next lane
            a = np.linspace(-math.pi / 2, math.pi / 2, 24)
            cxt = x1 if k % 2 == 0 else x0
            sgn = 1.0 if k % 2 == 0 else -1.0
            pts.append(
                np.column_stack([cxt + sgn * 0.5 * lane * np.cos(a), y + 0.5 * lane + 0.5 * lane * np.sin(a)])
            )
    xy = np.vstack(pts)
    z = terrain.height_at(xy[:, 0], xy[:, 1]) + 60.0
    xyz = np.column_stack([xy, z])
    return terrain, Path3D(xyz=xyz, agl=np.full(len(z), 60.0), ideal=xyz.copy())


def measure(km: float = 30.0, cycle: float = 5.0, window: float | None = None) -> dict:
    """Plan the triangle on :func:`demo_case` (warm); print the line and return its figures."""
    terrain, leader = demo_case(km)
    spacing = 100.0
    off = (
        (spacing * math.cos(math.radians(30)), -spacing / 2, 0.0),
        (spacing * math.cos(math.radians(30)), spacing / 2, 0.0),
    )
    kw = dict(
        offsets=off,
        envelope=Envelope(max_speed_mps=12.0, cruise_speed_mps=12.0),
        min_separation_m=50.0,
        height_agl_m=60.0,
        cycle_s=cycle,
        window_m=window,
        cell_z_m=15.0,
        saturation_m=30.0,
        clearance=Clearance.over(terrain, min_agl_m=30.0),
    )
    short = Path3D(xyz=leader.xyz[:60], agl=leader.agl[:60], ideal=leader.ideal[:60])
    fmod.formation(short, terrain, **kw)  # warm-up: numba cache load / compile
    t0 = time.perf_counter()
    f = fmod.formation(leader, terrain, **kw)
    wall = time.perf_counter() - t0
    length = float(np.linalg.norm(np.diff(leader.xyz, axis=0), axis=1).sum())
    w = window or fmod.default_window_m(
        cruise_speed_mps=12.0, cycle_s=cycle, min_separation_m=50.0, cell_m=terrain.grid.cell
    )
    agl = min(float(tr.agl.min()) for tr in f.tracks)
    print(
        f"formation: triangle, leader {length / 1000:.1f} km, flight {f.tracks[0].t[-1]:.0f} s, "
        f"cycle {cycle:g} s, window half-width {w:.0f} m, "
        f"{len(f.tracks[0].t)} samples/UAV: {wall:.2f} s "
        f"(min separation {f.min_separation_m:.1f} m, min AGL {agl:.1f} m)",
        flush=True,
    )
    return dict(
        km=length / 1000,
        flight_s=float(f.tracks[0].t[-1]),
        samples=len(f.tracks[0].t),
        wall_s=wall,
        min_separation_m=float(f.min_separation_m),
        min_agl_m=agl,
    )


def figures(quick: bool = False) -> list[dict]:
    """The 30 km case (``quick``: 10 km) as a row of the common table; no goal."""
    from _figures import figure

    r = measure(10.0 if quick else 30.0)
    return [
        figure(
            f"formation, triangle, {r['km']:.0f} km synthetic lawnmower, warm",
            r["wall_s"],
            "s",
            note=f"{r['samples']:,} samples/UAV; min separation "
            f"{r['min_separation_m']:.1f} m, min AGL {r['min_agl_m']:.1f} m",
        )
    ]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--km", type=float, default=30.0)
    ap.add_argument("--cycle", type=float, default=5.0)
    ap.add_argument("--window", type=float, default=None)
    args = ap.parse_args()
    measure(args.km, args.cycle, args.window)


if __name__ == "__main__":
    main()
