"""Run every benchmark and print one table: each figure, its goal, whether it is met, its peer.

``make bench`` runs this. Each ``bench_*.py`` below runs in a fresh process of its own (timings
not disturbed by an earlier script's memory, threads or Dask cluster; its own peak RSS), prints
its usual lines as it goes and hands back its figures (``figures(quick)``, rows made by
``_figures.figure``); at the end the rows are printed as one table (figure | measured | goal |
met | peer: ratio | notes) and written, with the date, the machine (CPU count, load average
before and after) and the versions (numba, scikit-fmm, numpy, ...), to ``benchmarks/results.json``
and ``benchmarks/results.md``.

Options: ``--quick`` (a smoke run: small grids, one repeat; written to ``results-quick.*``, never
to the README), ``--only NAME ...`` (some of the scripts; written to ``results-partial.*``),
``--readme`` (no run: rewrite the table between ``<!-- bench:start -->`` and
``<!-- bench:end -->`` in ``README.md`` from ``results.json``; ``make bench-readme``).
Exit status 1 if a script failed (a goal not met is reported, not an error).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from importlib import import_module, metadata
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
README = ROOT / "README.md"
START, END = "<!-- bench:start -->", "<!-- bench:end -->"
SCRIPTS = (
    "bench_fmm",
    "bench_smooth",
    "bench_formation",
    "bench_envelope",
    "bench_bigmap",
    "bench_pipeline",
    "bench_outputs",
    "bench_search",
    "bench_pattern",
    "bench_teams",
    "bench_fresh",
    "bench_heights",
    "bench_plantime",
    "bench_update",
)
PACKAGES = ("numba", "scikit-fmm", "numpy", "scikit-learn", "dask", "fm2plan")

sys.path.insert(0, str(HERE))
from _figures import figure, markdown_table, text_table  # noqa: E402


def _child(name: str, quick: bool, path: Path) -> None:
    """In the script's own process: its figures, as JSON in ``path``."""
    rows = import_module(name).figures(quick=quick)
    for r in rows:
        r["script"] = name
    path.write_text(json.dumps(rows, indent=1, ensure_ascii=False))


def _machine(load_before: tuple[float, ...], load_after: tuple[float, ...]) -> dict:
    model, mem = platform.processor(), None
    try:
        with open("/proc/cpuinfo") as f:
            model = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")), model)
        with open("/proc/meminfo") as f:
            kib = int(next(ln for ln in f if ln.startswith("MemTotal")).split()[1])
            mem = round(kib / 2**20, 1)
    except (OSError, StopIteration):
        pass
    return dict(
        cpu_count=os.cpu_count(),
        cpu=model,
        memory_gib=mem,
        system=platform.platform(),
        python=platform.python_version(),
        load_average_before=[round(x, 2) for x in load_before],
        load_average_after=[round(x, 2) for x in load_after],
    )


def _versions() -> dict:
    out = {}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = None
    try:
        out["commit"] = (
            subprocess.run(
                ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
            ).stdout.strip()
            or None
        )
    except OSError:
        out["commit"] = None
    return out


def run(names: list[str], quick: bool) -> dict:
    """Run the scripts ``names`` one after the other, each in a fresh process; every result."""
    load_before, t0 = os.getloadavg(), time.perf_counter()
    started = datetime.now(UTC)
    rows, scripts = [], []
    for name in names:
        print(
            f"\n===== {name}{' --quick' if quick else ''} (load average {os.getloadavg()[0]:.2f})", flush=True
        )
        load, t = os.getloadavg()[0], time.perf_counter()
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "figures.json"
            cmd = [sys.executable, str(Path(__file__).resolve()), "--child", name, "--json", str(out)] + (
                ["--quick"] if quick else []
            )
            rc = subprocess.call(cmd, cwd=ROOT)
            got = json.loads(out.read_text()) if rc == 0 and out.exists() else None
        seconds = time.perf_counter() - t
        if got is None:
            failed = figure(f"{name}: failed", None, note=f"exit status {rc}, see its output")
            got = [dict(failed, met=False, script=name)]
        rows += got
        scripts.append(
            dict(script=name, seconds=round(seconds, 1), load_average_before=round(load, 2), exit_status=rc)
        )
        print(f"===== {name}: {seconds:.0f} s", flush=True)
    return dict(
        date=started.strftime("%Y-%m-%d %H:%M UTC"),
        quick=quick,
        seconds=round(time.perf_counter() - t0, 1),
        machine=_machine(load_before, os.getloadavg()),
        versions=_versions(),
        scripts=scripts,
        figures=rows,
    )


def _duration(s: float) -> str:
    return f"{int(s // 60)} min {int(round(s % 60))} s" if s >= 60 else f"{s:.0f} s"


def _summary(res: dict) -> str:
    goals = [r for r in res["figures"] if r["goal"] or r["met"] is False]
    missed = [r["figure"] for r in goals if r["met"] is not True]
    if not goals:
        return "No goals among these figures."
    text = f"{len(goals) - len(missed)} of {len(goals)} goals met"
    return text + (f"; not met: {'; '.join(missed)}." if missed else ".")


def _heading(res: dict) -> str:
    m, v = res["machine"], res["versions"]
    how = "`benchmarks/run_all.py --quick`" if res["quick"] else "`make bench`"
    return (
        f"Measured {res['date']} by {how} ({_duration(res['seconds'])} in all) on "
        f"{m['cpu_count']} cores ({m['cpu']}), load "
        f"average {m['load_average_before'][0]:.2f} before and "
        f"{m['load_average_after'][0]:.2f} after; numba {v['numba']}, scikit-fmm "
        f"{v['scikit-fmm']}, numpy {v['numpy']}, commit {v['commit']}."
    )


def markdown(res: dict) -> str:
    """The results as Markdown: a line on how and where, the table, the goals' summary."""
    return "\n\n".join([_heading(res), markdown_table(res["figures"]), _summary(res)]) + "\n"


def write_readme(results: Path, readme: Path = README) -> None:
    """Replace the text between the markers in ``readme`` by the table of ``results``."""
    res = json.loads(results.read_text())
    if res["quick"]:
        raise SystemExit(f"{results} holds a --quick run: the README shows a full one")
    text = readme.read_text()
    if text.count(START) != 1 or text.count(END) != 1 or text.index(START) > text.index(END):
        raise SystemExit(f"{readme}: expected one {START} before one {END}")
    head, rest = text.split(START)
    _, tail = rest.split(END)
    note = (
        "<!-- generated by `make bench-readme` (benchmarks/run_all.py --readme) from "
        "benchmarks/results.json: rerun it, do not edit by hand -->"
    )
    readme.write_text(f"{head}{START}\n{note}\n\n{markdown(res)}\n{END}{tail}")
    print(f"{readme}: table rewritten from {results} ({res['date']})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: small cases, one repeat")
    ap.add_argument(
        "--only", nargs="+", choices=SCRIPTS, metavar="NAME", help=f"run only these of {', '.join(SCRIPTS)}"
    )
    ap.add_argument(
        "--readme", action="store_true", help="no run: rewrite README.md's table from benchmarks/results.json"
    )
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--json", type=Path, help="results file (default benchmarks/results*.json)")
    args = ap.parse_args(argv)
    if args.child:
        _child(args.child, args.quick, args.json)
        return 0
    if args.readme:
        write_readme(args.json or HERE / "results.json")
        return 0
    stem = "results-partial" if args.only else "results-quick" if args.quick else "results"
    path = args.json or HERE / f"{stem}.json"
    res = run(list(args.only or SCRIPTS), args.quick)
    path.write_text(json.dumps(res, indent=1, ensure_ascii=False) + "\n")
    path.with_suffix(".md").write_text(markdown(res))
    print(f"\n{_heading(res)}\n")
    print(text_table(res["figures"]))
    print(f"\n{_summary(res)}\nwritten: {path}, {path.with_suffix('.md')}")
    return 1 if any(s["exit_status"] for s in res["scripts"]) else 0


if __name__ == "__main__":
    sys.exit(main())
