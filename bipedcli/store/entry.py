"""The :class:`Entry` dataclass (one library entry) and :class:`EntrySummary` (a listing row)."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bipedcli import ALGORITHM_VERSION
from bipedcli.errors import InputError, LibraryError
from bipedcli.store.canonical import entry_id, normalize

KINDS = ("gait", "run", "sweep", "poincare", "tune")
NAME_RE = re.compile(r"^[a-z0-9_-]+$")
ARRAY_NAME_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*(/[A-Za-z0-9_][A-Za-z0-9_.-]*)*$")
TAG_RE = re.compile(r"^[A-Za-z0-9_.:=/+-]+$")


@dataclass
class Entry:
    """One gait-library entry (a gait, a run, a sweep or a Poincaré analysis).

    Attributes
    ----------
    kind : str
        ``gait``, ``run``, ``sweep`` or ``poincare``.
    subkind : str
        E.g. ``walk``, ``stepdown``, ``slipsl`` for gaits; the controller name for runs
        (``[a-z0-9_-]+``).
    spec : dict
        Everything that changes the result (hashed into :attr:`id`); nothing else.
    status : str
        ``ok``, ``failed``, ``infeasible``, ``fell``, ... (``[a-z0-9_-]+``).
    metrics : dict
        Scalar results (numbers in SI units, strings, booleans).
    solver : dict
        Solver status and statistics (free-form JSON).
    tags : list of str
        Labels such as family tags (``family:walk-speed``).
    meta : dict
        Free-form JSON that is *not* part of the id (notes, wall time, command line).
    arrays : dict
        ``name -> (ndarray, unit)``; names may contain ``/`` (HDF5 groups, e.g.
        ``phases/0/x``); unit ``"1"`` for dimensionless quantities.
    versions : dict
        Extra or overriding software versions (e.g. ``{"ipopt": "3.14.19"}``); the others
        are filled in on write.
    algorithm_version : int
        Part of the id; :data:`bipedcli.ALGORITHM_VERSION` by default.
    id, created, host, schema_version : str or None
        Filled in by :meth:`bipedcli.store.Library.put` / on read.
    path : Path or None
        The file the entry was read from.
    layer : str or None
        ``"user"`` or ``"shipped"`` when read from a library.
    """

    kind: str
    subkind: str
    spec: dict[str, Any]
    status: str = "ok"
    metrics: dict[str, Any] = field(default_factory=dict)
    solver: dict[str, Any] = field(default_factory=dict)
    tags: list[str] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)
    arrays: dict[str, tuple[np.ndarray, str]] = field(default_factory=dict)
    versions: dict[str, str | None] = field(default_factory=dict)
    algorithm_version: int = ALGORITHM_VERSION
    id: str | None = None
    created: str | None = None
    host: str | None = None
    schema_version: str | None = None
    path: Path | None = None
    layer: str | None = None

    def compute_id(self) -> str:
        """The content-hash id implied by ``kind``, ``subkind``, ``spec``, ``algorithm_version``."""
        return entry_id(self.kind, self.subkind, self.spec, self.algorithm_version)

    def array(self, name: str) -> np.ndarray:
        """Return dataset ``name`` (e.g. ``"t"`` or ``"phases/0/x"``).

        Raises
        ------
        NotFoundError
            If the entry has no such dataset.
        """
        from bipedcli.errors import NotFoundError

        if name not in self.arrays:
            raise NotFoundError(
                f"entry {self.id or '?'} has no dataset {name!r}; it has "
                f"{', '.join(sorted(self.arrays)) or 'none'}"
            )
        return self.arrays[name][0]

    def unit(self, name: str) -> str:
        """Unit string of dataset ``name`` (``"1"`` if dimensionless)."""
        self.array(name)
        return self.arrays[name][1]

    def check(self) -> None:
        """Check the user-supplied fields; raise :class:`InputError` naming the bad one."""
        if self.kind not in KINDS:
            raise InputError(f"entry kind {self.kind!r} is not allowed; use one of {KINDS}")
        for label, value in (("subkind", self.subkind), ("status", self.status)):
            if not isinstance(value, str) or not NAME_RE.match(value):
                raise InputError(f"entry {label} {value!r} is not allowed; use [a-z0-9_-]+")
        if not isinstance(self.spec, dict):
            raise InputError(f"entry spec must be a dict, got {type(self.spec).__name__}")
        for tag in self.tags:
            if not isinstance(tag, str) or not TAG_RE.match(tag):
                raise InputError(f"tag {tag!r} is not allowed; use [A-Za-z0-9_.:=/+-]+")
        names = sorted(self.arrays)
        for i, name in enumerate(names):
            if not ARRAY_NAME_RE.match(name):
                raise InputError(
                    f"array name {name!r} is not allowed; use parts of [A-Za-z0-9_.-] "
                    "starting with a letter, digit or _, joined by /"
                )
            if i + 1 < len(names) and names[i + 1].startswith(name + "/"):
                raise InputError(f"array name {name!r} is both a dataset and a group")
            value = self.arrays[name]
            if not (isinstance(value, tuple) and len(value) == 2 and isinstance(value[1], str)
                    and value[1]):
                raise InputError(
                    f"array {name!r} must be given as (ndarray, unit) with a non-empty unit "
                    "string ('1' if dimensionless)"
                )
            arr = np.asarray(value[0])
            if arr.dtype.kind not in "biuf":
                raise InputError(
                    f"array {name!r} has dtype {arr.dtype}; use bool, integer or float arrays"
                )


@dataclass
class EntrySummary:
    """One row of :meth:`bipedcli.store.Library.list` (metadata only, no arrays).

    Attributes
    ----------
    id, kind, subkind, status, created, schema_version : str
        As in the entry.
    tags : list of str
    metrics : dict
    spec : dict
    layer : str
        ``"user"`` or ``"shipped"``.
    path : Path
        The entry file.
    """

    id: str
    kind: str
    subkind: str
    status: str
    created: str
    schema_version: str
    tags: list[str]
    metrics: dict[str, Any]
    spec: dict[str, Any]
    layer: str
    path: Path

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (``path`` as a string)."""
        return {
            "id": self.id, "kind": self.kind, "subkind": self.subkind, "status": self.status,
            "created": self.created, "schema_version": self.schema_version,
            "tags": list(self.tags), "metrics": dict(self.metrics), "spec": dict(self.spec),
            "layer": self.layer, "path": str(self.path),
        }

    @classmethod
    def from_doc(cls, doc: dict[str, Any], layer: str, path: Path) -> EntrySummary:
        """Build from an entry metadata document."""
        try:
            return cls(
                id=doc["id"], kind=doc["kind"], subkind=doc["subkind"], status=doc["status"],
                created=doc["created"], schema_version=doc["schema_version"],
                tags=list(doc.get("tags", [])), metrics=dict(doc.get("metrics", {})),
                spec=dict(doc.get("spec", {})), layer=layer, path=path,
            )
        except (KeyError, TypeError) as exc:
            raise LibraryError(f"entry file {path} has incomplete metadata ({exc})") from exc


def json_safe(value: Any) -> Any:
    """Free-form JSON value with numpy types converted and non-finite floats as ``None``."""
    import math

    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        return json_safe(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, (str, int, bool)) or value is None:
        return value
    if isinstance(value, Path):
        return str(value)
    raise InputError(f"value {value!r} of type {type(value).__name__} cannot be stored as JSON")


__all__ = ["Entry", "EntrySummary", "json_safe", "normalize"]
