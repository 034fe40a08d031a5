"""The import graph of ``fm2plan/``, read with :mod:`ast` (nothing is imported), against its contracts.

- no import cycle between modules, function-level and ``TYPE_CHECKING`` imports included;
- no private name (leading ``_``) of one fm2plan module used by another, in ``fm2plan/`` and in
  ``tests/``: ``from fm2plan.x import _y``, ``x._y`` on a module (or on a name imported from one),
  ``monkeypatch.setattr(x, "_y", ...)`` and ``"fm2plan.x._y"`` targets; except the numba kernels of
  ``fm2plan._kernels`` (behind their wrappers) and :data:`tests.contracts.TEST_HOOKS`;
- the layer order and the forbidden imports of ``[tool.importlinter]`` in ``pyproject.toml`` (the same
  definition ``lint-imports`` checks; this test sees direct imports, lint-imports indirect ones too);
- dask and plotly are never imported at a module's top (import-linter cannot tell a function-level
  import from a top-level one);
- no module over :data:`MAX_LINES` lines unless its docstring has a line starting with ``Size:``;
- ``docs/CONTRACTS.md`` equals the text :mod:`tests.contracts` generates.

Private attributes of instances (``obj._cache``) are not seen: the test knows modules, not types.
"""

from __future__ import annotations

import ast
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from tests import contracts

ROOT = contracts.ROOT
MAX_LINES = 900
OPTIONAL_ENGINES = ("dask", "distributed", "plotly")
# private by convention only: the public API of namedtuples, and enum's sunder names
_NOT_PRIVATE = {
    "_replace",
    "_fields",
    "_asdict",
    "_make",
    "_field_defaults",
    "_missing_",
    "_value_",
    "_name_",
    "_generate_next_value_",
    "_ignore_",
}

MODULES = contracts.module_files()


@dataclass(frozen=True)
class Import:
    """One imported target of one import statement."""

    importer: str
    path: Path
    line: int
    target: str  # dotted module (for ``from m import name``: ``m``, or ``m.name`` if a module)
    name: str | None  # the name imported from ``target`` when it is not a module
    top_level: bool  # not inside a function
    type_checking: bool  # under ``if TYPE_CHECKING:``

    def where(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"


@dataclass
class Scan:
    """What one source file imports and which private fm2plan names it uses."""

    module: str
    path: Path
    imports: list[Import] = field(default_factory=list)
    private_uses: list[tuple[int, str, str]] = field(default_factory=list)  # (line, owner, name)


def _is_private(name: str) -> bool:
    return (
        name.startswith("_")
        and not (name.startswith("__") and name.endswith("__"))
        and name not in _NOT_PRIVATE
    )


def _known(dotted: str) -> str | None:
    """The longest prefix of ``dotted`` that is an fm2plan module."""
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        head = ".".join(parts[:k])
        if head in MODULES:
            return head
    return None


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _dotted(node: ast.AST) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        base = _dotted(node.value)
        return f"{base}.{node.attr}" if base else None
    return None


class _Visitor(ast.NodeVisitor):
    def __init__(self, scan: Scan):
        self.scan = scan
        self.is_package = scan.path.name == "__init__.py"
        self.depth = 0  # function nesting
        self.tc = 0  # TYPE_CHECKING nesting
        self.bindings: dict[str, str] = {}  # local name -> dotted module, or "module:Name"

    # -- scopes
    def visit_FunctionDef(self, node):
        self.depth += 1
        self.generic_visit(node)
        self.depth -= 1

    visit_AsyncFunctionDef = visit_FunctionDef
    visit_Lambda = visit_FunctionDef

    def visit_If(self, node):
        test = _dotted(node.test) or ""
        if test.split(".")[-1] == "TYPE_CHECKING":
            self.visit(node.test)
            self.tc += 1
            for n in node.body:
                self.visit(n)
            self.tc -= 1
            for n in node.orelse:
                self.visit(n)
        else:
            self.generic_visit(node)

    # -- imports
    def _add(self, node, target, name=None):
        self.scan.imports.append(
            Import(self.scan.module, self.scan.path, node.lineno, target, name, self.depth == 0, self.tc > 0)
        )

    def visit_Import(self, node):
        for a in node.names:
            self._add(node, _known(a.name) or a.name)
            if a.asname:
                self.bindings[a.asname] = a.name
            else:
                head = a.name.split(".")[0]
                self.bindings[head] = head

    def visit_ImportFrom(self, node):
        base = node.module or ""
        if node.level:
            pkg = self.scan.module.split(".")
            if not self.is_package:
                pkg = pkg[:-1]
            pkg = pkg[: len(pkg) - (node.level - 1)]
            base = ".".join(pkg + ([base] if base else []))
        for a in node.names:
            local = a.asname or a.name
            sub = f"{base}.{a.name}"
            if sub in MODULES:
                self._add(node, sub)
                self.bindings[local] = sub
            else:
                self._add(node, _known(base) or base, a.name)
                if base in MODULES:
                    self.bindings[local] = f"{base}:{a.name}"
                    if _is_private(a.name):
                        self._private(node, base, a.name)

    # -- private names
    def _private(self, node, owner, name):
        self.scan.private_uses.append((node.lineno, owner, name))

    def _resolve(self, expr: ast.AST) -> str | None:
        """The fm2plan module (or "module:Name") an expression names, via this file's imports."""
        dotted = _dotted(expr)
        if dotted is None:
            return None
        head, _, rest = dotted.partition(".")
        if head not in self.bindings:
            return None
        bound = self.bindings[head]
        if ":" in bound:
            return bound if not rest else None
        full = f"{bound}.{rest}" if rest else bound
        return full if full in MODULES else None

    def visit_Attribute(self, node):
        if _is_private(node.attr):
            owner = self._resolve(node.value)
            if owner is not None:
                self._private(node, owner.replace(":", "."), node.attr)
        self.generic_visit(node)

    def visit_Call(self, node):
        fname = _dotted(node.func) or ""
        last = fname.split(".")[-1]
        args = node.args
        if (
            last in ("setattr", "getattr", "delattr", "hasattr")
            and len(args) >= 2
            and isinstance(args[1], ast.Constant)
            and isinstance(args[1].value, str)
            and _is_private(args[1].value)
        ):
            owner = self._resolve(args[0])
            if owner is not None:
                self._private(node, owner.replace(":", "."), args[1].value)
        if (
            last in ("setattr", "delattr", "patch")
            and args
            and isinstance(args[0], ast.Constant)
            and isinstance(args[0].value, str)
            and args[0].value.startswith(contracts.PACKAGE + ".")
        ):
            owner = _known(args[0].value)
            rest = args[0].value[len(owner) + 1 :].split(".") if owner else []
            if rest and rest[0] and any(_is_private(p) for p in rest):
                self._private(node, owner, ".".join(rest))
        self.generic_visit(node)


def scan(path: Path) -> Scan:
    s = Scan(_module_name(path), path)
    _Visitor(s).visit(ast.parse(path.read_text(encoding="utf-8"), filename=str(path)))
    return s


SCANS = {m: scan(p) for m, p in MODULES.items()}
TEST_SCANS = [scan(p) for p in sorted((ROOT / "tests").rglob("*.py"))]


def _internal_edges() -> dict[str, dict[str, list[Import]]]:
    edges: dict[str, dict[str, list[Import]]] = defaultdict(lambda: defaultdict(list))
    for s in SCANS.values():
        for imp in s.imports:
            if imp.target in MODULES and imp.target != s.module:
                edges[s.module][imp.target].append(imp)
    return edges


def _cycles(edges) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = [0]
    for root in sorted(MODULES):
        if root in index:
            continue
        work = [(root, iter(sorted(edges.get(root, {}))))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(edges.get(w, {})))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
    return out


def _shortest_cycle(edges, comp: list[str]) -> list[str]:
    members = set(comp)
    best = None
    for start in comp:
        prev, frontier = {start: None}, [start]
        found = None
        while frontier and found is None:
            nxt = []
            for v in frontier:
                for w in sorted(edges.get(v, {})):
                    if w == start:
                        found = v
                        break
                    if w in members and w not in prev:
                        prev[w] = v
                        nxt.append(w)
                if found:
                    break
            frontier = nxt
        if found is not None:
            path = [found]
            while prev[path[-1]] is not None:
                path.append(prev[path[-1]])
            path = path[::-1] + [start]
            if best is None or len(path) < len(best):
                best = path
    return best or comp


def _fail(title: str, problems: list[str]) -> None:
    """Fail with one offender a line (no assertion rewriting of the list)."""
    if problems:
        pytest.fail(f"{title} ({len(problems)}):\n" + "\n".join(problems), pytrace=False)


def test_no_import_cycles():
    edges = _internal_edges()
    report = []
    for comp in _cycles(edges):
        cycle = _shortest_cycle(edges, comp)
        text = [f"cycle among {len(comp)} modules: {', '.join(comp)}", "  e.g. " + " -> ".join(cycle)]
        for a, b in zip(cycle, cycle[1:]):
            for imp in {i.line: i for i in edges[a][b]}.values():
                kind = "top" if imp.top_level else "function"
                kind += ", TYPE_CHECKING" if imp.type_checking else ""
                text.append(f"    {imp.where()}: {a} imports {b} ({kind})")
        report.append("\n".join(text))
    _fail("import cycles", report)


def _private_offenders(scans) -> list[str]:
    out = []
    for s in scans:
        for line, owner, name in dict.fromkeys(s.private_uses):
            if owner == s.module or owner.startswith(f"{contracts.PACKAGE}._kernels"):
                continue
            if f"{owner}.{name}" in contracts.TEST_HOOKS:
                continue
            out.append(f"{s.path.relative_to(ROOT)}:{line}: uses {owner}.{name}")
        for imp in s.imports:
            # a private module is for its parent package only (the kernels: see above)
            if imp.target not in MODULES or imp.target.startswith(f"{contracts.PACKAGE}._kernels"):
                continue
            parts = imp.target.split(".")
            for k, p in enumerate(parts):
                parent = ".".join(parts[:k])
                if _is_private(p) and not (s.module == parent or s.module.startswith(parent + ".")):
                    out.append(f"{imp.where()}: imports the private module {imp.target}")
                    break
    return out


def test_no_private_names_across_modules():
    _fail(
        "private names used across fm2plan modules (make them public, move them, or list a test "
        "hook in tests/contracts.py TEST_HOOKS)",
        _private_offenders(SCANS.values()),
    )


def test_tests_use_public_names():
    _fail(
        "private fm2plan names used by tests/ (use a public name, or list a test hook in "
        "tests/contracts.py TEST_HOOKS)",
        _private_offenders(TEST_SCANS),
    )


def _defined_names(path: Path) -> set[str]:
    """Names bound at the top of a module (assignments, functions, classes, imports)."""
    names = set()
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(node.name)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names.update(n.id for t in targets for n in ast.walk(t) if isinstance(n, ast.Name))
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
    return names


def test_test_hooks_exist():
    stale = []
    for key in contracts.TEST_HOOKS:
        module, _, name = key.rpartition(".")
        if module not in MODULES or name not in _defined_names(MODULES[module]):
            stale.append(f"{key}: no such name (remove it from tests/contracts.py TEST_HOOKS)")
    _fail("stale test hooks", stale)


def test_layer_order():
    contract = contracts.load_contract()
    c = contract.container
    children = {m.split(".")[1] for m in MODULES if m.count(".") >= 1}
    declared = {n for layer in contract.layers for n in layer.names}
    problems = [
        f"{c}.{n} is in no layer of pyproject.toml [tool.importlinter]"
        for n in sorted(children - declared - contract.ignored)
    ]
    problems += [f"layer {c}.{n} does not exist" for n in sorted(declared - children)]
    for s in SCANS.values():
        for imp in s.imports:
            if imp.target in MODULES and not contract.may_import(s.module, imp.target):
                (a, la), (b, lb) = contract.layer_of(s.module), contract.layer_of(imp.target)
                why = "a sibling" if a == b else "a higher layer"
                problems.append(f"{imp.where()}: {s.module} (layer {la}) imports {imp.target} ({why}: {lb})")
    _fail("layer order of pyproject.toml [tool.importlinter] broken", problems)


def _under(module: str, roots) -> bool:
    return any(module == r or module.startswith(r + ".") for r in roots)


def test_forbidden_imports():
    problems = []
    contract = contracts.load_contract()
    layers = {f"{contract.container}.{n}" for layer in contract.layers for n in layer.names}
    for f in contracts.forbidden_contracts():
        if f.get("id") == "typer-in-cli" and set(f["source_modules"]) != layers - {"fm2plan.cli"}:
            problems.append(f"pyproject.toml: '{f['name']}' must list every layer but fm2plan.cli")
    for f in contracts.forbidden_contracts():
        for s in SCANS.values():
            if not _under(s.module, f["source_modules"]):
                continue
            for imp in s.imports:
                if _under(imp.target, f["forbidden_modules"]):
                    problems.append(f"{imp.where()}: {s.module} imports {imp.target} ({f['name']})")
    _fail("forbidden imports", problems)


def test_optional_engines_not_imported_at_module_top():
    problems = [
        f"{imp.where()}: {s.module} imports {imp.target} at module level"
        for s in SCANS.values()
        for imp in s.imports
        if imp.top_level and not imp.type_checking and imp.target.split(".")[0] in OPTIONAL_ENGINES
    ]
    _fail(
        "dask/plotly imported at a module's top (import them inside the function that needs them)", problems
    )


def _has_size_reason(path: Path) -> bool:
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
    return any(line.strip().startswith("Size:") for line in doc.splitlines())


def test_module_size():
    big = []
    for p in MODULES.values():
        n = len(p.read_text(encoding="utf-8").splitlines())
        if n > MAX_LINES and not _has_size_reason(p):
            big.append(
                f"{p.relative_to(ROOT)}: {n} lines (> {MAX_LINES}; split it, or give the reason "
                "in a 'Size:' line of its docstring)"
            )
    _fail("modules too long", big)


def test_contracts_doc_is_current():
    text = contracts.render()
    committed = contracts.DOC.read_text(encoding="utf-8")
    assert committed == text, (
        "docs/CONTRACTS.md is stale: run `python -m tests.contracts --write` and commit it"
    )


@pytest.mark.parametrize(
    "raw, names, independent",
    [
        ("cli", ("cli",), True),
        ("mission | inputs", ("mission", "inputs"), True),
        ("a : b", ("a", "b"), False),
        ("(a) | b", ("a", "b"), True),
    ],
)
def test_layer_syntax(raw, names, independent):
    layer = contracts.parse_layer(raw)
    assert (layer.names, layer.independent) == (names, independent)


def test_checker_sees_violations(tmp_path):
    """The scanner finds what it must: a private import, a private attribute, a monkeypatch target."""
    src = tmp_path / "probe.py"
    src.write_text(
        "import fm2plan.core.model as m\nfrom fm2plan.core.gridops import _x\n"
        "def f(monkeypatch):\n    m._y\n    monkeypatch.setattr(m, '_z', 1)\n"
        "    monkeypatch.setattr('fm2plan.core.model._w', 1)\n    import dask\n"
    )
    s = Scan("probe", src)
    _Visitor(s).visit(ast.parse(src.read_text()))
    assert sorted(n for _, _, n in s.private_uses) == ["_w", "_x", "_y", "_z"]
    assert [(i.target, i.top_level) for i in s.imports if i.target == "dask"] == [("dask", False)]
