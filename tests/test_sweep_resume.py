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
                                                              tmp_path, monkeypatch):
    lib = tmp_path / "lib"
    # the Python engine (3 s walks in about 0.2 s, not 0.01 s): the kill lands mid-sweep on any
    # machine; the rerun and the reference sweep below use it too
    monkeypatch.setenv("BIPEDCLI_ENGINE", "python")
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


def test_no_axes_is_refused_and_names_the_thesis_grid(run_cli, shipped_library, tmp_path):
    lib = tmp_path / "lib"
    res = run_cli("--library", str(lib), "sweep", "delta-bar", "ch6-ba", "--r", "1")
    assert res.exit_code == 2 and "--kappa-bar not given" in res.stderr
    assert "--grid thesis" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    res = run_cli("--library", str(lib), "sweep", "delta-bar", "ch6-ba", "--grid", "thesis",
                  "--r", "1")
    assert res.exit_code == 2 and "give either --grid or the axes" in res.stderr
    res = run_cli("--library", str(lib), "sweep", "delta-bar", "ch6-ba", "--grid", "paper")
    assert res.exit_code == 2 and "allowed: thesis" in res.stderr
    assert not lib.exists()


def test_dry_run_prints_the_estimate_and_stores_no_sweep(run_cli, shipped_library, tmp_path):
    lib = tmp_path / "lib"
    res = run_cli("--library", str(lib), "--json", "sweep", "delta-bar", "ch6-ba", "--grid",
                  "thesis", "--duration", "1", "--dry-run", "--workers", "2")
    assert res.exit_code == 0, res.output
    est = json.loads(res.stdout)["estimate"]
    # bisection on the 1 mm grid over [0, 0.1] m: ceil(log2(101)) = 7 runs per search
    assert est["points"] == 861 and est["searches"] == 8610 and est["runs_per_search"] == 7
    assert est["runs"] == 861 + 8610 * 7 and est["workers"] == 2 and not est["cached"]
    assert est["recorded_runs"] == 1 and est["seconds_per_run"] > 0
    assert est["estimated_seconds"] == pytest.approx(
        (est["runs"] - 1) * est["seconds_per_run"] / 2)
    assert not list(lib.glob("entries/*.h5")) and len(_records(lib)) == 1
    # asked again: the recorded run's time is reused, nothing simulated
    again = run_cli("--library", str(lib), "--json", "sweep", "delta-bar", "ch6-ba", "--grid",
                    "thesis", "--duration", "1", "--dry-run", "--search", "step")
    est2 = json.loads(again.stdout)["estimate"]
    assert est2["seconds_per_run"] == est["seconds_per_run"] and est2["runs_per_search"] == 31


def _children(pid: int) -> list[int]:
    """Live processes whose parent is ``pid`` (from /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_workers_of_a_killed_sweep_stop(shipped_library, tmp_path):
    """SIGKILL of a sweep's process leaves no worker computing on its own: each pool worker
    watches its parent and exits within about a second (it would otherwise finish the
    searches it holds)."""
    lib = tmp_path / "lib"
    cmd = [sys.executable, "-m", "bipedcli", "--library", str(lib), "--json", "sweep",
           "delta-bar", "ch6-ba", *TINY, "--workers", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env=dict(os.environ, BIPEDCLI_ENGINE="python"))  # slow runs
    deadline = time.time() + 120
    while len(_records(lib)) < 2 and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    workers = [p for p in _children(proc.pid) if "spawn_main" in
               Path(f"/proc/{p}/cmdline").read_bytes().decode(errors="replace")]
    assert proc.poll() is None and workers, "the sweep finished before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    deadline = time.time() + 10
    while any(_alive(p) for p in workers) and time.time() < deadline:
        time.sleep(0.1)
    assert not any(_alive(p) for p in workers)
