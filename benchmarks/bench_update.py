"""``fm2plan update``'s cost: the debrief of half a plan on the demo and on ``mh370_fine``.

For each mission the plan is made in process and its outputs written (``csv``, ``geojson`` and
``posterior``: what ``update`` reads) into a temporary folder; the flights are the first half of
each UAV's rows. The figure is the warm time of :func:`fm2plan.plan.update.update` (rebuilding the
grid, terrain and probability input, reading the logs and the run, the passes of the flown tracks,
the plan's POD read back from its posterior, zones, gaps) plus
:func:`~fm2plan.plan.update.write_update` (``posterior.tif``, ``pod.tif``, ``update.json``,
``mission.yaml``), best of 3 after one run that loads the kernels. Goal: 2 s each.

Run: ``python benchmarks/bench_update.py`` (or through ``run_all.py``; ``--quick``: ``mh370``
stands in for ``mh370_fine``).
"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
CONFIGS = HERE.parent / "configs"
CASES = ("mount_washington", "mh370_fine")


def _plan(name: str, folder: Path):
    from fm2plan.io import outputs
    from fm2plan.mission import load_mission
    from fm2plan.plan import team

    m = load_mission(CONFIGS / f"{name}.yaml")
    m = dataclasses.replace(
        m, output=dataclasses.replace(m.output, dir=folder, formats=("geojson", "csv", "posterior"))
    )
    res = team.run(m)
    (folder / "run").mkdir()
    outputs.write_outputs(m, res, folder / "run", overwrite=True)
    flown = []
    for t in res.formation.tracks:
        lines = (folder / "run" / f"{t.uav}.csv").read_text().splitlines()
        half = (len(lines) - 1) // 2
        p = folder / "flown" / f"{t.uav}.csv"
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text("\n".join(lines[: half + 1]) + "\n")
        flown.append(p)
    return m, flown, sum(len(t.t) // 2 for t in res.formation.tracks)


def bench(name: str) -> dict:
    from fm2plan.plan.update import update, write_update

    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        m, flown, rows = _plan(name, folder)
        run = folder / "run"
        upd = update(m, run, flown)  # kernels loaded, caches warm
        write_update(upd, folder / "u", overwrite=True)
        best, best_upd, best_write = float("inf"), 0.0, 0.0
        for _ in range(3):
            t0 = time.perf_counter()
            upd = update(m, run, flown)
            t1 = time.perf_counter()
            write_update(upd, folder / "u", overwrite=True)
            t2 = time.perf_counter()
            if t2 - t0 < best:
                best, best_upd, best_write = t2 - t0, t1 - t0, t2 - t1
        g = upd.terrain.grid
    return dict(
        name=m.name,
        seconds=best,
        update_s=best_upd,
        write_s=best_write,
        rows=rows,
        uavs=len(flown),
        cells=g.nx * g.ny,
        pos=upd.summary["pos"],
    )


def figures(quick: bool = False) -> list[dict]:
    from _figures import figure

    out = []
    for name in ("mount_washington", "mh370") if quick else CASES:
        r = bench(name)
        print(
            f"{r['name']}: update {r['seconds']:.2f} s warm (debrief {r['update_s']:.2f} s, files "
            f"{r['write_s']:.2f} s); {r['uavs']} logs, {r['rows']:,} rows, {r['cells']:,} cells; "
            f"POS of the half flown {r['pos']:.3f}",
            flush=True,
        )
        out.append(
            figure(
                f"update, {r['name']}, half the plan flown, warm",
                r["seconds"],
                "s",
                goal=None if quick else ("<=", 2.0),
                digits=2,
                note=f"debrief {r['update_s']:.2f} s + files {r['write_s']:.2f} s; {r['uavs']} logs, "
                f"{r['rows']:,} rows, {r['cells']:,} cells; best of 3",
            )
        )
    return out


if __name__ == "__main__":
    figures(quick="--quick" in sys.argv)
