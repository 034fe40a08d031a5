"""CLI start-up, usage errors (exit 2) and library errors (one line, exit 1)."""

from __future__ import annotations

import subprocess
import sys

import yaml

HEAVY = ("numpy", "numba", "rasterio", "sklearn", "scipy", "matplotlib", "skimage")


def _fm2plan(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "fm2plan", *args], capture_output=True, text=True, cwd=cwd, timeout=120
    )


def test_help_imports_no_heavy_module_and_compiles_nothing():
    code = (
        "import sys\n"
        "from fm2plan.cli import app\n"
        "try:\n"
        "    app(['--help'])\n"
        "except SystemExit:\n"
        "    pass\n"
        f"print('HEAVY:' + ','.join(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "Usage" in out.stdout
    assert out.stdout.strip().splitlines()[-1] == "HEAVY:", "heavy modules imported on --help"


def test_import_fm2plan_is_light():
    code = f"import sys, fm2plan; print(','.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == ""


def test_usage_errors_exit_2():
    assert _fm2plan("no-such-command").returncode == 2
    r = _fm2plan("run")
    assert r.returncode == 2 and "MISSION" in r.stderr


def test_bad_mission_is_one_line_exit_1_without_traceback(tmp_path):
    p = tmp_path / "m.yaml"
    p.write_text(
        yaml.safe_dump(
            {"name": "x", "terrain": {"flat": 0.0, "cell_m": -3}, "probability": {"samples": "s.csv"}}
        )
    )
    r = _fm2plan("validate", str(p))
    assert r.returncode == 1
    lines = r.stderr.strip().splitlines()
    assert lines == [f"error: terrain.cell_m: must be > 0 ({p})"]
    r = _fm2plan("run", str(tmp_path / "missing.yaml"))
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert r.stderr.strip() == f"error: mission file not found ({tmp_path / 'missing.yaml'})"


def test_validate_prints_a_summary(tmp_path):
    p = tmp_path / "m.yaml"
    p.write_text(
        yaml.safe_dump(
            {
                "name": "sea",
                "terrain": {"flat": 0.0, "cell_m": 500},
                "probability": {
                    "gaussians": {"components": [{"mean": [100.0, -30.0], "sigma_m": [50000, 20000]}]}
                },
                "formation": {"shape": "pyramid"},
            }
        )
    )
    r = _fm2plan("validate", str(p))
    assert r.returncode == 0, r.stderr
    assert "mission sea: ok" in r.stdout and "pyramid (4 followers)" in r.stdout
    r = _fm2plan("validate", str(p), "--print-output-dir")
    assert r.stdout.strip() == str((tmp_path / "out" / "sea").resolve())


def test_version():
    from fm2plan import __version__

    r = _fm2plan("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"fm2plan {__version__}"
