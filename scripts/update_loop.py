"""The search loop on a mission: plan, fly, debrief, plan again, and the figures of it.

Run from the repository root::

    .venv/bin/python scripts/update_loop.py configs/mount_washington.yaml --out out/loop-mw \\
        --figure docs/update_loop.png
    .venv/bin/python scripts/update_loop.py configs/mount_washington_sorties.yaml --out out/loop-sorties

Steps (each with the installed CLI, ``fm2plan``):

1. ``fm2plan run MISSION --out DIR/first`` (kept when it is there already);
2. fly: the first half of each UAV's planned rows, as flown CSV logs in ``DIR/flown``;
3. ``fm2plan update MISSION DIR/first --flown DIR/flown/*.csv`` -> ``DIR/first/update``;
4. ``fm2plan run DIR/first/update/mission.yaml`` -> ``DIR/first/update/next`` (the next plan, on
   the posterior);
5. the check: one ``update`` of the prior with the flown half AND the whole second plan (its rows
   given as flown logs, ``--as`` each UAV) finds ``first + (1 - first) * second`` of the prior,
   where ``second`` is the second plan's own POS on the posterior (its ``report.json``): the
   second plan's POS(t) starts where the first left off;
6. how much of each plan's zones the flights had searched well (POD >= 0.9 at the cell).

Prints the figures as JSON and writes them to ``DIR/loop.json``; ``--figure`` draws the prior, the
flights' POD and the posterior side by side (with the flown tracks and both plans' zones).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

CLI = [sys.executable, "-m", "fm2plan"]


def sh(*args: str) -> float:
    t = time.perf_counter()
    r = subprocess.run([*CLI, *args], capture_output=True, text=True)
    if r.returncode != 0:
        sys.exit(f"fm2plan {' '.join(args)} failed: {r.stderr.strip()}")
    return time.perf_counter() - t


def half_rows(run: Path, dest: Path, uavs: list[str]) -> list[Path]:
    """The first half of each UAV's rows, as a flown CSV named after it."""
    dest.mkdir(parents=True, exist_ok=True)
    out = []
    for u in uavs:
        lines = (run / f"{u}.csv").read_text().splitlines()
        n = (len(lines) - 1) // 2
        (dest / f"{u}.csv").write_text("\n".join(lines[: n + 1]) + "\n")
        out.append(dest / f"{u}.csv")
    return out


def zone_share_searched(mission: Path, run: Path, pod: np.ndarray) -> float:
    from fm2plan.mission import load_mission
    from fm2plan.plan.team import load_inputs
    from fm2plan.plan.update import read_run_info, zone_labels

    grid = load_inputs(load_mission(mission)).terrain.grid
    lab = zone_labels(read_run_info(run).zones, grid)
    return float((pod[lab > 0] >= 0.9).mean())


def read_grid_tif(path: Path) -> np.ndarray:
    """A planning-grid GeoTIFF back as ``[ix, iy]``."""
    import rasterio

    with rasterio.open(path) as src:
        return src.read(1).astype(np.float64)[::-1].T


def figure(mission: Path, first: Path, upd: Path, nxt: Path, flown: list[Path], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fm2plan.mission import load_mission
    from fm2plan.plan.team import load_inputs
    from fm2plan.plan.update import input_probability, read_run_info

    m = load_mission(mission)
    inputs = load_inputs(m)
    g = inputs.terrain.grid
    prior, _ = input_probability(m, inputs)
    km2 = g.cell_area / 1e6
    pod = read_grid_tif(upd / "pod.tif")
    post = read_grid_tif(upd / "posterior.tif") * km2
    ext = [v / 1000.0 for v in (g.bounds[0], g.bounds[2], g.bounds[1], g.bounds[3])]
    fig, axes = plt.subplots(1, 3, figsize=(15, 5.2), constrained_layout=True)
    top = max(prior.max(), post.max()) / km2
    runs = [
        (read_run_info(first), "white", "first plan's zones"),
        (read_run_info(nxt), "cyan", "next plan's zones"),
    ]
    for ax, a, title, cmap, vmax in (
        (axes[0], prior / km2, "prior (probability / km²)", "magma", top),
        (axes[1], pod, "POD of the flights (first half of the plan)", "viridis", 1.0),
        (axes[2], post / km2, "posterior (probability / km²)", "magma", top),
    ):
        im = ax.imshow(a.T, origin="lower", extent=ext, cmap=cmap, vmin=0, vmax=vmax)
        fig.colorbar(im, ax=ax, shrink=0.8)
        ax.set_title(title)
        ax.set_xlabel("x (km)")
    for f in flown:
        rows = np.genfromtxt(f, delimiter=",", names=True, dtype=None, encoding="utf-8")
        axes[1].plot(rows["x_m"] / 1000.0, rows["y_m"] / 1000.0, lw=0.4, color="white", alpha=0.6)
    for ax, (run, colour, label) in zip((axes[0], axes[2]), runs):
        for z in run.zones:
            for ring in z["parts"]:
                ax.plot(ring[:, 0] / 1000.0, ring[:, 1] / 1000.0, color=colour, lw=0.8)
        ax.plot([], [], color=colour, label=label)
        ax.legend(loc="upper left", fontsize=8)
    axes[0].set_ylabel("y (km)")
    fig.suptitle(f"{m.name}: plan, fly half, debrief (fm2plan update), plan again")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mission", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--figure", type=Path)
    a = ap.parse_args()
    out = a.out
    first = out / "first"
    times = {}
    if not (first / "report.json").is_file():
        times["run_first_s"] = sh("run", str(a.mission), "--out", str(first), "-q", "--overwrite")
    rep = json.loads((first / "report.json").read_text())
    uavs = [u["uav"] for u in rep["uavs"]]
    flown = half_rows(first, out / "flown", uavs)
    upd = first / "update"
    times["update_s"] = sh(
        "update", str(a.mission), str(first), "--flown", *map(str, flown), "-q", "--overwrite"
    )
    nxt = upd / "next"
    times["run_next_s"] = sh("run", str(upd / "mission.yaml"), "--out", str(nxt), "-q", "--overwrite")
    both = out / "combined"
    plan2 = [str(nxt / f"{u}.csv") for u in uavs]
    names = [x for u in uavs * 2 for x in ("--as", u)]
    sh(
        "update",
        str(a.mission),
        str(first),
        "--out",
        str(both),
        "--flown",
        *map(str, flown),
        *plan2,
        *names,
        "-q",
        "--overwrite",
    )
    s1 = json.loads((upd / "update.json").read_text())
    f1 = s1["pos"]
    f2 = json.loads((nxt / "report.json").read_text())["pos_curve"]["final_pos"]
    combined = json.loads((both / "update.json").read_text())["pos"]
    pod = read_grid_tif(upd / "pod.tif")
    figures = {
        "mission": str(a.mission),
        "first_plan_pos": rep["pos_curve"]["final_pos"],
        "flown_half_pos": f1,
        "gaps": len(s1["gaps"]),
        "zones": s1["zones"],
        "second_plan_pos_on_posterior": f2,
        "expected_combined": f1 + (1.0 - f1) * f2,
        "combined_on_prior": combined,
        "first_zones_searched_share": zone_share_searched(a.mission, first, pod),
        "next_zones_searched_share": zone_share_searched(a.mission, nxt, pod),
        "seconds": times,
    }
    (out / "loop.json").write_text(json.dumps(figures, indent=2))
    print(json.dumps(figures, indent=2))
    if a.figure:
        figure(a.mission, first, upd, nxt, flown, a.figure)


if __name__ == "__main__":
    main()
