"""Golden-file mission: a tiny but complete mission whose full ``fm2plan run`` output is committed.

The DEM is an analytic hill-and-valley surface written by :func:`make_mission` (no data file needed:
provenance is this module). ``make golden`` (``python -m tests.golden --regenerate``) rewrites
``tests/data/golden/`` and the other golden references of the suite; do it only on purpose, and
review the diff.
"""

from __future__ import annotations

import csv
import io
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
GOLDEN = HERE / "data" / "golden"
# the files compared; the rest of the output set is checked for existence by the CLI tests
FILES = (
    "report.json",
    "mission.geojson",
    "leader.csv",
    "follower-1.csv",
    "leader.waypoints",
    "follower-2.plan",
)

MISSION = """\
name: golden
seed: 11
terrain: {dem: dem.tif, cell_m: 20, cell_z_m: 10}
probability:
  gaussians:
    crs: EPSG:4326
    components:
      - {mean: [-71.2972, 44.2657], sigma_m: [220, 90], angle_deg: 20, weight: 0.6}
      - {mean: [-71.2844, 44.2597], sigma_m: [170, 80], angle_deg: -50, weight: 0.4}
  components: auto
area: {mass: 0.8}
coverage: {lane_spacing_m: 80, start: [-71.3012, 44.2571], pattern: paper}
flight: {height_agl_m: 50, min_agl_m: 25, max_speed_mps: 10}
smoothing: {tube_radius_m: 30, saturation_m: 20}
formation: {shape: triangle, spacing_m: 60, min_separation_m: 30, cycle_s: 4}
output: {dir: out, formats: [geojson, csv, plan, waypoints, gpx, posterior, png]}
"""


def make_mission(folder: Path) -> Path:
    """Write the golden DEM (UTM 19N, 110×90 cells of 20 m, a ridge and a valley) and mission."""
    import rasterio
    from rasterio.transform import from_origin

    folder.mkdir(parents=True, exist_ok=True)
    nx, ny, cell = 110, 90, 20.0
    west, north = 316_000.0, 4_904_600.0
    x = west + cell * (np.arange(nx) + 0.5)
    y = north - cell * (np.arange(ny) + 0.5)
    X, Y = np.meshgrid(x, y)  # rows run south
    u = (X - west) / (nx * cell)
    v = (north - Y) / (ny * cell)
    h = (
        600.0
        + 220.0 * np.exp(-((u - 0.45) ** 2 + (v - 0.35) ** 2) / 0.03)
        - 60.0 * np.exp(-((u - 0.75) ** 2) / 0.01)
        + 80.0 * np.sin(3.0 * math.pi * v) * u
    )
    with rasterio.open(
        folder / "dem.tif",
        "w",
        driver="GTiff",
        width=nx,
        height=ny,
        count=1,
        dtype="float32",
        crs="EPSG:32619",
        transform=from_origin(west, north, cell, cell),
    ) as dst:
        dst.write(h.astype(np.float32), 1)
    p = folder / "golden.yaml"
    p.write_text(MISSION)
    return p


def run(folder: Path) -> Path:
    """Run the golden mission with the installed CLI in a fresh process; returns the output folder."""
    mission = make_mission(folder)
    r = subprocess.run(
        [sys.executable, "-m", "fm2plan", "run", str(mission), "-q", "--overwrite"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    if r.returncode != 0:
        raise RuntimeError(f"golden run failed ({r.returncode}): {r.stderr.strip()}")
    return folder / "out"


# ---------------------------------------------------------------------------------------------
# comparison with tolerances


def _close(a, b, where: str, *, rtol: float, atol: float, problems: list[str]) -> None:
    """Compare two JSON-like values recursively; numbers within tolerance."""
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            problems.append(f"{where}: keys differ: {sorted(set(a) ^ set(b))}")
            return
        for k in a:
            if k == "timings_s":
                continue
            _close(a[k], b[k], f"{where}.{k}", rtol=rtol, atol=atol, problems=problems)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            problems.append(f"{where}: length {len(a)} != {len(b)}")
            return
        for i, (x, y) in enumerate(zip(a, b)):
            _close(x, y, f"{where}[{i}]", rtol=rtol, atol=atol, problems=problems)
            if len(problems) > 20:
                return
    elif (
        isinstance(a, (int, float))
        and isinstance(b, (int, float))
        and not isinstance(a, bool)
        and not isinstance(b, bool)
    ):
        if not math.isclose(a, b, rel_tol=rtol, abs_tol=atol):
            problems.append(f"{where}: {a!r} != {b!r}")
    elif a != b:
        problems.append(f"{where}: {a!r} != {b!r}")


def _csv_rows(text: str) -> tuple[list[str], np.ndarray]:
    rows = list(csv.reader(io.StringIO(text)))
    return rows[0], np.array(rows[1:], dtype=float)


def compare(out: Path, golden: Path = GOLDEN) -> list[str]:
    """Differences between a run's output folder and the golden files (empty list: same)."""
    problems: list[str] = []
    for name in FILES:
        got = (out / name).read_text()
        want = (golden / name).read_text()
        if name.endswith(".csv"):
            hg, g = _csv_rows(got)
            hw, w = _csv_rows(want)
            if hg != hw:
                problems.append(f"{name}: header {hg} != {hw}")
            elif g.shape != w.shape:
                problems.append(f"{name}: {g.shape[0]} rows != {w.shape[0]}")
            elif not np.allclose(g, w, rtol=1e-6, atol=1e-3):
                i = int(np.argmax(np.abs(g - w).max(axis=1)))
                problems.append(f"{name}: row {i + 1} differs: {g[i].tolist()} != {w[i].tolist()}")
        elif name.endswith((".json", ".geojson", ".plan")):
            _close(json.loads(got), json.loads(want), name, rtol=1e-6, atol=1e-6, problems=problems)
        elif name.endswith(".waypoints"):
            gl, wl = got.splitlines(), want.splitlines()
            if gl[0] != wl[0] or len(gl) != len(wl):
                problems.append(f"{name}: header or length differs")
            else:
                g = np.array([line.split("\t") for line in gl[1:]], dtype=float)
                w = np.array([line.split("\t") for line in wl[1:]], dtype=float)
                if not np.allclose(g, w, rtol=1e-9, atol=1e-6):
                    problems.append(f"{name}: waypoints differ")
        elif got != want:
            problems.append(f"{name}: text differs")
    return problems


def regenerate() -> None:
    """Rewrite every golden reference of the suite (review the diff before committing)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        out = run(Path(tmp) / "golden")
        GOLDEN.mkdir(parents=True, exist_ok=True)
        for name in FILES:
            shutil.copyfile(out / name, GOLDEN / name)
    # wall-clock timings are the one part of the output that differs from run to run
    rep = json.loads((GOLDEN / "report.json").read_text())
    rep["timings_s"] = {k: 0.0 for k in rep.get("timings_s", {})}
    (GOLDEN / "report.json").write_text(json.dumps(rep, indent=2) + "\n")
    print(f"wrote {len(FILES)} files to {GOLDEN}")
    # the stage-level golden references own their regeneration
    for module in ("tests.test_fm2", "tests.test_smooth"):
        r = subprocess.run([sys.executable, "-m", module, "--regenerate"], cwd=HERE.parent)
        if r.returncode != 0:
            raise SystemExit(f"{module} --regenerate failed")


if __name__ == "__main__":
    if "--regenerate" not in sys.argv[1:]:
        raise SystemExit("usage: python -m tests.golden --regenerate")
    regenerate()
