"""Named, ordered migrations of entry metadata from older schema versions to the current one.

Each :class:`Migration` turns the metadata document of version ``source`` (a
``"MAJOR.MINOR"`` prefix) into one of version ``target``. They are applied on read, in list
order, until the document reaches :data:`bipedcli.store.schema.SCHEMA_VERSION`; the file on
disk is never rewritten (entries are immutable). Schema 1.0.0 is the first released version,
so :data:`MIGRATIONS` is empty; the tests exercise the mechanism with a fake ``0.9`` version.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from bipedcli.errors import LibraryError
from bipedcli.store.schema import SCHEMA_VERSION, parse_version


@dataclass(frozen=True)
class Migration:
    """One schema step.

    Attributes
    ----------
    name : str
        ``"SOURCE->TARGET"``, e.g. ``"0.9->1.0"``.
    func : callable
        ``func(doc) -> doc`` taking the old metadata dict and returning the new one (the
        returned dict's ``schema_version`` is set to ``TARGET.0`` by :func:`migrate`).
    """

    name: str
    func: Callable[[dict[str, Any]], dict[str, Any]]

    @property
    def source(self) -> tuple[int, int]:
        """``(major, minor)`` this migration reads."""
        a = self.name.split("->")[0]
        major, minor = a.split(".")
        return int(major), int(minor)

    @property
    def target(self) -> str:
        """Full version string this migration produces."""
        return self.name.split("->")[1] + ".0"


#: Ordered list of migrations (oldest first).
MIGRATIONS: list[Migration] = []


def migrate(doc: dict[str, Any], what: str) -> tuple[dict[str, Any], list[str]]:
    """Bring ``doc`` (major version < current) up to the current schema.

    Parameters
    ----------
    doc : dict
        Metadata document declaring an older ``schema_version``.
    what : str
        ``"entry ID"`` for messages.

    Returns
    -------
    doc : dict
        The migrated document.
    applied : list of str
        Names of the migrations applied, in order.

    Raises
    ------
    LibraryError
        When no migration path leads to the current version.
    """
    current = parse_version(SCHEMA_VERSION)
    applied: list[str] = []
    version = str(doc.get("schema_version"))
    while parse_version(version, what)[:2] < current[:2]:
        v = parse_version(version, what)
        step = next((m for m in MIGRATIONS if m.source == v[:2]), None)
        if step is None:
            raise LibraryError(
                f"{what} uses schema {version} and no migration to {SCHEMA_VERSION} exists"
            )
        doc = dict(step.func(dict(doc)))
        version = doc["schema_version"] = step.target
        applied.append(step.name)
    return doc, applied
