"""``fm2plan batch``: many missions (what-if studies) planned the way teams are.

The client reads every mission and its inputs; each mission is then one task (a process of a
local pool, or a Dask task with its inputs sent as data) that returns the plan, and the client
writes each mission's outputs. A mission that fails is reported in its row and does not stop the
others.
"""

from __future__ import annotations

import math
from pathlib import Path

from fm2plan.errors import Fm2planError


def _task(mission, inputs):
    """Plan one mission (several teams serially inside); the plan without its inputs."""
    from fm2plan.plan import team as pipeline
    from fm2plan.plan.teams import plan_teams

    try:
        if mission.teams:
            tr = plan_teams(mission, workers=1, inputs=inputs)
            tr.inputs = None
            for r in tr.results:
                r.inputs = None
            return tr
        r = pipeline.run(mission, inputs=inputs)
        r.inputs = None
        return r
    except Fm2planError as e:
        return e


def _task_args(args):
    return _task(*args)


def plan_batch(
    paths,
    *,
    out: Path | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    overwrite: bool = False,
) -> list[dict]:
    """Plan and write every mission; one summary row per mission (``mission``, ``teams``,
    ``duration_s``, ``pos``, ``min_separation_m``, ``status``)."""
    import os

    from fm2plan.io import team_outputs
    from fm2plan.io.staging import new_folders, remove_folders
    from fm2plan.mission import load_mission
    from fm2plan.plan import team as pipeline

    rows, jobs, made = [], [], {}
    for p in paths:
        row = {
            "mission": str(p),
            "teams": None,
            "duration_s": None,
            "pos": None,
            "min_separation_m": None,
            "status": "ok",
        }
        rows.append(row)
        try:
            m = load_mission(p)
            d = Path(out) / m.name if out is not None else m.output.dir
            made[str(p)] = team_outputs.folders_made(m, d) if m.teams else new_folders(d)
            _check(m, d, overwrite)
            jobs.append((row, m, d, pipeline.load_inputs(m)))
        except Fm2planError as e:
            row["status"] = f"error: {e}"
            remove_folders(made.get(str(p), ()))
    tasks = [(m, inputs) for _, m, _, inputs in jobs]
    if scheduler:
        from fm2plan.runtime.dask import connect

        client = connect(scheduler)
        try:
            futures = [client.submit(_task, m, client.scatter(i), pure=False) for m, i in tasks]
            results = client.gather(futures)
        finally:
            client.close()
    else:
        n = workers if workers is not None else (os.cpu_count() or 1)
        if n <= 1 or len(tasks) <= 1:
            results = [_task(*t) for t in tasks]
        else:
            from concurrent.futures import ProcessPoolExecutor

            with ProcessPoolExecutor(max_workers=min(n, len(tasks))) as pool:
                results = list(pool.map(_task_args, tasks))
    for (row, m, d, inputs), res in zip(jobs, results):
        if isinstance(res, Fm2planError):
            row["status"] = f"error: {res}"
            remove_folders(made.get(row["mission"], ()))  # a failed mission leaves no folder it made
            continue
        try:
            _write(m, res, inputs, d, overwrite, row)
        except Fm2planError as e:
            row["status"] = f"error: {e}"
            remove_folders(made.get(row["mission"], ()))
    return rows


def _check(m, d, overwrite):
    from fm2plan.io import outputs, team_outputs

    if m.teams:
        team_outputs.check(m, d, overwrite=overwrite)
    else:
        outputs.check_outputs(d, outputs.planned_files(m), overwrite=overwrite)


def _write(m, res, inputs, d, overwrite, row):
    from fm2plan.io import outputs, team_outputs

    if m.teams:
        res.inputs = inputs
        for r in res.results:
            r.inputs = inputs
        team_outputs.write(m, res, d, overwrite=overwrite)
        rep = team_outputs.report(m, res)
        row.update(
            teams=len(m.teams),
            duration_s=rep["makespan_s"],
            pos=rep["pos"],
            min_separation_m=min(
                rep["min_separation_within_m"] or math.inf, rep["min_separation_across_m"] or math.inf
            ),
        )
        return
    res.inputs = inputs
    outputs.write_outputs(m, res, d, overwrite=overwrite)
    import json

    rep = json.loads((Path(d) / "report.json").read_text())
    pc = rep.get("pos_curve") or {}
    row.update(
        teams=1,
        duration_s=float(res.formation.tracks[0].t[-1]),
        pos=pc.get("final_pos", rep.get("coverage", {}).get("pos")),
        min_separation_m=res.formation.min_separation_m,
    )


def summary_table(rows: list[dict]) -> str:
    """A plain-text table, one line per mission."""
    head = f"{'mission':<40} {'teams':>5} {'duration':>10} {'POS':>7} {'min sep':>8}  status"
    lines = [head, "-" * len(head)]
    for r in rows:
        dur = "-" if r["duration_s"] is None else f"{r['duration_s'] / 3600:.2f} h"
        pos = "-" if r["pos"] is None else f"{r['pos']:.3f}"
        sep = (
            "-"
            if r["min_separation_m"] is None or not math.isfinite(r["min_separation_m"])
            else f"{r['min_separation_m']:.1f} m"
        )
        teams = "-" if r["teams"] is None else str(r["teams"])
        lines.append(
            f"{Path(r['mission']).name[:40]:<40} {teams:>5} {dur:>10} {pos:>7} {sep:>8}  {r['status']}"
        )
    return "\n".join(lines)
