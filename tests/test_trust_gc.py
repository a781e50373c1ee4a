"""``gc`` tells live writers from dead ones by their lock, not by host name + PID (issue 15,
item 5); a process waiting on a key lock says so.

A writer holds an ``flock`` on its temporary file. ``gc`` run from a second PID namespace
(``unshare``: same host name, the writer's PID unknown there) used to delete a live writer's
temporary file; now it leaves it alone, and still removes a killed writer's file.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time

import pytest
from trust_helpers import env

from bipedcli.store import open_library

WRITER = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    import numpy as np
    from bipedcli.store import Entry, open_library

    t = np.linspace(0.0, 1.0, 100)
    arrays = {f"a{k}": (t + k, "s") for k in range(8)}
    arrays["t"] = (t, "s")
    entry = Entry(kind="gait", subkind="walk", spec={"speed": 0.77}, arrays=arrays)
    print(open_library(Path(sys.argv[1])).put(entry), flush=True)
    """
)

HOLDER = textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    from bipedcli.store import open_library

    lib = open_library(Path(sys.argv[1]))
    with lib.user.key_lock(sys.argv[2]):
        Path(sys.argv[3]).touch()
        time.sleep(float(sys.argv[4]))
    """
)

WAITER = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    import numpy as np
    from bipedcli.store import Entry, open_library

    spec = {"speed": 0.91}
    lib = open_library(Path(sys.argv[1]))
    entry, hit = lib.get_or_compute("gait", "walk", spec, lambda: Entry(
        kind="gait", subkind="walk", spec=spec, arrays={"t": (np.zeros(3), "s")}))
    print(entry.id, hit, flush=True)
    """
)


def _unshare_works() -> bool:
    if shutil.which("unshare") is None:
        return False
    try:
        res = subprocess.run(["unshare", "-Urpf", "--mount-proc", "true"],
                             capture_output=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return res.returncode == 0


def _slow_writer(root):
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(root)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env=env(None, BIPEDCLI_TEST_WRITE_DELAY="0.4"))
    entries = root / "entries"
    deadline = time.time() + 60
    while not (entries.is_dir() and any(n.endswith(".h5") and n.startswith(".tmp.")
                                        for n in os.listdir(entries))):
        if proc.poll() is not None or time.time() > deadline:
            proc.kill()
            pytest.fail("writer never started: " + proc.communicate()[1])
        time.sleep(0.02)
    return proc


@pytest.mark.slow
@pytest.mark.skipif(not _unshare_works(), reason="unshare of user+PID namespaces not allowed")
def test_gc_from_another_pid_namespace_leaves_a_live_writer_alone(tmp_library):
    proc = _slow_writer(tmp_library)
    gc = subprocess.run(["unshare", "-Urpf", "--mount-proc", sys.executable, "-m", "bipedcli",
                         "--json", "library", "gc"], capture_output=True, text=True,
                        timeout=120, env=env(tmp_library))
    assert gc.returncode == 0, gc.stderr
    assert '"removed_temp": []' in gc.stdout
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err  # the writer finished its entry
    lib = open_library(tmp_library)
    assert [s.id for s in lib.list()] == [out.strip()] and lib.verify().ok


@pytest.mark.slow
def test_gc_removes_a_killed_writers_file_but_not_a_live_ones(tmp_library):
    live = _slow_writer(tmp_library)
    dead = _slow_writer(tmp_library.parent / "other")
    dead.send_signal(signal.SIGKILL)
    dead.wait(timeout=10)
    # move the dead writer's file next to the live one: one library, one dead, one alive
    (dead_tmp,) = [p for p in (tmp_library.parent / "other" / "entries").iterdir()
                   if p.name.startswith(".tmp.")]
    os.replace(dead_tmp, tmp_library / "entries" / dead_tmp.name)
    report = open_library(tmp_library).gc()
    assert [p.name for p in report.removed_temp] == [dead_tmp.name]
    _out, err = live.communicate(timeout=60)
    assert live.returncode == 0, err
    assert open_library(tmp_library).verify().ok


def test_a_process_waiting_on_a_key_lock_says_so(tmp_path, tmp_library):
    from bipedcli.store import entry_id

    eid = entry_id("gait", "walk", {"speed": 0.91})
    ready = tmp_path / "held"
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(tmp_library), eid, str(ready),
                               "3"], env=env(None), stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while not ready.exists():
        assert holder.poll() is None and time.time() < deadline, holder.communicate()[1]
        time.sleep(0.02)
    holder.send_signal(signal.SIGSTOP)  # a stopped holder: the waiter must not be silent
    waiter = subprocess.Popen([sys.executable, "-c", WAITER, str(tmp_library)], env=env(None),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(2.0)
    holder.send_signal(signal.SIGCONT)
    out, err = waiter.communicate(timeout=60)
    holder.wait(timeout=30)
    assert waiter.returncode == 0, err
    assert f"waiting for another process computing entry {eid[:12]}" in err
    assert f"pid {holder.pid}" in err
    assert out.split() == [eid, "False"]
