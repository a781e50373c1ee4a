"""Ctrl-C and SIGKILL never leave a partial or a ``failed`` entry (issue 15, item 2).

Real ``bipedcli`` processes get SIGINT during an IPOPT solve, a simulation and the entry
write: each exits 130, prints "interrupted", stores nothing, leaves no temporary file, and
never prints "Exception ignored". SIGKILL during a write is covered by
``tests/test_store_concurrency.py::test_sigkill_mid_write_leaves_no_partial_entry``; here a
killed CLI write leaves a library that verifies.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from trust_helpers import env, spawn

from bipedcli.store import open_library

#: Runs the CLI and touches a marker file at IPOPT's first iteration (a test-only hook).
MARKED_CLI = """
import sys, pathlib
import importlib
s = importlib.import_module("bipedcli.optimize.solve")
marker = pathlib.Path(sys.argv[1])
_eval = s._Iteration.eval
def _marked(self, arg):
    marker.touch()
    return _eval(self, arg)
s._Iteration.eval = _marked
from bipedcli.cli.main import main
sys.exit(main(sys.argv[2:]))
"""


def _wait_for(predicate, proc: subprocess.Popen, timeout: float, what: str) -> None:
    deadline = time.time() + timeout
    while not predicate():
        if proc.poll() is not None or time.time() > deadline:
            proc.kill()
            _out, err = proc.communicate()
            pytest.fail(f"{what} never happened (rc {proc.returncode}): {err[-2000:]}")
        time.sleep(0.02)


def _interrupted(proc: subprocess.Popen) -> str:
    proc.send_signal(signal.SIGINT)
    # generous: a signal that lands in a native compile of the walker's functions (first
    # run with an empty cache) is acted on when the compile returns
    _out, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Exception ignored" not in err and "Traceback" not in err
    return err


def _nothing_stored(root: Path) -> None:
    lib = open_library(root)
    assert lib.list() == [] and lib.bad_files == []
    report = lib.verify()
    assert report.ok and report.temp_files == []


@pytest.mark.slow
def test_sigint_during_ipopt_exits_130_and_stores_nothing(tmp_path, tmp_library):
    marker = tmp_path / "ipopt-started"
    proc = subprocess.Popen(
        [sys.executable, "-c", MARKED_CLI, str(marker), "optimize", "walk", "--chapter", "6",
         "--nodes", "8", "--set", "step_length=0.2143"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env(tmp_library),
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    _wait_for(marker.exists, proc, 240, "IPOPT's first iteration")
    time.sleep(0.2)
    _interrupted(proc)
    _nothing_stored(tmp_library)


@pytest.mark.slow
@pytest.mark.parametrize(("engine", "duration", "delay"), [
    # 0.3-0.8 s in: lazy imports, whose weakref callbacks swallowed the KeyboardInterrupt
    # ("Exception ignored in _get_module_lock"); the Python engine walks 60 s in about 4 s
    ("python", "60", 0.3), ("python", "60", 0.8),
    # the compiled loop walks 1000 s in about 3 s: the signal lands between its C segments
    ("compiled", "1000", 0.8)])
def test_sigint_during_simulation_exits_130_and_stores_nothing(tmp_library, engine, duration,
                                                               delay):
    proc = spawn("simulate", "ch6-ba", "--duration", duration, library=tmp_library,
                 shipped=True, BIPEDCLI_ENGINE=engine)
    locks = tmp_library / "locks"  # get_or_compute takes the key lock right before computing
    _wait_for(lambda: locks.is_dir() and any(locks.iterdir()), proc, 120, "the simulation")
    time.sleep(delay)
    _interrupted(proc)
    _nothing_stored(tmp_library)


@pytest.mark.slow
def test_sigint_during_the_entry_write_exits_130_and_stores_nothing(tmp_library):
    # the test hook sleeps after each dataset, so the signal lands inside the HDF5 write
    proc = spawn("simulate", "ch6-ba", "--duration", "0.2", library=tmp_library,
                 shipped=True, BIPEDCLI_TEST_WRITE_DELAY="0.2")
    entries = tmp_library / "entries"
    _wait_for(lambda: entries.is_dir() and any(n.startswith(".tmp.") and n.endswith(".h5")
                                               for n in os.listdir(entries)),
              proc, 120, "the entry write")
    time.sleep(0.3)
    _interrupted(proc)
    _nothing_stored(tmp_library)


@pytest.mark.slow
def test_sigkill_during_a_cli_write_leaves_a_valid_library(tmp_library):
    proc = spawn("simulate", "ch6-ba", "--duration", "0.2", library=tmp_library,
                 shipped=True, BIPEDCLI_TEST_WRITE_DELAY="0.2")
    entries = tmp_library / "entries"
    _wait_for(lambda: entries.is_dir() and any(n.startswith(".tmp.") and n.endswith(".h5")
                                               for n in os.listdir(entries)),
              proc, 120, "the entry write")
    time.sleep(0.3)
    proc.kill()
    proc.communicate(timeout=30)
    lib = open_library(tmp_library)
    assert lib.list() == [] and lib.verify().ok
    assert len(lib.verify().temp_files) == 1
    assert len(lib.gc().removed_temp) == 1  # the dead writer's lock is gone with it
    _nothing_stored(tmp_library)


SWALLOWED = """
import os, signal, weakref
from bipedcli.store.interrupts import interrupt_recorded, record_interrupts
signal.signal(signal.SIGINT, signal.default_int_handler)  # a background job ignores SIGINT
record_interrupts()
class Obj:
    pass
obj = Obj()
ref = weakref.ref(obj, lambda _: os.kill(os.getpid(), signal.SIGINT))
del obj  # the callback's KeyboardInterrupt cannot propagate: Python calls sys.unraisablehook
print("recorded", interrupt_recorded())
"""


def test_a_swallowed_interrupt_is_recorded_and_prints_no_traceback():
    # the CI failure of the 0.3 s case: SIGINT inside importlib's _get_module_lock callback
    res = subprocess.run([sys.executable, "-c", SWALLOWED], capture_output=True, text=True,
                         timeout=60)
    assert res.stdout.strip() == "recorded True"
    assert "Exception ignored" not in res.stderr and "KeyboardInterrupt" not in res.stderr
