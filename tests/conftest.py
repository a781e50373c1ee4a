"""Shared pytest fixtures."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import pytest
from typer.testing import CliRunner


@pytest.fixture(autouse=True)
def _isolated_home(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch):
    """Keep every test away from the real user library and caches."""
    home = tmp_path_factory.mktemp("home")
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.setenv("XDG_DATA_HOME", str(home / ".local" / "share"))
    monkeypatch.delenv("BIPEDCLI_LIBRARY", raising=False)
    # compiled-function cache may be shared between tests: it is content addressed
    monkeypatch.setenv("BIPEDCLI_CACHE", os.environ.get("BIPEDCLI_TEST_CACHE", str(home / "cache")))
    yield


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
