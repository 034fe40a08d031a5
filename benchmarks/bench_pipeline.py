"""End-to-end benchmark: the demo mission, warm (kernels compiled and cached), stage by stage.

Target (issue 6): the whole demo mission end to end in <= 10 s warm on the 2-core machine.
Run: ``.venv/bin/python benchmarks/bench_pipeline.py [MISSION ...]`` (default: the two demos).
"""

from __future__ import annotations

import resource
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def bench(path: Path, repeats: int = 2) -> None:
    from fm2plan import pipeline
    from fm2plan.mission import load_mission

    m = load_mission(path)
    pipeline.run(m)                       # warm-up: numba kernels load from the cache / compile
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
    print(f"\n{m.name}: grid {g.nx}x{g.ny} cells of {g.cell:g} m, nz={res.leader.nz}, "
          f"{len(res.formation.tracks)} UAVs, zigzag {len(res.zigzag.xy)} vertices")
    for stage, s in timings.items():
        print(f"  {stage:<10} {s:7.2f} s")
    print(f"  {'total':<10} {total:7.2f} s warm (best of {repeats}); peak RSS {peak:.0f} MiB; "
          f"target <= 10 s: {'met' if total <= 10 else 'NOT met'}")


def main(argv: list[str]) -> None:
    paths = [Path(a) for a in argv] or [ROOT / "configs" / "mount_washington.yaml",
                                        ROOT / "configs" / "mh370.yaml"]
    for p in paths:
        bench(p)


if __name__ == "__main__":
    main(sys.argv[1:])
