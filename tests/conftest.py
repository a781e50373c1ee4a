"""Shared pytest fixtures."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import pytest
from typer.testing import CliRunner

if not os.environ.get("BIPEDCLI_TEST_CACHE"):
    # One compiled-function cache for the whole session (and its child processes): it is
    # content addressed, so sharing it only saves the C compiles every test would repeat.
    # Tests of the cache itself set their own BIPEDCLI_CACHE.
    _CACHE = tempfile.mkdtemp(prefix="bipedcli-test-cache-")
    atexit.register(shutil.rmtree, _CACHE, ignore_errors=True)
    os.environ["BIPEDCLI_TEST_CACHE"] = _CACHE


@pytest.fixture(autouse=True)
def _isolated_home(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch):
    """Keep every test away from the real user library and caches."""
    home = tmp_path_factory.mktemp("home")
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setenv("XDG_DATA_HOME", str(home / ".local" / "share"))
    monkeypatch.delenv("BIPEDCLI_LIBRARY", raising=False)
    # no shipped reference gaits unless a test asks for them (fixture ``shipped_library``)
    monkeypatch.setenv("BIPEDCLI_SHIPPED_LIBRARY", "")
    # compiled-function cache may be shared between tests: it is content addressed
    monkeypatch.setenv("BIPEDCLI_CACHE", os.environ.get("BIPEDCLI_TEST_CACHE", str(home / "cache")))
    yield


@pytest.fixture
def shipped_library(monkeypatch: pytest.MonkeyPatch) -> Path:
    """Make the repository's shipped reference library visible; returns its folder."""
    monkeypatch.delenv("BIPEDCLI_SHIPPED_LIBRARY", raising=False)
    from bipedcli.store.paths import shipped_library_path

    path = shipped_library_path()
    assert path is not None and (path / "entries").is_dir(), "no shipped library found"
    return path


@pytest.fixture
def tmp_library(tmp_path: Path) -> Path:
    """Path of a fresh (not yet created) user library folder."""
    return tmp_path / "lib"


@pytest.fixture
def run_cli() -> Callable[..., object]:
    """Invoke the real Typer app in-process: ``run_cli("--json", "library", "ls")``."""
    from bipedcli.cli.app import app

    runner = CliRunner()

    def _run(*args: str, **kwargs):
        return runner.invoke(app, list(args), catch_exceptions=False, **kwargs)

    return _run


@pytest.fixture
def simulate_ch6_ba(run_cli) -> Callable[..., tuple[dict, object]]:
    """``simulate_ch6_ba(lib, *options, duration="2")``: ``bipedcli --json simulate ch6-ba``
    into ``lib``; returns the JSON output and the stored run entry."""
    import json

    from bipedcli.store import open_library

    def simulate(lib: Path, *extra: str, duration: str = "2") -> tuple[dict, object]:
        res = run_cli("--library", str(lib), "--json", "simulate", "ch6-ba", "--duration",
                      duration, *extra)
        assert res.exit_code == 0, res.output
        out = json.loads(res.stdout)
        return out, open_library(lib).get(out["id"])

    return simulate


@pytest.fixture
def tiny_delta_bar(run_cli, tmp_library: Path) -> Callable[..., dict]:
    """``tiny_delta_bar(*options)``: the JSON of a one-point delta-bar sweep of ch6-ba (r 2.2,
    no springs, seed 0, a 5 cm grid of 1 s runs, no rough SR) in ``tmp_library``."""
    import json

    def sweep(*extra: str) -> dict:
        res = run_cli("--library", str(tmp_library), "--json", "sweep", "delta-bar", "ch6-ba",
                      "--r", "2.2", "--kappa-bar", "0", "--seeds", "0", "--resolution",
                      "0.05", "--duration", "1", "--sr-delta", "0", *extra)
        assert res.exit_code == 0, res.output
        return json.loads(res.stdout)

    return sweep


@pytest.fixture
def refused(run_cli, tmp_library: Path) -> Callable[..., None]:
    """``refused(*args, needle=...)``: the command exits 2 with one ``error:`` line naming
    ``needle`` and writes no entry to ``tmp_library``."""

    def check(*args: str, needle: str) -> None:
        res = run_cli("--library", str(tmp_library), *args)
        assert res.exit_code == 2, res.output
        assert res.stderr.startswith("error:") and needle in res.stderr, res.stderr
        assert len(res.stderr.strip().splitlines()) == 1
        assert not (tmp_library / "entries").is_dir() or not any(
            (tmp_library / "entries").iterdir())

    return check


@pytest.fixture
def simulate_both_engines(run_cli, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
                          ) -> Callable[..., list[object]]:
    """``simulate_both_engines(*args)``: the same ``bipedcli --json simulate ARGS`` through the
    CLI with ``BIPEDCLI_ENGINE=compiled`` and ``=python``, each into its own library; returns
    the two run entries (compiled first) after checking they have the same id (the spec
    describes the problem, not the engine)."""
    import json

    from bipedcli.store import open_library

    def simulate(*args: str) -> list[object]:
        entries = []
        for engine in ("compiled", "python"):
            monkeypatch.setenv("BIPEDCLI_ENGINE", engine)
            lib = tmp_path / engine
            res = run_cli("--library", str(lib), "--json", "simulate", *args)
            assert res.exit_code == 0, res.output
            entries.append(open_library(lib).get(json.loads(res.stdout)["id"]))
        assert entries[0].id == entries[1].id
        return entries

    return simulate


@pytest.fixture(scope="session")
def sim_gaits(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    """Coarse gaits solved once per session for the simulation tests.

    ``ch4``: fully actuated BA min-SR gait (N = 10) under chapter 4's previous readings (knee
    5 deg, relative rate bound: two starts, no continuation cascade); ``ch6``: point-foot BA
    gait (N = 8) and its stepping-down gait. Returns the library path and the gait ids.
    """
    from bipedcli.optimize.gaits.runner import WalkRequest, optimize_stepdown, optimize_walk
    from bipedcli.optimize.gaits.settings import CH4_PREVIOUS_READINGS
    from bipedcli.store import open_library

    root = tmp_path_factory.mktemp("simgaits")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("BIPEDCLI_CACHE", os.environ.get("BIPEDCLI_TEST_CACHE", str(root / "cache")))
        mp.setenv("BIPEDCLI_SHIPPED_LIBRARY", "")
        lib = open_library(root / "lib")
        # N = 10: at N = 6 and 8 this coarse optimum's re-integration error (1.1e-3, 1.7e-3
        # rad) fails the solve-time check; at N = 10 it is 1e-4.
        ch4, _ = optimize_walk(WalkRequest(chapter=4, criterion="min-sr", biarticular=True,
                                           nodes=10, overrides=dict(CH4_PREVIOUS_READINGS)),
                               lib)
        ch6, _ = optimize_walk(WalkRequest(chapter=6, biarticular=True, nodes=8), lib)
        sd, _ = optimize_stepdown(ch6.id, lib)
    assert ch4.status == "ok" and ch6.status == "ok" and sd.status == "ok"
    return {"library": root / "lib", "ch4": ch4.id, "ch6": ch6.id, "ch6_stepdown": sd.id,
            "cache": root / "cache"}


@pytest.fixture(scope="session")
def slipsl_gait_in_fresh_library(tmp_path_factory: pytest.TempPathFactory
                                 ) -> Callable[..., dict[str, object]]:
    """``solve(prefix, *args)``: ``bipedcli optimize slipsl ARGS`` through the CLI into a new
    library; returns ``{"lib", "id", "cache"}`` (library folder, gait id, compiled-function
    cache). For module fixtures of the robot-on-template tests."""
    return lambda prefix, *args: _solve_slipsl(tmp_path_factory, prefix, *args)


def _solve_slipsl(tmp_path_factory: pytest.TempPathFactory, prefix: str,
                  *args: str) -> dict[str, object]:
    import json

    from bipedcli.cli.app import app

    root = tmp_path_factory.mktemp(prefix)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("HOME", str(root / "home"))
        mp.setenv("BIPEDCLI_CACHE", os.environ.get("BIPEDCLI_TEST_CACHE", str(root / "cache")))
        mp.setenv("BIPEDCLI_SHIPPED_LIBRARY", "")
        mp.delenv("BIPEDCLI_LIBRARY", raising=False)
        res = CliRunner().invoke(app, ["--library", str(root / "lib"), "--json", "optimize",
                                       "slipsl", *args], catch_exceptions=False)
        assert res.exit_code == 0, res.output
        gid = json.loads(res.stdout)["id"]
    return {"lib": root / "lib", "id": gid, "cache": root / "cache"}
