"""Resumable sweeps: a delta-bar sweep killed with SIGKILL and rerun recomputes no finished run.

Real processes: ``python -m bipedcli`` runs the sweep in a subprocess, the test kills it
(SIGKILL: no cleanup of any kind) once a few runs have left their outcome record in the
library, then runs the same sweep again in this process and checks that it simulated exactly
the runs that had no record, and that the result equals an uninterrupted sweep's.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bipedcli.analysis.outcomes import OUTCOMES_DIR, read_outcome, record_path, write_outcome
from bipedcli.store import Entry

#: A tiny grid: 2 points, 1 seed, 2 cm resolution, 3 s walks (about 10 runs).
TINY = ("--r", "1", "--kappa-bar", "0,150", "--seeds", "0", "--resolution", "0.02",
        "--duration", "3")


def _records(lib: Path) -> list[Path]:
    return [p for p in (lib / OUTCOMES_DIR).glob("*/*.json") if not p.name.startswith(".")]


def test_outcome_record_round_trip_and_damaged_records_count_as_missing(tmp_path):
    e = Entry(kind="run", subkind="phase", spec={"a": 1}, status="fell",
              metrics={"fall_time": 4.25, "sr": float("nan")}, solver={"reason": "x"})
    e.id = e.compute_id()
    assert read_outcome(tmp_path, e.id) is None
    path = write_outcome(tmp_path, e, 0.5)
    assert path == record_path(tmp_path, e.id) and path.is_file()
    back = read_outcome(tmp_path, e.id)
    assert back is not None and back.id == e.id and back.status == "fell"
    assert back.metrics == {"fall_time": 4.25, "sr": None} and back.meta["wall_s"] == 0.5
    assert not list(path.parent.glob(".*"))  # no temporary file left behind
    path.write_text("{ truncated")
    assert read_outcome(tmp_path, e.id) is None


@pytest.mark.slow
def test_sweep_killed_with_sigkill_resumes_without_recomputing(run_cli, shipped_library,
                                                              tmp_path):
    lib = tmp_path / "lib"
    env = dict(os.environ)
    cmd = [sys.executable, "-m", "bipedcli", "--library", str(lib), "--json", "sweep",
           "delta-bar", "ch6-ba", *TINY, "--executor", "serial"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    deadline = time.time() + 120
    while len(_records(lib)) < 3 and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "the sweep finished before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    done = len(_records(lib))
    assert done >= 3
    assert not list(lib.glob("entries/*.h5"))  # the sweep itself was never stored
    res = run_cli("--library", str(lib), "--json", "sweep", "delta-bar", "ch6-ba", *TINY,
                  "--executor", "serial")
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    n_runs = out["metrics"]["n_runs"]
    # exactly the runs without a record were simulated; the others were read back
    assert out["simulated"] == n_runs - done
    assert out["solver"]["read_back"] == done
    assert len(_records(lib)) == n_runs
    # the same sweep from scratch (another library, no records) gives the same entry
    fresh = run_cli("--library", str(tmp_path / "fresh"), "--json", "sweep", "delta-bar",
                    "ch6-ba", *TINY, "--executor", "serial")
    ref = json.loads(fresh.stdout)
    # (its cost estimate timed the first flat run, which the sweep then read back)
    assert ref["id"] == out["id"] and ref["solver"]["read_back"] == 1
    assert ref["simulated"] == n_runs - 1
    for name in ("delta_bar", "walks_flat", "sr_flat", "sr_rough", "runs_per_search"):
        assert ref[name] == out[name], name
