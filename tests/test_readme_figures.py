"""The README's figures come from a run (``scripts/readme_figures.py``, ``make readme-figures``):
every image the README shows is one the script makes, and the committed files are what it
writes (PNG, the viewer at the script's viewport)."""

from __future__ import annotations

import re
import struct
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _script():
    import importlib.util

    spec = importlib.util.spec_from_file_location("readme_figures", ROOT / "scripts" / "readme_figures.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n", path
    return struct.unpack(">II", head[16:24])


def test_every_readme_image_is_made_by_the_script():
    shown = set(re.findall(r"!\[[^\]]*\]\(([^)]+)\)", (ROOT / "README.md").read_text(encoding="utf-8")))
    assert shown == set(_script().FIGURES), shown


def test_the_committed_figures_are_the_scripts_output_kind():
    mod = _script()
    for target, (how, _) in mod.FIGURES.items():
        w, h = _png_size(ROOT / target)
        assert how in ("copy", "viewer", "loop")
        if how == "viewer":
            assert (w, h) == (mod.VIEWPORT["width"], mod.VIEWPORT["height"])
        else:
            assert w >= 800 and h >= 400
