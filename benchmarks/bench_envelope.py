"""What the vehicle envelope costs: the timing pass, and what it does to the mission's duration.

For each mission (default: the demo and the maritime example), warm: the whole pipeline once, then
the time-optimal timing (:func:`fm2plan.numerics.timing.time_optimal`) alone on the formation's samples, its
share of the formation stage and of the whole run, and the flight figures the envelope produces
(duration, the leader's mean speed, the largest rates measured on the tracks against the limits).
Run: ``.venv/bin/python benchmarks/bench_envelope.py [MISSION ...]``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def bench(path: Path, repeats: int = 3) -> dict:
    """Measure one mission (warm); print its lines and return the figures."""
    from fm2plan.core import geometry, measures
    from fm2plan.core.clearance import Clearance
    from fm2plan.flight.formation.config import configure
    from fm2plan.flight.formation.leader import leader_cap
    from fm2plan.mission import load_mission
    from fm2plan.numerics.timing import time_optimal
    from fm2plan.plan import team as pipeline

    m = load_mission(path)
    pipeline.run(m)  # warm-up (numba cache)
    t0 = time.perf_counter()
    res = pipeline.run(m)
    total = time.perf_counter() - t0
    form = res.formation
    pos = np.stack([tr.xyz for tr in form.tracks])
    env = m.envelope
    cfg = configure(
        res.inputs.terrain,
        envelope=env,
        min_separation_m=m.formation.min_separation_m,
        height_agl_m=m.flight.height_agl_m,
        cycle_s=m.formation.cycle_s,
        window_m=m.formation.window_m,
        cell_z_m=m.terrain.cell_z_m,
        saturation_m=m.smoothing.saturation_m,
        clearance=Clearance.over(
            res.inputs.terrain, min_agl_m=m.flight.min_agl_m, ceiling_agl_m=m.airspace.ceiling_agl_m
        ),
        path_xy=pos[0, :, :2],
    )
    cap = leader_cap(pos[0], res.inputs.terrain, cfg)
    best = np.inf
    for _ in range(repeats):
        t = time.perf_counter()
        time_optimal(pos, env, leader_cap=cap)
        best = min(best, time.perf_counter() - t)
    fstage = res.timings_s["formation"]
    lead = form.tracks[0]
    worst = {
        k: max(measures.envelope_metrics(tr.t, tr.xyz)[k] for tr in form.tracks)
        for k in ("max_speed_mps", "max_climb_mps", "max_descent_mps", "accel_max_mps2")
    }
    print(
        f"\n{m.name}: {len(form.tracks)} UAVs x {pos.shape[1]} samples, "
        f"{geometry.path_length(lead.xyz) / 1000:.1f} km of leader path"
    )
    print(
        f"  timing pass      {best:7.3f} s  = {100 * best / fstage:5.1f} % of the formation "
        f"stage ({fstage:.2f} s), {100 * best / total:5.1f} % of the run ({total:.2f} s)"
    )
    print(
        f"  duration         {lead.t[-1]:9.0f} s  (leader mean speed "
        f"{geometry.path_length(lead.xyz) / lead.t[-1]:.2f} m/s, cruise {env.cruise_speed_mps:g})"
    )
    print(
        f"  worst measured   speed {worst['max_speed_mps']:.2f} / {env.max_speed_mps:g} m/s, "
        f"climb {worst['max_climb_mps']:.2f} / {env.max_climb_mps:g}, descent "
        f"{worst['max_descent_mps']:.2f} / {env.max_descent_mps:g}, accel "
        f"{worst['accel_max_mps2']:.2f} / {env.max_accel_mps2:g} m/s²",
        flush=True,
    )
    return dict(
        name=m.name,
        uavs=len(form.tracks),
        samples=pos.shape[1],
        timing_s=best,
        formation_s=fstage,
        total_s=total,
        duration_s=float(lead.t[-1]),
    )


def figures(quick: bool = False) -> list[dict]:
    """The timing pass on both demos as rows of the common table (``quick``: 1 run); no goal."""
    from _figures import figure

    out = []
    for p in (ROOT / "configs" / "mount_washington.yaml", ROOT / "configs" / "mh370.yaml"):
        r = bench(p, repeats=1 if quick else 3)
        out.append(
            figure(
                f"timing pass, {r['name']} ({r['uavs']} UAVs × {r['samples']:,} samples)",
                r["timing_s"],
                "s",
                digits=3,
                note=f"{100 * r['timing_s'] / r['formation_s']:.1f} % of the formation "
                f"stage, {100 * r['timing_s'] / r['total_s']:.2f} % of the run; "
                f"mission {r['duration_s']:,.0f} s of flight",
            )
        )
    return out


def main(argv: list[str]) -> None:
    paths = [Path(a) for a in argv] or [
        ROOT / "configs" / "mount_washington.yaml",
        ROOT / "configs" / "mh370.yaml",
    ]
    for p in paths:
        bench(p)


if __name__ == "__main__":
    main(sys.argv[1:])
