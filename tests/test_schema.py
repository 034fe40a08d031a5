"""`fm2plan schema`: the mission file's JSON Schema is valid, takes every shipped mission, rejects
exactly what the loader rejects (mutations of every key, found by walking the schema), and the
README's key table lists exactly the mission's keys."""

from __future__ import annotations

import copy
import json
import re
from dataclasses import MISSING
from pathlib import Path

import jsonschema
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from fm2plan.cli import app
from fm2plan.errors import MissionError
from fm2plan.mission import parse_mission
from fm2plan.mission.json_schema import mission_json_schema, mission_keys
from fm2plan.mission.schema import AT_MOST_ONE, EXACTLY_ONE, RENAMED, Mission, yaml_keys

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))
SCHEMA = mission_json_schema()
VALIDATOR = jsonschema.Draft202012Validator(SCHEMA)
SECTIONS = {k: s.section for k, (_, s) in yaml_keys(Mission).items() if s.kind == "section"}
#: every key of the schema: the top-level keys and sections, and each section's keys
KEYS = {k: s for k, (_, s) in yaml_keys(Mission).items()} | dict(mission_keys())
INPUT = "input.dat"  # a file that exists: the loader checks no more of a file than that


def test_the_json_schema_is_valid_draft_2020_12():
    jsonschema.Draft202012Validator.check_schema(SCHEMA)
    assert SCHEMA["$schema"] == "https://json-schema.org/draft/2020-12/schema"


def test_every_property_has_a_description_and_its_default():
    for dotted, spec in KEYS.items():
        prop = _property(dotted)
        assert prop["description"].strip(), dotted
        if "default" in prop:  # a literal default is a valid value of its own property
            assert jsonschema.Draft202012Validator({**prop, "$schema": SCHEMA["$schema"]}).is_valid(
                prop["default"]
            ), dotted
        elif spec.kind not in ("section", "teams") and spec.default is not MISSING:
            assert "Default:" in prop["description"] or spec.default is None, dotted


def test_the_json_schema_has_exactly_the_declared_keys():
    found = set()
    for head, prop in SCHEMA["properties"].items():
        found.add(head)
        found |= {f"{head}.{k}" for k in prop.get("properties", {})}
    assert found == set(KEYS)
    assert SCHEMA["additionalProperties"] is False
    assert all(SCHEMA["properties"][k]["additionalProperties"] is False for k in SECTIONS)


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_shipped_missions_validate(path):
    errors = [
        f"{list(e.absolute_path)}: {e.message}"
        for e in VALIDATOR.iter_errors(yaml.safe_load(path.read_text()))
    ]
    assert errors == []


def test_cli_prints_and_writes_the_schema(tmp_path):
    runner = CliRunner()
    r = runner.invoke(app, ["schema"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.stdout) == SCHEMA
    out = tmp_path / "fm2plan.schema.json"
    assert runner.invoke(app, ["schema", "--out", str(out)]).exit_code == 0
    assert json.loads(out.read_text()) == SCHEMA
    r = runner.invoke(app, ["schema", "--out", str(out)])
    assert r.exit_code == 1 and "--overwrite" in r.output
    assert runner.invoke(app, ["schema", "-o", str(out), "--overwrite"]).exit_code == 0


# --- the JSON Schema rejects exactly what the loader rejects ------------------------------------


def _base() -> dict:
    """A small valid mission: no key in it is needed by another one's mutation."""
    return {
        "name": "prop",
        "terrain": {"flat": 100.0},
        "probability": {"gaussians": {"components": [{"mean": [-71.3, 44.27], "sigma_m": [2000, 1000]}]}},
        "launch": {"at": [-71.3, 44.27]},
    }


def _valid(spec, dotted: str) -> list:
    """Values of a key the loader may accept, best first (its limits from its declaration)."""
    k = spec.kind
    if k in ("number", "integer"):
        lo = spec.gt if spec.gt is not None else spec.ge
        hi = spec.lt if spec.lt is not None else spec.le
        out = []
        if spec.ge is not None:
            out.append(spec.ge)
        if lo is not None:
            out.append(lo + 1)
        if lo is not None and hi is not None:
            out.append((lo + hi) / 2 if k == "number" else int((lo + hi) // 2))
        if spec.le is not None:
            out.append(spec.le)
        if lo is None and hi is None:
            out.append(1)
        return [v for v in out if (hi is None or v <= hi)]
    if k == "choice":
        return list(spec.choices)
    if k == "section":
        given = _base().get(dotted)
        if given is not None:
            return [given]
        keys = yaml_keys(spec.section).items()
        return [{n: _valid(s, f"{dotted}.{n}")[0] for n, (_, s) in keys if s.required and s.when is None}]
    return {
        "name": ["a-name_1.x"],
        "file": [INPUT],
        "files": [INPUT, [INPUT, INPUT], "*.dat"],
        "folder": ["out/here"],
        "crs": ["EPSG:32619", 32619],
        "lonlat": [[-71.3, 44.27], [359.0, -89.0]],
        "triples": [[[100.0, 0.0, 0.0]], [[-100.0, 50.0, -20.0], [100.0, 0.0, 0.0]]],
        "formats": [["csv"], ["csv", "gpx"], []],
        "auto_or_integer": ["auto", 1],
        "gaussians": [{"crs": "EPSG:4326", "components": [{"mean": [-71.3, 44.27], "sigma_m": [20, 10]}]}],
        "teams": [{"count": 2}, [{"name": "a"}, {}], None],
        "followers": [{"vehicle": "underwater", "min_depth_m": 8}, [{}], {}],
    }[k]


def _invalid(spec) -> list:
    """Values of a key both must reject: wrong types, limits crossed, unknown choices."""
    k = spec.kind
    if k in ("number", "integer"):
        out = ["x", True, [1]] + ([] if spec.nullable else [None])
        d = 1e-3
        if spec.gt is not None:
            out.append(spec.gt)
        if spec.ge is not None:
            out.append(spec.ge - (1 if k == "integer" else d))
        if spec.lt is not None:
            out.append(spec.lt)
        if spec.le is not None:
            out.append(spec.le + (1 if k == "integer" else d * max(1.0, spec.le)))
        if k == "integer":
            out.append((spec.ge or 0) + 1.5)
        return out
    return {
        "choice": ["no-such-choice", 5, None],
        "name": ["bad name", "-lead", 5, None],
        "file": [5, " ", None, [INPUT]],
        "files": [5, " ", [], [5], None],
        "folder": [5, " ", None],
        "crs": [True, [1], " ", None],
        "lonlat": ["x", [1], [1, 2, 3], [0, 95], [0, -95], [400, 0], [-181, 0], ["a", 0]],
        "triples": ["x", [], [[1, 2]], [["a", 0, 0]], [[2e4, 0, 0]], [1, 2, 3]],
        "formats": ["csv", ["nope"], [5]],
        "auto_or_integer": [0, "x", 1.5, True, "Auto"],
        "section": ["x", 5, [1], {"no_such_key": 1}],
        "gaussians": ["x", {}, {"components": []}, {"components": [{}]}, {"components": [{"mean": [0, 0]}]}],
        "teams": ["x", {"count": 0}, {"count": 65}, {}, [], [{"name": "bad name"}], [{"nope": 1}], [5]],
        "followers": ["x", 5, None, [], [5], [None], {"vehicle": "rov"}, [{"nope": 1}], {"max_speed_mps": 0}],
    }[k]


def _place(data: dict, dotted: str) -> tuple[dict, str, str]:
    """The mapping holding ``dotted`` (made when missing), its key, and the section's name."""
    head, _, tail = dotted.partition(".")
    if not tail:
        return data, head, ""
    if not isinstance(data.get(head), dict):
        data[head] = {}
    return data[head], tail, head


def _activate(data: dict, dotted: str, value, tmp_path: Path) -> dict:
    """``data`` with ``dotted`` set to ``value`` and what the key's declaration needs for it to
    be used: the other keys of its one-of group dropped, the sibling its ``when`` names set,
    the keys required under that condition given."""
    sec, k, where = _place(data, dotted)
    keys = yaml_keys(SECTIONS[where]) if where else yaml_keys(Mission)
    new = RENAMED.get(dotted, k)
    for group in (EXACTLY_ONE.get(where, ()), AT_MOST_ONE.get(where, ())):
        if k in group or new in group:
            for other in group:
                if other != k:
                    sec.pop(other, None)
    spec = keys[new][1] if new in keys else KEYS[dotted]
    if where and KEYS[where].when is not None:  # the section itself is used only under a condition
        _meet(data, data, KEYS[where].when, yaml_keys(Mission))
    if spec.when is not None:
        sibling, values = spec.when
        if values is None:
            _activate(data, f"{where}.{sibling}", _valid(keys[sibling][1], f"{where}.{sibling}")[0], tmp_path)
        else:
            _meet(data, sec, spec.when, keys)
    sec[k] = value
    _complete(sec, keys)
    return data


def _sibling(when: tuple, keys: dict) -> tuple[str, object]:
    """The declaration of the sibling a ``when`` names: in the same section, or (dotted) a key of
    another top-level section."""
    head, _, tail = when[0].partition(".")
    if tail:
        return tail, yaml_keys(SECTIONS[head])[tail][1]
    return head, keys[head][1]


def _holder(data: dict, sec: dict, when: tuple) -> dict:
    """The mapping that holds the sibling a ``when`` names (made when missing)."""
    head, _, tail = when[0].partition(".")
    return _place(data, when[0])[0] if tail else sec


def _meet(data: dict, sec: dict, when: tuple, keys: dict) -> None:
    """Set the sibling a ``when`` names to its first value, unless it holds already."""
    name, spec = _sibling(when, keys)
    holder = _holder(data, sec, when)
    if holder.get(name, spec.default) not in when[1]:
        holder[name] = when[1][0]


def _complete(sec: dict, keys: dict) -> None:
    """Give the keys required under a condition that holds in ``sec``."""
    for k, (_, s) in keys.items():
        if s.required and s.when is not None and "." not in s.when[0] and k not in sec:
            sibling, values = s.when
            if values is not None and sec.get(sibling, keys[sibling][1].default) in values:
                sec[k] = _valid(s, k)[0]


def _loader_accepts(data: dict, tmp_path: Path) -> bool:
    try:
        parse_mission(copy.deepcopy(data), tmp_path)
    except MissionError:
        return False
    return True


def _mutations(dotted: str, spec, tmp_path: Path) -> tuple[list, list]:
    """(strict, lenient) missions: for the strict ones both must agree; the lenient ones are the
    valid-looking values, which the loader may still reject by a rule over two keys (compared
    only where the loader accepts: the JSON Schema must never reject what the loader takes)."""
    strict, lenient = [], []
    for v in _valid(spec, dotted):
        m = _activate(_base(), dotted, v, tmp_path)
        (strict if spec.kind == "choice" else lenient).append((f"valid {v!r}", m))
    for v in _invalid(spec):
        if v is None and spec.nullable:
            continue
        strict.append((f"invalid {v!r}", _activate(_base(), dotted, v, tmp_path)))
    typo = _base()
    sec, k, _ = _place(typo, dotted)
    sec[k + "_typo"] = _valid(spec, dotted)[0]
    strict.append(("unknown key", typo))
    good = _activate(_base(), dotted, _valid(spec, dotted)[0], tmp_path)
    sec, k, where = _place(good, dotted)
    if spec.required:  # missing: both reject
        m = copy.deepcopy(good)
        del _place(m, dotted)[0][k]
        strict.append(("missing", m))
    if k in EXACTLY_ONE.get(where, ()):  # none of the group given
        m = copy.deepcopy(good)
        for other in EXACTLY_ONE[where]:
            _place(m, f"{where}.{other}")[0].pop(other, None)
        strict.append(("none of its group", m))
    for group in (EXACTLY_ONE.get(where, ()), AT_MOST_ONE.get(where, ())):
        others = [o for o in group if o != k]
        for o in others if k in group else ():  # two of the group given
            m = copy.deepcopy(good)
            _place(m, dotted)[0][o] = _valid(KEYS[f"{where}.{o}"], f"{where}.{o}")[0]
            strict.append((f"with {o}", m))
    if spec.when is not None:  # given where its condition does not hold
        sibling, values = spec.when
        m = copy.deepcopy(good)
        s = _place(m, dotted)[0]
        if values is None:
            s.pop(sibling, None)
        else:
            keys = yaml_keys(SECTIONS[where]) if where else yaml_keys(Mission)
            name, sib = _sibling(spec.when, keys)
            _holder(m, s, spec.when)[name] = next(c for c in sib.choices if c not in values)
            if spec.kind == "section":  # given empty, a section is not given: give it a key
                first, (_, fs) = next(iter(yaml_keys(spec.section).items()))
                s[k] = {first: _valid(fs, f"{dotted}.{first}")[0]}
        strict.append((f"without {spec.when}", m))
    if spec.needs is not None:  # without the section it needs
        m = copy.deepcopy(good)
        m.pop(spec.needs)
        strict.append((f"without {spec.needs}", m))
    return strict, lenient


@pytest.mark.parametrize("dotted", sorted(KEYS))
def test_json_schema_rejects_exactly_what_the_loader_rejects(dotted, tmp_path):
    (tmp_path / INPUT).write_bytes(b"placeholder")
    assert _loader_accepts(_base(), tmp_path) and VALIDATOR.is_valid(_base())
    strict, lenient = _mutations(dotted, KEYS[dotted], tmp_path)
    wrong = []
    for label, m in strict:
        loader, js = _loader_accepts(m, tmp_path), VALIDATOR.is_valid(m)
        if loader != js:
            verdict = {True: "accepts", False: "rejects"}
            wrong.append(f"{label}: loader {verdict[loader]}, JSON Schema {verdict[js]}: {m}")
    accepted = [(label, m) for label, m in lenient if _loader_accepts(m, tmp_path)]
    wrong += [
        f"{label}: JSON Schema rejects what the loader accepts: {m}"
        for label, m in accepted
        if not VALIDATOR.is_valid(m)
    ]
    assert lenient == [] or accepted, f"no valid value of {dotted} found"
    assert any(not _loader_accepts(m, tmp_path) for _, m in strict), "no mutation was rejected"
    assert wrong == []


def _property(dotted: str) -> dict:
    head, _, tail = dotted.partition(".")
    prop = SCHEMA["properties"][head]
    return prop["properties"][tail] if tail else prop


# --- the README's key table ---------------------------------------------------------------------


def _readme_key_table() -> dict[str, str]:
    """The README's mission key table: key -> its default cell (a row may name several keys)."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## The mission file", 1)[1].split("\n## ", 1)[0]
    out = {}
    rows = [r for r in section.splitlines() if r.startswith("| `")]
    assert rows, "no key table under 'The mission file'"
    for row in rows:
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", row)[1:-1]]
        keys = re.findall(r"`([^`]+)`", cells[0])
        defaults = [d.strip() for d in cells[2].split(",")] if len(keys) > 1 else [cells[2]]
        for i, k in enumerate(keys):
            assert k not in out, f"{k} is listed twice"
            out[k] = defaults[i] if len(defaults) == len(keys) else cells[2]
    return out


def test_readme_key_table_lists_exactly_the_mission_keys():
    table = _readme_key_table()
    keys = {k for k, _ in mission_keys()}
    assert sorted(keys - table.keys()) == [], "keys of the schema missing from the README's table"
    assert sorted(table.keys() - keys) == [], "keys in the README's table that the schema does not have"


def test_readme_key_table_gives_the_schema_defaults():
    table = _readme_key_table()
    for dotted, _ in mission_keys():
        prop = _property(dotted)
        cell = table[dotted]
        if "default" not in prop or not re.fullmatch(r"`[^`]*`", cell):
            continue
        assert yaml.safe_load(cell.strip("`")) == prop["default"], dotted


# --- random values of every key (hypothesis) ----------------------------------------------------

#: What the loader alone checks, which a JSON Schema cannot state (fm2plan.mission.json_schema's
#: docstring): the files' existence and the rules over two keys. Where the two disagree on a
#: random value, the loader rejects by one of these.
LOADER_ONLY = re.compile(
    r"file not found|no file matches|must be < flight\.|must be <= flight\.|must be <= max_components|"
    r"two UAVs of the shape|above the ceiling|major \(first\) must be >= minor|rtl returns to the launch|"
    r"team name .* is used twice|components\[\d+\]\.mean: (latitude|longitude) must be within|"
    r"entries, the shape has \d+ follower|vertical rates must be below max_speed_mps"
)


def _random_values(spec):
    numbers = st.one_of(
        st.integers(-(10**7), 10**7),
        st.floats(-1e7, 1e7, allow_nan=False, allow_infinity=False),
        st.sampled_from([b + d for b in spec.bounds.values() for d in (-1, -1e-3, 0, 1e-3, 1)] or [0]),
    )
    scalars = st.one_of(
        st.none(), st.booleans(), numbers, st.text(max_size=4), st.sampled_from(spec.choices or ["auto"])
    )
    return st.one_of(
        scalars,
        st.lists(numbers, max_size=4),
        st.lists(st.lists(numbers, min_size=3, max_size=3), max_size=2),
        st.dictionaries(st.sampled_from(["count", "at", "crs", "x"]), scalars, max_size=2),
        st.sampled_from(_valid(spec, "")) if spec.kind != "section" else st.just({}),
    )


def _integral_float(v) -> bool:
    """``v`` holds a float such as 1.0, which JSON Schema counts an integer and the loader not."""
    if isinstance(v, float):
        return v.is_integer()
    if isinstance(v, (list, tuple)):
        return any(map(_integral_float, v))
    if isinstance(v, dict):
        return any(map(_integral_float, v.values()))
    return False


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("inputs")
    (d / INPUT).write_bytes(b"placeholder")
    return d


@pytest.mark.parametrize("dotted", sorted(k for k in KEYS if "." in k))
def test_random_values_are_judged_alike(dotted, inputs):
    spec = KEYS[dotted]

    @settings(max_examples=40, deadline=None, derandomize=True)
    @given(value=_random_values(spec))
    def check(value):
        m = _activate(_base(), dotted, value, inputs)
        js = VALIDATOR.is_valid(m)
        try:
            parse_mission(copy.deepcopy(m), inputs)
        except MissionError as e:
            known = LOADER_ONLY.search(str(e)) or _integral_float(value)
            assert not js or known, f"JSON Schema accepts, loader: {e}: {m}"
        else:
            assert js, f"loader accepts, JSON Schema rejects: {m}"

    check()
