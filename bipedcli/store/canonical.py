"""Canonical JSON and content-hash entry ids (the cache key of the gait library)."""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from pathlib import PurePath
from typing import Any

import numpy as np

from bipedcli import ALGORITHM_VERSION
from bipedcli.errors import InputError

#: Significant digits kept when floats are normalised for hashing.
FLOAT_DIGITS = 12


def normalize(value: Any, where: str = "spec") -> Any:
    """Return a JSON-ready copy of ``value`` with numbers normalised for hashing.

    Floats are rounded to 12 significant digits (``float(f"{x:.12g}")``), ``-0.0`` becomes
    ``0.0``, integral floats stay floats, numpy scalars/arrays become Python numbers/lists,
    tuples become lists, paths become strings. Non-finite floats and non-string keys are
    refused.

    Parameters
    ----------
    value : Any
        A spec (nested dicts, lists, numbers, strings, booleans, ``None``).
    where : str
        Location used in error messages.

    Raises
    ------
    InputError
        For NaN/inf, non-string dict keys or unsupported types.
    """
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise InputError(f"{where}: key {k!r} is not a string; spec keys must be strings")
            out[k] = normalize(v, f"{where}.{k}")
        return out
    if isinstance(value, (list, tuple)):
        return [normalize(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, np.ndarray):
        return normalize(value.tolist(), where)
    if isinstance(value, np.generic):
        return normalize(value.item(), where)
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise InputError(f"{where}: {value!r} is not finite; spec numbers must be finite")
        x = float(f"{value:.{FLOAT_DIGITS}g}")
        return 0.0 if x == 0.0 else x
    if isinstance(value, PurePath):
        return str(value)
    raise InputError(
        f"{where}: value of type {type(value).__name__} is not allowed; use dict, list, "
        "str, int, float, bool or None"
    )


def canonical_json(value: Any) -> str:
    """Canonical JSON text: normalised values, sorted keys, no whitespace.

    Parameters
    ----------
    value : Any
        Any value accepted by :func:`normalize`.
    """
    return json.dumps(
        normalize(value), sort_keys=True, separators=(",", ":"), ensure_ascii=False,
        allow_nan=False,
    )


def entry_id(
    kind: str, subkind: str, spec: Mapping[str, Any], algorithm_version: int = ALGORITHM_VERSION
) -> str:
    """Content-hash id of an entry: sha256 hex of the canonical JSON of its key.

    The key is ``{"kind", "subkind", "spec", "algorithm_version"}``. Only what changes the
    result belongs in ``spec`` (no verbosity, worker counts, output paths): that is the
    caller's job.

    Parameters
    ----------
    kind, subkind : str
        Entry kind (``gait``, ``run``, ``sweep``, ``poincare``) and subkind (``walk`` ...).
    spec : mapping
        The problem specification.
    algorithm_version : int
        :data:`bipedcli.ALGORITHM_VERSION` unless reproducing an old key.

    Returns
    -------
    str
        64 lowercase hex digits.
    """
    key = {
        "kind": kind,
        "subkind": subkind,
        "spec": spec,
        "algorithm_version": int(algorithm_version),
    }
    return hashlib.sha256(canonical_json(key).encode("utf-8")).hexdigest()
