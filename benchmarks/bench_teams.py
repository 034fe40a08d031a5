"""Several teams (issue 13): K = 4 teams on the MH370 example, serial vs 2 local worker
processes vs a Dask LocalCluster of 2 workers, and the balance of the sectors.

Goals: speed-up >= 1.7x on 2 cores (the team planning, which is what runs in parallel, best of
``REPEATS`` runs each way, the ways taken in turn; medians and the whole run are printed too),
balance (longest / shortest team) <= 1.15, beside a plain equal-area split. The three ways must
give the same plans (checked: the tracks' bytes).

Run: ``.venv/bin/python benchmarks/bench_teams.py [MISSION] [K] [LANE_M]`` (``make bench`` runs
the example, then the same with 10 km lanes: twice the work per team).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

from fm2plan.runtime.threads import one_blas_thread  # noqa: E402

one_blas_thread()  # as the CLI does, before NumPy loads (fm2plan.runtime.threads.one_blas_thread)

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
DASK_YAML = ROOT / "configs" / "dask" / "planning.yaml"  # a planning cluster's settings


def _flat(tree: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in tree.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def dask_settings() -> dict:
    """``configs/dask/planning.yaml`` as dotted keys for ``dask.config.set`` (the profiler off, no
    ``MALLOC_TRIM_THRESHOLD_``, slower monitor clocks, results fetched from the workers)."""
    import yaml

    return _flat(yaml.safe_load(DASK_YAML.read_text()))


REPEATS = 5  # each way's best (least disturbed) run, as timeit does


def _fingerprint(tr) -> bytes:
    return b"".join(t.xyz.tobytes() + t.t.tobytes() for r in tr.results for t in r.formation.tracks)


def measure(path: Path, k: int = 4, lane_spacing_m: float | None = None, repeats: int = REPEATS) -> dict:
    """Plan ``k`` teams every way (best of ``repeats``); print the lines and return the figures."""
    import dask
    from dask.distributed import Client, LocalCluster
    from equal_area import equal_area_balance

    from fm2plan.mission import TeamConfig, load_mission
    from fm2plan.plan import team as pipeline
    from fm2plan.plan.teams import plan_teams

    m = load_mission(path)
    m = dataclasses.replace(m, teams=tuple(TeamConfig(name=f"team-{i + 1}") for i in range(k)))
    if lane_spacing_m is not None:  # a heavier variant: narrower lanes (more work per team)
        m = dataclasses.replace(
            m, coverage=dataclasses.replace(m.coverage, lane_spacing_m=float(lane_spacing_m))
        )
    inputs = pipeline.load_inputs(m)
    plan_teams(m, workers=1, inputs=inputs)  # warm-up: kernels compiled and cached
    runs: dict = {}

    def once(label, **kw):
        t = time.perf_counter()
        tr = plan_teams(m, inputs=inputs, **kw)
        runs.setdefault(label, []).append((time.perf_counter() - t, tr))

    # the ways taken in turn, so that each meets the same spells of a shared host's noise; the
    # local ways before the cluster starts (its idle processes would take a share of the cores)
    for _ in range(repeats):
        once("serial", workers=1)
        once("2 processes", workers=2)
    with (
        dask.config.set(dask_settings()),
        LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):  # a planning service's client, connected once
        plan_teams(m, inputs=inputs, scheduler=client)  # workers warm
        for _ in range(repeats):
            once("Dask, a connect each", scheduler=cluster.scheduler_address)
            once("Dask LocalCluster(2)", scheduler=client)
    rows = {label: min(v, key=lambda r: r[1].timings_s["teams"]) for label, v in runs.items()}
    medians = {label: float(np.median([r[1].timings_s["teams"] for r in v])) for label, v in runs.items()}
    base_total, base = rows["serial"]
    same = all(_fingerprint(v[1]) == _fingerprint(base) for v in rows.values())
    est = np.array([s.estimated_s for s in base.sectors])
    equal_area = equal_area_balance(m, inputs, base.zones, base.results[0].prob, base.missions)
    planned = np.array([float(r.formation.tracks[0].t[-1]) for r in base.results])
    print(
        f"\nteams: {m.name}, K = {k}, {sum(len(r.formation.tracks) for r in base.results)} "
        f"UAVs; the same plans every way: {same}"
    )
    print(f"  {'way':<22} {'whole run':>10} {'teams':>8} {'speed-up':>9}  goal >= 1.7x")
    for label, (total, tr) in rows.items():
        teams = tr.timings_s["teams"]
        up = base.timings_s["teams"] / teams
        print(
            f"  {label:<22} {total:9.2f}s {teams:7.2f}s {up:8.2f}x"
            f"  {'met' if up >= 1.7 or label == 'serial' else 'NOT met'}"
            f"  (medians: {medians[label]:.2f} s, {medians['serial'] / medians[label]:.2f}x)"
        )
    print(
        f"  balance (longest / shortest): estimated {est.max() / est.min():.3f}, planned "
        f"{planned.max() / planned.min():.3f} (goal <= 1.15: "
        f"{'met' if planned.max() / planned.min() <= 1.15 else 'NOT met'}); equal-area split "
        f"(estimated) {equal_area:.3f}"
    )
    print(
        f"  team durations planned: {', '.join(f'{v / 3600:.2f} h' for v in planned)}; "
        f"estimated: {', '.join(f'{v / 3600:.2f} h' for v in est)}",
        flush=True,
    )
    return dict(
        name=m.name,
        k=k,
        lane_spacing_m=m.coverage.lane_spacing_m,
        repeats=repeats,
        same=same,
        teams_s={label: tr.timings_s["teams"] for label, (_, tr) in rows.items()},
        median_s=medians,
        balance_planned=planned.max() / planned.min(),
        balance_estimated=est.max() / est.min(),
        balance_equal_area=equal_area,
    )


def figures(quick: bool = False) -> list[dict]:
    """K = 4 on MH370 (and with 10 km lanes) as rows of the common table: speed-ups >= 1.7x,
    planned balance <= 1.15, the equal-area split's beside it (``quick``: 1 run each way, no
    10 km variant)."""
    from _figures import figure

    out = []
    for lane in (None,) if quick else (None, 10000.0):
        r = measure(ROOT / "configs" / "mh370.yaml", 4, lane, 1 if quick else REPEATS)
        case = f"teams {r['name']} K = {r['k']}"
        if lane is not None:
            case += f", {lane / 1000:g} km lanes"
        serial = r["teams_s"]["serial"]
        same = "same plans every way" if r["same"] else "PLANS DIFFER between the ways"
        for way in ("2 processes", "Dask LocalCluster(2)", "Dask, a connect each"):
            t = r["teams_s"][way]
            goal = (">=", 1.7) if way != "Dask, a connect each" else None
            med = r["median_s"]["serial"] / r["median_s"][way]
            note = f"team planning, best of {r['repeats']} (the ways in turn; median {med:.2f}x); {same}"
            if way == "Dask LocalCluster(2)":
                note += "; one Client for the runs (as a planning service)"
            elif goal is None:
                note += "; a Client connected and closed in each run (as fm2plan run)"
            out.append(
                figure(
                    f"{case}: {way}",
                    t,
                    "s",
                    goal=goal,
                    on="ratio",
                    peer=serial,
                    peer_name="serial",
                    ratio=serial / t,
                    note=note,
                )
            )
        out.append(
            figure(
                f"{case}: balance planned (longest / shortest)",
                r["balance_planned"],
                "",
                goal=("<=", 1.15),
                digits=3,
                note=f"estimated {r['balance_estimated']:.3f}",
            )
        )
        out.append(
            figure(
                f"{case}: balance of an equal-area split (estimated)", r["balance_equal_area"], "", digits=3
            )
        )
    return out


def main(argv: list[str]) -> None:
    path = Path(argv[0]) if argv else ROOT / "configs" / "mh370.yaml"
    k = int(argv[1]) if len(argv) > 1 else 4
    measure(path, k, float(argv[2]) if len(argv) > 2 else None)


if __name__ == "__main__":
    main(sys.argv[1:])
