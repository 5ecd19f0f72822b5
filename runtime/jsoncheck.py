"""A small validator for the subset of JSON Schema that ``bundle.json``'s schema uses.

The runtime's base install has no ``jsonschema``; this checks the same schema
(``wheelintent.runtime.schema.BUNDLE_SCHEMA``) and refuses a schema keyword it does not
implement, so that it can never silently skip a rule. The test suite checks that it
agrees with ``jsonschema`` on valid and broken bundles.
"""

from __future__ import annotations

import json
import math
import re
from typing import Any

#: Keywords this validator implements; anything else in a schema is an error.
SUPPORTED = frozenset(
    {
        "$schema",
        "$id",
        "title",
        "description",
        "type",
        "required",
        "properties",
        "additionalProperties",
        "enum",
        "const",
        "items",
        "minItems",
        "maxItems",
        "minimum",
        "maximum",
        "exclusiveMinimum",
        "exclusiveMaximum",
        "pattern",
        "minLength",
        "allOf",
        "if",
        "then",
    }
)

_TYPES = {
    "object": lambda v: isinstance(v, dict),
    "array": lambda v: isinstance(v, list),
    "string": lambda v: isinstance(v, str),
    "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "number": lambda v: (
        isinstance(v, int) and not isinstance(v, bool) or isinstance(v, float) and math.isfinite(v)
    ),
    "boolean": lambda v: isinstance(v, bool),
    "null": lambda v: v is None,
}


class StrictJSONError(ValueError):
    """JSON text that holds a NaN, an infinity or a number that overflows to one."""


def _no_constant(name: str) -> Any:
    raise StrictJSONError(f"{name} is not a number JSON allows (NaN and infinities are refused)")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise StrictJSONError(f"{text} overflows to an infinity")
    return value


def loads_strict(text: str | bytes) -> Any:
    """``json.loads`` that refuses NaN, Infinity, -Infinity and overflowing numbers (StrictJSONError)."""
    return json.loads(text, parse_constant=_no_constant, parse_float=_finite_float)


def _where(path: str) -> str:
    return path or "(top level)"


def check(value: Any, schema: dict, path: str = "") -> list[str]:
    """Every violation of ``schema`` by ``value``, each as ``"path: problem"`` (empty = valid)."""
    unknown = set(schema) - SUPPORTED
    if unknown:
        raise ValueError(f"schema at {_where(path)} uses unsupported keyword(s): {sorted(unknown)}")
    errors: list[str] = []
    where = _where(path)
    if "type" in schema:
        types = schema["type"] if isinstance(schema["type"], list) else [schema["type"]]
        if not any(_TYPES[t](value) for t in types):
            if isinstance(value, float) and not math.isfinite(value):
                return [
                    f"{where}: {value!r} is not a finite number (NaN and infinities are refused)"
                ]
            return [f"{where}: {value!r:.60} is not of type {' or '.join(types)}"]
    if "const" in schema and value != schema["const"]:
        errors.append(f"{where}: {value!r:.60} is not {schema['const']!r}")
    if "enum" in schema and value not in schema["enum"]:
        errors.append(f"{where}: {value!r:.60} is not one of {schema['enum']}")
    if isinstance(value, str):
        if "minLength" in schema and len(value) < schema["minLength"]:
            errors.append(f"{where}: string is shorter than {schema['minLength']}")
        if "pattern" in schema and not re.search(schema["pattern"], value):
            errors.append(f"{where}: {value!r:.60} does not match {schema['pattern']!r}")
    if _TYPES["number"](value):
        if "minimum" in schema and value < schema["minimum"]:
            errors.append(f"{where}: {value} is less than {schema['minimum']}")
        if "maximum" in schema and value > schema["maximum"]:
            errors.append(f"{where}: {value} is greater than {schema['maximum']}")
        if "exclusiveMinimum" in schema and value <= schema["exclusiveMinimum"]:
            errors.append(f"{where}: {value} is not greater than {schema['exclusiveMinimum']}")
        if "exclusiveMaximum" in schema and value >= schema["exclusiveMaximum"]:
            errors.append(f"{where}: {value} is not less than {schema['exclusiveMaximum']}")
    if isinstance(value, list):
        if "minItems" in schema and len(value) < schema["minItems"]:
            errors.append(f"{where}: has {len(value)} item(s), needs at least {schema['minItems']}")
        if "maxItems" in schema and len(value) > schema["maxItems"]:
            errors.append(
                f"{where}: has {len(value)} item(s), at most {schema['maxItems']} allowed"
            )
        if "items" in schema:
            for i, item in enumerate(value):
                errors += check(item, schema["items"], f"{path}[{i}]")
    if isinstance(value, dict):
        for key in schema.get("required", []):
            if key not in value:
                errors.append(f"{where}: missing required field {key!r}")
        props = schema.get("properties", {})
        extra = schema.get("additionalProperties", True)
        for key, item in value.items():
            sub = f"{path}.{key}" if path else key
            if key in props:
                errors += check(item, props[key], sub)
            elif extra is False:
                errors.append(f"{where}: unknown field {key!r}")
            elif isinstance(extra, dict):
                errors += check(item, extra, sub)
    for sub_schema in schema.get("allOf", []):
        errors += check(value, sub_schema, path)
    if "if" in schema and not check(value, schema["if"], path) and "then" in schema:
        errors += check(value, schema["then"], path)
    return errors
