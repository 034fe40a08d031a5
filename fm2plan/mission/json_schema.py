"""The JSON Schema (draft 2020-12) of the mission file, generated from the one schema.

Every property, limit, choice, default and description comes from the keys' declarations in
:mod:`fm2plan.mission.schema` (:func:`~fm2plan.mission.schema.key` and the tables
:data:`~fm2plan.mission.schema.EXACTLY_ONE`, :data:`~fm2plan.mission.schema.AT_MOST_ONE` and
:data:`~fm2plan.mission.schema.RENAMED`): a key declared there appears here with no more code.
An editor with the YAML language server completes and checks a mission file with it.

What the JSON Schema cannot say is checked by the loader alone: that files exist, the rules
that compare two values (``flight.min_agl_m < flight.height_agl_m``,
``probability.components <= max_components``, a Gaussian's major sigma >= its minor, the
formation's separation and ceiling, distinct team names, ``landing.return: rtl`` without another
``landing.at``), the camera given twice (``sensor.kind: camera`` with ``coverage.sensor``), the
longitude/latitude ranges of a Gaussian's mean in EPSG:4326, and a surface leader's rules (its
``formation.followers`` one entry or one per follower of the shape, each with vertical rates
below its speed; a sea level and, below underwater followers, a DEM; no teams, sorties or
``landing.at``). JSON Schema counts a float such as ``1.0`` an integer; the loader asks for ``1``.

Standard library only.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
from dataclasses import MISSING
from pathlib import Path
from typing import Any

from fm2plan.mission.schema import (
    AT_MOST_ONE,
    EMPTY_IS_ABSENT,
    EXACTLY_ONE,
    LAT_RANGE,
    LON_RANGE,
    NAME_PATTERN,
    RENAMED,
    Key,
    Mission,
    ProbabilityConfig,
    yaml_keys,
)

__all__ = ["DRAFT", "mission_json_schema", "mission_keys", "schema_text"]

DRAFT = "https://json-schema.org/draft/2020-12/schema"
_TEXT = {"type": "string", "pattern": r"\S"}  # a non-blank string


def mission_json_schema() -> dict:
    """The JSON Schema of a mission file, as a dict."""
    out = {
        "$schema": DRAFT,
        "title": "fm2plan mission",
        "description": "A mission file of fm2plan (YAML): `fm2plan validate MISSION` checks it in full.",
    }
    out.update(_object(Mission, ""))
    out["type"] = "object"  # the mission itself is never null
    needs = []
    for name, (_, spec) in yaml_keys(Mission).items():
        if spec.needs is not None:
            needs.append(_needs(name, spec.needs))
        if spec.kind == "section":
            needs += [
                _needs(f"{name}.{k}", s.needs) for k, (_, s) in yaml_keys(spec.section).items() if s.needs
            ]
    if needs:
        out["allOf"] = out.get("allOf", []) + needs
    out["allOf"] = out.get("allOf", []) + _cross_section_rules()
    return out


def schema_text() -> str:
    """The JSON Schema as indented JSON text (what ``fm2plan schema`` prints)."""
    return json.dumps(mission_json_schema(), indent=2, ensure_ascii=False) + "\n"


def mission_keys() -> list[tuple[str, Key]]:
    """The keys of the mission file, as the README's key table lists them: the top-level keys
    that are not sections (``name``, ``seed``, ``teams``), and each section's keys
    (``terrain.dem``, ..., the old names of :data:`~fm2plan.mission.schema.RENAMED` too), each
    with its declaration; in declaration order."""
    out = []
    for name, (_, spec) in yaml_keys(Mission).items():
        if spec.kind != "section":
            out.append((name, spec))
            continue
        for k, (_, sub) in yaml_keys(spec.section).items():
            out.append((f"{name}.{k}", sub))
        for dotted, new in RENAMED.items():
            where, _, old = dotted.rpartition(".")
            if where == name:
                out.append((dotted, _renamed_key(yaml_keys(spec.section)[new][1], new)))
    return out


def _renamed_key(spec: Key, new: str) -> Key:
    doc = f"old name of {new} (still read, with a warning)"
    return dataclasses.replace(spec, doc=doc, default=MISSING, default_doc=None)


def _object(cls: type, where: str) -> dict:
    """The schema of a section's mapping (null is an empty section)."""
    keys = yaml_keys(cls)
    props = {k: _property(spec, _join(where, k)) for k, (_, spec) in keys.items()}
    for dotted, new in RENAMED.items():
        w, _, old = dotted.rpartition(".")
        if w == where and new in keys:
            props[old] = dict(_property(_renamed_key(keys[new][1], new), dotted), deprecated=True)
    required = [k for k, (_, s) in keys.items() if s.required and s.when is None]
    # null is an empty mapping: no section where that needs a key
    empty_ok = where and (not required or cls in EMPTY_IS_ABSENT)
    out: dict[str, Any] = {
        "type": ["object", "null"] if empty_ok else "object",
        "properties": props,
        "additionalProperties": False,
    }
    rules = []
    if required and cls in EMPTY_IS_ABSENT:
        rules.append({"if": {"minProperties": 1}, "then": {"required": required}})
    elif required:
        out["required"] = required
    one = EXACTLY_ONE.get(where)
    if one:
        rules.append({"oneOf": [{"required": [k]} for k in one]})
    most = AT_MOST_ONE.get(where)
    if most:
        pairs = [{"required": [a, b]} for a, b in itertools.combinations(most, 2)]
        rules.append({"not": {"type": "object", "anyOf": pairs}})
    dependent, conditional = {}, {}
    for k, (_, s) in keys.items():
        if s.when is not None and "." in s.when[0]:
            continue  # a key of another section: a rule at the root (_cross_section_rules)
        if s.when is not None and s.when[1] is None:
            dependent[k] = [s.when[0]]
        elif s.when is not None:
            conditional.setdefault(s.when, []).append(k)
    for (sibling, values), used in conditional.items():  # used only when sibling is one of values
        cond: dict[str, Any] = {"properties": {sibling: {"enum": list(values)}}}
        if keys[sibling][1].default not in values:
            cond["required"] = [sibling]
        rule = {"if": cond, "else": {"properties": dict.fromkeys(used, False)}}
        needed = [k for k in used if keys[k][1].required]
        if needed:
            rule["then"] = {"required": needed}
        rules.append(rule)
    if dependent:
        out["dependentRequired"] = dependent
    if rules:
        out["allOf"] = rules
    return out


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _property(spec: Key, path: str) -> dict:
    out = {"description": _description(spec)}
    out.update(_value(spec, path))
    d = spec.default
    if spec.default_doc is None and d is not MISSING and (d is not None or spec.nullable):
        if spec.kind != "section":
            out["default"] = _json(d)
    return out


def _description(spec: Key) -> str:
    text = spec.doc[:1].upper() + spec.doc[1:]
    if spec.unit:
        text += f" [{spec.unit}]"
    if spec.default_doc is not None:
        text += f". Default: {spec.default_doc}"
    return text + "."


def _json(v: Any) -> Any:
    if isinstance(v, (tuple, list)):
        return [_json(x) for x in v]
    if isinstance(v, Path):
        return str(v)
    return v


def _number(spec: Key, kind: str = "number") -> dict:
    out: dict[str, Any] = {"type": kind}
    names = {"gt": "exclusiveMinimum", "ge": "minimum", "lt": "exclusiveMaximum", "le": "maximum"}
    for k, v in spec.bounds.items():
        out[names[k]] = v
    return out


def _nullable(fragment: dict, spec: Key) -> dict:
    if not spec.nullable:
        return fragment
    if "type" in fragment and isinstance(fragment["type"], str):
        return dict(fragment, type=[fragment["type"], "null"])
    return {"anyOf": [fragment, {"type": "null"}]}


def _value(spec: Key, path: str) -> dict:
    """The JSON Schema of a key's value, by its kind (:data:`fm2plan.mission.schema.KINDS`)."""
    kind = spec.kind
    if kind == "number":
        out = _number(spec)
    elif kind == "integer":
        out = _number(spec, "integer")
    elif kind == "choice":
        out = {"type": "string", "enum": list(spec.choices)}
    elif kind == "name":
        out = {"type": "string", "pattern": NAME_PATTERN}
    elif kind in ("file", "folder"):
        out = dict(_TEXT)
    elif kind == "files":
        out = {"anyOf": [_TEXT, {"type": "array", "minItems": 1, "items": _TEXT}]}
    elif kind == "crs":
        out = {"anyOf": [_TEXT, {"type": "integer"}]}
    elif kind == "lonlat":
        lon = {"type": "number", "minimum": LON_RANGE[0], "maximum": LON_RANGE[1]}
        lat = {"type": "number", "minimum": LAT_RANGE[0], "maximum": LAT_RANGE[1]}
        out = {"type": "array", "prefixItems": [lon, lat], "minItems": 2, "maxItems": 2}
    elif kind == "pair":
        out = {"type": "array", "items": _number(spec), "minItems": 2, "maxItems": 2}
    elif kind == "triples":
        triple = {"type": "array", "items": _number(spec), "minItems": 3, "maxItems": 3}
        out = {"type": "array", "items": triple, "minItems": 1}
    elif kind == "formats":
        out = {"type": "array", "items": {"type": "string", "enum": list(spec.choices)}}
    elif kind == "auto_or_integer":
        out = {"anyOf": [{"const": "auto"}, _number(spec, "integer")]}
    elif kind == "section":
        out = _object(spec.section, path)
    elif kind == "gaussians":
        crs = {"description": "CRS of the means.", **_value(Key(doc="", kind="crs"), f"{path}.crs")}
        crs["default"] = ProbabilityConfig.gaussians_crs
        item = _object(spec.section, f"{path}.components[]")
        item["type"] = "object"
        components = {"type": "array", "minItems": 1, "items": item}
        out = {
            "type": "object",
            "properties": {"crs": crs, "components": components},
            "required": ["components"],
            "additionalProperties": False,
        }
    elif kind == "teams":
        count = {"type": "object", "properties": {"count": _number(spec, "integer")}}
        count.update(required=["count"], additionalProperties=False)
        listed = {
            "type": "array",
            "minItems": 1,
            "maxItems": int(spec.le),
            "items": _object(spec.section, f"{path}[]"),
        }
        out = {"anyOf": [count, listed, {"type": "null"}]}
    elif kind == "followers":
        item = _object(spec.section, f"{path}[]")
        item["type"] = "object"
        out = {"anyOf": [item, {"type": "array", "minItems": 1, "items": item}]}
    else:
        raise ValueError(f"no JSON Schema for key kind {kind!r}")
    return _nullable(out, spec)


def _cross_keys(cls: type, path: tuple[str, ...] = ()) -> list[tuple[tuple[str, ...], Key]]:
    """The keys whose ``when`` names a key of another section (``"flight.vehicle"``), with their
    place in the mission: a tuple of keys, ``"[]"`` standing for the items of ``teams``."""
    out = []
    for k, (_, s) in yaml_keys(cls).items():
        p = (*path, k)
        if s.when is not None and "." in s.when[0]:
            out.append((p, s))
        if s.kind == "section":
            out += _cross_keys(s.section, p)
        elif s.kind == "teams":
            out += _cross_keys(s.section, (*p, "[]"))
    return out


def _cross_section_rules() -> list[dict]:
    """A key used only when a key of another section is one of some values (``formation.followers``
    and the ``surface`` section with ``flight.vehicle: surface``): else it is not given (a section:
    given empty, as the loader reads it)."""
    groups: dict[tuple, list[tuple[tuple[str, ...], Key]]] = {}
    for p, s in _cross_keys(Mission):
        groups.setdefault((s.when[0], tuple(s.when[1])), []).append((p, s))
    rules = []
    for (sibling, values), found in groups.items():
        head, _, tail = sibling.partition(".")
        default = yaml_keys(yaml_keys(Mission)[head][1].section)[tail][1].default
        given = {"type": "object", "properties": {tail: {"not": {"enum": list(values)}}}}
        if default in values:  # the condition fails only where the sibling is given otherwise
            given["required"] = [tail]
            cond = {"not": {"properties": {head: given}, "required": [head]}}
        else:
            cond = {"properties": {head: {"type": "object", "properties": {tail: {"enum": list(values)}}}}}
            cond["properties"][head]["required"] = [tail]
            cond["required"] = [head]
        forbidden: dict[str, Any] = {}
        for p, s in found:
            empty = {"type": ["object", "null"], "maxProperties": 0} if s.kind == "section" else False
            _merge(forbidden, _at(p, empty))
        rules.append({"if": cond, "else": forbidden})
    return rules


def _at(path: tuple[str, ...], fragment: Any) -> dict:
    """``fragment`` as the schema of the value at ``path`` (``"[]"``: every item of an array)."""
    for k in reversed(path):
        fragment = {"items": fragment} if k == "[]" else {"properties": {k: fragment}}
    return fragment


def _merge(into: dict, other: dict) -> None:
    for k, v in other.items():
        if isinstance(v, dict) and isinstance(into.get(k), dict):
            _merge(into[k], v)
        else:
            into[k] = v


def _needs(dotted: str, needed: str) -> dict:
    """``dotted`` given (a section: not empty) needs the top-level section ``needed``, not empty."""
    head, _, tail = dotted.partition(".")
    given: dict[str, Any] = (
        {"type": "object", "required": [tail]} if tail else {"type": "object", "minProperties": 1}
    )
    return {
        "if": {"properties": {head: given}, "required": [head]},
        "then": {"properties": {needed: {"type": "object", "minProperties": 1}}, "required": [needed]},
    }
