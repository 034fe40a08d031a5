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

Goals (speed-up): >= 3x at order 1 and >= 3.5x at order 2 on the 3D constant-speed race (issue
15), >= 1.8x and >= 1.5x on the other rows (issue 3). :func:`figures` (``run_all.py``) keeps the
best of 3 runs of the 3D constant-speed race and of 1 of the others.

The ``levelset`` columns time :func:`fm2plan.numerics.levelset.travel_time` on scikit-fmm's very
arguments (``phi`` = the exact distance, the same speed): the drop-in for a scikit-fmm user
(no start band, so its error is scikit-fmm's); ``|L-S|`` is the largest difference of the two
results. No goal (issue 26 reports it).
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


# Goals (ratio = scikit-fmm s / fm2plan s): issue 15 on the 3D constant-speed race, issue 3 elsewhere.
GOALS_3D_CONST = {1: 3.0, 2: 3.5}
GOALS = {1: 1.8, 2: 1.5}


def race(quick: bool = False, repeat: int = 1, goal_repeat: int | None = None) -> list[dict]:
    """Time both codes on every grid, speed and order; print a line per case and return them.

    ``goal_repeat`` (default ``repeat``) runs are made of the 3D constant-speed cases, whose
    ratios have the tightest goals; ``repeat`` of the others. Each case: ``grid``, ``speed``,
    ``order``, ``repeat``, fm2plan's and scikit-fmm's seconds, ns per cell and mean relative
    error (%, ``nan`` for a random speed), and ``speed_up``.
    """
    import skfmm

    from fm2plan.numerics import levelset
    from fm2plan.numerics.fmm import travel_time

    goal_repeat = repeat if goal_repeat is None else goal_repeat
    grids = [(200, 200, 20), (1000, 1000)] if quick else [(550, 550, 40), (4000, 4000)]
    # Compile (or load) every kernel signature used below before timing anything.
    for nd in (2, 3):
        for order in (1, 2):
            travel_time(np.ones((6,) * nd), np.array([(2,) * nd]), order=order)
            levelset.travel_time(np.arange(6.0**nd).reshape((6,) * nd) - 7.5, np.ones((6,) * nd), order=order)
            levelset.travel_time(
                np.arange(6.0**nd).reshape((6,) * nd) - 7.5,
                np.arange(6.0**nd).reshape((6,) * nd) + 1,
                order=order,
            )

    print(f"load average before: {os.getloadavg()[0]:.2f} ({os.cpu_count()} cores)")
    header = (
        f"{'grid':>14} {'speed':>6} {'ord':>3} | {'fm2plan s':>9} {'ns/cell':>7} {'err %':>7} | "
        f"{'skfmm s':>8} {'ns/cell':>7} {'err %':>7} | {'speed-up':>8} | {'levelset s':>10} "
        f"{'speed-up':>8} {'|L-S|':>8}"
    )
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
            n_rep = goal_repeat if (len(shape) == 3 and kind == "const") else repeat
            for order in (1, 2):
                t_ours, T = _best(lambda: travel_time(speed, np.array([centre]), order=order), n_rep)
                err_ours = _far_error(T, r) if kind == "const" else float("nan")
                del T
                t_sk, S = _best(lambda: skfmm.travel_time(r, speed, order=order), n_rep)
                err_sk = _far_error(S, r) if kind == "const" else float("nan")
                t_ls, L = _best(lambda: levelset.travel_time(r, speed, order=order), n_rep)
                ls_diff = float(np.max(np.abs(L - S)))
                del S, L
                n = speed.size
                name = "x".join(map(str, shape))
                row = dict(
                    grid=name,
                    speed=kind,
                    order=order,
                    repeat=n_rep,
                    fm2plan_s=t_ours,
                    fm2plan_ns=1e9 * t_ours / n,
                    fm2plan_err=100 * err_ours,
                    skfmm_s=t_sk,
                    skfmm_ns=1e9 * t_sk / n,
                    skfmm_err=100 * err_sk,
                    speed_up=t_sk / t_ours,
                    levelset_s=t_ls,
                    levelset_speed_up=t_sk / t_ls,
                    levelset_diff=ls_diff,
                )
                rows.append(row)
                print(
                    f"{name:>14} {kind:>6} {order:>3} | {t_ours:9.2f} {row['fm2plan_ns']:7.0f} "
                    f"{row['fm2plan_err']:7.3f} | {t_sk:8.2f} {row['skfmm_ns']:7.0f} "
                    f"{row['skfmm_err']:7.3f} | {row['speed_up']:7.2f}x | {t_ls:10.2f} "
                    f"{row['levelset_speed_up']:7.2f}x {ls_diff:8.1e}",
                    flush=True,
                )
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    return rows


def figures(quick: bool = False) -> list[dict]:
    """The race as rows of the common table: best of 3 on the 3D constant-speed race, of 1
    elsewhere (``quick``: small grids, 1 run each)."""
    from _figures import figure

    out = []
    for c in race(quick, repeat=1, goal_repeat=1 if quick else 3):
        three_d = c["grid"].count("x") == 2
        goal = (GOALS_3D_CONST if three_d and c["speed"] == "const" else GOALS)[c["order"]]
        note = f"{c['fm2plan_ns']:.0f} ns/cell (scikit-fmm {c['skfmm_ns']:.0f})"
        if c["speed"] == "const":
            note += f"; err {c['fm2plan_err']:.3f} % (scikit-fmm {c['skfmm_err']:.3f} %)"
        note += f"; best of {c['repeat']}"
        name = f"FMM {c['grid'].replace('x', '×')} {c['speed']} speed, order {c['order']}"
        out.append(
            figure(
                name,
                c["fm2plan_s"],
                "s",
                goal=(">=", goal),
                on="ratio",
                peer=c["skfmm_s"],
                peer_name="scikit-fmm",
                ratio=c["speed_up"],
                note=note,
            )
        )
        if three_d and c["speed"] == "const":
            out.append(
                figure(
                    name.replace("FMM", "FMM level set", 1),
                    c["levelset_s"],
                    "s",
                    peer=c["skfmm_s"],
                    peer_name="scikit-fmm",
                    ratio=c["levelset_speed_up"],
                    note=f"levelset.travel_time on scikit-fmm's arguments; largest "
                    f"difference {c['levelset_diff']:.1e} s; best of {c['repeat']}",
                )
            )
    return out


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller grids (seconds, not minutes)")
    parser.add_argument("--repeat", type=int, default=1, help="runs per case, best kept (default 1)")
    args = parser.parse_args(argv)
    race(args.quick, args.repeat)


if __name__ == "__main__":
    main()
