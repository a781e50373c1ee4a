"""A real Dask cluster: a ``dask scheduler`` process and ``dask worker`` processes, started here.

A tiny delta-bar sweep (2 points, 3 s walks) runs serially in this process and
on the cluster by address (``--executor dask --scheduler tcp://...``): same entry id, same
arrays. Skipped when the ``distributed`` extra is not installed.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bipedcli.store import open_library

pytest.importorskip("distributed")

TINY = ("--r", "1", "--kappa-bar", "0,150", "--seeds", "0", "--resolution", "0.02",
        "--duration", "3")


@pytest.fixture
def cluster(tmp_path, shipped_library):
    """``(address, worker processes)``: a scheduler and 2 single-threaded workers."""
    exe = shutil.which("dask", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.skip("the dask command line is not installed")
    sched_file = tmp_path / "scheduler.json"
    env = dict(os.environ)
    procs = [subprocess.Popen([exe, "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(sched_file)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)]
    try:
        deadline = time.time() + 60
        while not sched_file.is_file() and time.time() < deadline:
            time.sleep(0.1)
        assert sched_file.is_file(), "the scheduler did not start"
        address = json.loads(sched_file.read_text())["address"]
        for _ in range(2):
            procs.append(subprocess.Popen(
                [exe, "worker", "--scheduler-file", str(sched_file), "--nthreads", "1",
                 "--nworkers", "1", "--no-dashboard", "--memory-limit", "0"],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env))
        from distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
        yield address, procs[1:]
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


@pytest.mark.slow
def test_real_scheduler_and_workers_give_the_serial_result(run_cli, cluster, tmp_path):
    address, workers = cluster
    res = run_cli("--library", str(tmp_path / "serial"), "--json", "sweep", "delta-bar",
                  "ch6-ba", *TINY, "--executor", "serial")
    assert res.exit_code == 0, res.output
    serial = json.loads(res.stdout)
    res = run_cli("--library", str(tmp_path / "dask"), "--json", "sweep", "delta-bar",
                  "ch6-ba", *TINY, "--executor", "dask", "--scheduler", address)
    assert res.exit_code == 0, res.output
    dask = json.loads(res.stdout)
    assert not dask["cached"] and dask["id"] == serial["id"]
    assert all(p.poll() is None for p in workers)  # no local workers: the tasks ran there
    a = open_library(tmp_path / "serial").get(serial["id"])
    b = open_library(tmp_path / "dask").get(dask["id"])
    assert b.solver["executor"] == "dask" and b.solver["scheduler"] == address
    assert set(a.arrays) == set(b.arrays)
    for name in a.arrays:
        np.testing.assert_array_equal(a.array(name), b.array(name), err_msg=name)
