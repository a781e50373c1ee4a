"""A per-run outcome cache in the library: what makes long grids of runs resumable.

A sweep (delta-bar search, push map) does not keep its runs by default (a 10 s run is about
3 MB), so an interrupted sweep used to start from zero. Every run a grid task finishes now
leaves a small JSON *outcome record* -- the run's id, status, metrics and solver statistics,
no time series -- in the user library, keyed by the run's entry id (the sha256 of its
canonical key, :func:`bipedcli.store.entry_id`, so exactly the key a stored run would have).
A rerun of the same sweep, or of any other grid containing the same run, reads the record
instead of simulating: a sweep killed by SIGKILL recomputes none of the runs it finished
(tested with real processes), and a search half done resumes at its next run.

Layout: ``<user library>/outcomes/<id[:2]>/<id>.json``; each file is written to a temporary
name and renamed (atomic on POSIX), so a killed writer leaves either the whole record or
nothing. The folder is a cache, never the source of truth: deleting it only costs recomputing;
library readers ignore it (only ``entries/`` holds entries). A record stores
``algorithm_version`` through the id, so a new algorithm version never reads an old record.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
from pathlib import Path

from bipedcli.store import Entry
from bipedcli.store.entry import json_safe
from bipedcli.store.paths import OUTCOMES_DIR, TMP_PREFIX

#: Format tag of a record (bumped if its fields change meaning).
RECORD_FORMAT = "bipedcli-run-outcome/1"


def record_path(root: Path, eid: str) -> Path:
    """Where the outcome record of run id ``eid`` lives under library folder ``root``."""
    return Path(root) / OUTCOMES_DIR / eid[:2] / f"{eid}.json"


def read_outcome(root: Path, eid: str) -> Entry | None:
    """The run entry (metadata only, no arrays) recorded for ``eid``, or None.

    Parameters
    ----------
    root : Path
        The user library folder.
    eid : str
        The run's full entry id.

    Returns
    -------
    Entry or None
        ``kind``, ``subkind``, ``status``, ``metrics``, ``solver`` and ``id`` of the run;
        ``spec`` is empty (the id stands for it) and ``arrays`` too. None when there is no
        readable record (a damaged file counts as missing and is recomputed).
    """
    path = record_path(root, eid)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    if not isinstance(doc, dict) or doc.get("format") != RECORD_FORMAT or doc.get("id") != eid:
        return None
    entry = Entry(kind=doc["kind"], subkind=doc["subkind"], spec={}, status=doc["status"],
                  metrics=dict(doc.get("metrics") or {}), solver=dict(doc.get("solver") or {}),
                  meta={"outcome_record": str(path), "wall_s": doc.get("wall_s"),
                        "cpu_s": doc.get("cpu_s")})
    entry.id = eid
    return entry


def write_outcome(root: Path, entry: Entry, wall_s: float | None = None,
                  cpu_s: float | None = None) -> Path | None:
    """Record a finished run's outcome (atomically); failures to write are not errors.

    Parameters
    ----------
    root : Path
        The user library folder.
    entry : Entry
        The computed run (its ``id`` filled in).
    wall_s : float, optional
        Wall time the run took [s] (used for cost estimates of later sweeps).
    cpu_s : float, optional
        CPU time of the process during the run [s] (robust to other load).

    Returns
    -------
    Path or None
        The record written, None if it could not be (read-only folder, full disk).
    """
    eid = entry.id or entry.compute_id()
    path = record_path(root, eid)
    doc = {"format": RECORD_FORMAT, "id": eid, "kind": entry.kind, "subkind": entry.subkind,
           "status": entry.status, "metrics": json_safe(entry.metrics),
           "solver": json_safe(entry.solver), "wall_s": wall_s, "cpu_s": cpu_s}
    tmp = path.with_name(f"{TMP_PREFIX}{os.getpid()}.{secrets.token_hex(4)}.json")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(doc, sort_keys=True) + "\n", encoding="utf-8")
        os.replace(tmp, path)
    except OSError:
        with contextlib.suppress(OSError):
            tmp.unlink()
        return None
    return path


def count_outcomes(root: Path) -> int:
    """Number of outcome records under library folder ``root`` (for ``library`` reports)."""
    folder = Path(root) / OUTCOMES_DIR
    if not folder.is_dir():
        return 0
    return sum(1 for p in folder.glob("*/*.json") if not p.name.startswith("."))


__all__ = ["OUTCOMES_DIR", "RECORD_FORMAT", "count_outcomes", "read_outcome", "record_path",
           "write_outcome"]
