"""Export an entry as JSON, CSV (its main time series) or a copy of its HDF5 file."""

from __future__ import annotations

import contextlib
import csv
import io
import os
import secrets
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from bipedcli.errors import InputError
from bipedcli.store.entry import Entry

FORMATS = ("json", "csv", "h5")


def entry_document(entry: Entry, *, with_data: bool = False) -> dict[str, Any]:
    """JSON-ready description of an entry.

    Parameters
    ----------
    entry : Entry
        A stored entry.
    with_data : bool
        Include every array's values as (nested) lists under ``arrays[name]["data"]``.
    """
    arrays = {}
    for name in sorted(entry.arrays):
        arr, unit = entry.arrays[name]
        info: dict[str, Any] = {"unit": unit, "shape": list(arr.shape), "dtype": arr.dtype.str}
        if with_data:
            info["data"] = arr.tolist()
        arrays[name] = info
    return {
        "id": entry.id, "kind": entry.kind, "subkind": entry.subkind, "status": entry.status,
        "schema_version": entry.schema_version, "algorithm_version": entry.algorithm_version,
        "created": entry.created, "host": entry.host, "spec": entry.spec,
        "metrics": entry.metrics, "solver": entry.solver, "tags": entry.tags,
        "meta": entry.meta, "versions": entry.versions, "layer": entry.layer,
        "path": str(entry.path) if entry.path else None, "arrays": arrays,
    }


def time_series_columns(entry: Entry) -> list[tuple[str, str, np.ndarray]]:
    """Columns ``(header, unit, values)`` of the main time series.

    The series is the root-level dataset ``t`` plus every other dataset whose first
    dimension equals ``len(t)`` (1-D or 2-D; 2-D ones give one column per component,
    ``name[j]``).

    Raises
    ------
    InputError
        If the entry has no 1-D dataset ``t``.
    """
    if "t" not in entry.arrays or entry.arrays["t"][0].ndim != 1:
        raise InputError(
            f"entry {(entry.id or '?')[:12]} has no 1-D time dataset 't' to export as CSV; "
            "use --format json or h5"
        )
    t, unit = entry.arrays["t"]
    cols = [("t", unit, t)]
    for name in sorted(entry.arrays):
        arr, u = entry.arrays[name]
        if name == "t" or arr.ndim not in (1, 2) or arr.shape[0] != t.shape[0]:
            continue
        if arr.ndim == 1:
            cols.append((name, u, arr))
        else:
            cols += [(f"{name}[{j}]", u, arr[:, j]) for j in range(arr.shape[1])]
    return cols


def entry_csv(entry: Entry) -> str:
    """The main time series as CSV text; the header names each column ``name [unit]``."""
    cols = time_series_columns(entry)
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([f"{h} [{u}]" for h, u, _ in cols])
    for i in range(cols[0][2].shape[0]):
        writer.writerow([repr(float(c[2][i])) for c in cols])
    return buf.getvalue()


def _target_error(path: Path, exc: OSError) -> InputError:
    return InputError(f"cannot write {path}: {exc.strerror or type(exc).__name__}")


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` via a temporary file in the same folder.

    Raises
    ------
    InputError
        If the folder cannot be written (names the path).
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    try:
        with open(tmp, "x", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise _target_error(path, exc) from exc


def copy_file_atomic(source: Path, path: Path) -> None:
    """Copy ``source`` to ``path`` via a temporary file in the target folder."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    try:
        shutil.copyfile(source, tmp)
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise _target_error(path, exc) from exc
