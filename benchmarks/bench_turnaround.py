"""Coverage kept at the turns (issue 11 §4): the smoothed leader's swath against the zigzag's.

For seeded random missions (``tests/test_turnaround.py::random_mission``: 1–4 elongated Gaussian
components chained into curved zones, flat or hilly terrain, 160×160 cells of 10–20 m, lane
spacings of 3–15 cells, tube radii of 20–90 m, one in four a fixed-wing) and for the shipped
configs, the zones, zigzag and smoothed leader are computed as the pipeline does, with the
turnaround at 0, at the default (:func:`fm2plan.coverage.patterns.zigzag.default_turnaround_m`: ``r + cell``,
for a fixed-wing at least its turn radius at cruise) and at ``2r + cell``. Printed per setting:
the leader's POC-weighted swath coverage (swath = lane spacing,
:func:`fm2plan.core.detection.swath_coverage`) as a fraction of the zigzag's, min / 10th percentile /
median over the missions, how many fall under 98 %, and the total length of the leaders.

Run: ``.venv/bin/python benchmarks/bench_turnaround.py [N]`` (N missions, default 250; about 80 s
on 2 cores).

Measured (250 missions; the shipped configs planned with and without the default turnaround):

| turnaround | min | p10 | median | < 98 % | leaders' length |
|---|--:|--:|--:|--:|--:|
| none | 0.9122 | 0.9774 | 0.9929 | 39 | 1.000 × |
| default | 0.9906 | 0.9988 | 0.9998 | 0 | 1.270 × |
| 2r + cell | 0.9906 | 0.9995 | 1.0000 | 0 | 1.370 × |

| config | turnaround m | zigzag coverage | leader / zigzag | zigzag km | leader km |
|---|--:|--:|--:|--:|--:|
| mount_washington.yaml | 0 | 0.9998 | 0.9968 | 78.5 | 77.7 |
| mount_washington.yaml | 60 | 1.0000 | 0.9996 | 86.4 | 86.0 |
| mh370.yaml | 0 | 0.9995 | 0.9988 | 2662.9 | 2492.7 |
| mh370.yaml | 4500 | 0.9993 | 1.0000 | 2995.9 | 2824.5 |

Before this change (the smooth stage moving its tube's turns out by ``r`` itself, no turnaround,
one tube radius for the whole path) the same 250 missions gave min 0.175, p10 0.502, median
0.975 and 131 under 98 % (short-cuts between parts of the path that touch, and sideways drift),
the demo 0.9895.
"""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fm2plan.core import geometry
from fm2plan.coverage import detection
from fm2plan.coverage.fit import mixture_grid  # noqa: E402
from fm2plan.coverage.patterns.zigzag import default_turnaround_m  # noqa: E402
from fm2plan.coverage.sensors import lane_spacing_of
from fm2plan.flight.smooth.lift import tube_radius  # noqa: E402
from tests.test_turnaround import plan, random_mission  # noqa: E402

SETTINGS = {
    "none": lambda r, cell, default: 0.0,
    "default": lambda r, cell, default: default,
    "2r + cell": lambda r, cell, default: max(default, 2.0 * r + cell),
}


def random_missions(n: int) -> None:
    ratios = {k: [] for k in SETTINGS}
    length = {k: 0.0 for k in SETTINGS}
    t0 = time.perf_counter()
    for seed in range(n):
        ms = random_mission(seed)
        cell = ms.grid.cell
        r = tube_radius(ms.tube_radius_m, ms.lane_spacing_m, cell)
        default = default_turnaround_m(
            tube_radius_m=ms.tube_radius_m,
            lane_spacing_m=ms.lane_spacing_m,
            cell_m=cell,
            envelope=ms.envelope,
        )
        prob = mixture_grid(ms.mixture, ms.grid)
        for name, ta in SETTINGS.items():
            zs, path, leader, _ = plan(ms, turnaround_m=ta(r, cell, default))
            zz = detection.swath_coverage(path.xy, ms.lane_spacing_m, ms.grid, prob, zs.labels)["pod"]
            lead = detection.swath_coverage(leader.xyz[:, :2], ms.lane_spacing_m, ms.grid, prob, zs.labels)[
                "pod"
            ]
            ratios[name].append(lead / zz)
            length[name] += geometry.path_length(leader.xyz)
    print(f"{n} random missions, {time.perf_counter() - t0:.0f} s")
    print("| turnaround | min | p10 | median | < 98 % | leaders' length |")
    print("|---|--:|--:|--:|--:|--:|")
    for name in SETTINGS:
        a = np.array(ratios[name])
        print(
            f"| {name} | {a.min():.4f} | {np.percentile(a, 10):.4f} | {np.median(a):.4f} | "
            f"{int((a < 0.98).sum())} | {length[name] / length['none']:.3f} × |"
        )


def configs() -> None:
    from fm2plan.core.clearance import Clearance
    from fm2plan.coverage.patterns.zigzag import zigzag
    from fm2plan.flight.smooth import smooth
    from fm2plan.mission import load_mission
    from fm2plan.plan import team as pipeline

    print("| config | turnaround m | zigzag coverage | leader / zigzag | zigzag km | leader km |")
    print("|---|--:|--:|--:|--:|--:|")
    for cfg in ("mount_washington.yaml", "mh370.yaml"):
        m = load_mission(ROOT / "configs" / cfg)
        inputs = pipeline.load_inputs(m)
        mixture = pipeline.fit_stage(m, inputs)
        zs = pipeline.skeleton_stage(m, inputs, mixture)
        prob = inputs.prob if inputs.prob is not None else mixture_grid(mixture, inputs.grid)
        start = None
        if m.coverage.start is not None:
            x, y = inputs.terrain.from_lonlat(*m.coverage.start)
            start = (float(x[0]), float(y[0]))
        default = (
            m.coverage.turnaround_m
            if m.coverage.turnaround_m is not None
            else default_turnaround_m(
                tube_radius_m=m.smoothing.tube_radius_m,
                lane_spacing_m=lane_spacing_of(m),
                cell_m=inputs.grid.cell,
                envelope=m.envelope,
            )
        )
        for ta in (0.0, default):
            path = zigzag(zs, lane_spacing_m=lane_spacing_of(m), start_xy=start, turnaround_m=ta)
            f, s = m.flight, m.smoothing
            leader = smooth(
                path,
                inputs.terrain,
                height_agl_m=f.height_agl_m,
                cell_z_m=m.terrain.cell_z_m,
                tube_radius_m=s.tube_radius_m,
                saturation_m=s.saturation_m,
                clearance=Clearance.over(inputs.terrain, min_agl_m=f.min_agl_m),
            )
            zz = detection.swath_coverage(path.xy, lane_spacing_of(m), zs.grid, prob, zs.labels)["pod"]
            lead = detection.swath_coverage(leader.xyz[:, :2], lane_spacing_of(m), zs.grid, prob, zs.labels)[
                "pod"
            ]
            print(
                f"| {cfg} | {ta:.0f} | {zz:.4f} | {lead / zz:.4f} | "
                f"{geometry.path_length(path.xy) / 1000:.1f} | "
                f"{geometry.path_length(leader.xyz) / 1000:.1f} |"
            )


if __name__ == "__main__":
    logging.disable(logging.WARNING)
    random_missions(int(sys.argv[1]) if len(sys.argv) > 1 else 250)
    configs()
