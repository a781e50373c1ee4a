"""Reading and writing one entry file (HDF5).

Layout of an entry file (schema 1.x)::

    /                       attrs: schema_version, metadata (JSON document, see
                            schemas/v1/entry.schema.json), metadata_sha256, and mirrors of
                            id, kind, subkind, status, created, spec (JSON),
                            algorithm_version, bipedcli_version for h5dump/HDFView users
    /arrays/<name>          one dataset per array, attrs unit and sha256; names with "/"
                            become groups (/arrays/phases/0/x)

The metadata document is the source of truth; the mirrored attributes are checked by verify.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import json
import os
import platform
import shlex
import socket
import subprocess
import sys
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from bipedcli import __version__
from bipedcli.errors import LibraryError
from bipedcli.store.entry import Entry, json_safe
from bipedcli.store.migrations import migrate
from bipedcli.store.schema import SCHEMA_VERSION, check_readable, parse_version, validate_metadata

ARRAYS_GROUP = "arrays"
#: Test hook: seconds to sleep after each dataset is written (to kill a writer mid-write).
WRITE_DELAY_ENV = "BIPEDCLI_TEST_WRITE_DELAY"
_MIRRORS = ("id", "kind", "subkind", "status", "created", "algorithm_version")


def array_sha256(arr: np.ndarray) -> str:
    """sha256 hex of the C-order bytes of ``arr`` (the per-dataset checksum)."""
    return hashlib.sha256(np.ascontiguousarray(arr).tobytes()).hexdigest()


def _dist_version(name: str) -> str | None:
    mod = sys.modules.get(name)
    if mod is not None and isinstance(getattr(mod, "__version__", None), str):
        return mod.__version__
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return None


@functools.cache
def source_commit() -> str:
    """The git commit of the bipedcli source that runs, ``+dirty`` if it has local changes.

    ``"not a checkout"`` for an installed wheel (or when git is unavailable). Computed once per
    process; recorded as ``versions.bipedcli_commit`` in every entry.
    """
    root = Path(__file__).resolve().parents[2]
    if not (root / ".git").exists():
        return "not a checkout"
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                              text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                "--untracked-files=no", "--", "bipedcli"], capture_output=True,
                               text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "not a checkout"
    return head + ("+dirty" if dirty else "") if head else "not a checkout"


def command_line() -> str:
    """The command line of the running process, shell-quoted (``meta.command_line``)."""
    argv = list(sys.argv) or ["python"]
    argv[0] = Path(argv[0]).name or argv[0]
    return shlex.join(argv)


def software_versions(extra: dict[str, str | None] | None = None) -> dict[str, str | None]:
    """Versions of the software that produced an entry (cheap: no import of casadi).

    IPOPT's version is not exposed cheaply by CasADi; callers that ran IPOPT pass it in
    ``extra`` (``{"ipopt": "3.14.19"}``), otherwise it is ``None``.
    """
    versions: dict[str, str | None] = {
        "bipedcli": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": _dist_version("scipy"),
        "h5py": h5py.__version__,
        "hdf5": h5py.version.hdf5_version,
        "casadi": _dist_version("casadi"),
        "ipopt": None,
        "bipedcli_commit": source_commit(),
    }
    versions.update({str(k): (None if v is None else str(v)) for k, v in (extra or {}).items()})
    return versions


def build_metadata(entry: Entry, eid: str) -> dict[str, Any]:
    """The metadata document of ``entry`` (validated by the caller)."""
    from bipedcli.store.canonical import normalize

    manifest = {}
    for name in sorted(entry.arrays):
        arr = np.asarray(entry.arrays[name][0])
        manifest[name] = {
            "unit": entry.arrays[name][1],
            "shape": [int(n) for n in arr.shape],
            "dtype": arr.dtype.str,
            "sha256": array_sha256(arr),
        }
    return {
        "schema_version": SCHEMA_VERSION,
        "id": eid,
        "kind": entry.kind,
        "subkind": entry.subkind,
        "spec": normalize(entry.spec),
        "algorithm_version": int(entry.algorithm_version),
        "status": entry.status,
        "created": entry.created or datetime.now(UTC).isoformat(timespec="seconds")
        .replace("+00:00", "Z"),
        "host": entry.host or socket.gethostname(),
        "versions": software_versions(entry.versions),
        "solver": json_safe(entry.solver),
        "metrics": json_safe(entry.metrics),
        "tags": list(entry.tags),
        "meta": json_safe({"command_line": command_line(), **entry.meta}),
        "arrays": manifest,
    }


def column_names(entry: Entry) -> dict[str, list[str]]:
    """Names of the last-axis columns of an entry's arrays, where the entry states them.

    ``meta.columns`` (``{array: [names]}``) is used as given; otherwise a state ``x`` whose
    width is twice ``meta.q_names`` is named ``q..., q_dot...`` and an input ``u`` as wide as
    ``meta.u_names`` is named by them (every 5-link and template run states both). Written as
    each dataset's ``columns`` attribute so h5py, HDFView and h5dump users see them.
    """
    arrays = {k: np.asarray(v[0]) for k, v in entry.arrays.items()}
    meta = entry.meta or {}
    width = {k: (a.shape[-1] if a.ndim >= 2 else None) for k, a in arrays.items()}
    out: dict[str, list[str]] = {}
    q, u = list(meta.get("q_names") or []), list(meta.get("u_names") or [])
    if q and width.get("x") == 2 * len(q):
        out["x"] = [*q, *(f"{n}_dot" for n in q)]
    if u and width.get("u") == len(u):
        out["u"] = u
    for name, cols in (meta.get("columns") or {}).items():
        if name in arrays and width.get(name) == len(cols):
            out[name] = [str(c) for c in cols]
    return out


def write_entry_file(path: Path, entry: Entry, doc: dict[str, Any]) -> None:
    """Write ``entry`` with metadata ``doc`` to the new, empty file ``path`` and fsync it.

    ``path`` is the writer's own temporary file, on which it holds an ``flock``
    (:func:`bipedcli.store.layer.locked_temp`); HDF5's own file locking is off, as it would
    conflict with that lock.
    """
    delay = float(os.environ.get(WRITE_DELAY_ENV, "0") or 0)
    text = json.dumps(doc, sort_keys=True, allow_nan=False)
    columns = column_names(entry)
    with h5py.File(path, "w", locking=False) as fh:
        fh.attrs["schema_version"] = doc["schema_version"]
        grp = fh.create_group(ARRAYS_GROUP)
        for name in sorted(entry.arrays):
            arr = np.asarray(entry.arrays[name][0])
            if arr.ndim:  # ascontiguousarray would turn a 0-d array into shape (1,)
                arr = np.ascontiguousarray(arr)
            dset = grp.create_dataset(name, data=arr)
            dset.attrs["unit"] = entry.arrays[name][1]
            dset.attrs["sha256"] = doc["arrays"][name]["sha256"]
            if name in columns:
                dset.attrs["columns"] = columns[name]
            if delay:
                fh.flush()
                time.sleep(delay)
        for key in _MIRRORS:
            fh.attrs[key] = doc[key]
        fh.attrs["spec"] = json.dumps(doc["spec"], sort_keys=True)
        fh.attrs["bipedcli_version"] = doc["versions"]["bipedcli"]
        fh.attrs["metadata_sha256"] = hashlib.sha256(text.encode("utf-8")).hexdigest()
        fh.attrs["metadata"] = text  # written last: a file without it is not an entry
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _open(path: Path) -> h5py.File:
    try:
        return h5py.File(path, "r", locking=False)
    except (OSError, ValueError) as exc:
        raise LibraryError(f"cannot read entry file {path}: not a readable HDF5 file") from exc


def _attr_str(fh: h5py.File, key: str, path: Path) -> str:
    if key not in fh.attrs:
        raise LibraryError(f"entry file {path} has no {key!r} attribute: not a bipedcli entry")
    value = fh.attrs[key]
    return value.decode("utf-8") if isinstance(value, bytes) else str(value)


def damaged(path: Path, exc: BaseException) -> LibraryError:
    """The one error for an entry file whose content makes a reader fail unexpectedly.

    A damaged byte or crafted metadata can make h5py, ``json`` or the validator raise
    anything (``UnicodeEncodeError``, ``RecursionError``, ``ValueError`` for a 5000-digit
    integer, ``KeyError`` ...); every reader turns that into a :class:`LibraryError` naming
    the file, so one bad entry never takes the rest of the library down.
    """
    if isinstance(exc, LibraryError):
        return exc
    detail = str(exc).splitlines()[0][:120] if str(exc) else ""
    return LibraryError(f"entry file {path} is damaged ({type(exc).__name__}"
                        f"{': ' + detail if detail else ''})")


def read_doc(fh: h5py.File, path: Path) -> tuple[dict[str, Any], list[str]]:
    """Read, check and (if older) migrate the metadata document of an open entry file.

    Returns
    -------
    doc : dict
        Metadata document in the current schema version.
    problems : list of str
        Schema problems (empty when valid); callers decide whether they are fatal.

    Raises
    ------
    LibraryError
        For any content that cannot be read (see :func:`damaged`).
    """
    try:
        return _read_doc(fh, path)
    except Exception as exc:  # damaged or crafted content: name the file, never crash
        raise damaged(path, exc) from exc


def _read_doc(fh: h5py.File, path: Path) -> tuple[dict[str, Any], list[str]]:
    version = _attr_str(fh, "schema_version", path)
    label = _decode(fh.attrs["id"]) if "id" in fh.attrs else path.stem
    what = f"entry {str(label)[:12]}"
    v = check_readable(version, what)
    text = _attr_str(fh, "metadata", path)
    problems: list[str] = []
    digest = _attr_str(fh, "metadata_sha256", path)
    if hashlib.sha256(text.encode("utf-8")).hexdigest() != digest:
        problems.append("metadata checksum mismatch")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise LibraryError(f"entry file {path} has malformed metadata JSON ({exc.msg})") from exc
    if not isinstance(doc, dict):
        raise LibraryError(f"entry file {path} has malformed metadata (not a JSON object)")
    if str(doc.get("schema_version")) != version:
        problems.append(
            f"schema_version attribute {version} differs from metadata "
            f"{doc.get('schema_version')}"
        )
    current = parse_version(SCHEMA_VERSION)
    if v[0] < current[0]:
        doc, _ = migrate(doc, what)
    problems += validate_metadata(doc, newer_minor=v[:2] > current[:2])
    return doc, problems


def read_metadata(path: Path) -> dict[str, Any]:
    """Metadata document of an entry file (schema-checked; arrays not read).

    Raises
    ------
    LibraryError
        If the file is unreadable, not an entry, too new, or fails the schema.
    """
    try:
        with _open(path) as fh:
            doc, problems = read_doc(fh, path)
    except Exception as exc:
        raise damaged(path, exc) from exc
    if problems:
        raise LibraryError(f"entry file {path} is invalid: {problems[0]}")
    return doc


def read_entry_file(path: Path, *, layer: str | None = None) -> Entry:
    """Read a whole entry (metadata and arrays, checksums verified).

    Raises
    ------
    LibraryError
        If the file is unreadable, invalid or corrupt (naming the first problem).
    """
    try:
        with _open(path) as fh:
            doc, problems = read_doc(fh, path)
            arrays, more = _read_arrays(fh, doc, path)
        problems += more
        if problems:
            raise LibraryError(f"entry file {path} is invalid: {problems[0]}")
        return entry_from_doc(doc, arrays, path, layer)
    except Exception as exc:
        raise damaged(path, exc) from exc


def _read_arrays(
    fh: h5py.File, doc: dict[str, Any], path: Path
) -> tuple[dict[str, tuple[np.ndarray, str]], list[str]]:
    problems: list[str] = []
    arrays: dict[str, tuple[np.ndarray, str]] = {}
    manifest = doc.get("arrays", {})
    grp = fh.get(ARRAYS_GROUP)
    found: set[str] = set()
    if isinstance(grp, h5py.Group):
        grp.visititems(lambda n, o: found.add(n) if isinstance(o, h5py.Dataset) else None)
    for name in sorted(found - set(manifest)):
        problems.append(f"dataset {name!r} is not in the metadata manifest")
    for name, info in manifest.items():
        if name not in found:
            problems.append(f"dataset {name!r} is missing")
            continue
        dset = grp[name]
        try:
            arr = dset[()]
        except (OSError, ValueError) as exc:
            problems.append(f"dataset {name!r} is unreadable ({exc})")
            continue
        arr = np.asarray(arr)
        unit = dset.attrs.get("unit")
        unit = unit.decode() if isinstance(unit, bytes) else unit
        if not unit:
            problems.append(f"dataset {name!r} has no unit attribute")
        elif unit != info["unit"]:
            problems.append(f"dataset {name!r} unit {unit!r} differs from manifest")
        if list(arr.shape) != list(info["shape"]):
            problems.append(f"dataset {name!r} has shape {arr.shape}, manifest {info['shape']}")
        if array_sha256(arr) != info["sha256"]:
            problems.append(f"dataset {name!r} checksum mismatch")
        arrays[name] = (arr, info["unit"])
    return arrays, problems


def check_file(path: Path) -> list[str]:
    """All problems of one entry file (empty list when valid); never raises for bad files."""
    try:
        with _open(path) as fh:
            doc, problems = read_doc(fh, path)
            _, more = _read_arrays(fh, doc, path)
            problems += more
            for key in _MIRRORS:
                if key in fh.attrs and _decode(fh.attrs[key]) != doc.get(key):
                    problems.append(f"root attribute {key!r} differs from metadata")
    except Exception as exc:  # damaged or crafted content is a problem, not a crash
        return [str(damaged(path, exc))]
    if not problems:
        from bipedcli.store.canonical import entry_id

        try:
            eid = entry_id(doc["kind"], doc["subkind"], doc["spec"], doc["algorithm_version"])
        except Exception as exc:
            return [f"entry file {path}: its spec cannot be hashed ({type(exc).__name__})"]
        if eid != doc["id"]:
            problems.append(f"id {doc['id'][:12]} does not match the hash of its spec ({eid[:12]})")
        elif path.suffix == ".h5" and path.stem != eid and path.parent.name == "entries":
            problems.append(f"file name {path.name} does not match its id {eid}")
    return problems


def _decode(value: Any) -> Any:
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.generic):
        return value.item()
    return value


def entry_from_doc(
    doc: dict[str, Any], arrays: dict[str, tuple[np.ndarray, str]], path: Path | None,
    layer: str | None,
) -> Entry:
    """Build an :class:`Entry` from a metadata document and loaded arrays."""
    return Entry(
        kind=doc["kind"], subkind=doc["subkind"], spec=doc["spec"], status=doc["status"],
        metrics=doc["metrics"], solver=doc["solver"], tags=list(doc["tags"]), meta=doc["meta"],
        arrays=arrays, versions=dict(doc["versions"]),
        algorithm_version=int(doc["algorithm_version"]), id=doc["id"], created=doc["created"],
        host=doc["host"], schema_version=doc["schema_version"], path=path, layer=layer,
    )
