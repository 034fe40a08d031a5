"""Issue 24 figures: the planning time of ``coverage.pattern: pos`` against the planner before it.

The demo (``configs/mount_washington.yaml``) and ``configs/mh370_fine.yaml`` are planned with
``fm2plan run`` in a fresh process under ``pos`` by this checkout, and as they were planned before
issue 24 (``BASELINE``, checked out with ``git worktree`` into a temporary folder and put first on
``PYTHONPATH``; the same interpreter and libraries; the missions as that checkout has them, its
keys as it named them, its one pattern the paper's), best of ``--repeat`` wall times.
The goal: at most 1.5 × the peer's; mh370_fine at most 30 s and its largest process at most
600 MB (issue 24's "Planning time" line). The largest process is the fresh process's peak RSS
(``ru_maxrss`` of the children).

Run: ``.venv/bin/python benchmarks/bench_plantime.py [--quick] [--repeat N]``.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"
BASELINE = "88dbccf"  # main before issue 24's coverage seams (the paper's zigzag the one pattern)
GOAL = 1.5


def _peak_rss_mb(mission: Path, out: Path) -> float | None:
    """The largest process's peak RSS of one ``fm2plan run`` (MB): run from a fresh interpreter
    whose only child it is (``ru_maxrss`` of its children: the largest of them and theirs)."""
    code = (
        "import resource, subprocess, sys\n"
        "r = subprocess.run([sys.executable, '-m', 'fm2plan', 'run', sys.argv[1], '--out', sys.argv[2],"
        " '--overwrite', '-q'], capture_output=True)\n"
        "print(r.returncode, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code, str(mission), str(out)], capture_output=True, text=True, cwd=ROOT
    )
    try:
        rc, kb = r.stdout.split()
    except ValueError:
        return None
    return float(kb) / 1024.0 if rc == "0" else None


def figures(quick: bool = False, repeat: int = 2) -> list[dict]:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from _figures import figure
    from bench_heights import _drop, _peer, _run, _with_pattern

    rows = []
    tmp = Path(tempfile.mkdtemp(prefix="fm2plan-plantime-"))
    peer = _peer(tmp, BASELINE)
    try:
        cases = [("demo", CONFIGS / "mount_washington.yaml"), ("mh370_fine", CONFIGS / "mh370_fine.yaml")]
        for name, mission in cases[:1] if quick else cases:
            n = 1 if quick else repeat
            pos = _with_pattern(mission, tmp / f"{name}_pos.yaml", "pos")
            # the peer's own copy of the mission (its keys as that code named them)
            alone = None if peer is None else peer / "configs" / mission.name
            r = _run(pos, tmp / f"t_{name}", None, n)
            rp = (
                _run(alone, tmp / f"t_{name}_peer", peer, n) if alone is not None and alone.exists() else None
            )
            ok = rp is not None and rp["ok"] and r["ok"]
            rows.append(
                figure(
                    f"planning time under pos (fm2plan run, fresh process), {name}",
                    r["wall_s"] if r["ok"] else None,
                    "s",
                    goal=("<=", GOAL) if ok else None,
                    on="ratio",
                    peer=rp["wall_s"] if rp is not None and rp["ok"] else None,
                    peer_name="before issue 24 (paper)",
                    ratio=(r["wall_s"] / rp["wall_s"]) if ok else None,
                    note=f"best of {n}" + ("" if r["ok"] else f"; refused: {r['error'][:80]}"),
                )
            )
            if name == "mh370_fine":
                rows.append(
                    figure(
                        "planning time under pos, mh370_fine: at most 30 s",
                        r["wall_s"] if r["ok"] else None,
                        "s",
                        goal=("<=", 30.0),
                    )
                )
                rows.append(
                    figure(
                        "largest process under pos, mh370_fine",
                        _peak_rss_mb(pos, tmp / "t_rss"),
                        "MB",
                        goal=("<=", 600.0),
                        note="peak RSS of the fresh process's largest process",
                    )
                )
    finally:
        _drop(peer, tmp)
    return rows


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_heights import main

    main(figures, __doc__)
