"""The layer contract as data: read from ``pyproject.toml``, rendered to ``docs/CONTRACTS.md``.

``[tool.importlinter]`` in ``pyproject.toml`` is the one definition of the layer order: ``lint-imports``
(``make lint``) checks it, :mod:`tests.test_layers` checks it again over the whole import graph, and
this module writes the layer table of ``docs/CONTRACTS.md`` from it and from the package tree (each
module's docstring summary). ``python -m tests.contracts --write`` rewrites the file;
``python -m tests.contracts`` (``--check``) exits 1 when the committed file differs, and
``tests/test_layers.py::test_contracts_doc_is_current`` fails then too, so the page cannot go stale.
The hand-written parts of the page (the reasons for the layout, where a new feature goes) are
:data:`PREAMBLE` and :data:`ARRAYS` here.
"""

from __future__ import annotations

import argparse
import ast
import re
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = ROOT / "pyproject.toml"
PACKAGE = "fm2plan"
DOC = ROOT / "docs" / "CONTRACTS.md"

# Private names (leading ``_``) that another module may use, each with the reason. Keep it short: a
# name that another module needs is made public (rule: no private names across modules), or moved to
# where it is used. Imports of the numba kernels in ``fm2plan._kernels`` by their wrappers (and by the
# tests that check a kernel against its reference) need no entry. Keys are ``module.name``.
TEST_HOOKS: dict[str, str] = {
    "fm2plan.numerics.fm2._CHUNK": "descent steps per kernel call; a test makes it small to check that "
    "the geodesic resumes across output-buffer chunks",
    "fm2plan.numerics.fmm._BAND_RADIUS": "the start-band radius per order; a test gives order 1 the band "
    "of order 2 to compare the two schemes on the same start",
    "fm2plan.coverage.detection._tracks": "the per-UAV pieces the swath kernels walk; a test feeds them "
    "to the kernels beside an array reference",
    "fm2plan.coverage.detection._swath_mask": "one track's swath mask without the cache; compared with "
    "cKDTree's cells",
    "fm2plan.coverage.detection._SWATHS": "the swath-mask cache; a test empties it to time a cold run",
    "fm2plan.coverage.detection._scratch": "the kernels' per-column scratch arrays",
    "fm2plan.coverage.detection._root_limit": "the squared-radius limit whose root is within a radius; "
    "tested on its own",
    "fm2plan.coverage.patterns.zigzag._order_exact": "Held-Karp zone order; tested against brute force",
    "fm2plan.coverage.patterns.zigzag._order_heuristic": "greedy + 2-opt zone order; tested against the "
    "exact one",
    "fm2plan.coverage.patterns.pos._ways": "the ways of flying one piece; a test builds two pieces by hand",
    "fm2plan.coverage.patterns.pos._order_set": "the expected-time order of a set of pieces; a test checks "
    "that a transit across a no-fly wall is costed as a detour",
}

_INDEPENDENT = "|"
_NON_INDEPENDENT = ":"


@dataclass(frozen=True)
class Layer:
    """One entry of the ``layers`` list of an import-linter ``layers`` contract.

    Attributes
    ----------
    names : tuple of str
        The module tails in this entry, relative to the container (``("mission", "inputs")`` for
        ``"mission | inputs"``).
    independent : bool
        True when siblings of the entry may not import each other (``|``, or a single name);
        False for ``a : b`` (siblings may import each other).
    """

    names: tuple[str, ...]
    independent: bool = True

    @property
    def label(self) -> str:
        """The entry as written in the contract: ``mission | inputs``."""
        sep = f" {_INDEPENDENT} " if self.independent else f" {_NON_INDEPENDENT} "
        return sep.join(self.names)


@dataclass(frozen=True)
class LayerContract:
    """The layers contract of ``pyproject.toml``: the layers of one container, highest first.

    Attributes
    ----------
    container : str
        The package whose children are the layers (``fm2plan``).
    layers : tuple of Layer
        Highest first, as import-linter lists them: a module may import from the layers after its own.
    ignored : frozenset of str
        Children of the container in no layer (``exhaustive_ignores``), e.g. ``__main__``.
    """

    container: str
    layers: tuple[Layer, ...]
    ignored: frozenset[str] = frozenset()

    def layer_of(self, module: str) -> tuple[int, str] | None:
        """Index (0 = highest) of the layer holding ``module`` and the layer name; None if in none."""
        prefix = self.container + "."
        if not module.startswith(prefix):
            return None
        head = module[len(prefix) :].split(".", 1)[0]
        for i, layer in enumerate(self.layers):
            if head in layer.names:
                return i, head
        return None

    def may_import(self, importer: str, imported: str) -> bool:
        """Whether the layer order lets ``importer`` import ``imported`` (modules outside every layer:
        yes; the root package and ``__main__`` stand above the layers)."""
        a, b = self.layer_of(importer), self.layer_of(imported)
        if a is None or b is None:
            return True
        if a[0] != b[0]:
            return b[0] > a[0]
        return a[1] == b[1] or not self.layers[a[0]].independent

    def allowed_below(self, index: int) -> list[str]:
        """The layer names that layer ``index`` may import (its own siblings too when not independent)."""
        names = [n for layer in self.layers[index + 1 :] for n in layer.names]
        if not self.layers[index].independent:
            names = list(self.layers[index].names) + names
        return names


def parse_layer(raw: str) -> Layer:
    """One ``layers`` entry in import-linter's syntax: ``a``, ``a | b`` or ``a : b``; ``(a)`` optional."""
    if _INDEPENDENT in raw and _NON_INDEPENDENT in raw:
        raise ValueError(f"layer {raw!r} mixes '|' and ':'")
    sep = _INDEPENDENT if _INDEPENDENT in raw else _NON_INDEPENDENT
    names = tuple(n.strip().removeprefix("(").removesuffix(")").strip() for n in raw.split(sep))
    return Layer(names, independent=sep == _INDEPENDENT or len(names) == 1)


def importlinter_config(pyproject: Path = PYPROJECT) -> dict:
    """The ``[tool.importlinter]`` table of ``pyproject.toml``."""
    with open(pyproject, "rb") as f:
        return tomllib.load(f)["tool"]["importlinter"]


def load_contract(pyproject: Path = PYPROJECT) -> LayerContract:
    """The one ``layers`` contract of ``pyproject.toml`` (it must have exactly one container)."""
    contracts = [c for c in importlinter_config(pyproject)["contracts"] if c["type"] == "layers"]
    if len(contracts) != 1 or len(contracts[0].get("containers", [])) != 1:
        raise ValueError("pyproject.toml must hold one layers contract with one container")
    c = contracts[0]
    return LayerContract(
        c["containers"][0],
        tuple(parse_layer(s) for s in c["layers"]),
        frozenset(c.get("exhaustive_ignores", ())),
    )


def forbidden_contracts(pyproject: Path = PYPROJECT) -> list[dict]:
    """The ``forbidden`` contracts of ``pyproject.toml`` (name, source_modules, forbidden_modules)."""
    return [c for c in importlinter_config(pyproject)["contracts"] if c["type"] == "forbidden"]


def module_files(root: Path = ROOT, package: str = PACKAGE) -> dict[str, Path]:
    """Every module of ``package`` under ``root``, by dotted name (a package by its ``__init__.py``)."""
    out = {}
    for path in sorted((root / package).rglob("*.py")):
        parts = path.relative_to(root).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def first_docstring_line(path: Path) -> str:
    """The summary of a module's docstring: its first sentence, or its first paragraph when that has no
    sentence end (a summary wrapped over several lines is joined); ``""`` without a docstring."""
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8")))
    if not doc:
        return ""
    para = " ".join(line.strip() for line in doc.strip().split("\n\n")[0].splitlines())
    end = re.search(r"[.!?](\s|$)", para)
    return para[: end.start() + 1] if end else para


PREAMBLE = """\
`fm2plan/` is a stack of layers. A module imports only from its own layer and the layers below it;
siblings written `a | b` are independent (neither imports the other). The order is data:
`[tool.importlinter]` in `pyproject.toml`, checked by `lint-imports` in `make lint` and by
`tests/test_layers.py` (which also counts function-level imports, refuses import cycles and private
names used across modules, and caps a module at 900 lines unless its docstring has a `Size:` line).
This page is generated from that contract and the package tree by `python -m tests.contracts --write`;
`make test` fails when it is stale. Edit the hand-written parts in `tests/contracts.py`.

Why this order:

- **`_kernels` is a leaf below `core`.** The numba kernels serve several layers (`gridops` for core,
  `swath` for coverage, `text` for io), so they sit under all of them and import only their own
  options (`_kernels/config.py`). Each kernel takes preallocated arrays and validates nothing; it is
  called through a wrapper in the layer that uses it, which coerces, validates and allocates.
- **`runtime` is generic and low.** Threads, the fork pool and Dask know nothing of planning, so
  `flight` can share the thread budget and `plan` can run teams on the same executors without
  either importing the other.
- **`mission | inputs`.** The schema (defaults written once, validation naming the field) and the
  readers of the files a mission names (one module per file kind, rasters opened in one place)
  do not know each other; `plan` joins them.
- **`io` sits below `plan`.** Writers take typed values (tracks, zones, formations) and know
  nothing of orchestration; `plan` (one team, teams, `plan/batch`) writes its outputs through them.
- **`cli` is on top and thin.** Only the CLI imports `typer`; the library raises `Fm2planError`
  subclasses and never exits the process. Optional engines (Dask, plotly) are imported inside the
  function that needs them, never at a module's top.

Where does X go: a new sensor goes in `fm2plan/core/sensors.py` (and one line in
`fm2plan/mission/sensing.py`); a new search pattern is a module
of `fm2plan/coverage/patterns/`; wind belongs to `fm2plan/flight/` (the time model and the smoothing
speeds), with its input file read in a module of `fm2plan/inputs/`; a new output format is one writer
module in `fm2plan/io/` plus one line in `fm2plan/io/formats.py`.
"""

ARRAYS = """\
Array convention: every gridded array is `[ix, iy(, iz)]`, axis 0 east, axis 1 north, axis 2 up;
cell (ix, iy) has its centre at `(grid.x0 + ix*cell, grid.y0 + iy*cell)`.
"""


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def render(
    contract: LayerContract | None = None,
    modules: dict[str, Path] | None = None,
    forbidden: list[dict] | None = None,
) -> str:
    """The text of ``docs/CONTRACTS.md``.

    Parameters
    ----------
    contract : LayerContract, optional
        Default: :func:`load_contract`.
    modules : dict of str to Path, optional
        Default: :func:`module_files` of the repository.
    forbidden : list of dict, optional
        Default: :func:`forbidden_contracts`.
    """
    contract = contract or load_contract()
    modules = modules if modules is not None else module_files()
    forbidden = forbidden if forbidden is not None else forbidden_contracts()
    c = contract.container
    lines = [
        "# Module contracts (internal)",
        "",
        "<!-- generated by `python -m tests.contracts --write` from pyproject.toml and the package "
        "tree: do not edit by hand -->",
        "",
        PREAMBLE.rstrip(),
        "",
        "## Layers, lowest first",
        "",
        "| # | layer | may import |",
        "|---|---|---|",
    ]
    n = len(contract.layers)
    for i in reversed(range(n)):
        below = contract.allowed_below(i)
        lines.append(
            f"| {n - i} | `{_cell(contract.layers[i].label)}` | "
            f"{', '.join(f'`{b}`' for b in below) or 'nothing'} |"
        )
    others = sorted(contract.ignored)
    if others:
        lines += [
            "",
            "Outside the layers, above them: the root package `"
            + c
            + "` and "
            + ", ".join(f"`{c}.{o}`" for o in others)
            + ".",
        ]
    for i in reversed(range(n)):
        for name in contract.layers[i].names:
            full = f"{c}.{name}"
            lines += ["", f"### {n - i}. `{full}`", "", "| module | what |", "|---|---|"]
            for mod in sorted(m for m in modules if m == full or m.startswith(full + ".")):
                doc = first_docstring_line(modules[mod]) or "(no docstring)"
                lines.append(f"| `{mod}` | {_cell(doc)} |")
    if forbidden:
        lines += ["", "## Forbidden imports", ""]
        for f in forbidden:
            src = ", ".join(f"`{m}`" for m in f["source_modules"])
            dst = ", ".join(f"`{m}`" for m in f["forbidden_modules"])
            lines.append(f"- {f['name']}: {src} never import {dst}.")
        lines.append(
            "- dask and plotly are imported inside functions only, never at a module's top "
            "(`tests/test_layers.py`)."
        )
    lines += ["", "## Private names used across modules", ""]
    if TEST_HOOKS:
        lines += [f"- `{k}`: {v}." for k, v in sorted(TEST_HOOKS.items())]
    else:
        lines.append("None, apart from the numba kernels of `fm2plan._kernels` behind their wrappers.")
    lines += ["", ARRAYS.rstrip(), ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m tests.contracts [--write | --check]``: rewrite or check ``docs/CONTRACTS.md``."""
    ap = argparse.ArgumentParser(prog="python -m tests.contracts", description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="rewrite docs/CONTRACTS.md")
    ap.add_argument("--check", action="store_true", help="exit 1 if docs/CONTRACTS.md is stale (default)")
    args = ap.parse_args(argv)
    text = render()
    if args.write:
        DOC.write_text(text, encoding="utf-8")
        print(f"wrote {DOC.relative_to(ROOT)}")
        return 0
    if DOC.read_text(encoding="utf-8") != text:
        print(f"{DOC.relative_to(ROOT)} is stale: run python -m tests.contracts --write", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
