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
    ``name[j]``). An entry without a root ``t`` but with phases (a gait:
    ``phases/<k>/t``, ``phases/<k>/x``, ...) gives the phases one after the other: a ``phase``
    column, the phase's ``t`` and every dataset of the phase with as many rows, present in
    every phase with the same components (named without the ``phases/<k>/`` prefix).

    Raises
    ------
    InputError
        If the entry has neither a 1-D dataset ``t`` nor phases with one.
    """
    if "t" in entry.arrays and entry.arrays["t"][0].ndim == 1:
        return _columns(entry.arrays, "")
    phases = sorted({int(n.split("/")[1]) for n in entry.arrays
                     if n.startswith("phases/") and n.split("/")[1].isdigit()
                     and n.endswith("/t") and n.count("/") == 2})
    if not phases:
        raise InputError(
            f"entry {(entry.id or '?')[:12]} has no 1-D time dataset 't' (nor phases with "
            "one) to export as CSV; use --format json or h5"
        )
    per_phase = [_columns(entry.arrays, f"phases/{k}/") for k in phases]
    shared = [h for h, _, _ in per_phase[0] if all(h in {c[0] for c in cols}
                                                   for cols in per_phase)]
    out: list[tuple[str, str, np.ndarray]] = [
        ("phase", "1", np.concatenate([np.full(cols[0][2].shape[0], k, dtype=float)
                                        for k, cols in zip(phases, per_phase, strict=True)]))]
    for header in shared:
        found = [next(c for c in cols if c[0] == header) for cols in per_phase]
        out.append((header, found[0][1], np.concatenate([c[2] for c in found])))
    return out


def _columns(arrays: dict[str, tuple[np.ndarray, str]], prefix: str
             ) -> list[tuple[str, str, np.ndarray]]:
    """Columns of the series whose time base is ``{prefix}t`` (datasets in that group)."""
    t, unit = arrays[f"{prefix}t"]
    if t.ndim != 1:
        return []
    cols = [("t", unit, t)]
    for name in sorted(arrays):
        if not name.startswith(prefix) or name == f"{prefix}t":
            continue
        short = name[len(prefix):]
        if prefix and "/" in short:
            continue
        arr, u = arrays[name]
        if arr.ndim not in (1, 2) or arr.shape[0] != t.shape[0]:
            continue
        if arr.ndim == 1:
            cols.append((short, u, arr))
        else:  # a unit per component ("rad,rad,...,rad/s") is split over the columns
            parts = [p.strip() for p in u.split(",")]
            units = parts if len(parts) == arr.shape[1] else [u] * arr.shape[1]
            cols += [(f"{short}[{j}]", units[j], arr[:, j]) for j in range(arr.shape[1])]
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
