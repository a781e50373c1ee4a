"""One library folder (a *layer*): root file, entry files, atomic writes, the index cache."""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import secrets
import socket
import time
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from bipedcli.errors import LibraryError
from bipedcli.store.entry import Entry, EntrySummary
from bipedcli.store.h5io import build_metadata, read_entry_file, read_metadata, write_entry_file
from bipedcli.store.paths import ENTRIES_DIR, INDEX_FILE, LOCKS_DIR, ROOT_FILE, TMP_PREFIX
from bipedcli.store.schema import SCHEMA_VERSION, check_readable, validate_library_root

#: Temporary files older than this are removed by ``gc`` even if their writer looks alive (s).
STALE_TMP_AGE = 24 * 3600.0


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
                tmp = self.root / f"{TMP_PREFIX}{_host_tag()}.{os.getpid()}."
                tmp = tmp.with_name(tmp.name + secrets.token_hex(4) + ".json")
                tmp.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
                os.replace(tmp, marker)
            probe = self.entries_dir / f"{TMP_PREFIX}probe.{os.getpid()}.{secrets.token_hex(4)}"
            probe.touch()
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
        """Read entry ``eid`` with its arrays (raises LibraryError if corrupt)."""
        return read_entry_file(self.entry_path(eid), layer=self.name)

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
            if cached and cached.get("stamp") == stamp:
                doc = cached["doc"]
            else:
                try:
                    doc = read_metadata(path)
                except LibraryError as exc:
                    yield eid, None, str(exc)
                    continue
                doc = {k: doc[k] for k in ("id", "kind", "subkind", "status", "created",
                                           "schema_version", "tags", "metrics", "spec")}
                changed = True
            fresh[eid] = {"stamp": stamp, "doc": doc}
            yield eid, EntrySummary.from_doc(doc, self.name, path), None
        if changed or set(fresh) != set(index):
            self._save_index(fresh)

    def _load_index(self) -> dict[str, Any]:
        try:
            data = json.loads((self.root / INDEX_FILE).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return {}
        if not isinstance(data, dict) or data.get("schema_version") != SCHEMA_VERSION:
            return {}
        entries = data.get("entries")
        return entries if isinstance(entries, dict) else {}

    def _save_index(self, entries: dict[str, Any]) -> None:
        """Atomically replace the index cache; silently skipped where not writable."""
        if not self.writable or not (self.root / ROOT_FILE).exists():
            return
        tmp = self.root / f"{TMP_PREFIX}{_host_tag()}.{os.getpid()}.{secrets.token_hex(4)}.idx"
        try:
            tmp.write_text(json.dumps({"schema_version": SCHEMA_VERSION, "entries": entries}),
                           encoding="utf-8")
            os.replace(tmp, self.root / INDEX_FILE)
        except OSError:
            with contextlib.suppress(OSError):
                tmp.unlink()

    # -- writing --------------------------------------------------------------------------
    def _tmp_path(self, eid: str) -> Path:
        return self.entries_dir / (
            f"{TMP_PREFIX}{_host_tag()}.{os.getpid()}.{secrets.token_hex(4)}.{eid[:16]}.h5"
        )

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
        tmp = self._tmp_path(eid)
        try:
            write_entry_file(tmp, entry, doc)
            os.replace(tmp, final)
        except BaseException as exc:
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
        tmp = self._tmp_path(eid)
        try:
            with open(source, "rb") as src, open(tmp, "xb") as dst:
                while chunk := src.read(1 << 20):
                    dst.write(chunk)
                dst.flush()
                os.fsync(dst.fileno())
            os.replace(tmp, final)
        except BaseException as exc:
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
        import fcntl

        self.ensure()
        folder = self.root / LOCKS_DIR
        try:
            folder.mkdir(exist_ok=True)
            fd = os.open(folder / f"{eid}.lock", os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise LibraryError(f"cannot write library {self.root}: {_os_reason(exc)}") from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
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

    def stale_temp_files(self, now: float | None = None) -> list[Path]:
        """Temporary files whose writer is gone (same host, dead pid) or that are > 24 h old."""
        now = time.time() if now is None else now
        mine = _host_tag()
        stale = []
        for path in self.temp_files():
            parts = path.name[len(TMP_PREFIX):].split(".")
            try:
                age = now - path.stat().st_mtime
            except FileNotFoundError:
                continue
            dead = False
            if len(parts) >= 2 and parts[0] == mine and parts[1].isdigit():
                dead = not _pid_alive(int(parts[1]))
            if dead or age > STALE_TMP_AGE:
                stale.append(path)
        return stale


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError as exc:  # pragma: no cover
        return exc.errno != errno.ESRCH
    return True
