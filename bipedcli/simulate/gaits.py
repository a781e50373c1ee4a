"""Stored gaits by name: reference names, id prefixes, and a gait's stepping-down gait.

Every run type (the 5-link walker, the templates, task-fl, the robot on VSLIP-SL, vs-ba) looks
its gait up here, so none of them imports another's module to do it.
"""

from __future__ import annotations

from bipedcli.errors import InputError
from bipedcli.store import Entry, Library

#: Length of a full entry id (hex SHA-256) and its digits.
FULL_ID_LENGTH = 64
HEX = frozenset("0123456789abcdef")


def find_gait(library: Library, name: str) -> Entry:
    """A gait by id prefix or reference name (tag ``reference:<name>``).

    Several entries with the same reference tag (user and shipped library): the ``ok`` one
    of the user library wins, the newest if there are several. A full id is read directly
    (no listing: a sweep's runs name their gait by id, see
    :func:`bipedcli.simulate.runs.pin_gaits`).
    """
    if len(name) == FULL_ID_LENGTH and all(c in HEX for c in name):
        entry = library.get(name)
        if entry.kind != "gait":
            raise InputError(f"entry {entry.id[:12]} is a {entry.kind}, not a gait")
        return entry
    hits = library.list(kind="gait", tag=f"reference:{name}")
    if hits:
        # prefer ok entries, then the user library over the shipped one, then the newest
        hits.sort(key=lambda h: (h.status != "ok", h.layer != "user", h.created), reverse=False)
        best = [h for h in hits if (h.status, h.layer) == (hits[0].status, hits[0].layer)]
        return library.get(max(best, key=lambda h: h.created).id)
    # an id prefix, or a name whose tag only another layer's copy carries, or an unknown
    # name (the error lists the names and any unreadable entry file that may hold it)
    entry = library.get(name.lower() if all(c in HEX for c in name.lower())
                        else name)
    if entry.kind != "gait":
        raise InputError(f"entry {entry.id[:12]} is a {entry.kind}, not a gait")
    return entry


def find_stepdown(library: Library, walk: Entry) -> Entry | None:
    """The stored ``ok`` stepping-down gait continuing ``walk`` (None if there is none)."""
    for s in library.list(kind="gait", subkind="stepdown", status="ok"):
        if s.spec.get("from") == walk.id:
            return library.get(s.id)
    return None


__all__ = ["find_gait", "find_stepdown"]
