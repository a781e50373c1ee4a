"""``--name NAME`` for every command that writes an entry: the option and its one check.

The name is given exactly as ``bipedcli library tag ID NAME`` gives it
(:meth:`bipedcli.store.Library.name_entry`), once the entry is stored or found cached. It is
checked before anything is computed: a malformed name, or one that already names another
entry (a reference name included), exits with code 2 and leaves the library unchanged.

A command wraps its library with :func:`naming_library`; the wrapper is the library for every
read and write, except that the command's own ``get_or_compute`` (the first one of the
command's kind and subkind, not one nested inside another's computation) checks the name
against the entry id it is about to produce before computing and names the entry after.
The name is not part of the entry (its id is the same with or without ``--name``), so
``--print-spec`` leaves it out; a spec file may still set ``name``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Annotated, Any

import typer

from bipedcli.errors import InputError
from bipedcli.store import Entry, Library, entry_id
from bipedcli.store.library import check_name, name_taken

#: The shared ``--name`` option of the commands that write an entry.
NameOption = Annotated[str | None, typer.Option(
    "--name", metavar="NAME", show_default=False,
    help="Also name the entry (as 'bipedcli library tag ID NAME'): the name then works "
    "wherever an id does. A name of another entry is refused before anything runs.")]


class NamingLibrary:
    """A library that names the entry of one command (``kind``/``subkind``) ``name``.

    Every attribute but :meth:`get_or_compute` and :meth:`check_key` is the wrapped
    library's, so core functions use it as the library itself.

    Parameters
    ----------
    library : Library
        The library of the command.
    name : str
        A valid name (see :func:`bipedcli.store.library.check_name`).
    holder : str or None
        Id of the entry the name names now, if any.
    kind : str
        Kind of the entry the command writes (``gait``, ``run``, ``sweep`` ...).
    subkind : str, optional
        Its subkind, if the command fixes it.
    """

    def __init__(self, library: Library, name: str, holder: str | None, kind: str,
                 subkind: str | None) -> None:
        self._library = library
        self._name = name
        self._holder = holder
        self._target = (kind, subkind)
        self._depth = 0
        self._done = False

    def __getattr__(self, attr: str) -> Any:
        return getattr(self._library, attr)

    def _is_target(self, kind: str, subkind: str) -> bool:
        want_kind, want_sub = self._target
        return (not self._done and self._depth == 0 and kind == want_kind
                and want_sub in (None, subkind))

    def check_key(self, kind: str, subkind: str, spec: Mapping[str, Any]) -> None:
        """Refuse the name if it names an entry other than the one of this key.

        Raises
        ------
        InputError
            ``name 'x' already names entry <id>; choose another``.
        """
        if self._holder is not None and self._holder != entry_id(kind, subkind, spec):
            raise InputError(name_taken(self._name, self._holder))

    def get_or_compute(self, kind: str, subkind: str, spec: Mapping[str, Any],
                       compute: Callable[[], Entry], force: bool = False,
                       **kwargs: Any) -> tuple[Entry, bool]:
        """:meth:`Library.get_or_compute`; the command's own entry is checked, then named."""
        target = self._is_target(kind, subkind)
        if target:
            self.check_key(kind, subkind, spec)
        self._depth += 1
        try:
            entry, hit = self._library.get_or_compute(kind, subkind, spec, compute, force,
                                                      **kwargs)
        finally:
            self._depth -= 1
        if target:
            self._done = True
            entry.tags = self._library.name_entry(entry.id, self._name).tags
        return entry, hit


def naming_library(library: Library, name: str | None, kind: str,
                   subkind: str | None = None) -> Any:
    """``library`` itself without a name, else a :class:`NamingLibrary` after the checks.

    Parameters
    ----------
    library : Library
        The command's library.
    name : str or None
        The ``--name`` value.
    kind, subkind : str
        What the command writes (``subkind`` ``None``: any).

    Raises
    ------
    InputError
        The name is malformed, or names an entry of another kind or subkind (an entry of the
        same kind and subkind may be the one this command finds again: that is checked by
        id before its computation).
    """
    if name is None:
        return library
    name = check_name(name)
    holder = library.name_holder(name)
    if holder is not None and (holder.kind != kind or subkind not in (None, holder.subkind)):
        raise InputError(name_taken(name, holder.id))
    return NamingLibrary(library, name, None if holder is None else holder.id, kind, subkind)


def check_name_key(library: Any, kind: str, subkind: str, spec: Mapping[str, Any]) -> None:
    """Check the ``--name`` of a :func:`naming_library` against a key known early.

    For a command that computes something (a timing run) before its own ``get_or_compute``;
    nothing to check for a library without a name.
    """
    if isinstance(library, NamingLibrary):
        library.check_key(kind, subkind, spec)


def refuse_name(name: str | None, why: str) -> None:
    """Refuse ``--name`` where a command writes several entries (``why``: which option).

    Raises
    ------
    InputError
        ``name`` is given.
    """
    if name is not None:
        raise InputError(f"--name {name!r} names one entry; {why} stores several (name them "
                         "with 'bipedcli library tag ID NAME')")
