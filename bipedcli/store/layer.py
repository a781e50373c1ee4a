"""One library folder (a *layer*): root file, entry files, atomic writes, the index cache."""

from __future__ import annotations

import contextlib
import copy
import hashlib
import json
import os
import secrets
import socket
import threading
import time
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from bipedcli import notices
from bipedcli.errors import LibraryError
from bipedcli.store.entry import Entry, EntrySummary
from bipedcli.store.h5io import (
    build_metadata,
    damaged,
    read_entry_file,
    read_metadata,
    write_entry_file,
)
from bipedcli.store.interrupts import held_interrupt, interrupt_recorded
from bipedcli.store.paths import (
    ENTRIES_DIR,
    INDEX_FILE,
    LOCKS_DIR,
    ROOT_FILE,
    TMP_PREFIX,
    cache_root,
)
from bipedcli.store.schema import SCHEMA_VERSION, check_readable, validate_library_root

#: Entries read recently, by file stamp (path, inode, size, mtime, ctime): see Layer.read.
_READ_MEMO: dict[tuple[Any, ...], Entry] = {}
_READ_MEMO_SIZE = 16
_READ_MEMO_LOCK = threading.Lock()  # report claims reads from several threads


def _host_tag() -> str:
    return hashlib.sha256(socket.gethostname().encode()).hexdigest()[:8]


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _os_reason(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


@contextlib.contextmanager
def locked_temp(folder: Path, suffix: str) -> Iterator[Path]:
    """Create a new temporary file in ``folder`` and hold an ``flock`` on it in the block.

    The lock is what tells ``gc`` the writer is alive: the OS drops it when the writer
    exits or is killed, and it is seen from every process sharing the folder, whatever its
    PID namespace (containers) or host name. The file is left in place (the caller renames
    it into place or removes it).

    Yields
    ------
    Path
        ``folder/.tmp.<host>.<pid>.<random><suffix>``, empty, exclusively locked.
    """
    import fcntl

    while True:
        path = folder / f"{TMP_PREFIX}{_host_tag()}.{os.getpid()}.{secrets.token_hex(4)}{suffix}"
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:  # gc got in between create and lock: it removes the file
            os.close(fd)
            continue
        except OSError:  # no locks on this file system: gc then leaves every temp file alone
            pass
        if os.fstat(fd).st_nlink == 0:  # gc removed it before we locked it: a new name
            os.close(fd)
            continue
        break
    try:
        yield path
    finally:
        os.close(fd)  # releases the lock


#: Seconds between the "still waiting" messages of a process waiting on a key lock.
WAIT_NOTICE_EVERY = 60.0


def _wait_for_lock(fd: int, path: Path, eid: str) -> None:
    """Take the ``flock`` of ``fd``; while another process holds it, say so on stderr.

    The first message comes at once and names the entry, the lock file and its holder (as
    the holder wrote it), then one every :data:`WAIT_NOTICE_EVERY` s; a stopped holder
    (``kill -STOP``) is thus visible instead of a silent wait.
    """
    import fcntl

    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return
    except BlockingIOError:
        pass
    t0 = next_notice = time.monotonic()
    while True:
        now = time.monotonic()
        if now >= next_notice:
            try:
                holder = path.read_text(encoding="utf-8", errors="replace").strip()[:200]
            except OSError:
                holder = ""
            _notice(f"waiting for another process computing entry {eid[:12]} "
                    f"({holder or 'holder unknown'}; lock {path}; waited {now - t0:.0f} s)")
            next_notice = now + WAIT_NOTICE_EVERY
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return
        except BlockingIOError:
            time.sleep(0.05)


def _notice(message: str) -> None:
    """An informational message on stderr (silenced by ``--quiet``)."""
    notices.info(message)


def _held_by_someone(path: Path) -> bool:
    """Whether a live process holds the ``flock`` of ``path`` (its writer)."""
    import fcntl

    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return True  # cannot tell: leave it alone
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:  # BlockingIOError: held; anything else: cannot tell, leave it alone
        return True
    finally:
        os.close(fd)
    return False


class LibraryLayer:
    """A library folder: ``bipedcli-library.json`` + ``entries/<id>.h5``.

    Parameters
    ----------
    root : Path
        The folder (may not exist yet).
    name : str
        ``"user"`` or ``"shipped"``.
    writable : bool
        Whether user commands may write here.
    """

    def __init__(self, root: Path, name: str, writable: bool) -> None:
        self.root = Path(root)
        self.name = name
        self.writable = writable
        self.check()

    # -- layout ---------------------------------------------------------------------------
    @property
    def entries_dir(self) -> Path:
        """Folder holding the entry files."""
        return self.root / ENTRIES_DIR

    def entry_path(self, eid: str) -> Path:
        """Path of the entry file for full id ``eid``."""
        return self.entries_dir / f"{eid}.h5"

    def check(self) -> None:
        """Refuse a path that is not a library or declares a newer major schema.

        A missing folder, or one that is empty (dot-files aside), is an empty library.
        """
        root = self.root
        if not root.exists():
            if root.is_symlink():
                raise LibraryError(f"not a bipedcli library: {root} (a dangling link)")
            return
        if not root.is_dir():
            raise LibraryError(f"not a bipedcli library: {root} (it is a file)")
        marker = root / ROOT_FILE
        if not marker.exists():
            try:
                visible = [p for p in root.iterdir() if not p.name.startswith(".")]
            except OSError as exc:
                raise LibraryError(f"cannot read library {root}: {_os_reason(exc)}") from exc
            if visible:
                raise LibraryError(
                    f"not a bipedcli library: {root} (no {ROOT_FILE}; choose an empty or new "
                    "folder)"
                )
            return
        try:
            doc = json.loads(marker.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise LibraryError(f"not a bipedcli library: {root} (unreadable {ROOT_FILE})") from exc
        version = doc.get("schema_version") if isinstance(doc, dict) else None
        if isinstance(version, str):
            check_readable(version, f"library {root}")
        problems = validate_library_root(doc)
        if problems:
            raise LibraryError(f"not a bipedcli library: {root} ({ROOT_FILE}: {problems[0]})")

    def ensure(self) -> None:
        """Create the folder, root file and ``entries/`` for writing (idempotent, atomic)."""
        if not self.writable:
            raise LibraryError(f"library {self.root} is the read-only shipped library")
        try:
            self.entries_dir.mkdir(parents=True, exist_ok=True)
            marker = self.root / ROOT_FILE
            if not marker.exists():
                doc = {
                    "format": "bipedcli-library",
                    "schema_version": SCHEMA_VERSION,
                    "created": datetime.now(UTC).isoformat(timespec="seconds")
                    .replace("+00:00", "Z"),
                    "description": "bipedcli gait library; one HDF5 file per entry in entries/",
                }
                with locked_temp(self.root, ".json") as tmp:
                    tmp.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
                    os.replace(tmp, marker)
            with locked_temp(self.entries_dir, ".probe") as probe:
                probe.unlink()
        except OSError as exc:
            raise LibraryError(
                f"cannot write library {self.root}: {_os_reason(exc)}"
            ) from exc

    # -- reading --------------------------------------------------------------------------
    def ids(self) -> list[str]:
        """Full ids of the entry files present (temporary files ignored)."""
        try:
            names = os.listdir(self.entries_dir)
        except FileNotFoundError:
            return []
        except OSError as exc:
            raise LibraryError(f"cannot read library {self.root}: {_os_reason(exc)}") from exc
        return sorted(n[:-3] for n in names if n.endswith(".h5") and not n.startswith("."))

    def has(self, eid: str) -> bool:
        """Whether an entry file for full id ``eid`` exists."""
        return self.entry_path(eid).is_file()

    def read(self, eid: str) -> Entry:
        """Read entry ``eid`` with its arrays (raises LibraryError if corrupt or misnamed).

        The last few entries read are kept in memory (a copy is returned) and served again
        while their file is unchanged (same inode, size, modification and change times):
        a sweep reads its gait once per process, not once per run (section "Cost" of
        docs/performance.md). Any write to the file (including damage) changes its change
        time, so a changed file is always read and verified again.
        """
        path = self.entry_path(eid)
        try:
            st = os.stat(path)
            stamp: tuple[Any, ...] | None = (str(path), st.st_ino, st.st_size, st.st_mtime_ns,
                                             st.st_ctime_ns)
        except OSError:
            stamp = None
        with _READ_MEMO_LOCK:
            hit = _READ_MEMO.get(stamp) if stamp is not None else None
        if hit is not None:
            return copy.deepcopy(hit)
        entry = read_entry_file(path, layer=self.name)
        if entry.id != eid:
            raise LibraryError(f"entry file {path} holds entry {str(entry.id)[:12]}: its file "
                               "name does not match its id")
        if stamp is not None:
            kept = copy.deepcopy(entry)
            with _READ_MEMO_LOCK:
                _READ_MEMO[stamp] = kept
                while len(_READ_MEMO) > _READ_MEMO_SIZE:
                    _READ_MEMO.pop(next(iter(_READ_MEMO)))
        return entry

    def summaries(self) -> Iterator[tuple[str, EntrySummary | None, str | None]]:
        """Yield ``(id, summary, error)`` for every entry file, using the index cache."""
        index = self._load_index()
        fresh: dict[str, Any] = {}
        changed = False
        for eid in self.ids():
            path = self.entry_path(eid)
            try:
                st = path.stat()
            except FileNotFoundError:  # removed meanwhile
                continue
            stamp = [st.st_size, st.st_mtime_ns, st.st_ino]
            cached = index.get(eid)
            summary = None
            if isinstance(cached, dict) and cached.get("stamp") == stamp:
                doc = cached.get("doc")
                with contextlib.suppress(Exception):  # a damaged cache is re-read
                    summary = EntrySummary.from_doc(doc, self.name, path)
            if summary is None or summary.id != eid:
                try:
                    full = read_metadata(path)
                    doc = {k: full[k] for k in ("id", "kind", "subkind", "status", "created",
                                                "schema_version", "tags", "metrics", "spec")}
                    summary = EntrySummary.from_doc(doc, self.name, path)
                except Exception as exc:  # damaged or crafted: skip it, name the file
                    yield eid, None, str(damaged(path, exc))
                    continue
                changed = True
            if summary.id != eid:  # a copied or renamed file must not shadow the real entry
                yield eid, None, (f"entry file {path} holds entry {summary.id[:12]}: its file "
                                  "name does not match its id")
                continue
            fresh[eid] = {"stamp": stamp, "doc": doc}
            yield eid, summary, None
        if changed or set(fresh) != set(index):
            self._save_index(fresh)

    def _index_paths(self) -> list[Path]:
        """Where the summaries cache is kept, the place it is written first.

        A writable layer keeps it in its folder. A read-only one (the shipped library) is
        never written, so its cache lives in the user's cache folder
        (``<cache>/library-index/<digest of the folder>.json``; without it every listing
        would read every shipped file's metadata again); a cache left in the folder (``make
        gaits`` writes one) is read when that one is missing.
        """
        if self.writable:
            return [self.root / INDEX_FILE]
        digest = hashlib.sha256(str(self.root.resolve()).encode()).hexdigest()[:16]
        return [cache_root() / "library-index" / f"{digest}.json", self.root / INDEX_FILE]

    def _load_index(self) -> dict[str, Any]:
        for path in self._index_paths():
            try:
                data = json.loads(path.read_text(encoding="utf-8"))
            except Exception:  # missing, damaged or crafted cache: the next, or rebuild it
                continue
            if not isinstance(data, dict) or data.get("schema_version") != SCHEMA_VERSION:
                continue
            entries = data.get("entries")
            if isinstance(entries, dict):
                return entries
        return {}

    def _save_index(self, entries: dict[str, Any]) -> None:
        """Atomically replace the index cache; silently skipped where it cannot be written."""
        if not (self.root / ROOT_FILE).exists():
            return
        target = self._index_paths()[0]
        tmp = None
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            with locked_temp(target.parent, ".idx") as tmp:
                tmp.write_text(json.dumps({"schema_version": SCHEMA_VERSION,
                                           "entries": entries}), encoding="utf-8")
                os.replace(tmp, target)
        except OSError:
            if tmp is not None:
                with contextlib.suppress(OSError):
                    tmp.unlink()

    # -- writing --------------------------------------------------------------------------
    def write(self, entry: Entry, eid: str, *, overwrite: bool = False) -> bool:
        """Write ``entry`` atomically as ``entries/<eid>.h5``.

        Returns
        -------
        bool
            ``True`` if a file was written, ``False`` if the entry already existed.
        """
        self.ensure()
        final = self.entry_path(eid)
        if final.exists() and not overwrite:
            return False
        doc = build_metadata(entry, eid)
        from bipedcli.store.schema import validate_metadata

        problems = validate_metadata(doc)
        if problems:
            raise LibraryError(f"entry {eid[:12]} does not match schema {SCHEMA_VERSION}: "
                               f"{problems[0]}")
        tmp = None
        try:
            # Ctrl-C: the whole entry or nothing, then exit; the lock tells gc we are alive
            with held_interrupt() as held, locked_temp(self.entries_dir,
                                                       f".{eid[:16]}.h5") as tmp:
                write_entry_file(tmp, entry, doc)
                if held.pending or interrupt_recorded():  # also one swallowed earlier
                    raise KeyboardInterrupt
                os.replace(tmp, final)
        except BaseException as exc:
            if tmp is not None:
                with contextlib.suppress(OSError):
                    tmp.unlink()
            if isinstance(exc, OSError):
                raise LibraryError(
                    f"cannot write entry to {self.entries_dir}: {_os_reason(exc)}"
                ) from exc
            raise
        _fsync_dir(self.entries_dir)
        return True

    def copy_in(self, source: Path, eid: str) -> bool:
        """Copy a validated entry file into the layer atomically (``False`` if present)."""
        self.ensure()
        final = self.entry_path(eid)
        if final.exists():
            return False
        tmp = None
        try:
            with held_interrupt() as held, locked_temp(self.entries_dir, f".{eid[:16]}.h5"
                                                       ) as tmp, \
                    open(source, "rb") as src, open(tmp, "r+b") as dst:
                while chunk := src.read(1 << 20):
                    dst.write(chunk)
                    if held.pending:
                        raise KeyboardInterrupt
                dst.flush()
                os.fsync(dst.fileno())
            os.replace(tmp, final)
        except BaseException as exc:
            if tmp is not None:
                with contextlib.suppress(OSError):
                    tmp.unlink()
            if isinstance(exc, OSError):
                raise LibraryError(f"cannot import into {self.entries_dir}: {_os_reason(exc)}"
                                   ) from exc
            raise
        _fsync_dir(self.entries_dir)
        return True

    @contextlib.contextmanager
    def key_lock(self, eid: str) -> Iterator[None]:
        """Hold the advisory lock ``locks/<eid>.lock`` (blocks while another process has it)."""

        self.ensure()
        folder = self.root / LOCKS_DIR
        try:
            folder.mkdir(exist_ok=True)
            fd = os.open(folder / f"{eid}.lock", os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise LibraryError(f"cannot write library {self.root}: {_os_reason(exc)}") from exc
        try:
            _wait_for_lock(fd, folder / f"{eid}.lock", eid)
            with contextlib.suppress(OSError):  # who holds it, for a waiter's message only
                os.ftruncate(fd, 0)
                os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()} since "
                              f"{datetime.now(UTC).isoformat(timespec='seconds')}\n".encode(), 0)
            yield
        finally:
            os.close(fd)  # closing releases the lock

    def remove_idle_locks(self) -> int:
        """Delete lock files nobody holds; return how many were removed."""
        import fcntl

        removed = 0
        folder = self.root / LOCKS_DIR
        with contextlib.suppress(FileNotFoundError):
            for path in folder.iterdir():
                try:
                    fd = os.open(path, os.O_RDWR)
                except OSError:
                    continue
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    path.unlink()
                    removed += 1
                except OSError:
                    pass  # held by a running computation
                finally:
                    os.close(fd)
        return removed

    def remove(self, eid: str) -> None:
        """Delete entry file ``eid``."""
        try:
            self.entry_path(eid).unlink()
        except FileNotFoundError:
            return
        except OSError as exc:
            raise LibraryError(f"cannot remove entry {eid[:12]}: {_os_reason(exc)}") from exc
        _fsync_dir(self.entries_dir)

    def temp_files(self) -> list[Path]:
        """Temporary files left in the layer (of running or crashed writers)."""
        out: list[Path] = []
        for folder in (self.root, self.entries_dir):
            with contextlib.suppress(OSError):
                out += [p for p in folder.iterdir() if p.name.startswith(TMP_PREFIX)]
        return sorted(out)

    def stale_temp_files(self) -> list[Path]:
        """Temporary files whose writer is gone: nobody holds their ``flock``.

        Every writer holds an ``flock`` on its temporary file until it is renamed into place
        or removed (:func:`locked_temp`); the OS releases it when the writer exits or is
        killed. So a live writer is recognised from any process sharing the folder, in any
        PID namespace (containers), whatever its host name or PID.
        """
        return [p for p in self.temp_files() if p.is_file() and not _held_by_someone(p)]
