"""``fm2plan run`` as a fresh process: wall time and peak memory, the way a user meets them.

Each run is ``fm2plan run MISSION --out TMP --overwrite`` in a new process (imports, numba's cache
loaded, every stage, every output file, the figures drawn in a forked process beside the others,
or for a big plan in the same process after them: ``fm2plan.io.figures.BESIDE_MAX_BYTES``).
Wall time is from the start of the process to its exit. Memory, while it runs, by polling
``/proc`` every 0.1 s: the parent's peak RSS (``VmHWM``, exact), the process tree's peak (the sum
of PSS over the parent and its descendants, shared pages counted once; sampled, so a shorter peak
can be missed) and the largest single process (``ru_maxrss`` from ``wait4``, exact).

Goals (issue 15): the demo (``configs/mount_washington.yaml``) <= 5 s, best of 3;
``configs/mh370_fine.yaml`` <= 30 s and <= 600 MB peak RSS (1 MB = 10^6 bytes), for the parent and
for the tree. Run: ``.venv/bin/python benchmarks/bench_fresh.py [MISSION ...] [--repeat N]``.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"
POLL_S = 0.1
MB = 1e6


def _command() -> list[str]:
    exe = Path(sys.executable).with_name("fm2plan")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "fm2plan"]


def _descendants(root: int) -> list[int]:
    """``root`` and every live descendant of it (parents read from ``/proc/*/stat``)."""
    children = defaultdict(list)
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                stat = f.read()
        except OSError:
            continue
        children[int(stat[stat.rindex(")") + 2 :].split()[1])].append(int(d))
    tree, todo = [], [root]
    while todo:
        pid = todo.pop()
        tree.append(pid)
        todo += children.get(pid, [])
    return tree


def _kib(path: str, key: str) -> int | None:
    """The ``key:`` line of a ``/proc`` file, in KiB (``None`` if gone or absent)."""
    try:
        with open(path) as f:
            for line in f:
                if line.startswith(key):
                    return int(line.split()[1])
    except OSError:
        pass
    return None


def run(mission: Path, out: Path, poll: bool = True) -> dict:
    """Run ``fm2plan run`` on ``mission`` once; its wall time (s) and memory (MB).

    Returns ``wall_s``, ``largest_mb`` (the largest single process), and with ``poll`` also
    ``parent_mb`` (the parent's peak RSS), ``tree_mb`` (the tree's peak PSS sum) and
    ``tree_rss_mb`` (the tree's peak RSS sum, shared pages counted in each process).
    """
    cmd = _command() + ["run", str(mission), "--out", str(out), "--overwrite"]
    with tempfile.TemporaryFile("w+") as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, cwd=ROOT)
        hwm, tree_pss, tree_rss = 0, 0, 0
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG if poll else 0)
            if pid:
                break
            hwm = max(hwm, _kib(f"/proc/{proc.pid}/status", "VmHWM:") or 0)
            pss = rss = 0
            for p in _descendants(proc.pid):
                pss += _kib(f"/proc/{p}/smaps_rollup", "Pss:") or 0
                rss += _kib(f"/proc/{p}/status", "VmRSS:") or 0
            tree_pss, tree_rss = max(tree_pss, pss), max(tree_rss, rss)
            time.sleep(POLL_S)
        wall = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            err.seek(0)
            tail = err.read().strip().splitlines()[-5:]
            raise RuntimeError(f"{' '.join(cmd)} exited {proc.returncode}: " + " / ".join(tail))
    out = dict(wall_s=wall, largest_mb=usage.ru_maxrss * 1024 / MB)
    if poll:
        out.update(parent_mb=hwm * 1024 / MB, tree_mb=tree_pss * 1024 / MB, tree_rss_mb=tree_rss * 1024 / MB)
    return out


def measure(mission: Path, repeat: int = 1, poll: bool = True) -> dict:
    """Best (least wall time) of ``repeat`` fresh runs of ``mission``; printed and returned, with
    every run's wall time as ``walls_s``."""
    tmp = Path(tempfile.mkdtemp(prefix="fm2plan-bench-"))
    try:
        runs = [run(mission, tmp / "out", poll) for _ in range(repeat)]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    best = dict(min(runs, key=lambda r: r["wall_s"]), walls_s=[r["wall_s"] for r in runs])
    line = (
        f"fresh {mission.name}: {best['wall_s']:.2f} s (runs: "
        f"{', '.join(f'{w:.2f}' for w in best['walls_s'])}); largest process "
        f"{best['largest_mb']:.0f} MB"
    )
    if poll:
        line += (
            f", parent peak {best['parent_mb']:.0f} MB, tree peak {best['tree_mb']:.0f} MB "
            f"PSS ({best['tree_rss_mb']:.0f} MB RSS)"
        )
    print(line, flush=True)
    return best


def figures(quick: bool = False) -> list[dict]:
    """The demo (best of 3) and ``mh370_fine`` as rows of the common table (``quick``: the demo
    once, and ``mh370`` standing in for ``mh370_fine``, without its goals)."""
    from _figures import figure

    demo = measure(CONFIGS / "mount_washington.yaml", 1 if quick else 3, poll=False)
    out = [
        figure(
            "fm2plan run mount_washington.yaml, fresh process",
            demo["wall_s"],
            "s",
            goal=("<=", 5.0),
            note=f"best of {len(demo['walls_s'])}: "
            f"{', '.join(f'{w:.2f}' for w in demo['walls_s'])} s; "
            f"largest process {demo['largest_mb']:.0f} MB",
        )
    ]
    name = "mh370.yaml" if quick else "mh370_fine.yaml"
    big = measure(CONFIGS / name)
    wall_goal, memory_goal = (None, None) if quick else (("<=", 30.0), ("<=", 600.0))
    out += [
        figure(f"fm2plan run {name}, fresh process", big["wall_s"], "s", goal=wall_goal, note="1 run"),
        figure(
            f"fm2plan run {name}: parent peak RSS",
            big["parent_mb"],
            "MB",
            goal=memory_goal,
            note=f"largest process {big['largest_mb']:.0f} MB",
        ),
        figure(
            f"fm2plan run {name}: process tree peak (PSS)",
            big["tree_mb"],
            "MB",
            goal=memory_goal,
            note=f"the parent and its processes (a big plan's figures drawn in the parent "
            f"after the other files, its warm figures process closed first), sampled "
            f"every {POLL_S:g} s; RSS sum {big['tree_rss_mb']:.0f} MB",
        ),
    ]
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "missions",
        nargs="*",
        type=Path,
        default=[CONFIGS / "mount_washington.yaml", CONFIGS / "mh370_fine.yaml"],
    )
    ap.add_argument("--repeat", type=int, default=1, help="runs per mission, best kept")
    args = ap.parse_args(argv)
    for m in args.missions:
        measure(m.resolve(), args.repeat)


if __name__ == "__main__":
    main()
