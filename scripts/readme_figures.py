"""Make the README's figures from a run: ``docs/mission.png``, ``docs/viewer.png`` and
``docs/update_loop.png``.

Runs ``fm2plan run`` on the demo (``configs/mount_washington.yaml``) into a scratch folder,
copies its ``mission.png``, takes a screenshot of its ``mission.html`` in headless Chromium
(playwright, the ``dev`` extra; Debian's ``chromium``) at :data:`VIEWER_AT_S` into the mission,
and runs the search loop (``scripts/update_loop.py``: fly half, ``fm2plan update``, plan again)
for its figure of prior, POD and posterior.
``make readme-figures`` runs it; ``tests/test_readme.py`` checks that every image the README
shows is one this script makes.

Usage: ``python scripts/readme_figures.py [--mission FILE] [--docs DIR]``
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: README image → how it is made: ``copy`` a file of the run, ``viewer`` a screenshot of its page,
#: ``loop`` the search loop's figure (``scripts/update_loop.py --figure``).
FIGURES = {
    "docs/mission.png": ("copy", "mission.png"),
    "docs/viewer.png": ("viewer", "mission.html"),
    "docs/update_loop.png": ("loop", "update_loop.py"),
}
VIEWER_AT_S = 2 * 3600 + 17 * 60  # the README's caption: "at 2:17 into the mission"
VIEWPORT = {"width": 1400, "height": 950}
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader"]


def chromium() -> str | None:
    """The headless Chromium to drive (``FM2PLAN_CHROMIUM``, ``chromium``), or None."""
    return os.environ.get("FM2PLAN_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")


def _step(run: Path, at_s: float) -> int:
    """The page's animation step nearest ``at_s`` (its steps are evenly spaced over the run)."""
    import numpy as np

    from fm2plan.io.viewer.page import ANIM_STEPS

    t = np.loadtxt(run / "leader.csv", delimiter=",", skiprows=1, usecols=0)
    return int(round(min(max(at_s / float(t[-1]), 0.0), 1.0) * (ANIM_STEPS - 1)))


def screenshot(html: Path, png: Path, at_s: float = VIEWER_AT_S) -> None:
    """``png``: the page ``html`` offline, its clock set to ``at_s`` seconds (the nearest step)."""
    from playwright.sync_api import sync_playwright

    path = chromium()
    if path is None:
        raise SystemExit("readme_figures: headless Chromium not found (apt-get install chromium)")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=path, args=CHROMIUM_ARGS)
        try:
            ctx = browser.new_context(viewport=VIEWPORT, offline=True)
            page = ctx.new_page()
            page.goto(html.resolve().as_uri())
            page.wait_for_selector("body[data-ready='1']", timeout=120_000)
            page.evaluate("(k) => fm2plan.setStep(k)", _step(html.parent, at_s))
            page.wait_for_timeout(1500)
            page.screenshot(path=str(png))
        finally:
            browser.close()


def make(mission: Path, docs: Path) -> list[Path]:
    """Run the mission and write every figure of :data:`FIGURES` under ``docs``'s parent."""
    docs.mkdir(parents=True, exist_ok=True)
    written = []
    with tempfile.TemporaryDirectory(prefix="fm2plan-readme-") as tmp:
        out = Path(tmp) / "run"
        exe = Path(sys.executable).with_name("fm2plan")
        cmd = [str(exe) if exe.exists() else "fm2plan", "run", str(mission), "--out", str(out), "-q"]
        subprocess.run(cmd, check=True, env=dict(os.environ, MPLBACKEND="Agg"))
        for target, (how, source) in FIGURES.items():
            dest = docs / Path(target).name
            if how == "copy":
                shutil.copyfile(out / source, dest)
            elif how == "viewer":
                screenshot(out / source, dest)
            else:
                loop = [sys.executable, str(ROOT / "scripts" / source), str(mission)]
                subprocess.run([*loop, "--out", str(Path(tmp) / "loop"), "--figure", str(dest)], check=True)
            written.append(dest)
    return written


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", type=Path, default=ROOT / "configs" / "mount_washington.yaml")
    ap.add_argument("--docs", type=Path, default=ROOT / "docs")
    a = ap.parse_args(argv)
    for p in make(a.mission, a.docs):
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
