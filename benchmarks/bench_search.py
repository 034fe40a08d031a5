"""What the plans find, against the best the same effort could find (issue 23's yardstick).

For the demo, the sorties demo and MH370: the plan is made in process, then its search is
evaluated as ``fm2plan run`` does (:func:`fm2plan.io.outputs.plan_search`: every pass of every
UAV over the whole probability input): POS over time beside the definite-range limit of the same
effort, the efficiency η = POS / limit at 25, 50 and 75 % of the plan's duration, the time to POS
0.5 of the plan and of the limit, and the expected time to detection. The evaluation's cost is
timed against the geometric POS curve it replaced (``report.pos_curve_summary``), in the same run.

Run: ``python benchmarks/bench_search.py`` (or through ``run_all.py``).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
CONFIGS = HERE.parent / "configs"
CASES = ("mount_washington", "mount_washington_sorties", "mh370")


def _hm(s):
    return "—" if s is None else f"{int(s // 3600)}:{int(s % 3600 // 60):02d}"


def bench(name: str) -> dict:
    from fm2plan.coverage.sensors import lane_spacing_of
    from fm2plan.io import report
    from fm2plan.io.outputs import plan_search
    from fm2plan.mission import load_mission
    from fm2plan.plan import team

    m = load_mission(CONFIGS / f"{name}.yaml")
    res = team.run(m)
    form = res.formation
    bounds = form.sortie_bounds
    plan_search(m, res, bounds)  # kernels loaded
    t0 = time.perf_counter()
    search = plan_search(m, res, bounds)
    t_new = time.perf_counter() - t0
    t0 = time.perf_counter()
    report.pos_curve_summary(res.zones, res.prob, lane_spacing_of(m), form, sortie_bounds=bounds)
    t_old = time.perf_counter() - t0
    o = search.outcome
    return dict(
        name=m.name,
        eta={s: o.eta(s) for s in (0.25, 0.5, 0.75)},
        t50=o.time_to(0.5),
        limit_t50=o.limit_time_to(0.5),
        final=o.final_pos,
        expected=o.expected_time_s,
        t_new=t_new,
        t_old=t_old,
        duration=float(o.t_s[-1] - o.t_s[0]),
    )


def figures(quick: bool = False) -> list[dict]:
    from _figures import figure

    out = []
    for name in CASES[:1] if quick else CASES:
        r = bench(name)
        print(
            f"{r['name']}: η 25/50/75 % = "
            + " / ".join(f"{v:.2f}" for v in r["eta"].values())
            + f"; t50 {_hm(r['t50'])} (limit {_hm(r['limit_t50'])}); final POS {r['final']:.3f}; "
            f"E[T] {_hm(r['expected'])} of {_hm(r['duration'])}; evaluation {r['t_new']:.2f} s "
            f"(geometric curve {r['t_old']:.2f} s)",
            flush=True,
        )
        for s, v in r["eta"].items():
            out.append(
                figure(
                    f"η({int(100 * s)} %) = POS / definite-range limit, {r['name']}",
                    v,
                    "",
                    digits=2,
                    note=f"t50 {_hm(r['t50'])}, limit's t50 {_hm(r['limit_t50'])}",
                )
            )
        out.append(
            figure(
                f"search evaluation, {r['name']}, warm: seconds more than the geometric curve",
                r["t_new"] - r["t_old"],
                "s",
                goal=("<=", 0.5),
                peer=r["t_old"],
                peer_name="geometric POS(t)",
                digits=2,
                note=f"{r['t_new']:.2f} s for every pass of every UAV on the whole input",
            )
        )
    return out


if __name__ == "__main__":
    figures()
