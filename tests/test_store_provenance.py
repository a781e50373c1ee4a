"""Provenance in every entry: the source commit, the command line, named array columns."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from bipedcli.store import Entry, open_library
from bipedcli.store.h5io import source_commit


def _written(tmp_library: Path, meta: dict) -> Path:
    lib = open_library(tmp_library)
    lib.put(Entry(kind="run", subkind="ffpd", spec={"case": json.dumps(meta, sort_keys=True)},
                  meta=meta, arrays={"t": (np.zeros(3), "s"), "x": (np.zeros((3, 4)), "rad"),
                                     "u": (np.zeros((3, 1)), "Nm")}))
    return next((tmp_library / "entries").glob("*.h5"))


def test_commit_and_command_line_recorded(tmp_library: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "argv", ["/usr/bin/bipedcli", "simulate", "ch6 ba", "--json"])
    with h5py.File(_written(tmp_library, {}), "r") as fh:
        doc = json.loads(fh.attrs["metadata"])
    commit = doc["versions"]["bipedcli_commit"]
    assert commit == source_commit()
    assert commit == "not a checkout" or re.fullmatch(r"[0-9a-f]{40}(\+dirty)?", commit)
    assert doc["meta"]["command_line"] == "bipedcli simulate 'ch6 ba' --json"


def test_columns_named_next_to_the_arrays(tmp_library: Path) -> None:
    path = _written(tmp_library, {"q_names": ["th1", "th2"], "u_names": ["u_hip"],
                                  "columns": {"t": ["ignored: 1-D"]}})
    with h5py.File(path, "r") as fh:
        assert list(fh["arrays/x"].attrs["columns"]) == ["th1", "th2", "th1_dot", "th2_dot"]
        assert list(fh["arrays/u"].attrs["columns"]) == ["u_hip"]
        assert "columns" not in fh["arrays/t"].attrs


def test_columns_not_guessed_when_widths_disagree(tmp_library: Path) -> None:
    with h5py.File(_written(tmp_library, {"q_names": ["a", "b", "c"]}), "r") as fh:
        assert "columns" not in fh["arrays/x"].attrs  # 4 columns are not 2 x 3 names
