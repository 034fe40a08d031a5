"""End-to-end benchmark: the demo mission, warm (kernels compiled and cached), stage by stage.

Target (issue 6): the whole demo mission end to end in <= 10 s warm on the 2-core machine; the fit
<= 0.3 s warm on the demo (issue 15). Cost per 100 km per UAV (issue 15): the formation stage's
seconds over (leader path km / 100 × UAVs), and the smooth stage's over the leader's km / 100, on
the demo, MH370 and ``configs/mh370_fine.yaml``; it should be linear in the path length and the
number of UAVs, i.e. about the same figure for MH370 and its fine variant (same vehicle, cycle and
formation, three times the path): goal, the larger over the smaller <= 2. The demo (a multirotor
at 12 m/s, a 5 s cycle, over a massif) plans many more samples per km than MH370 (25 m/s, 60 s) and
is printed beside them, without a goal.
Run: ``.venv/bin/python benchmarks/bench_pipeline.py [MISSION ...]`` (default: the two demos).
"""

from __future__ import annotations

import resource
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"


def bench(path: Path, repeats: int = 2, warm_up: bool = True) -> dict:
    """Run the mission ``repeats`` times (after one warm-up run unless ``warm_up`` is false: the
    kernels are then loaded by an earlier mission); print the best run's stages, return them."""
    from fm2plan.core import geometry
    from fm2plan.mission import load_mission
    from fm2plan.plan import team as pipeline

    m = load_mission(path)
    if warm_up:
        pipeline.run(m)  # warm-up: numba kernels load from the cache / compile
    best = None
    for _ in range(repeats):
        t = time.perf_counter()
        res = pipeline.run(m)
        total = time.perf_counter() - t
        if best is None or total < best[0]:
            best = (total, dict(res.timings_s), res)
    total, timings, res = best
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    g = res.inputs.grid
    uavs = len(res.formation.tracks)
    km = geometry.path_length(res.formation.tracks[0].xyz) / 1000
    print(
        f"\n{m.name}: grid {g.nx}x{g.ny} cells of {g.cell:g} m, nz={res.leader.nz}, "
        f"{uavs} UAVs, zigzag {len(res.zigzag.xy)} vertices, leader {km:,.1f} km"
    )
    for stage, s in timings.items():
        print(f"  {stage:<10} {s:7.2f} s")
    print(
        f"  {'total':<10} {total:7.2f} s warm (best of {repeats}); peak RSS {peak:.0f} MiB; "
        f"target <= 10 s: {'met' if total <= 10 else 'NOT met'}"
    )
    print(
        f"  per 100 km: formation {100 * timings['formation'] / (km * uavs):.4f} s per UAV, "
        f"smooth {100 * timings['smooth'] / km:.4f} s",
        flush=True,
    )
    return dict(
        name=m.name,
        total_s=total,
        timings_s=timings,
        uavs=uavs,
        km=km,
        grid=f"{g.nx}×{g.ny}×{res.leader.nz}",
        repeats=repeats,
    )


def figures(quick: bool = False) -> list[dict]:
    """Warm totals, the demo's fit, and the costs per 100 km as rows of the common table
    (``quick``: one run each, no ``mh370_fine``)."""
    from _figures import figure

    repeats = 1 if quick else 2
    runs = [bench(CONFIGS / "mount_washington.yaml", repeats), bench(CONFIGS / "mh370.yaml", repeats)]
    if not quick:  # kernels loaded by the two runs above
        runs.append(bench(CONFIGS / "mh370_fine.yaml", 1, warm_up=False))
    out = []
    for r in runs[:2]:
        stages = ", ".join(f"{k} {v:.2f}" for k, v in r["timings_s"].items())
        out.append(
            figure(
                f"pipeline {r['name']} ({r['grid']}, {r['uavs']} UAVs), warm, in process",
                r["total_s"],
                "s",
                goal=("<=", 10.0),
                note=f"{stages} s; best of {r['repeats']}",
            )
        )
    demo = runs[0]
    out.append(
        figure(f"fit, {demo['name']}, warm", demo["timings_s"]["fit"], "s", goal=("<=", 0.3), digits=2)
    )
    cost = {}
    for r in runs:
        per = 100 * r["timings_s"]["formation"] / (r["km"] * r["uavs"])
        cost[r["name"]] = per
        out.append(
            figure(
                f"formation per 100 km per UAV, {r['name']}",
                per,
                "s",
                digits=4,
                note=f"{r['timings_s']['formation']:.2f} s / ({r['km']:,.1f} km / 100 × {r['uavs']} UAVs)",
            )
        )
    for r in runs:
        per = 100 * r["timings_s"]["smooth"] / r["km"]
        out.append(
            figure(
                f"smooth per 100 km, {r['name']}",
                per,
                "s",
                digits=4,
                note=f"{r['timings_s']['smooth']:.2f} s / ({r['km']:,.1f} km / 100)",
            )
        )
    if "mh370" in cost and "mh370-fine" in cost:
        a, b = cost["mh370"], cost["mh370-fine"]
        out.append(
            figure(
                "formation per 100 km per UAV, mh370-fine / mh370 (linearity)",
                max(a, b) / min(a, b),
                "×",
                goal=("<=", 2.0),
                note=f"larger over smaller; {b:.4f} vs {a:.4f} s",
            )
        )
    out.append(
        figure(
            "formation per 100 km per UAV, largest / smallest of the missions",
            max(cost.values()) / min(cost.values()),
            "×",
            note=", ".join(cost) + "; the demo plans more samples per km",
        )
    )
    return out


def main(argv: list[str]) -> None:
    paths = [Path(a) for a in argv] or [CONFIGS / "mount_washington.yaml", CONFIGS / "mh370.yaml"]
    for p in paths:
        bench(p)


if __name__ == "__main__":
    main(sys.argv[1:])
