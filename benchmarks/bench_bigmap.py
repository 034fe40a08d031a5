"""Cost scales with the mission, not the map: the same small search on a 550² and a 5000² DEM.

Issue 6 asks that a 5,000×5,000-cell DEM cost about what its tube costs. Ten 2 km lanes 150 m
apart near one corner of a synthetic rolling terrain (15 m cells), smoothed and flown by a
triangle; the times (warm) should be about equal for both map sizes (:func:`figures`: the
larger map's over the smaller's <= :data:`GOAL_RATIO`, per stage).
Run: ``.venv/bin/python benchmarks/bench_bigmap.py``.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from fm2plan.core.clearance import Clearance
from fm2plan.core.envelope import Envelope
from fm2plan.core.model import TRANSECT, TRANSIT, Grid, Path2D
from fm2plan.core.terrain import Terrain
from fm2plan.flight.formation import formation
from fm2plan.flight.smooth import smooth

SMOOTH = dict(height_agl_m=60, cell_z_m=15, tube_radius_m=45, saturation_m=30)
MIN_AGL_M = 30
FORM = dict(
    offsets=((86.6, -50.0, 0.0), (86.6, 50.0, 0.0)),
    envelope=Envelope(max_speed_mps=12.0, cruise_speed_mps=12.0),
    min_separation_m=50,
    height_agl_m=60,
    cycle_s=5,
    window_m=None,
    cell_z_m=15,
    saturation_m=30,
)


REPEATS = 5


def case(n: int) -> tuple[float, float]:
    g = Grid("EPSG:32619", 0.0, 0.0, 15.0, n, n)
    X, Y = g.mesh()
    terrain = Terrain.from_array(500 + 200 * np.sin(X / 900) * np.cos(Y / 700), g)
    pts, kind = [], []
    for k in range(10):
        x = 1000.0 + 150.0 * k
        ys = (1000.0, 3000.0) if k % 2 == 0 else (3000.0, 1000.0)
        pts += [(x, ys[0]), (x, ys[1])]
        kind += [TRANSECT, TRANSIT]
    path = Path2D(np.array(pts), np.array(kind, np.int8), np.ones(len(pts), np.int32), 150.0)
    clearance = Clearance.over(terrain, min_agl_m=MIN_AGL_M)
    leader = smooth(path, terrain, clearance=clearance, **SMOOTH)  # warm-up
    formation(leader, terrain, clearance=clearance, **FORM)
    ts, tf = [], []
    for _ in range(REPEATS):  # runs of ~50 ms: the best of a few, as timeit does
        t = time.perf_counter()
        leader = smooth(path, terrain, clearance=clearance, **SMOOTH)
        ts.append(time.perf_counter() - t)
        t = time.perf_counter()
        formation(leader, terrain, clearance=clearance, **FORM)
        tf.append(time.perf_counter() - t)
    return min(ts), min(tf)


# "About equal" as a check: the larger map may cost at most this many times the smaller's (its
# area is 83 times larger; the timings are ~0.1-1 s, so the machine's noise is ~10-20 %).
GOAL_RATIO = 1.5


def measure(sizes=(550, 5000)) -> dict[int, tuple[float, float]]:
    """Smooth and formation seconds per DEM size; printed as a table and returned."""
    logging.getLogger("fm2plan").setLevel(logging.ERROR)
    print(f"{'DEM cells':>12} {'smooth s':>9} {'formation s':>12}")
    out = {}
    for n in sizes:
        out[n] = ts, tf = case(n)
        print(f"{n:>5}x{n:<6} {ts:9.3f} {tf:12.3f}", flush=True)
    return out


def figures(quick: bool = False) -> list[dict]:
    """The larger map's seconds over the smaller's, per stage, as rows of the common table
    (``quick``: 1500² instead of 5000²); goal: at most :data:`GOAL_RATIO`."""
    from _figures import figure

    small, big = (550, 1500) if quick else (550, 5000)
    t = measure((small, big))
    return [
        figure(
            f"{stage}, same search on a {big}² / {small}² DEM",
            t[big][k] / t[small][k],
            "×",
            goal=("<=", GOAL_RATIO),
            note=f"{t[big][k]:.3f} s vs {t[small][k]:.3f} s; best of {REPEATS}",
        )
        for k, stage in enumerate(("smooth", "formation"))
    ]


def main() -> None:
    measure()


if __name__ == "__main__":
    main()
