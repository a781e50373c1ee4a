"""Shared helpers of the tests/test_trust_*.py suites: real processes on real library files."""

from __future__ import annotations

import atexit
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from bipedcli.store import Entry, open_library


def _shared_cache() -> str:
    """One compiled-function cache for every child of the session (it is content addressed;
    a cache per test would recompile the walker's functions in every process)."""
    if os.environ.get("BIPEDCLI_TEST_CACHE"):
        return os.environ["BIPEDCLI_TEST_CACHE"]
    path = tempfile.mkdtemp(prefix="bipedcli-trust-cache-")
    atexit.register(shutil.rmtree, path, ignore_errors=True)
    return path


SHARED_CACHE = _shared_cache()


def env(library: Path | None, shipped: bool = False, **extra: str) -> dict[str, str]:
    """Environment of a child ``bipedcli``: its own library, the shipped one if asked, the
    session's compiled-function cache."""
    out = dict(os.environ)
    out["BIPEDCLI_CACHE"] = SHARED_CACHE
    out.pop("BIPEDCLI_LIBRARY", None)
    if library is not None:
        out["BIPEDCLI_LIBRARY"] = str(library)
    if shipped:
        out.pop("BIPEDCLI_SHIPPED_LIBRARY", None)
    else:
        out["BIPEDCLI_SHIPPED_LIBRARY"] = ""
    out.update(extra)
    return out


def cli(*args: str, library: Path | None = None, shipped: bool = False, timeout: float = 120,
        **extra: str) -> subprocess.CompletedProcess[str]:
    """Run ``python -m bipedcli ARGS`` as a real process; return its completed process."""
    return subprocess.run([sys.executable, "-m", "bipedcli", *args], capture_output=True,
                          text=True, timeout=timeout, env=env(library, shipped, **extra))


def spawn(*args: str, library: Path | None = None, shipped: bool = False,
          **extra: str) -> subprocess.Popen[str]:
    """Start ``python -m bipedcli ARGS`` with SIGINT at its default (a shell's ``&`` job
    would ignore it: /work/shared/DESIGN.md)."""
    return subprocess.Popen(
        [sys.executable, "-m", "bipedcli", *args], stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, env=env(library, shipped, **extra),
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def small_entry(index: int, rows: int = 50) -> Entry:
    """A small gait-kind entry whose metrics hold ``avg_speed`` (for byte damage)."""
    t = np.linspace(0.0, 1.0, rows)
    return Entry(kind="gait", subkind="walk", spec={"speed": 0.5 + 0.1 * index, "N": 24},
                 metrics={"avg_speed": 0.123456 + index}, tags=[f"family:test{index}"],
                 arrays={"t": (t, "s"), "q": (np.outer(t, np.arange(5.0)), "rad")})


def make_library(root: Path, n: int = 3) -> list[str]:
    """A user library with ``n`` small entries; returns their ids."""
    lib = open_library(root)
    return [lib.put(small_entry(i)) for i in range(n)]
