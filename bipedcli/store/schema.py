"""Schema versions, the JSON-Schema subset validator and the v1 schema documents.

Validation uses a small validator for the subset of JSON Schema the files in
``schemas/v1/`` use: ``type``, ``required``, ``properties``, ``enum``, ``pattern``,
``items``, ``additionalProperties``, ``propertyNames``, ``minimum``, ``minLength``.
"""

from __future__ import annotations

import json
import re
from functools import cache
from typing import Any

from bipedcli.errors import LibraryError
from bipedcli.store.paths import schemas_dir

#: Schema version written by this bipedcli (semantic version).
SCHEMA_VERSION = "1.0.0"
#: Highest major schema version this bipedcli reads.
SUPPORTED_MAJOR = 1

_VERSION_RE = re.compile(r"^(\d+)\.(\d+)\.(\d+)$")


def parse_version(text: str, what: str = "entry") -> tuple[int, int, int]:
    """Parse ``"MAJOR.MINOR.PATCH"``.

    Raises
    ------
    LibraryError
        If ``text`` is not a semantic version.
    """
    m = _VERSION_RE.match(str(text))
    if not m:
        raise LibraryError(f"{what} declares schema version {text!r}; expected MAJOR.MINOR.PATCH")
    return int(m.group(1)), int(m.group(2)), int(m.group(3))


def check_readable(version: str, what: str) -> tuple[int, int, int]:
    """Refuse a schema version whose major is newer than :data:`SUPPORTED_MAJOR`.

    Parameters
    ----------
    version : str
        Declared schema version.
    what : str
        ``"entry ID"`` or ``"library PATH"`` for the message.
    """
    v = parse_version(version, what)
    if v[0] > SUPPORTED_MAJOR:
        raise LibraryError(
            f"{what} uses schema {version}; this bipedcli reads up to {SUPPORTED_MAJOR}.x; "
            "upgrade bipedcli"
        )
    return v


@cache
def load_schema(name: str, major: int = SUPPORTED_MAJOR) -> dict[str, Any]:
    """Load ``schemas/v{major}/{name}`` (e.g. ``entry.schema.json``)."""
    path = schemas_dir() / f"v{major}" / name
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


_TYPES: dict[str, Any] = {
    "object": dict,
    "array": list,
    "string": str,
    "boolean": bool,
    "null": type(None),
}


def _is_type(value: Any, name: str) -> bool:
    if name == "integer":
        return isinstance(value, int) and not isinstance(value, bool)
    if name == "number":
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    return isinstance(value, _TYPES[name])


def validate(
    value: Any, schema: dict[str, Any], path: str = "$", *, allow_additional: bool = False
) -> list[str]:
    """Validate ``value`` against a JSON-Schema subset; return the list of problems.

    Parameters
    ----------
    value : Any
        Decoded JSON document.
    schema : dict
        Schema using the keywords listed in the module docstring.
    path : str
        JSON path of ``value`` used in messages.
    allow_additional : bool
        Ignore ``additionalProperties: false`` (reading a newer minor version).

    Returns
    -------
    list of str
        ``"<path>: <problem>"`` messages; empty when valid.
    """
    errs: list[str] = []
    types = schema.get("type")
    if types is not None:
        names = [types] if isinstance(types, str) else list(types)
        if not any(_is_type(value, t) for t in names):
            return [f"{path}: expected {' or '.join(names)}, got {type(value).__name__}"]
    if "enum" in schema and value not in schema["enum"]:
        errs.append(f"{path}: {value!r} is not one of {schema['enum']}")
    if isinstance(value, str):
        if "pattern" in schema and not re.search(schema["pattern"], value):
            errs.append(f"{path}: {value!r} does not match {schema['pattern']}")
        if len(value) < schema.get("minLength", 0):
            errs.append(f"{path}: shorter than {schema['minLength']} characters")
    if _is_type(value, "number") and "minimum" in schema and value < schema["minimum"]:
        errs.append(f"{path}: {value} is below the minimum {schema['minimum']}")
    if isinstance(value, list) and "items" in schema:
        for i, item in enumerate(value):
            errs += validate(item, schema["items"], f"{path}[{i}]",
                             allow_additional=allow_additional)
    if isinstance(value, dict):
        for key in schema.get("required", []):
            if key not in value:
                errs.append(f"{path}: missing required property {key!r}")
        props = schema.get("properties", {})
        extra = schema.get("additionalProperties", True)
        names_schema = schema.get("propertyNames")
        for key, item in value.items():
            sub = f"{path}.{key}"
            if names_schema is not None:
                errs += [e.replace(f"{sub}:", f"{path}: property name") for e in
                         validate(key, names_schema, sub)]
            if key in props:
                errs += validate(item, props[key], sub, allow_additional=allow_additional)
            elif extra is False:
                if not allow_additional:
                    errs.append(f"{path}: unexpected property {key!r}")
            elif isinstance(extra, dict):
                errs += validate(item, extra, sub, allow_additional=allow_additional)
    return errs


def validate_metadata(doc: dict[str, Any], *, newer_minor: bool = False) -> list[str]:
    """Validate an entry metadata document against ``schemas/v1/entry.schema.json``.

    Besides the JSON Schema, the per-kind ``required_datasets`` of ``kinds.json`` are checked.
    """
    errs = validate(doc, load_schema("entry.schema.json"), allow_additional=newer_minor)
    kinds = load_schema("kinds.json")["kinds"]
    rule = kinds.get(doc.get("kind"), {}) if isinstance(doc, dict) else {}
    if rule and doc.get("status") in rule.get("required_when_status", []):
        arrays = doc.get("arrays") if isinstance(doc.get("arrays"), dict) else {}
        for name in rule.get("required_datasets", []):
            if name not in arrays:
                errs.append(f"$.arrays: a {doc['kind']} entry with status "
                            f"{doc['status']!r} needs dataset {name!r}")
    return errs


def validate_library_root(doc: Any) -> list[str]:
    """Validate a ``bipedcli-library.json`` document against ``library.schema.json``."""
    return validate(doc, load_schema("library.schema.json"))
