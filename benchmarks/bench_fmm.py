"""Benchmark fm2plan's Fast Marching against scikit-fmm: same process, same grids, same source.

Run ``make bench`` (or ``.venv/bin/python benchmarks/bench_fmm.py [--quick]``). For each grid
(3D 550x550x40 and 2D 4000x4000; ``--quick``: 200x200x20 and 1000x1000), each speed (constant 1
and random uniform in [0.5, 2], seeded) and each order (1, 2) it prints the seconds of both codes,
ns per cell, the mean relative error against the analytic distance for cells farther than 100
cells from the source (constant speed only) and the speed-up ``skfmm / fm2plan``.

Both codes start from the same point source at the grid centre: fm2plan with ``sources`` = that
cell, scikit-fmm with ``phi`` = the exact distance to it (zero at the cell, so its initial band is
exact too). The numba kernels are compiled (or loaded from cache) before timing. Timings are
wall-clock seconds, best of ``--repeat`` runs; the machine is shared, so the load average is
printed before and after.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def _best(fn, repeat):
    best = np.inf
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def _far_error(T, r):
    far = r > 100.0
    if not far.any():
        return float("nan")
    return float(np.mean(np.abs(T[far] - r[far]) / r[far]))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller grids (seconds, not minutes)")
    parser.add_argument("--repeat", type=int, default=1, help="runs per case, best kept (default 1)")
    args = parser.parse_args(argv)

    import skfmm

    from fm2plan.fmm import travel_time

    grids = [(200, 200, 20), (1000, 1000)] if args.quick else [(550, 550, 40), (4000, 4000)]
    # Compile (or load) every kernel signature used below before timing anything.
    for nd in (2, 3):
        for order in (1, 2):
            travel_time(np.ones((6,) * nd), np.array([(2,) * nd]), order=order)

    print(f"load average before: {os.getloadavg()[0]:.2f} ({os.cpu_count()} cores)")
    header = f"{'grid':>14} {'speed':>6} {'ord':>3} | {'fm2plan s':>9} {'ns/cell':>7} {'err %':>7} | {'skfmm s':>8} {'ns/cell':>7} {'err %':>7} | {'speed-up':>8}"
    print(header)
    print("-" * len(header))
    rows = []
    for shape in grids:
        centre = tuple(s // 2 for s in shape)
        grid = np.indices(shape, dtype=np.float64)
        r = np.sqrt(sum((grid[a] - centre[a]) ** 2 for a in range(len(shape))))
        del grid
        for kind in ("const", "random"):
            if kind == "const":
                speed = np.ones(shape)
            else:
                speed = np.random.default_rng(0).uniform(0.5, 2.0, size=shape)
            for order in (1, 2):
                t_ours, T = _best(lambda: travel_time(speed, np.array([centre]), order=order), args.repeat)
                err_ours = _far_error(T, r) if kind == "const" else float("nan")
                del T
                t_sk, S = _best(lambda: skfmm.travel_time(r, speed, order=order), args.repeat)
                err_sk = _far_error(S, r) if kind == "const" else float("nan")
                del S
                n = speed.size
                name = "x".join(map(str, shape))
                row = (name, kind, order, t_ours, 1e9 * t_ours / n, 100 * err_ours, t_sk, 1e9 * t_sk / n, 100 * err_sk, t_sk / t_ours)
                rows.append(row)
                print(
                    f"{name:>14} {kind:>6} {order:>3} | {t_ours:9.2f} {row[4]:7.0f} {row[5]:7.3f} | "
                    f"{t_sk:8.2f} {row[7]:7.0f} {row[8]:7.3f} | {row[9]:7.2f}x",
                    flush=True,
                )
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
