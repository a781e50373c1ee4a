"""The layered gait library: the user library (read/write) over the shipped one (read-only)."""

from __future__ import annotations

import contextlib
import math
import re
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bipedcli import ALGORITHM_VERSION, notices
from bipedcli.errors import InputError, LibraryError, NotFoundError, NotStoredError
from bipedcli.store.canonical import entry_id, normalize
from bipedcli.store.entry import Entry, EntrySummary
from bipedcli.store.h5io import check_file, read_metadata
from bipedcli.store.layer import LibraryLayer
from bipedcli.store.paths import (
    OUTCOMES_DIR,
    STALE_OUTCOME_TMP_S,
    TMP_PREFIX,
    shipped_library_path,
    user_library_path,
)
from bipedcli.store.verify import VerifyReport

#: Shortest id prefix accepted (like git).
MIN_PREFIX = 4


@dataclass
class GcReport:
    """Result of :meth:`Library.gc`.

    Attributes
    ----------
    removed_temp : list of Path
        Stale temporary files deleted.
    bad_files : list of tuple
        ``(path, problem)`` of entry files that cannot be read (left in place; remove them
        with ``library rm``).
    entries : int
        Number of readable entries in the user library after gc.
    removed_outcomes : int
        Outcome records deleted (``outcomes=True``).
    """

    removed_temp: list[Path] = field(default_factory=list)
    bad_files: list[tuple[Path, str]] = field(default_factory=list)
    entries: int = 0
    removed_outcomes: int = 0


_WARNED: set[Path] = set()


def warn_unreadable(path: Path, problem: str) -> None:
    """Warn once per process on stderr that an unreadable entry file is skipped."""
    if path in _WARNED:
        return
    _WARNED.add(path)
    notices.warn(f"skipped unreadable entry {path}: {problem.replace(f'entry file {path} ', '')}")


def _same_folder(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve()
    except OSError:
        return False


#: Tag prefix of the shipped reference gaits; ``reference:<name>`` makes ``<name>`` an id.
REFERENCE_TAG = "reference:"
#: Tag prefix of a user's own name for an entry (``bipedcli library tag ID NAME``).
NAME_TAG = "name:"
#: Tags that name an entry; a name resolves like an id wherever an id is accepted.
NAMING_TAGS = (REFERENCE_TAG, NAME_TAG)
#: A name: lower-case letters, digits, ``.``, ``_``, ``-``; not all hex (that reads as an id).
NAME_RE = re.compile(r"^[a-z0-9][a-z0-9._-]{0,63}$")


def check_name(name: str) -> str:
    """``name`` stripped, if it is allowed as an entry name.

    Raises
    ------
    InputError
        A malformed name or one that reads as an id prefix (only hex digits).
    """
    name = name.strip()
    if not NAME_RE.match(name) or all(c in "0123456789abcdef" for c in name):
        raise InputError(f"name {name!r} is not allowed: use 1-64 lower-case letters, "
                         "digits, '.', '_' or '-', starting with a letter or digit and not "
                         "only hex digits (that reads as an id)")
    return name


def name_taken(name: str, holder: str) -> str:
    """The one-line error for a name that already names entry ``holder`` (an id)."""
    return f"name {name!r} already names entry {holder[:12]}; choose another"


class Library:
    """The gait library seen by a command: user layer plus shipped reference layer.

    Reads see both layers (the user layer wins for an id present in both); writes go to the
    user layer only. Build it with :func:`open_library`.

    Parameters
    ----------
    user : LibraryLayer
        The writable user library.
    shipped : LibraryLayer or None
        The read-only reference library (``None`` if absent or the same folder as ``user``).
    compute : bool
        False: :meth:`get_or_compute` only reads (see :meth:`cached_only`).
    """

    def __init__(self, user: LibraryLayer, shipped: LibraryLayer | None, *,
                 compute: bool = True) -> None:
        self.user = user
        self.shipped = shipped
        self.compute = compute
        #: ``(path, problem)`` of unreadable entries met by the last :meth:`list`.
        self.bad_files: list[tuple[Path, str]] = []

    @property
    def layers(self) -> list[LibraryLayer]:
        """Layers in lookup order."""
        return [self.user] + ([self.shipped] if self.shipped is not None else [])

    @property
    def path(self) -> Path:
        """User library folder."""
        return self.user.root

    # -- ids ------------------------------------------------------------------------------
    def resolve(self, prefix: str) -> tuple[str, LibraryLayer]:
        """Full id and layer for an id, a unique id prefix (at least 4 hex digits) or a name.

        A name is a reference gait's name (``ch6-ba``, ``ch6-ba-stepdown``): the entry tagged
        ``reference:<name>``, looked up layer by layer (the user library first).

        Raises
        ------
        InputError
            Prefix too short or ambiguous (candidates listed), or neither hex nor a name.
        NotFoundError
            No entry starts with ``prefix``.
        """
        p = prefix.strip().lower()
        if any(c not in "0123456789abcdef" for c in p):
            return self._resolve_name(prefix.strip())
        if len(p) < MIN_PREFIX:
            raise InputError(
                f"entry id {prefix!r} is not valid; give at least {MIN_PREFIX} hex digits"
            )
        found: dict[str, LibraryLayer] = {}
        for layer in self.layers:
            for eid in layer.ids():
                if eid.startswith(p) and eid not in found:
                    found[eid] = layer
        if not found:
            places = " or ".join(str(layer.root) for layer in self.layers)
            raise NotFoundError(f"no entry with id {prefix!r} in {places}")
        if len(found) > 1:
            cands = ", ".join(sorted(e[:12] for e in found)[:8])
            raise InputError(f"entry id prefix {prefix!r} is ambiguous: {cands}; give more digits")
        return next(iter(found.items()))

    def _resolve_name(self, name: str) -> tuple[str, LibraryLayer]:
        """Resolve a reference name layer by layer (tags are looked up in each layer's own
        files, so a user entry with the same id cannot hide a shipped entry's name)."""
        tags = {f"{prefix}{name}" for prefix in NAMING_TAGS}
        names: set[str] = set()
        bad: list[tuple[Path, str]] = []
        for layer in self.layers:
            ids = []
            for eid, summary, error in layer.summaries():
                if summary is None:
                    bad.append((layer.entry_path(eid), str(error)))
                    warn_unreadable(layer.entry_path(eid), str(error))
                    continue
                names |= {t.split(":", 1)[1] for t in summary.tags
                          if t.startswith(NAMING_TAGS)}
                if tags & set(summary.tags):
                    ids.append(eid)
            ids.sort()
            if len(ids) == 1:  # the user layer's copy of that id wins, as for ids
                return ids[0], next((la for la in self.layers if la.has(ids[0])), layer)
            if ids:
                cands = ", ".join(e[:12] for e in ids[:8])
                raise InputError(f"name {name!r} is ambiguous in {layer.root}: {cands}")
        allowed = ", ".join(sorted(names)) if names else "none in this library"
        unreadable = ""
        if bad:
            unreadable = (f"; {len(bad)} entry file(s) could not be read and may hold it: "
                          + ", ".join(f"{p} ({m})" for p, m in bad[:3]))
        raise NotFoundError(f"entry {name!r} not found: neither an id (at least {MIN_PREFIX} "
                            f"hex digits) nor a reference gait name; names: {allowed}"
                            f"{unreadable}")

    # -- API ------------------------------------------------------------------------------
    def put(self, entry: Entry, *, overwrite: bool = False) -> str:
        """Store ``entry`` atomically in the user library and return its id.

        Storing the same (kind, subkind, spec) twice is not an error: the existing entry is
        kept unless ``overwrite``. ``entry.id``, ``created`` and ``host`` are filled in.

        Raises
        ------
        InputError
            A field of the entry is not allowed.
        LibraryError
            The user library cannot be written.
        """
        entry.check()
        eid = entry.compute_id()
        if entry.id is not None and entry.id != eid:
            raise InputError(f"entry id {entry.id[:12]} does not match its spec hash {eid[:12]}")
        entry.id = eid
        self.user.write(entry, eid, overwrite=overwrite)
        entry.path = self.user.entry_path(eid)
        entry.layer = self.user.name
        return eid

    def get(self, id_or_prefix: str) -> Entry:
        """Read an entry (metadata and arrays) by id or unique prefix."""
        eid, layer = self.resolve(id_or_prefix)
        return layer.read(eid)

    def find(self, kind: str, subkind: str, spec: Mapping[str, Any],
             algorithm_version: int = ALGORITHM_VERSION) -> Entry | None:
        """The entry computed from exactly this spec, or ``None``."""
        eid = entry_id(kind, subkind, spec, algorithm_version)
        for layer in self.layers:
            if layer.has(eid):
                return layer.read(eid)
        return None

    def cached_only(self) -> Library:
        """The same layers, computing nothing: :meth:`get_or_compute` returns a stored entry
        and raises :class:`~bipedcli.errors.NotStoredError` on a miss (``report html``)."""
        return Library(self.user, self.shipped, compute=False)

    def get_or_compute(
        self, kind: str, subkind: str, spec: Mapping[str, Any],
        compute: Callable[[], Entry], force: bool = False, *, wait: bool = True,
    ) -> tuple[Entry, bool]:
        """Return the stored entry for ``spec``, computing and storing it on a miss.

        With ``wait`` (default), concurrent callers for the same key on one machine
        (``make -j8``) are serialised by an advisory lock (``locks/<id>.lock``, released by
        the OS even if the holder is killed): one computes, the others then find its entry.

        Parameters
        ----------
        kind, subkind, spec
            The cache key (see :func:`bipedcli.store.entry_id`).
        compute : callable
            ``compute() -> Entry`` with the same kind, subkind and spec; called on a miss.
        force : bool
            Recompute and replace the stored entry even on a hit.
        wait : bool
            Take the per-key lock before computing.

        Returns
        -------
        entry : Entry
        hit : bool
            ``True`` if the entry came from the library.

        Raises
        ------
        NotStoredError
            A library from :meth:`cached_only` does not hold the entry (or ``force``).
        """
        want = entry_id(kind, subkind, spec)
        if not force:
            found = self.find(kind, subkind, spec)
            if found is not None:
                return found, True
        if not self.compute:
            raise NotStoredError(f"{kind}/{subkind} entry {want[:12]} is not in the library "
                                 "(a cached-only lookup computes nothing)")
        lock = self.user.key_lock(want) if wait else contextlib.nullcontext()
        with lock:
            if not force:
                found = self.find(kind, subkind, spec)
                if found is not None:
                    return found, True
            entry = compute()
            if entry.compute_id() != want:
                raise ValueError(
                    "compute() returned an entry whose kind/subkind/spec differ from the "
                    "requested key"
                )
            if force:  # a re-solve keeps the names of the entry it replaces
                entry.tags += [t for t in self._stored_tags(want)
                               if t.startswith(NAMING_TAGS) and t not in entry.tags]
            self.put(entry, overwrite=force)
        return entry, False

    def _stored_tags(self, eid: str) -> list[str]:
        """Tags of every stored copy of ``eid`` (unreadable copies contribute none)."""
        tags: list[str] = []
        for layer in self.layers:
            if layer.has(eid):
                with contextlib.suppress(LibraryError):
                    tags += read_metadata(layer.entry_path(eid)).get("tags", [])
        return tags

    def list(
        self, kind: str | None = None, subkind: str | None = None, status: str | None = None,
        tag: str | None = None,
        where: Mapping[str, Any] | Callable[[EntrySummary], bool] | None = None,
    ) -> list[EntrySummary]:
        """Summaries of the entries of all layers, filtered, newest first.

        Unreadable entry files are skipped and recorded in :attr:`bad_files`.

        Parameters
        ----------
        kind, subkind, status, tag : str, optional
            Keep entries with this kind / subkind / status / tag.
        where : mapping or callable, optional
            ``{"spec.speed": 1.2, "metrics.cot": 0.1}`` (dotted paths into the summary;
            numbers compared after normalisation) or a predicate on :class:`EntrySummary`.
        """
        self.bad_files = []
        seen: set[str] = set()
        rows: list[EntrySummary] = []
        for layer in self.layers:
            for eid, summary, error in layer.summaries():
                if summary is None:
                    self.bad_files.append((layer.entry_path(eid), str(error)))
                    warn_unreadable(layer.entry_path(eid), str(error))
                    continue
                if eid in seen:
                    continue
                seen.add(eid)
                if kind is not None and summary.kind != kind:
                    continue
                if subkind is not None and summary.subkind != subkind:
                    continue
                if status is not None and summary.status != status:
                    continue
                if tag is not None and tag not in summary.tags:
                    continue
                if where is not None and not _matches(summary, where):
                    continue
                rows.append(summary)
        rows.sort(key=lambda s: (s.created, s.id), reverse=True)
        return rows

    def name_entry(self, id_or_prefix: str, name: str) -> Entry:
        """Give an entry a name (tag ``name:<name>``) that resolves like its id.

        The entry is rewritten in the user library with the tag added (a shipped entry gets a
        user copy, which wins over the shipped one as for ids). Names are unique across both
        layers, reference names included.

        Raises
        ------
        InputError
            A malformed name, one that reads as an id prefix, or one already naming another
            entry.
        """
        name = check_name(name)
        entry = self.get(id_or_prefix)
        holder = self.name_holder(name)
        if holder is not None and holder.id != entry.id:
            raise InputError(name_taken(name, holder.id))
        if f"{NAME_TAG}{name}" not in entry.tags:
            entry.tags = [*entry.tags, f"{NAME_TAG}{name}"]
            self.put(entry, overwrite=True)
        return entry

    def name_holder(self, name: str) -> EntrySummary | None:
        """The entry that ``name`` names (a ``name:`` or ``reference:`` tag), or ``None``."""
        for summary in self.list():
            if name in {t.split(":", 1)[1] for t in summary.tags if t.startswith(NAMING_TAGS)}:
                return summary
        return None

    def rm(self, id_or_prefix: str) -> str:
        """Delete an entry of the user library; return its full id.

        Raises
        ------
        LibraryError
            The entry belongs to the read-only shipped library.
        """
        eid, layer = self.resolve(id_or_prefix)
        if layer is not self.user:
            raise LibraryError(
                f"entry {eid[:12]} is in the read-only shipped library {layer.root}; "
                "it cannot be removed"
            )
        layer.remove(eid)
        return eid

    def gc(self, outcomes: bool = False) -> GcReport:
        """Delete stale temporary files of the user library and rebuild its index cache.

        Parameters
        ----------
        outcomes : bool
            Also delete every outcome record of the sweeps (``outcomes/``, a cache: later
            sweeps simulate those runs again). Temporary outcome files older than
            :data:`~bipedcli.store.paths.STALE_OUTCOME_TMP_S` are deleted either way.
        """
        report = GcReport()
        for path in [*self.user.stale_temp_files(), *self._stale_outcome_temps()]:
            try:
                path.unlink()
                report.removed_temp.append(path)
            except FileNotFoundError:
                continue
            except OSError as exc:
                raise LibraryError(f"cannot remove {path}: {exc.strerror}") from exc
        if outcomes:
            report.removed_outcomes = self._remove_outcomes()
        self.user.remove_idle_locks()
        index = self.user.root / ".index.json"
        if index.exists() and self.user.writable:
            try:
                index.unlink()
            except OSError as exc:
                raise LibraryError(f"cannot remove {index}: {exc.strerror}") from exc
        for eid, summary, error in self.user.summaries():
            if summary is None:
                report.bad_files.append((self.user.entry_path(eid), str(error)))
            else:
                report.entries += 1
        return report

    def _stale_outcome_temps(self) -> list[Path]:
        """Temporary outcome records older than ``STALE_OUTCOME_TMP_S`` (dead writers')."""
        now = time.time()
        out = []
        for path in (self.user.root / OUTCOMES_DIR).glob(f"*/{TMP_PREFIX}*"):
            with contextlib.suppress(OSError):
                if now - path.stat().st_mtime > STALE_OUTCOME_TMP_S:
                    out.append(path)
        return out

    def _remove_outcomes(self) -> int:
        """Delete every outcome record of the user library; how many were deleted."""
        n = 0
        for path in (self.user.root / OUTCOMES_DIR).glob("*/*.json"):
            try:
                path.unlink()
                n += 0 if path.name.startswith(TMP_PREFIX) else 1
            except FileNotFoundError:
                continue
            except OSError as exc:
                raise LibraryError(f"cannot remove {path}: {exc.strerror}") from exc
        for folder in (self.user.root / OUTCOMES_DIR).glob("*"):
            with contextlib.suppress(OSError):
                folder.rmdir()  # only when empty
        return n

    def verify(self, physics: bool = False) -> VerifyReport:
        """Check every entry of every layer; see :func:`bipedcli.store.verify.verify_library`."""
        from bipedcli.store.verify import verify_library

        return verify_library(self, physics=physics)

    def check_file(self, path: Path) -> list[str]:
        """Problems of a single entry file (empty if valid)."""
        return check_file(path)


def _lookup(data: dict[str, Any], dotted: str) -> Any:
    cur: Any = data
    for part in dotted.split("."):
        if not isinstance(cur, dict) or part not in cur:
            raise KeyError(dotted)
        cur = cur[part]
    return cur


def _matches(summary: EntrySummary, where: Any) -> bool:
    if callable(where):
        return bool(where(summary))
    doc = summary.to_dict()
    for key, want in where.items():
        try:
            have = _lookup(doc, key)
        except KeyError:
            return False
        if isinstance(want, float) and isinstance(have, (int, float)):
            if not math.isclose(float(have), float(normalize(want)), rel_tol=1e-11):
                return False
        elif normalize(have, key) != normalize(want, key):
            return False
    return True


def open_library(path: Path | str | None = None) -> Library:
    """Open the gait library a command should use.

    Parameters
    ----------
    path : Path or str, optional
        User library folder. ``None`` means ``--library`` of the running command, else
        ``BIPEDCLI_LIBRARY``, else ``$XDG_DATA_HOME/bipedcli/library``.

    Returns
    -------
    Library
        User layer (writable; created on the first write) over the shipped reference layer
        (read-only; ``BIPEDCLI_SHIPPED_LIBRARY`` overrides its location). When both are the
        same folder it is opened once, writable.

    Raises
    ------
    LibraryError
        A folder that is not a library, or one of a newer major schema version.
    """
    user_root = user_library_path(path)
    user = LibraryLayer(user_root, "user", writable=True)
    shipped_root = shipped_library_path()
    shipped = None
    if shipped_root is not None and shipped_root.exists() and not _same_folder(
        shipped_root, user_root
    ):
        shipped = LibraryLayer(shipped_root, "shipped", writable=False)
    return Library(user, shipped)

