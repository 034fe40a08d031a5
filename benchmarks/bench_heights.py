"""Issue 22 figures: the height flown, the transits, the duration and the planning time.

Every mission is planned with ``fm2plan run`` in a fresh process, by this checkout and by the
peer: the code as it was before issue 22 (``BASELINE``, checked out with ``git worktree`` into a
temporary folder and put first on ``PYTHONPATH``; same interpreter and libraries), best of
``--repeat`` wall times each. The figures:

- each UAV's median height over the ground below it, from the CSV rows and the DEM file itself
  (rasterio + ``scipy.ndimage.map_coordinates``, not the planner's surface), on rugged
  3-arc-second missions (``tests/mountains.py``): within ±10 % of ``flight.height_agl_m`` for a
  multirotor, 0–25 % above it for a fixed-wing;
- with a launch site, each sortie's transit and return time against 1.5 × ground length / max
  speed + 120 s, and the share of the sortie's airborne time they take, on the sorties demo and
  on a mountain mission whose zones lie 6 km from the site under a 30-minute battery, and there
  each UAV's median height over all its airborne rows, the transits included (the shared
  checker's rule; on the far site's legs they are most of the rows);
- the mission's duration (the longest UAV's) on the demo and on the sorties demo, with the peer's;
- the planning time (the fresh process's wall time), at most 1.2 × the peer's.

Run: ``.venv/bin/python benchmarks/bench_heights.py [--quick] [--repeat N]``.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"
BASELINE = "4ea7dd3"  # main before issue 22 (the last commit of the restructuring round)

# (kind, vehicle, shape, request, seed, launch_km, endurance_s)
RUGGED = [
    ("mountain", "multirotor", "triangle", "120", 1, None, None),
    ("mountain", "multirotor", "triangle", "150", 2, None, None),
    ("mountain", "multirotor", "triangle", "none", 3, None, None),
    ("canyon", "multirotor", "triangle", "120", 4, None, None),
    ("mountain", "fixed-wing", "line", "none", 1, None, None),
    ("mountain", "fixed-wing", "line", "150", 2, None, None),
    ("canyon", "fixed-wing", "line", "150", 7, None, None),
    # a zone across a canyon the fixed-wing cannot dive into: its lanes along the contours
    ("canyon", "fixed-wing", "line", "none", 2, None, None),
]
FAR = ("mountain", "multirotor", "triangle", "none", 5, 6.0, 1800.0)


def _run(mission: Path, out: Path, code: Path | None, repeat: int = 1) -> dict:
    """``fm2plan run`` in fresh processes (``code``: a checkout put first on PYTHONPATH)."""
    env = dict(os.environ, MPLBACKEND="Agg")
    if code is not None:
        env["PYTHONPATH"] = str(code)
    walls, err = [], ""
    for _ in range(repeat):
        t = time.perf_counter()
        r = subprocess.run(
            [sys.executable, "-m", "fm2plan", "run", str(mission), "--out", str(out), "--overwrite", "-q"],
            env=env,
            capture_output=True,
            text=True,
            cwd=str(code or ROOT),
        )
        walls.append(time.perf_counter() - t)
        if r.returncode:
            err = (r.stderr.strip().splitlines() or ["?"])[-1]
            break
    return {"ok": not err, "error": err, "wall_s": min(walls), "out": out}


def _csv(path: Path) -> dict[str, np.ndarray]:
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    cols = {k: np.array([float(r[k]) for r in rows]) for k in ("t_s", "lon", "lat", "alt_m", "x_m", "y_m")}
    cols["phase"] = np.array([r.get("phase") or "survey" for r in rows])
    cols["sortie"] = np.array([r.get("sortie") or "1" for r in rows])
    return cols


def _ground(dem: Path, lon, lat) -> np.ndarray:
    """The DEM's own bilinear surface (pixel centres at half-integer indices) at lon/lat."""
    import rasterio
    from rasterio.warp import transform
    from scipy.ndimage import map_coordinates

    with rasterio.open(dem) as src:
        z = src.read(1).astype(float)
        xs, ys = transform("EPSG:4326", src.crs, list(lon), list(lat))
        col, row = ~src.transform * (np.asarray(xs), np.asarray(ys))
    return map_coordinates(z, [np.asarray(row) - 0.5, np.asarray(col) - 0.5], order=1, mode="nearest")


def _uav_files(out: Path) -> list[Path]:
    return sorted(p for p in out.glob("*.csv") if p.stem == "leader" or p.stem.startswith("follower"))


def median_agl(mission: Path, out: Path) -> dict[str, float]:
    """Each UAV's median height over the DEM below it, airborne survey and transit rows."""
    import yaml

    m = yaml.safe_load(mission.read_text())
    dem = (mission.parent / m["terrain"]["dem"]).resolve()
    meds = {}
    for f in _uav_files(out):
        c = _csv(f)
        air = ~np.isin(c["phase"], ["takeoff", "landing", "ground"])
        agl = c["alt_m"][air] - _ground(dem, c["lon"][air], c["lat"][air])
        meds[f.stem] = float(np.median(agl))
    return meds


def transits(out: Path, vmax: float) -> list[dict]:
    """Per sortie of the leader: transit + return time, its budget and its share of the sortie."""
    c = _csv(out / "leader.csv")
    res = []
    for s in sorted(set(c["sortie"]), key=int):
        k = c["sortie"] == s
        t, x, y, ph = c["t_s"][k], c["x_m"][k], c["y_m"][k], c["phase"][k]
        leg = np.isin(ph, ["transit", "return"])
        both = leg[1:] & leg[:-1]
        dt = np.diff(t)[both].sum()
        length = np.hypot(np.diff(x), np.diff(y))[both].sum()
        air = ~np.isin(ph, ["ground"])
        span = t[air].max() - t[air].min() if air.any() else 0.0
        res.append(
            {
                "sortie": int(s),
                "transit_s": float(dt),
                "budget_s": float(1.5 * length / vmax + 120.0),
                "share": float(dt / span) if span > 0 else 0.0,
            }
        )
    return res


def duration(out: Path) -> float:
    rep = json.loads((out / "report.json").read_text())
    u = rep["uavs"]
    vals = u.values() if isinstance(u, dict) else u
    return max(float(v["duration_s"]) for v in vals)


def _peer(tmp: Path, commit: str = BASELINE) -> Path | None:
    """A checkout of ``commit`` in ``tmp`` (None without git or the commit)."""
    dest = tmp / "baseline"
    r = subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(dest), commit], capture_output=True
    )
    return dest if r.returncode == 0 else None


def _drop(peer: Path | None, tmp: Path) -> None:
    """Remove the checkout :func:`_peer` made and the temporary folder."""
    if peer is not None:
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(peer)], capture_output=True
        )
    shutil.rmtree(tmp, ignore_errors=True)


def _pattern(mission: Path) -> str:
    m = yaml.safe_load(mission.read_text())
    return str((m.get("coverage") or {}).get("pattern", "pos"))


def _with_pattern(mission: Path, dest: Path, pattern: str | None) -> Path:
    """``mission`` written to ``dest`` with ``coverage.pattern`` set (None: the key removed),
    its relative file names made absolute (they are read from the mission's folder)."""
    base = mission.parent.resolve()

    def absolute(v):
        if isinstance(v, dict):
            return {k: absolute(x) for k, x in v.items()}
        if isinstance(v, list):
            return [absolute(x) for x in v]
        if isinstance(v, str) and not Path(v).is_absolute() and (base / v).exists():
            return str((base / v).resolve())
        return v

    m = absolute(yaml.safe_load(mission.read_text()))
    cov = m.setdefault("coverage", {})
    cov.pop("pattern", None)
    if pattern is not None:
        cov["pattern"] = pattern
    m.setdefault("output", {})["dir"] = str(dest.with_suffix(""))
    dest.write_text(yaml.safe_dump(m, sort_keys=False))
    return dest


def figures(quick: bool = False, repeat: int = 3) -> list[dict]:
    """Heights, transits, durations and planning times as rows of the common table."""
    sys.path.insert(0, str(ROOT))
    from _figures import figure

    from tests.mountains import make_mountain

    rows: list[dict] = []
    tmp = Path(tempfile.mkdtemp(prefix="fm2plan-bench-heights-"))
    peer = _peer(tmp)
    try:
        # 1. the height each UAV flies on rugged terrain
        cases = RUGGED[:3] + RUGGED[4:5] if quick else RUGGED
        worst = {"multirotor": [], "fixed-wing": []}
        notes = {"multirotor": [], "fixed-wing": []}
        for kind, vehicle, shape, req, seed, _km, _end in cases:
            folder = tmp / f"{kind}-{vehicle}-{req}-{seed}"
            mission = make_mountain(folder, seed, kind=kind, vehicle=vehicle, shape=shape, request=req)
            r = _run(mission, folder / "out", None)
            asked = 60.0 if req in ("120", "none") else 80.0
            tag = f"{kind} {req}"
            if not r["ok"]:
                worst[vehicle].append(np.inf)
                notes[vehicle].append(f"{tag}: refused")
                continue
            meds = median_agl(mission, r["out"])
            ratios = [v / asked for v in meds.values()]
            worst[vehicle] += ratios
            p = ""
            if peer is not None:
                rp = _run(mission, folder / "peer", peer)
                p = (
                    " (before " + "/".join(f"{v:.0f}" for v in median_agl(mission, rp["out"]).values()) + ")"
                    if rp["ok"]
                    else " (before: refused)"
                )
            notes[vehicle].append(f"{tag}: " + "/".join(f"{v:.1f}" for v in meds.values()) + p)
        mr = worst["multirotor"]
        rows.append(
            figure(
                "median AGL of every multirotor UAV, rugged 3″ DEMs: worst |median/asked − 1|",
                max(abs(x - 1.0) for x in mr) if mr else None,
                "",
                goal=("<=", 0.10),
                digits=3,
                note="; ".join(notes["multirotor"]) + " m",
            )
        )
        fw = worst["fixed-wing"]
        rows.append(
            figure(
                "median AGL of every fixed-wing UAV, rugged 3″ DEMs: worst median/asked − 1",
                max(x - 1.0 for x in fw) if fw else None,
                "",
                goal=("<=", 0.25),
                digits=3,
                note="; ".join(notes["fixed-wing"]) + " m",
            )
        )
        rows.append(
            figure(
                "median AGL of every fixed-wing UAV: least median/asked − 1 (not under the request)",
                min(x - 1.0 for x in fw) if fw else None,
                "",
                goal=(">=", -0.01),
                digits=3,
            )
        )

        # 2. transits and durations: the sorties demo, a far site over mountains, the demo
        kind, vehicle, shape, req, seed, km, end = FAR
        folder = tmp / "far"
        far = make_mountain(
            folder, seed, kind=kind, vehicle=vehicle, shape=shape, request=req, launch_km=km, endurance_s=end
        )
        for name, mission, vmax in (
            ("sorties demo", CONFIGS / "mount_washington_sorties.yaml", None),
            ("mountain site 6 km away, 30-min battery", far, None),
        ):
            out = tmp / name.replace(" ", "_")
            r = _run(mission, out, None)
            if not r["ok"]:
                rows.append(figure(f"transit time / budget, {name}", None, "", note=r["error"]))
                continue
            from fm2plan.mission import load_mission

            mm = load_mission(mission)
            vmax = mm.envelope.max_speed_mps
            legs = transits(r["out"], vmax)
            worst_leg = max(legs, key=lambda d: d["transit_s"] / d["budget_s"])
            note = f"{len(legs)} sorties; sortie {worst_leg['sortie']}: {worst_leg['transit_s']:.0f} s"
            note += f" for a budget of {worst_leg['budget_s']:.0f} s"
            meds = median_agl(mission, r["out"])
            agl_note = "/".join(f"{v:.1f}" for v in meds.values())
            if peer is not None:
                rp = _run(mission, tmp / (name.replace(" ", "_") + "_peer"), peer)
                if rp["ok"]:
                    pl = transits(rp["out"], vmax)
                    pw = max(d["transit_s"] / d["budget_s"] for d in pl)
                    note += f"; before: worst {pw:.2f} of its budget"
                    before = median_agl(mission, rp["out"]).values()
                    agl_note += " (before " + "/".join(f"{v:.0f}" for v in before) + ")"
                else:
                    note += f"; before: refused ({rp['error'][:80]})"
                    agl_note += " (before: refused)"
            # every UAV's median over all its airborne rows, the transits included (the shared
            # checker's rule): on a far site's legs they are most of the rows
            asked = float(mm.flight.height_agl_m)
            rows.append(
                figure(
                    f"median AGL of every UAV over all its airborne rows, {name}: worst |median/asked − 1|",
                    max(abs(v / asked - 1.0) for v in meds.values()),
                    "",
                    goal=("<=", 0.10),
                    digits=3,
                    note=f"{agl_note} m for {asked:g} m",
                )
            )
            rows.append(
                figure(
                    f"transit + return time / budget (1.5 × length / max speed + 120 s), {name}",
                    worst_leg["transit_s"] / worst_leg["budget_s"],
                    "",
                    goal=("<=", 1.0),
                    digits=2,
                    note=note,
                )
            )
            rows.append(
                figure(
                    f"transit share of each sortie's airborne time, {name}: max",
                    max(d["share"] for d in legs),
                    "",
                    digits=2,
                    note="shares " + ", ".join(f"{d['share']:.2f}" for d in legs),
                )
            )

        for name, mission in (
            ("demo", CONFIGS / "mount_washington.yaml"),
            ("sorties demo", CONFIGS / "mount_washington_sorties.yaml"),
            ("mountain 150 m ceiling", tmp / "mountain-multirotor-150-2" / "mission.yaml"),
        ):
            if not mission.exists():
                continue
            n = 1 if quick else repeat
            # like for like: the peer knew one pattern, the paper's (no coverage.pattern key);
            # the code now runs it as coverage.pattern: paper, and its default beside it
            paper = _with_pattern(mission, tmp / f"{name.replace(' ', '_')}_paper.yaml", "paper")
            alone = _with_pattern(mission, tmp / f"{name.replace(' ', '_')}_peer.yaml", None)
            r = _run(mission, tmp / f"t_{name}", None, n)
            rpa = _run(paper, tmp / f"t_{name}_paper", None, n)
            rp = _run(alone, tmp / f"t_{name}_peer", peer, n) if peer is not None else None
            peer_ok = rp is not None and rp["ok"]
            if r["ok"] and name != "mountain 150 m ceiling":
                d = duration(r["out"])
                pd = duration(rp["out"]) if peer_ok else None
                rows.append(
                    figure(
                        f"mission duration, {name}",
                        d,
                        "s",
                        peer=pd,
                        peer_name="before issue 22",
                        note=("" if pd is None else f"{d / pd:.3f} of before")
                        + f"; the mission's pattern ({_pattern(mission)})",
                    )
                )
            rows.append(
                figure(
                    f"planning time (fm2plan run, fresh process), {name}, the paper's pattern",
                    rpa["wall_s"] if rpa["ok"] else None,
                    "s",
                    goal=(">=", 1 / 1.2) if peer_ok else None,
                    on="ratio",
                    peer=rp["wall_s"] if peer_ok else None,
                    peer_name="before issue 22",
                    ratio=(rp["wall_s"] / rpa["wall_s"]) if peer_ok and rpa["ok"] else None,
                    note=f"best of {n}; the same search as before issue 22 (its one pattern)"
                    + ("" if peer_ok or rp is None else f"; before: refused ({rp['error'][:60]})"),
                )
            )
            if _pattern(mission) != "paper":
                rows.append(
                    figure(
                        f"planning time (fm2plan run, fresh process), {name}, {_pattern(mission)}",
                        r["wall_s"] if r["ok"] else None,
                        "s",
                        note=f"best of {n}; the mission as given (issue 24's pattern: bench_pattern's goal)",
                    )
                )
    finally:
        _drop(peer, tmp)
    return rows


def main(figures_of=None, doc: str | None = None) -> None:
    """``--quick`` / ``--repeat N``: print ``figures_of(quick, repeat)``'s table (this module's
    :func:`figures` by default)."""
    ap = argparse.ArgumentParser(description=(doc or __doc__).splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from _figures import text_table

    print(text_table((figures_of or figures)(a.quick, a.repeat)))


if __name__ == "__main__":
    main()
