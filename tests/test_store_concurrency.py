"""Reliability of the gait library with real, concurrent and killed writer processes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from bipedcli.store import open_library

WRITER = textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    import numpy as np
    from bipedcli.store import Entry, open_library

    root, index, rows, gate = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    t = np.linspace(0.0, 1.0, rows)
    arrays = {"t": (t, "s")}
    for k in range(6):
        arrays[f"phases/{k}/x"] = (np.outer(t, np.arange(10.0)) + index + k, "rad, rad/s")
    entry = Entry(kind="gait", subkind="walk", spec={"speed": 0.5 + 0.1 * index, "N": 24},
                  metrics={"index": float(index)}, arrays=arrays)
    lib = open_library(Path(root))
    if gate:  # barrier: say "ready", then wait for the test to open the gate
        Path(gate + f".ready.{index}.{__import__('os').getpid()}").touch()
        while not Path(gate).exists():
            time.sleep(0.001)
    print(lib.put(entry), flush=True)
    """
)


def _env(**extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env["BIPEDCLI_SHIPPED_LIBRARY"] = ""
    env.pop("BIPEDCLI_LIBRARY", None)
    env.update(extra)
    return env


def _spawn(root: Path, index: int, rows: int = 2000, gate: str = "", **env: str):
    return subprocess.Popen(
        [sys.executable, "-c", WRITER, str(root), str(index), str(rows), gate],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(**env),
    )


def _finish(procs) -> list[str]:
    ids = []
    for p in procs:
        out, err = p.communicate(timeout=60)
        assert p.returncode == 0, err
        ids.append(out.strip())
    return ids


def _run_together(tmp_path: Path, root: Path, indices: list[int]) -> list[str]:
    """Start one writer per index, release them at the same moment, return their ids."""
    gate = tmp_path / "gate"
    procs = [_spawn(root, i, gate=str(gate)) for i in indices]
    deadline = time.time() + 60
    while len(list(tmp_path.glob("gate.ready.*"))) < len(procs):
        if time.time() > deadline or any(p.poll() is not None for p in procs):
            for p in procs:
                p.kill()
            pytest.fail("writers did not get ready: " + "".join(
                p.communicate()[1] or "" for p in procs))
        time.sleep(0.01)
    gate.touch()
    return _finish(procs)


@pytest.mark.slow
def test_eight_processes_writing_different_entries(tmp_path, tmp_library):
    ids = _run_together(tmp_path, tmp_library, list(range(8)))
    assert len(set(ids)) == 8
    lib = open_library(tmp_library)
    assert sorted(s.id for s in lib.list()) == sorted(ids)
    report = lib.verify()
    assert report.ok and report.checked == 8 and report.temp_files == []
    for eid in ids:  # every entry readable with the data its writer meant
        e = lib.get(eid)
        expected = e.array("t")[1] + e.metrics["index"] + 5
        assert e.array("phases/5/x")[1, 1] == pytest.approx(expected)


def test_two_processes_writing_the_same_spec(tmp_path, tmp_library):
    ids = _run_together(tmp_path, tmp_library, [3, 3])
    assert ids[0] == ids[1]
    lib = open_library(tmp_library)
    assert [s.id for s in lib.list()] == [ids[0]]
    assert sorted(os.listdir(tmp_library / "entries")) == [f"{ids[0]}.h5"]
    assert lib.verify().ok


def test_sigkill_mid_write_leaves_no_partial_entry(tmp_library):
    # the test hook sleeps after each dataset so the kill lands inside the HDF5 write
    proc = _spawn(tmp_library, 1, BIPEDCLI_TEST_WRITE_DELAY="0.5")
    entries = tmp_library / "entries"
    deadline = time.time() + 30
    while time.time() < deadline:
        if entries.is_dir() and any(n.endswith(".h5") and n.startswith(".tmp.")
                                    for n in os.listdir(entries)):
            break
        time.sleep(0.02)
    else:
        proc.kill()
        pytest.fail("writer never started writing")
    time.sleep(0.6)  # at least one dataset written
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    lib = open_library(tmp_library)
    assert lib.list() == [] and lib.bad_files == []  # no partial entry visible
    report = lib.verify()
    assert report.ok and report.checked == 0 and len(report.temp_files) == 1
    # a rerun writes the entry; gc then removes the dead writer's temp file
    (eid,) = _finish([_spawn(tmp_library, 1)])
    assert [s.id for s in lib.list()] == [eid]
    gc = lib.gc()
    assert len(gc.removed_temp) == 1 and gc.entries == 1
    assert lib.verify().ok and lib.verify().temp_files == []


COMPUTER = textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    import numpy as np
    from bipedcli.store import Entry, open_library

    root, log, gate = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
    spec = {"speed": 1.1, "N": 24}

    def compute():
        with open(log, "a") as fh:
            fh.write("computed\\n")
        time.sleep(0.5)  # a slow optimization
        return Entry(kind="gait", subkind="walk", spec=spec,
                     arrays={"t": (np.linspace(0, 1, 5), "s")})

    lib = open_library(root)
    Path(str(gate) + f".ready.{__import__('os').getpid()}").touch()
    while not gate.exists():
        time.sleep(0.001)
    entry, hit = lib.get_or_compute("gait", "walk", spec, compute)
    print(entry.id, hit, flush=True)
    """
)


def test_concurrent_get_or_compute_computes_once(tmp_path, tmp_library):
    log, gate = tmp_path / "log", tmp_path / "gate"
    procs = [subprocess.Popen([sys.executable, "-c", COMPUTER, str(tmp_library), str(log),
                               str(gate)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env=_env()) for _ in range(2)]
    deadline = time.time() + 60
    while len(list(tmp_path.glob("gate.ready.*"))) < 2 and time.time() < deadline:
        time.sleep(0.01)
    gate.touch()
    outs = [line.split() for line in _finish(procs)]
    assert outs[0][0] == outs[1][0]
    assert sorted(o[1] for o in outs) == ["False", "True"]
    assert log.read_text().count("computed") == 1
    lib = open_library(tmp_library)
    assert [s.id for s in lib.list()] == [outs[0][0]] and lib.verify().ok
    assert lib.user.remove_idle_locks() == 1
